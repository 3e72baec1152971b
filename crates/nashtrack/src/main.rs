//! The `nashtrack` binary: the definition of the command line and glue to
//! the simulator and the networked runtime.

mod args;
mod clobber;
mod interrupt;
mod jitter;
mod net;
mod output;
mod progress;
mod sched;
mod watch;

use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use nashtrack_core::{Coordinator, Row};
use nashtrack_sim::Simulation;

use args::{Cli, Command};
use output::TraceSink;

fn main() -> ExitCode {
    let cli = Cli::parse();
    if offline(&cli.command) {
        quiet_on_closed_stdout();
    }
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "warn,zenoh=error".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if !told_by_the_coordinator(&e) {
                eprintln!("error: {e:#}");
            }
            interrupt::exit_code().map_or(ExitCode::FAILURE, ExitCode::from)
        }
    }
}

/// Whether `e` is a player process's stop by the coordinator for a failed
/// run, under `launch`: the coordinator prints why, once for every player,
/// so the players say nothing more (they still exit non-zero). A player
/// run by hand or in a container still says it.
fn told_by_the_coordinator(e: &anyhow::Error) -> bool {
    std::env::var_os(net::LAUNCHED).is_some()
        && e.chain().any(|c| {
            matches!(
                c.downcast_ref::<nashtrack_net::NetError>(),
                Some(nashtrack_net::NetError::Aborted { .. })
            )
        })
}

/// Commands that open no socket: their output may go to a pipe that closes
/// early (`nashtrack trials ... | head`).
fn offline(c: &Command) -> bool {
    matches!(
        c,
        Command::Sim { .. }
            | Command::Theory { .. }
            | Command::Trials { .. }
            | Command::Predictors
            | Command::Reproduce { .. }
            | Command::Plot { .. }
    )
}

/// Restores the default action of SIGPIPE, so that writing to a closed
/// pipe ends the process quietly, as other command-line tools do, instead
/// of panicking in `println!`. Only for offline commands: a networked
/// process must get `EPIPE` from a closed socket, not be killed by it.
#[allow(unsafe_code)]
fn quiet_on_closed_stdout() {
    // SAFETY: `signal` with `SIG_DFL` changes one signal's disposition and
    // touches no memory of ours; it runs before any thread is started.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Sim {
            run,
            out,
            trace_strategies,
            links,
            faults,
            summary_json,
        } => sim(
            &run,
            out.as_deref(),
            trace_strategies,
            &links,
            &faults,
            summary_json.as_deref(),
        ),
        Command::Theory { run } => theory(&run),
        Command::Player { id, process: p } => {
            p.sched.apply()?;
            net::player(id, &p.run, &p.net)
        }
        Command::Host { ids, process: p } => {
            p.sched.apply()?;
            net::host(&ids, &p.run, &p.net)
        }
        Command::Coordinator { process: p, ticks } => {
            p.sched.apply()?;
            net::coordinator(net::CoordinatorArgs {
                run: &p.run,
                net: &p.net,
                ticks: &ticks,
            })
        }
        Command::Launch {
            run,
            sched,
            ticks,
            base_port,
            run_id,
            secure,
            secrets_dir,
            transport,
            link,
            hosts,
            router,
            watch,
            watch_linger,
        } => {
            // Fails early, with the reason, if the children could not do it.
            sched.apply()?;
            net::launch(net::LaunchArgs {
                run: &run,
                sched: &sched,
                ticks: &ticks,
                base_port,
                run_id,
                secure,
                secrets_dir: secrets_dir.as_deref(),
                transport,
                link,
                hosts,
                router,
                watch: watch.as_deref(),
                watch_linger,
            })
        }
        Command::Watch {
            net,
            startup_timeout,
            http,
            trace,
            speed,
        } => watch::watch(&net, startup_timeout, &http, trace.as_deref(), speed),
        Command::Router {
            listen,
            zenoh_config,
            dictionary,
            acl,
            run_id,
            players,
            tls,
        } => net::router(net::RouterArgs {
            listen: &listen,
            config: zenoh_config.as_deref(),
            dictionary: dictionary.as_deref(),
            acl: acl.then_some((run_id, players)),
            tls: tls.files(),
        }),
        Command::Secrets {
            dir,
            players,
            hosts,
        } => {
            use nashtrack_core::settings::{MAX_PLAYERS, MIN_PLAYERS};
            if !(MIN_PLAYERS..=MAX_PLAYERS).contains(&players) {
                anyhow::bail!(
                    "invalid `players`: must be an integer in {MIN_PLAYERS}..={MAX_PLAYERS}, got {players}"
                );
            }
            let s = nashtrack_net::security::Secrets::generate(&dir, players, &hosts)?;
            println!(
                "wrote {}, {} credential files, the run's CA {} and a certificate for each process and the router into {}",
                s.dictionary().display(),
                players + 2,
                s.ca().display(),
                dir.display()
            );
            Ok(())
        }
        Command::Jitter { h, seconds, sched } => {
            sched.apply()?;
            jitter(h, seconds)
        }
        Command::Reproduce { out_dir, quick } => reproduce(&out_dir, quick),
        Command::Plot { traces, out } => plot(&traces, &out),
        c @ Command::Trials { .. } => trials_command(c),
        Command::Predictors => {
            for (name, what) in nashtrack_core::predictor::catalogue() {
                println!("{name:<12} {what}");
            }
            Ok(())
        }
    }
}

fn sim(
    run: &args::RunArgs,
    out: Option<&std::path::Path>,
    trace_strategies: bool,
    links: &args::LinkArgs,
    player_faults: &args::SimFaultArgs,
    summary_json: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    // Before the game is validated (seconds for a large one): a signal
    // from then on ends the run between ticks, with every row so far
    // written out whole, or within the grace wherever it is
    // (`interrupt`).
    interrupt::flag("interrupted")?;
    let spec = run.spec()?;
    let faults = links.faults()?;
    let schedule = player_faults.faults(spec.settings())?;
    clobber::RunFiles::new()
        .settings(run.config.as_deref(), &run.fields, spec.settings())
        .maybe_output("--out", out)
        .maybe_output("--summary-json", summary_json)
        .check()?;
    let sink = TraceSink::create(out, &spec, trace_strategies, "sim")?;
    let stop = interrupt::flag("interrupted: stopping after this tick")?;
    // The trace is the handler's to close while a tick is under way: it
    // takes the lock every row is written under, so that it sees whole rows.
    let sink = std::sync::Arc::new(std::sync::Mutex::new(Some(sink)));
    let held = sink.clone();
    let trace = out.map(std::path::Path::to_path_buf);
    interrupt::on_stuck(move || {
        let mut held = held.lock().unwrap_or_else(|e| e.into_inner());
        Some(held.as_mut()?.interrupted(trace.as_deref()))
    });
    let mut sim = match faults {
        Some(f) => Simulation::with_faults(&spec, f)?,
        None => Simulation::new(&spec)?,
    }
    .with_strategies(trace_strategies);
    if let Some((schedule, policy)) = schedule {
        sim = sim.with_player_faults(schedule, policy)?;
    }
    if links.adversary > 0.0 {
        sim = sim.with_adversary(links.adversary, links.fault_seed);
    }
    let row = |r: &Row, _: &Coordinator| {
        let mut sink = sink.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(sink) = sink.as_mut() {
            sink.row(r);
        }
    };
    let result = sim.run_while(&mut { row }, || {
        !stop.load(std::sync::atomic::Ordering::Relaxed)
    });
    let sink = sink.lock().unwrap_or_else(|e| e.into_inner()).take();
    let summary = sink.context("the trace was closed")?.finish()?;
    let whole = match result {
        Ok(whole) => whole,
        Err(e) => {
            // As `launch`: the summary is written with the failure set.
            let report = output::RunReport {
                failure: Some(e.to_string()),
                ..sim_report(&sim, &summary)
            };
            output::write_report(&report, summary_json)?;
            return Err(e.into());
        }
    };
    if !whole {
        anyhow::bail!(
            "{}",
            output::interrupted(out, summary.last.as_ref().map(|r| r.k))
        );
    }
    println!("{}", spec.game().describe());
    output::print_summary(&summary);
    println!(
        "exchanges per tick  {} ({} prediction rounds + {} correction steps)",
        spec.steps_per_tick(),
        spec.settings().predictor.rounds(),
        spec.settings().tau
    );
    if faults.is_some() {
        let s = sim.link_stats();
        let degraded: u64 = sim.players().iter().map(|p| p.degraded_steps()).sum();
        println!(
            "links: {} iterates sent, {} dropped, {} delayed ({} arrived stale), {} refused as too far ahead; {} deadlines; {} degraded correction steps",
            s.sent, s.dropped, s.delayed, s.arrived_stale, s.rejected, s.deadlines, degraded
        );
    }
    let referee = sim.coordinator();
    output::print_faults(referee.degraded_ticks(), referee.absences());
    if let Some(a) = sim.adversary_stats() {
        let reasons: Vec<String> = a.refused.iter().map(|(r, n)| format!("{r}: {n}")).collect();
        println!(
            "adversary: {} hostile inputs, {} refused ({})",
            a.sent,
            a.refused_total(),
            reasons.join(", ")
        );
    }
    output::print_trace(out);
    output::write_report(&sim_report(&sim, &summary), summary_json)
}

/// `theory`: the game and its analysis, printed at once when whole. The
/// first SIGINT or SIGTERM stops it between two instants of the analysis,
/// or within the grace (validating a large game), with nothing printed
/// (`interrupt`).
fn theory(run: &args::RunArgs) -> anyhow::Result<()> {
    const NOTHING: &str = "interrupted: nothing was written";
    let stop = interrupt::flag("interrupted")?;
    interrupt::on_stuck(|| Some(NOTHING.to_string()));
    let spec = run.spec()?;
    let go = || !stop.load(std::sync::atomic::Ordering::Relaxed);
    let Some(t) = nashtrack_core::theory::analyse_while(&spec, &mut { go })? else {
        anyhow::bail!("{NOTHING}");
    };
    // One write of a few lines: the handler leaves it to end.
    interrupt::on_stuck(|| None);
    print!("{}\n{}", spec.game().describe(), t.render());
    if !go() {
        anyhow::bail!("interrupted: the analysis above is whole");
    }
    Ok(())
}

/// `sim --summary-json`'s report of `sim`, whose rows `summary` holds.
fn sim_report(sim: &Simulation, summary: &output::Summary) -> output::RunReport {
    let referee = sim.coordinator();
    let mut report = output::RunReport::new("sim", summary);
    report.degraded_ticks = referee.degraded_ticks().to_vec();
    report.absences = referee
        .absences()
        .iter()
        .map(output::AbsenceReport::from)
        .collect();
    if let Some(a) = sim.adversary_stats() {
        report.adversary_refused = a.refused.iter().map(|(k, v)| (k.to_string(), *v)).collect();
    }
    report
}

fn jitter(h: f64, seconds: f64) -> anyhow::Result<()> {
    use nashtrack_core::settings::shown;
    if !(1e-4..=1.0).contains(&h) {
        anyhow::bail!(
            "invalid `h`: must be in 0.0001..=1 seconds, got {}",
            shown(h)
        );
    }
    if !(seconds > 0.0 && seconds <= 3600.0) {
        anyhow::bail!(
            "invalid `seconds`: must be in (0, 3600], got {}",
            shown(seconds)
        );
    }
    let periods = (seconds / h).round().max(1.0) as u64;
    let h = std::time::Duration::from_secs_f64(h);
    eprintln!(
        "probing {periods} periods of {:.3} ms on every core ...",
        h.as_secs_f64() * 1e3
    );
    print!("{}", jitter::run(h, periods).render());
    Ok(())
}

fn reproduce(dir: &std::path::Path, quick: bool) -> anyhow::Result<()> {
    use nashtrack_report::reproduce::{self, Options};
    let opts = if quick {
        Options::quick()
    } else {
        Options::full()
    };
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(1),
        indicatif::ProgressDrawTarget::stderr_with_hz(10),
    );
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let progress = |stage: &str, done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        bar.set_message(stage.to_string());
    };
    let report = reproduce::reproduce(dir, &opts, &progress)?;
    bar.finish_and_clear();
    for c in &report.claims {
        println!("{}\n  {}", c.claim, c.verdict_text());
        if let Some(o) = c.ours_text() {
            println!("  {o}");
        }
    }
    println!("wrote {} files into {}", report.files.len(), dir.display());
    Ok(())
}

/// `trials` and `trials merge`.
fn trials_command(c: Command) -> anyhow::Result<()> {
    match c {
        Command::Trials {
            merge:
                Some(args::TrialsCommand::Merge {
                    pieces,
                    out,
                    summary,
                    best_over,
                    config,
                    inputs,
                }),
            ..
        } => trials_merge(
            &pieces,
            &out,
            summary.as_deref(),
            &best_over,
            config.as_deref().map(|c| (c, inputs.as_deref())),
        ),
        Command::Trials {
            merge: None,
            config,
            shard,
            inputs,
            out,
            summary,
            threads,
            best_over,
        } => trials(
            // Required by clap when there is no subcommand.
            &config.context("--config is required")?,
            shard,
            inputs.as_deref(),
            &out.context("--out is required")?,
            summary.as_deref(),
            threads,
            &best_over,
        ),
        _ => anyhow::bail!("not the trials command"),
    }
}

fn trials(
    config: &std::path::Path,
    shard: Option<nashtrack_report::trials::Shard>,
    inputs: Option<&str>,
    out: &std::path::Path,
    summary: Option<&std::path::Path>,
    threads: Option<usize>,
    best_over: &[String],
) -> anyhow::Result<()> {
    use nashtrack_report::trials;
    // Ctrl-C or SIGTERM, as every long-running command: before the grid
    // is read and validated, within the grace (`interrupt`); from the
    // first trial, the trials under way finish.
    interrupt::flag("interrupted")?;
    let grid = read_grid(config, inputs)?;
    trial_files(config, inputs.is_some(), &grid, out, summary).check()?;
    let threads = trial_threads(threads)?;
    // Ctrl-C or SIGTERM, as every long-running command: the trials under
    // way are cancelled between two ticks, and the command says which.
    let stop = interrupt::flag("interrupted: cancelling the trials under way")?;
    interrupt::on_stuck(|| None);
    let bar = progress::count(grid.trials.len() as u64, "trials");
    let show = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let (outcome, what) = match shard {
        None => (
            trials::run_grid(&grid, out, threads, &show, &stop)?,
            format!("{} trials", grid.trials.len()),
        ),
        Some(s) => {
            let fingerprint = trials::grid_fingerprint(&grid);
            (
                trials::run_shard(&grid, &fingerprint, s, out, threads, &show, &stop)?,
                format!(
                    "shard {s} of {} trials ({} of them, grid {fingerprint})",
                    grid.trials.len(),
                    s.trials(grid.trials.len()).count(),
                ),
            )
        }
    };
    bar.finish_and_clear();
    // In the grid's order, whatever order the runs finished in: the
    // summary does not depend on the threads (nor on the shards).
    let outcome = trials::Outcome {
        rows: trials::in_grid_order(&grid, outcome.rows),
        ..outcome
    };
    let failed = outcome
        .rows
        .iter()
        .filter(|r| !r.status.completed())
        .count();
    println!(
        "{what}: {} run now, {} already in {}, {} left (interrupted); {} of {} rows did not finish{}",
        outcome.ran,
        outcome.skipped,
        out.display(),
        outcome.left,
        failed,
        outcome.rows.len(),
        blown_up(&outcome.rows)
    );
    if let Some(md) = summary {
        for f in trials::write_summary(&outcome.rows, md, best_over)? {
            println!("wrote {}", f.display());
        }
    }
    if outcome.left > 0 {
        anyhow::bail!(
            "interrupted: {}, {} not started; {} holds the finished trials' rows, whole: run the same command again to resume (it runs the {} left)",
            cancelled_text(&outcome.cancelled),
            outcome.left - outcome.cancelled.len(),
            out.display(),
            outcome.left
        );
    }
    Ok(())
}

/// Which trials a signal cancelled, by their index in the grid.
fn cancelled_text(cancelled: &[usize]) -> String {
    const SHOWN: usize = 8;
    let mut list: Vec<String> = cancelled.iter().take(SHOWN).map(usize::to_string).collect();
    if cancelled.len() > SHOWN {
        list.push(format!("and {} more", cancelled.len() - SHOWN));
    }
    match cancelled.len() {
        0 => "no trial under way".into(),
        1 => format!(
            "cancelled trial {} of the grid (under way, not written)",
            list[0]
        ),
        _ => format!(
            "cancelled trials {} of the grid, counted from 0 (under way, not written)",
            list.join(", ")
        ),
    }
}

/// The most worker threads `trials --threads` takes: far more than any
/// machine's cores (a trial is pure computation), few enough to start in
/// moments. A grid never gets more threads than it has trials.
const MAX_TRIAL_THREADS: usize = 1024;

/// `--threads` as given, or every core.
fn trial_threads(given: Option<usize>) -> anyhow::Result<usize> {
    match given {
        None => Ok(std::thread::available_parallelism().map_or(1, |n| n.get())),
        Some(t) if (1..=MAX_TRIAL_THREADS).contains(&t) => Ok(t),
        Some(t) => anyhow::bail!(
            "invalid `threads`: must be an integer in 1..={MAX_TRIAL_THREADS}, got {t}"
        ),
    }
}

/// What a trials grid reads (the grid, every game file and recording of
/// its points) and writes (the CSV, the summary and its figure).
fn trial_files(
    config: &std::path::Path,
    inputs_flag: bool,
    grid: &nashtrack_report::trials::Grid,
    out: &std::path::Path,
    summary: Option<&std::path::Path>,
) -> clobber::RunFiles {
    let mut files = clobber::RunFiles::new();
    files.input("--config", config);
    let in_grid = |key: &str| format!("`{key}` in {}", config.display());
    let mut seen = std::collections::BTreeSet::new();
    for t in &grid.trials {
        let Some(g) = &t.settings.game else { continue };
        if seen.insert(g.path.clone()) {
            files.input(in_grid("game"), &g.path);
        }
        if let Some(nashtrack_core::settings::InputsText::Recording { path, .. }) =
            g.inputs.as_deref()
        {
            if seen.insert(path.clone()) {
                match inputs_flag {
                    true => files.input("--inputs", path),
                    false => files.input(in_grid("inputs"), path),
                };
            }
        }
    }
    files.output("--out", out);
    if let Some(md) = summary {
        files
            .output("--summary", md)
            .figure("--summary", &md.with_extension(""));
    }
    files
}

/// A grid file as `trials --config FILE [--inputs FILE.csv]` reads it.
fn read_grid(
    config: &std::path::Path,
    inputs: Option<&str>,
) -> anyhow::Result<nashtrack_report::trials::Grid> {
    let text = args::read_text(config)
        .map_err(|e| anyhow::anyhow!("grid file {}: {e}", config.display()))?;
    nashtrack_report::trials::Grid::parse_with_inputs(&text, inputs)
        .with_context(|| format!("{}", config.display()))
}

fn trials_merge(
    pieces: &[std::path::PathBuf],
    out: &std::path::Path,
    summary: Option<&std::path::Path>,
    best_over: &[String],
    grid: Option<(&std::path::Path, Option<&str>)>,
) -> anyhow::Result<()> {
    use nashtrack_report::trials;
    let grid = match grid {
        Some((config, inputs)) => Some((config.display().to_string(), read_grid(config, inputs)?)),
        None => None,
    };
    let mut outputs = vec![("--out", out.to_path_buf())];
    if let Some(md) = summary {
        outputs.push(("--summary", md.to_path_buf()));
        for ext in ["svg", "png"] {
            outputs.push(("--summary's figure", md.with_extension(ext)));
        }
    }
    let named: Vec<(&str, &std::path::Path)> =
        outputs.iter().map(|(f, p)| (*f, p.as_path())).collect();
    trials::check_outputs(&named, pieces)?;
    let merged = trials::merge(pieces, grid.as_ref().map(|(f, g)| (f.as_str(), g)))?;
    trials::write_merged(out, &merged.rows)?;
    let failed = merged.rows.iter().filter(|r| !r.status.completed()).count();
    println!(
        "merged {} pieces ({} shards of grid {}): {} trials into {}; {failed} did not finish{}",
        pieces.len(),
        merged.shards,
        merged.grid_fingerprint,
        merged.rows.len(),
        out.display(),
        blown_up(&merged.rows)
    );
    if let Some(md) = summary {
        for f in trials::write_summary(&merged.rows, md, best_over)? {
            println!("wrote {}", f.display());
        }
    }
    Ok(())
}

/// `plot`: the figure's two files, drawn under temporary names and
/// renamed into place together. The first SIGINT or SIGTERM stops it
/// between two traces read, before the renames, or within the grace
/// (drawing), with the temporary files removed: `STEM.svg` and
/// `STEM.png` are both new and whole, or neither was written
/// (`interrupt`).
fn plot(traces: &[std::path::PathBuf], out: &std::path::Path) -> anyhow::Result<()> {
    use std::sync::atomic::Ordering;
    const NOTHING: &str = "interrupted: nothing was written";
    let stop = interrupt::flag("interrupted")?;
    interrupt::on_stuck(|| Some(NOTHING.to_string()));
    let mut files = clobber::RunFiles::new();
    for p in traces {
        files.input("trace", p);
    }
    files.figure("--out", out).check()?;
    let finals = [out.with_extension("svg"), out.with_extension("png")];
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let partial = out.with_file_name(format!(".{name}.{}.partial", std::process::id()));
    let temps = [partial.with_extension("svg"), partial.with_extension("png")];
    // What is renamed into place so far, under the lock the renames take.
    let renamed = std::sync::Arc::new(std::sync::Mutex::new(false));
    let said = {
        let finals = finals.clone();
        move |renamed: bool| match renamed {
            true => format!(
                "interrupted: wrote {} and {} whole",
                finals[0].display(),
                finals[1].display()
            ),
            false => NOTHING.to_string(),
        }
    };
    {
        let (renamed, temps, said) = (renamed.clone(), temps.clone(), said.clone());
        interrupt::on_stuck(move || {
            let renamed = renamed.lock().unwrap_or_else(|e| e.into_inner());
            for t in &temps {
                let _ = std::fs::remove_file(t);
            }
            Some(said(*renamed))
        });
    }
    let stopped = || stop.load(Ordering::Relaxed);
    let mut loaded = Vec::new();
    for p in traces {
        if stopped() {
            anyhow::bail!("{NOTHING}");
        }
        let rows = read_trace(p)?;
        if rows.is_empty() {
            anyhow::bail!("trace {} has no rows", p.display());
        }
        let name = p
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        loaded.push((name, rows));
    }
    if stopped() {
        anyhow::bail!("{NOTHING}");
    }
    let drawn = nashtrack_report::reproduce::plot_traces(&loaded, &partial);
    let mut done = renamed.lock().unwrap_or_else(|e| e.into_inner());
    let moved = drawn.map_err(anyhow::Error::from).and_then(|drawn| {
        if stopped() {
            anyhow::bail!("{NOTHING}");
        }
        for (from, to) in drawn.iter().zip(&finals) {
            std::fs::rename(from, to).with_context(|| format!("cannot write {}", to.display()))?;
        }
        *done = true;
        Ok(())
    });
    drop(done);
    if let Err(e) = moved {
        for t in &temps {
            let _ = std::fs::remove_file(t);
        }
        return Err(e);
    }
    for f in &finals {
        println!("wrote {}", f.display());
    }
    if stopped() {
        anyhow::bail!("{}", said(true));
    }
    Ok(())
}

/// Reads a trace a user names (`plot`, `watch --trace`), up to
/// [`nashtrack_sim::files::MAX_TRACE_BYTES`].
fn read_trace(p: &std::path::Path) -> anyhow::Result<Vec<Row>> {
    let text = nashtrack_sim::files::read_text(p, nashtrack_sim::files::MAX_TRACE_BYTES)
        .map_err(|e| anyhow::anyhow!("trace {}: {e}", p.display()))?;
    nashtrack_sim::trace::read(text.as_bytes())
        .with_context(|| format!("invalid trace {}", p.display()))
}

/// `, N blew up` for rows that ran to the end but blew up (nothing when
/// none did): they are no `ok` trial either.
fn blown_up(rows: &[nashtrack_report::trials::TrialRow]) -> String {
    match rows
        .iter()
        .filter(|r| r.status.completed() && !r.status.is_ok())
        .count()
    {
        0 => String::new(),
        n => format!(", {n} blew up"),
    }
}

#[cfg(test)]
mod tests {
    proptest::proptest! {
        /// Every thread count is taken as it is or refused naming
        /// `threads` and the range, at once.
        #[test]
        fn any_thread_count_is_taken_or_refused(t in proptest::num::usize::ANY) {
            match super::trial_threads(Some(t)) {
                Ok(n) => proptest::prop_assert!(n == t && (1..=super::MAX_TRIAL_THREADS).contains(&t)),
                Err(e) => {
                    proptest::prop_assert!(t == 0 || t > super::MAX_TRIAL_THREADS);
                    proptest::prop_assert_eq!(
                        e.to_string(),
                        format!("invalid `threads`: must be an integer in 1..=1024, got {t}")
                    );
                }
            }
        }
    }
}
