//! Why a message is dropped: one enum for every driver, with the code a
//! report carries on the wire. A dropped message is an expected event,
//! counted by reason; no reason is a free string.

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
}
