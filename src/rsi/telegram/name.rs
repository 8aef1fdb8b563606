//! An element or attribute name held inline, so errors stay allocation-free.

use std::fmt;

const CAP: usize = 32;

/// A short UTF-8 name copied into a fixed buffer (longer names are cut at
/// [`XmlName::CAPACITY`] bytes on a character boundary). Empty = "none".
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct XmlName {
    buf: [u8; CAP],
    len: u8,
}

impl XmlName {
    /// Longest name kept, in bytes.
    pub const CAPACITY: usize = CAP;

    /// The empty name.
    pub const EMPTY: XmlName = XmlName {
        buf: [0; CAP],
        len: 0,
    };

    /// Copy `s`, cutting it at a character boundary if it is too long.
    pub fn new(s: &str) -> Self {
        let mut n = s.len().min(CAP);
        while !s.is_char_boundary(n) {
            n -= 1;
        }
        let mut buf = [0; CAP];
        if let (Some(dst), Some(src)) = (buf.get_mut(..n), s.as_bytes().get(..n)) {
            dst.copy_from_slice(src);
        }
        XmlName { buf, len: n as u8 }
    }

    /// The (possibly cut) name.
    pub fn as_str(&self) -> &str {
        let bytes = self.buf.get(..self.len as usize).unwrap_or_default();
        std::str::from_utf8(bytes).unwrap_or_default()
    }

    /// Whether no name is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl fmt::Display for XmlName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl fmt::Debug for XmlName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self.as_str(), f)
    }
}

impl PartialEq<&str> for XmlName {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == *other
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_short_names_and_cuts_long_ones_on_a_char_boundary() {
        assert_eq!(XmlName::new("RIst").as_str(), "RIst");
        assert!(XmlName::EMPTY.is_empty());
        let long = "é".repeat(20); // 40 bytes
        let n = XmlName::new(&long);
        assert_eq!(n.as_str().len(), 32);
        assert!(long.starts_with(n.as_str()));
    }
}
