//! The referee's closed form of `d = 1` games whose `F` is affine in
//! `(x, s)`: a sweep is one pass over four numbers a player.

// Index loops mirror the equations (players, constraints).
#![allow(clippy::needless_range_loop)]

use super::{Referee, Sweep};
use crate::aggregative::lanes::chunks;
use crate::solve::SolverError;

/// An instant's strategies in closed form, when `d = 1` and `F` is affine
/// in `(x, s)`: player `i`'s own problem `0 in F_i(x, s) + a_i . lambda +
/// N_[lo_i, hi_i](x)` with `F_i = f_i + fx_i x + fs_i s` (`fx_i > 0`) is
/// solved by `x_i = clip(c_i - v_i s - r_i a_i . lambda, lo_i, hi_i)`,
/// `r_i = 1 / fx_i`, `v_i = fs_i r_i`, `c_i = -f_i r_i`: a sweep is one
/// pass over four numbers a player, no Newton iteration, no program run.
#[derive(Debug, Default)]
pub(super) struct Flat {
    /// Whether the instant's solve uses it.
    pub(super) active: bool,
    c: Vec<f64>,
    v: Vec<f64>,
    r: Vec<f64>,
    /// Whether `r` and `v` hold (computed once when `dF/dx` and `dF/ds`
    /// read neither `t` nor an input: the same at every instant).
    kept: bool,
}

/// [`Referee::flat_sweep`], run by [`crate::simd::wide`].
struct FlatSweep<'r>(&'r Referee);

impl crate::simd::Kernel for FlatSweep<'_> {
    type Out = Sweep;
    #[inline(always)]
    fn run(self) -> Sweep {
        self.0.flat_sweep()
    }
}

impl Referee {
    /// The instant's [`Flat`] form at `t`: `false` (the general path then
    /// solves the instant, and names what is wrong) when some `fx_i` is
    /// not positive and finite or some `f_i`, `fs_i` not finite.
    pub(super) fn flat_at(&mut self, t: f64) -> bool {
        let n = self.model.shape.players;
        let model = self.model.clone();
        let fixed = model
            .templates
            .iter()
            .all(|tp| !tp.fx[0].reads_time_or_slots() && !tp.fs[0].reads_time_or_slots());
        let flat = &mut self.flat;
        let keep = flat.kept && fixed;
        flat.c.resize(n, 0.0);
        flat.v.resize(n, 0.0);
        flat.r.resize(n, 0.0);
        let mut good = true;
        for (first, cn, e) in chunks(&model.cost_of, 0..n) {
            let tp = &model.templates[e as usize];
            let at = first..first + cn;
            // The slopes (unless kept), then `F` at `x = s = 0`, a chunk at
            // a time.
            if !keep {
                let fx = self.lanes.eval_at_zero(&tp.fx[0], t, (first, cn));
                flat.r[at.clone()].copy_from_slice(fx);
                let fs = self.lanes.eval_at_zero(&tp.fs[0], t, (first, cn));
                flat.v[at.clone()].copy_from_slice(fs);
                for i in at.clone() {
                    let (fx, fs) = (flat.r[i], flat.v[i]);
                    good &= fx > 0.0 && fx.is_finite() && fs.is_finite();
                    flat.r[i] = 1.0 / fx;
                    flat.v[i] = fs / fx;
                }
            }
            let f = self.lanes.eval_at_zero(&tp.f[0], t, (first, cn));
            let (c, r) = (&mut flat.c[at.clone()], &flat.r[at]);
            for l in 0..cn {
                good &= f[l].is_finite();
                c[l] = -f[l] * r[l];
            }
        }
        if !keep {
            flat.kept = good && fixed;
        }
        good
    }

    /// [`Referee::sweep`] in the instant's [`Flat`] form, or the general
    /// sweep.
    pub(super) fn outer_sweep(&mut self, t: f64) -> Result<Sweep, SolverError> {
        if !self.flat.active {
            return self.sweep(t, true);
        }
        Ok(crate::simd::wide(FlatSweep(self)))
    }

    /// [`Referee::outer_sweep`] in [`Flat`] form, inlined into its AVX2
    /// copy.
    #[inline(always)]
    fn flat_sweep(&self) -> Sweep {
        let (n, m) = (self.model.shape.players, self.model.shared.len());
        let mut out = Sweep {
            mean: vec![0.0; 1],
            load: vec![0.0; m],
            ds: vec![0.0; 1],
            dl: vec![0.0; m],
            cs: vec![0.0; m],
            cl: vec![0.0; m * m],
        };
        let (f, s) = (&self.flat, self.s[0]);
        let (lo, hi) = (&self.boxes.lo[..n], &self.boxes.hi[..n]);
        let (c, v, r) = (&f.c[..n], &f.v[..n], &f.r[..n]);
        if m == 0 {
            // Four partial sums without branches, so that the loop
            // vectorises.
            let (mut sum, mut slope) = ([0.0; 4], [0.0; 4]);
            let lanes = n / 4 * 4;
            for b in (0..lanes).step_by(4) {
                for l in 0..4 {
                    let i = b + l;
                    let raw = c[i] - v[i] * s;
                    sum[l] += raw.max(lo[i]).min(hi[i]);
                    let free = raw > lo[i] && raw < hi[i];
                    slope[l] -= if free { v[i] } else { 0.0 };
                }
            }
            for i in lanes..n {
                let raw = c[i] - v[i] * s;
                sum[0] += raw.max(lo[i]).min(hi[i]);
                slope[0] -= if raw > lo[i] && raw < hi[i] {
                    v[i]
                } else {
                    0.0
                };
            }
            out.mean[0] = (sum[0] + sum[1]) + (sum[2] + sum[3]);
            out.ds[0] = (slope[0] + slope[1]) + (slope[2] + slope[3]);
        } else if m == 1 {
            // One budget: the same sums without the loops over rows, in
            // four partial sums so that the loop vectorises.
            let (a, l) = (&self.rows[..n], self.lambda[0]);
            let mut acc = [[0.0; 4]; 6];
            let one = |i: usize, p: usize, acc: &mut [[f64; 4]; 6]| {
                let raw = c[i] - v[i] * s - r[i] * (a[i] * l);
                let x = raw.max(lo[i]).min(hi[i]);
                let free = if raw > lo[i] && raw < hi[i] { 1.0 } else { 0.0 };
                acc[0][p] += x;
                acc[1][p] += a[i] * x;
                acc[2][p] -= free * v[i];
                acc[3][p] -= free * (a[i] * r[i]);
                acc[4][p] -= free * (a[i] * v[i]);
                acc[5][p] -= free * (a[i] * a[i] * r[i]);
            };
            let lanes = n / 4 * 4;
            for b in (0..lanes).step_by(4) {
                for p in 0..4 {
                    one(b + p, p, &mut acc);
                }
            }
            for i in lanes..n {
                one(i, 0, &mut acc);
            }
            let total = |e: &[f64; 4]| (e[0] + e[1]) + (e[2] + e[3]);
            out.mean[0] = total(&acc[0]);
            out.load[0] = total(&acc[1]);
            out.ds[0] = total(&acc[2]);
            out.dl[0] = total(&acc[3]);
            out.cs[0] = total(&acc[4]);
            out.cl[0] = total(&acc[5]);
        } else {
            let lambda = &self.lambda;
            for i in 0..n {
                let a = &self.rows[i * m..(i + 1) * m];
                let price: f64 = (0..m).map(|k| a[k] * lambda[k]).sum();
                let raw = c[i] - v[i] * s - r[i] * price;
                let x = raw.max(lo[i]).min(hi[i]);
                if raw > lo[i] && raw < hi[i] {
                    out.ds[0] -= v[i];
                    for k in 0..m {
                        out.dl[k] -= a[k] * r[i];
                        out.cs[k] -= a[k] * v[i];
                        for q in 0..m {
                            out.cl[k * m + q] -= a[k] * a[q] * r[i];
                        }
                    }
                }
                out.mean[0] += x;
                for k in 0..m {
                    out.load[k] += a[k] * x;
                }
            }
        }
        let inv = 1.0 / n as f64;
        out.mean[0] *= inv;
        out.ds[0] *= inv;
        out.dl.iter_mut().for_each(|v| *v *= inv);
        out
    }

    /// The strategies at the solved `(s, lambda)` in [`Flat`] form.
    pub(super) fn flat_strategies(&self, out: &mut [f64]) {
        let (n, m) = (self.model.shape.players, self.model.shared.len());
        let (f, s) = (&self.flat, self.s[0]);
        let (lo, hi, x) = (&self.boxes.lo[..n], &self.boxes.hi[..n], &mut out[..n]);
        if m == 0 {
            let (c, v) = (&f.c[..n], &f.v[..n]);
            for i in 0..n {
                x[i] = (c[i] - v[i] * s).max(lo[i]).min(hi[i]);
            }
            return;
        }
        for i in 0..n {
            let a = &self.rows[i * m..(i + 1) * m];
            let price: f64 = (0..m).map(|k| a[k] * self.lambda[k]).sum();
            let raw = f.c[i] - f.v[i] * s - f.r[i] * price;
            x[i] = raw.max(lo[i]).min(hi[i]);
        }
    }
}
