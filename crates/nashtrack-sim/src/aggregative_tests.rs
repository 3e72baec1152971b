//! Aggregative games in the simulator (docs/aggregative.md): the trackers
//! keep the mean of the strategies exactly (up to rounding), the tail
//! error settles below 1 % of the initial with and without a budget, and
//! the budget's tail violation stays below 1 % of it.

use nashtrack_core::{Coordinator, Row, RunFile, RunSpec};

use crate::Simulation;

const GAME: &str = include_str!("../../../examples/games/aggregative.toml");
const EV: &str = include_str!("../../../examples/games/ev-charging.toml");
const FLEET: &str = include_str!("../../../examples/games/ev-fleet.csv");
const BASE: &str = include_str!("../../../examples/inputs/ev-base-load.csv");

const BUDGET: &str = "[[shared]]\nb = \"N*(1.6 + 0.4*sin(0.02*t))\"\n[[shared.term]]\nplayers = \"all\"\na = [\"1\"]\n";

fn spec_of(text: &str, run: &str) -> RunSpec {
    RunFile::from_toml(&format!("game = \"g.toml\"\n{run}"))
        .unwrap()
        .settings_with(&|name| match name {
            "g.toml" => Ok(text.to_string()),
            "ev-fleet.csv" => Ok(FLEET.to_string()),
            "ev-base-load.csv" => Ok(BASE.to_string()),
            other => Err(format!("no {other}")),
        })
        .unwrap()
        .validate()
        .unwrap()
}

fn game(players: usize, budget: bool) -> String {
    let mut text = GAME.replace("players = 1000", &format!("players = {players}"));
    if budget {
        text.push_str(BUDGET);
    }
    text
}

/// Rows, and the largest `|mean_i s_i - mean_i x_i|` over every tick.
fn run(spec: &RunSpec) -> (Vec<Row>, f64) {
    let mut sim = Simulation::new(spec).unwrap();
    let mut rows = Vec::new();
    let mut drift: f64 = 0.0;
    let n = spec.settings().players;
    sim.run(&mut |r: &Row, c: &Coordinator| {
        let reports = c.reports();
        let (mut x, mut s) = (0.0, 0.0);
        for p in reports.chunks_exact(2) {
            x += p[0];
            s += p[1];
        }
        drift = drift.max((x - s).abs() / n as f64);
        rows.push(r.clone());
    })
    .unwrap();
    (rows, drift)
}

fn tail_mean(rows: &[Row]) -> f64 {
    let tail = &rows[rows.len() / 2..];
    tail.iter().map(|r| r.tracking_error).sum::<f64>() / tail.len() as f64
}

#[test]
fn the_trackers_keep_the_mean_of_the_strategies() {
    for budget in [false, true] {
        for predictor in ["dpca", "none", "damped:0.5"] {
            let spec = spec_of(
                &game(40, budget),
                &format!(
                    "eps = 0.1\nalpha = 0.3\nq = 3\nticks = 100\npredictor = \"{predictor}\"\n"
                ),
            );
            let (_, drift) = run(&spec);
            assert!(
                drift < 1e-12,
                "{predictor}, budget {budget}: drift {drift:e}"
            );
        }
    }
}

#[test]
fn the_tail_error_settles_below_one_percent_with_and_without_a_budget() {
    for budget in [false, true] {
        let spec = spec_of(
            &game(100, budget),
            "eps = 0.1\nalpha = 0.3\nq = 5\nticks = 600\n",
        );
        let (rows, _) = run(&spec);
        let ratio = tail_mean(&rows) / rows[0].tracking_error;
        assert!(ratio < 0.01, "budget {budget}: tail / initial = {ratio}");
        if budget {
            // b = N (1.6 + 0.4 sin(0.02 t)) >= 1.2 N.
            let worst = rows[rows.len() / 2..]
                .iter()
                .map(|r| r.violation.unwrap())
                .fold(0.0, f64::max);
            assert!(worst < 0.01 * 1.2 * 100.0, "violation {worst}");
        }
    }
}

#[test]
fn the_ev_example_runs_from_its_csv_fleet_within_its_budget() {
    let spec = spec_of(
        EV,
        "eps = 1.0\nalpha = 0.3\nq = 5\ntau = 3\nsigma = 0.45\nzeta = 0.2\nticks = 480\n",
    );
    let (rows, drift) = run(&spec);
    assert!(drift < 1e-12, "{drift:e}");
    let tail = &rows[240..];
    let worst = tail
        .iter()
        .map(|r| r.violation.unwrap())
        .fold(0.0, f64::max);
    // The feeder's budget is at least 2 kW per vehicle: 200 kW.
    assert!(worst < 0.01 * 200.0, "violation {worst}");
    assert!(tail_mean(&rows) < 0.1 * rows[0].tracking_error);
}

/// Two dimensions, two cost templates, boxes for some players only, two
/// budgets, one of them with rows that change with time (the load
/// trackers' shift) and a third player range with no term at all.
const TWO_D: &str = r#"
players = 40
dim = 2
aggregative = true
[params]
p = 3.0
[player_params]
c = "1 + 0.5*cos(i)"
w = "0.2 + 0.1*sin(2*i)"
[init]
low = 0.0
high = 1.0
[[cost]]
players = "0..20"
J = "0.5*c*(x_0^2 + x_1^2) + w*x_0*x_1 - x_0*(p - s_0 - 0.3*s_1 + sin(0.2*t)) - x_1*(p - s_1 - 0.2*s_0)"
[[cost]]
players = "20..40"
J = "0.5*(c + 0.5)*(x_0^2 + x_1^2) + 0.1*x_0^4 - x_0*(p - s_0) - x_1*(p + cos(0.1*t) - s_1 - 0.1*s_0)"
[[local]]
players = "0..30"
low = ["0", "-1"]
high = ["1.5 + 0.2*sin(0.1*t + i)", "2"]
[[shared]]
b = "N*(0.9 + 0.2*sin(0.05*t))"
[[shared.term]]
players = "all"
a = ["1", "0"]
[[shared]]
b = "N*1.0"
[[shared.term]]
players = "0..=9, 30..35"
a = ["0.5", "1"]
[[shared.term]]
players = "10..30"
a = ["0.2 + 0.01*i + 0.1*sin(0.3*t)", "0.8"]
"#;

/// Every row's bits, the last reports' bits and how the run ended.
type Bits = (Vec<[u64; 5]>, Vec<u64>, Option<String>);

fn bits(mut sim: Simulation) -> Bits {
    let mut rows = Vec::new();
    let mut last = Vec::new();
    let end = sim.run(&mut |r: &Row, c: &Coordinator| {
        rows.push([
            r.k,
            r.t.to_bits(),
            r.tracking_error.to_bits(),
            r.consensus_error.to_bits(),
            r.violation.map_or(0, f64::to_bits),
        ]);
        last = c.reports().iter().map(|v| v.to_bits()).collect();
    });
    (rows, last, end.err().map(|e| e.to_string()))
}

#[test]
fn the_block_of_players_computes_what_their_machines_compute_bit_for_bit() {
    let mut cases = Vec::new();
    for predictor in ["dpca", "none", "damped:0.5"] {
        for (tau, every) in [(1, 1), (3, 4)] {
            for text in [game(30, false), game(30, true), TWO_D.to_string()] {
                let run = format!(
                    "eps = 0.1\nalpha = 0.3\nq = 3\ntau = {tau}\nreport_every = {every}\nticks = 60\npredictor = \"{predictor}\"\n"
                );
                cases.push((text, run));
            }
        }
    }
    cases.push((
        EV.to_string(),
        "eps = 1.0\nalpha = 0.3\nq = 5\ntau = 3\nsigma = 0.45\nzeta = 0.2\nticks = 120\n".into(),
    ));
    // The recorded base load: an input every cost and the budget read.
    cases.push((
        EV.to_string(),
        "inputs = \"ev-base-load.csv\"\neps = 1.0\nalpha = 0.3\nq = 5\ntau = 3\nsigma = 0.45\nzeta = 0.2\nticks = 120\n".into(),
    ));
    for (text, run) in cases {
        let spec = spec_of(&text, &run);
        let block = Simulation::new(&spec).unwrap();
        assert!(block.is_block(), "{run}");
        let machines = Simulation::new(&spec).unwrap().machines();
        assert!(!machines.is_block());
        let (a, b) = (bits(block), bits(machines));
        assert!(a.0.len() > 10 && a.2.is_none(), "{run}: {:?}", a.2);
        assert_eq!(a, b, "{run}\n{text}");
    }
}

mod block_property {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

        /// Over graphs (weights included), sizes, steps, predictors,
        /// seeds, budgets and report cadences drawn from their whole
        /// ranges, the block and the machines agree to the bit.
        #[test]
        fn the_block_equals_the_machines_on_any_run(
            players in 2usize..24,
            graph in 0usize..5,
            tau in 1u32..4,
            q in 1usize..6,
            predictor in 0usize..3,
            eps in 0.01f64..0.3,
            alpha in 0.05f64..0.3,
            seed in 0u64..1_000_000,
            budget in any::<bool>(),
            two_d in any::<bool>(),
            every in 1u64..4,
        ) {
            let graph = match graph {
                0 => "ring".to_string(),
                1 => "path".to_string(),
                2 => "star".to_string(),
                3 => "complete".to_string(),
                // A custom graph: a path with a chord, uneven weights.
                _ => {
                    let mut e: Vec<String> = (1..players).map(|i| format!("{}-{i}:{}", i - 1, 0.5 + 0.1 * i as f64)).collect();
                    if players > 2 {
                        e.push(format!("0-{}:0.3", players - 1));
                    }
                    format!("edges:{}", e.join(","))
                }
            };
            let predictor = ["dpca", "none", "damped:0.7"][predictor];
            let text = match two_d {
                true => TWO_D.to_string(),
                false => game(players, budget),
            };
            let run = format!(
                "eps = {eps}\nalpha = {alpha}\nq = {q}\ntau = {tau}\nticks = 25\nseed = {seed}\npredictor = \"{predictor}\"\ngraph = \"{graph}\"\nreport_every = {every}\n"
            );
            // The 2-D game has 40 players: a custom graph of another size
            // does not fit it.
            let run = match two_d && graph.starts_with("edges:") {
                true => run.replace(&format!("graph = \"{graph}\"\n"), ""),
                false => run,
            };
            let spec = spec_of(&text, &run);
            let block = Simulation::new(&spec).unwrap();
            prop_assert!(block.is_block());
            let machines = Simulation::new(&spec).unwrap().machines();
            let (mut a, mut b) = (bits(block), bits(machines));
            // Which of several players diverging in one tick is named
            // first is the driver's order, and so is the step when they
            // diverge at different steps (the block runs every player's
            // step 0 before any step 1: it names the lowest id of the
            // earliest step; the machines in lockstep run each player's
            // steps as its iterates come, in id order; over a network,
            // whichever message comes first): the rows and the tick must
            // agree.
            for e in [&mut a.2, &mut b.2].into_iter().flatten() {
                if let Some(at) = e.find("'s estimate diverged") {
                    let tail = &e[at..];
                    *e = match tail.find(", step") {
                        Some(step) => tail[..step].to_string(),
                        None => tail.to_string(),
                    };
                }
            }
            prop_assert_eq!(a, b, "{}", run);
        }
    }
}

#[test]
fn the_ev_base_load_is_an_input_read_from_a_recording_or_its_default() {
    let run = "eps = 1.0\nalpha = 0.3\nq = 5\ntau = 3\nsigma = 0.45\nzeta = 0.2\nticks = 480\n";
    let recorded = spec_of(EV, &format!("inputs = \"ev-base-load.csv\"\n{run}"));
    let default = spec_of(EV, run);
    let rows = |spec: &RunSpec| run_rows_of(spec);
    let (a, b) = (rows(&recorded), rows(&default));
    // Each row carries the input's value: the recording's at t, or the
    // default profile's.
    let rec = nashtrack_core::inputs::Recording::parse("ev-base-load.csv", BASE).unwrap();
    for r in a.iter().step_by(37) {
        let v = r.inputs.as_deref().unwrap()[0];
        assert_eq!(v.to_bits(), rec.at(0, r.t).to_bits(), "t = {}", r.t);
    }
    for r in b.iter().step_by(37) {
        let v = r.inputs.as_deref().unwrap()[0];
        let want = 8.0 + 4.0 * (2.0 * std::f64::consts::PI * (r.t - 12.0) / 24.0).sin();
        assert!((v - want).abs() < 1e-12, "t = {}: {v} vs {want}", r.t);
    }
    // The recorded day differs from the profile, and the players follow
    // it (measured: a tail error of 3.2 % of the initial, a tail
    // violation of 3.8 % of the least budget, N (14 - 12.97) = 103 kW;
    // 1.8 % and 0.35 % on the smooth default profile).
    assert!(a
        .iter()
        .zip(&b)
        .any(|(p, q)| p.tracking_error != q.tracking_error));
    assert!(
        tail_mean(&a) < 0.05 * a[0].tracking_error,
        "{}",
        tail_mean(&a)
    );
    let peak = a
        .iter()
        .map(|r| r.inputs.as_deref().unwrap()[0])
        .fold(0.0, f64::max);
    let least = recorded.settings().players as f64 * (14.0 - peak);
    let worst = a[240..]
        .iter()
        .map(|r| r.violation.unwrap())
        .fold(0.0, f64::max);
    assert!(
        worst < 0.05 * least,
        "violation {worst} of a budget of {least}"
    );
}

fn run_rows_of(spec: &RunSpec) -> Vec<Row> {
    crate::run_rows(spec).unwrap()
}

#[test]
fn watchers_see_the_aggregate_and_eight_sampled_players() {
    let spec = spec_of(
        &game(40, true),
        "eps = 0.1\nalpha = 0.3\nq = 3\nticks = 30\n",
    );
    let mut sim = Simulation::new(&spec).unwrap();
    let mut seen = 0;
    sim.run(&mut |r: &Row, c: &Coordinator| {
        let a = c.snapshot(r).aggregate.expect("an aggregative run");
        let reports = c.reports();
        let mean = reports.chunks_exact(2).map(|p| p[0]).sum::<f64>() / 40.0;
        let target = c.reference().iter().sum::<f64>() / 40.0;
        assert!((a.mean[0] - mean).abs() < 1e-12 && (a.target[0] - target).abs() < 1e-12);
        let spread = reports
            .chunks_exact(2)
            .map(|p| (p[1] - a.mean[0]).abs())
            .fold(0.0, f64::max);
        assert!((a.spread - spread).abs() < 1e-12);
        assert_eq!(a.sample, [0, 5, 10, 15, 20, 25, 30, 35]);
        for (j, &i) in a.sample.iter().enumerate() {
            assert_eq!(a.own[j], reports[2 * i as usize]);
            assert_eq!(a.star[j], c.reference()[i as usize]);
        }
        assert!(a.is_sane(Some(40)));
        seen += 1;
    })
    .unwrap();
    assert_eq!(seen, 31);
}
