//! One player as a process: drives `nashtrack_core::Player` over Zenoh.
//!
//! The data path runs inside Zenoh's subscriber callbacks: a sample is
//! decoded, handed to the state machine and whatever it returns is
//! published before the callback returns, with no hop through another
//! thread. Everything slow or rare (declaring the ready token, timeouts,
//! shutdown, the end of the run) goes to a small supervisor task as a
//! [`Control`] event, handled by one `match`.

use std::collections::BTreeSet;
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::bail;
use nashtrack_core::{Player, PlayerId, RunSpec, Transmit};
use tokio::sync::mpsc;
use tracing::{debug, info, warn};
use zenoh::pubsub::Publisher;
use zenoh::sample::{Sample, SampleKind};
use zenoh::Wait;

use crate::counters::{wire_reason, Drops};
use crate::keys::{Key, Keys};
use crate::wire::{self, Envelope, Payload, COORDINATOR, VERSION};
use crate::zerr;

/// Timeouts and identity of a player process.
#[derive(Clone, Debug)]
pub struct PlayerOptions {
    pub run: u64,
    /// How long to wait for the neighbours and the coordinator at start-up.
    pub startup_timeout: Duration,
    /// How long to wait for any message while a run is going on.
    pub idle_timeout: Duration,
    /// How long a correction step waits for missing neighbours before it
    /// goes on with their latest iterates (`None`: wait for ever, which
    /// keeps lockstep runs exact).
    pub step_deadline: Option<Duration>,
}

/// How a player process ended.
#[derive(Debug)]
pub struct PlayerOutcome {
    pub last_tick: Option<u64>,
    pub drops: Drops,
}

/// What the data path tells the supervisor.
#[derive(Debug)]
enum Control {
    /// Neighbours and coordinator seen: declare the ready token.
    Ready,
    /// The last tick is reported.
    Finished,
    /// The coordinator ended the run (ok) or is gone after the last tick.
    Stop,
    Failed(String),
}

/// The player's state, shared by the subscriber callbacks.
struct Driver {
    id: PlayerId,
    keys: Keys,
    run: u64,
    len: usize,
    /// Step deadlines are on: tolerate lost neighbours and catch up.
    tolerant: bool,
    ticks: u64,
    player: Player,
    neighbours: BTreeSet<u32>,
    seen: BTreeSet<u32>,
    coordinator_seen: bool,
    ready: bool,
    finished: bool,
    stopped: bool,
    drops: Drops,
    last_activity: Instant,
    /// The step being waited on and since when.
    waiting: Option<((u64, u32), Instant)>,
    iterate_pub: Publisher<'static>,
    report_pub: Publisher<'static>,
    control: mpsc::UnboundedSender<Control>,
}

impl Driver {
    fn on_sample(&mut self, sample: &Sample) {
        if self.stopped {
            return;
        }
        let id = self.id;
        match (
            self.keys.classify(sample.key_expr().as_str()),
            sample.kind(),
        ) {
            (Some(Key::AliveCoordinator), SampleKind::Put) => self.coordinator_seen = true,
            (Some(Key::AliveCoordinator), SampleKind::Delete)
                if self.tolerant && !self.finished =>
            {
                // Our link to the run is gone (a partition, or the router
                // restarted): Zenoh declared the lease expired. Waiting
                // in-process for it to come back left players wedged in
                // compose tests (reconnected links that carried nothing),
                // so we leave instead: a supervisor (compose `restart:
                // on-failure`, systemd) starts the player again and it
                // rejoins through the start-up handshake, with its last
                // report kept by the coordinator (docs/reliability.md).
                let k = self.player.next_tick();
                self.stop(Control::Failed(format!(
                    "{id}: cut off from the coordinator at tick {k:?}; exiting so that a \
                     supervisor restarts this player, which then rejoins with its last report"
                )));
            }
            (Some(Key::AliveCoordinator), SampleKind::Delete) => {
                let c = if self.finished {
                    Control::Stop
                } else {
                    Control::Failed(format!(
                        "{id}: the coordinator disappeared at tick {:?}",
                        self.player.next_tick()
                    ))
                };
                self.stop(c);
            }
            (Some(Key::AlivePlayer(j)), SampleKind::Put) => {
                self.seen.insert(j);
            }
            (Some(Key::AlivePlayer(j)), SampleKind::Delete) => {
                self.seen.remove(&j);
                if !self.finished {
                    warn!("{id}: neighbour {j} disappeared");
                }
                if self.tolerant {
                    // Do not wait for it; its latest iterate stands in.
                    let _ = self.player.set_absent(PlayerId(j), true);
                }
            }
            (
                Some(k @ (Key::Tick | Key::Control | Key::Iterate(_) | Key::Rejoin(_))),
                SampleKind::Put,
            ) => self.on_message(k, sample),
            _ => self.drops.add("unexpected key"),
        }
        if !self.ready && self.coordinator_seen && self.neighbours.is_subset(&self.seen) {
            self.ready = true;
            let _ = self.control.send(Control::Ready);
        }
        self.advance();
    }

    /// Publishes what the state machine produced, restarts the step timer
    /// when the awaited step changed, and notices the end of the run.
    fn advance(&mut self) {
        if let Err(e) = self.flush() {
            self.stop(Control::Failed(format!("{}: cannot publish: {e}", self.id)));
        }
        let waiting = self.player.waiting_on();
        if waiting != self.waiting.map(|w| w.0) {
            self.waiting = waiting.map(|w| (w, Instant::now()));
        }
        if !self.finished && self.player.next_tick() == Some(self.ticks + 1) {
            self.finished = true;
            let _ = self.control.send(Control::Finished);
        }
    }

    fn on_message(&mut self, key: Key, sample: &Sample) {
        let bytes = sample.payload().to_bytes();
        let env = match wire::decode(&bytes, self.run, self.len) {
            Ok(e) => e,
            Err(e) => {
                debug!("{}: dropped: {e}", self.id);
                return self.drops.add(wire_reason(&e));
            }
        };
        let accepted = match (key, env) {
            (
                Key::Tick,
                Envelope {
                    sender: COORDINATOR,
                    k,
                    payload: Payload::Tick { t },
                    ..
                },
            ) => {
                // The core checks t_k = k h and, in a fault-tolerant run,
                // catches up with a tick ahead of it.
                let before = self.player.catch_ups();
                let r = self.player.handle_tick(k, t).map_err(|r| r.reason());
                if self.player.catch_ups() > before {
                    warn!("{}: the run is at tick {k}; caught up", self.id);
                }
                r
            }
            (
                Key::Control,
                Envelope {
                    sender: COORDINATOR,
                    k,
                    payload: Payload::Stop { ok, reason },
                    ..
                },
            ) => match self.player.handle_stop(k) {
                Err(r) => Err(r.reason()),
                Ok(()) => {
                    let c = if ok {
                        Control::Stop
                    } else {
                        Control::Failed(format!(
                            "{}: the coordinator aborted the run: {reason}",
                            self.id
                        ))
                    };
                    self.stop(c);
                    Ok(())
                }
            },
            (
                Key::Iterate(j),
                Envelope {
                    sender,
                    k,
                    s,
                    payload: Payload::Iterate { x },
                    ..
                },
            ) => {
                if sender != j {
                    Err("spoofed sender")
                } else {
                    self.player
                        .handle_iterate(PlayerId(j), k, s, &x)
                        .map_err(|r| r.reason())
                }
            }
            (
                Key::Rejoin(i),
                Envelope {
                    sender: COORDINATOR,
                    k,
                    payload: Payload::Rejoin { x },
                    ..
                },
            ) if i == self.id.0 => {
                let r = self.player.rejoin(k, &x).map_err(|r| r.reason());
                if r.is_ok() {
                    info!("{}: rejoined the run at tick {k}", self.id);
                    self.finished = false;
                }
                r
            }
            _ => Err("unexpected payload"),
        };
        match accepted {
            Ok(()) => self.last_activity = Instant::now(),
            Err(r) => self.drops.add(r),
        }
    }

    /// Publishes everything the state machine wants sent.
    fn flush(&mut self) -> anyhow::Result<()> {
        while let Some(t) = self.player.poll_transmit() {
            let (publisher, env) = match t {
                Transmit::Iterate { k, s, x } => (
                    &self.iterate_pub,
                    Envelope {
                        version: VERSION,
                        run: self.run,
                        sender: self.id.0,
                        k,
                        s,
                        payload: Payload::Iterate { x: x.to_vec() },
                    },
                ),
                Transmit::Report { k, x } => {
                    let payload = Payload::Report {
                        x: x.to_vec(),
                        dropped: self.drops.to_wire(),
                    };
                    (
                        &self.report_pub,
                        Envelope {
                            version: VERSION,
                            run: self.run,
                            sender: self.id.0,
                            k,
                            s: 0,
                            payload,
                        },
                    )
                }
                Transmit::Diverged { k, s } => (
                    &self.report_pub,
                    Envelope {
                        version: VERSION,
                        run: self.run,
                        sender: self.id.0,
                        k,
                        s,
                        payload: Payload::Diverged,
                    },
                ),
            };
            zerr(publisher.put(wire::encode(&env)).wait())?;
        }
        Ok(())
    }

    /// After a deadline: the next wait gets a fresh timer even if it is
    /// for the same step (nothing moved).
    fn on_deadline(&mut self) {
        self.waiting = None;
        self.advance();
    }

    fn stop(&mut self, c: Control) {
        self.stopped = true;
        let _ = self.control.send(c);
    }
}

/// Runs player `id` of `spec` on `session` until the coordinator stops the
/// run, the coordinator disappears, a timeout passes or `shutdown` fires.
pub async fn run_player(
    session: &zenoh::Session,
    spec: &RunSpec,
    id: PlayerId,
    opts: &PlayerOptions,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<PlayerOutcome> {
    let keys = Keys::new(opts.run);
    let player = spec.player(id).fault_tolerant(opts.step_deadline.is_some());
    let neighbours: BTreeSet<u32> = player.neighbours().map(|j| j.0).collect();
    let iterate_pub = zerr(crate::publisher(session, keys.iterate(id.0)).await)?;
    let report_pub = zerr(crate::publisher(session, keys.report(id.0)).await)?;
    let (control_tx, mut control) = mpsc::unbounded_channel();
    let driver = Arc::new(Mutex::new(Driver {
        id,
        keys: keys.clone(),
        run: opts.run,
        len: spec.game.shape().len(),
        tolerant: opts.step_deadline.is_some(),
        ticks: spec.settings.ticks,
        player,
        neighbours: neighbours.clone(),
        seen: BTreeSet::new(),
        coordinator_seen: false,
        ready: false,
        finished: false,
        stopped: false,
        drops: Drops::default(),
        last_activity: Instant::now(),
        waiting: None,
        iterate_pub,
        report_pub,
        control: control_tx,
    }));
    let callback = |d: &Arc<Mutex<Driver>>| {
        let d = d.clone();
        move |s: Sample| {
            if let Ok(mut d) = d.lock() {
                d.on_sample(&s);
            }
        }
    };

    // Subscribe first, then announce: a peer that sees our liveliness
    // token has also seen these subscriptions (same link, in order).
    let mut subs = Vec::new();
    for key in [keys.tick(), keys.control(), keys.rejoin(id.0)]
        .into_iter()
        .chain(neighbours.iter().map(|&j| keys.iterate(j)))
    {
        subs.push(zerr(
            session
                .declare_subscriber(key)
                .callback(callback(&driver))
                .await,
        )?);
    }
    let live = session.liveliness();
    let mut live_subs = Vec::new();
    for key in std::iter::once(keys.alive_coordinator())
        .chain(neighbours.iter().map(|&j| keys.alive_player(j)))
    {
        live_subs.push(zerr(
            live.declare_subscriber(key)
                .history(true)
                .callback(callback(&driver))
                .await,
        )?);
    }
    let _alive = zerr(live.declare_token(keys.alive_player(id.0)).await)?;
    info!("{id}: subscribed; waiting for neighbours {neighbours:?} and the coordinator");

    let started = Instant::now();
    let mut ready_token = None;
    let mut finished_at: Option<Instant> = None;
    let mut check = tokio::time::interval(Duration::from_millis(50));
    tokio::pin!(shutdown);
    let result: anyhow::Result<()> = loop {
        tokio::select! {
            c = control.recv() => match c {
                Some(Control::Ready) => {
                    ready_token = Some(zerr(live.declare_token(keys.ready_player(id.0)).await)?);
                    info!("{id}: ready");
                }
                Some(Control::Finished) => finished_at = Some(Instant::now()),
                Some(Control::Stop) | None => break Ok(()),
                Some(Control::Failed(why)) => break Err(anyhow::anyhow!(why)),
            },
            _ = check.tick() => {
                let mut d = driver.lock().map_err(|_| anyhow::anyhow!("{id}: state poisoned"))?;
                if ready_token.is_none() && started.elapsed() > opts.startup_timeout {
                    let missing: Vec<u32> = d.neighbours.difference(&d.seen).copied().collect();
                    break Err(anyhow::anyhow!(
                        "{id}: start-up timed out after {:?}: coordinator {}, neighbours not seen: {missing:?}",
                        opts.startup_timeout,
                        if d.coordinator_seen { "seen" } else { "not seen" }
                    ));
                }
                if finished_at.is_some_and(|t| t.elapsed() > Duration::from_secs(10)) {
                    // Done, and nobody said stop: leave anyway.
                    break Ok(());
                }
                if let (Some(deadline), Some(((k, s), since))) = (opts.step_deadline, d.waiting) {
                    if since.elapsed() > deadline {
                        // The step's deadline: go on with the latest iterates.
                        if let Ok(missing) = d.player.handle_deadline(k, s) {
                            warn!("{id}: tick {k} step {s}: {missing} neighbour iterate(s) missing after {deadline:?}; using the latest received");
                        }
                        d.on_deadline();
                    }
                }
                if ready_token.is_some() && finished_at.is_none() && d.last_activity.elapsed() > opts.idle_timeout {
                    break Err(anyhow::anyhow!("{id}: no message for {:?} while waiting at tick {:?}", opts.idle_timeout, d.player.next_tick()));
                }
            }
            _ = &mut shutdown => break Err(anyhow::anyhow!("{id}: interrupted")),
        }
    };
    // Stop the callbacks before reading the final state.
    drop(subs);
    drop(live_subs);
    let d = driver
        .lock()
        .map_err(|_| anyhow::anyhow!("{id}: state poisoned"))?;
    if d.drops.total() > 0 {
        warn!("{id}: dropped {}", d.drops);
    }
    result?;
    let last_tick = d.player.next_tick().and_then(|k| k.checked_sub(1));
    if d.player.next_tick().is_none() {
        bail!("{id}: stopped in the middle of a tick");
    }
    Ok(PlayerOutcome {
        last_tick,
        drops: d.drops.clone(),
    })
}
