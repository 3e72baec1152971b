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
        who: String,
        other: String,
        why: String,
        mine: String,
        theirs: String,
    },
    #[error("{who}: cannot publish: {why}")]
    Publish { who: String, why: String },
    #[error("{player}: cut off from the coordinator at tick {tick:?}; exiting so that a supervisor restarts this player, which then rejoins with its last report")]
    CutOff { player: PlayerId, tick: Option<u64> },
    #[error("{player}: the coordinator disappeared at tick {tick:?}")]
    CoordinatorGone { player: PlayerId, tick: Option<u64> },
    #[error("{player}: the coordinator aborted the run: {reason}")]
    Aborted { player: PlayerId, reason: String },
    #[error("{who}: start-up timed out after {after:?}: {missing}")]
    StartupTimeout {
        who: String,
        after: Duration,
        missing: String,
    },
    #[error("{player}: no message for {after:?} while waiting at tick {tick:?}")]
    Idle {
        player: PlayerId,
        after: Duration,
        tick: Option<u64>,
    },
    #[error("tick {k} timed out after {after:?}: no report from players {waiting:?}")]
    TickTimeout {
        k: u64,
        after: Duration,
        waiting: Vec<u32>,
    },
    #[error("{player}: stopped in the middle of a tick")]
    MidTick { player: PlayerId },
    #[error("{0}: interrupted")]
    Interrupted(String),
    #[error("{0}: state poisoned (a callback panicked)")]
    Poisoned(String),
    #[error(transparent)]
    Run(#[from] CoordinatorError),
}
