//! The text form of [`Settings`]: one type for the TOML run file a user
//! writes, for the command-line flags layered over it (with the `cli`
//! feature it is also the `clap` definition of those flags), and for what
//! `launch` hands its children and `reproduce` prints as a claim's command.
//! Settings become text only through it.
//!
//! Every field is declared once, in the table given to `run_file!`: its
//! key (and flag), its doc and flag attributes, its [`Group`], and how it
//! reads and writes [`Settings`] (an `Access`). The struct, [`FIELDS`]
//! and [`POLICY_FIELDS`], the merge ([`RunFile::over`]), the difference
//! ([`RunFile::changes`]), the flags ([`RunFile::flags`]), the fingerprint's
//! values ([`fingerprint_values`]) and the trials' cells ([`cells`]) are
//! all made from it. The defaults are [`Settings::paper`]'s and the run
//! policy's constants ([`crate::policy`]), one line each.

use serde::{Deserialize, Serialize};

use crate::games::ScenarioKind;
use crate::graph::GraphKind;
#[cfg(feature = "cli")]
use crate::policy;
use crate::policy::OnLoss;
use crate::predictor::PredictorKind;
use crate::settings::{ConfigError, InputsText, Settings};

/// Which list a run-file field is in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Group {
    /// A setting ([`FIELDS`]): fingerprinted, and a column of `nashtrack
    /// trials`.
    Setting,
    /// Part of another setting: `inputs`, which counts in the game's
    /// fingerprint (the recording is part of the game), not on its own.
    Part,
    /// The run policy ([`POLICY_FIELDS`], [`crate::policy::RunPolicy`]):
    /// fingerprinted after the settings; not a trials column (a trial runs
    /// in the simulator, without faults or waits).
    Policy,
}

/// How one run-file field reads and writes [`Settings`].
#[derive(Debug)]
struct Access<T> {
    get: fn(&Settings) -> Option<T>,
    set: fn(&mut Settings, &T) -> Result<(), ConfigError>,
}

impl<T> Access<T> {
    fn new(
        get: fn(&Settings) -> Option<T>,
        set: fn(&mut Settings, &T) -> Result<(), ConfigError>,
    ) -> Self {
        Access { get, set }
    }
}

/// A field's text of `s` made by `$f` where the table gives one, else its
/// run-file text `$text` (made only then).
/// A setting's value as a trials table's cell: a number as
/// [`crate::numbers::exact`] writes it (`1e-300`, not 302 characters of
/// zeros), anything else as it prints.
trait CellText {
    fn cell_text(&self) -> String;
}

impl CellText for f64 {
    fn cell_text(&self) -> String {
        crate::numbers::exact(*self)
    }
}

macro_rules! plain_cell_text {
    ($($t:ty),*) => {$(
        impl CellText for $t {
            fn cell_text(&self) -> String {
                self.to_string()
            }
        }
    )*};
}
plain_cell_text!(String, bool, usize, u32, u64);

/// The settings columns whose cells are numbers ([`f64`]): read back, a
/// cell of one is compared by its value, so a row written before in
/// plain decimal (`0.000...1`) is the same setting as `1e-300`.
pub const FLOAT_FIELDS: &[&str] = &["alpha", "eps", "h", "sigma", "zeta"];

/// A settings cell of column `name` read back, in the text
/// [`cells`] writes for its value: a number's cell (in
/// [`FLOAT_FIELDS`]) is parsed and written again, anything else kept.
pub fn canonical_cell(name: &str, text: &str) -> String {
    match text.parse::<f64>() {
        Ok(v) if FLOAT_FIELDS.contains(&name) => crate::numbers::exact(v),
        _ => text.to_string(),
    }
}

macro_rules! text_or {
    ($f:expr, $s:expr, $text:expr) => {{
        let f: fn(&Settings) -> String = $f;
        f($s)
    }};
    (, $s:expr, $text:expr) => {
        $text
    };
}

/// A field of [`Settings`] (a path such as `policy.tick_timeout`) that is
/// its own text.
macro_rules! field {
    ($($p:ident).+) => {
        Access::new(|s| Some(s.$($p).+), |s, v| {
            s.$($p).+ = *v;
            Ok(())
        })
    };
}

/// An optional field: unset in a run file or on the command line, it is
/// `None` (derived where it is used).
macro_rules! optional {
    ($($p:ident).+) => {
        Access::new(|s| s.$($p).+, |s, v| {
            s.$($p).+ = Some(*v);
            Ok(())
        })
    };
}

/// `game` and `inputs` are files: [`RunFile::settings_with`] reads them.
fn read_by_settings_with<T>(_: &mut Settings, _: &T) -> Result<(), ConfigError> {
    Ok(())
}

/// Makes [`RunFile`] and everything derived from its fields from one table:
/// per field its doc, its flag's attributes, its group, name, type and
/// `Access`.
macro_rules! run_file {
    ($(
        $(#[$m:meta])*
        $group:ident $name:ident: $ty:ty [$($arg:tt)*] = $access:expr
            $(, fingerprint = $print:expr)? $(, cell = $cell:expr)?;
    )*) => {
        /// Run settings, every one optional: what is not given comes from
        /// below (the run file under the flags, the paper's printed
        /// settings under both).
        #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
        #[cfg_attr(feature = "cli", derive(clap::Args))]
        #[serde(deny_unknown_fields)]
        pub struct RunFile {
            $(
                $(#[$m])*
                #[cfg_attr(feature = "cli", arg(long, $($arg)*))]
                #[serde(skip_serializing_if = "Option::is_none")]
                pub $name: Option<$ty>,
            )*
        }

        /// Every field of a run file, in order, and its group.
        pub const TABLE: &[(&str, Group)] = &[$((stringify!($name), Group::$group)),*];

        impl RunFile {
            /// Every field of `s`: the complete text of a run's settings.
            pub fn of(s: &Settings) -> RunFile {
                RunFile {
                    $($name: {
                        let a: Access<$ty> = $access;
                        (a.get)(s)
                    },)*
                }
            }

            /// The fields of `s` that differ from `base`: the shortest
            /// text that gives `s` on top of `base`.
            pub fn changes(s: &Settings, base: &Settings) -> RunFile {
                let (a, b) = (RunFile::of(s), RunFile::of(base));
                RunFile {
                    $($name: if a.$name != b.$name { a.$name } else { None },)*
                }
            }

            /// These fields, and `under`'s where these have none.
            pub fn over(&self, under: &RunFile) -> RunFile {
                RunFile {
                    $($name: self.$name.clone().or_else(|| under.$name.clone()),)*
                }
            }

            /// Writes the given fields into `s`, in field order (a
            /// scenario's fixed dimension before `dim`); the first bad
            /// value is named.
            fn apply(&self, s: &mut Settings) -> Result<(), ConfigError> {
                $(if let Some(v) = &self.$name {
                    let a: Access<$ty> = $access;
                    (a.set)(s, v)?;
                })*
                Ok(())
            }

            /// As command-line flags (`--eps=0.05`), in field order, the
            /// given fields only. Floats print in their shortest exact form.
            pub fn flags(&self) -> Vec<String> {
                let mut f = Vec::new();
                $(if let Some(v) = &self.$name {
                    f.push(format!("--{}={v}", stringify!($name).replace('_', "-")));
                })*
                f
            }
        }

        /// The fingerprinted fields of `s` and their texts, in order (the
        /// settings', then the run policy's); `f` is the text of `s`, with
        /// the predictor's name of a custom predictor.
        pub fn fingerprint_values(s: &Settings, f: &RunFile) -> Vec<(&'static str, String)> {
            let mut v = Vec::with_capacity(TABLE.len());
            $(if Group::$group != Group::Part {
                let print = text_or!($($print)?, s, f.$name.as_ref().map(|v| v.to_string()).unwrap_or_default());
                v.push((stringify!($name), print));
            })*
            v
        }

        /// The settings columns of `nashtrack trials` for `s` ([`FIELDS`],
        /// the game file by its path, empty for a scenario), as text.
        pub fn cells(s: &Settings) -> Vec<String> {
            let f = RunFile::of(s);
            let mut v = Vec::with_capacity(FIELDS.len());
            $(if Group::$group == Group::Setting {
                v.push(text_or!($($cell)?, s, f.$name.as_ref().map(CellText::cell_text).unwrap_or_default()));
            })*
            v
        }
    };
}

run_file! {
    /// Scenario: robots, cournot or quadratic.
    Setting scenario: String [] = Access::new(
        // A game file is the game: no scenario beside it.
        |s| s.game.is_none().then(|| s.scenario.name().into()),
        |s, v| {
            s.scenario = ScenarioKind::parse(v).ok_or_else(|| ConfigError::Range {
                field: "scenario",
                allowed: ScenarioKind::allowed(),
                got: v.clone(),
            })?;
            if let Some(d) = s.scenario.fixed_dim() {
                s.dim = d;
            }
            Ok(())
        },
    ),
    cell = |s| s.scenario.name().into();
    /// A game file (TOML cost formulas, docs/games.md) instead of a
    /// scenario; it fixes the players and the dimension.
    Setting game: String [value_name = "FILE"] = Access::new(
        |s| s.game.as_ref().map(|g| g.path.clone()),
        read_by_settings_with,
    ),
    fingerprint = game_text,
    cell = game_cell;
    /// The game file's inputs: a recording (CSV: t,<input>,...) or `live`,
    /// published on the run's input/NAME keys (docs/inputs.md).
    Part inputs: String [value_name = "FILE.csv"] = Access::new(
        |s| {
            s.game
                .as_ref()
                .and_then(|g| g.inputs.as_deref())
                .map(|i| match i {
                    InputsText::Live => crate::settings::LIVE.to_string(),
                    InputsText::Recording { path, .. } => path.clone(),
                })
        },
        read_by_settings_with,
    );
    /// Graph: ring, path, star, complete or edges:I-J,... (an edge may end in :W, its weight).
    Setting graph: String [] = Access::new(|s| Some(s.graph.name()), |s, v| {
        s.graph = GraphKind::parse(v)?;
        Ok(())
    });
    /// Number of players N.
    Setting players: usize [] = field!(players);
    /// Strategy dimension d (quadratic only; robots use 2, cournot 1).
    Setting dim: usize [] = field!(dim);
    /// Predictor: dpca, none, damped:BETA, taylor:R or newton:R, the parameter optional (`nashtrack predictors` lists them).
    Setting predictor: String [] = Access::new(|s| Some(s.predictor.name()), |s, v| {
        s.predictor = PredictorKind::parse(v).ok_or_else(|| ConfigError::Range {
            field: "predictor",
            allowed: crate::predictor::allowed(),
            got: v.clone(),
        })?;
        Ok(())
    });
    /// Interpolation depth q of the DPCA predictor.
    Setting q: usize [] = field!(q);
    /// Consensus step alpha.
    Setting alpha: f64 [allow_negative_numbers = true] = field!(alpha);
    /// Gradient step eps.
    Setting eps: f64 [allow_negative_numbers = true] = field!(eps);
    /// Sampling period h in seconds.
    Setting h: f64 [allow_negative_numbers = true] = field!(h);
    /// Correction steps per tick.
    Setting tau: u32 [] = field!(tau);
    /// Dual step sigma of the shared constraints' multipliers (constrained games; default: each player's own, derived from eps, the graph and its cost, docs/constraints.md).
    Setting sigma: f64 [allow_negative_numbers = true] = optional!(sigma);
    /// Consensus step zeta of the multipliers' auxiliary variables (constrained games; default: 0.5 / lambda_N of the graph).
    Setting zeta: f64 [allow_negative_numbers = true] = optional!(zeta);
    /// Number of ticks after tick 0.
    Setting ticks: u64 [] = field!(ticks);
    /// Seed of the initial estimates and of random games.
    Setting seed: u64 [] = field!(seed);
    // The run policy (`crate::policy`): help texts are made from its
    // constants, so that they state the defaults.
    #[doc = "What a lost player does to the run: abort or continue."]
    Policy on_player_loss: String [
        value_name = "abort|continue",
        help = "What a lost player does to the run: abort (end it, naming the player; the default) or continue (degraded ticks; a restarted player rejoins)"
    ] = Access::new(|s| Some(s.policy.on_player_loss.name().into()), |s, v| {
        s.policy.on_player_loss = OnLoss::parse(v).ok_or_else(|| ConfigError::Range {
            field: "on_player_loss",
            allowed: OnLoss::ALLOWED,
            got: v.clone(),
        })?;
        Ok(())
    });
    #[doc = "Seconds a correction step waits for missing neighbours."]
    Policy step_deadline: f64 [allow_negative_numbers = true, help = help::step_deadline()] = Access::new(
        |s| s.policy.step_deadline,
        |s, v| {
            s.policy.step_deadline = Some(*v);
            Ok(())
        },
    ),
    // A step deadline counts by what it is: unset under continue is the
    // default deadline, unset under abort is none.
    fingerprint = |s| {
        s.policy
            .step_deadline()
            .map_or_else(String::new, |d| d.as_secs_f64().to_string())
    };
    #[doc = "Seconds before a tick is completed without the missing reports."]
    Policy report_deadline: f64 [allow_negative_numbers = true, help = help::wait("Seconds the coordinator waits for a tick's reports before it completes the tick with the missing players' last reports (continue only)", policy::REPORT_DEADLINE)] = field!(policy.report_deadline);
    #[doc = "Seconds a process waits for the others at start-up."]
    Policy startup_timeout: f64 [allow_negative_numbers = true, help = help::wait("Seconds a process waits for the others at start-up", policy::STARTUP_TIMEOUT)] = field!(policy.startup_timeout);
    #[doc = "The coordinator's longest wait for the reports of one tick."]
    Policy tick_timeout: f64 [allow_negative_numbers = true, help = help::wait("Longest wait of the coordinator for the reports of one tick, in seconds", policy::TICK_TIMEOUT)] = field!(policy.tick_timeout);
    #[doc = "Seconds a player waits for any message while a run goes on."]
    Policy idle_timeout: f64 [allow_negative_numbers = true, help = help::wait("Seconds a player waits for any message while a run goes on before it gives the run up", policy::IDLE_TIMEOUT)] = field!(policy.idle_timeout);
    #[doc = "Seconds overdue after which a tick is sent again."]
    Policy repeat_after: f64 [allow_negative_numbers = true, help = help::wait("Send a tick again when its reports are this many seconds overdue, then after twice as long, and so on (up to 60 s between repeats) while they are; each player answers with its latest messages, so one lost in the network delays the tick instead of stalling the run (docs/protocol.md, \"Repeats\")", policy::REPEAT_AFTER)] = field!(policy.repeat_after);
    #[doc = "Issue a tick every h of wall-clock time instead of lockstep."]
    Policy realtime: bool [value_name = "BOOL", num_args = 0..=1, default_missing_value = "true", help = "Issue a tick every h of wall-clock time instead of lockstep (`--realtime` alone means true)"] = field!(policy.realtime);
    #[doc = "A full report and a trace row every M ticks (1: every tick)."]
    Policy report_every: u64 [value_name = "M", help = "Players send their estimates, and the trace gets a row, every M ticks (and at tick 0 and the last tick); in between a report is a few dozen bytes that only says the tick is done (default 1: every tick; docs/protocol.md, \"Reports\")"] = field!(policy.report_every);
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

const fn count(group: Group) -> usize {
    let (mut i, mut n) = (0, 0);
    while i < TABLE.len() {
        if TABLE[i].1 as u8 == group as u8 {
            n += 1;
        }
        i += 1;
    }
    n
}

const fn names<const N: usize>(group: Group) -> [&'static str; N] {
    let mut out = [""; N];
    let (mut i, mut n) = (0, 0);
    while i < TABLE.len() {
        if TABLE[i].1 as u8 == group as u8 {
            out[n] = TABLE[i].0;
            n += 1;
        }
        i += 1;
    }
    out
}

/// The settings' fields of a run file, in order (the run policy's are
/// [`POLICY_FIELDS`]): the columns of `nashtrack trials` and the first
/// fields of a settings fingerprint.
pub const FIELDS: [&str; count(Group::Setting)] = names(Group::Setting);

/// The run policy's fields ([`crate::policy::RunPolicy`]), in order: part
/// of a settings fingerprint after [`FIELDS`], not columns of `nashtrack
/// trials` (a trial runs in the simulator, without faults).
pub const POLICY_FIELDS: [&str; count(Group::Policy)] = names(Group::Policy);

/// The `game` column of `nashtrack trials`: the game file's path, and
/// where its inputs come from when they are given (`g.toml (inputs
/// a.csv)`), so that the points of a grid over recordings are told apart
/// in the CSV, on resuming and in the summary.
fn game_cell(s: &Settings) -> String {
    let Some(g) = &s.game else {
        return String::new();
    };
    match g.inputs.as_deref() {
        None => g.path.clone(),
        Some(InputsText::Live) => format!("{} (inputs {})", g.path, crate::settings::LIVE),
        Some(InputsText::Recording { path, .. }) => format!("{} (inputs {path})", g.path),
    }
}

impl RunFile {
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
            let mut files = Vec::new();
            let shape = if crate::aggregative::file::is_aggregative(&text) {
                // The files it names are read here, relative to it, and
                // travel with its text.
                let named = std::cell::RefCell::new(Vec::new());
                let reader = |name: &str| -> Result<String, String> {
                    let at = relative_to(path, name);
                    let body = read(&at)?;
                    named.borrow_mut().push((name.to_string(), body.clone()));
                    Ok(body)
                };
                let game = crate::aggregative::file::AggregativeGame::parse(path, &text, &reader)
                    .map_err(|e| ConfigError::GameFile(e.to_string()))?;
                files = named.into_inner();
                crate::game::Game::shape(&game)
            } else {
                let game = crate::games::file::FileGame::parse(path, &text)
                    .map_err(|e| ConfigError::GameFile(e.to_string()))?;
                crate::game::Game::shape(&game)
            };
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
                    text: read(p).map_err(|e| ConfigError::Inputs(format!("{p}: {e}")))?,
                })),
            };
            s.game = Some(crate::settings::GameText {
                path: path.clone(),
                text,
                inputs,
                files,
            });
        } else if let Some(p) = &self.inputs {
            return Err(ConfigError::Inputs(format!(
                "{p}: a recording feeds the inputs of a game file (`game`), and none is given"
            )));
        }
        Ok(s)
    }

    fn settings_without_game(&self) -> Result<Settings, ConfigError> {
        let mut s = Settings::paper();
        self.apply(&mut s)?;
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
}

/// `name` as a path relative to the folder of the file `of` (a path as
/// given, not looked up: the caller reads it).
fn relative_to(of: &str, name: &str) -> String {
    let name_path = std::path::Path::new(name);
    if name_path.is_absolute() {
        return name.to_string();
    }
    match std::path::Path::new(of).parent() {
        Some(dir) if !dir.as_os_str().is_empty() => {
            dir.join(name_path).to_string_lossy().into_owned()
        }
        _ => name.to_string(),
    }
}

/// The game file's fingerprint text: a hash of its text and its inputs
/// (the recording is part of the game; live inputs too), empty for a
/// scenario.
fn game_text(s: &Settings) -> String {
    s.game
        .as_ref()
        .map(|g| {
            let text = match g.inputs.as_deref() {
                None => g.text.clone(),
                Some(InputsText::Live) => format!("{}\0{}", g.text, crate::settings::LIVE),
                Some(InputsText::Recording { text, .. }) => format!("{}\0{text}", g.text),
            };
            // The files it names (none for most games: their hash is as
            // before there were files).
            let mut text = text;
            for (name, body) in &g.files {
                text.push_str(&format!("\0file\0{name}\0{body}"));
            }
            format!("{:016x}", crate::hash::fnv(text.as_bytes()))
        })
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 38: a trials cell of `eps = 1e-300` was 302 characters; it
    /// is written short, and a cell written before in plain decimal reads
    /// back as the one written now (numbers only: a game's name is kept).
    #[test]
    fn number_cells_are_short_and_read_back_by_value() {
        let mut s = Settings::paper();
        s.eps = 1e-300;
        s.alpha = 1e300;
        let c = cells(&s);
        let at = |name: &str| FIELDS.iter().position(|f| *f == name).unwrap();
        assert_eq!(c[at("eps")], "1e-300");
        assert_eq!(c[at("alpha")], "1e300");
        assert_eq!(c[at("h")], "0.1");
        for name in FLOAT_FIELDS {
            assert!(FIELDS.contains(name), "{name}");
        }
        let plain = format!("{}", 1e-300f64);
        assert_eq!(canonical_cell("eps", &plain), "1e-300");
        assert_eq!(canonical_cell("eps", "0.01"), "0.01");
        assert_eq!(canonical_cell("game", "1e5"), "1e5");
        assert_eq!(canonical_cell("seed", "7"), "7");
    }

    fn odd() -> Settings {
        let mut s = Settings::paper();
        s.scenario = ScenarioKind::Quadratic;
        s.graph = GraphKind::parse("edges:0-1,1-2:0.5,2-0").unwrap();
        s.players = 3;
        s.dim = 3;
        s.eps = 0.1 + 0.2;
        s.h = 1.0 / 3.0;
        s.tau = 7;
        s.sigma = Some(0.1 + 0.2);
        s.zeta = Some(1.0 / 7.0);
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

    /// Every field of the table is a key of the run file, a flag and, by
    /// its group, a fingerprinted field or a trials column.
    #[test]
    fn every_declared_field_is_a_key_a_flag_and_in_its_lists() {
        let mut s = odd();
        s.game = Some(crate::settings::GameText {
            path: "g.toml".into(),
            text: "x".into(),
            inputs: Some(Box::new(InputsText::Live)),
            files: Vec::new(),
        });
        s.policy.step_deadline = Some(0.5);
        let file = RunFile::of(&s);
        let toml = file.to_toml().unwrap();
        let flags = file.flags();
        for (name, group) in TABLE {
            // A game file is the game: no scenario beside it.
            if *name == "scenario" {
                continue;
            }
            assert!(
                toml.contains(&format!("\n{name} = ")) || toml.starts_with(&format!("{name} = ")),
                "{name}: {toml}"
            );
            let flag = format!("--{}=", name.replace('_', "-"));
            assert!(
                flags.iter().any(|f| f.starts_with(&flag)),
                "{flag}: {flags:?}"
            );
            assert_eq!(FIELDS.contains(name), *group == Group::Setting, "{name}");
            assert_eq!(
                POLICY_FIELDS.contains(name),
                *group == Group::Policy,
                "{name}"
            );
        }
        assert_eq!(FIELDS.len() + POLICY_FIELDS.len() + 1, TABLE.len());
        assert_eq!(cells(&s).len(), FIELDS.len());
        assert_eq!(
            cells(&s)[0],
            "quadratic",
            "the trials column keeps the scenario"
        );
        assert_eq!(
            cells(&s)[1],
            "g.toml (inputs live)",
            "the game column names the inputs"
        );
        let print: Vec<_> = fingerprint_values(&s, &file)
            .into_iter()
            .map(|(n, _)| n)
            .collect();
        assert_eq!(
            print,
            [FIELDS.as_slice(), POLICY_FIELDS.as_slice()].concat()
        );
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
