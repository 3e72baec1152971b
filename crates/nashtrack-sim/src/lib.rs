//! Deterministic in-process simulator: the players and the coordinator of
//! `nashtrack-core` driven through an in-memory network, lossless by
//! default, or with seeded per-link drops and delays ([`LinkFaults`]).
//!
//! # Layout
//!
//! - [`Simulation`]: owns every player and the coordinator, delivers each
//!   message at once, in id order (lockstep delivery, here). Same settings
//!   and seed, same bits. An aggregative game's players run as one block
//!   of arrays ([`nashtrack_core::aggregative::block`]) when nothing but
//!   lossless lockstep is asked for, with the bits of their machines
//!   ([`Simulation::machines`] runs those instead).
//! - `network`: the lossy network ([`LinkFaults`]) and the virtual clock
//!   its deadlines run on; `crashes`: player faults on a schedule
//!   ([`faults`]) and the loss policy's answers; `injection`: hostile
//!   inputs replayed at a target and a seeded adversary ([`adversary`]).
//! - [`session`]: the processes' session machines (the coordinator's and
//!   the hosts') over an in-memory transport, on a virtual clock (start-up,
//!   refusal, crash and rejoin, repeats, real-time pacing, live inputs,
//!   deterministically).
//! - [`trace`]: the trace CSV shared by every driver (`sim`, the networked
//!   coordinator, the compose demo).
//! - [`files`]: bounded reads of the text files a user names.
//!
//! A tick allocates nothing: messages are copied from the sender's buffer
//! into one scratch vector and from there into the receivers' inboxes.

#![warn(missing_docs)]

pub mod adversary;
pub mod faults;
pub mod files;
pub mod trace;

mod crashes;
mod injection;
mod network;
pub mod session;

pub use injection::Outcome;
use injection::Script;
use network::InFlight;
pub use network::{LinkFaults, LinkStats};

use std::time::Duration;

use adversary::{AdversaryLink, AdversaryStats, Delivered, Hostile, RunFacts};
use faults::{Action, FaultSchedule};
use nashtrack_core::aggregative::block::Block;
use nashtrack_core::{
    Coordinator, CoordinatorError, Leave, LossPolicy, Player, PlayerEvent, PlayerId, Rejected, Row,
    RunSpec, Transmit,
};

/// A correction step's deadline and the coordinator's report deadline in
/// a fault-tolerant simulated run: the networked defaults, timed by the
/// simulator's virtual clock (a deadline passes when no message can move
/// any more).
pub use nashtrack_core::policy::{REPORT_DEADLINE, STEP_DEADLINE};

/// How far the virtual clock moves per pass of message delivery in a
/// fault-tolerant run, so that a wait that began later is timed later and
/// the player that has waited longest reaches its deadline first, as on a
/// network (firing every waiting player at once would stagger a ring by
/// one step per hop).
pub const PASS: Duration = Duration::from_micros(1);

/// Why a simulation stopped early.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The referee ended the run.
    #[error(transparent)]
    Coordinator(#[from] CoordinatorError),
    /// The lossless simulator never produces a message a state machine
    /// rejects; this would be a bug in the core or the driver.
    #[error("internal error: {what} rejected a message from {from}: {why}")]
    Rejected {
        /// The state machine that refused.
        what: String,
        /// The sender.
        from: PlayerId,
        /// Why it refused.
        why: Rejected,
    },
    /// The run stalled at this tick with reports missing (a bug in the core or the driver).
    #[error("internal error: the run stalled at tick {0} with reports missing")]
    Stalled(u64),
    /// A state machine took an input that no honest process sends.
    #[error("a state machine accepted a hostile input: {0}")]
    AdversaryAccepted(String),
    /// Live inputs are published while a networked run goes.
    #[error("`inputs = live` reads values published during a networked run (launch, coordinator); the simulator reads a recording: --inputs FILE.csv (docs/inputs.md)")]
    LiveInputs,
}

/// What a driver calls back with after each trace row.
pub trait Observer {
    /// Called once per tick, after every report of tick `row.k` is in. The
    /// coordinator gives access to the reference and to the reports.
    fn row(&mut self, row: &Row, coordinator: &Coordinator);
}

impl<F: FnMut(&Row, &Coordinator)> Observer for F {
    fn row(&mut self, row: &Row, coordinator: &Coordinator) {
        self(row, coordinator)
    }
}

/// All the state machines of one run.
#[derive(Debug)]
pub struct Simulation {
    spec: RunSpec,
    /// Every player's own state machine, or none while the run goes as
    /// one block.
    players: Vec<Player>,
    /// An aggregative game's players as one block of arrays
    /// ([`nashtrack_core::aggregative::block`]): the same bits as their
    /// machines in a lossless lockstep run, at a fraction of the cost.
    block: Option<Block>,
    /// A report's scratch in block runs.
    report: Vec<f64>,
    /// Whether each player's process is running (not crashed, not cut off).
    up: Vec<bool>,
    /// The virtual clock: moves only when nothing else can.
    clock: Duration,
    /// Player faults, by tick.
    schedule: FaultSchedule,
    neighbours: Vec<Vec<PlayerId>>,
    coordinator: Coordinator,
    scratch: Vec<f64>,
    started: bool,
    faults: Option<(LinkFaults, nashtrack_core::seed::SeedStream)>,
    inflight: Vec<InFlight>,
    round: u64,
    stats: LinkStats,
    facts: RunFacts,
    adversary: Option<AdversaryLink>,
    script: Option<Script>,
    /// The row of the tick being run, once complete. It stays here until
    /// the tick ends rather than being passed up the calls: a row is large,
    /// and a tick has many reports and one row.
    completed: Option<Row>,
}

enum Outgoing {
    Iterate {
        k: u64,
        s: u32,
    },
    /// A report went to the coordinator (the row it completed, if any, is
    /// in [`Simulation::completed`]).
    Report,
}

impl Simulation {
    /// A lossless lockstep simulation of `spec`.
    pub fn new(spec: &RunSpec) -> Result<Self, SimError> {
        if spec.game().inputs_live() {
            return Err(SimError::LiveInputs);
        }
        let block = Block::new(spec);
        let players: Vec<Player> = match block {
            Some(_) => Vec::new(),
            None => spec.ids().map(|i| spec.player(i)).collect(),
        };
        let neighbours = spec
            .ids()
            .map(|i| spec.graph().neighbours(i).iter().map(|&(j, _)| j).collect())
            .collect();
        Ok(Simulation {
            spec: spec.clone(),
            up: vec![true; spec.settings().players],
            report: vec![0.0; spec.state_len()],
            block,
            clock: Duration::ZERO,
            schedule: FaultSchedule::default(),
            players,
            neighbours,
            coordinator: spec.coordinator()?,
            scratch: vec![0.0; spec.iterate_len()],
            started: false,
            faults: None,
            inflight: Vec::new(),
            round: 0,
            stats: LinkStats::default(),
            facts: RunFacts {
                players: spec.settings().players,
                len: spec.game().shape().len(),
                iterate_len: spec.iterate_len(),
                tau: spec.steps_per_tick(),
                ticks: spec.settings().ticks,
                h: spec.settings().h,
                tolerant: false,
                reporting: spec.settings().policy.reporting(spec.settings().ticks),
            },
            adversary: None,
            script: None,
            completed: None,
        })
    }

    /// Runs every tick, calling `observer` after each written row (every
    /// tick's, or every `--report-every`-th, [`Row::written`]).
    pub fn run(&mut self, observer: &mut dyn Observer) -> Result<(), SimError> {
        self.run_while(observer, || true).map(|_| ())
    }

    /// [`Simulation::run`], asking `go_on` before each tick: `true` when
    /// every tick ran, `false` when `go_on` stopped it first (a signal,
    /// say; the rows so far have all reached `observer`).
    pub fn run_while(
        &mut self,
        observer: &mut dyn Observer,
        mut go_on: impl FnMut() -> bool,
    ) -> Result<bool, SimError> {
        while go_on() {
            let Some(row) = self.step()? else {
                return Ok(true);
            };
            if row.written {
                observer.row(&row, &self.coordinator);
            }
        }
        Ok(false)
    }

    /// Runs the next tick (tick 0 first) and returns its row (not
    /// [`Row::written`] on a tick `--report-every` leaves out), or `None`
    /// when every tick has run.
    pub fn step(&mut self) -> Result<Option<Row>, SimError> {
        let tick = if self.started {
            if let Some(t) = self.coordinator.current() {
                self.apply_faults(t.k + 1)?;
            }
            match self.coordinator.next_tick(self.clock)? {
                Some(t) => t,
                None => return Ok(None),
            }
        } else {
            self.started = true;
            self.coordinator.start(self.clock)?
        };
        if self.block.is_some() {
            return self.block_tick(tick.k, tick.t);
        }
        for i in 0..self.players.len() {
            if !self.up[i] {
                continue;
            }
            let p = &mut self.players[i];
            p.handle_tick(tick.k, tick.t)
                .map_err(|why| SimError::Rejected {
                    what: format!("{}", p.id()),
                    from: p.id(),
                    why,
                })?;
            self.attack(None)?;
        }
        self.completed = None;
        loop {
            let mut progressed = false;
            for i in 0..self.players.len() {
                if !self.up[i] {
                    continue;
                }
                while let Some(out) = self.poll(i)? {
                    progressed = true;
                    match out {
                        Outgoing::Iterate { k, s } => {
                            let from = PlayerId(i as u32);
                            for n in 0..self.neighbours[i].len() {
                                let j = self.neighbours[i][n];
                                self.send(from, j, k, s)?;
                            }
                        }
                        Outgoing::Report => {}
                    }
                }
                self.drain_events(i);
            }
            if progressed {
                // Lossless lockstep without prediction rounds: once the
                // row is complete every player has finished the tick and
                // primed the next one in its own poll, so a further pass
                // would find nothing. (With rounds it can: a player's look-
                // ahead rounds wait for neighbours later in id order, and
                // where a failure there surfaces depends on it.)
                if self.completed.is_some() && self.ends_with_its_row() {
                    break;
                }
                if self.tolerant() {
                    self.tick_clock();
                }
                continue;
            }
            if self.completed.is_some() || !self.tolerant() {
                break;
            }
            let (moved, forced) = self.deadline();
            if self.completed.is_none() {
                self.completed = forced;
            }
            if !moved {
                break;
            }
        }
        match self.completed.take() {
            Some(row) => Ok(Some(row)),
            None => Err(SimError::Stalled(tick.k)),
        }
    }

    /// Tick `k` of a block run: the block's tick, then every player's
    /// report in id order, as the machines' lockstep run sends them.
    fn block_tick(&mut self, k: u64, t: f64) -> Result<Option<Row>, SimError> {
        let block = self.block.as_mut().expect("a block run");
        if let Err(e) = block.tick(k, t) {
            return Err(match self.coordinator.handle_diverged(e.player, e.k, e.s) {
                Ok(e) => e.into(),
                Err(why) => SimError::Rejected {
                    what: "the coordinator".into(),
                    from: e.player,
                    why,
                },
            });
        }
        let full = self
            .spec
            .settings()
            .policy
            .reporting(self.spec.settings().ticks)
            .full(k);
        // A whole tick's reports go straight into the coordinator's slots.
        let taken = match full {
            true => self
                .coordinator
                .take_all_reports(k, |slots| block.reports(slots)),
            false => None,
        };
        let row = match taken {
            Some(r) => r.map(Some),
            None => {
                self.report.clear();
                if full {
                    let s = self.spec.settings();
                    self.report.resize(s.players * 2 * s.dim, 0.0);
                    block.reports(&mut self.report);
                }
                self.coordinator.handle_all_reports(k, &self.report)
            }
        };
        let row = match row {
            Ok(row) => row,
            Err((from, why)) => {
                return Err(SimError::Rejected {
                    what: "the coordinator".into(),
                    from,
                    why,
                })
            }
        };
        row.map(Some).ok_or(SimError::Stalled(k))
    }

    /// Runs every player's own state machine, as the networked processes
    /// do, rather than an aggregative game's block (the same bits; for
    /// comparing the two, and what faults and hostile inputs need).
    pub fn machines(mut self) -> Self {
        self.ensure_machines();
        self
    }

    /// Builds the players' machines if the run was to go as a block.
    pub(crate) fn ensure_machines(&mut self) {
        if self.block.take().is_some() {
            self.players = self.spec.ids().map(|i| self.spec.player(i)).collect();
        }
    }

    /// Whether the players run as one block of arrays (an aggregative
    /// game in a lossless lockstep run, [`Simulation::machines`]).
    pub fn is_block(&self) -> bool {
        self.block.is_some()
    }

    /// Whether a tick is over once its row is: a lossless lockstep run
    /// with nothing mixed in, whose predictor has no rounds of its own
    /// (exchanges per tick beyond the correction steps).
    fn ends_with_its_row(&self) -> bool {
        let rounds = self.facts.tau > self.spec.settings().tau;
        !rounds && !self.tolerant() && self.nothing_mixed_in()
    }

    /// Takes player `i`'s next message: an iterate is copied to the scratch
    /// buffer for delivery, a report goes straight to the coordinator.
    fn poll(&mut self, i: usize) -> Result<Option<Outgoing>, SimError> {
        let from = PlayerId(i as u32);
        Ok(match self.players[i].poll_transmit() {
            None => None,
            Some(Transmit::Iterate { k, s, x }) => {
                self.scratch.copy_from_slice(x);
                Some(Outgoing::Iterate { k, s })
            }
            Some(Transmit::Report { k, x }) => {
                match self.coordinator.handle_report(from, k, x) {
                    Ok(Some(row)) => {
                        if self.completed.is_none() {
                            self.completed = Some(row);
                        }
                    }
                    Ok(None) => {}
                    Err(_) if self.tolerant() => self.stats.late_reports += 1,
                    Err(why) => {
                        return Err(SimError::Rejected {
                            what: "the coordinator".into(),
                            from,
                            why,
                        })
                    }
                }
                // Once a tick's row is out the coordinator moves on only
                // when the driver asks, so attacks go before that.
                self.attack(None)?;
                Some(Outgoing::Report)
            }
            Some(Transmit::Diverged { k, s }) => {
                return Err(match self.coordinator.handle_diverged(from, k, s) {
                    Ok(e) => e.with_cause(self.players[i].divergence_cause()).into(),
                    Err(why) => SimError::Rejected {
                        what: "the coordinator".into(),
                        from,
                        why,
                    },
                });
            }
        })
    }

    /// Makes every row carry `x*(t_k)` and the players' own strategies
    /// (`--trace-strategies`).
    pub fn with_strategies(mut self, on: bool) -> Self {
        self.coordinator.set_strategies(on);
        self
    }

    /// The referee.
    pub fn coordinator(&self) -> &Coordinator {
        &self.coordinator
    }

    /// The players, in id order (none while they run as a block,
    /// [`Simulation::is_block`]).
    pub fn players(&self) -> &[Player] {
        &self.players
    }

    /// Whether player `i`'s process is running now.
    pub fn is_up(&self, i: PlayerId) -> bool {
        self.up.get(i.index()).copied().unwrap_or(false)
    }
}

/// Runs a whole simulation and returns every row (convenience for tests
/// and the report generator).
pub fn run_rows(spec: &RunSpec) -> Result<Vec<Row>, SimError> {
    let mut sim = Simulation::new(spec)?;
    let mut rows = Vec::with_capacity(spec.settings().ticks as usize + 1);
    sim.run(&mut |r: &Row, _: &Coordinator| rows.push(r.clone()))?;
    Ok(rows)
}

/// Rows compared to the bit: tick, instant and both errors.
#[cfg(test)]
pub(crate) fn row_bits(rows: &[Row]) -> Vec<[u64; 4]> {
    rows.iter()
        .map(|r| {
            [
                r.k,
                r.t.to_bits(),
                r.tracking_error.to_bits(),
                r.consensus_error.to_bits(),
            ]
        })
        .collect()
}

/// Runs `spec` with the player faults `faults` under `policy`: the rows,
/// and the simulation for its players' state at the end.
#[cfg(test)]
pub(crate) fn faulty_rows(
    spec: &RunSpec,
    faults: &[faults::Fault],
    policy: LossPolicy,
) -> (Vec<Row>, Simulation) {
    let schedule =
        faults::FaultSchedule::new(faults, spec.settings().players, spec.settings().ticks).unwrap();
    let mut sim = Simulation::new(spec)
        .unwrap()
        .with_player_faults(schedule, policy)
        .unwrap();
    let mut rows = Vec::new();
    sim.run(&mut |r: &Row, _: &Coordinator| rows.push(r.clone()))
        .unwrap();
    (rows, sim)
}

#[cfg(test)]
mod aggregative_tests;
#[cfg(test)]
mod constrained_tests;
#[cfg(test)]
mod inputs_tests;

#[cfg(test)]
mod tests;
