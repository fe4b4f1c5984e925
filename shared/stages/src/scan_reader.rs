//! `scan-reader`: replays a recording into the graph, with the flags robotics
//! users know from `ros2 bag play`.

use std::borrow::Cow;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use bus::Node;
use recordings::LaserScan;
use wire::{ScanHeader, Scans};

#[derive(clap::Parser, Debug, Clone)]
#[command(
    name = "scan-reader",
    about = "Replay a laser recording (MCAP or CARMEN log) into the graph"
)]
pub struct Args {
    /// The recording: `.mcap` or `.db3` (ROS 2 LaserScan + pose or TF), a rosbag2
    /// folder of such files, or a CARMEN `.log[.gz]`.
    #[arg(long)]
    pub recording: PathBuf,
    /// Playback rate: 1 = real time, 0 = as fast as possible.
    #[arg(long, default_value_t = 0.0, value_parser = parse_rate)]
    pub rate: f64,
    /// Play the recording again and again until stopped.
    #[arg(long = "loop")]
    pub loop_playback: bool,
    /// Skip the first SECONDS of the recording, counted from its first
    /// message (as `ros2 bag play --start-offset`).
    #[arg(long, default_value_t = 0.0, value_name = "SECONDS", allow_negative_numbers = true, value_parser = parse_seconds)]
    pub start_offset: f64,
    /// Play only SECONDS of recording time (after the start offset).
    #[arg(long = "playback-duration", alias = "duration", value_name = "SECONDS", allow_negative_numbers = true, value_parser = parse_seconds)]
    pub duration: Option<f64>,
    /// Topic remapping `FROM:=TO`, applied to the recording's topic names
    /// first, e.g. `/base_scan:=/scan` reads `/base_scan` as the scan
    /// topic. Repeatable, or several separated by commas.
    #[arg(long, value_name = "FROM:=TO", value_delimiter = ',')]
    pub remap: Vec<String>,
    /// The LaserScan topic to replay (after `--remap`), when the recording
    /// has several; default `/scan`.
    #[arg(long, value_name = "TOPIC")]
    pub scan_topic: Option<String>,
    /// Replay only these topics, as `ros2 bag play --topics`: names as
    /// recorded (before `--remap`); the others are read as if absent. The
    /// scan topic must be one of them; leave `/pose` out to pose the scans
    /// from `/tf` and `/tf_static`. Several, separated by commas or spaces.
    #[arg(long, value_name = "TOPIC", value_delimiter = ',', num_args = 1..)]
    pub topics: Vec<String>,
    /// Print `@progress done total` lines on stdout for the launcher's progress bar.
    #[arg(long)]
    pub progress: bool,
    /// Frame the scan poses are given in when they come from `/tf` (default
    /// `map`, or `odom` when the tree has no `map`).
    #[arg(long, value_name = "FRAME")]
    pub fixed_frame: Option<String>,
}

/// `--rate`: a finite number, 0 or more.
fn parse_rate(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(r) if r.is_finite() && r >= 0.0 => Ok(r),
        Ok(r) => Err(format!(
            "the rate must be a finite number, 0 (as fast as possible) or more, not {r}"
        )),
        Err(_) => Err(format!("'{s}' is not a number")),
    }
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

/// The longest the scan reader sleeps at once while pacing a replay: a stop
/// (the launcher's event, SIGTERM) is seen within this long, at any rate.
pub const PACING_SLICE: Duration = Duration::from_millis(100);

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

/// Sleep until `due` (since `start`) at most [`PACING_SLICE`] at a time,
/// waking at once on the launcher's stop event; `Err(Stopped)` on a stop.
fn pace(node: &Node, start: Instant, due_secs: f64) -> Result<()> {
    loop {
        crate::stopped(node)?;
        let left = due_secs - start.elapsed().as_secs_f64();
        if left.is_nan() || left <= 0.0 {
            return Ok(());
        }
        node.wait(Duration::from_secs_f64(
            left.min(PACING_SLICE.as_secs_f64()),
        ))?;
    }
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
        files: recordings::bag::RecordingFiles,
        topics: recordings::mcap_io::ScanTopics,
        tf_options: recordings::mcap_io::TfOptions,
    },
    Carmen(PathBuf),
}

impl ScanSource {
    pub fn open(args: &Args) -> Result<ScanSource> {
        // A rosbag2 folder is read as its files (MCAP or sqlite3, one or split).
        let files = recordings::bag::resolve_bag(&args.recording)
            .with_context(|| format!("opening {}", args.recording.display()))?;
        if files.storage != recordings::bag::Storage::Other {
            let mut topics = topics(&args.remap)?;
            // Without a summary (a cut file) the reader finds out what it has.
            let summary = recordings::bag::read_recording_summary(&files).ok();
            if let Some(summary) = &summary {
                topics.scan = choose_scan_topic(
                    &args.recording,
                    summary,
                    &args.remap,
                    args.scan_topic.as_deref(),
                )?;
            }
            if !args.topics.is_empty() {
                check_topics(&topics.scan, &args.topics).map_err(|e| anyhow::anyhow!("{e}"))?;
                topics.only = Some(args.topics.clone());
            }
            // A zstd file-mode bag whose summary was read was decompressed
            // whole for it, every file: opening it again to check would
            // only decompress the first once more.
            let checked =
                summary.is_some() && files.compression == recordings::bag::Compression::ZstdFile;
            let source = ScanSource::Bag {
                recording: args.recording.clone(),
                start_ns: summary.and_then(|s| s.start_time_ns),
                files,
                topics,
                tf_options: recordings::mcap_io::TfOptions {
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
                anyhow::bail!(
                    "--scan-topic {t}: {} is a CARMEN log, it has no topics",
                    path.display()
                );
            }
            if !args.topics.is_empty() {
                anyhow::bail!(
                    "--topics {}: {} is a CARMEN log, it has no topics",
                    args.topics.join(" "),
                    path.display()
                );
            }
            recordings::CarmenReader::open(path)
                .with_context(|| format!("reading {}", path.display()))?;
            Ok(ScanSource::Carmen(path.clone()))
        }
    }

    fn open_bag(&self) -> Result<recordings::McapScanReader> {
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
        recordings::McapScanReader::open_files(recording, files.clone(), topics, tf_options.clone())
            .with_context(|| format!("opening {}", recording.display()))
    }

    /// One pass over the scans, in log order. A bag's unreadable parts (a
    /// bad chunk, a cut end) are skipped: [`survey`](Self::survey) reported them.
    pub fn pass(&self) -> Result<Box<dyn Iterator<Item = Result<Cow<'_, LaserScan>>> + '_>> {
        Ok(match self {
            ScanSource::Bag { recording, .. } => {
                let reader = self.open_bag()?;
                let shown = recording.display().to_string();
                Box::new(reader.filter_map(move |r| match r {
                    Ok(s) => Some(Ok(Cow::Owned(s))),
                    Err(e) if e.is_data_loss() => None,
                    Err(e) => Some(Err(
                        anyhow::Error::new(e).context(format!("reading {shown}")),
                    )),
                }))
            }
            ScanSource::Carmen(path) => {
                let reader = recordings::CarmenReader::open(path)
                    .with_context(|| format!("reading {}", path.display()))?;
                let shown = path.display().to_string();
                Box::new(reader.map(move |r| {
                    r.map(Cow::Owned)
                        .with_context(|| format!("reading {shown}"))
                }))
            }
        })
    }

    /// A first pass: how many scans, and their steps, and the error that
    /// cut a bag short (a truncated file still yields the scans before the
    /// cut). A recording that cannot be read fails here, before any scan is
    /// sent.
    pub fn survey(&self) -> Result<(StepSurvey, Option<String>)> {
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
                Err(e) => {
                    return Err(
                        anyhow::Error::new(e).context(format!("reading {}", recording.display()))
                    )
                }
            }
        }
        warn_about(recording, &reader);
        let cut = match first_loss {
            Some(e) if survey.scans == 0 => {
                anyhow::bail!("{}: no readable scan ({e})", recording.display())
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
    recording: &std::path::Path,
    summary: &recordings::McapSummary,
    remap: &[String],
    chosen: Option<&str>,
) -> Result<String> {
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
        .filter(|c| c.schema_name == recordings::mcap_io::ros2::LASER_SCAN)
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
            anyhow::bail!(
                "{}: --scan-topic {want}: the recording has no LaserScan topic",
                recording.display()
            );
        }
        // Nothing to choose from: the reader says what is missing.
        return topics(remap).map(|t| t.scan);
    }
    match chosen {
        Some(_) => anyhow::bail!(
            "{}: no LaserScan topic `{want}`; its LaserScan topics: {}",
            recording.display(),
            listed()
        ),
        None if scans.len() > 1 => anyhow::bail!(
            "{}: {} LaserScan topics and none is `/scan`: choose one with --scan-topic TOPIC (or --remap TOPIC:=/scan): {}",
            recording.display(),
            scans.len(),
            listed()
        ),
        None => anyhow::bail!(
            "{}: no LaserScan topic `/scan`; its LaserScan topic is {}: replay it with --scan-topic {} or --remap {}:=/scan",
            recording.display(),
            listed(),
            scans[0].1,
            scans[0].0
        ),
    }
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
fn warn_about(recording: &std::path::Path, reader: &recordings::McapScanReader) {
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
pub fn topics(remap: &[String]) -> Result<recordings::mcap_io::ScanTopics> {
    let mut t = recordings::mcap_io::ScanTopics::default();
    for rule in remap {
        let (from, to) = rule
            .split_once(":=")
            .ok_or_else(|| anyhow::anyhow!("--remap '{rule}': expected FROM:=TO"))?;
        match to {
            "/scan" => t.scan = from.to_string(),
            "/pose" => t.pose = from.to_string(),
            "/tf" => t.tf = from.to_string(),
            "/tf_static" => t.tf_static = from.to_string(),
            other => {
                anyhow::bail!(
                    "--remap '{rule}': lintel reads /scan, /pose, /tf and /tf_static, not '{other}'"
                )
            }
        }
    }
    Ok(t)
}

fn scan_header(scan: &LaserScan, index: u64, stamp_ns: u64) -> ScanHeader {
    ScanHeader {
        scan_index: index,
        stamp_ns,
        pose_x: scan.pose.x,
        pose_y: scan.pose.y,
        pose_theta: scan.pose.theta,
        angle_min: scan.angle_min,
        angle_increment: scan.angle_increment,
        range_min: scan.range_min,
        range_max: scan.range_max,
        ..Default::default()
    }
}

pub fn run(node: &Node, args: Args) -> Result<()> {
    let source = ScanSource::open(&args)?;
    let (survey, cut) = source.survey()?;
    let scans = survey.scans;
    if let Some(e) = &cut {
        // Replay what was readable; the run completes "with data loss" (exit 3).
        eprintln!("warning: {e}; replaying the {scans} scans that could be read");
        node.count(bus::DATA_LOSS_COUNTER, 1);
    }
    let mut out = node.output::<Scans>("scans")?;
    let mut live = crate::live_feed::ScanFeed::open(node)?;
    // Every scan in log order, on a recording clock that never goes back.
    let typical = survey.typical();
    let backward = survey.backward;
    if backward > 0 {
        eprintln!(
            "warning: {}: {backward} scan(s) with a time before the previous scan's: replayed in log order, {} after the previous one",
            args.recording.display(),
            if scans > 1 { "a typical scan period" } else { "at once" }
        );
    }
    node.count("backward_scan_times", backward);
    let first = survey.first_stamp.unwrap_or(0);
    let start_ns = (args.start_offset * 1e9) as u64;
    let end_ns = args
        .duration
        .map(|d| start_ns.saturating_add((d * 1e9) as u64))
        .unwrap_or(u64::MAX);
    let lead = source.first_scan_lead_ns(survey.first_stamp);
    let in_range = |t: u64| {
        let t = t.saturating_add(lead);
        t >= start_ns && t <= end_ns
    };
    // `--start-offset` and `--playback-duration` select on the replay
    // clock, so they choose a stretch of the log, never scans out of it.
    // With a range, one more pass counts the scans in it (for the progress bar).
    let total = if start_ns == 0 && end_ns == u64::MAX {
        scans
    } else {
        let mut clock = ReplayClock::new(typical);
        let mut n = 0u64;
        for scan in source.pass()? {
            n += u64::from(in_range(clock.next(scan?.stamp_ns)));
        }
        n
    };
    if total < scans {
        node.count("scans_outside_the_time_range", scans - total);
    }
    node.note("recording", args.recording.display().to_string());
    if total == 0 {
        eprintln!(
            "warning: {}: no scans to replay in the selected time range",
            args.recording.display()
        );
        node.count("empty_recordings", 1);
    }
    let mut index = 0u64;
    let mut last_progress = Instant::now();
    let wall_start = Instant::now();
    let mut round = 0u64;
    // The first selected scan's time, and (after the first round) the time
    // from one round's start to the next's.
    let mut t0: Option<u64> = None;
    let mut loop_period = 0u64;
    loop {
        let mut clock = ReplayClock::new(typical);
        let (mut last, mut last_selected) = (0u64, 0u64);
        for scan in source.pass()? {
            let scan = scan?;
            let t = clock.next(scan.stamp_ns);
            last = t;
            if !in_range(t) {
                continue;
            }
            crate::stopped(node)?;
            last_selected = t;
            let t0 = *t0.get_or_insert(t);
            let rel_ns = (t - t0) as f64 + round as f64 * loop_period as f64;
            if args.rate > 0.0 {
                // Real-time pacing is the one place a stage sleeps: the
                // recording's clock says when, and a stop cuts it short.
                pace(node, wall_start, rel_ns / 1e9 / args.rate)?;
            }
            // Stamps as replayed: the recording's own while they go forward.
            let stamp = first
                .saturating_add(t)
                .saturating_add(round.saturating_mul(loop_period));
            let header = scan_header(&scan, index, stamp);
            out.send(header, &scan.ranges)?;
            if let Some(feed) = live.as_mut() {
                feed.offer(header, &scan.ranges)?;
            }
            index += 1;
            if args.progress
                && (last_progress.elapsed() > Duration::from_millis(100)
                    || index == total * (round + 1))
            {
                println!("@progress {} {}", index - total * round, total);
                last_progress = Instant::now();
            }
        }
        if round == 0 {
            let span = last_selected.saturating_sub(t0.unwrap_or(0));
            loop_period = span + (last / scans.max(1)).max(1);
        }
        round += 1;
        if !args.loop_playback || total == 0 {
            break;
        }
    }
    node.count("scans", index);
    if let Some(feed) = live {
        feed.finish(node)?;
    }
    out.close()?;
    Ok(())
}
