use super::*;
use crate::aggregative::referee::Referee;

/// The schema's own example (issue #40), at `n` players, with or without
/// the shared constraint.
pub(crate) fn example(n: usize, shared: bool) -> String {
    let mut text = format!(
        r#"players = {n}
dim = 1
aggregative = true
[params]
a = 4.0
[player_params]
c = "1.5 + sin(1.7*i)"
[init]
low = 0.0
high = 1.0
[[cost]]
players = "all"
J = "0.5*c*x^2 - x*(a + sin(0.1*t) - s)"
[[local]]
players = "all"
low = ["0"]
high = ["2 + 0.5*sin(0.05*t + i)"]
"#
    );
    if shared {
        text.push_str(
            r#"[[shared]]
b = "N*(1.6 + 0.4*sin(0.02*t))"
[[shared.term]]
players = "all"
a = ["1"]
"#,
        );
    }
    text
}

fn no_files(name: &str) -> Result<String, String> {
    Err(format!("no file {name} here"))
}

pub(crate) fn parse(text: &str) -> Result<AggregativeGame, String> {
    AggregativeGame::parse("g.toml", text, &no_files).map_err(|e| e.to_string())
}

/// An independent solver: projected extragradient on the monotone
/// operator `[F(x) + A^T lambda; b - A x]` over the boxes times `R_+^m`,
/// using only the full pseudo-gradient (no aggregate root, no implicit
/// derivatives).
fn extragradient(game: &AggregativeGame, t: f64, iterations: usize) -> (Vec<f64>, Vec<f64>) {
    let model = game.model();
    let (n, d, m) = (model.shape.players, model.shape.dim, model.shared.len());
    let mut w = model.scratch();
    let (mut lo, mut hi) = (vec![0.0; n * d], vec![0.0; n * d]);
    let mut rows = vec![0.0; n * m * d];
    for i in 0..n {
        model.bounds(
            i,
            t,
            &mut lo[i * d..(i + 1) * d],
            &mut hi[i * d..(i + 1) * d],
            &mut w,
        );
        model.rows(i, t, &mut rows[i * m * d..(i + 1) * m * d], &mut w);
    }
    let mut b = vec![0.0; m];
    model.b(t, &mut b, &mut w);
    let op = |x: &[f64], l: &[f64], fx: &mut Vec<f64>, fl: &mut Vec<f64>| {
        game.pseudo_gradient(t, x, fx);
        fl.copy_from_slice(&b);
        for i in 0..n {
            for k in 0..m {
                for r in 0..d {
                    let a = rows[i * m * d + k * d + r];
                    fx[i * d + r] += a * l[k];
                    fl[k] -= a * x[i * d + r];
                }
            }
        }
    };
    let gamma = 0.15;
    let (mut x, mut l) = (vec![0.5; n * d], vec![0.0; m]);
    let (mut fx, mut fl) = (vec![0.0; n * d], vec![0.0; m]);
    let (mut y, mut yl) = (x.clone(), l.clone());
    for _ in 0..iterations {
        op(&x, &l, &mut fx, &mut fl);
        for e in 0..n * d {
            y[e] = (x[e] - gamma * fx[e]).max(lo[e]).min(hi[e]);
        }
        for k in 0..m {
            yl[k] = (l[k] - gamma * fl[k] / n as f64).max(0.0);
        }
        op(&y, &yl, &mut fx, &mut fl);
        for e in 0..n * d {
            x[e] = (x[e] - gamma * fx[e]).max(lo[e]).min(hi[e]);
        }
        for k in 0..m {
            l[k] = (l[k] - gamma * fl[k] / n as f64).max(0.0);
        }
    }
    (x, l)
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max)
}

#[test]
fn the_schema_example_parses_at_every_size() {
    for n in [2, 10, 1000, 100_000] {
        for shared in [false, true] {
            let g = parse(&example(n, shared)).unwrap();
            assert_eq!(g.model().shape().players, n);
            assert_eq!(g.model().multipliers(), usize::from(shared));
        }
    }
}

#[test]
fn the_referee_equals_an_independent_solver() {
    for (n, shared) in [(50, false), (1000, false), (50, true), (300, true)] {
        let g = parse(&example(n, shared)).unwrap();
        let mut referee = Referee::new(g.model().clone());
        let mut x = vec![0.0; n];
        for t in [0.0, 13.7, 61.0] {
            let status = referee.solve(t, &mut x).unwrap();
            assert!(status.residual < 1e-10, "{status:?}");
            let (want, lambda) = extragradient(&g, t, 3_000);
            let e = max_diff(&x, &want);
            assert!(e < 1e-8, "n = {n}, shared = {shared}, t = {t}: {e:e}");
            if shared {
                let got = referee.multipliers()[0];
                assert!((got - lambda[0]).abs() < 1e-7, "{got} vs {lambda:?}");
            }
        }
    }
}

#[test]
fn the_shared_constraint_binds_and_holds() {
    let n = 1000;
    let g = parse(&example(n, true)).unwrap();
    let mut referee = Referee::new(g.model().clone());
    let mut x = vec![0.0; n];
    let mut w = g.model().scratch();
    let mut bound = 0;
    for k in 0..50 {
        let t = k as f64 * 7.3;
        referee.solve(t, &mut x).unwrap();
        let v = g.model().violation(t, &x, &mut w).unwrap();
        assert!(v <= 1e-9, "t = {t}: violation {v:e}");
        bound += usize::from(referee.multipliers()[0] > 0.0);
    }
    assert!(bound > 10, "the budget never bound: {bound}");
}

#[test]
fn a_hundred_thousand_players_solve_in_linear_time() {
    let n = 100_000;
    let g = parse(&example(n, true)).unwrap();
    let mut referee = Referee::new(g.model().clone());
    let mut x = vec![0.0; n];
    for k in 0..3 {
        let status = referee.solve(k as f64 * 0.1, &mut x).unwrap();
        assert!(
            status.residual < 1e-9 && status.iterations < 20,
            "{status:?}"
        );
    }
}

#[test]
fn bad_files_name_the_entry() {
    let base = example(10, false);
    let cases: [(&str, &str, &str); 8] = [
        (
            r#"players = "all""#,
            r#"players = "0..5""#,
            "no [[cost]] template covers players 5..=9",
        ),
        (
            r#"J = "0.5*c*x^2 - x*(a + sin(0.1*t) - s)""#,
            r#"J = "0.5*c*x^2 - x*x1""#,
            "[[cost]] 0: `J`: column 15: unknown variable `x1`",
        ),
        (
            r#"c = "1.5 + sin(1.7*i)""#,
            r#"c = "1.5 + x""#,
            "[player_params] `c`: column 7: unknown variable `x` (a player param reads i, N and the params)",
        ),
        (
            r#"c = "1.5 + sin(1.7*i)""#,
            r#"c = "1/(i - 3)""#,
            "[player_params] `c` is inf for player 3",
        ),
        (r#"high = ["2 + 0.5*sin(0.05*t + i)"]"#, r#"high = ["x"]"#, "[[local]] 0: `high`: column 1: unknown variable `x` (a bound may read t, i, N"),
        (r#"high = ["2 + 0.5*sin(0.05*t + i)"]"#, r#"high = ["-1"]"#, "[[local]] 0: player 0's box is empty at t = 0"),
        ("low = 0.0\n", "low = -1e308\n", "[init]: the box [-1e308, 1] is too wide: N = 10 strategies"),
        (r#"low = ["0"]"#, r#"low = ["0", "1"]"#, "[[local]] 0: `low` has 2 entries, dim = 1"),
    ];
    for (from, to, want) in cases {
        assert!(base.contains(from), "{from}");
        let err = parse(&base.replacen(from, to, 1)).unwrap_err();
        assert!(err.contains(want), "{to}: {err}");
        assert!(err.starts_with("g.toml: "), "{err}");
    }
    let twice = base.replace(
        "[[local]]",
        "[[cost]]\nplayers = \"3..=4\"\nJ = \"x^2\"\n[[local]]",
    );
    let err = parse(&twice).unwrap_err();
    assert!(
        err.contains("[[cost]] 1: players 3..=4 are covered twice"),
        "{err}"
    );
}

#[test]
fn player_params_come_from_a_csv_too() {
    let text = example(3, false).replace(r#"c = "1.5 + sin(1.7*i)""#, r#"csv = "fleet.csv""#);
    let read = |name: &str| match name {
        "fleet.csv" => Ok("c\n1.0\n2.0\n3.0\n".to_string()),
        _ => Err("missing".to_string()),
    };
    let g = AggregativeGame::parse("g.toml", &text, &read).unwrap();
    let mut w = g.model().scratch();
    let mut f = [0.0];
    // F_2 = c x - (a + sin 0) + s + x / N at x = 1, s = 0: 3 - 4 + 1/3.
    g.model()
        .pseudo_gradient(2, 0.0, &[1.0], &[0.0], &mut f, &mut w);
    assert!((f[0] - (3.0 - 4.0 + 1.0 / 3.0)).abs() < 1e-15, "{f:?}");
    let short = |name: &str| match name {
        "fleet.csv" => Ok("c\n1.0\n2.0\n".to_string()),
        _ => Err("missing".to_string()),
    };
    let err = AggregativeGame::parse("g.toml", &text, &short)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("fleet.csv: 2 rows, one per player needs 3"),
        "{err}"
    );
    let both = text.replace(r#"csv = "fleet.csv""#, "csv = \"fleet.csv\"\nc = \"1\"");
    let err = AggregativeGame::parse("g.toml", &both, &read)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("`c` is given both in fleet.csv and as a formula"),
        "{err}"
    );
}

#[test]
fn the_pseudo_gradient_is_the_own_partial_through_the_mean() {
    // Central differences of J_i(x_i, mean(x)) in x_i equal F_i.
    let n = 7;
    let g = parse(&example(n, false)).unwrap();
    let m = g.model();
    let mut w = m.scratch();
    let x: Vec<f64> = (0..n).map(|i| 0.1 * i as f64 + 0.3).collect();
    let mut f = vec![0.0; n];
    g.pseudo_gradient(2.5, &x, &mut f);
    for i in 0..n {
        let mut value = |xi: f64| {
            let mut y = x.clone();
            y[i] = xi;
            let s = y.iter().sum::<f64>() / n as f64;
            m.value(i, 2.5, &[xi], &[s], &mut w)
        };
        let h = 1e-6;
        let fd = (value(x[i] + h) - value(x[i] - h)) / (2.0 * h);
        assert!((fd - f[i]).abs() < 1e-7, "player {i}: {fd} vs {}", f[i]);
    }
}

/// Two-dimensional strategies, coupled coordinates, two cost templates,
/// player params from formulas, boxes on some players only and two
/// budgets with per-player rows: the referee still equals the
/// independent solver.
#[test]
fn a_two_dimensional_game_with_two_budgets_equals_the_independent_solver() {
    let text = r#"players = 40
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
players = "0..=9, 30..40"
a = ["0.5", "1"]
[[shared.term]]
players = "10..30"
a = ["0.2 + 0.01*i", "0.8"]
"#;
    let g = parse(text).unwrap();
    let n = 40;
    let mut referee = Referee::new(g.model().clone());
    let mut x = vec![0.0; 2 * n];
    for t in [0.0, 5.3, 17.0] {
        let status = referee.solve(t, &mut x).unwrap();
        assert!(status.residual < 1e-10, "{status:?}");
        let (want, lambda) = extragradient(&g, t, 8_000);
        let e = max_diff(&x, &want);
        assert!(
            e < 1e-8,
            "t = {t}: {e:e} (lambda {lambda:?} vs {:?})",
            referee.multipliers()
        );
    }
}

#[test]
fn inputs_are_read_by_costs_and_budgets_and_bad_ones_are_refused_by_entry() {
    let with = |input: &str, j: &str| {
        example(10, true)
            .replace(
                "J = \"0.5*c*x^2 - x*(a + sin(0.1*t) - s)\"",
                &format!("J = \"{j}\""),
            )
            .replace("[[cost]]", &format!("{input}\n[[cost]]"))
    };
    let ok = with(
        "[[input]]\nname = \"p\"\ndefault = \"a + sin(0.1*t)\"\n[[input]]\nname = \"late\"\nplayers = \"0..5\"",
        "0.5*c*x^2 - x*(p - s) + 0*late*x",
    );
    let g = parse(&ok).unwrap();
    assert_eq!(g.input_names(), ["p", "late"]);
    assert_eq!(g.inputs_of(PlayerId(7)), [0]);
    assert_eq!(g.inputs_of(PlayerId(3)), [0, 1]);
    // The default stands in for the inline formula: the same gradient.
    let inline = parse(&example(10, true)).unwrap();
    let mut w = g.model().scratch();
    let (mut a, mut b) = ([0.0], [0.0]);
    g.model()
        .pseudo_gradient(4, 2.5, &[0.3], &[0.4], &mut a, &mut w);
    inline.model().pseudo_gradient(
        4,
        2.5,
        &[0.3],
        &[0.4],
        &mut b,
        &mut inline.model().scratch(),
    );
    assert_eq!(a[0].to_bits(), b[0].to_bits());
    // A recording of an input the game has not is refused by name.
    let rec = crate::inputs::Recording::parse("r.csv", "t,q\n0,1\n1,2\n").unwrap();
    let e = g.with_recording(Arc::new(rec)).unwrap_err().to_string();
    assert!(e.contains("q"), "{e}");
    let none = crate::inputs::Recording::parse("r.csv", "t,p\n0,1\n").unwrap();
    let e = inline
        .with_recording(Arc::new(none))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no [[input]]"), "{e}");
    for (input, want) in [
        (
            "[[input]]\nname = \"s\"",
            "[[input]] 0 (`s`): the name shadows",
        ),
        (
            "[[input]]\nname = \"c\"",
            "[[input]] 0 (`c`): the name shadows",
        ),
        (
            "[[input]]\nname = \"sin\"",
            "[[input]] 0 (`sin`): the name shadows",
        ),
        (
            "[[input]]\nname = \"2x\"",
            "[[input]] 0 (`2x`): `name` must be a name",
        ),
        (
            "[[input]]\nname = \"p\"\n[[input]]\nname = \"p\"",
            "[[input]] 1 (`p`): a second [[input]]",
        ),
        (
            "[[input]]\nname = \"p\"\nplayers = \"0..99\"",
            "[[input]] 0 (`p`): ",
        ),
        (
            "[[input]]\nname = \"p\"\ndefault = \"x + 1\"",
            "[[input]] 0 (`p`): `default`",
        ),
    ] {
        let e = parse(&with(input, "0.5*c*x^2 - x*(a - s)")).unwrap_err();
        assert!(e.contains(want), "{input}: {e}");
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]

    /// The closed form of `d = 1` games whose `F` is affine in `(x, s)`
    /// (the referee's `Flat` path: one pass a sweep) against the
    /// independent solver, over sizes, slopes, couplings through `s`,
    /// boxes that bind or not, players without a box, and zero, one or
    /// two budgets that bind or not.
    #[test]
    fn affine_games_in_closed_form_equal_an_independent_solver(
        n in 2usize..40,
        c0 in 0.6f64..3.0,
        w in -0.4f64..0.9,
        wide in proptest::bool::ANY,
        unboxed in 0usize..3,
        budgets in 0usize..3,
        tight in 0.5f64..1.5,
        t in 0.0f64..50.0,
    ) {
        let high = if wide { "3 + sin(0.05*t + i)" } else { "0.6 + 0.3*sin(0.05*t + i)" };
        let boxed = n - unboxed.min(n - 1);
        let mut text = format!(
            r#"players = {n}
dim = 1
aggregative = true
[params]
w = {w}
[player_params]
c = "{c0} + 0.5*sin(1.7*i)"
[init]
low = 0.0
high = 1.0
[[cost]]
players = "all"
J = "0.5*c*x^2 + w*x*s - x*(2 + sin(0.1*t))"
[[local]]
players = "0..{boxed}"
low = ["0"]
high = ["{high}"]
"#
        );
        for k in 0..budgets {
            text.push_str(&format!(
                "[[shared]]\nb = \"N*{tight}*(0.8 + 0.1*{k})\"\n[[shared.term]]\nplayers = \"all\"\na = [\"0.5 + 0.{k}*cos(i)\"]\n"
            ));
        }
        let g = parse(&text).unwrap();
        let mut referee = Referee::new(g.model().clone());
        let mut x = vec![0.0; n];
        let status = referee.solve(t, &mut x).unwrap();
        proptest::prop_assert!(status.residual < 1e-10, "{:?}", status);
        let (want, lambda) = extragradient(&g, t, 20_000);
        let e = max_diff(&x, &want);
        proptest::prop_assert!(e < 1e-8, "x: {:e}", e);
        for (got, want) in referee.multipliers().iter().zip(&lambda) {
            proptest::prop_assert!((got - want).abs() < 1e-7, "lambda {} vs {}", got, want);
        }
    }
}

/// A game of `n` players whose player `p` has cost `broken` (its own
/// template, [[cost]] 1) and the others a strongly monotone one
/// ([[cost]] 0); one input `c` of default `default`.
fn one_broken(n: usize, p: usize, default: &str, broken: &str) -> String {
    let others: Vec<String> = (0..n).filter(|&i| i != p).map(|i| i.to_string()).collect();
    format!(
        r#"players = {n}
dim = 1
aggregative = true
[init]
low = 0.0
high = 1.0
[[input]]
name = "c"
default = "{default}"
[[cost]]
players = "{}"
J = "0.5*x^2 - x*(1 - s)"
[[cost]]
players = "{p}"
J = "{broken}"
"#,
        others.join(",")
    )
}

proptest::proptest! {
    /// Issue 38: an aggregative game that stops being strongly monotone
    /// for one player (its own derivative `dF/dx` not positive), or whose
    /// pseudo-gradient stops being finite, at one tick of the run only (an
    /// input recording that dips, a default formula that does, a cost
    /// that turns NaN) is refused by `check_run` at that tick, naming the
    /// player, its template and the inputs' values; a run that ends before
    /// the tick is taken.
    #[test]
    fn a_game_broken_at_one_tick_of_the_run_is_refused_at_that_tick(
        k in 1u64..5000,
        h in proptest::sample::select(vec![0.001, 0.01, 0.1, 0.5]),
        how in 0usize..3,
        n in 2usize..6,
        p in 0usize..6,
    ) {
        let p = p % n;
        let at = k as f64 * h;
        let half = 0.3 * h;
        let bump = format!("max(0, 1 - abs(t - {at:e}) / {half:e})");
        let own = "0.5*c*x^2 - x*(1 - s)";
        // The load checks `t = 0` only (the boxes, `b`), outside every
        // dip: loading takes each of these games.
        let g = match how {
            0 => {
                let rec = crate::inputs::Recording::parse("r.csv", &format!("t,c\n0,1\n{:e},1\n{at:e},-1\n{:e},1\n", at - half, at + half)).unwrap();
                parse(&one_broken(n, p, "1", own)).unwrap().with_recording(Arc::new(rec)).unwrap()
            }
            1 => parse(&one_broken(n, p, &format!("1 - 2*{bump}"), own)).unwrap(),
            _ => parse(&one_broken(n, p, "1", &format!("0.5*c*x^2 + x*sqrt(-{bump})"))).unwrap(),
        };
        let (tick, e) = g.check_run(k + 10, h).unwrap_err();
        proptest::prop_assert_eq!(tick, k, "{}", e);
        let want = match how {
            2 => format!("player {p} ([[cost]] 1): its pseudo-gradient F = NaN is not finite at x = s = 0.5 (the centre of [init]) at t = {at}"),
            _ => format!("player {p} ([[cost]] 1): not strongly monotone: its own derivative dF/dx = -"),
        };
        proptest::prop_assert!(e.starts_with(&want), "{}", e);
        let from = ["c = -1 (r.csv)", "c = -1 (its default)", "c = 1 (its default)"][how];
        proptest::prop_assert!(e.ends_with(&format!(" at t = {at}, with the inputs {from}")), "{}", e);
        proptest::prop_assert!(g.check_run(k - 1, h).is_ok());
    }
}

#[test]
fn an_input_that_is_not_finite_at_a_tick_is_refused_by_name() {
    // `1 / (t - 2)` at tick 20 of h = 0.1: inf, or NaN at 0/0.
    let g = parse(&one_broken(3, 1, "1 / (t - 2)", "0.5*x^2 + 0*c*x")).unwrap();
    let (tick, e) = g.check_run(100, 0.1).unwrap_err();
    assert_eq!(tick, 20, "{e}");
    assert!(
        e.starts_with("[[input]] 0 (`c`): its value is not finite at t = 2, with the inputs c = "),
        "{e}"
    );
    assert!(g.check_run(19, 0.1).is_ok());
}

#[test]
fn a_two_dimensional_own_derivative_is_checked_in_its_symmetric_part() {
    // dF/dx = [[1, 3], [-3, 1]] + [[0, 4], [4, 0]] c: positive definite in
    // its symmetric part while c = 0, not once c = 1 (eigenvalues 1 +- 4).
    let text = |default: &str| {
        format!(
            r#"players = 4
dim = 2
aggregative = true
[[input]]
name = "c"
default = "{default}"
[[cost]]
players = "all"
J = "0.5*x_0^2 + 0.5*x_1^2 + 3*x_0*x_1 - 3*x_1*x_0 + 4*c*x_0*x_1 - x_0*s_1"
"#
        )
    };
    let g = parse(&text("0")).unwrap();
    assert!(g.check_run(1000, 0.1).is_ok());
    let g = parse(&text("max(0, t - 50)")).unwrap();
    let (tick, e) = g.check_run(1000, 0.1).unwrap_err();
    assert!((500..=510).contains(&tick), "{tick}: {e}");
    assert!(
        e.starts_with("player 0 ([[cost]] 0): not strongly monotone: the symmetric part of its own derivative dF/dx has smallest eigenvalue -"),
        "{e}"
    );
}

#[test]
fn a_hundred_thousand_players_are_checked_within_the_work_bound() {
    // Every player at every checked instant: the example's, a long run.
    let g = parse(&example(100_000, true)).unwrap();
    let start = std::time::Instant::now();
    assert!(g.check_run(1_000_000, 0.1).is_ok());
    eprintln!("checked in {:?}", start.elapsed());
}

#[test]
fn settings_refuse_a_run_whose_recording_dips_at_one_tick_for_every_command() {
    use crate::settings::{GameText, InputsText, Settings};
    let mut s = Settings::paper();
    (s.players, s.dim, s.ticks, s.h) = (3, 1, 200, 0.1);
    s.predictor = crate::predictor::PredictorKind::None;
    let rec = "t,c\n0,1\n10.27,1\n10.3,-1\n10.33,1\n";
    s.game = Some(GameText {
        path: "g.toml".into(),
        text: one_broken(3, 1, "1", "0.5*c*x^2 - x*(1 - s)"),
        inputs: Some(Box::new(InputsText::Recording {
            path: "dip.csv".into(),
            text: rec.into(),
        })),
        files: Vec::new(),
    });
    let e = s.validate().unwrap_err();
    assert!(matches!(e, crate::error::ConfigError::Inputs(_)), "{e:?}");
    let e = e.to_string();
    assert!(
        e.contains("g.toml: player 1 ([[cost]] 1): not strongly monotone: its own derivative dF/dx = -6.666666666666667e-1 is not positive at x = s = 0.5 (the centre of [init]) at t = 10.3, with the inputs c = -1 (dip.csv) (tick 103 of the run, h = 0.1)"),
        "{e}"
    );
    // A run that ends before the dip is taken.
    s.ticks = 102;
    assert!(s.validate().is_ok());
}

/// `n` players under `entries` `[[local]]` boxes `[0, 1]` over
/// consecutive ranges, entry `e`'s broken for player `p` around `at`
/// (a hat of half-width `w` and height `1 + depth`), `how`: 0 its high
/// dips below its low, 1 its high turns `inf`, 2 its low turns NaN, 3
/// its high touches its low (a point) where the hat is 1.
fn dipping_box(
    n: usize,
    entries: usize,
    e: usize,
    p: usize,
    how: usize,
    (at, w, depth): (f64, f64, f64),
) -> String {
    let hat = format!("max(0, 1 - abs(t - {at:e}) / {w:e})*max(0, 1 - abs(i - {p}))");
    let mut text = format!(
        "players = {n}\ndim = 1\naggregative = true\n[[cost]]\nplayers = \"all\"\nJ = \"0.5*x^2 - x*(1 - s)\"\n"
    );
    for j in 0..entries {
        let (low, high) = match (j == e, how) {
            (false, _) => ("0".to_string(), "1".to_string()),
            (true, 0) => ("0".into(), format!("1 - {:e}*{hat}", 1.0 + depth)),
            (true, 1) => (
                "0".into(),
                format!("1 / (1 - min(1, {:e}*{hat}))", 1.0 + depth),
            ),
            (true, 2) => (format!("sqrt(-{hat})"), "1".into()),
            (true, _) => ("0".into(), format!("1 - {hat}")),
        };
        text.push_str(&format!(
            "[[local]]\nplayers = \"{}..{}\"\nlow = [\"{low}\"]\nhigh = [\"{high}\"]\n",
            j * n / entries,
            (j + 1) * n / entries
        ));
    }
    text
}

proptest::proptest! {
    /// Issue 38: a box that is empty, or whose bound is not finite, for
    /// one player of one `[[local]]` entry in a window of `t` about one
    /// tick only (narrower than `h`, placed anywhere around the tick) is
    /// refused by `check_run` at that tick, naming the entry (counted
    /// from 0), the player and `t`; a run that ends before it is taken,
    /// and so is a box that only touches (`low == high`, a point: as in
    /// per-player files, a single box that is a point is a set).
    #[test]
    fn a_box_broken_about_one_tick_of_the_run_is_refused_at_that_tick(
        k in 1u64..5000,
        h in proptest::sample::select(vec![0.001, 0.01, 0.1, 0.5]),
        n in 2usize..40,
        entries in 1usize..4,
        e in 0usize..3,
        p in 0usize..40,
        how in 0usize..4,
        off in -0.25f64..0.25,
        margin in 0.01f64..0.25,
        depth in proptest::sample::select(vec![2.0, 10.0, 1e3]),
    ) {
        let (entries, e) = (entries.min(n), e % entries.min(n));
        let (from, to) = (e * n / entries, (e + 1) * n / entries);
        let p = from + p % (to - from);
        let t = k as f64 * h;
        // The dip is below 0 within `w depth / (1 + depth)` of its centre,
        // which holds tick k; tick k +- 1 is farther than `w` from it.
        let off = if how == 3 { 0.0 } else { off };
        let w = h * (off.abs() * (1.0 + depth) / depth + margin);
        let g = parse(&dipping_box(n, entries, e, p, how, ((k as f64 + off) * h, w, depth))).unwrap();
        proptest::prop_assert!(g.check_run(k - 1, h).is_ok());
        if how == 3 {
            proptest::prop_assert!(g.check_run(k + 10, h).is_ok());
            return Ok(());
        }
        let (tick, err) = g.check_run(k + 10, h).unwrap_err();
        proptest::prop_assert_eq!(tick, k, "{}", err);
        let want = match how {
            0 => format!("[[local]] {e}: player {p}'s box is empty at t = {t}: low[0] = 0, high[0] = -"),
            1 => format!("[[local]] {e}: player {p}'s box: high[0] = inf is not finite at t = {t} ("),
            _ => format!("[[local]] {e}: player {p}'s box: low[0] = NaN is not finite at t = {t} ("),
        };
        proptest::prop_assert!(err.starts_with(&want), "{}", err);
    }
}

/// Issue 38: a box that is a point at one tick is solved there (the
/// referee's own box: `x* = low = high` for its player).
#[test]
fn a_box_that_is_a_point_at_one_tick_is_solved_there() {
    let g = parse(&dipping_box(5, 2, 1, 3, 3, (2.0, 0.05, 1.0))).unwrap();
    assert!(g.check_run(40, 0.1).is_ok());
    let mut referee = Referee::new(g.model().clone());
    let mut x = vec![0.0; 5];
    for k in 0..=40 {
        referee.solve(k as f64 * 0.1, &mut x).unwrap();
    }
    referee.solve(2.0, &mut x).unwrap();
    assert_eq!(x[3], 0.0, "{x:?}");
}

/// Issue 38: an empty box at one tick is refused before the run by
/// every command (`Settings::validate`), naming the file, the entry, the
/// player, the tick and `t`; past the check's work bound the referee
/// names the entry, the player and `t` at that tick.
#[test]
fn settings_refuse_a_run_whose_box_is_empty_at_one_tick() {
    use crate::settings::{GameText, Settings};
    let mut s = Settings::paper();
    (s.players, s.dim, s.ticks, s.h) = (6, 1, 200, 0.1);
    s.predictor = crate::predictor::PredictorKind::None;
    let text = dipping_box(6, 3, 1, 3, 0, (10.3, 0.05, 1.0));
    s.game = Some(GameText {
        path: "g.toml".into(),
        text: text.clone(),
        inputs: None,
        files: Vec::new(),
    });
    let e = s.validate().unwrap_err().to_string();
    assert!(
        e.contains("g.toml: [[local]] 1: player 3's box is empty at t = 10.3: low[0] = 0, high[0] = -1 (tick 103 of the run, h = 0.1)"),
        "{e}"
    );
    s.ticks = 102;
    assert!(s.validate().is_ok());
    let g = parse(&text).unwrap();
    let mut referee = Referee::new(g.model().clone());
    let e = referee.solve(10.3, &mut [0.0; 6]).unwrap_err().to_string();
    assert!(
        e.contains("player 3's box is empty at t = 10.3: [[local]] 1: low[0] = 0, high[0] = -1"),
        "{e}"
    );
    // A NaN bound: named as such, not taken for an empty box.
    let g = parse(&dipping_box(6, 3, 1, 3, 2, (10.3, 0.05, 1.0))).unwrap();
    let mut referee = Referee::new(g.model().clone());
    let e = referee.solve(10.3, &mut [0.0; 6]).unwrap_err().to_string();
    assert!(
        e.contains("player 3's box has a bound that is not finite at t = 10.3: [[local]] 1: low[0] = NaN, high[0] = 1"),
        "{e}"
    );
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
    /// Issue 38 (extreme `[init]` boxes, as a family): wherever the
    /// `[init]` box lies (up to 1e286 either side, inside the players'
    /// boxes, across them or far from them), the game is the same and so
    /// is its equilibrium: the referee solves it, and equals the one of
    /// `[init] = [0, 1]`, with and without the budget. It had started the
    /// aggregate at the box's centre, where the residual overflowed
    /// ("did not converge ... |F(x)| = inf").
    #[test]
    fn the_referee_does_not_depend_on_where_the_init_box_lies(
        e_lo in -3.0f64..286.0,
        e_w in -3.0f64..286.0,
        negative in proptest::bool::ANY,
        shared in proptest::bool::ANY,
    ) {
        let low = if negative { -(10f64.powf(e_lo)) } else { 10f64.powf(e_lo) };
        let high = low + 10f64.powf(e_w);
        let n = 40;
        let text = example(n, shared).replace(
            "low = 0.0\nhigh = 1.0",
            &format!("low = {low:e}\nhigh = {high:e}"),
        );
        let Ok(g) = parse(&text) else {
            // Refused at load (a box too wide for N strategies to sum):
            // said by name, not this test's concern.
            return Ok(());
        };
        let plain = parse(&example(n, shared)).unwrap();
        let (mut a, mut b) = (
            Referee::new(g.model().clone()),
            Referee::new(plain.model().clone()),
        );
        let (mut x, mut want) = (vec![0.0; n], vec![0.0; n]);
        for t in [0.0, 13.7] {
            let status = a.solve(t, &mut x);
            proptest::prop_assert!(status.is_ok(), "[init] [{low:e}, {high:e}], t = {t}: {status:?}");
            b.solve(t, &mut want).unwrap();
            let e = max_diff(&x, &want);
            proptest::prop_assert!(e < 1e-9, "[init] [{low:e}, {high:e}], t = {t}: {e:e}");
        }
    }
}

/// A small game with one budget that binds (without it the strategies
/// sum to about 12 at `t = 0`, the budget is `4.8`), written at the
/// scale `s` of its coefficients: `a_i = s (1 + 0.3 cos i)`, `b = 0.8 N
/// s`. `nonlinear` adds a quartic term to every cost (`F` then is not
/// affine, and the referee goes the general way, not its closed form).
fn scaled_budget(s: f64, nonlinear: bool) -> String {
    let quartic = if nonlinear { " + 0.05*x^4" } else { "" };
    let tail = format!(
        "[[shared]]\nb = \"{s:e}*N*0.8\"\n[[shared.term]]\nplayers = \"all\"\na = [\"{s:e}*(1 + 0.3*cos(i))\"]\n"
    );
    example(6, false).replace("s)\"", &format!("s){quartic}\"")) + &tail
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
    /// Issue 38: a shared constraint is the same set at every scale `s` of
    /// `(a, b)`, so the referee's `x*` is the one of `s = 1` (to 1e-9
    /// relative) and its multiplier the one of `s = 1` over `s`, for `s`
    /// log-uniform in [1e-300, 1e300]. Before, at `s = 1e-300` the slack
    /// lay below the residual's tolerance and the referee returned the
    /// unconstrained equilibrium, outside the budget, with no error; at
    /// `s = 1e-13` its Newton system was singular.
    #[test]
    fn a_shared_budget_is_the_same_at_every_scale_of_its_coefficients(
        e in -300.0f64..300.0,
        nonlinear in proptest::bool::ANY,
    ) {
        let s = 10f64.powf(e);
        let (g, plain) = (
            parse(&scaled_budget(s, nonlinear)).unwrap(),
            parse(&scaled_budget(1.0, nonlinear)).unwrap(),
        );
        let (mut a, mut b) = (
            Referee::new(g.model().clone()),
            Referee::new(plain.model().clone()),
        );
        let (mut x, mut want) = (vec![0.0; 6], vec![0.0; 6]);
        let mut w = plain.model().scratch();
        for t in [0.0, 0.1, 0.2, 0.3, 13.7] {
            let status = a.solve(t, &mut x);
            proptest::prop_assert!(status.is_ok(), "s = {s:e}, t = {t}: {status:?}");
            b.solve(t, &mut want).unwrap();
            // The budget binds at `s = 1` and holds.
            let (mu, v) = (b.multipliers()[0], plain.model().violation(t, &want, &mut w).unwrap());
            proptest::prop_assert!(mu > 0.1 && v < 1e-12, "t = {t}: lambda {mu}, violation {v:e}");
            let top = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let d = max_diff(&x, &want);
            proptest::prop_assert!(d <= 1e-9 * top, "s = {s:e}, t = {t}: x* off by {d:e}");
            let l = a.multipliers()[0] * s;
            proptest::prop_assert!((l - mu).abs() <= 1e-9 * mu, "s = {s:e}, t = {t}: lambda s {l} vs {mu}");
        }
    }
}

#[test]
fn a_zero_normal_is_refused_by_entry() {
    // At load, naming the file and the entry.
    let text = scaled_budget(1.0, false).replace("a = [\"1e0*(1 + 0.3*cos(i))\"]", "a = [\"0\"]");
    let e = parse(&text).unwrap_err();
    assert!(
        e.contains("g.toml") && e.contains("[[shared]] 0: its normal is zero"),
        "{e}"
    );
    // At an instant where it becomes zero, by the referee.
    let text =
        scaled_budget(1.0, false).replace("a = [\"1e0*(1 + 0.3*cos(i))\"]", "a = [\"1 - t\"]");
    let g = parse(&text).unwrap();
    let mut referee = Referee::new(g.model().clone());
    let mut x = vec![0.0; 6];
    referee.solve(0.5, &mut x).unwrap();
    let e = referee.solve(1.0, &mut x).unwrap_err().to_string();
    assert!(
        e.contains("[[shared]] 0: its normal is zero") && e.ends_with("at t = 1"),
        "{e}"
    );
}

#[test]
fn a_singular_newton_system_names_its_unknown() {
    // `F_i = 0.75 x - 0.75 s - 1` (N = 3): `dx_i/ds = 1` exactly, so the
    // aggregate's root `mean x - s = 4/3` has a zero derivative in `s_0`.
    let text = example(3, false).replace(
        "J = \"0.5*c*x^2 - x*(a + sin(0.1*t) - s)\"",
        "J = \"0.5*x^2 - 0.75*x*s - x\"",
    );
    let g = parse(&text).unwrap();
    let mut referee = Referee::new(g.model().clone());
    let e = referee.solve(0.0, &mut [0.0; 3]).unwrap_err().to_string();
    assert!(e.contains("singular at t = 0, in s_0"), "{e}");
}
