//! Durations in the config are humantime strings ("200ms", "1.5s"), as DESIGN.md asks.
//! Kept as `f64` seconds inside the control core (laws take `dt` in seconds).

use serde::{Deserialize, Deserializer, Serializer};
use std::time::Duration;

fn parse<E: serde::de::Error>(s: &str) -> Result<f64, E> {
    humantime::parse_duration(s)
        .map(|d| d.as_secs_f64())
        .map_err(|e| {
            E::custom(format!(
                "invalid duration {s:?}: {e} (write e.g. \"200ms\")"
            ))
        })
}

fn format(seconds: f64) -> String {
    humantime::format_duration(Duration::from_secs_f64(seconds.max(0.0))).to_string()
}

/// `serde(with)` for a required duration stored as seconds.
pub mod seconds {
    use super::*;
    /// Serialises seconds as a humantime string.
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&format(*v))
    }
    /// Parses a humantime string into seconds.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        let s = String::deserialize(d)?;
        parse(&s)
    }
}

/// `serde(with)` for an optional duration; `"0s"` also means "off".
pub mod optional_seconds {
    use super::*;
    /// Serialises `Some(seconds)` as a humantime string (`None` is skipped by the field attribute).
    pub fn serialize<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(x) => s.serialize_str(&format(*x)),
            None => s.serialize_str("0s"),
        }
    }
    /// Parses a humantime string; zero means disabled.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        let s = String::deserialize(d)?;
        let v = parse(&s)?;
        Ok(if v > 0.0 { Some(v) } else { None })
    }
}
