//! End-to-end tests: the real `nashtrack` binary, spawned as processes
//! talking over Zenoh on 127.0.0.1. No external service is needed.
//!
//! Every wait is bounded; ports are picked by the test; synchronisation is
//! on observable events (a process exiting, a trace growing, a tick seen
//! on the bus), never on a fixed sleep.

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_nashtrack");

mod hostile;
mod nasty;

/// A path for a test's file, under cargo's scratch folder for integration
/// tests (inside `target/`, not the machine's /tmp), one folder per run.
fn tmp(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("run-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A folder removed when dropped, even when the test fails: for secrets.
struct RemoveOnDrop(PathBuf);

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A base port with the next `n` free too, for a test's listeners.
///
/// Ranges come from below the OS's ephemeral range (32768 and up on
/// Linux), where the outgoing connections of the many Zenoh sessions of
/// concurrent tests take their ports: a range picked there could be taken
/// between the check and the bind. Tests of this binary get disjoint
/// ranges, handed out in turn from a start that depends on the process id
/// (so two test runs at once rarely meet), and each range is checked free.
fn free_base_port(n: usize) -> u16 {
    use std::sync::Mutex;
    const LOW: u32 = 20_000;
    const HIGH: u32 = 32_000;
    static NEXT: Mutex<u32> = Mutex::new(0);
    let mut next = NEXT.lock().unwrap_or_else(|e| e.into_inner());
    if *next == 0 {
        *next = LOW + (std::process::id() % 40) * 300;
    }
    for _ in 0..200 {
        if *next + n as u32 + 1 >= HIGH {
            *next = LOW;
        }
        let base = *next as u16;
        *next += n as u32 + 1;
        let all: Result<Vec<_>, _> = (0..=n as u16)
            .map(|i| TcpListener::bind(("127.0.0.1", base + i)))
            .collect();
        if all.is_ok() {
            return base;
        }
    }
    panic!("no free port range");
}

/// Runs a command to completion within `limit`, killing it otherwise.
fn run_with_timeout(cmd: &mut Command, limit: Duration) -> Output {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn nashtrack");
    let deadline = Instant::now() + limit;
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "timed out after {limit:?}\nstdout:\n{}\nstderr:\n{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn ok(out: &Output) -> String {
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "failed: {}\nstdout:\n{stdout}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

struct Rows {
    k: Vec<u64>,
    tracking: Vec<f64>,
    consensus: Vec<f64>,
}

fn read_trace(p: &Path) -> Rows {
    let text = std::fs::read_to_string(p).unwrap();
    let mut lines = text.lines();
    assert!(lines
        .next()
        .unwrap()
        .starts_with("k,t,tracking_error,consensus_error"));
    let mut r = Rows {
        k: vec![],
        tracking: vec![],
        consensus: vec![],
    };
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        r.k.push(f[0].parse().unwrap());
        r.tracking.push(f[2].parse().unwrap());
        r.consensus.push(f[3].parse().unwrap());
    }
    r
}

/// A run's `--summary-json` outcome.
fn outcome(p: &Path) -> serde_json::Value {
    let text =
        std::fs::read_to_string(p).unwrap_or_else(|e| panic!("no summary {}: {e}", p.display()));
    serde_json::from_str(&text).unwrap()
}

/// The number of drops in a by-reason map of an outcome.
/// Messages dropped, but for repeats: on a loaded machine a tick can be
/// overdue and sent again, and the copies that answer it are dropped as
/// `repeat` by design (docs/protocol.md, "Repeats").
fn drops(v: &serde_json::Value) -> u64 {
    v.as_object()
        .unwrap()
        .iter()
        .filter(|(reason, _)| *reason != "repeat")
        .map(|(_, n)| n.as_u64().unwrap())
        .sum()
}

fn sim(args: &[&str], out: &Path) {
    ok(&run_with_timeout(
        Command::new(BIN)
            .arg("sim")
            .args(args)
            .arg("--out")
            .arg(out),
        Duration::from_secs(120),
    ));
}

fn launch(args: &[&str], out: &Path, extra: &[String]) -> String {
    let base = free_base_port(32);
    ok(&run_with_timeout(
        Command::new(BIN)
            .arg("launch")
            .args(args)
            .arg("--out")
            .arg(out)
            .arg(format!("--base-port={base}"))
            .args(extra),
        Duration::from_secs(300),
    ))
}

/// Networked lockstep equals the simulator to the last bit, reaches
/// consensus and tracks within a bound after the transient.
fn networked_equals_sim_and_tracks(name: &str, args: &[&str], ticks: usize) {
    let r = networked_equals_sim(name, args, ticks);
    // After the transient (last fifth of the run): consensus within 1% of
    // the initial disagreement and tracking within 5% of the initial error.
    let tail = ticks * 4 / 5;
    let max_track = r.tracking[tail..].iter().copied().fold(0.0, f64::max);
    let max_cons = r.consensus[tail..].iter().copied().fold(0.0, f64::max);
    assert!(
        max_cons < 0.01 * r.consensus[0],
        "{name}: consensus {max_cons} vs initial {}",
        r.consensus[0]
    );
    assert!(
        max_track < 0.05 * r.tracking[0],
        "{name}: tracking {max_track} vs initial {}",
        r.tracking[0]
    );
}

/// Networked lockstep equals the simulator to the last bit, every tick
/// reported and nothing dropped; returns the trace.
fn networked_equals_sim(name: &str, args: &[&str], ticks: usize) -> Rows {
    let net = tmp(&format!("{name}-net.csv"));
    let local = tmp(&format!("{name}-sim.csv"));
    let json = tmp(&format!("{name}-summary.json"));
    let summary = launch(args, &net, &[format!("--summary-json={}", json.display())]);
    sim(args, &local);
    let a = std::fs::read(&net).unwrap();
    let b = std::fs::read(&local).unwrap();
    assert!(
        a == b,
        "{name}: networked trace differs from the simulator's"
    );
    let r = read_trace(&net);
    assert_eq!(r.k.len(), ticks + 1);
    assert_eq!(r.k, (0..=ticks as u64).collect::<Vec<_>>());
    let o = outcome(&json);
    assert_eq!(drops(&o["dropped_coordinator"]), 0, "{summary}");
    assert_eq!(o["rows"].as_u64(), Some(ticks as u64 + 1), "{summary}");
    assert!(o["failure"].is_null(), "{summary}");
    r
}

#[test]
fn every_predictor_over_zenoh_matches_sim_bit_for_bit() {
    // dpca is covered above; the model-based ones add prediction rounds
    // (steps 0..R of every tick) to the wire.
    for p in ["none", "damped:0.5", "newton:2", "taylor:1"] {
        let flag = format!("--predictor={p}");
        let args = ["--eps=0.5", "--tau=2", "--q=2", "--ticks=300", &flag];
        let name = format!("predictor-{}", p.replace(':', "-"));
        if p.starts_with("newton") || p.starts_with("taylor") {
            networked_equals_sim_and_tracks(&name, &args, 300);
        } else {
            networked_equals_sim(&name, &args, 300);
        }
    }
}

#[test]
fn robots_ring_over_zenoh_matches_sim_bit_for_bit() {
    networked_equals_sim_and_tracks(
        "robots",
        &["--eps=0.05", "--tau=10", "--q=20", "--ticks=600"],
        600,
    );
}

#[test]
fn cournot_complete_graph_of_eight_over_zenoh_matches_sim() {
    networked_equals_sim_and_tracks(
        "cournot",
        &[
            "--scenario=cournot",
            "--players=8",
            "--graph=complete",
            "--alpha=0.05",
            "--eps=0.05",
            "--tau=2",
            "--q=5",
            "--ticks=1000",
        ],
        1000,
    );
}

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

fn processes_with(needle: &str) -> Vec<u32> {
    let mut pids = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if let Ok(cmd) = std::fs::read(e.path().join("cmdline")) {
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            if cmd.contains(needle) && cmd.contains(BIN) {
                pids.push(pid);
            }
        }
    }
    pids
}

fn wait_for(limit: Duration, what: &str, mut cond: impl FnMut() -> bool) {
    let deadline = Instant::now() + limit;
    while !cond() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Starts `nashtrack launch` with `args`, a known run id and ports, and the
/// trace at `out`; stdout and stderr are captured.
fn spawn_launch(args: &[&str], run_id: u64, base: u16, out: &Path) -> Child {
    Command::new(BIN)
        .arg("launch")
        .args(args)
        .args([format!("--run-id={run_id}"), format!("--base-port={base}")])
        .arg("--out")
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn nashtrack launch")
}

/// Waits until a run has written its first rows (the trace is buffered,
/// so a few KB mean the run is well under way).
fn wait_for_rows(out: &Path) {
    wait_for(Duration::from_secs(60), "the run to write rows", || {
        std::fs::metadata(out)
            .map(|m| m.len() > 4096)
            .unwrap_or(false)
    });
}

/// `kill -9`s player `id` of run `run_id`; returns its pid once it is gone.
fn kill_player(run_id: u64, id: u32) -> u32 {
    let needle = format!("--run-id={run_id}");
    let victim = processes_with(&format!("--id={id} "))
        .into_iter()
        .find(|p| processes_with(&needle).contains(p))
        .unwrap_or_else(|| panic!("player {id} is not running"));
    Command::new("kill")
        .args(["-9", &victim.to_string()])
        .status()
        .unwrap();
    wait_for(
        Duration::from_secs(10),
        "the killed player to be gone",
        || !processes_with(&format!("--id={id} ")).contains(&victim),
    );
    victim
}

#[test]
fn a_killed_player_fails_the_run_cleanly() {
    let out = tmp("killed.csv");
    let run_id = 0x00de_ad00_0000_0000u64 + std::process::id() as u64;
    let base = free_base_port(8);
    let mut child: Child = spawn_launch(
        &["--ticks=100000000", "--tick-timeout=20"],
        run_id,
        base,
        &out,
    );
    let needle = format!("--run-id={run_id}");
    wait_for_rows(&out);
    let killed_at = Instant::now();
    kill_player(run_id, 2);
    wait_for(Duration::from_secs(30), "launch to exit", || {
        child.try_wait().unwrap().is_some()
    });
    let noticed = killed_at.elapsed();
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success(),
        "launch succeeded after a player died"
    );
    assert!(stderr.contains("player 2 died"), "{stderr}");
    assert!(noticed < Duration::from_secs(25), "took {noticed:?}");
    // The trace so far is complete rows only, written and flushed.
    let r = read_trace(&out);
    assert!(r.k.len() > 10);
    assert!(r.k.windows(2).all(|w| w[1] == w[0] + 1));
    wait_for(
        Duration::from_secs(20),
        "no process of the run left",
        || processes_with(&needle).is_empty(),
    );
}

/// The envelope as docs/protocol.md documents it, encoded by hand: an
/// outside attacker's encoder, sharing no code with nashtrack-net's.
mod forge {
    pub const COORDINATOR: u32 = u32::MAX;

    pub enum Payload<'a> {
        Tick(f64),
        Iterate(&'a [f64]),
        Report(&'a [f64], &'a [(u16, u64)]),
        Diverged,
        Stop(bool, &'a str),
        Rejoin(&'a [f64]),
    }

    fn floats(out: &mut Vec<u8>, x: &[f64]) {
        out.extend((x.len() as u64).to_le_bytes());
        for v in x {
            out.extend(v.to_le_bytes());
        }
    }

    pub fn envelope(version: u16, run: u64, sender: u32, k: u64, s: u32, p: Payload) -> Vec<u8> {
        let mut out = Vec::with_capacity(128);
        out.extend(version.to_le_bytes());
        out.extend(run.to_le_bytes());
        out.extend(sender.to_le_bytes());
        out.extend(k.to_le_bytes());
        out.extend(s.to_le_bytes());
        match p {
            Payload::Tick(t) => {
                out.extend(0u32.to_le_bytes());
                out.extend(t.to_le_bytes());
            }
            Payload::Iterate(x) => {
                out.extend(1u32.to_le_bytes());
                floats(&mut out, x);
            }
            Payload::Report(x, dropped) => {
                out.extend(2u32.to_le_bytes());
                floats(&mut out, x);
                out.extend((dropped.len() as u64).to_le_bytes());
                for (code, n) in dropped {
                    out.extend(code.to_le_bytes());
                    out.extend(n.to_le_bytes());
                }
            }
            Payload::Diverged => out.extend(3u32.to_le_bytes()),
            Payload::Stop(ok, reason) => {
                out.extend(4u32.to_le_bytes());
                out.push(ok as u8);
                out.extend((reason.len() as u64).to_le_bytes());
                out.extend(reason.as_bytes());
            }
            Payload::Rejoin(x) => {
                out.extend(5u32.to_le_bytes());
                floats(&mut out, x);
            }
        }
        out
    }
}

/// An outside Zenoh session that knows only the run's id floods every key
/// of a running `tau = 2` run (debug build) with at least 10,000 messages
/// of every kind docs/protocol.md lists as dropped, plus ticks and steps
/// at the edges of their types and replays of real messages. The trace
/// equals the simulator's to the bit, and every message is counted, by
/// reason, by every process it reached.
#[test]
fn a_flood_of_hostile_messages_changes_nothing_and_is_counted_by_reason() {
    let args = [
        "--tau=2",
        "--eps=0.05",
        "--q=20",
        "--h=0.004",
        "--ticks=5000",
    ];
    let net = tmp("flood-net.csv");
    let local = tmp("flood-sim.csv");
    let summary_path = tmp("flood-summary.json");
    sim(&args, &local);
    let run_id = 0x0bad_0000_0000_0000u64 + std::process::id() as u64;
    let base = free_base_port(8);
    let summary_flag = format!("--summary-json={}", summary_path.display());
    // Real time: the run lasts at least TICKS h = 20 s, so the whole flood
    // lands while it runs, and stays exact (a tick waits for every report).
    let launch_args: Vec<&str> = args
        .iter()
        .copied()
        .chain(["--realtime", summary_flag.as_str()])
        .collect();
    let mut child = spawn_launch(&launch_args, run_id, base, &net);
    let sent = flood::run(run_id, base);
    assert!(
        sent.replays >= flood::PER_KIND,
        "only {} real messages to replay",
        sent.replays
    );
    wait_for(Duration::from_secs(300), "the run to finish", || {
        child.try_wait().unwrap().is_some()
    });
    let summary = ok(&child.wait_with_output().unwrap());
    assert_eq!(
        std::fs::read(&net).unwrap(),
        std::fs::read(&local).unwrap(),
        "hostile messages changed the trace:\n{summary}"
    );
    flood::check_counts(&summary_path, &sent, &summary);
}

/// The attacker of the flood test.
mod flood {
    use std::collections::{BTreeMap, HashSet};
    use std::path::Path;
    use std::sync::mpsc;
    use std::time::{Duration, Instant};

    use super::forge::{envelope, Payload, COORDINATOR};

    pub const PER_KIND: u64 = 2_000;
    const VERSION: u16 = 4;
    const TICKS: u64 = 5000;
    const H: f64 = 0.004;
    const EXTREME: [u64; 4] = [1 << 63, (1 << 63) + 1, u64::MAX, u64::MAX - 1];

    /// What was sent, as the drop reasons its receivers must count, once
    /// per process reached.
    #[derive(Default)]
    pub struct Sent {
        pub to_players: BTreeMap<&'static str, u64>,
        pub to_coordinator: BTreeMap<&'static str, u64>,
        pub replays: u64,
    }

    /// The key a kind goes to, and how many processes hear it there.
    #[derive(Clone, Copy)]
    enum To {
        /// `tick` or `control`: all five players.
        Everyone(&'static str),
        /// `rejoin/3`: player 3.
        Rejoin,
        /// `iterate/1`: its two neighbours.
        Iterate,
        /// `report/<i>`: the coordinator.
        Report(u32),
    }

    type Make = Box<dyn Fn(u64) -> Vec<u8>>;

    /// Every kind of hostile message, with the reason it must be dropped for.
    fn kinds(run: u64) -> Vec<(To, &'static str, Make)> {
        let mut k = to_players(run);
        k.extend(to_neighbours(run));
        k.extend(to_the_coordinator(run));
        k
    }

    fn env(run: u64) -> impl Fn(u32, u64, u32, Payload) -> Vec<u8> + Copy + 'static {
        move |sender, k, s, p| envelope(VERSION, run, sender, k, s, p)
    }

    fn tick(k: u64) -> Payload<'static> {
        Payload::Tick(k as f64 * H)
    }

    /// On the tick, control and rejoin keys.
    fn to_players(run: u64) -> Vec<(To, &'static str, Make)> {
        let env = env(run);
        let all = To::Everyone("tick");
        let control = To::Everyone("control");
        let x = [1.0f64; 10];
        vec![
            (
                all,
                "undecodable",
                Box::new(|i| vec![1, 2, (i % 250) as u8]),
            ),
            (all, "too large", Box::new(|_| vec![0xab; 4000])),
            (
                all,
                "wrong version",
                Box::new(move |i| envelope(1, run, COORDINATOR, i, 0, tick(i))),
            ),
            (
                all,
                "wrong run",
                Box::new(move |i| envelope(VERSION, run ^ 1, COORDINATOR, i, 0, tick(i))),
            ),
            (
                all,
                "unexpected payload",
                Box::new(move |i| env(0, i, 0, tick(i))),
            ),
            (
                all,
                "bad tick time",
                Box::new(move |i| {
                    env(
                        COORDINATOR,
                        i % TICKS,
                        0,
                        Payload::Tick((i % TICKS) as f64 * H + 1.0),
                    )
                }),
            ),
            (
                all,
                "stale",
                Box::new(move |_| env(COORDINATOR, 0, 0, Payload::Tick(0.0))),
            ),
            (
                all,
                "future",
                Box::new(move |_| env(COORDINATOR, TICKS, 0, tick(TICKS))),
            ),
            (
                all,
                "beyond the run",
                Box::new(move |i| {
                    env(
                        COORDINATOR,
                        EXTREME[(i % 4) as usize],
                        0,
                        tick(EXTREME[(i % 4) as usize]),
                    )
                }),
            ),
            (
                control,
                "future",
                Box::new(move |_| env(COORDINATOR, TICKS, 0, Payload::Stop(false, "forged"))),
            ),
            (
                control,
                "beyond the run",
                Box::new(move |i| {
                    env(
                        COORDINATOR,
                        EXTREME[(i % 4) as usize],
                        0,
                        Payload::Stop(true, "forged"),
                    )
                }),
            ),
            (
                To::Rejoin,
                "not fault tolerant",
                Box::new(move |i| env(COORDINATOR, 1 + i % TICKS, 0, Payload::Rejoin(&x))),
            ),
        ]
    }

    /// On player 1's iterate key.
    fn to_neighbours(run: u64) -> Vec<(To, &'static str, Make)> {
        let env = env(run);
        let x = [1.0f64; 10];
        let short = [1.0f64; 3];
        let mut nan = [0.0f64; 10];
        nan[1] = f64::NAN;
        nan[9] = f64::INFINITY;
        let it = To::Iterate;
        vec![
            (
                it,
                "spoofed sender",
                Box::new(move |i| env(2, 1 + i % TICKS, 0, Payload::Iterate(&x))),
            ),
            (
                it,
                "wrong dimension",
                Box::new(move |i| env(1, 1 + i % TICKS, 0, Payload::Iterate(&short))),
            ),
            (
                it,
                "non-finite",
                Box::new(move |i| env(1, 1 + i % TICKS, 1, Payload::Iterate(&nan))),
            ),
            (
                it,
                "stale",
                Box::new(move |i| env(1, 0, (i % 2) as u32, Payload::Iterate(&x))),
            ),
            (
                it,
                "future",
                Box::new(move |i| env(1, TICKS, (i % 2) as u32, Payload::Iterate(&x))),
            ),
            (
                it,
                "beyond the run",
                Box::new(move |i| env(1, EXTREME[(i % 4) as usize], 1, Payload::Iterate(&x))),
            ),
            (
                it,
                "bad step",
                Box::new(move |i| {
                    env(
                        1,
                        1 + i % TICKS,
                        [2, 3, u32::MAX][(i % 3) as usize],
                        Payload::Iterate(&x),
                    )
                }),
            ),
            (
                it,
                "unexpected payload",
                Box::new(move |i| env(1, i, 0, Payload::Report(&x, &[]))),
            ),
        ]
    }

    /// On the report keys.
    fn to_the_coordinator(run: u64) -> Vec<(To, &'static str, Make)> {
        let env = env(run);
        let x = [1.0f64; 10];
        let short = [1.0f64; 3];
        let mut nan = [0.0f64; 10];
        nan[1] = f64::NAN;
        let r = To::Report(2);
        vec![
            (
                To::Report(99),
                "unknown sender",
                Box::new(move |i| env(99, i % TICKS, 0, Payload::Report(&x, &[]))),
            ),
            (
                r,
                "spoofed sender",
                Box::new(move |i| env(3, i % TICKS, 0, Payload::Report(&x, &[]))),
            ),
            (
                r,
                "wrong dimension",
                Box::new(move |i| env(2, i % TICKS, 0, Payload::Report(&short, &[]))),
            ),
            (
                r,
                "non-finite",
                Box::new(move |i| env(2, i % TICKS, 0, Payload::Report(&nan, &[]))),
            ),
            (
                r,
                "stale",
                Box::new(move |_| env(2, 0, 0, Payload::Report(&x, &[]))),
            ),
            (
                r,
                "future",
                Box::new(move |_| env(2, TICKS, 0, Payload::Report(&x, &[]))),
            ),
            (
                r,
                "beyond the run",
                Box::new(move |i| env(2, EXTREME[(i % 4) as usize], 0, Payload::Report(&x, &[]))),
            ),
            (
                r,
                "bad drop counts",
                Box::new(move |i| env(2, i % TICKS, 0, Payload::Report(&x, &[(999, i)]))),
            ),
            (
                r,
                "bad step",
                Box::new(move |i| {
                    env(
                        2,
                        i % TICKS,
                        [2, u32::MAX][(i % 2) as usize],
                        Payload::Diverged,
                    )
                }),
            ),
            (
                r,
                "future",
                Box::new(move |_| env(2, TICKS, 0, Payload::Diverged)),
            ),
            (
                r,
                "unexpected payload",
                Box::new(move |i| env(2, i, 0, Payload::Tick(0.0))),
            ),
        ]
    }

    async fn session(base: u16) -> zenoh::Session {
        let endpoints: Vec<String> = (0..=5)
            .map(|i| format!("\"tcp/127.0.0.1:{}\"", base + i))
            .collect();
        let mut config = zenoh::Config::default();
        for (k, v) in [
            ("mode", "\"peer\"".to_string()),
            ("scouting/multicast/enabled", "false".into()),
            ("connect/endpoints", format!("[{}]", endpoints.join(","))),
            ("connect/timeout_ms", "30000".into()),
            ("connect/exit_on_failure", "true".into()),
        ] {
            config.insert_json5(k, &v).unwrap();
        }
        zenoh::open(config).await.unwrap()
    }

    /// Waits until the run is past tick 2 (so k = 0 is stale everywhere).
    async fn wait_for_the_run(session: &zenoh::Session, prefix: &str) {
        let ticks = session
            .declare_subscriber(format!("{prefix}/tick"))
            .await
            .unwrap();
        let deadline = tokio::time::Instant::now() + Duration::from_secs(90);
        loop {
            let s = tokio::time::timeout_at(deadline, ticks.recv_async())
                .await
                .expect("no ticks seen")
                .unwrap();
            let b = s.payload().to_bytes();
            if b.len() >= 26 && u64::from_le_bytes(b[14..22].try_into().unwrap()) >= 3 {
                return;
            }
        }
    }

    async fn publisher(session: &zenoh::Session, key: String) -> zenoh::pubsub::Publisher<'static> {
        let p = session
            .declare_publisher(key)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .await
            .unwrap();
        let deadline = tokio::time::Instant::now() + Duration::from_secs(30);
        while !p.matching_status().await.unwrap().matching() {
            assert!(
                tokio::time::Instant::now() < deadline,
                "no subscriber matched"
            );
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        p
    }

    /// Real iterates and reports as heard, to be published again as they are.
    struct Replayer {
        run: u64,
        rx: mpsc::Receiver<(String, Vec<u8>)>,
        seen: HashSet<Vec<u8>>,
        _subs: Vec<zenoh::pubsub::Subscriber<()>>,
    }

    impl Replayer {
        async fn new(session: &zenoh::Session, prefix: &str, run: u64) -> Replayer {
            let (tx, rx) = mpsc::channel();
            let mut subs = Vec::new();
            for what in ["iterate/*", "report/*"] {
                let tx = tx.clone();
                subs.push(
                    session
                        .declare_subscriber(format!("{prefix}/{what}"))
                        .callback(move |s: zenoh::sample::Sample| {
                            let _ = tx
                                .send((s.key_expr().to_string(), s.payload().to_bytes().to_vec()));
                        })
                        .await
                        .unwrap(),
                );
            }
            Replayer {
                run,
                rx,
                seen: HashSet::new(),
                _subs: subs,
            }
        }

        /// Replays what was heard so far: genuine messages only (the
        /// subscribers also hear this session's own puts), each once.
        async fn replay(&mut self, session: &zenoh::Session, sent: &mut Sent) {
            while let Ok((k, bytes)) = self.rx.try_recv() {
                if sent.replays >= PER_KIND
                    || !genuine(self.run, &k, &bytes)
                    || !self.seen.insert(bytes.clone())
                {
                    continue;
                }
                let to_iterate = k.contains("/iterate/");
                session
                    .put(k, bytes)
                    .congestion_control(zenoh::qos::CongestionControl::Block)
                    .await
                    .unwrap();
                // An iterate reaches its player's two neighbours.
                match to_iterate {
                    true => *sent.to_players.entry("replay").or_default() += 2,
                    false => *sent.to_coordinator.entry("replay").or_default() += 1,
                }
                sent.replays += 1;
            }
        }
    }

    /// Floods the run with every kind, PER_KIND times, then replays real
    /// messages until there have been PER_KIND replays.
    pub fn run(run_id: u64, base: u16) -> Sent {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async {
            let session = session(base).await;
            let prefix = format!("nashtrack/{run_id:016x}");
            wait_for_the_run(&session, &prefix).await;
            let mut replayer = Replayer::new(&session, &prefix, run_id).await;
            let kinds = kinds(run_id);
            let keys: std::collections::BTreeSet<String> =
                kinds.iter().map(|(to, _, _)| key_of(*to)).collect();
            let mut pubs = BTreeMap::new();
            for key in keys {
                let p = publisher(&session, format!("{prefix}/{key}")).await;
                pubs.insert(key, p);
            }
            let mut sent = Sent::default();
            let started = Instant::now();
            for i in 0..PER_KIND {
                for (to, reason, make) in &kinds {
                    pubs[&key_of(*to)].put(make(i)).await.unwrap();
                    let (map, n) = match to {
                        To::Everyone(_) => (&mut sent.to_players, 5),
                        To::Rejoin => (&mut sent.to_players, 1),
                        To::Iterate => (&mut sent.to_players, 2),
                        To::Report(_) => (&mut sent.to_coordinator, 1),
                    };
                    *map.entry(reason).or_default() += n;
                }
                replayer.replay(&session, &mut sent).await;
            }
            let flood_time = started.elapsed();
            // The run slows under the flood: go on replaying until there
            // are PER_KIND replays (the run has thousands of ticks left).
            while sent.replays < PER_KIND && started.elapsed() < Duration::from_secs(120) {
                replayer.replay(&session, &mut sent).await;
                tokio::time::sleep(Duration::from_millis(2)).await;
            }
            eprintln!(
                "flood: {} kinds x {PER_KIND} messages in {flood_time:?}, {} replays in {:?}",
                kinds.len(),
                sent.replays,
                started.elapsed()
            );
            drop(replayer);
            let _ = session.close().await;
            sent
        })
    }

    fn key_of(to: To) -> String {
        match to {
            To::Everyone(k) => k.to_string(),
            To::Rejoin => "rejoin/3".into(),
            To::Iterate => "iterate/1".into(),
            To::Report(i) => format!("report/{i}"),
        }
    }

    /// The drop counts by reason in the run's summary equal what was sent.
    /// A replay lands as stale, duplicate or repeat depending on timing
    /// (or, landing first, makes the genuine one the repeat): one drop each,
    /// so those three are checked together.
    pub fn check_counts(summary_path: &Path, sent: &Sent, summary: &str) {
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(summary_path).unwrap()).unwrap();
        let counted = |v: &serde_json::Value| -> BTreeMap<String, u64> {
            v.as_object()
                .unwrap()
                .iter()
                .map(|(k, n)| (k.clone(), n.as_u64().unwrap()))
                .collect()
        };
        // A tick the flood held up past --repeat-after was sent again, and
        // each of the 5 players answered with its report and its last two
        // iterates (to 2 neighbours each): copies that land as repeat or
        // stale on top of what the flood sent (docs/protocol.md, "Repeats").
        let repeated = report["repeated_ticks"].as_u64().unwrap();
        let coordinator = counted(&report["dropped_coordinator"]);
        let mut players: BTreeMap<String, u64> = BTreeMap::new();
        for p in report["dropped_players"].as_array().unwrap() {
            for (k, n) in counted(p) {
                *players.entry(k).or_default() += n;
            }
        }
        for (got, want, who) in [
            (&coordinator, &sent.to_coordinator, "coordinator"),
            (&players, &sent.to_players, "players"),
        ] {
            let mut want: BTreeMap<String, u64> =
                want.iter().map(|(k, n)| (k.to_string(), *n)).collect();
            let answers = match who {
                "coordinator" => 5 * repeated,
                _ => 5 * 2 * 2 * repeated,
            };
            let replays = want.remove("replay").unwrap_or(0);
            let want_stale = want.remove("stale").unwrap_or(0);
            let mut got = got.clone();
            // Or, landing while the genuine one is still held, as a repeat.
            let stale_or_dup = got.remove("duplicate").unwrap_or(0)
                + got.remove("stale").unwrap_or(0)
                + got.remove("repeat").unwrap_or(0);
            assert_eq!(got, want, "{who}: drops by reason\n{summary}");
            let sent = want_stale + replays;
            assert!(
                (sent..=sent + answers).contains(&stale_or_dup),
                "{who}: stale, duplicate and repeat: {stale_or_dup}, sent {sent} (+ up to {answers} answers to repeated ticks)\n{summary}"
            );
        }
        // Every kind went out PER_KIND times (replays: PER_KIND in all).
        for (reason, n) in sent.to_players.iter().chain(&sent.to_coordinator) {
            assert!(*reason == "replay" || *n >= PER_KIND, "{reason}: only {n}");
        }
        eprintln!("drops: coordinator {coordinator:?}\nplayers {players:?}");
    }

    /// Whether `bytes` on `key` is a message a real player of run `run`
    /// sent (by the documented layout): an iterate or a report of 10
    /// finite entries from the key's own player. The flood's own messages
    /// all fail it.
    fn genuine(run: u64, key: &str, bytes: &[u8]) -> bool {
        let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap());
        let u64_at = |i: usize| u64::from_le_bytes(bytes[i..i + 8].try_into().unwrap());
        if bytes.len() < 38 + 80
            || u16::from_le_bytes([bytes[0], bytes[1]]) != VERSION
            || u64_at(2) != run
        {
            return false;
        }
        let Some(id) = key.rsplit('/').next().and_then(|i| i.parse::<u32>().ok()) else {
            return false;
        };
        let tag = if key.contains("/iterate/") { 1 } else { 2 };
        let x: Vec<f64> = (0..10)
            .map(|i| f64::from_bits(u64_at(38 + 8 * i)))
            .collect();
        u32_at(10) == id
            && u32_at(26) == tag
            && u64_at(30) == 10
            && x.iter().all(|v| v.is_finite())
            && x.iter().any(|v| *v != 1.0)
    }
}

/// Router mode: a `nashtrack router` and every process in client mode
/// through it (hosts that cannot reach each other directly).
#[test]
fn router_mode_runs_through_a_nashtrack_router() {
    let port = free_base_port(1);
    let router_ep = format!("tcp/127.0.0.1:{port}");
    let mut router = Command::new(BIN)
        .args(["router", "--listen", &router_ep])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let run = [
        "--ticks=300",
        "--run-id=4242",
        "--mode=client",
        "--startup-timeout=60",
    ];
    let net = tmp("router-net.csv");
    let local = tmp("router-sim.csv");
    let mut players: Vec<Child> = (0..5)
        .map(|i| {
            Command::new(BIN)
                .arg("player")
                .arg(format!("--id={i}"))
                .args(run)
                .arg(format!("--connect={router_ep}"))
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let out = run_with_timeout(
        Command::new(BIN)
            .arg("coordinator")
            .args(run)
            .arg(format!("--connect={router_ep}"))
            .arg("--out")
            .arg(&net),
        Duration::from_secs(120),
    );
    let summary = ok(&out);
    for p in &mut players {
        wait_for(Duration::from_secs(30), "players to leave", || {
            p.try_wait().unwrap().is_some()
        });
        assert!(p.wait().unwrap().success());
    }
    let _ = router.kill();
    let _ = router.wait();
    sim(&["--ticks=300"], &local);
    assert_eq!(
        std::fs::read(&net).unwrap(),
        std::fs::read(&local).unwrap(),
        "router-mode trace differs from sim:\n{summary}"
    );
}

/// Decodes a PNG and checks it shows something: several colours and a
/// real share of non-white pixels.
fn assert_png_is_a_picture(p: &Path) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(p).unwrap()));
    let mut reader = decoder
        .read_info()
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert!(
        info.width >= 600 && info.height >= 400,
        "{}: {}x{}",
        p.display(),
        info.width,
        info.height
    );
    let px = info.color_type.samples();
    let pixels: Vec<&[u8]> = buf[..info.buffer_size()].chunks(px).collect();
    let non_white = pixels
        .iter()
        .filter(|c| c.iter().take(3).any(|&v| v < 240))
        .count();
    let colours: std::collections::BTreeSet<Vec<u8>> =
        pixels.iter().step_by(7).map(|c| c.to_vec()).collect();
    assert!(
        non_white * 100 > pixels.len(),
        "{}: almost blank",
        p.display()
    );
    assert!(
        colours.len() >= 5,
        "{}: only {} colours",
        p.display(),
        colours.len()
    );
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

/// Crash and rejoin: with `--on-player-loss continue`, a player killed
/// mid-run is worked around (degraded ticks), and a restarted process with
/// the same id rejoins from its last report; the error then returns to
/// the fault-free run's.
#[test]
fn a_restarted_player_rejoins_and_the_error_recovers() {
    let settings = ["--eps=0.05", "--tau=2", "--q=20", "--ticks=3000"];
    let out = tmp("rejoin-net.csv");
    let clean = tmp("rejoin-sim.csv");
    sim(&settings, &clean);
    let run_id = 0x00e1_0000_0000_0000u64 + std::process::id() as u64;
    let base = free_base_port(8);
    let json = tmp("rejoin-summary.json");
    let json_flag = format!("--summary-json={}", json.display());
    let with_continue: Vec<&str> = settings
        .iter()
        .copied()
        .chain(["--on-player-loss=continue", json_flag.as_str()])
        .collect();
    let mut launch = spawn_launch(&with_continue, run_id, base, &out);
    let needle = format!("--run-id={run_id}");
    wait_for_rows(&out);
    kill_player(run_id, 2);
    // The same player again: same id, same endpoints as launch gave it.
    let mut again = Command::new(BIN)
        .args([
            "player",
            "--id=2",
            &format!("--listen=tcp/127.0.0.1:{}", base + 3),
            &format!("--connect=tcp/127.0.0.1:{base}"),
            &format!("--connect=tcp/127.0.0.1:{}", base + 2),
        ])
        .args(settings)
        .args([&needle, "--on-player-loss=continue"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for(Duration::from_secs(240), "the run to finish", || {
        launch.try_wait().unwrap().is_some()
    });
    let summary = ok(&launch.wait_with_output().unwrap());
    wait_for(
        Duration::from_secs(30),
        "the restarted player to leave",
        || again.try_wait().unwrap().is_some(),
    );
    assert!(
        again.wait().unwrap().success(),
        "the restarted player failed"
    );
    let o = outcome(&json);
    let absence = o["absences"]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a["player"] == 2)
        .unwrap_or_else(|| panic!("player 2 was never lost:\n{summary}"));
    let rejoined = absence["rejoined_at"]
        .as_u64()
        .unwrap_or_else(|| panic!("player 2 did not rejoin:\n{summary}"));
    assert!(
        !o["degraded_ticks"].as_array().unwrap().is_empty(),
        "{summary}"
    );
    let net = read_trace(&out);
    let reference = read_trace(&clean);
    assert_eq!(net.k.len(), 3001);
    // Recovery: the first tick after the rejoin from which the error stays
    // within 1.5x (plus 0.05) of the fault-free run's until the end.
    let within = |k: usize| net.tracking[k] <= 1.5 * reference.tracking[k] + 0.05;
    let recovered = (rejoined as usize..=3000)
        .find(|&k| (k..=3000).all(within))
        .expect("the error never recovered");
    eprintln!("player 2 rejoined at tick {rejoined}; error back within bound at tick {recovered} ({} ticks later)", recovered - rejoined as usize);
    assert!(
        recovered - (rejoined as usize) < 1500,
        "recovery took {} ticks",
        recovered - rejoined as usize
    );
}

/// A token that `forger` declares for a player 9 is refused by the router:
/// a watcher (another member) sees the real players' tokens, not that one.
async fn forged_tokens_are_not_seen(
    forger: &zenoh::Session,
    watcher: &nashtrack_net::ZenohOptions,
    keys: &nashtrack_net::keys::Keys,
) {
    let forged = forger
        .liveliness()
        .declare_token(keys.alive_player(9, "forged"))
        .await
        .unwrap();
    let watcher = nashtrack_net::open(watcher)
        .await
        .expect("the watcher's credentials are accepted");
    let tokens = watcher
        .liveliness()
        .declare_subscriber(keys.all_alive_players())
        .history(true)
        .await
        .unwrap();
    let mut seen = std::collections::BTreeSet::new();
    let until = tokio::time::Instant::now() + Duration::from_secs(3);
    while let Ok(Ok(s)) = tokio::time::timeout_at(until, tokens.recv_async()).await {
        seen.insert(s.key_expr().to_string());
    }
    let of = |i: u32| format!("{}/alive/player/{i}/", keys.prefix());
    assert!(
        seen.iter().any(|k| k.starts_with(&of(0))),
        "the watcher saw no token: {seen:?}"
    );
    assert!(
        !seen.iter().any(|k| k.starts_with(&of(9))),
        "a member declared another player's token: {seen:?}"
    );
    drop(tokens);
    drop(forged);
    let _ = watcher.close().await;
}

/// `launch --secure`: a session without credentials (or with a wrong
/// password) is refused, and a member with player 1's credentials that
/// publishes on player 3's iterate key and on the tick key is stopped by
/// the access control: the trace equals the simulator's.
#[test]
fn secure_runs_refuse_strangers_and_enforce_the_acl() {
    use nashtrack_net::keys::Keys;
    use nashtrack_net::wire::{encode, Envelope, Payload, COORDINATOR, VERSION};

    // Real time: the run lasts at least 1500 x 8 ms = 12 s, so every
    // forgery lands while it runs (checked below), at little CPU.
    let args = ["--ticks=1500", "--h=0.008", "--eps=0.05", "--q=20"];
    let net = tmp("secure-net.csv");
    let local = tmp("secure-sim.csv");
    let secrets = tmp("secrets");
    let _cleanup = RemoveOnDrop(secrets.clone());
    sim(&args, &local);
    let run_id = 0x05ec_0000_0000_0000u64 + std::process::id() as u64;
    let base = free_base_port(8);
    let secrets_flag = format!("--secrets-dir={}", secrets.display());
    let secure_args: Vec<&str> = args
        .iter()
        .copied()
        .chain(["--secure", secrets_flag.as_str(), "--realtime"])
        .collect();
    let json = tmp("secure-summary.json");
    let json_flag = format!("--summary-json={}", json.display());
    let secure_args: Vec<&str> = secure_args
        .into_iter()
        .chain([json_flag.as_str()])
        .collect();
    let mut child = spawn_launch(&secure_args, run_id, base, &net);
    let router = format!("quic/127.0.0.1:{base}");
    wait_for_rows(&net);

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        // Every client shows player 1's certificate (the links are QUIC
        // with mutual TLS); what differs is the password.
        let client = |credentials: Option<PathBuf>| nashtrack_net::ZenohOptions {
            mode: Some("client".into()),
            connect: vec![router.clone()],
            connect_timeout_ms: Some(3000),
            credentials,
            tls: Some(nashtrack_net::TlsFiles {
                ca: secrets.join("ca.pem"),
                cert: secrets.join("player-1.pem"),
                key: secrets.join("player-1.key"),
            }),
            ..Default::default()
        };
        // A member (player 1's credentials) tries to speak for others.
        let session = nashtrack_net::open(&client(Some(secrets.join("player-1.cred"))))
            .await
            .expect("player 1's credentials are accepted");
        let keys = Keys::new(run_id);
        let forged_iterate = session.declare_publisher(keys.iterate(3)).await.unwrap();
        let forged_tick = session.declare_publisher(keys.tick()).await.unwrap();
        let forged_report = session.declare_publisher(keys.report(0)).await.unwrap();
        for k in 1..3000u64 {
            let env = |sender: u32, s: u32, payload: Payload| {
                encode(&Envelope {
                    version: VERSION,
                    run: run_id,
                    sender,
                    k,
                    s,
                    payload,
                })
            };
            forged_iterate
                .put(env(3, 0, Payload::Iterate { x: vec![1e3; 10] }))
                .await
                .unwrap();
            if k % 50 == 0 {
                forged_tick
                    .put(env(COORDINATOR, 0, Payload::Tick { t: k as f64 * 0.1 }))
                    .await
                    .unwrap();
                forged_report
                    .put(env(
                        0,
                        0,
                        Payload::Report {
                            x: vec![1e3; 10],
                            dropped: vec![],
                        },
                    ))
                    .await
                    .unwrap();
            }
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before the forgeries: make it longer"
        );
        // Nor can it declare a liveliness token that is not its own.
        forged_tokens_are_not_seen(
            &session,
            &client(Some(secrets.join("player-2.cred"))),
            &keys,
        )
        .await;
        let _ = session.close().await;
        // No credentials, then a wrong password: the router refuses both.
        assert!(
            nashtrack_net::open(&client(None)).await.is_err(),
            "a session without credentials connected"
        );
        let wrong = secrets.join("wrong.cred");
        std::fs::write(&wrong, "player-1:not-the-password\n").unwrap();
        assert!(
            nashtrack_net::open(&client(Some(wrong))).await.is_err(),
            "a wrong password connected"
        );
        // Control: the router is still there for a member.
        let member = nashtrack_net::open(&client(Some(secrets.join("player-2.cred"))))
            .await
            .expect("the router is gone");
        let _ = member.close().await;
    });
    wait_for(Duration::from_secs(240), "the secure run to finish", || {
        child.try_wait().unwrap().is_some()
    });
    let summary = ok(&child.wait_with_output().unwrap());
    assert_eq!(
        std::fs::read(&net).unwrap(),
        std::fs::read(&local).unwrap(),
        "forged messages got through:\n{summary}"
    );
    let o = outcome(&json);
    assert_eq!(
        drops(&o["dropped_coordinator"]),
        0,
        "forged reports reached the coordinator:\n{summary}"
    );
    for p in o["dropped_players"].as_array().unwrap() {
        assert_eq!(drops(p), 0, "forged iterates reached a player:\n{summary}");
    }
}

/// A relay between one process and the router that keeps every byte it
/// passes, both ways: what an eavesdropper on that link would see.
struct Tap {
    port: u16,
    seen: std::sync::Arc<std::sync::Mutex<Vec<u8>>>,
}

impl Tap {
    fn bytes(&self) -> Vec<u8> {
        self.seen.lock().unwrap().clone()
    }

    /// UDP (QUIC): one upstream socket per client address.
    fn udp(target: u16) -> Tap {
        use std::net::UdpSocket;
        use std::sync::{Arc, Mutex};
        let front = Arc::new(UdpSocket::bind("127.0.0.1:0").unwrap());
        let port = front.local_addr().unwrap().port();
        let seen = Arc::new(Mutex::new(Vec::new()));
        let (f, s) = (front.clone(), seen.clone());
        std::thread::spawn(move || {
            let mut ups = std::collections::HashMap::new();
            let mut buf = vec![0u8; 65536];
            while let Ok((n, from)) = f.recv_from(&mut buf) {
                s.lock().unwrap().extend_from_slice(&buf[..n]);
                let up = ups.entry(from).or_insert_with(|| {
                    let up = Arc::new(UdpSocket::bind("127.0.0.1:0").unwrap());
                    up.connect(("127.0.0.1", target)).unwrap();
                    let (up2, f2, s2) = (up.clone(), f.clone(), s.clone());
                    std::thread::spawn(move || {
                        let mut buf = vec![0u8; 65536];
                        while let Ok(n) = up2.recv(&mut buf) {
                            s2.lock().unwrap().extend_from_slice(&buf[..n]);
                            let _ = f2.send_to(&buf[..n], from);
                        }
                    });
                    up
                });
                let _ = up.send(&buf[..n]);
            }
        });
        Tap { port, seen }
    }

    /// TCP: one upstream connection per accepted one.
    fn tcp(target: u16) -> Tap {
        use std::io::{Read, Write};
        use std::net::TcpStream;
        use std::sync::{Arc, Mutex};
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let seen = Arc::new(Mutex::new(Vec::new()));
        let s = seen.clone();
        std::thread::spawn(move || {
            for client in listener.incoming().flatten() {
                let Ok(up) = TcpStream::connect(("127.0.0.1", target)) else {
                    continue;
                };
                let copy = |mut from: TcpStream, mut to: TcpStream, s: Arc<Mutex<Vec<u8>>>| {
                    std::thread::spawn(move || {
                        let mut buf = vec![0u8; 65536];
                        while let Ok(n) = from.read(&mut buf) {
                            if n == 0 || to.write_all(&buf[..n]).is_err() {
                                break;
                            }
                            s.lock().unwrap().extend_from_slice(&buf[..n]);
                        }
                        let _ = to.shutdown(std::net::Shutdown::Both);
                    });
                };
                copy(
                    client.try_clone().unwrap(),
                    up.try_clone().unwrap(),
                    s.clone(),
                );
                copy(up, client, s.clone());
            }
        });
        Tap { port, seen }
    }
}

/// Runs a secure run by hand (router, coordinator, five players, as on
/// separate machines: docs/deploy.md) with player 0 reaching the router
/// through `tap`; returns the trace.
fn run_through_tap(
    scheme: &str,
    secrets: &Path,
    router: u16,
    tap: u16,
    run_id: u64,
    args: &[&str],
) -> PathBuf {
    let out = tmp(&format!("tap-{scheme}.csv"));
    let tls = |c: &mut Command, user: &str| {
        if scheme == "quic" {
            c.arg("--tls-ca")
                .arg(secrets.join("ca.pem"))
                .arg("--tls-cert")
                .arg(secrets.join(format!("{user}.pem")))
                .arg("--tls-key")
                .arg(secrets.join(format!("{user}.key")));
        }
    };
    let mut r = Command::new(BIN);
    r.args([
        "router",
        &format!("--listen={scheme}/127.0.0.1:{router}"),
        "--acl",
    ])
    .arg("--dictionary")
    .arg(secrets.join("dictionary"))
    .args([format!("--run-id={run_id}"), "--players=5".into()])
    .stdout(Stdio::null())
    .stderr(Stdio::null());
    tls(&mut r, "router");
    let mut router_proc = r.spawn().unwrap();
    let client = |role: &str, user: &str, port: u16| {
        let mut c = Command::new(BIN);
        c.arg(role)
            .args(args)
            .args([
                "--mode=client",
                &format!("--connect={scheme}/127.0.0.1:{port}"),
            ])
            .arg(format!("--run-id={run_id}"))
            .arg("--credentials")
            .arg(secrets.join(format!("{user}.cred")))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        tls(&mut c, user);
        c
    };
    let mut coordinator = client("coordinator", "coordinator", router);
    coordinator.arg("--out").arg(&out);
    let coordinator = coordinator.spawn().unwrap();
    let mut players: Vec<Child> = (0..5u32)
        .map(|i| {
            let port = if i == 0 { tap } else { router };
            let mut c = client("player", &format!("player-{i}"), port);
            c.arg(format!("--id={i}"))
                .stdout(Stdio::null())
                .stderr(Stdio::null());
            c.spawn().unwrap()
        })
        .collect();
    let start = Instant::now();
    let mut coordinator = coordinator;
    while coordinator.try_wait().unwrap().is_none() {
        assert!(
            start.elapsed() < Duration::from_secs(180),
            "the {scheme} run did not end"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    ok(&coordinator.wait_with_output().unwrap());
    for p in &mut players {
        let _ = p.kill();
        let _ = p.wait();
    }
    let _ = router_proc.kill();
    let _ = router_proc.wait();
    out
}

fn contains(haystack: &[u8], needle: &[u8]) -> bool {
    haystack.windows(needle.len()).any(|w| w == needle)
}

/// `--secure` over QUIC encrypts: an eavesdropper between player 0 and
/// the router sees player 0's estimate in the clear on a TCP run and
/// nowhere on a QUIC run; the QUIC run still equals the simulator; and a
/// client with the run's password but a certificate from another CA, or
/// with no certificate, is refused.
#[test]
fn secure_runs_over_quic_are_encrypted_and_refuse_other_cas() {
    let args = ["--ticks=300", "--eps=0.05", "--q=20"];
    let secrets = tmp("tap-secrets");
    let other = tmp("tap-other-secrets");
    let _cleanup = (RemoveOnDrop(secrets.clone()), RemoveOnDrop(other.clone()));
    for d in [&secrets, &other] {
        ok(&run_with_timeout(
            Command::new(BIN)
                .args(["secrets", "--players=5"])
                .arg("--dir")
                .arg(d),
            Duration::from_secs(30),
        ));
    }
    let local = tmp("tap-sim.csv");
    sim(&args, &local);
    // Player 0's initial estimate: its tick-0 report and tick-1 iterate.
    let spec = nashtrack_core::Settings {
        ticks: 300,
        eps: 0.05,
        q: 20,
        ..nashtrack_core::Settings::paper()
    }
    .validate()
    .unwrap();
    let x0 = spec.game.initial_estimate(nashtrack_core::PlayerId(0), 0);
    let needle: Vec<u8> = x0.iter().flat_map(|v| v.to_le_bytes()).collect();

    let mut seen = Vec::new();
    for (scheme, tap) in [("tcp", Tap::tcp as fn(u16) -> Tap), ("quic", Tap::udp)] {
        let router = free_base_port(1);
        let tap = tap(router);
        let run_id = 0x7a90_0000_0000_0000u64 + std::process::id() as u64 + router as u64;
        let trace = run_through_tap(scheme, &secrets, router, tap.port, run_id, &args);
        assert_eq!(
            std::fs::read(&trace).unwrap(),
            std::fs::read(&local).unwrap(),
            "the {scheme} run differs from the simulator"
        );
        let bytes = tap.bytes();
        assert!(
            bytes.len() > 10_000,
            "{scheme}: the tap saw only {} bytes",
            bytes.len()
        );
        seen.push((scheme, contains(&bytes, &needle), bytes.len()));
    }
    assert_eq!(
        seen.iter()
            .map(|(s, found, _)| (*s, *found))
            .collect::<Vec<_>>(),
        [("tcp", true), ("quic", false)],
        "player 0's estimate in the clear (scheme, found, bytes): {seen:?}"
    );

    // Strangers with the right password: another CA's certificate, or none.
    let router = free_base_port(1);
    let mut r = Command::new(BIN);
    r.args(["router", &format!("--listen=quic/127.0.0.1:{router}")])
        .arg("--dictionary")
        .arg(secrets.join("dictionary"))
        .arg("--tls-ca")
        .arg(secrets.join("ca.pem"))
        .arg("--tls-cert")
        .arg(secrets.join("router.pem"))
        .arg("--tls-key")
        .arg(secrets.join("router.key"))
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let mut router_proc = r.spawn().unwrap();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let open = |certs: Option<&Path>| {
        let opts = nashtrack_net::ZenohOptions {
            mode: Some("client".into()),
            connect: vec![format!("quic/127.0.0.1:{router}")],
            connect_timeout_ms: Some(3000),
            credentials: Some(secrets.join("player-1.cred")),
            tls: Some(nashtrack_net::TlsFiles {
                ca: secrets.join("ca.pem"),
                cert: certs.map_or(secrets.join("missing.pem"), |d| d.join("player-1.pem")),
                key: certs.map_or(secrets.join("missing.key"), |d| d.join("player-1.key")),
            }),
            ..Default::default()
        };
        rt.block_on(async {
            match nashtrack_net::open(&opts).await {
                Ok(s) => {
                    let _ = s.close().await;
                    true
                }
                Err(_) => false,
            }
        })
    };
    // The router is up: its own run's certificate gets in.
    let deadline = Instant::now() + Duration::from_secs(20);
    while !open(Some(&secrets)) {
        assert!(
            Instant::now() < deadline,
            "a member's certificate was refused"
        );
    }
    assert!(!open(Some(&other)), "a certificate of another CA connected");
    // A client with the right password that shows no certificate (its TLS
    // settings name none).
    let cred = std::fs::read_to_string(secrets.join("player-1.cred")).unwrap();
    let (user, password) = cred.trim().split_once(':').unwrap();
    let mut no_cert = zenoh::Config::default();
    for (k, v) in [
        ("transport/auth/usrpwd/user", format!("{user:?}")),
        ("transport/auth/usrpwd/password", format!("{password:?}")),
        ("mode", "\"client\"".to_string()),
        ("scouting/multicast/enabled", "false".into()),
        (
            "connect/endpoints",
            format!("[\"quic/127.0.0.1:{router}\"]"),
        ),
        ("connect/timeout_ms", "3000".into()),
        ("connect/exit_on_failure", "true".into()),
        (
            "transport/link/tls/root_ca_certificate",
            format!("{:?}", secrets.join("ca.pem").display().to_string()),
        ),
    ] {
        no_cert.insert_json5(k, &v).unwrap();
    }
    assert!(
        rt.block_on(async { zenoh::open(no_cert).await.is_err() }),
        "a client without a certificate connected"
    );
    let _ = router_proc.kill();
    let _ = router_proc.wait();
}

/// Checks on the source itself, in the manner of rust-analyzer's tidy
/// tests: rules of ARCHITECTURE.md that a compiler does not enforce.
mod tidy {
    use std::path::{Path, PathBuf};

    fn workspace() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
    }

    fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() && p.file_name().is_some_and(|n| n != "target") {
                rust_files(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }

    /// The source with comments, strings and char literals blanked out
    /// (newlines kept), so that braces and words in them do not count.
    fn at(c: &[char], i: usize) -> char {
        c.get(i).copied().unwrap_or('\0')
    }

    fn code_only(src: &str) -> String {
        let c: Vec<char> = src.chars().collect();
        let mut out = String::with_capacity(src.len());
        let mut i = 0;
        let blank = |out: &mut String, ch: char| out.push(if ch == '\n' { '\n' } else { ' ' });
        while i < c.len() {
            if c[i] == '/' && at(&c, i + 1) == '/' {
                while i < c.len() && c[i] != '\n' {
                    blank(&mut out, c[i]);
                    i += 1;
                }
            } else if c[i] == '/' && at(&c, i + 1) == '*' {
                let mut depth = 0;
                loop {
                    if i >= c.len() {
                        break;
                    }
                    if c[i] == '/' && at(&c, i + 1) == '*' {
                        depth += 1;
                    } else if c[i] == '*' && at(&c, i + 1) == '/' {
                        depth -= 1;
                        blank(&mut out, c[i]);
                        blank(&mut out, c[i + 1]);
                        i += 2;
                        if depth == 0 {
                            break;
                        }
                        continue;
                    }
                    blank(&mut out, c[i]);
                    i += 1;
                }
            } else if c[i] == 'r'
                && (at(&c, i + 1) == '"'
                    || (at(&c, i + 1) == '#' && (at(&c, i + 2) == '"' || at(&c, i + 2) == '#')))
                && (i == 0 || !c[i - 1].is_alphanumeric())
            {
                let mut hashes = 0;
                let mut j = i + 1;
                while c[j] == '#' {
                    hashes += 1;
                    j += 1;
                }
                let close: String = std::iter::once('"')
                    .chain(std::iter::repeat_n('#', hashes))
                    .collect();
                let body: String = c[j + 1..].iter().collect();
                let end = j
                    + 1
                    + body
                        .find(&close)
                        .map(|e| body[..e].chars().count())
                        .unwrap_or(0)
                    + close.len();
                while i < end.min(c.len()) {
                    blank(&mut out, c[i]);
                    i += 1;
                }
            } else if c[i] == '"' {
                blank(&mut out, c[i]);
                i += 1;
                while i < c.len() && c[i] != '"' {
                    if c[i] == '\\' {
                        blank(&mut out, c[i]);
                        i += 1;
                    }
                    blank(&mut out, c[i]);
                    i += 1;
                }
                if i < c.len() {
                    blank(&mut out, c[i]);
                    i += 1;
                }
            } else if c[i] == '\''
                && (at(&c, i + 2) == '\''
                    || (at(&c, i + 1) == '\\' && (at(&c, i + 3) == '\'' || at(&c, i + 1) == '\\')))
            {
                // A char literal ('x', '\n', '\'', '\u{..}' is rare here).
                let len = if at(&c, i + 1) == '\\' { 4 } else { 3 };
                for _ in 0..len.min(c.len() - i) {
                    blank(&mut out, c[i]);
                    i += 1;
                }
            } else {
                out.push(c[i]);
                i += 1;
            }
        }
        out
    }

    /// `(name, first line, lines)` of every function with a body.
    fn functions(code: &str) -> Vec<(String, usize, usize)> {
        let bytes: Vec<char> = code.chars().collect();
        let mut found = Vec::new();
        let mut open: Vec<(String, usize, i32)> = Vec::new();
        let (mut depth, mut line) = (0i32, 1usize);
        let mut pending: Option<(String, usize)> = None;
        let mut i = 0;
        while i < bytes.len() {
            let ch = bytes[i];
            let word_start = i == 0 || !(bytes[i - 1].is_alphanumeric() || bytes[i - 1] == '_');
            if word_start && bytes[i..].starts_with(&['f', 'n', ' ']) {
                let name: String = bytes[i + 3..]
                    .iter()
                    .skip_while(|c| c.is_whitespace())
                    .take_while(|c| c.is_alphanumeric() || **c == '_')
                    .collect();
                if !name.is_empty() {
                    pending = Some((name, line));
                }
            }
            match ch {
                '\n' => line += 1,
                ';' if pending.is_some() => pending = None,
                '{' => {
                    if let Some((name, start)) = pending.take() {
                        open.push((name, start, depth));
                    }
                    depth += 1;
                }
                '}' => {
                    depth -= 1;
                    if open.last().is_some_and(|o| o.2 == depth) {
                        let (name, start, _) = open.pop().unwrap();
                        found.push((name, start, line - start + 1));
                    }
                }
                _ => {}
            }
            i += 1;
        }
        found
    }

    #[test]
    fn the_scanner_measures_functions_and_ignores_braces_in_strings_and_comments() {
        let src = "fn a() {\n    let s = \"{{{\"; // }\n    let r = r#\"}\"#;\n    let c = '{';\n}\ntrait T { fn b(&self); }\nfn c() { /* { */ }\n";
        let f = functions(&code_only(src));
        assert_eq!(f, vec![("a".to_string(), 1, 5), ("c".to_string(), 7, 1)]);
    }

    /// ARCHITECTURE.md: no function in the workspace is over 150 lines.
    #[test]
    fn no_function_is_over_150_lines() {
        let mut files = Vec::new();
        for d in ["crates", "tests"] {
            rust_files(&workspace().join(d), &mut files);
        }
        assert!(files.len() > 30, "found only {} files", files.len());
        let mut long = Vec::new();
        for f in &files {
            let code = code_only(&std::fs::read_to_string(f).unwrap());
            for (name, start, lines) in functions(&code) {
                if lines > 150 {
                    long.push(format!("{}:{start} {name}: {lines} lines", f.display()));
                }
            }
        }
        assert!(
            long.is_empty(),
            "functions over 150 lines:\n{}",
            long.join("\n")
        );
    }

    /// ARCHITECTURE.md: `nashtrack-net` contains no algorithm. Its drivers
    /// hand the core what they see (samples, liveliness, the clock) and
    /// publish what it says; the fault policy (step and report deadlines,
    /// the loss policy, who is lost, forced ticks, catch-ups) is the
    /// core's, reached only through these calls.
    #[test]
    fn the_net_crate_makes_no_fault_policy_decision_of_its_own() {
        let dir = workspace().join("crates/nashtrack-net/src");
        let code: String = ["player.rs", "coordinator.rs"]
            .iter()
            .map(|f| code_only(&std::fs::read_to_string(dir.join(f)).unwrap()))
            .collect();
        // What a driver that decided for itself would need.
        for decision in [
            "LossPolicy::",
            "waiting_on(",
            "poll_timeout(",
            "set_absent",
            "force_row",
            "handle_deadline",
            "pass_deadline",
            "report_deadline",
            "step_deadline.is_some",
            ".elapsed() > deadline",
            "gone",
            "catch_up",
            "next_tick() == Some",
        ] {
            assert!(
                !code.contains(decision),
                "nashtrack-net decides for itself: `{decision}`"
            );
        }
        // And the core's entry points it must use instead.
        for call in [
            "handle_timeout(",
            "handle_peer_lost(",
            "handle_coordinator_lost(",
            "handle_player_lost(",
            "handle_player_back(",
            "poll_event(",
            "handle_stop(",
        ] {
            assert!(
                code.contains(call),
                "nashtrack-net no longer calls `{call}`"
            );
        }
    }
}

/// Peer mode at N = 100 (issue #16): one process per player, the default
/// `launch`, starts and equals the simulator to the bit. It used to
/// collapse near N = 100 when gossip made every peer connect to every
/// other (N^2 / 2 links); now each connects only to the coordinator and
/// its graph neighbours. The start-up time is printed, not asserted
/// (docs/benchmarks.md has the figures).
#[test]
fn a_hundred_players_start_in_peer_mode_and_equal_sim() {
    let args = ["--players=100", "--ticks=20", "--eps=0.05", "--q=5"];
    let net = tmp("p100-net.csv");
    let local = tmp("p100-sim.csv");
    let json = tmp("p100-summary.json");
    sim(&args, &local);
    let base = free_base_port(110);
    let summary = ok(&run_with_timeout(
        Command::new(BIN)
            .arg("launch")
            .args(args)
            .arg("--out")
            .arg(&net)
            .arg(format!("--base-port={base}"))
            .arg(format!("--summary-json={}", json.display())),
        Duration::from_secs(240),
    ));
    assert_eq!(
        std::fs::read(&net).unwrap(),
        std::fs::read(&local).unwrap(),
        "N = 100 over Zenoh differs from the simulator:\n{summary}"
    );
    let o = outcome(&json);
    assert_eq!(o["rows"].as_u64(), Some(21));
    assert_eq!(drops(&o["dropped_coordinator"]), 0, "{summary}");
    eprintln!(
        "N = 100 peer mode: start-up {:.2} s",
        o["startup_seconds"].as_f64().unwrap()
    );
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

#[test]
fn the_robots_game_file_equals_the_compiled_scenario_and_runs_over_zenoh() {
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/games/robots.toml"
    );
    let game = format!("--game={file}");
    let args = ["--eps=0.05", "--tau=10", "--q=20", "--ticks=600"];
    let compiled = tmp("robots-compiled.csv");
    let from_file = tmp("robots-file.csv");
    sim(&args, &compiled);
    let mut with_file = args.to_vec();
    with_file.push(&game);
    sim(&with_file, &from_file);
    let (a, b) = (read_trace(&compiled), read_trace(&from_file));
    assert_eq!(a.k, b.k);
    let worst = a
        .tracking
        .iter()
        .zip(&b.tracking)
        .chain(a.consensus.iter().zip(&b.consensus))
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-12, "the file's trace differs by {worst}");
    // Over Zenoh, the file game equals its own simulation bit for bit.
    networked_equals_sim_and_tracks("robots-file", &with_file, 600);
    // So does the game whose target comes from a recording
    // (docs/inputs.md), with the values used in its trace.
    let examples = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples");
    let targets = format!("--game={examples}/games/robots-targets.toml");
    let recording = format!("--inputs={examples}/inputs/robots-targets.csv");
    let mut with_inputs = vec!["--eps=0.05", "--tau=2", "--q=20", "--ticks=300"];
    with_inputs.extend([targets.as_str(), recording.as_str()]);
    networked_equals_sim("robots-inputs", &with_inputs, 300);
    let trace = std::fs::read_to_string(tmp("robots-inputs-net.csv")).unwrap();
    let mut lines = trace.lines();
    assert_eq!(
        lines.next(),
        Some("k,t,tracking_error,consensus_error,input_bx,input_by")
    );
    // Tick 5 is at t = 0.5, the recording's second row.
    assert!(
        lines.nth(5).unwrap().ends_with(",12.103715,10.095514"),
        "{trace:.400}"
    );
}

#[test]
fn a_bad_game_file_is_refused_with_its_place() {
    let bad = tmp("bad-game.toml");
    std::fs::write(
        &bad,
        "players = 2\n[[cost]]\nplayer = 0\nJ = \"0.5*x0^2 + x3\"\n[[cost]]\nplayer = 1\nJ = \"0.5*x1^2\"\n",
    )
    .unwrap();
    let out = run_with_timeout(
        Command::new(BIN)
            .args(["sim", "--out=/dev/null", "--game"])
            .arg(&bad),
        Duration::from_secs(30),
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(
            "bad-game.toml: player 0: J: column 12: `x3` is not a strategy: players are 0..2"
        ),
        "{err}"
    );
}

/// Starts a coordinator and three players on a ring, player 1 with
/// `odd` (another `--eps`, another run policy, ...), in router mode
/// (through `router`) or as peers; every process must refuse to run, at
/// once, naming the other side and the fields that differ (`differ`).
fn mismatched_processes_refuse(router: bool, odd: &str, differ: &str) {
    let base = free_base_port(5);
    let ep = |i: u16| format!("tcp/127.0.0.1:{}", base + i);
    let mut rtr = router.then(|| {
        Command::new(BIN)
            .args(["router", "--listen", &ep(0)])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    });
    // A player that comes up after the others refused sees nobody and
    // times out: keep that short.
    let run = [
        "--players=3",
        "--ticks=50",
        "--run-id=777",
        "--startup-timeout=10",
    ];
    let net = |c: &mut Command, me: u16, peers: &[u16]| {
        if router {
            c.arg("--mode=client").arg(format!("--connect={}", ep(0)));
        } else {
            c.arg(format!("--listen={}", ep(me)));
            for &p in peers {
                c.arg(format!("--connect={}", ep(p)));
            }
        }
    };
    let mut players: Vec<Child> = (0..3u16)
        .map(|i| {
            let mut c = Command::new(BIN);
            c.arg("player").arg(format!("--id={i}")).args(run);
            if i == 1 {
                c.arg(odd);
            }
            // Peers: the coordinator listens on base + 1, player i on base + 2 + i.
            let lower: Vec<u16> = (0..i).map(|j| 2 + j).collect();
            net(&mut c, 2 + i, &[[1].as_slice(), &lower].concat());
            c.stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let mut coord = Command::new(BIN);
    coord.arg("coordinator").args(run).arg("--out=/dev/null");
    net(&mut coord, 1, &[]);
    let started = Instant::now();
    let out = run_with_timeout(&mut coord, Duration::from_secs(60));
    // Well before the start-up timeout: the mismatch is seen at once.
    let refused_after = started.elapsed();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    let mut errors = vec![err];
    for p in &mut players {
        wait_for(Duration::from_secs(30), "players to refuse", || {
            p.try_wait().unwrap().is_some()
        });
        let status = p.wait().unwrap();
        let mut e = String::new();
        std::io::Read::read_to_string(p.stderr.as_mut().unwrap(), &mut e).unwrap();
        assert!(!status.success(), "a player ran: {e}");
        errors.push(e);
    }
    if let Some(r) = rtr.as_mut() {
        let _ = r.kill();
        let _ = r.wait();
    }
    assert!(refused_after < Duration::from_secs(8), "{errors:?}");
    let named = format!("their {differ} differ");
    assert!(
        errors[0].contains(&format!(
            "the coordinator refuses to run with player 1: {named}"
        )),
        "{odd}: {}",
        errors[0]
    );
    assert!(
        errors[2].contains("player 1 refuses to run with") && errors[2].contains(&named),
        "{odd}: {}",
        errors[2]
    );
}

#[test]
fn processes_with_other_settings_refuse_to_run_in_router_and_peer_mode() {
    mismatched_processes_refuse(true, "--eps=0.02", "eps");
    mismatched_processes_refuse(false, "--eps=0.02", "eps");
}

/// The run policy is part of the settings (issue #23): a player started
/// with `--on-player-loss continue` among lockstep ones, or with another
/// wait, is refused by name like another eps.
#[test]
fn processes_with_another_run_policy_refuse_to_run_in_router_and_peer_mode() {
    let continues = "on_player_loss, step_deadline";
    mismatched_processes_refuse(true, "--on-player-loss=continue", continues);
    mismatched_processes_refuse(false, "--on-player-loss=continue", continues);
    mismatched_processes_refuse(false, "--idle-timeout=5", "idle_timeout");
}

/// A headless Chromium driven over the DevTools protocol (CDP): just the
/// four commands the watch tests need, over one WebSocket.
mod browser {
    use std::io::{BufRead, BufReader};
    use std::net::TcpStream;
    use std::path::{Path, PathBuf};
    use std::process::{Child, Command, Stdio};
    use std::time::{Duration, Instant};

    use serde_json::{json, Value};
    use tungstenite::{stream::MaybeTlsStream, Message, WebSocket};

    /// Chromium, or `None` where it is missing and not required (CI sets
    /// `NASHTRACK_REQUIRE_BROWSER=1` after installing it, so there the
    /// test cannot quietly pass).
    pub fn find() -> Option<PathBuf> {
        let names = ["chromium", "chromium-browser", "google-chrome"];
        let found = std::env::var_os("CHROMIUM").map(PathBuf::from).or_else(|| {
            std::env::var_os("PATH").and_then(|path| {
                std::env::split_paths(&path)
                    .flat_map(|d| names.iter().map(move |n| d.join(n)))
                    .find(|p| p.is_file())
            })
        });
        if found.is_none() {
            assert!(
                std::env::var_os("NASHTRACK_REQUIRE_BROWSER").is_none(),
                "NASHTRACK_REQUIRE_BROWSER is set but no Chromium was found (apt-get install chromium)"
            );
            eprintln!("SKIPPED: no Chromium here (apt-get install chromium); the browser test did not run");
        }
        found
    }

    pub struct Browser {
        child: Child,
        ws: WebSocket<MaybeTlsStream<TcpStream>>,
        session: String,
        next: u64,
        _profile: super::RemoveOnDrop,
    }

    impl Drop for Browser {
        fn drop(&mut self) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }

    impl Browser {
        /// Starts Chromium headless with a fresh profile, opens `url` in a
        /// 1400 x 1000 page.
        pub fn open(exe: &Path, url: &str) -> Browser {
            let profile = super::tmp(&format!("chromium-{}", std::process::id()));
            let mut child = Command::new(exe)
                .args([
                    "--headless=new",
                    "--no-sandbox",
                    "--disable-gpu",
                    "--hide-scrollbars",
                    "--no-first-run",
                    "--remote-debugging-port=0",
                    "--window-size=1400,1000",
                ])
                .arg(format!("--user-data-dir={}", profile.display()))
                .arg("about:blank")
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .expect("cannot start Chromium");
            let stderr = child.stderr.take().unwrap();
            let (tx, rx) = std::sync::mpsc::channel();
            std::thread::spawn(move || {
                for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                    if let Some(at) = line.find("ws://") {
                        let _ = tx.send(line[at..].trim().to_string());
                    }
                }
            });
            let endpoint = rx
                .recv_timeout(Duration::from_secs(60))
                .expect("Chromium did not say where DevTools listen");
            let (ws, _) = tungstenite::connect(endpoint.as_str()).expect("cannot reach DevTools");
            let mut b = Browser {
                child,
                ws,
                session: String::new(),
                next: 0,
                _profile: super::RemoveOnDrop(profile),
            };
            let target = b.call("Target.createTarget", json!({ "url": "about:blank" }));
            let id = target["targetId"].as_str().unwrap().to_string();
            let attached = b.call(
                "Target.attachToTarget",
                json!({ "targetId": id, "flatten": true }),
            );
            b.session = attached["sessionId"].as_str().unwrap().to_string();
            b.call(
                "Emulation.setDeviceMetricsOverride",
                json!({ "width": 1400, "height": 1000, "deviceScaleFactor": 1, "mobile": false }),
            );
            b.call("Page.navigate", json!({ "url": url }));
            b
        }

        /// Sends one command (to the page once attached) and returns its
        /// result, skipping the events that come in between.
        fn call(&mut self, method: &str, params: Value) -> Value {
            self.next += 1;
            let id = self.next;
            let mut msg = json!({ "id": id, "method": method, "params": params });
            if !self.session.is_empty() {
                msg["sessionId"] = json!(self.session);
            }
            self.ws
                .send(Message::Text(msg.to_string().into()))
                .expect("DevTools went away");
            let deadline = Instant::now() + Duration::from_secs(60);
            while Instant::now() < deadline {
                let Message::Text(text) = self.ws.read().expect("DevTools went away") else {
                    continue;
                };
                let v: Value = serde_json::from_str(&text).unwrap();
                if v["id"] == json!(id) {
                    assert!(v.get("error").is_none(), "{method}: {v}");
                    return v["result"].clone();
                }
            }
            panic!("{method}: no answer in 60 s");
        }

        /// The value of a JavaScript expression in the page.
        pub fn eval(&mut self, expression: &str) -> Value {
            let r = self.call(
                "Runtime.evaluate",
                json!({ "expression": expression, "returnByValue": true }),
            );
            assert!(r.get("exceptionDetails").is_none(), "{expression}: {r}");
            r["result"]["value"].clone()
        }

        /// Waits until `expression` is true in the page (an expression
        /// that throws, e.g. while the page is still loading, is not yet
        /// true).
        pub fn wait(&mut self, limit: Duration, expression: &str) {
            let start = Instant::now();
            let guarded = format!("(() => {{ try {{ return ({expression}) === true; }} catch (e) {{ return false; }} }})()");
            while start.elapsed() < limit {
                if self.eval(&guarded) == json!(true) {
                    return;
                }
                std::thread::sleep(Duration::from_millis(100));
            }
            panic!("not true after {limit:?} in the page: {expression}");
        }

        /// A PNG of the page as it is shown.
        pub fn screenshot(&mut self) -> Vec<u8> {
            use base64::Engine;
            let r = self.call("Page.captureScreenshot", json!({ "format": "png" }));
            base64::engine::general_purpose::STANDARD
                .decode(r["data"].as_str().unwrap())
                .unwrap()
        }
    }
}

/// GET `path` from the watcher at `addr`: status line and body.
fn http_get(addr: &str, path: &str) -> Option<(String, String)> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(10))).ok()?;
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .ok()?;
    let mut text = String::new();
    s.read_to_string(&mut text).ok()?;
    let (head, body) = text.split_once("\r\n\r\n")?;
    Some((head.lines().next()?.to_string(), body.to_string()))
}

/// The watcher's `/state`, once it answers.
fn watch_state(addr: &str) -> Option<serde_json::Value> {
    let (status, body) = http_get(addr, "/state")?;
    assert!(status.contains("200"), "{status}: {body}");
    Some(serde_json::from_str(&body).unwrap_or_else(|e| panic!("{e}: {body}")))
}

#[test]
fn the_watch_page_shows_a_live_launch_in_a_real_browser() {
    let Some(chromium) = browser::find() else {
        return;
    };
    let base = free_base_port(7);
    let addr = format!("127.0.0.1:{}", base + 6);
    let out = tmp("watch-live.csv");
    let run_id = 0x3a7c_0000_0000_0000u64 + std::process::id() as u64;
    let child = Command::new(BIN)
        // Real time: at least 2000 x 10 ms = 20 s for the browser to watch.
        .args(["launch", "--eps=0.05", "--tau=2", "--q=20", "--ticks=2000"])
        .args(["--h=0.01", "--realtime"])
        .arg(format!("--base-port={base}"))
        .arg(format!("--run-id={run_id}"))
        .arg(format!("--watch={addr}"))
        .arg("--watch-linger=8")
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The JSON state: ticks advancing, every player alive.
    let mut first = None;
    wait_for(
        Duration::from_secs(120),
        "the watcher's state to show ticks",
        || {
            let s = watch_state(&addr);
            let k = s.as_ref().and_then(|s| s["k"].as_u64());
            if let (Some(s), Some(k)) = (&s, k) {
                match first {
                    None => first = Some(k),
                    Some(k0) if k > k0 => {
                        assert_eq!(s["phase"], "running", "{s}");
                        assert!(s["tracking_error"].as_f64().unwrap() > 0.0, "{s}");
                        assert!(s["consensus_error"].as_f64().is_some(), "{s}");
                        assert!(s["t"].as_f64().is_some(), "{s}");
                        let players = s["players"].as_array().unwrap();
                        assert_eq!(players.len(), 5, "{s}");
                        assert!(players.iter().all(|p| p["alive"] == true), "{s}");
                        return true;
                    }
                    _ => {}
                }
            }
            std::thread::sleep(Duration::from_millis(200));
            false
        },
    );
    // The page, in a real browser: the curve grows, the tick counter
    // advances, the plane shows the five players and their targets.
    let mut b = browser::Browser::open(&chromium, &format!("http://{addr}/"));
    b.wait(
        Duration::from_secs(60),
        "document.readyState === 'complete' && document.getElementById('tracking') !== null",
    );
    b.wait(
        Duration::from_secs(60),
        "document.getElementById('tracking').points.numberOfItems > 5",
    );
    let k1 = b.eval("Number(document.body.dataset.k)").as_u64().unwrap();
    let n1 = b
        .eval("document.getElementById('tracking').points.numberOfItems")
        .as_u64()
        .unwrap();
    b.wait(
        Duration::from_secs(60),
        &format!("Number(document.body.dataset.k) > {k1} + 20 && document.getElementById('tracking').points.numberOfItems > {n1}"),
    );
    assert_eq!(
        b.eval("document.querySelectorAll('#plane circle.player').length"),
        5
    );
    assert_eq!(
        b.eval("document.querySelectorAll('#plane path.target').length"),
        5
    );
    assert_eq!(
        b.eval("document.querySelectorAll('#players tbody tr').length"),
        5
    );
    b.wait(
        Duration::from_secs(30),
        "document.querySelectorAll('#plane polyline.trail').length === 5",
    );
    assert_eq!(
        b.eval("document.getElementById('phase').textContent"),
        "running"
    );
    let settings = b.eval("document.getElementById('settings').textContent");
    assert!(
        settings.as_str().unwrap().contains("eps = 0.05"),
        "{settings}"
    );
    // Let the trails grow, then take the picture.
    std::thread::sleep(Duration::from_secs(2));
    let png = b.screenshot();
    let shot = std::env::var_os("NASHTRACK_SCREENSHOT")
        .map(PathBuf::from)
        .unwrap_or_else(|| tmp("watch.png"));
    std::fs::write(&shot, &png).unwrap();
    assert_png_is_a_picture(&shot);
    assert_png_shows_player_colours(&shot, 5);
    // The run ends; the page says so.
    b.wait(
        Duration::from_secs(180),
        "document.getElementById('phase').textContent === 'ended: run complete'",
    );
    let k_end = b.eval("Number(document.body.dataset.k)").as_u64().unwrap();
    assert_eq!(k_end, 2000);
    let summary = ok(&child.wait_with_output().unwrap());
    assert!(summary.contains("watching run"), "{summary}");
    assert_eq!(read_trace(&out).k.len(), 2001);
}

/// The screenshot shows each player's colour (the page's `hsl(i 360 / n,
/// 70 %, 42 %)`): the plane really has `n` coloured players on it.
fn assert_png_shows_player_colours(p: &Path, n: usize) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(p).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let px = info.color_type.samples();
    let pixels: Vec<&[u8]> = buf[..info.buffer_size()].chunks(px).collect();
    for i in 0..n {
        let [r, g, b] = hsl(i as f64 * 360.0 / n as f64, 0.70, 0.42);
        let near = |c: &&&[u8]| {
            (c[0] as i32 - r).abs() <= 6
                && (c[1] as i32 - g).abs() <= 6
                && (c[2] as i32 - b).abs() <= 6
        };
        let count = pixels.iter().filter(near).count();
        assert!(
            count >= 40,
            "player {i}'s colour ({r}, {g}, {b}) covers {count} pixels"
        );
    }
}

fn hsl(h: f64, s: f64, l: f64) -> [i32; 3] {
    let c = (1.0 - (2.0 * l - 1.0).abs()) * s;
    let x = c * (1.0 - ((h / 60.0) % 2.0 - 1.0).abs());
    let m = l - c / 2.0;
    let (r, g, b) = match (h / 60.0) as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    [r, g, b].map(|v| ((v + m) * 255.0).round() as i32)
}

/// A child process killed when the test ends, passing or not.
struct KillOnDrop(Option<Child>);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Some(c) = &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// `launch --secure --watch`: the watcher reads the run through the router
/// with credentials of its own, and those credentials let nothing in: a
/// session with them that publishes ticks, reports and forged rows changes
/// neither the run (its trace equals sim's bit for bit) nor what the
/// watcher shows. A page that opens the stream and never reads, and one
/// that leaves at once, do not touch the run either.
#[test]
fn a_secure_runs_watcher_may_subscribe_and_nothing_else_and_a_stalled_page_costs_the_run_nothing() {
    use nashtrack_core::observe::Snapshot;
    use nashtrack_net::keys::Keys;
    use nashtrack_net::wire::{encode, Envelope, Payload, COORDINATOR, VERSION};

    // Real time: at least 1500 x 8 ms = 12 s, so the forgeries land while
    // it runs (checked below), at little CPU.
    let args = ["--ticks=1500", "--h=0.008", "--eps=0.05", "--q=20"];
    let net = tmp("watch-secure-net.csv");
    let local = tmp("watch-secure-sim.csv");
    let secrets = tmp("watch-secrets");
    let _cleanup = RemoveOnDrop(secrets.clone());
    sim(&args, &local);
    let run_id = 0x3a7d_0000_0000_0000u64 + std::process::id() as u64;
    let base = free_base_port(8);
    let addr = format!("127.0.0.1:{}", base + 7);
    let secrets_flag = format!("--secrets-dir={}", secrets.display());
    let watch_flag = format!("--watch={addr}");
    let all: Vec<&str> = args
        .iter()
        .copied()
        .chain([
            "--secure",
            &secrets_flag,
            &watch_flag,
            "--watch-linger=1",
            "--realtime",
        ])
        .collect();
    let mut child = KillOnDrop(Some(spawn_launch(&all, run_id, base, &net)));
    wait_for(
        Duration::from_secs(120),
        "the watcher to show ticks",
        || watch_state(&addr).is_some_and(|s| s["k"].as_u64().is_some_and(|k| k > 10)),
    );
    // A page that asks for the stream and never reads it, and one that
    // leaves at once.
    let stalled = {
        use std::io::Write;
        let mut s = std::net::TcpStream::connect(&addr).unwrap();
        write!(s, "GET /events HTTP/1.1\r\nHost: {addr}\r\n\r\n").unwrap();
        s
    };
    drop(std::net::TcpStream::connect(&addr).unwrap());

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let watcher = nashtrack_net::ZenohOptions {
            mode: Some("client".into()),
            connect: vec![format!("quic/127.0.0.1:{base}")],
            connect_timeout_ms: Some(5000),
            credentials: Some(secrets.join("watcher.cred")),
            tls: Some(nashtrack_net::TlsFiles {
                ca: secrets.join("ca.pem"),
                cert: secrets.join("watcher.pem"),
                key: secrets.join("watcher.key"),
            }),
            ..Default::default()
        };
        let session = nashtrack_net::open(&watcher)
            .await
            .expect("the watcher's credentials are accepted");
        let keys = Keys::new(run_id);
        // It may subscribe: the rows come.
        let rows = session.declare_subscriber(keys.rows()).await.unwrap();
        tokio::time::timeout(Duration::from_secs(20), rows.recv_async())
            .await
            .expect("the watcher's credentials receive no rows")
            .unwrap();
        // (Undeclared at once: a full subscriber queue would stall this session.)
        drop(rows);
        // Nothing it sends gets in.
        let tick = session.declare_publisher(keys.tick()).await.unwrap();
        let report = session.declare_publisher(keys.report(0)).await.unwrap();
        let forged_rows = session.declare_publisher(keys.rows()).await.unwrap();
        for k in 1..400u64 {
            let env = |sender: u32, payload: Payload| {
                encode(&Envelope {
                    version: VERSION,
                    run: run_id,
                    sender,
                    k,
                    s: 0,
                    payload,
                })
            };
            tick.put(env(COORDINATOR, Payload::Tick { t: k as f64 * 0.1 }))
                .await
                .unwrap();
            let x = vec![1e3; 10];
            report
                .put(env(0, Payload::Report { x, dropped: vec![] }))
                .await
                .unwrap();
            let row = Snapshot {
                k: 1 << 40,
                t: 0.0,
                tracking_error: 0.0,
                consensus_error: 0.0,
                degraded: false,
                lost: vec![],
                own: vec![],
                target: vec![],
                sets: vec![],
                inputs: vec![],
            };
            forged_rows
                .put(env(COORDINATOR, Payload::Rows { rows: vec![row] }))
                .await
                .unwrap();
            forged_rows.put(vec![0xffu8; 64]).await.unwrap();
        }
        let _ = session.close().await;
    });
    let c = child.0.take().unwrap();
    // Had the forged rows reached the watcher, its view would have refused
    // them (a tick beyond the run, undecodable bytes) and counted them.
    std::thread::sleep(Duration::from_secs(1));
    let s = watch_state(&addr).unwrap();
    assert_eq!(
        s["phase"], "running",
        "the run ended before the forgeries: make it longer"
    );
    assert_eq!(s["rejected"], 0, "forged rows reached the watcher: {s}");
    let out = {
        let mut c = c;
        let limit = Instant::now() + Duration::from_secs(240);
        while c.try_wait().unwrap().is_none() {
            assert!(Instant::now() < limit, "the secure run did not finish");
            std::thread::sleep(Duration::from_millis(50));
        }
        c.wait_with_output().unwrap()
    };
    drop(stalled);
    let summary = ok(&out);
    assert_eq!(
        std::fs::read(&net).unwrap(),
        std::fs::read(&local).unwrap(),
        "the watcher's credentials let something in, or a page touched the run:\n{summary}"
    );
    assert!(summary.contains("dropped (coordinator) 0"), "{summary}");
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

/// Players hosted several to a process equal the simulator bit for bit:
/// `launch --hosts 3` in peer mode (8 Cournot firms on a complete graph,
/// so hosts talk to every other host), and, through a router, a run that
/// mixes single-player processes and a host (`player --id 0`, `host
/// --ids 1..4`, `player --id 4`).
#[test]
fn hosted_players_equal_sim_alone_and_mixed_with_player_processes() {
    let args = [
        "--scenario=cournot",
        "--players=8",
        "--graph=complete",
        "--ticks=300",
        "--alpha=0.02",
    ];
    let net = tmp("hosted-net.csv");
    let local = tmp("hosted-sim.csv");
    let summary = launch(&args, &net, &["--hosts=3".to_string()]);
    assert!(
        summary.contains("8 players in 3 host processes"),
        "{summary}"
    );
    sim(&args, &local);
    assert_eq!(
        std::fs::read(&net).unwrap(),
        std::fs::read(&local).unwrap(),
        "hosted trace differs from sim:\n{summary}"
    );

    let port = free_base_port(1);
    let router_ep = format!("tcp/127.0.0.1:{port}");
    let router = Command::new(BIN)
        .args(["router", "--listen", &router_ep])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let _router = KillOnDrop(Some(router));
    let run = [
        "--ticks=300",
        "--run-id=4343",
        "--mode=client",
        "--startup-timeout=60",
    ];
    let spawn = |role: &[&str]| {
        Command::new(BIN)
            .args(role)
            .args(run)
            .arg(format!("--connect={router_ep}"))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let mut players: Vec<KillOnDrop> = [
        &["player", "--id=0"][..],
        &["host", "--ids=1..4"][..],
        &["player", "--id=4"][..],
    ]
    .iter()
    .map(|r| KillOnDrop(Some(spawn(r))))
    .collect();
    let net = tmp("mixed-net.csv");
    let local = tmp("mixed-sim.csv");
    let out = run_with_timeout(
        Command::new(BIN)
            .arg("coordinator")
            .args(run)
            .arg(format!("--connect={router_ep}"))
            .arg("--out")
            .arg(&net),
        Duration::from_secs(120),
    );
    let summary = ok(&out);
    for p in &mut players {
        let c = p.0.as_mut().unwrap();
        wait_for(Duration::from_secs(30), "players to leave", || {
            c.try_wait().unwrap().is_some()
        });
        assert!(c.wait().unwrap().success(), "a player process failed");
    }
    sim(&["--ticks=300"], &local);
    assert_eq!(
        std::fs::read(&net).unwrap(),
        std::fs::read(&local).unwrap(),
        "the mixed run differs from sim:\n{summary}"
    );
    // Bad hosts are refused before anything runs.
    for (bad, why) in [
        ("--hosts=0", "invalid `hosts`: must be in 1..=5"),
        ("--hosts=6", "invalid `hosts`: must be in 1..=5"),
    ] {
        let out = run_with_timeout(
            Command::new(BIN).args(["launch", "--ticks=10", bad]),
            Duration::from_secs(30),
        );
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(why), "{bad}: {err}");
    }
    let out = run_with_timeout(
        Command::new(BIN).args(["host", "--ids=3..9", "--ticks=10"]),
        Duration::from_secs(30),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("player 5 is not in 0..5"), "{err}");
}

/// A game with local sets and a shared constraint runs over Zenoh equal
/// to the simulator bit for bit, with `--trace-strategies` columns, in
/// peer mode and on hosts through a router; every player stays in its set.
#[test]
fn a_constrained_game_over_zenoh_equals_sim_with_strategy_columns() {
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/games/constrained.toml"
    );
    let game = format!("--game={file}");
    let args = [
        game.as_str(),
        "--eps=0.1",
        "--alpha=0.3",
        "--tau=5",
        "--q=1",
        "--ticks=300",
        "--trace-strategies",
    ];
    let local = tmp("constrained-sim.csv");
    sim(&args, &local);
    let want = std::fs::read(&local).unwrap();
    let text = String::from_utf8_lossy(&want).into_owned();
    let header = text.lines().next().unwrap();
    let mut cols = vec!["k", "t", "tracking_error", "consensus_error", "violation"]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
    for prefix in ["xstar", "x"] {
        for i in 0..4 {
            for c in 0..2 {
                cols.push(format!("{prefix}_{i}_{c}"));
            }
        }
    }
    assert_eq!(header, cols.join(","));
    // Player 3's own strategy is under its halfspace x_0 + x_1 <= 1 +
    // 0.5 sin(0.2 t) at every tick after tick 0.
    for line in text.lines().skip(2) {
        let f: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
        let (t, x0, x1) = (f[1], f[5 + 8 + 6], f[5 + 8 + 7]);
        assert!(x0 + x1 <= 1.0 + 0.5 * (0.2 * t).sin() + 1e-9, "{line}");
    }
    for (name, extra) in [
        ("constrained-peer", vec![]),
        (
            "constrained-router-hosts",
            vec!["--router".to_string(), "--hosts=2".to_string()],
        ),
    ] {
        let net = tmp(&format!("{name}.csv"));
        launch(&args, &net, &extra);
        assert!(
            std::fs::read(&net).unwrap() == want,
            "{name}: the networked trace differs from the simulator's"
        );
    }
}

/// Issue #27: a replay (`watch --trace`) and `trials` stop on SIGINT and
/// on SIGTERM, long before their work would end.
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
        let commands: [(&str, Vec<std::ffi::OsString>); 2] = [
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
                wait_for(Duration::from_secs(30), "the trials file", || {
                    trials_out.exists()
                });
                std::thread::sleep(Duration::from_millis(300));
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
            } else {
                assert!(status.success(), "{status}: {stderr}");
            }
        }
    }
}

/// Live inputs (docs/inputs.md): a plain Zenoh client, not nashtrack's
/// code, publishes the target's `bx` as text while a real-time run goes;
/// the referee's x*(t) and the players' costs move with it, and a value
/// that is not a number is dropped and counted.
#[test]
fn live_inputs_from_an_outside_client_move_the_equilibrium_within_a_tick() {
    let examples = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples");
    let game = format!("--game={examples}/games/robots-targets.toml");
    let out = tmp("live-inputs.csv");
    let json = tmp("live-inputs.json");
    let base = free_base_port(8);
    let run_id = 0x1d5u64;
    let settings = [
        "--h=0.05",
        "--ticks=100",
        "--eps=0.05",
        "--tau=10",
        "--q=20",
        "--trace-strategies",
    ];
    let child = Command::new(BIN)
        .args(["launch", &game, "--inputs=live", "--realtime"])
        .args(settings)
        .args([format!("--run-id={run_id}"), format!("--base-port={base}")])
        .arg("--out")
        .arg(&out)
        .arg(format!("--summary-json={}", json.display()))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut config = zenoh::Config::default();
        for (k, v) in [
            ("mode", "\"client\"".to_string()),
            ("scouting/multicast/enabled", "false".into()),
            ("connect/endpoints", format!("[\"tcp/127.0.0.1:{base}\"]")),
            ("connect/timeout_ms", "30000".into()),
        ] {
            config.insert_json5(k, &v).unwrap();
        }
        let session = zenoh::open(config).await.unwrap();
        let key = |name: &str| format!("nashtrack/{run_id:016x}/input/{name}");
        // Once the run goes (its trace has rows), bx jumps to 30 and stays.
        let started = Instant::now();
        while std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0) < 2048
            && started.elapsed() < Duration::from_secs(60)
        {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        session.put(key("by"), "not a number").await.unwrap();
        for _ in 0..40 {
            session.put(key("bx"), "30").await.unwrap();
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let _ = session.close().await;
    });
    let output = child.wait_with_output().unwrap();
    let summary = String::from_utf8_lossy(&output.stdout).to_string()
        + &String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{summary}");
    let trace = std::fs::read_to_string(&out).unwrap();
    let header: Vec<&str> = trace.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (bx, by, xstar) = (col("input_bx"), col("input_by"), col("xstar_0_0"));
    let rows: Vec<Vec<f64>> = trace
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 101, "{summary}");
    // Before any value, the default: b_0 = 10 + 2.5 cos(0).
    assert_eq!(rows[0][bx], 12.5);
    // At the end, the published value, and by's default (its value was
    // not a number).
    let last = rows.last().unwrap();
    assert_eq!(last[bx], 30.0, "{summary}");
    let t = last[1];
    assert_eq!(last[by], 10.0 + 2.5 * (t / 10.0).sin());
    // The referee's x*(t) with bx = 30 is not the default game's: the
    // run where nothing is published.
    let plain = tmp("live-inputs-plain.csv");
    let mut args = vec![game.as_str()];
    args.extend(settings);
    sim(&args, &plain);
    let plain = std::fs::read_to_string(&plain).unwrap();
    let plain_rows: Vec<Vec<f64>> = plain
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let plain_last = plain_rows.last().unwrap();
    assert!(
        (last[xstar] - plain_last[xstar]).abs() > 1.0,
        "x* did not move: {} vs {}",
        last[xstar],
        plain_last[xstar]
    );
    // The first tick that used bx = 30 already has its x*: the referee
    // and the players read the same value at the same tick.
    let first = rows.iter().position(|r| r[bx] == 30.0).unwrap();
    assert!(first > 0 && (rows[first][xstar] - rows[first - 1][xstar]).abs() > 1.0);
    // Until then the run is the default game's, to the bit; from then on
    // the players' own costs read bx = 30 and their strategies leave the
    // default game's (player 0's own x-coordinate, x_0_0).
    assert_eq!(
        trace.lines().skip(1).take(first).collect::<Vec<_>>(),
        plain.lines().skip(1).take(first).collect::<Vec<_>>()
    );
    let own = col("x_0_0");
    assert!(
        last[own] - plain_last[own] > 0.5,
        "player 0 did not follow the target: {} vs {}",
        last[own],
        plain_last[own]
    );
    let o = outcome(&json);
    assert_eq!(
        o["dropped_coordinator"]["input not a number"].as_u64(),
        Some(1),
        "{summary}"
    );
}
