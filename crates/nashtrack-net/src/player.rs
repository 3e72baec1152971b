//! One player as a process: drives `nashtrack_core::Player` over Zenoh.

use std::collections::BTreeSet;
use std::future::Future;
use std::time::Duration;

use anyhow::bail;
use nashtrack_core::{PlayerId, RunSpec, Transmit};
use tokio::time::Instant;
use tracing::{debug, info, warn};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};

use crate::counters::{reason, wire_reason, Drops};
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
}

/// How a player process ended.
#[derive(Debug)]
pub struct PlayerOutcome {
    pub last_tick: Option<u64>,
    pub drops: Drops,
}

/// One closed set of events for the player's loop.
enum Event {
    Sample(Sample),
    Timeout,
    Shutdown,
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
    let len = spec.game.shape().len();
    let h = spec.settings.h;
    let ticks = spec.settings.ticks;
    let mut player = spec.player(id);
    let neighbours: BTreeSet<u32> = player.neighbours().map(|j| j.0).collect();

    // Subscribe first, then announce: a peer that sees our liveliness
    // token has also seen these subscriptions (same link, in order).
    let (tx, rx) = flume::bounded::<Sample>(4096);
    let mut subs = Vec::new();
    for key in [keys.tick(), keys.control()]
        .into_iter()
        .chain(neighbours.iter().map(|&j| keys.iterate(j)))
    {
        subs.push(zerr(
            session
                .declare_subscriber(key)
                .with((tx.clone(), rx.clone()))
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
                .with((tx.clone(), rx.clone()))
                .await,
        )?);
    }
    let iterate_pub = zerr(
        session
            .declare_publisher(keys.iterate(id.0))
            .congestion_control(CongestionControl::Block)
            .express(true)
            .await,
    )?;
    let report_pub = zerr(
        session
            .declare_publisher(keys.report(id.0))
            .congestion_control(CongestionControl::Block)
            .express(true)
            .await,
    )?;
    let _alive = zerr(live.declare_token(keys.alive_player(id.0)).await)?;
    info!(
        player = id.0,
        "subscribed; waiting for neighbours {:?} and the coordinator", neighbours
    );

    let mut drops = Drops::default();
    let mut seen: BTreeSet<u32> = BTreeSet::new();
    let mut coordinator_seen = false;
    let mut ready_token = None;
    let mut finished = false;
    let mut deadline = Instant::now() + opts.startup_timeout;
    tokio::pin!(shutdown);

    loop {
        let event = tokio::select! {
            s = rx.recv_async() => match s { Ok(s) => Event::Sample(s), Err(_) => Event::Shutdown },
            _ = tokio::time::sleep_until(deadline) => Event::Timeout,
            _ = &mut shutdown => Event::Shutdown,
        };
        let sample = match event {
            Event::Sample(s) => s,
            Event::Shutdown => bail!("{id}: interrupted"),
            Event::Timeout if finished => break,
            Event::Timeout if ready_token.is_none() => {
                let missing: Vec<u32> = neighbours.difference(&seen).copied().collect();
                bail!(
                    "{id}: start-up timed out after {:?}: coordinator {}, neighbours not seen: {missing:?}",
                    opts.startup_timeout,
                    if coordinator_seen { "seen" } else { "not seen" }
                );
            }
            Event::Timeout => bail!(
                "{id}: no message for {:?} while waiting at tick {:?}",
                opts.idle_timeout,
                player.next_tick()
            ),
        };
        let key = keys.classify(sample.key_expr().as_str());
        match (key, sample.kind()) {
            (Some(Key::AliveCoordinator), SampleKind::Put) => coordinator_seen = true,
            (Some(Key::AliveCoordinator), SampleKind::Delete) => {
                if finished {
                    break;
                }
                bail!(
                    "{id}: the coordinator disappeared at tick {:?}",
                    player.next_tick()
                );
            }
            (Some(Key::AlivePlayer(j)), SampleKind::Put) => {
                seen.insert(j);
            }
            (Some(Key::AlivePlayer(j)), SampleKind::Delete) => {
                seen.remove(&j);
                warn!("{id}: neighbour {j} disappeared");
            }
            (Some(k @ (Key::Tick | Key::Control | Key::Iterate(_))), SampleKind::Put) => {
                let bytes = sample.payload().to_bytes();
                let env = match wire::decode(&bytes, opts.run, len) {
                    Ok(e) => e,
                    Err(e) => {
                        debug!("{id}: dropped: {e}");
                        drops.add(wire_reason(&e));
                        continue;
                    }
                };
                match (k, env) {
                    (
                        Key::Tick,
                        Envelope {
                            sender: COORDINATOR,
                            k,
                            payload: Payload::Tick { t },
                            ..
                        },
                    ) => {
                        // t_k = k h exactly, as the coordinator computes it.
                        if t.to_bits() != (k as f64 * h).to_bits() {
                            drops.add("bad tick time");
                        } else if let Err(r) = player.handle_tick(k, t) {
                            drops.add(reason(&r));
                        } else {
                            deadline = Instant::now() + opts.idle_timeout;
                        }
                    }
                    (
                        Key::Control,
                        Envelope {
                            sender: COORDINATOR,
                            payload: Payload::Stop { ok, reason },
                            ..
                        },
                    ) => {
                        if ok {
                            break;
                        }
                        bail!("{id}: the coordinator aborted the run: {reason}");
                    }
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
                            drops.add("spoofed sender");
                        } else if let Err(r) = player.handle_iterate(PlayerId(j), k, s, &x) {
                            drops.add(reason(&r));
                        } else {
                            deadline = Instant::now() + opts.idle_timeout;
                        }
                    }
                    _ => drops.add("unexpected payload"),
                }
            }
            _ => drops.add("unexpected key"),
        }

        if ready_token.is_none() && coordinator_seen && neighbours.is_subset(&seen) {
            ready_token = Some(zerr(live.declare_token(keys.ready_player(id.0)).await)?);
            deadline = Instant::now() + opts.idle_timeout;
            info!("{id}: ready");
        }

        while let Some(t) = player.poll_transmit() {
            let (publisher, env) = match t {
                Transmit::Iterate { k, s, x } => (
                    &iterate_pub,
                    Envelope {
                        version: VERSION,
                        run: opts.run,
                        sender: id.0,
                        k,
                        s,
                        payload: Payload::Iterate { x: x.to_vec() },
                    },
                ),
                Transmit::Report { k, x } => {
                    let payload = Payload::Report {
                        x: x.to_vec(),
                        dropped: drops.total(),
                    };
                    (
                        &report_pub,
                        Envelope {
                            version: VERSION,
                            run: opts.run,
                            sender: id.0,
                            k,
                            s: 0,
                            payload,
                        },
                    )
                }
                Transmit::Diverged { k, s } => (
                    &report_pub,
                    Envelope {
                        version: VERSION,
                        run: opts.run,
                        sender: id.0,
                        k,
                        s,
                        payload: Payload::Diverged,
                    },
                ),
            };
            zerr(publisher.put(wire::encode(&env)).await)?;
        }
        if !finished && player.next_tick() == Some(ticks + 1) {
            // Done; linger until the coordinator says stop (or leaves).
            finished = true;
            deadline = Instant::now() + opts.idle_timeout.min(Duration::from_secs(10));
        }
    }
    drop(subs);
    drop(live_subs);
    if drops.total() > 0 {
        warn!("{id}: dropped {drops}");
    }
    let last_tick = player.next_tick().and_then(|k| k.checked_sub(1));
    Ok(PlayerOutcome { last_tick, drops })
}
