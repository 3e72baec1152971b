//! The coordinator process's seating: who is ready, when the run starts,
//! whose settings are refused, who is lost and who is back, and its
//! start-up and tick timeouts. Tokens are per host (a player process is a
//! host of one): a host's tokens name the seats it holds, so its ready
//! token seats them all and its token gone loses exactly them; who holds
//! whom is what its reports are checked against ([`Seating::holds`]). The
//! referee itself (ticks, reports, the loss policy) is
//! [`crate::Coordinator`]; the coordinator's session
//! ([`super::CoordinatorSession`]) drives both.

use std::collections::BTreeSet;
use std::time::Duration;

use crate::fingerprint::Fingerprint;
use crate::PlayerId;

/// A host's liveliness token, as the coordinator sees it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlayerToken {
    /// The host's process is up.
    Alive,
    /// Every seat of the host has seen the coordinator and its neighbours.
    Ready,
}

/// What a token means for the run.
#[derive(Clone, Debug, PartialEq)]
pub enum Seated {
    /// Every player is ready: start the run (tick 0).
    Start,
    /// A host is ready again after the start: its players have come back
    /// (the referee says where each rejoins, if it does).
    Back(Vec<PlayerId>),
    /// A host's token went after the start: its players are lost (the
    /// referee's loss policy says what that does).
    Lost(Vec<PlayerId>),
    /// A token carried other settings than the coordinator's (`theirs`:
    /// `None` when it does not read): the run is refused.
    Refused {
        /// The host whose token it was (its lowest player).
        player: PlayerId,
        /// Its fingerprint.
        theirs: Option<Fingerprint>,
    },
    /// A token of no host of the run: no seats, a seat that is no player,
    /// or a host id that is not its lowest seat.
    NotAPlayer,
}

/// Why the coordinator gave up waiting.
#[derive(Clone, Debug, PartialEq)]
pub enum Waited {
    /// Not every player was ready in time.
    Startup {
        /// The timeout.
        after: Duration,
        /// The players not ready.
        missing: Vec<u32>,
    },
    /// Nothing moved for the tick timeout during the run.
    Tick {
        /// The timeout.
        after: Duration,
    },
}

/// The coordinator process's seating.
#[derive(Debug)]
pub struct Seating {
    players: usize,
    fingerprint: Fingerprint,
    ready: BTreeSet<u32>,
    /// Each player's host, as the latest token naming it said.
    host_of: Vec<Option<u32>>,
    started: bool,
    over: bool,
    startup: Duration,
    tick: Duration,
    began: Duration,
    last_activity: Duration,
}

impl Seating {
    /// The seating of a run of `players` with settings `fingerprint` and
    /// the policy's `startup` and `tick` timeouts, begun at `now`.
    pub fn new(
        players: usize,
        fingerprint: Fingerprint,
        (startup, tick): (Duration, Duration),
        now: Duration,
    ) -> Seating {
        Seating {
            players,
            fingerprint,
            ready: BTreeSet::new(),
            host_of: vec![None; players],
            started: false,
            over: false,
            startup,
            tick,
            began: now,
            last_activity: now,
        }
    }

    /// The seating of `spec`'s run (its players, fingerprint and
    /// policy), begun at `now`.
    pub fn of(spec: &crate::RunSpec, now: Duration) -> Seating {
        let policy = &spec.settings.policy;
        Seating::new(
            spec.settings.players,
            Fingerprint::of_spec(spec),
            (policy.startup(), policy.tick()),
            now,
        )
    }

    /// What every token of this run must carry.
    pub fn fingerprint(&self) -> &Fingerprint {
        &self.fingerprint
    }

    /// Whether the run has started.
    pub fn started(&self) -> bool {
        self.started
    }

    /// The players ready before the start.
    pub fn ready(&self) -> &BTreeSet<u32> {
        &self.ready
    }

    /// Whether host `host` holds player `player` (its reports may speak
    /// for it).
    pub fn holds(&self, host: PlayerId, player: PlayerId) -> bool {
        self.host_of.get(player.index()).copied().flatten() == Some(host.0)
    }

    /// Host `host`'s `token`, naming its `seats` (increasing), appeared
    /// (`present`, carrying `theirs`) or went, at `now`. `None`: nothing
    /// to do.
    pub fn handle_token(
        &mut self,
        now: Duration,
        token: PlayerToken,
        (host, seats): (PlayerId, &[PlayerId]),
        theirs: Option<Fingerprint>,
        present: bool,
    ) -> Option<Seated> {
        if self.over {
            return None;
        }
        if present && theirs.as_ref() != Some(&self.fingerprint) {
            return Some(Seated::Refused {
                player: host,
                theirs,
            });
        }
        if seats.first() != Some(&host)
            || seats.iter().any(|i| i.index() >= self.players)
            || seats.windows(2).any(|w| w[0] >= w[1])
        {
            return Some(Seated::NotAPlayer);
        }
        if present {
            seats
                .iter()
                .for_each(|i| self.host_of[i.index()] = Some(host.0));
        }
        // A token gone concerns the seats it still holds: another
        // host's claim since is not undone.
        let held = || -> Vec<PlayerId> {
            seats
                .iter()
                .copied()
                .filter(|&i| self.holds(host, i))
                .collect()
        };
        match (token, present, self.started) {
            (PlayerToken::Ready, true, true) => Some(Seated::Back(seats.to_vec())),
            (PlayerToken::Ready, true, false) => {
                self.ready.extend(seats.iter().map(|i| i.0));
                if self.ready.len() == self.players {
                    self.started = true;
                    self.last_activity = now;
                    return Some(Seated::Start);
                }
                None
            }
            (PlayerToken::Alive, true, _) => None,
            (_, false, false) => {
                for i in held() {
                    self.ready.remove(&i.0);
                }
                None
            }
            (_, false, true) => {
                let lost = held();
                (!lost.is_empty()).then_some(Seated::Lost(lost))
            }
        }
    }

    /// Something moved the run on at `now` (it started, a report was
    /// taken, a tick was completed).
    pub fn handle_activity(&mut self, now: Duration) {
        self.last_activity = now;
    }

    /// When the run last moved on (or began, before the start).
    pub fn last_activity(&self) -> Duration {
        self.last_activity
    }

    /// The run is over: nothing more is seated or timed.
    pub fn finish(&mut self) {
        self.over = true;
    }

    /// Whether the coordinator has waited too long at `now`.
    pub fn handle_timeout(&self, now: Duration) -> Option<Waited> {
        if self.over {
            return None;
        }
        match self.started {
            false if now.saturating_sub(self.began) >= self.startup => Some(Waited::Startup {
                after: self.startup,
                missing: (0..self.players as u32)
                    .filter(|i| !self.ready.contains(i))
                    .collect(),
            }),
            true if now.saturating_sub(self.last_activity) >= self.tick => {
                Some(Waited::Tick { after: self.tick })
            }
            _ => None,
        }
    }

    /// When [`Seating::handle_timeout`] could next say something.
    pub fn poll_timeout(&self) -> Option<Duration> {
        match (self.over, self.started) {
            (true, _) => None,
            (false, false) => Some(self.began.saturating_add(self.startup)),
            (false, true) => Some(self.last_activity.saturating_add(self.tick)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::Settings;

    const S: Duration = Duration::from_secs(1);

    fn seating() -> Seating {
        let fp = Fingerprint::of(&Settings::paper());
        Seating::new(3, fp, (60 * S, 30 * S), Duration::ZERO)
    }

    fn one(i: u32) -> [PlayerId; 1] {
        [PlayerId(i)]
    }

    #[test]
    fn the_run_starts_when_every_player_is_ready_and_a_token_gone_is_a_loss_after() {
        let mut s = seating();
        let fp = Some(s.fingerprint().clone());
        let ready = |s: &mut Seating, i, present| {
            s.handle_token(
                S,
                PlayerToken::Ready,
                (PlayerId(i), &one(i)),
                fp.clone(),
                present,
            )
        };
        assert_eq!(ready(&mut s, 0, true), None);
        assert_eq!(ready(&mut s, 1, true), None);
        // A player that leaves before the start is no longer ready.
        assert_eq!(ready(&mut s, 1, false), None);
        assert_eq!(ready(&mut s, 2, true), None);
        assert_eq!(s.ready(), &[0, 2].into());
        assert_eq!(ready(&mut s, 1, true), Some(Seated::Start));
        assert!(s.started());
        assert_eq!(
            ready(&mut s, 1, false),
            Some(Seated::Lost(vec![PlayerId(1)]))
        );
        assert_eq!(
            ready(&mut s, 1, true),
            Some(Seated::Back(vec![PlayerId(1)]))
        );
        assert_eq!(ready(&mut s, 7, true), Some(Seated::NotAPlayer));
        s.finish();
        assert_eq!(ready(&mut s, 0, false), None);
    }

    /// A host's ready token seats all its players at once, its token gone
    /// loses exactly them, and its reports may speak for them alone.
    #[test]
    fn a_host_is_seated_and_lost_with_exactly_its_players() {
        let mut s = seating();
        let fp = Some(s.fingerprint().clone());
        let host = [PlayerId(1), PlayerId(2)];
        let token = |s: &mut Seating, t, seats: &[PlayerId], present| {
            s.handle_token(S, t, (seats[0], seats), fp.clone(), present)
        };
        assert_eq!(token(&mut s, PlayerToken::Alive, &host, true), None);
        assert!(s.holds(PlayerId(1), PlayerId(2)));
        assert!(!s.holds(PlayerId(1), PlayerId(0)));
        assert_eq!(token(&mut s, PlayerToken::Ready, &host, true), None);
        assert_eq!(s.ready(), &[1, 2].into());
        assert_eq!(
            token(&mut s, PlayerToken::Ready, &one(0), true),
            Some(Seated::Start)
        );
        assert_eq!(
            token(&mut s, PlayerToken::Alive, &host, false),
            Some(Seated::Lost(host.to_vec()))
        );
        // Not a host of the run: named by another than its lowest seat,
        // out of order, or beyond the players.
        for (h, seats) in [
            (2, vec![PlayerId(1), PlayerId(2)]),
            (1, vec![PlayerId(1), PlayerId(1)]),
            (2, vec![PlayerId(2), PlayerId(3)]),
            (0, vec![]),
        ] {
            assert_eq!(
                s.handle_token(
                    S,
                    PlayerToken::Ready,
                    (PlayerId(h), &seats),
                    fp.clone(),
                    true
                ),
                Some(Seated::NotAPlayer),
                "{h} {seats:?}"
            );
        }
    }

    #[test]
    fn other_settings_are_refused_whatever_the_token() {
        let mut s = seating();
        let mut other = Settings::paper();
        other.policy.on_player_loss = crate::policy::OnLoss::Continue;
        let theirs = Some(Fingerprint::of(&other));
        for token in [PlayerToken::Alive, PlayerToken::Ready] {
            assert_eq!(
                s.handle_token(S, token, (PlayerId(2), &one(2)), theirs.clone(), true),
                Some(Seated::Refused {
                    player: PlayerId(2),
                    theirs: theirs.clone(),
                })
            );
        }
        assert!(matches!(
            s.handle_token(S, PlayerToken::Alive, (PlayerId(9), &one(9)), None, true),
            Some(Seated::Refused { theirs: None, .. })
        ));
    }

    #[test]
    fn start_up_and_ticks_time_out() {
        let mut s = seating();
        let fp = Some(s.fingerprint().clone());
        let ready = |i: u32| (PlayerId(i), [PlayerId(i)]);
        let (h, seats) = ready(1);
        s.handle_token(S, PlayerToken::Ready, (h, &seats), fp.clone(), true);
        assert_eq!(s.poll_timeout(), Some(60 * S));
        assert_eq!(s.handle_timeout(59 * S), None);
        assert_eq!(
            s.handle_timeout(60 * S),
            Some(Waited::Startup {
                after: 60 * S,
                missing: vec![0, 2],
            })
        );
        let (h, seats) = ready(0);
        s.handle_token(61 * S, PlayerToken::Ready, (h, &seats), fp.clone(), true);
        // The start is activity: the tick timeout counts from it.
        let (h, seats) = ready(2);
        s.handle_token(61 * S, PlayerToken::Ready, (h, &seats), fp.clone(), true);
        assert_eq!(s.poll_timeout(), Some(91 * S));
        assert_eq!(s.handle_timeout(90 * S), None);
        assert_eq!(
            s.handle_timeout(91 * S),
            Some(Waited::Tick { after: 30 * S })
        );
        s.finish();
        assert_eq!(s.handle_timeout(1000 * S), None);
        assert_eq!(s.poll_timeout(), None);
    }
}
