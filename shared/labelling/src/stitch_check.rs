//! How much partitioning costs: the stitched labels of the corridor-partitioned
//! pipeline (the partitioner's plan and records, the map worker's
//! classification, the aggregator's stitching rule — the same functions the
//! services run) against one unpartitioned MAP solve of the whole map.

use std::collections::BTreeMap;
use std::time::Instant;

use anyhow::{Context, Result};
use cralc::Ontology;
use geometry::Label;
use inference::{Method, SolveOptions};
use wire::FeatureRecord;

use crate::classify::partition_labels;
use crate::classify::{classify, ground_map_for_solving};
use feature_records::codec::decode;
use feature_records::Stitcher;
use feature_records::{partition_records, RecordIndex};

#[derive(Debug, Clone, serde::Serialize)]
pub struct StitchReport {
    pub segments: usize,
    pub partitions: usize,
    /// Segments whose stitched label equals the whole-map MAP label.
    pub agree: usize,
    /// log10 of the whole-map MAP assignment.
    pub whole_log10: f64,
    /// log10 of the best whole-map assignment that keeps the stitched labels
    /// (the other hidden variables re-optimised): `whole_log10 - stitched_log10`
    /// is what partitioning loses, never negative for an exact whole solve.
    pub stitched_log10: f64,
    /// How the whole map was solved (exact unless it is too wide).
    pub whole_method: String,
    pub whole_ms: f64,
    pub partitioned_ms: f64,
}

impl StitchReport {
    pub fn agreement(&self) -> f64 {
        if self.segments == 0 {
            1.0
        } else {
            self.agree as f64 / self.segments as f64
        }
    }
}

/// Classify `records` (one whole feature map, as the feature builder sends
/// it) both ways and compare.
pub fn compare_stitched_with_whole(
    onto: &Ontology,
    records: &[FeatureRecord],
    params: &partition::PartitionParams,
    opts: &SolveOptions,
) -> Result<StitchReport> {
    let whole = decode(records);
    let geometry = whole.geometry();
    let n = geometry.len();

    // One solve of the whole map.
    let t0 = Instant::now();
    let g = ground_map_for_solving(onto, &geometry, &whole.features)?;
    let sol = inference::solve_map(&g.network, &g.evidence, opts).context("whole-map MAP")?;
    let whole_ms = t0.elapsed().as_secs_f64() * 1e3;
    let whole_labels = abox::labels_from_assignment(onto, &g, &sol.assignment, n);

    // The partitioned pipeline, partition by partition.
    let t1 = Instant::now();
    let plan = partition::plan_partitions(&whole.features, &geometry, params);
    let index = RecordIndex::new(records);
    let mut stitcher = Stitcher::default();
    for p in &plan.partitions {
        let recs = partition_records(records, &index, &p.core, &p.halo);
        let d = decode(&recs);
        let c = classify(onto, &d.geometry(), &d.features, opts)
            .with_context(|| format!("partition {}", p.id))?;
        stitcher.add(p.id as u64, 0, 0, &partition_labels(&d, &c));
    }
    let stitched: BTreeMap<u64, Label> = stitcher
        .stitch()
        .into_iter()
        .filter_map(|(seg, _, l)| Label::from_index(l.label as usize).map(|x| (seg, x)))
        .collect();
    let partitioned_ms = t1.elapsed().as_secs_f64() * 1e3;

    let mut agree = 0;
    let type_node = onto
        .node_by_name(abox::TYPE_PARTITION)
        .context("the model has no segment-type partition")?;
    // The type variable's value of each label, looked up once.
    let value_of = |label: Label| {
        onto.nodes[type_node]
            .values
            .iter()
            .position(|name| name.parse::<Label>().ok() == Some(label))
    };
    let values: Vec<Option<usize>> = Label::ALL.iter().map(|&l| value_of(l)).collect();
    let mut evidence = g.evidence.clone();
    for (i, s) in whole.segments.iter().enumerate() {
        let label = stitched.get(&s.id).copied();
        if label.is_some() && label == whole_labels[i] {
            agree += 1;
        }
        if let (Some(label), Some(var)) = (label, g.var(type_node, i)) {
            if let Some(v) = values[label.index()] {
                evidence.push((var, v));
            }
        }
    }
    let kept = inference::solve_map(&g.network, &evidence, opts)
        .context("whole-map MAP with the stitched labels fixed")?;
    Ok(StitchReport {
        segments: n,
        partitions: plan.partitions.len(),
        agree,
        whole_log10: sol.log_prob / std::f64::consts::LN_10,
        stitched_log10: kept.log_prob / std::f64::consts::LN_10,
        whole_method: match sol.method {
            Method::Exact => "exact".to_string(),
            m => format!("{m:?}").to_lowercase(),
        },
        whole_ms,
        partitioned_ms,
    })
}
