//! An aggregative game file's TOML tables and their player selectors.

use std::collections::BTreeMap;

use serde::Deserialize;

use crate::aggregative::select;
use crate::constraints::file::RawFormula;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Raw {
    pub(super) players: usize,
    #[serde(default = "one")]
    pub(super) dim: usize,
    pub(super) aggregative: bool,
    #[serde(default)]
    pub(super) name: Option<String>,
    #[serde(default)]
    pub(super) params: BTreeMap<String, f64>,
    #[serde(default)]
    pub(super) player_params: BTreeMap<String, toml::Value>,
    #[serde(default)]
    pub(super) init: Option<RawInit>,
    #[serde(default)]
    pub(super) cost: Vec<RawCost>,
    #[serde(default)]
    pub(super) local: Vec<RawLocal>,
    #[serde(default)]
    pub(super) shared: Vec<RawShared>,
    #[serde(default)]
    pub(super) input: Vec<RawInput>,
}

/// An `[[input]]` (docs/inputs.md): a value of time the costs read, from
/// a recording, published live or its `default`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawInput {
    pub(super) name: String,
    /// Whose costs read it (`"all"` when left out).
    #[serde(default)]
    pub(super) players: Option<RawSelector>,
    #[serde(default)]
    pub(super) default: Option<RawFormula>,
}

fn one() -> usize {
    1
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawInit {
    pub(super) low: f64,
    pub(super) high: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawCost {
    pub(super) players: RawSelector,
    #[serde(rename = "J")]
    pub(super) j: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLocal {
    pub(super) players: RawSelector,
    pub(super) low: Vec<RawFormula>,
    pub(super) high: Vec<RawFormula>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawShared {
    pub(super) b: RawFormula,
    #[serde(default)]
    pub(super) term: Vec<RawTerm>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTerm {
    pub(super) players: RawSelector,
    pub(super) a: Vec<RawFormula>,
}

/// `players = "0..10"` or `players = 3`.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub(super) enum RawSelector {
    Text(String),
    One(usize),
}

impl RawSelector {
    pub(super) fn ranges(&self, n: usize) -> Result<Vec<(usize, usize)>, String> {
        match self {
            RawSelector::Text(t) => select::parse(t, n),
            RawSelector::One(i) => select::parse(&i.to_string(), n),
        }
    }
}
