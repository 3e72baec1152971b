//! Networked throughput against the network's own floor, measured in the
//! same run: a raw Zenoh ping-pong between two processes with the same
//! configuration (peer mode, TCP on 127.0.0.1, Block, express) and the
//! same payload size as one iterate, then `nashtrack launch` in lockstep
//! for N = 5 and N = 20, then `--realtime` with h = 1 ms.
//!
//! `cargo bench -p nashtrack --bench net` prints a markdown table.

use std::net::TcpListener;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use zenoh::qos::CongestionControl;
use zenoh::Wait;

const BIN: &str = env!("CARGO_BIN_EXE_nashtrack");
const ROUND_TRIPS: usize = 5000;

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn session(listen: Option<u16>, connect: Option<u16>) -> nashtrack_net::ZenohOptions {
    nashtrack_net::ZenohOptions {
        listen: listen
            .map(|p| vec![format!("tcp/127.0.0.1:{p}")])
            .unwrap_or_default(),
        connect: connect
            .map(|p| vec![format!("tcp/127.0.0.1:{p}")])
            .unwrap_or_default(),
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

/// The pong side: echo every sample on `bench/pong` from inside the
/// subscriber callback (as the players handle iterates), until an empty one.
fn pong(port: u16) {
    runtime().block_on(async {
        let s = nashtrack_net::open(&session(Some(port), None))
            .await
            .unwrap();
        let publ = s
            .declare_publisher("bench/pong")
            .congestion_control(CongestionControl::Block)
            .express(true)
            .await
            .unwrap();
        let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
        let _sub = s
            .declare_subscriber("bench/ping")
            .callback(move |sample| {
                if sample.payload().is_empty() {
                    let _ = done_tx.send(());
                } else {
                    let _ = publ.put(sample.payload().clone()).wait();
                }
            })
            .await
            .unwrap();
        let _token = s
            .liveliness()
            .declare_token("bench/pong-ready")
            .await
            .unwrap();
        let _ = tokio::task::spawn_blocking(move || done_rx.recv()).await;
        let _ = s.close().await;
    });
}

/// Median round trip over ROUND_TRIPS ping-pongs of `bytes` bytes, the
/// next ping sent from inside the pong's callback.
fn ping_pong(bytes: usize) -> Duration {
    let port = free_port();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .env("NASHTRACK_BENCH_PONG", port.to_string())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let rtt = runtime().block_on(async {
        let s = nashtrack_net::open(&session(None, Some(port)))
            .await
            .unwrap();
        let ready = s
            .liveliness()
            .declare_subscriber("bench/pong-ready")
            .history(true)
            .await
            .unwrap();
        let _ = tokio::time::timeout(Duration::from_secs(30), ready.recv_async())
            .await
            .expect("pong never came up");
        let publ = std::sync::Arc::new(
            s.declare_publisher("bench/ping")
                .congestion_control(CongestionControl::Block)
                .express(true)
                .await
                .unwrap(),
        );
        while !publ.matching_status().await.unwrap().matching() {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        let payload = vec![7u8; bytes];
        let total = ROUND_TRIPS + 200;
        let (done_tx, done_rx) = std::sync::mpsc::channel::<Vec<Duration>>();
        let state = std::sync::Mutex::new((Instant::now(), Vec::with_capacity(total)));
        let (p, pl) = (publ.clone(), payload.clone());
        let _sub = s
            .declare_subscriber("bench/pong")
            .callback(move |_| {
                let mut st = state.lock().unwrap();
                let dt = st.0.elapsed();
                st.1.push(dt);
                if st.1.len() == total {
                    let _ = done_tx.send(std::mem::take(&mut st.1));
                    return;
                }
                st.0 = Instant::now();
                let _ = p.put(pl.clone()).wait();
            })
            .await
            .unwrap();
        publ.put(payload.clone()).await.unwrap();
        let times = tokio::task::spawn_blocking(move || {
            done_rx
                .recv_timeout(Duration::from_secs(60))
                .expect("ping-pong stalled")
        })
        .await
        .unwrap();
        publ.put(Vec::<u8>::new()).await.unwrap();
        let _ = s.close().await;
        let mut t = times[200..].to_vec();
        t.sort();
        t[t.len() / 2]
    });
    let _ = child.wait();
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
    Launch {
        ticks_per_s: field(&text, "ticks per second"),
        missed,
        rss_kb: rss,
        threads,
    }
}

fn main() {
    if let Ok(port) = std::env::var("NASHTRACK_BENCH_PONG") {
        pong(port.parse().unwrap());
        return;
    }
    // An iterate envelope of the robots game: 10 floats and the header.
    let iterate_bytes = nashtrack_net::wire::encode(&nashtrack_net::wire::Envelope {
        version: nashtrack_net::wire::VERSION,
        run: 0,
        sender: 0,
        k: 0,
        s: 0,
        payload: nashtrack_net::wire::Payload::Iterate { x: vec![0.0; 10] },
    })
    .len();
    let rtt = ping_pong(iterate_bytes);
    let rtt_us = rtt.as_secs_f64() * 1e6;
    println!("raw zenoh ping-pong, {iterate_bytes}-byte payload: median round trip {rtt_us:.1} us ({ROUND_TRIPS} round trips, same run)\n");
    println!(
        "| run | ticks/s | us per tick | tick / round trip | player RSS (MB) | player threads |"
    );
    println!("| --- | --- | --- | --- | --- | --- |");
    let row = |name: &str, l: &Launch| {
        let us = 1e6 / l.ticks_per_s;
        println!(
            "| {name} | {:.0} | {us:.1} | {:.2} | {:.1} | {} |",
            l.ticks_per_s,
            us / rtt_us,
            l.rss_kb as f64 / 1024.0,
            l.threads
        );
    };
    let base = 0x0be7_0000_0000_0000u64 ^ ((std::process::id() as u64) << 8);
    row(
        "lockstep N=5 tau=1 (robots)",
        &launch(&["--ticks=20000"], base + 1),
    );
    row(
        "lockstep N=20 tau=1 (quadratic, d=1)",
        &launch(
            &[
                "--scenario=quadratic",
                "--players=20",
                "--dim=1",
                "--q=5",
                "--eps=0.1",
                "--ticks=5000",
            ],
            base + 2,
        ),
    );
    let rt = launch(&["--realtime", "--h=0.001", "--ticks=10000"], base + 3);
    row("realtime h=1ms N=5 (robots)", &rt);
    let missed = rt.missed.unwrap_or(f64::NAN);
    println!(
        "\nrealtime h = 1 ms: {missed} of 10001 deadlines missed ({:.3} %)",
        100.0 * missed / 10001.0
    );
}
