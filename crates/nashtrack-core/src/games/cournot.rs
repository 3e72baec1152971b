//! A Nash–Cournot game with time-varying demand.
//!
//! `N` firms choose quantities `x_i` (d = 1). The inverse demand is linear,
//! `P(t, S) = a(t) - b S` with `S = sum_j x_j` and a slowly oscillating
//! intercept `a(t) = a0 + a1 sin(omega t)`. Firm `i` pays
//! `C_i(x_i) = c_i x_i + s/2 x_i^2 + kappa ln cosh(x_i)` and minimises
//!
//! ```text
//! J_i^t(x) = C_i(x_i) - x_i P(t, S)
//! grad_i J_i^t(x) = c_i + s x_i + kappa tanh(x_i) - a(t) + b S + b x_i
//! ```
//!
//! The linear-demand, quadratic-cost Nash–Cournot game is the standard
//! strongly monotone test game of the distributed NE-seeking literature
//! (for example Koshal, Nedić and Shanbhag, "Distributed algorithms for
//! aggregative games on graphs", Operations Research 64(3), 2016). The
//! time-varying intercept and the `kappa ln cosh` congestion term are our
//! additions: the first makes the equilibrium move, the second makes the
//! game non-quadratic so the referee's iterative solver is exercised. The
//! `ln cosh` term is convex with a 1-Lipschitz derivative, so
//! `mu = b + s` (from the linear part; `tanh` only adds monotonicity) and
//! `theta_i <= 2b + s + kappa`, `theta_{-i} = b sqrt(N - 1)` hold exactly as
//! bounds. Parameters: `a0 = 20, a1 = 5, omega = 0.1, b = 1, s = 0.5,
//! kappa = 1, c_i = 1 + 0.5 (i mod 4)`.

use nalgebra::DMatrix;

use crate::game::{Game, MonotonicityConstants, PlayerCost};
use crate::ids::{PlayerId, Shape};
use crate::seed::SeedStream;

/// Parameters of the Cournot game (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CournotParams {
    /// Demand intercept `a0`.
    pub a0: f64,
    /// Amplitude `a1` of the intercept's swing.
    pub a1: f64,
    /// Angular frequency `omega` of the swing.
    pub omega: f64,
    /// Slope `b` of the inverse demand.
    pub b: f64,
    /// Quadratic cost coefficient `s`.
    pub s: f64,
    /// Weight `kappa` of the `ln cosh` congestion cost.
    pub kappa: f64,
}

impl CournotParams {
    /// The values of the module documentation.
    pub const DEFAULT: CournotParams = CournotParams {
        a0: 20.0,
        a1: 5.0,
        omega: 0.1,
        b: 1.0,
        s: 0.5,
        kappa: 1.0,
    };
}

/// Firm `i`'s marginal cost `c_i`.
pub fn marginal_cost(i: usize) -> f64 {
    1.0 + 0.5 * (i % 4) as f64
}

/// The Cournot game of `n` firms (see the module documentation).
#[derive(Clone, Debug)]
pub struct Cournot {
    n: usize,
    p: CournotParams,
}

impl Cournot {
    /// `n` firms with parameters `p`.
    pub fn new(n: usize, p: CournotParams) -> Self {
        Cournot { n, p }
    }
}

/// Firm `i`'s private cost: its own marginal cost and the public demand law.
#[derive(Clone, Debug)]
struct FirmCost {
    i: usize,
    c: f64,
    p: CournotParams,
}

impl PlayerCost for FirmCost {
    fn partial_gradient(&self, t: f64, x: &[f64], out: &mut [f64]) {
        let total: f64 = x.iter().sum();
        let xi = x[self.i];
        let a = self.p.a0 + self.p.a1 * (self.p.omega * t).sin();
        out[0] = self.c + self.p.s * xi + self.p.kappa * xi.tanh() - a
            + self.p.b * total
            + self.p.b * xi;
    }

    /// `-a'(t) = -a1 omega cos(omega t)`.
    fn gradient_rate(&self, t: f64, _x: &[f64], out: &mut [f64]) {
        out[0] = -self.p.a1 * self.p.omega * (self.p.omega * t).cos();
    }

    /// `b` everywhere, plus `s + kappa (1 - tanh^2 x_i) + b` on the own entry.
    fn jacobian_row(&self, _t: f64, x: &[f64], out: &mut [f64]) {
        out.fill(self.p.b);
        let th = x[self.i].tanh();
        out[self.i] += self.p.s + self.p.kappa * (1.0 - th * th) + self.p.b;
    }
}

impl Game for Cournot {
    fn shape(&self) -> Shape {
        Shape {
            players: self.n,
            dim: 1,
        }
    }

    fn cost(&self, i: PlayerId) -> Box<dyn PlayerCost> {
        Box::new(FirmCost {
            i: i.index(),
            c: marginal_cost(i.index()),
            p: self.p,
        })
    }

    /// Every firm's partial gradient, the total `S` summed once (each
    /// firm summing it again made this `O(N^2)`, and the referee's
    /// finite-difference Jacobian, `N + 1` of these, `O(N^3)`); the same
    /// operations in the same order as `FirmCost::partial_gradient`, so
    /// the same bits.
    fn pseudo_gradient(&self, t: f64, x: &[f64], out: &mut [f64]) {
        let total: f64 = x.iter().sum();
        let a = self.p.a0 + self.p.a1 * (self.p.omega * t).sin();
        for (i, (o, &xi)) in out.iter_mut().zip(x).enumerate() {
            *o = marginal_cost(i) + self.p.s * xi + self.p.kappa * xi.tanh() - a
                + self.p.b * total
                + self.p.b * xi;
        }
    }

    fn affine_jacobian(&self) -> Option<DMatrix<f64>> {
        None
    }

    fn constants(&self) -> MonotonicityConstants {
        let p = self.p;
        MonotonicityConstants {
            mu: p.b + p.s,
            theta_own: vec![2.0 * p.b + p.s + p.kappa; self.n],
            theta_others: vec![p.b * ((self.n - 1) as f64).sqrt(); self.n],
        }
    }

    /// Every entry uniform in `[0, 10]`.
    fn initial_estimate(&self, i: PlayerId, seed: u64) -> Vec<f64> {
        let mut s = SeedStream::new(seed, 2, i.0 as u64);
        (0..self.n).map(|_| s.uniform(0.0, 10.0)).collect()
    }

    fn describe(&self) -> String {
        let p = self.p;
        format!(
            "cournot: N = {}, d = 1, P = {} + {} sin({} t) - {} S, C_i = c_i x + {}/2 x^2 + {} ln cosh x, c_i = 1 + 0.5 (i mod 4)",
            self.n, p.a0, p.a1, p.omega, p.b, p.s, p.kappa
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pseudo_gradient_is_every_firms_partial_gradient_to_the_bit() {
        let g = Cournot::new(37, CournotParams::DEFAULT);
        let x: Vec<f64> = (0..37).map(|i| (i as f64 * 0.37).sin() * 3.0).collect();
        for t in [0.0, 1.3, 77.7] {
            let mut all = vec![0.0; 37];
            g.pseudo_gradient(t, &x, &mut all);
            for (i, v) in all.iter().enumerate() {
                let mut one = [0.0];
                g.cost(PlayerId(i as u32)).partial_gradient(t, &x, &mut one);
                assert_eq!(one[0].to_bits(), v.to_bits(), "firm {i} at t = {t}");
            }
        }
    }
}
