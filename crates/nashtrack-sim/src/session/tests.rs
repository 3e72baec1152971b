use super::*;
use nashtrack_core::policy::OnLoss;
use nashtrack_core::session::Ending;
use nashtrack_core::session::Peer;
use nashtrack_core::{Leave, RunSpec, Settings};

const S: Duration = Duration::from_secs(1);
const LIMIT: Duration = Duration::from_secs(3600);

fn settings(ticks: u64) -> Settings {
    let mut s = Settings::paper();
    s.ticks = ticks;
    s
}

fn one(i: u32) -> Vec<PlayerId> {
    vec![PlayerId(i)]
}

/// The rows' bits: what a trace compares.
fn bits(rows: &[Row]) -> Vec<(u64, u64, u64)> {
    rows.iter()
        .map(|r| (r.k, r.tracking_error.to_bits(), r.consensus_error.to_bits()))
        .collect()
}

#[test]
fn a_late_player_holds_the_start_and_the_run_equals_the_simulator() {
    let spec = settings(40).validate().unwrap();
    let mut run = MemoryRun::new(&spec).unwrap();
    // Players 0 and 1 in one process, 2 and 4 alone; 3 comes 30 s late.
    run.start_host(&spec, &[PlayerId(0), PlayerId(1)]);
    run.start_host(&spec, &one(2));
    run.start_host(&spec, &one(4));
    assert!(!run.run_until(|r| !r.rows().is_empty(), 30 * S));
    assert!(run.rows().is_empty(), "nobody starts without player 3");
    let late = run.start_host(&spec, &one(3));
    assert!(run.run_until(MemoryRun::is_over, LIMIT));
    assert!(run.now() >= 30 * S);
    for n in 0..4 {
        assert_eq!(run.exit(n), Some(&HostExit::Done), "host {n}");
    }
    let out = run.host(late).outcomes();
    assert_eq!(out[0].last_tick, Some(40));
    let sim = crate::run_rows(&spec).unwrap();
    assert_eq!(bits(run.rows()), bits(&sim), "bit for bit");
}

#[test]
fn a_player_with_another_loss_policy_is_refused_by_name() {
    let spec = settings(10).validate().unwrap();
    let mut other = settings(10);
    other.policy.on_player_loss = OnLoss::Continue;
    let other = other.validate().unwrap();
    let mut run = MemoryRun::new(&spec).unwrap();
    for i in [0, 1, 3, 4] {
        run.start_host(&spec, &one(i));
    }
    let odd = run.start_host(&other, &one(2));
    assert!(run.run_until(|r| (0..5).all(|n| r.exit(n).is_some()), LIMIT));
    assert!(run.rows().is_empty(), "the run never starts");
    assert_eq!(run.refused(), Some(PlayerId(2)));
    let Some(HostExit::Mismatch {
        player,
        peer,
        theirs: Some(theirs),
    }) = run.exit(odd)
    else {
        panic!("{:?}", run.exit(odd));
    };
    assert_eq!(*player, PlayerId(2));
    // It sees the coordinator's token first (the history a late
    // subscriber is given).
    assert_eq!(*peer, Peer::Coordinator);
    let mine = run.host(odd).fingerprint();
    assert!(mine.differing(theirs).contains(&"on_player_loss"));
    // Its neighbours refuse it too, naming it.
    for n in [1, 2] {
        assert!(
            matches!(
                run.exit(n),
                Some(HostExit::Mismatch {
                    peer: Peer::Host {
                        id: PlayerId(2),
                        seats,
                    },
                    ..
                }) if seats[..] == [PlayerId(2)]
            ),
            "host {n}: {:?}",
            run.exit(n)
        );
    }
}

#[test]
fn a_crashed_player_restarted_rejoins_and_the_run_completes() {
    let mut s = settings(60);
    s.policy.on_player_loss = OnLoss::Continue;
    let spec = s.validate().unwrap();
    let mut run = MemoryRun::new(&spec).unwrap();
    let hosts: Vec<usize> = (0..5).map(|i| run.start_host(&spec, &one(i))).collect();
    assert!(run.run_until(|r| r.rows().len() > 10, LIMIT));
    run.crash(hosts[2]);
    assert!(run.run_until(|r| r.rows().len() > 30, LIMIT));
    let back = run.start_host(&spec, &one(2));
    assert!(run.run_until(MemoryRun::is_over, LIMIT));
    assert_eq!(run.rows().len(), 61);
    for n in [0, 1, 3, 4, back] {
        assert_eq!(run.exit(n), Some(&HostExit::Done), "host {n}");
    }
    let absence = &run.referee().absences()[0];
    assert_eq!(absence.player, PlayerId(2));
    let rejoined = absence.rejoined_at.expect("player 2 rejoined");
    assert!((31..=61).contains(&rejoined), "{rejoined}");
    assert_eq!(run.host(back).outcomes()[0].last_tick, Some(60));
    // After the rejoin the error comes back to where a run without the
    // crash has it.
    let clean = crate::run_rows(&spec).unwrap();
    let (a, b) = (run.rows()[60].tracking_error, clean[60].tracking_error);
    assert!((a - b).abs() <= 0.1 * b.max(1e-9) + 1e-9, "{a} against {b}");
}

#[test]
fn the_same_script_gives_the_same_run() {
    let go = || {
        let mut s = settings(30);
        s.policy.on_player_loss = OnLoss::Continue;
        let spec = s.validate().unwrap();
        let mut run = MemoryRun::new(&spec).unwrap();
        for i in 0..5 {
            run.start_host(&spec, &one(i));
        }
        assert!(run.run_until(|r| r.rows().len() > 5, LIMIT));
        run.crash(3);
        assert!(run.run_until(|r| r.rows().len() > 12, LIMIT));
        run.start_host(&spec, &one(3));
        assert!(run.run_until(MemoryRun::is_over, LIMIT));
        assert_eq!(run.rows().len(), 31);
        (bits(run.rows()), run.now())
    };
    assert_eq!(go(), go());
}

#[test]
fn a_lost_player_aborts_a_lockstep_run_and_every_host_leaves() {
    let spec = settings(20).validate().unwrap();
    let mut run = MemoryRun::new(&spec).unwrap();
    for i in 0..5 {
        run.start_host(&spec, &one(i));
    }
    assert!(run.run_until(|r| r.rows().len() > 3, LIMIT));
    run.crash(1);
    assert!(run.run_until(|r| (0..5).all(|n| r.exit(n).is_some() || n == 1), LIMIT));
    assert!(run.rows().len() < 21);
    for n in [0, 2, 3, 4] {
        assert!(
            matches!(
                run.exit(n),
                Some(HostExit::Left {
                    why: Leave::Aborted { .. } | Leave::CoordinatorGone { .. },
                    ..
                })
            ),
            "host {n}: {:?}",
            run.exit(n)
        );
    }
}

/// Issue #27: a player restarted as the run ends is lost to the
/// coordinator until its rejoin tick, so the run can end while it is still
/// starting up (it has taken no tick: the last ticks went out before it
/// subscribed) or partway through the last tick. It must leave as done,
/// not cut off or in the middle of a tick (the process exited 1). One
/// restarted after the coordinator has gone sees no coordinator and times
/// its start-up out, as a process does.
#[test]
fn a_player_restarted_as_the_run_ends_leaves_as_done() {
    let mut s = settings(30);
    s.policy.on_player_loss = OnLoss::Continue;
    let spec = s.validate().unwrap();
    for restart_after in 24..=30 {
        let mut run = MemoryRun::new(&spec).unwrap();
        for i in 0..5 {
            run.start_host(&spec, &one(i));
        }
        assert!(run.run_until(|r| r.rows().len() > 10, LIMIT));
        run.crash(2);
        assert!(run.run_until(|r| r.rows().len() > restart_after, LIMIT));
        // Its handshake outlasts the rest of the run (ticks take no
        // virtual time here): it gets the last ticks' messages, not yet
        // the tokens.
        let back = run.start_host_slowly(&spec, &one(2), Duration::from_millis(5));
        assert!(run.run_until(|r| r.exit(back).is_some(), LIMIT));
        assert_eq!(run.rows().len(), 31);
        let exit = run.exit(back).unwrap();
        let out = &run.host(back).outcomes()[0];
        if restart_after == 30 {
            assert!(
                matches!(
                    exit,
                    HostExit::StartupTimeout {
                        coordinator_seen: false,
                        ..
                    }
                ),
                "{exit:?}"
            );
            continue;
        }
        assert_eq!(exit, &HostExit::Done, "restarted after row {restart_after}");
        assert!(
            !out.mid_tick,
            "restarted after row {restart_after}: {out:?}"
        );
    }
}

#[test]
fn a_player_that_never_comes_times_the_start_up_out_on_both_sides() {
    let spec = settings(10).validate().unwrap();
    let startup = spec.settings().policy.startup();
    let mut run = MemoryRun::new(&spec).unwrap();
    for i in [0, 1, 2, 4] {
        run.start_host(&spec, &one(i));
    }
    assert!(run.run_until(
        |r| r.ending().is_some() && [0, 1, 2, 3].iter().all(|&n| r.exit(n).is_some()),
        LIMIT
    ));
    assert_eq!(
        run.ending(),
        Some(&Ending::Startup {
            after: startup,
            missing: vec![2, 3, 4],
        })
    );
    assert!(run.rows().is_empty());
    // Players 2 and 4, its neighbours, time out naming it; 0 and 1 were
    // ready and hear the coordinator's abort.
    for (n, i) in [(2, 2), (3, 4)] {
        assert_eq!(
            run.exit(n),
            Some(&HostExit::StartupTimeout {
                player: PlayerId(i),
                after: startup,
                coordinator_seen: true,
                missing: vec![3],
            }),
            "host {n}"
        );
    }
    for n in [0, 1] {
        assert!(
            matches!(
                run.exit(n),
                Some(HostExit::Left {
                    why: Leave::Aborted { .. },
                    ..
                })
            ),
            "host {n}: {:?}",
            run.exit(n)
        );
    }
}

/// One seat's failure ends its host, and the host's players come back
/// together when it is restarted: here a host of players 3 and 4.
#[test]
fn a_crashed_host_restarted_brings_its_players_back_together() {
    let mut s = settings(40);
    s.policy.on_player_loss = OnLoss::Continue;
    let spec = s.validate().unwrap();
    let mut run = MemoryRun::new(&spec).unwrap();
    run.start_host(&spec, &[PlayerId(0), PlayerId(1)]);
    run.start_host(&spec, &one(2));
    let pair = run.start_host(&spec, &[PlayerId(3), PlayerId(4)]);
    assert!(run.run_until(|r| r.rows().len() > 10, LIMIT));
    run.crash(pair);
    assert!(run.run_until(|r| r.rows().len() > 20, LIMIT));
    let back = run.start_host(&spec, &[PlayerId(3), PlayerId(4)]);
    assert!(run.run_until(MemoryRun::is_over, LIMIT));
    assert_eq!(run.rows().len(), 41);
    for n in [0, 1, back] {
        assert_eq!(run.exit(n), Some(&HostExit::Done), "host {n}");
    }
    let mut absences = run.referee().absences().to_vec();
    absences.sort_by_key(|a| a.player);
    let lost: Vec<u32> = absences.iter().map(|a| a.player.0).collect();
    assert_eq!(lost, [3, 4]);
    let rejoined: Vec<Option<u64>> = absences.iter().map(|a| a.rejoined_at).collect();
    assert!(rejoined.iter().all(|r| r.is_some()), "{absences:?}");
    assert_eq!(rejoined[0], rejoined[1], "together: {absences:?}");
    let out = run.host(back).outcomes();
    assert!(
        out.iter().all(|o| o.last_tick == Some(40) && !o.mid_tick),
        "{out:?}"
    );
}

/// A report lost on the way holds its tick up until the coordinator's
/// session repeats it: the player answers the repeat, and the run equals
/// the simulator's, to the bit.
#[test]
fn a_lost_report_is_repeated_and_the_run_equals_the_simulator() {
    let spec = settings(20).validate().unwrap();
    let mut run = MemoryRun::new(&spec).unwrap();
    let hosts: Vec<usize> = (0..5).map(|i| run.start_host(&spec, &one(i))).collect();
    assert!(run.run_until(|r| r.rows().len() > 4, LIMIT));
    run.lose_reports(hosts[3], 1);
    assert!(run.run_until(MemoryRun::is_over, LIMIT));
    assert_eq!(run.ending(), Some(&Ending::Complete));
    assert_eq!(run.referee().repeated_ticks(), 1);
    assert!(run.now() >= spec.settings().policy.repeat());
    let sim = crate::run_rows(&spec).unwrap();
    assert_eq!(bits(run.rows()), bits(&sim), "bit for bit");
}

/// In real time the ticks go out at `k h` on the virtual clock; the run
/// takes `ticks h` and its rows are the simulator's.
#[test]
fn real_time_ticks_go_out_at_their_instants_on_the_virtual_clock() {
    let mut s = settings(20);
    s.policy.realtime = true;
    let spec = s.validate().unwrap();
    let h = Duration::from_secs_f64(spec.settings().h);
    let mut run = MemoryRun::new(&spec).unwrap();
    for i in 0..5 {
        run.start_host(&spec, &one(i));
    }
    assert!(run.run_until(MemoryRun::is_over, LIMIT));
    let t0 = run.coordinator().started_at().unwrap();
    assert!(run.now() >= t0 + 20 * h, "{:?}", run.now());
    assert!(run.now() < t0 + 21 * h, "{:?}", run.now());
    assert!(run.coordinator().missed_deadlines().is_empty());
    let sim = crate::run_rows(&spec).unwrap();
    assert_eq!(bits(run.rows()), bits(&sim), "bit for bit");
}

/// A live input's value published before the start is what every tick
/// uses: the referee's `x*` and the players' costs read it, so the run is
/// no longer the default game's.
#[test]
fn a_live_input_reaches_the_referee_and_its_readers() {
    let spec = live_spec(20, true);
    let mut run = MemoryRun::new(&spec).unwrap();
    run.publish_input("bx", 30.0);
    for i in 0..5 {
        run.start_host(&spec, &one(i));
    }
    assert!(run.run_until(MemoryRun::is_over, LIMIT));
    assert_eq!(run.ending(), Some(&Ending::Complete));
    let rows = run.rows();
    assert_eq!(rows.len(), 21);
    assert!(rows.iter().all(|r| r.inputs.as_ref().unwrap()[0] == 30.0));
    let plain = crate::run_rows(&live_spec(20, false)).unwrap();
    assert_eq!(plain[0].inputs.as_ref().unwrap()[0], 12.5, "the default");
    assert_ne!(bits(rows), bits(&plain), "the input changed nothing");
}

const TARGETS: &str = include_str!("../../../../examples/games/robots-targets.toml");

/// The robots with their target from live inputs (`live`), or from the
/// inputs' defaults.
fn live_spec(ticks: u64, live: bool) -> RunSpec {
    let inputs = if live { "inputs = \"live\"\n" } else { "" };
    let run = format!("game = \"g.toml\"\n{inputs}eps = 0.05\ntau = 10\nq = 20\nticks = {ticks}\n");
    nashtrack_core::RunFile::from_toml(&run)
        .unwrap()
        .settings_with(&|_| Ok(TARGETS.to_string()))
        .unwrap()
        .validate()
        .unwrap()
}
