//! A tick's row: its tracking and consensus errors and its violation.

use std::sync::Arc;

use super::{Coordinator, Row, Tick};
use crate::ids::PlayerId;
use crate::player::rules::Reports;

impl Coordinator {
    pub(super) fn row(&mut self, tick: Tick) -> Row {
        if !self.reporting.full(tick.k) {
            return Row::unwritten(tick);
        }
        let (tracking, consensus) = match self.layout {
            Reports::FullEstimate => self.full_errors(),
            Reports::OwnAndAggregate => self.aggregate_errors(),
        };
        // A sum of squares past the largest number, of finite errors, is
        // taken again scaled by the largest (an x*(t) of 1e154 is a finite
        // error, not an infinite one); every other sum keeps its bits.
        let (tracking, consensus) = (
            match tracking.is_infinite() {
                true => self.rescaled(true),
                false => tracking.sqrt(),
            },
            match consensus.is_infinite() {
                true => self.rescaled(false),
                false => consensus.sqrt(),
            },
        );
        // (Reports of own strategies and aggregates are copied to `own` by
        // `aggregate_errors`, in its pass.)
        let full = self.layout == Reports::FullEstimate;
        if full && (self.constraints.is_some() || self.aggregative.is_some() || self.strategies) {
            for i in 0..self.shape.players {
                let b = self.shape.block(PlayerId(i as u32));
                let start = self.own_start(i);
                self.own[b].copy_from_slice(&self.reports[start..start + self.shape.dim]);
            }
        }
        let violation = match &self.aggregative {
            Some(m) => match self.solver.aggregative_violation(tick.t, &self.own) {
                Some(v) => v,
                None => m.violation(tick.t, &self.own, &mut self.aggregative_scratch),
            },
            None => self
                .constraints
                .as_ref()
                .map(|c| c.violation(tick.t, &self.own, &mut self.stack)),
        };
        let strategies = self.strategies.then(|| {
            let mut v = Vec::with_capacity(2 * self.shape.len());
            v.extend_from_slice(&self.reference);
            v.extend_from_slice(&self.own);
            Arc::from(v)
        });
        Row {
            k: tick.k,
            t: tick.t,
            tracking_error: tracking,
            consensus_error: consensus,
            violation,
            strategies,
            inputs: self.inputs.as_ref().map(|(game, n)| {
                let mut v = vec![0.0; *n];
                game.input_values(tick.t, &mut v);
                Arc::from(v)
            }),
            equilibrium_norm: Some(norm(&self.reference)),
            written: true,
        }
    }

    /// The squared errors of full estimates: `|x^i - x*|^2` and `|x^i -
    /// mean_j x^j|^2` summed over players and entries.
    fn full_errors(&mut self) -> (f64, f64) {
        let n = self.shape.len();
        // Sums in id order, then entry order: the same bits whatever the
        // driver. Indexed over slices of one length, so that the bounds
        // checks go.
        let mut tracking = 0.0;
        let (mean, reference) = (&mut self.mean[..n], &self.reference[..n]);
        mean.fill(0.0);
        for x in self.reports.chunks_exact(n) {
            for c in 0..n {
                mean[c] += x[c];
                let e = x[c] - reference[c];
                tracking += e * e;
            }
        }
        let inv = 1.0 / self.shape.players as f64;
        mean.iter_mut().for_each(|m| *m *= inv);
        let mut consensus = 0.0;
        for x in self.reports.chunks_exact(n) {
            for c in 0..n {
                let e = x[c] - mean[c];
                consensus += e * e;
            }
        }
        (tracking, consensus)
    }

    /// The squared errors of `[x_i, s_i]` reports (docs/aggregative.md):
    /// `sum_i |x_i - x*_i|^2` over the own strategies, and `sum_i |s_i -
    /// s(x)|^2`, the trackers' distance from the mean of the reported
    /// strategies.
    fn aggregate_errors(&mut self) -> (f64, f64) {
        let d = self.shape.dim;
        let inv = 1.0 / self.shape.players as f64;
        let mut tracking = 0.0;
        let mean = &mut self.mean[..d];
        mean.fill(0.0);
        if d == 1 {
            // The same sums on slices of one length (and the own strategies
            // copied out in the same pass).
            let n = self.shape.players;
            let (reports, star, own) = (
                &self.reports[..2 * n],
                &self.reference[..n],
                &mut self.own[..n],
            );
            for i in 0..n {
                let x = reports[2 * i];
                mean[0] += x;
                let e = x - star[i];
                tracking += e * e;
                own[i] = x;
            }
        } else {
            let own = self.own.chunks_exact_mut(d);
            for (i, (r, o)) in self.reports.chunks_exact(2 * d).zip(own).enumerate() {
                let star = &self.reference[i * d..(i + 1) * d];
                for c in 0..d {
                    mean[c] += r[c];
                    let e = r[c] - star[c];
                    tracking += e * e;
                }
                o.copy_from_slice(&r[..d]);
            }
        }
        mean.iter_mut().for_each(|m| *m *= inv);
        let mut consensus = 0.0;
        for r in self.reports.chunks_exact(2 * d) {
            for c in 0..d {
                let e = r[d + c] - mean[c];
                consensus += e * e;
            }
        }
        (tracking, consensus)
    }

    /// The tracking (`true`) or consensus error's norm, scaled by its
    /// largest entry so that the squares cannot overflow: `m sqrt(sum_j
    /// (e_j / m)^2)` (after [`Coordinator::full_errors`] or
    /// [`Coordinator::aggregate_errors`], whose mean it reads).
    fn rescaled(&self, tracking: bool) -> f64 {
        let mut errors: Vec<f64> = Vec::new();
        match self.layout {
            Reports::FullEstimate => {
                let n = self.shape.len();
                let centre = match tracking {
                    true => &self.reference[..n],
                    false => &self.mean[..n],
                };
                for x in self.reports.chunks_exact(n) {
                    errors.extend(x.iter().zip(centre).map(|(a, b)| a - b));
                }
            }
            Reports::OwnAndAggregate => {
                let d = self.shape.dim;
                for (i, r) in self.reports.chunks_exact(2 * d).enumerate() {
                    for c in 0..d {
                        errors.push(match tracking {
                            true => r[c] - self.reference[i * d + c],
                            false => r[d + c] - self.mean[c],
                        });
                    }
                }
            }
        }
        let m = errors.iter().fold(0.0f64, |a, e| a.max(e.abs()));
        if !(m.is_finite() && m > 0.0) {
            return m;
        }
        m * errors.iter().map(|e| (e / m) * (e / m)).sum::<f64>().sqrt()
    }

    /// Where player `i`'s own strategy starts in the reports.
    fn own_start(&self, i: usize) -> usize {
        match self.layout {
            Reports::FullEstimate => i * self.report_len + i * self.shape.dim,
            Reports::OwnAndAggregate => i * self.report_len,
        }
    }

    /// Player `i`'s own strategy as it last reported it.
    pub(super) fn own_of(&self, i: usize) -> &[f64] {
        let start = self.own_start(i);
        &self.reports[start..start + self.shape.dim]
    }
}

/// `|v|`, scaled by its largest entry when the plain sum of squares
/// overflows (as [`Coordinator::rescaled`] does for the errors): finite
/// whenever the entries are.
fn norm(v: &[f64]) -> f64 {
    let squares: f64 = v.iter().map(|a| a * a).sum();
    if squares.is_finite() {
        return squares.sqrt();
    }
    let m = v.iter().fold(0.0f64, |a, e| a.max(e.abs()));
    if !m.is_finite() {
        return m;
    }
    m * v.iter().map(|e| (e / m) * (e / m)).sum::<f64>().sqrt()
}
