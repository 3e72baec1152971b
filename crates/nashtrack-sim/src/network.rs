//! The in-memory network's faults and the virtual clock: seeded per-link
//! drops and delays ([`LinkFaults`]), deadlines that pass when no message
//! can move any more.

use super::*;

/// Faults on the graph's links (player to player). Ticks and reports
/// stay reliable: the coordinator is the referee, not part of the
/// algorithm. The policy is the networked runtime's: a player waits for
/// its neighbours' iterates until the step's deadline, then goes on with
/// the latest iterate it has from each missing neighbour
/// ([`Player::handle_timeout`]). In the simulator a deadline passes when
/// no message can move any more; a delayed message arrives `delay` such
/// deadlines late, and is dropped as stale if its step is over by then.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkFaults {
    /// Probability that an iterate is lost, per message and link.
    pub drop: f64,
    /// Probability that an iterate is delayed.
    pub late: f64,
    /// How many deadlines a delayed iterate arrives late (at least 1).
    pub delay: u32,
    /// Seed of the fault draws (independent of the run's seed).
    pub seed: u64,
}

/// The longest delay, in deadlines, a delayed iterate may take.
const MAX_DELAY: u32 = 1000;

impl LinkFaults {
    /// Faults that lose an iterate with probability `drop` and delay one
    /// by `delay` deadlines with probability `late`, drawn from `seed`;
    /// `None` for lossless links (both probabilities 0). Refused, naming
    /// the field, when a probability is outside [0, 1] or the delay
    /// outside 1..=1000.
    pub fn new(
        drop: f64,
        late: f64,
        delay: u32,
        seed: u64,
    ) -> Result<Option<LinkFaults>, nashtrack_core::ConfigError> {
        for (field, v) in [("drop", drop), ("late", late)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(nashtrack_core::ConfigError::Range {
                    field,
                    allowed: "a probability in [0, 1]",
                    got: nashtrack_core::settings::shown(v),
                });
            }
        }
        if !(1..=MAX_DELAY).contains(&delay) {
            return Err(nashtrack_core::ConfigError::Int {
                field: "delay",
                lo: 1,
                hi: MAX_DELAY as u64,
                got: delay as u64,
            });
        }
        Ok((drop > 0.0 || late > 0.0).then_some(LinkFaults {
            drop,
            late,
            delay,
            seed,
        }))
    }
}

/// What the faults did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Iterates sent.
    pub sent: u64,
    /// Iterates dropped.
    pub dropped: u64,
    /// Iterates delayed.
    pub delayed: u64,
    /// Delayed iterates that arrived after their step and were dropped.
    pub arrived_stale: u64,
    /// Deadlines that fired (each lets every waiting player go on).
    pub deadlines: u64,
    /// Iterates that arrived in time but were refused (too far ahead of
    /// the receiver, which fell behind past a deadline).
    pub rejected: u64,
    /// Reports refused by the coordinator because their tick was already
    /// completed without them (past its report deadline), as a networked
    /// coordinator drops them.
    pub late_reports: u64,
}

#[derive(Debug)]
pub(crate) struct InFlight {
    pub(crate) due: u64,
    pub(crate) from: PlayerId,
    pub(crate) to: PlayerId,
    pub(crate) k: u64,
    pub(crate) s: u32,
    pub(crate) x: Vec<f64>,
}

impl Simulation {
    /// The same run over faulty links.
    pub fn with_faults(spec: &RunSpec, faults: LinkFaults) -> Result<Self, SimError> {
        let mut sim = Simulation::new(spec)?;
        sim.make_tolerant();
        let stream = nashtrack_core::seed::SeedStream::new(faults.seed, 5, 0);
        sim.faults = Some((
            LinkFaults {
                delay: faults.delay.max(1),
                ..faults
            },
            stream,
        ));
        Ok(sim)
    }

    /// The virtual clock's reading.
    pub fn clock(&self) -> Duration {
        self.clock
    }

    /// What the link faults did so far.
    pub fn link_stats(&self) -> LinkStats {
        self.stats
    }

    /// Delivers an iterate from `from` to `to` now, later or never.
    pub(crate) fn send(
        &mut self,
        from: PlayerId,
        to: PlayerId,
        k: u64,
        s: u32,
    ) -> Result<(), SimError> {
        self.stats.sent += 1;
        if !self.up[to.index()] {
            // Nobody is listening: the message is lost.
            return Ok(());
        }
        if let Some((f, rng)) = &mut self.faults {
            // Two draws per message whatever happens, so the fault pattern
            // of one link does not shift with another link's outcomes.
            let (a, b) = (rng.next_f64(), rng.next_f64());
            if a < f.drop {
                self.stats.dropped += 1;
                return Ok(());
            }
            if b < f.late {
                self.stats.delayed += 1;
                let due = self.round + f.delay as u64;
                self.inflight.push(InFlight {
                    due,
                    from,
                    to,
                    k,
                    s,
                    x: self.scratch.clone(),
                });
                return Ok(());
            }
        }
        match self.players[to.index()].handle_iterate(from, k, s, &self.scratch) {
            Ok(()) => self.attack(Some(Delivered { to, from, k, s })),
            // Past deadlines a neighbour can run more than one step ahead;
            // its iterate is then dropped, as the network runtime does.
            Err(_) if self.tolerant() => {
                self.stats.rejected += 1;
                Ok(())
            }
            Err(why) => Err(SimError::Rejected {
                what: format!("{to}"),
                from,
                why,
            }),
        }
    }

    /// One pass of delivery is over: the clock moves by [`PASS`] and every
    /// running player sees it (a wait that just began is timed from now).
    pub(crate) fn tick_clock(&mut self) {
        self.clock += PASS;
        for i in 0..self.players.len() {
            if self.up[i] {
                self.players[i].handle_timeout(self.clock);
            }
        }
    }

    /// No message can move: the virtual clock jumps to the earliest pending
    /// deadline (a player's step, or the coordinator's report deadline),
    /// which passes for whoever it is due for, and the coordinator's timeout
    /// may complete the tick; then delayed iterates due by now arrive.
    /// Returns whether anything happened, and a row if one completed.
    pub(crate) fn deadline(&mut self) -> (bool, Option<Row>) {
        self.tick_clock();
        let due = (0..self.players.len())
            .filter(|&i| self.up[i])
            .filter_map(|i| self.players[i].poll_timeout())
            .chain(self.coordinator.poll_timeout())
            .min();
        if let Some(at) = due {
            self.clock = self.clock.max(at);
        }
        let mut fired = false;
        for i in 0..self.players.len() {
            if self.up[i] {
                self.players[i].handle_timeout(self.clock);
                fired |= self.drain_events(i);
            }
        }
        let row = self.coordinator.handle_timeout(self.clock);
        if fired {
            self.stats.deadlines += 1;
        }
        self.round += 1;
        let round = self.round;
        let due: Vec<InFlight> = {
            let (due, later): (Vec<InFlight>, Vec<InFlight>) = std::mem::take(&mut self.inflight)
                .into_iter()
                .partition(|m| m.due <= round);
            self.inflight = later;
            due
        };
        let delivered = !due.is_empty();
        for m in due {
            let taken = self.up[m.to.index()]
                && self.players[m.to.index()]
                    .handle_iterate(m.from, m.k, m.s, &m.x)
                    .is_ok();
            if !taken {
                self.stats.arrived_stale += 1;
            }
        }
        (
            fired || delivered || row.is_some() || !self.inflight.is_empty(),
            row,
        )
    }
}
