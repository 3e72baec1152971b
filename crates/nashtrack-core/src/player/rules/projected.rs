//! Projected DPCA for games with local sets (docs/constraints.md): the
//! step of [`super::consensus`], then the own block onto the own set at
//! the tick's instant.

use std::ops::Range;

use super::consensus::descend;
use super::{CorrectionRule, Neighbours, Reports, RuleEntry};
use crate::constraints::{OwnAt, OwnConstraints};
use crate::game::PlayerCost;
use crate::ids::{PlayerId, Shape};

/// The registry's entry.
pub const ENTRY: RuleEntry = RuleEntry {
    name: "projected",
    summary: "projected DPCA: the consensus step, then the own block onto the own set",
    runs: |g| g.constraints().is_some(),
    reports: Reports::FullEstimate,
    lens: |g| (super::full(g.shape()), super::full(g.shape())),
    build: |s| {
        let own = s.game.constraints().expect("runs").own(s.id);
        let rule = Projected::new(s.id, s.game.shape(), s.game.cost(), own, s.alpha, s.eps);
        (Box::new(rule), s.game.initial_estimate(s.seed))
    },
};

/// A player's own sets, evaluated once per instant.
#[derive(Debug)]
pub(super) struct Sets {
    own: OwnConstraints,
    /// The constraints at `at` (bits of `t`).
    now: Option<(u64, OwnAt)>,
    stack: Vec<f64>,
}

impl Sets {
    pub(super) fn new(own: OwnConstraints) -> Sets {
        Sets {
            own,
            now: None,
            stack: Vec::new(),
        }
    }

    /// The constraints at `t`, evaluated unless they already are.
    pub(super) fn at(&mut self, t: f64) -> &OwnAt {
        if self.now.as_ref().map(|(b, _)| *b) != Some(t.to_bits()) {
            let at = self.own.at(t, &mut self.stack);
            self.now = Some((t.to_bits(), at));
        }
        &self.now.as_ref().expect("evaluated above").1
    }

    pub(super) fn multipliers(&self) -> usize {
        self.own.multipliers()
    }
}

/// Projected DPCA (no shared constraint).
#[derive(Debug)]
pub struct Projected {
    cost: Box<dyn PlayerCost>,
    sets: Sets,
    block: Range<usize>,
    len: usize,
    alpha: f64,
    eps: f64,
    grad: Vec<f64>,
}

impl Projected {
    /// Player `id`'s rule with its own cost and sets.
    pub fn new(
        id: PlayerId,
        shape: Shape,
        cost: Box<dyn PlayerCost>,
        own: OwnConstraints,
        alpha: f64,
        eps: f64,
    ) -> Self {
        Projected {
            cost,
            sets: Sets::new(own),
            block: shape.block(id),
            len: shape.len(),
            alpha,
            eps,
            grad: vec![0.0; shape.dim],
        }
    }
}

impl CorrectionRule for Projected {
    fn state_len(&self) -> usize {
        self.len
    }

    fn iterate_len(&self) -> usize {
        self.len
    }

    fn step(&mut self, t: f64, x: &[f64], neighbours: &Neighbours<'_>, next: &mut [f64]) -> bool {
        self.cost.partial_gradient(t, x, &mut self.grad);
        let mut finite = descend(
            self.alpha,
            self.eps,
            &self.block,
            x,
            &self.grad,
            neighbours,
            next,
        );
        if finite {
            let at = self.sets.at(t);
            at.sets.project(&mut next[self.block.clone()]);
            finite &= crate::player::all_finite(&next[self.block.clone()]);
        }
        finite
    }

    fn iterate<'a>(&'a mut self, x: &'a [f64]) -> &'a [f64] {
        x
    }

    fn model(&self) -> Option<(&dyn PlayerCost, Range<usize>)> {
        Some((self.cost.as_ref(), self.block.clone()))
    }
}
