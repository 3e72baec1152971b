//! Aggregative game files (docs/games.md, "Aggregative games"):
//!
//! ```toml
//! players = 100000
//! dim = 1
//! aggregative = true
//! [params]
//! a = 4.0
//! [player_params]            # formulas of i, N and the params (or csv = "fleet.csv")
//! c = "1.5 + sin(1.7*i)"
//! [init]
//! low = 0.0
//! high = 1.0
//! [[cost]]
//! players = "all"            # "all", "A..B", "A..=B" or a list "0..10,12"
//! J = "0.5*c*x^2 - x*(a + sin(0.1*t) - s)"
//! [[local]]
//! players = "all"
//! low = ["0"]
//! high = ["2 + 0.5*sin(0.05*t + i)"]
//! [[shared]]                 # sum_i a_i . x_i <= b(t)
//! b = "N*(1.6 + 0.4*sin(0.02*t))"
//! [[shared.term]]
//! players = "all"
//! a = ["1"]
//! ```

use std::sync::Arc;

use super::{variable, BoxTemplate, Model, SharedRow, Template, NONE};
use crate::constraints::file::RawFormula;
use crate::formula::{self, Dag, Program, MAX_DERIVATIVE_NODES, TIME};
use crate::game::{Game, MonotonicityConstants, OwnGame, PlayerCost};
use crate::games::file::GameFileError;
use crate::ids::{PlayerId, Shape};
use crate::inputs::{Input, Inputs};
use crate::numbers::shown;

mod check;
mod params;
mod tables;

use check::{check_instant, estimate_constants};
pub use check::{CHECKED_AGGREGATIVE_BOX_WORK, CHECKED_AGGREGATIVE_RUN_WORK};
use params::player_params;
use tables::Raw;

/// Whether a game file's text declares `aggregative = true` (the one
/// key that picks this schema over the per-player one).
pub fn is_aggregative(text: &str) -> bool {
    let Ok(v) = text.parse::<toml::Table>() else {
        return false;
    };
    v.get("aggregative").and_then(toml::Value::as_bool) == Some(true)
}

/// A validated aggregative game file: the referee's whole [`Model`], or
/// a player process's restriction to its own constants.
#[derive(Clone, Debug)]
pub struct AggregativeGame {
    model: Arc<Model>,
    /// The estimated constants of Assumption 2 (sampled).
    constants: MonotonicityConstants,
}

/// The most players' constants one `[player_params]` CSV may hold, in
/// bytes (the game file's own limit is 1 MiB; a fleet of 10^5 is larger).
pub const MAX_CSV_BYTES: usize = 64 << 20;

impl AggregativeGame {
    /// Parses and validates an aggregative game file. `read` returns the
    /// text of a file the game names (`[player_params] csv`), relative to
    /// the game file; the core does no IO of its own.
    pub fn parse(
        file: &str,
        text: &str,
        read: &dyn Fn(&str) -> Result<String, String>,
    ) -> Result<AggregativeGame, GameFileError> {
        let bad = |what: String| GameFileError {
            file: file.to_string(),
            what,
        };
        let raw: Raw = toml::from_str(text).map_err(|e| bad(e.to_string().trim().to_string()))?;
        if !raw.aggregative {
            return Err(bad(
                "`aggregative = false`: leave the key out for a game of per-player costs".into(),
            ));
        }
        let model = build(file, &raw, read).map_err(bad)?;
        let model = Arc::new(model);
        let constants = estimate_constants(&model);
        Ok(AggregativeGame { model, constants })
    }

    /// Checks the boxes and costs at the run's own instants, `ticks + 1`
    /// of them `h` apart (at most [`CHECKED_AGGREGATIVE_BOX_WORK`] and
    /// [`CHECKED_AGGREGATIVE_RUN_WORK`] of work, linear in `N` per
    /// instant): every box finite and not empty, every input finite, every player's
    /// pseudo-gradient finite and own derivative `dF_i/dx` positive
    /// definite at the centre of `[init]` (issue 38). The error carries
    /// the tick and names the player and the inputs' values.
    pub fn check_run(&self, ticks: u64, h: f64) -> Result<(), (u64, String)> {
        check::check_run(&self.model, ticks, h)
    }

    /// The compiled model.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    /// The same game with its inputs read from `rec` (docs/inputs.md):
    /// every column must be one of its inputs.
    pub fn with_recording(
        &self,
        rec: Arc<crate::inputs::Recording>,
    ) -> Result<AggregativeGame, GameFileError> {
        let bad = |what: String| GameFileError {
            file: self.model.file.clone(),
            what,
        };
        if self.model.inputs.is_empty() {
            return Err(bad(format!(
                "`--inputs {}`: the game has no [[input]], so there is nothing to read",
                rec.file
            )));
        }
        let inputs = self.model.inputs.recorded(rec).map_err(bad)?;
        Ok(self.with_inputs(inputs))
    }

    /// The same game with its inputs' values published while the run goes
    /// (`--inputs live`).
    pub fn with_live_inputs(&self) -> Result<AggregativeGame, GameFileError> {
        if self.model.inputs.is_empty() {
            return Err(GameFileError {
                file: self.model.file.clone(),
                what: "`--inputs live`: the game has no [[input]], so there is nothing to read"
                    .into(),
            });
        }
        Ok(self.with_inputs(self.model.inputs.live()))
    }

    fn with_inputs(&self, inputs: Inputs) -> AggregativeGame {
        let model = Model {
            inputs: Arc::new(inputs),
            ..(*self.model).clone()
        };
        AggregativeGame {
            model: Arc::new(model),
            constants: self.constants.clone(),
        }
    }
}

fn build(
    file: &str,
    raw: &Raw,
    read: &dyn Fn(&str) -> Result<String, String>,
) -> Result<Model, String> {
    use crate::ids::{MAX_DIM, MIN_PLAYERS};
    let max = super::MAX_AGGREGATIVE_PLAYERS;
    if !(MIN_PLAYERS..=max).contains(&raw.players) {
        return Err(format!(
            "`players` must be in {MIN_PLAYERS}..={max} for an aggregative game, got {}",
            raw.players
        ));
    }
    if !(1..=MAX_DIM).contains(&raw.dim) {
        return Err(format!("`dim` must be in 1..={MAX_DIM}, got {}", raw.dim));
    }
    let (n, d) = (raw.players, raw.dim);
    let reserved =
        |k: &str| -> bool { k == "t" || k == "i" || k == "N" || variable(k, d, &[]).is_some() };
    for (k, v) in &raw.params {
        if reserved(k) || !v.is_finite() {
            return Err(format!(
                "[params] `{k}` = {v}: a parameter must be finite and not named t, i, N or like a strategy or the aggregate"
            ));
        }
    }
    let (param_names, pvars) = player_params(raw, n, d, read)?;
    let constant = |name: &str| match name {
        "N" => Some(n as f64),
        _ => raw.params.get(name).copied(),
    };
    let init = init_box(raw, n)?;
    let inputs = declare_inputs(raw, n, d, &param_names)?;
    // Costs: they may read the inputs (slots, computed once per instant).
    let var = |name: &str| {
        variable(name, d, &param_names).or_else(|| {
            inputs
                .iter()
                .position(|i| i.name == name)
                .map(|k| formula::SLOT + k)
        })
    };
    let mut cost_of = vec![NONE; n];
    let mut templates = Vec::new();
    if raw.cost.is_empty() {
        return Err("no [[cost]] template: every player needs a cost".into());
    }
    for (k, c) in raw.cost.iter().enumerate() {
        let at = |e: String| format!("[[cost]] {k}: {e}");
        let ranges = c.players.ranges(n).map_err(&at)?;
        cover(&mut cost_of, &ranges, k as u32).map_err(|e| at(e.to_string()))?;
        let expr = formula::parse(&c.j, &var, &constant).map_err(|e| {
            at(format!(
                "`J`: {e}{}",
                if e.message.contains("unknown variable") {
                    hint(d)
                } else {
                    String::new()
                }
            ))
        })?;
        templates.push(template(&expr, n, d).map_err(at)?);
    }
    let missing: Vec<u64> = (0..n)
        .filter(|&i| cost_of[i] == NONE)
        .map(|i| i as u64)
        .collect();
    if !missing.is_empty() {
        return Err(format!(
            "no [[cost]] template covers players {}",
            crate::ids::ranges(missing, ", ")
        ));
    }
    let (boxes, box_of, shared) = constraints_of(raw, n, d, &param_names, &inputs)?;
    let depth = templates
        .iter()
        .map(|t| t.depth)
        .chain(
            boxes
                .iter()
                .flat_map(|b| b.low.iter().chain(&b.high))
                .map(Program::depth),
        )
        .chain(
            shared
                .iter()
                .flat_map(|s| std::iter::once(&s.b).chain(s.terms.iter().flatten()))
                .map(Program::depth),
        )
        .max()
        .unwrap_or(1);
    let model = Model {
        file: file.to_string(),
        name: raw.name.clone().unwrap_or_else(|| stem(file)),
        shape: Shape { players: n, dim: d },
        param_names,
        pvars,
        pvars_from: 0,
        templates,
        cost_of,
        boxes,
        box_of,
        shared,
        init,
        depth,
        inputs: Arc::new(Inputs::new(inputs)),
        box_memo: Default::default(),
    };
    check_instant(&model, 0.0)?;
    Ok(model)
}

/// The `[[input]]` tables: names that shadow nothing, the players whose
/// costs read each, and its default (a formula of `t` and the params).
fn declare_inputs(
    raw: &Raw,
    n: usize,
    d: usize,
    param_names: &[String],
) -> Result<Vec<Input>, String> {
    let mut inputs: Vec<Input> = Vec::with_capacity(raw.input.len());
    for (k, r) in raw.input.iter().enumerate() {
        let name = r.name.as_str();
        let at = |e: String| format!("[[input]] {k} (`{name}`): {e}");
        let identifier = name
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
            && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !identifier {
            return Err(at(
                "`name` must be a name (letters, digits, _; not starting with a digit)".into(),
            ));
        }
        if ["t", "i", "N"].contains(&name)
            || raw.params.contains_key(name)
            || variable(name, d, param_names).is_some()
            || formula::FUNCTIONS.split(' ').any(|f| f == name)
        {
            return Err(at(
                "the name shadows t, i, N, a param, a player param, a strategy, the aggregate or a function".into(),
            ));
        }
        if inputs.iter().any(|i| i.name == name) {
            return Err(at("a second [[input]] of this name".into()));
        }
        let players = match &r.players {
            None => (0..n).collect(),
            Some(sel) => {
                let mut p: Vec<usize> = sel
                    .ranges(n)
                    .map_err(&at)?
                    .into_iter()
                    .flat_map(|(a, b)| a..b)
                    .collect();
                p.sort_unstable();
                p.dedup();
                p
            }
        };
        let default = match &r.default {
            None => formula::Expr::Const(0.0).compile(),
            Some(f) => crate::constraints::file::time_formula(f, &raw.params)
                .map_err(|e| at(format!("`default`: {e}")))?,
        };
        inputs.push(Input {
            name: name.to_string(),
            players,
            default,
        });
    }
    Ok(inputs)
}

/// The `[init]` box, refused when `N` strategies from it could not be
/// summed.
fn init_box(raw: &Raw, n: usize) -> Result<(f64, f64), String> {
    Ok(match &raw.init {
        None => (0.0, 1.0),
        Some(i) => {
            if !(i.low.is_finite() && i.high.is_finite() && i.low <= i.high) {
                return Err(format!(
                    "[init]: low = {} and high = {} must be finite with low <= high",
                    shown(i.low),
                    shown(i.high)
                ));
            }
            // The mean of N strategies is summed: N times the largest
            // entry must be a number too.
            if !((i.high - i.low).is_finite()
                && (i.low.abs().max(i.high.abs()) * n as f64).is_finite())
            {
                return Err(format!(
                    "[init]: the box [{}, {}] is too wide: N = {n} strategies from it would sum past the largest number (make it narrower)",
                    shown(i.low),
                    shown(i.high)
                ));
            }
            (i.low, i.high)
        }
    })
}

/// The box templates, each player's box (or `NONE`), the shared rows.
type Constraints = (Vec<BoxTemplate>, Vec<u32>, Vec<SharedRow>);

/// The `[[local]]` boxes (and which box each player has) and the
/// `[[shared]]` constraints.
fn constraints_of(
    raw: &Raw,
    n: usize,
    d: usize,
    param_names: &[String],
    inputs: &[Input],
) -> Result<Constraints, String> {
    let constant = |name: &str| match name {
        "N" => Some(n as f64),
        _ => raw.params.get(name).copied(),
    };
    // Local boxes.
    let bound_var = |name: &str| match variable(name, d, param_names) {
        Some(v) if v < 2 * d => None,
        None => inputs
            .iter()
            .position(|i| i.name == name)
            .map(|k| formula::SLOT + k),
        other => other,
    };
    let compile_one = |f: &RawFormula, what: &str| -> Result<Program, String> {
        match f {
            RawFormula::Number(v) if !v.is_nan() => Ok(formula::Expr::Const(*v).compile()),
            RawFormula::Number(v) => Err(format!("`{what}`: {v} is not a number")),
            RawFormula::Text(t) => formula::parse(t, &bound_var, &constant)
                .map(|e| e.compile())
                .map_err(|e| {
                    format!(
                        "`{what}`: {e}{}",
                        if e.message.contains("unknown variable") {
                            " (a bound may read t, i, N, the params and the player params, never a strategy)"
                        } else {
                            ""
                        }
                    )
                }),
        }
    };
    let compile_bounds = |list: &[RawFormula], what: &str| -> Result<Vec<Program>, String> {
        if list.len() != d {
            return Err(format!("`{what}` has {} entries, dim = {d}", list.len()));
        }
        list.iter().map(|f| compile_one(f, what)).collect()
    };
    let mut box_of = vec![NONE; n];
    let mut boxes = Vec::new();
    for (k, l) in raw.local.iter().enumerate() {
        let at = |e: String| format!("[[local]] {k}: {e}");
        let ranges = l.players.ranges(n).map_err(&at)?;
        cover(&mut box_of, &ranges, k as u32).map_err(|e| {
            at(format!(
                "{e} (a player has one box: write one [[local]] per range)"
            ))
        })?;
        boxes.push(BoxTemplate {
            low: compile_bounds(&l.low, "low").map_err(&at)?,
            high: compile_bounds(&l.high, "high").map_err(&at)?,
        });
    }
    // Shared constraints.
    let mut shared = Vec::new();
    for (k, sh) in raw.shared.iter().enumerate() {
        let at = |e: String| format!("[[shared]] {k}: {e}");
        let b = compile_one(&sh.b, "b").map_err(at)?;
        let mut term_of = vec![NONE; n];
        let mut terms = Vec::new();
        for (j, term) in sh.term.iter().enumerate() {
            let at = |e: String| format!("[[shared]] {k}, [[shared.term]] {j}: {e}");
            let ranges = term.players.ranges(n).map_err(&at)?;
            cover(&mut term_of, &ranges, j as u32).map_err(|e| at(e.to_string()))?;
            terms.push(compile_bounds(&term.a, "a").map_err(&at)?);
        }
        if terms.is_empty() {
            return Err(at(
                "no [[shared.term]]: the constraint reads no strategy".into()
            ));
        }
        shared.push(SharedRow { b, terms, term_of });
    }
    Ok((boxes, box_of, shared))
}

/// The hint for an unknown variable in a cost.
fn hint(d: usize) -> String {
    match d {
        1 => " (an aggregative cost reads x, s, t, i, N, the params and the player params; never another player's strategy)".into(),
        _ => format!(" (an aggregative cost reads x_0..x_{m}, s_0..s_{m}, t, i, N, the params and the player params; never another player's strategy)", m = d - 1),
    }
}

/// The file's name without its folders and extension.
fn stem(file: &str) -> String {
    std::path::Path::new(file)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| file.to_string())
}

/// Marks `ranges` as covered by template `k`, refusing a player covered
/// twice.
fn cover(of: &mut [u32], ranges: &[(usize, usize)], k: u32) -> Result<(), String> {
    for &(a, b) in ranges {
        let twice: Vec<u64> = (a..b)
            .filter(|&i| of[i] != NONE)
            .map(|i| i as u64)
            .collect();
        if !twice.is_empty() {
            return Err(format!(
                "players {} are covered twice (also by entry {})",
                crate::ids::ranges(twice.iter().copied(), ", "),
                of[twice[0] as usize]
            ));
        }
        of[a..b].fill(k);
    }
    Ok(())
}

/// A template's compiled derivatives: `F = dJ/dx + (1/N) dJ/ds`, and
/// `dF/dx`, `dF/ds`.
fn template(j: &formula::Expr, n: usize, d: usize) -> Result<Template, String> {
    let too_large = |_| {
        format!("the cost's derivatives take over {MAX_DERIVATIVE_NODES} nodes (a shorter formula)")
    };
    let mut g = Dag::new(MAX_DERIVATIVE_NODES);
    let root = g.insert(j).map_err(too_large)?;
    let inv = g.c(1.0 / n as f64).map_err(too_large)?;
    let mut f_ids = Vec::with_capacity(d);
    for r in 0..d {
        let gx = g.diff(root, r).map_err(too_large)?;
        let gs = g.diff(root, d + r).map_err(too_large)?;
        let scaled = g.mul(inv, gs).map_err(too_large)?;
        let f = g.add(gx, scaled).map_err(too_large)?;
        f_ids.push(g.folded(f).map_err(too_large)?);
    }
    let mut fx = Vec::with_capacity(d * d);
    let mut fs = Vec::with_capacity(d * d);
    let mut affine = true;
    let mut linear = true;
    for &f in &f_ids {
        for c in 0..d {
            let dx = g.diff(f, c).map_err(too_large)?;
            let dx = g.folded(dx).map_err(too_large)?;
            fx.push(g.compile(dx).map_err(too_large)?);
            let ds = g.diff(f, d + c).map_err(too_large)?;
            let ds = g.folded(ds).map_err(too_large)?;
            fs.push(g.compile(ds).map_err(too_large)?);
            affine &= (0..d).all(|r| !g.reads(dx, r) && !g.reads(ds, r));
            linear &= (0..2 * d).all(|r| !g.reads(dx, r) && !g.reads(ds, r));
        }
    }
    let f = f_ids
        .iter()
        .map(|&id| g.compile(id))
        .collect::<Result<Vec<_>, _>>()
        .map_err(too_large)?;
    let value = g.compile(root).map_err(too_large)?;
    let depth = f
        .iter()
        .chain(&fx)
        .chain(&fs)
        .chain(std::iter::once(&value))
        .map(Program::depth)
        .max()
        .unwrap_or(1);
    // A template must read `t` only through formulas: nothing to check.
    let _ = TIME;
    Ok(Template {
        affine,
        linear,
        f,
        fx,
        fs,
        value,
        depth,
    })
}

/// Player `i`'s cost as the full-estimate algorithm sees it: `grad_i
/// J_i` at a whole profile `x` (`N d`), through its mean.
#[derive(Debug)]
struct ProfileCost {
    model: Arc<Model>,
    i: usize,
    s: std::cell::RefCell<(Vec<f64>, super::Scratch)>,
}

impl PlayerCost for ProfileCost {
    fn partial_gradient(&self, t: f64, x: &[f64], out: &mut [f64]) {
        let d = self.model.shape.dim;
        let mut s = self.s.borrow_mut();
        let (mean, w) = &mut *s;
        self.model.mean(x, mean);
        let own = &x[self.i * d..(self.i + 1) * d];
        self.model.pseudo_gradient(self.i, t, own, mean, out, w);
    }
}

impl Game for AggregativeGame {
    fn shape(&self) -> Shape {
        self.model.shape
    }

    fn cost(&self, i: PlayerId) -> Box<dyn PlayerCost> {
        Box::new(ProfileCost {
            model: self.model.clone(),
            i: i.index(),
            s: std::cell::RefCell::new((vec![0.0; self.model.shape.dim], self.model.scratch())),
        })
    }

    fn pseudo_gradient(&self, t: f64, x: &[f64], out: &mut [f64]) {
        let d = self.model.shape.dim;
        let mut s = vec![0.0; d];
        self.model.mean(x, &mut s);
        let mut w = self.model.scratch();
        for (i, (xi, o)) in x.chunks_exact(d).zip(out.chunks_exact_mut(d)).enumerate() {
            self.model.pseudo_gradient(i, t, xi, &s, o, &mut w);
        }
    }

    fn constants(&self) -> MonotonicityConstants {
        self.constants.clone()
    }

    fn constants_exact(&self) -> bool {
        false
    }

    fn restricted_to(&self, i: PlayerId) -> Option<OwnGame> {
        let own = AggregativeGame {
            model: Arc::new(self.model.only(i)),
            constants: self.constants.clone(),
        };
        Some(OwnGame::new(Arc::new(own), i))
    }

    fn aggregative(&self) -> Option<Arc<Model>> {
        Some(self.model.clone())
    }

    fn input_names(&self) -> Vec<String> {
        self.model
            .inputs
            .declared
            .iter()
            .map(|i| i.name.clone())
            .collect()
    }

    fn input_values(&self, t: f64, out: &mut [f64]) {
        self.model.inputs.values_at(t, out, &mut Vec::new());
    }

    fn inputs_live(&self) -> bool {
        self.model.inputs.is_live()
    }

    fn set_input_values(&self, t: f64, values: &[f64]) {
        self.model.inputs.set_live(t, values);
    }

    fn inputs_of(&self, i: PlayerId) -> Vec<usize> {
        let inputs = &self.model.inputs;
        (0..inputs.len())
            .filter(|&k| inputs.declared[k].players.binary_search(&i.index()).is_ok())
            .collect()
    }

    /// The own block is the player's initial strategy
    /// ([`Model::initial_strategy`]); the other entries are drawn from the
    /// player's stream of the per-player schema.
    fn initial_estimate(&self, i: PlayerId, seed: u64) -> Vec<f64> {
        let mut s = crate::seed::SeedStream::new(seed, 1, i.0 as u64);
        let (lo, hi) = self.model.init;
        let d = self.model.shape.dim;
        let mut x: Vec<f64> = (0..self.model.shape.len())
            .map(|_| s.uniform(lo, hi))
            .collect();
        x[i.index() * d..(i.index() + 1) * d]
            .copy_from_slice(&self.model.initial_strategy(i, seed));
        x
    }

    fn describe(&self) -> String {
        let m = &self.model;
        format!(
            "aggregative game file {}: N = {}, d = {}, {} cost templates, {} boxes, {} shared constraints: the {} by a root in the aggregate (from {})",
            m.name,
            m.shape.players,
            m.shape.dim,
            m.templates.len(),
            m.boxes.len(),
            m.shared.len(),
            if m.shared.is_empty() { "equilibrium" } else { "variational equilibrium" },
            m.file
        )
    }
}

#[cfg(test)]
mod tests;
