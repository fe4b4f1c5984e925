//! `launch/models/seed-table3.cralc` holds exactly the CRALC paper's Table 3
//! (Corrêa, Cozman, Okamoto Jr, URSW 2011, CEUR-WS Vol-745): every
//! probability of the file is compared with the printed table, hard-coded
//! here. And its zeros ground and solve: MAP gives each segment a type its
//! length allows.

use cralc::{Concept, NodeKind, Ontology, Prob};

const TYPES: [&str; 3] = ["Door", "Wall", "Other"];

/// Table 3: priors door, wall, other.
const PRIOR: [f64; 3] = [0.3, 0.4, 0.3];
/// Table 3: `P(length_k | type)`, one row per type (door, wall, other),
/// levels length_1 .. length_6.
const LENGTH: [[f64; 6]; 3] = [
    [0.0, 0.1, 0.8, 0.1, 0.0, 0.0],
    [0.2, 0.15, 0.15, 0.15, 0.15, 0.2],
    [0.25, 0.15, 0.2, 0.15, 0.25, 0.0],
];
/// Table 3: `P(Neighbour(s1, s2) = true | type of s1 (row), type of s2 (column))`.
const NEIGHBOUR: [[f64; 3]; 3] = [[0.6, 0.8, 0.6], [0.6, 0.6, 0.6], [0.7, 0.8, 0.5]];
/// Table 3: `P(Aligned(s1, s2) = true | type of s1, type of s2)`.
const ALIGNED: [[f64; 3]; 3] = [[0.5, 0.3, 0.3], [0.3, 0.5, 0.3], [0.3, 0.3, 0.5]];

fn model() -> Ontology {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../launch/models/seed-table3.cralc");
    cralc::load_ontology(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn point(p: &Prob) -> f64 {
    match *p {
        Prob::Interval { lo, hi } if lo == hi => lo,
        other => panic!("not a point probability: {other:?}"),
    }
}

fn assert_close(got: f64, want: f64, what: &str) {
    assert!(
        (got - want).abs() < 1e-12,
        "{what}: the model says {got}, Table 3 says {want}"
    );
}

/// The type index a condition `SegType = t` names.
fn type_of(onto: &Ontology, c: &Concept) -> usize {
    let seg_type = onto.node_by_name("SegType").unwrap();
    match c {
        Concept::Atom { node, value } if *node == seg_type => *value,
        other => panic!("expected a SegType member, got {other:?}"),
    }
}

/// The types `(s1, s2)` of a condition `∃first.T1 ⊓ ∃second.T2`.
fn pair_types(onto: &Ontology, c: &Concept) -> (usize, usize) {
    let (first, second) = (
        onto.role_by_name("first").unwrap(),
        onto.role_by_name("second").unwrap(),
    );
    let Concept::And(parts) = c else {
        panic!("expected ∃first.T1 ⊓ ∃second.T2, got {c:?}")
    };
    assert_eq!(parts.len(), 2, "{c:?}");
    let mut t = (None, None);
    for p in parts {
        match p {
            Concept::Exists(r, inner) if *r == first => t.0 = Some(type_of(onto, inner)),
            Concept::Exists(r, inner) if *r == second => t.1 = Some(type_of(onto, inner)),
            other => panic!("expected ∃first.T or ∃second.T, got {other:?}"),
        }
    }
    (t.0.unwrap(), t.1.unwrap())
}

#[test]
fn the_members_are_door_wall_other_in_order() {
    let onto = model();
    let n = &onto.nodes[onto.node_by_name("SegType").unwrap()];
    assert_eq!(n.values, TYPES);
    assert!(!onto.has_unlearned() && !onto.is_credal());
}

#[test]
fn priors_are_table_3() {
    let onto = model();
    let n = &onto.nodes[onto.node_by_name("SegType").unwrap()];
    assert_eq!(n.rows.len(), 1, "one unconditional row");
    let row = &n.rows[0];
    assert!(row.condition.is_none());
    assert_eq!(row.probs.len(), 3);
    for (t, p) in row.probs.iter().enumerate() {
        assert_close(point(p), PRIOR[t], &format!("P({})", TYPES[t]));
    }
}

#[test]
fn length_rows_are_table_3() {
    let onto = model();
    let n = &onto.nodes[onto.node_by_name("Length").unwrap()];
    let NodeKind::Feature {
        bins,
        attribute,
        smooth: None,
    } = &n.kind
    else {
        panic!("Length is a feature")
    };
    assert_eq!(attribute, "length");
    assert_eq!(bins.count(), 6, "six length levels");
    assert_eq!(n.rows.len(), 3, "one row per type");
    let mut seen = [false; 3];
    for row in &n.rows {
        let t = type_of(&onto, row.condition.as_ref().expect("conditional row"));
        assert!(!seen[t], "two rows for {}", TYPES[t]);
        seen[t] = true;
        assert_eq!(row.probs.len(), 6);
        for (k, p) in row.probs.iter().enumerate() {
            assert_close(
                point(p),
                LENGTH[t][k],
                &format!("P(length_{} | {})", k + 1, TYPES[t]),
            );
        }
    }
}

fn check_pair_table(name: &str, table: &[[f64; 3]; 3]) {
    let onto = model();
    let n = &onto.nodes[onto.node_by_name(name).unwrap()];
    assert!(
        n.is_boolean() && n.observed,
        "{name} is an observed concept"
    );
    assert_eq!(n.rows.len(), 9, "{name}: one row per pair of types");
    let mut seen = [[false; 3]; 3];
    for row in &n.rows {
        let (a, b) = pair_types(&onto, row.condition.as_ref().expect("conditional row"));
        assert!(
            !seen[a][b],
            "{name}: two rows for ({}, {})",
            TYPES[a], TYPES[b]
        );
        seen[a][b] = true;
        let what = format!("P({name} | {}, {})", TYPES[a], TYPES[b]);
        assert_eq!(row.probs.len(), 2);
        assert_close(point(&row.probs[1]), table[a][b], &what);
        assert_close(
            point(&row.probs[0]),
            1.0 - table[a][b],
            &format!("{what} false"),
        );
    }
}

#[test]
fn neighbour_rows_are_table_3() {
    check_pair_table("Neighbour", &NEIGHBOUR);
}

#[test]
fn aligned_rows_are_table_3() {
    check_pair_table("Aligned", &ALIGNED);
}

#[test]
fn zero_probabilities_ground_and_solve() {
    let onto = model();
    let n = &onto.nodes[onto.node_by_name("Length").unwrap()];
    let NodeKind::Feature { bins, .. } = &n.kind else {
        panic!("Length is a feature")
    };
    let cralc::Bins::Cuts(cuts) = bins else {
        panic!("fixed cuts")
    };
    // One segment in every level: below the first cut, between each two, above the last.
    let mut lengths = vec![cuts[0] / 2.0];
    lengths.extend(cuts.windows(2).map(|w| (w[0] + w[1]) / 2.0));
    lengths.push(cuts[cuts.len() - 1] * 2.0);
    let mut abox = cralc::ABox::new();
    let segs: Vec<_> = lengths
        .iter()
        .enumerate()
        .map(|(i, &l)| {
            let id = abox.add_individual(format!("s{i}"), "Segment").unwrap();
            abox.set_attribute("length", id, l);
            id
        })
        .collect();
    // A Neighbour pair, and an aligned one, between consecutive levels.
    for (k, w) in segs.windows(2).enumerate() {
        let p = abox.add_individual(format!("p{k}"), "Pair").unwrap();
        abox.assert_role("first", p, w[0]);
        abox.assert_role("second", p, w[1]);
        abox.assert_concept(if k % 2 == 0 { "Neighbour" } else { "Aligned" }, p, true);
    }
    let g = cralc::ground_ontology(&onto, &abox).unwrap();
    g.network.validate().unwrap();
    let seg_type = onto.node_by_name("SegType").unwrap();
    for method in [inference::Method::Exact, inference::Method::Approx] {
        let opts = inference::SolveOptions {
            method,
            ..Default::default()
        };
        let sol = inference::solve_map(&g.network, &g.evidence, &opts)
            .unwrap_or_else(|e| panic!("{method:?}: {e}"));
        assert!(sol.log_prob.is_finite(), "{method:?}: {}", sol.log_prob);
        for (k, _) in lengths.iter().enumerate() {
            let t = sol.assignment[g.var(seg_type, k).unwrap()];
            assert!(
                LENGTH[t][k] > 0.0,
                "{method:?}: a segment in length_{} labelled {}, which Table 3 rules out",
                k + 1,
                TYPES[t]
            );
        }
    }
}
