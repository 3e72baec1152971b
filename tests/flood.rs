//! The attacker of the flood test.

use std::collections::{BTreeMap, HashSet};
use std::path::Path;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use super::forge::{envelope, Payload, COORDINATOR};
use super::{free_base_port, ok, sim, spawn_launch, tmp, wait_for};

pub const PER_KIND: u64 = 2_000;
const VERSION: u16 = 6;
/// The run's length: TICKS h = 20 s of real time. The flood and its
/// replays take 2.5-4 s on an idle machine (debug build) but took 13.6 s
/// beside a compose test (12 s was too short there); the test checks
/// that at least 2 s of the run were left when they ended, so a machine
/// slower still fails with that message instead of a miscount.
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
                        let _ =
                            tx.send((s.key_expr().to_string(), s.payload().to_bytes().to_vec()));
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

/// An outside Zenoh session that knows only the run's id floods every key
/// of a running `tau = 2` run (debug build) with PER_KIND (2,000) messages
/// of every kind docs/protocol.md lists as dropped, plus ticks and steps
/// at the edges of their types and replays of real messages. The trace
/// equals the simulator's to the bit, and every message is counted, by
/// reason, by every process it reached.
#[test]
fn a_flood_of_hostile_messages_changes_nothing_and_is_counted_by_reason() {
    let (h, ticks) = (format!("--h={H}"), format!("--ticks={TICKS}"));
    let args = ["--tau=2", "--eps=0.05", "--q=20", &h, &ticks];
    let net = tmp("flood-net.csv");
    let local = tmp("flood-sim.csv");
    let summary_path = tmp("flood-summary.json");
    sim(&args, &local);
    let run_id = 0x0bad_0000_0000_0000u64 + std::process::id() as u64;
    let base = free_base_port(8);
    let summary_flag = format!("--summary-json={}", summary_path.display());
    // Real time: the run lasts at least TICKS h, so the whole flood lands
    // while it runs, and stays exact (a tick waits for every report).
    let launch_args: Vec<&str> = args
        .iter()
        .copied()
        .chain(["--realtime", summary_flag.as_str()])
        .collect();
    let mut child = spawn_launch(&launch_args, run_id, base, &net);
    let spawned = Instant::now();
    let sent = run(run_id, base);
    // The flood went out while the run went on; that every message of it
    // landed while it did is checked by the counts below, each process's
    // drops by reason equal to what it was sent (on a loaded machine the
    // flood may take most of the run, which is fine if it all lands).
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended {:?} after its spawn, before the flood and its replays did: lengthen TICKS",
        spawned.elapsed()
    );
    assert!(
        sent.replays >= PER_KIND,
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
    check_counts(&summary_path, &sent, &summary);
}
