//! A game file's TOML tables, and the checks each makes on its own: the
//! shape, the strategy names, the initial boxes, the inputs and the
//! parsing of a cost formula.

use std::collections::BTreeMap;

use serde::Deserialize;

use super::MAX_FILE_PLAYERS;
use crate::formula::{self, Expr, TIME};
use crate::ids::Shape;
use crate::inputs::Input;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Raw {
    pub(super) players: usize,
    #[serde(default = "one")]
    pub(super) dim: usize,
    /// A short name for summaries.
    #[serde(default)]
    pub(super) name: Option<String>,
    #[serde(default)]
    pub(super) params: BTreeMap<String, f64>,
    #[serde(default)]
    pub(super) init: Option<RawInit>,
    /// Where strong monotonicity is checked.
    #[serde(default)]
    pub(super) check: Option<RawCheck>,
    #[serde(default)]
    pub(super) cost: Vec<RawCost>,
    /// Local sets (docs/constraints.md).
    #[serde(default)]
    pub(super) local: Vec<crate::constraints::file::RawLocal>,
    /// Shared constraints.
    #[serde(default)]
    pub(super) shared: Vec<crate::constraints::file::RawShared>,
    /// Inputs the costs read (docs/inputs.md).
    #[serde(default)]
    pub(super) input: Vec<RawInput>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawInput {
    pub(super) name: String,
    pub(super) players: Vec<usize>,
    #[serde(default)]
    pub(super) default: Option<crate::constraints::file::RawFormula>,
}

fn one() -> usize {
    1
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawInit {
    pub(super) low: f64,
    pub(super) high: f64,
    /// Per-player boxes, overriding `low` and `high` for that player.
    #[serde(default)]
    pub(super) player: Vec<RawPlayerInit>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPlayerInit {
    pub(super) player: usize,
    pub(super) low: f64,
    pub(super) high: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawCheck {
    /// The time window `[0, horizon]` sampled (default 100).
    #[serde(default)]
    pub(super) horizon: Option<f64>,
    /// How many (t, x) points are sampled (default 64).
    #[serde(default)]
    pub(super) samples: Option<usize>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawCost {
    pub(super) player: usize,
    #[serde(rename = "J")]
    pub(super) j: String,
}

/// The variable a strategy name stands for, or why it is not one.
pub(super) fn strategy(name: &str, shape: Shape) -> Result<Option<usize>, String> {
    let Some(rest) = name.strip_prefix('x') else {
        return Ok(None);
    };
    let (i, r) = match rest.split_once('_') {
        Some((i, r)) => (i, Some(r)),
        None => (rest, None),
    };
    let Ok(i) = i.parse::<usize>() else {
        return Ok(None);
    };
    if i >= shape.players {
        return Err(format!(
            "`{name}` is not a strategy: players are 0..{}",
            shape.players
        ));
    }
    match (r, shape.dim) {
        (None, 1) => Ok(Some(i)),
        (None, d) => Err(format!(
            "dimension mismatch: `{name}` names a scalar strategy, but dim = {d} (write x{i}_0 .. x{i}_{})",
            d - 1
        )),
        (Some(_), 1) => Err(format!(
            "dimension mismatch: `{name}` names a coordinate, but dim = 1 (write x{i})"
        )),
        (Some(r), d) => match r.parse::<usize>() {
            Ok(r) if r < d => Ok(Some(i * d + r)),
            _ => Err(format!(
                "dimension mismatch: `{name}`: coordinates are 0..{d}"
            )),
        },
    }
}

/// The file's players and dimension, within the limits settings have.
pub(super) fn shape_of(raw: &Raw) -> Result<Shape, String> {
    use crate::ids::{MAX_DIM, MIN_PLAYERS};
    if !(MIN_PLAYERS..=MAX_FILE_PLAYERS).contains(&raw.players) {
        return Err(format!(
            "`players` must be in {MIN_PLAYERS}..={MAX_FILE_PLAYERS}, got {}",
            raw.players
        ));
    }
    if !(1..=MAX_DIM).contains(&raw.dim) {
        return Err(format!("`dim` must be in 1..={MAX_DIM}, got {}", raw.dim));
    }
    Ok(Shape {
        players: raw.players,
        dim: raw.dim,
    })
}

/// Every player's initial box.
/// The `[[input]]` tables: names that shadow nothing, players in range,
/// defaults of `t` and the params.
pub(super) fn declare_inputs(raw: &Raw, shape: Shape) -> Result<Vec<Input>, String> {
    let mut inputs: Vec<Input> = Vec::with_capacity(raw.input.len());
    for (n, r) in raw.input.iter().enumerate() {
        let at = format!("[[input]] {n} (`{}`)", r.name);
        let name = r.name.as_str();
        let identifier = name
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
            && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !identifier {
            return Err(format!(
                "{at}: `name` must be a name (letters, digits, _; not starting with a digit)"
            ));
        }
        if name == "t" || raw.params.contains_key(name) || strategy(name, shape) != Ok(None) {
            return Err(format!(
                "{at}: the name shadows {}",
                if name == "t" {
                    "the time t".to_string()
                } else if raw.params.contains_key(name) {
                    format!("the param `{name}`")
                } else {
                    "a strategy".to_string()
                }
            ));
        }
        if formula::FUNCTIONS.split(' ').any(|f| f == name) {
            return Err(format!("{at}: the name shadows the function `{name}`"));
        }
        if inputs.iter().any(|i| i.name == name) {
            return Err(format!("{at}: a second [[input]] named `{name}`"));
        }
        let mut players = r.players.clone();
        players.sort_unstable();
        players.dedup();
        if let Some(&p) = players.iter().find(|&&p| p >= shape.players) {
            return Err(format!(
                "{at}: `players`: player {p} is not in 0..{}",
                shape.players
            ));
        }
        if players.is_empty() {
            return Err(format!(
                "{at}: `players` is empty: list the players whose costs read it"
            ));
        }
        let default = match &r.default {
            None => formula::Expr::Const(0.0).compile(),
            Some(f) => crate::constraints::file::time_formula(f, &raw.params)
                .map_err(|e| format!("{at}: `default`: {e}"))?,
        };
        inputs.push(Input {
            name: name.to_string(),
            players,
            default,
        });
    }
    Ok(inputs)
}

pub(super) fn init_boxes(raw: &Raw, shape: Shape) -> Result<Vec<(f64, f64)>, String> {
    let (lo, hi) = raw.init.as_ref().map_or((-1.0, 1.0), |i| (i.low, i.high));
    let mut boxes = vec![(lo, hi); shape.players];
    if let Some(init) = &raw.init {
        for p in &init.player {
            let Some(b) = boxes.get_mut(p.player) else {
                return Err(format!(
                    "[[init.player]] for player {}: players are 0..{}",
                    p.player, shape.players
                ));
            };
            *b = (p.low, p.high);
        }
    }
    let most = init_bound(shape);
    for (i, &(lo, hi)) in boxes.iter().enumerate() {
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            return Err(format!(
                "[init] for player {i}: need finite low <= high, got [{}, {}]",
                crate::numbers::shown(lo),
                crate::numbers::shown(hi)
            ));
        }
        let table = match raw
            .init
            .as_ref()
            .is_some_and(|init| init.player.iter().any(|p| p.player == i))
        {
            true => "[[init.player]]",
            false => "[init]",
        };
        for (key, v) in [("low", lo), ("high", hi)] {
            if v.abs() > most {
                return Err(format!(
                    "{table} for player {i}: {key} = {v:e} is too large: with N = {} and d = {}, initial estimates must stay within +-{most:.3e}, so that their differences and the errors (sums of N*N*d squares) stay finite",
                    shape.players, shape.dim
                ));
            }
        }
    }
    Ok(boxes)
}

/// The largest magnitude an initial estimate entry may have: two entries
/// of this size differ by at most twice it, and N*N*d squares of that
/// difference (the tracking and consensus errors' sums) stay finite.
pub(crate) fn init_bound(shape: Shape) -> f64 {
    let count = (shape.players * shape.len()) as f64;
    (f64::MAX / (4.0 * count)).sqrt()
}

/// Parses one cost formula over `t`, the strategies and the params.
pub(super) fn parse_cost(
    text: &str,
    shape: Shape,
    params: &BTreeMap<String, f64>,
    inputs: &[&str],
) -> Result<Expr, String> {
    // A name that looks like a strategy but is not one is a dimension or
    // range error, reported with its column.
    let found: std::cell::RefCell<Option<String>> = std::cell::RefCell::new(None);
    let var = |name: &str| -> Option<usize> {
        if name == "t" {
            return Some(TIME);
        }
        if let Some(k) = inputs.iter().position(|i| *i == name) {
            return Some(formula::SLOT + k);
        }
        match strategy(name, shape) {
            Ok(v) => v,
            Err(why) => {
                found.borrow_mut().get_or_insert(why);
                None
            }
        }
    };
    let constant = |name: &str| params.get(name).copied();
    let parsed = formula::parse(text, &var, &constant);
    parsed.map_err(|e| match found.into_inner() {
        Some(why) => match e.column {
            Some(c) => format!("column {c}: {why}"),
            None => why,
        },
        None => e.to_string(),
    })
}
