//! Glue for the networked subcommands: player, coordinator, launch, router.

use std::collections::BTreeSet;
use std::net::TcpListener;
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

use anyhow::{bail, Context};
use nashtrack_core::{PlayerId, PlayerSpec, Row, RunFile, RunSpec};
use nashtrack_net::coordinator::{run_coordinator, CoordinatorOptions};
use nashtrack_net::player::PlayerOptions;
use tokio::process::{Child, Command};

use nashtrack_net::security::{player_user, Secrets, COORDINATOR_USER};

use crate::args::{NetArgs, RunArgs, SchedArgs, TickArgs};
use crate::output::{print_faults, tick_ranges, AbsenceReport, RunReport, TraceSink};

use nashtrack_net::process::{runtime, shutdown_signal};

pub fn player(id: u32, run: &RunArgs, net: &NetArgs) -> anyhow::Result<()> {
    let spec = run.spec()?;
    // A player process keeps only its own cost (a game file's others are
    // dropped once the whole file has been validated).
    let seat = spec.player_spec(spec.player_id(id)?)?;
    players(&spec, vec![seat], net)
}

/// `nashtrack host --ids ...`: several players over one session.
pub fn host(ids: &str, run: &RunArgs, net: &NetArgs) -> anyhow::Result<()> {
    let spec = run.spec()?;
    let ids: Vec<PlayerId> = crate::args::parse_ids(ids, spec.settings().players)?
        .into_iter()
        .map(PlayerId)
        .collect();
    let seats = spec.host_specs(&ids)?;
    players(&spec, seats, net)
}

/// Puts Zenoh's thread layout `layout` in the environment unless the user
/// set one: Zenoh reads `ZENOH_RUNTIME` when its first runtime starts.
/// Only this binary does so, before it starts any thread (the libraries
/// never change the environment: [`nashtrack_net::process::runtime`]).
fn use_zenoh_layout(layout: &str) {
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        std::env::set_var("ZENOH_RUNTIME", layout);
    }
}

/// Runs `seats` (players of `spec`) in this process over one session, as
/// every player process does ([`nashtrack_net::process::host`]).
fn players(spec: &RunSpec, seats: Vec<PlayerSpec>, net: &NetArgs) -> anyhow::Result<()> {
    let ids: Vec<PlayerId> = seats.iter().map(PlayerSpec::id).collect();
    let opts = PlayerOptions { run: net.run_id };
    // A host of one is a player process, on its threading.
    use_zenoh_layout(nashtrack_net::process::zenoh_layout(ids.len()));
    let zenoh = net.zenoh(spec.settings().players, spec.settings().policy.startup());
    let outcomes = nashtrack_net::process::host(seats, &zenoh, &opts, shutdown_signal)?;
    for (id, o) in ids.iter().zip(&outcomes) {
        tracing::info!(
            "{id} done after tick {:?}; dropped {}",
            o.last_tick,
            o.drops
        );
    }
    Ok(())
}

pub struct CoordinatorArgs<'a> {
    pub run: &'a RunArgs,
    pub net: &'a NetArgs,
    pub ticks: &'a TickArgs,
}

pub fn coordinator(a: CoordinatorArgs<'_>) -> anyhow::Result<()> {
    use_zenoh_layout(nashtrack_net::ZENOH_RUNTIME);
    let spec = a.run.spec()?;
    let opts = CoordinatorOptions {
        run: a.net.run_id,
        trace_strategies: a.ticks.trace_strategies,
    };
    crate::clobber::RunFiles::new()
        .settings(a.run.config.as_deref(), &a.run.fields, spec.settings())
        .net(a.net)
        .maybe_output("--out", a.ticks.out.as_ref())
        .maybe_output("--summary-json", a.ticks.summary_json.as_ref())
        .check()?;
    let mut sink = TraceSink::create(
        a.ticks.out.as_deref(),
        &spec,
        a.ticks.trace_strategies,
        "launch",
    )?;
    let outcome = runtime()?.block_on(async {
        let session = nashtrack_net::open(
            &a.net
                .zenoh(spec.settings().players, spec.settings().policy.startup()),
        )
        .await?;
        let mut observer = |r: &Row| sink.row(r);
        let result =
            run_coordinator(&session, &spec, &opts, &mut observer, shutdown_signal()).await;
        let _ = session.close().await;
        result
    })?;
    let summary = sink.finish()?;
    println!("{}", spec.game().describe());
    crate::output::print_summary(&summary);
    let secs = outcome.elapsed.as_secs_f64();
    println!(
        "wall time            {secs:.3} s after a start-up of {:.3} s",
        outcome.startup.as_secs_f64()
    );
    if secs > 0.0 {
        println!(
            "ticks per second     {:.1}",
            outcome.rows.saturating_sub(1) as f64 / secs
        );
    }
    let lat = &outcome.latency;
    if lat.count() > 0 {
        let us = |d: Duration| d.as_secs_f64() * 1e6;
        println!(
            "tick latency (us)    p50 {:.0}, p99 {:.0}, p99.9 {:.0}, max {:.0}",
            us(lat.quantile(0.5)),
            us(lat.quantile(0.99)),
            us(lat.quantile(0.999)),
            us(lat.max())
        );
    }
    if spec.settings().policy.realtime {
        let missed = &outcome.missed_deadlines;
        println!(
            "missed deadlines     {} of {}{}",
            missed.len(),
            outcome.rows,
            match missed.len() {
                0 => String::new(),
                1..=40 => format!(" {}", tick_ranges(missed)),
                _ => format!(" (first: {})", tick_ranges(&missed[..40])),
            }
        );
    }
    println!("dropped (coordinator) {}", outcome.drops);
    let mut all = nashtrack_net::counters::Drops::default();
    outcome.player_drops.iter().for_each(|d| all.merge(d));
    let totals: Vec<u64> = outcome.player_drops.iter().map(|d| d.total()).collect();
    println!(
        "dropped (players)    {all}{}",
        crate::output::per_player(&totals)
    );
    if outcome.repeated_ticks > 0 {
        println!(
            "repeated             {} tick(s) whose reports were overdue; {} report(s) came again",
            outcome.repeated_ticks,
            outcome.drops.get(nashtrack_core::drops::DropReason::Repeat)
        );
    }
    print_faults(&outcome.degraded_ticks, &outcome.absences);
    crate::output::print_trace(a.ticks.out.as_deref());
    let by_reason =
        |d: &nashtrack_net::counters::Drops| d.iter().map(|(k, v)| (k.to_string(), v)).collect();
    let report = RunReport {
        wall_seconds: secs,
        startup_seconds: outcome.startup.as_secs_f64(),
        dropped_coordinator: by_reason(&outcome.drops),
        dropped_players: outcome.player_drops.iter().map(by_reason).collect(),
        degraded_ticks: outcome.degraded_ticks.clone(),
        absences: outcome.absences.iter().map(AbsenceReport::from).collect(),
        missed_deadlines: outcome.missed_deadlines.clone(),
        repeated_ticks: outcome.repeated_ticks,
        failure: outcome.failure.as_ref().map(|e| e.to_string()),
        ..RunReport::new("launch", &summary)
    };
    crate::output::write_report(&report, a.ticks.summary_json.as_deref())?;
    match outcome.failure {
        // `rows` counts tick 0, the summary's "ticks run" is the last
        // tick's number: the failure names the last tick, as the summary.
        Some(f) => match outcome.rows.checked_sub(1) {
            Some(last) => bail!("run failed after tick {last}: {f}"),
            None => bail!("run failed before tick 0 completed: {f}"),
        },
        None => Ok(()),
    }
}

/// Set in the environment of the processes `launch` starts: a player
/// stopped by the coordinator's failure then prints nothing, the
/// coordinator's own message saying why (`main`'s `told_by_the_coordinator`).
pub const LAUNCHED: &str = "NASHTRACK_LAUNCHED";

pub struct RouterArgs<'a> {
    pub listen: &'a [String],
    pub config: Option<&'a Path>,
    pub dictionary: Option<&'a Path>,
    /// `(run id, players)` whose access control the router enforces.
    pub acl: Option<(u64, usize)>,
    pub tls: Option<nashtrack_net::TlsFiles>,
}

pub fn router(a: RouterArgs<'_>) -> anyhow::Result<()> {
    let opts = nashtrack_net::ZenohOptions {
        mode: Some("router".into()),
        listen: if a.listen.is_empty() && a.config.is_none() {
            vec!["tcp/0.0.0.0:7447".into()]
        } else {
            a.listen.to_vec()
        },
        config_file: a.config.map(Path::to_path_buf),
        dictionary: a.dictionary.map(Path::to_path_buf),
        acl: a
            .acl
            .map(|(run, players)| nashtrack_net::security::acl_json5(run, players)),
        tls: a.tls,
        ..Default::default()
    };
    use_zenoh_layout(nashtrack_net::ZENOH_RUNTIME_ROUTER);
    runtime()?.block_on(async {
        let session = nashtrack_net::open(&opts).await?;
        println!("router {} listening on {:?}", session.zid(), opts.listen);
        shutdown_signal().await;
        let _ = session.close().await;
        Ok(())
    })
}

/// Picks `n` distinct free TCP ports on 127.0.0.1.
fn free_ports(n: usize) -> anyhow::Result<Vec<u16>> {
    let listeners: Vec<TcpListener> = (0..n)
        .map(|_| TcpListener::bind("127.0.0.1:0"))
        .collect::<Result<_, _>>()
        .context("cannot find free ports")?;
    listeners
        .iter()
        .map(|l| Ok(l.local_addr()?.port()))
        .collect()
}

pub struct LaunchArgs<'a> {
    pub run: &'a RunArgs,
    pub sched: &'a SchedArgs,
    pub ticks: &'a TickArgs,
    pub base_port: Option<u16>,
    pub run_id: Option<u64>,
    pub secure: bool,
    pub secrets_dir: Option<&'a Path>,
    pub transport: crate::args::Transport,
    /// How the run's processes link to one another.
    pub link: crate::args::Link,
    /// Host processes to spread the players over (`None`: one per player).
    pub hosts: Option<usize>,
    /// Every process a client of one `nashtrack router` (without --secure).
    pub router: bool,
    /// Also start a watcher serving the page here.
    pub watch: Option<&'a str>,
    /// How long the watcher stays up after the run.
    pub watch_linger: f64,
}

/// Spawns the coordinator and every player on localhost and waits for the
/// run to end. Children are killed on failure, on Ctrl-C and on drop.
pub fn launch(a: LaunchArgs<'_>) -> anyhow::Result<()> {
    // Before the game is validated (seconds for a large one): a signal
    // then ends launch within the grace (`interrupt`), before any process
    // is started; once they are, `Children::wait` stops them all.
    let stop = crate::interrupt::flag("interrupted: stopping every process")?;
    let spec = a.run.spec()?;
    let mut files = crate::clobber::RunFiles::new();
    files
        .settings(a.run.config.as_deref(), &a.run.fields, spec.settings())
        .maybe_output("--out", a.ticks.out.as_ref())
        .maybe_output("--summary-json", a.ticks.summary_json.as_ref());
    if let Some(dir) = a.secrets_dir {
        let secrets = Secrets {
            dir: dir.to_path_buf(),
        };
        for f in secrets.files(spec.settings().players) {
            files.output("--secrets-dir", f);
        }
    }
    files.check()?;
    // Everything the children would refuse is refused here, before any
    // of them is spawned (a refusing child would leave launch waiting out
    // its start-up timeout).
    if let Some(w) = a.watch {
        w.parse::<std::net::SocketAddr>().map_err(|_| {
            anyhow::anyhow!("invalid `watch`: must be an address like 127.0.0.1:8080, got {w:?}")
        })?;
    }
    let linger = match a.watch {
        None => Duration::ZERO,
        Some(_) => nashtrack_core::policy::linger("watch-linger", a.watch_linger)?,
    };
    let n = spec.settings().players;
    let groups = match a.hosts {
        None => (0..n as u32).map(|i| vec![i]).collect(),
        Some(h) if (1..=n).contains(&h) && a.secure => {
            bail!("`--hosts` with `--secure` is not supported yet: the ACL knows one player per user, a host speaks for {} (run hosts without --secure)", n.div_ceil(h))
        }
        Some(h) if (1..=n).contains(&h) => host_groups(n, h),
        Some(h) => bail!("invalid `hosts`: must be in 1..={n} (the number of players), got {h}"),
    };
    let procs = groups.len();
    let ports: Vec<u16> = match a.base_port {
        Some(p) if (p as usize) + procs < 65536 && p > 0 => {
            (0..=procs as u16).map(|i| p + i).collect()
        }
        Some(p) => bail!("invalid `base-port`: {p} + {procs} processes does not fit in 1..=65535"),
        None => free_ports(procs + 1)?,
    };
    let run_id = a.run_id.unwrap_or_else(|| {
        std::process::id() as u64
            ^ (std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos() as u64)
                .unwrap_or(0)
                << 16)
    });
    let (secrets, temporary) = match (a.secure, a.secrets_dir) {
        (false, _) => (None, false),
        (true, Some(dir)) => (Some(Secrets::generate(dir, n, &[])?), false),
        (true, None) => {
            // Fresh for this process: a folder another run left is not used.
            let dir = std::env::temp_dir().join(format!(
                "nashtrack-secrets-{run_id:016x}-{}",
                std::process::id()
            ));
            (Some(Secrets::generate(&dir, n, &[])?), true)
        }
    };
    let _secrets_cleanup = RemoveOnDrop(
        temporary
            .then(|| secrets.as_ref().map(|s| s.dir.clone()))
            .flatten(),
    );
    // The children get the settings as one run file, the only text form
    // of settings (nashtrack_core::RunFile), not as a list of flags.
    let run_dir = std::env::temp_dir().join(format!("nashtrack-run-{run_id:016x}"));
    std::fs::create_dir_all(&run_dir)
        .with_context(|| format!("cannot create {}", run_dir.display()))?;
    let _run_cleanup = RemoveOnDrop(Some(run_dir.clone()));
    let run_file = run_dir.join("run.toml");
    let text = RunFile::of(spec.settings())
        .to_toml()
        .context("cannot write the run's settings as TOML")?;
    std::fs::write(&run_file, text)
        .with_context(|| format!("cannot write {}", run_file.display()))?;
    let plan = Plan {
        exe: std::env::current_exe().context("cannot find the nashtrack executable")?,
        // A secure run's links to its router are QUIC with mutual TLS
        // unless asked otherwise; everything else is TCP.
        scheme: match (a.secure, a.transport) {
            (true, crate::args::Transport::Quic) => "quic",
            _ => "tcp",
        },
        unix: unix_dir(a.link, a.secure, &run_dir),
        ports,
        run_id,
        run_file,
        flags: a.sched.flags(),
        secrets,
        watch: a.watch.map(String::from),
        watch_startup: spec.settings().policy.startup_timeout,
        linger,
        groups,
        routed: a.secure || a.router,
    };
    println!(
        "launching {n} players{} and a coordinator on 127.0.0.1 ports {}{} (run {})",
        match a.hosts {
            Some(h) => format!(" in {h} host processes"),
            None => String::new(),
        },
        match a.base_port {
            Some(p) => format!("{p}..={}", plan.ports[procs]),
            None => format!("{:?}", plan.ports),
        },
        match &plan.unix {
            Some(d) => format!(", linked by Unix sockets in {}", d.display()),
            None => String::new(),
        },
        crate::args::show_run_id(run_id)
    );
    // Where an outside tool (`nashtrack watch`, a live-input client)
    // attaches, and whose credentials it needs.
    if plan.routed {
        println!(
            "router               {} (every process is a client of it)",
            plan.tcp_endpoint(0)
        );
    }
    if let Some(s) = &plan.secrets {
        println!(
            "secrets              {}{}",
            s.dir.display(),
            if temporary {
                " (this run's only: removed when it ends; --secrets-dir DIR keeps them)"
            } else {
                ""
            }
        );
    }
    // From here the children are stopped on a signal, by `wait`.
    crate::interrupt::on_stuck(|| None);
    runtime()?.block_on(async {
        let mut children = plan.spawn(&spec, a.ticks)?;
        children.wait(&stop).await
    })
}

/// The folder of the run's Unix sockets, if its processes link by them:
/// `--link unix` (the default) on a run that is not secure (a secure run's
/// links are its router's, QUIC or TCP), and a folder whose socket paths
/// fit a socket address (108 bytes on Linux; a longer `TMPDIR` falls back
/// to TCP, with a note).
fn unix_dir(link: crate::args::Link, secure: bool, run_dir: &Path) -> Option<std::path::PathBuf> {
    if link != crate::args::Link::Unix || secure || !cfg!(unix) {
        return None;
    }
    // The longest socket name is `65535.sock`, and the address ends in a NUL.
    if run_dir.as_os_str().len() + "/65535.sock".len() >= 108 {
        eprintln!(
            "note: {} is too long a path for Unix sockets; the run links by TCP",
            run_dir.display()
        );
        return None;
    }
    Some(run_dir.to_path_buf())
}

/// How `launch` starts its children.
struct Plan {
    exe: std::path::PathBuf,
    scheme: &'static str,
    /// Where the processes' Unix sockets are, when they link by them
    /// (named by the process's port; each process listens on TCP too).
    unix: Option<std::path::PathBuf>,
    /// The coordinator's (or, secure, the router's) port, then player i's
    /// at `i + 1`.
    ports: Vec<u16>,
    run_id: u64,
    run_file: std::path::PathBuf,
    /// Scheduling flags for every child (the settings, the run policy
    /// included, are in `run_file`).
    flags: Vec<String>,
    secrets: Option<Secrets>,
    /// Where a watcher serves the run's page, if one is wanted.
    watch: Option<String>,
    /// How long the watcher waits for the run: the run's start-up timeout.
    watch_startup: f64,
    /// How long it stays up after the run.
    linger: Duration,
    /// The players of each player process, in order (one each, or hosts).
    groups: Vec<Vec<u32>>,
    /// Every process is a client of a router at the first port (secure
    /// runs, and `--router`).
    routed: bool,
}

/// `n` players over `h` hosts, in id order, sizes differing by one at most.
fn host_groups(n: usize, h: usize) -> Vec<Vec<u32>> {
    (0..h)
        .map(|g| (g * n / h..(g + 1) * n / h).map(|i| i as u32).collect())
        .collect()
}

/// The processes of a local run.
struct Children {
    router: Option<Child>,
    watcher: Option<(Child, Duration)>,
    coordinator: Child,
    players: Vec<Child>,
}

impl Plan {
    /// What the others connect to, to reach process `i` (0: the
    /// coordinator or the router).
    fn endpoint(&self, i: usize) -> String {
        match &self.unix {
            Some(dir) => format!(
                "unixsock-stream/{}",
                dir.join(format!("{}.sock", self.ports[i])).display()
            ),
            None => self.tcp_endpoint(i),
        }
    }

    fn tcp_endpoint(&self, i: usize) -> String {
        format!("{}/127.0.0.1:{}", self.scheme, self.ports[i])
    }

    /// `--listen` flags of process `i`: its TCP port, where outside tools
    /// attach, and its Unix socket when the run links by them.
    fn listen(&self, c: &mut Command, i: usize) {
        c.arg(format!("--listen={}", self.tcp_endpoint(i)));
        if self.unix.is_some() {
            c.arg(format!("--listen={}", self.endpoint(i)));
        }
    }

    /// `--tls-*` for `user` on a QUIC secure run.
    fn tls(&self, c: &mut Command, user: &str) {
        if let (Some(s), "quic") = (&self.secrets, self.scheme) {
            let t = s.tls(user);
            c.arg("--tls-ca")
                .arg(&t.ca)
                .arg("--tls-cert")
                .arg(&t.cert)
                .arg("--tls-key")
                .arg(&t.key);
        }
    }

    /// A child running `role` as `user`: the run file, the run id, and, on
    /// a secure run, client mode through the router with its credentials.
    /// Without a router, it listens on its own port `own`.
    fn child(&self, role: &str, user: &str, own: usize) -> Command {
        let mut c = Command::new(&self.exe);
        c.env(LAUNCHED, "1")
            .arg(role)
            .arg("--config")
            .arg(&self.run_file)
            .args(&self.flags)
            .arg(format!("--run-id={}", self.run_id))
            .kill_on_drop(true)
            .stdin(Stdio::null());
        match (&self.secrets, self.routed) {
            (Some(s), _) => {
                c.arg("--mode=client")
                    .arg(format!("--connect={}", self.endpoint(0)))
                    .arg("--credentials")
                    .arg(s.credentials(user));
                self.tls(&mut c, user);
            }
            (None, true) => {
                c.arg("--mode=client")
                    .arg(format!("--connect={}", self.endpoint(0)));
            }
            (None, false) => self.listen(&mut c, own),
        }
        c
    }

    /// A watcher of the run serving its page at `addr`: a client of the
    /// router with its own credentials on a secure run (the ACL lets it
    /// subscribe and nothing else), else a peer connected to the
    /// coordinator, whose publications are all it reads.
    fn watcher(&self, addr: &str) -> anyhow::Result<Child> {
        let mut c = Command::new(&self.exe);
        c.arg("watch")
            .arg(format!("--run-id={}", self.run_id))
            .arg(format!("--http={addr}"))
            .arg(format!("--startup-timeout={}", self.watch_startup))
            .arg(format!("--connect={}", self.endpoint(0)))
            .kill_on_drop(true)
            .stdin(Stdio::null());
        if self.routed && self.secrets.is_none() {
            c.arg("--mode=client");
        }
        if let Some(s) = &self.secrets {
            c.arg("--mode=client")
                .arg("--credentials")
                .arg(s.credentials(nashtrack_net::security::WATCHER_USER));
            self.tls(&mut c, nashtrack_net::security::WATCHER_USER);
        }
        c.spawn().context("cannot start the watcher")
    }

    /// Secure runs go through a router: it accepts every link, so it knows
    /// who is at the other end of each and can enforce the ACL (user and
    /// password authentication is one-way, checked by the accepting side).
    /// Otherwise players and coordinator are peers.
    fn spawn(&self, spec: &RunSpec, ticks: &TickArgs) -> anyhow::Result<Children> {
        let n = spec.settings().players;
        let router = match &self.secrets {
            Some(s) => {
                let mut r = Command::new(&self.exe);
                r.arg("router")
                    .arg(format!("--listen={}", self.endpoint(0)))
                    .arg("--dictionary")
                    .arg(s.dictionary())
                    .args([
                        "--acl",
                        &format!("--run-id={}", self.run_id),
                        &format!("--players={n}"),
                    ])
                    .kill_on_drop(true)
                    .stdin(Stdio::null())
                    .stdout(Stdio::null());
                self.tls(&mut r, nashtrack_net::security::ROUTER_USER);
                Some(r.spawn().context("cannot start the router")?)
            }
            None if self.routed => {
                let mut r = Command::new(&self.exe);
                r.arg("router")
                    .kill_on_drop(true)
                    .stdin(Stdio::null())
                    .stdout(Stdio::null());
                self.listen(&mut r, 0);
                Some(r.spawn().context("cannot start the router")?)
            }
            None => None,
        };
        let watcher = match &self.watch {
            Some(addr) => Some((self.watcher(addr)?, self.linger)),
            None => None,
        };
        let mut coord = self.child("coordinator", COORDINATOR_USER, 0);
        if let Some(p) = &ticks.out {
            coord.arg("--out").arg(p);
        }
        if let Some(p) = &ticks.summary_json {
            coord.arg("--summary-json").arg(p);
        }
        if ticks.trace_strategies {
            coord.arg("--trace-strategies");
        }
        let coordinator = coord.spawn().context("cannot start the coordinator")?;
        let mut players = Vec::with_capacity(self.groups.len());
        // Which process each player is in.
        let mut process_of = vec![0; n];
        for (g, ids) in self.groups.iter().enumerate() {
            ids.iter().for_each(|&i| process_of[i as usize] = g);
        }
        for (g, ids) in self.groups.iter().enumerate() {
            let mut c = match (self.groups.len() == n, ids.as_slice()) {
                (true, &[i]) => {
                    let mut c = self.child("player", &player_user(i), g + 1);
                    c.arg(format!("--id={i}"));
                    c
                }
                _ => {
                    let list: Vec<String> = ids.iter().map(u32::to_string).collect();
                    let mut c = self.child("host", "", g + 1);
                    c.arg(format!("--ids={}", list.join(",")));
                    c
                }
            };
            if !self.routed {
                // Peers: the coordinator, and the processes of the
                // lower-numbered neighbours in other processes.
                c.arg(format!("--connect={}", self.endpoint(0)));
                let mut to: BTreeSet<usize> = BTreeSet::new();
                for &i in ids {
                    for &(j, _) in spec.graph().neighbours(PlayerId(i)) {
                        let other = process_of[j.index()];
                        if other < g {
                            to.insert(other);
                        }
                    }
                }
                for other in to {
                    c.arg(format!("--connect={}", self.endpoint(other + 1)));
                }
            }
            players.push(
                c.spawn()
                    .with_context(|| format!("cannot start the process of players {ids:?}"))?,
            );
        }
        Ok(Children {
            router,
            watcher,
            coordinator,
            players,
        })
    }
}

impl Children {
    /// Waits for the coordinator; then the players leave on its stop
    /// message (given a moment), and none is left behind.
    async fn wait(&mut self, stop: &std::sync::atomic::AtomicBool) -> anyhow::Result<()> {
        // The handler's flag (`interrupt::flag`), set by a signal that came
        // at any moment since launch began, even before this wait.
        let signalled = async {
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        };
        let status = tokio::select! {
            s = self.coordinator.wait() => s.context("lost the coordinator")?,
            _ = signalled => {
                for p in &mut self.players { let _ = p.start_kill(); }
                if let Some((w, _)) = &mut self.watcher { let _ = w.start_kill(); }
                let _ = self.coordinator.start_kill();
                for p in &mut self.players { let _ = p.wait().await; }
                let _ = self.coordinator.wait().await;
                bail!("interrupted; all processes stopped");
            }
        };
        let mut failed_players = Vec::new();
        for (i, p) in self.players.iter_mut().enumerate() {
            match tokio::time::timeout(Duration::from_secs(15), p.wait()).await {
                Ok(Ok(s)) if s.success() => {}
                Ok(_) => failed_players.push(i),
                Err(_) => {
                    let _ = p.start_kill();
                    let _ = p.wait().await;
                    failed_players.push(i);
                }
            }
        }
        if let Some(r) = &mut self.router {
            let _ = r.start_kill();
            let _ = r.wait().await;
        }
        if let Some((w, linger)) = &mut self.watcher {
            // Long enough for the page to show the run's end.
            tokio::time::sleep(*linger).await;
            let _ = w.start_kill();
            let _ = w.wait().await;
        }
        if !status.success() {
            bail!("the coordinator failed ({status}); see its message above");
        }
        if !failed_players.is_empty() {
            tracing::warn!("players {failed_players:?} did not exit cleanly after a complete run");
        }
        Ok(())
    }
}

/// Removes a folder when dropped (the temporary secrets of a run).
struct RemoveOnDrop(Option<std::path::PathBuf>);

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        if let Some(dir) = &self.0 {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}
