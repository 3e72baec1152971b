//! The session of a player process: one or more players of a run (its
//! *seats*) behind one transport session (`nashtrack player` is a host of
//! one, `nashtrack host` of several).
//!
//! Each seat is its own [`Player`] with its own tokens, so to the rest of
//! the run a host looks exactly like that many player processes. What the
//! session decides, and the driver no longer does:
//!
//! - **Readiness.** A seat is ready once it has seen the coordinator's
//!   token and every neighbour's outside the host (neighbours inside count
//!   as seen from the start): the session says
//!   [`HostCommand::DeclareReady`].
//! - **Refusal.** A token that carries another fingerprint than this
//!   host's stops the host: after [`MISMATCH_GRACE`] (its own tokens stay
//!   up, so the other side sees the mismatch too) it exits with
//!   [`HostExit::Mismatch`] naming both processes.
//! - **Timeouts.** A seat not ready after the policy's start-up timeout,
//!   or ready and unfinished with no accepted message for its idle
//!   timeout, ends the host. Step deadlines are the players' own.
//! - **The end.** Every seat told `Done` by the coordinator ends the host
//!   well; so does every seat having reported the last tick [`LINGER`]
//!   ago with no stop heard. Any other leave (aborted, coordinator gone,
//!   cut off) ends it with that reason: one seat's failure ends its host,
//!   and in a fault-tolerant run the restarted host's seats rejoin
//!   together.
//! - **Local delivery.** Iterates between two seats never reach the
//!   transport: they are queued and delivered in a loop (no recursion), in
//!   seat order; only seats with a neighbour outside the host publish
//!   theirs.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::time::Duration;

use crate::drops::{DropReason, Drops};
use crate::fingerprint::Fingerprint;
use crate::player::{Leave, Player, PlayerEvent, Transmit};
use crate::policy::{LINGER, MISMATCH_GRACE};
use crate::settings::{LiveInputs, PlayerSpec};
use crate::PlayerId;

/// Another process of the run, as its token names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Peer {
    /// The coordinator.
    Coordinator,
    /// A player (its host is no business of ours).
    Player(PlayerId),
}

impl std::fmt::Display for Peer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Peer::Coordinator => f.write_str("the coordinator"),
            Peer::Player(j) => write!(f, "{j}"),
        }
    }
}

/// A message for the host's players, as the driver decoded it (it checked
/// the wire's version, the run, the size and that the coordinator's
/// messages name the coordinator as sender).
#[derive(Clone, Debug, PartialEq)]
pub enum Inbound {
    /// Tick `k` at `t`, for every seat that takes the common ticks.
    Tick {
        /// The tick.
        k: u64,
        /// `t_k`.
        t: f64,
    },
    /// Tick `k` for `player` alone, on its own key: a repeat of an overdue
    /// tick, which goes only to the players asked ([`crate::Repeat`]). A
    /// player that reads live inputs is sent [`Inbound::TickInputs`]
    /// instead, and refuses this.
    TickTo {
        /// The player it is for (its key).
        player: PlayerId,
        /// The tick.
        k: u64,
        /// `t_k`.
        t: f64,
    },
    /// Tick `k` for `player`, which reads live inputs, with their values
    /// (in the order of the game's `inputs_of(player)`).
    TickInputs {
        /// The player it is for (its key).
        player: PlayerId,
        /// The tick.
        k: u64,
        /// `t_k`.
        t: f64,
        /// The values.
        inputs: Vec<f64>,
    },
    /// The end of the run at tick `k`: complete (`ok`) or aborted.
    Stop {
        /// The tick.
        k: u64,
        /// Whether the run completed.
        ok: bool,
        /// The coordinator's reason when it did not.
        reason: String,
    },
    /// An iterate on player `from`'s key whose envelope names `sender`.
    Iterate {
        /// The player whose key it came on.
        from: PlayerId,
        /// The sender its envelope names (must be `from`).
        sender: u32,
        /// The tick.
        k: u64,
        /// The step.
        s: u32,
        /// The vector.
        x: Vec<f64>,
    },
    /// `player` rejoins the run at tick `k` with estimate `x`.
    Rejoin {
        /// The player it is for (its key).
        player: PlayerId,
        /// The tick to rejoin at.
        k: u64,
        /// The estimate.
        x: Vec<f64>,
    },
}

impl Inbound {
    /// The route it came by.
    pub fn route(&self) -> Route {
        match self {
            Inbound::Tick { .. } => Route::Tick,
            Inbound::TickTo { player, .. } | Inbound::TickInputs { player, .. } => {
                Route::TickFor(*player)
            }
            Inbound::Stop { .. } => Route::Control,
            Inbound::Iterate { from, .. } => Route::Iterate(*from),
            Inbound::Rejoin { player, .. } => Route::Rejoin(*player),
        }
    }
}

/// Which seats a message is for, by the key it came on: what a message
/// the driver could not decode counts against
/// ([`HostSession::handle_dropped`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Route {
    /// The common ticks: every seat that does not read live inputs.
    Tick,
    /// One player's ticks with its inputs.
    TickFor(PlayerId),
    /// The coordinator's control messages: every seat.
    Control,
    /// A player's iterates: the seats that have it as a neighbour outside
    /// the host.
    Iterate(PlayerId),
    /// One player's rejoin.
    Rejoin(PlayerId),
    /// A key no seat listens to: every seat.
    Other,
}

/// What a seat sends, for the driver to encode and publish.
#[derive(Clone, Debug, PartialEq)]
pub enum Outbound {
    /// An iterate for the seat's neighbours outside the host.
    Iterate {
        /// The tick.
        k: u64,
        /// The step.
        s: u32,
        /// The vector.
        x: Vec<f64>,
    },
    /// The seat's report of tick `k`, with its drop counts so far.
    Report {
        /// The tick.
        k: u64,
        /// The corrected estimate.
        x: Vec<f64>,
        /// What the seat dropped, by reason.
        dropped: Drops,
    },
    /// The seat's estimate diverged at tick `k`, step `s`.
    Diverged {
        /// The tick.
        k: u64,
        /// The step.
        s: u32,
    },
}

/// What the driver must do.
#[derive(Clone, Debug, PartialEq)]
pub enum HostCommand {
    /// Publish `msg` as seat `seat` (player `from`).
    Publish {
        /// The seat's index (in the order of the host's ids).
        seat: usize,
        /// Its player.
        from: PlayerId,
        /// What to send.
        msg: Outbound,
    },
    /// Declare `player`'s ready token.
    DeclareReady {
        /// The player.
        player: PlayerId,
    },
    /// Something worth a line in the log; nothing to do.
    Notice {
        /// The player it happened to.
        player: PlayerId,
        /// What happened.
        event: PlayerEvent,
    },
    /// The host is over: withdraw its tokens and exit. Nothing follows.
    Exit(HostExit),
}

/// Why a host ended.
#[derive(Clone, Debug, PartialEq)]
pub enum HostExit {
    /// The run is over for every seat: each was told it completed, or
    /// each reported the last tick [`LINGER`] ago and heard nothing since.
    Done,
    /// A seat left the run for another reason than its completion.
    Left {
        /// The seat's player.
        player: PlayerId,
        /// Why.
        why: Leave,
    },
    /// `peer` announced other settings than this host's.
    Mismatch {
        /// The seat that saw it.
        player: PlayerId,
        /// Who announced them.
        peer: Peer,
        /// Their fingerprint; `None` when it does not read.
        theirs: Option<Fingerprint>,
    },
    /// A seat was not ready when the start-up timeout passed.
    StartupTimeout {
        /// The seat's player.
        player: PlayerId,
        /// The timeout.
        after: Duration,
        /// Whether it had seen the coordinator.
        coordinator_seen: bool,
        /// The neighbours it had not seen.
        missing: Vec<u32>,
    },
    /// A ready, unfinished seat accepted no message for its idle timeout.
    Idle {
        /// The seat's player.
        player: PlayerId,
        /// The timeout.
        after: Duration,
        /// The tick it was waiting for.
        tick: Option<u64>,
    },
}

/// What one seat did, once its host is over.
#[derive(Clone, Debug, PartialEq)]
pub struct SeatOutcome {
    /// The seat's player.
    pub player: PlayerId,
    /// The last tick it reported, if any.
    pub last_tick: Option<u64>,
    /// It stopped in the middle of a tick.
    pub mid_tick: bool,
    /// What it dropped, by reason.
    pub drops: Drops,
}

#[derive(Debug)]
struct Seat {
    player: Player,
    neighbours: BTreeSet<u32>,
    /// Neighbours in the same host: their iterates come through the
    /// host's queue, and they count as seen from the start.
    local: BTreeSet<u32>,
    seen: BTreeSet<u32>,
    coordinator_seen: bool,
    ready: bool,
    stopped: bool,
    done: bool,
    finished_at: Option<Duration>,
    drops: Drops,
    last_activity: Duration,
    /// Iterates for local neighbours, not yet delivered.
    outbox: Vec<(u64, u32, Vec<f64>)>,
    live: Option<LiveInputs>,
}

impl Seat {
    fn has_remote(&self) -> bool {
        self.neighbours.len() > self.local.len()
    }

    /// Whether a message on `route` concerns this seat.
    fn takes(&self, route: Route) -> bool {
        let id = self.player.id();
        match route {
            Route::Tick => self.live.is_none(),
            Route::TickFor(i) | Route::Rejoin(i) => i == id,
            Route::Iterate(j) => self.neighbours.contains(&j.0) && !self.local.contains(&j.0),
            Route::Control | Route::Other => true,
        }
    }

    fn accept(&mut self, now: Duration, msg: Inbound) -> Result<(), DropReason> {
        let p = &mut self.player;
        match msg {
            Inbound::Tick { k, t } => p.handle_tick(k, t).map_err(|r| r.reason()),
            // Without the inputs' values, a reader would take the tick
            // with the last tick's.
            Inbound::TickTo { k, t, .. } => match &self.live {
                None => p.handle_tick(k, t).map_err(|r| r.reason()),
                Some(_) => Err(DropReason::UnexpectedPayload),
            },
            Inbound::TickInputs { k, t, inputs, .. } => match &self.live {
                // The values first: the tick's correction reads them.
                Some((game, which, all))
                    if inputs.len() == which.len() && inputs.iter().all(|v| v.is_finite()) =>
                {
                    let mut values = vec![f64::NAN; *all];
                    for (&w, v) in which.iter().zip(&inputs) {
                        values[w] = *v;
                    }
                    game.set_input_values(t, &values);
                    p.handle_tick(k, t).map_err(|r| r.reason())
                }
                Some(_) => Err(DropReason::BadInputs),
                None => Err(DropReason::UnexpectedPayload),
            },
            Inbound::Stop { k, ok, reason } => {
                p.handle_stop(k, ok, &reason).map_err(|r| r.reason())
            }
            Inbound::Iterate {
                from,
                sender,
                k,
                s,
                x,
            } => match sender == from.0 {
                false => Err(DropReason::SpoofedSender),
                true => p.handle_iterate(from, k, s, &x).map_err(|r| r.reason()),
            },
            Inbound::Rejoin { k, x, .. } => p.rejoin(k, &x).map_err(|r| r.reason()),
        }
        .map(|()| self.last_activity = now)
    }
}

/// The session of a player process: its seats and what they wait for.
#[derive(Debug)]
pub struct HostSession {
    seats: Vec<Seat>,
    /// Player id to seat.
    by_id: BTreeMap<u32, usize>,
    fingerprint: Fingerprint,
    iterate_len: usize,
    startup: Duration,
    idle: Duration,
    /// When the session began, on the driver's clock.
    began: Duration,
    commands: VecDeque<HostCommand>,
    /// A refusal waiting out its grace: when, and the exit.
    refusing: Option<(Duration, HostExit)>,
    over: bool,
}

/// Why a host cannot be made.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SeatsError {
    /// No players, or one twice.
    #[error("invalid `ids`: {0:?} must be distinct, and at least one")]
    NotDistinct(Vec<u32>),
    /// Players of runs with other settings.
    #[error("the players of one host must share their run's settings: {0} and {1} do not")]
    OtherSettings(PlayerId, PlayerId),
}

impl HostSession {
    /// The host of `players` (each made by
    /// [`crate::RunSpec::player_spec`]), begun at `now` on the driver's
    /// clock. Its players are fault tolerant and resend as the run policy
    /// says (docs/reliability.md).
    pub fn new(players: Vec<PlayerSpec>, now: Duration) -> Result<HostSession, SeatsError> {
        let ids: Vec<u32> = players.iter().map(|p| p.id().0).collect();
        let set: BTreeSet<u32> = ids.iter().copied().collect();
        let Some(first) = players.first().filter(|_| set.len() == ids.len()) else {
            return Err(SeatsError::NotDistinct(ids));
        };
        if let Some(odd) = players
            .iter()
            .find(|p| p.fingerprint() != first.fingerprint())
        {
            return Err(SeatsError::OtherSettings(first.id(), odd.id()));
        }
        let policy = first.settings().policy;
        let fingerprint = first.fingerprint().clone();
        let iterate_len = first.iterate_len();
        let seats = players.into_iter().map(|p| {
            let (player, live) = p.into_player();
            let player = player.fault_tolerant(policy.step_deadline()).resending();
            let neighbours: BTreeSet<u32> = player.neighbours().map(|j| j.0).collect();
            let local: BTreeSet<u32> = neighbours.intersection(&set).copied().collect();
            Seat {
                player,
                seen: local.clone(),
                local,
                neighbours,
                coordinator_seen: false,
                ready: false,
                stopped: false,
                done: false,
                finished_at: None,
                drops: Drops::default(),
                last_activity: now,
                outbox: Vec::new(),
                live,
            }
        });
        Ok(HostSession {
            seats: seats.collect(),
            by_id: ids.iter().enumerate().map(|(n, &i)| (i, n)).collect(),
            fingerprint,
            iterate_len,
            startup: policy.startup(),
            idle: policy.idle(),
            began: now,
            commands: VecDeque::new(),
            refusing: None,
            over: false,
        })
    }

    /// Entries of one correction iterate on the wire.
    pub fn iterate_len(&self) -> usize {
        self.iterate_len
    }

    /// What every token of this run must carry.
    pub fn fingerprint(&self) -> &Fingerprint {
        &self.fingerprint
    }

    /// The seats' players, in seat order.
    pub fn ids(&self) -> impl Iterator<Item = PlayerId> + '_ {
        self.seats.iter().map(|s| s.player.id())
    }

    /// Who the host must hear from: every neighbour of a seat that is not
    /// in the host (the iterates and tokens to subscribe to).
    pub fn remote_neighbours(&self) -> BTreeSet<u32> {
        self.seats
            .iter()
            .flat_map(|s| s.neighbours.difference(&s.local).copied())
            .collect()
    }

    /// Whether seat `seat` publishes its iterates (it has a neighbour
    /// outside the host).
    pub fn publishes_iterates(&self, seat: usize) -> bool {
        self.seats.get(seat).is_some_and(Seat::has_remote)
    }

    /// The seats that read live inputs, and so take their ticks on their
    /// own key ([`Inbound::TickInputs`]).
    pub fn live_seats(&self) -> impl Iterator<Item = PlayerId> + '_ {
        self.seats
            .iter()
            .filter(|s| s.live.is_some())
            .map(|s| s.player.id())
    }

    /// Whether the host is over (its [`HostCommand::Exit`] is queued or
    /// taken).
    pub fn is_over(&self) -> bool {
        self.over
    }

    /// When the driver should next call [`HostSession::handle_timeout`]
    /// at the latest (`None`: only when something arrives). A driver may
    /// call it more often, on a fixed period.
    pub fn poll_timeout(&self) -> Option<Duration> {
        if self.over {
            return None;
        }
        if let Some((at, _)) = &self.refusing {
            return Some(*at);
        }
        let mut next: Option<Duration> = None;
        let mut at = |t: Duration| next = Some(next.map_or(t, |n| n.min(t)));
        for s in self.seats.iter().filter(|s| !s.stopped) {
            match (s.ready, s.finished_at) {
                (false, _) => at(self.began.saturating_add(self.startup)),
                (true, None) => at(s.last_activity.saturating_add(self.idle)),
                (true, Some(f)) => at(f.saturating_add(LINGER)),
            }
            if let Some(t) = s.player.poll_timeout() {
                at(t);
            }
        }
        next
    }

    /// `peer`'s token appeared (`present`) or went. An appearing token
    /// carries the settings' fingerprint `theirs` (`None`: unreadable);
    /// another than this host's refuses the run.
    pub fn handle_token(
        &mut self,
        now: Duration,
        peer: Peer,
        theirs: Option<Fingerprint>,
        present: bool,
    ) {
        if self.halted() {
            return;
        }
        let route = match peer {
            Peer::Coordinator => Route::Control,
            Peer::Player(j) => Route::Iterate(j),
        };
        let seats: Vec<usize> = self
            .seats_on(route)
            .filter(|&n| !self.seats[n].stopped)
            .collect();
        if present && theirs.as_ref() != Some(&self.fingerprint) {
            let Some(&seat) = seats.first() else {
                return;
            };
            let player = self.seats[seat].player.id();
            self.seats.iter_mut().for_each(|s| s.stopped = true);
            let exit = HostExit::Mismatch {
                player,
                peer,
                theirs,
            };
            self.refusing = Some((now.saturating_add(MISMATCH_GRACE), exit));
            return;
        }
        for seat in seats {
            if self.over {
                break;
            }
            let s = &mut self.seats[seat];
            match (peer, present) {
                (Peer::Coordinator, true) => s.coordinator_seen = true,
                (Peer::Coordinator, false) => s.player.handle_coordinator_lost(),
                (Peer::Player(j), true) => {
                    s.seen.insert(j.0);
                }
                (Peer::Player(j), false) => {
                    s.seen.remove(&j.0);
                    let _ = s.player.handle_peer_lost(j);
                }
            }
            self.check_ready(seat);
            self.advance(seat, now);
        }
        self.deliver(now);
    }

    /// A decoded message arrived.
    pub fn handle_message(&mut self, now: Duration, msg: Inbound) {
        if self.halted() {
            return;
        }
        // No list of seats on the data path: the last seat it concerns
        // takes the message itself, the others a copy.
        let route = msg.route();
        let Some(last) = (0..self.seats.len())
            .rev()
            .find(|&n| self.seats[n].takes(route))
        else {
            return;
        };
        for seat in 0..last {
            if self.seats[seat].takes(route) {
                self.take(seat, now, msg.clone());
            }
        }
        self.take(last, now, msg);
        self.deliver(now);
    }

    /// A message on `route` that the driver dropped (it did not decode,
    /// or its envelope did not fit its key): counted at every seat it
    /// concerns.
    pub fn handle_dropped(&mut self, route: Route, reason: DropReason) {
        if self.halted() {
            return;
        }
        let seats: Vec<usize> = self
            .seats_on(route)
            .filter(|&n| !self.seats[n].stopped)
            .collect();
        for seat in seats {
            self.seats[seat].drops.add(reason);
        }
    }

    /// The driver's clock reads `now`: timeouts, lingering, the players'
    /// step deadlines.
    pub fn handle_timeout(&mut self, now: Duration) {
        if self.over {
            return;
        }
        if let Some((at, _)) = &self.refusing {
            if now >= *at {
                if let Some((_, exit)) = self.refusing.take() {
                    self.exit(exit);
                }
            }
            return;
        }
        let late = now.saturating_sub(self.began) >= self.startup;
        if let Some(s) = self.seats.iter().find(|s| late && !s.ready && !s.stopped) {
            let exit = HostExit::StartupTimeout {
                player: s.player.id(),
                after: self.startup,
                coordinator_seen: s.coordinator_seen,
                missing: s.neighbours.difference(&s.seen).copied().collect(),
            };
            return self.exit(exit);
        }
        let lingered = |s: &Seat| {
            s.finished_at
                .is_some_and(|f| now.saturating_sub(f) >= LINGER)
        };
        if self.seats.iter().all(lingered) {
            // Done, and nobody said stop: leave anyway.
            return self.exit(HostExit::Done);
        }
        for seat in 0..self.seats.len() {
            if !self.seats[seat].stopped {
                self.seats[seat].player.handle_timeout(now);
                self.advance(seat, now);
            }
        }
        self.deliver(now);
        if self.over {
            return;
        }
        let idle = self.idle;
        if let Some(s) = self.seats.iter().find(|s| {
            s.ready
                && !s.stopped
                && s.finished_at.is_none()
                && now.saturating_sub(s.last_activity) >= idle
        }) {
            let exit = HostExit::Idle {
                player: s.player.id(),
                after: idle,
                tick: s.player.next_tick(),
            };
            self.exit(exit);
        }
    }

    /// The next thing for the driver to do.
    pub fn poll_command(&mut self) -> Option<HostCommand> {
        self.commands.pop_front()
    }

    /// What each seat did, in seat order: read once the host is over.
    pub fn outcomes(&self) -> Vec<SeatOutcome> {
        self.seats
            .iter()
            .map(|s| SeatOutcome {
                player: s.player.id(),
                last_tick: s.player.next_tick().and_then(|k| k.checked_sub(1)),
                mid_tick: s.player.next_tick().is_none(),
                drops: s.drops.clone(),
            })
            .collect()
    }

    /// Over, or refusing: nothing more is taken in.
    fn halted(&self) -> bool {
        self.over || self.refusing.is_some()
    }

    fn seats_on(&self, route: Route) -> impl Iterator<Item = usize> + '_ {
        (0..self.seats.len()).filter(move |&n| self.seats[n].takes(route))
    }

    /// Seat `seat` takes `msg`, then says what it sends.
    fn take(&mut self, seat: usize, now: Duration, msg: Inbound) {
        let s = &mut self.seats[seat];
        if s.stopped || self.over {
            return;
        }
        if let Err(r) = s.accept(now, msg) {
            s.drops.add(r);
        }
        self.advance(seat, now);
    }

    fn check_ready(&mut self, seat: usize) {
        let s = &mut self.seats[seat];
        if !s.ready && !s.stopped && s.coordinator_seen && s.neighbours.is_subset(&s.seen) {
            s.ready = true;
            let player = s.player.id();
            self.commands
                .push_back(HostCommand::DeclareReady { player });
        }
    }

    /// Queues what seat `seat`'s player sends and acts on what happened
    /// to it.
    fn advance(&mut self, seat: usize, now: Duration) {
        if self.over {
            return;
        }
        let s = &mut self.seats[seat];
        let from = s.player.id();
        let (remote, local) = (s.has_remote(), !s.local.is_empty());
        while let Some(t) = s.player.poll_transmit() {
            let msg = match t {
                Transmit::Iterate { k, s: step, x } => {
                    if local {
                        s.outbox.push((k, step, x.to_vec()));
                    }
                    if !remote {
                        continue;
                    }
                    Outbound::Iterate {
                        k,
                        s: step,
                        x: x.to_vec(),
                    }
                }
                Transmit::Report { k, x } => Outbound::Report {
                    k,
                    x: x.to_vec(),
                    dropped: s.drops.clone(),
                },
                Transmit::Diverged { k, s } => Outbound::Diverged { k, s },
            };
            self.commands
                .push_back(HostCommand::Publish { seat, from, msg });
        }
        while let Some(event) = self.seats[seat].player.poll_event().filter(|_| !self.over) {
            let s = &mut self.seats[seat];
            match event {
                // Neighbours leave at the end of a run: that is no news.
                PlayerEvent::NeighbourLost { .. } if s.player.finished() => {}
                PlayerEvent::Finished => s.finished_at = Some(now),
                PlayerEvent::Leave(Leave::Done) => {
                    s.stopped = true;
                    s.done = true;
                    if self.seats.iter().all(|s| s.done) {
                        self.exit(HostExit::Done);
                    }
                }
                PlayerEvent::Leave(why) => {
                    s.stopped = true;
                    self.exit(HostExit::Left { player: from, why });
                }
                event => self.commands.push_back(HostCommand::Notice {
                    player: from,
                    event,
                }),
            }
        }
    }

    /// Delivers queued iterates between the host's own seats until none
    /// is left: in a loop, so a chain of steps never recurses.
    fn deliver(&mut self, now: Duration) {
        while let Some(from) = self
            .seats
            .iter()
            .position(|s| !s.outbox.is_empty())
            .filter(|_| !self.over)
        {
            let i = self.seats[from].player.id();
            let sent = std::mem::take(&mut self.seats[from].outbox);
            let to: Vec<usize> = self.seats[from]
                .local
                .iter()
                .filter_map(|j| self.by_id.get(j).copied())
                .collect();
            for (k, s, x) in sent {
                for &seat in &to {
                    let d = &mut self.seats[seat];
                    if d.stopped {
                        continue;
                    }
                    match d.player.handle_iterate(i, k, s, &x) {
                        Ok(()) => d.last_activity = now,
                        Err(r) => d.drops.add(r.reason()),
                    }
                    self.advance(seat, now);
                }
            }
        }
    }

    fn exit(&mut self, exit: HostExit) {
        if !self.over {
            self.over = true;
            self.commands.push_back(HostCommand::Exit(exit));
        }
    }
}

#[cfg(test)]
mod tests;
