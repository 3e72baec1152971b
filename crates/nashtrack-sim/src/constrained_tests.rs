//! Constrained games in the simulator: every player's own strategy stays
//! in its own set, the shared constraints' violation settles to the
//! tracking error's level, and the tracking error settles well below its
//! start (docs/constraints.md).

use nashtrack_core::{Coordinator, LossPolicy, PlayerId, Row, RunFile, RunSpec};

use crate::faults::Fault;

use crate::Simulation;

const EXAMPLES: [(&str, &str, &str); 3] = [
    (
        "constrained.toml",
        include_str!("../../../examples/games/constrained.toml"),
        "eps = 0.1\nalpha = 0.3\ntau = 5\nq = 1\nticks = 1500\n",
    ),
    (
        "robots-arena.toml",
        include_str!("../../../examples/games/robots-arena.toml"),
        "eps = 0.05\ntau = 10\nq = 20\nticks = 1500\n",
    ),
    (
        "cournot-markets.toml",
        include_str!("../../../examples/games/cournot-markets.toml"),
        "eps = 0.02\nalpha = 0.3\ntau = 10\nq = 1\nsigma = 0.3\nzeta = 0.2\nticks = 400\n",
    ),
];

/// The validated spec of game file `name` (text `text`) with run-file
/// lines `run`.
fn spec_of(name: &str, text: &str, run: &str) -> nashtrack_core::RunSpec {
    RunFile::from_toml(&format!("game = \"{name}\"\n{run}"))
        .unwrap()
        .settings_with(&|_| Ok(text.to_string()))
        .unwrap()
        .validate()
        .unwrap()
}

fn rows_of(name: &str, text: &str, run: &str) -> (nashtrack_core::RunSpec, Vec<Row>) {
    let spec = spec_of(name, text, run);
    let mut sim = Simulation::new(&spec).unwrap().with_strategies(true);
    let mut rows = Vec::new();
    sim.run(&mut |r: &Row, _: &Coordinator| rows.push(r.clone()))
        .unwrap();
    (spec, rows)
}

/// Each example on a thread of its own (they are independent; the test
/// is the binary's longest).
#[test]
fn constrained_examples_stay_feasible_and_settle() {
    std::thread::scope(|scope| {
        for (name, text, run) in EXAMPLES {
            scope.spawn(move || example_stays_feasible_and_settles(name, text, run));
        }
    });
}

fn example_stays_feasible_and_settles(name: &str, text: &str, run: &str) {
    let (spec, rows) = rows_of(name, text, run);
    let shape = spec.game().shape();
    let (n, d) = (shape.len(), shape.dim);
    let cons = spec.game().constraints().unwrap();
    let mut stack = Vec::new();
    for r in &rows[1..] {
        let s = r.strategies.as_deref().unwrap();
        let own = &s[n..];
        for i in 0..shape.players {
            let x = &own[i * d..(i + 1) * d];
            for set in cons.local(PlayerId(i as u32)) {
                let gap = set.at(r.t, &mut stack).distance(x);
                assert!(
                    gap <= 1e-9,
                    "{name}: player {i} outside its set by {gap:e} at tick {}",
                    r.k
                );
            }
        }
        // The referee's x* is feasible.
        assert!(
            cons.violation(r.t, &s[..n], &mut stack) <= 1e-9,
            "{name} tick {}",
            r.k
        );
        assert!(r.violation.is_some());
    }
    let initial = rows[0].tracking_error;
    let tail = &rows[rows.len() / 2..];
    let tail_mean = tail.iter().map(|r| r.tracking_error).sum::<f64>() / tail.len() as f64;
    let tail_violation = tail
        .iter()
        .map(|r| r.violation.unwrap())
        .fold(0.0, f64::max);
    let tail_max = tail.iter().map(|r| r.tracking_error).fold(0.0, f64::max);
    assert!(
        tail_mean < 0.1 * initial,
        "{name}: tracking error {tail_mean:e} over the second half, from {initial:e}"
    );
    // The shared constraints are violated by the players' own
    // strategies at most at the tracking error's level.
    assert!(
        tail_violation <= tail_max,
        "{name}: violation {tail_violation:e} against tracking error {tail_max:e}"
    );
}

#[test]
fn watchers_are_shown_each_players_sets_in_the_plane() {
    let (name, text, _) = EXAMPLES[0];
    let spec = spec_of(name, text, "ticks = 3\n");
    let mut sets = Vec::new();
    Simulation::new(&spec)
        .unwrap()
        .run(&mut |r: &Row, c: &Coordinator| sets = c.snapshot(r).sets)
        .unwrap();
    use nashtrack_core::observe::PlaneSet;
    // A box for player 0, a disc for player 2, a halfspace for player 3,
    // at t = 0.3 (tick 3).
    assert_eq!(sets.len(), 3, "{sets:?}");
    let t: f64 = 3.0 * 0.1;
    assert_eq!(
        sets[0],
        PlaneSet::Box {
            player: 0,
            lo: [Some(-1.0), Some(-1.0)],
            hi: [Some(1.5 + 0.5 * (0.1 * t).sin()), Some(1.5)]
        }
    );
    assert!(matches!(sets[1], PlaneSet::Ball { player: 2, r, .. } if r == 1.0));
    assert!(matches!(sets[2], PlaneSet::Half { player: 3, a, .. } if a == [1.0, 1.0]));
}

#[test]
fn model_based_predictors_and_unstable_dual_steps_are_refused_for_constrained_games() {
    let (name, text, _) = EXAMPLES[0];
    let settings = |extra: &str| {
        RunFile::from_toml(&format!("game = \"{name}\"\n{extra}"))
            .unwrap()
            .settings_with(&|_| Ok(text.to_string()))
            .unwrap()
            .validate()
            .unwrap_err()
            .to_string()
    };
    let e = settings("predictor = \"newton:1\"\n");
    assert!(
        e.starts_with("invalid `predictor`: must be dpca, none or damped for a constrained game"),
        "{e}"
    );
    // Four players on a ring: lambda_N = 4.
    let e = settings("zeta = 0.3\n");
    assert!(
        e.starts_with("invalid `zeta`: must be below 1 / lambda_N"),
        "{e}"
    );
    let e = settings("sigma = 0.6\n");
    assert!(
        e.starts_with("invalid `sigma`: must be below 2 / lambda_N"),
        "{e}"
    );
    let e = settings("sigma = -1\n");
    assert!(
        e.starts_with("invalid `sigma`: must be a finite number > 0"),
        "{e}"
    );
}

/// Runs `spec` with `faults` under `--on-player-loss continue`: the rows
/// and the simulation, for its players' state at the end.
fn faulty_run(spec: &RunSpec, faults: &[Fault]) -> (Vec<Row>, Simulation) {
    let policy = LossPolicy::Continue {
        report_deadline: crate::REPORT_DEADLINE,
    };
    crate::faulty_rows(spec, faults, policy)
}

/// A player of a game with a shared constraint crashes and restarts: the
/// run completes, and after the rejoin the error comes back to the
/// fault-free run's level.
#[test]
fn a_crashed_player_of_a_constrained_game_rejoins_and_the_error_recovers() {
    let (name, text, run) = EXAMPLES[0];
    let (spec, clean) = rows_of(name, text, run);
    let faults = [
        Fault::Crash {
            player: PlayerId(1),
            at: 300,
        },
        Fault::Restart {
            player: PlayerId(1),
            at: 400,
        },
    ];
    let (rows, _) = faulty_run(&spec, &faults);
    assert_eq!(rows.len(), clean.len());
    let tail = |rows: &[Row]| {
        let t = &rows[rows.len() - 300..];
        t.iter().map(|r| r.tracking_error).sum::<f64>() / t.len() as f64
    };
    let (faulty, fault_free) = (tail(&rows), tail(&clean));
    assert!(
        faulty <= 1.5 * fault_free + 1e-3,
        "after the rejoin: {faulty:e} against {fault_free:e} without the crash"
    );
    assert!(rows[399].tracking_error > clean[399].tracking_error);
}

/// A player lost for good leaves the others' multipliers free: with its
/// frozen multiplier in their consensus, they would all be pulled onto it
/// and stop pricing the shared constraint.
#[test]
fn a_lost_player_does_not_pin_the_others_multipliers() {
    let (name, text, run) = EXAMPLES[0];
    let spec = spec_of(name, text, run);
    let faults = [Fault::Crash {
        player: PlayerId(1),
        at: 200,
    }];
    let (_, sim) = faulty_run(&spec, &faults);
    let lambda = |i: usize| sim.players()[i].multipliers()[0];
    let lost = lambda(1);
    let spread = [0, 2, 3]
        .iter()
        .map(|&i| (lambda(i) - lost).abs())
        .fold(0.0, f64::max);
    assert!(
        spread > 1e-3,
        "the live players' multipliers sit on the lost one's ({lost})"
    );
}

/// A constrained game's iterates are longer than its estimates (`[x,
/// lambda, z]`): the adversary's wrong-length iterates are wrong for that
/// length, its well-formed ones have it, and every hostile input is refused
/// with the rows unchanged. Before, a "wrong-length" iterate could be
/// drawn with exactly the iterate's length, and the player rightly took it
/// (issue 38: `sim --game constrained.toml --ticks 100 --q 1 --tau 3
/// --adversary 3` ended "a state machine accepted a hostile input").
#[test]
fn an_adversary_against_a_constrained_game_is_refused_and_changes_no_row() {
    for (name, text, run, seeds) in [
        (
            EXAMPLES[0].0,
            EXAMPLES[0].1,
            "ticks = 100\nq = 1\ntau = 3\n",
            0..6,
        ),
        // Local sets only: iterates are as long as estimates.
        (
            EXAMPLES[1].0,
            EXAMPLES[1].1,
            "ticks = 40\nq = 1\ntau = 2\n",
            0..2,
        ),
    ] {
        let spec = spec_of(name, text, run);
        let honest = crate::run_rows(&spec).unwrap();
        for seed in seeds {
            let mut sim = Simulation::new(&spec).unwrap().with_adversary(3.0, seed);
            let mut rows = Vec::new();
            sim.run(&mut |r: &Row, _: &Coordinator| rows.push(r.clone()))
                .unwrap_or_else(|e| panic!("{name}, seed {seed}: {e}"));
            assert_eq!(
                crate::row_bits(&rows),
                crate::row_bits(&honest),
                "{name}, seed {seed}"
            );
            let stats = sim.adversary_stats().unwrap();
            assert_eq!(stats.refused_total(), stats.sent, "{name}, seed {seed}");
            for reason in ["wrong dimension", "non-finite"] {
                assert!(
                    stats.refused.get(reason).copied().unwrap_or(0) > 0,
                    "{name}, seed {seed}: no {reason}: {stats:?}"
                );
            }
        }
    }
}
