//! `label-aggregator`: the labels of every partition in, one labelled map out.
//!
//! Stitching rule: every segment is in the core of exactly one partition, and
//! that partition's label is the segment's label; halo copies (context for a
//! neighbouring partition) never override it. For a segment that arrives only
//! as halo (no core answer), the copy deepest inside its partition wins. Ties
//! break by partition id, so the output does not depend on arrival order or on
//! the number of workers.

pub mod foxglove_schema;
pub mod live;
pub mod outputs;

use stage::{live_port, optional_port, port, Channels, PayloadType, ServiceInfo};
use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, Result};
use bus::{Event, Node};
use feature_records::Stitcher;
use geometry::{Label, Segment};
use serde::Serialize;
use wire::{Labels, NameDecoder, Names, PlannedPartition, Plans, Scans, Segments};

use crate::live::LiveView;

use crate::outputs::write_whole;
use feature_records::convert::label_from_wire;
use labelling::metrics::Confusion;

#[derive(clap::Parser, Debug, Clone)]
#[command(
    name = "label-aggregator",
    about = "Stitch partition labels into the labelled map and write the outputs"
)]
pub struct Args {
    /// Output directory (default: the run directory).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// A recording whose `/ground_truth` channel (from `lintel simulate`)
    /// scores the labels: each segment takes the label of the primitive it
    /// overlaps (see `sim::ground_truth::label_segment`).
    #[arg(long)]
    pub ground_truth: Option<PathBuf>,
    /// Title of the map picture (default: the input's name).
    #[arg(long)]
    pub title: Option<PathBuf>,
    /// Serve the run live on HOST:PORT with the Foxglove SDK's WebSocket
    /// server (see [`crate::live`]): the labels as partitions are
    /// classified, and the scans, poses and segments of the `scans` and
    /// `segments` inputs when the graph gives them.
    #[arg(long, value_name = "HOST:PORT")]
    pub foxglove: Option<String>,
    /// The recording the run replays (as the scan reader is given it): its
    /// scans and laser poses are copied into `labels.mcap` beside the labels.
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// The scan reader's `--remap`, to read that recording as it did.
    #[arg(long, value_name = "FROM:=TO", value_delimiter = ',')]
    pub remap: Vec<String>,
    /// The scan reader's `--scan-topic`.
    #[arg(long, value_name = "TOPIC")]
    pub scan_topic: Option<String>,
    /// The scan reader's `--fixed-frame`.
    #[arg(long, value_name = "FRAME")]
    pub fixed_frame: Option<String>,
}

/// The replayed recording as the scan reader reads it (same topics, remaps
/// and fixed frame), for the scans of `labels.mcap`.
fn replayed_scans(args: &Args) -> Option<recordings::replay::ScanSource> {
    let options = recordings::replay::ReplayOptions {
        recording: args.recording.clone()?,
        remap: args.remap.clone(),
        scan_topic: args.scan_topic.clone(),
        topics: Vec::new(),
        fixed_frame: args.fixed_frame.clone(),
    };
    match recordings::replay::ScanSource::open(&options) {
        Ok(s) => Some(s),
        Err(e) => {
            eprintln!(
                "label-aggregator: warning: labels.mcap without the scans: {:#}",
                anyhow::Error::from(e)
            );
            None
        }
    }
}

/// One labelled segment of the output.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LabelledSegment {
    pub id: String,
    pub x1: f64,
    pub y1: f64,
    pub x2: f64,
    pub y2: f64,
    pub label: Label,
    pub confidence: f64,
    /// The corridor partition whose answer it got (the partitioner names
    /// each by a hash of its records): the field `partition` of
    /// labels.json and labels.csv.
    pub partition: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth: Option<Label>,
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub indeterminate: bool,
    /// The laser saw it from the left of (x1, y1) → (x2, y2): the side of
    /// the free space the robot stood in (lintel's segmenter says so).
    #[serde(skip_serializing_if = "std::ops::Not::not", default)]
    pub seen_from_left: bool,
}

impl LabelledSegment {
    pub fn segment(&self) -> Segment {
        Segment::from_coords(self.x1, self.y1, self.x2, self.y2)
    }
}

pub fn run(node: &Node, args: Args) -> Result<()> {
    let mut input = node.input::<Labels>("labels")?;
    // The partitioner's plans (absent in graphs without a partitioner).
    let mut plans = match node.config().inputs.contains_key("plans") {
        true => Some(node.input::<Plans>("plans")?),
        false => None,
    };
    // The names of the segments (a segment map file's ids), when the graph
    // starts from one: they come from the segment source, while the workers run.
    let mut names = match node.config().inputs.contains_key("names") {
        true => Some(node.input::<Names>("names")?),
        false => None,
    };
    let mut name_decoder = names.as_ref().map(|_| NameDecoder::default());
    // The live view's extra inputs (present in a `--foxglove` run). A live
    // edge (the scan reader's and the segmenter's feeds) is opened only once
    // a client wants what it carries, and never holds up the end: with
    // nobody watching it costs nothing. A lossless one (a segment map's
    // segments) is read from the start, as any input.
    let live_edge = |port: &str| node.config().inputs.get(port).map(|s| s.live);
    let (scans_edge, segments_edge) = (
        live_edge(stage::live_feed::LIVE_SCANS),
        live_edge(stage::live_feed::LIVE_SEGMENTS),
    );
    let mut scans = match scans_edge {
        Some(false) => Some(node.input::<Scans>(stage::live_feed::LIVE_SCANS)?),
        _ => None,
    };
    let mut segments = match segments_edge {
        Some(false) => Some(node.input::<Segments>(stage::live_feed::LIVE_SEGMENTS)?),
        _ => None,
    };
    let (mut scans_lazy, mut segments_lazy) =
        (scans_edge == Some(true), segments_edge == Some(true));
    let mut live = match &args.foxglove {
        Some(addr) => {
            let view = LiveView::start(addr)?;
            eprintln!(
                "label-aggregator: live view on ws://{} (Foxglove: open a connection to it)",
                view.addr()
            );
            Some(view)
        }
        None => None,
    };
    let mut stitcher = Stitcher::default();
    let mut solve_ns = 0u64;
    let mut interrupted = false;
    let mut labels_closed = false;
    let mut incoming_plan: Vec<PlannedPartition> = Vec::new();
    let mut plan: Option<(u32, Vec<PlannedPartition>)> = None;
    loop {
        let mut progressed = false;
        if !labels_closed {
            match input.try_recv()? {
                Some(Event::Input(b)) => {
                    let h = *b.header();
                    solve_ns += h.solve_ns;
                    if let Some(l) = live.as_mut() {
                        l.labels(h.partition, b.items());
                    }
                    stitcher.add(h.partition, h.revision, h.env.publisher, b.items());
                    progressed = true;
                }
                Some(Event::InputClosed) => labels_closed = true,
                Some(Event::Stop) => {
                    // Interrupted: write what has arrived, marked as partial.
                    node.note("interrupted", "true");
                    interrupted = true;
                    break;
                }
                None => {}
            }
        }
        let mut plans_closed = true;
        if let Some(p) = plans.as_mut() {
            match p.try_recv()? {
                Some(Event::Input(b)) => {
                    incoming_plan.extend_from_slice(b.items());
                    let h = *b.header();
                    if h.final_chunk == 1 {
                        let named = std::mem::take(&mut incoming_plan);
                        stitcher.prune(h.epoch, &named);
                        plan = Some((h.epoch, named));
                    }
                    progressed = true;
                    plans_closed = false;
                }
                Some(Event::InputClosed) => {}
                Some(Event::Stop) => {
                    node.note("interrupted", "true");
                    interrupted = true;
                    break;
                }
                None => plans_closed = false,
            }
        }
        let mut names_closed = true;
        if let Some(input) = names.as_mut() {
            match input.try_recv()? {
                Some(Event::Input(b)) => {
                    if let Some(d) = name_decoder.as_mut() {
                        d.add(b.header(), b.items())
                            .map_err(|e| anyhow::anyhow!("input `names`: {e}"))?;
                    }
                    progressed = true;
                    names_closed = false;
                }
                Some(Event::InputClosed) => names = None,
                Some(Event::Stop) => {
                    node.note("interrupted", "true");
                    interrupted = true;
                    break;
                }
                None => names_closed = false,
            }
        }
        // The live inputs: drained as they come (their producers also feed
        // the pipeline, which must not wait on the view).
        if let Some(view) = live.as_ref() {
            if scans_lazy && view.wants_scans() {
                scans = Some(node.input::<Scans>(stage::live_feed::LIVE_SCANS)?);
                scans_lazy = false;
            }
            if segments_lazy && view.wants_segments() {
                segments = Some(node.input::<Segments>(stage::live_feed::LIVE_SEGMENTS)?);
                segments_lazy = false;
            }
        }
        // Only lossless live inputs must close: a live edge's end may have
        // come before it was opened, or found it full.
        let mut live_closed = true;
        if let Some(input) = scans.as_mut() {
            match input.try_recv()? {
                Some(Event::Input(b)) => {
                    if let Some(l) = live.as_mut() {
                        l.scan(b.header(), b.items());
                    }
                    progressed = true;
                    live_closed &= scans_edge == Some(true);
                }
                Some(Event::InputClosed) => scans = None,
                Some(Event::Stop) => {
                    node.note("interrupted", "true");
                    interrupted = true;
                    break;
                }
                None => live_closed &= scans_edge == Some(true),
            }
        }
        if let Some(input) = segments.as_mut() {
            match input.try_recv()? {
                Some(Event::Input(b)) => {
                    // A live feed was opened for a client: the view keeps
                    // all of it. A segment map's segments, read from the
                    // start, go to the view only while someone watches.
                    if let Some(l) = live.as_mut() {
                        if segments_edge == Some(true) || l.wants_segments() {
                            l.segments(b.items());
                        }
                    }
                    progressed = true;
                    live_closed &= segments_edge == Some(true);
                }
                Some(Event::InputClosed) => segments = None,
                Some(Event::Stop) => {
                    node.note("interrupted", "true");
                    interrupted = true;
                    break;
                }
                None => live_closed &= segments_edge == Some(true),
            }
        }
        if labels_closed && plans_closed && names_closed && live_closed {
            break;
        }
        if !progressed {
            node.wait(std::time::Duration::from_millis(100))?;
        }
    }
    // What the live edges still hold goes to the view before it closes.
    if let (Some(view), false) = (live.as_mut(), interrupted) {
        while let Some(Some(Event::Input(b))) = scans.as_mut().map(|i| i.try_recv()).transpose()? {
            view.scan(b.header(), b.items());
        }
        while let Some(Some(Event::Input(b))) =
            segments.as_mut().map(|i| i.try_recv()).transpose()?
        {
            if segments_edge == Some(true) || view.wants_segments() {
                view.segments(b.items());
            }
        }
    }
    // With a plan, the map is exactly its partitions.
    if let Some((epoch, named)) = &plan {
        node.count("plan_epoch", u64::from(*epoch));
        let (s, missing) = stitcher.for_plan(named);
        if !missing.is_empty() && !interrupted {
            anyhow::bail!(
                "{} of the {} partitions of the final plan got no labels (first: {:016x})",
                missing.len(),
                named.len(),
                missing[0]
            );
        }
        stitcher = s;
    }
    let ids: Option<Vec<String>> = name_decoder.map(NameDecoder::into_names);
    let stitched = stitcher.stitch();
    let mut out = Vec::with_capacity(stitched.len());
    for (seg, pid, l) in &stitched {
        let id = ids
            .as_ref()
            .and_then(|v| v.get(*seg as usize))
            .filter(|name| !name.is_empty())
            .cloned()
            .unwrap_or_else(|| seg.to_string());
        out.push(LabelledSegment {
            id,
            x1: l.geom[0],
            y1: l.geom[1],
            x2: l.geom[2],
            y2: l.geom[3],
            label: label_from_wire(l.label).unwrap_or(Label::Other),
            confidence: l.confidence as f64,
            partition: *pid,
            truth: label_from_wire(l.truth),
            indeterminate: l.indeterminate == 1,
            seen_from_left: l.seen_from_left(),
        });
    }
    if let Some(p) = args
        .ground_truth
        .as_ref()
        .and_then(|p| recordings::bag::resolve_bag(p).ok())
        .filter(|b| b.storage == recordings::bag::Storage::Mcap)
        // Ground truth is written once, with the recording's end: in a split
        // bag, in its last file.
        .and_then(|b| b.files.last().cloned())
    {
        match recordings::mcap_io::read_json_channel(&p, sim::ground_truth::TOPIC) {
            Ok(Some(v)) => {
                let gt = sim::ground_truth::GroundTruth::from_json(&v)
                    .with_context(|| format!("ground truth of {}", p.display()))?;
                let mut matched = 0u64;
                for s in &mut out {
                    if s.truth.is_none() {
                        // Every segment a primitive covers is scored, by
                        // the label of most of its length.
                        s.truth = sim::ground_truth::label_by_length(
                            &gt,
                            &s.segment(),
                            sim::ground_truth::DEFAULT_TOLERANCE,
                        )
                        .map(|(l, _)| l);
                        matched += s.truth.is_some() as u64;
                    }
                }
                node.count("segments_with_ground_truth", matched);
            }
            Ok(None) => {}
            Err(e) => eprintln!("warning: no ground truth from {}: {e}", p.display()),
        }
    }
    let dir = args.out.clone().or_else(|| node.config().out_dir.clone());
    let mut summary = summarise(&out, stitcher.partitions(), stitcher.workers());
    summary.interrupted = interrupted;
    if let Some(dir) = dir {
        let title = args
            .title
            .as_ref()
            .and_then(|p| p.file_name())
            .map(|n| format!("lintel · {}", n.to_string_lossy()))
            .unwrap_or_else(|| "lintel labelled map".into());
        // The directory first: the writers start together.
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("creating the output directory {}", dir.display()))?;
        // The workers are done: the three writers share the cores (a
        // million-segment map takes seconds each).
        std::thread::scope(|scope| -> Result<()> {
            let pictures =
                scope.spawn(|| crate::outputs::write_pictures(&dir, &title, &out, &summary));
            let scene = scope.spawn(|| {
                let scans = replayed_scans(&args);
                match crate::outputs::write_scene_mcap(&dir, &out, scans.as_ref()) {
                    // The labels matter more than the scans beside them.
                    Err(e) if scans.is_some() => {
                        eprintln!(
                            "label-aggregator: warning: labels.mcap without the scans: {e:#}"
                        );
                        crate::outputs::write_scene_mcap(&dir, &out, None)
                    }
                    done => done,
                }
            });
            let mut results = write_outputs(&dir, &out, &summary);
            results.extend(pictures.join().unwrap_or_else(|_| {
                vec![
                    (
                        "map.svg",
                        Err(anyhow::anyhow!("the picture writer panicked")),
                    ),
                    (
                        "map.png",
                        Err(anyhow::anyhow!("the picture writer panicked")),
                    ),
                ]
            }));
            results.push((
                "labels.mcap",
                scene
                    .join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("the scene writer panicked"))),
            ));
            report_outputs(&dir, results)
        })?;
    }
    node.count("segments", out.len() as u64);
    node.count("partitions", stitcher.partitions() as u64);
    node.count("solve_ns", solve_ns);
    node.count("late_answers", stitcher.late_answers());
    if let Some(view) = live {
        let stats = view.finish();
        node.count("live_frames", stats.published);
        node.count("live_frames_dropped", stats.dropped);
        eprintln!(
            "label-aggregator: live view: {} frames published, {} client(s); {} frames dropped because the view was behind (a slow client's oldest frames beyond its queue of {} are dropped by the SDK's server, which does not count them)",
            stats.published,
            stats.clients,
            stats.dropped,
            crate::live::CLIENT_BACKLOG
        );
    }
    print!("{}", summary.render());
    Ok(())
}

/// What the run produced, for the terminal and for `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct MapSummary {
    pub segments: usize,
    pub per_label: BTreeMap<String, usize>,
    pub partitions: usize,
    pub workers: usize,
    pub indeterminate: usize,
    /// The run was stopped before its input ended: the outputs hold the
    /// partitions that had arrived.
    pub interrupted: bool,
    /// Share of the scored segments labelled right.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub accuracy: Option<f64>,
    /// Share of the scored segments' length labelled right.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub accuracy_by_length: Option<f64>,
    /// Share of the map's length that has no ground truth (not scored).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unscored_length_share: Option<f64>,
    #[serde(skip)]
    pub confusion: Option<Confusion>,
}

impl MapSummary {
    pub fn render(&self) -> String {
        let mut s = format!(
            "labelled map: {} segments ({} door, {} wall, {} other) · {} partitions · {} workers\n",
            self.segments,
            self.per_label.get("door").unwrap_or(&0),
            self.per_label.get("wall").unwrap_or(&0),
            self.per_label.get("other").unwrap_or(&0),
            self.partitions,
            self.workers
        );
        if self.indeterminate > 0 {
            s.push_str(&format!(
                "shown indeterminate (credal; other labels not ruled out for the rest): {} segments\n",
                self.indeterminate
            ));
        }
        if let (Some(a), Some(c)) = (self.accuracy, &self.confusion) {
            s.push_str(&format!(
                "accuracy against ground truth: {:.1}% of {} segments, {:.1}% by length; {:.1}% of the map's length unscored\n",
                100.0 * a,
                c.total(),
                100.0 * self.accuracy_by_length.unwrap_or(f64::NAN),
                100.0 * self.unscored_length_share.unwrap_or(f64::NAN),
            ));
            s.push_str(&c.render());
        }
        s
    }
}

pub fn summarise(segments: &[LabelledSegment], partitions: usize, workers: usize) -> MapSummary {
    let mut per_label = BTreeMap::new();
    for l in Label::ALL {
        per_label.insert(l.as_str().to_string(), 0);
    }
    let mut confusion = Confusion::default();
    let mut indeterminate = 0;
    let (mut total_len, mut scored_len, mut right_len) = (0.0, 0.0, 0.0);
    for s in segments {
        *per_label.get_mut(s.label.as_str()).unwrap() += 1;
        let len = s.segment().length();
        let len = if len.is_finite() { len } else { 0.0 };
        total_len += len;
        if let Some(t) = s.truth {
            confusion.add(t, s.label);
            scored_len += len;
            if t == s.label {
                right_len += len;
            }
        }
        indeterminate += s.indeterminate as usize;
    }
    let has_truth = confusion.total() > 0;
    MapSummary {
        segments: segments.len(),
        per_label,
        partitions,
        workers,
        indeterminate,
        interrupted: false,
        accuracy: has_truth.then(|| confusion.accuracy()),
        accuracy_by_length: (has_truth && scored_len > 0.0).then(|| right_len / scored_len),
        unscored_length_share: (has_truth && total_len > 0.0).then(|| 1.0 - scored_len / total_len),
        confusion: has_truth.then_some(confusion),
    }
}

/// Write `labels.json`, `summary.json` and `labels.csv`, each whole or not
/// at all, and say how each went (one failing does not stop the others).
pub fn write_outputs(
    dir: &std::path::Path,
    segments: &[LabelledSegment],
    summary: &MapSummary,
) -> Vec<(&'static str, Result<()>)> {
    if let Err(e) = std::fs::create_dir_all(dir) {
        let why = format!("creating {}: {e}", dir.display());
        return ["labels.json", "summary.json", "labels.csv"]
            .map(|n| (n, Err(anyhow::anyhow!("{why}"))))
            .into();
    }
    let mut results = Vec::new();
    // labels.json depends only on the input and the model (not on workers or
    // timing), so runs can be compared byte for byte; the run's shape goes to summary.json.
    #[derive(Serialize)]
    struct LabelsFile<'a> {
        segments: &'a [LabelledSegment],
    }
    // Streamed to the file: a million segments never sit in memory as text.
    let labels = write_whole(&dir.join("labels.json"), |w| {
        serde_json::to_writer_pretty(&mut *w, &LabelsFile { segments })?;
        Ok(())
    });
    results.push(("labels.json", labels));
    let summary = write_whole(&dir.join("summary.json"), |w| {
        serde_json::to_writer_pretty(&mut *w, summary)?;
        Ok(())
    });
    results.push(("summary.json", summary));
    // Through the `csv` crate: an id with a comma, quote or newline (a
    // segment map's ids are the user's) is quoted, not a broken row.
    let csv = write_whole(&dir.join("labels.csv"), |w| {
        let mut out = csv::Writer::from_writer(w);
        out.write_record([
            "id",
            "x1",
            "y1",
            "x2",
            "y2",
            "label",
            "confidence",
            "partition",
            "truth",
        ])?;
        for s in segments {
            out.write_record([
                s.id.as_str(),
                &s.x1.to_string(),
                &s.y1.to_string(),
                &s.x2.to_string(),
                &s.y2.to_string(),
                s.label.as_str(),
                &format!("{:.4}", s.confidence),
                &s.partition.to_string(),
                s.truth.map(|t| t.as_str()).unwrap_or(""),
            ])?;
        }
        out.flush()?;
        Ok(())
    });
    results.push(("labels.csv", csv));
    results
}

/// Says which outputs are whole and which could not be written; an error
/// naming the missing ones if any is.
pub fn report_outputs(
    dir: &std::path::Path,
    results: Vec<(&'static str, Result<()>)>,
) -> Result<()> {
    let whole: Vec<&str> = results
        .iter()
        .filter(|r| r.1.is_ok())
        .map(|r| r.0)
        .collect();
    let failed: Vec<(&str, anyhow::Error)> = results
        .into_iter()
        .filter_map(|(n, r)| r.err().map(|e| (n, e)))
        .collect();
    if failed.is_empty() {
        return Ok(());
    }
    for (name, e) in &failed {
        eprintln!("label-aggregator: {name} not written: {e:#}");
    }
    anyhow::bail!(
        "{} of {} outputs in {} could not be written ({}); whole: {}",
        failed.len(),
        failed.len() + whole.len(),
        dir.display(),
        failed.iter().map(|f| f.0).collect::<Vec<_>>().join(", "),
        if whole.is_empty() {
            "none".to_string()
        } else {
            whole.join(", ")
        }
    )
}

/// The `label-aggregator` service's stage.
pub struct LabelAggregator;

impl stage::Stage for LabelAggregator {
    const INFO: ServiceInfo = ServiceInfo {
        name: "label-aggregator",
        // `live_scans` and `live_segments` feed the live view (`--foxglove`).
        // `names`: the segment map file's ids (from the segment source).
        inputs: &[
            port("labels", PayloadType::Labels),
            optional_port("names", PayloadType::Names),
            live_port("live_scans", PayloadType::Scans),
            live_port("live_segments", PayloadType::Segments),
        ],
        outputs: &[],
        channels: Channels {
            answered: None,
            announces: None,
            reads: Some("plans"),
        },
        summary: "collects the labels of all partitions into the labelled map",
    };
    type Args = Args;
    fn run(node: &bus::Node, args: Args) -> anyhow::Result<()> {
        run(node, args)
    }
}
