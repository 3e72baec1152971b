//! A player's receive buffers, one per neighbour.

use super::WINDOW;
use crate::ids::PlayerId;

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
