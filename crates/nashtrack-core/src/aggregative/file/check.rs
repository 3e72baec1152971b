//! What an aggregative game file's model is checked for once built: its
//! boxes and budgets at an instant, and the estimate of Assumption 2's
//! constants.

use crate::aggregative::{budget, Model, NONE};
use crate::game::MonotonicityConstants;
use crate::numbers::shown;

/// Checks the game at one instant: every player's box non-empty and
/// finite where given, `b` finite. The costs are checked at the run's
/// own instants by [`check_run`] (the settings know the run), and the
/// boxes again there.
pub(crate) fn check_instant(model: &Model, t: f64) -> Result<(), String> {
    let (n, d) = (model.shape.players, model.shape.dim);
    let mut w = model.scratch();
    let (mut lo, mut hi) = (vec![0.0; d], vec![0.0; d]);
    for i in 0..n {
        if model.box_of[i] == NONE {
            continue;
        }
        model.bounds(i, t, &mut lo, &mut hi, &mut w);
        for r in 0..d {
            if let Some(e) = box_error(model.box_of[i], i, r, &format!("at t = {t}"), lo[r], hi[r])
            {
                return Err(e);
            }
        }
    }
    let mut b = vec![0.0; model.shared.len()];
    model.b(t, &mut b, &mut w);
    for (k, v) in b.iter().enumerate() {
        if !v.is_finite() {
            return Err(format!(
                "[[shared]] {k}: b = {v} at t = {t}: must be finite"
            ));
        }
    }
    shared_normals(model, t, &b)
}

/// Every shared constraint's normal at `t` finite and not zero, and `b /
/// |a|` within the f64 range: what the referee solves in its own scale
/// ([`crate::aggregative::budget`]), by entry. A constraint that reads an
/// input is left to the referee (the input's value at `t` may not be
/// known yet), which refuses a degenerate one at its tick the same way.
fn shared_normals(model: &Model, t: f64, b: &[f64]) -> Result<(), String> {
    let (n, d, m) = (model.shape.players, model.shape.dim, model.shared.len());
    if m == 0 {
        return Ok(());
    }
    let mut rows = vec![0.0; n * m * d];
    let mut lanes = super::super::lanes::Lanes::new(model);
    model.all_rows(t, &mut lanes, &mut rows);
    for (k, sh) in model.shared.iter().enumerate() {
        let live = std::iter::once(&sh.b)
            .chain(sh.terms.iter().flatten())
            .any(crate::formula::Program::reads_slots);
        if !live {
            budget::exponent(&rows, m, d, k, b[k]).map_err(|e| format!("{e} at t = {t}"))?;
        }
    }
    Ok(())
}

/// What is wrong with player `i`'s box (of `[[local]] entry`) at
/// coordinate `r` and the instant `when` (`at t = ..`), if anything: a bound that is not
/// finite (as in per-player files: a box's bounds are numbers), or
/// `low > high`. A point, `low == high`, is a box (per-player files take
/// a single box that is a point too).
fn box_error(entry: u32, i: usize, r: usize, when: &str, lo: f64, hi: f64) -> Option<String> {
    let at = format!("[[local]] {entry}: player {i}'s box");
    for (key, v) in [("low", lo), ("high", hi)] {
        if !v.is_finite() {
            return Some(format!(
                "{at}: {key}[{r}] = {} is not finite {when} (a box's bounds are finite; leave the player out of every [[local]] for no box)",
                shown(v)
            ));
        }
    }
    (lo > hi).then(|| {
        format!(
            "{at} is empty {when}: low[{r}] = {}, high[{r}] = {}",
            shown(lo),
            shown(hi)
        )
    })
}

/// Assumption 2's constants, estimated at sampled strategies of a few
/// players: `mu >= min_i lambda_min(sym dF_i/dx) - max_i |dF_i/ds|_2`
/// (the aggregate's term `(1/N) [dF_i/ds] 1^T` has norm at most
/// `max_i |dF_i/ds|`), `theta_i` and `theta_{-i}` from the same
/// derivatives. Estimates (a sample), as for nonlinear game files.
pub(super) fn estimate_constants(model: &Model) -> MonotonicityConstants {
    let (n, d) = (model.shape.players, model.shape.dim);
    let mut w = model.scratch();
    let (mut f, mut fx, mut fs) = (vec![0.0; d], vec![0.0; d * d], vec![0.0; d * d]);
    let (lo, hi) = model.init;
    let picks: Vec<usize> = if n <= 64 {
        (0..n).collect()
    } else {
        (0..64).map(|k| k * (n - 1) / 63).collect()
    };
    let mut seeds = crate::seed::SeedStream::new(0, 11, 0);
    let (mut own_min, mut cross_max) = (f64::INFINITY, 0.0f64);
    let mut theta_own = vec![0.0f64; n];
    let mut theta_others = vec![0.0f64; n];
    let mut by_template: Vec<Option<(f64, f64)>> = vec![None; model.templates.len()];
    let mut sign = vec![1.0f64; model.templates.len()];
    for &i in &picks {
        let mut own = 0.0f64;
        let mut cross = 0.0f64;
        let mut least = f64::INFINITY;
        for _ in 0..8 {
            let x: Vec<f64> = (0..d).map(|_| seeds.uniform(lo, hi)).collect();
            let s: Vec<f64> = (0..d).map(|_| seeds.uniform(lo, hi)).collect();
            let t = seeds.uniform(0.0, 100.0);
            model.derivatives(i, t, &x, &s, &mut f, &mut fx, &mut fs, &mut w);
            let jx = nalgebra::DMatrix::from_row_slice(d, d, &fx);
            let js = nalgebra::DMatrix::from_row_slice(d, d, &fs);
            let sym = (&jx + jx.transpose()) * 0.5;
            least = least.min(
                sym.symmetric_eigenvalues()
                    .iter()
                    .copied()
                    .fold(f64::INFINITY, f64::min),
            );
            own = own.max(crate::game::spectral_norm(&jx));
            cross = cross.max(crate::game::spectral_norm(&js));
        }
        own_min = own_min.min(least);
        cross_max = cross_max.max(cross);
        let k = model.cost_of[i] as usize;
        if d == 1 {
            sign[k] = fs[0].signum();
        }
        let e = by_template[k].get_or_insert((0.0, 0.0));
        *e = (e.0.max(own), e.1.max(cross));
    }
    for i in 0..n {
        if let Some((own, cross)) = by_template[model.cost_of[i] as usize] {
            theta_own[i] = own;
            // d F_i / d x_j = (1/N) dF_i/ds for j != i: over N - 1 others.
            theta_others[i] = cross * ((n - 1) as f64).sqrt() / n as f64;
        }
    }
    // The aggregate's term (1/N) U (1^T (x) I): for d = 1 the least
    // eigenvalue of its symmetric part is (sum u - |u| sqrt N) / (2N),
    // with the sampled players standing in for all; for d > 1 its norm,
    // max |dF_i/ds|, bounds it.
    let aggregate = match d {
        1 => {
            let u: Vec<f64> = (0..n)
                .map(|i| {
                    by_template[model.cost_of[i] as usize]
                        .map_or(0.0, |(_, c)| c * sign[model.cost_of[i] as usize])
                })
                .collect();
            let sum: f64 = u.iter().sum();
            let len = u.iter().map(|v| v * v).sum::<f64>().sqrt();
            (sum - len * (n as f64).sqrt()) / (2.0 * n as f64)
        }
        _ => -cross_max,
    };
    MonotonicityConstants {
        mu: own_min + aggregate,
        theta_own,
        theta_others,
    }
}

/// How much work the run-instant check
/// ([`super::AggregativeGame::check_run`]) does at most, in program
/// evaluations of the costs (`F` and `dF/dx`: `d + d^2` per player per
/// checked instant): every tick while within it, else that many ticks
/// spread evenly (at least 16). The boxes have their own bound,
/// [`CHECKED_AGGREGATIVE_BOX_WORK`].
pub const CHECKED_AGGREGATIVE_RUN_WORK: u64 = 8_000_000;

/// How much work the run-instant check of the boxes does at most, in
/// program evaluations (`2 d` per player per checked instant, every
/// player's at once as the referee evaluates them: cheaper than the
/// costs'): every tick while within it, else that many ticks spread
/// evenly (at least 16).
pub const CHECKED_AGGREGATIVE_BOX_WORK: u64 = 32_000_000;

/// The fewest instants [`check_run`] checks when a run has more ticks.
const MIN_CHECKED_INSTANTS: u64 = 16;

/// Checks the game at the run's own instants `k h` (issue 38), as
/// `FileGame::check_run` and `Constraints::check_ticks` do for
/// per-player files: the file is checked at `t = 0` only when loaded,
/// which misses a box that is empty for a moment, a recording that dips
/// later or a default formula that does. At every tick while the work is
/// within [`CHECKED_AGGREGATIVE_RUN_WORK`], else that many ticks spread
/// evenly (first and last included; the boxes within
/// [`CHECKED_AGGREGATIVE_BOX_WORK`], first): every player's box with
/// finite bounds and `low <= high` (a point is a box); every input
/// finite; then for
/// every player at `x = s =` the centre of `[init]` its pseudo-gradient
/// `F_i` finite and its own derivative `dF_i/dx` positive definite in its
/// symmetric part (what the referee's per-player Newton needs and the
/// constants' estimate assumes: a necessary condition of strong
/// monotonicity). Live inputs are not known ahead and are not checked,
/// nor are the costs and boxes that read them. The error carries the
/// tick and names the entry, the player and the inputs' values.
pub(crate) fn check_run(model: &Model, ticks: u64, h: f64) -> Result<(), (u64, String)> {
    let (n, d) = (model.shape.players, model.shape.dim);
    if model.pvars.len() < n * (1 + model.param_names.len()) {
        return Ok(());
    }
    let live = model.inputs.is_live();
    let boxes = model.has_boxes()
        && !(live
            && model
                .boxes
                .iter()
                .flat_map(|b| b.low.iter().chain(&b.high))
                .any(crate::formula::Program::reads_slots));
    let mut c = Checker {
        model,
        centre: vec![0.5 * (model.init.0 + model.init.1); d],
        f: vec![0.0; d],
        fx: vec![0.0; d * d],
        w: model.scratch(),
        lanes: super::super::lanes::Lanes::new(model),
        lo: vec![0.0; n * d],
        hi: vec![0.0; n * d],
        stack: Vec::new(),
    };
    if boxes {
        let work = (n * 2 * d) as u64;
        for (k, t) in instants(ticks, h, CHECKED_AGGREGATIVE_BOX_WORK / work) {
            if let Some(e) = c.box_at(t) {
                let (i, r) = (e / d, e % d);
                let when = c.when(t);
                let what = box_error(model.box_of[i], i, r, &when, c.lo[e], c.hi[e]);
                return Err((k, what.unwrap_or_default()));
            }
        }
    }
    if !live {
        let work = (n * (d + d * d)) as u64;
        for (k, t) in instants(ticks, h, CHECKED_AGGREGATIVE_RUN_WORK / work) {
            if let Some(what) = c.costs_at(t) {
                return Err((k, format!("{what} {}", c.when(t))));
            }
        }
    }
    Ok(())
}

/// The ticks `k` (and their `t = k h`) of a run of `ticks` ticks that a
/// check of at most `most` instants looks at: every one, else `most`
/// (at least [`MIN_CHECKED_INSTANTS`]) spread evenly, first and last
/// included.
fn instants(ticks: u64, h: f64, most: u64) -> impl Iterator<Item = (u64, f64)> {
    let count = ticks.saturating_add(1).min(most.max(MIN_CHECKED_INSTANTS));
    (0..count).map(move |j| {
        let k = match count {
            1 => 0,
            _ => (j as u128 * ticks as u128 / (count - 1) as u128) as u64,
        };
        (k, k as f64 * h)
    })
}

/// The buffers of [`check_run`].
struct Checker<'a> {
    model: &'a Model,
    centre: Vec<f64>,
    f: Vec<f64>,
    fx: Vec<f64>,
    w: super::super::Scratch,
    lanes: super::super::lanes::Lanes,
    lo: Vec<f64>,
    hi: Vec<f64>,
    stack: Vec<f64>,
}

impl Checker<'_> {
    /// `at t = ..`, and the inputs' values there when the game has
    /// recorded or default inputs.
    fn when(&mut self, t: f64) -> String {
        let inputs = &self.model.inputs;
        match inputs.is_empty() || inputs.is_live() {
            true => format!("at t = {t}"),
            false => format!(
                "at t = {t}, with the inputs {}",
                inputs.describe_at(t, &mut self.stack)
            ),
        }
    }

    /// The first entry (`i d + r`) whose box is not finite or empty at
    /// `t` (every player's boxes at once, as the referee evaluates them,
    /// into `lo` and `hi`).
    fn box_at(&mut self, t: f64) -> Option<usize> {
        let (m, d) = (self.model, self.model.shape.dim);
        m.all_bounds(t, &mut self.lanes, &mut self.lo, &mut self.hi);
        let bad = |l: f64, h: f64| !(l.is_finite() && h.is_finite() && l <= h);
        (0..m.shape.len()).find(|&e| m.box_of[e / d] != NONE && bad(self.lo[e], self.hi[e]))
    }

    /// The first input or cost fault at `t`, without the instant.
    fn costs_at(&mut self, t: f64) -> Option<String> {
        let (model, d) = (self.model, self.model.shape.dim);
        let (f, fx, w, centre) = (&mut self.f, &mut self.fx, &mut self.w, &self.centre);
        model.slots(t, w);
        if let Some(e) = w.slots.iter().position(|v| !v.is_finite()) {
            let input = &model.inputs.declared[e];
            return Some(format!(
                "[[input]] {e} (`{}`): its value is not finite",
                input.name
            ));
        }
        for i in 0..model.shape.players {
            model.load(i, centre, centre, w);
            let k = model.cost_of[i];
            let tp = &model.templates[k as usize];
            for (o, p) in f.iter_mut().zip(&tp.f) {
                *o = p.eval_with(t, &w.vars, &w.slots, &mut w.regs);
            }
            if let Some(r) = f.iter().position(|v| !v.is_finite()) {
                let at = entry(d, r);
                return Some(format!(
                    "player {i} ([[cost]] {k}): its pseudo-gradient F{at} = {} is not finite at x = s = {} (the centre of [init])",
                    shown(f[r]),
                    shown(centre[0])
                ));
            }
            for (o, p) in fx.iter_mut().zip(&tp.fx) {
                *o = p.eval_with(t, &w.vars, &w.slots, &mut w.regs);
            }
            if let Some(what) = not_positive(fx, d) {
                return Some(format!(
                    "player {i} ([[cost]] {k}): not strongly monotone: {what} at x = s = {} (the centre of [init])",
                    shown(centre[0])
                ));
            }
        }
        None
    }
}

/// `[r]` of a `d`-vector's entry `r`, nothing for `d = 1`.
fn entry(d: usize, r: usize) -> String {
    match d {
        1 => String::new(),
        _ => format!("[{r}]"),
    }
}

/// `None` when the symmetric part of `fx` (`d x d`, row-major) is
/// positive definite, else what it is.
fn not_positive(fx: &[f64], d: usize) -> Option<String> {
    if d == 1 {
        let v = fx[0];
        return match v > 0.0 && v.is_finite() {
            true => None,
            false if v > 0.0 => Some(format!(
                "its own derivative dF/dx = {} is not finite",
                shown(v)
            )),
            false => Some(format!(
                "its own derivative dF/dx = {} is not positive",
                shown(v)
            )),
        };
    }
    if let Some(r) = fx.iter().position(|v| !v.is_finite()) {
        return Some(format!(
            "its own derivative's entry dF/dx[{}][{}] = {} is not finite",
            r / d,
            r % d,
            shown(fx[r])
        ));
    }
    let jx = nalgebra::DMatrix::from_row_slice(d, d, fx);
    let sym = (&jx + jx.transpose()) * 0.5;
    if sym.clone().cholesky().is_some() {
        return None;
    }
    let least = sym
        .symmetric_eigenvalues()
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    Some(format!(
        "the symmetric part of its own derivative dF/dx has smallest eigenvalue {least:.4e}"
    ))
}
