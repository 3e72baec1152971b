//! Shards of a grid, for job arrays (`trials --shard K/N`): the K-th of N
//! disjoint slices of a grid's runs, each row written with its place in
//! the grid and the grid's fingerprint, so that [`merge`](super::merge)
//! can tell the pieces of one grid from those of another.
//!
//! A shard file is a trials CSV with [`SHARD_COLUMNS`] after the trials
//! columns. Run `i` of the grid (its position in the expansion, from 0)
//! belongs to shard `i mod N + 1`: the assignment depends on the grid
//! alone, never on the threads or the machine, and the shards' sizes
//! differ by one at most. `K` runs from 1 to N, as Slurm's array indices
//! do (`--array=1-N`).

use super::*;

/// The columns of a shard file after the trials columns: the run's
/// position in the grid (from 0), the grid's number of runs, the shard
/// (`K/N`) and the grid's fingerprint ([`grid_fingerprint`]).
pub const SHARD_COLUMNS: &[&str] = &["trial", "grid_trials", "shard", "grid_fingerprint"];

/// What the fingerprint counts as the program: its name and version.
pub const PROGRAM: &str = concat!("nashtrack ", env!("CARGO_PKG_VERSION"));

/// The K-th of N slices of a grid, `1 <= K <= N`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    k: usize,
    n: usize,
}

impl Shard {
    /// Shard `k` of `n`: `1 <= k <= n <= MAX_TRIALS`.
    pub fn new(k: usize, n: usize) -> Result<Shard, String> {
        if n == 0 || n > MAX_TRIALS {
            return Err(format!(
                "the number of shards must be 1 to {MAX_TRIALS}, got {k}/{n}"
            ));
        }
        if k == 0 {
            return Err(format!(
                "shards are numbered from 1 to N, as Slurm's --array=1-{n} is: give 1/{n} to {n}/{n}, not 0/{n}"
            ));
        }
        if k > n {
            return Err(format!(
                "shard {k}/{n} does not exist: shards are numbered from 1 to {n}"
            ));
        }
        Ok(Shard { k, n })
    }

    /// Reads `K/N`.
    pub fn parse(text: &str) -> Result<Shard, String> {
        let (k, n) = text
            .split_once('/')
            .ok_or_else(|| format!("`{text}` is not K/N (e.g. 2/16)"))?;
        let num = |s: &str| {
            s.trim()
                .parse::<usize>()
                .map_err(|_| format!("`{text}` is not K/N with whole numbers (e.g. 2/16)"))
        };
        Shard::new(num(k)?, num(n)?)
    }

    /// The shard number, from 1.
    pub fn k(&self) -> usize {
        self.k
    }

    /// How many shards there are.
    pub fn n(&self) -> usize {
        self.n
    }

    /// The shard of `n` that run `trial` of a grid belongs to.
    pub fn of(trial: usize, n: usize) -> Shard {
        Shard {
            k: trial % n + 1,
            n,
        }
    }

    /// Whether run `trial` of the grid belongs to this shard.
    pub fn holds(&self, trial: usize) -> bool {
        trial % self.n + 1 == self.k
    }

    /// The runs of a grid of `total` that this shard holds, in order.
    pub fn trials(&self, total: usize) -> impl Iterator<Item = usize> {
        (self.k - 1..total).step_by(self.n)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

/// FNV-1a over 64 bits: the same on every platform.
struct Fnv(u64);

impl Fnv {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

/// The grid's fingerprint, 16 hex digits: a hash of the program
/// ([`PROGRAM`]) and of every run of the expanded grid in order, by its
/// settings columns and the text of its game file and recording (the
/// columns name them by path; a grid holds no run policy, whose defaults
/// come with the program). Two grid files that expand to the same runs
/// share it; a changed value, game file, recording or program version
/// changes it.
pub fn grid_fingerprint(grid: &Grid) -> String {
    use nashtrack_core::settings::InputsText;
    let mut h = Fnv(0xcbf2_9ce4_8422_2325);
    h.write(b"nashtrack trials grid\n");
    h.write(PROGRAM.as_bytes());
    h.write(b"\n");
    for t in &grid.trials {
        for c in setting_cells(&t.settings) {
            h.write(c.as_bytes());
            h.write(b"\x1f");
        }
        if let Some(g) = &t.settings.game {
            // Lengths first, so that no text can pass for another's end.
            h.write(&(g.text.len() as u64).to_le_bytes());
            h.write(g.text.as_bytes());
            match g.inputs.as_deref() {
                None => h.write(b"-"),
                Some(InputsText::Live) => h.write(b"live"),
                Some(InputsText::Recording { text, .. }) => {
                    h.write(&(text.len() as u64).to_le_bytes());
                    h.write(text.as_bytes());
                }
            }
        }
        h.write(b"\n");
    }
    format!("{:016x}", h.0)
}

/// The header of a shard file.
pub fn shard_header() -> Vec<&'static str> {
    SETTING_COLUMNS
        .iter()
        .chain(RESULT_COLUMNS)
        .chain(SHARD_COLUMNS)
        .copied()
        .collect()
}

/// A row of a shard file: the run's row and where it belongs.
#[derive(Clone, Debug, PartialEq)]
pub struct ShardRow {
    /// The run's row, as a trials file holds it.
    pub row: TrialRow,
    /// The run's position in the grid, from 0.
    pub trial: usize,
    /// How many runs the grid has.
    pub grid_trials: usize,
    /// The shard the row was run in.
    pub shard: Shard,
    /// The grid's fingerprint.
    pub grid_fingerprint: String,
    /// Its line in the file (the header is line 1).
    pub line: u64,
}

impl ShardRow {
    fn to_record(&self) -> Vec<String> {
        let mut r = self.row.to_record();
        r.push(self.trial.to_string());
        r.push(self.grid_trials.to_string());
        r.push(self.shard.to_string());
        r.push(self.grid_fingerprint.clone());
        r
    }

    fn from_record(rec: &csv::StringRecord) -> Result<ShardRow, String> {
        let n = SETTING_COLUMNS.len() + RESULT_COLUMNS.len();
        if rec.len() != n + SHARD_COLUMNS.len() {
            return Err(format!(
                "a row has {} fields, not {}",
                rec.len(),
                n + SHARD_COLUMNS.len()
            ));
        }
        let row = TrialRow::from_record(&rec.iter().take(n).collect())?;
        let count = |i: usize| {
            rec[i]
                .parse::<usize>()
                .map_err(|_| format!("`{}` in `{}` is not a count", &rec[i], SHARD_COLUMNS[i - n]))
        };
        let (trial, grid_trials) = (count(n)?, count(n + 1)?);
        let shard = Shard::parse(&rec[n + 2]).map_err(|e| format!("`shard`: {e}"))?;
        let fp = rec[n + 3].to_string();
        if fp.len() != 16 || !fp.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(format!("`{fp}` is not a grid fingerprint (16 hex digits)"));
        }
        // Checked before anything is sized by it.
        if grid_trials > MAX_TRIALS {
            return Err(format!(
                "a grid of {grid_trials} runs: more than the {MAX_TRIALS} a grid may hold"
            ));
        }
        if trial >= grid_trials {
            return Err(format!(
                "trial {trial} is beyond the grid's {grid_trials} runs"
            ));
        }
        if !shard.holds(trial) {
            return Err(format!(
                "trial {trial} belongs to shard {}, not to {shard}",
                Shard::of(trial, shard.n)
            ));
        }
        Ok(ShardRow {
            row,
            trial,
            grid_trials,
            shard,
            grid_fingerprint: fp,
            line: rec.position().map_or(0, |p| p.line()),
        })
    }
}

/// Reads a shard file: its rows, each checked on its own (a count in
/// range, a run in the shard it names). The error names the file and the
/// line.
pub fn read_shard_rows(path: &Path) -> Result<Vec<ShardRow>, TrialsError> {
    let bad = |why: String| TrialsError::Output {
        path: path.display().to_string(),
        why,
    };
    let limit = nashtrack_sim::files::MAX_TRACE_BYTES;
    let len = std::fs::metadata(path)
        .map_err(|e| bad(format!("cannot read it: {e}")))?
        .len();
    if len > limit {
        return Err(bad(format!(
            "it is larger than {limit} bytes, the limit for a trials file"
        )));
    }
    let mut r = csv::Reader::from_path(path).map_err(|e| bad(format!("cannot read it: {e}")))?;
    let header: Vec<String> = r
        .headers()
        .map_err(|e| bad(e.to_string()))?
        .iter()
        .map(str::to_string)
        .collect();
    let plain: Vec<&str> = SETTING_COLUMNS
        .iter()
        .chain(RESULT_COLUMNS)
        .copied()
        .collect();
    if header == plain {
        return Err(bad(
            "a trials file without the shard columns (not written by `trials --shard K/N`)".into(),
        ));
    }
    if header != shard_header() {
        let shown: String = header.join(",").chars().take(80).collect();
        return Err(bad(format!(
            "not a shard file: its header is `{shown}`, expected the trials columns then `{}`",
            SHARD_COLUMNS.join(",")
        )));
    }
    let mut rows = Vec::new();
    for rec in r.records() {
        let rec = rec.map_err(|e| bad(e.to_string()))?;
        let line = rec.position().map_or(0, |p| p.line());
        rows.push(ShardRow::from_record(&rec).map_err(|e| bad(format!("line {line}: {e}")))?);
    }
    Ok(rows)
}

/// Runs the runs of `grid` (whose fingerprint is `fingerprint`, from
/// [`grid_fingerprint`]) in `shard` not yet in `out` on `threads`
/// threads, appending each row to `out` as it finishes, as [`run_grid`]
/// does (so an interrupted shard resumes). A row already in `out` from
/// another shard or another grid is refused, naming its line, and the
/// file is left as it is. The outcome's rows are the shard's, in the
/// grid's order.
pub fn run_shard(
    grid: &Grid,
    fingerprint: &str,
    shard: Shard,
    out: &Path,
    threads: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
    stop: &AtomicBool,
) -> Result<Outcome, TrialsError> {
    let bad = |why: String| TrialsError::Output {
        path: out.display().to_string(),
        why,
    };
    let total = grid.trials.len();
    // Named as what it is when it is a trials file of an unsharded run.
    let plain: Vec<&str> = SETTING_COLUMNS
        .iter()
        .chain(RESULT_COLUMNS)
        .copied()
        .collect();
    if first_line(out).is_some_and(|l| l == plain.join(",")) {
        return Err(bad(
            "a trials file of an unsharded run (left as it is): give --shard another --out".into(),
        ));
    }
    let (file, has_rows) = runner::open_csv(out, &shard_header())?;
    let existing = match has_rows {
        true => read_shard_rows(out)?,
        false => Vec::new(),
    };
    let mut done: Vec<Option<TrialRow>> = vec![None; total];
    for r in existing {
        let at = format!("line {}", r.line);
        if r.grid_fingerprint != fingerprint || r.grid_trials != total {
            return Err(bad(format!(
                "{at}: made from another grid (fingerprint {}, {} runs; this grid's is {fingerprint}, {total} runs, with {PROGRAM}): give another --out",
                r.grid_fingerprint, r.grid_trials
            )));
        }
        if r.shard != shard {
            return Err(bad(format!(
                "{at}: a row of shard {}, not of {shard}: give another --out",
                r.shard
            )));
        }
        if r.row.settings != setting_cells(&grid.trials[r.trial].settings) {
            return Err(bad(format!(
                "{at}: trial {}'s settings are not the grid's",
                r.trial
            )));
        }
        if done[r.trial].is_some() {
            return Err(bad(format!("{at}: trial {} a second time", r.trial)));
        }
        done[r.trial] = Some(r.row);
    }
    let todo: Vec<usize> = shard.trials(total).filter(|&i| done[i].is_none()).collect();
    let skipped = shard.trials(total).count() - todo.len();
    let sink = Mutex::new((file, 0usize, None::<std::io::Error>));
    let results = parallel(&todo, threads, Some(stop), progress, &|&i: &usize| {
        let r = ShardRow {
            row: run_trial_until(&grid.trials[i].settings, stop)?,
            trial: i,
            grid_trials: total,
            shard,
            grid_fingerprint: fingerprint.to_string(),
            line: 0,
        };
        let line = {
            let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
            let _ = w.write_record(r.to_record());
            w.into_inner().unwrap_or_default()
        };
        let mut guard = sink.lock().unwrap_or_else(|e| e.into_inner());
        match guard.0.write_all(&line) {
            Ok(()) => guard.1 += 1,
            Err(e) => {
                guard.2.get_or_insert(e);
            }
        }
        Some(r.row)
    });
    let (_, ran, error) = sink.into_inner().unwrap_or_else(|e| e.into_inner());
    if let Some(e) = error {
        return Err(bad(format!("cannot write: {e}")));
    }
    let cancelled = runner::cancelled(todo.iter().copied(), &results);
    for (i, r) in todo.iter().zip(results) {
        if let Some(Some(r)) = r {
            done[*i] = Some(r);
        }
    }
    Ok(Outcome {
        ran,
        skipped,
        left: todo.len() - ran,
        cancelled,
        rows: done.into_iter().flatten().collect(),
    })
}

/// The first line of `path` (up to 64 KiB), if it can be read.
fn first_line(path: &Path) -> Option<String> {
    let mut text = String::new();
    File::open(path)
        .ok()?
        .take(64 << 10)
        .read_to_string(&mut text)
        .ok()?;
    text.lines()
        .next()
        .map(|l| l.trim_end_matches('\r').to_string())
}

/// `rows` in the order of the grid's runs (by their settings columns),
/// rows the grid does not hold last, in their order: the order of a run on
/// one thread, whatever order the rows finished in, so that the summary
/// does not depend on the threads.
pub fn in_grid_order(grid: &Grid, rows: Vec<TrialRow>) -> Vec<TrialRow> {
    let mut position: HashMap<Vec<String>, usize> = HashMap::with_capacity(grid.trials.len());
    for (i, t) in grid.trials.iter().enumerate() {
        position.entry(setting_cells(&t.settings)).or_insert(i);
    }
    let mut keyed: Vec<(usize, TrialRow)> = rows
        .into_iter()
        .map(|r| (position.get(&r.settings).copied().unwrap_or(usize::MAX), r))
        .collect();
    // Stable: rows of one position, and rows outside the grid, keep their order.
    keyed.sort_by_key(|(i, _)| *i);
    keyed.into_iter().map(|(_, r)| r).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn shard_numbers_run_from_one_and_are_checked() {
        assert_eq!(Shard::parse("2/16").unwrap(), Shard { k: 2, n: 16 });
        assert_eq!(Shard::parse("2/16").unwrap().to_string(), "2/16");
        for (text, needle) in [
            ("0/3", "numbered from 1 to N, as Slurm's --array=1-3 is"),
            ("4/3", "shard 4/3 does not exist"),
            ("1/0", "must be 1 to"),
            ("3", "is not K/N"),
            ("a/3", "whole numbers"),
            ("-1/3", "whole numbers"),
        ] {
            let e = Shard::parse(text).unwrap_err();
            assert!(e.contains(needle), "{text}: {e}");
        }
    }

    proptest! {
        /// The shards of a grid are disjoint, together hold every run
        /// once, differ in size by one at most, and are a function of the
        /// run's position alone.
        #[test]
        fn shards_partition_every_grid(total in 0usize..2000, n in 1usize..70) {
            let mut owner = vec![0usize; total];
            let mut sizes = Vec::new();
            for k in 1..=n {
                let s = Shard::new(k, n).unwrap();
                let mine: Vec<usize> = s.trials(total).collect();
                sizes.push(mine.len());
                for &i in &mine {
                    prop_assert!(s.holds(i));
                    prop_assert_eq!(Shard::of(i, n), s);
                    owner[i] += 1;
                }
            }
            prop_assert!(owner.iter().all(|&c| c == 1));
            let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
            prop_assert!(hi - lo <= 1);
        }
    }

    #[test]
    fn the_fingerprint_follows_the_runs_not_the_text() {
        let a = Grid::parse("q = [1, 2]\nseeds = [0, 1]\nticks = 5\n").unwrap();
        let b = Grid::parse("# the same grid\nticks = 5\nseeds = [0, 1]\nq = [1, 2]\n").unwrap();
        assert_eq!(grid_fingerprint(&a), grid_fingerprint(&b));
        for other in [
            "q = [1, 2]\nseeds = [0, 2]\nticks = 5\n",
            "q = [1, 3]\nseeds = [0, 1]\nticks = 5\n",
            "q = [2, 1]\nseeds = [0, 1]\nticks = 5\n",
            "q = [1, 2]\nseeds = [0, 1]\nticks = 6\n",
        ] {
            let c = Grid::parse(other).unwrap();
            assert_ne!(grid_fingerprint(&a), grid_fingerprint(&c), "{other}");
        }
        assert_eq!(grid_fingerprint(&a).len(), 16);
        // A game file counts by its text: the same path, another text,
        // another fingerprint.
        let dir = std::env::temp_dir().join(format!("nashtrack-fp-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let game = dir.join("game.toml");
        let grid = format!(
            "game = {:?}\nticks = 5\nseeds = [0, 1]\n",
            game.display().to_string()
        );
        let fingerprints: Vec<String> = ["0.5", "0.25"]
            .iter()
            .map(|w| {
                let text = format!("players = 2\ndim = 1\n[[cost]]\nplayer = 0\nJ = \"x0^2 + {w}*x0*x1\"\n[[cost]]\nplayer = 1\nJ = \"x1^2 - x0*x1\"\n");
                std::fs::write(&game, text).unwrap();
                grid_fingerprint(&Grid::parse(&grid).unwrap())
            })
            .collect();
        assert_ne!(fingerprints[0], fingerprints[1]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
