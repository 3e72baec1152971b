//! Eq. `correctstep` of the paper: consensus with the neighbours plus a
//! gradient step on the own block.

use std::ops::Range;

use super::{CorrectionRule, Neighbours, Reports, RuleEntry};
use crate::game::PlayerCost;
use crate::ids::{PlayerId, Shape};

/// The registry's entry.
pub const ENTRY: RuleEntry = RuleEntry {
    name: "consensus",
    summary: "eq. correctstep: consensus on the whole estimate, a gradient step on the own block",
    runs: |_| true,
    reports: Reports::FullEstimate,
    lens: |g| (super::full(g.shape()), super::full(g.shape())),
    build: |s| {
        let rule = Consensus::new(s.id, s.game.shape(), s.game.cost(), s.alpha, s.eps);
        (Box::new(rule), s.game.initial_estimate(s.seed))
    },
};

/// `hat x^{i,s+1} = hat x^{i,s} + alpha sum_j a_ij (hat x^{j,s} - hat
/// x^{i,s}) - r_i grad_i J_i^{t_k}(hat x^{i,s})`, `r_i` applying `eps` to
/// the own block only; sums over neighbours in id order.
#[derive(Debug)]
pub struct Consensus {
    cost: Box<dyn PlayerCost>,
    block: Range<usize>,
    len: usize,
    alpha: f64,
    eps: f64,
    grad: Vec<f64>,
}

impl Consensus {
    /// Player `id`'s rule with its own cost.
    pub fn new(
        id: PlayerId,
        shape: Shape,
        cost: Box<dyn PlayerCost>,
        alpha: f64,
        eps: f64,
    ) -> Self {
        Consensus {
            cost,
            block: shape.block(id),
            len: shape.len(),
            alpha,
            eps,
            grad: vec![0.0; shape.dim],
        }
    }
}

/// The consensus step plus `- eps grad` on the block, into `next`; the
/// gradient `grad` already evaluated (and priced). Shared by the rules
/// on full estimates.
pub(super) fn descend(
    alpha: f64,
    eps: f64,
    block: &Range<usize>,
    x: &[f64],
    grad: &[f64],
    neighbours: &Neighbours<'_>,
    next: &mut [f64],
) -> bool {
    let mut finite = neighbours.mix(alpha, x, next);
    for (v, g) in next[block.clone()].iter_mut().zip(grad) {
        *v -= eps * g;
        finite &= v.is_finite();
    }
    finite
}

impl CorrectionRule for Consensus {
    fn state_len(&self) -> usize {
        self.len
    }

    fn iterate_len(&self) -> usize {
        self.len
    }

    fn step(&mut self, t: f64, x: &[f64], neighbours: &Neighbours<'_>, next: &mut [f64]) -> bool {
        self.cost.partial_gradient(t, x, &mut self.grad);
        descend(
            self.alpha,
            self.eps,
            &self.block,
            x,
            &self.grad,
            neighbours,
            next,
        )
    }

    fn iterate<'a>(&'a mut self, x: &'a [f64]) -> &'a [f64] {
        x
    }

    fn model(&self) -> Option<(&dyn PlayerCost, Range<usize>)> {
        Some((self.cost.as_ref(), self.block.clone()))
    }
}
