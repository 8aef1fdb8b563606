//! The canonical telegram in one pass.
//!
//! Controllers and forcegate write every telegram the same way: the root,
//! then the layout's elements in layout order with their attributes in
//! declaration order, no whitespace, double quotes, `<IPOC>` last. The
//! [`Template`] holds the fixed bytes of that form (as the encoder lays them
//! out). [`TelegramParser::canonical`] checks the input against it, storing
//! each value as it goes. Any deviation — whitespace, another order, a
//! missing or unknown element, a value the fast store refuses — returns
//! `false`, and the caller resets and runs the general parser, whose results
//! and errors stay the reference. For canonical input both paths leave the
//! parser in the same state: the same values, texts, IPOC, root type and
//! element counts (a proptest compares them on mutated telegrams).

use std::ops::Range;

use super::{
    MAX_IPOC_DIGITS, PLAIN_ATTRS, TelegramParser, is_name_char, is_name_start, is_ws,
    plain_decimal_prefix, plain_tag,
};
use crate::rsi::layout::ValueType;
use crate::rsi::layout::{ElementShape, Layout};

/// The fixed bytes of a canonical telegram of one layout.
#[derive(Debug, Clone, Default)]
pub(super) struct Template {
    /// Off when a layout name is not an XML name the general parser accepts.
    enabled: bool,
    literals: Vec<u8>,
    pieces: Vec<Piece>,
    /// After the last value, ending in `<IPOC>`.
    tail: Range<usize>,
    /// `</IPOC></root>`.
    close: Vec<u8>,
    elements: u32,
    /// Per piece, its literal and plain decimal as last read, and the value.
    seen: Vec<Seen>,
}

/// The bytes of one piece (literal and number) as last read, and the value.
#[derive(Debug, Clone, Copy)]
struct Seen {
    len: u8,
    bytes: [u8; SEEN_MAX],
    value: f64,
}

/// Longest literal + number kept in [`Seen`].
const SEEN_MAX: usize = 47;

impl Seen {
    const NONE: Seen = Seen {
        len: 0,
        bytes: [0; SEEN_MAX],
        value: 0.0,
    };

    fn bytes(&self) -> Option<&[u8]> {
        self.bytes
            .get(..usize::from(self.len))
            .filter(|b| !b.is_empty())
    }

    fn keep(&mut self, bytes: &[u8], value: f64) {
        match self.bytes.get_mut(..bytes.len()) {
            Some(dst) => {
                dst.copy_from_slice(bytes);
                self.len = bytes.len() as u8;
                self.value = value;
            }
            None => self.len = 0,
        }
    }
}

/// One value: the literal before it and where it goes.
#[derive(Debug, Clone)]
struct Piece {
    literal: Range<usize>,
    slot: usize,
    /// Ends at `"` (attribute) or `<` (text element).
    in_attr: bool,
    element: String,
    attr: String,
    /// A DOUBLE or LONG slot: a plain decimal is converted while scanning.
    numeric: bool,
}

/// Whether `b[at..]` starts with `lit`.
fn starts_with(b: &[u8], at: usize, lit: &[u8]) -> bool {
    b.get(at..at + lit.len()) == Some(lit)
}

fn numeric(layout: &Layout, slot: usize) -> bool {
    matches!(
        layout.value_type(slot),
        Some(ValueType::Double | ValueType::Long)
    )
}

fn xml_name(name: &str) -> bool {
    let b = name.as_bytes();
    b.first().is_some_and(|c| is_name_start(*c)) && b.iter().all(|c| is_name_char(*c))
}

impl Template {
    pub(super) fn new(layout: &Layout, root: &str) -> Self {
        let mut t = Template {
            enabled: xml_name(root),
            close: format!("</IPOC></{root}>").into_bytes(),
            ..Template::default()
        };
        let mut from = 0;
        for e in layout.elements() {
            t.enabled &= xml_name(e.name);
            t.elements += 1;
            t.literals.push(b'<');
            t.literals.extend_from_slice(e.name.as_bytes());
            match e.shape {
                ElementShape::Attributes => {
                    for slot in e.first_slot..e.first_slot + e.count {
                        let Some(f) = layout.field(slot) else {
                            continue;
                        };
                        let attr = f.attr.unwrap_or_default();
                        t.enabled &= xml_name(attr);
                        t.literals.push(b' ');
                        t.literals.extend_from_slice(attr.as_bytes());
                        t.literals.extend_from_slice(b"=\"");
                        t.pieces.push(Piece {
                            literal: from..t.literals.len(),
                            slot,
                            in_attr: true,
                            element: e.name.to_string(),
                            attr: attr.to_string(),
                            numeric: numeric(layout, slot),
                        });
                        from = t.literals.len();
                        t.literals.push(b'"');
                    }
                    t.literals.extend_from_slice(b"/>");
                }
                ElementShape::Text => {
                    t.literals.push(b'>');
                    t.pieces.push(Piece {
                        literal: from..t.literals.len(),
                        slot: e.first_slot,
                        in_attr: false,
                        element: e.name.to_string(),
                        attr: String::new(),
                        numeric: numeric(layout, e.first_slot),
                    });
                    from = t.literals.len();
                    t.literals.extend_from_slice(b"</");
                    t.literals.extend_from_slice(e.name.as_bytes());
                    t.literals.push(b'>');
                }
            }
        }
        t.literals.extend_from_slice(b"<IPOC>");
        t.tail = from..t.literals.len();
        t.seen = vec![Seen::NONE; t.pieces.len()];
        t
    }
}

impl TelegramParser {
    /// Parses `s` if it is the canonical telegram of the layout; `false`
    /// otherwise (the state is then partly written: the caller resets).
    pub(super) fn canonical(&mut self, s: &str) -> bool {
        let mut t = std::mem::take(&mut self.template);
        let ok = t.enabled && self.canonical_with(&mut t, s);
        self.template = t;
        ok
    }

    fn canonical_with(&mut self, t: &mut Template, s: &str) -> bool {
        let b = s.as_bytes();
        if b.first() != Some(&b'<') {
            return false;
        }
        let mut spans = [(0, 0, 0, 0); PLAIN_ATTRS];
        let Some((root, Some(n))) = plain_tag(s, 0, &mut spans) else {
            return false;
        };
        if root.name != self.root || root.empty {
            return false;
        }
        let cb = root.content.as_bytes();
        for &(k0, k1, v0, v1) in spans.get(..n).unwrap_or_default() {
            let key = cb.get(k0..k1).unwrap_or_default();
            let value = root.content.get(v0..v1).unwrap_or_default();
            if self.root_attribute(key, 1 + v0, value).is_err() {
                return false;
            }
        }
        let mut pos = root.end;
        let Template {
            literals,
            pieces,
            seen,
            ..
        } = t;
        for (p, seen) in pieces.iter().zip(seen.iter_mut()) {
            let stop = if p.in_attr { b'"' } else { b'<' };
            // The literal and the number exactly as in the previous telegram
            // (a value at rest): the same value, in one comparison.
            if let Some(known) = seen.bytes()
                && starts_with(b, pos, known)
                && b.get(pos + known.len()) == Some(&stop)
                && let (Some(value), Some(present)) =
                    (self.values.get_mut(p.slot), self.present.get_mut(p.slot))
            {
                *value = seen.value;
                *present = true;
                pos += known.len();
                continue;
            }
            let lit = literals.get(p.literal.clone()).unwrap_or_default();
            if !starts_with(b, pos, lit) {
                return false;
            }
            let from = pos;
            pos += lit.len();
            let rest = b.get(pos..).unwrap_or_default();
            // A plain decimal up to the terminator: what `store` would make of
            // it (each slot appears once here, so it is not yet present).
            if p.numeric
                && let Some((v, len)) = plain_decimal_prefix(rest)
                && rest.get(len) == Some(&stop)
                && let (Some(value), Some(present)) =
                    (self.values.get_mut(p.slot), self.present.get_mut(p.slot))
            {
                *value = v;
                *present = true;
                pos += len;
                seen.keep(b.get(from..pos).unwrap_or_default(), v);
                continue;
            }
            let Some(len) = rest.iter().position(|&c| c == stop) else {
                return false;
            };
            let Some(raw) = s.get(pos..pos + len) else {
                return false;
            };
            let at = (p.element.as_str(), p.attr.as_bytes());
            if self.store(p.slot, raw, pos, at).is_err() {
                return false;
            }
            pos += len;
        }
        let lit = literals.get(t.tail.clone()).unwrap_or_default();
        if !starts_with(b, pos, lit) {
            return false;
        }
        pos += lit.len();
        let len = b.get(pos..).map_or(0, |r| {
            r.iter()
                .position(|c| !c.is_ascii_digit())
                .unwrap_or(r.len())
        });
        if len == 0 || len > MAX_IPOC_DIGITS {
            return false;
        }
        let mut ipoc: u64 = 0;
        for &d in b.get(pos..pos + len).unwrap_or_default() {
            match ipoc
                .checked_mul(10)
                .and_then(|v| v.checked_add(u64::from(d - b'0')))
            {
                Some(v) => ipoc = v,
                None => return false,
            }
        }
        let end = pos + len;
        if !starts_with(b, end, &t.close) {
            return false;
        }
        if !b
            .get(end + t.close.len()..)
            .unwrap_or_default()
            .iter()
            .all(|c| is_ws(*c))
        {
            return false;
        }
        self.ipoc = ipoc;
        self.ipoc_range = (pos, end);
        self.ipoc_seen = true;
        self.other_elements = t.elements;
        true
    }
}

#[cfg(test)]
mod tests {
    use crate::rsi::RsiConfig;
    use crate::rsi::telegram::{TelegramEncoder, TelegramParser};

    const KRC2: &str = include_str!("../../../../rsi_configs/krc2/ethernet_udp.xml");

    fn krc2() -> RsiConfig {
        RsiConfig::parse(KRC2, "ethernet_udp.xml").expect("shipped config")
    }

    #[test]
    fn takes_what_controllers_and_forcegate_send_and_nothing_else() {
        let mut rob = TelegramParser::new(krc2().send_layout(), "Rob");
        let canonical = include_str!("../../fixtures/rob_krc2_full.xml");
        assert!(rob.canonical(canonical));
        for other in [
            include_str!("../../fixtures/rob_whitespace.xml"),
            include_str!("../../fixtures/rob_missing_tech.xml"),
            include_str!("../../fixtures/rob_shuffled.xml"),
            include_str!("../../fixtures/rob_unknown.xml"),
        ] {
            rob.reset();
            assert!(!rob.canonical(other), "{other}");
        }
        // The gateway's own replies, read back by the mock controller.
        let layout = krc2().receive_layout();
        let mut e = TelegramEncoder::new(layout.clone(), "Sen", "Type", "ImFree", 4);
        let mut out = Vec::new();
        e.encode(b"42", &[0.0; 8], &mut out);
        let mut sen = TelegramParser::new(layout, "Sen");
        assert!(sen.canonical(std::str::from_utf8(&out).expect("UTF-8")));
    }

    #[test]
    fn a_value_at_rest_is_remembered_and_a_changed_one_read_anew() {
        let layout = krc2().send_layout();
        let x = layout.slot("RIst", Some("X")).expect("RIst.X");
        let y = layout.slot("RIst", Some("Y")).expect("RIst.Y");
        let mut rob = TelegramParser::new(layout, "Rob");
        let first = include_str!("../../fixtures/rob_krc2_full.xml");
        for (text, want_x, want_y) in [
            (first.to_string(), 445.2, -12.5),
            (first.to_string(), 445.2, -12.5),
            (
                first.replace("X=\"445.2000\"", "X=\"445.2001\""),
                445.2001,
                -12.5,
            ),
            (
                first.replace("X=\"445.2000\"", "X=\"445.20001\""),
                445.20001,
                -12.5,
            ),
            (first.replace("X=\"445.2000\"", "X=\"445.2\""), 445.2, -12.5),
            (
                first.replace("Y=\"-12.5000\"", "Y=\"+12.5000\""),
                445.2,
                12.5,
            ),
            (first.to_string(), 445.2, -12.5),
        ] {
            let t = rob.parse(text.as_bytes()).expect("parses");
            assert_eq!(t.value(x), Some(want_x), "{text}");
            assert_eq!(t.value(y), Some(want_y), "{text}");
        }
    }
}
