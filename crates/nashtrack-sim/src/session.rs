//! The processes' session machines
//! ([`nashtrack_core::session::HostSession`],
//! [`nashtrack_core::session::CoordinatorSession`]) over an in-memory
//! transport, on a virtual clock: the seam a second transport plugs into,
//! and deterministic tests of what the networked processes do at start-up,
//! on a refusal, on a crash and a rejoin, on a lost report, in real time
//! and with live inputs.
//!
//! A [`MemoryRun`] plays the transport: liveliness tokens (with the
//! history a late subscriber is given), messages delivered in the order
//! they were sent, and the clock, which jumps to the next instant any
//! machine asked for once nothing is in flight. The coordinator's side is
//! the core's [`CoordinatorSession`], the machine the coordinator process
//! drives over Zenoh (the start, a refusal, a loss, a return, repeats,
//! live inputs, real-time pacing, its timeouts and the stop): this driver
//! only moves its commands, as the process publishes them.

use std::collections::VecDeque;
use std::time::Duration;

use nashtrack_core::fingerprint::Fingerprint;
use nashtrack_core::session::{
    CoordinatorCommand, CoordinatorSession, Ending, HostCommand, HostExit, HostReport, HostSession,
    Inbound, Outbound, Peer, PlayerToken, Reported, SeatReport,
};
use nashtrack_core::{Coordinator, PlayerId, Row, RunSpec, Tick};

use crate::PASS;

/// A liveliness token on the in-memory transport.
#[derive(Clone, Debug, PartialEq)]
enum Token {
    Coordinator(Fingerprint),
    /// A host's, naming its seats (increasing; the first is its id).
    Alive(Vec<PlayerId>, Fingerprint),
    Ready(Vec<PlayerId>, Fingerprint),
}

/// Something in flight.
#[derive(Clone, Debug)]
enum Message {
    ToPlayers(Inbound),
    /// Host `host`'s report: its seats' reports, in one message (the
    /// single form for a host of one).
    ToCoordinator {
        host: PlayerId,
        single: bool,
        items: Vec<SeatReport>,
    },
    /// A live input's value.
    Input(String, f64),
    Token(Token, bool),
}

/// A host's seats as its tokens name them: increasing.
fn seats(ids: &[PlayerId]) -> Vec<PlayerId> {
    let mut s = ids.to_vec();
    s.sort_unstable();
    s
}

#[derive(Debug)]
struct Host {
    ids: Vec<PlayerId>,
    session: HostSession,
    up: bool,
    exit: Option<HostExit>,
    /// The first message it can get: nothing sent before it subscribed
    /// reaches it (tokens excepted: it is given those up, as history).
    since: u64,
    /// Its next reports to lose on the way.
    lose: u32,
}

impl Host {
    fn seats(&self) -> Vec<PlayerId> {
        seats(&self.ids)
    }
}

/// What the coordinator's driver has seen.
#[derive(Debug)]
struct Seen {
    over: bool,
    /// The player whose token carried other settings, if one did.
    refused: Option<PlayerId>,
    /// Why the run ended, once it has.
    ending: Option<Ending>,
}

/// Player processes (hosts) and a coordinator over an in-memory
/// transport.
#[derive(Debug)]
pub struct MemoryRun {
    now: Duration,
    coordinator: CoordinatorSession,
    seen: Seen,
    hosts: Vec<Host>,
    tokens: Vec<Token>,
    /// Messages in flight, numbered in the order they were sent.
    queue: VecDeque<(u64, Message)>,
    sent: u64,
    rows: Vec<Row>,
    /// Hosts whose token history is still on its way: when it arrives.
    handshakes: Vec<(Duration, usize)>,
    /// Real time: ticks not sent before their instant.
    paced: Vec<(Duration, Vec<Message>)>,
}

impl MemoryRun {
    /// The coordinator of `spec`, its token up, and no player yet.
    pub fn new(spec: &RunSpec) -> Result<MemoryRun, nashtrack_core::CoordinatorError> {
        let mut run = MemoryRun {
            coordinator: CoordinatorSession::new(spec, false, Duration::ZERO)?,
            now: Duration::ZERO,
            seen: Seen {
                over: false,
                refused: None,
                ending: None,
            },
            hosts: Vec::new(),
            tokens: Vec::new(),
            queue: VecDeque::new(),
            sent: 0,
            handshakes: Vec::new(),
            paced: Vec::new(),
            rows: Vec::new(),
        };
        let fingerprint = run.coordinator.fingerprint().clone();
        run.declare(Token::Coordinator(fingerprint), true);
        Ok(run)
    }

    /// Starts a player process of `ids` with the settings of `spec` (which
    /// may differ from the coordinator's) now; returns its index. It is
    /// given the tokens already up, as a late subscriber is.
    pub fn start_host(&mut self, spec: &RunSpec, ids: &[PlayerId]) -> usize {
        self.start_host_slowly(spec, ids, Duration::ZERO)
    }

    /// [`MemoryRun::start_host`], but the tokens already up reach it only
    /// `handshake` later (as a liveliness query's answer can), while it
    /// gets every message sent from now on, and the others see its tokens
    /// at once.
    pub fn start_host_slowly(
        &mut self,
        spec: &RunSpec,
        ids: &[PlayerId],
        handshake: Duration,
    ) -> usize {
        // As the binary does: a player process keeps its restriction of
        // the game, a host shares the game.
        let players = match ids {
            [one] => spec.player_spec(*one).into_iter().collect(),
            _ => spec.host_specs(ids).expect("players of the run"),
        };
        let session = HostSession::new(players, self.now).expect("valid seats");
        let fp = session.fingerprint().clone();
        self.hosts.push(Host {
            ids: ids.to_vec(),
            session,
            up: true,
            exit: None,
            since: self.sent,
            lose: 0,
        });
        let n = self.hosts.len() - 1;
        match handshake.is_zero() {
            true => self.history(n),
            false => self.handshakes.push((self.now + handshake, n)),
        }
        self.declare(Token::Alive(seats(ids), fp), true);
        self.pump(n);
        n
    }

    /// Host `n` is given the tokens up now.
    fn history(&mut self, n: usize) {
        for t in self.tokens.clone() {
            if self.hosts[n].up {
                self.token_to_host(n, &t, true);
            }
        }
    }

    /// Host `n` crashes: its tokens go, nothing of it is heard again.
    pub fn crash(&mut self, n: usize) {
        self.hosts[n].up = false;
        let gone: Vec<Token> = self
            .tokens
            .iter()
            .filter(|t| match t {
                Token::Alive(seats, _) | Token::Ready(seats, _) => *seats == self.hosts[n].seats(),
                Token::Coordinator(_) => false,
            })
            .cloned()
            .collect();
        for t in gone {
            self.declare(t, false);
        }
    }

    /// Host `n`'s next `count` reports are lost on the way (the
    /// coordinator's repeats recover them).
    pub fn lose_reports(&mut self, n: usize, count: u32) {
        self.hosts[n].lose += count;
    }

    /// Someone publishes `value` for live input `name`.
    pub fn publish_input(&mut self, name: &str, value: f64) {
        self.push(Message::Input(name.to_string(), value));
    }

    /// Runs until `until` holds or the clock passes `limit` (it then reads
    /// `limit`); `false` when the limit came first.
    pub fn run_until(
        &mut self,
        mut until: impl FnMut(&MemoryRun) -> bool,
        limit: Duration,
    ) -> bool {
        while !until(self) {
            if let Some((seq, m)) = self.queue.pop_front() {
                self.deliver(seq, m);
                continue;
            }
            let Some(next) = self.next_timeout() else {
                return until(self);
            };
            if next > limit {
                // Nothing happens until then: the time passes.
                self.now = self.now.max(limit);
                return false;
            }
            self.now = next.max(self.now + PASS);
            let (due, later) = self.handshakes.iter().partition(|(at, _)| *at <= self.now);
            self.handshakes = later;
            for (_, n) in due {
                self.history(n);
            }
            let (due, later): (Vec<_>, _) = std::mem::take(&mut self.paced)
                .into_iter()
                .partition(|(at, _)| *at <= self.now);
            self.paced = later;
            for m in due.into_iter().flat_map(|(_, m)| m) {
                self.push(m);
            }
            for n in 0..self.hosts.len() {
                if self.hosts[n].up {
                    self.hosts[n].session.handle_timeout(self.now);
                    self.pump(n);
                }
            }
            self.coordinator.handle_timeout(self.now);
            self.drive();
        }
        true
    }

    /// Whether the run is over: the coordinator has stopped and every host
    /// has exited or crashed.
    pub fn is_over(&self) -> bool {
        self.seen.over && self.hosts.iter().all(|h| !h.up || h.exit.is_some())
    }

    /// The rows written so far (every tick's, or every `report_every`-th).
    pub fn rows(&self) -> &[Row] {
        &self.rows
    }

    /// Host `n`'s exit, once it has exited.
    pub fn exit(&self, n: usize) -> Option<&HostExit> {
        self.hosts[n].exit.as_ref()
    }

    /// Host `n`'s session.
    pub fn host(&self, n: usize) -> &HostSession {
        &self.hosts[n].session
    }

    /// The player whose settings the coordinator refused, if any.
    pub fn refused(&self) -> Option<PlayerId> {
        self.seen.refused
    }

    /// Why the coordinator ended the run, once it has.
    pub fn ending(&self) -> Option<&Ending> {
        self.seen.ending.as_ref()
    }

    /// The coordinator's referee.
    pub fn referee(&self) -> &Coordinator {
        self.coordinator.referee()
    }

    /// The coordinator's session.
    pub fn coordinator(&self) -> &CoordinatorSession {
        &self.coordinator
    }

    /// The virtual clock.
    pub fn now(&self) -> Duration {
        self.now
    }

    fn next_timeout(&self) -> Option<Duration> {
        let hosts = self
            .hosts
            .iter()
            .filter(|h| h.up)
            .filter_map(|h| h.session.poll_timeout());
        let coordinator = self.coordinator.poll_timeout();
        let handshakes = self.handshakes.iter().map(|(at, _)| *at);
        let paced = self.paced.iter().map(|(at, _)| *at);
        hosts
            .chain(coordinator)
            .chain(handshakes)
            .chain(paced)
            .min()
    }

    fn declare(&mut self, t: Token, present: bool) {
        match present {
            true => self.tokens.push(t.clone()),
            false => self.tokens.retain(|u| *u != t),
        }
        self.push(Message::Token(t, present));
    }

    fn push(&mut self, m: Message) {
        self.queue.push_back((self.sent, m));
        self.sent += 1;
    }

    /// Whether host `n` gets message `seq`: it is up and had subscribed
    /// when it was sent.
    fn gets(&self, n: usize, seq: u64) -> bool {
        self.hosts[n].up && self.hosts[n].since <= seq
    }

    fn deliver(&mut self, seq: u64, m: Message) {
        match m {
            Message::ToPlayers(msg) => {
                for n in 0..self.hosts.len() {
                    if self.gets(n, seq) {
                        self.hosts[n].session.handle_message(self.now, msg.clone());
                        self.pump(n);
                    }
                }
            }
            Message::ToCoordinator {
                host,
                single,
                items,
            } => {
                let mut items: Vec<Reported> = items.into_iter().map(Reported::Seat).collect();
                let report = match (single, items.len()) {
                    (true, 1) => HostReport::Single(items.remove(0)),
                    _ => HostReport::Several(items),
                };
                self.coordinator
                    .handle_report(self.now, (host, host.0), report);
                self.drive();
            }
            Message::Input(name, value) => {
                self.coordinator.handle_input(&name, Some(value));
                self.drive();
            }
            Message::Token(t, present) => {
                for n in 0..self.hosts.len() {
                    if self.gets(n, seq) {
                        self.token_to_host(n, &t, present);
                    }
                }
                self.token_to_coordinator(&t, present);
            }
        }
    }

    fn token_to_host(&mut self, n: usize, t: &Token, present: bool) {
        let (peer, fp) = match t {
            Token::Coordinator(fp) => (Peer::Coordinator, fp),
            Token::Alive(seats, fp) => (
                Peer::Host {
                    id: seats[0],
                    seats: seats.clone(),
                },
                fp,
            ),
            _ => return,
        };
        let s = &mut self.hosts[n].session;
        s.handle_token(self.now, peer, Some(fp.clone()), present);
        self.pump(n);
    }

    /// The coordinator's session says what a token means.
    fn token_to_coordinator(&mut self, t: &Token, present: bool) {
        let (token, seats, fp) = match t {
            Token::Alive(seats, fp) => (PlayerToken::Alive, seats, fp),
            Token::Ready(seats, fp) => (PlayerToken::Ready, seats, fp),
            Token::Coordinator(_) => return,
        };
        let host = (seats[0], &seats[..]);
        self.coordinator
            .handle_token(self.now, token, host, Some(fp.clone()), present);
        self.drive();
    }

    /// Does what the coordinator's session says, as its process would.
    fn drive(&mut self) {
        while let Some(c) = self.coordinator.poll_command() {
            match c {
                CoordinatorCommand::Tick { tick, at, inputs } => {
                    let mut msgs = vec![Message::ToPlayers(Inbound::Tick {
                        k: tick.k,
                        t: tick.t,
                    })];
                    msgs.extend(copies(tick, inputs));
                    match at {
                        Some(at) if at > self.now => self.paced.push((at, msgs)),
                        _ => msgs.into_iter().for_each(|m| self.push(m)),
                    }
                }
                CoordinatorCommand::Repeat {
                    tick,
                    inputs,
                    plain,
                } => {
                    for m in copies(tick, inputs) {
                        self.push(m);
                    }
                    if !plain.is_empty() {
                        self.send(Inbound::TickTo {
                            players: plain,
                            k: tick.k,
                            t: tick.t,
                        });
                    }
                }
                CoordinatorCommand::Rejoin { player, k, x } => {
                    self.send(Inbound::Rejoin { player, k, x })
                }
                CoordinatorCommand::Row { row, .. } => self.rows.push(row),
                CoordinatorCommand::Completed { .. } | CoordinatorCommand::Notice(_) => {}
                CoordinatorCommand::Finish { k, ending } => self.stop(k, ending),
            }
        }
    }

    /// The coordinator leaves, as the process does: a stop for the tick it
    /// is on (complete when the run is), then its token goes.
    fn stop(&mut self, k: u64, ending: Ending) {
        self.seen.over = true;
        let ok = ending == Ending::Complete;
        if let Ending::Refused { player, .. } = ending {
            self.seen.refused = Some(player);
        }
        self.seen.ending = Some(ending.clone());
        let reason = match ok {
            true => "run complete".to_string(),
            false => "the run failed".to_string(),
        };
        self.send(Inbound::Stop { k, ok, reason });
        let fingerprint = self.coordinator.fingerprint().clone();
        self.declare(Token::Coordinator(fingerprint), false);
    }

    fn send(&mut self, msg: Inbound) {
        self.push(Message::ToPlayers(msg));
    }

    /// Does what host `n`'s session says.
    fn pump(&mut self, n: usize) {
        while let Some(c) = self.hosts[n].session.poll_command() {
            match c {
                HostCommand::Publish {
                    from,
                    msg: Outbound::Iterate { k, s, x },
                    ..
                } => self.send(Inbound::Iterate {
                    from,
                    sender: from.0,
                    k,
                    s,
                    x,
                }),
                HostCommand::Report(_) if self.hosts[n].lose > 0 => self.hosts[n].lose -= 1,
                HostCommand::Report(items) => {
                    let host = &self.hosts[n];
                    self.push(Message::ToCoordinator {
                        host: host.seats()[0],
                        single: host.ids.len() == 1,
                        items,
                    })
                }
                HostCommand::DeclareReady => {
                    let fp = self.hosts[n].session.fingerprint().clone();
                    let seats = self.hosts[n].seats();
                    self.declare(Token::Ready(seats, fp), true);
                }
                HostCommand::Notice { .. } => {}
                HostCommand::Exit(exit) => {
                    self.hosts[n].exit = Some(exit);
                    self.crash(n);
                }
            }
        }
    }
}

/// Tick `tick` for each reader of live inputs, with its values.
fn copies(tick: Tick, inputs: Vec<(PlayerId, Vec<f64>)>) -> impl Iterator<Item = Message> {
    inputs.into_iter().map(move |(player, inputs)| {
        Message::ToPlayers(Inbound::TickInputs {
            player,
            k: tick.k,
            t: tick.t,
            inputs,
        })
    })
}

#[cfg(test)]
mod tests;
