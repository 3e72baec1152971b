//! The example's own binary runs its game and predictor in the simulator
//! and as separate processes over Zenoh, and the two traces agree bit for
//! bit (the binary checks it and fails otherwise).

use std::net::TcpListener;
use std::process::Command;
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_custom-game");

/// A base port with the next three free too, below the OS's ephemeral
/// range (where outgoing connections take their ports).
fn free_base() -> u16 {
    let start = 30_000 + (std::process::id() % 500) as u16 * 4;
    (0..400u16)
        .map(|i| 30_000 + (start - 30_000 + 4 * i) % 2_000)
        .find(|&base| (0..4).all(|i| TcpListener::bind(("127.0.0.1", base + i)).is_ok()))
        .expect("no free ports")
}

fn run(args: &[&str]) -> String {
    let started = Instant::now();
    let out = Command::new(BIN).args(args).output().unwrap();
    assert!(started.elapsed() < Duration::from_secs(120));
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{args:?} failed:\n{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

#[test]
fn a_custom_game_and_predictor_run_in_sim_and_over_zenoh() {
    let sim = run(&["sim"]);
    assert!(sim.contains("predictor smoothed, 400 ticks"), "{sim}");
    let tail: f64 = sim
        .rsplit("tail tracking error ")
        .next()
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert!(tail < 0.2, "the custom run does not track: {tail}");
    let base = free_base().to_string();
    let net = run(&["launch", "--base-port", &base]);
    assert!(
        net.contains("networked rows 401, equal to sim bit for bit: true"),
        "{net}"
    );
}
