//! Small value types that carry preconditions.

use std::fmt;

/// Index of a player, `0..N`.
///
/// The paper numbers players `1..=N`; the code and the command line use
/// zero-based ids throughout, so the paper's `i` is `PlayerId(i - 1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct PlayerId(pub u32);

impl PlayerId {
    /// The id as an index into per-player vectors.
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

impl fmt::Display for PlayerId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "player {}", self.0)
    }
}

/// Shape of the estimate vectors: `players` players with `dim`-dimensional
/// strategies, so every estimate vector `x^i` has `players * dim` entries
/// and player `i` owns the block `i*dim .. (i+1)*dim`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shape {
    /// `N`, the number of players.
    pub players: usize,
    /// `d`, the dimension of each player's strategy.
    pub dim: usize,
}

impl Shape {
    /// Length of one estimate vector (`N * d`).
    pub fn len(self) -> usize {
        self.players * self.dim
    }

    /// Always false for a validated shape; present for clippy's sake.
    pub fn is_empty(self) -> bool {
        self.len() == 0
    }

    /// Range of player `i`'s own block inside an estimate vector.
    pub fn block(self, i: PlayerId) -> std::ops::Range<usize> {
        let start = i.index() * self.dim;
        start..start + self.dim
    }
}
