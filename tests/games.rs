//! Games of the user's own: game files, constrained games and live inputs, over Zenoh.

use super::*;

#[test]
fn the_robots_game_file_equals_the_compiled_scenario_and_runs_over_zenoh() {
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/games/robots.toml"
    );
    let game = format!("--game={file}");
    let args = ["--eps=0.05", "--tau=10", "--q=20", "--ticks=600"];
    let compiled = tmp("robots-compiled.csv");
    let from_file = tmp("robots-file.csv");
    sim(&args, &compiled);
    let mut with_file = args.to_vec();
    with_file.push(&game);
    sim(&with_file, &from_file);
    let (a, b) = (read_trace(&compiled), read_trace(&from_file));
    assert_eq!(a.k, b.k);
    let worst = a
        .tracking
        .iter()
        .zip(&b.tracking)
        .chain(a.consensus.iter().zip(&b.consensus))
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-12, "the file's trace differs by {worst}");
    // Over Zenoh, the file game equals its own simulation bit for bit
    // (200 ticks of tau = 10, prediction from tick 20 on; that it tracks
    // follows from the equality with the compiled game above, whose
    // networked run the ring test checks for tracking).
    let over_zenoh = ["--eps=0.05", "--tau=10", "--q=20", "--ticks=200", &game];
    networked_equals_sim("robots-file", &over_zenoh, 200);
    // So does the game whose target comes from a recording
    // (docs/inputs.md), with the values used in its trace.
    let examples = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples");
    let targets = format!("--game={examples}/games/robots-targets.toml");
    let recording = format!("--inputs={examples}/inputs/robots-targets.csv");
    let mut with_inputs = vec!["--eps=0.05", "--tau=2", "--q=20", "--ticks=300"];
    with_inputs.extend([targets.as_str(), recording.as_str()]);
    networked_equals_sim("robots-inputs", &with_inputs, 300);
    let trace = std::fs::read_to_string(tmp("robots-inputs-net.csv")).unwrap();
    let mut lines = trace.lines();
    assert_eq!(
        lines.next(),
        Some("k,t,tracking_error,consensus_error,input_bx,input_by")
    );
    // Tick 5 is at t = 0.5, the recording's second row.
    assert!(
        lines.nth(5).unwrap().ends_with(",12.103715,10.095514"),
        "{trace:.400}"
    );
}

#[test]
fn a_bad_game_file_is_refused_with_its_place() {
    let bad = tmp("bad-game.toml");
    std::fs::write(
        &bad,
        "players = 2\n[[cost]]\nplayer = 0\nJ = \"0.5*x0^2 + x3\"\n[[cost]]\nplayer = 1\nJ = \"0.5*x1^2\"\n",
    )
    .unwrap();
    let out = run_with_timeout(
        Command::new(BIN)
            .args(["sim", "--out=/dev/null", "--game"])
            .arg(&bad),
        Duration::from_secs(30),
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(
            "bad-game.toml: player 0: J: column 12: `x3` is not a strategy: players are 0..2"
        ),
        "{err}"
    );
}

/// A game with local sets and a shared constraint runs over Zenoh equal
/// to the simulator bit for bit, with `--trace-strategies` columns, in
/// peer mode and on hosts through a router; every player stays in its set.
#[test]
fn a_constrained_game_over_zenoh_equals_sim_with_strategy_columns() {
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/games/constrained.toml"
    );
    let game = format!("--game={file}");
    let args = [
        game.as_str(),
        "--eps=0.1",
        "--alpha=0.3",
        "--tau=5",
        "--q=1",
        "--ticks=300",
        "--trace-strategies",
    ];
    let local = tmp("constrained-sim.csv");
    sim(&args, &local);
    let want = std::fs::read(&local).unwrap();
    let text = String::from_utf8_lossy(&want).into_owned();
    let header = text.lines().next().unwrap();
    let mut cols = vec!["k", "t", "tracking_error", "consensus_error", "violation"]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
    for prefix in ["xstar", "x"] {
        for i in 0..4 {
            for c in 0..2 {
                cols.push(format!("{prefix}_{i}_{c}"));
            }
        }
    }
    assert_eq!(header, cols.join(","));
    // Player 3's own strategy is under its halfspace x_0 + x_1 <= 1 +
    // 0.5 sin(0.2 t) at every tick after tick 0.
    for line in text.lines().skip(2) {
        let f: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
        let (t, x0, x1) = (f[1], f[5 + 8 + 6], f[5 + 8 + 7]);
        assert!(x0 + x1 <= 1.0 + 0.5 * (0.2 * t).sin() + 1e-9, "{line}");
    }
    for (name, extra) in [
        ("constrained-peer", vec![]),
        (
            "constrained-router-hosts",
            vec!["--router".to_string(), "--hosts=2".to_string()],
        ),
    ] {
        let net = tmp(&format!("{name}.csv"));
        launch(&args, &net, &extra);
        assert!(
            std::fs::read(&net).unwrap() == want,
            "{name}: the networked trace differs from the simulator's"
        );
    }
}

/// Live inputs (docs/inputs.md): a plain Zenoh client, not nashtrack's
/// code, publishes the target's `bx` as text while a real-time run goes;
/// the referee's x*(t) and the players' costs move with it, and a value
/// that is not a number is dropped and counted.
#[test]
fn live_inputs_from_an_outside_client_move_the_equilibrium_within_a_tick() {
    let examples = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples");
    let game = format!("--game={examples}/games/robots-targets.toml");
    let out = tmp("live-inputs.csv");
    let json = tmp("live-inputs.json");
    let base = free_base_port(8);
    let run_id = 0x1d5u64;
    let settings = [
        "--h=0.05",
        "--ticks=100",
        "--eps=0.05",
        "--tau=10",
        "--q=20",
        "--trace-strategies",
    ];
    let child = Command::new(BIN)
        .args(["launch", &game, "--inputs=live", "--realtime"])
        .args(settings)
        .args([format!("--run-id={run_id}"), format!("--base-port={base}")])
        .arg("--out")
        .arg(&out)
        .arg(format!("--summary-json={}", json.display()))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut config = zenoh::Config::default();
        for (k, v) in [
            ("mode", "\"client\"".to_string()),
            ("scouting/multicast/enabled", "false".into()),
            ("connect/endpoints", format!("[\"tcp/127.0.0.1:{base}\"]")),
            ("connect/timeout_ms", "30000".into()),
        ] {
            config.insert_json5(k, &v).unwrap();
        }
        let session = zenoh::open(config).await.unwrap();
        let key = |name: &str| format!("nashtrack/{run_id:016x}/input/{name}");
        // Once the run goes (its trace has rows), bx jumps to 30 and stays.
        let started = Instant::now();
        while std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0) < 2048
            && started.elapsed() < Duration::from_secs(60)
        {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        session.put(key("by"), "not a number").await.unwrap();
        for _ in 0..40 {
            session.put(key("bx"), "30").await.unwrap();
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let _ = session.close().await;
    });
    let output = child.wait_with_output().unwrap();
    let summary = String::from_utf8_lossy(&output.stdout).to_string()
        + &String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{summary}");
    let trace = std::fs::read_to_string(&out).unwrap();
    let header: Vec<&str> = trace.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (bx, by, xstar) = (col("input_bx"), col("input_by"), col("xstar_0_0"));
    let rows: Vec<Vec<f64>> = trace
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 101, "{summary}");
    // Before any value, the default: b_0 = 10 + 2.5 cos(0).
    assert_eq!(rows[0][bx], 12.5);
    // At the end, the published value, and by's default (its value was
    // not a number).
    let last = rows.last().unwrap();
    assert_eq!(last[bx], 30.0, "{summary}");
    let t = last[1];
    assert_eq!(last[by], 10.0 + 2.5 * (t / 10.0).sin());
    // The referee's x*(t) with bx = 30 is not the default game's: the
    // run where nothing is published.
    let plain = tmp("live-inputs-plain.csv");
    let mut args = vec![game.as_str()];
    args.extend(settings);
    sim(&args, &plain);
    let plain = std::fs::read_to_string(&plain).unwrap();
    let plain_rows: Vec<Vec<f64>> = plain
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let plain_last = plain_rows.last().unwrap();
    assert!(
        (last[xstar] - plain_last[xstar]).abs() > 1.0,
        "x* did not move: {} vs {}",
        last[xstar],
        plain_last[xstar]
    );
    // The first tick that used bx = 30 already has its x*: the referee
    // and the players read the same value at the same tick.
    let first = rows.iter().position(|r| r[bx] == 30.0).unwrap();
    assert!(first > 0 && (rows[first][xstar] - rows[first - 1][xstar]).abs() > 1.0);
    // Until then the run is the default game's, to the bit; from then on
    // the players' own costs read bx = 30 and their strategies leave the
    // default game's (player 0's own x-coordinate, x_0_0).
    assert_eq!(
        trace.lines().skip(1).take(first).collect::<Vec<_>>(),
        plain.lines().skip(1).take(first).collect::<Vec<_>>()
    );
    let own = col("x_0_0");
    assert!(
        last[own] - plain_last[own] > 0.5,
        "player 0 did not follow the target: {} vs {}",
        last[own],
        plain_last[own]
    );
    let o = outcome(&json);
    assert_eq!(
        o["dropped_coordinator"]["input not a number"].as_u64(),
        Some(1),
        "{summary}"
    );
}

/// Issue 38: a run that diverges because a cost's gradient overflows at
/// the players' iterates (`exp(x0)` past 709, far from the initial box
/// and from x*, where validation looks) names the game file's `[[cost]]`
/// entry, its formula and what it evaluates to, at the tick and the
/// iterate; one that diverges with finite gradients (steps too large)
/// still names both causes, and no entry.
#[test]
fn a_gradient_that_overflows_mid_run_names_its_cost_entry() {
    let j0 = "0.5*(x0 - 1 - sin(t))^2 + 1e-300*exp(x0) + 0.1*x0*x1";
    // Player 1's entry first: the entry's index is not the player's id.
    let game = |j0: &str| {
        format!(
            "players = 2\ndim = 1\n[[cost]]\nplayer = 1\nJ = \"0.5*(x1 - 1)^2 + 0.1*x0*x1\"\n[[cost]]\nplayer = 0\nJ = \"{j0}\"\n"
        )
    };
    let run = |name: &str, text: String| {
        let file = tmp(name);
        std::fs::write(&file, text).unwrap();
        let o = run_with_timeout(
            Command::new(BIN)
                .args(["sim", "--ticks=2000", "--eps=3", "--game"])
                .arg(&file),
            Duration::from_secs(60),
        );
        assert_eq!(o.status.code(), Some(1));
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let err = run("overflow.toml", game(j0));
    assert!(
        err.contains("error: player 0's gradient is not finite at tick ")
            && err.contains(&format!(
                "): [[cost]] 1 (J = \"{j0}\") evaluates to inf at x = ["
            )),
        "{err}"
    );
    let err = run(
        "too-large-steps.toml",
        game("0.5*(x0 - 1 - sin(t))^2 + 0.1*x0*x1"),
    );
    assert!(
        err.contains("error: player 0's estimate diverged at tick ")
            && err.contains("or the step sizes are too large")
            && !err.contains("[[cost]]"),
        "{err}"
    );
}
