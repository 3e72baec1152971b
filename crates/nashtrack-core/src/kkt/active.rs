//! The referee's active-set method ([`KktSolver::active_set`]): where
//! the damped semismooth Newton steps crawl or stall, the active set they
//! point to is solved for directly.

// Dense linear algebra: index loops over rows and columns read as the maths.
#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector};

use super::{KktSolver, Linearised, Scalar, ROUNDING_FLOOR, TOLERANCE};
use crate::constraints::LocalSet;
use crate::numbers::{norm_inf, settled};

/// The forms of the active-set method (`KktSolver::active_set_as`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ActiveSet {
    /// The Lagrangian's Hessian at the current multipliers, the
    /// constraints as they are, and `max |Phi| <= TOLERANCE` to accept.
    Plain,
    /// For balls: negative multipliers count as zero in the Hessian, a
    /// regular subset of the active set where it is singular, and a
    /// rounding allowance (`within_rounding`) to accept.
    Balls,
}

/// The residual that rounding alone leaves at `z`, per player: a ball's
/// stationarity term `mu_c (x_i - c) / |x_i - c|` carries the rounding
/// of `x_i - c`, `mu_c eps (|x_i| + |c|) / |x_i - c|`, above
/// [`ROUNDING_FLOOR`] for a ball of radius 1e-7 at distance 1 from the
/// origin (issue 38: such a game was refused).
fn rounding(lin: &Linearised, z: &[f64], d: usize) -> Vec<f64> {
    let n = lin.grad.nrows();
    let mut floor = vec![0.0; n / d.max(1)];
    for (c, ball) in lin.ball.iter().enumerate() {
        let Some(p) = *ball else { continue };
        if lin.curvature[c] == 0.0 {
            continue;
        }
        // |x_i - c|, and |c| <= |x_i| + |x_i - c|.
        let dist = 1.0 / lin.curvature[c];
        let x = (0..d).fold(0.0f64, |a, k| a.max(z[p * d + k].abs()));
        floor[p] += z[n + c].abs() * 8.0 * f64::EPSILON * (2.0 * x + dist) / dist;
    }
    floor
}

/// Whether `phi` is within what rounding leaves at `z`: the allowance of
/// [`rounding`] on each ball's player's stationarity rows only (the rounding it bounds is
/// theirs), [`ROUNDING_FLOOR`] on the complementarity rows. On those too,
/// it accepted a point 1e-9 outside an empty set, the multipliers grown
/// to 1e3.
pub(super) fn within_rounding(lin: &Linearised, z: &[f64], phi: &[f64], d: usize) -> bool {
    let n = lin.grad.nrows();
    let floor = rounding(lin, z, d);
    // Each player's rows against its own balls' allowance only: another
    // player's rows carry no such rounding.
    let stationary = (0..n).all(|r| phi[r].abs() <= ROUNDING_FLOOR + floor[r / d.max(1)]);
    stationary && norm_inf(&phi[n..]) <= ROUNDING_FLOOR
}

/// One step of the active-set method: `[H G_A; G_A^T 0] [dx; mu_A] =
/// [-F(x); -g_A]` solved; `None` where it is singular.
fn active_step(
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

/// An active-set step into `z`: `x += dx`, the multipliers of `active`
/// the step's, every other multiplier zero.
fn take_step(z: &mut [f64], sol: &DVector<f64>, active: &[usize], n: usize) {
    for r in 0..n {
        z[r] += sol[r];
    }
    z[n..].fill(0.0);
    for (i, &c) in active.iter().enumerate() {
        z[n + c] = sol[n + i];
    }
}

impl KktSolver {
    /// The primal-dual active-set method (Newton on `min(mu, -g) = 0`)
    /// from `z`: the constraints with `mu_c + g_c > 0` are equalities, the
    /// others' multipliers zero, and `[H G_A; G_A^T 0] [dx; mu_A] = [-F(x);
    /// -g_A]` is solved whole, the set updated after each step (at most
    /// 30). The point and its residual where `max |Phi| <=
    /// TOLERANCE`; `None` otherwise. Where the game has a ball and the
    /// plain method fails, once more in the form for balls
    /// ([`ActiveSet::Balls`]).
    pub(super) fn active_set(&mut self, t: f64, z: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        self.active_set_as(t, z, ActiveSet::Plain).or_else(|| {
            let balls = self.scalars.iter().any(|s| match *s {
                Scalar::Set { p, set } => matches!(
                    self.cons.local(crate::ids::PlayerId(p as u32))[set],
                    LocalSet::Ball { .. }
                ),
                _ => false,
            });
            if !balls {
                return None;
            }
            self.active_set_as(t, z, ActiveSet::Balls)
                .or_else(|| self.working_set(t, z))
        })
    }

    /// [`KktSolver::active_set`] in one of its forms.
    fn active_set_as(
        &mut self,
        t: f64,
        z: &[f64],
        form: ActiveSet,
    ) -> Option<(Vec<f64>, Vec<f64>)> {
        let n = self.game.shape().len();
        let d = self.game.shape().dim;
        let m = self.scalars.len();
        let balls = form == ActiveSet::Balls;
        let mut z = z.to_vec();
        let mut phi = vec![0.0; n + m];
        let mut lin = self.residual(t, &z, &mut phi);
        let mut f = vec![0.0; n];
        for _ in 0..30 {
            let mut active: Vec<usize> = (0..m).filter(|&c| z[n + c] + lin.g[c] > 0.0).collect();
            if active.len() > 2 * n + 64 {
                return None;
            }
            // For balls, the Hessian of the Lagrangian of this active set:
            // the others' multipliers are zero, and a negative one (where
            // the damped steps stalled) counts as zero: a ball's curvature
            // `1 / r` times a negative multiplier makes the block
            // indefinite, and the step went to the far side of the ball.
            let mut zh = z.clone();
            if balls {
                for c in 0..m {
                    let on = z[n + c] + lin.g[c] > 0.0;
                    zh[n + c] = if on { z[n + c].max(0.0) } else { 0.0 };
                }
            }
            let parts = self.parts(t, &zh, &lin);
            let (g, grad) = (&lin.g, &lin.grad);
            self.game.pseudo_gradient(t, &z[..n], &mut f);
            let solve = |active: &[usize]| active_step(&parts.hx, g, grad, &f, active);
            let sol = match solve(&active) {
                Some(sol) => sol,
                None if !balls => return None,
                // More active constraints than the coordinates have
                // directions (a ball and a bound of a box, in 1-D): the
                // most violated first, each kept where the system stays
                // regular.
                None => {
                    let mut order = std::mem::take(&mut active);
                    order.sort_by(|&a, &b| g[b].total_cmp(&g[a]).then(a.cmp(&b)));
                    for c in order {
                        active.push(c);
                        if solve(&active).is_none() {
                            active.pop();
                        }
                    }
                    solve(&active)?
                }
            };
            let before = z.clone();
            take_step(&mut z, &sol, &active, n);
            lin = self.residual(t, &z, &mut phi);
            let norm = norm_inf(&phi);
            if norm <= TOLERANCE {
                return Some((z, phi));
            }
            // For balls, within what rounding leaves, the point is
            // accepted where the steps are at a fixed point to rounding (a
            // ball of radius 1e-7 at distance 27 cycled in the last bits).
            // `KktSolver::project_own_blocks` then puts each block inside its
            // own sets, which a residual does not (a thin lens).
            if balls && within_rounding(&lin, &z, &phi, d) && settled(&z, &before) {
                return Some((z, phi));
            }
        }
        None
    }

    /// The primal active-set method from `z`, the last resort for balls:
    /// a working set of constraints kept as equalities over several
    /// Newton steps (negative multipliers as zero in the Hessian) until
    /// the steps settle, then the most violated constraint outside it
    /// added or the most negative multiplier in it dropped, one at a time.
    /// The primal-dual method changes the whole set after every step, and
    /// a ball's linearisation far from its sphere then gave a negative
    /// multiplier that dropped it: with a box about a ball of radius
    /// 1.2e-4 it cycled through the same five sets (issue 38).
    fn working_set(&mut self, t: f64, z: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        let n = self.game.shape().len();
        let d = self.game.shape().dim;
        let m = self.scalars.len();
        let mut z = z.to_vec();
        let mut phi = vec![0.0; n + m];
        let mut lin = self.residual(t, &z, &mut phi);
        let mut f = vec![0.0; n];
        let mut set: Vec<usize> = (0..m)
            .filter(|&c| z[n + c] > 0.0 && lin.g[c] > -TOLERANCE)
            .collect();
        let mut steps = 0;
        for _ in 0..120 {
            if set.len() > n {
                return None;
            }
            let mut zh = z.clone();
            for c in 0..m {
                zh[n + c] = if set.contains(&c) {
                    z[n + c].max(0.0)
                } else {
                    0.0
                };
            }
            let parts = self.parts(t, &zh, &lin);
            self.game.pseudo_gradient(t, &z[..n], &mut f);
            let sol = active_step(&parts.hx, &lin.g, &lin.grad, &f, &set)?;
            let before = z.clone();
            take_step(&mut z, &sol, &set, n);
            lin = self.residual(t, &z, &mut phi);
            if norm_inf(&phi) <= TOLERANCE {
                return Some((z, phi));
            }
            steps += 1;
            let size = z[..n].iter().fold(1.0f64, |a, v| a.max(v.abs()));
            let moved = (0..n).fold(0.0f64, |a, r| a.max((z[r] - before[r]).abs()));
            if moved > 1e-12 * size && steps < 8 {
                continue;
            }
            steps = 0;
            let outside = (0..m)
                .filter(|c| !set.contains(c))
                .max_by(|&a, &b| lin.g[a].total_cmp(&lin.g[b]));
            if let Some(c) = outside.filter(|&c| lin.g[c] > TOLERANCE) {
                set.push(c);
                continue;
            }
            let negative = set
                .iter()
                .enumerate()
                .min_by(|a, b| z[n + a.1].total_cmp(&z[n + b.1]))
                .filter(|(_, &c)| z[n + c] < 0.0);
            if let Some((i, &c)) = negative {
                z[n + c] = 0.0;
                set.remove(i);
                lin = self.residual(t, &z, &mut phi);
                continue;
            }
            // A consistent set: what rounding leaves, at a fixed point of
            // `x` (else more steps on the same set; a small ball's
            // multipliers jitter in the last bits of `x - c`).
            if within_rounding(&lin, &z, &phi, d) && settled(&z[..n], &before[..n]) {
                return Some((z, phi));
            }
        }
        None
    }
}
