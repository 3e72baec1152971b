//! The `nashtrack` binary: the definition of the command line and glue to
//! the simulator and the networked runtime.

mod args;
mod net;
mod progress;

use std::fs::File;
use std::io::{BufWriter, Write};
use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use nashtrack_core::{Coordinator, Row};
use nashtrack_sim::trace::TraceWriter;
use nashtrack_sim::Simulation;

use args::{Cli, Command};

fn main() -> ExitCode {
    let cli = Cli::parse();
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
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Sim { run, out } => sim(&run, &out),
        Command::Theory { run } => {
            let spec = run.spec()?;
            println!("{}", spec.game.describe());
            let t = nashtrack_core::theory::analyse(&spec)?;
            print!("{}", t.render());
            Ok(())
        }
        Command::Player { id, run, net } => net::player(id, &run, &net),
        Command::Coordinator {
            run,
            net,
            out,
            realtime,
            tick_timeout,
        } => net::coordinator(net::CoordinatorArgs {
            run: &run,
            net: &net,
            out: &out,
            realtime,
            tick_timeout,
        }),
        Command::Launch {
            run,
            out,
            realtime,
            base_port,
            tick_timeout,
            run_id,
        } => net::launch(net::LaunchArgs {
            run: &run,
            out: &out,
            realtime,
            base_port,
            tick_timeout,
            run_id,
        }),
        Command::Router {
            listen,
            zenoh_config,
        } => net::router(&listen, zenoh_config.as_deref()),
        Command::Reproduce { out_dir, quick } => reproduce(&out_dir, quick),
        Command::Plot { traces, out } => plot(&traces, &out),
    }
}

/// Summary statistics of a trace, printed at the end of every run.
#[derive(Debug, Default)]
pub struct Summary {
    pub rows: u64,
    pub first: Option<Row>,
    pub last: Option<Row>,
    /// Maximum tracking error over the last half of the run.
    pub tail_max: f64,
    pub tail_mean: f64,
    tail_n: u64,
    half: u64,
}

impl Summary {
    pub fn new(ticks: u64) -> Self {
        Summary {
            half: ticks / 2,
            ..Default::default()
        }
    }

    pub fn add(&mut self, r: &Row) {
        self.rows += 1;
        self.first = self.first.or(Some(*r));
        self.last = Some(*r);
        if r.k >= self.half {
            self.tail_max = self.tail_max.max(r.tracking_error);
            self.tail_n += 1;
            self.tail_mean += (r.tracking_error - self.tail_mean) / self.tail_n as f64;
        }
    }

    pub fn print(&self) {
        if let Some(l) = self.last {
            println!("ticks run            {}", self.rows.saturating_sub(1));
            if let Some(f) = self.first {
                println!(
                    "initial tracking err {:.6e}, consensus err {:.6e}",
                    f.tracking_error, f.consensus_error
                );
            }
            println!(
                "final tracking error {:.6e} (t = {})",
                l.tracking_error, l.t
            );
            println!("final consensus err. {:.6e}", l.consensus_error);
            println!(
                "tracking error over k >= {}: mean {:.6e}, max {:.6e}",
                self.half, self.tail_mean, self.tail_max
            );
        }
    }
}

fn sim(run: &args::RunArgs, out: &std::path::Path) -> anyhow::Result<()> {
    let spec = run.spec()?;
    let file =
        File::create(out).with_context(|| format!("cannot create trace {}", out.display()))?;
    let mut trace = TraceWriter::new(BufWriter::new(file))?;
    let mut sim = Simulation::new(&spec)?;
    let bar = progress::ticks(spec.settings.ticks, "sim");
    let mut summary = Summary::new(spec.settings.ticks);
    let mut io_error = None;
    let result = sim.run(&mut |r: &Row, _: &Coordinator| {
        summary.add(r);
        if r.k % 256 == 0 {
            bar.set_position(r.k);
        }
        if io_error.is_none() {
            if let Err(e) = trace.write(r) {
                io_error = Some(e);
            }
        }
    });
    bar.finish_and_clear();
    let mut w = trace
        .finish()
        .with_context(|| format!("cannot write trace {}", out.display()))?;
    w.flush()?;
    if let Some(e) = io_error {
        return Err(e).with_context(|| format!("cannot write trace {}", out.display()));
    }
    result?;
    println!("{}", spec.game.describe());
    summary.print();
    println!("trace                {}", out.display());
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
        println!(
            "[{}] {} -- measured: {}",
            c.verdict.text(),
            c.claim,
            c.measured
        );
    }
    println!("wrote {} files into {}", report.files.len(), dir.display());
    Ok(())
}

fn plot(traces: &[std::path::PathBuf], out: &std::path::Path) -> anyhow::Result<()> {
    let mut loaded = Vec::new();
    for p in traces {
        let f = File::open(p).with_context(|| format!("cannot open trace {}", p.display()))?;
        let rows = nashtrack_sim::trace::read(std::io::BufReader::new(f))
            .with_context(|| format!("invalid trace {}", p.display()))?;
        if rows.is_empty() {
            anyhow::bail!("trace {} has no rows", p.display());
        }
        let name = p
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        loaded.push((name, rows));
    }
    for f in nashtrack_report::reproduce::plot_traces(&loaded, out)? {
        println!("wrote {}", f.display());
    }
    Ok(())
}
