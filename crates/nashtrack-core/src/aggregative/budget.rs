//! The scale of a shared constraint (issue 38): `sum_i a_i . x_i <= b`
//! is the same set for every positive multiple of `(a, b)`, so the
//! referee solves it in a scale of its own, whatever the user's.
//!
//! The referee's residual takes a constraint per player,
//! `(b - sum_i a_i . x_i) / N`, and its multiplier enters each player's
//! `F_i + a_i^T lambda`; both are of the strategies' and `F`'s scale when
//! the coefficients are of order one in root mean square over the `N`
//! players. Left as written, a budget of `a = 1e-300` had a slack below
//! the residual's tolerance at every strategy (the referee returned the
//! unconstrained equilibrium, 3 times the budget, with no error) and one
//! of `1e-13` made its Newton system singular. So each constraint is
//! divided by `2^e`, the power of two nearest its coefficients' root mean
//! square `|a| / sqrt(N)` (`|a|` over every player's term, taken after
//! dividing by the largest `|a_k|`, so that neither 1e-300 nor 1e300
//! underflows or overflows). A power of two, not `|a| / sqrt(N)` itself:
//! the division is then exact, so a budget already of order one (every
//! example's) is solved bit for bit as written. This is the idea of
//! [`crate::constraints::project::unit_halfspace`] for a local halfspace,
//! whose unit normal is the strategies' scale there.

/// The exponent `e` of the power of two that constraint `k`'s rows (`N m
/// d`, player-major as [`super::Model::all_rows`] writes them) and `b` are
/// divided by, or what is degenerate about it (naming `[[shared]] k`): a
/// coefficient that is not finite, a normal that is zero (no player's
/// term moves the load), or one so small that `b / 2^e` is beyond the f64
/// range.
pub(crate) fn exponent(rows: &[f64], m: usize, d: usize, k: usize, b: f64) -> Result<i32, String> {
    let n = rows.len() / (m * d).max(1);
    let row = |i: usize| &rows[(i * m + k) * d..(i * m + k + 1) * d];
    let mut big = 0.0f64;
    for i in 0..n {
        for (r, v) in row(i).iter().enumerate() {
            if !v.is_finite() {
                return Err(format!(
                    "[[shared]] {k}: player {i}'s a[{r}] = {v} is not finite"
                ));
            }
            big = big.max(v.abs());
        }
    }
    if big == 0.0 {
        return Err(format!(
            "[[shared]] {k}: its normal is zero (every player's a is 0): the constraint does not read the strategies"
        ));
    }
    let sum: f64 = (0..n).flat_map(row).map(|v| (v / big) * (v / big)).sum();
    // log2 of `big sqrt(sum / N)`, which itself may not be an f64.
    let e = (big.log2() + 0.5 * (sum / n as f64).log2()).round() as i32;
    if !times_pow2(b, -e).is_finite() {
        return Err(format!(
            "[[shared]] {k}: a normal this small (largest entry {big:e}) puts b / |a| beyond the f64 range (b = {b:e}): scale a and b together"
        ));
    }
    Ok(e)
}

/// Every shared constraint of an instant, `given` (its rows, `N m d`,
/// and right-hand sides, `m`, as the file gives them, every `b`
/// finite), in its own scale into `own`: constraint `k` divided by
/// `2^scale[k]`, exactly; or the first that is degenerate, by entry.
pub(crate) fn own_scale(
    given: (&[f64], &[f64]),
    own: (&mut [f64], &mut [f64]),
    scale: &mut [i32],
    d: usize,
) -> Result<(), String> {
    let ((rows, b), m) = (given, scale.len());
    for k in 0..m {
        scale[k] = exponent(rows, m, d, k, b[k])?;
        own.1[k] = times_pow2(b[k], -scale[k]);
    }
    if scale.iter().all(|&e| e == 0) {
        own.0.copy_from_slice(rows);
        return Ok(());
    }
    for (j, (row, given)) in own
        .0
        .chunks_exact_mut(d)
        .zip(rows.chunks_exact(d))
        .enumerate()
    {
        let e = scale[j % m];
        row.iter_mut()
            .zip(given)
            .for_each(|(r, g)| *r = times_pow2(*g, -e));
    }
    Ok(())
}

pub(crate) use crate::numbers::times_pow2;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_budget_of_order_one_is_left_as_it_is() {
        // Every player's a = 1 (N = 50): root mean square 1, e = 0.
        assert_eq!(exponent(&[1.0; 50], 1, 1, 0, 25.0), Ok(0));
        assert_eq!(exponent(&[0.9, 1.2, 1.0, 1.0], 1, 1, 0, 2.0), Ok(0));
    }

    #[test]
    fn the_exponent_follows_the_scale_without_overflow() {
        for (s, want) in [
            (1e-300, -997),
            (1e300, 997),
            (5e-324, -1074),
            (1.7e308, 1024),
        ] {
            let e = exponent(&[s; 40], 1, 1, 0, 0.0).unwrap();
            assert_eq!(e, want, "{s:e}");
            let unit = times_pow2(s, -e);
            assert!((0.7..1.5).contains(&unit), "{s:e}: {unit}");
        }
        assert_eq!(times_pow2(3.0, -1074), 3.0 * f64::from_bits(1));
        assert_eq!(times_pow2(1.0, 1023), 2f64.powi(1023));
        assert_eq!(times_pow2(0.75, 1080), f64::INFINITY);
    }

    #[test]
    fn a_degenerate_normal_is_refused_by_entry() {
        let zero = exponent(&[0.0; 6], 2, 1, 1, 1.0).unwrap_err();
        assert!(
            zero.starts_with("[[shared]] 1: its normal is zero"),
            "{zero}"
        );
        let nan = exponent(&[1.0, f64::NAN], 1, 1, 0, 1.0).unwrap_err();
        assert_eq!(nan, "[[shared]] 0: player 1's a[0] = NaN is not finite");
        let far = exponent(&[1e-300; 4], 1, 1, 0, 1e10).unwrap_err();
        assert!(far.contains("beyond the f64 range"), "{far}");
    }
}
