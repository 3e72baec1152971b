//! Whole networked processes in one call: what the `nashtrack` binary's
//! `player` and `coordinator` subcommands do, for a program of your own
//! with a game or predictor of its own (docs/extending.md). The same
//! runtime layout, session settings, start-up handshake, fingerprints and
//! fault handling as `nashtrack` itself.

use std::future::Future;
use std::time::Duration;

use nashtrack_core::{PlayerId, PlayerSpec, Row, RunSpec};

use crate::coordinator::{run_coordinator, CoordinatorOptions, CoordinatorOutcome};
use crate::player::{run_host, PlayerOptions, PlayerOutcome};
use crate::ZenohOptions;

/// zenoh::open panics on a current-thread runtime, so every networked
/// command runs on a small multi-threaded one.
///
/// Zenoh's own thread layout ([`crate::ZENOH_RUNTIME`] and its host and
/// router variants, [`zenoh_layout`]) is read from the `ZENOH_RUNTIME`
/// environment variable when its first runtime starts: a program puts it
/// there itself, in its `main` before any thread starts (the `nashtrack`
/// binary does, unless the user set one). This library never changes the
/// environment: a process with other threads (Python's) cannot do so
/// soundly.
pub fn runtime() -> crate::NetResult<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .map_err(|e| crate::error::invalid!("cannot start the async runtime: {e}"))
}

/// The `ZENOH_RUNTIME` layout of a process that hosts `seats` players: a
/// player process's ([`crate::ZENOH_RUNTIME`]) for one, a host's
/// ([`crate::ZENOH_RUNTIME_HOST`]) for more.
pub fn zenoh_layout(seats: usize) -> &'static str {
    match seats {
        1 => crate::ZENOH_RUNTIME,
        _ => crate::ZENOH_RUNTIME_HOST,
    }
}

/// Runs `seats` (players of one run, from [`RunSpec::player_spec`] or
/// [`RunSpec::host_specs`]) in this process over one session until the
/// run ends or a future of `stop` resolves: what `nashtrack player`,
/// `nashtrack host` and the Python package's `run_player` all do. The
/// session is opened on the runtime's worker while this thread watches
/// `stop` (Zenoh's `open` may block its thread while it connects), so a
/// stop during the opening ends the call at once.
pub fn host<F: Future<Output = ()>>(
    seats: Vec<PlayerSpec>,
    zenoh: &ZenohOptions,
    opts: &PlayerOptions,
    stop: impl Fn() -> F,
) -> crate::NetResult<Vec<PlayerOutcome>> {
    let rt = runtime()?;
    let zenoh = zenoh.clone();
    let opening = rt.spawn(async move { crate::open(&zenoh).await });
    let session = rt.block_on(async {
        tokio::select! {
            s = opening => Some(s),
            () = stop() => None,
        }
    });
    let session = match session {
        Some(Ok(s)) => s?,
        Some(Err(e)) => crate::error::bail!("cannot open the session: {e}"),
        None => {
            rt.shutdown_background();
            crate::error::bail!("interrupted while opening the session");
        }
    };
    rt.block_on(async {
        let result = run_host(&session, seats, opts, stop()).await;
        let _ = session.close().await;
        result
    })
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
/// Ends early on Ctrl-C or SIGTERM. Put [`crate::ZENOH_RUNTIME`] in the
/// environment first ([`runtime`]).
pub fn player(
    spec: &RunSpec,
    id: PlayerId,
    zenoh: &ZenohOptions,
    opts: &PlayerOptions,
) -> crate::NetResult<PlayerOutcome> {
    let seat = spec
        .player_spec(id)
        .map_err(|e| crate::error::invalid!("{e}"))?;
    host(vec![seat], zenoh, opts, shutdown_signal)?
        .pop()
        .ok_or_else(|| crate::error::invalid!("{id}: the host returned no outcome"))
}

/// Runs the coordinator of `spec` in this process, handing every row to
/// `observer`. Put [`crate::ZENOH_RUNTIME`] in the environment first
/// ([`runtime`]).
pub fn coordinator(
    spec: &RunSpec,
    zenoh: &ZenohOptions,
    opts: &CoordinatorOptions,
    observer: &mut dyn FnMut(&Row),
) -> crate::NetResult<CoordinatorOutcome> {
    runtime()?.block_on(async {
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
