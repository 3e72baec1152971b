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
        "eps = 0.02\nalpha = 0.3\ntau = 10\nq = 1\nticks = 400\n",
    ),
];

/// The validated spec of game file `name` (text `text`) with run-file
/// lines `run`.
pub(crate) fn spec_of(name: &str, text: &str, run: &str) -> nashtrack_core::RunSpec {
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
    // And, at the default dual steps, by under 5 % of each constraint's
    // b(t) (issue 38: on the market, up to 16 % at the old sigma = zeta =
    // 0.1; docs/constraints.md, "Dual steps").
    for r in tail.iter().filter(|_| name == "cournot-markets.toml") {
        let own = &r.strategies.as_deref().unwrap()[n..];
        for (c, sh) in cons.shared().iter().enumerate() {
            let b = -sh.lhs_minus_b(r.t, &vec![0.0; n], d, &mut stack);
            let excess = sh.excess(r.t, own, d, &mut stack);
            assert!(
                excess <= 0.05 * b,
                "{name}: tick {}: shared constraint {c} exceeded by {excess:e}, {:.1} % of b = {b:e}",
                r.k,
                100.0 * excess / b
            );
        }
    }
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
    // `a = [1, 1]`, `b = 1 + 0.5 sin(0.2 t)`, shown with its unit normal.
    let half = std::f64::consts::FRAC_1_SQRT_2;
    assert!(
        matches!(sets[2], PlaneSet::Half { player: 3, a, b } if (a[0] - half).abs() < 1e-15
            && (a[1] - half).abs() < 1e-15
            && (b - (1.0 + 0.5 * (0.2 * t).sin()) * half).abs() < 1e-15),
        "{:?}",
        sets[2]
    );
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
    // newton:0 and taylor:0 exchange nothing, and were let through.
    for p in ["newton:1", "newton:0", "taylor:0", "taylor:3"] {
        let e = settings(&format!("predictor = \"{p}\"\n"));
        assert!(
            e.starts_with(
                "invalid `predictor`: must be dpca, none or damped for a constrained game"
            ),
            "{p}: {e}"
        );
    }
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

/// One static constrained game of the family below, as a game file:
/// `J_i = k_i/2 |x_i - p_i|^2 + w x_i . (sum of the others)`, each player
/// in a box, a ball about the origin, or free, and `budgets` shared
/// budgets `sum_i a_i . x_i <= b` with non-negative rows drawn over
/// `a_scale` (some players without a term). Every set holds the origin
/// and every `b > 0`, so the game is feasible with room (Slater); each `b`
/// is `rho` (at most 1/2) of what the players' own optima, projected on
/// their own sets, would take, so the budgets bind at the equilibrium.
#[derive(Clone, Debug)]
struct StaticGame {
    players: usize,
    dim: usize,
    k: Vec<f64>,
    p: Vec<f64>,
    w: f64,
    /// Per player: 0 free, 1 box, 2 ball; and the size of the set.
    set: Vec<(u8, f64)>,
    /// Per budget and player: the row (`dim` entries), zeros for no term.
    rows: Vec<Vec<f64>>,
    rho: Vec<f64>,
}

impl StaticGame {
    fn own_optimum(&self, i: usize) -> Vec<f64> {
        let d = self.dim;
        let p = &self.p[i * d..(i + 1) * d];
        match self.set[i] {
            (1, hi) => p.iter().map(|v| v.min(hi)).collect(),
            (2, r) => {
                let norm = p.iter().map(|v| v * v).sum::<f64>().sqrt();
                p.iter().map(|v| v * (r / norm).min(1.0)).collect()
            }
            _ => p.to_vec(),
        }
    }

    fn b(&self, c: usize) -> f64 {
        let d = self.dim;
        let load: f64 = (0..self.players)
            .map(|i| {
                let row = &self.rows[c][i * d..(i + 1) * d];
                row.iter()
                    .zip(self.own_optimum(i))
                    .map(|(a, x)| a * x)
                    .sum::<f64>()
            })
            .sum();
        self.rho[c] * load
    }

    fn toml(&self) -> String {
        let (n, d) = (self.players, self.dim);
        let var = |i: usize, c: usize| match d {
            1 => format!("x{i}"),
            _ => format!("x{i}_{c}"),
        };
        let mut t = format!(
            "name = \"static\"\nplayers = {n}\ndim = {d}\n[init]\nlow = -1.0\nhigh = 1.0\n"
        );
        for i in 0..n {
            let mut own = Vec::new();
            let mut push = Vec::new();
            for c in 0..d {
                own.push(format!("({} - {:e})^2", var(i, c), self.p[i * d + c]));
                let others: Vec<String> = (0..n).filter(|j| *j != i).map(|j| var(j, c)).collect();
                push.push(format!("{}*({})", var(i, c), others.join(" + ")));
            }
            t += &format!(
                "[[cost]]\nplayer = {i}\nJ = \"{:e}*({}) + {:e}*({})\"\n",
                0.5 * self.k[i],
                own.join(" + "),
                self.w,
                push.join(" + ")
            );
            let list = |v: f64| vec![format!("\"{v:e}\""); d].join(", ");
            match self.set[i] {
                (1, hi) => {
                    t += &format!(
                        "[[local]]\nplayer = {i}\nlow = [{}]\nhigh = [{}]\n",
                        list(-1.0),
                        list(hi)
                    )
                }
                (2, r) => {
                    t += &format!(
                        "[[local]]\nplayer = {i}\ncentre = [{}]\nradius = \"{r:e}\"\n",
                        list(0.0)
                    )
                }
                _ => {}
            }
        }
        for c in 0..self.rows.len() {
            t += &format!("[[shared]]\nb = \"{:e}\"\n", self.b(c));
            for i in 0..n {
                let row = &self.rows[c][i * d..(i + 1) * d];
                if row.iter().any(|v| *v != 0.0) {
                    let a: Vec<String> = row.iter().map(|v| format!("\"{v:e}\"")).collect();
                    t += &format!("[[shared.term]]\nplayer = {i}\na = [{}]\n", a.join(", "));
                }
            }
        }
        t
    }
}

fn static_game(
    players: std::ops::Range<usize>,
    dims: std::ops::Range<usize>,
    budgets: std::ops::Range<usize>,
    zero_terms: bool,
) -> impl proptest::strategy::Strategy<Value = StaticGame> {
    use proptest::prelude::*;
    // No term: one draw in five where allowed, never otherwise.
    let zero = if zero_terms { 1 } else { 0 };
    (players, dims, budgets, -1.0f64..1.0).prop_flat_map(move |(n, d, m, scale)| {
        // Rows over two decades of scale, each entry within one of it.
        let a_scale = 10f64.powf(scale);
        let row = proptest::collection::vec(
            prop_oneof![zero => Just(0.0), 4 => (0.2f64..2.0).prop_map(move |v| v * a_scale)],
            n * d,
        )
        .prop_filter("a budget needs a term", move |r| {
            r.iter().any(|v| *v > 0.0)
                && (zero_terms || r.chunks(d).all(|c| c.iter().any(|v| *v > 0.0)))
        });
        (
            proptest::collection::vec(0.5f64..4.0, n),
            proptest::collection::vec(0.5f64..3.0, n * d),
            0.0f64..0.02,
            proptest::collection::vec((0u8..3, 0.3f64..2.0), n),
            proptest::collection::vec(row, m),
            proptest::collection::vec(0.2f64..0.5, m),
        )
            .prop_map(move |(k, p, w, set, rows, rho)| StaticGame {
                players: n,
                dim: d,
                k,
                p,
                w,
                set,
                rows,
                rho,
            })
    })
}

/// Every predictor a constrained game accepts, with its `q`.
fn accepted_predictor() -> impl proptest::strategy::Strategy<Value = (String, usize)> {
    use proptest::prelude::*;
    prop_oneof![
        (1usize..21).prop_map(|q| ("dpca".to_string(), q)),
        Just(("none".to_string(), 1)),
        ((0.05f64..=1.0), 1usize..5).prop_map(|(b, q)| (format!("damped:{b}"), q)),
    ]
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]

    /// Issue 38: at the default dual steps (derived, not given), a static
    /// constrained game reaches its variational equilibrium with every
    /// accepted predictor, for the whole family: one to three shared
    /// budgets that bind, boxes, balls and free players, rows over two
    /// decades of scale, one or two dimensions, any step `eps` below the
    /// primal step's own limit and any `tau`. With the old fixed `sigma =
    /// zeta = 0.1` the budget game of the issue (and most of these with
    /// `dpca`) cycled for ever.
    #[test]
    fn static_constrained_games_reach_the_variational_equilibrium_at_the_default_dual_steps(
        game in static_game(2..3, 1..3, 1..2, false),
        (predictor, q) in accepted_predictor(),
        eps_of_limit in 0.1f64..0.5,
        tau in 1u32..8,
        alpha_of_limit in 0.3f64..0.9,
    ) {
        let n = game.players;
        // The primal step's limit: 1 over the largest curvature (plus the
        // coupling); the consensus step's: 1 over the ring's lambda_N.
        let kmax = game.k.iter().copied().fold(0.0, f64::max) + game.w * n as f64;
        let eps = eps_of_limit / kmax;
        let lambda_n = if n == 2 { 2.0 } else { 2.0 - 2.0 * (2.0 * std::f64::consts::PI * (n / 2) as f64 / n as f64).cos() };
        let alpha = alpha_of_limit / lambda_n;
        let text = game.toml();
        // Corrections in all: a multiplier clipped at zero for one player
        // while the others price its constraint winds the auxiliaries up
        // slowly (docs/constraints.md, "Dual steps"), and a player of small
        // curvature beside a stiff one takes small steps, so the slowest
        // draws need some hundred thousand ticks at tau = 1 (found at 1,024
        // cases: k = [0.5, 3.7] at eps = 0.1 / kmax, 75,000 ticks). The run
        // goes until the error has stayed below the tolerance for 2,000
        // ticks (a cycle does not), and at most 600,000 / tau ticks.
        let cap = 600_000 / tau as u64;
        let run = format!("eps = {eps:e}\nalpha = {alpha:e}\ntau = {tau}\nq = {q}\npredictor = \"{predictor}\"\nticks = {cap}\nh = 0.5\n");
        let spec = spec_of("static.toml", &text, &run);
        let mut sim = Simulation::new(&spec).unwrap().with_strategies(true);
        let (mut below, mut ticks) = (0u32, 0u64);
        let mut last = None;
        while let Some(row) = sim.step().unwrap() {
            ticks = row.k;
            let s = row.strategies.as_deref().unwrap();
            let size = s[..n * game.dim].iter().fold(1.0f64, |m, v| m.max(v.abs()));
            below = if row.tracking_error <= 1e-7 * size { below + 1 } else { 0 };
            last = Some(row);
            if below == 2_000 {
                break;
            }
        }
        let last = last.unwrap();
        let s = last.strategies.as_deref().unwrap();
        let xstar = &s[..n * game.dim];
        let size = xstar.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        // Some budget binds at the VE (else the test tests nothing new).
        let cons = spec.game().constraints().unwrap();
        let mut stack = Vec::new();
        let binding = cons.shared().iter().any(|c| c.lhs_minus_b(0.0, xstar, game.dim, &mut stack).abs() <= 1e-7 * size);
        proptest::prop_assert!(binding, "no budget binds: {text}");
        proptest::prop_assert!(
            last.tracking_error <= 1e-7 * size,
            "tracking error {:e} after {ticks} ticks\n{run}\n{text}",
            last.tracking_error
        );
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]

    /// Issue 38: a player whose set is a disc cut by a moving halfspace to
    /// a lens from 1e-7 to 1e-1 wide (its target far outside, where the
    /// lens' corner is nearest): at every tick after tick 0 its own
    /// strategy is inside the lens to 1e-9 (the distance to the
    /// intersection, not to each set), the trace's `violation` says so,
    /// and the referee's x* is inside too. At width 1e-4 Dykstra's
    /// projection left it 4.5e-3 outside while `violation` showed 5.7e-5.
    #[test]
    fn a_player_in_a_thin_lens_stays_inside_it(exp in -7.0f64..-1.0, th in 0.0f64..1.0) {
        let w = 10f64.powf(exp);
        let text = format!(
            "players = 2\ndim = 2\n[[cost]]\nplayer = 0\nJ = \"0.5*((x0_0 - 3)^2 + (x0_1 - 2)^2) + 0.1*(x0_0*x1_0 + x0_1*x1_1)\"\n[[cost]]\nplayer = 1\nJ = \"0.5*((x1_0 + 1)^2 + (x1_1 - 1)^2)\"\n[[local]]\nplayer = 0\ncentre = [0, 0]\nradius = 1\n[[local]]\nplayer = 0\na = [\"-cos({th} + 0.01*t)\", \"-sin({th} + 0.01*t)\"]\nb = {:e}\n",
            -(1.0 - w)
        );
        let (spec, rows) = rows_of("lens.toml", &text, "ticks = 200\n");
        let shape = spec.game().shape();
        let (n, d) = (shape.len(), shape.dim);
        let cons = spec.game().constraints().unwrap();
        let mut stack = Vec::new();
        for r in &rows[1..] {
            let s = r.strategies.as_deref().unwrap();
            let mut own = s[..n].to_vec();
            own[..d].copy_from_slice(&s[n..n + d]);
            let gap = cons.violation(r.t, &own, &mut stack);
            proptest::prop_assert!(gap <= 1e-9, "w = {w:e}: player 0 {gap:e} outside the lens at tick {}", r.k);
            proptest::prop_assert!(r.violation.unwrap() <= 1e-9, "tick {}: {:?}", r.k, r.violation);
            proptest::prop_assert!(cons.violation(r.t, &s[..n], &mut stack) <= 1e-9, "x* at tick {}", r.k);
        }
    }
}

/// Issue 38 (an audit's budget): `s x_0 + s x_1 <= 0.8 s` is the same set
/// at every scale `s`, and so is the run: from 1e-300 to 1e300 the
/// referee's `x*` is `(0.4, 0.4)` and the players reach it, their
/// `violation` at rounding. At `s = 1e-13` the players' multipliers had
/// barely moved (they ended at the unconstrained 0.909 each, tracking
/// error 1.02) while `violation` read 1e-13.
#[test]
fn a_budget_is_tracked_at_every_scale_of_its_coefficients() {
    for s in [1e-300, 1e-13, 1.0, 1e13, 1e300] {
        let text = format!(
            "players = 2\ndim = 1\n[init]\nlow = 0.0\nhigh = 1.0\n[[cost]]\nplayer = 0\nJ = \"0.5*(x0 - 1)^2 + 0.1*x0*x1\"\n[[cost]]\nplayer = 1\nJ = \"0.5*(x1 - 1)^2 + 0.1*x0*x1\"\n[[local]]\nplayer = 0\nlow = [\"0\"]\nhigh = [\"1\"]\n[[local]]\nplayer = 1\nlow = [\"0\"]\nhigh = [\"1\"]\n[[shared]]\nb = \"{:e}\"\n[[shared.term]]\nplayer = 0\na = [\"{s:e}\"]\n[[shared.term]]\nplayer = 1\na = [\"{s:e}\"]\n",
            0.8 * s
        );
        let run = "ticks = 3000\neps = 0.1\nalpha = 0.3\ntau = 5\nq = 1\nh = 0.5\n";
        let (_, rows) = rows_of("budget.toml", &text, run);
        let last = rows.last().unwrap();
        let x = last.strategies.as_deref().unwrap();
        assert!(
            (x[0] - 0.4).abs() < 1e-12 && (x[1] - 0.4).abs() < 1e-12,
            "s = {s:e}: x* = {x:?}"
        );
        assert!(
            last.tracking_error < 1e-9,
            "s = {s:e}: tracking error {:e}",
            last.tracking_error
        );
        assert!(
            last.violation.unwrap() < 1e-9,
            "s = {s:e}: violation {:?}",
            last.violation
        );
    }
}
