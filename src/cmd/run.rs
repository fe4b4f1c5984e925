use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Result;

use crate::launch::run::{run_graph, RunOptions};
use crate::launch::services::{
    LABEL_AGGREGATOR, MAP_WORKER, SCAN_READER, SEGMENTER, SEGMENT_SOURCE,
};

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
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true, value_parser = recordings::replay::parse_seconds)]
    pub start_offset: Option<f64>,
    /// Stop after SECONDS of recording time (as `ros2 bag play --playback-duration`).
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true, value_parser = recordings::replay::parse_seconds)]
    pub playback_duration: Option<f64>,
    /// The LaserScan topic to replay (after `--remap`) when the recording has
    /// several; default `/scan`.
    #[arg(long, value_name = "TOPIC")]
    pub scan_topic: Option<String>,
    /// Rename a recording topic before anything else reads it, ros2 syntax:
    /// `--remap /base_scan:=/scan`. Repeatable.
    #[arg(long, value_name = "FROM:=TO", value_parser = parse_remap)]
    pub remap: Vec<String>,
    /// Replay only these topics (as `ros2 bag play --topics /scan /tf`):
    /// names as recorded, before `--remap`. The scan topic must be one of
    /// them (else a usage error); leave `/pose` out to pose the scans from
    /// `/tf` and `/tf_static`.
    #[arg(long, value_name = "TOPIC", num_args = 1.., value_parser = parse_topic)]
    pub topics: Vec<String>,
    /// The TF frame scans are posed in, when the recording has no `/pose`
    /// (default `map`, or `odom` when the tree has no `map`).
    #[arg(long, value_name = "FRAME")]
    pub fixed_frame: Option<String>,
    /// The segmenter's parameter set: `default` (real laser logs: rough scan
    /// segments are kept, they explain clutter points) or `strict` (clean
    /// geometry). Without it: what the manifest says, or else `strict` for a
    /// recording made by `lintel simulate` (it has `/ground_truth`) and
    /// `default` for any other.
    #[arg(long, value_name = "PROFILE")]
    pub segmenter_profile: Option<geometry::SegmenterProfile>,
    /// Root of run directories (`<out>/<run-id>/`, `<out>/latest`).
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// Run every node as a thread of this process over channels (the IPC baseline).
    #[arg(long)]
    pub in_process: bool,
    /// Do not echo the nodes' standard output (it is still logged).
    #[arg(long, short)]
    pub quiet: bool,
    /// Serve the run live to Foxglove (its WebSocket protocol) on ADDR:
    /// scans and the laser pose as they are replayed, segments as they
    /// settle, labels as partitions are classified. The label aggregator
    /// hosts the server; open a Foxglove WebSocket connection to
    /// `ws://ADDR`.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = label_aggregator::live::DEFAULT_ADDR, value_parser = parse_live_addr)]
    pub foxglove: Option<String>,
    /// Seconds a publisher waits on a full consumer before it gives up.
    #[arg(long, default_value_t = 60.0)]
    pub backpressure_timeout: f64,
    /// Take map workers from other hosts: listen on this Zenoh endpoint for
    /// `lintel worker --connect` (alone: `tcp/127.0.0.1:7447`, loopback
    /// only; plain TCP trusts any peer that reaches it, so use a `tls/`
    /// endpoint with the TLS flags beyond a private network). Overrides the
    /// manifest's `[remote] listen`.
    #[arg(long, value_name = "ENDPOINT", num_args = 0..=1, default_missing_value = remote::DEFAULT_LISTEN)]
    pub listen: Option<String>,
    /// How many remote workers the run takes at once (default: the
    /// manifest's `[remote] slots`, else 2).
    #[arg(long, value_name = "N")]
    pub remote_slots: Option<usize>,
    #[command(flatten)]
    pub tls: remote::TlsArgs,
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

/// `--foxglove ADDR`: an IP address and a port (the SDK's server binds it).
fn parse_live_addr(s: &str) -> Result<String, String> {
    s.parse::<std::net::SocketAddr>()
        .map(|_| s.to_string())
        .map_err(|_| format!("'{s}': expected HOST:PORT with an IP host, e.g. 127.0.0.1:8765"))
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

/// `--topics`: a topic name (a comma would split the list the scan reader
/// is given).
fn parse_topic(s: &str) -> Result<String, String> {
    if s.is_empty() || s.contains(',') || s.contains(char::is_whitespace) {
        return Err(format!("'{s}': expected a topic name such as /scan"));
    }
    Ok(s.to_string())
}

/// `--topics` that leave out the recording's scan topic: the usage error
/// (exit 2), found before anything starts. `None` when they hold it, or
/// when the recording cannot say (the scan reader then reports).
fn topics_problem(args: &Args, recording: &std::path::Path) -> Option<String> {
    if args.topics.is_empty() {
        return None;
    }
    let files = recordings::bag::resolve_bag(recording).ok()?;
    if files.storage == recordings::bag::Storage::Other {
        return Some(format!(
            "--topics {}: {} is a CARMEN log, it has no topics",
            args.topics.join(" "),
            recording.display()
        ));
    }
    let summary = recordings::bag::read_recording_summary(&files).ok()?;
    let scan = recordings::replay::choose_scan_topic(
        recording,
        &summary,
        &args.remap,
        args.scan_topic.as_deref(),
    )
    .ok()?;
    recordings::replay::check_topics(&scan, &args.topics).err()
}

pub fn default_manifest(segments: bool) -> PathBuf {
    PathBuf::from(if segments {
        "launch/segments.toml"
    } else {
        "launch/default.toml"
    })
}

/// The segmenter profile to impose: the one asked for; else none when the
/// manifest's segmenter says `--profile` itself; else `strict` for a
/// simulated recording (clean geometry: the strict profile drops the rough,
/// slanted pieces a door recess seen obliquely makes) and `default` for the
/// logs of real robots.
fn segmenter_profile(
    args: &Args,
    manifest: &manifest::Manifest,
) -> Option<geometry::SegmenterProfile> {
    if let Some(p) = args.segmenter_profile {
        return Some(p);
    }
    if args.segments.is_some() || !manifest.nodes.iter().any(|n| service_is(n, SEGMENTER)) {
        return None; // nothing is segmented
    }
    let segmenter_says = manifest.nodes.iter().any(|n| {
        service_is(n, SEGMENTER)
            && n.args
                .iter()
                .any(|a| a == "--profile" || a.starts_with("--profile="))
    });
    if segmenter_says {
        return None;
    }
    Some(profile_for(&replayed_recording(args, manifest)?))
}

/// The recording the run replays: `--recording`, or the manifest scan
/// reader's (relative to the manifest); none without a scan reader.
fn replayed_recording(args: &Args, manifest: &manifest::Manifest) -> Option<PathBuf> {
    if args.segments.is_some() {
        return None;
    }
    let reader = manifest.nodes.iter().find(|n| service_is(n, SCAN_READER))?;
    args.recording.clone().or_else(|| {
        let at = reader.args.iter().position(|a| a == "--recording")?;
        let p = PathBuf::from(reader.args.get(at + 1)?);
        let dir = manifest.file.parent().unwrap_or(std::path::Path::new("."));
        Some(if p.is_relative() { dir.join(p) } else { p })
    })
}

fn service_is(n: &manifest::NodeSpec, name: &str) -> bool {
    matches!(&n.binary, manifest::BinarySource::Service(s) if s == name)
}

/// `--foxglove`: the label aggregator serves the live view, and reads the
/// scans and the settled segments beside the pipeline: the scan reader's
/// and the segmenter's live outputs, thinned at the producer to a
/// display's rate (`stage::live_feed`); a segment map's source sends its
/// few chunks as they are.
fn add_live_view_edges(manifest: &mut manifest::Manifest) -> Result<()> {
    use manifest::PayloadType;
    let mut wire_output = |service: &str, output: &str, payload: PayloadType| {
        manifest
            .nodes
            .iter_mut()
            .find(|n| service_is(n, service))
            .map(|n| {
                n.outputs.insert(output.to_string(), payload);
                manifest::InputRef {
                    node: n.id.clone(),
                    output: output.to_string(),
                }
            })
    };
    let scans = wire_output(SCAN_READER, "live_scans", PayloadType::Scans);
    let segments = wire_output(SEGMENTER, "live_segments", PayloadType::Segments);
    let segments = segments.or_else(|| {
        manifest
            .nodes
            .iter()
            .find(|n| service_is(n, SEGMENT_SOURCE) && n.outputs.contains_key("segments"))
            .map(|n| manifest::InputRef {
                node: n.id.clone(),
                output: "segments".to_string(),
            })
    });
    let Some(aggregator) = manifest
        .nodes
        .iter_mut()
        .find(|n| service_is(n, LABEL_AGGREGATOR))
    else {
        anyhow::bail!("--foxglove: the graph has no label-aggregator to serve the live view");
    };
    if let Some(s) = scans {
        aggregator.inputs.insert("live_scans".into(), s);
    }
    if let Some(s) = segments {
        aggregator.inputs.insert("live_segments".into(), s);
    }
    Ok(())
}

/// `strict` for a recording made by `lintel simulate` (it has
/// `/ground_truth`: an MCAP file, or a bag folder or `.db3` holding one),
/// `default` for any other (CARMEN logs, robots' bags).
pub fn profile_for(recording: &std::path::Path) -> geometry::SegmenterProfile {
    // `.mcap`, `.db3`, or either zstd-compressed whole (`.mcap.zstd`).
    let bag_like = recording.is_dir()
        || recordings::bag::storage_of_file(recording) != recordings::bag::Storage::Other;
    let simulated = bag_like
        && recordings::bag::resolve_bag(recording)
            .and_then(|files| recordings::bag::read_recording_summary(&files))
            .is_ok_and(|s| s.channel(sim::ground_truth::TOPIC).is_some());
    if simulated {
        geometry::SegmenterProfile::Strict
    } else {
        geometry::SegmenterProfile::Default
    }
}

pub fn run(args: Args) -> Result<ExitCode> {
    let manifest_path = args
        .manifest
        .clone()
        .unwrap_or_else(|| default_manifest(args.segments.is_some()));
    let mut manifest =
        match manifest::load_manifest(&manifest_path, crate::launch::services::CATALOGUE) {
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
        overrides.push((SCAN_READER.into(), "--recording".into(), abs(r)));
        overrides.push((LABEL_AGGREGATOR.into(), "--title".into(), abs(r)));
        overrides.push((LABEL_AGGREGATOR.into(), "--ground-truth".into(), abs(r)));
    }
    // The scans and poses of the replayed recording go into labels.mcap,
    // read as the scan reader reads them.
    if let Some(r) = replayed_recording(&args, &manifest) {
        overrides.push((LABEL_AGGREGATOR.into(), "--recording".into(), abs(&r)));
        if !args.remap.is_empty() {
            overrides.push((
                LABEL_AGGREGATOR.into(),
                "--remap".into(),
                args.remap.join(","),
            ));
        }
        if let Some(t) = &args.scan_topic {
            overrides.push((LABEL_AGGREGATOR.into(), "--scan-topic".into(), t.clone()));
        }
        if let Some(f) = &args.fixed_frame {
            overrides.push((LABEL_AGGREGATOR.into(), "--fixed-frame".into(), f.clone()));
        }
    }
    if let Some(addr) = &args.foxglove {
        add_live_view_edges(&mut manifest)?;
        overrides.push((LABEL_AGGREGATOR.into(), "--foxglove".into(), addr.clone()));
    }
    if let Some(rate) = args.rate {
        overrides.push((SCAN_READER.into(), "--rate".into(), rate.to_string()));
    }
    if args.loop_playback {
        overrides.push((SCAN_READER.into(), "--loop".into(), String::new()));
    }
    if let Some(s) = args.start_offset {
        overrides.push((SCAN_READER.into(), "--start-offset".into(), s.to_string()));
    }
    if let Some(d) = args.playback_duration {
        overrides.push((
            SCAN_READER.into(),
            "--playback-duration".into(),
            d.to_string(),
        ));
    }
    if let Some(t) = &args.scan_topic {
        overrides.push((SCAN_READER.into(), "--scan-topic".into(), t.clone()));
    }
    if !args.remap.is_empty() {
        // One value: a repeated flag would be overridden to its last.
        overrides.push((SCAN_READER.into(), "--remap".into(), args.remap.join(",")));
    }
    if let Some(f) = &args.fixed_frame {
        overrides.push((SCAN_READER.into(), "--fixed-frame".into(), f.clone()));
    }
    if !args.topics.is_empty() {
        if let Some(problem) = args
            .recording
            .as_deref()
            .and_then(|r| topics_problem(&args, r))
        {
            eprintln!("error: {problem}");
            return Ok(ExitCode::from(2));
        }
        overrides.push((SCAN_READER.into(), "--topics".into(), args.topics.join(",")));
    }
    if let Some(p) = segmenter_profile(&args, &manifest) {
        if args.segmenter_profile.is_none() && !args.quiet {
            eprintln!(
                "lintel: segmenter profile `{}` ({}; --segmenter-profile chooses)",
                p.name(),
                if p == geometry::SegmenterProfile::Strict {
                    "a simulated recording: clean geometry"
                } else {
                    "a recording of a real laser"
                }
            );
        }
        overrides.push((SEGMENTER.into(), "--profile".into(), p.name().into()));
    }
    if let Some(s) = &args.segments {
        if !s.exists() {
            anyhow::bail!("segment map {} does not exist", s.display());
        }
        overrides.push((SEGMENT_SOURCE.into(), "--segments".into(), abs(s)));
        overrides.push((LABEL_AGGREGATOR.into(), "--title".into(), abs(s)));
    }
    if let Some(scale) = args.scale {
        overrides.push((SEGMENT_SOURCE.into(), "--scale".into(), scale.to_string()));
    }
    if let Some(m) = &args.model {
        overrides.push((MAP_WORKER.into(), "--model".into(), abs(m)));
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
        remote: crate::launch::run::remote_options(
            &manifest,
            args.listen.as_deref(),
            args.remote_slots,
            args.tls.files()?,
        )?,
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

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use geometry::SegmenterProfile;

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        run: Args,
    }

    fn args(argv: &[&str]) -> Args {
        Cli::try_parse_from(std::iter::once("run").chain(argv.iter().copied()))
            .unwrap()
            .run
    }

    fn root(p: &str) -> String {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(p)
            .to_string_lossy()
            .into_owned()
    }

    fn default_graph() -> manifest::Manifest {
        manifest::load_manifest(
            std::path::Path::new(&root("launch/default.toml")),
            crate::launch::services::CATALOGUE,
        )
        .unwrap()
    }

    #[test]
    fn a_simulated_recording_is_segmented_strictly_and_a_real_log_by_default() {
        let m = default_graph();
        // The manifest's own recording, recordings/office.mcap, is simulated.
        assert_eq!(
            segmenter_profile(&args(&[]), &m),
            Some(SegmenterProfile::Strict)
        );
        let log = root("../shared/datasets/carmen/aces.log.gz");
        assert_eq!(
            segmenter_profile(&args(&["--recording", &log]), &m),
            Some(SegmenterProfile::Default)
        );
        assert_eq!(
            segmenter_profile(&args(&["--segmenter-profile", "default"]), &m),
            Some(SegmenterProfile::Default),
            "asked for, it wins"
        );
    }

    #[test]
    fn a_segment_map_is_not_segmented() {
        let m = default_graph();
        let map = root("../shared/datasets/radish-rm/a.map");
        assert_eq!(segmenter_profile(&args(&["--segments", &map]), &m), None);
    }

    #[test]
    fn a_manifest_that_names_the_profile_keeps_it() {
        let mut m = default_graph();
        let seg = m
            .nodes
            .iter_mut()
            .find(|n| n.id == "segmenter")
            .expect("the default graph has a segmenter");
        seg.args = vec!["--profile".into(), "default".into()];
        assert_eq!(segmenter_profile(&args(&[]), &m), None);
        assert_eq!(
            segmenter_profile(&args(&["--segmenter-profile", "strict"]), &m),
            Some(SegmenterProfile::Strict)
        );
    }

    #[test]
    fn foxglove_takes_an_address_or_serves_on_the_default_one() {
        assert_eq!(args(&[]).foxglove, None);
        assert_eq!(
            args(&["--foxglove"]).foxglove.as_deref(),
            Some("127.0.0.1:8765")
        );
        assert_eq!(
            args(&["--foxglove", "0.0.0.0:9000"]).foxglove.as_deref(),
            Some("0.0.0.0:9000")
        );
        assert!(Cli::try_parse_from(["run", "--foxglove", "localhost"]).is_err());
    }

    #[test]
    fn a_live_run_feeds_the_aggregator_the_scans_and_the_segments() {
        let mut m = default_graph();
        add_live_view_edges(&mut m).unwrap();
        let agg = m.node("label-aggregator").unwrap();
        assert_eq!(
            agg.inputs["live_scans"].to_string(),
            "scan-reader/live_scans"
        );
        assert_eq!(
            agg.inputs["live_segments"].to_string(),
            "segmenter/live_segments"
        );
        // The pipeline keeps its own consumers, and the graph is valid.
        assert_eq!(
            m.node("segmenter").unwrap().inputs["scans"].to_string(),
            "scan-reader/scans"
        );
        assert_eq!(manifest::validate(&m), Vec::new());
        let mut seg = manifest::load_manifest(
            std::path::Path::new(&root("launch/segments.toml")),
            crate::launch::services::CATALOGUE,
        )
        .unwrap();
        add_live_view_edges(&mut seg).unwrap();
        let agg = seg.node("label-aggregator").unwrap();
        assert!(!agg.inputs.contains_key("live_scans"), "no scans to show");
        assert_eq!(
            agg.inputs["live_segments"].to_string(),
            "segment-source/segments"
        );
    }

    /// With nobody watching, a live run must cost the pipeline nothing: the
    /// producers' live outputs never wait for the aggregator, which opens
    /// them only for a client. A segment map's segments stay lossless.
    #[test]
    fn only_the_live_feeds_are_live_edges() {
        use crate::launch::plan::{plan_run, PlanSettings};
        let settings = PlanSettings {
            cores: 2,
            transport: bus::Transport::InProcess,
            out_dir: None,
            backpressure_timeout: std::time::Duration::from_secs(1),
            connect_timeout: std::time::Duration::from_secs(1),
        };
        let mut m = default_graph();
        add_live_view_edges(&mut m).unwrap();
        let plan = plan_run(&m, &settings).unwrap();
        let config = |id: &str| {
            &plan
                .instances
                .iter()
                .find(|i| i.node_id == id)
                .unwrap()
                .config
        };
        let agg = config("label-aggregator");
        assert!(agg.inputs["live_scans"].live && agg.inputs["live_segments"].live);
        assert!(!agg.inputs["labels"].live && !agg.inputs["plans"].live);
        assert!(config("scan-reader").outputs["live_scans"].live);
        assert!(!config("scan-reader").outputs["scans"].live);
        assert!(config("segmenter").outputs["live_segments"].live);
        assert!(!config("segmenter").outputs["segments"].live);
        let live: Vec<_> = plan
            .edges
            .iter()
            .filter(|e| e.live)
            .map(|e| e.input.as_str())
            .collect();
        assert_eq!(live, ["live_scans", "live_segments"]);

        let mut seg = manifest::load_manifest(
            std::path::Path::new(&root("launch/segments.toml")),
            crate::launch::services::CATALOGUE,
        )
        .unwrap();
        add_live_view_edges(&mut seg).unwrap();
        let plan = plan_run(&seg, &settings).unwrap();
        assert!(
            plan.edges.iter().all(|e| !e.live),
            "a segment map's segments are data"
        );
        let agg = &plan
            .instances
            .iter()
            .find(|i| i.node_id == "label-aggregator")
            .unwrap()
            .config;
        assert!(!agg.inputs["live_segments"].live);
    }

    #[test]
    fn labels_mcap_reads_the_recording_the_run_replays() {
        let m = default_graph();
        let r = replayed_recording(&args(&[]), &m).unwrap();
        assert!(r.ends_with("recordings/office.mcap"), "{}", r.display());
        let other = replayed_recording(&args(&["--recording", "x.mcap"]), &m).unwrap();
        assert_eq!(other, PathBuf::from("x.mcap"));
        let map = root("../shared/datasets/radish-rm/a.map");
        assert_eq!(replayed_recording(&args(&["--segments", &map]), &m), None);
    }
}
