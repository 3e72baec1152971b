//! The session around the algorithm, as state machines that do no IO:
//! what a process of a run decides besides Algorithm 1 itself. Start-up
//! readiness, the settings' comparison and refusal, peers seen and gone,
//! every timeout and linger, the end of the run, and the delivery of
//! iterates among the players of one process.
//!
//! The shape is quinn's and openraft's: a driver hands a session events
//! (a peer's token appeared or went, a decoded message arrived, the clock
//! reads `now`) and drains the commands it returns (publish this, declare
//! that token, exit for this reason). The session never reads a clock:
//! `now` is the driver's reading, on any epoch it likes, so the simulator
//! drives the same machine on its virtual clock and a networked process on
//! the wall clock. The transport (keys, tokens, encoding, moving bytes) is
//! the driver's: nashtrack-net over Zenoh, `nashtrack_sim::session` in
//! memory.
//!
//! - [`host`]: a player process, one or more players (seats) on one
//!   transport session ([`HostSession`]).
//! - [`seating`]: the coordinator process's seating ([`Seating`]): the
//!   start, refusals, losses and returns, its start-up and tick timeouts;
//!   [`pacing`]: when its ticks go out, and which deadlines are missed
//!   ([`Pacing`]).
//! - [`coordinator`]: the coordinator process, around the referee
//!   ([`CoordinatorSession`]): it drives the seating and the pacing, and
//!   owns repeats, live inputs, rows, the stop and the status.

pub mod coordinator;
pub mod host;
pub mod pacing;
pub mod seating;

pub use coordinator::{
    CoordinatorCommand, CoordinatorNotice, CoordinatorSession, Ending, HostReport, Reported,
};
pub use host::{
    HostCommand, HostExit, HostSession, Inbound, Outbound, Peer, Route, SeatOutcome, SeatReport,
};
pub use pacing::Pacing;
pub use seating::{PlayerToken, Seated, Seating, Waited};
