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
/// finite box bound, `(|y - c|^2 - r^2) / (2 r)` per ball, `(a . y - b) /
/// |a|` per halfspace.
struct Rows {
    d: usize,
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
    fn of(sets: &[SetAt], d: usize) -> Rows {
        let mut rows = Rows {
            d,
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

    /// Every `g_j(y)` into `g` and `grad g_j(y)` into `grad` (row-major,
    /// `d` per constraint).
    fn eval(&self, y: &[f64], g: &mut [f64], grad: &mut [f64]) {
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
                Row::Ball { at, r } => {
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
                }
                Row::Half { at, b } => {
                    let a = &self.data[at..at + d];
                    gr.copy_from_slice(a);
                    g[j] = dot(a, y) - b;
                }
            }
        }
    }

    /// The curvature of `g_j`: `I / r` for a ball, none otherwise.
    fn curvature(&self, j: usize) -> f64 {
        match self.kind[j] {
            Row::Ball { r, .. } => 1.0 / r,
            _ => 0.0,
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
}

impl Kkt<'_> {
    /// The residual at `(y, mu)` into `r`; `|r|^2 / 2`.
    fn residual(&mut self, y: &[f64], mu: &[f64], r: &mut [f64]) -> f64 {
        let d = self.rows.d;
        self.rows.eval(y, &mut self.g, &mut self.grad);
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

fn norm_inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, b| a.max(b.abs()))
}

/// Semismooth Newton on the projection's KKT system (module doc).
fn newton(sets: &[SetAt], x: &mut [f64]) -> Projected {
    let d = x.len();
    let rows = Rows::of(sets, d);
    let m = rows.kind.len();
    let x0 = x.to_vec();
    let scale = 1.0 + x0.iter().map(|v| v * v).sum::<f64>().sqrt();
    let mut kkt = Kkt {
        rows: &rows,
        x: &x0,
        g: vec![0.0; m],
        grad: vec![0.0; m * d],
    };
    let (mut y, mut mu) = (x0.clone(), vec![0.0; m]);
    let mut r = vec![0.0; d + m];
    let mut psi = kkt.residual(&y, &mu, &mut r);
    let (mut dm, mut dg) = (vec![0.0; m], vec![0.0; m]);
    let (mut ty, mut tmu, mut tr) = (vec![0.0; d], vec![0.0; m], vec![0.0; d + m]);
    let mut kept: Vec<usize> = Vec::new();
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
        iterations += 1;
        // The generalized Jacobian: the rows of phi are dm_j dmu_j + dg_j
        // grad g_j . dy; the stationarity rows H dy + G dmu, H = (1 +
        // sum_balls mu_j / r_j) I.
        let mut h_diag = 1.0;
        for j in 0..m {
            let (mj, gj) = (mu[j], kkt.g[j]);
            let rho = mj.hypot(gj);
            (dm[j], dg[j]) = if rho > 1e-300 {
                (mj / rho - 1.0, gj / rho + 1.0)
            } else {
                let s = std::f64::consts::FRAC_1_SQRT_2;
                (s - 1.0, 1.0 - s)
            };
            h_diag += mj * rows.curvature(j);
        }
        // Condensed: a constraint with dm_j <= -1/2 (inactive or violated
        // with a small multiplier) has its dmu_j eliminated exactly,
        // dmu_j = (-phi_j - dg_j grad_j . dy) / dm_j; the others stay.
        kept.clear();
        kept.extend((0..m).filter(|&j| dm[j] > -0.5));
        let size = d + kept.len();
        let mut mat = DMatrix::<f64>::zeros(size, size);
        let mut rhs = DVector::<f64>::zeros(size);
        for k in 0..d {
            mat[(k, k)] = h_diag;
            rhs[k] = -r[k];
        }
        for j in 0..m {
            if dm[j] > -0.5 {
                continue;
            }
            let gr = &kkt.grad[j * d..(j + 1) * d];
            let w = -dg[j] / dm[j];
            let f = r[d + j] / dm[j];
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
        let newton = mat
            .lu()
            .solve(&rhs)
            .filter(|v| v.iter().all(|a| a.is_finite()));
        let mut accepted = false;
        if let Some(sol) = newton {
            dz[..d].copy_from_slice(&sol.as_slice()[..d]);
            for j in 0..m {
                dz[d + j] = match dm[j] > -0.5 {
                    true => 0.0,
                    false => {
                        let gr = &kkt.grad[j * d..(j + 1) * d];
                        (-r[d + j] - dg[j] * dot(gr, &sol.as_slice()[..d])) / dm[j]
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
            let mut slope = 0.0;
            for k in 0..d {
                dz[k] = -h_diag * r[k];
            }
            for j in 0..m {
                let gr = &kkt.grad[j * d..(j + 1) * d];
                for k in 0..d {
                    dz[k] -= dg[j] * gr[k] * r[d + j];
                }
                dz[d + j] = -(dot(gr, &r[..d]) + dm[j] * r[d + j]);
            }
            for v in &dz {
                slope += v * v;
            }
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
            // No direction decreases the residual any more: rounding.
            converged = norm_inf(&r) <= PROJECTION_FLOOR * scale;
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
mod tests {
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
}
