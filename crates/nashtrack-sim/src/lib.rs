//! Deterministic in-process simulator: the players and the coordinator of
//! `nashtrack-core` driven through an in-memory network, lossless by
//! default, or with seeded per-link drops and delays ([`LinkFaults`]).
//!
//! # Layout
//!
//! - [`Simulation`]: owns every player and the coordinator, delivers each
//!   message at once, in id order. Same settings and seed, same bits.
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

use std::time::Duration;

use adversary::{AdversaryLink, AdversaryStats, Delivered, Hostile, RunFacts};
use faults::{Action, FaultSchedule};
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

/// Faults on the graph's links (player to player). Ticks and reports
/// stay reliable: the coordinator is the referee, not part of the
/// algorithm. The policy is the networked runtime's: a player waits for
/// its neighbours' iterates until the step's deadline, then goes on with
/// the latest iterate it has from each missing neighbour
/// ([`Player::handle_timeout`]). In the simulator a deadline passes when
/// no message can move any more; a delayed message arrives `delay` such
/// deadlines late, and is dropped as stale if its step is over by then.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkFaults {
    /// Probability that an iterate is lost, per message and link.
    pub drop: f64,
    /// Probability that an iterate is delayed.
    pub late: f64,
    /// How many deadlines a delayed iterate arrives late (at least 1).
    pub delay: u32,
    /// Seed of the fault draws (independent of the run's seed).
    pub seed: u64,
}

/// What the faults did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Iterates sent.
    pub sent: u64,
    /// Iterates dropped.
    pub dropped: u64,
    /// Iterates delayed.
    pub delayed: u64,
    /// Delayed iterates that arrived after their step and were dropped.
    pub arrived_stale: u64,
    /// Deadlines that fired (each lets every waiting player go on).
    pub deadlines: u64,
    /// Iterates that arrived in time but were refused (too far ahead of
    /// the receiver, which fell behind past a deadline).
    pub rejected: u64,
    /// Reports refused by the coordinator because their tick was already
    /// completed without them (past its report deadline), as a networked
    /// coordinator drops them.
    pub late_reports: u64,
}

#[derive(Debug)]
struct InFlight {
    due: u64,
    from: PlayerId,
    to: PlayerId,
    k: u64,
    s: u32,
    x: Vec<f64>,
}

/// All the state machines of one run.
#[derive(Debug)]
pub struct Simulation {
    spec: RunSpec,
    players: Vec<Player>,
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
}

/// Given inputs, replayed into a run ([`Simulation::with_inputs`]).
#[derive(Debug)]
struct Script {
    inputs: std::collections::VecDeque<Hostile>,
    per_message: usize,
    log: Vec<Outcome>,
}

/// What one given input did.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// The input.
    pub input: Hostile,
    /// `Ok` if the target took it.
    pub result: Result<(), Rejected>,
    /// The target's state is exactly what it was before (compared through
    /// its full `Debug` rendering, which prints every float exactly).
    pub unchanged: bool,
}

enum Outgoing {
    Iterate { k: u64, s: u32 },
    Row(Option<Row>),
}

impl Simulation {
    /// A lossless lockstep simulation of `spec`.
    pub fn new(spec: &RunSpec) -> Result<Self, SimError> {
        if spec.game.inputs_live() {
            return Err(SimError::LiveInputs);
        }
        let players: Vec<Player> = spec.ids().map(|i| spec.player(i)).collect();
        let neighbours = spec
            .ids()
            .map(|i| spec.graph.neighbours(i).iter().map(|&(j, _)| j).collect())
            .collect();
        Ok(Simulation {
            spec: spec.clone(),
            up: vec![true; players.len()],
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
                players: spec.settings.players,
                len: spec.game.shape().len(),
                tau: spec.steps_per_tick(),
                ticks: spec.settings.ticks,
                h: spec.settings.h,
                tolerant: false,
            },
            adversary: None,
            script: None,
        })
    }

    /// Replays `inputs` into the run, `per_message` of them after every
    /// real message, whatever they are, and records what each did
    /// ([`Simulation::outcomes`]): for testing the state machines against
    /// arbitrary inputs, or replaying an attack seen in the field. Inputs
    /// aimed at a player that does not exist go to player `to mod N`.
    pub fn with_inputs(mut self, inputs: Vec<Hostile>, per_message: usize) -> Self {
        self.script = Some(Script {
            inputs: inputs.into(),
            per_message,
            log: Vec::new(),
        });
        self
    }

    /// What each input given to [`Simulation::with_inputs`] did so far.
    pub fn outcomes(&self) -> &[Outcome] {
        self.script.as_ref().map_or(&[], |s| &s.log)
    }

    /// The `Debug` rendering of the state machine `input` is aimed at.
    fn target_state(&self, input: &Hostile) -> String {
        match input.target() {
            Some(to) => format!("{:?}", self.players[to.index()]),
            None => format!("{:?}", self.coordinator),
        }
    }

    fn replay_script(&mut self) {
        let n = self.players.len() as u32;
        for _ in 0..self.script.as_ref().map_or(0, |s| s.per_message) {
            let Some(mut input) = self.script.as_mut().and_then(|s| s.inputs.pop_front()) else {
                return;
            };
            if let Hostile::Tick { to, .. }
            | Hostile::Iterate { to, .. }
            | Hostile::Rejoin { to, .. }
            | Hostile::Stop { to, .. } = &mut input
            {
                *to = PlayerId(to.0 % n);
            }
            let before = self.target_state(&input);
            let result = input.apply(&mut self.players, &mut self.coordinator);
            let unchanged = self.target_state(&input) == before;
            if let Some(s) = &mut self.script {
                s.log.push(Outcome {
                    input,
                    result,
                    unchanged,
                });
            }
        }
    }

    /// Mixes hostile inputs into the run: after every real message, `rate`
    /// of them on average, drawn from `seed` ([`adversary`]). Every one
    /// must be refused, so the rows are those of the run without them.
    pub fn with_adversary(mut self, rate: f64, seed: u64) -> Self {
        self.adversary = Some(AdversaryLink::new(rate, seed));
        self
    }

    /// What the adversary did, if there is one.
    pub fn adversary_stats(&self) -> Option<&AdversaryStats> {
        self.adversary.as_ref().map(|a| a.stats())
    }

    /// After a real message: the adversary's inputs, each of which must be
    /// refused. `last` is the iterate just delivered, for replays.
    fn attack(&mut self, last: Option<Delivered>) -> Result<(), SimError> {
        self.replay_script();
        let Some(adv) = &mut self.adversary else {
            return Ok(());
        };
        for _ in 0..adv.count() {
            let input = adv.draw(
                &self.facts,
                &self.players,
                &self.coordinator,
                last.map(|d| (d, self.scratch.as_slice())),
            );
            if input.target().is_some_and(|p| !self.up[p.index()]) {
                // Aimed at a process that is not running: nobody hears it.
                continue;
            }
            match input.apply(&mut self.players, &mut self.coordinator) {
                Err(r) => adv.record(&r),
                Ok(()) => return Err(SimError::AdversaryAccepted(format!("{input:?}"))),
            }
        }
        Ok(())
    }

    /// The same run over faulty links.
    pub fn with_faults(spec: &RunSpec, faults: LinkFaults) -> Result<Self, SimError> {
        let mut sim = Simulation::new(spec)?;
        sim.make_tolerant();
        let stream = nashtrack_core::seed::SeedStream::new(faults.seed, 5, 0);
        sim.faults = Some((
            LinkFaults {
                delay: faults.delay.max(1),
                ..faults
            },
            stream,
        ));
        Ok(sim)
    }

    /// Players that wait for a step at most the settings' step deadline
    /// ([`STEP_DEADLINE`] unless they name one).
    fn make_tolerant(&mut self) {
        self.facts.tolerant = true;
        let deadline = self.spec.settings.policy.tolerant_step_deadline();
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
    fn tolerant(&self) -> bool {
        self.facts.tolerant
    }

    /// Applies the faults scheduled before tick `k` is issued.
    fn apply_faults(&mut self, k: u64) -> Result<(), SimError> {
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
                            self.spec.settings.policy.tolerant_step_deadline(),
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
    fn lose(&mut self, i: PlayerId) -> Result<(), SimError> {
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
    fn drain_events(&mut self, i: usize) -> bool {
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

    /// The virtual clock's reading.
    pub fn clock(&self) -> Duration {
        self.clock
    }

    /// What the link faults did so far.
    pub fn link_stats(&self) -> LinkStats {
        self.stats
    }

    /// Delivers an iterate from `from` to `to` now, later or never.
    fn send(&mut self, from: PlayerId, to: PlayerId, k: u64, s: u32) -> Result<(), SimError> {
        self.stats.sent += 1;
        if !self.up[to.index()] {
            // Nobody is listening: the message is lost.
            return Ok(());
        }
        if let Some((f, rng)) = &mut self.faults {
            // Two draws per message whatever happens, so the fault pattern
            // of one link does not shift with another link's outcomes.
            let (a, b) = (rng.next_f64(), rng.next_f64());
            if a < f.drop {
                self.stats.dropped += 1;
                return Ok(());
            }
            if b < f.late {
                self.stats.delayed += 1;
                let due = self.round + f.delay as u64;
                self.inflight.push(InFlight {
                    due,
                    from,
                    to,
                    k,
                    s,
                    x: self.scratch.clone(),
                });
                return Ok(());
            }
        }
        match self.players[to.index()].handle_iterate(from, k, s, &self.scratch) {
            Ok(()) => self.attack(Some(Delivered { to, from, k, s })),
            // Past deadlines a neighbour can run more than one step ahead;
            // its iterate is then dropped, as the network runtime does.
            Err(_) if self.tolerant() => {
                self.stats.rejected += 1;
                Ok(())
            }
            Err(why) => Err(SimError::Rejected {
                what: format!("{to}"),
                from,
                why,
            }),
        }
    }

    /// One pass of delivery is over: the clock moves by [`PASS`] and every
    /// running player sees it (a wait that just began is timed from now).
    fn tick_clock(&mut self) {
        self.clock += PASS;
        for i in 0..self.players.len() {
            if self.up[i] {
                self.players[i].handle_timeout(self.clock);
            }
        }
    }

    /// No message can move: the virtual clock jumps to the earliest pending
    /// deadline (a player's step, or the coordinator's report deadline),
    /// which passes for whoever it is due for, and the coordinator's timeout
    /// may complete the tick; then delayed iterates due by now arrive.
    /// Returns whether anything happened, and a row if one completed.
    fn deadline(&mut self) -> (bool, Option<Row>) {
        self.tick_clock();
        let due = (0..self.players.len())
            .filter(|&i| self.up[i])
            .filter_map(|i| self.players[i].poll_timeout())
            .chain(self.coordinator.poll_timeout())
            .min();
        if let Some(at) = due {
            self.clock = self.clock.max(at);
        }
        let mut fired = false;
        for i in 0..self.players.len() {
            if self.up[i] {
                self.players[i].handle_timeout(self.clock);
                fired |= self.drain_events(i);
            }
        }
        let row = self.coordinator.handle_timeout(self.clock);
        if fired {
            self.stats.deadlines += 1;
        }
        self.round += 1;
        let round = self.round;
        let due: Vec<InFlight> = {
            let (due, later): (Vec<InFlight>, Vec<InFlight>) = std::mem::take(&mut self.inflight)
                .into_iter()
                .partition(|m| m.due <= round);
            self.inflight = later;
            due
        };
        let delivered = !due.is_empty();
        for m in due {
            let taken = self.up[m.to.index()]
                && self.players[m.to.index()]
                    .handle_iterate(m.from, m.k, m.s, &m.x)
                    .is_ok();
            if !taken {
                self.stats.arrived_stale += 1;
            }
        }
        (
            fired || delivered || row.is_some() || !self.inflight.is_empty(),
            row,
        )
    }

    /// Runs every tick, calling `observer` after each row.
    pub fn run(&mut self, observer: &mut dyn Observer) -> Result<(), SimError> {
        while let Some(row) = self.step()? {
            observer.row(&row, &self.coordinator);
        }
        Ok(())
    }

    /// Runs the next tick (tick 0 first) and returns its row, or `None`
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
        let mut row = None;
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
                        Outgoing::Row(r) => row = row.or(r),
                    }
                }
                self.drain_events(i);
            }
            if progressed {
                if self.tolerant() {
                    self.tick_clock();
                }
                continue;
            }
            if row.is_some() || !self.tolerant() {
                break;
            }
            let (moved, forced) = self.deadline();
            row = row.or(forced);
            if !moved {
                break;
            }
        }
        row.map(Some).ok_or(SimError::Stalled(tick.k))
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
                let r = match self.coordinator.handle_report(from, k, x) {
                    Ok(r) => r,
                    Err(_) if self.tolerant() => {
                        self.stats.late_reports += 1;
                        None
                    }
                    Err(why) => {
                        return Err(SimError::Rejected {
                            what: "the coordinator".into(),
                            from,
                            why,
                        })
                    }
                };
                // Once a tick's row is out the coordinator moves on only
                // when the driver asks, so attacks go before that.
                self.attack(None)?;
                Some(Outgoing::Row(r))
            }
            Some(Transmit::Diverged { k, s }) => {
                return Err(match self.coordinator.handle_diverged(from, k, s) {
                    Ok(e) => e.into(),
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

    /// The players, in id order.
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
    let mut rows = Vec::with_capacity(spec.settings.ticks as usize + 1);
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
        faults::FaultSchedule::new(faults, spec.settings.players, spec.settings.ticks).unwrap();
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
mod constrained_tests;
#[cfg(test)]
mod inputs_tests;

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use nashtrack_core::game::Frozen;
    use nashtrack_core::games::ScenarioKind;
    use nashtrack_core::graph::GraphKind;
    use nashtrack_core::predictor::PredictorKind;
    use nashtrack_core::theory;
    use nashtrack_core::Settings;

    use super::*;

    fn tail_mean(rows: &[Row]) -> f64 {
        let tail = &rows[rows.len() / 2..];
        tail.iter().map(|r| r.tracking_error).sum::<f64>() / tail.len() as f64
    }

    #[test]
    fn same_settings_same_bits() {
        for scenario in ScenarioKind::ALL {
            let mut s = Settings::paper();
            s.scenario = scenario;
            s.players = 6;
            s.dim = scenario.fixed_dim().unwrap_or(2);
            s.ticks = 200;
            s.q = 7;
            s.seed = 42;
            let spec = s.validate().unwrap();
            let a = run_rows(&spec).unwrap();
            let b = run_rows(&s.validate().unwrap()).unwrap();
            assert_eq!(a.len(), 201);
            for (x, y) in a.iter().zip(&b) {
                assert_eq!(x.tracking_error.to_bits(), y.tracking_error.to_bits());
                assert_eq!(x.consensus_error.to_bits(), y.consensus_error.to_bits());
            }
        }
    }

    /// Costs frozen in time, no predictor: Lemma 3 says every tick shrinks
    /// the error by at least rho^tau. Check the measured rate is below 1 and
    /// below the bound, on the paper's robots and on another graph.
    #[test]
    fn static_case_converges_linearly_within_lemma_3() {
        for (graph, tau) in [(GraphKind::Ring, 1u32), (GraphKind::Complete, 3)] {
            let mut s = Settings::paper();
            s.predictor = PredictorKind::None;
            s.graph = graph.clone();
            s.tau = tau;
            s.eps = 0.05;
            s.ticks = 4000;
            let mut spec = s.validate().unwrap();
            let rho_tau = theory::analyse(&spec).unwrap().rho_tau().unwrap();
            spec.game = Arc::new(Frozen::new(spec.game.clone(), 3.0));
            let rows = run_rows(&spec).unwrap();
            let mut worst: f64 = 0.0;
            for w in rows.windows(2) {
                worst = worst.max(w[1].tracking_error / w[0].tracking_error);
            }
            let e = |k: usize| rows[k].tracking_error;
            let measured = (e(4000) / e(2000)).powf(1.0 / 2000.0);
            assert!(measured < 1.0, "{graph:?}: rate {measured}");
            assert!(
                worst <= rho_tau + 1e-12,
                "{graph:?}: worst one-tick ratio {worst} > rho^tau {rho_tau}"
            );
            assert!(e(4000) < 1e-2 * e(0), "{graph:?}: {} -> {}", e(0), e(4000));
        }
    }

    /// The error-versus-h law: with a predictor the steady tracking error
    /// shrinks like h^2, without one like h. Regime: robots, alpha = 0.05,
    /// eps = 0.05, tau = 100, q = 1 (prediction from the last two
    /// iterates), horizon 200 s, h from 0.2 down to 0.025.
    #[test]
    fn error_scales_like_h_squared_with_prediction_and_h_without() {
        let hs = [0.2, 0.1, 0.05, 0.025];
        let slope = |predictor: PredictorKind| {
            let errs: Vec<f64> = hs
                .iter()
                .map(|&h| {
                    let mut s = Settings::paper();
                    s.eps = 0.05;
                    s.tau = 100;
                    s.q = 1;
                    s.h = h;
                    s.ticks = (200.0 / h) as u64;
                    s.predictor = predictor;
                    tail_mean(&run_rows(&s.validate().unwrap()).unwrap())
                })
                .collect();
            // Least-squares slope of log(err) against log(h).
            let xs: Vec<f64> = hs.iter().map(|h: &f64| h.ln()).collect();
            let ys: Vec<f64> = errs.iter().map(|e| e.ln()).collect();
            let (mx, my) = (xs.iter().sum::<f64>() / 4.0, ys.iter().sum::<f64>() / 4.0);
            let num: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
            let den: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
            (num / den, errs)
        };
        let (with, e1) = slope(PredictorKind::Dpca);
        let (without, e0) = slope(PredictorKind::None);
        eprintln!("slopes: dpca {with:.3} {e1:?}, none {without:.3} {e0:?}");
        assert!(
            (with - 2.0).abs() < 0.25,
            "dpca slope {with}, errors {e1:?}"
        );
        assert!(
            (without - 1.0).abs() < 0.25,
            "no-predictor slope {without}, errors {e0:?}"
        );
        assert!(
            e1.iter().zip(&e0).all(|(a, b)| a < b),
            "dpca {e1:?} vs none {e0:?}"
        );
    }

    /// The model-based predictor's law: with the velocity of `x*` tracked
    /// exactly (an affine game, one relay round), the lag a correction
    /// leaves is gone and the tail error falls like h^2 (the local
    /// differences of the ratios approach 4 as h halves), and it is lower
    /// than DPCA's at the same exchanges per tick. Regime: robots, eps =
    /// 0.5, 300 s, h from 0.05 down to 0.0125.
    #[test]
    fn the_velocity_tracker_s_error_scales_like_h_squared_and_beats_dpca() {
        let run = |predictor: PredictorKind, tau: u32, h: f64| {
            let mut s = Settings::paper();
            s.eps = 0.5;
            s.q = 1;
            s.tau = tau;
            s.h = h;
            s.ticks = (300.0 / h) as u64;
            s.predictor = predictor;
            tail_mean(&run_rows(&s.validate().unwrap()).unwrap())
        };
        let newton = PredictorKind::Newton { rounds: 1 };
        let errs: Vec<f64> = [0.05, 0.025, 0.0125]
            .iter()
            .map(|&h| run(newton, 1, h))
            .collect();
        let ratios: Vec<f64> = errs.windows(2).map(|w| w[0] / w[1]).collect();
        eprintln!("newton:1 errors {errs:?}, ratios {ratios:?}");
        assert!(
            ratios.iter().all(|r| (3.5..4.5).contains(r)),
            "ratios {ratios:?} of {errs:?}"
        );
        // Two exchanges per tick each: one round and one correction step
        // against two correction steps.
        let dpca = run(PredictorKind::Dpca, 2, 0.05);
        assert!(errs[0] < 0.5 * dpca, "newton:1 {} vs dpca {dpca}", errs[0]);
    }

    fn lossy_rows(spec: &RunSpec, faults: LinkFaults) -> (Vec<Row>, LinkStats, u64) {
        let mut sim = Simulation::with_faults(spec, faults).unwrap();
        let mut rows = Vec::new();
        sim.run(&mut |r: &Row, _: &Coordinator| rows.push(r.clone()))
            .unwrap();
        let degraded = sim.players().iter().map(|p| p.degraded_steps()).sum();
        (rows, sim.link_stats(), degraded)
    }

    fn own_settings() -> Settings {
        let mut s = Settings::paper();
        s.eps = 0.05;
        s.tau = 10;
        s.q = 20;
        s.ticks = 1000;
        s
    }

    #[test]
    fn fault_free_links_give_the_lossless_bits() {
        let spec = own_settings().validate().unwrap();
        let clean = run_rows(&spec).unwrap();
        let (rows, stats, degraded) = lossy_rows(
            &spec,
            LinkFaults {
                drop: 0.0,
                late: 0.0,
                delay: 1,
                seed: 9,
            },
        );
        assert_eq!(degraded, 0);
        assert_eq!(stats.dropped + stats.delayed + stats.deadlines, 0);
        assert!(rows
            .iter()
            .zip(&clean)
            .all(|(a, b)| a.tracking_error.to_bits() == b.tracking_error.to_bits()));
    }

    /// Drops and delays degrade tracking gracefully: the run completes,
    /// consensus and tracking stay bounded, the damage grows with the loss
    /// rate, and the same fault seed gives the same bits.
    #[test]
    fn lossy_links_degrade_gracefully_and_deterministically() {
        let spec = own_settings().validate().unwrap();
        let clean = tail_mean(&run_rows(&spec).unwrap());
        let mut last = clean;
        for drop in [0.05, 0.2, 0.5] {
            let f = LinkFaults {
                drop,
                late: 0.1,
                delay: 2,
                seed: 3,
            };
            let (rows, stats, degraded) = lossy_rows(&spec, f);
            let (again, _, _) = lossy_rows(&spec, f);
            assert_eq!(rows.len(), 1001);
            assert!(
                rows.iter()
                    .zip(&again)
                    .all(|(a, b)| a.tracking_error.to_bits() == b.tracking_error.to_bits()),
                "same seed, same bits"
            );
            let lost = stats.dropped as f64 / stats.sent as f64;
            assert!((lost - drop).abs() < 0.02, "drop rate {lost} vs {drop}");
            assert!(
                stats.delayed > 0 && stats.arrived_stale > 0 && degraded > 0,
                "{stats:?}"
            );
            let tail = tail_mean(&rows);
            let cons = rows[800..]
                .iter()
                .map(|r| r.consensus_error)
                .fold(0.0, f64::max);
            eprintln!("drop {drop}: tail error {tail:.4} (lossless {clean:.4}), consensus {cons:.4}, {stats:?}, degraded steps {degraded}");
            assert!(
                tail.is_finite() && tail < 20.0 * clean,
                "drop {drop}: {tail} vs lossless {clean}"
            );
            assert!(
                cons < 0.05 * rows[0].consensus_error,
                "drop {drop}: consensus {cons}"
            );
            assert!(
                tail >= last * 0.9,
                "damage should not shrink as losses grow: {tail} after {last}"
            );
            last = tail;
        }
    }

    /// The fault path of the networked runtime, replayed: settings of the
    /// networked rejoin test (docs/reliability.md).
    fn rejoin_spec() -> RunSpec {
        let mut s = nashtrack_core::Settings::paper();
        s.eps = 0.05;
        s.tau = 10;
        s.q = 20;
        s.ticks = 3000;
        s.validate().unwrap()
    }

    const CONTINUE: LossPolicy = nashtrack_core::policy::CONTINUE;

    /// The first tick from which the error stays within 1.5x (plus 0.05) of
    /// the fault-free run's until the end (the networked test's bound).
    fn recovered_at(rows: &[Row], clean: &[Row], from: u64) -> Option<u64> {
        let within = |k: usize| rows[k].tracking_error <= 1.5 * clean[k].tracking_error + 0.05;
        (from as usize..rows.len())
            .find(|&k| (k..rows.len()).all(within))
            .map(|k| k as u64)
    }

    #[test]
    fn a_crashed_player_restarts_rejoins_and_the_error_recovers_the_same_way_twice() {
        crashed_player_recovers(&rejoin_spec());
    }

    /// The same with prediction rounds: a rejoined player's late round
    /// vectors mark it back, so its neighbours wait for it again.
    #[test]
    fn a_crashed_player_recovers_with_prediction_rounds_too() {
        let mut s = rejoin_spec().settings;
        s.predictor = PredictorKind::Newton { rounds: 1 };
        crashed_player_recovers(&s.validate().unwrap());
    }

    fn crashed_player_recovers(spec: &RunSpec) {
        let spec = spec.clone();
        let clean = run_rows(&spec).unwrap();
        let faults = [
            faults::Fault::Crash {
                player: PlayerId(2),
                at: 300,
            },
            faults::Fault::Restart {
                player: PlayerId(2),
                at: 400,
            },
        ];
        let (rows, sim) = faulty_rows(&spec, &faults, CONTINUE);
        assert_eq!(rows.len(), 3001);
        let referee = sim.coordinator();
        assert_eq!(
            referee.absences(),
            &[nashtrack_core::Absence {
                player: PlayerId(2),
                lost_at: 300,
                rejoined_at: Some(400)
            }]
        );
        // Every tick it missed is degraded; past its rejoin, at most a few
        // more while it catches up with its neighbours' steps.
        let degraded = referee.degraded_ticks();
        assert_eq!(degraded[..100], (300..400).collect::<Vec<u64>>()[..]);
        assert!(degraded.iter().all(|&k| k < 410), "{degraded:?}");
        assert!(sim.is_up(PlayerId(2)));
        let back = recovered_at(&rows, &clean, 400).expect("the error never recovered");
        assert!(back - 400 < 1500, "recovery took {} ticks", back - 400);
        // While it is gone the error does grow: the fault is real.
        assert!(rows[399].tracking_error > clean[399].tracking_error);
        // Deterministic: the same faults, the same bits.
        let (again, _) = faulty_rows(&spec, &faults, CONTINUE);
        assert!(rows
            .iter()
            .zip(&again)
            .all(
                |(a, b)| a.tracking_error.to_bits() == b.tracking_error.to_bits()
                    && a.consensus_error.to_bits() == b.consensus_error.to_bits()
            ));
    }

    #[test]
    fn a_cut_off_player_leaves_is_restarted_after_the_cut_and_recovers() {
        let spec = rejoin_spec();
        let clean = run_rows(&spec).unwrap();
        let cut = [faults::Fault::Cut {
            player: PlayerId(1),
            from: 500,
            to: 700,
        }];
        let (rows, sim) = faulty_rows(&spec, &cut, CONTINUE);
        assert_eq!(
            sim.coordinator().absences(),
            &[nashtrack_core::Absence {
                player: PlayerId(1),
                lost_at: 500,
                rejoined_at: Some(701)
            }]
        );
        let back = recovered_at(&rows, &clean, 701).expect("the error never recovered");
        assert!(back - 701 < 1500, "recovery took {} ticks", back - 701);
    }

    #[test]
    fn under_abort_a_crash_ends_the_run_naming_the_player() {
        let spec = rejoin_spec();
        let crash = [faults::Fault::Crash {
            player: PlayerId(3),
            at: 10,
        }];
        let schedule = faults::FaultSchedule::new(&crash, 5, 3000).unwrap();
        let mut sim = Simulation::new(&spec)
            .unwrap()
            .with_player_faults(schedule, LossPolicy::Abort)
            .unwrap();
        let err = sim
            .run(&mut |_: &Row, _: &Coordinator| {})
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("player 3 died") && err.contains("tick 10"),
            "{err}"
        );
    }
}
