//! `nashtrack reproduce`: the paper's Section 5 regenerated, claim by claim,
//! with plain verdicts.
//!
//! Every claim is judged **at the printed settings** first: it holds as
//! printed, or it does not (with the measured value against the printed
//! one). Where the theory's assumptions fail there, a second line gives the
//! value at settings where they hold ("ours"), which is never counted as
//! evidence for the printed figure. Every value is a mean with a 95 %
//! Student-t interval over the seeds of the initial estimates, and every
//! one is computed from an [`Evidence`] that travels with it, so a test can
//! compute it again from the settings alone.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nashtrack_core::predictor::PredictorKind;
use nashtrack_core::theory::{self, Theory};
use nashtrack_core::RunFile;
use nashtrack_core::{Row, Settings};
use nashtrack_sim::run_rows;

use crate::figures;
use crate::trials::{self, setting_cells, Estimate, TrialRow};

mod evidence;
mod map;
mod plots;
mod write;

use evidence::finished;
pub use evidence::{seeded, Evidence, EvidenceKind, Fresh, Metric, Source};
pub use map::{MapCell, StabilityMap};
pub use plots::plot_traces;
pub use write::FIGURES;

/// Why the report could not be produced.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Invalid settings.
    #[error(transparent)]
    Config(#[from] nashtrack_core::ConfigError),
    /// A simulation failed.
    #[error(transparent)]
    Sim(#[from] nashtrack_sim::SimError),
    /// The reference equilibrium failed.
    #[error(transparent)]
    Solver(#[from] nashtrack_core::solver::SolverError),
    /// A figure could not be drawn.
    #[error(transparent)]
    Draw(#[from] figures::DrawError),
    /// The stability map's trials failed.
    #[error(transparent)]
    Trials(#[from] trials::TrialsError),
    /// A file could not be written.
    #[error("cannot write {0}: {1}")]
    Io(PathBuf, std::io::Error),
    /// A claim's run did not finish.
    #[error("a run of the claim did not finish: {0}")]
    Run(String),
    /// A worker thread stopped without a result.
    #[error("internal error: a sweep worker stopped without a result")]
    Worker,
}

/// The grid of the stability map (`nashtrack trials` format), committed.
pub const MAP_GRID: &str = include_str!("../../../docs/reproduction/map.toml");
/// Its coarse version, for `reproduce --quick`.
pub const MAP_GRID_QUICK: &str = include_str!("../../../docs/reproduction/map-quick.toml");

/// What to run.
#[derive(Clone, Debug)]
pub struct Options {
    /// The paper's printed settings (`Settings::paper()` unless changed).
    pub printed: Settings,
    /// Settings where Lemma 3 and Theorem 1 hold ("ours").
    pub own: Settings,
    /// h values of the h-sweeps; the printed sweep keeps the printed
    /// horizon, ours runs `sweep_horizon` seconds.
    pub hs: Vec<f64>,
    /// The horizon of our h-sweep, in seconds.
    pub sweep_horizon: f64,
    /// tau values of the tau-sweeps.
    pub taus: Vec<u32>,
    /// Seeds of the initial estimates every claim is measured over.
    pub seeds: Vec<u64>,
    /// Worker threads.
    pub threads: usize,
    /// The stability map's grid file.
    pub map_grid: String,
}

impl Options {
    /// The full reproduction: 3000 ticks, h from 0.2 to 0.025, tau from 1
    /// to 300, ten seeds.
    pub fn full() -> Self {
        let printed = Settings::paper();
        let mut own = Settings::paper();
        own.eps = 0.05;
        own.tau = 100;
        own.q = 20;
        Options {
            printed,
            own,
            hs: vec![0.2, 0.1, 0.05, 0.025],
            sweep_horizon: 200.0,
            taus: vec![1, 3, 10, 30, 100, 300],
            seeds: (0..10).collect(),
            threads: std::thread::available_parallelism().map_or(2, |n| n.get()),
            map_grid: MAP_GRID.to_string(),
        }
    }

    /// A shorter variant with the same structure, for tests.
    pub fn quick() -> Self {
        let mut o = Options::full();
        o.printed.ticks = 400;
        o.own.ticks = 400;
        o.own.tau = 30;
        o.hs = vec![0.2, 0.1, 0.05];
        o.sweep_horizon = 40.0;
        o.taus = vec![1, 10, 30];
        o.map_grid = MAP_GRID_QUICK.to_string();
        o
    }
}

/// What one set of settings gives for a claim, over the seeds.
#[derive(Clone, Debug)]
pub struct Finding {
    /// Which settings: `printed` or the flags of ours.
    pub at: String,
    /// The measured value over the seeds.
    pub value: Estimate,
    /// `value` as printed in the verdict (e.g. `27.9 ± 0.3`).
    pub shown: String,
    /// Whether the claim holds there (for every seed).
    pub holds: bool,
    /// How `value` is computed, from settings alone.
    pub evidence: Evidence,
    /// A command that shows it (for one seed).
    pub command: String,
}

/// One row of the claims table.
#[derive(Clone, Debug)]
pub struct Claim {
    /// The claim, as the paper makes it.
    pub claim: String,
    /// What the paper states, in a few words.
    pub stated: String,
    /// The stated value, short, for the verdict (`0.07`).
    pub stated_short: String,
    /// At the paper's printed settings.
    pub printed: Finding,
    /// At settings where the theory's assumptions hold, where they differ.
    pub ours: Option<Finding>,
    /// What the reader must not conclude, or why it comes out so.
    pub note: Option<String>,
}

/// The verdict at the printed settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The claim holds at the printed settings.
    HoldsAsPrinted,
    /// It does not.
    DoesNotHoldAsPrinted,
}

impl Claim {
    /// The verdict at the printed settings.
    pub fn verdict(&self) -> Verdict {
        match self.printed.holds {
            true => Verdict::HoldsAsPrinted,
            false => Verdict::DoesNotHoldAsPrinted,
        }
    }

    /// The verdict in words: "does not hold at the printed settings (27.9
    /// vs 0.07)".
    pub fn verdict_text(&self) -> String {
        match self.verdict() {
            Verdict::HoldsAsPrinted => format!(
                "holds at the printed settings ({} vs {})",
                self.printed.shown, self.stated_short
            ),
            Verdict::DoesNotHoldAsPrinted => format!(
                "does not hold at the printed settings ({} vs {})",
                self.printed.shown, self.stated_short
            ),
        }
    }

    /// The line for our settings: "at --q=20 --eps=0.05 --tau=100: 0.050
    /// (holds there)".
    pub fn ours_text(&self) -> Option<String> {
        self.ours.as_ref().map(|o| {
            format!(
                "at {}: {} ({} there)",
                o.at,
                o.shown,
                if o.holds { "holds" } else { "does not hold" }
            )
        })
    }
}

/// Everything `reproduce` produced.
#[derive(Debug)]
pub struct Report {
    /// The claims, in the paper's order.
    pub claims: Vec<Claim>,
    /// The stability map.
    pub map: StabilityMap,
    /// Every file written.
    pub files: Vec<PathBuf>,
}

/// A measured error within this factor of a stated one counts as matching.
pub const CLOSE_ENOUGH: f64 = 1.5;

/// The CLI flags that reproduce `s` (floats in round-trip form), minus
/// those equal to the paper's defaults.
pub fn flags(s: &Settings) -> String {
    // The one text form of settings: every field that differs from the
    // paper's printed settings, graph and dimension included.
    RunFile::changes(s, &Settings::paper()).flags().join(" ")
}

fn sim_command(s: &Settings) -> String {
    let f = flags(s);
    if f.is_empty() {
        "nashtrack sim --out /dev/null".into()
    } else {
        format!("nashtrack sim {f} --out /dev/null")
    }
}

fn flags_or_paper(s: &Settings) -> String {
    let f = flags(s);
    if f.is_empty() {
        let p = Settings::paper();
        format!(
            "q = {}, alpha = {}, eps = {}, h = {}, tau = {}",
            p.q, p.alpha, p.eps, p.h, p.tau
        )
    } else {
        f
    }
}

/// Runs many settings on `threads` workers; results in input order.
fn run_all(
    settings: &[Settings],
    threads: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<Vec<Row>>, ReportError> {
    let run = |s: &Settings| -> Result<Vec<Row>, ReportError> { Ok(run_rows(&s.validate()?)?) };
    // A worker that panicked leaves its slot empty: say so rather than
    // hand back an empty trace.
    trials::parallel(settings, threads, None, progress, &run)
        .into_iter()
        .map(|r| r.unwrap_or(Err(ReportError::Worker)))
        .collect()
}

/// Least-squares slope of log(y) against log(x).
pub fn log_slope(xs: &[f64], ys: &[f64]) -> f64 {
    let lx: Vec<f64> = xs.iter().map(|x| x.ln()).collect();
    let ly: Vec<f64> = ys.iter().map(|y| y.ln()).collect();
    let n = lx.len() as f64;
    let (mx, my) = (lx.iter().sum::<f64>() / n, ly.iter().sum::<f64>() / n);
    let num: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let den: f64 = lx.iter().map(|x| (x - mx) * (x - mx)).sum();
    num / den
}

fn write_file(path: &Path, text: &str) -> Result<(), ReportError> {
    std::fs::write(path, text).map_err(|e| ReportError::Io(path.to_path_buf(), e))
}

/// Runs everything and writes figures, `report.md` and `report.html` into `dir`.
pub fn reproduce(
    dir: &Path,
    o: &Options,
    progress: &(dyn Fn(&str, usize, usize) + Sync),
) -> Result<Report, ReportError> {
    std::fs::create_dir_all(dir).map_err(|e| ReportError::Io(dir.to_path_buf(), e))?;
    let plan = Plan::new(o);
    let claims_evidence = plan.evidence();
    let runs = Runs::gather(o, &plan, &claims_evidence, progress)?;
    let map = map::compute(dir, o, progress)?;
    let c = Context {
        dir,
        o,
        plan: &plan,
        runs: &runs,
        printed_theory: theory::analyse(&o.printed.validate()?)?,
        own_theory: theory::analyse(&o.own.validate()?)?,
    };
    progress("figures", 0, 1);
    let mut files = plots::all(&c)?;
    files.extend(map::figures(dir, &map, o)?);
    progress("figures", 1, 1);
    let claims = plan.claims(&c)?;
    let report = Report { claims, map, files };
    let mut report = report;
    report.files.extend(write::reports(
        dir,
        &report,
        o,
        &c.printed_theory,
        &c.own_theory,
    )?);
    Ok(report)
}

/// Which settings every claim, sweep and figure uses (seed 0; the seeds
/// come from the options).
struct Plan {
    printed_dpca: Settings,
    printed_none: Settings,
    own_dpca: Settings,
    own_none: Settings,
    /// h-sweeps (DPCA, q = 1 for ours; the printed q for the printed
    /// step sizes) and their no-predictor twins.
    h_printed: Vec<Settings>,
    h_own: Vec<Settings>,
    h_own_none: Vec<Settings>,
    tau_printed: Vec<Settings>,
    tau_own: Vec<Settings>,
    static_printed: Settings,
    static_own: Settings,
    seeds: Vec<u64>,
}

fn with_predictor(s: &Settings, p: PredictorKind) -> Settings {
    let mut s = s.clone();
    s.predictor = p;
    s
}

/// Frozen costs for Lemma 3: the printed settings without prediction.
const FROZEN_AT: f64 = 3.0;

impl Plan {
    fn new(o: &Options) -> Plan {
        let sweep = |base: &Settings, horizon: f64| -> Vec<Settings> {
            o.hs.iter()
                .map(|&h| {
                    let mut s = base.clone();
                    s.h = h;
                    s.ticks = (horizon / h).round() as u64;
                    s
                })
                .collect()
        };
        let taus = |base: &Settings| -> Vec<Settings> {
            o.taus
                .iter()
                .map(|&tau| {
                    let mut s = base.clone();
                    s.tau = tau;
                    s
                })
                .collect()
        };
        let mut own_q1 = o.own.clone();
        own_q1.q = 1;
        let printed_horizon = o.printed.ticks as f64 * o.printed.h;
        let frozen = |s: &Settings| {
            let mut st = with_predictor(s, PredictorKind::None);
            st.ticks = 2000.min(s.ticks.max(400));
            st
        };
        Plan {
            printed_dpca: with_predictor(&o.printed, PredictorKind::Dpca),
            printed_none: with_predictor(&o.printed, PredictorKind::None),
            own_dpca: with_predictor(&o.own, PredictorKind::Dpca),
            own_none: with_predictor(&o.own, PredictorKind::None),
            h_printed: sweep(&o.printed, printed_horizon),
            h_own: sweep(&own_q1, o.sweep_horizon),
            h_own_none: sweep(
                &with_predictor(&own_q1, PredictorKind::None),
                o.sweep_horizon,
            ),
            tau_printed: taus(&o.printed),
            tau_own: taus(&o.own),
            static_printed: frozen(&o.printed),
            static_own: frozen(&o.own),
            seeds: o.seeds.clone(),
        }
    }

    fn ev(&self, kind: EvidenceKind) -> Evidence {
        Evidence {
            kind,
            seeds: self.seeds.clone(),
        }
    }

    /// Every claim's evidence, printed then ours, in claim order.
    fn evidence(&self) -> Vec<Evidence> {
        use EvidenceKind::*;
        let run = |s: &Settings, metric| {
            self.ev(Run {
                settings: s.clone(),
                metric,
            })
        };
        let ratio = |subject: &Settings, baseline: &Settings| {
            self.ev(Ratio {
                subject: subject.clone(),
                baseline: baseline.clone(),
                metric: Metric::TailMean,
            })
        };
        let last = |v: &[Settings]| v.last().cloned().unwrap_or_else(|| v[0].clone());
        vec![
            run(&self.printed_dpca, Metric::ConsensusRatio),
            run(&self.own_dpca, Metric::ConsensusRatio),
            run(&self.printed_dpca, Metric::TailMean),
            run(&self.own_dpca, Metric::TailMean),
            ratio(&self.printed_dpca, &self.printed_none),
            ratio(&self.own_dpca, &self.own_none),
            self.ev(QThreshold {
                settings: self.printed_dpca.clone(),
            }),
            self.ev(BoundRatio {
                settings: self.own_dpca.clone(),
            }),
            self.ev(Slope {
                runs: self.h_printed.clone(),
            }),
            self.ev(Slope {
                runs: self.h_own.clone(),
            }),
            self.ev(Static {
                settings: self.static_printed.clone(),
                frozen_at: FROZEN_AT,
            }),
            self.ev(Static {
                settings: self.static_own.clone(),
                frozen_at: FROZEN_AT,
            }),
            ratio(&last(&self.tau_printed), &self.tau_printed[0]),
            ratio(&last(&self.tau_own), &self.tau_own[0]),
        ]
    }
}

/// Every run `reproduce` made, by its settings (seed included).
struct Runs {
    trials: HashMap<Vec<String>, TrialRow>,
    rows: HashMap<Vec<String>, Vec<Row>>,
}

impl Runs {
    fn gather(
        o: &Options,
        plan: &Plan,
        evidence: &[Evidence],
        progress: &(dyn Fn(&str, usize, usize) + Sync),
    ) -> Result<Runs, ReportError> {
        let mut want: Vec<Settings> = evidence.iter().flat_map(|e| e.trials_needed()).collect();
        // The sweeps' figures draw every point, with every seed.
        for s in plan
            .h_own_none
            .iter()
            .chain(&plan.tau_printed)
            .chain(&plan.tau_own)
        {
            want.extend(plan.seeds.iter().map(|&k| seeded(s, k)));
        }
        let mut seen = std::collections::HashSet::new();
        want.retain(|s| seen.insert(setting_cells(s)));
        let rows = trials::run_many(&want, o.threads, &|d, n| progress("claims' runs", d, n));
        let trials = want
            .iter()
            .zip(rows)
            .map(|(s, r)| (setting_cells(s), r))
            .collect();
        // Full traces: the figures' seed-0 runs and the bound checks.
        let mut full: Vec<Settings> = vec![
            plan.printed_dpca.clone(),
            plan.printed_none.clone(),
            plan.own_dpca.clone(),
            plan.own_none.clone(),
        ];
        full.extend(evidence.iter().flat_map(|e| e.rows_needed()));
        let mut seen = std::collections::HashSet::new();
        full.retain(|s| seen.insert(setting_cells(s)));
        let traces = run_all(&full, o.threads, &|d, n| progress("full traces", d, n))?;
        Ok(Runs {
            trials,
            rows: full.iter().map(setting_cells).zip(traces).collect(),
        })
    }
}

impl Source for Runs {
    fn trial(&self, s: &Settings) -> Result<TrialRow, ReportError> {
        match self.trials.get(&setting_cells(s)) {
            Some(r) => finished(r.clone()),
            None => Fresh.trial(s),
        }
    }
    fn rows(&self, s: &Settings) -> Result<Vec<Row>, ReportError> {
        match self.rows.get(&setting_cells(s)) {
            Some(r) => Ok(r.clone()),
            None => Fresh.rows(s),
        }
    }
}

/// What the figures and claims are made from.
struct Context<'a> {
    dir: &'a Path,
    o: &'a Options,
    plan: &'a Plan,
    runs: &'a Runs,
    printed_theory: Theory,
    own_theory: Theory,
}

impl Context<'_> {
    /// The full trace of `s` (seed included), run if it was not.
    fn rows(&self, s: &Settings) -> Result<Vec<Row>, ReportError> {
        self.runs.rows(s)
    }

    /// Mean over the seeds of `metric` for `s`.
    fn mean(&self, s: &Settings, metric: Metric) -> Result<Estimate, ReportError> {
        let v = self
            .plan
            .seeds
            .iter()
            .map(|&k| self.runs.trial(&seeded(s, k)).map(|r| metric.of(&r)))
            .collect::<Result<Vec<f64>, _>>()?;
        Ok(Estimate::of(&v))
    }
}

/// A value and its interval, in `digits` significant digits.
fn show(e: &Estimate, digits: usize) -> String {
    let m = sig(e.mean, digits);
    match e.half_width.is_finite() {
        true => format!("{m} ± {}", sig(e.half_width, 2)),
        false => m,
    }
}

/// `v` in `digits` significant digits, plain where that is short.
fn sig(v: f64, digits: usize) -> String {
    if !v.is_finite() {
        return "undefined".into();
    }
    if v == 0.0 {
        return "0".into();
    }
    let mag = v.abs().log10().floor() as i32;
    if !(-3..5).contains(&mag) {
        return format!("{:.*e}", digits.saturating_sub(1), v);
    }
    let decimals = (digits as i32 - 1 - mag).max(0) as usize;
    format!("{v:.decimals$}")
}

impl Plan {
    /// The claims, each judged at the printed settings and at ours.
    fn claims(&self, c: &Context) -> Result<Vec<Claim>, ReportError> {
        let ev = self.evidence();
        let mut pairs = ev.chunks(2);
        let mut next = || {
            let p = pairs.next().ok_or(ReportError::Worker)?;
            Ok::<_, ReportError>((p[0].clone(), p[1].clone()))
        };
        Ok(vec![
            claims::consensus(c, next()?)?,
            claims::seven_h_squared(c, next()?)?,
            claims::predictor(c, next()?)?,
            claims::theorem_1(c, next()?)?,
            claims::h_law(c, next()?)?,
            claims::lemma_3(c, next()?)?,
            claims::tau(c, next()?)?,
        ])
    }
}

mod claims;

#[cfg(test)]
mod tests {
    use super::*;

    /// The quick reproduction writes every file; every claim's value comes
    /// out again, bit for bit, from its own settings and seeds alone; the
    /// verdicts are plain.
    #[test]
    fn claims_equal_fresh_simulator_runs() {
        let dir = std::env::temp_dir().join(format!("nashtrack-report-{}", std::process::id()));
        let report = reproduce(&dir, &Options::quick(), &|_, _, _| {}).unwrap();
        assert_eq!(report.claims.len(), 7);
        for c in &report.claims {
            for f in std::iter::once(&c.printed).chain(&c.ours) {
                let again = f.evidence.value().unwrap();
                assert_eq!(again.mean.to_bits(), f.value.mean.to_bits(), "{}", c.claim);
                assert!(f.evidence.seeds.len() >= 10, "{}", c.claim);
                assert!(f.evidence.settings().validate().is_ok(), "{}", c.claim);
            }
            let v = c.verdict_text();
            assert!(
                v.starts_with("holds at the printed settings (")
                    || v.starts_with("does not hold at the printed settings ("),
                "{v}"
            );
        }
        // At the printed settings the 7 h^2 claim does not hold.
        assert_eq!(report.claims[1].verdict(), Verdict::DoesNotHoldAsPrinted);
        for (stem, _) in FIGURES {
            for ext in ["svg", "png"] {
                let p = dir.join(format!("{stem}.{ext}"));
                assert!(
                    std::fs::metadata(&p)
                        .map(|m| m.len() > 1000)
                        .unwrap_or(false),
                    "{}",
                    p.display()
                );
            }
        }
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
        let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
        for c in &report.claims {
            let v = c.verdict_text();
            assert!(md.contains(&v) && html.contains(&write::escape(&v)), "{v}");
            if let Some(o) = c.ours_text() {
                assert!(md.contains(&o) && html.contains(&write::escape(&o)), "{o}");
            }
        }
        assert!(md.contains("## For the authors"));
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(
            html.matches("<svg").count(),
            FIGURES.len(),
            "report.html embeds every figure"
        );
    }

    #[test]
    fn log_slope_of_a_power_law() {
        let xs = [0.1, 0.2, 0.4];
        let ys: Vec<f64> = xs.iter().map(|x: &f64| 3.0 * x.powi(2)).collect();
        assert!((log_slope(&xs, &ys) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn significant_digits() {
        assert_eq!(sig(27.91, 3), "27.9");
        assert_eq!(sig(0.0704, 2), "0.070");
        assert_eq!(sig(1.2e-6, 2), "1.2e-6");
        assert_eq!(sig(5398.0, 4), "5398");
    }
}
