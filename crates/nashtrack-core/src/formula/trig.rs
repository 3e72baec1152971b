//! The formulas' `sin` and `cos`: FreeBSD's msun (`e_rem_pio2.c`'s
//! medium-size reduction, `k_sin.c`, `k_cos.c`) written without branches,
//! so that a loop of them vectorises ([`Program::eval_lanes`] over 128
//! players at a time), and one point's value is the same bits however
//! it is computed (one at a time, in a block of lanes, on any x86-64 or
//! other target: no fused multiply-add, which Rust never contracts).
//!
//! Error: under one ulp for `|x| < LIMIT` (msun's bound for these
//! kernels), checked against the platform's `f64::sin` and `f64::cos`
//! by the tests below. Beyond [`LIMIT`], and for infinities and NaN, the
//! platform's functions are called.
//!
//! [`Program::eval_lanes`]: super::Program::eval_lanes

/// The largest `|x|` reduced here: `2^20 pi / 2` (msun's medium case,
/// where three pieces of pi/2 of 33 bits each leave an error below one
/// ulp).
pub const LIMIT: f64 = 1_647_099.333_333_333_3;

// pi/2 in pieces: each `n * PIO2_k` is exact for `|n| < 2^20`.
const INVPIO2: f64 = f64::from_bits(0x3FE4_5F30_6DC9_C883);
const PIO2_1: f64 = f64::from_bits(0x3FF9_21FB_5440_0000);
const PIO2_2: f64 = f64::from_bits(0x3DD0_B461_1A60_0000);
const PIO2_3: f64 = f64::from_bits(0x3BA3_198A_2E00_0000);
const PIO2_3T: f64 = f64::from_bits(0x397B_839A_2520_49C1);
/// `1.5 * 2^52`: `v + ROUND - ROUND` is `v` rounded to the nearest
/// integer (ties to even), and the low bits of `v + ROUND` are that
/// integer's.
const ROUND: f64 = 6_755_399_441_055_744.0;

const S1: f64 = -1.666_666_666_666_663_243_48e-01;
const S2: f64 = 8.333_333_333_322_489_461_24e-03;
const S3: f64 = -1.984_126_982_985_794_931_34e-04;
const S4: f64 = 2.755_731_370_707_006_767_89e-06;
const S5: f64 = -2.505_076_025_340_686_341_95e-08;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

const C1: f64 = 4.166_666_666_666_660_190_37e-02;
const C2: f64 = -1.388_888_888_887_410_957_49e-03;
const C3: f64 = 2.480_158_728_947_672_941_78e-05;
const C4: f64 = -2.755_731_435_139_066_330_35e-07;
const C5: f64 = 2.087_572_321_298_174_827_90e-09;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// `x = n pi/2 + (y0 + y1)` with `|y0 + y1| <= pi/4`: `(y0, y1, n mod 4)`.
#[inline(always)]
fn reduce(x: f64) -> (f64, f64, u64) {
    let shifted = x * INVPIO2 + ROUND;
    let quadrant = shifted.to_bits() & 3;
    let n = shifted - ROUND;
    // msun's three rounds, every one taken, each round's rounding error
    // carried (msun takes the later ones only where the first cancels,
    // when that error is zero): `x - n pi/2 = r - w`.
    let r1 = x - n * PIO2_1;
    let w2 = n * PIO2_2;
    let r2 = r1 - w2;
    let e2 = (r1 - r2) - w2;
    let w3 = n * PIO2_3;
    let r = r2 - w3;
    let e3 = (r2 - r) - w3;
    let w = n * PIO2_3T - e3 - e2;
    let y0 = r - w;
    let y1 = (r - y0) - w;
    (y0, y1, quadrant)
}

/// `sin(x + y)` for `|x + y| <= pi/4` (`k_sin.c`, `y` the tail).
#[inline(always)]
fn k_sin(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    x - ((z * (0.5 * y - v * r) - y) - v * S1)
}

/// `cos(x + y)` for `|x + y| <= pi/4` (`k_cos.c`).
#[inline(always)]
fn k_cos(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + (z * r - x * y))
}

/// `sin(x)` (`shift = 0`) or `cos(x)` (`shift = 1`) for `|x| < LIMIT`,
/// without a branch.
#[inline(always)]
fn kernel(x: f64, shift: u64) -> f64 {
    let (y0, y1, n) = reduce(x);
    let q = (n + shift) & 3;
    let (s, c) = (k_sin(y0, y1), k_cos(y0, y1));
    let v = if q & 1 == 1 { c } else { s };
    f64::from_bits(v.to_bits() ^ ((q & 2) << 62))
}

/// `sin(x)`.
#[inline]
pub fn sin(x: f64) -> f64 {
    match x.abs() < LIMIT {
        true => kernel(x, 0),
        false => x.sin(),
    }
}

/// `cos(x)`.
#[inline]
pub fn cos(x: f64) -> f64 {
    match x.abs() < LIMIT {
        true => kernel(x, 1),
        false => x.cos(),
    }
}

/// `out[l] = sin(x[l])` (`shift = 0`) or `cos(x[l])` (`shift = 1`), each
/// [`sin`]'s or [`cos`]'s bits: four lanes at a time where the CPU has
/// AVX2, two otherwise (the same operations either way: AVX2 brings no
/// fused multiply-add). The workspace's one `unsafe` outside the binary
/// is the call of the AVX2 copy, after the CPU is checked for it.
#[allow(unsafe_code)]
fn each(out: &mut [f64], x: &[f64], shift: u64) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: `each_avx2` needs AVX2, which the CPU has (just checked).
        return unsafe { each_avx2(out, x, shift) };
    }
    each_plain(out, x, shift)
}

/// [`each_plain`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn each_avx2(out: &mut [f64], x: &[f64], shift: u64) {
    each_plain(out, x, shift)
}

#[inline(always)]
fn each_plain(out: &mut [f64], x: &[f64], shift: u64) {
    let x = &x[..out.len()];
    for (o, v) in out.iter_mut().zip(x) {
        *o = kernel(*v, shift);
    }
    for (o, v) in out.iter_mut().zip(x) {
        if !(v.abs() < LIMIT) {
            *o = match shift {
                0 => v.sin(),
                _ => v.cos(),
            };
        }
    }
}

/// `out[l] = sin(x[l])`, [`sin`]'s bits.
pub fn sin_each(out: &mut [f64], x: &[f64]) {
    each(out, x, 0)
}

/// `out[l] = cos(x[l])`, [`cos`]'s bits.
pub fn cos_each(out: &mut [f64], x: &[f64]) {
    each(out, x, 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn ulps(a: f64, b: f64) -> u64 {
        if a == b {
            return 0;
        }
        let key = |v: f64| {
            let b = v.to_bits() as i64;
            if b < 0 {
                i64::MIN - b
            } else {
                b
            }
        };
        key(a).abs_diff(key(b))
    }

    fn close(x: f64) -> Result<(), TestCaseError> {
        let (s, c) = (sin(x), cos(x));
        prop_assert!(
            ulps(s, x.sin()) <= 1,
            "sin({x:e}) = {s:e}, platform {:e}",
            x.sin()
        );
        prop_assert!(
            ulps(c, x.cos()) <= 1,
            "cos({x:e}) = {c:e}, platform {:e}",
            x.cos()
        );
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(5_000))]
        /// Within one ulp of the platform's over the whole reduced range,
        /// drawn on a log scale (tiny, around pi/4, huge) with either sign.
        #[test]
        fn within_one_ulp_of_the_platform_on_a_log_scale(e in -30.0f64..20.6, neg: bool) {
            let x = e.exp2();
            close(if neg { -x } else { x })?;
        }

        /// Near the multiples of pi/2, where the reduction cancels.
        #[test]
        fn within_one_ulp_near_multiples_of_pi_over_two(n in -1_000_000i64..1_000_000, off in -1e-6f64..1e-6) {
            close(n as f64 * std::f64::consts::FRAC_PI_2 + off)?;
            let x = n as f64 * std::f64::consts::FRAC_PI_2;
            close(x)?;
            close(f64::from_bits(x.to_bits() + 1))?;
        }

    }

    proptest! {
        /// A block of lanes gives each point's own bits.
        #[test]
        fn a_block_of_lanes_is_each_points_own(xs in proptest::collection::vec(prop_oneof![
            -2e6f64..2e6, -10.0f64..10.0, Just(f64::NAN), Just(f64::INFINITY), Just(-0.0), Just(1e300),
        ], 0..300)) {
            let mut out = vec![0.0; xs.len()];
            sin_each(&mut out, &xs);
            for (o, x) in out.iter().zip(&xs) {
                prop_assert_eq!(o.to_bits(), sin(*x).to_bits(), "sin({:e})", x);
            }
            cos_each(&mut out, &xs);
            for (o, x) in out.iter().zip(&xs) {
                prop_assert_eq!(o.to_bits(), cos(*x).to_bits(), "cos({:e})", x);
            }
        }
    }

    #[test]
    fn the_edges_are_the_platforms() {
        for x in [
            0.0,
            -0.0,
            1e-300,
            -5e-324,
            LIMIT,
            -LIMIT,
            1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            assert!(ulps(sin(x), x.sin()) <= 1, "sin({x:e})");
            assert!(ulps(cos(x), x.cos()) <= 1, "cos({x:e})");
        }
        assert_eq!(sin(-0.0).to_bits(), (-0.0f64).to_bits());
        assert!(sin(f64::NAN).is_nan() && cos(f64::INFINITY).is_nan());
    }
}
