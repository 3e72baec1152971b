//! One scenario list, two transports (issue #39): the in-memory one
//! (`nashtrack_sim::session::MemoryRun`, on a virtual clock) and Zenoh
//! (the coordinator and each host a task of this process with a Zenoh
//! session of its own on loopback). Both drive the same session machines
//! (`CoordinatorSession`, `HostSession`), so each scenario leaves the same
//! trace: rows, how the run ended, who was refused, who was lost when.

use std::sync::{Arc, Mutex};

use nashtrack_core::policy::OnLoss;
use nashtrack_core::session::Ending;
use nashtrack_core::{PlayerId, Row, RunFile, RunSpec, Settings};
use nashtrack_net::coordinator::{run_coordinator, CoordinatorOptions};
use nashtrack_net::player::{run_host, PlayerOptions};
use nashtrack_net::{NetError, ZenohOptions};
use nashtrack_sim::session::MemoryRun;
use tokio::sync::oneshot;

use super::*;

/// One step of a scenario, in order.
#[derive(Clone, Copy, Debug)]
enum Step {
    /// Start a host of these players with the run's settings.
    Host(&'static [u32]),
    /// Start one with other settings (another loss policy).
    Odd(&'static [u32]),
    /// Wait until more than this many rows are written.
    Rows(usize),
    /// Let this much time pass.
    Wait(Duration),
    /// The `n`-th host started crashes: its tokens go.
    Crash(usize),
    /// Someone publishes a live input's value.
    Input(&'static str, f64),
}

struct Scenario {
    name: &'static str,
    spec: RunSpec,
    steps: Vec<Step>,
}

/// What a run leaves that both transports must agree on.
#[derive(Debug, PartialEq)]
struct Trace {
    /// Each row's tick and the bits of its errors and inputs.
    rows: Vec<(u64, u64, u64, Vec<u64>)>,
    complete: bool,
    /// The player the coordinator refused, by name.
    refused: Option<String>,
    /// Players lost: the first tick each did not report, whether it came
    /// back.
    absences: Vec<(u32, u64, bool)>,
}

fn row_bits(rows: &[Row]) -> Vec<(u64, u64, u64, Vec<u64>)> {
    rows.iter()
        .map(|r| {
            let inputs = r.inputs.iter().flat_map(|v| v.iter().map(|x| x.to_bits()));
            (
                r.k,
                r.tracking_error.to_bits(),
                r.consensus_error.to_bits(),
                inputs.collect(),
            )
        })
        .collect()
}

fn ids(v: &[u32]) -> Vec<PlayerId> {
    v.iter().copied().map(PlayerId).collect()
}

/// The other settings of an `Odd` host.
fn odd(spec: &RunSpec) -> RunSpec {
    let mut s = spec.settings().clone();
    s.policy.on_player_loss = match s.policy.on_player_loss {
        OnLoss::Abort => OnLoss::Continue,
        _ => OnLoss::Abort,
    };
    s.validate().unwrap()
}

fn in_memory(sc: &Scenario) -> Trace {
    const LIMIT: Duration = Duration::from_secs(3600);
    let odd = odd(&sc.spec);
    let mut run = MemoryRun::new(&sc.spec).unwrap();
    let mut hosts = Vec::new();
    for step in &sc.steps {
        match *step {
            Step::Host(v) => hosts.push(run.start_host(&sc.spec, &ids(v))),
            Step::Odd(v) => hosts.push(run.start_host(&odd, &ids(v))),
            Step::Rows(n) => assert!(run.run_until(|r| r.rows().len() > n, LIMIT)),
            Step::Wait(d) => {
                let until = run.now() + d;
                run.run_until(|_| false, until);
            }
            Step::Crash(n) => run.crash(hosts[n]),
            Step::Input(name, v) => run.publish_input(name, v),
        }
    }
    assert!(run.run_until(|r| r.ending().is_some(), LIMIT));
    Trace {
        rows: row_bits(run.rows()),
        complete: run.ending() == Some(&Ending::Complete),
        refused: run.refused().map(|p| p.to_string()),
        absences: run
            .referee()
            .absences()
            .iter()
            .map(|a| (a.player.0, a.lost_at, a.rejoined_at.is_some()))
            .collect(),
    }
}

/// A host task: its Zenoh session, and the sender that crashes it.
struct Host {
    stop: Option<oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<()>,
}

fn over_zenoh(sc: &Scenario) -> Trace {
    let base = free_base_port(1);
    let run_id = 0x3900_0000 + u64::from(base);
    // A router of this process's own links the others, each its client.
    let endpoint = format!("tcp/127.0.0.1:{base}");
    let options = |mode: &str| ZenohOptions {
        mode: Some(mode.into()),
        listen: match mode {
            "router" => vec![endpoint.clone()],
            _ => Vec::new(),
        },
        connect: match mode {
            "router" => Vec::new(),
            _ => vec![endpoint.clone()],
        },
        connect_timeout_ms: Some(30_000),
        ..Default::default()
    };
    let odd = odd(&sc.spec);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let router = nashtrack_net::open(&options("router")).await.unwrap();
        let rows = Arc::new(Mutex::new(Vec::<Row>::new()));
        let (spec, seen, zopts) = (sc.spec.clone(), rows.clone(), options("client"));
        // Its own thread and runtime: the coordinator's future holds the
        // observer, which need not be `Send`.
        let coordinator = std::thread::spawn(move || {
            let rt = nashtrack_net::process::runtime().unwrap();
            rt.block_on(async {
                let z = nashtrack_net::open(&zopts).await.unwrap();
                let opts = CoordinatorOptions {
                    run: run_id,
                    trace_strategies: false,
                };
                let mut observer = |r: &Row| seen.lock().unwrap().push(r.clone());
                let out =
                    run_coordinator(&z, &spec, &opts, &mut observer, std::future::pending()).await;
                let _ = z.close().await;
                out.unwrap()
            })
        });
        // Wait for the coordinator's token, so that what the scenario
        // publishes reaches it.
        let me = nashtrack_net::open(&options("client")).await.unwrap();
        let alive = format!("nashtrack/{run_id:016x}/alive/coordinator/**");
        wait_async(
            Duration::from_secs(30),
            "the coordinator's token",
            || async {
                let replies = me.liveliness().get(&alive).await.unwrap();
                replies.recv_async().await.is_ok()
            },
        )
        .await;
        let mut hosts: Vec<Host> = Vec::new();
        for (n, step) in sc.steps.iter().enumerate() {
            match *step {
                Step::Host(v) | Step::Odd(v) => {
                    let spec = match step {
                        Step::Odd(_) => &odd,
                        _ => &sc.spec,
                    };
                    let seats = match v {
                        [one] => vec![spec.player_spec(PlayerId(*one)).unwrap()],
                        _ => spec.host_specs(&ids(v)).unwrap(),
                    };
                    let (stop, stopped) = oneshot::channel::<()>();
                    let zopts = options("client");
                    let task = tokio::spawn(async move {
                        let z = nashtrack_net::open(&zopts).await.unwrap();
                        let opts = PlayerOptions { run: run_id };
                        let out = run_host(&z, seats, &opts, async {
                            let _ = stopped.await;
                        })
                        .await;
                        if let Err(e) = out {
                            eprintln!("host {n}: {e}");
                        }
                        let _ = z.close().await;
                    });
                    hosts.push(Host {
                        stop: Some(stop),
                        task,
                    });
                }
                Step::Rows(k) => {
                    wait_async(Duration::from_secs(120), "rows", || async {
                        rows.lock().unwrap().len() > k
                    })
                    .await
                }
                Step::Wait(d) => tokio::time::sleep(d).await,
                Step::Crash(h) => {
                    let _ = hosts[h].stop.take().unwrap().send(());
                }
                Step::Input(name, v) => {
                    let key = format!("nashtrack/{run_id:016x}/input/{name}");
                    me.put(key, v.to_string()).await.unwrap();
                }
            }
        }
        wait_async(Duration::from_secs(300), "the end of the run", || async {
            coordinator.is_finished()
        })
        .await;
        let out = coordinator.join().unwrap();
        for h in hosts {
            drop(h.stop);
            let _ = tokio::time::timeout(Duration::from_secs(60), h.task).await;
        }
        let _ = me.close().await;
        let _ = router.close().await;
        if let Some(f) = &out.failure {
            eprintln!("{}: over Zenoh: {f}", sc.name);
        }
        let refused = match &out.failure {
            Some(NetError::SettingsMismatch { other, .. }) => Some(other.clone()),
            _ => None,
        };
        let rows = rows.lock().unwrap();
        Trace {
            rows: row_bits(&rows),
            complete: out.failure.is_none(),
            refused,
            absences: out
                .absences
                .iter()
                .map(|a| (a.player.0, a.lost_at, a.rejoined_at.is_some()))
                .collect(),
        }
    })
}

/// Polls `cond` every 20 ms until it holds, for at most `limit`.
async fn wait_async<F: std::future::Future<Output = bool>>(
    limit: Duration,
    what: &str,
    mut cond: impl FnMut() -> F,
) {
    let start = Instant::now();
    while !cond().await {
        assert!(start.elapsed() < limit, "timed out waiting for {what}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

fn settings(ticks: u64) -> Settings {
    let mut s = Settings::paper();
    s.ticks = ticks;
    s
}

const TARGETS: &str = include_str!("../examples/games/robots-targets.toml");

/// The scenarios, from one description.
fn scenarios() -> Vec<Scenario> {
    use Step::*;
    let every =
        |v: &mut Vec<Step>| v.extend([Host(&[0]), Host(&[1]), Host(&[2]), Host(&[3]), Host(&[4])]);
    let mut late = vec![
        Host(&[0, 1]),
        Host(&[2]),
        Host(&[4]),
        Wait(Duration::from_secs(1)),
    ];
    late.push(Host(&[3]));
    let mut mismatch = vec![Host(&[0]), Host(&[1]), Host(&[3]), Host(&[4])];
    mismatch.push(Odd(&[2]));
    // Paced in real time with a second between ticks, so that the crash
    // and the return (a new Zenoh session, its handshake) fall between the
    // same two ticks on both transports.
    let mut crash = settings(16);
    crash.h = 1.0;
    crash.policy.realtime = true;
    crash.policy.on_player_loss = OnLoss::Continue;
    let mut crashing = Vec::new();
    every(&mut crashing);
    crashing.extend([Rows(3), Crash(2), Rows(8), Host(&[2])]);
    let live = RunFile::from_toml(
        "game = \"g.toml\"\ninputs = \"live\"\neps = 0.05\ntau = 10\nq = 20\nticks = 40\n",
    )
    .unwrap()
    .settings_with(&|_| Ok(TARGETS.to_string()))
    .unwrap()
    .validate()
    .unwrap();
    let mut inputs = vec![Input("bx", 30.0)];
    every(&mut inputs);
    vec![
        Scenario {
            name: "a late player",
            spec: settings(60).validate().unwrap(),
            steps: late,
        },
        Scenario {
            name: "a mismatched player is refused",
            spec: settings(10).validate().unwrap(),
            steps: mismatch,
        },
        Scenario {
            name: "a crash and a rejoin",
            spec: crash.validate().unwrap(),
            steps: crashing,
        },
        Scenario {
            name: "live inputs",
            spec: live,
            steps: inputs,
        },
    ]
}

#[test]
fn every_scenario_leaves_the_same_trace_in_memory_and_over_zenoh() {
    for sc in scenarios() {
        let memory = in_memory(&sc);
        let zenoh = over_zenoh(&sc);
        assert_eq!(memory, zenoh, "{}", sc.name);
        match sc.name {
            "a mismatched player is refused" => {
                assert_eq!(memory.refused.as_deref(), Some("player 2"))
            }
            "a crash and a rejoin" => {
                assert!(memory.complete);
                assert_eq!(memory.absences.len(), 1, "{:?}", memory.absences);
                assert!(memory.absences[0].2, "player 2 rejoined");
            }
            _ => assert!(memory.complete && !memory.rows.is_empty(), "{}", sc.name),
        }
    }
}
