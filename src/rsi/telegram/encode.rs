//! Allocation-free telegram encoder.
//!
//! Output follows what working drivers send and the robot is known to accept
//! (reference §3.2): no XML declaration, no whitespace, `.` decimal point with
//! a fixed number of decimals (never locale-dependent, never exponent form),
//! self-closing attribute elements, elements in layout order, `<IPOC>` last.

use std::io::Write as _;

use crate::rsi::config::ValueType;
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
    type_attr: &'static str,
    type_value: String,
    decimals: usize,
    /// Below this magnitude a value prints as zero; avoids "-0.0000".
    zero_below: f64,
    texts: Vec<String>,
    last: Vec<f64>,
    substitutions: u64,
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
        let mut escaped = Vec::new();
        escape(type_value, true, &mut escaped);
        TelegramEncoder {
            layout,
            root,
            type_attr,
            type_value: String::from_utf8(escaped).unwrap_or_default(),
            decimals: usize::from(decimals),
            zero_below: 0.5 * 10f64.powi(-i32::from(decimals)),
            texts,
            last: vec![0.0; n],
            substitutions: 0,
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
        out.extend_from_slice(b"<IPOC>");
        out.extend(ipoc_text.iter().filter(|b| b.is_ascii_digit()));
        self.close(out);
        replaced
    }

    /// As [`encode`](Self::encode), writing `ipoc` as decimal text (mock robot side).
    pub fn encode_with_ipoc(&mut self, ipoc: u64, values: &[f64], out: &mut Vec<u8>) -> usize {
        out.clear();
        let replaced = self.body(values, out);
        out.extend_from_slice(b"<IPOC>");
        let _ = write!(out, "{ipoc}");
        self.close(out);
        replaced
    }

    fn close(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(b"</IPOC></");
        out.extend_from_slice(self.root.as_bytes());
        out.push(b'>');
    }

    fn body(&mut self, values: &[f64], out: &mut Vec<u8>) -> usize {
        let mut replaced = 0;
        out.push(b'<');
        out.extend_from_slice(self.root.as_bytes());
        out.push(b' ');
        out.extend_from_slice(self.type_attr.as_bytes());
        out.extend_from_slice(b"=\"");
        out.extend_from_slice(self.type_value.as_bytes());
        out.extend_from_slice(b"\">");
        let Self {
            layout,
            texts,
            last,
            decimals,
            zero_below,
            ..
        } = self;
        let mut w = ValueWriter {
            layout,
            texts,
            last,
            decimals: *decimals,
            zero_below: *zero_below,
        };
        for e in layout.elements() {
            out.push(b'<');
            out.extend_from_slice(e.name.as_bytes());
            match e.shape {
                ElementShape::Attributes => {
                    for slot in e.first_slot..e.first_slot + e.count {
                        let Some(f) = layout.field(slot) else {
                            continue;
                        };
                        out.push(b' ');
                        out.extend_from_slice(f.attr.unwrap_or_default().as_bytes());
                        out.extend_from_slice(b"=\"");
                        replaced += w.value(slot, values, true, out);
                        out.push(b'"');
                    }
                    out.extend_from_slice(b"/>");
                }
                ElementShape::Text => {
                    out.push(b'>');
                    replaced += w.value(e.first_slot, values, false, out);
                    out.extend_from_slice(b"</");
                    out.extend_from_slice(e.name.as_bytes());
                    out.push(b'>');
                }
            }
        }
        if replaced > 0 {
            self.substitutions = self.substitutions.saturating_add(replaced as u64);
        }
        replaced
    }
}

/// The parts of the encoder needed to write one value.
struct ValueWriter<'e> {
    layout: &'e Layout,
    texts: &'e [String],
    last: &'e mut [f64],
    decimals: usize,
    zero_below: f64,
}

impl ValueWriter<'_> {
    /// Write one value; returns 1 if it had to be replaced.
    fn value(&mut self, slot: usize, values: &[f64], in_attr: bool, out: &mut Vec<u8>) -> usize {
        let value_type = self.layout.value_type(slot).unwrap_or(ValueType::Double);
        if value_type == ValueType::String {
            if let Some(t) = self.texts.get(slot) {
                escape(t, in_attr, out);
            }
            return 0;
        }
        let (v, replaced) = match values.get(slot) {
            Some(v) if v.is_finite() => (*v, 0),
            _ => (self.last.get(slot).copied().unwrap_or(0.0), 1),
        };
        if let Some(l) = self.last.get_mut(slot) {
            *l = v;
        }
        // Writing into a Vec with spare capacity does not allocate; core's float
        // formatting works on the stack.
        let _ = match value_type {
            ValueType::Bool => write!(out, "{}", u8::from(v != 0.0)),
            // saturating float → int cast
            ValueType::Long => write!(out, "{}", v.round() as i64),
            _ => {
                let v = if v.abs() < self.zero_below { 0.0 } else { v };
                write!(out, "{:.*}", self.decimals, v)
            }
        };
        replaced
    }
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
