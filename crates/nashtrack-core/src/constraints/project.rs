//! Euclidean projection onto one player's own set at one instant.
//!
//! One box (several boxes merge into one), one ball or one halfspace has
//! a closed form. An intersection of several kinds is projected with
//! Dykstra's alternating projections, which converge to the exact
//! projection (not merely to a point of the intersection): it stops when
//! a cycle moves the point by at most [`DYKSTRA_TOL`] (relative) and the
//! point is inside every set to [`DYKSTRA_TOL`], or after
//! [`DYKSTRA_CYCLES`] cycles (then [`Projected::converged`] is false).

/// Dykstra's stopping tolerance, relative to `1 + |x|`.
pub const DYKSTRA_TOL: f64 = 1e-13;
/// Dykstra's cycle cap.
pub const DYKSTRA_CYCLES: usize = 20_000;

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
    /// Dykstra cycles (0 for a closed form).
    pub cycles: usize,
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

    /// The largest distance from `x` to any of the sets.
    pub fn distance(&self, x: &[f64]) -> f64 {
        self.sets.iter().map(|s| s.distance(x)).fold(0.0, f64::max)
    }

    /// Projects `x` onto the intersection, in place.
    pub fn project(&self, x: &mut [f64]) -> Projected {
        match self.sets.as_slice() {
            [] => Projected {
                cycles: 0,
                converged: true,
            },
            [one] => {
                one.project(x);
                Projected {
                    cycles: 0,
                    converged: true,
                }
            }
            many => dykstra(many, x),
        }
    }
}

/// Dykstra's algorithm: `y <- P_j(y + p_j)`, `p_j <- y_before + p_j - y`
/// for each set `j` in turn, until a whole cycle moves nothing.
fn dykstra(sets: &[SetAt], x: &mut [f64]) -> Projected {
    let d = x.len();
    let mut p = vec![0.0; sets.len() * d];
    let mut y = x.to_vec();
    let mut prev = vec![0.0; d];
    let mut before = vec![0.0; d];
    for cycle in 1..=DYKSTRA_CYCLES {
        prev.copy_from_slice(&y);
        for (j, s) in sets.iter().enumerate() {
            let pj = &mut p[j * d..(j + 1) * d];
            for k in 0..d {
                before[k] = y[k] + pj[k];
            }
            y.copy_from_slice(&before);
            s.project(&mut y);
            for k in 0..d {
                pj[k] = before[k] - y[k];
            }
        }
        let scale = 1.0 + y.iter().map(|v| v * v).sum::<f64>().sqrt();
        let moved = y
            .iter()
            .zip(&prev)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        if moved <= DYKSTRA_TOL * scale {
            let inside = sets.iter().all(|s| s.distance(&y) <= DYKSTRA_TOL * scale);
            if inside {
                x.copy_from_slice(&y);
                return Projected {
                    cycles: cycle,
                    converged: true,
                };
            }
        }
    }
    x.copy_from_slice(&y);
    Projected {
        cycles: DYKSTRA_CYCLES,
        converged: false,
    }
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
