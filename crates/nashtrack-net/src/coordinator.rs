//! The coordinator as a process: drives `nashtrack_core::Coordinator`
//! over Zenoh, broadcasting ticks and collecting reports.
//!
//! As for the players, reports are handled inside Zenoh's callback and the
//! next tick is published from there in lockstep mode. In real-time mode a
//! dedicated ticker thread sleeps until each tick's instant (tokio's timer
//! has a 1 ms granularity, too coarse for h = 1 ms) and publishes it. Rows
//! go to the supervisor task, which owns the observer (trace, progress).

use std::collections::BTreeSet;
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nashtrack_core::{Coordinator, PlayerId, Row, RunSpec, Tick};
use tokio::sync::mpsc;
use tracing::{debug, info, warn};
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};
use zenoh::Wait;

use crate::counters::{wire_reason, Drops, Latencies};
use crate::keys::{Key, Keys};
use crate::wire::{self, Envelope, Payload, COORDINATOR, VERSION};
use crate::zerr;

#[derive(Clone, Debug)]
pub struct CoordinatorOptions {
    pub run: u64,
    /// Issue tick `k` no earlier than `k h` of wall-clock after tick 0.
    pub realtime: bool,
    pub startup_timeout: Duration,
    /// Longest wait for the reports of one tick.
    pub tick_timeout: Duration,
    /// What a lost player does to the run.
    pub on_loss: LossPolicy,
}

/// What the coordinator does when a player disappears mid-run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LossPolicy {
    /// End the run with an error naming the player (the default).
    Abort,
    /// Go on: a tick whose reports are not all in after `report_deadline`
    /// is completed with the missing players' last reports (a degraded
    /// tick); a player that comes back is sent its last report and the
    /// next tick number, and rejoins.
    Continue { report_deadline: Duration },
}

/// One interruption of one player, for the summary.
#[derive(Clone, Debug, PartialEq)]
pub struct Absence {
    pub player: u32,
    /// The tick during which it disappeared.
    pub lost_at: u64,
    /// The tick it rejoined at, if it did.
    pub rejoined_at: Option<u64>,
}

/// What happened in a networked run, complete or not.
#[derive(Clone, Debug, Default)]
pub struct CoordinatorOutcome {
    /// Rows written (tick 0 included).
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
    pub startup: Duration,
    pub elapsed: Duration,
    /// Why the run ended early, if it did.
    pub failure: Option<String>,
    /// Ticks completed with some reports missing (`LossPolicy::Continue`).
    pub degraded_ticks: Vec<u64>,
    /// Players lost and (perhaps) rejoined.
    pub absences: Vec<Absence>,
}

/// What the data path tells the supervisor.
enum Control {
    /// Every player is ready: publish tick 0.
    AllReady,
    Done,
    Failed(String),
}

struct Driver {
    keys: Keys,
    run: u64,
    len: usize,
    players: usize,
    referee: Coordinator,
    ready: BTreeSet<u32>,
    started: Option<Instant>,
    stopped: bool,
    realtime: bool,
    h: Duration,
    out: CoordinatorOutcome,
    last_activity: Instant,
    /// Rows not yet given to the observer.
    rows: Vec<Row>,
    /// When the current tick went out (or is due, in real time).
    tick_sent: Instant,
    tick_pub: Publisher<'static>,
    /// Real time: ticks and their instants, for the ticker thread.
    ticker: Option<std::sync::mpsc::Sender<(Tick, Instant)>>,
    control: mpsc::UnboundedSender<Control>,
    on_loss: LossPolicy,
    /// Players currently lost (`LossPolicy::Continue`).
    gone: BTreeSet<u32>,
    session: zenoh::Session,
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
        let players = self.players;
        match (
            self.keys.classify(sample.key_expr().as_str()),
            sample.kind(),
        ) {
            (Some(Key::ReadyPlayer(i)), SampleKind::Put)
                if (i as usize) < players && self.started.is_some() =>
            {
                self.on_return(i);
            }
            (Some(Key::ReadyPlayer(i)), SampleKind::Put) if (i as usize) < players => {
                self.ready.insert(i);
                if self.started.is_none() && self.ready.len() == players {
                    let _ = self.control.send(Control::AllReady);
                }
            }
            (Some(Key::AlivePlayer(_)), SampleKind::Put) => {}
            (Some(Key::AlivePlayer(i) | Key::ReadyPlayer(i)), SampleKind::Delete)
                if (i as usize) < players =>
            {
                if self.started.is_some() {
                    let k = self.referee.current().map(|t| t.k).unwrap_or(0);
                    match self.on_loss {
                        LossPolicy::Abort => self.fail(format!(
                            "player {i} died (its liveliness token disappeared) during tick {k}"
                        )),
                        LossPolicy::Continue { .. } => {
                            if self.gone.insert(i) {
                                warn!("player {i} lost during tick {k}; going on without it");
                                self.out.absences.push(Absence {
                                    player: i,
                                    lost_at: k,
                                    rejoined_at: None,
                                });
                            }
                            if self.gone.len() == players {
                                self.fail(format!(
                                    "every player is lost (the last, player {i}, during tick {k})"
                                ));
                            } else {
                                self.force_if_only_gone_missing();
                            }
                        }
                    }
                } else {
                    self.ready.remove(&i);
                }
            }
            (Some(Key::Report(i)), SampleKind::Put) => self.on_report(i, sample),
            _ => self.out.drops.add("unexpected key"),
        }
    }

    fn on_report(&mut self, i: u32, sample: &Sample) {
        let bytes = sample.payload().to_bytes();
        let env = match wire::decode(&bytes, self.run, self.len) {
            Ok(e) => e,
            Err(e) => {
                debug!("dropped report: {e}");
                return self.out.drops.add(wire_reason(&e));
            }
        };
        if env.sender != i {
            return self.out.drops.add("spoofed sender");
        }
        let (k, x, dropped) = match env.payload {
            Payload::Diverged => {
                return match self.referee.handle_diverged(PlayerId(i), env.k, env.s) {
                    Ok(e) => self.fail(e.to_string()),
                    Err(r) => self.out.drops.add(r.reason()),
                };
            }
            Payload::Report { x, dropped } => (env.k, x, dropped),
            _ => return self.out.drops.add("unexpected payload"),
        };
        let Some(dropped) = Drops::from_wire(&dropped) else {
            return self.out.drops.add("bad drop counts");
        };
        let row = match self.referee.handle_report(PlayerId(i), k, &x) {
            Err(r) => return self.out.drops.add(r.reason()),
            Ok(row) => row,
        };
        // Reports of unknown senders were refused above, so `i` is a player.
        if let Some(d) = self.out.player_drops.get_mut(i as usize) {
            *d = dropped;
        }
        self.last_activity = Instant::now();
        match row {
            Some(row) => self.complete(row),
            None => self.force_if_only_gone_missing(),
        }
    }

    /// Does not wait for lost players: once every present player has
    /// reported, the tick is completed with the lost ones' last reports.
    fn force_if_only_gone_missing(&mut self) {
        if matches!(self.on_loss, LossPolicy::Continue { .. })
            && self.referee.waiting_for().all(|p| self.gone.contains(&p.0))
        {
            self.force();
        }
    }

    /// A player is back (restarted, or its partition healed): send it its
    /// last report and the next tick, so it rejoins there.
    fn on_return(&mut self, i: u32) {
        let LossPolicy::Continue { .. } = self.on_loss else {
            return;
        };
        let (Some(tick), Some(x)) = (
            self.referee.current(),
            self.referee.last_report(PlayerId(i)),
        ) else {
            return;
        };
        let next = tick.k + 1;
        let env = Envelope {
            version: VERSION,
            run: self.run,
            sender: COORDINATOR,
            k: next,
            s: 0,
            payload: Payload::Rejoin { x: x.to_vec() },
        };
        let put = self
            .session
            .put(self.keys.rejoin(i), wire::encode(&env))
            .congestion_control(CongestionControl::Block)
            .express(true)
            .wait();
        if let Err(e) = zerr(put) {
            return self.fail(format!("cannot send player {i} its rejoin: {e}"));
        }
        self.gone.remove(&i);
        info!("player {i} is back; it rejoins at tick {next}");
        match self
            .out
            .absences
            .iter_mut()
            .rev()
            .find(|a| a.player == i && a.rejoined_at.is_none())
        {
            Some(a) => a.rejoined_at = Some(next),
            None => self.out.absences.push(Absence {
                player: i,
                lost_at: tick.k,
                rejoined_at: Some(next),
            }),
        }
    }

    /// The report deadline passed (`LossPolicy::Continue`): complete the
    /// tick with the missing players' last reports.
    fn force(&mut self) {
        if let Some((row, missing)) = self.referee.force_row() {
            let ids: Vec<u32> = missing.iter().map(|p| p.0).collect();
            debug!("tick {} degraded: no report from {ids:?}", row.k);
            self.out.degraded_ticks.push(row.k);
            self.last_activity = Instant::now();
            self.complete(row);
        }
    }

    /// Every report of a tick is in (or forced): record it, send the next.
    fn complete(&mut self, row: Row) {
        self.out.rows += 1;
        self.out.latency.add(self.tick_sent.elapsed());
        if let Some(t0) = self.started {
            if self.realtime && Instant::now() > t0 + self.h.mul_f64((row.k + 1) as f64) {
                self.out.missed_deadlines.push(row.k);
            }
        }
        // Rows wait for the supervisor's next poll: waking it once per tick
        // would cost a thread hand-off on the critical path.
        self.rows.push(row);
        match self.referee.next_tick() {
            Err(e) => self.fail(e.to_string()),
            Ok(None) => {
                self.stopped = true;
                let _ = self.control.send(Control::Done);
            }
            Ok(Some(t)) => self.send_tick(t),
        }
    }

    /// Publishes tick `t` now (lockstep) or hands it to the ticker.
    fn send_tick(&mut self, t: Tick) {
        if let (Some(ticker), Some(t0)) = (&self.ticker, self.started) {
            let at = t0 + self.h.mul_f64(t.k as f64);
            self.tick_sent = at.max(Instant::now());
            let _ = ticker.send((t, at));
            return;
        }
        self.tick_sent = Instant::now();
        if let Err(e) = zerr(
            self.tick_pub
                .put(wire::encode(&tick_envelope(self.run, t)))
                .wait(),
        ) {
            self.fail(format!("cannot publish tick {}: {e}", t.k));
        }
    }

    fn fail(&mut self, why: String) {
        self.stopped = true;
        let _ = self.control.send(Control::Failed(why));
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

/// The real-time ticker: publishes each tick at its instant.
fn ticker(
    publisher: Publisher<'static>,
    run: u64,
    ticks: std::sync::mpsc::Receiver<(Tick, Instant)>,
) {
    while let Ok((tick, at)) = ticks.recv() {
        wait_until(at);
        if publisher
            .put(wire::encode(&tick_envelope(run, tick)))
            .wait()
            .is_err()
        {
            return;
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
) -> anyhow::Result<CoordinatorOutcome> {
    let keys = Keys::new(opts.run);
    let players = spec.settings.players;
    let declare = |key: String| crate::publisher(session, key);
    let tick_pub = zerr(declare(keys.tick()).await)?;
    let control_pub = zerr(declare(keys.control()).await)?;
    let (ticker_tx, ticker_thread) = if opts.realtime {
        let publisher = zerr(declare(keys.tick()).await)?;
        let (tx, rx) = std::sync::mpsc::channel();
        let run = opts.run;
        (
            Some(tx),
            Some(std::thread::spawn(move || ticker(publisher, run, rx))),
        )
    } else {
        (None, None)
    };
    let (control_tx, mut control) = mpsc::unbounded_channel();
    let driver = Arc::new(Mutex::new(Driver {
        keys: keys.clone(),
        run: opts.run,
        len: spec.game.shape().len(),
        players,
        referee: spec.coordinator()?,
        ready: BTreeSet::new(),
        started: None,
        stopped: false,
        realtime: opts.realtime,
        h: Duration::from_secs_f64(spec.settings.h),
        out: CoordinatorOutcome {
            player_drops: vec![Drops::default(); players],
            ..Default::default()
        },
        last_activity: Instant::now(),
        on_loss: opts.on_loss,
        gone: BTreeSet::new(),
        session: session.clone(),
        rows: Vec::with_capacity(1024),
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
    let live = session.liveliness();
    let alive_sub = zerr(
        live.declare_subscriber(keys.all_alive_players())
            .history(true)
            .callback(callback())
            .await,
    )?;
    let ready_sub = zerr(
        live.declare_subscriber(keys.all_ready_players())
            .history(true)
            .callback(callback())
            .await,
    )?;
    let _token = zerr(live.declare_token(keys.alive_coordinator()).await)?;

    let began = Instant::now();
    let mut check = tokio::time::interval(Duration::from_millis(20));
    tokio::pin!(shutdown);
    let failure: Option<String> = loop {
        tokio::select! {
            c = control.recv() => match c {
                Some(Control::AllReady) => {
                    let mut d = driver.lock().map_err(|_| anyhow::anyhow!("coordinator state poisoned"))?;
                    d.out.startup = began.elapsed();
                    info!("all {players} players ready after {:?}", d.out.startup);
                    match d.referee.start() {
                        Ok(t) => {
                            d.started = Some(Instant::now());
                            d.last_activity = Instant::now();
                            d.send_tick(t);
                        }
                        Err(e) => break Some(e.to_string()),
                    }
                }
                Some(Control::Done) => break None,
                Some(Control::Failed(why)) => break Some(why),
                None => break Some("internal: control channel closed".into()),
            },
            _ = check.tick() => {
                let rows = {
                    let mut d = driver.lock().map_err(|_| anyhow::anyhow!("coordinator state poisoned"))?;
                    std::mem::replace(&mut d.rows, Vec::with_capacity(1024))
                };
                for row in &rows {
                    observer(row);
                }
                let mut d = driver.lock().map_err(|_| anyhow::anyhow!("coordinator state poisoned"))?;
                if d.started.is_none() && began.elapsed() > opts.startup_timeout {
                    let missing: Vec<u32> = (0..players as u32).filter(|i| !d.ready.contains(i)).collect();
                    break Some(format!("start-up timed out after {:?}: players not ready: {missing:?}", opts.startup_timeout));
                }
                if let (LossPolicy::Continue { report_deadline }, Some(_), false) = (opts.on_loss, d.started, d.stopped) {
                    if d.tick_sent.elapsed() > report_deadline {
                        d.force();
                    }
                }
                if d.started.is_some() && !d.stopped && d.last_activity.elapsed() > opts.tick_timeout {
                    let k = d.referee.current().map(|t| t.k).unwrap_or(0);
                    let waiting: Vec<u32> = d.referee.waiting_for().map(|p| p.0).collect();
                    break Some(format!("tick {k} timed out after {:?}: no report from players {waiting:?}", opts.tick_timeout));
                }
            }
            _ = &mut shutdown => break Some("interrupted".into()),
        }
    };
    // Stop the callbacks, then drain the rows they queued.
    drop(reports);
    drop(alive_sub);
    drop(ready_sub);
    let (k, out, ok, why) = {
        let mut d = driver
            .lock()
            .map_err(|_| anyhow::anyhow!("coordinator state poisoned"))?;
        for row in d.rows.drain(..) {
            observer(&row);
        }
        d.stopped = true;
        d.ticker = None;
        let (ok, why) = match &failure {
            None => (true, "run complete".to_string()),
            Some(r) => {
                warn!("run failed: {r}");
                (false, r.clone())
            }
        };
        let k = d.referee.current().map(|t| t.k).unwrap_or(0);
        let mut out = d.out.clone();
        out.elapsed = d.started.map(|t| t.elapsed()).unwrap_or_default();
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
