//! A player's share of the shared constraints: a multiplier `lambda_i`
//! and an auxiliary `z_i` per shared constraint, updated in every
//! correction step with the neighbours' values of the step before.
//!
//! The update is Yi & Pavel's preconditioned forward-backward splitting
//! for the variational GNE (Automatica 2019), with DPCA's estimate in
//! place of the full profile and one change so that it needs one exchange
//! per step (docs/constraints.md):
//!
//! ```text
//!   x_i^{s+1}      = P_{K_i}[ (consensus of x^{i,s})_i - eps (grad_i J_i(x^{i,s}) + A_i^T lambda_i^s) ]
//!   z_i^{s+1}      = z_i^s + zeta sum_j a_ij (lambda_i^s - lambda_j^s)
//!   lambda_i^{s+1} = max(0, lambda_i^s + sigma (A_i (2 x_i^{s+1} - x_i^s) - b / N
//!                           - sum_j a_ij (z_i^s - z_j^s) - sum_j a_ij (lambda_i^s - lambda_j^s)))
//! ```
//!
//! Yi & Pavel's dual step reads the reflected `2 z^{s+1} - z^s` (its own
//! and its neighbours'), and the neighbours' are known only after another
//! exchange; here it reads `z^s` everywhere. Its fixed points are the same: `z` at rest makes the
//! multipliers equal (`L lambda = 0`), and `lambda` at rest gives, summed
//! over players (`1^T L = 0`), `sum_i A_i x_i - b` in the normal cone of
//! `R_+` at the common multiplier: the KKT conditions of the variational
//! equilibrium. Convergence of this variant is measured, not proven.

/// The per-step dual update's state of one player.
#[derive(Clone, Debug, PartialEq)]
pub struct Dual {
    /// Multipliers `lambda_i`, one per shared constraint.
    lambda: Vec<f64>,
    /// Auxiliaries `z_i`.
    z: Vec<f64>,
    next_lambda: Vec<f64>,
    next_z: Vec<f64>,
    /// Scratch for the Laplacian sums `sum_j a_ij (lambda_i - lambda_j)`
    /// and `sum_j a_ij (z_i - z_j)` (no allocation per step).
    lap_l: Vec<f64>,
    lap_z: Vec<f64>,
    /// The dual step `sigma`.
    sigma: f64,
    /// The auxiliary's consensus step `zeta`.
    zeta: f64,
}

impl Dual {
    /// Zero multipliers and auxiliaries for `m` shared constraints.
    pub fn new(m: usize, sigma: f64, zeta: f64) -> Dual {
        Dual {
            lambda: vec![0.0; m],
            z: vec![0.0; m],
            next_lambda: vec![0.0; m],
            next_z: vec![0.0; m],
            lap_l: vec![0.0; m],
            lap_z: vec![0.0; m],
            sigma,
            zeta,
        }
    }

    /// How many multipliers.
    pub fn len(&self) -> usize {
        self.lambda.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.lambda.is_empty()
    }

    /// The multipliers.
    pub fn lambda(&self) -> &[f64] {
        &self.lambda
    }

    /// The auxiliaries.
    pub fn z(&self) -> &[f64] {
        &self.z
    }

    /// Adds `A_i^T lambda_i` to the own gradient `g` (`d` entries;
    /// `a` is `m` rows of `d`).
    pub fn add_price(&self, a: &[f64], g: &mut [f64]) {
        let d = g.len();
        for (c, l) in self.lambda.iter().enumerate() {
            for (gk, ak) in g.iter_mut().zip(&a[c * d..(c + 1) * d]) {
                *gk += ak * l;
            }
        }
    }

    /// One dual step after the primal step moved the own block from
    /// `old` to `new`. `neighbours` yields `(a_ij, [lambda_j, z_j])` of
    /// the neighbours heard from this step (or their latest), in id order.
    /// Returns whether the result is finite.
    pub fn step<'a>(
        &mut self,
        a: &[f64],
        b_share: &[f64],
        old: &[f64],
        new: &[f64],
        neighbours: impl Iterator<Item = (f64, &'a [f64])>,
    ) -> bool {
        let m = self.lambda.len();
        let d = old.len();
        // Laplacian terms, summed in id order.
        let (lap_l, lap_z) = (&mut self.lap_l, &mut self.lap_z);
        lap_l.fill(0.0);
        lap_z.fill(0.0);
        for (w, tail) in neighbours {
            let (lj, zj) = tail.split_at(m);
            for c in 0..m {
                lap_l[c] += w * (self.lambda[c] - lj[c]);
                lap_z[c] += w * (self.z[c] - zj[c]);
            }
        }
        let mut finite = true;
        for c in 0..m {
            let row = &a[c * d..(c + 1) * d];
            let reflected: f64 = row
                .iter()
                .zip(old.iter().zip(new))
                .map(|(ak, (o, n))| ak * (2.0 * n - o))
                .sum();
            self.next_z[c] = self.z[c] + self.zeta * self.lap_l[c];
            let raw = self.lambda[c]
                + self.sigma * (reflected - b_share[c] - self.lap_z[c] - self.lap_l[c]);
            self.next_lambda[c] = raw.max(0.0);
            finite &= self.next_lambda[c].is_finite() && self.next_z[c].is_finite();
        }
        std::mem::swap(&mut self.lambda, &mut self.next_lambda);
        std::mem::swap(&mut self.z, &mut self.next_z);
        finite
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two scalar players, `J_i = 0.5 (x_i - 2)^2`, sharing `x_0 + x_1 <= 2`,
    /// on one edge, with full information of each other's strategy (the
    /// primal step is done here by hand): the multipliers agree and reach
    /// the variational equilibrium's `lambda* = 1`, `x* = (1, 1)`.
    #[test]
    fn two_players_reach_the_variational_equilibrium() {
        let (eps, sigma, zeta) = (0.2, 0.2, 0.2);
        let mut duals = [Dual::new(1, sigma, zeta), Dual::new(1, sigma, zeta)];
        let mut x = [0.0f64, 0.0];
        for _ in 0..3000 {
            let tails: Vec<Vec<f64>> = duals.iter().map(|d| [d.lambda(), d.z()].concat()).collect();
            let old = x;
            for i in 0..2 {
                let mut g = [x[i] - 2.0];
                duals[i].add_price(&[1.0], &mut g);
                x[i] = old[i] - eps * g[0];
            }
            for i in 0..2 {
                let j = 1 - i;
                assert!(duals[i].step(
                    &[1.0],
                    &[1.0],
                    &[old[i]],
                    &[x[i]],
                    std::iter::once((1.0, tails[j].as_slice())),
                ));
            }
        }
        for i in 0..2 {
            assert!((x[i] - 1.0).abs() < 1e-9, "{x:?}");
            assert!((duals[i].lambda()[0] - 1.0).abs() < 1e-9, "{:?}", duals[i]);
        }
    }
}
