//! The host's report: its seats' reports of a tick, held for each other
//! and sent together.

use std::time::Duration;

use super::{HostCommand, HostSession};
use crate::drops::Drops;
use crate::PlayerId;

/// What one seat tells the coordinator: one item of a host's report
/// ([`HostCommand::Report`]).
#[derive(Clone, Debug, PartialEq)]
pub enum SeatReport {
    /// The seat's report of tick `k`, with its drop counts so far.
    Estimate {
        /// The seat's player.
        player: PlayerId,
        /// The tick.
        k: u64,
        /// The corrected estimate.
        x: Vec<f64>,
        /// What the seat dropped, by reason.
        dropped: Drops,
    },
    /// The seat's estimate diverged at tick `k`, step `s`.
    Diverged {
        /// The seat's player.
        player: PlayerId,
        /// The tick.
        k: u64,
        /// The step.
        s: u32,
    },
}

impl SeatReport {
    /// The seat's player.
    pub fn player(&self) -> PlayerId {
        match self {
            SeatReport::Estimate { player, .. } | SeatReport::Diverged { player, .. } => *player,
        }
    }

    /// The words it takes in a batch: its vector's entries and
    /// [`REPORT_ITEM_WORDS`] for the rest.
    fn words(&self) -> usize {
        match self {
            SeatReport::Estimate { x, .. } => x.len() + REPORT_ITEM_WORDS,
            SeatReport::Diverged { .. } => REPORT_ITEM_WORDS,
        }
    }
}

/// At most this many words (8-byte units) in one report message: a host
/// of thousands of seats of a full-estimate game splits its reports of a
/// tick into messages of this size (the wire caps one message at 8 MiB).
/// A single seat's report always goes, whatever its size.
pub const MAX_REPORT_WORDS: usize = 1 << 19;

/// What one report item costs besides its vector, in words: its player,
/// tick, step, tags and drop counts (at most 10 bytes per reason), with
/// room to spare.
pub const REPORT_ITEM_WORDS: usize = 64;

/// How long seats' reports of a tick wait for the host's other seats on
/// that tick before they go anyway: in a lockstep run the last seat to
/// report sends them all at once, well before this; only a seat held up
/// (a lost message, a lost neighbour) makes the others' go on their own.
pub const REPORT_HOLD: Duration = Duration::from_millis(50);

impl HostSession {
    /// Sends the seats' reports waiting, unless (`force` aside) some seat
    /// is still on the tick of one of them: the host's reports of a tick
    /// go in one message.
    pub(super) fn flush_reports(&mut self, force: bool) {
        if self.reports.is_empty() || (!force && self.holding()) {
            return;
        }
        self.held_since = None;
        let mut batch = Vec::new();
        let mut words = 0;
        for r in std::mem::take(&mut self.reports) {
            if !batch.is_empty() && words + r.words() > MAX_REPORT_WORDS {
                self.commands
                    .push_back(HostCommand::Report(std::mem::take(&mut batch)));
                words = 0;
            }
            words += r.words();
            batch.push(r);
        }
        self.commands.push_back(HostCommand::Report(batch));
    }

    /// Whether a seat not yet reported is in the middle of a tick whose
    /// reports wait, or, reading live inputs, still waits for its own copy
    /// of that tick: the copies come one message each, so the seats of a
    /// host of readers start a tick one by one, and without this each
    /// sent its report alone (N reports a tick, the tick as slow as N
    /// report puts in a row). A divergence waits for nothing.
    fn holding(&self) -> bool {
        let mut ticks: Vec<u64> = Vec::new();
        for r in &self.reports {
            match r {
                SeatReport::Diverged { .. } => return false,
                SeatReport::Estimate { k, .. } if !ticks.contains(k) => ticks.push(*k),
                SeatReport::Estimate { .. } => {}
            }
        }
        self.seats.iter().any(|s| {
            let on = |k: Option<u64>| k.is_some_and(|k| ticks.contains(&k));
            !s.stopped
                && match s.player.next_tick() {
                    None => on(s.player.current_tick()),
                    next => s.live.is_some() && on(next),
                }
        })
    }

    /// The end of an event: the reports go unless they wait for a seat.
    pub(super) fn end_event(&mut self) {
        if !self.over {
            self.flush_reports(false);
        }
    }
}
