//! The driver's clock: when to call again, timeouts, lingering and the
//! players' step deadlines.

use std::time::Duration;

use super::{HostExit, HostSession, Seat, REPORT_HOLD};
use crate::policy::LINGER;

impl HostSession {
    /// When the driver should next call [`HostSession::handle_timeout`]
    /// at the latest (`None`: only when something arrives). A driver may
    /// call it more often, on a fixed period.
    pub fn poll_timeout(&self) -> Option<Duration> {
        if self.over {
            return None;
        }
        if let Some((at, _)) = &self.refusing {
            return Some(*at);
        }
        let mut next: Option<Duration> = None;
        let mut at = |t: Duration| next = Some(next.map_or(t, |n| n.min(t)));
        if let Some(held) = self.held_since {
            at(held.saturating_add(REPORT_HOLD));
        }
        for s in self.seats.iter().filter(|s| !s.stopped) {
            match (s.ready, s.finished_at) {
                (false, _) => at(self.began.saturating_add(self.startup)),
                (true, None) => at(s.last_activity.saturating_add(self.idle)),
                (true, Some(f)) => at(f.saturating_add(LINGER)),
            }
            if let Some(t) = s.player.poll_timeout() {
                at(t);
            }
        }
        next
    }

    /// The driver's clock reads `now`: timeouts, lingering, the players'
    /// step deadlines.
    pub fn handle_timeout(&mut self, now: Duration) {
        if self.over {
            return;
        }
        if let Some((at, _)) = &self.refusing {
            if now >= *at {
                if let Some((_, exit)) = self.refusing.take() {
                    self.exit(exit);
                }
            }
            return;
        }
        let late = now.saturating_sub(self.began) >= self.startup;
        if let Some(s) = self.seats.iter().find(|s| late && !s.ready && !s.stopped) {
            let exit = HostExit::StartupTimeout {
                player: s.player.id(),
                after: self.startup,
                coordinator_seen: s.coordinator_seen,
                missing: s.neighbours.difference(&s.seen).copied().collect(),
            };
            return self.exit(exit);
        }
        let lingered = |s: &Seat| {
            s.finished_at
                .is_some_and(|f| now.saturating_sub(f) >= LINGER)
        };
        if self.seats.iter().all(lingered) {
            // Done, and nobody said stop: leave anyway.
            return self.exit(HostExit::Done);
        }
        for seat in 0..self.seats.len() {
            let s = &mut self.seats[seat];
            if s.stopped {
                continue;
            }
            // Only a player whose deadline has come has anything new to
            // say: the others are not polled (at 10^5 seats a poll of
            // every player on every clock reading was a fifth of a run).
            let due = s.player.poll_timeout().is_some_and(|t| t <= now);
            s.player.handle_timeout(now);
            if due {
                self.advance(seat, now);
            }
        }
        self.deliver(now);
        if self.over {
            return;
        }
        // Reports held up past their wait go anyway.
        let overdue = self
            .held_since
            .is_some_and(|t| now.saturating_sub(t) >= REPORT_HOLD);
        self.flush_reports(overdue);
        let idle = self.idle;
        if let Some(s) = self.seats.iter().find(|s| {
            s.ready
                && !s.stopped
                && s.finished_at.is_none()
                && now.saturating_sub(s.last_activity) >= idle
        }) {
            let exit = HostExit::Idle {
                player: s.player.id(),
                after: idle,
                tick: s.player.next_tick(),
            };
            self.exit(exit);
        }
    }
}
