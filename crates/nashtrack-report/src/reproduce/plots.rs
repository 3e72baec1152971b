//! The figures of the reproduction.

use std::path::PathBuf;

use nashtrack_core::games::robots::{RobotWeights, Robots};
use nashtrack_core::{Coordinator, Row, RunSpec, Settings};
use nashtrack_sim::Simulation;

use super::{flags, flags_or_paper, log_slope, Context, Metric, ReportError};
use crate::figures::{colour, render, Frame, Lines, Panel, Positions, Series};
use crate::trials::Estimate;
use nashtrack_core::theory::Theory;
use std::path::Path;

/// Every figure but the stability maps.
pub(super) fn all(c: &Context) -> Result<Vec<PathBuf>, ReportError> {
    let mut files = Vec::new();
    files.extend(fig1(c)?);
    files.extend(fig2(c)?);
    files.extend(fig3a(c)?);
    files.extend(fig3b(c)?);
    files.extend(h_sweep_figure(c)?);
    files.extend(tau_sweep_figure(c)?);
    Ok(files)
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
        rec.rows.push(r.clone());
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

fn theory_note(t: &Theory) -> Option<String> {
    let v = t.violations();
    (!v.is_empty()).then(|| format!("Theorem 1 bound not drawn: {}", v.join("; ")))
}

/// Fig. 1a and 1b: every element of the estimates against x*(t).
fn fig1(c: &Context) -> Result<Vec<PathBuf>, ReportError> {
    let o = c.o;
    let stride = (o.printed.ticks / 600).max(1);
    let spec = c.o.printed.validate()?;
    let rec = record(&spec, stride)?;
    let n = spec.game().shape().len();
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

/// Fig. 2: where the robots are (their own estimates), where they should
/// be (`x*_i(t)`, joined to them by a line), their trails over the last
/// two seconds, the intruders and the target, at t = 0, 3, 7, 10 s.
fn fig2(c: &Context) -> Result<Vec<PathBuf>, ReportError> {
    const TRAIL: f64 = 2.0;
    let o = c.o;
    let players = o.printed.players;
    let spec = o.printed.validate()?;
    let n = spec.game().shape().len();
    let robots = Robots::new(players, RobotWeights::PAPER);
    let mut sim = Simulation::new(&spec)?;
    let at: Vec<u64> = [0.0, 3.0, 7.0, 10.0]
        .iter()
        .map(|t: &f64| (t / o.printed.h).round() as u64)
        .collect();
    let last = *at.iter().max().unwrap_or(&0);
    let trail_ticks = (TRAIL / o.printed.h).round() as u64;
    // Every robot's own position at every tick up to the last frame.
    let mut own: Vec<Vec<(f64, f64)>> = vec![Vec::new(); players];
    let mut frames = Vec::new();
    while let Some(row) = sim.step()? {
        let reports = sim.coordinator().reports();
        for (i, trail) in own.iter_mut().enumerate() {
            trail.push((reports[i * n + i * 2], reports[i * n + i * 2 + 1]));
        }
        if at.contains(&row.k) {
            let t = row.k as f64 * o.printed.h;
            let x = sim.coordinator().reference();
            let from = row.k.saturating_sub(trail_ticks) as usize;
            let b = robots.target(t);
            frames.push(Frame {
                t,
                robots: own.iter().map(|tr| tr[row.k as usize]).collect(),
                equilibrium: (0..players).map(|i| (x[i * 2], x[i * 2 + 1])).collect(),
                trails: own
                    .iter()
                    .map(|tr| tr[from..=row.k as usize].to_vec())
                    .collect(),
                intruders: (0..players)
                    .map(|i| robots.intruder(i, t))
                    .map(|p| (p[0], p[1]))
                    .collect(),
                target: (b[0], b[1]),
            });
        }
        if row.k >= last {
            break;
        }
    }
    let fig = Positions {
        frames,
        trail_seconds: TRAIL,
    };
    Ok(render(&fig, &c.dir.join("fig2"))?.to_vec())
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
    let main = [
        c.rows(&c.plan.printed_dpca)?,
        c.rows(&c.plan.printed_none)?,
        c.rows(&c.plan.own_dpca)?,
        c.rows(&c.plan.own_none)?,
    ];
    let mut p1 = vec![error_series("DPCA", &main[0], 0)];
    p1.extend(bound_series(&c.printed_theory, &o.printed));
    let mut p2 = vec![error_series("DPCA", &main[2], 0)];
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
    let main = [
        c.rows(&c.plan.printed_dpca)?,
        c.rows(&c.plan.printed_none)?,
        c.rows(&c.plan.own_dpca)?,
        c.rows(&c.plan.own_none)?,
    ];
    let fig = Lines {
        panels: vec![
            error_panel(
                "Fig. 3b, printed settings".into(),
                pair(&main[0], &main[1]),
                None,
            ),
            error_panel(
                format!("Fig. 3b, own settings ({})", flags(&c.o.own)),
                pair(&main[2], &main[3]),
                None,
            ),
        ],
        grid: (1, 2),
        size: (1400, 560),
    };
    Ok(render(&fig, &c.dir.join("fig3b"))?.to_vec())
}

/// A marked line and its legend-less twin: how the sweeps are drawn.
fn marked(name: String, pts: Vec<(f64, f64)>, c: usize) -> [Series; 2] {
    let mut m = Series::line(name, pts.clone(), colour(c));
    m.markers = true;
    let mut l = Series::line("", pts, colour(c));
    l.legend = false;
    [m, l]
}

/// The mean over the seeds of the tail error of every run of a sweep.
fn sweep_means(c: &Context, runs: &[Settings]) -> Result<Vec<Estimate>, ReportError> {
    runs.iter().map(|s| c.mean(s, Metric::TailMean)).collect()
}

/// A sweep's panel: mean tail error over the seeds against `x`.
fn sweep_panel(title: String, x_label: &str, lines: Vec<(String, Vec<(f64, f64)>)>) -> Panel {
    let mut series = Vec::new();
    for (i, (name, pts)) in lines.into_iter().enumerate() {
        series.extend(marked(name, pts, i));
    }
    Panel {
        title,
        x_label: x_label.into(),
        y_label: "tail-mean tracking error (mean over seeds)".into(),
        log_x: true,
        log_y: true,
        series,
        note: None,
        legend_low: true,
    }
}

fn h_sweep_figure(c: &Context) -> Result<Vec<PathBuf>, ReportError> {
    let (o, p) = (c.o, c.plan);
    let hs = &o.hs;
    let line = |name: &str, e: &[Estimate]| {
        let means: Vec<f64> = e.iter().map(|e| e.mean).collect();
        (
            format!("{name}, slope {:.3}", log_slope(hs, &means)),
            hs.iter().copied().zip(means).collect(),
        )
    };
    let printed = sweep_means(c, &p.h_printed)?;
    let own = sweep_means(c, &p.h_own)?;
    let none = sweep_means(c, &p.h_own_none)?;
    let fig = Lines {
        panels: vec![
            sweep_panel(
                format!(
                    "printed step sizes ({}), {} s",
                    flags_or_paper(&o.printed),
                    o.printed.ticks as f64 * o.printed.h
                ),
                "sampling period h (s)",
                vec![line("DPCA", &printed)],
            ),
            sweep_panel(
                format!("ours ({}, q = 1), {} s", flags(&o.own), o.sweep_horizon),
                "sampling period h (s)",
                vec![line("DPCA (q = 1)", &own), line("no predictor", &none)],
            ),
        ],
        grid: (1, 2),
        size: (1400, 600),
    };
    Ok(render(&fig, &c.dir.join("h_sweep"))?.to_vec())
}

fn tau_sweep_figure(c: &Context) -> Result<Vec<PathBuf>, ReportError> {
    let (o, p) = (c.o, c.plan);
    let pts = |runs: &[Settings], e: &[Estimate]| -> Vec<(f64, f64)> {
        runs.iter()
            .map(|s| s.tau as f64)
            .zip(e.iter().map(|e| e.mean))
            .collect()
    };
    let printed = sweep_means(c, &p.tau_printed)?;
    let own = sweep_means(c, &p.tau_own)?;
    let fig = Lines {
        panels: vec![Panel {
            title: "Tail-mean tracking error against tau (mean over seeds)".into(),
            x_label: "correction steps per tick, tau".into(),
            y_label: "tail-mean tracking error".into(),
            log_x: true,
            log_y: true,
            series: [
                marked(
                    format!("printed ({})", flags_or_paper(&o.printed)),
                    pts(&p.tau_printed, &printed),
                    0,
                ),
                marked(
                    format!("ours ({})", flags(&o.own)),
                    pts(&p.tau_own, &own),
                    1,
                ),
            ]
            .into_iter()
            .flatten()
            .collect(),
            note: None,
            legend_low: true,
        }],
        grid: (1, 1),
        size: (900, 600),
    };
    Ok(render(&fig, &c.dir.join("tau_sweep"))?.to_vec())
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
