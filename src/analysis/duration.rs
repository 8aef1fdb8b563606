//! `serde(with)` for the cell's durations: a humantime string (`"36ms"`, as the control
//! section writes durations) or a bare number of seconds. Stored as `f64` seconds.

use serde::de::{self, Visitor};
use serde::{Deserializer, Serializer};
use std::fmt;
use std::time::Duration;

/// Serialises seconds as a humantime string (a number if it cannot be one, e.g. NaN).
pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.is_finite() && *v >= 0.0 && *v < 1e9 {
        s.serialize_str(&humantime::format_duration(Duration::from_secs_f64(*v)).to_string())
    } else {
        s.serialize_f64(*v)
    }
}

/// Parses a humantime string or a non-negative number of seconds.
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    d.deserialize_any(Seconds)
}

struct Seconds;

fn seconds<E: de::Error>(v: f64) -> Result<f64, E> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(E::custom(format!(
            "invalid duration {v}: seconds must be finite and ≥ 0 (or write e.g. \"36ms\")"
        )))
    }
}

impl Visitor<'_> for Seconds {
    type Value = f64;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a duration such as \"36ms\" or a number of seconds")
    }

    fn visit_str<E: de::Error>(self, s: &str) -> Result<f64, E> {
        humantime::parse_duration(s)
            .map(|d| d.as_secs_f64())
            .map_err(|e| E::custom(format!("invalid duration {s:?}: {e} (write e.g. \"36ms\")")))
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<f64, E> {
        seconds(v)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<f64, E> {
        seconds(v as f64)
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<f64, E> {
        seconds(v as f64)
    }
}
