//! Aggregative games (docs/aggregative.md): every cost reads the player's
//! own strategy `x_i` and the mean `s = (1/N) sum_j x_j` of all
//! strategies, never another player's strategy directly.
//!
//! A game file with `aggregative = true` declares its costs as templates
//! over player ranges ([`mod@file`]); each template is differentiated once
//! (`d/dx` and `d/ds`), so the file's size and its compile time do not
//! grow with `N`. What a game of this kind gives the rest of the core:
//!
//! - [`Model`]: the compiled templates, every player's constants, boxes
//!   and shares of the shared constraints; the pseudo-gradient
//!   `F_i(x_i, s) = grad_x J_i + (1/N) grad_s J_i` of any player.
//! - [`AggregativeCost`]: what player `i` holds (its own template and
//!   constants only).
//! - [`referee::Referee`]: the exact Nash (or variational) equilibrium at
//!   every instant in time linear in `N`.

use std::fmt::Debug;
use std::sync::Arc;

use crate::formula::{Program, TIME};
use crate::ids::{PlayerId, Shape};

pub mod block;
mod budget;
pub mod file;
mod lanes;
pub mod referee;
mod select;

/// Largest `N` of an aggregative game (docs/aggregative.md): each player
/// holds O(d) numbers, so the bound is the run's time, not its memory.
pub const MAX_AGGREGATIVE_PLAYERS: usize = 1_000_000;

/// One template's compiled programs. Their variables are
/// `[x (d), s (d), i, player params...]` and `t`.
#[derive(Clone, Debug)]
pub(crate) struct Template {
    /// `F_r = dJ/dx_r + (1/N) dJ/ds_r`, `d` programs.
    pub f: Vec<Program>,
    /// `dF_r/dx_c`, row-major `d x d`.
    pub fx: Vec<Program>,
    /// `dF_r/ds_c`, row-major `d x d`.
    pub fs: Vec<Program>,
    /// `J` itself.
    pub value: Program,
    /// The most registers any of its programs takes.
    pub depth: usize,
    /// Whether `dF/dx` and `dF/ds` read no strategy (`F` affine in the
    /// own strategy): one Newton step then solves a player's box problem.
    pub affine: bool,
    /// Whether they read no aggregate either (`F` affine in `(x, s)`): an
    /// instant's `F` is then its value at one point and a line.
    pub linear: bool,
}

/// A box template: `low` and `high`, `d` programs each (of `t`, `i`, the
/// params and the player params).
#[derive(Clone, Debug)]
pub(crate) struct BoxTemplate {
    pub low: Vec<Program>,
    pub high: Vec<Program>,
}

/// One shared constraint `sum_i a_i . x_i <= b(t)`.
#[derive(Clone, Debug)]
pub(crate) struct SharedRow {
    pub b: Program,
    /// The term templates (`a`, `d` programs each).
    pub terms: Vec<Vec<Program>>,
    /// Per player, its term's index, or `NONE` (a zero row).
    pub term_of: Vec<u32>,
}

/// No template.
pub(crate) const NONE: u32 = u32::MAX;

/// A compiled aggregative game: templates and per-player constants.
#[derive(Clone, Debug)]
pub struct Model {
    pub(crate) file: String,
    pub(crate) name: String,
    pub(crate) shape: Shape,
    /// Player params' names, in variable order.
    pub(crate) param_names: Vec<String>,
    /// Per player `[i, player params...]` (`1 + P` entries each).
    pub(crate) pvars: Vec<f64>,
    /// The first player whose constants `pvars` holds (a player
    /// process's model holds one player's: `pvars_from = i`).
    pub(crate) pvars_from: usize,
    pub(crate) templates: Vec<Template>,
    pub(crate) cost_of: Vec<u32>,
    pub(crate) boxes: Vec<BoxTemplate>,
    pub(crate) box_of: Vec<u32>,
    pub(crate) shared: Vec<SharedRow>,
    /// The `[init]` box of every entry.
    pub(crate) init: (f64, f64),
    /// The most registers any program takes.
    pub(crate) depth: usize,
    /// The `[[input]]` the costs read (slots of their programs), and where
    /// their values come from (docs/inputs.md).
    pub(crate) inputs: Arc<crate::inputs::Inputs>,
    /// The last instant's boxes, shared by the block and the referee.
    pub(crate) box_memo: lanes::BoxMemo,
}

/// Scratch for evaluating one player's programs (and, once asked for
/// every player's violation, their boxes and rows).
#[derive(Clone, Debug, Default)]
pub struct Scratch {
    vars: Vec<f64>,
    regs: Vec<f64>,
    /// The inputs' values at the instant, and their defaults' stack.
    slots: Vec<f64>,
    stack: Vec<f64>,
    bulk: Option<Box<Bulk>>,
}

/// Every player's boxes and rows at one instant.
#[derive(Clone, Debug)]
struct Bulk {
    lanes: lanes::Lanes,
    lo: Vec<f64>,
    hi: Vec<f64>,
    a: Vec<f64>,
}

impl Model {
    /// `N` players of dimension `d`.
    pub fn shape(&self) -> Shape {
        self.shape
    }

    /// How many shared constraints.
    pub fn multipliers(&self) -> usize {
        self.shared.len()
    }

    /// Whether any player has a box.
    pub fn has_boxes(&self) -> bool {
        self.box_of.iter().any(|&b| b != NONE)
    }

    /// The file the game came from.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// A scratch buffer for [`Model::pseudo_gradient`] and the rest.
    pub fn scratch(&self) -> Scratch {
        Scratch {
            vars: vec![0.0; 2 * self.shape.dim + 1 + self.param_names.len()],
            regs: vec![0.0; self.depth.max(1)],
            slots: vec![0.0; self.inputs.len()],
            stack: Vec::new(),
            bulk: None,
        }
    }

    /// Loads `[x, s, i, params]` of player `i` into the scratch.
    fn load(&self, i: usize, x: &[f64], s: &[f64], w: &mut Scratch) {
        let d = self.shape.dim;
        let p = 1 + self.param_names.len();
        let row = (i - self.pvars_from) * p;
        w.vars[..d].copy_from_slice(x);
        w.vars[d..2 * d].copy_from_slice(s);
        w.vars[2 * d..].copy_from_slice(&self.pvars[row..row + p]);
    }

    /// The inputs' values at `t` into the scratch's slots.
    fn slots(&self, t: f64, w: &mut Scratch) {
        if !self.inputs.is_empty() {
            self.inputs.values_at(t, &mut w.slots, &mut w.stack);
        }
    }

    /// `F_i(x_i, s)` into `out` (`d` entries).
    pub fn pseudo_gradient(
        &self,
        i: usize,
        t: f64,
        x: &[f64],
        s: &[f64],
        out: &mut [f64],
        w: &mut Scratch,
    ) {
        self.load(i, x, s, w);
        self.slots(t, w);
        let tp = &self.templates[self.cost_of[i] as usize];
        for (o, p) in out.iter_mut().zip(&tp.f) {
            *o = p.eval_with(t, &w.vars, &w.slots, &mut w.regs);
        }
    }

    /// `F_i`, `dF_i/dx` and `dF_i/ds` (row-major `d x d` each) at `(x, s)`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn derivatives(
        &self,
        i: usize,
        t: f64,
        x: &[f64],
        s: &[f64],
        f: &mut [f64],
        fx: &mut [f64],
        fs: &mut [f64],
        w: &mut Scratch,
    ) {
        self.load(i, x, s, w);
        self.slots(t, w);
        let tp = &self.templates[self.cost_of[i] as usize];
        for (o, p) in f.iter_mut().zip(&tp.f) {
            *o = p.eval_with(t, &w.vars, &w.slots, &mut w.regs);
        }
        for (o, p) in fx.iter_mut().zip(&tp.fx) {
            *o = p.eval_with(t, &w.vars, &w.slots, &mut w.regs);
        }
        for (o, p) in fs.iter_mut().zip(&tp.fs) {
            *o = p.eval_with(t, &w.vars, &w.slots, &mut w.regs);
        }
    }

    /// `J_i(x_i, s)`.
    pub fn value(&self, i: usize, t: f64, x: &[f64], s: &[f64], w: &mut Scratch) -> f64 {
        self.load(i, x, s, w);
        self.slots(t, w);
        let tp = &self.templates[self.cost_of[i] as usize];
        tp.value.eval_with(t, &w.vars, &w.slots, &mut w.regs)
    }

    /// Player `i`'s box at `t` into `low` and `high` (`d` each); unbounded
    /// (`-inf`, `inf`) without one.
    pub fn bounds(&self, i: usize, t: f64, low: &mut [f64], high: &mut [f64], w: &mut Scratch) {
        let b = self.box_of[i];
        if b == NONE {
            low.fill(f64::NEG_INFINITY);
            high.fill(f64::INFINITY);
            return;
        }
        let d = self.shape.dim;
        // Bounds read no strategy: x and s are loaded as zeros.
        w.vars[..2 * d].fill(0.0);
        let p = 1 + self.param_names.len();
        let row = (i - self.pvars_from) * p;
        w.vars[2 * d..].copy_from_slice(&self.pvars[row..row + p]);
        self.slots(t, w);
        let bt = &self.boxes[b as usize];
        for (o, p) in low.iter_mut().zip(&bt.low) {
            *o = p.eval_with(t, &w.vars, &w.slots, &mut w.regs);
        }
        for (o, p) in high.iter_mut().zip(&bt.high) {
            *o = p.eval_with(t, &w.vars, &w.slots, &mut w.regs);
        }
    }

    /// Player `i`'s rows of the shared constraints at `t` (`m` rows of
    /// `d`, row-major) into `a`.
    pub fn rows(&self, i: usize, t: f64, a: &mut [f64], w: &mut Scratch) {
        let d = self.shape.dim;
        let p = 1 + self.param_names.len();
        let row = (i - self.pvars_from) * p;
        w.vars[..2 * d].fill(0.0);
        w.vars[2 * d..].copy_from_slice(&self.pvars[row..row + p]);
        self.slots(t, w);
        for (c, sh) in self.shared.iter().enumerate() {
            let out = &mut a[c * d..(c + 1) * d];
            match sh.term_of[i] {
                NONE => out.fill(0.0),
                k => {
                    for (o, p) in out.iter_mut().zip(&sh.terms[k as usize]) {
                        *o = p.eval_with(t, &w.vars, &w.slots, &mut w.regs);
                    }
                }
            }
        }
    }

    /// The shared constraints' right-hand sides `b(t)` into `out` (`m`).
    pub fn b(&self, t: f64, out: &mut [f64], w: &mut Scratch) {
        w.vars.fill(0.0);
        self.slots(t, w);
        for (o, sh) in out.iter_mut().zip(&self.shared) {
            *o = sh.b.eval_with(t, &w.vars, &w.slots, &mut w.regs);
        }
    }

    /// Player `i`'s initial strategy (`d` entries): uniform in `[init]`
    /// from the player's own seeded stream.
    pub fn initial_strategy(&self, i: PlayerId, seed: u64) -> Vec<f64> {
        let mut s = crate::seed::SeedStream::new(seed, 7, i.0 as u64);
        let (lo, hi) = self.init;
        (0..self.shape.dim).map(|_| s.uniform(lo, hi)).collect()
    }

    /// The mean of the strategies `x` (`N d`) into `s` (`d`), summed in
    /// id order.
    pub fn mean(&self, x: &[f64], s: &mut [f64]) {
        let d = self.shape.dim;
        s.fill(0.0);
        for xi in x.chunks_exact(d) {
            for (a, b) in s.iter_mut().zip(xi) {
                *a += b;
            }
        }
        let inv = 1.0 / self.shape.players as f64;
        s.iter_mut().for_each(|a| *a *= inv);
    }

    /// The largest violation of the strategies `x` (`N d`) at `t`: of
    /// each player's box (the distance outside it) and of each shared
    /// constraint (`max(0, sum_i a_i . x_i - b)`); `None` for a game
    /// with neither.
    pub fn violation(&self, t: f64, x: &[f64], w: &mut Scratch) -> Option<f64> {
        if !self.has_boxes() && self.shared.is_empty() {
            return None;
        }
        let (n, d, m) = (self.shape.players, self.shape.dim, self.shared.len());
        let bulk = w.bulk.get_or_insert_with(|| {
            Box::new(Bulk {
                lanes: lanes::Lanes::new(self),
                lo: vec![0.0; n * d],
                hi: vec![0.0; n * d],
                a: vec![0.0; n * m * d],
            })
        });
        if self.has_boxes() {
            self.all_bounds(t, &mut bulk.lanes, &mut bulk.lo, &mut bulk.hi);
        }
        if m > 0 {
            self.all_rows(t, &mut bulk.lanes, &mut bulk.a);
        }
        let mut b = vec![0.0; m];
        self.b(t, &mut b, w);
        let bulk = w.bulk.as_ref().expect("filled above");
        self.violation_with(x, &bulk.lo, &bulk.hi, &bulk.a, &b)
    }

    /// [`Model::violation`] from every player's boxes `lo`, `hi` (`N d`),
    /// rows `a` (`N m d`) and the right-hand sides `b` (`m`) at the instant.
    pub(crate) fn violation_with(
        &self,
        x: &[f64],
        lo: &[f64],
        hi: &[f64],
        a: &[f64],
        b: &[f64],
    ) -> Option<f64> {
        if !self.has_boxes() && self.shared.is_empty() {
            return None;
        }
        let (n, d, m) = (self.shape.players, self.shape.dim, self.shared.len());
        let mut lhs = vec![0.0; m];
        let mut worst: f64 = 0.0;
        if d == 1 {
            // The distance to a box of one coordinate without the square
            // and its root: the same number (sqrt(v^2) is v wherever v^2
            // neither overflows nor underflows, and right where it does).
            let (x, lo, hi, of) = (&x[..n], &lo[..n], &hi[..n], &self.box_of[..n]);
            if m == 0 {
                return Some(crate::simd::wide(BoxViolation { x, lo, hi, of }));
            }
            let a = &a[..n * m];
            for i in 0..n {
                let out = (lo[i] - x[i]).max(x[i] - hi[i]).max(0.0);
                if of[i] != NONE {
                    worst = worst.max(out);
                }
                for c in 0..m {
                    let row = &a[i * m + c..i * m + c + 1];
                    lhs[c] += row
                        .iter()
                        .zip(&x[i..i + 1])
                        .map(|(p, q)| p * q)
                        .sum::<f64>();
                }
            }
            for c in 0..m {
                worst = worst.max(lhs[c] - b[c]);
            }
            return Some(worst);
        }
        for i in 0..n {
            let xi = &x[i * d..(i + 1) * d];
            if self.box_of[i] != NONE {
                let (lo, hi) = (&lo[i * d..(i + 1) * d], &hi[i * d..(i + 1) * d]);
                let out: f64 = xi
                    .iter()
                    .zip(lo.iter().zip(hi))
                    .map(|(v, (l, h))| (l - v).max(v - h).max(0.0).powi(2))
                    .sum();
                worst = worst.max(out.sqrt());
            }
            for c in 0..m {
                let row = &a[(i * m + c) * d..(i * m + c + 1) * d];
                lhs[c] += row.iter().zip(xi).map(|(p, q)| p * q).sum::<f64>();
            }
        }
        for c in 0..m {
            worst = worst.max(lhs[c] - b[c]);
        }
        Some(worst)
    }

    /// The same model holding only player `i`'s constants (what a player
    /// process keeps): asking it for another player is a bug its
    /// [`AggregativeCost`] cannot make.
    pub fn only(&self, i: PlayerId) -> Model {
        let p = 1 + self.param_names.len();
        let row = (i.index() - self.pvars_from) * p;
        Model {
            pvars: self.pvars[row..row + p].to_vec(),
            pvars_from: i.index(),
            ..self.clone()
        }
    }

    /// Player `i`'s own cost, as it holds it.
    pub fn cost(self: &Arc<Self>, i: PlayerId) -> AggregativeCost {
        AggregativeCost {
            model: self.clone(),
            i: i.index(),
            scratch: self.scratch(),
            lo: vec![0.0; self.shape.dim],
            hi: vec![0.0; self.shape.dim],
        }
    }
}

/// What player `i` of an aggregative game holds: its own template and
/// constants, its box and its rows of the shared constraints.
#[derive(Debug)]
pub struct AggregativeCost {
    model: Arc<Model>,
    i: usize,
    scratch: Scratch,
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl AggregativeCost {
    /// `d`.
    pub fn dim(&self) -> usize {
        self.model.shape.dim
    }

    /// `N`.
    pub fn players(&self) -> usize {
        self.model.shape.players
    }

    /// `m`, the shared constraints.
    pub fn multipliers(&self) -> usize {
        self.model.shared.len()
    }

    /// `F_i(x, s)` into `out`.
    pub fn pseudo_gradient(&mut self, t: f64, x: &[f64], s: &[f64], out: &mut [f64]) {
        self.model
            .pseudo_gradient(self.i, t, x, s, out, &mut self.scratch)
    }

    /// Projects `x` onto the player's box at `t` (nothing without one).
    pub fn project(&mut self, t: f64, x: &mut [f64]) {
        if self.model.box_of[self.i] == NONE {
            return;
        }
        self.model
            .bounds(self.i, t, &mut self.lo, &mut self.hi, &mut self.scratch);
        for ((v, l), h) in x.iter_mut().zip(&self.lo).zip(&self.hi) {
            // max then min: a NaN bound leaves NaN, which the player's
            // finiteness check then catches.
            *v = v.max(*l).min(*h);
        }
    }

    /// The player's rows of the shared constraints at `t` (`m x d`) and
    /// its share `b(t) / N` of each right-hand side (`m`).
    pub fn shared_at(&mut self, t: f64, a: &mut [f64], b_share: &mut [f64]) {
        self.model.rows(self.i, t, a, &mut self.scratch);
        self.model.b(t, b_share, &mut self.scratch);
        let inv = 1.0 / self.model.shape.players as f64;
        b_share.iter_mut().for_each(|b| *b *= inv);
    }
}

/// The variable number of each name in a template (`x`, `s`, `i` and the
/// player params; `t` is [`TIME`]).
pub(crate) fn variable(name: &str, d: usize, params: &[String]) -> Option<usize> {
    if name == "t" {
        return Some(TIME);
    }
    if name == "i" {
        return Some(2 * d);
    }
    if let Some(k) = params.iter().position(|p| p == name) {
        return Some(2 * d + 1 + k);
    }
    let coordinate = |prefix: &str, base: usize| -> Option<usize> {
        if d == 1 {
            return (name == prefix).then_some(base);
        }
        let r: usize = name.strip_prefix(prefix)?.strip_prefix('_')?.parse().ok()?;
        (r < d).then_some(base + r)
    };
    coordinate("x", 0).or_else(|| coordinate("s", d))
}

/// The largest distance of a `d = 1` strategy outside its box
/// ([`Model::violation_with`] without shared constraints), in four
/// partial maxima (the same number in any order: a maximum of numbers
/// that are `+0` or positive), run by [`crate::simd::wide`].
struct BoxViolation<'a> {
    x: &'a [f64],
    lo: &'a [f64],
    hi: &'a [f64],
    of: &'a [u32],
}

impl crate::simd::Kernel for BoxViolation<'_> {
    type Out = f64;
    #[inline(always)]
    fn run(self) -> f64 {
        let BoxViolation { x, lo, hi, of } = self;
        let n = x.len();
        let (lo, hi, of) = (&lo[..n], &hi[..n], &of[..n]);
        let mut worst = [0.0f64; 4];
        let one = |i: usize| {
            let out = (lo[i] - x[i]).max(x[i] - hi[i]).max(0.0);
            if of[i] != NONE {
                out
            } else {
                0.0
            }
        };
        let lanes = n / 4 * 4;
        for b in (0..lanes).step_by(4) {
            for (l, w) in worst.iter_mut().enumerate() {
                *w = w.max(one(b + l));
            }
        }
        for i in lanes..n {
            worst[0] = worst[0].max(one(i));
        }
        worst[0].max(worst[1]).max(worst[2].max(worst[3]))
    }
}
