//! The simulator's tests: lockstep equals the theory, faults, injection.

use std::sync::Arc;

use nashtrack_core::game::Frozen;
use nashtrack_core::games::ScenarioKind;
use nashtrack_core::graph::GraphKind;
use nashtrack_core::predictor::PredictorKind;
use nashtrack_core::theory;
use nashtrack_core::Settings;

use super::*;

fn tail_mean(rows: &[Row]) -> f64 {
    let tail = &rows[rows.len() / 2..];
    tail.iter().map(|r| r.tracking_error).sum::<f64>() / tail.len() as f64
}

#[test]
fn same_settings_same_bits() {
    for scenario in ScenarioKind::ALL {
        let mut s = Settings::paper();
        s.scenario = scenario;
        s.players = 6;
        s.dim = scenario.fixed_dim().unwrap_or(2);
        s.ticks = 200;
        s.q = 7;
        s.seed = 42;
        let spec = s.validate().unwrap();
        let a = run_rows(&spec).unwrap();
        let b = run_rows(&s.validate().unwrap()).unwrap();
        assert_eq!(a.len(), 201);
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.tracking_error.to_bits(), y.tracking_error.to_bits());
            assert_eq!(x.consensus_error.to_bits(), y.consensus_error.to_bits());
        }
    }
}

/// `--report-every M`: the rows written are the every-tick run's at ticks
/// `0, M, 2M, ...` and the last, to the bit (reports are not read by the
/// algorithm), for a plain and a constrained game with every column;
/// a run ending on a multiple of M writes its last row once.
#[test]
fn a_report_cadence_writes_the_every_tick_rows_at_its_ticks_bit_for_bit() {
    let arena = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/games/robots-arena.toml"
    ))
    .unwrap();
    for (game, ticks) in [(None, 103), (None, 98), (Some(arena), 60)] {
        let mut s = Settings::paper();
        s.ticks = ticks;
        s.q = 20;
        s.game = game.map(|text| nashtrack_core::settings::GameText {
            path: "robots-arena.toml".into(),
            text,
            inputs: None,
            files: Vec::new(),
        });
        let rows_of = |s: &Settings| {
            let mut sim = Simulation::new(&s.validate().unwrap())
                .unwrap()
                .with_strategies(true);
            let mut rows = Vec::new();
            sim.run(&mut |r: &Row, _: &Coordinator| rows.push(r.clone()))
                .unwrap();
            rows
        };
        let every = rows_of(&s);
        s.policy.report_every = 7;
        let rows = rows_of(&s);
        let want: Vec<&Row> = every
            .iter()
            .filter(|r| r.k % 7 == 0 || r.k == ticks)
            .collect();
        assert_eq!(rows.len(), want.len(), "ticks {ticks}");
        assert_eq!(rows.last().unwrap().k, ticks);
        for (a, b) in rows.iter().zip(want) {
            assert!(a.written);
            assert_eq!(a.k, b.k);
            assert_eq!(
                row_bits(std::slice::from_ref(a)),
                row_bits(std::slice::from_ref(b))
            );
            assert_eq!(a.strategies, b.strategies);
            assert_eq!(a.violation.map(f64::to_bits), b.violation.map(f64::to_bits));
        }
    }
}

/// Costs frozen in time, no predictor: Lemma 3 says every tick shrinks
/// the error by at least rho^tau. Check the measured rate is below 1 and
/// below the bound, on the paper's robots and on another graph.
#[test]
fn static_case_converges_linearly_within_lemma_3() {
    for (graph, tau) in [(GraphKind::Ring, 1u32), (GraphKind::Complete, 3)] {
        let mut s = Settings::paper();
        s.predictor = PredictorKind::None;
        s.graph = graph.clone();
        s.tau = tau;
        s.eps = 0.05;
        s.ticks = 4000;
        let spec = s.validate().unwrap();
        let rho_tau = theory::analyse(&spec).unwrap().rho_tau().unwrap();
        let frozen = Frozen::new(spec.game().clone(), 3.0).unwrap();
        let spec = spec.wrap_game(|_| Arc::new(frozen)).unwrap();
        let rows = run_rows(&spec).unwrap();
        let mut worst: f64 = 0.0;
        for w in rows.windows(2) {
            worst = worst.max(w[1].tracking_error / w[0].tracking_error);
        }
        let e = |k: usize| rows[k].tracking_error;
        let measured = (e(4000) / e(2000)).powf(1.0 / 2000.0);
        assert!(measured < 1.0, "{graph:?}: rate {measured}");
        assert!(
            worst <= rho_tau + 1e-12,
            "{graph:?}: worst one-tick ratio {worst} > rho^tau {rho_tau}"
        );
        assert!(e(4000) < 1e-2 * e(0), "{graph:?}: {} -> {}", e(0), e(4000));
    }
}

/// The error-versus-h law: with a predictor the steady tracking error
/// shrinks like h^2, without one like h. Regime: robots, alpha = 0.05,
/// eps = 0.05, tau = 100, q = 1 (prediction from the last two
/// iterates), horizon 200 s, h from 0.2 down to 0.025.
#[test]
fn error_scales_like_h_squared_with_prediction_and_h_without() {
    let hs = [0.2, 0.1, 0.05, 0.025];
    let slope = |predictor: PredictorKind| {
        let errs: Vec<f64> = hs
            .iter()
            .map(|&h| {
                let mut s = Settings::paper();
                s.eps = 0.05;
                s.tau = 100;
                s.q = 1;
                s.h = h;
                s.ticks = (200.0 / h) as u64;
                s.predictor = predictor;
                tail_mean(&run_rows(&s.validate().unwrap()).unwrap())
            })
            .collect();
        // Least-squares slope of log(err) against log(h).
        let xs: Vec<f64> = hs.iter().map(|h: &f64| h.ln()).collect();
        let ys: Vec<f64> = errs.iter().map(|e| e.ln()).collect();
        let (mx, my) = (xs.iter().sum::<f64>() / 4.0, ys.iter().sum::<f64>() / 4.0);
        let num: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
        let den: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
        (num / den, errs)
    };
    let (with, e1) = slope(PredictorKind::Dpca);
    let (without, e0) = slope(PredictorKind::None);
    eprintln!("slopes: dpca {with:.3} {e1:?}, none {without:.3} {e0:?}");
    assert!(
        (with - 2.0).abs() < 0.25,
        "dpca slope {with}, errors {e1:?}"
    );
    assert!(
        (without - 1.0).abs() < 0.25,
        "no-predictor slope {without}, errors {e0:?}"
    );
    assert!(
        e1.iter().zip(&e0).all(|(a, b)| a < b),
        "dpca {e1:?} vs none {e0:?}"
    );
}

/// The model-based predictor's law: with the velocity of `x*` tracked
/// exactly (an affine game, one relay round), the lag a correction
/// leaves is gone and the tail error falls like h^2 (the local
/// differences of the ratios approach 4 as h halves), and it is lower
/// than DPCA's at the same exchanges per tick. Regime: robots, eps =
/// 0.5, 300 s, h from 0.05 down to 0.0125.
#[test]
fn the_velocity_tracker_s_error_scales_like_h_squared_and_beats_dpca() {
    let run = |predictor: PredictorKind, tau: u32, h: f64| {
        let mut s = Settings::paper();
        s.eps = 0.5;
        s.q = 1;
        s.tau = tau;
        s.h = h;
        s.ticks = (300.0 / h) as u64;
        s.predictor = predictor;
        tail_mean(&run_rows(&s.validate().unwrap()).unwrap())
    };
    let newton = PredictorKind::Newton { rounds: 1 };
    let errs: Vec<f64> = [0.05, 0.025, 0.0125]
        .iter()
        .map(|&h| run(newton, 1, h))
        .collect();
    let ratios: Vec<f64> = errs.windows(2).map(|w| w[0] / w[1]).collect();
    eprintln!("newton:1 errors {errs:?}, ratios {ratios:?}");
    assert!(
        ratios.iter().all(|r| (3.5..4.5).contains(r)),
        "ratios {ratios:?} of {errs:?}"
    );
    // Two exchanges per tick each: one round and one correction step
    // against two correction steps.
    let dpca = run(PredictorKind::Dpca, 2, 0.05);
    assert!(errs[0] < 0.5 * dpca, "newton:1 {} vs dpca {dpca}", errs[0]);
}

fn lossy_rows(spec: &RunSpec, faults: LinkFaults) -> (Vec<Row>, LinkStats, u64) {
    let mut sim = Simulation::with_faults(spec, faults).unwrap();
    let mut rows = Vec::new();
    sim.run(&mut |r: &Row, _: &Coordinator| rows.push(r.clone()))
        .unwrap();
    let degraded = sim.players().iter().map(|p| p.degraded_steps()).sum();
    (rows, sim.link_stats(), degraded)
}

fn own_settings() -> Settings {
    let mut s = Settings::paper();
    s.eps = 0.05;
    s.tau = 10;
    s.q = 20;
    s.ticks = 1000;
    s
}

#[test]
fn fault_free_links_give_the_lossless_bits() {
    let spec = own_settings().validate().unwrap();
    let clean = run_rows(&spec).unwrap();
    let (rows, stats, degraded) = lossy_rows(
        &spec,
        LinkFaults {
            drop: 0.0,
            late: 0.0,
            delay: 1,
            seed: 9,
        },
    );
    assert_eq!(degraded, 0);
    assert_eq!(stats.dropped + stats.delayed + stats.deadlines, 0);
    assert!(rows
        .iter()
        .zip(&clean)
        .all(|(a, b)| a.tracking_error.to_bits() == b.tracking_error.to_bits()));
}

/// Drops and delays degrade tracking gracefully: the run completes,
/// consensus and tracking stay bounded, the damage grows with the loss
/// rate, and the same fault seed gives the same bits.
#[test]
fn lossy_links_degrade_gracefully_and_deterministically() {
    let spec = own_settings().validate().unwrap();
    let clean = tail_mean(&run_rows(&spec).unwrap());
    let mut last = clean;
    for drop in [0.05, 0.2, 0.5] {
        let f = LinkFaults {
            drop,
            late: 0.1,
            delay: 2,
            seed: 3,
        };
        let (rows, stats, degraded) = lossy_rows(&spec, f);
        let (again, _, _) = lossy_rows(&spec, f);
        assert_eq!(rows.len(), 1001);
        assert!(
            rows.iter()
                .zip(&again)
                .all(|(a, b)| a.tracking_error.to_bits() == b.tracking_error.to_bits()),
            "same seed, same bits"
        );
        let lost = stats.dropped as f64 / stats.sent as f64;
        assert!((lost - drop).abs() < 0.02, "drop rate {lost} vs {drop}");
        assert!(
            stats.delayed > 0 && stats.arrived_stale > 0 && degraded > 0,
            "{stats:?}"
        );
        let tail = tail_mean(&rows);
        let cons = rows[800..]
            .iter()
            .map(|r| r.consensus_error)
            .fold(0.0, f64::max);
        eprintln!("drop {drop}: tail error {tail:.4} (lossless {clean:.4}), consensus {cons:.4}, {stats:?}, degraded steps {degraded}");
        assert!(
            tail.is_finite() && tail < 20.0 * clean,
            "drop {drop}: {tail} vs lossless {clean}"
        );
        assert!(
            cons < 0.05 * rows[0].consensus_error,
            "drop {drop}: consensus {cons}"
        );
        assert!(
            tail >= last * 0.9,
            "damage should not shrink as losses grow: {tail} after {last}"
        );
        last = tail;
    }
}

/// The fault path of the networked runtime, replayed: settings of the
/// networked rejoin test (docs/reliability.md).
fn rejoin_spec() -> RunSpec {
    let mut s = nashtrack_core::Settings::paper();
    s.eps = 0.05;
    s.tau = 10;
    s.q = 20;
    s.ticks = 3000;
    s.validate().unwrap()
}

const CONTINUE: LossPolicy = nashtrack_core::policy::CONTINUE;

/// The first tick from which the error stays within 1.5x (plus 0.05) of
/// the fault-free run's until the end (the networked test's bound).
fn recovered_at(rows: &[Row], clean: &[Row], from: u64) -> Option<u64> {
    let within = |k: usize| rows[k].tracking_error <= 1.5 * clean[k].tracking_error + 0.05;
    (from as usize..rows.len())
        .find(|&k| (k..rows.len()).all(within))
        .map(|k| k as u64)
}

#[test]
fn a_crashed_player_restarts_rejoins_and_the_error_recovers_the_same_way_twice() {
    crashed_player_recovers(&rejoin_spec());
}

/// The same with prediction rounds: a rejoined player's late round
/// vectors mark it back, so its neighbours wait for it again.
#[test]
fn a_crashed_player_recovers_with_prediction_rounds_too() {
    let mut s = rejoin_spec().settings().clone();
    s.predictor = PredictorKind::Newton { rounds: 1 };
    crashed_player_recovers(&s.validate().unwrap());
}

/// Player 2 crashes at tick 300 and is restarted at 400.
fn crash_at_300_restart_at_400() -> [faults::Fault; 2] {
    [
        faults::Fault::Crash {
            player: PlayerId(2),
            at: 300,
        },
        faults::Fault::Restart {
            player: PlayerId(2),
            at: 400,
        },
    ]
}

fn crashed_player_recovers(spec: &RunSpec) {
    let spec = spec.clone();
    let clean = run_rows(&spec).unwrap();
    let faults = crash_at_300_restart_at_400();
    let (rows, sim) = faulty_rows(&spec, &faults, CONTINUE);
    assert_eq!(rows.len(), 3001);
    let referee = sim.coordinator();
    assert_eq!(
        referee.absences(),
        &[nashtrack_core::Absence {
            player: PlayerId(2),
            lost_at: 300,
            rejoined_at: Some(400)
        }]
    );
    // Every tick it missed is degraded; past its rejoin, at most a few
    // more while it catches up with its neighbours' steps.
    let degraded = referee.degraded_ticks();
    assert_eq!(degraded[..100], (300..400).collect::<Vec<u64>>()[..]);
    assert!(degraded.iter().all(|&k| k < 410), "{degraded:?}");
    assert!(sim.is_up(PlayerId(2)));
    let back = recovered_at(&rows, &clean, 400).expect("the error never recovered");
    assert!(back - 400 < 1500, "recovery took {} ticks", back - 400);
    // While it is gone the error does grow: the fault is real.
    assert!(rows[399].tracking_error > clean[399].tracking_error);
    // Deterministic: the same faults, the same bits.
    let (again, _) = faulty_rows(&spec, &faults, CONTINUE);
    assert!(rows
        .iter()
        .zip(&again)
        .all(
            |(a, b)| a.tracking_error.to_bits() == b.tracking_error.to_bits()
                && a.consensus_error.to_bits() == b.consensus_error.to_bits()
        ));
}

/// A crash and rejoin under `--report-every 7`: the rejoining player
/// restarts from its last full report (tick 294's, as the coordinator's
/// tests show what a quiet tick keeps), the rows are those of every 7th
/// tick, the error still recovers, and the same faults give the same bits.
#[test]
fn a_crashed_player_rejoins_from_its_last_full_report_under_a_report_cadence() {
    let mut s = rejoin_spec().settings().clone();
    s.policy.report_every = 7;
    let spec = s.validate().unwrap();
    let clean = run_rows(&rejoin_spec()).unwrap();
    let faults = crash_at_300_restart_at_400();
    let (rows, sim) = faulty_rows(&spec, &faults, CONTINUE);
    let ks: Vec<u64> = rows.iter().map(|r| r.k).collect();
    let want: Vec<u64> = (0..=3000).filter(|k| k % 7 == 0 || *k == 3000).collect();
    assert_eq!(ks, want);
    assert_eq!(
        sim.coordinator().absences(),
        &[nashtrack_core::Absence {
            player: PlayerId(2),
            lost_at: 300,
            rejoined_at: Some(400)
        }]
    );
    // The same rows before the crash; after it, within the networked
    // test's bound of the clean run from some row on.
    let clean_at = |k: u64| &clean[k as usize];
    for r in rows.iter().filter(|r| r.k < 300) {
        assert_eq!(
            r.tracking_error.to_bits(),
            clean_at(r.k).tracking_error.to_bits()
        );
    }
    let within = |r: &Row| r.tracking_error <= 1.5 * clean_at(r.k).tracking_error + 0.05;
    let back = (0..rows.len())
        .find(|&i| rows[i].k >= 400 && rows[i..].iter().all(within))
        .map(|i| rows[i].k)
        .expect("the error never recovered");
    assert!(back - 400 < 1500, "recovery took {} ticks", back - 400);
    let (again, _) = faulty_rows(&spec, &faults, CONTINUE);
    assert_eq!(row_bits(&rows), row_bits(&again));
}

#[test]
fn a_cut_off_player_leaves_is_restarted_after_the_cut_and_recovers() {
    let spec = rejoin_spec();
    let clean = run_rows(&spec).unwrap();
    let cut = [faults::Fault::Cut {
        player: PlayerId(1),
        from: 500,
        to: 700,
    }];
    let (rows, sim) = faulty_rows(&spec, &cut, CONTINUE);
    assert_eq!(
        sim.coordinator().absences(),
        &[nashtrack_core::Absence {
            player: PlayerId(1),
            lost_at: 500,
            rejoined_at: Some(701)
        }]
    );
    let back = recovered_at(&rows, &clean, 701).expect("the error never recovered");
    assert!(back - 701 < 1500, "recovery took {} ticks", back - 701);
}

#[test]
fn under_abort_a_crash_ends_the_run_naming_the_player() {
    let spec = rejoin_spec();
    let crash = [faults::Fault::Crash {
        player: PlayerId(3),
        at: 10,
    }];
    let schedule = faults::FaultSchedule::new(&crash, 5, 3000).unwrap();
    let mut sim = Simulation::new(&spec)
        .unwrap()
        .with_player_faults(schedule, LossPolicy::Abort)
        .unwrap();
    let err = sim
        .run(&mut |_: &Row, _: &Coordinator| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("player 3 died") && err.contains("tick 10"),
        "{err}"
    );
}

/// A run whose step sizes are far too large ends with the player's
/// divergence named, whatever the predictor: also when the estimate first
/// stops being finite in a prediction made ahead of its tick (taylor's
/// look-ahead rounds here; the primed prediction of the others diverges
/// in the correction first, and the player's own tests cover it), which
/// used to send an infinite iterate or a divergence of the next tick, and
/// so ended in an "internal error" here and a tick timeout over the
/// network. With hostile inputs mixed in (each refused) the run ends in
/// the same divergence, of the same player at the same tick and step.
#[test]
fn a_diverging_run_names_the_player_with_every_predictor() {
    let predictors = [
        PredictorKind::None,
        PredictorKind::Dpca,
        PredictorKind::Damped { beta: 0.5 },
        PredictorKind::Taylor { rounds: 1 },
        PredictorKind::Taylor { rounds: 3 },
        PredictorKind::Newton { rounds: 1 },
        PredictorKind::Newton { rounds: 3 },
    ];
    let diverged = |e: SimError| match e {
        SimError::Coordinator(CoordinatorError::Diverged { player, k, s, .. }) => (player, k, s),
        e => panic!("{e}"),
    };
    for predictor in predictors {
        for eps in [30.0, 100.0] {
            let mut s = Settings::paper();
            s.predictor = predictor;
            s.eps = eps;
            s.ticks = 3000;
            let spec = s.validate().unwrap();
            let why = format!("{predictor:?} eps {eps}");
            let honest = diverged(run_rows(&spec).expect_err(&why));
            assert!((1..3000).contains(&honest.1), "{why}: {honest:?}");
            for seed in 0..20 {
                let mut sim = Simulation::new(&spec).unwrap().with_adversary(1.0, seed);
                let hostile = sim.run(&mut |_: &Row, _: &Coordinator| {});
                assert_eq!(
                    diverged(hostile.expect_err(&why)),
                    honest,
                    "{why}, seed {seed}"
                );
            }
        }
    }
}

/// An equilibrium that grows to 1e156 (`x*_0 = exp(10 t)`) has a finite
/// tracking error, not `inf`: a sum of squares past the largest number
/// is taken again scaled by its largest entry.
#[test]
fn errors_past_the_square_root_of_the_largest_number_stay_finite() {
    let game = "players = 2\ndim = 1\n[[cost]]\nplayer = 0\nJ = \"0.5*x0^2 - x0*exp(10*t)\"\n[[cost]]\nplayer = 1\nJ = \"0.5*x1^2 - x1\"\n";
    let spec = crate::constrained_tests::spec_of("g.toml", game, "ticks = 360\nh = 0.1\n");
    let rows = run_rows(&spec).unwrap();
    let last = rows.last().unwrap();
    let star = (10.0 * last.t).exp();
    assert!(star > 1e155);
    // Both players' estimates of x*_0 lag it by a fraction of it.
    assert!(last.tracking_error.is_finite(), "{}", last.tracking_error);
    assert!(
        last.tracking_error > 1e-3 * star && last.tracking_error < 2.0 * star,
        "{} against x* = {star}",
        last.tracking_error
    );
    assert!(rows[1].tracking_error.is_finite() && rows[1].tracking_error < 1e3);
}

/// An equilibrium that grows as `exp(10 t)` (`exp(5 t)` in the
/// aggregative game) makes the tracking error grow as much: the end of
/// the run says that the equilibrium itself grows and gives the error
/// relative to `|x*|`, not "the step sizes are probably too large"; each
/// row's `|x*|` is the referee's (issue 38).
#[test]
fn an_error_that_grows_with_the_equilibrium_is_said_to() {
    let games = [
        "players = 2\ndim = 1\n[[cost]]\nplayer = 0\nJ = \"0.5*x0^2 - x0*exp(10*t)\"\n[[cost]]\nplayer = 1\nJ = \"0.5*x1^2 - x1\"\n",
        "players = 3\ndim = 1\naggregative = true\n[init]\nlow = 0.0\nhigh = 1.0\n[[cost]]\nplayers = \"all\"\nJ = \"0.5*x^2 - x*(exp(5*t) - 0.5*s)\"\n",
    ];
    for game in games {
        let spec = crate::constrained_tests::spec_of("g.toml", game, "ticks = 100\nh = 0.1\n");
        let rows = run_rows(&spec).unwrap();
        let mut summary = nashtrack_core::outcome::Summary::new(100);
        rows.iter().for_each(|r| summary.add(r));
        let said = summary.blew_up().expect(game).to_string();
        assert!(
            said.contains("as the equilibrium itself grows: from |x*| = ")
                && said.contains("the error relative to |x*| is")
                && !said.contains("step sizes"),
            "{said}"
        );
        let last = rows.last().unwrap();
        let star = last.equilibrium_norm.unwrap();
        let rate = if game.contains("aggregative") {
            5.0
        } else {
            10.0
        };
        assert!(
            (star / (rate * last.t).exp()).ln().abs() < 1.0,
            "|x*| = {star} at t = {}",
            last.t
        );
    }
}

/// A cost that is NaN where the estimate overshoots to (`sqrt(4.5 - x0)`
/// at `x0 > 4.5`, with `eps = 1.5`): the divergence names the player, the
/// tick, the step and the tick's `t`, and the `[[cost]]` entry that is
/// NaN at the player's estimate (issue 38).
#[test]
fn a_divergence_names_the_tick_and_its_t() {
    let game = "players = 2\ndim = 1\n[[cost]]\nplayer = 0\nJ = \"0.5*(x0-3)^2 - 0.001*x0*sqrt(4.5 - x0)\"\n[[cost]]\nplayer = 1\nJ = \"0.5*x1^2 - x1\"\n";
    let spec = crate::constrained_tests::spec_of("g.toml", game, "ticks = 50\neps = 1.5\n");
    let e = run_rows(&spec).unwrap_err().to_string();
    assert_eq!(
        e,
        "player 0's gradient is not finite at tick 2, step 0 of the tick (t = 0.2): [[cost]] 0 (J = \"0.5*(x0-3)^2 - 0.001*x0*sqrt(4.5 - x0)\") evaluates to NaN at x = [4.673, 0.446]"
    );
}
