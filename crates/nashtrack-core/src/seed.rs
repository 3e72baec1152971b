//! Deterministic pseudo-random numbers as a pure function of a seed.
//!
//! The core never draws entropy. Scenarios that are "random" (initial
//! estimates, the random quadratic game) derive their numbers from the run's
//! seed through this SplitMix64 stream, so a player process can rebuild its
//! own cost and initial estimate from `(scenario, seed, id)` alone and get
//! the same bits as the simulator.

/// SplitMix64 (Steele, Lea and Flood, 2014): tiny, fast, and good enough
/// for test data; not for cryptography.
#[derive(Clone, Debug)]
pub struct SeedStream {
    state: u64,
}

impl SeedStream {
    /// A stream for `seed`, separated by `domain` and `index` so that, for
    /// example, player 3's initial estimate and player 3's cost matrix use
    /// unrelated numbers.
    pub fn new(seed: u64, domain: u64, index: u64) -> Self {
        let mut s = SeedStream {
            state: seed ^ 0x6A09_E667_F3BC_C909,
        };
        s.state ^= s
            .next_u64()
            .wrapping_add(domain.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        s.state ^= s
            .next_u64()
            .wrapping_add(index.wrapping_mul(0xBF58_476D_1CE4_E5B9));
        s
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_numbers_and_domains_differ() {
        let a: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(SeedStream::new(7, 1, 2), |s, _: u64| Some(s.next_u64()))
            .collect();
        let b: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(SeedStream::new(7, 1, 2), |s, _: u64| Some(s.next_u64()))
            .collect();
        let c: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(SeedStream::new(7, 2, 2), |s, _: u64| Some(s.next_u64()))
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn uniform_stays_in_range() {
        let mut s = SeedStream::new(1, 0, 0);
        for _ in 0..10_000 {
            let u = s.uniform(5.0, 10.0);
            assert!((5.0..10.0).contains(&u), "{u}");
        }
    }
}
