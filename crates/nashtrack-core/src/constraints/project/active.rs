//! The projection's active-set method ([`active_set`]): where the damped
//! semismooth Newton steps crawl or stall, the active set they point to
//! is solved for directly.

use nalgebra::{DMatrix, DVector};

use super::{Kkt, Row, Rows, PROJECTION_FLOOR, PROJECTION_TOL};
use crate::numbers::{norm_inf, settled};

/// The most constraints [`active_set`] takes as active.
const ACTIVE_SET_MOST: usize = 64;

/// The primal-dual active-set method (Newton on `min(mu, -g) = 0`) from
/// `(y, mu)`: the constraints with `mu_j + g_j > 0` are taken as
/// equalities, the others' multipliers as zero, and the smooth system
/// `y - x + sum_A mu_j grad g_j(y) = 0, g_A(y) = 0` is solved by full
/// Newton steps, the set updated after each, at most 60 (a step
/// from outside a ball halves the distance to its sphere). On success
/// (the KKT residual within [`PROJECTION_TOL`]) `(y, mu)` and `r` hold
/// the solution and the steps taken are returned; otherwise they are
/// left as they were.
pub(super) fn active_set(
    kkt: &mut Kkt<'_>,
    y: &mut [f64],
    mu: &mut [f64],
    r: &mut [f64],
    scale: f64,
) -> Option<usize> {
    let d = y.len();
    let m = mu.len();
    let (mut py, mut pmu) = (y.to_vec(), mu.to_vec());
    let mut pr = vec![0.0; d + m];
    kkt.residual(&py, &pmu, &mut pr);
    for step in 1..=60 {
        let mut active: Vec<usize> = (0..m).filter(|&j| pmu[j] + kkt.g[j] > 0.0).collect();
        if active.len() > ACTIVE_SET_MOST {
            return None;
        }
        let sol = match solve_active(kkt, &py, &pmu, &active) {
            Some(sol) => sol,
            // More active constraints than the point has directions (a
            // ball and a bound of a box, in 1-D): the most violated
            // first, each kept where the system stays regular.
            None => {
                let mut order = std::mem::take(&mut active);
                order.sort_by(|&a, &b| kkt.g[b].total_cmp(&kkt.g[a]).then(a.cmp(&b)));
                for j in order {
                    active.push(j);
                    if solve_active(kkt, &py, &pmu, &active).is_none() {
                        active.pop();
                    }
                }
                solve_active(kkt, &py, &pmu, &active)?
            }
        };
        let before = (py.clone(), pmu.clone());
        take_step((&mut py, &mut pmu), &sol, &active);
        kkt.residual(&py, &pmu, &mut pr);
        // At a fixed point of the steps, what rounding leaves is
        // accepted, as where [`newton`]'s line search stalls: a ball of
        // radius 4e-6 at distance 5 from the origin stayed at 5e-10, its
        // stationarity `mu (y - c) / r` carrying the rounding of `y - c`.
        // The allowance on the stationarity rows only, whose rounding it
        // bounds: not on the constraints' (an empty set stays refused).
        let fixed = py == before.0 && pmu == before.1;
        let floor = PROJECTION_FLOOR * scale;
        let within = norm_inf(&pr[..d]) <= floor + rounding(kkt.rows, &py, &pmu)
            && norm_inf(&pr[d..]) <= floor;
        if norm_inf(&pr) <= PROJECTION_TOL * scale || (fixed && within) {
            y.copy_from_slice(&py);
            mu.copy_from_slice(&pmu);
            r.copy_from_slice(&pr);
            return Some(step);
        }
    }
    kkt.residual(y, mu, r);
    if let Some(steps) = working_set(kkt, y, mu, r, scale) {
        return Some(60 + steps);
    }
    // Leave the scratch as the caller's point had it.
    kkt.residual(y, mu, r);
    None
}

/// The primal active-set method from `(y, mu)`, the last resort: a
/// working set kept as equalities over several Newton steps until they
/// settle, then the most violated constraint outside it added or the
/// most negative multiplier in it dropped, one at a time (as the
/// referee's, `crate::kkt`: the primal-dual method above changes the
/// whole set after every step and can cycle where a small ball's
/// linearisation is poor). As [`active_set`] on success; `None`
/// otherwise, the scratch left at its last point.
fn working_set(
    kkt: &mut Kkt<'_>,
    y: &mut [f64],
    mu: &mut [f64],
    r: &mut [f64],
    scale: f64,
) -> Option<usize> {
    let d = y.len();
    let m = mu.len();
    let (mut py, mut pmu) = (y.to_vec(), mu.to_vec());
    // At the scale of the answer too: projecting the origin onto a set 72
    // away, the rounding of `y - x + mu u` is above 1e-13 (issue 38).
    let scale = scale + py.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let tol = PROJECTION_TOL * scale;
    let mut pr = vec![0.0; d + m];
    kkt.residual(&py, &pmu, &mut pr);
    let mut set: Vec<usize> = (0..m)
        .filter(|&j| pmu[j] > 0.0 && kkt.g[j] > -tol)
        .collect();
    let mut settling = 0;
    for step in 1..=120 {
        if set.len() > d {
            return None;
        }
        let sol = solve_active(kkt, &py, &pmu, &set)?;
        let before = (py.clone(), pmu.clone());
        take_step((&mut py, &mut pmu), &sol, &set);
        kkt.residual(&py, &pmu, &mut pr);
        let accept = |pr: &[f64], py: &[f64], pmu: &[f64], kkt: &Kkt<'_>| {
            // The point only: the multipliers of a small ball jitter
            // beyond that in the last bits of `y - c`.
            let fixed = settled(py, &before.0);
            let floor = PROJECTION_FLOOR * scale;
            let within = norm_inf(&pr[..d]) <= floor + rounding(kkt.rows, py, pmu)
                && norm_inf(&pr[d..]) <= floor;
            norm_inf(pr) <= tol || (fixed && within)
        };
        if norm_inf(&pr) <= tol {
            y.copy_from_slice(&py);
            mu.copy_from_slice(&pmu);
            r.copy_from_slice(&pr);
            return Some(step);
        }
        settling += 1;
        let moved = (0..d).fold(0.0f64, |a, k| a.max((py[k] - before.0[k]).abs()));
        if moved > 1e-12 * scale && settling < 8 {
            continue;
        }
        settling = 0;
        let outside = (0..m)
            .filter(|j| !set.contains(j))
            .max_by(|&a, &b| kkt.g[a].total_cmp(&kkt.g[b]));
        if let Some(j) = outside.filter(|&j| kkt.g[j] > tol) {
            set.push(j);
            continue;
        }
        let negative = set
            .iter()
            .enumerate()
            .min_by(|a, b| pmu[*a.1].total_cmp(&pmu[*b.1]))
            .filter(|(_, &j)| pmu[j] < 0.0)
            .map(|(i, &j)| (i, j));
        if let Some((i, j)) = negative {
            pmu[j] = 0.0;
            set.remove(i);
            kkt.residual(&py, &pmu, &mut pr);
            continue;
        }
        // A consistent set: what rounding leaves, at a fixed point (else
        // more steps on the same set).
        if accept(&pr, &py, &pmu, kkt) {
            y.copy_from_slice(&py);
            mu.copy_from_slice(&pmu);
            r.copy_from_slice(&pr);
            return Some(step);
        }
    }
    None
}

/// An active-set step into `(y, mu)`: `y += dy`, the multipliers of
/// `active` the step's, every other multiplier zero.
fn take_step((y, mu): (&mut [f64], &mut [f64]), sol: &DVector<f64>, active: &[usize]) {
    let d = y.len();
    for k in 0..d {
        y[k] += sol[k];
    }
    mu.fill(0.0);
    for (i, &j) in active.iter().enumerate() {
        mu[j] = sol[d + i];
    }
}

/// The stationarity residual that rounding alone leaves at `(y, mu)`: a
/// ball's term `mu_j (y - c) / |y - c|` carries the rounding of `y - c`,
/// `mu_j eps (|y| + |c|) / |y - c|` (as the referee's, `crate::kkt`).
fn rounding(rows: &Rows, y: &[f64], mu: &[f64]) -> f64 {
    let d = rows.d;
    let big = y.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let mut floor = 0.0;
    for (j, row) in rows.kind.iter().enumerate() {
        if let Row::Ball { at, r } = *row {
            let c = &rows.data[at..at + d];
            let e = (0..d).fold(0.0f64, |a, k| a.hypot(y[k] - c[k]));
            // Divided by r in the squared form, by |y - c| in the
            // distance form.
            let by = if rows.distance { e } else { r };
            if by >= f64::MIN_POSITIVE {
                floor += mu[j].abs() * 8.0 * f64::EPSILON * (2.0 * big + e) / by;
            }
        }
    }
    floor
}

/// One step of [`active_set`]: the Newton system of `y - x + sum_A mu_j
/// grad g_j(y) = 0, g_A(y) = 0` at `(py, pmu)`, solved; `None` where it is
/// singular.
fn solve_active(kkt: &Kkt<'_>, py: &[f64], pmu: &[f64], active: &[usize]) -> Option<DVector<f64>> {
    let d = py.len();
    let size = d + active.len();
    let mut mat = DMatrix::<f64>::zeros(size, size);
    let mut rhs = DVector::<f64>::zeros(size);
    mat.view_mut((0, 0), (d, d))
        .copy_from(&kkt.hessian(pmu, active.iter().copied(), true));
    for k in 0..d {
        rhs[k] = -(py[k] - kkt.x[k]);
    }
    for (i, &j) in active.iter().enumerate() {
        let gr = &kkt.grad[j * d..(j + 1) * d];
        for k in 0..d {
            mat[(k, d + i)] = gr[k];
            mat[(d + i, k)] = gr[k];
        }
        rhs[d + i] = -kkt.g[j];
    }
    // The multipliers are solved for whole: the new mu_A is the
    // solution's, not a step from the old.
    let sol = mat.lu().solve(&rhs)?;
    sol.iter().all(|v| v.is_finite()).then_some(sol)
}
