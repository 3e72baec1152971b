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

/// The bound of the `|x|` reduced here, about `2^20 pi / 2`: msun's medium
/// case (`e_rem_pio2.c`'s `ix < 0x413921fb` on the high word, 1,647,099),
/// where three pieces of pi/2 of 33 bits each leave an error below one
/// ulp.
pub const LIMIT: f64 = f64::from_bits(0x4139_21FB_0000_0000);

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

// msun's polynomials (k_sin.c, k_cos.c), their bits.
const S1: f64 = f64::from_bits(0xBFC5_5555_5555_5549);
const S2: f64 = f64::from_bits(0x3F81_1111_1110_F8A6);
const S3: f64 = f64::from_bits(0xBF2A_01A0_19C1_61D5);
const S4: f64 = f64::from_bits(0x3EC7_1DE3_57B1_FE7D);
const S5: f64 = f64::from_bits(0xBE5A_E5E6_8A2B_9CEB);
const S6: f64 = f64::from_bits(0x3DE5_D93A_5ACF_D57C);

const C1: f64 = f64::from_bits(0x3FA5_5555_5555_554C);
const C2: f64 = f64::from_bits(0xBF56_C16C_16C1_5177);
const C3: f64 = f64::from_bits(0x3EFA_01A0_19CB_1590);
const C4: f64 = f64::from_bits(0xBE92_7E4F_809C_52AD);
const C5: f64 = f64::from_bits(0x3E21_EE9E_BDB4_B1C4);
const C6: f64 = f64::from_bits(0xBDA8_FAE9_BE88_38D4);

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
/// [`sin`]'s or [`cos`]'s bits, four lanes at a time where the CPU has
/// AVX2 ([`crate::simd::wide`]).
fn each(out: &mut [f64], x: &[f64], shift: u64) {
    crate::simd::wide(Each { out, x, shift })
}

struct Each<'a> {
    out: &'a mut [f64],
    x: &'a [f64],
    shift: u64,
}

impl crate::simd::Kernel for Each<'_> {
    type Out = ();
    #[inline(always)]
    fn run(self) {
        let Each { out, x, shift } = self;
        each_plain(out, x, shift)
    }
}

#[inline(always)]
fn each_plain(out: &mut [f64], x: &[f64], shift: u64) {
    let x = &x[..out.len()];
    for (o, v) in out.iter_mut().zip(x) {
        *o = kernel(*v, shift);
    }
    for (o, v) in out.iter_mut().zip(x) {
        if v.abs() >= LIMIT || v.is_nan() {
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
