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

mod aggregative;
mod hostile;
mod init_boxes;
mod nasty;

mod browser;
mod cli;
mod clobber;
mod docs;
mod equal_sim;
mod extremes;
mod failed_summary;
mod faults;
mod flood;
mod forge;
mod games;
mod quick_signals;
mod scenarios;
mod secure;
mod sweeps;
mod tidy;
mod trial_signals;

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

/// The number of drops in a by-reason map `v` of the outcome `o`, but
/// for repeats: on a loaded machine a tick can be overdue and sent again,
/// and the copies that answer it are dropped as `repeat`, or as `stale`
/// when they come after the tick is done, by design (docs/protocol.md,
/// "Repeats"); how many depends on the load, not on the run.
fn drops(o: &serde_json::Value, v: &serde_json::Value) -> u64 {
    let repeated = o["repeated_ticks"].as_u64().unwrap_or(0) > 0;
    v.as_object()
        .unwrap()
        .iter()
        .filter(|(reason, _)| *reason != "repeat" && !(repeated && *reason == "stale"))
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
    assert_eq!(drops(&o, &o["dropped_coordinator"]), 0, "{summary}");
    assert_eq!(o["rows"].as_u64(), Some(ticks as u64 + 1), "{summary}");
    assert!(o["failure"].is_null(), "{summary}");
    r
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

/// Whether process `pid` has a handler for every one of `signals` in
/// place (Linux's `/proc/PID/status`, `SigCgt`): the event that a command
/// is past installing them, and into what comes next.
fn catches(pid: u32, signals: &[i32]) -> bool {
    let Ok(status) = std::fs::read_to_string(format!("/proc/{pid}/status")) else {
        return false;
    };
    status
        .lines()
        .find_map(|l| l.strip_prefix("SigCgt:"))
        .and_then(|m| u64::from_str_radix(m.trim(), 16).ok())
        .is_some_and(|m| signals.iter().all(|s| m & (1 << (s - 1)) != 0))
}

/// `command` (its stdout as the caller set it, stderr piped) sent
/// `signal` once `ready(pid)`: its exit status, stdout and stderr, within
/// 20 s of the signal.
fn signalled_when(
    command: &mut Command,
    signal: i32,
    ready: impl Fn(u32) -> bool,
) -> (std::process::ExitStatus, String, String) {
    let mut child = command.stderr(Stdio::piped()).spawn().unwrap();
    let pid = child.id();
    wait_for(Duration::from_secs(60), "the command to be ready", || {
        ready(pid) || child.try_wait().unwrap().is_some()
    });
    assert!(
        child.try_wait().unwrap().is_none(),
        "{command:?} ended before the signal"
    );
    // SAFETY: kill(2) on our own child's pid.
    #[allow(unsafe_code)]
    let r = unsafe { libc::kill(pid as i32, signal) };
    assert_eq!(r, 0);
    let sent = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if sent.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            panic!("{command:?} did not stop within 20 s of signal {signal}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    (
        out.status,
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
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
    kill_9(victim, &format!("--id={id} "));
    victim
}

/// `kill -9`s process `pid`, then waits until no process of the test's
/// binary whose command line holds `needle` is it.
fn kill_9(pid: u32, needle: &str) {
    Command::new("kill")
        .args(["-9", &pid.to_string()])
        .status()
        .unwrap();
    wait_for(
        Duration::from_secs(10),
        "the killed process to be gone",
        || !processes_with(needle).contains(&pid),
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
