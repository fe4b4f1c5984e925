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
    #[arg(long, default_value_t = 0.0)]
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
    let reader = recordings::mcap_io::McapScanReader::open(&args.recording, &topics(&args.remap)?)
        .with_context(|| format!("opening {}", args.recording.display()))?;
    let mut scans = Vec::new();
    // A damaged part (a bad chunk, one bad message) costs what it holds, not
    // the rest of the recording: read on, count, report.
    let (mut lost, mut first_loss): (usize, Option<String>) = (0, None);
    for item in reader {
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
    let first = scans.first().map(|s| s.stamp_ns).unwrap_or(0);
    let last = scans.last().map(|s| s.stamp_ns).unwrap_or(0);
    let start_ns = first + (args.start_offset.max(0.0) * 1e9) as u64;
    let end_ns = args
        .duration
        .map(|d| start_ns + (d.max(0.0) * 1e9) as u64)
        .unwrap_or(u64::MAX);
    let selected: Vec<&LaserScan> = scans
        .iter()
        .filter(|s| s.stamp_ns >= start_ns && s.stamp_ns <= end_ns)
        .collect();
    node.note("recording", args.recording.display().to_string());
    if selected.is_empty() {
        eprintln!(
            "warning: {}: no scans to replay in the selected time range",
            args.recording.display()
        );
        node.count("empty_recordings", 1);
    }
    let span_ns = selected
        .last()
        .map(|s| s.stamp_ns)
        .unwrap_or(0)
        .saturating_sub(selected.first().map(|s| s.stamp_ns).unwrap_or(0));
    let loop_period = span_ns + (last.saturating_sub(first) / scans.len().max(1) as u64).max(1);
    let total = selected.len() as u64;
    let mut index = 0u64;
    let mut last_progress = Instant::now();
    let wall_start = Instant::now();
    let mut round = 0u64;
    loop {
        for scan in &selected {
            crate::stopped(node)?;
            let rel_ns = scan.stamp_ns - selected[0].stamp_ns + round * loop_period;
            if args.rate > 0.0 {
                // Real-time pacing is the one place a stage sleeps: the recording's clock says when.
                let due = Duration::from_nanos((rel_ns as f64 / args.rate) as u64);
                let now = wall_start.elapsed();
                if due > now {
                    std::thread::sleep(due - now);
                }
            }
            out.send(
                scan_header(scan, index, scan.stamp_ns + round * loop_period),
                &scan.ranges,
            )?;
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
