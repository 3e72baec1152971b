use super::*;
use crate::policy::{LINGER, MISMATCH_GRACE};
use crate::settings::{RunSpec, Settings};

const S: Duration = Duration::from_secs(1);

fn spec() -> RunSpec {
    let mut s = Settings::paper();
    s.ticks = 3;
    s.validate().unwrap()
}

/// A host of players `v` of `spec`.
fn new_host(spec: &RunSpec, v: &[u32], now: Duration) -> Result<HostSession, SeatsError> {
    let players = v.iter().map(|&i| spec.player_spec(PlayerId(i)).unwrap());
    HostSession::new(players.collect(), now)
}

/// Player `j`'s process, a host of one.
fn host(j: u32) -> Peer {
    Peer::Host {
        id: PlayerId(j),
        seats: vec![PlayerId(j)],
    }
}

fn drain(h: &mut HostSession) -> Vec<HostCommand> {
    std::iter::from_fn(|| h.poll_command()).collect()
}

/// A host of `seats` with the coordinator and every outside neighbour
/// seen, at time 0.
fn ready_host(spec: &RunSpec, seats: &[u32]) -> HostSession {
    let mut h = new_host(spec, seats, Duration::ZERO).unwrap();
    let fp = Some(h.fingerprint().clone());
    h.handle_token(Duration::ZERO, Peer::Coordinator, fp.clone(), true);
    for j in h.remote_neighbours() {
        h.handle_token(Duration::ZERO, host(j), fp.clone(), true);
    }
    h
}

fn exits(c: &[HostCommand]) -> Vec<&HostExit> {
    c.iter()
        .filter_map(|c| match c {
            HostCommand::Exit(e) => Some(e),
            _ => None,
        })
        .collect()
}

#[test]
fn a_seat_is_ready_once_the_coordinator_and_its_outside_neighbours_are_seen() {
    let spec = spec();
    let mut h = new_host(&spec, &[0], Duration::ZERO).unwrap();
    assert_eq!(h.remote_neighbours(), [1, 4].into());
    let fp = Some(h.fingerprint().clone());
    h.handle_token(S, host(1), fp.clone(), true);
    h.handle_token(S, Peer::Coordinator, fp.clone(), true);
    assert!(drain(&mut h).is_empty(), "not ready without player 4");
    // A late neighbour: ready the moment it shows up.
    h.handle_token(30 * S, host(4), fp, true);
    assert_eq!(drain(&mut h), [HostCommand::DeclareReady]);
}

/// One token names a host's seats: it makes ready every seat with a
/// neighbour there, and the host declares its ready token once, when its
/// last seat is; the token gone is the loss of exactly those neighbours.
#[test]
fn a_hosts_token_counts_for_every_seat_it_holds() {
    let spec = spec();
    let mut h = new_host(&spec, &[0, 2], Duration::ZERO).unwrap();
    assert_eq!(h.remote_neighbours(), [1, 3, 4].into());
    let fp = Some(h.fingerprint().clone());
    h.handle_token(S, Peer::Coordinator, fp.clone(), true);
    let other = Peer::Host {
        id: PlayerId(1),
        seats: vec![PlayerId(1), PlayerId(3)],
    };
    h.handle_token(S, other.clone(), fp.clone(), true);
    assert!(drain(&mut h).is_empty(), "seat 0 has not seen player 4");
    h.handle_token(S, host(4), fp.clone(), true);
    assert_eq!(drain(&mut h), [HostCommand::DeclareReady]);
    assert_eq!(other.to_string(), "the host of players 1,3");
    assert_eq!(host(4).to_string(), "player 4");
}

#[test]
fn a_host_of_every_player_needs_only_the_coordinator_and_publishes_no_iterate() {
    let spec = spec();
    let mut h = ready_host(&spec, &[0, 1, 2, 3, 4]);
    assert!(h.remote_neighbours().is_empty());
    assert_eq!(drain(&mut h), [HostCommand::DeclareReady]);
    h.handle_message(S, Inbound::Tick { k: 0, t: 0.0 });
    let sent = drain(&mut h);
    // One message for the five seats' reports.
    let reports: Vec<Vec<u32>> = sent
        .iter()
        .filter_map(|c| match c {
            HostCommand::Report(items) => Some(items.iter().map(|r| r.player().0).collect()),
            _ => None,
        })
        .collect();
    assert_eq!(reports, [[0, 1, 2, 3, 4]], "{sent:?}");
    assert!(!sent.iter().any(|c| matches!(
        c,
        HostCommand::Publish {
            msg: Outbound::Iterate { .. },
            ..
        }
    )));
}

/// A repeat that names one player reaches that seat alone: of a host
/// of every player that has reported tick 0, only player 2 sends its
/// report again.
#[test]
fn a_tick_to_one_player_is_answered_by_that_seat_alone() {
    let spec = spec();
    let mut h = ready_host(&spec, &[0, 1, 2, 3, 4]);
    drain(&mut h);
    h.handle_message(S, Inbound::Tick { k: 0, t: 0.0 });
    drain(&mut h);
    h.handle_message(
        S,
        Inbound::TickTo {
            players: vec![PlayerId(2)],
            k: 0,
            t: 0.0,
        },
    );
    let sent = drain(&mut h);
    let from: Vec<u32> = sent
        .iter()
        .flat_map(|c| match c {
            HostCommand::Publish { from, .. } => vec![from.0],
            HostCommand::Report(items) => items.iter().map(|r| r.player().0).collect(),
            _ => Vec::new(),
        })
        .collect();
    assert!(!from.is_empty(), "{sent:?}");
    assert!(from.iter().all(|&f| f == 2), "{sent:?}");
    assert!(sent.iter().any(|c| matches!(
        c,
        HostCommand::Report(items) if matches!(items[..], [SeatReport::Estimate { k: 0, .. }])
    )));
}

#[test]
fn another_fingerprint_refuses_the_run_after_the_grace_naming_both() {
    let spec = spec();
    let mut other = Settings::paper();
    other.ticks = 3;
    other.policy.on_player_loss = crate::policy::OnLoss::Continue;
    let theirs = Fingerprint::of(&other);
    let mut h = new_host(&spec, &[2], Duration::ZERO).unwrap();
    h.handle_token(S, host(3), Some(theirs.clone()), true);
    // Nothing is taken in while the refusal waits out its grace.
    h.handle_token(S, Peer::Coordinator, Some(h.fingerprint().clone()), true);
    h.handle_timeout(S + MISMATCH_GRACE - Duration::from_millis(1));
    assert!(drain(&mut h).is_empty());
    assert_eq!(h.poll_timeout(), Some(S + MISMATCH_GRACE));
    h.handle_timeout(S + MISMATCH_GRACE);
    let c = drain(&mut h);
    assert_eq!(
        exits(&c),
        [&HostExit::Mismatch {
            player: PlayerId(2),
            peer: host(3),
            theirs: Some(theirs.clone()),
        }]
    );
    // Refused by name (the step deadline follows from the policy).
    assert_eq!(
        h.fingerprint().differing(&theirs),
        ["on_player_loss", "step_deadline"]
    );
    assert!(h.is_over());
}

#[test]
fn an_unreadable_fingerprint_is_refused_too() {
    let spec = spec();
    let mut h = new_host(&spec, &[2], Duration::ZERO).unwrap();
    h.handle_token(S, Peer::Coordinator, None, true);
    h.handle_timeout(S + MISMATCH_GRACE);
    assert!(matches!(
        exits(&drain(&mut h))[..],
        [HostExit::Mismatch {
            peer: Peer::Coordinator,
            theirs: None,
            ..
        }]
    ));
}

#[test]
fn start_up_times_out_naming_what_was_missing() {
    let spec = spec();
    let startup = spec.settings.policy.startup();
    let mut h = new_host(&spec, &[0], Duration::ZERO).unwrap();
    h.handle_token(S, host(4), Some(h.fingerprint().clone()), true);
    assert_eq!(h.poll_timeout(), Some(startup));
    h.handle_timeout(startup - Duration::from_millis(1));
    assert!(drain(&mut h).is_empty(), "not yet at the timeout");
    h.handle_timeout(startup);
    assert_eq!(
        exits(&drain(&mut h)),
        [&HostExit::StartupTimeout {
            player: PlayerId(0),
            after: startup,
            coordinator_seen: false,
            missing: vec![1],
        }]
    );
}

#[test]
fn a_ready_player_that_hears_nothing_gives_up_after_the_idle_timeout() {
    let spec = spec();
    let idle = spec.settings.policy.idle();
    let mut h = ready_host(&spec, &[0, 1, 2, 3, 4]);
    h.handle_message(S, Inbound::Tick { k: 0, t: 0.0 });
    drain(&mut h);
    assert_eq!(h.poll_timeout(), Some(S + idle));
    h.handle_timeout(S + idle + S);
    assert_eq!(
        exits(&drain(&mut h)),
        [&HostExit::Idle {
            player: PlayerId(0),
            after: idle,
            tick: Some(1),
        }]
    );
}

/// Runs the host of every player through the run's ticks; returns when
/// it was at the last report.
fn finish(h: &mut HostSession, spec: &RunSpec) -> Duration {
    let mut now = Duration::ZERO;
    for k in 0..=spec.settings.ticks {
        now += S;
        let t = k as f64 * spec.settings.h;
        h.handle_message(now, Inbound::Tick { k, t });
        drain(h);
    }
    now
}

#[test]
fn the_coordinators_stop_ends_the_host_well_and_so_does_lingering_without_one() {
    let spec = spec();
    let mut h = ready_host(&spec, &[0, 1, 2, 3, 4]);
    let end = finish(&mut h, &spec);
    let k = spec.settings.ticks;
    let stop = |ok| Inbound::Stop {
        k,
        ok,
        reason: String::new(),
    };
    h.handle_message(end, stop(true));
    assert_eq!(exits(&drain(&mut h)), [&HostExit::Done]);
    let out = h.outcomes();
    assert!(out.iter().all(|o| o.last_tick == Some(k) && !o.mid_tick));

    let mut h = ready_host(&spec, &[0, 1, 2, 3, 4]);
    let end = finish(&mut h, &spec);
    assert_eq!(h.poll_timeout(), Some(end + LINGER));
    h.handle_timeout(end + LINGER - Duration::from_millis(1));
    assert!(exits(&drain(&mut h)).is_empty());
    h.handle_timeout(end + LINGER);
    assert_eq!(exits(&drain(&mut h)), [&HostExit::Done]);

    let mut h = ready_host(&spec, &[0, 1, 2, 3, 4]);
    let end = finish(&mut h, &spec);
    h.handle_message(
        end,
        Inbound::Stop {
            k,
            ok: false,
            reason: "because".into(),
        },
    );
    assert_eq!(
        exits(&drain(&mut h)),
        [&HostExit::Left {
            player: PlayerId(0),
            why: Leave::Aborted {
                reason: "because".into()
            },
        }]
    );
}

#[test]
fn a_message_the_driver_dropped_counts_at_the_seats_its_route_concerns() {
    let spec = spec();
    let mut h = ready_host(&spec, &[0, 2]);
    h.handle_dropped(Route::Iterate(PlayerId(1)), DropReason::Undecodable);
    h.handle_dropped(Route::Iterate(PlayerId(4)), DropReason::Undecodable);
    h.handle_dropped(Route::Tick, DropReason::WrongRun);
    h.handle_message(
        S,
        Inbound::Iterate {
            from: PlayerId(1),
            sender: 3,
            k: 0,
            s: 0,
            x: vec![0.0; spec.iterate_len()],
        },
    );
    let out = h.outcomes();
    // Player 1 neighbours both seats; player 4 only seat 0.
    assert_eq!(out[0].drops.get(DropReason::Undecodable), 2);
    assert_eq!(out[1].drops.get(DropReason::Undecodable), 1);
    assert_eq!(out[0].drops.get(DropReason::WrongRun), 1);
    assert_eq!(out[1].drops.get(DropReason::SpoofedSender), 1);
}

#[test]
fn bad_seats_are_refused() {
    let spec = spec();
    assert!(matches!(
        new_host(&spec, &[1, 1], Duration::ZERO),
        Err(SeatsError::NotDistinct(_))
    ));
    assert!(matches!(
        HostSession::new(Vec::new(), Duration::ZERO),
        Err(SeatsError::NotDistinct(_))
    ));
    assert_eq!(
        spec.player_spec(PlayerId(5)).unwrap_err().to_string(),
        format!(
            "invalid `id`: must be in 0..{}, got 5",
            spec.settings().players
        )
    );
    let mut other = Settings::paper();
    other.ticks = 4;
    let other = other.validate().unwrap();
    let mixed = vec![
        spec.player_spec(PlayerId(0)).unwrap(),
        other.player_spec(PlayerId(1)).unwrap(),
    ];
    assert_eq!(
        HostSession::new(mixed, Duration::ZERO).unwrap_err(),
        SeatsError::OtherSettings(PlayerId(0), PlayerId(1))
    );
}

/// The seats' reports of a tick in one `Report`.
fn reports(sent: &[HostCommand]) -> Vec<Vec<u32>> {
    sent.iter()
        .filter_map(|c| match c {
            HostCommand::Report(items) => Some(items.iter().map(|r| r.player().0).collect()),
            _ => None,
        })
        .collect()
}

/// Readers of live inputs take their ticks one message each: a seat
/// whose copy has not come yet holds the others' reports, so a host of
/// readers still sends one report a tick (each had gone alone, one
/// message per seat, and a host of 200 readers ticked 50 times slower).
#[test]
fn a_host_of_readers_of_live_inputs_sends_its_seats_reports_of_a_tick_in_one_message() {
    let text = "players = 3\n\
        [[input]]\nname = \"s\"\nplayers = [0, 1, 2]\n\
        [[cost]]\nplayer = 0\nJ = \"0.5*(x0 - s)^2\"\n\
        [[cost]]\nplayer = 1\nJ = \"0.5*(x1 - s)^2 + 0.1*x1*x0\"\n\
        [[cost]]\nplayer = 2\nJ = \"0.5*(x2 - s)^2\"\n";
    let game = crate::games::file::FileGame::parse("g.toml", text)
        .unwrap()
        .with_live_inputs()
        .unwrap();
    let mut s = Settings::paper();
    s.ticks = 3;
    s.players = 3;
    let spec = s.validate_with(std::sync::Arc::new(game)).unwrap();
    let mut h = ready_host(&spec, &[0, 1, 2]);
    assert_eq!(drain(&mut h), [HostCommand::DeclareReady]);
    assert_eq!(h.live_seats().count(), 3);
    for k in 0..2 {
        let t = k as f64 * spec.settings().h;
        let mut sent = Vec::new();
        for i in 0..3 {
            let copy = Inbound::TickInputs {
                player: PlayerId(i),
                k,
                t,
                inputs: vec![1.0],
            };
            h.handle_message(S, copy);
            let now = drain(&mut h);
            if i < 2 {
                assert_eq!(reports(&now), Vec::<Vec<u32>>::new(), "tick {k}, copy {i}");
            }
            sent.extend(now);
        }
        assert_eq!(reports(&sent), [[0, 1, 2]], "tick {k}: {sent:?}");
    }
}
