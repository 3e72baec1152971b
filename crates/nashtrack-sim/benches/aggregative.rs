//! An aggregative game at scale (docs/aggregative.md): the simulator's
//! ticks per second at N players (d = 1, ring, tau = 1, boxes), its
//! exact referee included, against the vectorised numpy loop of the
//! players' iteration alone (`bench/numpy_aggregative.py`, no reference
//! solve), measured in the same run: three rounds of numpy then ours
//! under the same load, the table giving the medians.
//!
//! `cargo bench -p nashtrack-sim --bench aggregative` prints a markdown
//! table; `NASHTRACK_BENCH_PLAYERS=1000,100000` picks the sizes.
//! `NASHTRACK_BENCH_SWEEP=600` instead runs that many ticks at N = 10 ..
//! 100,000 and prints the tail error against N (docs/aggregative.md's
//! figure: `bench/aggregative_figure.py` draws it from this output).

use std::hint::black_box;
use std::process::Command;
use std::time::{Duration, Instant};

use nashtrack_core::settings::GameText;
use nashtrack_core::Settings;
use nashtrack_sim::Simulation;

const GAME: &str = include_str!("../../../examples/games/aggregative.toml");

/// The settings of `bench/numpy_aggregative.py`'s loop.
fn settings(players: usize, shared: bool) -> Settings {
    let mut text = GAME.replace("players = 1000", &format!("players = {players}"));
    if shared {
        text.push_str("[[shared]]\nb = \"N*(1.6 + 0.4*sin(0.02*t))\"\n[[shared.term]]\nplayers = \"all\"\na = [\"1\"]\n");
    }
    let mut s = Settings::paper();
    s.players = players;
    s.dim = 1;
    s.q = 5;
    s.eps = 0.1;
    s.alpha = 0.3;
    s.ticks = 1 << 20;
    s.game = Some(GameText {
        path: "aggregative.toml".into(),
        text,
        inputs: None,
        files: Vec::new(),
    });
    s
}

/// A simulation ready to time (warmed up by 10 ticks) and its set-up's
/// seconds.
fn ready(players: usize, shared: bool) -> (Simulation, f64) {
    let start = Instant::now();
    let spec = settings(players, shared)
        .validate()
        .expect("valid bench settings");
    let mut sim = Simulation::new(&spec).expect("sim");
    let setup = start.elapsed().as_secs_f64();
    for _ in 0..10 {
        black_box(sim.step().expect("tick"));
    }
    (sim, setup)
}

/// Median ticks per second of 3 timed runs of about `budget` each.
fn rate(sim: &mut Simulation, budget: Duration) -> f64 {
    let mut rates = Vec::new();
    for _ in 0..3 {
        let start = Instant::now();
        let mut n = 0u64;
        while start.elapsed() < budget || n < 3 {
            black_box(sim.step().expect("tick"));
            n += 1;
        }
        rates.push(n as f64 / start.elapsed().as_secs_f64());
    }
    median(rates)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn numpy(players: usize) -> Option<f64> {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../bench/numpy_aggregative.py"
    );
    let out = Command::new("python3")
        .args([
            script,
            "--players",
            &players.to_string(),
            "--seconds",
            "0.5",
        ])
        .env_remove("OPENBLAS_CORETYPE")
        .env_remove("OPENBLAS_L2_SIZE")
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

/// The tail (second half) tracking error's mean over the initial error,
/// and the tail's largest violation over the least budget (`1.2 N`).
fn sweep(ticks: u64) {
    println!("| N | budget | initial error | tail mean error | tail / initial | tail violation / least b | seconds |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for n in [10usize, 100, 1_000, 10_000, 100_000] {
        for shared in [false, true] {
            let start = Instant::now();
            let mut s = settings(n, shared);
            s.ticks = ticks;
            let spec = s.validate().expect("valid");
            let mut sim = Simulation::new(&spec).expect("sim");
            let mut rows = Vec::new();
            sim.run(
                &mut |r: &nashtrack_core::Row, _: &nashtrack_core::Coordinator| {
                    rows.push(r.clone())
                },
            )
            .expect("run");
            let tail = &rows[rows.len() / 2..];
            let mean = tail.iter().map(|r| r.tracking_error).sum::<f64>() / tail.len() as f64;
            let viol = tail.iter().filter_map(|r| r.violation).fold(0.0, f64::max);
            let v = match shared {
                true => format!("{:.2e}", viol / (1.2 * n as f64)),
                false => "-".into(),
            };
            println!(
                "| {n} | {} | {:.4e} | {mean:.4e} | {:.4e} | {v} | {:.1} |",
                if shared { "yes" } else { "no" },
                rows[0].tracking_error,
                mean / rows[0].tracking_error,
                start.elapsed().as_secs_f64()
            );
        }
    }
}

fn main() {
    if let Some(ticks) = std::env::var("NASHTRACK_BENCH_SWEEP")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        return sweep(ticks);
    }
    let sizes: Vec<usize> = std::env::var("NASHTRACK_BENCH_PLAYERS")
        .ok()
        .map(|v| v.split(',').filter_map(|n| n.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![1_000, 10_000, 100_000]);
    println!("| N | shared budget | set-up s | nashtrack ticks/s (referee included) | numpy ticks/s (players only) | nashtrack / numpy |");
    println!("| --- | --- | --- | --- | --- | --- |");
    for &n in &sizes {
        // Three rounds, each timing numpy, then both runs of ours right
        // after it: each ratio is of numbers taken under the same load,
        // and the table gives the medians (the ratio's of the rounds').
        let mut cases = [ready(n, false), ready(n, true)];
        let (mut np, mut ours, mut ratios) = (Vec::new(), [vec![], vec![]], [vec![], vec![]]);
        for _ in 0..3 {
            let p = numpy(n);
            for (c, (sim, _)) in cases.iter_mut().enumerate() {
                let r = rate(sim, Duration::from_millis(500));
                ours[c].push(r);
                if let Some(p) = p {
                    ratios[c].push(r / p);
                }
            }
            np.extend(p);
        }
        for (c, shared) in [false, true].into_iter().enumerate() {
            let ratio = match ratios[c].is_empty() {
                true => "-".into(),
                false => format!("{:.2}x", median(ratios[c].clone())),
            };
            let npf = match np.is_empty() {
                true => "-".into(),
                false => format!("{:.1}", median(np.clone())),
            };
            println!(
                "| {n} | {} | {:.2} | {:.1} | {npf} | {ratio} |",
                if shared { "yes" } else { "no" },
                cases[c].1,
                median(ours[c].clone())
            );
        }
    }
}
