//! Prediction step (eq. `yuce`) behind one small interface.

use std::fmt::Debug;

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
        self.head = (self.head + 1) % self.capacity;
        self.data[self.head * self.len..(self.head + 1) * self.len].copy_from_slice(x);
        self.filled = (self.filled + 1).min(self.capacity);
    }

    /// The iterate `age` steps back (`0` is the newest), if still held.
    pub fn get(&self, age: usize) -> Option<&[f64]> {
        if age >= self.filled {
            return None;
        }
        let slot = (self.head + self.capacity - age) % self.capacity;
        Some(&self.data[slot * self.len..(slot + 1) * self.len])
    }

    /// Forgets everything (used when a player rejoins from a recovered estimate).
    pub fn clear(&mut self) {
        self.filled = 0;
    }
}

/// A rule producing `x_{k+1|k}` from the history of corrected iterates.
pub trait Predictor: Send + Debug {
    /// How many past iterates (the newest included) the rule reads, which is
    /// the capacity the player gives its [`History`].
    fn memory(&self) -> usize;

    /// Writes `x_{k+1|k}` into `out`. `history.get(0)` is `x_k` and is
    /// always present.
    fn predict(&self, history: &History, out: &mut [f64]);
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
        let qf = q.max(1) as f64;
        QStep {
            q: q.max(1),
            ahead: (qf + 1.0) / qf,
            behind: 1.0 / qf,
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

/// Which predictor to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PredictorKind {
    /// `none`: the no-predictor baseline.
    None,
    /// `dpca`: eq. `yuce` with the run's `q`.
    Dpca,
}

impl PredictorKind {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "none" => Some(PredictorKind::None),
            "dpca" => Some(PredictorKind::Dpca),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            PredictorKind::None => "none",
            PredictorKind::Dpca => "dpca",
        }
    }

    pub fn build(self, q: usize) -> Box<dyn Predictor> {
        match self {
            PredictorKind::None => Box::new(Hold),
            PredictorKind::Dpca => Box::new(QStep::new(q)),
        }
    }
}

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
    fn hold_repeats_the_latest() {
        let mut h = History::new(2, Hold.memory());
        h.push(&[1.0, 2.0]);
        h.push(&[3.0, 4.0]);
        let mut out = [0.0; 2];
        Hold.predict(&h, &mut out);
        assert_eq!(out, [3.0, 4.0]);
    }
}
