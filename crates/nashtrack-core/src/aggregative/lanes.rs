//! Many players' programs at once ([`Program::eval_lanes`]): what the
//! block of players ([`super::block`]) and the referee evaluate per
//! instant, bit for bit what one player's [`super::Model`] methods give.

use super::{Model, NONE};
use crate::formula::{LaneScratch, Program, LANES};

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
    /// `x` and `s` (`N d` each, player-major), or zeros (what bounds and
    /// rows read).
    pub(crate) fn load(&mut self, first: usize, n: usize, xs: Option<(&[f64], &[f64])>) {
        let d = self.d;
        match xs {
            None => self.xs.fill(0.0),
            Some((x, s)) => {
                for c in 0..d {
                    for l in 0..n {
                        self.xs[c * LANES + l] = x[(first + l) * d + c];
                        self.xs[(d + c) * LANES + l] = s[(first + l) * d + c];
                    }
                }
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

    /// `program` at the loaded chunk of players from `first` (`n` of them).
    pub(crate) fn eval(&mut self, program: &Program, t: f64, first: usize, n: usize) -> &[f64] {
        let d = self.d;
        let at = first - self.from;
        // Live values are set for an instant before anything is evaluated
        // at it, so they are read once per instant.
        if !self.inputs.is_empty() && self.slots_at != Some(t.to_bits()) {
            self.inputs.values_at(t, &mut self.slots, &mut self.stack);
            self.slots_at = Some(t.to_bits());
        }
        let (xs, pcols) = (&self.xs, &self.pcols);
        let col = |v: usize| match v < 2 * d {
            true => &xs[v * LANES..(v + 1) * LANES],
            false => &pcols[v - 2 * d][at..at + n],
        };
        program.eval_lanes(t, col, &self.slots, n, &mut self.w)
    }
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

impl Model {
    /// Every player's box at `t` into `lo` and `hi` (`N d` each; unbounded
    /// without one), as [`Model::bounds`] gives each.
    pub(crate) fn all_bounds(&self, t: f64, lanes: &mut Lanes, lo: &mut [f64], hi: &mut [f64]) {
        let d = self.shape.dim;
        lanes.load(0, 0, None);
        for (first, n, b) in chunks(&self.box_of, 0..self.shape.players) {
            if b == NONE {
                lo[first * d..(first + n) * d].fill(f64::NEG_INFINITY);
                hi[first * d..(first + n) * d].fill(f64::INFINITY);
                continue;
            }
            let bt = &self.boxes[b as usize];
            for c in 0..d {
                let v = lanes.eval(&bt.low[c], t, first, n);
                for l in 0..n {
                    lo[(first + l) * d + c] = v[l];
                }
                let v = lanes.eval(&bt.high[c], t, first, n);
                for l in 0..n {
                    hi[(first + l) * d + c] = v[l];
                }
            }
        }
    }

    /// Every player's rows of the shared constraints at `t` into `a`
    /// (`N m d`, player-major), as [`Model::rows`] gives each.
    pub(crate) fn all_rows(&self, t: f64, lanes: &mut Lanes, a: &mut [f64]) {
        let (d, m) = (self.shape.dim, self.shared.len());
        lanes.load(0, 0, None);
        for (c, sh) in self.shared.iter().enumerate() {
            for (first, n, k) in chunks(&sh.term_of, 0..self.shape.players) {
                for r in 0..d {
                    let at = |l: usize| (first + l) * m * d + c * d + r;
                    if k == NONE {
                        (0..n).for_each(|l| a[at(l)] = 0.0);
                        continue;
                    }
                    let v = lanes.eval(&sh.terms[k as usize][r], t, first, n);
                    (0..n).for_each(|l| a[at(l)] = v[l]);
                }
            }
        }
    }
}
