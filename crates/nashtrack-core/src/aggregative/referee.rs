//! The exact equilibrium of an aggregative game in time linear in `N`.
//!
//! At an equilibrium every player's strategy solves its own box-constrained
//! problem given the true aggregate `s` and the common multipliers
//! `lambda` of the shared constraints:
//!
//! ```text
//!   0 in F_i(x_i, s) + A_i^T lambda + N_{X_i}(x_i)          (each i)
//!   s = (1/N) sum_i x_i
//!   0 <= lambda  perp  b - sum_i A_i x_i >= 0
//! ```
//!
//! So the referee solves a root problem in `(s, lambda)`, `d + m`
//! unknowns, whatever `N`: for given `(s, lambda)` each player's `x_i(s,
//! lambda)` is a `d`-dimensional box problem (projected Newton on its free
//! coordinates), and the outer residual
//! `[mean_i x_i - s; min(lambda, b - sum_i A_i x_i)]` is driven to zero by
//! semismooth Newton, its Jacobian assembled from the players' implicit
//! derivatives `dx_i/ds = -(dF_i/dx)_FF^{-1} (dF_i/ds)_F`, and likewise
//! for `lambda`, with a backtracking line search on the residual. Each
//! outer iteration costs O(N d^3); warm-started from the previous instant
//! it takes a few.

// Index loops mirror the equations (rows, columns, constraints).
#![allow(clippy::needless_range_loop)]

use std::sync::Arc;

use nalgebra::{DMatrix, DVector};

use super::{Model, Scratch};
use crate::solver::{SolveStatus, SolverError};

/// Per-player work space of the inner solves.
#[derive(Debug)]
struct Inner {
    f: Vec<f64>,
    fx: Vec<f64>,
    fs: Vec<f64>,
    g: Vec<f64>,
    free: Vec<bool>,
    a: Vec<f64>,
}

/// The aggregated outcome of every player's inner solve at one `(s, lambda)`.
#[derive(Debug, Clone)]
struct Sweep {
    /// `mean_i x_i` (`d`).
    mean: Vec<f64>,
    /// `sum_i A_i x_i` (`m`).
    load: Vec<f64>,
    /// `mean_i dx_i/ds` (`d x d`, row-major) and `mean_i dx_i/dlambda` (`d x m`).
    ds: Vec<f64>,
    dl: Vec<f64>,
    /// `sum_i A_i dx_i/ds` (`m x d`) and `sum_i A_i dx_i/dlambda` (`m x m`).
    cs: Vec<f64>,
    cl: Vec<f64>,
}

/// The referee of an aggregative game, warm-started across instants.
#[derive(Debug)]
pub struct Referee {
    model: Arc<Model>,
    /// The strategies (`N d`), the aggregate (`d`) and the multipliers (`m`).
    x: Vec<f64>,
    s: Vec<f64>,
    lambda: Vec<f64>,
    /// Every player's box at the current instant (`N d` each).
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Every player's rows of the shared constraints (`N m d`).
    rows: Vec<f64>,
    b: Vec<f64>,
    w: Scratch,
    inner: Inner,
    /// Absolute tolerance on the outer residual, relative to the scale.
    pub tolerance: f64,
    /// Outer iteration cap.
    pub max_iterations: usize,
}

impl Referee {
    /// A referee for `model`, starting from the `[init]` box's centre.
    pub fn new(model: Arc<Model>) -> Referee {
        let (n, d, m) = (model.shape.players, model.shape.dim, model.shared.len());
        let centre = 0.5 * (model.init.0 + model.init.1);
        Referee {
            x: vec![centre; n * d],
            s: vec![centre; d],
            lambda: vec![0.0; m],
            lo: vec![0.0; n * d],
            hi: vec![0.0; n * d],
            rows: vec![0.0; n * m * d],
            b: vec![0.0; m],
            w: model.scratch(),
            inner: Inner {
                f: vec![0.0; d],
                fx: vec![0.0; d * d],
                fs: vec![0.0; d * d],
                g: vec![0.0; d],
                free: vec![true; d],
                a: vec![0.0; m * d],
            },
            model,
            tolerance: 1e-11,
            max_iterations: 100,
        }
    }

    /// The multipliers of the shared constraints at the last solve.
    pub fn multipliers(&self) -> &[f64] {
        &self.lambda
    }

    /// Writes the equilibrium at `t` into `out` (`N d`).
    pub fn solve(&mut self, t: f64, out: &mut [f64]) -> Result<SolveStatus, SolverError> {
        let (n, d, m) = (
            self.model.shape.players,
            self.model.shape.dim,
            self.model.shared.len(),
        );
        // The instant's boxes, rows and right-hand sides, once.
        for i in 0..n {
            let (lo, hi) = (
                &mut self.lo[i * d..(i + 1) * d],
                &mut self.hi[i * d..(i + 1) * d],
            );
            self.model.bounds(i, t, lo, hi, &mut self.w);
            for r in 0..d {
                if lo[r].is_nan() || hi[r].is_nan() || lo[r] > hi[r] {
                    return Err(SolverError::Aggregative(format!(
                        "player {i}'s box is empty at t = {t}: [[local]] {}: low[{r}] = {}, high[{r}] = {}",
                        self.model.box_of[i], lo[r], hi[r]
                    )));
                }
            }
            if m > 0 {
                self.model.rows(
                    i,
                    t,
                    &mut self.rows[i * m * d..(i + 1) * m * d],
                    &mut self.w,
                );
            }
        }
        self.model.b(t, &mut self.b, &mut self.w);
        if let Some(k) = self.b.iter().position(|v| !v.is_finite()) {
            return Err(SolverError::Aggregative(format!(
                "[[shared]] {k}: b = {} at t = {t}",
                self.b[k]
            )));
        }
        let per_player = 1.0 / n as f64;
        let scale = 1.0
            + self
                .s
                .iter()
                .copied()
                .chain(self.b.iter().map(|b| b * per_player))
                .fold(0.0f64, |a, v| a.max(v.abs()));
        let tol = self.tolerance * scale;
        let unknowns = d + m;
        let mut sweep = self.sweep(t, true)?;
        let mut r = self.residual(&sweep);
        let mut norm = norm(&r);
        let mut iterations = 0;
        while norm > tol {
            if iterations == self.max_iterations || !norm.is_finite() {
                let names: Vec<String> = (0..d)
                    .map(|c| format!("s_{c}"))
                    .chain((0..m).map(|k| format!("[[shared]] {k}")))
                    .collect();
                let (at, _) = r.iter().enumerate().fold((0, -1.0), |b, (e, v)| {
                    if v.abs() > b.1 {
                        (e, v.abs())
                    } else {
                        b
                    }
                });
                return Err(SolverError::NotConverged {
                    t,
                    worst: format!(
                        "; the largest residual is the aggregate's root in {} ({:e})",
                        names[at], r[at]
                    ),
                    residual: norm,
                    iterations,
                    tolerance: tol,
                });
            }
            iterations += 1;
            // The outer Jacobian.
            let mut jac = DMatrix::zeros(unknowns, unknowns);
            for a in 0..d {
                for c in 0..d {
                    jac[(a, c)] = sweep.ds[a * d + c] - if a == c { 1.0 } else { 0.0 };
                }
                for c in 0..m {
                    jac[(a, d + c)] = sweep.dl[a * m + c];
                }
            }
            // The constraints' rows are per player (divided by N), as
            // the residual's.
            let inv = 1.0 / n as f64;
            for k in 0..m {
                let slack = (self.b[k] - sweep.load[k]) * inv;
                if self.lambda[k] < slack {
                    jac[(d + k, d + k)] = 1.0;
                } else {
                    for c in 0..d {
                        jac[(d + k, c)] = -sweep.cs[k * d + c] * inv;
                    }
                    for c in 0..m {
                        jac[(d + k, d + c)] = -sweep.cl[k * m + c] * inv;
                    }
                }
            }
            let rhs = DVector::from_column_slice(&r);
            let step = jac
                .lu()
                .solve(&rhs)
                .filter(|v| v.iter().all(|x| x.is_finite()));
            let Some(step) = step else {
                return Err(SolverError::Aggregative(format!(
                    "the aggregate's Newton system is singular at t = {t} (is every player's own derivative dF_i/dx invertible?)"
                )));
            };
            // Backtracking on the residual.
            let (s0, l0) = (self.s.clone(), self.lambda.clone());
            let x0 = self.x.clone();
            let mut theta = 1.0;
            loop {
                for c in 0..d {
                    self.s[c] = s0[c] - theta * step[c];
                }
                for k in 0..m {
                    self.lambda[k] = (l0[k] - theta * step[d + k]).max(0.0);
                }
                self.x.copy_from_slice(&x0);
                let trial = self.sweep(t, true)?;
                let tr = self.residual(&trial);
                let tn = self::norm(&tr);
                if tn < norm || theta < 1e-8 {
                    sweep = trial;
                    r = tr;
                    norm = tn;
                    break;
                }
                theta *= 0.5;
            }
        }
        out.copy_from_slice(&self.x);
        Ok(SolveStatus {
            iterations,
            residual: norm,
        })
    }

    /// `[mean_i x_i - s; min(lambda, (b - load) / N)]`: the constraints
    /// per player, so that the residual's scale does not grow with `N`.
    fn residual(&self, sweep: &Sweep) -> Vec<f64> {
        let (d, m) = (self.model.shape.dim, self.model.shared.len());
        let inv = 1.0 / self.model.shape.players as f64;
        let mut r = Vec::with_capacity(d + m);
        for c in 0..d {
            r.push(sweep.mean[c] - self.s[c]);
        }
        for k in 0..m {
            r.push(self.lambda[k].min((self.b[k] - sweep.load[k]) * inv));
        }
        r
    }

    /// Every player's inner solve at the current `(s, lambda)`, from its
    /// current strategy, and the sums the outer step needs.
    fn sweep(&mut self, t: f64, derivatives: bool) -> Result<Sweep, SolverError> {
        let (n, d, m) = (
            self.model.shape.players,
            self.model.shape.dim,
            self.model.shared.len(),
        );
        let mut out = Sweep {
            mean: vec![0.0; d],
            load: vec![0.0; m],
            ds: vec![0.0; d * d],
            dl: vec![0.0; d * m],
            cs: vec![0.0; m * d],
            cl: vec![0.0; m * m],
        };
        let mut dxs = vec![0.0; d * d];
        let mut dxl = vec![0.0; d * m];
        for i in 0..n {
            let a = &self.rows[i * m * d..(i + 1) * m * d];
            self.inner.a.copy_from_slice(a);
            let xi = &mut self.x[i * d..(i + 1) * d];
            solve_player(
                &self.model,
                i,
                t,
                xi,
                &self.s,
                &self.lambda,
                (&self.lo[i * d..(i + 1) * d], &self.hi[i * d..(i + 1) * d]),
                &mut self.inner,
                &mut self.w,
            )?;
            if derivatives {
                implicit(&self.inner, d, m, &mut dxs, &mut dxl);
                for e in 0..d * d {
                    out.ds[e] += dxs[e];
                }
                for e in 0..d * m {
                    out.dl[e] += dxl[e];
                }
                for k in 0..m {
                    let row = &self.inner.a[k * d..(k + 1) * d];
                    for c in 0..d {
                        out.cs[k * d + c] += (0..d).map(|r| row[r] * dxs[r * d + c]).sum::<f64>();
                    }
                    for c in 0..m {
                        out.cl[k * m + c] += (0..d).map(|r| row[r] * dxl[r * m + c]).sum::<f64>();
                    }
                }
            }
            for c in 0..d {
                out.mean[c] += xi[c];
            }
            for k in 0..m {
                let row = &self.inner.a[k * d..(k + 1) * d];
                out.load[k] += row.iter().zip(xi.iter()).map(|(p, q)| p * q).sum::<f64>();
            }
        }
        let inv = 1.0 / n as f64;
        out.mean.iter_mut().for_each(|v| *v *= inv);
        out.ds.iter_mut().for_each(|v| *v *= inv);
        out.dl.iter_mut().for_each(|v| *v *= inv);
        Ok(out)
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|a| a * a).sum::<f64>().sqrt()
}

/// Player `i`'s strategy at the aggregate `s` and multipliers `lambda`:
/// `0 in F_i(x, s) + A_i^T lambda + N_box(x)`, by projected Newton on the
/// free coordinates from `x`. Leaves `inner` holding the derivatives and
/// the free set at the solution.
#[allow(clippy::too_many_arguments)]
fn solve_player(
    model: &Model,
    i: usize,
    t: f64,
    x: &mut [f64],
    s: &[f64],
    lambda: &[f64],
    (lo, hi): (&[f64], &[f64]),
    inner: &mut Inner,
    w: &mut Scratch,
) -> Result<(), SolverError> {
    let d = x.len();
    let m = lambda.len();
    for r in 0..d {
        x[r] = x[r].max(lo[r]).min(hi[r]);
    }
    if d == 1 {
        return solve_scalar(model, i, t, x, s, lambda, (lo[0], hi[0]), inner, w);
    }
    for _ in 0..60 {
        model.derivatives(i, t, x, s, &mut inner.f, &mut inner.fx, &mut inner.fs, w);
        let mut phi: f64 = 0.0;
        let mut scale: f64 = 1.0;
        for r in 0..d {
            let price: f64 = (0..m).map(|k| inner.a[k * d + r] * lambda[k]).sum();
            inner.g[r] = inner.f[r] + price;
            let moved = (x[r] - inner.g[r]).max(lo[r]).min(hi[r]);
            phi = phi.max((x[r] - moved).abs());
            scale = scale.max(x[r].abs());
            inner.free[r] =
                !((x[r] <= lo[r] && inner.g[r] > 0.0) || (x[r] >= hi[r] && inner.g[r] < 0.0));
        }
        if !phi.is_finite() {
            return Err(SolverError::Aggregative(format!(
                "player {i}'s pseudo-gradient is not finite at t = {t}, x = {x:?}, s = {s:?}"
            )));
        }
        if phi <= 1e-13 * scale {
            return Ok(());
        }
        // Newton on the free coordinates.
        let free: Vec<usize> = (0..d).filter(|&r| inner.free[r]).collect();
        if free.is_empty() {
            return Ok(());
        }
        let k = free.len();
        let jac = DMatrix::from_fn(k, k, |a, b| inner.fx[free[a] * d + free[b]]);
        let rhs = DVector::from_fn(k, |a, _| inner.g[free[a]]);
        let Some(step) = jac.lu().solve(&rhs) else {
            return Err(SolverError::Aggregative(format!(
                "player {i}'s own derivative dF/dx is singular at t = {t}, x = {x:?}: the game is not strongly monotone there"
            )));
        };
        for (a, &r) in free.iter().enumerate() {
            x[r] = (x[r] - step[a]).max(lo[r]).min(hi[r]);
        }
    }
    Err(SolverError::Aggregative(format!(
        "player {i}'s own problem did not converge at t = {t} (x = {x:?}, s = {s:?}): is J_i convex in its own strategy?"
    )))
}

/// [`solve_player`] for `d = 1`, the same steps without the matrices.
#[allow(clippy::too_many_arguments)]
fn solve_scalar(
    model: &Model,
    i: usize,
    t: f64,
    x: &mut [f64],
    s: &[f64],
    lambda: &[f64],
    (lo, hi): (f64, f64),
    inner: &mut Inner,
    w: &mut Scratch,
) -> Result<(), SolverError> {
    let m = lambda.len();
    for _ in 0..60 {
        model.derivatives(i, t, x, s, &mut inner.f, &mut inner.fx, &mut inner.fs, w);
        let price: f64 = (0..m).map(|k| inner.a[k] * lambda[k]).sum();
        let g = inner.f[0] + price;
        inner.g[0] = g;
        let v = x[0];
        let phi = (v - (v - g).max(lo).min(hi)).abs();
        if !phi.is_finite() {
            return Err(SolverError::Aggregative(format!(
                "player {i}'s pseudo-gradient is not finite at t = {t}, x = {v}, s = {}",
                s[0]
            )));
        }
        inner.free[0] = !((v <= lo && g > 0.0) || (v >= hi && g < 0.0));
        if phi <= 1e-13 * v.abs().max(1.0) || !inner.free[0] {
            return Ok(());
        }
        let slope = inner.fx[0];
        if !(slope != 0.0 && slope.is_finite()) {
            return Err(SolverError::Aggregative(format!(
                "player {i}'s own derivative dF/dx is {slope} at t = {t}, x = {v}: the game is not strongly monotone there"
            )));
        }
        x[0] = (v - g / slope).max(lo).min(hi);
    }
    Err(SolverError::Aggregative(format!(
        "player {i}'s own problem did not converge at t = {t} (x = {}, s = {}): is J_i convex in its own strategy?",
        x[0], s[0]
    )))
}

/// `dx_i/ds` (`d x d`) and `dx_i/dlambda` (`d x m`) at the solution in
/// `inner`: `-(dF/dx)_FF^{-1}` times the free rows of `dF/ds` and `A^T`;
/// zero on the active coordinates.
fn implicit(inner: &Inner, d: usize, m: usize, dxs: &mut [f64], dxl: &mut [f64]) {
    dxs.fill(0.0);
    dxl.fill(0.0);
    let free: Vec<usize> = (0..d).filter(|&r| inner.free[r]).collect();
    if free.is_empty() {
        return;
    }
    let k = free.len();
    if k == 1 && d == 1 {
        let inv = 1.0 / inner.fx[0];
        dxs[0] = -inner.fs[0] * inv;
        for c in 0..m {
            dxl[c] = -inner.a[c] * inv;
        }
        return;
    }
    let jac = DMatrix::from_fn(k, k, |a, b| inner.fx[free[a] * d + free[b]]);
    let Some(lu) = Some(jac.lu()) else { return };
    for c in 0..d {
        let rhs = DVector::from_fn(k, |a, _| inner.fs[free[a] * d + c]);
        if let Some(v) = lu.solve(&rhs) {
            for (a, &r) in free.iter().enumerate() {
                dxs[r * d + c] = -v[a];
            }
        }
    }
    for c in 0..m {
        let rhs = DVector::from_fn(k, |a, _| inner.a[c * d + free[a]]);
        if let Some(v) = lu.solve(&rhs) {
            for (a, &r) in free.iter().enumerate() {
                dxl[r * m + c] = -v[a];
            }
        }
    }
}
