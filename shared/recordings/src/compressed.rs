//! rosbag2's compressed bags (`compression_format: zstd` in
//! `metadata.yaml`), read in bounded memory:
//!
//! * `compression_mode: file`: each file of the bag (`x_0.mcap.zstd`,
//!   `x_0.db3.zstd`) is one zstd stream of the whole storage file. It is
//!   decompressed, streaming, to a temporary file (in the temporary
//!   directory: `TMPDIR`) when the reader reaches it, read as an uncompressed
//!   file of its storage, and deleted when the reader moves on. Memory stays
//!   that of an uncompressed file's reading; disk needs room for one
//!   decompressed file at a time. As `rosbags` and rosbag2 itself do.
//! * `compression_mode: message`: each message's serialized data is one zstd
//!   frame. The messages the reader decodes (scans, poses, transforms) are
//!   decompressed one at a time into one reused buffer; the others are
//!   skipped as they are.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use crate::error::RecordingError;
use crate::mcap_io::reader::Kind;
use crate::source::{Message, MessageSource, SourceError};

/// A message decompressed larger than this is refused (a LaserScan of 100k
/// beams is 800 KB): a forged frame header cannot make the reader allocate
/// gigabytes.
pub(crate) const MAX_MESSAGE_BYTES: u64 = 64 << 20;

/// Decompresses the zstd stream of `compressed` to a new temporary file:
/// the file, and the error that cut the stream short (the bytes before it
/// are in the file, so what they hold can still be read).
pub(crate) fn decompress_to_temp(
    compressed: &Path,
) -> Result<(tempfile::NamedTempFile, Option<RecordingError>), RecordingError> {
    let input = std::fs::File::open(compressed).map_err(|e| RecordingError::io(compressed, e))?;
    let mut temp = tempfile::Builder::new()
        .prefix("lintel-bag-")
        .tempfile()
        .map_err(|e| RecordingError::io(std::env::temp_dir(), e))?;
    let mut decoder = zstd::stream::read::Decoder::new(std::io::BufReader::new(input))
        .map_err(|e| RecordingError::io(compressed, e))?;
    let mut out = std::io::BufWriter::with_capacity(1 << 20, temp.as_file_mut());
    let mut buf = vec![0u8; 1 << 20];
    let mut written: u64 = 0;
    let mut cut = None;
    loop {
        match decoder.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => {
                out.write_all(&buf[..n])
                    .map_err(|e| RecordingError::io(std::env::temp_dir(), e))?;
                written += n as u64;
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => {
                cut = Some(RecordingError::Decompress {
                    path: compressed.to_path_buf(),
                    decompressed: written,
                    problem: if e.kind() == std::io::ErrorKind::UnexpectedEof {
                        "the zstd stream ends early (a truncated file)".into()
                    } else {
                        e.to_string()
                    },
                });
                break;
            }
        }
    }
    out.flush()
        .map_err(|e| RecordingError::io(std::env::temp_dir(), e))?;
    drop(out);
    if written == 0 {
        if let Some(e) = cut {
            // Nothing to read: the file is not zstd at all, or cut in its header.
            return Err(e);
        }
    }
    Ok((temp, cut))
}

/// How a decompressed file is opened as its storage: the temporary file to
/// read, and the name errors give (the compressed file).
pub(crate) type OpenStorage =
    dyn Fn(&Path, &Path) -> Result<Box<dyn MessageSource>, RecordingError>;

/// The messages of one whole-file-compressed bag file, decompressed when
/// first needed (`eager`: at once, so a file that is not zstd, or not of its
/// storage, fails at open).
pub(crate) struct ZstdFileMessages {
    compressed: PathBuf,
    open_storage: Box<OpenStorage>,
    state: FileState,
}

enum FileState {
    NotYet,
    Open {
        inner: Box<dyn MessageSource>,
        /// Kept alive (and deleted on drop) while `inner` reads it.
        _temp: tempfile::NamedTempFile,
        /// The error that cut the zstd stream, given once `inner` ends.
        cut: Option<RecordingError>,
    },
    Done,
}

impl ZstdFileMessages {
    pub fn new(
        compressed: &Path,
        open_storage: Box<OpenStorage>,
        eager: bool,
    ) -> Result<Self, RecordingError> {
        let mut s = Self {
            compressed: compressed.to_path_buf(),
            open_storage,
            state: FileState::NotYet,
        };
        if eager {
            s.open()?;
        }
        Ok(s)
    }

    fn open(&mut self) -> Result<(), RecordingError> {
        let (temp, cut) = decompress_to_temp(&self.compressed)?;
        let inner = (self.open_storage)(temp.path(), &self.compressed)?;
        self.state = FileState::Open {
            inner,
            _temp: temp,
            cut,
        };
        Ok(())
    }
}

impl MessageSource for ZstdFileMessages {
    fn advance(&mut self) -> Option<Result<(), SourceError>> {
        if matches!(self.state, FileState::NotYet) {
            if let Err(error) = self.open() {
                self.state = FileState::Done;
                return Some(Err(SourceError { error, fatal: true }));
            }
        }
        let FileState::Open { inner, cut, .. } = &mut self.state else {
            return None;
        };
        match inner.advance() {
            Some(Err(mut e)) if cut.is_some() => {
                // The end of a cut stream reads as a cut file: the cut comes next.
                e.fatal = false;
                Some(Err(e))
            }
            Some(r) => Some(r),
            None => match cut.take() {
                Some(error) => Some(Err(SourceError { error, fatal: true })),
                None => {
                    self.state = FileState::Done;
                    None
                }
            },
        }
    }

    fn current(&self) -> Message<'_> {
        match &self.state {
            FileState::Open { inner, .. } => inner.current(),
            _ => unreachable!("advance moved to a message"),
        }
    }

    fn has_pose_channel(&self) -> bool {
        // A file not yet decompressed is not known: its pose channel, if
        // any, is seen when it is reached.
        match &self.state {
            FileState::Open { inner, .. } => inner.has_pose_channel(),
            _ => false,
        }
    }
}

/// Messages whose data are each a zstd frame (`compression_mode: message`).
pub(crate) struct ZstdMessages {
    inner: Box<dyn MessageSource>,
    decompressor: zstd::bulk::Decompressor<'static>,
    payload: Vec<u8>,
    /// The current message was decompressed into `payload` (else it is
    /// passed as it is: a message the reader skips).
    decompressed: bool,
}

impl ZstdMessages {
    pub fn new(inner: Box<dyn MessageSource>, path: &Path) -> Result<Self, RecordingError> {
        let decompressor =
            zstd::bulk::Decompressor::new().map_err(|e| RecordingError::io(path, e))?;
        Ok(Self {
            inner,
            decompressor,
            payload: Vec::new(),
            decompressed: false,
        })
    }
}

/// Decompresses one zstd frame `data` into `out` (cleared first).
pub(crate) fn decompress_message(
    decompressor: &mut zstd::bulk::Decompressor<'static>,
    data: &[u8],
    out: &mut Vec<u8>,
) -> Result<(), String> {
    out.clear();
    match zstd::zstd_safe::get_frame_content_size(data) {
        Ok(Some(n)) if n > MAX_MESSAGE_BYTES => Err(format!(
            "zstd frame says {n} bytes decompressed, more than the {} MiB a message may have",
            MAX_MESSAGE_BYTES >> 20
        )),
        Ok(Some(n)) => {
            out.reserve(n as usize);
            let got = decompressor
                .decompress_to_buffer(data, out)
                .map_err(|e| format!("zstd: {e}"))?;
            if got as u64 != n {
                return Err(format!(
                    "zstd frame decompressed to {got} bytes, its header says {n}"
                ));
            }
            Ok(())
        }
        // No size in the frame header: streamed, to the limit.
        Ok(None) => {
            let mut d = zstd::stream::read::Decoder::new(data).map_err(|e| format!("zstd: {e}"))?;
            let read = (&mut d)
                .take(MAX_MESSAGE_BYTES + 1)
                .read_to_end(out)
                .map_err(|e| format!("zstd: {e}"))?;
            if read as u64 > MAX_MESSAGE_BYTES {
                return Err(format!(
                    "zstd frame decompresses to more than the {} MiB a message may have",
                    MAX_MESSAGE_BYTES >> 20
                ));
            }
            Ok(())
        }
        Err(_) => Err("not a zstd frame (the bag says its messages are zstd-compressed)".into()),
    }
}

impl MessageSource for ZstdMessages {
    fn advance(&mut self) -> Option<Result<(), SourceError>> {
        self.decompressed = false;
        if let Err(e) = self.inner.advance()? {
            return Some(Err(e));
        }
        let m = self.inner.current();
        if m.channel.kind == Kind::Other {
            return Some(Ok(()));
        }
        match decompress_message(&mut self.decompressor, m.payload, &mut self.payload) {
            Ok(()) => {
                self.decompressed = true;
                Some(Ok(()))
            }
            Err(problem) => Some(Err(SourceError {
                error: RecordingError::Decode {
                    path: m.path.to_path_buf(),
                    topic: m.channel.topic.clone(),
                    message_index: m.index,
                    log_time_ns: m.log_time,
                    problem,
                },
                fatal: false,
            })),
        }
    }

    fn current(&self) -> Message<'_> {
        let m = self.inner.current();
        if self.decompressed {
            Message {
                payload: &self.payload,
                ..m
            }
        } else {
            m
        }
    }

    fn has_pose_channel(&self) -> bool {
        self.inner.has_pose_channel()
    }
}

/// Compresses file `from` whole to `to` as one zstd stream (what rosbag2
/// writes in file mode), streaming; for tests and benches.
pub fn compress_file(from: &Path, to: &Path) -> Result<(), RecordingError> {
    let mut input = std::io::BufReader::new(
        std::fs::File::open(from).map_err(|e| RecordingError::io(from, e))?,
    );
    let output = std::fs::File::create(to).map_err(|e| RecordingError::io(to, e))?;
    let mut encoder = zstd::stream::write::Encoder::new(std::io::BufWriter::new(output), 3)
        .map_err(|e| RecordingError::io(to, e))?;
    std::io::copy(&mut input, &mut encoder).map_err(|e| RecordingError::io(to, e))?;
    encoder
        .finish()
        .and_then(|mut w| w.flush())
        .map_err(|e| RecordingError::io(to, e))?;
    Ok(())
}

/// `data` compressed as one zstd frame (what rosbag2 writes in message mode).
pub fn compress_message(data: &[u8]) -> Vec<u8> {
    zstd::bulk::compress(data, 3).expect("zstd compresses any bytes in memory")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_message_round_trips_and_garbage_is_an_error() {
        let mut d = zstd::bulk::Decompressor::new().unwrap();
        let data: Vec<u8> = (0..5000u32).flat_map(|i| (i % 251).to_le_bytes()).collect();
        let mut out = Vec::new();
        decompress_message(&mut d, &compress_message(&data), &mut out).unwrap();
        assert_eq!(out, data);
        // A frame without its content size (streamed) also reads.
        let mut streamed = Vec::new();
        {
            let mut e = zstd::stream::write::Encoder::new(&mut streamed, 3).unwrap();
            e.include_contentsize(false).unwrap();
            e.write_all(&data).unwrap();
            e.finish().unwrap();
        }
        assert!(matches!(
            zstd::zstd_safe::get_frame_content_size(&streamed),
            Ok(None)
        ));
        decompress_message(&mut d, &streamed, &mut out).unwrap();
        assert_eq!(out, data);
        let e = decompress_message(&mut d, b"plain CDR, not zstd", &mut out).unwrap_err();
        assert!(e.contains("not a zstd frame"), "{e}");
        let c = compress_message(&data);
        let e = decompress_message(&mut d, &c[..c.len() / 2], &mut out).unwrap_err();
        assert!(e.contains("zstd"), "{e}");
    }

    #[test]
    fn a_frame_claiming_a_gigabyte_is_refused_before_allocating() {
        // A frame header with content size 2^30 and no data after it.
        let mut frame = compress_message(&[0u8; 16]);
        let mut d = zstd::bulk::Decompressor::new().unwrap();
        // Rewrite as a single-segment frame of size 2^30: magic, FHD (8-byte
        // size, single segment), size.
        frame.clear();
        frame.extend_from_slice(&0xFD2FB528u32.to_le_bytes());
        frame.push(0b1110_0000);
        frame.extend_from_slice(&(1u64 << 30).to_le_bytes());
        let mut out = Vec::new();
        let e = decompress_message(&mut d, &frame, &mut out).unwrap_err();
        assert!(e.contains("more than the 64 MiB"), "{e}");
        assert!(out.capacity() < 1 << 20);
    }

    #[test]
    fn a_cut_file_decompresses_to_its_prefix_and_says_so() {
        let dir = tempfile::tempdir().unwrap();
        // Compressible, but not to a few bytes: many zstd blocks.
        let mut x = 12345u32;
        let data: Vec<u8> = (0..3_000_000)
            .map(|_| {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                b"abcdefgh"[(x >> 28) as usize % 8]
            })
            .collect();
        let whole = zstd::encode_all(&data[..], 3).unwrap();
        let f = dir.path().join("x_0.mcap.zstd");
        std::fs::write(&f, &whole).unwrap();
        let (temp, cut) = decompress_to_temp(&f).unwrap();
        assert!(cut.is_none());
        assert_eq!(std::fs::read(temp.path()).unwrap(), data);
        std::fs::write(&f, &whole[..whole.len() / 2]).unwrap();
        let (temp, cut) = decompress_to_temp(&f).unwrap();
        let cut = cut.expect("the cut is reported").to_string();
        assert!(
            cut.contains("x_0.mcap.zstd") && cut.contains("truncated"),
            "{cut}"
        );
        let prefix = std::fs::read(temp.path()).unwrap();
        assert!(!prefix.is_empty() && data.starts_with(&prefix));
        std::fs::write(&f, b"not zstd at all").unwrap();
        let e = decompress_to_temp(&f).unwrap_err().to_string();
        assert!(e.contains("x_0.mcap.zstd"), "{e}");
    }
}
