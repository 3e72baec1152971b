//! The coordinator as a process: drives one
//! `nashtrack_core::session::CoordinatorSession` over Zenoh.
//!
//! Every decision is the session's (the start, seating, pacing, repeats,
//! live inputs, losses and returns, timeouts, rows, the end); this driver
//! turns keys, tokens and samples into its events, decodes and encodes the
//! wire, and publishes what it says.
//!
//! As for the players, reports are handled inside Zenoh's callback and the
//! next tick is published from there in lockstep mode. In real-time mode a
//! dedicated ticker thread sleeps until each tick's instant (tokio's timer
//! has a 1 ms granularity, too coarse for h = 1 ms) and publishes it. Rows
//! go to the supervisor task, which owns the observer (trace, progress).

use nashtrack_core::drops::DropReason;
use nashtrack_core::session::{
    CoordinatorCommand, CoordinatorNotice, CoordinatorSession, Ending, HostReport, PlayerToken,
    Reported, SeatReport,
};
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nashtrack_core::observe::Snapshot;
pub use nashtrack_core::{Absence, LossPolicy};
use nashtrack_core::{PlayerId, Row, RunSpec, Tick};
use tokio::sync::mpsc;
use tracing::{debug, info, warn};
use zenoh::pubsub::Publisher;
use zenoh::sample::{Sample, SampleKind};

use crate::counters::{wire_reason, Drops, Latencies};
use crate::keys::{Key, Keys};
use crate::wire::{self, Envelope, Payload, COORDINATOR, VERSION};
use crate::{zerr, NetError};

mod publish;
mod watch;
use publish::{publish_burst, publish_tick, publish_to, spawn_ticker, Due};
use watch::Watch;

/// What the coordinator process needs besides the settings: the run's
/// identity and what its rows carry. Its waits, pacing and loss policy are
/// the settings' run policy (`nashtrack_core::policy::RunPolicy`), which
/// every process of the run shares.
#[derive(Clone, Debug)]
pub struct CoordinatorOptions {
    /// The run id (every key is under it).
    pub run: u64,
    /// Rows carry `x*(t_k)` and the players' own strategies
    /// (`--trace-strategies`).
    pub trace_strategies: bool,
}

/// What happened in a networked run, complete or not.
#[derive(Debug, Default)]
pub struct CoordinatorOutcome {
    /// Ticks completed (tick 0 included): with `--report-every M` more
    /// than the rows written.
    pub rows: u64,
    /// Messages the coordinator dropped, by reason.
    pub drops: Drops,
    /// Messages each player reported dropping, by reason (from its latest
    /// report).
    pub player_drops: Vec<Drops>,
    /// Real-time mode: ticks whose reports were not all in by their
    /// deadline, in order.
    pub missed_deadlines: Vec<u64>,
    /// From publishing each tick to its last report.
    pub latency: Latencies,
    /// From the session's start to tick 0.
    pub startup: Duration,
    /// From tick 0 to the end.
    pub elapsed: Duration,
    /// Why the run ended early, if it did.
    pub failure: Option<NetError>,
    /// Ticks completed with some reports missing (`LossPolicy::Continue`).
    pub degraded_ticks: Vec<u64>,
    /// Players lost and (perhaps) rejoined.
    pub absences: Vec<Absence>,
    /// Ticks sent again because their reports were overdue (the copies
    /// that answered them are counted in `drops` as `repeat`).
    pub repeated_ticks: u64,
}

/// What the data path tells the supervisor.
enum Control {
    Done,
    Failed(NetError),
}

struct Driver {
    keys: Keys,
    run: u64,
    len: usize,
    /// The run's session: every decision is its.
    session: CoordinatorSession,
    /// What the driver measures itself (latencies, the start-up).
    out: CoordinatorOutcome,
    /// When a tick last completed, and when the supervisor last ran: what
    /// the stall watchdog reports ([`watchdog`]).
    last_row: Instant,
    supervised_at: Instant,
    /// Rows not yet given to the observer.
    rows: Vec<Row>,
    /// Snapshots of those rows not yet published for watchers.
    snapshots: Vec<Snapshot>,
    /// A watcher is subscribed: take snapshots (none are taken otherwise).
    watched: bool,
    /// Tick 0's snapshot, kept for a watcher that arrives later (the
    /// initial error is where every curve starts).
    first: Option<Snapshot>,
    tick_pub: Publisher<'static>,
    /// Real time: ticks and their instants, for the ticker thread.
    ticker: Option<std::sync::mpsc::Sender<Due>>,
    control: mpsc::UnboundedSender<Control>,
    /// The epoch of the clock the session is given.
    epoch: Instant,
    session_z: zenoh::Session,
}

fn tick_envelope(run: u64, t: Tick) -> Envelope {
    Envelope {
        version: VERSION,
        run,
        sender: COORDINATOR,
        k: t.k,
        s: 0,
        payload: Payload::Tick { t: t.t },
    }
}

/// One seat's report as the session takes it.
fn reported(item: wire::SeatReport) -> Reported {
    match item {
        wire::SeatReport::Estimate {
            player,
            k,
            x,
            dropped,
        } => estimate(PlayerId(player), k, x, &dropped),
        wire::SeatReport::Diverged { player, k, s } => Reported::Seat(SeatReport::Diverged {
            player: PlayerId(player),
            k,
            s,
        }),
    }
}

fn estimate(player: PlayerId, k: u64, x: Vec<f64>, dropped: &[(u16, u64)]) -> Reported {
    match Drops::from_wire(dropped) {
        Some(dropped) => Reported::Seat(SeatReport::Estimate {
            player,
            k,
            x,
            dropped,
        }),
        None => Reported::UnreadableCounts { player },
    }
}

/// A live input's value: UTF-8 decimal text, finite.
fn input_value(bytes: &[u8]) -> Option<f64> {
    std::str::from_utf8(bytes)
        .ok()
        .filter(|s| s.len() <= 64)
        .and_then(|s| s.trim().parse::<f64>().ok())
        .filter(|v| v.is_finite())
}

impl Driver {
    fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    fn on_sample(&mut self, sample: &Sample) {
        if self.session.is_over() {
            return;
        }
        let key = sample.key_expr().as_str();
        match (self.keys.classify(key), sample.kind()) {
            (Some(k @ (Key::ReadyHost(h) | Key::AliveHost(h))), kind) => {
                self.on_token(k, h, key, kind == SampleKind::Put)
            }
            (Some(Key::OldPlayer(i)), SampleKind::Put) => self.fail(NetError::OldProtocol {
                who: "the coordinator".into(),
                other: PlayerId(i).to_string(),
                token: key.to_string(),
                version: VERSION,
            }),
            (Some(Key::Report(h)), SampleKind::Put) => self.on_report(h, sample),
            (Some(Key::Input), SampleKind::Put) => {
                let value = input_value(&sample.payload().to_bytes());
                match self.keys.input_name(key) {
                    Some(name) => self.session.handle_input(name, value),
                    None => self.session.handle_dropped(DropReason::UnexpectedKey),
                }
            }
            _ => self.session.handle_dropped(DropReason::UnexpectedKey),
        }
        self.drain();
    }

    /// Host `h`'s token `k` on `key` appeared (`present`) or went.
    fn on_token(&mut self, k: Key, h: u32, key: &str, present: bool) {
        let Some(seats) = self.keys.seats_of(key, self.session.players()) else {
            return self.session.handle_dropped(DropReason::UnexpectedKey);
        };
        let seats: Vec<PlayerId> = seats.into_iter().map(PlayerId).collect();
        let token = match k {
            Key::ReadyHost(_) => PlayerToken::Ready,
            _ => PlayerToken::Alive,
        };
        let theirs = self.keys.fingerprint_of(key);
        let now = self.now();
        let host = (PlayerId(h), &seats[..]);
        self.session.handle_token(now, token, host, theirs, present);
    }

    /// A message on `report/<h>`: one seat's report in the single form, or
    /// several (`Reports`).
    fn on_report(&mut self, h: u32, sample: &Sample) {
        let bytes = sample.payload().to_bytes();
        let env = match wire::decode_report(&bytes, self.run, self.len) {
            Ok(e) => e,
            Err(e) => {
                debug!("dropped report: {e}");
                return self.session.handle_dropped(wire_reason(&e));
            }
        };
        let me = PlayerId(h);
        let report = match env.payload {
            Payload::Diverged => HostReport::Single(Reported::Seat(SeatReport::Diverged {
                player: me,
                k: env.k,
                s: env.s,
            })),
            Payload::Report { x, dropped } => HostReport::Single(estimate(me, env.k, x, &dropped)),
            Payload::Reports { items } => {
                HostReport::Several(items.into_iter().map(reported).collect())
            }
            _ => HostReport::NotAReport,
        };
        let now = self.now();
        self.session.handle_report(now, (me, env.sender), report);
    }

    /// The supervisor's clock tick: the session decides what has timed
    /// out.
    fn on_timer(&mut self) {
        let now = self.now();
        self.session.handle_timeout(now);
        self.drain();
    }

    /// Does what the session says.
    fn drain(&mut self) {
        while let Some(c) = self.session.poll_command() {
            match c {
                CoordinatorCommand::Tick { tick, at, inputs } => {
                    let copies = self.copies(tick, inputs);
                    self.send_tick(tick, at, copies)
                }
                CoordinatorCommand::Repeat {
                    tick,
                    inputs,
                    plain,
                } => self.publish_repeat(tick, inputs, plain),
                CoordinatorCommand::Rejoin { player, k, x } => self.publish_rejoin(player, k, x),
                CoordinatorCommand::Completed { latency, .. } => {
                    self.out.latency.add(latency);
                    self.last_row = Instant::now();
                }
                CoordinatorCommand::Row { row, snapshot } => {
                    // Rows wait for the supervisor's next poll: waking it
                    // once per tick would cost a thread hand-off on the
                    // critical path. So do their snapshots.
                    if let Some(snapshot) = snapshot {
                        if row.k == 0 {
                            self.first = Some(snapshot.clone());
                        }
                        if self.watched {
                            self.snapshots.push(snapshot);
                        }
                    }
                    self.rows.push(row);
                }
                CoordinatorCommand::Notice(n) => self.notice(n),
                CoordinatorCommand::Finish { ending, .. } => {
                    let c = match ending {
                        Ending::Complete => Control::Done,
                        e => Control::Failed(self.error(e)),
                    };
                    let _ = self.control.send(c);
                }
            }
        }
    }

    fn notice(&mut self, n: CoordinatorNotice) {
        match n {
            CoordinatorNotice::AllReady => {
                self.out.startup = self.epoch.elapsed();
                let players = self.session.players();
                info!("all {players} players ready after {:?}", self.out.startup);
            }
            CoordinatorNotice::Lost { player, k } => {
                warn!("{player} lost during tick {k}; going on without it")
            }
            CoordinatorNotice::Degraded { k } => {
                debug!("tick {k} degraded: completed without every report")
            }
            CoordinatorNotice::Repeat { k, waiting, to } => info!(
                "tick {k}: no report yet from players {waiting:?}; sending the tick again to {to} player(s)"
            ),
        }
    }

    /// The error an ending is.
    fn error(&self, ending: Ending) -> NetError {
        match ending {
            Ending::Complete => NetError::Interrupted("the coordinator".into()),
            Ending::Refused { player, theirs } => NetError::mismatch(
                "the coordinator".into(),
                player.to_string(),
                self.session.fingerprint(),
                theirs,
            ),
            Ending::Startup { after, missing } => NetError::StartupTimeout {
                who: "the coordinator".into(),
                after,
                missing: format!("players not ready: {missing:?}"),
            },
            Ending::Tick { k, after, waiting } => NetError::TickTimeout { k, after, waiting },
            Ending::Failed(e) => e.into(),
        }
    }

    fn publish_rejoin(&mut self, i: PlayerId, k: u64, x: Vec<f64>) {
        let env = Envelope {
            version: VERSION,
            run: self.run,
            sender: COORDINATOR,
            k,
            s: 0,
            payload: Payload::Rejoin { x },
        };
        // Not express: a host's restart brings back all its seats in one
        // callback, a rejoin each, and express puts take a batch each, so
        // a few thousand would fill the link's queue and block this
        // callback (the state locked, every link of the process stalled,
        // docs/reliability.md); batched, they share batches.
        let put = publish_to(
            &self.session_z,
            self.keys.rejoin(i.0),
            wire::encode(&env),
            false,
        );
        match zerr(put) {
            Err(e) => self.fail(NetError::Publish {
                who: format!("the rejoin of player {}", i.0),
                why: e.to_string(),
            }),
            Ok(()) => info!("player {} is back; it rejoins at tick {k}", i.0),
        }
    }

    /// Tick `t` for each reader of live inputs, with its values (key and
    /// bytes).
    fn copies(&self, t: Tick, inputs: Vec<(PlayerId, Vec<f64>)>) -> Vec<(String, Vec<u8>)> {
        inputs
            .into_iter()
            .map(|(i, inputs)| {
                let env = Envelope {
                    payload: Payload::TickInputs { t: t.t, inputs },
                    ..tick_envelope(self.run, t)
                };
                (self.keys.tick_for(i.0), wire::encode(&env))
            })
            .collect()
    }

    /// A repeat goes to the players the session asks: each reader of live
    /// inputs among them its own copy on `tick/<i>`, the others one
    /// message on the common tick key naming them (`TickTo`), last and
    /// express, so it flushes the copies' batches ([`publish_burst`]).
    fn publish_repeat(
        &mut self,
        tick: Tick,
        inputs: Vec<(PlayerId, Vec<f64>)>,
        plain: Vec<PlayerId>,
    ) {
        let copies = self.copies(tick, inputs);
        let mut put = zerr(publish_burst(&self.session_z, copies, plain.is_empty()));
        if put.is_ok() && !plain.is_empty() {
            let env = Envelope {
                payload: Payload::TickTo {
                    t: tick.t,
                    players: plain.into_iter().map(|i| i.0).collect(),
                },
                ..tick_envelope(self.run, tick)
            };
            put = zerr(publish_to(
                &self.session_z,
                self.keys.tick(),
                wire::encode(&env),
                true,
            ));
        }
        if let Err(e) = put {
            self.fail(NetError::Publish {
                who: format!("the repeat of tick {}", tick.k),
                why: e.to_string(),
            });
        }
    }

    /// Publishes tick `t` now, or hands it to the ticker for its instant
    /// `at` (real time), with its `copies` for readers of live inputs
    /// ([`publish_tick`]).
    fn send_tick(&mut self, t: Tick, at: Option<Duration>, copies: Vec<(String, Vec<u8>)>) {
        if let (Some(ticker), Some(at)) = (&self.ticker, at) {
            let _ = ticker.send((t, self.epoch + at, copies));
            return;
        }
        let put = publish_tick(&self.tick_pub, &self.session_z, self.run, t, copies);
        if let Err(e) = zerr(put) {
            self.fail(NetError::Publish {
                who: format!("tick {}", t.k),
                why: e.to_string(),
            });
        }
    }

    /// A failure of the driver's own (a publication, an old protocol):
    /// the session is stopped and the supervisor told.
    fn fail(&mut self, why: NetError) {
        self.session.stop();
        let _ = self.control.send(Control::Failed(why));
    }
}

/// Runs the referee of `spec` on `session`: waits until every player is
/// ready, then ticks until the last tick or a failure. `observer` gets
/// every row. Returns the outcome; `failure` says why a run stopped early.
pub async fn run_coordinator(
    session: &zenoh::Session,
    spec: &RunSpec,
    opts: &CoordinatorOptions,
    observer: &mut dyn FnMut(&Row),
    shutdown: impl Future<Output = ()>,
) -> crate::NetResult<CoordinatorOutcome> {
    let coordinator = CoordinatorSession::new(spec, opts.trace_strategies, Duration::ZERO)?;
    let keys = Keys::new(opts.run);
    let declare = |key: String| crate::publisher(session, key);
    let tick_pub = zerr(declare(keys.tick()).await)?;
    let control_pub = zerr(declare(keys.control()).await)?;
    let (ticker_tx, ticker_thread) = match coordinator.realtime() {
        true => {
            let (tx, thread) = spawn_ticker(session, &keys, opts.run).await?;
            (Some(tx), Some(thread))
        }
        false => (None, None),
    };
    let (control_tx, control) = mpsc::unbounded_channel();
    let watch = Watch::declare(session, &keys, opts).await?;
    let live_inputs = coordinator.live_inputs();
    let fingerprint = coordinator.fingerprint().clone();
    let driver = Arc::new(Mutex::new(Driver {
        keys: keys.clone(),
        run: opts.run,
        len: spec.state_len().max(spec.iterate_len()),
        session: coordinator,
        out: CoordinatorOutcome::default(),
        last_row: Instant::now(),
        supervised_at: Instant::now(),
        epoch: Instant::now(),
        session_z: session.clone(),
        rows: Vec::with_capacity(1024),
        snapshots: Vec::new(),
        watched: false,
        first: None,
        tick_pub,
        ticker: ticker_tx,
        control: control_tx,
    }));
    let callback = || {
        let d = driver.clone();
        move |s: Sample| {
            if let Ok(mut d) = d.lock() {
                d.on_sample(&s);
            }
        }
    };
    let reports = zerr(
        session
            .declare_subscriber(keys.all_reports())
            .callback(callback())
            .await,
    )?;
    // Live inputs: anyone may publish them (docs/inputs.md).
    let inputs_sub = match live_inputs {
        true => Some(zerr(
            session
                .declare_subscriber(keys.all_inputs())
                .callback(callback())
                .await,
        )?),
        false => None,
    };
    let live = session.liveliness();
    // Hosts' tokens, and those of a player process of an older version,
    // which announces itself there: it is refused by name rather than
    // left to time out.
    let mut token_subs = Vec::new();
    for key in [
        keys.all_alive_hosts(),
        keys.all_ready_hosts(),
        keys.old_alive_players(),
    ] {
        token_subs.push(zerr(
            live.declare_subscriber(key)
                .history(true)
                .callback(callback())
                .await,
        )?);
    }
    let _token = zerr(
        live.declare_token(keys.alive_coordinator(&fingerprint.key()))
            .await,
    )?;

    let _watchdog = Watchdog(Some(watchdog(driver.clone())));
    let failure = supervise(&driver, control, observer, &watch, shutdown).await?;
    let poisoned = || NetError::Poisoned("the coordinator".into());
    // Stop the callbacks, then drain the rows they queued.
    drop(reports);
    drop(inputs_sub);
    drop(token_subs);
    let (k, out, ok, why) = {
        let mut d = driver.lock().map_err(|_| poisoned())?;
        for row in d.rows.drain(..) {
            observer(&row);
        }
        d.session.stop();
        d.ticker = None;
        let (ok, why) = match &failure {
            None => (true, "run complete".to_string()),
            Some(r) => {
                // The driver returns it, and the binary prints it.
                info!("run failed: {r}");
                (false, r.to_string())
            }
        };
        watch.publish(&mut d);
        let mut out = std::mem::take(&mut d.out);
        let c = &d.session;
        let k = c.stop_tick();
        out.rows = c.completed();
        out.drops = c.drops().clone();
        out.player_drops = c.player_drops().to_vec();
        out.missed_deadlines = c.missed_deadlines().to_vec();
        out.elapsed = match c.started_at() {
            Some(t0) => d.epoch.elapsed().saturating_sub(t0),
            None => Duration::ZERO,
        };
        let referee = c.referee();
        out.degraded_ticks = referee.degraded_ticks().to_vec();
        out.absences = referee.absences().to_vec();
        out.repeated_ticks = referee.repeated_ticks();
        out.failure = failure;
        (k, out, ok, why)
    };
    let stop = Envelope {
        version: VERSION,
        run: opts.run,
        sender: COORDINATOR,
        k,
        s: 0,
        payload: Payload::Stop { ok, reason: why },
    };
    zerr(control_pub.put(wire::encode(&stop)).await)?;
    hosts_leave(session, &keys, HOSTS_LEAVE).await;
    if let Some(t) = ticker_thread {
        let _ = t.join();
    }
    Ok(out)
}

/// How long the coordinator waits, after its stop, for the hosts to leave.
const HOSTS_LEAVE: Duration = Duration::from_secs(3);

/// Returns once no host's token is left, or after `limit`: the
/// coordinator's own token must outlive its stop. Zenoh sends
/// declarations (a token's undeclaration among them) at its Control
/// priority, ahead of data still queued on a link, so a token dropped
/// right after the stop could overtake it: the players then saw the
/// coordinator disappear and never read why the run ended (every player
/// of a failed `launch` said "the coordinator disappeared"). Hosts leave
/// on the stop, so this lasts about as long as the stop takes to arrive.
/// A liveliness query is answered from what the session already knows
/// (no remote round trip in peer mode).
async fn hosts_leave(session: &zenoh::Session, keys: &Keys, limit: Duration) {
    let until = tokio::time::Instant::now() + limit;
    while tokio::time::Instant::now() < until {
        let Ok(replies) = session
            .liveliness()
            .get(keys.all_alive_hosts())
            .timeout(Duration::from_millis(500))
            .await
        else {
            return;
        };
        let mut alive = 0usize;
        while let Ok(reply) = replies.recv_async().await {
            alive += usize::from(reply.result().is_ok());
        }
        if alive == 0 {
            return;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    debug!("hosts still present {limit:?} after the stop");
}

/// The [`watchdog`] thread, stopped and joined when dropped.
struct Watchdog(Option<(std::thread::JoinHandle<()>, std::sync::mpsc::Sender<()>)>);

impl Drop for Watchdog {
    fn drop(&mut self) {
        if let Some((thread, stop)) = self.0.take() {
            drop(stop);
            let _ = thread.join();
        }
    }
}

/// How long without a completed tick before the watchdog reports.
const QUIET: Duration = Duration::from_secs(10);

/// A thread of its own, apart from Zenoh's and tokio's, that says what
/// the coordinator is waiting for whenever no tick has completed for
/// [`QUIET`] (and every [`QUIET`] after): the current tick, the players
/// it waits for, the lost ones, and when the supervisor last ran. So a
/// stalled run's log tells a stuck supervisor, a held lock and a lost
/// message apart. It decides nothing. It ends when the sender it returns
/// is dropped ([`Watchdog`] does that, and waits for it).
fn watchdog(
    driver: Arc<Mutex<Driver>>,
) -> (std::thread::JoinHandle<()>, std::sync::mpsc::Sender<()>) {
    let (stop, stopped) = std::sync::mpsc::channel::<()>();
    let dog = std::thread::spawn(move || {
        let (mut said, mut locked) = (Instant::now(), 0u32);
        while let Err(std::sync::mpsc::RecvTimeoutError::Timeout) =
            stopped.recv_timeout(Duration::from_secs(1))
        {
            if said.elapsed() < QUIET {
                continue;
            }
            let state = driver.try_lock();
            locked = match &state {
                Err(std::sync::TryLockError::WouldBlock) => locked + 1,
                _ => 0,
            };
            let report = match state {
                Ok(d) if d.session.started_at().is_none() || d.last_row.elapsed() < QUIET => {
                    continue
                }
                Ok(d) => {
                    let referee = d.session.referee();
                    let waiting: Vec<u32> = referee.waiting_for().map(|p| p.0).collect();
                    let lost: Vec<u32> = referee.lost().map(|p| p.0).collect();
                    format!(
                        "no tick completed for {:.0?}: tick {:?}, waiting for players {waiting:?}, lost {lost:?}, stopped {}, {} tick(s) repeated so far; the supervisor last ran {:.0?} ago, the last report came {:.0?} ago",
                        d.last_row.elapsed(),
                        referee.current().map(|t| t.k),
                        d.session.is_over(),
                        referee.repeated_ticks(),
                        d.supervised_at.elapsed(),
                        d.epoch.elapsed().saturating_sub(d.session.last_activity()),
                    )
                }
                // Held a moment by a callback: only a lock held for
                // seconds is news.
                Err(std::sync::TryLockError::WouldBlock) if locked < 5 => continue,
                Err(std::sync::TryLockError::WouldBlock) => {
                    format!("the coordinator's state has been locked for {locked} s (a callback or the supervisor holds it)")
                }
                Err(std::sync::TryLockError::Poisoned(_)) => return,
            };
            warn!("watchdog: {report}");
            said = Instant::now();
        }
    });
    (dog, stop)
}

/// The coordinator's supervisor: hands rows to the observer, gives the
/// session the clock, and ends on the run's end, a failure or `shutdown`.
/// Returns why the run stopped early, if it did.
async fn supervise(
    driver: &Arc<Mutex<Driver>>,
    mut control: mpsc::UnboundedReceiver<Control>,
    observer: &mut dyn FnMut(&Row),
    watch: &Watch,
    shutdown: impl Future<Output = ()>,
) -> Result<Option<NetError>, NetError> {
    let mut check = tokio::time::interval(Duration::from_millis(20));
    tokio::pin!(shutdown);
    let poisoned = || NetError::Poisoned("the coordinator".into());
    let failure: Option<NetError> = loop {
        tokio::select! {
            c = control.recv() => match c {
                Some(Control::Done) => break None,
                Some(Control::Failed(why)) => break Some(why),
                None => break Some(NetError::Interrupted("the coordinator's control channel".into())),
            },
            _ = check.tick() => {
                let rows = {
                    let mut d = driver.lock().map_err(|_| poisoned())?;
                    std::mem::replace(&mut d.rows, Vec::with_capacity(1024))
                };
                for row in &rows {
                    observer(row);
                }
                let mut d = driver.lock().map_err(|_| poisoned())?;
                d.supervised_at = Instant::now();
                watch.publish(&mut d);
                d.on_timer();
            }
            _ = &mut shutdown => break Some(NetError::Interrupted("the coordinator".into())),
        }
    };
    Ok(failure)
}
