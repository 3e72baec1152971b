//! The constants of Lemma 3 and Theorem 1 for a run, and whether the
//! run's settings satisfy their assumptions.
//!
//! Everything is computed from the game (`mu`, `theta`), the graph
//! (`lambda_2`, `lambda_N`) and the settings. `c1` and `c2` (bounds on
//! `|x*'|` and `|x*''|`, Assumption 1) are not known in closed form for
//! every game, so they are *estimated* by central differences of the
//! reference equilibrium sampled over the run's horizon; the report says so.
//!
//! The paper writes its scalar-strategy formulas with `N` both for the
//! number of players and for the strategy vector's length; we use the
//! number of players `N` throughout.

use crate::numbers::exact;
use crate::settings::RunSpec;
use crate::solver::{NashSolver, SolverError};

/// Lemma 3 and Theorem 1, evaluated.
#[derive(Clone, Debug, PartialEq)]
pub struct Theory {
    /// `N`.
    pub players: usize,
    /// `mu` and `theta` are exact or proven bounds (`false`: estimated by
    /// sampling a nonlinear game file, [`crate::Game::constants_exact`]).
    pub constants_exact: bool,
    /// `mu`, the strong-monotonicity modulus.
    pub mu: f64,
    /// `theta`, the Lipschitz constant of Lemma 1.
    pub theta: f64,
    /// `lambda_2` of the graph's Laplacian.
    pub lambda_2: f64,
    /// `lambda_N` of the graph's Laplacian.
    pub lambda_n: f64,
    /// Upper end of Lemma 3's range for `alpha`: `lambda_2 / (2 lambda_N^2)`.
    pub alpha_max: f64,
    /// The run's `alpha`.
    pub alpha: f64,
    /// The three terms whose minimum bounds `eps` in Lemma 3.
    pub eps_terms: [f64; 3],
    /// The run's `eps`.
    pub eps: f64,
    /// The matrix `A_{alpha, eps}` of Lemma 3.
    pub a_matrix: [[f64; 2]; 2],
    /// `nu = 2 lambda_min(A)`.
    pub nu: f64,
    /// `rho = sqrt(1 - nu)` when `nu` is in `(0, 1)`.
    pub rho: Option<f64>,
    /// The run's `tau`.
    pub tau: u32,
    /// The run's `q`.
    pub q: usize,
    /// Theorem 1 needs `q > ceil(2 rho^tau / (1 - rho^tau))`; this is that ceiling.
    pub q_threshold: Option<u64>,
    /// Estimated `c1 = max |x*'(t)|` and `c2 = max |x*''(t)|` over the horizon.
    pub c1: f64,
    /// `c2`, the largest second derivative of `x*(t)` (estimated).
    pub c2: f64,
    /// The run's `h`.
    pub h: f64,
    /// `|x_0 - 1 (x) x*(t_0)|`.
    pub initial_error: f64,
    /// Theorem 1's constants when its assumptions hold.
    pub bound: Option<Bound>,
    /// For a constrained game: which of the paper's results no longer
    /// apply, and why (docs/constraints.md). Theorem 1's bound is then
    /// not given.
    pub constrained: Option<String>,
}

/// `|x_k - x*(t_k)| <= C1 gamma^k + C2 h^2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bound {
    /// The rate `gamma` of the transient.
    pub gamma: f64,
    /// `C1`, the transient's constant.
    pub c1_const: f64,
    /// `C2`, the asymptotic constant.
    pub c2_const: f64,
}

impl Bound {
    /// The bound at tick `k` for sampling period `h`.
    pub fn at(&self, k: u64, h: f64) -> f64 {
        self.c1_const * self.gamma.powf(k as f64) + self.c2_const * h * h
    }
}

impl Theory {
    /// `alpha` inside Lemma 3's range.
    pub fn alpha_ok(&self) -> bool {
        self.alpha > 0.0 && self.alpha < self.alpha_max
    }

    /// Lemma 3's bound on `eps`.
    pub fn eps_max(&self) -> f64 {
        self.eps_terms.iter().copied().fold(f64::INFINITY, f64::min)
    }

    /// `eps` inside Lemma 3's range.
    pub fn eps_ok(&self) -> bool {
        self.eps > 0.0 && self.eps < self.eps_max()
    }

    /// `nu` in (0, 1), so Lemma 3 contracts.
    pub fn nu_ok(&self) -> bool {
        self.nu > 0.0 && self.nu < 1.0
    }

    /// `rho^tau`, the contraction per tick, if `rho` is defined.
    pub fn rho_tau(&self) -> Option<f64> {
        self.rho.map(|r| r.powi(self.tau as i32))
    }

    /// `q` above Theorem 1's threshold.
    pub fn q_ok(&self) -> bool {
        self.q_threshold.is_some_and(|th| self.q as u64 > th)
    }

    /// Plain-language reasons the theory does not cover this run (empty
    /// when Lemma 3 and Theorem 1 both apply).
    pub fn violations(&self) -> Vec<String> {
        let mut v = Vec::new();
        if self.mu <= 0.0 {
            v.push(format!(
                "the game is not strongly monotone (mu = {:.4e})",
                self.mu
            ));
        }
        if !self.alpha_ok() {
            v.push(format!(
                "alpha = {} is outside Lemma 3's range (0, {:.6})",
                exact(self.alpha),
                self.alpha_max
            ));
        }
        if !self.eps_ok() {
            v.push(format!(
                "eps = {} is outside Lemma 3's range (0, {:.6})",
                exact(self.eps),
                self.eps_max()
            ));
        }
        if !self.nu_ok() {
            v.push(format!(
                "nu = 2 lambda_min(A) = {:.4e} is not in (0, 1), so Lemma 3 gives no contraction",
                self.nu
            ));
        }
        match self.q_threshold {
            Some(th) if self.q as u64 <= th => v.push(format!(
                "Theorem 1 needs q > ceil(2 rho^tau / (1 - rho^tau)) = {th}, but q = {}",
                self.q
            )),
            _ => {}
        }
        v
    }

    /// Multi-line report for `nashtrack theory`.
    pub fn render(&self) -> String {
        let yes = |b: bool| if b { "inside" } else { "OUTSIDE" };
        let mut s = String::new();
        let mut line = |l: String| {
            s.push_str(&l);
            s.push('\n');
        };
        line(format!("players N                 {}", self.players));
        let est = if self.constants_exact {
            ""
        } else {
            "  (estimated by sampling)"
        };
        line(format!("mu (strong monotonicity)  {:.6e}{est}", self.mu));
        line(format!("theta (Lipschitz, Lem. 1) {:.6e}{est}", self.theta));
        line(format!(
            "lambda_2, lambda_N        {:.6e}, {:.6e}",
            self.lambda_2, self.lambda_n
        ));
        line(format!(
            "alpha = {}  range (0, {:.6e})  {}",
            exact(self.alpha),
            self.alpha_max,
            yes(self.alpha_ok())
        ));
        line(format!(
            "eps = {}  range (0, {:.6e}) = (0, min{{{:.4e}, {:.4e}, {:.4e}}})  {}",
            exact(self.eps),
            self.eps_max(),
            self.eps_terms[0],
            self.eps_terms[1],
            self.eps_terms[2],
            yes(self.eps_ok())
        ));
        let a = self.a_matrix;
        line(format!(
            "A = [[{:.4e}, {:.4e}], [{:.4e}, {:.4e}]]",
            a[0][0], a[0][1], a[1][0], a[1][1]
        ));
        line(format!("nu = 2 lambda_min(A)      {:.6e}", self.nu));
        match (self.rho, self.rho_tau()) {
            (Some(r), Some(rt)) => line(format!(
                "{:<26}{r:.9}, {rt:.9}",
                format!("rho, rho^tau (tau = {})", self.tau)
            )),
            _ => line("rho                       undefined (nu not in (0, 1))".into()),
        }
        match self.q_threshold {
            Some(th) => line(format!(
                "Theorem 1: q > {th} needed; q = {}  {}",
                self.q,
                if self.q_ok() { "holds" } else { "FAILS" }
            )),
            None => line("Theorem 1: q threshold undefined".into()),
        }
        line(format!("c1 ~ max|x*'| (est.)      {:.6e}", self.c1));
        line(format!("c2 ~ max|x*''| (est.)     {:.6e}", self.c2));
        line(format!(
            "|x_0 - x*(t_0)|           {:.6e}",
            self.initial_error
        ));
        match self.bound {
            Some(b) => {
                line(format!(
                    "gamma, C1, C2             {:.9}, {:.6e}, {:.6e}",
                    b.gamma, b.c1_const, b.c2_const
                ));
                line(format!(
                    "asymptotic bound C2 h^2   {:.6e}",
                    b.c2_const * self.h * self.h
                ));
            }
            None if self.constrained.is_some() => line(format!(
                "asymptotic bound C2 h^2   not available: {} (below)",
                match self
                    .constrained
                    .as_deref()
                    .is_some_and(|n| n.starts_with("aggregative"))
                {
                    true => "an aggregative game",
                    false => "a constrained game",
                }
            )),
            None => line(
                "asymptotic bound C2 h^2   not available: the assumptions below do not hold".into(),
            ),
        }
        let v = self.violations();
        if let Some(note) = &self.constrained {
            for l in note.lines() {
                line(l.to_string());
            }
            if !v.is_empty() {
                line("and of the unconstrained assumptions, these do NOT hold:".into());
                for r in v {
                    line(format!("  - {r}"));
                }
            }
        } else if v.is_empty() {
            line("assumptions: all hold; Theorem 1 applies".into());
        } else {
            line("assumptions that do NOT hold:".into());
            for r in v {
                line(format!("  - {r}"));
            }
        }
        s
    }
}

/// Smallest `gamma` in `(rho^tau, 1)` with `g(gamma) <= 1`, where
/// `g(gamma) = rho^tau (q+1)/(q gamma) + rho^tau / (q gamma^(q+1))` (eq. C12).
fn solve_gamma(rt: f64, q: usize) -> Option<f64> {
    let qf = q as f64;
    let g = |gamma: f64| rt * (qf + 1.0) / (qf * gamma) + rt / (qf * gamma.powf(qf + 1.0));
    if g(1.0) >= 1.0 {
        return None;
    }
    let (mut lo, mut hi) = (rt, 1.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if g(mid) <= 1.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(hi)
}

/// What the paper proves that a constrained game loses.
fn constrained_note(shared: usize) -> String {
    let mut lines = vec![
        "constrained game: the paper's analysis is for unconstrained games, so",
        "  - Lemma 2 (x*(t) Lipschitz and twice differentiable in t) fails where a",
        "    constraint becomes active or inactive: x*(t) has kinks there, and the",
        "    c2 above (a finite difference of x*(t)) is large near them;",
        "  - Lemma 3's contraction is proved for the unprojected step; the projection",
        "    onto each player's own set is nonexpansive, but the proof's split into",
        "    consensus and disagreement does not carry over: not proven here;",
        "  - Theorem 1's O(h^2) bound is not proven (no published result gives one",
        "    with constraints); it is not printed: docs/constraints.md reports the",
        "    h-law measured instead.",
    ];
    if shared > 0 {
        lines.extend([
            "  - the shared constraints' multipliers follow a one-exchange variant of",
            "    Yi & Pavel's primal-dual splitting, whose fixed points are the",
            "    variational equilibrium's KKT points; its convergence with DPCA's",
            "    estimates is measured, not proven (sigma, zeta: docs/constraints.md).",
        ]);
    }
    lines.join("\n")
}

/// Which results apply to an aggregative game's tracker.
fn aggregative_note(shared: usize) -> String {
    let mut lines = vec![
        "aggregative game: the players run the aggregative tracker (docs/aggregative.md),",
        "  not the paper's full-estimate step, so the constants above are the paper's",
        "  for the full-estimate algorithm on this game and",
        "  - Lemma 3 and Theorem 1 do not cover the tracker: its error is measured,",
        "    not bounded here (docs/aggregative.md reports the tail error against N);",
        "  - for a static game, Koshal, Nedic & Shanbhag (Oper. Res. 2016) prove",
        "    the tracker's convergence with diminishing steps, and Carnevale et",
        "    al. (IEEE TAC 2024) linear convergence of a projected pseudo-gradient",
        "    with a tracker of the aggregate for small enough constant steps;",
        "    neither covers time-varying costs or the prediction step;",
        "  - the boxes make x*(t) kinked where they bind (c2 is large near there).",
    ];
    if shared > 0 {
        lines.extend([
            "  - the shared constraints' multipliers take the one-exchange primal-dual",
            "    step of docs/constraints.md; with the tracker it is measured, not proven.",
        ]);
    }
    lines.join("\n")
}

/// How many instants `c1` and `c2` are estimated over: 2,000, fewer for
/// a large game, at least 200. An aggregative game's referee is linear
/// in `n = N d`, so its budget is `4e7 / n`; every other referee costs
/// `O(n^2)` an instant (a triangular solve of a dense `n x n` matrix, a
/// few chord steps of one for a nonlinear game: 8 MB read a step at
/// `n = 1000`), so its budget is `2e8 / n^2`, which leaves `n <= 316`
/// at 2,000 (issue 38: `theory --scenario cournot --players 1000` took
/// over a minute with 2,000).
fn sample_count(n: usize, linear: bool) -> usize {
    let n = n as f64;
    let budget = if linear { 4e7 / n } else { 2e8 / (n * n) };
    (2000usize).min(budget as usize).max(200)
}

fn sym2_min_eig(a: [[f64; 2]; 2]) -> f64 {
    let (p, q, r) = (a[0][0], a[0][1], a[1][1]);
    let mean = 0.5 * (p + r);
    let rad = (0.25 * (p - r) * (p - r) + q * q).sqrt();
    mean - rad
}

/// Evaluates Lemma 3 and Theorem 1 for a validated run.
pub fn analyse(spec: &RunSpec) -> Result<Theory, SolverError> {
    let theory = analyse_while(spec, &mut || true)?;
    Ok(theory.expect("an analysis that is never stopped ends"))
}

/// [`analyse`], asking `go` before each instant of the reference
/// trajectory it samples (three solves of the game, the bulk of the
/// work): `Ok(None)` as soon as `go` says no, so that a driver can stop a
/// long analysis between two of them (`nashtrack theory` on a signal).
pub fn analyse_while(
    spec: &RunSpec,
    go: &mut dyn FnMut() -> bool,
) -> Result<Option<Theory>, SolverError> {
    let s = &spec.settings;
    let consts = spec.game.constants();
    let mu = consts.mu;
    let theta = consts.theta();
    let (l2, ln) = spec.graph.spectrum();
    let nf = s.players as f64;
    let alpha = s.alpha;
    let eps = s.eps;
    let eps_terms = [
        alpha * l2 * mu * nf / (4.0 * theta * theta + 2.0 * theta * mu * nf + mu * mu),
        mu / (2.0 * nf * theta * theta),
        nf / (4.0 * alpha * l2 * mu),
    ];
    let a11 = eps * mu / nf - eps * eps * theta * theta;
    let a12 = -eps * theta / nf.sqrt();
    let a22 = alpha * l2 - alpha * alpha * ln * ln - eps * eps * theta * theta - eps * theta;
    let a_matrix = [[a11, a12], [a12, a22]];
    let nu = 2.0 * sym2_min_eig(a_matrix);
    let rho = (nu > 0.0 && nu < 1.0).then(|| (1.0 - nu).sqrt());
    let q_threshold = rho.map(|r| {
        let rt = r.powi(s.tau as i32);
        (2.0 * rt / (1.0 - rt)).ceil() as u64
    });

    // Reference trajectory derivatives over the horizon.
    let n = spec.game.shape().len();
    let mut solver = NashSolver::new(spec.game.clone())?;
    let horizon = (s.ticks as f64 * s.h).max(s.h);
    let samples = sample_count(n, spec.game.aggregative().is_some());
    // A fixed step of the game's own time, whatever the sampling period:
    // the referee is exact to about 1e-10, so a second difference over a
    // step of h = 1e-9 would be that error over 1e-18 (issue 38:
    // `--h 1e-9` printed c2 = 3e4 against 0.08).
    let delta = 1e-2_f64;
    let (mut xm, mut x0, mut xp) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let (mut c1, mut c2) = (0.0f64, 0.0f64);
    for m in 0..=samples {
        if !go() {
            return Ok(None);
        }
        let t = delta + horizon * m as f64 / samples as f64;
        solver.solve(t - delta, &mut xm)?;
        solver.solve(t, &mut x0)?;
        solver.solve(t + delta, &mut xp)?;
        let mut d1 = 0.0;
        let mut d2 = 0.0;
        for j in 0..n {
            let a = (xp[j] - xm[j]) / (2.0 * delta);
            let b = (xp[j] - 2.0 * x0[j] + xm[j]) / (delta * delta);
            d1 += a * a;
            d2 += b * b;
        }
        c1 = c1.max(d1.sqrt());
        c2 = c2.max(d2.sqrt());
    }
    solver.solve(0.0, &mut x0)?;
    let mut e0 = 0.0;
    match spec.game.aggregative() {
        // As the trace measures it: the own strategies only.
        Some(m) => {
            let d = s.dim;
            for i in spec.ids() {
                let xi = m.initial_strategy(i, s.seed);
                let star = &x0[i.index() * d..(i.index() + 1) * d];
                e0 += xi
                    .iter()
                    .zip(star)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>();
            }
        }
        None => {
            for i in spec.ids() {
                let xi = spec.game.initial_estimate(i, s.seed);
                e0 += xi
                    .iter()
                    .zip(&x0)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>();
            }
        }
    }
    let initial_error = e0.sqrt();

    let mut theory = Theory {
        constants_exact: spec.game.constants_exact(),
        players: s.players,
        mu,
        theta,
        lambda_2: l2,
        lambda_n: ln,
        alpha_max: l2 / (2.0 * ln * ln),
        alpha,
        eps_terms,
        eps,
        a_matrix,
        nu,
        rho,
        tau: s.tau,
        q: s.q,
        q_threshold,
        c1,
        c2,
        h: s.h,
        initial_error,
        bound: None,
        constrained: match spec.game.aggregative() {
            Some(m) => Some(aggregative_note(m.multipliers())),
            None => spec
                .game
                .constraints()
                .map(|c| constrained_note(c.multipliers())),
        },
    };
    if theory.violations().is_empty() && theory.constrained.is_none() {
        if let Some(rt) = theory.rho_tau() {
            let qf = s.q as f64;
            let denom = 2.0 * qf - 2.0 * rt * (qf + 2.0);
            if let (Some(gamma), true) = (solve_gamma(rt, s.q), denom > 0.0) {
                let c2_const = c2 * nf.sqrt() * qf * (qf + 1.0) * rt / denom;
                let c1_const = initial_error + nf.sqrt() * rt * s.h * c1 / (1.0 - rt);
                theory.bound = Some(Bound {
                    gamma,
                    c1_const,
                    c2_const,
                });
            }
        }
    }
    Ok(Some(theory))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::Settings;

    #[test]
    fn paper_settings_constants_match_a_hand_computation() {
        let t = analyse(&Settings::paper().validate().unwrap()).unwrap();
        // Robots, N = 5: Q = 0.2 I + 0.007 (1 1^T (x) I_2), so mu = 0.2,
        // theta_i = 0.207, theta_{-i} = 0.007 * 2 = 0.014.
        assert!((t.mu - 0.2).abs() < 1e-12, "{}", t.mu);
        assert!((t.theta - (0.207f64.powi(2) + 0.014f64.powi(2)).sqrt()).abs() < 1e-12);
        // Ring C_5: 2 - 2 cos(2 pi / 5) and 2 - 2 cos(4 pi / 5).
        let pi = std::f64::consts::PI;
        assert!((t.lambda_2 - (2.0 - 2.0 * (2.0 * pi / 5.0).cos())).abs() < 1e-12);
        assert!((t.lambda_n - (2.0 - 2.0 * (4.0 * pi / 5.0).cos())).abs() < 1e-12);
        assert!(t.alpha_ok() && t.eps_ok() && t.nu_ok());
        // The printed q = 400 is far below Theorem 1's threshold.
        assert!(!t.q_ok());
        assert!(t.bound.is_none());
        assert!(t.render().contains("Theorem 1 needs q >"));
    }

    /// A stopped analysis asks before every sampled instant and ends at
    /// the first no, with nothing; one never stopped is `analyse`'s.
    #[test]
    fn an_analysis_stops_at_the_first_no_between_instants() {
        let spec = Settings::paper().validate().unwrap();
        for allowed in [0usize, 1, 7] {
            let mut asked = 0usize;
            let got = analyse_while(&spec, &mut || {
                asked += 1;
                asked <= allowed
            })
            .unwrap();
            assert!(got.is_none());
            assert_eq!(asked, allowed + 1);
        }
        let whole = analyse_while(&spec, &mut || true).unwrap().unwrap();
        assert_eq!(whole.render(), analyse(&spec).unwrap().render());
    }

    #[test]
    fn the_derivative_estimates_do_not_depend_on_the_sampling_period() {
        // A second difference over a step of h cancels for a tiny h: the
        // step is the game's own time, so c1 and c2 agree across h.
        let at = |h: f64| {
            let mut s = Settings::paper();
            s.h = h;
            s.ticks = 100;
            analyse(&s.validate().unwrap()).unwrap()
        };
        let (coarse, fine) = (at(0.1), at(1e-9));
        assert!(
            fine.c2 < 10.0 * coarse.c2.max(1e-3),
            "{} vs {}",
            fine.c2,
            coarse.c2
        );
        assert!(
            (fine.c1 - coarse.c1).abs() <= 0.5 * coarse.c1 + 1e-6,
            "{} vs {}",
            fine.c1,
            coarse.c1
        );
    }

    #[test]
    fn a_large_dense_game_is_sampled_at_fewer_instants() {
        assert_eq!(sample_count(300, false), 2000);
        assert_eq!(sample_count(1000, false), 200);
        assert_eq!(sample_count(1000, true), 2000);
        assert_eq!(sample_count(100_000, true), 400);
        assert_eq!(sample_count(1_000_000, true), 200);
    }

    /// Issue 38: `--eps=1e300` printed 383 characters of digits; the
    /// settings are written as trace cells are (`1e300`).
    #[test]
    fn extreme_settings_print_short() {
        for (alpha, eps, shown) in [
            (0.05, 1e300, "eps = 1e300 "),
            (1e300, 0.01, "alpha = 1e300 "),
            (0.05, 1e-300, "eps = 1e-300 "),
            (1e-300, 0.01, "alpha = 1e-300 "),
        ] {
            let mut s = Settings::paper();
            s.alpha = alpha;
            s.eps = eps;
            let r = analyse(&s.validate().unwrap()).unwrap().render();
            assert!(r.contains(shown), "{r}");
            for l in r.lines() {
                assert!(l.len() <= 120, "{} characters: {l}", l.len());
            }
        }
        let r = analyse(&Settings::paper().validate().unwrap())
            .unwrap()
            .render();
        assert!(
            r.contains("alpha = 0.05  range") && r.contains("eps = 0.01  range"),
            "{r}"
        );
    }

    #[test]
    fn gamma_solves_c12() {
        let g = solve_gamma(0.5, 10).unwrap();
        let val = 0.5 * 11.0 / (10.0 * g) + 0.5 / (10.0 * g.powi(11));
        assert!((val - 1.0).abs() < 1e-9 && g > 0.5 && g < 1.0);
        assert_eq!(solve_gamma(0.9, 2), None);
    }
}

#[cfg(test)]
mod constrained_tests {
    use crate::runfile::RunFile;

    #[test]
    fn a_constrained_game_is_told_which_results_no_longer_apply() {
        let text = include_str!("../../../examples/games/constrained.toml");
        let spec = RunFile::from_toml("game = \"c.toml\"\neps = 0.1\n")
            .unwrap()
            .settings_with(&|_| Ok(text.to_string()))
            .unwrap()
            .validate()
            .unwrap();
        let t = super::analyse(&spec).unwrap();
        assert!(t.bound.is_none());
        let r = t.render();
        assert!(r.contains("not available: a constrained game"), "{r}");
        assert!(r.contains("Theorem 1's O(h^2) bound is not proven"), "{r}");
        assert!(r.contains("shared constraints' multipliers"), "{r}");
    }
}
