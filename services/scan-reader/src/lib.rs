//! `scan-reader`: replays a recording into the graph, with the flags robotics
//! users know from `ros2 bag play`.

use stage::{live_port, port, Channels, PayloadType, ServiceInfo};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Result;
use bus::Node;
pub use recordings::replay::parse_seconds;
use recordings::replay::{ReplayClock, ReplayOptions, ScanSource};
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

impl Args {
    /// What the replay reads (the flags that choose it, not its pace).
    pub fn replay_options(&self) -> ReplayOptions {
        ReplayOptions {
            recording: self.recording.clone(),
            remap: self.remap.clone(),
            scan_topic: self.scan_topic.clone(),
            topics: self.topics.clone(),
            fixed_frame: self.fixed_frame.clone(),
        }
    }
}

/// The longest the scan reader sleeps at once while pacing a replay: a stop
/// (the launcher's event, SIGTERM) is seen within this long, at any rate.
pub const PACING_SLICE: Duration = Duration::from_millis(100);

/// Sleep until `due` (since `start`) at most [`PACING_SLICE`] at a time,
/// waking at once on the launcher's stop event; `Err(Stopped)` on a stop.
fn pace(node: &Node, start: Instant, due_secs: f64) -> Result<()> {
    loop {
        stage::stopped(node)?;
        let left = due_secs - start.elapsed().as_secs_f64();
        if left.is_nan() || left <= 0.0 {
            return Ok(());
        }
        node.wait(Duration::from_secs_f64(
            left.min(PACING_SLICE.as_secs_f64()),
        ))?;
    }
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
    let source = ScanSource::open(&args.replay_options())?;
    let (survey, cut) = source.survey()?;
    let scans = survey.scans;
    if let Some(e) = &cut {
        // Replay what was readable; the run completes "with data loss" (exit 3).
        eprintln!("warning: {e}; replaying the {scans} scans that could be read");
        node.count(bus::DATA_LOSS_COUNTER, 1);
    }
    let mut out = node.output::<Scans>("scans")?;
    let mut live = stage::live_feed::ScanFeed::open(node)?;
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
            stage::stopped(node)?;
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

/// The `scan-reader` service's stage.
pub struct ScanReader;

impl stage::Stage for ScanReader {
    const INFO: ServiceInfo = ServiceInfo {
        name: "scan-reader",
        inputs: &[],
        // `live_scans`: the newest scan at most 30 times a second, for a
        // live view (wired by `lintel run --foxglove`).
        outputs: &[
            port("scans", PayloadType::Scans),
            live_port("live_scans", PayloadType::Scans),
        ],
        channels: Channels::NONE,
        summary: "replays the laser scans of an MCAP recording",
    };
    type Args = Args;
    fn run(node: &bus::Node, args: Args) -> anyhow::Result<()> {
        run(node, args)
    }
}
