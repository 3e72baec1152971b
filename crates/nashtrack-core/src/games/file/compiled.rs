//! A game file's compiled derivatives ([`Compiled`]: each player's
//! gradient, its time rate and its Jacobian rows as programs) and a
//! player's cost that runs them ([`FileCost`]).

use std::sync::Arc;

use crate::formula::{self, Expr, Program, TIME};
use crate::game::PlayerCost;
use crate::ids::{PlayerId, Shape};
use crate::inputs::Inputs;

/// Player `i`'s compiled derivatives.
#[derive(Clone, Debug)]
pub(super) struct Compiled {
    /// The sub-expressions of time alone the other programs read, once
    /// per instant. The first [`Compiled::inputs`] slots are the game's
    /// inputs, whose values come from [`Inputs::values_at`].
    pub(super) slots: Vec<Program>,
    /// How many inputs lead the slots.
    pub(super) inputs: usize,
    /// `J_i` itself (for validation).
    pub(super) value: Program,
    /// `grad_i J_i`: `d` programs.
    pub(super) grad: Vec<Program>,
    /// `d/dt grad_i J_i`: `d` programs.
    pub(super) rate: Vec<Program>,
    /// `d grad_i J_i / dx`: `d` rows of `N d` programs.
    pub(super) jac: Vec<Program>,
    pub(super) depth: usize,
    /// The `[[cost]]` entry it comes from: its index among the file's
    /// `[[cost]]` tables and its `J`, for the message of a divergence.
    pub(super) entry: (usize, String),
}

/// A player's own cost from a file: its compiled derivatives only, and
/// its time slots for the last instant asked.
#[derive(Clone, Debug)]
pub(super) struct FileCost {
    c: Arc<Compiled>,
    inputs: Arc<Inputs>,
    at: std::cell::Cell<f64>,
    /// The slots' values at `at`, and the programs' stack.
    scratch: std::cell::RefCell<(Vec<f64>, Vec<f64>)>,
}

impl Compiled {
    /// The slots' values at `t` into `out`: the inputs', then the
    /// hoisted sub-expressions'.
    pub(super) fn slots_at(&self, t: f64, inputs: &Inputs, out: &mut [f64], stack: &mut Vec<f64>) {
        let (ins, hoisted) = out.split_at_mut(self.inputs);
        if !ins.is_empty() {
            inputs.values_at(t, ins, stack);
        }
        for (o, p) in hoisted.iter_mut().zip(&self.slots[self.inputs..]) {
            *o = p.eval(t, &[], stack);
        }
    }
}

impl FileCost {
    pub(super) fn new(c: Arc<Compiled>, inputs: Arc<Inputs>) -> FileCost {
        let (n, depth) = (c.slots.len(), c.depth.max(1));
        FileCost {
            c,
            inputs,
            at: std::cell::Cell::new(f64::NAN),
            scratch: std::cell::RefCell::new((vec![0.0; n], vec![0.0; depth])),
        }
    }

    /// Runs `programs` at `(t, x)` into `out`, refreshing the slots when
    /// `t` changed (the correction steps of a tick share one instant).
    fn run(&self, programs: &[Program], t: f64, x: &[f64], out: &mut [f64]) {
        let mut scratch = self.scratch.borrow_mut();
        let (slots, stack) = &mut *scratch;
        if self.at.get().to_bits() != t.to_bits() {
            self.c.slots_at(t, &self.inputs, slots, stack);
            self.at.set(t);
        }
        for (o, p) in out.iter_mut().zip(programs) {
            *o = p.eval_with(t, x, slots, stack);
        }
    }
}

impl PlayerCost for FileCost {
    fn partial_gradient(&self, t: f64, x: &[f64], out: &mut [f64]) {
        self.run(&self.c.grad, t, x, out)
    }

    fn gradient_rate(&self, t: f64, x: &[f64], out: &mut [f64]) {
        self.run(&self.c.rate, t, x, out)
    }

    fn jacobian_row(&self, t: f64, x: &[f64], out: &mut [f64]) {
        self.run(&self.c.jac, t, x, out)
    }

    fn not_finite_at(&self, t: f64, x: &[f64]) -> Option<String> {
        let mut g = vec![0.0; self.c.grad.len()];
        self.run(&self.c.grad, t, x, &mut g);
        if g.iter().all(|v| v.is_finite()) {
            return None;
        }
        let mut v = [0.0];
        self.run(std::slice::from_ref(&self.c.value), t, x, &mut v);
        let what = match v[0].is_finite() {
            false => format!("evaluates to {}", v[0]),
            true => format!("has the gradient {}", super::point(&g)),
        };
        // The profile, without any entries a rule keeps past it.
        let n = self.c.jac.len() / self.c.grad.len().max(1);
        let (entry, j) = &self.c.entry;
        Some(format!(
            "[[cost]] {entry} (J = {:?}) {what} at x = {}",
            shortened(j),
            super::point(&x[..n.min(x.len())])
        ))
    }
}

/// A formula in a message: whole up to 80 characters, cut with `...`
/// past that.
fn shortened(j: &str) -> String {
    match j.char_indices().nth(80) {
        Some((at, _)) => format!("{}...", &j[..at]),
        None => j.to_string(),
    }
}

/// Player `i`'s derivatives, and whether its Jacobian rows are constant.
pub(super) fn compile(
    e: &Expr,
    i: PlayerId,
    shape: Shape,
    inputs: usize,
    entry: (usize, String),
) -> Result<(Compiled, bool), formula::TooLarge> {
    let (n, d) = (shape.len(), shape.dim);
    let block = shape.block(i);
    // One graph for all of this player's derivatives, with one budget:
    // their memory is bounded, whatever the formula, and a sub-expression
    // the rules use many times is one node.
    let mut g = formula::Dag::new(formula::MAX_DERIVATIVE_NODES);
    let cost = g.insert(e)?;
    let grads: Vec<formula::Id> = block
        .clone()
        .map(|v| g.diff(cost, v).and_then(|d| g.folded(d)))
        .collect::<Result<_, _>>()?;
    let mut constant = true;
    let mut jac = Vec::with_capacity(d * n);
    for &gi in &grads {
        for col in 0..n {
            let dj = g.diff(gi, col).and_then(|d| g.folded(d))?;
            constant &= g.constant(dj).is_some();
            jac.push(dj);
        }
    }
    let rates: Vec<formula::Id> = grads
        .iter()
        .map(|&gi| g.diff(gi, TIME).and_then(|d| g.folded(d)))
        .collect::<Result<_, _>>()?;
    // The inputs are the first slots (their programs are never run: the
    // values come from the inputs); hoisted sub-expressions follow.
    let mut slots: Vec<formula::Id> = (0..inputs)
        .map(|k| g.var(formula::SLOT + k))
        .collect::<Result<_, _>>()?;
    let mut hoisted = |g: &mut formula::Dag, ids: &[formula::Id]| -> Result<Vec<Program>, _> {
        ids.iter()
            .map(|&id| g.hoist_time(id, &mut slots).and_then(|h| g.compile(h)))
            .collect()
    };
    let jac: Vec<Program> = hoisted(&mut g, &jac)?;
    let rate: Vec<Program> = hoisted(&mut g, &rates)?;
    let grad: Vec<Program> = hoisted(&mut g, &grads)?;
    let value = hoisted(&mut g, &[cost])?.remove(0);
    let slots: Vec<Program> = slots
        .iter()
        .map(|&s| g.compile(s))
        .collect::<Result<_, _>>()?;
    let depth = grad
        .iter()
        .chain(&rate)
        .chain(&jac)
        .chain(&slots)
        .chain(std::iter::once(&value))
        .map(|p| p.depth())
        .max()
        .unwrap_or(1);
    Ok((
        Compiled {
            slots,
            inputs,
            value,
            grad,
            rate,
            jac,
            depth,
            entry,
        },
        constant,
    ))
}
