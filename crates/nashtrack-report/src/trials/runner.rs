//! Running trials: one simulator run per point, on every core, into a
//! resumable CSV.

use super::*;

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
    /// `ok`, `blew up: ...`, or why the run ended early (e.g. a
    /// divergence).
    pub status: TrialStatus,
}

/// The settings columns of `s`, as text.
pub fn setting_cells(s: &Settings) -> Vec<String> {
    nashtrack_core::runfile::cells(s)
}

/// Runs one trial in the simulator. A run that fails (diverges) gives a
/// row with its status and non-finite errors, not an error; one that ran
/// to the end but blew up keeps its errors and says so in its status
/// ([`TrialStatus::BlewUp`]). The errors are the run summary's, as
/// `nashtrack sim` prints them ([`Summary`]).
pub fn run_trial(s: &Settings) -> TrialRow {
    match run_trial_until(s, &AtomicBool::new(false)) {
        Some(row) => row,
        None => unreachable!("a trial nothing stops ran to its end"),
    }
}

/// [`run_trial`], cancelled between two ticks once `stop` is raised:
/// `None` then (nothing of it is kept, so a resumed grid runs it again
/// from its start), however long the trial.
pub fn run_trial_until(s: &Settings, stop: &AtomicBool) -> Option<TrialRow> {
    let started = Instant::now();
    let mut summary = Summary::new(s.ticks);
    let mut cancelled = false;
    let outcome = s.validate().map_err(|e| e.to_string()).and_then(|spec| {
        let mut sim = Simulation::new(&spec).map_err(|e| e.to_string())?;
        let whole = sim
            .run_while(&mut |r: &Row, _: &Coordinator| summary.add(r), || {
                !stop.load(Ordering::Relaxed)
            })
            .map_err(|e| e.to_string())?;
        cancelled = !whole;
        Ok(())
    });
    if cancelled {
        return None;
    }
    let status = TrialStatus::of(outcome, &summary);
    let pick = |v: Option<f64>| match status.completed() {
        true => v.unwrap_or(f64::NAN),
        false => f64::NAN,
    };
    let (first, last) = (summary.first.as_ref(), summary.last.as_ref());
    let tail = summary.tail.mean_max();
    Some(TrialRow {
        settings: setting_cells(s),
        exchanges_per_tick: s.steps_per_tick(),
        initial_tracking: first.map_or(f64::NAN, |r| r.tracking_error),
        initial_consensus: first.map_or(f64::NAN, |r| r.consensus_error),
        tail_mean: pick(tail.map(|(mean, _)| mean)),
        tail_max: pick(tail.map(|(_, max)| max)),
        final_tracking: pick(last.map(|r| r.tracking_error)),
        final_consensus: pick(last.map(|r| r.consensus_error)),
        wall_s: started.elapsed().as_secs_f64(),
        status,
    })
}

impl TrialRow {
    pub(super) fn to_record(&self) -> Vec<String> {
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
        r.push(self.status.text().to_string());
        r
    }

    pub(super) fn from_record(rec: &csv::StringRecord) -> Result<TrialRow, String> {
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
            // By value for the numbers: a row written before in plain
            // decimal is the setting its value is (issue 38).
            settings: rec
                .iter()
                .take(n)
                .zip(SETTING_COLUMNS)
                .map(|(cell, name)| nashtrack_core::runfile::canonical_cell(name, cell))
                .collect(),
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
            status: TrialStatus::parse(&rec[n + 8]),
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
pub(super) fn open_output(path: &Path) -> Result<(File, Vec<TrialRow>), TrialsError> {
    let header: Vec<&str> = SETTING_COLUMNS
        .iter()
        .chain(RESULT_COLUMNS)
        .copied()
        .collect();
    let (file, has_rows) = open_csv(path, &header)?;
    let rows = match has_rows {
        true => read_rows(path)?,
        false => Vec::new(),
    };
    Ok((file, rows))
}

/// Opens the CSV `path` for appending rows under `header`: creates it with
/// the header, or checks that its first line is that header and drops a
/// last line cut short by an interruption. Says whether it holds any line
/// after the header. A file that is not such a CSV is refused as it is.
pub(super) fn open_csv(path: &Path, header: &[&str]) -> Result<(File, bool), TrialsError> {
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
    let expected = header.join(",");
    if text.is_empty() {
        writeln!(file, "{expected}").map_err(|e| bad(e.to_string()))?;
        return Ok((file, false));
    }
    // Recognised before anything is changed: a file that is not a trials
    // file is refused as it is, never cut.
    let first = text.lines().next().unwrap_or("");
    let first_len = first.len();
    if first.trim_end_matches('\r') != expected {
        let shown: String = first.chars().take(80).collect();
        return Err(bad(format!(
            "not a trials file (left as it is): its first line is `{shown}`, expected the header `{expected}`"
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
            writeln!(file, "{expected}").map_err(|e| bad(e.to_string()))?;
            return Ok((file, false));
        }
        text.truncate(keep);
    }
    Ok((file, text.len() > first_len + 1))
}

/// Calls `work` on every item on `threads` threads (no more than there
/// are items: any count is fine), handing the items out in order, and
/// `progress(done, total)` after each (and once at 0); once `stop` is
/// raised no more are started, nor any more threads. Results in input
/// order; `None` for an item not run (stopped, or its worker panicked).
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
    let stopped = || stop.is_some_and(|s| s.load(Ordering::Relaxed));
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, items.len().max(1)) {
            if stopped() {
                break;
            }
            scope.spawn(|| loop {
                if stopped() {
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
    /// Trials not run because `stop` was raised: those cancelled while
    /// under way and those never started.
    pub left: usize,
    /// The trials under way when `stop` was raised, cancelled between two
    /// ticks and not written (their indices in the grid, from 0, in
    /// order): a resumed run runs them again.
    pub cancelled: Vec<usize>,
    /// Every row in the output, in file order.
    pub rows: Vec<TrialRow>,
}

/// Runs every trial of `grid` not yet in `out` on `threads` threads,
/// appending each row to `out` as it finishes (so an interrupted run keeps
/// what it did). `progress(done, total)` is called after each trial; a
/// raised `stop` starts no more and cancels the trials under way between
/// two ticks (none of their rows is written: the file holds whole rows of
/// finished trials only, and a resumed run runs the cancelled ones again).
pub fn run_grid(
    grid: &Grid,
    out: &Path,
    threads: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
    stop: &AtomicBool,
) -> Result<Outcome, TrialsError> {
    let (file, existing) = open_output(out)?;
    let done: HashSet<Vec<String>> = existing.iter().map(|r| r.settings.clone()).collect();
    let todo: Vec<(usize, &Trial)> = grid
        .trials
        .iter()
        .enumerate()
        .filter(|(_, t)| !done.contains(&setting_cells(&t.settings)))
        .collect();
    let skipped = grid.trials.len() - todo.len();
    let sink = Mutex::new((file, Vec::<TrialRow>::new(), None::<std::io::Error>));
    let results = parallel(&todo, threads, Some(stop), progress, &|(_, t)| {
        let row = run_trial_until(&t.settings, stop)?;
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
        Some(())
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
        cancelled: cancelled(todo.iter().map(|(i, _)| *i), &results),
        rows,
    })
}

/// The items of `results` (those of `todo`, the indices in the grid) that
/// started and were cancelled: the worker returned `None`.
pub(super) fn cancelled<T>(
    todo: impl Iterator<Item = usize>,
    results: &[Option<Option<T>>],
) -> Vec<usize> {
    todo.zip(results)
        .filter(|(_, r)| matches!(r, Some(None)))
        .map(|(i, _)| i)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        /// Any thread count, up to `usize::MAX`, runs every item once, in
        /// order, on no more threads than there are items; with `stop`
        /// raised from the start, nothing is run and no thread started.
        #[test]
        fn any_thread_count_runs_every_item_on_at_most_one_thread_each(
            threads in proptest::prop_oneof![
                0usize..64,
                proptest::num::usize::ANY,
                proptest::strategy::Just(usize::MAX),
            ],
            n in 0usize..40,
        ) {
            let items: Vec<usize> = (0..n).collect();
            let used = Mutex::new(HashSet::new());
            let got = parallel(&items, threads, None, &|_, _| {}, &|&i| {
                used.lock().unwrap().insert(std::thread::current().id());
                i * 2
            });
            let want: Vec<Option<usize>> = (0..n).map(|i| Some(i * 2)).collect();
            proptest::prop_assert_eq!(got, want);
            proptest::prop_assert!(used.lock().unwrap().len() <= threads.clamp(1, n.max(1)));
            let stop = AtomicBool::new(true);
            let ran = AtomicUsize::new(0);
            let got = parallel(&items, threads, Some(&stop), &|_, _| {}, &|_| {
                ran.fetch_add(1, Ordering::Relaxed);
            });
            proptest::prop_assert!(got.iter().all(Option::is_none));
            proptest::prop_assert_eq!(ran.load(Ordering::Relaxed), 0);
        }
    }

    /// A trial whose error grows a thousand-fold ran to the end but is
    /// no `ok` trial: its status says it blew up and keeps its errors,
    /// and it reads back from its CSV cell as such.
    #[test]
    fn a_blown_up_trial_is_not_ok() {
        let mut s = Settings::paper();
        s.alpha = 1.0;
        s.ticks = 40;
        let row = run_trial(&s);
        assert!(
            !row.status.is_ok() && row.status.completed(),
            "{:?}",
            row.status
        );
        assert!(row
            .status
            .text()
            .starts_with("blew up: the tracking error grew from"));
        assert!(row.final_tracking > 1e3 * row.initial_tracking, "{row:?}");
        let cells = row.to_record();
        let back = TrialStatus::parse(&cells[cells.len() - 1]);
        assert_eq!(back, row.status);
        s.alpha = 0.1;
        assert_eq!(run_trial(&s).status, TrialStatus::Ok);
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
