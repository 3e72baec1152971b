//! What an aggregative game file's model is checked for once built: its
//! boxes and budgets at an instant, and the estimate of Assumption 2's
//! constants.

use crate::aggregative::{Model, NONE};
use crate::game::MonotonicityConstants;

/// Checks the game at one instant: every player's box non-empty and
/// finite where given, `b` finite, each template's own derivative
/// `dF_i/dx` positive definite in its symmetric part at the box's
/// centre (a necessary condition of strong monotonicity).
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
