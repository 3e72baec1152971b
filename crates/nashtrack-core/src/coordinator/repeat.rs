//! Repeats: a tick sent again when its reports are overdue.

use std::time::Duration;

use super::{Coordinator, Repeat, REPEAT_TICKS, REPEAT_WAIT_MAX};
use crate::ids::PlayerId;

impl Coordinator {
    /// Repeats a tick whose reports are not all in `after` it was issued
    /// (or [`REPEAT_TICKS`] times as long as ticks have been taking, if
    /// that is longer: a slow machine's ticks are slow, not lost),
    /// then after twice as long again, and so on, up to
    /// [`REPEAT_WAIT_MAX`] between repeats (docs/protocol.md, "Repeats"): the players,
    /// made with [`crate::Player::resending`], answer with their latest
    /// messages. A message lost in the network (routers that had not yet
    /// computed their routes lost the first reports of a three-site run)
    /// then delays the tick instead of stalling the run. `None` (the
    /// default, and the simulator's) repeats nothing.
    pub fn with_repeats(mut self, after: Option<Duration>) -> Self {
        self.repeat_after = after;
        self
    }

    /// Each player's graph neighbours (in id order, one list per player),
    /// so that a repeat goes only to the players that can answer it
    /// ([`Repeat::to`]). Lists of the wrong length, or naming a player
    /// outside the run, are ignored: every player is then asked.
    pub fn with_neighbours(mut self, neighbours: Vec<Vec<PlayerId>>) -> Self {
        let n = self.shape.players;
        let fits = neighbours.len() == n && neighbours.iter().flatten().all(|j| j.index() < n);
        self.neighbours = fits.then_some(neighbours);
        self
    }

    /// The tick to send again now, and to whom, if its reports are
    /// overdue ([`Coordinator::with_repeats`]). Call on the driver's clock.
    pub fn poll_repeat(&mut self, now: Duration) -> Option<Repeat> {
        let after = self.repeat_after?;
        let tick = self.current?;
        let first = after.max(self.typical_tick.unwrap_or(Duration::ZERO) * REPEAT_TICKS);
        let (since, wait) = self.repeated_at.unwrap_or((self.issued_at, first));
        if self.missing == 0 || now.saturating_sub(since) < wait {
            return None;
        }
        // Each repeat of a tick waits twice as long as the one before: a
        // tick that is merely slow (a loaded machine, a thousand players)
        // is repeated a few times, not every `after`.
        self.repeated_at = Some((now, wait.saturating_mul(2).min(REPEAT_WAIT_MAX)));
        self.repeated = Some(tick.k);
        self.repeated_ticks += 1;
        Some(Repeat {
            tick,
            to: self.repeat_to(),
        })
    }

    /// When [`Coordinator::poll_repeat`] could next repeat the current
    /// tick (`None`: repeats are off, or nothing is missing).
    pub fn repeat_at(&self) -> Option<Duration> {
        let after = self.repeat_after?;
        self.current?;
        if self.missing == 0 {
            return None;
        }
        let first = after.max(self.typical_tick.unwrap_or(Duration::ZERO) * REPEAT_TICKS);
        let (since, wait) = self.repeated_at.unwrap_or((self.issued_at, first));
        Some(since.saturating_add(wait))
    }

    /// Who a repeat of the current tick asks ([`Repeat::to`]).
    fn repeat_to(&self) -> Vec<PlayerId> {
        let n = self.shape.players;
        let Some(neighbours) = &self.neighbours else {
            return (0..n as u32).map(PlayerId).collect();
        };
        let mut asked = vec![false; n];
        for i in self.waiting_for() {
            asked[i.index()] = true;
            for j in &neighbours[i.index()] {
                asked[j.index()] = true;
            }
        }
        (0..n as u32)
            .map(PlayerId)
            .filter(|i| asked[i.index()])
            .collect()
    }

    /// Times a tick went out again because its reports were overdue (the
    /// copies that answered are refused as [`Rejected::Repeat`](crate::player::Rejected::Repeat)).
    pub fn repeated_ticks(&self) -> u64 {
        self.repeated_ticks
    }
}
