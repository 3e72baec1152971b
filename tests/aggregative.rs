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
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/games/aggregative.toml"
    ))
    .unwrap()
    .replace("players = 1000", "players = 12")
        + "[[shared]]\nb = \"N*(1.6 + 0.4*sin(0.02*t))\"\n[[shared.term]]\nplayers = \"all\"\na = [\"1\"]\n";
    let file = tmp("aggregative-12.toml");
    std::fs::write(&file, text).unwrap();
    let game = format!("--game={}", file.display());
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
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/games/aggregative.toml"
    ))
    .unwrap()
    .replace("players = 1000", "players = 12");
    let file = tmp("aggregative-star-12.toml");
    std::fs::write(&file, text).unwrap();
    let game = format!("--game={}", file.display());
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
