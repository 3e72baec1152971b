//! Reports intake: a player's report, a block's at once, a divergence.

use super::{Coordinator, CoordinatorError, Row};
use crate::ids::PlayerId;
use crate::player::Rejected;

impl Coordinator {
    /// A player's report `x^i_k` (empty on a tick that
    /// [`Coordinator::with_report_every`] leaves out). Returns the tick's
    /// row once every report of the tick is in.
    pub fn handle_report(
        &mut self,
        from: PlayerId,
        k: u64,
        x: &[f64],
    ) -> Result<Option<Row>, Rejected> {
        let n = self.report_len;
        if from.index() >= self.shape.players {
            return Err(Rejected::UnknownSender(from));
        }
        // A report beyond the run counts as full: one of any other size is
        // refused as of the wrong dimension, as before there were cadences.
        let full = self.reporting.full(k) || k > self.ticks;
        let expected = if full { n } else { 0 };
        if x.len() != expected {
            return Err(Rejected::WrongDimension {
                expected,
                got: x.len(),
            });
        }
        if !crate::player::all_finite(x) {
            return Err(Rejected::NonFinite);
        }
        let tick = match self.check_tick(k, 0) {
            // A repeated tick's late answer: its report came after all.
            Err(Rejected::Stale { .. }) if self.repeated == Some(k) => {
                return Err(Rejected::Repeat { k, s: 0 });
            }
            r => r?,
        };
        let i = from.index();
        // An empty report leaves the last full one in the player's slot.
        let slot = &mut self.reports[i * n..i * n + x.len()];
        if self.received[i] {
            // The same report again answers a repeated tick; another one
            // for the same tick is refused.
            if crate::player::bits_equal(slot, x) {
                return Err(Rejected::Repeat { k, s: 0 });
            }
            return Err(Rejected::Duplicate { k, s: 0 });
        }
        slot.copy_from_slice(x);
        self.received[i] = true;
        self.missing -= 1;
        if self.missing == 0 {
            return Ok(Some(self.row(tick)));
        }
        Ok(self.force_if_only_lost_missing())
    }

    /// Every player's report of tick `k` at once (`reports`: players in id
    /// order, back to back), as [`Coordinator::handle_report`] from each
    /// player in id order gives: the row, or the first refusal and whose.
    /// When the tick is the current one, none has reported it, none is
    /// lost and every report is whole and finite, they are taken in one
    /// copy (what a block of players in one process sends); otherwise one
    /// by one.
    pub fn handle_all_reports(
        &mut self,
        k: u64,
        reports: &[f64],
    ) -> Result<Option<Row>, (PlayerId, Rejected)> {
        let (players, n) = (self.shape.players, self.report_len);
        let whole = reports.len() == players * n;
        if whole {
            if let Some(r) = self.take_all_reports(k, |slots| slots.copy_from_slice(reports)) {
                return r.map(Some);
            }
        }
        let len = match whole {
            true => n,
            false => reports.len() / players.max(1),
        };
        let mut row = None;
        for i in 0..players {
            let from = PlayerId(i as u32);
            let r = self.handle_report(from, k, &reports[i * len..(i + 1) * len]);
            match r {
                Ok(r) => row = row.or(r),
                Err(why) => return Err((from, why)),
            }
        }
        Ok(row)
    }

    /// Every player's whole report of tick `k` written by `write` straight
    /// into the coordinator's slots (players in id order, back to back),
    /// when the tick is the current one, fully reported, none has reported
    /// it and none is lost: `Some` of what [`Coordinator::handle_report`]
    /// from each in id order gives (the row, or the first non-finite
    /// report refused, the players before it taken). `None` otherwise,
    /// nothing written: then [`Coordinator::handle_all_reports`] takes
    /// them one by one.
    pub fn take_all_reports(
        &mut self,
        k: u64,
        write: impl FnOnce(&mut [f64]),
    ) -> Option<Result<Row, (PlayerId, Rejected)>> {
        let (players, n) = (self.shape.players, self.report_len);
        let full = self.reporting.full(k) || k > self.ticks;
        if !full || self.missing != players || !self.lost.is_empty() {
            return None;
        }
        let tick = self.check_tick(k, 0).ok()?;
        write(&mut self.reports);
        if !crate::player::all_finite(&self.reports) {
            let bad = self
                .reports
                .chunks_exact(n.max(1))
                .position(|r| !crate::player::all_finite(r));
            let i = bad.unwrap_or(0);
            self.received[..i].fill(true);
            self.missing -= i;
            return Some(Err((PlayerId(i as u32), Rejected::NonFinite)));
        }
        self.received.fill(true);
        self.missing = 0;
        Some(Ok(self.row(tick)))
    }

    /// A player says its estimate diverged at tick `k`, step `s`: the run
    /// cannot go on. A player diverges only while correcting the current
    /// tick, at a step below `steps`, and only before it reported it, so
    /// anything else is refused (it cannot be a genuine message, and it
    /// must not end the run).
    pub fn handle_diverged(
        &self,
        from: PlayerId,
        k: u64,
        s: u32,
    ) -> Result<CoordinatorError, Rejected> {
        if from.index() >= self.shape.players {
            return Err(Rejected::UnknownSender(from));
        }
        if s >= self.steps {
            return Err(Rejected::BadStep {
                s,
                steps: self.steps,
            });
        }
        self.check_tick(k, s)?;
        if self.received[from.index()] {
            return Err(Rejected::Duplicate { k, s });
        }
        Ok(CoordinatorError::Diverged {
            player: from,
            k,
            s,
            t: k as f64 * self.h,
            cause: None,
        })
    }
}

impl CoordinatorError {
    /// A divergence with its cause, as the diverged player says it
    /// ([`crate::Player::divergence_cause`]); anything else as it is.
    pub fn with_cause(mut self, why: Option<&str>) -> CoordinatorError {
        if let (CoordinatorError::Diverged { cause, .. }, Some(why)) = (&mut self, why) {
            *cause = Some(why.to_string());
        }
        self
    }
}

/// The message of a divergence: its cause when known, else both causes
/// the coordinator cannot tell apart.
pub(super) fn diverged(player: PlayerId, k: u64, s: u32, t: f64, cause: Option<&str>) -> String {
    match cause {
        Some(cause) => format!(
            "{player}'s gradient is not finite at tick {k}, step {s} of the tick (t = {t}): {cause}"
        ),
        None => format!(
            "{player}'s estimate diverged at tick {k}, step {s} of the tick (t = {t}): its gradient was not finite there (the player's process says why if it failed), or the step sizes are too large (`nashtrack theory` gives Lemma 3's ranges)"
        ),
    }
}
