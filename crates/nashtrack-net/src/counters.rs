//! Counts of dropped inputs, by reason.

pub use nashtrack_core::drops::{DropReason, Drops};

/// The drop reason of a wire error.
pub fn wire_reason(e: &crate::wire::WireError) -> DropReason {
    use crate::wire::WireError::*;
    match e {
        TooLarge(..) => DropReason::TooLarge,
        Decode(_) | Trailing => DropReason::Undecodable,
        Version(_) => DropReason::WrongVersion,
        Run { .. } => DropReason::WrongRun,
    }
}

/// Tick latencies (tick published to last report in), in microseconds,
/// in an HDR histogram (3 significant digits, from 1 us to 20 minutes), so
/// a run of any length uses the same memory.
#[derive(Clone, Debug)]
pub struct Latencies {
    us: hdrhistogram::Histogram<u64>,
    max: std::time::Duration,
}

/// The longest latency kept exactly; longer ones count as this long.
const LONGEST_US: u64 = 20 * 60 * 1_000_000;

impl Default for Latencies {
    fn default() -> Self {
        Latencies {
            // Valid bounds and precision: this cannot fail.
            us: hdrhistogram::Histogram::new_with_bounds(1, LONGEST_US, 3)
                .expect("valid histogram bounds"),
            max: std::time::Duration::ZERO,
        }
    }
}

impl Latencies {
    /// Records one latency.
    pub fn add(&mut self, d: std::time::Duration) {
        let us = (d.as_micros() as u64).clamp(1, LONGEST_US);
        self.us.saturating_record(us);
        self.max = self.max.max(d);
    }

    /// How many were recorded.
    pub fn count(&self) -> u64 {
        self.us.len()
    }

    /// The largest recorded.
    pub fn max(&self) -> std::time::Duration {
        self.max
    }

    /// Quantile `q` (within 0.1 %), at most the largest latency seen.
    pub fn quantile(&self, q: f64) -> std::time::Duration {
        if self.us.is_empty() {
            return std::time::Duration::ZERO;
        }
        std::time::Duration::from_micros(self.us.value_at_quantile(q)).min(self.max)
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use super::*;

    #[test]
    fn quantiles_are_within_a_tenth_of_a_percent() {
        let mut l = Latencies::default();
        for us in 1..=1000u64 {
            l.add(Duration::from_micros(us));
        }
        let p50 = l.quantile(0.5).as_secs_f64() * 1e6;
        let p99 = l.quantile(0.99).as_secs_f64() * 1e6;
        assert!((499.0..=501.0).contains(&p50), "{p50}");
        assert!((989.0..=991.0).contains(&p99), "{p99}");
        assert_eq!(l.count(), 1000);
        assert_eq!(l.max(), Duration::from_micros(1000));
    }
}
