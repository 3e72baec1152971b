//! The coordinator as a process: drives `nashtrack_core::Coordinator`
//! over Zenoh, broadcasting ticks and collecting reports.

use std::collections::BTreeSet;
use std::future::Future;
use std::time::Duration;

use nashtrack_core::{Coordinator, PlayerId, Row, RunSpec, Tick};
use tokio::time::Instant;
use tracing::{debug, info, warn};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};

use crate::counters::{reason, wire_reason, Drops};
use crate::keys::{Key, Keys};
use crate::wire::{self, Envelope, Payload, COORDINATOR, VERSION};
use crate::zerr;

#[derive(Clone, Debug)]
pub struct CoordinatorOptions {
    pub run: u64,
    /// Issue tick `k` no earlier than `k h` of wall-clock after tick 0.
    pub realtime: bool,
    pub startup_timeout: Duration,
    /// Longest wait for the reports of one tick.
    pub tick_timeout: Duration,
}

/// What happened in a networked run, complete or not.
#[derive(Debug, Default)]
pub struct CoordinatorOutcome {
    /// Rows written (tick 0 included).
    pub rows: u64,
    /// Messages the coordinator dropped, by reason.
    pub drops: Drops,
    /// Messages each player reported dropping (from its latest report).
    pub player_drops: Vec<u64>,
    /// Real-time mode: ticks whose reports were not all in by their deadline.
    pub missed_deadlines: u64,
    pub startup: Duration,
    pub elapsed: Duration,
    /// Why the run ended early, if it did.
    pub failure: Option<String>,
}

enum Event {
    Sample(Sample),
    Due,
    Timeout,
    Shutdown,
}

/// Runs the referee of `spec` on `session`: waits until every player is
/// ready, then ticks until the last tick or a failure. `observer` gets
/// every row. Returns the outcome; `failure` says why a run stopped early.
pub async fn run_coordinator(
    session: &zenoh::Session,
    spec: &RunSpec,
    opts: &CoordinatorOptions,
    observer: &mut dyn FnMut(&Row, &Coordinator),
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<CoordinatorOutcome> {
    let keys = Keys::new(opts.run);
    let players = spec.settings.players;
    let len = spec.game.shape().len();
    let mut referee = spec.coordinator()?;
    let (tx, rx) = flume::bounded::<Sample>(8192);
    let _reports = zerr(
        session
            .declare_subscriber(keys.all_reports())
            .with((tx.clone(), rx.clone()))
            .await,
    )?;
    let live = session.liveliness();
    let _alive_sub = zerr(
        live.declare_subscriber(keys.all_alive_players())
            .history(true)
            .with((tx.clone(), rx.clone()))
            .await,
    )?;
    let _ready_sub = zerr(
        live.declare_subscriber(keys.all_ready_players())
            .history(true)
            .with((tx.clone(), rx.clone()))
            .await,
    )?;
    let tick_pub = zerr(
        session
            .declare_publisher(keys.tick())
            .congestion_control(CongestionControl::Block)
            .express(true)
            .await,
    )?;
    let control_pub = zerr(
        session
            .declare_publisher(keys.control())
            .congestion_control(CongestionControl::Block)
            .express(true)
            .await,
    )?;
    let _token = zerr(live.declare_token(keys.alive_coordinator()).await)?;

    let began = Instant::now();
    let mut out = CoordinatorOutcome {
        player_drops: vec![0; players],
        ..Default::default()
    };
    let mut ready: BTreeSet<u32> = BTreeSet::new();
    let mut alive: BTreeSet<u32> = BTreeSet::new();
    let mut started: Option<Instant> = None;
    let mut due: Option<(Tick, Instant)> = None;
    let mut deadline = began + opts.startup_timeout;
    let h = Duration::from_secs_f64(spec.settings.h);
    tokio::pin!(shutdown);

    let publish_tick = |t: Tick| Envelope {
        version: VERSION,
        run: opts.run,
        sender: COORDINATOR,
        k: t.k,
        s: 0,
        payload: Payload::Tick { t: t.t },
    };

    let failure: Option<String> = loop {
        let far = Instant::now() + Duration::from_secs(3600);
        let event = tokio::select! {
            s = rx.recv_async() => match s { Ok(s) => Event::Sample(s), Err(_) => Event::Shutdown },
            _ = tokio::time::sleep_until(due.map(|d| d.1).unwrap_or(far)), if due.is_some() => Event::Due,
            _ = tokio::time::sleep_until(deadline) => Event::Timeout,
            _ = &mut shutdown => Event::Shutdown,
        };
        let mut send: Option<Tick> = None;
        match event {
            Event::Shutdown => break Some("interrupted".into()),
            Event::Timeout => {
                break Some(match (started, referee.current()) {
                    (None, _) => {
                        let missing: Vec<u32> =
                            (0..players as u32).filter(|i| !ready.contains(i)).collect();
                        format!(
                            "start-up timed out after {:?}: players not ready: {missing:?}",
                            opts.startup_timeout
                        )
                    }
                    (Some(_), Some(t)) => {
                        let waiting: Vec<u32> = referee.waiting_for().map(|p| p.0).collect();
                        format!(
                            "tick {} timed out after {:?}: no report from players {waiting:?}",
                            t.k, opts.tick_timeout
                        )
                    }
                    (Some(_), None) => "timed out".into(),
                });
            }
            Event::Due => send = due.take().map(|d| d.0),
            Event::Sample(sample) => {
                let key = keys.classify(sample.key_expr().as_str());
                match (key, sample.kind()) {
                    (Some(Key::ReadyPlayer(i)), SampleKind::Put) if (i as usize) < players => {
                        ready.insert(i);
                    }
                    (Some(Key::AlivePlayer(i)), SampleKind::Put) if (i as usize) < players => {
                        alive.insert(i);
                    }
                    (Some(Key::AlivePlayer(i) | Key::ReadyPlayer(i)), SampleKind::Delete)
                        if (i as usize) < players =>
                    {
                        alive.remove(&i);
                        if started.is_some() {
                            let k = referee.current().map(|t| t.k).unwrap_or(0);
                            break Some(format!("player {i} died (its liveliness token disappeared) during tick {k}"));
                        }
                        if started.is_none() {
                            ready.remove(&i);
                        }
                    }
                    (Some(Key::Report(i)), SampleKind::Put) => {
                        let bytes = sample.payload().to_bytes();
                        match wire::decode(&bytes, opts.run, len) {
                            Err(e) => {
                                debug!("dropped report: {e}");
                                out.drops.add(wire_reason(&e));
                            }
                            Ok(env) if env.sender != i => out.drops.add("spoofed sender"),
                            Ok(Envelope {
                                k,
                                s,
                                payload: Payload::Diverged,
                                ..
                            }) => {
                                break Some(referee.handle_diverged(PlayerId(i), k, s).to_string());
                            }
                            Ok(Envelope {
                                k,
                                payload: Payload::Report { x, dropped },
                                ..
                            }) => match referee.handle_report(PlayerId(i), k, &x) {
                                Err(r) => out.drops.add(reason(&r)),
                                Ok(row) => {
                                    out.player_drops[i as usize] = dropped;
                                    deadline = Instant::now() + opts.tick_timeout;
                                    if let Some(row) = row {
                                        out.rows += 1;
                                        observer(&row, &referee);
                                        if let Some(t0) = started {
                                            if opts.realtime
                                                && Instant::now()
                                                    > t0 + h.mul_f64((row.k + 1) as f64)
                                            {
                                                out.missed_deadlines += 1;
                                            }
                                        }
                                        match referee.next_tick() {
                                            Err(e) => break Some(e.to_string()),
                                            Ok(None) => break None,
                                            Ok(Some(t)) => {
                                                let at =
                                                    started.map(|t0| t0 + h.mul_f64(t.k as f64));
                                                match at {
                                                    Some(at)
                                                        if opts.realtime && at > Instant::now() =>
                                                    {
                                                        due = Some((t, at))
                                                    }
                                                    _ => send = Some(t),
                                                }
                                            }
                                        }
                                    }
                                }
                            },
                            Ok(_) => out.drops.add("unexpected payload"),
                        }
                    }
                    _ => out.drops.add("unexpected key"),
                }
            }
        }
        if started.is_none() && ready.len() == players {
            out.startup = began.elapsed();
            info!("all {players} players ready after {:?}", out.startup);
            let t = match referee.start() {
                Ok(t) => t,
                Err(e) => break Some(e.to_string()),
            };
            started = Some(Instant::now());
            send = Some(t);
        }
        if let Some(t) = send {
            zerr(tick_pub.put(wire::encode(&publish_tick(t))).await)?;
            deadline = Instant::now() + opts.tick_timeout;
        }
    };
    let (ok, reason) = match &failure {
        None => (true, "run complete".to_string()),
        Some(r) => (false, r.clone()),
    };
    if let Some(r) = &failure {
        warn!("run failed: {r}");
    }
    let stop = Envelope {
        version: VERSION,
        run: opts.run,
        sender: COORDINATOR,
        k: referee.current().map(|t| t.k).unwrap_or(0),
        s: 0,
        payload: Payload::Stop { ok, reason },
    };
    zerr(control_pub.put(wire::encode(&stop)).await)?;
    out.elapsed = started.map(|t| t.elapsed()).unwrap_or_default();
    out.failure = failure;
    Ok(out)
}
