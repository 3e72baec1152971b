//! Fault tolerance ([`Player::fault_tolerant`]): step deadlines, lost
//! and returning neighbours, a lost coordinator, catch-ups and rejoins.

use std::time::Duration;

use super::{all_finite, Leave, Phase, Player, PlayerEvent, Rejected, WINDOW};
use crate::ids::PlayerId;

impl Player {
    /// Makes the player fault tolerant (`--on-player-loss continue`) when
    /// `step_deadline` is given: a correction step waits that long (by the
    /// driver's clock, [`Player::handle_timeout`]) for missing neighbours,
    /// then goes on with their latest iterates; a lost neighbour is not
    /// waited for; a tick ahead of the one expected means the run went on
    /// without this player's report, and the player catches up from its
    /// latest estimate instead of refusing the tick; [`Player::rejoin`] is
    /// accepted; a lost coordinator means this player was cut off. A player
    /// that is not fault tolerant waits for ever and refuses catch-ups and
    /// rejoins, so a forged tick or rejoin cannot move it.
    pub fn fault_tolerant(mut self, step_deadline: Option<Duration>) -> Self {
        self.step_deadline = step_deadline;
        self
    }

    pub(super) fn tolerant(&self) -> bool {
        self.step_deadline.is_some()
    }

    /// Neighbour `j` is gone (its liveliness token disappeared: its
    /// process died or was cut off). A fault-tolerant player's steps stop
    /// waiting for it and use the latest iterate received from it; any
    /// iterate from it marks it back. A lockstep player keeps waiting.
    pub fn handle_peer_lost(&mut self, j: PlayerId) -> Result<(), Rejected> {
        let tolerant = self.tolerant();
        let Some(b) = self.inbox.iter_mut().find(|b| b.id == j) else {
            return Err(Rejected::NotNeighbour(j));
        };
        if tolerant {
            b.absent = true;
        }
        self.events.push_back(PlayerEvent::NeighbourLost { j });
        Ok(())
    }

    /// The coordinator is gone (its liveliness token disappeared). After
    /// the last tick that is the end of the run; otherwise a fault-tolerant
    /// player was cut off and leaves to be restarted, and a lockstep one
    /// has lost its run ([`Leave`]).
    pub fn handle_coordinator_lost(&mut self) {
        let tick = self.current_tick();
        let why = if self.finished() {
            Leave::Done
        } else if self.tolerant() {
            Leave::CutOff { tick }
        } else {
            Leave::CoordinatorGone { tick }
        };
        self.leave(why);
    }

    /// The driver's clock reads `now` (any epoch, as long as it only moves
    /// forward). A fault-tolerant player that has waited for the same
    /// correction step for its step deadline goes on without the missing
    /// iterates ([`PlayerEvent::DeadlinePassed`]); drain
    /// [`Player::poll_transmit`] afterwards. A wait is timed from the first
    /// call that sees it, so a deadline passes between one deadline and
    /// one deadline plus the driver's timer period after the wait began.
    pub fn handle_timeout(&mut self, now: Duration) {
        let Some(deadline) = self.step_deadline else {
            return;
        };
        let Some(step) = self.waiting_on() else {
            self.wait = None;
            return;
        };
        match self.wait {
            Some((w, since)) if w == step => {
                if now.saturating_sub(since) >= deadline {
                    // The next wait, even for the same step, is timed anew.
                    self.wait = None;
                    if let Ok(missing) = self.pass_deadline(step.0, step.1) {
                        self.events.push_back(PlayerEvent::DeadlinePassed {
                            k: step.0,
                            s: step.1,
                            missing,
                        });
                    }
                }
            }
            _ => self.wait = Some((step, now)),
        }
    }

    /// When the driver should next call [`Player::handle_timeout`]: `None`
    /// when nothing is timed; `Duration::ZERO` ("as soon as you can") when
    /// a wait has begun that no clock reading has seen yet.
    pub fn poll_timeout(&self) -> Option<Duration> {
        let deadline = self.step_deadline?;
        let step = self.waiting_on()?;
        match self.wait {
            Some((w, since)) if w == step => Some(since.saturating_add(deadline)),
            _ => Some(Duration::ZERO),
        }
    }

    /// The deadline of correction step `(k, s)` has passed: the player goes
    /// on without the iterates still missing, using for each missing
    /// neighbour the latest iterate it received from it (or, if it never
    /// heard from it, no consensus term for it). Returns how many
    /// neighbours were missing; the step counts as degraded.
    fn pass_deadline(&mut self, k: u64, s: u32) -> Result<usize, Rejected> {
        match self.phase {
            Phase::Predicting {
                k: now_k, s: now_s, ..
            }
            | Phase::Correcting {
                k: now_k, s: now_s, ..
            } if (now_k, now_s) == (k, s) => {
                let parity = (self.own_step_index(k, s) % WINDOW as u64) as usize;
                let missing = self.inbox.iter().filter(|b| !b.filled[parity]).count();
                if missing > 0 {
                    self.deadline_passed = true;
                }
                Ok(missing)
            }
            Phase::Predicting {
                k: now_k, s: now_s, ..
            }
            | Phase::Correcting {
                k: now_k, s: now_s, ..
            } if (k, s) > (now_k, now_s) => Err(Rejected::Future { k, s }),
            Phase::Diverged { .. } => Err(Rejected::Stopped),
            _ => Err(Rejected::Stale { k, s }),
        }
    }

    /// The step the player is waiting on, if it is waiting for neighbours.
    pub fn waiting_on(&self) -> Option<(u64, u32)> {
        match self.phase {
            Phase::Predicting {
                k, s, sent: true, ..
            }
            | Phase::Correcting {
                k, s, sent: true, ..
            } => Some((k, s)),
            _ => None,
        }
    }

    /// Correction steps so far that ran past their deadline.
    pub fn degraded_steps(&self) -> u64 {
        self.degraded_steps
    }

    /// Re-enters a run that is under way (after a restart or a partition):
    /// the estimate becomes `x` (typically this player's last report, kept
    /// by the coordinator), the prediction history restarts from it, and
    /// the next tick expected is `next`; a tick being corrected is
    /// abandoned. Refused when the player is not fault tolerant, when `x`
    /// is malformed, or when `next` is not ahead or past the run.
    pub fn rejoin(&mut self, next: u64, x: &[f64]) -> Result<(), Rejected> {
        if !self.tolerant() {
            return Err(Rejected::NotTolerant);
        }
        if next > self.last_tick.saturating_add(1) {
            return Err(Rejected::BeyondRun {
                k: next,
                last: self.last_tick,
            });
        }
        if x.len() != self.rule.state_len() {
            return Err(Rejected::WrongDimension {
                expected: self.rule.state_len(),
                got: x.len(),
            });
        }
        if !all_finite(x) {
            return Err(Rejected::NonFinite);
        }
        if next == 0 {
            return Err(Rejected::Stale { k: 0, s: 0 });
        }
        let ahead = match self.phase {
            Phase::Idle { next: now, .. } => next >= now,
            Phase::Predicting { k, .. } | Phase::Correcting { k, .. } => next > k,
            Phase::Diverged { .. } => return Err(Rejected::Stopped),
        };
        match ahead {
            true => {
                self.restart_at(next, x);
                self.left = false;
                self.events.push_back(PlayerEvent::Rejoined { k: next });
                if self.finished() {
                    self.events.push_back(PlayerEvent::Finished);
                }
                Ok(())
            }
            false => Err(Rejected::Stale { k: next, s: 0 }),
        }
    }

    /// Restarts the estimate from `x`, expecting tick `next` (checked by
    /// the caller).
    pub(super) fn restart_at(&mut self, next: u64, x: &[f64]) {
        self.history.clear();
        self.history.push(x);
        self.predictor.reset();
        if let Some(h) = self.h {
            self.last_t = (next - 1) as f64 * h;
        }
        self.x.copy_from_slice(x);
        for b in &mut self.inbox {
            b.filled = [false; WINDOW];
        }
        self.deadline_passed = false;
        self.phase = Phase::Idle {
            next,
            report: false,
            primed: false,
        };
    }
}
