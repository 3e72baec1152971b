//! Why a player drops an input.

use crate::drops::DropReason;
use crate::ids::PlayerId;

/// Why an input was dropped. Each one is an expected event: counted by
/// the driver, never a panic, never a change of state.
///
/// Every value in an input may come from a hostile sender (an
/// unauthenticated run's bus is open to anyone who knows its id), so
/// nothing is computed from `k`, `s`, a sender or a length before it has
/// been checked against the run's bounds, and the arithmetic that follows
/// is checked: a value at the edge of its type is refused, never wrapped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejected {
    /// The sender is not a neighbour of this player.
    #[error("sender {0} is not a neighbour")]
    NotNeighbour(PlayerId),
    /// The sender is no player of this run.
    #[error("sender {0} is not a player of this run")]
    UnknownSender(PlayerId),
    #[error("expected {expected} entries, got {got}")]
    /// The vector has the wrong number of entries.
    WrongDimension {
        /// `N d`.
        expected: usize,
        /// What arrived.
        got: usize,
    },
    /// A vector entry is NaN or infinite.
    #[error("the vector has non-finite entries")]
    NonFinite,
    #[error("stale message for tick {k}, step {s}")]
    /// For a step already done.
    Stale {
        /// The tick.
        k: u64,
        /// The step.
        s: u32,
    },
    #[error("message from the future: tick {k}, step {s}")]
    /// For a step too far ahead to be buffered.
    Future {
        /// The tick.
        k: u64,
        /// The step.
        s: u32,
    },
    #[error("step {s} is out of range for {steps} steps per tick")]
    /// A step number outside the tick's steps.
    BadStep {
        /// The step.
        s: u32,
        /// Steps per tick (prediction rounds plus correction steps).
        steps: u32,
    },
    #[error("duplicate message for tick {k}, step {s}")]
    /// The same step from the same neighbour twice.
    Duplicate {
        /// The tick.
        k: u64,
        /// The step.
        s: u32,
    },
    /// The same message again, equal to the one already received, or
    /// for a step already used after the coordinator repeated its tick: a
    /// repeat (docs/protocol.md, "Repeats"), harmless, dropped.
    #[error("repeat of tick {k}, step {s}")]
    Repeat {
        /// The tick.
        k: u64,
        /// The step.
        s: u32,
    },
    /// The player diverged and takes nothing more.
    #[error("the player has stopped")]
    Stopped,
    #[error("tick {k} is past the run's last tick {last}")]
    /// A tick past the run's last.
    BeyondRun {
        /// The tick.
        k: u64,
        /// The run's last tick.
        last: u64,
    },
    #[error("tick {k} carries t = {t}, not k h")]
    /// A tick whose instant is not `k h`.
    BadTime {
        /// The tick.
        k: u64,
        /// The instant it carried.
        t: f64,
    },
    /// A rejoin or catch-up in a lockstep run.
    #[error("a rejoin in a run that is not fault tolerant")]
    NotTolerant,
}

impl Rejected {
    /// A short, stable name for counting drops by reason.
    pub fn reason(&self) -> DropReason {
        match self {
            Rejected::NotNeighbour(_) => DropReason::NotNeighbour,
            Rejected::UnknownSender(_) => DropReason::UnknownSender,
            Rejected::WrongDimension { .. } => DropReason::WrongDimension,
            Rejected::NonFinite => DropReason::NonFinite,
            Rejected::Stale { .. } => DropReason::Stale,
            Rejected::Future { .. } => DropReason::Future,
            Rejected::BadStep { .. } => DropReason::BadStep,
            Rejected::Duplicate { .. } => DropReason::Duplicate,
            Rejected::Repeat { .. } => DropReason::Repeat,
            Rejected::Stopped => DropReason::PlayerStopped,
            Rejected::BeyondRun { .. } => DropReason::BeyondRun,
            Rejected::BadTime { .. } => DropReason::BadTickTime,
            Rejected::NotTolerant => DropReason::NotFaultTolerant,
        }
    }
}
