//! The command line: bad settings refused before anything runs, run files and flags, figures, plots, the predictor list, trials, replays and signals.

use super::*;

#[test]
fn bad_settings_are_refused_before_anything_runs() {
    for (args, needle) in [
        (
            vec!["--alpha=-1"],
            "invalid `alpha`: must be a finite number > 0, got -1",
        ),
        (vec!["--eps=0"], "invalid `eps`"),
        (vec!["--q=0"], "invalid `q`"),
        (vec!["--tau=0"], "invalid `tau`"),
        (vec!["--h=NaN"], "invalid `h`"),
        (vec!["--players=1"], "invalid `players`"),
        (vec!["--scenario=chess"], "invalid `scenario`"),
        (vec!["--graph=torus"], "invalid `graph`"),
        (vec!["--graph=edges:0-1,2-3", "--players=4"], "disconnected"),
    ] {
        for sub in ["sim", "launch"] {
            let out = run_with_timeout(
                Command::new(BIN)
                    .arg(sub)
                    .args(&args)
                    .arg("--out=/dev/null")
                    .arg("--ticks=5"),
                Duration::from_secs(30),
            );
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success(), "{sub} {args:?} succeeded");
            assert!(err.contains(needle), "{sub} {args:?}: {err}");
            assert!(!err.contains("panicked"), "{sub} {args:?} panicked: {err}");
        }
    }
}

#[test]
fn jitter_probe_reports_its_periods_and_refuses_bad_input() {
    let out = run_with_timeout(
        Command::new(BIN).args(["jitter", "--h=0.002", "--seconds=0.2"]),
        Duration::from_secs(30),
    );
    let text = ok(&out);
    assert!(
        text.contains("periods of 2.00 ms touched by a stall: "),
        "{text}"
    );
    assert!(text.contains(" of 100 ("), "{text}");
    for (args, needle) in [
        (vec!["--h=0"], "invalid `h`"),
        (vec!["--seconds=-1"], "invalid `seconds`"),
        (vec!["--rt-priority=0"], "invalid `rt-priority`"),
    ] {
        let out = run_with_timeout(
            Command::new(BIN).arg("jitter").args(&args),
            Duration::from_secs(30),
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn run_file_gives_settings_and_flags_override_it() {
    let cfg = tmp("run.toml");
    std::fs::write(
        &cfg,
        "scenario = \"cournot\"\nplayers = 6\nticks = 50\neps = 0.05\n",
    )
    .unwrap();
    let a = tmp("cfg-a.csv");
    let b = tmp("cfg-b.csv");
    sim(&["--config", cfg.to_str().unwrap(), "--ticks=20"], &a);
    sim(
        &[
            "--scenario=cournot",
            "--players=6",
            "--eps=0.05",
            "--ticks=20",
        ],
        &b,
    );
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert_eq!(read_trace(&a).k.len(), 21);
    std::fs::write(&cfg, "scenario = \"cournot\"\nplayrs = 6\n").unwrap();
    let out = run_with_timeout(
        Command::new(BIN).args(["sim", "--out=/dev/null", "--config", cfg.to_str().unwrap()]),
        Duration::from_secs(30),
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("playrs"));
}

#[test]
fn reproduce_writes_every_figure_and_report() {
    let dir = tmp("reproduce");
    let out = ok(&run_with_timeout(
        Command::new(BIN)
            .args(["reproduce", "--quick", "--out-dir"])
            .arg(&dir),
        Duration::from_secs(300),
    ));
    let figures = nashtrack_report::reproduce::FIGURES;
    assert!(
        out.contains(&format!("wrote {} files", 2 * figures.len() + 2)),
        "{out}"
    );
    // Plain verdicts: at the printed settings, then a line for ours.
    assert!(
        out.contains("does not hold at the printed settings (") && out.contains("  at --q=20"),
        "{out}"
    );
    for (stem, _) in figures {
        assert!(dir.join(format!("{stem}.svg")).exists());
        assert_png_is_a_picture(&dir.join(format!("{stem}.png")));
    }
    // The stability map's runs, resumable.
    assert!(dir.join("map.csv").exists());
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains(
        "| claim | stated | verdict at the printed settings | at our settings | note | command |"
    ));
    assert_eq!(
        md.matches(".png)").count(),
        figures.len(),
        "report.md shows every figure"
    );
    assert!(std::fs::metadata(dir.join("report.html")).unwrap().len() > 10_000);
}

#[test]
fn plot_draws_several_traces_on_one_figure() {
    let a = tmp("plot-dpca.csv");
    let b = tmp("plot-none.csv");
    sim(&["--ticks=300"], &a);
    sim(&["--ticks=300", "--predictor=none"], &b);
    let stem = tmp("plot-both");
    ok(&run_with_timeout(
        Command::new(BIN)
            .arg("plot")
            .arg(&a)
            .arg(&b)
            .arg("--out")
            .arg(&stem),
        Duration::from_secs(60),
    ));
    assert_png_is_a_picture(&stem.with_extension("png"));
    let svg = std::fs::read_to_string(stem.with_extension("svg")).unwrap();
    assert!(
        svg.contains("plot-dpca") && svg.contains("plot-none"),
        "legend names the traces"
    );
    let bad = tmp("bad.csv");
    std::fs::write(&bad, "hello\n").unwrap();
    let out = run_with_timeout(
        Command::new(BIN).arg("plot").arg(&bad),
        Duration::from_secs(30),
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("invalid trace"));
}

#[test]
fn predictors_are_listed_one_per_line_and_every_one_runs() {
    let out = ok(&run_with_timeout(
        Command::new(BIN).arg("predictors"),
        Duration::from_secs(30),
    ));
    let names: Vec<&str> = out
        .lines()
        .map(|l| l.split_whitespace().next().unwrap())
        .collect();
    assert_eq!(
        names,
        ["dpca", "none", "damped:0.5", "newton:1", "taylor:1"],
        "{out}"
    );
    assert!(
        out.lines().all(|l| l.split_whitespace().count() > 3),
        "{out}"
    );
    for name in names {
        let trace = tmp(&format!("listed-{}.csv", name.replace(':', "-")));
        let s = ok(&run_with_timeout(
            Command::new(BIN)
                .args([
                    "sim",
                    "--ticks=50",
                    "--eps=0.5",
                    "--predictor",
                    name,
                    "--out",
                ])
                .arg(&trace),
            Duration::from_secs(60),
        ));
        let rounds = name
            .strip_prefix("newton:")
            .or(name.strip_prefix("taylor:"));
        let want = 1 + rounds.map_or(0, |r| r.parse::<u32>().unwrap());
        assert!(
            s.contains(&format!("exchanges per tick  {want} ")),
            "{name}: {s}"
        );
    }
    let bad = run_with_timeout(
        Command::new(BIN).args(["sim", "--predictor=newton:x", "--out=/dev/null"]),
        Duration::from_secs(30),
    );
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("invalid `predictor`"));
}

#[test]
fn trials_write_a_row_per_run_resume_and_summarise() {
    let grid = tmp("grid.toml");
    std::fs::write(
        &grid,
        "scenario = \"quadratic\"\neps = 0.5\nq = 1\nticks = 200\nseeds = [0, 1, 2]\n\
         [[grid]]\npredictor = \"dpca\"\ntau = [1, 2]\n\
         [[grid]]\npredictor = \"newton:1\"\ntau = 1\n",
    )
    .unwrap();
    let csv = tmp("trials.csv");
    let md = tmp("trials.md");
    let _ = std::fs::remove_file(&csv);
    let trials = |summary: bool| {
        let mut c = Command::new(BIN);
        c.arg("trials")
            .arg("--config")
            .arg(&grid)
            .arg("--out")
            .arg(&csv);
        if summary {
            c.arg("--summary").arg(&md).args(["--best-over", "q"]);
        }
        ok(&run_with_timeout(&mut c, Duration::from_secs(120)))
    };
    let first = trials(false);
    assert!(first.contains("9 trials: 9 run now, 0 already"), "{first}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 10, "{text}");
    assert!(lines[0].starts_with("scenario,game,graph,players,dim,predictor,q,alpha,eps,h,tau,sigma,zeta,ticks,seed,exchanges_per_tick,initial_tracking,initial_consensus,tail_mean_tracking"));
    // A second run skips every row and rewrites nothing.
    let again = trials(true);
    assert!(again.contains("9 trials: 0 run now, 9 already"), "{again}");
    assert_eq!(std::fs::read_to_string(&csv).unwrap(), text);
    // The rows equal sim's own summary of the same run.
    let row = lines[1..]
        .iter()
        .find(|l| l.contains(",newton:1,") && l.contains(",200,1,"))
        .unwrap();
    let column = lines[0]
        .split(',')
        .position(|c| c == "tail_mean_tracking")
        .unwrap();
    let tail: f64 = row.split(',').nth(column).unwrap().parse().unwrap();
    let s = ok(&run_with_timeout(
        Command::new(BIN).args([
            "sim",
            "--scenario=quadratic",
            "--eps=0.5",
            "--ticks=200",
            "--seed=1",
            "--predictor=newton:1",
            "--out=/dev/null",
        ]),
        Duration::from_secs(60),
    ));
    assert!(s.contains(&format!("mean {tail:.6e}")), "{tail} vs\n{s}");
    let summary = std::fs::read_to_string(&md).unwrap();
    assert!(summary.contains("## Best over q"), "{summary}");
    assert!(
        summary.contains("| predictor=newton:1 tau=1 | 2 | 3 | 0 |"),
        "{summary}"
    );
    assert_png_is_a_picture(&md.with_extension("png"));
}

/// `watch --trace` replays a finished trace and shows its end; bad input
/// is refused with the reason, and a watcher that cannot reach its run
/// says so.
#[test]
fn watch_replays_a_trace_and_refuses_bad_input() {
    let trace = tmp("watch-replay.csv");
    sim(&["--ticks=300", "--eps=0.05", "--q=20"], &trace);
    let base = free_base_port(2);
    let addr = format!("127.0.0.1:{base}");
    let child = Command::new(BIN)
        .args(["watch", "--speed=200", "--http", &addr, "--trace"])
        .arg(&trace)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let _child = KillOnDrop(Some(child));
    let mut seen_partway = false;
    wait_for(Duration::from_secs(60), "the replay to end", || {
        let Some(s) = watch_state(&addr) else {
            return false;
        };
        let k = s["k"].as_u64();
        seen_partway |= k.is_some_and(|k| k > 0 && k < 300);
        std::thread::sleep(Duration::from_millis(20));
        s["phase"] == "ended"
    });
    let s = watch_state(&addr).unwrap();
    assert_eq!(s["k"], 300, "{s}");
    assert_eq!(s["ok"], true, "{s}");
    assert!(s["reason"].as_str().unwrap().contains("301 rows"), "{s}");
    assert!(seen_partway, "the replay jumped to the end: {s}");
    let rows = read_trace(&trace);
    assert_eq!(s["tracking_error"].as_f64(), rows.tracking.last().copied());
    // The page is served, self-contained (nothing fetched from elsewhere).
    let (status, page) = http_get(&addr, "/").unwrap();
    assert!(status.contains("200"), "{status}");
    assert!(page.contains("<svg id=\"plane\""), "{page}");
    for fetch in ["src=", "<link", "@import", "url(", "https://"] {
        assert!(!page.contains(fetch), "the page loads something ({fetch})");
    }
    let (status, _) = http_get(&addr, "/nothing").unwrap();
    assert!(status.contains("404"), "{status}");

    let refuse = |args: &[&str], why: &str| {
        let out = run_with_timeout(
            Command::new(BIN).arg("watch").args(args),
            Duration::from_secs(60),
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} ran");
        assert!(err.contains(why), "{args:?}: {err}");
    };
    let trace_flag = format!("--trace={}", trace.display());
    let missing = format!("--trace={}", tmp("no-such-trace.csv").display());
    let bad_trace = tmp("bad-trace.csv");
    std::fs::write(
        &bad_trace,
        "k,t,tracking_error,consensus_error\n0,zero,1,1\n",
    )
    .unwrap();
    let bad_flag = format!("--trace={}", bad_trace.display());
    refuse(&[&trace_flag, "--speed=0"], "invalid `speed`");
    refuse(&[&trace_flag, "--speed=nan"], "invalid `speed`");
    refuse(&[&missing, "--http=127.0.0.1:0"], "cannot read it");
    refuse(&[&bad_flag, "--http=127.0.0.1:0"], "line 2");
    refuse(
        &[&trace_flag, "--http=999.0.0.1:80"],
        "cannot serve the page on 999.0.0.1:80",
    );
    // The address in use: the replay above holds it.
    refuse(&[&trace_flag, "--http", &addr], "cannot serve the page");
    // Nothing listens where it is told to connect.
    let closed = format!("--connect=tcp/127.0.0.1:{}", base + 1);
    refuse(
        &[
            "--run-id=7",
            &closed,
            "--startup-timeout=2",
            "--http=127.0.0.1:0",
        ],
        "the watcher cannot reach run 0x0000000000000007",
    );
}

/// Issue #27: a replay (`watch --trace`), `trials` and `sim` stop on
/// SIGINT and on SIGTERM, long before their work would end; `sim` leaves
/// a trace of whole rows, every tick from 0 to where it stopped.
#[test]
fn long_running_commands_stop_on_sigint_and_sigterm() {
    use std::io::BufRead;
    let trace = tmp("signals-trace.csv");
    sim(&["--ticks=2000"], &trace);
    let grid = tmp("signals-grid.toml");
    // 40 trials of about a second each: far longer than the wait below.
    let seeds: Vec<String> = (0..40).map(|s| s.to_string()).collect();
    std::fs::write(
        &grid,
        format!("ticks = 100000\nseeds = [{}]\n", seeds.join(", ")),
    )
    .unwrap();
    for signal in [libc::SIGINT, libc::SIGTERM] {
        let trials_out = tmp(&format!("signals-{signal}.csv"));
        let _ = std::fs::remove_file(&trials_out);
        let sim_out = tmp(&format!("signals-sim-{signal}.csv"));
        let _ = std::fs::remove_file(&sim_out);
        let commands: [(&str, Vec<std::ffi::OsString>); 3] = [
            // A replay of 200 run seconds at a thousandth of real time.
            (
                "watch --trace",
                vec![
                    "watch".into(),
                    "--trace".into(),
                    trace.clone().into(),
                    "--speed=0.001".into(),
                    "--http=127.0.0.1:0".into(),
                ],
            ),
            (
                "trials",
                vec![
                    "trials".into(),
                    "--config".into(),
                    grid.clone().into(),
                    "--out".into(),
                    trials_out.clone().into(),
                    "--threads=1".into(),
                ],
            ),
            // Ten million ticks: minutes, even in a release build.
            (
                "sim",
                vec![
                    "sim".into(),
                    "--ticks=10000000".into(),
                    "--out".into(),
                    sim_out.clone().into(),
                ],
            ),
        ];
        for (what, args) in commands {
            let mut child = Command::new(BIN)
                .args(&args)
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap();
            if what == "watch --trace" {
                // The handler is in place once the page is served.
                let mut first = String::new();
                std::io::BufReader::new(child.stdout.as_mut().unwrap())
                    .read_line(&mut first)
                    .unwrap();
                assert!(first.starts_with("watching trace"), "{first}");
            } else {
                // The handlers are in place before either file is made; a
                // sim is signalled once its trace holds rows (the file
                // grows in whole buffers), so that it has some to keep.
                let file = if what == "sim" { &sim_out } else { &trials_out };
                let lines = match what {
                    "sim" => 3,
                    _ => 0,
                };
                wait_for(Duration::from_secs(60), "the output file", || {
                    std::fs::read_to_string(file).is_ok_and(|t| t.lines().count() >= lines)
                });
            }
            let sent = Instant::now();
            // SAFETY: kill(2) on our own child's pid.
            #[allow(unsafe_code)]
            let r = unsafe { libc::kill(child.id() as i32, signal) };
            assert_eq!(r, 0);
            let mut status = None;
            while sent.elapsed() < Duration::from_secs(20) {
                if let Some(s) = child.try_wait().unwrap() {
                    status = Some(s);
                    break;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let Some(status) = status else {
                let _ = child.kill();
                panic!("{what} did not stop within 20 s of signal {signal}");
            };
            let out = child.wait_with_output().unwrap();
            let stderr = String::from_utf8_lossy(&out.stderr);
            if what == "trials" {
                // Interrupted: the trial under way finishes, the rest is left.
                assert!(stderr.contains("interrupted"), "{stderr}");
                assert!(!status.success());
            } else if what == "sim" {
                assert!(!status.success(), "{stderr}");
                assert!(
                    stderr.contains("interrupted: the trace") && !stderr.contains("panicked"),
                    "{stderr}"
                );
                let text = std::fs::read_to_string(&sim_out).unwrap();
                assert!(text.ends_with('\n'), "a cut last row");
                let rows = read_trace(&sim_out);
                let n = rows.k.len() as u64;
                assert!(n > 1 && n < 10_000_000, "{n} rows");
                assert_eq!(rows.k, (0..n).collect::<Vec<_>>());
                let last = format!("its rows up to tick {}", n - 1);
                assert!(stderr.contains(&last), "{last:?} not in {stderr}");
            } else {
                assert!(status.success(), "{status}: {stderr}");
            }
        }
    }
}

/// Any thread count: a 4-point grid on up to 1,024 threads starts only 4
/// and finishes; more than 1,024, or 0, is refused at once, naming it.
#[test]
fn trials_take_any_thread_count_or_refuse_it_at_once() {
    let grid = tmp("threads-grid.toml");
    std::fs::write(&grid, "ticks = 3\nq = [1, 2]\nseeds = [0, 1]\n").unwrap();
    for (threads, ok_) in [
        ("1024", true),
        ("1000000", false),
        ("0", false),
        ("18446744073709551615", false),
    ] {
        let out = tmp(&format!("threads-{threads}.csv"));
        let _ = std::fs::remove_file(&out);
        let o = run_with_timeout(
            Command::new(BIN)
                .args(["trials", "--config"])
                .arg(&grid)
                .arg("--out")
                .arg(&out)
                .arg(format!("--threads={threads}")),
            Duration::from_secs(60),
        );
        let err = String::from_utf8_lossy(&o.stderr);
        if ok_ {
            let text = ok(&o);
            assert!(text.starts_with("4 trials: 4 run now"), "{text}");
        } else {
            assert!(!o.status.success());
            assert_eq!(
                err.trim(),
                format!("error: invalid `threads`: must be an integer in 1..=1024, got {threads}")
            );
            assert!(!out.exists());
        }
    }
}

/// A grid over two recordings keeps them apart: each point's `game` cell
/// names its recording, so a resume runs the second one too and the
/// summary has a setting for each.
#[test]
fn a_grid_over_recordings_tells_them_apart() {
    let dir = tmp("grid-inputs");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    std::fs::copy(
        root.join("examples/games/robots-targets.toml"),
        dir.join("g.toml"),
    )
    .unwrap();
    let recording =
        std::fs::read_to_string(root.join("examples/inputs/robots-targets.csv")).unwrap();
    std::fs::write(dir.join("a.csv"), &recording).unwrap();
    std::fs::write(dir.join("b.csv"), recording.replace(",12.", ",13.")).unwrap();
    std::fs::write(
        dir.join("grid.toml"),
        "game = \"g.toml\"\ninputs = [\"a.csv\", \"b.csv\"]\nticks = 3\n",
    )
    .unwrap();
    let run = || {
        ok(&run_with_timeout(
            Command::new(BIN).current_dir(&dir).args([
                "trials",
                "--config=grid.toml",
                "--out=t.csv",
                "--summary=s.md",
            ]),
            Duration::from_secs(60),
        ))
    };
    let first = run();
    assert!(
        first.starts_with("2 trials: 2 run now, 0 already in"),
        "{first}"
    );
    let text = std::fs::read_to_string(dir.join("t.csv")).unwrap();
    assert!(
        text.contains("g.toml (inputs a.csv)") && text.contains("g.toml (inputs b.csv)"),
        "{text}"
    );
    // Resuming with one row lost runs that one again, not "already in".
    let kept: Vec<&str> = text.lines().take(2).collect();
    std::fs::write(dir.join("t.csv"), kept.join("\n") + "\n").unwrap();
    let again = run();
    assert!(
        again.starts_with("2 trials: 1 run now, 1 already in"),
        "{again}"
    );
    let summary = std::fs::read_to_string(dir.join("s.md")).unwrap();
    assert!(
        summary.contains("inputs a.csv") && summary.contains("inputs b.csv"),
        "{summary}"
    );
}

/// Messages that say what and where: a huge `sigma` shown short, the
/// recording's errors as `inputs`' (not the game's), `report_every` past
/// what a run file holds refused alike by sim and launch, and a game file
/// that starts with a UTF-8 byte-order mark read as if it had none.
#[test]
fn messages_name_the_entry_and_stay_short() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let game = |g: &str| root.join("examples/games").join(g).display().to_string();
    let refused = |args: &[String], want: &str| {
        let o = run_with_timeout(
            Command::new(BIN).args(args).arg("--ticks=3"),
            Duration::from_secs(60),
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?}");
        assert!(err.trim().starts_with(want), "{args:?}: {err}");
        assert!(err.trim().len() < 300, "{args:?}: {err}");
    };
    let s = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    refused(
        &s(&["sim", "--game", &game("constrained.toml"), "--sigma=1e300"]),
        "error: invalid `sigma`: must be below 2 / lambda_N of the graph's Laplacian for a game with shared constraints, got 1e300 (",
    );
    let bad = tmp("msg-bad.csv");
    std::fs::write(&bad, "t,bx,by\n0,1,1\n0,2,2\n").unwrap();
    refused(
        &s(&[
            "sim",
            "--game",
            &game("robots-targets.toml"),
            "--inputs",
            bad.to_str().unwrap(),
        ]),
        "error: invalid `inputs`: ",
    );
    refused(
        &s(&[
            "sim",
            "--game",
            &game("robots-targets.toml"),
            "--inputs=/nonexistent.csv",
        ]),
        "error: invalid `inputs`: /nonexistent.csv: cannot read it",
    );
    for command in ["sim", "launch"] {
        refused(
            &s(&[command, "--report-every=9223372036854775808"]),
            "error: invalid `report_every`: must be an integer in 1..=9223372036854775807, got 9223372036854775808",
        );
    }
    let bom = tmp("msg-bom.toml");
    let mut text = b"\xef\xbb\xbf".to_vec();
    text.extend(std::fs::read(game("nonlinear.toml")).unwrap());
    std::fs::write(&bom, text).unwrap();
    ok(&run_with_timeout(
        Command::new(BIN)
            .args(["sim", "--ticks=3", "--game"])
            .arg(&bom),
        Duration::from_secs(60),
    ));
}

/// Issue 38: `theory` refuses exactly what `sim` refuses (one validation
/// path, `Settings::validate`), here sets that are degenerate at the
/// run's tick 500 only (t = 50 at the default h = 0.1), which the game
/// file's 64 check instants miss; and the documented commands of
/// docs/constraints.md finish (each had run past 60 s in this profile).
#[test]
fn theory_and_sim_refuse_the_same_games_and_theory_finishes() {
    let head = "players = 2\ndim = 2\n[[cost]]\nplayer = 0\nJ = \"0.5*((x0_0 - 3)^2 + (x0_1 - 2)^2) + 0.1*(x0_0*x1_0 + x0_1*x1_1)\"\n[[cost]]\nplayer = 1\nJ = \"0.5*((x1_0 + 1)^2 + (x1_1 - 1)^2)\"\n";
    for (name, sets, needle) in [
        (
            "degenerate-normal.toml",
            "[[local]]\nplayer = 0\na = [\"t - 50\", \"0\"]\nb = \"1\"\n",
            "player 0: [[local]] 0: a: must not be zero, got zero at t = 50 (tick 500 of the run, h = 0.1)",
        ),
        (
            "degenerate-point.toml",
            "[[local]]\nplayer = 0\ncentre = [\"0\", \"0\"]\nradius = \"1\"\n[[local]]\nplayer = 0\na = [\"-1\", \"0\"]\nb = \"-(1 - 0.01*abs(t - 50))\"\n",
            "player 0: [[local]] 0, 1: the sets' intersection is empty at t = 50, or a single point",
        ),
    ] {
        let game = tmp(name);
        std::fs::write(&game, format!("{head}{sets}")).unwrap();
        let mut errors = Vec::new();
        for sub in ["sim", "theory"] {
            let out = run_with_timeout(
                Command::new(BIN).arg(sub).arg("--game").arg(&game),
                Duration::from_secs(60),
            );
            assert!(!out.status.success(), "{sub} {name} succeeded");
            let err = String::from_utf8_lossy(&out.stderr).to_string();
            assert!(err.contains(needle), "{sub} {name}: {err}");
            errors.push(err);
        }
        assert_eq!(errors[0], errors[1], "{name}");
    }
    for args in [
        vec![
            "--game",
            "examples/games/cournot-markets.toml",
            "--eps",
            "0.02",
            "--tau",
            "10",
            "--q",
            "1",
        ],
        vec!["--scenario", "cournot", "--players", "100"],
    ] {
        let out = run_with_timeout(
            Command::new(BIN)
                .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
                .arg("theory")
                .args(&args),
            Duration::from_secs(60),
        );
        let text = ok(&out);
        assert!(text.contains("Lemma 3"), "theory {args:?}: {text}");
    }
}

/// `args` signalled with SIGINT once `ready(pid)`: its exit status and
/// stderr, within 20 s of the signal.
fn interrupted_when(
    args: &[&std::ffi::OsStr],
    ready: impl Fn(u32) -> bool,
) -> (std::process::ExitStatus, String) {
    let mut command = Command::new(BIN);
    command.args(args).stdout(Stdio::null());
    let (status, _, stderr) = signalled_when(&mut command, libc::SIGINT, ready);
    (status, stderr)
}

/// Issue 38: SIGINT while `sim` or `launch` validates a game for seconds
/// (one player's 3,000 halfspaces checked at the run's instants; 10^5
/// aggregative players), or while `sim` builds its referee and runs its
/// first ticks, ends the command promptly with its interrupted message
/// and exit code 1 (it was killed by the signal before the run, with no
/// message), leaving no trace or a trace of whole rows.
#[test]
fn sigint_during_validation_or_the_first_ticks_stops_with_the_message() {
    let mut poly = String::from(
        "players = 2\ndim = 2\n[init]\nlow = -1.0\nhigh = 1.0\n[[cost]]\nplayer = 0\nJ = \"0.5*((x0_0 - 3 - 2*cos(0.1*t))^2 + (x0_1 - 3)^2) + 0.1*(x0_0*x1_0 + x0_1*x1_1)\"\n[[cost]]\nplayer = 1\nJ = \"0.5*((x1_0 - 1)^2 + (x1_1 - 1)^2) + 0.1*(x1_0*x0_0 + x1_1*x0_1)\"\n",
    );
    for k in 0..3000 {
        let a = 2.0 * std::f64::consts::PI * k as f64 / 3000.0;
        poly.push_str(&format!(
            "[[local]]\nplayer = 0\na = [\"{:?}\", \"{:?}\"]\nb = \"1\"\n",
            a.cos(),
            a.sin()
        ));
    }
    let poly_game = tmp("sigint-polygon.toml");
    std::fs::write(&poly_game, poly).unwrap();
    let example = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/games/aggregative.toml"),
    )
    .unwrap();
    let big = tmp("sigint-aggregative.toml");
    std::fs::write(&big, example.replace("players = 1000", "players = 100000")).unwrap();
    let trace = tmp("sigint-trace.csv");
    let _ = std::fs::remove_file(&trace);
    let os = |s: &str| std::ffi::OsString::from(s);
    let ticks = os("--ticks=100000");
    for (what, game) in [("sim", &poly_game), ("launch", &poly_game), ("sim", &big)] {
        let args = [
            os(what),
            os("--game"),
            game.clone().into(),
            ticks.clone(),
            os("--out"),
            trace.clone().into(),
        ];
        let args: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
        let (status, stderr) = interrupted_when(&args, |pid| catches(pid, &[libc::SIGINT]));
        // 128 + SIGINT, as a shell gives a command the signal killed.
        assert_eq!(
            status.code(),
            Some(130),
            "{what} {}: {status}: {stderr}",
            game.display()
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
        // 10^5 players validate in seconds: a loaded machine may be past
        // it when the signal lands.
        let before =
            stderr.contains("error: interrupted before the run began: nothing was written");
        let after = stderr.contains(&format!(
            "error: interrupted: the trace {} holds ",
            trace.display()
        ));
        assert!(
            before || (after && game == &big),
            "{what} {}: {stderr}",
            game.display()
        );
        if before {
            assert!(!trace.exists(), "{what} wrote a trace");
        }
        let _ = std::fs::remove_file(&trace);
    }
    // Once the trace exists: the referee is being built or ticks run.
    let args = [
        os("sim"),
        os("--game"),
        big.clone().into(),
        ticks.clone(),
        os("--out"),
        trace.clone().into(),
    ];
    let args: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
    let (status, stderr) = interrupted_when(&args, |_| trace.exists());
    assert_eq!(status.code(), Some(130), "{status}: {stderr}");
    assert!(
        stderr.contains(&format!(
            "error: interrupted: the trace {} holds ",
            trace.display()
        )),
        "{stderr}"
    );
    let text = std::fs::read_to_string(&trace).unwrap();
    assert!(text.starts_with("k,t,") && text.ends_with('\n'), "{text}");
    let rows = text.lines().count() as u64 - 1;
    let want = match rows {
        0 => "holds no row".to_string(),
        n => format!("holds its rows up to tick {}", n - 1),
    };
    assert!(stderr.contains(&want), "{want:?} not in {stderr}");
}
