//! The watcher's view of a run: a pure state machine, like the core's,
//! that takes [`Observation`]s (what the coordinator publishes, checked
//! here) with the driver's clock reading and answers what a page shows. It
//! thins on its own: the error curve keeps at most [`CURVE_POINTS`] points
//! (every `stride`-th tick, the stride doubling as the run grows), trails
//! keep [`TRAIL_SECONDS`] of run time, so a run at thousands of ticks per
//! second costs a page no more than a slow one.
//!
//! Anything observed is hostile until checked (on an open bus anyone can
//! publish on the run's keys): a refused observation leaves the view as it
//! was and is counted in `rejected`.

use std::collections::VecDeque;
use std::time::Duration;

use serde::Serialize;

pub use nashtrack_core::observe::{
    AggregateView, Observation, PlaneSet, RunStatus, Snapshot, MAX_INPUTS, MAX_SETS_PER_PLAYER,
};

/// Most points of the error curve a view keeps.
pub const CURVE_POINTS: usize = 1500;
/// How much run time (`t`) a player's trail covers.
pub const TRAIL_SECONDS: f64 = 20.0;
/// Run time between two points of a trail.
pub const TRAIL_STEP: f64 = 0.25;
/// Most players whose trails a view keeps.
pub const MAX_TRAILS: usize = 200;
/// Most players a view accepts: the most a run may have.
pub use nashtrack_core::settings::MAX_PLAYERS;
/// How long a watcher waits for any sign of the run before it says it
/// cannot reach it.
pub const REACH_TIMEOUT: Duration = Duration::from_secs(10);
/// Longest text (settings, game, reason) a view keeps, in bytes.
pub const MAX_TEXT: usize = 64 * 1024;

/// Why an observation was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Refused {
    /// A value is not finite or out of range.
    #[error("{0}")]
    Invalid(&'static str),
    /// A tick at or before the latest one.
    #[error("tick {k} is not after the latest, {latest}")]
    Stale {
        /// The tick refused.
        k: u64,
        /// The latest tick.
        latest: u64,
    },
}

/// Where a run is.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "phase", rename_all = "snake_case")]
pub enum Phase {
    /// Nothing seen yet, or players starting.
    Waiting,
    /// Ticks are coming.
    Running,
    /// The coordinator went away without saying the run ended.
    CoordinatorGone,
    /// The run ended.
    Ended {
        /// Whether it completed.
        ok: bool,
        /// Why it stopped.
        reason: String,
    },
}

/// One player's line of the table.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct PlayerLine {
    /// The player.
    pub id: u32,
    /// Not lost, as far as the coordinator knows.
    pub alive: bool,
    /// The last tick it reported.
    pub last_reported: Option<u64>,
    /// Messages it says it dropped.
    pub drops: u64,
}

/// The error curve, thinned: every `stride`-th tick.
#[derive(Clone, Debug, PartialEq)]
struct Curve {
    stride: u64,
    /// Bumped when the curve is thinned (a page must reload it).
    generation: u64,
    /// `[t, tracking, consensus]` at ticks that are multiples of `stride`.
    points: Vec<([f64; 3], u64)>,
}

impl Curve {
    fn push(&mut self, k: u64, p: [f64; 3]) {
        if k % self.stride != 0 {
            return;
        }
        self.points.push((p, k));
        if self.points.len() > CURVE_POINTS {
            self.stride = self.stride.saturating_mul(2);
            let stride = self.stride;
            self.points.retain(|&(_, k)| k % stride == 0);
            self.generation += 1;
        }
    }
}

/// What a page has already been sent.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Cursor {
    generation: Option<u64>,
    sent: usize,
}

/// The plane of a 2-D game: players, their equilibrium targets, trails.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Plane {
    /// Player `i`'s strategy at `2i`, `2i + 1`.
    pub own: Vec<f64>,
    /// `x*(t)`, laid out the same way.
    pub target: Vec<f64>,
    /// The players' local sets at the latest tick (constrained games).
    pub sets: Vec<PlaneSet>,
    /// Each player's recent strategies `[x0, y0, x1, y1, ...]`, oldest
    /// first (empty above [`MAX_TRAILS`] players).
    pub trails: Vec<Vec<f64>>,
}

/// New points of the error curve for a page.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CurvePart {
    /// `true`: these are all the points (the page drops what it has).
    pub reset: bool,
    /// Every `stride`-th tick is kept.
    pub stride: u64,
    /// `[t, tracking, consensus]`.
    pub points: Vec<[f64; 3]>,
}

/// The latest state (`GET /state`, and the head of every page update).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct State {
    /// What is watched (`run 0000000000000001`, or a trace file).
    pub source: String,
    /// Where the run is.
    #[serde(flatten)]
    pub phase: Phase,
    /// The latest tick.
    pub k: Option<u64>,
    /// Its instant.
    pub t: Option<f64>,
    /// Its tracking error.
    pub tracking_error: Option<f64>,
    /// Its consensus error.
    pub consensus_error: Option<f64>,
    /// Ticks per second of wall time, over the last two seconds.
    pub ticks_per_second: f64,
    /// Ticks of the run (when known).
    pub ticks: Option<u64>,
    /// Players ready, before tick 0.
    pub ready: Option<u32>,
    /// Real time: ticks whose reports were late.
    pub missed_deadlines: u64,
    /// Ticks completed without every report.
    pub degraded_ticks: u64,
    /// Messages the coordinator dropped.
    pub coordinator_drops: u64,
    /// The players.
    pub players: Vec<PlayerLine>,
    /// Observations refused as malformed.
    pub rejected: u64,
    /// A game with inputs: each one's name and its value at the latest
    /// tick (docs/inputs.md).
    pub inputs: Vec<(String, f64)>,
    /// Aggregative games: the aggregate, its equilibrium value, the
    /// trackers' spread and a sample of players (docs/aggregative.md).
    pub aggregate: Option<AggregateView>,
    /// Something the person watching should know (e.g. the run cannot be
    /// reached).
    pub notice: Option<String>,
}

/// One update for a page: the state, the settings, new curve points and
/// the plane.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Update {
    /// The latest state.
    pub state: State,
    /// The game's description (when known).
    pub game: Option<String>,
    /// The settings as a run file (when known).
    pub settings: Option<String>,
    /// `N d` entries per estimate, `d` per player (when known).
    pub dim: Option<u32>,
    /// New points of the error curve.
    pub curve: CurvePart,
    /// 2-D games: the plane.
    pub plane: Option<Plane>,
}

/// The watcher's view of one run: folds observations, answers pages.
#[derive(Debug)]
pub struct View {
    source: String,
    opened: Duration,
    status: Option<RunStatus>,
    phase: Phase,
    latest: Option<Snapshot>,
    curve: Curve,
    players: Vec<PlayerLine>,
    trails: Vec<VecDeque<[f64; 3]>>,
    rate: VecDeque<(Duration, u64)>,
    rejected: u64,
    seen: bool,
}

fn cap(mut s: String) -> String {
    if s.len() > MAX_TEXT {
        let mut end = MAX_TEXT;
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        s.truncate(end);
        s.push_str(" [cut]");
    }
    s
}

impl View {
    /// A view of `source`, opened when the driver's clock read `now`.
    pub fn new(source: impl Into<String>, now: Duration) -> View {
        View {
            source: source.into(),
            opened: now,
            status: None,
            phase: Phase::Waiting,
            latest: None,
            curve: Curve {
                stride: 1,
                generation: 0,
                points: Vec::new(),
            },
            players: Vec::new(),
            trails: Vec::new(),
            rate: VecDeque::new(),
            rejected: 0,
            seen: false,
        }
    }

    /// Folds in one observation made at `now`; a refused one changes
    /// nothing but the count of refusals.
    pub fn handle(&mut self, o: Observation, now: Duration) -> Result<(), Refused> {
        let r = match o {
            Observation::Rows(rows) => self.rows(rows, now),
            Observation::Status(s) => self.status(s),
            Observation::Stop { ok, reason } => {
                self.phase = Phase::Ended {
                    ok,
                    reason: cap(reason),
                };
                Ok(())
            }
            Observation::Coordinator(alive) => {
                if !alive && matches!(self.phase, Phase::Running | Phase::Waiting) && self.seen {
                    self.phase = Phase::CoordinatorGone;
                }
                Ok(())
            }
        };
        match &r {
            Ok(()) => self.seen = true,
            Err(_) => self.rejected += 1,
        }
        r
    }

    /// Players the view knows of: from the status, else from the rows.
    fn players_known(&self) -> Option<usize> {
        self.status.as_ref().map(|s| s.players as usize)
    }

    fn check_row(&self, s: &Snapshot, latest: Option<u64>) -> Result<(), Refused> {
        if let Some(latest) = latest.filter(|&l| s.k <= l) {
            return Err(Refused::Stale { k: s.k, latest });
        }
        let finite = |v: f64| v.is_finite() && v >= 0.0;
        if !s.t.is_finite() || !finite(s.tracking_error) || !finite(s.consensus_error) {
            return Err(Refused::Invalid("a row's time or errors are not finite"));
        }
        if s.own.len() != s.target.len() || s.own.len() % 2 != 0 {
            return Err(Refused::Invalid("a row's strategies do not pair up"));
        }
        if !s.own.iter().chain(&s.target).all(|v| v.is_finite()) {
            return Err(Refused::Invalid("a row's strategies are not finite"));
        }
        let inputs = self
            .status
            .as_ref()
            .map_or(MAX_INPUTS, |st| st.inputs.len());
        if s.inputs.len() > inputs || !s.inputs.iter().all(|v| v.is_finite()) {
            return Err(Refused::Invalid("a row's inputs are not the run's"));
        }
        let n = self.players_known().unwrap_or(MAX_PLAYERS);
        if s.own.len() / 2 > n
            || (self.players_known().is_some() && !s.own.is_empty() && s.own.len() / 2 != n)
        {
            return Err(Refused::Invalid(
                "a row's strategies are not one per player",
            ));
        }
        if s.sets.len() > MAX_SETS_PER_PLAYER * n.max(1)
            || s.sets
                .iter()
                .any(|p| p.player() as usize >= n || !p.is_sane())
        {
            return Err(Refused::Invalid(
                "a row's sets are not sets of this run's players",
            ));
        }
        if let Some(a) = &s.aggregate {
            if !a.is_sane(self.players_known()) {
                return Err(Refused::Invalid(
                    "a row's aggregate is not finite or not of this run's players",
                ));
            }
        }
        if s.lost.iter().any(|&i| i as usize >= n) || !s.lost.windows(2).all(|w| w[0] < w[1]) {
            return Err(Refused::Invalid(
                "a row's lost players are not players, in order",
            ));
        }
        if let Some(st) = &self.status {
            if s.k > st.ticks {
                return Err(Refused::Invalid("a row beyond the run's last tick"));
            }
        }
        Ok(())
    }

    fn rows(&mut self, rows: Vec<Snapshot>, now: Duration) -> Result<(), Refused> {
        // All or nothing: check the whole batch first.
        let mut latest = self.latest.as_ref().map(|s| s.k);
        for s in &rows {
            self.check_row(s, latest)?;
            latest = Some(s.k);
        }
        for s in rows {
            self.fold(&s);
            self.latest = Some(s);
        }
        if let Some(k) = latest {
            self.rate.push_back((now, k));
            while self
                .rate
                .front()
                .is_some_and(|&(w, _)| now.saturating_sub(w) > Duration::from_secs(2))
            {
                self.rate.pop_front();
            }
        }
        if self.phase == Phase::Waiting && self.latest.is_some() {
            self.phase = Phase::Running;
        }
        Ok(())
    }

    /// One checked row into the curve, the table and the trails.
    fn fold(&mut self, s: &Snapshot) {
        self.curve
            .push(s.k, [s.t, s.tracking_error, s.consensus_error]);
        let n = self.players_known().unwrap_or(s.own.len() / 2);
        if self.players.len() < n {
            self.players = (0..n as u32)
                .map(|id| PlayerLine {
                    id,
                    alive: true,
                    ..Default::default()
                })
                .collect();
        }
        let mut lost = s.lost.iter().peekable();
        for p in &mut self.players {
            let is_lost = lost.next_if(|&&i| i == p.id).is_some();
            p.alive = !is_lost;
            if !is_lost {
                p.last_reported = Some(s.k);
            }
        }
        let players = s.own.len() / 2;
        if players == 0 || players > MAX_TRAILS {
            self.trails.clear();
            return;
        }
        self.trails.resize_with(players, VecDeque::new);
        for (i, trail) in self.trails.iter_mut().enumerate() {
            let due = trail
                .back()
                .is_none_or(|p| s.t - p[0] >= TRAIL_STEP * 0.999);
            if due {
                trail.push_back([s.t, s.own[2 * i], s.own[2 * i + 1]]);
            }
            while trail.front().is_some_and(|p| p[0] < s.t - TRAIL_SECONDS) {
                trail.pop_front();
            }
        }
    }

    fn status(&mut self, s: RunStatus) -> Result<(), Refused> {
        let n = s.players as usize;
        if n == 0 || n > MAX_PLAYERS || s.dim == 0 {
            return Err(Refused::Invalid("a status with no players or too many"));
        }
        if !s.h.is_finite() || s.h <= 0.0 {
            return Err(Refused::Invalid("a status with a bad sampling period"));
        }
        if s.player_drops.len() != n || s.lost.iter().any(|&i| i >= s.players) {
            return Err(Refused::Invalid("a status whose players do not add up"));
        }
        if let Some(old) = &self.status {
            if old.players != s.players || old.dim != s.dim || old.ticks != s.ticks {
                return Err(Refused::Invalid("a status of another run shape"));
            }
        }
        if self.players.len() != n {
            self.players = (0..s.players)
                .map(|id| PlayerLine {
                    id,
                    alive: true,
                    ..Default::default()
                })
                .collect();
        }
        for (p, &d) in self.players.iter_mut().zip(&s.player_drops) {
            p.drops = d;
            p.alive = !s.lost.contains(&p.id);
        }
        if s.inputs.len() > MAX_INPUTS {
            return Err(Refused::Invalid("a status with too many inputs"));
        }
        self.status = Some(RunStatus {
            game: cap(s.game),
            settings: cap(s.settings),
            inputs: s.inputs.into_iter().map(cap).collect(),
            ..s
        });
        Ok(())
    }

    /// Bytes that were not a message of the run arrived: counted as a
    /// refusal (a sign of a hostile or mismatched publisher).
    pub fn count_refused(&mut self) {
        self.rejected += 1;
    }

    /// Players the view knows of.
    pub fn players(&self) -> usize {
        self.players.len()
    }

    /// Nothing of the run seen `REACH_TIMEOUT` after the view opened.
    pub fn unreached(&self, now: Duration) -> bool {
        !self.seen && now.saturating_sub(self.opened) >= REACH_TIMEOUT
    }

    /// Where the run is.
    pub fn phase(&self) -> &Phase {
        &self.phase
    }

    /// Ticks per second over the last two seconds of `now`.
    fn rate(&self) -> f64 {
        match (self.rate.front(), self.rate.back()) {
            (Some(&(w0, k0)), Some(&(w1, k1))) if w1 > w0 + Duration::from_millis(200) => {
                (k1 - k0) as f64 / (w1 - w0).as_secs_f64()
            }
            _ => 0.0,
        }
    }

    /// The latest state, at `now`.
    pub fn state(&self, now: Duration) -> State {
        let st = self.status.as_ref();
        let row = self.latest.as_ref();
        let notice = if self.unreached(now) {
            Some(format!(
                "nothing of {} seen after {} s: check the run id and --connect (a router, or the coordinator's endpoint)",
                self.source,
                REACH_TIMEOUT.as_secs()
            ))
        } else {
            None
        };
        State {
            source: self.source.clone(),
            phase: self.phase.clone(),
            k: row.map(|r| r.k),
            t: row.map(|r| r.t),
            tracking_error: row.map(|r| r.tracking_error),
            consensus_error: row.map(|r| r.consensus_error),
            ticks_per_second: self.rate(),
            ticks: st.map(|s| s.ticks),
            ready: st.filter(|s| !s.started).map(|s| s.ready),
            missed_deadlines: st.map_or(0, |s| s.missed_deadlines),
            degraded_ticks: st.map_or(0, |s| s.degraded_ticks),
            coordinator_drops: st.map_or(0, |s| s.coordinator_drops),
            players: self.players.clone(),
            rejected: self.rejected,
            inputs: match (st, row) {
                (Some(st), Some(r)) => st
                    .inputs
                    .iter()
                    .cloned()
                    .zip(r.inputs.iter().copied())
                    .collect(),
                _ => Vec::new(),
            },
            aggregate: row.and_then(|r| r.aggregate.clone()),
            notice,
        }
    }

    /// What a page has not been sent yet (`cursor` says what it has), and
    /// the state at `now`.
    pub fn update(&self, cursor: &mut Cursor, now: Duration) -> Update {
        let reset = cursor.generation != Some(self.curve.generation);
        let from = if reset {
            0
        } else {
            cursor.sent.min(self.curve.points.len())
        };
        let points: Vec<[f64; 3]> = self.curve.points[from..].iter().map(|p| p.0).collect();
        cursor.generation = Some(self.curve.generation);
        cursor.sent = self.curve.points.len();
        let plane = self
            .latest
            .as_ref()
            .filter(|s| !s.own.is_empty())
            .map(|s| Plane {
                own: s.own.clone(),
                target: s.target.clone(),
                sets: s.sets.clone(),
                trails: self
                    .trails
                    .iter()
                    .map(|t| t.iter().flat_map(|p| [p[1], p[2]]).collect())
                    .collect(),
            });
        let st = self.status.as_ref();
        Update {
            state: self.state(now),
            game: st.map(|s| s.game.clone()),
            settings: st.map(|s| s.settings.clone()),
            dim: st.map(|s| s.dim),
            curve: CurvePart {
                reset,
                stride: self.curve.stride,
                points,
            },
            plane,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn row(k: u64) -> Snapshot {
        Snapshot {
            k,
            t: k as f64 * 0.01,
            tracking_error: 1.0 / (k + 1) as f64,
            consensus_error: 0.5 / (k + 1) as f64,
            degraded: false,
            lost: vec![],
            own: vec![k as f64, 0.0, 0.0, k as f64],
            target: vec![1.0, 1.0, 2.0, 2.0],
            sets: Vec::new(),
            inputs: Vec::new(),
            aggregate: None,
        }
    }

    /// A started run's status.
    pub(crate) fn status(players: u32) -> RunStatus {
        RunStatus {
            players,
            dim: 2,
            ticks: 100_000,
            h: 0.01,
            steps: 10,
            realtime: false,
            game: "robots".into(),
            settings: "eps = 0.05".into(),
            ready: players,
            started: true,
            rows: 0,
            missed_deadlines: 0,
            degraded_ticks: 0,
            coordinator_drops: 0,
            player_drops: vec![0; players as usize],
            lost: vec![],
            inputs: vec![],
        }
    }

    const NOW: Duration = Duration::from_secs(1);

    #[test]
    fn a_game_s_inputs_are_shown_by_name_and_rows_with_others_refused() {
        let mut v = View::new("run 1", Duration::ZERO);
        let mut st = status(2);
        st.inputs = vec!["bx".into(), "by".into()];
        v.handle(Observation::Status(st), NOW).unwrap();
        let mut r = row(0);
        r.inputs = vec![12.5, 10.0];
        v.handle(Observation::Rows(vec![r]), NOW).unwrap();
        assert_eq!(
            v.state(NOW).inputs,
            vec![("bx".to_string(), 12.5), ("by".to_string(), 10.0)]
        );
        for bad in [vec![1.0, 2.0, 3.0], vec![f64::NAN, 1.0]] {
            let mut r = row(1);
            r.inputs = bad;
            assert!(v.handle(Observation::Rows(vec![r]), NOW).is_err());
        }
        assert_eq!(v.state(NOW).k, Some(0), "the refused rows changed nothing");
    }

    #[test]
    fn the_curve_is_thinned_and_pages_get_only_what_is_new() {
        let mut v = View::new("run 1", Duration::ZERO);
        v.handle(Observation::Status(status(2)), NOW).unwrap();
        let mut page = Cursor::default();
        v.handle(Observation::Rows((0..10).map(row).collect()), NOW)
            .unwrap();
        let u = v.update(&mut page, NOW);
        assert!(u.curve.reset);
        assert_eq!(u.curve.points.len(), 10);
        v.handle(Observation::Rows((10..13).map(row).collect()), NOW)
            .unwrap();
        let u = v.update(&mut page, NOW);
        assert!(!u.curve.reset);
        assert_eq!(u.curve.points.len(), 3);
        assert_eq!(u.curve.points[0][0], 10.0 * 0.01);
        // Many more ticks: never more than CURVE_POINTS kept, and the
        // page is told to start over when the stride changes.
        v.handle(Observation::Rows((13..20_000).map(row).collect()), NOW)
            .unwrap();
        assert!(v.curve.points.len() <= CURVE_POINTS);
        assert!(v.curve.points.iter().all(|&(_, k)| k % v.curve.stride == 0));
        assert!(v.curve.stride >= 16);
        let u = v.update(&mut page, NOW);
        assert!(u.curve.reset);
        assert_eq!(u.curve.points.len(), v.curve.points.len());
        assert_eq!(u.curve.points[0], [0.0, 1.0, 0.5], "tick 0 is always kept");
        assert_eq!(u.state.k, Some(19_999));
    }

    #[test]
    fn an_aggregative_run_shows_its_aggregate_and_a_sample_and_a_bad_one_is_refused() {
        let view = AggregateView {
            mean: vec![0.8],
            target: vec![0.75],
            spread: 0.01,
            sample: vec![0, 1],
            own: vec![0.7, 0.9],
            star: vec![0.72, 0.88],
        };
        let mut v = View::new("run 1", Duration::ZERO);
        let good = Snapshot {
            own: vec![],
            target: vec![],
            aggregate: Some(view.clone()),
            ..row(0)
        };
        v.handle(Observation::Rows(vec![good]), NOW).unwrap();
        assert_eq!(v.state(NOW).aggregate, Some(view.clone()));
        for bad in [
            AggregateView {
                spread: f64::NAN,
                ..view.clone()
            },
            AggregateView {
                own: vec![0.7],
                ..view.clone()
            },
            AggregateView {
                target: vec![],
                ..view.clone()
            },
        ] {
            let row = Snapshot {
                own: vec![],
                target: vec![],
                aggregate: Some(bad),
                ..row(1)
            };
            assert!(v.handle(Observation::Rows(vec![row]), NOW).is_err());
        }
        assert_eq!(v.state(NOW).k, Some(0));
    }

    #[test]
    fn trails_cover_twenty_seconds_of_run_time() {
        let mut v = View::new("run 1", Duration::ZERO);
        let row = |k: u64| Snapshot {
            t: k as f64 * 0.1,
            ..row(k)
        };
        v.handle(Observation::Rows((0..1000).map(row).collect()), NOW)
            .unwrap();
        let u = v.update(&mut Cursor::default(), NOW);
        let plane = u.plane.unwrap();
        assert_eq!(plane.own, vec![999.0, 0.0, 0.0, 999.0]);
        assert_eq!(plane.trails.len(), 2);
        // A point every 3 ticks (0.3 s >= 0.25 s) over the last 20 s: 67
        // points of two numbers, the newest at tick 999.
        assert_eq!(plane.trails[0].len(), 2 * 67);
        assert_eq!(plane.trails[0][plane.trails[0].len() - 2], 999.0);
    }

    #[test]
    fn the_table_follows_lost_players_and_drops() {
        let mut v = View::new("run 1", Duration::ZERO);
        v.handle(Observation::Status(status(2)), NOW).unwrap();
        v.handle(Observation::Rows(vec![row(0)]), NOW).unwrap();
        let mut r = row(1);
        r.lost = vec![1];
        v.handle(Observation::Rows(vec![r]), NOW).unwrap();
        let mut s = status(2);
        s.player_drops = vec![3, 0];
        s.lost = vec![1];
        v.handle(Observation::Status(s), NOW).unwrap();
        let st = v.state(NOW);
        assert_eq!(st.players[0].last_reported, Some(1));
        assert_eq!(st.players[1].last_reported, Some(0));
        assert!(st.players[0].alive && !st.players[1].alive);
        assert_eq!(st.players[0].drops, 3);
        assert_eq!(st.phase, Phase::Running);
    }

    #[test]
    fn hostile_observations_are_refused_and_change_nothing() {
        let mut v = View::new("run 1", Duration::ZERO);
        v.handle(Observation::Status(status(2)), NOW).unwrap();
        v.handle(Observation::Rows(vec![row(5)]), NOW).unwrap();
        let before = v.update(&mut Cursor::default(), NOW);
        let bad = |f: fn(&mut Snapshot)| {
            let mut r = row(6);
            f(&mut r);
            Observation::Rows(vec![row(6), r])
        };
        let hostile = [
            Observation::Rows(vec![row(5)]),
            bad(|r| r.k = 6),
            bad(|r| r.tracking_error = f64::NAN),
            bad(|r| r.consensus_error = -1.0),
            bad(|r| r.t = f64::INFINITY),
            bad(|r| r.own.push(1.0)),
            bad(|r| {
                r.own.extend([1.0, 1.0]);
                r.target.extend([1.0, 1.0])
            }),
            bad(|r| r.own[0] = f64::NAN),
            bad(|r| {
                r.sets.push(PlaneSet::Ball {
                    player: 7,
                    c: [0.0, 0.0],
                    r: 1.0,
                })
            }),
            bad(|r| {
                r.sets.push(PlaneSet::Ball {
                    player: 0,
                    c: [0.0, 0.0],
                    r: f64::NAN,
                })
            }),
            bad(|r| {
                r.sets.push(PlaneSet::Half {
                    player: 1,
                    a: [0.0, 0.0],
                    b: 1.0,
                })
            }),
            bad(|r| r.lost = vec![2]),
            bad(|r| r.lost = vec![1, 0]),
            bad(|r| r.k = u64::MAX),
            Observation::Status(RunStatus {
                players: 0,
                ..status(2)
            }),
            Observation::Status(RunStatus {
                players: 3,
                ..status(3)
            }),
            Observation::Status(RunStatus {
                h: f64::NAN,
                ..status(2)
            }),
            Observation::Status(RunStatus {
                player_drops: vec![],
                ..status(2)
            }),
            Observation::Status(RunStatus {
                lost: vec![7],
                ..status(2)
            }),
            Observation::Status(RunStatus {
                players: u32::MAX,
                ..status(2)
            }),
        ];
        let n = hostile.len() as u64;
        for o in hostile {
            assert!(v.handle(o.clone(), NOW).is_err(), "{o:?}");
        }
        let mut after = v.update(&mut Cursor::default(), NOW);
        assert_eq!(after.state.rejected, n);
        after.state.rejected = 0;
        assert_eq!(after, before);
    }

    #[test]
    fn the_end_the_coordinator_gone_and_an_unreachable_run_show() {
        let mut v = View::new("run 1", Duration::ZERO);
        assert!(!v.unreached(Duration::from_secs(9)));
        assert!(v.unreached(REACH_TIMEOUT));
        assert!(v.state(REACH_TIMEOUT).notice.unwrap().contains("run 1"));
        v.handle(Observation::Rows(vec![row(0)]), NOW).unwrap();
        assert!(!v.unreached(Duration::from_secs(60)));
        v.handle(Observation::Coordinator(false), NOW).unwrap();
        assert_eq!(v.phase(), &Phase::CoordinatorGone);
        v.handle(
            Observation::Stop {
                ok: true,
                reason: "run complete".into(),
            },
            NOW,
        )
        .unwrap();
        assert_eq!(
            v.phase(),
            &Phase::Ended {
                ok: true,
                reason: "run complete".into()
            }
        );
    }

    #[test]
    fn the_tick_rate_is_measured_over_the_driver_clock() {
        let mut v = View::new("run 1", Duration::ZERO);
        for i in 0..10u64 {
            let batch = (i * 100..(i + 1) * 100).map(row).collect();
            v.handle(Observation::Rows(batch), Duration::from_millis(100 * i))
                .unwrap();
        }
        let rate = v.state(Duration::from_secs(1)).ticks_per_second;
        assert!((rate - 1000.0).abs() < 1e-9, "{rate}");
    }
}
