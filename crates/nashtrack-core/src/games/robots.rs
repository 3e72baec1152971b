//! Section 5 of the paper: robots guarding a moving target from intruders.
//!
//! Robot `i` (zero-based here; the paper's `i` is our `i + 1`) minimises
//!
//! ```text
//! f_i = g1/2 |x_i - p_i^t|^2 + g2/2 |x_i - b_t|^2 + g3/(2N) |sigma(x) - b_t|^2
//! p_i^t = p_i^c + 5 [cos(t/20); sin(t/10)],  p_i^c = [8 + 6i; 8 + 6i]
//! b_t   = sum_i p_i^t / (2N),                 sigma(x) = sum_i x_i / N
//! ```
//!
//! With `N = 5` the factors `1/(2N)` are the paper's printed `1/10`; for
//! other `N` we keep the same form (our generalisation; the paper only
//! treats `N = 5`). The pseudo-gradient is affine in `x` with a constant
//! Jacobian, so the reference equilibrium is exact.

use nalgebra::DMatrix;

use crate::game::{Game, MonotonicityConstants, PlayerCost};
use crate::ids::{PlayerId, Shape};
use crate::seed::SeedStream;

/// Weights of the robots' cost, the paper's `gamma_1, gamma_2, gamma_3`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotWeights {
    /// Weight of the distance to the robot's own intruder.
    pub g1: f64,
    /// Weight of the distance to the target.
    pub g2: f64,
    /// Weight of the robots' mean's distance to the target.
    pub g3: f64,
}

impl RobotWeights {
    /// The paper's values: `g1 = g2 = 0.1`, `g3 = 0.875`.
    pub const PAPER: RobotWeights = RobotWeights {
        g1: 0.1,
        g2: 0.1,
        g3: 0.875,
    };
}

/// Strategy dimension: robots move in the plane.
pub const DIM: usize = 2;

/// The robots game for `n` robots.
#[derive(Clone, Debug)]
pub struct Robots {
    n: usize,
    w: RobotWeights,
}

/// Centre of intruder `i`'s orbit, `p_i^c`.
pub fn intruder_centre(i: usize) -> [f64; 2] {
    let c = 8.0 + 6.0 * i as f64;
    [c, c]
}

/// The common offset `5 [cos(t/20); sin(t/10)]` of every intruder.
///
/// Every robot and the referee evaluate it at the same instant, and in the
/// simulator they all run on one thread: the last instant's value is kept
/// per thread, so a tick computes one cosine and one sine instead of one
/// of each per robot. It is a pure function of `t`, so the value kept is
/// the value computed, to the bit.
fn offset(t: f64) -> [f64; 2] {
    use std::cell::Cell;
    thread_local! {
        static LAST: Cell<Option<(u64, [f64; 2])>> = const { Cell::new(None) };
    }
    let key = t.to_bits();
    LAST.with(|last| match last.get() {
        Some((k, o)) if k == key => o,
        _ => {
            let o = [5.0 * (t / 20.0).cos(), 5.0 * (t / 10.0).sin()];
            last.set(Some((key, o)));
            o
        }
    })
}

impl Robots {
    /// The constant Jacobian `Q` of the pseudo-gradient.
    pub fn jacobian(&self) -> DMatrix<f64> {
        let n = self.n;
        let m = n * DIM;
        let coupling = self.w.g3 / (n * n * n) as f64;
        DMatrix::from_fn(m, m, |a, b| {
            let same_dim = a % DIM == b % DIM;
            let own = if a == b { self.w.g1 + self.w.g2 } else { 0.0 };
            own + if same_dim { coupling } else { 0.0 }
        })
    }

    /// `n` robots with weights `w`.
    pub fn new(n: usize, w: RobotWeights) -> Self {
        Robots { n, w }
    }

    /// What robot `i` knows, and nothing more.
    fn robot_cost(&self, i: usize) -> RobotCost {
        let inv_n = 1.0 / self.n as f64;
        RobotCost {
            i,
            n: self.n,
            w: self.w,
            centre: intruder_centre(i),
            target_centre: self.target_centre(),
            inv_n,
            coupling: self.w.g3 * inv_n * inv_n,
        }
    }

    /// Intruder `i`'s position `p_i^t`.
    pub fn intruder(&self, i: usize, t: f64) -> [f64; 2] {
        let c = intruder_centre(i);
        let o = offset(t);
        [c[0] + o[0], c[1] + o[1]]
    }

    /// The target `b_t`.
    pub fn target(&self, t: f64) -> [f64; 2] {
        target_at(self.target_centre(), t)
    }

    fn target_centre(&self) -> [f64; 2] {
        let mut s = [0.0; 2];
        for i in 0..self.n {
            let c = intruder_centre(i);
            s[0] += c[0];
            s[1] += c[1];
        }
        let k = 2.0 * self.n as f64;
        [s[0] / k, s[1] / k]
    }
}

/// `b_t = (sum_i p_i^c + N o(t)) / (2N)`, written once so the referee and
/// every robot compute the same bits.
fn target_at(centre: [f64; 2], t: f64) -> [f64; 2] {
    target_from(centre, offset(t))
}

/// [`target_at`] from an offset already computed: the same bits.
fn target_from(centre: [f64; 2], o: [f64; 2]) -> [f64; 2] {
    [centre[0] + o[0] * 0.5, centre[1] + o[1] * 0.5]
}

/// What robot `i` knows: its own intruder's orbit, the public target law
/// and the weights. Nothing about the other robots' costs.
#[derive(Clone, Debug)]
struct RobotCost {
    i: usize,
    n: usize,
    w: RobotWeights,
    centre: [f64; 2],
    target_centre: [f64; 2],
    /// `1/N` and `g3/N^2`, computed once (as they were per call: the same
    /// bits).
    inv_n: f64,
    coupling: f64,
}

impl PlayerCost for RobotCost {
    fn partial_gradient(&self, t: f64, x: &[f64], out: &mut [f64]) {
        let o = offset(t);
        let b = target_from(self.target_centre, o);
        let (inv_n, coupling) = (self.inv_n, self.coupling);
        let x = &x[..self.n * DIM];
        let own = &x[self.i * DIM..(self.i + 1) * DIM];
        for r in 0..DIM {
            let mut sigma = 0.0;
            for xj in x.chunks_exact(DIM) {
                sigma += xj[r];
            }
            sigma *= inv_n;
            let xi = own[r];
            let p = self.centre[r] + o[r];
            out[r] = self.w.g1 * (xi - p) + self.w.g2 * (xi - b[r]) + coupling * (sigma - b[r]);
        }
    }

    /// `-(g1 p_i' + (g2 + g3/N^2) b')` with `p_i' = o'(t)`, `b' = o'(t)/2`.
    fn gradient_rate(&self, t: f64, _x: &[f64], out: &mut [f64]) {
        let rate = [-0.25 * (t / 20.0).sin(), 0.5 * (t / 10.0).cos()];
        let inv_n = 1.0 / self.n as f64;
        let coupling = self.w.g3 * inv_n * inv_n;
        for r in 0..DIM {
            out[r] = -(self.w.g1 * rate[r] + (self.w.g2 + coupling) * 0.5 * rate[r]);
        }
    }

    /// Constant: `(g1 + g2)` on the own entries plus `g3/N^3` on every
    /// entry of the same coordinate.
    fn jacobian_row(&self, _t: f64, x: &[f64], out: &mut [f64]) {
        let n = x.len();
        let inv_n = 1.0 / self.n as f64;
        let coupling = self.w.g3 * inv_n * inv_n * inv_n;
        for r in 0..DIM {
            for c in 0..n {
                let own = if c == self.i * DIM + r {
                    self.w.g1 + self.w.g2
                } else {
                    0.0
                };
                out[r * n + c] = own + if c % DIM == r { coupling } else { 0.0 };
            }
        }
    }
}

impl Game for Robots {
    fn shape(&self) -> Shape {
        Shape {
            players: self.n,
            dim: DIM,
        }
    }

    fn cost(&self, i: PlayerId) -> Box<dyn PlayerCost> {
        Box::new(self.robot_cost(i.index()))
    }

    fn pseudo_gradient(&self, t: f64, x: &[f64], out: &mut [f64]) {
        for i in 0..self.n {
            // Same code path as the players' own gradients.
            let cost = self.robot_cost(i);
            cost.partial_gradient(t, x, &mut out[i * DIM..(i + 1) * DIM]);
        }
    }

    fn affine_jacobian(&self) -> Option<DMatrix<f64>> {
        Some(self.jacobian())
    }

    fn affine_offset(&self, t: f64, out: &mut [f64]) {
        // The orbit's offset once for the target and every intruder: the
        // same bits as `target` and `intruder` each computing it.
        let o = offset(t);
        let b = target_from(self.target_centre(), o);
        let inv_n = 1.0 / self.n as f64;
        let coupling = self.w.g3 * inv_n * inv_n;
        for i in 0..self.n {
            let c = intruder_centre(i);
            let p = [c[0] + o[0], c[1] + o[1]];
            for r in 0..DIM {
                out[i * DIM + r] = -self.w.g1 * p[r] - self.w.g2 * b[r] - coupling * b[r];
            }
        }
    }

    fn constants(&self) -> MonotonicityConstants {
        MonotonicityConstants::of_affine(&self.jacobian(), self.shape())
    }

    /// Every entry of robot `i`'s `x^i_0` uniform in `[5 + 5i, 10 + 5i]`
    /// (the paper's `[5 + 5(i-1), 10 + 5(i-1)]` with one-based `i`).
    fn initial_estimate(&self, i: PlayerId, seed: u64) -> Vec<f64> {
        let mut s = SeedStream::new(seed, 1, i.0 as u64);
        let lo = 5.0 + 5.0 * i.index() as f64;
        (0..self.n * DIM).map(|_| s.uniform(lo, lo + 5.0)).collect()
    }

    fn describe(&self) -> String {
        format!(
            "robots: N = {}, d = 2, g1 = {}, g2 = {}, g3 = {}, p_i^t = [8+6i; 8+6i] + 5[cos(t/20); sin(t/10)], b_t = sum p_i^t / {}",
            self.n,
            self.w.g1,
            self.w.g2,
            self.w.g3,
            2 * self.n
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The kept offset is the computed one, whatever the order of instants
    /// (repeated, alternating, negative zero, NaN), and the referee's
    /// offset, which now computes the orbit once, is what it was when the
    /// target and each intruder computed it.
    #[test]
    fn the_kept_offset_is_the_computed_one_to_the_bit() {
        let fresh = |t: f64| [5.0 * (t / 20.0).cos(), 5.0 * (t / 10.0).sin()];
        for t in [0.1, 0.1, 0.2, 0.1, -0.0, 0.0, 1e300, f64::NAN, 0.3, 0.3] {
            let (a, b) = (offset(t), fresh(t));
            assert_eq!(a[0].to_bits(), b[0].to_bits(), "cos at {t}");
            assert_eq!(a[1].to_bits(), b[1].to_bits(), "sin at {t}");
        }
        let game = Robots::new(5, RobotWeights::PAPER);
        let mut via_game = vec![0.0; 10];
        game.affine_offset(0.4, &mut via_game);
        for i in 0..5 {
            let p = game.intruder(i, 0.4);
            let b = game.target(0.4);
            let g = game.w;
            let c = g.g3 * (1.0 / 5.0) * (1.0 / 5.0);
            for r in 0..DIM {
                let want = -g.g1 * p[r] - g.g2 * b[r] - c * b[r];
                assert_eq!(via_game[i * DIM + r].to_bits(), want.to_bits());
            }
        }
    }
}
