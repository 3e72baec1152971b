//! What the process of one player holds of a run before it builds its
//! player: [`PlayerRun`], made by [`RunSpec::for_player`].
//!
//! A game file restricted to player `i` keeps only player `i`'s cost (the
//! others are dropped once the whole file has been validated), so it
//! cannot answer for another player's cost nor for the pseudo-gradient. A
//! [`PlayerRun`] therefore hands out no game at all: only the settings,
//! the player's own data, a way to put a cost of the caller's own in
//! place of the player's ([`PlayerRun::with_own_cost`], the Python
//! package's gradient) and the [`PlayerSpec`] the drivers run.

use std::sync::Arc;

use crate::fingerprint::Fingerprint;
use crate::game::{Game, MonotonicityConstants, OwnGame, PlayerCost};
use crate::ids::{PlayerId, Shape};
use crate::player::Player;
use crate::settings::{ConfigError, RunSpec, Settings};

/// Player `id`'s share of a validated run ([`RunSpec::for_player`]).
#[derive(Clone, Debug)]
pub struct PlayerRun {
    /// The run, its game restricted to `id` where the game can drop the
    /// others' costs; never handed out.
    spec: RunSpec,
    id: PlayerId,
}

impl RunSpec {
    /// What the process of player `i` keeps ([`PlayerRun`]): the same run,
    /// with the game restricted to player `i`'s cost where the game can
    /// drop the others. Refused ([`ConfigError::Id`]) when `i` is no
    /// player of the run.
    pub fn for_player(&self, i: PlayerId) -> Result<PlayerRun, ConfigError> {
        let i = self.player_id(i.0)?;
        let mut spec = self.clone();
        if let Some(own) = self.game.restricted_to(i) {
            spec.game = own.game().clone();
        }
        Ok(PlayerRun { spec, id: i })
    }
}

impl PlayerRun {
    /// The player.
    pub fn id(&self) -> PlayerId {
        self.id
    }

    /// The run's settings (public: every process holds the same).
    pub fn settings(&self) -> &Settings {
        self.spec.settings()
    }

    /// `N` and `d`.
    pub fn shape(&self) -> Shape {
        self.spec.game.shape()
    }

    /// The same run with `cost` as the player's own cost (a gradient the
    /// caller computes, such as a Python function): everything else of the
    /// game (its description, constraints, inputs, initial estimate) stays
    /// the game's, so the fingerprint is the other processes'. Refused for
    /// an aggregative game, whose players read its model and no cost
    /// (docs/aggregative.md): the cost would never be asked.
    pub fn with_own_cost(mut self, cost: Box<dyn PlayerCost>) -> Result<PlayerRun, ConfigError> {
        if self.spec.game.aggregative().is_some() {
            return Err(ConfigError::GameFile(
                "an aggregative game's players read its model, not a cost: a gradient of your own cannot play it".into(),
            ));
        }
        self.spec.game = Arc::new(OwnCost {
            inner: self.spec.game.clone(),
            id: self.id,
            cost: Arc::new(std::sync::Mutex::new(cost)),
        });
        Ok(self)
    }

    /// What the player's process runs ([`RunSpec::player_spec`]).
    pub fn player_spec(&self) -> Result<PlayerSpec, ConfigError> {
        self.spec.player_spec(self.id)
    }
}

/// A game with player `id`'s cost replaced: every cost of `id` it hands
/// out (the correction rule's, the dual steps' curvature) is the one
/// given. Every other capability is the inner game's, forwarded one by
/// one (none dropped).
#[derive(Debug)]
struct OwnCost {
    inner: Arc<dyn Game>,
    id: PlayerId,
    cost: Arc<std::sync::Mutex<Box<dyn PlayerCost>>>,
}

/// The given cost, shared by every handle [`OwnCost::cost`] made.
#[derive(Debug)]
struct Shared(Arc<std::sync::Mutex<Box<dyn PlayerCost>>>);

impl Shared {
    fn with<R>(&self, f: impl FnOnce(&dyn PlayerCost) -> R) -> R {
        f(self.0.lock().unwrap_or_else(|e| e.into_inner()).as_ref())
    }
}

impl PlayerCost for Shared {
    fn partial_gradient(&self, t: f64, x: &[f64], out: &mut [f64]) {
        self.with(|c| c.partial_gradient(t, x, out))
    }
    fn gradient_rate(&self, t: f64, x: &[f64], out: &mut [f64]) {
        self.with(|c| c.gradient_rate(t, x, out))
    }
    fn jacobian_row(&self, t: f64, x: &[f64], out: &mut [f64]) {
        self.with(|c| c.jacobian_row(t, x, out))
    }
    fn not_finite_at(&self, t: f64, x: &[f64]) -> Option<String> {
        self.with(|c| c.not_finite_at(t, x))
    }
}

impl Game for OwnCost {
    fn shape(&self) -> Shape {
        self.inner.shape()
    }
    fn cost(&self, i: PlayerId) -> Box<dyn PlayerCost> {
        match i == self.id {
            true => Box::new(Shared(self.cost.clone())),
            false => self.inner.cost(i),
        }
    }
    fn pseudo_gradient(&self, t: f64, x: &[f64], out: &mut [f64]) {
        self.inner.pseudo_gradient(t, x, out)
    }
    fn affine_jacobian(&self) -> Option<nalgebra::DMatrix<f64>> {
        self.inner.affine_jacobian()
    }
    fn affine_offset(&self, t: f64, out: &mut [f64]) {
        self.inner.affine_offset(t, out)
    }
    fn constants(&self) -> MonotonicityConstants {
        self.inner.constants()
    }
    fn constants_exact(&self) -> bool {
        self.inner.constants_exact()
    }
    // Already restricted: nothing more to drop (`restricted_to` stays
    // `None`, so the player is built from this game, own cost included).
    fn constraints(&self) -> Option<Arc<crate::constraints::Constraints>> {
        self.inner.constraints()
    }
    fn aggregative(&self) -> Option<Arc<crate::aggregative::Model>> {
        self.inner.aggregative()
    }
    fn input_names(&self) -> Vec<String> {
        self.inner.input_names()
    }
    fn input_values(&self, t: f64, out: &mut [f64]) {
        self.inner.input_values(t, out)
    }
    fn inputs_live(&self) -> bool {
        self.inner.inputs_live()
    }
    fn set_input_values(&self, t: f64, values: &[f64]) {
        self.inner.set_input_values(t, values)
    }
    fn inputs_of(&self, i: PlayerId) -> Vec<usize> {
        self.inner.inputs_of(i)
    }
    fn initial_estimate(&self, i: PlayerId, seed: u64) -> Vec<f64> {
        self.inner.initial_estimate(i, seed)
    }
    fn describe(&self) -> String {
        self.inner.describe()
    }
}

impl RunSpec {
    /// What the process of player `i` holds ([`PlayerSpec`]): the public
    /// settings, the fingerprint every process compares, and the player
    /// built from only its own cost (a game file's other costs are dropped
    /// first). Refused ([`ConfigError::Id`]) when `i` is no player of the
    /// run.
    pub fn player_spec(&self, i: PlayerId) -> Result<PlayerSpec, ConfigError> {
        let refused = ConfigError::Id {
            players: self.settings.players,
            got: i.0,
        };
        self.specs(&[i], true)
            .and_then(|mut s| s.pop())
            .ok_or(refused)
    }

    /// What a host of players `ids` holds ([`PlayerSpec`] each): as
    /// [`RunSpec::player_spec`], but the seats share the settings and the
    /// game instead of a restriction each (at N = 1,000 a restricted game
    /// file still holds the referee's `(N d)^2` Jacobian). Refused
    /// ([`ConfigError::Ids`]) when an id is no player of the run.
    pub fn host_specs(&self, ids: &[PlayerId]) -> Result<Vec<PlayerSpec>, ConfigError> {
        self.specs(ids, false).ok_or(ConfigError::Ids {
            players: self.settings.players,
        })
    }

    fn specs(&self, ids: &[PlayerId], restrict: bool) -> Option<Vec<PlayerSpec>> {
        if ids.iter().any(|i| i.0 as usize >= self.settings.players) {
            return None;
        }
        let settings = Arc::new(self.settings.clone());
        let fingerprint = Fingerprint::of_spec(self);
        let iterate_len = self.iterate_len();
        let seat = |i: PlayerId| {
            let game = match restrict {
                true => OwnGame::restricted(&self.game, i),
                false => OwnGame::new(self.game.clone(), i),
            };
            let live = match game.inputs_live() {
                true => Some(game.inputs())
                    .filter(|w| !w.is_empty())
                    .map(|w| (game.clone(), w, game.input_names().len())),
                false => None,
            };
            PlayerSpec {
                settings: settings.clone(),
                fingerprint: fingerprint.clone(),
                iterate_len,
                player: self.player_of(&game),
                live,
            }
        };
        Some(ids.iter().map(|&i| seat(i)).collect())
    }
}

/// A game with live inputs that a player reads: the player's share of the
/// game (whose inputs the player's cost shares), which inputs, and how
/// many there are in all.
pub type LiveInputs = (OwnGame, Vec<usize>, usize);

/// What a player process holds of a run for one of its players
/// ([`RunSpec::player_spec`]): the public settings, the fingerprint
/// every process compares, and the player itself, built from its own cost
/// only. There is no game here to ask for another player's cost.
#[derive(Debug)]
pub struct PlayerSpec {
    settings: Arc<Settings>,
    fingerprint: Fingerprint,
    iterate_len: usize,
    player: Player,
    /// The player's live inputs, if its cost reads any: the handle that
    /// sets their values (the game is the player's restriction).
    live: Option<LiveInputs>,
}

impl PlayerSpec {
    /// The player's id.
    pub fn id(&self) -> PlayerId {
        self.player.id()
    }

    /// The run's settings (public: every process holds the same).
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// What every process's tokens carry.
    pub fn fingerprint(&self) -> &Fingerprint {
        &self.fingerprint
    }

    /// Entries of one correction iterate on the wire
    /// ([`RunSpec::iterate_len`]).
    pub fn iterate_len(&self) -> usize {
        self.iterate_len
    }

    /// The player, and its live inputs' handle, to drive.
    pub fn into_player(self) -> (Player, Option<LiveInputs>) {
        (self.player, self.live)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::game::PlayerCost;

    #[derive(Debug)]
    struct Zero;

    impl PlayerCost for Zero {
        fn partial_gradient(&self, _t: f64, _x: &[f64], out: &mut [f64]) {
            out.fill(0.0);
        }
    }

    const GAME: &str = "players = 3\ndim = 1\n[init]\nlow = -1.0\nhigh = 1.0\n[[cost]]\nplayer = 0\nJ = \"0.5*(x0 - sin(t))^2 + 0.1*x0*x1\"\n[[cost]]\nplayer = 1\nJ = \"0.5*(x1 - cos(t))^2 + 0.1*x1*x2\"\n[[cost]]\nplayer = 2\nJ = \"0.5*(x2 - 1)^2 + 0.1*x2*x0\"\n";

    fn spec() -> RunSpec {
        let mut s = Settings::paper();
        s.game = Some(crate::settings::GameText {
            path: "g.toml".into(),
            text: GAME.into(),
            inputs: None,
            files: Vec::new(),
        });
        s.players = 3;
        s.dim = 1;
        s.validate().unwrap()
    }

    /// A player's share of a game file runs its player, with the file's
    /// cost or one of the caller's, and the fingerprint the other
    /// processes compare; an id of no player is refused by name.
    #[test]
    fn a_players_share_builds_its_player_with_the_same_fingerprint() {
        let spec = spec();
        let whole = spec.player_spec(PlayerId(1)).unwrap();
        let share = spec.for_player(PlayerId(1)).unwrap();
        assert_eq!(share.shape(), spec.game().shape());
        let own = share.player_spec().unwrap();
        assert_eq!(own.fingerprint(), whole.fingerprint());
        let mine = share.with_own_cost(Box::new(Zero)).unwrap();
        let theirs = mine.player_spec().unwrap();
        assert_eq!(theirs.fingerprint(), whole.fingerprint());
        assert_eq!(theirs.id(), PlayerId(1));
        let e = spec.for_player(PlayerId(3)).unwrap_err().to_string();
        assert_eq!(e, "invalid `id`: must be in 0..3, got 3");
    }

    /// A player's share of a game file, restricted (its process's) or not
    /// (a host's seats'), answers for that player's cost and initial
    /// estimate as the whole game does, and so does a frozen game's.
    #[test]
    fn a_share_answers_for_its_own_player_as_the_whole_game_does() {
        use crate::game::{Frozen, OwnGame};
        let spec = spec();
        let whole = spec.game();
        let frozen: Arc<dyn Game> = Arc::new(Frozen::new(whole.clone(), 1.0).unwrap());
        let x = [0.3, -0.2, 0.7];
        let grad = |c: Box<dyn PlayerCost>| {
            let mut out = [f64::NAN];
            c.partial_gradient(1.0, &x, &mut out);
            out[0]
        };
        for id in spec.ids() {
            let restricted = OwnGame::restricted(whole, id);
            for share in [restricted.clone(), OwnGame::new(whole.clone(), id)] {
                assert_eq!(share.id(), id);
                assert_eq!(grad(share.cost()), grad(whole.cost(id)));
                assert_eq!(share.initial_estimate(7), whole.initial_estimate(id, 7));
            }
            assert_eq!(restricted.describe(), whole.describe());
            // Frozen at t = 1, where the gradients above are taken.
            let cold = OwnGame::restricted(&frozen, id);
            assert_eq!(grad(cold.cost()), grad(whole.cost(id)));
        }
    }

    /// Every cost of the player the wrapper hands out is the given one
    /// (the rule's and the dual steps' alike), the others' the game's.
    #[test]
    fn every_handle_of_the_own_cost_is_the_given_one() {
        let spec = spec();
        let g = OwnCost {
            inner: spec.game().clone(),
            id: PlayerId(1),
            cost: Arc::new(std::sync::Mutex::new(Box::new(Zero))),
        };
        let x = [0.3, -0.2, 0.7];
        let grad = |c: Box<dyn PlayerCost>| {
            let mut out = [f64::NAN];
            c.partial_gradient(1.0, &x, &mut out);
            out[0]
        };
        assert_eq!(
            (grad(g.cost(PlayerId(1))), grad(g.cost(PlayerId(1)))),
            (0.0, 0.0)
        );
        assert_eq!(
            grad(g.cost(PlayerId(0))),
            grad(spec.game().cost(PlayerId(0)))
        );
        assert_ne!(grad(g.cost(PlayerId(0))), 0.0);
        assert_eq!(g.describe(), spec.game().describe());
    }
}
