//! A bounded, offset-tracking walk over the records of an MCAP file.
//!
//! The mcap crate's readers report neither the byte offset of a cut nor
//! where a bad record sits, so reading is done here over the mapped file
//! (the mcap crate writes). Every length field is checked against the bytes
//! actually present before anything is sliced or allocated, and chunk
//! decompression grows its buffer only as real output arrives (capped at
//! [`MAX_CHUNK_BYTES`]), so a corrupt size never becomes a giant allocation.

use std::io::Read;
use std::path::Path;

use crate::error::RecordingError;

pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Largest decompressed chunk accepted.
pub const MAX_CHUNK_BYTES: u64 = 512 << 20;

pub mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const STATISTICS: u8 = 0x0B;
    pub const DATA_END: u8 = 0x0F;

    pub fn name(opcode: u8) -> &'static str {
        match opcode {
            HEADER => "header",
            FOOTER => "footer",
            SCHEMA => "schema",
            CHANNEL => "channel",
            MESSAGE => "message",
            CHUNK => "chunk",
            0x07 => "message index",
            0x08 => "chunk index",
            0x09 => "attachment",
            0x0A => "attachment index",
            STATISTICS => "statistics",
            0x0C => "metadata",
            0x0D => "metadata index",
            0x0E => "summary offset",
            DATA_END => "data end",
            _ => "unknown",
        }
    }
}

/// Little-endian field reader over one record body.
pub struct Fields<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Fields<'a> {
    pub fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }
    pub fn bytes(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n)?;
        let out = self.buf.get(self.pos..end)?;
        self.pos = end;
        Some(out)
    }
    pub fn u16(&mut self) -> Option<u16> {
        Some(u16::from_le_bytes(self.bytes(2)?.try_into().ok()?))
    }
    pub fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.bytes(4)?.try_into().ok()?))
    }
    pub fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.bytes(8)?.try_into().ok()?))
    }
    /// A `uint32`-length-prefixed byte string.
    pub fn prefixed(&mut self) -> Option<&'a [u8]> {
        let n = self.u32()? as usize;
        self.bytes(n)
    }
    pub fn string(&mut self) -> Option<String> {
        Some(String::from_utf8_lossy(self.prefixed()?).into_owned())
    }
    pub fn rest(&mut self) -> &'a [u8] {
        let out = &self.buf[self.pos.min(self.buf.len())..];
        self.pos = self.buf.len();
        out
    }
}

#[derive(Debug, Clone)]
pub struct SchemaRecord {
    pub id: u16,
    pub name: String,
    pub encoding: String,
}

#[derive(Debug, Clone)]
pub struct ChannelRecord {
    pub id: u16,
    pub schema_id: u16,
    pub topic: String,
    pub message_encoding: String,
}

#[derive(Debug, Clone, Copy)]
pub struct MessageHeader {
    pub channel_id: u16,
    pub log_time: u64,
}

pub fn parse_schema(body: &[u8]) -> Option<SchemaRecord> {
    let mut f = Fields::new(body);
    Some(SchemaRecord {
        id: f.u16()?,
        name: f.string()?,
        encoding: f.string()?,
    })
}

pub fn parse_channel(body: &[u8]) -> Option<ChannelRecord> {
    let mut f = Fields::new(body);
    Some(ChannelRecord {
        id: f.u16()?,
        schema_id: f.u16()?,
        topic: f.string()?,
        message_encoding: f.string()?,
    })
}

/// Message header and payload.
pub fn parse_message(body: &[u8]) -> Option<(MessageHeader, &[u8])> {
    let mut f = Fields::new(body);
    let channel_id = f.u16()?;
    let _sequence = f.u32()?;
    let log_time = f.u64()?;
    let _publish_time = f.u64()?;
    Some((
        MessageHeader {
            channel_id,
            log_time,
        },
        f.rest(),
    ))
}

#[derive(Debug, Clone, Default)]
pub struct StatisticsRecord {
    pub message_count: u64,
    pub message_start_time: u64,
    pub message_end_time: u64,
    pub channel_message_counts: Vec<(u16, u64)>,
}

pub fn parse_statistics(body: &[u8]) -> Option<StatisticsRecord> {
    let mut f = Fields::new(body);
    let message_count = f.u64()?;
    let _schemas = f.u16()?;
    let _channels = f.u32()?;
    let _attachments = f.u32()?;
    let _metadata = f.u32()?;
    let _chunks = f.u32()?;
    let message_start_time = f.u64()?;
    let message_end_time = f.u64()?;
    let mut map = Fields::new(f.prefixed()?);
    let mut channel_message_counts = Vec::new();
    while let (Some(id), Some(n)) = (map.u16(), map.u64()) {
        channel_message_counts.push((id, n));
    }
    Some(StatisticsRecord {
        message_count,
        message_start_time,
        message_end_time,
        channel_message_counts,
    })
}

/// One record handed out by [`RecordWalker`].
pub struct Record<'a> {
    pub opcode: u8,
    pub body: &'a [u8],
    /// File offset of the record, or of the chunk holding it.
    pub offset: u64,
    /// Offset within the decompressed chunk records, when in a chunk.
    pub offset_in_chunk: Option<u64>,
}

impl Record<'_> {
    pub fn place(&self) -> String {
        match self.offset_in_chunk {
            Some(inner) => format!(
                "chunk at byte offset {}, record at offset {inner} of its records",
                self.offset
            ),
            None => format!("byte offset {}", self.offset),
        }
    }
}

enum ChunkBytes {
    /// Uncompressed chunk: records are read straight from the file.
    Mapped { start: usize, end: usize },
    /// Decompressed into `RecordWalker::chunk_buf`.
    Owned,
}

struct ChunkCursor {
    file_offset: u64,
    bytes: ChunkBytes,
    pos: usize,
}

enum Step {
    End,
    Record {
        opcode: u8,
        start: usize,
        end: usize,
    },
    Short {
        opcode: Option<u8>,
        needed: u64,
        available: u64,
    },
}

/// Locates the record at `pos` of `buf` without trusting its length.
fn step_at(buf: &[u8], pos: usize) -> Step {
    let available = (buf.len() - pos.min(buf.len())) as u64;
    if available == 0 {
        return Step::End;
    }
    if available < 9 {
        return Step::Short {
            opcode: Some(buf[pos]),
            needed: 9,
            available,
        };
    }
    let opcode = buf[pos];
    let len = u64::from_le_bytes(buf[pos + 1..pos + 9].try_into().unwrap_or([0xff; 8]));
    if len > available - 9 {
        return Step::Short {
            opcode: Some(opcode),
            needed: len.saturating_add(9),
            available,
        };
    }
    let start = pos + 9;
    Step::Record {
        opcode,
        start,
        end: start + len as usize,
    }
}

/// Walks the data section of an MCAP file, flattening chunks, up to its end.
pub struct RecordWalker {
    pos: usize,
    chunk: Option<ChunkCursor>,
    chunk_buf: Vec<u8>,
    started: bool,
    done: bool,
}

impl Default for RecordWalker {
    fn default() -> Self {
        Self::new()
    }
}

impl RecordWalker {
    pub fn new() -> Self {
        Self {
            pos: 0,
            chunk: None,
            chunk_buf: Vec::new(),
            started: false,
            done: false,
        }
    }

    /// Whether the walk has ended (end of data or a fatal error).
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// File offset reached so far.
    pub fn offset(&self) -> u64 {
        self.pos as u64
    }

    /// File offset before which the walk reads nothing again: the chunk
    /// being handed out (an uncompressed one is read in place), else
    /// [`offset`](Self::offset).
    pub fn consumed(&self) -> u64 {
        self.chunk
            .as_ref()
            .map_or(self.pos as u64, |c| c.file_offset)
    }

    fn finish_with(&mut self, e: RecordingError) -> Option<Result<Record<'_>, RecordingError>> {
        self.done = true;
        self.chunk = None;
        Some(Err(e))
    }

    /// The next data-section record (top level or in a chunk). After a
    /// truncation or a broken top-level record iteration ends; a bad chunk is
    /// reported and skipped.
    pub fn next<'a>(
        &'a mut self,
        data: &'a [u8],
        path: &Path,
    ) -> Option<Result<Record<'a>, RecordingError>> {
        if self.done {
            return None;
        }
        if !self.started {
            self.started = true;
            if data.len() < MAGIC.len() || &data[..MAGIC.len()] != MAGIC {
                let is_prefix = data.len() < MAGIC.len() && MAGIC.starts_with(data);
                let e = if is_prefix && !data.is_empty() {
                    RecordingError::Truncated {
                        path: path.to_path_buf(),
                        offset: data.len() as u64,
                        problem: "file ends inside the start magic".into(),
                    }
                } else {
                    RecordingError::NotMcap {
                        path: path.to_path_buf(),
                        problem: if data.is_empty() {
                            "file is empty".into()
                        } else {
                            "does not start with the MCAP magic".into()
                        },
                    }
                };
                return self.finish_with(e);
            }
            self.pos = MAGIC.len();
        }
        loop {
            // Inside a chunk: hand out its records one by one.
            if let Some(chunk) = &mut self.chunk {
                let buf: &[u8] = match chunk.bytes {
                    ChunkBytes::Mapped { start, end } => &data[start..end],
                    ChunkBytes::Owned => &self.chunk_buf,
                };
                match step_at(buf, chunk.pos) {
                    Step::End => {
                        self.chunk = None;
                    }
                    Step::Record { opcode, start, end } => {
                        let inner = chunk.pos as u64;
                        chunk.pos = end;
                        let file_offset = chunk.file_offset;
                        let buf: &'a [u8] = match chunk.bytes {
                            ChunkBytes::Mapped { start, end } => &data[start..end],
                            ChunkBytes::Owned => &self.chunk_buf,
                        };
                        return Some(Ok(Record {
                            opcode,
                            body: &buf[start..end],
                            offset: file_offset,
                            offset_in_chunk: Some(inner),
                        }));
                    }
                    Step::Short {
                        opcode,
                        needed,
                        available,
                    } => {
                        let e = RecordingError::Corrupt {
                            path: path.to_path_buf(),
                            offset: chunk.file_offset,
                            problem: format!(
                                "chunk record at offset {} of its records ({}) needs {needed} bytes, the chunk has {available} left",
                                chunk.pos,
                                opcode.map(op::name).unwrap_or("?")
                            ),
                        };
                        // Skip the rest of this chunk; the file goes on after it.
                        self.chunk = None;
                        return Some(Err(e));
                    }
                }
                continue;
            }
            let record_offset = self.pos as u64;
            match step_at(data, self.pos) {
                Step::End => {
                    let e = RecordingError::Truncated {
                        path: path.to_path_buf(),
                        offset: record_offset,
                        problem: "file ends without a data end record and footer".into(),
                    };
                    return self.finish_with(e);
                }
                Step::Short {
                    opcode,
                    needed,
                    available,
                } => {
                    let e = RecordingError::Truncated {
                        path: path.to_path_buf(),
                        offset: record_offset,
                        problem: format!(
                            "{} record needs {needed} bytes, only {available} left in the file",
                            opcode.map(op::name).unwrap_or("?")
                        ),
                    };
                    return self.finish_with(e);
                }
                Step::Record { opcode, start, end } => {
                    self.pos = end;
                    match opcode {
                        op::CHUNK => {
                            if let Err(problem) = self.open_chunk(data, start, end, record_offset) {
                                return Some(Err(RecordingError::Corrupt {
                                    path: path.to_path_buf(),
                                    offset: record_offset,
                                    problem,
                                }));
                            }
                        }
                        op::DATA_END | op::FOOTER => {
                            self.done = true;
                            // The summary follows; the file must still end with footer + magic.
                            if !data.ends_with(MAGIC) || data.len() < MAGIC.len() * 2 + 29 {
                                return Some(Err(RecordingError::Truncated {
                                    path: path.to_path_buf(),
                                    offset: data.len() as u64,
                                    problem: "summary section cut: no footer and end magic".into(),
                                }));
                            }
                            return None;
                        }
                        _ => {
                            return Some(Ok(Record {
                                opcode,
                                body: &data[start..end],
                                offset: record_offset,
                                offset_in_chunk: None,
                            }));
                        }
                    }
                }
            }
        }
    }

    fn open_chunk(
        &mut self,
        data: &[u8],
        start: usize,
        end: usize,
        file_offset: u64,
    ) -> Result<(), String> {
        let mut f = Fields::new(&data[start..end]);
        let short = || "chunk header is cut short".to_string();
        let _start_time = f.u64().ok_or_else(short)?;
        let _end_time = f.u64().ok_or_else(short)?;
        let uncompressed_size = f.u64().ok_or_else(short)?;
        let uncompressed_crc = f.u32().ok_or_else(short)?;
        let compression = f.prefixed().ok_or_else(short)?;
        let compressed_size = f.u64().ok_or_else(short)?;
        let records_start = start + f.pos;
        let available = (end - records_start) as u64;
        if compressed_size > available {
            return Err(format!(
                "chunk claims {compressed_size} compressed bytes, the record holds {available}"
            ));
        }
        let records_end = records_start + compressed_size as usize;
        let compressed = &data[records_start..records_end];
        let bytes = match compression {
            b"" => {
                if uncompressed_size != compressed_size {
                    return Err(format!(
                        "uncompressed chunk has {compressed_size} bytes but claims {uncompressed_size}"
                    ));
                }
                if uncompressed_crc != 0 && crc32fast::hash(compressed) != uncompressed_crc {
                    return Err("chunk CRC does not match its records".into());
                }
                ChunkBytes::Mapped {
                    start: records_start,
                    end: records_end,
                }
            }
            b"zstd" | b"lz4" => {
                if uncompressed_size > MAX_CHUNK_BYTES {
                    return Err(format!(
                        "chunk claims {uncompressed_size} bytes uncompressed, over the {MAX_CHUNK_BYTES}-byte limit"
                    ));
                }
                self.chunk_buf.clear();
                // Reserve what the data can plausibly give; grow only as it comes.
                let plausible = uncompressed_size
                    .min(compressed_size.saturating_mul(64))
                    .min(64 << 20);
                self.chunk_buf.reserve(plausible as usize);
                let limit = uncompressed_size + 1;
                let result = if compression == b"zstd" {
                    zstd::stream::read::Decoder::with_buffer(compressed)
                        .and_then(|d| d.take(limit).read_to_end(&mut self.chunk_buf))
                } else {
                    lz4::Decoder::new(compressed)
                        .and_then(|d| d.take(limit).read_to_end(&mut self.chunk_buf))
                };
                result.map_err(|e| {
                    format!(
                        "cannot decompress {} chunk: {e}",
                        String::from_utf8_lossy(compression)
                    )
                })?;
                if self.chunk_buf.len() as u64 != uncompressed_size {
                    return Err(format!(
                        "chunk decompresses to {} bytes, its header says {uncompressed_size}",
                        self.chunk_buf.len()
                    ));
                }
                if uncompressed_crc != 0 && crc32fast::hash(&self.chunk_buf) != uncompressed_crc {
                    return Err("chunk CRC does not match its decompressed records".into());
                }
                ChunkBytes::Owned
            }
            other => {
                return Err(format!(
                    "unsupported chunk compression `{}`",
                    String::from_utf8_lossy(other)
                ));
            }
        };
        self.chunk = Some(ChunkCursor {
            file_offset,
            bytes,
            pos: 0,
        });
        Ok(())
    }
}

/// The summary section's records (statistics, schemas, channels), if the
/// file has an intact footer pointing at one.
pub fn summary_section(
    data: &[u8],
) -> Option<(Vec<SchemaRecord>, Vec<ChannelRecord>, StatisticsRecord)> {
    let min = MAGIC.len() * 2 + 9 + 20;
    if data.len() < min || !data.ends_with(MAGIC) || !data.starts_with(MAGIC) {
        return None;
    }
    let footer_start = data.len() - MAGIC.len() - 29;
    if data[footer_start] != op::FOOTER {
        return None;
    }
    let mut f = Fields::new(&data[footer_start + 9..]);
    let summary_start = f.u64()? as usize;
    if summary_start == 0 || summary_start >= footer_start || summary_start < MAGIC.len() {
        return None;
    }
    let section = &data[..footer_start];
    let (mut schemas, mut channels, mut stats) = (Vec::new(), Vec::new(), None);
    let mut pos = summary_start;
    loop {
        match step_at(section, pos) {
            Step::End => break,
            Step::Short { .. } => return None,
            Step::Record { opcode, start, end } => {
                let body = &section[start..end];
                match opcode {
                    op::SCHEMA => schemas.push(parse_schema(body)?),
                    op::CHANNEL => channels.push(parse_channel(body)?),
                    op::STATISTICS => stats = Some(parse_statistics(body)?),
                    _ => {}
                }
                pos = end;
            }
        }
    }
    Some((schemas, channels, stats?))
}
