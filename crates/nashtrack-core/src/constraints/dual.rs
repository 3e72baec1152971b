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

/// The dual steps a player uses when the settings give none: its own
/// `sigma_i` and the common `zeta` (docs/constraints.md, "Dual steps").
///
/// The primal step and the dual step of one player, with its own block's
/// curvature `mu` (the smallest eigenvalue of the symmetric part of its
/// rows of the Jacobian, `d grad_i J_i / dx_i`) and the spectral norm
/// `|a|` of its rows `A_i` (`m x d`), form per correction step the linear map
/// `[[1 - eps mu, -eps |a|], [sigma |a| (1 - 2 eps mu), 1 - 2 sigma eps |a|^2]]`
/// along the worst direction. Its eigenvalues are real exactly when its
/// discriminant `eps^2 (mu^2 - 4 s / eps + 4 s mu + 4 s^2)`, `s = sigma
/// |a|^2`, is not negative, which `sigma <= eps mu^2 / (4 |a|^2)` ensures
/// (then `4 s / eps <= mu^2`). Complex eigenvalues make the multipliers and the strategies
/// rotate about the equilibrium tick after tick, and a predictor that
/// extrapolates the strategies' motion (DPCA's `x_k + (x_k - x_{k-q})/q`)
/// then pushes that rotation outwards: on the static two-player budget
/// game `sigma = 0.1` with `eps = 0.1` cycled for ever, which is why the
/// step is derived from the game's own scale rather than fixed. The
/// result is capped at `0.9` of the bound the settings refuse (`sigma
/// lambda_N < 2`), and `zeta` is half of its bound (`zeta lambda_N < 1`):
/// inside both, the multipliers' consensus is stable for every Laplacian
/// eigenvalue. A player without a term in any shared constraint (`|a| =
/// 0`), or whose own block has no positive curvature there, takes the cap.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DualSteps {
    /// The dual step `sigma_i`.
    pub sigma: f64,
    /// The auxiliaries' consensus step `zeta`.
    pub zeta: f64,
}

impl DualSteps {
    /// Derived from the primal step `eps`, the Laplacian's largest
    /// eigenvalue `lambda_n`, the player's own curvature `mu` and its rows
    /// `a` (`m` rows of `d`, row-major).
    pub fn derived(eps: f64, lambda_n: f64, mu: f64, a: &[f64], d: usize) -> DualSteps {
        let cap = 0.9 * 2.0 / lambda_n;
        // |A_i|^2, the largest eigenvalue of A_i^T A_i (d x d): with
        // several rows it is more than any one row's (with d = 1, their sum).
        let m = a.len() / d.max(1);
        let ata = nalgebra::DMatrix::from_fn(d, d, |r, c| {
            (0..m).map(|k| a[k * d + r] * a[k * d + c]).sum::<f64>()
        });
        let norm2 = match ata.iter().all(|v| v.is_finite()) {
            true => ata
                .symmetric_eigenvalues()
                .iter()
                .copied()
                .fold(0.0, f64::max),
            false => f64::INFINITY,
        };
        let real = eps * mu * mu / (4.0 * norm2);
        // No rows or no curvature: nothing to scale by. A bound that
        // underflows (rows of 1e200) is kept positive, not zero.
        let sigma = match mu.is_finite() && mu > 0.0 && norm2 > 0.0 && !real.is_nan() {
            true => real.clamp(f64::MIN_POSITIVE, cap),
            false => cap,
        };
        DualSteps {
            sigma,
            zeta: 0.5 / lambda_n,
        }
    }
}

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
    use proptest::prelude::*;

    /// The per-step map of one scalar player's strategy and multiplier
    /// (curvature `mu`, row `a`) has real eigenvalues: its discriminant,
    /// divided by `eps^2` so that it is of order one at every scale.
    /// With `s = sigma a^2`, `tr^2 - 4 det = eps^2 (mu^2 - 4 s / eps + 4 s
    /// mu + 4 s^2)` for `[[1 - eps mu, -eps a], [sigma a (1 - 2 eps mu), 1 -
    /// 2 sigma eps a^2]]`.
    fn discriminant_over_eps2(eps: f64, mu: f64, a: f64, sigma: f64) -> f64 {
        let s = sigma * a * a;
        mu * mu - 4.0 * s / eps + 4.0 * s * mu + 4.0 * s * s
    }

    proptest! {
        /// Over the whole range of scales: the derived steps are finite,
        /// positive and inside the consensus bounds the settings refuse
        /// beyond; below the cap the per-step map's eigenvalues are real
        /// (the strategies and multipliers do not rotate); and the step
        /// scales as `1 / |a|^2` (a row ten times larger, a step a hundred
        /// times smaller), so the game's units do not matter.
        #[test]
        fn derived_dual_steps_are_bounded_real_and_scale_with_the_rows(
            eps_exp in -6.0f64..0.0,
            mu_exp in -3.0f64..3.0,
            a_exp in -300.0f64..300.0,
            lambda_n in 0.1f64..1e4,
            d in 1usize..4,
            m in 1usize..4,
            mix in proptest::collection::vec(-1.0f64..1.0, 9),
        ) {
            let eps = 10f64.powf(eps_exp);
            let mu = 10f64.powf(mu_exp);
            let scale = 10f64.powf(a_exp);
            let a: Vec<f64> = (0..m * d).map(|k| scale * mix[k % mix.len()]).collect();
            let steps = DualSteps::derived(eps, lambda_n, mu, &a, d);
            let cap = 0.9 * 2.0 / lambda_n;
            prop_assert!(steps.sigma.is_finite() && steps.sigma > 0.0 && steps.sigma <= cap, "{steps:?}");
            prop_assert_eq!(steps.zeta, 0.5 / lambda_n);
            prop_assert!(steps.zeta * lambda_n < 1.0 && steps.sigma * lambda_n < 2.0);
            if a.iter().all(|v| *v == 0.0) {
                prop_assert_eq!(steps.sigma, cap);
            }
            // Real eigenvalues along the worst direction (a scalar row of
            // the spectral norm), for a primal step inside its range.
            let norm = {
                let ata = nalgebra::DMatrix::from_fn(d, d, |r, c| (0..m).map(|k| a[k * d + r] * a[k * d + c]).sum::<f64>());
                ata.symmetric_eigenvalues().iter().copied().fold(0.0, f64::max).sqrt()
            };
            if eps * mu < 1.0 && steps.sigma < cap && steps.sigma > f64::MIN_POSITIVE && norm.is_finite() && norm > 0.0 {
                prop_assert!(discriminant_over_eps2(eps, mu, norm, steps.sigma) >= -1e-9 * mu * mu);
                // Ten times the rows, a hundredth of the step (while below
                // the cap and above underflow).
                let big: Vec<f64> = a.iter().map(|v| 10.0 * v).collect();
                let after = DualSteps::derived(eps, lambda_n, mu, &big, d).sigma;
                if after > 1e-290 {
                    prop_assert!((after * 100.0 / steps.sigma - 1.0).abs() < 1e-9, "{after:e} {steps:?}");
                }
            }
        }
    }

    /// The issue's budget game: `J_i = (x_i - 1)^2 / 2`, `x_0 + x_1 <= 0.8`
    /// on one edge (`lambda_N = 2`), `eps = 0.1`: `sigma = 0.1 * 1 / 4`, a
    /// quarter of the old fixed default, and `zeta = 0.25`.
    #[test]
    fn the_budget_game_gets_a_quarter_of_eps() {
        let steps = DualSteps::derived(0.1, 2.0, 1.0, &[1.0], 1);
        assert_eq!(
            steps,
            DualSteps {
                sigma: 0.025,
                zeta: 0.25
            }
        );
        // Two rows on one coordinate: |A_i|^2 is their sum of squares.
        let steps = DualSteps::derived(0.1, 2.0, 1.0, &[1.0, 1.0], 1);
        assert_eq!(steps.sigma, 0.0125);
        // Not convex in the own block, or no row: the cap.
        assert_eq!(DualSteps::derived(0.1, 2.0, -1.0, &[1.0], 1).sigma, 0.9);
        assert_eq!(DualSteps::derived(0.1, 2.0, f64::NAN, &[1.0], 1).sigma, 0.9);
        assert_eq!(DualSteps::derived(0.1, 2.0, 1.0, &[0.0, 0.0], 2).sigma, 0.9);
    }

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
