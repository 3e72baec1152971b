//! Counts of dropped inputs, by reason.

use std::collections::BTreeMap;
use std::fmt;

pub use nashtrack_core::drops::DropReason;

/// Dropped messages by reason, in a stable order for printing.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Drops {
    by_reason: BTreeMap<&'static str, u64>,
}

impl Drops {
    /// Counts one drop.
    pub fn add(&mut self, reason: DropReason) {
        let n = self.by_reason.entry(reason.name()).or_default();
        *n = n.saturating_add(1);
    }

    /// Every drop, whatever the reason.
    pub fn total(&self) -> u64 {
        self.by_reason
            .values()
            .fold(0u64, |a, b| a.saturating_add(*b))
    }

    /// The drops for `reason`.
    pub fn get(&self, reason: DropReason) -> u64 {
        self.by_reason.get(reason.name()).copied().unwrap_or(0)
    }

    /// Every reason with its count, in name order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, u64)> + '_ {
        self.by_reason.iter().map(|(k, v)| (*k, *v))
    }

    /// Adds another process's counts to these.
    pub fn merge(&mut self, other: &Drops) {
        for (k, v) in other.iter() {
            let n = self.by_reason.entry(k).or_default();
            *n = n.saturating_add(v);
        }
    }

    /// The `(code, count)` pairs a report carries.
    pub fn to_wire(&self) -> Vec<(u16, u64)> {
        DropReason::ALL
            .iter()
            .filter_map(|r| {
                let n = self.get(*r);
                (n > 0).then_some((r.code(), n))
            })
            .collect()
    }

    /// Reads a report's counts back. Refused (`None`) when a code is
    /// unknown or repeated: the report is then malformed.
    pub fn from_wire(pairs: &[(u16, u64)]) -> Option<Drops> {
        let mut d = Drops::default();
        for &(code, n) in pairs {
            let name = DropReason::from_code(code)?.name();
            if d.by_reason.insert(name, n).is_some() {
                return None;
            }
        }
        Some(d)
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
        let mut d = Drops::default();
        d.add(DropReason::Stale);
        d.add(DropReason::Stale);
        d.add(DropReason::Future);
        assert_eq!(d.to_string(), "3 (future: 1, stale: 2)");
        let back = Drops::from_wire(&d.to_wire()).unwrap();
        assert_eq!(back, d);
        assert_eq!(Drops::from_wire(&[(999, 1)]), None);
        assert_eq!(Drops::from_wire(&[(1, 1), (1, 2)]), None);
    }
}
