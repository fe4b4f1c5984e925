//! Where the scan reader's messages come from: the messages of one MCAP
//! file, of one rosbag2 sqlite3 file, or of several files in turn (a split
//! bag), each as its channel, log time and CDR bytes. The reader poses scans
//! the same way whatever the source.

use std::path::{Path, PathBuf};

use crate::error::RecordingError;
use crate::mcap_io::reader::{open_bytes_named, ChannelState, Channels, FileBytes};
use crate::mcap_io::records::{self, op, RecordWalker};
use crate::mcap_io::ScanTopics;

/// One message of a source (valid until the next [`MessageSource::advance`]).
pub(crate) struct Message<'a> {
    pub channel: &'a ChannelState,
    /// 0-based index of the message among its channel's in its file.
    pub index: u64,
    pub log_time: u64,
    pub payload: &'a [u8],
    /// The file it is in.
    pub path: &'a Path,
}

/// An error of a source. `fatal`: the source ends there.
pub(crate) struct SourceError {
    pub error: RecordingError,
    pub fatal: bool,
}

/// Messages in playback order.
///
/// Two steps (move on, then look) rather than an iterator of borrowed
/// messages, so a source can keep one payload buffer.
pub(crate) trait MessageSource {
    /// Moves to the next message: `Some(Ok(()))` when there is one (see
    /// [`current`](Self::current)), `Some(Err)` for an error, `None` at the end.
    fn advance(&mut self) -> Option<Result<(), SourceError>>;
    /// The message [`advance`](Self::advance) moved to.
    fn current(&self) -> Message<'_>;
    /// A channel on the pose topic was seen (or is known to come).
    fn has_pose_channel(&self) -> bool;
}

/// The messages of one MCAP file, in file order.
pub(crate) struct McapFileMessages {
    path: PathBuf,
    data: FileBytes,
    topics: ScanTopics,
    walker: RecordWalker,
    channels: Channels,
    current: Option<(u16, u64, u64)>,
    payload: Vec<u8>,
    pose_channel: bool,
    /// Bytes before this were given back to the kernel (see [`FileBytes::release`]).
    released: usize,
}

impl McapFileMessages {
    /// Opens `file`, named `path` in errors (a decompressed temporary file
    /// is named by its compressed file). Fails when the file cannot be read
    /// or is not MCAP.
    pub fn open_named(
        file: &Path,
        path: &Path,
        topics: &ScanTopics,
    ) -> Result<Self, RecordingError> {
        let data = open_bytes_named(file, path)?;
        if data.len() < records::MAGIC.len() || !data.starts_with(records::MAGIC) {
            // Let the walker produce the precise error (not MCAP / cut magic).
            let mut walker = RecordWalker::new();
            if let Some(Err(e)) = walker.next(&data, path) {
                return Err(e);
            }
        }
        let channels = Channels::with_fallback(&data);
        let pose_channel = channels
            .fallback_channels
            .values()
            .any(|c| c.topic == topics.pose && topics.reads(&c.topic));
        Ok(Self {
            path: path.to_path_buf(),
            data,
            topics: topics.clone(),
            walker: RecordWalker::new(),
            channels,
            current: None,
            payload: Vec::new(),
            pose_channel,
            released: 0,
        })
    }
}

impl MessageSource for McapFileMessages {
    fn advance(&mut self) -> Option<Result<(), SourceError>> {
        // The previous message was copied out: what lies before the walk's
        // place is not read again, so it need not stay resident.
        self.released = self
            .data
            .release(self.released, self.walker.consumed() as usize);
        let path = &self.path;
        let soft = |error| {
            Some(Err(SourceError {
                error,
                fatal: false,
            }))
        };
        loop {
            let rec = match self.walker.next(&self.data, path)? {
                Ok(rec) => rec,
                Err(error) => {
                    let fatal = self.walker.is_done();
                    return Some(Err(SourceError { error, fatal }));
                }
            };
            if rec.opcode == op::SCHEMA || rec.opcode == op::CHANNEL {
                let added = self.channels.add(&rec, Some(&self.topics), path);
                if rec.opcode == op::CHANNEL {
                    let pose = &self.topics.pose;
                    let topics = &self.topics;
                    self.pose_channel |= self
                        .channels
                        .channels
                        .values()
                        .any(|c| &c.topic == pose && topics.reads(pose));
                }
                if let Err(e) = added {
                    return soft(e);
                }
                continue;
            }
            if rec.opcode != op::MESSAGE {
                continue;
            }
            let Some((header, payload)) = records::parse_message(rec.body) else {
                return soft(RecordingError::Corrupt {
                    path: path.clone(),
                    offset: rec.offset,
                    problem: format!(
                        "message record at {} is shorter than its header",
                        rec.place()
                    ),
                });
            };
            let mut adopted = None;
            if !self.channels.channels.contains_key(&header.channel_id) {
                adopted =
                    self.channels
                        .adopt_from_summary(header.channel_id, Some(&self.topics), path);
            }
            let Some(channel) = self.channels.channels.get_mut(&header.channel_id) else {
                return soft(RecordingError::Corrupt {
                    path: path.clone(),
                    offset: rec.offset,
                    problem: format!(
                        "message at {} refers to unknown channel {}",
                        rec.place(),
                        header.channel_id
                    ),
                });
            };
            let index = channel.messages;
            channel.messages += 1;
            self.payload.clear();
            self.payload.extend_from_slice(payload);
            self.current = Some((header.channel_id, index, header.log_time));
            if let Some(Err(e)) = adopted {
                // The message itself is on a channel of the wrong type: skipped
                // as it decodes to nothing.
                return soft(e);
            }
            return Some(Ok(()));
        }
    }

    fn current(&self) -> Message<'_> {
        let (id, index, log_time) = self.current.expect("advance moved to a message");
        Message {
            channel: &self.channels.channels[&id],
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

/// The messages of several files, one file after the other (a split bag).
/// An error that ends one file does not end the sequence, but for the last.
pub(crate) struct SequenceMessages {
    sources: Vec<Box<dyn MessageSource>>,
    at: usize,
}

impl SequenceMessages {
    pub fn new(sources: Vec<Box<dyn MessageSource>>) -> Self {
        Self { sources, at: 0 }
    }
}

impl MessageSource for SequenceMessages {
    fn advance(&mut self) -> Option<Result<(), SourceError>> {
        loop {
            let last = self.at + 1 >= self.sources.len();
            let source = self.sources.get_mut(self.at)?;
            match source.advance() {
                None => self.at += 1,
                Some(Err(mut e)) => {
                    e.fatal &= last;
                    return Some(Err(e));
                }
                Some(Ok(())) => return Some(Ok(())),
            }
        }
    }

    fn current(&self) -> Message<'_> {
        self.sources[self.at].current()
    }

    fn has_pose_channel(&self) -> bool {
        self.sources.iter().any(|s| s.has_pose_channel())
    }
}
