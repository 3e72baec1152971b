//! The coordinator (referee) state machine.
//!
//! It issues the sampling ticks `t_k = k h`, collects every player's
//! report `x^i_k`, and computes the errors against the reference Nash
//! equilibrium. It does no IO and reads no clock: the driver decides when
//! to call [`Coordinator::next_tick`] (at once in lockstep, on a timer in
//! real time).
//!
//! ```text
//!   start(now) ─► Tick 0 ─► reports ─► Row 0 ─► next_tick(now) ─► Tick 1 ─► ...
//! ```
//!
//! Reports are stored per player and reduced in id order once all are in,
//! so the errors have the same bits whatever order the reports arrived in.
//!
//! Faults are decided here too. The driver reports what it sees (a player
//! lost, a player back, the clock) and the coordinator applies its
//! [`LossPolicy`]: end the run naming the player, or go on, completing a
//! tick with the last reports of lost players (at once when only they are
//! missing, or when the report deadline passes) and handing a returning
//! player the tick and estimate it rejoins with.

use std::collections::BTreeSet;
use std::sync::Arc;
use std::time::Duration;

use crate::game::Game;
use crate::ids::{PlayerId, Shape};
use crate::player::rules::Reports;
use crate::player::Rejected;
pub use crate::policy::LossPolicy;
use crate::policy::Reporting;
use crate::solver::{NashSolver, SolveStatus, SolverError};

/// A sampling instant, broadcast to every player.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tick {
    /// The tick number.
    pub k: u64,
    /// Its sampling instant `t_k = k h`.
    pub t: f64,
}

/// A tick sent again because its reports are overdue
/// ([`Coordinator::poll_repeat`]), and the players it goes to.
#[derive(Clone, Debug, PartialEq)]
pub struct Repeat {
    /// The tick.
    pub tick: Tick,
    /// The players asked, in id order: each whose report is missing and
    /// each of their neighbours. A player holds up its report only for
    /// the tick, or for a neighbour's iterate, so these can send whatever
    /// was lost; the others, whose reports are in and whose neighbours'
    /// are too, are left alone (every player, when the coordinator was
    /// not told the graph: [`Coordinator::with_neighbours`]).
    pub to: Vec<PlayerId>,
}

/// One line of the trace.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// The tick number.
    pub k: u64,
    /// Its sampling instant `t_k = k h`.
    pub t: f64,
    /// `|x_k - 1_N (x) x*(t_k)|` over all `N * N * d` entries.
    pub tracking_error: f64,
    /// `|x_k - 1_N (x) mean_i x^i_k|`.
    pub consensus_error: f64,
    /// A constrained game's largest violation at this tick: of each
    /// player's own strategy (its own block of its own report) against its
    /// own sets (the distance), and of each shared constraint by the
    /// players' own strategies (`max(0, sum_i a_i . x_i - b)`).
    pub violation: Option<f64>,
    /// With [`Coordinator::with_strategies`]: `x*(t_k)` (`N d` entries),
    /// then each player's own block of its own report (`N d`).
    pub strategies: Option<Arc<[f64]>>,
    /// A game with inputs: their values at this tick, as the referee and
    /// the players used them (docs/inputs.md).
    pub inputs: Option<Arc<[f64]>>,
    /// Whether the tick's reports carried the estimates
    /// ([`crate::policy::Reporting`], `--report-every`). A row not written
    /// only says that tick `k` is complete: its errors are NaN, it has no
    /// other column, and it belongs in no trace.
    pub written: bool,
}

impl Row {
    /// The row of a tick completed without estimates.
    fn unwritten(tick: Tick) -> Row {
        Row {
            k: tick.k,
            t: tick.t,
            tracking_error: f64::NAN,
            consensus_error: f64::NAN,
            violation: None,
            strategies: None,
            inputs: None,
            written: false,
        }
    }
}

/// Why a run cannot go on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CoordinatorError {
    /// The reference equilibrium could not be computed.
    #[error(transparent)]
    Solver(#[from] SolverError),
    /// The reference equilibrium could not be computed at a tick.
    #[error("tick {k}: {why}")]
    Reference {
        /// The tick.
        k: u64,
        /// Why (not a `source`: the message already holds it).
        why: SolverError,
    },
    // Both causes are named: the coordinator cannot tell a gradient that
    // stopped being finite (a cost NaN at the estimate, a Python gradient
    // that raised: the player's process says why) from steps too large.
    #[error("{player}'s estimate diverged at tick {k}, step {s} of the tick: its gradient was not finite there (the player's process says why if it failed), or the step sizes are too large (`nashtrack theory` gives Lemma 3's ranges)")]
    /// A player's estimate stopped being finite.
    Diverged {
        /// The player that diverged.
        player: PlayerId,
        /// The tick it diverged at.
        k: u64,
        /// The step within that tick.
        s: u32,
    },
    #[error(
        "{player} died (its liveliness token disappeared); tick {k} is the first it did not report"
    )]
    /// A player was lost and the policy is to abort.
    PlayerLost {
        /// The player lost.
        player: PlayerId,
        /// The tick under way when it was lost.
        k: u64,
    },
    #[error("every player is lost (the last, {last}, during tick {k})")]
    /// Every player was lost.
    AllLost {
        /// The last player lost.
        last: PlayerId,
        /// The tick under way then.
        k: u64,
    },
}

/// One interruption of one player.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Absence {
    /// The player.
    pub player: PlayerId,
    /// The first tick it did not report.
    pub lost_at: u64,
    /// The tick it rejoined at, if it did.
    pub rejoined_at: Option<u64>,
}

/// What a returning player is to be sent: restart from `x` (its last
/// report) at tick `k`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rejoin<'a> {
    /// The player to rejoin.
    pub player: PlayerId,
    /// The tick it rejoins at.
    pub k: u64,
    /// The estimate it restarts from (its last report).
    pub x: &'a [f64],
}

/// The referee of one run.
#[derive(Debug)]
pub struct Coordinator {
    shape: Shape,
    ticks: u64,
    h: f64,
    /// Steps per tick (prediction rounds plus correction steps): a player
    /// can diverge only at `s < steps`.
    steps: u32,
    solver: NashSolver,
    /// The tick whose reports are being collected.
    current: Option<Tick>,
    /// `N` reports of `report_len` entries, in id order.
    reports: Vec<f64>,
    /// Entries of one full report: the players' state
    /// ([`crate::player::CorrectionRule::state_len`]).
    report_len: usize,
    /// How the reports are read ([`Reports`]).
    layout: Reports,
    /// An aggregative game's model, for the violation column.
    aggregative: Option<Arc<crate::aggregative::Model>>,
    /// Its scratch (every player's boxes and rows at the instant).
    aggregative_scratch: crate::aggregative::Scratch,
    received: Vec<bool>,
    missing: usize,
    /// `x*(t_k)` for the current tick.
    reference: Vec<f64>,
    mean: Vec<f64>,
    last_solve: SolveStatus,
    policy: LossPolicy,
    /// When the current tick was issued, by the driver's clock.
    issued_at: Duration,
    /// Players lost and not back (a returning player counts as lost until
    /// the tick it rejoins at begins: it will not report the current one).
    lost: BTreeSet<PlayerId>,
    /// Returning players and the tick they rejoin at.
    rejoining: Vec<(PlayerId, u64)>,
    absences: Vec<Absence>,
    degraded: Vec<u64>,
    /// The game's constraints, for the violation column.
    constraints: Option<Arc<crate::constraints::Constraints>>,
    /// Rows carry `x*(t_k)` and the players' own strategies.
    strategies: bool,
    own: Vec<f64>,
    stack: Vec<f64>,
    /// A game with inputs, and how many.
    inputs: Option<(Arc<dyn Game>, usize)>,
    /// Repeat a tick whose reports are overdue this long after it was
    /// issued or last repeated ([`Coordinator::with_repeats`]).
    repeat_after: Option<Duration>,
    /// When the current tick was last repeated, and the wait before its
    /// next repeat (doubling from `repeat_after`).
    repeated_at: Option<(Duration, Duration)>,
    /// The latest tick repeated.
    repeated: Option<u64>,
    /// Times a tick went out again.
    repeated_ticks: u64,
    /// Each player's graph neighbours, for whom a repeat goes to.
    neighbours: Option<Vec<Vec<PlayerId>>>,
    /// How long a tick has been taking, issue to issue, smoothed over the
    /// last few: a repeat waits for a few of these at least, so that on a
    /// machine too slow for `repeat_after` merely slow ticks are not sent
    /// again (and made slower by the answers).
    typical_tick: Option<Duration>,
    /// Which ticks' reports carry estimates.
    reporting: Reporting,
}

/// The longest wait between two repeats of one tick.
pub const REPEAT_WAIT_MAX: Duration = Duration::from_secs(60);

/// A tick is first repeated no sooner than this many typical ticks after
/// it went out ([`Coordinator::with_repeats`]).
pub const REPEAT_TICKS: u32 = 4;

impl Coordinator {
    /// A referee for `ticks` ticks of period `h` with `steps` exchange
    /// steps each (prediction rounds plus correction steps, validated by
    /// the caller).
    pub fn new(
        game: Arc<dyn Game>,
        ticks: u64,
        h: f64,
        steps: u32,
    ) -> Result<Self, CoordinatorError> {
        let shape = game.shape();
        let n = shape.len();
        let rule = crate::player::rules::rule_of(game.as_ref());
        let report_len = (rule.lens)(game.as_ref()).0;
        Ok(Coordinator {
            report_len,
            layout: rule.reports,
            aggregative_scratch: game.aggregative().map(|m| m.scratch()).unwrap_or_default(),
            aggregative: game.aggregative(),
            shape,
            ticks,
            h,
            steps,
            constraints: game.constraints(),
            inputs: match game.input_names().len() {
                0 => None,
                n => Some((game.clone(), n)),
            },
            solver: NashSolver::new(game)?,
            strategies: false,
            own: vec![0.0; n],
            stack: Vec::new(),
            current: None,
            reports: vec![0.0; shape.players * report_len],
            received: vec![false; shape.players],
            missing: 0,
            reference: vec![0.0; n],
            mean: vec![0.0; report_len],
            last_solve: SolveStatus {
                iterations: 0,
                residual: 0.0,
            },
            policy: LossPolicy::Abort,
            issued_at: Duration::ZERO,
            lost: BTreeSet::new(),
            rejoining: Vec::new(),
            absences: Vec::new(),
            degraded: Vec::new(),
            repeat_after: None,
            repeated_at: None,
            repeated: None,
            repeated_ticks: 0,
            neighbours: None,
            typical_tick: None,
            reporting: Reporting::every_tick(ticks),
        })
    }

    /// Takes full reports (and makes written rows) only on the ticks
    /// `every` gives ([`Reporting`]); the others' reports are empty.
    pub fn with_report_every(mut self, every: u64) -> Self {
        self.reporting = Reporting {
            every: every.max(1),
            last: self.ticks,
        };
        self
    }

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

    /// Live inputs (docs/inputs.md): the values the next tick uses (one
    /// per input, NaN for none: the default stands in), as the driver
    /// sampled them when it issues it. Call before [`Coordinator::start`]
    /// or [`Coordinator::next_tick`], which solve for `x*` with them; the
    /// players that read them are sent them with the tick.
    pub fn set_next_inputs(&mut self, values: &[f64]) {
        let Some((game, _)) = &self.inputs else {
            return;
        };
        let k = match self.current {
            Some(t) => t.k + 1,
            None => 0,
        };
        game.set_input_values(k as f64 * self.h, values);
    }

    /// The inputs' values at tick instant `t` (empty without inputs).
    pub fn inputs_at(&self, t: f64) -> Vec<f64> {
        match &self.inputs {
            Some((game, n)) => {
                let mut v = vec![0.0; *n];
                game.input_values(t, &mut v);
                v
            }
            None => Vec::new(),
        }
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
    /// copies that answered are refused as [`Rejected::Repeat`]).
    pub fn repeated_ticks(&self) -> u64 {
        self.repeated_ticks
    }

    /// Sets what a lost player does to the run ([`LossPolicy::Abort`]
    /// unless told otherwise).
    pub fn with_loss_policy(mut self, policy: LossPolicy) -> Self {
        self.policy = policy;
        self
    }

    /// Makes every row carry `x*(t_k)` and each player's own strategy
    /// ([`Row::strategies`], the trace's `--trace-strategies` columns).
    pub fn with_strategies(mut self, on: bool) -> Self {
        self.strategies = on;
        self
    }

    /// As [`Coordinator::with_strategies`], on a built coordinator.
    pub fn set_strategies(&mut self, on: bool) {
        self.strategies = on;
    }

    /// Number of ticks after tick 0.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Tick 0: every player reports its initial estimate. `now` is the
    /// driver's clock when the tick goes out (any epoch, moving forward).
    pub fn start(&mut self, now: Duration) -> Result<Tick, CoordinatorError> {
        self.begin(0, now)
    }

    fn begin(&mut self, k: u64, now: Duration) -> Result<Tick, CoordinatorError> {
        // t_k = k h, computed from k rather than accumulated.
        let tick = Tick {
            k,
            t: k as f64 * self.h,
        };
        self.last_solve = self
            .solver
            .solve(tick.t, &mut self.reference)
            .map_err(|why| CoordinatorError::Reference { k, why })?;
        // A tick that was repeated lost something: its time is not typical.
        if self.current.is_some() && self.repeated_at.is_none() {
            // Smoothed over about eight ticks.
            let took = now.saturating_sub(self.issued_at);
            self.typical_tick = Some(match self.typical_tick {
                None => took,
                Some(d) => (d * 7 + took) / 8,
            });
        }
        self.current = Some(tick);
        self.received.fill(false);
        self.missing = self.shape.players;
        self.issued_at = now;
        self.repeated_at = None;
        let lost = &mut self.lost;
        self.rejoining.retain(|&(p, at)| {
            let back = at <= k;
            if back {
                lost.remove(&p);
            }
            !back
        });
        Ok(tick)
    }

    /// The tick after the one just completed, or `None` when the run is
    /// over. `now` is when the driver issues it (in real time, the tick's
    /// instant): the report deadline counts from there.
    pub fn next_tick(&mut self, now: Duration) -> Result<Option<Tick>, CoordinatorError> {
        match self.current {
            Some(t) if self.missing == 0 && t.k < self.ticks => self.begin(t.k + 1, now).map(Some),
            _ => Ok(None),
        }
    }

    /// The tick being collected.
    pub fn current(&self) -> Option<Tick> {
        self.current
    }

    /// Players whose report for the current tick is still missing.
    pub fn waiting_for(&self) -> impl Iterator<Item = PlayerId> + '_ {
        self.received
            .iter()
            .enumerate()
            .filter(|(_, r)| !**r)
            .map(|(i, _)| PlayerId(i as u32))
    }

    /// A player's report `x^i_k` (empty on a tick that
    /// [`Coordinator::with_report_every`] leaves out). Returns the tick's
    /// row once every report of the tick is in.
    pub fn handle_report(
        &mut self,
        from: PlayerId,
        k: u64,
        x: &[f64],
    ) -> Result<Option<Row>, Rejected> {
        let n = self.report_len;
        if from.index() >= self.shape.players {
            return Err(Rejected::UnknownSender(from));
        }
        // A report beyond the run counts as full: one of any other size is
        // refused as of the wrong dimension, as before there were cadences.
        let full = self.reporting.full(k) || k > self.ticks;
        let expected = if full { n } else { 0 };
        if x.len() != expected {
            return Err(Rejected::WrongDimension {
                expected,
                got: x.len(),
            });
        }
        if !crate::player::all_finite(x) {
            return Err(Rejected::NonFinite);
        }
        let tick = match self.check_tick(k, 0) {
            // A repeated tick's late answer: its report came after all.
            Err(Rejected::Stale { .. }) if self.repeated == Some(k) => {
                return Err(Rejected::Repeat { k, s: 0 });
            }
            r => r?,
        };
        let i = from.index();
        // An empty report leaves the last full one in the player's slot.
        let slot = &mut self.reports[i * n..i * n + x.len()];
        if self.received[i] {
            // The same report again answers a repeated tick; another one
            // for the same tick is refused.
            if crate::player::bits_equal(slot, x) {
                return Err(Rejected::Repeat { k, s: 0 });
            }
            return Err(Rejected::Duplicate { k, s: 0 });
        }
        slot.copy_from_slice(x);
        self.received[i] = true;
        self.missing -= 1;
        if self.missing == 0 {
            return Ok(Some(self.row(tick)));
        }
        Ok(self.force_if_only_lost_missing())
    }

    /// Every player's report of tick `k` at once (`reports`: players in id
    /// order, back to back), as [`Coordinator::handle_report`] from each
    /// player in id order gives: the row, or the first refusal and whose.
    /// When the tick is the current one, none has reported it, none is
    /// lost and every report is whole and finite, they are taken in one
    /// copy (what a block of players in one process sends); otherwise one
    /// by one.
    pub fn handle_all_reports(
        &mut self,
        k: u64,
        reports: &[f64],
    ) -> Result<Option<Row>, (PlayerId, Rejected)> {
        let (players, n) = (self.shape.players, self.report_len);
        let whole = reports.len() == players * n;
        if whole {
            if let Some(r) = self.take_all_reports(k, |slots| slots.copy_from_slice(reports)) {
                return r.map(Some);
            }
        }
        let len = match whole {
            true => n,
            false => reports.len() / players.max(1),
        };
        let mut row = None;
        for i in 0..players {
            let from = PlayerId(i as u32);
            let r = self.handle_report(from, k, &reports[i * len..(i + 1) * len]);
            match r {
                Ok(r) => row = row.or(r),
                Err(why) => return Err((from, why)),
            }
        }
        Ok(row)
    }

    /// Every player's whole report of tick `k` written by `write` straight
    /// into the coordinator's slots (players in id order, back to back),
    /// when the tick is the current one, fully reported, none has reported
    /// it and none is lost: `Some` of what [`Coordinator::handle_report`]
    /// from each in id order gives (the row, or the first non-finite
    /// report refused, the players before it taken). `None` otherwise,
    /// nothing written: then [`Coordinator::handle_all_reports`] takes
    /// them one by one.
    pub fn take_all_reports(
        &mut self,
        k: u64,
        write: impl FnOnce(&mut [f64]),
    ) -> Option<Result<Row, (PlayerId, Rejected)>> {
        let (players, n) = (self.shape.players, self.report_len);
        let full = self.reporting.full(k) || k > self.ticks;
        if !full || self.missing != players || !self.lost.is_empty() {
            return None;
        }
        let tick = self.check_tick(k, 0).ok()?;
        write(&mut self.reports);
        if !crate::player::all_finite(&self.reports) {
            let bad = self
                .reports
                .chunks_exact(n.max(1))
                .position(|r| !crate::player::all_finite(r));
            let i = bad.unwrap_or(0);
            self.received[..i].fill(true);
            self.missing -= i;
            return Some(Err((PlayerId(i as u32), Rejected::NonFinite)));
        }
        self.received.fill(true);
        self.missing = 0;
        Some(Ok(self.row(tick)))
    }

    /// The tick is completed with each missing player's last report (its
    /// slot still holds it). `None` when nothing is missing, or during tick
    /// 0 (there is no last report yet).
    fn force(&mut self) -> Option<Row> {
        let tick = self.current?;
        if tick.k == 0 || self.missing == 0 {
            return None;
        }
        self.received.fill(true);
        self.missing = 0;
        self.degraded.push(tick.k);
        Some(self.row(tick))
    }

    /// Under [`LossPolicy::Continue`], a tick does not wait for lost
    /// players: once only they are missing, it is completed.
    fn force_if_only_lost_missing(&mut self) -> Option<Row> {
        // Called on every report: constant time unless lost players could
        // be all that is missing.
        if self.policy == LossPolicy::Abort || self.missing > self.lost.len() {
            return None;
        }
        let only_lost = self.waiting_for().all(|p| self.lost.contains(&p));
        match only_lost {
            true => self.force(),
            false => None,
        }
    }

    /// Player `i` is lost (its liveliness token disappeared). Before tick 0
    /// nothing happens (the driver's start-up handshake waits for it).
    /// Under [`LossPolicy::Abort`] the run ends naming it; under
    /// [`LossPolicy::Continue`] the run goes on without it (and returns the
    /// current tick's row if only lost players were missing from it),
    /// unless every player is lost.
    pub fn handle_player_lost(&mut self, i: PlayerId) -> Result<Option<Row>, CoordinatorError> {
        let Some(tick) = self.current else {
            return Ok(None);
        };
        if i.index() >= self.shape.players {
            return Ok(None);
        }
        // The first tick it does not report: this one, or the next if its
        // report of this one is in.
        let k = tick.k + self.received[i.index()] as u64;
        if let LossPolicy::Abort = self.policy {
            return Err(CoordinatorError::PlayerLost { player: i, k });
        }
        if self.lost.insert(i) {
            self.absences.push(Absence {
                player: i,
                lost_at: k,
                rejoined_at: None,
            });
        }
        if self.lost.len() == self.shape.players {
            return Err(CoordinatorError::AllLost { last: i, k: tick.k });
        }
        Ok(self.force_if_only_lost_missing())
    }

    /// Player `i` is back (it restarted, or its partition healed, and
    /// finished the start-up handshake) while the run is under way: under
    /// [`LossPolicy::Continue`] it is to be sent its last report and the
    /// next tick, where it rejoins. `None` before tick 0 and under
    /// [`LossPolicy::Abort`].
    pub fn handle_player_back(&mut self, i: PlayerId) -> Option<Rejoin<'_>> {
        let tick = self.current?;
        if i.index() >= self.shape.players || self.policy == LossPolicy::Abort {
            return None;
        }
        let next = tick.k + 1;
        // It reports from tick `next` on; until then the run does not wait
        // for it (also when it came back before its loss was noticed).
        self.lost.insert(i);
        self.rejoining.retain(|&(p, _)| p != i);
        self.rejoining.push((i, next));
        match self
            .absences
            .iter_mut()
            .rev()
            .find(|a| a.player == i && a.rejoined_at.is_none())
        {
            Some(a) => a.rejoined_at = Some(next),
            // Back before its loss was noticed.
            None => self.absences.push(Absence {
                player: i,
                lost_at: tick.k,
                rejoined_at: Some(next),
            }),
        }
        Some(Rejoin {
            player: i,
            k: next,
            x: self.last_report(i)?,
        })
    }

    /// The driver's clock reads `now`: under [`LossPolicy::Continue`], a
    /// tick whose report deadline has passed, or whose missing reports are
    /// all from lost players, is completed with the missing players' last
    /// reports, and its row returned.
    pub fn handle_timeout(&mut self, now: Duration) -> Option<Row> {
        match self.poll_timeout() {
            Some(at) if now >= at => self.force(),
            Some(_) => self.force_if_only_lost_missing(),
            None => None,
        }
    }

    /// When the driver should next call [`Coordinator::handle_timeout`].
    pub fn poll_timeout(&self) -> Option<Duration> {
        let LossPolicy::Continue { report_deadline } = self.policy else {
            return None;
        };
        match self.current {
            Some(t) if t.k > 0 && self.missing > 0 => {
                Some(self.issued_at.saturating_add(report_deadline))
            }
            _ => None,
        }
    }

    /// Players lost, and whether and when they came back, in order.
    pub fn absences(&self) -> &[Absence] {
        &self.absences
    }

    /// Ticks completed with some reports missing, in order.
    pub fn degraded_ticks(&self) -> &[u64] {
        &self.degraded
    }

    /// Player `i`'s latest full report (its initial estimate before tick 0
    /// ends; with [`Coordinator::with_report_every`], up to `every` ticks old).
    pub fn last_report(&self, i: PlayerId) -> Option<&[f64]> {
        let n = self.report_len;
        (i.index() < self.shape.players).then(|| &self.reports[i.index() * n..(i.index() + 1) * n])
    }

    /// Refuses a message for any tick but the current one.
    fn check_tick(&self, k: u64, s: u32) -> Result<Tick, Rejected> {
        if k > self.ticks {
            return Err(Rejected::BeyondRun {
                k,
                last: self.ticks,
            });
        }
        let Some(tick) = self.current else {
            return Err(Rejected::Future { k, s });
        };
        if k < tick.k {
            return Err(Rejected::Stale { k, s });
        }
        if k > tick.k {
            return Err(Rejected::Future { k, s });
        }
        Ok(tick)
    }

    /// A player says its estimate diverged at tick `k`, step `s`: the run
    /// cannot go on. A player diverges only while correcting the current
    /// tick, at a step below `steps`, and only before it reported it, so
    /// anything else is refused (it cannot be a genuine message, and it
    /// must not end the run).
    pub fn handle_diverged(
        &self,
        from: PlayerId,
        k: u64,
        s: u32,
    ) -> Result<CoordinatorError, Rejected> {
        if from.index() >= self.shape.players {
            return Err(Rejected::UnknownSender(from));
        }
        if s >= self.steps {
            return Err(Rejected::BadStep {
                s,
                steps: self.steps,
            });
        }
        self.check_tick(k, s)?;
        if self.received[from.index()] {
            return Err(Rejected::Duplicate { k, s });
        }
        Ok(CoordinatorError::Diverged { player: from, k, s })
    }

    fn row(&mut self, tick: Tick) -> Row {
        if !self.reporting.full(tick.k) {
            return Row::unwritten(tick);
        }
        let (tracking, consensus) = match self.layout {
            Reports::FullEstimate => self.full_errors(),
            Reports::OwnAndAggregate => self.aggregate_errors(),
        };
        // A sum of squares past the largest number, of finite errors, is
        // taken again scaled by the largest (an x*(t) of 1e154 is a finite
        // error, not an infinite one); every other sum keeps its bits.
        let (tracking, consensus) = (
            match tracking.is_infinite() {
                true => self.rescaled(true),
                false => tracking.sqrt(),
            },
            match consensus.is_infinite() {
                true => self.rescaled(false),
                false => consensus.sqrt(),
            },
        );
        // (Reports of own strategies and aggregates are copied to `own` by
        // `aggregate_errors`, in its pass.)
        let full = self.layout == Reports::FullEstimate;
        if full && (self.constraints.is_some() || self.aggregative.is_some() || self.strategies) {
            for i in 0..self.shape.players {
                let b = self.shape.block(PlayerId(i as u32));
                let start = self.own_start(i);
                self.own[b].copy_from_slice(&self.reports[start..start + self.shape.dim]);
            }
        }
        let violation = match &self.aggregative {
            Some(m) => match self.solver.aggregative_violation(tick.t, &self.own) {
                Some(v) => v,
                None => m.violation(tick.t, &self.own, &mut self.aggregative_scratch),
            },
            None => self
                .constraints
                .as_ref()
                .map(|c| c.violation(tick.t, &self.own, &mut self.stack)),
        };
        let strategies = self.strategies.then(|| {
            let mut v = Vec::with_capacity(2 * self.shape.len());
            v.extend_from_slice(&self.reference);
            v.extend_from_slice(&self.own);
            Arc::from(v)
        });
        Row {
            k: tick.k,
            t: tick.t,
            tracking_error: tracking,
            consensus_error: consensus,
            violation,
            strategies,
            inputs: self.inputs.as_ref().map(|(game, n)| {
                let mut v = vec![0.0; *n];
                game.input_values(tick.t, &mut v);
                Arc::from(v)
            }),
            written: true,
        }
    }

    /// The squared errors of full estimates: `|x^i - x*|^2` and `|x^i -
    /// mean_j x^j|^2` summed over players and entries.
    fn full_errors(&mut self) -> (f64, f64) {
        let n = self.shape.len();
        // Sums in id order, then entry order: the same bits whatever the
        // driver. Indexed over slices of one length, so that the bounds
        // checks go.
        let mut tracking = 0.0;
        let (mean, reference) = (&mut self.mean[..n], &self.reference[..n]);
        mean.fill(0.0);
        for x in self.reports.chunks_exact(n) {
            for c in 0..n {
                mean[c] += x[c];
                let e = x[c] - reference[c];
                tracking += e * e;
            }
        }
        let inv = 1.0 / self.shape.players as f64;
        mean.iter_mut().for_each(|m| *m *= inv);
        let mut consensus = 0.0;
        for x in self.reports.chunks_exact(n) {
            for c in 0..n {
                let e = x[c] - mean[c];
                consensus += e * e;
            }
        }
        (tracking, consensus)
    }

    /// The squared errors of `[x_i, s_i]` reports (docs/aggregative.md):
    /// `sum_i |x_i - x*_i|^2` over the own strategies, and `sum_i |s_i -
    /// s(x)|^2`, the trackers' distance from the mean of the reported
    /// strategies.
    fn aggregate_errors(&mut self) -> (f64, f64) {
        let d = self.shape.dim;
        let inv = 1.0 / self.shape.players as f64;
        let mut tracking = 0.0;
        let mean = &mut self.mean[..d];
        mean.fill(0.0);
        if d == 1 {
            // The same sums on slices of one length (and the own strategies
            // copied out in the same pass).
            let n = self.shape.players;
            let (reports, star, own) = (
                &self.reports[..2 * n],
                &self.reference[..n],
                &mut self.own[..n],
            );
            for i in 0..n {
                let x = reports[2 * i];
                mean[0] += x;
                let e = x - star[i];
                tracking += e * e;
                own[i] = x;
            }
        } else {
            let own = self.own.chunks_exact_mut(d);
            for (i, (r, o)) in self.reports.chunks_exact(2 * d).zip(own).enumerate() {
                let star = &self.reference[i * d..(i + 1) * d];
                for c in 0..d {
                    mean[c] += r[c];
                    let e = r[c] - star[c];
                    tracking += e * e;
                }
                o.copy_from_slice(&r[..d]);
            }
        }
        mean.iter_mut().for_each(|m| *m *= inv);
        let mut consensus = 0.0;
        for r in self.reports.chunks_exact(2 * d) {
            for c in 0..d {
                let e = r[d + c] - mean[c];
                consensus += e * e;
            }
        }
        (tracking, consensus)
    }

    /// The tracking (`true`) or consensus error's norm, scaled by its
    /// largest entry so that the squares cannot overflow: `m sqrt(sum_j
    /// (e_j / m)^2)` (after [`Coordinator::full_errors`] or
    /// [`Coordinator::aggregate_errors`], whose mean it reads).
    fn rescaled(&self, tracking: bool) -> f64 {
        let mut errors: Vec<f64> = Vec::new();
        match self.layout {
            Reports::FullEstimate => {
                let n = self.shape.len();
                let centre = match tracking {
                    true => &self.reference[..n],
                    false => &self.mean[..n],
                };
                for x in self.reports.chunks_exact(n) {
                    errors.extend(x.iter().zip(centre).map(|(a, b)| a - b));
                }
            }
            Reports::OwnAndAggregate => {
                let d = self.shape.dim;
                for (i, r) in self.reports.chunks_exact(2 * d).enumerate() {
                    for c in 0..d {
                        errors.push(match tracking {
                            true => r[c] - self.reference[i * d + c],
                            false => r[d + c] - self.mean[c],
                        });
                    }
                }
            }
        }
        let m = errors.iter().fold(0.0f64, |a, e| a.max(e.abs()));
        if !(m.is_finite() && m > 0.0) {
            return m;
        }
        m * errors.iter().map(|e| (e / m) * (e / m)).sum::<f64>().sqrt()
    }

    /// Where player `i`'s own strategy starts in the reports.
    fn own_start(&self, i: usize) -> usize {
        match self.layout {
            Reports::FullEstimate => i * self.report_len + i * self.shape.dim,
            Reports::OwnAndAggregate => i * self.report_len,
        }
    }

    /// Player `i`'s own strategy as it last reported it.
    fn own_of(&self, i: usize) -> &[f64] {
        let start = self.own_start(i);
        &self.reports[start..start + self.shape.dim]
    }

    /// `x*(t_k)` of the current tick.
    pub fn reference(&self) -> &[f64] {
        &self.reference
    }

    /// All reports of the current tick, `N` blocks of the players' state
    /// (`N d` each for full estimates, `[x_i, s_i]` for aggregative
    /// games), in id order.
    pub fn reports(&self) -> &[f64] {
        &self.reports
    }

    /// What observers are shown of the tick of `row`, just completed:
    /// its errors, the lost players, whether it was degraded and, for 2-D
    /// games (a plane to draw), each player's own strategy as it reported
    /// it with `x*(t_k)`.
    pub fn snapshot(&self, row: &Row) -> crate::observe::Snapshot {
        let (own, target) = if self.shape.dim == 2 {
            let own = (0..self.shape.players)
                .flat_map(|i| self.own_of(i).iter().copied())
                .collect();
            (own, self.reference.clone())
        } else {
            (Vec::new(), Vec::new())
        };
        crate::observe::Snapshot {
            k: row.k,
            t: row.t,
            tracking_error: row.tracking_error,
            consensus_error: row.consensus_error,
            degraded: self.degraded.last() == Some(&row.k),
            lost: self.lost.iter().map(|p| p.0).collect(),
            own,
            target,
            sets: self.plane_sets(row.t),
            inputs: row
                .inputs
                .as_deref()
                .map(<[f64]>::to_vec)
                .unwrap_or_default(),
            aggregate: self.aggregate_view(),
        }
    }

    /// An aggregative game's aggregate, its trackers' spread and a sample
    /// of players, for watchers.
    fn aggregate_view(&self) -> Option<crate::observe::AggregateView> {
        if self.layout != Reports::OwnAndAggregate {
            return None;
        }
        let (n, d) = (self.shape.players, self.shape.dim);
        let inv = 1.0 / n as f64;
        let (mut mean, mut target) = (vec![0.0; d], vec![0.0; d]);
        for i in 0..n {
            let own = &self.reports[i * 2 * d..i * 2 * d + d];
            for c in 0..d {
                mean[c] += own[c];
                target[c] += self.reference[i * d + c];
            }
        }
        mean.iter_mut()
            .chain(target.iter_mut())
            .for_each(|v| *v *= inv);
        let spread = (0..n)
            .map(|i| {
                let s = &self.reports[i * 2 * d + d..(i + 1) * 2 * d];
                s.iter()
                    .zip(&mean)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
                    .sqrt()
            })
            .fold(0.0, f64::max);
        let k = n.min(crate::observe::AGGREGATE_SAMPLE);
        let sample: Vec<u32> = (0..k).map(|j| (j * n / k) as u32).collect();
        let own = sample
            .iter()
            .flat_map(|&i| {
                self.reports[i as usize * 2 * d..i as usize * 2 * d + d]
                    .iter()
                    .copied()
            })
            .collect();
        let star = sample
            .iter()
            .flat_map(|&i| {
                self.reference[i as usize * d..(i as usize + 1) * d]
                    .iter()
                    .copied()
            })
            .collect();
        Some(crate::observe::AggregateView {
            mean,
            target,
            spread,
            sample,
            own,
            star,
        })
    }

    /// A 2-D constrained game's local sets at `t`, for watchers.
    fn plane_sets(&self, t: f64) -> Vec<crate::observe::PlaneSet> {
        let Some(c) = self.constraints.as_ref().filter(|_| self.shape.dim == 2) else {
            return Vec::new();
        };
        let mut stack = Vec::new();
        let mut out = Vec::new();
        for i in 0..self.shape.players {
            let sets = c.local(PlayerId(i as u32));
            for s in sets.iter().take(crate::observe::MAX_SETS_PER_PLAYER) {
                out.extend(crate::observe::PlaneSet::of(i as u32, &s.at(t, &mut stack)));
            }
        }
        out
    }

    /// Players lost now (not reporting), in id order.
    pub fn lost(&self) -> impl Iterator<Item = PlayerId> + '_ {
        self.lost.iter().copied()
    }

    /// How the last reference solve went.
    pub fn last_solve(&self) -> SolveStatus {
        self.last_solve
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::games::{build, ScenarioKind};

    #[test]
    fn errors_are_computed_in_id_order_whatever_the_arrival_order() {
        let game = build(ScenarioKind::Cournot, 3, 1, 0);
        let reports = [
            vec![1.0, 2.0, 3.0],
            vec![1.5, 2.5, 2.0],
            vec![0.1, 0.2, 0.3],
        ];
        let mut rows = Vec::new();
        for order in [[0usize, 1, 2], [2, 0, 1], [1, 2, 0]] {
            let mut c = Coordinator::new(game.clone(), 1, 0.1, 1).unwrap();
            c.start(Duration::ZERO).unwrap();
            let mut row = None;
            for i in order {
                row = c.handle_report(PlayerId(i as u32), 0, &reports[i]).unwrap();
            }
            rows.push(row.unwrap());
        }
        assert!(rows
            .iter()
            .all(|r| r.tracking_error.to_bits() == rows[0].tracking_error.to_bits()));
        // Consensus error by hand: mean = [0.8666.., 1.5666.., 1.7666..].
        let mean: Vec<f64> = (0..3)
            .map(|j| reports.iter().map(|r| r[j]).sum::<f64>() / 3.0)
            .collect();
        let expect: f64 = reports
            .iter()
            .flat_map(|r| r.iter().zip(&mean).map(|(a, b)| (a - b) * (a - b)))
            .sum::<f64>()
            .sqrt();
        assert!((rows[0].consensus_error - expect).abs() < 1e-14);
    }

    #[test]
    fn a_snapshot_holds_each_players_own_block_and_the_lost_players() {
        let game = build(ScenarioKind::Quadratic, 2, 2, 0);
        let mut c =
            Coordinator::new(game, 5, 0.1, 1)
                .unwrap()
                .with_loss_policy(LossPolicy::Continue {
                    report_deadline: Duration::from_secs(1),
                });
        c.start(Duration::ZERO).unwrap();
        c.handle_report(PlayerId(0), 0, &[1.0, 2.0, 3.0, 4.0])
            .unwrap();
        let row = c
            .handle_report(PlayerId(1), 0, &[5.0, 6.0, 7.0, 8.0])
            .unwrap()
            .unwrap();
        let s = c.snapshot(&row);
        // Player 0 owns entries 0..2 of its report, player 1 entries 2..4 of its.
        assert_eq!(s.own, vec![1.0, 2.0, 7.0, 8.0]);
        assert_eq!(s.target, c.reference());
        assert!(s.lost.is_empty() && !s.degraded);
        c.next_tick(Duration::ZERO).unwrap();
        c.handle_player_lost(PlayerId(1)).unwrap();
        let row = c
            .handle_report(PlayerId(0), 1, &[1.5, 2.5, 3.0, 4.0])
            .unwrap()
            .unwrap();
        let s = c.snapshot(&row);
        assert_eq!((s.lost, s.degraded), (vec![1], true));
        assert_eq!(s.own, vec![1.5, 2.5, 7.0, 8.0]);
        // A 1-D game has no plane.
        let mut c = Coordinator::new(build(ScenarioKind::Cournot, 2, 1, 0), 1, 0.1, 1).unwrap();
        c.start(Duration::ZERO).unwrap();
        c.handle_report(PlayerId(0), 0, &[1.0, 2.0]).unwrap();
        let row = c
            .handle_report(PlayerId(1), 0, &[1.0, 2.0])
            .unwrap()
            .unwrap();
        assert!(c.snapshot(&row).own.is_empty());
    }

    /// A reference that cannot be computed names the tick (and, from the
    /// solver, the constraint and its values). The budget cannot be met
    /// at t = 0.1 only, an instant the file's checks do not sample (a
    /// run's are all checked by the settings, not by the coordinator).
    #[test]
    fn a_failed_reference_names_its_tick() {
        let text = "players = 2\ndim = 1\n[[cost]]\nplayer = 0\nJ = \"0.5*(x0 - 1)^2\"\n[[cost]]\nplayer = 1\nJ = \"0.5*(x1 - 1)^2\"\n[[local]]\nplayer = 0\nlow = [\"0\"]\nhigh = [\"1\"]\n[[local]]\nplayer = 1\nlow = [\"0\"]\nhigh = [\"1\"]\n[[shared]]\nb = \"1 - 6*max(0, 1 - 2000*abs(t - 0.1))\"\n[[shared.term]]\nplayer = 0\na = [\"1\"]\n";
        let game = Arc::new(crate::games::file::FileGame::parse("g.toml", text).unwrap());
        let mut c = Coordinator::new(game, 5, 0.1, 1).unwrap();
        c.start(Duration::ZERO).unwrap();
        c.handle_report(PlayerId(0), 0, &[0.5, 0.5]).unwrap();
        c.handle_report(PlayerId(1), 0, &[0.5, 0.5]).unwrap();
        let e = c.next_tick(SECOND).unwrap_err().to_string();
        assert!(
            e.starts_with(
                "tick 1: the reference Nash equilibrium solver did not converge at t = 0.1"
            ),
            "{e}"
        );
        assert!(e.contains("; the largest residual is "), "{e}");
        assert!(
            e.contains("; the sets are degenerate at this instant: [[shared]] 0: cannot be met"),
            "{e}"
        );
    }

    /// Issue 38: a divergence names both causes the coordinator cannot
    /// tell apart, a gradient that stopped being finite (a Python gradient
    /// that raised, a cost NaN at the estimate) and steps too large, not
    /// the steps alone.
    #[test]
    fn a_divergence_is_not_blamed_on_the_step_sizes_alone() {
        let mut c = Coordinator::new(build(ScenarioKind::Quadratic, 3, 1, 0), 5, 0.1, 1).unwrap();
        c.start(Duration::ZERO).unwrap();
        let e = c.handle_diverged(PlayerId(1), 0, 0).unwrap().to_string();
        assert_eq!(
            e,
            "player 1's estimate diverged at tick 0, step 0 of the tick: its gradient was not finite there (the player's process says why if it failed), or the step sizes are too large (`nashtrack theory` gives Lemma 3's ranges)"
        );
    }

    const SECOND: Duration = Duration::from_secs(1);

    fn continuing(players: usize) -> Coordinator {
        let game = build(ScenarioKind::Cournot, players, 1, 0);
        Coordinator::new(game, 5, 0.1, 1)
            .unwrap()
            .with_loss_policy(LossPolicy::Continue {
                report_deadline: 4 * SECOND,
            })
    }

    #[test]
    fn past_the_report_deadline_a_tick_reuses_the_last_reports_of_missing_players() {
        let mut c = continuing(2);
        c.start(Duration::ZERO).unwrap();
        assert_eq!(c.poll_timeout(), None, "no deadline during tick 0");
        assert_eq!(c.handle_timeout(100 * SECOND), None);
        c.handle_report(PlayerId(0), 0, &[1.0, 2.0]).unwrap();
        c.handle_report(PlayerId(1), 0, &[3.0, 4.0]).unwrap();
        c.next_tick(10 * SECOND).unwrap();
        assert_eq!(c.poll_timeout(), Some(14 * SECOND));
        assert_eq!(c.handle_timeout(13 * SECOND), None, "before the deadline");
        assert_eq!(c.handle_timeout(14 * SECOND).map(|r| r.k), Some(1));
        c.next_tick(20 * SECOND).unwrap();
        c.handle_report(PlayerId(0), 2, &[1.5, 2.5]).unwrap();
        let row = c.handle_timeout(24 * SECOND).unwrap();
        // Player 1 counts with its tick-0 report [3, 4].
        let mean = [2.25, 3.25];
        let expect = [[1.5, 2.5], [3.0, 4.0]]
            .iter()
            .flat_map(|x| x.iter().zip(&mean).map(|(a, b)| (a - b) * (a - b)))
            .sum::<f64>()
            .sqrt();
        assert!((row.consensus_error - expect).abs() < 1e-12);
        assert_eq!(c.last_report(PlayerId(1)), Some(&[3.0, 4.0][..]));
        assert_eq!(c.handle_timeout(99 * SECOND), None, "nothing left to force");
        assert_eq!(c.degraded_ticks(), &[1, 2]);
        assert_eq!(c.next_tick(30 * SECOND).unwrap().map(|t| t.k), Some(3));
    }

    #[test]
    fn a_lost_player_is_not_waited_for_and_rejoins_with_its_last_report() {
        let mut c = continuing(3);
        assert_eq!(c.handle_player_lost(PlayerId(2)), Ok(None), "before tick 0");
        c.start(Duration::ZERO).unwrap();
        for i in 0..3 {
            c.handle_report(PlayerId(i), 0, &[i as f64; 3]).unwrap();
        }
        c.next_tick(Duration::ZERO).unwrap();
        c.handle_report(PlayerId(0), 1, &[0.5; 3]).unwrap();
        assert_eq!(
            c.handle_player_lost(PlayerId(2)),
            Ok(None),
            "1 still missing"
        );
        // The last report the tick waits for completes it without player 2.
        assert_eq!(
            c.handle_report(PlayerId(1), 1, &[1.5; 3])
                .unwrap()
                .map(|r| r.k),
            Some(1)
        );
        c.next_tick(Duration::ZERO).unwrap();
        c.handle_report(PlayerId(0), 2, &[0.5; 3]).unwrap();
        c.handle_report(PlayerId(1), 2, &[0.5; 3]).unwrap();
        assert_eq!(c.degraded_ticks(), &[1, 2]);
        c.next_tick(Duration::ZERO).unwrap();
        let back = c.handle_player_back(PlayerId(2)).unwrap();
        assert_eq!(
            (back.player, back.k, back.x),
            (PlayerId(2), 4, &[2.0; 3][..])
        );
        assert_eq!(
            c.absences(),
            &[Absence {
                player: PlayerId(2),
                lost_at: 1,
                rejoined_at: Some(4)
            }]
        );
        // It rejoins at tick 4: tick 3 does not wait for it, tick 4 does.
        c.handle_report(PlayerId(0), 3, &[0.5; 3]).unwrap();
        assert!(c
            .handle_report(PlayerId(1), 3, &[0.5; 3])
            .unwrap()
            .is_some());
        c.next_tick(Duration::ZERO).unwrap();
        c.handle_report(PlayerId(0), 4, &[0.5; 3]).unwrap();
        assert_eq!(c.handle_report(PlayerId(1), 4, &[0.5; 3]), Ok(None));
        assert_eq!(c.handle_timeout(Duration::ZERO), None);
        assert_eq!(c.degraded_ticks(), &[1, 2, 3]);
    }

    #[test]
    fn under_abort_a_lost_player_ends_the_run_and_losing_all_ends_any_run() {
        let game = build(ScenarioKind::Cournot, 2, 1, 0);
        let mut c = Coordinator::new(game, 5, 0.1, 1).unwrap();
        c.start(Duration::ZERO).unwrap();
        assert_eq!(
            c.handle_player_lost(PlayerId(1)),
            Err(CoordinatorError::PlayerLost {
                player: PlayerId(1),
                k: 0
            }),
            "tick 0 is not reported yet"
        );
        assert!(c.handle_player_back(PlayerId(1)).is_none());
        assert_eq!(c.poll_timeout(), None);
        let mut c = continuing(2);
        c.start(Duration::ZERO).unwrap();
        assert_eq!(c.handle_player_lost(PlayerId(0)), Ok(None));
        assert_eq!(
            c.handle_player_lost(PlayerId(1)),
            Err(CoordinatorError::AllLost {
                last: PlayerId(1),
                k: 0
            })
        );
    }

    /// `--report-every 3` over 7 ticks: full reports (and written rows) at
    /// ticks 0, 3, 6 and the last, 7; empty reports between; a report of
    /// the wrong kind for its tick is refused; a quiet tick keeps the last
    /// full report as the player's last report.
    #[test]
    fn a_report_cadence_takes_empty_reports_between_full_ones() {
        let game = build(ScenarioKind::Cournot, 2, 1, 0);
        let mut c = Coordinator::new(game, 7, 0.1, 1)
            .unwrap()
            .with_report_every(3);
        c.start(Duration::ZERO).unwrap();
        let mut written = Vec::new();
        for k in 0..=7u64 {
            if k > 0 {
                assert_eq!(c.next_tick(Duration::ZERO).unwrap().map(|t| t.k), Some(k));
            }
            let full = [k as f64, 1.0];
            let (right, wrong): (&[f64], &[f64]) = match k % 3 == 0 || k == 7 {
                true => (&full, &[]),
                false => (&[], &full),
            };
            assert_eq!(
                c.handle_report(PlayerId(0), k, wrong),
                Err(Rejected::WrongDimension {
                    expected: right.len(),
                    got: wrong.len()
                }),
                "tick {k}"
            );
            assert_eq!(c.handle_report(PlayerId(0), k, right), Ok(None));
            // The same again answers a repeat; anything else is refused.
            assert_eq!(
                c.handle_report(PlayerId(0), k, right),
                Err(Rejected::Repeat { k, s: 0 })
            );
            let other = [k as f64, 2.0];
            let other: &[f64] = if right.is_empty() { &[] } else { &other };
            let row = c.handle_report(PlayerId(1), k, other).unwrap().unwrap();
            assert_eq!((row.k, row.t), (k, k as f64 * 0.1));
            if row.written {
                assert!(row.tracking_error.is_finite() && row.consensus_error > 0.0);
                written.push(k);
            } else {
                assert!(row.tracking_error.is_nan() && row.inputs.is_none());
            }
            let last_full = k - k % 3;
            assert_eq!(
                c.last_report(PlayerId(0)),
                Some(&[last_full.max(if k == 7 { 7 } else { 0 }) as f64, 1.0][..])
            );
        }
        assert_eq!(written, [0, 3, 6, 7]);
        assert_eq!(c.next_tick(Duration::ZERO), Ok(None));
    }

    #[test]
    fn bad_reports_are_rejected_and_do_not_count() {
        let game = build(ScenarioKind::Cournot, 2, 1, 0);
        let mut c = Coordinator::new(game, 5, 0.1, 1).unwrap();
        c.start(Duration::ZERO).unwrap();
        assert_eq!(
            c.handle_report(PlayerId(0), 1, &[0.0, 0.0]),
            Err(Rejected::Future { k: 1, s: 0 })
        );
        assert_eq!(
            c.handle_report(PlayerId(9), 0, &[0.0, 0.0]),
            Err(Rejected::UnknownSender(PlayerId(9)))
        );
        assert_eq!(
            c.handle_report(PlayerId(0), 0, &[0.0]),
            Err(Rejected::WrongDimension {
                expected: 2,
                got: 1
            })
        );
        assert_eq!(
            c.handle_report(PlayerId(0), 0, &[f64::INFINITY, 0.0]),
            Err(Rejected::NonFinite)
        );
        assert_eq!(c.handle_report(PlayerId(0), 0, &[1.0, 1.0]), Ok(None));
        assert_eq!(
            c.handle_report(PlayerId(0), 0, &[1.0, 2.0]),
            Err(Rejected::Duplicate { k: 0, s: 0 })
        );
        assert_eq!(
            c.next_tick(Duration::ZERO),
            Ok(None),
            "no tick before every report is in"
        );
        assert_eq!(c.waiting_for().collect::<Vec<_>>(), vec![PlayerId(1)]);
        assert!(c
            .handle_report(PlayerId(1), 0, &[1.0, 1.0])
            .unwrap()
            .is_some());
        assert_eq!(c.next_tick(Duration::ZERO).unwrap().map(|t| t.k), Some(1));
        assert_eq!(
            c.handle_report(PlayerId(1), 0, &[1.0, 1.0]),
            Err(Rejected::Stale { k: 0, s: 0 })
        );
    }
}
