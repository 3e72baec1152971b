//! The stability map: where the paper's claim holds over eps x q.
//!
//! Computed with `nashtrack trials` from the committed grid file
//! (docs/reproduction/map.toml), into `map.csv` next to the report, so an
//! interrupted reproduction resumes. Each cell is DPCA's tail-mean error
//! divided by h^2 (the paper's claim is 7), outlined where Theorem 1's
//! assumptions hold, and, on a second map, the error divided by Theorem 1's
//! asymptotic bound `C2 h^2` where it applies.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use nashtrack_core::theory;

use super::{sig, Options, ReportError, CLOSE_ENOUGH};
use crate::figures::{render, HeatMap, HeatPanel};
use crate::trials::{self, setting_cells, Grid};

/// One cell: a setting of (eps, q, tau), over the grid's seeds.
#[derive(Clone, Debug, PartialEq)]
pub struct MapCell {
    /// The gradient step.
    pub eps: f64,
    /// The interpolation depth.
    pub q: usize,
    /// Correction steps per tick.
    pub tau: u32,
    /// Mean tail-mean tracking error over the seeds (NaN if a run failed).
    pub tail: f64,
    /// Lemma 3 and Theorem 1 apply (q above its threshold).
    pub theorem: bool,
    /// Theorem 1's `C2 h^2`, where the bound exists.
    pub bound: Option<f64>,
}

/// The map, and what it says about the printed point.
#[derive(Clone, Debug)]
pub struct StabilityMap {
    /// Every cell.
    pub cells: Vec<MapCell>,
    /// The sampling period.
    pub h: f64,
    /// Ticks of every run.
    pub ticks: u64,
    /// The paper's printed (eps, q, tau).
    pub printed: (f64, usize, u32),
    /// The cell nearest the printed point (in log eps and log q, at the
    /// printed tau) whose error is within [`CLOSE_ENOUGH`] of 7 h^2.
    pub nearest: Option<MapCell>,
    /// The CSV the runs are in.
    pub csv: PathBuf,
}

/// Runs (or resumes) the map's grid and reads it back.
pub(super) fn compute(
    dir: &Path,
    o: &Options,
    progress: &(dyn Fn(&str, usize, usize) + Sync),
) -> Result<StabilityMap, ReportError> {
    let grid = Grid::parse(&o.map_grid)?;
    let csv = dir.join("map.csv");
    let stop = AtomicBool::new(false);
    let outcome = trials::run_grid(
        &grid,
        &csv,
        o.threads,
        &|d, n| progress("stability map", d, n),
        &stop,
    )?;
    let mut cells: Vec<MapCell> = Vec::new();
    let mut sums: Vec<(f64, usize)> = Vec::new();
    for t in &grid.trials {
        let s = &t.settings;
        let key = setting_cells(s);
        let Some(row) = outcome.rows.iter().find(|r| r.settings == key) else {
            continue;
        };
        // A blown-up run's tail is measured (and large); a failed one has none.
        let tail = match row.status.completed() {
            true => row.tail_mean,
            false => f64::NAN,
        };
        match cells
            .iter()
            .position(|c| (c.eps, c.q, c.tau) == (s.eps, s.q, s.tau))
        {
            Some(i) => {
                sums[i].0 += tail;
                sums[i].1 += 1;
            }
            None => {
                let th = theory::analyse(&s.validate()?)?;
                cells.push(MapCell {
                    eps: s.eps,
                    q: s.q,
                    tau: s.tau,
                    tail: f64::NAN,
                    theorem: th.violations().is_empty() && th.bound.is_some(),
                    bound: th.bound.map(|b| b.c2_const * s.h * s.h),
                });
                sums.push((tail, 1));
            }
        }
    }
    for (c, (sum, n)) in cells.iter_mut().zip(sums) {
        c.tail = sum / n as f64;
    }
    let first = grid.trials.first().map(|t| t.settings.clone());
    let (h, ticks) = first.map_or((o.printed.h, 0), |s| (s.h, s.ticks));
    let printed = (o.printed.eps, o.printed.q, o.printed.tau);
    let target = 7.0 * h * h;
    let dist = |c: &MapCell| {
        (c.eps / printed.0).log10().powi(2) + (c.q as f64 / printed.1 as f64).log10().powi(2)
    };
    let nearest = cells
        .iter()
        .filter(|c| c.tau == printed.2 && c.tail <= CLOSE_ENOUGH * target)
        .min_by(|a, b| dist(a).total_cmp(&dist(b)))
        .cloned();
    Ok(StabilityMap {
        cells,
        h,
        ticks,
        printed,
        nearest,
        csv,
    })
}

impl StabilityMap {
    fn axis<T: PartialOrd + Copy>(&self, f: impl Fn(&MapCell) -> T) -> Vec<T> {
        let mut v: Vec<T> = Vec::new();
        for c in &self.cells {
            let x = f(c);
            if !v.contains(&x) {
                v.push(x);
            }
        }
        v.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
        v
    }

    /// The map's values of `eps`, in order.
    pub fn epss(&self) -> Vec<f64> {
        self.axis(|c| c.eps)
    }

    /// The map's values of `q`, in order.
    pub fn qs(&self) -> Vec<usize> {
        self.axis(|c| c.q)
    }

    /// The map's values of `tau`, in order.
    pub fn taus(&self) -> Vec<u32> {
        self.axis(|c| c.tau)
    }

    /// The cell of `(eps, q, tau)`, if on the map.
    pub fn cell(&self, eps: f64, q: usize, tau: u32) -> Option<&MapCell> {
        self.cells
            .iter()
            .find(|c| c.eps == eps && c.q == q && c.tau == tau)
    }

    /// One panel per tau of `value(cell)`.
    fn panels(&self, what: &str, value: &dyn Fn(&MapCell) -> f64) -> Vec<HeatPanel> {
        let (epss, qs) = (self.epss(), self.qs());
        self.taus()
            .into_iter()
            .map(|tau| {
                let get = |e: f64, q: usize| self.cell(e, q, tau);
                let values = qs
                    .iter()
                    .map(|&q| {
                        epss.iter()
                            .map(|&e| get(e, q).map_or(f64::NAN, value))
                            .collect()
                    })
                    .collect();
                let outlined = qs
                    .iter()
                    .map(|&q| {
                        epss.iter()
                            .map(|&e| get(e, q).is_some_and(|c| c.theorem))
                            .collect()
                    })
                    .collect();
                let marked = (tau == self.printed.2)
                    .then(|| {
                        let c = epss.iter().position(|&e| e == self.printed.0)?;
                        let r = qs.iter().position(|&q| q == self.printed.1)?;
                        Some((c, r, "printed".to_string()))
                    })
                    .flatten();
                HeatPanel {
                    title: format!("{what}, tau = {tau}"),
                    x_label: "gradient step eps".into(),
                    y_label: "interpolation depth q".into(),
                    columns: epss.iter().map(|e| e.to_string()).collect(),
                    rows: qs.iter().map(|q| q.to_string()).collect(),
                    values,
                    outlined,
                    marked,
                }
            })
            .collect()
    }
}

/// The two maps: error / h^2 and error / Theorem 1's `C2 h^2`.
pub(super) fn figures(
    dir: &Path,
    map: &StabilityMap,
    o: &Options,
) -> Result<Vec<PathBuf>, ReportError> {
    let caption = format!(
        "DPCA on the robots example, h = {}, alpha = {}, {} ticks, tail k >= {}; black outline: Lemma 3 and Theorem 1 hold; red dot: the printed settings; grey: no value",
        map.h,
        o.printed.alpha,
        map.ticks,
        map.ticks / 2
    );
    let h2 = map.h * map.h;
    let tail = HeatMap {
        panels: map.panels("tail error / h^2 (the paper: 7)", &|c| c.tail / h2),
        scale_label: "error / h^2".into(),
        caption: caption.clone(),
    };
    let bound = HeatMap {
        panels: map.panels("tail error / Theorem 1's C2 h^2", &|c| match c.bound {
            Some(b) if c.theorem => c.tail / b,
            _ => f64::NAN,
        }),
        scale_label: "error / bound".into(),
        caption: format!("{caption}; cells where the bound does not apply are grey"),
    };
    let mut files = render(&tail, &dir.join("map_tail"))?.to_vec();
    files.extend(render(&bound, &dir.join("map_bound"))?);
    Ok(files)
}

/// A sentence on where the printed figure's level comes out.
pub fn nearest_text(map: &StabilityMap) -> String {
    let target = 7.0 * map.h * map.h;
    let (e0, q0, t0) = map.printed;
    let at_printed = map
        .cell(e0, q0, t0)
        .map(|c| format!(" (at the printed point the map gives {})", sig(c.tail, 3)))
        .unwrap_or_default();
    match &map.nearest {
        Some(c) => format!(
            "The nearest setting on the map (same tau = {t0}, h = {}) whose tail error is within {CLOSE_ENOUGH}x of 7 h^2 = {} is eps = {}, q = {}: {}{}; Theorem 1's assumptions {} there.",
            map.h,
            sig(target, 2),
            c.eps,
            c.q,
            sig(c.tail, 3),
            at_printed,
            if c.theorem { "hold" } else { "do not hold" }
        ),
        None => format!(
            "No setting on the map at tau = {t0} brings the tail error within {CLOSE_ENOUGH}x of 7 h^2 = {}{at_printed}.",
            sig(target, 2)
        ),
    }
}
