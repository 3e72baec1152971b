//! The outcome of a run, judged once for every driver: the [`Summary`] of
//! its rows (what `nashtrack sim` and `launch` print at the end, and what
//! Python's `sim` returns), the blow-up rule ([`BLOW_UP_FACTOR`],
//! [`BlowUp`]), the machine-readable [`RunReport`] (`--summary-json`, and
//! Python's `Run.summary` with the same keys) and a trial's
//! [`TrialStatus`].
//!
//! Nothing here does IO: the summary's text is returned as lines for the
//! driver to print, and the report derives `Serialize` for the driver to
//! encode.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::coordinator::{Absence, Row};
use crate::observe::TailError;

/// A run blew up when its final tracking error is this many times its
/// initial one or more (an initial error below 1 counted as 1): runs that
/// track end far below their initial error, so a thousand-fold growth is
/// no transient.
pub const BLOW_UP_FACTOR: f64 = 1e3;

/// A run whose estimates stayed finite (a non-finite one ends the run as a
/// divergence) but whose tracking error grew by [`BLOW_UP_FACTOR`] or
/// more, or overflowed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlowUp {
    /// The tracking error of the first row.
    pub initial: f64,
    /// The tracking error of the last row.
    pub last: f64,
    /// The size of the equilibrium over the run, when the rows gave it.
    pub equilibrium: Option<EquilibriumSize>,
}

/// The size `|x*(t)|` of what a run tracks ([`crate::Row`]'s
/// `equilibrium_norm`): at its first written row and at its largest.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EquilibriumSize {
    /// `|x*|` at the first row.
    pub first: f64,
    /// The largest `|x*|` of the written rows.
    pub largest: f64,
    /// The `t` of the row that has it (the first such).
    pub largest_t: f64,
}

impl EquilibriumSize {
    /// Takes a row's `|x*|` at time `t` (none: nothing changes).
    fn add(size: &mut Option<EquilibriumSize>, norm: Option<f64>, t: f64) {
        let Some(norm) = norm else { return };
        match size {
            None => {
                *size = Some(EquilibriumSize {
                    first: norm,
                    largest: norm,
                    largest_t: t,
                })
            }
            Some(s) if norm > s.largest => (s.largest, s.largest_t) = (norm, t),
            Some(_) => {}
        }
    }
}

impl BlowUp {
    /// Whether a run from tracking error `initial` to `last` blew up
    /// (whatever the size of the equilibrium: see
    /// [`BlowUp::follows_equilibrium`] for whether that explains it).
    pub fn judge(initial: f64, last: f64, equilibrium: Option<EquilibriumSize>) -> Option<BlowUp> {
        (initial.is_finite() && (last.is_nan() || last > BLOW_UP_FACTOR * initial.max(1.0)))
            .then_some(BlowUp {
                initial,
                last,
                equilibrium,
            })
    }

    /// Whether the equilibrium itself grew about as much as the error
    /// (an `x*(t)` of `exp(10 t)`, a recorded input of 1e308): measured
    /// against `|x*|` (each size below 1 counted as 1, as the error's),
    /// the error did not grow by [`BLOW_UP_FACTOR`]. The estimates follow
    /// `x*(t)`, so the step sizes are not what the growth says.
    pub fn follows_equilibrium(&self) -> bool {
        let Some(e) = self.equilibrium else {
            return false;
        };
        let error = self.last / self.initial.max(1.0);
        let size = e.largest.max(1.0) / e.first.max(1.0);
        error / size <= BLOW_UP_FACTOR
    }
}

impl std::fmt::Display for BlowUp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (initial, last) = (self.initial, self.last);
        match self.equilibrium {
            Some(e) if self.follows_equilibrium() => {
                write!(
                    f,
                    "the tracking error grew from {initial:.3e} to {last:.3e}, as the equilibrium itself grows: from |x*| = {:.3e} at the start to {:.3e} at t = {}; the error relative to |x*| is ",
                    e.first, e.largest, e.largest_t
                )?;
                if e.first > 0.0 {
                    write!(f, "{:.3e} at the start and ", initial / e.first)?;
                }
                write!(
                    f,
                    "{:.3e} at the end (against the largest |x*|): the error grows with x*(t) itself",
                    last / e.largest
                )
            }
            _ => write!(
                f,
                "the tracking error grew from {initial:.3e} to {last:.3e}: the estimates diverge; the step sizes are probably too large (`nashtrack theory` gives Lemma 3's ranges)"
            ),
        }
    }
}

/// Summary statistics of a run's written rows: how many, the first and
/// the last, and the tracking error over the last half of the run.
#[derive(Clone, Debug, Default)]
pub struct Summary {
    /// Rows written, tick 0 included.
    pub rows: u64,
    /// The first row.
    pub first: Option<Row>,
    /// The last row (the last tick's, whatever `report_every`).
    pub last: Option<Row>,
    /// The tracking error over the last half of the run.
    pub tail: TailError,
    /// The size of the equilibrium over the written rows.
    pub equilibrium: Option<EquilibriumSize>,
}

impl Summary {
    /// For a run of `ticks` ticks.
    pub fn new(ticks: u64) -> Self {
        Summary {
            tail: TailError::new(ticks),
            ..Default::default()
        }
    }

    /// Takes a written row (a driver skips the rows `report_every` leaves
    /// out).
    pub fn add(&mut self, r: &Row) {
        self.rows += 1;
        if self.first.is_none() {
            self.first = Some(r.clone());
        }
        self.last = Some(r.clone());
        self.tail.add(r.k, r.tracking_error);
        EquilibriumSize::add(&mut self.equilibrium, r.equilibrium_norm, r.t);
    }

    /// Whether the run blew up ([`BlowUp`]).
    pub fn blew_up(&self) -> Option<BlowUp> {
        let (first, last) = (self.first.as_ref()?, self.last.as_ref()?);
        BlowUp::judge(first.tracking_error, last.tracking_error, self.equilibrium)
    }

    /// The summary's lines, as every driver prints them at the end of a
    /// run (the blow-up warning last).
    pub fn lines(&self) -> Vec<String> {
        let mut out = Vec::new();
        if let Some(l) = &self.last {
            out.push(format!("ticks run            {}", l.k));
            if self.rows != l.k + 1 {
                out.push(format!(
                    "rows written         {} (--report-every)",
                    self.rows
                ));
            }
            if let Some(f) = &self.first {
                out.push(format!(
                    "initial tracking err {:.6e}, consensus err {:.6e}",
                    f.tracking_error, f.consensus_error
                ));
            }
            out.push(format!(
                "final tracking error {:.6e} (t = {})",
                l.tracking_error, l.t
            ));
            out.push(format!("final consensus err. {:.6e}", l.consensus_error));
            out.push(match self.tail.mean_max() {
                None => format!(
                    "tracking error over k >= {}: n/a (the run ended at k = {})",
                    self.tail.from(),
                    l.k
                ),
                Some((mean, max)) => format!(
                    "tracking error over k >= {}: mean {mean:.6e}, max {max:.6e}",
                    self.tail.from()
                ),
            });
        }
        if let Some(why) = self.blew_up() {
            out.push(format!("warning              {why}"));
        }
        out
    }
}

/// The machine-readable outcome of a run (`--summary-json`; Python's
/// `Run.summary` has the same keys).
#[derive(Clone, Debug, Default, Serialize)]
pub struct RunReport {
    /// `sim` or `launch`.
    pub driver: &'static str,
    /// Rows written, tick 0 included.
    pub rows: u64,
    /// The tracking error of the first row.
    pub initial_tracking_error: Option<f64>,
    /// The tracking error of the last row.
    pub final_tracking_error: Option<f64>,
    /// The consensus error of the last row.
    pub final_consensus_error: Option<f64>,
    /// Mean tracking error over `k >= ticks / 2`.
    pub tail_mean_tracking_error: Option<f64>,
    /// Maximum tracking error over `k >= ticks / 2`.
    pub tail_max_tracking_error: Option<f64>,
    /// Wall-clock seconds of the run (`launch`; 0 for `sim`).
    pub wall_seconds: f64,
    /// Wall-clock seconds of the start-up (`launch`; 0 for `sim`).
    pub startup_seconds: f64,
    /// Messages the coordinator dropped, by reason.
    pub dropped_coordinator: BTreeMap<String, u64>,
    /// Messages each player dropped, by reason, in id order.
    pub dropped_players: Vec<BTreeMap<String, u64>>,
    /// Ticks completed without every report.
    pub degraded_ticks: Vec<u64>,
    /// Who was lost when, and whether it came back.
    pub absences: Vec<AbsenceReport>,
    /// Real time: ticks whose reports were late.
    pub missed_deadlines: Vec<u64>,
    /// Times a tick was sent again because its reports were overdue
    /// (docs/protocol.md, "Repeats"; `launch` only).
    pub repeated_ticks: u64,
    /// Hostile inputs refused by reason (`sim --adversary`).
    pub adversary_refused: BTreeMap<String, u64>,
    /// Why the run ended early, if it did.
    pub failure: Option<String>,
}

/// One player's absence, as the report gives it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AbsenceReport {
    /// The player.
    pub player: u32,
    /// The first tick it missed.
    pub lost_at: u64,
    /// The tick it was back at, if it came back.
    pub rejoined_at: Option<u64>,
}

impl From<&Absence> for AbsenceReport {
    fn from(a: &Absence) -> Self {
        AbsenceReport {
            player: a.player.0,
            lost_at: a.lost_at,
            rejoined_at: a.rejoined_at,
        }
    }
}

impl RunReport {
    /// The report of driver `driver`'s run summarised by `s`; the fields
    /// a summary does not know (drops, faults, times) are empty.
    pub fn new(driver: &'static str, s: &Summary) -> Self {
        RunReport {
            driver,
            rows: s.rows,
            initial_tracking_error: s.first.as_ref().map(|r| r.tracking_error),
            final_tracking_error: s.last.as_ref().map(|r| r.tracking_error),
            final_consensus_error: s.last.as_ref().map(|r| r.consensus_error),
            tail_mean_tracking_error: s.tail.mean_max().map(|(mean, _)| mean),
            tail_max_tracking_error: s.tail.mean_max().map(|(_, max)| max),
            ..Default::default()
        }
    }
}

/// How a trial ended, as the trials CSV's `status` column says it.
#[derive(Clone, Debug, PartialEq)]
pub enum TrialStatus {
    /// It ran to the end and tracked.
    Ok,
    /// It ran to the end but blew up ([`BlowUp`]); the text is the
    /// column's, `blew up: ...`.
    BlewUp(String),
    /// It ended early (refused settings, a divergence, a solver failure):
    /// why.
    Failed(String),
}

/// How a blown-up trial's status starts.
const BLEW_UP: &str = "blew up: ";

impl TrialStatus {
    /// The status of a run that ended with `outcome`, summarised by
    /// `summary`.
    pub fn of(outcome: Result<(), String>, summary: &Summary) -> TrialStatus {
        match (outcome, summary.blew_up()) {
            (Err(why), _) => TrialStatus::Failed(why),
            (Ok(()), Some(b)) => TrialStatus::BlewUp(format!("{BLEW_UP}{b}")),
            (Ok(()), None) => TrialStatus::Ok,
        }
    }

    /// Reads a `status` cell back ([`TrialStatus::text`]).
    pub fn parse(text: &str) -> TrialStatus {
        match text {
            "ok" => TrialStatus::Ok,
            t if t.starts_with(BLEW_UP) => TrialStatus::BlewUp(t.to_string()),
            t => TrialStatus::Failed(t.to_string()),
        }
    }

    /// The `status` cell: `ok`, `blew up: ...`, or why it failed.
    pub fn text(&self) -> &str {
        match self {
            TrialStatus::Ok => "ok",
            TrialStatus::BlewUp(t) | TrialStatus::Failed(t) => t,
        }
    }

    /// Whether the trial ran to the end and tracked.
    pub fn is_ok(&self) -> bool {
        *self == TrialStatus::Ok
    }

    /// Whether it ran to the end (tracked or blew up): its errors were
    /// measured over the whole run.
    pub fn completed(&self) -> bool {
        !matches!(self, TrialStatus::Failed(_))
    }
}

impl std::fmt::Display for TrialStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.text())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(k: u64, e: f64) -> Row {
        Row {
            k,
            t: k as f64,
            tracking_error: e,
            consensus_error: 0.0,
            violation: None,
            strategies: None,
            inputs: None,
            equilibrium_norm: None,
            written: true,
        }
    }

    fn summary(errors: &[f64]) -> Summary {
        let mut s = Summary::new(errors.len() as u64);
        for (k, e) in errors.iter().enumerate() {
            s.add(&row(k as u64, *e));
        }
        s
    }

    /// A run whose error grows a thousand-fold, or overflows, is called
    /// out; one that tracks, or starts at the equilibrium and stays near
    /// it, is not.
    #[test]
    fn a_run_whose_error_blows_up_is_warned_about() {
        let blew = |errors: &[f64]| summary(errors).blew_up().map(|b| b.to_string());
        assert_eq!(blew(&[63.7, 1.0, 0.01]), None);
        assert_eq!(blew(&[0.0, 0.5, 900.0]), None);
        assert_eq!(blew(&[63.7, 1e3, 63.7e3]), None);
        let said = blew(&[63.7, 1e30, 1.3e72]).unwrap();
        assert!(
            said.starts_with("the tracking error grew from 6.370e1 to 1.300e72"),
            "{said}"
        );
        assert!(blew(&[63.7, f64::INFINITY]).is_some());
        assert!(blew(&[0.0, 1001.0]).is_some());
        assert!(blew(&[1.0, 1001.0]).is_some());
        assert!(blew(&[1.0, 999.0]).is_none());
    }

    /// A tracking error that grows because the equilibrium itself does
    /// (`x*_0 = exp(10 t)`, a recorded input near 1e308) is said to, with
    /// the sizes and the error relative to them, not blamed on the step
    /// sizes; one that grows a thousand-fold more than `|x*|` still is, as
    /// is any growth when the rows do not give `|x*|` (issue 38).
    #[test]
    fn an_error_that_grows_with_the_equilibrium_is_not_blamed_on_the_steps() {
        let said = |errors: &[(f64, f64)]| {
            let mut s = Summary::new(errors.len() as u64);
            for (k, (e, norm)) in errors.iter().enumerate() {
                s.add(&Row {
                    equilibrium_norm: Some(*norm),
                    ..row(k as u64, *e)
                });
            }
            s.blew_up().map(|b| b.to_string())
        };
        let grows = said(&[(2.2, 1.414), (1e20, 1e20), (3.772e43, 2.688e43)]).unwrap();
        assert_eq!(
            grows,
            "the tracking error grew from 2.200e0 to 3.772e43, as the equilibrium itself grows: from |x*| = 1.414e0 at the start to 2.688e43 at t = 2; the error relative to |x*| is 1.556e0 at the start and 1.403e0 at the end (against the largest |x*|): the error grows with x*(t) itself"
        );
        assert!(!grows.contains("step sizes"), "{grows}");
        // An equilibrium that was large and is small again: judged against
        // its largest.
        let back = said(&[(2.2, 1.414), (1e307, 1.7e308), (4.3e306, 1.0)]).unwrap();
        assert!(back.contains("to 1.700e308 at t = 1;"), "{back}");
        assert!(back.contains("2.529e-2 at the end"), "{back}");
        // x* grew a hundred-fold, the error a million-fold: the steps.
        let steps = said(&[(1.0, 1.0), (1e6, 100.0)]).unwrap();
        assert!(
            steps.contains("the step sizes are probably too large"),
            "{steps}"
        );
        // A static equilibrium, however large: the old rule and text.
        let steps = said(&[(0.0, 1e6), (1e4, 1e6)]).unwrap();
        assert!(
            steps.contains("the step sizes are probably too large"),
            "{steps}"
        );
        assert_eq!(said(&[(2.2, 1.414), (5.0, 1e40)]), None);
        // An error that stopped being a number is never explained.
        let nan = said(&[(2.2, 1.0), (f64::NAN, 1e300)]).unwrap();
        assert!(nan.contains("step sizes"), "{nan}");
    }

    /// The warning is the summary's last line; a run that tracks has none.
    #[test]
    fn the_summary_text_ends_with_the_warning_of_a_blown_up_run() {
        let lines = summary(&[63.7, 1e30, 1.3e72]).lines();
        assert!(lines[lines.len() - 1].starts_with("warning              the tracking error grew"));
        let lines = summary(&[63.7, 1.0, 0.01]).lines();
        assert_eq!(lines[0], "ticks run            2");
        assert!(lines.iter().all(|l| !l.starts_with("warning")), "{lines:?}");
    }

    /// A failed run is failed whatever its rows; a completed one is ok
    /// only when it did not blow up; every status reads back from its cell.
    #[test]
    fn a_blown_up_trial_is_not_ok_and_every_status_reads_back() {
        let tracked = summary(&[63.7, 1.0, 0.01]);
        let blown = summary(&[63.7, 1e30, 1.3e72]);
        assert_eq!(TrialStatus::of(Ok(()), &tracked), TrialStatus::Ok);
        let b = TrialStatus::of(Ok(()), &blown);
        assert!(!b.is_ok() && b.completed(), "{b:?}");
        assert!(
            b.text().starts_with("blew up: the tracking error grew"),
            "{b}"
        );
        let f = TrialStatus::of(Err("player 1 diverged".into()), &tracked);
        assert_eq!(f, TrialStatus::Failed("player 1 diverged".into()));
        assert!(!f.is_ok() && !f.completed());
        for s in [TrialStatus::Ok, b, f] {
            assert_eq!(TrialStatus::parse(s.text()), s);
        }
    }
}
