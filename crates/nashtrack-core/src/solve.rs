//! What every referee solver reports (the dispatching [`crate::solver`],
//! [`crate::kkt`], the aggregative referee): how a solve went, or why
//! it failed.

/// Why the reference equilibrium could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolverError {
    /// The affine game's Jacobian is singular.
    #[error("the game's Jacobian is singular, so its Nash equilibrium is not unique")]
    Singular,
    /// Newton's method did not reach the tolerance.
    #[error("the reference Nash equilibrium solver did not converge at t = {t}: |F(x)| = {residual:e} after {iterations} iterations (tolerance {tolerance:e}){worst}")]
    NotConverged {
        /// The instant.
        t: f64,
        /// Where the residual is largest, as `; the largest residual is
        /// ...` naming the player's coordinate or the constraint (its file
        /// entry) and its values; empty when nothing is known.
        worst: String,
        /// The residual `|F^t(x)|` reached.
        residual: f64,
        /// Iterations run.
        iterations: usize,
        /// The tolerance asked for.
        tolerance: f64,
    },
    /// An aggregative game's referee could not go on (the player, the
    /// entry and the instant named).
    #[error("the aggregative referee: {0}")]
    Aggregative(String),
}

/// How one solve went.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolveStatus {
    /// Iterations the solve took.
    pub iterations: usize,
    /// `|F^t(x*)|` at the returned point.
    pub residual: f64,
}
