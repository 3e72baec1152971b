//! `nashtrack jitter`: how much time this machine itself takes away from a
//! running thread, in the units of a real-time schedule.
//!
//! A `--realtime` run misses a deadline when a thread on a tick's critical
//! path loses its core for most of a period h. Some of that loss is not
//! ours: other processes, kernel threads, or (on a virtual machine) the
//! host not running the virtual CPU at all. This probe measures it with
//! nothing of nashtrack running: one thread per core, each spinning on the
//! clock for the first 80 % of every period and sleeping for the rest (so
//! that under `--rt-priority` it stays below the kernel's real-time
//! throttle and the machine stays usable). Every jump of the clock between
//! two reads of at least h/2, and every wake-up late by h/2 or more, is a
//! *stall*. A period that a stall touches is a period in which a schedule
//! needing that core would likely have missed its deadline: the probe's
//! rate of touched periods estimates the floor of a real-time run's rate
//! of missed deadlines. It is no strict bound (a stall on a core a tick
//! does not need costs that tick nothing); docs/benchmarks.md compares.

use std::time::{Duration, Instant};

/// One stall: where it began (since the probe's start) and how long.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stall {
    pub at: Duration,
    pub len: Duration,
}

/// The part of each period a probe thread spins; it sleeps for the rest.
const DUTY: f64 = 0.8;

/// Where the probe reads time and how it sleeps: the real clock, or a
/// scripted one in tests.
trait Clock {
    fn now(&mut self) -> Instant;
    fn sleep(&mut self, d: Duration);
}

struct RealClock;

impl Clock for RealClock {
    fn now(&mut self) -> Instant {
        Instant::now()
    }
    fn sleep(&mut self, d: Duration) {
        std::thread::sleep(d)
    }
}

/// Spins and sleeps for `periods` periods of `h` from `t0`, returning the
/// stalls of at least `min`.
fn probe_thread(
    clock: &mut impl Clock,
    t0: Instant,
    h: Duration,
    periods: u64,
    min: Duration,
) -> Vec<Stall> {
    let mut stalls = Vec::new();
    let mut stall = |from: Instant, to: Instant| {
        // Only what falls inside the probed window counts.
        let from = from.max(t0);
        if to.saturating_duration_since(from) >= min {
            stalls.push(Stall {
                at: from - t0,
                len: to - from,
            });
        }
    };
    let spin = h.mul_f64(DUTY);
    // The clock is read without a pause except for the sleeps: a gap
    // between two reads with no sleep between them is a stall, and so is a
    // wake-up late by `min`. A probe left behind by a long stall does not
    // sleep until it has caught up, so one stall is counted once.
    let mut last = clock.now();
    for k in 0..periods {
        let wake = t0 + h.mul_f64(k as f64);
        let now = clock.now();
        stall(last, now);
        last = now;
        if wake > now {
            clock.sleep(wake - now);
            last = clock.now();
            stall(wake, last);
        }
        let end = wake + spin;
        while last < end {
            let now = clock.now();
            stall(last, now);
            last = now;
        }
    }
    stalls
}

/// What the probe found.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    pub h: Duration,
    pub periods: u64,
    /// Stalls per probe thread (one thread per core).
    pub per_thread: Vec<Vec<Stall>>,
}

impl Report {
    fn all(&self) -> impl Iterator<Item = &Stall> {
        self.per_thread.iter().flatten()
    }

    /// Stalls at least `len` long, over all threads.
    pub fn at_least(&self, len: Duration) -> usize {
        self.all().filter(|s| s.len >= len).count()
    }

    pub fn longest(&self) -> Duration {
        self.all().map(|s| s.len).max().unwrap_or_default()
    }

    pub fn total(&self) -> Duration {
        self.all().map(|s| s.len).sum()
    }

    /// Periods of `h`, counted from the start, that at least one stall
    /// overlaps.
    pub fn touched_periods(&self) -> u64 {
        let h = self.h.as_nanos();
        let final_period = self.periods.saturating_sub(1);
        let touched: std::collections::BTreeSet<u64> = self
            .all()
            .flat_map(|s| {
                let first = (s.at.as_nanos() / h) as u64;
                // The period holding the stall's last instant, within the run.
                let last = ((s.at + s.len).as_nanos().saturating_sub(1) / h) as u64;
                first..=last.clamp(first, final_period.max(first))
            })
            .collect();
        touched.len() as u64
    }

    pub fn render(&self) -> String {
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        let half = self.h / 2;
        let touched = self.touched_periods();
        let counts: Vec<String> = self
            .per_thread
            .iter()
            .map(|s| s.len().to_string())
            .collect();
        format!(
            "stalls >= {:.2} ms: {} (per core: {}); >= {:.1} ms: {}; >= {:.1} ms: {}; longest {:.2} ms; in all {:.1} ms\n\
             periods of {:.2} ms touched by a stall: {touched} of {} ({:.3} %)\n",
            ms(half),
            self.at_least(half),
            counts.join(", "),
            ms(self.h),
            self.at_least(self.h),
            ms(self.h * 2),
            self.at_least(self.h * 2),
            ms(self.longest()),
            ms(self.total()),
            ms(self.h),
            self.periods,
            100.0 * touched as f64 / self.periods as f64,
        )
    }
}

/// Runs the probe on every core for `periods` periods of `h`.
pub fn run(h: Duration, periods: u64) -> Report {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let t0 = Instant::now() + Duration::from_millis(10);
    let handles: Vec<_> = (0..threads)
        .map(|_| std::thread::spawn(move || probe_thread(&mut RealClock, t0, h, periods, h / 2)))
        .collect();
    let per_thread = handles
        .into_iter()
        .map(|t| t.join().expect("a probe thread does not panic"))
        .collect();
    Report {
        h,
        periods,
        per_thread,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn us(n: u64) -> Duration {
        Duration::from_micros(n)
    }

    fn report(per_thread: Vec<Vec<Stall>>) -> Report {
        Report {
            h: us(1000),
            periods: 100,
            per_thread,
        }
    }

    #[test]
    fn a_stall_touches_every_period_it_overlaps_and_counts_once_across_cores() {
        let r = report(vec![
            // 2.5..8.1 ms: periods 2..=8.
            vec![Stall {
                at: us(2500),
                len: us(5600),
            }],
            // Inside period 3 (already touched) and exactly period 40.
            vec![
                Stall {
                    at: us(3100),
                    len: us(600),
                },
                Stall {
                    at: us(40_000),
                    len: us(1000),
                },
            ],
        ]);
        assert_eq!(r.touched_periods(), 7 + 1);
        assert_eq!(r.at_least(us(500)), 3);
        assert_eq!(r.at_least(us(1000)), 2);
        assert_eq!(r.at_least(us(2000)), 1);
        assert_eq!(r.longest(), us(5600));
        assert_eq!(r.total(), us(7200));
        let text = r.render();
        assert!(text.contains("8 of 100 (8.000 %)"), "{text}");
        assert!(text.contains("per core: 1, 2"), "{text}");
    }

    #[test]
    fn a_stall_past_the_end_is_clamped_to_the_last_period() {
        let r = report(vec![vec![Stall {
            at: us(99_500),
            len: us(3000),
        }]]);
        assert_eq!(r.touched_periods(), 1);
    }

    #[test]
    fn a_quiet_machine_reports_nothing() {
        let r = report(vec![vec![], vec![]]);
        assert_eq!((r.touched_periods(), r.longest()), (0, Duration::ZERO));
    }

    /// Advances by `step` per read, plus a jump at chosen reads; a sleep
    /// ends `late` after its deadline.
    struct Scripted {
        t: Instant,
        step: Duration,
        reads: usize,
        jumps: Vec<(usize, Duration)>,
        late: Duration,
    }

    impl Clock for Scripted {
        fn now(&mut self) -> Instant {
            self.reads += 1;
            self.t += self.step;
            if let Some(&(_, j)) = self.jumps.iter().find(|(at, _)| *at == self.reads) {
                self.t += j;
            }
            self.t
        }
        fn sleep(&mut self, d: Duration) {
            self.t += d + self.late;
        }
    }

    #[test]
    fn the_probe_reports_a_clock_jump_and_a_late_wake_up_and_nothing_else() {
        let t0 = Instant::now();
        let mut clock = Scripted {
            t: t0,
            step: us(10),
            reads: 0,
            jumps: vec![(30, us(3000))],
            late: us(0),
        };
        let stalls = probe_thread(&mut clock, t0, us(1000), 10, us(500));
        assert_eq!(stalls.len(), 1, "{stalls:?}");
        assert_eq!(stalls[0].len, us(3010));

        // Every wake-up 600 us late: one stall per period, none while spinning.
        let mut clock = Scripted {
            t: t0,
            step: us(10),
            reads: 0,
            jumps: vec![],
            late: us(600),
        };
        let stalls = probe_thread(&mut clock, t0, us(1000), 10, us(500));
        assert_eq!(stalls.len(), 9, "{stalls:?}");
        assert!(stalls.iter().all(|s| s.len >= us(600) && s.len < us(700)));
    }
}
