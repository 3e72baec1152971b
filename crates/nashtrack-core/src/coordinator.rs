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

mod errors;
mod losses;
mod repeat;
mod reports;
mod snapshot;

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
    /// `|x*(t_k)|` over its `N d` entries (scaled, so that it is finite
    /// whenever they are), for judging the run's errors against the size
    /// of what it tracks ([`crate::outcome::BlowUp`]): not a trace column
    /// (a trace's `x*` columns are with `--strategies`). None in a row not
    /// written and in one read back from a trace.
    pub equilibrium_norm: Option<f64>,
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
            equilibrium_norm: None,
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
    // Both causes are named unless the driver knows which: the coordinator
    // cannot tell a gradient that stopped being finite (a cost NaN at the
    // estimate, a Python gradient that raised: the player's process says
    // why) from steps too large.
    #[error("{}", reports::diverged(*player, *k, *s, *t, cause.as_deref()))]
    /// A player's estimate stopped being finite.
    Diverged {
        /// The player that diverged.
        player: PlayerId,
        /// The tick it diverged at.
        k: u64,
        /// The step within that tick.
        s: u32,
        /// The tick's instant `t_k = k h`.
        t: f64,
        /// Why, when the driver holds the player and its cost names it
        /// ([`crate::Player::divergence_cause`]); the coordinator never
        /// knows ([`CoordinatorError::with_cause`]).
        cause: Option<String>,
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
            "player 1's estimate diverged at tick 0, step 0 of the tick (t = 0): its gradient was not finite there (the player's process says why if it failed), or the step sizes are too large (`nashtrack theory` gives Lemma 3's ranges)"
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
