//! Players as a process: drives one or more `nashtrack_core::Player`s over
//! one Zenoh session (`nashtrack player`: one; `nashtrack host`: several).
//!
//! Each hosted player (a *seat*) is its own state machine with its own
//! keys and liveliness tokens, so to the rest of the run a host looks
//! exactly like that many player processes. Iterates between two players
//! of the same host never touch Zenoh: they go through the host's own
//! queue, drained in a loop (no recursion, no encoding); only players with
//! a neighbour elsewhere publish their iterates.
//!
//! The data path runs inside Zenoh's subscriber callbacks: a sample is
//! decoded, handed to the state machines it concerns and whatever they
//! return is delivered or published before the callback returns, with no
//! hop through another thread. Everything slow or rare (declaring a ready
//! token, timeouts, shutdown, the end of the run) goes to a small
//! supervisor task as a `Control` event, handled by one `match`.

use nashtrack_core::drops::DropReason;
use nashtrack_core::fingerprint::Fingerprint;
use std::collections::{BTreeMap, BTreeSet};
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nashtrack_core::policy::RunPolicy;
use nashtrack_core::{Leave, Player, PlayerEvent, PlayerId, RunSpec, Transmit};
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

/// What the data path tells the supervisor. The decisions behind them
/// are the core's ([`nashtrack_core::PlayerEvent`]).
#[derive(Debug)]
enum Control {
    /// Neighbours and coordinator seen: declare the ready token.
    Ready,
    /// The last tick is reported.
    Finished,
    /// The core says leave, for this reason.
    Leave(Leave),
    /// A publication failed.
    Failed(NetError),
}

/// The player's state, shared by the subscriber callbacks.
/// How long a player that refuses other settings stays visible before it
/// exits.
const MISMATCH_GRACE: Duration = Duration::from_secs(2);

struct Driver {
    id: PlayerId,
    /// This player's place in its host.
    seat: usize,
    keys: Keys,
    /// What the coordinator's token must carry.
    fingerprint: Fingerprint,
    run: u64,
    len: usize,
    player: Player,
    neighbours: BTreeSet<u32>,
    /// Neighbours in the same host: their iterates come through the
    /// host's queue, and they count as seen from the start.
    local: BTreeSet<u32>,
    seen: BTreeSet<u32>,
    coordinator_seen: bool,
    ready: bool,
    stopped: bool,
    drops: Drops,
    last_activity: Instant,
    /// The epoch of the clock the core is given.
    epoch: Instant,
    /// `None` when every neighbour is in the same host.
    iterate_pub: Option<Publisher<'static>>,
    report_pub: Publisher<'static>,
    /// Iterates for local neighbours, not yet delivered.
    outbox: Vec<(u64, u32, Vec<f64>)>,
    control: mpsc::UnboundedSender<(usize, Control)>,
    /// A game with live inputs that this player reads: the game (whose
    /// inputs its cost shares), which inputs, and how many in all. Its
    /// ticks come on its own key, with their values (docs/inputs.md).
    live: Option<(Arc<dyn nashtrack_core::Game>, Vec<usize>, usize)>,
}

impl Driver {
    fn on_sample(&mut self, sample: &Sample) {
        if self.stopped {
            return;
        }
        match (
            self.keys.classify(sample.key_expr().as_str()),
            sample.kind(),
        ) {
            (Some(k @ (Key::AliveCoordinator | Key::AlivePlayer(_))), SampleKind::Put)
                if self
                    .keys
                    .foreign_fingerprint(sample.key_expr().as_str(), &self.fingerprint)
                    .is_some() =>
            {
                let theirs = self.keys.fingerprint_of(sample.key_expr().as_str());
                self.stopped = true;
                let other = match k {
                    Key::AlivePlayer(j) => format!("player {j}"),
                    _ => "the coordinator".into(),
                };
                let e = NetError::mismatch(self.id.to_string(), other, &self.fingerprint, theirs);
                let _ = self.control.send((self.seat, Control::Failed(e)));
                return;
            }
            (Some(Key::AliveCoordinator), SampleKind::Put) => self.coordinator_seen = true,
            (Some(Key::AliveCoordinator), SampleKind::Delete) => {
                self.player.handle_coordinator_lost()
            }
            (Some(Key::AlivePlayer(j)), SampleKind::Put) => {
                self.seen.insert(j);
            }
            (Some(Key::AlivePlayer(j)), SampleKind::Delete) => {
                self.seen.remove(&j);
                let _ = self.player.handle_peer_lost(PlayerId(j));
            }
            (
                Some(
                    k @ (Key::Tick
                    | Key::TickFor(_)
                    | Key::Control
                    | Key::Iterate(_)
                    | Key::Rejoin(_)),
                ),
                SampleKind::Put,
            ) => self.on_message(k, sample),
            _ => self.drops.add(DropReason::UnexpectedKey),
        }
        self.check_ready();
        self.advance();
    }

    fn check_ready(&mut self) {
        if !self.ready && self.coordinator_seen && self.neighbours.is_subset(&self.seen) {
            self.ready = true;
            let _ = self.control.send((self.seat, Control::Ready));
        }
    }

    /// Publishes what the state machine produced and passes on what
    /// happened to it.
    fn advance(&mut self) {
        if let Err(e) = self.flush() {
            self.stop(Control::Failed(NetError::Publish {
                who: format!("{}", self.id),
                why: e.to_string(),
            }));
        }
        let id = self.id;
        while let Some(e) = self.player.poll_event() {
            match e {
                PlayerEvent::DeadlinePassed { k, s, missing } => warn!(
                    "{id}: tick {k} step {s}: {missing} neighbour iterate(s) missing at the deadline; using the latest received"
                ),
                PlayerEvent::CaughtUp { k } => warn!("{id}: the run is at tick {k}; caught up"),
                PlayerEvent::Rejoined { k } => info!("{id}: rejoined the run at tick {k}"),
                // Neighbours leave at the end of a run: that is no news.
                PlayerEvent::NeighbourLost { j } if self.player.finished() => {
                    debug!("{id}: neighbour {j} left")
                }
                PlayerEvent::NeighbourLost { j } => warn!("{id}: neighbour {j} disappeared"),
                PlayerEvent::Finished => {
                    let _ = self.control.send((self.seat, Control::Finished));
                }
                PlayerEvent::Leave(why) => self.stop(Control::Leave(why)),
            }
        }
    }

    /// The supervisor's clock tick: the core decides whether a step's
    /// deadline has passed.
    fn on_timer(&mut self) {
        if self.stopped {
            return;
        }
        self.player.handle_timeout(self.epoch.elapsed());
        self.advance();
    }

    fn on_message(&mut self, key: Key, sample: &Sample) {
        let bytes = sample.payload().to_bytes();
        let env = match wire::decode(&bytes, self.run, self.len) {
            Ok(e) => e,
            Err(e) => {
                debug!("{}: dropped: {e}", self.id);
                return self.drops.add(wire_reason(&e));
            }
        };
        let accepted = match (key, env) {
            (
                Key::Tick,
                Envelope {
                    sender: COORDINATOR,
                    k,
                    payload: Payload::Tick { t },
                    ..
                },
            ) => {
                // The core checks t_k = k h and, in a fault-tolerant run,
                // catches up with a tick ahead of it.
                self.player.handle_tick(k, t).map_err(|r| r.reason())
            }
            (
                Key::TickFor(i),
                Envelope {
                    sender: COORDINATOR,
                    k,
                    payload: Payload::TickInputs { t, inputs },
                    ..
                },
            ) if i == self.id.0 => match &self.live {
                // The values first: the tick's correction reads them.
                Some((game, which, all))
                    if inputs.len() == which.len() && inputs.iter().all(|v| v.is_finite()) =>
                {
                    let mut values = vec![f64::NAN; *all];
                    for (&w, v) in which.iter().zip(&inputs) {
                        values[w] = *v;
                    }
                    game.set_input_values(t, &values);
                    self.player.handle_tick(k, t).map_err(|r| r.reason())
                }
                Some(_) => Err(DropReason::BadInputs),
                None => Err(DropReason::UnexpectedPayload),
            },
            (
                Key::Control,
                Envelope {
                    sender: COORDINATOR,
                    k,
                    payload: Payload::Stop { ok, reason },
                    ..
                },
            ) => self
                .player
                .handle_stop(k, ok, &reason)
                .map_err(|r| r.reason()),
            (
                Key::Iterate(j),
                Envelope {
                    sender,
                    k,
                    s,
                    payload: Payload::Iterate { x },
                    ..
                },
            ) => {
                if sender != j {
                    Err(DropReason::SpoofedSender)
                } else {
                    self.player
                        .handle_iterate(PlayerId(j), k, s, &x)
                        .map_err(|r| r.reason())
                }
            }
            (
                Key::Rejoin(i),
                Envelope {
                    sender: COORDINATOR,
                    k,
                    payload: Payload::Rejoin { x },
                    ..
                },
            ) if i == self.id.0 => self.player.rejoin(k, &x).map_err(|r| r.reason()),
            _ => Err(DropReason::UnexpectedPayload),
        };
        match accepted {
            Ok(()) => self.last_activity = Instant::now(),
            Err(r) => self.drops.add(r),
        }
    }

    /// Publishes everything the state machine wants sent, and queues the
    /// iterates its local neighbours need.
    fn flush(&mut self) -> crate::NetResult<()> {
        while let Some(t) = self.player.poll_transmit() {
            if let Transmit::Iterate { k, s, x } = &t {
                if !self.local.is_empty() {
                    self.outbox.push((*k, *s, x.to_vec()));
                }
            }
            let (publisher, env) = match t {
                // Only neighbours in other processes read the bus.
                Transmit::Iterate { k, s, x } => match &self.iterate_pub {
                    None => continue,
                    Some(p) => (
                        p,
                        Envelope {
                            version: VERSION,
                            run: self.run,
                            sender: self.id.0,
                            k,
                            s,
                            payload: Payload::Iterate { x: x.to_vec() },
                        },
                    ),
                },
                Transmit::Report { k, x } => {
                    let payload = Payload::Report {
                        x: x.to_vec(),
                        dropped: self.drops.to_wire(),
                    };
                    (
                        &self.report_pub,
                        Envelope {
                            version: VERSION,
                            run: self.run,
                            sender: self.id.0,
                            k,
                            s: 0,
                            payload,
                        },
                    )
                }
                Transmit::Diverged { k, s } => (
                    &self.report_pub,
                    Envelope {
                        version: VERSION,
                        run: self.run,
                        sender: self.id.0,
                        k,
                        s,
                        payload: Payload::Diverged,
                    },
                ),
            };
            zerr(publisher.put(wire::encode(&env)).wait())?;
        }
        Ok(())
    }

    fn stop(&mut self, c: Control) {
        self.stopped = true;
        let _ = self.control.send((self.seat, c));
    }
}

/// The players of one process and who among them is whose neighbour.
struct Host {
    keys: Keys,
    seats: Vec<Driver>,
    /// Player id to seat.
    by_id: BTreeMap<u32, usize>,
}

impl Host {
    /// Hands a sample to every seat it concerns, then delivers what they
    /// send each other.
    fn on_sample(&mut self, sample: &Sample) {
        match self.keys.classify(sample.key_expr().as_str()) {
            Some(Key::Rejoin(i) | Key::TickFor(i)) => {
                if let Some(&seat) = self.by_id.get(&i) {
                    self.seats[seat].on_sample(sample);
                }
            }
            // Players that read live inputs take their ticks from their
            // own key.
            Some(Key::Tick) => self
                .seats
                .iter_mut()
                .filter(|d| d.live.is_none())
                .for_each(|d| d.on_sample(sample)),
            Some(Key::Iterate(j) | Key::AlivePlayer(j)) => {
                for d in &mut self.seats {
                    if d.neighbours.contains(&j) && !d.local.contains(&j) {
                        d.on_sample(sample);
                    }
                }
            }
            _ => self.seats.iter_mut().for_each(|d| d.on_sample(sample)),
        }
        self.deliver();
    }

    /// Delivers queued iterates between the host's own players, until
    /// none is left: in a loop, so a chain of steps never recurses.
    fn deliver(&mut self) {
        loop {
            let Some(from) = self.seats.iter().position(|d| !d.outbox.is_empty()) else {
                return;
            };
            let i = self.seats[from].id;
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
                        Ok(()) => d.last_activity = Instant::now(),
                        Err(r) => d.drops.add(r.reason()),
                    }
                    d.advance();
                }
            }
        }
    }

    fn on_timer(&mut self) {
        self.seats.iter_mut().for_each(Driver::on_timer);
        self.deliver();
    }
}

/// Runs player `id` of `spec` on `session` until the coordinator stops the
/// run, the coordinator disappears, a timeout passes or `shutdown` fires.
pub async fn run_player(
    session: &zenoh::Session,
    spec: &RunSpec,
    id: PlayerId,
    opts: &PlayerOptions,
    shutdown: impl Future<Output = ()>,
) -> crate::NetResult<PlayerOutcome> {
    let mut all = run_host(session, spec, &[id], opts, shutdown).await?;
    all.pop()
        .ok_or_else(|| crate::error::invalid!("{id}: the host returned no outcome"))
}

/// Builds the seat of player `id` in a host of `ids`.
async fn seat(
    session: &zenoh::Session,
    spec: &RunSpec,
    (seat, id): (usize, PlayerId),
    ids: &BTreeSet<u32>,
    opts: &PlayerOptions,
    control: &mpsc::UnboundedSender<(usize, Control)>,
) -> crate::NetResult<Driver> {
    let keys = Keys::new(opts.run);
    let player = spec
        .player(id)
        .fault_tolerant(spec.settings.policy.step_deadline())
        .resending();
    let neighbours: BTreeSet<u32> = player.neighbours().map(|j| j.0).collect();
    let local: BTreeSet<u32> = neighbours.intersection(ids).copied().collect();
    let live = match spec.game.inputs_live() {
        true => Some(spec.game.inputs_of(id))
            .filter(|w| !w.is_empty())
            .map(|w| (spec.game.clone(), w, spec.game.input_names().len())),
        false => None,
    };
    let iterate_pub = match neighbours.len() > local.len() {
        true => Some(zerr(crate::publisher(session, keys.iterate(id.0)).await)?),
        false => None,
    };
    Ok(Driver {
        id,
        seat,
        fingerprint: Fingerprint::of_spec(spec),
        keys: keys.clone(),
        run: opts.run,
        len: spec.iterate_len(),
        player,
        seen: local.clone(),
        local,
        neighbours,
        coordinator_seen: false,
        ready: false,
        stopped: false,
        drops: Drops::default(),
        last_activity: Instant::now(),
        epoch: Instant::now(),
        iterate_pub,
        report_pub: zerr(crate::publisher(session, keys.report(id.0)).await)?,
        outbox: Vec::new(),
        control: control.clone(),
        live,
    })
}

/// Runs the players `ids` of `spec` on one `session` (a host; `run_player`
/// is a host of one), each its own state machine with its own keys and
/// liveliness tokens, until every one has left, one fails, or `shutdown`
/// fires. A failure of one ends the host: its players go together, and in
/// a fault-tolerant run come back together when it is restarted. Returns
/// each player's outcome, in the order of `ids`.
pub async fn run_host(
    session: &zenoh::Session,
    spec: &RunSpec,
    ids: &[PlayerId],
    opts: &PlayerOptions,
    shutdown: impl Future<Output = ()>,
) -> crate::NetResult<Vec<PlayerOutcome>> {
    let keys = Keys::new(opts.run);
    let set: BTreeSet<u32> = ids.iter().map(|i| i.0).collect();
    if set.len() != ids.len() || ids.is_empty() {
        crate::error::bail!("invalid `ids`: {ids:?} must be distinct, and at least one");
    }
    let (control_tx, mut control) = mpsc::unbounded_channel();
    let mut seats = Vec::with_capacity(ids.len());
    for (n, &id) in ids.iter().enumerate() {
        seats.push(seat(session, spec, (n, id), &set, opts, &control_tx).await?);
    }
    let fingerprint = Fingerprint::of_spec(spec);
    // Who the host must hear from: every neighbour of a seat that is not
    // in the host.
    let remote: BTreeSet<u32> = seats
        .iter()
        .flat_map(|d| {
            d.neighbours
                .difference(&d.local)
                .copied()
                .collect::<Vec<_>>()
        })
        .collect();
    let host = Arc::new(Mutex::new(Host {
        keys: keys.clone(),
        by_id: ids.iter().enumerate().map(|(n, i)| (i.0, n)).collect(),
        seats,
    }));
    let callback = |h: &Arc<Mutex<Host>>| {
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
    let own_ticks: Vec<String> = {
        let h = host
            .lock()
            .map_err(|_| NetError::Poisoned("the host".into()))?;
        h.seats
            .iter()
            .filter(|d| d.live.is_some())
            .map(|d| keys.tick_for(d.id.0))
            .collect()
    };
    for key in [keys.tick(), keys.control()]
        .into_iter()
        .chain(own_ticks)
        .chain(ids.iter().map(|i| keys.rejoin(i.0)))
        .chain(remote.iter().map(|&j| keys.iterate(j)))
    {
        subs.push(zerr(
            session
                .declare_subscriber(key)
                .callback(callback(&host))
                .await,
        )?);
    }
    let live = session.liveliness();
    let mut live_subs = Vec::new();
    for key in std::iter::once(keys.alive_coordinator_any())
        .chain(remote.iter().map(|&j| keys.alive_player_any(j)))
    {
        live_subs.push(zerr(
            live.declare_subscriber(key)
                .history(true)
                .callback(callback(&host))
                .await,
        )?);
    }
    let mut alive = Vec::new();
    for id in ids {
        alive.push(zerr(
            live.declare_token(keys.alive_player(id.0, &fingerprint.key()))
                .await,
        )?);
    }
    let who = match ids {
        [one] => one.to_string(),
        _ => format!(
            "host of players {}",
            set.iter().map(u32::to_string).collect::<Vec<_>>().join(",")
        ),
    };
    info!("{who}: subscribed; waiting for neighbours {remote:?} and the coordinator");
    let result = supervise(
        session,
        &host,
        &mut control,
        &who,
        (opts, &spec.settings.policy),
        shutdown,
    )
    .await;
    // Stop the callbacks before reading the final state.
    drop(subs);
    drop(live_subs);
    drop(alive);
    let h = host.lock().map_err(|_| NetError::Poisoned(who.clone()))?;
    for d in h.seats.iter().filter(|d| d.drops.total() > 0) {
        warn!("{}: dropped {}", d.id, d.drops);
    }
    result?;
    h.seats
        .iter()
        .map(|d| {
            let next = d.player.next_tick();
            match next {
                None => Err(NetError::MidTick { player: d.id }),
                Some(k) => Ok(PlayerOutcome {
                    last_tick: k.checked_sub(1),
                    drops: d.drops.clone(),
                }),
            }
        })
        .collect()
}

/// A host's supervisor: ready tokens, the clock, timeouts, the end.
async fn supervise(
    session: &zenoh::Session,
    host: &Arc<Mutex<Host>>,
    control: &mut mpsc::UnboundedReceiver<(usize, Control)>,
    who: &str,
    (opts, policy): (&PlayerOptions, &RunPolicy),
    shutdown: impl Future<Output = ()>,
) -> Result<(), NetError> {
    let (startup_timeout, idle_timeout) = (policy.startup(), policy.idle());
    let keys = Keys::new(opts.run);
    let poisoned = || NetError::Poisoned(who.to_string());
    // Each seat's id and fingerprint key, for its ready token.
    let tokens_for: Vec<(PlayerId, String)> = {
        let h = host.lock().map_err(|_| poisoned())?;
        h.seats
            .iter()
            .map(|d| (d.id, d.fingerprint.key()))
            .collect()
    };
    let n = tokens_for.len();
    let started = Instant::now();
    let mut ready_tokens: Vec<Option<zenoh::liveliness::LivelinessToken>> =
        (0..n).map(|_| None).collect();
    let mut finished_at: Vec<Option<Instant>> = vec![None; n];
    let mut done = vec![false; n];
    let mut check = tokio::time::interval(Duration::from_millis(50));
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            c = control.recv() => match c {
                Some((seat, Control::Ready)) => {
                    let (id, fp) = &tokens_for[seat];
                    let token = session.liveliness().declare_token(keys.ready_player(id.0, fp)).await;
                    ready_tokens[seat] = Some(zerr(token).map_err(|e| NetError::Publish { who: id.to_string(), why: e.to_string() })?);
                    info!("{id}: ready");
                }
                Some((seat, Control::Finished)) => finished_at[seat] = Some(Instant::now()),
                Some((seat, Control::Leave(Leave::Done))) => {
                    done[seat] = true;
                    if done.iter().all(|&d| d) {
                        return Ok(());
                    }
                }
                None => return Ok(()),
                Some((seat, Control::Leave(Leave::Aborted { reason }))) => {
                    return Err(NetError::Aborted { player: tokens_for[seat].0, reason })
                }
                Some((seat, Control::Leave(Leave::CoordinatorGone { tick }))) => {
                    return Err(NetError::CoordinatorGone { player: tokens_for[seat].0, tick })
                }
                Some((seat, Control::Leave(Leave::CutOff { tick }))) => {
                    return Err(NetError::CutOff { player: tokens_for[seat].0, tick })
                }
                Some((_, Control::Failed(e @ NetError::SettingsMismatch { .. }))) => {
                    // Keep this process's tokens up a moment, so that the
                    // coordinator sees the mismatch too and says so.
                    tokio::time::sleep(MISMATCH_GRACE).await;
                    return Err(e);
                }
                Some((_, Control::Failed(e))) => return Err(e),
            },
            _ = check.tick() => {
                let mut h = host.lock().map_err(|_| poisoned())?;
                for (seat, d) in h.seats.iter().enumerate() {
                    if ready_tokens[seat].is_none() && started.elapsed() > startup_timeout {
                        let missing: Vec<u32> = d.neighbours.difference(&d.seen).copied().collect();
                        return Err(NetError::StartupTimeout {
                            who: d.id.to_string(),
                            after: startup_timeout,
                            missing: format!(
                                "coordinator {}, neighbours not seen: {missing:?}",
                                if d.coordinator_seen { "seen" } else { "not seen" }
                            ),
                        });
                    }
                }
                if finished_at.iter().all(|f| f.is_some_and(|t| t.elapsed() > Duration::from_secs(10))) {
                    // Done, and nobody said stop: leave anyway.
                    return Ok(());
                }
                h.on_timer();
                for (seat, d) in h.seats.iter().enumerate() {
                    if ready_tokens[seat].is_some() && finished_at[seat].is_none() && d.last_activity.elapsed() > idle_timeout {
                        return Err(NetError::Idle { player: d.id, after: idle_timeout, tick: d.player.next_tick() });
                    }
                }
            }
            _ = &mut shutdown => return Err(NetError::Interrupted(who.to_string())),
        }
    }
}
