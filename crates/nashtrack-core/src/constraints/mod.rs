//! Constrained games: each player's own (local) sets and the shared
//! (coupling) constraints, with what the algorithm does with them
//! (docs/constraints.md).
//!
//! ```text
//!   K_i^t  = the intersection of player i's [[local]] sets at t   (boxes, balls, halfspaces)
//!   C^t    = { x : sum_i a_i(t) . x_i <= b(t) }, one per [[shared]] table
//!   K^t    = (K_1^t x ... x K_N^t) intersected with every C^t
//! ```
//!
//! The referee tracks the **variational equilibrium** of VI(F^t, K^t)
//! (one multiplier per shared constraint for all players;
//! [`crate::kkt`]). A player holds only its own sets and its own rows of
//! the shared constraints ([`Constraints::own`], [`OwnConstraints`]):
//! the correction step projects its own block onto its own set at the
//! tick's instant, and a multiplier and an auxiliary variable per shared
//! constraint, exchanged with its neighbours in the same messages as its
//! estimate, price the shared constraints ([`dual`]).
//!
//! Every bound is a formula of `t` and the game's parameters ([`TimeFn`]),
//! evaluated once per instant ([`OwnConstraints::at`]).

pub mod dual;
pub mod file;
pub mod project;

use crate::formula::Program;
use crate::ids::{PlayerId, Shape};

pub use dual::Dual;
pub use project::{SetAt, SetsAt};

/// How many set-instants [`Constraints::check_ticks`] checks at most
/// (sets times ticks): every tick of a run of a few sets and up to
/// hundreds of thousands of ticks.
pub const CHECKED_SET_TICKS: u64 = 1_000_000;

/// A formula of `t` and the parameters, compiled; constants are folded.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeFn {
    program: Program,
    constant: Option<f64>,
    /// The value is divided by `2^scale` (exactly; `Constraints::scaled`).
    scale: i32,
}

impl TimeFn {
    /// A compiled formula (`constant` when it does not read `t`).
    pub fn new(program: Program, constant: Option<f64>) -> TimeFn {
        TimeFn {
            program,
            constant,
            scale: 0,
        }
    }

    /// The same formula divided by `2^e`, exactly (where the result
    /// neither underflows nor overflows).
    pub fn divided_by_pow2(mut self, e: i32) -> TimeFn {
        self.scale += e;
        self.constant = self.constant.map(|c| crate::numbers::times_pow2(c, -e));
        self
    }

    /// A constant.
    pub fn constant(v: f64) -> TimeFn {
        TimeFn {
            program: crate::formula::Expr::Const(v).compile(),
            constant: Some(v),
            scale: 0,
        }
    }

    /// The value at `t`, using `stack` as scratch (grown when needed).
    pub fn eval(&self, t: f64, stack: &mut Vec<f64>) -> f64 {
        if let Some(c) = self.constant {
            return c;
        }
        if stack.len() < self.program.depth() {
            stack.resize(self.program.depth(), 0.0);
        }
        let v = self.program.eval(t, &[], stack);
        match self.scale {
            0 => v,
            e => crate::numbers::times_pow2(v, -e),
        }
    }
}

/// One local set of one player, in formulas of `t`.
#[derive(Clone, Debug, PartialEq)]
pub enum LocalSet {
    /// `low <= x_i <= high`, coordinate by coordinate; a missing bound is
    /// no bound.
    Box {
        /// Lower bounds (`d` entries, `None` for `-inf`).
        low: Vec<Option<TimeFn>>,
        /// Upper bounds (`d` entries, `None` for `+inf`).
        high: Vec<Option<TimeFn>>,
    },
    /// `|x_i - centre| <= radius`.
    Ball {
        /// The centre (`d` entries).
        centre: Vec<TimeFn>,
        /// The radius (positive).
        radius: TimeFn,
    },
    /// `a . x_i <= b`.
    Halfspace {
        /// The normal (`d` entries, not zero).
        a: Vec<TimeFn>,
        /// The offset.
        b: TimeFn,
    },
}

impl LocalSet {
    /// The set at instant `t`, as numbers.
    pub fn at(&self, t: f64, stack: &mut Vec<f64>) -> SetAt {
        let mut ev = |f: &TimeFn| f.eval(t, stack);
        match self {
            LocalSet::Box { low, high } => SetAt::Box {
                lo: low
                    .iter()
                    .map(|f| f.as_ref().map_or(f64::NEG_INFINITY, &mut ev))
                    .collect(),
                hi: high
                    .iter()
                    .map(|f| f.as_ref().map_or(f64::INFINITY, &mut ev))
                    .collect(),
            },
            LocalSet::Ball { centre, radius } => SetAt::Ball {
                c: centre.iter().map(&mut ev).collect(),
                r: ev(radius),
            },
            // A unit normal: the projection, the distance and the
            // referee's `a . x - b` are then of the strategies' scale,
            // whatever the normal's (a normal of 3e-13 made the referee's
            // `a . x - b` vanish below its tolerance). A halfspace refused
            // when the game was read (zero or non-finite) stays as
            // written.
            LocalSet::Halfspace { a, b } => {
                let (a, b): (Vec<f64>, f64) = (a.iter().map(&mut ev).collect(), ev(b));
                match project::unit_halfspace(&a, b) {
                    Some((a, b)) => SetAt::Half { a, b },
                    None => SetAt::Half { a, b },
                }
            }
        }
    }
}

/// One shared constraint `sum_i a_i(t) . x_i <= b(t)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Shared {
    /// The right-hand side.
    pub b: TimeFn,
    /// The players with a term, in id order, and their `a_i` (`d` each).
    pub terms: Vec<(PlayerId, Vec<TimeFn>)>,
}

/// Every constraint of a game: what the referee holds.
#[derive(Clone, Debug, PartialEq)]
pub struct Constraints {
    shape: Shape,
    /// Per player, its local sets (possibly none).
    local: Vec<Vec<LocalSet>>,
    /// Per player, each set's `[[local]]` entry number in the file.
    entries: Vec<Vec<usize>>,
    shared: Vec<Shared>,
}

impl Constraints {
    /// Constraints of a game of `shape` (checked by the caller: one entry
    /// of `local` per player, terms of players of the game with `d`
    /// entries each); `entries` numbers each set as its `[[local]]` entry
    /// in the file, for messages.
    pub fn new(
        shape: Shape,
        local: Vec<Vec<LocalSet>>,
        entries: Vec<Vec<usize>>,
        shared: Vec<Shared>,
    ) -> Constraints {
        debug_assert_eq!(local.len(), shape.players);
        debug_assert!(entries.iter().zip(&local).all(|(e, l)| e.len() == l.len()));
        Constraints {
            shape,
            local,
            entries,
            shared,
        }
    }

    /// The `[[local]]` entry number of player `i`'s set `k`.
    pub fn entry(&self, i: PlayerId, k: usize) -> usize {
        self.entries[i.index()].get(k).copied().unwrap_or(k)
    }

    /// Checks the sets at the instants `k h` of a run of `ticks` ticks
    /// ([`file::check_at`]), each computed as the run computes it: every
    /// tick while there are at most [`CHECKED_SET_TICKS`] set-instants to
    /// check (sets times ticks, at least 1,000 ticks), else that many
    /// ticks spread evenly over the run (first and last included). The
    /// error carries the tick.
    pub fn check_ticks(&self, ticks: u64, h: f64) -> Result<(), (u64, String)> {
        let sets = self.local.iter().map(Vec::len).sum::<usize>() + self.shared.len();
        let most = (CHECKED_SET_TICKS / sets.max(1) as u64).max(1000);
        let count = (ticks + 1).min(most);
        let mut stack = Vec::new();
        for j in 0..count {
            let k = match count {
                1 => 0,
                _ => (j as u128 * ticks as u128 / (count - 1) as u128) as u64,
            };
            file::check_at(self, k as f64 * h, &mut stack).map_err(|e| (k, e))?;
        }
        Ok(())
    }

    /// The game's shape.
    pub fn shape(&self) -> Shape {
        self.shape
    }

    /// Player `i`'s local sets.
    pub fn local(&self, i: PlayerId) -> &[LocalSet] {
        &self.local[i.index()]
    }

    /// The shared constraints.
    pub fn shared(&self) -> &[Shared] {
        &self.shared
    }

    /// How many shared constraints (multipliers) there are.
    pub fn multipliers(&self) -> usize {
        self.shared.len()
    }

    /// Whether there is anything to constrain.
    pub fn is_empty(&self) -> bool {
        self.shared.is_empty() && self.local.iter().all(|l| l.is_empty())
    }

    /// What player `i` knows: its own sets, its own `a_i` of every shared
    /// constraint (zeros where it has no term) and its share `b / N`.
    pub fn own(&self, i: PlayerId) -> OwnConstraints {
        let d = self.shape.dim;
        let rows = self
            .shared
            .iter()
            .map(|s| {
                s.terms
                    .iter()
                    .find(|(p, _)| *p == i)
                    .map(|(_, a)| a.clone())
                    .unwrap_or_else(|| vec![TimeFn::constant(0.0); d])
            })
            .collect();
        OwnConstraints {
            dim: d,
            players: self.shape.players,
            sets: self.local[i.index()].clone(),
            rows,
            b: self.shared.iter().map(|s| s.b.clone()).collect(),
        }
    }

    /// Every constraint restricted to what player `i` knows (its own sets
    /// and terms), as the game a player process keeps.
    pub fn only(&self, i: PlayerId) -> Constraints {
        let mut c = self.clone();
        for (j, (l, e)) in c.local.iter_mut().zip(&mut c.entries).enumerate() {
            if j != i.index() {
                l.clear();
                e.clear();
            }
        }
        for s in &mut c.shared {
            s.terms.retain(|(p, _)| *p == i);
        }
        c
    }

    /// The largest violation by the profile `x` (`N d` entries) at `t`:
    /// of each player's block against its own set (the distance to the
    /// intersection of its sets, [`SetsAt::distance`]) and of each shared
    /// constraint (`max(0, sum_i a_i . x_i - b)`).
    pub fn violation(&self, t: f64, x: &[f64], stack: &mut Vec<f64>) -> f64 {
        let d = self.shape.dim;
        let mut worst: f64 = 0.0;
        for (i, sets) in self.local.iter().enumerate() {
            if sets.is_empty() {
                continue;
            }
            let own = &x[i * d..(i + 1) * d];
            let at = SetsAt::new(d, sets.iter().map(|s| s.at(t, stack)).collect());
            worst = worst.max(at.distance(own));
        }
        for s in &self.shared {
            worst = worst.max(s.excess(t, x, d, stack));
        }
        worst
    }
}

impl Shared {
    /// The same constraint divided by `2^e`, the power of two nearest
    /// the root mean square of its nonzero coefficients at `t = 0` (the
    /// idea of the aggregative referee's, `crate::aggregative::budget`;
    /// the zeros left out, so that the market example's rows of ones and
    /// zeros stay as written). `sum_i a_i .
    /// x_i <= b` is the same set at every positive scale, but the players'
    /// dual steps and the `violation` column are not: written with every
    /// `a_i = 1e-13`, the multipliers barely moved and the players ignored
    /// the budget, while `violation` read 1e-13 (issue 38). A power of two
    /// divides exactly, so a constraint of order one (every example's) is
    /// left bit for bit as written; a degenerate one (a zero or non-finite
    /// normal, a `b` the division would overflow) is left as it is, for
    /// the checks to name.
    pub fn in_own_scale(self, stack: &mut Vec<f64>) -> Shared {
        let values: Vec<f64> = self
            .terms
            .iter()
            .flat_map(|(_, a)| a.iter())
            .map(|f| f.eval(0.0, stack))
            .filter(|v| *v != 0.0)
            .collect();
        let big = values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if !(big > 0.0 && big.is_finite()) {
            return self;
        }
        let mean = values.iter().map(|v| (v / big) * (v / big)).sum::<f64>() / values.len() as f64;
        let e = (big.log2() + 0.5 * mean.log2()).round() as i32;
        let b = self.b.eval(0.0, stack);
        if e == 0 || !crate::numbers::times_pow2(b, -e).is_finite() {
            return self;
        }
        Shared {
            b: self.b.divided_by_pow2(e),
            terms: self
                .terms
                .into_iter()
                .map(|(p, a)| (p, a.into_iter().map(|f| f.divided_by_pow2(e)).collect()))
                .collect(),
        }
    }

    /// `sum_i a_i(t) . x_i - b(t)` at the profile `x`.
    pub fn lhs_minus_b(&self, t: f64, x: &[f64], d: usize, stack: &mut Vec<f64>) -> f64 {
        let mut v = 0.0;
        for (p, a) in &self.terms {
            let own = &x[p.index() * d..(p.index() + 1) * d];
            for (f, xi) in a.iter().zip(own) {
                v += f.eval(t, stack) * xi;
            }
        }
        v - self.b.eval(t, stack)
    }

    /// `max(0, sum_i a_i . x_i - b)`.
    pub fn excess(&self, t: f64, x: &[f64], d: usize, stack: &mut Vec<f64>) -> f64 {
        self.lhs_minus_b(t, x, d, stack).max(0.0)
    }
}

/// What one player knows of the constraints.
#[derive(Clone, Debug, PartialEq)]
pub struct OwnConstraints {
    dim: usize,
    players: usize,
    sets: Vec<LocalSet>,
    /// Per shared constraint, this player's `a_i` (`d` formulas).
    rows: Vec<Vec<TimeFn>>,
    /// Per shared constraint, `b` (the player's share is `b / N`).
    b: Vec<TimeFn>,
}

/// One player's constraints at one instant, as numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct OwnAt {
    /// Its own set `K_i^t`.
    pub sets: SetsAt,
    /// `A_i(t)`: one row of `d` per shared constraint, row-major.
    pub a: Vec<f64>,
    /// `b(t) / N` per shared constraint: this player's share.
    pub b_share: Vec<f64>,
}

impl OwnConstraints {
    /// How many shared constraints (multipliers) there are.
    pub fn multipliers(&self) -> usize {
        self.rows.len()
    }

    /// Everything at instant `t`.
    pub fn at(&self, t: f64, stack: &mut Vec<f64>) -> OwnAt {
        let sets = SetsAt::new(self.dim, self.sets.iter().map(|s| s.at(t, stack)).collect());
        let mut a = Vec::with_capacity(self.rows.len() * self.dim);
        for row in &self.rows {
            a.extend(row.iter().map(|f| f.eval(t, stack)));
        }
        let n = self.players as f64;
        let b_share = self.b.iter().map(|f| f.eval(t, stack) / n).collect();
        OwnAt { sets, a, b_share }
    }
}
