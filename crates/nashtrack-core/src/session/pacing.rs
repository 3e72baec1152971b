//! When the coordinator sends its ticks: in lockstep, each as soon as the
//! one before is complete; in real time (`realtime`), tick `k` no earlier
//! than `k h` after tick 0, and a tick completed after its successor's
//! instant is a missed deadline. Times are the driver's clock readings.

use std::time::Duration;

/// The coordinator's pacing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pacing {
    h: Duration,
    realtime: bool,
    /// When tick 0 went out.
    t0: Option<Duration>,
}

impl Pacing {
    /// Ticks `h` seconds apart (validated settings keep `ticks h` finite
    /// and bounded; an instant past `Duration::MAX` saturates); `realtime`
    /// paces them on the clock.
    pub fn new(h: f64, realtime: bool) -> Pacing {
        Pacing {
            h: Duration::try_from_secs_f64(h).unwrap_or(Duration::MAX),
            realtime,
            t0: None,
        }
    }

    /// Tick 0 went out at `now`.
    pub fn start(&mut self, now: Duration) {
        self.t0 = Some(now);
    }

    /// When tick 0 went out, once it has.
    pub fn started_at(&self) -> Option<Duration> {
        self.t0
    }

    /// Tick `k`'s instant in real time (`None` in lockstep, or before the
    /// start).
    fn instant(&self, k: u64) -> Option<Duration> {
        let t0 = self.t0.filter(|_| self.realtime)?;
        // As `Duration::mul_f64`, without its panic on overflow.
        let after = Duration::try_from_secs_f64(k as f64 * self.h.as_secs_f64());
        Some(t0.saturating_add(after.unwrap_or(Duration::MAX)))
    }

    /// When tick `k` goes out, asked at `now`: in real time its instant
    /// and when it counts as sent (the later of that and `now`); in
    /// lockstep `(None, now)`.
    pub fn due(&self, k: u64, now: Duration) -> (Option<Duration>, Duration) {
        match self.instant(k) {
            Some(at) => (Some(at), at.max(now)),
            None => (None, now),
        }
    }

    /// Whether tick `k`, completed at `now`, missed its deadline: in real
    /// time, completed after tick `k + 1`'s instant.
    pub fn missed(&self, k: u64, now: Duration) -> bool {
        self.instant(k.saturating_add(1)).is_some_and(|at| now > at)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn real_time_ticks_wait_for_their_instant_and_late_ones_are_missed() {
        let mut p = Pacing::new(0.01, true);
        assert_eq!(p.due(3, MS), (None, MS), "not started");
        p.start(100 * MS);
        assert_eq!(p.due(0, 100 * MS), (Some(100 * MS), 100 * MS));
        // Early: it waits; late: it goes now.
        assert_eq!(p.due(2, 105 * MS), (Some(120 * MS), 120 * MS));
        assert_eq!(p.due(2, 125 * MS), (Some(120 * MS), 125 * MS));
        assert!(!p.missed(2, 130 * MS));
        assert!(p.missed(2, 131 * MS));
    }

    #[test]
    fn lockstep_ticks_go_at_once_and_miss_nothing() {
        let mut p = Pacing::new(0.01, false);
        p.start(Duration::ZERO);
        assert_eq!(p.due(5, 3 * MS), (None, 3 * MS));
        assert!(!p.missed(5, 1000 * MS));
        assert_eq!(p.started_at(), Some(Duration::ZERO));
    }
}
