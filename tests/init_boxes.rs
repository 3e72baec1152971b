//! Audit F3 (issue 38): an `[init]` box anywhere in the f64 range, on
//! every example game file: the run either runs (20 ticks, in process)
//! or is refused with one short line naming the entry, and no number in
//! it is longer than the shortest text of an f64 (a 150-digit integer
//! was printed for a box of +-1e150; an overflowing `exp` was called "not
//! strongly monotone" with a positive eigenvalue).

use proptest::prelude::*;

use nashtrack_core::{Coordinator, Row, RunFile};

/// The example games whose top-level `[init]` box is replaced. Not yet
/// the aggregative ones (`aggregative.toml`, `ev-charging.toml`): their
/// referee's checks are being changed (a box up to 7e286 ends in "the
/// reference Nash equilibrium solver did not converge", no entry named).
const GAMES: &[&str] = &[
    "nonlinear.toml",
    "cournot.toml",
    "constrained.toml",
    "cournot-markets.toml",
    "robots.toml",
];

/// The example `name` with `[init] low = lo, high = hi`.
fn with_box(name: &str, lo: f64, hi: f64) -> String {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/games/");
    let text = std::fs::read_to_string(format!("{dir}{name}")).unwrap();
    let at = text.find("[init]\nlow = ").unwrap();
    let end = at + text[at..].find("\nhigh = ").unwrap();
    let end = end + 1 + text[end + 1..].find('\n').unwrap();
    format!(
        "{}[init]\nlow = {}\nhigh = {}{}",
        &text[..at],
        toml_float(lo),
        toml_float(hi),
        &text[end..]
    )
}

fn toml_float(v: f64) -> String {
    match v {
        v if v.is_nan() => "nan".into(),
        v if v == f64::INFINITY => "inf".into(),
        v if v == f64::NEG_INFINITY => "-inf".into(),
        v => format!("{v:e}"),
    }
}

/// Numbers anywhere in the f64 range: any bits, any power of ten, the
/// edges (subnormals, the largest finite), and a few plain ones.
fn number() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<f64>(),
        (-324i32..=308, any::<bool>(), 1.0f64..10.0)
            .prop_map(|(e, neg, m)| { (if neg { -m } else { m }) * 10f64.powi(e) }),
        // Where a box is allowed but `exp` and powers overflow.
        (2i32..=160, any::<bool>(), 1.0f64..10.0)
            .prop_map(|(e, neg, m)| { (if neg { -m } else { m }) * 10f64.powi(e) }),
        prop::sample::select(vec![
            0.0,
            -0.0,
            5e-324,
            -5e-324,
            f64::MAX,
            f64::MIN,
            f64::INFINITY,
            700.0,
            710.0,
            -1.0,
            1.0,
            1e150,
            -1e150,
        ]),
    ]
}

/// Runs the run file `run` on game `name`, holding `game`, for 20 ticks.
fn run(name: &str, game: &str) -> Result<(), String> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/games/");
    let file = RunFile::from_toml(&format!("game = \"{name}\"\nticks = 20\n"))
        .map_err(|e| e.to_string())?;
    let read = |p: &str| match p == name {
        true => Ok(game.to_string()),
        false => std::fs::read_to_string(format!("{dir}{p}")).map_err(|e| e.to_string()),
    };
    let s = file.settings_with(&read).map_err(|e| e.to_string())?;
    let spec = s.validate().map_err(|e| e.to_string())?;
    let mut sim = nashtrack_sim::Simulation::new(&spec).map_err(|e| e.to_string())?;
    sim.run(&mut |_: &Row, _: &Coordinator| {})
        .map_err(|e| e.to_string())
}

/// The longest run of number characters in `e` that holds a digit.
fn longest_number(e: &str) -> usize {
    e.split(|c: char| !(c.is_ascii_digit() || ".eE+-".contains(c)))
        .filter(|w| w.chars().any(|c| c.is_ascii_digit()))
        .map(str::len)
        .max()
        .unwrap_or(0)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn any_init_box_runs_or_is_refused_in_one_short_line(
        name in prop::sample::select(GAMES),
        (lo, hi) in prop_oneof![
            (number(), number()).prop_map(|(a, b)| if a <= b { (a, b) } else { (b, a) }),
            number().prop_map(|v| (-v.abs(), v.abs())),
        ],
    ) {
        let game = with_box(name, lo, hi);
        if let Err(e) = run(name, &game) {
            let at = format!("{name} [init] low = {}, high = {}", toml_float(lo), toml_float(hi));
            prop_assert!(!e.contains('\n') && e.len() <= 300, "{at}: {} bytes: {e}", e.len());
            // The shortest text of any f64 has at most 24 characters.
            prop_assert!(longest_number(&e) <= 24, "{at}: {e}");
            prop_assert!(!e.contains("internal error") && !e.contains("panicked"), "{at}: {e}");
            let named = ["[init]", "[[cost]]", "low", "high", "player "].iter().any(|w| e.contains(w));
            prop_assert!(named, "{at}: {e}");
            // "Not strongly monotone" never with a positive eigenvalue.
            if let Some((_, rest)) = e.split_once("smallest eigenvalue ") {
                let mu: f64 = rest.split([' ', ',']).next().unwrap().parse().unwrap();
                prop_assert!(mu.is_nan() || mu <= 0.0, "{at}: {e}");
            }
        }
    }
}

/// The audit's boxes on the nonlinear game: `exp(x)` overflows, and the
/// message says so, naming the player's cost and a short point.
#[test]
fn an_overflowing_cost_is_named_as_not_finite() {
    for v in [1e150, 1000.0] {
        let e = run("nonlinear.toml", &with_box("nonlinear.toml", -v, v)).unwrap_err();
        assert!(
            e.contains("cost (its [[cost]] entry)") && e.contains("not finite at x = ["),
            "{e}"
        );
        assert!(!e.contains("monotone"), "{e}");
        assert!(e.len() <= 300 && longest_number(&e) <= 12, "{e}");
    }
}
