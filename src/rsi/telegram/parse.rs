//! Allocation-free telegram parser.
//!
//! The shape of an RSI telegram is tiny (one root, flat children, attributes
//! or short text), so the parser walks the borrowed bytes itself: tags end
//! at the first `>` outside quotes ([`tag_end`], quick-xml's `ElementParser`
//! rule), attributes in the plain form `key="value"` are split directly
//! ([`plain_attributes`]) and anything else goes to quick-xml's
//! [`Attributes`] (duplicate checks off because they allocate — duplicates
//! of declared fields are detected here through the slot table).
//! `quick_xml::Reader` itself cannot be used: it allocates its tag-name stack
//! anew for every document.

use quick_xml::events::attributes::Attributes;

mod template;
use template::Template;

use super::{TelegramError, XmlName};
use crate::rsi::layout::ValueType;
use crate::rsi::layout::{ElementShape, Layout};

/// Largest telegram accepted, in bytes (RSIPI saw configs exceed 1 KiB; 64 KiB
/// is the UDP datagram bound).
pub const MAX_TELEGRAM_LEN: usize = 64 * 1024;

/// Longest `<IPOC>` text accepted, digits (leading zeros included): the echo
/// is kept in a fixed buffer, and a u64 has 20 digits.
pub const MAX_IPOC_DIGITS: usize = 32;

/// Deepest element nesting accepted, counting the root (RSI uses 2).
pub const MAX_DEPTH: usize = 16;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum TextLoc {
    None,
    /// Raw text in the input (no references in it).
    Input(usize, usize),
    /// Unescaped text in the scratch buffer.
    Scratch(usize, usize),
}

/// Parses telegrams with one root element against one layout, reusing its
/// buffers: after construction, [`TelegramParser::parse`] does not allocate.
#[derive(Debug, Clone)]
pub struct TelegramParser {
    layout: Layout,
    root: &'static str,
    values: Vec<f64>,
    present: Vec<bool>,
    texts: Vec<TextLoc>,
    /// Unescaped STRING values; capacity `MAX_TELEGRAM_LEN` ≥ any total.
    scratch: String,
    ipoc: u64,
    ipoc_range: (usize, usize),
    ipoc_seen: bool,
    root_type: Option<(usize, usize)>,
    unknown_elements: u32,
    unknown_attributes: u32,
    other_elements: u32,
    /// Layout index of the element after the last one read (a lookup hint).
    next_element: usize,
    /// The canonical form of this layout's telegrams (the one-pass path).
    template: Template,
}

/// A parsed telegram, borrowing the input bytes and the parser's buffers.
#[derive(Debug, Clone, Copy)]
pub struct Telegram<'a> {
    p: &'a TelegramParser,
    input: &'a str,
}

/// Name of the element, and the attribute (empty for a text element), for error messages.
/// (The attribute name stays bytes: it is only turned into text for an error.)
type Where<'s> = (&'s str, &'s [u8]);

impl TelegramParser {
    /// A parser for `<root …>` telegrams (`"Rob"` robot → PC, `"Sen"` PC → robot).
    pub fn new(layout: Layout, root: &'static str) -> Self {
        let n = layout.slots();
        let template = Template::new(&layout, root);
        TelegramParser {
            layout,
            root,
            values: vec![f64::NAN; n],
            present: vec![false; n],
            texts: vec![TextLoc::None; n],
            scratch: String::with_capacity(MAX_TELEGRAM_LEN),
            ipoc: 0,
            ipoc_range: (0, 0),
            ipoc_seen: false,
            root_type: None,
            unknown_elements: 0,
            unknown_attributes: 0,
            other_elements: 0,
            next_element: 0,
            template,
        }
    }

    /// The layout telegrams are parsed against.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Parse one telegram. Values of the previous telegram are forgotten.
    pub fn parse<'a>(&'a mut self, bytes: &'a [u8]) -> Result<Telegram<'a>, TelegramError> {
        self.reset();
        if bytes.len() > MAX_TELEGRAM_LEN {
            return Err(TelegramError::TooLarge {
                len: bytes.len(),
                max: MAX_TELEGRAM_LEN,
            });
        }
        let s = std::str::from_utf8(bytes).map_err(|e| TelegramError::NotUtf8 {
            offset: e.valid_up_to(),
        })?;
        if !self.canonical(s) {
            self.reset();
            self.document(s)?;
        }
        Ok(Telegram { p: self, input: s })
    }

    fn reset(&mut self) {
        self.values.fill(f64::NAN);
        self.present.fill(false);
        self.texts.fill(TextLoc::None);
        self.scratch.clear();
        self.ipoc = 0;
        self.ipoc_range = (0, 0);
        self.ipoc_seen = false;
        self.root_type = None;
        self.unknown_elements = 0;
        self.unknown_attributes = 0;
        self.other_elements = 0;
        self.next_element = 0;
    }

    fn document(&mut self, s: &str) -> Result<(), TelegramError> {
        let b = s.as_bytes();
        let mut pos = if s.starts_with('\u{feff}') { 3 } else { 0 };
        // prolog: declaration, comments, processing instructions
        loop {
            pos = skip_ws(b, pos);
            match b.get(pos) {
                None => {
                    return Err(TelegramError::Truncated {
                        offset: pos,
                        context: "no root element",
                    });
                }
                Some(b'<') => {}
                Some(_) => return Err(malformed(pos, "text before the root element")),
            }
            match b.get(pos + 1) {
                Some(b'!') | Some(b'?') => match skip_misc(b, pos)? {
                    Misc::Skipped(next) => pos = next,
                    Misc::CData => return Err(malformed(pos, "CDATA before the root element")),
                },
                Some(b'/') => return Err(malformed(pos, "end tag before the root element")),
                _ => break,
            }
        }
        let mut spans = [(0, 0, 0, 0); PLAIN_ATTRS];
        let (root, plain) = scan_tag(s, pos, &mut spans)?;
        if root.name != self.root {
            return Err(TelegramError::WrongRoot {
                offset: pos,
                expected: self.root,
                found: XmlName::new(root.name),
            });
        }
        let plain = plain.map(|n| spans.get(..n).unwrap_or_default());
        each_attribute(s, &root, plain, |key, start, value| {
            self.root_attribute(key, start, value)
        })?;
        if root.empty {
            trailing(b, root.end)?;
            return Err(TelegramError::NoIpoc { offset: root.end });
        }
        pos = root.end;
        loop {
            let lt = find_byte(b, pos, b'<');
            let text_end = lt.unwrap_or(b.len());
            if let Some(off) = (pos..text_end).find(|&i| b.get(i).is_some_and(|c| !is_ws(*c))) {
                return Err(malformed(off, "text directly inside the root element"));
            }
            let Some(lt) = lt else {
                return Err(TelegramError::Truncated {
                    offset: b.len(),
                    context: "missing end tag of the root element",
                });
            };
            match b.get(lt + 1) {
                Some(b'/') => {
                    let (name, end) = read_end_tag(s, lt)?;
                    if name != self.root {
                        return Err(TelegramError::MismatchedEnd {
                            offset: lt,
                            expected: XmlName::new(self.root),
                            found: XmlName::new(name),
                        });
                    }
                    pos = end;
                    break;
                }
                Some(b'!') | Some(b'?') => match skip_misc(b, lt)? {
                    Misc::Skipped(next) => pos = next,
                    Misc::CData => {
                        return Err(malformed(lt, "CDATA directly inside the root element"));
                    }
                },
                _ => {
                    let (tag, plain) = scan_tag(s, lt, &mut spans)?;
                    pos = self.child(s, &tag, plain.and_then(|n| spans.get(..n)))?;
                }
            }
        }
        let root_end = pos;
        trailing(b, pos)?;
        if !self.ipoc_seen {
            return Err(TelegramError::NoIpoc { offset: root_end });
        }
        Ok(())
    }

    /// One attribute of the root: references checked, `TYPE` kept.
    fn root_attribute(
        &mut self,
        key: &[u8],
        start: usize,
        value: &str,
    ) -> Result<(), TelegramError> {
        check_refs(value, start)?;
        if self.root_type.is_none() && key.eq_ignore_ascii_case(b"type") {
            self.root_type = Some((start, start + value.len()));
        }
        Ok(())
    }

    /// One child of the root; returns the offset after it.
    /// `plain`: the attribute spans when [`scan_tag`] found them plain.
    fn child(
        &mut self,
        s: &str,
        tag: &Tag<'_>,
        plain: Option<&[AttrSpan]>,
    ) -> Result<usize, TelegramError> {
        if tag.name == "IPOC" {
            return self.ipoc(s, tag);
        }
        self.other_elements = self.other_elements.saturating_add(1);
        let Some(index) = self
            .layout
            .element_index_from(tag.name.as_bytes(), self.next_element)
        else {
            self.unknown_elements = self.unknown_elements.saturating_add(1);
            return if tag.empty {
                Ok(tag.end)
            } else {
                skip_subtree(s, tag)
            };
        };
        let Some(el) = self.layout.element_at(index) else {
            return Ok(tag.end);
        };
        let (shape, first_slot) = (el.shape, el.first_slot);
        self.next_element = index + 1;
        let mut next_slot = first_slot;
        each_attribute(s, tag, plain, |key, start, value| {
            self.attribute(tag, index, shape, key, start, value, &mut next_slot)
        })?;
        match shape {
            ElementShape::Attributes if tag.empty => Ok(tag.end),
            ElementShape::Attributes => skip_subtree(s, tag),
            ElementShape::Text => {
                let (start, end, after) = if tag.empty {
                    (tag.end, tag.end, tag.end)
                } else {
                    text_content(s, tag)?
                };
                let text = s.get(start..end).unwrap_or_default();
                self.store(first_slot, text, start, (tag.name, b""))?;
                Ok(after)
            }
        }
    }

    /// One attribute `key` = `value` (found at `start`) of the declared
    /// element `index`: stored in its slot, or counted as unknown.
    #[allow(clippy::too_many_arguments)]
    fn attribute(
        &mut self,
        tag: &Tag<'_>,
        index: usize,
        shape: ElementShape,
        key: &[u8],
        start: usize,
        value: &str,
        next_slot: &mut usize,
    ) -> Result<(), TelegramError> {
        let slot = match shape {
            ElementShape::Attributes => self.layout.attr_slot_from(index, key, *next_slot),
            ElementShape::Text => None,
        };
        let Some(slot) = slot else {
            check_refs(value, start)?;
            self.unknown_attributes = self.unknown_attributes.saturating_add(1);
            return Ok(());
        };
        *next_slot = slot + 1;
        self.store(slot, value, start, (tag.name, key))
    }

    fn ipoc(&mut self, s: &str, tag: &Tag<'_>) -> Result<usize, TelegramError> {
        if self.ipoc_seen {
            return Err(TelegramError::DuplicateIpoc { offset: tag.lt });
        }
        if tag.empty {
            return Err(TelegramError::BadIpoc { offset: tag.lt });
        }
        let (start, end, after) = text_content(s, tag)?;
        let b = s.as_bytes();
        let start = skip_ws(b, start).min(end);
        let end = (start..end)
            .rev()
            .find(|&i| b.get(i).is_some_and(|c| !is_ws(*c)))
            .map_or(start, |i| i + 1);
        let digits = b.get(start..end).unwrap_or_default();
        let mut v: u64 = 0;
        for d in digits {
            if !d.is_ascii_digit() {
                return Err(TelegramError::BadIpoc { offset: start });
            }
            v = v
                .checked_mul(10)
                .and_then(|v| v.checked_add(u64::from(d - b'0')))
                .ok_or(TelegramError::BadIpoc { offset: start })?;
        }
        if digits.is_empty() || digits.len() > MAX_IPOC_DIGITS {
            return Err(TelegramError::BadIpoc { offset: start });
        }
        self.ipoc = v;
        self.ipoc_range = (start, end);
        self.ipoc_seen = true;
        Ok(after)
    }

    /// Store the raw text `raw` (found at `offset`) into `slot`.
    fn store(
        &mut self,
        slot: usize,
        raw: &str,
        offset: usize,
        at: Where<'_>,
    ) -> Result<(), TelegramError> {
        // The common case in one step: a DOUBLE/LONG slot seen for the first
        // time whose text is a plain decimal. Such text has no `&` and no
        // whitespace, so the general path below would find no reference,
        // trim nothing and reach the same `plain_decimal` value.
        if let (Some(false), Some(ValueType::Double | ValueType::Long)) = (
            self.present.get(slot).copied(),
            self.layout.value_type(slot),
        ) && let Some(v) = plain_decimal(raw)
            && let (Some(value), Some(present)) =
                (self.values.get_mut(slot), self.present.get_mut(slot))
        {
            *value = v;
            *present = true;
            return Ok(());
        }
        self.store_general(slot, raw, offset, at)
    }

    /// [`store`](Self::store) for any text: duplicates, references, STRING
    /// and BOOL slots, whitespace, and the errors.
    fn store_general(
        &mut self,
        slot: usize,
        raw: &str,
        offset: usize,
        at: Where<'_>,
    ) -> Result<(), TelegramError> {
        let names = || {
            (
                XmlName::new(at.0),
                XmlName::new(std::str::from_utf8(at.1).unwrap_or_default()),
            )
        };
        if self.present.get(slot).copied().unwrap_or(true) {
            let (element, attr) = names();
            return Err(TelegramError::DuplicateField {
                offset,
                element,
                attr,
            });
        }
        let has_refs = check_refs(raw, offset)?;
        let value_type = self.layout.value_type(slot).unwrap_or(ValueType::Double);
        let value = match value_type {
            ValueType::String => {
                let loc = if has_refs {
                    let start = self.scratch.len();
                    unescape_into(raw, &mut self.scratch);
                    TextLoc::Scratch(start, self.scratch.len())
                } else {
                    TextLoc::Input(offset, offset + raw.len())
                };
                if let Some(t) = self.texts.get_mut(slot) {
                    *t = loc;
                }
                f64::NAN
            }
            ValueType::Bool => {
                let t = raw.trim_ascii();
                if t.eq_ignore_ascii_case("true") {
                    1.0
                } else if t.eq_ignore_ascii_case("false") {
                    0.0
                } else {
                    let v = number(t, offset, names)?;
                    if v != 0.0 { 1.0 } else { 0.0 }
                }
            }
            ValueType::Long | ValueType::Double => number(raw.trim_ascii(), offset, names)?,
        };
        if let (Some(v), Some(p)) = (self.values.get_mut(slot), self.present.get_mut(slot)) {
            *v = value;
            *p = true;
        }
        Ok(())
    }
}

fn number(
    t: &str,
    offset: usize,
    names: impl Fn() -> (XmlName, XmlName),
) -> Result<f64, TelegramError> {
    if let Some(v) = plain_decimal(t) {
        return Ok(v);
    }
    // `f64::from_str` also takes "inf"/"nan": caught by the finiteness check.
    match t.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => {
            let (element, attr) = names();
            Err(TelegramError::NotFinite {
                offset,
                element,
                attr,
            })
        }
        Err(_) => {
            let (element, attr) = names();
            Err(TelegramError::NotNumeric {
                offset,
                element,
                attr,
            })
        }
    }
}

/// 10^k for k = 0..=22, all exact in f64.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// The common case of [`number`] without core's general parser: `[+-]digits[.digits]`
/// with a mantissa below 2^53 and at most 22 decimals. Mantissa and 10^k are
/// exact doubles, so their one IEEE division is the correctly rounded value —
/// the very double `f64::from_str` returns (which takes the same fast path
/// after more bookkeeping). Anything else (exponents, long mantissas, junk):
/// `None`, and `number` asks core.
fn plain_decimal(t: &str) -> Option<f64> {
    match plain_decimal_prefix(t.as_bytes()) {
        Some((v, len)) if len == t.len() => Some(v),
        _ => None,
    }
}

/// [`plain_decimal`] of the longest prefix of `b` made of a sign, digits and
/// one point: the value and the prefix length, `None` when that prefix is
/// not a plain decimal (no digit, more than 19 digits, mantissa ≥ 2^53).
fn plain_decimal_prefix(b: &[u8]) -> Option<(f64, usize)> {
    let (negative, sign) = match b.first() {
        Some(b'-') => (true, 1),
        Some(b'+') => (false, 1),
        _ => (false, 0),
    };
    let mut mantissa: u64 = 0;
    let mut point: Option<usize> = None;
    let mut end = sign;
    while let Some(&c) = b.get(end) {
        let d = c.wrapping_sub(b'0');
        if d <= 9 {
            // Wrapping: more than 19 digits are refused below, before use.
            mantissa = mantissa.wrapping_mul(10).wrapping_add(u64::from(d));
        } else if c == b'.' && point.is_none() {
            point = Some(end);
        } else {
            break;
        }
        end += 1;
    }
    let count = end - sign - usize::from(point.is_some());
    let decimals = point.map_or(0, |k| end - k - 1);
    if count == 0 || count > 19 || mantissa > 1 << 53 {
        return None;
    }
    let v = mantissa as f64 / *POW10.get(decimals)?;
    Some((if negative { -v } else { v }, end))
}

impl<'a> Telegram<'a> {
    /// The IPOC as a number.
    pub fn ipoc(&self) -> u64 {
        self.p.ipoc
    }

    /// The IPOC digits exactly as received (surrounding whitespace trimmed),
    /// for the byte-for-byte echo.
    pub fn ipoc_text(&self) -> &'a [u8] {
        let (a, z) = self.p.ipoc_range;
        self.input.as_bytes().get(a..z).unwrap_or_default()
    }

    /// Whether the root held nothing but `<IPOC>` (first telegram of RSI 2.2).
    pub(crate) fn is_ipoc_only(&self) -> bool {
        self.p.other_elements == 0
    }

    /// Value of a numeric (DOUBLE/LONG/BOOL; BOOL as 0.0/1.0) slot, `None`
    /// when absent, out of range or a STRING slot.
    pub fn value(&self, slot: usize) -> Option<f64> {
        if !self.present(slot) || self.p.layout.value_type(slot) == Some(ValueType::String) {
            return None;
        }
        self.p.values.get(slot).copied()
    }

    /// Text of a STRING slot (references resolved), `None` when absent or not STRING.
    pub fn text(&self, slot: usize) -> Option<&'a str> {
        match self.p.texts.get(slot)? {
            TextLoc::None => None,
            TextLoc::Input(a, z) => self.input.get(*a..*z),
            TextLoc::Scratch(a, z) => self.p.scratch.get(*a..*z),
        }
    }

    /// Whether `slot` was present in this telegram.
    pub fn present(&self, slot: usize) -> bool {
        self.p.present.get(slot).copied().unwrap_or(false)
    }

    /// The root's `TYPE`/`Type` attribute (raw), if any; not checked here.
    pub(crate) fn root_type(&self) -> Option<&'a str> {
        let (a, z) = self.p.root_type?;
        self.input.get(a..z)
    }

    /// Declared slots absent from this telegram.
    pub fn missing(&self) -> impl Iterator<Item = usize> + '_ {
        self.p
            .present
            .iter()
            .enumerate()
            .filter(|(_, p)| !**p)
            .map(|(i, _)| i)
    }

    /// Children of the root that the layout does not declare (ignored).
    #[cfg(test)]
    pub(crate) fn unknown_elements(&self) -> u32 {
        self.p.unknown_elements
    }

    /// Attributes of declared elements that the layout does not declare (ignored).
    #[cfg(test)]
    pub(crate) fn unknown_attributes(&self) -> u32 {
        self.p.unknown_attributes
    }

    /// The layout this telegram was parsed against.
    pub fn layout(&self) -> &'a Layout {
        &self.p.layout
    }
}

/// A start or empty-element tag.
struct Tag<'s> {
    /// Offset of `<`.
    lt: usize,
    name: &'s str,
    /// Between `<` and `>` without a trailing `/`.
    content: &'s str,
    name_len: usize,
    empty: bool,
    /// Offset after `>`.
    end: usize,
}

fn malformed(offset: usize, reason: &'static str) -> TelegramError {
    TelegramError::Malformed { offset, reason }
}

fn is_ws(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\r' | b'\n')
}

fn skip_ws(b: &[u8], mut pos: usize) -> usize {
    while b.get(pos).is_some_and(|c| is_ws(*c)) {
        pos += 1;
    }
    pos
}

fn find_byte(b: &[u8], from: usize, c: u8) -> Option<usize> {
    b.get(from..)?
        .iter()
        .position(|x| *x == c)
        .map(|i| from + i)
}

fn find(b: &[u8], from: usize, pat: &[u8]) -> Option<usize> {
    b.get(from..)?
        .windows(pat.len())
        .position(|w| w == pat)
        .map(|i| from + i)
}

/// Byte classes of XML names, one table lookup per byte.
const NAME_START: u8 = 1;
const NAME_CHAR: u8 = 2;
const WS: u8 = 4;
const CLASS: [u8; 256] = {
    let mut t = [0u8; 256];
    let mut c = 0usize;
    while c < 256 {
        let b = c as u8;
        let start = b.is_ascii_alphabetic() || b == b'_' || b == b':' || b >= 0x80;
        let name = start || b.is_ascii_digit() || b == b'-' || b == b'.';
        let ws = matches!(b, b' ' | b'\t' | b'\r' | b'\n');
        t[c] = (if start { NAME_START } else { 0 })
            | (if name { NAME_CHAR } else { 0 })
            | (if ws { WS } else { 0 });
        c += 1;
    }
    t
};

fn is_name_start(c: u8) -> bool {
    CLASS[usize::from(c)] & NAME_START != 0
}

fn is_name_char(c: u8) -> bool {
    CLASS[usize::from(c)] & NAME_CHAR != 0
}

fn read_tag(s: &str, lt: usize) -> Result<Tag<'_>, TelegramError> {
    let b = s.as_bytes();
    let rest = b.get(lt + 1..).unwrap_or_default();
    let gt = tag_end(rest)
        .map(|i| lt + 1 + i)
        .ok_or(TelegramError::Truncated {
            offset: lt,
            context: "unclosed start tag",
        })?;
    let raw = s.get(lt + 1..gt).ok_or(malformed(lt, "invalid tag"))?;
    let (content, empty) = match raw.strip_suffix('/') {
        Some(c) => (c, true),
        None => (raw, false),
    };
    let cb = content.as_bytes();
    let name_len = cb.iter().position(|c| is_ws(*c)).unwrap_or(cb.len());
    let name = content.get(..name_len).unwrap_or_default();
    let nb = name.as_bytes();
    if !nb.first().is_some_and(|c| is_name_start(*c)) || !nb.iter().all(|c| is_name_char(*c)) {
        return Err(malformed(lt + 1, "invalid element name"));
    }
    Ok(Tag {
        lt,
        name,
        content,
        name_len,
        empty,
        end: gt + 1,
    })
}

/// Offset of the `>` that ends a tag, skipping quoted attribute values:
/// quick-xml's `ElementParser` as a plain byte loop (telegram tags are short,
/// and its `memchr3` restarts at every quote).
fn tag_end(b: &[u8]) -> Option<usize> {
    let mut quote = 0u8;
    for (i, &c) in b.iter().enumerate() {
        if quote == 0 {
            match c {
                b'>' => return Some(i),
                b'"' | b'\'' => quote = c,
                _ => {}
            }
        } else if c == quote {
            quote = 0;
        }
    }
    None
}

/// A start or empty-element tag at `lt` and, when its attributes are plain
/// (see [`plain_attributes`]), the number of their spans written to `spans`.
/// A plain tag is read in one pass ([`plain_tag`]); any other goes through
/// [`read_tag`], whose result and errors are the reference.
fn scan_tag<'s>(
    s: &'s str,
    lt: usize,
    spans: &mut [AttrSpan; PLAIN_ATTRS],
) -> Result<(Tag<'s>, Option<usize>), TelegramError> {
    if let Some(plain) = plain_tag(s, lt, spans) {
        return Ok(plain);
    }
    let tag = read_tag(s, lt)?;
    let n = plain_attributes(tag.content.as_bytes(), tag.name_len, spans);
    Ok((tag, n))
}

/// `<name key="value" …>` or `…/>` with plain attributes, in one pass: the
/// same tag [`read_tag`] returns (the first `>` outside quotes ends it; the
/// name ends at whitespace, `>` or `/>`) and the same spans
/// [`plain_attributes`] finds in its content. `None` for anything else.
fn plain_tag<'s>(
    s: &'s str,
    lt: usize,
    spans: &mut [AttrSpan; PLAIN_ATTRS],
) -> Option<(Tag<'s>, Option<usize>)> {
    let c0 = lt + 1;
    // Content bytes from just after `<`; every offset below is relative to it.
    let b = s.as_bytes().get(c0..)?;
    // Length of the run of bytes from `from` in byte class `class`.
    let run = |from: usize, class: u8| {
        b.get(from..).map_or(0, |r| {
            r.iter()
                .position(|&c| CLASS[usize::from(c)] & class == 0)
                .unwrap_or(r.len())
        })
    };
    if !b.first().is_some_and(|c| is_name_start(*c)) {
        return None;
    }
    let name_len = run(0, NAME_CHAR);
    let mut i = name_len;
    let mut n = 0;
    let (content_end, gt, empty) = loop {
        let ws = run(i, WS);
        i += ws;
        match b.get(i) {
            Some(b'>') => break (i, i, false),
            Some(b'/') if b.get(i + 1) == Some(&b'>') => break (i, i + 1, true),
            Some(&c) if ws > 0 && is_name_start(c) => {}
            _ => return None,
        }
        let k0 = i;
        i += run(i, NAME_CHAR);
        let k1 = i;
        if b.get(i..i + 2) != Some(b"=\"") {
            return None;
        }
        let v0 = i + 2;
        let v1 = v0 + b.get(v0..)?.iter().position(|&c| c == b'"')?;
        *spans.get_mut(n)? = (k0, k1, v0, v1);
        n += 1;
        i = v1 + 1;
    };
    let tag = Tag {
        lt,
        name: s.get(c0..c0 + name_len)?,
        content: s.get(c0..c0 + content_end)?,
        name_len,
        empty,
        end: c0 + gt + 1,
    };
    Some((tag, Some(n)))
}

/// Attributes of one tag read by [`plain_attributes`]; more take quick-xml's path.
const PLAIN_ATTRS: usize = 24;

/// Key and value spans (`content` offsets) of one attribute.
type AttrSpan = (usize, usize, usize, usize);

/// Hands every attribute of `tag` to `f` as (key, offset of the value in `s`, value):
/// from `plain`, the spans [`scan_tag`] found when every attribute is plain, else
/// through quick-xml's attribute parser.
fn each_attribute(
    s: &str,
    tag: &Tag<'_>,
    plain: Option<&[AttrSpan]>,
    mut f: impl FnMut(&[u8], usize, &str) -> Result<(), TelegramError>,
) -> Result<(), TelegramError> {
    if let Some(spans) = plain {
        let cb = tag.content.as_bytes();
        // Content starts right after `<`.
        let base = tag.lt + 1;
        for &(k0, k1, v0, v1) in spans {
            let key = cb.get(k0..k1).unwrap_or_default();
            let value = tag.content.get(v0..v1).unwrap_or_default();
            f(key, base + v0, value)?;
        }
    } else {
        let mut attrs = Attributes::new(tag.content, tag.name_len);
        attrs.with_checks(false);
        for a in attrs {
            let a = a.map_err(|_| malformed(tag.lt, "invalid attribute syntax"))?;
            let (start, value) = attr_value(s, &a.value, tag.lt)?;
            f(a.key.as_ref(), start, value)?;
        }
    }
    Ok(())
}

/// The attributes in `content[from..]` when every one has the plain form
/// `whitespace key="value"` (what controllers and forcegate send): the
/// number of spans written. `None` for anything else — single quotes,
/// spaces around `=`, junk, too many — which quick-xml's [`Attributes`] then
/// reads (and reports) exactly as before. For plain input both yield the
/// same keys and values.
fn plain_attributes(
    content: &[u8],
    from: usize,
    spans: &mut [AttrSpan; PLAIN_ATTRS],
) -> Option<usize> {
    let mut i = from;
    let mut n = 0;
    loop {
        let ws = i;
        while content.get(i).is_some_and(|c| is_ws(*c)) {
            i += 1;
        }
        if i == content.len() {
            return Some(n);
        }
        if i == ws || !content.get(i).is_some_and(|c| is_name_start(*c)) {
            return None;
        }
        let k0 = i;
        while content.get(i).is_some_and(|c| is_name_char(*c)) {
            i += 1;
        }
        let k1 = i;
        if content.get(i) != Some(&b'=') || content.get(i + 1) != Some(&b'"') {
            return None;
        }
        let v0 = i + 2;
        let v1 = find_byte(content, v0, b'"')?;
        *spans.get_mut(n)? = (k0, k1, v0, v1);
        n += 1;
        i = v1 + 1;
    }
}

/// `</name>` at `lt`; returns the name and the offset after `>`.
fn read_end_tag(s: &str, lt: usize) -> Result<(&str, usize), TelegramError> {
    let b = s.as_bytes();
    let start = lt + 2;
    let gt = find_byte(b, start, b'>').ok_or(TelegramError::Truncated {
        offset: lt,
        context: "unclosed end tag",
    })?;
    let inner = s.get(start..gt).unwrap_or_default();
    let name = inner.trim_end_matches(|c: char| c.is_ascii_whitespace());
    let nb = name.as_bytes();
    if !nb.first().is_some_and(|c| is_name_start(*c)) || !nb.iter().all(|c| is_name_char(*c)) {
        return Err(malformed(start, "invalid end tag"));
    }
    Ok((name, gt + 1))
}

/// Character data of a text element up to its end tag: (start, end, after end tag).
fn text_content(s: &str, tag: &Tag<'_>) -> Result<(usize, usize, usize), TelegramError> {
    let b = s.as_bytes();
    let lt = find_byte(b, tag.end, b'<').ok_or(TelegramError::Truncated {
        offset: b.len(),
        context: "unclosed element",
    })?;
    if b.get(lt + 1) != Some(&b'/') {
        return Err(malformed(lt, "markup inside a text element"));
    }
    let (name, after) = read_end_tag(s, lt)?;
    if name != tag.name {
        return Err(TelegramError::MismatchedEnd {
            offset: lt,
            expected: XmlName::new(tag.name),
            found: XmlName::new(name),
        });
    }
    Ok((tag.end, lt, after))
}

enum Misc {
    Skipped(usize),
    CData,
}

/// `<!--…-->` or `<?…?>` at `lt`: offset after it. `<![CDATA[` reported; other `<!` refused.
fn skip_misc(b: &[u8], lt: usize) -> Result<Misc, TelegramError> {
    let rest = b.get(lt..).unwrap_or_default();
    if rest.starts_with(b"<!--") {
        let end = find(b, lt + 4, b"-->").ok_or(TelegramError::Truncated {
            offset: lt,
            context: "unclosed comment",
        })?;
        Ok(Misc::Skipped(end + 3))
    } else if rest.starts_with(b"<?") {
        let end = find(b, lt + 2, b"?>").ok_or(TelegramError::Truncated {
            offset: lt,
            context: "unclosed processing instruction",
        })?;
        Ok(Misc::Skipped(end + 2))
    } else if rest.starts_with(b"<![CDATA[") {
        Ok(Misc::CData)
    } else {
        Err(TelegramError::Doctype { offset: lt })
    }
}

/// Skip the content of a non-empty element up to and including its end tag.
fn skip_subtree(s: &str, tag: &Tag<'_>) -> Result<usize, TelegramError> {
    let b = s.as_bytes();
    // names of open elements; the root and `tag` itself are levels 1 and 2
    let mut stack: [(usize, usize); MAX_DEPTH] = [(0, 0); MAX_DEPTH];
    let mut depth = 1;
    stack[0] = (tag.lt + 1, tag.lt + 1 + tag.name_len);
    let mut pos = tag.end;
    loop {
        let lt = find_byte(b, pos, b'<').ok_or(TelegramError::Truncated {
            offset: b.len(),
            context: "unclosed element",
        })?;
        check_refs(s.get(pos..lt).unwrap_or_default(), pos)?;
        match b.get(lt + 1) {
            Some(b'/') => {
                let (name, end) = read_end_tag(s, lt)?;
                let (a, z) = stack.get(depth - 1).copied().unwrap_or_default();
                let open = s.get(a..z).unwrap_or_default();
                if name != open {
                    return Err(TelegramError::MismatchedEnd {
                        offset: lt,
                        expected: XmlName::new(open),
                        found: XmlName::new(name),
                    });
                }
                depth -= 1;
                pos = end;
                if depth == 0 {
                    return Ok(end);
                }
            }
            Some(b'!') | Some(b'?') => match skip_misc(b, lt)? {
                Misc::Skipped(next) => pos = next,
                Misc::CData => {
                    let end = find(b, lt + 9, b"]]>").ok_or(TelegramError::Truncated {
                        offset: lt,
                        context: "unclosed CDATA section",
                    })?;
                    pos = end + 3;
                }
            },
            _ => {
                let t = read_tag(s, lt)?;
                if !t.empty {
                    // +1 for the root above `tag`
                    if depth + 2 > MAX_DEPTH {
                        return Err(TelegramError::TooDeep {
                            offset: lt,
                            max: MAX_DEPTH,
                        });
                    }
                    if let Some(e) = stack.get_mut(depth) {
                        *e = (lt + 1, lt + 1 + t.name_len);
                    }
                    depth += 1;
                }
                pos = t.end;
            }
        }
    }
}

/// After the root: only whitespace, comments and processing instructions.
fn trailing(b: &[u8], mut pos: usize) -> Result<(), TelegramError> {
    loop {
        pos = skip_ws(b, pos);
        match b.get(pos) {
            None => return Ok(()),
            Some(b'<') if matches!(b.get(pos + 1), Some(b'!') | Some(b'?')) => {
                match skip_misc(b, pos) {
                    Ok(Misc::Skipped(next)) => pos = next,
                    _ => return Err(TelegramError::TrailingGarbage { offset: pos }),
                }
            }
            Some(_) => return Err(TelegramError::TrailingGarbage { offset: pos }),
        }
    }
}

/// Offset of `value` (a borrowed sub-slice of `s`) and the value as `&str`.
fn attr_value<'s>(
    s: &'s str,
    value: &[u8],
    tag_offset: usize,
) -> Result<(usize, &'s str), TelegramError> {
    let start = (value.as_ptr() as usize).wrapping_sub(s.as_ptr() as usize);
    s.get(start..start + value.len())
        .filter(|v| v.as_ptr() == value.as_ptr())
        .map(|v| (start, v))
        .ok_or(malformed(tag_offset, "invalid attribute value"))
}

const PREDEFINED: [(&str, char); 5] = [
    ("lt", '<'),
    ("gt", '>'),
    ("amp", '&'),
    ("apos", '\''),
    ("quot", '"'),
];

/// Resolve the reference `name` (between `&` and `;`).
fn resolve(name: &str) -> Option<char> {
    if let Some(num) = name.strip_prefix('#') {
        let code = match num.strip_prefix('x') {
            Some(hex) => u32::from_str_radix(hex, 16).ok()?,
            None => num.parse::<u32>().ok()?,
        };
        return char::from_u32(code).filter(|c| *c != '\0');
    }
    PREDEFINED.iter().find(|(n, _)| *n == name).map(|(_, c)| *c)
}

/// Validate every `&…;` in `raw` (at `offset`); true when there is any.
fn check_refs(raw: &str, offset: usize) -> Result<bool, TelegramError> {
    let b = raw.as_bytes();
    // A plain loop: `contains` goes through memchr's word-at-a-time path,
    // slower than the few bytes of a value (callgrind: 53 M vs 27 M
    // instructions in a 30 000-cycle experiment).
    #[allow(clippy::manual_contains)]
    if !b.iter().any(|&c| c == b'&') {
        return Ok(false);
    }
    let mut any = false;
    let mut i = 0;
    while let Some(amp) = find_byte(b, i, b'&') {
        let semi = find_byte(b, amp, b';')
            .filter(|s| s - amp <= 12)
            .ok_or(malformed(
                offset + amp,
                "'&' without a terminated reference",
            ))?;
        let name = raw.get(amp + 1..semi).unwrap_or_default();
        if resolve(name).is_none() {
            return Err(TelegramError::Entity {
                offset: offset + amp,
                name: XmlName::new(name),
            });
        }
        any = true;
        i = semi + 1;
    }
    Ok(any)
}

/// Append `raw` with references resolved (validated by `check_refs` before).
fn unescape_into(raw: &str, out: &mut String) {
    let mut rest = raw;
    while let Some(amp) = rest.find('&') {
        out.push_str(rest.get(..amp).unwrap_or_default());
        let after = rest.get(amp + 1..).unwrap_or_default();
        let Some(semi) = after.find(';') else {
            out.push_str(rest.get(amp..).unwrap_or_default());
            return;
        };
        if let Some(c) = resolve(after.get(..semi).unwrap_or_default()) {
            out.push(c);
        }
        rest = after.get(semi + 1..).unwrap_or_default();
    }
    out.push_str(rest);
}

#[cfg(test)]
mod number_tests {
    use super::plain_decimal;
    use proptest::prelude::*;

    /// Same double (bit for bit) as core's parser wherever the fast path answers.
    fn check(t: &str) {
        if let Some(v) = plain_decimal(t) {
            let want: f64 = t.parse().expect("the fast path only answers numbers");
            assert_eq!(v.to_bits(), want.to_bits(), "{t:?}");
        }
    }

    #[test]
    fn fast_path_cases() {
        for t in [
            "0",
            "-0",
            "+0",
            "0.0",
            "-0.0000",
            "1.",
            ".5",
            "-.5",
            "445.2000",
            "-90.123457",
            "780.000000",
            "0.1",
            "0.3",
            "9007199254740992",
            "9007199254740993",
            "123456789.0123456789",
            "0.0000000000000000000001",
            "1.7976931348623157",
            "00000000000000000001.5",
        ] {
            check(t);
        }
        for t in [
            "",
            "+",
            "-",
            ".",
            "-.",
            "1e3",
            "1.5E-1",
            "inf",
            "nan",
            "1,5",
            "1.2.3",
            "0x10",
            " 1",
            "--1",
            "12345678901234567890",
        ] {
            assert_eq!(plain_decimal(t), None, "{t:?}");
        }
    }

    proptest! {
        #[test]
        fn agrees_with_core_on_formatted_doubles(v in any::<f64>(), d in 0usize..=17) {
            let t = format!("{v:.d$}");
            check(&t);
            check(&format!("+{t}"));
        }

        #[test]
        fn agrees_with_core_on_digit_strings(t in "[+-]?[0-9]{0,20}(\\.[0-9]{0,24})?") {
            check(&t);
        }
    }
}
