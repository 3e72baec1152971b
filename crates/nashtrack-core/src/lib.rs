//! The pure, deterministic core of nashtrack: Algorithm 1 (DPCA) of
//! "Distributed Prediction-Correction Algorithms for Time-Varying Nash
//! Equilibrium Tracking" as state machines that do no IO.
//!
//! # Layout
//!
//! - [`game`]: what a time-varying game provides, and what one player's
//!   process holds of it ([`game::OwnGame`]); [`games`] holds the
//!   scenarios (`robots` of the paper's Section 5, `cournot`, `quadratic`)
//!   and game files; [`formula`] parses, differentiates and compiles their
//!   cost formulas; [`inputs`] the named signals their costs read.
//! - [`aggregative`]: games whose costs read only the own strategy and the
//!   mean of all: their files, their model, their players as one block of
//!   arrays and the referee's solver, in time linear in `N`.
//! - [`ids`]: small value types that carry preconditions (`PlayerId`,
//!   `Shape`).
//! - [`graph`]: communication graphs and their Laplacian spectrum.
//! - [`predictor`]: the prediction step (eq. `yuce`) behind one interface.
//! - [`player`]: the player state machine (prediction + `tau` correction
//!   steps, eq. `correctstep`), its correction rules in [`player::rules`].
//! - [`constraints`]: local sets and shared constraints of constrained
//!   games (projection, the players' multipliers); [`kkt`] the referee's
//!   variational equilibrium.
//! - [`coordinator`]: the referee that issues ticks and computes errors;
//!   [`solver`] computes its reference equilibrium `x*(t)`; [`observe`]:
//!   what an observer of a run sees of it.
//! - [`drops`]: why a message is dropped, one enum for every driver.
//! - [`settings`]: run settings, validated once, and the objects built
//!   from them; [`runfile`]: their one text form (run file and flags);
//!   [`fingerprint`]: the digest of them every process of a run compares;
//!   [`theory`]: the constants of Lemma 3 and Theorem 1; [`policy`]: the
//!   run policy's defaults (timeouts, deadlines, what a loss does).
//! - [`outcome`]: a run's outcome, judged once for every driver: its
//!   summary, the blow-up rule, the `--summary-json` report and a trial's
//!   status.
//! - [`seat`]: what one player's process holds of a run ([`seat::PlayerRun`]:
//!   no game to ask for another player's cost).
//! - [`session`]: the session around the algorithm (a player process's
//!   readiness, refusal, timeouts, linger and end: [`session::HostSession`]),
//!   events and time in, commands out.
//!
//! # Rules
//!
//! Nothing here reads a clock, opens a socket, spawns a thread or draws
//! entropy: time comes in as `t_k`, randomness as a seed ([`seed`]). Every
//! reduction over players runs in id order, so the same inputs give the
//! same bits in the simulator and in the networked runtime.

#![warn(missing_docs)]

pub mod aggregative;
pub mod constraints;
pub mod coordinator;
pub mod drops;
pub mod error;
pub mod fingerprint;
pub mod formula;
pub mod game;
pub mod games;
pub mod graph;
pub mod hash;
pub mod ids;
pub mod inputs;
pub mod kkt;
pub mod numbers;
pub mod observe;
pub mod outcome;
pub mod player;
pub mod policy;
pub mod predictor;
pub mod runfile;
pub mod seat;
pub mod seed;
pub mod session;
pub mod settings;
pub mod solve;
pub mod solver;
pub mod theory;

#[cfg(test)]
mod repeat_tests;

pub use coordinator::{
    Absence, Coordinator, CoordinatorError, LossPolicy, Rejoin, Repeat, Row, Tick,
};
pub use game::{Game, PlayerCost};
pub use ids::{PlayerId, Shape};
/// The matrix type of [`Game::affine_jacobian`], for games of your own.
pub use nalgebra::DMatrix;
pub use player::{Correction, Leave, Player, PlayerEvent, Rejected, Transmit};
pub use runfile::RunFile;
pub use settings::{ConfigError, PlayerSpec, RunSpec, Settings};
