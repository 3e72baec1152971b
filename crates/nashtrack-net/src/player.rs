//! One player as a process: drives `nashtrack_core::Player` over Zenoh.
//!
//! The data path runs inside Zenoh's subscriber callbacks: a sample is
//! decoded, handed to the state machine and whatever it returns is
//! published before the callback returns, with no hop through another
//! thread. Everything slow or rare (declaring the ready token, timeouts,
//! shutdown, the end of the run) goes to a small supervisor task as a
//! `Control` event, handled by one `match`.

use nashtrack_core::fingerprint::Fingerprint;
use std::collections::BTreeSet;
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nashtrack_core::{Leave, Player, PlayerEvent, PlayerId, RunSpec, Transmit};
use tokio::sync::mpsc;
use tracing::{debug, info, warn};
use zenoh::pubsub::Publisher;
use zenoh::sample::{Sample, SampleKind};
use zenoh::Wait;

use crate::counters::{wire_reason, Drops};
use crate::keys::{Key, Keys};
use crate::wire::{self, Envelope, Payload, COORDINATOR, VERSION};
use crate::{zerr, NetError};

/// Timeouts and identity of a player process.
#[derive(Clone, Debug)]
pub struct PlayerOptions {
    /// The run id (every key is under it).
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
    /// The last tick the player reported, if any.
    pub last_tick: Option<u64>,
    /// What it dropped, by reason.
    pub drops: Drops,
}

/// What the data path tells the supervisor. The decisions behind them
/// are the core's ([`nashtrack_core::PlayerEvent`]).
#[derive(Debug)]
enum Control {
    /// Neighbours and coordinator seen: declare the ready token.
    Ready,
    /// The last tick is reported.
    Finished,
    /// The core says leave, for this reason.
    Leave(Leave),
    /// A publication failed.
    Failed(NetError),
}

/// The player's state, shared by the subscriber callbacks.
/// How long a player that refuses other settings stays visible before it
/// exits.
const MISMATCH_GRACE: Duration = Duration::from_secs(2);

struct Driver {
    id: PlayerId,
    keys: Keys,
    /// What the coordinator's token must carry.
    fingerprint: Fingerprint,
    run: u64,
    len: usize,
    player: Player,
    neighbours: BTreeSet<u32>,
    seen: BTreeSet<u32>,
    coordinator_seen: bool,
    ready: bool,
    stopped: bool,
    drops: Drops,
    last_activity: Instant,
    /// The epoch of the clock the core is given.
    epoch: Instant,
    iterate_pub: Publisher<'static>,
    report_pub: Publisher<'static>,
    control: mpsc::UnboundedSender<Control>,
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
            (Some(k @ (Key::AliveCoordinator | Key::AlivePlayer(_))), SampleKind::Put)
                if self
                    .keys
                    .foreign_fingerprint(sample.key_expr().as_str(), &self.fingerprint)
                    .is_some() =>
            {
                let theirs = self.keys.fingerprint_of(sample.key_expr().as_str());
                self.stopped = true;
                let other = match k {
                    Key::AlivePlayer(j) => format!("player {j}"),
                    _ => "the coordinator".into(),
                };
                let e = NetError::mismatch(self.id.to_string(), other, &self.fingerprint, theirs);
                let _ = self.control.send(Control::Failed(e));
                return;
            }
            (Some(Key::AliveCoordinator), SampleKind::Put) => self.coordinator_seen = true,
            (Some(Key::AliveCoordinator), SampleKind::Delete) => {
                self.player.handle_coordinator_lost()
            }
            (Some(Key::AlivePlayer(j)), SampleKind::Put) => {
                self.seen.insert(j);
            }
            (Some(Key::AlivePlayer(j)), SampleKind::Delete) => {
                self.seen.remove(&j);
                let _ = self.player.handle_peer_lost(PlayerId(j));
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

    /// Publishes what the state machine produced and passes on what
    /// happened to it.
    fn advance(&mut self) {
        if let Err(e) = self.flush() {
            self.stop(Control::Failed(NetError::Publish {
                who: format!("{}", self.id),
                why: e.to_string(),
            }));
        }
        let id = self.id;
        while let Some(e) = self.player.poll_event() {
            match e {
                PlayerEvent::DeadlinePassed { k, s, missing } => warn!(
                    "{id}: tick {k} step {s}: {missing} neighbour iterate(s) missing at the deadline; using the latest received"
                ),
                PlayerEvent::CaughtUp { k } => warn!("{id}: the run is at tick {k}; caught up"),
                PlayerEvent::Rejoined { k } => info!("{id}: rejoined the run at tick {k}"),
                // Neighbours leave at the end of a run: that is no news.
                PlayerEvent::NeighbourLost { j } if self.player.finished() => {
                    debug!("{id}: neighbour {j} left")
                }
                PlayerEvent::NeighbourLost { j } => warn!("{id}: neighbour {j} disappeared"),
                PlayerEvent::Finished => {
                    let _ = self.control.send(Control::Finished);
                }
                PlayerEvent::Leave(why) => self.stop(Control::Leave(why)),
            }
        }
    }

    /// The supervisor's clock tick: the core decides whether a step's
    /// deadline has passed.
    fn on_timer(&mut self) {
        if self.stopped {
            return;
        }
        self.player.handle_timeout(self.epoch.elapsed());
        self.advance();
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
                self.player.handle_tick(k, t).map_err(|r| r.reason())
            }
            (
                Key::Control,
                Envelope {
                    sender: COORDINATOR,
                    k,
                    payload: Payload::Stop { ok, reason },
                    ..
                },
            ) => self
                .player
                .handle_stop(k, ok, &reason)
                .map_err(|r| r.reason()),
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
            ) if i == self.id.0 => self.player.rejoin(k, &x).map_err(|r| r.reason()),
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
    let player = spec.player(id).fault_tolerant(opts.step_deadline);
    let neighbours: BTreeSet<u32> = player.neighbours().map(|j| j.0).collect();
    let iterate_pub = zerr(crate::publisher(session, keys.iterate(id.0)).await)?;
    let report_pub = zerr(crate::publisher(session, keys.report(id.0)).await)?;
    let (control_tx, mut control) = mpsc::unbounded_channel();
    let fingerprint = Fingerprint::of_spec(spec);
    let driver = Arc::new(Mutex::new(Driver {
        id,
        fingerprint: fingerprint.clone(),
        keys: keys.clone(),
        run: opts.run,
        len: spec.game.shape().len(),
        player,
        neighbours: neighbours.clone(),
        seen: BTreeSet::new(),
        coordinator_seen: false,
        ready: false,
        stopped: false,
        drops: Drops::default(),
        last_activity: Instant::now(),
        epoch: Instant::now(),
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
    for key in std::iter::once(keys.alive_coordinator_any())
        .chain(neighbours.iter().map(|&j| keys.alive_player_any(j)))
    {
        live_subs.push(zerr(
            live.declare_subscriber(key)
                .history(true)
                .callback(callback(&driver))
                .await,
        )?);
    }
    let _alive = zerr(
        live.declare_token(keys.alive_player(id.0, &fingerprint.key()))
            .await,
    )?;
    info!("{id}: subscribed; waiting for neighbours {neighbours:?} and the coordinator");

    let started = Instant::now();
    let mut ready_token = None;
    let mut finished_at: Option<Instant> = None;
    let mut check = tokio::time::interval(Duration::from_millis(50));
    tokio::pin!(shutdown);
    let poisoned = || NetError::Poisoned(id.to_string());
    let result: Result<(), NetError> = loop {
        tokio::select! {
            c = control.recv() => match c {
                Some(Control::Ready) => {
                    ready_token = Some(zerr(live.declare_token(keys.ready_player(id.0, &fingerprint.key())).await)?);
                    info!("{id}: ready");
                }
                Some(Control::Finished) => finished_at = Some(Instant::now()),
                Some(Control::Leave(Leave::Done)) | None => break Ok(()),
                Some(Control::Leave(Leave::Aborted { reason })) => {
                    break Err(NetError::Aborted { player: id, reason })
                }
                Some(Control::Leave(Leave::CoordinatorGone { tick })) => {
                    break Err(NetError::CoordinatorGone { player: id, tick })
                }
                Some(Control::Leave(Leave::CutOff { tick })) => {
                    break Err(NetError::CutOff { player: id, tick })
                }
                Some(Control::Failed(e @ NetError::SettingsMismatch { .. })) => {
                    // Keep this process's tokens up a moment, so that the
                    // coordinator sees the mismatch too and says so.
                    tokio::time::sleep(MISMATCH_GRACE).await;
                    break Err(e);
                }
                Some(Control::Failed(e)) => break Err(e),
            },
            _ = check.tick() => {
                let mut d = driver.lock().map_err(|_| poisoned())?;
                if ready_token.is_none() && started.elapsed() > opts.startup_timeout {
                    let missing: Vec<u32> = d.neighbours.difference(&d.seen).copied().collect();
                    break Err(NetError::StartupTimeout {
                        who: id.to_string(),
                        after: opts.startup_timeout,
                        missing: format!(
                            "coordinator {}, neighbours not seen: {missing:?}",
                            if d.coordinator_seen { "seen" } else { "not seen" }
                        ),
                    });
                }
                if finished_at.is_some_and(|t| t.elapsed() > Duration::from_secs(10)) {
                    // Done, and nobody said stop: leave anyway.
                    break Ok(());
                }
                d.on_timer();
                if ready_token.is_some() && finished_at.is_none() && d.last_activity.elapsed() > opts.idle_timeout {
                    break Err(NetError::Idle { player: id, after: opts.idle_timeout, tick: d.player.next_tick() });
                }
            }
            _ = &mut shutdown => break Err(NetError::Interrupted(id.to_string())),
        }
    };
    // Stop the callbacks before reading the final state.
    drop(subs);
    drop(live_subs);
    let d = driver.lock().map_err(|_| poisoned())?;
    if d.drops.total() > 0 {
        warn!("{id}: dropped {}", d.drops);
    }
    result?;
    let last_tick = d.player.next_tick().and_then(|k| k.checked_sub(1));
    if d.player.next_tick().is_none() {
        return Err(NetError::MidTick { player: id }.into());
    }
    Ok(PlayerOutcome {
        last_tick,
        drops: d.drops.clone(),
    })
}
