//! Prediction step (eq. `yuce`, and the rules that compete with it) behind
//! one small interface.

use std::fmt::Debug;
use std::ops::Range;

use crate::game::PlayerCost;
use crate::graph::Graph;
use crate::ids::{PlayerId, Shape};
pub use crate::player::inbox::Received;

/// The last few corrected iterates `x_k, x_{k-1}, ...` of one player, in a
/// fixed-capacity ring so a run of any length keeps `O(memory)` vectors.
#[derive(Clone, Debug)]
pub struct History {
    len: usize,
    capacity: usize,
    /// `capacity` vectors of `len` entries, flattened.
    data: Vec<f64>,
    /// Slot of the newest vector.
    head: usize,
    /// How many vectors have been pushed in total (saturates at capacity).
    filled: usize,
}

impl History {
    /// Room for `capacity >= 1` vectors of `len` entries.
    pub fn new(len: usize, capacity: usize) -> Self {
        let capacity = capacity.max(1);
        History {
            len,
            capacity,
            data: vec![0.0; len * capacity],
            head: capacity - 1,
            filled: 0,
        }
    }

    /// Records the newest corrected iterate.
    pub fn push(&mut self, x: &[f64]) {
        self.head = match self.head + 1 == self.capacity {
            true => 0,
            false => self.head + 1,
        };
        self.data[self.head * self.len..(self.head + 1) * self.len].copy_from_slice(x);
        self.filled = (self.filled + 1).min(self.capacity);
    }

    /// The iterate `age` steps back (`0` is the newest), if still held.
    pub fn get(&self, age: usize) -> Option<&[f64]> {
        if age >= self.filled {
            return None;
        }
        // `age < filled <= capacity`: one wrap at most, and no division.
        let slot = match self.head >= age {
            true => self.head - age,
            false => self.head + self.capacity - age,
        };
        Some(&self.data[slot * self.len..(slot + 1) * self.len])
    }

    /// Forgets everything (used when a player rejoins from a recovered estimate).
    pub fn clear(&mut self) {
        self.filled = 0;
    }
}

/// What a prediction round may read: the player's own cost, evaluated at
/// its latest corrected iterate `x_{k-1}` and instant `t_{k-1}`.
#[derive(Clone, Debug)]
pub struct RoundInput<'a> {
    /// The player's own cost, and nothing else.
    pub cost: &'a dyn PlayerCost,
    /// The player's own block inside an estimate vector.
    pub block: Range<usize>,
    /// `t_{k-1}`, the instant of `x`.
    pub t: f64,
    /// `x^i_{k-1}`, the latest corrected iterate (`N * d` entries).
    pub x: &'a [f64],
}

/// A rule producing `x_{k|k-1}` from what a player knows.
///
/// A rule that reads only the player's history ([`Hold`], [`QStep`],
/// [`Damped`]) has `rounds() == 0`. A rule that needs its neighbours
/// ([`VelocityTracker`]) exchanges a vector of its own ([`Predictor::shared`])
/// in `rounds()` rounds per tick before the correction: each round the
/// player sends `shared()` to its neighbours and hands what they sent to
/// [`Predictor::round`]. Those rounds are the neighbour exchanges the
/// predictor adds to each tick.
pub trait Predictor: Send + Debug {
    /// How many past iterates (the newest included) the rule reads, which is
    /// the capacity the player gives its [`History`].
    fn memory(&self) -> usize;

    /// Neighbour exchanges the rule adds to every tick.
    fn rounds(&self) -> u32 {
        0
    }

    /// The vector exchanged in prediction rounds (`N * d` entries; empty
    /// for rules with no rounds).
    fn shared(&self) -> &[f64] {
        &[]
    }

    /// A tick's prediction begins (before round 0's [`Predictor::shared`]
    /// is sent). `history.get(0)` is `input.x`.
    fn begin(&mut self, _input: &RoundInput<'_>, _history: &History) {}

    /// One prediction round: every neighbour's [`Predictor::shared`] of
    /// this round is in `received` (past a deadline, the latest one, or
    /// none); the rule updates its own shared vector from them and its own
    /// cost. [`Received::mix`] is the consensus step, for rules that want it.
    fn round(&mut self, _input: &RoundInput<'_>, _received: &Received<'_>) {}

    /// Writes `x_{k|k-1}` into `out`, after [`Predictor::begin`] and the
    /// rounds. `history.get(0)` is `x_{k-1}` and is always present.
    fn predict(&self, history: &History, out: &mut [f64]);

    /// The tick's prediction is made (called after [`Predictor::predict`]).
    fn finish(&mut self) {}

    /// Forgets what the rule learnt (a player rejoining a run from a
    /// recovered estimate starts its history again).
    fn reset(&mut self) {}
}

/// The no-predictor baseline: `x_{k+1|k} = x_k`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Hold;

impl Predictor for Hold {
    fn memory(&self) -> usize {
        1
    }

    fn predict(&self, history: &History, out: &mut [f64]) {
        if let Some(x) = history.get(0) {
            out.copy_from_slice(x);
        }
    }
}

/// DPCA's `q`-step interpolation (eq. `yuce`):
/// `x_{k+1|k} = x_k` while `k < q`, then `(q+1)/q x_k - 1/q x_{k-q}`.
#[derive(Clone, Copy, Debug)]
pub struct QStep {
    q: usize,
    /// `(q+1)/q` and `1/q`, computed once so every driver uses the same bits.
    ahead: f64,
    behind: f64,
}

impl QStep {
    /// `q >= 1`; the caller validates it.
    pub fn new(q: usize) -> Self {
        QStep::damped(q, 1.0)
    }

    /// `x_k + beta/q (x_k - x_{k-q})`: eq. `yuce` with its velocity
    /// estimate scaled by `beta` (`beta = 1` is eq. `yuce`).
    fn damped(q: usize, beta: f64) -> Self {
        let qf = q.max(1) as f64;
        let (ahead, behind) = if beta == 1.0 {
            ((qf + 1.0) / qf, 1.0 / qf)
        } else {
            (1.0 + beta / qf, beta / qf)
        };
        QStep {
            q: q.max(1),
            ahead,
            behind,
        }
    }
}

impl Predictor for QStep {
    fn memory(&self) -> usize {
        self.q + 1
    }

    fn predict(&self, history: &History, out: &mut [f64]) {
        let Some(now) = history.get(0) else { return };
        match history.get(self.q) {
            Some(old) => {
                for ((o, a), b) in out.iter_mut().zip(now).zip(old) {
                    *o = self.ahead * a - self.behind * b;
                }
            }
            None => out.copy_from_slice(now),
        }
    }
}

/// Eq. `yuce` with a damped velocity: `x_{k+1|k} = x_k + beta/q (x_k -
/// x_{k-q})`, `0 < beta <= 1`. The corrected iterates lag the equilibrium,
/// so their difference over-shoots when the equilibrium turns; a `beta`
/// below one trades some lag for less over-shoot. No exchanges.
#[derive(Clone, Copy, Debug)]
pub struct Damped(QStep);

impl Damped {
    /// `q >= 1`, `0 < beta <= 1`; the caller validates them.
    pub fn new(q: usize, beta: f64) -> Self {
        Damped(QStep::damped(q, beta))
    }
}

impl Predictor for Damped {
    fn memory(&self) -> usize {
        self.0.memory()
    }

    fn predict(&self, history: &History, out: &mut [f64]) {
        self.0.predict(history, out)
    }
}

/// What building a player's predictor may read: public settings and the
/// graph, nothing of any cost.
#[derive(Clone, Copy, Debug)]
pub struct PredictorSetup<'a> {
    /// The shape of the estimates.
    pub shape: Shape,
    /// The player the predictor is for.
    pub id: PlayerId,
    /// The communication graph (public).
    pub graph: &'a Graph,
    /// DPCA's interpolation depth.
    pub q: usize,
    /// Sampling period.
    pub h: f64,
    /// Gradient step of the correction.
    pub eps: f64,
}

mod registry;
mod velocity;

pub use registry::{
    allowed, catalogue, Param, PredictorEntry, PredictorKind, MAX_ROUNDS, REGISTRY,
};
pub use velocity::VelocityTracker;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn history_keeps_the_last_capacity_vectors() {
        let mut h = History::new(2, 3);
        assert!(h.get(0).is_none());
        for k in 0..5 {
            h.push(&[k as f64, -(k as f64)]);
        }
        assert_eq!(h.get(0), Some(&[4.0, -4.0][..]));
        assert_eq!(h.get(2), Some(&[2.0, -2.0][..]));
        assert_eq!(h.get(3), None);
    }

    #[test]
    fn qstep_holds_until_k_reaches_q_then_extrapolates() {
        // q = 2: x_{k+1|k} = x_k for k < 2, then 3/2 x_k - 1/2 x_{k-2}.
        let p = QStep::new(2);
        let mut h = History::new(1, p.memory());
        let mut out = [0.0];
        h.push(&[1.0]); // x_0
        p.predict(&h, &mut out);
        assert_eq!(out, [1.0]);
        h.push(&[2.0]); // x_1
        p.predict(&h, &mut out);
        assert_eq!(out, [2.0]);
        h.push(&[4.0]); // x_2: now k = 2 = q
        p.predict(&h, &mut out);
        assert_eq!(out, [1.5 * 4.0 - 0.5 * 1.0]);
        h.push(&[5.0]); // x_3
        p.predict(&h, &mut out);
        assert_eq!(out, [1.5 * 5.0 - 0.5 * 2.0]);
    }

    #[test]
    fn qstep_is_exact_on_linear_trajectories() {
        // x_k = 3 + 0.25 k is predicted exactly once k >= q.
        let q = 4;
        let p = QStep::new(q);
        let mut h = History::new(1, p.memory());
        let mut out = [0.0];
        for k in 0..20 {
            h.push(&[3.0 + 0.25 * k as f64]);
            p.predict(&h, &mut out);
            if k >= q {
                assert!((out[0] - (3.0 + 0.25 * (k + 1) as f64)).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn damped_scales_the_velocity_by_beta() {
        // q = 1, beta = 0.5: x_k + 0.5 (x_k - x_{k-1}).
        let p = Damped::new(1, 0.5);
        let mut h = History::new(1, p.memory());
        let mut out = [0.0];
        h.push(&[1.0]);
        p.predict(&h, &mut out);
        assert_eq!(out, [1.0]);
        h.push(&[3.0]);
        p.predict(&h, &mut out);
        assert_eq!(out, [3.0 + 0.5 * 2.0]);
    }

    #[test]
    fn hold_repeats_the_latest() {
        let mut h = History::new(2, Hold.memory());
        h.push(&[1.0, 2.0]);
        h.push(&[3.0, 4.0]);
        let mut out = [0.0; 2];
        Hold.predict(&h, &mut out);
        assert_eq!(out, [3.0, 4.0]);
    }
}
