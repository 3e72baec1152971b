//! Simulator throughput, with its baselines measured in the same run:
//! a memory-bandwidth probe (large slice copy) and, when numpy is
//! installed, the vectorised numpy tick of `bench/numpy_tick.py`.
//!
//! `cargo bench -p nashtrack-sim --bench ticks` prints a markdown table.

use std::hint::black_box;
use std::process::Command;
use std::time::{Duration, Instant};

use nashtrack_core::games::ScenarioKind;
use nashtrack_core::Settings;
use nashtrack_sim::Simulation;

struct Case {
    name: &'static str,
    scenario: ScenarioKind,
    players: usize,
    dim: usize,
    q: usize,
}

/// Median ticks per second over `reps` timed runs of about `budget` each.
fn ticks_per_second(c: &Case, budget: Duration, reps: usize) -> f64 {
    let mut s = Settings::paper();
    s.scenario = c.scenario;
    s.players = c.players;
    s.dim = c.dim;
    s.q = c.q;
    rate_of(s, c.q, budget, reps)
}

/// The paper's robots example written as a game file.
const ROBOTS_FILE: &str = include_str!("../../../examples/games/robots.toml");

/// Median ticks per second of `s` (any game) after `warm` ticks.
fn rate_of(mut s: Settings, warm: usize, budget: Duration, reps: usize) -> f64 {
    s.ticks = 1 << 22;
    let spec = s.validate().expect("valid bench settings");
    let c = Case {
        name: "",
        scenario: s.scenario,
        players: s.players,
        dim: s.dim,
        q: warm,
    };
    let mut sim = Simulation::new(&spec).expect("sim");
    for _ in 0..(c.q + 10) {
        sim.step().expect("tick");
    }
    let mut rates = Vec::new();
    for _ in 0..reps {
        let start = Instant::now();
        let mut n = 0u64;
        while start.elapsed() < budget {
            for _ in 0..64 {
                black_box(sim.step().expect("tick"));
            }
            n += 64;
        }
        rates.push(n as f64 / start.elapsed().as_secs_f64());
    }
    rates.sort_by(f64::total_cmp);
    rates[reps / 2]
}

/// Bytes a tick must move to and from memory at least once (see
/// docs/benchmarks.md): per player its rows of Q, its estimate and the
/// next iterate (read and written), the new history slot and x_{k-q}, two
/// inbox slots per neighbour (written on delivery, read by the step), its
/// report slot at the coordinator (written, read twice); plus one pass over
/// the referee's LU factors.
fn compulsory_bytes(players: usize, dim: usize, degree: usize) -> f64 {
    let n = (players * dim) as f64;
    let per_player = 8.0 * dim as f64 * n + 8.0 * n * (2.0 + 2.0 + 2.0 + 2.0 * degree as f64 + 3.0);
    players as f64 * per_player + 8.0 * n * n
}

/// Sustained copy bandwidth (read + write bytes per second), median of 5.
fn copy_bandwidth() -> f64 {
    let len = 32 << 20; // 32 Mi f64 = 256 MiB per buffer
    let src = vec![1.0f64; len];
    let mut dst = vec![0.0f64; len];
    let mut rates = Vec::new();
    for _ in 0..5 {
        let start = Instant::now();
        dst.copy_from_slice(black_box(&src));
        black_box(&dst);
        rates.push(2.0 * 8.0 * len as f64 / start.elapsed().as_secs_f64());
    }
    rates.sort_by(f64::total_cmp);
    rates[2]
}

fn numpy(c: &Case) -> Option<f64> {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../bench/numpy_tick.py");
    let scenario = c.scenario.name();
    let out = Command::new("python3")
        .args([
            script,
            "--scenario",
            scenario,
            "--players",
            &c.players.to_string(),
            "--dim",
            &c.dim.to_string(),
            "--q",
            &c.q.to_string(),
        ])
        .env_remove("OPENBLAS_CORETYPE")
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!(
            "numpy baseline skipped: {}",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
        );
        return None;
    }
    String::from_utf8_lossy(&out.stdout).trim().parse().ok()
}

/// `NASHTRACK_BENCH_PROFILE=N`: only N ticks of the paper's case after
/// its warm-up, untimed, for an instruction count
/// (`valgrind --tool=callgrind`; the difference of two N gives a tick).
fn profile(ticks: u64) {
    let mut s = Settings::paper();
    s.ticks = 1 << 22;
    let spec = s.validate().expect("valid bench settings");
    let mut sim = Simulation::new(&spec).expect("sim");
    for _ in 0..(410 + ticks) {
        black_box(sim.step().expect("tick"));
    }
}

fn main() {
    if let Some(n) = std::env::var("NASHTRACK_BENCH_PROFILE")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        return profile(n);
    }
    let cases = [
        Case {
            name: "robots N=5 d=2 (paper)",
            scenario: ScenarioKind::Robots,
            players: 5,
            dim: 2,
            q: 400,
        },
        Case {
            name: "quadratic N=100 d=1",
            scenario: ScenarioKind::Quadratic,
            players: 100,
            dim: 1,
            q: 5,
        },
        Case {
            name: "quadratic N=1000 d=1",
            scenario: ScenarioKind::Quadratic,
            players: 1000,
            dim: 1,
            q: 5,
        },
    ];
    let bw = copy_bandwidth();
    println!(
        "memory copy bandwidth (same run): {:.2} GB/s (read + write)\n",
        bw / 1e9
    );
    println!("| case | nashtrack ticks/s | numpy ticks/s | nashtrack / numpy | compulsory MB/tick | bandwidth bound ticks/s | measured / bound |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for c in &cases {
        let budget = Duration::from_millis(if c.players >= 1000 { 1500 } else { 400 });
        let rate = ticks_per_second(c, budget, 5);
        let np = numpy(c);
        let bytes = compulsory_bytes(c.players, c.dim, 2);
        let bound = bw / bytes;
        println!(
            "| {} | {:.0} | {} | {} | {:.3} | {:.0} | {:.2} |",
            c.name,
            rate,
            np.map(|v| format!("{v:.0}"))
                .unwrap_or_else(|| "n/a".into()),
            np.map(|v| format!("{:.1}x", rate / v))
                .unwrap_or_else(|| "n/a".into()),
            bytes / 1e6,
            bound,
            rate / bound
        );
    }
    // A game file against the compiled game it writes out, same run.
    let compiled = rate_of(Settings::paper(), 410, Duration::from_millis(400), 5);
    let mut file = Settings::paper();
    file.game = Some(nashtrack_core::settings::GameText {
        path: "examples/games/robots.toml".into(),
        text: ROBOTS_FILE.into(),
        inputs: None,
        files: Vec::new(),
    });
    let from_file = rate_of(file, 410, Duration::from_millis(400), 5);
    println!("\n| robots N=5 d=2 (paper) | ticks/s |\n| --- | --- |");
    println!("| compiled (`--scenario robots`) | {compiled:.0} |");
    println!("| game file (`--game examples/games/robots.toml`) | {from_file:.0} |");
    println!("| compiled / file | {:.2}x |", compiled / from_file);
}
