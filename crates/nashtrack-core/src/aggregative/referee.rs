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
//! `[mean_i x_i - s; min(lambda, b - sum_i A_i x_i)]` (or, where that
//! system is singular or stalls, its Fischer-Burmeister form) is driven
//! to zero by
//! semismooth Newton, its Jacobian assembled from the players' implicit
//! derivatives `dx_i/ds = -(dF_i/dx)_FF^{-1} (dF_i/ds)_F`, and likewise
//! for `lambda`, with a backtracking line search on the residual. Each
//! outer iteration costs O(N d^3); warm-started from the previous instant
//! it takes a few.

// Index loops mirror the equations (rows, columns, constraints).
#![allow(clippy::needless_range_loop)]

use std::sync::Arc;

use nalgebra::{DMatrix, DVector};

use super::budget;
use super::lanes::{chunks, Boxes, Lanes};
use flat::Flat;
use own::{implicit, newton, scalar_error, scalar_newton, Inner, Scalar};

mod flat;
mod own;
use super::{Model, Scratch};
use crate::formula::LANES;
use crate::solve::{SolveStatus, SolverError};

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

/// One instant's `(t, s, lambda)`.
type Solution = (f64, Vec<f64>, Vec<f64>);

/// The referee of an aggregative game, warm-started across instants.
#[derive(Debug)]
pub struct Referee {
    model: Arc<Model>,
    /// The strategies (`N d`), the aggregate (`d`) and the multipliers (`m`).
    x: Vec<f64>,
    s: Vec<f64>,
    lambda: Vec<f64>,
    /// Every player's box at the current instant (`N d` each), shared
    /// with the process's block of players.
    boxes: Arc<Boxes>,
    /// Every player's rows of the shared constraints (`N m d`) and their
    /// right-hand sides as the file gives them (what the violation
    /// measures), and in the solve's own scale: constraint `k` divided by
    /// `2^scale[k]` ([`super::budget`]), exactly, and with it the
    /// multipliers multiplied.
    given_rows: Vec<f64>,
    given_b: Vec<f64>,
    rows: Vec<f64>,
    b: Vec<f64>,
    scale: Vec<i32>,
    /// The multipliers in the file's scale (`lambda 2^-scale`).
    given_lambda: Vec<f64>,
    w: Scratch,
    lanes: Lanes,
    chunk: Chunk,
    /// The instant of the last solve (its boxes and rows are at hand).
    solved_at: Option<u64>,
    /// The last two solutions `(t, s, lambda)`, the newest first.
    past: [Option<Solution>; 2],
    /// The instant's line of `F` (linear templates) and the buffers of
    /// the last one.
    line: Option<Line>,
    spare: Option<Line>,
    inner: Inner,
    /// The instant's closed-form strategies (`d = 1`, `F` affine).
    flat: Flat,
    /// Whether the instant's solve has gone on to the Fischer-Burmeister
    /// form of the complementarity.
    smooth: bool,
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
            boxes: Arc::default(),
            flat: Flat::default(),
            smooth: false,
            given_rows: vec![0.0; n * m * d],
            given_b: vec![0.0; m],
            rows: vec![0.0; n * m * d],
            b: vec![0.0; m],
            scale: vec![0; m],
            given_lambda: vec![0.0; m],
            w: model.scratch(),
            lanes: Lanes::new(&model),
            chunk: Chunk::new(d),
            solved_at: None,
            past: [None, None],
            line: None,
            spare: None,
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

    /// The largest violation of the strategies `x` (`N d`) at `t`, as
    /// [`Model::violation`] measures it, from the boxes and rows of the
    /// last solve when it was at `t` (`None` otherwise).
    pub fn violation(&self, t: f64, x: &[f64]) -> Option<Option<f64>> {
        if self.solved_at != Some(t.to_bits()) {
            return None;
        }
        Some(self.model.violation_with(
            x,
            &self.boxes.lo,
            &self.boxes.hi,
            &self.given_rows,
            &self.given_b,
        ))
    }

    /// The multipliers of the shared constraints at the last solve, for
    /// the constraints as the file writes them.
    pub fn multipliers(&self) -> &[f64] {
        &self.given_lambda
    }

    /// Writes the equilibrium at `t` into `out` (`N d`).
    pub fn solve(&mut self, t: f64, out: &mut [f64]) -> Result<SolveStatus, SolverError> {
        let (n, d, m) = (
            self.model.shape.players,
            self.model.shape.dim,
            self.model.shared.len(),
        );
        // The instant's boxes, rows and right-hand sides, once.
        self.model.boxes_at(t, &mut self.lanes, &mut self.boxes);
        if let Some(e) = self.boxes.empty {
            let why = super::lanes::describe_box_fault(&self.model, &self.boxes, e, t);
            return Err(SolverError::Aggregative(why));
        }
        self.shared_at(t)?;
        let per_player = 1.0 / n as f64;
        if self.past[0].is_none() {
            self.first_guess_in_the_boxes(per_player);
        }
        let scale = 1.0
            + self
                .s
                .iter()
                .copied()
                .chain(self.b.iter().map(|b| b * per_player))
                .fold(0.0f64, |a, v| a.max(v.abs()));
        let tol = self.tolerance * scale;
        self.warm_start(t);
        self.line = None;
        self.flat.active = false;
        if d == 1 && self.model.templates.iter().all(|tp| tp.linear) {
            self.flat.active = self.flat_at(t);
            if !self.flat.active {
                self.line = Some(self.line_at(t));
            }
        }
        let mut sweep = self.outer_sweep(t)?;
        self.smooth = false;
        let mut r = self.residual(&sweep);
        let mut norm = norm(&r);
        let mut iterations = 0;
        while norm > tol {
            // Semismooth Newton on `min(lambda, slack)`, exact in one step
            // once the active set is right; where it cannot go on (a
            // singular system, a step that does not descend, many
            // iterations) it goes on from there on the Fischer-Burmeister
            // form, whose system stays regular.
            if m > 0 && !self.smooth && iterations == SMOOTH_AFTER {
                self.smooth = true;
                r = self.residual(&sweep);
                norm = self::norm(&r);
                continue;
            }
            if iterations == self.max_iterations || !norm.is_finite() {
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
                        self.unknown(at),
                        r[at]
                    ),
                    residual: norm,
                    iterations,
                    tolerance: tol,
                });
            }
            iterations += 1;
            let jac = self.jacobian(&sweep);
            let rhs = DVector::from_column_slice(&r);
            let step = jac
                .lu()
                .solve(&rhs)
                .filter(|v| v.iter().all(|x| x.is_finite()));
            let Some(step) = step else {
                if m > 0 && !self.smooth {
                    self.smooth = true;
                    r = self.residual(&sweep);
                    norm = self::norm(&r);
                    continue;
                }
                return Err(SolverError::Aggregative(format!(
                    "the aggregate's Newton system is singular at t = {t}, in {} (is every player's own derivative dF_i/dx invertible?)",
                    self.unknown(singular_direction(self.jacobian(&sweep)))
                )));
            };
            // Backtracking on the residual. Each trial's inner solves start
            // from the last trial's strategies: a warm start only, each
            // player's solution being unique.
            let (s0, l0) = (self.s.clone(), self.lambda.clone());
            let mut theta = 1.0;
            loop {
                for c in 0..d {
                    self.s[c] = s0[c] - theta * step[c];
                }
                for k in 0..m {
                    self.lambda[k] = (l0[k] - theta * step[d + k]).max(0.0);
                }
                let trial = self.outer_sweep(t)?;
                let tr = self.residual(&trial);
                let tn = self::norm(&tr);
                if tn < norm || theta < 1e-8 {
                    let stalled = tn >= norm;
                    sweep = trial;
                    r = tr;
                    norm = tn;
                    if stalled && m > 0 && !self.smooth {
                        self.smooth = true;
                        r = self.residual(&sweep);
                        norm = self::norm(&r);
                    }
                    break;
                }
                theta *= 0.5;
            }
        }
        match self.flat.active {
            // Straight into `out`: the strategies are a warm start only for
            // an instant that goes the general way, and they stay as they
            // were.
            true => self.flat_strategies(out),
            false => out.copy_from_slice(&self.x),
        }
        self.solved_at = Some(t.to_bits());
        self.spare = self.line.take();
        self.past.rotate_right(1);
        self.past[0] = Some((t, self.s.clone(), self.lambda.clone()));
        for k in 0..m {
            self.given_lambda[k] = budget::times_pow2(self.lambda[k], -self.scale[k]);
        }
        Ok(SolveStatus {
            iterations,
            residual: norm,
        })
    }

    /// `[mean_i x_i - s; min(lambda, (b - load) / N)]` (or `phi` for `min`
    /// once [`Referee::smooth`]): the constraints
    /// per player, so that the residual's scale does not grow with `N`.
    fn residual(&self, sweep: &Sweep) -> Vec<f64> {
        let (d, m) = (self.model.shape.dim, self.model.shared.len());
        let inv = 1.0 / self.model.shape.players as f64;
        let mut r = Vec::with_capacity(d + m);
        for c in 0..d {
            r.push(sweep.mean[c] - self.s[c]);
        }
        for k in 0..m {
            let slack = (self.b[k] - sweep.load[k]) * inv;
            r.push(match self.smooth {
                true => fischer_burmeister(self.lambda[k], slack),
                false => self.lambda[k].min(slack),
            });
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
        let model = self.model.clone();
        for (first, cn, e) in chunks(&model.cost_of, 0..n) {
            self.solve_chunk(t, first, cn, e)?;
            if d == 1 {
                // The same sums without the matrices.
                let c = &self.chunk;
                for l in 0..cn {
                    let i = first + l;
                    let xi = self.x[i];
                    let a = &self.rows[i * m..(i + 1) * m];
                    if derivatives && c.free[l] {
                        let inv = 1.0 / c.fx[l];
                        let dxs = -c.fs[l] * inv;
                        out.ds[0] += dxs;
                        for k in 0..m {
                            let dxl = -a[k] * inv;
                            out.dl[k] += dxl;
                            out.cs[k] += a[k] * dxs;
                            for q in 0..m {
                                out.cl[k * m + q] += a[k] * (-a[q] * inv);
                            }
                        }
                    }
                    out.mean[0] += xi;
                    for k in 0..m {
                        out.load[k] += a[k] * xi;
                    }
                }
                continue;
            }
            for l in 0..cn {
                let i = first + l;
                self.inner
                    .a
                    .copy_from_slice(&self.rows[i * m * d..(i + 1) * m * d]);
                if derivatives {
                    let c = &self.chunk;
                    self.inner
                        .fx
                        .copy_from_slice(&c.fx[l * d * d..(l + 1) * d * d]);
                    self.inner
                        .fs
                        .copy_from_slice(&c.fs[l * d * d..(l + 1) * d * d]);
                    self.inner.free.copy_from_slice(&c.free[l * d..(l + 1) * d]);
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
                            out.cs[k * d + c] +=
                                (0..d).map(|r| row[r] * dxs[r * d + c]).sum::<f64>();
                        }
                        for c in 0..m {
                            out.cl[k * m + c] +=
                                (0..d).map(|r| row[r] * dxl[r * m + c]).sum::<f64>();
                        }
                    }
                }
                let xi = &self.x[i * d..(i + 1) * d];
                for c in 0..d {
                    out.mean[c] += xi[c];
                }
                for k in 0..m {
                    let row = &self.inner.a[k * d..(k + 1) * d];
                    out.load[k] += row.iter().zip(xi.iter()).map(|(p, q)| p * q).sum::<f64>();
                }
            }
        }
        let inv = 1.0 / n as f64;
        out.mean.iter_mut().for_each(|v| *v *= inv);
        out.ds.iter_mut().for_each(|v| *v *= inv);
        out.dl.iter_mut().for_each(|v| *v *= inv);
        Ok(out)
    }
}

impl Referee {
    /// The instant's rows and right-hand sides of the shared constraints,
    /// as the file gives them (`given_rows`, `given_b`) and in the solve's
    /// own scale (`rows`, `b`), or the first that is degenerate, by entry.
    fn shared_at(&mut self, t: f64) -> Result<(), SolverError> {
        if !self.model.shared.is_empty() {
            self.model
                .all_rows(t, &mut self.lanes, &mut self.given_rows);
        }
        self.model.b(t, &mut self.given_b, &mut self.w);
        if let Some(k) = self.given_b.iter().position(|v| !v.is_finite()) {
            return Err(SolverError::Aggregative(format!(
                "[[shared]] {k}: b = {} at t = {t}",
                self.given_b[k]
            )));
        }
        budget::own_scale(
            (&self.given_rows, &self.given_b),
            (&mut self.rows, &mut self.b),
            &mut self.scale,
            self.model.shape.dim,
        )
        .map_err(|e| SolverError::Aggregative(format!("{e} at t = {t}")))
    }

    /// The name of the outer root's unknown `e`: the aggregate's `s_c`
    /// (`e < d`), else the multiplier of `[[shared]] e - d`.
    fn unknown(&self, e: usize) -> String {
        let d = self.model.shape.dim;
        match e < d {
            true => format!("s_{e}"),
            false => format!("[[shared]] {}", e - d),
        }
    }

    /// Before any solution: the aggregate's first guess is the `[init]`
    /// box's centre as every player would clamp it into its own box at
    /// this instant, averaged. The centre itself can lie far outside
    /// every box (an `[init]` up to 1e286 is valid: it is where the
    /// players' estimates start), and the root started there overflowed
    /// (`|F(x)| = inf`) with a tolerance scaled by it. Where the centre
    /// lies in every box, as in the examples, the guess is the centre.
    fn first_guess_in_the_boxes(&mut self, per_player: f64) {
        let (n, d) = (self.model.shape.players, self.model.shape.dim);
        for c in 0..d {
            let centre = self.s[c];
            let mut inside = true;
            let mut mean = 0.0;
            for i in 0..n {
                let (lo, hi) = (self.boxes.lo[i * d + c], self.boxes.hi[i * d + c]);
                let v = centre.clamp(lo, hi);
                inside &= v == centre;
                mean += v * per_player;
            }
            if !inside {
                self.s[c] = mean;
            }
        }
    }

    /// The first guess at `t`: the line through the last two solutions (a
    /// warm start only: the root does not depend on it).
    fn warm_start(&mut self, t: f64) {
        let (d, m) = (self.model.shape.dim, self.model.shared.len());
        if let [Some((t1, s1, l1)), Some((t2, s2, l2))] = &self.past {
            if t1 != t2 && t.is_finite() {
                let r = (t - t1) / (t1 - t2);
                for c in 0..d {
                    self.s[c] = s1[c] + r * (s1[c] - s2[c]);
                }
                for k in 0..m {
                    self.lambda[k] = (l1[k] + r * (l1[k] - l2[k])).max(0.0);
                }
            }
        }
    }

    /// The outer Jacobian of the residual at `sweep`.
    fn jacobian(&self, sweep: &Sweep) -> DMatrix<f64> {
        let (n, d, m) = (
            self.model.shape.players,
            self.model.shape.dim,
            self.model.shared.len(),
        );
        let unknowns = d + m;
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
            if !self.smooth {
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
                continue;
            }
            // An element of the generalised Jacobian of phi(lambda, slack)
            // (at the kink, the one of the direction (1, 1)).
            let rho = self.lambda[k].hypot(slack);
            let (pl, ps) = match rho > 0.0 {
                true => (1.0 - self.lambda[k] / rho, 1.0 - slack / rho),
                false => (
                    1.0 - std::f64::consts::FRAC_1_SQRT_2,
                    1.0 - std::f64::consts::FRAC_1_SQRT_2,
                ),
            };
            for c in 0..d {
                jac[(d + k, c)] = -ps * sweep.cs[k * d + c] * inv;
            }
            for c in 0..m {
                jac[(d + k, d + c)] = -ps * sweep.cl[k * m + c] * inv;
            }
            jac[(d + k, d + k)] += pl;
        }
        jac
    }

    /// Every player's `F`, `dF/dx` and `dF/ds` at its current strategy and
    /// the current aggregate (`d = 1`, every template linear).
    fn line_at(&mut self, t: f64) -> Line {
        let n = self.model.shape.players;
        let mut line = self.spare.take().unwrap_or_else(|| Line {
            s0: 0.0,
            x0: vec![0.0; n],
            f0: vec![0.0; n],
            fx: vec![0.0; n],
            fs: vec![0.0; n],
        });
        for e in 0..n {
            self.x[e] = self.x[e].max(self.boxes.lo[e]).min(self.boxes.hi[e]);
        }
        line.s0 = self.s[0];
        line.x0.copy_from_slice(&self.x);
        let model = self.model.clone();
        for (first, cn, e) in chunks(&model.cost_of, 0..n) {
            let tp = &model.templates[e as usize];
            self.lanes.load_common(first, cn, &self.x, &self.s);
            for (out, p) in [
                (&mut line.f0, &tp.f[0]),
                (&mut line.fx, &tp.fx[0]),
                (&mut line.fs, &tp.fs[0]),
            ] {
                let v = self.lanes.eval(p, t, first, cn);
                out[first..first + cn].copy_from_slice(v);
            }
        }
        line
    }

    /// Players `first..first + n` (of template `e`) at the current `(s,
    /// lambda)`: projected Newton on each from its current strategy, every
    /// iteration's programs evaluated over the chunk at once; leaves each
    /// player's derivatives and free set at its solution in the chunk's
    /// buffers.
    fn solve_chunk(&mut self, t: f64, first: usize, n: usize, e: u32) -> Result<(), SolverError> {
        let (d, m) = (self.model.shape.dim, self.model.shared.len());
        let tp = &self.model.templates[e as usize];
        let c = &mut self.chunk;
        for e in first * d..(first + n) * d {
            self.x[e] = self.x[e].max(self.boxes.lo[e]).min(self.boxes.hi[e]);
        }
        c.done[..n].fill(false);
        let mut left = n;
        for _ in 0..60 {
            match &self.line {
                // F affine in (x, s): its value from the instant's point and
                // slopes, no program run.
                Some(line) if d == 1 => {
                    let ds = self.s[0] - line.s0;
                    for l in 0..n {
                        let i = first + l;
                        c.f[l] =
                            line.f0[i] + line.fx[i] * (self.x[i] - line.x0[i]) + line.fs[i] * ds;
                        c.nfx[l] = line.fx[i];
                        c.nfs[l] = line.fs[i];
                    }
                }
                _ => {
                    self.lanes.load_common(first, n, &self.x, &self.s);
                    for r in 0..d {
                        let v = self.lanes.eval(&tp.f[r], t, first, n);
                        (0..n).for_each(|l| c.f[l * d + r] = v[l]);
                    }
                    for (q, p) in tp.fx.iter().enumerate() {
                        let v = self.lanes.eval(p, t, first, n);
                        (0..n).for_each(|l| c.nfx[l * d * d + q] = v[l]);
                    }
                    for (q, p) in tp.fs.iter().enumerate() {
                        let v = self.lanes.eval(p, t, first, n);
                        (0..n).for_each(|l| c.nfs[l * d * d + q] = v[l]);
                    }
                }
            }
            if d == 1 {
                for l in 0..n {
                    if c.done[l] {
                        continue;
                    }
                    let i = first + l;
                    let a = &self.rows[i * m..(i + 1) * m];
                    let (f, fx) = (c.f[l], c.nfx[l]);
                    let price: f64 = (0..m).map(|k| a[k] * self.lambda[k]).sum();
                    let (g, v) = (f + price, self.x[i]);
                    let (lo, hi) = (self.boxes.lo[i], self.boxes.hi[i]);
                    let mut solved = scalar_newton(&mut self.x[i], g, fx, lo, hi);
                    if solved == Scalar::Moved && tp.affine {
                        // F is affine in x: its value at the step's end
                        // needs no evaluation.
                        let g = g + fx * (self.x[i] - v);
                        solved = scalar_newton(&mut self.x[i], g, fx, lo, hi);
                    }
                    match solved {
                        Scalar::Solved(free) => {
                            c.done[l] = true;
                            left -= 1;
                            c.free[l] = free;
                            c.fx[l] = fx;
                            c.fs[l] = c.nfs[l];
                        }
                        Scalar::Moved => {}
                        what => return Err(scalar_error(what, i, t, v, self.s[0], fx)),
                    }
                }
                if left == 0 {
                    return Ok(());
                }
                continue;
            }
            for l in 0..n {
                if c.done[l] {
                    continue;
                }
                let i = first + l;
                let inner = &mut self.inner;
                inner
                    .a
                    .copy_from_slice(&self.rows[i * m * d..(i + 1) * m * d]);
                inner.f.copy_from_slice(&c.f[l * d..(l + 1) * d]);
                inner.fx.copy_from_slice(&c.nfx[l * d * d..(l + 1) * d * d]);
                inner.fs.copy_from_slice(&c.nfs[l * d * d..(l + 1) * d * d]);
                let bounds = (
                    &self.boxes.lo[i * d..(i + 1) * d],
                    &self.boxes.hi[i * d..(i + 1) * d],
                );
                let x = &mut self.x[i * d..(i + 1) * d];
                if newton(i, t, x, &self.s, &self.lambda, bounds, inner)? {
                    c.done[l] = true;
                    left -= 1;
                    c.fx[l * d * d..(l + 1) * d * d].copy_from_slice(&inner.fx);
                    c.fs[l * d * d..(l + 1) * d * d].copy_from_slice(&inner.fs);
                    c.free[l * d..(l + 1) * d].copy_from_slice(&inner.free);
                }
            }
            if left == 0 {
                return Ok(());
            }
        }
        let l = c.done.iter().position(|&done| !done).unwrap_or(0);
        let i = first + l;
        let x = &self.x[i * d..(i + 1) * d];
        Err(SolverError::Aggregative(format!(
            "player {i}'s own problem did not converge at t = {t} (x = {x:?}, s = {:?}): is J_i convex in its own strategy?",
            self.s
        )))
    }
}

/// An instant's `F` of every player as a point and slopes, when `F` is
/// affine in `(x, s)` (`d = 1`): `F = f0 + fx (x - x0) + fs (s - s0)`.
#[derive(Debug)]
struct Line {
    s0: f64,
    x0: Vec<f64>,
    f0: Vec<f64>,
    fx: Vec<f64>,
    fs: Vec<f64>,
}

/// A chunk's buffers: each player's `F`, `dF/dx`, `dF/ds` of the
/// iteration, and at its solution `dF/dx`, `dF/ds` and the free set.
#[derive(Debug)]
struct Chunk {
    f: Vec<f64>,
    nfx: Vec<f64>,
    nfs: Vec<f64>,
    fx: Vec<f64>,
    fs: Vec<f64>,
    free: Vec<bool>,
    done: Vec<bool>,
}

impl Chunk {
    fn new(d: usize) -> Chunk {
        Chunk {
            f: vec![0.0; LANES * d],
            nfx: vec![0.0; LANES * d * d],
            nfs: vec![0.0; LANES * d * d],
            fx: vec![0.0; LANES * d * d],
            fs: vec![0.0; LANES * d * d],
            free: vec![true; LANES * d],
            done: vec![false; LANES],
        }
    }
}

/// Outer iterations on `min(lambda, slack)` before the solve goes on with
/// [`fischer_burmeister`].
const SMOOTH_AFTER: usize = 30;

/// The Fischer-Burmeister function `lambda + slack - |(lambda, slack)|`:
/// zero exactly where `0 <= lambda perp slack >= 0`. Unlike `min(lambda,
/// slack)` its Jacobian keeps a multiplier's own entry where no player
/// can move the constraint's load (every one on a bound), so that the
/// Newton system stays regular there.
fn fischer_burmeister(lambda: f64, slack: f64) -> f64 {
    lambda + slack - lambda.hypot(slack)
}

/// The unknown (`0..d + m`) that the null direction of the singular
/// `jac` moves most: the right singular vector of its least singular
/// value, at its largest entry.
fn singular_direction(jac: DMatrix<f64>) -> usize {
    let svd = jac.svd(false, true);
    let (least, _) =
        svd.singular_values
            .iter()
            .enumerate()
            .fold(
                (0, f64::INFINITY),
                |b, (e, &v)| if v < b.1 { (e, v) } else { b },
            );
    let Some(vt) = svd.v_t else { return 0 };
    let row = vt.row(least);
    let (at, _) =
        row.iter().enumerate().fold(
            (0, -1.0),
            |b, (e, v)| if v.abs() > b.1 { (e, v.abs()) } else { b },
        );
    at
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|a| a * a).sum::<f64>().sqrt()
}
