//! Every player of an aggregative game in one state machine: the
//! simulator's lossless lockstep run of N trackers
//! ([`crate::player::rules::aggregative`]) in arrays, one instruction
//! over many players at a time (`Program::eval_lanes`).
//!
//! Each player's numbers are those of its own [`crate::Player`] running
//! the tracker bit for bit: the same operations on the same operands, in
//! the same order (the neighbours in id order, the rows' dots as the
//! rule's, the predictor's formula over the whole block at once, which
//! is entrywise). What it leaves out is what a lossless lockstep run
//! never uses: inboxes, resends, deadlines, rejoins. The simulator falls
//! back to the per-player machines for everything else (faults, hostile
//! inputs, predictors with rounds or of the user's).

// Index loops mirror the per-player rule's (players, coordinates, rows).
#![allow(clippy::needless_range_loop)]

use std::sync::Arc;

use super::lanes::{chunks, Boxes, Lanes};
use super::{Model, Scratch, NONE};
use crate::ids::PlayerId;
use crate::player::all_finite;
use crate::player::rules::aggregative::{dot, dual_steps};
use crate::predictor::{History, Predictor, PredictorKind, PredictorSetup};
use crate::settings::RunSpec;

/// A player's state stopped being finite: the tick and the step (as
/// [`crate::Transmit::Diverged`] says it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Diverged {
    /// The first player (in id order) whose state did.
    pub player: PlayerId,
    /// The tick.
    pub k: u64,
    /// The exchange of the tick.
    pub s: u32,
}

/// N aggregative trackers in lockstep.
#[derive(Debug)]
pub struct Block {
    model: Arc<Model>,
    lanes: Lanes,
    /// Scratch of the one-player programs (the budgets' `b`).
    w: Scratch,
    n: usize,
    d: usize,
    m: usize,
    alpha: f64,
    eps: f64,
    sigma: f64,
    zeta: f64,
    tau: u32,
    /// The neighbours of each player in id order, with their weights
    /// (`offsets[i]..offsets[i + 1]`); `uniform` the one weight of every
    /// edge when they are all the same (a ring's, a complete graph's), so
    /// that the scalar step does not read them.
    offsets: Vec<u32>,
    nbr: Vec<u32>,
    weight: Vec<f64>,
    uniform: Option<f64>,
    /// Whether every player has a box (the scalar step then does not read
    /// `box_of`).
    all_boxed: bool,
    /// Strategies and aggregate estimates (`N d` each), multipliers and
    /// load trackers (`N m` each).
    x: Vec<f64>,
    s: Vec<f64>,
    lambda: Vec<f64>,
    g: Vec<f64>,
    /// The corrected strategies of the last ticks (the estimates' part
    /// of a prediction is the strategy's change, so theirs is not kept).
    hx: History,
    predictor: Box<dyn Predictor>,
    /// The instant's boxes (`N d` each, shared with the process's
    /// referee) and rows (`N m d`), `b / N` (`m`).
    boxes: Arc<Boxes>,
    a: Vec<f64>,
    old_a: Vec<f64>,
    b_share: Vec<f64>,
    rows_at: Option<u64>,
    /// Scratch: the next state, the iterates sent at this step.
    nx: Vec<f64>,
    ns: Vec<f64>,
    wire_l: Vec<f64>,
    wire_g: Vec<f64>,
    grad: Vec<f64>,
    mixed: Vec<f64>,
    /// The first player (in id order) whose state stopped being finite at
    /// the last step.
    bad: Option<usize>,
    k: u64,
}

/// What one player's scalar (`d = 1`) step reads: slices of one length,
/// so that the bounds checks go.
struct Scalars<'a> {
    x: &'a [f64],
    s: &'a [f64],
    box_of: &'a [u32],
    all_boxed: bool,
    lo: &'a [f64],
    hi: &'a [f64],
    offsets: &'a [u32],
    nbr: &'a [u32],
    weight: &'a [f64],
    uniform: Option<f64>,
    alpha: f64,
    eps: f64,
}

/// A block's [`Scalars`], borrowing its fields one by one (so that the
/// rest of the block stays free to borrow mutably).
macro_rules! scalars {
    ($b:expr) => {{
        let n = $b.n;
        let (lo, hi) = match $b.model.has_boxes() {
            true => (&$b.boxes.lo[..n], &$b.boxes.hi[..n]),
            false => (&[][..], &[][..]),
        };
        Scalars {
            x: &$b.x[..n],
            s: &$b.s[..n],
            box_of: &$b.model.box_of[..n],
            all_boxed: $b.all_boxed,
            lo,
            hi,
            offsets: &$b.offsets[..n + 1],
            nbr: &$b.nbr,
            weight: &$b.weight,
            uniform: $b.uniform,
            alpha: $b.alpha,
            eps: $b.eps,
        }
    }};
}

impl Scalars<'_> {
    /// Player `i`'s strategy after its projected step along `g`, and its
    /// estimate of the aggregate after the consensus step (before the
    /// strategy's change is added).
    #[inline(always)]
    fn step(&self, i: usize, g: f64) -> (f64, f64) {
        let o = self.x[i];
        let mut v = o - self.eps * g;
        if self.all_boxed || self.box_of[i] != NONE {
            v = v.max(self.lo[i]).min(self.hi[i]);
        }
        let own = self.s[i];
        let mut acc = 0.0;
        let edges = self.offsets[i] as usize..self.offsets[i + 1] as usize;
        match self.uniform {
            Some(w) => {
                for &j in &self.nbr[edges] {
                    acc += w * (self.s[j as usize] - own);
                }
            }
            None => {
                for e in edges {
                    acc += self.weight[e] * (self.s[self.nbr[e] as usize] - own);
                }
            }
        }
        (v, own + self.alpha * acc)
    }
}

impl Block {
    /// The block of `spec`'s players, or `None` when its players do not
    /// run the aggregative tracker or their predictor is not one the
    /// block runs (rounds of exchanges, or the user's own).
    pub fn new(spec: &RunSpec) -> Option<Block> {
        let model = spec.game().aggregative()?;
        let settings = spec.settings();
        if spec.custom_predictor().is_some()
            || !matches!(
                settings.predictor,
                PredictorKind::None | PredictorKind::Dpca | PredictorKind::Damped { .. }
            )
            || spec.rule().name != crate::player::rules::aggregative::ENTRY.name
        {
            return None;
        }
        let (n, d, m) = (model.shape.players, model.shape.dim, model.shared.len());
        let predictor = settings.predictor.build(&PredictorSetup {
            shape: model.shape,
            id: PlayerId(0),
            graph: spec.graph(),
            q: settings.q,
            h: settings.h,
            eps: settings.eps,
        });
        let mut offsets = Vec::with_capacity(n + 1);
        let (mut nbr, mut weight) = (Vec::new(), Vec::new());
        offsets.push(0);
        for i in spec.ids() {
            for &(j, w) in spec.graph().neighbours(i) {
                nbr.push(j.0);
                weight.push(w);
            }
            offsets.push(u32::try_from(nbr.len()).expect("fewer than 2^32 edges"));
        }
        let uniform = weight
            .first()
            .copied()
            .filter(|w: &f64| weight.iter().all(|v| v.to_bits() == w.to_bits()));
        let all_boxed = model.box_of.iter().all(|&b| b != NONE);
        let mut x = Vec::with_capacity(n * d);
        for i in spec.ids() {
            x.extend(model.initial_strategy(i, settings.seed));
        }
        let (sigma, zeta) = dual_steps(spec, m);
        let mut hx = History::new(n * d, predictor.memory());
        hx.push(&x);
        let mut block = Block {
            lanes: Lanes::new(&model),
            w: model.scratch(),
            n,
            d,
            m,
            alpha: settings.alpha,
            eps: settings.eps,
            sigma,
            zeta,
            tau: settings.tau,
            offsets,
            nbr,
            weight,
            uniform,
            all_boxed,
            s: x.clone(),
            lambda: vec![0.0; n * m],
            g: vec![0.0; n * m],
            hx,
            predictor,
            boxes: Arc::default(),
            a: vec![0.0; n * m * d],
            old_a: vec![0.0; n * m * d],
            b_share: vec![0.0; m],
            rows_at: None,
            nx: vec![0.0; n * d],
            ns: vec![0.0; n * d],
            wire_l: vec![0.0; n * m],
            wire_g: vec![0.0; n * m],
            grad: vec![0.0; n * d],
            mixed: vec![0.0; d],
            bad: None,
            k: 0,
            x,
            model,
        };
        if m > 0 {
            // As each tracker starts: the rows at t = 0 and g = A_i x_i.
            block.rows(0.0);
            for i in 0..n {
                for c in 0..m {
                    let row = &block.a[(i * m + c) * d..(i * m + c + 1) * d];
                    block.g[i * m + c] = dot(row, &block.x[i * d..(i + 1) * d]);
                }
            }
        }
        Some(block)
    }

    /// Every player's report of the last tick, `[x_i, s_i]` in id order,
    /// into `out` (`2 N d`).
    pub fn reports(&self, out: &mut [f64]) {
        let d = self.d;
        match d {
            1 => {
                let out = &mut out[..2 * self.n];
                for (o, (x, s)) in out.chunks_exact_mut(2).zip(self.x.iter().zip(&self.s)) {
                    o[0] = *x;
                    o[1] = *s;
                }
            }
            _ => {
                let rows = out.chunks_exact_mut(2 * d);
                for (o, (x, s)) in rows.zip(self.x.chunks_exact(d).zip(self.s.chunks_exact(d))) {
                    o[..d].copy_from_slice(x);
                    o[d..].copy_from_slice(s);
                }
            }
        }
    }

    /// Tick `k` at instant `t` (ticks in order from 0): tick 0 reports the
    /// initial state, every later one predicts and runs `tau` correction
    /// steps.
    pub fn tick(&mut self, k: u64, t: f64) -> Result<(), Diverged> {
        assert_eq!(k, self.k, "the block runs its ticks in order");
        self.k = k + 1;
        if k == 0 {
            return Ok(());
        }
        self.predict(k)?;
        for step in 0..self.tau {
            self.step(t);
            if let Some(i) = self.bad {
                return Err(Diverged {
                    player: PlayerId(i as u32),
                    k,
                    s: step,
                });
            }
        }
        self.hx.push(&self.x);
        Ok(())
    }

    /// Eq. `yuce` on every player's `[x_i, s_i]`, then the tracker's shift
    /// ([`crate::player::rules::CorrectionRule::predicted`]).
    fn predict(&mut self, k: u64) -> Result<(), Diverged> {
        let (n, d, m) = (self.n, self.d, self.m);
        self.predictor.predict(&self.hx, &mut self.x);
        // The newest corrected state is the current one: `s` is still it.
        let bx = self.hx.get(0).expect("pushed");
        // The shift and the finiteness in one pass (`v - v` is `+0` for a
        // finite `v` and NaN otherwise, as in `all_finite`).
        let (x, s, bx) = (&self.x[..n * d], &mut self.s[..n * d], &bx[..n * d]);
        let mut bits = 0u64;
        for e in 0..n * d {
            let v = s[e] + (x[e] - bx[e]);
            s[e] = v;
            #[allow(clippy::eq_op)]
            let nan = (x[e] - x[e]).to_bits() | (v - v).to_bits();
            bits |= nan;
        }
        // Without shared constraints only the finiteness is left to check:
        // then the player only if one is not.
        if m == 0 && bits == 0 {
            return Ok(());
        }
        let bx = self.hx.get(0).expect("pushed");
        for i in 0..n {
            let (xi, bi) = (&self.x[i * d..(i + 1) * d], &bx[i * d..(i + 1) * d]);
            for c in 0..m {
                let row = &self.a[(i * m + c) * d..(i * m + c + 1) * d];
                self.g[i * m + c] += dot(row, xi) - dot(row, bi);
            }
            if !(all_finite(xi) && all_finite(&self.s[i * d..(i + 1) * d])) {
                return Err(Diverged {
                    player: PlayerId(i as u32),
                    k,
                    s: 0,
                });
            }
        }
        Ok(())
    }

    /// The rows at `t` (once per instant); the load trackers move by `(A(t)
    /// - A(before)) x` when they change, as each rule's do.
    fn rows(&mut self, t: f64) {
        if self.rows_at == Some(t.to_bits()) {
            return;
        }
        let (n, d, m) = (self.n, self.d, self.m);
        let moved = self.rows_at.is_some();
        std::mem::swap(&mut self.a, &mut self.old_a);
        self.model.all_rows(t, &mut self.lanes, &mut self.a);
        self.model.b(t, &mut self.b_share, &mut self.w);
        let inv = 1.0 / n as f64;
        self.b_share.iter_mut().for_each(|b| *b *= inv);
        if moved {
            for i in 0..n {
                let xi = &self.x[i * d..(i + 1) * d];
                for c in 0..m {
                    let r = (i * m + c) * d..(i * m + c + 1) * d;
                    self.g[i * m + c] += dot(&self.a[r.clone()], xi) - dot(&self.old_a[r], xi);
                }
            }
        }
        self.rows_at = Some(t.to_bits());
    }

    /// One correction step of every player at `t`, from the iterates each
    /// sent before it (a Jacobi step, as in lockstep).
    fn step(&mut self, t: f64) {
        let (n, d, m) = (self.n, self.d, self.m);
        if m > 0 {
            // What the neighbours read: the iterates sent before the step,
            // which is before each moves its load tracker to the instant.
            self.wire_l.copy_from_slice(&self.lambda);
            self.wire_g.copy_from_slice(&self.g);
            self.rows(t);
        }
        if self.model.has_boxes() {
            self.model.boxes_at(t, &mut self.lanes, &mut self.boxes);
        }
        if d == 1 && m == 0 {
            self.scalar_step(t);
            std::mem::swap(&mut self.x, &mut self.nx);
            std::mem::swap(&mut self.s, &mut self.ns);
            return;
        }
        // The pseudo-gradients, a chunk of one template at a time.
        for (first, cn, e) in chunks(&self.model.cost_of, 0..n) {
            let tp = &self.model.templates[e as usize];
            if d > 1 {
                self.lanes.load(first, cn, &self.x, &self.s);
            }
            for r in 0..d {
                let v = match d {
                    1 => self
                        .lanes
                        .eval_at(&tp.f[r], t, (first, cn), &self.x, &self.s),
                    _ => self.lanes.eval(&tp.f[r], t, first, cn),
                };
                for l in 0..cn {
                    self.grad[(first + l) * d + r] = v[l];
                }
            }
        }
        match d {
            1 => self.scalar_budget_step(),
            _ => self.general_step(),
        }
        std::mem::swap(&mut self.x, &mut self.nx);
        std::mem::swap(&mut self.s, &mut self.ns);
    }

    /// [`Block::general_step`] for `d = 1` without shared constraints,
    /// each chunk's step right after its pseudo-gradients (while the
    /// chunk is in the cache): the same operations without the slices.
    fn scalar_step(&mut self, t: f64) {
        let n = self.n;
        let one = scalars!(self);
        let (nx, ns) = (&mut self.nx[..n], &mut self.ns[..n]);
        let mut bad = None;
        let model = &self.model;
        for (first, cn, e) in chunks(&model.cost_of, 0..n) {
            let tp = &model.templates[e as usize];
            let grad = self.lanes.eval_at(&tp.f[0], t, (first, cn), one.x, one.s);
            for (l, g) in grad.iter().enumerate() {
                let i = first + l;
                let (v, mixed) = one.step(i, *g);
                let out = mixed + (v - one.x[i]);
                nx[i] = v;
                ns[i] = out;
                if !(mixed.is_finite() && v.is_finite() && out.is_finite()) && bad.is_none() {
                    bad = Some(i);
                }
            }
        }
        self.bad = bad;
    }

    /// [`Block::general_step`] for `d = 1` with shared constraints: the
    /// same operations on slices of one length (the rows' dots over one
    /// coordinate still by [`dot`], for their zeros' signs).
    fn scalar_budget_step(&mut self) {
        let (n, m, alpha) = (self.n, self.m, self.alpha);
        let one = scalars!(self);
        let (x, grad) = (one.x, &self.grad[..n]);
        let (nx, ns) = (&mut self.nx[..n], &mut self.ns[..n]);
        let mut bad = None;
        let (a, lambda, g) = (
            &self.a[..n * m],
            &mut self.lambda[..n * m],
            &mut self.g[..n * m],
        );
        let (wire_l, wire_g) = (&self.wire_l[..n * m], &self.wire_g[..n * m]);
        let (offsets, b_share) = (one.offsets, &self.b_share[..m]);
        for i in 0..n {
            let mut gr = grad[i];
            for c in 0..m {
                gr += a[i * m + c] * lambda[i * m + c];
            }
            let o = x[i];
            let (v, mixed) = one.step(i, gr);
            let out = mixed + (v - o);
            let mut finite = mixed.is_finite() && v.is_finite() && out.is_finite();
            nx[i] = v;
            ns[i] = out;
            for c in 0..m {
                let (mut ml, mut mg) = (0.0, 0.0);
                let at = i * m + c;
                for e in offsets[i] as usize..offsets[i + 1] as usize {
                    let (j, w) = (self.nbr[e] as usize, self.weight[e]);
                    ml += w * (wire_l[j * m + c] - lambda[at]);
                    mg += w * (wire_g[j * m + c] - g[at]);
                }
                let row = &a[at..at + 1];
                let gn = g[at] + alpha * mg + dot(row, &[v]) - dot(row, &[o]);
                let l = (lambda[at] + self.zeta * ml + self.sigma * (gn - b_share[c])).max(0.0);
                g[at] = gn;
                lambda[at] = l;
                finite &= gn.is_finite() && l.is_finite();
            }
            if !finite && bad.is_none() {
                bad = Some(i);
            }
        }
        self.bad = bad;
    }

    /// The correction of every player from its pseudo-gradient in `grad`.
    fn general_step(&mut self) {
        let (n, d, m) = (self.n, self.d, self.m);
        self.bad = None;
        for i in 0..n {
            let (lo, hi) = (i * d, (i + 1) * d);
            let grad = &mut self.grad[lo..hi];
            for c in 0..m {
                for r in 0..d {
                    grad[r] += self.a[(i * m + c) * d + r] * self.lambda[i * m + c];
                }
            }
            let (own, next) = (&self.x[lo..hi], &mut self.nx[lo..hi]);
            for ((v, o), g) in next.iter_mut().zip(own).zip(grad.iter()) {
                *v = o - self.eps * g;
            }
            if self.model.box_of[i] != NONE {
                let (bl, bh) = (&self.boxes.lo[lo..hi], &self.boxes.hi[lo..hi]);
                for ((v, l), h) in next.iter_mut().zip(bl).zip(bh) {
                    *v = v.max(*l).min(*h);
                }
            }
            // The consensus step on the estimates (Neighbours::mix).
            let own_s = &self.s[lo..hi];
            let acc = &mut self.mixed;
            acc.fill(0.0);
            for e in self.offsets[i] as usize..self.offsets[i + 1] as usize {
                let j = self.nbr[e] as usize;
                let (w, y) = (self.weight[e], &self.s[j * d..(j + 1) * d]);
                for c in 0..d {
                    acc[c] += w * (y[c] - own_s[c]);
                }
            }
            let out = &mut self.ns[lo..hi];
            for c in 0..d {
                out[c] = own_s[c] + self.alpha * acc[c];
            }
            let mut finite = all_finite(out);
            for ((v, new), old) in out.iter_mut().zip(next.iter()).zip(own) {
                *v += new - old;
            }
            finite &= all_finite(next) && all_finite(out);
            for c in 0..m {
                let (mut ml, mut mg) = (0.0, 0.0);
                let at = i * m + c;
                for e in self.offsets[i] as usize..self.offsets[i + 1] as usize {
                    let (j, w) = (self.nbr[e] as usize, self.weight[e]);
                    ml += w * (self.wire_l[j * m + c] - self.lambda[at]);
                    mg += w * (self.wire_g[j * m + c] - self.g[at]);
                }
                let row = &self.a[at * d..(at + 1) * d];
                let g = self.g[at] + self.alpha * mg + dot(row, next) - dot(row, own);
                let l = (self.lambda[at] + self.zeta * ml + self.sigma * (g - self.b_share[c]))
                    .max(0.0);
                self.g[at] = g;
                // The new multiplier goes in after every player has read
                // the old ones: `wire_l` holds them.
                self.lambda[at] = l;
                finite &= g.is_finite() && l.is_finite();
            }
            if !finite && self.bad.is_none() {
                self.bad = Some(i);
            }
        }
    }
}
