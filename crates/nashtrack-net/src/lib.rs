//! The Zenoh transport of nashtrack: the only crate that knows Zenoh, key
//! expressions and bincode.
//!
//! # Layout
//!
//! - [`wire`]: the versioned, bounded bincode envelope.
//! - [`keys`]: the key expressions of a run (docs/protocol.md).
//! - [`config`]: zenoh session configuration from the command line.
//! - [`player`]: a player process's driver of
//!   `nashtrack_core::session::HostSession`.
//! - [`coordinator`]: the coordinator process's driver of
//!   `nashtrack_core::session::CoordinatorSession`.
//! - [`observer`]: a passive watcher of a run (`nashtrack watch`).
//! - [`security`]: per-run credentials and the access-control rules.
//! - [`process`]: a whole player or coordinator process in one call, for
//!   programs with a game or predictor of their own.
//!
//! Each loop takes an open session and a shutdown future from its caller.
//! Samples are handled in Zenoh's subscriber callbacks (decode, hand to the
//! core, publish what it returns); timers, rare events and the shutdown go
//! to a supervisor task as one `Control` event handled by one `match`. The
//! algorithm itself lives in the core.

#![warn(missing_docs)]

pub mod config;
pub mod coordinator;
pub mod counters;
pub mod error;
pub mod keys;
pub mod observer;
pub mod player;
pub mod process;
pub mod security;
pub mod wire;

pub use config::{TlsFiles, ZenohOptions};
pub use error::{NetError, NetResult};

/// Zenoh's boxed errors as [`NetError::Zenoh`], said for people.
pub fn zerr<T>(r: zenoh::Result<T>) -> NetResult<T> {
    r.map_err(|e| NetError::Zenoh(config::for_people(&e)))
}

/// Opens a zenoh session (requires a multi-threaded tokio runtime).
pub async fn open(opts: &ZenohOptions) -> crate::NetResult<zenoh::Session> {
    zerr(zenoh::open(opts.build()?).await)
}

/// Declares a publisher the way every nashtrack message is sent:
/// `CongestionControl::Block` and `express` (no batching delay). Block,
/// never Drop: Drop silently loses messages whenever a queue stays full for
/// a millisecond, which on a loaded 2-core machine turned healthy
/// fault-tolerant runs into chains of step deadlines. A crashed process
/// closes its TCP link, so Block does not stall on it; a silent partition
/// can stall senders until the lease expires (docs/reliability.md).
pub fn publisher(
    session: &zenoh::Session,
    key: String,
) -> zenoh::pubsub::PublisherBuilder<'_, 'static> {
    session
        .declare_publisher(key)
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .express(true)
}

/// The `ZENOH_RUNTIME` setting nashtrack's processes use unless the user
/// sets their own: Zenoh's receive, accept, network and transmit runtimes
/// handed over to one application worker, so a sample goes from the socket
/// through our callback to the next publication and out to the socket on
/// one thread, with no hand-off between threads (+20-30 % lockstep ticks/s
/// here against a transmit thread of its own; docs/benchmarks.md). A
/// callback's `put().wait()` only queues the message; it would wait for
/// the transmitting thread, i.e. for itself, only if the link's queue were
/// full, which [`config::TX_QUEUE_BATCHES`] rules out for what a callback
/// sends.
pub const ZENOH_RUNTIME: &str = "(rx: (handover: app), acc: (handover: app), net: (handover: app), tx: (handover: app), app: (worker_threads: 1))";

/// The `ZENOH_RUNTIME` of `nashtrack host`: receiving and transmission
/// each keep a runtime of their own. A host answers one tick with a report
/// per player (250 players of N = 1,000: 4 MB) from inside one callback,
/// far more than a link's queue holds, so the callback waits on a full
/// queue. With transmission on the callback's thread the queue could never
/// drain; with receiving handed over to the application's one worker (as
/// up to session 13) a host still stalled under that wait, 5 s later Zenoh
/// closed the link ("Unable to push non droppable network message") and
/// `launch --players 2000 --hosts 8` failed before tick 1. With receiving
/// on its own runtime it runs (docs/benchmarks.md, "Flow control").
pub const ZENOH_RUNTIME_HOST: &str =
    "(acc: (handover: app), net: (handover: app), app: (worker_threads: 1))";

/// The `ZENOH_RUNTIME` of `nashtrack router`: the host's. A router forwards
/// every client's messages from inside its receive tasks and blocks while
/// a destination's queue is full (N reports converge on the coordinator's
/// one link). With every link's receiving and accepting on the
/// application's one worker a blocked forward stalled the router until
/// Zenoh closed a link (moving accepting off it was enough), which
/// failed N = 1,000 on 4 hosts through a router before tick 1; with
/// receiving and transmission on runtimes of their own it runs
/// (docs/benchmarks.md, "Flow control").
pub const ZENOH_RUNTIME_ROUTER: &str = ZENOH_RUNTIME_HOST;
