//! What an observer of a run sees: what the coordinator publishes.
//!
//! The coordinator hands observers a [`Snapshot`] of every completed tick
//! (errors, lost players and, for 2-D games, each player's own strategy as
//! it reported it with `x*(t_k)`) and, a few times a second, a
//! [`RunStatus`] (settings, readiness, drops, missed deadlines); a driver
//! turns what it receives into [`Observation`]s. The watcher's view built
//! from them (thinning, trails, the page's JSON) is `nashtrack-watch`'s.

use serde::{Deserialize, Serialize};

/// The tracking error over the last half of a run (ticks `k >= ticks / 2`):
/// its running mean and its maximum, as a run's summary gives them. One
/// definition for the binary's summary and the Python package's, so both
/// have the same bits.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TailError {
    from: u64,
    n: u64,
    mean: f64,
    max: f64,
}

impl TailError {
    /// For a run of `ticks` ticks.
    pub fn new(ticks: u64) -> Self {
        TailError {
            from: ticks / 2,
            ..Default::default()
        }
    }

    /// The first tick of the tail.
    pub fn from(&self) -> u64 {
        self.from
    }

    /// Takes the tracking error `e` of tick `k` (written rows only).
    pub fn add(&mut self, k: u64, e: f64) {
        if k < self.from {
            return;
        }
        self.max = self.max.max(e);
        self.n += 1;
        // Once an error has overflowed to infinity (finite estimates, far
        // too large steps) the mean is infinite: the update would take
        // inf - inf.
        if self.mean.is_finite() || e.is_nan() {
            self.mean += (e - self.mean) / self.n as f64;
        }
    }

    /// The mean and the maximum, once a row of the tail is in.
    pub fn mean_max(&self) -> Option<(f64, f64)> {
        (self.n > 0).then_some((self.mean, self.max))
    }
}

/// One completed tick, as the coordinator publishes it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// The tick.
    pub k: u64,
    /// Its instant.
    pub t: f64,
    /// The tracking error.
    pub tracking_error: f64,
    /// The consensus error.
    pub consensus_error: f64,
    /// Completed without every report.
    pub degraded: bool,
    /// Players lost (not reporting) at this tick, in id order.
    pub lost: Vec<u32>,
    /// 2-D games: player `i`'s own strategy as it reported it, at `2i`,
    /// `2i + 1`; empty for other games.
    pub own: Vec<f64>,
    /// 2-D games: `x*(t_k)`, player `i`'s block at `2i`, `2i + 1`.
    pub target: Vec<f64>,
    /// 2-D constrained games: every player's local sets at `t_k`.
    pub sets: Vec<PlaneSet>,
    /// A game with inputs: their values at this tick, in the order of
    /// [`RunStatus::inputs`] (docs/inputs.md).
    pub inputs: Vec<f64>,
    /// Aggregative games: the aggregate and a sample of players, not
    /// every player's curve (docs/aggregative.md).
    pub aggregate: Option<AggregateView>,
}

/// Players an [`AggregateView`] samples at most.
pub const AGGREGATE_SAMPLE: usize = 8;

/// What a watcher sees of an aggregative game at one tick.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AggregateView {
    /// The aggregate of the reported strategies, `s(x) = (1/N) sum_i
    /// x_i` (`d`).
    pub mean: Vec<f64>,
    /// The equilibrium's aggregate `s(x*(t_k))` (`d`).
    pub target: Vec<f64>,
    /// The trackers' largest distance from `s(x)`: `max_i |s_i - s(x)|`.
    pub spread: f64,
    /// Up to [`AGGREGATE_SAMPLE`] players, evenly spaced over the ids.
    pub sample: Vec<u32>,
    /// Their own strategies (`d` each) and `x*` blocks (`d` each).
    pub own: Vec<f64>,
    /// Their blocks of `x*(t_k)`.
    pub star: Vec<f64>,
}

impl AggregateView {
    /// Whether its numbers fit a run of `players` players of dimension
    /// `d` (`None` when not known yet) and are finite.
    pub fn is_sane(&self, players: Option<usize>) -> bool {
        let d = self.mean.len();
        let n = players.unwrap_or(usize::MAX);
        d > 0
            && self.target.len() == d
            && self.sample.len() <= AGGREGATE_SAMPLE
            && self.sample.iter().all(|&i| (i as usize) < n)
            && self.own.len() == d * self.sample.len()
            && self.star.len() == d * self.sample.len()
            && self.spread >= 0.0
            && self
                .mean
                .iter()
                .chain(&self.target)
                .chain(&self.own)
                .chain(&self.star)
                .chain(std::iter::once(&self.spread))
                .all(|v| v.is_finite())
    }
}

/// One player's local set in the plane, at one instant (what the watch
/// page draws).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum PlaneSet {
    /// `lo <= x <= hi`; `None` for an open side.
    Box {
        /// The player.
        player: u32,
        /// Lower bounds.
        lo: [Option<f64>; 2],
        /// Upper bounds.
        hi: [Option<f64>; 2],
    },
    /// `|x - c| <= r`.
    Ball {
        /// The player.
        player: u32,
        /// Centre.
        c: [f64; 2],
        /// Radius.
        r: f64,
    },
    /// `a . x <= b`.
    Half {
        /// The player.
        player: u32,
        /// Normal.
        a: [f64; 2],
        /// Offset.
        b: f64,
    },
}

impl PlaneSet {
    /// Player `player`'s set `set` in the plane.
    pub fn of(player: u32, set: &crate::constraints::SetAt) -> Option<PlaneSet> {
        use crate::constraints::SetAt;
        let two = |v: &[f64]| (v.len() == 2).then(|| [v[0], v[1]]);
        let bound = |v: f64| v.is_finite().then_some(v);
        Some(match set {
            SetAt::Box { lo, hi } => PlaneSet::Box {
                player,
                lo: two(lo)?.map(bound),
                hi: two(hi)?.map(bound),
            },
            SetAt::Ball { c, r } => PlaneSet::Ball {
                player,
                c: two(c)?,
                r: *r,
            },
            SetAt::Half { a, b } => PlaneSet::Half {
                player,
                a: two(a)?,
                b: *b,
            },
        })
    }

    /// The player whose set it is.
    pub fn player(&self) -> u32 {
        match self {
            PlaneSet::Box { player, .. }
            | PlaneSet::Ball { player, .. }
            | PlaneSet::Half { player, .. } => *player,
        }
    }

    /// Every number finite, a positive radius, a nonzero normal (a
    /// watcher refuses a set that is not).
    pub fn is_sane(&self) -> bool {
        let fin = |v: &[f64]| v.iter().all(|x| x.is_finite());
        match self {
            PlaneSet::Box { lo, hi, .. } => {
                lo.iter().chain(hi).all(|v| v.is_none_or(|x| x.is_finite()))
            }
            PlaneSet::Ball { c, r, .. } => fin(c) && r.is_finite() && *r > 0.0,
            PlaneSet::Half { a, b, .. } => fin(a) && b.is_finite() && (a[0] != 0.0 || a[1] != 0.0),
        }
    }
}

/// A snapshot carries at most this many sets per player of the run (in
/// all: this times `N`).
pub const MAX_SETS_PER_PLAYER: usize = 16;

/// How a run is going, as the coordinator publishes it a few times a second.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunStatus {
    /// `N`.
    pub players: u32,
    /// `d`.
    pub dim: u32,
    /// Ticks after tick 0.
    pub ticks: u64,
    /// The sampling period.
    pub h: f64,
    /// Exchanges per tick (prediction rounds plus correction steps).
    pub steps: u32,
    /// Ticks paced in real time.
    pub realtime: bool,
    /// The game's description.
    pub game: String,
    /// The run's settings as a run file (TOML).
    pub settings: String,
    /// Players ready (start-up).
    pub ready: u32,
    /// Tick 0 has gone out.
    pub started: bool,
    /// Rows completed.
    pub rows: u64,
    /// Real time: ticks whose reports were late.
    pub missed_deadlines: u64,
    /// Ticks completed without every report.
    pub degraded_ticks: u64,
    /// Messages the coordinator dropped.
    pub coordinator_drops: u64,
    /// Messages each player says it dropped.
    pub player_drops: Vec<u64>,
    /// Players lost now.
    pub lost: Vec<u32>,
    /// The names of the game's inputs (docs/inputs.md).
    pub inputs: Vec<String>,
}

/// The most inputs a watcher shows.
pub const MAX_INPUTS: usize = 64;

/// What a watcher observes.
#[derive(Clone, Debug, PartialEq)]
pub enum Observation {
    /// Completed ticks, in order.
    Rows(Vec<Snapshot>),
    /// The run's status.
    Status(RunStatus),
    /// The run ended (`ok`) or was aborted, and why.
    Stop {
        /// Whether it completed.
        ok: bool,
        /// Why it stopped.
        reason: String,
    },
    /// The coordinator's liveliness token came (`true`) or went.
    Coordinator(bool),
}

#[cfg(test)]
mod tail_tests {
    use super::TailError;

    /// The mean is exact before, and infinite (not NaN) once an error has
    /// overflowed; ticks before the tail count for nothing.
    #[test]
    fn the_tail_mean_of_an_overflowed_error_is_infinite() {
        let mut t = TailError::new(4);
        assert_eq!(t.mean_max(), None);
        for (k, e) in [(0, 9.0), (1, 9.0), (2, 1.0), (3, 3.0)] {
            t.add(k, e);
        }
        assert_eq!(t.mean_max(), Some((2.0, 3.0)));
        for (k, e) in [(4, f64::INFINITY), (5, f64::INFINITY), (6, 5.0)] {
            t.add(k, e);
            assert_eq!(
                t.mean_max(),
                Some((f64::INFINITY, f64::INFINITY)),
                "tick {k}"
            );
        }
    }
}
