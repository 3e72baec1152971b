//! The Zenoh transport of nashtrack: the only crate that knows Zenoh, key
//! expressions and bincode.
//!
//! # Layout
//!
//! - [`wire`]: the versioned, bounded bincode envelope.
//! - [`keys`]: the key expressions of a run (docs/protocol.md).
//! - [`config`]: zenoh session configuration from the command line.
//! - [`player`]: a player process's loop around `nashtrack_core::Player`.
//! - [`coordinator`]: the coordinator process's loop around
//!   `nashtrack_core::Coordinator`.
//! - [`security`]: per-run credentials and the access-control rules.
//!
//! Each loop takes an open session and a shutdown future from its caller
//! and turns every input (a sample, a timer, a shutdown) into one event
//! handled by one `match`; the algorithm itself lives in the core.

pub mod config;
pub mod coordinator;
pub mod counters;
pub mod keys;
pub mod player;
pub mod security;
pub mod wire;

pub use config::ZenohOptions;

/// `anyhow` for zenoh's boxed errors.
pub fn zerr<T>(r: zenoh::Result<T>) -> anyhow::Result<T> {
    r.map_err(|e| anyhow::anyhow!("zenoh: {e}"))
}

/// Opens a zenoh session (requires a multi-threaded tokio runtime).
pub async fn open(opts: &ZenohOptions) -> anyhow::Result<zenoh::Session> {
    zerr(zenoh::open(opts.build()?).await)
}

/// The `ZENOH_RUNTIME` setting nashtrack's processes use unless the user
/// sets their own: the receive, accept and network runtimes handed over to
/// one application worker, so a sample goes from the socket through our
/// callback to the next publication on one thread. Transmission keeps its
/// own runtime: a callback blocks in `put().wait()` until the message is
/// queued, and with TX on the same single thread that wait never ends
/// (seen in client mode through a router).
pub const ZENOH_RUNTIME: &str =
    "(rx: (handover: app), acc: (handover: app), net: (handover: app), app: (worker_threads: 1))";
