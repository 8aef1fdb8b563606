//! How numbers show in messages: never as a 300-digit decimal.

/// `x` in Rust's shortest round-trip form, in exponent notation when
/// `|x| ≥ 1e9` or `0 < |x| < 1e-6` (`1e308`, `2.5e-7`); `NaN`, `inf` as such.
pub fn number(x: f64) -> String {
    let a = x.abs();
    if x.is_finite() && (a >= 1e9 || (a > 0.0 && a < 1e-6)) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// `x` to `decimals` places, or [`number`] where that would be a huge decimal
/// or round a non-zero value to zero.
pub fn fixed(x: f64, decimals: usize) -> String {
    let a = x.abs();
    let tiny = a > 0.0 && a < 0.5 * 10f64.powi(-i32::try_from(decimals).unwrap_or(300));
    if x.is_finite() && (a >= 1e9 || tiny) {
        number(x)
    } else {
        format!("{x:.decimals$}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huge_and_tiny_numbers_use_exponents() {
        assert_eq!(number(1e308), "1e308");
        assert_eq!(number(-1e308), "-1e308");
        assert_eq!(number(5e299), "5e299");
        assert_eq!(number(1e-300), "1e-300");
        assert_eq!(number(2.5e-7), "2.5e-7");
        assert_eq!(number(1e9), "1e9");
        assert_eq!(number(999_999_999.0), "999999999");
        assert_eq!(number(82.0), "82");
        assert_eq!(number(0.001), "0.001");
        assert_eq!(number(0.0), "0");
        assert_eq!(number(f64::NAN), "NaN");
        assert_eq!(number(f64::INFINITY), "inf");
        assert_eq!(fixed(1e308, 3), "1e308");
        assert_eq!(fixed(500.0, 3), "500.000");
        assert_eq!(fixed(1e-300, 4), "1e-300");
        assert_eq!(fixed(0.0, 4), "0.0000");
    }
}
