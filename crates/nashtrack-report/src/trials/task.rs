//! Trials on an executor (Python's `nashtrack.trials(executor=...)`): each
//! run as a task that carries everything it needs, so that a worker on
//! another machine runs it without the grid's files, and the calling
//! process appends the rows as they come back.
//!
//! A task is TOML text: the run's whole run file (`[run]`, every field of
//! its settings) and the text of every file it reads, by the path the
//! run file names (`[files]`: its game file and its recording). A worker
//! reads nothing else.

use super::*;

/// A run of the grid not yet in the output, as a task.
#[derive(Clone, Debug)]
pub struct Task {
    /// The task's text, for [`run_task`].
    pub text: String,
    /// The settings columns its row must have.
    pub cells: Vec<String>,
}

/// The task of one run.
pub fn task_of(s: &Settings) -> Result<String, TrialsError> {
    let bad = |why: String| TrialsError::Toml(format!("cannot make a task of a run: {why}"));
    let run = toml::Value::try_from(RunFile::of(s)).map_err(|e| bad(e.to_string()))?;
    let mut files = toml::Table::new();
    if let Some(g) = &s.game {
        files.insert(g.path.clone(), toml::Value::String(g.text.clone()));
        if let Some(nashtrack_core::settings::InputsText::Recording { path, text }) =
            g.inputs.as_deref()
        {
            files.insert(path.clone(), toml::Value::String(text.clone()));
        }
    }
    let mut task = toml::Table::new();
    task.insert("run".into(), run);
    task.insert("files".into(), toml::Value::Table(files));
    toml::to_string(&task).map_err(|e| bad(e.to_string()))
}

/// The settings a task carries, validated as a grid's point is.
pub fn task_settings(text: &str) -> Result<Settings, TrialsError> {
    let bad = |why: String| TrialsError::Toml(format!("not a trials task: {why}"));
    let mut task: toml::Table = text.parse().map_err(|e| bad(format!("{e}")))?;
    let files = match task.remove("files") {
        Some(toml::Value::Table(t)) => t,
        _ => return Err(bad("no [files] table".into())),
    };
    let run: RunFile = match task.remove("run") {
        Some(v @ toml::Value::Table(_)) => v
            .try_into()
            .map_err(|e: toml::de::Error| bad(e.message().to_string()))?,
        _ => return Err(bad("no [run] table".into())),
    };
    if let Some(k) = task.keys().next() {
        return Err(bad(format!("unknown key `{k}`")));
    }
    let read = |p: &str| match files.get(p) {
        Some(toml::Value::String(s)) => Ok(s.clone()),
        _ => Err("not carried by the task".to_string()),
    };
    let s = run.settings_with(&read).map_err(|e| bad(e.to_string()))?;
    s.validate().map_err(|e| bad(e.to_string()))?;
    Ok(s)
}

/// Runs a task (on a worker): its row as one CSV line.
pub fn run_task(text: &str) -> Result<String, TrialsError> {
    let s = task_settings(text)?;
    Ok(record_line(&run_trial(&s).to_record()))
}

/// One CSV record, with its line end.
pub(super) fn record_line(record: &[String]) -> String {
    let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
    let _ = w.write_record(record);
    String::from_utf8(w.into_inner().unwrap_or_default()).unwrap_or_default()
}

/// Opens `out` as [`run_grid`] does (created with its header, a last line
/// cut short dropped, a file that is not a trials file refused as it is)
/// and returns the grid's runs it does not hold, as tasks, in the grid's
/// order, and how many it holds.
pub fn plan(grid: &Grid, out: &Path) -> Result<(Vec<Task>, usize), TrialsError> {
    let (_, existing) = runner::open_output(out)?;
    let done: HashSet<Vec<String>> = existing.into_iter().map(|r| r.settings).collect();
    let mut tasks = Vec::new();
    for t in &grid.trials {
        let cells = setting_cells(&t.settings);
        if !done.contains(&cells) {
            tasks.push(Task {
                text: task_of(&t.settings)?,
                cells,
            });
        }
    }
    let skipped = grid.trials.len() - tasks.len();
    Ok((tasks, skipped))
}

/// Appends a row that came back from a worker to `out`, after checking
/// that it is one trials row with the settings columns `cells`.
pub fn append_row(out: &Path, cells: &[String], line: &str) -> Result<(), TrialsError> {
    let bad = |why: String| TrialsError::Output {
        path: out.display().to_string(),
        why,
    };
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_reader(line.as_bytes());
    let records: Vec<csv::StringRecord> = r
        .records()
        .collect::<Result<_, _>>()
        .map_err(|e| bad(format!("a row from a worker is not CSV: {e}")))?;
    let [rec] = records.as_slice() else {
        return Err(bad(format!(
            "a worker returned {} rows for one run",
            records.len()
        )));
    };
    let row = TrialRow::from_record(rec).map_err(|e| bad(format!("a row from a worker: {e}")))?;
    if row.settings != cells {
        return Err(bad("a worker returned the row of another run".into()));
    }
    let mut file = OpenOptions::new()
        .append(true)
        .open(out)
        .map_err(|e| bad(format!("cannot open: {e}")))?;
    file.write_all(record_line(&row.to_record()).as_bytes())
        .map_err(|e| bad(format!("cannot write: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
    }

    #[test]
    fn a_task_gives_the_runs_own_settings_and_row_without_any_file() {
        // Read from the repository's root, where the grid's paths point;
        // the tasks are then run with the files out of reach (paths that
        // resolve nowhere from the crate's folder are still carried).
        let game = root().join("examples/games/robots-targets.toml");
        let inputs = root().join("examples/inputs/robots-targets.csv");
        let text = format!(
            "game = {:?}\ninputs = {:?}\nticks = 20\neps = 0.05\nseeds = [0, 1]\npredictor = [\"dpca\", \"none\"]\n",
            game.display().to_string(),
            inputs.display().to_string()
        );
        let grid = Grid::parse(&text).unwrap();
        let paper = Grid::parse("scenario = \"cournot\"\nticks = 10\nq = [1, 3]\n").unwrap();
        for t in grid.trials.iter().chain(&paper.trials) {
            let task = task_of(&t.settings).unwrap();
            assert_eq!(task_settings(&task).unwrap(), t.settings);
            let line = run_task(&task).unwrap();
            let want = run_trial(&t.settings);
            let got = TrialRow::from_record(
                &csv::ReaderBuilder::new()
                    .has_headers(false)
                    .from_reader(line.as_bytes())
                    .records()
                    .next()
                    .unwrap()
                    .unwrap(),
            )
            .unwrap();
            assert_eq!(got.settings, want.settings);
            assert_eq!(got.tail_mean.to_bits(), want.tail_mean.to_bits());
            assert_eq!(
                got.final_consensus.to_bits(),
                want.final_consensus.to_bits()
            );
        }
        // A task without its game's text cannot reach the file.
        let task = task_of(&grid.trials[0].settings).unwrap();
        let stripped: toml::Table = {
            let mut t: toml::Table = task.parse().unwrap();
            t.insert("files".into(), toml::Value::Table(toml::Table::new()));
            t
        };
        let e = task_settings(&toml::to_string(&stripped).unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("not carried by the task"), "{e}");
        assert!(task_settings("run = 1\n").is_err());
    }

    #[test]
    fn rows_from_workers_are_checked_before_they_are_appended() {
        let dir = std::env::temp_dir().join(format!("nashtrack-task-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("t.csv");
        let _ = std::fs::remove_file(&out);
        let grid = Grid::parse("ticks = 5\nseeds = [0, 1, 2]\n").unwrap();
        let (tasks, skipped) = plan(&grid, &out).unwrap();
        assert_eq!((tasks.len(), skipped), (3, 0));
        let line = run_task(&tasks[1].text).unwrap();
        for (cells, text, needle) in [
            (&tasks[0].cells, line.as_str(), "the row of another run"),
            (&tasks[1].cells, "1,2\n", "fields"),
            (&tasks[1].cells, "", "0 rows"),
        ] {
            let e = append_row(&out, cells, text).unwrap_err().to_string();
            assert!(e.contains(needle), "{e}");
        }
        append_row(&out, &tasks[1].cells, &line).unwrap();
        let (again, skipped) = plan(&grid, &out).unwrap();
        assert_eq!((again.len(), skipped), (2, 1));
        assert_eq!(read_rows(&out).unwrap().len(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
