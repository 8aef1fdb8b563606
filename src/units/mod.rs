//! Units in configs and messages: durations written with their unit
//! (`"12ms"`, [`duration`]) and numbers shown without 300-digit decimals
//! ([`number`]). The lowest layer above `platform`: it imports nothing of
//! the crate.

pub mod duration;
mod number;

pub use number::{fixed, number};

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
    "hold",
    "hold_max",
    "late_after",
    "lead",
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
pub(crate) fn is_duration(key: &str) -> bool {
    let last = key.rsplit(['.', ']']).next().unwrap_or(key);
    DURATION_KEYS.contains(&last)
}

/// The value of `key` as a message shows it: a duration with its unit
/// (`1h`, `1ms`), any other number by [`number`].
pub fn value(key: &str, x: f64) -> String {
    if is_duration(key) {
        duration::format_seconds(x)
    } else {
        number(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_keep_their_unit() {
        assert_eq!(value("cell.dead_time", 3600.0), "1h");
        assert_eq!(value("control.identification.duration", 0.001), "1ms");
        assert_eq!(value("control.schedule[2].at", 1.5), "1s 500ms");
        assert_eq!(value("cell.stiffness", 1e308), "1e308");
        assert_eq!(value("cell.dead_time", -1.0), "-1 s");
        assert_eq!(value("cell.dead_time", 1e300), "1e300 s");
        // control.tracking.hold (issue 18) is written "1s": its refusal says "11s", not "11".
        assert_eq!(value("control.tracking.hold", 11.0), "11s");
    }
}
