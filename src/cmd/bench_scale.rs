//! `lintel bench scale`: end-to-end classification of simulated campuses
//! of growing size, by 1 and 2 workers.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use anyhow::{bail, Context};
#[derive(clap::Args)]
pub struct ScaleArgs {
    /// Campus sizes, in segments (approximate: the simulator builds whole corridors).
    #[arg(long, value_delimiter = ',', default_value = "10000,100000,1000000")]
    pub segments: Vec<usize>,
    /// Worker counts to run each size with.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    pub workers: Vec<usize>,
    /// Largest size that is run with every worker count (bigger ones: only the largest count).
    #[arg(long, default_value_t = 100000)]
    pub all_workers_up_to: usize,
    #[command(flatten)]
    pub campus: CampusArgs,
}

/// What the benches over generated campuses share.
#[derive(clap::Args, Debug, Clone)]
pub struct CampusArgs {
    /// CRALC model of the map workers (default: the manifest's).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Where the generated campus maps are kept (reused when present).
    #[arg(long)]
    pub maps_dir: Option<PathBuf>,
    /// Also write the table as markdown to this file.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
}

impl CampusArgs {
    /// The directory of the campus maps (`--maps-dir`, else one under
    /// `tmp`), created if it is not there.
    pub fn maps_dir_in(&self, tmp: &Path) -> anyhow::Result<PathBuf> {
        let dir = self.maps_dir.clone().unwrap_or_else(|| tmp.join("maps"));
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        Ok(dir)
    }
}

struct ScaleRow {
    segments: usize,
    workers: usize,
    wall_s: f64,
    cpu_s: f64,
    rss_sum_kib: u64,
    rss_max_kib: u64,
    pss_peak_kib: u64,
    partitions: u64,
    code: i32,
}

pub fn run_scale(a: ScaleArgs) -> anyhow::Result<ExitCode> {
    let exe = std::env::current_exe().context("locating the lintel executable")?;
    let tmp = super::bench::tempdir()?;
    let maps_dir = a.campus.maps_dir_in(&tmp)?;
    let mut rows = Vec::new();
    let load_before = super::bench::load_average();
    for &target in &a.segments {
        let corridors = target
            .div_ceil(super::bench::CAMPUS_SEGMENTS_PER_CORRIDOR)
            .max(1);
        let map = super::bench::simulated_campus(&exe, &maps_dir, target)?;
        let mut counts: Vec<usize> = a.workers.clone();
        if target > a.all_workers_up_to {
            counts = counts.iter().copied().max().into_iter().collect();
        }
        for &w in &counts {
            eprintln!("scale: {} with {w} worker(s)...", map.display());
            let out = tmp.join(format!("run-{corridors}-{w}"));
            let mut cmd = Command::new(&exe);
            cmd.arg("run").arg("--segments").arg(&map);
            cmd.args(["--workers", &w.to_string(), "-q", "--out"])
                .arg(&out);
            if let Some(m) = &a.campus.model {
                cmd.arg("--model").arg(m);
            }
            let (output, wall_s) = super::bench::output_timed(&mut cmd)?;
            let code = output.status.code().unwrap_or(-1);
            if code != 0 && code != 3 {
                bail!(
                    "lintel run on {} failed with {}: {}",
                    map.display(),
                    output.status,
                    String::from_utf8_lossy(&output.stderr).trim()
                );
            }
            let stats = super::bench::read_run_stats(&out.join("latest"))?;
            let segments = stats
                .iter()
                .find(|s| s.instance_id.starts_with("segment-source"))
                .and_then(|s| s.counters.get("segments").copied())
                .unwrap_or(0) as usize;
            rows.push(ScaleRow {
                segments,
                workers: w,
                wall_s,
                cpu_s: stats.iter().map(|s| s.cpu_ns).sum::<u64>() as f64 / 1e9,
                rss_sum_kib: stats.iter().map(|s| s.max_rss_kib).sum(),
                rss_max_kib: stats.iter().map(|s| s.max_rss_kib).max().unwrap_or(0),
                pss_peak_kib: stats
                    .iter()
                    .filter_map(|s| s.counters.get("run_peak_pss_kib").copied())
                    .max()
                    .unwrap_or(0),
                partitions: stats
                    .iter()
                    .find(|s| s.instance_id.starts_with("partitioner"))
                    .and_then(|s| s.counters.get("partitions").copied())
                    .unwrap_or(0),
                code,
            });
            let _ = std::fs::remove_dir_all(&out);
        }
    }
    let mut t = format!(
        "End to end from a segment map file (`lintel run --segments`), simulated campus, one run each; load before: {load_before}, after: {}\n\n",
        super::bench::load_average()
    );
    t.push_str("| segments | partitions | workers | wall s | µs per segment (wall) | CPU s (all nodes) | speed-up vs 1 worker | peak memory of the run (PSS) | sum of per-process peak RSS | largest process | exit |\n");
    t.push_str("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for r in &rows {
        let one = rows
            .iter()
            .find(|o| o.segments == r.segments && o.workers == 1)
            .map(|o| o.wall_s);
        t.push_str(&format!(
            "| {} | {} | {} | {:.1} | {:.1} | {:.1} | {} | {:.0} MiB | {:.0} MiB | {:.0} MiB | {} |\n",
            r.segments,
            r.partitions,
            r.workers,
            r.wall_s,
            r.wall_s * 1e6 / r.segments.max(1) as f64,
            r.cpu_s,
            one.filter(|_| r.workers > 1)
                .map(|o| format!("{:.2}x", o / r.wall_s))
                .unwrap_or_else(|| "-".into()),
            r.pss_peak_kib as f64 / 1024.0,
            r.rss_sum_kib as f64 / 1024.0,
            r.rss_max_kib as f64 / 1024.0,
            r.code
        ));
    }
    print!("{t}");
    if let Some(path) = &a.campus.markdown {
        std::fs::write(path, &t).with_context(|| format!("writing {}", path.display()))?;
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(ExitCode::SUCCESS)
}
