//! The constrained referee: `x*(t)`, the variational equilibrium of
//! VI(F^t, K^t), from its KKT system.
//!
//! Every constraint of the game is written as scalar inequalities
//! `g_c(t, x) <= 0`: a lower and an upper bound per coordinate of a player
//! with a box (several boxes merged: the largest lower and smallest upper
//! bound at `t`), `|x_i - c| - r` per ball, `a . x_i - b` per
//! halfspace, `(sum_i a_i . x_i - b) / |a|` per shared constraint. The
//! variational equilibrium is the `x` with multipliers `mu >= 0` such that
//!
//! ```text
//!   F^t(x) + sum_c mu_c grad g_c(x) = 0,   mu_c >= 0,  g_c(x) <= 0,  mu_c g_c(x) = 0,
//! ```
//!
//! one multiplier per shared constraint for every player (the
//! variational equilibrium among the generalized ones). The
//! complementarity is written with the Fischer-Burmeister function
//! `phi(mu, g) = sqrt(mu^2 + g^2) - mu + g`, which is zero exactly when
//! `mu >= 0, g <= 0, mu g = 0`, and the square system is solved by a
//! semismooth Newton method with an Armijo line search on `|Phi|^2 / 2`
//! (a gradient step where the Newton system is singular), warm-started
//! from the previous instant's `(x, mu)`. It stops when
//! `max |Phi| <= `[`TOLERANCE`]: with `F` strongly monotone with modulus
//! `mu_F`, the distance to `x*(t)` is then of order `TOLERANCE / mu_F`.
//! Affine games use their constant Jacobian; others a finite-difference
//! Jacobian of `F` (which only changes how fast Newton converges, not
//! what it converges to).

// Dense linear algebra: index loops over rows and columns read as the maths.
#![allow(clippy::needless_range_loop)]

use std::sync::Arc;

use nalgebra::{DMatrix, DVector};

use crate::constraints::project::SetsAt;
use crate::constraints::{Constraints, LocalSet};
use crate::game::Game;
use crate::numbers::norm_inf;
use crate::solve::{SolveStatus, SolverError};

mod active;

use active::within_rounding;

/// How often (in damped Newton iterations) the active-set method is
/// tried (`KktSolver::active_set`).
const ACTIVE_SET_EVERY: usize = 20;

/// The stopping tolerance on `max |Phi|`.
pub const TOLERANCE: f64 = 1e-12;
/// Where the line search stalls at rounding error, a residual this small
/// is accepted.
pub const ROUNDING_FLOOR: f64 = 1e-10;

/// `phi(mu, g) = sqrt(mu^2 + g^2) - mu + g`, computed without overflow
/// or cancellation: `mu^2 + g^2` overflowed for a bound of 1.4e154 (a box
/// `high = 1e154` far from binding gave `|F(x)| = inf`), and where `mu - g
/// > 0` (the feasible side) the difference `r - (mu - g)` of two large
/// numbers is written `2 mu g / (r + mu - g)`, exact to rounding.
fn fischer_burmeister(mu: f64, g: f64) -> f64 {
    let r = mu.hypot(g);
    let s = mu - g;
    if s > 0.0 {
        2.0 * mu * (g / (r + s))
    } else {
        r - s
    }
}

/// One scalar constraint `g_c(t, x) <= 0`.
#[derive(Clone, Debug)]
enum Scalar {
    /// `low - x_v <= 0`: the largest lower bound of player `p`'s boxes,
    /// coordinate `c`.
    Lower { p: usize, c: usize },
    /// `x_v - high <= 0`.
    Upper { p: usize, c: usize },
    /// Player `p`'s set number `set`, a ball or a halfspace.
    Set { p: usize, set: usize },
    /// Shared constraint number `n`.
    Shared { n: usize },
}

/// The KKT solver of one constrained game.
#[derive(Debug)]
pub struct KktSolver {
    game: Arc<dyn Game>,
    cons: Arc<Constraints>,
    scalars: Vec<Scalar>,
    affine: Option<DMatrix<f64>>,
    /// The warm start: `x` then `mu`.
    z: Vec<f64>,
    /// Whether `z` holds a previous solution.
    warm: bool,
    stack: Vec<f64>,
    /// Iteration cap.
    pub max_iterations: usize,
}

/// The constraints' values, gradients and curvature at `(t, x)`.
struct Linearised {
    /// `g_c`.
    g: Vec<f64>,
    /// `grad g_c`, one column per constraint (`n x m`).
    grad: DMatrix<f64>,
    /// Per constraint, the player whose block has curvature
    /// `curvature (I - u u^T)` with `u` the constraint's gradient (a
    /// ball).
    ball: Vec<Option<usize>>,
    /// A ball's `1 / |x_i - c|` (0 at its centre).
    curvature: Vec<f64>,
}

/// The generalized Jacobian of `Phi`, in parts (`KktSolver::parts`).
struct Parts {
    /// `d (F + sum_c mu_c grad g_c) / dx`.
    hx: DMatrix<f64>,
    /// `d phi_c / d mu_c`.
    dm: Vec<f64>,
    /// `d phi_c / d g_c`.
    dg: Vec<f64>,
}

impl KktSolver {
    /// A solver for `game` under `cons`.
    pub fn new(game: Arc<dyn Game>, cons: Arc<Constraints>) -> KktSolver {
        let shape = game.shape();
        let mut scalars = Vec::new();
        for p in 0..shape.players {
            let sets = cons.local(crate::ids::PlayerId(p as u32));
            if sets.iter().any(|s| matches!(s, LocalSet::Box { .. })) {
                for c in 0..shape.dim {
                    let has = |low: bool| {
                        sets.iter().any(|s| match s {
                            LocalSet::Box { low: l, high: h } => {
                                if low {
                                    l[c].is_some()
                                } else {
                                    h[c].is_some()
                                }
                            }
                            _ => false,
                        })
                    };
                    if has(true) {
                        scalars.push(Scalar::Lower { p, c });
                    }
                    if has(false) {
                        scalars.push(Scalar::Upper { p, c });
                    }
                }
            }
            for (set, s) in sets.iter().enumerate() {
                if !matches!(s, LocalSet::Box { .. }) {
                    scalars.push(Scalar::Set { p, set });
                }
            }
        }
        for n in 0..cons.shared().len() {
            scalars.push(Scalar::Shared { n });
        }
        let len = shape.len() + scalars.len();
        KktSolver {
            affine: game.affine_jacobian(),
            game,
            cons,
            scalars,
            z: vec![0.0; len],
            warm: false,
            stack: Vec::new(),
            max_iterations: 200,
        }
    }

    /// The multipliers of the last solve, one per scalar constraint; the
    /// shared constraints' come last, in file order.
    pub fn multipliers(&self) -> &[f64] {
        &self.z[self.game.shape().len()..]
    }

    fn linearise(&mut self, t: f64, x: &[f64]) -> Linearised {
        let shape = self.game.shape();
        let (n, d, m) = (shape.len(), shape.dim, self.scalars.len());
        let mut g = vec![0.0; m];
        let mut grad = DMatrix::zeros(n, m);
        let mut ball = vec![None; m];
        let mut curvature = vec![0.0; m];
        let stack = &mut self.stack;
        for (col, s) in self.scalars.iter().enumerate() {
            match *s {
                Scalar::Lower { p, c } | Scalar::Upper { p, c } => {
                    let lower = matches!(s, Scalar::Lower { .. });
                    let sets = self.cons.local(crate::ids::PlayerId(p as u32));
                    let mut bound = if lower {
                        f64::NEG_INFINITY
                    } else {
                        f64::INFINITY
                    };
                    for set in sets {
                        if let LocalSet::Box { low, high } = set {
                            let f = if lower { &low[c] } else { &high[c] };
                            if let Some(f) = f {
                                let v = f.eval(t, stack);
                                bound = if lower { bound.max(v) } else { bound.min(v) };
                            }
                        }
                    }
                    let v = p * d + c;
                    if bound.is_finite() {
                        if lower {
                            g[col] = bound - x[v];
                            grad[(v, col)] = -1.0;
                        } else {
                            g[col] = x[v] - bound;
                            grad[(v, col)] = 1.0;
                        }
                    } else {
                        // No bound at this instant: never active.
                        g[col] = -1.0;
                    }
                }
                Scalar::Set { p, set } => {
                    let own = &x[p * d..(p + 1) * d];
                    match &self.cons.local(crate::ids::PlayerId(p as u32))[set] {
                        LocalSet::Ball { centre, radius } => {
                            // |x_i - c| - r: a unit gradient, exact along
                            // the radius (a Newton step from outside lands
                            // on the sphere; the squared form halved the
                            // distance per step, and a ball of radius 3e-3
                            // at distance 6.6 stalled at g = 1.7e3 in it),
                            // and no squares to overflow. At the centre,
                            // where it is inactive, the gradient 0 (a
                            // subgradient).
                            let r = radius.eval(t, stack);
                            let base = p * d;
                            let mut dist = 0.0f64;
                            for (k, f) in centre.iter().enumerate() {
                                let e = own[k] - f.eval(t, stack);
                                grad[(base + k, col)] = e;
                                dist = dist.hypot(e);
                            }
                            g[col] = dist - r;
                            // Not at a subnormal distance either, where 1 /
                            // dist is infinite.
                            if dist >= f64::MIN_POSITIVE && dist.is_finite() {
                                for k in 0..d {
                                    grad[(base + k, col)] /= dist;
                                }
                                curvature[col] = 1.0 / dist;
                            } else {
                                for k in 0..d {
                                    grad[(base + k, col)] = 0.0;
                                }
                            }
                            ball[col] = Some(p);
                        }
                        half @ LocalSet::Halfspace { .. } => {
                            // With its unit normal (`LocalSet::at`).
                            let crate::constraints::SetAt::Half { a, b } = half.at(t, stack) else {
                                unreachable!("a halfspace is a halfspace")
                            };
                            let mut v = -b;
                            for (k, ak) in a.iter().enumerate() {
                                v += ak * own[k];
                                grad[(p * d + k, col)] = *ak;
                            }
                            g[col] = v;
                        }
                        LocalSet::Box { .. } => unreachable!("boxes are bounds"),
                    }
                }
                Scalar::Shared { n: k } => {
                    // With its normal made a unit vector over all its
                    // terms, as a halfspace's: `a . x - b` with every
                    // `a_i` of 1e-13 was within the tolerance at the
                    // unconstrained equilibrium, 1.1 over the budget
                    // (issue 38). The largest |a_i| first, so that the
                    // norm neither overflows nor underflows.
                    let sh = &self.cons.shared()[k];
                    let mut big = 0.0f64;
                    for (p, a) in &sh.terms {
                        let base = p.index() * d;
                        for (c, f) in a.iter().enumerate() {
                            let ac = f.eval(t, stack);
                            grad[(base + c, col)] = ac;
                            big = big.max(ac.abs());
                        }
                    }
                    let mut sq = 0.0;
                    for (p, a) in &sh.terms {
                        let base = p.index() * d;
                        for c in 0..a.len() {
                            sq += (grad[(base + c, col)] / big).powi(2);
                        }
                    }
                    let norm = big * sq.sqrt();
                    let b = sh.b.eval(t, stack);
                    // As written where the scaled bound would overflow.
                    let fine = norm > 0.0 && norm.is_finite() && (b / norm).is_finite();
                    let unit = if fine { norm } else { 1.0 };
                    let mut v = -(b / unit);
                    for (p, a) in &sh.terms {
                        let base = p.index() * d;
                        for c in 0..a.len() {
                            grad[(base + c, col)] /= unit;
                            v += grad[(base + c, col)] * x[base + c];
                        }
                    }
                    g[col] = v;
                }
            }
        }
        Linearised {
            g,
            grad,
            ball,
            curvature,
        }
    }

    /// `Phi(z)` at `t` into `out`, with the linearisation it used.
    fn residual(&mut self, t: f64, z: &[f64], out: &mut [f64]) -> Linearised {
        let n = self.game.shape().len();
        let (x, mu) = z.split_at(n);
        self.game.pseudo_gradient(t, x, &mut out[..n]);
        let lin = self.linearise(t, x);
        for (c, &mc) in mu.iter().enumerate() {
            if mc != 0.0 {
                for r in 0..n {
                    out[r] += mc * lin.grad[(r, c)];
                }
            }
            out[n + c] = fischer_burmeister(mc, lin.g[c]);
        }
        lin
    }

    /// The generalized Jacobian's parts at `z`: the `n x n` block
    /// `d (F + sum_c mu_c grad g_c) / dx` and, per constraint, `phi`'s
    /// derivatives in `mu_c` and in `g_c`.
    fn parts(&mut self, t: f64, z: &[f64], lin: &Linearised) -> Parts {
        let shape = self.game.shape();
        let (n, d) = (shape.len(), shape.dim);
        let m = self.scalars.len();
        let (x, mu) = z.split_at(n);
        let mut hx = match &self.affine {
            Some(q) => q.clone(),
            None => {
                // Finite differences of F alone (the constraint terms are
                // added exactly below).
                let mut j = DMatrix::zeros(n, n);
                let mut base = vec![0.0; n];
                self.game.pseudo_gradient(t, x, &mut base);
                let mut y = x.to_vec();
                let mut fy = vec![0.0; n];
                for c in 0..n {
                    let step = 1e-7 * (1.0 + x[c].abs());
                    y[c] = x[c] + step;
                    self.game.pseudo_gradient(t, &y, &mut fy);
                    y[c] = x[c];
                    for r in 0..n {
                        j[(r, c)] = (fy[r] - base[r]) / step;
                    }
                }
                j
            }
        };
        let (mut dm, mut dg) = (vec![0.0; m], vec![0.0; m]);
        for c in 0..m {
            if let Some(p) = lin.ball[c] {
                // mu / |x_i - c| (I - u u^T), the distance's Hessian.
                let w = mu[c] * lin.curvature[c];
                if w != 0.0 && w.is_finite() {
                    let base = p * d;
                    for a in 0..d {
                        let ua = lin.grad[(base + a, c)];
                        hx[(base + a, base + a)] += w;
                        for b in 0..d {
                            hx[(base + a, base + b)] -= w * ua * lin.grad[(base + b, c)];
                        }
                    }
                }
            }
            let (mc, g) = (mu[c], lin.g[c]);
            // hypot: no overflow for bounds up to the f64 range.
            let rho = mc.hypot(g);
            (dm[c], dg[c]) = if rho > 1e-300 {
                (mc / rho - 1.0, g / rho + 1.0)
            } else {
                let s = std::f64::consts::FRAC_1_SQRT_2;
                (s - 1.0, 1.0 - s)
            };
        }
        Parts { hx, dm, dg }
    }

    /// The Newton direction `J^{-1} Phi`, from a system condensed to the
    /// `n` coordinates and the nearly active constraints: a constraint
    /// with `dphi / dmu <= -1/2` (inactive, or violated with a small
    /// multiplier) has its multiplier's step eliminated exactly, `dmu_c =
    /// (Phi_c - dg_c grad g_c . dx) / dm_c`, which adds the rank-one
    /// `-dg_c / dm_c grad g_c grad g_c^T >= 0` to the coordinates' block.
    /// So thousands of halfspaces cost `O(m d^2)` each, not a dense LU of
    /// `n + m` unknowns. `None` where the system is singular.
    fn newton_direction(parts: &Parts, lin: &Linearised, phi: &[f64]) -> Option<Vec<f64>> {
        let n = parts.hx.nrows();
        let m = parts.dm.len();
        let mut kept: Vec<usize> = (0..m).filter(|&c| parts.dm[c] > -0.5).collect();
        let most = 2 * n + 64;
        if kept.len() > most {
            // The most nearly active stay, the others are eliminated too (a
            // multiplier with dm_c = 0 exactly as if dm_c were -1e-12: an
            // inexact direction, which the line search checks).
            kept.sort_by(|&a, &b| parts.dm[b].total_cmp(&parts.dm[a]).then(a.cmp(&b)));
            kept.truncate(most);
            kept.sort_unstable();
        }
        let mut keep = vec![false; m];
        for &c in &kept {
            keep[c] = true;
        }
        let eliminated = |c: usize| !keep[c];
        let dm = |c: usize| parts.dm[c].min(-1e-12);
        let size = n + kept.len();
        let mut mat = DMatrix::<f64>::zeros(size, size);
        mat.view_mut((0, 0), (n, n)).copy_from(&parts.hx);
        let mut rhs = DVector::<f64>::zeros(size);
        rhs.rows_mut(0, n).copy_from_slice(&phi[..n]);
        let mut nz: Vec<(usize, f64)> = Vec::new();
        for c in (0..m).filter(|&c| eliminated(c)) {
            nz.clear();
            nz.extend(
                lin.grad
                    .column(c)
                    .iter()
                    .enumerate()
                    .filter(|(_, v)| **v != 0.0)
                    .map(|(r, v)| (r, *v)),
            );
            let w = -parts.dg[c] / dm(c);
            let f = phi[n + c] / dm(c);
            for &(a, ga) in &nz {
                rhs[a] -= ga * f;
                if w != 0.0 {
                    for &(b, gb) in &nz {
                        mat[(a, b)] += w * ga * gb;
                    }
                }
            }
        }
        for (i, &c) in kept.iter().enumerate() {
            for (r, &gr) in lin.grad.column(c).iter().enumerate() {
                if gr != 0.0 {
                    mat[(r, n + i)] = gr;
                    mat[(n + i, r)] = parts.dg[c] * gr;
                }
            }
            mat[(n + i, n + i)] = parts.dm[c];
            rhs[n + i] = phi[n + c];
        }
        let sol = mat.lu().solve(&rhs)?;
        let dx = &sol.as_slice()[..n];
        let mut dz = vec![0.0; n + m];
        dz[..n].copy_from_slice(dx);
        for c in 0..m {
            if eliminated(c) {
                let gdx = lin.grad.column(c).dot(&DVector::from_column_slice(dx));
                dz[n + c] = (phi[n + c] - parts.dg[c] * gdx) / dm(c);
            }
        }
        for (i, &c) in kept.iter().enumerate() {
            dz[n + c] = sol[n + i];
        }
        dz.iter().all(|v| v.is_finite()).then_some(dz)
    }

    /// `J^T Phi`, the gradient of `|Phi|^2 / 2`, without forming `J`.
    fn gradient(parts: &Parts, lin: &Linearised, phi: &[f64]) -> Vec<f64> {
        let n = parts.hx.nrows();
        let m = parts.dm.len();
        let px = DVector::from_column_slice(&phi[..n]);
        let mut out = vec![0.0; n + m];
        out[..n].copy_from_slice((parts.hx.transpose() * &px).as_slice());
        for c in 0..m {
            let col = lin.grad.column(c);
            let pc = phi[n + c];
            for (r, &gr) in col.iter().enumerate() {
                if gr != 0.0 {
                    out[r] += parts.dg[c] * gr * pc;
                }
            }
            out[n + c] = col.dot(&px) + parts.dm[c] * pc;
        }
        out
    }

    /// Writes `x*(t)` into `out`: from the previous instant's solution,
    /// and, where that fails, once more from a cold start (a warm start
    /// from a degenerate instant, multipliers grown without bound, must
    /// not sink the next instant).
    pub fn solve(&mut self, t: f64, out: &mut [f64]) -> Result<SolveStatus, SolverError> {
        let n = self.game.shape().len();
        let start = match self.warm {
            true => self.z.clone(),
            false => self.cold(t),
        };
        let z = match self.solve_from(t, start) {
            Ok(z) => z,
            Err(_) if self.warm => {
                let cold = self.cold(t);
                self.solve_from(t, cold)?
            }
            Err(e) => return Err(e),
        };
        let status = z.1;
        self.z.copy_from_slice(&z.0);
        self.warm = true;
        out.copy_from_slice(&self.z[..n]);
        self.project_own_blocks(t, out);
        Ok(status)
    }

    /// The cold start: the origin and no multipliers, or, where `F` is
    /// not finite at the origin (a formula outside its domain there:
    /// `sqrt(x0)^3`), a point of the `[init]` box, player 0's first
    /// estimate (as the unconstrained referee, `crate::solver`).
    fn cold(&mut self, t: f64) -> Vec<f64> {
        let n = self.game.shape().len();
        let mut z = vec![0.0; self.z.len()];
        let mut f = vec![0.0; n];
        self.game.pseudo_gradient(t, &z[..n], &mut f);
        if !f.iter().all(|v| v.is_finite()) {
            let start = self.game.initial_estimate(crate::ids::PlayerId(0), 0);
            if start.len() == n {
                z[..n].copy_from_slice(&start);
            }
        }
        z
    }

    /// Projects each player's block of `x` onto the intersection of its
    /// own sets at `t`, where it is outside any of them. `x*_i` lies in
    /// that intersection and the projection onto a convex set is
    /// non-expansive, so this moves no block further from `x*_i`; it
    /// puts the block inside to the projection's accuracy, which a
    /// residual within the tolerance does not: where two sets meet at a
    /// small angle (a disc cut by a halfspace to a lens 1e-7 wide), `g_c
    /// <= 1e-12` for each can leave the point 1e-9 outside the lens
    /// (issue 38). A projection that does not converge (an empty
    /// intersection, a single point) leaves the block as it was.
    fn project_own_blocks(&mut self, t: f64, x: &mut [f64]) {
        let shape = self.game.shape();
        let d = shape.dim;
        for p in 0..shape.players {
            let sets = self.cons.local(crate::ids::PlayerId(p as u32));
            if sets.is_empty() {
                continue;
            }
            let at = SetsAt::new(d, sets.iter().map(|s| s.at(t, &mut self.stack)).collect());
            let own = &mut x[p * d..(p + 1) * d];
            if at.largest_distance(own) > 0.0 {
                let mut y = own.to_vec();
                if at.project(&mut y).converged {
                    own.copy_from_slice(&y);
                }
            }
        }
    }

    /// Semismooth Newton from `z`: the solution and how it went.
    fn solve_from(
        &mut self,
        t: f64,
        mut z: Vec<f64>,
    ) -> Result<(Vec<f64>, SolveStatus), SolverError> {
        let len = self.z.len();
        let mut phi = vec![0.0; len];
        let mut lin = self.residual(t, &z, &mut phi);
        let half_sq = |v: &[f64]| 0.5 * v.iter().map(|a| a * a).sum::<f64>();
        let mut iterations = 0;
        let mut trial = vec![0.0; len];
        let mut phi_trial = vec![0.0; len];
        // A NaN residual is not within the tolerance (it was taken as 0,
        // and a NaN gradient at the start returned the start as
        // converged).
        while norm_inf(&phi) > TOLERANCE || norm_inf(&phi).is_nan() {
            // Steps that still decrease |Phi| by rounding alone (a ball of
            // radius 6e-5 at distance 4.7 from the origin, its
            // stationarity stuck at 1.2e-11) end within the floor, as a
            // stalled line search does.
            let d = self.game.shape().dim;
            if iterations == self.max_iterations && within_rounding(&lin, &z, &phi, d) {
                break;
            }
            if iterations == self.max_iterations || !norm_inf(&phi).is_finite() {
                return Err(self.failed(t, &z, &phi, iterations));
            }
            // Where the damped steps crawl (a lens far thinner than the
            // distance to it: multipliers that must grow as 1 / sqrt(width)),
            // the active set they point to is solved for directly.
            if iterations > 0 && iterations % ACTIVE_SET_EVERY == 0 {
                if let Some((zs, ps)) = self.active_set(t, &z) {
                    (z, phi) = (zs, ps);
                    break;
                }
            }
            iterations += 1;
            let parts = self.parts(t, &z, &lin);
            let newton = Self::newton_direction(&parts, &lin, &phi);
            let psi = half_sq(&phi);
            let mut accepted = false;
            let steepest = Self::gradient(&parts, &lin, &phi);
            for direction in [newton, Some(steepest)].into_iter().flatten() {
                let mut step = 1.0;
                while step > 1e-12 {
                    for k in 0..len {
                        trial[k] = z[k] - step * direction[k];
                    }
                    let l = self.residual(t, &trial, &mut phi_trial);
                    let psi_trial = half_sq(&phi_trial);
                    if psi_trial <= (1.0 - 1e-4 * step) * psi {
                        z.copy_from_slice(&trial);
                        phi.copy_from_slice(&phi_trial);
                        lin = l;
                        accepted = true;
                        break;
                    }
                    step *= 0.5;
                }
                if accepted {
                    break;
                }
            }
            if !accepted {
                // No direction decreases |Phi| any more: rounding error,
                // or an active set to solve for directly.
                if within_rounding(&lin, &z, &phi, self.game.shape().dim) {
                    break;
                }
                if let Some((zs, ps)) = self.active_set(t, &z) {
                    (z, phi) = (zs, ps);
                    break;
                }
                return Err(self.failed(t, &z, &phi, iterations));
            }
        }
        let residual = norm_inf(&phi);
        Ok((
            z,
            SolveStatus {
                iterations,
                residual,
            },
        ))
    }

    /// The failure, naming where `Phi` is largest: a player's
    /// stationarity (its coordinate, `x` there) or a constraint by its file
    /// entry (`g` and its multiplier there).
    fn failed(&mut self, t: f64, z: &[f64], phi: &[f64], iterations: usize) -> SolverError {
        let n = self.game.shape().len();
        let d = self.game.shape().dim;
        let residual = norm_inf(phi);
        let Some((at, v)) = phi
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        else {
            return SolverError::NotConverged {
                t,
                worst: String::new(),
                residual,
                iterations,
                tolerance: TOLERANCE,
            };
        };
        let worst = if at < n {
            format!(
                "; the largest residual is player {}'s stationarity, coordinate {}: {v:e} at x = {:e}",
                at / d,
                at % d,
                z[at]
            )
        } else {
            let c = at - n;
            let lin = self.linearise(t, &z[..n]);
            let what = match &self.scalars[c] {
                Scalar::Lower { p, c } => format!("player {p}'s box: low[{c}]"),
                Scalar::Upper { p, c } => format!("player {p}'s box: high[{c}]"),
                Scalar::Set { p, set } => {
                    let id = crate::ids::PlayerId(*p as u32);
                    let kind = match &self.cons.local(id)[*set] {
                        LocalSet::Ball { .. } => "a ball",
                        LocalSet::Halfspace { .. } => "a halfspace",
                        LocalSet::Box { .. } => "a box",
                    };
                    format!(
                        "player {p}'s [[local]] {} ({kind})",
                        self.cons.entry(id, *set)
                    )
                }
                Scalar::Shared { n } => format!("[[shared]] {n}"),
            };
            format!(
                "; the largest residual is {what}: g = {:e} (<= 0 wanted), multiplier {:e}",
                lin.g[c], z[at]
            )
        };
        // Sets that are degenerate at this instant (a tick the run's
        // checks did not sample, or an instant given to the solver
        // directly) are named as the validation names them (issue 38).
        let worst = match crate::constraints::file::check_at(&self.cons, t, &mut Vec::new()) {
            Err(why) => format!("{worst}; the sets are degenerate at this instant: {why}"),
            Ok(()) => worst,
        };
        SolverError::NotConverged {
            t,
            worst,
            residual,
            iterations,
            tolerance: TOLERANCE,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::SetAt;
    use crate::games::file::FileGame;
    use crate::ids::PlayerId;

    const EXAMPLES: [(&str, &str); 3] = [
        (
            "constrained.toml",
            include_str!("../../../examples/games/constrained.toml"),
        ),
        (
            "robots-arena.toml",
            include_str!("../../../examples/games/robots-arena.toml"),
        ),
        (
            "cournot-markets.toml",
            include_str!("../../../examples/games/cournot-markets.toml"),
        ),
    ];

    /// Projection onto one set, written out again here (not
    /// `SetAt::project`): every example has at most one set per player.
    fn project(set: &SetAt, x: &mut [f64]) {
        match set {
            SetAt::Box { lo, hi } => {
                for k in 0..x.len() {
                    x[k] = x[k].clamp(lo[k], hi[k]);
                }
            }
            SetAt::Ball { c, r } => {
                let d: f64 = (0..x.len())
                    .map(|k| (x[k] - c[k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                if d > *r {
                    for k in 0..x.len() {
                        x[k] = c[k] + (x[k] - c[k]) * r / d;
                    }
                }
            }
            SetAt::Half { a, b } => {
                let ax: f64 = (0..x.len()).map(|k| a[k] * x[k]).sum();
                let aa: f64 = a.iter().map(|v| v * v).sum();
                if ax > *b {
                    for k in 0..x.len() {
                        x[k] -= (ax - b) / aa * a[k];
                    }
                }
            }
        }
    }

    /// Projection onto an intersection: Dykstra's algorithm again, run to
    /// a fixed point (one set: its projection).
    fn project_all(sets: &[SetAt], x: &mut [f64]) {
        if sets.len() == 1 {
            return project(&sets[0], x);
        }
        let d = x.len();
        let mut p = vec![vec![0.0; d]; sets.len()];
        for _ in 0..100_000 {
            let before = x.to_vec();
            for (j, s) in sets.iter().enumerate() {
                let y: Vec<f64> = (0..d).map(|k| x[k] + p[j][k]).collect();
                x.copy_from_slice(&y);
                project(s, x);
                for k in 0..d {
                    p[j][k] = y[k] - x[k];
                }
            }
            let scale = x.iter().fold(1.0f64, |a, v| a.max(v.abs()));
            if (0..d).all(|k| (x[k] - before[k]).abs() < 1e-15 * scale) {
                return;
            }
        }
    }

    /// An independent solver of the same variational inequality:
    /// Korpelevich's extragradient method on the primal-dual operator
    /// `T(x, lambda) = (F(x) + A^T lambda, b - A x)` over
    /// `K_1 x ... x K_N x R_+^m`, until the natural residual is below 1e-11.
    fn extragradient(game: &FileGame, t: f64) -> Vec<f64> {
        extragradient_with(game, t, 0.02, 1e-11)
    }

    /// [`extragradient`] with step `gamma`, until the natural residual is
    /// below `tol`.
    fn extragradient_with(game: &FileGame, t: f64, gamma: f64, tol: f64) -> Vec<f64> {
        let shape = game.shape();
        let (n, d) = (shape.len(), shape.dim);
        let cons = game.constraints().unwrap();
        let mut stack = Vec::new();
        let sets: Vec<Vec<SetAt>> = (0..shape.players)
            .map(|i| {
                let own = cons.local(PlayerId(i as u32));
                own.iter().map(|s| s.at(t, &mut stack)).collect()
            })
            .collect();
        let m = cons.multipliers();
        let mut a = vec![0.0; m * n];
        let mut b = vec![0.0; m];
        for (c, s) in cons.shared().iter().enumerate() {
            b[c] = s.b.eval(t, &mut stack);
            for (p, row) in &s.terms {
                for (k, f) in row.iter().enumerate() {
                    a[c * n + p.index() * d + k] = f.eval(t, &mut stack);
                }
            }
        }
        let op = |w: &[f64], out: &mut [f64]| {
            let (x, l) = w.split_at(n);
            game.pseudo_gradient(t, x, &mut out[..n]);
            for c in 0..m {
                let mut ax = 0.0;
                for v in 0..n {
                    out[v] += a[c * n + v] * l[c];
                    ax += a[c * n + v] * x[v];
                }
                out[n + c] = b[c] - ax;
            }
        };
        let proj = |w: &mut [f64]| {
            for (i, s) in sets.iter().enumerate() {
                project_all(s, &mut w[i * d..(i + 1) * d]);
            }
            for l in &mut w[n..] {
                *l = l.max(0.0);
            }
        };
        let mut w = vec![0.0; n + m];
        let (mut tw, mut half, mut th) = (vec![0.0; n + m], vec![0.0; n + m], vec![0.0; n + m]);
        for _ in 0..2_000_000 {
            op(&w, &mut tw);
            for k in 0..n + m {
                half[k] = w[k] - gamma * tw[k];
            }
            proj(&mut half);
            let residual = w
                .iter()
                .zip(&half)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            if residual < tol {
                return w[..n].to_vec();
            }
            op(&half, &mut th);
            for k in 0..n + m {
                w[k] -= gamma * th[k];
            }
            proj(&mut w);
        }
        panic!("the extragradient method did not converge at t = {t}");
    }

    /// A game of `d`-vectors for two players, `J_i = k_i / 2 |x_i - p_i|^2
    /// + e x_0 . x_1` (strongly monotone: `e^2 < k_0 k_1`), with player
    /// 0's and the shared constraints `sets`.
    fn two_pulled(d: usize, k: [f64; 2], e: f64, p: [&[f64]; 2], sets: &str) -> Arc<FileGame> {
        Arc::new(FileGame::parse("g.toml", &two_pulled_text(d, k, e, p, sets)).unwrap())
    }

    /// The file of [`two_pulled`].
    fn two_pulled_text(d: usize, k: [f64; 2], e: f64, p: [&[f64]; 2], sets: &str) -> String {
        let var = |i: usize, c: usize| match d {
            1 => format!("x{i}"),
            _ => format!("x{i}_{c}"),
        };
        let mut text = format!("players = 2\ndim = {d}\n");
        for i in 0..2 {
            let own: Vec<String> = (0..d)
                .map(|c| format!("({} - {:e})^2", var(i, c), p[i][c]))
                .collect();
            let cross: Vec<String> = (0..d)
                .map(|c| format!("{}*{}", var(0, c), var(1, c)))
                .collect();
            text.push_str(&format!(
                "[[cost]]\nplayer = {i}\nJ = \"{:e}*({}) + {e:e}*({})\"\n",
                0.5 * k[i],
                own.join(" + "),
                cross.join(" + ")
            ));
        }
        text.push_str(sets);
        text
    }

    /// The audit's games (issue 38): a ball for player 0 on the far side
    /// of its centre from the start, in 1-D the interval [0.29, 0.31] as a
    /// ball, which the box [0.29, 0.31] solved to 0.31, and as a ball of
    /// radius 1e-7. Before, the damped Newton steps stalled with a
    /// negative multiplier and the active-set method, with the curvature
    /// of that negative multiplier, stepped to the wrong side: "did not
    /// converge ... (a ball): g = 4.09e-1, multiplier -8.04e-1".
    #[test]
    fn a_ball_on_the_far_side_of_its_centre_is_solved() {
        let one = |sets: &str| {
            let game = two_pulled(1, [1.0, 1.0], 0.1, [&[1.0], &[1.0]], sets);
            let mut solver = crate::solver::NashSolver::new(game).unwrap();
            let mut x = vec![0.0; 2];
            solver
                .solve(0.0, &mut x)
                .unwrap_or_else(|e| panic!("{sets}: {e}"));
            x
        };
        let boxed = one("[[local]]\nplayer = 0\nlow = [0.29]\nhigh = [0.31]\n");
        let ball = one("[[local]]\nplayer = 0\ncentre = [0.3]\nradius = 0.01\n");
        assert!((boxed[0] - 0.31).abs() < 1e-12, "{boxed:?}");
        assert!(
            (ball[0] - 0.31).abs() < 1e-12 && (ball[1] - boxed[1]).abs() < 1e-12,
            "{ball:?}"
        );
        let tiny = one("[[local]]\nplayer = 0\ncentre = [0.3]\nradius = 1e-7\n");
        assert!((tiny[0] - 0.3000001).abs() < 1e-15, "{tiny:?}");
        // The audit's 2-D game: x*_0 on the disc, where the extragradient
        // method puts it.
        for r in [0.1, 0.2, 0.5] {
            let sets = format!("[[local]]\nplayer = 0\ncentre = [0.3, 0.2]\nradius = {r}\n");
            let game = two_pulled(2, [1.0, 1.0], 0.1, [&[3.0, 3.0], &[3.0, 3.0]], &sets);
            let mut solver = crate::solver::NashSolver::new(game.clone()).unwrap();
            let mut x = vec![0.0; 4];
            for t in [0.0, 1.0] {
                solver
                    .solve(t, &mut x)
                    .unwrap_or_else(|e| panic!("r = {r}: {e}"));
            }
            let want = extragradient(&game, 1.0);
            let gap = x
                .iter()
                .zip(&want)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(gap < 1e-8, "r = {r}: {x:?} against {want:?}");
            assert!(((x[0] - 0.3).hypot(x[1] - 0.2) - r).abs() < 1e-12, "{x:?}");
        }
    }

    /// The rounding allowance for balls (issue 38) does not accept an
    /// empty set: player 0 in a ball of radius 1e-7 about 1, player 1 in
    /// [1, 2], and a shared budget `x_0 + x_1 <= b` that misses them by 1,
    /// 1e-6 and 1e-9: refused, by the file's check of the budget or by
    /// the referee (which accepted 1e-9 with multipliers grown to 1e3,
    /// the allowance counted on the complementarity rows too).
    #[test]
    fn an_empty_intersection_with_a_tiny_ball_is_refused() {
        for gap in [1.0, 1e-6, 1e-9] {
            let b = 1.0 - 1e-7 + 1.0 - gap;
            let sets = format!(
                "[[local]]\nplayer = 0\ncentre = [1]\nradius = 1e-7\n[[local]]\nplayer = 1\nlow = [1]\nhigh = [2]\n[[shared]]\nb = {b:e}\n[[shared.term]]\nplayer = 0\na = [1]\n[[shared.term]]\nplayer = 1\na = [1]\n"
            );
            let text = two_pulled_text(1, [1.0, 1.0], 0.1, [&[3.0], &[3.0]], &sets);
            // Refused by the file's check of the budget, or by the referee.
            let Ok(game) = FileGame::parse("g.toml", &text) else {
                continue;
            };
            let mut solver = crate::solver::NashSolver::new(Arc::new(game)).unwrap();
            let mut x = vec![0.0; 2];
            let solved = solver.solve(0.0, &mut x);
            assert!(solved.is_err(), "gap {gap:e}: {x:?}");
        }
    }

    /// A review of issue 38's fix: a NaN row of the KKT residual counted
    /// as 0 (`f64::max` drops NaN), so a gradient that is NaN at the cold
    /// start (`sqrt(x0)^3` at 0) returned the origin as converged (x0* is
    /// about 1.80); and a ball whose centre is at a subnormal distance
    /// from the point had an infinite curvature, NaN in the Hessian.
    #[test]
    fn a_nan_residual_is_not_converged_and_a_subnormal_distance_is_no_curvature() {
        let text = "players = 2\ndim = 1\n[init]\nlow = 1.0\nhigh = 3.0\n[[cost]]\nplayer = 0\nJ = \"0.5*(x0 - 2)^2 + 0.1*sqrt(x0)^3\"\n[[cost]]\nplayer = 1\nJ = \"0.5*x1^2\"\n[[local]]\nplayer = 1\nlow = [-5]\nhigh = [5]\n";
        let game = Arc::new(FileGame::parse("g.toml", text).unwrap());
        let mut solver = crate::solver::NashSolver::new(game.clone()).unwrap();
        let mut x = vec![0.0; 2];
        solver.solve(0.0, &mut x).unwrap();
        let mut f = vec![0.0; 2];
        game.pseudo_gradient(0.0, &x, &mut f);
        assert!(
            x[0] > 1.0 && f.iter().all(|v| v.abs() < 1e-9),
            "{x:?}: F = {f:?}"
        );
        let sets = "[[local]]\nplayer = 0\ncentre = [1e-310]\nradius = 1\n";
        let game = two_pulled(1, [1.0, 1.0], 0.1, [&[1.0], &[1.0]], sets);
        let mut solver = crate::solver::NashSolver::new(game).unwrap();
        for t in [0.0, 1.0] {
            solver.solve(t, &mut x).unwrap();
            assert!(
                (x[0] - 1.0 / 1.1).abs() < 1e-12 && (x[1] - 1.0 / 1.1).abs() < 1e-12,
                "{x:?}"
            );
        }
    }

    /// The audit's budget (issue 38): `s x_0 + s x_1 <= 0.8 s` is the same
    /// set at every `s`, and the referee's `x*` is the same, `(0.4, 0.4)`,
    /// from `s` = 1e-300 to 1e300 (at 1e-13 it was the unconstrained
    /// `(0.909, 0.909)`: `g` was within the tolerance there).
    #[test]
    fn a_shared_budget_is_the_same_set_at_every_scale_of_its_normal() {
        for s in [1.0, 1e-6, 1e-13, 1e-100, 1e-300, 1e13, 1e300] {
            let sets = format!(
                "[[local]]\nplayer = 0\nlow = [0]\nhigh = [1]\n[[local]]\nplayer = 1\nlow = [0]\nhigh = [1]\n[[shared]]\nb = {:e}\n[[shared.term]]\nplayer = 0\na = [{s:e}]\n[[shared.term]]\nplayer = 1\na = [{s:e}]\n",
                0.8 * s
            );
            let game = two_pulled(1, [1.0, 1.0], 0.1, [&[1.0], &[1.0]], &sets);
            let mut solver = crate::solver::NashSolver::new(game).unwrap();
            let mut x = vec![0.0; 2];
            solver
                .solve(0.0, &mut x)
                .unwrap_or_else(|e| panic!("s = {s:e}: {e}"));
            assert!(
                (x[0] - 0.4).abs() < 1e-12 && (x[1] - 0.4).abs() < 1e-12,
                "s = {s:e}: {x:?}"
            );
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]

        /// Issue 38: a ball for player 0 of any centre and radius (alone:
        /// 1e-7 to 1e6 of the scale of the unconstrained equilibrium; with
        /// other sets, from 1e-3 of it), in 1 to 3 dimensions, alone, with a
        /// shared budget (binding or not), or with a box, a halfspace or
        /// both (each containing a ball of radius 0.3 r about its centre,
        /// so that the game is well posed),
        /// cost curvatures from 0.1 to 10: the referee's `x*` is the
        /// extragradient method's to 1e-8 of the scale (one local set), or
        /// a fixed point of the exact projection (several), and a refusal
        /// is a failure.
        #[test]
        fn the_referee_solves_every_ball_as_an_independent_solver(
            d in 1usize..=3,
            exp_r in -7.0f64..6.0,
            exp_c in -1.0f64..2.0,
            dir in proptest::collection::vec(-1.0f64..1.0, 3),
            targets in proptest::collection::vec(-1.0f64..1.0, 6),
            exp_k in proptest::collection::vec(-1.0f64..1.0, 2),
            coupling in -0.9f64..0.9,
            margins in proptest::collection::vec(0.3f64..3.0, 7),
            // Not a box or a halfspace with the budget (5 to 7): the test
            // has no exact independent solver for those.
            extra in 0u8..5,
            budget in -3.0f64..3.0,
        ) {
            // With a box, a halfspace or a budget, radii from 1e-3 of the
            // distance from the origin (or of 1) up only: below, some such
            // games are refused by name, by the file's check
            // (constraints/project.rs: "too thin to project onto") or by
            // the referee ("did not converge": a ball of radius 1e-5 at
            // distance 0.43 in a box and under a halfspace; one of radius
            // 2e-6 in 3-D with a budget). The ball alone at every radius.
            // 9,000 cases passed (six runs of 1,500).
            let exp_r = if extra != 0 { exp_r.max(exp_c.max(0.0) - 3.0) } else { exp_r };
            let r = 10f64.powf(exp_r);
            let norm = dir[..d].iter().fold(0.0f64, |a, v| a.hypot(*v)).max(1e-3);
            let centre: Vec<f64> = (0..d).map(|c| 10f64.powf(exp_c) * dir[c] / norm).collect();
            let k = [10f64.powf(exp_k[0]), 10f64.powf(exp_k[1])];
            let e = coupling * (k[0] * k[1]).sqrt();
            let list = |v: &[f64]| v.iter().map(|a| format!("{a:e}")).collect::<Vec<_>>().join(", ");
            let mut sets = format!("[[local]]\nplayer = 0\ncentre = [{}]\nradius = {r:e}\n", list(&centre));
            if extra & 1 != 0 {
                let low: Vec<f64> = (0..d).map(|c| centre[c] - margins[c] * r).collect();
                let high: Vec<f64> = (0..d).map(|c| centre[c] + margins[3 + c] * r).collect();
                sets.push_str(&format!("[[local]]\nplayer = 0\nlow = [{}]\nhigh = [{}]\n", list(&low), list(&high)));
            }
            if extra & 2 != 0 {
                // Normal -dir (towards the targets' side or not), through a
                // point margins[6] r from the centre.
                let a: Vec<f64> = (0..d).map(|c| dir[(c + 1) % 3] - 0.5).collect();
                let an = a.iter().fold(0.0f64, |s, v| s.hypot(*v)).max(1e-3);
                let a: Vec<f64> = a.iter().map(|v| v / an).collect();
                let b: f64 = (0..d).map(|c| a[c] * centre[c]).sum::<f64>() + margins[6] * r;
                sets.push_str(&format!("[[local]]\nplayer = 0\na = [{}]\nb = {b:e}\n", list(&a)));
            }
            if extra & 4 != 0 {
                let ones = vec![1.0; d];
                sets.push_str(&format!(
                    "[[shared]]\nb = {budget:e}\n[[shared.term]]\nplayer = 0\na = [{0}]\n[[shared.term]]\nplayer = 1\na = [{0}]\n",
                    list(&ones)
                ));
            }
            let game = two_pulled(d, k, e, [&targets[..d], &targets[3..3 + d]], &sets);
            let mut solver = crate::solver::NashSolver::new(game.clone()).unwrap();
            let mut x = vec![0.0; 2 * d];
            let solved = solver.solve(0.0, &mut x);
            proptest::prop_assert!(solved.is_ok(), "{sets}: {}", solved.unwrap_err());
            let scale = 1.0 + 10f64.powf(exp_c);
            let cons = game.constraints().unwrap();
            let mut stack = Vec::new();
            if extra & 3 == 0 {
                // One local set: the extragradient method's projections
                // are exact.
                let lipschitz = k[0].max(k[1]) + e.abs() + 2.0 * d as f64;
                let want = extragradient_with(&game, 0.0, 0.5 / lipschitz, 1e-13 * scale);
                let gap = x.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                proptest::prop_assert!(gap <= 1e-8 * scale, "{sets}: {x:?} against {want:?} ({gap:e})");
            } else {
                // Several sets, no budget: the extragradient method's
                // alternating projections are not exact on an intersection
                // (it put x_0 3.7e-4 outside a box), so the fixed point
                // `x = P_K(x - F(x))` is checked with the exact projection
                // (tested against closed forms in project.rs).
                let mut f = vec![0.0; 2 * d];
                game.pseudo_gradient(0.0, &x, &mut f);
                let mut y: Vec<f64> = x.iter().zip(&f).map(|(a, b)| a - b).collect();
                let at = crate::constraints::project::SetsAt::new(
                    d,
                    cons.local(crate::ids::PlayerId(0)).iter().map(|s| s.at(0.0, &mut stack)).collect(),
                );
                proptest::prop_assert!(at.project(&mut y[..d]).converged);
                let gap = x.iter().zip(&y).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                proptest::prop_assert!(gap <= 1e-9 * scale, "{sets}: {x:?}, natural residual {gap:e}");
            }
            proptest::prop_assert!(cons.violation(0.0, &x, &mut stack) <= 1e-9 * scale);
        }
    }

    #[test]
    fn the_referee_matches_an_independent_solver_on_every_example() {
        // The schema's game with player 0 also in a disc and under a
        // halfspace: three sets of three kinds, binding together.
        let more = format!(
            "{}\n[[local]]\nplayer = 0\ncentre = [\"1\", \"1\"]\nradius = \"0.8\"\n[[local]]\nplayer = 0\na = [\"1\", \"-1\"]\nb = \"0.3*sin(0.1*t)\"\n",
            EXAMPLES[0].1
        );
        let mut all: Vec<(&str, &str)> = EXAMPLES.to_vec();
        all.push(("intersection.toml", &more));
        for (name, text) in all {
            let game = Arc::new(FileGame::parse(name, text).unwrap());
            let cons = game.constraints().unwrap();
            let mut kkt = KktSolver::new(game.clone(), cons.clone());
            let mut x = vec![0.0; game.shape().len()];
            let mut active = 0;
            let mut both = 0;
            for k in 0..12 {
                let t = k as f64 * 9.3;
                let status = kkt.solve(t, &mut x).unwrap();
                assert!(
                    status.residual <= TOLERANCE.max(ROUNDING_FLOOR),
                    "{name}: {status:?}"
                );
                let other = extragradient(&game, t);
                let gap = x
                    .iter()
                    .zip(&other)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                assert!(gap < 1e-6, "{name} at t = {t}: |x* - x_eg| = {gap:e}");
                // The solution is feasible, and some constraint binds.
                let mut stack = Vec::new();
                assert!(
                    cons.violation(t, &x, &mut stack) < 1e-9,
                    "{name} at t = {t}"
                );
                active += kkt.multipliers().iter().filter(|m| **m > 1e-8).count();
                if name == "intersection.toml" {
                    // Player 0's scalars: its box's four bounds, then the
                    // disc and the halfspace, in file order.
                    let mu = kkt.multipliers();
                    both += (mu[4] > 1e-8 && mu[5] > 1e-8) as usize;
                }
            }
            assert!(active > 0, "{name}: no constraint ever binds");
            if name == "intersection.toml" {
                assert!(both > 0, "the disc and the halfspace never bind together");
            }
        }
    }

    #[test]
    fn without_binding_constraints_the_referee_is_the_unconstrained_equilibrium() {
        // A box far from the unconstrained equilibrium changes nothing.
        let text = "players = 2\ndim = 1\n[[cost]]\nplayer = 0\nJ = \"0.5*(x0 - sin(t))^2 + 0.2*x0*x1\"\n[[cost]]\nplayer = 1\nJ = \"0.5*(x1 - 1)^2\"\n";
        let free = Arc::new(FileGame::parse("g.toml", text).unwrap());
        let boxed = format!("{text}[[local]]\nplayer = 0\nlow = [\"-50\"]\nhigh = [\"50\"]\n");
        let boxed = Arc::new(FileGame::parse("g.toml", &boxed).unwrap());
        let mut a = crate::solver::NashSolver::new(free).unwrap();
        let mut b = crate::solver::NashSolver::new(boxed).unwrap();
        let (mut xa, mut xb) = (vec![0.0; 2], vec![0.0; 2]);
        for k in 0..10 {
            let t = k as f64;
            a.solve(t, &mut xa).unwrap();
            b.solve(t, &mut xb).unwrap();
            assert!((xa[0] - xb[0]).abs() < 1e-12 && (xa[1] - xb[1]).abs() < 1e-12);
        }
    }

    /// Bounds over the whole f64 range: a box `[-B, B]` and a budget `b =
    /// B` that never bind leave the unconstrained equilibrium, for `B` from
    /// 1 to 1e308 (from 1.4e154 on, `mu^2 + g^2` overflowed before and the
    /// first tick failed with `|F(x)| = inf`). And the Fischer-Burmeister
    /// function is zero exactly on complementary pairs, at every scale.
    #[test]
    fn bounds_up_to_the_f64_range_are_accepted_where_they_do_not_bind() {
        for e in [0, 10, 100, 153, 154, 155, 200, 300, 307, 308] {
            let big = format!("{:e}", 10f64.powi(e).min(1.7e308));
            let text = format!("players = 2\ndim = 1\n[[cost]]\nplayer = 0\nJ = \"0.5*(x0 - 0.3)^2\"\n[[cost]]\nplayer = 1\nJ = \"0.5*(x1 + 0.2)^2\"\n[[local]]\nplayer = 0\nlow = [\"-{big}\"]\nhigh = [\"{big}\"]\n[[shared]]\nb = \"{big}\"\n[[shared.term]]\nplayer = 0\na = [\"1\"]\n[[shared.term]]\nplayer = 1\na = [\"1\"]\n");
            let game = Arc::new(FileGame::parse("g.toml", &text).unwrap());
            let mut solver = crate::solver::NashSolver::new(game).unwrap();
            let mut x = [0.0; 2];
            solver
                .solve(0.0, &mut x)
                .unwrap_or_else(|err| panic!("B = {big}: {err}"));
            assert!(
                (x[0] - 0.3).abs() < 1e-12 && (x[1] + 0.2).abs() < 1e-12,
                "B = {big}: {x:?}"
            );
        }
        for e in (-300..=300).step_by(25) {
            let s = 10f64.powi(e);
            assert_eq!(fischer_burmeister(0.0, -s), 0.0);
            assert_eq!(fischer_burmeister(s, 0.0), 0.0);
            assert!(
                fischer_burmeister(s, s) > 0.0 && fischer_burmeister(s, -s) < 0.0,
                "{s:e}"
            );
            assert!(fischer_burmeister(0.0, s) > 0.0 && fischer_burmeister(-s, -s) > 0.0);
        }
    }

    /// A failure names where: a budget that the boxes cannot meet (`x_0 +
    /// x_1 <= -5` with both in `[0, 1]`) ends with the constraint or the
    /// bound whose residual is largest, its `g` and multiplier, and the
    /// budget's entry. The budget is infeasible at t = 50.5 only, which
    /// the file's checks do not sample (one that is infeasible there is
    /// refused when the file is read, and a run's ticks are all checked).
    #[test]
    fn a_failure_names_the_constraint_and_its_values() {
        let text = "players = 2\ndim = 1\n[[cost]]\nplayer = 0\nJ = \"0.5*(x0 - 1)^2\"\n[[cost]]\nplayer = 1\nJ = \"0.5*(x1 - 1)^2\"\n[[local]]\nplayer = 0\nlow = [\"0\"]\nhigh = [\"1\"]\n[[local]]\nplayer = 1\nlow = [\"0\"]\nhigh = [\"1\"]\n[[shared]]\nb = \"3 - 8*max(0, 1 - 2000*abs(t - 50.5))\"\n[[shared.term]]\nplayer = 0\na = [\"1\"]\n[[shared.term]]\nplayer = 1\na = [\"1\"]\n";
        let game = Arc::new(FileGame::parse("g.toml", text).unwrap());
        let mut solver = crate::solver::NashSolver::new(game).unwrap();
        let e = solver.solve(50.5, &mut [0.0; 2]).unwrap_err().to_string();
        assert!(
            e.starts_with("the reference Nash equilibrium solver did not converge at t = 50.5"),
            "{e}"
        );
        assert!(e.ends_with("; the sets are degenerate at this instant: [[shared]] 0: cannot be met at t = 50.5 within the players' own sets: sum_i a_i . x_i is at least 0 there, above b = -5"), "{e}");
        let named = [
            "player 0's box: low[0]",
            "player 1's box: low[0]",
            "[[shared]] 0",
        ];
        assert!(
            named
                .iter()
                .any(|w| e.contains(&format!("the largest residual is {w}: g = "))),
            "{e}"
        );
        assert!(e.contains("multiplier"), "{e}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

        /// Issue 38: a halfspace is the same set at every scale of its
        /// normal. With `a = s (cos th, sin th)` and `b = s beta`, the
        /// referee's `x*` is the same for `s` from 1e-300 to 1e300 (the
        /// unit normal's), inside the set to 1e-9, and on its face (the
        /// unconstrained optimum lies outside). Before, a normal of about
        /// 3e-13 gave the unconstrained equilibrium 3.12 outside the set,
        /// and 1e-200 an infinite violation.
        #[test]
        fn a_halfspace_is_the_same_set_at_every_scale_of_its_normal(
            exp in -300.0f64..300.0,
            th in 0.0f64..std::f64::consts::FRAC_PI_2,
            beta in -1.0f64..1.0,
        ) {
            let s = 10f64.powf(exp);
            let (c, n) = (th.cos(), th.sin());
            let game = |s: f64| {
                let text = format!(
                    "players = 2\ndim = 2\n[[cost]]\nplayer = 0\nJ = \"0.5*((x0_0 - 3)^2 + (x0_1 - 3)^2) + 0.1*(x0_0*x1_0 + x0_1*x1_1)\"\n[[cost]]\nplayer = 1\nJ = \"0.5*((x1_0 - 1)^2 + (x1_1 + 1)^2)\"\n[[local]]\nplayer = 0\na = [\"{:e}\", \"{:e}\"]\nb = \"{:e}\"\n",
                    s * c, s * n, s * beta
                );
                Arc::new(FileGame::parse("g.toml", &text).unwrap())
            };
            let mut unit = crate::solver::NashSolver::new(game(1.0)).unwrap();
            let mut scaled = crate::solver::NashSolver::new(game(s)).unwrap();
            let (mut xu, mut xs) = (vec![0.0; 4], vec![0.0; 4]);
            unit.solve(0.0, &mut xu).unwrap();
            scaled.solve(0.0, &mut xs).unwrap();
            for (u, v) in xu.iter().zip(&xs) {
                proptest::prop_assert!((u - v).abs() <= 1e-9, "{xu:?} {xs:?}");
            }
            // On the face: c x_0 + n x_1 = beta.
            let face = c * xs[0] + n * xs[1] - beta;
            proptest::prop_assert!(face.abs() <= 1e-9, "{face:e} {xs:?}");
        }
    }

    /// Player 0 pulled to `p` and alone in its cost: its part of the VE
    /// is the projection of `p` onto its set.
    fn pulled(p: [f64; 2], sets: &str) -> Arc<FileGame> {
        let text = format!(
            "players = 2\ndim = 2\n[[cost]]\nplayer = 0\nJ = \"0.5*((x0_0 - {:e})^2 + (x0_1 - {:e})^2)\"\n[[cost]]\nplayer = 1\nJ = \"0.5*((x1_0 - x0_0)^2 + (x1_1 + 1)^2)\"\n{sets}",
            p[0], p[1]
        );
        Arc::new(FileGame::parse("g.toml", &text).unwrap())
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

        /// Issue 38: a disc cut by a halfspace to a lens of any width from
        /// 1e-7 to 1: the referee's `x*_0` is the exact projection of the
        /// player's target (independently, `project::tests::lens_projection`),
        /// inside the lens to 1e-9, and the `violation` of the target is
        /// its distance to the lens.
        #[test]
        fn the_referee_is_exact_on_a_thin_lens(
            exp in -7.0f64..0.0,
            th in 0.0f64..std::f64::consts::TAU,
            phi in 0.0f64..std::f64::consts::TAU,
            rho in 0.0f64..5.0,
        ) {
            let w = 10f64.powf(exp);
            let p = [rho * phi.cos(), rho * phi.sin()];
            let sets = format!(
                "[[local]]\nplayer = 0\ncentre = [0, 0]\nradius = 1\n[[local]]\nplayer = 0\na = [{:e}, {:e}]\nb = {:e}\n",
                -th.cos(), -th.sin(), -(1.0 - w)
            );
            let game = pulled(p, &sets);
            let mut solver = crate::solver::NashSolver::new(game.clone()).unwrap();
            let mut x = vec![0.0; 4];
            solver.solve(0.0, &mut x).unwrap();
            let want = crate::constraints::project::tests::lens_projection(p, th, w);
            let gap = (x[0] - want[0]).hypot(x[1] - want[1]);
            proptest::prop_assert!(gap <= 1e-8, "w = {w:e}: {x:?} against {want:?} ({gap:e})");
            let cons = game.constraints().unwrap();
            let mut stack = Vec::new();
            proptest::prop_assert!(cons.violation(0.0, &x, &mut stack) <= 1e-9);
            let target = [p[0], p[1], x[2], x[3]];
            let dist = (p[0] - want[0]).hypot(p[1] - want[1]);
            let v = cons.violation(0.0, &target, &mut stack);
            proptest::prop_assert!((v - dist).abs() <= 1e-8, "violation {v:e}, distance {dist:e}");
        }
    }

    /// Issue 38: 3,000 halfspaces for one player (a regular polygon): the
    /// referee solves an instant with a system condensed to the nearly
    /// active constraints (a dense LU of 3,000 unknowns per Newton
    /// iteration did not finish a tick), and its `x*_0` is on the polygon.
    #[test]
    fn the_referee_takes_thousands_of_halfspaces() {
        let m = 3000;
        let mut sets = String::new();
        for j in 0..m {
            let a = std::f64::consts::TAU * j as f64 / m as f64;
            sets.push_str(&format!(
                "[[local]]\nplayer = 0\na = [{:e}, {:e}]\nb = 1\n",
                a.cos(),
                a.sin()
            ));
        }
        let game = pulled([3.0, 2.0], &sets);
        let mut solver = crate::solver::NashSolver::new(game.clone()).unwrap();
        let mut x = vec![0.0; 4];
        for k in 0..5 {
            solver.solve(k as f64, &mut x).unwrap();
        }
        // Within the polygon's gap to its inscribed circle's (1 - cos(pi / m)).
        let r = x[0].hypot(x[1]);
        assert!((r - 1.0).abs() < 1e-6, "{x:?}");
        let cons = game.constraints().unwrap();
        assert!(cons.violation(4.0, &x, &mut Vec::new()) <= 1e-9);
    }

    /// Issue 38: a disc and a halfspace that meet in a single point at t =
    /// 50 only (the file's 64 check instants miss it; a run's own instants
    /// are refused by `Constraints::check_ticks`). Solved directly, the
    /// referee either finds the point or fails naming the constraint, and
    /// the next, feasible instant is solved (inside to 1e-9) whatever the
    /// degenerate one left.
    #[test]
    fn a_single_point_instant_does_not_sink_the_next() {
        let sets = "[[local]]\nplayer = 0\ncentre = [0, 0]\nradius = 1\n[[local]]\nplayer = 0\na = [-1, 0]\nb = \"-(1 - 0.01*abs(t - 50))\"\n";
        let game = pulled([3.0, 2.0], sets);
        let cons = game.constraints().unwrap();
        let mut solver = crate::solver::NashSolver::new(game.clone()).unwrap();
        let mut x = vec![0.0; 4];
        let mut stack = Vec::new();
        for t in [49.8, 49.9, 50.0, 50.1, 50.2] {
            match solver.solve(t, &mut x) {
                Ok(_) => assert!(cons.violation(t, &x, &mut stack) <= 1e-9, "t = {t}: {x:?}"),
                Err(e) => {
                    assert_eq!(t, 50.0, "{e}");
                    assert!(e.to_string().contains("player 0's"), "{e}");
                }
            }
        }
        let e = cons.check_ticks(1000, 0.1).unwrap_err();
        assert_eq!(e.0, 500, "{e:?}");
        assert!(e.1.starts_with("player 0: [[local]] 0, 1: the sets' intersection is empty at t = 50, or a single point"), "{e:?}");
    }
}
