//! `label-aggregator`: the labels of every partition in, one labelled map out.
//!
//! Stitching rule: every segment is in the core of exactly one partition, and
//! that partition's label is the segment's label; halo copies (context for a
//! neighbouring partition) never override it. For a segment that arrives only
//! as halo (no core answer), the copy deepest inside its partition wins. Ties
//! break by partition id, so the output does not depend on arrival order or on
//! the number of workers.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, Result};
use bus::{Event, Node};
use geometry::{Label, Segment};
use serde::Serialize;
use wire::{Labels, PlannedPartition, Plans, WireLabel};

use crate::convert::label_from_wire;
use crate::metrics::Confusion;
use crate::outputs::write_whole;

#[derive(clap::Parser, Debug, Clone)]
#[command(
    name = "label-aggregator",
    about = "Stitch partition labels into the labelled map and write the outputs"
)]
pub struct Args {
    /// Output directory (default: the run directory).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The segment map file the run started from, to write its original ids.
    #[arg(long)]
    pub segments: Option<PathBuf>,
    /// A recording whose `/ground_truth` channel (from `lintel simulate`)
    /// scores the labels: each segment takes the label of the primitive it
    /// overlaps (see `sim::ground_truth::label_segment`).
    #[arg(long)]
    pub ground_truth: Option<PathBuf>,
    /// Title of the map picture (default: the input's name).
    #[arg(long)]
    pub title: Option<PathBuf>,
    /// Scale of that file (as given to the segment source).
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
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
    pub partition: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth: Option<Label>,
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub indeterminate: bool,
}

impl LabelledSegment {
    pub fn segment(&self) -> Segment {
        Segment::from_coords(self.x1, self.y1, self.x2, self.y2)
    }
}

/// The latest answer of each partition.
#[derive(Default)]
pub struct Stitcher {
    partitions: BTreeMap<u64, (u32, Vec<WireLabel>)>,
    workers: std::collections::BTreeSet<u32>,
    batches: u64,
    late_answers: u64,
}

impl Stitcher {
    /// One partition's answer. A second answer of the same partition and
    /// revision (a partition sent again after a deadline) is a late one: the
    /// first stands, and the late one is counted.
    pub fn add(&mut self, partition: u64, revision: u32, worker: u32, labels: &[WireLabel]) {
        self.batches += 1;
        self.workers.insert(worker);
        match self.partitions.entry(partition) {
            std::collections::btree_map::Entry::Vacant(v) => {
                v.insert((revision, labels.to_vec()));
            }
            std::collections::btree_map::Entry::Occupied(mut o) => {
                let e = o.get_mut();
                if revision > e.0 {
                    *e = (revision, labels.to_vec());
                } else if revision == e.0 {
                    self.late_answers += 1;
                }
            }
        }
    }

    /// Answers that came after the first of the same partition and revision.
    pub fn late_answers(&self) -> u64 {
        self.late_answers
    }

    pub fn partitions(&self) -> usize {
        self.partitions.len()
    }

    /// Forgets answers that a newer plan no longer lists: those of partitions
    /// dispatched before epoch `epoch` and not part of `plan`.
    pub fn prune(&mut self, epoch: u32, plan: &[PlannedPartition]) {
        let live: std::collections::HashSet<u64> = plan.iter().map(|p| p.partition).collect();
        self.partitions
            .retain(|name, (revision, _)| *revision >= epoch || live.contains(name));
    }

    /// The answers of exactly the partitions of `plan`, numbered by their
    /// place in it, and the partitions of the plan that have no answer.
    pub fn for_plan(&self, plan: &[PlannedPartition]) -> (Stitcher, Vec<u64>) {
        let mut out = Stitcher {
            partitions: BTreeMap::new(),
            workers: self.workers.clone(),
            batches: self.batches,
            late_answers: self.late_answers,
        };
        let mut missing = Vec::new();
        for p in plan {
            match self.partitions.get(&p.partition) {
                Some(a) => {
                    out.partitions.insert(u64::from(p.index), a.clone());
                }
                None => missing.push(p.partition),
            }
        }
        (out, missing)
    }

    pub fn workers(&self) -> usize {
        self.workers.len()
    }

    /// The stitched map, sorted by segment id.
    pub fn stitch(&self) -> Vec<(u64, u64, WireLabel)> {
        // (segment) → (is_core, depth, partition, label)
        let mut best: BTreeMap<u64, (bool, f32, u64, WireLabel)> = BTreeMap::new();
        for (&pid, (_, labels)) in &self.partitions {
            for l in labels {
                let cand = (l.core == 1, l.depth_inside, pid, *l);
                match best.get(&l.segment) {
                    None => {
                        best.insert(l.segment, cand);
                    }
                    Some(cur) => {
                        let better = (cand.0 && !cur.0)
                            || (cand.0 == cur.0
                                && (cand.1 > cur.1 || (cand.1 == cur.1 && cand.2 < cur.2)));
                        if better {
                            best.insert(l.segment, cand);
                        }
                    }
                }
            }
        }
        best.into_iter()
            .map(|(seg, (_, _, pid, l))| (seg, pid, l))
            .collect()
    }
}

pub fn run(node: &Node, args: Args) -> Result<()> {
    let mut input = node.input::<Labels>("labels")?;
    // The partitioner's plans (absent in graphs without a partitioner).
    let mut plans = match node.config().inputs.contains_key("plans") {
        true => Some(node.input::<Plans>("plans")?),
        false => None,
    };
    // The segment ids are read while the workers run (a million-segment map
    // takes a second to parse): at the end they are waited for, not read.
    let ids_reader = args.segments.clone().map(|p| {
        let scale = args.scale;
        std::thread::spawn(move || -> Result<Vec<String>> {
            Ok(recordings::segment_map::read_segment_map(&p, scale)
                .with_context(|| format!("reading {}", p.display()))?
                .segments
                .into_iter()
                .map(|s| s.id)
                .collect())
        })
    });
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
        if labels_closed && plans_closed {
            break;
        }
        if !progressed {
            node.wait(std::time::Duration::from_millis(100))?;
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
    let ids: Option<Vec<String>> = match ids_reader {
        Some(h) => Some(
            h.join()
                .unwrap_or_else(|_| Err(anyhow::anyhow!("reading the segment ids panicked")))?,
        ),
        None => None,
    };
    let stitched = stitcher.stitch();
    let mut out = Vec::with_capacity(stitched.len());
    for (seg, pid, l) in &stitched {
        let id = ids
            .as_ref()
            .and_then(|v| v.get(*seg as usize).cloned())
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
            .or(args.segments.as_ref())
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
            let scene = scope.spawn(|| crate::outputs::write_scene_mcap(&dir, &out));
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

#[cfg(test)]
mod tests {
    use super::*;

    fn label(segment: u64, label: Label, core: bool, depth: f32) -> WireLabel {
        WireLabel {
            segment,
            label: label.index() as u8,
            core: core as u8,
            depth_inside: depth,
            ..Default::default()
        }
    }

    #[test]
    fn core_answers_win_over_halo_and_order_does_not_matter() {
        let a = [
            label(1, Label::Door, true, 0.1),
            label(2, Label::Wall, false, 5.0),
        ];
        let b = [
            label(1, Label::Wall, false, 9.0),
            label(2, Label::Other, true, 0.2),
        ];
        let mut s1 = Stitcher::default();
        s1.add(0, 0, 0, &a);
        s1.add(1, 0, 1, &b);
        let mut s2 = Stitcher::default();
        s2.add(1, 0, 0, &b);
        s2.add(0, 0, 1, &a);
        let r1 = s1.stitch();
        assert_eq!(r1, s2.stitch());
        assert_eq!(label_from_wire(r1[0].2.label), Some(Label::Door));
        assert_eq!(label_from_wire(r1[1].2.label), Some(Label::Other));
    }

    #[test]
    fn a_later_revision_replaces_an_earlier_one() {
        let mut s = Stitcher::default();
        s.add(0, 1, 0, &[label(1, Label::Wall, true, 1.0)]);
        s.add(0, 0, 0, &[label(1, Label::Door, true, 1.0)]);
        assert_eq!(label_from_wire(s.stitch()[0].2.label), Some(Label::Wall));
        s.add(0, 2, 0, &[label(1, Label::Other, true, 1.0)]);
        assert_eq!(label_from_wire(s.stitch()[0].2.label), Some(Label::Other));
        assert_eq!(s.late_answers(), 0);
    }

    #[test]
    fn a_late_answer_of_the_same_revision_is_counted_and_the_first_stands() {
        let mut s = Stitcher::default();
        s.add(7, 1, 0, &[label(1, Label::Wall, true, 1.0)]);
        s.add(7, 1, 1, &[label(1, Label::Door, true, 1.0)]);
        assert_eq!(label_from_wire(s.stitch()[0].2.label), Some(Label::Wall));
        assert_eq!(s.late_answers(), 1);
    }

    #[test]
    fn the_map_is_exactly_the_final_plan_whatever_came_before() {
        let planned = |partition, index| PlannedPartition {
            partition,
            index,
            core_segments: 1,
        };
        let mut s = Stitcher::default();
        // Epoch 0: partition 0xa holds segment 1; epoch 1 replaced it by 0xb
        // and kept 0xc, answered in epoch 0.
        s.add(0xa, 0, 0, &[label(1, Label::Door, true, 1.0)]);
        s.add(0xc, 0, 0, &[label(2, Label::Wall, true, 1.0)]);
        s.add(0xb, 1, 1, &[label(1, Label::Other, true, 1.0)]);
        // An answer of a later epoch's partition (plan not seen yet) is kept.
        s.add(0xd, 2, 1, &[label(3, Label::Wall, true, 1.0)]);
        let plan = [planned(0xc, 0), planned(0xb, 1)];
        s.prune(1, &plan);
        assert_eq!(s.partitions(), 3, "0xa dropped, 0xd kept for its own plan");
        let (only, missing) = s.for_plan(&plan);
        assert!(missing.is_empty());
        let r = only.stitch();
        assert_eq!(r.len(), 2);
        assert_eq!((r[0].0, r[0].1), (1, 1), "segment 1 from plan entry 1");
        assert_eq!(label_from_wire(r[0].2.label), Some(Label::Other));
        assert_eq!((r[1].0, r[1].1), (2, 0));
        let (_, missing) = s.for_plan(&[planned(0xe, 0)]);
        assert_eq!(missing, vec![0xe]);
    }
}
