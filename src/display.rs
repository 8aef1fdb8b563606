//! How numbers show in messages: never as a 300-digit decimal, durations with
//! their unit.

use crate::duration::format_seconds;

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

/// The last part of keys whose value is a duration, held in seconds.
const DURATION_KEYS: &[&str] = &[
    "at",
    "blend",
    "cycle",
    "dead_time",
    "duration",
    "filter_f1",
    "filter_f2",
    "filter_f3",
    "hold_max",
    "late_after",
    "max_dead_time",
    "max_duration",
    "max_hold",
    "stale_after",
    "stiffness_window",
    "time_constant",
    "window",
];

/// Whether the value of dotted `key` is a duration (seconds in memory, written
/// with a unit in a file).
pub fn is_duration(key: &str) -> bool {
    let last = key.rsplit(['.', ']']).next().unwrap_or(key);
    DURATION_KEYS.contains(&last)
}

/// The value of `key` as a message shows it: a duration with its unit
/// (`1h`, `1ms`), any other number by [`number`].
pub fn value(key: &str, x: f64) -> String {
    if is_duration(key) {
        format_seconds(x)
    } else {
        number(x)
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

    #[test]
    fn durations_keep_their_unit() {
        assert_eq!(value("cell.dead_time", 3600.0), "1h");
        assert_eq!(value("control.identification.duration", 0.001), "1ms");
        assert_eq!(value("control.schedule[2].at", 1.5), "1s 500ms");
        assert_eq!(value("cell.stiffness", 1e308), "1e308");
        assert_eq!(value("cell.dead_time", -1.0), "-1 s");
        assert_eq!(value("cell.dead_time", 1e300), "1e300 s");
    }
}
