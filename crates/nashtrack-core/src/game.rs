//! What a time-varying game must provide.
//!
//! A game is split the way the algorithm is: each player gets a
//! [`PlayerCost`] that knows only its own `J_i^t`, while the referee (the
//! coordinator) may hold the whole [`Game`] to compute the reference Nash
//! equilibrium and the errors.

use std::fmt::Debug;

use std::sync::Arc;

use nalgebra::DMatrix;

use crate::ids::{PlayerId, Shape};

/// Player `i`'s private cost `J_i^t`, as far as the algorithm needs it.
pub trait PlayerCost: Send + Debug {
    /// Writes `grad_i J_i^t(x)` (the `d` partial derivatives with respect
    /// to player `i`'s own block) evaluated at the full estimate `x`
    /// (`N * d` entries) into `out` (`d` entries).
    fn partial_gradient(&self, t: f64, x: &[f64], out: &mut [f64]);

    /// Why the own gradient is not finite at `(t, x)`, naming what in the
    /// game's definition gives that value (a game file's `[[cost]]`
    /// entry, its formula and what it evaluates to); `None` when the
    /// gradient is finite there, or the game has nothing to name (its
    /// costs are built in). Asked only once a step has diverged.
    fn not_finite_at(&self, _t: f64, _x: &[f64]) -> Option<String> {
        None
    }

    /// Writes `d/dt grad_i J_i^t(x)` (`d` entries): how the own gradient
    /// moves with time at a fixed profile. Model-based predictors read it.
    /// The default is a central difference in `t`; the compiled games
    /// give it exactly.
    fn gradient_rate(&self, t: f64, x: &[f64], out: &mut [f64]) {
        let dt = 1e-5 * (1.0 + t.abs());
        let mut lo = vec![0.0; out.len()];
        self.partial_gradient(t + dt, x, out);
        self.partial_gradient(t - dt, x, &mut lo);
        for (o, l) in out.iter_mut().zip(&lo) {
            *o = (*o - l) / (2.0 * dt);
        }
    }

    /// Writes player `i`'s rows of the pseudo-gradient's Jacobian,
    /// `d grad_i J_i^t / dx` at `x`: `d` rows of `N d` entries, row-major
    /// (`d * N * d` entries). The default is central differences; the
    /// compiled games give it exactly.
    fn jacobian_row(&self, t: f64, x: &[f64], out: &mut [f64]) {
        let n = x.len();
        let d = out.len() / n.max(1);
        let mut y = x.to_vec();
        let (mut hi, mut lo) = (vec![0.0; d], vec![0.0; d]);
        for c in 0..n {
            let step = 1e-6 * (1.0 + x[c].abs());
            y[c] = x[c] + step;
            self.partial_gradient(t, &y, &mut hi);
            y[c] = x[c] - step;
            self.partial_gradient(t, &y, &mut lo);
            y[c] = x[c];
            for r in 0..d {
                out[r * n + c] = (hi[r] - lo[r]) / (2.0 * step);
            }
        }
    }
}

/// Constants of Assumption 2 for a game.
#[derive(Clone, Debug, PartialEq)]
pub struct MonotonicityConstants {
    /// `mu`: strong-monotonicity modulus of the pseudo-gradient `F^t`.
    pub mu: f64,
    /// `theta_i`: Lipschitz constant of `grad_i J_i` in `x_i`, per player.
    pub theta_own: Vec<f64>,
    /// `theta_{-i}`: Lipschitz constant of `grad_i J_i` in `x_{-i}`, per player.
    pub theta_others: Vec<f64>,
}

impl MonotonicityConstants {
    /// `theta = max_i sqrt(theta_i^2 + theta_{-i}^2)` (Lemma 1).
    pub fn theta(&self) -> f64 {
        self.theta_own
            .iter()
            .zip(&self.theta_others)
            .map(|(a, b)| (a * a + b * b).sqrt())
            .fold(0.0, f64::max)
    }

    /// Computes the constants of an affine game `F^t(x) = Q x + c(t)`
    /// exactly: `mu = lambda_min((Q + Q^T)/2)`, `theta_i = ||Q_ii||_2`,
    /// `theta_{-i} = ||Q_{i,-i}||_2`.
    pub fn of_affine(q: &DMatrix<f64>, shape: Shape) -> Self {
        let sym = (q + q.transpose()) * 0.5;
        let mu = sym
            .symmetric_eigenvalues()
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        let n = shape.len();
        let d = shape.dim;
        let mut theta_own = Vec::with_capacity(shape.players);
        let mut theta_others = Vec::with_capacity(shape.players);
        for i in 0..shape.players {
            let rows = q.rows(i * d, d);
            let own = rows.columns(i * d, d).into_owned();
            let mut others = DMatrix::zeros(d, n - d);
            let mut c = 0;
            for j in 0..n {
                if j / d != i {
                    others.set_column(c, &rows.column(j));
                    c += 1;
                }
            }
            theta_own.push(spectral_norm(&own));
            theta_others.push(spectral_norm(&others));
        }
        MonotonicityConstants {
            mu,
            theta_own,
            theta_others,
        }
    }
}

/// Largest singular value.
pub fn spectral_norm(m: &DMatrix<f64>) -> f64 {
    if m.is_empty() {
        return 0.0;
    }
    let gram = if m.nrows() <= m.ncols() {
        m * m.transpose()
    } else {
        m.transpose() * m
    };
    gram.symmetric_eigenvalues()
        .iter()
        .copied()
        .fold(0.0, f64::max)
        .max(0.0)
        .sqrt()
}

/// A whole time-varying game, as the referee sees it.
pub trait Game: Send + Sync + Debug {
    /// `N` players with `d`-dimensional strategies.
    fn shape(&self) -> Shape;

    /// Player `i`'s own cost, holding only what player `i` may know.
    fn cost(&self, i: PlayerId) -> Box<dyn PlayerCost>;

    /// The pseudo-gradient `F^t(x) = [grad_i J_i^t(x)]_i` at a strategy
    /// profile `x` (`N * d` entries) into `out` (`N * d` entries).
    fn pseudo_gradient(&self, t: f64, x: &[f64], out: &mut [f64]);

    /// `Some(Q)` when `F^t(x) = Q x + F^t(0)` with `Q` constant in time, so
    /// the Nash equilibrium is found by one linear solve per instant.
    fn affine_jacobian(&self) -> Option<DMatrix<f64>> {
        None
    }

    /// `F^t(0)`, the constant term of an affine game. Games with an
    /// `affine_jacobian` override this when `F^t(0)` is cheaper than a full
    /// pseudo-gradient evaluation.
    fn affine_offset(&self, t: f64, out: &mut [f64]) {
        let zeros = vec![0.0; out.len()];
        self.pseudo_gradient(t, &zeros, out);
    }

    /// Constants of Assumption 2 (exact, or a proven bound, per game; see
    /// [`Game::constants_exact`]).
    fn constants(&self) -> MonotonicityConstants;

    /// Whether [`Game::constants`] are exact or proven bounds (`true`), or
    /// estimates from sampling (`false`, for nonlinear game files).
    fn constants_exact(&self) -> bool {
        true
    }

    /// The game as a process of player `i` keeps it ([`OwnGame`]), when
    /// it can hold less than the whole game (a game file keeps only player
    /// `i`'s cost); `None` when there is nothing to drop
    /// ([`OwnGame::restricted`] then shares the whole game).
    fn restricted_to(&self, _i: PlayerId) -> Option<OwnGame> {
        None
    }

    /// The game's local sets and shared constraints, if it has any
    /// (docs/constraints.md): the referee then tracks the variational
    /// equilibrium, and each player projects onto its own set.
    fn constraints(&self) -> Option<Arc<crate::constraints::Constraints>> {
        None
    }

    /// The game's aggregative model, if every cost reads only its own
    /// strategy and the mean of all (docs/aggregative.md): players then
    /// run the aggregative tracker, O(d) numbers each, and the referee
    /// solves in time linear in `N`.
    fn aggregative(&self) -> Option<Arc<crate::aggregative::Model>> {
        None
    }

    /// The names of the inputs the costs read (docs/inputs.md), in order;
    /// none for most games.
    fn input_names(&self) -> Vec<String> {
        Vec::new()
    }

    /// The inputs' values at `t` into `out` (one per name).
    fn input_values(&self, _t: f64, _out: &mut [f64]) {}

    /// Whether the inputs' values are live (`--inputs live`): the driver
    /// sets them per tick ([`Game::set_input_values`]).
    fn inputs_live(&self) -> bool {
        false
    }

    /// Live values at `t` (one per name, NaN for none: the default stands
    /// in), before anything is evaluated at `t`. Shared with every cost
    /// this game made.
    fn set_input_values(&self, _t: f64, _values: &[f64]) {}

    /// The inputs player `i`'s cost reads (and receives, when live), as
    /// indices into [`Game::input_names`].
    fn inputs_of(&self, _i: PlayerId) -> Vec<usize> {
        Vec::new()
    }

    /// Player `i`'s initial estimate vector `x^i_0` (`N * d` entries), a
    /// pure function of the seed.
    fn initial_estimate(&self, i: PlayerId, seed: u64) -> Vec<f64>;

    /// A one-line human description with the parameters in force.
    fn describe(&self) -> String;
}

/// What the process of player `i` holds of a game: player `i`'s cost and
/// data, and nothing to ask for another player's. A game file's share
/// has dropped the other players' costs ([`Game::restricted_to`]); this
/// type only ever asks the game it holds for player `i`'s, so no caller
/// can reach a cost that is not there.
#[derive(Clone, Debug)]
pub struct OwnGame {
    /// The whole game, or its restriction to `id`: asked for `id`'s cost
    /// and data only.
    game: Arc<dyn Game>,
    id: PlayerId,
}

impl OwnGame {
    /// Player `id`'s share of `game` as it is (nothing dropped: the seats
    /// of one host share one game).
    pub fn new(game: Arc<dyn Game>, id: PlayerId) -> OwnGame {
        OwnGame { game, id }
    }

    /// Player `id`'s share of `game`, restricted to `id` where the game
    /// can drop the others ([`Game::restricted_to`]).
    pub fn restricted(game: &Arc<dyn Game>, id: PlayerId) -> OwnGame {
        game.restricted_to(id)
            .unwrap_or_else(|| OwnGame::new(game.clone(), id))
    }

    /// The same share with the game it holds wrapped by `wrap` (a wrapper
    /// asked, in its turn, for player `id`'s cost and data only).
    pub(crate) fn wrapped(self, wrap: impl FnOnce(Arc<dyn Game>) -> Arc<dyn Game>) -> OwnGame {
        OwnGame::new(wrap(self.game), self.id)
    }

    /// The game this share holds, for the crate's own holders of one
    /// player's run ([`crate::seat::PlayerRun`]), which ask it for that
    /// player's cost and data only.
    pub(crate) fn game(&self) -> &Arc<dyn Game> {
        &self.game
    }

    /// The player.
    pub fn id(&self) -> PlayerId {
        self.id
    }

    /// `N` and `d`.
    pub fn shape(&self) -> Shape {
        self.game.shape()
    }

    /// The player's own cost ([`Game::cost`]).
    pub fn cost(&self) -> Box<dyn PlayerCost> {
        self.game.cost(self.id)
    }

    /// The player's initial estimate ([`Game::initial_estimate`]).
    pub fn initial_estimate(&self, seed: u64) -> Vec<f64> {
        self.game.initial_estimate(self.id, seed)
    }

    /// The game's constraints as the player knows them
    /// ([`Game::constraints`]).
    pub fn constraints(&self) -> Option<Arc<crate::constraints::Constraints>> {
        self.game.constraints()
    }

    /// The game's aggregative model as the player holds it
    /// ([`Game::aggregative`]), for the crate's rules only: a restricted
    /// model holds player `id`'s constants alone, and its
    /// [`crate::aggregative::Model::cost`] is for `id`.
    pub(crate) fn aggregative(&self) -> Option<Arc<crate::aggregative::Model>> {
        self.game.aggregative()
    }

    /// The names of the game's inputs ([`Game::input_names`]).
    pub fn input_names(&self) -> Vec<String> {
        self.game.input_names()
    }

    /// Whether the inputs' values are live ([`Game::inputs_live`]).
    pub fn inputs_live(&self) -> bool {
        self.game.inputs_live()
    }

    /// The inputs the player's cost reads ([`Game::inputs_of`]).
    pub fn inputs(&self) -> Vec<usize> {
        self.game.inputs_of(self.id)
    }

    /// Live values at `t` ([`Game::set_input_values`]).
    pub fn set_input_values(&self, t: f64, values: &[f64]) {
        self.game.set_input_values(t, values)
    }

    /// The game's description ([`Game::describe`]).
    pub fn describe(&self) -> String {
        self.game.describe()
    }
}

/// The static special case: a game whose costs are frozen at instant `t0`.
#[derive(Debug)]
pub struct Frozen {
    inner: Arc<dyn Game>,
    t0: f64,
}

/// A game [`Frozen`] cannot freeze, and what of it.
#[derive(Debug, thiserror::Error)]
#[error(
    "cannot freeze {game}: its {what} would stay time-varying (a frozen game freezes costs only)"
)]
pub struct FreezeError {
    /// The game's description.
    pub game: String,
    /// What it has that freezing would drop or leave moving.
    pub what: &'static str,
}

impl Frozen {
    /// `inner` with its costs frozen at `t0`. Refused for a game with
    /// constraints, an aggregative model or inputs: the wrapper freezes
    /// costs only, and would otherwise drop those (or leave them moving)
    /// without a word.
    pub fn new(inner: Arc<dyn Game>, t0: f64) -> Result<Self, FreezeError> {
        let what = if inner.constraints().is_some() {
            Some("constraints")
        } else if inner.aggregative().is_some() {
            Some("aggregative model")
        } else if !inner.input_names().is_empty() {
            Some("inputs")
        } else {
            None
        };
        match what {
            Some(what) => Err(FreezeError {
                game: inner.describe(),
                what,
            }),
            None => Ok(Frozen { inner, t0 }),
        }
    }
}

#[derive(Debug)]
struct FrozenCost {
    inner: Box<dyn PlayerCost>,
    t0: f64,
}

impl PlayerCost for FrozenCost {
    fn partial_gradient(&self, _t: f64, x: &[f64], out: &mut [f64]) {
        self.inner.partial_gradient(self.t0, x, out)
    }
    fn gradient_rate(&self, _t: f64, _x: &[f64], out: &mut [f64]) {
        out.fill(0.0);
    }
    fn jacobian_row(&self, _t: f64, x: &[f64], out: &mut [f64]) {
        self.inner.jacobian_row(self.t0, x, out)
    }
    fn not_finite_at(&self, _t: f64, x: &[f64]) -> Option<String> {
        self.inner.not_finite_at(self.t0, x)
    }
}

impl Game for Frozen {
    fn shape(&self) -> Shape {
        self.inner.shape()
    }
    fn cost(&self, i: PlayerId) -> Box<dyn PlayerCost> {
        Box::new(FrozenCost {
            inner: self.inner.cost(i),
            t0: self.t0,
        })
    }
    fn pseudo_gradient(&self, _t: f64, x: &[f64], out: &mut [f64]) {
        self.inner.pseudo_gradient(self.t0, x, out)
    }
    fn affine_jacobian(&self) -> Option<DMatrix<f64>> {
        self.inner.affine_jacobian()
    }
    fn affine_offset(&self, _t: f64, out: &mut [f64]) {
        self.inner.affine_offset(self.t0, out)
    }
    fn constants(&self) -> MonotonicityConstants {
        self.inner.constants()
    }
    fn constants_exact(&self) -> bool {
        self.inner.constants_exact()
    }
    fn restricted_to(&self, i: PlayerId) -> Option<OwnGame> {
        let t0 = self.t0;
        let own = self.inner.restricted_to(i)?;
        Some(own.wrapped(|inner| Arc::new(Frozen { inner, t0 })))
    }
    fn initial_estimate(&self, i: PlayerId, seed: u64) -> Vec<f64> {
        self.inner.initial_estimate(i, seed)
    }
    fn describe(&self) -> String {
        format!("{} (frozen at t = {})", self.inner.describe(), self.t0)
    }
}

/// The curvature of player `i`'s own cost at `(t, x)`: the smallest
/// eigenvalue of the symmetric part of its own block of the Jacobian,
/// `d grad_i J_i / dx_i` (`d x d`), from its own rows of the Jacobian
/// ([`PlayerCost::jacobian_row`]; `x` has `N d` entries). Not finite or not
/// positive where the cost is not strongly convex in the own block there.
pub fn own_curvature(
    cost: &dyn PlayerCost,
    block: std::ops::Range<usize>,
    t: f64,
    x: &[f64],
) -> f64 {
    let n = x.len();
    let d = block.len();
    let mut rows = vec![0.0; d * n];
    cost.jacobian_row(t, x, &mut rows);
    let own = nalgebra::DMatrix::from_fn(d, d, |r, c| {
        0.5 * (rows[r * n + block.start + c] + rows[c * n + block.start + r])
    });
    if !own.iter().all(|v| v.is_finite()) {
        return f64::NAN;
    }
    own.symmetric_eigenvalues()
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod frozen_tests {
    use super::*;

    /// A game with constraints is refused by name rather than frozen
    /// without them; a plain game is frozen and keeps its constants'
    /// exactness.
    #[test]
    fn a_frozen_game_refuses_what_it_cannot_freeze() {
        let plain = crate::Settings::paper().validate().unwrap();
        let f = Frozen::new(plain.game().clone(), 3.0).unwrap();
        assert_eq!(f.constants_exact(), plain.game().constants_exact());
        let mut s = crate::Settings::paper();
        s.game = Some(crate::settings::GameText {
            path: "c.toml".into(),
            text: "players = 2\ndim = 1\n[init]\nlow = -1.0\nhigh = 1.0\n[[cost]]\nplayer = 0\nJ = \"0.5*(x0 - 1)^2\"\n[[cost]]\nplayer = 1\nJ = \"0.5*(x1 + 1)^2\"\n[[local]]\nplayer = 0\nlow = [\"0\"]\nhigh = [\"0.5\"]\n".into(),
            inputs: None,
            files: Vec::new(),
        });
        s.players = 2;
        s.dim = 1;
        let spec = s.validate().unwrap();
        let e = Frozen::new(spec.game().clone(), 3.0)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("cannot freeze game file"), "{e}");
        assert!(e.contains("its constraints would stay time-varying"), "{e}");
    }
}
