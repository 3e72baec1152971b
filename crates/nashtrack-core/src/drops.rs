//! Why a message is dropped: one enum for every driver, with the code a
//! report carries on the wire. A dropped message is an expected event,
//! counted by reason; no reason is a free string.

use std::collections::BTreeMap;
use std::fmt;

/// Declares the reasons, their wire codes (their order) and their names.
macro_rules! reasons {
    ($($(#[$m:meta])* $v:ident = $name:literal,)*) => {
        /// Why a message was dropped. Its code on the wire is its position
        /// ([`DropReason::code`]): a report carries its sender's counts as
        /// `(code, count)` pairs. New reasons go at the end; codes never
        /// change meaning.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub enum DropReason {
            $($(#[$m])* $v,)*
        }

        impl DropReason {
            /// Every reason, in code order.
            pub const ALL: &'static [DropReason] = &[$(DropReason::$v,)*];

            /// Its name, as summaries and logs print it.
            pub fn name(self) -> &'static str {
                match self {
                    $(DropReason::$v => $name,)*
                }
            }
        }
    };
}

reasons! {
    /// Bytes that do not decode as a message.
    Undecodable = "undecodable",
    /// A message over the size limit.
    TooLarge = "too large",
    /// Another wire version.
    WrongVersion = "wrong version",
    /// Another run's message.
    WrongRun = "wrong run",
    /// A sender that is not the one its key names.
    SpoofedSender = "spoofed sender",
    /// A payload its key does not carry.
    UnexpectedPayload = "unexpected payload",
    /// A key the receiver does not listen to.
    UnexpectedKey = "unexpected key",
    /// An iterate from a player that is not a neighbour.
    NotNeighbour = "not a neighbour",
    /// A sender that is no player of the run.
    UnknownSender = "unknown sender",
    /// A vector of another length than the run's.
    WrongDimension = "wrong dimension",
    /// A NaN or an infinity.
    NonFinite = "non-finite",
    /// A message of a tick or step already past.
    Stale = "stale",
    /// A message too far ahead to buffer.
    Future = "future",
    /// A step outside the tick's steps.
    BadStep = "bad step",
    /// A second message for the same tick and step.
    Duplicate = "duplicate",
    /// A message to a player that has stopped.
    PlayerStopped = "player stopped",
    /// A tick past the run's last.
    BeyondRun = "beyond the run",
    /// A tick whose time is not `k h`.
    BadTickTime = "bad tick time",
    /// A rejoin in a run that does not continue after a loss.
    NotFaultTolerant = "not fault tolerant",
    /// A report whose drop counts do not decode.
    BadDropCounts = "bad drop counts",
    /// A tick's second answer (docs/protocol.md, "Repeats").
    Repeat = "repeat",
    /// A live input that is not a number.
    InputNotANumber = "input not a number",
    /// A tick's input values that do not fit the game's inputs.
    BadInputs = "bad inputs",
}

impl DropReason {
    /// Its code on the wire.
    pub fn code(self) -> u16 {
        self as u16
    }

    /// The reason of a wire code; `None` for a code no reason has.
    pub fn from_code(code: u16) -> Option<DropReason> {
        DropReason::ALL.get(code as usize).copied()
    }
}

impl fmt::Display for DropReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Dropped messages by reason, in a stable order for printing.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Drops {
    by_reason: BTreeMap<&'static str, u64>,
}

impl Drops {
    /// Counts one drop.
    pub fn add(&mut self, reason: DropReason) {
        let n = self.by_reason.entry(reason.name()).or_default();
        *n = n.saturating_add(1);
    }

    /// Every drop, whatever the reason.
    pub fn total(&self) -> u64 {
        self.by_reason
            .values()
            .fold(0u64, |a, b| a.saturating_add(*b))
    }

    /// The drops for `reason`.
    pub fn get(&self, reason: DropReason) -> u64 {
        self.by_reason.get(reason.name()).copied().unwrap_or(0)
    }

    /// Every reason with its count, in name order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, u64)> + '_ {
        self.by_reason.iter().map(|(k, v)| (*k, *v))
    }

    /// Adds another process's counts to these.
    pub fn merge(&mut self, other: &Drops) {
        for (k, v) in other.iter() {
            let n = self.by_reason.entry(k).or_default();
            *n = n.saturating_add(v);
        }
    }

    /// The `(code, count)` pairs a report carries.
    pub fn to_wire(&self) -> Vec<(u16, u64)> {
        DropReason::ALL
            .iter()
            .filter_map(|r| {
                let n = self.get(*r);
                (n > 0).then_some((r.code(), n))
            })
            .collect()
    }

    /// Reads a report's counts back. Refused (`None`) when a code is
    /// unknown or repeated: the report is then malformed.
    pub fn from_wire(pairs: &[(u16, u64)]) -> Option<Drops> {
        let mut d = Drops::default();
        for &(code, n) in pairs {
            let name = DropReason::from_code(code)?.name();
            if d.by_reason.insert(name, n).is_some() {
                return None;
            }
        }
        Some(d)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The codes are part of the protocol: these are the ones every
    /// released version used.
    #[test]
    fn codes_and_names_never_change() {
        let names: Vec<&str> = DropReason::ALL.iter().map(|r| r.name()).collect();
        assert_eq!(
            names,
            [
                "undecodable",
                "too large",
                "wrong version",
                "wrong run",
                "spoofed sender",
                "unexpected payload",
                "unexpected key",
                "not a neighbour",
                "unknown sender",
                "wrong dimension",
                "non-finite",
                "stale",
                "future",
                "bad step",
                "duplicate",
                "player stopped",
                "beyond the run",
                "bad tick time",
                "not fault tolerant",
                "bad drop counts",
                "repeat",
                "input not a number",
                "bad inputs",
            ]
        );
        for (i, r) in DropReason::ALL.iter().enumerate() {
            assert_eq!(r.code() as usize, i);
            assert_eq!(DropReason::from_code(r.code()), Some(*r));
        }
        assert_eq!(DropReason::from_code(DropReason::ALL.len() as u16), None);
    }

    #[test]
    fn counts_print_in_name_order_and_read_back_from_the_wire() {
        let mut d = Drops::default();
        d.add(DropReason::Stale);
        d.add(DropReason::Stale);
        d.add(DropReason::Future);
        assert_eq!(d.to_string(), "3 (future: 1, stale: 2)");
        let back = Drops::from_wire(&d.to_wire()).unwrap();
        assert_eq!(back, d);
        assert_eq!(Drops::from_wire(&[(999, 1)]), None);
        assert_eq!(Drops::from_wire(&[(1, 1), (1, 2)]), None);
    }
}
