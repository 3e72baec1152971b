//! Messages in, and the local delivery of iterates among the host's
//! seats.

use std::time::Duration;

use super::{HostCommand, HostExit, HostSession, Inbound, Outbound, Route, Seat, SeatReport};
use crate::drops::DropReason;
use crate::player::{Leave, PlayerEvent, Transmit};

impl HostSession {
    /// A decoded message arrived.
    pub fn handle_message(&mut self, now: Duration, msg: Inbound) {
        if self.halted() {
            return;
        }
        // A repeat names its players: the seats among them take it (the
        // list sorted once, each seat looked up in it), live readers too,
        // which refuse it.
        let mut msg = msg;
        if let Inbound::TickTo { players, .. } = &mut msg {
            players.sort_unstable();
            players.dedup();
        }
        if let Inbound::Iterate { from, .. } = &msg {
            return self.take_iterate(now, from.0, msg);
        }
        let named = |s: &Seat| match &msg {
            Inbound::TickTo { players, .. } => players.binary_search(&s.player.id()).is_ok(),
            m => s.takes(m.route()),
        };
        // No list of seats on the data path: the last seat it concerns
        // takes the message itself, the others a copy.
        let Some(last) = (0..self.seats.len()).rev().find(|&n| named(&self.seats[n])) else {
            return;
        };
        // A repeat's copies leave out its list of players (a seat reads
        // only the tick): at 10^5 players a copy per seat of that list
        // would be gigabytes.
        let copy = |m: &Inbound| match m {
            Inbound::TickTo { k, t, .. } => Inbound::TickTo {
                players: Vec::new(),
                k: *k,
                t: *t,
            },
            m => m.clone(),
        };
        for seat in 0..last {
            if named(&self.seats[seat]) {
                self.take(seat, now, copy(&msg));
            }
        }
        self.take(last, now, msg);
        self.deliver(now);
        self.end_event();
    }

    /// An iterate of `from`, a neighbour outside the host: the seats that
    /// have it as a neighbour take it, in seat order.
    fn take_iterate(&mut self, now: Duration, from: u32, msg: Inbound) {
        let taker = |h: &HostSession, n: usize| h.takers.get(&from).and_then(|t| t.get(n)).copied();
        let count = self.takers.get(&from).map_or(0, Vec::len);
        let Some(last) = count.checked_sub(1).and_then(|n| taker(self, n)) else {
            return;
        };
        for n in 0..count - 1 {
            if let Some(seat) = taker(self, n) {
                self.take(seat, now, msg.clone());
            }
        }
        self.take(last, now, msg);
        self.deliver(now);
        self.end_event();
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

    /// Queues what seat `seat`'s player sends and acts on what happened
    /// to it.
    pub(super) fn advance(&mut self, seat: usize, now: Duration) {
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
                        s.outbox_x.extend_from_slice(x);
                        s.outbox.push((k, step, s.outbox_x.len()));
                        self.sending.insert(seat);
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
                Transmit::Report { k, x } => {
                    self.reports.push(SeatReport::Estimate {
                        player: from,
                        k,
                        x: x.to_vec(),
                        dropped: s.drops.clone(),
                    });
                    self.held_since.get_or_insert(now);
                    continue;
                }
                Transmit::Diverged { k, s } => {
                    self.reports
                        .push(SeatReport::Diverged { player: from, k, s });
                    self.held_since.get_or_insert(now);
                    continue;
                }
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
    /// is left, the lowest sending seat first: in a loop, so a chain of
    /// steps never recurses.
    pub(super) fn deliver(&mut self, now: Duration) {
        while let Some(from) = self.sending.first().copied().filter(|_| !self.over) {
            self.sending.remove(&from);
            let i = self.seats[from].player.id();
            let mut sent = std::mem::take(&mut self.seats[from].outbox);
            let mut xs = std::mem::take(&mut self.seats[from].outbox_x);
            let to = std::mem::take(&mut self.seats[from].local_seats);
            let mut start = 0;
            for &(k, s, end) in &sent {
                let x = &xs[start..end];
                start = end;
                for &seat in &to {
                    let d = &mut self.seats[seat];
                    if d.stopped {
                        continue;
                    }
                    match d.player.handle_iterate(i, k, s, x) {
                        Ok(()) => d.last_activity = now,
                        Err(r) => d.drops.add(r.reason()),
                    }
                    self.advance(seat, now);
                }
            }
            // The buffers go back for the next step unless the seat sent
            // again meanwhile (it is then in `sending` with new ones).
            let back = &mut self.seats[from];
            back.local_seats = to;
            if back.outbox.is_empty() {
                sent.clear();
                xs.clear();
                back.outbox = sent;
                back.outbox_x = xs;
            }
        }
    }
}
