//! `scan-reader`: replays a recording into the graph, with the flags robotics
//! users know from `ros2 bag play`.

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
    /// The recording: `.mcap` (ROS 2 LaserScan + pose), or a CARMEN `.log[.gz]`.
    #[arg(long)]
    pub recording: PathBuf,
    /// Playback rate: 1 = real time, 0 = as fast as possible.
    #[arg(long, default_value_t = 0.0, value_parser = parse_rate)]
    pub rate: f64,
    /// Play the recording again and again until stopped.
    #[arg(long = "loop")]
    pub loop_playback: bool,
    /// Start this many seconds into the recording.
    #[arg(long, default_value_t = 0.0)]
    pub start_offset: f64,
    /// Play only this many seconds (of recording time).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Topic remapping `FROM:=TO`, e.g. `/base_scan:=/scan` reads `/base_scan` as the scan topic.
    #[arg(long, value_name = "FROM:=TO")]
    pub remap: Vec<String>,
    /// Print `@progress done total` lines on stdout for the launcher's progress bar.
    #[arg(long)]
    pub progress: bool,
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

/// The longest the scan reader sleeps at once while pacing a replay: a stop
/// (the launcher's event, SIGTERM) is seen within this long, at any rate.
pub const PACING_SLICE: Duration = Duration::from_millis(100);

/// Recording time of each scan, in log order, from 0: the stamps' steps,
/// with a step that goes back (a clock reset, a merged log) taken as the
/// recording's typical step (the median of the forward steps) instead, so
/// that every scan is replayed in log order and paced. Returns the times and
/// the number of steps that went back.
pub fn replay_times(stamps: &[u64]) -> (Vec<u64>, usize) {
    let mut forward: Vec<u64> = stamps
        .windows(2)
        .filter(|w| w[1] >= w[0])
        .map(|w| w[1] - w[0])
        .collect();
    forward.sort_unstable();
    let typical = forward.get(forward.len() / 2).copied().unwrap_or(0);
    let mut times = Vec::with_capacity(stamps.len());
    let (mut t, mut backward) = (0u64, 0usize);
    for (i, &s) in stamps.iter().enumerate() {
        if i > 0 {
            let prev = stamps[i - 1];
            let step = if s >= prev {
                s - prev
            } else {
                backward += 1;
                typical
            };
            t = t.saturating_add(step);
        }
        times.push(t);
    }
    (times, backward)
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

/// The scans of a recording, in time order, and the error that cut it short
/// (a truncated file still yields the scans before the cut).
pub fn load_scans(args: &Args) -> Result<(Vec<LaserScan>, Option<String>)> {
    let path = &args.recording;
    let name = path.to_string_lossy();
    if name.ends_with(".mcap") {
        load_mcap(args)
    } else {
        let rec = recordings::carmen::read_carmen_log(path)
            .with_context(|| format!("reading {}", path.display()))?;
        Ok((rec.scans, None))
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
            other => {
                anyhow::bail!("--remap '{rule}': lintel reads /scan, /pose and /tf, not '{other}'")
            }
        }
    }
    Ok(t)
}

fn load_mcap(args: &Args) -> Result<(Vec<LaserScan>, Option<String>)> {
    let mut reader =
        recordings::mcap_io::McapScanReader::open(&args.recording, &topics(&args.remap)?)
            .with_context(|| format!("opening {}", args.recording.display()))?;
    let mut scans = Vec::new();
    // A damaged part (a bad chunk, one bad message) costs what it holds, not
    // the rest of the recording: read on, count, report.
    let (mut lost, mut first_loss): (usize, Option<String>) = (0, None);
    for item in reader.by_ref() {
        match item {
            Ok(s) => scans.push(s),
            Err(e) if e.is_data_loss() => {
                lost += 1;
                first_loss.get_or_insert_with(|| e.to_string());
            }
            Err(e) => {
                return Err(
                    anyhow::Error::new(e).context(format!("reading {}", args.recording.display()))
                )
            }
        }
    }
    // What the reader tolerated is not an error, but the user hears of it
    // (as from `lintel segment`; backward times are the replay's to count).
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
            eprintln!("warning: {}: {n} scan(s) {what}", args.recording.display());
        }
    }
    match first_loss {
        Some(e) if scans.is_empty() => Err(anyhow::anyhow!(
            "{}: no readable scan ({e})",
            args.recording.display()
        )),
        Some(e) if lost > 1 => Ok((
            scans,
            Some(format!("{e} (and {} more unreadable parts)", lost - 1)),
        )),
        Some(e) => Ok((scans, Some(e))),
        None => Ok((scans, None)),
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
    let (scans, cut) = load_scans(&args)?;
    if let Some(e) = &cut {
        // Replay what was readable; the run completes "with data loss" (exit 3).
        eprintln!(
            "warning: {e}; replaying the {} scans that could be read",
            scans.len()
        );
        node.count(bus::DATA_LOSS_COUNTER, 1);
    }
    let mut out = node.output::<Scans>("scans")?;
    // Every scan in log order, on a recording clock that never goes back.
    let stamps: Vec<u64> = scans.iter().map(|s| s.stamp_ns).collect();
    let (times, backward) = replay_times(&stamps);
    if backward > 0 {
        eprintln!(
            "warning: {}: {backward} scan(s) with a time before the previous scan's: replayed in log order, {} after the previous one",
            args.recording.display(),
            if times.len() > 1 { "a typical scan period" } else { "at once" }
        );
    }
    node.count("backward_scan_times", backward as u64);
    let first = scans.first().map(|s| s.stamp_ns).unwrap_or(0);
    let last = times.last().copied().unwrap_or(0);
    let start_ns = (args.start_offset.max(0.0) * 1e9) as u64;
    let end_ns = args
        .duration
        .map(|d| start_ns.saturating_add((d.max(0.0) * 1e9) as u64))
        .unwrap_or(u64::MAX);
    // (scan, its recording time): `--start-offset` and `--duration` select
    // on this clock, so they choose a stretch of the log, never scans out of it.
    let selected: Vec<(&LaserScan, u64)> = scans
        .iter()
        .zip(times.iter().copied())
        .filter(|(_, t)| *t >= start_ns && *t <= end_ns)
        .collect();
    if selected.len() < scans.len() {
        node.count(
            "scans_outside_the_time_range",
            (scans.len() - selected.len()) as u64,
        );
    }
    node.note("recording", args.recording.display().to_string());
    if selected.is_empty() {
        eprintln!(
            "warning: {}: no scans to replay in the selected time range",
            args.recording.display()
        );
        node.count("empty_recordings", 1);
    }
    let t0 = selected.first().map(|s| s.1).unwrap_or(0);
    let span_ns = selected.last().map(|s| s.1).unwrap_or(0).saturating_sub(t0);
    let loop_period = span_ns + (last / scans.len().max(1) as u64).max(1);
    let total = selected.len() as u64;
    let mut index = 0u64;
    let mut last_progress = Instant::now();
    let wall_start = Instant::now();
    let mut round = 0u64;
    loop {
        for &(scan, t) in &selected {
            crate::stopped(node)?;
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
            out.send(scan_header(scan, index, stamp), &scan.ranges)?;
            index += 1;
            if args.progress
                && (last_progress.elapsed() > Duration::from_millis(100) || index == total)
            {
                println!(
                    "@progress {} {}",
                    index.min(total * (round + 1)) - total * round,
                    total
                );
                last_progress = Instant::now();
            }
        }
        round += 1;
        if !args.loop_playback || selected.is_empty() {
            break;
        }
    }
    node.count("scans", index);
    out.close()?;
    Ok(())
}
