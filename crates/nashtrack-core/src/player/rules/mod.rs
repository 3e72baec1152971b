//! Correction rules: what one correction step computes, and what its
//! iterates carry (docs/protocol.md, "Iterates").
//!
//! The player machine ([`super::Player`]) runs the phases, the inbox, the
//! resends, the deadlines and the divergence checks; it holds one
//! [`CorrectionRule`] and never asks which. A rule owns the player's cost
//! and whatever else its step reads (own sets, multipliers, a tracker),
//! and says how long the player's state and its iterates are.
//!
//! The rules, in [`REGISTRY`] order (the first that runs a game is the
//! one its players run):
//!
//! | rule | game | state | iterate |
//! | --- | --- | --- | --- |
//! | [`aggregative`] | aggregative (`aggregative = true`) | `[x_i, s_i]` (2d) | `[s_i, lambda, z]` |
//! | [`primal_dual`] | shared constraints | `x^i` (N d) | `[x^i, lambda, z]` |
//! | [`projected`] | local sets only | `x^i` | `x^i` |
//! | [`consensus`] | unconstrained (eq. `correctstep`) | `x^i` | `x^i` |
//!
//! Adding a rule: a file here implementing [`CorrectionRule`] and one
//! [`RuleEntry`] in [`REGISTRY`].

use std::fmt::Debug;
use std::ops::Range;

use super::inbox::{Inbox, CORRECTION};
use crate::constraints::dual::DualSteps;
use crate::constraints::OwnConstraints;
use crate::game::{own_curvature, Game, OwnGame, PlayerCost};
use crate::graph::Graph;
use crate::ids::{PlayerId, Shape};

pub mod aggregative;
pub mod consensus;
pub mod primal_dual;
pub mod projected;

/// One correction step's rule (docs/protocol.md): a type behind this
/// trait, registered in [`REGISTRY`].
pub trait CorrectionRule: Send + Debug {
    /// Entries of the player's state: what it keeps, what its predictor
    /// extrapolates and what its reports carry.
    fn state_len(&self) -> usize;

    /// Entries of one iterate on the wire.
    fn iterate_len(&self) -> usize;

    /// One correction step at the tick's instant `t`, from the state `x`
    /// and the neighbours' iterates of this step into `next` (the state's
    /// length). Returns whether the result is finite.
    fn step(&mut self, t: f64, x: &[f64], neighbours: &Neighbours<'_>, next: &mut [f64]) -> bool;

    /// The iterate that goes out for state `x`.
    fn iterate<'a>(&'a mut self, x: &'a [f64]) -> &'a [f64];

    /// A prediction moved the state from `before` to `x`; the rule may
    /// amend it (the aggregative tracker shifts by the strategy's change).
    fn predicted(&mut self, _before: &[f64], _x: &mut [f64]) {}

    /// The multipliers of the shared constraints (none by default).
    fn multipliers(&self) -> &[f64] {
        &[]
    }

    /// What model-based predictors read: the player's cost of the whole
    /// profile and its own block in the state. `None` when the state is
    /// no full estimate (such rules are run with predictors without
    /// rounds only, [`crate::settings::Settings::validate`]).
    fn model(&self) -> Option<(&dyn PlayerCost, Range<usize>)> {
        None
    }
}

/// The neighbours' iterates of one correction step, in id order: each
/// neighbour's of this step or, past a deadline, its latest.
#[derive(Debug)]
pub struct Neighbours<'a> {
    pub(super) inbox: &'a [Inbox],
    pub(super) parity: usize,
}

impl<'a> Neighbours<'a> {
    /// The consensus step on `own` into `out`: `own + alpha sum_j a_ij
    /// (y_j - own)` over the first `own.len()` entries of the neighbours'
    /// iterates (a neighbour never heard from adds nothing). Returns
    /// whether the result is finite.
    pub fn mix(&self, alpha: f64, own: &[f64], out: &mut [f64]) -> bool {
        super::consensus(self.inbox, alpha, self.parity, CORRECTION, own, out)
    }

    /// `(a_ij, iterate)` of the neighbours not gone (one that missed the
    /// step's deadline stands in with its latest), in id order.
    pub fn present(&self) -> impl Iterator<Item = (f64, &'a [f64])> + 'a {
        let parity = self.parity;
        self.inbox
            .iter()
            .filter(|b| !b.absent)
            .filter_map(move |b| b.this_or_latest(parity, CORRECTION).map(|y| (b.weight, y)))
    }
}

/// What the dual steps of a rule with multipliers are resolved from: the
/// run's `sigma` and `zeta` where its settings give them, else derived
/// ([`DualSettings::steps`]).
#[derive(Clone, Copy, Debug)]
pub struct DualSettings<'a> {
    /// The multipliers' ascent step, when set.
    pub sigma: Option<f64>,
    /// The multipliers' consensus step, when set.
    pub zeta: Option<f64>,
    /// The gradient step `eps`.
    pub eps: f64,
    /// The seed of the initial estimates.
    pub seed: u64,
    /// The communication graph (its `lambda_N`).
    pub graph: &'a Graph,
}

impl DualSettings<'_> {
    /// Player `game.id()`'s dual steps: the settings' where given, else
    /// derived from `eps`, the graph's `lambda_N`, and its own cost's
    /// curvature and rows at `t = 0` and its initial estimate
    /// ([`DualSteps::derived`]; its own data only, so a player process
    /// finds the same).
    pub fn steps(&self, game: &OwnGame, own: &OwnConstraints) -> DualSteps {
        let (_, lambda_n) = self.graph.spectrum();
        let derived = || {
            let shape = game.shape();
            let mu = own_curvature(
                game.cost().as_ref(),
                shape.block(game.id()),
                0.0,
                &game.initial_estimate(self.seed),
            );
            let at = own.at(0.0, &mut Vec::new());
            DualSteps::derived(self.eps, lambda_n, mu, &at.a, shape.dim)
        };
        match (self.sigma, self.zeta) {
            (Some(sigma), Some(zeta)) => DualSteps { sigma, zeta },
            (Some(sigma), None) => DualSteps { sigma, ..derived() },
            (None, Some(zeta)) => DualSteps { zeta, ..derived() },
            (None, None) => derived(),
        }
    }
}

/// What a rule is built from.
#[derive(Debug)]
pub struct RuleSetup<'a> {
    /// The run's dual-step settings.
    pub duals: DualSettings<'a>,
    /// The player's share of the game, as its process holds it.
    pub game: &'a OwnGame,
    /// The player.
    pub id: PlayerId,
    /// The consensus step `alpha`.
    pub alpha: f64,
    /// The gradient step `eps`.
    pub eps: f64,
    /// The seed of the initial estimates.
    pub seed: u64,
}

/// How the referee reads a rule's reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reports {
    /// Each report is a whole estimate `x^i` (`N d`): the tracking error
    /// is over all `N N d` entries, the consensus error the estimates'
    /// spread.
    FullEstimate,
    /// Each report is `[x_i, s_i]` (`2 d`): the tracking error is over
    /// the `N d` own strategies, the consensus error the trackers'
    /// distance from the true mean (docs/aggregative.md).
    OwnAndAggregate,
}

/// A player's rule and its initial state.
pub type Built = (Box<dyn CorrectionRule>, Vec<f64>);

/// A registered rule.
#[derive(Debug)]
pub struct RuleEntry {
    /// Its name, as summaries show it.
    pub name: &'static str,
    /// One line on what it does.
    pub summary: &'static str,
    /// Whether its players run this game (the first entry that does wins).
    pub runs: fn(&dyn Game) -> bool,
    /// How the referee reads its reports.
    pub reports: Reports,
    /// Entries of its state and iterates in `game`.
    pub lens: fn(&dyn Game) -> (usize, usize),
    /// Builds player `setup.id`'s rule and initial state.
    pub build: fn(&RuleSetup<'_>) -> Built,
}

/// Every correction rule, most specific first.
pub const REGISTRY: &[RuleEntry] = &[
    aggregative::ENTRY,
    primal_dual::ENTRY,
    projected::ENTRY,
    consensus::ENTRY,
];

/// The rule the players of `game` run.
pub fn rule_of(game: &dyn Game) -> &'static RuleEntry {
    REGISTRY
        .iter()
        .find(|r| (r.runs)(game))
        .unwrap_or(&REGISTRY[REGISTRY.len() - 1])
}

/// `N d`: a full estimate's length.
fn full(shape: Shape) -> usize {
    shape.len()
}
