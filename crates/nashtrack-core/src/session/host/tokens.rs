//! Tokens: readiness, and the refusal of another run's settings.

use std::time::Duration;

use super::{HostCommand, HostExit, HostSession, Peer};
use crate::fingerprint::Fingerprint;
use crate::policy::MISMATCH_GRACE;
use crate::PlayerId;

impl HostSession {
    /// `peer`'s token appeared (`present`) or went. An appearing token
    /// carries the settings' fingerprint `theirs` (`None`: unreadable);
    /// another than this host's refuses the run.
    pub fn handle_token(
        &mut self,
        now: Duration,
        peer: Peer,
        theirs: Option<Fingerprint>,
        present: bool,
    ) {
        if self.halted() {
            return;
        }
        // The seats it concerns: every seat for the coordinator, the seats
        // with a neighbour among a host's seats outside this one (its own
        // token concerns none).
        let seats: Vec<usize> = (0..self.seats.len())
            .filter(|&n| !self.seats[n].stopped)
            .filter(|&n| match &peer {
                Peer::Coordinator => true,
                Peer::Host { seats, .. } => self.seats[n]
                    .remote()
                    .any(|j| seats.binary_search(&PlayerId(j)).is_ok()),
            })
            .collect();
        if present && theirs.as_ref() != Some(&self.fingerprint) {
            let Some(&seat) = seats.first() else {
                return;
            };
            let player = self.seats[seat].player.id();
            self.seats.iter_mut().for_each(|s| s.stopped = true);
            let exit = HostExit::Mismatch {
                player,
                peer,
                theirs,
            };
            self.refusing = Some((now.saturating_add(MISMATCH_GRACE), exit));
            return;
        }
        for seat in seats {
            if self.over {
                break;
            }
            let s = &mut self.seats[seat];
            match (&peer, present) {
                (Peer::Coordinator, true) => s.coordinator_seen = true,
                (Peer::Coordinator, false) => s.player.handle_coordinator_lost(),
                (Peer::Host { seats, .. }, present) => {
                    let theirs: Vec<u32> = s
                        .remote()
                        .filter(|&j| seats.binary_search(&PlayerId(j)).is_ok())
                        .collect();
                    for j in theirs {
                        match present {
                            true => {
                                s.seen.insert(j);
                            }
                            false => {
                                s.seen.remove(&j);
                                let _ = s.player.handle_peer_lost(PlayerId(j));
                            }
                        }
                    }
                }
            }
            self.check_ready(seat);
            self.advance(seat, now);
        }
        self.deliver(now);
        self.end_event();
    }

    /// Seat `seat` is ready once it has seen the coordinator and every
    /// neighbour; the host, once every seat is.
    fn check_ready(&mut self, seat: usize) {
        let s = &mut self.seats[seat];
        if !s.ready && !s.stopped && s.coordinator_seen && s.neighbours.is_subset(&s.seen) {
            s.ready = true;
            self.unready -= 1;
            if self.unready == 0 {
                self.commands.push_back(HostCommand::DeclareReady);
            }
        }
    }
}
