//! The player processes' session machines
//! ([`nashtrack_core::session::HostSession`]) over an in-memory transport,
//! on a virtual clock: the seam a second transport plugs into, and
//! deterministic tests of what the networked processes do at start-up, on
//! a refusal, and on a crash and a rejoin.
//!
//! A [`MemoryRun`] plays the transport: liveliness tokens (with the
//! history a late subscriber is given), messages delivered in the order
//! they were sent, and the clock, which jumps to the next instant any
//! machine asked for once nothing is in flight. The coordinator's side
//! drives the core's [`Coordinator`] and its [`Seating`] (the start, a
//! refusal, a loss, a return, its timeouts: the same machine the
//! coordinator process drives) and stops the run as the process does;
//! the rest of the coordinator process's session (real-time pacing, what
//! watchers are sent) is still in nashtrack-net (issue #23).

use std::collections::VecDeque;
use std::time::Duration;

use nashtrack_core::fingerprint::Fingerprint;
use nashtrack_core::session::{
    HostCommand, HostExit, HostSession, Inbound, Outbound, Peer, PlayerToken, SeatReport, Seated,
    Seating, Waited,
};
use nashtrack_core::{Coordinator, PlayerId, Row, RunSpec};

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
    /// A host's report: its seats' reports, in one message.
    ToCoordinator(Vec<SeatReport>),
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
}

impl Host {
    fn seats(&self) -> Vec<PlayerId> {
        seats(&self.ids)
    }
}

/// What the coordinator's driver has seen.
#[derive(Debug)]
struct Seen {
    seating: Seating,
    over: bool,
    /// The player whose token carried other settings, if one did.
    refused: Option<PlayerId>,
    /// Why the coordinator gave up waiting, if it did.
    waited: Option<Waited>,
}

/// Player processes (hosts) and a coordinator over an in-memory
/// transport.
#[derive(Debug)]
pub struct MemoryRun {
    now: Duration,
    referee: Coordinator,
    seen: Seen,
    hosts: Vec<Host>,
    tokens: Vec<Token>,
    /// Messages in flight, numbered in the order they were sent.
    queue: VecDeque<(u64, Message)>,
    sent: u64,
    rows: Vec<Row>,
    /// Hosts whose token history is still on its way: when it arrives.
    handshakes: Vec<(Duration, usize)>,
}

impl MemoryRun {
    /// The coordinator of `spec`, its token up, and no player yet.
    pub fn new(spec: &RunSpec) -> Result<MemoryRun, nashtrack_core::CoordinatorError> {
        let seating = Seating::of(spec, Duration::ZERO);
        let mut run = MemoryRun {
            referee: spec
                .coordinator()?
                .with_loss_policy(spec.settings().policy.loss()),
            now: Duration::ZERO,
            seen: Seen {
                seating,
                over: false,
                refused: None,
                waited: None,
            },
            hosts: Vec::new(),
            tokens: Vec::new(),
            queue: VecDeque::new(),
            sent: 0,
            handshakes: Vec::new(),
            rows: Vec::new(),
        };
        let fingerprint = run.seen.seating.fingerprint().clone();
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
            for n in 0..self.hosts.len() {
                if self.hosts[n].up {
                    self.hosts[n].session.handle_timeout(self.now);
                    self.pump(n);
                }
            }
            if self.seen.seating.started() && !self.seen.over {
                if let Some(row) = self.referee.handle_timeout(self.now) {
                    self.complete(row);
                }
            }
            if let Some(w) = self.seen.seating.handle_timeout(self.now) {
                self.seen.waited = Some(w);
                self.stop(false);
            }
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

    /// Why the coordinator gave up waiting (start-up or a tick), if it
    /// did.
    pub fn waited(&self) -> Option<&Waited> {
        self.seen.waited.as_ref()
    }

    /// The coordinator.
    pub fn referee(&self) -> &Coordinator {
        &self.referee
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
        let referee = match self.seen.seating.started() && !self.seen.over {
            true => self.referee.poll_timeout(),
            false => None,
        };
        let seating = self.seen.seating.poll_timeout();
        let handshakes = self.handshakes.iter().map(|(at, _)| *at);
        hosts.chain(referee).chain(seating).chain(handshakes).min()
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
            Message::ToCoordinator(items) => {
                for r in items {
                    self.on_report(r);
                }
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

    /// The coordinator's seating says what a token means.
    fn token_to_coordinator(&mut self, t: &Token, present: bool) {
        let (token, seats, fp) = match t {
            Token::Alive(seats, fp) => (PlayerToken::Alive, seats, fp),
            Token::Ready(seats, fp) => (PlayerToken::Ready, seats, fp),
            Token::Coordinator(_) => return,
        };
        if self.seen.over {
            return;
        }
        let host = (seats[0], &seats[..]);
        let seated =
            self.seen
                .seating
                .handle_token(self.now, token, host, Some(fp.clone()), present);
        match seated {
            None | Some(Seated::NotAPlayer) => {}
            Some(Seated::Refused { player, .. }) => {
                self.seen.refused = Some(player);
                self.stop(false);
            }
            Some(Seated::Start) => {
                let tick = self.referee.start(self.now).expect("the run starts");
                self.send(Inbound::Tick {
                    k: tick.k,
                    t: tick.t,
                });
            }
            Some(Seated::Back(back)) => {
                for i in back {
                    if let Some(r) = self.referee.handle_player_back(i) {
                        let (k, x) = (r.k, r.x.to_vec());
                        self.send(Inbound::Rejoin { player: i, k, x });
                    }
                }
            }
            Some(Seated::Lost(lost)) => {
                for i in lost {
                    if self.seen.over {
                        return;
                    }
                    match self.referee.handle_player_lost(i) {
                        Err(_) => self.stop(false),
                        Ok(Some(row)) => self.complete(row),
                        Ok(None) => {}
                    }
                }
            }
        }
    }

    /// One seat's report, as the coordinator process takes each item of
    /// a host's report.
    fn on_report(&mut self, r: SeatReport) {
        if self.seen.over {
            return;
        }
        let row = match r {
            SeatReport::Estimate { player, k, x, .. } => self.referee.handle_report(player, k, &x),
            SeatReport::Diverged { player, k, s } => {
                if self.referee.handle_diverged(player, k, s).is_ok() {
                    self.stop(false);
                }
                return;
            }
        };
        if let Ok(row) = row {
            self.seen.seating.handle_activity(self.now);
            if let Some(row) = row {
                self.complete(row);
            }
        }
    }

    fn complete(&mut self, row: Row) {
        self.seen.seating.handle_activity(self.now);
        if row.written {
            self.rows.push(row);
        }
        match self.referee.next_tick(self.now) {
            Ok(Some(t)) => self.send(Inbound::Tick { k: t.k, t: t.t }),
            Ok(None) => self.stop(true),
            Err(_) => self.stop(false),
        }
    }

    /// The coordinator leaves, as the process does: a stop for the tick it
    /// is on (complete when `ok`), then its token goes.
    fn stop(&mut self, ok: bool) {
        self.seen.over = true;
        self.seen.seating.finish();
        let k = self.referee.current().map(|t| t.k).unwrap_or(0);
        let reason = match ok {
            true => "run complete".to_string(),
            false => "the run failed".to_string(),
        };
        self.send(Inbound::Stop { k, ok, reason });
        let fingerprint = self.seen.seating.fingerprint().clone();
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
                HostCommand::Report(items) => self.push(Message::ToCoordinator(items)),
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

#[cfg(test)]
mod tests;
