//! SIGINT and SIGTERM for the offline commands that run long (`sim`,
//! `trials`): a flag they read between units of work, so that what is
//! done when a signal comes is written out whole before they stop.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Context;

/// A flag that turns true at the first SIGINT or SIGTERM, once `say` is on
/// stderr. The handlers are in place when this returns: a signal at any
/// later moment sets the flag instead of killing the process.
pub fn flag(say: &'static str) -> anyhow::Result<Arc<AtomicBool>> {
    use tokio::signal::unix::{signal, SignalKind};
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the signal handler")?;
    let (mut int, mut term) = rt
        .block_on(async {
            Ok::<_, std::io::Error>((
                signal(SignalKind::interrupt())?,
                signal(SignalKind::terminate())?,
            ))
        })
        .context("cannot handle SIGINT and SIGTERM")?;
    let stop = Arc::new(AtomicBool::new(false));
    let set = stop.clone();
    std::thread::spawn(move || {
        rt.block_on(async {
            tokio::select! {
                _ = int.recv() => {}
                _ = term.recv() => {}
            }
        });
        eprintln!("{say}");
        set.store(true, Ordering::Relaxed);
    });
    Ok(stop)
}
