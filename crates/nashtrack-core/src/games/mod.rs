//! The scenario library: the paper's robots, a Cournot game and a random
//! quadratic game, behind one constructor.

pub mod cournot;
pub mod file;
pub mod quadratic;
pub mod robots;

use std::sync::Arc;

use crate::game::Game;
use crate::ids::Shape;

/// Which scenario to build.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScenarioKind {
    /// Section 5's robots guarding a target.
    Robots,
    /// A Nash–Cournot market.
    Cournot,
    /// A seeded random strongly monotone quadratic game.
    Quadratic,
}

/// One scenario of the registry: its kind, name and the dimension it
/// fixes (if it fixes one).
#[derive(Clone, Copy, Debug)]
pub struct ScenarioEntry {
    /// The scenario.
    pub kind: ScenarioKind,
    /// Its name, as `--scenario` takes it.
    pub name: &'static str,
    /// The strategy dimension it fixes, if it fixes one.
    pub fixed_dim: Option<usize>,
}

/// Every built-in scenario: parsing, names, fixed dimensions and the
/// allowed-value texts of errors are made from it.
pub const SCENARIOS: [ScenarioEntry; 3] = [
    ScenarioEntry {
        kind: ScenarioKind::Robots,
        name: "robots",
        fixed_dim: Some(robots::DIM),
    },
    ScenarioEntry {
        kind: ScenarioKind::Cournot,
        name: "cournot",
        fixed_dim: Some(1),
    },
    ScenarioEntry {
        kind: ScenarioKind::Quadratic,
        name: "quadratic",
        fixed_dim: None,
    },
];

impl ScenarioKind {
    /// Every scenario.
    pub const ALL: [ScenarioKind; 3] = [SCENARIOS[0].kind, SCENARIOS[1].kind, SCENARIOS[2].kind];

    /// Its registry entry.
    pub fn entry(self) -> &'static ScenarioEntry {
        SCENARIOS
            .iter()
            .find(|e| e.kind == self)
            .expect("every scenario is in SCENARIOS")
    }

    /// The scenario named `s` (`robots`, `cournot`, `quadratic`).
    pub fn parse(s: &str) -> Option<Self> {
        SCENARIOS.iter().find(|e| e.name == s).map(|e| e.kind)
    }

    /// The scenario's name, as `parse` reads it.
    pub fn name(self) -> &'static str {
        self.entry().name
    }

    /// The strategy dimension the scenario fixes, if it fixes one.
    pub fn fixed_dim(self) -> Option<usize> {
        self.entry().fixed_dim
    }

    /// What a scenario setting may be, for error messages.
    pub fn allowed() -> &'static str {
        static TEXT: std::sync::OnceLock<String> = std::sync::OnceLock::new();
        TEXT.get_or_init(|| {
            let names: Vec<&str> = SCENARIOS.iter().map(|e| e.name).collect();
            format!("one of {}", names.join(", "))
        })
    }
}

/// Builds the scenario's game. `dim` matters only for `quadratic`; the
/// caller has validated it against [`ScenarioKind::fixed_dim`].
pub fn build(kind: ScenarioKind, players: usize, dim: usize, seed: u64) -> Arc<dyn Game> {
    match kind {
        ScenarioKind::Robots => Arc::new(robots::Robots::new(players, robots::RobotWeights::PAPER)),
        ScenarioKind::Cournot => Arc::new(cournot::Cournot::new(
            players,
            cournot::CournotParams::DEFAULT,
        )),
        ScenarioKind::Quadratic => {
            Arc::new(quadratic::Quadratic::new(Shape { players, dim }, seed))
        }
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;
    use crate::ids::PlayerId;

    /// Checks every player's `grad_i J_i` against central finite differences
    /// of the cost written out independently in the test, checks that the
    /// referee's pseudo-gradient has the same bits, and, for affine games,
    /// that `Q x + F^t(0)` reproduces the pseudo-gradient.
    fn check_against_cost(
        game: &dyn Game,
        cost: &dyn Fn(usize, f64, &[f64]) -> f64,
        t: f64,
        x: &[f64],
    ) {
        let shape = game.shape();
        let mut full = vec![0.0; shape.len()];
        game.pseudo_gradient(t, x, &mut full);
        for i in 0..shape.players {
            let c = game.cost(PlayerId(i as u32));
            let mut g = vec![0.0; shape.dim];
            c.partial_gradient(t, x, &mut g);
            for (r, &gr) in g.iter().enumerate() {
                let idx = i * shape.dim + r;
                let hstep = 1e-5 * (1.0 + x[idx].abs());
                let mut xp = x.to_vec();
                let mut xm = x.to_vec();
                xp[idx] += hstep;
                xm[idx] -= hstep;
                let fd = (cost(i, t, &xp) - cost(i, t, &xm)) / (2.0 * hstep);
                let scale = 1.0 + fd.abs();
                assert!(
                    (gr - fd).abs() < 1e-6 * scale,
                    "player {i} r {r}: grad {gr} fd {fd}"
                );
                assert_eq!(
                    gr.to_bits(),
                    full[idx].to_bits(),
                    "referee and player disagree"
                );
            }
        }
        check_derivatives(game, t, x);
        if let Some(q) = game.affine_jacobian() {
            let mut off = vec![0.0; shape.len()];
            game.affine_offset(t, &mut off);
            let qx = &q * nalgebra::DVector::from_column_slice(x);
            for a in 0..shape.len() {
                assert!(
                    (qx[a] + off[a] - full[a]).abs() < 1e-9 * (1.0 + full[a].abs()),
                    "affine form at {a}"
                );
            }
        }
    }

    /// Checks every player's `d/dt grad_i J_i` and own Jacobian rows (what
    /// model-based predictors read) against central differences of its
    /// gradient.
    fn check_derivatives(game: &dyn Game, t: f64, x: &[f64]) {
        let shape = game.shape();
        let (n, d) = (shape.len(), shape.dim);
        for i in 0..shape.players {
            let c = game.cost(PlayerId(i as u32));
            let grad = |t: f64, x: &[f64]| {
                let mut g = vec![0.0; d];
                c.partial_gradient(t, x, &mut g);
                g
            };
            let close = |a: f64, fd: f64, what: &str| {
                assert!(
                    (a - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                    "player {i} {what}: exact {a}, differences {fd}"
                )
            };
            let mut rate = vec![0.0; d];
            c.gradient_rate(t, x, &mut rate);
            let dt = 1e-5 * (1.0 + t.abs());
            let (hi, lo) = (grad(t + dt, x), grad(t - dt, x));
            for r in 0..d {
                close(rate[r], (hi[r] - lo[r]) / (2.0 * dt), "rate");
            }
            let mut jac = vec![0.0; d * n];
            c.jacobian_row(t, x, &mut jac);
            for col in 0..n {
                let step = 1e-5 * (1.0 + x[col].abs());
                let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
                xp[col] += step;
                xm[col] -= step;
                let (hi, lo) = (grad(t, &xp), grad(t, &xm));
                for r in 0..d {
                    close(jac[r * n + col], (hi[r] - lo[r]) / (2.0 * step), "jacobian");
                }
            }
        }
    }

    fn robots_cost(n: usize) -> impl Fn(usize, f64, &[f64]) -> f64 {
        move |i, t, x| {
            let g = robots::Robots::new(n, robots::RobotWeights::PAPER);
            let w = robots::RobotWeights::PAPER;
            let p = g.intruder(i, t);
            let b = g.target(t);
            let mut s = 0.0;
            for r in 0..2 {
                let sigma: f64 = (0..n).map(|j| x[j * 2 + r]).sum::<f64>() / n as f64;
                let xi = x[i * 2 + r];
                s += w.g1 / 2.0 * (xi - p[r]).powi(2)
                    + w.g2 / 2.0 * (xi - b[r]).powi(2)
                    + w.g3 / (2.0 * n as f64) * (sigma - b[r]).powi(2);
            }
            s
        }
    }

    fn cournot_cost(i: usize, t: f64, x: &[f64]) -> f64 {
        let p = cournot::CournotParams::DEFAULT;
        let total: f64 = x.iter().sum();
        let xi = x[i];
        let price = p.a0 + p.a1 * (p.omega * t).sin() - p.b * total;
        cournot::marginal_cost(i) * xi + p.s / 2.0 * xi * xi + p.kappa * xi.cosh().ln() - xi * price
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn robots_gradients_match_finite_differences(n in 2usize..8, t in 0.0f64..300.0, seed in any::<u64>()) {
            let game = robots::Robots::new(n, robots::RobotWeights::PAPER);
            let x = game.initial_estimate(PlayerId(0), seed);
            check_against_cost(&game, &robots_cost(n), t, &x);
        }

        #[test]
        fn cournot_gradients_match_finite_differences(n in 2usize..12, t in 0.0f64..300.0, seed in any::<u64>()) {
            let game = cournot::Cournot::new(n, cournot::CournotParams::DEFAULT);
            let x = game.initial_estimate(PlayerId(1), seed);
            check_against_cost(&game, &cournot_cost, t, &x);
        }

        #[test]
        fn quadratic_gradients_match_finite_differences(n in 2usize..6, d in 1usize..4, t in 0.0f64..300.0, seed in any::<u64>()) {
            let shape = Shape { players: n, dim: d };
            let game = quadratic::Quadratic::new(shape, seed);
            let q = game.jacobian();
            let reference = game.clone();
            let cost = move |i: usize, t: f64, x: &[f64]| {
                // J_i = 1/2 x_i^T Q_ii x_i + x_i^T sum_{j != i} Q_ij x_j + c_i(t)^T x_i.
                let mut off = vec![0.0; n * d];
                reference.affine_offset(t, &mut off);
                let mut s = 0.0;
                for r in 0..d {
                    let a = i * d + r;
                    s += off[a] * x[a];
                    for col in 0..n * d {
                        let w = if col / d == i { 0.5 } else { 1.0 };
                        s += w * q[(a, col)] * x[a] * x[col];
                    }
                }
                s
            };
            let x = game.initial_estimate(PlayerId(0), seed ^ 1);
            check_against_cost(&game, &cost, t, &x);
        }

        #[test]
        fn quadratic_is_strongly_monotone_with_mu_at_least_one(n in 2usize..10, d in 1usize..3, seed in any::<u64>()) {
            let game = quadratic::Quadratic::new(Shape { players: n, dim: d }, seed);
            let c = game.constants();
            prop_assert!(c.mu >= 1.0 - 1e-12, "mu = {}", c.mu);
        }
    }
}
