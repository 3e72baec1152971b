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
    /// The measured number behind `measured`, for tests.
    pub value: f64,
    /// The settings the value comes from, and how it is computed from
    /// their trace (when it is a plain function of one run).
    pub settings: Option<Settings>,
    pub metric: Option<Metric>,
    pub command: String,
    pub verdict: Verdict,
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
    let mut files = Vec::new();
    let mut claims = Vec::new();

    // --- The two main settings, each with DPCA and the baseline.
    let with = |s: &Settings, p: PredictorKind| {
        let mut s = s.clone();
        s.predictor = p;
        s
    };
    let main_runs = vec![
        with(&o.printed, PredictorKind::Dpca),
        with(&o.printed, PredictorKind::None),
        with(&o.own, PredictorKind::Dpca),
        with(&o.own, PredictorKind::None),
    ];
    let main = run_all(&main_runs, o.threads, &|d, n| progress("main runs", d, n))?;
    let printed_spec = o.printed.validate()?;
    let own_spec = o.own.validate()?;
    let printed_theory = theory::analyse(&printed_spec)?;
    let own_theory = theory::analyse(&own_spec)?;

    // --- Fig. 1: every element of the estimates against x*(t).
    progress("figures", 0, 6);
    let stride = (o.printed.ticks / 600).max(1);
    let rec = record(&printed_spec, stride)?;
    let n = printed_spec.game.shape().len();
    let players = o.printed.players;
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
            &dir.join(format!("fig1{}", if dim == 0 { 'a' } else { 'b' })),
        )?);
    }

    // --- Fig. 2: positions at t = 0, 3, 7, 10 s.
    progress("figures", 2, 6);
    let robots = Robots::new(players, nashtrack_core::games::robots::RobotWeights::PAPER);
    let mut frames = Vec::new();
    let mut sim = Simulation::new(&printed_spec)?;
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
    files.extend(render(&Positions { frames }, &dir.join("fig2"))?);

    // --- Fig. 3a: tracking error with the Theorem 1 bound where it holds.
    progress("figures", 3, 6);
    let bound_series = |t: &Theory, s: &Settings| {
        t.bound.map(|b| {
            let step = (s.ticks / 1500).max(1);
            let mut ser = Series::line(
                "Theorem 1: C1 gamma^k + C2 h^2",
                (0..=s.ticks)
                    .step_by(step as usize)
                    .map(|k| (k as f64 * s.h, b.at(k, s.h)))
                    .collect(),
                RGBColor(0, 0, 0),
            );
            ser.dashed = true;
            ser
        })
    };
    use plotters::style::RGBColor;
    let mut p1 = vec![error_series("DPCA", &main[0], 0)];
    p1.extend(bound_series(&printed_theory, &o.printed));
    let mut p2 = vec![error_series("DPCA", &main[2], 0)];
    p2.extend(bound_series(&own_theory, &o.own));
    let fig3a = Lines {
        panels: vec![
            Panel {
                title: format!("Fig. 3a, printed settings ({})", flags_or_paper(&o.printed)),
                x_label: "t (s)".into(),
                y_label: "tracking error |x_k - x*(t_k)|".into(),
                log_x: false,
                log_y: true,
                series: p1,
                note: theory_note(&printed_theory),
                legend_low: false,
            },
            Panel {
                title: format!("Fig. 3a, own settings ({})", flags(&o.own)),
                x_label: "t (s)".into(),
                y_label: "tracking error |x_k - x*(t_k)|".into(),
                log_x: false,
                log_y: true,
                series: p2,
                note: theory_note(&own_theory),
                legend_low: false,
            },
        ],
        grid: (1, 2),
        size: (1400, 560),
    };
    files.extend(render(&fig3a, &dir.join("fig3a"))?);

    // --- Fig. 3b: DPCA against the no-predictor baseline.
    let fig3b = Lines {
        panels: vec![
            Panel {
                title: "Fig. 3b, printed settings".into(),
                x_label: "t (s)".into(),
                y_label: "tracking error".into(),
                log_x: false,
                log_y: true,
                series: vec![
                    error_series("DPCA", &main[0], 0),
                    error_series("no predictor", &main[1], 1),
                ],
                note: None,
                legend_low: false,
            },
            Panel {
                title: format!("Fig. 3b, own settings ({})", flags(&o.own)),
                x_label: "t (s)".into(),
                y_label: "tracking error".into(),
                log_x: false,
                log_y: true,
                series: vec![
                    error_series("DPCA", &main[2], 0),
                    error_series("no predictor", &main[3], 1),
                ],
                note: None,
                legend_low: false,
            },
        ],
        grid: (1, 2),
        size: (1400, 560),
    };
    files.extend(render(&fig3b, &dir.join("fig3b"))?);

    // --- h-sweep and tau-sweep.
    let mut sweep_base = o.own.clone();
    sweep_base.q = 1;
    let mut h_runs = Vec::new();
    for p in [PredictorKind::Dpca, PredictorKind::None] {
        for &h in &o.hs {
            let mut s = with(&sweep_base, p);
            s.h = h;
            s.ticks = (o.sweep_horizon / h).round() as u64;
            h_runs.push(s);
        }
    }
    let h_rows = run_all(&h_runs, o.threads, &|d, n| progress("h-sweep", d, n))?;
    let h_err: Vec<f64> = h_rows.iter().map(|r| tail_mean(r)).collect();
    let (h_dpca, h_none) = h_err.split_at(o.hs.len());
    let slope_dpca = log_slope(&o.hs, h_dpca);
    let slope_none = log_slope(&o.hs, h_none);
    let pts = |e: &[f64]| {
        o.hs.iter()
            .copied()
            .zip(e.iter().copied())
            .collect::<Vec<_>>()
    };
    let mut d1 = Series::line(
        format!("DPCA (q = 1), slope {slope_dpca:.3}"),
        pts(h_dpca),
        colour(0),
    );
    d1.markers = true;
    let mut d0 = Series::line(
        format!("no predictor, slope {slope_none:.3}"),
        pts(h_none),
        colour(1),
    );
    d0.markers = true;
    let mut l1 = Series::line("", pts(h_dpca), colour(0));
    l1.legend = false;
    let mut l0 = Series::line("", pts(h_none), colour(1));
    l0.legend = false;
    let hfig = Lines {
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
    files.extend(render(&hfig, &dir.join("h_sweep"))?);

    let tau_runs: Vec<Settings> = o
        .taus
        .iter()
        .map(|&tau| {
            let mut s = o.own.clone();
            s.tau = tau;
            s
        })
        .collect();
    let tau_rows = run_all(&tau_runs, o.threads, &|d, n| progress("tau-sweep", d, n))?;
    let tau_err: Vec<f64> = tau_rows.iter().map(|r| tail_mean(r)).collect();
    let mut ts = Series::line(
        "DPCA",
        o.taus
            .iter()
            .map(|&t| t as f64)
            .zip(tau_err.iter().copied())
            .collect(),
        colour(0),
    );
    ts.markers = true;
    let mut tl = ts.clone();
    tl.markers = false;
    tl.legend = false;
    let taufig = Lines {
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
    files.extend(render(&taufig, &dir.join("tau_sweep"))?);
    progress("figures", 6, 6);

    // --- Static case (Lemma 3): worst one-tick ratio against rho^tau.
    let mut st = o.printed.clone();
    st.predictor = PredictorKind::None;
    st.eps = o.own.eps;
    st.ticks = 2000;
    let mut st_spec = st.validate()?;
    let st_theory = theory::analyse(&st_spec)?;
    st_spec.game = Arc::new(Frozen::new(st_spec.game.clone(), 3.0));
    let st_rows = run_rows(&st_spec)?;
    let worst = st_rows
        .windows(2)
        .map(|w| w[1].tracking_error / w[0].tracking_error)
        .fold(0.0, f64::max);
    let rho_tau = st_theory.rho_tau().unwrap_or(f64::NAN);

    // --- Claims.
    let printed_dpca = tail_mean(&main[0]);
    let printed_none = tail_mean(&main[1]);
    let own_dpca = tail_mean(&main[2]);
    let own_none = tail_mean(&main[3]);
    let h = o.printed.h;
    let last_consensus = main[0]
        .last()
        .map(|r| r.consensus_error)
        .unwrap_or(f64::NAN);
    let first_consensus = main[0]
        .first()
        .map(|r| r.consensus_error)
        .unwrap_or(f64::NAN);
    claims.push(Claim {
        metric: Some(Metric::FinalConsensus),
        claim: "Fig. 1: every element of x^i_k reaches consensus".into(),
        stated: "consensus reached".into(),
        measured: format!(
            "consensus error {first_consensus:.3} at k = 0, {last_consensus:.3} at the end"
        ),
        value: last_consensus,
        settings: Some(main_runs[0].clone()),
        command: sim_command(&main_runs[0]),
        verdict: if last_consensus < 0.01 * first_consensus {
            Verdict::Holds
        } else {
            Verdict::DoesNotHoldAsPrinted
        },
    });
    let target = 7.0 * h * h;
    claims.push(Claim {
        metric: Some(Metric::TailMean),
        claim: "Fig. 3a: the tracking error converges to 7 h^2".into(),
        stated: format!("{target:.3} (h = {h}; counted as holding within {CLOSE_ENOUGH}x)"),
        measured: format!(
            "tail mean {printed_dpca:.4} (printed); {own_dpca:.4} ({})",
            flags(&o.own)
        ),
        value: printed_dpca,
        settings: Some(main_runs[0].clone()),
        command: sim_command(&main_runs[0]),
        verdict: if printed_dpca <= CLOSE_ENOUGH * target {
            Verdict::Holds
        } else if own_dpca <= CLOSE_ENOUGH * target {
            Verdict::HoldsUnderStatedSettings
        } else {
            Verdict::DoesNotHoldAsPrinted
        },
    });
    claims.push(Claim {
        metric: None,
        claim: "Fig. 3b: the prediction step improves tracking over the no-predictor algorithm"
            .into(),
        stated: "DPCA error below the baseline's".into(),
        measured: format!(
            "baseline / DPCA tail mean: {:.2} (printed), {:.2} ({})",
            printed_none / printed_dpca,
            own_none / own_dpca,
            flags(&o.own)
        ),
        value: printed_none / printed_dpca,
        settings: Some(main_runs[0].clone()),
        command: format!(
            "{} vs {}",
            sim_command(&main_runs[0]),
            sim_command(&main_runs[1])
        ),
        verdict: if printed_none > printed_dpca {
            Verdict::Holds
        } else if own_none > own_dpca {
            Verdict::HoldsUnderStatedSettings
        } else {
            Verdict::DoesNotHoldAsPrinted
        },
    });
    let own_bound_ok = own_theory.bound.map(|b| {
        main[2]
            .iter()
            .all(|r| r.tracking_error <= b.at(r.k, o.own.h))
    });
    claims.push(Claim {
        metric: None,
        claim: "Theorem 1: |x_k - x*(t_k)| <= C1 gamma^k + C2 h^2 for q > ceil(2 rho^tau / (1 - rho^tau))".into(),
        stated: "bound holds for every k".into(),
        measured: format!(
            "printed: {}; own: {}",
            if printed_theory.q_ok() { "assumptions hold".to_string() } else { format!("q = {} <= {} (theorem does not apply)", o.printed.q, printed_theory.q_threshold.unwrap_or(0)) },
            match (own_theory.bound, own_bound_ok) {
                (Some(b), Some(ok)) => format!("C2 h^2 = {:.3}, error within the bound at every tick: {ok}", b.c2_const * o.own.h * o.own.h),
                _ => "assumptions fail".to_string(),
            }
        ),
        value: own_theory.bound.map(|b| b.c2_const * o.own.h * o.own.h).unwrap_or(f64::NAN),
        settings: Some(main_runs[2].clone()),
        command: format!("nashtrack theory {}", flags(&o.own)),
        verdict: match (printed_theory.q_ok(), own_bound_ok) {
            (true, _) => Verdict::Holds,
            (false, Some(true)) => Verdict::HoldsUnderStatedSettings,
            _ => Verdict::DoesNotHoldAsPrinted,
        },
    });
    claims.push(Claim {
        metric: None,
        claim: "Section 3: prediction error O(h^2), no predictor O(h)".into(),
        stated: "log-log slopes 2 and 1".into(),
        measured: format!(
            "slopes {slope_dpca:.3} (DPCA, q = 1) and {slope_none:.3} (no predictor)"
        ),
        value: slope_dpca,
        settings: Some(h_runs[0].clone()),
        command: "nashtrack reproduce (h-sweep)".into(),
        verdict: if (slope_dpca - 2.0).abs() < 0.25 && (slope_none - 1.0).abs() < 0.25 {
            Verdict::HoldsUnderStatedSettings
        } else {
            Verdict::DoesNotHoldAsPrinted
        },
    });
    claims.push(Claim {
        metric: None,
        claim: "Lemma 3: static case converges linearly with rate rho^tau".into(),
        stated: format!("one-tick ratio <= rho^tau = {rho_tau:.6}"),
        measured: format!("worst one-tick ratio {worst:.6}"),
        value: worst,
        settings: None,
        command: format!("nashtrack reproduce (static case: costs frozen at t = 3 s, {} --predictor none --ticks 2000)", flags(&o.own).split(" --tau").next().unwrap_or("")),
        verdict: if worst <= rho_tau {
            Verdict::Holds
        } else {
            Verdict::DoesNotHoldAsPrinted
        },
    });
    let monotone = tau_err.windows(2).all(|w| w[1] < w[0]);
    claims.push(Claim {
        metric: Some(Metric::TailMean),
        claim: "Remark after Corollary 1: more correction steps tau improve accuracy".into(),
        stated: "error decreases with tau".into(),
        measured: format!(
            "tail mean {} for tau = {:?}",
            tau_err
                .iter()
                .map(|e| format!("{e:.3e}"))
                .collect::<Vec<_>>()
                .join(", "),
            o.taus
        ),
        value: tau_err.last().copied().unwrap_or(f64::NAN),
        settings: tau_runs.last().cloned(),
        command: "nashtrack reproduce (tau-sweep)".into(),
        verdict: if monotone {
            Verdict::HoldsUnderStatedSettings
        } else {
            Verdict::DoesNotHoldAsPrinted
        },
    });

    let report = Report { claims, files };
    write_reports(dir, &report, o, &printed_theory, &own_theory)?;
    let mut report = report;
    report.files.push(dir.join("report.md"));
    report.files.push(dir.join("report.html"));
    Ok(report)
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
        let mut checked = 0;
        for c in &report.claims {
            if let (Some(s), Some(m)) = (&c.settings, c.metric) {
                let rows = run_rows(&s.validate().unwrap()).unwrap();
                assert_eq!(m.of(&rows).to_bits(), c.value.to_bits(), "{}", c.claim);
                checked += 1;
            }
        }
        assert_eq!(checked, 3);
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
