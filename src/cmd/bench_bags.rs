//! Benches of bags as robots record them (#22).
//!
//! * `lintel bench big-recording`: the scan reader's peak RSS replaying MCAP
//!   recordings of growing size (written here with lintel's own writer:
//!   one simulated sweep again and again, with advancing poses), each
//!   replayed as fast as possible through a scan reader → segmenter graph,
//!   the scan reader's peak RSS (VmHWM) from its own stats, as `bench
//!   reader` does for CARMEN logs.
//! * `lintel bench tf-replay`: how fast the scan reader's loop reads the
//!   same scans posed from `/pose` and from a full TF tree, alternating.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context};
use geometry::Pose2;
use recordings::mcap_io::{McapCompression, WriterOptions};
use recordings::{LaserScan, McapRecordingWriter, McapScanReader, ScanTopics};

#[derive(clap::Args)]
pub struct BigArgs {
    /// Recording sizes, in GiB.
    #[arg(long, value_delimiter = ',', default_value = "0.25,1,2")]
    pub gib: Vec<f64>,
    /// Beams per scan.
    #[arg(long, default_value_t = 1081)]
    pub beams: usize,
    /// Compress chunks with zstd (default: uncompressed, so the file is as big as its scans).
    #[arg(long)]
    pub zstd: bool,
    /// Replay each recording as a rosbag2 folder compressed in zstd file
    /// mode (`big_0.mcap.zstd` and its `metadata.yaml`): the reader
    /// decompresses it to a temporary file on each pass.
    #[arg(long)]
    pub zstd_file_bag: bool,
    /// Where the recordings are written (default: the system's temp dir);
    /// each is deleted once measured.
    #[arg(long)]
    pub dir: Option<PathBuf>,
    /// Also write the table as markdown to this file.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
}

/// A sweep of `beams` over 270° from the middle of a 20 m × 12 m room.
fn sweep(beams: usize) -> Vec<f32> {
    let (hx, hy) = (10.0f64, 6.0f64);
    let inc = 270f64.to_radians() / (beams.max(2) - 1) as f64;
    (0..beams)
        .map(|i| {
            let a = -135f64.to_radians() + i as f64 * inc;
            let (c, s) = (a.cos().abs().max(1e-9), a.sin().abs().max(1e-9));
            (hx / c).min(hy / s) as f32
        })
        .collect()
}

/// Writes about `bytes` of scans (10 Hz, the pose advancing 5 cm a scan,
/// back and forth), returning the scans written.
fn write_big(
    path: &Path,
    bytes: u64,
    beams: usize,
    compression: McapCompression,
) -> anyhow::Result<u64> {
    let options = WriterOptions {
        compression,
        ..Default::default()
    };
    let mut w = McapRecordingWriter::create(path, options)?;
    // A scan message is its ranges and ~100 bytes of header; its pose ~120.
    let per_scan = beams as u64 * 4 + 220;
    let n = (bytes / per_scan).max(1);
    let mut scan = LaserScan {
        stamp_ns: 1_700_000_000_000_000_000,
        frame_id: "laser".into(),
        angle_min: -135f32.to_radians(),
        angle_increment: 270f32.to_radians() / (beams.max(2) - 1) as f32,
        range_min: 0.1,
        range_max: 30.0,
        ranges: sweep(beams),
        pose: Pose2::default(),
    };
    for k in 0..n {
        let leg = (k % 200) as f64 * 0.05;
        let x = if (k / 200) % 2 == 0 { leg } else { 10.0 - leg };
        scan.stamp_ns = 1_700_000_000_000_000_000 + k * 100_000_000;
        scan.pose = Pose2::new(x - 5.0, 0.0, 0.0);
        w.write_scan(&scan)?;
    }
    w.finish()?;
    Ok(n)
}

pub fn run_big(a: BigArgs) -> anyhow::Result<ExitCode> {
    let tmp = match &a.dir {
        Some(d) => {
            let d = d.join(format!("lintel-bench-big-{}", std::process::id()));
            std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
            d
        }
        None => super::bench::tempdir()?,
    };
    let compression = if a.zstd {
        McapCompression::Zstd
    } else {
        McapCompression::None
    };
    let mut rows = Vec::new();
    for &gib in &a.gib {
        if !(gib.is_finite() && gib > 0.0) {
            bail!("--gib {gib}: a size must be a positive number of GiB");
        }
        let path = tmp.join(format!("big-{gib}.mcap"));
        eprintln!("big-recording: writing {gib} GiB...");
        let n = write_big(
            &path,
            (gib * (1u64 << 30) as f64) as u64,
            a.beams,
            compression,
        )?;
        let size = std::fs::metadata(&path)?.len();
        let recording = if a.zstd_file_bag {
            let bag = tmp.join(format!("big-{gib}"));
            std::fs::create_dir_all(&bag)?;
            eprintln!("big-recording: compressing it to a zstd file-mode bag...");
            recordings::compress_file(&path, &bag.join("big_0.mcap.zstd"))?;
            std::fs::remove_file(&path)?;
            std::fs::write(
                bag.join("metadata.yaml"),
                "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  compression_format: zstd\n  compression_mode: FILE\n  relative_file_paths:\n    - big_0.mcap.zstd\n",
            )?;
            bag
        } else {
            path.clone()
        };
        eprintln!("big-recording: replaying its {n} scans...");
        let r = super::bench_reader::replay_through_reader(
            &tmp,
            &recording,
            &["--rate", "0"],
            &tmp.join(format!("run-{gib}")),
            &format!("{gib} GiB"),
        );
        let _ = std::fs::remove_file(&path);
        if a.zstd_file_bag {
            let _ = std::fs::remove_dir_all(&recording);
        }
        let r = r?;
        rows.push((size, n, r.sent, r.max_rss_kib, r.wall_s));
    }
    let mut t = format!(
        "The scan reader's peak RSS replaying simulated MCAP recordings of growing size ({} beams a scan, {} chunks, written by lintel's writer{}), `--rate 0`, scan reader → segmenter\n\n",
        a.beams,
        if a.zstd { "zstd" } else { "uncompressed" },
        if a.zstd_file_bag {
            "; each replayed as a rosbag2 folder of the file zstd-compressed whole (`compression_mode: file`), decompressed to a temporary file on each pass"
        } else {
            ""
        }
    );
    t.push_str("| .mcap GiB | scans | scans sent | scan reader peak RSS MiB | wall s |\n");
    t.push_str("|---:|---:|---:|---:|---:|\n");
    for (size, n, sent, rss, wall) in &rows {
        t.push_str(&format!(
            "| {:.2} | {n} | {sent} | **{:.1}** | {wall:.1} |\n",
            *size as f64 / (1u64 << 30) as f64,
            *rss as f64 / 1024.0
        ));
    }
    let (lo, hi) = rows.iter().fold((f64::MAX, 0f64), |(l, h), r| {
        (l.min(r.3 as f64), h.max(r.3 as f64))
    });
    let all_sent = rows.iter().all(|r| r.1 == r.2);
    let under = hi / 1024.0 < 200.0;
    let (smin, smax) = rows
        .iter()
        .fold((u64::MAX, 0u64), |(l, h), r| (l.min(r.0), h.max(r.0)));
    t.push_str(&format!(
        "\nlargest / smallest peak: {:.2}× over a {:.1}× range of sizes (flat: ≤ 1.25× — {}); every peak under 200 MiB: {}; every scan sent: {}\n",
        hi / lo.max(1.0),
        smax as f64 / smin.max(1) as f64,
        if hi / lo.max(1.0) <= 1.25 { "met" } else { "not met" },
        if under { "yes" } else { "no" },
        if all_sent { "yes" } else { "no" }
    ));
    print!("{t}");
    if let Some(p) = &a.markdown {
        std::fs::write(p, &t).with_context(|| format!("writing {}", p.display()))?;
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(if all_sent && under {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

#[derive(clap::Args)]
pub struct TfReplayArgs {
    /// The CARMEN log converted both ways (`lintel convert carmen` and `--tf-tree`).
    #[arg(long, default_value = "../shared/datasets/carmen/freiburg-079.log.gz")]
    pub log: PathBuf,
    /// Alternating repeats of each bag.
    #[arg(long, default_value_t = 7)]
    pub repeats: usize,
    /// Reads of a bag in one timed repeat (one read of a short log is too
    /// short to time).
    #[arg(long, default_value_t = 20)]
    pub passes: usize,
    /// Also write the table as markdown to this file.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
}

/// `passes` reads of `bag` through the scan reader's loop: scans of one
/// read, seconds of all.
fn read_through(bag: &Path, passes: usize) -> anyhow::Result<(u64, f64)> {
    let t = Instant::now();
    let mut n = 0u64;
    for _ in 0..passes.max(1) {
        let reader = McapScanReader::open_bag(bag, &ScanTopics::default(), Default::default())?;
        n = 0;
        let mut check = 0f64;
        for s in reader {
            let s = s.with_context(|| format!("reading {}", bag.display()))?;
            // Used, so the pose is not optimised away.
            check += s.pose.x;
            n += 1;
        }
        std::hint::black_box(check);
    }
    Ok((n, t.elapsed().as_secs_f64()))
}

pub fn run_tf_replay(a: TfReplayArgs) -> anyhow::Result<ExitCode> {
    let tmp = super::bench::tempdir()?;
    let pose_bag = tmp.join("pose.mcap");
    let tf_bag = tmp.join("tf.mcap");
    let ts = recordings::carmen::CarmenTimestamps::default();
    recordings::convert_carmen_to_mcap(&a.log, &pose_bag, WriterOptions::default(), ts)?;
    recordings::convert_carmen_to_tf_tree(&a.log, &tf_bag, WriterOptions::default(), ts)?;
    let (mut pose_s, mut tf_s) = (Vec::new(), Vec::new());
    let (mut pose_n, mut tf_n) = (0, 0);
    // Warm the page cache once for both, then alternate.
    read_through(&pose_bag, 1)?;
    read_through(&tf_bag, 1)?;
    for _ in 0..a.repeats.max(1) {
        let (n, s) = read_through(&pose_bag, a.passes)?;
        pose_n = n;
        pose_s.push(s);
        let (n, s) = read_through(&tf_bag, a.passes)?;
        tf_n = n;
        tf_s.push(s);
    }
    let median = |v: &[f64]| {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        s[s.len() / 2]
    };
    let (p, f) = (median(&pose_s), median(&tf_s));
    let ratio = f / p;
    let mut t = format!(
        "The scan reader's loop (`McapScanReader`, what the scan-reader service runs at `--rate 0`) over `{}` converted to a bag with `/pose` and to one with a TF tree (`map→odom` at 2 Hz, `odom→base_link` per scan, `/tf_static base_link→laser`), zstd chunks, {} alternating repeats of {} reads each, medians\n\n",
        a.log.display(),
        a.repeats.max(1),
        a.passes.max(1)
    );
    t.push_str(
        "| bag | .mcap MiB | scans | median s of a repeat | scans/s |\n|---|---:|---:|---:|---:|\n",
    );
    for (name, bag, n, s) in [
        ("`/pose`", &pose_bag, pose_n, p),
        ("TF tree", &tf_bag, tf_n, f),
    ] {
        t.push_str(&format!(
            "| {name} | {:.1} | {n} | {s:.3} | {:.0} |\n",
            std::fs::metadata(bag)?.len() as f64 / (1 << 20) as f64,
            (n * a.passes.max(1) as u64) as f64 / s
        ));
    }
    let met = ratio <= 1.10;
    t.push_str(&format!(
        "\nTF tree / `/pose` time: **{ratio:.3}×** (within 10 %: {}); same scans: {}\n",
        if met { "met" } else { "not met" },
        if pose_n == tf_n { "yes" } else { "no" }
    ));
    print!("{t}");
    if let Some(path) = &a.markdown {
        std::fs::write(path, &t).with_context(|| format!("writing {}", path.display()))?;
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(if met && pose_n == tf_n {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
