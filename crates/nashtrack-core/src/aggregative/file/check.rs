//! What an aggregative game file's model is checked for once built: its
//! boxes and budgets at an instant, and the estimate of Assumption 2's
//! constants.

use crate::aggregative::{Model, NONE};
use crate::game::MonotonicityConstants;
use crate::numbers::shown;

/// Checks the game at one instant: every player's box non-empty and
/// finite where given, `b` finite. The costs are checked at the run's
/// own instants by [`check_run`] (the settings know the run).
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
            if lo[r].is_nan() || hi[r].is_nan() || lo[r] > hi[r] {
                return Err(format!(
                    "[[local]] {}: player {i}'s box is empty at t = {t}: low[{r}] = {}, high[{r}] = {}",
                    model.box_of[i], lo[r], hi[r]
                ));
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
    Ok(())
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
/// evaluations (`F` and `dF/dx`: `d + d^2` per player per checked
/// instant): every tick while within it, else that many ticks spread
/// evenly (at least 16).
pub const CHECKED_AGGREGATIVE_RUN_WORK: u64 = 8_000_000;

/// The fewest instants [`check_run`] checks when a run has more ticks.
const MIN_CHECKED_INSTANTS: u64 = 16;

/// Checks the costs at the run's own instants `k h` (issue 38), as
/// `FileGame::check_run` does for per-player files: the file is checked
/// at `t = 0` only when loaded, which misses a recording that dips later
/// or a default formula that does. At every tick while the work is
/// within [`CHECKED_AGGREGATIVE_RUN_WORK`], else that many ticks spread
/// evenly (first and last included): every input finite, then for every
/// player at `x = s =` the centre of `[init]` its pseudo-gradient `F_i`
/// finite and its own derivative `dF_i/dx` positive definite in its
/// symmetric part (what the referee's per-player Newton needs and the
/// constants' estimate assumes: a necessary condition of strong
/// monotonicity). Live inputs are not known ahead and are not checked.
/// The error carries the tick and names the inputs' values there.
pub(crate) fn check_run(model: &Model, ticks: u64, h: f64) -> Result<(), (u64, String)> {
    let (n, d) = (model.shape.players, model.shape.dim);
    if model.inputs.is_live() || model.pvars.len() < n * (1 + model.param_names.len()) {
        return Ok(());
    }
    let work = (n * (d + d * d)) as u64;
    let count = ticks
        .saturating_add(1)
        .min((CHECKED_AGGREGATIVE_RUN_WORK / work.max(1)).max(MIN_CHECKED_INSTANTS));
    let centre = vec![0.5 * (model.init.0 + model.init.1); d];
    let (mut f, mut fx) = (vec![0.0; d], vec![0.0; d * d]);
    let mut w = model.scratch();
    let mut stack = Vec::new();
    for j in 0..count {
        let k = match count {
            1 => 0,
            _ => (j as u128 * ticks as u128 / (count - 1) as u128) as u64,
        };
        let t = k as f64 * h;
        let with = |what: String, stack: &mut Vec<f64>| match model.inputs.is_empty() {
            true => (k, format!("{what} at t = {t}")),
            false => (
                k,
                format!(
                    "{what} at t = {t}, with the inputs {}",
                    model.inputs.describe_at(t, stack)
                ),
            ),
        };
        model.slots(t, &mut w);
        if let Some(e) = w.slots.iter().position(|v| !v.is_finite()) {
            let input = &model.inputs.declared[e];
            return Err(with(
                format!("[[input]] {e} (`{}`): its value is not finite", input.name),
                &mut stack,
            ));
        }
        for i in 0..n {
            model.load(i, &centre, &centre, &mut w);
            let k = model.cost_of[i];
            let tp = &model.templates[k as usize];
            for (o, p) in f.iter_mut().zip(&tp.f) {
                *o = p.eval_with(t, &w.vars, &w.slots, &mut w.regs);
            }
            if let Some(r) = f.iter().position(|v| !v.is_finite()) {
                let at = entry(d, r);
                return Err(with(
                    format!(
                        "player {i} ([[cost]] {k}): its pseudo-gradient F{at} = {} is not finite at x = s = {} (the centre of [init])",
                        shown(f[r]),
                        shown(centre[0])
                    ),
                    &mut stack,
                ));
            }
            for (o, p) in fx.iter_mut().zip(&tp.fx) {
                *o = p.eval_with(t, &w.vars, &w.slots, &mut w.regs);
            }
            if let Some(what) = not_positive(&fx, d) {
                return Err(with(
                    format!(
                        "player {i} ([[cost]] {k}): not strongly monotone: {what} at x = s = {} (the centre of [init])",
                        shown(centre[0])
                    ),
                    &mut stack,
                ));
            }
        }
    }
    Ok(())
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
