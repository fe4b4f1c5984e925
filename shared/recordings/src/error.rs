//! The one error type of the crate: every variant names the file and the place.

use std::path::PathBuf;

/// Anything that can go wrong reading or writing a recording.
///
/// Every variant carries the file; parse errors add the line (CARMEN) or the
/// byte offset / message index (MCAP) and say what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    // The I/O error is part of the message, not a `source()`, so that
    // anyhow's `{:#}` chain does not print it twice.
    #[error("{}: {error}", path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },

    /// A CARMEN log line that does not parse.
    #[error("{}:{line}: field `{field}`: {problem}", path.display())]
    CarmenLine {
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        field: String,
        problem: String,
    },

    /// The file does not start with the MCAP magic.
    #[error("{}: not an MCAP file ({problem})", path.display())]
    NotMcap { path: PathBuf, problem: String },

    /// The file ends in the middle of a record (or misses its footer).
    /// Scans before `offset` were yielded: the caller completed with data loss.
    #[error("{}: truncated MCAP at byte offset {offset}: {problem}", path.display())]
    Truncated {
        path: PathBuf,
        offset: u64,
        problem: String,
    },

    /// The MCAP structure itself is broken (bad record, bad CRC, bad chunk).
    #[error("{}: corrupt MCAP at byte offset {offset}: {problem}", path.display())]
    Corrupt {
        path: PathBuf,
        offset: u64,
        problem: String,
    },

    /// A channel the reader needs carries another message type.
    #[error("{}: topic `{topic}` has schema `{found}` (encoding `{encoding}`), expected `{expected}`", path.display())]
    WrongSchema {
        path: PathBuf,
        topic: String,
        expected: String,
        found: String,
        encoding: String,
    },

    /// A message payload that does not decode as its schema says.
    #[error("{}: topic `{topic}` message #{message_index} (log time {log_time_ns} ns): cannot decode: {problem}", path.display())]
    Decode {
        path: PathBuf,
        topic: String,
        /// 0-based index of the message among the messages of that topic.
        message_index: u64,
        log_time_ns: u64,
        problem: String,
    },

    /// A message that decodes but cannot be a usable scan or pose.
    #[error("{}: topic `{topic}` message #{message_index} (log time {log_time_ns} ns): {problem}", path.display())]
    InvalidMessage {
        path: PathBuf,
        topic: String,
        message_index: u64,
        log_time_ns: u64,
        problem: String,
    },

    /// The recording has scans but no pose (neither pose nor tf topic).
    #[error("{}: {problem}", path.display())]
    MissingData { path: PathBuf, problem: String },

    /// A sqlite3 bag file (`.db3`) that cannot be read as rosbag2 writes it
    /// (not SQLite, no `topics` or `messages` table, a read that fails).
    #[error("{}: sqlite3 bag: {problem}", path.display())]
    Sqlite { path: PathBuf, problem: String },

    /// A sqlite3 bag file damaged part way (truncated, a corrupt page, a
    /// row that is not a message): the messages before `place` were read and
    /// stay good, the caller completed with data loss.
    #[error("{}: damaged sqlite3 bag {place}: {problem}", path.display())]
    SqliteDamaged {
        path: PathBuf,
        /// Where: the last message read before the damage (topic, index,
        /// timestamp), or the row.
        place: String,
        problem: String,
    },

    /// A zstd-compressed bag file (`compression_mode: file`) whose stream
    /// fails: the `decompressed` bytes before it were read as the storage
    /// file's beginning (a cut file), nothing after.
    #[error("{}: zstd-compressed bag file: decompressing failed after {decompressed} bytes: {problem}", path.display())]
    Decompress {
        path: PathBuf,
        decompressed: u64,
        problem: String,
    },

    /// Writing an MCAP failed.
    #[error("{}: writing MCAP: {problem}", path.display())]
    Write { path: PathBuf, problem: String },
}

impl RecordingError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        RecordingError::Io {
            path: path.into(),
            error: source,
        }
    }

    /// Whether scans read before this error are still good, i.e. the caller
    /// completed with data loss rather than failed (truncation, corruption
    /// after some records, one undecodable message).
    pub fn is_data_loss(&self) -> bool {
        matches!(
            self,
            RecordingError::Truncated { .. }
                | RecordingError::Corrupt { .. }
                | RecordingError::Decode { .. }
                | RecordingError::InvalidMessage { .. }
                | RecordingError::SqliteDamaged { .. }
                | RecordingError::Decompress { .. }
        )
    }
}
