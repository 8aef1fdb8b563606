//! One MCAP file of a recording: its name, its channels and metadata, the
//! chunk cadence, and the retention of a record directory.
//!
//! Files are named `forcegate-<UTC yyyymmddThhmmssZ>-<law>.mcap` (a `-<n>`
//! before `.mcap` when that name is taken). Retention only ever deletes files
//! whose whole name has this form.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use super::RecordError;
use super::schema::{self, SCHEMA_VERSION, TOPICS};
use crate::time::UnixNs;

/// Uncompressed bytes after which a chunk is closed before its flush is due
/// (half a second of a 7 kHz sensor stays below it, so the four messages of
/// one telegram always share a chunk).
pub const CHUNK_SIZE: u64 = 1 << 20;

/// `W` that remembers how far the file reaches (its size).
#[derive(Debug)]
pub struct Counting<W> {
    inner: W,
    pos: u64,
    len: Arc<AtomicU64>,
}

impl<W> Counting<W> {
    fn new(inner: W, len: Arc<AtomicU64>) -> Self {
        Self { inner, pos: 0, len }
    }

    fn reached(&self) {
        self.len.fetch_max(self.pos, Ordering::Relaxed);
    }
}

impl<W: Write> Write for Counting<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.pos += n as u64;
        self.reached();
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

impl<W: Seek> Seek for Counting<W> {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        self.pos = self.inner.seek(to)?;
        self.reached();
        Ok(self.pos)
    }
}

/// UTC `yyyymmddThhmmssZ` of Unix-epoch nanoseconds.
pub(crate) fn utc_stamp(t: UnixNs) -> String {
    let unix_ns = t.as_ns();
    let (y, mo, d, h, mi, s) = civil(unix_ns);
    format!("{y:04}{mo:02}{d:02}T{h:02}{mi:02}{s:02}Z")
}

/// RFC 3339 UTC with milliseconds, e.g. `2026-05-01T14:03:07.123Z`.
pub(crate) fn rfc3339(t: UnixNs) -> String {
    let unix_ns = t.as_ns();
    let (y, mo, d, h, mi, s) = civil(unix_ns);
    let ms = (unix_ns / 1_000_000) % 1000;
    format!("{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02}.{ms:03}Z")
}

/// Calendar date and time of day (UTC) of Unix-epoch nanoseconds
/// (Howard Hinnant's `civil_from_days`).
fn civil(unix_ns: u64) -> (i64, u32, u32, u32, u32, u32) {
    let secs = (unix_ns / 1_000_000_000) as i64;
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (
        y,
        m,
        d,
        (rem / 3600) as u32,
        ((rem % 3600) / 60) as u32,
        (rem % 60) as u32,
    )
}

/// `forcegate-<stamp>-<law>.mcap` in `dir`, or with `-2`, `-3`, … if taken.
pub(crate) fn session_path(dir: &Path, unix_ns: UnixNs, law: &str) -> PathBuf {
    let stem = format!("forcegate-{}-{law}", utc_stamp(unix_ns));
    let first = dir.join(format!("{stem}.mcap"));
    if !first.exists() {
        return first;
    }
    (2u32..)
        .map(|n| dir.join(format!("{stem}-{n}.mcap")))
        .find(|p| !p.exists())
        .unwrap_or(first)
}

/// Whether `name` is a file name forcegate gives its recordings.
pub(crate) fn is_recording_name(name: &str) -> bool {
    let Some(rest) = name.strip_prefix("forcegate-") else {
        return false;
    };
    let Some(rest) = rest.strip_suffix(".mcap") else {
        return false;
    };
    let b = rest.as_bytes();
    // yyyymmddThhmmssZ-<law>[-n]
    if b.len() < 18 {
        return false;
    }
    let digits = |r: std::ops::Range<usize>| {
        b.get(r)
            .is_some_and(|s| s.iter().all(|c| c.is_ascii_digit()))
    };
    if !(digits(0..8) && b.get(8) == Some(&b'T') && digits(9..15))
        || b.get(15) != Some(&b'Z')
        || b.get(16) != Some(&b'-')
    {
        return false;
    }
    let tail = rest.get(17..).unwrap_or("");
    let (law, n) = match tail.split_once('-') {
        Some((law, n)) => (law, Some(n)),
        None => (tail, None),
    };
    !law.is_empty()
        && law
            .bytes()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == b'_')
        && n.is_none_or(|n| !n.is_empty() && n.bytes().all(|c| c.is_ascii_digit()))
}

/// Deletes the oldest forcegate recordings in `dir` (by name, which sorts by
/// time) until they total at most `max_total` bytes; `keep` is never deleted.
/// Returns the files deleted.
pub(crate) fn enforce_retention(
    dir: &Path,
    max_total: u64,
    keep: Option<&Path>,
) -> Result<Vec<PathBuf>, RecordError> {
    if max_total == 0 {
        return Ok(Vec::new());
    }
    let list = |source| RecordError::Retention {
        dir: dir.to_path_buf(),
        source,
    };
    let mut files: Vec<(String, PathBuf, u64)> = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(list)? {
        let entry = entry.map_err(list)?;
        let Ok(name) = entry.file_name().into_string() else {
            continue;
        };
        let Ok(meta) = entry.metadata() else { continue };
        if meta.is_file() && is_recording_name(&name) {
            files.push((name, entry.path(), meta.len()));
        }
    }
    files.sort();
    let mut total: u64 = files.iter().map(|f| f.2).sum();
    let mut deleted = Vec::new();
    for (_, path, len) in files {
        if total <= max_total {
            break;
        }
        if keep.is_some_and(|k| k == path) {
            continue;
        }
        std::fs::remove_file(&path).map_err(|source| RecordError::Delete {
            path: path.clone(),
            source,
        })?;
        total = total.saturating_sub(len);
        deleted.push(path);
    }
    Ok(deleted)
}

type Inner = Counting<BufWriter<File>>;

/// An open recording file with its six channels.
pub struct McapFile {
    path: PathBuf,
    writer: Option<mcap::Writer<Inner>>,
    channels: [u16; TOPICS.len()],
    sequence: [u32; TOPICS.len()],
    len: Arc<AtomicU64>,
    /// log_time of the first message.
    pub start_ns: UnixNs,
    /// Messages written, per topic (in [`TOPICS`] order).
    pub counts: [u64; TOPICS.len()],
}

impl McapFile {
    /// Creates `path` (truncating it), writes the channels and the metadata
    /// records, and flushes them so even a file killed at once is readable.
    pub fn create(
        path: &Path,
        start_ns: UnixNs,
        metadata: &BTreeMap<String, BTreeMap<String, String>>,
    ) -> Result<Self, RecordError> {
        let file = File::create(path).map_err(|source| RecordError::Create {
            path: path.to_path_buf(),
            source,
        })?;
        let w = |source| RecordError::Write {
            path: path.to_path_buf(),
            source,
        };
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            // One thread: multithreaded zstd would spawn a worker per core,
            // competing with the cycle thread.
            .compression_threads(0)
            .chunk_size(Some(CHUNK_SIZE))
            .profile("")
            .library(format!("forcegate {}", env!("CARGO_PKG_VERSION")));
        let len = Arc::new(AtomicU64::new(0));
        let mut writer = options
            .create(Counting::new(BufWriter::new(file), len.clone()))
            .map_err(w)?;
        let mut channels = [0u16; TOPICS.len()];
        let version = SCHEMA_VERSION.to_string();
        for (slot, topic) in channels.iter_mut().zip(TOPICS) {
            let text = schema::schema_text(topic);
            let id = writer
                .add_schema(topic.schema, "jsonschema", text.as_bytes())
                .map_err(w)?;
            let meta = BTreeMap::from([("schema_version".to_string(), version.clone())]);
            *slot = writer
                .add_channel(id, topic.topic, "json", &meta)
                .map_err(w)?;
        }
        for (name, map) in metadata {
            writer
                .write_metadata(&mcap::records::Metadata {
                    name: name.clone(),
                    metadata: map.clone(),
                })
                .map_err(w)?;
        }
        writer.flush().map_err(w)?;
        Ok(Self {
            path: path.to_path_buf(),
            writer: Some(writer),
            channels,
            sequence: [0; TOPICS.len()],
            len,
            start_ns,
            counts: [0; TOPICS.len()],
        })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Bytes in the file so far (the open chunk not included).
    pub fn bytes(&self) -> u64 {
        self.len.load(Ordering::Relaxed)
    }

    fn err(&self, source: mcap::McapError) -> RecordError {
        RecordError::Write {
            path: self.path.clone(),
            source,
        }
    }

    /// One message on the channel of `TOPICS[topic]`.
    pub fn write(
        &mut self,
        topic: usize,
        log_time: UnixNs,
        publish_time: UnixNs,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let (Some(&channel_id), Some(seq)) =
            (self.channels.get(topic), self.sequence.get_mut(topic))
        else {
            return Ok(());
        };
        *seq = seq.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: *seq,
            log_time: log_time.as_ns(),
            publish_time: publish_time.as_ns(),
        };
        let result = match self.writer.as_mut() {
            Some(w) => w.write_to_known_channel(&header, data),
            None => return Err(RecordError::Closed),
        };
        result.map_err(|e| self.err(e))?;
        if let Some(c) = self.counts.get_mut(topic) {
            *c += 1;
        }
        Ok(())
    }

    /// A metadata record (closes the open chunk).
    pub fn metadata(
        &mut self,
        name: &str,
        map: BTreeMap<String, String>,
    ) -> Result<(), RecordError> {
        let record = mcap::records::Metadata {
            name: name.to_string(),
            metadata: map,
        };
        let result = match self.writer.as_mut() {
            Some(w) => w.write_metadata(&record),
            None => return Err(RecordError::Closed),
        };
        result.map_err(|e| self.err(e))
    }

    /// Closes the open chunk and hands everything to the kernel; fails if the
    /// file is gone (its directory removed).
    pub fn flush(&mut self) -> Result<(), RecordError> {
        let result = match self.writer.as_mut() {
            Some(w) => w.flush(),
            None => return Err(RecordError::Closed),
        };
        result.map_err(|e| self.err(e))?;
        if std::fs::metadata(&self.path).is_err() {
            return Err(RecordError::Vanished {
                path: self.path.clone(),
            });
        }
        Ok(())
    }

    /// Writes the summary and footer; returns the file's size.
    pub fn finish(mut self) -> Result<u64, RecordError> {
        let Some(mut writer) = self.writer.take() else {
            return Err(RecordError::Closed);
        };
        writer.finish().map_err(|e| self.err(e))?;
        let mut inner = writer.into_inner();
        inner.flush().map_err(|source| RecordError::Sync {
            path: self.path.clone(),
            source,
        })?;
        let len = self.len.load(Ordering::Relaxed);
        let file = inner.inner.into_inner().map_err(|e| RecordError::Sync {
            path: self.path.clone(),
            source: e.into_error(),
        })?;
        file.sync_all().map_err(|source| RecordError::Sync {
            path: self.path.clone(),
            source,
        })?;
        Ok(len)
    }

    /// Gives up on the file after an error: nothing more is written (the
    /// chunks already closed stay readable).
    pub(crate) fn abandon(mut self) {
        if let Some(w) = self.writer.take() {
            // `Drop` of the writer would try to finish the file on a failed
            // disk; the stream is dropped without it.
            let inner = w.into_inner();
            drop(inner);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_names() {
        // 2026-05-01T14:03:07Z
        let ns = 1_777_644_187_000_000_000u64;
        assert_eq!(utc_stamp(UnixNs::from_ns(ns)), "20260501T140307Z");
        assert_eq!(
            rfc3339(UnixNs::from_ns(ns + 123_000_000)),
            "2026-05-01T14:03:07.123Z"
        );
        assert_eq!(utc_stamp(UnixNs::from_ns(0)), "19700101T000000Z");
        // a leap day
        assert_eq!(
            utc_stamp(UnixNs::from_ns(951_782_400_000_000_000)),
            "20000229T000000Z"
        );
    }

    #[test]
    fn recording_names() {
        assert!(is_recording_name("forcegate-20260501T140307Z-damping.mcap"));
        assert!(is_recording_name(
            "forcegate-20260501T140307Z-explicit_p.mcap"
        ));
        assert!(is_recording_name("forcegate-20260501T140307Z-none-2.mcap"));
        for n in [
            "forcegate-20260501T140307Z-.mcap",
            "forcegate-20260501T140307-damping.mcap",
            "forcegate-2026050xT140307Z-damping.mcap",
            "forcegate-20260501T140307Z-damping.mcap.bak",
            "forcegate-20260501T140307Z-Damping.mcap",
            "forcegate-20260501T140307Z-damping-.mcap",
            "other-20260501T140307Z-damping.mcap",
            "forcegate-20260501T140307Z-damping-x.mcap",
            "notes.txt",
        ] {
            assert!(!is_recording_name(n), "{n}");
        }
    }
}
