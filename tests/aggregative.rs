//! Aggregative games over Zenoh equal the simulator bit for bit
//! (docs/aggregative.md): the EV-charging example of 100 vehicles on
//! four hosts (with its recorded base load) and a budgeted game as one
//! process per player.

use super::*;

const EV: &str = concat!(
    "--game=",
    env!("CARGO_MANIFEST_DIR"),
    "/../../examples/games/ev-charging.toml"
);
const STEPS: [&str; 6] = [
    "--eps=1",
    "--alpha=0.3",
    "--q=5",
    "--tau=3",
    "--sigma=0.45",
    "--zeta=0.2",
];

/// examples/games/aggregative.toml at `players` players, edited by
/// `edit`, written to the test folder as `name`: its `--game` flag.
fn example_at(players: usize, name: &str, edit: impl FnOnce(String) -> String) -> String {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/games/aggregative.toml"
    ))
    .unwrap()
    .replace("players = 1000", &format!("players = {players}"));
    let file = tmp(name);
    std::fs::write(&file, edit(text)).unwrap();
    format!("--game={}", file.display())
}

fn ev_args(ticks: &str) -> Vec<&str> {
    let mut a = vec![EV, ticks];
    a.extend(STEPS);
    a
}

const BASE: &str = concat!(
    "--inputs=",
    env!("CARGO_MANIFEST_DIR"),
    "/../../examples/inputs/ev-base-load.csv"
);

/// With the recorded base load: an input every cost and the budget read.
#[test]
fn the_ev_example_on_four_hosts_equals_sim_bit_for_bit() {
    let mut args = ev_args("--ticks=60");
    args.push(BASE);
    let net = tmp("ev-hosts-net.csv");
    let local = tmp("ev-hosts-sim.csv");
    let summary = launch(&args, &net, &["--hosts=4".to_string()]);
    sim(&args, &local);
    assert_eq!(
        std::fs::read_to_string(&net).unwrap(),
        std::fs::read_to_string(&local).unwrap(),
        "the trace differs from sim:\n{summary}"
    );
    let r = read_trace(&net);
    assert_eq!(r.k, (0..=60).collect::<Vec<u64>>());
    assert!(
        r.tracking[60] < r.tracking[0],
        "{} {}",
        r.tracking[60],
        r.tracking[0]
    );
}

/// Peer mode, one process per player, with a budget: the schema's
/// example at N = 12 (the EV example's 100 processes are measured in
/// docs/aggregative.md; two tests of 100 processes would crowd CI).
#[test]
fn an_aggregative_game_with_a_budget_in_peer_mode_equals_sim() {
    let game = example_at(12, "aggregative-12.toml", |text| {
        text + "[[shared]]\nb = \"N*(1.6 + 0.4*sin(0.02*t))\"\n[[shared.term]]\nplayers = \"all\"\na = [\"1\"]\n"
    });
    let args = [
        game.as_str(),
        "--eps=0.1",
        "--alpha=0.3",
        "--q=5",
        "--ticks=40",
    ];
    let net = tmp("aggregative-peers-net.csv");
    let local = tmp("aggregative-peers-sim.csv");
    let summary = launch(&args, &net, &[]);
    sim(&args, &local);
    let trace = std::fs::read_to_string(&net).unwrap();
    assert_eq!(
        trace,
        std::fs::read_to_string(&local).unwrap(),
        "the trace differs from sim:\n{summary}"
    );
    assert!(
        trace.starts_with("k,t,tracking_error,consensus_error,violation\n"),
        "{trace}"
    );
}

/// Hosts of several seats whose neighbours sit in other hosts: a star
/// of 12 on 3 hosts, so the hub's host delivers among its own seats and
/// takes 8 remote iterates a step, and each other host hands the hub's
/// one iterate to its 4 seats; fault tolerant, so the hosts' clocks poll
/// the seats' step deadlines. Equal to `sim` bit for bit.
#[test]
fn a_star_over_three_hosts_of_several_seats_equals_sim() {
    let game = example_at(12, "aggregative-star-12.toml", |text| text);
    let args = [
        game.as_str(),
        "--graph=star",
        "--eps=0.1",
        "--alpha=0.05",
        "--q=5",
        "--tau=2",
        "--ticks=30",
        "--on-player-loss=continue",
    ];
    let net = tmp("aggregative-star-net.csv");
    let local = tmp("aggregative-star-sim.csv");
    let summary = launch(&args, &net, &["--hosts=3".to_string()]);
    sim(&args, &local);
    assert_eq!(
        std::fs::read_to_string(&net).unwrap(),
        std::fs::read_to_string(&local).unwrap(),
        "the trace differs from sim:\n{summary}"
    );
    assert_eq!(read_trace(&net).k, (0..=30).collect::<Vec<u64>>());
}

/// Issue 41: a host of many seats killed mid-run and started again with
/// its own command line loses exactly its seats, which all rejoin, and the
/// run goes on to its end (`--on-player-loss continue`). Found at 500
/// seats a host: a rejoin each, published express from one callback,
/// filled the coordinator's link queue, blocked the callback with the
/// state locked for Zenoh's 5 s, and every link closed ("every player is
/// lost"); rejoins now share batches.
#[test]
fn a_host_of_500_seats_killed_and_started_again_loses_and_gets_back_exactly_its_seats() {
    let game = example_at(2000, "aggregative-restart-2000.toml", |text| text);
    let json = tmp("aggregative-restart-summary.json");
    let json_flag = format!("--summary-json={}", json.display());
    let args = [
        game.as_str(),
        "--eps=0.1",
        "--alpha=0.3",
        "--q=5",
        "--ticks=3000",
        "--hosts=4",
        "--on-player-loss=continue",
        json_flag.as_str(),
    ];
    let out = tmp("aggregative-restart.csv");
    let run_id = 0x00e4_0000_0000_0000u64 + std::process::id() as u64;
    let base = free_base_port(8);
    // Its messages to a file: a line per lost and returning player would
    // fill a pipe nobody reads until the end, and block launch.
    let log = tmp("aggregative-restart.log");
    let mut launch = Command::new(BIN)
        .arg("launch")
        .args(args)
        .args([format!("--run-id={run_id}"), format!("--base-port={base}")])
        .arg("--out")
        .arg(&out)
        .stdout(std::fs::File::create(&log).unwrap())
        .stderr(std::fs::File::create(tmp("aggregative-restart.err")).unwrap())
        .spawn()
        .expect("spawn nashtrack launch");
    wait_for_rows(&out);
    // The host of players 500..1000, by its command line.
    let needle = format!("--run-id={run_id}");
    let victim = processes_with(&needle)
        .into_iter()
        .find(|p| {
            let cmd = std::fs::read(format!("/proc/{p}/cmdline")).unwrap_or_default();
            String::from_utf8_lossy(&cmd).contains("--ids=500,501,")
        })
        .expect("the host of players 500.. is running");
    let cmdline = std::fs::read(format!("/proc/{victim}/cmdline")).unwrap();
    let argv: Vec<String> = cmdline
        .split(|b| *b == 0)
        .filter(|a| !a.is_empty())
        .map(|a| String::from_utf8_lossy(a).into_owned())
        .collect();
    kill_9(victim, &needle);
    let mut again = Command::new(&argv[0])
        .args(&argv[1..])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for(Duration::from_secs(240), "the run to finish", || {
        launch.try_wait().unwrap().is_some()
    });
    launch.wait().unwrap();
    let summary = std::fs::read_to_string(&log).unwrap();
    wait_for(
        Duration::from_secs(30),
        "the restarted host to leave",
        || again.try_wait().unwrap().is_some(),
    );
    let o = outcome(&json);
    let absences = o["absences"].as_array().unwrap();
    let mut lost: Vec<u64> = absences
        .iter()
        .map(|a| a["player"].as_u64().unwrap())
        .collect();
    lost.sort_unstable();
    assert_eq!(lost, (500..1000).collect::<Vec<u64>>(), "{summary}");
    let back = absences
        .iter()
        .filter(|a| a["rejoined_at"].is_u64())
        .count();
    assert_eq!(back, 500, "every seat of the host rejoins:\n{summary}");
    assert_eq!(o["rows"].as_u64(), Some(3001), "{summary}");
    assert_eq!(read_trace(&out).k.len(), 3001);
}

/// Ticks for hosts of many readers of live inputs: the aggregative
/// example at N = 300 with an input every cost reads, on 2 hosts of 150
/// seats, in peer mode and through a router, with `--inputs live` and
/// nobody publishing (so every tick takes the input's default and the
/// trace is `sim`'s). The coordinator sends each reader its own copy of
/// every tick from one callback; sent express, a copy took a batch each,
/// 150 of them filled the link's queue of 16, the callback blocked with
/// the state locked for Zenoh's 5 s, every link closed and the run failed
/// before tick 0 ("player 0 died"). The copies now share batches and the
/// plain tick after them flushes each link.
#[test]
fn hosts_of_150_readers_of_live_inputs_get_every_tick_in_peer_mode_and_through_a_router() {
    let game = example_at(300, "aggregative-live-300.toml", |text| {
        let text = text.replace("(a + sin(0.1*t) - s)", "(a + d - s)");
        assert!(text.contains("(a + d - s)"), "{text}");
        text + "[[input]]\nname = \"d\"\ndefault = \"sin(0.1*t)\"\n"
    });
    let args = [
        game.as_str(),
        "--eps=0.1",
        "--alpha=0.3",
        "--q=5",
        "--ticks=20",
    ];
    let local = tmp("aggregative-live-sim.csv");
    sim(&args, &local);
    let want = std::fs::read_to_string(&local).unwrap();
    for (name, mode) in [("peers", None), ("router", Some("--router"))] {
        let net = tmp(&format!("aggregative-live-{name}.csv"));
        let mut extra = vec!["--hosts=2".to_string(), "--inputs=live".to_string()];
        extra.extend(mode.map(String::from));
        let summary = launch(&args, &net, &extra);
        assert_eq!(
            std::fs::read_to_string(&net).unwrap(),
            want,
            "{name}: the trace differs from sim:\n{summary}"
        );
    }
}

/// Issue 38, the audit's reproducer: a budget of 50 players written at
/// the scale `s` of its coefficients (`a = s`, `b = 25 s`) is the same
/// set at every `s`, and the trace's `x*` columns are those of `s = 1`
/// (sum 25). At `s = 1e-300` they had summed to 77.2 (the unconstrained
/// equilibrium) and the run failed at tick 3 ("Newton system is
/// singular"); at `s = 1e-13` at tick 0.
#[test]
fn the_referee_solves_a_budget_at_every_scale_of_its_coefficients() {
    let xstar = |s: &str| -> Vec<Vec<f64>> {
        let game = example_at(50, &format!("scaled-{s}.toml"), |t| {
            t + &format!(
                "[[shared]]\nb = \"{s}*50*0.5\"\n[[shared.term]]\nplayers = \"all\"\na = [\"{s}\"]\n"
            )
        });
        let out = tmp(&format!("scaled-{s}.csv"));
        let args = [&game, "--ticks=20", "--eps=0.1", "--alpha=0.3", "--q=5"];
        sim(&[&args[..], &["--trace-strategies"]].concat(), &out);
        let text = std::fs::read_to_string(&out).unwrap();
        let mut lines = text.lines();
        let head: Vec<&str> = lines.next().unwrap().split(',').collect();
        let cols: Vec<usize> = (0..head.len())
            .filter(|&c| head[c].starts_with("xstar_"))
            .collect();
        assert_eq!(cols.len(), 50);
        lines
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                cols.iter().map(|&c| f[c].parse().unwrap()).collect()
            })
            .collect()
    };
    let want = xstar("1");
    assert_eq!(want.len(), 21);
    for row in &want {
        let sum: f64 = row.iter().sum();
        assert!((sum - 25.0).abs() < 1e-9, "sum of x* {sum}");
    }
    for s in ["1e-300", "1e-13", "1e300"] {
        let got = xstar(s);
        assert_eq!(got.len(), want.len(), "s = {s}");
        for (k, (g, w)) in got.iter().zip(&want).enumerate() {
            for (a, b) in g.iter().zip(w) {
                assert!(
                    (a - b).abs() <= 1e-9 * b.abs().max(1.0),
                    "s = {s}, tick {k}: {a} vs {b}"
                );
            }
        }
    }
}
