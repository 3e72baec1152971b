//! Repeats (docs/protocol.md, "Repeats"): a lockstep run that loses a
//! tick, an iterate, a primed iterate or a report recovers when the
//! coordinator repeats the overdue tick, and its rows are the lossless
//! run's, bit for bit.

use std::collections::VecDeque;
use std::time::Duration;

use crate::{Coordinator, Player, PlayerId, Rejected, Row, Settings, Transmit};

#[derive(Clone, Debug, PartialEq)]
enum Msg {
    Tick {
        to: usize,
        k: u64,
        t: f64,
    },
    Iterate {
        from: usize,
        to: usize,
        k: u64,
        s: u32,
        x: Vec<f64>,
    },
    Report {
        from: usize,
        k: u64,
        x: Vec<f64>,
    },
}

/// A lockstep run of `ticks` ticks whose network loses every message
/// `lose` picks (each at most once: a repeat of it gets through), with
/// a clock that moves 100 ms whenever nothing is in flight. Returns the
/// rows and the coordinator.
fn run(ticks: u64, lose: impl FnMut(&Msg) -> bool) -> (Vec<Row>, Coordinator) {
    let (rows, c, _) = run_asking(ticks, lose);
    (rows, c)
}

/// As [`run`], also returning who each repeat went to.
fn run_asking(
    ticks: u64,
    mut lose: impl FnMut(&Msg) -> bool,
) -> (Vec<Row>, Coordinator, Vec<Vec<usize>>) {
    let mut s = Settings::paper();
    s.ticks = ticks;
    s.tau = 3;
    s.q = 2;
    let spec = s.validate().unwrap();
    let n = spec.settings.players;
    let mut players: Vec<Player> = (0..n)
        .map(|i| spec.player(PlayerId(i as u32)).resending())
        .collect();
    let neighbours: Vec<Vec<usize>> = players
        .iter()
        .map(|p| p.neighbours().map(|j| j.index()).collect())
        .collect();
    let mut c = spec
        .coordinator()
        .unwrap()
        .with_repeats(Some(Duration::from_secs(1)));
    let mut clock = Duration::ZERO;
    let mut queue = VecDeque::new();
    let mut lost = Vec::new();
    let mut repeats: Vec<Vec<usize>> = Vec::new();
    let t = c.start(clock).unwrap();
    queue.extend((0..n).map(|to| Msg::Tick { to, k: t.k, t: t.t }));
    let mut rows = Vec::new();
    loop {
        let Some(m) = queue.pop_front() else {
            clock += Duration::from_millis(100);
            assert!(
                clock < Duration::from_secs(60),
                "stalled at {:?}",
                c.current()
            );
            if let Some(r) = c.poll_repeat(clock) {
                // Only to the players the coordinator asks.
                let t = r.tick;
                repeats.push(r.to.iter().map(|i| i.index()).collect());
                queue.extend(r.to.iter().map(|i| Msg::Tick {
                    to: i.index(),
                    k: t.k,
                    t: t.t,
                }));
            }
            continue;
        };
        if !lost.contains(&m) && lose(&m) {
            lost.push(m);
            continue;
        }
        let mut row = None;
        let p = match &m {
            Msg::Tick { to, k, t } => {
                // A repeat can arrive after its tick is complete: stale.
                match players[*to].handle_tick(*k, *t) {
                    Ok(()) | Err(Rejected::Stale { .. }) => {}
                    Err(e) => panic!("{e}"),
                }
                *to
            }
            Msg::Iterate { from, to, k, s, x } => {
                // So can a repeated iterate after its step.
                match players[*to].handle_iterate(PlayerId(*from as u32), *k, *s, x) {
                    Ok(()) | Err(Rejected::Stale { .. } | Rejected::Repeat { .. }) => {}
                    Err(e) => panic!("{e}"),
                }
                *to
            }
            Msg::Report { from, k, x } => {
                match c.handle_report(PlayerId(*from as u32), *k, x) {
                    Ok(r) => row = r,
                    Err(Rejected::Repeat { .. }) => {}
                    Err(e) => panic!("{e}"),
                }
                *from
            }
        };
        while let Some(out) = players[p].poll_transmit() {
            match out {
                Transmit::Iterate { k, s, x } => {
                    for &to in &neighbours[p] {
                        queue.push_back(Msg::Iterate {
                            from: p,
                            to,
                            k,
                            s,
                            x: x.to_vec(),
                        });
                    }
                }
                Transmit::Report { k, x } => queue.push_back(Msg::Report {
                    from: p,
                    k,
                    x: x.to_vec(),
                }),
                Transmit::Diverged { .. } => panic!("diverged"),
            }
        }
        if let Some(r) = row {
            rows.push(r);
            match c.next_tick(clock).unwrap() {
                Some(t) => queue.extend((0..n).map(|to| Msg::Tick { to, k: t.k, t: t.t })),
                None => return (rows, c, repeats),
            }
        }
    }
}

/// Which messages a case loses.
type Lose = fn(&Msg) -> bool;

fn bits(rows: &[Row]) -> Vec<(u64, u64, u64)> {
    rows.iter()
        .map(|r| (r.k, r.tracking_error.to_bits(), r.consensus_error.to_bits()))
        .collect()
}

#[test]
fn a_lossless_run_repeats_nothing() {
    let (rows, c) = run(12, |_| false);
    assert_eq!(rows.len(), 13);
    assert_eq!(c.repeated_ticks(), 0);
}

#[test]
fn every_kind_of_lost_message_is_repeated_and_the_rows_are_the_lossless_ones() {
    let (want, _) = run(12, |_| false);
    let cases: [(&str, Lose); 6] = [
        ("tick 0 to player 4", |m| {
            matches!(m, Msg::Tick { to: 4, k: 0, .. })
        }),
        ("report of tick 0", |m| {
            matches!(m, Msg::Report { from: 2, k: 0, .. })
        }),
        ("tick 5 to player 1", |m| {
            matches!(m, Msg::Tick { to: 1, k: 5, .. })
        }),
        ("a primed iterate", |m| {
            matches!(
                m,
                Msg::Iterate {
                    from: 3,
                    to: 2,
                    k: 4,
                    s: 0,
                    ..
                }
            )
        }),
        ("an iterate mid-tick", |m| {
            matches!(
                m,
                Msg::Iterate {
                    from: 0,
                    to: 1,
                    k: 7,
                    s: 1,
                    ..
                }
            )
        }),
        ("a report mid-run", |m| {
            matches!(m, Msg::Report { from: 0, k: 9, .. })
        }),
    ];
    for (what, lose) in cases {
        let (rows, c) = run(12, lose);
        assert_eq!(bits(&rows), bits(&want), "{what}");
        assert!(c.repeated_ticks() >= 1, "{what}");
    }
}

#[test]
fn a_repeat_is_answered_with_the_report_and_the_two_latest_iterates() {
    let mut s = Settings::paper();
    s.tau = 2;
    let spec = s.validate().unwrap();
    let mut p = spec.player(PlayerId(0)).resending();
    p.handle_tick(0, 0.0).unwrap();
    let mut first = Vec::new();
    while let Some(t) = p.poll_transmit() {
        first.push(format!("{t:?}"));
    }
    // The report of tick 0, then tick 1's primed iterate.
    assert_eq!(first.len(), 2, "{first:?}");
    p.handle_tick(0, 0.0).unwrap();
    let mut again = Vec::new();
    while let Some(t) = p.poll_transmit() {
        again.push(format!("{t:?}"));
    }
    assert_eq!(again, first, "only one iterate was ever sent");
    assert_eq!(p.repeats_asked(), 1);
    // Without resending, a tick already handled is stale, as before.
    let mut q = spec.player(PlayerId(0));
    q.handle_tick(0, 0.0).unwrap();
    while q.poll_transmit().is_some() {}
    assert_eq!(q.handle_tick(0, 0.0), Err(Rejected::Stale { k: 0, s: 0 }));
}

#[test]
fn a_tick_is_repeated_after_ever_longer_waits_and_not_once_its_reports_are_in() {
    let spec = Settings::paper().validate().unwrap();
    let mut c = spec
        .coordinator()
        .unwrap()
        .with_repeats(Some(Duration::from_secs(1)));
    let s = Duration::from_secs;
    c.start(s(10)).unwrap();
    let repeats: Vec<u64> = (10..40)
        .filter(|&t| c.poll_repeat(s(t)).is_some())
        .collect();
    // 1 s after the tick, then 2, 4, 8 and 16 s after the repeat before.
    assert_eq!(repeats, vec![11, 13, 17, 25]);
    assert_eq!(c.repeated_ticks(), 4);
    for i in spec.ids() {
        let x = spec.player(i).estimate().to_vec();
        c.handle_report(i, 0, &x).unwrap();
    }
    assert_eq!(c.poll_repeat(s(1000)), None, "every report is in");
    // The next tick starts from the first wait again.
    c.next_tick(s(1000)).unwrap();
    assert_eq!(c.poll_repeat(s(1000) + Duration::from_millis(999)), None);
    assert!(c.poll_repeat(s(1001)).is_some());
}

/// A repeat asks only the players whose report is missing and their
/// neighbours: on a ring of 5 that lost one report (player 0's, at tick
/// 9), players 4, 0 and 1, not 2 and 3. (A lost iterate stalls its
/// receiver, then its neighbours in turn, so that every report is soon
/// missing and all are asked; the rows are the lossless run's either
/// way, above.)
#[test]
fn a_repeat_goes_only_to_the_players_missing_and_their_neighbours() {
    let (_, _, asked) = run_asking(12, |m| matches!(m, Msg::Report { from: 0, k: 9, .. }));
    assert!(!asked.is_empty());
    for to in &asked {
        assert_eq!(to, &vec![0, 1, 4], "{asked:?}");
    }
}

proptest::proptest! {
    /// On any connected graph and any set of missing reports, the players
    /// asked are exactly the missing ones and their neighbours, in id
    /// order; with every report in, there is no repeat.
    #[test]
    fn the_players_asked_are_the_missing_and_their_neighbours(
        players in 2usize..12,
        extra in proptest::collection::vec((0usize..12, 0usize..12), 0..20),
        reported in proptest::collection::vec(proptest::bool::ANY, 12),
    ) {
        let mut edges: Vec<String> = (1..players).map(|i| format!("{}-{i}", i - 1)).collect();
        for (a, b) in extra {
            let (a, b) = (a % players, b % players);
            if a != b {
                edges.push(format!("{}-{}", a.min(b), a.max(b)));
            }
        }
        edges.sort();
        edges.dedup();
        let mut s = Settings::paper();
        s.scenario = crate::games::ScenarioKind::Quadratic;
        s.dim = 1;
        s.players = players;
        s.graph = crate::graph::GraphKind::parse(&format!("edges:{}", edges.join(","))).unwrap();
        let spec = s.validate().unwrap();
        let mut c = spec.coordinator().unwrap().with_repeats(Some(Duration::from_secs(1)));
        c.start(Duration::ZERO).unwrap();
        let mut want = std::collections::BTreeSet::new();
        for i in spec.ids() {
            if reported[i.index()] {
                let x = spec.player(i).estimate().to_vec();
                let _ = c.handle_report(i, 0, &x).unwrap();
            } else {
                want.insert(i);
                want.extend(spec.graph().neighbours(i).iter().map(|&(j, _)| j));
            }
        }
        match c.poll_repeat(Duration::from_secs(2)) {
            None => proptest::prop_assert!(want.is_empty()),
            Some(r) => proptest::prop_assert_eq!(r.to, want.into_iter().collect::<Vec<_>>()),
        }
    }
}

/// On a machine where every tick takes 2 s, a tick is first repeated
/// after four of them (8 s), not after `repeat_after` (1 s): merely slow
/// ticks are left alone; ticks of a few milliseconds are repeated after
/// 1 s as before.
#[test]
fn the_first_repeat_waits_for_a_few_typical_ticks() {
    let spec = Settings::paper().validate().unwrap();
    let report_all = |c: &mut Coordinator, k: u64| {
        for i in spec.ids() {
            let x = spec.player(i).estimate().to_vec();
            c.handle_report(i, k, &x).unwrap();
        }
    };
    for (tick, first) in [(2000, 8000), (3, 1000)] {
        let ms = Duration::from_millis;
        let mut c = spec.coordinator().unwrap().with_repeats(Some(ms(1000)));
        let mut now = Duration::ZERO;
        c.start(now).unwrap();
        for k in 0..20 {
            report_all(&mut c, k);
            now += ms(tick);
            c.next_tick(now).unwrap().unwrap();
        }
        let at = (1..20_000u64)
            .map(|d| now + ms(d))
            .find(|&t| c.poll_repeat(t).is_some())
            .unwrap();
        assert_eq!(at - now, ms(first), "ticks of {tick} ms");
    }
}
