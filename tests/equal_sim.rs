//! Networked runs equal the simulator bit for bit: every predictor, scenario and graph, router mode, a hundred players, hosts, constrained games.

use super::*;

#[test]
fn every_predictor_over_zenoh_matches_sim_bit_for_bit() {
    // dpca is covered above; the model-based ones add prediction rounds
    // (steps 0..R of every tick) to the wire.
    for p in ["none", "damped:0.5", "newton:2", "taylor:1"] {
        let flag = format!("--predictor={p}");
        let args = ["--eps=0.5", "--tau=2", "--q=2", "--ticks=300", &flag];
        let name = format!("predictor-{}", p.replace(':', "-"));
        if p.starts_with("newton") || p.starts_with("taylor") {
            networked_equals_sim_and_tracks(&name, &args, 300);
        } else {
            networked_equals_sim(&name, &args, 300);
        }
    }
}

#[test]
fn robots_ring_over_zenoh_matches_sim_bit_for_bit() {
    networked_equals_sim_and_tracks(
        "robots",
        &["--eps=0.05", "--tau=10", "--q=20", "--ticks=600"],
        600,
    );
}

/// `--report-every 9` over hosts: the players report their estimates
/// every 9th tick (a few bytes in between), the trace has a row at ticks
/// 0, 9, ..., 198 and 200, and it equals `sim --report-every 9`, whose
/// rows are the every-tick run's at those ticks (the simulator's tests).
/// Linked by TCP only (`--link tcp`; the other networked tests run on the
/// default Unix sockets).
#[test]
fn a_report_cadence_over_hosts_equals_sim_at_every_row() {
    let args = ["--eps=0.05", "--q=20", "--ticks=200", "--report-every=9"];
    let net = tmp("cadence-net.csv");
    let local = tmp("cadence-sim.csv");
    let summary = launch(
        &args,
        &net,
        &["--hosts=2".to_string(), "--link=tcp".to_string()],
    );
    assert!(!summary.contains("Unix sockets"), "{summary}");
    sim(&args, &local);
    let trace = std::fs::read_to_string(&net).unwrap();
    assert_eq!(
        trace,
        std::fs::read_to_string(&local).unwrap(),
        "the trace differs from sim:\n{summary}"
    );
    let ks: Vec<u64> = trace
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    let want: Vec<u64> = (0..=200).filter(|k| k % 9 == 0 || *k == 200).collect();
    assert_eq!(ks, want);
    assert!(summary.contains("ticks run            200"), "{summary}");
    assert!(summary.contains("rows written         24"), "{summary}");
}

/// 500 ticks: past the transient with room to spare (in the last fifth,
/// tracking at most 0.016 of the initial error against the bound 0.05,
/// consensus 0.0014 against 0.01; `sim` at these settings).
#[test]
fn cournot_complete_graph_of_eight_over_zenoh_matches_sim() {
    networked_equals_sim_and_tracks(
        "cournot",
        &[
            "--scenario=cournot",
            "--players=8",
            "--graph=complete",
            "--alpha=0.05",
            "--eps=0.05",
            "--tau=2",
            "--q=5",
            "--ticks=500",
        ],
        500,
    );
}

/// Router mode: a `nashtrack router` and every process in client mode
/// through it (hosts that cannot reach each other directly).
#[test]
fn router_mode_runs_through_a_nashtrack_router() {
    let port = free_base_port(1);
    let router_ep = format!("tcp/127.0.0.1:{port}");
    let mut router = Command::new(BIN)
        .args(["router", "--listen", &router_ep])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let run = [
        "--ticks=300",
        "--run-id=4242",
        "--mode=client",
        "--startup-timeout=60",
    ];
    let net = tmp("router-net.csv");
    let local = tmp("router-sim.csv");
    let mut players: Vec<Child> = (0..5)
        .map(|i| {
            Command::new(BIN)
                .arg("player")
                .arg(format!("--id={i}"))
                .args(run)
                .arg(format!("--connect={router_ep}"))
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let out = run_with_timeout(
        Command::new(BIN)
            .arg("coordinator")
            .args(run)
            .arg(format!("--connect={router_ep}"))
            .arg("--out")
            .arg(&net),
        Duration::from_secs(120),
    );
    let summary = ok(&out);
    for p in &mut players {
        wait_for(Duration::from_secs(30), "players to leave", || {
            p.try_wait().unwrap().is_some()
        });
        assert!(p.wait().unwrap().success());
    }
    let _ = router.kill();
    let _ = router.wait();
    sim(&["--ticks=300"], &local);
    assert_eq!(
        std::fs::read(&net).unwrap(),
        std::fs::read(&local).unwrap(),
        "router-mode trace differs from sim:\n{summary}"
    );
}

/// Peer mode at N = 100 (issue #16): one process per player, the default
/// `launch`, starts and equals the simulator to the bit. It used to
/// collapse near N = 100 when gossip made every peer connect to every
/// other (N^2 / 2 links); now each connects only to the coordinator and
/// its graph neighbours. The start-up time is printed, not asserted
/// (docs/benchmarks.md has the figures).
#[test]
fn a_hundred_players_start_in_peer_mode_and_equal_sim() {
    let args = ["--players=100", "--ticks=20", "--eps=0.05", "--q=5"];
    let net = tmp("p100-net.csv");
    let local = tmp("p100-sim.csv");
    let json = tmp("p100-summary.json");
    sim(&args, &local);
    let base = free_base_port(110);
    let summary = ok(&run_with_timeout(
        Command::new(BIN)
            .arg("launch")
            .args(args)
            .arg("--out")
            .arg(&net)
            .arg(format!("--base-port={base}"))
            .arg(format!("--summary-json={}", json.display())),
        Duration::from_secs(240),
    ));
    assert_eq!(
        std::fs::read(&net).unwrap(),
        std::fs::read(&local).unwrap(),
        "N = 100 over Zenoh differs from the simulator:\n{summary}"
    );
    // launch's default: its processes link by Unix sockets.
    assert!(summary.contains("linked by Unix sockets"), "{summary}");
    let o = outcome(&json);
    assert_eq!(o["rows"].as_u64(), Some(21));
    // What the user sees is the trace, equal to the simulator's (above);
    // the copies a repeat on a loaded machine causes are not counted.
    assert_eq!(drops(&o, &o["dropped_coordinator"]), 0, "{summary}");
    eprintln!(
        "N = 100 peer mode: start-up {:.2} s",
        o["startup_seconds"].as_f64().unwrap()
    );
}

/// Players hosted several to a process equal the simulator bit for bit:
/// `launch --hosts 3` in peer mode (8 Cournot firms on a complete graph,
/// so hosts talk to every other host), and, through a router, a run that
/// mixes single-player processes and a host (`player --id 0`, `host
/// --ids 1..4`, `player --id 4`).
#[test]
fn hosted_players_equal_sim_alone_and_mixed_with_player_processes() {
    let args = [
        "--scenario=cournot",
        "--players=8",
        "--graph=complete",
        "--ticks=300",
        "--alpha=0.02",
    ];
    let net = tmp("hosted-net.csv");
    let local = tmp("hosted-sim.csv");
    let summary = launch(&args, &net, &["--hosts=3".to_string()]);
    assert!(
        summary.contains("8 players in 3 host processes"),
        "{summary}"
    );
    sim(&args, &local);
    assert_eq!(
        std::fs::read(&net).unwrap(),
        std::fs::read(&local).unwrap(),
        "hosted trace differs from sim:\n{summary}"
    );

    let port = free_base_port(1);
    let router_ep = format!("tcp/127.0.0.1:{port}");
    let router = Command::new(BIN)
        .args(["router", "--listen", &router_ep])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let _router = KillOnDrop(Some(router));
    let run = [
        "--ticks=300",
        "--run-id=4343",
        "--mode=client",
        "--startup-timeout=60",
    ];
    let spawn = |role: &[&str]| {
        Command::new(BIN)
            .args(role)
            .args(run)
            .arg(format!("--connect={router_ep}"))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let mut players: Vec<KillOnDrop> = [
        &["player", "--id=0"][..],
        &["host", "--ids=1..4"][..],
        &["player", "--id=4"][..],
    ]
    .iter()
    .map(|r| KillOnDrop(Some(spawn(r))))
    .collect();
    let net = tmp("mixed-net.csv");
    let local = tmp("mixed-sim.csv");
    let out = run_with_timeout(
        Command::new(BIN)
            .arg("coordinator")
            .args(run)
            .arg(format!("--connect={router_ep}"))
            .arg("--out")
            .arg(&net),
        Duration::from_secs(120),
    );
    let summary = ok(&out);
    for p in &mut players {
        let c = p.0.as_mut().unwrap();
        wait_for(Duration::from_secs(30), "players to leave", || {
            c.try_wait().unwrap().is_some()
        });
        assert!(c.wait().unwrap().success(), "a player process failed");
    }
    sim(&["--ticks=300"], &local);
    assert_eq!(
        std::fs::read(&net).unwrap(),
        std::fs::read(&local).unwrap(),
        "the mixed run differs from sim:\n{summary}"
    );
    // Bad hosts are refused before anything runs.
    for (bad, why) in [
        ("--hosts=0", "invalid `hosts`: must be in 1..=5"),
        ("--hosts=6", "invalid `hosts`: must be in 1..=5"),
    ] {
        let out = run_with_timeout(
            Command::new(BIN).args(["launch", "--ticks=10", bad]),
            Duration::from_secs(30),
        );
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(why), "{bad}: {err}");
    }
    let out = run_with_timeout(
        Command::new(BIN).args(["host", "--ids=3..9", "--ticks=10"]),
        Duration::from_secs(30),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("player 5 is not in 0..5"), "{err}");
}
