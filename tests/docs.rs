//! The docs' commands, run: every command in a shell block (```` ```sh ````,
//! `bash`, `console`) of README.md and docs/*.md runs here, as written, and
//! the figures the page quotes from it are checked within a stated
//! tolerance. A command that cannot run here is in [`EXCLUDED`] with the
//! reason; an exclusion that matches no command fails, so the list cannot
//! outlive the docs.
//!
//! How a command runs: `bash -c` with the command's text, in a scratch
//! copy of `examples/` and `docs/` (so a command that names a committed
//! file as its output writes the copy), with `nashtrack` on `PATH` the
//! binary under test and `cargo run -p nashtrack --` a shim to it (the
//! first command of the README). Each must succeed within
//! [`COMMAND_LIMIT`] in the test profile, and change no file it does not
//! name as an output (`--out`, `--summary`, `--summary-json`, `--out-dir`,
//! a `>` redirect, and a summary's figure beside it): the trap of a
//! `./trace.csv` written unasked.
//!
//! What is checked comes from an HTML comment right before the block,
//! invisible on the rendered page:
//!
//! ```text
//! <!-- doctest
//! 1 stdout "tracking error over k >= 1500: mean" 0.195 ±2%
//! 2 robots.md "| predictor=dpca q=1 tau=1 | 1 | 10 | 0 |" 0.0926 ±1%
//! 1 same examples/inputs/robots-targets.csv
//! -->
//! ```
//!
//! A line starting with `#` is a comment. A figure line: the command's number in its block (from 1), where the
//! figure is printed (`stdout`, or a file the command wrote, relative to
//! its folder), a label, the figure as the page quotes it, and the
//! tolerance (`±X%` relative, `±X` absolute). The number checked is the
//! first one after the label; the figure's text must appear in the page
//! outside the comment, so prose and check change together. A `same` line
//! says the file the command wrote equals the committed one, byte for byte.

use super::*;

use std::collections::BTreeMap;

/// What one doc command may take in the test profile.
const COMMAND_LIMIT: Duration = Duration::from_secs(60);

/// The pages whose shell blocks run: every page of the docs (checked by
/// `every_page_of_the_docs_is_run`).
const PAGES: &[&str] = &[
    "README.md",
    "docs/aggregative.md",
    "docs/benchmarks.md",
    "docs/constraints.md",
    "docs/deploy.md",
    "docs/extending.md",
    "docs/games.md",
    "docs/inputs.md",
    "docs/predictors.md",
    "docs/protocol.md",
    "docs/python.md",
    "docs/reliability.md",
    "docs/reproduction.md",
    "docs/trials.md",
    "docs/watch.md",
];

/// Commands not run here: (page, the command's start, why). Everything
/// else in a shell block runs.
const EXCLUDED: &[(&str, &str, &str)] = &[
    (
        "README.md",
        "cargo test --workspace",
        "the test command itself (this test is part of it)",
    ),
    (
        "docs/aggregative.md",
        "NASHTRACK_BENCH_SWEEP=600 cargo bench",
        "a benchmark sweep up to 10^5 players (release build, minutes)",
    ),
    (
        "docs/aggregative.md",
        "python3 bench/aggregative_figure.py",
        "draws the figure from the benchmark sweep's output above",
    ),
    (
        "docs/benchmarks.md",
        "apt-get install openmpi-bin",
        "installs system packages and a PyPI environment for a benchmark",
    ),
    (
        "docs/benchmarks.md",
        "python3 -m venv /tmp/venv-dr",
        "sets up the benchmark's DISROPT environment",
    ),
    (
        "docs/benchmarks.md",
        "/tmp/venv-dr/bin/pip install",
        "downloads from PyPI for a benchmark",
    ),
    (
        "docs/benchmarks.md",
        "NASHTRACK_DISROPT_PYTHON=",
        "a release benchmark against DISROPT over MPI",
    ),
    (
        "docs/deploy.md",
        "deploy/",
        "Docker: .ci/run runs deploy/test.sh where a Docker engine answers",
    ),
    (
        "docs/extending.md",
        "cargo run -p nashtrack-example-custom",
        "a cargo build inside the test would wait on the build lock; examples/custom/tests/run.rs runs both commands",
    ),
    (
        "docs/inputs.md",
        "nashtrack launch --game examples/games/robots-targets.toml --inputs live",
        "real time for 300 s with a live client; live_inputs_from_an_outside_client_move_the_equilibrium_within_a_tick runs it shorter",
    ),
    (
        "docs/inputs.md",
        "pip install eclipse-zenoh",
        "downloads from PyPI",
    ),
    (
        "docs/inputs.md",
        "python3 examples/inputs/live-target.py",
        "needs eclipse-zenoh from PyPI and the live run above",
    ),
    (
        "docs/python.md",
        "python3 -m venv .venv",
        "the Python install: .ci/run's Python stage does it in a fresh venv",
    ),
    (
        "docs/python.md",
        "pip install ",
        "downloads from PyPI: .ci/run's Python stage installs the package",
    ),
    (
        "docs/python.md",
        "python -c \"import nashtrack",
        "needs the Python package installed (.ci/run's Python stage)",
    ),
    (
        "docs/python.md",
        "S=",
        "with the next three: one run whose player 1 is Python's run_player; python/tests runs this mixed run",
    ),
    (
        "docs/python.md",
        "nashtrack coordinator $S",
        "the mixed run above (python/tests)",
    ),
    (
        "docs/python.md",
        "nashtrack player --id 0 $S",
        "the mixed run above (python/tests)",
    ),
    (
        "docs/python.md",
        "nashtrack player --id 2 $S",
        "the mixed run above (python/tests)",
    ),
    (
        "docs/python.md",
        "pytest python/tests",
        ".ci/run's Python stage runs it",
    ),
    (
        "docs/python.md",
        "python python/examples/tour.py",
        "needs the Python package; test_the_tour_example_runs_as_written runs it",
    ),
    (
        "docs/reproduction.md",
        "cargo run -p nashtrack -- reproduce --out-dir reproduction",
        "the paper's whole Section 5 (minutes); reproduce_writes_every_figure_and_report runs `reproduce --quick`",
    ),
    (
        "docs/trials.md",
        "sbatch",
        "Slurm; the_docs_slurm_job_array_runs_with_sbatch_replaced_by_a_loop runs these scripts as written",
    ),
    (
        "docs/trials.md",
        "array=$(sbatch",
        "Slurm; the_docs_slurm_job_array_runs_with_sbatch_replaced_by_a_loop runs it",
    ),
    (
        "docs/trials.md",
        "nashtrack trials --config grid.toml --shard",
        "a Slurm array task's command (grid.toml and the task id are the user's); the_docs_slurm_job_array_runs_with_sbatch_replaced_by_a_loop runs it",
    ),
    (
        "docs/trials.md",
        "nashtrack trials merge part-*.csv",
        "the Slurm merge task's command; the_docs_slurm_job_array_runs_with_sbatch_replaced_by_a_loop runs it",
    ),
    (
        "docs/trials.md",
        "set -euo pipefail",
        "a line of the Slurm scripts (run by the_docs_slurm_job_array_runs_with_sbatch_replaced_by_a_loop)",
    ),
    (
        "docs/watch.md",
        "nashtrack watch --run-id 1 --connect tcp/ROUTER:7447",
        "ROUTER is the reader's host; the_watch_page_shows_a_live_launch_in_a_real_browser watches a live run",
    ),
    (
        "docs/watch.md",
        "nashtrack watch --run-id 1 --connect tcp/COORDINATOR:PORT",
        "COORDINATOR:PORT is the reader's; the_watch_page_shows_a_live_launch_in_a_real_browser watches a live run",
    ),
    (
        "docs/watch.md",
        "nashtrack watch --trace trace.csv",
        "serves the replay until stopped; watch_replays_a_trace_and_refuses_bad_input runs it",
    ),
];

/// One shell block of a page.
#[derive(Debug)]
struct Block {
    /// The line of its opening fence (from 1).
    line: usize,
    /// Its commands, continuation lines joined.
    commands: Vec<String>,
    /// The checks of its `<!-- doctest ... -->` comment.
    checks: Vec<Check>,
}

#[derive(Debug)]
enum Check {
    /// Command `cmd` (from 1) prints, in `source`, `value` after `label`.
    Figure {
        cmd: usize,
        source: String,
        label: String,
        value: String,
        tolerance: Tolerance,
    },
    /// Command `cmd` writes `path` equal to the committed file.
    Same { cmd: usize, path: String },
}

#[derive(Debug, Clone, Copy)]
enum Tolerance {
    Relative(f64),
    Absolute(f64),
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The page's text without its HTML comments (what a reader sees).
fn visible(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(a) = rest.find("<!--") {
        out.push_str(&rest[..a]);
        rest = match rest[a..].find("-->") {
            Some(b) => &rest[a + b + 3..],
            None => "",
        };
    }
    out.push_str(rest);
    out
}

fn parse_check(line: &str, at: &str) -> Check {
    let bad = |why: &str| -> ! { panic!("{at}: doctest line {line:?}: {why}") };
    let (cmd, rest) = line
        .split_once(' ')
        .unwrap_or_else(|| bad("no command number"));
    let cmd: usize = cmd.parse().unwrap_or_else(|_| bad("no command number"));
    let (source, rest) = rest
        .trim()
        .split_once(' ')
        .unwrap_or_else(|| bad("no source"));
    if source == "same" {
        return Check::Same {
            cmd,
            path: rest.trim().to_string(),
        };
    }
    let rest = rest.trim();
    let rest = rest
        .strip_prefix('"')
        .unwrap_or_else(|| bad("the label must be quoted"));
    let (label, rest) = rest
        .split_once('"')
        .unwrap_or_else(|| bad("unclosed label"));
    let mut words = rest.split_whitespace();
    let value = words.next().unwrap_or_else(|| bad("no figure")).to_string();
    value
        .parse::<f64>()
        .unwrap_or_else(|_| bad("the figure is not a number"));
    let tol = words.next().unwrap_or_else(|| bad("no tolerance"));
    let tol = tol
        .strip_prefix('±')
        .or_else(|| tol.strip_prefix("+-"))
        .unwrap_or_else(|| bad("the tolerance must start with ±"));
    let tolerance = match tol.strip_suffix('%') {
        Some(p) => {
            Tolerance::Relative(p.parse::<f64>().unwrap_or_else(|_| bad("bad tolerance")) / 100.0)
        }
        None => Tolerance::Absolute(tol.parse().unwrap_or_else(|_| bad("bad tolerance"))),
    };
    Check::Figure {
        cmd,
        source: source.to_string(),
        label: label.to_string(),
        value,
        tolerance,
    }
}

/// The shell blocks of a page, with their checks.
fn blocks(page: &str, text: &str) -> Vec<Block> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let l = lines[i].trim_start();
        let Some(lang) = l.strip_prefix("```") else {
            i += 1;
            continue;
        };
        let shell = matches!(lang.trim(), "sh" | "bash" | "console" | "shell");
        let open = i;
        i += 1;
        let mut body = Vec::new();
        while i < lines.len() && !lines[i].trim_start().starts_with("```") {
            body.push(lines[i]);
            i += 1;
        }
        i += 1;
        if !shell {
            continue;
        }
        // The comment right above the fence, if it is a doctest one.
        let mut checks = Vec::new();
        let mut j = open;
        while j > 0 && lines[j - 1].trim().is_empty() {
            j -= 1;
        }
        if j > 0 && lines[j - 1].trim_end().ends_with("-->") {
            let end = j - 1;
            let mut start = end;
            while !lines[start].contains("<!--") {
                assert!(start > 0, "{page}:{}: an unopened comment", end + 1);
                start -= 1;
            }
            let comment = lines[start..=end].join("\n");
            let body = comment
                .trim()
                .trim_start_matches("<!--")
                .trim_end_matches("-->")
                .trim();
            if let Some(rest) = body.strip_prefix("doctest") {
                let at = format!("{page}:{}", start + 1);
                for line in rest.trim_start_matches(':').lines() {
                    let line = line.trim();
                    if !line.is_empty() && !line.starts_with('#') {
                        checks.push(parse_check(line, &at));
                    }
                }
            }
        }
        let mut commands = Vec::new();
        let mut current = String::new();
        for b in body {
            let b = b.trim_end();
            if current.is_empty() && (b.trim().is_empty() || b.trim_start().starts_with('#')) {
                continue;
            }
            match b.strip_suffix('\\') {
                Some(part) => {
                    current.push_str(part);
                    current.push(' ');
                }
                None => {
                    current.push_str(b);
                    commands.push(std::mem::take(&mut current));
                }
            }
        }
        out.push(Block {
            line: open + 1,
            commands,
            checks,
        });
    }
    out
}

/// Why `cmd` of `page` is not run, if it is excluded.
fn excluded(page: &str, cmd: &str) -> Option<usize> {
    EXCLUDED
        .iter()
        .position(|(p, start, _)| *p == page && cmd.trim_start().starts_with(start))
}

/// The files a command names as its outputs.
fn outputs(cmd: &str) -> Vec<String> {
    let words: Vec<&str> = cmd.split_whitespace().collect();
    let mut out = Vec::new();
    for (i, w) in words.iter().enumerate() {
        for flag in ["--out", "--summary", "--summary-json", "--out-dir", ">"] {
            if *w == flag {
                if let Some(v) = words.get(i + 1) {
                    out.push(v.to_string());
                }
            } else if let Some(v) = w.strip_prefix(&format!("{flag}=")) {
                out.push(v.to_string());
            }
        }
    }
    out
}

/// Every file under `dir` with its length and modification time.
fn snapshot(dir: &Path, out: &mut BTreeMap<PathBuf, (u64, std::time::SystemTime)>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        let m = e.metadata().unwrap();
        if m.is_dir() {
            snapshot(&p, out);
        } else {
            out.insert(p, (m.len(), m.modified().unwrap()));
        }
    }
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let p = e.path();
        let target = to.join(e.file_name());
        if p.is_dir() {
            copy_tree(&p, &target);
        } else if !p.extension().is_some_and(|x| x == "png" || x == "svg") {
            std::fs::copy(&p, &target).unwrap();
        }
    }
}

/// A scratch folder holding copies of `examples/` and `docs/`, and a
/// `bin/` with `nashtrack` and the `cargo` shim.
fn scratch(page: &str) -> PathBuf {
    let dir = tmp(&format!("docs-{}", page.replace('/', "-")));
    let _ = std::fs::remove_dir_all(&dir);
    for sub in ["examples", "docs"] {
        copy_tree(&root().join(sub), &dir.join("work").join(sub));
    }
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    std::os::unix::fs::symlink(BIN, bin.join("nashtrack")).unwrap();
    let shim = bin.join("cargo");
    std::fs::write(
        &shim,
        "#!/bin/sh\n# The docs' `cargo run -p nashtrack -- ...`: the binary under test.\n\
         if [ \"$1 $2 $3 $4\" = \"run -p nashtrack --\" ]; then shift 4; exec nashtrack \"$@\"; fi\n\
         echo \"tests/docs.rs runs only cargo run -p nashtrack --, not: cargo $*\" >&2\nexit 97\n",
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&shim, std::fs::Permissions::from_mode(0o755)).unwrap();
    dir
}

/// Runs `cmd` with `bash -c` in `work`, in a process group of its own,
/// its output in files (a process it leaves behind cannot hold a pipe
/// open); kills the group when it ends or at [`COMMAND_LIMIT`]. Returns
/// its status (`None`: timed out), stdout, stderr and seconds taken.
fn run_command(
    cmd: &str,
    work: &Path,
    path: &str,
    dir: &Path,
) -> (Option<std::process::ExitStatus>, String, String, f64) {
    use std::os::unix::process::CommandExt;
    // One doc command at a time: each gets the machine the other tests
    // leave, so its limit measures it and not the other pages' commands.
    static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (out, err) = (dir.join("stdout"), dir.join("stderr"));
    let started = Instant::now();
    let mut child = Command::new("bash")
        .args(["-c", cmd])
        .current_dir(work)
        .env("PATH", path)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out).unwrap())
        .stderr(std::fs::File::create(&err).unwrap())
        .process_group(0)
        .spawn()
        .expect("spawn bash");
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if started.elapsed() > COMMAND_LIMIT {
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    // Whatever it left running goes too (a run's children, a watcher).
    let _ = Command::new("kill")
        .args(["-KILL", "--", &format!("-{}", child.id())])
        .stderr(Stdio::null())
        .status();
    let _ = child.wait();
    let read = |p: &Path| String::from_utf8_lossy(&std::fs::read(p).unwrap()).to_string();
    (
        status,
        read(&out),
        read(&err),
        started.elapsed().as_secs_f64(),
    )
}

/// The first number in `text`.
fn first_number(text: &str) -> Option<f64> {
    let b = text.as_bytes();
    let starts = |i: usize| {
        b[i].is_ascii_digit()
            || (matches!(b[i], b'-' | b'.') && b.get(i + 1).is_some_and(|c| c.is_ascii_digit()))
    };
    let i = (0..b.len()).find(|&i| starts(i))?;
    let end = (i..b.len())
        .find(|&j| !(b[j].is_ascii_digit() || matches!(b[j], b'.' | b'e' | b'E' | b'-' | b'+')))
        .unwrap_or(b.len());
    // The longest prefix that is a number ("1.5e-3," or "12-" end well).
    (i + 1..=end).rev().find_map(|j| text[i..j].parse().ok())
}

/// Runs every command of `page` not excluded, and checks its figures.
fn page(page: &str) {
    let text = std::fs::read_to_string(root().join(page)).unwrap();
    let seen = visible(&text);
    let dir = scratch(page);
    let work = dir.join("work");
    let path = format!(
        "{}:{}",
        dir.join("bin").display(),
        std::env::var("PATH").unwrap_or_default()
    );
    for block in blocks(page, &text) {
        let at = format!("{page}:{}", block.line);
        let mut stdouts = Vec::new();
        for (n, cmd) in block.commands.iter().enumerate() {
            if excluded(page, cmd).is_some() {
                stdouts.push(None);
                continue;
            }
            let named = outputs(cmd);
            for o in &named {
                let _ = std::fs::remove_file(work.join(o));
            }
            let mut before = BTreeMap::new();
            snapshot(&work, &mut before);
            let (status, stdout, stderr, took) = run_command(cmd, &work, &path, &dir);
            eprintln!("{at}: {took:.1} s: {cmd}");
            assert!(
                status.is_some_and(|s| s.success()),
                "{at}: `{cmd}` {} :\nstdout:\n{stdout}\nstderr:\n{stderr}",
                match status {
                    Some(s) => format!("failed ({s})"),
                    None => format!("did not finish within {COMMAND_LIMIT:?}"),
                }
            );
            let mut after = BTreeMap::new();
            snapshot(&work, &mut after);
            let allowed = |p: &Path| {
                named.iter().any(|o| {
                    let o = work.join(o);
                    p == o
                        || p.starts_with(&o)
                        || (p.with_extension("") == o.with_extension("")
                            && p.extension().is_some_and(|x| x == "svg" || x == "png"))
                })
            };
            for (p, stamp) in &after {
                assert!(
                    before.get(p) == Some(stamp) || allowed(p),
                    "{at}: `{cmd}` wrote {}, which it does not name as an output",
                    p.strip_prefix(&work).unwrap_or(p).display()
                );
            }
            eprintln!("{at}: command {}: {} bytes of output", n + 1, stdout.len());
            stdouts.push(Some(stdout));
        }
        for check in &block.checks {
            let cmd_of = |c: usize| {
                assert!(
                    (1..=block.commands.len()).contains(&c),
                    "{at}: a check names command {c} of {}",
                    block.commands.len()
                );
                stdouts[c - 1]
                    .as_ref()
                    .unwrap_or_else(|| panic!("{at}: a check names command {c}, which is excluded"))
            };
            match check {
                Check::Same { cmd, path } => {
                    cmd_of(*cmd);
                    let made = std::fs::read(work.join(path)).unwrap();
                    let committed = std::fs::read(root().join(path)).unwrap();
                    assert!(
                        made == committed,
                        "{at}: command {cmd} wrote a {path} that differs from the committed one"
                    );
                }
                Check::Figure {
                    cmd,
                    source,
                    label,
                    value,
                    tolerance,
                } => {
                    let printed = cmd_of(*cmd);
                    assert!(
                        seen.contains(value.as_str()),
                        "{at}: the check's figure {value} is not on the page"
                    );
                    let source_text = match source.as_str() {
                        "stdout" => printed.clone(),
                        file => std::fs::read_to_string(work.join(file))
                            .unwrap_or_else(|e| panic!("{at}: command {cmd} wrote no {file}: {e}")),
                    };
                    let after = source_text
                        .find(label.as_str())
                        .map(|i| &source_text[i + label.len()..])
                        .unwrap_or_else(|| {
                            panic!("{at}: no {label:?} in command {cmd}'s {source}:\n{source_text}")
                        });
                    let got = first_number(after).unwrap_or_else(|| {
                        panic!("{at}: no number after {label:?} in command {cmd}'s {source}")
                    });
                    let want: f64 = value.parse().unwrap();
                    let (ok, allowed) = match tolerance {
                        Tolerance::Relative(r) => {
                            ((got - want).abs() <= r * want.abs(), r * want.abs())
                        }
                        Tolerance::Absolute(a) => ((got - want).abs() <= *a, *a),
                    };
                    assert!(
                        ok,
                        "{at}: the page quotes {value} for {label:?} (within {allowed:e}), command {cmd} gives {got:e}"
                    );
                    eprintln!("{at}: {label:?}: quoted {value}, measured {got:e}");
                }
            }
        }
    }
}

#[test]
fn every_page_of_the_docs_is_run_and_every_exclusion_matches_a_command() {
    let mut pages = vec!["README.md".to_string()];
    for e in std::fs::read_dir(root().join("docs")).unwrap().flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if name.ends_with(".md") {
            pages.push(format!("docs/{name}"));
        }
    }
    pages.sort();
    let mut listed: Vec<String> = PAGES.iter().map(|p| p.to_string()).collect();
    listed.sort();
    assert_eq!(
        pages, listed,
        "tests/docs.rs's PAGES is not the docs' pages"
    );
    let mut used = vec![false; EXCLUDED.len()];
    for p in PAGES {
        let text = std::fs::read_to_string(root().join(p)).unwrap();
        for b in blocks(p, &text) {
            for c in &b.commands {
                if let Some(i) = excluded(p, c) {
                    used[i] = true;
                }
            }
        }
    }
    for (u, (p, start, _)) in used.iter().zip(EXCLUDED) {
        assert!(u, "the exclusion {start:?} of {p} matches no command there");
    }
    // A test a reason names exists (a Rust `fn` or a Python `def`).
    let mut sources = String::new();
    for dir in ["tests", "crates", "examples", "python/tests"] {
        let mut files = Vec::new();
        source_files(&root().join(dir), &mut files);
        for f in files {
            sources.push_str(&std::fs::read_to_string(f).unwrap_or_default());
        }
    }
    for (_, _, why) in EXCLUDED {
        for word in why.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_')) {
            if word.matches('_').count() >= 3
                && word.chars().all(|c| c.is_ascii_lowercase() || c == '_')
            {
                assert!(
                    sources.contains(&format!("fn {word}("))
                        || sources.contains(&format!("def {word}(")),
                    "an exclusion's reason names {word}, which is no test"
                );
            }
        }
    }
}

fn source_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() && p.file_name().is_some_and(|n| n != "target") {
            source_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs" || x == "py") {
            out.push(p);
        }
    }
}

#[test]
fn the_doc_harness_reads_blocks_checks_and_numbers() {
    let page_text = "x\n<!-- doctest\n1 stdout \"mean\" 0.5 ±2%\n2 same a.csv\n-->\n```sh\n# a comment\nnashtrack sim \\\n  --out t.csv\n\nls > a.csv\n```\n```toml\nx = 1\n```\n";
    let b = blocks("p.md", page_text);
    assert_eq!(b.len(), 1);
    assert_eq!(
        b[0].commands,
        ["nashtrack sim    --out t.csv", "ls > a.csv"]
    );
    assert_eq!(b[0].checks.len(), 2);
    assert!(matches!(&b[0].checks[0], Check::Figure { cmd: 1, value, .. } if value == "0.5"));
    assert_eq!(
        outputs("a --out t.csv --summary=s.md > x"),
        ["t.csv", "s.md", "x"]
    );
    assert_eq!(first_number(": mean 1.95e-1, max 2e0"), Some(0.195));
    assert_eq!(first_number(" | 1 | 10 |"), Some(1.0));
    assert_eq!(first_number("q=-2."), Some(-2.0));
    assert_eq!(first_number("none"), None);
    assert_eq!(visible("a<!-- b -->c"), "ac");
}

#[test]
fn readme_commands_run() {
    page("README.md");
}

#[test]
fn aggregative_md_commands_run() {
    page("docs/aggregative.md");
}

#[test]
fn benchmarks_md_commands_run() {
    page("docs/benchmarks.md");
}

#[test]
fn constraints_md_commands_run() {
    page("docs/constraints.md");
}

#[test]
fn deploy_md_commands_run() {
    page("docs/deploy.md");
}

#[test]
fn extending_md_commands_run() {
    page("docs/extending.md");
}

#[test]
fn games_md_commands_run() {
    page("docs/games.md");
}

#[test]
fn inputs_md_commands_run() {
    page("docs/inputs.md");
}

#[test]
fn predictors_md_commands_run() {
    page("docs/predictors.md");
}

#[test]
fn protocol_md_commands_run() {
    page("docs/protocol.md");
}

#[test]
fn python_md_commands_run() {
    page("docs/python.md");
}

#[test]
fn reliability_md_commands_run() {
    page("docs/reliability.md");
}

#[test]
fn reproduction_md_commands_run() {
    page("docs/reproduction.md");
}

#[test]
fn trials_md_commands_run() {
    page("docs/trials.md");
}

#[test]
fn watch_md_commands_run() {
    page("docs/watch.md");
}

/// docs/constraints.md says examples/games/constrained.toml is its schema
/// "in a whole game": the schema's tables are the file's, comments and
/// spacing aside.
#[test]
fn the_constraints_schema_is_the_constrained_example_s_tables() {
    let normal = |text: &str| -> Vec<String> {
        text.lines()
            .map(|l| {
                l.split('#')
                    .next()
                    .unwrap()
                    .split_whitespace()
                    .collect::<Vec<_>>()
                    .join(" ")
            })
            .filter(|l| !l.is_empty())
            .collect()
    };
    let page = std::fs::read_to_string(root().join("docs/constraints.md")).unwrap();
    let schema = page
        .split("## The schema")
        .nth(1)
        .and_then(|s| s.split("```toml\n").nth(1))
        .and_then(|s| s.split("```").next())
        .expect("a toml block under docs/constraints.md's schema");
    let schema = normal(schema);
    let file =
        normal(&std::fs::read_to_string(root().join("examples/games/constrained.toml")).unwrap());
    assert!(schema.len() > 10, "{schema:?}");
    assert!(
        file.windows(schema.len()).any(|w| w == schema.as_slice()),
        "docs/constraints.md's schema is not examples/games/constrained.toml's tables:\n{}",
        schema.join("\n")
    );
}
