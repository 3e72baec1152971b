//! Audit F2 (issue 38): the first SIGINT or SIGTERM stops `trials` at
//! once, whatever the length of the trials under way: they are cancelled
//! between two ticks, the rows of the finished ones are kept whole, and a
//! run of the same command resumes.

use super::*;

/// The rows of the trials CSV `p` (header checked), each split in cells;
/// the file ends with a newline (no row cut short).
fn trial_rows(p: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(p).unwrap();
    assert!(text.ends_with('\n'), "a cut last row: {text:?}");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header[13], "ticks");
    assert_eq!(header.last(), Some(&"status"));
    lines
        .map(|l| {
            let cells: Vec<String> = l.split(',').map(str::to_string).collect();
            assert_eq!(cells.len(), header.len(), "{l}");
            cells
        })
        .collect()
}

/// Starts `trials` on `grid` into `out` on `threads` threads, waits until
/// the text of `out` is `ready`, sends `signal` and returns its exit code
/// and stderr once it has ended (within 20 s of the signal).
fn interrupt_when(
    grid: &Path,
    out: &Path,
    threads: &str,
    signal: i32,
    ready: impl Fn(&str) -> bool,
) -> (i32, String) {
    let mut command = Command::new(BIN);
    command
        .args(["trials", "--config"])
        .arg(grid)
        .arg("--out")
        .arg(out)
        .arg(format!("--threads={threads}"))
        .stdout(Stdio::null());
    let (status, _, stderr) = signalled_when(&mut command, signal, |_| {
        std::fs::read_to_string(out).is_ok_and(|t| ready(&t))
    });
    (status.code().unwrap_or(-1), stderr)
}

/// [`interrupt_when`] its first row is in `out`.
fn interrupt_after_first_row(grid: &Path, out: &Path, threads: &str, signal: i32) -> (i32, String) {
    interrupt_when(grid, out, threads, signal, |t| t.lines().count() >= 2)
}

/// Trials of two million ticks (minutes each) after two short ones, on 1
/// and on 8 threads: the signal cancels the long ones at once, exit code
/// 130 (SIGINT) or 143 (SIGTERM), a message naming them and how to resume,
/// and only the short trials' rows, whole, in the file. Resumed, the same
/// command runs the cancelled trials again (and is itself stopped the same
/// way); on a grid of trials of moderate length it completes the grid.
#[test]
fn a_signal_cancels_the_trials_under_way_at_once_and_a_resume_completes_them() {
    let long = tmp("sig-long.toml");
    std::fs::write(
        &long,
        "scenario = \"cournot\"\nplayers = 3\nticks = [50, 2000000]\nseeds = [0, 1]\n",
    )
    .unwrap();
    for (signal, code) in [(libc::SIGINT, 130), (libc::SIGTERM, 143)] {
        for threads in ["1", "8"] {
            let out = tmp(&format!("sig-long-{signal}-{threads}.csv"));
            let _ = std::fs::remove_file(&out);
            let (got, err) = interrupt_after_first_row(&long, &out, threads, signal);
            assert_eq!(got, code, "{err}");
            assert!(
                err.contains("interrupted: cancelled trial")
                    && err.contains("run the same command again to resume")
                    && !err.contains("panicked"),
                "{err}"
            );
            // Trials 2 and 3 (two million ticks) never end in a row.
            let rows = trial_rows(&out);
            assert!(!rows.is_empty() && rows.len() <= 2, "{rows:?}");
            assert!(rows.iter().all(|r| r[13] == "50"), "{rows:?}");
            // The resume runs the cancelled trials again. Half a row is
            // appended, as a kill would leave it: the resume drops it once
            // its handlers are in place, and is stopped then.
            let done = std::fs::read_to_string(&out).unwrap();
            std::fs::write(&out, format!("{done}cournot,,complete")).unwrap();
            let whole = |t: &str| t.ends_with('\n');
            let (got, again) = interrupt_when(&long, &out, threads, signal, whole);
            assert_eq!(got, code, "{again}");
            // Stopped before or after it started the cancelled trials.
            assert!(
                again.contains("interrupted: ") && again.contains("run the same command again"),
                "{again}"
            );
            let rows = trial_rows(&out);
            assert!(!rows.is_empty() && rows.len() <= 2, "{rows:?}");
            assert!(rows.iter().all(|r| r[13] == "50"), "{rows:?}");
        }
    }
    // Trials of a few seconds: interrupted, then resumed to the end.
    let mid = tmp("sig-mid.toml");
    std::fs::write(
        &mid,
        "scenario = \"cournot\"\nplayers = 3\nticks = [50, 200000]\nseeds = [0]\n",
    )
    .unwrap();
    let out = tmp("sig-mid.csv");
    let _ = std::fs::remove_file(&out);
    let (got, err) = interrupt_after_first_row(&mid, &out, "1", libc::SIGINT);
    assert_eq!(got, 130, "{err}");
    assert!(err.contains("cancelled trial 1 of the grid"), "{err}");
    assert_eq!(trial_rows(&out).len(), 1);
    let o = run_with_timeout(
        Command::new(BIN)
            .args(["trials", "--config"])
            .arg(&mid)
            .arg("--out")
            .arg(&out),
        Duration::from_secs(120),
    );
    let text = ok(&o);
    assert!(
        text.starts_with("2 trials: 1 run now, 1 already in"),
        "{text}"
    );
    let rows = trial_rows(&out);
    assert_eq!(rows.len(), 2);
    assert!(rows.iter().all(|r| r.last().unwrap() == "ok"), "{rows:?}");
}
