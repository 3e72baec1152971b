//! Command-line definitions and the TOML run file.

// The doc comments here are the flags' help, read in a terminal:
// `xstar_<i>_<c>` is a column name there, not HTML.
#![allow(rustdoc::invalid_html_tags)]

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use nashtrack_core::{policy, RunFile, RunSpec, Settings};

#[derive(Debug, Parser)]
#[command(
    name = "nashtrack",
    version,
    about = "Distributed prediction-correction tracking of time-varying Nash equilibria (DPCA)"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// `nashtrack trials merge`.
#[derive(Debug, Subcommand)]
pub enum TrialsCommand {
    /// Join the shard files of one grid (`trials --shard K/N`) into the
    /// trials file and summary an unsharded run writes: refused unless the
    /// pieces come from one grid, hold each run once and every run.
    Merge {
        /// The shard files (`part-*.csv`).
        #[arg(required = true)]
        pieces: Vec<PathBuf>,
        /// The trials CSV to write (a new file).
        #[arg(long)]
        out: PathBuf,
        /// Also write the Markdown summary here, with a figure next to it.
        #[arg(long)]
        summary: Option<PathBuf>,
        /// As for `trials`: in the summary, the best value of this setting
        /// per setting of the others (repeatable).
        #[arg(long)]
        best_over: Vec<String>,
        /// The grid file the pieces were run from (optional): the pieces
        /// must be of it, and missing runs are named by point and seed.
        #[arg(long)]
        config: Option<PathBuf>,
        /// As for `trials`, with `--config`: the recording every point
        /// reads.
        #[arg(long, value_name = "FILE.csv", requires = "config")]
        inputs: Option<String>,
    },
}

/// `--shard K/N`.
fn parse_shard(text: &str) -> Result<nashtrack_report::trials::Shard, String> {
    nashtrack_report::trials::Shard::parse(text)
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the players and the coordinator in one process (deterministic).
    Sim {
        #[command(flatten)]
        run: RunArgs,
        /// Trace CSV to write, one row per tick (none when not given).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Add the columns xstar_<i>_<c> (the referee's x*(t_k)) and
        /// x_<i>_<c> (player i's own strategy as it reports it) to the trace.
        #[arg(long)]
        trace_strategies: bool,
        #[command(flatten)]
        links: LinkArgs,
        #[command(flatten)]
        faults: SimFaultArgs,
        /// Also write the run's outcome as JSON here.
        #[arg(long)]
        summary_json: Option<PathBuf>,
    },
    /// Print the constants of Lemma 3 and Theorem 1 for these settings.
    Theory {
        #[command(flatten)]
        run: RunArgs,
    },
    /// One player process: its own cost and estimate, over Zenoh.
    Player {
        /// This player's id, 0..N-1.
        #[arg(long)]
        id: u32,
        #[command(flatten)]
        process: ProcessArgs,
    },
    /// Several players in one process over one Zenoh session, each its own
    /// state machine with its own keys and tokens; iterates between them
    /// never leave the process.
    Host {
        /// The players: `A..B` (B excluded), `A..=B`, or a comma-separated
        /// list of ids and ranges.
        #[arg(long)]
        ids: String,
        #[command(flatten)]
        process: ProcessArgs,
    },
    /// The coordinator process: ticks, reports, errors, trace.
    Coordinator {
        #[command(flatten)]
        process: ProcessArgs,
        #[command(flatten)]
        ticks: TickArgs,
    },
    /// Spawn N players and a coordinator on localhost and run to the end.
    Launch {
        #[command(flatten)]
        run: RunArgs,
        #[command(flatten)]
        sched: SchedArgs,
        #[command(flatten)]
        ticks: TickArgs,
        /// First TCP port on 127.0.0.1 (coordinator; players take the next
        /// N). Free ports are picked when not given.
        #[arg(long)]
        base_port: Option<u16>,
        /// Run id (random when not given): decimal, or hex as `0x...`.
        #[arg(long, value_parser = parse_run_id)]
        run_id: Option<u64>,
        /// Authenticate every process with per-run credentials and enforce
        /// the run's access control (docs/reliability.md).
        #[arg(long)]
        secure: bool,
        /// With --secure: write the credentials here (kept) instead of a
        /// temporary folder (removed after the run); a new or empty folder,
        /// as for `nashtrack secrets --dir`.
        #[arg(long, requires = "secure")]
        secrets_dir: Option<PathBuf>,
        /// With --secure: the links to the router, `quic` (encrypted, mutual
        /// TLS; the default) or `tcp` (authenticated, not encrypted).
        #[arg(long, value_enum, default_value_t = Transport::Quic, requires = "secure")]
        transport: Transport,
        /// How launch's processes link to one another: `unix` (Unix-domain
        /// sockets in the run's temporary folder, the default: less CPU
        /// per message than TCP over loopback, docs/benchmarks.md) or
        /// `tcp`. Either way every process also listens on its 127.0.0.1
        /// port, so outside tools attach by TCP as before. A secure run's
        /// links are --transport's.
        #[arg(long, value_enum, default_value_t = Link::Unix, conflicts_with = "secure")]
        link: Link,
        /// Spread the players over this many host processes (`nashtrack
        /// host`; default: one process per player).
        #[arg(long)]
        hosts: Option<usize>,
        /// Run every process as a client of one `nashtrack router` instead
        /// of as peers (what --secure does, without its authentication).
        #[arg(long, conflicts_with = "secure")]
        router: bool,
        /// Also start a watcher serving the run's live page at this address
        /// (e.g. 127.0.0.1:8080; see `nashtrack watch`).
        #[arg(long)]
        watch: Option<String>,
        /// With --watch: seconds the watcher stays up after the run, so the
        /// page shows its end.
        #[arg(long, default_value_t = 2.0, requires = "watch")]
        watch_linger: f64,
    },
    /// Measure how much time this machine takes from a running thread, in
    /// periods of h: an estimate of the floor of a `--realtime` run's
    /// missed deadlines.
    Jitter {
        /// The period h in seconds, as for `--realtime`.
        #[arg(long, default_value_t = 0.001)]
        h: f64,
        /// How long to probe, in seconds.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        #[command(flatten)]
        sched: SchedArgs,
    },
    /// Regenerate the paper's Section 5: figures, sweeps, claims table.
    Reproduce {
        /// Folder for the figures (SVG and PNG), report.md and report.html.
        #[arg(long, default_value = "reproduction")]
        out_dir: PathBuf,
        /// Shorter runs with the same structure (seconds instead of a minute).
        #[arg(long)]
        quick: bool,
    },
    /// Run a grid of settings times seeds in the simulator, on every core:
    /// one CSV row per (setting, seed); rows already in the output are
    /// skipped, so an interrupted run resumes. `trials merge` joins the
    /// shards of a grid (docs/trials.md).
    #[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
    Trials {
        #[command(subcommand)]
        merge: Option<TrialsCommand>,
        /// Grid file: run-file keys, any value a list; `seeds = [0, 1, 2]`
        /// or `seed = 3` (`seeds = 3` is refused as ambiguous).
        #[arg(long, required = true)]
        config: Option<PathBuf>,
        /// Run only shard K of N (K from 1 to N, as a job array's index):
        /// the grid's runs i with i mod N = K - 1. The rows carry the
        /// shard and the grid's fingerprint, for `trials merge`.
        #[arg(long, value_name = "K/N", value_parser = parse_shard)]
        shard: Option<nashtrack_report::trials::Shard>,
        /// Every point reads the game file's inputs from this recording
        /// (docs/inputs.md), over the grid file's `inputs`.
        #[arg(long, value_name = "FILE.csv")]
        inputs: Option<String>,
        /// CSV to write (required; appended to when it holds rows already,
        /// so that an interrupted grid resumes).
        #[arg(long, required = true)]
        out: Option<PathBuf>,
        /// Also write a Markdown summary (mean and 95 % interval per
        /// setting) here, with a figure next to it.
        #[arg(long)]
        summary: Option<PathBuf>,
        /// Worker threads (default: every core).
        #[arg(long)]
        threads: Option<usize>,
        /// In the summary's figure and a second table, keep only the best
        /// value of this setting (e.g. `q`) per setting of the others
        /// (repeatable).
        #[arg(long)]
        best_over: Vec<String>,
    },
    /// List the predictors `--predictor` accepts: name, then what it does.
    Predictors,
    /// Plot the error curves of one or more traces on one figure.
    Plot {
        /// Trace CSV files written by sim, launch or the compose demo.
        #[arg(required = true)]
        traces: Vec<PathBuf>,
        /// Output file stem: writes STEM.svg and STEM.png.
        #[arg(long, default_value = "errors")]
        out: PathBuf,
    },
    /// Write fresh credentials for a secure run: a `dictionary` and one
    /// `<user>.cred` per process (users `coordinator`, `player-<i>`).
    Secrets {
        /// Folder to write into: a new one (created, mode 0700) or an empty
        /// one; a folder holding any file is refused. Files are readable by
        /// the owner only.
        #[arg(long)]
        dir: PathBuf,
        /// Number of players.
        #[arg(long)]
        players: usize,
        /// A host name or address the router is reached by, for its
        /// certificate (repeatable; `localhost` and `127.0.0.1` always).
        #[arg(long = "host")]
        hosts: Vec<String>,
    },
    /// Watch a run live in a web browser (a passive Zenoh observer: the run
    /// does not know it is there), or replay a finished trace.
    Watch {
        #[command(flatten)]
        net: NetArgs,
        /// Seconds to wait for the run's coordinator before giving up.
        #[arg(long, allow_negative_numbers = true, default_value_t = policy::STARTUP_TIMEOUT.as_secs_f64())]
        startup_timeout: f64,
        /// Serve the page here (http://ADDR/; `/state` answers JSON).
        #[arg(long, default_value = "127.0.0.1:8080")]
        http: String,
        /// Replay this trace CSV instead of watching a live run.
        #[arg(long)]
        trace: Option<PathBuf>,
        /// With --trace: run-time seconds shown per wall-clock second.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
    },
    /// A Zenoh router, for players that cannot reach each other directly.
    Router {
        /// Endpoints to listen on (default tcp/0.0.0.0:7447, or the config file's).
        #[arg(long)]
        listen: Vec<String>,
        /// A zenoh json5 config file.
        #[arg(long)]
        zenoh_config: Option<PathBuf>,
        /// Refuse links from anyone not in this `user:password` dictionary.
        #[arg(long)]
        dictionary: Option<PathBuf>,
        /// Enforce the access control of run RUN_ID with PLAYERS players
        /// (only player i publishes its iterates and reports, only the
        /// coordinator ticks).
        #[arg(long, requires = "dictionary")]
        acl: bool,
        /// The run id: decimal, or hex as `0x...` (as `launch` prints it).
        #[arg(long, default_value = "0", value_parser = parse_run_id)]
        run_id: u64,
        #[arg(long, default_value_t = 5)]
        players: usize,
        #[command(flatten)]
        tls: TlsArgs,
    },
}

/// How the processes of a secure run reach their router.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Transport {
    /// QUIC: TLS 1.3, both ends show a certificate of the run's CA.
    Quic,
    /// TCP: user/password and ACL only; the bytes travel in the clear.
    Tcp,
}

/// How `launch`'s own processes link to one another on this machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Link {
    /// Unix-domain sockets (Zenoh's `unixsock-stream`), beside TCP.
    Unix,
    /// TCP over loopback only.
    Tcp,
}

/// Mutual TLS for `quic/` endpoints: all three files, or none.
#[derive(Debug, Args, Clone, Default)]
pub struct TlsArgs {
    /// The run's CA certificate (PEM): the only one trusted on `quic/` links.
    #[arg(long, requires_all = ["tls_cert", "tls_key"])]
    pub tls_ca: Option<PathBuf>,
    /// This process's certificate (PEM), signed by the run's CA.
    #[arg(long, requires_all = ["tls_ca", "tls_key"])]
    pub tls_cert: Option<PathBuf>,
    /// This process's private key (PEM).
    #[arg(long, requires_all = ["tls_ca", "tls_cert"])]
    pub tls_key: Option<PathBuf>,
}

impl TlsArgs {
    pub fn files(&self) -> Option<nashtrack_net::TlsFiles> {
        match (&self.tls_ca, &self.tls_cert, &self.tls_key) {
            (Some(ca), Some(cert), Some(key)) => Some(nashtrack_net::TlsFiles {
                ca: ca.clone(),
                cert: cert.clone(),
                key: key.clone(),
            }),
            _ => None,
        }
    }
}

/// Zenoh connection flags, as in zenoh's examples.
#[derive(Debug, Args, Clone, Default)]
pub struct NetArgs {
    /// Zenoh mode: peer (default), client or router.
    #[arg(long)]
    pub mode: Option<String>,
    /// Endpoints to connect to, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[arg(short = 'e', long)]
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. tcp/127.0.0.1:7448 (repeatable).
    #[arg(short = 'l', long)]
    pub listen: Vec<String>,
    /// A zenoh json5 config file; the flags above override it.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// Run id shared by every process of one run (a 64-bit integer):
    /// decimal, or hex as `0x...` (as `launch` and `watch` print it).
    #[arg(long, default_value = "0", value_parser = parse_run_id)]
    pub run_id: u64,
    /// This process's credentials file (one line `user:password`).
    #[arg(long)]
    pub credentials: Option<PathBuf>,
    /// The run's `user:password` dictionary: links from anyone not in it
    /// are refused.
    #[arg(long)]
    pub dictionary: Option<PathBuf>,
    /// Enforce the run's access control: only player i may publish its
    /// iterates and reports, only the coordinator ticks (needs the
    /// credentials of every process; see docs/reliability.md).
    #[arg(long)]
    pub acl: bool,
    #[command(flatten)]
    pub tls: TlsArgs,
}

/// A run id as given: decimal (`99`), or hex with `0x` (`0x63`, the form
/// `launch` and `watch` print).
pub fn parse_run_id(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let parsed = match t.strip_prefix("0x").or_else(|| t.strip_prefix("0X")) {
        Some(hex) => u64::from_str_radix(hex, 16),
        None => t.parse::<u64>(),
    };
    parsed.map_err(|_| {
        format!("{text:?} is not a run id: give a 64-bit integer in decimal, or in hex as 0x... (as launch prints it)")
    })
}

/// A run id as every command prints it: the hex form `--run-id` takes.
pub fn show_run_id(id: u64) -> String {
    format!("0x{id:016x}")
}

impl NetArgs {
    /// Zenoh's options; links are tried for `startup` (the settings'
    /// start-up timeout) before the session gives up.
    pub fn zenoh(
        &self,
        players: usize,
        startup: std::time::Duration,
    ) -> nashtrack_net::ZenohOptions {
        // A client does not enforce: its router does.
        let enforce = self.acl && self.mode.as_deref() != Some("client");
        nashtrack_net::ZenohOptions {
            credentials: self.credentials.clone(),
            dictionary: self.dictionary.clone(),
            acl: enforce.then(|| nashtrack_net::security::acl_json5(self.run_id, players)),
            mode: self.mode.clone(),
            connect: self.connect.clone(),
            listen: self.listen.clone(),
            config_file: self.zenoh_config.clone(),
            connect_timeout_ms: Some(startup.as_millis() as u64),
            tls: self.tls.files(),
        }
    }
}

/// What every networked process of a run takes: the run (its policy
/// included), the bus, the scheduling (`player` and `coordinator`).
#[derive(Debug, Args, Clone)]
pub struct ProcessArgs {
    #[command(flatten)]
    pub run: RunArgs,
    #[command(flatten)]
    pub net: NetArgs,
    #[command(flatten)]
    pub sched: SchedArgs,
}

/// How the coordinator ticks and where its rows go (`coordinator` and
/// `launch`).
#[derive(Debug, Args, Clone)]
pub struct TickArgs {
    /// Trace CSV to write, one row per tick (none when not given).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Add the columns xstar_<i>_<c> (the referee's x*(t_k)) and x_<i>_<c>
    /// (player i's own strategy as it reports it) to the trace.
    #[arg(long)]
    pub trace_strategies: bool,
    /// Also write the run's outcome as JSON here: ticks, errors, drops by
    /// reason (coordinator and each player), lost players, missed
    /// deadlines, the failure if any (docs/protocol.md).
    #[arg(long)]
    pub summary_json: Option<PathBuf>,
}

/// Scheduling of the networked processes.
#[derive(Debug, Args, Clone, Default)]
pub struct SchedArgs {
    /// Run under SCHED_FIFO at this priority (1..=49): woken threads get a
    /// core at once, which `--realtime` with a small h needs (root or
    /// CAP_SYS_NICE). `launch` passes it to every player and the coordinator.
    #[arg(long)]
    pub rt_priority: Option<u8>,
}

impl SchedArgs {
    /// Applies the policy to this process; call before any thread starts.
    pub fn apply(&self) -> anyhow::Result<()> {
        match self.rt_priority {
            Some(p) => crate::sched::set_fifo(p),
            None => Ok(()),
        }
    }

    pub fn flags(&self) -> Vec<String> {
        self.rt_priority
            .map(|p| format!("--rt-priority={p}"))
            .into_iter()
            .collect()
    }
}

/// Simulated link faults (docs/reliability.md); none by default.
#[derive(Debug, Args, Clone, Default)]
pub struct LinkArgs {
    /// Probability that an iterate is lost on a link.
    #[arg(long, default_value_t = 0.0)]
    pub drop: f64,
    /// Probability that an iterate is delayed.
    #[arg(long, default_value_t = 0.0)]
    pub late: f64,
    /// How many step deadlines a delayed iterate arrives late.
    #[arg(long, default_value_t = 1)]
    pub delay: u32,
    /// Seed of the fault draws (and of the adversary's).
    #[arg(long, default_value_t = 0)]
    pub fault_seed: u64,
    /// Hostile inputs mixed into the run per real message, on average:
    /// forged senders, wrong lengths, non-finite values, ticks and steps
    /// at the edges of their types, replays. Every one must be refused, so
    /// the trace is that of the run without them (docs/reliability.md).
    #[arg(long, default_value_t = 0.0)]
    pub adversary: f64,
}

impl LinkArgs {
    /// `None` for a lossless run.
    /// The simulator checks the ranges ([`nashtrack_sim::LinkFaults::new`],
    /// [`nashtrack_sim::adversary::check_rate`]).
    pub fn faults(&self) -> anyhow::Result<Option<nashtrack_sim::LinkFaults>> {
        let faults =
            nashtrack_sim::LinkFaults::new(self.drop, self.late, self.delay, self.fault_seed)?;
        nashtrack_sim::adversary::check_rate(self.adversary)?;
        Ok(faults)
    }
}

/// Player faults replayed in the simulator (docs/reliability.md): the
/// same decisions as a networked run's, on a virtual clock.
#[derive(Debug, Args, Clone, Default)]
pub struct SimFaultArgs {
    /// Player I's process dies before tick K: `I@K` (repeatable).
    #[arg(long, value_name = "I@K")]
    pub crash: Vec<String>,
    /// A fresh process for player I starts before tick K and rejoins:
    /// `I@K` (repeatable).
    #[arg(long, value_name = "I@K")]
    pub restart: Vec<String>,
    /// Player I's links are silent over ticks K1..=K2; it leaves, and its
    /// supervisor restarts it after: `I@K1..K2` (repeatable).
    #[arg(long, value_name = "I@K1..K2")]
    pub cut: Vec<String>,
}

impl SimFaultArgs {
    /// The validated schedule and the settings' loss policy, or `None`
    /// when there are neither faults nor `--on-player-loss continue`.
    pub fn faults(
        &self,
        settings: &Settings,
    ) -> anyhow::Result<
        Option<(
            nashtrack_sim::faults::FaultSchedule,
            nashtrack_core::LossPolicy,
        )>,
    > {
        use nashtrack_sim::faults::{Fault, FaultSchedule};
        let mut faults = Vec::new();
        for c in &self.crash {
            let (player, at) = Fault::parse_at("crash", c)?;
            faults.push(Fault::Crash { player, at });
        }
        for r in &self.restart {
            let (player, at) = Fault::parse_at("restart", r)?;
            faults.push(Fault::Restart { player, at });
        }
        for c in &self.cut {
            faults.push(Fault::parse_cut(c)?);
        }
        if faults.is_empty() && !settings.policy.continues() {
            return Ok(None);
        }
        Ok(Some((
            FaultSchedule::new(&faults, settings.players, settings.ticks)?,
            settings.policy.loss(),
        )))
    }
}

/// Positive, finite seconds (the policy's waits' range).
pub fn seconds(field: &'static str, v: f64) -> anyhow::Result<std::time::Duration> {
    Ok(nashtrack_core::policy::wait(field, v)?)
}

/// The settings of a run. Each flag overrides the run file, which
/// overrides the paper's printed settings.
#[derive(Debug, Args, Clone, Default)]
pub struct RunArgs {
    /// TOML run file with any of the settings below.
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub fields: RunFile,
}

fn read_run_file(path: &Path) -> anyhow::Result<RunFile> {
    let text = read_text(path).map_err(|e| anyhow::anyhow!("run file {}: {e}", path.display()))?;
    RunFile::from_toml(&text).with_context(|| format!("invalid run file {}", path.display()))
}

impl RunArgs {
    /// Merges flags over the run file over the paper's settings.
    pub fn settings(&self) -> anyhow::Result<Settings> {
        let file = match &self.config {
            Some(p) => read_run_file(p)?,
            None => RunFile::default(),
        };
        let read = |p: &str| read_text(Path::new(p));
        Ok(self.fields.over(&file).settings_with(&read)?)
    }

    /// Settings, validated, with the game and graph built.
    pub fn spec(&self) -> anyhow::Result<RunSpec> {
        Ok(self.settings()?.validate()?)
    }
}

/// Reads a run file, game file or grid a user names, up to
/// [`nashtrack_sim::files::MAX_TEXT_BYTES`].
pub fn read_text(path: &Path) -> Result<String, String> {
    nashtrack_sim::files::read_text(path, nashtrack_sim::files::MAX_TEXT_BYTES)
}

/// Parses `--ids`: `A..B` (B excluded), `A..=B`, or a comma-separated list
/// of ids and ranges; every id below `players`, none twice.
pub fn parse_ids(text: &str, players: usize) -> anyhow::Result<Vec<u32>> {
    let bad = |why: String| anyhow::anyhow!("invalid `ids` {text:?}: {why}");
    // Every range is checked against `players` before any id is made, so
    // `0..=4294967295` costs nothing (the ids of a valid list number at
    // most `players`).
    let mut ranges: Vec<std::ops::Range<u64>> = Vec::new();
    for part in text.split(',').map(str::trim) {
        let num = |s: &str| {
            s.trim()
                .parse::<u32>()
                .map(u64::from)
                .map_err(|_| bad(format!("{s:?} is not a player id")))
        };
        let range = if let Some((a, b)) = part.split_once("..=") {
            num(a)?..num(b)? + 1
        } else if let Some((a, b)) = part.split_once("..") {
            num(a)?..num(b)?
        } else {
            let i = num(part)?;
            i..i + 1
        };
        if range.is_empty() {
            return Err(bad(format!("{part:?} is empty")));
        }
        if range.end > players as u64 {
            let first_out = range.start.max(players as u64);
            return Err(bad(format!("player {first_out} is not in 0..{players}")));
        }
        ranges.push(range);
    }
    let mut sorted = ranges.clone();
    sorted.sort_unstable_by_key(|r| r.start);
    if let Some(w) = sorted.windows(2).find(|w| w[1].start < w[0].end) {
        return Err(bad(format!("player {} is given twice", w[1].start)));
    }
    Ok(ranges.into_iter().flatten().map(|i| i as u32).collect())
}

#[cfg(test)]
mod tests {
    use super::{parse_ids, parse_run_id, show_run_id};

    proptest::proptest! {
        // Any text, and the range forms at the edges of u32: each list is
        // taken (every id below `players`, none twice, as given) or refused
        // naming `ids`, at once whatever the ranges span.
        #[test]
        fn any_ids_text_is_taken_or_refused_at_once(
            text in proptest::prop_oneof![
                "\\PC{0,30}",
                "[0-9]{1,10}(\\.\\.=?[0-9]{1,10})?(, ?[0-9]{1,10}(\\.\\.=?[0-9]{1,10})?){0,4}",
            ],
            players in 1usize..=10_000,
        ) {
            match parse_ids(&text, players) {
                Ok(ids) => {
                    proptest::prop_assert!(ids.len() <= players);
                    proptest::prop_assert!(ids.iter().all(|&i| (i as usize) < players));
                    let mut sorted = ids.clone();
                    sorted.sort_unstable();
                    sorted.dedup();
                    proptest::prop_assert_eq!(sorted.len(), ids.len());
                }
                Err(e) => proptest::prop_assert!(e.to_string().starts_with("invalid `ids`"), "{}", e),
            }
        }
    }

    /// The policy flags' help restates the defaults of
    /// `nashtrack_core::policy` (made from the constants): it must say
    /// what they are.
    #[test]
    fn the_policy_help_states_the_policy_defaults() {
        use clap::CommandFactory;
        use nashtrack_core::policy;
        #[derive(clap::Parser)]
        struct Wrap {
            #[command(flatten)]
            run: super::RunArgs,
        }
        let cmd = Wrap::command();
        let help = |id: &str| {
            let arg = cmd.get_arguments().find(|a| a.get_id() == id).unwrap();
            arg.get_help().unwrap().to_string()
        };
        let step = help("step_deadline");
        assert!(
            step.contains(&format!(
                "{} with continue",
                policy::STEP_DEADLINE.as_secs()
            )),
            "{step}"
        );
        for (id, default) in [
            ("report_deadline", policy::REPORT_DEADLINE),
            ("startup_timeout", policy::STARTUP_TIMEOUT),
            ("tick_timeout", policy::TICK_TIMEOUT),
            ("idle_timeout", policy::IDLE_TIMEOUT),
            ("repeat_after", policy::REPEAT_AFTER),
        ] {
            let h = help(id);
            assert!(
                h.ends_with(&format!("(default {})", default.as_secs())),
                "{id}: {h}"
            );
        }
    }

    #[test]
    fn run_ids_read_in_decimal_and_in_the_hex_form_printed() {
        assert_eq!(parse_run_id("99"), Ok(99));
        assert_eq!(parse_run_id(&show_run_id(99)), Ok(99));
        assert_eq!(show_run_id(99), "0x0000000000000063");
        let id = 0xe01c_cee5_2d15_4d51;
        assert_eq!(parse_run_id(&show_run_id(id)), Ok(id));
        for bad in ["e01ccee52d154d51", "-1", "0x", "18446744073709551616", ""] {
            let e = parse_run_id(bad).unwrap_err();
            assert!(e.contains("is not a run id"), "{bad}: {e}");
        }
    }

    #[test]
    fn ids_parse_as_ranges_and_lists_and_bad_ones_are_refused() {
        assert_eq!(parse_ids("0..3", 5).unwrap(), vec![0, 1, 2]);
        assert_eq!(parse_ids("2..=4", 5).unwrap(), vec![2, 3, 4]);
        assert_eq!(parse_ids("0, 3..5", 5).unwrap(), vec![0, 3, 4]);
        assert_eq!(parse_ids("4", 5).unwrap(), vec![4]);
        for (bad, why) in [
            ("0..6", "player 5 is not in 0..5"),
            ("3..3", "is empty"),
            ("0..2,1", "player 1 is given twice"),
            ("a..2", "\"a\" is not a player id"),
            ("", "is not a player id"),
            ("0..=4294967295", "player 5 is not in 0..5"),
            ("4294967295", "player 4294967295 is not in 0..5"),
            ("1..=2,0..=4294967295", "player 5 is not in 0..5"),
            ("0..2,1..=1", "player 1 is given twice"),
        ] {
            let e = parse_ids(bad, 5).unwrap_err().to_string();
            assert!(e.contains(why), "{bad}: {e}");
        }
    }
}
