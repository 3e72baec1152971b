//! Deterministic in-process simulator: the players and the coordinator of
//! `nashtrack-core` driven through an in-memory, lossless network.
//!
//! # Layout
//!
//! - [`Simulation`]: owns every player and the coordinator, delivers each
//!   message at once, in id order. Same settings and seed, same bits.
//! - [`trace`]: the trace CSV shared by every driver (`sim`, the networked
//!   coordinator, the compose demo).
//!
//! A tick allocates nothing: messages are copied from the sender's buffer
//! into one scratch vector and from there into the receivers' inboxes.

pub mod trace;

use nashtrack_core::{
    Coordinator, CoordinatorError, Player, PlayerId, Rejected, Row, RunSpec, Transmit,
};

/// Why a simulation stopped early.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Coordinator(#[from] CoordinatorError),
    /// The lossless simulator never produces a message a state machine
    /// rejects; this would be a bug in the core or the driver.
    #[error("internal error: {what} rejected a message from {from}: {why}")]
    Rejected {
        what: String,
        from: PlayerId,
        why: Rejected,
    },
    #[error("internal error: the run stalled at tick {0} with reports missing")]
    Stalled(u64),
}

/// What a driver calls back with after each trace row.
pub trait Observer {
    /// Called once per tick, after every report of tick `row.k` is in. The
    /// coordinator gives access to the reference and to the reports.
    fn row(&mut self, row: &Row, coordinator: &Coordinator);
}

impl<F: FnMut(&Row, &Coordinator)> Observer for F {
    fn row(&mut self, row: &Row, coordinator: &Coordinator) {
        self(row, coordinator)
    }
}

/// All the state machines of one run.
#[derive(Debug)]
pub struct Simulation {
    players: Vec<Player>,
    neighbours: Vec<Vec<PlayerId>>,
    coordinator: Coordinator,
    scratch: Vec<f64>,
    started: bool,
}

enum Outgoing {
    Iterate { k: u64, s: u32 },
    Row(Option<Row>),
}

impl Simulation {
    pub fn new(spec: &RunSpec) -> Result<Self, SimError> {
        let players: Vec<Player> = spec.ids().map(|i| spec.player(i)).collect();
        let neighbours = spec
            .ids()
            .map(|i| spec.graph.neighbours(i).iter().map(|&(j, _)| j).collect())
            .collect();
        Ok(Simulation {
            players,
            neighbours,
            coordinator: spec.coordinator()?,
            scratch: vec![0.0; spec.game.shape().len()],
            started: false,
        })
    }

    /// Runs every tick, calling `observer` after each row.
    pub fn run(&mut self, observer: &mut dyn Observer) -> Result<(), SimError> {
        while let Some(row) = self.step()? {
            observer.row(&row, &self.coordinator);
        }
        Ok(())
    }

    /// Runs the next tick (tick 0 first) and returns its row, or `None`
    /// when every tick has run.
    pub fn step(&mut self) -> Result<Option<Row>, SimError> {
        let tick = if self.started {
            match self.coordinator.next_tick()? {
                Some(t) => t,
                None => return Ok(None),
            }
        } else {
            self.started = true;
            self.coordinator.start()?
        };
        for p in &mut self.players {
            p.handle_tick(tick.k, tick.t)
                .map_err(|why| SimError::Rejected {
                    what: format!("{}", p.id()),
                    from: p.id(),
                    why,
                })?;
        }
        let mut row = None;
        loop {
            let mut progressed = false;
            for i in 0..self.players.len() {
                while let Some(out) = self.poll(i)? {
                    progressed = true;
                    match out {
                        Outgoing::Iterate { k, s } => {
                            let from = PlayerId(i as u32);
                            for &j in &self.neighbours[i] {
                                self.players[j.index()]
                                    .handle_iterate(from, k, s, &self.scratch)
                                    .map_err(|why| SimError::Rejected {
                                        what: format!("{j}"),
                                        from,
                                        why,
                                    })?;
                            }
                        }
                        Outgoing::Row(r) => row = row.or(r),
                    }
                }
            }
            if !progressed {
                break;
            }
        }
        row.map(Some).ok_or(SimError::Stalled(tick.k))
    }

    /// Takes player `i`'s next message: an iterate is copied to the scratch
    /// buffer for delivery, a report goes straight to the coordinator.
    fn poll(&mut self, i: usize) -> Result<Option<Outgoing>, SimError> {
        let from = PlayerId(i as u32);
        Ok(match self.players[i].poll_transmit() {
            None => None,
            Some(Transmit::Iterate { k, s, x }) => {
                self.scratch.copy_from_slice(x);
                Some(Outgoing::Iterate { k, s })
            }
            Some(Transmit::Report { k, x }) => {
                let r = self.coordinator.handle_report(from, k, x).map_err(|why| {
                    SimError::Rejected {
                        what: "the coordinator".into(),
                        from,
                        why,
                    }
                })?;
                Some(Outgoing::Row(r))
            }
            Some(Transmit::Diverged { k, s }) => {
                return Err(self.coordinator.handle_diverged(from, k, s).into())
            }
        })
    }

    pub fn coordinator(&self) -> &Coordinator {
        &self.coordinator
    }

    pub fn players(&self) -> &[Player] {
        &self.players
    }
}

/// Runs a whole simulation and returns every row (convenience for tests
/// and the report generator).
pub fn run_rows(spec: &RunSpec) -> Result<Vec<Row>, SimError> {
    let mut sim = Simulation::new(spec)?;
    let mut rows = Vec::with_capacity(spec.settings.ticks as usize + 1);
    sim.run(&mut |r: &Row, _: &Coordinator| rows.push(*r))?;
    Ok(rows)
}
