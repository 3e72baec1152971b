//! `nashtrack reproduce`: the paper's Section 5 regenerated, claim by claim.
//!
//! Every number in the claims table is computed here from simulator runs
//! whose settings travel with the claim, so a test can re-run the same
//! settings and compare bits.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use nashtrack_core::game::Frozen;
use nashtrack_core::games::robots::Robots;
use nashtrack_core::predictor::PredictorKind;
use nashtrack_core::theory::{self, Theory};
use nashtrack_core::RunFile;
use nashtrack_core::{Coordinator, Row, RunSpec, Settings};
use nashtrack_sim::{run_rows, Simulation};

use crate::figures::{self, colour, render, Frame, Lines, Panel, Positions, Series};

/// Why the report could not be produced.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error(transparent)]
    Config(#[from] nashtrack_core::ConfigError),
    #[error(transparent)]
    Sim(#[from] nashtrack_sim::SimError),
    #[error(transparent)]
    Solver(#[from] nashtrack_core::solver::SolverError),
    #[error(transparent)]
    Draw(#[from] figures::DrawError),
    #[error("cannot write {0}: {1}")]
    Io(PathBuf, std::io::Error),
    #[error("internal error: a sweep worker stopped without a result")]
    Worker,
}

/// What to run.
#[derive(Clone, Debug)]
pub struct Options {
    /// The paper's printed settings (`Settings::paper()` unless changed).
    pub printed: Settings,
    /// Settings where Lemma 3 and Theorem 1 hold.
    pub own: Settings,
    /// h values of the h-sweep and its horizon in seconds.
    pub hs: Vec<f64>,
    pub sweep_horizon: f64,
    /// tau values of the tau-sweep.
    pub taus: Vec<u32>,
    /// Worker threads for the sweeps.
    pub threads: usize,
}

impl Options {
    /// The full reproduction: 3000 ticks, h from 0.2 to 0.025 over 200 s,
    /// tau from 1 to 1000.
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
            taus: vec![1, 3, 10, 30, 100, 300, 1000],
            threads: 2,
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
        o
    }
}

/// Verdict on one claim.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    Holds,
    DoesNotHoldAsPrinted,
    HoldsUnderStatedSettings,
}

impl Verdict {
    pub fn text(self) -> &'static str {
        match self {
            Verdict::Holds => "holds",
            Verdict::DoesNotHoldAsPrinted => "does not hold as printed",
            Verdict::HoldsUnderStatedSettings => "holds under stated settings",
        }
    }
}

/// One row of the claims table.
#[derive(Clone, Debug)]
pub struct Claim {
    pub claim: String,
    pub stated: String,
    pub measured: String,
    /// The measured number behind `measured`.
    pub value: f64,
    /// Where `value` comes from: settings and how to compute it from
    /// them, so that anyone can compute it again ([`Evidence::value`]).
    pub evidence: Evidence,
    pub command: String,
    pub verdict: Verdict,
}

/// How a claim's value is computed, from settings that travel with it.
#[derive(Clone, Debug)]
pub enum Evidence {
    /// A function of one simulator run.
    Run { settings: Settings, metric: Metric },
    /// `metric` of the baseline run over `metric` of the subject run.
    Ratio {
        subject: Settings,
        baseline: Settings,
        metric: Metric,
    },
    /// Theorem 1's asymptotic bound `C2 h^2` for the settings (NaN where
    /// its assumptions fail).
    Bound { settings: Settings },
    /// The log-log slope of the tail-mean error against `h` over runs
    /// that differ only in `h` (and their horizon).
    Slope { runs: Vec<Settings> },
    /// The worst one-tick ratio of the tracking error in a run whose
    /// costs are frozen at `t = frozen_at` (the static case of Lemma 3).
    Static { settings: Settings, frozen_at: f64 },
}

impl Evidence {
    /// The settings the claim is about (the first, for a slope).
    pub fn settings(&self) -> &Settings {
        match self {
            Evidence::Run { settings, .. }
            | Evidence::Bound { settings }
            | Evidence::Static { settings, .. } => settings,
            Evidence::Ratio { subject, .. } => subject,
            Evidence::Slope { runs } => &runs[0],
        }
    }

    /// Computes the value afresh from the settings alone.
    pub fn value(&self) -> Result<f64, ReportError> {
        let rows =
            |s: &Settings| -> Result<Vec<Row>, ReportError> { Ok(run_rows(&s.validate()?)?) };
        Ok(match self {
            Evidence::Run { settings, metric } => metric.of(&rows(settings)?),
            Evidence::Ratio {
                subject,
                baseline,
                metric,
            } => metric.of(&rows(baseline)?) / metric.of(&rows(subject)?),
            Evidence::Bound { settings } => {
                let t = theory::analyse(&settings.validate()?)?;
                t.bound
                    .map(|b| b.c2_const * settings.h * settings.h)
                    .unwrap_or(f64::NAN)
            }
            Evidence::Slope { runs } => {
                let hs: Vec<f64> = runs.iter().map(|s| s.h).collect();
                let errs = runs
                    .iter()
                    .map(|s| rows(s).map(|r| tail_mean(&r)))
                    .collect::<Result<Vec<f64>, _>>()?;
                log_slope(&hs, &errs)
            }
            Evidence::Static {
                settings,
                frozen_at,
            } => worst_ratio(&static_rows(settings, *frozen_at)?),
        })
    }
}

/// A run with every cost frozen at `t = frozen_at`.
fn static_rows(s: &Settings, frozen_at: f64) -> Result<Vec<Row>, ReportError> {
    let mut spec = s.validate()?;
    spec.game = Arc::new(Frozen::new(spec.game.clone(), frozen_at));
    Ok(run_rows(&spec)?)
}

/// The largest ratio of one tick's tracking error to the previous one's.
fn worst_ratio(rows: &[Row]) -> f64 {
    rows.windows(2)
        .map(|w| w[1].tracking_error / w[0].tracking_error)
        .fold(0.0, f64::max)
}

/// How a claim's value is computed from one simulator run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Metric {
    /// [`tail_mean`] of the tracking error.
    TailMean,
    /// The consensus error of the last row.
    FinalConsensus,
}

impl Metric {
    pub fn of(self, rows: &[Row]) -> f64 {
        match self {
            Metric::TailMean => tail_mean(rows),
            Metric::FinalConsensus => rows.last().map(|r| r.consensus_error).unwrap_or(f64::NAN),
        }
    }
}

/// Everything `reproduce` produced.
#[derive(Debug)]
pub struct Report {
    pub claims: Vec<Claim>,
    pub files: Vec<PathBuf>,
}

/// A measured error within this factor of a stated one counts as matching.
pub const CLOSE_ENOUGH: f64 = 1.5;

/// Mean tracking error over the second half of a run.
pub fn tail_mean(rows: &[Row]) -> f64 {
    let tail = &rows[rows.len() / 2..];
    tail.iter().map(|r| r.tracking_error).sum::<f64>() / tail.len() as f64
}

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

type RunResult = Result<Vec<Row>, ReportError>;

/// Runs many settings on `threads` workers; results in input order.
fn run_all(
    settings: &[Settings],
    threads: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<Vec<Row>>, ReportError> {
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<RunResult>>> =
        Mutex::new((0..settings.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(s) = settings.get(i) else { break };
                let r = s
                    .validate()
                    .map_err(ReportError::from)
                    .and_then(|spec| run_rows(&spec).map_err(ReportError::from));
                if let Ok(mut v) = results.lock() {
                    v[i] = Some(r);
                }
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, settings.len());
            });
        }
    });
    // A worker that panicked poisons the lock or leaves its slot empty:
    // say so rather than hand back an empty trace.
    let v = results.into_inner().map_err(|_| ReportError::Worker)?;
    v.into_iter()
        .map(|r| r.unwrap_or(Err(ReportError::Worker)))
        .collect()
}

/// A run that also records `x*(t_k)` and every estimate every `stride` ticks.
struct Recording {
    rows: Vec<Row>,
    t: Vec<f64>,
    reference: Vec<Vec<f64>>,
    estimates: Vec<Vec<f64>>,
}

fn record(spec: &RunSpec, stride: u64) -> Result<Recording, ReportError> {
    let mut sim = Simulation::new(spec)?;
    let mut rec = Recording {
        rows: Vec::new(),
        t: Vec::new(),
        reference: Vec::new(),
        estimates: Vec::new(),
    };
    sim.run(&mut |r: &Row, c: &Coordinator| {
        rec.rows.push(*r);
        if r.k % stride == 0 {
            rec.t.push(r.t);
            rec.reference.push(c.reference().to_vec());
            rec.estimates.push(c.reports().to_vec());
        }
    })?;
    Ok(rec)
}

fn error_series(name: &str, rows: &[Row], c: usize) -> Series {
    let stride = (rows.len() / 1500).max(1);
    Series::line(
        name,
        rows.iter()
            .step_by(stride)
            .map(|r| (r.t, r.tracking_error))
            .collect(),
        colour(c),
    )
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

fn write(path: &Path, text: &str) -> Result<(), ReportError> {
    std::fs::write(path, text).map_err(|e| ReportError::Io(path.to_path_buf(), e))
}

fn theory_note(t: &Theory) -> Option<String> {
    let v = t.violations();
    (!v.is_empty()).then(|| format!("Theorem 1 bound not drawn: {}", v.join("; ")))
}

/// Runs everything and writes figures, `report.md` and `report.html` into `dir`.
pub fn reproduce(
    dir: &Path,
    o: &Options,
    progress: &(dyn Fn(&str, usize, usize) + Sync),
) -> Result<Report, ReportError> {
    std::fs::create_dir_all(dir).map_err(|e| ReportError::Io(dir.to_path_buf(), e))?;
    let c = Context::new(dir, o, progress)?;
    let mut files = Vec::new();
    progress("figures", 0, 6);
    files.extend(fig1(&c)?);
    progress("figures", 2, 6);
    files.extend(fig2(&c)?);
    progress("figures", 3, 6);
    files.extend(fig3a(&c)?);
    files.extend(fig3b(&c)?);
    let h = h_sweep(&c)?;
    files.extend(h_sweep_figure(&c, &h)?);
    let tau = tau_sweep(&c)?;
    files.extend(tau_sweep_figure(&c, &tau)?);
    progress("figures", 6, 6);
    let claims = vec![
        consensus_claim(&c),
        seven_h_squared_claim(&c),
        predictor_claim(&c),
        theorem_1_claim(&c),
        h_law_claim(&h),
        lemma_3_claim(&c)?,
        tau_claim(&c, &tau),
    ];
    let report = Report { claims, files };
    write_reports(dir, &report, o, &c.printed_theory, &c.own_theory)?;
    let mut report = report;
    report.files.push(dir.join("report.md"));
    report.files.push(dir.join("report.html"));
    Ok(report)
}

/// What every figure and claim is made from: the two main settings, each
/// with DPCA and the baseline, their runs and their theory.
struct Context<'a> {
    dir: &'a Path,
    o: &'a Options,
    progress: &'a (dyn Fn(&str, usize, usize) + Sync),
    /// Printed DPCA, printed baseline, own DPCA, own baseline.
    main_runs: Vec<Settings>,
    main: Vec<Vec<Row>>,
    printed_spec: RunSpec,
    printed_theory: Theory,
    own_theory: Theory,
}

fn with_predictor(s: &Settings, p: PredictorKind) -> Settings {
    let mut s = s.clone();
    s.predictor = p;
    s
}

impl<'a> Context<'a> {
    fn new(
        dir: &'a Path,
        o: &'a Options,
        progress: &'a (dyn Fn(&str, usize, usize) + Sync),
    ) -> Result<Self, ReportError> {
        let main_runs = vec![
            with_predictor(&o.printed, PredictorKind::Dpca),
            with_predictor(&o.printed, PredictorKind::None),
            with_predictor(&o.own, PredictorKind::Dpca),
            with_predictor(&o.own, PredictorKind::None),
        ];
        let main = run_all(&main_runs, o.threads, &|d, n| progress("main runs", d, n))?;
        let printed_spec = o.printed.validate()?;
        Ok(Context {
            printed_theory: theory::analyse(&printed_spec)?,
            own_theory: theory::analyse(&o.own.validate()?)?,
            dir,
            o,
            progress,
            main_runs,
            main,
            printed_spec,
        })
    }
}

/// Fig. 1a and 1b: every element of the estimates against x*(t).
fn fig1(c: &Context) -> Result<Vec<PathBuf>, ReportError> {
    let o = c.o;
    let stride = (o.printed.ticks / 600).max(1);
    let rec = record(&c.printed_spec, stride)?;
    let n = c.printed_spec.game.shape().len();
    let players = o.printed.players;
    let mut files = Vec::new();
    for dim in 0..2 {
        let mut series = Vec::new();
        for j in 0..players {
            let e = j * 2 + dim;
            for i in 0..players {
                let pts = rec
                    .t
                    .iter()
                    .zip(&rec.estimates)
                    .map(|(t, x)| (*t, x[i * n + e]))
                    .collect();
                let mut s = Series::line(format!("x^i_{} (estimates)", j + 1), pts, colour(j));
                s.dashed = true;
                s.legend = i == 0 && j == 0;
                s.name = "estimates x^i_k (dashed)".into();
                series.push(s);
            }
            let pts = rec
                .t
                .iter()
                .zip(&rec.reference)
                .map(|(t, x)| (*t, x[e]))
                .collect();
            let mut s = Series::line(format!("x*_{}(t)", j + 1), pts, colour(j));
            s.name = format!("x*_{},{}(t)", j + 1, dim + 1);
            series.push(s);
        }
        let fig = Lines {
            panels: vec![Panel {
                title: format!(
                    "Fig. 1{}: dimension {} of every estimate against x*(t) (printed settings)",
                    if dim == 0 { 'a' } else { 'b' },
                    dim + 1
                ),
                x_label: "t (s)".into(),
                y_label: format!("coordinate {} (position units)", dim + 1),
                log_x: false,
                log_y: false,
                series,
                note: None,
                legend_low: false,
            }],
            grid: (1, 1),
            size: (1000, 600),
        };
        files.extend(render(
            &fig,
            &c.dir
                .join(format!("fig1{}", if dim == 0 { 'a' } else { 'b' })),
        )?);
    }
    Ok(files)
}

/// Fig. 2: positions at t = 0, 3, 7, 10 s.
fn fig2(c: &Context) -> Result<Vec<PathBuf>, ReportError> {
    let o = c.o;
    let players = o.printed.players;
    let n = c.printed_spec.game.shape().len();
    let robots = Robots::new(players, nashtrack_core::games::robots::RobotWeights::PAPER);
    let mut sim = Simulation::new(&c.printed_spec)?;
    let wanted: Vec<u64> = [0.0, 3.0, 7.0, 10.0]
        .iter()
        .map(|t: &f64| (t / o.printed.h).round() as u64)
        .collect();
    let mut spec_frames: Vec<(u64, Vec<f64>)> = Vec::new();
    let last = *wanted.iter().max().unwrap_or(&0);
    while let Some(row) = sim.step()? {
        if wanted.contains(&row.k) {
            spec_frames.push((row.k, sim.coordinator().reports().to_vec()));
        }
        if row.k >= last {
            break;
        }
    }
    let mut frames = Vec::new();
    for (k, reports) in spec_frames {
        let t = k as f64 * o.printed.h;
        let own_pos = (0..players)
            .map(|i| (reports[i * n + i * 2], reports[i * n + i * 2 + 1]))
            .collect();
        let intruders = (0..players)
            .map(|i| robots.intruder(i, t))
            .map(|p| (p[0], p[1]))
            .collect();
        let b = robots.target(t);
        frames.push(Frame {
            t,
            robots: own_pos,
            intruders,
            target: (b[0], b[1]),
        });
    }
    Ok(render(&Positions { frames }, &c.dir.join("fig2"))?.to_vec())
}

/// The Theorem 1 bound as a dashed series, where its assumptions hold.
fn bound_series(t: &Theory, s: &Settings) -> Option<Series> {
    t.bound.map(|b| {
        let step = (s.ticks / 1500).max(1);
        let mut ser = Series::line(
            "Theorem 1: C1 gamma^k + C2 h^2",
            (0..=s.ticks)
                .step_by(step as usize)
                .map(|k| (k as f64 * s.h, b.at(k, s.h)))
                .collect(),
            plotters::style::RGBColor(0, 0, 0),
        );
        ser.dashed = true;
        ser
    })
}

/// A log-scale panel of tracking errors over time.
fn error_panel(title: String, series: Vec<Series>, note: Option<String>) -> Panel {
    Panel {
        title,
        x_label: "t (s)".into(),
        y_label: "tracking error |x_k - x*(t_k)|".into(),
        log_x: false,
        log_y: true,
        series,
        note,
        legend_low: false,
    }
}

/// Fig. 3a: tracking error with the Theorem 1 bound where it holds.
fn fig3a(c: &Context) -> Result<Vec<PathBuf>, ReportError> {
    let o = c.o;
    let mut p1 = vec![error_series("DPCA", &c.main[0], 0)];
    p1.extend(bound_series(&c.printed_theory, &o.printed));
    let mut p2 = vec![error_series("DPCA", &c.main[2], 0)];
    p2.extend(bound_series(&c.own_theory, &o.own));
    let fig = Lines {
        panels: vec![
            error_panel(
                format!("Fig. 3a, printed settings ({})", flags_or_paper(&o.printed)),
                p1,
                theory_note(&c.printed_theory),
            ),
            error_panel(
                format!("Fig. 3a, own settings ({})", flags(&o.own)),
                p2,
                theory_note(&c.own_theory),
            ),
        ],
        grid: (1, 2),
        size: (1400, 560),
    };
    Ok(render(&fig, &c.dir.join("fig3a"))?.to_vec())
}

/// Fig. 3b: DPCA against the no-predictor baseline.
fn fig3b(c: &Context) -> Result<Vec<PathBuf>, ReportError> {
    let pair = |d: &[Row], b: &[Row]| {
        vec![
            error_series("DPCA", d, 0),
            error_series("no predictor", b, 1),
        ]
    };
    let fig = Lines {
        panels: vec![
            error_panel(
                "Fig. 3b, printed settings".into(),
                pair(&c.main[0], &c.main[1]),
                None,
            ),
            error_panel(
                format!("Fig. 3b, own settings ({})", flags(&c.o.own)),
                pair(&c.main[2], &c.main[3]),
                None,
            ),
        ],
        grid: (1, 2),
        size: (1400, 560),
    };
    Ok(render(&fig, &c.dir.join("fig3b"))?.to_vec())
}

/// The h-sweep: DPCA (q = 1) and the baseline at every h of the options.
struct HSweep {
    hs: Vec<f64>,
    dpca_runs: Vec<Settings>,
    dpca: Vec<f64>,
    none: Vec<f64>,
}

fn h_sweep(c: &Context) -> Result<HSweep, ReportError> {
    let o = c.o;
    let mut base = o.own.clone();
    base.q = 1;
    let mut runs = Vec::new();
    for p in [PredictorKind::Dpca, PredictorKind::None] {
        for &h in &o.hs {
            let mut s = with_predictor(&base, p);
            s.h = h;
            s.ticks = (o.sweep_horizon / h).round() as u64;
            runs.push(s);
        }
    }
    let rows = run_all(&runs, o.threads, &|d, n| (c.progress)("h-sweep", d, n))?;
    let err: Vec<f64> = rows.iter().map(|r| tail_mean(r)).collect();
    let (dpca, none) = err.split_at(o.hs.len());
    Ok(HSweep {
        hs: o.hs.clone(),
        dpca_runs: runs[..o.hs.len()].to_vec(),
        dpca: dpca.to_vec(),
        none: none.to_vec(),
    })
}

/// A marked line and its legend-less twin: how the sweeps are drawn.
fn marked(name: String, pts: Vec<(f64, f64)>, c: usize) -> [Series; 2] {
    let mut m = Series::line(name, pts.clone(), colour(c));
    m.markers = true;
    let mut l = Series::line("", pts, colour(c));
    l.legend = false;
    [m, l]
}

fn h_sweep_figure(c: &Context, h: &HSweep) -> Result<Vec<PathBuf>, ReportError> {
    let o = c.o;
    let pts = |e: &[f64]| {
        h.hs.iter()
            .copied()
            .zip(e.iter().copied())
            .collect::<Vec<_>>()
    };
    let slope_dpca = log_slope(&h.hs, &h.dpca);
    let slope_none = log_slope(&h.hs, &h.none);
    let [d1, l1] = marked(
        format!("DPCA (q = 1), slope {slope_dpca:.3}"),
        pts(&h.dpca),
        0,
    );
    let [d0, l0] = marked(
        format!("no predictor, slope {slope_none:.3}"),
        pts(&h.none),
        1,
    );
    let fig = Lines {
        panels: vec![Panel {
            title: format!(
                "Tail-mean tracking error against h (eps = {}, tau = {}, q = 1, {} s horizon)",
                o.own.eps, o.own.tau, o.sweep_horizon
            ),
            x_label: "sampling period h (s)".into(),
            y_label: "tail-mean tracking error".into(),
            log_x: true,
            log_y: true,
            series: vec![d1, l1, d0, l0],
            note: None,
            legend_low: true,
        }],
        grid: (1, 1),
        size: (900, 600),
    };
    Ok(render(&fig, &c.dir.join("h_sweep"))?.to_vec())
}

/// The tau-sweep of the own settings.
struct TauSweep {
    runs: Vec<Settings>,
    err: Vec<f64>,
}

fn tau_sweep(c: &Context) -> Result<TauSweep, ReportError> {
    let o = c.o;
    let runs: Vec<Settings> = o
        .taus
        .iter()
        .map(|&tau| {
            let mut s = o.own.clone();
            s.tau = tau;
            s
        })
        .collect();
    let rows = run_all(&runs, o.threads, &|d, n| (c.progress)("tau-sweep", d, n))?;
    let err = rows.iter().map(|r| tail_mean(r)).collect();
    Ok(TauSweep { runs, err })
}

fn tau_sweep_figure(c: &Context, tau: &TauSweep) -> Result<Vec<PathBuf>, ReportError> {
    let o = c.o;
    let pts = tau
        .runs
        .iter()
        .map(|s| s.tau as f64)
        .zip(tau.err.iter().copied())
        .collect();
    let [ts, tl] = marked("DPCA".into(), pts, 0);
    let fig = Lines {
        panels: vec![Panel {
            title: format!(
                "Tail-mean tracking error against tau (eps = {}, q = {})",
                o.own.eps, o.own.q
            ),
            x_label: "correction steps per tick, tau".into(),
            y_label: "tail-mean tracking error".into(),
            log_x: true,
            log_y: true,
            series: vec![ts, tl],
            note: None,
            legend_low: false,
        }],
        grid: (1, 1),
        size: (900, 600),
    };
    Ok(render(&fig, &c.dir.join("tau_sweep"))?.to_vec())
}

/// Fig. 1: every element of x^i_k reaches consensus.
fn consensus_claim(c: &Context) -> Claim {
    let rows = &c.main[0];
    let first = rows.first().map(|r| r.consensus_error).unwrap_or(f64::NAN);
    let last = rows.last().map(|r| r.consensus_error).unwrap_or(f64::NAN);
    Claim {
        claim: "Fig. 1: every element of x^i_k reaches consensus".into(),
        stated: "consensus reached".into(),
        measured: format!("consensus error {first:.3} at k = 0, {last:.3} at the end"),
        value: last,
        command: sim_command(&c.main_runs[0]),
        evidence: Evidence::Run {
            settings: c.main_runs[0].clone(),
            metric: Metric::FinalConsensus,
        },
        verdict: if last < 0.01 * first {
            Verdict::Holds
        } else {
            Verdict::DoesNotHoldAsPrinted
        },
    }
}

/// Fig. 3a: the tracking error converges to 7 h^2.
fn seven_h_squared_claim(c: &Context) -> Claim {
    let (printed, own) = (tail_mean(&c.main[0]), tail_mean(&c.main[2]));
    let h = c.o.printed.h;
    let target = 7.0 * h * h;
    Claim {
        claim: "Fig. 3a: the tracking error converges to 7 h^2".into(),
        stated: format!("{target:.3} (h = {h}; counted as holding within {CLOSE_ENOUGH}x)"),
        measured: format!(
            "tail mean {printed:.4} (printed); {own:.4} ({})",
            flags(&c.o.own)
        ),
        value: printed,
        command: sim_command(&c.main_runs[0]),
        evidence: Evidence::Run {
            settings: c.main_runs[0].clone(),
            metric: Metric::TailMean,
        },
        verdict: if printed <= CLOSE_ENOUGH * target {
            Verdict::Holds
        } else if own <= CLOSE_ENOUGH * target {
            Verdict::HoldsUnderStatedSettings
        } else {
            Verdict::DoesNotHoldAsPrinted
        },
    }
}

/// Fig. 3b: the prediction step improves tracking over the baseline.
fn predictor_claim(c: &Context) -> Claim {
    let [pd, pn, od, on] = [0, 1, 2, 3].map(|i| tail_mean(&c.main[i]));
    Claim {
        claim: "Fig. 3b: the prediction step improves tracking over the no-predictor algorithm"
            .into(),
        stated: "DPCA error below the baseline's".into(),
        measured: format!(
            "baseline / DPCA tail mean: {:.2} (printed), {:.2} ({})",
            pn / pd,
            on / od,
            flags(&c.o.own)
        ),
        value: pn / pd,
        command: format!(
            "{} vs {}",
            sim_command(&c.main_runs[0]),
            sim_command(&c.main_runs[1])
        ),
        evidence: Evidence::Ratio {
            subject: c.main_runs[0].clone(),
            baseline: c.main_runs[1].clone(),
            metric: Metric::TailMean,
        },
        verdict: if pn > pd {
            Verdict::Holds
        } else if on > od {
            Verdict::HoldsUnderStatedSettings
        } else {
            Verdict::DoesNotHoldAsPrinted
        },
    }
}

/// Theorem 1's bound, and whether the own run stays within it.
fn theorem_1_claim(c: &Context) -> Claim {
    let (o, printed, own) = (c.o, &c.printed_theory, &c.own_theory);
    let own_ok = own.bound.map(|b| {
        c.main[2]
            .iter()
            .all(|r| r.tracking_error <= b.at(r.k, o.own.h))
    });
    let c2h2 = own.bound.map(|b| b.c2_const * o.own.h * o.own.h);
    let printed_text = match printed.q_ok() {
        true => "assumptions hold".to_string(),
        false => format!(
            "q = {} <= {} (theorem does not apply)",
            o.printed.q,
            printed.q_threshold.unwrap_or(0)
        ),
    };
    let own_text = match (c2h2, own_ok) {
        (Some(v), Some(ok)) => {
            format!("C2 h^2 = {v:.3}, error within the bound at every tick: {ok}")
        }
        _ => "assumptions fail".to_string(),
    };
    Claim {
        claim: "Theorem 1: |x_k - x*(t_k)| <= C1 gamma^k + C2 h^2 for q > ceil(2 rho^tau / (1 - rho^tau))".into(),
        stated: "bound holds for every k".into(),
        measured: format!("printed: {printed_text}; own: {own_text}"),
        value: c2h2.unwrap_or(f64::NAN),
        command: format!("nashtrack theory {}", flags(&o.own)),
        evidence: Evidence::Bound {
            settings: c.main_runs[2].clone(),
        },
        verdict: match (printed.q_ok(), own_ok) {
            (true, _) => Verdict::Holds,
            (false, Some(true)) => Verdict::HoldsUnderStatedSettings,
            _ => Verdict::DoesNotHoldAsPrinted,
        },
    }
}

/// Section 3: prediction error O(h^2), no predictor O(h).
fn h_law_claim(h: &HSweep) -> Claim {
    let slope_dpca = log_slope(&h.hs, &h.dpca);
    let slope_none = log_slope(&h.hs, &h.none);
    Claim {
        claim: "Section 3: prediction error O(h^2), no predictor O(h)".into(),
        stated: "log-log slopes 2 and 1".into(),
        measured: format!(
            "slopes {slope_dpca:.3} (DPCA, q = 1) and {slope_none:.3} (no predictor)"
        ),
        value: slope_dpca,
        command: format!(
            "nashtrack reproduce (h-sweep: {} at h = {:?})",
            flags(&h.dpca_runs[0]),
            h.hs
        ),
        evidence: Evidence::Slope {
            runs: h.dpca_runs.clone(),
        },
        verdict: if (slope_dpca - 2.0).abs() < 0.25 && (slope_none - 1.0).abs() < 0.25 {
            Verdict::HoldsUnderStatedSettings
        } else {
            Verdict::DoesNotHoldAsPrinted
        },
    }
}

/// Lemma 3: with the costs frozen, the error contracts by rho^tau a tick.
fn lemma_3_claim(c: &Context) -> Result<Claim, ReportError> {
    const FROZEN_AT: f64 = 3.0;
    let mut st = with_predictor(&c.o.printed, PredictorKind::None);
    st.eps = c.o.own.eps;
    st.ticks = 2000;
    let rho_tau = theory::analyse(&st.validate()?)?
        .rho_tau()
        .unwrap_or(f64::NAN);
    let worst = worst_ratio(&static_rows(&st, FROZEN_AT)?);
    Ok(Claim {
        claim: "Lemma 3: static case converges linearly with rate rho^tau".into(),
        stated: format!("one-tick ratio <= rho^tau = {rho_tau:.6}"),
        measured: format!("worst one-tick ratio {worst:.6}"),
        value: worst,
        command: format!(
            "nashtrack reproduce (static case: costs frozen at t = {FROZEN_AT} s, {})",
            flags(&st)
        ),
        evidence: Evidence::Static {
            settings: st,
            frozen_at: FROZEN_AT,
        },
        verdict: if worst <= rho_tau {
            Verdict::Holds
        } else {
            Verdict::DoesNotHoldAsPrinted
        },
    })
}

/// Remark after Corollary 1: more correction steps improve accuracy.
fn tau_claim(c: &Context, tau: &TauSweep) -> Claim {
    let monotone = tau.err.windows(2).all(|w| w[1] < w[0]);
    let last = tau.runs.last().cloned().unwrap_or_else(|| c.o.own.clone());
    Claim {
        claim: "Remark after Corollary 1: more correction steps tau improve accuracy".into(),
        stated: "error decreases with tau".into(),
        measured: format!(
            "tail mean {} for tau = {:?}",
            tau.err
                .iter()
                .map(|e| format!("{e:.3e}"))
                .collect::<Vec<_>>()
                .join(", "),
            c.o.taus
        ),
        value: tau.err.last().copied().unwrap_or(f64::NAN),
        command: format!(
            "nashtrack reproduce (tau-sweep: {} at tau = {:?})",
            flags(&last),
            c.o.taus
        ),
        evidence: Evidence::Run {
            settings: last,
            metric: Metric::TailMean,
        },
        verdict: if monotone {
            Verdict::HoldsUnderStatedSettings
        } else {
            Verdict::DoesNotHoldAsPrinted
        },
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

/// Every figure `reproduce` writes (as `STEM.svg` and `STEM.png`), with its caption.
pub const FIGURES: [(&str, &str); 7] = [
    ("fig1a", "Fig. 1a: first coordinate of every estimate x^i_k (dashed) against x*(t) (solid), printed settings."),
    ("fig1b", "Fig. 1b: second coordinate."),
    ("fig2", "Fig. 2: robots (their own estimates x^i_i), intruders and the target at t = 0, 3, 7, 10 s, printed settings."),
    ("fig3a", "Fig. 3a: tracking error, with the Theorem 1 bound where its assumptions hold."),
    ("fig3b", "Fig. 3b: DPCA against the no-predictor baseline."),
    ("h_sweep", "Tail-mean error against h with fitted log-log slopes."),
    ("tau_sweep", "Tail-mean error against tau."),
];

fn claims_table(claims: &[Claim]) -> String {
    let mut s = String::from(
        "| claim | stated | measured | command | verdict |\n| --- | --- | --- | --- | --- |\n",
    );
    // A `|` inside a cell would end it.
    let cell = |t: &str| t.replace('|', "\\|");
    for c in claims {
        let _ = writeln!(
            s,
            "| {} | {} | {} | `{}` | **{}** |",
            cell(&c.claim),
            cell(&c.stated),
            cell(&c.measured),
            cell(&c.command),
            c.verdict.text()
        );
    }
    s
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn write_reports(
    dir: &Path,
    r: &Report,
    o: &Options,
    printed: &Theory,
    own: &Theory,
) -> Result<(), ReportError> {
    let mut md = String::new();
    let _ = writeln!(md, "# nashtrack reproduction of Section 5\n");
    let _ = writeln!(
        md,
        "Generated by `nashtrack reproduce`. Printed settings: {}. Own settings: `{}`.\n",
        flags_or_paper(&o.printed),
        flags(&o.own)
    );
    let _ = writeln!(md, "## Claims\n\n{}", claims_table(&r.claims));
    let _ = writeln!(
        md,
        "## Theory at the printed settings\n\n```text\n{}```\n",
        printed.render()
    );
    let _ = writeln!(
        md,
        "## Theory at the own settings\n\n```text\n{}```\n",
        own.render()
    );
    let _ = writeln!(md, "## Figures\n");
    for (stem, caption) in FIGURES {
        let _ = writeln!(md, "![{caption}]({stem}.png)\n\n{caption}\n");
    }
    write(&dir.join("report.md"), &md)?;

    let mut html = String::from("<!doctype html><html><head><meta charset=\"utf-8\"><title>nashtrack reproduction</title><style>body{font-family:sans-serif;max-width:1450px;margin:2em auto;padding:0 1em}table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:4px 8px;vertical-align:top}code,pre{background:#f4f4f4}svg{max-width:100%;height:auto}</style></head><body>");
    let _ = write!(html, "<h1>nashtrack reproduction of Section 5</h1><p>Printed settings: {}. Own settings: <code>{}</code>.</p>", escape(&flags_or_paper(&o.printed)), escape(&flags(&o.own)));
    html.push_str("<h2>Claims</h2><table><tr><th>claim</th><th>stated</th><th>measured</th><th>command</th><th>verdict</th></tr>");
    for c in &r.claims {
        let _ = write!(
            html,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td><code>{}</code></td><td><b>{}</b></td></tr>",
            escape(&c.claim),
            escape(&c.stated),
            escape(&c.measured),
            escape(&c.command),
            c.verdict.text()
        );
    }
    html.push_str("</table>");
    let _ = write!(html, "<h2>Theory</h2><h3>Printed settings</h3><pre>{}</pre><h3>Own settings</h3><pre>{}</pre><h2>Figures</h2>", escape(&printed.render()), escape(&own.render()));
    for (stem, caption) in FIGURES {
        let path = dir.join(format!("{stem}.svg"));
        let svg = std::fs::read_to_string(&path).map_err(|e| ReportError::Io(path.clone(), e))?;
        let svg = match svg.find("<svg") {
            Some(i) => &svg[i..],
            None => &svg,
        };
        let _ = write!(
            html,
            "<figure>{svg}<figcaption>{}</figcaption></figure>",
            escape(caption)
        );
    }
    html.push_str("</body></html>\n");
    write(&dir.join("report.html"), &html)
}

/// `nashtrack plot`: error curves of any traces on one figure.
pub fn plot_traces(
    traces: &[(String, Vec<Row>)],
    out_stem: &Path,
) -> Result<[PathBuf; 2], ReportError> {
    let tracking: Vec<Series> = traces
        .iter()
        .enumerate()
        .map(|(i, (name, rows))| error_series(name, rows, i))
        .collect();
    let consensus: Vec<Series> = traces
        .iter()
        .enumerate()
        .map(|(i, (name, rows))| {
            let stride = (rows.len() / 1500).max(1);
            Series::line(
                name.clone(),
                rows.iter()
                    .step_by(stride)
                    .map(|r| (r.t, r.consensus_error))
                    .collect(),
                colour(i),
            )
        })
        .collect();
    let fig = Lines {
        panels: vec![
            Panel {
                title: "Tracking error |x_k - 1 (x) x*(t_k)|".into(),
                x_label: "t (s)".into(),
                y_label: "tracking error".into(),
                log_x: false,
                log_y: true,
                series: tracking,
                note: None,
                legend_low: false,
            },
            Panel {
                title: "Consensus error |x_k - 1 (x) mean_i x^i_k|".into(),
                x_label: "t (s)".into(),
                y_label: "consensus error".into(),
                log_x: false,
                log_y: true,
                series: consensus,
                note: None,
                legend_low: false,
            },
        ],
        grid: (1, 2),
        size: (1400, 560),
    };
    Ok(render(&fig, out_stem)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The quick reproduction writes every file, and every measured value
    /// that is a function of one run equals what the simulator gives for
    /// the claim's own settings, bit for bit.
    #[test]
    fn claims_equal_fresh_simulator_runs() {
        let dir = std::env::temp_dir().join(format!("nashtrack-report-{}", std::process::id()));
        let report = reproduce(&dir, &Options::quick(), &|_, _, _| {}).unwrap();
        assert_eq!(report.claims.len(), 7);
        // Every claim's number comes out again from its own settings alone.
        for c in &report.claims {
            let again = c.evidence.value().unwrap();
            assert_eq!(again.to_bits(), c.value.to_bits(), "{}", c.claim);
            assert!(c.evidence.settings().validate().is_ok(), "{}", c.claim);
        }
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
            assert!(
                md.contains(&c.measured) && html.contains(&escape(&c.measured)),
                "{}",
                c.claim
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(
            html.matches("<svg").count(),
            7,
            "report.html embeds every figure"
        );
    }

    #[test]
    fn log_slope_of_a_power_law() {
        let xs = [0.1, 0.2, 0.4];
        let ys: Vec<f64> = xs.iter().map(|x: &f64| 3.0 * x.powi(2)).collect();
        assert!((log_slope(&xs, &ys) - 2.0).abs() < 1e-12);
    }
}
