//! The `[[local]]` and `[[shared]]` tables of a game file, read and
//! validated (docs/constraints.md).
//!
//! ```toml
//! [[local]]                      # a box; omit low or high for a one-sided box
//! player = 0
//! low  = ["-1", "-1"]
//! high = ["1.5 + 0.5*sin(0.1*t)", "1.5"]
//! [[local]]                      # a ball |x_2 - centre| <= radius
//! player = 2
//! centre = ["0.5*cos(0.05*t)", "0"]
//! radius = "1"
//! [[local]]                      # a halfspace a . x_3 <= b
//! player = 3
//! a = ["1", "1"]
//! b = "1 + 0.5*sin(0.2*t)"
//! [[shared]]                     # sum_i a_i . x_i <= b
//! b = "6 + 1.5*sin(0.05*t)"
//! [[shared.term]]
//! player = 0
//! a = ["1"]
//! ```
//!
//! Every entry is a formula of `t` and the params (a plain number too).
//! Errors name the player, the entry and the key; the caller adds the
//! file.

use std::collections::BTreeMap;

use serde::Deserialize;

use super::{Constraints, LocalSet, SetAt, SetsAt, Shared, TimeFn};
use crate::formula::{self, TIME};
use crate::ids::{PlayerId, Shape};

/// A bound: a formula, or a plain number.
#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
pub enum RawFormula {
    /// A formula of `t` and the params.
    Text(String),
    /// A number.
    Number(f64),
}

/// One `[[local]]` table.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLocal {
    player: usize,
    #[serde(default)]
    low: Option<Vec<RawFormula>>,
    #[serde(default)]
    high: Option<Vec<RawFormula>>,
    #[serde(default)]
    centre: Option<Vec<RawFormula>>,
    #[serde(default)]
    radius: Option<RawFormula>,
    #[serde(default)]
    a: Option<Vec<RawFormula>>,
    #[serde(default)]
    b: Option<RawFormula>,
}

/// One `[[shared]]` table.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawShared {
    b: RawFormula,
    #[serde(default)]
    term: Vec<RawTerm>,
}

/// One `[[shared.term]]` table.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawTerm {
    player: usize,
    a: Vec<RawFormula>,
}

/// The instants at which the sets are checked: `samples` points of
/// `[0, horizon]`.
fn instants(horizon: f64, samples: usize) -> impl Iterator<Item = f64> {
    (0..samples).map(move |k| match samples {
        1 => 0.0,
        _ => horizon * k as f64 / (samples - 1) as f64,
    })
}

/// Compiles a formula of `t` and the params only (an input's default).
pub fn time_formula(
    f: &RawFormula,
    params: &BTreeMap<String, f64>,
) -> Result<crate::formula::Program, String> {
    let text = match f {
        RawFormula::Number(v) if v.is_finite() => return Ok(formula::Expr::Const(*v).compile()),
        RawFormula::Number(v) => return Err(format!("{v} is not a finite number")),
        RawFormula::Text(t) => t,
    };
    let var = |name: &str| (name == "t").then_some(TIME);
    let constant = |name: &str| params.get(name).copied();
    formula::parse(text, &var, &constant)
        .map(|e| e.compile())
        .map_err(|e| {
            let mut s = e.to_string();
            if s.contains("unknown variable") {
                s.push_str(" (a default may read t and the params only)");
            }
            s
        })
}

/// Compiles one bound: `t` and the params only.
fn bound(f: &RawFormula, params: &BTreeMap<String, f64>) -> Result<TimeFn, String> {
    let text = match f {
        RawFormula::Number(v) if v.is_finite() => return Ok(TimeFn::constant(*v)),
        RawFormula::Number(v) => return Err(format!("{v} is not a finite number")),
        RawFormula::Text(t) => t,
    };
    let var = |name: &str| (name == "t").then_some(TIME);
    let constant = |name: &str| params.get(name).copied();
    let e = formula::parse(text, &var, &constant).map_err(|e| {
        let mut s = e.to_string();
        if s.contains("unknown variable") {
            s.push_str(" (a bound may read t and the params, not the strategies)");
        }
        s
    })?;
    let constant = e.constant();
    Ok(TimeFn::new(e.compile(), constant))
}

fn vector(
    fs: &[RawFormula],
    d: usize,
    key: &str,
    params: &BTreeMap<String, f64>,
) -> Result<Vec<TimeFn>, String> {
    if fs.len() != d {
        return Err(format!(
            "{key}: dimension mismatch: {} entries, but dim = {d}",
            fs.len()
        ));
    }
    fs.iter()
        .enumerate()
        .map(|(c, f)| bound(f, params).map_err(|e| format!("{key}[{c}]: {e}")))
        .collect()
}

/// Reads and checks the constraint tables of a game of `shape`:
/// `None` when there are none. The sets are checked at `samples` instants
/// of `[0, horizon]` (the file's `[check]`): a box with `low > high`, a
/// radius that is not positive, a normal `a` that is zero, an empty
/// intersection.
pub fn build(
    shape: Shape,
    params: &BTreeMap<String, f64>,
    local: &[RawLocal],
    shared: &[RawShared],
    horizon: f64,
    samples: usize,
) -> Result<Option<Constraints>, String> {
    if local.is_empty() && shared.is_empty() {
        return Ok(None);
    }
    let d = shape.dim;
    let mut sets: Vec<Vec<LocalSet>> = vec![Vec::new(); shape.players];
    let mut entries: Vec<Vec<usize>> = vec![Vec::new(); shape.players];
    for (n, l) in local.iter().enumerate() {
        let i = l.player;
        if i >= shape.players {
            return Err(format!(
                "[[local]] {n}: player {i}: players are 0..{}",
                shape.players
            ));
        }
        let at = |what: String| format!("player {i}: [[local]] {n}: {what}");
        let kinds = [
            l.low.is_some() || l.high.is_some(),
            l.centre.is_some() || l.radius.is_some(),
            l.a.is_some() || l.b.is_some(),
        ];
        let set = match kinds {
            [true, false, false] => {
                let side = |v: &Option<Vec<RawFormula>>, key: &str| match v {
                    None => Ok(vec![None; d]),
                    Some(fs) => vector(fs, d, key, params).map(|v| v.into_iter().map(Some).collect()),
                };
                LocalSet::Box {
                    low: side(&l.low, "low").map_err(at)?,
                    high: side(&l.high, "high").map_err(at)?,
                }
            }
            [false, true, false] => {
                let centre = l
                    .centre
                    .as_deref()
                    .ok_or_else(|| at("a ball needs `centre`".into()))?;
                let radius = l
                    .radius
                    .as_ref()
                    .ok_or_else(|| at("a ball needs `radius`".into()))?;
                LocalSet::Ball {
                    centre: vector(centre, d, "centre", params).map_err(at)?,
                    radius: bound(radius, params).map_err(|e| at(format!("radius: {e}")))?,
                }
            }
            [false, false, true] => {
                let a = l
                    .a
                    .as_deref()
                    .ok_or_else(|| at("a halfspace needs `a`".into()))?;
                let b = l
                    .b
                    .as_ref()
                    .ok_or_else(|| at("a halfspace needs `b`".into()))?;
                LocalSet::Halfspace {
                    a: vector(a, d, "a", params).map_err(at)?,
                    b: bound(b, params).map_err(|e| at(format!("b: {e}")))?,
                }
            }
            [false, false, false] => {
                return Err(at(
                    "no set: give low and/or high (a box), centre and radius (a ball), or a and b (a halfspace)".into(),
                ))
            }
            _ => {
                return Err(at(
                    "keys of different kinds: a [[local]] entry is one box (low, high), one ball (centre, radius) or one halfspace (a, b)".into(),
                ))
            }
        };
        sets[i].push(set);
        entries[i].push(n);
    }
    let mut shared_out = Vec::with_capacity(shared.len());
    for (n, s) in shared.iter().enumerate() {
        let at = |what: String| format!("[[shared]] {n}: {what}");
        if s.term.is_empty() {
            return Err(at(
                "no [[shared.term]]: a shared constraint needs at least one player's term".into(),
            ));
        }
        let b = bound(&s.b, params).map_err(|e| at(format!("b: {e}")))?;
        let mut terms: Vec<(PlayerId, Vec<TimeFn>)> = Vec::with_capacity(s.term.len());
        for term in &s.term {
            let i = term.player;
            if i >= shape.players {
                return Err(at(format!(
                    "[[shared.term]] for player {i}: players are 0..{}",
                    shape.players
                )));
            }
            let p = PlayerId(i as u32);
            if terms.iter().any(|(q, _)| *q == p) {
                return Err(at(format!("player {i} has two [[shared.term]] entries")));
            }
            let a = vector(&term.a, d, "a", params).map_err(|e| at(format!("player {i}: {e}")))?;
            terms.push((p, a));
        }
        terms.sort_by_key(|(p, _)| *p);
        shared_out.push(Shared { b, terms }.in_own_scale(&mut Vec::new()));
    }
    let c = Constraints::new(shape, sets, entries, shared_out);
    let mut stack = Vec::new();
    for t in instants(horizon, samples) {
        check_at(&c, t, &mut stack)?;
    }
    Ok(Some(c))
}

/// Checks every set and shared constraint at instant `t`: finite bounds,
/// `low <= high`, a positive radius, a nonzero normal, a nonempty
/// intersection per player, a shared constraint that constrains
/// something. The error names the player, the `[[local]]` or
/// `[[shared]]` entry and the key.
pub fn check_at(c: &Constraints, t: f64, stack: &mut Vec<f64>) -> Result<(), String> {
    let shape = c.shape();
    let d = shape.dim;
    for i in 0..shape.players {
        let p = PlayerId(i as u32);
        let own = c.local(p);
        for (k, set) in own.iter().enumerate() {
            let n = c.entry(p, k);
            check_one(set, t, stack)
                .map_err(|what| format!("player {i}: [[local]] {n}: {what}"))?;
        }
        if own.len() < 2 {
            continue;
        }
        let at_t = SetsAt::new(d, own.iter().map(|s| s.at(t, stack)).collect());
        if at_t.sets().iter().any(|s| s.is_empty()) {
            return Err(format!(
                "player {i}: [[local]]: the boxes' intersection is empty at t = {t}"
            ));
        }
        // Two projections: of the origin, and of a point off every axis
        // at the sets' scale. A single-point intersection (a disc tangent
        // to a halfspace) projects the first when it lies on the common
        // normal, but no point off that line: no multipliers exist.
        let scale = set_scale(&at_t);
        let mut x = vec![0.0; d];
        let mut r = at_t.project(&mut x);
        if r.converged {
            x = (0..d)
                .map(|k| scale * (0.7 + 0.3 * (1.3 * k as f64 + 0.4).sin()))
                .collect();
            r = at_t.project(&mut x);
        }
        if !r.converged {
            let named: Vec<String> = (0..own.len()).map(|k| c.entry(p, k).to_string()).collect();
            return Err(format!(
                "player {i}: [[local]] {}: the sets' intersection is empty at t = {t}, or a single point, or too thin to project onto (the projection did not converge; its last point is {:.3e} from the farthest set)",
                named.join(", "),
                at_t.largest_distance(&x)
            ));
        }
    }
    for (n, s) in c.shared().iter().enumerate() {
        let at = |what: String| format!("[[shared]] {n}: {what}");
        let zero = s
            .terms
            .iter()
            .all(|(_, a)| a.iter().all(|f| f.eval(t, stack) == 0.0));
        if zero {
            return Err(at(format!(
                "a: every term's `a` is zero at t = {t}: the constraint constrains nothing"
            )));
        }
        let v = s.b.eval(t, stack);
        if !v.is_finite() {
            return Err(at(format!("b: {v} is not finite at t = {t}")));
        }
        for (p, a) in &s.terms {
            if let Some(k) = a.iter().position(|f| !f.eval(t, stack).is_finite()) {
                return Err(at(format!(
                    "player {}: a[{k}] is not finite at t = {t}",
                    p.0
                )));
            }
        }
        let least = least_sum(c, s, t, stack);
        let slack = 1e-9 * (1.0 + v.abs() + least.abs());
        if least.is_finite() && least > v + slack {
            return Err(at(format!(
                "cannot be met at t = {t} within the players' own sets: sum_i a_i . x_i is at least {} there, above b = {}",
                crate::numbers::shown(least),
                crate::numbers::shown(v)
            )));
        }
    }
    Ok(())
}

/// A lower bound of `sum_i a_i . x_i` over the players' own sets at `t`
/// (issue 38: a shared constraint that no strategy in them meets is
/// refused by name, not left to the referee's "did not converge"): the
/// constraint is separable, so each player's least `a_i . x_i` over its
/// intersection is at least its least over any one of its sets (a box's
/// and a ball's in closed form; a halfspace, or no set, bounds nothing).
/// `-inf` when some term is unbounded below.
fn least_sum(c: &Constraints, s: &Shared, t: f64, stack: &mut Vec<f64>) -> f64 {
    let mut sum = 0.0;
    for (p, a) in &s.terms {
        let a: Vec<f64> = a.iter().map(|f| f.eval(t, stack)).collect();
        if a.iter().all(|v| *v == 0.0) {
            continue;
        }
        let mut best = f64::NEG_INFINITY;
        for set in c.local(*p) {
            let least = match set.at(t, stack) {
                SetAt::Box { lo, hi } => a
                    .iter()
                    .zip(lo.iter().zip(&hi))
                    .map(|(a, (lo, hi))| match *a {
                        0.0 => 0.0,
                        a if a > 0.0 => a * lo,
                        a => a * hi,
                    })
                    .sum(),
                SetAt::Ball { c, r } => {
                    let norm = a.iter().map(|v| v * v).sum::<f64>().sqrt();
                    a.iter().zip(&c).map(|(a, c)| a * c).sum::<f64>() - r * norm
                }
                SetAt::Half { .. } => f64::NEG_INFINITY,
            };
            if !least.is_nan() {
                best = best.max(least);
            }
        }
        sum += best;
    }
    sum
}

/// A length of the sets' size: `2 (1 + ` the largest finite bound,
/// centre entry, radius or offset`)`.
fn set_scale(sets: &SetsAt) -> f64 {
    let mut big: f64 = 0.0;
    let mut see = |v: f64| {
        if v.is_finite() {
            big = big.max(v.abs());
        }
    };
    for s in sets.sets() {
        match s {
            SetAt::Box { lo, hi } => lo.iter().chain(hi).for_each(|v| see(*v)),
            SetAt::Ball { c, r } => {
                c.iter().for_each(|v| see(*v));
                see(*r);
            }
            SetAt::Half { b, .. } => see(*b),
        }
    }
    2.0 * (1.0 + big)
}

/// One set at one instant: finite bounds, `low <= high`, a positive
/// radius, a nonzero normal.
fn check_one(set: &LocalSet, t: f64, stack: &mut Vec<f64>) -> Result<(), String> {
    let mut v = |f: &TimeFn| f.eval(t, stack);
    let finite = |key: &str, c: usize, v: Option<f64>| match v {
        Some(v) if !v.is_finite() => Err(format!(
            "{key}[{c}]: {v} is not finite at t = {t} (leave the key out for no bound)"
        )),
        _ => Ok(()),
    };
    match set {
        LocalSet::Box { low, high } => {
            for (c, (lo, hi)) in low.iter().zip(high).enumerate() {
                let (l, h) = (lo.as_ref().map(&mut v), hi.as_ref().map(&mut v));
                finite("low", c, l)?;
                finite("high", c, h)?;
                let (l, h) = (l.unwrap_or(f64::NEG_INFINITY), h.unwrap_or(f64::INFINITY));
                if l > h {
                    return Err(format!(
                        "low[{c}] = {l} > high[{c}] = {h} at t = {t}: the box is empty"
                    ));
                }
            }
        }
        LocalSet::Ball { centre, radius } => {
            let r = v(radius);
            if !(r.is_finite() && r > 0.0) {
                return Err(format!("radius: must be positive, got {r} at t = {t}"));
            }
            for (c, f) in centre.iter().enumerate() {
                let x = v(f);
                if !x.is_finite() {
                    return Err(format!("centre[{c}]: {x} is not finite at t = {t}"));
                }
            }
        }
        LocalSet::Halfspace { a, b } => {
            let vals: Vec<f64> = a.iter().map(&mut v).collect();
            if let Some(c) = vals.iter().position(|x| !x.is_finite()) {
                return Err(format!("a[{c}]: {} is not finite at t = {t}", vals[c]));
            }
            if vals.iter().all(|x| *x == 0.0) {
                return Err(format!("a: must not be zero, got zero at t = {t}"));
            }
            let b = v(b);
            if !b.is_finite() {
                return Err(format!("b: {b} is not finite at t = {t}"));
            }
            if super::project::unit_halfspace(&vals, b).is_none() {
                let big = vals.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                return Err(format!(
                    "a: a normal this small (largest entry {big:e}) puts b / |a| beyond the f64 range (b = {b:e}) at t = {t}: scale a and b together"
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::games::file::FileGame;

    /// Issue 38: a budget is divided by the power of two nearest its
    /// coefficients' root mean square (`Shared::in_own_scale`); the
    /// examples' are of order one, so they are left exactly as written
    /// (their traces and the docs' figures unchanged), and one written at
    /// `1e-13` is scaled.
    #[test]
    fn the_examples_budgets_are_left_as_written_and_a_tiny_one_is_scaled() {
        use crate::game::Game;
        let scales = |game: &FileGame| -> Vec<i32> {
            let c = game.constraints().unwrap();
            c.shared()
                .iter()
                .flat_map(|s| {
                    std::iter::once(s.b.scale)
                        .chain(s.terms.iter().flat_map(|(_, a)| a.iter().map(|f| f.scale)))
                })
                .collect()
        };
        for name in ["constrained.toml", "cournot-markets.toml"] {
            let path = format!("{}/../../examples/games/{name}", env!("CARGO_MANIFEST_DIR"));
            let game = FileGame::parse(name, &std::fs::read_to_string(path).unwrap()).unwrap();
            let all = scales(&game);
            assert!(
                !all.is_empty() && all.iter().all(|&e| e == 0),
                "{name}: {all:?}"
            );
        }
        let text = "players = 2\ndim = 1\n[[cost]]\nplayer = 0\nJ = \"0.5*(x0 - 1)^2\"\n[[cost]]\nplayer = 1\nJ = \"0.5*(x1 - 1)^2\"\n[[shared]]\nb = 0.8e-13\n[[shared.term]]\nplayer = 0\na = [1e-13]\n[[shared.term]]\nplayer = 1\na = [1e-13]\n";
        let game = FileGame::parse("g.toml", text).unwrap();
        assert_eq!(scales(&game), vec![-43; 3]);
    }

    const HEAD: &str = "players = 2\ndim = 2\n[[cost]]\nplayer = 0\nJ = \"0.5*(x0_0^2 + x0_1^2)\"\n[[cost]]\nplayer = 1\nJ = \"0.5*(x1_0^2 + x1_1^2)\"\n";

    fn refusal(tail: &str) -> String {
        FileGame::parse("g.toml", &format!("{HEAD}{tail}"))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn bad_constraints_are_refused_with_the_file_the_player_and_the_key() {
        let cases: &[(&str, &str)] = &[
            (
                "[[local]]\nplayer = 0\nlow = [\"1\", \"0\"]\nhigh = [\"0\", \"1\"]\n",
                "g.toml: player 0: [[local]] 0: low[0] = 1 > high[0] = 0 at t = 0: the box is empty",
            ),
            (
                "[[local]]\nplayer = 1\nlow = [\"0\", \"0\"]\nhigh = [\"1\", \"sin(t)\"]\n",
                "g.toml: player 1: [[local]] 0: low[1] = 0 > high[1] = ",
            ),
            (
                "[[local]]\nplayer = 1\ncentre = [\"0\", \"0\"]\nradius = \"0\"\n",
                "g.toml: player 1: [[local]] 0: radius: must be positive, got 0 at t = 0",
            ),
            (
                "[[local]]\nplayer = 1\ncentre = [\"0\", \"0\"]\nradius = \"1 - t\"\n",
                "g.toml: player 1: [[local]] 0: radius: must be positive, got ",
            ),
            (
                "[[local]]\nplayer = 0\na = [\"0\", \"0\"]\nb = \"1\"\n",
                "g.toml: player 0: [[local]] 0: a: must not be zero",
            ),
            (
                "[[local]]\nplayer = 0\na = [\"1e-300\", \"0\"]\nb = \"1e10\"\n",
                "g.toml: player 0: [[local]] 0: a: a normal this small (largest entry 1e-300) puts b / |a| beyond the f64 range (b = 1e10) at t = 0",
            ),
            (
                "[[local]]\nplayer = 0\nlow = [\"0\"]\n",
                "g.toml: player 0: [[local]] 0: low: dimension mismatch: 1 entries, but dim = 2",
            ),
            (
                "[[local]]\nplayer = 0\ncentre = [\"0\", \"0\", \"0\"]\nradius = \"1\"\n",
                "g.toml: player 0: [[local]] 0: centre: dimension mismatch: 3 entries, but dim = 2",
            ),
            (
                "[[local]]\nplayer = 0\nlow = [\"x1_0\", \"0\"]\n",
                "g.toml: player 0: [[local]] 0: low[0]: column 1: unknown variable `x1_0` (a bound may read t and the params, not the strategies)",
            ),
            (
                "[[local]]\nplayer = 0\nlow = [\"0\", \"0\"]\nradius = \"1\"\n",
                "g.toml: player 0: [[local]] 0: keys of different kinds",
            ),
            (
                "[[local]]\nplayer = 0\n",
                "g.toml: player 0: [[local]] 0: no set",
            ),
            (
                "[[local]]\nplayer = 0\ncentre = [\"0\", \"0\"]\n",
                "g.toml: player 0: [[local]] 0: a ball needs `radius`",
            ),
            (
                "[[local]]\nplayer = 5\nlow = [\"0\", \"0\"]\n",
                "g.toml: [[local]] 0: player 5: players are 0..2",
            ),
            (
                "[[local]]\nplayer = 0\na = [\"1\", \"0\"]\nb = \"-1\"\n[[local]]\nplayer = 0\nlow = [\"0\", \"0\"]\n",
                "g.toml: player 0: [[local]] 0, 1: the sets' intersection is empty at t = 0, or a single point",
            ),
            (
                "[[shared]]\nb = \"1\"\n",
                "g.toml: [[shared]] 0: no [[shared.term]]",
            ),
            (
                "[[shared]]\nb = \"1\"\n[[shared.term]]\nplayer = 0\na = [\"0\", \"0\"]\n",
                "g.toml: [[shared]] 0: a: every term's `a` is zero at t = 0",
            ),
            (
                "[[shared]]\nb = \"1\"\n[[shared.term]]\nplayer = 0\na = [\"1\"]\n",
                "g.toml: [[shared]] 0: player 0: a: dimension mismatch: 1 entries, but dim = 2",
            ),
            (
                "[[shared]]\nb = \"1\"\n[[shared.term]]\nplayer = 3\na = [\"1\", \"1\"]\n",
                "g.toml: [[shared]] 0: [[shared.term]] for player 3: players are 0..2",
            ),
            (
                "[[shared]]\nb = \"1\"\n[[shared.term]]\nplayer = 0\na = [\"1\", \"1\"]\n[[shared.term]]\nplayer = 0\na = [\"1\", \"1\"]\n",
                "g.toml: [[shared]] 0: player 0 has two [[shared.term]] entries",
            ),
            (
                "[[local]]\nplayer = 0\nlow = [\"0\", \"0\"]\nside = 1\n",
                "g.toml: TOML parse error",
            ),
        ];
        for (tail, want) in cases {
            let got = refusal(tail);
            assert!(got.starts_with(want), "got  {got}\nwant {want}");
        }
    }

    #[test]
    fn numbers_and_one_sided_boxes_are_accepted() {
        let g = FileGame::parse(
            "g.toml",
            &format!("{HEAD}[[local]]\nplayer = 0\nlow = [-1, 0.5]\n[[shared]]\nb = 3\n[[shared.term]]\nplayer = 1\na = [1, \"2*cos(t)\"]\n"),
        )
        .unwrap();
        let c = crate::game::Game::constraints(&g).unwrap();
        assert_eq!(c.multipliers(), 1);
        let mut stack = Vec::new();
        // x_0 = (-2, 0) is 1 below the box; x_1 = (2, 1) at t = 0 has
        // 2 + 2 - 3 = 1 of excess over the shared constraint.
        let v = c.violation(0.0, &[-2.0, 0.5, 2.0, 1.0], &mut stack);
        assert!((v - 1.0).abs() < 1e-15, "{v}");
        // A player process keeps its own sets and terms only.
        let only = g.only(crate::ids::PlayerId(1));
        let c1 = crate::game::Game::constraints(&only).unwrap();
        assert!(c1.local(crate::ids::PlayerId(0)).is_empty());
        assert_eq!(c1.shared()[0].terms.len(), 1);
        let only0 = g.only(crate::ids::PlayerId(0));
        let c0 = crate::game::Game::constraints(&only0).unwrap();
        assert!(c0.shared()[0].terms.is_empty());
        assert_eq!(c0.local(crate::ids::PlayerId(0)).len(), 1);
    }

    proptest::proptest! {
        /// Issue 38: a shared budget that the players' own sets (a box or
        /// a ball each, drawn over six orders of magnitude) cannot meet is
        /// refused naming the `[[shared]]` entry, and one they can meet is
        /// accepted: with one set per player the bound is the exact least
        /// `sum_i a_i . x_i`.
        #[test]
        fn a_budget_the_sets_cannot_meet_is_refused_by_name(
            lo in proptest::array::uniform4(-1e6..1e6f64),
            w in proptest::array::uniform4(0.0..1e6f64),
            a in proptest::array::uniform4(-10.0..10.0f64),
            ball in proptest::bool::ANY,
            off in -1e6..1e6f64,
        ) {
            // Player 0 in a box, player 1 in a box or a ball.
            let boxes = format!("[[local]]\nplayer = 0\nlow = [{:e}, {:e}]\nhigh = [{:e}, {:e}]\n", lo[0], lo[1], lo[0] + w[0], lo[1] + w[1]);
            let one = match ball {
                false => format!("[[local]]\nplayer = 1\nlow = [{:e}, {:e}]\nhigh = [{:e}, {:e}]\n", lo[2], lo[3], lo[2] + w[2], lo[3] + w[3]),
                true => format!("[[local]]\nplayer = 1\ncentre = [{:e}, {:e}]\nradius = {:e}\n", lo[2], lo[3], w[2] + 1.0),
            };
            let least0: f64 = (0..2).map(|k| if a[k] > 0.0 { a[k] * lo[k] } else { a[k] * (lo[k] + w[k]) }).sum();
            let least1 = match ball {
                false => (2..4).map(|k| if a[k] > 0.0 { a[k] * lo[k] } else { a[k] * (lo[k] + w[k]) }).sum::<f64>(),
                true => a[2] * lo[2] + a[3] * lo[3] - (w[2] + 1.0) * a[2].hypot(a[3]),
            };
            let least = least0 + least1;
            let b = least + off;
            let shared = format!("[[shared]]\nb = {b:e}\n[[shared.term]]\nplayer = 0\na = [{:e}, {:e}]\n[[shared.term]]\nplayer = 1\na = [{:e}, {:e}]\n", a[0], a[1], a[2], a[3]);
            let got = FileGame::parse("g.toml", &format!("{HEAD}{boxes}{one}{shared}"));
            let margin = 1e-6 * (1.0 + b.abs() + least.abs());
            if off < -margin {
                let e = got.unwrap_err().to_string();
                proptest::prop_assert!(e.starts_with("g.toml: [[shared]] 0: cannot be met at t = 0 within the players' own sets"), "{}", e);
            } else if off > margin {
                proptest::prop_assert!(got.is_ok(), "{:?}", got.err());
            }
        }
    }

    /// Issue 38: the referee asked for an instant whose box is empty (a
    /// tick the run's checks did not sample) names the box's entry, not
    /// only its residual.
    #[test]
    fn the_referee_names_a_set_that_is_degenerate_at_its_instant() {
        let g = FileGame::parse(
            "g.toml",
            &format!("{HEAD}[[local]]\nplayer = 0\nlow = [\"max(0, 1 - 2000*abs(t - 50.5))\", \"-1\"]\nhigh = [\"0.5\", \"1\"]\n"),
        )
        .unwrap();
        let mut solver = crate::solver::NashSolver::new(std::sync::Arc::new(g)).unwrap();
        let mut x = vec![0.0; 4];
        solver.solve(50.4, &mut x).unwrap();
        let e = solver.solve(50.5, &mut x).unwrap_err().to_string();
        assert!(
            e.ends_with("the sets are degenerate at this instant: player 0: [[local]] 0: low[0] = 1 > high[0] = 0.5 at t = 50.5: the box is empty"),
            "{e}"
        );
    }

    /// The `violation` of a player with several sets is the distance to
    /// their intersection: a point 0.1 above a lens 1e-4 wide is 4.9e-3
    /// from the disc, inside the halfspace, and 0.086 from the lens (its
    /// corner `(0.9999, sqrt(1 - 0.9999^2))`).
    #[test]
    fn the_violation_is_the_distance_to_the_intersection() {
        let g = FileGame::parse(
            "g.toml",
            &format!("{HEAD}[[local]]\nplayer = 0\ncentre = [0, 0]\nradius = 1\n[[local]]\nplayer = 0\na = [-1, 0]\nb = -0.9999\n"),
        )
        .unwrap();
        let c = crate::game::Game::constraints(&g).unwrap();
        let x = [0.99995, 0.1, 0.0, 0.0];
        let v = c.violation(0.0, &x, &mut Vec::new());
        let corner = [0.9999f64, (1.0f64 - 0.9999 * 0.9999).sqrt()];
        let want = (x[0] - corner[0]).hypot(x[1] - corner[1]);
        assert!((v - want).abs() < 1e-12, "{v} against {want}");
        assert!((want - 0.0859).abs() < 1e-4 && v > 17.0 * 4.9e-3, "{v}");
    }
}
