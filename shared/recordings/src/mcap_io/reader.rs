//! Reading scans, poses, summaries and JSON channels back from MCAP files.

use std::collections::{HashMap, VecDeque};
use std::fs::File;
use std::path::{Path, PathBuf};

use geometry::Pose2;

use crate::bag::{Compression, RecordingFiles, Storage};
use crate::compressed::{ZstdFileMessages, ZstdMessages};
use crate::db3::Db3Messages;
use crate::error::RecordingError;
use crate::mcap_io::records::{self, op, RecordWalker};
use crate::mcap_io::ros2::{self, LaserScanMsg, PoseStampedMsg, TfMessage};
use crate::mcap_io::ScanTopics;
use crate::scan::LaserScan;
use crate::source::{McapFileMessages, MessageSource, SequenceMessages, SourceError};
use crate::tf::{TfBuffer, TfError, Transform3};

/// Scans waiting for a pose after them (to interpolate) are released
/// without one beyond this many.
const MAX_PENDING_SCANS: usize = 64;

/// With a transform tree, scans wait for every dynamic link of their chain
/// to have a sample at or after them (map → odom may come at 1–2 Hz, a late
/// `/tf_static` a few seconds in); beyond this many the oldest is composed
/// with what is known, or counted. About 4 MiB of 1081-beam scans.
const MAX_PENDING_TF_SCANS: usize = 1024;

/// Transform samples are kept this far (ns) before the oldest scan still to
/// come out, for scans whose stamps go back a little (tf2's default cache
/// time is 10 s too); older ones are dropped.
const TF_HISTORY_NS: u64 = 10_000_000_000;

/// How scans are posed from a transform tree (`/tf`, `/tf_static`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TfOptions {
    /// The frame scan poses are given in. `None`: `map`, or `odom` when the
    /// tree has no `map` frame (see [`ReadStats::fixed_frame_is_odom`]).
    pub fixed_frame: Option<String>,
    /// How far (ns) a dynamic link may be used beyond its first or last
    /// sample, holding it (0, tf2's default: not at all).
    pub max_extrapolation_ns: u64,
}

/// The bytes of a file: memory-mapped, or read whole when mapping fails.
pub(crate) enum FileBytes {
    Mapped(memmap2::Mmap),
    Read(Vec<u8>),
}

/// Pages already read are given back to the kernel in steps of this much:
/// mapped pages count as the process's resident memory (RssFile) until
/// unmapped or dropped, so without it replaying a 2 GB file would end with
/// 2 GB resident.
const RELEASE_STEP: usize = 4 << 20;

/// How far before the last release point a release reaches back. The page
/// cache holds files in large folios (up to a PMD, 2 MiB on x86-64, on
/// recent kernels), and a fault maps its whole folio plus a fault-around
/// window: the first read past a release point maps the pages of its folio
/// *before* that point again. Released only once, those pages stayed mapped
/// for the rest of the replay (about 100 KiB per release, so the peak grew
/// with the file); released again with the next step, they do not.
const RELEASE_REACH_BACK: usize = 4 << 20;

impl FileBytes {
    /// Drops the mapping's pages of bytes up to `to` from resident memory,
    /// when `to` is at least [`RELEASE_STEP`] past `from` (the previous
    /// release point), reaching back [`RELEASE_REACH_BACK`] before `from`;
    /// returns where the next release starts (`from` when nothing was
    /// released). The bytes stay readable: a later access reads them from
    /// the page cache again.
    pub(crate) fn release(&self, from: usize, to: usize) -> usize {
        let FileBytes::Mapped(map) = self else {
            return from;
        };
        let to = to.min(map.len());
        if to < from.saturating_add(RELEASE_STEP) {
            return from;
        }
        let start = from.saturating_sub(RELEASE_REACH_BACK);
        // SAFETY: the mapping is read-only and of a file that is not written
        // while read (see `open_bytes_named`): MADV_DONTNEED only unmaps its pages,
        // whose contents come back unchanged from the file on the next access.
        #[cfg(unix)]
        unsafe {
            let _ =
                map.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, start, to - start);
        }
        to
    }
}

impl std::ops::Deref for FileBytes {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match self {
            FileBytes::Mapped(m) => m,
            FileBytes::Read(v) => v,
        }
    }
}

/// The bytes of `file`, named `path` in errors (a decompressed temporary
/// file is named by its compressed file).
pub(crate) fn open_bytes_named(file: &Path, path: &Path) -> Result<FileBytes, RecordingError> {
    let file = File::open(file).map_err(|e| RecordingError::io(path, e))?;
    let len = file
        .metadata()
        .map_err(|e| RecordingError::io(path, e))?
        .len();
    if len > 0 {
        // SAFETY: the file is opened read-only; recordings are not rewritten
        // in place while read (writers create `<name>.partial` and rename).
        if let Ok(map) = unsafe { memmap2::Mmap::map(&file) } {
            // Read front to back: let the kernel read ahead.
            #[cfg(unix)]
            let _ = map.advise(memmap2::Advice::Sequential);
            return Ok(FileBytes::Mapped(map));
        }
    }
    let mut bytes = Vec::new();
    use std::io::Read;
    let mut file = file;
    file.read_to_end(&mut bytes)
        .map_err(|e| RecordingError::io(path, e))?;
    Ok(FileBytes::Read(bytes))
}

/// One channel of an MCAP file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelSummary {
    pub id: u16,
    pub topic: String,
    /// Empty when the channel has no schema.
    pub schema_name: String,
    pub schema_encoding: String,
    pub message_encoding: String,
    pub message_count: u64,
}

/// Channels, counts and time span of an MCAP file.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct McapSummary {
    /// Sorted by topic.
    pub channels: Vec<ChannelSummary>,
    pub message_count: u64,
    /// Earliest and latest message log times (ns); `None` without messages.
    pub start_time_ns: Option<u64>,
    pub end_time_ns: Option<u64>,
}

impl McapSummary {
    pub fn duration_ns(&self) -> u64 {
        match (self.start_time_ns, self.end_time_ns) {
            (Some(a), Some(b)) => b.saturating_sub(a),
            _ => 0,
        }
    }

    pub fn channel(&self, topic: &str) -> Option<&ChannelSummary> {
        self.channels.iter().find(|c| c.topic == topic)
    }
}

/// Counts of things the reader tolerated while reading.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReadStats {
    pub scans: u64,
    pub poses: u64,
    /// Scans whose log time is before the previous scan's. They are yielded
    /// in file order all the same (a warning, not an error).
    pub backward_scan_times: u64,
    /// Scans that came before the first pose and got the first pose after them.
    pub scans_before_first_pose: u64,
    /// Scans paired with the latest pose without a later one to interpolate to.
    pub scans_without_next_pose: u64,
    /// Transforms read from the transform topics (`/tf`, `/tf_static`).
    pub transforms: u64,
    /// Scans left out because no transform from the fixed frame to their
    /// frame could be composed at their time (the first reason is
    /// [`McapScanReader::first_transform_error`]).
    pub scans_without_transform: u64,
    /// The tree had no `map` frame, so poses are in `odom` (only when no
    /// fixed frame was asked for).
    pub fixed_frame_is_odom: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Scan,
    Pose,
    Tf,
    TfStatic,
    Other,
}

#[derive(Debug, Clone)]
pub(crate) struct ChannelState {
    pub topic: String,
    pub schema_name: String,
    pub schema_encoding: String,
    pub message_encoding: String,
    pub kind: Kind,
    pub messages: u64,
}

impl ChannelState {
    /// The channel of `topic`, and the error when it is one the reader needs
    /// but of another type (its messages are then skipped: kind `Other`).
    pub(crate) fn new(
        topic: String,
        schema_name: String,
        schema_encoding: String,
        message_encoding: String,
        topics: Option<&ScanTopics>,
        path: &Path,
    ) -> (ChannelState, Option<RecordingError>) {
        let (kind, expected) = match topics {
            Some(t) if !t.reads(&topic) => (Kind::Other, ""),
            Some(t) if topic == t.scan => (Kind::Scan, ros2::LASER_SCAN),
            Some(t) if topic == t.pose => (Kind::Pose, ros2::POSE_STAMPED),
            Some(t) if topic == t.tf => (Kind::Tf, ros2::TF_MESSAGE),
            Some(t) if topic == t.tf_static => (Kind::TfStatic, ros2::TF_MESSAGE),
            _ => (Kind::Other, ""),
        };
        let wrong = kind != Kind::Other
            && (schema_name != expected || message_encoding != ros2::MESSAGE_ENCODING);
        // Keep the channel (its messages are skipped) so the error is reported once.
        let error = wrong.then(|| RecordingError::WrongSchema {
            path: path.to_path_buf(),
            topic: topic.clone(),
            expected: format!("{expected} ({})", ros2::MESSAGE_ENCODING),
            found: if schema_name.is_empty() {
                "(none)".into()
            } else {
                schema_name.clone()
            },
            encoding: message_encoding.clone(),
        });
        let state = ChannelState {
            topic,
            schema_name,
            schema_encoding,
            message_encoding,
            kind: if wrong { Kind::Other } else { kind },
            messages: 0,
        };
        (state, error)
    }
}

/// Schemas and channels seen so far in a file.
#[derive(Default)]
pub(crate) struct Channels {
    schemas: HashMap<u16, records::SchemaRecord>,
    pub channels: HashMap<u16, ChannelState>,
    /// From the summary section: the mcap writer puts schema and channel
    /// records in the first chunk, so one bad byte there would otherwise
    /// orphan every later message.
    fallback_schemas: HashMap<u16, records::SchemaRecord>,
    pub fallback_channels: HashMap<u16, records::ChannelRecord>,
}

impl Channels {
    pub fn add(
        &mut self,
        rec: &records::Record<'_>,
        topics: Option<&ScanTopics>,
        path: &Path,
    ) -> Result<(), RecordingError> {
        let corrupt = |what: &str| RecordingError::Corrupt {
            path: path.to_path_buf(),
            offset: rec.offset,
            problem: format!("{what} record at {} does not parse", rec.place()),
        };
        match rec.opcode {
            op::SCHEMA => {
                let s = records::parse_schema(rec.body).ok_or_else(|| corrupt("schema"))?;
                self.schemas.insert(s.id, s);
            }
            op::CHANNEL => {
                let c = records::parse_channel(rec.body).ok_or_else(|| corrupt("channel"))?;
                self.insert_channel(c, topics, path)?;
            }
            _ => {}
        }
        Ok(())
    }

    /// Takes the schemas and channels of the file's summary section, for
    /// messages whose channel record was lost (in a corrupt chunk).
    pub fn with_fallback(data: &[u8]) -> Self {
        let mut c = Channels::default();
        if let Some((schemas, channels, _)) = records::summary_section(data) {
            c.fallback_schemas = schemas.into_iter().map(|s| (s.id, s)).collect();
            c.fallback_channels = channels.into_iter().map(|ch| (ch.id, ch)).collect();
        }
        c
    }

    /// Registers channel `id` from the summary section, if it has it.
    /// `Some(Err)` when it is a scan/pose channel of the wrong type.
    pub fn adopt_from_summary(
        &mut self,
        id: u16,
        topics: Option<&ScanTopics>,
        path: &Path,
    ) -> Option<Result<(), RecordingError>> {
        let c = self.fallback_channels.remove(&id)?;
        if !self.schemas.contains_key(&c.schema_id) {
            if let Some(s) = self.fallback_schemas.get(&c.schema_id) {
                self.schemas.insert(s.id, s.clone());
            }
        }
        Some(self.insert_channel(c, topics, path))
    }

    fn insert_channel(
        &mut self,
        c: records::ChannelRecord,
        topics: Option<&ScanTopics>,
        path: &Path,
    ) -> Result<(), RecordingError> {
        // A channel is registered once (the summary repeats it).
        if self.channels.contains_key(&c.id) {
            return Ok(());
        }
        let (schema_name, schema_encoding) = match self.schemas.get(&c.schema_id) {
            Some(s) => (s.name.clone(), s.encoding.clone()),
            None => (String::new(), String::new()),
        };
        let (state, error) = ChannelState::new(
            c.topic,
            schema_name,
            schema_encoding,
            c.message_encoding,
            topics,
            path,
        );
        self.channels.insert(c.id, state);
        if let Some(e) = error {
            return Err(e);
        }
        Ok(())
    }
}

struct PendingScan {
    log_time: u64,
    scan: LaserScan,
}

fn interpolate(a: (u64, Pose2), b: (u64, Pose2), t: u64) -> Pose2 {
    if b.0 <= a.0 || t <= a.0 {
        return a.1;
    }
    if t >= b.0 {
        return b.1;
    }
    let f = (t - a.0) as f64 / (b.0 - a.0) as f64;
    let dtheta = (b.1.theta - a.1.theta + std::f64::consts::PI)
        .rem_euclid(2.0 * std::f64::consts::PI)
        - std::f64::consts::PI;
    let theta = a.1.theta + f * dtheta;
    let theta = (theta + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
        - std::f64::consts::PI;
    Pose2::new(
        a.1.x + f * (b.1.x - a.1.x),
        a.1.y + f * (b.1.y - a.1.y),
        theta,
    )
}

/// Streams the scans of an MCAP recording, each paired with the robot pose
/// at its time. The same for a rosbag2 sqlite3 file and for a bag split into
/// several files ([`open_bag`](Self::open_bag)): the messages come from a
/// [`MessageSource`], the pairing below is the same.
///
/// * Order: file order, which is log-time order for files lintel writes;
///   a scan whose log time goes backwards is yielded all the same and
///   counted in [`ReadStats::backward_scan_times`].
/// * Pose, when the file has a `/pose` channel: linear interpolation
///   between the latest pose (`/pose` PoseStamped, or a `/tf` transform
///   whose child frame is the scan's frame) at or before the scan's log time
///   and the next one; the latest one alone when no later pose comes.
/// * Pose, without a `/pose` channel: the transform tree of `/tf` and
///   `/tf_static` (header stamps, as tf2) looked up from the fixed frame
///   (see [`TfOptions`]) to the scan's frame at the scan's stamp (see
///   [`crate::tf`]). A scan waits until every dynamic link of its chain has
///   a sample at or after it; one whose chain cannot be composed (a link
///   that starts after it or ends before it, a frame not connected) is left
///   out and counted in [`ReadStats::scans_without_transform`]. A static
///   transform holds for the whole recording, so scans before it still get
///   poses if it comes within [`MAX_PENDING_TF_SCANS`] scans of them.
/// * Errors: truncation, a broken top-level record or a missing pose end the
///   iteration (after the scans read before); a bad chunk, an undecodable
///   message or an unusable scan/pose (zero beams, zero/non-finite angle
///   increment, NaN pose) is yielded as one `Err` and reading goes on.
///   NaN/inf/negative ranges are kept: invalid readings are the segmenter's
///   to skip.
pub struct McapScanReader {
    /// The recording as given (a file, or a bag folder).
    path: PathBuf,
    files: RecordingFiles,
    topics: ScanTopics,
    source: Box<dyn MessageSource>,
    pending: VecDeque<PendingScan>,
    ready: VecDeque<Result<LaserScan, RecordingError>>,
    prev_pose: Option<(u64, Pose2)>,
    laser_frame: String,
    last_scan_time: Option<u64>,
    stats: ReadStats,
    finished: bool,
    /// Scans are posed from `/pose` (the old way), not the transform tree.
    pose_mode: bool,
    tf: TfBuffer,
    /// The fixed frame once decided.
    fixed_frame: Option<String>,
    first_transform_error: Option<TfError>,
    /// Scans that came out with a pose from the tree.
    tf_posed: u64,
    missing_reported: bool,
    /// Transform samples before this were last forgotten (ns).
    forgotten_before: u64,
    /// The oldest waiting scan waits for a sample of this child frame's
    /// link, in the tree of this shape ([`TfBuffer::shape`]).
    blocked_on: Option<(String, u64)>,
    /// The chain last looked up: fixed frame, scan frame, links.
    chain: Option<(String, String, crate::tf::ResolvedChain)>,
}

// One `Decoded` a message, built in place (callgrind shows no copy of the
// transforms' array): boxing them would allocate on every `/tf` message.
#[allow(clippy::large_enum_variant)]
enum Decoded<'a> {
    /// A little-endian `TFMessage` whose every transform is usable, read in
    /// place by [`TfInPlace`] (no allocation: one comes with every scan).
    TransformsInPlace {
        is_static: bool,
        /// The first `n` are the message's transforms (up to
        /// [`IN_PLACE_TRANSFORMS`], each read once).
        transforms: [Option<RawTransform<'a>>; IN_PLACE_TRANSFORMS],
        n: usize,
    },
    Scan(LaserScan),
    Pose(Pose2),
    /// Transforms of a TFMessage (static or not), and the problem with any
    /// that could not be used.
    Transforms {
        is_static: bool,
        transforms: Vec<(String, String, u64, Transform3)>,
        problem: Option<RecordingError>,
    },
    Nothing,
}

/// tf2 drops a leading `/` from frame names (a ROS 1 habit).
fn frame_name(name: &str) -> &str {
    name.strip_prefix('/').unwrap_or(name)
}

impl McapScanReader {
    pub fn open(path: &Path, topics: &ScanTopics) -> Result<Self, RecordingError> {
        Self::open_with(path, topics, TfOptions::default())
    }

    /// [`open`](Self::open), with how to pose scans from a transform tree.
    pub fn open_with(
        path: &Path,
        topics: &ScanTopics,
        tf_options: TfOptions,
    ) -> Result<Self, RecordingError> {
        let files = RecordingFiles {
            storage: Storage::Mcap,
            files: vec![path.to_path_buf()],
            compression: crate::bag::Compression::None,
        };
        Self::open_files(path, files, topics, tf_options)
    }

    /// The scans of a recording given as a file or a rosbag2 folder (see
    /// [`crate::bag::resolve_bag`]): an MCAP or sqlite3 file, or a split bag
    /// read as if its files were one, so a pose in one file interpolates with
    /// one in the next and `/tf_static` holds across them. A listed file that
    /// is missing or not of the bag's storage is an error naming it.
    pub fn open_bag(
        path: &Path,
        topics: &ScanTopics,
        tf_options: TfOptions,
    ) -> Result<Self, RecordingError> {
        let mut files = crate::bag::resolve_bag(path)?;
        if files.storage == Storage::Other {
            // A plain file of another name: MCAP or nothing.
            files.storage = Storage::Mcap;
        }
        Self::open_files(path, files, topics, tf_options)
    }

    /// The scans of `files`, in order; `path` names the recording in errors
    /// about it as a whole.
    pub fn open_files(
        path: &Path,
        files: RecordingFiles,
        topics: &ScanTopics,
        tf_options: TfOptions,
    ) -> Result<Self, RecordingError> {
        let mut sources: Vec<Box<dyn MessageSource>> = Vec::with_capacity(files.files.len());
        let storage = files.storage;
        let open_storage = move |file: &Path, shown: &Path, topics: &ScanTopics| {
            Ok::<Box<dyn MessageSource>, RecordingError>(match storage {
                Storage::Sqlite3 => Box::new(Db3Messages::open_named(file, shown, topics)?),
                _ => Box::new(McapFileMessages::open_named(file, shown, topics)?),
            })
        };
        for (k, file) in files.files.iter().enumerate() {
            let mut source: Box<dyn MessageSource> = match files.compression {
                Compression::ZstdFile => {
                    let topics = topics.clone();
                    // The first file at once (a file that is not zstd fails
                    // here), the others when reached: one on disk at a time.
                    Box::new(ZstdFileMessages::new(
                        file,
                        Box::new(move |real, shown| open_storage(real, shown, &topics)),
                        k == 0,
                    )?)
                }
                _ => open_storage(file, file, topics)?,
            };
            if files.compression == Compression::ZstdMessage {
                source = Box::new(ZstdMessages::new(source, file)?);
            }
            sources.push(source);
        }
        let source: Box<dyn MessageSource> = if sources.len() == 1 {
            sources.pop().expect("one source")
        } else {
            Box::new(SequenceMessages::new(sources))
        };
        let pose_mode = source.has_pose_channel();
        let mut tf = TfBuffer::new();
        tf.max_extrapolation_ns = tf_options.max_extrapolation_ns;
        Ok(Self {
            path: path.to_path_buf(),
            files,
            topics: topics.clone(),
            source,
            pending: VecDeque::new(),
            ready: VecDeque::new(),
            prev_pose: None,
            laser_frame: "laser".to_string(),
            last_scan_time: None,
            stats: ReadStats::default(),
            finished: false,
            pose_mode,
            tf,
            fixed_frame: tf_options.fixed_frame,
            first_transform_error: None,
            tf_posed: 0,
            missing_reported: false,
            forgotten_before: 0,
            blocked_on: None,
            chain: None,
        })
    }

    /// Transform samples held (bounded: see [`TF_HISTORY_NS`]).
    pub fn transform_samples_held(&self) -> usize {
        self.tf.samples()
    }

    /// The frame scan poses are in, once decided (transform tree only).
    pub fn fixed_frame(&self) -> Option<&str> {
        self.fixed_frame.as_deref()
    }

    /// Why the first scan counted in [`ReadStats::scans_without_transform`]
    /// had no pose.
    pub fn first_transform_error(&self) -> Option<&TfError> {
        self.first_transform_error.as_ref()
    }

    /// Poses the scans at the front of `pending` from the transform tree,
    /// in file order. Without `force`, stops at the first scan whose chain
    /// may still be completed by later transforms; with it, every scan
    /// comes out (posed, or counted).
    fn release_from_tree(&mut self, force: bool) {
        while let Some(front) = self.pending.front() {
            if self.fixed_frame.is_none() {
                if self.tf.has_frame("map") {
                    self.fixed_frame = Some("map".into());
                } else if !force {
                    // Decided only when a scan must come out: `map` may
                    // appear a little after `odom` (SLAM starting up).
                    return;
                } else if self.tf.has_frame("odom") {
                    self.stats.fixed_frame_is_odom = true;
                    self.fixed_frame = Some("odom".into());
                }
            }
            // Forced without a frame: looked up from `map`, for its error.
            let fixed = self.fixed_frame.as_deref().unwrap_or("map");
            let stamp = front.scan.stamp_ns;
            let target = frame_name(&front.scan.frame_id);
            self.blocked_on = None;
            // The chain from the fixed frame to the scan's, resolved once
            // for every scan until the tree's shape changes.
            let cached = self
                .chain
                .as_ref()
                .is_some_and(|(f, t, c)| f == fixed && t == target && self.tf.is_current(c));
            if !cached {
                self.chain = self
                    .tf
                    .resolve(fixed, target)
                    .ok()
                    .map(|c| (fixed.to_string(), target.to_string(), c));
            }
            let chain = self.chain.as_ref().map(|(_, _, c)| c);
            if !force {
                // A link whose last sample is before the scan will be
                // completed by a later one: wait, without a full lookup
                // that would only build its error; and until that link
                // gets a sample, or the tree changes, do not ask again.
                let extrapolation = self.tf.max_extrapolation_ns;
                if let Some((_, child)) = chain
                    .and_then(|c| self.tf.resolved_chain_end(c))
                    .filter(|(end, _)| end.saturating_add(extrapolation) < stamp)
                {
                    self.blocked_on = Some((child.to_string(), self.tf.shape()));
                    break;
                }
            }
            let looked_up = match chain {
                Some(c) => self.tf.lookup_resolved(c, stamp),
                // Not resolved: the lookup says why.
                None => self.tf.lookup(fixed, target, stamp),
            };
            match looked_up {
                Ok(pose) => {
                    let p = self.pending.pop_front().expect("front exists");
                    self.tf_posed += 1;
                    self.ready.push_back(Ok(LaserScan { pose, ..p.scan }));
                }
                Err(e) => {
                    // A later sample, a late static transform or a missing
                    // frame may still come; a link that starts after the
                    // scan will not go back.
                    let may_come = matches!(
                        e,
                        TfError::Extrapolation {
                            after_last: true,
                            ..
                        } | TfError::NotConnected { .. }
                            | TfError::UnknownFrame { .. }
                            | TfError::Loop { .. }
                    );
                    if may_come && !force {
                        break;
                    }
                    self.pending.pop_front();
                    self.stats.scans_without_transform += 1;
                    self.first_transform_error.get_or_insert(e);
                }
            }
        }
        let horizon = self
            .pending
            .front()
            .map(|p| p.scan.stamp_ns)
            .or(self.last_scan_time);
        // Forgotten a second at a time: each call walks every link.
        if let Some(h) = horizon.map(|h| h.saturating_sub(TF_HISTORY_NS)) {
            if h >= self.forgotten_before.saturating_add(1_000_000_000) {
                self.tf.forget_before(h);
                self.forgotten_before = h;
            }
        }
    }

    /// After the last scan: the error when the tree posed none of them.
    fn report_unposed(&mut self) {
        if self.pose_mode || self.missing_reported || self.tf_posed > 0 {
            return;
        }
        let n = self.stats.scans_without_transform;
        if n == 0 {
            return;
        }
        self.missing_reported = true;
        let why = self
            .first_transform_error
            .as_ref()
            .map(|e| e.to_string())
            .unwrap_or_default();
        let problem = if self.stats.transforms == 0 {
            format!(
                "{n} scan(s) on `{}` but no pose before them on `{}` or `{}` and no transform on `{}`",
                self.topics.scan, self.topics.pose, self.topics.tf, self.topics.tf_static
            )
        } else {
            format!(
                "{n} scan(s) on `{}` but none could be posed from the transforms on `{}` and `{}`: {why}",
                self.topics.scan, self.topics.tf, self.topics.tf_static
            )
        };
        self.ready.push_back(Err(RecordingError::MissingData {
            path: self.path.clone(),
            problem,
        }));
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// What the reader tolerated so far (complete once iteration ended).
    pub fn stats(&self) -> ReadStats {
        self.stats
    }

    /// Channels, message counts and time span of the recording (of an MCAP
    /// file from its summary section when intact, else by reading it
    /// through; of several files summed).
    pub fn summary(&self) -> Result<McapSummary, RecordingError> {
        crate::bag::read_recording_summary(&self.files)
    }

    /// The last message of a JSON channel (see [`read_json_channel`]).
    pub fn read_json_channel(
        path: &Path,
        topic: &str,
    ) -> Result<Option<serde_json::Value>, RecordingError> {
        read_json_channel(path, topic)
    }

    fn release_with(&mut self, next_pose: (u64, Pose2)) {
        // Pending scans at or before the new pose's time get their pose now.
        let mut keep = VecDeque::new();
        while let Some(p) = self.pending.pop_front() {
            if p.log_time <= next_pose.0 {
                let pose = match self.prev_pose {
                    Some(prev) if prev.0 <= p.log_time => interpolate(prev, next_pose, p.log_time),
                    _ => {
                        if p.log_time < next_pose.0 {
                            self.stats.scans_before_first_pose += 1;
                        }
                        next_pose.1
                    }
                };
                self.ready.push_back(Ok(LaserScan { pose, ..p.scan }));
            } else {
                keep.push_back(p);
            }
        }
        self.pending = keep;
    }

    fn release_oldest_without_next(&mut self) -> bool {
        let Some(p) = self.pending.pop_front() else {
            return false;
        };
        match self.prev_pose {
            Some((_, pose)) => {
                self.stats.scans_without_next_pose += 1;
                self.ready.push_back(Ok(LaserScan { pose, ..p.scan }));
                true
            }
            None => {
                let n = self.pending.len() + 1;
                self.pending.clear();
                self.finished = true;
                self.ready.push_back(Err(RecordingError::MissingData {
                    path: self.path.clone(),
                    problem: format!(
                        "{n} scan(s) on `{}` but no pose before them on `{}` or `{}`",
                        self.topics.scan, self.topics.pose, self.topics.tf
                    ),
                }));
                false
            }
        }
    }

    /// Reads messages until something is ready or the recording ends.
    fn pump(&mut self) {
        while self.ready.is_empty() && !self.finished {
            match self.source.advance() {
                None => {
                    self.finished = true;
                    break;
                }
                Some(Err(SourceError { error, fatal })) => {
                    // Scans read before a fatal error come out before it.
                    if fatal {
                        self.flush_pending();
                        self.finished = true;
                    }
                    self.ready.push_back(Err(error));
                    if fatal {
                        break;
                    }
                    continue;
                }
                Some(Ok(())) => {}
            }
            // A pose channel may have been seen with this message.
            self.pose_mode |= self.source.has_pose_channel();
            let message = self.source.current();
            let log_time = message.log_time;
            let decoded = decode(
                message.channel,
                message.index,
                log_time,
                message.payload,
                &self.laser_frame,
                self.pose_mode,
                message.path,
            );
            match decoded {
                Err(e) => self.ready.push_back(Err(e)),
                Ok(Decoded::Nothing) => {}
                Ok(Decoded::TransformsInPlace {
                    is_static,
                    transforms,
                    n,
                }) => {
                    let shape = self.tf.shape();
                    let transforms = transforms[..n]
                        .iter()
                        .flatten()
                        .map(|t| (t.parent, t.child, t.stamp_ns, t.transform));
                    let (latest, unblocks) = add_transforms(
                        &mut self.tf,
                        &mut self.stats,
                        self.blocked_on.as_ref(),
                        is_static,
                        transforms,
                    );
                    self.after_transforms(shape, latest, unblocks);
                }
                Ok(Decoded::Transforms {
                    is_static,
                    transforms,
                    problem,
                }) => {
                    if let Some(e) = problem {
                        self.ready.push_back(Err(e));
                    }
                    let shape = self.tf.shape();
                    let (latest, unblocks) = add_transforms(
                        &mut self.tf,
                        &mut self.stats,
                        self.blocked_on.as_ref(),
                        is_static,
                        transforms
                            .iter()
                            .map(|(p, c, t, tr)| (p.as_str(), c.as_str(), *t, *tr)),
                    );
                    self.after_transforms(shape, latest, unblocks);
                }
                Ok(Decoded::Pose(pose)) => {
                    self.stats.poses += 1;
                    let next_pose = (log_time, pose);
                    if self.prev_pose.is_some_and(|p| next_pose.0 < p.0) {
                        // The clock went back (a reset, logs joined): no
                        // later pose on the old clock will come, so the
                        // scans waiting for one take the latest, before any
                        // scan of the new clock (file order holds).
                        self.flush_pending();
                    }
                    self.release_with(next_pose);
                    self.prev_pose = Some(next_pose);
                }
                Ok(Decoded::Scan(scan)) => {
                    self.stats.scans += 1;
                    if let Some(last) = self.last_scan_time {
                        if log_time < last {
                            self.stats.backward_scan_times += 1;
                            // As for a pose that goes back: what waits from
                            // the old clock comes out first.
                            if self.prev_pose.is_some() {
                                self.flush_pending();
                            }
                        }
                    }
                    self.last_scan_time = Some(log_time);
                    if self.laser_frame != scan.frame_id {
                        self.laser_frame = scan.frame_id.clone();
                    }
                    self.pending.push_back(PendingScan { log_time, scan });
                    if !self.pose_mode {
                        // Behind a blocked scan a new one waits as well.
                        if self.blocked_on.is_none() {
                            self.release_from_tree(false);
                        }
                        if self.pending.len() > MAX_PENDING_TF_SCANS {
                            self.release_oldest_from_tree();
                        }
                    } else if self.pending.len() > MAX_PENDING_SCANS {
                        self.release_oldest_without_next();
                    }
                }
            }
        }
        if self.finished && self.ready.is_empty() {
            self.flush_pending();
        }
    }

    /// After transforms went into the tree (`shape` its shape before,
    /// `latest` their latest stamp, `unblocks` one was of the blocking
    /// link): the waiting scans can only be completed by a new shape, or by
    /// a sample of the blocking link at or after the oldest of them (most
    /// `/tf` messages are neither while `map → odom` is awaited): then only
    /// is the tree asked.
    fn after_transforms(&mut self, shape: u64, latest: u64, unblocks: bool) {
        let reach = latest.saturating_add(self.tf.max_extrapolation_ns);
        let reshaped = self
            .blocked_on
            .as_ref()
            .map_or(self.tf.shape() != shape, |(_, s)| *s != self.tf.shape());
        if reshaped
            || (unblocks
                && self
                    .pending
                    .front()
                    .is_some_and(|p| reach >= p.scan.stamp_ns))
        {
            self.release_from_tree(false);
        }
    }

    /// The oldest pending scan comes out with what the tree knows now.
    fn release_oldest_from_tree(&mut self) {
        let Some(oldest) = self.pending.pop_front() else {
            return;
        };
        let rest = std::mem::take(&mut self.pending);
        self.pending.push_back(oldest);
        self.release_from_tree(true);
        self.pending = rest;
        self.release_from_tree(false);
    }

    fn flush_pending(&mut self) {
        if !self.pose_mode {
            self.release_from_tree(true);
            self.report_unposed();
            return;
        }
        while !self.pending.is_empty() {
            if !self.release_oldest_without_next() {
                break;
            }
        }
    }
}

/// Puts `transforms` (parent, child, stamp, transform) in the tree: their
/// latest dynamic stamp, and whether one was of the link of child frame
/// `blocked` (any, when none is).
fn add_transforms<'s>(
    tf: &mut TfBuffer,
    stats: &mut ReadStats,
    blocked: Option<&(String, u64)>,
    is_static: bool,
    transforms: impl Iterator<Item = (&'s str, &'s str, u64, Transform3)>,
) -> (u64, bool) {
    let (mut latest, mut unblocks) = (0, blocked.is_none());
    for (parent, child, stamp, tr) in transforms {
        stats.transforms += 1;
        let (parent, child) = (frame_name(parent), frame_name(child));
        if is_static {
            tf.set_static(parent, child, tr);
        } else {
            latest = latest.max(stamp);
            unblocks |= blocked.is_some_and(|(c, _)| c == child);
            tf.set_dynamic(parent, child, stamp, tr);
        }
    }
    (latest, unblocks)
}

/// The most transforms of one `TFMessage` read in place (more: the full decoder).
const IN_PLACE_TRANSFORMS: usize = 4;

/// One transform of a `TFMessage` read in place.
#[derive(Clone, Copy)]
struct RawTransform<'a> {
    parent: &'a str,
    child: &'a str,
    stamp_ns: u64,
    /// Normalised, as the full decoder leaves it.
    transform: Transform3,
}

/// The transforms of a little-endian CDR `TFMessage`, read in place: each
/// `Some` when it parses and is usable (a rotation, finite, a stamp after
/// the epoch), else `None`, and the message is left to the full decoder,
/// which accepts and describes as before.
struct TfInPlace<'a> {
    /// The CDR body (after the 4-byte encapsulation header): alignment is
    /// counted from its start, as the full decoder counts it.
    body: &'a [u8],
    pos: usize,
    left: u32,
}

impl<'a> TfInPlace<'a> {
    fn new(payload: &'a [u8]) -> Option<Self> {
        if payload.len() < 4 || payload[..2] != [0x00, 0x01] {
            return None;
        }
        let mut t = TfInPlace {
            body: &payload[4..],
            pos: 0,
            left: 0,
        };
        t.left = t.u32()?;
        Some(t)
    }

    fn take(&mut self, align: usize, n: usize) -> Option<&'a [u8]> {
        let start = self.pos.checked_next_multiple_of(align)?;
        let out = self.body.get(start..start.checked_add(n)?)?;
        self.pos = start + n;
        Some(out)
    }

    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4, 4)?.try_into().ok()?))
    }

    fn f64(&mut self) -> Option<f64> {
        Some(f64::from_le_bytes(self.take(8, 8)?.try_into().ok()?))
    }

    fn str(&mut self) -> Option<&'a str> {
        let n = self.u32()? as usize;
        // The length counts the NUL terminator; a string without one is the
        // full decoder's to accept.
        let (&nul, text) = self.take(1, n)?.split_last()?;
        if nul != 0 {
            return None;
        }
        if text.is_ascii() {
            // SAFETY: ASCII is UTF-8 (frame names are ASCII; the check is
            // a word at a time, where from_utf8 costs more on short names).
            return Some(unsafe { std::str::from_utf8_unchecked(text) });
        }
        std::str::from_utf8(text).ok()
    }

    fn one(&mut self) -> Option<RawTransform<'a>> {
        let sec = self.u32()? as i32;
        let nanosec = self.u32()?;
        let parent = self.str()?;
        let child = self.str()?;
        let mut v = [0f64; 7];
        for x in &mut v {
            *x = self.f64()?;
        }
        let q = ros2::Quaternion {
            x: v[3],
            y: v[4],
            z: v[5],
            w: v[6],
        };
        let transform = Transform3 {
            translation: [v[0], v[1], v[2]],
            rotation: [v[3], v[4], v[5], v[6]],
        };
        if quaternion_problem(&q).is_some() || !transform.is_finite() {
            return None;
        }
        let stamp_ns = ros2::Time { sec, nanosec }.to_ns()?;
        // Normalised as the full decoder does (tf2 accepts a norm off 1 by up to 1 %).
        let n = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
        Some(RawTransform {
            parent,
            child,
            stamp_ns,
            transform: Transform3 {
                rotation: transform.rotation.map(|v| v / n),
                ..transform
            },
        })
    }
}

impl<'a> Iterator for TfInPlace<'a> {
    type Item = Option<RawTransform<'a>>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.left == 0 {
            return None;
        }
        self.left -= 1;
        let one = self.one();
        if one.is_none() {
            // Nothing is read after a transform that does not parse.
            self.left = 0;
        }
        Some(one)
    }
}

fn invalid(
    path: &Path,
    channel: &ChannelState,
    index: u64,
    log_time_ns: u64,
    problem: String,
) -> RecordingError {
    RecordingError::InvalidMessage {
        path: path.to_path_buf(),
        topic: channel.topic.clone(),
        message_index: index,
        log_time_ns,
        problem,
    }
}

/// The finest angle increment a scan may have (radians; about 0.2 arc
/// seconds, 170 times finer than the finest lidar's 0.01°): below it every
/// beam points the same way.
pub const MIN_ANGLE_INCREMENT: f32 = 1e-6;

/// Why a scan's beam geometry and range limits are unusable, if they are:
/// an increment that is not finite, zero, or below [`MIN_ANGLE_INCREMENT`];
/// beams that span more than a full turn; a non-finite `angle_min`; a NaN
/// `range_min` or `range_max` (an infinite `range_max` means no limit).
pub fn scan_geometry_problem(msg: &LaserScanMsg) -> Option<String> {
    let inc = msg.angle_increment;
    if !(inc.is_finite() && inc != 0.0) {
        return Some(format!("angle_increment is {inc}"));
    }
    if inc.abs() < MIN_ANGLE_INCREMENT {
        return Some(format!(
            "angle_increment is {inc} rad, finer than {MIN_ANGLE_INCREMENT} (every beam would point the same way)"
        ));
    }
    let span = f64::from(inc.abs()) * (msg.ranges.len().saturating_sub(1)) as f64;
    if span > std::f64::consts::TAU * (1.0 + 1e-6) {
        return Some(format!(
            "angle_increment {inc} rad over {} beams spans {span:.6e} rad, more than a full turn",
            msg.ranges.len()
        ));
    }
    if !msg.angle_min.is_finite() {
        return Some(format!("angle_min is {}", msg.angle_min));
    }
    if msg.range_min.is_nan() || msg.range_max.is_nan() {
        return Some(format!(
            "range_min {} / range_max {}: a range limit is NaN",
            msg.range_min, msg.range_max
        ));
    }
    None
}

/// Why an orientation is not a rotation, if it is not: its squared norm is
/// not finite or is off 1 by more than 0.01, the tolerance beyond which tf2
/// refuses a quaternion (`QUATERNION_NORMALIZATION_TOLERANCE`). A zero
/// quaternion would read as heading 0.
pub fn quaternion_problem(q: &ros2::Quaternion) -> Option<String> {
    let n2 = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w;
    if !n2.is_finite() || (n2 - 1.0).abs() > 0.01 {
        return Some(format!(
            "orientation ({}, {}, {}, {}) has squared norm {n2}, not 1: not a rotation",
            q.x, q.y, q.z, q.w
        ));
    }
    None
}

fn decode<'a>(
    channel: &ChannelState,
    index: u64,
    log_time: u64,
    payload: &'a [u8],
    laser_frame: &str,
    pose_mode: bool,
    path: &Path,
) -> Result<Decoded<'a>, RecordingError> {
    let decode_error = |problem: String| RecordingError::Decode {
        path: path.to_path_buf(),
        topic: channel.topic.clone(),
        message_index: index,
        log_time_ns: log_time,
        problem,
    };
    match channel.kind {
        Kind::Other => Ok(Decoded::Nothing),
        Kind::Scan => {
            let msg: LaserScanMsg = ros2::from_cdr(payload).map_err(decode_error)?;
            let bad = |p: String| Err(invalid(path, channel, index, log_time, p));
            if msg.ranges.is_empty() {
                return bad("scan has no beams".into());
            }
            if let Some(problem) = scan_geometry_problem(&msg) {
                return bad(problem);
            }
            let Some(stamp_ns) = msg.header.stamp.to_ns() else {
                return bad(format!(
                    "header stamp {:?} is not a time after the epoch",
                    msg.header.stamp
                ));
            };
            Ok(Decoded::Scan(LaserScan {
                stamp_ns,
                frame_id: msg.header.frame_id,
                angle_min: msg.angle_min,
                angle_increment: msg.angle_increment,
                range_min: msg.range_min,
                range_max: msg.range_max,
                ranges: msg.ranges,
                // Filled in when paired.
                pose: Pose2::default(),
            }))
        }
        Kind::Pose => {
            let msg: PoseStampedMsg = ros2::from_cdr(payload).map_err(decode_error)?;
            let p = msg.pose;
            if let Some(problem) = quaternion_problem(&p.orientation) {
                return Err(invalid(path, channel, index, log_time, problem));
            }
            let pose = Pose2::new(p.position.x, p.position.y, p.orientation.yaw());
            if !pose.is_finite() {
                return Err(invalid(
                    path,
                    channel,
                    index,
                    log_time,
                    format!("pose is not finite: {pose:?}"),
                ));
            }
            Ok(Decoded::Pose(pose))
        }
        Kind::TfStatic if pose_mode => Ok(Decoded::Nothing),
        Kind::Tf | Kind::TfStatic if !pose_mode => {
            let is_static = channel.kind == Kind::TfStatic;
            // Read once, kept on the stack: a robot's `/tf` message holds a
            // transform or two.
            if let Some(mut inplace) = TfInPlace::new(payload) {
                if inplace.left as usize <= IN_PLACE_TRANSFORMS {
                    let mut transforms = [None; IN_PLACE_TRANSFORMS];
                    let (mut n, mut usable) = (0, true);
                    for t in inplace.by_ref() {
                        // A transform that does not parse ends the reading.
                        usable &= t.is_some();
                        transforms[n] = t;
                        n += 1;
                    }
                    if usable {
                        return Ok(Decoded::TransformsInPlace {
                            is_static,
                            transforms,
                            n,
                        });
                    }
                }
            }
            // Anything else (big-endian, a bad transform, a cut message):
            // decoded in full, and described.
            let msg: TfMessage = ros2::from_cdr(payload).map_err(decode_error)?;
            let mut problem = None;
            let mut transforms = Vec::with_capacity(msg.transforms.len());
            for t in msg.transforms {
                let tr = t.transform;
                let q = tr.rotation;
                let transform = Transform3 {
                    translation: [tr.translation.x, tr.translation.y, tr.translation.z],
                    rotation: [q.x, q.y, q.z, q.w],
                };
                let bad = if let Some(p) = quaternion_problem(&q) {
                    Some(p)
                } else if !transform.is_finite() {
                    Some(format!("transform is not finite: {transform:?}"))
                } else {
                    t.header.stamp.to_ns().is_none().then(|| {
                        format!(
                            "header stamp {:?} is not a time after the epoch",
                            t.header.stamp
                        )
                    })
                };
                match (bad, t.header.stamp.to_ns()) {
                    (None, Some(stamp)) => {
                        // Normalised: tf2 accepts a norm off 1 by up to 1 %.
                        let n = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
                        let transform = Transform3 {
                            rotation: transform.rotation.map(|v| v / n),
                            ..transform
                        };
                        transforms.push((t.header.frame_id, t.child_frame_id, stamp, transform));
                    }
                    (bad, _) => {
                        let what = format!(
                            "transform `{}` → `{}`: {}",
                            t.header.frame_id,
                            t.child_frame_id,
                            bad.unwrap_or_default()
                        );
                        problem
                            .get_or_insert_with(|| invalid(path, channel, index, log_time, what));
                    }
                }
            }
            Ok(Decoded::Transforms {
                is_static: channel.kind == Kind::TfStatic,
                transforms,
                problem,
            })
        }
        Kind::Tf | Kind::TfStatic => {
            let msg: TfMessage = ros2::from_cdr(payload).map_err(decode_error)?;
            let Some(t) = msg
                .transforms
                .iter()
                .find(|t| t.child_frame_id == laser_frame)
            else {
                return Ok(Decoded::Nothing);
            };
            let tr = t.transform;
            if let Some(problem) = quaternion_problem(&tr.rotation) {
                return Err(invalid(path, channel, index, log_time, problem));
            }
            let pose = Pose2::new(tr.translation.x, tr.translation.y, tr.rotation.yaw());
            if !pose.is_finite() {
                return Err(invalid(
                    path,
                    channel,
                    index,
                    log_time,
                    format!("transform is not finite: {pose:?}"),
                ));
            }
            Ok(Decoded::Pose(pose))
        }
    }
}

impl Iterator for McapScanReader {
    type Item = Result<LaserScan, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.ready.is_empty() {
            self.pump();
        }
        self.ready.pop_front()
    }
}

fn summary_of(data: &FileBytes, path: &Path) -> Result<McapSummary, RecordingError> {
    if let Some((schemas, channels, stats)) = records::summary_section(data) {
        let schema_of: HashMap<u16, &records::SchemaRecord> =
            schemas.iter().map(|s| (s.id, s)).collect();
        let counts: HashMap<u16, u64> = stats.channel_message_counts.iter().copied().collect();
        let mut out: Vec<ChannelSummary> = channels
            .iter()
            .map(|c| {
                let s = schema_of.get(&c.schema_id);
                ChannelSummary {
                    id: c.id,
                    topic: c.topic.clone(),
                    schema_name: s.map(|s| s.name.clone()).unwrap_or_default(),
                    schema_encoding: s.map(|s| s.encoding.clone()).unwrap_or_default(),
                    message_encoding: c.message_encoding.clone(),
                    message_count: counts.get(&c.id).copied().unwrap_or(0),
                }
            })
            .collect();
        out.sort_by(|a, b| a.topic.cmp(&b.topic).then(a.id.cmp(&b.id)));
        let has = stats.message_count > 0;
        return Ok(McapSummary {
            channels: out,
            message_count: stats.message_count,
            start_time_ns: has.then_some(stats.message_start_time),
            end_time_ns: has.then_some(stats.message_end_time),
        });
    }
    // No usable summary section: count by reading everything.
    let mut walker = RecordWalker::new();
    let mut channels = Channels::default();
    let (mut start, mut end, mut total) = (None::<u64>, None::<u64>, 0u64);
    let mut released = 0;
    loop {
        // What the walk has passed need not stay resident (a big file).
        released = data.release(released, walker.consumed() as usize);
        let Some(rec) = walker.next(data, path) else {
            break;
        };
        let rec = rec?;
        match rec.opcode {
            op::SCHEMA | op::CHANNEL => channels.add(&rec, None, path)?,
            op::MESSAGE => {
                let (header, _) =
                    records::parse_message(rec.body).ok_or_else(|| RecordingError::Corrupt {
                        path: path.to_path_buf(),
                        offset: rec.offset,
                        problem: format!(
                            "message record at {} is shorter than its header",
                            rec.place()
                        ),
                    })?;
                if let Some(c) = channels.channels.get_mut(&header.channel_id) {
                    c.messages += 1;
                }
                total += 1;
                start = Some(start.map_or(header.log_time, |s| s.min(header.log_time)));
                end = Some(end.map_or(header.log_time, |e| e.max(header.log_time)));
            }
            _ => {}
        }
    }
    let mut out: Vec<ChannelSummary> = channels
        .channels
        .iter()
        .map(|(id, c)| ChannelSummary {
            id: *id,
            topic: c.topic.clone(),
            schema_name: c.schema_name.clone(),
            schema_encoding: c.schema_encoding.clone(),
            message_encoding: c.message_encoding.clone(),
            message_count: c.messages,
        })
        .collect();
    out.sort_by(|a, b| a.topic.cmp(&b.topic).then(a.id.cmp(&b.id)));
    Ok(McapSummary {
        channels: out,
        message_count: total,
        start_time_ns: start,
        end_time_ns: end,
    })
}

/// Channels, message counts and time span of an MCAP file.
pub fn read_summary(path: &Path) -> Result<McapSummary, RecordingError> {
    read_summary_named(path, path)
}

/// [`read_summary`] of `file`, named `path` in errors (a decompressed
/// temporary file is named by its compressed file).
pub fn read_summary_named(file: &Path, path: &Path) -> Result<McapSummary, RecordingError> {
    let data = open_bytes_named(file, path)?;
    summary_of(&data, path)
}

/// The last message on JSON channel `topic` (e.g. `/ground_truth`), parsed;
/// `None` when the file has no message on that topic.
pub fn read_json_channel(
    path: &Path,
    topic: &str,
) -> Result<Option<serde_json::Value>, RecordingError> {
    // A file of a zstd file-mode bag (`x_0.mcap.zstd`): read decompressed.
    let temp = if path
        .to_string_lossy()
        .to_ascii_lowercase()
        .ends_with(".zstd")
    {
        let (temp, cut) = crate::compressed::decompress_to_temp(path)?;
        if let Some(e) = cut {
            return Err(e);
        }
        Some(temp)
    } else {
        None
    };
    let data = open_bytes_named(temp.as_ref().map_or(path, |t| t.path()), path)?;
    let mut walker = RecordWalker::new();
    let mut channels = Channels::with_fallback(&data);
    let mut last: Option<(u64, u64, Vec<u8>)> = None;
    let mut released = 0;
    loop {
        released = data.release(released, walker.consumed() as usize);
        let Some(rec) = walker.next(&data, path) else {
            break;
        };
        let rec = rec?;
        match rec.opcode {
            op::SCHEMA | op::CHANNEL => channels.add(&rec, None, path)?,
            op::MESSAGE => {
                let Some((header, payload)) = records::parse_message(rec.body) else {
                    continue;
                };
                if !channels.channels.contains_key(&header.channel_id) {
                    channels.adopt_from_summary(header.channel_id, None, path);
                }
                let Some(c) = channels.channels.get_mut(&header.channel_id) else {
                    continue;
                };
                if c.topic == topic {
                    let index = c.messages;
                    if c.message_encoding != "json" {
                        return Err(RecordingError::WrongSchema {
                            path: path.to_path_buf(),
                            topic: topic.to_string(),
                            expected: "a JSON channel".into(),
                            found: c.schema_name.clone(),
                            encoding: c.message_encoding.clone(),
                        });
                    }
                    let mut buf = last.take().map(|(_, _, b)| b).unwrap_or_default();
                    buf.clear();
                    buf.extend_from_slice(payload);
                    last = Some((index, header.log_time, buf));
                }
                c.messages += 1;
            }
            _ => {}
        }
    }
    let Some((index, log_time, mut bytes)) = last else {
        return Ok(None);
    };
    // A message-mode bag compresses the message (JSON never starts so).
    if bytes.starts_with(&[0x28, 0xB5, 0x2F, 0xFD]) {
        let mut out = Vec::new();
        let mut d = zstd::bulk::Decompressor::new().map_err(|e| RecordingError::io(path, e))?;
        crate::compressed::decompress_message(&mut d, &bytes, &mut out).map_err(|problem| {
            RecordingError::Decode {
                path: path.to_path_buf(),
                topic: topic.to_string(),
                message_index: index,
                log_time_ns: log_time,
                problem,
            }
        })?;
        bytes = out;
    }
    serde_json::from_slice(&bytes)
        .map(Some)
        .map_err(|e| RecordingError::Decode {
            path: path.to_path_buf(),
            topic: topic.to_string(),
            message_index: index,
            log_time_ns: log_time,
            problem: e.to_string(),
        })
}

#[cfg(test)]
mod in_place_tests {
    use super::*;
    use crate::mcap_io::ros2::{Header, Quaternion, Time, Transform, TransformStamped, Vector3};

    fn stamped(parent: &str, child: &str, sec: i32, q: Quaternion) -> TransformStamped {
        TransformStamped {
            header: Header {
                stamp: Time { sec, nanosec: 7 },
                frame_id: parent.into(),
            },
            child_frame_id: child.into(),
            transform: Transform {
                translation: Vector3 {
                    x: 1.5,
                    y: -2.0,
                    z: 0.25,
                },
                rotation: q,
            },
        }
    }

    /// The in-place reader gives what the full decoder gives, and leaves
    /// what it cannot use (a bad rotation, a cut message) to it.
    #[test]
    fn tf_in_place_reads_as_the_full_decoder_and_leaves_the_rest() {
        let q = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.6,
            w: 0.805,
        };
        let msg = TfMessage {
            transforms: vec![
                stamped("/map", "odom", 10, q),
                stamped("odom", "a_longer_frame_name", 11, Quaternion::from_yaw(0.3)),
                stamped("", "x", 0, Quaternion::from_yaw(-2.0)),
            ],
        };
        let payload = ros2::to_cdr(&msg, 256).unwrap();
        let fast: Vec<_> = TfInPlace::new(&payload)
            .unwrap()
            .map(|t| t.expect("usable"))
            .collect();
        assert_eq!(fast.len(), 3);
        for (f, m) in fast.iter().zip(&msg.transforms) {
            assert_eq!(f.parent, m.header.frame_id);
            assert_eq!(f.child, m.child_frame_id);
            assert_eq!(Some(f.stamp_ns), m.header.stamp.to_ns());
            let r = m.transform.rotation;
            let n = (r.x * r.x + r.y * r.y + r.z * r.z + r.w * r.w).sqrt();
            assert_eq!(f.transform.rotation, [r.x / n, r.y / n, r.z / n, r.w / n]);
            assert_eq!(f.transform.translation, [1.5, -2.0, 0.25]);
        }
        // Cut anywhere: never more than a prefix, and no panic.
        for cut in 0..payload.len() {
            if let Some(t) = TfInPlace::new(&payload[..cut]) {
                let parsed: Vec<_> = t.collect();
                assert!(parsed.last().is_none_or(|l| l.is_none()), "cut {cut}");
            }
        }
        // A zero quaternion is not a rotation: the full decoder describes it.
        let bad = TfMessage {
            transforms: vec![stamped(
                "map",
                "odom",
                1,
                Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 0.0,
                },
            )],
        };
        let payload = ros2::to_cdr(&bad, 256).unwrap();
        assert!(TfInPlace::new(&payload).unwrap().any(|t| t.is_none()));
    }

    #[test]
    fn a_message_with_an_unusable_transform_goes_to_the_full_decoder() {
        let (tf, _) = ChannelState::new(
            "/tf".into(),
            ros2::TF_MESSAGE.into(),
            "ros2msg".into(),
            ros2::MESSAGE_ENCODING.into(),
            Some(&ScanTopics::default()),
            Path::new("x.mcap"),
        );
        let decoded = |msg: &TfMessage| {
            let payload = ros2::to_cdr(msg, 512).unwrap();
            match decode(&tf, 0, 0, &payload, "laser", false, Path::new("x.mcap")).unwrap() {
                Decoded::TransformsInPlace { n, .. } => Ok(n),
                Decoded::Transforms {
                    transforms,
                    problem,
                    ..
                } => Err((transforms.len(), problem.map(|p| p.to_string()))),
                _ => panic!("a TFMessage decodes to transforms"),
            }
        };
        let good = |k: i32| stamped("map", "odom", k, Quaternion::from_yaw(0.1));
        let zero = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
        // Usable: read in place, once, up to the stack's room.
        let two = TfMessage {
            transforms: vec![good(1), good(2)],
        };
        assert_eq!(decoded(&two), Ok(2));
        // One unusable, after a good one: the full decoder keeps the good
        // one and names the other.
        let mixed = TfMessage {
            transforms: vec![good(1), stamped("odom", "base_link", 2, zero)],
        };
        let (kept, problem) = decoded(&mixed).unwrap_err();
        assert_eq!(kept, 1);
        assert!(problem.unwrap().contains("`odom` → `base_link`"));
        // More than the stack holds: the full decoder, all kept.
        let many = TfMessage {
            transforms: (0..IN_PLACE_TRANSFORMS as i32 + 3).map(good).collect(),
        };
        assert_eq!(decoded(&many), Err((IN_PLACE_TRANSFORMS + 3, None)));
    }
}

#[cfg(all(test, target_os = "linux"))]
mod release_tests {
    use super::*;

    /// Pages of `addr..addr + len` mapped into this process, from
    /// `/proc/self/pagemap` (bit 63: present; readable without privileges).
    fn mapped_pages(addr: usize, len: usize) -> usize {
        use std::io::{Read, Seek, SeekFrom};
        let mut f = std::fs::File::open("/proc/self/pagemap").unwrap();
        f.seek(SeekFrom::Start((addr / 4096 * 8) as u64)).unwrap();
        let mut entries = vec![0u8; len / 4096 * 8];
        f.read_exact(&mut entries).unwrap();
        entries
            .chunks_exact(8)
            .filter(|e| u64::from_le_bytes((*e).try_into().unwrap()) >> 63 == 1)
            .count()
    }

    #[test]
    fn pages_read_and_released_stay_released_to_the_end_of_the_file() {
        // Written in large writes, as the decompressor writes its temporary
        // file, so that the page cache may hold it in large folios.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("big.bin");
        let len = 64usize << 20;
        {
            use std::io::Write;
            let mut f = std::fs::File::create(&path).unwrap();
            let block = vec![0x5au8; 1 << 20];
            for _ in 0..len >> 20 {
                f.write_all(&block).unwrap();
            }
        }
        let bytes = open_bytes_named(&path, &path).unwrap();
        assert!(matches!(bytes, FileBytes::Mapped(_)));
        let addr = bytes.as_ptr() as usize;
        // Read front to back in records of an odd size, releasing after
        // each as the walker does (so release points fall inside folios).
        let record = 3001;
        let (mut released, mut sum, mut peak) = (0usize, 0u64, 0usize);
        for at in (0..len - record).step_by(record) {
            sum += bytes[at..at + record]
                .iter()
                .map(|&b| b as u64)
                .sum::<u64>();
            released = bytes.release(released, at + record);
            if at / record % 300 == 0 {
                peak = peak.max(mapped_pages(addr, len));
            }
        }
        let records = (len - record).div_ceil(record);
        assert_eq!(sum, 0x5a * (records * record) as u64);
        // Everything before the last release's reach back was given back,
        // however the kernel mapped its folios on the reads after each
        // release (before the reach back, about 100 KiB a release stayed).
        let behind = released.saturating_sub(RELEASE_REACH_BACK) / 4096 * 4096;
        assert!(behind >= len / 2, "released only up to {released} of {len}");
        let stale = mapped_pages(addr, behind);
        assert_eq!(stale, 0, "{stale} page(s) before {behind} still mapped");
        let bound = (2 * RELEASE_STEP + RELEASE_REACH_BACK) / 4096;
        assert!(
            peak <= bound,
            "{peak} pages mapped at the peak (at most {bound})"
        );
    }
}
