//! Small value types that carry preconditions, and the bounds of a run's
//! shape.

use std::fmt;

/// Upper bound on `N`, everywhere (settings, game files' own limit is
/// lower, views of a run).
pub const MAX_PLAYERS: usize = 10_000;
/// Least `N`, in settings and game files alike: a game has two players.
pub const MIN_PLAYERS: usize = 2;
/// Upper bound on the strategy dimension `d`, in settings and game files.
pub const MAX_DIM: usize = 64;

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

/// `0..=3, 7, 9..=10` (with `sep` = `", "`): increasing numbers, each run
/// of consecutive ones written as a range.
pub fn ranges(values: impl IntoIterator<Item = u64>, sep: &str) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut close = |(a, b): (u64, u64)| match a == b {
        true => parts.push(a.to_string()),
        false => parts.push(format!("{a}..={b}")),
    };
    let mut run: Option<(u64, u64)> = None;
    for v in values {
        run = match run {
            Some((a, b)) if b.checked_add(1) == Some(v) => Some((a, v)),
            Some(r) => {
                close(r);
                Some((v, v))
            }
            None => Some((v, v)),
        };
    }
    if let Some(r) = run {
        close(r);
    }
    parts.join(sep)
}

#[cfg(test)]
mod tests {
    #[test]
    fn runs_of_consecutive_numbers_are_written_as_ranges() {
        assert_eq!(super::ranges([0, 1, 2, 3, 7, 9, 10], ","), "0..=3,7,9..=10");
        assert_eq!(super::ranges([5], ", "), "5");
        assert_eq!(super::ranges([], ", "), "");
        assert_eq!(
            super::ranges((0..625).chain([u64::MAX - 1, u64::MAX]), ","),
            "0..=624,18446744073709551614..=18446744073709551615"
        );
    }
}
