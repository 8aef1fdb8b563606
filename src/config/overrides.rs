//! `--set KEY=VALUE` overrides by dotted path, applied to the parsed TOML
//! document before it is deserialised, so every key a file can hold can be
//! overridden the same way and validation sees the final values.

use thiserror::Error;
use toml::{Table, Value};

/// A rejected override; `flag` is the option it came from (`--set`, `--sweep`)
/// and `arg` the argument as given.
#[derive(Debug, Error, PartialEq)]
pub enum OverrideError {
    /// Not of the form `a.b.c=value`.
    #[error("{flag} {arg:?}: expected KEY=VALUE with a dotted KEY (e.g. control.damping.d=5)")]
    Syntax {
        /// `--set` or `--sweep`.
        flag: &'static str,
        /// The argument as given.
        arg: String,
    },
    /// A key part that indexes an array (`schedule[0]`, `tool.0`): an override
    /// replaces a whole value.
    #[error(
        "{flag} {arg}: `{part}` indexes an array, which {flag} cannot do: set the whole array, e.g. {flag} '{whole}=[…]'"
    )]
    Index {
        /// `--set` or `--sweep`.
        flag: &'static str,
        /// The argument as given.
        arg: String,
        /// The offending key part.
        part: String,
        /// The key of the array.
        whole: String,
    },
    /// The path runs through a value that is not a table.
    #[error("{flag} {arg}: `{at}` is not a table")]
    NotATable {
        /// `--set` or `--sweep`.
        flag: &'static str,
        /// The argument as given.
        arg: String,
        /// The prefix that is not a table.
        at: String,
    },
}

/// Parses `KEY=VALUE` given to `flag`; VALUE is read as a TOML value (number,
/// bool, array, quoted string) and falls back to a bare string (`law=damping`).
pub fn parse(flag: &'static str, arg: &str) -> Result<(String, Value), OverrideError> {
    let syntax = || OverrideError::Syntax {
        flag,
        arg: arg.into(),
    };
    let (key, raw) = arg.split_once('=').ok_or_else(syntax)?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|p| p.trim().is_empty()) {
        return Err(syntax());
    }
    let parts: Vec<&str> = key.split('.').map(str::trim).collect();
    for (i, part) in parts.iter().enumerate() {
        let bracket = part.find('[');
        if bracket.is_some() || part.contains(']') || part.bytes().all(|b| b.is_ascii_digit()) {
            let mut whole = parts.get(..i).unwrap_or_default().join(".");
            if let Some(name) = bracket
                .and_then(|b| part.get(..b))
                .filter(|n| !n.is_empty())
            {
                if !whole.is_empty() {
                    whole.push('.');
                }
                whole.push_str(name);
            }
            return Err(OverrideError::Index {
                flag,
                arg: arg.into(),
                part: (*part).to_string(),
                whole,
            });
        }
    }
    let raw = raw.trim();
    let value = format!("v = {raw}")
        .parse::<Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(raw.to_string()));
    Ok((key.to_string(), value))
}

/// Sets `key` (dotted) in `doc`, creating intermediate tables; returns the
/// dotted paths of the tables it created (the override wrote them). `flag`
/// and `arg` name the override in errors.
pub fn apply(
    flag: &'static str,
    arg: &str,
    doc: &mut Table,
    key: &str,
    value: Value,
) -> Result<Vec<String>, OverrideError> {
    let parts: Vec<&str> = key.split('.').map(str::trim).collect();
    let Some((last, prefix)) = parts.split_last() else {
        return Err(OverrideError::Syntax {
            flag,
            arg: arg.into(),
        });
    };
    let mut created = Vec::new();
    let mut table = doc;
    for (i, part) in prefix.iter().enumerate() {
        let entry = table.entry(part.to_string()).or_insert_with(|| {
            created.push(parts[..=i].join("."));
            Value::Table(Table::new())
        });
        table = match entry {
            Value::Table(t) => t,
            _ => {
                return Err(OverrideError::NotATable {
                    flag,
                    arg: arg.into(),
                    at: parts[..=i].join("."),
                });
            }
        };
    }
    table.insert(last.to_string(), value);
    Ok(created)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_strings_arrays() {
        let parse = |a| parse("--set", a);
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
    fn array_indices_are_refused_with_the_whole_array_named() {
        let e = parse("--set", "control.schedule[0].at=1s").unwrap_err();
        assert_eq!(
            e.to_string(),
            "--set control.schedule[0].at=1s: `schedule[0]` indexes an array, which --set cannot do: set the whole array, e.g. --set 'control.schedule=[…]'"
        );
        let e = parse("--sweep", "robot.tool.0=5").unwrap_err().to_string();
        assert!(
            e.starts_with("--sweep robot.tool.0=5: `0` indexes an array")
                && e.contains("'robot.tool=[…]'"),
            "{e}"
        );
    }

    #[test]
    fn apply_creates_tables_and_rejects_scalars_in_path() {
        let mut doc: Table = "[control]\nlaw = \"none\"\n".parse().unwrap();
        let created = apply(
            "--set",
            "a",
            &mut doc,
            "control.damping.d",
            Value::Float(5.0),
        );
        assert_eq!(created.unwrap(), ["control.damping"]);
        assert_eq!(doc["control"]["damping"]["d"], Value::Float(5.0));
        let err = apply("--set", "a", &mut doc, "control.law.x", Value::Integer(1)).unwrap_err();
        assert!(err.to_string().contains("control.law"));
    }
}
