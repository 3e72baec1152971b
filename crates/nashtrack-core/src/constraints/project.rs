//! Euclidean projection onto one player's own set at one instant.
//!
//! One box (several boxes merge into one), one ball or one halfspace has
//! a closed form. An intersection of several sets is projected exactly by
//! solving the projection's KKT system
//!
//! ```text
//!   y - x + sum_j mu_j grad g_j(y) = 0,   phi(mu_j, g_j(y)) = 0
//! ```
//!
//! (one scalar `g_j <= 0` per finite box bound, ball and halfspace, every
//! one scaled to a unit gradient on its boundary; `phi` the
//! Fischer-Burmeister function) by semismooth Newton with an Armijo line
//! search, cold-started at `(x, 0)`. Each Newton system is condensed to
//! the `d` coordinates and the nearly active constraints (the others'
//! multipliers are eliminated exactly), so one iteration costs `O(m d^2)`
//! for `m` constraints: thousands of halfspaces project in milliseconds,
//! and a thin intersection (a disc cut by a halfspace to a lens 1e-4
//! wide) converges as fast as a wide one, where alternating projections
//! (Dykstra's, used before) crawl. It stops when the residual is at most
//! [`PROJECTION_TOL`] `(1 + |x|)`, or, where rounding stalls the line
//! search, at most [`PROJECTION_FLOOR`] `(1 + |x|)`; otherwise (an empty
//! intersection, or one that is a single point, where no multipliers
//! exist) [`Projected::converged`] is false.

// Small dense linear algebra: index loops over coordinates and
// constraints read as the maths.
#![allow(clippy::needless_range_loop)]

/// The projection's stopping tolerance on the KKT residual, relative to
/// `1 + |x|`.
pub const PROJECTION_TOL: f64 = 1e-13;
/// A residual accepted where the line search stalls at rounding error,
/// relative to `1 + |x|`.
pub const PROJECTION_FLOOR: f64 = 1e-10;
/// The projection's Newton iteration cap.
pub const PROJECTION_ITERATIONS: usize = 200;

/// One set at one instant.
#[derive(Clone, Debug, PartialEq)]
pub enum SetAt {
    /// `lo <= x <= hi` coordinate-wise (infinite bounds allowed).
    Box {
        /// Lower bounds.
        lo: Vec<f64>,
        /// Upper bounds.
        hi: Vec<f64>,
    },
    /// `|x - c| <= r`.
    Ball {
        /// Centre.
        c: Vec<f64>,
        /// Radius.
        r: f64,
    },
    /// `a . x <= b`.
    Half {
        /// Normal.
        a: Vec<f64>,
        /// Offset.
        b: f64,
    },
}

/// The halfspace `a . x <= b` with a unit normal: `(a / |a|, b / |a|)`,
/// the same set at every scale of `a`. `|a|` is taken after dividing by
/// the largest `|a_k|`, so that a normal of 1e-200 or 1e200 neither
/// underflows nor overflows. `None` for a zero or non-finite normal, or an
/// offset `b / |a|` beyond the f64 range (a normal of 1e-300 with `b = 1`):
/// such a halfspace is refused when the game is read.
pub fn unit_halfspace(a: &[f64], b: f64) -> Option<(Vec<f64>, f64)> {
    let big = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(big.is_finite() && big > 0.0 && b.is_finite()) {
        return None;
    }
    let norm = a.iter().map(|v| (v / big) * (v / big)).sum::<f64>().sqrt();
    let unit: Vec<f64> = a.iter().map(|v| (v / big) / norm).collect();
    let offset = (b / big) / norm;
    offset.is_finite().then_some((unit, offset))
}

use nalgebra::{DMatrix, DVector};

use crate::numbers::norm_inf;

mod active;

use active::active_set;

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl SetAt {
    /// The Euclidean distance from `x` to the set.
    pub fn distance(&self, x: &[f64]) -> f64 {
        match self {
            SetAt::Box { lo, hi } => x
                .iter()
                .zip(lo.iter().zip(hi))
                .map(|(v, (l, h))| (l - v).max(v - h).max(0.0).powi(2))
                .sum::<f64>()
                .sqrt(),
            SetAt::Ball { c, r } => {
                let d: f64 = x
                    .iter()
                    .zip(c)
                    .map(|(v, c)| (v - c) * (v - c))
                    .sum::<f64>()
                    .sqrt();
                (d - r).max(0.0)
            }
            SetAt::Half { a, b } => ((dot(a, x) - b) / dot(a, a).sqrt()).max(0.0),
        }
    }

    /// Projects `x` onto the set, in place.
    pub fn project(&self, x: &mut [f64]) {
        match self {
            SetAt::Box { lo, hi } => {
                for (v, (l, h)) in x.iter_mut().zip(lo.iter().zip(hi)) {
                    *v = v.max(*l).min(*h);
                }
            }
            SetAt::Ball { c, r } => {
                let d = x
                    .iter()
                    .zip(c)
                    .map(|(v, c)| (v - c) * (v - c))
                    .sum::<f64>()
                    .sqrt();
                if d > *r {
                    let s = r / d;
                    for (v, c) in x.iter_mut().zip(c) {
                        *v = c + (*v - c) * s;
                    }
                }
            }
            SetAt::Half { a, b } => {
                let over = dot(a, x) - b;
                if over > 0.0 {
                    let s = over / dot(a, a);
                    for (v, a) in x.iter_mut().zip(a) {
                        *v -= s * a;
                    }
                }
            }
        }
    }

    /// Whether the set is empty on its own (a box with `lo > hi`).
    pub fn is_empty(&self) -> bool {
        match self {
            SetAt::Box { lo, hi } => lo.iter().zip(hi).any(|(l, h)| l > h),
            SetAt::Ball { r, .. } => *r < 0.0,
            SetAt::Half { .. } => false,
        }
    }
}

/// A player's own set at one instant: the intersection of its sets, with
/// every box merged into one.
#[derive(Clone, Debug, PartialEq)]
pub struct SetsAt {
    sets: Vec<SetAt>,
}

/// How a projection went.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projected {
    /// Newton iterations (0 for a closed form).
    pub iterations: usize,
    /// Whether the tolerance was met.
    pub converged: bool,
}

impl SetsAt {
    /// The intersection of `sets` in dimension `dim`.
    pub fn new(dim: usize, sets: Vec<SetAt>) -> SetsAt {
        let mut merged: Option<(Vec<f64>, Vec<f64>)> = None;
        let mut rest = Vec::new();
        for s in sets {
            match s {
                SetAt::Box { lo, hi } => {
                    let (l, h) = merged.get_or_insert_with(|| {
                        (vec![f64::NEG_INFINITY; dim], vec![f64::INFINITY; dim])
                    });
                    for k in 0..dim {
                        l[k] = l[k].max(lo[k]);
                        h[k] = h[k].min(hi[k]);
                    }
                }
                other => rest.push(other),
            }
        }
        let mut all: Vec<SetAt> = merged
            .map(|(lo, hi)| SetAt::Box { lo, hi })
            .into_iter()
            .collect();
        all.extend(rest);
        SetsAt { sets: all }
    }

    /// The sets, every box merged into the first.
    pub fn sets(&self) -> &[SetAt] {
        &self.sets
    }

    /// The largest distance from `x` to any one of the sets (a lower
    /// bound of [`SetsAt::distance`]).
    pub fn largest_distance(&self, x: &[f64]) -> f64 {
        self.sets.iter().map(|s| s.distance(x)).fold(0.0, f64::max)
    }

    /// The distance from `x` to the intersection: the closed form for one
    /// set, `|x - P(x)|` by the exact projection for several (which can be
    /// much larger than the distance to any one set where the sets meet at
    /// a small angle: a thin lens). Where the projection does not converge
    /// (an empty intersection, or a single point) it is `|x - y|` at its
    /// last point `y`, or the largest distance to one set if that is
    /// larger.
    pub fn distance(&self, x: &[f64]) -> f64 {
        match self.sets.as_slice() {
            [] => 0.0,
            [one] => one.distance(x),
            many => {
                let worst = self.largest_distance(x);
                if worst == 0.0 {
                    // Inside every set: inside the intersection.
                    return 0.0;
                }
                let mut y = x.to_vec();
                newton(many, &mut y);
                let moved = x
                    .iter()
                    .zip(&y)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
                    .sqrt();
                moved.max(worst)
            }
        }
    }

    /// Projects `x` onto the intersection, in place.
    pub fn project(&self, x: &mut [f64]) -> Projected {
        match self.sets.as_slice() {
            [] => Projected {
                iterations: 0,
                converged: true,
            },
            [one] => {
                one.project(x);
                Projected {
                    iterations: 0,
                    converged: true,
                }
            }
            many => newton(many, x),
        }
    }
}

/// The scalar constraints of an intersection, each `g_j(y) <= 0` with a
/// unit gradient on its boundary: `lo_k - y_k` and `y_k - hi_k` per
/// finite box bound, `(|y - c|^2 - r^2) / (2 r)` or (`distance`) `|y -
/// c| - r` per ball, `(a . y - b) / |a|` per halfspace.
struct Rows {
    d: usize,
    /// Balls in the distance form.
    distance: bool,
    kind: Vec<Row>,
    /// Per ball its centre, per halfspace its unit normal (`d` each).
    data: Vec<f64>,
}

#[derive(Clone, Copy)]
enum Row {
    Lower { k: usize, bound: f64 },
    Upper { k: usize, bound: f64 },
    Ball { at: usize, r: f64 },
    Half { at: usize, b: f64 },
}

impl Rows {
    fn of(sets: &[SetAt], d: usize, distance: bool) -> Rows {
        let mut rows = Rows {
            d,
            distance,
            kind: Vec::new(),
            data: Vec::new(),
        };
        for s in sets {
            match s {
                SetAt::Box { lo, hi } => {
                    for k in 0..d {
                        if lo[k].is_finite() {
                            rows.kind.push(Row::Lower { k, bound: lo[k] });
                        }
                        if hi[k].is_finite() {
                            rows.kind.push(Row::Upper { k, bound: hi[k] });
                        }
                    }
                }
                SetAt::Ball { c, r } => {
                    rows.kind.push(Row::Ball {
                        at: rows.data.len(),
                        r: *r,
                    });
                    rows.data.extend_from_slice(c);
                }
                SetAt::Half { a, b } => {
                    let (unit, b) = unit_halfspace(a, *b).unwrap_or_else(|| (a.clone(), *b));
                    rows.kind.push(Row::Half {
                        at: rows.data.len(),
                        b,
                    });
                    rows.data.extend_from_slice(&unit);
                }
            }
        }
        rows
    }

    /// Every `g_j(y)` into `g`, `grad g_j(y)` into `grad` (row-major, `d`
    /// per constraint) and the curvature of `g_j` into `curv`: its
    /// Hessian is `curv_j I` in the squared form (`1 / r` for a ball),
    /// `curv_j (I - grad g_j grad g_j^T)` in the distance form (`1 / |y -
    /// c|`), 0 for the other sets.
    fn eval(&self, y: &[f64], g: &mut [f64], grad: &mut [f64], curv: &mut [f64]) {
        let d = self.d;
        for (j, row) in self.kind.iter().enumerate() {
            let gr = &mut grad[j * d..(j + 1) * d];
            match *row {
                Row::Lower { k, bound } => {
                    gr.fill(0.0);
                    gr[k] = -1.0;
                    g[j] = bound - y[k];
                }
                Row::Upper { k, bound } => {
                    gr.fill(0.0);
                    gr[k] = 1.0;
                    g[j] = y[k] - bound;
                }
                Row::Ball { at, r } if !self.distance => {
                    let c = &self.data[at..at + d];
                    let mut sq = 0.0;
                    for k in 0..d {
                        let e = y[k] - c[k];
                        gr[k] = e / r;
                        sq += e * e;
                    }
                    // (|y - c| - r) (|y - c| + r) / (2 r): no cancellation
                    // of two squares near the boundary.
                    let n = sq.sqrt();
                    g[j] = (n - r) * ((n + r) / (2.0 * r));
                    curv[j] = 1.0 / r;
                }
                Row::Ball { at, r } => {
                    // |y - c| - r: exact along the radius (the squared
                    // form halves the distance to the sphere per step, and
                    // its curvature 1 / r made a tiny ball far away too
                    // thin to project onto: issue 38). At the centre,
                    // where it is inactive, the gradient 0.
                    let c = &self.data[at..at + d];
                    let mut n = 0.0f64;
                    for k in 0..d {
                        gr[k] = y[k] - c[k];
                        n = n.hypot(gr[k]);
                    }
                    g[j] = n - r;
                    if n >= f64::MIN_POSITIVE && n.is_finite() {
                        gr.iter_mut().for_each(|v| *v /= n);
                        curv[j] = 1.0 / n;
                    } else {
                        gr.fill(0.0);
                        curv[j] = 0.0;
                    }
                }
                Row::Half { at, b } => {
                    let a = &self.data[at..at + d];
                    gr.copy_from_slice(a);
                    g[j] = dot(a, y) - b;
                }
            }
        }
    }
}

/// `phi(mu, g) = sqrt(mu^2 + g^2) - mu + g` without overflow or
/// cancellation (as the referee's, `crate::kkt`).
fn fischer_burmeister(mu: f64, g: f64) -> f64 {
    let r = mu.hypot(g);
    let s = mu - g;
    if s > 0.0 {
        2.0 * mu * (g / (r + s))
    } else {
        r - s
    }
}

/// The projection's scratch: the point, the multipliers, the constraints'
/// values and gradients, and the KKT residual `[y - x + G mu, phi]`.
struct Kkt<'a> {
    rows: &'a Rows,
    x: &'a [f64],
    g: Vec<f64>,
    grad: Vec<f64>,
    /// Per constraint, the curvature of [`Rows::eval`].
    curv: Vec<f64>,
}

impl Kkt<'_> {
    /// The residual at `(y, mu)` into `r`; `|r|^2 / 2`.
    fn residual(&mut self, y: &[f64], mu: &[f64], r: &mut [f64]) -> f64 {
        let d = self.rows.d;
        self.rows
            .eval(y, &mut self.g, &mut self.grad, &mut self.curv);
        for k in 0..d {
            r[k] = y[k] - self.x[k];
        }
        for (j, &m) in mu.iter().enumerate() {
            if m != 0.0 {
                for k in 0..d {
                    r[k] += m * self.grad[j * d + k];
                }
            }
            r[d + j] = fischer_burmeister(m, self.g[j]);
        }
        0.5 * r.iter().map(|v| v * v).sum::<f64>()
    }
}

impl Kkt<'_> {
    /// The Lagrangian's Hessian in `y`, `I + sum_j w_j I` with `w_j = mu_j
    /// curv_j` over the constraints `rows`, less `w_j u_j u_j^T` in the
    /// distance form (`u_j` the gradient of `g_j`). With `clamp`, a negative multiplier (where the
    /// damped steps stalled) counts as zero: times a ball's curvature it
    /// made the Hessian indefinite and the step go to the far side of the
    /// ball (issue 38).
    fn hessian(&self, mu: &[f64], rows: impl Iterator<Item = usize>, clamp: bool) -> DMatrix<f64> {
        let d = self.rows.d;
        let mut h = DMatrix::<f64>::identity(d, d);
        for j in rows {
            let m = if clamp { mu[j].max(0.0) } else { mu[j] };
            let w = m * self.curv[j];
            if w == 0.0 || !w.is_finite() {
                continue;
            }
            let u = &self.grad[j * d..(j + 1) * d];
            for a in 0..d {
                h[(a, a)] += w;
                if !self.rows.distance {
                    continue;
                }
                for b in 0..d {
                    h[(a, b)] -= w * u[a] * u[b];
                }
            }
        }
        h
    }
}

/// The condensed Newton system of [`newton`]: the coordinates and the
/// kept constraints' multipliers, the others eliminated exactly.
fn condensed(
    kkt: &Kkt<'_>,
    r: &[f64],
    h: &DMatrix<f64>,
    (dm, dg): (&[f64], &[f64]),
    (keep, kept): (&[bool], &[usize]),
) -> (DMatrix<f64>, DVector<f64>) {
    let d = r.len() - dm.len();
    let m = dm.len();
    let size = d + kept.len();
    let mut mat = DMatrix::<f64>::zeros(size, size);
    let mut rhs = DVector::<f64>::zeros(size);
    mat.view_mut((0, 0), (d, d)).copy_from(h);
    for k in 0..d {
        rhs[k] = -r[k];
    }
    for j in 0..m {
        if keep[j] {
            continue;
        }
        let gr = &kkt.grad[j * d..(j + 1) * d];
        let dmj = dm[j].min(-1e-12);
        let w = -dg[j] / dmj;
        let f = r[d + j] / dmj;
        for a in 0..d {
            if gr[a] == 0.0 {
                continue;
            }
            rhs[a] += gr[a] * f;
            if w != 0.0 {
                for b in 0..d {
                    mat[(a, b)] += w * gr[a] * gr[b];
                }
            }
        }
    }
    for (i, &j) in kept.iter().enumerate() {
        let gr = &kkt.grad[j * d..(j + 1) * d];
        for a in 0..d {
            mat[(a, d + i)] = gr[a];
            mat[(d + i, a)] = dg[j] * gr[a];
        }
        mat[(d + i, d + i)] = dm[j];
        rhs[d + i] = -r[d + j];
    }
    (mat, rhs)
}

/// The steepest descent of psi, `-J^T r`, into `dz`; its squared norm.
fn steepest(
    kkt: &Kkt<'_>,
    r: &[f64],
    h: &DMatrix<f64>,
    (dm, dg): (&[f64], &[f64]),
    dz: &mut [f64],
) -> f64 {
    let d = r.len() - dm.len();
    let m = dm.len();
    // H is symmetric: H^T r = H r.
    for k in 0..d {
        dz[k] = -(0..d).map(|b| h[(k, b)] * r[b]).sum::<f64>();
    }
    for j in 0..m {
        let gr = &kkt.grad[j * d..(j + 1) * d];
        for k in 0..d {
            dz[k] -= dg[j] * gr[k] * r[d + j];
        }
        dz[d + j] = -(dot(gr, &r[..d]) + dm[j] * r[d + j]);
    }
    let mut slope = 0.0;
    for v in dz.iter() {
        slope += v * v;
    }
    slope
}

/// Semismooth Newton on the projection's KKT system (module doc), from
/// `(x, 0)` with the balls in the squared form; where that does not
/// converge and the sets hold a ball, in the distance form, from `(x,
/// 0)` and then from [`ball_start`]. The squared form is tried first:
/// the thin-lens tests' exact projections were made with it.
fn newton(sets: &[SetAt], x: &mut [f64]) -> Projected {
    let x0 = x.to_vec();
    let first = newton_from(&Rows::of(sets, x.len(), false), x, None);
    if first.converged || !sets.iter().any(|s| matches!(s, SetAt::Ball { .. })) {
        return first;
    }
    let rows = Rows::of(sets, x.len(), true);
    let mut iterations = first.iterations;
    for start in std::iter::once(None).chain(ball_start(&rows, &x0).map(Some)) {
        let mut y = x0.clone();
        let next = newton_from(&rows, &mut y, start);
        iterations += next.iterations;
        if next.converged {
            x.copy_from_slice(&y);
            return Projected {
                iterations,
                converged: true,
            };
        }
    }
    Projected {
        iterations,
        converged: false,
    }
}

/// A start for [`newton_from`] on the sphere of the ball farthest from
/// `x`: its nearest point to `x`, with that ball's multiplier `|x - y|`
/// (stationarity `y - x + mu (y - c) / |y - c| = 0` there) and the others
/// zero. `None` where `x` is inside every ball.
fn ball_start(rows: &Rows, x: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
    let d = rows.d;
    let mut best: Option<(f64, usize, usize, f64, f64)> = None;
    for (j, row) in rows.kind.iter().enumerate() {
        if let Row::Ball { at, r } = *row {
            let c = &rows.data[at..at + d];
            let dist = (0..d).fold(0.0f64, |a, k| a.hypot(x[k] - c[k]));
            if dist > r && dist.is_finite() && best.is_none_or(|b| dist - r > b.0) {
                best = Some((dist - r, j, at, dist, r));
            }
        }
    }
    let (gap, j, at, dist, r) = best?;
    let c = &rows.data[at..at + d];
    let y = (0..d).map(|k| c[k] + (x[k] - c[k]) * (r / dist)).collect();
    let mut mu = vec![0.0; rows.kind.len()];
    mu[j] = gap;
    Some((y, mu))
}

/// [`newton`] in the form of `rows`, from `start` (`(y, mu)`) or `(x,
/// 0)`.
fn newton_from(rows: &Rows, x: &mut [f64], start: Option<(Vec<f64>, Vec<f64>)>) -> Projected {
    let d = x.len();
    let m = rows.kind.len();
    let x0 = x.to_vec();
    let scale = 1.0 + x0.iter().map(|v| v * v).sum::<f64>().sqrt();
    let mut kkt = Kkt {
        rows,
        x: &x0,
        g: vec![0.0; m],
        grad: vec![0.0; m * d],
        curv: vec![0.0; m],
    };
    let (mut y, mut mu) = start.unwrap_or_else(|| (x0.clone(), vec![0.0; m]));
    let mut r = vec![0.0; d + m];
    let mut psi = kkt.residual(&y, &mu, &mut r);
    let (mut dm, mut dg) = (vec![0.0; m], vec![0.0; m]);
    let (mut ty, mut tmu, mut tr) = (vec![0.0; d], vec![0.0; m], vec![0.0; d + m]);
    let mut kept: Vec<usize> = Vec::new();
    let mut keep = vec![false; m];
    let mut dz = vec![0.0; d + m];
    let mut iterations = 0;
    let mut converged = false;
    while iterations < PROJECTION_ITERATIONS {
        let res = norm_inf(&r);
        if res <= PROJECTION_TOL * scale {
            converged = true;
            break;
        }
        if !res.is_finite() {
            break;
        }
        // Where the damped steps crawl (a lens far thinner than the
        // distance to it: the multipliers must grow as 1 / sqrt(width)),
        // the active set they point to is solved for directly.
        if iterations > 0 && iterations % ACTIVE_SET_EVERY == 0 {
            if let Some(p) = active_set(&mut kkt, &mut y, &mut mu, &mut r, scale) {
                iterations += p;
                converged = true;
                break;
            }
        }
        iterations += 1;
        // The generalized Jacobian: the rows of phi are dm_j dmu_j + dg_j
        // grad g_j . dy; the stationarity rows H dy + G dmu, H the
        // Lagrangian's Hessian (`Kkt::hessian`).
        let h = kkt.hessian(&mu, 0..m, false);
        for j in 0..m {
            let (mj, gj) = (mu[j], kkt.g[j]);
            let rho = mj.hypot(gj);
            (dm[j], dg[j]) = if rho > 1e-300 {
                (mj / rho - 1.0, gj / rho + 1.0)
            } else {
                let s = std::f64::consts::FRAC_1_SQRT_2;
                (s - 1.0, 1.0 - s)
            };
        }
        // Condensed: a constraint with dm_j <= -1/2 (inactive or violated
        // with a small multiplier) has its dmu_j eliminated exactly,
        // dmu_j = (-phi_j - dg_j grad_j . dy) / dm_j; the others stay.
        kept.clear();
        kept.extend((0..m).filter(|&j| dm[j] > -0.5));
        if kept.len() > KEPT_MOST {
            // The most nearly active stay; the others are eliminated too
            // (a multiplier with dm_j = 0 exactly, as if dm_j were
            // -1e-12: an inexact direction, which the line search checks).
            kept.sort_by(|&a, &b| dm[b].total_cmp(&dm[a]).then(a.cmp(&b)));
            kept.truncate(KEPT_MOST);
            kept.sort_unstable();
        }
        for j in 0..m {
            keep[j] = false;
        }
        for &j in &kept {
            keep[j] = true;
        }
        let (mat, rhs) = condensed(&kkt, &r, &h, (&dm, &dg), (&keep, &kept));
        let newton = mat
            .lu()
            .solve(&rhs)
            .filter(|v| v.iter().all(|a| a.is_finite()));
        let mut accepted = false;
        if let Some(sol) = newton {
            dz[..d].copy_from_slice(&sol.as_slice()[..d]);
            for j in 0..m {
                dz[d + j] = match keep[j] {
                    true => 0.0,
                    false => {
                        let gr = &kkt.grad[j * d..(j + 1) * d];
                        (-r[d + j] - dg[j] * dot(gr, &sol.as_slice()[..d])) / dm[j].min(-1e-12)
                    }
                };
            }
            for (i, &j) in kept.iter().enumerate() {
                dz[d + j] = sol[d + i];
            }
            // Along the Newton direction d psi = -2 psi.
            accepted = search(
                &mut kkt,
                &y,
                &mu,
                &dz,
                psi,
                2.0 * psi,
                &mut ty,
                &mut tmu,
                &mut tr,
            )
            .map(|p| {
                psi = p;
            })
            .is_some();
        }
        if !accepted {
            // The steepest descent of psi: -J^T r.
            let slope = steepest(&kkt, &r, &h, (&dm, &dg), &mut dz);
            accepted = slope > 0.0
                && search(
                    &mut kkt, &y, &mu, &dz, psi, slope, &mut ty, &mut tmu, &mut tr,
                )
                .map(|p| {
                    psi = p;
                })
                .is_some();
        }
        if !accepted {
            // No direction decreases the residual any more: rounding, or
            // an active set to solve for directly.
            converged = norm_inf(&r) <= PROJECTION_FLOOR * scale
                || active_set(&mut kkt, &mut y, &mut mu, &mut r, scale).is_some();
            break;
        }
        y.copy_from_slice(&ty);
        mu.copy_from_slice(&tmu);
        r.copy_from_slice(&tr);
    }
    x.copy_from_slice(&y);
    Projected {
        iterations,
        converged,
    }
}

/// The most constraints a condensed Newton system keeps (beyond the `d`
/// coordinates): its LU costs `O((d + kept)^3)`.
const KEPT_MOST: usize = 32;
/// How often (in damped Newton iterations) [`active_set`] is tried.
const ACTIVE_SET_EVERY: usize = 20;
/// Armijo's backtracking along `dz` from `(y, mu)`, where `psi` decreases
/// at rate `slope`: the new `psi`, the point in `(ty, tmu)` and its
/// residual in `tr`, or `None` below a step of 1e-12.
#[allow(clippy::too_many_arguments)]
fn search(
    kkt: &mut Kkt<'_>,
    y: &[f64],
    mu: &[f64],
    dz: &[f64],
    psi: f64,
    slope: f64,
    ty: &mut [f64],
    tmu: &mut [f64],
    tr: &mut [f64],
) -> Option<f64> {
    let d = y.len();
    let mut step = 1.0;
    while step > 1e-12 {
        for k in 0..d {
            ty[k] = y[k] + step * dz[k];
        }
        for j in 0..mu.len() {
            tmu[j] = mu[j] + step * dz[d + j];
        }
        let p = kkt.residual(ty, tmu, tr);
        if p <= psi - 1e-4 * step * slope {
            return Some(p);
        }
        step *= 0.5;
    }
    None
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    #[test]
    fn closed_forms_project_onto_the_nearest_point() {
        let b = SetAt::Box {
            lo: vec![-1.0, f64::NEG_INFINITY],
            hi: vec![1.0, 0.5],
        };
        let mut x = [3.0, 2.0];
        b.project(&mut x);
        assert_eq!(x, [1.0, 0.5]);
        let ball = SetAt::Ball {
            c: vec![1.0, 0.0],
            r: 1.0,
        };
        let mut x = [4.0, 4.0];
        ball.project(&mut x);
        assert!((x[0] - 1.6).abs() < 1e-15 && (x[1] - 0.8).abs() < 1e-15);
        let half = SetAt::Half {
            a: vec![1.0, 1.0],
            b: 1.0,
        };
        let mut x = [2.0, 1.0];
        half.project(&mut x);
        assert_eq!(x, [1.0, 0.0]);
        assert_eq!(half.distance(&[0.0, 0.0]), 0.0);
    }

    #[test]
    fn boxes_merge_and_an_intersection_is_projected_exactly() {
        let sets = SetsAt::new(
            2,
            vec![
                SetAt::Box {
                    lo: vec![0.0, 0.0],
                    hi: vec![f64::INFINITY, f64::INFINITY],
                },
                SetAt::Half {
                    a: vec![1.0, 1.0],
                    b: 1.0,
                },
                SetAt::Box {
                    lo: vec![f64::NEG_INFINITY, f64::NEG_INFINITY],
                    hi: vec![0.8, 0.8],
                },
            ],
        );
        assert_eq!(sets.sets().len(), 2);
        // The simplex-like corner: (2, -1) projects onto (1, 0).
        let mut x = [2.0, -1.0];
        let r = sets.project(&mut x);
        assert!(r.converged, "{r:?}");
        assert!(
            (x[0] - 0.8).abs() < 1e-12 && (x[1] - 0.0).abs() < 1e-12,
            "{x:?}"
        );
        // (1, 1) projects onto (0.5, 0.5) on the halfspace's face.
        let mut x = [1.0, 1.0];
        sets.project(&mut x);
        assert!(
            (x[0] - 0.5).abs() < 1e-12 && (x[1] - 0.5).abs() < 1e-12,
            "{x:?}"
        );
        // A ball cut by a halfspace: the projection satisfies the
        // variational inequality (y - p) . (z - p) <= 0 for points z of
        // the set.
        let cut = SetsAt::new(
            2,
            vec![
                SetAt::Ball {
                    c: vec![0.0, 0.0],
                    r: 1.0,
                },
                SetAt::Half {
                    a: vec![0.0, 1.0],
                    b: 0.2,
                },
            ],
        );
        let y = [0.3, 3.0];
        let mut p = y;
        assert!(cut.project(&mut p).converged);
        assert!(cut.distance(&p) < 1e-12);
        for k in 0..200 {
            let a = k as f64 * 0.0314;
            let z = [0.99 * a.cos(), (0.99 * a.sin()).min(0.2)];
            let v = (y[0] - p[0]) * (z[0] - p[0]) + (y[1] - p[1]) * (z[1] - p[1]);
            assert!(v <= 1e-9, "{v} at {z:?}");
        }
    }

    /// Issue 38: a 1-D ball of radius 3.6e-6 about -5.32 and a halfspace
    /// `x >= c - 0.3 r`: the origin's projection `c + r` is reached, but
    /// its stationarity stays at 5e-10 (the rounding of `y - c`, times `mu
    /// / r`), and the active-set steps at a fixed point were not accepted:
    /// the file was refused as "too thin to project onto".
    #[test]
    fn a_tiny_ball_far_from_the_origin_is_projected() {
        let (c, r) = (-5.3236781, 3.58e-6);
        let sets = SetsAt::new(
            1,
            vec![
                SetAt::Ball { c: vec![c], r },
                SetAt::Half {
                    a: vec![-1.0],
                    b: -c + 0.3 * r,
                },
            ],
        );
        let mut x = vec![0.0];
        assert!(sets.project(&mut x).converged, "{x:?}");
        assert!((x[0] - (c + r)).abs() < 1e-14, "{x:?}");
    }

    #[test]
    fn an_empty_intersection_does_not_converge() {
        let sets = SetsAt::new(
            1,
            vec![
                SetAt::Half {
                    a: vec![1.0],
                    b: -1.0,
                },
                SetAt::Ball {
                    c: vec![0.0],
                    r: 0.5,
                },
            ],
        );
        let mut x = [0.0];
        assert!(!sets.project(&mut x).converged);
    }

    /// The exact projection onto the lens `|y| <= 1, n . y >= 1 - w`,
    /// independently: the point itself, its projection onto one set if
    /// that lies in the other, else the nearer of the lens' two corners.
    pub(crate) fn lens_projection(x: [f64; 2], th: f64, w: f64) -> [f64; 2] {
        let n = [th.cos(), th.sin()];
        let tang = [-n[1], n[0]];
        let in_half = |y: [f64; 2]| n[0] * y[0] + n[1] * y[1] >= 1.0 - w - 1e-15;
        let in_ball = |y: [f64; 2]| y[0].hypot(y[1]) <= 1.0 + 1e-15;
        if in_half(x) && in_ball(x) {
            return x;
        }
        let r = x[0].hypot(x[1]);
        let pb = if r > 1.0 { [x[0] / r, x[1] / r] } else { x };
        if in_half(pb) {
            return pb;
        }
        let over = (1.0 - w) - (n[0] * x[0] + n[1] * x[1]);
        let ph = [x[0] + over.max(0.0) * n[0], x[1] + over.max(0.0) * n[1]];
        if in_ball(ph) {
            return ph;
        }
        let half = (1.0 - (1.0 - w) * (1.0 - w)).sqrt();
        let corner = |s: f64| {
            [
                (1.0 - w) * n[0] + s * half * tang[0],
                (1.0 - w) * n[1] + s * half * tang[1],
            ]
        };
        let (a, b) = (corner(1.0), corner(-1.0));
        let dist = |y: [f64; 2]| (y[0] - x[0]).hypot(y[1] - x[1]);
        if dist(a) <= dist(b) {
            a
        } else {
            b
        }
    }

    /// The exact projection onto the regular polygon `n_j . y <= 1`,
    /// `n_j` at angles `off + 2 pi j / m`, independently: the point
    /// itself if inside, else the nearest point of its edges.
    fn polygon_projection(x: [f64; 2], m: usize, off: f64) -> [f64; 2] {
        let step = 2.0 * std::f64::consts::PI / m as f64;
        let normal = |j: usize| {
            let a = off + step * j as f64;
            [a.cos(), a.sin()]
        };
        if (0..m).all(|j| {
            let n = normal(j);
            n[0] * x[0] + n[1] * x[1] <= 1.0
        }) {
            return x;
        }
        let vertex = |j: usize| {
            let a = off + step * (j as f64 + 0.5);
            let r = 1.0 / (step / 2.0).cos();
            [r * a.cos(), r * a.sin()]
        };
        let mut best = [f64::NAN; 2];
        let mut best_d = f64::INFINITY;
        for j in 0..m {
            // Edge j runs from vertex j - 1 to vertex j.
            let (p, q) = (vertex((j + m - 1) % m), vertex(j));
            let e = [q[0] - p[0], q[1] - p[1]];
            let s = (((x[0] - p[0]) * e[0] + (x[1] - p[1]) * e[1]) / (e[0] * e[0] + e[1] * e[1]))
                .clamp(0.0, 1.0);
            let y = [p[0] + s * e[0], p[1] + s * e[1]];
            let d = (y[0] - x[0]).hypot(y[1] - x[1]);
            if d < best_d {
                best_d = d;
                best = y;
            }
        }
        best
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(200))]

        /// Issue 38: a disc cut by a halfspace to a lens of any width from
        /// 1e-7 to 1 (and any orientation, any point within 5 of it) is
        /// projected onto the exact nearest point (to 1e-9), inside both
        /// sets to 1e-12, and the distance to the intersection is the
        /// distance to that point (at width 1e-4 Dykstra's projection
        /// ended 4.5e-3 outside, and the distance taken was the largest
        /// to one set, 5.7e-5).
        #[test]
        fn a_thin_lens_is_projected_exactly_at_every_width(
            exp in -7.0f64..0.0,
            th in 0.0f64..std::f64::consts::TAU,
            phi in 0.0f64..std::f64::consts::TAU,
            rho in 0.0f64..5.0,
        ) {
            let w = 10f64.powf(exp);
            let sets = SetsAt::new(2, vec![
                SetAt::Ball { c: vec![0.0, 0.0], r: 1.0 },
                SetAt::Half { a: vec![-th.cos(), -th.sin()], b: -(1.0 - w) },
            ]);
            let x = [rho * phi.cos(), rho * phi.sin()];
            let want = lens_projection(x, th, w);
            let mut y = x;
            let r = sets.project(&mut y);
            proptest::prop_assert!(r.converged, "{r:?}");
            let gap = (y[0] - want[0]).hypot(y[1] - want[1]);
            proptest::prop_assert!(gap <= 1e-9, "w = {w:e}: {y:?} against {want:?} ({gap:e})");
            proptest::prop_assert!(sets.largest_distance(&y) <= 1e-12, "{:e}", sets.largest_distance(&y));
            let dist = (x[0] - want[0]).hypot(x[1] - want[1]);
            proptest::prop_assert!((sets.distance(&x) - dist).abs() <= 1e-9, "{} against {dist}", sets.distance(&x));
        }

    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]

        /// Regular polygons of 3 to 3,000 halfspaces: the exact nearest
        /// point, found in a bounded number of Newton iterations (before,
        /// Dykstra's cycles over 3,000 sets did not finish a tick).
        #[test]
        fn a_polygon_of_thousands_of_halfspaces_is_projected_exactly(
            m in 3usize..3000,
            off in 0.0f64..1.0,
            phi in 0.0f64..std::f64::consts::TAU,
            rho in 0.0f64..5.0,
        ) {
            let step = 2.0 * std::f64::consts::PI / m as f64;
            let sets = SetsAt::new(2, (0..m).map(|j| {
                let a = off + step * j as f64;
                SetAt::Half { a: vec![a.cos(), a.sin()], b: 1.0 }
            }).collect());
            let x = [rho * phi.cos(), rho * phi.sin()];
            let want = polygon_projection(x, m, off);
            let mut y = x;
            let r = sets.project(&mut y);
            proptest::prop_assert!(r.converged, "{r:?}");
            proptest::prop_assert!(r.iterations <= 60, "{r:?}");
            let gap = (y[0] - want[0]).hypot(y[1] - want[1]);
            proptest::prop_assert!(gap <= 1e-9, "m = {m}: {y:?} against {want:?} ({gap:e})");
            proptest::prop_assert!(sets.largest_distance(&y) <= 1e-12);
        }
    }
}
