//! Many runs at once: a grid of settings times a list of seeds, run on
//! every core, one tidy CSV row per (setting, seed), resumable, and a
//! summary with a mean and a 95 % interval per setting.
//!
//! A grid file is a run file ([`RunFile`]) in which any value may be a
//! list; the lists expand into their Cartesian product, in the run file's
//! field order with the last field varying fastest, and `seeds = [..]`
//! (innermost) lists the seeds. `seed` may be given instead, as a number or
//! a list.

use std::collections::{BTreeMap, HashSet};
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use nashtrack_core::{Coordinator, Row, RunFile, Settings};
use nashtrack_sim::Simulation;

use crate::figures::{self, Lines, Panel, Series};

/// Why a grid could not be read or run.
#[derive(Debug, thiserror::Error)]
pub enum TrialsError {
    /// The file is not TOML.
    #[error("invalid grid file: {0}")]
    Toml(String),
    /// A point of the grid is not valid settings.
    #[error("invalid grid file: point {index} ({point}): {why}")]
    Point {
        /// Its number in the grid.
        index: usize,
        /// Its settings.
        point: String,
        /// What is wrong with them.
        why: String,
    },
    /// A list without values.
    #[error("the grid is empty (a list has no values)")]
    Empty,
    #[error("{path}: {why}")]
    /// The output cannot be read or written.
    Output {
        /// The file.
        path: String,
        /// What went wrong.
        why: String,
    },
    /// The summary's figure could not be drawn.
    #[error(transparent)]
    Draw(#[from] figures::DrawError),
}

/// One point of the grid, validated.
#[derive(Clone, Debug)]
pub struct Trial {
    /// The point's settings, seed included.
    pub settings: Settings,
}

/// An expanded grid: every point's settings, and which fields vary
/// (besides the seed).
#[derive(Clone, Debug)]
pub struct Grid {
    /// Every point, in order.
    pub trials: Vec<Trial>,
    /// The keys with more than one value.
    pub varying: Vec<String>,
}

/// The most trials one grid file may hold.
pub const MAX_TRIALS: usize = 1_000_000;

/// The settings columns of the CSV, in order: every run-file field (the
/// game file by its path, empty for a scenario).
pub const SETTING_COLUMNS: &[&str] = &nashtrack_core::runfile::FIELDS;

/// The measured columns of the CSV, after the settings.
pub const RESULT_COLUMNS: &[&str] = &[
    "exchanges_per_tick",
    "initial_tracking",
    "initial_consensus",
    "tail_mean_tracking",
    "tail_max_tracking",
    "final_tracking",
    "final_consensus",
    "wall_s",
    "status",
];

impl Grid {
    /// Expands a grid file. A file may hold several grids as `[[grid]]`
    /// tables: each is expanded over the top-level keys, and the trials are
    /// concatenated in file order (so predictors with different rounds can
    /// be compared at the same exchanges per tick in one file).
    pub fn parse(text: &str) -> Result<Grid, TrialsError> {
        Grid::parse_with_inputs(text, None)
    }

    /// As [`Grid::parse`], every point reading the game's inputs from
    /// `inputs` (`trials --inputs FILE.csv`, over the file's own key).
    pub fn parse_with_inputs(text: &str, inputs: Option<&str>) -> Result<Grid, TrialsError> {
        let mut table: toml::Table = text
            .parse()
            .map_err(|e| TrialsError::Toml(format!("{e}")))?;
        if let Some(p) = inputs {
            table.insert("inputs".into(), toml::Value::String(p.to_string()));
        }
        let Some(subs) = table.remove("grid") else {
            return Grid::expand(table, 0);
        };
        let toml::Value::Array(subs) = subs else {
            return Err(TrialsError::Toml(
                "`grid` must be an array of tables ([[grid]])".into(),
            ));
        };
        if subs.is_empty() {
            return Err(TrialsError::Toml(
                "`grid = []` has no grids: give at least one [[grid]] table, or none at all".into(),
            ));
        }
        let mut all = Grid {
            trials: Vec::new(),
            varying: Vec::new(),
        };
        for sub in subs {
            let toml::Value::Table(sub) = sub else {
                return Err(TrialsError::Toml(
                    "`grid` must be an array of tables ([[grid]])".into(),
                ));
            };
            let mut merged = table.clone();
            merged.extend(sub);
            let g = Grid::expand(merged, all.trials.len())?;
            all.trials.extend(g.trials);
            for v in g.varying {
                if !all.varying.contains(&v) {
                    all.varying.push(v);
                }
            }
        }
        Ok(all)
    }

    /// Expands one grid; `first` numbers its points in error messages.
    fn expand(table: toml::Table, first: usize) -> Result<Grid, TrialsError> {
        let mut axes: Vec<(String, Vec<toml::Value>)> = Vec::new();
        let mut seeds: Option<Vec<toml::Value>> = None;
        for (key, value) in table {
            let values = match value {
                toml::Value::Array(a) => a,
                v => vec![v],
            };
            if values.is_empty() {
                return Err(TrialsError::Empty);
            }
            match key.as_str() {
                "seeds" | "seed" if seeds.is_some() => {
                    return Err(TrialsError::Toml("give `seeds` or `seed`, not both".into()))
                }
                "seeds" | "seed" => seeds = Some(values),
                k if nashtrack_core::runfile::POLICY_FIELDS.contains(&k) => {
                    return Err(TrialsError::Toml(format!(
                        "`{k}` is run policy, for networked runs: a trial runs in the simulator, without faults or waits (give it to launch)"
                    )))
                }
                _ => axes.push((key, values)),
            }
        }
        let order = |k: &str| SETTING_COLUMNS.iter().position(|c| *c == k).unwrap_or(99);
        axes.sort_by_key(|(k, _)| order(k));
        axes.push((
            "seed".into(),
            seeds.unwrap_or_else(|| vec![toml::Value::Integer(0)]),
        ));
        let varying = axes
            .iter()
            .filter(|(k, v)| v.len() > 1 && k != "seed")
            .map(|(k, _)| k.clone())
            .collect();
        // Counted before anything is made: a grid of 10^9 points is refused
        // here, not by the allocator.
        let total = axes
            .iter()
            .try_fold(1usize, |n, (_, v)| n.checked_mul(v.len()))
            .filter(|&n| n.saturating_add(first) <= MAX_TRIALS)
            .ok_or_else(|| {
                let points: f64 = axes.iter().map(|(_, v)| v.len() as f64).product();
                TrialsError::Toml(format!(
                    "the grid has {points:.3e} points (with the grids before it, over the limit of {MAX_TRIALS} trials): give fewer values"
                ))
            })?;
        let mut trials = Vec::with_capacity(total);
        for index in 0..total {
            let mut point = toml::Table::new();
            let mut rest = index;
            for (key, values) in axes.iter().rev() {
                point.insert(key.clone(), values[rest % values.len()].clone());
                rest /= values.len();
            }
            let shown = toml::to_string(&point)
                .unwrap_or_default()
                .trim()
                .replace('\n', ", ");
            let bad = |why: String| TrialsError::Point {
                index: first + index,
                point: shown.clone(),
                why,
            };
            let file: RunFile = toml::Value::Table(point.clone())
                .try_into()
                .map_err(|e: toml::de::Error| bad(e.message().to_string()))?;
            let read = |p: &str| {
                nashtrack_sim::files::read_text(
                    std::path::Path::new(p),
                    nashtrack_sim::files::MAX_TEXT_BYTES,
                )
            };
            let settings = file.settings_with(&read).map_err(|e| bad(e.to_string()))?;
            settings.validate().map_err(|e| bad(e.to_string()))?;
            trials.push(Trial { settings });
        }
        Ok(Grid { trials, varying })
    }
}

/// One finished trial, as a CSV row.
#[derive(Clone, Debug, PartialEq)]
pub struct TrialRow {
    /// The settings columns, as text (the key for resuming).
    pub settings: Vec<String>,
    /// Prediction rounds plus correction steps.
    pub exchanges_per_tick: u32,
    /// The errors at tick 0.
    pub initial_tracking: f64,
    /// The consensus error at tick 0.
    pub initial_consensus: f64,
    /// Mean tracking error over `k >= ticks/2`.
    pub tail_mean: f64,
    /// Largest tracking error over `k >= ticks/2`.
    pub tail_max: f64,
    /// Tracking error at the last tick.
    pub final_tracking: f64,
    /// Consensus error at the last tick.
    pub final_consensus: f64,
    /// Seconds the run took.
    pub wall_s: f64,
    /// `ok`, or why the run ended early (e.g. a divergence).
    pub status: String,
}

/// The settings columns of `s`, as text.
pub fn setting_cells(s: &Settings) -> Vec<String> {
    nashtrack_core::runfile::cells(s)
}

/// Runs one trial in the simulator. A run that fails (diverges) gives a
/// row with its status and non-finite errors, not an error.
pub fn run_trial(s: &Settings) -> TrialRow {
    let started = Instant::now();
    let half = s.ticks / 2;
    let (mut n, mut sum, mut max) = (0u64, 0.0, 0.0f64);
    let mut first: Option<Row> = None;
    let mut last: Option<Row> = None;
    let status = match s.validate().map_err(|e| e.to_string()).and_then(|spec| {
        let mut sim = Simulation::new(&spec).map_err(|e| e.to_string())?;
        sim.run(&mut |r: &Row, _: &Coordinator| {
            if r.k >= half {
                n += 1;
                sum += r.tracking_error;
                max = max.max(r.tracking_error);
            }
            if first.is_none() {
                first = Some(r.clone());
            }
            last = Some(r.clone());
        })
        .map_err(|e| e.to_string())
    }) {
        Ok(()) => "ok".to_string(),
        Err(e) => e,
    };
    let ok = status == "ok";
    let pick = |v: f64| if ok { v } else { f64::NAN };
    TrialRow {
        settings: setting_cells(s),
        exchanges_per_tick: s.steps_per_tick(),
        initial_tracking: first.as_ref().map_or(f64::NAN, |r| r.tracking_error),
        initial_consensus: first.as_ref().map_or(f64::NAN, |r| r.consensus_error),
        tail_mean: pick(if n > 0 { sum / n as f64 } else { f64::NAN }),
        tail_max: pick(if n > 0 { max } else { f64::NAN }),
        final_tracking: pick(last.as_ref().map_or(f64::NAN, |r| r.tracking_error)),
        final_consensus: pick(last.as_ref().map_or(f64::NAN, |r| r.consensus_error)),
        wall_s: started.elapsed().as_secs_f64(),
        status,
    }
}

impl TrialRow {
    fn to_record(&self) -> Vec<String> {
        let mut r = self.settings.clone();
        r.push(self.exchanges_per_tick.to_string());
        for v in [
            self.initial_tracking,
            self.initial_consensus,
            self.tail_mean,
            self.tail_max,
            self.final_tracking,
            self.final_consensus,
        ] {
            r.push(format!("{v:e}"));
        }
        r.push(format!("{:.3}", self.wall_s));
        r.push(self.status.clone());
        r
    }

    fn from_record(rec: &csv::StringRecord) -> Result<TrialRow, String> {
        let n = SETTING_COLUMNS.len();
        if rec.len() != n + RESULT_COLUMNS.len() {
            return Err(format!(
                "a row has {} fields, not {}",
                rec.len(),
                n + RESULT_COLUMNS.len()
            ));
        }
        let f = |i: usize| -> Result<f64, String> {
            rec[i]
                .parse()
                .map_err(|_| format!("`{}` is not a number", &rec[i]))
        };
        Ok(TrialRow {
            settings: rec.iter().take(n).map(str::to_string).collect(),
            exchanges_per_tick: rec[n]
                .parse()
                .map_err(|_| format!("`{}` is not a count", &rec[n]))?,
            initial_tracking: f(n + 1)?,
            initial_consensus: f(n + 2)?,
            tail_mean: f(n + 3)?,
            tail_max: f(n + 4)?,
            final_tracking: f(n + 5)?,
            final_consensus: f(n + 6)?,
            wall_s: f(n + 7)?,
            status: rec[n + 8].to_string(),
        })
    }
}

/// Reads a trials CSV.
pub fn read_rows(path: &Path) -> Result<Vec<TrialRow>, TrialsError> {
    let bad = |why: String| TrialsError::Output {
        path: path.display().to_string(),
        why,
    };
    let mut r = csv::Reader::from_path(path).map_err(|e| bad(e.to_string()))?;
    let header: Vec<String> = r
        .headers()
        .map_err(|e| bad(e.to_string()))?
        .iter()
        .map(str::to_string)
        .collect();
    let expected: Vec<&str> = SETTING_COLUMNS
        .iter()
        .chain(RESULT_COLUMNS)
        .copied()
        .collect();
    if header != expected {
        return Err(bad(format!(
            "not a trials file: its header is `{}`, expected `{}`",
            header.join(","),
            expected.join(",")
        )));
    }
    r.records()
        .map(|rec| {
            let rec = rec.map_err(|e| bad(e.to_string()))?;
            TrialRow::from_record(&rec).map_err(bad)
        })
        .collect()
}

/// Opens `path` for appending rows: creates it with its header, or, if it
/// holds rows already, drops a last line cut short by an interruption and
/// returns the rows it holds.
fn open_output(path: &Path) -> Result<(File, Vec<TrialRow>), TrialsError> {
    let bad = |why: String| TrialsError::Output {
        path: path.display().to_string(),
        why,
    };
    let mut file = OpenOptions::new()
        .read(true)
        .append(true)
        .create(true)
        .open(path)
        .map_err(|e| bad(format!("cannot open: {e}")))?;
    let mut text = String::new();
    let limit = nashtrack_sim::files::MAX_TRACE_BYTES;
    (&mut file)
        .take(limit + 1)
        .read_to_string(&mut text)
        .map_err(|e| bad(format!("cannot read: {e}")))?;
    if text.len() as u64 > limit {
        return Err(bad(format!(
            "it is larger than {limit} bytes, the limit for a trials file"
        )));
    }
    if text.is_empty() {
        let header: Vec<&str> = SETTING_COLUMNS
            .iter()
            .chain(RESULT_COLUMNS)
            .copied()
            .collect();
        writeln!(file, "{}", header.join(",")).map_err(|e| bad(e.to_string()))?;
        return Ok((file, Vec::new()));
    }
    // Recognised before anything is changed: a file that is not a trials
    // file is refused as it is, never cut.
    let expected: Vec<&str> = SETTING_COLUMNS
        .iter()
        .chain(RESULT_COLUMNS)
        .copied()
        .collect();
    let first = text.lines().next().unwrap_or("");
    if first.trim_end_matches('\r') != expected.join(",") {
        let shown: String = first.chars().take(80).collect();
        return Err(bad(format!(
            "not a trials file (left as it is): its first line is `{shown}`, expected the header `{}`",
            expected.join(",")
        )));
    }
    if !text.ends_with('\n') {
        let keep = text.rfind('\n').map_or(0, |i| i + 1);
        file.set_len(keep as u64)
            .map_err(|e| bad(format!("cannot drop a cut-off last row: {e}")))?;
        file.seek(SeekFrom::End(0))
            .map_err(|e| bad(e.to_string()))?;
        if keep == 0 {
            // Only our header, itself cut short: write it again.
            writeln!(file, "{}", expected.join(",")).map_err(|e| bad(e.to_string()))?;
            return Ok((file, Vec::new()));
        }
    }
    let rows = read_rows(path)?;
    Ok((file, rows))
}

/// Calls `work` on every item on `threads` threads, handing the items
/// out in order, and `progress(done, total)` after each (and once at 0);
/// once `stop` is raised no more are started. Results in input order;
/// `None` for an item not run (stopped, or its worker panicked).
pub fn parallel<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    stop: Option<&AtomicBool>,
    progress: &(dyn Fn(usize, usize) + Sync),
    work: &(dyn Fn(&T) -> R + Sync),
) -> Vec<Option<R>> {
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let out: Mutex<Vec<Option<R>>> = Mutex::new((0..items.len()).map(|_| None).collect());
    progress(0, items.len());
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| loop {
                if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                    break;
                }
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(item) = items.get(i) else { break };
                let r = work(item);
                out.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(r);
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, items.len());
            });
        }
    });
    out.into_inner().unwrap_or_else(|e| e.into_inner())
}

/// Runs every settings on `threads` threads, rows in input order.
/// `progress(done, total)` is called after each run.
pub fn run_many(
    settings: &[Settings],
    threads: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Vec<TrialRow> {
    parallel(settings, threads, None, progress, &run_trial)
        .into_iter()
        .zip(settings)
        .map(|(r, s)| r.unwrap_or_else(|| run_trial(s)))
        .collect()
}

/// What a grid run did.
#[derive(Debug)]
pub struct Outcome {
    /// Trials run now.
    pub ran: usize,
    /// Trials found in the output already, and skipped.
    pub skipped: usize,
    /// Trials not run because `stop` was raised.
    pub left: usize,
    /// Every row in the output, in file order.
    pub rows: Vec<TrialRow>,
}

/// Runs every trial of `grid` not yet in `out` on `threads` threads,
/// appending each row to `out` as it finishes (so an interrupted run keeps
/// what it did). `progress(done, total)` is called after each trial; a
/// raised `stop` lets running trials finish and starts no more.
pub fn run_grid(
    grid: &Grid,
    out: &Path,
    threads: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
    stop: &AtomicBool,
) -> Result<Outcome, TrialsError> {
    let (file, existing) = open_output(out)?;
    let done: HashSet<Vec<String>> = existing.iter().map(|r| r.settings.clone()).collect();
    let todo: Vec<&Trial> = grid
        .trials
        .iter()
        .filter(|t| !done.contains(&setting_cells(&t.settings)))
        .collect();
    let skipped = grid.trials.len() - todo.len();
    let sink = Mutex::new((file, Vec::<TrialRow>::new(), None::<std::io::Error>));
    parallel(&todo, threads, Some(stop), progress, &|t: &&Trial| {
        let row = run_trial(&t.settings);
        let line = {
            let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
            let _ = w.write_record(row.to_record());
            w.into_inner().unwrap_or_default()
        };
        // Appended as it finishes, so an interrupted grid keeps it.
        let mut guard = sink.lock().unwrap_or_else(|e| e.into_inner());
        if let Err(e) = guard.0.write_all(&line) {
            guard.2.get_or_insert(e);
        }
        guard.1.push(row);
    });
    let (_, new_rows, error) = sink.into_inner().unwrap_or_else(|e| e.into_inner());
    if let Some(e) = error {
        return Err(TrialsError::Output {
            path: out.display().to_string(),
            why: format!("cannot write: {e}"),
        });
    }
    let ran = new_rows.len();
    let mut rows = existing;
    rows.extend(new_rows);
    Ok(Outcome {
        ran,
        skipped,
        left: todo.len() - ran,
        rows,
    })
}

/// Mean and 95 % interval of one setting over its seeds.
#[derive(Clone, Debug, PartialEq)]
pub struct Group {
    /// The setting, seed left out.
    pub settings: Vec<String>,
    /// Runs of the setting.
    pub seeds: usize,
    /// Seeds whose run did not finish.
    pub failed: usize,
    /// Prediction rounds plus correction steps.
    pub exchanges_per_tick: u32,
    /// The tail-mean tracking error.
    pub tail_mean: Estimate,
    /// The final consensus error.
    pub final_consensus: Estimate,
}

/// A sample mean with the half-width of its 95 % Student-t interval
/// (`NaN` with fewer than two values, or when a value is not finite).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// The mean.
    pub mean: f64,
    /// Half the width of the 95 % interval.
    pub half_width: f64,
}

impl Estimate {
    /// The mean and interval of `values`.
    pub fn of(values: &[f64]) -> Estimate {
        let n = values.len();
        if n == 0 {
            return Estimate {
                mean: f64::NAN,
                half_width: f64::NAN,
            };
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        if n < 2 {
            return Estimate {
                mean,
                half_width: f64::NAN,
            };
        }
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        Estimate {
            mean,
            half_width: t_975(n - 1) * (var / n as f64).sqrt(),
        }
    }

    /// `mean ± half` in three significant digits.
    pub fn show(&self) -> String {
        match self.half_width.is_finite() {
            true => format!("{:.3e} ± {:.2e}", self.mean, self.half_width),
            false => format!("{:.3e}", self.mean),
        }
    }
}

/// The 0.975 quantile of Student's t with `df` degrees of freedom.
pub fn t_975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        1..=30 => T[df - 1],
        31..=60 => 2.042 - (df - 30) as f64 * (2.042 - 2.000) / 30.0,
        61..=120 => 2.000 - (df - 60) as f64 * (2.000 - 1.980) / 60.0,
        _ => 1.960,
    }
}

/// Groups rows by setting (seed left out), in first-seen order.
pub fn summarise(rows: &[TrialRow]) -> Vec<Group> {
    let seed_col = SETTING_COLUMNS.len() - 1;
    let mut order: Vec<Vec<String>> = Vec::new();
    let mut by: BTreeMap<Vec<String>, Vec<&TrialRow>> = BTreeMap::new();
    for r in rows {
        let mut key = r.settings.clone();
        key.remove(seed_col);
        if !by.contains_key(&key) {
            order.push(key.clone());
        }
        by.entry(key).or_default().push(r);
    }
    order
        .into_iter()
        .map(|key| {
            let rs = &by[&key];
            let ok: Vec<&&TrialRow> = rs.iter().filter(|r| r.status == "ok").collect();
            let tails: Vec<f64> = ok.iter().map(|r| r.tail_mean).collect();
            let cons: Vec<f64> = ok.iter().map(|r| r.final_consensus).collect();
            Group {
                exchanges_per_tick: rs[0].exchanges_per_tick,
                seeds: rs.len(),
                failed: rs.len() - ok.len(),
                tail_mean: Estimate::of(&tails),
                final_consensus: Estimate::of(&cons),
                settings: key,
            }
        })
        .collect()
}

/// The columns (seed left out) whose values differ between groups.
fn varying_columns(groups: &[Group]) -> Vec<usize> {
    let n = SETTING_COLUMNS.len() - 1;
    (0..n)
        .filter(|&c| {
            groups
                .iter()
                .any(|g| g.settings[c] != groups[0].settings[c])
        })
        .collect()
}

/// A group's label: its varying settings, `key=value` joined by spaces.
fn label(g: &Group, varying: &[usize]) -> String {
    let l: Vec<String> = varying
        .iter()
        .map(|&c| format!("{}={}", SETTING_COLUMNS[c], g.settings[c]))
        .collect();
    if l.is_empty() {
        "all".into()
    } else {
        l.join(" ")
    }
}

/// For every setting of the columns other than `over`, the group with the
/// lowest mean tail error over the values of `over` (a run that failed or
/// whose error is not finite never wins), in first-seen order.
pub fn best_over(groups: &[Group], over: &[usize]) -> Vec<Group> {
    let mut best: Vec<Group> = Vec::new();
    let key = |g: &Group| -> Vec<String> {
        let mut k = g.settings.clone();
        for &c in over {
            k[c].clear();
        }
        k
    };
    let score = |g: &Group| match g.failed == 0 && g.tail_mean.mean.is_finite() {
        true => g.tail_mean.mean,
        false => f64::INFINITY,
    };
    for g in groups {
        match best.iter_mut().find(|b| key(b) == key(g)) {
            Some(b) if score(g) < score(b) => *b = g.clone(),
            Some(_) => {}
            None => best.push(g.clone()),
        }
    }
    best
}

/// The table rows of `groups`, labelled by the `varying` columns.
fn table(groups: &[Group], varying: &[usize]) -> String {
    let mut text = String::from(
        "| setting | exchanges/tick | seeds | failed | tail error | final consensus error |\n|---|---:|---:|---:|---|---|\n",
    );
    for g in groups {
        text += &format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            label(g, varying),
            g.exchanges_per_tick,
            g.seeds,
            g.failed,
            g.tail_mean.show(),
            g.final_consensus.show()
        );
    }
    text
}

/// Writes the summary: a Markdown table of every setting's mean and 95 %
/// interval, and a figure (`<stem>.svg`, `<stem>.png` next to it) of the
/// tail error against exchanges per tick, one line per setting of the
/// other varying columns. With `best` columns (e.g. `q`), the figure and a
/// second table keep only the best value of those columns per setting of
/// the others. Returns the files written.
pub fn write_summary(
    rows: &[TrialRow],
    md: &Path,
    best: &[String],
) -> Result<Vec<PathBuf>, TrialsError> {
    let groups = summarise(rows);
    let varying = varying_columns(&groups);
    let mut over = Vec::new();
    for b in best {
        match SETTING_COLUMNS.iter().position(|c| c == b) {
            Some(c) if c + 1 < SETTING_COLUMNS.len() => over.push(c),
            _ => {
                return Err(TrialsError::Output {
                    path: md.display().to_string(),
                    why: format!(
                        "cannot take the best over `{b}`: not a setting column (seed excluded)"
                    ),
                })
            }
        }
    }
    let shown = match over.is_empty() {
        true => groups.clone(),
        false => best_over(&groups, &over),
    };
    let line_cols: Vec<usize> = varying
        .iter()
        .copied()
        .filter(|c| !over.contains(c))
        .collect();
    let stem = md.with_extension("");
    let mut files = Vec::new();
    let figure = stem.file_name().map(|s| s.to_string_lossy().to_string());
    if !groups.is_empty() {
        files.extend(figures::render(&tail_figure(&shown, &line_cols), &stem)?);
    }
    let mut text = String::from("# Trials\n\n");
    if let Some(g) = groups.first() {
        let fixed: Vec<String> = (0..SETTING_COLUMNS.len() - 1)
            .filter(|c| !varying.contains(c) && !g.settings[*c].is_empty())
            .map(|c| format!("{} = {}", SETTING_COLUMNS[c], g.settings[c]))
            .collect();
        text += &format!("Fixed: {}.\n\n", fixed.join(", "));
    }
    text += "Tail error: the mean tracking error over k >= ticks/2, averaged over seeds, with the half-width of a 95 % Student-t interval.\n\n";
    if !over.is_empty() {
        let names: Vec<&str> = over.iter().map(|&c| SETTING_COLUMNS[c]).collect();
        text += &format!("## Best over {}\n\n", names.join(", "));
        text += &table(&shown, &varying);
        text += "\n## Every setting\n\n";
    }
    text += &table(&groups, &varying);
    if let Some(f) = figure {
        text += &format!("\n![tail error against exchanges per tick]({f}.svg)\n");
    }
    std::fs::write(md, text).map_err(|e| TrialsError::Output {
        path: md.display().to_string(),
        why: e.to_string(),
    })?;
    files.push(md.to_path_buf());
    Ok(files)
}

/// Tail error against exchanges per tick, one line per setting of the
/// varying columns other than `tau` (mean, and dashed lines at the 95 %
/// interval's ends).
fn tail_figure(groups: &[Group], varying: &[usize]) -> Lines {
    let tau = SETTING_COLUMNS.iter().position(|c| *c == "tau");
    let others: Vec<usize> = varying
        .iter()
        .copied()
        .filter(|c| Some(*c) != tau)
        .collect();
    // Per line: its name and (exchanges, mean, half-width) points.
    type Points = Vec<(f64, f64, f64)>;
    let mut lines: Vec<(String, Points)> = Vec::new();
    for g in groups {
        if !(g.tail_mean.mean.is_finite() && g.tail_mean.mean > 0.0) {
            continue;
        }
        let name = label(g, &others);
        let point = (
            g.exchanges_per_tick as f64,
            g.tail_mean.mean,
            g.tail_mean.half_width,
        );
        match lines.iter_mut().find(|(n, _)| *n == name) {
            Some((_, pts)) => pts.push(point),
            None => lines.push((name, vec![point])),
        }
    }
    let mut series = Vec::new();
    for (i, (name, mut pts)) in lines.into_iter().enumerate() {
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let c = figures::colour(i);
        let means: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.1)).collect();
        let mut dots = Series::line("", means.clone(), c);
        dots.markers = true;
        dots.legend = false;
        series.push(Series::line(name, means, c));
        series.push(dots);
        for sign in [-1.0, 1.0] {
            // An interval under 1 % of the mean would only thicken the line.
            let band: Vec<(f64, f64)> = pts
                .iter()
                .filter(|p| p.2.is_finite() && p.2 > 0.01 * p.1)
                .map(|p| (p.0, p.1 + sign * p.2))
                .filter(|p| p.1 > 0.0)
                .collect();
            if band.len() > 1 {
                let mut b = Series::line("", band, c);
                b.dashed = true;
                b.legend = false;
                series.push(b);
            }
        }
    }
    Lines {
        panels: vec![Panel {
            title: "tail tracking error (mean over seeds, dashed: 95 % interval)".into(),
            x_label: "neighbour exchanges per tick".into(),
            y_label: "tail tracking error".into(),
            log_x: false,
            log_y: true,
            series,
            note: None,
            legend_low: false,
        }],
        grid: (1, 1),
        size: (900, 560),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grid_expands_lists_into_their_product_with_seeds_innermost() {
        let g = Grid::parse(
            "scenario = \"robots\"\neps = 0.5\nq = [1, 2]\ntau = [1, 2]\nseeds = [0, 1, 2]\nticks = 50\n",
        )
        .unwrap();
        assert_eq!(g.trials.len(), 12);
        assert_eq!(g.varying, vec!["q".to_string(), "tau".to_string()]);
        let s: Vec<(usize, u32, u64)> = g
            .trials
            .iter()
            .map(|t| (t.settings.q, t.settings.tau, t.settings.seed))
            .collect();
        assert_eq!(&s[..4], &[(1, 1, 0), (1, 1, 1), (1, 1, 2), (1, 2, 0)]);
        assert_eq!(s[11], (2, 2, 2));
        assert!(g.trials.iter().all(|t| t.settings.eps == 0.5));
    }

    #[test]
    fn grid_tables_concatenate_over_the_common_keys() {
        let g = Grid::parse(
            "eps = 0.5\nseeds = [0, 1]\n[[grid]]\npredictor = \"dpca\"\ntau = [1, 2]\n[[grid]]\npredictor = \"newton:1\"\ntau = 1\n",
        )
        .unwrap();
        let s: Vec<(u32, u32)> = g
            .trials
            .iter()
            .map(|t| (t.settings.steps_per_tick(), t.settings.predictor.rounds()))
            .collect();
        assert_eq!(s, vec![(1, 0), (1, 0), (2, 0), (2, 0), (2, 1), (2, 1)]);
        assert!(g.trials.iter().all(|t| t.settings.eps == 0.5));
    }

    #[test]
    fn a_bad_point_is_named() {
        let e = Grid::parse("tau = [1, 0]\n").unwrap_err().to_string();
        assert!(e.contains("point 1") && e.contains("tau = 0"), "{e}");
        let e = Grid::parse("taus = [1]\n").unwrap_err().to_string();
        assert!(e.contains("unknown field `taus`"), "{e}");
        assert!(matches!(Grid::parse("q = []\n"), Err(TrialsError::Empty)));
        let e = Grid::parse("grid = []\n").unwrap_err().to_string();
        assert!(e.contains("`grid = []` has no grids"), "{e}");
        // The run policy is no column: a grid over it would give rows
        // that cannot be told apart.
        let e = Grid::parse("on_player_loss = [\"abort\", \"continue\"]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("`on_player_loss` is run policy"), "{e}");
    }

    #[test]
    fn a_huge_grid_is_refused_before_anything_is_made() {
        // 1000^3 = 10^9 points: refused at once by its count.
        let axis: Vec<String> = (1..=1000).map(|i| i.to_string()).collect();
        let axis = axis.join(", ");
        let text = format!("q = [{axis}]\ntau = [{axis}]\nseeds = [{axis}]\n");
        let e = Grid::parse(&text).unwrap_err().to_string();
        assert!(
            e.contains("1.000e9 points") && e.contains("over the limit of 1000000 trials"),
            "{e}"
        );
    }

    #[test]
    fn an_output_that_is_not_a_trials_file_is_left_as_it_is() {
        let dir = std::env::temp_dir().join(format!("nashtrack-notes-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("notes.txt");
        for text in ["my notes, no newline", "line one\nline two"] {
            std::fs::write(&out, text).unwrap();
            let g = Grid::parse("ticks = 5\n").unwrap();
            let e = run_grid(&g, &out, 1, &|_, _| {}, &AtomicBool::new(false))
                .unwrap_err()
                .to_string();
            assert!(e.contains("not a trials file (left as it is)"), "{e}");
            assert_eq!(std::fs::read_to_string(&out).unwrap(), text);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_interval_uses_student_t() {
        let e = Estimate::of(&[1.0, 2.0, 3.0]);
        assert_eq!(e.mean, 2.0);
        // sd = 1, n = 3: 4.303 / sqrt(3).
        assert!((e.half_width - 4.303 / 3f64.sqrt()).abs() < 1e-12);
        assert!(Estimate::of(&[1.0]).half_width.is_nan());
    }

    #[test]
    fn rows_round_trip_through_the_csv_and_a_rerun_skips_them() {
        let dir = std::env::temp_dir().join(format!("nashtrack-trials-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("t.csv");
        let _ = std::fs::remove_file(&out);
        let g =
            Grid::parse("tau = [1, 2]\nseeds = [0, 1]\nticks = 20\neps = 0.1\nq = 2\n").unwrap();
        let stop = AtomicBool::new(false);
        let first = run_grid(&g, &out, 2, &|_, _| {}, &stop).unwrap();
        assert_eq!((first.ran, first.skipped), (4, 0));
        // An interrupted write leaves half a line: it is dropped and redone.
        let mut text = std::fs::read_to_string(&out).unwrap();
        let cut = text.trim_end().rfind('\n').unwrap() + 1;
        text.truncate(cut + 10);
        std::fs::write(&out, &text).unwrap();
        let again = run_grid(&g, &out, 2, &|_, _| {}, &stop).unwrap();
        assert_eq!((again.ran, again.skipped), (1, 3));
        let rows = read_rows(&out).unwrap();
        assert_eq!(rows.len(), 4);
        let mut sorted = rows.clone();
        sorted.sort_by(|a, b| a.settings.cmp(&b.settings));
        let mut want = first.rows.clone();
        want.sort_by(|a, b| a.settings.cmp(&b.settings));
        for (a, b) in sorted.iter().zip(&want) {
            assert_eq!(a.settings, b.settings);
            assert_eq!(a.tail_mean.to_bits(), b.tail_mean.to_bits());
        }
        let groups = summarise(&rows);
        assert_eq!(groups.len(), 2);
        assert_eq!(groups.iter().map(|g| g.seeds).sum::<usize>(), 4);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
