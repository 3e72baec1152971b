//! The player state machine's tests.

use super::*;
use crate::drops::DropReason;
use crate::game::PlayerCost;
use crate::predictor::{Hold, QStep, RoundInput};

/// The paper's rule over `cost`, with `c`'s steps.
fn consensus(
    id: PlayerId,
    shape: Shape,
    cost: Box<dyn PlayerCost>,
    c: Correction,
) -> Box<dyn CorrectionRule> {
    Box::new(rules::consensus::Consensus::new(
        id, shape, cost, c.alpha, c.eps,
    ))
}

/// `grad_i J_i = x_i - c` for a scalar strategy: a cost whose
/// hand-computed correction is easy to check.
#[derive(Debug)]
struct Pull(usize, f64);
impl PlayerCost for Pull {
    fn partial_gradient(&self, _t: f64, x: &[f64], out: &mut [f64]) {
        out[0] = x[self.0] - self.1;
    }
}

fn two_players(tau: u32) -> (Player, Player) {
    let shape = Shape { players: 2, dim: 1 };
    let c = Correction {
        alpha: 0.25,
        eps: 0.5,
        tau,
    };
    let p0 = Player::new(
        PlayerId(0),
        shape,
        consensus(PlayerId(0), shape, Box::new(Pull(0, 10.0)), c),
        &[(PlayerId(1), 2.0)],
        c,
        Box::new(Hold),
        &[1.0, 2.0],
    );
    let p1 = Player::new(
        PlayerId(1),
        shape,
        consensus(PlayerId(1), shape, Box::new(Pull(1, -4.0)), c),
        &[(PlayerId(0), 2.0)],
        c,
        Box::new(Hold),
        &[3.0, 5.0],
    );
    (p0, p1)
}

const SECOND: Duration = Duration::from_secs(1);

#[test]
fn a_lockstep_player_waits_for_a_lost_neighbour_and_never_times_out() {
    let (p0, _) = two_players(1);
    let mut p0 = p0.ending_at(5);
    p0.handle_tick(0, 0.0).unwrap();
    drain(&mut p0);
    p0.handle_tick(1, 0.1).unwrap();
    drain(&mut p0);
    p0.handle_peer_lost(PlayerId(1)).unwrap();
    p0.handle_timeout(Duration::ZERO);
    p0.handle_timeout(1000 * SECOND);
    assert_eq!(p0.poll_timeout(), None);
    assert_eq!(drain(&mut p0), vec![]);
    assert_eq!(p0.waiting_on(), Some((1, 0)));
    // Losing the coordinator mid-run loses the run.
    p0.handle_coordinator_lost();
    assert_eq!(
        p0.poll_event(),
        Some(PlayerEvent::NeighbourLost { j: PlayerId(1) })
    );
    assert_eq!(
        p0.poll_event(),
        Some(PlayerEvent::Leave(Leave::CoordinatorGone { tick: Some(1) }))
    );
    assert_eq!(p0.poll_event(), None);
}

#[test]
fn a_tolerant_player_cut_off_leaves_to_be_restarted_and_one_done_just_leaves() {
    let (p0, _) = two_players(1);
    let mut p0 = p0.ending_at(5).fault_tolerant(Some(SECOND));
    p0.handle_tick(0, 0.0).unwrap();
    drain(&mut p0);
    p0.handle_coordinator_lost();
    assert_eq!(
        p0.poll_event(),
        Some(PlayerEvent::Leave(Leave::CutOff { tick: Some(1) }))
    );
    let (p0, _) = two_players(1);
    let mut p0 = p0.ending_at(0).fault_tolerant(Some(SECOND));
    p0.handle_tick(0, 0.0).unwrap();
    drain(&mut p0);
    assert_eq!(p0.poll_event(), Some(PlayerEvent::Finished));
    p0.handle_coordinator_lost();
    assert_eq!(p0.poll_event(), Some(PlayerEvent::Leave(Leave::Done)));
    // An abort names its reason.
    let (p0, _) = two_players(1);
    let mut p0 = p0.ending_at(5);
    p0.handle_stop(0, false, "player 3 died").unwrap();
    assert_eq!(
        p0.poll_event(),
        Some(PlayerEvent::Leave(Leave::Aborted {
            reason: "player 3 died".into()
        }))
    );
}

fn record(t: Transmit<'_>) -> (char, u64, u32, Vec<f64>) {
    match t {
        Transmit::Iterate { k, s, x } => ('I', k, s, x.to_vec()),
        Transmit::Report { k, x } => ('R', k, 0, x.to_vec()),
        Transmit::Diverged { k, s } => ('D', k, s, vec![]),
    }
}

impl Player {
    /// Puts the player at tick `next` as a rejoin would, tolerant or not.
    fn rejoin_for_test(&mut self, next: u64) {
        let x = self.estimate().to_vec();
        self.restart_at(next, &x);
    }
}

/// What the player sends up to and including its next report, as a
/// driver that stops polling there (before the next tick's iterate).
fn until_report(p: &mut Player) -> Vec<(char, u64, u32, Vec<f64>)> {
    let mut out = Vec::new();
    while let Some(t) = p.poll_transmit() {
        let report = matches!(t, Transmit::Report { .. });
        out.push(record(t));
        if report {
            break;
        }
    }
    out
}

fn drain(p: &mut Player) -> Vec<(char, u64, u32, Vec<f64>)> {
    let mut out = Vec::new();
    while let Some(t) = p.poll_transmit() {
        out.push(record(t));
    }
    out
}

#[test]
fn tick_zero_reports_the_initial_estimate_and_primes_tick_one() {
    let (mut p0, _) = two_players(1);
    p0.handle_tick(0, 0.0).unwrap();
    assert_eq!(
        drain(&mut p0),
        vec![('R', 0, 0, vec![1.0, 2.0]), ('I', 1, 0, vec![1.0, 2.0])]
    );
    // A run of tick 0 only primes nothing.
    let (p0, _) = two_players(1);
    let mut p0 = p0.ending_at(0);
    p0.handle_tick(0, 0.0).unwrap();
    assert_eq!(drain(&mut p0), vec![('R', 0, 0, vec![1.0, 2.0])]);
}

#[test]
fn one_correction_step_matches_hand_computation() {
    let (mut p0, mut p1) = two_players(1);
    p0.handle_tick(0, 0.0).unwrap();
    p1.handle_tick(0, 0.0).unwrap();
    let m0 = drain(&mut p0);
    let m1 = drain(&mut p1);
    // Tick 1's step-0 iterate goes out right after the report of tick 0.
    assert_eq!(
        m1,
        vec![('R', 0, 0, vec![3.0, 5.0]), ('I', 1, 0, vec![3.0, 5.0])]
    );
    p0.handle_iterate(PlayerId(1), 1, 0, &m1[1].3).unwrap();
    p1.handle_iterate(PlayerId(0), 1, 0, &m0[1].3).unwrap();
    // Nothing moves before the tick: the gradient is taken at t_1.
    assert_eq!(drain(&mut p0), vec![]);
    p0.handle_tick(1, 0.1).unwrap();
    p1.handle_tick(1, 0.1).unwrap();
    // Player 0: x = [1, 2], neighbour [3, 5], a = 2, alpha = 0.25:
    // consensus x + 0.25 * 2 * ([3, 5] - [1, 2]) = [2, 3.5];
    // gradient on block 0: grad = 1 - 10 = -9, eps = 0.5 -> 2 + 4.5 = 6.5.
    // Then tick 2 is primed with the held estimate.
    assert_eq!(
        drain(&mut p0),
        vec![('R', 1, 0, vec![6.5, 3.5]), ('I', 2, 0, vec![6.5, 3.5])]
    );
    // Player 1: x = [3, 5] + 0.5 * ([1, 2] - [3, 5]) = [2, 3.5];
    // grad on block 1: 5 - (-4) = 9 -> 3.5 - 4.5 = -1.
    assert_eq!(drain(&mut p1)[0], ('R', 1, 0, vec![2.0, -1.0]));
    assert_eq!(p0.estimate(), &[6.5, 3.5]);
}

/// A predictor with two rounds: it shares its estimate, then each round
/// takes its neighbour's shared vector plus one; it predicts
/// `x + shared / 100`.
#[derive(Debug)]
struct Echo {
    v: Vec<f64>,
}

impl Predictor for Echo {
    fn memory(&self) -> usize {
        1
    }
    fn rounds(&self) -> u32 {
        2
    }
    fn shared(&self) -> &[f64] {
        &self.v
    }
    fn begin(&mut self, input: &RoundInput<'_>, _history: &History) {
        self.v.copy_from_slice(input.x);
    }
    fn round(&mut self, _input: &RoundInput<'_>, received: &Received<'_>) {
        let (j, _) = received.neighbours().next().unwrap();
        let y = received.get(j).unwrap();
        for (v, y) in self.v.iter_mut().zip(y) {
            *v = y + 1.0;
        }
    }
    fn predict(&self, history: &History, out: &mut [f64]) {
        for ((o, x), v) in out.iter_mut().zip(history.get(0).unwrap()).zip(&self.v) {
            *o = x + v / 100.0;
        }
    }
}

fn echo_pair() -> [Player; 2] {
    let shape = Shape { players: 2, dim: 1 };
    let c = Correction {
        alpha: 0.25,
        eps: 0.5,
        tau: 1,
    };
    let make = |i: u32, pull: f64, x0: [f64; 2]| {
        Player::new(
            PlayerId(i),
            shape,
            consensus(PlayerId(i), shape, Box::new(Pull(i as usize, pull)), c),
            &[(PlayerId(1 - i), 2.0)],
            c,
            Box::new(Echo { v: vec![0.0; 2] }),
            &x0,
        )
        .ending_at(3)
    };
    [make(0, 10.0, [1.0, 2.0]), make(1, -4.0, [3.0, 5.0])]
}

/// Delivers every iterate to the other player until both are quiet;
/// returns what each sent.
/// A message as [`record`] writes it: kind, tick, step, vector.
type Sent = (char, u64, u32, Vec<f64>);

fn exchange(p: &mut [Player; 2]) -> [Vec<Sent>; 2] {
    let mut log: [Vec<Sent>; 2] = [Vec::new(), Vec::new()];
    loop {
        let mut quiet = true;
        for i in 0..2 {
            let sent = drain(&mut p[i]);
            for m in &sent {
                if m.0 == 'I' {
                    p[1 - i]
                        .handle_iterate(PlayerId(i as u32), m.1, m.2, &m.3)
                        .unwrap();
                }
            }
            quiet &= sent.is_empty();
            log[i].extend(sent);
        }
        if quiet {
            return log;
        }
    }
}

#[test]
fn prediction_rounds_come_before_the_correction_whenever_the_tick_arrives() {
    let mut early = echo_pair();
    for p in &mut early {
        p.handle_tick(0, 0.0).unwrap();
    }
    // Reports of tick 0, then both rounds and correction step 0's
    // iterate (step 2) are sent before tick 1 arrives.
    let before = exchange(&mut early);
    let steps: Vec<(char, u64, u32)> = before[0].iter().map(|m| (m.0, m.1, m.2)).collect();
    assert_eq!(
        steps,
        vec![('R', 0, 0), ('I', 1, 0), ('I', 1, 1), ('I', 1, 2)]
    );
    // Round 0 shares x_0; round 1 shares the neighbour's x_0 plus one;
    // the prediction adds the neighbour's round-1 vector plus one, / 100.
    assert_eq!(before[0][1].3, vec![1.0, 2.0]);
    assert_eq!(before[0][2].3, vec![4.0, 6.0]);
    assert_eq!(before[0][3].3, vec![1.0 + 3.0 / 100.0, 2.0 + 4.0 / 100.0]);
    assert_eq!(early[0].steps_per_tick(), 3);
    // A step past the tick's three is refused.
    assert_eq!(
        early[0].handle_iterate(PlayerId(1), 1, 3, &[0.0, 0.0]),
        Err(Rejected::BadStep { s: 3, steps: 3 })
    );
    // The same run with tick 1 delivered at once, before any round.
    let mut late = echo_pair();
    for p in &mut late {
        p.handle_tick(0, 0.0).unwrap();
        until_report(p);
        p.handle_tick(1, 0.1).unwrap();
    }
    let mut at_once = exchange(&mut late);
    for p in &mut early {
        p.handle_tick(1, 0.1).unwrap();
    }
    let after = exchange(&mut early);
    // Same iterates and report of tick 1, in the same order.
    at_once[0].retain(|m| m.1 == 1);
    let mut want = before[0][1..].to_vec();
    want.extend(after[0].iter().filter(|m| m.1 == 1).cloned());
    assert_eq!(at_once[0], want);
    assert!(at_once[0].iter().any(|m| m.0 == 'R' && m.1 == 1));
}

#[test]
fn a_primed_prediction_equals_one_made_at_the_tick() {
    // Two copies of one player with a two-step predictor: one primes
    // (its driver polls between ticks), one does not (its driver stops
    // polling at each report, so it predicts when the tick arrives, as
    // a player that rejoined or caught up does).
    let make = || {
        let shape = Shape { players: 2, dim: 1 };
        let c = Correction {
            alpha: 0.25,
            eps: 0.5,
            tau: 1,
        };
        Player::new(
            PlayerId(0),
            shape,
            consensus(PlayerId(0), shape, Box::new(Pull(0, 10.0)), c),
            &[(PlayerId(1), 2.0)],
            c,
            Box::new(QStep::new(2)),
            &[1.0, 2.0],
        )
    };
    let mut primed = make();
    primed.handle_tick(0, 0.0).unwrap();
    drain(&mut primed);
    let mut sent = Vec::new();
    for k in 1..=5 {
        primed
            .handle_iterate(PlayerId(1), k, 0, &[3.0, 5.0])
            .unwrap();
        primed.handle_tick(k, 0.1 * k as f64).unwrap();
        sent.extend(drain(&mut primed));
    }
    let reports: Vec<_> = sent.iter().filter(|m| m.0 == 'R').collect();
    let iterates: Vec<_> = sent.iter().filter(|m| m.0 == 'I').collect();
    assert_eq!((reports.len(), iterates.len()), (5, 5));
    // The iterate primed after report m is x_{m+1|m} = (q+1)/q x_m -
    // 1/q x_{m-q} with q = 2 once m >= q, the held x_m before.
    let x = |m: usize| match m {
        0 => vec![1.0, 2.0],
        m => reports[m - 1].3.clone(),
    };
    for m in 1..=5usize {
        let want: Vec<f64> = match m {
            1 => x(1),
            m => x(m)
                .iter()
                .zip(x(m - 2))
                .map(|(a, b)| 1.5 * a - 0.5 * b)
                .collect(),
        };
        assert_eq!(iterates[m - 1].3, want, "tick {}", m + 1);
    }
    // A driver that never polls between a report and the next tick gets
    // the prediction made at the tick: the same messages, later.
    let mut late = make();
    late.handle_tick(0, 0.0).unwrap();
    until_report(&mut late);
    for k in 1..=5u64 {
        late.handle_iterate(PlayerId(1), k, 0, &[3.0, 5.0]).unwrap();
        late.handle_tick(k, 0.1 * k as f64).unwrap();
        let got = until_report(&mut late);
        assert_eq!(got[1], *reports[k as usize - 1]);
        if k >= 2 {
            assert_eq!(got[0], *iterates[k as usize - 2]);
        }
    }
}

#[test]
fn tau_steps_exchange_every_intermediate_iterate() {
    let (p0, p1) = two_players(3);
    let (mut p0, mut p1) = (p0.ending_at(1), p1.ending_at(1));
    for p in [&mut p0, &mut p1] {
        p.handle_tick(0, 0.0).unwrap();
    }
    let (mut a, mut b) = (drain(&mut p0), drain(&mut p1));
    assert_eq!((a.remove(0).0, b.remove(0).0), ('R', 'R'));
    for p in [&mut p0, &mut p1] {
        p.handle_tick(1, 0.1).unwrap();
    }
    let mut steps = 0;
    while a.last().is_some_and(|m| m.0 == 'I') {
        let (ma, mb) = (a.pop().unwrap(), b.pop().unwrap());
        assert_eq!((ma.1, ma.2), (1, steps));
        p0.handle_iterate(PlayerId(1), mb.1, mb.2, &mb.3).unwrap();
        p1.handle_iterate(PlayerId(0), ma.1, ma.2, &ma.3).unwrap();
        a = drain(&mut p0);
        b = drain(&mut p1);
        steps += 1;
    }
    assert_eq!(steps, 3);
    // Tick 1 is the last: its report is not followed by a primed iterate.
    assert_eq!(a.len(), 1);
    assert_eq!(a[0].0, 'R');
}

#[test]
fn hostile_inputs_are_rejected_without_changing_state() {
    let (p0, _) = two_players(1);
    let mut p0 = p0.ending_at(1);
    p0.handle_tick(0, 0.0).unwrap();
    drain(&mut p0);
    p0.handle_tick(1, 0.1).unwrap();
    assert_eq!(drain(&mut p0), vec![]);
    assert_eq!(
        p0.handle_iterate(PlayerId(0), 1, 0, &[0.0, 0.0]),
        Err(Rejected::NotNeighbour(PlayerId(0)))
    );
    assert_eq!(
        p0.handle_iterate(PlayerId(7), 1, 0, &[0.0, 0.0]),
        Err(Rejected::UnknownSender(PlayerId(7)))
    );
    assert_eq!(
        p0.handle_iterate(PlayerId(1), 1, 0, &[0.0]),
        Err(Rejected::WrongDimension {
            expected: 2,
            got: 1
        })
    );
    assert_eq!(
        p0.handle_iterate(PlayerId(1), 1, 0, &[f64::NAN, 0.0]),
        Err(Rejected::NonFinite)
    );
    assert_eq!(
        p0.handle_iterate(PlayerId(1), 5, 0, &[0.0, 0.0]),
        Err(Rejected::BeyondRun { k: 5, last: 1 })
    );
    assert_eq!(
        p0.handle_iterate(PlayerId(1), 1, 4, &[0.0, 0.0]),
        Err(Rejected::BadStep { s: 4, steps: 1 })
    );
    assert_eq!(p0.handle_tick(0, 0.0), Err(Rejected::Stale { k: 0, s: 0 }));
    assert_eq!(
        p0.handle_tick(5, 0.5),
        Err(Rejected::BeyondRun { k: 5, last: 1 })
    );
    assert_eq!(
        p0.rejoin(1, &[0.0, 0.0]),
        Err(Rejected::NotTolerant),
        "a forged rejoin cannot move a player of a lockstep run"
    );
    assert_eq!(p0.handle_tick(1, 0.1), Err(Rejected::Stale { k: 1, s: 0 }));
    // The real iterate still goes through, exactly once: the same one
    // again is a repeat, another one a duplicate.
    p0.handle_iterate(PlayerId(1), 1, 0, &[3.0, 5.0]).unwrap();
    assert_eq!(
        p0.handle_iterate(PlayerId(1), 1, 0, &[3.0, 5.0]),
        Err(Rejected::Repeat { k: 1, s: 0 })
    );
    assert_eq!(
        p0.handle_iterate(PlayerId(1), 1, 0, &[3.0, 5.5]),
        Err(Rejected::Duplicate { k: 1, s: 0 })
    );
    assert_eq!(drain(&mut p0), vec![('R', 1, 0, vec![6.5, 3.5])]);
    assert_eq!(
        p0.handle_iterate(PlayerId(1), 1, 0, &[3.0, 5.0]),
        Err(Rejected::Stale { k: 1, s: 0 })
    );
}

#[test]
fn ticks_and_steps_at_the_edges_of_their_types_are_refused() {
    // tau = 2: (k - 1) tau + s overflowed for k near 2^63 and 2^64
    // before the step index was checked (issue #12).
    let (p0, _) = two_players(2);
    let mut p0 = p0.ending_at(100).sampled_every(0.1);
    p0.handle_tick(0, 0.0).unwrap();
    drain(&mut p0);
    for k in [u64::MAX, u64::MAX - 1, 1 << 63, (1 << 63) + 1, 101] {
        assert_eq!(
            p0.handle_iterate(PlayerId(1), k, 1, &[0.0, 0.0]),
            Err(Rejected::BeyondRun { k, last: 100 })
        );
        assert_eq!(
            p0.handle_tick(k, k as f64 * 0.1),
            Err(Rejected::BeyondRun { k, last: 100 })
        );
        assert_eq!(
            p0.handle_stop(k, false, "forged"),
            Err(Rejected::BeyondRun { k, last: 100 })
        );
    }
    assert_eq!(
        p0.handle_iterate(PlayerId(1), 1, u32::MAX, &[0.0, 0.0]),
        Err(Rejected::BadStep {
            s: u32::MAX,
            steps: 2
        })
    );
    // A player without a horizon refuses what would overflow.
    let (p1, _) = two_players(1_000_000);
    let mut p1 = p1;
    for k in [MAX_TICK + 1, u64::MAX] {
        assert_eq!(
            p1.handle_iterate(PlayerId(1), k, 999_999, &[0.0, 0.0]),
            Err(Rejected::BeyondRun { k, last: MAX_TICK })
        );
    }
    assert_eq!(
        p1.handle_iterate(PlayerId(1), MAX_TICK, 999_999, &[0.0, 0.0]),
        Err(Rejected::Future {
            k: MAX_TICK,
            s: 999_999
        })
    );
    // The tick time must be k h to the bit.
    assert_eq!(p0.handle_tick(1, 0.1), Ok(()));
    let (p2, _) = two_players(1);
    let mut p2 = p2.sampled_every(0.1);
    p2.handle_tick(0, 0.0).unwrap();
    assert_eq!(
        p2.handle_tick(1, 0.100_000_000_000_000_02),
        Err(Rejected::BadTime {
            k: 1,
            t: 0.100_000_000_000_000_02
        })
    );
    assert_eq!(
        p2.handle_tick(1, f64::NAN).unwrap_err().reason(),
        DropReason::BadTickTime
    );
}

/// A restarted player is lost to the coordinator until its rejoin tick,
/// so a fault-tolerant run can end while it starts up or is partway
/// through the last tick: the stop of the last tick is taken before the
/// first tick, and the tick in hand is abandoned, unreported (issue #27: the restarted
/// player exited in the middle of a tick, or cut off by a refused stop).
#[test]
fn a_tolerant_player_takes_the_last_ticks_stop_from_any_tick() {
    let tolerant = |p: Player| {
        p.ending_at(100)
            .fault_tolerant(Some(Duration::from_secs(1)))
    };
    // Still starting up: tick 0 never came.
    let (p0, _) = two_players(1);
    let mut p0 = tolerant(p0);
    assert_eq!(
        p0.handle_stop(99, true, ""),
        Err(Rejected::Future { k: 99, s: 0 }),
        "only the last tick's stop"
    );
    assert_eq!(p0.handle_stop(100, true, ""), Ok(()));
    assert_eq!(p0.poll_event(), Some(PlayerEvent::Leave(Leave::Done)));
    // Partway through its last tick: the tick is abandoned.
    let (p0, _) = two_players(1);
    let mut p0 = tolerant(p0);
    p0.handle_tick(0, 0.0).unwrap();
    drain(&mut p0);
    p0.handle_tick(100, 1.0).unwrap();
    drain(&mut p0);
    assert_eq!(p0.next_tick(), None, "waiting for its neighbour's iterate");
    assert_eq!(p0.handle_stop(100, true, ""), Ok(()));
    assert_eq!(p0.next_tick(), Some(100), "tick 100 is not reported");
    assert!(p0.poll_transmit().is_none());
    // Once it has taken a tick, a far stop is refused, the last tick's
    // too: only a player still starting up can be that far behind.
    let (p0, _) = two_players(1);
    let mut p0 = tolerant(p0);
    p0.handle_tick(0, 0.0).unwrap();
    drain(&mut p0);
    for k in [50, 100] {
        assert_eq!(
            p0.handle_stop(k, true, ""),
            Err(Rejected::Future { k, s: 0 })
        );
    }
    assert_eq!(p0.poll_event(), None);
    // A lockstep player still refuses it.
    let (p0, _) = two_players(1);
    let mut p0 = p0.ending_at(100);
    assert_eq!(
        p0.handle_stop(100, true, ""),
        Err(Rejected::Future { k: 100, s: 0 })
    );
}

#[test]
fn a_stop_is_taken_only_from_a_coordinator_within_a_tick() {
    let (p0, _) = two_players(1);
    let mut p0 = p0.ending_at(100);
    p0.handle_tick(0, 0.0).unwrap();
    drain(&mut p0);
    // The player expects tick 1 now.
    assert_eq!(
        p0.handle_stop(3, true, ""),
        Err(Rejected::Future { k: 3, s: 0 })
    );
    assert_eq!(p0.handle_stop(2, true, ""), Ok(()));
    assert_eq!(p0.handle_stop(0, true, ""), Ok(()));
    p0.rejoin_for_test(10);
    assert_eq!(
        p0.handle_stop(8, true, ""),
        Err(Rejected::Stale { k: 8, s: 0 })
    );
    assert_eq!(p0.handle_stop(9, true, ""), Ok(()));
}

#[test]
fn a_tolerant_player_catches_up_with_a_tick_ahead_and_a_lockstep_one_refuses_it() {
    let (p0, _) = two_players(1);
    let mut strict = p0.ending_at(100);
    strict.handle_tick(0, 0.0).unwrap();
    drain(&mut strict);
    assert_eq!(
        strict.handle_tick(5, 0.5),
        Err(Rejected::Future { k: 5, s: 0 })
    );
    let (p0, _) = two_players(1);
    let mut tolerant = p0.ending_at(100).fault_tolerant(Some(SECOND));
    tolerant.handle_tick(0, 0.0).unwrap();
    drain(&mut tolerant);
    tolerant.handle_tick(5, 0.5).unwrap();
    assert_eq!(tolerant.poll_event(), Some(PlayerEvent::CaughtUp { k: 5 }));
    // It corrects tick 5 from its latest estimate (tick 1 was primed
    // with it, and abandoned).
    assert_eq!(drain(&mut tolerant), vec![('I', 5, 0, vec![1.0, 2.0])]);
}

#[test]
fn a_neighbours_iterate_ahead_of_the_tick_is_buffered() {
    // Player 1 has seen tick 0 and primed tick 1 before player 0 even
    // saw tick 0.
    let (p0, _) = two_players(1);
    let mut p0 = p0.ending_at(1);
    p0.handle_iterate(PlayerId(1), 1, 0, &[3.0, 5.0]).unwrap();
    p0.handle_tick(0, 0.0).unwrap();
    assert_eq!(drain(&mut p0).len(), 2);
    p0.handle_tick(1, 0.1).unwrap();
    assert_eq!(drain(&mut p0), vec![('R', 1, 0, vec![6.5, 3.5])]);
}

#[test]
fn past_a_deadline_the_latest_iterate_stands_in_for_a_missing_one() {
    let (p0, mut p1) = two_players(1);
    let mut p0 = p0.ending_at(2).fault_tolerant(Some(SECOND));
    for p in [&mut p0, &mut p1] {
        p.handle_tick(0, 0.0).unwrap();
        drain(p);
    }
    // Tick 1 runs normally; player 0 receives [3, 5] from player 1.
    p0.handle_tick(1, 0.1).unwrap();
    drain(&mut p0);
    p0.handle_iterate(PlayerId(1), 1, 0, &[3.0, 5.0]).unwrap();
    assert_eq!(
        drain(&mut p0),
        vec![('R', 1, 0, vec![6.5, 3.5]), ('I', 2, 0, vec![6.5, 3.5])]
    );
    // Tick 2: player 1's iterate is lost. Nothing moves until the deadline.
    p0.handle_tick(2, 0.2).unwrap();
    assert_eq!(drain(&mut p0), vec![]);
    assert_eq!(p0.waiting_on(), Some((2, 0)));
    // The clock first sees the wait at 10 s; the deadline is 1 s.
    assert_eq!(p0.poll_timeout(), Some(Duration::ZERO));
    p0.handle_timeout(10 * SECOND);
    assert_eq!(p0.poll_timeout(), Some(11 * SECOND));
    p0.handle_timeout(10 * SECOND + SECOND / 2);
    assert_eq!(drain(&mut p0), vec![], "half a deadline changes nothing");
    p0.handle_timeout(11 * SECOND);
    assert_eq!(
        p0.poll_event(),
        Some(PlayerEvent::DeadlinePassed {
            k: 2,
            s: 0,
            missing: 1
        })
    );
    // Consensus with the stale [3, 5]: [6.5, 3.5] + 0.5 ([3, 5] - [6.5, 3.5])
    // = [4.75, 4.25]; gradient on block 0: 6.5 - 10 = -3.5, eps 0.5 -> +1.75.
    assert_eq!(drain(&mut p0), vec![('R', 2, 0, vec![6.5, 4.25])]);
    assert_eq!(p0.degraded_steps(), 1);
    // The late iterate is stale now and changes nothing.
    assert_eq!(
        p0.handle_iterate(PlayerId(1), 2, 0, &[0.0, 0.0]),
        Err(Rejected::Stale { k: 2, s: 0 })
    );
    // Nothing is timed once the run is over.
    assert_eq!(p0.poll_timeout(), None);
    assert_eq!(p0.poll_event(), Some(PlayerEvent::Finished));
}

#[test]
fn a_neighbour_never_heard_from_contributes_nothing_past_the_deadline() {
    let (p0, _) = two_players(1);
    let mut p0 = p0.ending_at(1).fault_tolerant(Some(SECOND));
    p0.handle_tick(0, 0.0).unwrap();
    drain(&mut p0);
    p0.handle_tick(1, 0.1).unwrap();
    drain(&mut p0);
    p0.handle_timeout(Duration::ZERO);
    p0.handle_timeout(SECOND);
    // Only the gradient step: x_0 = 1 - 0.5 (1 - 10) = 5.5.
    assert_eq!(drain(&mut p0), vec![('R', 1, 0, vec![5.5, 2.0])]);
}

#[test]
fn an_absent_neighbour_is_not_waited_for_until_it_sends_again() {
    let (p0, _) = two_players(1);
    let mut p0 = p0.fault_tolerant(Some(SECOND));
    p0.handle_tick(0, 0.0).unwrap();
    drain(&mut p0);
    p0.handle_tick(1, 0.1).unwrap();
    drain(&mut p0);
    p0.handle_iterate(PlayerId(1), 1, 0, &[3.0, 5.0]).unwrap();
    drain(&mut p0);
    p0.handle_peer_lost(PlayerId(1)).unwrap();
    assert_eq!(
        p0.handle_peer_lost(PlayerId(0)),
        Err(Rejected::NotNeighbour(PlayerId(0)))
    );
    assert_eq!(
        p0.poll_event(),
        Some(PlayerEvent::NeighbourLost { j: PlayerId(1) })
    );
    // Tick 2 completes at once, with the latest [3, 5].
    p0.handle_tick(2, 0.2).unwrap();
    assert_eq!(
        drain(&mut p0),
        vec![('R', 2, 0, vec![6.5, 4.25]), ('I', 3, 0, vec![6.5, 4.25])]
    );
    assert_eq!(p0.degraded_steps(), 1);
    // It sends again: it is waited for again.
    p0.handle_iterate(PlayerId(1), 3, 0, &[1.0, 1.0]).unwrap();
    p0.handle_tick(3, 0.3).unwrap();
    assert_eq!(drain(&mut p0).len(), 2);
    p0.handle_tick(4, 0.4).unwrap();
    assert_eq!(
        drain(&mut p0),
        vec![],
        "waits for the neighbour's tick-4 iterate"
    );
    assert_eq!(p0.waiting_on(), Some((4, 0)));
}

#[test]
fn a_gone_neighbour_sending_late_is_back_and_its_late_iterate_stands_in() {
    let (p0, _) = two_players(1);
    let mut p0 = p0.fault_tolerant(Some(SECOND));
    p0.handle_tick(0, 0.0).unwrap();
    drain(&mut p0);
    p0.handle_tick(1, 0.1).unwrap();
    // A stale iterate from a neighbour that is there is refused.
    p0.handle_iterate(PlayerId(1), 1, 0, &[3.0, 5.0]).unwrap();
    drain(&mut p0);
    assert_eq!(
        p0.handle_iterate(PlayerId(1), 1, 0, &[9.0, 9.0]),
        Err(Rejected::Stale { k: 1, s: 0 })
    );
    // Gone: tick 2 does not wait for it.
    p0.handle_peer_lost(PlayerId(1)).unwrap();
    p0.handle_tick(2, 0.2).unwrap();
    let x2 = drain(&mut p0)[0].3.clone();
    // Its late tick-2 iterate arrives: it is back, and that iterate is
    // its latest.
    p0.handle_iterate(PlayerId(1), 2, 0, &[7.0, 7.0]).unwrap();
    p0.handle_tick(3, 0.3).unwrap();
    assert_eq!(drain(&mut p0), vec![], "waits for it again");
    p0.handle_timeout(Duration::ZERO);
    p0.handle_timeout(SECOND);
    let out = drain(&mut p0);
    // Past the deadline the late [7, 7] stands in: consensus pulls
    // towards it with weight alpha * a_01 = 0.5.
    assert_eq!(out[0].0, 'R');
    assert!((out[0].3[1] - (x2[1] + 0.5 * (7.0 - x2[1]))).abs() < 1e-12);
}

#[test]
fn rejoin_restarts_from_the_given_estimate_at_the_given_tick() {
    let (p0, _) = two_players(1);
    let mut p0 = p0.fault_tolerant(Some(SECOND));
    assert_eq!(
        p0.rejoin(7, &[1.0]),
        Err(Rejected::WrongDimension {
            expected: 2,
            got: 1
        })
    );
    assert_eq!(p0.rejoin(7, &[f64::NAN, 1.0]), Err(Rejected::NonFinite));
    p0.rejoin(7, &[4.0, 4.0]).unwrap();
    assert_eq!(p0.next_tick(), Some(7));
    assert_eq!(p0.estimate(), &[4.0, 4.0]);
    assert_eq!(p0.handle_tick(6, 0.6), Err(Rejected::Stale { k: 6, s: 0 }));
    p0.handle_tick(7, 0.7).unwrap();
    assert_eq!(drain(&mut p0), vec![('I', 7, 0, vec![4.0, 4.0])]);
    // Mid-tick, a rejoin further ahead abandons the tick; one behind is refused.
    assert_eq!(
        p0.rejoin(7, &[0.0, 0.0]),
        Err(Rejected::Stale { k: 7, s: 0 })
    );
    p0.rejoin(9, &[2.0, 2.0]).unwrap();
    assert_eq!(p0.next_tick(), Some(9));
    // Polled before the tick, a rejoined player primes from the new estimate.
    assert_eq!(drain(&mut p0), vec![('I', 9, 0, vec![2.0, 2.0])]);
}

#[test]
fn divergence_is_reported_once_and_stops_the_player() {
    let shape = Shape { players: 2, dim: 1 };
    let c = Correction {
        alpha: 0.25,
        eps: 1e308,
        tau: 1,
    };
    let mut p = Player::new(
        PlayerId(0),
        shape,
        consensus(PlayerId(0), shape, Box::new(Pull(0, -1e308)), c),
        &[(PlayerId(1), 1.0)],
        c,
        Box::new(QStep::new(2)),
        &[1e308, 0.0],
    );
    p.handle_tick(0, 0.0).unwrap();
    drain(&mut p);
    p.handle_tick(1, 0.1).unwrap();
    drain(&mut p);
    p.handle_iterate(PlayerId(1), 1, 0, &[0.0, 0.0]).unwrap();
    assert_eq!(drain(&mut p), vec![('D', 1, 0, vec![])]);
    assert_eq!(p.handle_tick(2, 0.2), Err(Rejected::Stopped));
}

/// A predictor whose prediction, or (with rounds) whose first round,
/// overflows from finite iterates: `x * 1e300 * 1e300`.
#[derive(Debug)]
struct Overflow {
    rounds: u32,
    v: Vec<f64>,
    /// The shared vector overflows already in `begin`.
    at_begin: bool,
}

impl Predictor for Overflow {
    fn memory(&self) -> usize {
        1
    }
    fn rounds(&self) -> u32 {
        self.rounds
    }
    fn shared(&self) -> &[f64] {
        &self.v
    }
    fn begin(&mut self, input: &RoundInput<'_>, _history: &History) {
        let scale = if self.at_begin { 1e300 * 1e300 } else { 1.0 };
        for (v, x) in self.v.iter_mut().zip(input.x) {
            *v = x * scale;
        }
    }
    fn round(&mut self, _input: &RoundInput<'_>, received: &Received<'_>) {
        let (j, _) = received.neighbours().next().unwrap();
        for (v, y) in self.v.iter_mut().zip(received.get(j).unwrap()) {
            *v = y * 1e300 * 1e300;
        }
    }
    fn predict(&self, history: &History, out: &mut [f64]) {
        for (o, x) in out.iter_mut().zip(history.get(0).unwrap()) {
            *o = x * 1e300 * 1e300;
        }
    }
}

fn overflowing(i: u32, rounds: u32, at_begin: bool) -> Player {
    let c = Correction {
        alpha: 0.25,
        eps: 0.5,
        tau: 1,
    };
    Player::new(
        PlayerId(i),
        Shape { players: 2, dim: 1 },
        consensus(
            PlayerId(i),
            Shape { players: 2, dim: 1 },
            Box::new(Pull(i as usize, 0.0)),
            c,
        ),
        &[(PlayerId(1 - i), 1.0)],
        c,
        Box::new(Overflow {
            rounds,
            v: vec![0.0; 2],
            at_begin,
        }),
        &[1.0, 2.0],
    )
    .ending_at(5)
}

/// A prediction made ahead of its tick (a primed iterate) that overflows
/// sends nothing: the coordinator is still on the tick before and would
/// refuse a divergence of the next one as from the future, and the run
/// would wait for ever. The divergence goes out once its tick comes.
#[test]
fn a_prediction_that_overflows_ahead_of_its_tick_is_told_when_the_tick_comes() {
    let mut p = overflowing(0, 0, false).resending();
    p.handle_tick(0, 0.0).unwrap();
    // The report of tick 0, and no infinite iterate for tick 1.
    assert_eq!(drain(&mut p), vec![('R', 0, 0, vec![1.0, 2.0])]);
    assert_eq!(
        p.handle_iterate(PlayerId(1), 1, 0, &[0.0, 0.0]),
        Err(Rejected::Stopped)
    );
    // The coordinator repeats tick 0 (our report was lost): it goes again.
    p.handle_tick(0, 0.0).unwrap();
    assert_eq!(drain(&mut p), vec![('R', 0, 0, vec![1.0, 2.0])]);
    // A tick beyond the next is refused and changes nothing.
    assert_eq!(p.handle_tick(2, 0.2), Err(Rejected::Future { k: 2, s: 0 }));
    assert_eq!(drain(&mut p), vec![]);
    p.handle_tick(1, 0.1).unwrap();
    assert_eq!(drain(&mut p), vec![('D', 1, 0, vec![])]);
    assert_eq!(drain(&mut p), vec![]);
    assert_eq!(p.handle_tick(2, 0.2), Err(Rejected::Stopped));
}

/// The same for look-ahead rounds that overflow before the tick, and for
/// a prediction made at the tick (not primed): told at once.
#[test]
fn look_ahead_rounds_that_overflow_are_told_when_the_tick_comes() {
    let mut p = [overflowing(0, 1, false), overflowing(1, 1, false)];
    for q in &mut p {
        q.handle_tick(0, 0.0).unwrap();
    }
    // Reports of tick 0 and round 0's shared vectors; round 0 then
    // overflows, before tick 1: nothing more goes out.
    let before = exchange(&mut p);
    for sent in &before {
        let kinds: Vec<(char, u64, u32)> = sent.iter().map(|m| (m.0, m.1, m.2)).collect();
        assert_eq!(kinds, vec![('R', 0, 0), ('I', 1, 0)]);
    }
    for q in &mut p {
        q.handle_tick(1, 0.1).unwrap();
        assert_eq!(drain(q), vec![('D', 1, 0, vec![])]);
    }
    // Not primed: the prediction is made at the tick, and told at once.
    let mut q = overflowing(0, 0, false);
    q.handle_tick(0, 0.0).unwrap();
    until_report(&mut q);
    q.handle_tick(1, 0.1).unwrap();
    assert_eq!(drain(&mut q), vec![('D', 1, 0, vec![])]);
}

/// Waiting to tell its divergence, a player is at that tick: a stop from
/// further away is refused, as from an idle player; the run's stop before
/// it could tell leaves it aborted, not done.
#[test]
fn a_player_waiting_to_tell_its_divergence_is_at_that_tick() {
    let mut p = overflowing(0, 0, false);
    p.handle_tick(0, 0.0).unwrap();
    assert_eq!(drain(&mut p), vec![('R', 0, 0, vec![1.0, 2.0])]);
    assert_eq!((p.current_tick(), p.next_tick()), (Some(1), Some(1)));
    assert!(!p.finished());
    assert_eq!(
        p.handle_stop(4, false, "forged"),
        Err(Rejected::Future { k: 4, s: 0 })
    );
    assert_eq!(p.poll_event(), None);
    p.handle_stop(1, true, "").unwrap();
    match p.poll_event() {
        Some(PlayerEvent::Leave(Leave::Aborted { reason })) => {
            assert!(reason.contains("diverged at tick 1, step 0"), "{reason}")
        }
        e => panic!("{e:?}"),
    }
}

/// A divergence told and lost on the way goes again when the coordinator
/// repeats the tick (a player that resends); without resending the
/// repeat is refused.
#[test]
fn a_told_divergence_goes_again_when_its_tick_is_repeated() {
    let mut p = overflowing(0, 0, false).resending();
    p.handle_tick(0, 0.0).unwrap();
    drain(&mut p);
    p.handle_tick(1, 0.1).unwrap();
    assert_eq!(drain(&mut p), vec![('D', 1, 0, vec![])]);
    // A malformed repeat is refused.
    assert!(matches!(
        p.handle_tick(1, f64::NAN),
        Err(Rejected::BadTime { k: 1, .. })
    ));
    assert_eq!(drain(&mut p), vec![]);
    p.handle_tick(1, 0.1).unwrap();
    assert_eq!(drain(&mut p), vec![('D', 1, 0, vec![])]);
    assert_eq!(p.repeats_asked(), 1);
    assert_eq!(p.handle_tick(2, 0.2), Err(Rejected::Stopped));
    let mut q = overflowing(0, 0, false);
    q.handle_tick(0, 0.0).unwrap();
    drain(&mut q);
    q.handle_tick(1, 0.1).unwrap();
    drain(&mut q);
    assert_eq!(q.handle_tick(1, 0.1), Err(Rejected::Stopped));
}

/// A fault-tolerant run that went on without this player: it says so at
/// the later tick it hears, which the coordinator is on. And a shared
/// vector that overflows as the rounds begin at the tick is told at once.
#[test]
fn a_tolerant_player_tells_its_divergence_at_the_tick_it_hears() {
    let mut p = overflowing(0, 0, false).fault_tolerant(Some(SECOND));
    p.handle_tick(0, 0.0).unwrap();
    drain(&mut p);
    p.handle_tick(3, 0.3).unwrap();
    assert_eq!(drain(&mut p), vec![('D', 3, 0, vec![])]);
    let mut q = overflowing(0, 1, true);
    q.handle_tick(0, 0.0).unwrap();
    until_report(&mut q);
    q.handle_tick(1, 0.1).unwrap();
    assert_eq!(drain(&mut q), vec![('D', 1, 0, vec![])]);
}

/// `all_finite` agrees with `f64::is_finite` on every kind of value, at
/// every position of slices of every length a tick uses here.
#[test]
fn all_finite_agrees_with_is_finite_everywhere() {
    let values = [
        0.0,
        -0.0,
        f64::MIN_POSITIVE / 2.0,
        -f64::MIN_POSITIVE,
        1.5,
        f64::MAX,
        f64::MIN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NAN,
        -f64::NAN,
        f64::from_bits(0x7ff0_0000_0000_0001),
        f64::from_bits(0xfff8_dead_beef_0001),
    ];
    assert!(all_finite(&[]));
    for len in 1..14 {
        for at in 0..len {
            for &v in &values {
                let mut x = vec![2.5; len];
                x[at] = v;
                assert_eq!(all_finite(&x), v.is_finite(), "{v:?} at {at} of {len}");
            }
        }
    }
}
