//! The error of a setting outside its allowed range, for every module
//! that checks one: the run policy, the settings, the run file.

use crate::graph::GraphError;

/// A setting outside its allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A setting outside its range.
    #[error("invalid `{field}`: must be {allowed}, got {got}")]
    Range {
        /// The setting.
        field: &'static str,
        /// What it may be.
        allowed: &'static str,
        /// What it was.
        got: String,
    },
    /// An integer setting outside its range.
    #[error("invalid `{field}`: must be an integer in {lo}..={hi}, got {got}")]
    Int {
        /// The setting.
        field: &'static str,
        /// Its least value.
        lo: u64,
        /// Its largest value.
        hi: u64,
        /// What it was.
        got: u64,
    },
    /// A `dim` other than the one the scenario fixes.
    #[error("invalid `dim`: must be {dim} for the {scenario} scenario, got {got}")]
    FixedDim {
        /// The scenario.
        scenario: &'static str,
        /// The dimension it fixes.
        dim: usize,
        /// What was given.
        got: usize,
    },
    /// Not a `#[source]`: the message already says it, and `anyhow`'s
    /// `{:#}` would print it twice.
    #[error("invalid `graph`: {0}")]
    Graph(GraphError),
    /// A game file that cannot be read or is refused.
    #[error("invalid `game`: {0}")]
    GameFile(String),
    /// The inputs' recording (or `live`) that cannot be read, is refused,
    /// or does not fit the game file's inputs.
    #[error("invalid `inputs`: {0}")]
    Inputs(String),
    /// A player id that is no player of the run.
    #[error("invalid `id`: must be in 0..{players}, got {got}")]
    Id {
        /// `N`.
        players: usize,
        /// The id given.
        got: u32,
    },
    /// Ids of which one is no player of the run.
    #[error("invalid `ids`: every id must be in 0..{players}")]
    Ids {
        /// `N`.
        players: usize,
    },
    #[error("the run would hold {bytes:.3e} bytes of estimates (history, inboxes and reports of every player), over the limit of {limit:.3e}: lower `players`, `dim` or `q`")]
    /// The run's estimates would not fit in memory.
    TooLarge {
        /// Bytes the run would hold.
        bytes: f64,
        /// The limit.
        limit: f64,
    },
}

impl From<GraphError> for ConfigError {
    fn from(e: GraphError) -> Self {
        ConfigError::Graph(e)
    }
}
