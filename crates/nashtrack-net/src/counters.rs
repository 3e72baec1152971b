//! Counts of dropped inputs, by reason.

use std::collections::BTreeMap;
use std::fmt;

/// Dropped messages by reason, in a stable order for printing.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Drops {
    by_reason: BTreeMap<&'static str, u64>,
}

impl Drops {
    pub fn add(&mut self, reason: &'static str) {
        *self.by_reason.entry(reason).or_default() += 1;
    }

    pub fn total(&self) -> u64 {
        self.by_reason.values().sum()
    }

    pub fn get(&self, reason: &str) -> u64 {
        self.by_reason.get(reason).copied().unwrap_or(0)
    }
}

impl fmt::Display for Drops {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.by_reason.is_empty() {
            return write!(f, "0");
        }
        write!(f, "{} (", self.total())?;
        for (n, (k, v)) in self.by_reason.iter().enumerate() {
            if n > 0 {
                write!(f, ", ")?;
            }
            write!(f, "{k}: {v}")?;
        }
        write!(f, ")")
    }
}

/// The counter name of a state machine's rejection.
pub fn reason(r: &nashtrack_core::Rejected) -> &'static str {
    use nashtrack_core::Rejected::*;
    match r {
        NotNeighbour(_) => "not a neighbour",
        UnknownSender(_) => "unknown sender",
        WrongDimension { .. } => "wrong dimension",
        NonFinite => "non-finite",
        Stale { .. } => "stale",
        Future { .. } => "future",
        BadStep { .. } => "bad step",
        Duplicate { .. } => "duplicate",
        Stopped => "player stopped",
    }
}

/// The counter name of a wire error.
pub fn wire_reason(e: &crate::wire::WireError) -> &'static str {
    use crate::wire::WireError::*;
    match e {
        TooLarge(..) => "too large",
        Decode(_) | Trailing => "undecodable",
        Version(_) => "wrong version",
        Run { .. } => "wrong run",
    }
}

/// Tick latencies (tick published to last report in) in a fixed-size
/// log-scale histogram: 5 % wide buckets from 1 us to about 20 minutes,
/// so a run of any length uses the same memory.
#[derive(Clone, Debug)]
pub struct Latencies {
    buckets: Vec<u64>,
    count: u64,
    max: std::time::Duration,
}

const GROWTH: f64 = 1.05;
const BUCKETS: usize = 600;

impl Default for Latencies {
    fn default() -> Self {
        Latencies {
            buckets: vec![0; BUCKETS],
            count: 0,
            max: std::time::Duration::ZERO,
        }
    }
}

impl Latencies {
    pub fn add(&mut self, d: std::time::Duration) {
        let us = d.as_secs_f64() * 1e6;
        let b = if us <= 1.0 {
            0
        } else {
            ((us.ln() / GROWTH.ln()) as usize + 1).min(BUCKETS - 1)
        };
        self.buckets[b] += 1;
        self.count += 1;
        self.max = self.max.max(d);
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    pub fn max(&self) -> std::time::Duration {
        self.max
    }

    /// Upper edge of the bucket holding quantile `q` (within 5 %).
    pub fn quantile(&self, q: f64) -> std::time::Duration {
        let target = ((self.count as f64) * q).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (b, n) in self.buckets.iter().enumerate() {
            seen += n;
            if seen >= target {
                let us = GROWTH.powi(b as i32);
                return std::time::Duration::from_secs_f64(us * 1e-6).min(self.max);
            }
        }
        self.max
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use super::*;

    #[test]
    fn quantiles_are_within_five_percent() {
        let mut l = Latencies::default();
        for us in 1..=1000u64 {
            l.add(Duration::from_micros(us));
        }
        let p50 = l.quantile(0.5).as_secs_f64() * 1e6;
        let p99 = l.quantile(0.99).as_secs_f64() * 1e6;
        assert!((500.0..=525.0).contains(&p50), "{p50}");
        assert!((990.0..=1000.0).contains(&p99), "{p99}");
        assert_eq!(l.max(), Duration::from_micros(1000));
        let mut d = Drops::default();
        d.add("stale");
        d.add("stale");
        d.add("future");
        assert_eq!(d.to_string(), "3 (future: 1, stale: 2)");
    }
}
