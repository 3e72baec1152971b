//! Counts of dropped inputs, by reason.

use std::collections::BTreeMap;
use std::fmt;

/// Dropped messages by reason, in a stable order for printing.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Drops {
    by_reason: BTreeMap<&'static str, u64>,
}

impl Drops {
    pub fn add(&mut self, reason: &'static str) {
        *self.by_reason.entry(reason).or_default() += 1;
    }

    pub fn total(&self) -> u64 {
        self.by_reason.values().sum()
    }

    pub fn get(&self, reason: &str) -> u64 {
        self.by_reason.get(reason).copied().unwrap_or(0)
    }
}

impl fmt::Display for Drops {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.by_reason.is_empty() {
            return write!(f, "0");
        }
        write!(f, "{} (", self.total())?;
        for (n, (k, v)) in self.by_reason.iter().enumerate() {
            if n > 0 {
                write!(f, ", ")?;
            }
            write!(f, "{k}: {v}")?;
        }
        write!(f, ")")
    }
}

/// The counter name of a state machine's rejection.
pub fn reason(r: &nashtrack_core::Rejected) -> &'static str {
    use nashtrack_core::Rejected::*;
    match r {
        NotNeighbour(_) => "not a neighbour",
        UnknownSender(_) => "unknown sender",
        WrongDimension { .. } => "wrong dimension",
        NonFinite => "non-finite",
        Stale { .. } => "stale",
        Future { .. } => "future",
        BadStep { .. } => "bad step",
        Duplicate { .. } => "duplicate",
        Stopped => "player stopped",
    }
}

/// The counter name of a wire error.
pub fn wire_reason(e: &crate::wire::WireError) -> &'static str {
    use crate::wire::WireError::*;
    match e {
        TooLarge(..) => "too large",
        Decode(_) | Trailing => "undecodable",
        Version(_) => "wrong version",
        Run { .. } => "wrong run",
    }
}
