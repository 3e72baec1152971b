//! Issue 38: `theory` and `plot` handle SIGINT and SIGTERM as the long
//! commands do: the first signal stops them, with a message, exit code
//! 130 or 143, and no output written in part.

use super::*;

/// `nashtrack args` in `dir`, sent `signal` once its handlers for SIGINT
/// and SIGTERM are in place: its exit code, stdout and stderr, within 20
/// s of the signal.
fn signalled(dir: &Path, args: &[String], signal: i32) -> (Option<i32>, String, String) {
    let mut command = Command::new(BIN);
    command.current_dir(dir).args(args).stdout(Stdio::piped());
    let (status, stdout, stderr) = signalled_when(&mut command, signal, |pid| {
        catches(pid, &[libc::SIGINT, libc::SIGTERM])
    });
    (status.code(), stdout, stderr)
}

/// The names of the files in `dir`, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// `theory` of 400 Cournot players (half a minute of solves) stops at
/// once on either signal: exit code 128 + the signal, the message, and
/// nothing printed on stdout (no game line without its analysis).
#[test]
fn theory_stops_on_sigint_and_sigterm_with_nothing_printed() {
    let dir = tmp("theory-signals");
    std::fs::create_dir_all(&dir).unwrap();
    let args: Vec<String> = ["theory", "--scenario=cournot", "--players=400"]
        .map(String::from)
        .into();
    for (signal, code) in [(libc::SIGINT, 130), (libc::SIGTERM, 143)] {
        let (got, stdout, stderr) = signalled(&dir, &args, signal);
        assert_eq!(got, Some(code), "{stderr}");
        assert!(
            stderr.contains("error: interrupted: nothing was written") && !stderr.contains("panic"),
            "{stderr}"
        );
        assert_eq!(stdout, "", "{stderr}");
    }
}

/// `plot` of 300 traces (seconds of reading and drawing) stops on either
/// signal with exit code 128 + the signal and the message, leaving the
/// figure's two files as they were (here: an older figure, untouched) and
/// no temporary file behind.
#[test]
fn plot_stops_on_sigint_and_sigterm_writing_nothing_in_part() {
    let dir = tmp("plot-signals");
    std::fs::create_dir_all(&dir).unwrap();
    let trace = dir.join("t.csv");
    sim(&["--ticks=2000"], &trace);
    let mut args = vec!["plot".to_string()];
    args.extend(std::iter::repeat_n("t.csv".to_string(), 300));
    args.extend(["--out".to_string(), "fig".to_string()]);
    std::fs::write(dir.join("fig.svg"), "older svg").unwrap();
    std::fs::write(dir.join("fig.png"), "older png").unwrap();
    let before = names(&dir);
    for (signal, code) in [(libc::SIGINT, 130), (libc::SIGTERM, 143)] {
        let (got, _, stderr) = signalled(&dir, &args, signal);
        assert_eq!(got, Some(code), "{stderr}");
        assert!(
            stderr.contains("error: interrupted: nothing was written") && !stderr.contains("panic"),
            "{stderr}"
        );
        assert_eq!(names(&dir), before);
        assert_eq!(
            std::fs::read_to_string(dir.join("fig.svg")).unwrap(),
            "older svg"
        );
        assert_eq!(
            std::fs::read_to_string(dir.join("fig.png")).unwrap(),
            "older png"
        );
    }
    // Not interrupted, it replaces both.
    let o = run_with_timeout(
        Command::new(BIN)
            .current_dir(&dir)
            .args(["plot", "t.csv", "--out", "fig"]),
        Duration::from_secs(60),
    );
    assert_eq!(ok(&o), "wrote fig.svg\nwrote fig.png\n");
    assert_eq!(names(&dir), before);
    assert!(std::fs::read_to_string(dir.join("fig.svg"))
        .unwrap()
        .starts_with("<svg"));
}
