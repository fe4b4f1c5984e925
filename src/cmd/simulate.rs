//! `lintel simulate`: a generated building with ground truth, recorded as a
//! laser replay (MCAP: `/scan`, `/pose`, `/ground_truth`) and/or written as a
//! labelled CSV segment map.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use geometry::Label;
use recordings::{LaserScan, McapRecordingWriter, WriterOptions};
use sim::{ground_truth, BuildingParams, Layout, SimParams, SimScan, Simulation};

#[derive(clap::Args)]
pub struct Args {
    /// MCAP recording to write (`/scan`, `/pose`, `/ground_truth`).
    #[arg(long, value_name = "FILE.mcap")]
    out: Option<PathBuf>,
    /// Seed of the building, the drive and the laser noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Number of corridors (edges of the corridor network).
    #[arg(long, value_name = "N", conflicts_with = "area")]
    corridors: Option<usize>,
    /// Floor area to cover in m² (chooses the number of corridors).
    #[arg(long, value_name = "M2")]
    area: Option<f64>,
    /// Shape of the corridor network.
    #[arg(long, default_value = "office", value_parser = parse_layout)]
    layout: Layout,
    /// Laser beams per scan, spread over the field of view (both ends included).
    #[arg(long, default_value_t = 181)]
    beams: usize,
    /// Field of view in degrees.
    #[arg(long, default_value_t = 180.0)]
    fov: f64,
    /// Maximum laser range in metres (beams hitting nothing read this).
    #[arg(long, default_value_t = 30.0)]
    max_range: f64,
    /// Standard deviation of the range noise, metres.
    #[arg(long, default_value_t = 0.01)]
    noise: f64,
    /// Probability that a beam drops out (reads NaN).
    #[arg(long, default_value_t = 0.01)]
    dropout: f64,
    /// Robot speed, m/s.
    #[arg(long, default_value_t = 0.5)]
    speed: f64,
    /// Scans per second.
    #[arg(long, default_value_t = 10.0)]
    scan_rate: f64,
    /// Stop the drive after this many scans.
    #[arg(long, value_name = "N")]
    max_scans: Option<usize>,
    /// Also (or only) write the primitives as a CSV segment map `id,x1,y1,x2,y2,label`.
    #[arg(long, value_name = "FILE.csv")]
    segments_out: Option<PathBuf>,
    /// Also write the ground-truth JSON document (as on `/ground_truth`) to this file.
    #[arg(long, value_name = "FILE.json")]
    ground_truth_out: Option<PathBuf>,
    /// Door widths, metres: `MIN:MAX` (default 0.7:1.2).
    #[arg(long, value_name = "MIN:MAX", value_parser = parse_range)]
    door_width: Option<(f64, f64)>,
    /// Corridor widths, metres: `MIN:MAX` (default 1.5:3).
    #[arg(long, value_name = "MIN:MAX", value_parser = parse_range)]
    corridor_width: Option<(f64, f64)>,
    /// Clutter objects per 10 m of corridor (default 1.5).
    #[arg(long)]
    clutter: Option<f64>,
    /// Write the same building, drive and scans in a map frame turned by
    /// this many degrees about its origin (the poses, the ground truth and
    /// the segment map turn; every range stays the same): a map's axes are
    /// wherever its SLAM started, and nothing lintel computes may depend on
    /// them.
    #[arg(
        long,
        value_name = "DEGREES",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    rotate: f64,
}

/// A turn of the map frame about its origin.
#[derive(Debug, Clone, Copy)]
struct FrameTurn {
    radians: f64,
    iso: geometry::Isometry2<f64>,
}

impl FrameTurn {
    fn new(degrees: f64) -> FrameTurn {
        let radians = degrees.to_radians();
        FrameTurn {
            radians,
            iso: geometry::Isometry2::rotation(radians),
        }
    }

    fn pose(&self, p: geometry::Pose2) -> geometry::Pose2 {
        let q = self.iso * geometry::Point2::new(p.x, p.y);
        let theta = (p.theta + self.radians + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        geometry::Pose2::new(q.x, q.y, theta)
    }

    fn building(&self, b: &sim::Building) -> sim::Building {
        let mut b = b.clone();
        for p in &mut b.primitives {
            p.segment = geometry::Segment::new(self.iso * p.segment.a, self.iso * p.segment.b);
        }
        b
    }
}

fn parse_range(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(':')
        .ok_or_else(|| format!("`{s}`: write a range as MIN:MAX"))?;
    let num = |x: &str| {
        x.trim()
            .parse::<f64>()
            .map_err(|_| format!("`{s}`: `{x}` is not a number"))
    };
    let (lo, hi) = (num(a)?, num(b)?);
    if !(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo <= hi) {
        return Err(format!("`{s}`: need 0 < MIN <= MAX"));
    }
    Ok((lo, hi))
}

fn parse_layout(s: &str) -> Result<Layout, String> {
    s.parse::<Layout>().map_err(|e| e.to_string())
}

fn to_laser_scan(s: SimScan) -> LaserScan {
    LaserScan {
        stamp_ns: s.stamp_ns,
        frame_id: "laser".to_string(),
        angle_min: s.angle_min,
        angle_increment: s.angle_increment,
        range_min: s.range_min,
        range_max: s.range_max,
        ranges: s.ranges,
        pose: s.pose,
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if args.out.is_none() && args.segments_out.is_none() && args.ground_truth_out.is_none() {
        eprintln!("error: give --out FILE.mcap, --segments-out FILE.csv and/or --ground-truth-out FILE.json");
        return Ok(ExitCode::from(2));
    }
    let mut params = SimParams {
        building: BuildingParams {
            layout: args.layout,
            corridors: args.corridors,
            area: args.area,
            ..Default::default()
        },
        ..Default::default()
    };
    params.laser.beams = args.beams;
    params.laser.fov_deg = args.fov;
    params.laser.max_range = args.max_range;
    params.laser.noise_sigma = args.noise;
    params.laser.dropout = args.dropout;
    params.trajectory.speed = args.speed;
    params.trajectory.scan_rate = args.scan_rate;
    params.trajectory.max_scans = args.max_scans;
    if let Some((lo, hi)) = args.door_width {
        params.building.door_width_min = lo;
        params.building.door_width_max = hi;
    }
    if let Some((lo, hi)) = args.corridor_width {
        params.building.corridor_width_min = lo;
        params.building.corridor_width_max = hi;
    }
    if let Some(c) = args.clutter {
        params.building.clutter_per_10m = c;
    }
    if let Err(e) = params.validate() {
        eprintln!("error: {e}");
        return Ok(ExitCode::from(2));
    }
    if !args.rotate.is_finite() {
        eprintln!("error: --rotate {}: not a number of degrees", args.rotate);
        return Ok(ExitCode::from(2));
    }
    let turn = (args.rotate != 0.0).then(|| FrameTurn::new(args.rotate));

    let t0 = Instant::now();
    // Without a recording only the building is needed: skip the ray-cast
    // index and the drive (this is the path for million-segment maps).
    let (building, sim) = if args.out.is_some() {
        let s = Simulation::new(params.clone(), args.seed).context("simulating the building")?;
        (None, Some(s))
    } else {
        let b = sim::generate_building(&params.building, args.seed)
            .context("generating the building")?;
        (Some(b), None)
    };
    let building = building
        .as_ref()
        .or(sim.as_ref().map(|s| &s.building))
        .expect("one of the two is set");
    // The scans are cast in the building as generated; only what is written
    // in map coordinates turns.
    let turned = turn.map(|t| t.building(building));
    let building = turned.as_ref().unwrap_or(building);
    let t_generate = t0.elapsed();

    if let Some(path) = &args.segments_out {
        let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        sim::segment_csv::write_segments_csv(BufWriter::new(file), &building.primitives)
            .with_context(|| format!("writing {}", path.display()))?;
    }

    if let Some(path) = &args.ground_truth_out {
        let params_json = serde_json::to_value(&params).context("parameters to JSON")?;
        let gt = sim::GroundTruth::from_building(building, args.seed, params_json);
        let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut w = BufWriter::new(file);
        serde_json::to_writer(&mut w, &gt.to_json())
            .map_err(std::io::Error::from)
            .and_then(|_| w.flush())
            .with_context(|| format!("writing {}", path.display()))?;
    }

    let mut scans_written = 0usize;
    let t1 = Instant::now();
    if let (Some(path), Some(s)) = (&args.out, &sim) {
        let mut writer = McapRecordingWriter::create(path, WriterOptions::default())
            .with_context(|| format!("creating {}", path.display()))?;
        let start_ns = s.poses.first().map_or(params.trajectory.start_ns, |p| p.0);
        writer
            .write_json(
                ground_truth::TOPIC,
                ground_truth::SCHEMA_NAME,
                ground_truth::JSON_SCHEMA,
                &sim::GroundTruth::from_building(
                    building,
                    s.seed,
                    serde_json::to_value(&s.params).context("parameters to JSON")?,
                )
                .to_json(),
                start_ns,
            )
            .with_context(|| format!("writing the ground truth to {}", path.display()))?;
        let pb = indicatif::ProgressBar::new(s.poses.len() as u64);
        pb.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} simulate [{bar:40.cyan/blue}] {pos}/{len} scans · {per_sec} · eta {eta}",
            )
            .expect("valid progress template")
            .progress_chars("=> "),
        );
        for mut scan in s.scans() {
            if let Some(t) = &turn {
                scan.pose = t.pose(scan.pose);
            }
            writer
                .write_scan(&to_laser_scan(scan))
                .with_context(|| format!("writing a scan to {}", path.display()))?;
            scans_written += 1;
            if scans_written % 64 == 0 {
                pb.set_position(scans_written as u64);
            }
        }
        pb.finish_and_clear();
        writer
            .finish()
            .with_context(|| format!("finishing {}", path.display()))?;
    }
    let t_scan = t1.elapsed();

    // the summary is the result: stdout; a closed pipe is an error, not a panic
    let mut out = std::io::stdout().lock();
    let counts = building.label_counts();
    writeln!(
        out,
        "building: layout {}, seed {}, {} corridors, {} primitives (door {}, wall {}, other {}), generated in {:.3} s",
        params.building.layout,
        args.seed,
        building.corridors.len(),
        building.primitives.len(),
        counts[Label::Door.index()],
        counts[Label::Wall.index()],
        counts[Label::Other.index()],
        t_generate.as_secs_f64()
    )?;
    let kinds: Vec<String> = building
        .kind_counts()
        .into_iter()
        .map(|(k, n)| format!("{} {n}", k.as_str()))
        .collect();
    writeln!(out, "kinds: {}", kinds.join(", "))?;
    if let Some(path) = &args.segments_out {
        writeln!(out, "segment map: {}", path.display())?;
    }
    if let (Some(path), Some(_)) = (&args.out, &sim) {
        let size = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        let secs = t_scan.as_secs_f64();
        writeln!(
            out,
            "recording: {} ({:.2} MB), {} scans of {} beams, {:.1} s of robot time, simulated and written in {:.2} s ({:.0} scans/s)",
            path.display(),
            size as f64 / 1e6,
            scans_written,
            params.laser.beams,
            scans_written as f64 / params.trajectory.scan_rate,
            secs,
            scans_written as f64 / secs.max(1e-9)
        )?;
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use recordings::{read_json_channel, McapScanReader, ScanTopics};

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    #[test]
    fn recording_reads_back_with_scans_poses_and_ground_truth() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("c.mcap");
        let csv = dir.path().join("c.csv");
        let gt_file = dir.path().join("c.json");
        let cli = Cli::parse_from([
            "simulate",
            "--out",
            out.to_str().unwrap(),
            "--segments-out",
            csv.to_str().unwrap(),
            "--ground-truth-out",
            gt_file.to_str().unwrap(),
            "--layout",
            "straight",
            "--seed",
            "3",
            "--max-scans",
            "40",
        ]);
        assert_eq!(run(cli.args).unwrap(), ExitCode::SUCCESS);
        let reader = McapScanReader::open(&out, &ScanTopics::default()).unwrap();
        let scans: Vec<LaserScan> = reader.map(|s| s.unwrap()).collect();
        assert_eq!(scans.len(), 40);
        assert_eq!(scans[0].ranges.len(), 181);
        let expected = Simulation::new(
            SimParams {
                building: BuildingParams::new(Layout::Straight),
                trajectory: sim::TrajectoryParams {
                    max_scans: Some(40),
                    ..Default::default()
                },
                ..Default::default()
            },
            3,
        )
        .unwrap();
        for (got, want) in scans.iter().zip(&expected.poses) {
            assert_eq!(got.stamp_ns, want.0);
            assert!(
                (got.pose.x - want.1.x).abs() < 1e-6
                    && (got.pose.theta - want.1.theta).abs() < 1e-6
            );
        }
        let gt = read_json_channel(&out, ground_truth::TOPIC)
            .unwrap()
            .expect("ground truth channel");
        let side: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&gt_file).unwrap()).unwrap();
        assert_eq!(side, gt, "the side file holds the channel's document");
        let gt = sim::GroundTruth::from_json(&gt).unwrap();
        // JSON keeps coordinates to the last bit or so
        assert_eq!(gt.primitives.len(), expected.building.primitives.len());
        for (g, e) in gt.primitives.iter().zip(&expected.building.primitives) {
            assert_eq!((g.id, g.label, g.kind), (e.id, e.label, e.kind));
            assert!((g.segment.a - e.segment.a).norm() + (g.segment.b - e.segment.b).norm() < 1e-9);
        }
        assert_eq!(gt.seed, 3);
        let text = std::fs::read_to_string(&csv).unwrap();
        assert!(text.starts_with("id,x1,y1,x2,y2,label\n"));
        // the segment-map reader accepts it: every opaque primitive, labelled
        let map = recordings::segment_map::read_segment_map(&csv, 1.0).unwrap();
        let opaque: Vec<_> = gt.primitives.iter().filter(|p| p.is_opaque()).collect();
        assert_eq!(map.segments.len(), opaque.len());
        for (r, p) in map.segments.iter().zip(opaque) {
            assert_eq!(r.id, format!("p{}", p.id));
            assert_eq!(r.label, Some(p.label));
        }
    }
}
