//! Secure runs: strangers refused, the ACL enforced, QUIC encrypted on the wire, a watcher that may subscribe and nothing else.

use super::*;

/// A token that `forger` declares for a player 9 is refused by the router:
/// a watcher (another member) sees the real players' tokens, not that one.
/// Event-driven, not a window of time: the forger's own liveliness query
/// is answered by the router after it handled the declaration before it
/// (one link, in order), and only then does the watcher ask the router
/// which tokens it holds; had the forged one been let in, it would be
/// among them however slow the machine.
async fn forged_tokens_are_not_seen(
    forger: &zenoh::Session,
    watcher: &nashtrack_net::ZenohOptions,
    keys: &nashtrack_net::keys::Keys,
) {
    let forged = forger
        .liveliness()
        .declare_token(keys.alive_host(9, "9", "forged"))
        .await
        .unwrap();
    let tokens_known_to = |session: &zenoh::Session| {
        let session = session.clone();
        let all = keys.all_alive_hosts();
        async move {
            let replies = session
                .liveliness()
                .get(all)
                .timeout(Duration::from_secs(120))
                .await
                .unwrap();
            let mut seen = std::collections::BTreeSet::new();
            while let Ok(r) = replies.recv_async().await {
                if let Ok(s) = r.result() {
                    seen.insert(s.key_expr().to_string());
                }
            }
            seen
        }
    };
    // The router has handled the declaration once it answers this.
    let _ = tokens_known_to(forger).await;
    let watcher = nashtrack_net::open(watcher)
        .await
        .expect("the watcher's credentials are accepted");
    let seen = tokens_known_to(&watcher).await;
    let of = |i: u32| format!("{}/alive/host/{i}/", keys.prefix());
    assert!(
        seen.iter().any(|k| k.starts_with(&of(0))),
        "the watcher saw no token: {seen:?}"
    );
    assert!(
        !seen.iter().any(|k| k.starts_with(&of(9))),
        "a member declared another player's token: {seen:?}"
    );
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
    let launched = Instant::now();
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
        eprintln!("forgeries sent {:?} after the launch", launched.elapsed());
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
        strangers_are_refused(&client, &secrets).await;
        eprintln!("refusals checked {:?} after the launch", launched.elapsed());
    });
    wait_for(Duration::from_secs(240), "the secure run to finish", || {
        child.try_wait().unwrap().is_some()
    });
    let summary = ok(&child.wait_with_output().unwrap());
    // Where an outside client attaches, and with which credentials.
    for line in [
        format!("router               {router} (every process is a client of it)"),
        format!("secrets              {}\n", secrets.display()),
    ] {
        assert!(summary.contains(&line), "no {line:?} in:\n{summary}");
    }
    assert_eq!(
        std::fs::read(&net).unwrap(),
        std::fs::read(&local).unwrap(),
        "forged messages got through:\n{summary}"
    );
    let o = outcome(&json);
    assert_eq!(
        drops(&o, &o["dropped_coordinator"]),
        0,
        "forged reports reached the coordinator:\n{summary}"
    );
    for p in o["dropped_players"].as_array().unwrap() {
        assert_eq!(
            drops(&o, p),
            0,
            "forged iterates reached a player:\n{summary}"
        );
    }
}

/// A client without credentials and one with a wrong password are
/// refused; a member still gets in, as fast as they were given.
async fn strangers_are_refused(
    client: &dyn Fn(Option<PathBuf>) -> nashtrack_net::ZenohOptions,
    secrets: &Path,
) {
    // No credentials, then a wrong password: the router refuses both.
    // A refused client retries until its connect timeout: 1 s, not the
    // members' 3 s, so these end well inside the run (the member
    // below checks the router is still up).
    let stranger = |credentials: Option<PathBuf>| nashtrack_net::ZenohOptions {
        connect_timeout_ms: Some(1000),
        ..client(credentials)
    };
    assert!(
        nashtrack_net::open(&stranger(None)).await.is_err(),
        "a session without credentials connected"
    );
    let wrong = secrets.join("wrong.cred");
    std::fs::write(&wrong, "player-1:not-the-password\n").unwrap();
    assert!(
        nashtrack_net::open(&stranger(Some(wrong))).await.is_err(),
        "a wrong password connected"
    );
    // Control: the router is still there, and a member gets in within
    // the strangers' 1 s (else their failures would prove nothing; a
    // slow moment is allowed two more tries).
    let mut member = None;
    for _ in 0..3 {
        member = nashtrack_net::open(&stranger(Some(secrets.join("player-2.cred"))))
            .await
            .ok();
        if member.is_some() {
            break;
        }
    }
    let member = member.expect("a member could not connect within 1 s: the router is gone or slow");
    let _ = member.close().await;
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
    let x0 = spec.game().initial_estimate(nashtrack_core::PlayerId(0), 0);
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
    let launched = Instant::now();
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
                aggregate: None,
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
    eprintln!("forgeries sent {:?} after the launch", launched.elapsed());
    let s = watcher_after_50_more_ticks(&addr);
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

/// The watcher's state once its view has taken 50 more of the router's
/// rows than now (or the run is over): the forgeries sent before now left
/// their session (closed) before the view was at the first of them, so by
/// then the router has long handled every one, however slow the machine.
/// Fails if the run was over already.
fn watcher_after_50_more_ticks(addr: &str) -> serde_json::Value {
    let at_end = watch_state(addr).unwrap();
    assert_eq!(
        at_end["phase"], "running",
        "the run ended before the forgeries: make it longer"
    );
    let sent = at_end["k"].as_u64().unwrap();
    let mut s = at_end;
    wait_for(
        Duration::from_secs(120),
        "the watcher to show 50 more ticks after the forgeries",
        || {
            s = watch_state(addr).unwrap_or_else(|| s.clone());
            // (Or the run is over: every row of it has come.)
            s["k"].as_u64().is_some_and(|k| k >= sent + 50) || s["phase"] != "running"
        },
    );
    s
}
