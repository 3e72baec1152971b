//! What observers are shown of a completed tick.

use super::{Coordinator, Row};
use crate::ids::PlayerId;
use crate::player::rules::Reports;

impl Coordinator {
    /// What observers are shown of the tick of `row`, just completed:
    /// its errors, the lost players, whether it was degraded and, for 2-D
    /// games (a plane to draw), each player's own strategy as it reported
    /// it with `x*(t_k)`.
    pub fn snapshot(&self, row: &Row) -> crate::observe::Snapshot {
        let (own, target) = if self.shape.dim == 2 {
            let own = (0..self.shape.players)
                .flat_map(|i| self.own_of(i).iter().copied())
                .collect();
            (own, self.reference.clone())
        } else {
            (Vec::new(), Vec::new())
        };
        crate::observe::Snapshot {
            k: row.k,
            t: row.t,
            tracking_error: row.tracking_error,
            consensus_error: row.consensus_error,
            degraded: self.degraded.last() == Some(&row.k),
            lost: self.lost.iter().map(|p| p.0).collect(),
            own,
            target,
            sets: self.plane_sets(row.t),
            inputs: row
                .inputs
                .as_deref()
                .map(<[f64]>::to_vec)
                .unwrap_or_default(),
            aggregate: self.aggregate_view(),
        }
    }

    /// An aggregative game's aggregate, its trackers' spread and a sample
    /// of players, for watchers.
    fn aggregate_view(&self) -> Option<crate::observe::AggregateView> {
        if self.layout != Reports::OwnAndAggregate {
            return None;
        }
        let (n, d) = (self.shape.players, self.shape.dim);
        let inv = 1.0 / n as f64;
        let (mut mean, mut target) = (vec![0.0; d], vec![0.0; d]);
        for i in 0..n {
            let own = &self.reports[i * 2 * d..i * 2 * d + d];
            for c in 0..d {
                mean[c] += own[c];
                target[c] += self.reference[i * d + c];
            }
        }
        mean.iter_mut()
            .chain(target.iter_mut())
            .for_each(|v| *v *= inv);
        let spread = (0..n)
            .map(|i| {
                let s = &self.reports[i * 2 * d + d..(i + 1) * 2 * d];
                s.iter()
                    .zip(&mean)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
                    .sqrt()
            })
            .fold(0.0, f64::max);
        let k = n.min(crate::observe::AGGREGATE_SAMPLE);
        let sample: Vec<u32> = (0..k).map(|j| (j * n / k) as u32).collect();
        let own = sample
            .iter()
            .flat_map(|&i| {
                self.reports[i as usize * 2 * d..i as usize * 2 * d + d]
                    .iter()
                    .copied()
            })
            .collect();
        let star = sample
            .iter()
            .flat_map(|&i| {
                self.reference[i as usize * d..(i as usize + 1) * d]
                    .iter()
                    .copied()
            })
            .collect();
        Some(crate::observe::AggregateView {
            mean,
            target,
            spread,
            sample,
            own,
            star,
        })
    }

    /// A 2-D constrained game's local sets at `t`, for watchers.
    fn plane_sets(&self, t: f64) -> Vec<crate::observe::PlaneSet> {
        let Some(c) = self.constraints.as_ref().filter(|_| self.shape.dim == 2) else {
            return Vec::new();
        };
        let mut stack = Vec::new();
        let mut out = Vec::new();
        for i in 0..self.shape.players {
            let sets = c.local(PlayerId(i as u32));
            for s in sets.iter().take(crate::observe::MAX_SETS_PER_PLAYER) {
                out.extend(crate::observe::PlaneSet::of(i as u32, &s.at(t, &mut stack)));
            }
        }
        out
    }
}
