//! The referee's rescue when its Newton steps stall (issue 38): what
//! rounding alone leaves at a point, the rows it is allowed on, a fixed
//! point, the subset of active constraints to keep, and a ball written
//! as its distance to the centre.

use nalgebra::{DMatrix, DVector};

use super::*;

/// The residual that rounding alone leaves at `z`: a ball's
/// stationarity term `mu_c (x_i - c) / r` carries the rounding of `x_i -
/// c`, `mu_c eps (|x_i| + |c|) / r`, above [`ROUNDING_FLOOR`] for a ball
/// of radius 1e-7 at distance 1 from the origin (issue 38: such a game
/// was refused).
pub(super) fn rounding(lin: &Linearised, z: &[f64], d: usize) -> f64 {
    let n = lin.grad.nrows();
    let mut floor = 0.0;
    for (c, ball) in lin.ball.iter().enumerate() {
        let Some(p) = *ball else { continue };
        let r = 1.0 / lin.curvature[c];
        let (mut x, mut e) = (0.0f64, 0.0f64);
        for k in 0..d {
            x = x.max(z[p * d + k].abs());
            e = e.max((r * lin.grad[(p * d + k, c)]).abs());
        }
        floor += z[n + c].abs() * 8.0 * f64::EPSILON * (2.0 * x + e) / r;
    }
    floor
}

/// Whether the step from `before` to `z` moved no coordinate beyond its
/// rounding (four units in the last place).
pub(super) fn fixed(z: &[f64], before: &[f64]) -> bool {
    z.iter()
        .zip(before)
        .all(|(a, b)| (a - b).abs() <= 4.0 * f64::EPSILON * a.abs().max(b.abs()))
}

/// Whether `phi` is within what rounding leaves at `z`: the allowance of
/// [`rounding`] on the stationarity rows only (the rounding it bounds is
/// theirs), [`ROUNDING_FLOOR`] on the complementarity rows. On those too,
/// it accepted a point 1e-9 outside an empty set, the multipliers grown
/// to 1e3.
pub(super) fn within_rounding(lin: &Linearised, z: &[f64], phi: &[f64], d: usize) -> bool {
    let n = lin.grad.nrows();
    let norm = |v: &[f64]| v.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    norm(&phi[..n]) <= ROUNDING_FLOOR + rounding(lin, z, d) && norm(&phi[n..]) <= ROUNDING_FLOOR
}

/// One step of the active-set method: `[H G_A; G_A^T 0] [dx; mu_A] =
/// [-F(x); -g_A]` solved; `None` where it is singular.
pub(super) fn active_step(
    hx: &DMatrix<f64>,
    g: &[f64],
    grad: &DMatrix<f64>,
    f: &[f64],
    active: &[usize],
) -> Option<DVector<f64>> {
    let n = hx.nrows();
    let size = n + active.len();
    let mut mat = DMatrix::<f64>::zeros(size, size);
    mat.view_mut((0, 0), (n, n)).copy_from(hx);
    let mut rhs = DVector::<f64>::zeros(size);
    for r in 0..n {
        rhs[r] = -f[r];
    }
    for (i, &c) in active.iter().enumerate() {
        for (r, &gr) in grad.column(c).iter().enumerate() {
            if gr != 0.0 {
                mat[(r, n + i)] = gr;
                mat[(n + i, r)] = gr;
            }
        }
        rhs[n + i] = -g[c];
    }
    let sol = mat.lu().solve(&rhs)?;
    sol.iter().all(|v| v.is_finite()).then_some(sol)
}

/// The balls of `lin` written as `|x_i - c| - r <= 0` for the
/// active-set method: the same set, sign and (on the sphere) gradient
/// and multiplier as `(|x_i - c|^2 - r^2) / (2 r)`, but exact along the
/// radius, so that a step from outside lands on the sphere instead of
/// halving the distance to it (a ball of radius 1e-7 at distance 1 took
/// 23 steps). Into `hx`: a ball's curvature `mu / r I` becomes the
/// distance's, `mu / |x_i - c| (I - u u^T)`. Balls at their centre are
/// left as they are (no direction).
pub(super) fn distance_form(
    lin: &Linearised,
    mu: &[f64],
    d: usize,
    mut hx: Option<&mut DMatrix<f64>>,
) -> (Vec<f64>, DMatrix<f64>) {
    let (mut g, mut grad) = (lin.g.clone(), lin.grad.clone());
    for (c, ball) in lin.ball.iter().enumerate() {
        let Some(p) = *ball else { continue };
        let r = 1.0 / lin.curvature[c];
        // x_i - c = r grad g_c.
        let e: Vec<f64> = (0..d).map(|k| r * lin.grad[(p * d + k, c)]).collect();
        let dist = e.iter().fold(0.0f64, |a, v| a.hypot(*v));
        if dist == 0.0 || !dist.is_finite() {
            continue;
        }
        g[c] = dist - r;
        for k in 0..d {
            grad[(p * d + k, c)] = e[k] / dist;
        }
        let Some(hx) = hx.as_deref_mut() else {
            continue;
        };
        if mu[c] != 0.0 {
            let (w, base) = (mu[c] / dist, p * d);
            for a in 0..d {
                hx[(base + a, base + a)] -= mu[c] * lin.curvature[c];
                for b in 0..d {
                    let eye = if a == b { 1.0 } else { 0.0 };
                    hx[(base + a, base + b)] += w * (eye - (e[a] / dist) * (e[b] / dist));
                }
            }
        }
    }
    (g, grad)
}
