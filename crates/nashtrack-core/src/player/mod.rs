//! The player state machine of Algorithm 1.
//!
//! A [`Player`] holds only its own cost, its estimate vector `x^i` and the
//! last `memory` corrected iterates its predictor reads. It does no IO. A
//! driver feeds it ticks ([`Player::handle_tick`]) and neighbours' iterates
//! ([`Player::handle_iterate`]) and, after every call, drains
//! [`Player::poll_transmit`] until it returns `None`, sending each message
//! before asking for the next (the message borrows the player's buffers).
//!
//! One tick `k >= 1` runs, with `g` the linear step index:
//!
//! ```text
//!   after Report(k-1): predict x_{k|k-1} (eq. yuce) ─► hat x^0
//!                      send Iterate(k, 0, hat x^0) to neighbours
//!   Tick(k, t_k) arrives
//!   for s in 0..tau:
//!       wait for every neighbour's Iterate(k, s)
//!       hat x^{s+1} = correction step (eq. correctstep) at t_k
//!       send Iterate(k, s+1, hat x^{s+1}) (if s + 1 < tau)
//!   x_k = hat x^tau, pushed to the history ─► send Report(k, x_k)
//! ```
//!
//! The prediction (eq. yuce) reads only the player's own history, not
//! `t_k`, so the player makes it, and sends its step-0 iterate, as soon as
//! tick `k-1` is reported rather than when tick `k` arrives ("priming"):
//! the iterates of step 0 then cross the network while the coordinator
//! gathers reports, and a tick with `tau = 1` costs one message hop each
//! way instead of three. The values computed are the same either way. A
//! player that did not report the previous tick (it rejoined or caught up)
//! predicts when the tick arrives instead. No iterate is primed past the
//! last tick ([`Player::ending_at`]).
//!
//! Tick 0 only reports the initial estimate `x_0`. In a lossless run a
//! neighbour is at most one step ahead (it needs this player's iterate to
//! go further); past deadlines it can run further ahead, so each neighbour
//! has [`WINDOW`] step buffers and iterates beyond them are dropped.

use std::collections::VecDeque;
use std::time::Duration;

use crate::ids::{PlayerId, Shape};
use crate::predictor::{History, Predictor};

/// Step sizes and rounds of the correction step, validated by
/// [`crate::settings::Settings::validate`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Correction {
    /// Consensus step `alpha > 0`.
    pub alpha: f64,
    /// Gradient step `eps > 0`.
    pub eps: f64,
    /// Correction rounds per tick, `tau >= 1`.
    pub tau: u32,
}

/// A message the player wants sent. It borrows the player's buffers, so it
/// must be sent (copied out) before the player is called again.
#[derive(Debug, PartialEq)]
pub enum Transmit<'a> {
    /// `hat x^{i,s}_k`, for the neighbours.
    Iterate {
        /// The tick.
        k: u64,
        /// The step within the tick.
        s: u32,
        /// The vector (`N d` entries).
        x: &'a [f64],
    },
    /// The corrected `x^i_k`, for the coordinator.
    Report {
        /// The tick.
        k: u64,
        /// The corrected estimate (`N d` entries).
        x: &'a [f64],
    },
    /// The estimate stopped being finite during tick `k`, step `s`; the
    /// player stops. The coordinator ends the run with a clear error.
    Diverged {
        /// The tick.
        k: u64,
        /// The step.
        s: u32,
    },
}

pub use rejected::Rejected;

/// The largest tick number a run may have: every accepted `k` is at most
/// this, so `k + 1` and `(k - 1) tau + s` cannot overflow (`tau` is at most
/// 10^6, [`crate::settings::Settings::validate`]).
pub const MAX_TICK: u64 = 1 << 40;

pub(crate) use inbox::all_finite;
use inbox::{consensus, Inbox, Latest, CORRECTION, PREDICTION};
pub use inbox::{Received, WINDOW};

use divergence::Tell;
use phase::Phase;
use resend::Resend;

/// One player of Algorithm 1.
#[derive(Debug)]
pub struct Player {
    id: PlayerId,
    shape: Shape,
    /// The correction step's rule: the player's cost and whatever else
    /// its step reads ([`rules`]).
    rule: Box<dyn CorrectionRule>,
    correction: Correction,
    predictor: Box<dyn Predictor>,
    /// The predictor's rounds per tick; steps `0..rounds` of a tick are
    /// prediction rounds, steps `rounds..rounds + tau` correction steps.
    rounds: u32,
    /// `t` of the latest corrected iterate (what prediction rounds read).
    last_t: f64,
    history: History,
    inbox: Vec<Inbox>,
    /// `hat x^{i,s}`: the estimate being corrected.
    x: Vec<f64>,
    /// Scratch for the next correction iterate.
    next: Vec<f64>,
    phase: Phase,
    /// The driver declared the current step's deadline passed.
    deadline_passed: bool,
    /// Correction steps run with at least one neighbour's iterate missing.
    degraded_steps: u64,
    /// The last tick of the run: no iterate is primed beyond it, and no
    /// input beyond it is accepted.
    last_tick: u64,
    /// A full report every this many ticks (`--report-every`).
    report_every: u64,
    /// The sampling period `h`, if known: a tick must carry `t = k h` to
    /// the bit, as the coordinator computes it.
    h: Option<f64>,
    /// Fault-tolerant run: how long a correction step waits for missing
    /// neighbours. `Some` also makes a tick ahead of the expected one a
    /// catch-up, and rejoins accepted.
    step_deadline: Option<Duration>,
    /// The step being waited on and when the driver's clock first showed
    /// the wait ([`Player::handle_timeout`]).
    wait: Option<((u64, u32), Duration)>,
    /// What happened, for the driver ([`Player::poll_event`]).
    events: VecDeque<PlayerEvent>,
    /// The player has left the run (told the driver to).
    left: bool,
    /// What the player keeps to send again when the coordinator repeats a
    /// tick ([`Player::resending`]).
    resend: Option<Box<Resend>>,
    /// Why the estimate diverged, where the cost can say
    /// ([`Player::divergence_cause`]).
    cause: Option<String>,
}

/// What happened to a player, for its driver to act on or to log.
#[derive(Clone, Debug, PartialEq)]
pub enum PlayerEvent {
    /// Correction step `(k, s)` went on past its deadline without the
    /// iterates of `missing` neighbours (their latest ones stand in).
    DeadlinePassed {
        /// The tick.
        k: u64,
        /// The step.
        s: u32,
        /// How many neighbours' iterates were missing.
        missing: usize,
    },
    /// The run went on without this player's report: it caught up at tick
    /// `k` from its latest estimate.
    CaughtUp {
        /// The tick caught up at.
        k: u64,
    },
    /// The player rejoined the run at tick `k` with the estimate it was given.
    Rejoined {
        /// The tick rejoined at.
        k: u64,
    },
    /// Neighbour `j` is gone; a fault-tolerant player goes on with its
    /// latest iterate, a lockstep one keeps waiting (the coordinator ends
    /// the run).
    NeighbourLost {
        /// The neighbour.
        j: PlayerId,
    },
    /// The run's last tick is reported.
    Finished,
    /// The player must leave the run, for this reason. Nothing more comes.
    Leave(Leave),
}

/// Why a player leaves its run.
#[derive(Clone, Debug, PartialEq)]
pub enum Leave {
    /// The coordinator ended the run, complete (or gone after the last tick).
    Done,
    /// The coordinator aborted the run.
    Aborted {
        /// The coordinator's reason.
        reason: String,
    },
    /// The coordinator disappeared mid-run (lockstep): the run is lost.
    CoordinatorGone {
        /// The tick the player was on, if any.
        tick: Option<u64>,
    },
    /// Cut off from the run (fault tolerant): the player leaves so that its
    /// supervisor starts it again, and it rejoins with its last report
    /// (docs/reliability.md). Waiting in-process for the links to come back
    /// left players wedged in compose tests.
    CutOff {
        /// The tick the player was on, if any.
        tick: Option<u64>,
    },
}

impl Player {
    /// Builds player `id` of a game of `shape` running `rule`, with its
    /// initial state `x0` ([`CorrectionRule::state_len`] entries: the
    /// estimate `x^i_0` for the rules on full estimates) and its
    /// neighbours `(j, a_ij)`, sorted by id as
    /// [`crate::graph::Graph::neighbours`] returns them.
    pub fn new(
        id: PlayerId,
        shape: Shape,
        rule: Box<dyn CorrectionRule>,
        neighbours: &[(PlayerId, f64)],
        correction: Correction,
        predictor: Box<dyn Predictor>,
        x0: &[f64],
    ) -> Self {
        let n = rule.state_len();
        let wire = rule.iterate_len();
        debug_assert_eq!(x0.len(), n);
        let mut history = History::new(n, predictor.memory());
        history.push(x0);
        let inbox = neighbours
            .iter()
            .map(|&(j, w)| Inbox {
                id: j,
                weight: w,
                slots: std::array::from_fn(|_| vec![0.0; wire]),
                filled: [false; WINDOW],
                latest: [None, None],
                saved: [Vec::new(), Vec::new()],
                absent: false,
            })
            .collect();
        let rounds = predictor.rounds();
        Player {
            id,
            shape,
            rule,
            correction,
            predictor,
            rounds,
            last_t: 0.0,
            history,
            inbox,
            x: x0.to_vec(),
            next: vec![0.0; n],
            phase: Phase::Idle {
                next: 0,
                report: false,
                primed: false,
            },
            deadline_passed: false,
            degraded_steps: 0,
            last_tick: MAX_TICK,
            report_every: 1,
            h: None,
            step_deadline: None,
            wait: None,
            events: VecDeque::new(),
            left: false,
            resend: None,
            cause: None,
        }
    }

    /// Entries of an iterate this player sends and takes
    /// ([`CorrectionRule::iterate_len`]).
    pub fn iterate_len(&self) -> usize {
        self.rule.iterate_len()
    }

    /// The multipliers of the shared constraints (empty without them).
    pub fn multipliers(&self) -> &[f64] {
        self.rule.multipliers()
    }

    /// The correction iterate as it goes out ([`CorrectionRule::iterate`]).
    fn correction_iterate(&mut self) -> &[f64] {
        self.rule.iterate(&self.x)
    }

    /// A prediction just wrote `self.x`: the rule may amend it from the
    /// state it was predicted from.
    fn predicted(&mut self) {
        if let Some(before) = self.history.get(0) {
            self.rule.predicted(before, &mut self.x);
        }
    }

    /// Declares `last` the run's last tick, so that the player does not
    /// prime an iterate for a tick that never comes. Without it every
    /// report is followed by the next tick's step-0 iterate.
    /// Ticks past `last` are refused as [`Rejected::BeyondRun`].
    pub fn ending_at(mut self, last: u64) -> Self {
        self.last_tick = last.min(MAX_TICK);
        self
    }

    /// Reports its estimate only every `every` ticks, at tick 0 and at the
    /// last tick ([`crate::policy::Reporting`]); its other reports are
    /// empty. The default is every tick.
    pub fn reporting_every(mut self, every: u64) -> Self {
        self.report_every = every.max(1);
        self
    }

    /// What a report of tick `k` carries: the latest corrected estimate
    /// (the report of tick 0 is the initial one), or nothing on a tick
    /// whose report is not full.
    fn report_of(&self, k: u64) -> &[f64] {
        let reporting = crate::policy::Reporting {
            every: self.report_every,
            last: self.last_tick,
        };
        match reporting.full(k) {
            true => self.history.get(0).unwrap_or(&self.x),
            false => &[],
        }
    }

    /// Declares the sampling period: a tick `k` is accepted only with
    /// `t = k h`, computed as the coordinator computes it. Without it any
    /// finite `t` is taken.
    pub fn sampled_every(mut self, h: f64) -> Self {
        self.h = Some(h);
        self
    }

    /// The next thing that happened, if any; drain after every call.
    pub fn poll_event(&mut self) -> Option<PlayerEvent> {
        self.events.pop_front()
    }

    fn leave(&mut self, why: Leave) {
        if !self.left {
            self.left = true;
            self.events.push_back(PlayerEvent::Leave(why));
        }
    }

    /// This player's id.
    pub fn id(&self) -> PlayerId {
        self.id
    }

    /// The neighbours' ids, in the order the consensus sum runs.
    pub fn neighbours(&self) -> impl Iterator<Item = PlayerId> + '_ {
        self.inbox.iter().map(|b| b.id)
    }

    /// The latest corrected iterate `x^i_k`.
    pub fn estimate(&self) -> &[f64] {
        self.history.get(0).unwrap_or(&self.x)
    }

    /// Exchanges per tick: prediction rounds plus correction steps.
    #[inline]
    pub fn steps_per_tick(&self) -> u32 {
        self.rounds + self.correction.tau
    }

    /// The tick the player expects next.
    pub fn next_tick(&self) -> Option<u64> {
        match self.phase {
            Phase::Idle { next, .. } => Some(next),
            // Running tick `k`'s look-ahead rounds, or diverged preparing
            // it, ahead of it: tick `k` is what comes next.
            Phase::Predicting { k, t: None, .. }
            | Phase::Diverged {
                k,
                tell: Tell::AtTick,
                ..
            } => Some(k),
            _ => None,
        }
    }

    /// The tick being corrected, the one expected next between ticks, or
    /// the one the estimate diverged at.
    pub fn current_tick(&self) -> Option<u64> {
        match self.phase {
            Phase::Idle { next, .. } => Some(next),
            // Stopped at tick `k`, whether the coordinator has been told
            // yet or not: it ends the run from that tick.
            Phase::Predicting { k, .. }
            | Phase::Correcting { k, .. }
            | Phase::Diverged { k, .. } => Some(k),
        }
    }

    /// Linear index of correction step `(k, s)`, `k >= 1`; `None` when it
    /// does not fit in a `u64` (only a hostile `k` can make it overflow:
    /// an accepted `k` is at most [`MAX_TICK`]).
    #[inline]
    fn step_index(&self, k: u64, s: u32) -> Option<u64> {
        k.checked_sub(1)?
            .checked_mul(self.steps_per_tick() as u64)?
            .checked_add(s as u64)
    }

    /// The linear index of a step the player has already accepted.
    fn own_step_index(&self, k: u64, s: u32) -> u64 {
        // Accepted ticks are at most MAX_TICK and tau is validated, so the
        // product fits; saturating keeps even a broken invariant from
        // wrapping onto a real step.
        self.step_index(k, s).unwrap_or(u64::MAX)
    }

    /// Refuses a tick past the end of the run.
    fn within_run(&self, k: u64) -> Result<(), Rejected> {
        if k > self.last_tick {
            return Err(Rejected::BeyondRun {
                k,
                last: self.last_tick,
            });
        }
        Ok(())
    }

    /// The step whose neighbour iterates the player is collecting now (or,
    /// between ticks, will collect first).
    #[inline]
    fn wanted_step(&self) -> Option<u64> {
        match self.phase {
            // Before tick 0, a neighbour that has seen it may already have
            // primed tick 1.
            Phase::Idle { next: 0, .. } => Some(0),
            // Primed: the prediction rounds are done and correction step 0
            // (step `rounds`) is sent.
            Phase::Idle {
                next, primed: true, ..
            } => Some(self.own_step_index(next, self.rounds)),
            Phase::Idle { next, .. } => Some(self.own_step_index(next, 0)),
            Phase::Predicting { k, s, .. } | Phase::Correcting { k, s, .. } => {
                Some(self.own_step_index(k, s))
            }
            Phase::Diverged { .. } => None,
        }
    }

    /// Sampling instant `t_k` has come: predict and start correcting.
    /// Tick 0 reports the initial estimate. A tick other than the expected
    /// one is dropped, except that a fault-tolerant player catches up with
    /// a tick ahead of it ([`Player::fault_tolerant`]).
    pub fn handle_tick(&mut self, k: u64, t: f64) -> Result<(), Rejected> {
        if let Phase::Diverged { k: at, s, tell } = self.phase {
            return self.tick_after_divergence(k, t, (at, s), tell);
        }
        self.within_run(k)?;
        self.check_time(k, t)?;
        let ahead = match self.phase {
            Phase::Idle { next, .. } => k > next,
            Phase::Predicting { k: now, .. } | Phase::Correcting { k: now, .. } => k > now,
            Phase::Diverged { .. } => false,
        };
        if ahead && self.tolerant() && k >= 1 {
            // The run moved on without our report (ticks were completed
            // without it): catch up from our latest estimate, abandoning
            // the tick we were on.
            let x = self.estimate().to_vec();
            self.restart_at(k, &x);
            self.events.push_back(PlayerEvent::CaughtUp { k });
        }
        match self.phase {
            Phase::Diverged { .. } => Err(Rejected::Stopped),
            Phase::Idle { next, primed, .. } if k == next => {
                if k == 0 {
                    self.last_t = t;
                    self.phase = Phase::Idle {
                        next: 1,
                        report: true,
                        primed: false,
                    };
                } else if !primed && self.rounds > 0 {
                    // The prediction rounds were not run ahead of the tick.
                    self.begin_prediction();
                    self.phase = match all_finite(self.predictor.shared()) {
                        true => Phase::Predicting {
                            k,
                            s: 0,
                            sent: false,
                            t: Some(t),
                        },
                        false => Phase::Diverged {
                            k,
                            s: 0,
                            tell: Tell::Now,
                        },
                    };
                } else {
                    if !primed {
                        // eq. yuce: x_{k|k-1} from the corrected history.
                        self.begin_prediction();
                        self.predictor.predict(&self.history, &mut self.x);
                        self.predicted();
                        self.predictor.finish();
                    }
                    // A prediction can overflow from finite iterates.
                    self.phase = match all_finite(&self.x) {
                        true => Phase::Correcting {
                            k,
                            s: self.rounds,
                            t,
                            sent: primed,
                        },
                        false => Phase::Diverged {
                            k,
                            s: self.rounds,
                            tell: Tell::Now,
                        },
                    };
                }
                Ok(())
            }
            Phase::Predicting {
                k: now,
                s,
                sent,
                t: None,
            } if k == now => {
                self.phase = Phase::Predicting {
                    k,
                    s,
                    sent,
                    t: Some(t),
                };
                Ok(())
            }
            Phase::Idle { next, .. } if k > next => Err(Rejected::Future { k, s: 0 }),
            Phase::Predicting { k: now, .. } if k > now => Err(Rejected::Future { k, s: 0 }),
            Phase::Correcting { k: now, .. } if k > now => Err(Rejected::Future { k, s: 0 }),
            // The coordinator repeats the tick this player has reported, or
            // is on: a message of it was lost ([`Player::resending`]).
            Phase::Idle { next, report, .. } if k + 1 == next && self.resend.is_some() => {
                self.repeat(k, !report);
                Ok(())
            }
            Phase::Predicting { k: now, .. } | Phase::Correcting { k: now, .. }
                if k == now && self.resend.is_some() =>
            {
                self.repeat(k, false);
                Ok(())
            }
            _ => Err(Rejected::Stale { k, s: 0 }),
        }
    }

    /// `t` is tick `k`'s instant as the coordinator computes it.
    fn check_time(&self, k: u64, t: f64) -> Result<(), Rejected> {
        let expected_t = match self.h {
            Some(h) => (k as f64 * h).to_bits() == t.to_bits(),
            None => t.is_finite(),
        };
        match expected_t {
            true => Ok(()),
            false => Err(Rejected::BadTime { k, t }),
        }
    }

    /// A neighbour's iterate `hat x^{j,s}_k` has arrived.
    pub fn handle_iterate(
        &mut self,
        from: PlayerId,
        k: u64,
        s: u32,
        x: &[f64],
    ) -> Result<(), Rejected> {
        if from.index() >= self.shape.players {
            return Err(Rejected::UnknownSender(from));
        }
        let Some(slot) = self.inbox.iter().position(|b| b.id == from) else {
            return Err(Rejected::NotNeighbour(from));
        };
        if x.len() != self.iterate_len() {
            return Err(Rejected::WrongDimension {
                expected: self.iterate_len(),
                got: x.len(),
            });
        }
        if s >= self.steps_per_tick() {
            return Err(Rejected::BadStep {
                s,
                steps: self.steps_per_tick(),
            });
        }
        if k == 0 {
            return Err(Rejected::Stale { k, s });
        }
        self.within_run(k)?;
        if !all_finite(x) {
            return Err(Rejected::NonFinite);
        }
        let Some(want) = self.wanted_step() else {
            return Err(match self.phase {
                Phase::Diverged { .. } => Rejected::Stopped,
                _ => Rejected::Future { k, s },
            });
        };
        let Some(g) = self.step_index(k, s) else {
            return Err(Rejected::Future { k, s });
        };
        let kind = if s < self.rounds {
            PREDICTION
        } else {
            CORRECTION
        };
        if g < want {
            // A neighbour marked gone that sends again, late, is back: its
            // iterate becomes its latest of that kind (it stands in past a
            // deadline) and the steps wait for it again. It is behind, so it
            // has nothing buffered ahead.
            let inbox = &mut self.inbox[slot];
            if inbox.absent {
                let saved = &mut inbox.saved[kind];
                saved.resize(x.len(), 0.0);
                saved.copy_from_slice(x);
                inbox.latest[kind] = Some(Latest::Saved);
                inbox.absent = false;
                return Ok(());
            }
            // After a repeated tick, the neighbours' repeats of what this
            // player has already used are no news.
            let repeated = self.resend.as_ref().and_then(|r| r.tick);
            if repeated.is_some_and(|t| k == t || k == t + 1) {
                return Err(Rejected::Repeat { k, s });
            }
            return Err(Rejected::Stale { k, s });
        }
        if g - want >= WINDOW as u64 {
            return Err(Rejected::Future { k, s });
        }
        let parity = (g % WINDOW as u64) as usize;
        let inbox = &mut self.inbox[slot];
        if inbox.filled[parity] {
            // The same vector again is a neighbour's repeat; another one
            // for the same step is refused.
            if bits_equal(&inbox.slots[parity], x) {
                return Err(Rejected::Repeat { k, s });
            }
            return Err(Rejected::Duplicate { k, s });
        }
        inbox.store(parity, kind, x);
        inbox.absent = false;
        Ok(())
    }

    /// Every tick of the run is reported.
    pub fn finished(&self) -> bool {
        self.next_tick() == Some(self.last_tick.saturating_add(1))
    }

    /// The coordinator says the run is over (or aborted) at its tick `k`.
    /// A genuine stop comes from a coordinator at most one tick away from
    /// this player (it cannot tick on without this player's report, or,
    /// in a fault-tolerant run, without this player catching up at once),
    /// so a stop for any other tick is refused and cannot end the player.
    /// One exception: in a fault-tolerant run the coordinator completes
    /// ticks without a player that is lost, and a restarted player is lost
    /// until its rejoin tick, so the run can end while it is still starting
    /// up (no tick taken yet) or partway through the last tick. Such a
    /// player takes the stop of the run's last tick before its first tick,
    /// and a tick it was correcting when the last tick's stop came is
    /// abandoned, unreported: nothing more goes out. An accepted stop makes
    /// the player leave ([`Leave::Done`] when `ok`, else
    /// [`Leave::Aborted`] with the coordinator's `reason`).
    pub fn handle_stop(&mut self, k: u64, ok: bool, reason: &str) -> Result<(), Rejected> {
        self.within_run(k)?;
        let last = self.tolerant() && k == self.last_tick && self.last_tick < MAX_TICK;
        let starting = matches!(self.phase, Phase::Idle { next: 0, .. });
        if let Some(now) = self.current_tick() {
            if k.saturating_add(1) < now {
                return Err(Rejected::Stale { k, s: 0 });
            }
            if k > now.saturating_add(1) && !(last && starting) {
                return Err(Rejected::Future { k, s: 0 });
            }
        }
        if last && !self.left {
            if let Phase::Predicting { k: now, .. } | Phase::Correcting { k: now, .. } = self.phase
            {
                self.phase = Phase::Idle {
                    next: now,
                    report: false,
                    primed: true,
                };
            }
        }
        let untold = match self.phase {
            Phase::Diverged {
                k,
                s,
                tell: Tell::AtTick | Tell::Now,
            } => Some((k, s)),
            _ => None,
        };
        self.leave(match (ok, untold) {
            // A fault-tolerant run can end without the tick this player
            // diverged preparing: it must not leave as if all went well.
            (true, Some((k, s))) => Leave::Aborted {
                reason: format!(
                    "this player's estimate diverged at tick {k}, step {s} of the tick, and the run ended before it could say so"
                ),
            },
            (true, None) => Leave::Done,
            (false, _) => Leave::Aborted {
                reason: reason.to_string(),
            },
        });
        Ok(())
    }
}

/// The two vectors are the same, bit for bit.
pub(crate) fn bits_equal(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

#[cfg(test)]
mod tests;

mod divergence;
pub(crate) mod inbox;
mod phase;
mod rejected;
mod resend;
pub mod rules;
mod tolerance;
pub use rules::{CorrectionRule, Neighbours};
