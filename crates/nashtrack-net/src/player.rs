//! Players as a process: drives one `nashtrack_core::session::HostSession`
//! (one or more players, its *seats*) over one Zenoh session
//! (`nashtrack player`: one seat; `nashtrack host`: several).
//!
//! Every decision is the session's (readiness, the settings' comparison,
//! timeouts, lingering, the end, delivery among the seats); this driver
//! turns key expressions and tokens into the session's events, decodes
//! and encodes the wire, and publishes what the session says.
//!
//! The data path runs inside Zenoh's subscriber callbacks: a sample is
//! decoded once, handed to the session and whatever it returns is
//! published before the callback returns, with no hop through another
//! thread. Everything slow or rare (declaring a ready token, the clock,
//! shutdown, the end of the run) goes to a small supervisor task as a
//! `Control` event, handled by one `match`.

use std::collections::BTreeSet;
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nashtrack_core::drops::DropReason;
use nashtrack_core::fingerprint::Fingerprint;
use nashtrack_core::session::{
    HostCommand, HostExit, HostSession, Inbound, Outbound, Peer, Route, SeatReport,
};
use nashtrack_core::{Leave, PlayerEvent, PlayerId, PlayerSpec};
use tokio::sync::mpsc;
use tracing::{debug, info, warn};
use zenoh::pubsub::Publisher;
use zenoh::sample::{Sample, SampleKind};
use zenoh::Wait;

use crate::counters::{wire_reason, Drops};
use crate::keys::{Key, Keys};
use crate::wire::{self, Envelope, Payload, COORDINATOR, VERSION};
use crate::{zerr, NetError};

/// What a player process needs besides the settings: its run's identity.
/// Its waits are the settings' run policy
/// (`nashtrack_core::policy::RunPolicy`), which every process of the run
/// shares.
#[derive(Clone, Debug)]
pub struct PlayerOptions {
    /// The run id (every key is under it).
    pub run: u64,
}

/// How a player process ended.
#[derive(Debug)]
pub struct PlayerOutcome {
    /// The last tick the player reported, if any.
    pub last_tick: Option<u64>,
    /// What it dropped, by reason.
    pub drops: Drops,
}

/// What the data path tells the supervisor.
#[derive(Debug)]
enum Control {
    /// The session says: declare the host's ready token.
    Ready,
    /// The session is over.
    Exit(HostExit),
    /// A publication failed.
    Failed(NetError),
}

/// The session's clock: its epoch is the host's start.
struct Clock(Instant);

impl Clock {
    fn now(&self) -> Duration {
        self.0.elapsed()
    }
}

/// The host's session and what it publishes with, shared by the
/// subscriber callbacks and the supervisor.
struct Driver {
    session: HostSession,
    keys: Keys,
    run: u64,
    len: usize,
    /// The run's players (a repeat on the tick key lists some).
    players: usize,
    clock: Clock,
    /// Per seat: its iterate publisher (`None` when every neighbour is in
    /// the host).
    iterates: Vec<Option<Publisher<'static>>>,
    /// The host's report publisher, on `report/<host>`.
    reports: Publisher<'static>,
    /// The host's id on the wire: its lowest seat.
    host: u32,
    /// A host of one seat sends its reports in the single-seat form.
    single: bool,
    /// The session is over, or a publication failed: nothing more.
    stopped: bool,
    control: mpsc::UnboundedSender<Control>,
}

/// The route of a message key.
fn route(key: Option<Key>) -> Route {
    match key {
        Some(Key::Tick) => Route::Tick,
        Some(Key::TickFor(i)) => Route::TickFor(PlayerId(i)),
        Some(Key::Control) => Route::Control,
        Some(Key::Iterate(j)) => Route::Iterate(PlayerId(j)),
        Some(Key::Rejoin(i)) => Route::Rejoin(PlayerId(i)),
        _ => Route::Other,
    }
}

/// The session's message in `env`, which came on `key`; `None` when the
/// envelope does not fit the key (an unexpected payload).
fn inbound(key: Key, env: Envelope) -> Option<Inbound> {
    let from_coordinator = env.sender == COORDINATOR;
    Some(match (key, env.payload) {
        (Key::Tick, Payload::Tick { t }) if from_coordinator => Inbound::Tick { k: env.k, t },
        (Key::Tick, Payload::TickTo { t, players }) if from_coordinator => Inbound::TickTo {
            players: players.into_iter().map(PlayerId).collect(),
            k: env.k,
            t,
        },
        // Only a reader of live inputs listens on its own tick key, and it
        // refuses a tick without their values.
        (Key::TickFor(i), Payload::Tick { t }) if from_coordinator => Inbound::TickTo {
            players: vec![PlayerId(i)],
            k: env.k,
            t,
        },
        (Key::TickFor(i), Payload::TickInputs { t, inputs }) if from_coordinator => {
            Inbound::TickInputs {
                player: PlayerId(i),
                k: env.k,
                t,
                inputs,
            }
        }
        (Key::Control, Payload::Stop { ok, reason }) if from_coordinator => Inbound::Stop {
            k: env.k,
            ok,
            reason,
        },
        (Key::Iterate(j), Payload::Iterate { x }) => Inbound::Iterate {
            from: PlayerId(j),
            sender: env.sender,
            k: env.k,
            s: env.s,
            x,
        },
        (Key::Rejoin(i), Payload::Rejoin { x }) if from_coordinator => Inbound::Rejoin {
            player: PlayerId(i),
            k: env.k,
            x,
        },
        _ => return None,
    })
}

impl Driver {
    fn on_sample(&mut self, sample: &Sample) {
        if self.stopped {
            return;
        }
        let key = sample.key_expr().as_str();
        let now = self.clock.now();
        let present = sample.kind() == SampleKind::Put;
        match self.keys.classify(key) {
            Some(Key::AliveCoordinator) => {
                let theirs = self.keys.fingerprint_of(key);
                self.session
                    .handle_token(now, Peer::Coordinator, theirs, present)
            }
            Some(Key::AliveHost(h)) => match self.keys.seats_of(key, self.players) {
                Some(seats) => {
                    let theirs = self.keys.fingerprint_of(key);
                    let seats = seats.into_iter().map(PlayerId).collect();
                    let peer = Peer::Host {
                        id: PlayerId(h),
                        seats,
                    };
                    self.session.handle_token(now, peer, theirs, present)
                }
                None => self
                    .session
                    .handle_dropped(Route::Other, DropReason::UnexpectedKey),
            },
            Some(
                k @ (Key::Tick | Key::TickFor(_) | Key::Control | Key::Iterate(_) | Key::Rejoin(_)),
            ) if present => {
                let bytes = sample.payload().to_bytes();
                let decoded = match k {
                    Key::Tick => wire::decode_tick(&bytes, self.run, self.len, self.players),
                    _ => wire::decode(&bytes, self.run, self.len),
                };
                match decoded {
                    Err(e) => {
                        debug!("dropped: {e}");
                        self.session.handle_dropped(route(Some(k)), wire_reason(&e))
                    }
                    Ok(env) => match inbound(k, env) {
                        Some(msg) => self.session.handle_message(now, msg),
                        None => self
                            .session
                            .handle_dropped(route(Some(k)), DropReason::UnexpectedPayload),
                    },
                }
            }
            k => self
                .session
                .handle_dropped(route(k), DropReason::UnexpectedKey),
        }
        self.drain();
    }

    /// The supervisor's clock tick: the session decides what has timed
    /// out (a step's deadline, start-up, idleness, lingering).
    fn on_timer(&mut self) {
        if !self.stopped {
            self.session.handle_timeout(self.clock.now());
            self.drain();
        }
    }

    /// Does what the session says.
    fn drain(&mut self) {
        while let Some(c) = self.session.poll_command() {
            if self.stopped {
                return;
            }
            match c {
                HostCommand::Publish { seat, from, msg } => {
                    let put = self.publish(seat, from, msg);
                    self.check(put, from);
                }
                HostCommand::Report(items) => {
                    let put = self.report(items);
                    self.check(put, PlayerId(self.host));
                }
                HostCommand::DeclareReady => {
                    let _ = self.control.send(Control::Ready);
                }
                HostCommand::Notice { player, event } => notice(player, &event),
                HostCommand::Exit(exit) => {
                    self.stopped = true;
                    let _ = self.control.send(Control::Exit(exit));
                }
            }
        }
    }

    /// A failed publication stops the host.
    fn check(&mut self, put: crate::NetResult<()>, who: PlayerId) {
        if let Err(e) = put {
            self.stopped = true;
            let why = NetError::Publish {
                who: who.to_string(),
                why: e.to_string(),
            };
            let _ = self.control.send(Control::Failed(why));
        }
    }

    fn envelope(&self, sender: u32, k: u64, s: u32, payload: Payload) -> Envelope {
        Envelope {
            version: VERSION,
            run: self.run,
            sender,
            k,
            s,
            payload,
        }
    }

    fn publish(&self, seat: usize, from: PlayerId, msg: Outbound) -> crate::NetResult<()> {
        let Some(iterates) = self.iterates.get(seat) else {
            crate::error::bail!("{from}: no seat {seat}");
        };
        let Outbound::Iterate { k, s, x } = msg;
        match iterates {
            Some(p) => zerr(
                p.put(wire::encode(&self.envelope(
                    from.0,
                    k,
                    s,
                    Payload::Iterate { x },
                )))
                .wait(),
            ),
            None => Ok(()),
        }
    }

    /// The host's report: one seat's in the single-seat form, several in
    /// one `Reports`.
    fn report(&self, items: Vec<SeatReport>) -> crate::NetResult<()> {
        let env = match (self.single, &items[..]) {
            (true, [SeatReport::Estimate { k, x, dropped, .. }]) => self.envelope(
                self.host,
                *k,
                0,
                Payload::Report {
                    x: x.clone(),
                    dropped: dropped.to_wire(),
                },
            ),
            (true, [SeatReport::Diverged { k, s, .. }]) => {
                self.envelope(self.host, *k, *s, Payload::Diverged)
            }
            _ => {
                let k = items.first().map_or(0, |r| match r {
                    SeatReport::Estimate { k, .. } | SeatReport::Diverged { k, .. } => *k,
                });
                let items = items.into_iter().map(wire_report).collect();
                self.envelope(self.host, k, 0, Payload::Reports { items })
            }
        };
        zerr(self.reports.put(wire::encode(&env)).wait())
    }
}

/// One seat's report as the wire has it.
fn wire_report(r: SeatReport) -> wire::SeatReport {
    match r {
        SeatReport::Estimate {
            player,
            k,
            x,
            dropped,
        } => wire::SeatReport::Estimate {
            player: player.0,
            k,
            x,
            dropped: dropped.to_wire(),
        },
        SeatReport::Diverged { player, k, s } => wire::SeatReport::Diverged {
            player: player.0,
            k,
            s,
        },
    }
}

/// Logs what happened to a player.
fn notice(id: PlayerId, event: &PlayerEvent) {
    match event {
        PlayerEvent::DeadlinePassed { k, s, missing } => warn!(
            "{id}: tick {k} step {s}: {missing} neighbour iterate(s) missing at the deadline; using the latest received"
        ),
        PlayerEvent::CaughtUp { k } => warn!("{id}: the run is at tick {k}; caught up"),
        PlayerEvent::Rejoined { k } => info!("{id}: rejoined the run at tick {k}"),
        // Said by the coordinator too (the player lost, or the run's end:
        // neighbours leave on the stop, and their tokens can overtake it).
        PlayerEvent::NeighbourLost { j } => info!("{id}: neighbour {j} disappeared"),
        PlayerEvent::Finished | PlayerEvent::Leave(_) => debug!("{id}: {event:?}"),
    }
}

/// The error a host's end is, if it is one.
fn exit_error(exit: HostExit, mine: &Fingerprint) -> Result<(), NetError> {
    Err(match exit {
        HostExit::Done => return Ok(()),
        HostExit::Left { player, why } => match why {
            Leave::Aborted { reason } => NetError::Aborted { player, reason },
            Leave::CoordinatorGone { tick } => NetError::CoordinatorGone { player, tick },
            Leave::CutOff { tick } => NetError::CutOff { player, tick },
            Leave::Done => return Ok(()),
        },
        HostExit::Mismatch {
            player,
            peer,
            theirs,
        } => NetError::mismatch(player.to_string(), peer.to_string(), mine, theirs),
        HostExit::StartupTimeout {
            player,
            after,
            coordinator_seen,
            missing,
        } => NetError::StartupTimeout {
            who: player.to_string(),
            after,
            missing: format!(
                "coordinator {}, neighbours not seen: {missing:?}",
                if coordinator_seen { "seen" } else { "not seen" }
            ),
        },
        HostExit::Idle {
            player,
            after,
            tick,
        } => NetError::Idle {
            player,
            after,
            tick,
        },
    })
}

/// Runs `player` (made by `RunSpec::player_spec`: it holds only its
/// own cost) on `session` until the coordinator stops the run, the
/// coordinator disappears, a timeout passes or `shutdown` fires.
pub async fn run_player(
    session: &zenoh::Session,
    player: PlayerSpec,
    opts: &PlayerOptions,
    shutdown: impl Future<Output = ()>,
) -> crate::NetResult<PlayerOutcome> {
    let id = player.id();
    let mut all = run_host(session, vec![player], opts, shutdown).await?;
    all.pop()
        .ok_or_else(|| crate::error::invalid!("{id}: the host returned no outcome"))
}

/// Runs `players` (each made by `RunSpec::player_spec`) on one `session`
/// (a host; `run_player` is a host of one), each its own state machine
/// with its own liveliness tokens and iterate key, the host's reports in
/// one message and its ticks on one key, until the host's session is
/// over, a publication
/// fails, or `shutdown` fires. A failure of one ends the host: its players
/// go together, and in a fault-tolerant run come back together when it is
/// restarted. Returns each player's outcome, in the order given.
pub async fn run_host(
    session: &zenoh::Session,
    players: Vec<PlayerSpec>,
    opts: &PlayerOptions,
    shutdown: impl Future<Output = ()>,
) -> crate::NetResult<Vec<PlayerOutcome>> {
    let ids: Vec<PlayerId> = players.iter().map(PlayerSpec::id).collect();
    let ids = &ids[..];
    let clock = Clock(Instant::now());
    let host = HostSession::new(players, clock.now()).map_err(|e| crate::error::invalid!("{e}"))?;
    let keys = Keys::new(opts.run);
    let len = host.iterate_len();
    let fingerprint = host.fingerprint().clone();
    let remote = host.remote_neighbours();
    // One tick key for the host (the repeats of an overdue tick name the
    // players asked); a reader of live inputs has its own, with their
    // values.
    let own_ticks: Vec<String> = host.live_seats().map(|i| keys.tick_for(i.0)).collect();
    let mut iterates = Vec::with_capacity(ids.len());
    for (seat, id) in ids.iter().enumerate() {
        iterates.push(match host.publishes_iterates(seat) {
            true => Some(zerr(crate::publisher(session, keys.iterate(id.0)).await)?),
            false => None,
        });
    }
    let host_id = host.host_id().0;
    let run_players = host.players();
    let reports = zerr(crate::publisher(session, keys.report(host_id)).await)?;
    let (control_tx, mut control) = mpsc::unbounded_channel();
    let driver = Arc::new(Mutex::new(Driver {
        session: host,
        keys: keys.clone(),
        run: opts.run,
        len,
        players: run_players,
        clock,
        iterates,
        reports,
        host: host_id,
        single: ids.len() == 1,
        stopped: false,
        control: control_tx,
    }));
    let callback = |h: &Arc<Mutex<Driver>>| {
        let h = h.clone();
        move |s: Sample| {
            if let Ok(mut h) = h.lock() {
                h.on_sample(&s);
            }
        }
    };

    // Subscribe first, then announce: a peer that sees our liveliness
    // tokens has also seen these subscriptions (same link, in order).
    let mut subs = Vec::new();
    // Rejoins are rare: one subscription for all of them, and the
    // session takes those for its seats.
    for key in [keys.tick(), keys.control(), keys.all_rejoins()]
        .into_iter()
        .chain(own_ticks)
        .chain(remote.iter().map(|&j| keys.iterate(j)))
    {
        subs.push(zerr(
            session
                .declare_subscriber(key)
                .callback(callback(&driver))
                .await,
        )?);
    }
    let live = session.liveliness();
    let mut live_subs = Vec::new();
    // Every host's token: which host holds a neighbour is in its token.
    for key in [keys.alive_coordinator_any(), keys.all_alive_hosts()] {
        live_subs.push(zerr(
            live.declare_subscriber(key)
                .history(true)
                .callback(callback(&driver))
                .await,
        )?);
    }
    let set: BTreeSet<u32> = ids.iter().map(|i| i.0).collect();
    let seats = Keys::seats(set.iter().copied());
    let alive = zerr(
        live.declare_token(keys.alive_host(host_id, &seats, &fingerprint.key()))
            .await,
    )?;
    let ready = keys.ready_host(host_id, &seats, &fingerprint.key());
    let who = match ids {
        [one] => one.to_string(),
        // `0..=624`: a host's name in its logs stays short at hundreds of
        // seats.
        _ => format!(
            "host of players {}",
            nashtrack_core::ids::ranges(set.iter().map(|&i| u64::from(i)), ",")
        ),
    };
    info!("{who}: subscribed; waiting for neighbours {remote:?} and the coordinator");
    let result = supervise(session, &driver, &mut control, (&who, ready), shutdown).await;
    // Stop the callbacks before reading the final state.
    drop(subs);
    drop(live_subs);
    drop(alive);
    let d = driver.lock().map_err(|_| NetError::Poisoned(who.clone()))?;
    let outcomes = d.session.outcomes();
    // Messages that came after the player stopped are the end of any run
    // (its neighbours' last iterates): counted, not warned about.
    let stopped = nashtrack_core::drops::DropReason::PlayerStopped;
    let dropping: Vec<_> = outcomes
        .iter()
        .filter(|o| o.drops.total() > o.drops.get(stopped))
        .collect();
    match dropping.len() {
        // A line per seat for a few; a host of hundreds sums them up.
        0..=8 => dropping
            .iter()
            .for_each(|o| warn!("{}: dropped {}", o.player, o.drops)),
        n => {
            let mut all = nashtrack_core::drops::Drops::default();
            dropping.iter().for_each(|o| all.merge(&o.drops));
            warn!(
                "{who}: {n} of its {} players dropped {all} in all",
                outcomes.len()
            );
        }
    }
    result.and_then(|exit| exit_error(exit, &fingerprint))?;
    outcomes
        .into_iter()
        .map(|o| match o.mid_tick {
            true => Err(NetError::MidTick { player: o.player }),
            false => Ok(PlayerOutcome {
                last_tick: o.last_tick,
                drops: o.drops,
            }),
        })
        .collect()
}

/// How often the supervisor hands the session the clock.
const TIMER: Duration = Duration::from_millis(50);

/// A host's supervisor: ready tokens, the clock, the end. Returns the
/// session's exit.
async fn supervise(
    session: &zenoh::Session,
    driver: &Arc<Mutex<Driver>>,
    control: &mut mpsc::UnboundedReceiver<Control>,
    (who, ready): (&str, String),
    shutdown: impl Future<Output = ()>,
) -> Result<HostExit, NetError> {
    let poisoned = || NetError::Poisoned(who.to_string());
    // Held until the host ends.
    let mut ready_token = Vec::new();
    let mut check = tokio::time::interval(TIMER);
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            c = control.recv() => match c {
                Some(Control::Ready) => {
                    let token = session.liveliness().declare_token(ready.clone()).await;
                    ready_token.push(zerr(token).map_err(|e| NetError::Publish { who: who.to_string(), why: e.to_string() })?);
                    info!("{who}: ready");
                }
                Some(Control::Exit(exit)) => return Ok(exit),
                Some(Control::Failed(e)) => return Err(e),
                None => return Ok(HostExit::Done),
            },
            _ = check.tick() => driver.lock().map_err(|_| poisoned())?.on_timer(),
            _ = &mut shutdown => return Err(NetError::Interrupted(who.to_string())),
        }
    }
}
