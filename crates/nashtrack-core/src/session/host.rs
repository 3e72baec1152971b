//! The session of a player process: one or more players of a run (its
//! *seats*) behind one transport session (`nashtrack player` is a host of
//! one, `nashtrack host` of several).
//!
//! Each seat is its own [`Player`] with its own tokens; its traffic with
//! the coordinator is the host's (docs/protocol.md, "Hosts"). What the
//! session decides, and the driver no longer does:
//!
//! - **Readiness.** A seat is ready once it has seen the coordinator's
//!   token and those of the hosts of its neighbours outside the host
//!   (neighbours inside count as seen from the start); once every seat is,
//!   the session says [`HostCommand::DeclareReady`] (one token per host,
//!   naming its seats: a host lost is the loss of exactly its players).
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
//! - **One report.** The seats' reports of a tick go in one
//!   [`HostCommand::Report`]: a seat's waits while another seat is in the
//!   middle of that tick (or, reading live inputs, waits for its own copy
//!   of it), at most [`REPORT_HOLD`]; a repeat names its
//!   players ([`Inbound::TickTo`]), so the host needs one tick key.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::time::Duration;

use crate::drops::{DropReason, Drops};
use crate::fingerprint::Fingerprint;
use crate::player::{Leave, Player, PlayerEvent};
#[cfg(doc)]
use crate::policy::{LINGER, MISMATCH_GRACE};
use crate::seat::{LiveInputs, PlayerSpec};
use crate::PlayerId;

mod clock;
mod delivery;
mod reports;
mod tokens;

pub use reports::{SeatReport, MAX_REPORT_WORDS, REPORT_HOLD, REPORT_ITEM_WORDS};

/// Another process of the run, as its token names it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Peer {
    /// The coordinator.
    Coordinator,
    /// A host (a player process is a host of one): its id (its lowest
    /// seat) and its seats, in increasing order.
    Host {
        /// Its lowest seat.
        id: PlayerId,
        /// Its seats.
        seats: Vec<PlayerId>,
    },
}

impl std::fmt::Display for Peer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Peer::Coordinator => f.write_str("the coordinator"),
            Peer::Host { id, seats } if seats.len() <= 1 => write!(f, "{id}"),
            Peer::Host { seats, .. } => write!(
                f,
                "the host of players {}",
                crate::ids::ranges(seats.iter().map(|i| u64::from(i.0)), ",")
            ),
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
    /// Tick `k` for `players` alone, on the common tick key: a repeat of
    /// an overdue tick, which goes only to the players asked
    /// ([`crate::Repeat`]); seats not among them ignore it. A player that
    /// reads live inputs is sent [`Inbound::TickInputs`] instead, and
    /// refuses this.
    TickTo {
        /// The players it is for.
        players: Vec<PlayerId>,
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
            Inbound::Tick { .. } | Inbound::TickTo { .. } => Route::Tick,
            Inbound::TickInputs { player, .. } => Route::TickFor(*player),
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
    /// The common ticks: every seat that does not read live inputs (a
    /// repeat there, [`Inbound::TickTo`], only the seats it names).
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

/// What a seat sends to its neighbours, for the driver to encode and
/// publish.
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
}

/// What the driver must do.
#[derive(Clone, Debug, PartialEq)]
pub enum HostCommand {
    /// Publish `msg` (an iterate) as seat `seat` (player `from`).
    Publish {
        /// The seat's index (in the order of the host's ids).
        seat: usize,
        /// Its player.
        from: PlayerId,
        /// What to send.
        msg: Outbound,
    },
    /// Publish the host's report: its seats' reports, in seat order, as
    /// one message to the coordinator. Those of one tick go together
    /// ([`REPORT_HOLD`]), in as many messages as [`MAX_REPORT_WORDS`]
    /// needs.
    Report(Vec<SeatReport>),
    /// Declare the host's ready token: every seat is ready.
    DeclareReady,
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
    /// The seats of the local neighbours, in id order (what
    /// [`HostSession::deliver`] hands this seat's iterates to).
    local_seats: Vec<usize>,
    /// Iterates for local neighbours, not yet delivered.
    /// Each as its tick, step and the end of its vector in `outbox_x`
    /// (one buffer per seat, kept from step to step: no allocation per
    /// iterate).
    outbox: Vec<(u64, u32, usize)>,
    outbox_x: Vec<f64>,
    live: Option<LiveInputs>,
}

impl Seat {
    fn has_remote(&self) -> bool {
        self.neighbours.len() > self.local.len()
    }

    /// Its neighbours outside the host.
    fn remote(&self) -> impl Iterator<Item = u32> + '_ {
        self.neighbours.difference(&self.local).copied()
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
    /// Each neighbour outside the host: the seats that take its iterates
    /// (found without a pass over every seat per iterate).
    takers: BTreeMap<u32, Vec<usize>>,
    fingerprint: Fingerprint,
    iterate_len: usize,
    players: usize,
    startup: Duration,
    idle: Duration,
    /// When the session began, on the driver's clock.
    began: Duration,
    commands: VecDeque<HostCommand>,
    /// The seats whose outbox holds iterates for local neighbours: the
    /// next to deliver is the lowest ([`HostSession::deliver`]), found
    /// without a pass over every seat.
    sending: BTreeSet<usize>,
    /// Seats not yet ready: the host declares its ready token at 0.
    unready: usize,
    /// Seats' reports not yet sent, in the order made, and since when the
    /// oldest has waited.
    reports: Vec<SeatReport>,
    held_since: Option<Duration>,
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
        let run_players = first.settings().players;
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
                local_seats: Vec::new(),
                outbox: Vec::new(),
                outbox_x: Vec::new(),
                live,
            }
        });
        let mut seats: Vec<Seat> = seats.collect();
        let by_id: BTreeMap<u32, usize> = ids.iter().enumerate().map(|(n, &i)| (i, n)).collect();
        for seat in &mut seats {
            seat.local_seats = seat
                .local
                .iter()
                .filter_map(|j| by_id.get(j).copied())
                .collect();
        }
        let mut takers: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
        for (n, seat) in seats.iter().enumerate() {
            seat.remote()
                .for_each(|j| takers.entry(j).or_default().push(n));
        }
        Ok(HostSession {
            seats,
            takers,
            by_id,
            fingerprint,
            iterate_len,
            players: run_players,
            startup: policy.startup(),
            idle: policy.idle(),
            began: now,
            commands: VecDeque::new(),
            sending: BTreeSet::new(),
            unready: ids.len(),
            reports: Vec::new(),
            held_since: None,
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

    /// The run's players.
    pub fn players(&self) -> usize {
        self.players
    }

    /// The host's id on the wire, which names its keys: its lowest seat.
    pub fn host_id(&self) -> PlayerId {
        // A host has a seat (`new` refuses none).
        PlayerId(self.by_id.keys().next().copied().unwrap_or(0))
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

    fn exit(&mut self, exit: HostExit) {
        if !self.over {
            // What the seats reported goes before the host does.
            self.flush_reports(true);
            self.over = true;
            self.commands.push_back(HostCommand::Exit(exit));
        }
    }
}

#[cfg(test)]
mod tests;
