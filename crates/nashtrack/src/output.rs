//! Where every run's rows go: the trace file, the progress bar and the
//! summary printed at the end.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;
use indicatif::ProgressBar;
pub use nashtrack_core::outcome::{AbsenceReport, RunReport, Summary};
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

    /// Closes the trace of a run stopped in the middle of a tick (its
    /// rows are whole: this runs under the lock they are written under)
    /// and says what [`interrupted`] says.
    pub fn interrupted(&mut self, out: Option<&Path>) -> String {
        self.bar.finish_and_clear();
        let said = interrupted(out, self.summary.last.as_ref().map(|r| r.k));
        match self.trace.take().map(TraceWriter::finish) {
            Some(Err(e)) => format!("{said}; cannot write it: {e}"),
            _ => said,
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

/// What an interrupted run says: where its trace is and the last tick it
/// holds (`last`).
pub fn interrupted(out: Option<&Path>, last: Option<u64>) -> String {
    let rows = match last {
        Some(k) => format!("its rows up to tick {k}"),
        None => "no row".into(),
    };
    match out {
        Some(out) => format!("interrupted: the trace {} holds {rows}", out.display()),
        None => format!("interrupted: the run has {rows}"),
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

/// Prints the summary's lines ([`Summary::lines`]: the same for every
/// driver, the blow-up warning included).
pub fn print_summary(s: &Summary) {
    for line in s.lines() {
        println!("{line}");
    }
}

/// Writes `report` to `path`, if one was asked for.
pub fn write_report(report: &RunReport, path: Option<&Path>) -> anyhow::Result<()> {
    let Some(path) = path else { return Ok(()) };
    let text = serde_json::to_string_pretty(report).context("cannot encode the summary")?;
    std::fs::write(path, text + "\n")
        .with_context(|| format!("cannot write summary {}", path.display()))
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

#[cfg(all(test, unix))]
mod tests {
    use super::is_null_device;
    use std::path::Path;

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
