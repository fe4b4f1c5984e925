//! `lintel segment IN --out DIR`: per-scan split-and-merge line extraction and
//! fusion into one settled segment map, written as `labels.json`, `map.svg` and `map.png`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context};
use geometry::{
    coverage_by_range, coverage_of, latest_revisions, point_hits, MapSegment, Point2, Segment,
    Segmenter, SegmenterParams,
};

#[derive(clap::Args)]
pub struct Args {
    /// Recordings to segment: CARMEN logs (`.log`, `.log.gz`), MCAP or sqlite3
    /// (`.db3`) files, or rosbag2 folders.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Output directory (one sub-directory per input when several are given).
    #[arg(long)]
    pub out: PathBuf,
    /// Scans without change after which a map segment is settled.
    #[arg(long)]
    pub settle_scans: Option<u64>,
    /// Segmenter parameters as JSON (fields of `geometry::SegmenterParams`; missing ones default).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Parameter set without `--params`: `default` (real laser logs) or
    /// `strict` (clean geometry). Without either: `strict` for a recording
    /// made by `lintel simulate`, `default` for any other (as `lintel run`).
    #[arg(long, conflicts_with = "params")]
    pub profile: Option<geometry::SegmenterProfile>,
    /// Also report the share of valid points (0.05–30 m) near the map, and
    /// near every scan's own segments before fusion, what those lines
    /// explain at most (slower on big logs).
    #[arg(long)]
    pub coverage: bool,
    /// With `--coverage`, also a table of it per band of laser range
    /// (0–5, 5–10, 10–20, 20–30 m): far points are smeared by the poses'
    /// heading error, so a log that sees far (outdoors) covers less.
    #[arg(long, requires = "coverage")]
    pub coverage_by_range: bool,
    /// Frame of the scan poses when an MCAP's come from `/tf` (default
    /// `map`, or `odom` when the tree has no `map`).
    #[arg(long, value_name = "FRAME")]
    pub fixed_frame: Option<String>,
}

/// The scans of a recording, as plain arrays.
struct Scans {
    scans: Vec<recordings::LaserScan>,
    /// Scans or messages the reader could not use (each reported on stderr).
    unreadable: usize,
}

fn read_recording(path: &Path, fixed_frame: Option<&str>) -> anyhow::Result<Scans> {
    // A rosbag2 folder is read as its files (MCAP or sqlite3, one or split).
    let files = recordings::bag::resolve_bag(path)?;
    if files.storage != recordings::bag::Storage::Other {
        let topics = recordings::mcap_io::ScanTopics::default();
        let tf_options = recordings::mcap_io::TfOptions {
            fixed_frame: fixed_frame.map(str::to_string),
            ..Default::default()
        };
        let mut reader =
            recordings::mcap_io::McapScanReader::open_files(path, files, &topics, tf_options)
                .with_context(|| format!("opening recording {}", path.display()))?;
        let mut scans = Vec::new();
        let mut unreadable = 0;
        for item in reader.by_ref() {
            match item {
                Ok(s) => scans.push(s),
                Err(e) => {
                    unreadable += 1;
                    eprintln!("warning: {e}");
                }
            }
        }
        // What the reader tolerated is not an error, but the user hears of it.
        let st = reader.stats();
        let tolerated = [
            (
                st.backward_scan_times,
                "with a log time before the previous scan's (used in file order)",
            ),
            (
                st.scans_before_first_pose,
                "before the first pose (given the first pose)",
            ),
            (
                st.scans_without_next_pose,
                "without a later pose to interpolate to (given the latest pose)",
            ),
        ];
        for (n, what) in tolerated {
            if n > 0 {
                eprintln!("warning: {}: {n} scan(s) {what}", path.display());
            }
        }
        if let Some(e) = reader.first_transform_error() {
            eprintln!(
                "warning: {}: {} scan(s) left out, their pose could not be composed from the transforms (first: {e})",
                path.display(),
                st.scans_without_transform
            );
        }
        if st.fixed_frame_is_odom {
            eprintln!(
                "note: {}: no `map` frame in the transforms: scan poses are in `odom`",
                path.display()
            );
        }
        if scans.is_empty() && unreadable > 0 {
            bail!("{}: no readable scan", path.display());
        }
        return Ok(Scans { scans, unreadable });
    }
    let rec = recordings::read_carmen_log(path)
        .with_context(|| format!("reading CARMEN log {}", path.display()))?;
    Ok(Scans {
        scans: rec.scans,
        unreadable: 0,
    })
}

/// Result of segmenting one recording.
pub struct SegmentRun {
    pub segments: Vec<MapSegment>,
    /// Every segment of every scan in the map frame, before fusion (kept
    /// when asked for): what the lines seen explain at most.
    pub scan_segments: Vec<Segment>,
    pub stats: geometry::SegmenterStats,
    pub seconds: f64,
}

fn segment_scans(
    scans: &[recordings::LaserScan],
    params: &SegmenterParams,
    keep_scan_segments: bool,
) -> SegmentRun {
    let t = Instant::now();
    let mut seg = Segmenter::new(params.clone());
    let mut emitted = Vec::new();
    let mut retired = Vec::new();
    let mut scan_segments = Vec::new();
    for (i, s) in scans.iter().enumerate() {
        seg.process(i as u64, &s.scan_ref());
        if keep_scan_segments {
            scan_segments.extend(seg.last_scan_segments().iter().map(|s| s.segment));
        }
        emitted.extend(seg.take_settled(i as u64));
        retired.extend(seg.take_retired());
    }
    emitted.extend(seg.finish());
    retired.extend(seg.take_retired());
    let segments = latest_revisions(&emitted, &retired);
    SegmentRun {
        segments,
        scan_segments,
        stats: seg.stats(),
        seconds: t.elapsed().as_secs_f64(),
    }
}

fn labels_json(segments: &[MapSegment]) -> serde_json::Value {
    let list: Vec<serde_json::Value> = segments
        .iter()
        .map(|m| {
            serde_json::json!({
                "id": m.id,
                "x1": m.segment.a.x, "y1": m.segment.a.y,
                "x2": m.segment.b.x, "y2": m.segment.b.y,
                "observations": m.observations,
                "points": m.points,
                "residual": m.residual,
                "seen_from_left": m.seen_from_left,
            })
        })
        .collect();
    serde_json::json!({ "segments": list })
}

/// `map.svg` and `map.png` of the segments (render crate).
fn write_pictures(dir: &Path, title: &str, segments: &[MapSegment]) -> anyhow::Result<()> {
    let mut pic = render::MapPicture::new(title);
    for m in segments {
        pic.add_segment(m.segment, render::Paint::Unlabelled);
    }
    pic.subtitle(format!("{} fused segments", segments.len()));
    // Each whole or absent (render writes through `whole_file`).
    pic.write_svg(&dir.join("map.svg"))?;
    pic.write_png(&dir.join("map.png"), 1600)?;
    Ok(())
}

fn median_length(segments: &[MapSegment]) -> f64 {
    let mut l: Vec<f64> = segments.iter().map(|m| m.segment.length()).collect();
    if l.is_empty() {
        return 0.0;
    }
    l.sort_by(f64::total_cmp);
    l[l.len() / 2]
}

/// Valid points (0.05–30 m) of all scans in the map frame, as `point_coverage.py` takes them,
/// and the range each was seen at.
fn valid_points(scans: &[recordings::LaserScan]) -> (Vec<Point2<f64>>, Vec<f64>) {
    let (mut pts, mut ranges) = (Vec::new(), Vec::new());
    for s in scans {
        let iso = s.pose.isometry();
        for (i, &r) in s.ranges.iter().enumerate() {
            if r.is_finite() && r > 0.05 && r < 30.0 {
                let a = s.beam_angle(i) as f64;
                pts.push(iso * Point2::new(r as f64 * a.cos(), r as f64 * a.sin()));
                ranges.push(r as f64);
            }
        }
    }
    (pts, ranges)
}

/// Upper bounds (m) of the range bands of `--coverage-by-range`.
const RANGE_BANDS: [f64; 4] = [5.0, 10.0, 20.0, 30.0];

/// The share of all banded points that `points` are.
fn share(points: usize, bands: &[geometry::Coverage]) -> f64 {
    points as f64 / bands.iter().map(|c| c.points).sum::<usize>().max(1) as f64
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    // One parameter set for every input when asked for; else by each recording.
    let asked: Option<SegmenterParams> = match &args.params {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            Some(
                serde_json::from_str::<SegmenterParams>(&text)
                    .with_context(|| format!("parsing segmenter parameters {}", p.display()))?,
            )
        }
        None => args.profile.map(|p| p.params()),
    };
    let params_for = |input: &std::path::Path| {
        let mut params = asked
            .clone()
            .unwrap_or_else(|| crate::cmd::run::profile_for(input).params());
        if let Some(n) = args.settle_scans {
            params.map.settle_scans = n;
        }
        params
    };
    let several = args.inputs.len() > 1;
    let mut data_loss = false;
    let mut by_range = Vec::new();
    println!(
        "{:<20} {:>7} {:>8} {:>9} {:>8} {:>8} {:>9} {:>10} {:>10}",
        "recording",
        "scans",
        "segments",
        "median_m",
        "time_s",
        "near",
        "near_long",
        "scans_near",
        "scans_long"
    );
    for input in &args.inputs {
        let scans = read_recording(input, args.fixed_frame.as_deref())?;
        let run = segment_scans(&scans.scans, &params_for(input), args.coverage);
        let name = input
            .file_name()
            .map(|n| {
                n.to_string_lossy()
                    .trim_end_matches(".gz")
                    .trim_end_matches(".log")
                    .trim_end_matches(".mcap")
                    .to_string()
            })
            .unwrap_or_else(|| "recording".into());
        let dir = if several {
            args.out.join(&name)
        } else {
            args.out.clone()
        };
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let labels = dir.join("labels.json");
        let text = serde_json::to_string_pretty(&labels_json(&run.segments))?;
        whole_file::write(&labels, text.as_bytes())?;
        write_pictures(&dir, &name, &run.segments)?;
        let [near, near_long, scans_near, scans_long] = if args.coverage {
            let segs: Vec<Segment> = run.segments.iter().map(|m| m.segment).collect();
            let (points, ranges) = valid_points(&scans.scans);
            let hits = point_hits(&points, &segs, 0.05, 0.5);
            let c = coverage_of(&hits);
            let bound = coverage_of(&point_hits(&points, &run.scan_segments, 0.05, 0.5));
            if args.coverage_by_range {
                by_range.push((
                    name.clone(),
                    coverage_by_range(&hits, &ranges, &RANGE_BANDS),
                ));
            }
            [c.near_any, c.near_long, bound.near_any, bound.near_long].map(|v| format!("{v:.3}"))
        } else {
            ["-", "-", "-", "-"].map(String::from)
        };
        println!(
            "{:<20} {:>7} {:>8} {:>9.2} {:>8.3} {:>8} {:>9} {:>10} {:>10}",
            name,
            scans.scans.len(),
            run.segments.len(),
            median_length(&run.segments),
            run.seconds,
            near,
            near_long,
            scans_near,
            scans_long
        );
        let st = run.stats;
        eprintln!(
            "{name}: {} valid points, {} scan segments, {} observations fused, {} merges; warnings: {} empty scans, {} non-finite poses, {} pose jumps; dropped {} spurious segments ({} points)",
            st.valid_points,
            st.scan_segments,
            st.map.fused_observations,
            st.map.merged_segments,
            st.scans_without_valid_ranges,
            st.non_finite_poses,
            st.pose_jumps,
            st.map.dropped_spurious_segments,
            st.map.dropped_spurious_points
        );
        if st.non_finite_poses > 0 || scans.unreadable > 0 {
            data_loss = true;
        }
    }
    if args.coverage {
        println!("(near, near_long: shares of the valid points within 5 cm of a map segment, and of one at least 0.5 m long;");
        println!(" scans_near, scans_long: the same for every scan's own segments before fusion, duplicates and all: what these lines explain at most)");
    }
    if !by_range.is_empty() {
        println!("\ncoverage by laser range (share of the points in each band, near / near_long):");
        let mut head = format!("{:<20}", "recording");
        let mut lo = 0.0;
        for hi in RANGE_BANDS {
            head.push_str(&format!(" {:>19}", format!("{lo:.0}-{hi:.0} m")));
            lo = hi;
        }
        println!("{head}");
        for (name, bands) in &by_range {
            let mut line = format!("{name:<20}");
            for c in bands {
                line.push_str(&format!(
                    " {:>19}",
                    format!(
                        "{:.2} {:.3}/{:.3}",
                        share(c.points, bands),
                        c.near_any,
                        c.near_long
                    )
                ));
            }
            println!("{line}");
        }
        println!("(each band: its share of the points, then near / near_long within it)");
    }
    Ok(if data_loss {
        ExitCode::from(3)
    } else {
        ExitCode::SUCCESS
    })
}
