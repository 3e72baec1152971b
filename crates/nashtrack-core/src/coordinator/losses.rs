//! Losses and rejoins: players lost and back, ticks completed without them.

use std::time::Duration;

use super::{Absence, Coordinator, CoordinatorError, LossPolicy, Rejoin, Row};
use crate::ids::PlayerId;

impl Coordinator {
    /// The tick is completed with each missing player's last report (its
    /// slot still holds it). `None` when nothing is missing, or during tick
    /// 0 (there is no last report yet).
    fn force(&mut self) -> Option<Row> {
        let tick = self.current?;
        if tick.k == 0 || self.missing == 0 {
            return None;
        }
        self.received.fill(true);
        self.missing = 0;
        self.degraded.push(tick.k);
        Some(self.row(tick))
    }

    /// Under [`LossPolicy::Continue`], a tick does not wait for lost
    /// players: once only they are missing, it is completed.
    pub(super) fn force_if_only_lost_missing(&mut self) -> Option<Row> {
        // Called on every report: constant time unless lost players could
        // be all that is missing.
        if self.policy == LossPolicy::Abort || self.missing > self.lost.len() {
            return None;
        }
        let only_lost = self.waiting_for().all(|p| self.lost.contains(&p));
        match only_lost {
            true => self.force(),
            false => None,
        }
    }

    /// Player `i` is lost (its liveliness token disappeared). Before tick 0
    /// nothing happens (the driver's start-up handshake waits for it).
    /// Under [`LossPolicy::Abort`] the run ends naming it; under
    /// [`LossPolicy::Continue`] the run goes on without it (and returns the
    /// current tick's row if only lost players were missing from it),
    /// unless every player is lost.
    pub fn handle_player_lost(&mut self, i: PlayerId) -> Result<Option<Row>, CoordinatorError> {
        let Some(tick) = self.current else {
            return Ok(None);
        };
        if i.index() >= self.shape.players {
            return Ok(None);
        }
        // The first tick it does not report: this one, or the next if its
        // report of this one is in.
        let k = tick.k + self.received[i.index()] as u64;
        if let LossPolicy::Abort = self.policy {
            return Err(CoordinatorError::PlayerLost { player: i, k });
        }
        if self.lost.insert(i) {
            self.absences.push(Absence {
                player: i,
                lost_at: k,
                rejoined_at: None,
            });
        }
        if self.lost.len() == self.shape.players {
            return Err(CoordinatorError::AllLost { last: i, k: tick.k });
        }
        Ok(self.force_if_only_lost_missing())
    }

    /// Player `i` is back (it restarted, or its partition healed, and
    /// finished the start-up handshake) while the run is under way: under
    /// [`LossPolicy::Continue`] it is to be sent its last report and the
    /// next tick, where it rejoins. `None` before tick 0 and under
    /// [`LossPolicy::Abort`].
    pub fn handle_player_back(&mut self, i: PlayerId) -> Option<Rejoin<'_>> {
        let tick = self.current?;
        if i.index() >= self.shape.players || self.policy == LossPolicy::Abort {
            return None;
        }
        let next = tick.k + 1;
        // It reports from tick `next` on; until then the run does not wait
        // for it (also when it came back before its loss was noticed).
        self.lost.insert(i);
        self.rejoining.retain(|&(p, _)| p != i);
        self.rejoining.push((i, next));
        match self
            .absences
            .iter_mut()
            .rev()
            .find(|a| a.player == i && a.rejoined_at.is_none())
        {
            Some(a) => a.rejoined_at = Some(next),
            // Back before its loss was noticed.
            None => self.absences.push(Absence {
                player: i,
                lost_at: tick.k,
                rejoined_at: Some(next),
            }),
        }
        Some(Rejoin {
            player: i,
            k: next,
            x: self.last_report(i)?,
        })
    }

    /// The driver's clock reads `now`: under [`LossPolicy::Continue`], a
    /// tick whose report deadline has passed, or whose missing reports are
    /// all from lost players, is completed with the missing players' last
    /// reports, and its row returned.
    pub fn handle_timeout(&mut self, now: Duration) -> Option<Row> {
        match self.poll_timeout() {
            Some(at) if now >= at => self.force(),
            Some(_) => self.force_if_only_lost_missing(),
            None => None,
        }
    }

    /// When the driver should next call [`Coordinator::handle_timeout`].
    pub fn poll_timeout(&self) -> Option<Duration> {
        let LossPolicy::Continue { report_deadline } = self.policy else {
            return None;
        };
        match self.current {
            Some(t) if t.k > 0 && self.missing > 0 => {
                Some(self.issued_at.saturating_add(report_deadline))
            }
            _ => None,
        }
    }

    /// Players lost, and whether and when they came back, in order.
    pub fn absences(&self) -> &[Absence] {
        &self.absences
    }

    /// Ticks completed with some reports missing, in order.
    pub fn degraded_ticks(&self) -> &[u64] {
        &self.degraded
    }
}
