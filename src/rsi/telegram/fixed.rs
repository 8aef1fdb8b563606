//! Fixed-decimal formatting of `f64`, byte-identical to core's
//! `format!("{v:.d$}")` (exact decimal value of the double, correctly
//! rounded) and several times faster for the values telegrams carry.
//!
//! Fast path: the value is scaled by 10^d (exact in f64 for d ≤ 15) and
//! rounded in integer arithmetic. The scaled product carries a rounding
//! error of at most ½ ulp ≤ 2⁻⁵³·s, so unless its fractional part lies within
//! 2⁻⁵²·s of ½ the integer it rounds to is the one the exact value rounds to
//! (near-integers are harmless: both sides of an integer round to it). Ties
//! and near-ties, magnitudes ≥ 2⁵² after scaling and non-finite values go
//! to core's formatter, which decides them exactly. Nothing allocates beyond
//! the output's spare capacity.

use std::io::Write as _;

/// 10^d for d = 0..=15, exact in both u64 and f64.
const POW10: [u64; 16] = [
    1,
    10,
    100,
    1_000,
    10_000,
    100_000,
    1_000_000,
    10_000_000,
    100_000_000,
    1_000_000_000,
    10_000_000_000,
    100_000_000_000,
    1_000_000_000_000,
    10_000_000_000_000,
    100_000_000_000_000,
    1_000_000_000_000_000,
];

/// 2⁵²: every double at or above it is an integer.
const EXACT_LIMIT: f64 = 4_503_599_627_370_496.0;

/// Appends `v` with `decimals` digits after the point, exactly as
/// `write!(out, "{:.*}", decimals, v)` does.
pub(crate) fn write_fixed(out: &mut Vec<u8>, v: f64, decimals: usize) {
    match scaled(v, decimals) {
        Some(r) => write_rounded(out, r, decimals),
        None => {
            let _ = write!(out, "{v:.decimals$}");
        }
    }
}

/// `v` rounded to `decimals` as the fast path of [`write_fixed`] writes it —
/// the sign and `|v|·10^decimals` to the nearest integer — or `None` where
/// `write_fixed` falls back to core's formatter (ties, near-ties, huge or
/// non-finite values). The text is a function of this and `decimals` alone,
/// so two values with the same [`Rounded`] print the same.
#[inline]
pub(crate) fn scaled(v: f64, decimals: usize) -> Option<Rounded> {
    let &p = POW10.get(decimals)?;
    let s = v.abs() * p as f64;
    // `<` is false for NaN: non-finite values take the slow path.
    if s < EXACT_LIMIT {
        let floor = s.floor();
        let frac = s - floor; // exact for s < 2^52
        if (frac - 0.5).abs() > s * f64::EPSILON {
            return Some(Rounded {
                negative: v.is_sign_negative(),
                n: floor as u64 + u64::from(frac > 0.5),
            });
        }
    }
    None
}

/// A value rounded by [`scaled`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Rounded {
    /// The sign bit of the value (so `-0.00001` prints `-0.0000`, as core does).
    pub negative: bool,
    /// `|v|·10^decimals`, rounded.
    pub n: u64,
}

/// Writes what [`scaled`] returned for the same `decimals`.
#[inline]
pub(crate) fn write_rounded(out: &mut Vec<u8>, r: Rounded, decimals: usize) {
    let p = POW10.get(decimals).copied().unwrap_or(1);
    write_scaled(out, r.negative, r.n, p, decimals);
}

/// `[-]int.frac` of `n = value·10^decimals` (`p` = 10^decimals), assembled on
/// the stack and appended in one copy.
fn write_scaled(out: &mut Vec<u8>, negative: bool, n: u64, p: u64, decimals: usize) {
    // sign + 20 integer digits + point + 15 decimals
    let mut buf = [0u8; 40];
    let mut at = buf.len();
    let mut frac = n % p;
    for _ in 0..decimals {
        at -= 1;
        buf[at] = b'0' + (frac % 10) as u8;
        frac /= 10;
    }
    if decimals > 0 {
        at -= 1;
        buf[at] = b'.';
    }
    let mut int = n / p;
    loop {
        at -= 1;
        buf[at] = b'0' + (int % 10) as u8;
        int /= 10;
        if int == 0 {
            break;
        }
    }
    if negative {
        at -= 1;
        buf[at] = b'-';
    }
    out.extend_from_slice(buf.get(at..).unwrap_or_default());
}

#[cfg(test)]
mod tests {
    use super::write_fixed;
    use proptest::prelude::*;

    fn check(v: f64, d: usize) {
        let mut out = Vec::new();
        write_fixed(&mut out, v, d);
        let want = format!("{v:.d$}");
        assert_eq!(
            std::str::from_utf8(&out).unwrap(),
            want,
            "{v:e} with {d} decimals"
        );
    }

    #[test]
    fn matches_core_on_edge_cases() {
        let edges = [
            0.0,
            -0.0,
            0.5,
            1.5,
            2.5,
            -2.5,
            0.05,
            0.15,
            0.25,
            0.35,
            0.45,
            1e-4,
            5e-5,
            -5e-5,
            0.00005000000000000001,
            0.999_999_5,
            9.999_999_999_999,
            123_456.789_012_5,
            1e15,
            4.5e15,
            1e16,
            1e300,
            -1e300,
            f64::MAX,
            f64::MIN_POSITIVE,
            5e-324,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            445.2,
            -90.123457,
            780.0,
            0.1 + 0.2,
        ];
        for d in 0..=16 {
            for &v in &edges {
                check(v, d);
                check(-v, d);
            }
        }
    }

    #[test]
    fn matches_core_on_every_tie_of_small_grids() {
        // k/2 · 10^-d: exact or near ties at every decimal count.
        for d in 0..=12usize {
            for k in 0..2000u32 {
                let v = (f64::from(k) + 0.5) / 10f64.powi(d as i32);
                check(v, d);
                check(-v, d);
                check(f64::from(k) / 10f64.powi(d as i32 + 1), d);
            }
        }
    }

    proptest! {
        #[test]
        fn matches_core_on_any_double(bits in any::<u64>(), d in 0usize..=13) {
            check(f64::from_bits(bits), d);
        }

        #[test]
        fn matches_core_on_telegram_magnitudes(v in -1.0e6f64..1.0e6, d in 0usize..=12) {
            check(v, d);
        }
    }
}
