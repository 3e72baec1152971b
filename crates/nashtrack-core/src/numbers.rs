//! Numbers as people read them, for every layer's error messages.

/// A number as people read it in an error: as Rust prints it when that is
/// short, in scientific notation otherwise (`1e300`, not 301 digits).
pub fn shown(v: f64) -> String {
    let plain = v.to_string();
    if plain.len() <= 12 {
        plain
    } else {
        format!("{v:e}")
    }
}

/// The longest plain decimal [`exact`] writes: 17 significant digits, a
/// sign, a point and a few zeros.
pub const PLAIN_MAX: usize = 24;

/// A number written to be read back: the shortest text that parses as the
/// same bits, in plain decimal (`{}`) when that takes at most
/// [`PLAIN_MAX`] characters, else in exponent form (`1e-320`, not 322
/// characters of zeros), also shortest. What a trace cell, a trials
/// table's settings and `nashtrack theory`'s settings are written in.
pub fn exact(v: f64) -> String {
    let plain = v.to_string();
    if plain.len() <= PLAIN_MAX {
        plain
    } else {
        format!("{v:e}")
    }
}

/// `max |v_i|`, NaN where any `v_i` is NaN (`f64::max` drops a NaN: a
/// NaN row of a residual counted as 0, and a NaN gradient at a solver's
/// start was taken as converged).
pub(crate) fn norm_inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, b| {
        if b.is_nan() || a.is_nan() {
            f64::NAN
        } else {
            a.max(b.abs())
        }
    })
}

/// Whether the step from `before` to `z` moved no coordinate beyond the
/// rounding of the largest (four units in its last place): a coordinate
/// far smaller than the others jitters by more than its own last places
/// (a solver's 5.3e-3 by 60 of them, beside a ball at distance 6.6).
pub(crate) fn settled(z: &[f64], before: &[f64]) -> bool {
    let size = z.iter().chain(before).fold(0.0f64, |a, v| a.max(v.abs()));
    z.iter()
        .zip(before)
        .all(|(a, b)| (a - b).abs() <= 4.0 * f64::EPSILON * size)
}

/// `v 2^e`, exact unless the result underflows or overflows, for any `e`
/// from -2044 to 2046 (`2^e` itself may not be an f64: `e = -1080`).
pub(crate) fn times_pow2(v: f64, e: i32) -> f64 {
    let half = e / 2;
    v * pow2(half) * pow2(e - half)
}

/// `2^e` for `-1022 <= e <= 1023`, from its bits.
fn pow2(e: i32) -> f64 {
    debug_assert!((-1022..=1023).contains(&e), "2^{e}");
    f64::from_bits(((e + 1023) as u64) << 52)
}

#[cfg(test)]
mod tests {
    #[test]
    fn exact_is_plain_when_short_and_exponent_form_otherwise() {
        assert_eq!(super::exact(0.05), "0.05");
        assert_eq!(super::exact(63.69137425656255), "63.69137425656255");
        assert_eq!(super::exact(1e300), "1e300");
        assert_eq!(super::exact(1e-300), "1e-300");
        assert_eq!(super::exact(1e-320), "1e-320");
        for v in [1e300, 1e-300, 1e-320, 0.1, 1.0 / 3.0] {
            assert_eq!(
                super::exact(v).parse::<f64>().unwrap().to_bits(),
                v.to_bits()
            );
        }
    }
}
