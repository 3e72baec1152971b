//! A player's receive buffers, one per neighbour, and what its
//! predictor sees of them ([`Received`]): below the predictor, which the
//! player runs.

use crate::ids::PlayerId;

/// How many correction steps ahead of this player a neighbour's iterate
/// is buffered. Lossless lockstep needs two (a neighbour is at most one step
/// ahead); past a deadline a neighbour can run further ahead, and an
/// iterate refused then costs the receiver a deadline of its own later.
pub const WINDOW: usize = 4;

/// Per-neighbour receive buffers.
#[derive(Clone, Debug)]
pub(super) struct Inbox {
    pub(super) id: PlayerId,
    pub(super) weight: f64,
    /// `WINDOW` buffers, indexed by the linear step index modulo `WINDOW`.
    pub(super) slots: [Vec<f64>; WINDOW],
    pub(super) filled: [bool; WINDOW],
    /// Per kind ([`CORRECTION`], [`PREDICTION`]): where the latest vector
    /// of that kind received is. It stays valid after the step that
    /// consumed it, so a step past its deadline can fall back on it; when
    /// the other kind reuses its slot, it is saved first.
    pub(super) latest: [Option<Latest>; 2],
    /// Saved latest vectors, per kind (allocated when first needed).
    pub(super) saved: [Vec<f64>; 2],
    /// The driver says this neighbour is gone: steps do not wait for it
    /// (they use its latest iterate) until it sends again.
    pub(super) absent: bool,
}

/// Kinds of exchanged vectors: correction iterates and prediction rounds'
/// shared vectors. A missing one is stood in for by the latest of its kind.
pub(super) const CORRECTION: usize = 0;
pub(super) const PREDICTION: usize = 1;

/// Where a neighbour's latest vector of one kind is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Latest {
    Slot(usize),
    Saved,
}

impl Inbox {
    /// The latest vector of `kind` received, if any.
    pub(super) fn latest(&self, kind: usize) -> Option<&[f64]> {
        match self.latest[kind]? {
            Latest::Slot(p) => Some(&self.slots[p]),
            Latest::Saved => Some(&self.saved[kind]),
        }
    }

    /// This step's vector (slot `parity`), or the latest of its kind.
    pub(super) fn this_or_latest(&self, parity: usize, kind: usize) -> Option<&[f64]> {
        match self.filled[parity] {
            true => Some(&self.slots[parity]),
            false => self.latest(kind),
        }
    }

    /// Stores a vector of `kind` in slot `parity`, saving the other kind's
    /// latest first if it lives there.
    pub(super) fn store(&mut self, parity: usize, kind: usize, x: &[f64]) {
        let other = 1 - kind;
        if self.latest[other] == Some(Latest::Slot(parity)) {
            let saved = &mut self.saved[other];
            saved.resize(x.len(), 0.0);
            saved.copy_from_slice(&self.slots[parity]);
            self.latest[other] = Some(Latest::Saved);
        }
        self.slots[parity].copy_from_slice(x);
        self.filled[parity] = true;
        self.latest[kind] = Some(Latest::Slot(parity));
    }
}

/// The neighbours' vectors of one prediction round, as a predictor sees
/// them ([`Predictor::round`](crate::predictor::Predictor::round)).
#[derive(Debug)]
pub struct Received<'a> {
    pub(super) inbox: &'a [Inbox],
    pub(super) parity: usize,
    pub(super) alpha: f64,
}

impl Received<'_> {
    /// Neighbour `j`'s vector of this round, or past a deadline the latest
    /// one received from it; `None` if never heard from (or not a neighbour).
    pub fn get(&self, j: PlayerId) -> Option<&[f64]> {
        let b = self.inbox.iter().find(|b| b.id == j)?;
        b.this_or_latest(self.parity, PREDICTION)
    }

    /// The neighbours' ids and consensus weights `a_ij`, in id order.
    pub fn neighbours(&self) -> impl Iterator<Item = (PlayerId, f64)> + '_ {
        self.inbox.iter().map(|b| (b.id, b.weight))
    }

    /// The consensus step on `own` into `out`: `own + alpha sum_j a_ij
    /// (y_j - own)`, as the correction step mixes. Returns whether the
    /// result is finite.
    pub fn mix(&self, own: &[f64], out: &mut [f64]) -> bool {
        consensus(self.inbox, self.alpha, self.parity, PREDICTION, own, out)
    }
}

#[cfg(test)]
impl Received<'static> {
    /// One neighbour `j` whose vector of this round is `x`, for tests.
    pub(crate) fn fake(j: PlayerId, x: &[f64]) -> Received<'static> {
        let inbox = Box::leak(Box::new([Inbox {
            id: j,
            weight: 1.0,
            slots: std::array::from_fn(|_| x.to_vec()),
            filled: [true; WINDOW],
            latest: [None, Some(Latest::Slot(0))],
            saved: [Vec::new(), Vec::new()],
            absent: false,
        }]));
        Received {
            inbox,
            parity: 0,
            alpha: 0.5,
        }
    }
}

/// The consensus step on `own` into `out`: `own + alpha sum_j a_ij (y_j -
/// own)` over the neighbours in id order, with each neighbour's vector of
/// this step (slot `parity`) or, past a deadline, the latest of its `kind`;
/// a neighbour never heard from contributes nothing. Returns whether the
/// result is finite.
pub(super) fn consensus(
    inbox: &[Inbox],
    alpha: f64,
    parity: usize,
    kind: usize,
    own: &[f64],
    out: &mut [f64],
) -> bool {
    // Indexed over slices cut to one length, so that the loops vectorise
    // (each entry is still its own sum, in the same order).
    out.fill(0.0);
    let len = out.len().min(own.len());
    let (out, own) = (&mut out[..len], &own[..len]);
    for b in inbox {
        let Some(y) = b.this_or_latest(parity, kind) else {
            continue;
        };
        let m = len.min(y.len());
        let (acc, y, xi) = (&mut out[..m], &y[..m], &own[..m]);
        let w = b.weight;
        for c in 0..m {
            acc[c] += w * (y[c] - xi[c]);
        }
    }
    for c in 0..len {
        out[c] = own[c] + alpha * out[c];
    }
    all_finite(out)
}

/// Whether every entry is finite; branch-free, so that it vectorises:
/// `v - v` is `+0.0` (all bits zero) for a finite `v` (in the default
/// rounding, the only one Rust runs in) and NaN for an
/// infinite or NaN one, and the bits are or-ed, which may be reordered
/// freely (a float sum may not).
#[allow(clippy::eq_op)] // `v - v` is the point: zero, or NaN
pub(crate) fn all_finite(x: &[f64]) -> bool {
    x.iter().fold(0u64, |bits, v| bits | (v - v).to_bits()) == 0
}
