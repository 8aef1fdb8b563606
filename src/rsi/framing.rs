//! Stream framing for RSI over TCP (KR C2 `PROTOCOL TCP`), sans-IO.
//!
//! A TCP stream has no message boundaries: one read may hold half a telegram or
//! three of them. Telegrams are framed here by complete `<Rob …>…</Rob>` (or
//! `<Sen …>…</Sen>`) documents — never by newlines (the one public C# server
//! that splits on a blank line breaks on any controller that does not send one)
//! and never by read boundaries. Bytes before a document start are discarded
//! and counted; a buffer that fills up with no complete document is resynchronised.

/// Largest document accepted; matches the telegram parser's limit.
pub const MAX_DOCUMENT: usize = 64 * 1024;

/// Accumulates stream bytes and yields complete documents.
#[derive(Debug)]
pub struct Framer {
    buf: Vec<u8>,
    open: &'static [u8],
    close: &'static [u8],
    discarded: u64,
    resyncs: u64,
}

impl Framer {
    /// A framer for documents with root element `root` (`"Rob"` or `"Sen"`).
    pub fn new(root: &'static str) -> Self {
        let (open, close): (&'static [u8], &'static [u8]) = match root {
            "Sen" => (b"<Sen", b"</Sen"),
            _ => (b"<Rob", b"</Rob"),
        };
        Self {
            buf: Vec::with_capacity(2 * MAX_DOCUMENT),
            open,
            close,
            discarded: 0,
            resyncs: 0,
        }
    }

    /// Bytes thrown away outside any document.
    pub fn discarded(&self) -> u64 {
        self.discarded
    }

    /// Times the buffer overflowed without a complete document.
    pub fn resyncs(&self) -> u64 {
        self.resyncs
    }

    /// Drops everything buffered (after a reconnect).
    pub fn clear(&mut self) {
        self.buf.clear();
    }

    /// Appends bytes read from the stream.
    pub fn push(&mut self, data: &[u8]) {
        if self.buf.len() + data.len() > 2 * MAX_DOCUMENT {
            self.resync(data.len());
        }
        // Still too much (a partial document kept by the resync plus a large
        // read): drop the kept partial too, so the buffer never outgrows the
        // capacity reserved in `new` (no allocation on the cycle path).
        if self.buf.len() + data.len().min(2 * MAX_DOCUMENT) > 2 * MAX_DOCUMENT {
            self.discarded += self.buf.len() as u64;
            self.buf.clear();
        }
        // After resync there is room for `data` unless data itself is huge;
        // keep only its tail then (a document never exceeds MAX_DOCUMENT).
        if data.len() > 2 * MAX_DOCUMENT {
            let cut = data.len() - MAX_DOCUMENT;
            self.discarded += cut as u64;
            self.buf.extend_from_slice(&data[cut..]);
        } else {
            self.buf.extend_from_slice(data);
        }
    }

    /// Moves the oldest complete document into `out` (cleared first);
    /// `false` if no document is complete yet. Callers that must answer only
    /// the newest valid telegram pop all and choose (a backlog's newest may be
    /// garbage or stale).
    pub fn next_document(&mut self, out: &mut Vec<u8>) -> bool {
        let Some((start, end)) = self.find_document(0) else {
            return false;
        };
        out.clear();
        out.extend_from_slice(&self.buf[start..end]);
        self.consume(end);
        true
    }

    /// Finds the first complete document at or after `from`: (start, end).
    fn find_document(&mut self, mut from: usize) -> Option<(usize, usize)> {
        loop {
            let hay = &self.buf[from..];
            let close_at = find_tag(hay, self.close)?;
            let mut end = close_at + self.close.len();
            while end < hay.len() && hay[end].is_ascii_whitespace() {
                end += 1;
            }
            if end >= hay.len() {
                return None;
            }
            if hay[end] != b'>' {
                // `</Rob x` or similar: not a close tag; look past it.
                from += close_at + self.close.len();
                continue;
            }
            end += 1;
            // The document starts at the last opening tag before the close tag.
            match last_tag(&hay[..close_at], self.open) {
                Some(s) => {
                    self.discarded += s as u64;
                    return Some((from + s, from + end));
                }
                None => {
                    // A close tag with no opening: garbage; count it and go on.
                    self.discarded += end as u64;
                    from += end;
                }
            }
        }
    }

    fn consume(&mut self, upto: usize) {
        self.buf.drain(..upto);
    }

    fn resync(&mut self, incoming: usize) {
        self.resyncs += 1;
        // Keep the tail from the last opening tag if it could still complete.
        let keep_from = last_tag(&self.buf, self.open)
            .filter(|&s| self.buf.len() - s + incoming <= MAX_DOCUMENT)
            .unwrap_or(self.buf.len());
        self.discarded += keep_from as u64;
        self.buf.drain(..keep_from);
    }
}

/// Position of `tag` followed by a character that ends an element name.
fn find_tag(hay: &[u8], tag: &[u8]) -> Option<usize> {
    let mut i = 0;
    while i + tag.len() <= hay.len() {
        let off = hay[i..].windows(tag.len()).position(|w| w == tag)?;
        let at = i + off;
        match hay.get(at + tag.len()) {
            Some(c) if c.is_ascii_whitespace() || *c == b'>' || *c == b'/' => return Some(at),
            // Undecidable yet (end of buffer) for an opening tag counts as a
            // candidate only when searching closes; callers re-scan later.
            None => return None,
            _ => i = at + 1,
        }
    }
    None
}

fn last_tag(hay: &[u8], tag: &[u8]) -> Option<usize> {
    let mut last = None;
    let mut i = 0;
    while let Some(off) = find_tag(&hay[i..], tag) {
        last = Some(i + off);
        i += off + 1;
    }
    last
}

#[cfg(test)]
mod tests {
    use super::*;

    const A: &[u8] = b"<Rob TYPE=\"KUKA\"><RIst X=\"1.0\"/><IPOC>12</IPOC></Rob>";
    const B: &[u8] = b"<Rob TYPE=\"KUKA\">\r\n<RIst X=\"2.0\"/>\r\n<IPOC>24</IPOC>\r\n</Rob>\r\n";

    #[test]
    fn documents_split_across_reads_byte_by_byte() {
        let mut f = Framer::new("Rob");
        let mut out = Vec::new();
        for (i, b) in A.iter().enumerate() {
            f.push(&[*b]);
            let got = f.next_document(&mut out);
            if i + 1 < A.len() {
                assert!(!got, "premature at byte {i}");
            } else {
                assert!(got);
                assert_eq!(out, A);
            }
        }
    }

    #[test]
    fn several_documents_in_one_read_come_out_in_order() {
        let mut f = Framer::new("Rob");
        let mut out = Vec::new();
        let mut all = A.to_vec();
        all.extend_from_slice(B);
        all.extend_from_slice(&A[..10]);
        f.push(&all);
        assert!(f.next_document(&mut out));
        assert_eq!(out, A);
        assert!(f.next_document(&mut out));
        assert_eq!(out, B.trim_ascii_end());
        assert!(!f.next_document(&mut out));
        // The partial third stays buffered and completes later.
        f.push(&A[10..]);
        assert!(f.next_document(&mut out));
        assert_eq!(out, A);
    }

    #[test]
    fn garbage_between_documents_is_discarded() {
        let mut f = Framer::new("Rob");
        let mut out = Vec::new();
        f.push(b"junk</Rob>more<Robot>x</Robot>");
        f.push(A);
        assert!(f.next_document(&mut out));
        assert_eq!(out, A);
        assert!(f.discarded() > 0);
    }

    #[test]
    fn newlines_do_not_frame() {
        let mut f = Framer::new("Rob");
        let mut out = Vec::new();
        f.push(b"<Rob TYPE=\"KUKA\">\n\n<IPOC>1</IPOC>");
        assert!(!f.next_document(&mut out));
        f.push(b"</Rob>");
        assert!(f.next_document(&mut out));
    }

    #[test]
    fn overflow_resyncs_and_recovers() {
        let mut f = Framer::new("Rob");
        let mut out = Vec::new();
        f.push(b"<Rob>");
        f.push(&vec![b'x'; 3 * MAX_DOCUMENT]);
        assert!(!f.next_document(&mut out));
        f.push(A);
        assert!(f.next_document(&mut out));
        assert_eq!(out, A);
        assert!(f.resyncs() >= 1);
    }

    #[test]
    fn sen_root() {
        let mut f = Framer::new("Sen");
        let mut out = Vec::new();
        f.push(b"<Sen Type=\"ImFree\"><IPOC>5</IPOC></Sen>");
        assert!(f.next_document(&mut out));
    }
}
