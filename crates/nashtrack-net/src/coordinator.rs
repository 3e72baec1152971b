//! The coordinator as a process: drives `nashtrack_core::Coordinator`
//! over Zenoh, broadcasting ticks and collecting reports.
//!
//! As for the players, reports are handled inside Zenoh's callback and the
//! next tick is published from there in lockstep mode. In real-time mode a
//! dedicated ticker thread sleeps until each tick's instant (tokio's timer
//! has a 1 ms granularity, too coarse for h = 1 ms) and publishes it. Rows
//! go to the supervisor task, which owns the observer (trace, progress).

use nashtrack_core::drops::DropReason;
use nashtrack_core::fingerprint::Fingerprint;
use nashtrack_core::session::{Pacing, PlayerToken, Seated, Seating, Waited};
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nashtrack_core::observe::{RunStatus, Snapshot};
pub use nashtrack_core::{Absence, LossPolicy};
use nashtrack_core::{Coordinator, PlayerId, Row, RunFile, RunSpec, Tick};
use tokio::sync::mpsc;
use tracing::{debug, info, warn};
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};
use zenoh::Wait;

use crate::counters::{wire_reason, Drops, Latencies};
use crate::keys::{Key, Keys};
use crate::wire::{self, Envelope, Payload, COORDINATOR, VERSION};
use crate::{zerr, NetError};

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
    /// Every player is ready: publish tick 0.
    AllReady,
    Done,
    Failed(NetError),
}

struct Driver {
    keys: Keys,
    /// What every player's ready token must carry.
    fingerprint: Fingerprint,
    run: u64,
    len: usize,
    referee: Coordinator,
    /// Who is ready, the start, losses and returns, the waits.
    seating: Seating,
    /// When ticks go out (from tick 0 on: `started_at`), and which
    /// deadlines are missed.
    pacing: Pacing,
    stopped: bool,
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
    /// When the current tick went out (or is due, in real time).
    tick_sent: Instant,
    tick_pub: Publisher<'static>,
    /// Real time: ticks and their instants, for the ticker thread.
    ticker: Option<std::sync::mpsc::Sender<Due>>,
    control: mpsc::UnboundedSender<Control>,
    /// The epoch of the clock the core is given.
    epoch: Instant,
    session: zenoh::Session,
    /// A game with live inputs (docs/inputs.md).
    live: Option<LiveInputs>,
}

/// What the coordinator keeps of live inputs: the latest value published
/// for each, and who reads which.
struct LiveInputs {
    names: Vec<String>,
    /// NaN until a first value arrives (the default stands in).
    latest: Vec<f64>,
    /// Each player that reads inputs, and which (indices into `names`).
    readers: Vec<(u32, Vec<usize>)>,
}

impl LiveInputs {
    fn of(game: &dyn nashtrack_core::Game) -> Option<LiveInputs> {
        if !game.inputs_live() {
            return None;
        }
        let names = game.input_names();
        let players = game.shape().players as u32;
        Some(LiveInputs {
            latest: vec![f64::NAN; names.len()],
            names,
            readers: (0..players)
                .map(|i| (i, game.inputs_of(PlayerId(i))))
                .filter(|(_, k)| !k.is_empty())
                .collect(),
        })
    }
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

impl Driver {
    fn on_sample(&mut self, sample: &Sample) {
        if self.stopped {
            return;
        }
        match (
            self.keys.classify(sample.key_expr().as_str()),
            sample.kind(),
        ) {
            (Some(k @ (Key::ReadyHost(h) | Key::AliveHost(h))), kind) => {
                self.on_token(k, h, sample, kind == SampleKind::Put)
            }
            (Some(Key::OldPlayer(i)), SampleKind::Put) => self.fail(NetError::OldProtocol {
                who: "the coordinator".into(),
                other: PlayerId(i).to_string(),
                token: sample.key_expr().to_string(),
                version: VERSION,
            }),
            (Some(Key::Report(i)), SampleKind::Put) => self.on_report(i, sample),
            (Some(Key::Input), SampleKind::Put) => self.on_input(sample),
            _ => self.out.drops.add(DropReason::UnexpectedKey),
        }
    }

    /// Host `h`'s token `k` appeared (`present`) or went: the core's
    /// seating says what it means for the players it names.
    fn on_token(&mut self, k: Key, h: u32, sample: &Sample, present: bool) {
        let key = sample.key_expr().as_str();
        let players = self.out.player_drops.len();
        let Some(seats) = self.keys.seats_of(key, players) else {
            return self.out.drops.add(DropReason::UnexpectedKey);
        };
        let seats: Vec<PlayerId> = seats.into_iter().map(PlayerId).collect();
        let token = match k {
            Key::ReadyHost(_) => PlayerToken::Ready,
            _ => PlayerToken::Alive,
        };
        let theirs = self.keys.fingerprint_of(key);
        let now = self.epoch.elapsed();
        let host = (PlayerId(h), &seats[..]);
        match self.seating.handle_token(now, token, host, theirs, present) {
            None => {}
            Some(Seated::Start) => {
                let _ = self.control.send(Control::AllReady);
            }
            Some(Seated::Back(back)) => back.iter().for_each(|i| self.on_return(i.0)),
            Some(Seated::Lost(lost)) => {
                for i in lost {
                    if !self.stopped {
                        self.on_lost(i);
                    }
                }
            }
            Some(Seated::Refused { player, theirs }) => self.fail(NetError::mismatch(
                "the coordinator".into(),
                player.to_string(),
                &self.fingerprint,
                theirs,
            )),
            Some(Seated::NotAPlayer) => self.out.drops.add(DropReason::UnexpectedKey),
        }
    }

    /// Player `i` is lost: the core decides, abort or go on without it.
    fn on_lost(&mut self, i: PlayerId) {
        let k = self.referee.current().map(|t| t.k).unwrap_or(0);
        match self.referee.handle_player_lost(i) {
            Err(e) => self.fail(e.into()),
            Ok(row) => {
                warn!("{i} lost during tick {k}; going on without it");
                if let Some(row) = row {
                    self.complete(row);
                }
            }
        }
    }

    /// A live input's value (UTF-8 decimal text): the latest one is what
    /// the next tick uses.
    fn on_input(&mut self, sample: &Sample) {
        let key = sample.key_expr().as_str();
        let Some(live) = &mut self.live else {
            return self.out.drops.add(DropReason::UnexpectedKey);
        };
        let Some(k) = self
            .keys
            .input_name(key)
            .and_then(|n| live.names.iter().position(|m| m == n))
        else {
            return self.out.drops.add(DropReason::UnexpectedKey);
        };
        let bytes = sample.payload().to_bytes();
        let value = std::str::from_utf8(&bytes)
            .ok()
            .filter(|s| s.len() <= 64)
            .and_then(|s| s.trim().parse::<f64>().ok())
            .filter(|v| v.is_finite());
        match value {
            Some(v) => live.latest[k] = v,
            None => self.out.drops.add(DropReason::InputNotANumber),
        }
    }

    /// Live inputs: the next tick uses the latest values.
    fn sample_inputs(&mut self) {
        if let Some(live) = &self.live {
            self.referee.set_next_inputs(&live.latest);
        }
    }

    /// Live inputs: tick `t` for each player that reads inputs, with the
    /// values the tick uses (key and bytes).
    fn ticks_with_inputs(&self, t: Tick) -> Vec<(String, Vec<u8>)> {
        let Some(live) = &self.live else {
            return Vec::new();
        };
        let values = self.referee.inputs_at(t.t);
        live.readers
            .iter()
            .map(|(i, which)| {
                let env = Envelope {
                    payload: Payload::TickInputs {
                        t: t.t,
                        inputs: which.iter().map(|&k| values[k]).collect(),
                    },
                    ..tick_envelope(self.run, t)
                };
                (self.keys.tick_for(*i), wire::encode(&env))
            })
            .collect()
    }

    /// A report on `report/<h>`: host `h`'s, of one seat (the single
    /// form, from a host of one) or of several (`Reports`). Each seat's
    /// report goes to the referee as it would alone.
    fn on_report(&mut self, h: u32, sample: &Sample) {
        let bytes = sample.payload().to_bytes();
        let env = match wire::decode_report(&bytes, self.run, self.len) {
            Ok(e) => e,
            Err(e) => {
                debug!("dropped report: {e}");
                return self.out.drops.add(wire_reason(&e));
            }
        };
        if env.sender != h {
            return self.out.drops.add(DropReason::SpoofedSender);
        }
        // The single form speaks for the host's own player: one of the run
        // held by another host's token is not its to report.
        let single = matches!(env.payload, Payload::Diverged | Payload::Report { .. });
        if single
            && (h as usize) < self.out.player_drops.len()
            && !self.seating.holds(PlayerId(h), PlayerId(h))
        {
            return self.out.drops.add(DropReason::SpoofedSender);
        }
        match env.payload {
            Payload::Diverged => self.on_diverged(h, env.k, env.s),
            Payload::Report { x, dropped } => self.on_estimate(h, env.k, &x, &dropped),
            Payload::Reports { items } => {
                for item in items {
                    if self.stopped {
                        return;
                    }
                    let player = match &item {
                        wire::SeatReport::Estimate { player, .. }
                        | wire::SeatReport::Diverged { player, .. } => PlayerId(*player),
                    };
                    // A host speaks for the seats its tokens name, and for
                    // no other player.
                    if !self.seating.holds(PlayerId(h), player) {
                        self.out.drops.add(DropReason::SpoofedSender);
                        continue;
                    }
                    match item {
                        wire::SeatReport::Estimate {
                            player,
                            k,
                            x,
                            dropped,
                        } => self.on_estimate(player, k, &x, &dropped),
                        wire::SeatReport::Diverged { player, k, s } => {
                            self.on_diverged(player, k, s)
                        }
                    }
                }
            }
            _ => self.out.drops.add(DropReason::UnexpectedPayload),
        }
    }

    fn on_diverged(&mut self, i: u32, k: u64, s: u32) {
        match self.referee.handle_diverged(PlayerId(i), k, s) {
            Ok(e) => self.fail(e.into()),
            Err(r) => self.out.drops.add(r.reason()),
        }
    }

    /// Player `i`'s report of tick `k`.
    fn on_estimate(&mut self, i: u32, k: u64, x: &[f64], dropped: &[(u16, u64)]) {
        let Some(dropped) = Drops::from_wire(dropped) else {
            return self.out.drops.add(DropReason::BadDropCounts);
        };
        let row = match self.referee.handle_report(PlayerId(i), k, x) {
            Err(r) => return self.out.drops.add(r.reason()),
            Ok(row) => row,
        };
        // Reports of unknown senders were refused above, so `i` is a player.
        if let Some(d) = self.out.player_drops.get_mut(i as usize) {
            *d = dropped;
        }
        self.seating.handle_activity(self.epoch.elapsed());
        if let Some(row) = row {
            self.complete(row);
        }
    }

    /// A player is back (restarted, or its partition healed): the core
    /// says where it rejoins and with which estimate, if it does.
    fn on_return(&mut self, i: u32) {
        let Some(r) = self.referee.handle_player_back(PlayerId(i)) else {
            return;
        };
        let env = Envelope {
            version: VERSION,
            run: self.run,
            sender: COORDINATOR,
            k: r.k,
            s: 0,
            payload: Payload::Rejoin { x: r.x.to_vec() },
        };
        let k = r.k;
        let put = self
            .session
            .put(self.keys.rejoin(i), wire::encode(&env))
            .congestion_control(CongestionControl::Block)
            .express(true)
            .wait();
        match zerr(put) {
            Err(e) => self.fail(NetError::Publish {
                who: format!("the rejoin of player {i}"),
                why: e.to_string(),
            }),
            Ok(()) => info!("player {i} is back; it rejoins at tick {k}"),
        }
    }

    /// The supervisor's clock tick: the core decides whether a tick's
    /// report deadline has passed.
    fn on_timer(&mut self) {
        if self.stopped || self.pacing.started_at().is_none() {
            return;
        }
        if let Some(row) = self.referee.handle_timeout(self.epoch.elapsed()) {
            debug!("tick {} degraded: completed without every report", row.k);
            self.seating.handle_activity(self.epoch.elapsed());
            self.complete(row);
        }
        if self.stopped {
            return;
        }
        if let Some(r) = self.referee.poll_repeat(self.epoch.elapsed()) {
            let waiting: Vec<u32> = self.referee.waiting_for().map(|p| p.0).collect();
            info!(
                "tick {}: no report yet from players {waiting:?}; sending the tick again to {} player(s)",
                r.tick.k,
                r.to.len()
            );
            self.publish_repeat(&r);
        }
    }

    /// A repeat goes to the players it asks: one message on the common
    /// tick key naming them (`TickTo`), and to each reader of live inputs
    /// among them its own copy with their values on `tick/<i>`. The
    /// players whose reports are in and whose neighbours' are too are not
    /// asked, so a repeat on a slow machine adds only the messages it
    /// needs.
    fn publish_repeat(&mut self, r: &nashtrack_core::Repeat) {
        let mut copies = self.ticks_with_inputs(r.tick);
        let mut put = Ok(());
        let mut plain = Vec::new();
        for i in &r.to {
            let key = self.keys.tick_for(i.0);
            match copies.iter().position(|(k, _)| *k == key) {
                Some(at) if put.is_ok() => {
                    put = zerr(publish_to(&self.session, key, copies.swap_remove(at).1))
                }
                Some(_) => {}
                None => plain.push(i.0),
            }
        }
        if put.is_ok() && !plain.is_empty() {
            let env = Envelope {
                payload: Payload::TickTo {
                    t: r.tick.t,
                    players: plain,
                },
                ..tick_envelope(self.run, r.tick)
            };
            put = zerr(publish_to(
                &self.session,
                self.keys.tick(),
                wire::encode(&env),
            ));
        }
        if let Err(e) = put {
            self.fail(NetError::Publish {
                who: format!("the repeat of tick {}", r.tick.k),
                why: e.to_string(),
            });
        }
    }

    /// Every report of a tick is in (or forced): record it, send the next.
    fn complete(&mut self, row: Row) {
        let now = self.epoch.elapsed();
        self.seating.handle_activity(now);
        self.out.rows += 1;
        self.last_row = Instant::now();
        self.out.latency.add(self.tick_sent.elapsed());
        if self.pacing.missed(row.k, now) {
            self.out.missed_deadlines.push(row.k);
        }
        // Rows wait for the supervisor's next poll: waking it once per tick
        // would cost a thread hand-off on the critical path. So do their
        // snapshots, which the supervisor publishes for watchers.
        let k = row.k;
        if row.written && (self.watched || k == 0) {
            let snapshot = self.referee.snapshot(&row);
            if k == 0 {
                self.first = Some(snapshot.clone());
            }
            if self.watched {
                self.snapshots.push(snapshot);
            }
        }
        // A tick `--report-every` leaves out has no row for the observer.
        if row.written {
            self.rows.push(row);
        }
        // The report deadline counts from when the tick goes out.
        let (at, sent) = self.due(k + 1);
        if k < self.referee.ticks() {
            self.sample_inputs();
        }
        match self.referee.next_tick(sent - self.epoch) {
            Err(e) => self.fail(e.into()),
            Ok(None) => {
                self.stopped = true;
                let _ = self.control.send(Control::Done);
            }
            Ok(Some(t)) => self.send_tick(t, at, sent),
        }
    }

    /// When tick `k` goes out: in real time its instant (for the ticker)
    /// and the later of that and now; in lockstep, now.
    fn due(&self, k: u64) -> (Option<Instant>, Instant) {
        let (at, sent) = self.pacing.due(k, self.epoch.elapsed());
        (at.map(|at| self.epoch + at), self.epoch + sent)
    }

    /// Publishes tick `t` now (lockstep) or hands it to the ticker for its
    /// instant `at` (real time); `sent` is when it counts as sent.
    fn send_tick(&mut self, t: Tick, at: Option<Instant>, sent: Instant) {
        self.tick_sent = sent;
        if let (Some(ticker), Some(at)) = (&self.ticker, at) {
            let _ = ticker.send((t, at, self.ticks_with_inputs(t)));
            return;
        }
        self.publish_tick(t);
    }

    fn publish_tick(&mut self, t: Tick) {
        let mut put = zerr(
            self.tick_pub
                .put(wire::encode(&tick_envelope(self.run, t)))
                .wait(),
        );
        for (key, bytes) in self.ticks_with_inputs(t) {
            if put.is_ok() {
                put = zerr(publish_to(&self.session, key, bytes));
            }
        }
        if let Err(e) = put {
            self.fail(NetError::Publish {
                who: format!("tick {}", t.k),
                why: e.to_string(),
            });
        }
    }

    fn fail(&mut self, why: NetError) {
        self.stopped = true;
        let _ = self.control.send(Control::Failed(why));
    }
}

/// What the coordinator publishes for watchers (docs/protocol.md): the
/// snapshots of completed ticks, in batches, and the run's status every
/// [`STATUS_EVERY`]. Both go out with `CongestionControl::Drop` and a low
/// priority from the supervisor, never from the data path, so a slow or
/// absent watcher cannot hold up a tick.
struct Watch {
    rows: Publisher<'static>,
    status: Publisher<'static>,
    /// What does not change during the run.
    base: RunStatus,
    run: u64,
    last_status: Mutex<Option<Instant>>,
}

/// How often the status goes out.
const STATUS_EVERY: Duration = Duration::from_millis(500);

/// Largest batch of snapshots in one message, in bytes (estimated).
const BATCH_BYTES: usize = 1 << 20;

impl Watch {
    async fn declare(
        session: &zenoh::Session,
        keys: &Keys,
        spec: &RunSpec,
        opts: &CoordinatorOptions,
    ) -> crate::NetResult<Watch> {
        let declare = |key: String| {
            session
                .declare_publisher(key)
                .congestion_control(CongestionControl::Drop)
                .priority(zenoh::qos::Priority::DataLow)
        };
        let s = &spec.settings();
        let shape = spec.game().shape();
        Ok(Watch {
            rows: zerr(declare(keys.rows()).await)?,
            status: zerr(declare(keys.status()).await)?,
            base: RunStatus {
                players: shape.players as u32,
                dim: shape.dim as u32,
                ticks: s.ticks,
                h: s.h,
                steps: spec.steps_per_tick(),
                realtime: s.policy.realtime,
                game: spec.game().describe(),
                settings: RunFile::of(s).to_toml().unwrap_or_default(),
                ready: 0,
                started: false,
                rows: 0,
                missed_deadlines: 0,
                degraded_ticks: 0,
                coordinator_drops: 0,
                player_drops: Vec::new(),
                lost: Vec::new(),
                inputs: spec.game().input_names(),
            },
            run: opts.run,
            last_status: Mutex::new(None),
        })
    }

    fn envelope(&self, payload: Payload) -> Vec<u8> {
        wire::encode(&Envelope {
            version: VERSION,
            run: self.run,
            sender: COORDINATOR,
            k: 0,
            s: 0,
            payload,
        })
    }

    /// Publishes the snapshots `d` holds, and the status when it is due
    /// or the run is over. A failed put is a watcher's loss, not the run's:
    /// it is only logged. Whether anyone watches is asked of Zenoh here:
    /// without a watcher the data path takes no snapshot.
    fn publish(&self, d: &mut Driver) {
        let matching = |p: &Publisher<'static>| {
            p.matching_status()
                .wait()
                .map(|m| m.matching())
                .unwrap_or(false)
        };
        let was = d.watched;
        d.watched = matching(&self.rows);
        if !d.watched {
            d.snapshots.clear();
        }
        // A watcher has just come: it gets tick 0 first, unless tick 0 is
        // in what follows anyway.
        if d.watched && !was && d.snapshots.first().is_none_or(|s| s.k != 0) {
            if let Some(first) = d.first.clone() {
                self.put(&self.rows, Payload::Rows { rows: vec![first] });
            }
        }
        let mut batch = Vec::new();
        let mut bytes = 0;
        for s in d.snapshots.drain(..) {
            bytes += 64 + 8 * (s.lost.len() + s.own.len() + s.target.len());
            batch.push(s);
            if bytes >= BATCH_BYTES {
                self.put(
                    &self.rows,
                    Payload::Rows {
                        rows: std::mem::take(&mut batch),
                    },
                );
                bytes = 0;
            }
        }
        if !batch.is_empty() {
            self.put(&self.rows, Payload::Rows { rows: batch });
        }
        let Ok(mut last) = self.last_status.lock() else {
            return;
        };
        if last.is_some_and(|t| t.elapsed() < STATUS_EVERY) && !d.stopped {
            return;
        }
        *last = Some(Instant::now());
        if !matching(&self.status) {
            return;
        }
        let status = RunStatus {
            ready: d.seating.ready().len() as u32,
            started: d.pacing.started_at().is_some(),
            rows: d.out.rows,
            missed_deadlines: d.out.missed_deadlines.len() as u64,
            degraded_ticks: d.referee.degraded_ticks().len() as u64,
            coordinator_drops: d.out.drops.total(),
            player_drops: d.out.player_drops.iter().map(|p| p.total()).collect(),
            lost: d.referee.lost().map(|p| p.0).collect(),
            ..self.base.clone()
        };
        self.put(&self.status, Payload::Status(status));
    }

    fn put(&self, publisher: &Publisher<'static>, payload: Payload) {
        if let Err(e) = publisher.put(self.envelope(payload)).wait() {
            debug!("could not publish for watchers: {e}");
        }
    }
}

/// How long before a tick's instant the ticker stops sleeping and spins:
/// a sleeping thread wakes up to ~100 us late on a loaded VM, a spinning
/// one within a microsecond. Costs at most this much CPU per tick.
const SPIN: Duration = Duration::from_micros(150);

/// Sleeps, then spins, until `at`.
fn wait_until(at: Instant) {
    let now = Instant::now();
    if at > now + SPIN {
        std::thread::sleep(at - now - SPIN);
    }
    while Instant::now() < at {
        std::hint::spin_loop();
    }
}

/// Starts the real-time ticker thread with a publisher of its own.
async fn spawn_ticker(
    session: &zenoh::Session,
    keys: &Keys,
    run: u64,
) -> crate::NetResult<(std::sync::mpsc::Sender<Due>, std::thread::JoinHandle<()>)> {
    let publisher = zerr(crate::publisher(session, keys.tick()).await)?;
    let (tx, rx) = std::sync::mpsc::channel();
    let session = session.clone();
    let thread = std::thread::spawn(move || ticker(publisher, session, run, rx));
    Ok((tx, thread))
}

/// A put the way every tick goes: blocking, express.
fn publish_to(session: &zenoh::Session, key: String, bytes: Vec<u8>) -> zenoh::Result<()> {
    session
        .put(key, bytes)
        .congestion_control(CongestionControl::Block)
        .express(true)
        .wait()
}

/// A tick, its instant, and its copies for players that read live inputs.
type Due = (Tick, Instant, Vec<(String, Vec<u8>)>);

/// The real-time ticker: publishes each tick at its instant.
fn ticker(
    publisher: Publisher<'static>,
    session: zenoh::Session,
    run: u64,
    ticks: std::sync::mpsc::Receiver<Due>,
) {
    while let Ok((tick, at, with_inputs)) = ticks.recv() {
        wait_until(at);
        if publisher
            .put(wire::encode(&tick_envelope(run, tick)))
            .wait()
            .is_err()
        {
            return;
        }
        for (key, bytes) in with_inputs {
            if publish_to(&session, key, bytes).is_err() {
                return;
            }
        }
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
    let keys = Keys::new(opts.run);
    let players = spec.settings().players;
    let declare = |key: String| crate::publisher(session, key);
    let tick_pub = zerr(declare(keys.tick()).await)?;
    let control_pub = zerr(declare(keys.control()).await)?;
    let policy = spec.settings().policy;
    let (ticker_tx, ticker_thread) = match policy.realtime {
        true => {
            let (tx, thread) = spawn_ticker(session, &keys, opts.run).await?;
            (Some(tx), Some(thread))
        }
        false => (None, None),
    };
    let (control_tx, control) = mpsc::unbounded_channel();
    let fingerprint = Fingerprint::of_spec(spec);
    let watch = Watch::declare(session, &keys, spec, opts).await?;
    let driver = Arc::new(Mutex::new(Driver {
        fingerprint: fingerprint.clone(),
        keys: keys.clone(),
        run: opts.run,
        len: spec.state_len().max(spec.iterate_len()),
        referee: spec
            .coordinator()?
            .with_loss_policy(policy.loss())
            .with_strategies(opts.trace_strategies)
            .with_repeats(Some(policy.repeat())),
        seating: Seating::of(spec, Duration::ZERO),
        pacing: Pacing::new(spec.settings().h, policy.realtime),
        stopped: false,
        out: CoordinatorOutcome {
            player_drops: vec![Drops::default(); players],
            ..Default::default()
        },
        last_row: Instant::now(),
        supervised_at: Instant::now(),
        epoch: Instant::now(),
        session: session.clone(),
        live: LiveInputs::of(spec.game().as_ref()),
        rows: Vec::with_capacity(1024),
        snapshots: Vec::new(),
        watched: false,
        first: None,
        tick_sent: Instant::now(),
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
    let inputs_sub = match spec.game().inputs_live() {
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

    let began = Instant::now();
    let _watchdog = Watchdog(Some(watchdog(driver.clone())));
    let failure = supervise(&driver, control, observer, players, began, &watch, shutdown).await?;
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
        d.stopped = true;
        d.ticker = None;
        let (ok, why) = match &failure {
            None => (true, "run complete".to_string()),
            Some(r) => {
                warn!("run failed: {r}");
                (false, r.to_string())
            }
        };
        watch.publish(&mut d);
        let k = d.referee.current().map(|t| t.k).unwrap_or(0);
        let mut out = std::mem::take(&mut d.out);
        out.elapsed = match d.pacing.started_at() {
            Some(t0) => d.epoch.elapsed().saturating_sub(t0),
            None => Duration::ZERO,
        };
        out.degraded_ticks = d.referee.degraded_ticks().to_vec();
        out.absences = d.referee.absences().to_vec();
        out.repeated_ticks = d.referee.repeated_ticks();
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
    if let Some(t) = ticker_thread {
        let _ = t.join();
    }
    Ok(out)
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
                Ok(d) if d.pacing.started_at().is_none() || d.last_row.elapsed() < QUIET => {
                    continue
                }
                Ok(d) => {
                    let waiting: Vec<u32> = d.referee.waiting_for().map(|p| p.0).collect();
                    let lost: Vec<u32> = d.referee.lost().map(|p| p.0).collect();
                    format!(
                        "no tick completed for {:.0?}: tick {:?}, waiting for players {waiting:?}, lost {lost:?}, stopped {}, {} tick(s) repeated so far; the supervisor last ran {:.0?} ago, the last report came {:.0?} ago",
                        d.last_row.elapsed(),
                        d.referee.current().map(|t| t.k),
                        d.stopped,
                        d.referee.repeated_ticks(),
                        d.supervised_at.elapsed(),
                        d.epoch.elapsed().saturating_sub(d.seating.last_activity()),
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

/// The coordinator's supervisor: starts tick 0 once every player is
/// ready, hands rows to the observer, gives the core the clock, and ends
/// on the run's end, a failure, a timeout or `shutdown`. Returns why the
/// run stopped early, if it did.
#[allow(clippy::too_many_arguments)]
async fn supervise(
    driver: &Arc<Mutex<Driver>>,
    mut control: mpsc::UnboundedReceiver<Control>,
    observer: &mut dyn FnMut(&Row),
    players: usize,
    began: Instant,
    watch: &Watch,
    shutdown: impl Future<Output = ()>,
) -> Result<Option<NetError>, NetError> {
    let mut check = tokio::time::interval(Duration::from_millis(20));
    tokio::pin!(shutdown);
    let poisoned = || NetError::Poisoned("the coordinator".into());
    let failure: Option<NetError> = loop {
        tokio::select! {
            c = control.recv() => match c {
                Some(Control::AllReady) => {
                    let mut d = driver.lock().map_err(|_| poisoned())?;
                    d.out.startup = began.elapsed();
                    info!("all {players} players ready after {:?}", d.out.startup);
                    let now = d.epoch.elapsed();
                    d.sample_inputs();
                    match d.referee.start(now) {
                        Ok(t) => {
                            let now = d.epoch.elapsed();
                            d.pacing.start(now);
                            d.seating.handle_activity(now);
                            let (at, sent) = d.due(0);
                            d.send_tick(t, at, sent);
                        }
                        Err(e) => break Some(e.into()),
                    }
                }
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
                let waited = match d.stopped {
                    true => None,
                    false => d.seating.handle_timeout(d.epoch.elapsed()),
                };
                match waited {
                    None => {}
                    Some(Waited::Startup { after, missing }) => break Some(NetError::StartupTimeout {
                        who: "the coordinator".into(),
                        after,
                        missing: format!("players not ready: {missing:?}"),
                    }),
                    Some(Waited::Tick { after }) => {
                        let k = d.referee.current().map(|t| t.k).unwrap_or(0);
                        let waiting: Vec<u32> = d.referee.waiting_for().map(|p| p.0).collect();
                        break Some(NetError::TickTimeout { k, after, waiting });
                    }
                }
            }
            _ = &mut shutdown => break Some(NetError::Interrupted("the coordinator".into())),
        }
    };
    Ok(failure)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nashtrack_core::games::file::FileGame;
    use nashtrack_core::Game;

    /// Only the players an input lists receive it: the coordinator sends
    /// its values on their own tick keys and to no one else, and a player
    /// that reads none takes the plain tick.
    #[test]
    fn only_the_players_an_input_lists_are_sent_its_values() {
        let text = "players = 3\n\
            [[input]]\nname = \"s\"\nplayers = [0, 2]\n\
            [[input]]\nname = \"u\"\nplayers = [2]\ndefault = \"t\"\n\
            [[cost]]\nplayer = 0\nJ = \"0.5*(x0 - s)^2\"\n\
            [[cost]]\nplayer = 1\nJ = \"0.5*x1^2\"\n\
            [[cost]]\nplayer = 2\nJ = \"0.5*(x2 - s - u)^2\"\n";
        let game = FileGame::parse("g.toml", text)
            .unwrap()
            .with_live_inputs()
            .unwrap();
        let live = LiveInputs::of(&game).unwrap();
        assert_eq!(live.names, ["s", "u"]);
        assert_eq!(live.readers, vec![(0, vec![0]), (2, vec![0, 1])]);
        assert!(game.inputs_of(PlayerId(1)).is_empty());
        // A recording is no live input: nothing is sent with the ticks.
        let recorded = FileGame::parse("g.toml", text).unwrap();
        assert!(LiveInputs::of(&recorded).is_none());
        // Values set for an instant are what every reader of it gets; an
        // input without one has its default there.
        game.set_input_values(0.5, &[3.0, f64::NAN]);
        let mut v = [0.0; 2];
        game.input_values(0.5, &mut v);
        assert_eq!(v, [3.0, 0.5]);
    }
}
