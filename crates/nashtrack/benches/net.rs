//! Networked throughput against the network's own floor, measured in the
//! same run: raw Zenoh round trips (a ping-pong between two processes, and
//! a star: one process asking N and waiting for all N answers) with the same
//! configuration (peer mode, Unix sockets as `launch` links by default,
//! Block, express) and the same payload size as one iterate, with the CPU
//! time of every process of them per publication; then `nashtrack launch`
//! in lockstep for N = 5 and N = 20, then `--realtime` with h = 1 ms.
//!
//! `cargo bench -p nashtrack --bench net` prints a markdown table;
//! `NASHTRACK_NET=floors` only the raw Zenoh floors, and
//! `NASHTRACK_NET_LINK=tcp` measures them over TCP on loopback instead.

use std::net::TcpListener;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use zenoh::Wait;

mod common;

const BIN: &str = env!("CARGO_BIN_EXE_nashtrack");
const ROUND_TRIPS: usize = 5000;

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The raw floors' endpoint of "port" `p`: a Unix socket (Zenoh's
/// `unixsock-stream`), as `launch` links its processes by default, or with
/// `NASHTRACK_NET_LINK=tcp` TCP on loopback (`launch --link tcp`).
fn endpoint(p: u16) -> String {
    if std::env::var("NASHTRACK_NET_LINK").as_deref() == Ok("tcp") {
        format!("tcp/127.0.0.1:{p}")
    } else {
        format!("unixsock-stream//tmp/nashtrack-bench-{p}.sock")
    }
}

fn session(listen: Option<u16>, connect: Option<u16>) -> nashtrack_net::ZenohOptions {
    nashtrack_net::ZenohOptions {
        listen: listen.map(|p| vec![endpoint(p)]).unwrap_or_default(),
        connect: connect.map(|p| vec![endpoint(p)]).unwrap_or_default(),
        connect_timeout_ms: Some(30_000),
        ..Default::default()
    }
}

/// The same thread configuration as `nashtrack`'s processes.
fn runtime() -> tokio::runtime::Runtime {
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        std::env::set_var("ZENOH_RUNTIME", nashtrack_net::ZENOH_RUNTIME);
    }
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap()
}

/// The pong side: answer every sample on `bench/ping` with `reply` bytes
/// on `bench/pong` from inside the subscriber callback (as the players
/// answer a tick with their report), until an empty one.
fn pong(port: u16, reply: usize) {
    runtime().block_on(async {
        let s = nashtrack_net::open(&session(Some(port), None))
            .await
            .unwrap();
        // The same publisher settings as nashtrack's own messages.
        let publ = nashtrack_net::publisher(&s, "bench/pong".into())
            .await
            .unwrap();
        let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
        let answer = vec![9u8; reply];
        let _sub = s
            .declare_subscriber("bench/ping")
            .callback(move |sample| {
                if sample.payload().is_empty() {
                    let _ = done_tx.send(());
                } else {
                    let _ = publ.put(answer.clone()).wait();
                }
            })
            .await
            .unwrap();
        let _token = s
            .liveliness()
            .declare_token(format!("bench/pong-ready/{port}"))
            .await
            .unwrap();
        let _ = tokio::task::spawn_blocking(move || done_rx.recv()).await;
        let _ = s.close().await;
    });
}

/// CPU time (user + system, all threads) of process `pid` so far, in
/// seconds, from /proc/<pid>/stat.
fn cpu_of(pid: u32) -> f64 {
    common::stat_seconds(&pid.to_string(), 14, 15)
}

/// What one star measured.
struct Star {
    /// Median round time.
    round: Duration,
    /// CPU time of every process of the star (the asker and its `n` pongs)
    /// over the timed rounds, per publication (each round publishes one
    /// ask and `n` answers).
    cpu_per_publication: Duration,
}

/// Median time over ROUND_TRIPS rounds of: publish `ask` bytes to `n`
/// pong processes, wait for all `n` answers of `reply` bytes; the next
/// round starts from inside the callback that takes the last answer. With
/// `n = 1` it is the plain ping-pong round trip; with `n = N` it is what
/// the network alone costs a primed lockstep tick (tick out, N reports in).
fn star(n: usize, ask: usize, reply: usize) -> Star {
    let ports: Vec<u16> = (0..n).map(|_| free_port()).collect();
    let mut children: Vec<_> = ports
        .iter()
        .map(|p| {
            Command::new(std::env::current_exe().unwrap())
                .env("NASHTRACK_BENCH_PONG", format!("{p}:{reply}"))
                .stdout(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    let rtt = runtime().block_on(async {
        let mut opts = session(None, None);
        opts.connect = ports.iter().map(|&p| endpoint(p)).collect();
        let s = nashtrack_net::open(&opts).await.unwrap();
        let ready = s
            .liveliness()
            .declare_subscriber("bench/pong-ready/*")
            .history(true)
            .await
            .unwrap();
        for _ in 0..n {
            let _ = tokio::time::timeout(Duration::from_secs(30), ready.recv_async())
                .await
                .expect("a pong never came up");
        }
        let publ = std::sync::Arc::new(
            nashtrack_net::publisher(&s, "bench/ping".into())
                .await
                .unwrap(),
        );
        while !publ.matching_status().await.unwrap().matching() {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        let payload = vec![7u8; ask];
        let total = ROUND_TRIPS + 200;
        let (done_tx, done_rx) = std::sync::mpsc::channel::<Vec<Duration>>();
        // (round started, answers of this round, durations)
        let state = std::sync::Mutex::new((Instant::now(), 0usize, Vec::with_capacity(total)));
        let (p, pl) = (publ.clone(), payload.clone());
        let pids: Vec<u32> = children
            .iter()
            .map(|c| c.id())
            .chain([std::process::id()])
            .collect();
        let cpu = move || pids.iter().map(|&p| cpu_of(p)).sum::<f64>();
        let _sub = s
            .declare_subscriber("bench/pong")
            .callback(move |_| {
                let mut st = state.lock().unwrap();
                st.1 += 1;
                if st.1 < n {
                    return;
                }
                let dt = st.0.elapsed();
                st.2.push(dt);
                if st.2.len() == total {
                    let _ = done_tx.send(std::mem::take(&mut st.2));
                    return;
                }
                st.0 = Instant::now();
                st.1 = 0;
                let _ = p.put(pl.clone()).wait();
            })
            .await
            .unwrap();
        let cpu0 = cpu();
        publ.put(payload.clone()).await.unwrap();
        let times = tokio::task::spawn_blocking(move || {
            done_rx
                .recv_timeout(Duration::from_secs(60))
                .expect("ping-pong stalled")
        })
        .await
        .unwrap();
        let spent = cpu() - cpu0;
        publ.put(Vec::<u8>::new()).await.unwrap();
        let _ = s.close().await;
        let mut t = times[200..].to_vec();
        t.sort();
        Star {
            round: t[t.len() / 2],
            cpu_per_publication: Duration::from_secs_f64(spent / (total * (n + 1)) as f64),
        }
    });
    for c in &mut children {
        let _ = c.wait();
    }
    rtt
}

fn field(out: &str, label: &str) -> f64 {
    out.lines()
        .find(|l| l.starts_with(label))
        .and_then(|l| l[label.len()..].split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no `{label}` in:\n{out}"))
}

/// Max RSS (kB) and threads over the player processes of `run_id`.
fn sample_players(run_id: u64) -> (u64, u64, usize) {
    let needle = format!("--run-id={run_id}");
    let (mut rss, mut threads, mut n) = (0, 0, 0);
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
        if !(cmd.contains(&needle) && cmd.contains(" player ")) {
            continue;
        }
        let Ok(status) = std::fs::read_to_string(e.path().join("status")) else {
            continue;
        };
        let get = |k: &str| {
            status
                .lines()
                .find(|l| l.starts_with(k))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<u64>().ok())
                .unwrap_or(0)
        };
        rss = rss.max(get("VmRSS:"));
        threads = threads.max(get("Threads:"));
        n += 1;
    }
    (rss, threads, n)
}

struct Launch {
    ticks_per_s: f64,
    /// Median time from a tick going out to its last report coming in.
    p50_latency_us: f64,
    missed: Option<f64>,
    rss_kb: u64,
    threads: u64,
}

fn launch(args: &[&str], run_id: u64) -> Launch {
    let mut child = Command::new(BIN)
        .arg("launch")
        .args(args)
        .args(["--out=/dev/null", &format!("--run-id={run_id}")])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let (mut rss, mut threads) = (0, 0);
    while child.try_wait().unwrap().is_none() {
        let (r, t, n) = sample_players(run_id);
        if n > 0 {
            rss = rss.max(r);
            threads = threads.max(t);
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "launch failed:\n{text}");
    let missed = text
        .lines()
        .any(|l| l.starts_with("missed deadlines"))
        .then(|| field(&text, "missed deadlines"));
    // `tick latency (us)    p50 366, p99 800, ...`
    let p50_latency_us = text
        .lines()
        .find_map(|l| l.strip_prefix("tick latency (us)"))
        .and_then(|l| l.trim_start().strip_prefix("p50 "))
        .and_then(|l| l.split(',').next())
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no tick latency in:\n{text}"));
    Launch {
        ticks_per_s: field(&text, "ticks per second"),
        p50_latency_us,
        missed,
        rss_kb: rss,
        threads,
    }
}

fn envelope_len(payload: nashtrack_net::wire::Payload) -> usize {
    nashtrack_net::wire::encode(&nashtrack_net::wire::Envelope {
        version: nashtrack_net::wire::VERSION,
        run: 0,
        sender: 0,
        k: 0,
        s: 0,
        payload,
    })
    .len()
}

fn report_len(entries: usize) -> usize {
    envelope_len(nashtrack_net::wire::Payload::Report {
        x: vec![0.0; entries],
        dropped: vec![],
    })
}

/// Whether this process may use SCHED_FIFO (root or CAP_SYS_NICE).
fn may_use_fifo() -> bool {
    Command::new(BIN)
        .args(["launch", "--rt-priority=10", "--ticks=1", "--out=/dev/null"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// `nashtrack jitter` for 10 s of 1 ms periods: what the machine itself
/// takes from a running thread, an estimate of the floor of a real-time
/// run's misses.
fn jitter(extra: &[&str]) -> String {
    let out = Command::new(BIN)
        .args(["jitter", "--h=0.001", "--seconds=10"])
        .args(extra)
        .stderr(Stdio::null())
        .output()
        .expect("nashtrack jitter runs");
    assert!(out.status.success(), "nashtrack jitter failed");
    String::from_utf8(out.stdout)
        .expect("utf-8")
        .trim()
        .replace('\n', "; ")
}

fn main() {
    if let Ok(arg) = std::env::var("NASHTRACK_BENCH_PONG") {
        let (port, reply) = arg.split_once(':').unwrap();
        pong(port.parse().unwrap(), reply.parse().unwrap());
        return;
    }
    let f = floors();
    if std::env::var("NASHTRACK_NET").as_deref() == Ok("floors") {
        return;
    }
    println!(
        "| run | ticks/s | us per tick | p50 tick latency (us) | floor: star (us) | tick / star | tick / round trip | latency / star | player RSS (MB) | player threads |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let base = 0x0be7_0000_0000_0000u64 ^ ((std::process::id() as u64) << 8);
    let fifo_allowed = may_use_fifo();
    lockstep_rows(&f, base, fifo_allowed);
    let secure_line = secure_rows(&f, base);
    realtime_rows(&f, base, fifo_allowed, &secure_line);
}

/// The network's own floor, measured first.
struct Floors {
    rtt_us: f64,
    star5: f64,
    star20: f64,
}

fn floors() -> Floors {
    // The robots game's iterate: 10 floats and the header.
    let iterate = envelope_len(nashtrack_net::wire::Payload::Iterate { x: vec![0.0; 10] });
    let tick = envelope_len(nashtrack_net::wire::Payload::Tick { t: 0.0 });
    let us = |d: Duration| d.as_secs_f64() * 1e6;
    let (pp, s5, s20) = (
        star(1, iterate, iterate),
        star(5, tick, report_len(10)),
        star(20, tick, report_len(20)),
    );
    let f = Floors {
        rtt_us: us(pp.round),
        star5: us(s5.round),
        star20: us(s20.round),
    };
    println!("raw zenoh, same run ({ROUND_TRIPS} rounds each, median; CPU of every process of it per publication):");
    println!(
        "- ping-pong, {iterate}-byte payload: round trip {:.1} us; CPU {:.1} us per publication",
        f.rtt_us,
        us(pp.cpu_per_publication)
    );
    println!(
        "- star N=5 ({tick}-byte ask to 5 processes, 5 {}-byte answers): {:.1} us; CPU {:.1} us per publication",
        report_len(10),
        f.star5,
        us(s5.cpu_per_publication)
    );
    println!(
        "- star N=20 ({tick}-byte ask to 20 processes, 20 {}-byte answers): {:.1} us; CPU {:.1} us per publication\n",
        report_len(20),
        f.star20,
        us(s20.cpu_per_publication)
    );
    f
}

/// One table row. A real-time tick lasts h by construction: its cost
/// against the floor is its latency (tick out to last report in), not
/// 1 / ticks per second.
fn row(name: &str, l: &Launch, floor: f64, rtt_us: f64) {
    let tick_us = 1e6 / l.ticks_per_s;
    let (per_star, per_rtt) = match l.missed {
        Some(_) => ("—".to_string(), "—".to_string()),
        None => (
            format!("{:.2}", tick_us / floor),
            format!("{:.2}", tick_us / rtt_us),
        ),
    };
    println!(
        "| {name} | {:.0} | {tick_us:.1} | {:.0} | {floor:.1} | {per_star} | {per_rtt} | {:.2} | {:.1} | {} |",
        l.ticks_per_s,
        l.p50_latency_us,
        l.p50_latency_us / floor,
        l.rss_kb as f64 / 1024.0,
        l.threads
    );
}

fn lockstep_rows(f: &Floors, base: u64, fifo_allowed: bool) {
    row(
        "lockstep N=5 tau=1 (robots)",
        &launch(&["--ticks=20000"], base + 1),
        f.star5,
        f.rtt_us,
    );
    if fifo_allowed {
        row(
            "lockstep N=5 tau=1 (robots), --rt-priority 10",
            &launch(&["--ticks=20000", "--rt-priority=10"], base + 5),
            f.star5,
            f.rtt_us,
        );
    }
    let n20 = [
        "--scenario=quadratic",
        "--players=20",
        "--dim=1",
        "--q=5",
        "--eps=0.1",
        "--ticks=5000",
    ];
    row(
        "lockstep N=20 tau=1 (quadratic, d=1)",
        &launch(&n20, base + 2),
        f.star20,
        f.rtt_us,
    );
}

/// `--secure` through a router: authenticated TCP, then QUIC with mutual
/// TLS (encrypted), alternated so that both see the same machine. Returns
/// the summary line of the ratios.
fn secure_rows(f: &Floors, base: u64) -> String {
    let mut secure = [Vec::new(), Vec::new()];
    for r in 0..2 {
        for (i, transport) in ["--transport=tcp", "--transport=quic"].iter().enumerate() {
            let l = launch(
                &["--ticks=5000", "--secure", transport],
                base + 30 + 2 * r + i as u64,
            );
            secure[i].push(l);
        }
    }
    row(
        "secure N=5 tau=1, router, tcp (authenticated, clear)",
        &secure[0][0],
        f.star5,
        f.rtt_us,
    );
    row(
        "secure N=5 tau=1, router, quic (mutual TLS, encrypted)",
        &secure[1][0],
        f.star5,
        f.rtt_us,
    );
    let rates = |v: &[Launch]| {
        v.iter()
            .map(|l| format!("{:.0}", l.ticks_per_s))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let ratios: Vec<String> = secure[1]
        .iter()
        .zip(&secure[0])
        .map(|(q, t)| format!("{:.2}", q.ticks_per_s / t.ticks_per_s))
        .collect();
    format!(
        "secure ticks/s, two alternated runs each: tcp {}; quic {}; quic / tcp {}",
        rates(&secure[0]),
        rates(&secure[1]),
        ratios.join(", ")
    )
}

/// Real time at h = 1 ms, three runs per scheduling policy (misses are
/// rare events: one lucky or unlucky run must not stand for the rate),
/// each policy after its own floor measured by `nashtrack jitter`.
fn realtime_rows(f: &Floors, base: u64, fifo_allowed: bool, secure_line: &str) {
    let floor_default = jitter(&[]);
    let floor_fifo = fifo_allowed.then(|| jitter(&["--rt-priority=10"]));
    let realtime = ["--realtime", "--h=0.001", "--ticks=10000"];
    let rt = launch(&realtime, base + 3);
    row("realtime h=1ms N=5 (robots)", &rt, f.star5, f.rtt_us);
    let mut default_runs = vec![rt];
    for r in 0..2 {
        default_runs.push(launch(&realtime, base + 6 + r));
    }
    let fifo_runs: Vec<Launch> = match fifo_allowed {
        false => Vec::new(),
        true => {
            let args: Vec<&str> = realtime
                .iter()
                .copied()
                .chain(["--rt-priority=10"])
                .collect();
            let runs: Vec<Launch> = (0..3).map(|r| launch(&args, base + 10 + r)).collect();
            row(
                "realtime h=1ms N=5, --rt-priority 10",
                &runs[0],
                f.star5,
                f.rtt_us,
            );
            runs
        }
    };
    println!();
    println!("{secure_line}");
    for (what, runs, floor) in [
        ("default scheduling", &default_runs, Some(floor_default)),
        ("--rt-priority 10", &fifo_runs, floor_fifo),
    ] {
        if runs.is_empty() {
            println!("realtime h = 1 ms, {what}: not run (SCHED_FIFO not permitted here)");
            continue;
        }
        let rates: Vec<String> = runs
            .iter()
            .map(|l| {
                let missed = l.missed.unwrap_or(f64::NAN);
                format!("{missed} ({:.3} %)", 100.0 * missed / 10001.0)
            })
            .collect();
        println!(
            "realtime h = 1 ms, {what}: deadlines missed of 10001, three runs: {}",
            rates.join(", ")
        );
        if let Some(floor) = floor {
            println!("  floor, `nashtrack jitter` with nothing else running: {floor}");
        }
    }
}
