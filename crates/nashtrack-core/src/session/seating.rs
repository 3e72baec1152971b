//! The coordinator process's seating: who is ready, when the run starts,
//! whose settings are refused, who is lost and who is back, and its
//! start-up and tick timeouts. The referee itself (ticks, reports, the
//! loss policy) is [`crate::Coordinator`]; pacing in real time and what
//! watchers are sent are still the coordinator process's (issue #23).

use std::collections::BTreeSet;
use std::time::Duration;

use crate::fingerprint::Fingerprint;
use crate::PlayerId;

/// A player's liveliness token, as the coordinator sees it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlayerToken {
    /// The player's process is up.
    Alive,
    /// The player has seen the coordinator and its neighbours.
    Ready,
}

/// What a token means for the run.
#[derive(Clone, Debug, PartialEq)]
pub enum Seated {
    /// Every player is ready: start the run (tick 0).
    Start,
    /// Player `0` is ready again after the start: it has come back (the
    /// referee says where it rejoins, if it does).
    Back(PlayerId),
    /// Player `0`'s token went after the start: it is lost (the referee's
    /// loss policy says what that does).
    Lost(PlayerId),
    /// A token carried other settings than the coordinator's (`theirs`:
    /// `None` when it does not read): the run is refused.
    Refused {
        /// The player whose token it was.
        player: PlayerId,
        /// Its fingerprint.
        theirs: Option<Fingerprint>,
    },
    /// A token of an id that is no player of the run.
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

    /// Player `i`'s `token` appeared (`present`, carrying `theirs`) or
    /// went, at `now`. `None`: nothing to do.
    pub fn handle_token(
        &mut self,
        now: Duration,
        token: PlayerToken,
        i: PlayerId,
        theirs: Option<Fingerprint>,
        present: bool,
    ) -> Option<Seated> {
        if self.over {
            return None;
        }
        if present && theirs.as_ref() != Some(&self.fingerprint) {
            return Some(Seated::Refused { player: i, theirs });
        }
        if i.0 as usize >= self.players {
            return Some(Seated::NotAPlayer);
        }
        match (token, present, self.started) {
            (PlayerToken::Ready, true, true) => Some(Seated::Back(i)),
            (PlayerToken::Ready, true, false) => {
                self.ready.insert(i.0);
                if self.ready.len() == self.players {
                    self.started = true;
                    self.last_activity = now;
                    return Some(Seated::Start);
                }
                None
            }
            (PlayerToken::Alive, true, _) => None,
            (_, false, false) => {
                self.ready.remove(&i.0);
                None
            }
            (_, false, true) => Some(Seated::Lost(i)),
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

    #[test]
    fn the_run_starts_when_every_player_is_ready_and_a_token_gone_is_a_loss_after() {
        let mut s = seating();
        let fp = Some(s.fingerprint().clone());
        let ready = |s: &mut Seating, i, present| {
            s.handle_token(S, PlayerToken::Ready, PlayerId(i), fp.clone(), present)
        };
        assert_eq!(ready(&mut s, 0, true), None);
        assert_eq!(ready(&mut s, 1, true), None);
        // A player that leaves before the start is no longer ready.
        assert_eq!(ready(&mut s, 1, false), None);
        assert_eq!(ready(&mut s, 2, true), None);
        assert_eq!(s.ready(), &[0, 2].into());
        assert_eq!(ready(&mut s, 1, true), Some(Seated::Start));
        assert!(s.started());
        assert_eq!(ready(&mut s, 1, false), Some(Seated::Lost(PlayerId(1))));
        assert_eq!(ready(&mut s, 1, true), Some(Seated::Back(PlayerId(1))));
        assert_eq!(ready(&mut s, 7, true), Some(Seated::NotAPlayer));
        s.finish();
        assert_eq!(ready(&mut s, 0, false), None);
    }

    #[test]
    fn other_settings_are_refused_whatever_the_token() {
        let mut s = seating();
        let mut other = Settings::paper();
        other.policy.on_player_loss = crate::policy::OnLoss::Continue;
        let theirs = Some(Fingerprint::of(&other));
        for token in [PlayerToken::Alive, PlayerToken::Ready] {
            assert_eq!(
                s.handle_token(S, token, PlayerId(2), theirs.clone(), true),
                Some(Seated::Refused {
                    player: PlayerId(2),
                    theirs: theirs.clone(),
                })
            );
        }
        assert!(matches!(
            s.handle_token(S, PlayerToken::Alive, PlayerId(9), None, true),
            Some(Seated::Refused { theirs: None, .. })
        ));
    }

    #[test]
    fn start_up_and_ticks_time_out() {
        let mut s = seating();
        let fp = Some(s.fingerprint().clone());
        s.handle_token(S, PlayerToken::Ready, PlayerId(1), fp.clone(), true);
        assert_eq!(s.poll_timeout(), Some(60 * S));
        assert_eq!(s.handle_timeout(59 * S), None);
        assert_eq!(
            s.handle_timeout(60 * S),
            Some(Waited::Startup {
                after: 60 * S,
                missing: vec![0, 2],
            })
        );
        s.handle_token(61 * S, PlayerToken::Ready, PlayerId(0), fp.clone(), true);
        // The start is activity: the tick timeout counts from it.
        s.handle_token(61 * S, PlayerToken::Ready, PlayerId(2), fp.clone(), true);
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
