//! A seeded random strongly monotone quadratic game, for scale.
//!
//! `F^t(x) = Q x + c(t)` with `N * d` unknowns. Player `i` holds only its
//! own `d` rows of `Q` and of `c(t)`:
//!
//! ```text
//! J_i^t(x) = 1/2 x_i^T Q_ii x_i + x_i^T sum_{j != i} Q_ij x_j + c_i(t)^T x_i
//! c_i(t)_r = m_ir + a_ir sin(w_ir t + phi_ir)
//! ```
//!
//! Every entry of `Q` outside the diagonal blocks is uniform in
//! `[-K/(n-1), K/(n-1)]` (`n = N d`, coupling `K = 0.5`) and every diagonal
//! block is `Q_ii = (1 + K) I_d` (symmetric, so the cost above has exactly
//! this gradient), so every
//! row and column of `(Q + Q^T)/2` has off-diagonal absolute sum at most
//! `K` and Gershgorin gives `mu >= 1` whatever the seed. Rows are drawn
//! from independent seed streams, so a player can build its rows without
//! building anyone else's. Drift: `m ~ U[-5, 5]`, `a ~ U[0, 2]`,
//! `w ~ U[0.05, 0.2]`, `phi ~ U[0, 2 pi)`.

use nalgebra::DMatrix;

use crate::game::{Game, MonotonicityConstants, PlayerCost};
use crate::ids::{PlayerId, Shape};
use crate::seed::SeedStream;

/// Off-diagonal coupling strength `K`.
pub const COUPLING: f64 = 0.5;

/// The quadratic game (see the module documentation).
#[derive(Clone, Debug)]
pub struct Quadratic {
    shape: Shape,
    seed: u64,
    /// Every player's rows, built once: the referee knows the whole game.
    costs: Vec<QuadraticCost>,
}

/// Player `i`'s rows of `Q` and its drift law.
#[derive(Clone, Debug)]
struct QuadraticCost {
    /// `d x n`, row-major.
    rows: Vec<f64>,
    drift: Vec<[f64; 4]>,
    n: usize,
}

impl QuadraticCost {
    fn build(shape: Shape, seed: u64, i: usize) -> Self {
        let n = shape.len();
        let d = shape.dim;
        let bound = if n > 1 {
            COUPLING / (n - 1) as f64
        } else {
            0.0
        };
        let mut rows = Vec::with_capacity(d * n);
        let mut drift = Vec::with_capacity(d);
        for r in 0..d {
            let row = i * d + r;
            let mut s = SeedStream::new(seed, 3, row as u64);
            for col in 0..n {
                let v = s.uniform(-bound, bound);
                let own_block = col / d == i;
                rows.push(match (own_block, col == row) {
                    (true, true) => 1.0 + COUPLING,
                    (true, false) => 0.0,
                    (false, _) => v,
                });
            }
            drift.push([
                s.uniform(-5.0, 5.0),
                s.uniform(0.0, 2.0),
                s.uniform(0.05, 0.2),
                s.uniform(0.0, std::f64::consts::TAU),
            ]);
        }
        QuadraticCost { rows, drift, n }
    }
}

impl QuadraticCost {
    /// `c_i(t)_r = m + a sin(w t + phi)`.
    fn offset(&self, r: usize, t: f64) -> f64 {
        let [m, a, w, phi] = self.drift[r];
        m + a * (w * t + phi).sin()
    }
}

impl PlayerCost for QuadraticCost {
    fn partial_gradient(&self, t: f64, x: &[f64], out: &mut [f64]) {
        for (r, o) in out.iter_mut().enumerate() {
            let row = &self.rows[r * self.n..(r + 1) * self.n];
            let mut acc = self.offset(r, t);
            for (q, xv) in row.iter().zip(x) {
                acc += q * xv;
            }
            *o = acc;
        }
    }

    /// `d/dt c_i(t)_r = a w cos(w t + phi)`.
    fn gradient_rate(&self, t: f64, _x: &[f64], out: &mut [f64]) {
        for (r, o) in out.iter_mut().enumerate() {
            let [_, a, w, phi] = self.drift[r];
            *o = a * w * (w * t + phi).cos();
        }
    }

    /// The player's own rows of `Q`.
    fn jacobian_row(&self, _t: f64, _x: &[f64], out: &mut [f64]) {
        out.copy_from_slice(&self.rows);
    }
}

impl Quadratic {
    /// The constant Jacobian `Q` of the pseudo-gradient.
    pub fn jacobian(&self) -> DMatrix<f64> {
        let n = self.shape.len();
        let d = self.shape.dim;
        let mut q = DMatrix::zeros(n, n);
        for (i, c) in self.costs.iter().enumerate() {
            for r in 0..d {
                for col in 0..n {
                    q[(i * d + r, col)] = c.rows[r * n + col];
                }
            }
        }
        q
    }

    /// The game of shape `shape` drawn from `seed`.
    pub fn new(shape: Shape, seed: u64) -> Self {
        let costs = (0..shape.players)
            .map(|i| QuadraticCost::build(shape, seed, i))
            .collect();
        Quadratic { shape, seed, costs }
    }
}

impl Game for Quadratic {
    fn shape(&self) -> Shape {
        self.shape
    }

    fn cost(&self, i: PlayerId) -> Box<dyn PlayerCost> {
        Box::new(QuadraticCost::build(self.shape, self.seed, i.index()))
    }

    fn pseudo_gradient(&self, t: f64, x: &[f64], out: &mut [f64]) {
        let d = self.shape.dim;
        for (i, c) in self.costs.iter().enumerate() {
            c.partial_gradient(t, x, &mut out[i * d..(i + 1) * d]);
        }
    }

    fn affine_offset(&self, t: f64, out: &mut [f64]) {
        let d = self.shape.dim;
        for (i, c) in self.costs.iter().enumerate() {
            for r in 0..d {
                out[i * d + r] = c.offset(r, t);
            }
        }
    }

    fn affine_jacobian(&self) -> Option<DMatrix<f64>> {
        Some(self.jacobian())
    }

    fn constants(&self) -> MonotonicityConstants {
        MonotonicityConstants::of_affine(&self.jacobian(), self.shape)
    }

    /// Every entry uniform in `[-10, 10]`.
    fn initial_estimate(&self, i: PlayerId, seed: u64) -> Vec<f64> {
        let mut s = SeedStream::new(seed, 4, i.0 as u64);
        (0..self.shape.len())
            .map(|_| s.uniform(-10.0, 10.0))
            .collect()
    }

    fn describe(&self) -> String {
        format!(
            "quadratic: N = {}, d = {}, seed = {}, diag(Q) = {}, |Q_off| <= {}/(Nd-1), c(t) = m + a sin(w t + phi)",
            self.shape.players,
            self.shape.dim,
            self.seed,
            1.0 + COUPLING,
            COUPLING
        )
    }
}
