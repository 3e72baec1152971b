//! Merging shard files (`trials merge`): the pieces must come from one
//! grid (one fingerprint, one way of splitting it), hold each run once and
//! together every run; the merged rows are then a trials file in the
//! grid's order, the rows an unsharded run on one thread writes.

use super::*;
use shard::{read_shard_rows, Shard, ShardRow};

/// Shard files merged: every run of one grid, in the grid's order.
#[derive(Debug)]
pub struct Merged {
    /// Every run's row, in the grid's order.
    pub rows: Vec<TrialRow>,
    /// The grid's fingerprint.
    pub grid_fingerprint: String,
    /// How many shards the grid was split into.
    pub shards: usize,
}

/// Where a run was first seen: the file and the line.
#[derive(Clone)]
struct Seen {
    file: usize,
    line: u64,
}

/// The first few of `trials`, each as `name` says, for a message.
fn some(trials: &[usize], name: &dyn Fn(usize) -> String) -> String {
    const SHOWN: usize = 10;
    let mut t: Vec<String> = trials.iter().take(SHOWN).map(|&i| name(i)).collect();
    if trials.len() > SHOWN {
        t.push(format!("… {} in all", trials.len()));
    }
    t.join(", ")
}

/// Names runs of `grid` by their point and seed: `5 (point 2, seed 3:
/// eps=0.1 tau=2)`, the point numbered from 0 in the grid's order and
/// labelled by the columns that vary between points.
fn point_names(grid: &Grid) -> impl Fn(usize) -> String + '_ {
    let seed = SETTING_COLUMNS.len() - 1;
    let cells: Vec<Vec<String>> = grid
        .trials
        .iter()
        .map(|t| setting_cells(&t.settings))
        .collect();
    let varying: Vec<usize> = (0..seed)
        .filter(|&c| cells.iter().any(|r| r[c] != cells[0][c]))
        .collect();
    let mut numbers: HashMap<&[String], usize> = HashMap::new();
    let point: Vec<usize> = cells
        .iter()
        .map(|r| {
            let n = numbers.len();
            *numbers.entry(&r[..seed]).or_insert(n)
        })
        .collect();
    let labels: Vec<String> = cells
        .iter()
        .map(|r| {
            let l: Vec<String> = varying
                .iter()
                .map(|&c| format!("{}={}", SETTING_COLUMNS[c], r[c]))
                .collect();
            l.join(" ")
        })
        .collect();
    move |t: usize| {
        let label = match labels[t].is_empty() {
            true => String::new(),
            false => format!(": {}", labels[t]),
        };
        format!("{t} (point {}, seed {}{label})", point[t], cells[t][seed])
    }
}

/// Merges the shard files `paths` (see the module's documentation). A
/// refusal names the file and the line; an incomplete set names the
/// missing runs by their position in the grid, with their shard and the
/// files that hold it. With the grid file (its name and the grid), the
/// pieces must be of that grid, and the missing runs are named by their
/// point and seed too.
pub fn merge(paths: &[PathBuf], grid: Option<(&str, &Grid)>) -> Result<Merged, TrialsError> {
    let name = |i: usize| paths[i].display().to_string();
    let refuse = |i: usize, why: String| TrialsError::Output { path: name(i), why };
    let mut canonical: Vec<PathBuf> = Vec::with_capacity(paths.len());
    for (i, p) in paths.iter().enumerate() {
        let c = std::fs::canonicalize(p).map_err(|e| refuse(i, format!("cannot read it: {e}")))?;
        if let Some(j) = canonical.iter().position(|d| *d == c) {
            return Err(refuse(i, format!("given twice (also as {})", name(j))));
        }
        canonical.push(c);
    }
    // The first row read fixes the grid, its size and its split.
    let mut reference: Option<(Seen, ShardRow)> = None;
    let mut runs: Vec<Option<(Seen, TrialRow)>> = Vec::new();
    // Per file: the shards its rows are of.
    let mut held: Vec<Vec<Shard>> = vec![Vec::new(); paths.len()];
    for (i, p) in paths.iter().enumerate() {
        for r in read_shard_rows(p)? {
            let at = format!("line {}", r.line);
            let here = Seen {
                file: i,
                line: r.line,
            };
            let (first, f) = match &reference {
                Some((s, f)) => (s.clone(), f),
                None => {
                    runs = vec![None; r.grid_trials];
                    reference = Some((here.clone(), r.clone()));
                    (here.clone(), &r)
                }
            };
            let there = format!("{} line {}", name(first.file), first.line);
            if r.grid_fingerprint != f.grid_fingerprint || r.grid_trials != f.grid_trials {
                return Err(refuse(i, format!(
                    "{at}: a piece of another grid: fingerprint {} ({} runs), where {there} has {} ({} runs)",
                    r.grid_fingerprint, r.grid_trials, f.grid_fingerprint, f.grid_trials
                )));
            }
            if r.shard.n() != f.shard.n() {
                return Err(refuse(i, format!(
                    "{at}: shard {} of one grid split into {} shards, where {there} is shard {} of {}: merge the pieces of one split",
                    r.shard, r.shard.n(), f.shard, f.shard.n()
                )));
            }
            if let Some((s, _)) = &runs[r.trial] {
                return Err(refuse(
                    i,
                    format!(
                        "{at}: trial {} (shard {}) is also at {} line {}: the pieces overlap",
                        r.trial,
                        r.shard,
                        name(s.file),
                        s.line
                    ),
                ));
            }
            if !held[i].contains(&r.shard) {
                held[i].push(r.shard);
            }
            runs[r.trial] = Some((here, r.row));
        }
    }
    let Some((seen, f)) = reference else {
        return Err(TrialsError::Merge(
            "no piece holds a row: nothing to merge".into(),
        ));
    };
    let name: Box<dyn Fn(usize) -> String> = match grid {
        None => Box::new(|t: usize| t.to_string()),
        Some((file, g)) => {
            let fp = shard::grid_fingerprint(g);
            if fp != f.grid_fingerprint || g.trials.len() != f.grid_trials {
                let first = format!("{} line {}", paths[seen.file].display(), seen.line);
                return Err(TrialsError::Output {
                    path: file.to_string(),
                    why: format!(
                        "the pieces are of another grid: {first} has fingerprint {} ({} runs), this grid's is {fp} ({} runs, with {})",
                        f.grid_fingerprint,
                        f.grid_trials,
                        g.trials.len(),
                        shard::PROGRAM
                    ),
                });
            }
            Box::new(point_names(g))
        }
    };
    let missing: Vec<usize> = (0..runs.len()).filter(|&t| runs[t].is_none()).collect();
    if !missing.is_empty() {
        return Err(TrialsError::Merge(incomplete(
            paths,
            &held,
            &missing,
            (f.shard.n(), runs.len()),
            &*name,
        )));
    }
    Ok(Merged {
        rows: runs.into_iter().flatten().map(|(_, r)| r).collect(),
        grid_fingerprint: f.grid_fingerprint,
        shards: f.shard.n(),
    })
}

/// Which runs are missing, shard by shard, and which files hold each
/// shard's other runs.
fn incomplete(
    paths: &[PathBuf],
    held: &[Vec<Shard>],
    missing: &[usize],
    (n, total): (usize, usize),
    name: &dyn Fn(usize) -> String,
) -> String {
    let mut by_shard: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for &t in missing {
        by_shard.entry(Shard::of(t, n).k()).or_default().push(t);
    }
    let parts: Vec<String> = by_shard
        .iter()
        .map(|(&k, trials)| {
            let shard = Shard::of(k - 1, n);
            let files: Vec<String> = (0..paths.len())
                .filter(|&i| held[i].contains(&shard))
                .map(|i| paths[i].display().to_string())
                .collect();
            match files.is_empty() {
                true => format!(
                    "shard {shard} is missing: no piece holds it ({}trials {})",
                    expected_name(paths, held, shard)
                        .map(|f| format!("{f} by the names of the others; "))
                        .unwrap_or_default(),
                    some(trials, name)
                ),
                false => format!(
                    "shard {shard} in {} is unfinished, without trials {} (run its command again to resume it)",
                    files.join(", "),
                    some(trials, name)
                ),
            }
        })
        .collect();
    format!(
        "the pieces are incomplete: {} of {total} runs missing; {}",
        missing.len(),
        parts.join("; ")
    )
}

/// The name the pieces' names give shard `missing`: where each piece of
/// one shard is named with its shard number once (`part-3.csv` holding
/// shard 3), that name with the missing shard's number. `None` when the
/// names follow no such pattern.
fn expected_name(paths: &[PathBuf], held: &[Vec<Shard>], missing: Shard) -> Option<String> {
    // The name with the number `k` (a whole run of digits, once) replaced
    // by `{}`.
    let template = |name: &str, k: usize| -> Option<(String, String)> {
        let k = k.to_string();
        let b = name.as_bytes();
        let at: Vec<usize> = name
            .match_indices(&k)
            .map(|(i, _)| i)
            .filter(|&i| {
                (i == 0 || !b[i - 1].is_ascii_digit())
                    && b.get(i + k.len()).is_none_or(|c| !c.is_ascii_digit())
            })
            .collect();
        let [i] = at[..] else { return None };
        Some((name[..i].to_string(), name[i + k.len()..].to_string()))
    };
    let mut pattern: Option<(String, String)> = None;
    for (p, shards) in paths.iter().zip(held) {
        let [s] = shards[..] else { continue };
        let t = template(&p.display().to_string(), s.k())?;
        if pattern.get_or_insert_with(|| t.clone()) != &t {
            return None;
        }
    }
    let (head, tail) = pattern?;
    Some(format!("{head}{}{tail}", missing.k()))
}

/// The trials file of `rows` (header, then a row each), as text.
pub fn rows_text(rows: &[TrialRow]) -> String {
    let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
    let header: Vec<&str> = SETTING_COLUMNS
        .iter()
        .chain(RESULT_COLUMNS)
        .copied()
        .collect();
    let _ = w.write_record(&header);
    for r in rows {
        let _ = w.write_record(r.to_record());
    }
    String::from_utf8(w.into_inner().unwrap_or_default()).unwrap_or_default()
}

/// `path` as it would resolve once it exists: itself if it does, else its
/// folder's resolution and its name.
fn resolved(path: &Path) -> Option<PathBuf> {
    if let Ok(c) = std::fs::canonicalize(path) {
        return Some(c);
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    Some(std::fs::canonicalize(parent).ok()?.join(path.file_name()?))
}

/// Refuses an output that would overwrite one of `inputs` (or another
/// output), naming the flag.
pub fn check_outputs(outputs: &[(&str, &Path)], inputs: &[PathBuf]) -> Result<(), TrialsError> {
    let ins: Vec<(String, PathBuf)> = inputs
        .iter()
        .filter_map(|p| Some((p.display().to_string(), resolved(p)?)))
        .collect();
    let mut seen: Vec<(&str, PathBuf)> = Vec::new();
    for (flag, out) in outputs {
        let Some(o) = resolved(out) else { continue };
        let clash = |why: String| TrialsError::Output {
            path: out.display().to_string(),
            why,
        };
        if let Some((name, _)) = ins.iter().find(|(_, i)| *i == o) {
            return Err(clash(format!(
                "{flag} would overwrite {name}, an input: give another path"
            )));
        }
        if let Some((other, _)) = seen.iter().find(|(_, p)| *p == o) {
            return Err(clash(format!("{flag} is also {other}: give another path")));
        }
        seen.push((flag, o));
    }
    Ok(())
}

/// Writes the merged trials file `out`: a new file, or one that already
/// holds exactly these bytes (a merge run again); anything else at `out`
/// is left as it is and refused. Written under a temporary name and
/// renamed, so an interrupted merge leaves no half file.
pub fn write_merged(out: &Path, rows: &[TrialRow]) -> Result<(), TrialsError> {
    let bad = |why: String| TrialsError::Output {
        path: out.display().to_string(),
        why,
    };
    let text = rows_text(rows);
    match std::fs::symlink_metadata(out) {
        Ok(m) if m.is_file() && std::fs::read(out).is_ok_and(|b| b == text.as_bytes()) => {
            return Ok(())
        }
        Ok(_) => {
            return Err(bad(
                "exists (left as it is): merge writes a new file; remove it or give another --out"
                    .into(),
            ))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(bad(format!("cannot look at it: {e}"))),
    }
    let name = out
        .file_name()
        .ok_or_else(|| bad("not a file name".into()))?
        .to_string_lossy();
    let temp = out.with_file_name(format!(".{name}.{}.partial", std::process::id()));
    std::fs::write(&temp, &text).map_err(|e| bad(format!("cannot write: {e}")))?;
    // Not `rename`, which would replace a file made meanwhile: a hard link
    // fails if `out` exists.
    let linked = std::fs::hard_link(&temp, out);
    let _ = std::fs::remove_file(&temp);
    linked.map_err(|e| bad(format!("cannot write: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A made-up row for trial `t` of a grid whose settings are `cells`.
    fn row(cells: Vec<String>, t: usize) -> TrialRow {
        TrialRow {
            settings: cells,
            exchanges_per_tick: 1,
            initial_tracking: t as f64,
            initial_consensus: 0.5,
            tail_mean: 1.0 / (t + 1) as f64,
            tail_max: 2.0,
            final_tracking: 3.0,
            final_consensus: f64::NAN,
            wall_s: 0.25,
            status: TrialStatus::Ok,
        }
    }

    /// Writes shard `k` of `n` of a grid of `total` runs as `path`, with
    /// only the runs `keep` says.
    fn write_shard(
        path: &Path,
        grid: &Grid,
        fp: &str,
        k: usize,
        n: usize,
        keep: &dyn Fn(usize) -> bool,
    ) {
        let s = Shard::new(k, n).unwrap();
        let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
        w.write_record(shard::shard_header()).unwrap();
        for t in s.trials(grid.trials.len()).filter(|&t| keep(t)) {
            let r = ShardRow {
                row: row(setting_cells(&grid.trials[t].settings), t),
                trial: t,
                grid_trials: grid.trials.len(),
                shard: s,
                grid_fingerprint: fp.to_string(),
                line: 0,
            };
            let mut rec = r.row.to_record();
            rec.extend([
                t.to_string(),
                r.grid_trials.to_string(),
                s.to_string(),
                fp.into(),
            ]);
            w.write_record(rec).unwrap();
        }
        std::fs::write(path, w.into_inner().unwrap()).unwrap();
    }

    fn folder(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("nashtrack-merge-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// Any split of any grid: the whole set merges into the grid's
        /// rows in order; a set with shards or runs left out is refused
        /// naming exactly the runs missing; a shard given twice is refused
        /// as an overlap naming both files.
        #[test]
        fn merge_is_complete_disjoint_or_refused(
            points in 1usize..6, seeds in 1usize..6, n in 1usize..9,
            drop_shard in proptest::option::of(0usize..9),
            drop_run in proptest::option::of(0usize..40),
            twice in proptest::option::of(0usize..9),
        ) {
            let seeds_list: Vec<String> = (0..seeds).map(|s| s.to_string()).collect();
            let qs: Vec<String> = (1..=points).map(|q| q.to_string()).collect();
            let grid = Grid::parse(&format!("ticks = 2\nq = [{}]\nseeds = [{}]\n", qs.join(","), seeds_list.join(","))).unwrap();
            let total = grid.trials.len();
            let fp = shard::grid_fingerprint(&grid);
            let dir = folder("prop");
            let drop_shard = drop_shard.map(|d| d % n + 1);
            let drop_run = drop_run.filter(|&t| t < total);
            let mut paths = Vec::new();
            for k in 1..=n {
                if Some(k) == drop_shard {
                    continue;
                }
                let p = dir.join(format!("part-{k}.csv"));
                write_shard(&p, &grid, &fp, k, n, &|t| Some(t) != drop_run);
                paths.push(p);
            }
            let twice = twice.map(|t| t % n + 1).filter(|&k| Some(k) != drop_shard);
            if let Some(k) = twice {
                let p = dir.join(format!("again-{k}.csv"));
                write_shard(&p, &grid, &fp, k, n, &|_| true);
                paths.push(p);
            }
            // What the pieces hold: how many times each run.
            let mut count = vec![0usize; total];
            for p in &paths {
                for r in shard::read_shard_rows(p).unwrap() {
                    count[r.trial] += 1;
                }
            }
            let missing: Vec<usize> = (0..total).filter(|&t| count[t] == 0).collect();
            match merge(&paths, None) {
                Ok(m) => {
                    prop_assert!(count.iter().all(|&c| c == 1));
                    let want: Vec<Vec<String>> = grid.trials.iter().map(|t| setting_cells(&t.settings)).collect();
                    let got: Vec<Vec<String>> = m.rows.iter().map(|r| r.settings.clone()).collect();
                    prop_assert_eq!(got, want);
                    prop_assert_eq!(m.shards, n);
                }
                Err(e) => {
                    let e = e.to_string();
                    if count.iter().any(|&c| c > 1) {
                        let k = twice.unwrap();
                        prop_assert!(e.contains("the pieces overlap") && e.contains(&format!("again-{k}.csv")), "{}", e);
                    } else if missing.len() == total {
                        prop_assert!(e.contains("nothing to merge"), "{}", e);
                    } else {
                        prop_assert!(!missing.is_empty(), "{}", e);
                        let head = format!("{} of {total} runs missing", missing.len());
                        prop_assert!(e.contains(&head), "{}", e);
                        for t in missing.iter().take(10) {
                            prop_assert!(e.contains(&format!(" {t}")), "{}", e);
                        }
                        // Given the grid, the runs are named by point and seed.
                        let named = merge(&paths, Some(("grid.toml", &grid))).unwrap_err().to_string();
                        for t in missing.iter().take(10) {
                            let pair = format!("{t} (point {}, seed {}", t / seeds, t % seeds);
                            prop_assert!(named.contains(&pair), "{}", named);
                        }
                        if let Some(k) = drop_shard.filter(|&k| k <= total) {
                            let no_piece = format!("shard {k}/{n} is missing: no piece holds it");
                            prop_assert!(e.contains(&no_piece), "{}", e);
                        }
                    }
                }
            }
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }

    #[test]
    fn pieces_of_another_grid_or_split_are_refused_by_file_and_line() {
        let dir = folder("other");
        let grid = Grid::parse("ticks = 2\nq = [1, 2, 3]\nseeds = [0, 1]\n").unwrap();
        let fp = shard::grid_fingerprint(&grid);
        let other = Grid::parse("ticks = 3\nq = [1, 2, 3]\nseeds = [0, 1]\n").unwrap();
        let (a, b, c) = (dir.join("a.csv"), dir.join("b.csv"), dir.join("c.csv"));
        write_shard(&a, &grid, &fp, 1, 2, &|_| true);
        write_shard(&b, &other, &shard::grid_fingerprint(&other), 2, 2, &|_| {
            true
        });
        let e = merge(&[a.clone(), b.clone()], None)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with(&format!("{}: line 2: a piece of another grid", b.display())),
            "{e}"
        );
        assert!(
            e.contains(&format!("{} line 2 has {fp}", a.display())),
            "{e}"
        );
        write_shard(&c, &grid, &fp, 2, 3, &|_| true);
        let e = merge(&[a.clone(), c.clone()], None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("split into 3 shards") && e.contains(&c.display().to_string()),
            "{e}"
        );
        let e = merge(&[a.clone(), a.clone()], None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("given twice"), "{e}");
        // A row moved to a shard it does not belong to is named.
        let text = std::fs::read_to_string(&a)
            .unwrap()
            .replace(",1/2,", ",2/2,");
        std::fs::write(&b, text).unwrap();
        let e = merge(std::slice::from_ref(&b), None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 2: trial 0 belongs to shard 1/2, not to 2/2"),
            "{e}"
        );
        // Given the grid, a missing run is named by its point and seed,
        // and pieces of another grid are refused naming the grid file.
        write_shard(&b, &grid, &fp, 2, 2, &|t| t != 3);
        let e = merge(&[a.clone(), b.clone()], Some(("grid.toml", &grid)))
            .unwrap_err()
            .to_string();
        assert!(e.contains("without trials 3 (point 1, seed 1: q=2)"), "{e}");
        let e = merge(&[a.clone(), b.clone()], Some(("other.toml", &other)))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with(&format!(
                "other.toml: the pieces are of another grid: {} line 2 has fingerprint {fp}",
                a.display()
            )),
            "{e}"
        );
        // A size no grid has is refused before anything is made of it.
        let text = std::fs::read_to_string(&a)
            .unwrap()
            .replace(",6,1/2,", ",1000000000000,1/2,");
        std::fs::write(&b, text).unwrap();
        let e = merge(std::slice::from_ref(&b), None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(
                "line 2: a grid of 1000000000000 runs: more than the 1000000 a grid may hold"
            ),
            "{e}"
        );
        std::fs::write(&b, "q,tau\n1,2\n").unwrap();
        let e = merge(std::slice::from_ref(&b), None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a shard file"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_missing_shard_is_named_by_the_others_names() {
        let s = |k: usize| vec![Shard::new(k, 16).unwrap()];
        let guess = |names: &[&str], held: Vec<Vec<Shard>>| {
            let paths: Vec<PathBuf> = names.iter().map(PathBuf::from).collect();
            expected_name(&paths, &held, Shard::new(2, 16).unwrap())
        };
        assert_eq!(
            guess(
                &["out/run16/part-1.csv", "out/run16/part-3.csv"],
                vec![s(1), s(3)]
            )
            .as_deref(),
            Some("out/run16/part-2.csv")
        );
        // Numbers that are not the shard's, or names of two patterns.
        assert_eq!(guess(&["a.csv", "b.csv"], vec![s(1), s(3)]), None);
        assert_eq!(guess(&["part-1.csv", "shard3.csv"], vec![s(1), s(3)]), None);
        assert_eq!(guess(&["1/part-1.csv"], vec![s(1)]), None);
        // A piece of several shards (files joined) says nothing.
        assert_eq!(
            guess(
                &["all.csv", "part-3.csv"],
                vec![vec![s(1)[0], s(4)[0]], s(3)]
            )
            .as_deref(),
            Some("part-2.csv")
        );
    }

    #[test]
    fn the_merged_file_is_new_or_unchanged_and_never_an_input() {
        let dir = folder("out");
        let (a, out) = (dir.join("a.csv"), dir.join("all.csv"));
        let rows = vec![row(vec!["x".into(); SETTING_COLUMNS.len()], 0)];
        write_merged(&out, &rows).unwrap();
        assert_eq!(read_rows(&out).unwrap().len(), 1);
        // The same merge again changes nothing; another is refused.
        write_merged(&out, &rows).unwrap();
        let mut more = rows.clone();
        more.push(row(vec!["y".into(); SETTING_COLUMNS.len()], 1));
        let e = write_merged(&out, &more).unwrap_err().to_string();
        assert!(e.contains("exists (left as it is)"), "{e}");
        assert_eq!(read_rows(&out).unwrap().len(), 1);
        std::fs::write(&a, "x").unwrap();
        let also = dir.join(".").join("a.csv");
        let e = check_outputs(&[("--out", &also)], std::slice::from_ref(&a))
            .unwrap_err()
            .to_string();
        assert!(e.contains("--out would overwrite"), "{e}");
        let e = check_outputs(
            &[("--out", &out), ("--summary", &out)],
            std::slice::from_ref(&a),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("--summary is also --out"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
