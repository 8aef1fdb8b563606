//! Reads forcegate recordings record by record, for hostile input: a
//! recording may be cut off by a crash, damaged, or not ours at all.
//!
//! The file is walked from the start (the summary at the end is not needed,
//! so a file without one — a crash — reads the same way): each record's
//! opcode and length are checked against the file's size before its body is
//! read; chunks are decompressed and their CRC checked before any of their
//! messages is handed on, so a damaged chunk never contributes half its
//! content. A record that runs past the end of the file is where a crash cut
//! it: reading stops there and [`FileInfo`] says how much was recovered. A
//! file is complete only with its footer and the closing magic after it; a
//! cut inside the summary or the footer (after the data section's end) is
//! reported like any other cut, with every message recovered.
//! Everything else that is wrong is a [`ReadError`] naming the file and the
//! byte offset of the record. Nothing here panics on any input: bodies are
//! sliced with checked ranges and only the schema, channel, message, header
//! and metadata records are parsed (by the `mcap` crate's record parser).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufReader, Read};
use std::path::{Path, PathBuf};

use mcap::records::{Record, op};
use thiserror::Error;

use super::schema::{SCHEMA_VERSION, TOPICS, Topic};

/// The MCAP magic.
pub const MAGIC: [u8; 8] = [0x89, b'M', b'C', b'A', b'P', b'0', b'\r', b'\n'];

/// A chunk claiming more uncompressed bytes than this is refused (ours are 256 KiB).
const MAX_CHUNK: u64 = 256 << 20;

/// Why a recording cannot be read.
#[derive(Debug, Error)]
pub enum ReadError {
    /// The file cannot be opened.
    #[error("{path}: cannot open")]
    Open {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: io::Error,
    },
    /// Reading failed.
    #[error("{path}: byte {offset}: read failed")]
    Io {
        /// The file.
        path: PathBuf,
        /// Where.
        offset: u64,
        /// The OS error.
        #[source]
        source: io::Error,
    },
    /// Nothing in it.
    #[error("{path}: byte 0: empty file (0 bytes), not an MCAP recording")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// It does not start like an MCAP file.
    #[error("{path}: byte 0: not an MCAP file (it starts with {found})")]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// Its first bytes, in hex.
        found: String,
    },
    /// MCAP-like, but not the magic this reader knows.
    #[error("{path}: byte 0: wrong magic {found} (MCAP version 0 is 89 4D 43 41 50 30 0D 0A)")]
    Magic {
        /// The file.
        path: PathBuf,
        /// The magic found, in hex.
        found: String,
    },
    /// The file ends inside the magic or the header record.
    #[error("{path}: byte {offset}: truncated {what}: the file ends at byte {len}")]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Where the cut-off part starts.
        offset: u64,
        /// What is cut off.
        what: &'static str,
        /// The file's length.
        len: u64,
    },
    /// The first record is not the header.
    #[error("{path}: byte {offset}: expected the MCAP header record, found opcode {opcode:#04x}")]
    NoHeader {
        /// The file.
        path: PathBuf,
        /// Where.
        offset: u64,
        /// What was there.
        opcode: u8,
    },
    /// A record does not parse.
    #[error("{path}: byte {offset}: malformed {what} record")]
    Record {
        /// The file.
        path: PathBuf,
        /// The record's offset.
        offset: u64,
        /// Its kind.
        what: &'static str,
        /// The parser's error.
        #[source]
        source: mcap::McapError,
    },
    /// A chunk is damaged in a way a crash does not explain.
    #[error("{path}: byte {offset}: bad chunk: {why}")]
    Chunk {
        /// The file.
        path: PathBuf,
        /// The chunk's offset.
        offset: u64,
        /// What is wrong.
        why: String,
    },
    /// A chunk's content does not match its CRC.
    #[error(
        "{path}: byte {offset}: chunk CRC mismatch (stored {saved:08x}, computed {calculated:08x}): the file is damaged"
    )]
    Crc {
        /// The file.
        path: PathBuf,
        /// The chunk's offset.
        offset: u64,
        /// CRC in the file.
        saved: u32,
        /// CRC of the content.
        calculated: u32,
    },
    /// A schema that is not forcegate's.
    #[error(
        "{path}: byte {offset}: unknown schema {name:?} (encoding {encoding:?}): not a forcegate recording"
    )]
    UnknownSchema {
        /// The file.
        path: PathBuf,
        /// The record's (or its chunk's) offset.
        offset: u64,
        /// Schema name.
        name: String,
        /// Schema encoding.
        encoding: String,
    },
    /// A message on a channel never declared.
    #[error("{path}: byte {offset}: message on undeclared channel {channel}")]
    UnknownChannel {
        /// The file.
        path: PathBuf,
        /// The record's (or its chunk's) offset.
        offset: u64,
        /// The channel id.
        channel: u16,
    },
    /// The footer is followed by something other than the closing magic.
    #[error(
        "{path}: byte {offset}: after the footer: expected the closing magic (8 bytes), found {found}: the file is damaged"
    )]
    ClosingMagic {
        /// The file.
        path: PathBuf,
        /// Where the closing magic should be.
        offset: u64,
        /// What is there (byte count and the first bytes in hex).
        found: String,
    },
    /// A message that does not decode as its topic's JSON.
    #[error("{path}: byte {offset}: {topic} message does not match its schema")]
    Message {
        /// The file.
        path: PathBuf,
        /// The record's (or its chunk's) offset.
        offset: u64,
        /// The topic.
        topic: &'static str,
        /// The decoder's error.
        #[source]
        source: serde_json::Error,
    },
}

/// One message handed to a [`Visitor`].
#[derive(Debug, Clone, Copy)]
pub struct Message<'a> {
    /// Its topic.
    pub topic: Topic,
    /// MCAP log_time, Unix ns.
    pub log_time: u64,
    /// MCAP publish_time, Unix ns.
    pub publish_time: u64,
    /// The JSON.
    pub data: &'a [u8],
}

/// What the reader hands messages to.
pub trait Visitor {
    /// One message; a decoding error is reported with the record's offset.
    fn message(&mut self, msg: &Message<'_>) -> Result<(), serde_json::Error>;
}

/// What the end of a file that was not closed cleanly cuts off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Cut {
    /// A record: its opcode, length or body runs past the end of the file.
    Record,
    /// The file ends after a whole record, where the next one would start.
    BetweenRecords,
    /// The footer is whole, the closing magic after it is not.
    ClosingMagic,
}

/// What reading a file found.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct FileInfo {
    /// The file's structure: how much of it was read, and where it is cut.
    pub file: FileHealth,
    /// Messages read, per topic.
    pub messages: BTreeMap<String, u64>,
    /// MCAP metadata records (`forcegate`, `config`, `controller`, `preflight`, `recorder`).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// The writer's library string.
    pub library: String,
    /// What was skipped and why (newer schema versions, unknown forcegate topics).
    pub warnings: Vec<String>,
}

/// A recorded file's structure, as the reader found it (`report` lists one per file).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct FileHealth {
    /// The file.
    pub path: PathBuf,
    /// Its size, bytes.
    pub bytes: u64,
    /// Closed cleanly (summary, footer and closing magic present).
    pub complete: bool,
    /// The data section ended cleanly (only the summary or footer is cut, if anything).
    pub data_complete: bool,
    /// Bytes read up to the last complete record.
    pub recovered_bytes: u64,
    /// Where the file is cut (a crash, or a partial copy), if it is: the first
    /// record (or the closing magic) cut off, or the file's length when it
    /// ends between records.
    pub incomplete_at: Option<u64>,
    /// What the cut falls in, if the file is cut.
    pub cut: Option<Cut>,
    /// Chunks read.
    pub chunks: u64,
    /// Messages read, all topics.
    pub messages: u64,
}

impl FileHealth {
    /// One line on what was recovered from a file cut short (`None` when it is complete).
    pub fn recovery_note(&self) -> Option<String> {
        if self.complete {
            return None;
        }
        let at = self.incomplete_at.unwrap_or(self.recovered_bytes);
        let what = if self.data_complete {
            "truncated in its summary or footer (all data records are whole)"
        } else {
            "no summary (the writer did not finish: crash or power loss)"
        };
        let cut = match self.cut {
            Some(Cut::ClosingMagic) => format!("the closing magic at byte {at} is incomplete"),
            Some(Cut::BetweenRecords) => {
                format!("the file ends at byte {at}, where the next record would start")
            }
            Some(Cut::Record) | None => format!("the record at byte {at} is incomplete"),
        };
        Some(format!(
            "{}: {what}; recovered {} messages in {} chunks, {} of {} bytes; {cut}",
            self.path.display(),
            self.messages,
            self.chunks,
            self.recovered_bytes,
            self.bytes
        ))
    }

    /// A few words for the file's state: `complete` or what was recovered.
    pub fn state(&self) -> String {
        if self.complete {
            "complete".into()
        } else if self.data_complete {
            "truncated after the data: all messages recovered".into()
        } else {
            format!(
                "truncated: recovered {} of {} bytes, no summary",
                self.recovered_bytes, self.bytes
            )
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum Schema {
    Known(Topic),
    /// A forcegate schema this version does not know (a newer writer).
    Newer,
}

#[derive(Debug, Clone, Copy)]
enum Channel {
    Known(Topic),
    Skipped,
}

struct Walker<'v, V: Visitor> {
    path: PathBuf,
    info: FileInfo,
    schemas: BTreeMap<u16, Schema>,
    channels: BTreeMap<u16, Channel>,
    visitor: &'v mut V,
}

fn hex(b: &[u8]) -> String {
    b.iter()
        .map(|x| format!("{x:02X}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn topic_by_schema(name: &str) -> Option<Topic> {
    TOPICS.iter().copied().find(|t| t.schema == name)
}

/// Reads `path`, handing every message of a known topic to `visitor`.
pub fn read_file(path: &Path, visitor: &mut impl Visitor) -> Result<FileInfo, ReadError> {
    let open = |source| ReadError::Open {
        path: path.to_path_buf(),
        source,
    };
    let file = File::open(path).map_err(open)?;
    let len = file.metadata().map_err(open)?.len();
    let mut walker = Walker {
        path: path.to_path_buf(),
        info: FileInfo {
            file: FileHealth {
                path: path.to_path_buf(),
                bytes: len,
                ..FileHealth::default()
            },
            ..FileInfo::default()
        },
        schemas: BTreeMap::new(),
        channels: BTreeMap::new(),
        visitor,
    };
    walker.walk(&mut BufReader::with_capacity(1 << 16, file), len)?;
    Ok(walker.info)
}

impl<V: Visitor> Walker<'_, V> {
    fn io(&self, offset: u64) -> impl FnOnce(io::Error) -> ReadError + '_ {
        move |source| ReadError::Io {
            path: self.path.clone(),
            offset,
            source,
        }
    }

    fn walk(&mut self, r: &mut BufReader<File>, len: u64) -> Result<(), ReadError> {
        let path = self.path.clone();
        if len == 0 {
            return Err(ReadError::Empty { path });
        }
        let mut magic = [0u8; 8];
        let n = usize::try_from(len.min(8)).unwrap_or(8);
        let head = magic.get_mut(..n).unwrap_or_default();
        r.read_exact(head).map_err(self.io(0))?;
        let head = magic.get(..n).unwrap_or_default();
        if head.get(..5.min(n)) != MAGIC.get(..5.min(n)) {
            return Err(ReadError::NotMcap {
                path,
                found: hex(head),
            });
        }
        if n < 8 {
            return Err(ReadError::Truncated {
                path,
                offset: 0,
                what: "magic",
                len,
            });
        }
        if magic != MAGIC {
            return Err(ReadError::Magic {
                path,
                found: hex(&magic),
            });
        }
        // The file ends before its first record (the header) is whole.
        let no_header = |offset| ReadError::Truncated {
            path: path.clone(),
            offset,
            what: "header record",
            len,
        };
        let mut offset = 8u64;
        let mut first = true;
        self.info.file.recovered_bytes = offset;
        loop {
            let left = len - offset;
            if left < 9 {
                if first {
                    return Err(no_header(offset));
                }
                // A cut between records (left == 0) or inside the next
                // record's opcode and length; after the data section this is
                // inside the summary or the footer.
                let cut = if left == 0 {
                    Cut::BetweenRecords
                } else {
                    Cut::Record
                };
                self.cut_at(offset, cut);
                break;
            }
            let mut opl = [0u8; 9];
            r.read_exact(&mut opl).map_err(self.io(offset))?;
            let [opcode, l0, l1, l2, l3, l4, l5, l6, l7] = opl;
            let body_len = u64::from_le_bytes([l0, l1, l2, l3, l4, l5, l6, l7]);
            if body_len > left - 9 {
                if first {
                    return Err(no_header(offset));
                }
                self.cut_at(offset, Cut::Record);
                break;
            }
            if first && opcode != op::HEADER {
                return Err(ReadError::NoHeader {
                    path,
                    offset,
                    opcode,
                });
            }
            let next = offset + 9 + body_len;
            let wanted = matches!(
                opcode,
                op::HEADER | op::SCHEMA | op::CHANNEL | op::MESSAGE | op::CHUNK | op::METADATA
            ) && !self.info.file.data_complete;
            if wanted {
                let size = usize::try_from(body_len).map_err(|_| ReadError::Chunk {
                    path: path.clone(),
                    offset,
                    why: format!("record of {body_len} bytes is too large"),
                })?;
                let mut body = vec![0u8; size];
                r.read_exact(&mut body).map_err(self.io(offset))?;
                self.record(opcode, &body, offset)?;
            } else {
                let skip = i64::try_from(body_len).unwrap_or(i64::MAX);
                r.seek_relative(skip).map_err(self.io(offset))?;
            }
            first = false;
            offset = next;
            self.info.file.recovered_bytes = offset;
            match opcode {
                op::DATA_END => self.info.file.data_complete = true,
                op::FOOTER => return self.closing_magic(r, offset, len),
                _ => {}
            }
        }
        Ok(())
    }

    /// The end of the file cuts off what starts at `offset`.
    fn cut_at(&mut self, offset: u64, cut: Cut) {
        self.info.file.incomplete_at = Some(offset);
        self.info.file.cut = Some(cut);
    }

    /// After the footer (ending at `offset`) only the closing magic may follow.
    fn closing_magic(
        &mut self,
        r: &mut BufReader<File>,
        offset: u64,
        len: u64,
    ) -> Result<(), ReadError> {
        let left = len - offset;
        let mut rest = [0u8; 16];
        let n = usize::try_from(left.min(16)).unwrap_or(16);
        let rest = rest.get_mut(..n).unwrap_or_default();
        r.read_exact(rest).map_err(self.io(offset))?;
        if left == 8 && *rest == MAGIC {
            self.info.file.complete = true;
            self.info.file.recovered_bytes = len;
            return Ok(());
        }
        if left < 8 && MAGIC.starts_with(rest) {
            self.cut_at(offset, Cut::ClosingMagic);
            return Ok(());
        }
        Err(ReadError::ClosingMagic {
            path: self.path.clone(),
            offset,
            found: format!(
                "{left} bytes{}{}",
                if left > 0 { " " } else { "" },
                hex(rest) + if left > 16 { " …" } else { "" }
            ),
        })
    }

    fn parse<'a>(
        &self,
        opcode: u8,
        body: &'a [u8],
        offset: u64,
        what: &'static str,
    ) -> Result<Record<'a>, ReadError> {
        mcap::parse_record(opcode, body).map_err(|source| ReadError::Record {
            path: self.path.clone(),
            offset,
            what,
            source,
        })
    }

    fn record(&mut self, opcode: u8, body: &[u8], offset: u64) -> Result<(), ReadError> {
        match opcode {
            op::HEADER => {
                if let Record::Header(h) = self.parse(opcode, body, offset, "header")? {
                    self.info.library = h.library;
                }
            }
            op::METADATA => {
                if let Record::Metadata(m) = self.parse(opcode, body, offset, "metadata")? {
                    self.info.metadata.insert(m.name, m.metadata);
                }
            }
            op::CHUNK => self.chunk(body, offset)?,
            _ => {
                let mut one = Vec::new();
                self.inner(opcode, Cow::Borrowed(body), offset, &mut one)?;
                self.dispatch(one, offset)?;
            }
        }
        Ok(())
    }

    /// A schema, channel or message record (outside a chunk or inside one);
    /// messages are collected for [`dispatch`](Self::dispatch).
    fn inner(
        &mut self,
        opcode: u8,
        body: Cow<'_, [u8]>,
        offset: u64,
        out: &mut Vec<(Topic, u64, u64, Vec<u8>)>,
    ) -> Result<(), ReadError> {
        match opcode {
            op::SCHEMA => {
                let Record::Schema { header, .. } = self.parse(opcode, &body, offset, "schema")?
                else {
                    return Ok(());
                };
                let schema = match topic_by_schema(&header.name) {
                    Some(t) if header.encoding == "jsonschema" => Schema::Known(t),
                    None if header.name.starts_with("forcegate.")
                        && header.encoding == "jsonschema" =>
                    {
                        self.info.warnings.push(format!(
                            "schema {} is not known to this forcegate (a newer recording?): its messages are skipped",
                            header.name
                        ));
                        Schema::Newer
                    }
                    _ => {
                        return Err(ReadError::UnknownSchema {
                            path: self.path.clone(),
                            offset,
                            name: header.name,
                            encoding: header.encoding,
                        });
                    }
                };
                self.schemas.insert(header.id, schema);
            }
            op::CHANNEL => {
                let Record::Channel(c) = self.parse(opcode, &body, offset, "channel")? else {
                    return Ok(());
                };
                let channel = match self.schemas.get(&c.schema_id) {
                    Some(Schema::Known(t))
                        if t.topic == c.topic && c.message_encoding == "json" =>
                    {
                        let version = c
                            .metadata
                            .get("schema_version")
                            .and_then(|v| v.parse::<u32>().ok())
                            .unwrap_or(SCHEMA_VERSION);
                        if version > SCHEMA_VERSION {
                            self.info.warnings.push(format!(
                                "{} was recorded with schema version {version} (this forcegate reads {SCHEMA_VERSION}): only the fields it knows are read",
                                c.topic
                            ));
                        }
                        Channel::Known(*t)
                    }
                    Some(Schema::Newer) => Channel::Skipped,
                    Some(Schema::Known(t)) => {
                        return Err(ReadError::Chunk {
                            path: self.path.clone(),
                            offset,
                            why: format!(
                                "channel {} ({}, {}) does not fit schema {}",
                                c.id, c.topic, c.message_encoding, t.schema
                            ),
                        });
                    }
                    None => {
                        return Err(ReadError::Chunk {
                            path: self.path.clone(),
                            offset,
                            why: format!(
                                "channel {} ({}) names schema {}, which was never declared",
                                c.id, c.topic, c.schema_id
                            ),
                        });
                    }
                };
                self.channels.insert(c.id, channel);
            }
            op::MESSAGE => {
                let Record::Message { header, data } =
                    self.parse(opcode, &body, offset, "message")?
                else {
                    return Ok(());
                };
                match self.channels.get(&header.channel_id) {
                    Some(Channel::Known(t)) => {
                        out.push((*t, header.log_time, header.publish_time, data.into_owned()))
                    }
                    Some(Channel::Skipped) => {}
                    None => {
                        return Err(ReadError::UnknownChannel {
                            path: self.path.clone(),
                            offset,
                            channel: header.channel_id,
                        });
                    }
                }
            }
            // Anything else inside a chunk is not for us (and not parsed).
            _ => {}
        }
        Ok(())
    }

    fn chunk(&mut self, body: &[u8], offset: u64) -> Result<(), ReadError> {
        let Record::Chunk { header, data } = self.parse(op::CHUNK, body, offset, "chunk")? else {
            return Ok(());
        };
        let path = self.path.clone();
        let bad = |why: String| ReadError::Chunk {
            path: path.clone(),
            offset,
            why,
        };
        if header.uncompressed_size > MAX_CHUNK {
            return Err(bad(format!(
                "claims {} bytes uncompressed (more than {MAX_CHUNK})",
                header.uncompressed_size
            )));
        }
        let size = usize::try_from(header.uncompressed_size).unwrap_or(usize::MAX);
        let content: Cow<'_, [u8]> = match header.compression.as_str() {
            "" => data,
            "zstd" => Cow::Owned(
                zstd::bulk::decompress(&data, size)
                    .map_err(|e| bad(format!("zstd data does not decompress ({e})")))?,
            ),
            other => return Err(bad(format!("unsupported compression {other:?}"))),
        };
        if content.len() as u64 != header.uncompressed_size {
            return Err(bad(format!(
                "{} bytes uncompressed, the header says {}",
                content.len(),
                header.uncompressed_size
            )));
        }
        if header.uncompressed_crc != 0 {
            let calculated = crc32fast::hash(&content);
            if calculated != header.uncompressed_crc {
                return Err(ReadError::Crc {
                    path: self.path.clone(),
                    offset,
                    saved: header.uncompressed_crc,
                    calculated,
                });
            }
        }
        let mut messages = Vec::new();
        let mut rest: &[u8] = &content;
        while !rest.is_empty() {
            let (Some(&opcode), Some(len)) = (rest.first(), rest.get(1..9)) else {
                return Err(bad("ends inside a record's opcode and length".into()));
            };
            let mut l = [0u8; 8];
            l.copy_from_slice(len);
            let body_len = usize::try_from(u64::from_le_bytes(l)).unwrap_or(usize::MAX);
            let Some(inner) = 9usize
                .checked_add(body_len)
                .and_then(|end| rest.get(9..end))
            else {
                return Err(bad(format!(
                    "a record of {body_len} bytes runs past the chunk's end"
                )));
            };
            self.inner(opcode, Cow::Borrowed(inner), offset, &mut messages)?;
            rest = rest.get(9 + body_len..).unwrap_or_default();
        }
        self.info.file.chunks += 1;
        self.dispatch(messages, offset)
    }

    fn dispatch(
        &mut self,
        messages: Vec<(Topic, u64, u64, Vec<u8>)>,
        offset: u64,
    ) -> Result<(), ReadError> {
        for (topic, log_time, publish_time, data) in messages {
            let msg = Message {
                topic,
                log_time,
                publish_time,
                data: &data,
            };
            self.visitor
                .message(&msg)
                .map_err(|source| ReadError::Message {
                    path: self.path.clone(),
                    offset,
                    topic: topic.topic,
                    source,
                })?;
            *self
                .info
                .messages
                .entry(topic.topic.to_string())
                .or_default() += 1;
            self.info.file.messages += 1;
        }
        Ok(())
    }
}
