//! Findings of the validation path: each names the key, the value, the valid range
//! (or what is required) and — once attributed — the source that wrote the value.
//!
//! A finding's text is `SOURCE: KEY = VALUE: RULE`, e.g.
//! `damping.toml:19: rsi.cycle = 0s: must be ≥ 1ms and ≤ 1s`.

use std::fmt;

use super::layers::{Provenance, Source};

/// What a finding does to a start.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    /// `serve` refuses to start; `check-config` exits 1.
    Refuse,
    /// Reported once at start; the gateway runs.
    Warn,
}

/// One problem with one key.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// Dotted key (`control.damping.d`, `control.schedule[1].at`).
    pub key: String,
    /// The value as the user wrote it (empty: none applies; filled from the
    /// effective config when a check does not know it).
    pub value: Option<String>,
    /// The valid range or what is required (`must be > 0`).
    pub rule: String,
    /// Refuse or warn.
    pub severity: Severity,
    /// Where the value came from (attributed by the validation path).
    pub source: Option<Source>,
}

impl fmt::Display for Finding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(s) = &self.source {
            write!(f, "{s}: ")?;
        }
        match &self.value {
            Some(v) => write!(f, "{} = {v}: {}", self.key, self.rule),
            None => write!(f, "{}: {}", self.key, self.rule),
        }
    }
}

impl Finding {
    /// A refusal of `key`.
    pub fn refuse(key: impl Into<String>, value: Option<String>, rule: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            value,
            rule: rule.into(),
            severity: Severity::Refuse,
            source: None,
        }
    }

    /// A warning about `key`.
    pub fn warn(key: impl Into<String>, value: Option<String>, rule: impl Into<String>) -> Self {
        Self {
            severity: Severity::Warn,
            ..Self::refuse(key, value, rule)
        }
    }

    /// Sets the source explicitly (a finding about the controller XML).
    pub(crate) fn sourced(mut self, source: Source) -> Self {
        self.source = Some(source);
        self
    }
}

/// `s`, or — when it is a float's full decimal expansion (more than 21
/// characters, not an integer type's) — the number in exponent notation.
fn readable(s: String) -> String {
    if s.len() > 21
        && s.parse::<i128>().is_err()
        && let Ok(x) = s.parse::<f64>()
    {
        return crate::units::number(x);
    }
    s
}

/// The findings of one validation run (in check order until sorted).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Findings {
    items: Vec<Finding>,
}

impl Findings {
    /// Adds a finding.
    pub fn push(&mut self, f: Finding) {
        self.items.push(f);
    }

    /// Refuses `key = value` with `rule` unless `ok`. A number too long to
    /// read (`1e308` as 309 digits) is shown in exponent notation.
    pub fn require(&mut self, key: &str, value: impl fmt::Display, ok: bool, rule: &str) {
        if !ok {
            self.push(Finding::refuse(
                key,
                Some(readable(value.to_string())),
                rule,
            ));
        }
    }

    /// `value` must be finite and > 0 (a duration key's value is shown with its unit).
    pub fn positive(&mut self, key: &str, value: f64) {
        let shown = crate::units::value(key, value);
        self.require(key, shown, value.is_finite() && value > 0.0, "must be > 0");
    }

    /// `value` must be finite and ≥ 0 (a duration key's value is shown with its unit).
    pub fn non_negative(&mut self, key: &str, value: f64) {
        let shown = crate::units::value(key, value);
        self.require(key, shown, value.is_finite() && value >= 0.0, "must be ≥ 0");
    }

    /// `value` must lie in `lo..=hi`.
    pub fn within<T: PartialOrd + fmt::Display>(&mut self, key: &str, value: T, lo: T, hi: T) {
        let rule = format!("must be {lo}..={hi}");
        let ok = value >= lo && value <= hi;
        self.require(key, value, ok, &rule);
    }

    /// A duration that must lie in `lo..=hi`.
    pub(crate) fn duration_within(
        &mut self,
        key: &str,
        value: std::time::Duration,
        lo: std::time::Duration,
        hi: std::time::Duration,
    ) {
        let f = crate::units::duration::format;
        let rule = format!("must be ≥ {} and ≤ {}", f(lo), f(hi));
        self.require(key, f(value), value >= lo && value <= hi, &rule);
    }

    /// The findings so far.
    pub fn iter(&self) -> impl Iterator<Item = &Finding> {
        self.items.iter()
    }

    /// Whether any finding refuses a start.
    pub fn refuses(&self) -> bool {
        self.items.iter().any(|f| f.severity == Severity::Refuse)
    }

    /// Attributes every finding to its source; `value_of` fills values a check did
    /// not know (from the effective config).
    pub fn attribute(&mut self, p: &Provenance, value_of: impl Fn(&str) -> Option<String>) {
        for f in &mut self.items {
            if f.value.is_none() {
                f.value = value_of(&f.key);
            }
            if f.source.is_none() {
                f.source = Some(p.attributed(&f.key));
            }
        }
    }

    /// Orders the findings by `rank` of their source (a stable sort: findings
    /// of one source keep the order the checks found them in).
    pub(crate) fn sort_by_source<K: Ord>(&mut self, rank: impl Fn(Option<&Source>) -> K) {
        self.items.sort_by_key(|f| rank(f.source.as_ref()));
    }

    /// Splits into refusals and warnings.
    pub fn split(self) -> (Vec<Finding>, Vec<Finding>) {
        self.items
            .into_iter()
            .partition(|f| f.severity == Severity::Refuse)
    }
}

/// The refusals of a validation run (what `serve` and `check-config` print).
#[derive(Debug, Clone, PartialEq)]
pub struct Refusals(pub Vec<Finding>);

impl fmt::Display for Refusals {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0.as_slice() {
            [one] => write!(f, "{one}"),
            many => {
                write!(f, "{} invalid values:", many.len())?;
                for x in many {
                    write!(f, "\n  {x}")?;
                }
                Ok(())
            }
        }
    }
}
