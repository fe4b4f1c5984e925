//! Collective classification of one segment map (a whole map or one
//! corridor partition): ground the CRALC model over the map's ABox, solve
//! MAP, read the labels back as members of its `SegType` partition (the
//! CRALC concept partition of segment types, [`abox::TYPE_PARTITION`]).

use anyhow::{Context, Result};
use cralc::Ontology;
use features::FeatureMap;
use geometry::{Label, Segment};
use inference::{Method, SolveOptions};

/// A set of labels (bit [`Label::index`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct LabelSet(u8);

impl LabelSet {
    pub const EMPTY: LabelSet = LabelSet(0);
    pub const ALL: LabelSet = LabelSet(0b111);

    pub fn of(l: Label) -> LabelSet {
        LabelSet(1 << l.index())
    }
    pub fn with(self, l: Label) -> LabelSet {
        LabelSet(self.0 | 1 << l.index())
    }
    pub fn contains(self, l: Label) -> bool {
        self.0 >> l.index() & 1 == 1
    }
    pub fn len(self) -> usize {
        self.0.count_ones() as usize
    }
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
    /// `self` is a subset of `other`.
    pub fn is_subset(self, other: LabelSet) -> bool {
        self.0 & !other.0 == 0
    }
    pub fn iter(self) -> impl Iterator<Item = Label> {
        Label::ALL.into_iter().filter(move |&l| self.contains(l))
    }
    /// The labels joined by `|` (`door|wall`), or `-` for none.
    pub fn describe(self) -> String {
        if self.is_empty() {
            return "-".to_string();
        }
        self.iter().map(Label::as_str).collect::<Vec<_>>().join("|")
    }
}

/// The answer for every segment of the map, in input order.
///
/// For a credal model the exact credal MAP set of a segment (the labels that
/// are its MAP label under some distribution of the credal set) is not
/// computed; it is bracketed: `possible` ⊆ exact set ⊆ `outer`.
#[derive(Debug, Clone, PartialEq)]
pub struct Classification {
    pub labels: Vec<Label>,
    /// Normalised max-marginal of the chosen label.
    pub confidence: Vec<f64>,
    /// *Shown indeterminate*: `possible` holds more than one label, so some
    /// distribution of the credal set makes another label the MAP label.
    /// `false` does not certify the label: see `outer`.
    pub indeterminate: Vec<bool>,
    /// Inner set: the chosen label and every label found to be the MAP label
    /// under a distribution of the credal set (`inference::possible_values`).
    /// The chosen label alone for a precise model, or without credal sets.
    pub possible: Vec<LabelSet>,
    /// Outer set: the labels the outer bound (`inference::solve_credal_map`'s
    /// undominated values) could not exclude; every label that is the MAP
    /// label under some distribution is in it. A single label certifies the
    /// segment determinate. The chosen label alone for a precise model.
    pub outer: Vec<LabelSet>,
    /// 0 exact, 1 approximate, 2 credal.
    pub method: u32,
    pub log_prob: f64,
    pub ground_ns: u64,
    pub solve_ns: u64,
    pub variables: usize,
}

impl Classification {
    /// This classification of a map's runs given to its pieces: each piece
    /// takes everything of its run.
    pub fn spread(self, join: &crate::runs::RunJoin) -> Self {
        Classification {
            labels: join.spread(&self.labels),
            confidence: join.spread(&self.confidence),
            indeterminate: join.spread(&self.indeterminate),
            possible: join.spread(&self.possible),
            outer: join.spread(&self.outer),
            ..self
        }
    }

    /// The `(possible, outer)` sets of labels known without credal sets:
    /// inside, each chosen label alone; outside, every label for a credal
    /// model (nothing excluded) and the chosen label for a precise one.
    pub fn unbracketed_sets(labels: &[Label], credal: bool) -> (Vec<LabelSet>, Vec<LabelSet>) {
        let inner: Vec<LabelSet> = labels.iter().map(|&l| LabelSet::of(l)).collect();
        let outer = if credal {
            vec![LabelSet::ALL; labels.len()]
        } else {
            inner.clone()
        };
        (inner, outer)
    }
}

/// The model grounded over a segment map's ABox (segments, pairs, lines),
/// every observed variable kept (for UAI files and inspection).
pub fn ground_map(
    onto: &Ontology,
    segments: &[Segment],
    fm: &FeatureMap,
) -> Result<cralc::GroundNetwork> {
    ground_map_with(onto, segments, fm, &cralc::GroundOptions::default())
}

/// [`ground_map`] as the solver needs it: every leaf (a feature, a
/// relation between two segments' types) folded into a factor over its
/// parents (`cralc::GroundOptions::fold_leaves`). The same MAP and
/// max-marginals, without the millions of observed variables a large map's
/// pairs would otherwise ground.
pub fn ground_map_for_solving(
    onto: &Ontology,
    segments: &[Segment],
    fm: &FeatureMap,
) -> Result<cralc::GroundNetwork> {
    let opts = cralc::GroundOptions { fold_leaves: true };
    ground_map_with(onto, segments, fm, &opts)
}

fn ground_map_with(
    onto: &Ontology,
    segments: &[Segment],
    fm: &FeatureMap,
    opts: &cralc::GroundOptions,
) -> Result<cralc::GroundNetwork> {
    let abox = abox::segment_map_abox_for(onto, segments, fm);
    cralc::ground_ontology_with(onto, &abox, opts).context("grounding the model over the map")
}

pub fn classify(
    onto: &Ontology,
    segments: &[Segment],
    fm: &FeatureMap,
    opts: &SolveOptions,
) -> Result<Classification> {
    classify_with(onto, segments, fm, opts, true)
}

/// [`classify`]; with `credal_sets` false a credal model's labels are
/// chosen at the centre without deciding which are indeterminate (one MAP
/// solve instead of one per segment and alternative label).
pub fn classify_with(
    onto: &Ontology,
    segments: &[Segment],
    fm: &FeatureMap,
    opts: &SolveOptions,
    credal_sets: bool,
) -> Result<Classification> {
    let n = segments.len();
    let t0 = std::time::Instant::now();
    let g = ground_map_for_solving(onto, segments, fm)?;
    let ground_ns = t0.elapsed().as_nanos() as u64;
    let t1 = std::time::Instant::now();
    let type_node = onto.node_by_name(abox::TYPE_PARTITION).with_context(|| {
        format!(
            "the model has no '{}' partition to label segments with",
            abox::TYPE_PARTITION
        )
    })?;
    // The SegType value index of each label.
    let values = &onto.nodes[type_node].values;
    let label_of_value: Vec<Option<Label>> =
        values.iter().map(|v| v.parse::<Label>().ok()).collect();
    let set_of = |vals: &[usize]| {
        vals.iter()
            .filter_map(|&k| label_of_value.get(k).copied().flatten())
            .fold(LabelSet::EMPTY, LabelSet::with)
    };
    // Per network variable: (inner, outer) label sets of credal models.
    let mut sets: Vec<Option<(LabelSet, LabelSet)>> = Vec::new();
    let (assignment, marginals, method, log_prob) = if g.network.is_credal() {
        let sol =
            inference::solve_credal_map(&g.network, &g.evidence, opts).context("credal MAP")?;
        // Inner: the chosen value and the values shown to be the MAP value
        // under some distribution of the credal set; outer: the undominated
        // values. The exact set lies between the two.
        sets = vec![None; g.network.variables.len()];
        let query: Vec<usize> = (0..n).filter_map(|i| g.var(type_node, i)).collect();
        let inner: Vec<Vec<usize>> = if credal_sets {
            inference::possible_values(&g.network, &g.evidence, &sol, &query, opts)
                .context("credal MAP sets")?
        } else {
            query.iter().map(|&v| vec![sol.chosen[v]]).collect()
        };
        for (&v, p) in query.iter().zip(&inner) {
            sets[v] = Some((set_of(p), set_of(&sol.undominated[v])));
        }
        let lp = sol.centre.log_prob;
        (sol.chosen, sol.centre.max_marginals, 2, lp)
    } else {
        let sol = inference::solve_map(&g.network, &g.evidence, opts).context("MAP inference")?;
        let m = if sol.method == Method::Exact { 0 } else { 1 };
        let lp = sol.log_prob;
        (sol.assignment, sol.max_marginals, m, lp)
    };
    let solve_ns = t1.elapsed().as_nanos() as u64;
    let labels = abox::labels_from_assignment(onto, &g, &assignment, n);
    let mut out_labels = Vec::with_capacity(n);
    let mut confidence = Vec::with_capacity(n);
    let mut indeterminate = Vec::with_capacity(n);
    let mut possible = Vec::with_capacity(n);
    let mut outer = Vec::with_capacity(n);
    for (i, l) in labels.iter().enumerate() {
        let var = g.var(type_node, i);
        let label = l.unwrap_or(Label::Other);
        out_labels.push(label);
        let c = var
            .and_then(|v| marginals.get(v).and_then(|m| m.get(assignment[v]).copied()))
            .unwrap_or(if l.is_some() { 1.0 } else { 0.0 });
        confidence.push(c);
        let (inner, out) = var
            .and_then(|v| sets.get(v).copied().flatten())
            .unwrap_or((LabelSet::of(label), LabelSet::of(label)));
        indeterminate.push(inner.len() > 1);
        possible.push(inner);
        outer.push(out);
    }
    Ok(Classification {
        labels: out_labels,
        confidence,
        indeterminate,
        possible,
        outer,
        method,
        log_prob,
        ground_ns,
        solve_ns,
        variables: g.network.variables.len(),
    })
}

/// One corridor partition as a map worker answers it: its records decoded,
/// the model grounded over them and solved, and the labels batch to send
/// back (the header carries the corridor partition's name, its revision
/// and the solve's figures).
pub fn label_partition(
    onto: &Ontology,
    opts: &SolveOptions,
    header: &wire::PartitionHeader,
    records: &[wire::FeatureRecord],
) -> Result<(
    wire::LabelBatchHeader,
    Vec<wire::WireLabel>,
    PartitionCounts,
)> {
    let decoded = feature_records::codec::decode(records);
    let geometry = decoded.geometry();
    let c = classify(onto, &geometry, &decoded.features, opts).with_context(|| {
        format!(
            "partition {:016x} ({} segments)",
            header.partition,
            geometry.len()
        )
    })?;
    let labels = partition_labels(&decoded, &c);
    let out = wire::LabelBatchHeader {
        partition: header.partition,
        revision: header.revision,
        method: c.method,
        log_prob: c.log_prob,
        solve_ns: c.solve_ns,
        ground_ns: c.ground_ns,
        ..Default::default()
    };
    let counts = PartitionCounts {
        core_segments: decoded.segments.iter().filter(|s| s.core).count() as u64,
        segments: geometry.len(),
    };
    Ok((out, labels, counts))
}

/// What a worker counts of a corridor partition it labelled.
#[derive(Debug, Clone, Copy)]
pub struct PartitionCounts {
    pub core_segments: u64,
    /// Core and halo.
    pub segments: usize,
}

/// The wire labels of one classified corridor partition: every core and halo segment,
/// the halo flagged so the aggregator prefers a core answer.
pub fn partition_labels(
    decoded: &feature_records::Decoded,
    c: &Classification,
) -> Vec<wire::WireLabel> {
    decoded
        .segments
        .iter()
        .enumerate()
        .map(|(i, s)| wire::WireLabel {
            segment: s.id,
            label: c.labels[i].index() as u8,
            truth: s.truth,
            flags: if s.core { wire::label_flag::CORE } else { 0 }
                | if s.seen_from_left {
                    wire::label_flag::SEEN_FROM_LEFT
                } else {
                    0
                },
            indeterminate: c.indeterminate[i] as u8,
            confidence: c.confidence[i] as f32,
            depth_inside: if s.core { 1.0 } else { 0.0 },
            revision: s.revision,
            geom: s.ends,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::selection::{learn_on, learn_options, LabelledMap};

    /// One side of a corridor at height `y`: walls, recessed doors and short
    /// clutter at an angle, in a pattern varied by `seed`.
    fn corridor_map(name: &str, seed: u64) -> LabelledMap {
        let mut segments = Vec::new();
        let mut labels = Vec::new();
        let mut state = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % 1000) as f64 / 1000.0
        };
        for side in 0..2 {
            let y = 3.0 * side as f64;
            let mut x = 0.0;
            for k in 0..14 {
                let wall = 1.5 + 3.0 * next();
                segments.push(Segment::from_coords(x, y, x + wall, y));
                labels.push(Some(Label::Wall));
                x += wall + 0.1;
                if k % 3 == 2 {
                    let d = 0.2 + 0.3 * next();
                    segments.push(Segment::from_coords(x, y + 0.3, x + d, y + 0.3 + d));
                    labels.push(Some(Label::Other));
                } else {
                    let w = 0.8 + 0.2 * next();
                    let r = if side == 0 { -0.1 } else { 0.1 };
                    segments.push(Segment::from_coords(x, y + r, x + w, y + r));
                    labels.push(Some(Label::Door));
                    x += w + 0.1;
                }
            }
        }
        let features = features::build_features(&segments, &features::FeatureParams::default());
        LabelledMap {
            name: name.into(),
            segments,
            labels,
            groups: None,
            seen_from_left: Vec::new(),
            features,
            join_runs: false,
            joined: None,
        }
    }

    /// The copies a map is also learned from: the map at each size, with
    /// its labels; a noisy copy learned from is never the noisy copy that
    /// the inner criterion scores (their seeds differ).
    #[test]
    fn augmented_copies_are_the_map_at_each_size_with_its_labels() {
        let map = corridor_map("a", 1);
        let changes: Vec<crate::Perturbation> = ["scale:0.8", "scale:1.25", "noise:0.03"]
            .iter()
            .map(|c| c.parse().unwrap())
            .collect();
        let copies = crate::selection::augment(&map, &changes);
        assert_eq!(copies.len(), 3);
        for (copy, factor) in copies.iter().zip([0.8, 1.25]) {
            assert_eq!(copy.labels, map.labels);
            for (c, m) in copy.segments.iter().zip(&map.segments) {
                assert!((c.length() - factor * m.length()).abs() < 1e-9);
            }
        }
        let scored = map.perturbed(&changes[2], 2);
        assert_eq!(copies[2].labels, map.labels);
        assert_ne!(
            copies[2].segments, scored.segments,
            "one noise draw for both"
        );
    }

    fn template() -> Ontology {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../launch/models/length-neighbours-template.cralc");
        cralc::load_ontology(&path).unwrap()
    }

    #[test]
    fn label_sets_bracket_the_credal_sets_and_are_singletons_for_precise_models() {
        let t = template();
        let train = [corridor_map("a", 1), corridor_map("b", 2)];
        let test = corridor_map("c", 3);
        let train: Vec<&LabelledMap> = train.iter().collect();
        let opts = SolveOptions::default();

        let precise = learn_on(&t, &train, &learn_options(&t, None, 1.0, true)).unwrap();
        let c = classify(&precise, &test.segments, &test.features, &opts).unwrap();
        for i in 0..c.labels.len() {
            assert_eq!(c.possible[i], LabelSet::of(c.labels[i]));
            assert_eq!(c.outer[i], LabelSet::of(c.labels[i]));
            assert!(!c.indeterminate[i]);
        }

        let credal = learn_on(&t, &train, &learn_options(&t, Some(2.0), 1.0, true)).unwrap();
        let c = classify(&credal, &test.segments, &test.features, &opts).unwrap();
        assert_eq!(c.method, 2);
        let mut shown = 0;
        for i in 0..c.labels.len() {
            assert!(c.possible[i].contains(c.labels[i]), "segment {i}");
            assert!(
                c.possible[i].is_subset(c.outer[i]),
                "segment {i}: inner {} outside outer {}",
                c.possible[i].describe(),
                c.outer[i].describe()
            );
            assert_eq!(c.indeterminate[i], c.possible[i].len() > 1);
            shown += usize::from(c.indeterminate[i]);
        }
        assert!(shown > 0, "no segment shown indeterminate with s = 2");
        // Without credal sets: the chosen labels alone inside, the same outer sets.
        let quick = classify_with(&credal, &test.segments, &test.features, &opts, false).unwrap();
        assert_eq!(quick.labels, c.labels);
        assert_eq!(quick.outer, c.outer);
        for i in 0..c.labels.len() {
            assert_eq!(quick.possible[i], LabelSet::of(c.labels[i]));
        }
    }

    #[test]
    fn label_sets_describe_their_labels() {
        let s = LabelSet::of(Label::Wall).with(Label::Door);
        assert_eq!(s.describe(), "door|wall");
        assert_eq!(s.len(), 2);
        assert!(s.is_subset(LabelSet::ALL) && !LabelSet::ALL.is_subset(s));
        assert_eq!(LabelSet::EMPTY.describe(), "-");
        assert_eq!(LabelSet::ALL.iter().count(), 3);
    }
}
