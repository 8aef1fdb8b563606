//! The one config loader, shared by gateway configs and scenarios: layers merged in
//! order — built-in defaults < the file < `--set KEY=VALUE` < dedicated flags — into one
//! TOML document, then deserialised once. Every key remembers the layer that wrote it
//! last ([`Provenance`]), so an error (or `check-config`'s listing) names the real
//! source: the file with its line, `--set`, or the flag — never a line of a
//! re-serialised merge.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use toml::de::{DeTable, DeValue};
use toml::{Table, Value};

use super::ConfigError;
use super::overrides;

/// Where an effective value came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// Not written anywhere: the built-in default.
    Default,
    /// The built-in default of a key that a file (named) did not write, as findings
    /// report it.
    Unwritten {
        /// The file the config came from.
        origin: String,
    },
    /// A config or scenario file (or embedded text named like one), with the line of
    /// the key where the parser knows it.
    File {
        /// File name as given.
        path: String,
        /// 1-based line.
        line: Option<usize>,
    },
    /// A `--set KEY=VALUE` argument (or a value of `--sweep KEY=A..B:N`).
    Set {
        /// The option: `--set` or `--sweep`.
        flag: &'static str,
        /// The argument as given.
        arg: String,
    },
    /// A dedicated command-line flag (`--listen`, `--sensor`, …) or a value the
    /// command itself supplies (named like a flag).
    Flag(&'static str),
    /// The controller's Ethernet config (KUKA XML).
    Xml {
        /// File name.
        path: String,
        /// 1-based line, where one applies.
        line: Option<usize>,
    },
}

impl Source {
    /// The source with the argument as given, where it has one (`--set
    /// nope.key=1`); otherwise as displayed. What a deserialisation error shows:
    /// its key alone may not be the one the argument wrote.
    pub(crate) fn with_arg(&self) -> String {
        match self {
            Source::Set { flag, arg } => format!("{flag} {arg}"),
            s => s.to_string(),
        }
    }
}

impl fmt::Display for Source {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Source::Default => f.write_str("default"),
            Source::Unwritten { origin } => write!(f, "{origin} (default)"),
            Source::File { path, line: None } | Source::Xml { path, line: None } => {
                f.write_str(path)
            }
            Source::File {
                path,
                line: Some(l),
            }
            | Source::Xml {
                path,
                line: Some(l),
            } => write!(f, "{path}:{l}"),
            Source::Set { flag, .. } => f.write_str(flag),
            Source::Flag(name) => f.write_str(name),
        }
    }
}

/// Which layer wrote which key: dotted paths as errors spell them (`rsi.cycle`,
/// `control.schedule[1].at`).
#[derive(Debug, Clone, Default)]
pub struct Provenance {
    keys: BTreeMap<String, Source>,
    origin: String,
    base: PathBuf,
    sets: Vec<(&'static str, String)>,
    flags: Vec<(&'static str, String)>,
}

impl Provenance {
    /// The source of `key`: its own entry, else that of the nearest enclosing array
    /// element a layer wrote (a `[[script]]` entry lacking the key), else the default.
    /// A key merely inside a written table keeps its default: the table's header
    /// line did not write it.
    pub fn source(&self, key: &str) -> Source {
        if let Some(s) = self.keys.get(key) {
            return s.clone();
        }
        let mut k = key;
        while let Some(i) = k.rfind(['.', '[']) {
            k = k.get(..i).unwrap_or_default();
            if k.ends_with(']')
                && let Some(s) = self.keys.get(k)
            {
                return s.clone();
            }
        }
        Source::Default
    }

    /// [`source`](Self::source), with the default named after the file the config
    /// came from (what an error message shows).
    pub fn attributed(&self, key: &str) -> Source {
        match self.source(key) {
            Source::Default => Source::Unwritten {
                origin: self.origin.clone(),
            },
            s => s,
        }
    }

    /// The file (or embedded text) the first layer came from.
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// The directory file-relative paths resolve against.
    pub fn base(&self) -> &Path {
        &self.base
    }

    /// The `--set` (and `--sweep`) arguments, in order, each with its option.
    pub fn sets(&self) -> &[(&'static str, String)] {
        &self.sets
    }

    /// The flags applied, each with the key it wrote.
    pub fn flags(&self) -> &[(&'static str, String)] {
        &self.flags
    }

    /// How many keys the file wrote that no later layer replaced.
    pub(crate) fn file_keys(&self) -> usize {
        self.keys
            .values()
            .filter(|s| matches!(s, Source::File { .. }))
            .count()
    }

    /// Records a source for `key` (e.g. a value a command derives), replacing what
    /// was recorded below it.
    pub fn record(&mut self, key: &str, source: Source) {
        self.forget_below(key);
        self.keys.insert(key.to_string(), source);
    }

    fn forget_below(&mut self, key: &str) {
        let dot = format!("{key}.");
        let bracket = format!("{key}[");
        self.keys
            .retain(|k, _| k != key && !k.starts_with(&dot) && !k.starts_with(&bracket));
    }

    fn record_value(&mut self, key: &str, value: &Value, source: &Source) {
        self.record(key, source.clone());
        match value {
            Value::Table(t) => {
                for (k, v) in t {
                    self.record_value(&format!("{key}.{k}"), v, source);
                }
            }
            Value::Array(a) => {
                for (i, v) in a.iter().enumerate() {
                    self.record_value(&format!("{key}[{i}]"), v, source);
                }
            }
            _ => {}
        }
    }
}

/// A config document being assembled layer by layer.
#[derive(Debug, Clone)]
pub struct Layers {
    doc: Table,
    provenance: Provenance,
}

/// A deserialised config with the provenance of its keys.
#[derive(Debug, Clone)]
pub struct Loaded<T> {
    /// The value.
    pub value: T,
    /// Which layer wrote which key.
    pub provenance: Provenance,
}

fn line_of(text: &str, offset: usize) -> usize {
    text.get(..offset).map_or(1, |before| {
        before.bytes().filter(|b| *b == b'\n').count() + 1
    })
}

fn column_of(text: &str, offset: usize) -> usize {
    text.get(..offset).map_or(1, |before| {
        before.rfind('\n').map_or(before.chars().count(), |i| {
            before.get(i + 1..).map_or(0, |s| s.chars().count())
        }) + 1
    })
}

/// The dotted name of the key the TOML parser found twice, from its `span` (the
/// repeated key part): the key parts of its line up to the span, under the table
/// header above it (or, in a header, the header's parts up to the span).
fn duplicated_key(text: &str, span: std::ops::Range<usize>) -> Option<String> {
    let line_start = text.get(..span.start)?.rfind('\n').map_or(0, |i| i + 1);
    let upto = text.get(line_start..span.end)?;
    let parts = |s: &str| -> Vec<String> {
        s.split('.')
            .map(|p| p.trim().trim_matches(['"', '\'']).to_string())
            .filter(|p| !p.is_empty())
            .collect()
    };
    let mut path = Vec::new();
    let trimmed = upto.trim_start();
    if let Some(header) = trimmed.strip_prefix('[') {
        // `[a.b]` (or `[[a.b]]`) defined twice.
        path.extend(parts(header.trim_start_matches('[')));
    } else {
        // Under the last header above the line.
        if let Some(h) = text.get(..line_start)?.lines().rev().find_map(table_header) {
            path.extend(parts(h));
        }
        // `k.l = …` or `k = { l = …, m = … }`: each `{` opens the key before its `=`.
        let mut pieces = upto.split('{').peekable();
        while let Some(piece) = pieces.next() {
            let pair = piece.rsplit(',').next().unwrap_or(piece);
            let key = if pieces.peek().is_some() {
                pair.rsplit_once('=').map_or(pair, |(k, _)| k)
            } else {
                pair
            };
            path.extend(parts(key));
        }
    }
    (!path.is_empty()).then(|| path.join("."))
}

/// The name inside a `[table]` or `[[array]]` header line (nothing after it but a
/// comment); `None` for any other line.
fn table_header(line: &str) -> Option<&str> {
    let t = line.trim();
    let inner = t.strip_prefix("[[").or_else(|| t.strip_prefix('['))?;
    let (name, rest) = inner.split_once(']')?;
    let rest = rest.trim_start_matches(']').trim_start();
    (rest.is_empty() || rest.starts_with('#')).then_some(name)
}

fn walk_table(text: &str, prefix: &str, table: &DeTable<'_>, p: &mut Provenance) {
    for (key, value) in table.iter() {
        let path = if prefix.is_empty() {
            key.get_ref().to_string()
        } else {
            format!("{prefix}.{}", key.get_ref())
        };
        let line = line_of(text, key.span().start);
        p.keys.insert(
            path.clone(),
            Source::File {
                path: p.origin.clone(),
                line: Some(line),
            },
        );
        walk_value(text, &path, value.get_ref(), p);
    }
}

fn walk_value(text: &str, path: &str, value: &DeValue<'_>, p: &mut Provenance) {
    match value {
        DeValue::Table(t) => walk_table(text, path, t, p),
        DeValue::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                let item = format!("{path}[{i}]");
                p.keys.insert(
                    item.clone(),
                    Source::File {
                        path: p.origin.clone(),
                        line: Some(line_of(text, v.span().start)),
                    },
                );
                walk_value(text, &item, v.get_ref(), p);
            }
        }
        _ => {}
    }
}

impl Layers {
    /// The defaults alone (no file): every key comes from the built-in default.
    pub fn defaults(origin: &str, base: &Path) -> Self {
        Self {
            doc: Table::new(),
            provenance: Provenance {
                origin: origin.to_string(),
                base: base.to_path_buf(),
                ..Provenance::default()
            },
        }
    }

    /// Reads `path` as the file layer; relative paths inside it resolve against its
    /// directory.
    pub fn file(path: &Path) -> Result<Self, ConfigError> {
        let text = crate::platform::fs::read_text(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        Self::text(&text, &path.display().to_string(), base)
    }

    /// Parses `text` as the file layer; `origin` names it in errors, `base` is where
    /// its relative paths resolve.
    pub fn text(text: &str, origin: &str, base: &Path) -> Result<Self, ConfigError> {
        let syntax = |e: toml::de::Error| {
            let at = e.span().map_or(0, |s| s.start);
            if e.message().trim_end() == "duplicate key"
                && let Some(key) = e.span().and_then(|s| duplicated_key(text, s))
            {
                return ConfigError::DuplicateKey {
                    origin: origin.to_string(),
                    line: line_of(text, at),
                    key,
                };
            }
            ConfigError::Syntax {
                origin: origin.to_string(),
                line: line_of(text, at),
                column: column_of(text, at),
                message: e.message().trim_end().to_string(),
            }
        };
        let doc: Table = toml::from_str(text).map_err(syntax)?;
        let mut layers = Self::defaults(origin, base);
        let spanned = DeTable::parse(text).map_err(syntax)?;
        walk_table(text, "", spanned.get_ref(), &mut layers.provenance);
        layers.doc = doc;
        Ok(layers)
    }

    /// A file layer made from a value the program already holds (an embedded
    /// scenario's gateway view); its keys are attributed to `origin` without lines.
    pub fn from_table(doc: Table, origin: &str, base: &Path) -> Self {
        let mut layers = Self::defaults(origin, base);
        let source = Source::File {
            path: origin.to_string(),
            line: None,
        };
        for (k, v) in &doc {
            layers.provenance.record_value(k, v, &source);
        }
        layers.doc = doc;
        layers
    }

    /// Applies `--set KEY=VALUE` arguments in order.
    pub fn set(mut self, sets: &[String]) -> Result<Self, ConfigError> {
        for arg in sets {
            self = self.set_as("--set", arg, arg)?;
        }
        Ok(self)
    }

    /// Applies the `KEY=VALUE` override `arg` on behalf of `flag`, which names
    /// it `label` in errors (`--sweep` writes one value of `KEY=A..B:N`). The
    /// tables it creates are its own: an unknown key is blamed on it.
    pub(crate) fn set_as(
        mut self,
        flag: &'static str,
        label: &str,
        arg: &str,
    ) -> Result<Self, ConfigError> {
        let (key, value) = overrides::parse(flag, arg)?;
        let created = overrides::apply(flag, arg, &mut self.doc, &key, value.clone())?;
        let source = Source::Set {
            flag,
            arg: label.to_string(),
        };
        for table in created {
            self.provenance.keys.insert(table, source.clone());
        }
        self.provenance.record_value(&key, &value, &source);
        self.provenance.sets.push((flag, label.to_string()));
        Ok(self)
    }

    /// Applies a dedicated flag that writes `key`.
    pub fn flag(
        mut self,
        flag: &'static str,
        key: &str,
        value: Value,
    ) -> Result<Self, ConfigError> {
        for table in overrides::apply(flag, key, &mut self.doc, key, value.clone())? {
            self.provenance.keys.insert(table, Source::Flag(flag));
        }
        self.provenance
            .record_value(key, &value, &Source::Flag(flag));
        self.provenance.flags.push((flag, key.to_string()));
        Ok(self)
    }

    /// Applies a flag that removes `key` (back to its default, e.g. `--no-record`).
    pub fn unset(mut self, flag: &'static str, key: &str) -> Self {
        let parts: Vec<&str> = key.split('.').collect();
        if let Some((last, prefix)) = parts.split_last() {
            let mut table = Some(&mut self.doc);
            for part in prefix {
                table = table
                    .and_then(|t| t.get_mut(*part))
                    .and_then(Value::as_table_mut);
            }
            if let Some(t) = table {
                t.remove(*last);
            }
        }
        self.provenance.record(key, Source::Flag(flag));
        self.provenance.flags.push((flag, key.to_string()));
        self
    }

    /// Deserialises the merged document; an error names the key and the layer that
    /// wrote it.
    pub fn load<T: DeserializeOwned>(self) -> Result<Loaded<T>, ConfigError> {
        let Layers { doc, provenance } = self;
        match serde_path_to_error::deserialize::<_, T>(Value::Table(doc)) {
            Ok(value) => Ok(Loaded { value, provenance }),
            Err(e) => {
                let key = e.path().to_string();
                let key = if key == "." { String::new() } else { key };
                // The document itself (a required top-level table is missing):
                // the file, not "its default".
                let at = if key.is_empty() {
                    Source::File {
                        path: provenance.origin().to_string(),
                        line: None,
                    }
                } else {
                    provenance.attributed(&key)
                };
                let message = e.into_inner().message().trim_end().to_string();
                Err(ConfigError::Value {
                    message: crate::units::duration::hint_for_key(&key, &message),
                    at,
                    key,
                })
            }
        }
    }
}

impl<T> Loaded<T> {
    /// Resolves a path value written by the file layer against the file's directory
    /// (command-line paths stay relative to the working directory).
    pub fn resolve(&self, key: &str, path: &mut PathBuf) {
        if path.is_relative() && matches!(self.provenance.source(key), Source::File { .. }) {
            *path = self.provenance.base.join(&*path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_duplicate_key_is_named_with_its_table() {
        for (text, line, key) in [
            (
                "[rsi]\ncycle = 1\ndecimals = 4\ndecimals = 5\n",
                4,
                "rsi.decimals",
            ),
            ("[rsi]\na = 1\n[rsi] # again\nb = 2\n", 3, "rsi"),
            (
                "[control.damping]\nd = 1\n[control]\nlaw = 1\ndamping.d = 2\n",
                5,
                "control.damping",
            ),
            ("[x]\na = { d = 1, d = 2 }\n", 2, "x.a.d"),
            ("[x]\n\"q k\" = 1\n'q k' = 2\n", 3, "x.q k"),
            ("a.b = 1\na . b = 2\n", 2, "a.b"),
            ("[[list]]\nv = [\n  [1],\n]\nv = 2\n", 5, "list.v"),
        ] {
            let err = Layers::text(text, "f.toml", Path::new(".")).err().unwrap();
            assert_eq!(
                err.to_string(),
                format!("f.toml:{line}: {key}: duplicate key"),
                "{text:?}"
            );
        }
    }

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Doc {
        #[serde(default)]
        a: A,
        #[serde(default)]
        list: Vec<Item>,
    }

    #[derive(Debug, Default, serde::Deserialize)]
    #[serde(deny_unknown_fields, default)]
    #[allow(dead_code)]
    struct A {
        x: u8,
        y: f64,
    }

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Item {
        at: u8,
    }

    #[test]
    fn keys_remember_file_lines_and_later_layers() {
        let text = "# c\n[a]\nx = 1\n\ny = 2.0\n[[list]]\nat = 3\n";
        let l = Layers::text(text, "f.toml", Path::new("/d"))
            .unwrap()
            .set(&["a.y=5".into()])
            .unwrap()
            .flag("--x", "a.x", Value::Integer(4))
            .unwrap()
            .load::<Doc>()
            .unwrap();
        let p = &l.provenance;
        assert_eq!(p.source("a").to_string(), "f.toml:2");
        assert_eq!(p.source("list[0].missing").to_string(), "f.toml:6");
        assert_eq!(p.source("a.y").to_string(), "--set");
        assert_eq!(p.source("a.x").to_string(), "--x");
        assert_eq!(p.source("list[0].at").to_string(), "f.toml:7");
        assert_eq!(p.source("nope.deeper").to_string(), "default");
    }

    #[test]
    fn errors_name_key_and_real_source() {
        let text = "[a]\nx = 1\n\n\nz = 2\n";
        let e = Layers::text(text, "f.toml", Path::new("."))
            .unwrap()
            .load::<Doc>()
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("f.toml:5: a.z: unknown field `z`"), "{e}");
        // A --set typo is blamed on --set, not on a line of the merge.
        let e = Layers::text("[a]\nx = 1\n", "f.toml", Path::new("."))
            .unwrap()
            .set(&["a.w=4".into()])
            .unwrap()
            .load::<Doc>()
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("--set a.w=4: a.w: unknown field `w`"), "{e}");
        // … also when the typo is a table the override created.
        for (arg, key) in [("nope.key=1", "nope"), ("a.deep.er=1", "a.deep")] {
            let e = Layers::text("[a]\nx = 1\n", "f.toml", Path::new("."))
                .unwrap()
                .set(&[arg.into()])
                .unwrap()
                .load::<Doc>()
                .unwrap_err()
                .to_string();
            assert!(e.starts_with(&format!("--set {arg}: {key}: ")), "{e}");
        }
        let e = Layers::defaults("f.toml", Path::new("."))
            .set_as("--sweep", "nope.x=1..2:2", "nope.x=1")
            .unwrap()
            .load::<Doc>()
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("--sweep nope.x=1..2:2: nope: unknown field"),
            "{e}"
        );
        let e = Layers::text("[a]\nx = 300\n", "f.toml", Path::new("."))
            .unwrap()
            .load::<Doc>()
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("f.toml:2: a.x: invalid value"), "{e}");
    }

    #[test]
    fn syntax_errors_carry_line_and_column() {
        let e = Layers::text("[a]\nx = \n", "f.toml", Path::new("."))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("f.toml:2:"), "{e}");
    }
}
