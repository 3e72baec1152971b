//! SIGINT and SIGTERM for the offline commands that run long (`sim`,
//! `trials`): a flag they read between units of work, so that what is
//! done when a signal comes is written out whole before they stop.

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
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
        let first = rt.block_on(next(&mut int, &mut term));
        RECEIVED.store(first, Ordering::Relaxed);
        eprintln!("{say}");
        set.store(true, Ordering::Relaxed);
        // A second signal ends the process at once, as the user insists.
        let second = rt.block_on(next(&mut int, &mut term));
        eprintln!("interrupted again: stopping at once");
        std::process::exit(128 + second);
    });
    Ok(stop)
}

/// The signal that raised a [`flag`], if one did.
static RECEIVED: AtomicI32 = AtomicI32::new(0);

/// The next SIGINT or SIGTERM: its number.
async fn next(
    int: &mut tokio::signal::unix::Signal,
    term: &mut tokio::signal::unix::Signal,
) -> i32 {
    tokio::select! {
        _ = int.recv() => libc::SIGINT,
        _ = term.recv() => libc::SIGTERM,
    }
}

/// The exit code of a command a signal stopped, as a shell gives one that
/// the signal killed: 128 + its number (130 for SIGINT, 143 for SIGTERM);
/// `None` if no signal came.
pub fn exit_code() -> Option<u8> {
    match RECEIVED.load(Ordering::Relaxed) {
        0 => None,
        n => u8::try_from(128 + n).ok(),
    }
}
