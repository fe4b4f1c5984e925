//! rosbag2's sqlite3 storage (`.db3`, the default before ROS 2 Iron).
//!
//! A `.db3` file holds the tables `topics(id, name, type,
//! serialization_format, offered_qos_profiles)` and `messages(id, topic_id,
//! timestamp, data)`; `data` is the CDR message, the same bytes as the body
//! of an MCAP `ros2msg`/`cdr` message, so the MCAP reader's decoders read it.
//! Messages are read in timestamp order (as `ros2 bag play` does), streamed.

use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};

use rusqlite::{Connection, OpenFlags};

use crate::error::RecordingError;
use crate::mcap_io::reader::ChannelState;
use crate::mcap_io::{ChannelSummary, McapSummary, ScanTopics};
use crate::source::{Message, MessageSource, SourceError};

/// The messages in playback order (ties by insertion).
const MESSAGES_IN_ORDER: &str =
    "SELECT id, topic_id, timestamp, data FROM messages ORDER BY timestamp, id";

/// Rows read ahead of the reader by the thread that steps the query.
const ROWS_AHEAD: usize = 64;

fn sqlite_error(path: &Path, problem: impl Into<String>) -> RecordingError {
    RecordingError::Sqlite {
        path: path.to_path_buf(),
        problem: problem.into(),
    }
}

/// What a failed query says, with "not an SQLite database" made plain.
fn describe(e: &rusqlite::Error) -> String {
    match e.sqlite_error_code() {
        Some(rusqlite::ErrorCode::NotADatabase) => format!("not an SQLite database ({e})"),
        _ => e.to_string(),
    }
}

/// Opens `file` read-only and checks it has rosbag2's two tables; errors
/// name `path` (the file itself, or the compressed file it came from).
fn connect(file: &Path, path: &Path) -> Result<Connection, RecordingError> {
    // SQLite would create a missing file (even read-only, it fails later and
    // less clearly): say it is missing.
    std::fs::metadata(file).map_err(|e| RecordingError::io(path, e))?;
    let conn = Connection::open_with_flags(
        file,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(|e| sqlite_error(path, describe(&e)))?;
    // A file shorter than its header's page count (a cut bag) is refused
    // whole by SQLite, unless it may read the pages the file has; then a
    // page past the cut is an error where it is needed, after the messages
    // before it. The connection is read-only: nothing is written.
    conn.pragma_update(None, "writable_schema", true)
        .map_err(|e| sqlite_error(path, describe(&e)))?;
    let tables: Vec<String> = conn
        .prepare("SELECT name FROM sqlite_master WHERE type = 'table'")
        .and_then(|mut st| st.query_map([], |r| r.get(0))?.collect())
        .map_err(|e| sqlite_error(path, describe(&e)))?;
    for table in ["topics", "messages"] {
        if !tables.iter().any(|t| t == table) {
            return Err(sqlite_error(
                path,
                format!("no `{table}` table: not a rosbag2 sqlite3 file"),
            ));
        }
    }
    Ok(conn)
}

/// The topics of a `.db3`: id, name, type, serialization format.
fn topics_of(
    conn: &Connection,
    path: &Path,
) -> Result<Vec<(i64, String, String, String)>, RecordingError> {
    conn.prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id")
        .and_then(|mut st| {
            st.query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))?
                .collect()
        })
        .map_err(|e| {
            sqlite_error(
                path,
                format!("reading the `topics` table: {}", describe(&e)),
            )
        })
}

struct Row {
    id: i64,
    topic_id: i64,
    timestamp: i64,
    data: Vec<u8>,
}

/// What the query thread sends.
enum Sent {
    Row(Row),
    /// A row read whole whose columns are not a message's (a `data` that is
    /// not a blob, a NULL timestamp): that message is lost, reading goes on.
    BadRow {
        id: Option<i64>,
        topic_id: Option<i64>,
        timestamp: Option<i64>,
        problem: String,
    },
    /// The query could not start (the `messages` table is not rosbag2's).
    Unreadable(RecordingError),
    /// Stepping the query failed part way (a truncated file, a corrupt
    /// page): the rows before were good, none after can be read.
    Damaged(String),
}

/// Steps the query and sends its rows until the end, an error, or the
/// reader is gone. The statement borrows its connection, so both live here.
fn send_rows(conn: Connection, path: PathBuf, tx: SyncSender<Sent>) {
    let fail = |e: rusqlite::Error| {
        Sent::Unreadable(sqlite_error(
            &path,
            format!("reading the `messages` table: {}", describe(&e)),
        ))
    };
    let mut statement = match conn.prepare(MESSAGES_IN_ORDER) {
        Ok(s) => s,
        Err(e) => {
            let _ = tx.send(fail(e));
            return;
        }
    };
    // A failed first step (the sort of a table without the timestamp index
    // reads every row) is damage too: no row came before it.
    let mut rows = match statement.query([]) {
        Ok(r) => r,
        Err(e) => {
            let _ = tx.send(Sent::Damaged(describe(&e)));
            return;
        }
    };
    loop {
        let row = match rows.next() {
            Ok(Some(row)) => row,
            Ok(None) => return,
            Err(e) => {
                let _ = tx.send(Sent::Damaged(describe(&e)));
                return;
            }
        };
        let id: Option<i64> = row.get(0).ok();
        let topic_id: Option<i64> = row.get(1).ok();
        let timestamp: Option<i64> = row.get(2).ok();
        let read = (|| -> Result<Row, String> {
            let column = |e: rusqlite::Error| e.to_string();
            let data = row.get_ref(3).map_err(column)?;
            Ok(Row {
                id: row.get(0).map_err(column)?,
                topic_id: row.get(1).map_err(column)?,
                timestamp: row.get(2).map_err(column)?,
                data: data
                    .as_blob()
                    .map_err(|e| format!("column `data` is not a blob ({e})"))?
                    .to_vec(),
            })
        })();
        let sent = match read {
            Ok(row) => Sent::Row(row),
            Err(problem) => Sent::BadRow {
                id,
                topic_id,
                timestamp,
                problem,
            },
        };
        if tx.send(sent).is_err() {
            return;
        }
    }
}

/// The messages of one rosbag2 sqlite3 file, in timestamp order.
pub(crate) struct Db3Messages {
    path: PathBuf,
    channels: HashMap<i64, ChannelState>,
    /// Found at open (a needed topic of another type), given out first.
    early_errors: VecDeque<RecordingError>,
    rows: Receiver<Sent>,
    /// Messages received so far (good or not), in timestamp order.
    received: u64,
    current: Option<(i64, u64, u64)>,
    payload: Vec<u8>,
    pose_channel: bool,
    done: bool,
}

impl Db3Messages {
    /// Opens `file`, named `path` in errors (a decompressed temporary file
    /// is named by its compressed file). Fails when the file is missing, not
    /// SQLite, or lacks rosbag2's tables.
    pub fn open_named(
        file: &Path,
        path: &Path,
        topics: &ScanTopics,
    ) -> Result<Self, RecordingError> {
        let conn = connect(file, path)?;
        let mut channels = HashMap::new();
        let mut early_errors = VecDeque::new();
        let mut pose_channel = false;
        for (id, name, type_name, format) in topics_of(&conn, path)? {
            pose_channel |= name == topics.pose && topics.reads(&name);
            // rosbag2 keeps no schema encoding: its types are ros2msg.
            let (state, error) =
                ChannelState::new(name, type_name, String::new(), format, Some(topics), path);
            channels.insert(id, state);
            early_errors.extend(error);
        }
        // A query that cannot run (a `messages` table of other columns) fails here.
        conn.prepare(MESSAGES_IN_ORDER).map_err(|e| {
            sqlite_error(
                path,
                format!("reading the `messages` table: {}", describe(&e)),
            )
        })?;
        let (tx, rows) = sync_channel(ROWS_AHEAD);
        let thread_path = path.to_path_buf();
        std::thread::Builder::new()
            .name("db3-messages".into())
            .spawn(move || send_rows(conn, thread_path, tx))
            .map_err(|e| RecordingError::io(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            channels,
            early_errors,
            rows,
            received: 0,
            current: None,
            payload: Vec::new(),
            pose_channel,
            done: false,
        })
    }
}

impl Db3Messages {
    /// Where reading stopped: after the last message read (its topic,
    /// index among that topic's and timestamp), or before the first.
    fn place(&self) -> String {
        match self.current {
            Some((id, index, log_time)) => format!(
                "after message #{index} of `{}` (timestamp {log_time} ns; {} message(s) read in timestamp order)",
                self.channels[&id].topic, self.received
            ),
            None if self.received == 0 => "before its first message".to_string(),
            None => format!("after {} unreadable message(s)", self.received),
        }
    }
}

impl MessageSource for Db3Messages {
    fn advance(&mut self) -> Option<Result<(), SourceError>> {
        if let Some(error) = self.early_errors.pop_front() {
            return Some(Err(SourceError {
                error,
                fatal: false,
            }));
        }
        if self.done {
            return None;
        }
        let sent = self.rows.recv();
        let soft = |error| {
            Some(Err(SourceError {
                error,
                fatal: false,
            }))
        };
        let row = match sent {
            // The thread ended: every row was sent.
            Err(_) => {
                self.done = true;
                return None;
            }
            Ok(Sent::Unreadable(error)) => {
                self.done = true;
                return Some(Err(SourceError { error, fatal: true }));
            }
            Ok(Sent::Damaged(problem)) => {
                self.done = true;
                let error = RecordingError::SqliteDamaged {
                    path: self.path.clone(),
                    place: self.place(),
                    problem,
                };
                return Some(Err(SourceError { error, fatal: true }));
            }
            Ok(Sent::BadRow {
                id,
                topic_id,
                timestamp,
                problem,
            }) => {
                self.received += 1;
                let id = id.map_or("?".to_string(), |i| i.to_string());
                let error = match topic_id.and_then(|t| self.channels.get_mut(&t)) {
                    // Counted as a message of its topic, as a bad MCAP message is.
                    Some(channel) => {
                        channel.messages += 1;
                        RecordingError::Decode {
                            path: self.path.clone(),
                            topic: channel.topic.clone(),
                            message_index: channel.messages - 1,
                            log_time_ns: timestamp.map_or(0, |t| t.max(0) as u64),
                            problem: format!("message id {id}: {problem}"),
                        }
                    }
                    None => RecordingError::SqliteDamaged {
                        path: self.path.clone(),
                        place: format!("at message id {id}"),
                        problem,
                    },
                };
                return soft(error);
            }
            Ok(Sent::Row(row)) => row,
        };
        self.received += 1;
        let Some(channel) = self.channels.get_mut(&row.topic_id) else {
            return soft(sqlite_error(
                &self.path,
                format!(
                    "message id {} refers to topic id {}, not in the `topics` table",
                    row.id, row.topic_id
                ),
            ));
        };
        let index = channel.messages;
        channel.messages += 1;
        let Ok(log_time) = u64::try_from(row.timestamp) else {
            return soft(RecordingError::InvalidMessage {
                path: self.path.clone(),
                topic: channel.topic.clone(),
                message_index: index,
                log_time_ns: 0,
                problem: format!(
                    "timestamp {} ns (message id {}) is before the epoch",
                    row.timestamp, row.id
                ),
            });
        };
        self.payload = row.data;
        self.current = Some((row.topic_id, index, log_time));
        Some(Ok(()))
    }

    fn current(&self) -> Message<'_> {
        let (id, index, log_time) = self.current.expect("advance moved to a message");
        Message {
            channel: &self.channels[&id],
            index,
            log_time,
            payload: &self.payload,
            path: &self.path,
        }
    }

    fn has_pose_channel(&self) -> bool {
        self.pose_channel
    }
}

/// Topics, message counts and time span of a `.db3` file.
pub fn read_db3_summary(path: &Path) -> Result<McapSummary, RecordingError> {
    read_db3_summary_named(path, path)
}

/// [`read_db3_summary`] of `file`, named `path` in errors.
pub fn read_db3_summary_named(file: &Path, path: &Path) -> Result<McapSummary, RecordingError> {
    let conn = connect(file, path)?;
    let fail = |e: rusqlite::Error| {
        sqlite_error(
            path,
            format!("reading the `messages` table: {}", describe(&e)),
        )
    };
    let mut counts: HashMap<i64, u64> = HashMap::new();
    let mut st = conn
        .prepare("SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id")
        .map_err(fail)?;
    let rows = st
        .query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, i64>(1)?)))
        .map_err(fail)?;
    for row in rows {
        let (id, n) = row.map_err(fail)?;
        counts.insert(id, n.max(0) as u64);
    }
    let (total, start, end): (i64, Option<i64>, Option<i64>) = conn
        .query_row(
            "SELECT COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages",
            [],
            |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
        )
        .map_err(fail)?;
    let mut channels: Vec<ChannelSummary> = topics_of(&conn, path)?
        .into_iter()
        .map(|(id, topic, type_name, format)| ChannelSummary {
            // Summaries number channels as MCAP does (u16).
            id: u16::try_from(id).unwrap_or(u16::MAX),
            message_count: counts.get(&id).copied().unwrap_or(0),
            topic,
            schema_name: type_name,
            schema_encoding: String::new(),
            message_encoding: format,
        })
        .collect();
    channels.sort_by(|a, b| a.topic.cmp(&b.topic).then(a.id.cmp(&b.id)));
    let time = |t: Option<i64>| t.map(|t| t.max(0) as u64);
    Ok(McapSummary {
        channels,
        message_count: total.max(0) as u64,
        start_time_ns: time(start),
        end_time_ns: time(end),
    })
}
