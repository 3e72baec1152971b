//! A hostile link: inputs that no honest process would send, mixed into a
//! run at a seeded rate.
//!
//! Anything on an unauthenticated bus can be forged by whoever knows the
//! run's id, so the state machines must refuse every input they can tell
//! apart from a genuine one, whatever its values, and be left exactly as
//! they were. [`AdversaryLink`] draws such inputs: after every real message
//! the simulator delivers, `rate` hostile ones on average (`nashtrack sim
//! --adversary RATE`), each aimed at a random player or at the coordinator
//! and wrong in one way an honest sender never is:
//!
//! - a sender that is not a player, or not a neighbour of the receiver;
//! - a vector of the wrong length, or with a non-finite entry;
//! - a tick, step or tick number out of range: `k = 0`, `k` past the run
//!   (up to `2^64 - 1`), `s >= tau` (up to `2^32 - 1`), a stale `k`, or one
//!   further ahead than any neighbour can be;
//! - a tick whose `t` is not `k h`, or for a tick other than the expected
//!   one; a stop from a coordinator two or more ticks away; a rejoin in a
//!   run that is not fault tolerant;
//! - the message just delivered again with another vector (a duplicate;
//!   the same one again is a repeat, which changes nothing);
//! - a report or a divergence for a tick other than the current one, or
//!   from a player that already reported it.
//!
//! What it does not draw is a well-formed message with the right sender,
//! tick and step before the real one: without authentication that is
//! indistinguishable from the real one (docs/reliability.md).
//!
//! Every drawn input must be refused; one that is accepted stops the run
//! with [`crate::SimError::AdversaryAccepted`], since it would be a hole in
//! a state machine.

use std::collections::BTreeMap;

use nashtrack_core::player::WINDOW;
use nashtrack_core::seed::SeedStream;
use nashtrack_core::{Coordinator, Player, PlayerId, Rejected};

/// One hostile input, as it reaches a state machine (after the envelope
/// was decoded): `to` is the receiving player, `from` the claimed sender.
#[derive(Clone, Debug, PartialEq)]
pub enum Hostile {
    /// A tick.
    Tick {
        /// The player it is sent to.
        to: PlayerId,
        /// The tick.
        k: u64,
        /// The instant it carries.
        t: f64,
    },
    /// An iterate.
    Iterate {
        /// The player it is sent to.
        to: PlayerId,
        /// The sender it claims.
        from: PlayerId,
        /// The tick.
        k: u64,
        /// The step.
        s: u32,
        /// The vector.
        x: Vec<f64>,
    },
    /// A rejoin instruction.
    Rejoin {
        /// The player it is sent to.
        to: PlayerId,
        /// The tick to rejoin at.
        k: u64,
        /// The estimate to restart from.
        x: Vec<f64>,
    },
    /// A stop.
    Stop {
        /// The player it is sent to.
        to: PlayerId,
        /// The tick it names.
        k: u64,
    },
    /// A report to the coordinator.
    Report {
        /// The sender it claims.
        from: PlayerId,
        /// The tick.
        k: u64,
        /// The estimate.
        x: Vec<f64>,
    },
    /// A divergence notice to the coordinator.
    Diverged {
        /// The sender it claims.
        from: PlayerId,
        /// The tick.
        k: u64,
        /// The step.
        s: u32,
    },
}

/// One line for a message: what it is, to whom, and the values that make
/// it hostile (a vector by its length and its first non-finite entry, not
/// dumped whole).
impl std::fmt::Display for Hostile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let vector = |x: &[f64]| match x.iter().position(|v| !v.is_finite()) {
            Some(i) => format!("{} entries, entry {i} = {}", x.len(), x[i]),
            None => format!("{} entries, all finite", x.len()),
        };
        match self {
            Hostile::Tick { to, k, t } => write!(f, "a tick to {to}: k = {k}, t = {t:e}"),
            Hostile::Iterate { to, from, k, s, x } => write!(
                f,
                "an iterate to {to} from {from}: k = {k}, s = {s}, {}",
                vector(x)
            ),
            Hostile::Rejoin { to, k, x } => {
                write!(f, "a rejoin to {to}: k = {k}, {}", vector(x))
            }
            Hostile::Stop { to, k } => write!(f, "a stop to {to}: k = {k}"),
            Hostile::Report { from, k, x } => write!(
                f,
                "a report to the coordinator from {from}: k = {k}, {}",
                vector(x)
            ),
            Hostile::Diverged { from, k, s } => write!(
                f,
                "a divergence notice to the coordinator from {from}: k = {k}, s = {s}"
            ),
        }
    }
}

impl Hostile {
    /// The player it is aimed at (`None`: the coordinator).
    pub fn target(&self) -> Option<PlayerId> {
        match self {
            Hostile::Tick { to, .. }
            | Hostile::Iterate { to, .. }
            | Hostile::Rejoin { to, .. }
            | Hostile::Stop { to, .. } => Some(*to),
            Hostile::Report { .. } | Hostile::Diverged { .. } => None,
        }
    }

    /// Hands the input to its target. `Ok` means it was accepted; for a
    /// report that completes a tick, that tick's row is lost.
    ///
    /// # Panics
    ///
    /// If `to` is not a player of `players` (the receiver is a process,
    /// not a field of the message).
    pub fn apply(
        &self,
        players: &mut [Player],
        coordinator: &mut Coordinator,
    ) -> Result<(), Rejected> {
        match self {
            Hostile::Tick { to, k, t } => players[to.index()].handle_tick(*k, *t),
            Hostile::Iterate { to, from, k, s, x } => {
                players[to.index()].handle_iterate(*from, *k, *s, x)
            }
            Hostile::Rejoin { to, k, x } => players[to.index()].rejoin(*k, x),
            Hostile::Stop { to, k } => players[to.index()].handle_stop(*k, false, "forged"),
            Hostile::Report { from, k, x } => coordinator.handle_report(*from, *k, x).map(|_| ()),
            Hostile::Diverged { from, k, s } => {
                coordinator.handle_diverged(*from, *k, *s).map(|_| ())
            }
        }
    }
}

/// What the adversary did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct AdversaryStats {
    /// Hostile inputs delivered.
    pub sent: u64,
    /// Refused inputs by reason ([`Rejected::reason`]).
    pub refused: BTreeMap<&'static str, u64>,
}

impl AdversaryStats {
    /// Every refusal, whatever the reason.
    pub fn refused_total(&self) -> u64 {
        self.refused.values().sum()
    }
}

/// The run's public facts an attacker can learn by listening.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RunFacts {
    pub players: usize,
    /// Entries of an estimate (`N d`): reports and rejoins.
    pub len: usize,
    /// Entries of an iterate: the estimate, and in a game with shared
    /// constraints two more per constraint (`[x, lambda, z]`;
    /// [`Player::iterate_len`]).
    pub iterate_len: usize,
    /// Steps per tick (prediction rounds plus correction steps).
    pub tau: u32,
    pub ticks: u64,
    pub h: f64,
    /// The players are fault tolerant: they take a tick ahead (catching
    /// up) and a well-formed rejoin ahead, so those are not drawn.
    pub tolerant: bool,
    /// Which ticks' reports carry the estimates (`--report-every`).
    pub reporting: nashtrack_core::policy::Reporting,
}

/// The message the simulator delivered just before the attack, which the
/// adversary may replay.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Delivered {
    pub to: PlayerId,
    pub from: PlayerId,
    pub k: u64,
    pub s: u32,
}

/// The player an input is aimed at, as an attacker can see it.
struct Target {
    to: PlayerId,
    /// The tick it is correcting, or expects next.
    now: u64,
    /// The tick it expects next, between ticks.
    expected: Option<u64>,
    neighbours: Vec<PlayerId>,
    /// One of them, drawn.
    neighbour: PlayerId,
}

/// The highest adversary rate, hostile inputs per real message.
pub const MAX_RATE: f64 = 1000.0;

/// Checks an adversary rate (`--adversary`): finite, in [0, [`MAX_RATE`]].
pub fn check_rate(rate: f64) -> Result<f64, nashtrack_core::ConfigError> {
    match rate.is_finite() && (0.0..=MAX_RATE).contains(&rate) {
        true => Ok(rate),
        false => Err(nashtrack_core::ConfigError::Range {
            field: "adversary",
            allowed: "a rate in [0, 1000] hostile inputs per message",
            got: nashtrack_core::settings::shown(rate),
        }),
    }
}

/// A seeded source of hostile inputs, `rate` per real message on average.
#[derive(Debug)]
pub struct AdversaryLink {
    rate: f64,
    rng: SeedStream,
    stats: AdversaryStats,
}

/// Extreme tick numbers: near 2^63 and 2^64, where `(k - 1) tau + s`
/// overflowed before issue #12.
const EXTREME_K: [u64; 5] = [1 << 63, (1 << 63) + 1, u64::MAX, u64::MAX - 1, 1 << 62];

impl AdversaryLink {
    /// `rate >= 0` hostile inputs per real message, drawn from `seed`.
    pub fn new(rate: f64, seed: u64) -> Self {
        AdversaryLink {
            rate,
            rng: SeedStream::new(seed, 7, 0),
            stats: AdversaryStats::default(),
        }
    }

    /// What was sent and refused so far.
    pub fn stats(&self) -> &AdversaryStats {
        &self.stats
    }

    /// How many hostile inputs follow one real message.
    pub(crate) fn count(&mut self) -> u64 {
        let whole = self.rate.floor();
        let extra = (self.rng.next_f64() < self.rate - whole) as u64;
        whole as u64 + extra
    }

    pub(crate) fn record(&mut self, r: &Rejected) {
        self.stats.sent += 1;
        *self.stats.refused.entry(r.reason().name()).or_default() += 1;
    }

    fn below(&mut self, n: u64) -> u64 {
        match n {
            0 => 0,
            n => self.rng.next_u64() % n,
        }
    }

    fn extreme_k(&mut self, facts: &RunFacts) -> u64 {
        match self.below(EXTREME_K.len() as u64 + 2) as usize {
            i if i < EXTREME_K.len() => EXTREME_K[i],
            i if i == EXTREME_K.len() => facts.ticks + 1,
            _ => facts.ticks + 1 + self.rng.next_u64() % (u64::MAX - facts.ticks - 1),
        }
    }

    fn bad_step(&mut self, facts: &RunFacts) -> u32 {
        match self.below(3) {
            0 => facts.tau,
            1 => u32::MAX,
            _ => facts.tau + (self.rng.next_u64() % (u32::MAX - facts.tau) as u64) as u32,
        }
    }

    /// A well-formed estimate (reports, rejoins).
    fn honest_vector(&mut self, facts: &RunFacts) -> Vec<f64> {
        self.honest_of(facts.len)
    }

    /// A well-formed iterate: as long as an honest one, which in a game
    /// with shared constraints is longer than an estimate.
    fn honest_iterate(&mut self, facts: &RunFacts) -> Vec<f64> {
        self.honest_of(facts.iterate_len)
    }

    fn honest_of(&mut self, len: usize) -> Vec<f64> {
        (0..len).map(|_| self.rng.uniform(-10.0, 10.0)).collect()
    }

    fn unknown_sender(&mut self, facts: &RunFacts) -> PlayerId {
        let n = facts.players as u64;
        PlayerId((n + self.below(u32::MAX as u64 - n)) as u32)
    }

    /// An estimate (a rejoin's) that is wrong in length or holds a
    /// non-finite entry.
    fn bad_vector(&mut self, facts: &RunFacts) -> Vec<f64> {
        self.bad_vector_for(facts, facts.len)
    }

    /// An iterate that is wrong in length or holds a non-finite entry: the
    /// length refused is the iterate's, `[x, lambda, z]` in a game with
    /// shared constraints, not the estimate's (a vector of the estimate's
    /// length is then wrong too, and may be drawn).
    fn bad_iterate(&mut self, facts: &RunFacts) -> Vec<f64> {
        self.bad_vector_for(facts, facts.iterate_len)
    }

    /// A vector whose length is not `want` or, when `want` is not zero,
    /// one of length `want` with a non-finite entry. A report on a tick
    /// that `--report-every` leaves out is empty: only a longer one is bad.
    fn bad_vector_for(&mut self, facts: &RunFacts, want: usize) -> Vec<f64> {
        let longest = facts.len.max(facts.iterate_len);
        if want == 0 || self.below(2) == 0 {
            let mut len = self.below(2 * longest as u64 + 3) as usize;
            if len == want {
                len += 1;
            }
            vec![1.0; len]
        } else {
            let mut x = self.honest_of(want);
            let at = self.below(want as u64) as usize;
            x[at] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][self.below(3) as usize];
            x
        }
    }

    /// Draws one input that `players` and `coordinator`, as they are now,
    /// must refuse. `last` is the message just delivered, if any.
    pub(crate) fn draw(
        &mut self,
        facts: &RunFacts,
        players: &[Player],
        coordinator: &Coordinator,
        last: Option<(Delivered, &[f64])>,
    ) -> Hostile {
        let to = PlayerId(self.below(facts.players as u64) as u32);
        let p = &players[to.index()];
        let neighbours: Vec<PlayerId> = p.neighbours().collect();
        let at = Target {
            to,
            now: p.current_tick().unwrap_or(0),
            expected: p.next_tick(),
            neighbour: neighbours[self.below(neighbours.len() as u64) as usize],
            neighbours,
        };
        match self.below(12) {
            v @ 0..=5 => self.draw_iterate(v, facts, &at, last),
            v @ 6..=7 => self.draw_tick(v, facts, &at),
            v @ 8..=9 => self.draw_rejoin_or_stop(v, facts, &at),
            v => self.draw_for_coordinator(v, facts, &at, coordinator),
        }
    }

    /// Iterates, each wrong in one way.
    fn draw_iterate(
        &mut self,
        variant: u64,
        facts: &RunFacts,
        at: &Target,
        last: Option<(Delivered, &[f64])>,
    ) -> Hostile {
        let Target {
            to,
            now,
            neighbour,
            ref neighbours,
            ..
        } = *at;
        match variant {
            0 => {
                let strangers: Vec<PlayerId> = (0..facts.players as u32)
                    .map(PlayerId)
                    .filter(|j| !neighbours.contains(j))
                    .collect();
                let from = match strangers.is_empty() || self.below(2) == 0 {
                    true => self.unknown_sender(facts),
                    false => strangers[self.below(strangers.len() as u64) as usize],
                };
                Hostile::Iterate {
                    to,
                    from,
                    k: now.max(1),
                    s: 0,
                    x: self.honest_iterate(facts),
                }
            }
            1 => Hostile::Iterate {
                to,
                from: neighbour,
                k: now.max(1),
                s: 0,
                x: self.bad_iterate(facts),
            },
            2 => {
                // Stale: any tick before the one the receiver is at.
                let k = self.below(now);
                self.neighbour_iterate(facts, at, k)
            }
            3 => {
                // Past the run, or further ahead than the receive window.
                let ahead = now + WINDOW as u64 + 2;
                let k = if ahead <= facts.ticks && self.below(2) == 0 {
                    ahead + self.below(facts.ticks - ahead + 1)
                } else {
                    self.extreme_k(facts)
                };
                self.neighbour_iterate(facts, at, k)
            }
            4 => {
                let s = self.bad_step(facts);
                let x = self.honest_iterate(facts);
                Hostile::Iterate {
                    to,
                    from: neighbour,
                    k: now.max(1),
                    s,
                    x,
                }
            }
            _ => match last {
                // The iterate just delivered, with another vector: a
                // duplicate. (The same vector again is a repeat, taken once
                // and changing nothing: docs/protocol.md, "Repeats".)
                Some((d, x)) => {
                    let mut x = x.to_vec();
                    if let Some(v) = x.first_mut() {
                        *v = if *v == 0.0 { 1.0 } else { -*v };
                    }
                    Hostile::Iterate {
                        to: d.to,
                        from: d.from,
                        k: d.k,
                        s: d.s,
                        x,
                    }
                }
                None => Hostile::Rejoin {
                    to,
                    k: now + 1,
                    x: self.bad_vector(facts),
                },
            },
        }
    }

    /// A well-formed iterate of the drawn neighbour at tick `k`, any step:
    /// for the variants whose `k` alone is wrong.
    fn neighbour_iterate(&mut self, facts: &RunFacts, at: &Target, k: u64) -> Hostile {
        let s = self.below(facts.tau as u64) as u32;
        let x = self.honest_iterate(facts);
        Hostile::Iterate {
            to: at.to,
            from: at.neighbour,
            k,
            s,
            x,
        }
    }

    /// Ticks: not the one expected, or with a wrong t.
    fn draw_tick(&mut self, variant: u64, facts: &RunFacts, at: &Target) -> Hostile {
        let Target {
            to, now, expected, ..
        } = *at;
        match variant {
            6 => {
                let mut k = match self.below(3) {
                    0 => self.extreme_k(facts),
                    // A tolerant player catches up with a tick ahead.
                    _ if facts.tolerant && now == 0 => self.extreme_k(facts),
                    _ if facts.tolerant => self.below(now),
                    _ => self.below(facts.ticks + 2),
                };
                if Some(k) == expected {
                    k += 1 + self.below(3);
                }
                Hostile::Tick {
                    to,
                    k,
                    t: k as f64 * facts.h,
                }
            }
            _ => {
                let k = expected.unwrap_or(now);
                let good = k as f64 * facts.h;
                let t = match self.below(3) {
                    0 => f64::NAN,
                    1 => f64::from_bits(good.to_bits() ^ 1),
                    _ => good + facts.h,
                };
                Hostile::Tick { to, k, t }
            } // A rejoin in a lockstep run, or a stop from afar.
        }
    }

    /// A rejoin in a lockstep run (in a tolerant one, a malformed one or
    /// one that is not ahead), or a stop from a coordinator two or more
    /// ticks away (in a tolerant run, for another tick than the last).
    fn draw_rejoin_or_stop(&mut self, variant: u64, facts: &RunFacts, at: &Target) -> Hostile {
        let Target { to, now, .. } = *at;
        match variant {
            // A rejoin in a lockstep run; in a tolerant one, a malformed
            // one, or one that is not ahead.
            8 => match (facts.tolerant, self.below(2)) {
                (false, _) => Hostile::Rejoin {
                    to,
                    k: self.below(facts.ticks + 2),
                    x: self.honest_vector(facts),
                },
                (true, 0) => Hostile::Rejoin {
                    to,
                    k: now + 1,
                    x: self.bad_vector(facts),
                },
                (true, _) => Hostile::Rejoin {
                    to,
                    k: self.below(now),
                    x: self.honest_vector(facts),
                },
            },
            _ => {
                // A tolerant player takes the last tick's stop from any
                // tick (a restarted one may lag that far): not from afar.
                let top = match facts.tolerant {
                    true => facts.ticks.saturating_sub(1),
                    false => facts.ticks,
                };
                let k = match (now >= 2, self.below(2)) {
                    (true, 0) => self.below(now - 1),
                    _ if now + 2 <= top && self.below(2) == 0 => {
                        now + 2 + self.below(top - now - 1)
                    }
                    _ => self.extreme_k(facts),
                };
                Hostile::Stop { to, k }
            }
        }
    }

    /// Reports and divergences the coordinator must refuse.
    fn draw_for_coordinator(
        &mut self,
        variant: u64,
        facts: &RunFacts,
        at: &Target,
        coordinator: &Coordinator,
    ) -> Hostile {
        let to = at.to;
        match variant {
            10 => {
                let current = coordinator.current().map(|t| t.k).unwrap_or(0);
                let reported: Vec<PlayerId> = (0..facts.players as u32)
                    .map(PlayerId)
                    .filter(|i| !coordinator.waiting_for().any(|w| w == *i))
                    .collect();
                match self.below(5) {
                    0 => Hostile::Report {
                        from: self.unknown_sender(facts),
                        k: current,
                        x: self.honest_vector(facts),
                    },
                    1 => Hostile::Report {
                        from: to,
                        k: current,
                        x: {
                            let full = facts.reporting.full(current);
                            self.bad_vector_for(facts, if full { facts.len } else { 0 })
                        },
                    },
                    2 if current > 0 => Hostile::Report {
                        from: to,
                        k: self.below(current),
                        x: self.honest_vector(facts),
                    },
                    3 if !reported.is_empty() => Hostile::Report {
                        from: reported[self.below(reported.len() as u64) as usize],
                        k: current,
                        x: self.honest_vector(facts),
                    },
                    _ => {
                        let k = match self.below(2) {
                            0 => current + 1 + self.below(facts.ticks + 1),
                            _ => self.extreme_k(facts),
                        };
                        let x = self.honest_vector(facts);
                        Hostile::Report { from: to, k, x }
                    }
                }
            }
            _ => {
                let current = coordinator.current().map(|t| t.k).unwrap_or(0);
                match self.below(3) {
                    0 => Hostile::Diverged {
                        from: self.unknown_sender(facts),
                        k: current,
                        s: 0,
                    },
                    1 => {
                        let s = self.bad_step(facts);
                        Hostile::Diverged {
                            from: to,
                            k: current,
                            s,
                        }
                    }
                    _ => {
                        let k = match current {
                            0 => self.extreme_k(facts),
                            c => [self.below(c), c + 1, self.extreme_k(facts)]
                                [self.below(3) as usize],
                        };
                        Hostile::Diverged { from: to, k, s: 0 }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use nashtrack_core::games::ScenarioKind;
    use nashtrack_core::graph::GraphKind;
    use nashtrack_core::{Row, RunSpec, Settings};
    use proptest::prelude::*;

    use super::*;
    use crate::{run_rows, LinkFaults, SimError, Simulation};

    fn spec(scenario: ScenarioKind, graph: GraphKind, players: usize, tau: u32) -> RunSpec {
        let mut s = Settings::paper();
        s.scenario = scenario;
        s.graph = graph;
        s.players = players;
        s.dim = scenario.fixed_dim().unwrap_or(2);
        s.tau = tau;
        s.q = 3;
        s.eps = 0.05;
        s.ticks = 60;
        s.validate().unwrap()
    }

    fn rows_of(sim: &mut Simulation) -> Result<Vec<Row>, SimError> {
        let mut rows = Vec::new();
        sim.run(&mut |r: &Row, _: &Coordinator| rows.push(r.clone()))?;
        Ok(rows)
    }

    use crate::row_bits as bits;

    #[test]
    fn a_seeded_adversary_is_refused_for_every_reason_and_changes_no_row() {
        for (spec, strangers) in [
            (spec(ScenarioKind::Robots, GraphKind::Ring, 5, 2), true),
            (spec(ScenarioKind::Quadratic, GraphKind::Path, 4, 3), true),
            (
                spec(ScenarioKind::Cournot, GraphKind::Complete, 4, 1),
                false,
            ),
            // Empty reports between full ones: an empty one is honest
            // there, so only a longer one may be drawn as bad.
            (
                {
                    let mut s = spec(ScenarioKind::Robots, GraphKind::Ring, 5, 2)
                        .settings()
                        .clone();
                    s.policy.report_every = 3;
                    // Long enough that an empty report from a player yet
                    // to report is drawn (it was, at this seed, before the
                    // adversary knew the cadence).
                    s.ticks = 600;
                    s.validate().unwrap()
                },
                true,
            ),
        ] {
            let honest = run_rows(&spec).unwrap();
            let mut sim = Simulation::new(&spec).unwrap().with_adversary(3.0, 11);
            let attacked = rows_of(&mut sim).unwrap();
            assert_eq!(bits(&attacked), bits(&honest));
            let stats = sim.adversary_stats().unwrap();
            assert_eq!(stats.refused_total(), stats.sent);
            assert!(stats.sent > 1_000, "{stats:?}");
            let mut reasons = vec![
                "unknown sender",
                "wrong dimension",
                "non-finite",
                "stale",
                "future",
                "beyond the run",
                "bad step",
                "duplicate",
                "bad tick time",
                "not fault tolerant",
            ];
            if strangers {
                reasons.push("not a neighbour");
            }
            for r in reasons {
                assert!(
                    stats.refused.get(r).copied().unwrap_or(0) > 0,
                    "no {r}: {stats:?}"
                );
            }
        }
    }

    #[test]
    fn an_adversary_over_lossy_links_changes_nothing_either() {
        let spec = spec(ScenarioKind::Robots, GraphKind::Ring, 5, 2);
        let faults = LinkFaults {
            drop: 0.2,
            late: 0.2,
            delay: 2,
            seed: 3,
        };
        let plain = rows_of(&mut Simulation::with_faults(&spec, faults).unwrap()).unwrap();
        let mut sim = Simulation::with_faults(&spec, faults)
            .unwrap()
            .with_adversary(0.5, 4);
        assert_eq!(bits(&rows_of(&mut sim).unwrap()), bits(&plain));
        assert!(sim.adversary_stats().unwrap().sent > 300);
    }

    /// Values at the edges of their types, small ones and anything.
    fn any_k(ticks: u64) -> impl Strategy<Value = u64> {
        prop_oneof![
            0..ticks + 3,
            Just(u64::MAX),
            Just(u64::MAX - 1),
            (1u64 << 63) - 1..=(1u64 << 63) + 1,
            any::<u64>(),
        ]
    }

    fn any_s(tau: u32) -> impl Strategy<Value = u32> {
        prop_oneof![0..tau + 2, Just(u32::MAX), any::<u32>()]
    }

    fn any_sender(players: u32) -> impl Strategy<Value = PlayerId> {
        prop_oneof![0..players + 1, Just(u32::MAX), any::<u32>()].prop_map(PlayerId)
    }

    fn any_x(len: usize) -> impl Strategy<Value = Vec<f64>> {
        let value = prop_oneof![8 => -10.0..10.0f64, 1 => any::<f64>()];
        prop_oneof![
            4 => proptest::collection::vec(value.clone(), len),
            1 => proptest::collection::vec(value, 0..2 * len + 2),
        ]
    }

    fn any_input(
        players: u32,
        len: usize,
        tau: u32,
        ticks: u64,
        h: f64,
    ) -> impl Strategy<Value = Hostile> {
        let to = (0..players).prop_map(PlayerId);
        prop_oneof![
            1 => (to.clone(), any_k(ticks), any::<bool>(), any::<f64>()).prop_map(move |(to, k, exact, t)| {
                Hostile::Tick {
                    to,
                    k,
                    t: if exact { k as f64 * h } else { t },
                }
            }),
            3 => (to.clone(), any_sender(players), any_k(ticks), any_s(tau), any_x(len))
                .prop_map(|(to, from, k, s, x)| Hostile::Iterate { to, from, k, s, x }),
            1 => (to.clone(), any_k(ticks), any_x(len)).prop_map(|(to, k, x)| Hostile::Rejoin { to, k, x }),
            1 => (to, any_k(ticks)).prop_map(|(to, k)| Hostile::Stop { to, k }),
            1 => (any_sender(players), any_k(ticks), any_x(len))
                .prop_map(|(from, k, x)| Hostile::Report { from, k, x }),
            1 => (any_sender(players), any_k(ticks), any_s(tau))
                .prop_map(|(from, k, s)| Hostile::Diverged { from, k, s }),
        ]
    }

    /// Whether an honest process could have sent `input` at some point of
    /// the run: the only inputs a state machine may take from outside.
    fn plausible(input: &Hostile, spec: &RunSpec) -> bool {
        let s = &spec.settings();
        let len = spec.game().shape().len();
        let vector = |x: &[f64]| x.len() == len && x.iter().all(|v| v.is_finite());
        let player = |p: PlayerId| p.index() < s.players;
        match input {
            Hostile::Tick { k, t, .. } => {
                *k <= s.ticks && t.to_bits() == (*k as f64 * s.h).to_bits()
            }
            Hostile::Iterate {
                to,
                from,
                k,
                s: step,
                x,
            } => {
                spec.graph().neighbours(*to).iter().any(|(j, _)| j == from)
                    && (1..=s.ticks).contains(k)
                    && *step < s.tau
                    && vector(x)
            }
            // Lockstep players never take a rejoin.
            Hostile::Rejoin { .. } => false,
            Hostile::Stop { k, .. } => *k <= s.ticks,
            Hostile::Report { from, k, x } => player(*from) && *k <= s.ticks && vector(x),
            Hostile::Diverged { from, k, s: step } => {
                player(*from) && *k <= s.ticks && *step < s.tau
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(128))]

        /// Arbitrary inputs interleaved with an honest run: no panic (with
        /// overflow checks on, as in every test build), a refused input
        /// leaves its target exactly as it was, only an input an honest
        /// process could have sent is ever taken, and when none is taken
        /// the rows are the honest run's to the bit.
        #[test]
        fn arbitrary_inputs_never_panic_and_refusals_change_nothing(
            tau in 1u32..4,
            per_message in 1usize..3,
            inputs in proptest::collection::vec(any_input(4, 8, 4, 14, 0.1), 1..300),
        ) {
            let mut s = Settings::paper();
            s.scenario = ScenarioKind::Quadratic;
            s.players = 4;
            s.dim = 2;
            s.tau = tau;
            s.q = 2;
            s.ticks = 12;
            let spec = s.validate().unwrap();
            let honest = run_rows(&spec).unwrap();
            // Those an honest process could never send are all refused,
            // and the run is the honest one.
            let impossible: Vec<Hostile> =
                inputs.iter().filter(|i| !plausible(i, &spec)).cloned().collect();
            let count = impossible.len();
            let mut sim = Simulation::new(&spec).unwrap().with_inputs(impossible, per_message);
            prop_assert_eq!(bits(&rows_of(&mut sim).unwrap()), bits(&honest));
            prop_assert!(sim.outcomes().iter().all(|o| o.result.is_err() && o.unchanged));
            // Every input was replayed unless the run ran out of real
            // messages first: 13 ticks give at least 104 (a tick and a
            // report per player each), `per_message` inputs after each.
            prop_assert!(sim.outcomes().len() >= count.min(104 * per_message));
            // All of them, whatever they are.
            let mut sim = Simulation::new(&spec).unwrap().with_inputs(inputs, per_message);
            let result = rows_of(&mut sim);
            let mut taken = 0;
            for o in sim.outcomes() {
                match &o.result {
                    Err(_) => prop_assert!(o.unchanged, "refused but changed: {o:?}"),
                    Ok(()) => {
                        taken += 1;
                        prop_assert!(plausible(&o.input, &spec), "took an impossible input: {o:?}");
                    }
                }
            }
            if taken == 0 {
                prop_assert_eq!(bits(&result.unwrap()), bits(&honest));
            }
        }
    }
}
