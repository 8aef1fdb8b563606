//! The controller-side Ethernet config in KUKA's own format (`ROOT` →
//! `CONFIG`, `SEND/ELEMENTS/ELEMENT*`, `RECEIVE/ELEMENTS/ELEMENT*`).
//!
//! forcegate reads the *same* file that is copied to the controller, so the
//! telegram layout the gateway expects cannot drift from what the robot sends
//! (reference §1.3, §1.4, §2.2). SEND is what the robot sends, RECEIVE what it
//! receives — the robot's point of view, kept as KUKA names it.
//!
//! Loading a file here is config loading, not cycle I/O; everything else is
//! pure.

// Fields of public items here are documented by the owners of the ongoing
// rewrite of this module (issue 7); the rest of the crate warns on missing docs.
#![allow(missing_docs)]

use core::net::Ipv4Addr;
use std::path::Path;

use quick_xml::Reader;
use quick_xml::events::{BytesStart, Event};

use crate::rsi::layout::{self, ConflictKind, Layout, TagProblem};
pub use crate::rsi::layout::{ElementDecl, Index, MAX_CHANNEL, ValueType};

/// Transport of the controller's Ethernet object.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    /// One datagram per telegram; the only choice on KR C4 and later.
    Udp,
    /// KR C2 only (`PROTOCOL` TCP).
    Tcp,
}

/// A parsed and validated Ethernet config.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RsiConfig {
    /// `IP_NUMBER`: address of the PC (the gateway).
    pub ip: Ipv4Addr,
    /// 1-based line of `IP_NUMBER` in the file (what a finding about it names).
    pub ip_line: usize,
    /// `PORT` of the PC, never 0.
    pub port: u16,
    /// `PROTOCOL`; UDP when absent (KR C4 files have no such element).
    pub protocol: Protocol,
    /// Whether `PROTOCOL` was present (a KR C2 style file).
    pub protocol_declared: bool,
    /// `SENTYPE`: the `Type` the PC must put on `<Sen>`.
    pub sentype: String,
    /// `PROTCOLLENGTH` (sic) On/Off; Off when absent. Semantics unknown (reference §6.2).
    pub protocol_length: bool,
    /// `ONLYSEND`: the robot expects no replies; FALSE when absent.
    pub only_send: bool,
    /// SEND list: robot → PC.
    pub send: Vec<ElementDecl>,
    /// RECEIVE list: PC → robot.
    pub receive: Vec<ElementDecl>,
    /// File name (or other label) used in error messages.
    pub origin: String,
    /// What a strict XML 1.0 parser (the controller's, Python's ElementTree)
    /// would reject in this file although forcegate accepts it: fix these
    /// before copying the file to the controller.
    pub warnings: Vec<ConfigWarning>,
}

/// Something in the file that forcegate tolerates but a strict XML 1.0
/// parser rejects, with the line where it is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigWarning {
    /// File name (or other label).
    pub origin: String,
    /// 1-based line.
    pub line: usize,
    /// What a strict parser objects to.
    pub issue: StrictIssue,
}

impl std::fmt::Display for ConfigWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}:{}: a strict XML 1.0 parser rejects this: {}",
            self.origin, self.line, self.issue
        )
    }
}

/// What a strict XML 1.0 parser rejects (XML 1.0, 5th edition).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StrictIssue {
    /// `--` inside a comment (or a comment ending in `--->`), XML 1.0 §2.5.
    #[error("\"--\" inside a comment (XML 1.0 §2.5 forbids it)")]
    DoubleHyphenInComment,
    /// Non-whitespace text, a reference or CDATA outside the document element.
    #[error("text outside the document element")]
    TextOutsideRoot,
    /// A character XML 1.0 does not allow (control characters, U+FFFE, U+FFFF).
    #[error("character U+{0:04X} is not allowed in XML 1.0")]
    InvalidChar(u32),
    /// `<` inside an attribute value (XML 1.0 §3.1, AttValue).
    #[error("'<' inside the value of attribute {attr} of <{element}>")]
    LessThanInAttribute {
        /// Element name.
        element: String,
        /// Attribute name.
        attr: String,
    },
    /// `]]>` in character data (XML 1.0 §2.4).
    #[error("\"]]>\" in text (XML 1.0 §2.4)")]
    CdataEndInText,
    /// An XML declaration that is not the first thing in the file.
    #[error("the XML declaration is not at the very start of the file")]
    DeclarationNotAtStart,
    /// An XML declaration without `version`.
    #[error("the XML declaration lacks version=\"1.0\"")]
    DeclarationWithoutVersion,
    /// An attribute that is not `name="value"` (unquoted, no value, repeated).
    #[error("malformed attribute in <{element}>: {reason}")]
    BadAttribute {
        /// Element name.
        element: String,
        /// What the XML reader found wrong.
        reason: String,
    },
    /// An element or attribute name that is not an XML `Name`.
    #[error("{0:?} is not an XML name")]
    BadName(String),
}

/// Why a config was rejected. Every variant names the origin and the 1-based
/// line; element/attribute/value where there is one.
/// The XML reader's error as the last cause of a [`ConfigError::Xml`]: its message
/// already contains its own cause (`ill-formed document: expected </SENTYPE>, but
/// </CONFIG> was found`), so it reports no further source — an error chain prints
/// the reason once.
#[derive(Debug)]
pub struct XmlCause(pub quick_xml::Error);

impl std::fmt::Display for XmlCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::error::Error for XmlCause {}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{origin}: cannot read the RSI config")]
    Io {
        origin: String,
        #[source]
        source: std::io::Error,
    },
    /// Not well-formed XML (the XML reader's error is the source).
    #[error("{origin}:{line}: malformed XML in <{element}>")]
    Xml {
        origin: String,
        line: usize,
        /// Innermost open element (`document` outside the root).
        element: String,
        #[source]
        source: XmlCause,
    },
    /// Not usable as a config although the XML reader accepted it.
    #[error("{origin}:{line}: malformed XML in <{element}>: {reason}")]
    Malformed {
        origin: String,
        line: usize,
        element: String,
        reason: String,
    },
    /// The file ends inside an element: truncated (the rest of the file,
    /// e.g. a RECEIVE `Stop`, would be silently lost).
    #[error(
        "{origin}:{line}: <{element}> is never closed: the file ends at line {eof_line} with {open} element(s) open (truncated?)"
    )]
    Unclosed {
        origin: String,
        /// Line of the innermost unclosed element's start tag.
        line: usize,
        element: String,
        eof_line: usize,
        open: usize,
    },
    /// Two elements of one section on the same `INDX` channel.
    #[error(
        "{origin}:{line}: <ELEMENT TAG={tag:?}> in {section}: channel INDX=\"{channel}\" is already used by TAG={first_tag:?} at line {first_line}"
    )]
    DuplicateChannel {
        origin: String,
        line: usize,
        section: &'static str,
        tag: String,
        channel: u8,
        first_tag: String,
        first_line: usize,
    },
    /// The document element is not `ROOT`.
    #[error("{origin}:{line}: root element is <{found}>, expected <ROOT>")]
    WrongRoot {
        origin: String,
        line: usize,
        found: String,
    },
    /// A required `CONFIG` child is missing or empty.
    #[error("{origin}:{line}: <CONFIG> lacks <{element}> (required)")]
    Missing {
        origin: String,
        line: usize,
        element: &'static str,
    },
    /// A `CONFIG` child appears twice.
    #[error("{origin}:{line}: <{element}> appears twice in <CONFIG> (first at line {first_line})")]
    DuplicateConfig {
        origin: String,
        line: usize,
        element: String,
        first_line: usize,
    },
    /// A `CONFIG` child has an invalid value.
    #[error("{origin}:{line}: <{element}> value {value:?} is invalid: expected {expected}")]
    BadValue {
        origin: String,
        line: usize,
        element: String,
        value: String,
        expected: &'static str,
    },
    /// An `ELEMENT` attribute has an invalid value.
    #[error(
        "{origin}:{line}: <ELEMENT TAG={tag:?}> attribute {attr}={value:?} is invalid: expected {expected}"
    )]
    BadAttribute {
        origin: String,
        line: usize,
        tag: String,
        attr: &'static str,
        value: String,
        expected: &'static str,
    },
    /// An `ELEMENT` lacks `TAG`, `TYPE` or `INDX`.
    #[error("{origin}:{line}: <ELEMENT TAG={tag:?}> lacks required attribute {attr}")]
    MissingAttribute {
        origin: String,
        line: usize,
        tag: String,
        attr: &'static str,
    },
    /// A `DEF_` tag this parser does not know.
    #[error(
        "{origin}:{line}: <ELEMENT TAG={tag:?}>: unknown predefined tag (known: DEF_RIst DEF_RSol DEF_AIPos DEF_ASPos DEF_EIPos DEF_ESPos DEF_MACur DEF_MECur DEF_Delay DEF_EStr DEF_Tech.C1..C6 DEF_Tech.T1..T6)"
    )]
    UnknownDefTag {
        origin: String,
        line: usize,
        tag: String,
    },
    /// A user tag that is not a valid `Name` or `Name.Attr`.
    #[error("{origin}:{line}: <ELEMENT TAG={tag:?}>: invalid tag: {reason}")]
    BadTag {
        origin: String,
        line: usize,
        tag: String,
        reason: &'static str,
    },
    /// Two declarations produce the same wire field.
    #[error(
        "{origin}:{line}: <ELEMENT TAG={tag:?}> in {section}: wire field {field} is already declared at line {first_line}"
    )]
    DuplicateField {
        origin: String,
        line: usize,
        section: &'static str,
        tag: String,
        field: String,
        first_line: usize,
    },
    /// `Name` used both as text element and as attribute element.
    #[error(
        "{origin}:{line}: <ELEMENT TAG={tag:?}> in {section}: element {element} is used both as a text element and with attributes (see line {first_line})"
    )]
    TextAndAttributes {
        origin: String,
        line: usize,
        section: &'static str,
        tag: String,
        element: String,
        first_line: usize,
    },
    /// `ELEMENT` outside `SEND/ELEMENTS` or `RECEIVE/ELEMENTS`.
    #[error(
        "{origin}:{line}: <ELEMENT> must be inside SEND/ELEMENTS or RECEIVE/ELEMENTS, found inside <{parent}>"
    )]
    MisplacedElement {
        origin: String,
        line: usize,
        parent: String,
    },
}

impl RsiConfig {
    /// Whether this is a KR C2 (RSI 2.x) file: it declares `PROTOCOL` or
    /// gives its elements a `UNIT`, which KR C4 / C5 files have not. A KR C2
    /// runs RSI at 12 ms only.
    pub(crate) fn is_krc2(&self) -> bool {
        self.protocol_declared
            || self
                .send
                .iter()
                .chain(&self.receive)
                .any(|e| e.unit.is_some())
    }

    /// Parse the text of a config; `origin` (usually the file name) appears in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let raw = Parser::new(text, origin).run()?;
        let config = RsiConfig {
            ip: raw.ip,
            ip_line: raw.ip_line,
            port: raw.port,
            protocol: raw.protocol,
            protocol_declared: raw.protocol_declared,
            sentype: raw.sentype,
            protocol_length: raw.protocol_length,
            only_send: raw.only_send,
            send: raw.send,
            receive: raw.receive,
            origin: origin.to_owned(),
            warnings: raw.warnings,
        };
        check_layout(&config.send, "SEND", origin)?;
        check_layout(&config.receive, "RECEIVE", origin)?;
        check_channels(&config.send, "SEND", origin)?;
        check_channels(&config.receive, "RECEIVE", origin)?;
        Ok(config)
    }

    /// Read and parse a file; the path is the origin in errors.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let origin = path.display().to_string();
        let text = crate::platform::fs::read_text(path).map_err(|source| ConfigError::Io {
            origin: origin.clone(),
            source,
        })?;
        Self::parse(&text, &origin)
    }

    /// Layout of the robot → PC telegram (`<Rob>`).
    ///
    /// `parse` rejects conflicting declarations; should the public fields have
    /// been edited since, the first of two conflicting declarations wins.
    pub fn send_layout(&self) -> Layout {
        layout::build(&self.send).0
    }

    /// Layout of the PC → robot telegram (`<Sen>`).
    pub fn receive_layout(&self) -> Layout {
        layout::build(&self.receive).0
    }
}

/// SEND INDX n is input n of the Ethernet object, RECEIVE INDX n output n:
/// two elements of one section on one channel would feed (or read) the same
/// signal, so one of them silently does nothing.
fn check_channels(
    decls: &[ElementDecl],
    section: &'static str,
    origin: &str,
) -> Result<(), ConfigError> {
    for (i, d) in decls.iter().enumerate() {
        let Index::Channel(channel) = d.index else {
            continue;
        };
        let first = decls
            .iter()
            .take(i)
            .find(|f| f.index == Index::Channel(channel));
        if let Some(f) = first {
            return Err(ConfigError::DuplicateChannel {
                origin: origin.to_owned(),
                line: d.line,
                section,
                tag: d.tag.clone(),
                channel,
                first_tag: f.tag.clone(),
                first_line: f.line,
            });
        }
    }
    Ok(())
}

fn check_layout(
    decls: &[ElementDecl],
    section: &'static str,
    origin: &str,
) -> Result<(), ConfigError> {
    let (_, conflicts) = layout::build(decls);
    let Some(c) = conflicts.into_iter().next() else {
        return Ok(());
    };
    let line_of = |i: usize| decls.get(i).map_or(0, |d| d.line);
    let tag = decls
        .get(c.decl)
        .map_or_else(String::new, |d| d.tag.clone());
    let line = line_of(c.decl);
    let origin = origin.to_owned();
    Err(match c.kind {
        ConflictKind::Duplicate { field, first } => ConfigError::DuplicateField {
            origin,
            line,
            section,
            tag,
            field,
            first_line: line_of(first),
        },
        ConflictKind::TextAndAttributes { element, first } => ConfigError::TextAndAttributes {
            origin,
            line,
            section,
            tag,
            element,
            first_line: line_of(first),
        },
        ConflictKind::Tag(TagProblem::UnknownDef) => {
            ConfigError::UnknownDefTag { origin, line, tag }
        }
        ConflictKind::Tag(TagProblem::BadName(reason)) => ConfigError::BadTag {
            origin,
            line,
            tag,
            reason,
        },
    })
}

struct Raw {
    ip: Ipv4Addr,
    ip_line: usize,
    port: u16,
    protocol: Protocol,
    protocol_declared: bool,
    sentype: String,
    protocol_length: bool,
    only_send: bool,
    send: Vec<ElementDecl>,
    receive: Vec<ElementDecl>,
    warnings: Vec<ConfigWarning>,
}

/// CONFIG children that were seen: (upper-case name, line, trimmed text).
type Seen = Vec<(String, usize, String)>;

/// An open element: upper-case name (for matching), name as written, line.
struct Open {
    upper: String,
    name: String,
    line: usize,
}

/// At most this many strict-parser warnings per file (a binary file would
/// otherwise produce one per byte).
const MAX_WARNINGS: usize = 32;

struct Parser<'t> {
    text: &'t str,
    origin: &'t str,
    /// Byte offsets of every '\n', for line numbers in O(log n).
    newlines: Vec<usize>,
    /// (byte offset, issue) in the order found.
    warnings: std::cell::RefCell<Vec<(usize, StrictIssue)>>,
}

impl<'t> Parser<'t> {
    fn new(text: &'t str, origin: &'t str) -> Self {
        let newlines = text
            .bytes()
            .enumerate()
            .filter(|(_, b)| *b == b'\n')
            .map(|(i, _)| i)
            .collect();
        Self {
            text,
            origin,
            newlines,
            warnings: std::cell::RefCell::new(Vec::new()),
        }
    }

    fn line_at(&self, offset: usize) -> usize {
        1 + self.newlines.partition_point(|&n| n < offset)
    }

    fn warn(&self, offset: usize, issue: StrictIssue) {
        let mut w = self.warnings.borrow_mut();
        if w.len() < MAX_WARNINGS {
            w.push((offset, issue));
        }
    }

    fn innermost(stack: &[Open]) -> String {
        stack
            .last()
            .map_or_else(|| "document".to_owned(), |o| o.name.clone())
    }

    fn xml_error(&self, offset: usize, stack: &[Open], source: quick_xml::Error) -> ConfigError {
        ConfigError::Xml {
            origin: self.origin.to_owned(),
            line: self.line_at(offset),
            element: Self::innermost(stack),
            source: XmlCause(source),
        }
    }

    fn malformed(&self, offset: usize, stack: &[Open], reason: String) -> ConfigError {
        ConfigError::Malformed {
            origin: self.origin.to_owned(),
            line: self.line_at(offset),
            element: Self::innermost(stack),
            reason,
        }
    }

    /// Characters XML 1.0 does not allow anywhere (§2.2 Char).
    fn scan_chars(&self) {
        for (i, c) in self.text.char_indices() {
            let ok =
                matches!(c, '\t' | '\n' | '\r') || (c >= ' ' && c != '\u{FFFE}' && c != '\u{FFFF}');
            if !ok {
                self.warn(i, StrictIssue::InvalidChar(u32::from(c)));
            }
        }
    }

    /// What a strict parser would say about a start tag's names and values.
    fn check_start(&self, start: usize, e: &BytesStart<'_>) {
        let name = String::from_utf8_lossy(e.name().as_ref()).into_owned();
        if !is_xml_name(&name) {
            self.warn(start, StrictIssue::BadName(name.clone()));
        }
        for a in e.attributes() {
            let a = match a {
                Ok(a) => a,
                Err(err) => {
                    self.warn(
                        start,
                        StrictIssue::BadAttribute {
                            element: name.clone(),
                            reason: err.to_string(),
                        },
                    );
                    break;
                }
            };
            let key = String::from_utf8_lossy(a.key.as_ref()).into_owned();
            if !is_xml_name(&key) {
                self.warn(start, StrictIssue::BadName(key.clone()));
            }
            if a.value.contains(&b'<') {
                self.warn(
                    start,
                    StrictIssue::LessThanInAttribute {
                        element: name.clone(),
                        attr: key,
                    },
                );
            }
        }
    }

    fn run(&self) -> Result<Raw, ConfigError> {
        self.scan_chars();
        let mut reader = Reader::from_str(self.text);
        // Not trimmed by the reader, so every event's start offset is known
        // (line numbers); values are trimmed below.
        reader.config_mut().trim_text(false);
        let bom = if self.text.starts_with('\u{FEFF}') {
            '\u{FEFF}'.len_utf8()
        } else {
            0
        };
        let mut stack: Vec<Open> = Vec::new();
        let mut seen: Seen = Vec::new();
        let mut text = String::new();
        let mut send = Vec::new();
        let mut receive = Vec::new();
        let mut root_seen = false;
        let mut config_line = None;
        loop {
            let before = reader.buffer_position() as usize;
            let event = match reader.read_event() {
                Ok(e) => e,
                Err(source) => {
                    return Err(self.xml_error(reader.error_position() as usize, &stack, source));
                }
            };
            let end = reader.buffer_position() as usize;
            match event {
                Event::Start(ref e) | Event::Empty(ref e) => {
                    let empty = matches!(event, Event::Empty(_));
                    let start = end.saturating_sub(e.len() + if empty { 3 } else { 2 });
                    let line = self.line_at(start);
                    self.check_start(start, e);
                    let written = String::from_utf8_lossy(e.name().as_ref()).into_owned();
                    let name = written.to_ascii_uppercase();
                    if stack.is_empty() {
                        if root_seen {
                            return Err(self.malformed(
                                start,
                                &stack,
                                "more than one document element".into(),
                            ));
                        }
                        root_seen = true;
                        if name != "ROOT" {
                            return Err(ConfigError::WrongRoot {
                                origin: self.origin.to_owned(),
                                line,
                                found: written,
                            });
                        }
                    }
                    if name == "CONFIG" && stack.len() == 1 {
                        config_line = Some(line);
                    }
                    if name == "ELEMENT" {
                        let path: Vec<&str> = stack.iter().map(|o| o.upper.as_str()).collect();
                        let decl = self.element(e, line)?;
                        match path.as_slice() {
                            ["ROOT", "SEND", "ELEMENTS"] => send.push(decl),
                            ["ROOT", "RECEIVE", "ELEMENTS"] => receive.push(decl),
                            _ => {
                                return Err(ConfigError::MisplacedElement {
                                    origin: self.origin.to_owned(),
                                    line,
                                    parent: stack
                                        .last()
                                        .map_or_else(|| "document".to_owned(), |o| o.name.clone()),
                                });
                            }
                        }
                    }
                    text.clear();
                    if empty {
                        self.close(&stack, &name, line, "", &mut seen)?;
                    } else {
                        stack.push(Open {
                            upper: name,
                            name: written,
                            line,
                        });
                    }
                }
                Event::Text(t) => {
                    let raw_start = end.saturating_sub(t.len());
                    if t.windows(3).any(|w| w == b"]]>") {
                        self.warn(raw_start, StrictIssue::CdataEndInText);
                    }
                    let s = t
                        .decode()
                        .map_err(|e| self.xml_error(raw_start, &stack, e.into()))?;
                    if stack.is_empty() {
                        if !s.trim().is_empty() {
                            let lead = s.len() - s.trim_start().len();
                            self.warn(raw_start + lead, StrictIssue::TextOutsideRoot);
                        }
                    } else {
                        text.push_str(&s);
                    }
                }
                Event::CData(t) => {
                    if stack.is_empty() {
                        self.warn(before, StrictIssue::TextOutsideRoot);
                    }
                    text.push_str(&String::from_utf8_lossy(&t));
                }
                Event::GeneralRef(r) => {
                    if stack.is_empty() {
                        self.warn(before, StrictIssue::TextOutsideRoot);
                    }
                    let name = String::from_utf8_lossy(&r).into_owned();
                    if let Ok(Some(c)) = r.resolve_char_ref() {
                        let ok = matches!(c, '\t' | '\n' | '\r')
                            || (c >= ' ' && c != '\u{FFFE}' && c != '\u{FFFF}');
                        if !ok {
                            self.warn(before, StrictIssue::InvalidChar(u32::from(c)));
                        }
                        text.push(c);
                    } else if let Some(s) = quick_xml::escape::resolve_predefined_entity(&name) {
                        text.push_str(s);
                    } else {
                        return Err(self.malformed(
                            before,
                            &stack,
                            format!("unknown entity &{name};"),
                        ));
                    }
                }
                Event::End(_) => {
                    let Some(open) = stack.pop() else {
                        return Err(self.malformed(before, &stack, "unmatched end tag".into()));
                    };
                    let value = std::mem::take(&mut text);
                    self.close(&stack, &open.upper, open.line, value.trim(), &mut seen)?;
                }
                Event::Comment(c) => {
                    // `<!--` + content + `-->`
                    let content_start = end.saturating_sub(c.len() + 3);
                    let hyphens = c.windows(2).position(|w| w == b"--");
                    if let Some(i) = hyphens {
                        self.warn(content_start + i, StrictIssue::DoubleHyphenInComment);
                    } else if c.ends_with(b"-") {
                        self.warn(
                            content_start + c.len().saturating_sub(1),
                            StrictIssue::DoubleHyphenInComment,
                        );
                    }
                }
                Event::Decl(d) => {
                    // quick-xml skips a leading BOM inside the first event, so a
                    // declaration right after it starts at 0 (XML 1.0 allows the
                    // BOM; expat accepts it).
                    if before != 0 && before != bom {
                        self.warn(before, StrictIssue::DeclarationNotAtStart);
                    }
                    if d.version().is_err() {
                        self.warn(before, StrictIssue::DeclarationWithoutVersion);
                    }
                }
                Event::Eof => break,
                Event::PI(_) | Event::DocType(_) => {}
            }
        }
        if let Some(open) = stack.last() {
            return Err(ConfigError::Unclosed {
                origin: self.origin.to_owned(),
                line: open.line,
                element: open.name.clone(),
                eof_line: self.line_at(self.text.len()),
                open: stack.len(),
            });
        }
        if !root_seen {
            return Err(self.malformed(self.text.len(), &stack, "no document element".into()));
        }
        self.finish(seen, config_line.unwrap_or(1), send, receive)
    }

    /// Record the text of a finished `ROOT/CONFIG/X` element.
    fn close(
        &self,
        stack: &[Open],
        name: &str,
        line: usize,
        value: &str,
        seen: &mut Seen,
    ) -> Result<(), ConfigError> {
        let in_config = stack.len() == 2
            && stack.first().is_some_and(|o| o.upper == "ROOT")
            && stack.get(1).is_some_and(|o| o.upper == "CONFIG");
        if !in_config {
            return Ok(());
        }
        // KUKA misspells it; accept the correct spelling too.
        let name = if name == "PROTOCOLLENGTH" {
            "PROTCOLLENGTH"
        } else {
            name
        };
        if let Some((_, first_line, _)) = seen.iter().find(|(n, _, _)| n == name) {
            return Err(ConfigError::DuplicateConfig {
                origin: self.origin.to_owned(),
                line,
                element: name.to_owned(),
                first_line: *first_line,
            });
        }
        seen.push((name.to_owned(), line, value.to_owned()));
        Ok(())
    }

    fn finish(
        &self,
        seen: Seen,
        config_line: usize,
        send: Vec<ElementDecl>,
        receive: Vec<ElementDecl>,
    ) -> Result<Raw, ConfigError> {
        let get = |n: &str| {
            seen.iter()
                .find(|(k, _, v)| k == n && !v.is_empty())
                .map(|(_, l, v)| (*l, v.as_str()))
        };
        let missing = |element: &'static str| ConfigError::Missing {
            origin: self.origin.to_owned(),
            line: config_line,
            element,
        };
        let bad = |element: &str, line: usize, value: &str, expected: &'static str| {
            ConfigError::BadValue {
                origin: self.origin.to_owned(),
                line,
                element: element.to_owned(),
                value: value.to_owned(),
                expected,
            }
        };
        let (l, v) = get("IP_NUMBER").ok_or_else(|| missing("IP_NUMBER"))?;
        let ip_line = l;
        let ip: Ipv4Addr = v.parse().map_err(|_| {
            bad(
                "IP_NUMBER",
                l,
                v,
                "a dotted IPv4 address such as 192.168.1.10",
            )
        })?;
        let (l, v) = get("PORT").ok_or_else(|| missing("PORT"))?;
        let port = match v.parse::<u16>() {
            Ok(p) if p != 0 => p,
            _ => return Err(bad("PORT", l, v, "a port number 1..65535")),
        };
        let (protocol, protocol_declared) = match get("PROTOCOL") {
            None => (Protocol::Udp, false),
            Some((l, v)) => match v.to_ascii_uppercase().as_str() {
                "UDP" => (Protocol::Udp, true),
                "TCP" => (Protocol::Tcp, true),
                _ => return Err(bad("PROTOCOL", l, v, "TCP or UDP")),
            },
        };
        let (l, sentype) = get("SENTYPE").ok_or_else(|| missing("SENTYPE"))?;
        if !is_plain_name(sentype) {
            return Err(bad(
                "SENTYPE",
                l,
                sentype,
                "a plain name of letters, digits and '_' (it goes verbatim into every reply's <Sen Type=...>)",
            ));
        }
        let protocol_length = match get("PROTCOLLENGTH") {
            None => false,
            Some((l, v)) => match v.to_ascii_uppercase().as_str() {
                "ON" | "TRUE" | "1" => true,
                "OFF" | "FALSE" | "0" => false,
                _ => return Err(bad("PROTCOLLENGTH", l, v, "On or Off")),
            },
        };
        let only_send = match get("ONLYSEND") {
            None => false,
            Some((l, v)) => match v.to_ascii_uppercase().as_str() {
                "TRUE" | "1" => true,
                "FALSE" | "0" => false,
                _ => return Err(bad("ONLYSEND", l, v, "TRUE or FALSE")),
            },
        };
        Ok(Raw {
            ip,
            ip_line,
            port,
            protocol,
            protocol_declared,
            sentype: sentype.to_owned(),
            protocol_length,
            only_send,
            send,
            receive,
            warnings: self
                .warnings
                .borrow()
                .iter()
                .map(|(offset, issue)| ConfigWarning {
                    origin: self.origin.to_owned(),
                    line: self.line_at(*offset),
                    issue: issue.clone(),
                })
                .collect(),
        })
    }

    /// Parse the attributes of one `<ELEMENT .../>`.
    fn element(&self, e: &BytesStart<'_>, line: usize) -> Result<ElementDecl, ConfigError> {
        let mut tag = None;
        let mut ty = None;
        let mut indx = None;
        let mut holdon = None;
        let mut unit = None;
        for a in e.attributes() {
            let a = a.map_err(|err| ConfigError::Xml {
                origin: self.origin.to_owned(),
                line,
                element: "ELEMENT".to_owned(),
                source: XmlCause(err.into()),
            })?;
            let key = String::from_utf8_lossy(a.key.as_ref()).to_ascii_uppercase();
            let value = a
                .unescape_value()
                .map_err(|err| ConfigError::Xml {
                    origin: self.origin.to_owned(),
                    line,
                    element: format!("ELEMENT {key}"),
                    source: XmlCause(err),
                })?
                .trim()
                .to_owned();
            match key.as_str() {
                "TAG" => tag = Some(value),
                "TYPE" => ty = Some(value),
                "INDX" => indx = Some(value),
                "HOLDON" => holdon = Some(value),
                "UNIT" => unit = Some(value),
                _ => {} // tolerate attributes of other tools/versions
            }
        }
        let tag_text = tag.clone().unwrap_or_default();
        let missing = |attr: &'static str| ConfigError::MissingAttribute {
            origin: self.origin.to_owned(),
            line,
            tag: tag_text.clone(),
            attr,
        };
        let bad =
            |attr: &'static str, value: &str, expected: &'static str| ConfigError::BadAttribute {
                origin: self.origin.to_owned(),
                line,
                tag: tag_text.clone(),
                attr,
                value: value.to_owned(),
                expected,
            };
        let tag = match tag {
            Some(t) if !t.is_empty() => t,
            _ => return Err(missing("TAG")),
        };
        let ty = ty.ok_or_else(|| missing("TYPE"))?;
        let value_type = match ty.to_ascii_uppercase().as_str() {
            "BOOL" => ValueType::Bool,
            "STRING" => ValueType::String,
            "LONG" => ValueType::Long,
            "DOUBLE" | "FLOAT" => ValueType::Double,
            _ => return Err(bad("TYPE", &ty, "BOOL, STRING, LONG, DOUBLE or FLOAT")),
        };
        let indx = indx.ok_or_else(|| missing("INDX"))?;
        let index = if indx.eq_ignore_ascii_case("INTERNAL") {
            Index::Internal
        } else {
            match indx.parse::<u8>() {
                Ok(n) if (1..=MAX_CHANNEL).contains(&n) => Index::Channel(n),
                _ => return Err(bad("INDX", &indx, "INTERNAL or a channel number 1..64")),
            }
        };
        let holdon = match holdon.as_deref() {
            None => false,
            Some("0") => false,
            Some("1") => true,
            Some(v) => return Err(bad("HOLDON", v, "0 or 1")),
        };
        let unit = match unit.as_deref() {
            None | Some("") => None,
            Some(v) => Some(v.parse::<i32>().map_err(|_| bad("UNIT", v, "an integer"))?),
        };
        Ok(ElementDecl {
            tag,
            value_type,
            index,
            holdon,
            unit,
            line,
        })
    }
}

/// An XML 1.0 `Name` (§2.3), checked exactly for ASCII; any non-ASCII
/// character is let through (the shipped files are ASCII).
fn is_xml_name(name: &str) -> bool {
    let mut chars = name.chars();
    let start_ok = |c: char| c.is_ascii_alphabetic() || c == '_' || c == ':' || !c.is_ascii();
    match chars.next() {
        Some(c) if start_ok(c) => {
            chars.all(|c| start_ok(c) || c.is_ascii_digit() || c == '-' || c == '.')
        }
        _ => false,
    }
}

/// A SENTYPE goes verbatim into every reply's `<Sen Type="…">`: only a plain
/// name is safe there (no escaping, no control characters).
fn is_plain_name(s: &str) -> bool {
    !s.is_empty() && s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_')
}

#[cfg(test)]
#[path = "config_tests.rs"]
mod tests;
