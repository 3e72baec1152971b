//! A validated run ([`RunSpec`]) and what each process builds from it:
//! the players and the referee (a player process's
//! [`crate::seat::PlayerSpec`] is built in [`crate::seat`]).

use std::sync::Arc;

use super::{ConfigError, Settings, MAX_TRACE_STRATEGIES};
use crate::constraints::dual::DualSteps;
use crate::constraints::OwnConstraints;
use crate::coordinator::{Coordinator, CoordinatorError};
use crate::game::{Game, OwnGame};
use crate::graph::Graph;
use crate::ids::PlayerId;
use crate::player::rules::{DualSettings, RuleEntry, RuleSetup};
use crate::player::Player;
use crate::predictor::{Predictor, PredictorSetup};

/// Validated settings with the game and graph they define.
#[derive(Clone, Debug)]
pub struct RunSpec {
    /// The validated settings.
    pub(crate) settings: Settings,
    /// The game (the referee's whole game; a player process holds its restriction).
    pub(crate) game: Arc<dyn Game>,
    /// The communication graph.
    pub(crate) graph: Graph,
    /// The description of a game of your own ([`Settings::validate_with`]),
    /// which every process of a run must agree on.
    pub(crate) custom_game: Option<String>,
    /// A predictor of your own ([`RunSpec::with_predictor`]).
    pub(crate) custom_predictor: Option<CustomPredictor>,
}

/// How a player's builds its predictor.
pub type BuildPredictor = dyn Fn(&PredictorSetup<'_>) -> Box<dyn Predictor> + Send + Sync;

/// A predictor of your own: a name (for summaries and the settings
/// fingerprint), the exchanges it adds per tick, and how each player
/// builds its own instance.
#[derive(Clone)]
pub struct CustomPredictor {
    /// Its name.
    pub name: String,
    /// Must equal what the built predictors' [`Predictor::rounds`] say.
    pub rounds: u32,
    /// Builds player `setup.id`'s instance.
    pub build: Arc<BuildPredictor>,
}

impl std::fmt::Debug for CustomPredictor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CustomPredictor")
            .field("name", &self.name)
            .field("rounds", &self.rounds)
            .finish_non_exhaustive()
    }
}

impl RunSpec {
    /// The validated settings (read only: a spec is made by
    /// [`Settings::validate`], and what was checked stays true).
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The game (the referee's whole game).
    pub fn game(&self) -> &Arc<dyn Game> {
        &self.game
    }

    /// The communication graph.
    pub fn graph(&self) -> &Graph {
        &self.graph
    }

    /// The description of a game of your own, if it is one.
    pub fn custom_game(&self) -> Option<&str> {
        self.custom_game.as_deref()
    }

    /// A predictor of your own, if one runs.
    pub fn custom_predictor(&self) -> Option<&CustomPredictor> {
        self.custom_predictor.as_ref()
    }

    /// The same run with the game wrapped by `wrap` (a game of the same
    /// shape that changes what some costs compute: a frozen game, a
    /// gradient from Python). Refused (`None`) when the wrapper's shape
    /// differs, which validation could not have allowed.
    pub fn wrap_game(
        mut self,
        wrap: impl FnOnce(Arc<dyn Game>) -> Arc<dyn Game>,
    ) -> Option<RunSpec> {
        let shape = self.game.shape();
        self.game = wrap(self.game.clone());
        (self.game.shape() == shape).then_some(self)
    }

    /// Player `i`, holding only its own cost and initial estimate.
    pub fn player(&self, i: PlayerId) -> Player {
        self.player_of(&OwnGame::new(self.game.clone(), i))
    }

    /// The player of `game`'s share (of this spec's game or of its
    /// restriction to the player).
    pub(crate) fn player_of(&self, game: &OwnGame) -> Player {
        let i = game.id();
        let s = &self.settings;
        let setup = PredictorSetup {
            shape: game.shape(),
            id: i,
            graph: &self.graph,
            q: s.q,
            h: s.h,
            eps: s.eps,
        };
        let predictor = match &self.custom_predictor {
            Some(c) => (c.build)(&setup),
            None => s.predictor.build(&setup),
        };
        let (rule, x0) = (self.rule().build)(&RuleSetup {
            duals: self.into(),
            game,
            id: i,
            alpha: s.alpha,
            eps: s.eps,
            seed: s.seed,
        });
        Player::new(
            i,
            game.shape(),
            rule,
            self.graph.neighbours(i),
            s.correction(),
            predictor,
            &x0,
        )
        .ending_at(s.ticks)
        .reporting_every(s.policy.report_every)
        .sampled_every(s.h)
    }

    /// Whether rows carry a `violation` column: a game with local sets or
    /// shared constraints (per-player or aggregative).
    pub fn has_violation(&self) -> bool {
        self.game.constraints().is_some()
            || self
                .game
                .aggregative()
                .is_some_and(|m| m.has_boxes() || m.multipliers() > 0)
    }

    /// Refuses trace columns of every strategy (`--trace-strategies`) past
    /// [`MAX_TRACE_STRATEGIES`] of them: a row would be longer than a
    /// person reads or a plot draws.
    pub fn check_trace_strategies(&self) -> Result<(), ConfigError> {
        let n = self.game.shape().len();
        if n > MAX_TRACE_STRATEGIES {
            return Err(ConfigError::Range {
                field: "trace_strategies",
                allowed: "off past N d = 10,000 strategies (each row would carry 2 N d numbers): use the Python package's arrays (`nashtrack.sim(..., trace_strategies=True)`, docs/python.md) for the strategies of a large game, or the watch page's sample of players",
                got: format!("on with N d = {n}"),
            });
        }
        Ok(())
    }

    /// The correction rule the players run ([`crate::player::rules::REGISTRY`]).
    pub fn rule(&self) -> &'static RuleEntry {
        crate::player::rules::rule_of(self.game.as_ref())
    }

    /// Entries of a player's state, and of a full report
    /// ([`crate::player::CorrectionRule::state_len`]).
    pub fn state_len(&self) -> usize {
        (self.rule().lens)(self.game.as_ref()).0
    }

    /// Player `game.id()`'s dual steps ([`DualSettings::steps`]).
    pub fn dual_steps(&self, game: &OwnGame, own: &OwnConstraints) -> DualSteps {
        DualSettings::from(self).steps(game, own)
    }

    /// Player `id` of the run, refused ([`ConfigError::Id`]) when the run
    /// has no such player: every driver's check of `--id`.
    pub fn player_id(&self, id: u32) -> Result<PlayerId, ConfigError> {
        match (id as usize) < self.settings.players {
            true => Ok(PlayerId(id)),
            false => Err(ConfigError::Id {
                players: self.settings.players,
                got: id,
            }),
        }
    }

    /// Runs `predictor` instead of the settings' one.
    pub fn with_predictor(mut self, predictor: CustomPredictor) -> RunSpec {
        self.custom_predictor = Some(predictor);
        self
    }

    /// Entries of one correction iterate on the wire
    /// ([`Player::iterate_len`]).
    pub fn iterate_len(&self) -> usize {
        (self.rule().lens)(self.game.as_ref()).1
    }

    /// Exchanges per tick: the predictor's rounds plus the correction steps.
    pub fn steps_per_tick(&self) -> u32 {
        match &self.custom_predictor {
            Some(c) => c.rounds + self.settings.tau,
            None => self.settings.steps_per_tick(),
        }
    }

    /// The predictor's name, as summaries and fingerprints show it.
    pub fn predictor_name(&self) -> String {
        match &self.custom_predictor {
            Some(c) => c.name.clone(),
            None => self.settings.predictor.name(),
        }
    }

    /// The referee.
    pub fn coordinator(&self) -> Result<Coordinator, CoordinatorError> {
        let s = &self.settings;
        Ok(
            Coordinator::new(self.game.clone(), s.ticks, s.h, self.steps_per_tick())?
                .with_report_every(s.policy.report_every)
                .with_neighbours(
                    self.ids()
                        .map(|i| self.graph.neighbours(i).iter().map(|&(j, _)| j).collect())
                        .collect(),
                ),
        )
    }

    /// All players' ids.
    pub fn ids(&self) -> impl Iterator<Item = PlayerId> {
        (0..self.settings.players as u32).map(PlayerId)
    }
}

/// What a rule with multipliers resolves its dual steps from.
impl<'a> From<&'a RunSpec> for DualSettings<'a> {
    fn from(spec: &'a RunSpec) -> Self {
        let s = &spec.settings;
        DualSettings {
            sigma: s.sigma,
            zeta: s.zeta,
            eps: s.eps,
            seed: s.seed,
            graph: &spec.graph,
        }
    }
}
