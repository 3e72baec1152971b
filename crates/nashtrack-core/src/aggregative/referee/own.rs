//! Each player's own problem at a given `(s, lambda)`: projected Newton
//! on its box (one coordinate, or `d`), and the implicit derivatives of its
//! solution that the outer Newton step assembles.

// Index loops mirror the equations (rows, columns, constraints).
#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector};

use crate::solve::SolverError;

/// Per-player work space of the inner solves.
#[derive(Debug)]
pub(super) struct Inner {
    pub(super) f: Vec<f64>,
    pub(super) fx: Vec<f64>,
    pub(super) fs: Vec<f64>,
    pub(super) g: Vec<f64>,
    pub(super) free: Vec<bool>,
    pub(super) a: Vec<f64>,
}

/// What one scalar Newton iteration found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Scalar {
    /// `x` solves the player's problem; whether it is free (off its bounds).
    Solved(bool),
    /// `x` moved.
    Moved,
    /// The pseudo-gradient is not finite.
    NotFinite,
    /// The own derivative is zero or not finite.
    Flat,
}

/// [`newton`] for `d = 1` from `g = F + a . lambda` and `slope = dF/dx`
/// at `x`.
#[inline(always)]
pub(super) fn scalar_newton(x: &mut f64, g: f64, slope: f64, lo: f64, hi: f64) -> Scalar {
    let v = *x;
    let phi = (v - (v - g).max(lo).min(hi)).abs();
    if !phi.is_finite() {
        return Scalar::NotFinite;
    }
    let free = !((v <= lo && g > 0.0) || (v >= hi && g < 0.0));
    if phi <= 1e-13 * v.abs().max(1.0) || !free {
        return Scalar::Solved(free);
    }
    if !(slope != 0.0 && slope.is_finite()) {
        return Scalar::Flat;
    }
    *x = (v - g / slope).max(lo).min(hi);
    Scalar::Moved
}

/// The error of a [`Scalar`] failure of player `i` at `x`.
pub(super) fn scalar_error(
    what: Scalar,
    i: usize,
    t: f64,
    x: f64,
    s: f64,
    slope: f64,
) -> SolverError {
    SolverError::Aggregative(match what {
        Scalar::NotFinite => format!(
            "player {i}'s pseudo-gradient is not finite at t = {t}, x = {x}, s = {s}"
        ),
        _ => format!(
            "player {i}'s own derivative dF/dx is {slope} at t = {t}, x = {x}: the game is not strongly monotone there"
        ),
    })
}

/// One projected Newton iteration (`d > 1`) of player `i`'s own problem `0 in
/// F_i(x, s) + A_i^T lambda + N_box(x)` on its free coordinates, from `x`
/// with `inner` holding `F`, `dF/dx` and `dF/ds` at `x` and the player's
/// rows: `true` when `x` solves it (the free set then in `inner`).
pub(super) fn newton(
    i: usize,
    t: f64,
    x: &mut [f64],
    s: &[f64],
    lambda: &[f64],
    (lo, hi): (&[f64], &[f64]),
    inner: &mut Inner,
) -> Result<bool, SolverError> {
    let d = x.len();
    let m = lambda.len();
    let mut phi: f64 = 0.0;
    let mut scale: f64 = 1.0;
    for r in 0..d {
        let price: f64 = (0..m).map(|k| inner.a[k * d + r] * lambda[k]).sum();
        inner.g[r] = inner.f[r] + price;
        let moved = (x[r] - inner.g[r]).max(lo[r]).min(hi[r]);
        phi = phi.max((x[r] - moved).abs());
        scale = scale.max(x[r].abs());
        inner.free[r] =
            !((x[r] <= lo[r] && inner.g[r] > 0.0) || (x[r] >= hi[r] && inner.g[r] < 0.0));
    }
    if !phi.is_finite() {
        return Err(SolverError::Aggregative(format!(
            "player {i}'s pseudo-gradient is not finite at t = {t}, x = {x:?}, s = {s:?}"
        )));
    }
    if phi <= 1e-13 * scale {
        return Ok(true);
    }
    // Newton on the free coordinates.
    let free: Vec<usize> = (0..d).filter(|&r| inner.free[r]).collect();
    if free.is_empty() {
        return Ok(true);
    }
    let k = free.len();
    let jac = DMatrix::from_fn(k, k, |a, b| inner.fx[free[a] * d + free[b]]);
    let rhs = DVector::from_fn(k, |a, _| inner.g[free[a]]);
    let Some(step) = jac.lu().solve(&rhs) else {
        return Err(SolverError::Aggregative(format!(
            "player {i}'s own derivative dF/dx is singular at t = {t}, x = {x:?}: the game is not strongly monotone there"
        )));
    };
    for (a, &r) in free.iter().enumerate() {
        x[r] = (x[r] - step[a]).max(lo[r]).min(hi[r]);
    }
    Ok(false)
}

/// `dx_i/ds` (`d x d`) and `dx_i/dlambda` (`d x m`) at the solution in
/// `inner`: `-(dF/dx)_FF^{-1}` times the free rows of `dF/ds` and `A^T`;
/// zero on the active coordinates.
pub(super) fn implicit(inner: &Inner, d: usize, m: usize, dxs: &mut [f64], dxl: &mut [f64]) {
    dxs.fill(0.0);
    dxl.fill(0.0);
    let free: Vec<usize> = (0..d).filter(|&r| inner.free[r]).collect();
    if free.is_empty() {
        return;
    }
    let k = free.len();
    if k == 1 && d == 1 {
        let inv = 1.0 / inner.fx[0];
        dxs[0] = -inner.fs[0] * inv;
        for c in 0..m {
            dxl[c] = -inner.a[c] * inv;
        }
        return;
    }
    let jac = DMatrix::from_fn(k, k, |a, b| inner.fx[free[a] * d + free[b]]);
    let Some(lu) = Some(jac.lu()) else { return };
    for c in 0..d {
        let rhs = DVector::from_fn(k, |a, _| inner.fs[free[a] * d + c]);
        if let Some(v) = lu.solve(&rhs) {
            for (a, &r) in free.iter().enumerate() {
                dxs[r * d + c] = -v[a];
            }
        }
    }
    for c in 0..m {
        let rhs = DVector::from_fn(k, |a, _| inner.a[c * d + free[a]]);
        if let Some(v) = lu.solve(&rhs) {
            for (a, &r) in free.iter().enumerate() {
                dxl[r * m + c] = -v[a];
            }
        }
    }
}
