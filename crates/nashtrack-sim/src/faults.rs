//! Player faults replayed in the simulator: crashes, restarts and cuts at
//! given ticks (`nashtrack sim --crash I@K --restart I@K --cut I@K1..K2`).
//!
//! The simulator plays the part of what surrounds the processes of a
//! networked run: Zenoh's liveliness (who is lost, who is back) and a
//! supervisor that restarts a process that left. Every decision is the
//! core's, through the same calls the network driver makes:
//!
//! - a **crash** of player I at tick K: before tick K is issued, I's
//!   process is gone; its neighbours get [`Player::handle_peer_lost`] and
//!   the coordinator [`Coordinator::handle_player_lost`];
//! - a **restart** of I at tick K: a fresh process (its initial estimate,
//!   as a restarted binary has) finishes the start-up handshake; the
//!   coordinator's [`Coordinator::handle_player_back`] says which tick it
//!   rejoins at and with which estimate, handed to [`Player::rejoin`];
//! - a **cut** of I over ticks K1..=K2: every link of I is silent. The
//!   others lose I as in a crash, and I loses the coordinator
//!   ([`Player::handle_coordinator_lost`]); a fault-tolerant player then
//!   leaves (the core says [`Leave::CutOff`]) and its supervisor restarts it
//!   when the cut ends, at tick K2 + 1.
//!
//! [`Player::handle_peer_lost`]: nashtrack_core::Player::handle_peer_lost
//! [`Player::rejoin`]: nashtrack_core::Player::rejoin
//! [`Player::handle_coordinator_lost`]: nashtrack_core::Player::handle_coordinator_lost
//! [`Coordinator::handle_player_lost`]: nashtrack_core::Coordinator::handle_player_lost
//! [`Coordinator::handle_player_back`]: nashtrack_core::Coordinator::handle_player_back
//! [`Leave::CutOff`]: nashtrack_core::Leave::CutOff

use nashtrack_core::PlayerId;

/// One scheduled fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    /// The player's process dies.
    Crash {
        /// The player.
        player: PlayerId,
        /// The tick it dies at.
        at: u64,
    },
    /// The player's supervisor starts it again.
    Restart {
        /// The player.
        player: PlayerId,
        /// The tick it restarts at.
        at: u64,
    },
    /// The player's links are silent over ticks `from..=to`.
    Cut {
        /// The player.
        player: PlayerId,
        /// The first silent tick.
        from: u64,
        /// The last silent tick.
        to: u64,
    },
}

/// What happens to the processes before a tick is issued.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Action {
    /// The process dies.
    Crash(PlayerId),
    /// The process's links go silent.
    Cut(PlayerId),
    /// A fresh process starts and rejoins.
    Restart(PlayerId),
}

/// A validated list of faults, as actions by tick.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FaultSchedule {
    /// `(tick, action)`, in tick order, stable for one tick.
    actions: Vec<(u64, Action)>,
}

/// A fault that cannot happen.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FaultError {
    /// A flag value that does not read.
    #[error("invalid `{flag}`: expected {form}, got {got:?}")]
    Syntax {
        /// The flag.
        flag: &'static str,
        /// The form it takes.
        form: &'static str,
        /// What was given.
        got: String,
    },
    #[error("invalid fault: player {player} is not a player of this run (0..{players})")]
    /// A player outside the run.
    NoSuchPlayer {
        /// The player named.
        player: u32,
        /// Players in the run.
        players: usize,
    },
    #[error("invalid fault at tick {at}: must be in 1..={ticks} (tick 0 starts every player)")]
    /// A tick outside `1..=ticks`.
    Tick {
        /// The tick named.
        at: u64,
        /// Ticks in the run.
        ticks: u64,
    },
    /// A fault that does not fit the player's state then (e.g. a restart of a running player).
    #[error("invalid fault at tick {at}: player {player} is {state} then")]
    State {
        /// The player.
        player: u32,
        /// The tick.
        at: u64,
        /// The state it would be in.
        state: &'static str,
    },
}

impl Fault {
    /// `I@K` for `--crash` and `--restart`.
    pub fn parse_at(flag: &'static str, text: &str) -> Result<(PlayerId, u64), FaultError> {
        let bad = || FaultError::Syntax {
            flag,
            form: "PLAYER@TICK, e.g. 2@300",
            got: text.to_string(),
        };
        let (i, k) = text.split_once('@').ok_or_else(bad)?;
        Ok((
            PlayerId(i.trim().parse().map_err(|_| bad())?),
            k.trim().parse().map_err(|_| bad())?,
        ))
    }

    /// `I@K1..K2` (inclusive) for `--cut`.
    pub fn parse_cut(text: &str) -> Result<Fault, FaultError> {
        let bad = || FaultError::Syntax {
            flag: "cut",
            form: "PLAYER@FROM..TO, e.g. 2@300..400",
            got: text.to_string(),
        };
        let (i, range) = text.split_once('@').ok_or_else(bad)?;
        let (a, b) = range.split_once("..").ok_or_else(bad)?;
        let (from, to): (u64, u64) = (
            a.trim().parse().map_err(|_| bad())?,
            b.trim().parse().map_err(|_| bad())?,
        );
        if to < from {
            return Err(bad());
        }
        Ok(Fault::Cut {
            player: PlayerId(i.trim().parse().map_err(|_| bad())?),
            from,
            to,
        })
    }
}

impl FaultSchedule {
    /// Checks every fault against the run (`players`, `ticks`) and against
    /// each other (a crash of a player that is down, a restart of one that
    /// is up are refused), naming the first that cannot happen.
    pub fn new(faults: &[Fault], players: usize, ticks: u64) -> Result<Self, FaultError> {
        let mut actions = Vec::new();
        for f in faults {
            match *f {
                Fault::Crash { player, at } => actions.push((at, Action::Crash(player))),
                Fault::Restart { player, at } => actions.push((at, Action::Restart(player))),
                Fault::Cut { player, from, to } => {
                    // A cut ending past the last tick is a mistake, not a
                    // cut to the end (which ends at `ticks`).
                    if to > ticks {
                        return Err(FaultError::Tick { at: to, ticks });
                    }
                    actions.push((from, Action::Cut(player)));
                    // The supervisor restarts it when its links are back,
                    // unless the run is over by then.
                    if to < ticks {
                        actions.push((to + 1, Action::Restart(player)));
                    }
                }
            }
        }
        // Stable: within a tick, faults keep the order they were given in.
        actions.sort_by_key(|&(at, _)| at);
        let mut down = vec![false; players];
        for &(at, action) in &actions {
            let (player, wants_down) = match action {
                Action::Crash(p) | Action::Cut(p) => (p, false),
                Action::Restart(p) => (p, true),
            };
            let Some(is_down) = down.get_mut(player.index()) else {
                return Err(FaultError::NoSuchPlayer {
                    player: player.0,
                    players,
                });
            };
            if !(1..=ticks).contains(&at) {
                return Err(FaultError::Tick { at, ticks });
            }
            if *is_down != wants_down {
                return Err(FaultError::State {
                    player: player.0,
                    at,
                    state: if *is_down { "already down" } else { "not down" },
                });
            }
            *is_down = !*is_down;
        }
        Ok(FaultSchedule { actions })
    }

    /// No fault scheduled.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// The actions before tick `k` is issued, in order.
    pub(crate) fn at(&self, k: u64) -> impl Iterator<Item = Action> + '_ {
        self.actions
            .iter()
            .filter(move |(at, _)| *at == k)
            .map(|&(_, a)| a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_parse_and_impossible_ones_are_refused_by_name() {
        assert_eq!(Fault::parse_at("crash", "2@300"), Ok((PlayerId(2), 300)));
        assert!(Fault::parse_at("crash", "2:300")
            .unwrap_err()
            .to_string()
            .contains("PLAYER@TICK"));
        assert_eq!(
            Fault::parse_cut("1@5..9"),
            Ok(Fault::Cut {
                player: PlayerId(1),
                from: 5,
                to: 9
            })
        );
        assert!(Fault::parse_cut("1@9..5").is_err());
        let cut = |to| Fault::Cut {
            player: PlayerId(1),
            from: 5,
            to,
        };
        assert!(FaultSchedule::new(&[cut(100)], 3, 100).is_ok());
        assert_eq!(
            FaultSchedule::new(&[cut(101)], 3, 100)
                .unwrap_err()
                .to_string(),
            "invalid fault at tick 101: must be in 1..=100 (tick 0 starts every player)"
        );
        let crash = |p, at| Fault::Crash {
            player: PlayerId(p),
            at,
        };
        let restart = |p, at| Fault::Restart {
            player: PlayerId(p),
            at,
        };
        assert!(FaultSchedule::new(&[crash(2, 10), restart(2, 20)], 5, 100).is_ok());
        assert_eq!(
            FaultSchedule::new(&[restart(2, 20)], 5, 100),
            Err(FaultError::State {
                player: 2,
                at: 20,
                state: "not down"
            })
        );
        assert_eq!(
            FaultSchedule::new(&[crash(2, 10), crash(2, 20)], 5, 100),
            Err(FaultError::State {
                player: 2,
                at: 20,
                state: "already down"
            })
        );
        assert_eq!(
            FaultSchedule::new(&[crash(7, 10)], 5, 100),
            Err(FaultError::NoSuchPlayer {
                player: 7,
                players: 5
            })
        );
        assert_eq!(
            FaultSchedule::new(&[crash(1, 0)], 5, 100),
            Err(FaultError::Tick { at: 0, ticks: 100 })
        );
        // A cut restarts the player after it, unless the run is over.
        let s = FaultSchedule::new(&[Fault::parse_cut("1@5..9").unwrap()], 5, 100).unwrap();
        assert_eq!(s.at(5).collect::<Vec<_>>(), vec![Action::Cut(PlayerId(1))]);
        assert_eq!(
            s.at(10).collect::<Vec<_>>(),
            vec![Action::Restart(PlayerId(1))]
        );
        let s = FaultSchedule::new(&[Fault::parse_cut("1@5..100").unwrap()], 5, 100).unwrap();
        assert_eq!(s.at(101).count(), 0);
    }
}
