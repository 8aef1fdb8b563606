//! Allocation-free telegram encoder.
//!
//! Output follows what working drivers send and the robot is known to accept
//! (reference §3.2): no XML declaration, no whitespace, `.` decimal point with
//! a fixed number of decimals (never locale-dependent, never exponent form),
//! self-closing attribute elements, elements in layout order, `<IPOC>` last.

use std::ops::Range;

use super::fixed::{Rounded, scaled, write_fixed, write_rounded};
use crate::rsi::layout::ValueType;
use crate::rsi::layout::{ElementShape, Layout};

/// Longest STRING value kept by [`TelegramEncoder::set_text`], in bytes
/// (longer text is cut at a character boundary).
pub const MAX_TEXT_LEN: usize = 256;

/// Most decimals written; larger requests are clamped (f64 has ~16 significant digits).
pub const MAX_DECIMALS: u8 = 12;

/// Encodes telegrams of one layout; after warm-up (the output `Vec` has grown
/// once) encoding does not allocate.
///
/// Non-finite values are never written: a NaN/±inf (or a slot missing from a
/// short `values` slice) is replaced by the last finite value this encoder
/// wrote for that slot (0 before any), which under `#ABSOLUTE` correction
/// holds the robot where it is instead of jumping back to the start pose.
/// Each replacement is counted ([`TelegramEncoder::substitutions`]).
#[derive(Debug, Clone)]
pub struct TelegramEncoder {
    layout: Layout,
    root: &'static str,
    decimals: usize,
    /// Below this magnitude a value prints as zero; avoids "-0.0000".
    zero_below: f64,
    texts: Vec<String>,
    last: Vec<f64>,
    substitutions: u64,
    /// The fixed bytes of every telegram (root, tags, attribute names),
    /// laid out once: the value of `pieces[i]` follows its literal, and the
    /// literal `tail` (ending in `<IPOC>`) follows the last value.
    literals: Vec<u8>,
    pieces: Vec<Piece>,
    tail: Range<usize>,
    /// Per slot, the bytes last written for a DOUBLE (the literal before it
    /// and the number) and the value's bits: a value that did not change since
    /// the previous telegram (most of a correction, a pose at rest) is copied,
    /// not formatted again.
    written: Vec<Written>,
}

/// A formatted DOUBLE, kept for the next telegram.
#[derive(Debug, Clone, Copy)]
struct Written {
    bits: u64,
    /// How `bits` rounded (`None`: formatted by core): a value that moved but
    /// rounds the same prints the same.
    rounded: Option<Rounded>,
    len: u8,
    text: [u8; WRITTEN_MAX],
}

/// Longest literal + formatted value kept in [`Written`] (longer ones are
/// formatted every time).
const WRITTEN_MAX: usize = 47;

impl Written {
    const NONE: Written = Written {
        bits: 0,
        rounded: None,
        len: 0,
        text: [0; WRITTEN_MAX],
    };
}

/// One value of the template: the literal before it, and where it comes from.
#[derive(Debug, Clone)]
struct Piece {
    literal: Range<usize>,
    slot: usize,
    value_type: ValueType,
    in_attr: bool,
}

impl TelegramEncoder {
    /// `root` "Sen" with `type_attr` "Type" and `type_value` = SENTYPE for the
    /// gateway's replies; "Rob"/"TYPE"/"KUKA" for the mock robot.
    pub fn new(
        layout: Layout,
        root: &'static str,
        type_attr: &'static str,
        type_value: &str,
        decimals: u8,
    ) -> Self {
        let n = layout.slots();
        let texts = (0..n)
            .map(|s| match layout.value_type(s) {
                Some(ValueType::String) => String::with_capacity(MAX_TEXT_LEN),
                _ => String::new(),
            })
            .collect();
        let decimals = decimals.min(MAX_DECIMALS);
        let mut literals = Vec::new();
        let mut pieces = Vec::new();
        let mut from = 0;
        let mut cut = |literals: &Vec<u8>, slot: usize, in_attr: bool| {
            pieces.push(Piece {
                literal: from..literals.len(),
                slot,
                value_type: layout.value_type(slot).unwrap_or(ValueType::Double),
                in_attr,
            });
            from = literals.len();
        };
        literals.push(b'<');
        literals.extend_from_slice(root.as_bytes());
        literals.push(b' ');
        literals.extend_from_slice(type_attr.as_bytes());
        literals.extend_from_slice(b"=\"");
        escape(type_value, true, &mut literals);
        literals.extend_from_slice(b"\">");
        for e in layout.elements() {
            literals.push(b'<');
            literals.extend_from_slice(e.name.as_bytes());
            match e.shape {
                ElementShape::Attributes => {
                    for slot in e.first_slot..e.first_slot + e.count {
                        let Some(f) = layout.field(slot) else {
                            continue;
                        };
                        literals.push(b' ');
                        literals.extend_from_slice(f.attr.unwrap_or_default().as_bytes());
                        literals.extend_from_slice(b"=\"");
                        cut(&literals, slot, true);
                        literals.push(b'"');
                    }
                    literals.extend_from_slice(b"/>");
                }
                ElementShape::Text => {
                    literals.push(b'>');
                    cut(&literals, e.first_slot, false);
                    literals.extend_from_slice(b"</");
                    literals.extend_from_slice(e.name.as_bytes());
                    literals.push(b'>');
                }
            }
        }
        literals.extend_from_slice(b"<IPOC>");
        let tail = from..literals.len();
        TelegramEncoder {
            layout,
            root,
            decimals: usize::from(decimals),
            zero_below: 0.5 * 10f64.powi(-i32::from(decimals)),
            texts,
            last: vec![0.0; n],
            substitutions: 0,
            literals,
            pieces,
            tail,
            written: vec![Written::NONE; n],
        }
    }

    /// The layout being encoded.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Set the text of a STRING slot (e.g. `EStr`), kept until changed.
    /// Cut at [`MAX_TEXT_LEN`] bytes; control characters become spaces.
    /// Ignored for slots that are not STRING.
    pub fn set_text(&mut self, slot: usize, text: &str) {
        let Some(buf) = self.texts.get_mut(slot) else {
            return;
        };
        if self.layout.value_type(slot) != Some(ValueType::String) {
            return;
        }
        buf.clear();
        for c in text.chars() {
            if buf.len() + c.len_utf8() > MAX_TEXT_LEN {
                break;
            }
            buf.push(if c.is_control() { ' ' } else { c });
        }
    }

    /// Total non-finite/missing values replaced since construction.
    pub fn substitutions(&self) -> u64 {
        self.substitutions
    }

    /// Encode a telegram into `out` (cleared first, capacity reused), echoing
    /// `ipoc_text` (pass [`Telegram::ipoc_text`](super::Telegram::ipoc_text));
    /// bytes other than ASCII digits are dropped so the output stays well-formed.
    /// `values` is indexed by slot. Returns the number of values replaced in
    /// this call (see the type docs).
    pub fn encode(&mut self, ipoc_text: &[u8], values: &[f64], out: &mut Vec<u8>) -> usize {
        out.clear();
        let replaced = self.body(values, out);
        if ipoc_text.iter().all(u8::is_ascii_digit) {
            out.extend_from_slice(ipoc_text);
        } else {
            out.extend(ipoc_text.iter().filter(|b| b.is_ascii_digit()));
        }
        self.close(out);
        replaced
    }

    /// As [`encode`](Self::encode), writing `ipoc` as decimal text (mock robot side).
    pub fn encode_with_ipoc(&mut self, ipoc: u64, values: &[f64], out: &mut Vec<u8>) -> usize {
        out.clear();
        let replaced = self.body(values, out);
        out.extend_from_slice(itoa::Buffer::new().format(ipoc).as_bytes());
        self.close(out);
        replaced
    }

    fn close(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(b"</IPOC></");
        out.extend_from_slice(self.root.as_bytes());
        out.push(b'>');
    }

    /// Everything up to and including `<IPOC>`.
    fn body(&mut self, values: &[f64], out: &mut Vec<u8>) -> usize {
        let mut replaced = 0;
        for p in &self.pieces {
            let literal = self.literals.get(p.literal.clone()).unwrap_or_default();
            if p.value_type != ValueType::Double {
                out.extend_from_slice(literal);
            }
            if p.value_type == ValueType::String {
                if let Some(t) = self.texts.get(p.slot) {
                    escape(t, p.in_attr, out);
                }
                continue;
            }
            let (v, r) = match values.get(p.slot) {
                Some(v) if v.is_finite() => (*v, 0),
                _ => (self.last.get(p.slot).copied().unwrap_or(0.0), 1),
            };
            replaced += r;
            if let Some(l) = self.last.get_mut(p.slot) {
                *l = v;
            }
            // Writing into a Vec with spare capacity does not allocate; the
            // number formatting works on the stack.
            match p.value_type {
                ValueType::Bool => out.push(if v != 0.0 { b'1' } else { b'0' }),
                // saturating float → int cast
                ValueType::Long => {
                    out.extend_from_slice(itoa::Buffer::new().format(v.round() as i64).as_bytes())
                }
                _ => {
                    let bits = v.to_bits();
                    match self.written.get_mut(p.slot) {
                        // The literal before the value and the value, as written
                        // last time: one copy.
                        Some(w) if w.len > 0 && w.bits == bits => copy_written(w, out),
                        w => {
                            let v = if v.abs() < self.zero_below { 0.0 } else { v };
                            let rounded = scaled(v, self.decimals);
                            match w {
                                // Moved, but to the same text: one copy.
                                Some(w)
                                    if w.len > 0 && rounded.is_some() && w.rounded == rounded =>
                                {
                                    w.bits = bits;
                                    copy_written(w, out);
                                }
                                w => {
                                    let start = out.len();
                                    out.extend_from_slice(literal);
                                    match rounded {
                                        Some(r) => write_rounded(out, r, self.decimals),
                                        None => write_fixed(out, v, self.decimals),
                                    }
                                    if let (Some(w), Some(text)) = (w, out.get(start..)) {
                                        *w = match w.text.get_mut(..text.len()) {
                                            Some(dst) => {
                                                dst.copy_from_slice(text);
                                                Written {
                                                    bits,
                                                    rounded,
                                                    len: text.len() as u8,
                                                    text: w.text,
                                                }
                                            }
                                            None => Written::NONE,
                                        };
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        out.extend_from_slice(self.literals.get(self.tail.clone()).unwrap_or_default());
        if replaced > 0 {
            self.substitutions = self.substitutions.saturating_add(replaced as u64);
        }
        replaced
    }
}

/// Appends the kept text of `w`: all [`WRITTEN_MAX`] bytes, then cut back to
/// its length. A copy of a constant size is inline moves; one of the text's
/// own length is a call to `memcpy` for every value at rest.
#[inline]
fn copy_written(w: &Written, out: &mut Vec<u8>) {
    let end = out.len() + usize::from(w.len);
    out.extend_from_slice(&w.text);
    out.truncate(end);
}

/// XML-escape `text` into `out` (quotes too inside attributes).
fn escape(text: &str, in_attr: bool, out: &mut Vec<u8>) {
    for &b in text.as_bytes() {
        match b {
            b'<' => out.extend_from_slice(b"&lt;"),
            b'>' => out.extend_from_slice(b"&gt;"),
            b'&' => out.extend_from_slice(b"&amp;"),
            b'"' if in_attr => out.extend_from_slice(b"&quot;"),
            b'\'' if in_attr => out.extend_from_slice(b"&apos;"),
            _ => out.push(b),
        }
    }
}
