use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Result;

use crate::launch::run::{run_graph, RunOptions};

#[derive(clap::Args)]
pub struct Args {
    /// The process graph to start.
    #[arg(long)]
    pub manifest: Option<PathBuf>,
    /// Recording to replay (MCAP or CARMEN log); overrides the manifest's.
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// Classify a segment map file instead of a recording (uses launch/segments.toml).
    #[arg(long, conflicts_with = "recording")]
    pub segments: Option<PathBuf>,
    /// Scale of the segment map file (radish-rm `.map` files: 10 gives metres).
    #[arg(long)]
    pub scale: Option<f64>,
    /// CRALC model for the map workers.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Map workers ("auto" replicas), 1 to 64; default: one per core.
    #[arg(long, value_parser = parse_workers)]
    pub workers: Option<usize>,
    /// Replay rate: 1 = real time, 0 = as fast as possible.
    #[arg(long)]
    pub rate: Option<f64>,
    /// Replay the recording in a loop until stopped.
    #[arg(long = "loop")]
    pub loop_playback: bool,
    /// Skip the first SECONDS of the recording, counted from its first
    /// message (as `ros2 bag play --start-offset`).
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true, value_parser = stages::scan_reader::parse_seconds)]
    pub start_offset: Option<f64>,
    /// Stop after SECONDS of recording time (as `ros2 bag play --playback-duration`).
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true, value_parser = stages::scan_reader::parse_seconds)]
    pub playback_duration: Option<f64>,
    /// The LaserScan topic to replay (after `--remap`) when the recording has
    /// several; default `/scan`.
    #[arg(long, value_name = "TOPIC")]
    pub scan_topic: Option<String>,
    /// Rename a recording topic before anything else reads it, ros2 syntax:
    /// `--remap /base_scan:=/scan`. Repeatable.
    #[arg(long, value_name = "FROM:=TO", value_parser = parse_remap)]
    pub remap: Vec<String>,
    /// The TF frame scans are posed in, when the recording has no `/pose`
    /// (default `map`, or `odom` when the tree has no `map`).
    #[arg(long, value_name = "FRAME")]
    pub fixed_frame: Option<String>,
    /// Root of run directories (`<out>/<run-id>/`, `<out>/latest`).
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// Run every node as a thread of this process over channels (the IPC baseline).
    #[arg(long)]
    pub in_process: bool,
    /// Do not echo the nodes' standard output (it is still logged).
    #[arg(long, short)]
    pub quiet: bool,
    /// Seconds a publisher waits on a full consumer before it gives up.
    #[arg(long, default_value_t = 60.0)]
    pub backpressure_timeout: f64,
}

/// `--workers`: what a manifest's `replicas` may be.
fn parse_workers(s: &str) -> Result<usize, String> {
    let n: u64 = s
        .parse()
        .map_err(|_| format!("'{s}' is not a number of workers"))?;
    match n {
        0 => Err("at least 1 worker".into()),
        n if n > manifest::MAX_REPLICAS as u64 => Err(format!(
            "{n} workers is more than the bus allows: at most {} processes of one node (each edge is set up for {} publishers)",
            manifest::MAX_REPLICAS,
            manifest::MAX_REPLICAS
        )),
        n => Ok(n as usize),
    }
}

/// `--remap FROM:=TO`: two topic names (a comma would split the list the
/// scan reader is given).
fn parse_remap(s: &str) -> Result<String, String> {
    match s.split_once(":=") {
        Some((from, to)) if !from.is_empty() && !to.is_empty() && !s.contains(',') => {
            Ok(s.to_string())
        }
        _ => Err(format!(
            "'{s}': expected FROM:=TO, two topic names (e.g. /base_scan:=/scan)"
        )),
    }
}

pub fn default_manifest(segments: bool) -> PathBuf {
    PathBuf::from(if segments {
        "launch/segments.toml"
    } else {
        "launch/default.toml"
    })
}

pub fn run(args: Args) -> Result<ExitCode> {
    let manifest_path = args
        .manifest
        .clone()
        .unwrap_or_else(|| default_manifest(args.segments.is_some()));
    let manifest = match manifest::load_manifest(&manifest_path) {
        Ok(m) => m,
        Err(errors) => {
            eprintln!("{errors}");
            return Ok(ExitCode::from(1));
        }
    };
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let cores = args.workers.unwrap_or(cpus);
    for p in manifest::check_replicas(&manifest, cpus) {
        eprintln!("lintel: warning: {p}");
    }
    let abs = |p: &PathBuf| {
        crate::launch::plan::absolute(p)
            .to_string_lossy()
            .to_string()
    };
    let mut overrides = Vec::new();
    if let Some(r) = &args.recording {
        if !r.exists() {
            anyhow::bail!("recording {} does not exist", r.display());
        }
        overrides.push(("scan-reader".into(), "--recording".into(), abs(r)));
        overrides.push(("label-aggregator".into(), "--title".into(), abs(r)));
        overrides.push(("label-aggregator".into(), "--ground-truth".into(), abs(r)));
    }
    if let Some(rate) = args.rate {
        overrides.push(("scan-reader".into(), "--rate".into(), rate.to_string()));
    }
    if args.loop_playback {
        overrides.push(("scan-reader".into(), "--loop".into(), String::new()));
    }
    if let Some(s) = args.start_offset {
        overrides.push(("scan-reader".into(), "--start-offset".into(), s.to_string()));
    }
    if let Some(d) = args.playback_duration {
        overrides.push((
            "scan-reader".into(),
            "--playback-duration".into(),
            d.to_string(),
        ));
    }
    if let Some(t) = &args.scan_topic {
        overrides.push(("scan-reader".into(), "--scan-topic".into(), t.clone()));
    }
    if !args.remap.is_empty() {
        // One value: a repeated flag would be overridden to its last.
        overrides.push(("scan-reader".into(), "--remap".into(), args.remap.join(",")));
    }
    if let Some(f) = &args.fixed_frame {
        overrides.push(("scan-reader".into(), "--fixed-frame".into(), f.clone()));
    }
    if let Some(s) = &args.segments {
        if !s.exists() {
            anyhow::bail!("segment map {} does not exist", s.display());
        }
        overrides.push(("segment-source".into(), "--segments".into(), abs(s)));
        overrides.push(("label-aggregator".into(), "--segments".into(), abs(s)));
    }
    if let Some(scale) = args.scale {
        overrides.push(("segment-source".into(), "--scale".into(), scale.to_string()));
        overrides.push((
            "label-aggregator".into(),
            "--scale".into(),
            scale.to_string(),
        ));
    }
    if let Some(m) = &args.model {
        overrides.push(("map-worker".into(), "--model".into(), abs(m)));
    }
    let opts = RunOptions {
        cores,
        in_process: args.in_process,
        out_root: args.out.clone(),
        quiet: args.quiet,
        backpressure_timeout: Duration::from_secs_f64(args.backpressure_timeout.max(0.1)),
        connect_timeout: Duration::from_secs(30),
        overrides,
        progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
    };
    let result = run_graph(&manifest, &opts)?;
    eprintln!();
    for line in &result.report.lines {
        eprintln!("{line}");
    }
    eprintln!("outputs: {}", result.run_dir.display());
    use crate::launch::run::RunStatus;
    let status = result.status();
    if status == RunStatus::Failed {
        let names: Vec<&str> = result.failed.iter().map(|f| f.node.as_str()).collect();
        eprintln!("lintel: failed: {}", names.join(", "));
        return Ok(ExitCode::from(1));
    }
    if status == RunStatus::Interrupted {
        // A stop is not a loss: batches in flight at the stop are simply not
        // processed, and the outputs hold what was (whole files).
        if result.report.mismatched_edges > 0 {
            eprintln!(
                "lintel: interrupted ({} edge(s) had batches in flight at the stop)",
                result.report.mismatched_edges
            );
        } else {
            eprintln!("lintel: interrupted");
        }
        return Ok(ExitCode::from(130));
    }
    if status == RunStatus::DataLoss {
        eprintln!("lintel: completed with data loss");
        return Ok(ExitCode::from(3));
    }
    Ok(ExitCode::SUCCESS)
}
