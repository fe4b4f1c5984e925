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

/// Opens `path` read-only and checks it has rosbag2's two tables.
fn connect(path: &Path) -> Result<Connection, RecordingError> {
    // SQLite would create a missing file (even read-only, it fails later and
    // less clearly): say it is missing.
    std::fs::metadata(path).map_err(|e| RecordingError::io(path, e))?;
    let conn = Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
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

/// Steps the query and sends its rows until the end, an error, or the
/// reader is gone. The statement borrows its connection, so both live here.
fn send_rows(conn: Connection, path: PathBuf, tx: SyncSender<Result<Row, RecordingError>>) {
    let fail = |e: rusqlite::Error| {
        sqlite_error(
            &path,
            format!("reading the `messages` table: {}", describe(&e)),
        )
    };
    let mut statement = match conn.prepare(MESSAGES_IN_ORDER) {
        Ok(s) => s,
        Err(e) => {
            let _ = tx.send(Err(fail(e)));
            return;
        }
    };
    let mut rows = match statement.query([]) {
        Ok(r) => r,
        Err(e) => {
            let _ = tx.send(Err(fail(e)));
            return;
        }
    };
    loop {
        let row = match rows.next() {
            Ok(Some(row)) => row,
            Ok(None) => return,
            Err(e) => {
                let _ = tx.send(Err(fail(e)));
                return;
            }
        };
        let read = (|| {
            let id: i64 = row.get(0)?;
            let topic_id: i64 = row.get(1)?;
            let timestamp: i64 = row.get(2)?;
            let data = row.get_ref(3)?.as_blob()?.to_vec();
            Ok::<_, rusqlite::Error>(Row {
                id,
                topic_id,
                timestamp,
                data,
            })
        })();
        if tx.send(read.map_err(fail)).is_err() {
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
    rows: Receiver<Result<Row, RecordingError>>,
    current: Option<(i64, u64, u64)>,
    payload: Vec<u8>,
    pose_channel: bool,
    done: bool,
}

impl Db3Messages {
    /// Fails when the file is missing, not SQLite, or lacks rosbag2's tables.
    pub fn open(path: &Path, topics: &ScanTopics) -> Result<Self, RecordingError> {
        let conn = connect(path)?;
        let mut channels = HashMap::new();
        let mut early_errors = VecDeque::new();
        let mut pose_channel = false;
        for (id, name, type_name, format) in topics_of(&conn, path)? {
            pose_channel |= name == topics.pose;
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
            current: None,
            payload: Vec::new(),
            pose_channel,
            done: false,
        })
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
        let row = match self.rows.recv() {
            // The thread ended: every row was sent.
            Err(_) => {
                self.done = true;
                return None;
            }
            Ok(Err(error)) => {
                self.done = true;
                return Some(Err(SourceError { error, fatal: true }));
            }
            Ok(Ok(row)) => row,
        };
        let soft = |error| {
            Some(Err(SourceError {
                error,
                fatal: false,
            }))
        };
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
    let conn = connect(path)?;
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
