//! The player processes' session machines
//! ([`nashtrack_core::session::HostSession`]) over an in-memory transport,
//! on a virtual clock: the seam a second transport plugs into, and
//! deterministic tests of what the networked processes do at start-up, on
//! a refusal, and on a crash and a rejoin.
//!
//! A [`MemoryRun`] plays the transport: liveliness tokens (with the
//! history a late subscriber is given), messages delivered in the order
//! they were sent, and the clock, which jumps to the next instant any
//! machine asked for once nothing is in flight. The coordinator's side is
//! a small driver of the core's [`Coordinator`] that follows the
//! coordinator process's rules (start when every player is ready, a ready
//! token after the start is a return, a token gone is a loss, stop after
//! the last tick); the coordinator process's own session is still in
//! nashtrack-net (issue #23).

use std::collections::{BTreeSet, VecDeque};
use std::time::Duration;

use nashtrack_core::fingerprint::Fingerprint;
use nashtrack_core::session::{HostCommand, HostExit, HostSession, Inbound, Outbound, Peer};
use nashtrack_core::{Coordinator, PlayerId, Row, RunSpec};

use crate::PASS;

/// A liveliness token on the in-memory transport.
#[derive(Clone, Debug, PartialEq)]
enum Token {
    Coordinator(Fingerprint),
    Alive(PlayerId, Fingerprint),
    Ready(PlayerId, Fingerprint),
}

/// Something in flight.
#[derive(Clone, Debug)]
enum Message {
    ToPlayers(Inbound),
    ToCoordinator(PlayerId, Outbound),
    Token(Token, bool),
}

#[derive(Debug)]
struct Host {
    ids: Vec<PlayerId>,
    session: HostSession,
    up: bool,
    exit: Option<HostExit>,
}

/// What the coordinator's driver has seen.
#[derive(Debug, Default)]
struct Seen {
    ready: BTreeSet<u32>,
    started: bool,
    over: bool,
    /// The player whose token carried other settings, if one did.
    refused: Option<PlayerId>,
}

/// Player processes (hosts) and a coordinator over an in-memory
/// transport.
#[derive(Debug)]
pub struct MemoryRun {
    fingerprint: Fingerprint,
    players: usize,
    now: Duration,
    referee: Coordinator,
    seen: Seen,
    hosts: Vec<Host>,
    tokens: Vec<Token>,
    queue: VecDeque<Message>,
    rows: Vec<Row>,
}

impl MemoryRun {
    /// The coordinator of `spec`, its token up, and no player yet.
    pub fn new(spec: &RunSpec) -> Result<MemoryRun, nashtrack_core::CoordinatorError> {
        let fingerprint = Fingerprint::of_spec(spec);
        let mut run = MemoryRun {
            players: spec.game.shape().players,
            referee: spec
                .coordinator()?
                .with_loss_policy(spec.settings.policy.loss()),
            fingerprint: fingerprint.clone(),
            now: Duration::ZERO,
            seen: Seen::default(),
            hosts: Vec::new(),
            tokens: Vec::new(),
            queue: VecDeque::new(),
            rows: Vec::new(),
        };
        run.declare(Token::Coordinator(fingerprint), true);
        Ok(run)
    }

    /// Starts a player process of `ids` with the settings of `spec` (which
    /// may differ from the coordinator's) now; returns its index. It is
    /// given the tokens already up, as a late subscriber is.
    pub fn start_host(&mut self, spec: &RunSpec, ids: &[PlayerId]) -> usize {
        let session = HostSession::new(spec, ids, self.now).expect("valid seats");
        let fp = session.fingerprint().clone();
        self.hosts.push(Host {
            ids: ids.to_vec(),
            session,
            up: true,
            exit: None,
        });
        let n = self.hosts.len() - 1;
        for t in self.tokens.clone() {
            self.token_to_host(n, &t, true);
        }
        for &i in ids {
            self.declare(Token::Alive(i, fp.clone()), true);
        }
        self.pump(n);
        n
    }

    /// Host `n` crashes: its tokens go, nothing of it is heard again.
    pub fn crash(&mut self, n: usize) {
        self.hosts[n].up = false;
        let gone: Vec<Token> = self
            .tokens
            .iter()
            .filter(|t| match t {
                Token::Alive(i, _) | Token::Ready(i, _) => self.hosts[n].ids.contains(i),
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
            if let Some(m) = self.queue.pop_front() {
                self.deliver(m);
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
            for n in 0..self.hosts.len() {
                if self.hosts[n].up {
                    self.hosts[n].session.handle_timeout(self.now);
                    self.pump(n);
                }
            }
            if self.seen.started && !self.seen.over {
                if let Some(row) = self.referee.handle_timeout(self.now) {
                    self.complete(row);
                }
            }
        }
        true
    }

    /// Whether the run is over: the coordinator has stopped and every host
    /// has exited or crashed.
    pub fn is_over(&self) -> bool {
        self.seen.over && self.hosts.iter().all(|h| !h.up || h.exit.is_some())
    }

    /// The rows completed so far.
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
        let referee = match self.seen.started && !self.seen.over {
            true => self.referee.poll_timeout(),
            false => None,
        };
        hosts.chain(referee).min()
    }

    fn declare(&mut self, t: Token, present: bool) {
        match present {
            true => self.tokens.push(t.clone()),
            false => self.tokens.retain(|u| *u != t),
        }
        self.queue.push_back(Message::Token(t, present));
    }

    fn deliver(&mut self, m: Message) {
        match m {
            Message::ToPlayers(msg) => {
                for n in 0..self.hosts.len() {
                    if self.hosts[n].up {
                        self.hosts[n].session.handle_message(self.now, msg.clone());
                        self.pump(n);
                    }
                }
            }
            Message::ToCoordinator(from, msg) => self.on_report(from, msg),
            Message::Token(t, present) => {
                for n in 0..self.hosts.len() {
                    if self.hosts[n].up {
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
            Token::Alive(j, fp) if !self.hosts[n].ids.contains(j) => (Peer::Player(*j), fp),
            _ => return,
        };
        let s = &mut self.hosts[n].session;
        s.handle_token(self.now, peer, Some(fp.clone()), present);
        self.pump(n);
    }

    /// The coordinator process's rules for tokens.
    fn token_to_coordinator(&mut self, t: &Token, present: bool) {
        let (i, fp) = match t {
            Token::Alive(i, fp) | Token::Ready(i, fp) => (*i, fp),
            Token::Coordinator(_) => return,
        };
        if self.seen.over || i.0 as usize >= self.players {
            return;
        }
        if present && *fp != self.fingerprint {
            self.seen.refused = Some(i);
            return self.stop(false);
        }
        match (t, present, self.seen.started) {
            (Token::Ready(..), true, false) => {
                self.seen.ready.insert(i.0);
                if self.seen.ready.len() == self.players {
                    self.seen.started = true;
                    let tick = self.referee.start(self.now).expect("the run starts");
                    self.send(Inbound::Tick {
                        k: tick.k,
                        t: tick.t,
                    });
                }
            }
            (Token::Ready(..), true, true) => {
                if let Some(r) = self.referee.handle_player_back(i) {
                    let (k, x) = (r.k, r.x.to_vec());
                    self.send(Inbound::Rejoin { player: i, k, x });
                }
            }
            (_, false, false) => {
                self.seen.ready.remove(&i.0);
            }
            (_, false, true) => match self.referee.handle_player_lost(i) {
                Err(_) => self.stop(false),
                Ok(Some(row)) => self.complete(row),
                Ok(None) => {}
            },
            _ => {}
        }
    }

    fn on_report(&mut self, from: PlayerId, msg: Outbound) {
        if self.seen.over {
            return;
        }
        let row = match msg {
            Outbound::Report { k, x, .. } => self.referee.handle_report(from, k, &x),
            Outbound::Diverged { .. } | Outbound::Iterate { .. } => return,
        };
        if let Ok(Some(row)) = row {
            self.complete(row);
        }
    }

    fn complete(&mut self, row: Row) {
        self.rows.push(row);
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
        let k = self.referee.current().map(|t| t.k).unwrap_or(0);
        let reason = match ok {
            true => "run complete".to_string(),
            false => "the run failed".to_string(),
        };
        self.send(Inbound::Stop { k, ok, reason });
        self.declare(Token::Coordinator(self.fingerprint.clone()), false);
    }

    fn send(&mut self, msg: Inbound) {
        self.queue.push_back(Message::ToPlayers(msg));
    }

    /// Does what host `n`'s session says.
    fn pump(&mut self, n: usize) {
        while let Some(c) = self.hosts[n].session.poll_command() {
            match c {
                HostCommand::Publish { from, msg, .. } => match msg {
                    Outbound::Iterate { k, s, x } => self.send(Inbound::Iterate {
                        from,
                        sender: from.0,
                        k,
                        s,
                        x,
                    }),
                    msg => self.queue.push_back(Message::ToCoordinator(from, msg)),
                },
                HostCommand::DeclareReady { player } => {
                    let fp = self.hosts[n].session.fingerprint().clone();
                    self.declare(Token::Ready(player, fp), true);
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
