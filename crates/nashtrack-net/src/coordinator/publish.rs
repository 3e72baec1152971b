//! How the coordinator publishes ticks: the real-time ticker thread, and
//! bursts of puts (a tick's copies for readers of live inputs, a repeat's)
//! sent in shared batches, flushed by one express put.

use std::time::{Duration, Instant};

use nashtrack_core::Tick;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::Wait;

use super::tick_envelope;
use crate::keys::Keys;
use crate::wire;
use crate::zerr;

/// How long before a tick's instant the ticker stops sleeping and spins:
/// a sleeping thread wakes up to ~100 us late on a loaded VM, a spinning
/// one within a microsecond. Costs at most this much CPU per tick.
const SPIN: Duration = Duration::from_micros(150);

/// Sleeps, then spins, until `at`.
pub(super) fn wait_until(at: Instant) {
    let now = Instant::now();
    if at > now + SPIN {
        std::thread::sleep(at - now - SPIN);
    }
    while Instant::now() < at {
        std::hint::spin_loop();
    }
}

/// Starts the real-time ticker thread with a publisher of its own.
pub(super) async fn spawn_ticker(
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

/// A put the way every tick goes: blocking; `express` (flushed at once,
/// a batch of its own) or not (sharing the link's current batch).
pub(super) fn publish_to(
    session: &zenoh::Session,
    key: String,
    bytes: Vec<u8>,
    express: bool,
) -> zenoh::Result<()> {
    session
        .put(key, bytes)
        .congestion_control(CongestionControl::Block)
        .express(express)
        .wait()
}

/// Puts a burst of per-seat messages (a tick's copies for readers of live
/// inputs, a repeat's), none express but the last if `flush`: a host of
/// thousands of readers takes thousands of copies from one callback, and
/// an express put takes a batch of its own, so they filled the link's
/// queue of [`crate::config::TX_QUEUE_BATCHES`] and blocked the callback
/// with the state locked until Zenoh closed every link (docs/reliability.md).
/// Not express, they share batches. An express message is encoded into
/// the link's current batch and moves it out at once, so the express
/// message that ends the burst (the plain tick or `TickTo` that follows it
/// on every host's link, or its own last copy) flushes the copies with it.
pub(super) fn publish_burst(
    session: &zenoh::Session,
    burst: Vec<(String, Vec<u8>)>,
    flush: bool,
) -> zenoh::Result<()> {
    let last = burst.len().saturating_sub(1);
    for (n, (key, bytes)) in burst.into_iter().enumerate() {
        publish_to(session, key, bytes, flush && n == last)?;
    }
    Ok(())
}

/// Publishes tick `t` with its `copies` for readers of live inputs: the
/// copies first, not express, then the plain tick (express, on the tick
/// key every host takes), which flushes each host's link with its copies
/// in it.
pub(super) fn publish_tick(
    publisher: &Publisher<'static>,
    session: &zenoh::Session,
    run: u64,
    t: Tick,
    copies: Vec<(String, Vec<u8>)>,
) -> zenoh::Result<()> {
    publish_burst(session, copies, false)?;
    publisher.put(wire::encode(&tick_envelope(run, t))).wait()
}

/// A tick, its instant, and its copies for players that read live inputs.
pub(super) type Due = (Tick, Instant, Vec<(String, Vec<u8>)>);

/// The real-time ticker: publishes each tick at its instant.
pub(super) fn ticker(
    publisher: Publisher<'static>,
    session: zenoh::Session,
    run: u64,
    ticks: std::sync::mpsc::Receiver<Due>,
) {
    while let Ok((tick, at, with_inputs)) = ticks.recv() {
        wait_until(at);
        if publish_tick(&publisher, &session, run, tick, with_inputs).is_err() {
            return;
        }
    }
}
