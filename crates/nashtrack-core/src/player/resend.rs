//! Answering a repeated tick ([`Player::resending`]): the last two
//! iterates a player sent, kept to go out again, and the poll that
//! hands them out before the state machine's next message.

use super::{Player, Transmit};

/// The last two iterates a player sent, and what of them is queued to go
/// out again ([`Player::resending`]).
#[derive(Debug, Default)]
pub(super) struct Resend {
    kept: [Kept; 2],
    /// The slot the next iterate sent goes in (the other holds the newest).
    next: usize,
    /// The report of this tick goes out again first.
    report: Option<u64>,
    /// How many kept iterates are still to go out again, oldest first.
    queued: usize,
    /// Times the coordinator repeated a tick to this player.
    pub(super) asked: u64,
    /// The latest tick repeated.
    pub(super) tick: Option<u64>,
}

/// One iterate as it went out.
#[derive(Debug, Default)]
struct Kept {
    valid: bool,
    k: u64,
    s: u32,
    x: Vec<f64>,
}

/// What [`Player::poll_transmit`] hands out, without the borrow.
enum Sending {
    Iterate(usize),
    Report(u64),
    Diverged(u64, u32),
}

impl Player {
    /// Makes the player answer a repeated tick (docs/protocol.md,
    /// "Repeats"): it keeps a copy of the last two iterates it sent, and
    /// when the coordinator sends the tick it is on (or has just reported)
    /// again, because a report is overdue, it sends its report of that tick
    /// (if made) and those two iterates again. Over a lossless link nothing
    /// is repeated; a message lost while routers were still computing their
    /// routes is then repeated instead of stalling the run. The simulator,
    /// which loses nothing it does not mean to, leaves this off.
    pub fn resending(mut self) -> Self {
        self.resend = Some(Box::default());
        self
    }

    /// Times the coordinator repeated a tick to this player (each answered
    /// by sending its latest messages again).
    pub fn repeats_asked(&self) -> u64 {
        self.resend.as_ref().map_or(0, |r| r.asked)
    }

    /// The coordinator repeated tick `k`: queue the report of `k` (when
    /// `reported`) and the kept iterates.
    pub(super) fn repeat(&mut self, k: u64, reported: bool) {
        if let Some(r) = self.resend.as_deref_mut() {
            r.asked += 1;
            r.tick = Some(k);
            r.report = reported.then_some(k);
            r.queued = 2;
        }
    }

    /// The next message to send, advancing the correction whenever every
    /// neighbour's iterate for the current step is in. A repeated tick's
    /// messages ([`Player::resending`]) go first.
    pub fn poll_transmit(&mut self) -> Option<Transmit<'_>> {
        let Some(mut r) = self.resend.take() else {
            return self.next_transmit();
        };
        let sending = if let Some(k) = r.report.take() {
            Some(Sending::Report(k))
        } else if r.queued > 0 {
            // Oldest first: the slot the next iterate would overwrite.
            let slot = if r.queued == 2 { r.next } else { 1 - r.next };
            r.queued -= 1;
            match r.kept[slot].valid {
                true => Some(Sending::Iterate(slot)),
                false => None,
            }
        } else {
            None
        };
        let sending = match sending {
            Some(s) => Some(s),
            // Nothing (more) to repeat: the state machine's next message,
            // an iterate kept as it goes out.
            None if r.queued > 0 => None,
            None => match self.next_transmit() {
                None => None,
                Some(Transmit::Iterate { k, s, x }) => {
                    let slot = r.next;
                    let kept = &mut r.kept[slot];
                    kept.valid = true;
                    kept.k = k;
                    kept.s = s;
                    kept.x.clear();
                    kept.x.extend_from_slice(x);
                    r.next = 1 - slot;
                    Some(Sending::Iterate(slot))
                }
                Some(Transmit::Report { k, .. }) => Some(Sending::Report(k)),
                Some(Transmit::Diverged { k, s }) => Some(Sending::Diverged(k, s)),
            },
        };
        let more = r.queued > 0;
        if sending.is_none() && more {
            // A kept slot still empty was skipped: look again.
            self.resend = Some(r);
            return self.poll_transmit();
        }
        self.resend = Some(r);
        match sending {
            Some(Sending::Iterate(slot)) => {
                let kept = &self.resend.as_ref()?.kept[slot];
                Some(Transmit::Iterate {
                    k: kept.k,
                    s: kept.s,
                    x: &kept.x,
                })
            }
            Some(Sending::Report(k)) => Some(Transmit::Report {
                k,
                x: self.report_of(k),
            }),
            Some(Sending::Diverged(k, s)) => Some(Transmit::Diverged { k, s }),
            None => None,
        }
    }
}
