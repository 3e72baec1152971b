//! The session of the coordinator process: the counterpart of
//! [`super::HostSession`], around the referee ([`Coordinator`]).
//!
//! What it decides, and a driver no longer does:
//!
//! - **The start.** The hosts' tokens go to its [`Seating`]; once every
//!   player is ready it samples the live inputs, starts the referee and
//!   sends tick 0. A token with other settings refuses the run; a token of
//!   no host of the run is a drop.
//! - **Pacing.** Each next tick goes out as soon as the one before is
//!   complete (lockstep), or at its instant `k h` after tick 0 in real
//!   time ([`Pacing`]): [`CoordinatorCommand::Tick`] says when.
//! - **Reports.** A host speaks for the seats its tokens name and for no
//!   other player; a report the referee refuses is counted and dropped; a
//!   complete tick is a row ([`CoordinatorCommand::Row`]).
//! - **Losses, returns, repeats, timeouts.** A host's token gone loses its
//!   players (the referee's loss policy says what that does), its ready
//!   token back rejoins them; an overdue tick is sent again to the players
//!   that can answer it; start-up and tick timeouts end the run.
//! - **Live inputs.** The latest value of each input is what the next tick
//!   uses; the players that read inputs get the tick with their values.
//! - **The end.** [`CoordinatorCommand::Finish`] names the tick the stop
//!   message names and why the run ended; [`CoordinatorSession::status`]
//!   is what watchers are shown.
//!
//! As for the host, the driver hands it events (a token, a decoded
//! report, an input's value, the clock reads `now`) and drains
//! [`CoordinatorSession::poll_command`]; it reads no clock itself, so the
//! simulator drives it on a virtual clock and nashtrack-net over Zenoh on
//! the wall clock.

use std::collections::VecDeque;
use std::time::Duration;

use crate::coordinator::{Coordinator, CoordinatorError, Row, Tick};
use crate::drops::{DropReason, Drops};
use crate::fingerprint::Fingerprint;
use crate::observe::{RunStatus, Snapshot};
use crate::session::host::SeatReport;
use crate::session::pacing::Pacing;
use crate::session::seating::{PlayerToken, Seated, Seating, Waited};
use crate::{Game, PlayerId, RunFile, RunSpec};

/// One item of a host's report as the coordinator's driver decoded it.
#[derive(Clone, Debug, PartialEq)]
pub enum Reported {
    /// A seat's report or divergence.
    Seat(SeatReport),
    /// A seat's estimate whose drop counts did not read: it is dropped
    /// (after the check that the host holds the seat).
    UnreadableCounts {
        /// The seat.
        player: PlayerId,
    },
}

impl Reported {
    fn player(&self) -> PlayerId {
        match self {
            Reported::Seat(SeatReport::Estimate { player, .. })
            | Reported::Seat(SeatReport::Diverged { player, .. })
            | Reported::UnreadableCounts { player } => *player,
        }
    }
}

/// A message on a host's report key, as the driver decoded it.
#[derive(Clone, Debug, PartialEq)]
pub enum HostReport {
    /// The single form: one seat's, the host's own player's.
    Single(Reported),
    /// Several seats' reports in one message.
    Several(Vec<Reported>),
    /// Something else than a report (it is dropped).
    NotAReport,
}

/// Why the run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Ending {
    /// Every tick is complete.
    Complete,
    /// A host's token carried other settings (`theirs`: `None` when it
    /// does not read).
    Refused {
        /// The host (its lowest player).
        player: PlayerId,
        /// Its fingerprint.
        theirs: Option<Fingerprint>,
    },
    /// Not every player was ready in time.
    Startup {
        /// The timeout.
        after: Duration,
        /// The players not ready.
        missing: Vec<u32>,
    },
    /// Nothing moved for the tick timeout.
    Tick {
        /// The tick under way.
        k: u64,
        /// The timeout.
        after: Duration,
        /// The players whose reports it waited for.
        waiting: Vec<u32>,
    },
    /// The referee cannot go on (a loss under the abort policy, a
    /// divergence, a reference that could not be computed).
    Failed(CoordinatorError),
}

/// What happened, for the driver's log; it changes nothing.
#[derive(Clone, Debug, PartialEq)]
pub enum CoordinatorNotice {
    /// Every player is ready: tick 0 goes out.
    AllReady,
    /// `player` was lost during tick `k` and the run goes on without it.
    Lost {
        /// The player.
        player: PlayerId,
        /// The tick under way.
        k: u64,
    },
    /// Tick `k` was completed without every report.
    Degraded {
        /// The tick.
        k: u64,
    },
    /// Tick `k` goes out again to `to` players: no report yet from
    /// `waiting`.
    Repeat {
        /// The tick.
        k: u64,
        /// The players whose reports are missing.
        waiting: Vec<u32>,
        /// How many players it goes to.
        to: usize,
    },
}

/// What the session tells its driver to do, in order.
// A row with its snapshot is the common command, not a rare large one:
// boxing it would allocate once per tick for nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum CoordinatorCommand {
    /// Send `tick` to every player, at `at` (real time: the driver's
    /// clock) or now (`None`); each reader of live inputs is sent its own
    /// copy with the values (`inputs`, in the order of the game's
    /// `inputs_of`) instead.
    Tick {
        /// The tick.
        tick: Tick,
        /// When it goes out.
        at: Option<Duration>,
        /// The readers of live inputs and their values.
        inputs: Vec<(PlayerId, Vec<f64>)>,
    },
    /// Send `tick` again, now: to each reader of live inputs asked its own
    /// copy (`inputs`, first), to the other players asked (`plain`) one
    /// message naming them.
    Repeat {
        /// The tick.
        tick: Tick,
        /// The readers of live inputs asked, and their values.
        inputs: Vec<(PlayerId, Vec<f64>)>,
        /// The other players asked.
        plain: Vec<PlayerId>,
    },
    /// `player` is back: it rejoins at tick `k` from estimate `x`.
    Rejoin {
        /// The player.
        player: PlayerId,
        /// The tick it rejoins at.
        k: u64,
        /// Its estimate.
        x: Vec<f64>,
    },
    /// Tick `k` is complete, `latency` after it went out (every tick, a
    /// row written for it or not).
    Completed {
        /// The tick.
        k: u64,
        /// From its going out to its completion.
        latency: Duration,
    },
    /// Write `row` (a tick `--report-every` leaves out has none), with its
    /// snapshot for watchers when they are watched, and always at tick 0
    /// (a watcher that comes later starts from it).
    Row {
        /// The row.
        row: Row,
        /// Its snapshot.
        snapshot: Option<Snapshot>,
    },
    /// For the log.
    Notice(CoordinatorNotice),
    /// The run is over: send the stop for tick `k` (complete when
    /// `ending` is [`Ending::Complete`]) and leave.
    Finish {
        /// The tick the stop names.
        k: u64,
        /// Why.
        ending: Ending,
    },
}

/// What the coordinator keeps of live inputs: the latest value published
/// for each, and who reads which.
#[derive(Debug, Clone, PartialEq)]
struct LiveValues {
    names: Vec<String>,
    /// NaN until a first value arrives (the default stands in).
    latest: Vec<f64>,
    /// Each player that reads inputs, and which (indices into `names`).
    readers: Vec<(PlayerId, Vec<usize>)>,
}

impl LiveValues {
    fn of(game: &dyn Game) -> Option<LiveValues> {
        if !game.inputs_live() {
            return None;
        }
        let names = game.input_names();
        let players = game.shape().players as u32;
        Some(LiveValues {
            latest: vec![f64::NAN; names.len()],
            names,
            readers: (0..players)
                .map(PlayerId)
                .map(|i| (i, game.inputs_of(i)))
                .filter(|(_, k)| !k.is_empty())
                .collect(),
        })
    }
}

/// The coordinator process's session.
#[derive(Debug)]
pub struct CoordinatorSession {
    referee: Coordinator,
    seating: Seating,
    pacing: Pacing,
    live: Option<LiveValues>,
    drops: Drops,
    /// Each player's drop counts, from its latest report.
    player_drops: Vec<Drops>,
    /// Ticks completed.
    rows: u64,
    missed: Vec<u64>,
    /// When the current tick went out (or is due, in real time).
    tick_sent: Duration,
    /// Take a snapshot of every row for watchers.
    snapshots: bool,
    over: bool,
    /// What does not change during the run, of its status.
    base: RunStatus,
    commands: VecDeque<CoordinatorCommand>,
}

impl CoordinatorSession {
    /// The session of `spec`'s run, begun at `now`: its referee with the
    /// run policy's loss policy and repeats, rows with the strategies when
    /// `strategies` (`--trace-strategies`).
    pub fn new(
        spec: &RunSpec,
        strategies: bool,
        now: Duration,
    ) -> Result<CoordinatorSession, CoordinatorError> {
        let s = spec.settings();
        let policy = s.policy;
        let game = spec.game();
        let shape = game.shape();
        Ok(CoordinatorSession {
            referee: spec
                .coordinator()?
                .with_loss_policy(policy.loss())
                .with_strategies(strategies)
                .with_repeats(Some(policy.repeat())),
            seating: Seating::of(spec, now),
            pacing: Pacing::new(s.h, policy.realtime),
            live: LiveValues::of(game.as_ref()),
            drops: Drops::default(),
            player_drops: vec![Drops::default(); s.players],
            rows: 0,
            missed: Vec::new(),
            tick_sent: now,
            snapshots: false,
            over: false,
            base: RunStatus {
                players: shape.players as u32,
                dim: shape.dim as u32,
                ticks: s.ticks,
                h: s.h,
                steps: spec.steps_per_tick(),
                realtime: policy.realtime,
                game: game.describe(),
                settings: RunFile::of(s).to_toml().unwrap_or_default(),
                ready: 0,
                started: false,
                rows: 0,
                missed_deadlines: 0,
                degraded_ticks: 0,
                coordinator_drops: 0,
                player_drops: Vec::new(),
                lost: Vec::new(),
                inputs: game.input_names(),
            },
            commands: VecDeque::new(),
        })
    }

    /// What every token of the run must carry.
    pub fn fingerprint(&self) -> &Fingerprint {
        self.seating.fingerprint()
    }

    /// The referee (its ticks, absences, degraded and repeated ticks).
    pub fn referee(&self) -> &Coordinator {
        &self.referee
    }

    /// The run's players.
    pub fn players(&self) -> usize {
        self.player_drops.len()
    }

    /// Whether ticks are paced in real time: [`CoordinatorCommand::Tick`]
    /// then names their instants.
    pub fn realtime(&self) -> bool {
        self.base.realtime
    }

    /// Whether the game has live inputs: their values are to be handed
    /// in ([`CoordinatorSession::handle_input`]).
    pub fn live_inputs(&self) -> bool {
        self.live.is_some()
    }

    /// When tick 0 went out, once it has.
    pub fn started_at(&self) -> Option<Duration> {
        self.pacing.started_at()
    }

    /// When the run last moved on.
    pub fn last_activity(&self) -> Duration {
        self.seating.last_activity()
    }

    /// Whether the run is over (finished, or stopped by the driver).
    pub fn is_over(&self) -> bool {
        self.over
    }

    /// The tick a stop message names: the one under way (0 before the
    /// start).
    pub fn stop_tick(&self) -> u64 {
        self.referee.current().map(|t| t.k).unwrap_or(0)
    }

    /// Messages the coordinator dropped, by reason.
    pub fn drops(&self) -> &Drops {
        &self.drops
    }

    /// Each player's drop counts, from its latest report.
    pub fn player_drops(&self) -> &[Drops] {
        &self.player_drops
    }

    /// Real time: ticks completed after their successor's instant, in
    /// order.
    pub fn missed_deadlines(&self) -> &[u64] {
        &self.missed
    }

    /// Ticks completed so far (tick 0 included).
    pub fn completed(&self) -> u64 {
        self.rows
    }

    /// Take a snapshot of every written row (someone watches), or only of
    /// tick 0's.
    pub fn set_snapshots(&mut self, on: bool) {
        self.snapshots = on;
    }

    /// How the run is going, for watchers.
    pub fn status(&self) -> RunStatus {
        RunStatus {
            ready: self.seating.ready().len() as u32,
            started: self.pacing.started_at().is_some(),
            rows: self.rows,
            missed_deadlines: self.missed.len() as u64,
            degraded_ticks: self.referee.degraded_ticks().len() as u64,
            coordinator_drops: self.drops.total(),
            player_drops: self.player_drops.iter().map(|p| p.total()).collect(),
            lost: self.referee.lost().map(|p| p.0).collect(),
            ..self.base.clone()
        }
    }

    /// The next thing to do, if any.
    pub fn poll_command(&mut self) -> Option<CoordinatorCommand> {
        self.commands.pop_front()
    }

    /// When [`CoordinatorSession::handle_timeout`] could next do
    /// something.
    pub fn poll_timeout(&self) -> Option<Duration> {
        if self.over {
            return None;
        }
        let referee = match self.pacing.started_at() {
            Some(_) => [self.referee.poll_timeout(), self.referee.repeat_at()],
            None => [None, None],
        };
        referee
            .into_iter()
            .flatten()
            .chain(self.seating.poll_timeout())
            .min()
    }

    /// The driver stops the run for a reason of its own (a publication
    /// failed, it was interrupted): nothing more is done or said.
    pub fn stop(&mut self) {
        self.over = true;
        self.seating.finish();
        self.commands.clear();
    }

    /// A message the driver could not take (undecodable, of another run or
    /// version, on an unexpected key, an unexpected payload).
    pub fn handle_dropped(&mut self, reason: DropReason) {
        if !self.over {
            self.drops.add(reason);
        }
    }

    /// Host `host`'s `token`, naming its `seats` (increasing), appeared
    /// (`present`, carrying `theirs`) or went, at `now`.
    pub fn handle_token(
        &mut self,
        now: Duration,
        token: PlayerToken,
        (host, seats): (PlayerId, &[PlayerId]),
        theirs: Option<Fingerprint>,
        present: bool,
    ) {
        if self.over {
            return;
        }
        match self
            .seating
            .handle_token(now, token, (host, seats), theirs, present)
        {
            None => {}
            Some(Seated::Start) => self.start(now),
            Some(Seated::Back(back)) => back.into_iter().for_each(|i| self.back(i)),
            Some(Seated::Lost(lost)) => {
                for i in lost {
                    if !self.over {
                        self.lost(now, i);
                    }
                }
            }
            Some(Seated::Refused { player, theirs }) => {
                self.finish(Ending::Refused { player, theirs })
            }
            Some(Seated::NotAPlayer) => self.drops.add(DropReason::UnexpectedKey),
        }
    }

    /// A message on host `host`'s report key whose envelope names
    /// `sender`. Each seat's report goes to the referee as it would alone.
    pub fn handle_report(
        &mut self,
        now: Duration,
        (host, sender): (PlayerId, u32),
        report: HostReport,
    ) {
        if self.over {
            return;
        }
        if sender != host.0 {
            return self.drops.add(DropReason::SpoofedSender);
        }
        let (single, items) = match report {
            HostReport::Single(item) => (true, vec![item]),
            HostReport::Several(items) => (false, items),
            HostReport::NotAReport => return self.drops.add(DropReason::UnexpectedPayload),
        };
        // The single form speaks for the host's own player: one of the run
        // held by another host's token is not its to report.
        if single && host.index() < self.players() && !self.seating.holds(host, host) {
            return self.drops.add(DropReason::SpoofedSender);
        }
        for item in items {
            if self.over {
                return;
            }
            // A host speaks for the seats its tokens name, and for no
            // other player.
            if !single && !self.seating.holds(host, item.player()) {
                self.drops.add(DropReason::SpoofedSender);
                continue;
            }
            match item {
                Reported::UnreadableCounts { .. } => self.drops.add(DropReason::BadDropCounts),
                Reported::Seat(SeatReport::Estimate {
                    player,
                    k,
                    x,
                    dropped,
                }) => self.estimate(now, player, k, &x, dropped),
                Reported::Seat(SeatReport::Diverged { player, k, s }) => {
                    match self.referee.handle_diverged(player, k, s) {
                        Ok(e) => self.finish(Ending::Failed(e)),
                        Err(r) => self.drops.add(r.reason()),
                    }
                }
            }
        }
    }

    /// A live input's value, as published (`None`: it did not read as a
    /// finite number): the latest one is what the next tick uses.
    pub fn handle_input(&mut self, name: &str, value: Option<f64>) {
        if self.over {
            return;
        }
        let Some(live) = &mut self.live else {
            return self.drops.add(DropReason::UnexpectedKey);
        };
        let Some(k) = live.names.iter().position(|m| m == name) else {
            return self.drops.add(DropReason::UnexpectedKey);
        };
        match value {
            Some(v) => live.latest[k] = v,
            None => self.drops.add(DropReason::InputNotANumber),
        }
    }

    /// The clock reads `now`: a tick's report deadline, a repeat, the
    /// start-up and tick timeouts.
    pub fn handle_timeout(&mut self, now: Duration) {
        if self.over {
            return;
        }
        if self.pacing.started_at().is_some() {
            if let Some(row) = self.referee.handle_timeout(now) {
                self.notice(CoordinatorNotice::Degraded { k: row.k });
                self.seating.handle_activity(now);
                self.complete(now, row);
            }
            if self.over {
                return;
            }
            if let Some(r) = self.referee.poll_repeat(now) {
                let waiting = self.referee.waiting_for().map(|p| p.0).collect();
                self.notice(CoordinatorNotice::Repeat {
                    k: r.tick.k,
                    waiting,
                    to: r.to.len(),
                });
                let readers = self.inputs_for(r.tick);
                let (inputs, plain) = r.to.iter().fold((Vec::new(), Vec::new()), |mut acc, i| {
                    match readers.iter().find(|(j, _)| j == i) {
                        Some(copy) => acc.0.push(copy.clone()),
                        None => acc.1.push(*i),
                    }
                    acc
                });
                self.commands.push_back(CoordinatorCommand::Repeat {
                    tick: r.tick,
                    inputs,
                    plain,
                });
            }
        }
        match self.seating.handle_timeout(now) {
            None => {}
            Some(Waited::Startup { after, missing }) => {
                self.finish(Ending::Startup { after, missing })
            }
            Some(Waited::Tick { after }) => {
                let k = self.stop_tick();
                let waiting = self.referee.waiting_for().map(|p| p.0).collect();
                self.finish(Ending::Tick { k, after, waiting })
            }
        }
    }

    /// Every player is ready: tick 0.
    fn start(&mut self, now: Duration) {
        self.notice(CoordinatorNotice::AllReady);
        self.sample_inputs();
        match self.referee.start(now) {
            Ok(t) => {
                self.pacing.start(now);
                self.seating.handle_activity(now);
                let (at, sent) = self.pacing.due(0, now);
                self.send_tick(t, at, sent);
            }
            Err(e) => self.finish(Ending::Failed(e)),
        }
    }

    /// Player `i` is lost: the referee's loss policy says what it does.
    fn lost(&mut self, now: Duration, i: PlayerId) {
        let k = self.stop_tick();
        match self.referee.handle_player_lost(i) {
            Err(e) => self.finish(Ending::Failed(e)),
            Ok(row) => {
                self.notice(CoordinatorNotice::Lost { player: i, k });
                if let Some(row) = row {
                    self.complete(now, row);
                }
            }
        }
    }

    /// Player `i` is back: the referee says where it rejoins, if it does.
    fn back(&mut self, i: PlayerId) {
        if let Some(r) = self.referee.handle_player_back(i) {
            let (k, x) = (r.k, r.x.to_vec());
            self.commands
                .push_back(CoordinatorCommand::Rejoin { player: i, k, x });
        }
    }

    /// Player `i`'s report of tick `k`.
    fn estimate(&mut self, now: Duration, i: PlayerId, k: u64, x: &[f64], dropped: Drops) {
        let row = match self.referee.handle_report(i, k, x) {
            Err(r) => return self.drops.add(r.reason()),
            Ok(row) => row,
        };
        // The referee refuses unknown senders, so `i` is a player.
        if let Some(d) = self.player_drops.get_mut(i.index()) {
            *d = dropped;
        }
        self.seating.handle_activity(now);
        if let Some(row) = row {
            self.complete(now, row);
        }
    }

    /// Every report of a tick is in (or forced): record it, send the next.
    fn complete(&mut self, now: Duration, row: Row) {
        self.seating.handle_activity(now);
        self.rows += 1;
        let k = row.k;
        let latency = now.saturating_sub(self.tick_sent);
        self.commands
            .push_back(CoordinatorCommand::Completed { k, latency });
        if self.pacing.missed(k, now) {
            self.missed.push(k);
        }
        // A tick `--report-every` leaves out has no row.
        if row.written {
            let snapshot = (self.snapshots || k == 0).then(|| self.referee.snapshot(&row));
            self.commands
                .push_back(CoordinatorCommand::Row { row, snapshot });
        }
        // The report deadline counts from when the tick goes out.
        let (at, sent) = self.pacing.due(k + 1, now);
        if k < self.referee.ticks() {
            self.sample_inputs();
        }
        match self.referee.next_tick(sent) {
            Err(e) => self.finish(Ending::Failed(e)),
            Ok(None) => self.finish(Ending::Complete),
            Ok(Some(t)) => self.send_tick(t, at, sent),
        }
    }

    /// Live inputs: the next tick uses the latest values.
    fn sample_inputs(&mut self) {
        if let Some(live) = &self.live {
            self.referee.set_next_inputs(&live.latest);
        }
    }

    /// Live inputs: each reader's values at tick `t`.
    fn inputs_for(&self, t: Tick) -> Vec<(PlayerId, Vec<f64>)> {
        let Some(live) = &self.live else {
            return Vec::new();
        };
        let values = self.referee.inputs_at(t.t);
        live.readers
            .iter()
            .map(|(i, which)| (*i, which.iter().map(|&k| values[k]).collect()))
            .collect()
    }

    fn send_tick(&mut self, tick: Tick, at: Option<Duration>, sent: Duration) {
        self.tick_sent = sent;
        let inputs = self.inputs_for(tick);
        self.commands
            .push_back(CoordinatorCommand::Tick { tick, at, inputs });
    }

    fn notice(&mut self, n: CoordinatorNotice) {
        self.commands.push_back(CoordinatorCommand::Notice(n));
    }

    fn finish(&mut self, ending: Ending) {
        self.over = true;
        self.seating.finish();
        let k = self.stop_tick();
        self.commands
            .push_back(CoordinatorCommand::Finish { k, ending });
    }
}

#[cfg(test)]
mod tests;
