//! Sweeps past one machine (docs/trials.md): a grid run in shards and
//! merged equals the unsharded run; pieces that are missing, overlap or
//! come from another grid are refused by file; the page's Slurm job array
//! runs as written, `sbatch` replaced by a loop over the array's indices.

use super::*;

/// A fresh folder for one test.
fn folder(name: &str) -> PathBuf {
    let d = tmp(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `nashtrack trials ...` in `dir`: its output, success or not.
fn trials(dir: &Path, args: &[&str]) -> Output {
    run_with_timeout(
        Command::new(BIN).current_dir(dir).arg("trials").args(args),
        Duration::from_secs(120),
    )
}

/// Refused, with every one of `needles` in the message.
fn refused(out: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "succeeded: {err}");
    for n in needles {
        assert!(err.contains(n), "`{n}` not in: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

/// A trials CSV without its `wall_s` column, line by line.
fn without_wall(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let header = text.lines().next().unwrap();
    let wall = header.split(',').position(|c| c == "wall_s").unwrap();
    text.lines()
        .map(|l| {
            let mut cells: Vec<&str> = l.split(',').collect();
            cells.remove(wall);
            cells.join(",")
        })
        .collect()
}

/// The summary and its figure are the same files, byte for byte.
fn same_summary(a: &Path, b: &Path) {
    for ext in ["md", "svg", "png"] {
        let (x, y) = (a.with_extension(ext), b.with_extension(ext));
        assert!(
            std::fs::read(&x).unwrap() == std::fs::read(&y).unwrap(),
            "{} differs from {}",
            x.display(),
            y.display()
        );
    }
}

const GRID: &str = "scenario = \"quadratic\"\nticks = 30\neps = [0.05, 0.1]\ntau = [1, 2]\n\
                    seeds = [0, 1, 2, 3, 4, 5, 6, 7]\n\
                    [[grid]]\npredictor = \"dpca\"\n[[grid]]\npredictor = \"newton:1\"\n";

/// A folder with `grid.toml` ([`GRID`], 64 runs) and its three shards
/// `part-K.csv`, run on two threads.
fn sharded(name: &str) -> PathBuf {
    let dir = folder(name);
    std::fs::write(dir.join("grid.toml"), GRID).unwrap();
    for k in 1..=3 {
        let s = ok(&trials(
            &dir,
            &[
                "--config=grid.toml",
                &format!("--shard={k}/3"),
                &format!("--out=part-{k}.csv"),
                "--threads=2",
            ],
        ));
        let size = if k == 1 { 22 } else { 21 };
        assert!(
            s.contains(&format!("shard {k}/3 of 64 trials ({size} of them")),
            "{s}"
        );
    }
    dir
}

#[test]
fn sharded_trials_merge_into_the_unsharded_rows_and_summary() {
    let dir = sharded("sweeps-shards");
    for sub in ["one", "two", "merged", "again"] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
    }
    // The unsharded run, on one thread and on two.
    ok(&trials(
        &dir,
        &[
            "--config=grid.toml",
            "--out=one/all.csv",
            "--summary=one/all.md",
            "--threads=1",
        ],
    ));
    let two = ok(&trials(
        &dir,
        &[
            "--config=grid.toml",
            "--out=two/all.csv",
            "--summary=two/all.md",
            "--threads=2",
        ],
    ));
    assert!(two.contains("64 trials: 64 run now"), "{two}");
    same_summary(&dir.join("one/all.md"), &dir.join("two/all.md"));
    let m = ok(&trials(
        &dir,
        &[
            "merge",
            "part-1.csv",
            "part-2.csv",
            "part-3.csv",
            "--out=merged/all.csv",
            "--summary=merged/all.md",
        ],
    ));
    assert!(m.contains("64 trials into merged/all.csv"), "{m}");
    let reference = without_wall(&dir.join("one/all.csv"));
    assert_eq!(reference.len(), 65);
    assert_eq!(without_wall(&dir.join("merged/all.csv")), reference);
    same_summary(&dir.join("one/all.md"), &dir.join("merged/all.md"));
    // On two threads the same rows, in the order they finished.
    let mut a = without_wall(&dir.join("two/all.csv"));
    let mut b = reference.clone();
    a.sort();
    b.sort();
    assert_eq!(a, b);

    // An interrupted shard (a last line cut short) resumes.
    let part2 = dir.join("part-2.csv");
    let text = std::fs::read_to_string(&part2).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    std::fs::write(
        &part2,
        format!("{}\n{}", lines[..4].join("\n"), &lines[4][..20]),
    )
    .unwrap();
    let r = ok(&trials(
        &dir,
        &["--config=grid.toml", "--shard=2/3", "--out=part-2.csv"],
    ));
    assert!(r.contains("18 run now, 3 already in part-2.csv"), "{r}");
    ok(&trials(
        &dir,
        &[
            "merge",
            "part-3.csv",
            "part-2.csv",
            "part-1.csv",
            "--out=again/all.csv",
        ],
    ));
    assert_eq!(without_wall(&dir.join("again/all.csv")), reference);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn merge_refuses_missing_overlapping_and_other_grids_pieces_by_file() {
    let dir = sharded("sweeps-refusals");
    let part2 = dir.join("part-2.csv");
    // A missing shard, an overlapping one, one of another grid.
    let out = trials(&dir, &["merge", "part-1.csv", "part-3.csv", "--out=x.csv"]);
    refused(
        &out,
        &[
            "21 of 64 runs missing",
            "shard 2/3 is missing: no piece holds it (part-2.csv by the names of the others; trials 1, 4, 7",
        ],
    );
    std::fs::copy(&part2, dir.join("part-2b.csv")).unwrap();
    let out = trials(
        &dir,
        &[
            "merge",
            "part-1.csv",
            "part-2.csv",
            "part-2b.csv",
            "part-3.csv",
            "--out=x.csv",
        ],
    );
    refused(
        &out,
        &[
            "part-2b.csv: line 2: trial",
            "is also at part-2.csv line 2: the pieces overlap",
        ],
    );
    std::fs::write(
        dir.join("other.toml"),
        GRID.replace("ticks = 30", "ticks = 31"),
    )
    .unwrap();
    ok(&trials(
        &dir,
        &["--config=other.toml", "--shard=2/3", "--out=other-2.csv"],
    ));
    let out = trials(
        &dir,
        &[
            "merge",
            "part-1.csv",
            "other-2.csv",
            "part-3.csv",
            "--out=x.csv",
        ],
    );
    refused(
        &out,
        &[
            "other-2.csv: line 2: a piece of another grid",
            "where part-1.csv line 2 has",
        ],
    );
    // A shard cut short is named with the runs it lacks.
    // (Its rows are in the order they finished: trials 60 and 63 are
    // taken out by their `trial` column.)
    let first = std::fs::read_to_string(dir.join("part-1.csv")).unwrap();
    let kept: Vec<&str> = first
        .lines()
        .filter(|l| !l.contains(",60,64,1/3,") && !l.contains(",63,64,1/3,"))
        .collect();
    assert_eq!(kept.len(), 21);
    std::fs::write(dir.join("short-1.csv"), kept.join("\n") + "\n").unwrap();
    let out = trials(
        &dir,
        &[
            "merge",
            "short-1.csv",
            "part-2.csv",
            "part-3.csv",
            "--out=x.csv",
        ],
    );
    refused(
        &out,
        &[
            "2 of 64 runs missing",
            "shard 1/3 in short-1.csv is unfinished, without trials 60, 63",
        ],
    );
    // Given the grid file, by point and seed; given another, refused.
    let pieces = [
        "merge",
        "short-1.csv",
        "part-2.csv",
        "part-3.csv",
        "--out=x.csv",
    ];
    let out = trials(&dir, &[&pieces[..], &["--config=grid.toml"]].concat());
    refused(
        &out,
        &["without trials 60 (point 7, seed 4: predictor=newton:1 eps=0.1 tau=2), 63 (point 7, seed 7: "],
    );
    let out = trials(&dir, &[&pieces[..], &["--config=other.toml"]].concat());
    refused(
        &out,
        &["other.toml: the pieces are of another grid: short-1.csv line 2 has fingerprint"],
    );
    assert!(!dir.join("x.csv").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn shards_and_merges_overwrite_nothing_of_the_users() {
    let dir = sharded("sweeps-overwrite");
    let part2 = dir.join("part-2.csv");
    std::fs::write(
        dir.join("other.toml"),
        GRID.replace("ticks = 30", "ticks = 31"),
    )
    .unwrap();
    std::fs::create_dir_all(dir.join("one")).unwrap();
    ok(&trials(
        &dir,
        &["--config=grid.toml", "--out=one/all.csv", "--threads=2"],
    ));
    // Nothing of the user's is overwritten: a shard resumed into another
    // shard's file, a shard into an unsharded file, a merge onto a file
    // that exists or onto a piece.
    let before = std::fs::read(&part2).unwrap();
    let out = trials(
        &dir,
        &["--config=grid.toml", "--shard=1/3", "--out=part-2.csv"],
    );
    refused(
        &out,
        &["part-2.csv: line 2: a row of shard 2/3, not of 1/3"],
    );
    let out = trials(
        &dir,
        &["--config=other.toml", "--shard=2/3", "--out=part-2.csv"],
    );
    refused(&out, &["part-2.csv: line 2: made from another grid"]);
    let out = trials(
        &dir,
        &["--config=grid.toml", "--shard=1/3", "--out=one/all.csv"],
    );
    refused(
        &out,
        &["one/all.csv: a trials file of an unsharded run (left as it is)"],
    );
    let out = trials(&dir, &["--config=grid.toml", "--out=part-2.csv"]);
    refused(&out, &["not a trials file (left as it is)"]);
    assert_eq!(std::fs::read(&part2).unwrap(), before);
    let out = trials(
        &dir,
        &[
            "merge",
            "part-1.csv",
            "part-2.csv",
            "part-3.csv",
            "--out=one/all.csv",
        ],
    );
    refused(&out, &["one/all.csv: exists (left as it is)"]);
    let out = trials(
        &dir,
        &[
            "merge",
            "part-1.csv",
            "part-2.csv",
            "part-3.csv",
            "--out=part-2.csv",
        ],
    );
    refused(&out, &["--out would overwrite part-2.csv, an input"]);
    let out = trials(
        &dir,
        &[
            "merge",
            "part-1.csv",
            "part-2.csv",
            "part-3.csv",
            "--out=y.csv",
            "--summary=part-3.csv",
        ],
    );
    refused(&out, &["--summary would overwrite part-3.csv, an input"]);
    // Nor does a summary land on the rows or the grid of `trials`.
    let grid = std::fs::read(dir.join("grid.toml")).unwrap();
    for (summary, name) in [("one/all.csv", "one/all.csv"), ("grid.toml", "grid.toml")] {
        let out = trials(
            &dir,
            &[
                "--config=grid.toml",
                "--out=one/all.csv",
                &format!("--summary={summary}"),
            ],
        );
        // The one clobber check of every command names both files.
        refused(
            &out,
            &[&format!("`--summary` {name} is the same file as"), name],
        );
    }
    assert_eq!(std::fs::read(dir.join("grid.toml")).unwrap(), grid);
    assert_eq!(std::fs::read(&part2).unwrap(), before);
    let out = trials(&dir, &["--config=grid.toml", "--shard=0/3", "--out=z.csv"]);
    refused(
        &out,
        &["shards are numbered from 1 to N, as Slurm's --array=1-3 is"],
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The fenced block after `<!-- file: NAME -->` in `page`.
fn block(page: &str, name: &str) -> String {
    let marker = format!("<!-- file: {name} -->");
    let at = page.find(&marker).unwrap_or_else(|| panic!("no {marker}"));
    let rest = &page[at + marker.len()..];
    let open = rest.find("```").unwrap();
    let body = &rest[open..];
    let body = &body[body.find('\n').unwrap() + 1..];
    body[..body.find("\n```").unwrap() + 1].to_string()
}

/// A stand-in for Slurm's `sbatch`: runs the job script at once (an
/// array's tasks one after another, `SLURM_ARRAY_TASK_ID` set) and prints
/// a job id, as `--parsable` does; a failed task fails it.
const SBATCH: &str = r#"#!/bin/bash
set -euo pipefail
script="${@: -1}"
range=$(sed -n 's/^#SBATCH --array=\([0-9]*\)-\([0-9]*\)$/\1 \2/p' "$script")
if [ -n "$range" ]; then
  read -r first last <<< "$range"
  for i in $(seq "$first" "$last"); do SLURM_ARRAY_TASK_ID=$i bash "$script" >> sbatch.log; done
else
  bash "$script" >> sbatch.log
fi
echo 4242
"#;

#[test]
fn the_docs_slurm_job_array_runs_with_sbatch_replaced_by_a_loop() {
    let page =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/trials.md"))
            .unwrap();
    let dir = folder("sweeps-slurm");
    for name in ["grid.toml", "sweep.sbatch", "merge.sbatch", "submit.sh"] {
        std::fs::write(dir.join(name), block(&page, name)).unwrap();
    }
    assert!(block(&page, "sweep.sbatch").contains("#SBATCH --array=1-16\n"));
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    std::fs::write(bin.join("sbatch"), SBATCH).unwrap();
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(bin.join("sbatch"), std::fs::Permissions::from_mode(0o755))
            .unwrap();
    }
    let path = format!(
        "{}:{}:{}",
        bin.display(),
        Path::new(BIN).parent().unwrap().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let out = run_with_timeout(
        Command::new("bash")
            .arg("submit.sh")
            .current_dir(&dir)
            .env("PATH", &path)
            .env_remove("SLURM_CPUS_PER_TASK"),
        Duration::from_secs(300),
    );
    ok(&out);
    let log = std::fs::read_to_string(dir.join("sbatch.log")).unwrap();
    for k in 1..=16 {
        assert!(
            log.contains(&format!("shard {k}/16 of 64 trials (4 of them")),
            "{log}"
        );
    }
    assert!(log.contains("merged 16 pieces (16 shards of grid"), "{log}");
    // The same as the grid run at once on one machine.
    std::fs::create_dir_all(dir.join("one")).unwrap();
    ok(&trials(
        &dir,
        &[
            "--config=grid.toml",
            "--out=one/all.csv",
            "--summary=one/all.md",
            "--threads=1",
        ],
    ));
    assert_eq!(
        without_wall(&dir.join("all.csv")),
        without_wall(&dir.join("one/all.csv"))
    );
    same_summary(&dir.join("all.md"), &dir.join("one/all.md"));
    std::fs::remove_dir_all(&dir).unwrap();
}
