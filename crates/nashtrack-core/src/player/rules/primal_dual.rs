//! Projected DPCA with multipliers for shared constraints
//! (docs/constraints.md): the own gradient is priced by `A_i^T lambda_i`,
//! and the multipliers take one dual step ([`crate::constraints::Dual`])
//! per correction step with the neighbours' values.

use std::ops::Range;

use super::consensus::descend;
use super::projected::Sets;
use super::{CorrectionRule, Neighbours, Reports, RuleEntry};
use crate::constraints::{Dual, OwnConstraints};
use crate::game::PlayerCost;
use crate::ids::{PlayerId, Shape};

/// The registry's entry.
pub const ENTRY: RuleEntry = RuleEntry {
    name: "primal-dual",
    summary:
        "projected DPCA priced by multipliers of the shared constraints, one dual step per exchange",
    runs: |g| g.constraints().is_some_and(|c| c.multipliers() > 0),
    reports: Reports::FullEstimate,
    lens: |g| {
        let m = g.constraints().map_or(0, |c| c.multipliers());
        (super::full(g.shape()), super::full(g.shape()) + 2 * m)
    },
    build: |s| {
        let own = s.game.constraints().expect("runs").own(s.id);
        let steps = s.duals.steps(s.game, &own);
        let rule = PrimalDual::new(
            s.id,
            s.game.shape(),
            s.game.cost(),
            own,
            (s.alpha, s.eps),
            (steps.sigma, steps.zeta),
        );
        (Box::new(rule), s.game.initial_estimate(s.seed))
    },
};

/// Projected DPCA priced by the shared constraints' multipliers. Its
/// iterates carry `[x, lambda, z]` (`N d + 2 m` entries).
#[derive(Debug)]
pub struct PrimalDual {
    cost: Box<dyn PlayerCost>,
    sets: Sets,
    dual: Dual,
    block: Range<usize>,
    len: usize,
    alpha: f64,
    eps: f64,
    grad: Vec<f64>,
    wire: Vec<f64>,
}

impl PrimalDual {
    /// Player `id`'s rule with its own cost, sets and rows; `(alpha,
    /// eps)` the primal steps, `(sigma, zeta)` the dual ones.
    pub fn new(
        id: PlayerId,
        shape: Shape,
        cost: Box<dyn PlayerCost>,
        own: OwnConstraints,
        (alpha, eps): (f64, f64),
        (sigma, zeta): (f64, f64),
    ) -> Self {
        let m = own.multipliers();
        PrimalDual {
            cost,
            sets: Sets::new(own),
            dual: Dual::new(m, sigma, zeta),
            block: shape.block(id),
            len: shape.len(),
            alpha,
            eps,
            grad: vec![0.0; shape.dim],
            wire: vec![0.0; shape.len() + 2 * m],
        }
    }
}

impl CorrectionRule for PrimalDual {
    fn state_len(&self) -> usize {
        self.len
    }

    fn iterate_len(&self) -> usize {
        self.len + 2 * self.sets.multipliers()
    }

    fn step(&mut self, t: f64, x: &[f64], neighbours: &Neighbours<'_>, next: &mut [f64]) -> bool {
        self.cost.partial_gradient(t, x, &mut self.grad);
        let at = self.sets.at(t);
        // The price of the shared constraints: + A_i^T lambda_i.
        self.dual.add_price(&at.a, &mut self.grad);
        let mut finite = descend(
            self.alpha,
            self.eps,
            &self.block,
            x,
            &self.grad,
            neighbours,
            next,
        );
        let block = self.block.clone();
        if finite {
            at.sets.project(&mut next[block.clone()]);
            finite &= crate::player::all_finite(&next[block.clone()]);
        }
        // A neighbour that is gone is left out of the multipliers'
        // consensus: its frozen multiplier would otherwise pin everyone's
        // (z integrates the difference for ever). One that merely missed
        // this step's deadline stands in with its latest values.
        let n = self.len;
        let tails = neighbours.present().map(|(w, y)| (w, &y[n..]));
        finite &= self
            .dual
            .step(&at.a, &at.b_share, &x[block.clone()], &next[block], tails);
        finite
    }

    fn iterate<'a>(&'a mut self, x: &'a [f64]) -> &'a [f64] {
        let (n, m) = (self.len, self.dual.len());
        self.wire[..n].copy_from_slice(x);
        self.wire[n..n + m].copy_from_slice(self.dual.lambda());
        self.wire[n + m..].copy_from_slice(self.dual.z());
        &self.wire
    }

    fn multipliers(&self) -> &[f64] {
        self.dual.lambda()
    }

    fn model(&self) -> Option<(&dyn PlayerCost, Range<usize>)> {
        Some((self.cost.as_ref(), self.block.clone()))
    }
}
