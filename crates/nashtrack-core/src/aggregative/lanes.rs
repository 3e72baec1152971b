//! Many players' programs at once ([`Program::eval_lanes`]): what the
//! block of players ([`super::block`]) and the referee evaluate per
//! instant, bit for bit what one player's [`super::Model`] methods give.

use std::sync::{Arc, Mutex};

use super::{Model, NONE};
use crate::formula::{Column, LaneScratch, Program, LANES};

/// Every player's constants as columns, and the scratch of one chunk of
/// at most [`LANES`] players.
#[derive(Clone, Debug)]
pub(crate) struct Lanes {
    /// `i` and each player param, a column each, over the players the
    /// model holds (from `Model::pvars_from`).
    pcols: Vec<Vec<f64>>,
    from: usize,
    d: usize,
    /// The chunk's strategies then aggregates: `2 d` columns of `LANES`.
    xs: Vec<f64>,
    w: LaneScratch,
    /// The inputs, their values at `slots_at`, their defaults' stack.
    inputs: std::sync::Arc<crate::inputs::Inputs>,
    slots: Vec<f64>,
    slots_at: Option<u64>,
    stack: Vec<f64>,
}

impl Lanes {
    pub(crate) fn new(model: &Model) -> Lanes {
        let p = 1 + model.param_names.len();
        let held = model.pvars.len() / p;
        let pcols = (0..p)
            .map(|v| (0..held).map(|r| model.pvars[r * p + v]).collect())
            .collect();
        Lanes {
            pcols,
            from: model.pvars_from,
            d: model.shape.dim,
            xs: vec![0.0; 2 * model.shape.dim * LANES],
            w: LaneScratch::default(),
            inputs: model.inputs.clone(),
            slots: vec![0.0; model.inputs.len()],
            slots_at: None,
            stack: Vec::new(),
        }
    }

    /// Loads players `first..first + n`'s strategies and aggregates from
    /// `x` and `s` (`N d` each, player-major).
    pub(crate) fn load(&mut self, first: usize, n: usize, x: &[f64], s: &[f64]) {
        let d = self.d;
        for c in 0..d {
            for l in 0..n {
                self.xs[c * LANES + l] = x[(first + l) * d + c];
                self.xs[(d + c) * LANES + l] = s[(first + l) * d + c];
            }
        }
    }

    /// Loads players `first..first + n`'s strategies from `x` (`N d`) and
    /// the one aggregate `s` (`d`) for all of them.
    pub(crate) fn load_common(&mut self, first: usize, n: usize, x: &[f64], s: &[f64]) {
        let d = self.d;
        for c in 0..d {
            for l in 0..n {
                self.xs[c * LANES + l] = x[(first + l) * d + c];
            }
            self.xs[(d + c) * LANES..(d + c) * LANES + n].fill(s[c]);
        }
    }

    /// `program` at players `first..first + n` whose strategies and
    /// aggregates are `x` and `s` (`N` each, `d = 1`), read where they
    /// are rather than loaded.
    pub(crate) fn eval_at(
        &mut self,
        program: &Program,
        t: f64,
        (first, n): (usize, usize),
        x: &[f64],
        s: &[f64],
    ) -> &[f64] {
        assert_eq!(self.d, 1, "columns in place are of d = 1");
        self.eval_with(program, t, first, n, Own::At(&x[first..], &s[first..]))
    }

    /// `program` at players `first..first + n` with every strategy and
    /// aggregate zero (what bounds and rows read, and an affine `F`'s
    /// value at the origin).
    pub(crate) fn eval_at_zero(
        &mut self,
        program: &Program,
        t: f64,
        (first, n): (usize, usize),
    ) -> &[f64] {
        self.eval_with(program, t, first, n, Own::Zero)
    }

    /// `program` at the loaded chunk of players from `first` (`n` of them).
    pub(crate) fn eval(&mut self, program: &Program, t: f64, first: usize, n: usize) -> &[f64] {
        self.eval_with(program, t, first, n, Own::Loaded)
    }

    /// [`Lanes::eval`], the strategy and aggregate columns from `own`.
    fn eval_with(
        &mut self,
        program: &Program,
        t: f64,
        first: usize,
        n: usize,
        own: Own<'_>,
    ) -> &[f64] {
        let d = self.d;
        let at = first - self.from;
        // Live values are set for an instant before anything is evaluated
        // at it, so they are read once per instant.
        if !self.inputs.is_empty() && self.slots_at != Some(t.to_bits()) {
            self.inputs.values_at(t, &mut self.slots, &mut self.stack);
            self.slots_at = Some(t.to_bits());
        }
        let (xs, pcols) = (&self.xs, &self.pcols);
        let col = |v: usize| match (v < 2 * d, own) {
            (true, Own::At(x, s)) => Column::Points([x, s][v]),
            (true, Own::Loaded) => Column::Points(&xs[v * LANES..(v + 1) * LANES]),
            (true, Own::Zero) => Column::Uniform(0.0),
            (false, _) => Column::Points(&pcols[v - 2 * d][at..at + n]),
        };
        program.eval_lanes(t, col, &self.slots, n, &mut self.w)
    }
}

/// Where [`Lanes::eval_with`] reads the strategies and aggregates.
#[derive(Clone, Copy)]
enum Own<'a> {
    /// In the chunk's columns ([`Lanes::load`]).
    Loaded,
    /// In place (`d = 1`): `x` and `s` from the chunk's first player.
    At(&'a [f64], &'a [f64]),
    /// Zero.
    Zero,
}

/// Chunks of at most [`LANES`] consecutive players of `range` sharing
/// one entry of `of` (a template or box index, [`NONE`] included):
/// `(first, n, entry)`.
pub(crate) fn chunks(
    of: &[u32],
    range: std::ops::Range<usize>,
) -> impl Iterator<Item = (usize, usize, u32)> + '_ {
    let mut i = range.start;
    std::iter::from_fn(move || {
        if i >= range.end {
            return None;
        }
        let e = of[i];
        let first = i;
        while i < range.end && i - first < LANES && of[i] == e {
            i += 1;
        }
        Some((first, i - first, e))
    })
}

/// Every player's box at one instant (`N d` each), as [`Model::boxes_at`]
/// shares them.
#[derive(Debug, Default)]
pub(crate) struct Boxes {
    /// The instant (`t`'s bits), `None` before the first.
    pub at: Option<u64>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    /// The first entry (`i d + r`) whose box is empty or not a box
    /// ([`box_fault`]).
    pub empty: Option<usize>,
}

/// What is wrong with one coordinate `[lo, hi]` of a player's box at an
/// instant, if anything: a bound that is NaN, `low = inf` or `high =
/// -inf` (no point at all), or `low > high`. A point (`low == high`) is
/// a box, as a per-player file's box is (one box per player: no
/// intersection to be thin). The run's check ([`super::file`]) refuses
/// every bound that is not finite, as per-player files do; the referee
/// takes an infinite bound on its own side (a player without a box has
/// `-inf`, `inf`).
pub(crate) fn box_fault(lo: f64, hi: f64) -> Option<&'static str> {
    match lo.partial_cmp(&hi) {
        None => Some("a bound is not a number"),
        Some(_) if lo == f64::INFINITY || hi == f64::NEG_INFINITY => {
            Some("a bound is infinite on the wrong side")
        }
        Some(std::cmp::Ordering::Greater) => Some("low > high"),
        Some(_) => None,
    }
}

/// The box fault of entry `e` (`i d + r`) of `boxes` at `t` in words:
/// `player {i}'s box is empty at t = ..: [[local]] {entry}: low[r] = ..,
/// high[r] = ..`.
pub(crate) fn describe_box_fault(model: &Model, boxes: &Boxes, e: usize, t: f64) -> String {
    use crate::numbers::shown;
    let d = model.shape.dim;
    let (i, r, lo, hi) = (e / d, e % d, boxes.lo[e], boxes.hi[e]);
    let what = match box_fault(lo, hi) {
        Some("low > high") | None => "is empty",
        Some(_) => "has a bound that is not finite",
    };
    format!(
        "player {i}'s box {what} at t = {t}: [[local]] {}: low[{r}] = {}, high[{r}] = {}",
        model.box_of[i],
        shown(lo),
        shown(hi)
    )
}

/// The last instant's [`Boxes`] of a model, so that the players' block
/// and the referee of one process evaluate them once per instant (the
/// bounds are a pure function of `t`: the same bits whoever asks). A
/// clone of the model starts empty.
#[derive(Debug, Default)]
pub(crate) struct BoxMemo(Mutex<Option<Arc<Boxes>>>);

impl Clone for BoxMemo {
    fn clone(&self) -> BoxMemo {
        BoxMemo::default()
    }
}

impl Model {
    /// Every player's box at `t` in `mine` (kept when it is already at
    /// `t`, taken from the model's memo when another holder computed it,
    /// computed otherwise, in `mine`'s buffers when no one else holds
    /// them). Boxes that read inputs are not shared (live values arrive
    /// per process).
    pub(crate) fn boxes_at(&self, t: f64, lanes: &mut Lanes, mine: &mut Arc<Boxes>) {
        let at = Some(t.to_bits());
        if mine.at == at {
            return;
        }
        let shared = !self
            .boxes
            .iter()
            .flat_map(|b| b.low.iter().chain(&b.high))
            .any(Program::reads_slots);
        let mut memo = self.box_memo.0.lock().unwrap_or_else(|e| e.into_inner());
        if shared {
            if let Some(b) = memo.as_ref().filter(|b| b.at == at) {
                *mine = b.clone();
                return;
            }
        }
        let len = self.shape.len();
        if Arc::get_mut(mine).is_none() {
            *mine = Arc::new(Boxes::default());
        }
        let b = Arc::get_mut(mine).expect("just made unique");
        b.lo.resize(len, 0.0);
        b.hi.resize(len, 0.0);
        self.all_bounds(t, lanes, &mut b.lo, &mut b.hi);
        // One pass without branches, then the entry only if there is one.
        // Empty, NaN or an infinity on the wrong side: anything but
        // `l <= h` with `l < inf` and `h > -inf` ([`box_fault`]).
        let bad = |(l, h): (&f64, &f64)| {
            l.partial_cmp(h).is_none_or(|o| o.is_gt())
                | (*l == f64::INFINITY)
                | (*h == f64::NEG_INFINITY)
        };
        let any = b.lo.iter().zip(&b.hi).fold(false, |a, e| a | bad(e));
        b.empty = match any {
            true => b.lo.iter().zip(&b.hi).position(bad),
            false => None,
        };
        b.at = at;
        if shared {
            *memo = Some(mine.clone());
        }
    }

    /// Every player's box at `t` into `lo` and `hi` (`N d` each; unbounded
    /// without one), as [`Model::bounds`] gives each.
    pub(crate) fn all_bounds(&self, t: f64, lanes: &mut Lanes, lo: &mut [f64], hi: &mut [f64]) {
        let d = self.shape.dim;
        for (first, n, b) in chunks(&self.box_of, 0..self.shape.players) {
            if b == NONE {
                lo[first * d..(first + n) * d].fill(f64::NEG_INFINITY);
                hi[first * d..(first + n) * d].fill(f64::INFINITY);
                continue;
            }
            let bt = &self.boxes[b as usize];
            for c in 0..d {
                for (out, p) in [(&mut *lo, &bt.low[c]), (&mut *hi, &bt.high[c])] {
                    let v = lanes.eval_at_zero(p, t, (first, n));
                    match d {
                        1 => out[first..first + n].copy_from_slice(v),
                        _ => (0..n).for_each(|l| out[(first + l) * d + c] = v[l]),
                    }
                }
            }
        }
    }

    /// Every player's rows of the shared constraints at `t` into `a`
    /// (`N m d`, player-major), as [`Model::rows`] gives each.
    pub(crate) fn all_rows(&self, t: f64, lanes: &mut Lanes, a: &mut [f64]) {
        let (d, m) = (self.shape.dim, self.shared.len());
        for (c, sh) in self.shared.iter().enumerate() {
            for (first, n, k) in chunks(&sh.term_of, 0..self.shape.players) {
                for r in 0..d {
                    let at = |l: usize| (first + l) * m * d + c * d + r;
                    if k == NONE {
                        (0..n).for_each(|l| a[at(l)] = 0.0);
                        continue;
                    }
                    let v = lanes.eval_at_zero(&sh.terms[k as usize][r], t, (first, n));
                    (0..n).for_each(|l| a[at(l)] = v[l]);
                }
            }
        }
    }
}
