//! Counts of dropped inputs, by reason.

use std::collections::BTreeMap;
use std::fmt;

/// Every reason a message can be dropped for, by its code on the wire
/// (a report carries its sender's counts as `(code, count)` pairs). New
/// reasons go at the end; codes never change meaning.
pub const REASONS: &[&str] = &[
    "undecodable",
    "too large",
    "wrong version",
    "wrong run",
    "spoofed sender",
    "unexpected payload",
    "unexpected key",
    "not a neighbour",
    "unknown sender",
    "wrong dimension",
    "non-finite",
    "stale",
    "future",
    "bad step",
    "duplicate",
    "player stopped",
    "beyond the run",
    "bad tick time",
    "not fault tolerant",
    "bad drop counts",
    "repeat",
    "input not a number",
    "bad inputs",
];

/// Dropped messages by reason, in a stable order for printing.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Drops {
    by_reason: BTreeMap<&'static str, u64>,
}

impl Drops {
    /// Counts one drop. `reason` is one of [`REASONS`] (a name from
    /// elsewhere is counted too, but travels in no report).
    pub fn add(&mut self, reason: &'static str) {
        let n = self.by_reason.entry(reason).or_default();
        *n = n.saturating_add(1);
    }

    /// Every drop, whatever the reason.
    pub fn total(&self) -> u64 {
        self.by_reason
            .values()
            .fold(0u64, |a, b| a.saturating_add(*b))
    }

    /// The drops for `reason`.
    pub fn get(&self, reason: &str) -> u64 {
        self.by_reason.get(reason).copied().unwrap_or(0)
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
        REASONS
            .iter()
            .enumerate()
            .filter_map(|(code, name)| {
                let n = self.get(name);
                (n > 0).then_some((code as u16, n))
            })
            .collect()
    }

    /// Reads a report's counts back. Refused (`None`) when a code is
    /// unknown or repeated: the report is then malformed.
    pub fn from_wire(pairs: &[(u16, u64)]) -> Option<Drops> {
        let mut d = Drops::default();
        for &(code, n) in pairs {
            let name = *REASONS.get(code as usize)?;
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
        d.add("stale");
        d.add("stale");
        d.add("future");
        assert_eq!(d.to_string(), "3 (future: 1, stale: 2)");
        let back = Drops::from_wire(&d.to_wire()).unwrap();
        assert_eq!(back, d);
        assert_eq!(Drops::from_wire(&[(999, 1)]), None);
        assert_eq!(Drops::from_wire(&[(1, 1), (1, 2)]), None);
    }

    #[test]
    fn every_rejection_of_the_core_has_a_wire_code() {
        use nashtrack_core::{PlayerId, Rejected::*};
        let all = [
            NotNeighbour(PlayerId(0)),
            UnknownSender(PlayerId(0)),
            WrongDimension {
                expected: 1,
                got: 2,
            },
            NonFinite,
            Stale { k: 0, s: 0 },
            Future { k: 0, s: 0 },
            BadStep { s: 0, steps: 1 },
            Duplicate { k: 0, s: 0 },
            Stopped,
            BeyondRun { k: 0, last: 0 },
            BadTime { k: 0, t: 0.0 },
            NotTolerant,
        ];
        for r in all {
            assert!(REASONS.contains(&r.reason()), "{r:?}");
        }
    }
}
