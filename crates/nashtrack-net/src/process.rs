//! Whole networked processes in one call: what the `nashtrack` binary's
//! `player` and `coordinator` subcommands do, for a program of your own
//! with a game or predictor of its own (docs/extending.md). The same
//! runtime layout, session settings, start-up handshake, fingerprints and
//! fault handling as `nashtrack` itself.

use std::time::Duration;

use nashtrack_core::{PlayerId, Row, RunSpec};

use crate::coordinator::{run_coordinator, CoordinatorOptions, CoordinatorOutcome};
use crate::player::{run_player, PlayerOptions, PlayerOutcome};
use crate::ZenohOptions;

/// zenoh::open panics on a current-thread runtime, so every networked
/// command runs on a small multi-threaded one. `zenoh_runtime` is Zenoh's
/// own thread layout for a process that opens a session
/// ([`crate::ZENOH_RUNTIME`] or its router variant), used unless
/// the user sets `ZENOH_RUNTIME`; `launch` opens none and passes `None`, so
/// that its children each pick their own.
pub fn runtime(zenoh_runtime: Option<&str>) -> crate::NetResult<tokio::runtime::Runtime> {
    if let (None, Some(layout)) = (std::env::var_os("ZENOH_RUNTIME"), zenoh_runtime) {
        // Zenoh reads this lazily, when its first runtime starts, which is
        // after this point; the process has no other thread yet.
        std::env::set_var("ZENOH_RUNTIME", layout);
    }
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .map_err(|e| crate::error::invalid!("cannot start the async runtime: {e}"))
}

/// Resolves on Ctrl-C or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = tokio::signal::ctrl_c();
    #[cfg(unix)]
    {
        let mut term =
            match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                Ok(s) => s,
                Err(_) => {
                    let _ = ctrl_c.await;
                    return;
                }
            };
        tokio::select! {
            _ = ctrl_c => {},
            _ = term.recv() => {},
        }
    }
    #[cfg(not(unix))]
    {
        let _ = ctrl_c.await;
    }
}

/// Runs player `id` of `spec` to the end of the run in this process: opens
/// the session, keeps only the player's own cost, and closes the session.
/// Ends early on Ctrl-C or SIGTERM.
pub fn player(
    spec: &RunSpec,
    id: PlayerId,
    zenoh: &ZenohOptions,
    opts: &PlayerOptions,
) -> crate::NetResult<PlayerOutcome> {
    let Some(player) = spec.player_spec(id) else {
        crate::error::bail!(
            "invalid `id`: must be in 0..{}, got {}",
            spec.settings().players,
            id.0
        );
    };
    runtime(Some(crate::ZENOH_RUNTIME))?.block_on(async {
        let session = crate::open(zenoh).await?;
        let result = run_player(&session, player, opts, shutdown_signal()).await;
        let _ = session.close().await;
        result
    })
}

/// Runs the coordinator of `spec` in this process, handing every row to
/// `observer`.
pub fn coordinator(
    spec: &RunSpec,
    zenoh: &ZenohOptions,
    opts: &CoordinatorOptions,
    observer: &mut dyn FnMut(&Row),
) -> crate::NetResult<CoordinatorOutcome> {
    runtime(Some(crate::ZENOH_RUNTIME))?.block_on(async {
        let session = crate::open(zenoh).await?;
        let result = run_coordinator(&session, spec, opts, observer, shutdown_signal()).await;
        let _ = session.close().await;
        result
    })
}

impl ZenohOptions {
    /// A peer listening on `listen` and connecting to `connect`, as
    /// `nashtrack launch` starts its children (TCP on one machine).
    pub fn peer(listen: &str, connect: &[String], startup_timeout: Duration) -> ZenohOptions {
        ZenohOptions {
            listen: vec![listen.to_string()],
            connect: connect.to_vec(),
            connect_timeout_ms: Some(startup_timeout.as_millis() as u64),
            ..ZenohOptions::default()
        }
    }
}

impl PlayerOptions {
    /// Player options for run `run`.
    pub fn new(run: u64) -> PlayerOptions {
        PlayerOptions { run }
    }
}

impl CoordinatorOptions {
    /// Coordinator options for run `run`: rows without strategies.
    pub fn new(run: u64) -> CoordinatorOptions {
        CoordinatorOptions {
            run,
            trace_strategies: false,
        }
    }
}
