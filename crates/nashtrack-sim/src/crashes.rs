//! Player faults: crashes, restarts and cuts on a schedule, and the
//! loss policy that answers them.

use super::*;

impl Simulation {
    /// Players that wait for a step at most the settings' step deadline
    /// ([`STEP_DEADLINE`] unless they name one).
    pub(crate) fn make_tolerant(&mut self) {
        self.ensure_machines();
        self.facts.tolerant = true;
        let deadline = self.spec.settings().policy.tolerant_step_deadline();
        let players = std::mem::take(&mut self.players);
        self.players = players
            .into_iter()
            .map(|p| p.fault_tolerant(Some(deadline)))
            .collect();
    }

    /// Replays player faults (crashes, restarts, cuts) under `policy`: the
    /// coordinator ends the run on a loss ([`LossPolicy::Abort`]) or goes
    /// on, players waiting at most the settings' step deadline and the
    /// coordinator the `report_deadline` of a `Continue` policy for a tick
    /// ([`faults`]; [`nashtrack_core::policy::CONTINUE`] has the default).
    pub fn with_player_faults(
        mut self,
        schedule: FaultSchedule,
        policy: LossPolicy,
    ) -> Result<Self, SimError> {
        self.ensure_machines();
        if let LossPolicy::Continue { .. } = policy {
            self.make_tolerant();
        }
        self.coordinator = self.spec.coordinator()?.with_loss_policy(policy);
        self.schedule = schedule;
        Ok(self)
    }

    /// The players are fault tolerant: deadlines are timed, and what a
    /// deadline leaves behind (iterates too far ahead, late reports) is
    /// dropped as on a network instead of being an internal error.
    pub(crate) fn tolerant(&self) -> bool {
        self.facts.tolerant
    }

    /// Applies the faults scheduled before tick `k` is issued.
    pub(crate) fn apply_faults(&mut self, k: u64) -> Result<(), SimError> {
        let actions: Vec<Action> = self.schedule.at(k).collect();
        for a in actions {
            match a {
                Action::Crash(i) => self.lose(i)?,
                Action::Cut(i) => {
                    self.lose(i)?;
                    // Cut off, it loses the coordinator too; what it does
                    // then is its own decision (a tolerant one leaves).
                    self.players[i.index()].handle_coordinator_lost();
                    self.drain_events(i.index());
                }
                Action::Restart(i) => {
                    let fresh = self.spec.player(i);
                    self.players[i.index()] = match self.tolerant() {
                        true => fresh.fault_tolerant(Some(
                            self.spec.settings().policy.tolerant_step_deadline(),
                        )),
                        false => fresh,
                    };
                    self.up[i.index()] = true;
                    let back = self
                        .coordinator
                        .handle_player_back(i)
                        .map(|r| (r.k, r.x.to_vec()));
                    if let Some((next, x)) = back {
                        self.players[i.index()].rejoin(next, &x).map_err(|why| {
                            SimError::Rejected {
                                what: format!("{i}"),
                                from: i,
                                why,
                            }
                        })?;
                    }
                }
            }
        }
        Ok(())
    }

    /// Player `i`'s process is gone: its neighbours and the coordinator see
    /// its liveliness token disappear.
    pub(crate) fn lose(&mut self, i: PlayerId) -> Result<(), SimError> {
        self.up[i.index()] = false;
        for n in 0..self.neighbours[i.index()].len() {
            let j = self.neighbours[i.index()][n];
            if self.up[j.index()] {
                let _ = self.players[j.index()].handle_peer_lost(i);
            }
        }
        // Between ticks nothing is missing, so no row can complete here.
        self.coordinator.handle_player_lost(i)?;
        Ok(())
    }

    /// Takes player `i`'s events: whether a deadline passed. A player that
    /// leaves (cut off) stops running until its restart.
    pub(crate) fn drain_events(&mut self, i: usize) -> bool {
        let mut deadline = false;
        while let Some(e) = self.players[i].poll_event() {
            match e {
                PlayerEvent::DeadlinePassed { .. } => deadline = true,
                PlayerEvent::Leave(Leave::Done) => {}
                PlayerEvent::Leave(_) => self.up[i] = false,
                _ => {}
            }
        }
        deadline
    }
}
