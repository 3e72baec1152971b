//! Why a networked process stopped, as values rather than strings, so that
//! callers and tests can tell the cases apart.

use std::time::Duration;

use nashtrack_core::{CoordinatorError, PlayerId};

impl NetError {
    /// `who` saw `other` announce the fingerprint `theirs` (`None`: one
    /// that does not read) instead of `mine`.
    pub fn mismatch(
        who: String,
        other: String,
        mine: &nashtrack_core::fingerprint::Fingerprint,
        theirs: Option<nashtrack_core::fingerprint::Fingerprint>,
    ) -> NetError {
        NetError::SettingsMismatch {
            who,
            other,
            why: theirs
                .as_ref()
                .map_or("its fingerprint is unreadable".into(), |t| mine.explain(t)),
            mine: mine.key(),
            theirs: theirs.map_or("?".into(), |t| t.key()),
        }
    }
}

/// Why a player or coordinator loop ended early.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// Another process of the run announced other settings (its
    /// fingerprint differs): the run is refused before it starts.
    #[error("{who} refuses to run with {other}: {why} (fingerprints {mine} and {theirs}; start every process with the same run file, flags and game file)")]
    SettingsMismatch {
        /// The process that refuses.
        who: String,
        /// The process it saw.
        other: String,
        /// Which fields differ.
        why: String,
        /// The refusing process's fingerprint.
        mine: String,
        /// The other's fingerprint.
        theirs: String,
    },
    /// A process of an older wire version (its tokens are of that
    /// version) joined the run: it is refused by name.
    #[error("{who} refuses to run with {other}: it speaks wire version 5 or older (its token is {token}), this is version {version}; run every process from the same build")]
    OldProtocol {
        /// The process that refuses.
        who: String,
        /// The process it saw.
        other: String,
        /// Its token's key.
        token: String,
        /// This process's wire version.
        version: u16,
    },
    #[error("{who}: cannot publish: {why}")]
    /// A publication failed.
    Publish {
        /// The process.
        who: String,
        /// Zenoh's error.
        why: String,
    },
    #[error("{player}: cut off from the coordinator at tick {tick:?}; exiting so that a supervisor restarts this player, which then rejoins with its last report")]
    /// A fault-tolerant player was cut off.
    CutOff {
        /// The player.
        player: PlayerId,
        /// The tick it was on.
        tick: Option<u64>,
    },
    #[error("{player}: the coordinator disappeared at tick {tick:?}")]
    /// The coordinator disappeared from a lockstep run.
    CoordinatorGone {
        /// The player.
        player: PlayerId,
        /// The tick it was on.
        tick: Option<u64>,
    },
    #[error("{player}: the coordinator aborted the run: {reason}")]
    /// The coordinator aborted the run.
    Aborted {
        /// The player told.
        player: PlayerId,
        /// The coordinator's reason.
        reason: String,
    },
    /// Start-up did not complete in time.
    #[error("{who}: start-up timed out after {after:?}: {missing}")]
    StartupTimeout {
        /// The process.
        who: String,
        /// How long it waited.
        after: Duration,
        /// Who was missing.
        missing: String,
    },
    /// No message arrived for too long during the run.
    #[error("{player}: no message for {after:?} while waiting at tick {tick:?}")]
    Idle {
        /// The player.
        player: PlayerId,
        /// How long it waited.
        after: Duration,
        /// The tick it was on.
        tick: Option<u64>,
    },
    /// The reports of a tick did not come in time.
    #[error("tick {k} timed out after {after:?}: no report from players {waiting:?}")]
    TickTimeout {
        /// The tick.
        k: u64,
        /// How long the coordinator waited.
        after: Duration,
        /// Players whose reports were missing.
        waiting: Vec<u32>,
    },
    #[error("{player}: stopped in the middle of a tick")]
    /// A player stopped in the middle of a tick.
    MidTick {
        /// The player.
        player: PlayerId,
    },
    /// The process was interrupted (Ctrl-C or SIGTERM).
    #[error("{0}: interrupted")]
    Interrupted(String),
    /// A callback panicked and left the state poisoned.
    #[error("{0}: state poisoned (a callback panicked)")]
    Poisoned(String),
    /// The referee ended the run.
    #[error(transparent)]
    Run(#[from] CoordinatorError),
    /// Zenoh refused an operation (opening a session, declaring, sending).
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// An option that cannot be used (a zenoh config or setting, ids, a
    /// secrets request, credentials), said for people.
    #[error("{0}")]
    Invalid(String),
    /// The system failed a request (a file, a key, the async runtime):
    /// what was asked, then why.
    #[error("{0}")]
    System(String),
}

/// A result of this crate.
pub type NetResult<T> = Result<T, NetError>;

/// `what: why` context on any error, as [`NetError::System`].
pub(crate) trait Context<T> {
    /// With the text `what`.
    fn context(self, what: &str) -> NetResult<T>;
    /// With the text `what()` makes.
    fn with_context(self, what: impl FnOnce() -> String) -> NetResult<T>;
}

impl<T, E: std::fmt::Display> Context<T> for Result<T, E> {
    fn context(self, what: &str) -> NetResult<T> {
        self.map_err(|e| NetError::System(format!("{what}: {e}")))
    }

    fn with_context(self, what: impl FnOnce() -> String) -> NetResult<T> {
        self.map_err(|e| NetError::System(format!("{}: {e}", what())))
    }
}

/// Returns [`NetError::Invalid`] with a formatted text.
macro_rules! bail {
    ($($t:tt)*) => {
        return Err($crate::NetError::Invalid(format!($($t)*)))
    };
}

/// A [`NetError::Invalid`] with a formatted text.
macro_rules! invalid {
    ($($t:tt)*) => {
        $crate::NetError::Invalid(format!($($t)*))
    };
}

pub(crate) use {bail, invalid};
