//! Games defined by a TOML file of cost formulas (docs/games.md).
//!
//! ```toml
//! players = 3
//! dim = 1                  # x<i> when dim = 1; x<i>_0 .. x<i>_<dim-1> otherwise
//! [params]                 # named constants, usable in every formula
//! w = 0.3
//! [init]                   # every initial estimate entry uniform in [low, high]
//! low = -1.0
//! high = 1.0
//! [[cost]]                 # one per player
//! player = 0
//! J = "0.5*(x0 - 2*sin(w*t))^2 + 0.2*x0*x1"
//! ```
//!
//! Each player's `grad_i J_i`, its own Jacobian rows and `d/dt grad_i
//! J_i` are differentiated symbolically ([`crate::formula`]) and compiled.
//! A game whose pseudo-gradient has a constant Jacobian (every second
//! derivative a constant) is detected as affine, and the referee then
//! solves for `x*(t)` exactly. The file is validated before anything runs.

use std::sync::Arc;

use nalgebra::DMatrix;

use crate::constraints::Constraints;
use crate::formula;
use crate::game::{Game, MonotonicityConstants, OwnGame, PlayerCost};
use crate::ids::{PlayerId, Shape};
use crate::inputs::{Inputs, Recording};
use crate::seed::SeedStream;

mod compiled;
mod tables;

/// How much work [`FileGame::check_run`] does at most: checked ticks
/// times `(N d)^3` (a Cholesky factorisation per tick), about a second
/// of the debug build.
pub const CHECKED_RUN_WORK: u64 = 20_000_000;

use compiled::{compile, Compiled, FileCost};
use tables::{declare_inputs, init_boxes, parse_cost, shape_of, strategy, Raw, RawCost};

/// Why a game file was refused: the file, and the player and place.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {what}")]
pub struct GameFileError {
    /// The file, as given.
    pub file: String,
    /// What is wrong, and where.
    pub what: String,
}

/// Upper bound on players in a game file (every player's Jacobian rows
/// are derived symbolically).
pub const MAX_FILE_PLAYERS: usize = 1000;

/// Upper bound on `(players * dim)^2` in a game file: the entries of the
/// pseudo-gradient's Jacobian, every one a compiled program.
pub const MAX_FILE_JACOBIAN: usize = 1 << 20;

/// A validated game file.
#[derive(Clone, Debug)]
pub struct FileGame {
    file: String,
    name: String,
    shape: Shape,
    /// Per player, its box for the initial estimate.
    boxes: Vec<(f64, f64)>,
    /// Per player; `None` once the game is restricted to another player.
    costs: Vec<Option<Arc<Compiled>>>,
    /// `Q` when the pseudo-gradient is affine with a constant Jacobian.
    affine: Option<DMatrix<f64>>,
    constants: MonotonicityConstants,
    params: usize,
    /// `N d` zeros: where the affine offset `F^t(0)` is evaluated.
    zeros: Vec<f64>,
    /// The referee's evaluators (with their time slots), one per cost held.
    referee: Arc<std::sync::Mutex<Vec<Option<FileCost>>>>,
    /// Local sets and shared constraints, if any (restricted to one
    /// player's own in a player process).
    constraints: Option<Arc<Constraints>>,
    /// The file's `[check]` window and samples.
    check: (f64, usize),
    /// The inputs the costs read, and where their values come from.
    inputs: Arc<Inputs>,
}

impl FileGame {
    /// Parses and validates a game file. `file` names it in errors.
    pub fn parse(file: &str, text: &str) -> Result<FileGame, GameFileError> {
        let bad = |what: String| GameFileError {
            file: file.to_string(),
            what,
        };
        let raw: Raw = toml::from_str(text).map_err(|e| bad(e.to_string().trim().to_string()))?;
        let shape = shape_of(&raw).map_err(bad)?;
        for (k, v) in &raw.params {
            if k == "t" || strategy(k, shape).ok().flatten().is_some() || !v.is_finite() {
                return Err(bad(format!(
                    "[params] `{k}` = {v}: a parameter must be finite and not named t or like a strategy"
                )));
            }
        }
        let boxes = init_boxes(&raw, shape).map_err(&bad)?;
        let inputs = declare_inputs(&raw, shape).map_err(&bad)?;
        let names: Vec<&str> = inputs.iter().map(|i| i.name.as_str()).collect();
        let mut slots: Vec<Option<(usize, &RawCost)>> = vec![None; shape.players];
        for (n, c) in raw.cost.iter().enumerate() {
            let Some(slot) = slots.get_mut(c.player) else {
                return Err(bad(format!(
                    "[[cost]] for player {}: players are 0..{}",
                    c.player, shape.players
                )));
            };
            if slot.is_some() {
                return Err(bad(format!("player {} has two [[cost]] entries", c.player)));
            }
            *slot = Some((n, c));
        }
        let mut exprs = Vec::with_capacity(shape.players);
        for (i, slot) in slots.iter().enumerate() {
            let Some((_, c)) = slot else {
                return Err(bad(format!("player {i} has no [[cost]] entry")));
            };
            let e = parse_cost(&c.j, shape, &raw.params, &names)
                .map_err(|w| bad(format!("player {i}: J: {w}")))?;
            for (k, input) in inputs.iter().enumerate() {
                if e.reads(formula::SLOT + k) && !input.players.contains(&i) {
                    return Err(bad(format!(
                        "player {i}: J reads input `{}`, whose [[input]] lists players {:?} only: add {i} to its `players`",
                        input.name, input.players
                    )));
                }
            }
            exprs.push(e);
        }
        // Each player's Jacobian rows are `d` rows of `N d` programs: the
        // whole game holds `(N d)^2`, whatever the formulas.
        let entries = (shape.len() as u128).pow(2);
        if entries > MAX_FILE_JACOBIAN as u128 {
            return Err(bad(format!(
                "{} players of dimension {} make a Jacobian of {entries} entries, over the limit of {MAX_FILE_JACOBIAN}: players * dim must be at most 1024",
                shape.players, shape.dim
            )));
        }
        let compiled = exprs
            .iter()
            .zip(&slots)
            .enumerate()
            .map(|(i, (e, slot))| {
                let entry = slot.map(|(n, c)| (n, c.j.clone())).unwrap_or_default();
                compile(e, PlayerId(i as u32), shape, inputs.len(), entry).map_err(|_| {
                    bad(format!(
                        "player {i}: J: its derivatives grow past {} nodes, the limit: write the cost with fewer nested or multiplied terms",
                        formula::MAX_DERIVATIVE_NODES
                    ))
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut game = FileGame {
            file: file.to_string(),
            name: raw.name.clone().unwrap_or_else(|| file.to_string()),
            shape,
            boxes,
            costs: compiled
                .iter()
                .map(|(c, _)| Some(Arc::new(c.clone())))
                .collect(),
            affine: None,
            constants: MonotonicityConstants {
                mu: 0.0,
                theta_own: vec![],
                theta_others: vec![],
            },
            params: raw.params.len(),
            zeros: vec![0.0; shape.len()],
            referee: Arc::default(),
            constraints: None,
            check: (0.0, 1),
            inputs: Arc::new(Inputs::new(inputs)),
        };
        game.reset_referee();
        if compiled.iter().all(|(_, constant)| *constant) {
            let mut q = DMatrix::zeros(shape.len(), shape.len());
            let zeros = vec![0.0; shape.len()];
            for i in 0..shape.players {
                let mut rows = vec![0.0; shape.dim * shape.len()];
                game.cost(PlayerId(i as u32))
                    .jacobian_row(0.0, &zeros, &mut rows);
                for r in 0..shape.dim {
                    for col in 0..shape.len() {
                        q[(i * shape.dim + r, col)] = rows[r * shape.len() + col];
                    }
                }
            }
            game.affine = Some(q);
        }
        let check = raw.check.as_ref();
        let horizon = check.and_then(|c| c.horizon).unwrap_or(100.0);
        let samples = check.and_then(|c| c.samples).unwrap_or(64);
        if !(horizon.is_finite() && (0.0..=1e12).contains(&horizon)) {
            return Err(bad(format!(
                "[check] `horizon` must be a number of seconds in [0, 1e12], got {}",
                crate::numbers::shown(horizon)
            )));
        }
        if !(1..=10_000).contains(&samples) {
            return Err(bad(format!(
                "[check] `samples` must be an integer in 1..=10000, got {samples}"
            )));
        }
        game.constraints = crate::constraints::file::build(
            shape,
            &raw.params,
            &raw.local,
            &raw.shared,
            horizon,
            samples,
        )
        .map_err(&bad)?
        .map(Arc::new);
        game.check_finite().map_err(&bad)?;
        game.constants = game.check_monotone(horizon, samples).map_err(&bad)?;
        game.check = (horizon, samples);
        Ok(game)
    }

    /// The same game with its inputs read from `rec` (docs/inputs.md):
    /// every column must be one of its inputs. The costs are checked again
    /// (finite, strongly monotone) with the recorded values over the
    /// recording's span.
    pub fn with_recording(&self, rec: Arc<Recording>) -> Result<FileGame, GameFileError> {
        let bad = |what: String| GameFileError {
            file: self.file.clone(),
            what,
        };
        if self.inputs.is_empty() {
            return Err(bad(format!(
                "`--inputs {}`: the game has no [[input]], so there is nothing to read",
                rec.file
            )));
        }
        let mut g = self.clone();
        g.inputs = Arc::new(self.inputs.recorded(rec).map_err(&bad)?);
        g.reset_referee();
        if g.costs_held() == g.shape.players {
            let rec = g.inputs.recording().map(|r| r.span()).unwrap_or((0.0, 0.0));
            let horizon = self.check.0.max(rec.1);
            g.check_finite().map_err(&bad)?;
            g.constants = g.check_monotone(horizon, self.check.1).map_err(|e| {
                bad(format!(
                    "with the inputs of {}: {e}",
                    g.inputs.recording().map_or("", |r| r.file.as_str())
                ))
            })?;
        }
        Ok(g)
    }

    /// The inputs the costs read.
    pub fn inputs(&self) -> &Inputs {
        &self.inputs
    }

    /// The same game with live inputs (`--inputs live`, docs/inputs.md):
    /// their values are set per tick by the driver, from what is published
    /// on the run's `input/<name>` keys.
    pub fn with_live_inputs(&self) -> Result<FileGame, GameFileError> {
        if self.inputs.is_empty() {
            return Err(GameFileError {
                file: self.file.clone(),
                what: "`--inputs live`: the game has no [[input]], so there is nothing to read"
                    .into(),
            });
        }
        let mut g = self.clone();
        g.inputs = Arc::new(self.inputs.live());
        g.reset_referee();
        Ok(g)
    }

    /// The same game holding only player `i`'s cost: what a player process
    /// keeps after loading the file. It cannot answer for another player's
    /// cost nor for the pseudo-gradient, so it leaves the crate only inside
    /// an [`OwnGame`] ([`Game::restricted_to`]), which asks it for player
    /// `i`'s cost and data alone.
    pub(crate) fn only(&self, i: PlayerId) -> FileGame {
        let mut g = self.clone();
        for (j, c) in g.costs.iter_mut().enumerate() {
            if j != i.index() {
                *c = None;
            }
        }
        g.constraints = self.constraints.as_ref().map(|c| Arc::new(c.only(i)));
        g.reset_referee();
        g
    }

    /// Fresh referee evaluators for the costs held.
    fn reset_referee(&mut self) {
        let evals = self
            .costs
            .iter()
            .map(|c| {
                c.as_ref()
                    .map(|c| FileCost::new(c.clone(), self.inputs.clone()))
            })
            .collect();
        self.referee = Arc::new(std::sync::Mutex::new(evals));
    }

    /// How many players' costs this object holds.
    pub fn costs_held(&self) -> usize {
        self.costs.iter().filter(|c| c.is_some()).count()
    }

    /// Whether the referee's equilibrium is exact (an affine game).
    pub fn is_affine(&self) -> bool {
        self.affine.is_some()
    }

    fn compiled(&self, i: usize) -> &Arc<Compiled> {
        // A player process holds only its own cost and asks for no other;
        // the referee holds them all.
        match &self.costs[i] {
            Some(c) => c,
            None => panic!("player {i}'s cost is not held by this process"),
        }
    }

    /// Every cost and gradient finite at t = 0 at the centre of each box.
    fn check_finite(&self) -> Result<(), String> {
        let x: Vec<f64> = (0..self.shape.len())
            .map(|k| {
                let (lo, hi) = self.boxes[k / self.shape.dim];
                0.5 * (lo + hi)
            })
            .collect();
        let mut g = vec![0.0; self.shape.dim];
        for i in 0..self.shape.players {
            let c = self.compiled(i);
            let mut slots = vec![0.0; c.slots.len()];
            let mut stack = vec![0.0; c.depth];
            c.slots_at(0.0, &self.inputs, &mut slots, &mut stack);
            let j = c.value.eval_with(0.0, &x, &slots, &mut stack);
            if !j.is_finite() {
                return Err(format!(
                    "player {i}: J = {j} is not finite at t = 0 at the centre of the initial box"
                ));
            }
            self.cost(PlayerId(i as u32))
                .partial_gradient(0.0, &x, &mut g);
            if let Some(r) = g.iter().position(|v| !v.is_finite()) {
                return Err(format!(
                    "player {i}: d J / d x{i}{} is not finite at t = 0 at the centre of the initial box",
                    if self.shape.dim > 1 { format!("_{r}") } else { String::new() }
                ));
            }
        }
        Ok(())
    }

    /// Samples the symmetric part of the pseudo-gradient's Jacobian over
    /// the initial boxes and `[0, horizon]`; it must be positive definite
    /// everywhere sampled. Returns the constants (exact for an affine game).
    fn check_monotone(
        &self,
        horizon: f64,
        samples: usize,
    ) -> Result<MonotonicityConstants, String> {
        let (n, d) = (self.shape.len(), self.shape.dim);
        if let Some(q) = &self.affine {
            let c = MonotonicityConstants::of_affine(q, self.shape);
            if c.mu <= 0.0 {
                return Err(format!(
                    "not strongly monotone: the symmetric part of the (constant) Jacobian has smallest eigenvalue {:.4e}",
                    c.mu
                ));
            }
            return Ok(c);
        }
        let mut rng = SeedStream::new(0, 7, 0);
        let costs: Vec<_> = (0..self.shape.players)
            .map(|i| self.cost(PlayerId(i as u32)))
            .collect();
        let mut mu = f64::INFINITY;
        let mut own = vec![0.0f64; self.shape.players];
        let mut others = vec![0.0f64; self.shape.players];
        let mut rows = vec![0.0; d * n];
        for k in 0..samples {
            let t = if samples == 1 {
                0.0
            } else {
                horizon * k as f64 / (samples - 1) as f64
            };
            let x: Vec<f64> = (0..n)
                .map(|e| {
                    let (lo, hi) = self.boxes[e / d];
                    rng.uniform(lo, hi)
                })
                .collect();
            let jac = jacobian_at(&costs, self.shape, t, &x, &mut rows)
                .map_err(|e| format!("{e} at t = {}", short(t)))?;
            let c = MonotonicityConstants::of_affine(&jac, self.shape);
            if c.mu.is_nan() || c.mu <= 0.0 {
                return Err(format!(
                    "not strongly monotone: the symmetric part of the pseudo-gradient's Jacobian has smallest eigenvalue {:.4e} at t = {}, x = {}",
                    c.mu,
                    short(t),
                    point(&x)
                ));
            }
            mu = mu.min(c.mu);
            for i in 0..self.shape.players {
                own[i] = own[i].max(c.theta_own[i]);
                others[i] = others[i].max(c.theta_others[i]);
            }
        }
        Ok(MonotonicityConstants {
            mu,
            theta_own: own,
            theta_others: others,
        })
    }

    /// Checks the costs at the run's own instants `k h` (issue 38), as
    /// `Constraints::check_ticks` checks the sets: the file sampled its
    /// `[check]` window only, which misses a recording that dips between
    /// its samples or a default formula that does. At every tick while
    /// the work (ticks times `(N d)^3`) is at most [`CHECKED_RUN_WORK`],
    /// else that many ticks spread evenly (first and last included, at
    /// least 64): every input finite, every gradient finite at the centre
    /// of the initial boxes and, unless the Jacobian is constant, its
    /// symmetric part positive definite at a point drawn in them. Live
    /// inputs are not known ahead and are not checked. The error carries
    /// the tick and names the inputs' values there.
    pub fn check_run(&self, ticks: u64, h: f64) -> Result<(), (u64, String)> {
        if self.costs_held() < self.shape.players || self.inputs.is_live() {
            return Ok(());
        }
        let (n, d) = (self.shape.len(), self.shape.dim);
        let varies = self.affine.is_none();
        let work = if varies { (n as u64).pow(3) } else { 0 } + 16 * n as u64;
        let count = (ticks + 1).min((CHECKED_RUN_WORK / work).max(64));
        let centre: Vec<f64> = (0..n)
            .map(|e| 0.5 * (self.boxes[e / d].0 + self.boxes[e / d].1))
            .collect();
        let (mut g, mut rows) = (vec![0.0; d], vec![0.0; d * n]);
        let (mut ins, mut stack) = (vec![0.0; self.inputs.declared.len()], Vec::new());
        let mut rng = SeedStream::new(0, 7, 1);
        let costs: Vec<_> = (0..self.shape.players)
            .map(|i| self.cost(PlayerId(i as u32)))
            .collect();
        for j in 0..count {
            let k = match count {
                1 => 0,
                _ => (j as u128 * ticks as u128 / (count - 1) as u128) as u64,
            };
            let t = k as f64 * h;
            let with = |what: String, stack: &mut Vec<f64>| match self.inputs.is_empty() {
                true => (k, format!("{what} at t = {t}")),
                false => (
                    k,
                    format!(
                        "{what} at t = {t}, with the inputs {}",
                        self.inputs.describe_at(t, stack)
                    ),
                ),
            };
            self.inputs.values_at(t, &mut ins, &mut stack);
            if let Some(e) = ins.iter().position(|v| !v.is_finite()) {
                let input = &self.inputs.declared[e];
                return Err(with(
                    format!("[[input]] {e} (`{}`): its value is not finite", input.name),
                    &mut stack,
                ));
            }
            for (i, cost) in costs.iter().enumerate() {
                cost.partial_gradient(t, &centre, &mut g);
                if let Some(r) = g.iter().position(|v| !v.is_finite()) {
                    let c = if d > 1 {
                        format!("_{r}")
                    } else {
                        String::new()
                    };
                    return Err(with(format!("player {i}: d J / d x{i}{c} is not finite at the centre of the initial box"), &mut stack));
                }
            }
            if !varies {
                continue;
            }
            let x: Vec<f64> = (0..n)
                .map(|e| rng.uniform(self.boxes[e / d].0, self.boxes[e / d].1))
                .collect();
            let jac = match jacobian_at(&costs, self.shape, t, &x, &mut rows) {
                Ok(jac) => jac,
                Err(e) => return Err(with(e, &mut stack)),
            };
            let sym = (&jac + jac.transpose()) * 0.5;
            if sym.iter().all(|v| v.is_finite()) && sym.cholesky().is_some() {
                continue;
            }
            let mu = MonotonicityConstants::of_affine(&jac, self.shape).mu;
            // Never "not monotone ... smallest eigenvalue 1": a positive
            // estimate with a failed factorisation is rounding at the edge.
            let why = match mu > 0.0 {
                true => format!("is not numerically positive definite (its smallest eigenvalue, {mu:.4e}, is lost in rounding against its largest entries)"),
                false => format!("has smallest eigenvalue {mu:.4e}"),
            };
            return Err(with(
                format!("not strongly monotone: the symmetric part of the pseudo-gradient's Jacobian {why} at x = {}", point(&x)),
                &mut stack,
            ));
        }
        Ok(())
    }
}

/// The pseudo-gradient's Jacobian at `(t, x)` from `costs` (`rows` is
/// scratch of `d * n`), or, where a player's gradient or Jacobian row is
/// not finite (a formula overflows, as `exp(x)` does above about 709),
/// which player's cost and at which point: such a point says nothing of
/// monotonicity.
fn jacobian_at(
    costs: &[Box<dyn PlayerCost>],
    shape: Shape,
    t: f64,
    x: &[f64],
    rows: &mut [f64],
) -> Result<DMatrix<f64>, String> {
    let (n, d) = (shape.len(), shape.dim);
    let mut jac = DMatrix::zeros(n, n);
    let mut g = vec![0.0; d];
    for (i, cost) in costs.iter().enumerate() {
        cost.partial_gradient(t, x, &mut g);
        cost.jacobian_row(t, x, rows);
        let what = match (
            g.iter().all(|v| v.is_finite()),
            rows.iter().all(|v| v.is_finite()),
        ) {
            (true, true) => None,
            (false, _) => Some("its gradient is"),
            (true, false) => Some("its second derivatives are"),
        };
        if let Some(what) = what {
            return Err(format!(
                "player {i}'s cost (its [[cost]] entry): {what} not finite at x = {} (the formula overflows there: take an [init] box where it is finite)",
                point(x)
            ));
        }
        for r in 0..d {
            for col in 0..n {
                jac[(i * d + r, col)] = rows[r * n + col];
            }
        }
    }
    Ok(jac)
}

/// A number in a message: three decimals, or `{:.3e}` when that would be
/// long or lose it (never more than a dozen characters).
fn short(v: f64) -> String {
    match v == 0.0 || (1e-3..1e6).contains(&v.abs()) {
        true => format!("{v:.3}"),
        false => format!("{v:.3e}"),
    }
}

/// A point in a message, `[a, b, ...]`, each number [`short`]; past eight
/// entries the rest are counted, not shown.
fn point(x: &[f64]) -> String {
    let mut at: Vec<String> = x.iter().take(8).map(|v| short(*v)).collect();
    if x.len() > 8 {
        at.push(format!("... {} more", x.len() - 8));
    }
    format!("[{}]", at.join(", "))
}

impl Game for FileGame {
    fn shape(&self) -> Shape {
        self.shape
    }

    fn cost(&self, i: PlayerId) -> Box<dyn PlayerCost> {
        Box::new(FileCost::new(
            self.compiled(i.index()).clone(),
            self.inputs.clone(),
        ))
    }

    fn pseudo_gradient(&self, t: f64, x: &[f64], out: &mut [f64]) {
        let d = self.shape.dim;
        let evals = self.referee.lock().unwrap_or_else(|e| e.into_inner());
        for (i, e) in evals.iter().enumerate() {
            match e {
                Some(e) => e.partial_gradient(t, x, &mut out[i * d..(i + 1) * d]),
                None => panic!("player {i}'s cost is not held by this process"),
            }
        }
    }

    fn affine_jacobian(&self) -> Option<DMatrix<f64>> {
        self.affine.clone()
    }

    fn affine_offset(&self, t: f64, out: &mut [f64]) {
        self.pseudo_gradient(t, &self.zeros, out)
    }

    fn constants(&self) -> MonotonicityConstants {
        self.constants.clone()
    }

    fn constants_exact(&self) -> bool {
        self.affine.is_some()
    }

    /// Entry by entry uniform in the player's box, from the same seeded
    /// stream as the compiled robots game.
    fn initial_estimate(&self, i: PlayerId, seed: u64) -> Vec<f64> {
        let mut s = SeedStream::new(seed, 1, i.0 as u64);
        let (lo, hi) = self.boxes[i.index()];
        (0..self.shape.len()).map(|_| s.uniform(lo, hi)).collect()
    }

    fn describe(&self) -> String {
        format!(
            "game file {}: N = {}, d = {}, {} params, {} (from {})",
            self.name,
            self.shape.players,
            self.shape.dim,
            self.params,
            match (&self.constraints, self.is_affine()) {
                (Some(c), _) => format!(
                    "constrained ({} local sets, {} shared constraints): the variational equilibrium by semismooth Newton on its KKT system",
                    (0..self.shape.players)
                        .map(|i| c.local(PlayerId(i as u32)).len())
                        .sum::<usize>(),
                    c.multipliers()
                ),
                (None, true) => "affine: the equilibrium is solved exactly".into(),
                (None, false) => "nonlinear: the equilibrium by Newton's method".into(),
            },
            self.file
        )
    }

    fn restricted_to(&self, i: PlayerId) -> Option<OwnGame> {
        Some(OwnGame::new(Arc::new(self.only(i)), i))
    }

    fn constraints(&self) -> Option<Arc<Constraints>> {
        self.constraints.clone()
    }

    fn input_names(&self) -> Vec<String> {
        self.inputs
            .declared
            .iter()
            .map(|i| i.name.clone())
            .collect()
    }

    fn input_values(&self, t: f64, out: &mut [f64]) {
        self.inputs.values_at(t, out, &mut Vec::new());
    }

    fn inputs_live(&self) -> bool {
        self.inputs.is_live()
    }

    fn set_input_values(&self, t: f64, values: &[f64]) {
        self.inputs.set_live(t, values);
    }

    fn inputs_of(&self, i: PlayerId) -> Vec<usize> {
        (0..self.inputs.len())
            .filter(|&k| self.inputs.declared[k].players.contains(&i.index()))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    const NONLINEAR: &str = include_str!("../../../../examples/games/nonlinear.toml");
    const ROBOTS: &str = include_str!("../../../../examples/games/robots.toml");
    const COURNOT: &str = include_str!("../../../../examples/games/cournot.toml");

    fn refusal(text: &str) -> String {
        FileGame::parse("g.toml", text).unwrap_err().to_string()
    }

    /// A cost names its `[[cost]]` entry (its index among the file's
    /// tables, not the player's id), its formula and its value where its
    /// gradient is not finite, and nothing where the gradient is finite.
    #[test]
    fn a_cost_names_its_entry_where_its_gradient_is_not_finite() {
        let j0 = "0.5*x0^2 + 1e-300*exp(x0)";
        let j1 = "0.5*x1^2 + sqrt(x1 + 5)";
        let text = format!(
            "{HEAD}[[cost]]\nplayer = 1\nJ = \"{j1}\"\n[[cost]]\nplayer = 0\nJ = \"{j0}\"\n"
        );
        let g = FileGame::parse("g.toml", &text).unwrap();
        let (c0, c1) = (g.cost(PlayerId(0)), g.cost(PlayerId(1)));
        assert_eq!(c0.not_finite_at(0.0, &[1.0, -5.0]), None);
        assert_eq!(
            c0.not_finite_at(0.0, &[800.0, 0.0]).unwrap(),
            format!("[[cost]] 1 (J = \"{j0}\") evaluates to inf at x = [800.000, 0.000]")
        );
        assert_eq!(c1.not_finite_at(0.0, &[800.0, 0.0]), None);
        // A finite cost whose gradient is not: the gradient is shown.
        assert_eq!(
            c1.not_finite_at(0.0, &[1.0, -5.0]).unwrap(),
            format!("[[cost]] 0 (J = \"{j1}\") has the gradient [inf] at x = [1.000, -5.000]")
        );
    }

    const HEAD: &str = "players = 2\ndim = 1\n";

    /// The players of one host share a game and are each sent only the
    /// live inputs they read: the second one's values for an instant fill
    /// in what the first one's left unset, and never change a value set.
    #[test]
    fn live_values_of_an_instant_from_two_readers_are_merged_not_dropped() {
        let text = "players = 3\n\
            [[input]]\nname = \"s\"\nplayers = [0, 2]\n\
            [[input]]\nname = \"u\"\nplayers = [2]\ndefault = \"t\"\n\
            [[cost]]\nplayer = 0\nJ = \"0.5*(x0 - s)^2\"\n\
            [[cost]]\nplayer = 1\nJ = \"0.5*x1^2\"\n\
            [[cost]]\nplayer = 2\nJ = \"0.5*(x2 - s - u)^2\"\n";
        let game = FileGame::parse("g.toml", text)
            .unwrap()
            .with_live_inputs()
            .unwrap();
        let (p0, p2) = (game.cost(PlayerId(0)), game.cost(PlayerId(2)));
        // Player 0's tick carries s only; player 2's, s and u.
        game.set_input_values(0.5, &[3.0, f64::NAN]);
        game.set_input_values(0.5, &[3.0, 7.0]);
        let mut v = [0.0; 2];
        game.input_values(0.5, &mut v);
        assert_eq!(v, [3.0, 7.0]);
        let mut g = [0.0; 3];
        p2.partial_gradient(0.5, &[0.0, 0.0, 20.0], &mut g[..1]);
        assert_eq!(g[0], 20.0 - 3.0 - 7.0, "player 2 reads its own u");
        p0.partial_gradient(0.5, &[5.0, 0.0, 0.0], &mut g[..1]);
        assert_eq!(g[0], 5.0 - 3.0);
        // A value once set stays what every reader of the instant reads.
        game.set_input_values(0.5, &[4.0, 8.0]);
        game.input_values(0.5, &mut v);
        assert_eq!(v, [3.0, 7.0]);
    }

    fn two(j0: &str, j1: &str) -> String {
        format!("{HEAD}[[cost]]\nplayer = 0\nJ = \"{j0}\"\n[[cost]]\nplayer = 1\nJ = \"{j1}\"\n")
    }

    #[test]
    fn every_refusal_names_the_file_the_player_and_the_place() {
        let ok = "0.5*x1^2";
        let cases: [(String, &str); 10] = [
            (two("0.5*x0^2 + z", ok), "g.toml: player 0: J: column 12: unknown variable `z`"),
            (two("0.5*x0^2 + foo(x0)", ok), "g.toml: player 0: J: column 12: unknown function `foo`"),
            (two("0.5*(x0^2", ok), "g.toml: player 0: J: column 5: syntax error"),
            (two("0.5*x0^2", "0.5*x1_0^2"), "g.toml: player 1: J: column 5: dimension mismatch: `x1_0` names a coordinate, but dim = 1"),
            (two("0.5*x0^2 + x2", ok), "g.toml: player 0: J: column 12: `x2` is not a strategy: players are 0..2"),
            (format!("{HEAD}[[cost]]\nplayer = 0\nJ = \"x0^2\"\n[[cost]]\nplayer = 0\nJ = \"x0^2\"\n"), "g.toml: player 0 has two [[cost]] entries"),
            (format!("{HEAD}[[cost]]\nplayer = 0\nJ = \"x0^2\"\n"), "g.toml: player 1 has no [[cost]] entry"),
            (two("0.5*x0^2 + log(x0 - 5)", ok), "g.toml: player 0: J = NaN is not finite at t = 0"),
            (two("-0.5*x0^2", ok), "g.toml: not strongly monotone: the symmetric part of the (constant) Jacobian has smallest eigenvalue"),
            (two("0.5*x0^2 - 0.3*x0^4", ok), "g.toml: not strongly monotone: the symmetric part of the pseudo-gradient's Jacobian has smallest eigenvalue"),
        ];
        for (text, want) in cases {
            let got = refusal(&text);
            assert!(got.starts_with(want), "got  {got}\nwant {want}");
        }
        // A quartic is refused where it fails, with the point.
        assert!(refusal(&two("0.5*x0^2 - 0.3*x0^4", "0.5*x1^2")).contains("at t = "));
        let bad_toml = refusal("players = 2\nplayers = 3\n");
        assert!(
            bad_toml.starts_with("g.toml: TOML parse error"),
            "{bad_toml}"
        );
        assert!(refusal("players = 2\ncosts = []\n").contains("unknown field `costs`"));
        assert!(refusal(&format!("players = 0\n{}", "")).contains("`players` must be in"));
        // Game files and settings agree on the least N and the largest d.
        assert_eq!(
            refusal("players = 1\ndim = 1\n"),
            "g.toml: `players` must be in 2..=1000, got 1"
        );
        assert_eq!(
            refusal("players = 2\ndim = 65\n"),
            "g.toml: `dim` must be in 1..=64, got 65"
        );
    }

    const TARGETS: &str = include_str!("../../../../examples/games/robots-targets.toml");

    fn with_input(input: &str, j0: &str) -> String {
        format!(
            "{HEAD}[params]\nw = 2\n{input}\n[[cost]]\nplayer = 0\nJ = \"{j0}\"\n[[cost]]\nplayer = 1\nJ = \"0.5*x1^2\"\n"
        )
    }

    #[test]
    fn inputs_are_refused_by_name_when_they_shadow_or_reach_an_unlisted_player() {
        let cases = [
            ("[[input]]\nname = \"w\"\nplayers = [0]", "0.5*x0^2", "g.toml: [[input]] 0 (`w`): the name shadows the param `w`"),
            ("[[input]]\nname = \"t\"\nplayers = [0]", "0.5*x0^2", "g.toml: [[input]] 0 (`t`): the name shadows the time t"),
            ("[[input]]\nname = \"x1\"\nplayers = [0]", "0.5*x0^2", "g.toml: [[input]] 0 (`x1`): the name shadows a strategy"),
            ("[[input]]\nname = \"x7\"\nplayers = [0]", "0.5*x0^2", "g.toml: [[input]] 0 (`x7`): the name shadows a strategy"),
            ("[[input]]\nname = \"sin\"\nplayers = [0]", "0.5*x0^2", "g.toml: [[input]] 0 (`sin`): the name shadows the function `sin`"),
            ("[[input]]\nname = \"2s\"\nplayers = [0]", "0.5*x0^2", "g.toml: [[input]] 0 (`2s`): `name` must be a name"),
            ("[[input]]\nname = \"s\"\nplayers = [0]\n[[input]]\nname = \"s\"\nplayers = [1]", "0.5*x0^2", "g.toml: [[input]] 1 (`s`): a second [[input]] named `s`"),
            ("[[input]]\nname = \"s\"\nplayers = [2]", "0.5*x0^2", "g.toml: [[input]] 0 (`s`): `players`: player 2 is not in 0..2"),
            ("[[input]]\nname = \"s\"\nplayers = []", "0.5*x0^2", "g.toml: [[input]] 0 (`s`): `players` is empty"),
            ("[[input]]\nname = \"s\"\nplayers = [0]\ndefault = \"x0\"", "0.5*x0^2", "g.toml: [[input]] 0 (`s`): `default`: column 1: unknown variable `x0` (a default may read t and the params only)"),
            ("[[input]]\nname = \"s\"\nplayers = [1]", "0.5*(x0 - s)^2", "g.toml: player 0: J reads input `s`, whose [[input]] lists players [1] only: add 0 to its `players`"),
            ("[[input]]\nname = \"s\"\nplayers = [0]\nunits = \"m\"", "0.5*x0^2", "g.toml: TOML parse error"),
        ];
        for (input, j0, want) in cases {
            let got = refusal(&with_input(input, j0));
            assert!(got.starts_with(want), "got  {got}\nwant {want}");
        }
    }

    #[test]
    fn an_input_reads_its_default_then_its_recording() {
        let text = with_input(
            "[[input]]\nname = \"s\"\nplayers = [0]\ndefault = \"w*t\"",
            "0.5*(x0 - s)^2 + 0.1*x0*x1",
        );
        let g = FileGame::parse("g.toml", &text).unwrap();
        assert!(
            g.is_affine(),
            "an input in the offset keeps the game affine"
        );
        assert_eq!(g.input_names(), vec!["s".to_string()]);
        let grad = |g: &FileGame, t: f64| {
            let mut out = [0.0];
            g.cost(PlayerId(0))
                .partial_gradient(t, &[1.0, 0.0], &mut out);
            out[0]
        };
        // d/dx0 = x0 - s + 0.1 x1, with s = w t = 2 t by default.
        assert_eq!(grad(&g, 3.0), 1.0 - 6.0);
        let rec = Recording::parse("r.csv", "t,s\n0,10\n2,20\n").unwrap();
        let r = g.with_recording(Arc::new(rec)).unwrap();
        assert_eq!(grad(&r, 1.0), 1.0 - 15.0);
        assert_eq!(grad(&r, 9.0), 1.0 - 20.0, "held after the last row");
        let mut v = [0.0];
        r.input_values(0.5, &mut v);
        assert_eq!(v, [12.5]);
        // A player process keeps the recording with its own cost.
        assert_eq!(grad(&r.only(PlayerId(0)), 1.0), 1.0 - 15.0);
        // A column that is no input is refused by name.
        let other = Recording::parse("r.csv", "t,s,u\n0,1,2\n").unwrap();
        let e = g.with_recording(Arc::new(other)).unwrap_err().to_string();
        assert_eq!(
            e,
            "g.toml: r.csv: `u` in the header is not an input of the game (its inputs: s)"
        );
        // A recording that breaks strong monotonicity is refused: an input
        // that scales a player's own curvature.
        let text = with_input(
            "[[input]]\nname = \"c\"\nplayers = [0]\ndefault = 1",
            "0.5*c*x0^2",
        );
        let g = FileGame::parse("g.toml", &text).unwrap();
        assert!(!g.is_affine());
        let bad = Recording::parse("r.csv", "t,c\n0,1\n50,-1\n").unwrap();
        let e = g.with_recording(Arc::new(bad)).unwrap_err().to_string();
        assert!(
            e.starts_with("g.toml: with the inputs of r.csv: not strongly monotone"),
            "{e}"
        );
    }

    proptest::proptest! {
        /// Issue 38: a game that stops being strongly monotone, or whose
        /// gradient stops being finite, at one tick of the run only
        /// (between the file's 64 check instants: an input recording that
        /// dips, a default formula that does, a cost that turns NaN) is
        /// refused by `check_run` at that tick, the inputs' values named;
        /// a run that ends before the tick is taken.
        #[test]
        fn a_game_broken_at_one_tick_of_the_run_is_refused_at_that_tick(
            k in 1u64..5000,
            h in proptest::sample::select(vec![0.001, 0.01, 0.1, 0.5]),
            how in 0usize..3,
        ) {
            let at = k as f64 * h;
            let half = 0.3 * h;
            let input = |d: &str| format!("[[input]]\nname = \"c\"\nplayers = [0]\ndefault = \"{d}\"");
            let bump = format!("max(0, 1 - abs(t - {at:e}) / {half:e})");
            let loaded = match how {
                0 => {
                    let rec = Recording::parse("r.csv", &format!("t,c\n0,1\n{:e},1\n{at:e},-1\n{:e},1\n", at - half, at + half)).unwrap();
                    FileGame::parse("g.toml", &with_input(&input("1"), "0.5*c*x0^2")).unwrap().with_recording(Arc::new(rec))
                }
                1 => FileGame::parse("g.toml", &with_input(&input(&format!("1 - 2*{bump}")), "0.5*c*x0^2")),
                _ => FileGame::parse("g.toml", &with_input(&input("1"), &format!("0.5*x0^2 + x0*sqrt(-{bump})"))),
            };
            let g = match loaded {
                Ok(g) => g,
                // The dip covers one of the file's own check instants (64
                // over [0, max(100, the recording's end)]): loading refuses
                // it first, and must name an instant inside the dip.
                Err(e) => {
                    let e = e.to_string();
                    let t: Option<f64> = e.split(" at t = ").nth(1).and_then(|r| r.split([',', ' ']).next()).and_then(|t| t.parse().ok());
                    proptest::prop_assert!(t.is_some_and(|t| (t - at).abs() <= half + 1e-3), "the refusal names no instant in the dip at {} +- {}: {}", at, half, e);
                    return Ok(());
                }
            };
            let (tick, e) = g.check_run(k + 10, h).unwrap_err();
            proptest::prop_assert_eq!(tick, k, "{}", e);
            let want = match how {
                2 => "player 0: d J / d x0 is not finite at the centre of the initial box at t = ",
                _ => "not strongly monotone: the symmetric part of the pseudo-gradient's Jacobian has smallest eigenvalue ",
            };
            proptest::prop_assert!(e.starts_with(want), "{}", e);
            let from = ["c = -1 (r.csv)", "c = -1 (its default)", "c = 1 (its default)"][how];
            proptest::prop_assert!(e.ends_with(&format!(", with the inputs {from}")), "{}", e);
            proptest::prop_assert!(g.check_run(k - 1, h).is_ok());
        }
    }

    #[test]
    fn the_robots_with_a_target_from_inputs_default_to_the_paper_s_target() {
        let a = FileGame::parse("robots-targets.toml", TARGETS).unwrap();
        let b = FileGame::parse("robots.toml", ROBOTS).unwrap();
        let x: Vec<f64> = (0..10).map(|k| 3.0 + k as f64).collect();
        for t in [0.0, 17.3, 250.0] {
            let (mut ga, mut gb) = ([0.0; 10], [0.0; 10]);
            a.pseudo_gradient(t, &x, &mut ga);
            b.pseudo_gradient(t, &x, &mut gb);
            for (u, v) in ga.iter().zip(&gb) {
                assert!((u - v).abs() < 1e-12, "t = {t}: {u} vs {v}");
            }
        }
    }

    /// docs/games.md: `^` groups from the left (`2^3^2` is `(2^3)^2`) and
    /// binds tighter than a leading minus (`-2^2` is `-(2^2)`).
    #[test]
    fn powers_group_from_the_left_as_docs_games_md_says() {
        for (k, want) in [
            ("2^3^2", 64.0),
            ("(2^3)^2", 64.0),
            ("2^(3^2)", 512.0),
            ("-2^2", -4.0),
        ] {
            // grad_0 of x0^2/2 - k x0 at x0 = 0 is -k.
            let g = FileGame::parse("g.toml", &two(&format!("0.5*x0^2 - x0*({k})"), "0.5*x1^2"))
                .unwrap();
            let mut out = [0.0];
            g.cost(PlayerId(0))
                .partial_gradient(0.0, &[0.0, 0.0], &mut out);
            assert_eq!(-out[0], want, "{k}");
        }
    }

    #[test]
    fn a_player_process_keeps_only_its_own_cost() {
        let g = FileGame::parse("nonlinear.toml", NONLINEAR).unwrap();
        assert_eq!(g.costs_held(), 3);
        let mine = g.only(PlayerId(1));
        assert_eq!(mine.costs_held(), 1);
        let mut a = [0.0];
        let mut b = [0.0];
        let x = [0.3, -0.2, 0.9];
        g.cost(PlayerId(1)).partial_gradient(1.5, &x, &mut a);
        mine.cost(PlayerId(1)).partial_gradient(1.5, &x, &mut b);
        assert_eq!(a, b);
    }

    #[test]
    fn quadratic_files_are_affine_and_the_others_are_not() {
        assert!(FileGame::parse("robots.toml", ROBOTS).unwrap().is_affine());
        assert!(FileGame::parse("cournot.toml", COURNOT)
            .unwrap()
            .is_affine());
        let nl = FileGame::parse("nonlinear.toml", NONLINEAR).unwrap();
        assert!(!nl.is_affine() && !nl.constants_exact());
        assert!(nl.constants().mu > 0.0);
    }

    /// `J_0` of the nonlinear example, written out by hand.
    fn j0(t: f64, x: &[f64]) -> f64 {
        0.5 * (x[0] - 2.0 * (0.3 * t).sin()).powi(2)
            + 0.2 * x[0] * x[1]
            + 0.3 * (1.0 + x[0].exp()).ln()
    }

    proptest! {
        #[test]
        fn gradients_match_the_hand_written_gradient_and_central_differences(
            t in 0.0..50.0f64,
            x in proptest::collection::vec(-3.0..3.0f64, 3),
        ) {
            let g = FileGame::parse("nonlinear.toml", NONLINEAR).unwrap();
            let c = g.cost(PlayerId(0));
            let mut grad = [0.0];
            c.partial_gradient(t, &x, &mut grad);
            // d J_0 / d x0 by hand.
            let s = 1.0 / (1.0 + (-x[0]).exp());
            let hand = x[0] - 2.0 * (0.3 * t).sin() + 0.2 * x[1] + 0.3 * s;
            prop_assert!((grad[0] - hand).abs() < 1e-12, "{} vs {}", grad[0], hand);
            let h = 1e-6;
            let (mut hi, mut lo) = (x.clone(), x.clone());
            hi[0] += h;
            lo[0] -= h;
            let fd = (j0(t, &hi) - j0(t, &lo)) / (2.0 * h);
            prop_assert!((grad[0] - fd).abs() < 1e-6 * (1.0 + fd.abs()));
            // Its Jacobian row and time derivative against differences of
            // the gradient.
            let mut row = [0.0; 3];
            c.jacobian_row(t, &x, &mut row);
            for col in 0..3 {
                let (mut hi, mut lo) = (x.clone(), x.clone());
                hi[col] += h;
                lo[col] -= h;
                let (mut a, mut b) = ([0.0], [0.0]);
                c.partial_gradient(t, &hi, &mut a);
                c.partial_gradient(t, &lo, &mut b);
                let fd = (a[0] - b[0]) / (2.0 * h);
                prop_assert!((row[col] - fd).abs() < 1e-6 * (1.0 + fd.abs()));
            }
            let mut rate = [0.0];
            c.gradient_rate(t, &x, &mut rate);
            prop_assert!((rate[0] + 0.6 * (0.3 * t).cos()).abs() < 1e-12);
        }
    }
}

#[cfg(test)]
mod init_tests {
    use crate::runfile::RunFile;

    /// Any finite number, from every bit pattern, and the edges of the
    /// initial boxes' bound often.
    fn any_finite() -> impl proptest::strategy::Strategy<Value = f64> {
        use proptest::prelude::*;
        prop_oneof![
            proptest::num::u64::ANY
                .prop_map(f64::from_bits)
                .prop_filter("finite", |v| v.is_finite()),
            (-1e160..1e160f64),
            (-10.0..10.0f64),
            proptest::sample::select(vec![-f64::MAX, f64::MAX, -1e308, 1e154, 3.35e153, 0.0]),
        ]
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(200))]
        /// Every initial box, at every size of game: refused naming the
        /// `[init]` entry, or every initial estimate is finite, and so are
        /// tick 0's tracking and consensus errors (what the coordinator
        /// reports first).
        #[test]
        fn every_init_box_is_refused_by_name_or_gives_finite_errors(
            a in any_finite(),
            b in any_finite(),
            players in 2usize..7,
            dim in 1usize..4,
            own in proptest::bool::ANY,
        ) {
            let (lo, hi) = (a.min(b), a.max(b));
            let mut text = format!("players = {players}\ndim = {dim}\n");
            match own {
                false => text += &format!("[init]\nlow = {lo:e}\nhigh = {hi:e}\n"),
                true => text += &format!("[init]\nlow = -1.0\nhigh = 1.0\n[[init.player]]\nplayer = 1\nlow = {lo:e}\nhigh = {hi:e}\n"),
            }
            for i in 0..players {
                let x = |c: usize| match dim {
                    1 => format!("x{i}"),
                    _ => format!("x{i}_{c}"),
                };
                let j: Vec<String> = (0..dim).map(|c| format!("0.5*{}^2", x(c))).collect();
                text += &format!("[[cost]]\nplayer = {i}\nJ = \"{}\"\n", j.join(" + "));
            }
            let settings = RunFile::from_toml("game = \"g.toml\"\n")
                .unwrap()
                .settings_with(&|_| Ok(text.clone()));
            let spec = match settings.map_err(|e| e.to_string()).and_then(|s| s.validate().map_err(|e| e.to_string())) {
                Err(e) => {
                    proptest::prop_assert!(e.contains("[init]") || e.contains("[[init.player]]"), "{}", e);
                    proptest::prop_assert!(e.contains("is too large"), "{}", e);
                    return Ok(());
                }
                Ok(spec) => spec,
            };
            let mut c = spec.coordinator().unwrap();
            c.start(std::time::Duration::ZERO).unwrap();
            let mut row = None;
            for i in spec.ids() {
                let x = spec.player(i).estimate().to_vec();
                proptest::prop_assert!(x.iter().all(|v| v.is_finite()), "{:?}", x);
                row = c.handle_report(i, 0, &x).unwrap();
            }
            let row = row.unwrap();
            proptest::prop_assert!(row.tracking_error.is_finite() && row.consensus_error.is_finite(), "{:?}", row);
        }
    }
}
