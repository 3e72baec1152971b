//! Aggregative tracking (docs/aggregative.md): each player holds its own
//! strategy `x_i` and an estimate `s_i` of the aggregate `s = (1/N) sum_j
//! x_j`, tracked by dynamic average consensus, and nothing of size `N`.
//!
//! ```text
//!   x_i^{+} = P_{X_i}[ x_i - eps (F_i(x_i, s_i) + A_i^T lambda_i) ]
//!   s_i^{+} = s_i + alpha sum_j a_ij (s_j - s_i) + (x_i^{+} - x_i)
//!   lambda_i, z_i: one dual step ([`crate::constraints::Dual`])
//! ```
//!
//! With symmetric weights the mixing keeps the mean of the `s_i`, and
//! the correction `x_i^{+} - x_i` moves it with the mean of the
//! strategies, so `mean_i s_i = mean_i x_i` at every step from `s_i^0 =
//! x_i^0` on; a prediction shifts `s_i` by the strategy's change for the
//! same reason. One exchange per step, `d + 2 m` numbers.

use super::{CorrectionRule, Neighbours, Reports, RuleEntry};
use crate::aggregative::AggregativeCost;
use crate::constraints::Dual;

/// The registry's entry.
pub const ENTRY: RuleEntry = RuleEntry {
    name: "aggregative",
    summary:
        "aggregative tracking: the own strategy and a tracker of the mean, O(d) numbers per player",
    runs: |g| g.aggregative().is_some(),
    reports: Reports::OwnAndAggregate,
    lens: |g| {
        let m = g.aggregative().map_or(0, |a| a.multipliers());
        let d = g.shape().dim;
        (2 * d, d + 2 * m)
    },
    build: |s| {
        let model = s.game.aggregative().expect("runs");
        let x0 = model.initial_strategy(s.id, s.seed);
        let rule = Tracking::new(model.cost(s.id), s.alpha, s.eps, s.sigma, s.zeta);
        (Box::new(rule), [x0.as_slice(), x0.as_slice()].concat())
    },
};

/// The aggregative tracker of one player. Its state is `[x_i, s_i]`, its
/// iterates `[s_i, lambda_i, z_i]`.
#[derive(Debug)]
pub struct Tracking {
    cost: AggregativeCost,
    dual: Dual,
    d: usize,
    alpha: f64,
    eps: f64,
    grad: Vec<f64>,
    a: Vec<f64>,
    b_share: Vec<f64>,
    /// The instant whose rows `a` and `b_share` hold (bits).
    rows_at: Option<u64>,
    wire: Vec<f64>,
}

impl Tracking {
    /// The tracker over `cost`, with the steps `alpha` (mixing), `eps`
    /// (strategy), `sigma` and `zeta` (multipliers).
    pub fn new(cost: AggregativeCost, alpha: f64, eps: f64, sigma: f64, zeta: f64) -> Self {
        let (d, m) = (cost.dim(), cost.multipliers());
        Tracking {
            cost,
            dual: Dual::new(m, sigma, zeta),
            d,
            alpha,
            eps,
            grad: vec![0.0; d],
            a: vec![0.0; m * d],
            b_share: vec![0.0; m],
            rows_at: None,
            wire: vec![0.0; d + 2 * m],
        }
    }
}

impl CorrectionRule for Tracking {
    fn state_len(&self) -> usize {
        2 * self.d
    }

    fn iterate_len(&self) -> usize {
        self.d + 2 * self.dual.len()
    }

    fn step(&mut self, t: f64, x: &[f64], neighbours: &Neighbours<'_>, next: &mut [f64]) -> bool {
        let d = self.d;
        let (own, s) = x.split_at(d);
        let (own_next, s_next) = next.split_at_mut(d);
        self.cost.pseudo_gradient(t, own, s, &mut self.grad);
        let priced = !self.dual.is_empty();
        if priced {
            if self.rows_at != Some(t.to_bits()) {
                self.cost.shared_at(t, &mut self.a, &mut self.b_share);
                self.rows_at = Some(t.to_bits());
            }
            self.dual.add_price(&self.a, &mut self.grad);
        }
        for ((v, o), g) in own_next.iter_mut().zip(own).zip(&self.grad) {
            *v = o - self.eps * g;
        }
        self.cost.project(t, own_next);
        let mut finite = neighbours.mix(self.alpha, s, s_next);
        for ((v, new), old) in s_next.iter_mut().zip(own_next.iter()).zip(own) {
            *v += new - old;
        }
        finite &= crate::player::all_finite(next);
        if priced {
            let tails = neighbours.present().map(|(w, y)| (w, &y[d..]));
            let (own_next, _) = next.split_at(d);
            finite &= self.dual.step(&self.a, &self.b_share, own, own_next, tails);
        }
        finite
    }

    fn iterate<'a>(&'a mut self, x: &'a [f64]) -> &'a [f64] {
        let d = self.d;
        if self.dual.is_empty() {
            return &x[d..];
        }
        let m = self.dual.len();
        self.wire[..d].copy_from_slice(&x[d..]);
        self.wire[d..d + m].copy_from_slice(self.dual.lambda());
        self.wire[d + m..].copy_from_slice(self.dual.z());
        &self.wire
    }

    fn predicted(&mut self, before: &[f64], x: &mut [f64]) {
        let d = self.d;
        for r in 0..d {
            x[d + r] = before[d + r] + (x[r] - before[r]);
        }
    }

    fn multipliers(&self) -> &[f64] {
        self.dual.lambda()
    }
}
