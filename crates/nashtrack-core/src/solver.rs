//! The referee's reference Nash equilibrium `x*(t)`, from `F^t(x) = 0`.
//!
//! Affine games (`F^t(x) = Q x + F^t(0)`, `Q` constant) are solved exactly:
//! `Q` is LU-factored once and each instant costs one triangular solve.
//! Other games use Newton's method on `F^t(x) = 0` with a finite-difference
//! Jacobian and a backtracking line search on `|F|`, warm-started from the
//! previous instant's solution. The Jacobian's LU factors are kept across
//! iterations and instants while chord steps with them (one triangular
//! solve each) halve `|F|`, and refreshed when they stop doing so; below
//! the tolerance, chord steps go on while they halve `|F|`, down to
//! `1e-4` of it. It reports its iterations (Jacobians factored) and
//! residual and fails with a clear error when it does not converge. Constrained games
//! (`Game::constraints`) are solved for their variational equilibrium by
//! [`crate::kkt`].

use std::sync::Arc;

use nalgebra::{DMatrix, DVector, LU};

use crate::game::Game;

pub use crate::solve::{SolveStatus, SolverError};

#[derive(Debug)]
enum Method {
    Exact {
        lu: Factors,
        rhs: Vec<f64>,
    },
    /// An aggregative game: a root in the aggregate
    /// ([`crate::aggregative::referee`]).
    Aggregative(Box<crate::aggregative::referee::Referee>),
    /// A constrained game: the variational equilibrium (`crate::kkt`).
    Kkt(Box<crate::kkt::KktSolver>),
    Newton {
        warm: Vec<f64>,
        f: Vec<f64>,
        trial: Vec<f64>,
        f_trial: Vec<f64>,
        jac: DMatrix<f64>,
        /// The LU factors of the last Jacobian computed, kept across
        /// iterations and instants while they still contract, packed: a
        /// chord step is one pass over them in our own code (nalgebra's
        /// `LU::solve`, per-column views in a dependency built at
        /// `opt-level = 0`, made `theory --scenario cournot --players 300`,
        /// 6,000 instants of chord steps, take 27 s; issue 38).
        lu: Option<Factors>,
        /// The step `-J^{-1} F`, negated as [`Factors::solve_negated`] gives it.
        step: Vec<f64>,
    },
}

/// Computes `x*(t)` for one game, reusing its buffers across instants.
#[derive(Debug)]
pub struct NashSolver {
    game: Arc<dyn Game>,
    method: Method,
    /// Absolute tolerance on `|F^t(x)|` for the iterative method.
    pub tolerance: f64,
    /// Iteration cap for the iterative method.
    pub max_iterations: usize,
}

/// `Q`'s LU factors, packed column by column, and its row permutation:
/// the two triangular solves of [`LU::solve_mut`] done in the same
/// operations in the same order (the same bits), without its per-column
/// views.
#[derive(Debug)]
struct Factors {
    n: usize,
    /// Row `i` of the permuted right-hand side is row `perm[i]` of the
    /// original.
    perm: Vec<usize>,
    /// Column-major: `L` strictly below the diagonal (its unit diagonal is
    /// implied), `U` on and above it.
    lu: Vec<f64>,
}

impl Factors {
    /// Takes the factors over, holding at most two `n x n` matrices at a
    /// time (the referee's set-up is budgeted in
    /// [`crate::settings::MAX_STATE_BYTES`]).
    fn of(lu: LU<f64, nalgebra::Dyn, nalgebra::Dyn>, n: usize) -> Factors {
        // The permutation's swaps applied to the row numbers themselves.
        let mut rows = DVector::from_fn(n, |i, _| i as f64);
        lu.p().permute_rows(&mut rows);
        // `unpack` copies U out and turns the factors' own storage into L.
        let (_, l, mut packed) = lu.unpack();
        for c in 0..n {
            for r in c + 1..n {
                packed[(r, c)] = l[(r, c)];
            }
        }
        Factors {
            n,
            perm: rows.iter().map(|&r| r as usize).collect(),
            lu: packed.data.into(),
        }
    }

    /// Solves `Q x = -b` into `x`; `false` when `U` has a zero pivot.
    fn solve_negated(&self, b: &[f64], x: &mut [f64]) -> bool {
        let n = self.n;
        let x = &mut x[..n];
        for (xi, &p) in x.iter_mut().zip(&self.perm) {
            *xi = -b[p];
        }
        // L y = P b, column by column: x[r] = -x[i] * L[r, i] + x[r].
        // The inner loops are `axpy`s over two slices of one length, so
        // they compile to plain loops even at `opt-level = 1`, where a
        // range's iterator is a call per element (issue 38).
        for i in 0..n.saturating_sub(1) {
            let coeff = x[i];
            minus_axpy(&mut x[i + 1..], coeff, &self.lu[i * n + i + 1..(i + 1) * n]);
        }
        // U x = y, last row first.
        for i in (0..n).rev() {
            let diag = self.lu[i * n + i];
            if diag == 0.0 {
                return false;
            }
            let coeff = x[i] / diag;
            x[i] = coeff;
            minus_axpy(&mut x[..i], coeff, &self.lu[i * n..i * n + i]);
        }
        true
    }
}

/// `y[r] += -a * x[r]` for every `r`, in order (`y` and `x` of one length).
fn minus_axpy(y: &mut [f64], a: f64, x: &[f64]) {
    let len = y.len().min(x.len());
    let (y, x) = (&mut y[..len], &x[..len]);
    let mut r = 0;
    while r < len {
        y[r] += -a * x[r];
        r += 1;
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|a| a * a).sum::<f64>().sqrt()
}

impl NashSolver {
    /// A solver for `game`: exact when it is affine, Newton's method otherwise.
    pub fn new(game: Arc<dyn Game>) -> Result<Self, SolverError> {
        let n = game.shape().len();
        let method = match game.affine_jacobian() {
            _ if game.aggregative().is_some() => {
                let model = game.aggregative().expect("checked");
                Method::Aggregative(Box::new(crate::aggregative::referee::Referee::new(model)))
            }
            _ if game.constraints().is_some() => {
                let cons = game.constraints().expect("checked");
                Method::Kkt(Box::new(crate::kkt::KktSolver::new(game.clone(), cons)))
            }
            Some(q) => {
                let lu = q.lu();
                if !lu.is_invertible() {
                    return Err(SolverError::Singular);
                }
                Method::Exact {
                    lu: Factors::of(lu, n),
                    rhs: vec![0.0; n],
                }
            }
            None => Method::Newton {
                warm: vec![0.0; n],
                f: vec![0.0; n],
                trial: vec![0.0; n],
                f_trial: vec![0.0; n],
                jac: DMatrix::zeros(n, n),
                lu: None,
                step: vec![0.0; n],
            },
        };
        Ok(NashSolver {
            game,
            method,
            tolerance: 1e-10,
            max_iterations: 100,
        })
    }

    /// An aggregative game's violation of `x` at `t` from the boxes and
    /// rows of the last solve, when it was at `t` ([`crate::aggregative::referee::Referee::violation`]).
    pub fn aggregative_violation(&self, t: f64, x: &[f64]) -> Option<Option<f64>> {
        match &self.method {
            Method::Aggregative(r) => r.violation(t, x),
            _ => None,
        }
    }

    /// Writes `x*(t)` into `out`.
    pub fn solve(&mut self, t: f64, out: &mut [f64]) -> Result<SolveStatus, SolverError> {
        match &mut self.method {
            Method::Aggregative(r) => r.solve(t, out),
            Method::Kkt(k) => {
                k.max_iterations = self.max_iterations.max(200);
                k.solve(t, out)
            }
            Method::Exact { lu, rhs } => {
                self.game.affine_offset(t, rhs);
                if !lu.solve_negated(rhs, out) {
                    return Err(SolverError::Singular);
                }
                Ok(SolveStatus {
                    iterations: 1,
                    residual: 0.0,
                })
            }
            Method::Newton {
                warm,
                f,
                trial,
                f_trial,
                jac,
                lu,
                step,
            } => {
                let game = &self.game;
                let n = warm.len();
                game.pseudo_gradient(t, warm, f);
                let mut residual = norm(f);
                if !residual.is_finite() {
                    // The warm start (the origin at first) is outside the
                    // formulas' domain (`sqrt(x0)^3`, whose gradient is NaN
                    // at 0, with `[init]` in [1, 3]): from a point of the
                    // `[init]` box instead, player 0's first estimate.
                    let start = game.initial_estimate(crate::ids::PlayerId(0), 0);
                    if start.len() == n {
                        warm.copy_from_slice(&start);
                        game.pseudo_gradient(t, warm, f);
                        residual = norm(f);
                        *lu = None;
                    }
                }
                let mut iterations = 0;
                // Below the tolerance, cheap steps with the kept factors
                // go on while they still halve |F|, down to a ten-thousandth
                // of it: the answer is then as close as Newton's last
                // quadratic step put it.
                let polish = self.tolerance * 1e-4;
                loop {
                    if residual <= self.tolerance && (residual <= polish || lu.is_none()) {
                        break;
                    }
                    // A NaN residual too: it is neither above nor below
                    // the tolerance, and the loop spun forever on a game
                    // with `sqrt` of a negative.
                    let above = residual > self.tolerance || residual.is_nan();
                    if above && (iterations == self.max_iterations || !residual.is_finite()) {
                        return Err(not_converged(
                            game.shape().dim,
                            t,
                            f,
                            warm,
                            residual,
                            iterations,
                            self.tolerance,
                        ));
                    }
                    // A chord step with the kept factors (one triangular
                    // solve, O(n^2)): taken when it halves |F|.
                    // `step` is `-dx` to the bit (rounding is symmetric in
                    // sign), so `w + step` is `w - dx`.
                    if let Some(factors) = lu.as_ref() {
                        if factors.solve_negated(f, step) && step.iter().all(|a| a.is_finite()) {
                            for ((tr, w), d) in trial.iter_mut().zip(warm.iter()).zip(step.iter()) {
                                *tr = w + d;
                            }
                            game.pseudo_gradient(t, trial, f_trial);
                            let r = norm(f_trial);
                            if r <= 0.5 * residual {
                                warm.copy_from_slice(trial);
                                f.copy_from_slice(f_trial);
                                residual = r;
                                continue;
                            }
                        }
                        // Below the tolerance: polished as far as they go
                        // (kept for the next instant). Above it, they no
                        // longer contract: a fresh Jacobian.
                        if residual <= self.tolerance {
                            break;
                        }
                        *lu = None;
                    }
                    iterations += 1;
                    // Finite-difference Jacobian, one column per coordinate.
                    for c in 0..n {
                        let step = 1e-7 * (1.0 + warm[c].abs());
                        trial.copy_from_slice(warm);
                        trial[c] += step;
                        game.pseudo_gradient(t, trial, f_trial);
                        for r in 0..n {
                            jac[(r, c)] = (f_trial[r] - f[r]) / step;
                        }
                    }
                    let factors = Factors::of(jac.clone().lu(), n);
                    if !factors.solve_negated(f, step) {
                        return Err(SolverError::Singular);
                    }
                    *lu = Some(factors);
                    // Backtracking on |F|: strong monotonicity makes the full
                    // Newton step a descent direction for |F|^2.
                    let mut lambda = 1.0;
                    loop {
                        for ((tr, w), d) in trial.iter_mut().zip(warm.iter()).zip(step.iter()) {
                            *tr = w + lambda * d;
                        }
                        game.pseudo_gradient(t, trial, f_trial);
                        let r = norm(f_trial);
                        // Never a point where F is not finite (a formula
                        // outside its domain: `sqrt` of a negative): the
                        // step is halved further, and past 1e-12 the point
                        // stays, to fail at the iteration cap by name.
                        if r < residual || (lambda < 1e-6 && r.is_finite()) {
                            warm.copy_from_slice(trial);
                            f.copy_from_slice(f_trial);
                            residual = r;
                            break;
                        }
                        if lambda < 1e-12 {
                            break;
                        }
                        lambda *= 0.5;
                    }
                }
                out.copy_from_slice(warm);
                Ok(SolveStatus {
                    iterations,
                    residual,
                })
            }
        }
    }
}

/// The Newton solver's failure at `t`, naming the coordinate where `F`
/// is largest (a NaN counts as largest).
fn not_converged(
    d: usize,
    t: f64,
    f: &[f64],
    warm: &[f64],
    residual: f64,
    iterations: usize,
    tolerance: f64,
) -> SolverError {
    let worst = f
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        .map(|(c, v)| {
            format!(
                "; the largest residual is player {}'s gradient, coordinate {}: {v:e} at x = {:e}",
                c / d,
                c % d,
                warm[c]
            )
        })
        .unwrap_or_default();
    SolverError::NotConverged {
        t,
        worst,
        residual,
        iterations,
        tolerance,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::games::{build, ScenarioKind};

    proptest::proptest! {
        /// The packed solves give nalgebra's `LU::solve` of `-b` to the
        /// bit, pivoting included.
        #[test]
        fn packed_factors_solve_as_nalgebra_does_to_the_bit(
            n in 1usize..13,
            entries in proptest::collection::vec(-10.0f64..10.0, 13 * 13 + 13),
        ) {
            let q = DMatrix::from_fn(n, n, |r, c| entries[r * n + c]);
            let b: Vec<f64> = entries[169..169 + n].to_vec();
            let lu = q.clone().lu();
            proptest::prop_assume!(lu.is_invertible());
            let expected = lu.solve(&-DVector::from_column_slice(&b));
            let mut x = vec![f64::NAN; n];
            let solved = Factors::of(lu, n).solve_negated(&b, &mut x);
            match expected {
                Some(e) => {
                    proptest::prop_assert!(solved);
                    let bits = |v: &[f64]| v.iter().map(|a| a.to_bits()).collect::<Vec<_>>();
                    proptest::prop_assert_eq!(bits(&x), bits(e.as_slice()));
                }
                None => proptest::prop_assert!(!solved),
            }
        }
    }

    #[test]
    fn every_scenario_solution_zeroes_the_pseudo_gradient() {
        for kind in ScenarioKind::ALL {
            let game = build(kind, 6, 2, 3);
            let n = game.shape().len();
            let mut solver = NashSolver::new(game.clone()).unwrap();
            let mut x = vec![0.0; n];
            let mut f = vec![0.0; n];
            for step in 0..20 {
                let t = step as f64 * 1.7;
                solver.solve(t, &mut x).unwrap();
                game.pseudo_gradient(t, &x, &mut f);
                assert!(norm(&f) < 1e-9, "{kind:?} t={t}: |F| = {}", norm(&f));
            }
        }
    }

    #[test]
    fn a_hopeless_iteration_cap_is_reported_not_hidden() {
        let game = build(ScenarioKind::Cournot, 5, 1, 0);
        let mut solver = NashSolver::new(game).unwrap();
        solver.max_iterations = 0;
        let mut x = vec![0.0; 5];
        let err = solver.solve(0.0, &mut x).unwrap_err();
        assert!(
            matches!(err, SolverError::NotConverged { iterations: 0, .. }),
            "{err}"
        );
    }

    /// Issue 38: Newton's LU factors are kept across iterations and
    /// instants while chord steps (one triangular solve each) halve `|F|`:
    /// 300 consecutive instants of the 100-firm Cournot game, each solved
    /// to the tolerance, need a fraction of one factorization (`O(n^3)`)
    /// per instant (before, at least one each: `theory --scenario cournot
    /// --players 100`, 6,000 instants, ran past 60 s in the debug build).
    /// A formula outside its domain at the solver's start (`sqrt(x0)^3`:
    /// its gradient is NaN at the origin) spun the Newton loop forever (a
    /// NaN residual is neither above nor below the tolerance). It starts
    /// from the `[init]` box instead and solves the game; where no start
    /// helps, it fails by name.
    #[test]
    fn a_start_outside_the_formulas_domain_is_left_not_spun_on() {
        let text = "players = 2\ndim = 1\n[init]\nlow = 1.0\nhigh = 3.0\n[[cost]]\nplayer = 0\nJ = \"0.5*(x0 - 2)^2 + 0.1*sqrt(x0)^3 + 0.1*x0*x1\"\n[[cost]]\nplayer = 1\nJ = \"0.5*(x1 - 1)^2 + 0.1*x0*x1\"\n";
        let game = Arc::new(crate::games::file::FileGame::parse("g.toml", text).unwrap());
        let mut solver = NashSolver::new(game.clone()).unwrap();
        let mut x = vec![0.0; 2];
        solver.solve(0.0, &mut x).unwrap();
        let mut f = vec![0.0; 2];
        game.pseudo_gradient(0.0, &x, &mut f);
        assert!(f.iter().all(|v| v.abs() < 1e-9), "{x:?}: F = {f:?}");
        // Nowhere finite: a named failure, not a hang.
        let text = "players = 2\ndim = 1\n[[cost]]\nplayer = 0\nJ = \"0.5*(x0 - 2)^2 + 0.1*sqrt(x0 - 1e6)^3\"\n[[cost]]\nplayer = 1\nJ = \"0.5*(x1 - 1)^2\"\n";
        if let Ok(game) = crate::games::file::FileGame::parse("g.toml", text) {
            let mut solver = NashSolver::new(Arc::new(game)).unwrap();
            let e = solver.solve(0.0, &mut x).unwrap_err();
            assert!(e.to_string().contains("NaN"), "{e}");
        }
    }

    #[test]
    fn consecutive_instants_reuse_the_factors() {
        let game = build(ScenarioKind::Cournot, 100, 1, 0);
        let mut solver = NashSolver::new(game.clone()).unwrap();
        let (mut x, mut f) = (vec![0.0; 100], vec![0.0; 100]);
        let mut factorizations = 0;
        for k in 0..300 {
            let t = k as f64 * 0.05;
            let status = solver.solve(t, &mut x).unwrap();
            factorizations += status.iterations;
            game.pseudo_gradient(t, &x, &mut f);
            assert!(
                norm(&f) <= solver.tolerance,
                "t = {t}: |F| = {:e}",
                norm(&f)
            );
        }
        assert!(
            factorizations < 300 / 4,
            "{factorizations} factorizations for 300 instants"
        );
    }
}
