//! `--set KEY=VALUE` overrides by dotted path, applied to the parsed TOML
//! document before it is deserialised, so every key a file can hold can be
//! overridden the same way and validation sees the final values.

use thiserror::Error;
use toml::{Table, Value};

/// A rejected override.
#[derive(Debug, Error, PartialEq)]
pub enum OverrideError {
    /// Not of the form `a.b.c=value`.
    #[error("--set {0:?}: expected KEY=VALUE with a dotted KEY (e.g. control.damping.d=5)")]
    Syntax(String),
    /// The path runs through a value that is not a table.
    #[error("--set {key}: `{at}` is not a table")]
    NotATable {
        /// The whole key.
        key: String,
        /// The prefix that is not a table.
        at: String,
    },
}

/// Parses `KEY=VALUE`; VALUE is read as a TOML value (number, bool, array,
/// quoted string) and falls back to a bare string (`law=damping`).
pub fn parse(arg: &str) -> Result<(String, Value), OverrideError> {
    let (key, raw) = arg
        .split_once('=')
        .ok_or_else(|| OverrideError::Syntax(arg.into()))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|p| p.trim().is_empty()) {
        return Err(OverrideError::Syntax(arg.into()));
    }
    let raw = raw.trim();
    let value = format!("v = {raw}")
        .parse::<Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(raw.to_string()));
    Ok((key.to_string(), value))
}

/// Sets `key` (dotted) in `doc`, creating intermediate tables.
pub fn apply(doc: &mut Table, key: &str, value: Value) -> Result<(), OverrideError> {
    let parts: Vec<&str> = key.split('.').map(str::trim).collect();
    let Some((last, prefix)) = parts.split_last() else {
        return Err(OverrideError::Syntax(key.into()));
    };
    let mut table = doc;
    for (i, part) in prefix.iter().enumerate() {
        let entry = table
            .entry(part.to_string())
            .or_insert_with(|| Value::Table(Table::new()));
        table = match entry {
            Value::Table(t) => t,
            _ => {
                return Err(OverrideError::NotATable {
                    key: key.into(),
                    at: parts[..=i].join("."),
                });
            }
        };
    }
    table.insert(last.to_string(), value);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_strings_arrays() {
        assert_eq!(parse("a.b=5").unwrap(), ("a.b".into(), Value::Integer(5)));
        assert_eq!(
            parse("law=damping").unwrap().1,
            Value::String("damping".into())
        );
        assert_eq!(parse("x=\"12ms\"").unwrap().1, Value::String("12ms".into()));
        assert!(matches!(parse("n=[0,0,-1]").unwrap().1, Value::Array(_)));
        assert!(parse("novalue").is_err());
        assert!(parse("a..b=1").is_err());
    }

    #[test]
    fn apply_creates_tables_and_rejects_scalars_in_path() {
        let mut doc: Table = "[control]\nlaw = \"none\"\n".parse().unwrap();
        apply(&mut doc, "control.damping.d", Value::Float(5.0)).unwrap();
        assert_eq!(doc["control"]["damping"]["d"], Value::Float(5.0));
        let err = apply(&mut doc, "control.law.x", Value::Integer(1)).unwrap_err();
        assert!(err.to_string().contains("control.law"));
    }
}
