//! Where every run's rows go: the trace file, the progress bar and the
//! summary printed at the end.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;
use indicatif::ProgressBar;
use nashtrack_core::observe::TailError;
use nashtrack_core::Row;
use nashtrack_sim::trace::{Columns, TraceWriter};

use crate::progress;

/// Takes each row of a run; `finish` reports the first write error.
pub struct TraceSink {
    /// `None` when no trace was asked for.
    path: Option<PathBuf>,
    /// `None` for the null device, or no trace: nothing is formatted.
    trace: Option<TraceWriter<BufWriter<File>>>,
    bar: ProgressBar,
    summary: Summary,
    io_error: Option<std::io::Error>,
}

impl TraceSink {
    /// A trace for the run of `spec` at `path` (none without one): a
    /// `violation` column for a constrained game, the strategies' columns
    /// when asked.
    pub fn create(
        path: Option<&Path>,
        spec: &nashtrack_core::RunSpec,
        strategies: bool,
        what: &str,
    ) -> anyhow::Result<Self> {
        let ticks = spec.settings().ticks;
        if strategies {
            spec.check_trace_strategies()?;
        }
        let columns = Columns {
            violation: spec.has_violation(),
            strategies: strategies.then(|| spec.game().shape()),
            inputs: spec.game().input_names(),
        };
        let trace = match path {
            Some(path) if !is_null_device(path) => {
                let file = File::create(path)
                    .with_context(|| format!("cannot create trace {}", path.display()))?;
                Some(TraceWriter::with_columns(BufWriter::new(file), columns)?)
            }
            _ => None,
        };
        Ok(TraceSink {
            path: path.map(Path::to_path_buf),
            trace,
            bar: progress::ticks(ticks, what),
            summary: Summary::new(ticks),
            io_error: None,
        })
    }

    pub fn row(&mut self, r: &Row) {
        // Every 64 ticks, whichever rows `--report-every` writes.
        if r.k >= self.bar.position() + 64 || r.k == 0 {
            self.bar.set_position(r.k);
        }
        // A tick `--report-every` leaves out has no row.
        if !r.written {
            return;
        }
        self.summary.add(r);
        if let (None, Some(trace)) = (&self.io_error, &mut self.trace) {
            if let Err(e) = trace.write(r) {
                self.io_error = Some(e);
            }
        }
    }

    /// Flushes the trace and returns the summary.
    pub fn finish(self) -> anyhow::Result<Summary> {
        self.bar.finish_and_clear();
        let path = self.path.unwrap_or_default();
        let context = || format!("cannot write trace {}", path.display());
        if let Some(e) = self.io_error {
            return Err(e).with_context(context);
        }
        if let Some(trace) = self.trace {
            trace
                .finish()
                .and_then(|mut w| w.flush())
                .with_context(context)?;
        }
        Ok(self.summary)
    }
}

/// The summary's line saying where the trace went.
pub fn print_trace(out: Option<&Path>) {
    match out {
        Some(p) => println!("trace                {}", p.display()),
        None => println!("trace                none written (--out FILE writes one)"),
    }
}

/// Whether `path` is the null device (`/dev/null`, or a link to it): a
/// trace sent there is not formatted at all, so `--out /dev/null` costs a
/// run nothing (docs/benchmarks.md).
#[cfg(unix)]
fn is_null_device(path: &Path) -> bool {
    use std::os::unix::fs::{FileTypeExt, MetadataExt};
    let rdev = |p: &Path| {
        std::fs::metadata(p)
            .ok()
            .filter(|m| m.file_type().is_char_device())
            .map(|m| m.rdev())
    };
    rdev(path).is_some_and(|d| Some(d) == rdev(Path::new("/dev/null")))
}

#[cfg(not(unix))]
fn is_null_device(_: &Path) -> bool {
    false
}

/// Summary statistics of a trace, printed at the end of every run.
#[derive(Debug, Default)]
pub struct Summary {
    pub rows: u64,
    pub first: Option<Row>,
    pub last: Option<Row>,
    /// The tracking error over the last half of the run.
    pub tail: TailError,
}

impl Summary {
    pub fn new(ticks: u64) -> Self {
        Summary {
            tail: TailError::new(ticks),
            ..Default::default()
        }
    }

    pub fn add(&mut self, r: &Row) {
        self.rows += 1;
        if self.first.is_none() {
            self.first = Some(r.clone());
        }
        self.last = Some(r.clone());
        self.tail.add(r.k, r.tracking_error);
    }

    /// Whether the run's error blew up: the estimates stayed finite (a
    /// non-finite one ends the run as a divergence) but the final tracking
    /// error is a thousand times the initial one or more (with an initial
    /// error of less than 1 counted as 1), or overflowed. Runs that track
    /// end far below their initial error.
    pub fn blew_up(&self) -> Option<String> {
        let (first, last) = (self.first.as_ref()?, self.last.as_ref()?);
        let (a, b) = (first.tracking_error, last.tracking_error);
        (a.is_finite() && (b.is_nan() || b > 1e3 * a.max(1.0))).then(|| {
            format!(
                "the tracking error grew from {a:.3e} to {b:.3e}: the estimates diverge; the step sizes are probably too large (`nashtrack theory` gives Lemma 3's ranges)"
            )
        })
    }

    pub fn print(&self) {
        if let Some(l) = &self.last {
            // The last row is the last tick's, whatever `--report-every`.
            println!("ticks run            {}", l.k);
            if self.rows != l.k + 1 {
                println!("rows written         {} (--report-every)", self.rows);
            }
            if let Some(f) = &self.first {
                println!(
                    "initial tracking err {:.6e}, consensus err {:.6e}",
                    f.tracking_error, f.consensus_error
                );
            }
            println!(
                "final tracking error {:.6e} (t = {})",
                l.tracking_error, l.t
            );
            println!("final consensus err. {:.6e}", l.consensus_error);
            match self.tail.mean_max() {
                None => println!(
                    "tracking error over k >= {}: n/a (the run ended at k = {})",
                    self.tail.from(),
                    l.k
                ),
                Some((mean, max)) => println!(
                    "tracking error over k >= {}: mean {mean:.6e}, max {max:.6e}",
                    self.tail.from()
                ),
            }
        }
        if let Some(why) = self.blew_up() {
            println!("warning              {why}");
        }
    }
}

/// The machine-readable outcome of a run (`--summary-json`).
#[derive(Debug, Default, serde::Serialize)]
pub struct RunReport {
    /// `sim` or `launch`.
    pub driver: &'static str,
    /// Rows written, tick 0 included.
    pub rows: u64,
    pub initial_tracking_error: Option<f64>,
    pub final_tracking_error: Option<f64>,
    pub final_consensus_error: Option<f64>,
    /// Mean and maximum tracking error over `k >= ticks / 2`.
    pub tail_mean_tracking_error: Option<f64>,
    pub tail_max_tracking_error: Option<f64>,
    pub wall_seconds: f64,
    pub startup_seconds: f64,
    /// Messages the coordinator dropped, by reason.
    pub dropped_coordinator: std::collections::BTreeMap<String, u64>,
    /// Messages each player dropped, by reason, in id order.
    pub dropped_players: Vec<std::collections::BTreeMap<String, u64>>,
    pub degraded_ticks: Vec<u64>,
    pub absences: Vec<AbsenceReport>,
    pub missed_deadlines: Vec<u64>,
    /// Times a tick was sent again because its reports were overdue
    /// (docs/protocol.md, "Repeats"; `launch` only).
    pub repeated_ticks: u64,
    /// Hostile inputs refused by reason (`sim --adversary`).
    pub adversary_refused: std::collections::BTreeMap<String, u64>,
    /// Why the run ended early, if it did.
    pub failure: Option<String>,
}

#[derive(Debug, serde::Serialize)]
pub struct AbsenceReport {
    pub player: u32,
    pub lost_at: u64,
    pub rejoined_at: Option<u64>,
}

impl From<&nashtrack_core::Absence> for AbsenceReport {
    fn from(a: &nashtrack_core::Absence) -> Self {
        AbsenceReport {
            player: a.player.0,
            lost_at: a.lost_at,
            rejoined_at: a.rejoined_at,
        }
    }
}

/// The degraded ticks and who was lost when, as every driver prints them
/// (nothing when the run had no fault).
pub fn print_faults(degraded: &[u64], absences: &[nashtrack_core::Absence]) {
    if degraded.is_empty() && absences.is_empty() {
        return;
    }
    println!(
        "degraded ticks       {} {}",
        degraded.len(),
        tick_ranges(degraded)
    );
    for ab in absences {
        match ab.rejoined_at {
            Some(k) => println!(
                "{} lost at tick {}, rejoined at tick {k}",
                ab.player, ab.lost_at
            ),
            None => println!(
                "{} lost at tick {}, did not come back",
                ab.player, ab.lost_at
            ),
        }
    }
}

/// The players' drop totals as the summary prints them: each player's in
/// a run of up to 20, and past that how many players dropped anything and
/// the most any one did (`--summary-json` has every player's).
pub fn per_player(totals: &[u64]) -> String {
    if totals.len() <= 20 {
        return format!(" per player {totals:?}");
    }
    let dropping = totals.iter().filter(|&&d| d > 0).count();
    // The most, and the first player with it.
    let mut most: Option<(usize, u64)> = None;
    for (i, &d) in totals.iter().enumerate() {
        if d > most.map_or(0, |(_, m)| m) {
            most = Some((i, d));
        }
    }
    match most {
        None => format!(" (none of {} players)", totals.len()),
        Some((i, d)) => format!(
            " on {dropping} of {} players, at most {d} (player {i}; --summary-json has each)",
            totals.len()
        ),
    }
}

/// `[3..=7, 12]`: sorted ticks as ranges.
pub fn tick_ranges(ticks: &[u64]) -> String {
    format!(
        "[{}]",
        nashtrack_core::ids::ranges(ticks.iter().copied(), ", ")
    )
}

impl RunReport {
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

    /// Writes the report to `path`, if one was asked for.
    pub fn write(&self, path: Option<&Path>) -> anyhow::Result<()> {
        let Some(path) = path else { return Ok(()) };
        let text = serde_json::to_string_pretty(self).context("cannot encode the summary")?;
        std::fs::write(path, text + "\n")
            .with_context(|| format!("cannot write summary {}", path.display()))
    }
}

#[cfg(all(test, unix))]
mod tests {
    use super::{is_null_device, Summary};
    use nashtrack_core::Row;
    use std::path::Path;

    fn row(k: u64, e: f64) -> Row {
        Row {
            k,
            t: k as f64,
            tracking_error: e,
            consensus_error: 0.0,
            violation: None,
            strategies: None,
            inputs: None,
            written: true,
        }
    }

    /// A run whose error grows a thousand-fold, or overflows, is called
    /// out; one that tracks, or starts at the equilibrium and stays near
    /// it, is not.
    #[test]
    fn a_run_whose_error_blows_up_is_warned_about() {
        let summary = |errors: &[f64]| {
            let mut s = Summary::new(errors.len() as u64);
            for (k, e) in errors.iter().enumerate() {
                s.add(&row(k as u64, *e));
            }
            s.blew_up()
        };
        assert_eq!(summary(&[63.7, 1.0, 0.01]), None);
        assert_eq!(summary(&[0.0, 0.5, 900.0]), None);
        assert_eq!(summary(&[63.7, 1e3, 63.7e3]), None);
        let said = summary(&[63.7, 1e30, 1.3e72]).unwrap();
        assert!(
            said.starts_with("the tracking error grew from 6.370e1 to 1.300e72"),
            "{said}"
        );
        assert!(summary(&[63.7, f64::INFINITY]).is_some());
        assert!(summary(&[0.0, 1001.0]).is_some());
    }

    #[test]
    fn only_the_null_device_is_taken_for_it() {
        assert!(is_null_device(Path::new("/dev/null")));
        // Another character device, a file, a folder, nothing at all.
        assert!(!is_null_device(Path::new("/dev/zero")));
        let dir = std::env::temp_dir().join(format!("nashtrack-null-{}", std::process::id()));
        // A folder a failed earlier run of the same pid left.
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("trace.csv");
        std::fs::write(&file, "k\n").unwrap();
        assert!(!is_null_device(&file));
        assert!(!is_null_device(&dir));
        assert!(!is_null_device(&dir.join("missing.csv")));
        // A link to it is the device.
        let link = dir.join("null");
        std::os::unix::fs::symlink("/dev/null", &link).unwrap();
        assert!(is_null_device(&link));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[cfg(test)]
mod summary_tests {
    use super::per_player;

    #[test]
    fn the_drop_summary_lists_a_few_players_and_sums_up_many() {
        assert_eq!(per_player(&[0, 2, 1]), " per player [0, 2, 1]");
        let mut many = vec![0; 5000];
        many[7] = 6;
        many[4000] = 6;
        many[12] = 5;
        assert_eq!(
            per_player(&many),
            " on 3 of 5000 players, at most 6 (player 7; --summary-json has each)"
        );
        assert_eq!(per_player(&[0; 21]), " (none of 21 players)");
    }
}
