//! How a networked run's cost grows with N: `nashtrack launch` for N in
//! {5, 20, 100, 200, 1000, 2000} robots players (the paper's game,
//! generalised to any N; the paper's step sizes and tau = 1 with q = 20,
//! so that a player's history stays small; ring graph), lockstep, as
//!
//! - one process per player, peers (the default),
//! - 4 host processes (`--hosts 4`; 8 at N = 2,000), peers,
//! - one process per player, each a client of one router (`--router`),
//! - the hosts through a router (`--hosts 4 --router`),
//!
//! and for each: ticks per second, start-up (the coordinator's, from its
//! session to tick 0; and the whole launch's wall time minus the ticking,
//! i.e. spawning every process to tick 0 plus the teardown: an upper
//! bound), peak memory of all the run's
//! processes per player, network publications per tick (ticks, iterates
//! of players with a neighbour in another process, reports) and the
//! bytes they carry as nashtrack encodes them, and CPU time
//! (all processes) per publication. One process per player stops at
//! N = 200 here: 1,000 processes do not fit this 2-core machine's
//! scheduler in any useful way (see docs/benchmarks.md).
//!
//! Then what a watcher costs a run (docs/watch.md): N = 5, tau = 10, q = 20,
//! lockstep, with and without `--watch` and a page reading its stream,
//! alternated, ticks per second as the median of 3 each.
//!
//! `cargo bench -p nashtrack --bench scale` prints markdown tables;
//! `NASHTRACK_SCALE=5,20` limits N (`NASHTRACK_SCALE=watch`: only the
//! watcher's cost; `NASHTRACK_SCALE=cpu`: only the marginal CPU per
//! publication at N = 5, tau = 1 and 10, start-up and teardown taken out;
//! `NASHTRACK_SCALE=disropt`: only the lockstep against DISROPT, one MPI
//! rank per player, in the same run).

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;

const BIN: &str = env!("CARGO_BIN_EXE_nashtrack");

/// Children's CPU time so far (user + system of every waited-for
/// descendant), from /proc/self/stat, in seconds.
fn children_cpu() -> f64 {
    common::stat_seconds("self", 16, 17)
}

/// Resident memory of every process whose command line holds `needle`, in
/// bytes.
fn rss_of(needle: &str) -> u64 {
    let mut total = 0;
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let p = e.path();
        let Ok(cmd) = std::fs::read(p.join("cmdline")) else {
            continue;
        };
        if !String::from_utf8_lossy(&cmd).contains(needle) {
            continue;
        }
        let status = std::fs::read_to_string(p.join("status")).unwrap_or_default();
        if let Some(kb) = status
            .lines()
            .find_map(|l| l.strip_prefix("VmRSS:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        {
            total += kb * 1024;
        }
    }
    total
}

#[derive(Clone, Copy)]
struct Mode {
    name: &'static str,
    hosts: Option<usize>,
    router: bool,
}

/// One process per player, peers: `launch`'s default.
const PER_PLAYER: Mode = Mode {
    name: "process per player",
    hosts: None,
    router: false,
};

struct Measured {
    ticks_per_second: f64,
    startup: f64,
    /// Launch's wall time minus the ticking.
    overhead: f64,
    peak_rss: u64,
    cpu: f64,
    rows: u64,
}

fn run(mode: Mode, n: usize, ticks: u64, run_id: u64) -> Result<Measured, String> {
    run_with(mode, n, ticks, run_id, &[])
}

/// [`run`] with further `launch` arguments.
fn run_with(
    mode: Mode,
    n: usize,
    ticks: u64,
    run_id: u64,
    extra: &[&str],
) -> Result<Measured, String> {
    let json = std::env::temp_dir().join(format!("nashtrack-scale-{run_id}.json"));
    let mut c = Command::new(BIN);
    c.args(["launch", "--scenario=robots", "--q=20", "--out=/dev/null"])
        .arg(format!("--players={n}"))
        .arg(format!("--ticks={ticks}"))
        .arg(format!("--run-id={run_id}"))
        .arg(format!("--summary-json={}", json.display()))
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    if let Some(h) = mode.hosts {
        c.arg(format!("--hosts={h}"));
    }
    if mode.router {
        c.arg("--router");
    }
    let cpu0 = children_cpu();
    let mut child = c.spawn().map_err(|e| e.to_string())?;
    let needle = format!("--run-id={run_id}");
    let mut peak = 0;
    let started = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().map_err(|e| e.to_string())? {
            break s;
        }
        if started.elapsed() > Duration::from_secs(600) {
            let _ = child.kill();
            return Err("over 600 s".into());
        }
        peak = peak.max(rss_of(&needle));
        std::thread::sleep(Duration::from_millis(200));
    };
    let out = child.wait_with_output().map_err(|e| e.to_string())?;
    if !status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last: Vec<&str> = err.lines().rev().take(3).collect();
        return Err(format!("failed: {}", last.join(" / ")));
    }
    let cpu = children_cpu() - cpu0;
    let total = started.elapsed().as_secs_f64();
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).map_err(|e| e.to_string())?)
            .map_err(|e| e.to_string())?;
    let _ = std::fs::remove_file(&json);
    let rows = v["rows"].as_u64().unwrap_or(0);
    let wall = v["wall_seconds"].as_f64().unwrap_or(f64::NAN);
    Ok(Measured {
        ticks_per_second: rows.saturating_sub(1) as f64 / wall,
        startup: v["startup_seconds"].as_f64().unwrap_or(f64::NAN),
        overhead: total - wall,
        peak_rss: peak,
        cpu,
        rows,
    })
}

/// Publications per tick on the bus: the tick, each player's report, and
/// the iterate of every player with a ring neighbour in another process.
fn publications(n: usize, hosts: Option<usize>) -> usize {
    let group = |i: usize| match hosts {
        None => i,
        Some(h) => (0..h).find(|g| i < (g + 1) * n / h).unwrap_or(h - 1),
    };
    let boundary = (0..n)
        .filter(|&i| {
            let (a, b) = ((i + n - 1) % n, (i + 1) % n);
            group(a) != group(i) || group(b) != group(i)
        })
        .count();
    1 + n + boundary
}

/// Bytes published per tick as nashtrack encodes them (Zenoh's own
/// framing not counted), at tick 1,000 of run `run_id`: the tick, N full
/// reports and the iterates counted by [`publications`], each vector N d
/// = 2 N floats (robots).
fn bytes_per_tick(n: usize, hosts: Option<usize>, run_id: u64) -> usize {
    use nashtrack_net::wire::{encode, Envelope, Payload, COORDINATOR, VERSION};
    let len = |sender: u32, payload: Payload| {
        encode(&Envelope {
            version: VERSION,
            run: run_id,
            sender,
            k: 1000,
            s: 0,
            payload,
        })
        .len()
    };
    let x = vec![1.0; 2 * n];
    let player = n as u32 - 1;
    let tick = len(COORDINATOR, Payload::Tick { t: 100.0 });
    let report = len(
        player,
        Payload::Report {
            x: x.clone(),
            dropped: Vec::new(),
        },
    );
    let iterate = len(player, Payload::Iterate { x });
    let iterates = publications(n, hosts) - 1 - n;
    tick + n * report + iterates * iterate
}

/// One lockstep run of N = 5, tau = 10 with or without a watcher and a
/// page reading its stream; its ticks per second.
fn watched_run(watch: bool, run_id: u64) -> f64 {
    use std::io::{Read, Write};
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let json = std::env::temp_dir().join(format!("nashtrack-watch-{run_id}.json"));
    let mut c = Command::new(BIN);
    c.args([
        "launch",
        "--eps=0.05",
        "--tau=10",
        "--q=20",
        "--ticks=3000",
        "--out=/dev/null",
    ])
    .arg(format!("--run-id={run_id}"))
    .arg(format!("--summary-json={}", json.display()))
    .stdout(Stdio::null())
    .stderr(Stdio::null());
    if watch {
        c.arg(format!("--watch=127.0.0.1:{port}"))
            .arg("--watch-linger=0");
    }
    let mut child = c.spawn().unwrap();
    let reader = watch.then(|| {
        std::thread::spawn(move || {
            let limit = Instant::now() + Duration::from_secs(30);
            let mut s = loop {
                match std::net::TcpStream::connect(("127.0.0.1", port)) {
                    Ok(s) => break s,
                    Err(_) if Instant::now() < limit => {
                        std::thread::sleep(Duration::from_millis(20))
                    }
                    Err(e) => panic!("no watcher: {e}"),
                }
            };
            write!(s, "GET /events HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
            let mut buf = vec![0u8; 1 << 16];
            let mut got = 0usize;
            while let Ok(n) = s.read(&mut buf) {
                if n == 0 {
                    break;
                }
                got += n;
            }
            got
        })
    });
    assert!(child.wait().unwrap().success());
    if let Some(r) = reader {
        assert!(r.join().unwrap() > 0, "the page got nothing");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let _ = std::fs::remove_file(&json);
    v["rows"].as_u64().unwrap() as f64 / v["wall_seconds"].as_f64().unwrap()
}

fn watcher_cost() {
    let mut without = Vec::new();
    let mut with = Vec::new();
    let base = 0x3a7e_0000u64 + std::process::id() as u64 * 16;
    for i in 0..3 {
        without.push(watched_run(false, base + 2 * i));
        with.push(watched_run(true, base + 2 * i + 1));
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (a, b) = (median(&mut without), median(&mut with));
    println!();
    println!("| N = 5, tau = 10, lockstep | ticks/s (median of 3) |");
    println!("| --- | --- |");
    println!("| no watcher | {a:.0} |");
    println!("| `--watch` and a page reading the stream | {b:.0} |");
    println!("| ratio | {:.3} |", b / a);
}

/// CPU per publication at N = 5, one process per player, lockstep, with
/// the fixed cost of a run (Zenoh sessions opened and closed, start-up,
/// teardown) taken out: pairs of runs of `SHORT` and `LONG` ticks,
/// alternated, and the difference of their CPU over the difference of
/// their publications. The whole-run figure of the table above divides
/// the fixed cost in too.
fn cpu_per_publication() {
    const SHORT: u64 = 2000;
    const LONG: u64 = 10_000;
    let mode = PER_PLAYER;
    let n = 5;
    let mut id = 0x0c0f_0000_0000_u64 + std::process::id() as u64 * 64;
    println!("| N = 5, process per player, lockstep | ticks/s ({LONG} ticks) | publications per tick | whole-run CPU per publication, {SHORT} / {LONG} ticks (us) | marginal CPU per publication (us) |");
    println!("| --- | --- | --- | --- | --- |");
    for tau in [1usize, 10] {
        // The tick, N reports and every player's tau iterates a tick.
        let pubs = (1 + n + n * tau) as f64;
        let tau_arg = format!("--tau={tau}");
        for _ in 0..3 {
            let mut one = |ticks| {
                id += 1;
                run_with(mode, n, ticks, id, &[&tau_arg]).expect("run")
            };
            let (a, b) = (one(SHORT), one(LONG));
            let whole = |m: &Measured| m.cpu / (pubs * m.rows as f64) * 1e6;
            let marginal = (b.cpu - a.cpu) / (pubs * (b.rows - a.rows) as f64) * 1e6;
            println!(
                "| tau = {tau} | {:.0} | {pubs} | {:.1} / {:.1} | {marginal:.1} |",
                b.ticks_per_second,
                whole(&a),
                whole(&b)
            );
        }
    }
}

/// DISROPT's ticks per second for the same lockstep run (one MPI rank
/// per player, `bench/disropt_dpca.py`), or why it could not run.
fn disropt(python: &str, tau: usize, ticks: u64) -> Result<f64, String> {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../bench/disropt_dpca.py");
    let out = Command::new("mpirun")
        .args(["--oversubscribe", "-np", "5", python, script])
        .args([
            "--q=20",
            &format!("--tau={tau}"),
            &format!("--ticks={ticks}"),
        ])
        // mpirun refuses root unless told; containers and CI run as root.
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .stderr(Stdio::piped())
        .output()
        .map_err(|e| format!("mpirun: {e}"))?;
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines()
        .find_map(|l| l.strip_prefix("ticks per second "))
        .and_then(|v| v.trim().parse().ok())
        .ok_or_else(|| {
            let err = String::from_utf8_lossy(&out.stderr);
            format!("no figure: {}", err.lines().last().unwrap_or(""))
        })
}

/// nashtrack's lockstep against DISROPT's in the same run: N = 5 robots,
/// ring, q = 20, tau = 1 and 10, one process (one MPI rank) per player,
/// three runs of each alternated, medians. DISROPT runs from
/// `NASHTRACK_DISROPT_PYTHON` (default `python3`), which must import
/// disropt and mpi4py; `mpirun` must be on the path (docs/benchmarks.md).
fn against_disropt() {
    let python = std::env::var("NASHTRACK_DISROPT_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&python)
        .args(["-c", "import disropt, mpi4py"])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        println!(
            "DISROPT: n/a ({python} cannot import disropt and mpi4py; see docs/benchmarks.md)"
        );
        return;
    }
    let mode = PER_PLAYER;
    let mut id = 0x0d15_0000_0000_u64 + std::process::id() as u64 * 64;
    println!("| N = 5, lockstep, one process per player | nashtrack ticks/s (3 runs) | DISROPT ticks/s (3 runs) | nashtrack / DISROPT (medians) |");
    println!("| --- | --- | --- | --- |");
    for (tau, ours_ticks, their_ticks) in [(1usize, 5000u64, 1000u64), (10, 2000, 300)] {
        let tau_arg = format!("--tau={tau}");
        let (mut ours, mut theirs) = (Vec::new(), Vec::new());
        for _ in 0..3 {
            id += 1;
            match run_with(mode, 5, ours_ticks, id, &[&tau_arg]) {
                Ok(m) => ours.push(m.ticks_per_second),
                Err(e) => println!("nashtrack tau = {tau}: {e}"),
            }
            match disropt(&python, tau, their_ticks) {
                Ok(v) => theirs.push(v),
                Err(e) => println!("DISROPT tau = {tau}: {e}"),
            }
        }
        let list = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.0}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
        };
        let (a, b) = (list(&ours), list(&theirs));
        let ratio = median(&mut ours) / median(&mut theirs);
        println!("| tau = {tau} | {a} | {b} | {ratio:.2} |");
    }
}

fn main() {
    let which = std::env::var("NASHTRACK_SCALE").unwrap_or_default();
    if which == "watch" {
        return watcher_cost();
    }
    if which == "cpu" {
        return cpu_per_publication();
    }
    if which == "disropt" {
        return against_disropt();
    }
    let only: Option<Vec<usize>> = (!which.is_empty()).then(|| {
        which
            .split(',')
            .filter_map(|v| v.trim().parse().ok())
            .collect()
    });
    let ns = only.unwrap_or_else(|| vec![5, 20, 100, 200, 1000, 2000]);
    println!("| mode | N | ticks | ticks/s | start-up (s) | launch to tick 0 + teardown (s) | memory per player (MB) | publications per tick | bytes published per tick | CPU per publication (us) |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let mut id = 0x0005_ca1e_0000_u64 + std::process::id() as u64 * 64;
    for &n in &ns {
        let ticks = match n {
            0..=5 => 2000,
            6..=20 => 1000,
            21..=100 => 300,
            101..=200 => 150,
            201..=1000 => 60,
            _ => 20,
        };
        // Past 1,000 players, 8 hosts (at most 250 seats each).
        let (hosts, peers, routed) = match n > 1000 {
            true => (8, "8 hosts", "8 hosts, router"),
            false => (4, "4 hosts", "4 hosts, router"),
        };
        let modes = [
            PER_PLAYER,
            Mode {
                name: peers,
                hosts: Some(hosts),
                router: false,
            },
            Mode {
                name: "process per player, router",
                hosts: None,
                router: true,
            },
            Mode {
                name: routed,
                hosts: Some(hosts),
                router: true,
            },
        ];
        for mode in modes {
            if mode.hosts.is_none() && n > 200 {
                println!(
                    "| {} | {n} | – | not run: {n} processes on 2 cores | | | | | | |",
                    mode.name
                );
                continue;
            }
            id += 1;
            match run(mode, n, ticks, id) {
                Ok(m) => {
                    let pubs = publications(n, mode.hosts);
                    let total = pubs as f64 * m.rows as f64;
                    println!(
                        "| {} | {n} | {} | {:.1} | {:.2} | {:.1} | {:.1} | {pubs} | {} | {:.0} |",
                        mode.name,
                        m.rows - 1,
                        m.ticks_per_second,
                        m.startup,
                        m.overhead,
                        m.peak_rss as f64 / n as f64 / 1e6,
                        bytes_per_tick(n, mode.hosts, id),
                        m.cpu / total * 1e6,
                    );
                }
                Err(e) => println!("| {} | {n} | – | {e} | | | | | | |", mode.name),
            }
        }
    }
    if which.is_empty() {
        watcher_cost();
    }
}
