//! The coordinator (referee) state machine.
//!
//! It issues the sampling ticks `t_k = k h`, collects every player's
//! report `x^i_k`, and computes the errors against the reference Nash
//! equilibrium. It does no IO and reads no clock: the driver decides when
//! to call [`Coordinator::next_tick`] (at once in lockstep, on a timer in
//! real time).
//!
//! ```text
//!   start() ─► Tick 0 ─► reports ─► Row 0 ─► next_tick() ─► Tick 1 ─► ...
//! ```
//!
//! Reports are stored per player and reduced in id order once all are in,
//! so the errors have the same bits whatever order the reports arrived in.

use std::sync::Arc;

use crate::game::Game;
use crate::ids::{PlayerId, Shape};
use crate::player::Rejected;
use crate::solver::{NashSolver, SolveStatus, SolverError};

/// A sampling instant, broadcast to every player.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tick {
    pub k: u64,
    pub t: f64,
}

/// One line of the trace.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    pub k: u64,
    pub t: f64,
    /// `|x_k - 1_N (x) x*(t_k)|` over all `N * N * d` entries.
    pub tracking_error: f64,
    /// `|x_k - 1_N (x) mean_i x^i_k|`.
    pub consensus_error: f64,
}

/// Why a run cannot go on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CoordinatorError {
    #[error(transparent)]
    Solver(#[from] SolverError),
    #[error("{player}'s estimate diverged at tick {k}, correction step {s}; the step sizes are probably too large (see `nashtrack theory`)")]
    Diverged { player: PlayerId, k: u64, s: u32 },
}

/// The referee of one run.
#[derive(Debug)]
pub struct Coordinator {
    shape: Shape,
    ticks: u64,
    h: f64,
    /// Correction steps per tick: a player can diverge only at `s < tau`.
    tau: u32,
    solver: NashSolver,
    /// The tick whose reports are being collected.
    current: Option<Tick>,
    /// `N` reports of `N * d` entries, in id order.
    reports: Vec<f64>,
    received: Vec<bool>,
    missing: usize,
    /// `x*(t_k)` for the current tick.
    reference: Vec<f64>,
    mean: Vec<f64>,
    last_solve: SolveStatus,
}

impl Coordinator {
    /// A referee for `ticks` ticks of period `h` with `tau` correction
    /// steps each (validated by the caller).
    pub fn new(
        game: Arc<dyn Game>,
        ticks: u64,
        h: f64,
        tau: u32,
    ) -> Result<Self, CoordinatorError> {
        let shape = game.shape();
        let n = shape.len();
        Ok(Coordinator {
            shape,
            ticks,
            h,
            tau,
            solver: NashSolver::new(game)?,
            current: None,
            reports: vec![0.0; shape.players * n],
            received: vec![false; shape.players],
            missing: 0,
            reference: vec![0.0; n],
            mean: vec![0.0; n],
            last_solve: SolveStatus {
                iterations: 0,
                residual: 0.0,
            },
        })
    }

    /// Number of ticks after tick 0.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Tick 0: every player reports its initial estimate.
    pub fn start(&mut self) -> Result<Tick, CoordinatorError> {
        self.begin(0)
    }

    fn begin(&mut self, k: u64) -> Result<Tick, CoordinatorError> {
        // t_k = k h, computed from k rather than accumulated.
        let tick = Tick {
            k,
            t: k as f64 * self.h,
        };
        self.last_solve = self.solver.solve(tick.t, &mut self.reference)?;
        self.current = Some(tick);
        self.received.fill(false);
        self.missing = self.shape.players;
        Ok(tick)
    }

    /// The tick after the one just completed, or `None` when the run is over.
    pub fn next_tick(&mut self) -> Result<Option<Tick>, CoordinatorError> {
        match self.current {
            Some(t) if self.missing == 0 && t.k < self.ticks => self.begin(t.k + 1).map(Some),
            _ => Ok(None),
        }
    }

    /// The tick being collected.
    pub fn current(&self) -> Option<Tick> {
        self.current
    }

    /// Players whose report for the current tick is still missing.
    pub fn waiting_for(&self) -> impl Iterator<Item = PlayerId> + '_ {
        self.received
            .iter()
            .enumerate()
            .filter(|(_, r)| !**r)
            .map(|(i, _)| PlayerId(i as u32))
    }

    /// A player's report `x^i_k`. Returns the trace row once every report
    /// of the tick is in.
    pub fn handle_report(
        &mut self,
        from: PlayerId,
        k: u64,
        x: &[f64],
    ) -> Result<Option<Row>, Rejected> {
        let n = self.shape.len();
        if from.index() >= self.shape.players {
            return Err(Rejected::UnknownSender(from));
        }
        if x.len() != n {
            return Err(Rejected::WrongDimension {
                expected: n,
                got: x.len(),
            });
        }
        if !x.iter().all(|v| v.is_finite()) {
            return Err(Rejected::NonFinite);
        }
        let tick = self.check_tick(k, 0)?;
        let i = from.index();
        if self.received[i] {
            return Err(Rejected::Duplicate { k, s: 0 });
        }
        self.reports[i * n..(i + 1) * n].copy_from_slice(x);
        self.received[i] = true;
        self.missing -= 1;
        Ok((self.missing == 0).then(|| self.row(tick)))
    }

    /// The current tick's deadline has passed with reports missing: the
    /// tick is completed with each missing player's last report (its slot
    /// still holds it), and those players are returned. `None` when nothing
    /// is missing, or during tick 0 (there is no last report yet).
    pub fn force_row(&mut self) -> Option<(Row, Vec<PlayerId>)> {
        let tick = self.current?;
        if tick.k == 0 || self.missing == 0 {
            return None;
        }
        let missing: Vec<PlayerId> = self.waiting_for().collect();
        self.received.fill(true);
        self.missing = 0;
        Some((self.row(tick), missing))
    }

    /// Player `i`'s latest report (its initial estimate before tick 0 ends).
    pub fn last_report(&self, i: PlayerId) -> Option<&[f64]> {
        let n = self.shape.len();
        (i.index() < self.shape.players).then(|| &self.reports[i.index() * n..(i.index() + 1) * n])
    }

    /// Refuses a message for any tick but the current one.
    fn check_tick(&self, k: u64, s: u32) -> Result<Tick, Rejected> {
        if k > self.ticks {
            return Err(Rejected::BeyondRun {
                k,
                last: self.ticks,
            });
        }
        let Some(tick) = self.current else {
            return Err(Rejected::Future { k, s });
        };
        if k < tick.k {
            return Err(Rejected::Stale { k, s });
        }
        if k > tick.k {
            return Err(Rejected::Future { k, s });
        }
        Ok(tick)
    }

    /// A player says its estimate diverged at tick `k`, step `s`: the run
    /// cannot go on. A player diverges only while correcting the current
    /// tick, at a step below `tau`, and only before it reported it, so
    /// anything else is refused (it cannot be a genuine message, and it
    /// must not end the run).
    pub fn handle_diverged(
        &self,
        from: PlayerId,
        k: u64,
        s: u32,
    ) -> Result<CoordinatorError, Rejected> {
        if from.index() >= self.shape.players {
            return Err(Rejected::UnknownSender(from));
        }
        if s >= self.tau {
            return Err(Rejected::BadStep { s, tau: self.tau });
        }
        self.check_tick(k, s)?;
        if self.received[from.index()] {
            return Err(Rejected::Duplicate { k, s });
        }
        Ok(CoordinatorError::Diverged { player: from, k, s })
    }

    fn row(&mut self, tick: Tick) -> Row {
        let n = self.shape.len();
        let players = self.shape.players;
        let mut tracking = 0.0;
        self.mean.fill(0.0);
        for x in self.reports.chunks_exact(n) {
            for ((m, v), r) in self.mean.iter_mut().zip(x).zip(&self.reference) {
                *m += v;
                let e = v - r;
                tracking += e * e;
            }
        }
        let inv = 1.0 / players as f64;
        self.mean.iter_mut().for_each(|m| *m *= inv);
        let mut consensus = 0.0;
        for x in self.reports.chunks_exact(n) {
            for (v, m) in x.iter().zip(&self.mean) {
                let e = v - m;
                consensus += e * e;
            }
        }
        Row {
            k: tick.k,
            t: tick.t,
            tracking_error: tracking.sqrt(),
            consensus_error: consensus.sqrt(),
        }
    }

    /// `x*(t_k)` of the current tick.
    pub fn reference(&self) -> &[f64] {
        &self.reference
    }

    /// All reports of the current tick, `N` blocks of `N * d`, in id order.
    pub fn reports(&self) -> &[f64] {
        &self.reports
    }

    /// How the last reference solve went.
    pub fn last_solve(&self) -> SolveStatus {
        self.last_solve
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::games::{build, ScenarioKind};

    #[test]
    fn errors_are_computed_in_id_order_whatever_the_arrival_order() {
        let game = build(ScenarioKind::Cournot, 3, 1, 0);
        let reports = [
            vec![1.0, 2.0, 3.0],
            vec![1.5, 2.5, 2.0],
            vec![0.1, 0.2, 0.3],
        ];
        let mut rows = Vec::new();
        for order in [[0usize, 1, 2], [2, 0, 1], [1, 2, 0]] {
            let mut c = Coordinator::new(game.clone(), 1, 0.1, 1).unwrap();
            c.start().unwrap();
            let mut row = None;
            for i in order {
                row = c.handle_report(PlayerId(i as u32), 0, &reports[i]).unwrap();
            }
            rows.push(row.unwrap());
        }
        assert!(rows
            .iter()
            .all(|r| r.tracking_error.to_bits() == rows[0].tracking_error.to_bits()));
        // Consensus error by hand: mean = [0.8666.., 1.5666.., 1.7666..].
        let mean: Vec<f64> = (0..3)
            .map(|j| reports.iter().map(|r| r[j]).sum::<f64>() / 3.0)
            .collect();
        let expect: f64 = reports
            .iter()
            .flat_map(|r| r.iter().zip(&mean).map(|(a, b)| (a - b) * (a - b)))
            .sum::<f64>()
            .sqrt();
        assert!((rows[0].consensus_error - expect).abs() < 1e-14);
    }

    #[test]
    fn a_forced_row_reuses_the_last_reports_of_missing_players() {
        let game = build(ScenarioKind::Cournot, 2, 1, 0);
        let mut c = Coordinator::new(game, 5, 0.1, 1).unwrap();
        c.start().unwrap();
        assert_eq!(c.force_row(), None, "no forcing during tick 0");
        c.handle_report(PlayerId(0), 0, &[1.0, 2.0]).unwrap();
        c.handle_report(PlayerId(1), 0, &[3.0, 4.0]).unwrap();
        c.next_tick().unwrap();
        assert_eq!(
            c.force_row().map(|r| r.1),
            Some(vec![PlayerId(0), PlayerId(1)])
        );
        c.next_tick().unwrap();
        c.handle_report(PlayerId(0), 2, &[1.5, 2.5]).unwrap();
        let (row, missing) = c.force_row().unwrap();
        assert_eq!(missing, vec![PlayerId(1)]);
        // Player 1 counts with its tick-0 report [3, 4].
        let mean = [2.25, 3.25];
        let expect = [[1.5, 2.5], [3.0, 4.0]]
            .iter()
            .flat_map(|x| x.iter().zip(&mean).map(|(a, b)| (a - b) * (a - b)))
            .sum::<f64>()
            .sqrt();
        assert!((row.consensus_error - expect).abs() < 1e-12);
        assert_eq!(c.last_report(PlayerId(1)), Some(&[3.0, 4.0][..]));
        assert_eq!(c.force_row(), None, "nothing left to force");
        assert_eq!(c.next_tick().unwrap().map(|t| t.k), Some(3));
    }

    #[test]
    fn bad_reports_are_rejected_and_do_not_count() {
        let game = build(ScenarioKind::Cournot, 2, 1, 0);
        let mut c = Coordinator::new(game, 5, 0.1, 1).unwrap();
        c.start().unwrap();
        assert_eq!(
            c.handle_report(PlayerId(0), 1, &[0.0, 0.0]),
            Err(Rejected::Future { k: 1, s: 0 })
        );
        assert_eq!(
            c.handle_report(PlayerId(9), 0, &[0.0, 0.0]),
            Err(Rejected::UnknownSender(PlayerId(9)))
        );
        assert_eq!(
            c.handle_report(PlayerId(0), 0, &[0.0]),
            Err(Rejected::WrongDimension {
                expected: 2,
                got: 1
            })
        );
        assert_eq!(
            c.handle_report(PlayerId(0), 0, &[f64::INFINITY, 0.0]),
            Err(Rejected::NonFinite)
        );
        assert_eq!(c.handle_report(PlayerId(0), 0, &[1.0, 1.0]), Ok(None));
        assert_eq!(
            c.handle_report(PlayerId(0), 0, &[1.0, 1.0]),
            Err(Rejected::Duplicate { k: 0, s: 0 })
        );
        assert_eq!(c.next_tick(), Ok(None), "no tick before every report is in");
        assert_eq!(c.waiting_for().collect::<Vec<_>>(), vec![PlayerId(1)]);
        assert!(c
            .handle_report(PlayerId(1), 0, &[1.0, 1.0])
            .unwrap()
            .is_some());
        assert_eq!(c.next_tick().unwrap().map(|t| t.k), Some(1));
        assert_eq!(
            c.handle_report(PlayerId(1), 0, &[1.0, 1.0]),
            Err(Rejected::Stale { k: 0, s: 0 })
        );
    }
}
