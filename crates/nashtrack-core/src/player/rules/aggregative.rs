//! Aggregative tracking (docs/aggregative.md): each player holds its own
//! strategy `x_i` and an estimate `s_i` of the aggregate `s = (1/N) sum_j
//! x_j`, tracked by dynamic average consensus, and nothing of size `N`.
//!
//! ```text
//!   x_i^{+}      = P_{X_i}[ x_i - eps (F_i(x_i, s_i) + A_i^T lambda_i) ]
//!   s_i^{+}      = s_i + alpha sum_j a_ij (s_j - s_i) + (x_i^{+} - x_i)
//!   g_i^{+}      = g_i + alpha sum_j a_ij (g_j - g_i) + A_i (x_i^{+} - x_i)
//!   lambda_i^{+} = max(0, lambda_i + zeta sum_j a_ij (lambda_j - lambda_i)
//!                         + sigma (g_i^{+} - b(t) / N))
//! ```
//!
//! With symmetric weights the mixing keeps the mean of the `s_i`, and
//! the correction `x_i^{+} - x_i` moves it with the mean of the
//! strategies, so `mean_i s_i = mean_i x_i` at every step from `s_i^0 =
//! x_i^0` on; a prediction shifts `s_i` by the strategy's change for the
//! same reason. The second tracker `g_i` follows the constraints' mean
//! load `(1/N) sum_j A_j x_j` the same way (from `g_i^0 = A_i x_i^0`, and
//! moved by `(A_i(t_k) - A_i(t_{k-1})) x_i` when the rows change with
//! time), so each multiplier ascends on the whole constraint's value,
//! not on its own share of it, while the multipliers agree by consensus.
//! At a fixed point the multipliers are equal, every `g_i` is the mean
//! load and `lambda (load - b / N) = 0` with both signs right: the
//! variational equilibrium's KKT conditions. One exchange per step,
//! `d + 2 m` numbers (`[s_i, lambda_i, g_i]`).

use super::{CorrectionRule, DualSettings, Neighbours, Reports, RuleEntry};
use crate::aggregative::AggregativeCost;

/// The multipliers' ascent step when `sigma` is not given
/// (docs/aggregative.md).
pub const DEFAULT_SIGMA: f64 = 0.1;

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
        let (sigma, zeta) = dual_steps(s.duals, model.multipliers());
        let rule = Tracking::new(model.cost(s.id), &x0, s.alpha, s.eps, sigma, zeta);
        (Box::new(rule), [x0.as_slice(), x0.as_slice()].concat())
    },
};

/// The dual steps `(sigma, zeta)` of a run's trackers (of its
/// [`DualSettings`], or of its spec) for a game of `multipliers` shared
/// constraints: the multipliers' consensus as the per-player scheme's
/// default (docs/constraints.md); the ascent step a constant: the derived
/// one of the per-player scheme is for its split, not this one. Without
/// multipliers `zeta` is never read, so the graph's spectrum is not
/// computed (a dense eigenvalue problem up to N = 2,000: seconds in every
/// process of a run).
pub(crate) fn dual_steps<'a>(run: impl Into<DualSettings<'a>>, multipliers: usize) -> (f64, f64) {
    let run = run.into();
    let sigma = run.sigma.unwrap_or(DEFAULT_SIGMA);
    let zeta = match (run.zeta, multipliers) {
        (Some(zeta), _) => zeta,
        (None, 0) => f64::NAN,
        (None, _) => 0.5 / run.graph.spectrum().1,
    };
    (sigma, zeta)
}

/// The aggregative tracker of one player. Its state is `[x_i, s_i]`, its
/// iterates `[s_i, lambda_i, g_i]`.
#[derive(Debug)]
pub struct Tracking {
    cost: AggregativeCost,
    d: usize,
    m: usize,
    alpha: f64,
    eps: f64,
    sigma: f64,
    zeta: f64,
    grad: Vec<f64>,
    /// The rows `A_i` (`m x d`) and `b / N` (`m`) at `rows_at`.
    a: Vec<f64>,
    b_share: Vec<f64>,
    rows_at: Option<u64>,
    /// The multipliers and the tracker of the constraints' mean load.
    lambda: Vec<f64>,
    g: Vec<f64>,
    next: Vec<f64>,
    /// Scratch: the neighbours' sums for `lambda` and `g`, and the rows
    /// of the instant before (no allocation per step).
    mix_l: Vec<f64>,
    mix_g: Vec<f64>,
    old_a: Vec<f64>,
    wire: Vec<f64>,
}

impl Tracking {
    /// The tracker over `cost` from the strategy `x0`, with the steps
    /// `alpha` (the trackers' mixing), `eps` (strategy), `sigma` (dual
    /// ascent) and `zeta` (the multipliers' consensus).
    pub fn new(
        cost: AggregativeCost,
        x0: &[f64],
        alpha: f64,
        eps: f64,
        sigma: f64,
        zeta: f64,
    ) -> Self {
        let (d, m) = (cost.dim(), cost.multipliers());
        let mut rule = Tracking {
            cost,
            d,
            m,
            alpha,
            eps,
            sigma,
            zeta,
            grad: vec![0.0; d],
            a: vec![0.0; m * d],
            b_share: vec![0.0; m],
            rows_at: None,
            lambda: vec![0.0; m],
            g: vec![0.0; m],
            next: vec![0.0; m],
            mix_l: vec![0.0; m],
            mix_g: vec![0.0; m],
            old_a: vec![0.0; m * d],
            wire: vec![0.0; d + 2 * m],
        };
        if m > 0 {
            rule.rows(0.0, x0);
            for k in 0..m {
                rule.g[k] = dot(&rule.a[k * d..(k + 1) * d], x0);
            }
        }
        rule
    }

    /// The rows at `t`; when they change, the load tracker moves by
    /// `(A(t) - A(before)) x` so that its mean stays the mean load.
    fn rows(&mut self, t: f64, x: &[f64]) {
        if self.rows_at == Some(t.to_bits()) {
            return;
        }
        let d = self.d;
        let moved = self.rows_at.is_some();
        self.old_a.copy_from_slice(&self.a);
        self.cost.shared_at(t, &mut self.a, &mut self.b_share);
        if moved {
            for k in 0..self.m {
                let (new, old) = (&self.a[k * d..(k + 1) * d], &self.old_a[k * d..(k + 1) * d]);
                self.g[k] += dot(new, x) - dot(old, x);
            }
        }
        self.rows_at = Some(t.to_bits());
    }
}

pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| p * q).sum()
}

impl CorrectionRule for Tracking {
    fn state_len(&self) -> usize {
        2 * self.d
    }

    fn iterate_len(&self) -> usize {
        self.d + 2 * self.m
    }

    fn step(&mut self, t: f64, x: &[f64], neighbours: &Neighbours<'_>, next: &mut [f64]) -> bool {
        let (d, m) = (self.d, self.m);
        let (own, s) = x.split_at(d);
        if m > 0 {
            self.rows(t, own);
        }
        let (own_next, s_next) = next.split_at_mut(d);
        self.cost.pseudo_gradient(t, own, s, &mut self.grad);
        for k in 0..m {
            for r in 0..d {
                self.grad[r] += self.a[k * d + r] * self.lambda[k];
            }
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
        if m > 0 {
            let own_next = &next[..d];
            // The neighbours' [s_j, lambda_j, g_j], in id order.
            let (mix_l, mix_g) = (&mut self.mix_l, &mut self.mix_g);
            mix_l.fill(0.0);
            mix_g.fill(0.0);
            for (w, y) in neighbours.present() {
                for k in 0..m {
                    mix_l[k] += w * (y[d + k] - self.lambda[k]);
                    mix_g[k] += w * (y[d + m + k] - self.g[k]);
                }
            }
            for k in 0..m {
                let row = &self.a[k * d..(k + 1) * d];
                let g = self.g[k] + self.alpha * mix_g[k] + dot(row, own_next) - dot(row, own);
                self.next[k] =
                    (self.lambda[k] + self.zeta * mix_l[k] + self.sigma * (g - self.b_share[k]))
                        .max(0.0);
                self.g[k] = g;
                finite &= g.is_finite() && self.next[k].is_finite();
            }
            std::mem::swap(&mut self.lambda, &mut self.next);
        }
        finite
    }

    fn iterate<'a>(&'a mut self, x: &'a [f64]) -> &'a [f64] {
        let (d, m) = (self.d, self.m);
        if m == 0 {
            return &x[d..];
        }
        self.wire[..d].copy_from_slice(&x[d..]);
        self.wire[d..d + m].copy_from_slice(&self.lambda);
        self.wire[d + m..].copy_from_slice(&self.g);
        &self.wire
    }

    fn predicted(&mut self, before: &[f64], x: &mut [f64]) {
        let (d, m) = (self.d, self.m);
        for r in 0..d {
            x[d + r] = before[d + r] + (x[r] - before[r]);
        }
        for k in 0..m {
            let row = &self.a[k * d..(k + 1) * d];
            self.g[k] += dot(row, &x[..d]) - dot(row, &before[..d]);
        }
    }

    fn multipliers(&self) -> &[f64] {
        &self.lambda
    }
}
