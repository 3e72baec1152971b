//! A hash that is the same on every platform and in every build, for
//! digests that processes compare.

/// FNV-1a, 64 bits: deterministic on every platform, no dependency.
pub fn fnv(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}
