use super::*;
use crate::games::file::FileGame;
use crate::policy::OnLoss;
use crate::settings::Settings;

const S: Duration = Duration::from_secs(1);

fn spec_of(s: Settings) -> RunSpec {
    s.validate().unwrap()
}

fn settings(ticks: u64) -> Settings {
    let mut s = Settings::paper();
    s.ticks = ticks;
    s
}

fn drain(c: &mut CoordinatorSession) -> Vec<CoordinatorCommand> {
    std::iter::from_fn(|| c.poll_command()).collect()
}

fn one(i: u32) -> [PlayerId; 1] {
    [PlayerId(i)]
}

/// Every player of `c` ready, each a host of one, at `now`.
fn seat_all(c: &mut CoordinatorSession, now: Duration) {
    let fp = Some(c.fingerprint().clone());
    for i in 0..c.players() as u32 {
        c.handle_token(
            now,
            PlayerToken::Ready,
            (PlayerId(i), &one(i)),
            fp.clone(),
            true,
        );
    }
}

/// Player `i`'s report of tick `k`, in the single form.
fn report(c: &mut CoordinatorSession, now: Duration, i: u32, k: u64, len: usize) {
    let item = Reported::Seat(SeatReport::Estimate {
        player: PlayerId(i),
        k,
        x: vec![0.0; len],
        dropped: Drops::default(),
    });
    c.handle_report(now, (PlayerId(i), i), HostReport::Single(item));
}

fn ticks(c: &[CoordinatorCommand]) -> Vec<(u64, Option<Duration>)> {
    c.iter()
        .filter_map(|c| match c {
            CoordinatorCommand::Tick { tick, at, .. } => Some((tick.k, *at)),
            _ => None,
        })
        .collect()
}

fn finish(c: &[CoordinatorCommand]) -> Option<&Ending> {
    c.iter().find_map(|c| match c {
        CoordinatorCommand::Finish { ending, .. } => Some(ending),
        _ => None,
    })
}

#[test]
fn tick_0_goes_out_once_every_player_is_ready_and_each_complete_tick_is_a_row() {
    let spec = spec_of(settings(2));
    let len = spec.state_len();
    let mut c = CoordinatorSession::new(&spec, false, Duration::ZERO).unwrap();
    let fp = Some(c.fingerprint().clone());
    for i in 0..4 {
        c.handle_token(
            S,
            PlayerToken::Ready,
            (PlayerId(i), &one(i)),
            fp.clone(),
            true,
        );
    }
    assert!(drain(&mut c).is_empty(), "player 4 is not ready");
    c.handle_token(S, PlayerToken::Ready, (PlayerId(4), &one(4)), fp, true);
    let out = drain(&mut c);
    assert_eq!(
        out[0],
        CoordinatorCommand::Notice(CoordinatorNotice::AllReady)
    );
    assert_eq!(ticks(&out), [(0, None)]);
    assert_eq!(c.started_at(), Some(S));
    for k in 0..=2 {
        for i in 0..5 {
            report(&mut c, 2 * S, i, k, len);
        }
        let out = drain(&mut c);
        assert!(matches!(out[0], CoordinatorCommand::Completed { k: j, .. } if j == k));
        let CoordinatorCommand::Row { row, snapshot } = &out[1] else {
            panic!("{out:?}");
        };
        assert_eq!(row.k, k);
        // Tick 0's snapshot is kept for a watcher that comes later.
        assert_eq!(snapshot.is_some(), k == 0);
        match k {
            2 => assert_eq!(finish(&out), Some(&Ending::Complete)),
            _ => assert_eq!(ticks(&out), [(k + 1, None)]),
        }
    }
    assert_eq!(c.completed(), 3);
    assert!(c.is_over());
    assert_eq!(c.status().rows, 3);
}

#[test]
fn a_token_with_other_settings_refuses_the_run_and_a_foreign_report_is_a_drop() {
    let spec = spec_of(settings(2));
    let mut other = settings(2);
    other.policy.on_player_loss = OnLoss::Continue;
    let theirs = Some(Fingerprint::of_spec(&spec_of(other)));
    let mut c = CoordinatorSession::new(&spec, false, Duration::ZERO).unwrap();
    let fp = Some(c.fingerprint().clone());
    c.handle_token(S, PlayerToken::Alive, (PlayerId(1), &one(1)), fp, true);
    // Host 1 holds player 1: it may not report player 2, nor be host 3.
    let item = Reported::Seat(SeatReport::Diverged {
        player: PlayerId(2),
        k: 0,
        s: 0,
    });
    c.handle_report(S, (PlayerId(1), 1), HostReport::Several(vec![item.clone()]));
    c.handle_report(S, (PlayerId(1), 3), HostReport::Several(vec![item]));
    assert_eq!(c.drops().total(), 2);
    c.handle_token(
        S,
        PlayerToken::Alive,
        (PlayerId(2), &one(2)),
        theirs.clone(),
        true,
    );
    let out = drain(&mut c);
    assert_eq!(
        finish(&out),
        Some(&Ending::Refused {
            player: PlayerId(2),
            theirs
        })
    );
    // Over: nothing more is counted.
    c.handle_dropped(DropReason::UnexpectedKey);
    assert_eq!(c.drops().total(), 2);
}

#[test]
fn real_time_ticks_carry_their_instants_and_a_late_one_is_a_missed_deadline() {
    let mut s = settings(3);
    s.policy.realtime = true;
    let spec = spec_of(s);
    let h = Duration::from_secs_f64(spec.settings().h);
    let len = spec.state_len();
    let mut c = CoordinatorSession::new(&spec, false, Duration::ZERO).unwrap();
    seat_all(&mut c, S);
    assert_eq!(ticks(&drain(&mut c)), [(0, Some(S))]);
    for i in 0..5 {
        report(&mut c, S, i, 0, len);
    }
    assert_eq!(ticks(&drain(&mut c)), [(1, Some(S + h))]);
    // Tick 1 completes after tick 2's instant.
    for i in 0..5 {
        report(&mut c, S + 3 * h, i, 1, len);
    }
    assert_eq!(ticks(&drain(&mut c)), [(2, Some(S + 2 * h))]);
    assert_eq!(c.missed_deadlines(), [1]);
}

#[test]
fn an_overdue_tick_is_repeated_and_a_loss_aborts_a_lockstep_run() {
    let spec = spec_of(settings(5));
    let len = spec.state_len();
    let mut c = CoordinatorSession::new(&spec, false, Duration::ZERO).unwrap();
    seat_all(&mut c, Duration::ZERO);
    drain(&mut c);
    for i in [0, 1, 2, 3] {
        report(&mut c, Duration::ZERO, i, 0, len);
    }
    let at = c.poll_timeout().unwrap();
    assert_eq!(at, spec.settings().policy.repeat());
    c.handle_timeout(at);
    let out = drain(&mut c);
    let Some(CoordinatorCommand::Repeat { tick, plain, .. }) = out.get(1) else {
        panic!("{out:?}");
    };
    assert_eq!(tick.k, 0);
    // Player 4 and its neighbours, which can answer for it.
    assert!(plain.contains(&PlayerId(4)) && plain.len() < 5, "{plain:?}");
    assert_eq!(c.referee().repeated_ticks(), 1);
    c.handle_token(at, PlayerToken::Ready, (PlayerId(4), &one(4)), None, false);
    let out = drain(&mut c);
    assert!(
        matches!(
            finish(&out),
            Some(Ending::Failed(CoordinatorError::PlayerLost {
                player: PlayerId(4),
                k: 0
            }))
        ),
        "{out:?}"
    );
    assert_eq!(c.stop_tick(), 0);
}

#[test]
fn nobody_ready_in_time_times_the_start_up_out() {
    let spec = spec_of(settings(5));
    let mut c = CoordinatorSession::new(&spec, false, Duration::ZERO).unwrap();
    let after = spec.settings().policy.startup();
    assert_eq!(c.poll_timeout(), Some(after));
    c.handle_timeout(after);
    assert_eq!(
        finish(&drain(&mut c)),
        Some(&Ending::Startup {
            after,
            missing: vec![0, 1, 2, 3, 4]
        })
    );
}

/// Only the players an input lists receive it: the session sends its
/// values with their ticks and to no one else, and a player that reads
/// none takes the plain tick. The latest value published is what the
/// next tick uses.
#[test]
fn only_the_players_an_input_lists_are_sent_its_values() {
    let text = "players = 3\n\
        [[input]]\nname = \"s\"\nplayers = [0, 2]\n\
        [[input]]\nname = \"u\"\nplayers = [2]\ndefault = \"t\"\n\
        [[cost]]\nplayer = 0\nJ = \"0.5*(x0 - s)^2\"\n\
        [[cost]]\nplayer = 1\nJ = \"0.5*x1^2\"\n\
        [[cost]]\nplayer = 2\nJ = \"0.5*(x2 - s - u)^2\"\n";
    let game = FileGame::parse("g.toml", text)
        .unwrap()
        .with_live_inputs()
        .unwrap();
    let live = LiveValues::of(&game).unwrap();
    assert_eq!(live.names, ["s", "u"]);
    assert_eq!(
        live.readers,
        vec![(PlayerId(0), vec![0]), (PlayerId(2), vec![0, 1])]
    );
    assert!(game.inputs_of(PlayerId(1)).is_empty());
    // A recording is no live input: nothing is sent with the ticks.
    let recorded = FileGame::parse("g.toml", text).unwrap();
    assert!(LiveValues::of(&recorded).is_none());
    // Values set for an instant are what every reader of it gets; an
    // input without one has its default there.
    game.set_input_values(0.5, &[3.0, f64::NAN]);
    let mut v = [0.0; 2];
    game.input_values(0.5, &mut v);
    assert_eq!(v, [3.0, 0.5]);
}

#[test]
fn a_published_input_reaches_its_readers_with_tick_0() {
    let text = "players = 2\n\
        [[input]]\nname = \"s\"\nplayers = [1]\n\
        [[cost]]\nplayer = 0\nJ = \"0.5*x0^2\"\n\
        [[cost]]\nplayer = 1\nJ = \"0.5*(x1 - s)^2\"\n";
    let game = FileGame::parse("g.toml", text)
        .unwrap()
        .with_live_inputs()
        .unwrap();
    let mut s = settings(2);
    s.players = 2;
    let spec = s.validate_with(std::sync::Arc::new(game)).unwrap();
    let mut c = CoordinatorSession::new(&spec, false, Duration::ZERO).unwrap();
    c.handle_input("s", Some(4.0));
    c.handle_input("s", None);
    c.handle_input("nothing", Some(1.0));
    assert_eq!(c.drops().total(), 2);
    seat_all(&mut c, S);
    let out = drain(&mut c);
    let Some(CoordinatorCommand::Tick { inputs, .. }) = out.get(1) else {
        panic!("{out:?}");
    };
    assert_eq!(inputs, &[(PlayerId(1), vec![4.0])]);
}
