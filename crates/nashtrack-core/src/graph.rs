//! Undirected weighted communication graphs and their Laplacian spectrum.

use nalgebra::DMatrix;

use crate::ids::PlayerId;

/// Which graph to build; `Custom` carries a weighted edge list.
#[derive(Clone, Debug, PartialEq)]
pub enum GraphKind {
    /// Cycle `0-1-..-(N-1)-0` with unit weights (the paper's example).
    Ring,
    /// Path `0-1-..-(N-1)`.
    Path,
    /// Star with player 0 at the centre.
    Star,
    /// Every pair connected.
    Complete,
    /// Explicit undirected edges `(i, j, a_ij)` with `a_ij > 0`.
    Custom(Vec<(usize, usize, f64)>),
}

impl GraphKind {
    /// Parses `ring`, `path`, `star`, `complete`, or a custom edge list
    /// `0-1,1-2:0.5,...` (weight 1 where omitted).
    pub fn parse(s: &str) -> Result<Self, GraphError> {
        match s {
            "ring" => Ok(GraphKind::Ring),
            "path" => Ok(GraphKind::Path),
            "star" => Ok(GraphKind::Star),
            "complete" => Ok(GraphKind::Complete),
            other => {
                let body = other
                    .strip_prefix("edges:")
                    .ok_or_else(|| GraphError::Unknown(other.to_string()))?;
                let mut edges = Vec::new();
                for item in body.split(',').filter(|e| !e.trim().is_empty()) {
                    let bad = || GraphError::BadEdge(item.to_string());
                    let (pair, w) = match item.split_once(':') {
                        Some((p, w)) => (p, w.trim().parse::<f64>().map_err(|_| bad())?),
                        None => (item, 1.0),
                    };
                    let (a, b) = pair.split_once('-').ok_or_else(bad)?;
                    let a = a.trim().parse::<usize>().map_err(|_| bad())?;
                    let b = b.trim().parse::<usize>().map_err(|_| bad())?;
                    edges.push((a, b, w));
                }
                Ok(GraphKind::Custom(edges))
            }
        }
    }

    /// The name used on the command line.
    pub fn name(&self) -> String {
        match self {
            GraphKind::Ring => "ring".into(),
            GraphKind::Path => "path".into(),
            GraphKind::Star => "star".into(),
            GraphKind::Complete => "complete".into(),
            GraphKind::Custom(e) => {
                let items: Vec<String> = e.iter().map(|(a, b, w)| format!("{a}-{b}:{w}")).collect();
                format!("edges:{}", items.join(","))
            }
        }
    }
}

/// Errors building a graph.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GraphError {
    /// Not a graph name.
    #[error("unknown graph `{0}`: expected ring, path, star, complete or edges:I-J[:W],...")]
    Unknown(String),
    /// An edge list entry that does not read.
    #[error("malformed edge `{0}`: expected I-J or I-J:W")]
    BadEdge(String),
    /// An edge's end outside `0..N`: (i, j, N).
    #[error("edge {0}-{1} names a player outside 0..{2}")]
    OutOfRange(usize, usize, usize),
    /// An edge from a player to itself.
    #[error("edge {0}-{1} is a self-loop")]
    SelfLoop(usize, usize),
    /// An edge weight that is not a finite positive number.
    #[error("edge {0}-{1} has weight {2}: weights must be finite and > 0")]
    BadWeight(usize, usize, f64),
    /// An edge listed twice.
    #[error("edge {0}-{1} is listed twice")]
    Duplicate(usize, usize),
    /// The graph is not connected: this player cannot reach player 0.
    #[error("the graph is disconnected: player {0} cannot reach player 0")]
    Disconnected(usize),
    /// Too few players for the graph.
    #[error("a graph needs at least 2 players, got {0}")]
    TooSmall(usize),
    /// A complete graph on more players than it may have.
    #[error("a complete graph on {0} players is too dense: at most {MAX_COMPLETE} players")]
    TooDense(usize),
}

/// Largest complete graph built (its edge list grows as N^2).
pub const MAX_COMPLETE: usize = 2000;

/// A connected, undirected, weighted graph on players `0..N`.
#[derive(Clone, Debug)]
pub struct Graph {
    /// `neighbours[i]` lists `(j, a_ij)` sorted by `j`, so every sum over
    /// neighbours runs in id order and gives the same bits everywhere.
    neighbours: Vec<Vec<(PlayerId, f64)>>,
    /// `(lambda_2, lambda_N)` in closed form, for the named graphs (unit
    /// weights): what [`Graph::spectrum`] gives past [`MAX_DENSE_SPECTRUM`].
    closed: Option<(f64, f64)>,
    /// [`Graph::spectrum`], computed once (every player's rule reads it).
    spectrum: std::sync::OnceLock<(f64, f64)>,
}

/// Up to this many players the spectrum is computed from the dense
/// Laplacian (the figures every document quotes); above it from closed
/// forms, or bounds for a custom graph ([`Graph::spectrum`]).
pub const MAX_DENSE_SPECTRUM: usize = 2000;

/// The closed-form `(lambda_2, lambda_N)` of a named graph on `n`.
fn closed_form(kind: &GraphKind, n: usize) -> Option<(f64, f64)> {
    let pi = std::f64::consts::PI;
    let n_f = n as f64;
    Some(match kind {
        _ if n == 2 => (2.0, 2.0),
        GraphKind::Ring => {
            let l = |k: usize| 2.0 - 2.0 * (2.0 * pi * k as f64 / n_f).cos();
            (l(1), l(n / 2))
        }
        GraphKind::Path => (
            2.0 - 2.0 * (pi / n_f).cos(),
            2.0 - 2.0 * (pi * (n_f - 1.0) / n_f).cos(),
        ),
        GraphKind::Star => (1.0, n_f),
        GraphKind::Complete => (n_f, n_f),
        GraphKind::Custom(_) => return None,
    })
}

impl Graph {
    /// Builds and checks the graph; refuses a disconnected one.
    pub fn new(kind: &GraphKind, n: usize) -> Result<Self, GraphError> {
        if n < 2 {
            return Err(GraphError::TooSmall(n));
        }
        if matches!(kind, GraphKind::Complete) && n > MAX_COMPLETE {
            return Err(GraphError::TooDense(n));
        }
        let edges: Vec<(usize, usize, f64)> = match kind {
            GraphKind::Ring if n == 2 => vec![(0, 1, 1.0)],
            GraphKind::Ring => (0..n).map(|i| (i, (i + 1) % n, 1.0)).collect(),
            GraphKind::Path => (0..n - 1).map(|i| (i, i + 1, 1.0)).collect(),
            GraphKind::Star => (1..n).map(|i| (0, i, 1.0)).collect(),
            GraphKind::Complete => (0..n)
                .flat_map(|i| (i + 1..n).map(move |j| (i, j, 1.0)))
                .collect(),
            GraphKind::Custom(e) => e.clone(),
        };
        let mut neighbours: Vec<Vec<(PlayerId, f64)>> = vec![Vec::new(); n];
        for &(a, b, w) in &edges {
            if a >= n || b >= n {
                return Err(GraphError::OutOfRange(a, b, n));
            }
            if a == b {
                return Err(GraphError::SelfLoop(a, b));
            }
            if !(w.is_finite() && w > 0.0) {
                return Err(GraphError::BadWeight(a, b, w));
            }
            neighbours[a].push((PlayerId(b as u32), w));
            neighbours[b].push((PlayerId(a as u32), w));
        }
        // Sorted, a duplicate edge is two equal neighbours in a row (in
        // time linear in the edges, a hub of 10^5 leaves included); the
        // first edge of the list that repeats an earlier one is named.
        for list in &mut neighbours {
            list.sort_by_key(|&(j, _)| j);
        }
        let repeats = neighbours
            .iter()
            .any(|l| l.windows(2).any(|w| w[0].0 == w[1].0));
        if repeats {
            let mut seen = std::collections::HashSet::new();
            for &(a, b, _) in &edges {
                if !seen.insert((a.min(b), a.max(b))) {
                    return Err(GraphError::Duplicate(a, b));
                }
            }
        }
        let closed = match kind {
            GraphKind::Custom(_) => None,
            named => closed_form(named, n),
        };
        let graph = Graph {
            neighbours,
            closed,
            spectrum: std::sync::OnceLock::new(),
        };
        if let Some(unreached) = graph.first_unreachable() {
            return Err(GraphError::Disconnected(unreached));
        }
        Ok(graph)
    }

    /// Number of players.
    pub fn len(&self) -> usize {
        self.neighbours.len()
    }

    /// Never true for a built graph.
    pub fn is_empty(&self) -> bool {
        self.neighbours.is_empty()
    }

    /// Player `i`'s neighbours `(j, a_ij)`, sorted by id.
    pub fn neighbours(&self, i: PlayerId) -> &[(PlayerId, f64)] {
        &self.neighbours[i.index()]
    }

    /// Whether `j` is a neighbour of `i`.
    pub fn is_edge(&self, i: PlayerId, j: PlayerId) -> bool {
        self.neighbours(i).iter().any(|&(n, _)| n == j)
    }

    fn first_unreachable(&self) -> Option<usize> {
        let mut seen = vec![false; self.len()];
        let mut stack = vec![0usize];
        seen[0] = true;
        while let Some(i) = stack.pop() {
            for &(j, _) in &self.neighbours[i] {
                if !seen[j.index()] {
                    seen[j.index()] = true;
                    stack.push(j.index());
                }
            }
        }
        seen.iter().position(|s| !s)
    }

    /// The Laplacian `L = D - A`.
    pub fn laplacian(&self) -> DMatrix<f64> {
        let n = self.len();
        let mut l = DMatrix::zeros(n, n);
        for (i, list) in self.neighbours.iter().enumerate() {
            for &(j, w) in list {
                l[(i, j.index())] -= w;
                l[(i, i)] += w;
            }
        }
        l
    }

    /// `(lambda_2, lambda_N)`: the algebraic connectivity and the largest
    /// Laplacian eigenvalue, as used by Lemma 3.
    ///
    /// Up to [`MAX_DENSE_SPECTRUM`] players from the dense Laplacian;
    /// above, the closed form of a named graph, and for a custom graph
    /// Gershgorin's bound `lambda_N <= max_i (deg_i + max_j deg_j)` over
    /// edges `ij` (an upper bound, so the ranges derived from it are
    /// safe) with `lambda_2` NaN (not computed).
    pub fn spectrum(&self) -> (f64, f64) {
        *self.spectrum.get_or_init(|| self.compute_spectrum())
    }

    fn compute_spectrum(&self) -> (f64, f64) {
        if self.len() > MAX_DENSE_SPECTRUM {
            if let Some(c) = self.closed {
                return c;
            }
            let degree: Vec<f64> = self
                .neighbours
                .iter()
                .map(|l| l.iter().map(|&(_, w)| w).sum())
                .collect();
            let bound = self
                .neighbours
                .iter()
                .enumerate()
                .flat_map(|(i, l)| l.iter().map(move |&(j, _)| (i, j.index())))
                .map(|(i, j)| degree[i] + degree[j])
                .fold(0.0, f64::max);
            return (f64::NAN, bound);
        }
        let eig = self.laplacian().symmetric_eigenvalues();
        let mut v: Vec<f64> = eig.iter().copied().collect();
        v.sort_by(f64::total_cmp);
        (v[1], v[v.len() - 1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_spectrum_matches_closed_form() {
        // Ring C_n: eigenvalues 2 - 2 cos(2 pi k / n).
        for n in [3usize, 5, 8, 13] {
            let g = Graph::new(&GraphKind::Ring, n).unwrap();
            let (l2, ln) = g.spectrum();
            let pi = std::f64::consts::PI;
            let exp2 = 2.0 - 2.0 * (2.0 * pi / n as f64).cos();
            let expn = (0..n)
                .map(|k| 2.0 - 2.0 * (2.0 * pi * k as f64 / n as f64).cos())
                .fold(0.0, f64::max);
            assert!((l2 - exp2).abs() < 1e-10, "n={n} {l2} {exp2}");
            assert!((ln - expn).abs() < 1e-10, "n={n} {ln} {expn}");
        }
    }

    #[test]
    fn complete_graph_spectrum_is_n() {
        let g = Graph::new(&GraphKind::Complete, 6).unwrap();
        let (l2, ln) = g.spectrum();
        assert!((l2 - 6.0).abs() < 1e-10 && (ln - 6.0).abs() < 1e-10);
    }

    #[test]
    fn neighbours_are_sorted_and_symmetric() {
        let g = Graph::new(&GraphKind::Ring, 5).unwrap();
        assert_eq!(
            g.neighbours(PlayerId(0)),
            &[(PlayerId(1), 1.0), (PlayerId(4), 1.0)]
        );
        for i in 0..5u32 {
            for &(j, _) in g.neighbours(PlayerId(i)) {
                assert!(g.is_edge(j, PlayerId(i)));
            }
        }
    }

    #[test]
    fn disconnected_and_malformed_graphs_are_refused() {
        let k = GraphKind::parse("edges:0-1,2-3").unwrap();
        assert_eq!(Graph::new(&k, 4).unwrap_err(), GraphError::Disconnected(2));
        assert!(matches!(
            GraphKind::parse("edges:0-x"),
            Err(GraphError::BadEdge(_))
        ));
        assert!(matches!(
            GraphKind::parse("torus"),
            Err(GraphError::Unknown(_))
        ));
        let k = GraphKind::parse("edges:0-1:-2,1-2").unwrap();
        assert!(matches!(
            Graph::new(&k, 3),
            Err(GraphError::BadWeight(0, 1, _))
        ));
        let k = GraphKind::parse("edges:0-1,1-0").unwrap();
        assert!(matches!(
            Graph::new(&k, 2),
            Err(GraphError::Duplicate(1, 0))
        ));
        assert!(matches!(
            Graph::new(&GraphKind::Ring, 1),
            Err(GraphError::TooSmall(1))
        ));
    }

    #[test]
    fn custom_weights_enter_the_laplacian() {
        let k = GraphKind::parse("edges:0-1:0.5,1-2:2").unwrap();
        let g = Graph::new(&k, 3).unwrap();
        let l = g.laplacian();
        assert_eq!(l[(1, 1)], 2.5);
        assert_eq!(l[(0, 1)], -0.5);
        assert_eq!(GraphKind::parse(&k.name()).unwrap(), k);
    }

    #[test]
    fn the_closed_forms_equal_the_dense_spectrum() {
        for kind in [
            GraphKind::Ring,
            GraphKind::Path,
            GraphKind::Star,
            GraphKind::Complete,
        ] {
            for n in [2usize, 3, 4, 7, 10, 31] {
                let (l2, ln) = Graph::new(&kind, n).unwrap().spectrum();
                let (c2, cn) = closed_form(&kind, n).unwrap();
                assert!(
                    (l2 - c2).abs() < 1e-9 && (ln - cn).abs() < 1e-9,
                    "{kind:?} {n}: {l2} {ln} vs {c2} {cn}"
                );
            }
        }
    }

    #[test]
    fn a_hundred_thousand_players_build_a_graph_in_linear_time() {
        for kind in [GraphKind::Ring, GraphKind::Path, GraphKind::Star] {
            let g = Graph::new(&kind, 100_000).unwrap();
            let (l2, ln) = g.spectrum();
            assert!(l2 > 0.0 && ln > l2, "{kind:?}: {l2} {ln}");
        }
        let edges: Vec<String> = (0..2999).map(|i| format!("{i}-{}", i + 1)).collect();
        let k = GraphKind::parse(&format!("edges:{}", edges.join(","))).unwrap();
        let (l2, ln) = Graph::new(&k, 3000).unwrap().spectrum();
        // A path's lambda_N is below 4; Gershgorin's bound is 4.
        assert!(l2.is_nan() && ln == 4.0, "{l2} {ln}");
    }
}
