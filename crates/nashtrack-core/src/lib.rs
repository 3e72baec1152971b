//! The pure, deterministic core of nashtrack: Algorithm 1 (DPCA) of
//! "Distributed Prediction-Correction Algorithms for Time-Varying Nash
//! Equilibrium Tracking" as state machines that do no IO.
//!
//! # Layers
//!
//! A module imports only from the layers below its own and from the
//! modules listed before it in its own layer; a module that needs
//! something from above is a sign that the thing belongs lower. The
//! tidy test (tests/tidy.rs) reads this list, checks every `crate::`
//! path of the non-test source against it, and refuses a module that is
//! in no layer.
//!
//! 1. **base**: [`ids`], [`seed`], [`numbers`], [`hash`], [`drops`],
//!    [`simd`]
//! 2. **maths**: [`formula`], [`inputs`], [`graph`], [`solve`],
//!    [`constraints`], [`aggregative`], [`game`], [`games`],
//!    [`aggregative::file`], [`kkt`], [`solver`]
//! 3. **machines**: [`error`], [`observe`], [`policy`],
//!    `player::inbox`, [`predictor`], [`player`], [`coordinator`],
//!    [`outcome`]
//! 4. **configuration**: [`settings`], [`runfile`], [`fingerprint`],
//!    [`theory`]
//! 5. **sessions**: [`seat`], [`session`], [`aggregative::block`]
//!
//! # Layout
//!
//! The base:
//!
//! - [`ids`]: small value types that carry preconditions (`PlayerId`,
//!   `Shape`) and the bounds of a run's shape; [`seed`]: randomness as a
//!   pure function of a seed; [`numbers`]: numbers as error messages show
//!   them; [`hash`]: a hash that is the same on every platform.
//! - [`drops`]: why a message is dropped, one enum for every driver.
//! - [`simd`]: hot loops compiled for AVX2 where the CPU has it (the
//!   same bits).
//!
//! The maths:
//!
//! - [`formula`] parses, differentiates and compiles cost formulas;
//!   [`inputs`]: the named signals they read; [`graph`]: communication
//!   graphs and their Laplacian spectrum.
//! - [`constraints`]: local sets and shared constraints of constrained
//!   games (projection, the players' multipliers).
//! - [`game`]: what a time-varying game provides, and what one player's
//!   process holds of it ([`game::OwnGame`]); [`games`] holds the
//!   scenarios (`robots` of the paper's Section 5, `cournot`,
//!   `quadratic`) and game files.
//! - [`aggregative`]: games whose costs read only the own strategy and
//!   the mean of all: their model and the referee's solver, in time
//!   linear in `N`, below the game trait that hands the model out; their
//!   files ([`aggregative::file`], a `Game`) above it.
//! - [`solver`] computes the referee's reference equilibrium `x*(t)`,
//!   [`kkt`] the variational one of a constrained game; [`solve`]: what
//!   both report.
//!
//! The machines (events and time in, what to publish out):
//!
//! - [`predictor`]: the prediction step (eq. `yuce`) behind one interface.
//! - [`player`]: the player state machine (prediction + `tau` correction
//!   steps, eq. `correctstep`), its correction rules in [`player::rules`].
//! - [`coordinator`]: the referee that issues ticks and computes errors;
//!   [`observe`]: what an observer of a run sees of it; [`policy`]: the
//!   run policy's defaults (timeouts, deadlines, what a loss does);
//!   [`error`]: a setting outside its range.
//! - [`outcome`]: a run's outcome, judged once for every driver: its
//!   summary, the blow-up rule, the `--summary-json` report and a trial's
//!   status.
//!
//! The configuration:
//!
//! - [`settings`]: run settings, validated once, and the objects built
//!   from them; [`runfile`]: their one text form (run file and flags);
//!   [`fingerprint`]: the digest of them every process of a run compares;
//!   [`theory`]: the constants of Lemma 3 and Theorem 1 for a run.
//!
//! The sessions (what a process runs, built from a run's configuration):
//!
//! - [`seat`]: what one player's process holds of a run
//!   ([`seat::PlayerRun`], [`PlayerSpec`]: no game to ask for another
//!   player's cost).
//! - [`session`]: the session around the algorithm (a player process's
//!   readiness, refusal, timeouts, linger and end:
//!   [`session::HostSession`]), events and time in, commands out.
//! - [`aggregative::block`]: the players of an aggregative game as one
//!   block of arrays, for the simulator.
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
pub mod simd;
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
pub use seat::PlayerSpec;
pub use settings::{ConfigError, RunSpec, Settings};
