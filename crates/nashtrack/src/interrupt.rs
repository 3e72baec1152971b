//! SIGINT and SIGTERM for the commands that run long (`sim`, `trials`,
//! `launch`, `theory`, `plot`): a flag they read between units of work, so that what is
//! done when a signal comes is written out whole before they stop.
//!
//! A unit of work can be long and cannot look at the flag: validating a
//! game (thousands of sets checked at every tick of the run, 10^5
//! players' costs), building a referee, one tick of a referee over
//! thousands of constraints. So the handler does not rely on the command
//! alone: [`GRACE`] after the signal, if the process is still running, it
//! asks the command's last words ([`on_stuck`]) and ends the process with
//! them (exit code 128 + the signal's number, as every interrupted
//! command: 130 after SIGINT, 143 after SIGTERM). The last words see
//! the outputs whole (they take the same lock as the writer of a row), or
//! say that the command is finishing on its own. Until a command says
//! otherwise, a stuck process ends with [`BEFORE_THE_RUN`].

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;

use anyhow::Context;

/// How long a signalled process may take to stop on its own before it is
/// ended with its last words: long enough for a tick of an ordinary run
/// to end and its row to be written, short enough to feel prompt.
pub const GRACE: Duration = Duration::from_millis(500);

/// The last words of a process stuck before anything was written.
pub const BEFORE_THE_RUN: &str = "interrupted before the run began: nothing was written";

/// What a stuck process says as it ends (`Some`), or `None` when it is
/// finishing on its own and must be left to.
type LastWords = Box<dyn FnMut() -> Option<String> + Send>;

static LAST_WORDS: Mutex<Option<LastWords>> = Mutex::new(None);

/// What the handler says at the first signal.
static SAY: Mutex<&str> = Mutex::new("interrupted");

/// The flag, once the handlers are in place.
static STOP: OnceLock<Arc<AtomicBool>> = OnceLock::new();

/// A flag that turns true at the first SIGINT or SIGTERM, once `say` is on
/// stderr. The handlers are in place when this returns: a signal at any
/// later moment sets the flag instead of killing the process, and a
/// process that has not stopped [`GRACE`] later (or at a second signal)
/// ends with its last words ([`on_stuck`]). A later call changes `say`
/// and returns the same flag.
pub fn flag(say: &'static str) -> anyhow::Result<Arc<AtomicBool>> {
    *SAY.lock().unwrap_or_else(|e| e.into_inner()) = say;
    if let Some(stop) = STOP.get() {
        return Ok(stop.clone());
    }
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
    let stop = STOP
        .get_or_init(|| Arc::new(AtomicBool::new(false)))
        .clone();
    let set = stop.clone();
    std::thread::spawn(move || {
        let first = rt.block_on(next(&mut int, &mut term));
        RECEIVED.store(first, Ordering::Relaxed);
        if !set.swap(true, Ordering::Relaxed) {
            eprintln!("{}", SAY.lock().unwrap_or_else(|e| e.into_inner()));
        }
        // The grace, cut short by a second signal.
        let second = rt.block_on(async {
            tokio::select! {
                _ = tokio::time::sleep(GRACE) => None,
                s = next(&mut int, &mut term) => Some(s),
            }
        });
        let said = {
            let mut words = LAST_WORDS.lock().unwrap_or_else(|e| e.into_inner());
            match words.as_mut() {
                Some(f) => f(),
                None => Some(BEFORE_THE_RUN.to_string()),
            }
        };
        if let Some(said) = said {
            eprintln!("error: {said}");
            std::process::exit(128 + first);
        }
        // The command stops on its own; a second signal ends it at once,
        // as the user insists.
        let second = match second {
            Some(s) => s,
            None => rt.block_on(next(&mut int, &mut term)),
        };
        eprintln!("interrupted again: stopping at once");
        std::process::exit(128 + second);
    });
    Ok(stop)
}

/// Sets what the process says as it ends when a signal's grace is over
/// and it has not stopped: `Some(words)` ends it with them, `None` leaves
/// it to finish (a command that handles the signal itself from now on,
/// or one past its last unit of work). The handler calls `f` holding a
/// lock of its own only: `f` takes the locks of the outputs it reports on.
pub fn on_stuck(f: impl FnMut() -> Option<String> + Send + 'static) {
    *LAST_WORDS.lock().unwrap_or_else(|e| e.into_inner()) = Some(Box::new(f));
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
