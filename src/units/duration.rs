//! Durations in every config and scenario file: **one rule** — a string with its unit,
//! as humantime reads it (`"12ms"`, `"500ms"`, `"1.5s"`, `"2s 500ms"`). A bare number is
//! rejected with a hint, because `0.5` means seconds to one reader and milliseconds to the
//! next. Negative durations do not parse. `"0s"` is a valid duration; where a key
//! documents zero as "off" it says so.
//!
//! The same parser serves two in-memory forms: [`std::time::Duration`] for the runtime
//! (`[rsi]`, `[sensor]`) through [`std_duration`], and `f64` seconds for the control, analysis and
//! simulation maths (laws step with `dt` in seconds) through [`seconds`],
//! [`optional_seconds`] and [`present_seconds`].

use std::fmt;
use std::time::Duration;

use serde::de::{self, Visitor};
use serde::{Deserializer, Serializer};

/// Parses a duration string (`"36ms"`); the error text explains the rule.
pub fn parse(s: &str) -> Result<Duration, String> {
    humantime::parse_duration(s.trim())
        .map_err(|e| format!("invalid duration {s:?}: {e} (write e.g. \"500ms\" or \"2s\")"))
}

/// Formats a duration the way [`parse`] reads it back (`"36ms"`, `"1s 500ms"`).
pub fn format(d: Duration) -> String {
    humantime::format_duration(d).to_string()
}

/// Formats seconds (non-finite or negative values, which never come out of [`parse`],
/// as plain numbers so nothing is hidden).
pub fn format_seconds(seconds: f64) -> String {
    if seconds.is_finite() && (0.0..1e12).contains(&seconds) {
        format(Duration::from_secs_f64(seconds))
    } else {
        format!("{} s", super::number(seconds))
    }
}

/// The visitor behind every duration field: strings parse, numbers are refused.
struct DurationVisitor;

/// What follows the number in the bare-number message, up to the hint.
const BARE: &str = ": a bare number is not a duration; write it with its unit, e.g. ";

fn bare_number<E: de::Error>(v: impl fmt::Display) -> E {
    E::custom(format!("invalid duration {v}{BARE}\"{v}s\" or \"500ms\""))
}

/// Keys whose durations are a few cycles long (`rsi.cycle = "12ms"`), so a
/// bare number there most likely meant milliseconds.
const MILLISECOND_KEYS: &[&str] = &[
    "cycle",
    "late_after",
    "stale_after",
    "dead_time",
    "max_hold",
];

/// The bare-number message of a duration deserialiser, with a hint that fits
/// `key` (a dotted path): for a cycle-scale key (`rsi.cycle = 12`) a number
/// of 1 or more is hinted in milliseconds (`"12ms"`), anything else in
/// seconds. Other messages come back unchanged.
pub(crate) fn hint_for_key(key: &str, message: &str) -> String {
    let Some((v, _)) = message
        .strip_prefix("invalid duration ")
        .and_then(|rest| rest.split_once(BARE))
    else {
        return message.to_string();
    };
    let last = key.rsplit('.').next().unwrap_or(key);
    let ms = MILLISECOND_KEYS.contains(&last) && v.parse::<f64>().is_ok_and(|x| x >= 1.0);
    if ms {
        format!("invalid duration {v}{BARE}\"{v}ms\" (or \"{v}s\" if seconds were meant)")
    } else {
        format!("invalid duration {v}{BARE}\"{v}s\" or \"500ms\"")
    }
}

impl Visitor<'_> for DurationVisitor {
    type Value = Duration;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a duration string such as \"500ms\"")
    }

    fn visit_str<E: de::Error>(self, s: &str) -> Result<Duration, E> {
        parse(s).map_err(E::custom)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<Duration, E> {
        Err(bare_number(v))
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<Duration, E> {
        Err(bare_number(v))
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<Duration, E> {
        Err(bare_number(v))
    }
}

fn deserialize_duration<'de, D: Deserializer<'de>>(d: D) -> Result<Duration, D::Error> {
    d.deserialize_any(DurationVisitor)
}

/// `serde(with)` for a [`Duration`] field.
pub mod std_duration {
    use super::*;

    /// Writes the duration as a string.
    pub(crate) fn serialize<S: Serializer>(v: &Duration, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&format(*v))
    }

    /// Reads a duration string.
    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Duration, D::Error> {
        deserialize_duration(d)
    }
}

/// `serde(with)` for a duration kept as `f64` seconds.
pub mod seconds {
    use super::*;

    /// Writes the seconds as a duration string.
    pub(crate) fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&format_seconds(*v))
    }

    /// Reads a duration string into seconds.
    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        deserialize_duration(d).map(|v| v.as_secs_f64())
    }
}

/// `serde(with)` for an optional duration in seconds where `"0s"` means off (TOML has
/// no null); `None` is written as `"0s"`.
pub mod optional_seconds {
    use super::*;

    /// Writes `Some(seconds)` as a duration string, `None` as `"0s"`.
    pub(crate) fn serialize<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&v.map_or_else(|| "0s".to_string(), format_seconds))
    }

    /// Reads a duration string; zero is `None` (off).
    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        let v = deserialize_duration(d)?.as_secs_f64();
        Ok((v > 0.0).then_some(v))
    }
}

/// `serde(with)` for an optional duration in seconds where an absent key is `None` and
/// any written duration (`"0s"` included) is `Some`; pair it with `default` and
/// `skip_serializing_if = "Option::is_none"`.
pub mod present_seconds {
    use super::*;

    /// Writes `Some(seconds)` as a duration string (`None` is skipped by the field).
    pub(crate) fn serialize<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&format_seconds(v.unwrap_or(0.0)))
    }

    /// Reads a duration string into `Some(seconds)`.
    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        deserialize_duration(d).map(|v| Some(v.as_secs_f64()))
    }
}

#[cfg(test)]
mod tests {
    use serde::{Deserialize, Serialize};

    #[derive(Debug, Deserialize, Serialize, PartialEq)]
    struct T {
        #[serde(with = "super::std_duration")]
        d: std::time::Duration,
        #[serde(with = "super::seconds")]
        s: f64,
        #[serde(with = "super::optional_seconds")]
        o: Option<f64>,
    }

    #[test]
    fn strings_parse_and_round_trip() {
        let t: T = toml::from_str("d = \"12ms\"\ns = \"1.5s\"\no = \"0s\"").unwrap();
        assert_eq!(t.d, std::time::Duration::from_millis(12));
        assert_eq!(t.s, 1.5);
        assert_eq!(t.o, None);
        let back: T = toml::from_str(&toml::to_string(&t).unwrap()).unwrap();
        assert_eq!(back, t);
    }

    #[test]
    fn bare_numbers_are_refused_with_a_hint() {
        let e = toml::from_str::<T>("d = \"1ms\"\ns = 0.5\no = \"0s\"").unwrap_err();
        assert!(
            e.message()
                .contains("write it with its unit, e.g. \"0.5s\""),
            "{e}"
        );
        let e = toml::from_str::<T>("d = 12\ns = \"1s\"\no = \"0s\"").unwrap_err();
        assert!(e.message().contains("bare number"), "{e}");
    }

    #[test]
    fn the_hint_fits_the_key() {
        let e = toml::from_str::<T>("d = 12\ns = \"1s\"\no = \"0s\"").unwrap_err();
        let m = e.message();
        assert_eq!(
            super::hint_for_key("rsi.cycle", m),
            "invalid duration 12: a bare number is not a duration; write it with its unit, e.g. \"12ms\" (or \"12s\" if seconds were meant)"
        );
        assert!(
            super::hint_for_key("rsi.late_after", m).contains("e.g. \"12ms\""),
            "{m}"
        );
        // A fraction on a cycle key, or a key of seconds: seconds.
        let e = toml::from_str::<T>("d = 0.012\ns = \"1s\"\no = \"0s\"").unwrap_err();
        assert!(
            super::hint_for_key("rsi.cycle", e.message()).ends_with("e.g. \"0.012s\" or \"500ms\""),
            "{e}"
        );
        assert!(
            super::hint_for_key("record.max_duration", m).ends_with("e.g. \"12s\" or \"500ms\"")
        );
        assert_eq!(super::hint_for_key("rsi.cycle", "other"), "other");
    }

    #[test]
    fn garbage_and_negative_durations_are_refused() {
        for bad in ["\"fast\"", "\"-1s\"", "\"36 parsecs\""] {
            let text = format!("d = {bad}\ns = \"1s\"\no = \"0s\"");
            let e = toml::from_str::<T>(&text).unwrap_err();
            assert!(e.message().contains("invalid duration"), "{bad}: {e}");
        }
    }
}
