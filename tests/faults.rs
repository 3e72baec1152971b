//! Faults and refusals: a killed player, a restarted one rejoining, processes with other settings or another run policy refused by name.

use super::*;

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

/// Step sizes far too large, with look-ahead rounds: the estimate first
/// stops being finite in the prediction rounds of a tick, ahead of it.
/// The run ends at once with the player's divergence named at the tick
/// the simulator names, not by a tick timeout (here two minutes, longer
/// than the test waits).
#[test]
fn a_diverging_networked_run_names_the_divergence_at_the_tick_sim_does() {
    let args = ["--predictor=taylor:3", "--eps=30", "--ticks=3000"];
    let local = run_with_timeout(
        Command::new(BIN)
            .arg("sim")
            .args(args)
            .args(["--out", "/dev/null"]),
        Duration::from_secs(60),
    );
    let said = String::from_utf8_lossy(&local.stderr).to_string();
    assert!(!local.status.success(), "sim did not fail: {said}");
    let at = said
        .split("diverged at tick ")
        .nth(1)
        .and_then(|r| r.split(',').next())
        .unwrap_or_else(|| panic!("sim named no divergence: {said}"))
        .to_string();
    let base = free_base_port(8);
    let net = run_with_timeout(
        Command::new(BIN)
            .arg("launch")
            .args(args)
            .args(["--tick-timeout=120", "--out"])
            .arg(tmp("diverged.csv"))
            .arg(format!("--base-port={base}")),
        Duration::from_secs(60),
    );
    let stderr = String::from_utf8_lossy(&net.stderr);
    assert!(!net.status.success(), "launch succeeded: {stderr}");
    assert!(
        stderr.contains(&format!("estimate diverged at tick {at},")),
        "sim said tick {at}:\n{stderr}"
    );
    assert!(!stderr.contains("timed out"), "{stderr}");
    // The summary and the failure count the ticks alike: the last one run.
    let stdout = String::from_utf8_lossy(&net.stdout);
    let last = stdout
        .lines()
        .find_map(|l| l.strip_prefix("ticks run"))
        .map(str::trim)
        .unwrap_or_else(|| panic!("no `ticks run` in:\n{stdout}"));
    assert!(
        stderr.contains(&format!("run failed after tick {last}: ")),
        "the summary says ticks run {last}:\n{stderr}"
    );
    // Said once, by the coordinator: the players it stopped say nothing
    // more under `launch` (they did: five more `error:` lines).
    let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(errors.len(), 2, "{stderr}");
    assert!(errors[1].contains("the coordinator failed"), "{stderr}");
    assert!(!stderr.contains("error: player"), "{stderr}");
}

/// Players run by hand (not under `launch`) of a run that fails learn
/// why from the coordinator's stop: every one says the coordinator
/// aborted the run, with its reason. The coordinator's liveliness token
/// used to be dropped right after the stop was queued, and Zenoh sends
/// declarations ahead of queued data, so players saw "the coordinator
/// disappeared" instead and never read why.
#[test]
fn players_of_a_failed_run_are_told_why_before_the_coordinator_leaves() {
    let base = free_base_port(4);
    let ep = |i: u16| format!("tcp/127.0.0.1:{}", base + i);
    let run = [
        "--players=3",
        "--scenario=quadratic",
        "--eps=1000",
        "--ticks=400",
        "--run-id=778",
    ];
    let mut players: Vec<Child> = (0..3u16)
        .map(|i| {
            let mut c = Command::new(BIN);
            c.arg("player").arg(format!("--id={i}")).args(run);
            c.arg(format!("--listen={}", ep(1 + i)));
            c.arg(format!("--connect={}", ep(0)));
            for j in 0..i {
                c.arg(format!("--connect={}", ep(1 + j)));
            }
            c.stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let mut coord = Command::new(BIN);
    coord
        .arg("coordinator")
        .args(run)
        .arg("--out=/dev/null")
        .arg(format!("--listen={}", ep(0)));
    let out = run_with_timeout(&mut coord, Duration::from_secs(60));
    let said = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "the run did not fail: {said}");
    let reason = said
        .lines()
        .find_map(|l| l.split_once("run failed after tick ").map(|(_, r)| r))
        .and_then(|r| r.split_once(": ").map(|(_, why)| why.to_string()))
        .unwrap_or_else(|| panic!("the coordinator said no failure: {said}"));
    assert!(reason.contains("diverged"), "{said}");
    for (i, p) in players.iter_mut().enumerate() {
        let (status, e) = exited(p, "the players to leave");
        assert!(!status.success(), "player {i} exited 0: {e}");
        assert!(
            e.contains(&format!(
                "player {i}: the coordinator aborted the run: {reason}"
            )),
            "player {i} was not told why:\n{e}"
        );
        assert!(
            !e.contains("the coordinator disappeared"),
            "player {i}:\n{e}"
        );
    }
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
    // The same player again: same id, same endpoints as launch gave it
    // (its TCP port, and the Unix socket its higher neighbour reconnects
    // to; the killed one's stale socket is taken over). It connects by
    // Unix socket to the coordinator and by TCP to player 1: both listen
    // on both.
    let sockets = std::env::temp_dir().join(format!("nashtrack-run-{run_id:016x}"));
    let unix = |port: u16| format!("unixsock-stream/{}/{port}.sock", sockets.display());
    let mut again = Command::new(BIN)
        .args([
            "player",
            "--id=2",
            &format!("--listen=tcp/127.0.0.1:{}", base + 3),
            &format!("--listen={}", unix(base + 3)),
            &format!("--connect={}", unix(base)),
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
    let again = again.wait_with_output().unwrap();
    assert!(
        again.status.success(),
        "the restarted player failed ({}):\n{}\n--- the run's summary ---\n{summary}",
        again.status,
        String::from_utf8_lossy(&again.stderr)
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
        let (status, e) = exited(p, "players to refuse");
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

/// A player process of wire version 5 or before announces itself with an
/// `alive/player/<i>/<fp>` token (version 6 has host tokens): the
/// coordinator refuses it by name at once instead of waiting out its
/// start-up timeout (docs/protocol.md, "Version 6").
#[test]
fn a_player_of_the_old_wire_version_is_refused_by_name() {
    let base = free_base_port(2);
    let ep = format!("tcp/127.0.0.1:{base}");
    let run_id = 0x01d0_u64;
    let mut coord = Command::new(BIN);
    coord
        .args([
            "coordinator",
            "--players=2",
            "--ticks=5",
            "--startup-timeout=30",
        ])
        .arg(format!("--run-id={run_id}"))
        .arg(format!("--listen={ep}"))
        .arg("--out=/dev/null");
    let child = coord.stderr(Stdio::piped()).spawn().unwrap();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let token = format!("nashtrack/{run_id:016x}/alive/player/1/0123456789abcdef");
    let started = Instant::now();
    let out = rt.block_on(async {
        let mut config = zenoh::Config::default();
        for (k, v) in [
            ("mode", "\"peer\"".to_string()),
            ("scouting/multicast/enabled", "false".into()),
            ("connect/endpoints", format!("[\"{ep}\"]")),
            ("connect/timeout_ms", "30000".into()),
        ] {
            config.insert_json5(k, &v).unwrap();
        }
        let session = zenoh::open(config).await.unwrap();
        let _old = session.liveliness().declare_token(token).await.unwrap();
        let out = tokio::task::spawn_blocking(move || child.wait_with_output().unwrap())
            .await
            .unwrap();
        let _ = session.close().await;
        out
    });
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains(
            "the coordinator refuses to run with player 1: it speaks wire version 5 or older"
        ),
        "{err}"
    );
    assert!(started.elapsed() < Duration::from_secs(20), "{err}");
}

/// Waits up to 30 s for `p` (its stderr piped) to exit (`what` names the
/// wait): its status and what it said on stderr.
fn exited(p: &mut Child, what: &str) -> (std::process::ExitStatus, String) {
    wait_for(Duration::from_secs(30), what, || {
        p.try_wait().unwrap().is_some()
    });
    let status = p.wait().unwrap();
    let mut e = String::new();
    std::io::Read::read_to_string(p.stderr.as_mut().unwrap(), &mut e).unwrap();
    (status, e)
}
