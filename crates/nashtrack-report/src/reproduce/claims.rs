//! The seven claims of Section 5, each judged at the printed settings and
//! at ours, over the seeds.

use super::*;

/// How one side of a claim is judged.
struct Judge<'a> {
    /// Significant digits of the value shown.
    digits: usize,
    /// Whether one seed's value supports the claim.
    holds: &'a dyn Fn(f64) -> bool,
    /// How the value is shown, from the estimate.
    shown: &'a dyn Fn(&Estimate, usize) -> String,
}

/// Measures `ev` over its seeds (from the runs already made) and judges it.
/// Where a finding was measured: the printed settings, or ours (the
/// option's own settings, or `at` where a claim varies them).
enum At {
    Printed,
    Ours,
    Text(String),
}

fn finding(
    c: &Context,
    ev: Evidence,
    at: At,
    judge: &Judge,
    command: String,
) -> Result<Finding, ReportError> {
    let per_seed = ev.per_seed(c.runs)?;
    let value = Estimate::of(&per_seed);
    let holds = !per_seed.is_empty() && per_seed.iter().all(|&v| (judge.holds)(v));
    let at = match at {
        At::Printed => "the printed settings".to_string(),
        At::Ours => flags(&c.o.own),
        At::Text(t) => t,
    };
    Ok(Finding {
        at,
        shown: (judge.shown)(&value, judge.digits),
        value,
        holds,
        evidence: ev,
        command,
    })
}

/// Where ours differ from the printed settings, their finding; else none.
fn both(
    c: &Context,
    (p, o): (Evidence, Evidence),
    judge: &Judge,
    commands: (String, String),
) -> Result<(Finding, Option<Finding>), ReportError> {
    let printed = finding(c, p, At::Printed, judge, commands.0)?;
    let ours = finding(c, o, At::Ours, judge, commands.1)?;
    Ok((printed, Some(ours)))
}

/// `", FLAGS"` for settings other than the printed ones, else nothing.
fn paren(s: &Settings) -> String {
    match flags(s) {
        f if f.is_empty() => String::new(),
        f => format!(", {f}"),
    }
}

/// `program FLAGS`, without a trailing space when there are none.
fn command(program: &str, s: &Settings) -> String {
    format!("{program}{}", paren(s).replacen(',', "", 1))
}

/// Fig. 1: every element of x^i_k reaches consensus.
pub(super) fn consensus(c: &Context, ev: (Evidence, Evidence)) -> Result<Claim, ReportError> {
    let judge = Judge {
        digits: 2,
        holds: &|v| v < 0.01,
        shown: &|e, d| format!("final / initial consensus error {}", show(e, d)),
    };
    let (printed, ours) = both(
        c,
        ev,
        &judge,
        (
            sim_command(&c.plan.printed_dpca),
            sim_command(&c.plan.own_dpca),
        ),
    )?;
    Ok(Claim {
        claim: "Fig. 1: every element of x^i_k reaches consensus".into(),
        stated: "consensus reached (counted as the final consensus error below 1 % of the initial)"
            .into(),
        stated_short: "below 0.01".into(),
        printed,
        ours,
        note: None,
    })
}

/// Fig. 3a: the tracking error converges to 7 h^2.
pub(super) fn seven_h_squared(c: &Context, ev: (Evidence, Evidence)) -> Result<Claim, ReportError> {
    let h = c.o.printed.h;
    let target = 7.0 * h * h;
    let judge = Judge {
        digits: 3,
        holds: &|v| v <= CLOSE_ENOUGH * target,
        shown: &show,
    };
    let (printed, ours) = both(
        c,
        ev,
        &judge,
        (
            sim_command(&c.plan.printed_dpca),
            sim_command(&c.plan.own_dpca),
        ),
    )?;
    let c2 = c
        .own_theory
        .bound
        .map(|b| sig(b.c2_const * c.o.own.h * c.o.own.h, 3))
        .unwrap_or_else(|| "undefined".into());
    Ok(Claim {
        claim: "Fig. 3a: the tracking error converges to 7 h^2".into(),
        stated: format!(
            "{} (h = {h}; the tail-mean error counted as matching within {CLOSE_ENOUGH}x)",
            sig(target, 2)
        ),
        stated_short: sig(target, 2),
        printed,
        ours,
        note: Some(format!(
            "A value near 7 h^2 at our settings, which the paper never printed, is not \
             evidence for the paper's constant: the steady error depends on eps, tau and q, \
             and there Theorem 1's own constant gives C2 h^2 = {c2}."
        )),
    })
}

/// Fig. 3b: the prediction step improves tracking over the baseline.
pub(super) fn predictor(c: &Context, ev: (Evidence, Evidence)) -> Result<Claim, ReportError> {
    let judge = Judge {
        digits: 3,
        holds: &|v| v > 1.0,
        shown: &|e, d| format!("baseline / DPCA tail error {}", show(e, d)),
    };
    let cmd = |a: &Settings, b: &Settings| format!("{} vs {}", sim_command(a), sim_command(b));
    let (printed, ours) = both(
        c,
        ev,
        &judge,
        (
            cmd(&c.plan.printed_dpca, &c.plan.printed_none),
            cmd(&c.plan.own_dpca, &c.plan.own_none),
        ),
    )?;
    Ok(Claim {
        claim: "Fig. 3b: the prediction step improves tracking over the no-predictor algorithm"
            .into(),
        stated: "DPCA's error below the baseline's".into(),
        stated_short: "above 1".into(),
        printed,
        ours,
        note: None,
    })
}

/// Theorem 1's bound: whether it applies as printed, and how loose it is
/// at ours.
pub(super) fn theorem_1(c: &Context, (p, o): (Evidence, Evidence)) -> Result<Claim, ReportError> {
    let q = c.o.printed.q as f64;
    let printed = finding(
        c,
        p,
        At::Printed,
        &Judge {
            digits: 4,
            holds: &|th| th.is_finite() && q > th,
            shown: &|e, _| format!("needs q > {:.0}", e.mean),
        },
        command("nashtrack theory", &c.plan.printed_dpca),
    )?;
    let ours = finding(
        c,
        o,
        At::Ours,
        &Judge {
            digits: 3,
            holds: &|r| r <= 1.0,
            shown: &|e, d| format!("largest error / bound over the run {}", show(e, d)),
        },
        command("nashtrack theory", &c.plan.own_dpca),
    )?;
    // Where the largest ratio is, and how loose the bound is over the tail.
    let looseness = match c.own_theory.bound {
        Some(b) => {
            let rows = c.rows(&c.plan.own_dpca)?;
            let tail = &rows[rows.len() / 2..];
            let tail_ratio = tail
                .iter()
                .map(|r| r.tracking_error / b.at(r.k, c.o.own.h))
                .fold(0.0, f64::max);
            let worst = rows
                .iter()
                .max_by(|x, y| {
                    (x.tracking_error / b.at(x.k, c.o.own.h))
                        .total_cmp(&(y.tracking_error / b.at(y.k, c.o.own.h)))
                })
                .map_or(0, |r| r.k);
            format!(
                "The largest ratio is at k = {worst} (seed 0), in the transient, where the bound is dominated by C1 gamma^k; over the tail (k >= {}) the error is at most {} % of the bound: there it holds loosely (the map's second panel shows how loose over eps and q).",
                c.o.own.ticks / 2,
                sig(100.0 * tail_ratio, 2)
            )
        }
        None => "At our settings the bound does not apply either.".to_string(),
    };
    Ok(Claim {
        claim:
            "Theorem 1: |x_k - x*(t_k)| <= C1 gamma^k + C2 h^2 for q > ceil(2 rho^tau / (1 - rho^tau))"
                .into(),
        stated: "the bound holds at every k".into(),
        stated_short: format!("q = {}", c.o.printed.q),
        printed,
        ours: Some(ours),
        note: Some(looseness),
    })
}

/// Section 3: prediction error O(h^2).
pub(super) fn h_law(c: &Context, ev: (Evidence, Evidence)) -> Result<Claim, ReportError> {
    let judge = Judge {
        digits: 3,
        holds: &|s| (s - 2.0).abs() < 0.25,
        shown: &|e, d| format!("slope {}", show(e, d)),
    };
    let hs = &c.o.hs;
    let (printed, ours) = both(
        c,
        ev,
        &judge,
        (
            format!(
                "nashtrack reproduce (h-sweep at h = {hs:?}, {} s{})",
                c.o.printed.ticks as f64 * c.o.printed.h,
                paren(&c.o.printed)
            ),
            format!(
                "nashtrack reproduce (h-sweep at h = {hs:?}, {} s, {} --q=1)",
                c.o.sweep_horizon,
                flags(&c.o.own)
            ),
        ),
    )?;
    let ours = ours.map(|mut o| {
        o.at = format!(
            "{} with q = 1, h in {hs:?} over {} s",
            flags(&c.o.own),
            c.o.sweep_horizon
        );
        o
    });
    let means: Vec<f64> = c
        .plan
        .h_own_none
        .iter()
        .map(|s| c.mean(s, Metric::TailMean).map(|e| e.mean))
        .collect::<Result<_, _>>()?;
    Ok(Claim {
        claim: "Section 3: prediction error O(h^2) (log-log slope of the tail error against h)"
            .into(),
        stated: "slope 2 with prediction, 1 without (counted as holding within 0.25)".into(),
        stated_short: "2".into(),
        printed,
        ours,
        note: Some(format!(
            "At our settings without prediction the slope is {} (the paper: 1). At the \
             printed step sizes the error over the printed horizon is still the initial \
             transient, which h hardly changes.",
            sig(log_slope(hs, &means), 3)
        )),
    })
}

/// Lemma 3: with the costs frozen, the error contracts by rho^tau a tick.
pub(super) fn lemma_3(c: &Context, (p, o): (Evidence, Evidence)) -> Result<Claim, ReportError> {
    let rho_tau = |s: &Settings| -> Result<f64, ReportError> {
        Ok(theory::analyse(&s.validate()?)?
            .rho_tau()
            .unwrap_or(f64::NAN))
    };
    let (rp, ro) = (rho_tau(p.settings())?, rho_tau(o.settings())?);
    let cmd = |s: &Settings| {
        format!(
            "nashtrack reproduce (static case: costs frozen at t = {FROZEN_AT} s, {})",
            flags(s)
        )
    };
    let shown = |e: &Estimate, d: usize| format!("worst one-tick ratio {}", sig(e.mean, d));
    let (below_p, below_o) = (move |v: f64| v <= rp, move |v: f64| v <= ro);
    let jp = Judge {
        digits: 7,
        holds: &below_p,
        shown: &shown,
    };
    let jo = Judge {
        digits: 7,
        holds: &below_o,
        shown: &shown,
    };
    let pc = cmd(p.settings());
    let oc = cmd(o.settings());
    let at = At::Text(format!(
        "{} (costs frozen at t = {FROZEN_AT} s)",
        flags(o.settings())
    ));
    let printed = finding(c, p, At::Printed, &jp, pc)?;
    let ours = finding(c, o, at, &jo, oc)?;
    Ok(Claim {
        claim: "Lemma 3: static case converges linearly with rate rho^tau".into(),
        stated: "one-tick ratio of the tracking error at most rho^tau".into(),
        stated_short: format!("rho^tau = {}", sig(rp, 7)),
        printed,
        ours: Some(ours),
        note: Some(format!("At our settings rho^tau = {}.", sig(ro, 7))),
    })
}

/// Remark after Corollary 1: more correction steps improve accuracy.
pub(super) fn tau(c: &Context, ev: (Evidence, Evidence)) -> Result<Claim, ReportError> {
    let tails = |runs: &[Settings]| -> Result<Vec<f64>, ReportError> {
        runs.iter()
            .map(|s| c.mean(s, Metric::TailMean).map(|e| e.mean))
            .collect()
    };
    let (tp, to) = (tails(&c.plan.tau_printed)?, tails(&c.plan.tau_own)?);
    let decreasing = |v: &[f64]| v.windows(2).all(|w| w[1] < w[0]);
    let judge = Judge {
        digits: 3,
        holds: &|v| v > 1.0,
        shown: &|e, d| {
            format!(
                "tail error at the smallest / the largest tau {}",
                show(e, d)
            )
        },
    };
    let taus = &c.o.taus;
    let (mut printed, mut ours) = both(
        c,
        ev,
        &judge,
        (
            format!(
                "nashtrack reproduce (tau-sweep at tau = {taus:?}{})",
                paren(&c.o.printed)
            ),
            format!(
                "nashtrack reproduce (tau-sweep at tau = {taus:?}, {})",
                flags(&c.o.own)
            ),
        ),
    )?;
    let monotone = |f: &mut Finding, tails: &[f64]| {
        if !decreasing(tails) {
            f.holds = false;
            f.shown += ", but not decreasing at every step";
        }
    };
    monotone(&mut printed, &tp);
    if let Some(o) = ours.as_mut() {
        monotone(o, &to);
        o.at = format!("{} with tau in {taus:?}", flags(&c.o.own));
    }
    let list = |v: &[f64]| v.iter().map(|e| sig(*e, 3)).collect::<Vec<_>>().join(", ");
    Ok(Claim {
        claim: "Remark after Corollary 1: more correction steps tau improve accuracy".into(),
        stated: "the error decreases with tau".into(),
        stated_short: "above 1".into(),
        printed,
        ours,
        note: Some(format!(
            "Tail error (mean over seeds) for tau = {taus:?}: {} at the printed settings, {} at ours.",
            list(&tp),
            list(&to)
        )),
    })
}
