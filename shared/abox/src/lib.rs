//! The ABox of a segment map: the glue between the feature builder and CRALC.
//!
//! Individuals: one `Segment` per segment (`s<i>`, index of the input slice),
//! one `Line` per line of the feature map (`line<j>`), and one composite
//! `Pair` individual (`p<a>_<b>`) per ordered pair the feature builder
//! related, created only for those pairs (as the paper does).
//!
//! Facts written (names the models in `launch/models` use):
//! * segment attributes `length`, `run_length`, `depth`, `angle_to_line`,
//!   `angle_to_corridor`, `neighbours` (count), `line_length` (only those
//!   the feature map has: a segment without a line has no `depth`);
//! * observed segment concepts `SingleAligned`, `SharpTurn`, `InLine`,
//!   `StartLine`, `EndLine` (asserted where true; closed world in the model);
//! * pair roles `first(p, a)`, `second(p, b)` and the observed pair concepts
//!   `Neighbours`, `Aligned`, `Consecutive`, `NextAligned`,
//!   `PreviousAligned`, plus `Neighbour` (the seed model's name for
//!   `Neighbours`) and [`RELATED`], true of every pair individual (a model
//!   reads it to weigh how likely two segments of given types are to be
//!   related at all: see `labelling::existence`);
//! * `partOf(s, line)` and line attributes `length`, `aligned_length`;
//! * labels, when given, as assertions of the `SegType` members `Door`,
//!   `Wall`, `Other` ([`add_labels`]).

use std::collections::BTreeMap;

use cralc::{ABox, GroundNetwork, IndividualId, ModelReads, Ontology};
use features::{FeatureMap, RelationKind};
use geometry::{Label, Segment};

pub const SEGMENT_SORT: &str = "Segment";
pub const PAIR_SORT: &str = "Pair";
pub const LINE_SORT: &str = "Line";
/// The observed pair concept asserted on every pair individual: the pair
/// exists because the feature builder related its two segments.
pub const RELATED: &str = "Related";
/// The CRALC concept partition of segment types (disjoint, exhaustive
/// member concepts), with members named as [`Label`]s capitalised; not a
/// corridor partition of the map (`partition::CorridorPartition`).
pub const TYPE_PARTITION: &str = "SegType";

/// The member concept of a label (`Door`, `Wall`, `Other`).
pub fn label_concept(label: Label) -> &'static str {
    match label {
        Label::Door => "Door",
        Label::Wall => "Wall",
        Label::Other => "Other",
    }
}

/// Name of segment `i`'s individual.
pub fn segment_individual(i: usize) -> String {
    format!("s{i}")
}

/// The ABox of a segment map (see the crate docs). Segment `i` is individual
/// `i`. It carries every fact lintel computes; ground a model over
/// `abox.restricted_to(&model)` to keep only what that model reads (or build
/// that directly with [`segment_map_abox_for`]).
pub fn segment_map_abox(segments: &[Segment], features: &FeatureMap) -> ABox {
    build_abox(segments, features, None)
}

/// [`segment_map_abox`] restricted to what `onto` reads, built directly:
/// equal to `segment_map_abox(..).restricted_to(onto)`, without making the
/// facts the model ignores (a map worker grounds one per corridor partition).
pub fn segment_map_abox_for(onto: &Ontology, segments: &[Segment], features: &FeatureMap) -> ABox {
    build_abox(segments, features, Some(&ModelReads::of(onto)))
}

/// The segment map's facts; with `reads`, only those the model reads.
fn build_abox(segments: &[Segment], features: &FeatureMap, reads: Option<&ModelReads>) -> ABox {
    let mut abox = ABox::new();
    // Unique generated names of fixed sorts: adding cannot fail.
    let add = |abox: &mut ABox, name: String, sort: &str| {
        abox.add_individual(name, sort)
            .expect("generated names are unique")
    };
    let attr = |abox: &mut ABox, name: &'static str, i: IndividualId, v: f64| {
        if reads.is_none_or(|r| r.attribute(name)) {
            abox.set_attribute(name, i, v);
        }
    };
    let concept = |abox: &mut ABox, name: &'static str, i: IndividualId| {
        if reads.is_none_or(|r| r.concept(name)) {
            abox.assert_concept(name, i, true);
        }
    };
    let role = |abox: &mut ABox, name: &'static str, s: IndividualId, o: IndividualId| {
        if reads.is_none_or(|r| r.role(name)) {
            abox.assert_role(name, s, o);
        }
    };
    let sort_kept = |name: &str| reads.is_none_or(|r| r.sort(name));
    let segments_kept = sort_kept(SEGMENT_SORT);
    if segments_kept {
        for i in 0..segments.len() {
            add(&mut abox, segment_individual(i), SEGMENT_SORT);
        }
    }
    let lines: Vec<IndividualId> = if sort_kept(LINE_SORT) {
        (0..features.lines.len())
            .map(|j| add(&mut abox, format!("line{j}"), LINE_SORT))
            .collect()
    } else {
        Vec::new()
    };
    for (j, line) in features.lines.iter().enumerate() {
        if let Some(&lj) = lines.get(j) {
            attr(&mut abox, "length", lj, line.length);
            attr(&mut abox, "aligned_length", lj, line.aligned_length);
        }
    }
    if segments_kept {
        for (i, f) in features.segments.iter().enumerate().take(segments.len()) {
            attr(&mut abox, "length", i, f.length);
            attr(&mut abox, "run_length", i, f.run_length);
            if let Some(d) = f.depth {
                attr(&mut abox, "depth", i, d);
            }
            if let Some(a) = f.angle_to_line {
                attr(&mut abox, "angle_to_line", i, a);
            }
            if let Some(a) = f.angle_to_corridor {
                attr(&mut abox, "angle_to_corridor", i, a);
            }
            attr(&mut abox, "neighbours", i, f64::from(f.neighbours));
            if f.single_aligned {
                concept(&mut abox, "SingleAligned", i);
            }
            if f.sharp_turn {
                concept(&mut abox, "SharpTurn", i);
            }
            // A segment on a line (the line may be dropped, its facts here not).
            if let Some(l) = f.line.filter(|&l| l < features.lines.len()) {
                concept(&mut abox, "InLine", i);
                if let Some(&li) = lines.get(l) {
                    role(&mut abox, "partOf", i, li);
                }
                attr(&mut abox, "line_length", i, features.lines[l].length);
                if features.lines[l].start == i {
                    concept(&mut abox, "StartLine", i);
                }
                if features.lines[l].end == i {
                    concept(&mut abox, "EndLine", i);
                }
            }
        }
    }
    if !sort_kept(PAIR_SORT) {
        return abox;
    }
    // Pair individuals, in a deterministic order.
    let mut pairs: BTreeMap<(usize, usize), Vec<RelationKind>> = BTreeMap::new();
    for r in &features.relations {
        if r.a < segments.len() && r.b < segments.len() && r.a != r.b {
            pairs.entry((r.a, r.b)).or_default().push(r.kind);
        }
    }
    for ((a, b), kinds) in pairs {
        let p = add(&mut abox, format!("p{a}_{b}"), PAIR_SORT);
        if segments_kept {
            role(&mut abox, "first", p, a);
            role(&mut abox, "second", p, b);
        }
        concept(&mut abox, RELATED, p);
        for k in kinds {
            concept(&mut abox, k.name(), p);
            if k == RelationKind::Neighbours {
                concept(&mut abox, "Neighbour", p);
            }
        }
    }
    abox
}

/// Asserts each known label on its segment (segment `i` = individual `i`).
pub fn add_labels(abox: &mut ABox, labels: &[Option<Label>]) {
    for (i, l) in labels.iter().enumerate() {
        if let Some(l) = l {
            abox.assert_concept(label_concept(*l), i, true);
        }
    }
}

/// The label of each of the first `n` segments in a full assignment of a
/// grounded network (e.g. its MAP solution); `None` where the model has no
/// `SegType` variable for the segment.
pub fn labels_from_assignment(
    onto: &Ontology,
    ground: &GroundNetwork,
    assignment: &[usize],
    n: usize,
) -> Vec<Option<Label>> {
    let Some(node) = onto.node_by_name(TYPE_PARTITION) else {
        return vec![None; n];
    };
    let values = &onto.nodes[node].values;
    (0..n)
        .map(|i| {
            let v = ground.var(node, i)?;
            let name = values.get(*assignment.get(v)?)?;
            name.parse::<Label>().ok()
        })
        .collect()
}

/// Drops the label assertions (to classify a labelled map).
pub fn without_labels(abox: &ABox) -> ABox {
    abox.without_concepts(&["Door", "Wall", "Other"])
}

#[cfg(test)]
mod tests {
    use super::*;
    use features::{build_features, FeatureParams};

    fn corridor() -> Vec<Segment> {
        // A wall, a door recessed 10 cm, a wall: one side of a corridor.
        vec![
            Segment::from_coords(0.0, 0.0, 3.0, 0.0),
            Segment::from_coords(3.1, -0.1, 4.0, -0.1),
            Segment::from_coords(4.1, 0.0, 8.0, 0.0),
        ]
    }

    /// Built for a model, the ABox equals the whole one restricted to that
    /// model, for every shipped model and for models without lines or pairs.
    #[test]
    fn abox_for_a_model_equals_the_restricted_whole() {
        // Two walls of a corridor with door gaps, and a stub between them.
        let mut segs = Vec::new();
        for y in [0.0, 2.0] {
            for k in 0..8 {
                let x = k as f64 * 2.0;
                segs.push(Segment::from_coords(x, y, x + 1.0, y));
            }
        }
        segs.push(Segment::from_coords(5.0, 0.1, 5.0, 0.6));
        let fm = build_features(&segs, &FeatureParams::default());
        let whole = segment_map_abox(&segs, &fm);
        for name in ["InLine", "StartLine", "Neighbour"] {
            assert!(
                whole.concept_assertions.iter().any(|a| a.concept == name),
                "the test map has {name} facts"
            );
        }
        assert!(whole.role_assertions.iter().any(|r| r.role == "partOf"));
        let models = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch/models");
        let mut texts: Vec<String> = std::fs::read_dir(&models)
            .unwrap()
            .map(|e| std::fs::read_to_string(e.unwrap().path()).unwrap())
            .collect();
        texts.push("sort Segment\npartition SegType : Segment = {Door, Wall, Other}\nP(SegType) = (0.3, 0.4, 0.3)\n".into());
        texts.push("sort Pair\nobserved concept Neighbour : Pair\n".into());
        assert!(texts.len() >= 7);
        for text in &texts {
            let onto = cralc::parse_ontology(text, "test.cralc").unwrap();
            assert_eq!(
                segment_map_abox_for(&onto, &segs, &fm),
                whole.restricted_to(&onto),
                "model:\n{text}"
            );
        }
    }

    #[test]
    fn seed_model_grounds_on_a_feature_map() {
        let segs = corridor();
        let fm = build_features(&segs, &FeatureParams::default());
        let mut abox = segment_map_abox(&segs, &fm);
        assert_eq!(
            abox.individuals
                .iter()
                .filter(|i| i.sort == SEGMENT_SORT)
                .count(),
            3
        );
        let pairs = abox
            .individuals
            .iter()
            .filter(|i| i.sort == PAIR_SORT)
            .count();
        let distinct: std::collections::HashSet<(usize, usize)> =
            fm.relations.iter().map(|r| (r.a, r.b)).collect();
        assert_eq!(pairs, distinct.len());
        add_labels(
            &mut abox,
            &[Some(Label::Wall), Some(Label::Door), Some(Label::Wall)],
        );
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../launch/models/hand-set.cralc"
        );
        let onto = cralc::load_ontology(std::path::Path::new(path)).unwrap();
        let g = cralc::ground_ontology(&onto, &without_labels(&abox).restricted_to(&onto)).unwrap();
        g.network.validate().unwrap();
        let node = onto.node_by_name(TYPE_PARTITION).unwrap();
        for i in 0..3 {
            assert!(g.var(node, i).is_some());
        }
        // Reading labels back from an assignment of all-"Wall".
        let assignment: Vec<usize> = g
            .network
            .variables
            .iter()
            .map(|v| if v.cardinality == 3 { 1 } else { 0 })
            .collect();
        assert_eq!(
            labels_from_assignment(&onto, &g, &assignment, 3),
            vec![Some(Label::Wall); 3]
        );
        // And the labelled ABox grounds with the labels as evidence.
        let gl = cralc::ground_ontology(&onto, &abox.restricted_to(&onto)).unwrap();
        assert!(gl.evidence.len() >= g.evidence.len() + 3);
    }
}
