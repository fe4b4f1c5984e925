//! Replaying a recording's scans as the scan reader does: which topic,
//! which remaps, which poses, a clock that never goes back, and the passes
//! over a recording that is never held in memory. The scan reader sends
//! what it replays; the label aggregator reads the same scans again for
//! `labels.mcap`, with the same options.

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use crate::{bag, mcap_io, CarmenReader, LaserScan, McapScanReader, McapSummary, RecordingError};

/// How a recording is replayed (the scan reader's flags that choose what
/// is read, not how fast).
#[derive(Debug, Clone, Default)]
pub struct ReplayOptions {
    /// `.mcap` or `.db3`, a rosbag2 folder, or a CARMEN `.log[.gz]`.
    pub recording: PathBuf,
    /// `FROM:=TO` topic renames.
    pub remap: Vec<String>,
    /// The LaserScan topic (after the renames), when there are several.
    pub scan_topic: Option<String>,
    /// Only these topics (as recorded); empty: all.
    pub topics: Vec<String>,
    /// The fixed frame of poses composed from `/tf`.
    pub fixed_frame: Option<String>,
}

/// What stops a replay.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The recording could not be read (`context` says which and where).
    #[error("{context}")]
    Recording {
        context: String,
        #[source]
        source: RecordingError,
    },
    /// The options do not fit the recording (a topic it lacks, a bad remap).
    #[error("{0}")]
    Options(String),
    /// A bag that holds no scan that can be read.
    #[error("{recording}: no readable scan ({first})")]
    NoReadableScan { recording: String, first: String },
}

fn reading(context: impl Into<String>) -> impl FnOnce(RecordingError) -> ReplayError {
    let context = context.into();
    move |source| ReplayError::Recording { context, source }
}

/// `--start-offset`, `--playback-duration`: a finite number of seconds, 0 or more.
pub fn parse_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        Ok(v) => Err(format!(
            "expected a finite number of seconds, 0 or more, not {v}"
        )),
        Err(_) => Err(format!("'{s}' is not a number of seconds")),
    }
}

/// The typical step between two scans' stamps: the median of the forward
/// steps, read in one pass with memory that does not grow with the log.
/// Steps are counted in buckets 1/64 of a power of two wide (exact below 64
/// ns), and the median's bucket gives its smallest step seen, so the typical
/// step is always one the log has.
#[derive(Default)]
pub struct StepSurvey {
    /// Bucket → (steps in it, smallest step).
    buckets: std::collections::BTreeMap<u32, (u64, u64)>,
    forward: u64,
    prev: Option<u64>,
    /// Scans seen.
    pub scans: u64,
    /// Steps that went back.
    pub backward: u64,
    /// The first scan's stamp.
    pub first_stamp: Option<u64>,
}

fn step_bucket(step: u64) -> u32 {
    if step < 64 {
        return step as u32;
    }
    let e = 63 - step.leading_zeros(); // floor(log2), at least 6
    let mantissa = (step >> (e - 6)) & 63;
    64 + (e - 6) * 64 + mantissa as u32
}

impl StepSurvey {
    pub fn add(&mut self, stamp: u64) {
        self.scans += 1;
        self.first_stamp.get_or_insert(stamp);
        if let Some(prev) = self.prev {
            if stamp >= prev {
                let step = stamp - prev;
                let b = self.buckets.entry(step_bucket(step)).or_insert((0, step));
                b.0 += 1;
                b.1 = b.1.min(step);
                self.forward += 1;
            } else {
                self.backward += 1;
            }
        }
        self.prev = Some(stamp);
    }

    /// Buckets in use: at most 64 per power of two, whatever the log's length.
    pub fn buckets(&self) -> usize {
        self.buckets.len()
    }

    /// The median forward step (0 when no step goes forward).
    pub fn typical(&self) -> u64 {
        let rank = self.forward / 2;
        let mut below = 0;
        for &(count, smallest) in self.buckets.values() {
            if below + count > rank {
                return smallest;
            }
            below += count;
        }
        0
    }
}

/// Recording time of each scan as it comes, in log order, from 0: the
/// stamps' steps, with a step that goes back (a clock reset, a merged log)
/// taken as the recording's typical step instead, so that every scan is
/// replayed in log order and paced.
pub struct ReplayClock {
    typical: u64,
    prev: Option<u64>,
    t: u64,
}

impl ReplayClock {
    pub fn new(typical: u64) -> ReplayClock {
        ReplayClock {
            typical,
            prev: None,
            t: 0,
        }
    }

    /// The recording time of the next scan, stamped `stamp`.
    pub fn next(&mut self, stamp: u64) -> u64 {
        if let Some(prev) = self.prev {
            let step = if stamp >= prev {
                stamp - prev
            } else {
                self.typical
            };
            self.t = self.t.saturating_add(step);
        }
        self.prev = Some(stamp);
        self.t
    }
}

/// [`ReplayClock`] over a whole list of stamps: the times, and the number
/// of steps that went back.
pub fn replay_times(stamps: &[u64]) -> (Vec<u64>, usize) {
    let mut survey = StepSurvey::default();
    stamps.iter().for_each(|&s| survey.add(s));
    let mut clock = ReplayClock::new(survey.typical());
    let times = stamps.iter().map(|&s| clock.next(s)).collect();
    (times, survey.backward as usize)
}

/// Where the scans come from, read again on every pass: a recording is never
/// held in memory, so the scan reader's memory does not grow with it (an
/// MCAP or sqlite3 bag of several GB replays in the same few MiB as a short
/// one; see `lintel bench big-recording`).
pub enum ScanSource {
    /// A bag (MCAP or sqlite3, one file or split), posed as it is read.
    Bag {
        recording: PathBuf,
        /// The first message's log time (ns), when the summary says.
        start_ns: Option<u64>,
        files: bag::RecordingFiles,
        topics: mcap_io::ScanTopics,
        tf_options: mcap_io::TfOptions,
    },
    Carmen(PathBuf),
}

impl ScanSource {
    pub fn open(args: &ReplayOptions) -> Result<ScanSource, ReplayError> {
        // A rosbag2 folder is read as its files (MCAP or sqlite3, one or split).
        let files = bag::resolve_bag(&args.recording)
            .map_err(reading(format!("opening {}", args.recording.display())))?;
        if files.storage != bag::Storage::Other {
            let mut topics = topics(&args.remap)?;
            // Without a summary (a cut file) the reader finds out what it has.
            let summary = bag::read_recording_summary(&files).ok();
            if let Some(summary) = &summary {
                topics.scan = choose_scan_topic(
                    &args.recording,
                    summary,
                    &args.remap,
                    args.scan_topic.as_deref(),
                )?;
            }
            if !args.topics.is_empty() {
                check_topics(&topics.scan, &args.topics).map_err(ReplayError::Options)?;
                topics.only = Some(args.topics.clone());
            }
            // A zstd file-mode bag whose summary was read was decompressed
            // whole for it, every file: opening it again to check would
            // only decompress the first once more.
            let checked = summary.is_some() && files.compression == bag::Compression::ZstdFile;
            let source = ScanSource::Bag {
                recording: args.recording.clone(),
                start_ns: summary.and_then(|s| s.start_time_ns),
                files,
                topics,
                tf_options: mcap_io::TfOptions {
                    fixed_frame: args.fixed_frame.clone(),
                    ..Default::default()
                },
            };
            // Opened once here so a missing or foreign file is an error
            // before anything starts.
            if !checked {
                source.open_bag()?;
            }
            Ok(source)
        } else {
            let path = &args.recording;
            if let Some(t) = &args.scan_topic {
                return Err(ReplayError::Options(format!(
                    "--scan-topic {t}: {} is a CARMEN log, it has no topics",
                    path.display()
                )));
            }
            if !args.topics.is_empty() {
                return Err(ReplayError::Options(format!(
                    "--topics {}: {} is a CARMEN log, it has no topics",
                    args.topics.join(" "),
                    path.display()
                )));
            }
            CarmenReader::open(path).map_err(reading(format!("reading {}", path.display())))?;
            Ok(ScanSource::Carmen(path.clone()))
        }
    }

    fn open_bag(&self) -> Result<McapScanReader, ReplayError> {
        let ScanSource::Bag {
            recording,
            files,
            topics,
            tf_options,
            ..
        } = self
        else {
            unreachable!("open_bag on a bag source");
        };
        McapScanReader::open_files(recording, files.clone(), topics, tf_options.clone())
            .map_err(reading(format!("opening {}", recording.display())))
    }

    /// One pass over the scans, in log order. A bag's unreadable parts (a
    /// bad chunk, a cut end) are skipped: [`survey`](Self::survey) reported them.
    #[allow(clippy::type_complexity)]
    pub fn pass(
        &self,
    ) -> Result<Box<dyn Iterator<Item = Result<Cow<'_, LaserScan>, ReplayError>> + '_>, ReplayError>
    {
        Ok(match self {
            ScanSource::Bag { recording, .. } => {
                let reader = self.open_bag()?;
                let shown = recording.display().to_string();
                Box::new(reader.filter_map(move |r| match r {
                    Ok(s) => Some(Ok(Cow::Owned(s))),
                    Err(e) if e.is_data_loss() => None,
                    Err(e) => Some(Err(reading(format!("reading {shown}"))(e))),
                }))
            }
            ScanSource::Carmen(path) => {
                let reader = CarmenReader::open(path)
                    .map_err(reading(format!("reading {}", path.display())))?;
                let shown = path.display().to_string();
                Box::new(reader.map(move |r| {
                    r.map(Cow::Owned)
                        .map_err(|e| reading(format!("reading {shown}"))(e))
                }))
            }
        })
    }

    /// A first pass: how many scans, and their steps, and the error that
    /// cut a bag short (a truncated file still yields the scans before the
    /// cut). A recording that cannot be read fails here, before any scan is
    /// sent.
    pub fn survey(&self) -> Result<(StepSurvey, Option<String>), ReplayError> {
        let mut survey = StepSurvey::default();
        let ScanSource::Bag { recording, .. } = self else {
            for scan in self.pass()? {
                survey.add(scan?.stamp_ns);
            }
            return Ok((survey, None));
        };
        let mut reader = self.open_bag()?;
        // A damaged part (a bad chunk, one bad message) costs what it holds, not
        // the rest of the recording: read on, count, report.
        let (mut lost, mut first_loss): (usize, Option<String>) = (0, None);
        for item in reader.by_ref() {
            match item {
                Ok(s) => survey.add(s.stamp_ns),
                Err(e) if e.is_data_loss() => {
                    lost += 1;
                    first_loss.get_or_insert_with(|| e.to_string());
                }
                Err(e) => return Err(reading(format!("reading {}", recording.display()))(e)),
            }
        }
        warn_about(recording, &reader);
        let cut = match first_loss {
            Some(first) if survey.scans == 0 => {
                return Err(ReplayError::NoReadableScan {
                    recording: recording.display().to_string(),
                    first,
                })
            }
            Some(e) if lost > 1 => Some(format!("{e} (and {} more unreadable parts)", lost - 1)),
            other => other,
        };
        Ok((survey, cut))
    }
}

impl ScanSource {
    /// How long (ns) after the recording's first message its first scan
    /// comes: `--start-offset` counts from the first message, the replay
    /// clock from the first scan. 0 for a CARMEN log, or when the stamps
    /// are not on the log-time clock (more than an hour apart).
    pub fn first_scan_lead_ns(&self, first_scan_stamp: Option<u64>) -> u64 {
        match (self, first_scan_stamp) {
            (
                ScanSource::Bag {
                    start_ns: Some(start),
                    ..
                },
                Some(first),
            ) if first >= *start && first - start < 3_600_000_000_000 => first - start,
            _ => 0,
        }
    }
}

/// The recording topic read as the scans: the LaserScan topic named
/// `chosen` after `--remap`, or `/scan`; an error listing the LaserScan
/// topics when that one is missing.
pub fn choose_scan_topic(
    recording: &Path,
    summary: &McapSummary,
    remap: &[String],
    chosen: Option<&str>,
) -> Result<String, ReplayError> {
    let renamed = |topic: &str| -> String {
        remap
            .iter()
            .filter_map(|r| r.split_once(":="))
            .find(|(from, _)| *from == topic)
            .map_or(topic.to_string(), |(_, to)| to.to_string())
    };
    let mut scans: Vec<(String, String)> = summary
        .channels
        .iter()
        .filter(|c| c.schema_name == mcap_io::ros2::LASER_SCAN)
        .map(|c| (c.topic.clone(), renamed(&c.topic)))
        .collect();
    scans.dedup();
    let listed = || {
        scans
            .iter()
            .map(|(from, to)| {
                if from == to {
                    from.clone()
                } else {
                    format!("{from} (as {to})")
                }
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    let want = chosen.unwrap_or("/scan");
    if let Some((from, _)) = scans.iter().find(|(_, to)| to == want) {
        return Ok(from.clone());
    }
    if scans.is_empty() {
        if chosen.is_some() {
            return Err(ReplayError::Options(format!(
                "{}: --scan-topic {want}: the recording has no LaserScan topic",
                recording.display()
            )));
        }
        // Nothing to choose from: the reader says what is missing.
        return topics(remap).map(|t| t.scan);
    }
    Err(ReplayError::Options(match chosen {
        Some(_) => format!(
            "{}: no LaserScan topic `{want}`; its LaserScan topics: {}",
            recording.display(),
            listed()
        ),
        None if scans.len() > 1 => format!(
            "{}: {} LaserScan topics and none is `/scan`: choose one with --scan-topic TOPIC (or --remap TOPIC:=/scan): {}",
            recording.display(),
            scans.len(),
            listed()
        ),
        None => format!(
            "{}: no LaserScan topic `/scan`; its LaserScan topic is {}: replay it with --scan-topic {} or --remap {}:=/scan",
            recording.display(),
            listed(),
            scans[0].1,
            scans[0].0
        ),
    }))
}

/// `--topics`: the scan topic (as recorded) must be among them, or nothing
/// would be replayed.
pub fn check_topics(scan_topic: &str, topics: &[String]) -> Result<(), String> {
    if topics.iter().any(|t| t == scan_topic) {
        return Ok(());
    }
    Err(format!(
        "--topics {}: the scan topic `{scan_topic}` is not among them, so nothing would be replayed: add it (topics are named as recorded, before --remap)",
        topics.join(" ")
    ))
}

/// What the reader tolerated is not an error, but the user hears of it (as
/// from `lintel segment`; backward times are the replay's to count).
fn warn_about(recording: &Path, reader: &McapScanReader) {
    let st = reader.stats();
    for (n, what) in [
        (
            st.scans_before_first_pose,
            "before the first pose (given the first pose)",
        ),
        (
            st.scans_without_next_pose,
            "without a later pose to interpolate to (given the latest pose)",
        ),
    ] {
        if n > 0 {
            eprintln!("warning: {}: {n} scan(s) {what}", recording.display());
        }
    }
    if let Some(e) = reader.first_transform_error() {
        eprintln!(
            "warning: {}: {} scan(s) left out, their pose could not be composed from the transforms (first: {e})",
            recording.display(),
            st.scans_without_transform
        );
    }
    if st.fixed_frame_is_odom {
        eprintln!(
            "note: {}: no `map` frame in the transforms: scan poses are in `odom`",
            recording.display()
        );
    }
}

/// Topics after `--remap FROM:=TO` rules (`/front:=/scan` reads `/front` as the scan topic).
pub fn topics(remap: &[String]) -> Result<mcap_io::ScanTopics, ReplayError> {
    let mut t = mcap_io::ScanTopics::default();
    for rule in remap {
        let (from, to) = rule
            .split_once(":=")
            .ok_or_else(|| ReplayError::Options(format!("--remap '{rule}': expected FROM:=TO")))?;
        match to {
            "/scan" => t.scan = from.to_string(),
            "/pose" => t.pose = from.to_string(),
            "/tf" => t.tf = from.to_string(),
            "/tf_static" => t.tf_static = from.to_string(),
            other => {
                return Err(ReplayError::Options(format!(
                    "--remap '{rule}': lintel reads /scan, /pose, /tf and /tf_static, not '{other}'"
                )))
            }
        }
    }
    Ok(t)
}
