//! The text form of [`Settings`]: one type for the TOML run file a user
//! writes, for the command-line flags layered over it (with the `cli`
//! feature it is also the `clap` definition of those flags), and for what
//! `launch` hands its children and `reproduce` prints as a claim's command.
//! Settings become text only through it.

use serde::{Deserialize, Serialize};

use crate::games::ScenarioKind;
use crate::graph::GraphKind;
#[cfg(feature = "cli")]
use crate::policy;
use crate::policy::OnLoss;
use crate::predictor::PredictorKind;
use crate::settings::{ConfigError, InputsText, Settings};

/// Run settings, every one optional: what is not given comes from below
/// (the run file under the flags, the paper's printed settings under both).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
#[serde(deny_unknown_fields)]
pub struct RunFile {
    /// Scenario: robots, cournot or quadratic.
    #[cfg_attr(feature = "cli", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scenario: Option<String>,
    /// A game file (TOML cost formulas, docs/games.md) instead of a
    /// scenario; it fixes the players and the dimension.
    #[cfg_attr(feature = "cli", arg(long, value_name = "FILE"))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub game: Option<String>,
    /// The game file's inputs: a recording (CSV: t,<input>,...) or `live`,
    /// published on the run's input/<name> keys (docs/inputs.md).
    #[cfg_attr(feature = "cli", arg(long, value_name = "FILE.csv"))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inputs: Option<String>,
    /// Graph: ring, path, star, complete or edges:I-J,... (an edge may end in :W, its weight).
    #[cfg_attr(feature = "cli", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub graph: Option<String>,
    /// Number of players N.
    #[cfg_attr(feature = "cli", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub players: Option<usize>,
    /// Strategy dimension d (quadratic only; robots use 2, cournot 1).
    #[cfg_attr(feature = "cli", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dim: Option<usize>,
    /// Predictor: dpca, none, damped:BETA, taylor:R or newton:R, the parameter optional (`nashtrack predictors` lists them).
    #[cfg_attr(feature = "cli", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub predictor: Option<String>,
    /// Interpolation depth q of the DPCA predictor.
    #[cfg_attr(feature = "cli", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub q: Option<usize>,
    /// Consensus step alpha.
    #[cfg_attr(feature = "cli", arg(long, allow_negative_numbers = true))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alpha: Option<f64>,
    /// Gradient step eps.
    #[cfg_attr(feature = "cli", arg(long, allow_negative_numbers = true))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eps: Option<f64>,
    /// Sampling period h in seconds.
    #[cfg_attr(feature = "cli", arg(long, allow_negative_numbers = true))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub h: Option<f64>,
    /// Correction steps per tick.
    #[cfg_attr(feature = "cli", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tau: Option<u32>,
    /// Dual step sigma of the shared constraints' multipliers (constrained games).
    #[cfg_attr(feature = "cli", arg(long, allow_negative_numbers = true))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
    /// Consensus step zeta of the multipliers' auxiliary variables (constrained games).
    #[cfg_attr(feature = "cli", arg(long, allow_negative_numbers = true))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub zeta: Option<f64>,
    /// Number of ticks after tick 0.
    #[cfg_attr(feature = "cli", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ticks: Option<u64>,
    /// Seed of the initial estimates and of random games.
    #[cfg_attr(feature = "cli", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    // The run policy (`crate::policy`): help texts are made from its
    // constants, so that they state the defaults.
    #[doc = "What a lost player does to the run: abort or continue."]
    #[cfg_attr(
        feature = "cli",
        arg(
            long,
            value_name = "abort|continue",
            help = "What a lost player does to the run: abort (end it, naming the player; the default) or continue (degraded ticks; a restarted player rejoins)"
        )
    )]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub on_player_loss: Option<String>,
    #[doc = "Seconds a correction step waits for missing neighbours."]
    #[cfg_attr(feature = "cli", arg(long, allow_negative_numbers = true, help = help::step_deadline()))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step_deadline: Option<f64>,
    #[doc = "Seconds before a tick is completed without the missing reports."]
    #[cfg_attr(feature = "cli", arg(long, allow_negative_numbers = true, help = help::wait("Seconds the coordinator waits for a tick's reports before it completes the tick with the missing players' last reports (continue only)", policy::REPORT_DEADLINE)))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub report_deadline: Option<f64>,
    #[doc = "Seconds a process waits for the others at start-up."]
    #[cfg_attr(feature = "cli", arg(long, allow_negative_numbers = true, help = help::wait("Seconds a process waits for the others at start-up", policy::STARTUP_TIMEOUT)))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub startup_timeout: Option<f64>,
    #[doc = "The coordinator's longest wait for the reports of one tick."]
    #[cfg_attr(feature = "cli", arg(long, allow_negative_numbers = true, help = help::wait("Longest wait of the coordinator for the reports of one tick, in seconds", policy::TICK_TIMEOUT)))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tick_timeout: Option<f64>,
    #[doc = "Seconds a player waits for any message while a run goes on."]
    #[cfg_attr(feature = "cli", arg(long, allow_negative_numbers = true, help = help::wait("Seconds a player waits for any message while a run goes on before it gives the run up", policy::IDLE_TIMEOUT)))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub idle_timeout: Option<f64>,
    #[doc = "Seconds overdue after which a tick is sent again."]
    #[cfg_attr(feature = "cli", arg(long, allow_negative_numbers = true, help = help::wait("Send a tick again when its reports are this many seconds overdue, then after twice as long, and so on (up to 60 s between repeats) while they are; each player answers with its latest messages, so one lost in the network delays the tick instead of stalling the run (docs/protocol.md, \"Repeats\")", policy::REPEAT_AFTER)))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub repeat_after: Option<f64>,
    #[doc = "Issue a tick every h of wall-clock time instead of lockstep."]
    #[cfg_attr(feature = "cli", arg(long, value_name = "BOOL", num_args = 0..=1, default_missing_value = "true", help = "Issue a tick every h of wall-clock time instead of lockstep (`--realtime` alone means true)"))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub realtime: Option<bool>,
}

/// Help texts that state the policy's defaults.
#[cfg(feature = "cli")]
mod help {
    use std::time::Duration;

    use crate::policy;

    pub fn wait(what: &str, default: Duration) -> String {
        format!("{what} (default {})", default.as_secs_f64())
    }

    pub fn step_deadline() -> String {
        format!(
            "Seconds a correction step waits for missing neighbours before it goes on with their latest iterates (default: for ever with abort, {} with continue)",
            policy::STEP_DEADLINE.as_secs_f64()
        )
    }
}

/// The settings' fields of a run file, in order (the run policy's are
/// [`POLICY_FIELDS`]): the columns of `nashtrack trials` and the first
/// fields of a settings fingerprint.
pub const FIELDS: [&str; 15] = [
    "scenario",
    "game",
    "graph",
    "players",
    "dim",
    "predictor",
    "q",
    "alpha",
    "eps",
    "h",
    "tau",
    "sigma",
    "zeta",
    "ticks",
    "seed",
];

/// The run policy's fields ([`crate::policy::RunPolicy`]), in order: part
/// of a settings fingerprint after [`FIELDS`], not columns of `nashtrack
/// trials` (a trial runs in the simulator, without faults).
pub const POLICY_FIELDS: [&str; 8] = [
    "on_player_loss",
    "step_deadline",
    "report_deadline",
    "startup_timeout",
    "tick_timeout",
    "idle_timeout",
    "repeat_after",
    "realtime",
];

/// Applies `$m!(field)` to every plain field of the run policy (all but
/// `on_player_loss` and `step_deadline`).
macro_rules! policy_fields {
    ($m:ident) => {
        $m!(report_deadline);
        $m!(startup_timeout);
        $m!(tick_timeout);
        $m!(idle_timeout);
        $m!(repeat_after);
        $m!(realtime);
    };
}

/// Applies `$m!(field)` to every plain (not parsed) field.
macro_rules! plain_fields {
    ($m:ident) => {
        $m!(players);
        $m!(dim);
        $m!(q);
        $m!(alpha);
        $m!(eps);
        $m!(h);
        $m!(tau);
        $m!(sigma);
        $m!(zeta);
        $m!(ticks);
        $m!(seed);
    };
}

impl RunFile {
    /// Every field of `s`: the complete text of a run's settings.
    pub fn of(s: &Settings) -> RunFile {
        RunFile {
            // A game file is the game: no scenario beside it.
            scenario: s.game.is_none().then(|| s.scenario.name().into()),
            game: s.game.as_ref().map(|g| g.path.clone()),
            inputs: s
                .game
                .as_ref()
                .and_then(|g| g.inputs.as_deref())
                .map(|i| match i {
                    InputsText::Live => crate::settings::LIVE.to_string(),
                    InputsText::Recording { path, .. } => path.clone(),
                }),
            graph: Some(s.graph.name()),
            players: Some(s.players),
            dim: Some(s.dim),
            predictor: Some(s.predictor.name()),
            q: Some(s.q),
            alpha: Some(s.alpha),
            eps: Some(s.eps),
            h: Some(s.h),
            tau: Some(s.tau),
            sigma: Some(s.sigma),
            zeta: Some(s.zeta),
            ticks: Some(s.ticks),
            seed: Some(s.seed),
            on_player_loss: Some(s.policy.on_player_loss.name().into()),
            step_deadline: s.policy.step_deadline,
            report_deadline: Some(s.policy.report_deadline),
            startup_timeout: Some(s.policy.startup_timeout),
            tick_timeout: Some(s.policy.tick_timeout),
            idle_timeout: Some(s.policy.idle_timeout),
            repeat_after: Some(s.policy.repeat_after),
            realtime: Some(s.policy.realtime),
        }
    }

    /// The fields of `s` that differ from `base`: the shortest text that
    /// gives `s` on top of `base`.
    pub fn changes(s: &Settings, base: &Settings) -> RunFile {
        let (a, b) = (RunFile::of(s), RunFile::of(base));
        let keep = |x: &Option<String>, y: &Option<String>| (x != y).then(|| x.clone()).flatten();
        let mut d = RunFile {
            scenario: keep(&a.scenario, &b.scenario),
            game: keep(&a.game, &b.game),
            inputs: keep(&a.inputs, &b.inputs),
            graph: keep(&a.graph, &b.graph),
            predictor: keep(&a.predictor, &b.predictor),
            on_player_loss: keep(&a.on_player_loss, &b.on_player_loss),
            ..RunFile::default()
        };
        macro_rules! diff {
            ($f:ident) => {
                if a.$f != b.$f {
                    d.$f = a.$f;
                }
            };
        }
        plain_fields!(diff);
        diff!(step_deadline);
        policy_fields!(diff);
        d
    }

    /// These fields, and `under`'s where these have none.
    pub fn over(&self, under: &RunFile) -> RunFile {
        let or = |a: &Option<String>, b: &Option<String>| a.clone().or_else(|| b.clone());
        let mut r = RunFile {
            scenario: or(&self.scenario, &under.scenario),
            game: or(&self.game, &under.game),
            inputs: or(&self.inputs, &under.inputs),
            graph: or(&self.graph, &under.graph),
            predictor: or(&self.predictor, &under.predictor),
            on_player_loss: or(&self.on_player_loss, &under.on_player_loss),
            ..RunFile::default()
        };
        macro_rules! or_under {
            ($f:ident) => {
                r.$f = self.$f.or(under.$f);
            };
        }
        plain_fields!(or_under);
        or_under!(step_deadline);
        policy_fields!(or_under);
        r
    }

    /// The settings these fields give on top of the paper's printed ones
    /// (not yet validated: see [`Settings::validate`]). A scenario with a
    /// fixed dimension sets it unless `dim` is given too.
    pub fn settings(&self) -> Result<Settings, ConfigError> {
        if let Some(path) = &self.game {
            return Err(ConfigError::GameFile(format!(
                "{path}: game files are read by the program: use RunFile::settings_with"
            )));
        }
        self.settings_without_game()
    }

    /// As [`RunFile::settings`], reading a game file with `read` (the core
    /// does no IO). The file fixes the players and the dimension; a
    /// `players` or `dim` given as well must agree with it.
    pub fn settings_with(
        &self,
        read: &dyn Fn(&str) -> Result<String, String>,
    ) -> Result<Settings, ConfigError> {
        let mut s = self.settings_without_game()?;
        if let Some(path) = &self.game {
            if let Some(scenario) = &self.scenario {
                return Err(ConfigError::GameFile(format!(
                    "{path} is given together with `scenario` = {scenario}: a game file is the game, give one or the other"
                )));
            }
            let text = read(path).map_err(|e| ConfigError::GameFile(format!("{path}: {e}")))?;
            let game = crate::games::file::FileGame::parse(path, &text)
                .map_err(|e| ConfigError::GameFile(e.to_string()))?;
            let shape = crate::game::Game::shape(&game);
            for (field, given, file) in [
                ("players", self.players, shape.players),
                ("dim", self.dim, shape.dim),
            ] {
                if let Some(g) = given.filter(|g| *g != file) {
                    return Err(ConfigError::GameFile(format!(
                        "{path} defines {field} = {file}, but {field} = {g} was given as well"
                    )));
                }
            }
            s.players = shape.players;
            s.dim = shape.dim;
            let inputs = match &self.inputs {
                None => None,
                Some(p) if p == crate::settings::LIVE => Some(Box::new(InputsText::Live)),
                Some(p) => Some(Box::new(InputsText::Recording {
                    path: p.clone(),
                    text: read(p).map_err(|e| ConfigError::GameFile(format!("{p}: {e}")))?,
                })),
            };
            s.game = Some(crate::settings::GameText {
                path: path.clone(),
                text,
                inputs,
            });
        } else if let Some(p) = &self.inputs {
            return Err(ConfigError::GameFile(format!(
                "`inputs` = {p}: a recording feeds the inputs of a game file (`game`), and none is given"
            )));
        }
        Ok(s)
    }

    fn settings_without_game(&self) -> Result<Settings, ConfigError> {
        let mut s = Settings::paper();
        if let Some(v) = &self.scenario {
            s.scenario = ScenarioKind::parse(v).ok_or_else(|| ConfigError::Range {
                field: "scenario",
                allowed: "one of robots, cournot, quadratic",
                got: v.clone(),
            })?;
            if let Some(d) = s.scenario.fixed_dim() {
                s.dim = d;
            }
        }
        if let Some(v) = &self.graph {
            s.graph = GraphKind::parse(v)?;
        }
        if let Some(v) = &self.predictor {
            s.predictor = PredictorKind::parse(v).ok_or_else(|| ConfigError::Range {
                field: "predictor",
                allowed: "none, dpca, damped[:BETA] with 0 < BETA <= 1, taylor[:R] or newton[:R] with 1 <= R <= 1000 (see `nashtrack predictors`)",
                got: v.clone(),
            })?;
        }
        macro_rules! take {
            ($f:ident) => {
                if let Some(v) = self.$f {
                    s.$f = v;
                }
            };
        }
        plain_fields!(take);
        if let Some(v) = &self.on_player_loss {
            s.policy.on_player_loss = OnLoss::parse(v).ok_or_else(|| ConfigError::Range {
                field: "on_player_loss",
                allowed: OnLoss::ALLOWED,
                got: v.clone(),
            })?;
        }
        if let Some(v) = self.step_deadline {
            s.policy.step_deadline = Some(v);
        }
        macro_rules! take_policy {
            ($f:ident) => {
                if let Some(v) = self.$f {
                    s.policy.$f = v;
                }
            };
        }
        policy_fields!(take_policy);
        Ok(s)
    }

    /// As a TOML run file. Fails only for integers TOML cannot hold
    /// (above 2^63 - 1), which validated settings never have.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// Reads a TOML run file; unknown keys are refused.
    pub fn from_toml(text: &str) -> Result<RunFile, toml::de::Error> {
        toml::from_str(text)
    }

    /// As command-line flags (`--eps=0.05`), in field order, the given
    /// fields only. Floats print in their shortest exact form.
    pub fn flags(&self) -> Vec<String> {
        let mut f = Vec::new();
        let mut push = |name: &str, v: Option<String>| {
            if let Some(v) = v {
                f.push(format!("--{name}={v}"));
            }
        };
        push("scenario", self.scenario.clone());
        push("game", self.game.clone());
        push("inputs", self.inputs.clone());
        push("graph", self.graph.clone());
        macro_rules! flag {
            ($f:ident) => {
                push(stringify!($f), self.$f.map(|v| v.to_string()));
            };
        }
        flag!(players);
        flag!(dim);
        push("predictor", self.predictor.clone());
        flag!(q);
        flag!(alpha);
        flag!(eps);
        flag!(h);
        flag!(tau);
        flag!(sigma);
        flag!(zeta);
        flag!(ticks);
        flag!(seed);
        push("on-player-loss", self.on_player_loss.clone());
        let mut flag = |name: &str, v: Option<String>| push(&name.replace('_', "-"), v);
        macro_rules! policy_flag {
            ($f:ident) => {
                flag(stringify!($f), self.$f.map(|v| v.to_string()));
            };
        }
        policy_flag!(step_deadline);
        policy_fields!(policy_flag);
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn odd() -> Settings {
        let mut s = Settings::paper();
        s.scenario = ScenarioKind::Quadratic;
        s.graph = GraphKind::parse("edges:0-1,1-2:0.5,2-0").unwrap();
        s.players = 3;
        s.dim = 3;
        s.eps = 0.1 + 0.2;
        s.h = 1.0 / 3.0;
        s.tau = 7;
        s.seed = i64::MAX as u64;
        s
    }

    #[test]
    fn settings_survive_the_text_exactly_as_file_and_as_flags() {
        let s = odd();
        let file = RunFile::of(&s);
        let back = RunFile::from_toml(&file.to_toml().unwrap()).unwrap();
        assert_eq!(back, file);
        assert_eq!(back.settings().unwrap(), s);
        assert_eq!(back.settings().unwrap().eps.to_bits(), s.eps.to_bits());
        let flags = file.flags();
        // Graphs print canonically, every weight given.
        assert!(
            flags.contains(&"--graph=edges:0-1:1,1-2:0.5,2-0:1".to_string()),
            "{flags:?}"
        );
        assert!(flags.contains(&"--dim=3".to_string()), "{flags:?}");
    }

    #[test]
    fn changes_name_every_differing_field_graph_and_dim_included() {
        let s = odd();
        let d = RunFile::changes(&s, &Settings::paper());
        assert_eq!(d.graph.as_deref(), Some("edges:0-1:1,1-2:0.5,2-0:1"));
        assert_eq!(d.dim, Some(3));
        assert_eq!(d.q, None, "q is the paper's");
        assert_eq!(d.settings().unwrap(), s);
        assert_eq!(RunFile::changes(&s, &s), RunFile::default());
    }

    #[test]
    fn flags_win_over_the_file_and_bad_values_are_named() {
        let file = RunFile {
            eps: Some(0.5),
            tau: Some(3),
            ..RunFile::default()
        };
        let flags = RunFile {
            eps: Some(0.25),
            ..RunFile::default()
        };
        let s = flags.over(&file).settings().unwrap();
        assert_eq!((s.eps, s.tau), (0.25, 3));
        let bad = RunFile {
            scenario: Some("chess".into()),
            ..RunFile::default()
        };
        assert_eq!(
            bad.settings().unwrap_err().to_string(),
            "invalid `scenario`: must be one of robots, cournot, quadratic, got chess"
        );
        assert!(RunFile::from_toml("epsilon = 1").is_err());
    }

    /// The run policy is settings like the others (issue #23): read from a
    /// run file, over it by flags, back to text exactly, a bad value named.
    #[test]
    fn the_run_policy_is_read_merged_and_written_like_any_setting() {
        let file = RunFile::from_toml(
            "on_player_loss = \"continue\"\nstep_deadline = 0.5\ntick_timeout = 7\nrealtime = true\n",
        )
        .unwrap();
        let flags = RunFile {
            tick_timeout: Some(9.0),
            ..RunFile::default()
        };
        let s = flags.over(&file).settings().unwrap();
        let p = s.policy;
        assert!(p.continues() && p.realtime);
        assert_eq!((p.step_deadline, p.tick_timeout), (Some(0.5), 9.0));
        assert_eq!(p.idle_timeout, crate::policy::IDLE_TIMEOUT.as_secs_f64());
        let text = RunFile::of(&s);
        assert_eq!(
            RunFile::from_toml(&text.to_toml().unwrap())
                .unwrap()
                .settings()
                .unwrap(),
            s
        );
        let d = RunFile::changes(&s, &Settings::paper());
        assert_eq!(
            d.flags(),
            [
                "--on-player-loss=continue",
                "--step-deadline=0.5",
                "--tick-timeout=9",
                "--realtime=true"
            ]
        );
        let bad = RunFile {
            on_player_loss: Some("retry".into()),
            ..RunFile::default()
        };
        assert_eq!(
            bad.settings().unwrap_err().to_string(),
            "invalid `on_player_loss`: must be abort or continue, got retry"
        );
        let bad = RunFile {
            report_deadline: Some(-1.0),
            ..RunFile::default()
        };
        assert_eq!(
            bad.settings().unwrap().validate().unwrap_err().to_string(),
            "invalid `report_deadline`: must be a number of seconds in (0, 1e9), got -1"
        );
    }
}
