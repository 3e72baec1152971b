//! Run settings, validated once, and the objects built from them.

use std::sync::Arc;

use crate::game::Game;
use crate::games::{self, ScenarioKind};
use crate::graph::{Graph, GraphKind};
use crate::ids::PlayerId;
use crate::player::{Correction, WINDOW};
use crate::policy::RunPolicy;
use crate::predictor::PredictorKind;

mod spec;

pub use spec::{BuildPredictor, CustomPredictor, RunSpec};

/// Everything that defines a run. Every driver (simulator, player process,
/// coordinator process) builds its state machines from the same value.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// The built-in game, unless `game` is set.
    pub scenario: ScenarioKind,
    /// A game file, instead of the scenario (its path and its text, as
    /// read when the settings were made).
    pub game: Option<GameText>,
    /// The communication graph.
    pub graph: GraphKind,
    /// `N`, the number of players.
    pub players: usize,
    /// Strategy dimension `d` (fixed by `robots` and `cournot`).
    pub dim: usize,
    /// The prediction rule.
    pub predictor: PredictorKind,
    /// DPCA's interpolation depth `q`.
    pub q: usize,
    /// The consensus step `alpha`.
    pub alpha: f64,
    /// The gradient step `eps`.
    pub eps: f64,
    /// The sampling period `h` (seconds).
    pub h: f64,
    /// Correction steps per tick `tau`.
    pub tau: u32,
    /// The dual step `sigma` of the shared constraints' multipliers
    /// (constrained games; docs/constraints.md). `None`: each player
    /// derives its own from `eps`, the graph and its own cost and rows
    /// ([`DualSteps::derived`](crate::constraints::dual::DualSteps::derived)).
    pub sigma: Option<f64>,
    /// The consensus step `zeta` of the multipliers' auxiliary variables.
    /// `None`: derived from the graph ([`DualSteps::derived`](crate::constraints::dual::DualSteps::derived)).
    pub zeta: Option<f64>,
    /// Ticks after tick 0.
    pub ticks: u64,
    /// Seed of the initial estimates (and of random games).
    pub seed: u64,
    /// How the processes of the run wait for each other, what a lost
    /// player does to the run, and the pacing ([`RunPolicy`]).
    pub policy: RunPolicy,
}

impl Settings {
    /// The paper's printed settings for Section 5: robots, N = 5, ring,
    /// q = 400, alpha = 0.05, eps = 0.01, h = 0.1, tau = 1. The paper does
    /// not print a horizon; 3000 ticks are 300 s, long enough for the
    /// slowest intruder period (2 pi 20 s).
    pub fn paper() -> Self {
        Settings {
            scenario: ScenarioKind::Robots,
            game: None,
            graph: GraphKind::Ring,
            players: 5,
            dim: 2,
            predictor: PredictorKind::Dpca,
            q: 400,
            alpha: 0.05,
            eps: 0.01,
            h: 0.1,
            tau: 1,
            sigma: None,
            zeta: None,
            ticks: 3000,
            seed: 0,
            policy: RunPolicy::default(),
        }
    }

    /// Checks every field, naming the first bad one and its allowed range,
    /// and builds the game and the graph.
    pub fn validate(&self) -> Result<RunSpec, ConfigError> {
        let positive = |field: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::Range {
                    field,
                    allowed: "a finite number > 0",
                    got: shown(v),
                })
            }
        };
        positive("alpha", self.alpha)?;
        positive("eps", self.eps)?;
        positive("h", self.h)?;
        // Drivers turn h into a `Duration` (nanoseconds, at most ~5.8e11
        // s) and print `t = k h` in every row: a period outside [1 ns,
        // 1e6 s] is no sampling period, whatever the number of ticks.
        if !(MIN_H..=MAX_H).contains(&self.h) {
            return Err(ConfigError::Range {
                field: "h",
                allowed: "a number of seconds in [1e-9, 1e6]",
                got: shown(self.h),
            });
        }
        if let Some(sigma) = self.sigma {
            positive("sigma", sigma)?;
        }
        if let Some(zeta) = self.zeta {
            positive("zeta", zeta)?;
        }
        self.policy.validate()?;
        let int = |field: &'static str, v: u64, (lo, hi): (u64, u64)| {
            if (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(ConfigError::Int {
                    field,
                    lo,
                    hi,
                    got: v,
                })
            }
        };
        let aggregative = self
            .game
            .as_ref()
            .is_some_and(|g| crate::aggregative::file::is_aggregative(&g.text));
        let players = match aggregative {
            true => (
                MIN_PLAYERS as u64,
                crate::aggregative::MAX_AGGREGATIVE_PLAYERS as u64,
            ),
            false => PLAYERS,
        };
        int("players", self.players as u64, players)?;
        int("q", self.q as u64, Q)?;
        int("tau", self.tau as u64, TAU)?;
        int("ticks", self.ticks, TICKS)?;
        int("dim", self.dim as u64, DIM)?;
        int("seed", self.seed, SEED)?;
        let file_game = match &self.game {
            Some(g) => Some(self.file_game(g)?),
            None => None,
        };
        if let Some(fixed) = self.scenario.fixed_dim().filter(|_| file_game.is_none()) {
            if self.dim != fixed {
                return Err(ConfigError::FixedDim {
                    scenario: self.scenario.name(),
                    dim: fixed,
                    got: self.dim,
                });
            }
        }
        if (self.ticks as f64) * self.h > 1e12 {
            return Err(ConfigError::Range {
                field: "h",
                allowed: "ticks * h <= 1e12",
                got: shown(self.h),
            });
        }
        let memory = self.predictor.memory(self.q);
        if let Some(g) = file_game.as_ref().filter(|g| g.aggregative().is_some()) {
            self.check_aggregative(g.as_ref())?;
        }
        let graph = Graph::new(&self.graph, self.players)?;
        // Every player holds N*d entries per history slot, per inbox slot
        // (`WINDOW` per neighbour, two more with prediction rounds), for its
        // estimate, the next iterate and the coordinator's copy of its
        // report; a predictor with rounds adds its shared vector and `d`
        // Jacobian rows.
        let n = (self.players * self.dim) as f64;
        let rounds = self.predictor.rounds() > 0;
        let per_neighbour = WINDOW + if rounds { 2 } else { 0 };
        let inbox_slots: usize = (0..self.players as u32)
            .map(|i| graph.neighbours(PlayerId(i)).len() * per_neighbour)
            .sum();
        let own = memory + 3 + if rounds { 1 + self.dim } else { 0 };
        let bytes = match file_game.as_ref().and_then(|g| g.aggregative()) {
            // An aggregative game's players hold their state ([x_i, s_i],
            // 2d) and iterates (d + 2m) of O(d); the referee and the
            // coordinator O(N d) each.
            Some(m) => {
                let d = self.dim as f64;
                let wire = d + 2.0 * m.multipliers() as f64;
                let state = (own + 1) as f64 * 2.0 * d * self.players as f64;
                let referee = 10.0 * n + (m.multipliers() as f64 + 1.0) * n;
                // A player machine's own overhead: buffers, their headers.
                let machines = self.players as f64 * 1024.0 / 8.0;
                (state + inbox_slots as f64 * wire + referee + machines) * 8.0
            }
            None => {
                let per_player = own as f64 * self.players as f64 + inbox_slots as f64;
                // The game and the referee hold dense (N d)^2 matrices
                // besides: the Jacobian (its rows spread over the players'
                // costs) and the solver's LU factors and their copy.
                per_player * n * 8.0 + 3.0 * n * n * 8.0
            }
        };
        if bytes > MAX_STATE_BYTES {
            return Err(ConfigError::TooLarge {
                bytes,
                limit: MAX_STATE_BYTES,
            });
        }
        let game = match file_game {
            Some(g) => g,
            None => games::build(self.scenario, self.players, self.dim, self.seed),
        };
        self.check_constrained(game.as_ref(), &graph)?;
        Ok(RunSpec {
            settings: self.clone(),
            game,
            graph,
            custom_game: None,
            custom_predictor: None,
        })
    }

    /// What an aggregative game needs of the other settings: a predictor
    /// without prediction rounds (the model-based ones read a player's
    /// Jacobian rows of the whole profile, which an aggregative player
    /// does not hold).
    fn check_aggregative(&self, _game: &dyn Game) -> Result<(), ConfigError> {
        if self.predictor.rounds() > 0 {
            return Err(ConfigError::Range {
                field: "predictor",
                allowed: "dpca, none or damped for an aggregative game (the model-based newton and taylor read each player's Jacobian rows of the whole profile, which an aggregative player does not hold; docs/aggregative.md)",
                got: self.predictor.name(),
            });
        }
        Ok(())
    }

    /// The game of file `g`, with its inputs' recording or live values,
    /// checked against the settings' players and dimension.
    fn file_game(&self, g: &GameText) -> Result<Arc<dyn Game>, ConfigError> {
        use crate::games::file::GameFileError;
        use crate::inputs::Recording;
        let file = |e: GameFileError| ConfigError::GameFile(e.to_string());
        // Either kind of file takes its inputs the same way, once it has
        // parsed.
        fn fed<G>(
            game: G,
            source: Option<&InputsText>,
            as_live: impl Fn(&G) -> Result<G, GameFileError>,
            recorded: impl Fn(&G, Arc<Recording>) -> Result<G, GameFileError>,
        ) -> Result<G, ConfigError> {
            let inputs = |e: GameFileError| ConfigError::Inputs(e.to_string());
            match source {
                None => Ok(game),
                Some(InputsText::Live) => as_live(&game).map_err(inputs),
                Some(InputsText::Recording { path, text }) => {
                    let rec = Recording::parse(path, text).map_err(ConfigError::Inputs)?;
                    recorded(&game, Arc::new(rec)).map_err(inputs)
                }
            }
        }
        let source = g.inputs.as_deref();
        // The costs at the run's own instants, as the sets are in
        // `check_constrained`: one check for every command and either kind
        // of file.
        let at_run = |(k, e): (u64, String)| {
            let e = format!("{}: {e} (tick {k} of the run, h = {})", g.path, self.h);
            match source {
                Some(_) => ConfigError::Inputs(e),
                None => ConfigError::GameFile(e),
            }
        };
        let game: Arc<dyn Game> = if crate::aggregative::file::is_aggregative(&g.text) {
            let files = |name: &str| -> Result<String, String> {
                g.files
                    .iter()
                    .find(|(n, _)| n == name)
                    .map(|(_, t)| t.clone())
                    .ok_or_else(|| format!("{name} was not read with the game file"))
            };
            use crate::aggregative::file::AggregativeGame as A;
            let game = A::parse(&g.path, &g.text, &files).map_err(file)?;
            let game = fed(game, source, A::with_live_inputs, A::with_recording)?;
            game.check_run(self.ticks, self.h).map_err(at_run)?;
            Arc::new(game)
        } else {
            use crate::games::file::FileGame as F;
            let game = F::parse(&g.path, &g.text).map_err(file)?;
            let game = fed(game, source, F::with_live_inputs, F::with_recording)?;
            game.check_run(self.ticks, self.h).map_err(at_run)?;
            Arc::new(game)
        };
        let shape = game.shape();
        if (shape.players, shape.dim) != (self.players, self.dim) {
            return Err(ConfigError::GameFile(format!(
                "{} defines {} players of dimension {}, the settings say {} of {}",
                g.path, shape.players, shape.dim, self.players, self.dim
            )));
        }
        Ok(game)
    }

    /// Validates the settings for a game of your own (a type of yours
    /// implementing [`Game`]): `players` and `dim` are taken from its
    /// shape, the scenario and any game file are ignored, and everything
    /// else is checked as by [`Settings::validate`].
    pub fn validate_with(&self, game: Arc<dyn Game>) -> Result<RunSpec, ConfigError> {
        let shape = game.shape();
        let mut s = self.clone();
        s.players = shape.players;
        s.dim = shape.dim;
        s.game = None;
        s.scenario = ScenarioKind::Quadratic;
        let mut spec = s.validate()?;
        self.check_constrained(game.as_ref(), &spec.graph)?;
        spec.custom_game = Some(game.describe());
        spec.game = game;
        Ok(spec)
    }

    /// What a constrained game needs of the other settings: a predictor
    /// without prediction rounds, and dual steps inside the range where the
    /// multipliers' consensus is stable (`zeta lambda_N < 1`,
    /// `sigma lambda_N < 2`, `lambda_N` the Laplacian's largest
    /// eigenvalue; docs/constraints.md).
    fn check_constrained(&self, game: &dyn Game, graph: &Graph) -> Result<(), ConfigError> {
        if !game.input_names().is_empty() && self.predictor.rounds() > 0 {
            return Err(ConfigError::Range {
                field: "predictor",
                allowed: "dpca, none or damped for a game with inputs (the model-based newton and taylor need d/dt of the costs, which inputs do not have; docs/inputs.md)",
                got: self.predictor.name(),
            });
        }
        if game.aggregative().is_some_and(|m| m.multipliers() > 0) {
            self.check_dual_steps(graph)?;
        }
        let Some(c) = game.constraints() else {
            return Ok(());
        };
        // The file checked its sets over its [check] window; the run's
        // own instants `k h` are checked here, the same for every command
        // (`sim`, `theory`, `launch`, every process): a set that is
        // degenerate at one tick only (a zero normal at t = 50, an
        // intersection that is a single point) is refused before the run.
        c.check_ticks(self.ticks, self.h).map_err(|(k, e)| {
            let file = self.game.as_ref().map_or("the game", |g| g.path.as_str());
            ConfigError::GameFile(format!("{file}: {e} (tick {k} of the run, h = {})", self.h))
        })?;
        // By kind, not by rounds: newton:0 and taylor:0 exchange nothing
        // but model an unconstrained equilibrium's velocity all the same.
        if matches!(
            self.predictor,
            PredictorKind::Newton { .. } | PredictorKind::Taylor { .. }
        ) || self.predictor.rounds() > 0
        {
            return Err(ConfigError::Range {
                field: "predictor",
                allowed: "dpca, none or damped for a constrained game (the model-based newton and taylor track an unconstrained equilibrium's velocity; docs/constraints.md)",
                got: self.predictor.name(),
            });
        }
        if c.multipliers() > 0 {
            self.check_dual_steps(graph)?;
        }
        Ok(())
    }

    /// The dual steps given inside the range where the multipliers'
    /// consensus is stable (`zeta lambda_N < 1`, `sigma lambda_N < 2`);
    /// derived steps are inside by construction.
    fn check_dual_steps(&self, graph: &Graph) -> Result<(), ConfigError> {
        {
            let (_, lambda_n) = graph.spectrum();
            if let Some(zeta) = self.zeta.filter(|z| z * lambda_n >= 1.0) {
                return Err(ConfigError::Range {
                    field: "zeta",
                    allowed: "below 1 / lambda_N of the graph's Laplacian for a game with shared constraints",
                    got: format!("{} (lambda_N = {lambda_n:.4})", shown(zeta)),
                });
            }
            if let Some(sigma) = self.sigma.filter(|s| s * lambda_n >= 2.0) {
                return Err(ConfigError::Range {
                    field: "sigma",
                    allowed: "below 2 / lambda_N of the graph's Laplacian for a game with shared constraints",
                    got: format!("{} (lambda_N = {lambda_n:.4})", shown(sigma)),
                });
            }
        }
        Ok(())
    }

    /// Neighbour exchanges per tick: the predictor's rounds plus the
    /// correction steps.
    pub fn steps_per_tick(&self) -> u32 {
        self.predictor.rounds() + self.tau
    }

    /// The step sizes and rounds of the correction step.
    pub fn correction(&self) -> Correction {
        Correction {
            alpha: self.alpha,
            eps: self.eps,
            tau: self.tau,
        }
    }
}

/// A game file's path and text.
#[derive(Clone, Debug, PartialEq)]
pub struct GameText {
    /// The path the file was read from.
    pub path: String,
    /// Its text.
    pub text: String,
    /// Where its inputs' values come from (`--inputs`, docs/inputs.md).
    /// It belongs to the game: the fingerprint counts it with the game's
    /// text. Boxed: most settings have none.
    pub inputs: Option<Box<InputsText>>,
    /// The files the game names (an aggregative game's `[player_params]
    /// csv`), as `(name in the game file, text)`: part of the game, and
    /// of its fingerprint.
    pub files: Vec<(String, String)>,
}

/// Where a game file's inputs' values come from.
#[derive(Clone, Debug, PartialEq)]
pub enum InputsText {
    /// `--inputs live`: published while the run goes.
    Live,
    /// `--inputs FILE.csv`: a recording, its path and its text.
    Recording {
        /// The path it was read from.
        path: String,
        /// Its text.
        text: String,
    },
}

/// `inputs = "live"` in a run file (`--inputs live`): the game's inputs
/// are published while the run goes (docs/inputs.md), not read from a
/// recording.
pub const LIVE: &str = "live";

/// The shortest sampling period `h`, in seconds (a `Duration`'s resolution).
pub const MIN_H: f64 = 1e-9;
/// The longest sampling period `h`, in seconds.
pub const MAX_H: f64 = 1e6;

pub use crate::numbers::shown;

/// The most strategies (`N d`) a trace may carry as columns
/// ([`RunSpec::check_trace_strategies`]).
pub const MAX_TRACE_STRATEGIES: usize = 10_000;

pub use crate::ids::{MAX_DIM, MAX_PLAYERS, MIN_PLAYERS};
/// The allowed ranges of the integer settings.
const PLAYERS: (u64, u64) = (MIN_PLAYERS as u64, MAX_PLAYERS as u64);
const DIM: (u64, u64) = (1, MAX_DIM as u64);
const Q: (u64, u64) = (1, 1_000_000);
const TAU: (u64, u64) = (1, 1_000_000);
const TICKS: (u64, u64) = (0, 1_000_000_000);
/// The run file is TOML, whose integers are 64-bit signed.
const SEED: (u64, u64) = (0, i64::MAX as u64);
/// Upper bound on the whole run's estimate state and dense matrices, in
/// bytes (4 GiB: a run must leave room on a shared machine).
pub const MAX_STATE_BYTES: f64 = 4.0 * (1u64 << 30) as f64;

pub use crate::error::ConfigError;

#[cfg(test)]
mod tests {
    use super::*;

    fn err(f: impl FnOnce(&mut Settings)) -> String {
        let mut s = Settings::paper();
        f(&mut s);
        s.validate().unwrap_err().to_string()
    }

    #[test]
    fn the_paper_settings_are_valid() {
        Settings::paper().validate().unwrap();
    }

    #[test]
    fn bad_settings_name_the_field_and_the_range() {
        assert_eq!(
            err(|s| s.alpha = 0.0),
            "invalid `alpha`: must be a finite number > 0, got 0"
        );
        assert_eq!(
            err(|s| s.eps = -1.0),
            "invalid `eps`: must be a finite number > 0, got -1"
        );
        assert_eq!(
            err(|s| s.h = f64::NAN),
            "invalid `h`: must be a finite number > 0, got NaN"
        );
        assert_eq!(
            err(|s| s.q = 0),
            "invalid `q`: must be an integer in 1..=1000000, got 0"
        );
        assert_eq!(
            err(|s| s.tau = 0),
            "invalid `tau`: must be an integer in 1..=1000000, got 0"
        );
        assert_eq!(
            err(|s| s.players = 1),
            "invalid `players`: must be an integer in 2..=10000, got 1"
        );
        assert_eq!(
            err(|s| s.dim = 3),
            "invalid `dim`: must be 2 for the robots scenario, got 3"
        );
        assert_eq!(
            err(|s| s.alpha = -1e300),
            "invalid `alpha`: must be a finite number > 0, got -1e300"
        );
        for (h, got) in [(1e300, "1e300"), (1e-300, "1e-300"), (1e7, "10000000")] {
            assert_eq!(
                err(|s| {
                    s.h = h;
                    s.ticks = 0;
                }),
                format!("invalid `h`: must be a number of seconds in [1e-9, 1e6], got {got}")
            );
        }
        assert!(err(|s| s.graph = GraphKind::Custom(vec![(0, 1, 1.0)])).contains("disconnected"));
        assert!(err(|s| {
            s.scenario = ScenarioKind::Quadratic;
            s.players = 10_000;
            s.dim = 64;
        })
        .contains("limit"));
        // Issue #27: 9 GB resident before; now refused by the estimate.
        let e = err(|s| {
            s.scenario = ScenarioKind::Cournot;
            s.players = 10_000;
            s.dim = 1;
            s.q = 1;
            s.ticks = 1;
        });
        assert!(
            e.starts_with("the run would hold ") && e.contains("over the limit of 4.295e9"),
            "{e}"
        );
    }
}
