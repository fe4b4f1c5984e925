//! Tests of the whole crate: the text format and its errors, grounding
//! (the paper's Figure 1, and random ontologies against a brute-force
//! semantics), learning.

use std::collections::HashSet;

use inference::{Network, Table, VarId};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::facts::resolve_facts;
use crate::learn::World;
use crate::*;

fn onto(src: &str) -> Ontology {
    match parse_ontology(src, "test.cralc") {
        Ok(o) => o,
        Err(e) => panic!("{e}\n--- source ---\n{src}"),
    }
}

fn errors(src: &str) -> Vec<ModelError> {
    match parse_ontology(src, "bad.cralc") {
        Ok(_) => panic!("expected an error in:\n{src}"),
        Err(e) => e.0,
    }
}

/// Exact probability of `query` (a set of `(var, value)`) given `evidence`
/// by enumerating the network in variable order (parents come first).
fn network_probability(
    net: &Network,
    evidence: &[(VarId, usize)],
    query: &[(VarId, usize)],
) -> f64 {
    let n = net.variables.len();
    let mut factor_of = vec![usize::MAX; n];
    for (i, f) in net.factors.iter().enumerate() {
        let child = *f.scope.last().unwrap();
        assert_eq!(
            factor_of[child],
            usize::MAX,
            "two CPTs for variable {child}"
        );
        factor_of[child] = i;
        for &p in &f.scope[..f.scope.len() - 1] {
            assert!(p < child, "parent {p} after child {child}");
        }
    }
    fn go(
        net: &Network,
        factor_of: &[usize],
        a: &mut Vec<usize>,
        fixed: &[Option<usize>],
        qfix: &[Option<usize>],
        with_q: bool,
    ) -> f64 {
        let v = a.len();
        if v == net.variables.len() {
            return 1.0;
        }
        let f = &net.factors[factor_of[v]];
        let Table::Point(t) = &f.table else {
            panic!("interval table in brute force")
        };
        let mut idx = 0;
        for &s in &f.scope[..f.scope.len() - 1] {
            idx = idx * net.variables[s].cardinality + a[s];
        }
        let k = net.variables[v].cardinality;
        let mut total = 0.0;
        for val in 0..k {
            if fixed[v].is_some_and(|x| x != val) || (with_q && qfix[v].is_some_and(|x| x != val)) {
                continue;
            }
            let p = t[idx * k + val];
            if p == 0.0 {
                continue;
            }
            a.push(val);
            total += p * go(net, factor_of, a, fixed, qfix, with_q);
            a.pop();
        }
        total
    }
    let mut fixed = vec![None; n];
    for &(v, x) in evidence {
        fixed[v] = Some(x);
    }
    let mut qfix = vec![None; n];
    for &(v, x) in query {
        qfix[v] = Some(x);
    }
    let pe = go(net, &factor_of, &mut Vec::new(), &fixed, &qfix, false);
    let pq = go(net, &factor_of, &mut Vec::new(), &fixed, &qfix, true);
    pq / pe
}

// ---------------------------------------------------------------- language

const FULL: &str = r#"
# every construct of the language
sort Segment, Pair
partition SegType : Segment = {Door, Wall, Other}
feature Length : Segment bins [0.1, 0.3, 0.6, 1.0, 2.0]
feature Depth : Segment from "depth" bins auto(4)
observed concept Neighbour, Aligned : Pair
concept Opening : Segment
concept Framed : Segment
observed functional role first : Pair -> Segment
observed functional role second : Pair -> Segment
role near : Segment -> Segment
P(near) ∈ [0.1, 0.2]
P(SegType) = (0.3, 0.4, 0.3)
P(Length | Door) = (0.05, 0.6, 0.2, 0.1, 0.04, 0.01)
P(Length | Wall) = ?
P(Length | Other) = (?, ?, ?, ?, ?, ?)
P(Depth) = ?
P(Neighbour | ∃first.Door ⊓ ∃second.Door) = 0.2
P(Neighbour | some first.(Wall or Other)) in [0.5, 0.7]
P(Door | Framed) = 0.5
P(Wall | Framed) = 0.3
Opening ≡ Door ⊔ (Other ⊓ ¬Length_0)
Framed ⊑ ∀near.(Lit or not Lit)
concept Lit : Segment
P(Lit) in [0.4, 0.6]
P(Framed | Top) = 0.4
"#;

#[test]
fn parses_every_construct_and_round_trips() {
    let o = onto(FULL);
    assert_eq!(o.sorts, vec!["Segment", "Pair"]);
    assert!(o.is_credal());
    assert!(o.has_unlearned());
    let seg = o.node_by_name("SegType").unwrap();
    assert_eq!(o.nodes[seg].values, vec!["Door", "Wall", "Other"]);
    // Member-wise P(Door | Framed), P(Wall | Framed) make one row; Other gets the rest.
    let row = o.nodes[seg]
        .rows
        .iter()
        .find(|r| r.condition.is_some())
        .unwrap();
    let (lo, hi) = row.probs[2].bounds();
    assert!(
        (lo - 0.2).abs() < 1e-12 && (hi - 0.2).abs() < 1e-12,
        "{lo} {hi}"
    );
    let len = o.node_by_name("Length").unwrap();
    assert_eq!(o.nodes[len].cardinality(), 6);
    assert_eq!(o.lookup("Length_5"), Some(NameRef::Member(len, 5)));
    let text = o.to_cralc();
    let again = onto(&text);
    assert_eq!(again.to_cralc(), text);
    assert_eq!(again.nodes.len(), o.nodes.len());
}

#[test]
fn ascii_and_unicode_spellings_mean_the_same() {
    let head = "sort S\nconcept A, B, C : S\nrole r : S -> S\nP(r) = 0.5\nP(A) = 0.5\nP(B) = 0.5\n";
    let u = onto(&format!("{head}C ≡ A ⊓ ¬B ⊔ ∃r.⊤ ⊔ ∀r.B\n"));
    let a = onto(&format!(
        "{head}C == A and not B or some r.Top or all r.B\n"
    ));
    assert_eq!(
        u.nodes[2].definition.as_ref().unwrap().0,
        a.nodes[2].definition.as_ref().unwrap().0
    );
}

fn first(src: &str) -> ModelError {
    errors(src).remove(0)
}

#[test]
fn syntax_error_names_line_and_column() {
    let e = first("sort S\nconcept A : S\nP(A) = = 0.3\n");
    assert_eq!(
        (e.span.file.as_str(), e.span.line, e.span.col),
        ("bad.cralc", 3, 8)
    );
    assert!(matches!(e.kind, ErrorKind::Syntax(_)), "{e}");
    assert!(
        e.to_string().starts_with("bad.cralc:3:8: syntax error"),
        "{e}"
    );
}

#[test]
fn undeclared_names_are_reported_each() {
    let es: Vec<ModelError> =
        errors("sort S\nconcept A : S\nP(A | Bogus) = 0.3\nA <= some nope.A\n")
            .into_iter()
            .filter(|e| matches!(e.kind, ErrorKind::Undeclared { .. }))
            .collect();
    assert_eq!(es.len(), 2, "{es:?}");
    assert!(matches!(&es[0].kind, ErrorKind::Undeclared { name, .. } if name == "Bogus"));
    assert_eq!((es[0].span.line, es[0].span.col), (3, 7));
    assert!(matches!(&es[1].kind, ErrorKind::Undeclared { name, .. } if name == "nope"));
    assert_eq!((es[1].span.line, es[1].span.col), (4, 11));
}

#[test]
fn conditioned_concept_must_be_a_name() {
    let e = first("sort S\nconcept A, B : S\nP(A and B | A) = 0.3\n");
    assert_eq!(e.kind, ErrorKind::ConditionedNotName);
    assert_eq!((e.span.line, e.span.col), (3, 3));
}

#[test]
fn intervals_outside_the_unit_or_reversed_are_refused() {
    let e = first("sort S\nconcept A : S\nP(A) in [0.6, 0.2]\n");
    assert_eq!(e.kind, ErrorKind::BadInterval { lo: 0.6, hi: 0.2 });
    assert_eq!((e.span.line, e.span.col), (3, 9));
    let e = first("sort S\nconcept A : S\nP(A) = 1.5\n");
    assert_eq!(e.kind, ErrorKind::BadInterval { lo: 1.5, hi: 1.5 });
    let e = first("sort S\nconcept A : S\nP(A) = -0.1\n");
    assert!(matches!(e.kind, ErrorKind::BadInterval { .. }));
}

#[test]
fn incoherent_partition_bounds_are_refused() {
    let e = first("sort S\npartition T : S = {X, Y, Z}\nP(T) = ([0.5, 0.6], 0.4, 0.3)\n");
    assert!(
        matches!(&e.kind, ErrorKind::Incoherent(m) if m.contains("lower") && m.contains("above 1")),
        "{e}"
    );
    assert_eq!(e.span.line, 3);
    let e = first("sort S\npartition T : S = {X, Y, Z}\nP(T) = (0.2, [0.1, 0.3], 0.3)\n");
    assert!(
        matches!(&e.kind, ErrorKind::Incoherent(m) if m.contains("upper") && m.contains("below 1")),
        "{e}"
    );
}

#[test]
fn cycles_are_printed() {
    let e =
        first("sort S\nconcept A, B : S\nrole r : S -> S\nP(r) = 0.5\nP(A | B) = 0.3\nB ≡ ∃r.A\n");
    match &e.kind {
        ErrorKind::Cycle(c) => assert!(c == "A → B → A" || c == "B → A → B", "{c}"),
        k => panic!("{k:?}"),
    }
    assert!(e.to_string().contains("cyclic"));
}

#[test]
fn partition_rows_must_cover_and_not_overlap() {
    let e = first(
        "sort S\nconcept A : S\nP(A) = 0.5\npartition T : S = {X, Y}\nP(T | A) = (0.5, 0.5)\n",
    );
    assert!(
        matches!(&e.kind, ErrorKind::Incoherent(m) if m.contains("do not cover") && m.contains("not A")),
        "{e}"
    );
    let e = first("sort S\nconcept A, B : S\nP(A) = 0.5\nP(B) = 0.5\npartition T : S = {X, Y}\nP(T | A) = (0.5, 0.5)\nP(T | B) = (0.1, 0.9)\nP(T) = (0.5, 0.5)\n");
    assert!(
        matches!(&e.kind, ErrorKind::Incoherent(m) if m.contains("overlap")),
        "{e}"
    );
    assert_eq!(e.span.line, 7);
}

#[test]
fn sorts_are_checked() {
    let e = first("sort S, T\nconcept A : S\nconcept B : T\nP(A) = 0.5\nP(B | A) = 0.5\n");
    assert!(matches!(e.kind, ErrorKind::Sort(_)), "{e}");
    assert_eq!((e.span.line, e.span.col), (5, 7));
}

#[test]
fn duplicates_and_missing_assessments_are_refused() {
    let e = first("sort S\nconcept A, A : S\nP(A) = 0.5\n");
    assert_eq!(e.kind, ErrorKind::Duplicate("A".into()));
    assert_eq!((e.span.line, e.span.col), (2, 12));
    let e = first("sort S\nconcept A : S\n");
    assert!(
        matches!(&e.kind, ErrorKind::Incoherent(m) if m.contains("neither")),
        "{e}"
    );
    let e = first("sort S\nconcept A : S\nP(A) = 0.5\nP(A) = 0.6\n");
    assert!(
        matches!(&e.kind, ErrorKind::Incoherent(m) if m.contains("twice")),
        "{e}"
    );
}

#[test]
fn includes_are_followed_and_missing_ones_named() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("base.cralc"),
        "sort S\nconcept A : S\nP(A) = 0.25\n",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("main.cralc"),
        "include \"base.cralc\"\nconcept B : S\nB == not A\n",
    )
    .unwrap();
    let o = load_ontology(&dir.path().join("main.cralc")).unwrap();
    assert_eq!(o.nodes.len(), 2);
    std::fs::write(
        dir.path().join("broken.cralc"),
        "sort S\n\ninclude \"nowhere.cralc\"\n",
    )
    .unwrap();
    let e = load_ontology(&dir.path().join("broken.cralc"))
        .unwrap_err()
        .0
        .remove(0);
    assert!(matches!(&e.kind, ErrorKind::Include { path, .. } if path == "nowhere.cralc"));
    assert_eq!(e.span.line, 3);
    std::fs::write(
        dir.path().join("self.cralc"),
        "include \"self.cralc\"\nsort S\n",
    )
    .unwrap();
    let e = load_ontology(&dir.path().join("self.cralc"))
        .unwrap_err()
        .0
        .remove(0);
    assert!(e.to_string().contains("include cycle"), "{e}");
}

// --------------------------------------------------------------- grounding

#[test]
fn grounds_figure_1_of_the_paper_exactly() {
    let o = onto("sort D\nconcept A, B, C : D\nrole r : D -> D\nP(A) = 0.9\nP(B) = 0.3\nP(r) = 0.4\nC ≡ A ⊓ ∃r.B\n");
    let mut abox = ABox::new();
    let a = abox.add_individual("a", "D").unwrap();
    let _b = abox.add_individual("b", "D").unwrap();
    let g = ground_ontology(&o, &abox).unwrap();
    let names: HashSet<&str> = g
        .network
        .variables
        .iter()
        .map(|v| v.name.as_str())
        .collect();
    let want: HashSet<&str> = [
        "A(a)",
        "A(b)",
        "B(a)",
        "B(b)",
        "r(a,a)",
        "r(a,b)",
        "r(b,a)",
        "r(b,b)",
        "∃r.B(a)",
        "∃r.B(b)",
        "C(a)",
        "C(b)",
    ]
    .into_iter()
    .collect();
    assert_eq!(names, want);
    let id = |n: &str| {
        g.network
            .variables
            .iter()
            .position(|v| v.name == n)
            .unwrap()
    };
    let parents = |n: &str| -> HashSet<String> {
        let f = g
            .network
            .factors
            .iter()
            .find(|f| *f.scope.last().unwrap() == id(n))
            .unwrap();
        f.scope[..f.scope.len() - 1]
            .iter()
            .map(|&v| g.network.variables[v].name.clone())
            .collect()
    };
    let set = |xs: &[&str]| xs.iter().map(|s| s.to_string()).collect::<HashSet<_>>();
    assert_eq!(
        parents("∃r.B(a)"),
        set(&["r(a,a)", "B(a)", "r(a,b)", "B(b)"])
    );
    assert_eq!(
        parents("∃r.B(b)"),
        set(&["r(b,a)", "B(a)", "r(b,b)", "B(b)"])
    );
    assert_eq!(parents("C(a)"), set(&["A(a)", "∃r.B(a)"]));
    assert!(parents("r(a,b)").is_empty());
    g.network.validate().unwrap();
    // P(C(a)) = 0.9 * (1 - (1 - 0.4*0.3)^2)
    let c = g.var(o.node_by_name("C").unwrap(), a).unwrap();
    let p = network_probability(&g.network, &[], &[(c, 1)]);
    assert!(
        (p - 0.9 * (1.0 - (1.0f64 - 0.12).powi(2))).abs() < 1e-12,
        "{p}"
    );
}

#[test]
fn quantifiers_over_many_neighbours_become_chains() {
    let o = onto("sort D\nconcept B, C : D\nobserved role r : D -> D\nP(B) = 0.1\nC ≡ ∃r.B\n");
    let mut abox = ABox::new();
    let hub = abox.add_individual("hub", "D").unwrap();
    for i in 0..12 {
        let x = abox.add_individual(format!("n{i}"), "D").unwrap();
        abox.assert_role("r", hub, x);
    }
    let g = ground_ontology(&o, &abox).unwrap();
    let widest = g
        .network
        .factors
        .iter()
        .map(|f| f.scope.len())
        .max()
        .unwrap();
    assert!(
        widest <= MAX_DETERMINISTIC_PARENTS + 1,
        "a factor has {widest} variables"
    );
    let c = g.var(o.node_by_name("C").unwrap(), hub).unwrap();
    let p = network_probability(&g.network, &[], &[(c, 1)]);
    assert!((p - (1.0 - 0.9f64.powi(12))).abs() < 1e-9, "{p}");
    // Individuals without neighbours: ∃ is false, no ∃-variable needed.
    let c1 = g.var(o.node_by_name("C").unwrap(), 1).unwrap();
    assert_eq!(network_probability(&g.network, &[], &[(c1, 1)]), 0.0);
}

#[test]
fn abox_facts_become_evidence_and_errors_are_typed() {
    let o = onto("sort Seg, Pair\npartition T : Seg = {X, Y}\nfeature L : Seg bins [1.0, 2.0]\nobserved concept N : Pair\nobserved functional role fst : Pair -> Seg\nP(T) = (0.5, 0.5)\nP(L | X) = (0.2, 0.3, 0.5)\nP(L | Y) = (0.5, 0.3, 0.2)\nP(N | some fst.X) = 0.9\n");
    let mut abox = ABox::new();
    let s = abox.add_individual("s", "Seg").unwrap();
    let p = abox.add_individual("p", "Pair").unwrap();
    abox.set_attribute("L", s, 1.5);
    abox.assert_role("fst", p, s);
    abox.assert_concept("Y", s, true);
    let g = ground_ontology(&o, &abox).unwrap();
    let lv = g.var(o.node_by_name("L").unwrap(), s).unwrap();
    let tv = g.var(o.node_by_name("T").unwrap(), s).unwrap();
    let nv = g.var(o.node_by_name("N").unwrap(), p).unwrap();
    let ev: HashSet<(usize, usize)> = g.evidence.iter().copied().collect();
    assert_eq!(ev, [(lv, 1), (tv, 1), (nv, 0)].into_iter().collect());
    // Errors.
    let mut bad = abox.clone();
    bad.assert_concept("Nope", s, true);
    assert!(
        matches!(ground_ontology(&o, &bad), Err(GroundError::UnknownConcept { name, .. }) if name == "Nope")
    );
    let mut bad = abox.clone();
    bad.assert_concept("X", s, true);
    assert!(matches!(
        ground_ontology(&o, &bad),
        Err(GroundError::Conflict { .. })
    ));
    let mut bad = abox.clone();
    let s2 = bad.add_individual("s2", "Seg").unwrap();
    bad.assert_role("fst", p, s2);
    assert!(matches!(
        ground_ontology(&o, &bad),
        Err(GroundError::Functional { .. })
    ));
    let mut bad = abox.clone();
    bad.assert_role("fst", s, s);
    assert!(matches!(
        ground_ontology(&o, &bad),
        Err(GroundError::WrongSort { .. })
    ));
    let mut bad = abox.clone();
    bad.add_individual("q", "Room").unwrap();
    assert!(matches!(
        ground_ontology(&o, &bad),
        Err(GroundError::UnknownSort { .. })
    ));
    let mut bad = abox.clone();
    bad.set_attribute("L", s, f64::NAN);
    assert!(matches!(
        ground_ontology(&o, &bad),
        Err(GroundError::BadAttribute { .. })
    ));
}

#[test]
fn interval_assessments_give_credal_tables() {
    let o = onto("sort D\nconcept A, B : D\nP(A) in [0.2, 0.4]\nB <= A\n");
    let mut abox = ABox::new();
    abox.add_individual("a", "D").unwrap();
    let g = ground_ontology(&o, &abox).unwrap();
    assert!(g.network.is_credal());
    g.network.validate().unwrap();
    let f = &g.network.factors[0];
    assert_eq!(
        f.table,
        Table::Interval {
            lower: vec![0.6, 0.2],
            upper: vec![0.8, 0.4]
        }
    );
    // B ⊑ A: where A is false B is false; where A holds B is vacuous.
    let fb = &g.network.factors[1];
    assert_eq!(
        fb.table,
        Table::Interval {
            lower: vec![1.0, 0.0, 0.0, 0.0],
            upper: vec![1.0, 0.0, 1.0, 1.0]
        }
    );
}

#[test]
fn unlearned_models_do_not_ground() {
    let o = onto("sort D\nconcept A : D\nP(A) = ?\n");
    let mut abox = ABox::new();
    abox.add_individual("a", "D").unwrap();
    assert!(matches!(
        ground_ontology(&o, &abox),
        Err(GroundError::Unlearned(_))
    ));
}

/// A random acyclic ontology over one sort, as text.
fn random_ontology(rng: &mut ChaCha8Rng, observed_role: bool) -> String {
    let mut s = String::from("sort D\n");
    let roots = rng.random_range(1..=3);
    let derived = rng.random_range(1..=3);
    let mut names: Vec<String> = Vec::new();
    s.push_str(if observed_role {
        "observed role r : D -> D\n"
    } else {
        "role r : D -> D\n"
    });
    if !observed_role {
        s.push_str(&format!("P(r) = {:.3}\n", rng.random_range(0.05..0.95)));
    }
    for i in 0..roots {
        let n = format!("A{i}");
        s.push_str(&format!(
            "concept {n} : D\nP({n}) = {:.3}\n",
            rng.random_range(0.05..0.95)
        ));
        names.push(n);
    }
    fn expr(rng: &mut ChaCha8Rng, names: &[String], depth: u32) -> String {
        let pick = if depth == 0 {
            0
        } else {
            rng.random_range(0..6)
        };
        match pick {
            0 => names[rng.random_range(0..names.len())].clone(),
            1 => format!("not {}", expr(rng, names, depth - 1)),
            2 => format!(
                "({} and {})",
                expr(rng, names, depth - 1),
                expr(rng, names, depth - 1)
            ),
            3 => format!(
                "({} or {})",
                expr(rng, names, depth - 1),
                expr(rng, names, depth - 1)
            ),
            4 => format!("some r.{}", expr(rng, names, depth - 1)),
            _ => format!("all r.{}", expr(rng, names, depth - 1)),
        }
    }
    for j in 0..derived {
        let n = format!("B{j}");
        let e = expr(rng, &names, 2);
        s.push_str(&format!("concept {n} : D\n"));
        match rng.random_range(0..3) {
            0 => s.push_str(&format!("{n} == {e}\n")),
            1 => s.push_str(&format!(
                "P({n} | {e}) = {:.3}\nP({n}) = {:.3}\n",
                rng.random_range(0.0..1.0),
                rng.random_range(0.0..1.0)
            )),
            _ => s.push_str(&format!(
                "P({n} | {e}) = {:.3}\n",
                rng.random_range(0.0..1.0)
            )),
        }
        names.push(n);
    }
    s
}

/// P(query node at individual 0 is true) by enumerating interpretations.
fn semantic_probability(
    o: &Ontology,
    n_ind: usize,
    fixed_edges: Option<&[(usize, usize)]>,
    query: NodeId,
) -> f64 {
    let free: Vec<NodeId> = (0..o.nodes.len())
        .filter(|&i| o.nodes[i].definition.is_none())
        .collect();
    let pairs: Vec<(usize, usize)> = (0..n_ind)
        .flat_map(|x| (0..n_ind).map(move |y| (x, y)))
        .collect();
    let n_roles = if fixed_edges.is_some() {
        0
    } else {
        pairs.len()
    };
    let n_bits = free.len() * n_ind + n_roles;
    let p_r = match o.roles[0].prior {
        Some((Prob::Interval { lo, .. }, _)) => lo,
        _ => 0.0,
    };
    let mut total = 0.0;
    for bits in 0u64..(1 << n_bits) {
        let mut abox = ABox::new();
        for i in 0..n_ind {
            abox.add_individual(format!("i{i}"), "D").unwrap();
        }
        let mut weight = 1.0;
        let mut b = 0;
        for &node in &free {
            for x in 0..n_ind {
                abox.assert_concept(o.nodes[node].name.clone(), x, bits >> b & 1 == 1);
                b += 1;
            }
        }
        match fixed_edges {
            Some(edges) => edges.iter().for_each(|&(x, y)| abox.assert_role("r", x, y)),
            None => {
                for &(x, y) in &pairs {
                    if bits >> b & 1 == 1 {
                        abox.assert_role("r", x, y);
                        weight *= p_r;
                    } else {
                        weight *= 1.0 - p_r;
                    }
                    b += 1;
                }
            }
        }
        let facts = resolve_facts(o, &abox).unwrap();
        let mut w = World::new(o, &facts);
        for &node in &free {
            for x in 0..n_ind {
                let v = w.value(node, x).unwrap();
                let p_true = match w.row_at(node, x).unwrap() {
                    Some(r) => o.nodes[node].rows[r].probs[1].bounds().0,
                    None => 0.0,
                };
                weight *= if v == 1 { p_true } else { 1.0 - p_true };
            }
        }
        if weight > 0.0 && w.value(query, 0) == Some(1) {
            total += weight;
        }
    }
    total
}

#[test]
fn grounding_agrees_with_brute_force_semantics_on_random_ontologies() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for case in 0..60 {
        let observed = case % 2 == 1;
        let src = random_ontology(&mut rng, observed);
        let o = onto(&src);
        let n_ind = if observed { 3 } else { 2 };
        let mut abox = ABox::new();
        for i in 0..n_ind {
            abox.add_individual(format!("i{i}"), "D").unwrap();
        }
        let edges: Vec<(usize, usize)> = if observed {
            (0..n_ind)
                .flat_map(|x| (0..n_ind).map(move |y| (x, y)))
                .filter(|_| rng.random_bool(0.5))
                .collect()
        } else {
            Vec::new()
        };
        for &(x, y) in &edges {
            abox.assert_role("r", x, y);
        }
        let g = ground_ontology(&o, &abox).unwrap();
        g.network.validate().unwrap();
        let query = o.nodes.len() - 1;
        let qv = g.var(query, 0).unwrap();
        let want =
            semantic_probability(&o, n_ind, if observed { Some(&edges) } else { None }, query);
        let got = network_probability(&g.network, &g.evidence, &[(qv, 1)]);
        assert!(
            (want - got).abs() < 1e-9,
            "case {case}: semantics {want}, network {got}\n{src}"
        );
    }
}

// ---------------------------------------------------------------- learning

fn synthetic_maps(rng: &mut ChaCha8Rng, maps: usize, per_map: usize) -> Vec<ABox> {
    // Door segments are short (length ~ U(0.5,1.5)), walls long (~ U(2,6)).
    (0..maps)
        .map(|m| {
            let mut abox = ABox::new();
            for i in 0..per_map {
                let s = abox.add_individual(format!("m{m}s{i}"), "Seg").unwrap();
                let door = rng.random_bool(0.25);
                let len = if door {
                    rng.random_range(0.5..1.5)
                } else {
                    rng.random_range(2.0..6.0)
                };
                abox.assert_concept(if door { "Door" } else { "Wall" }, s, true);
                abox.set_attribute("length", s, len);
            }
            abox
        })
        .collect()
}

const TEMPLATE: &str = "sort Seg\npartition T : Seg = {Door, Wall}\nfeature Len : Seg from \"length\" bins auto(3)\nP(T) = ?\nP(Len | Door) = ?\nP(Len | Wall) = ?\n";

#[test]
fn learns_counts_bins_and_round_trips() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let data = synthetic_maps(&mut rng, 3, 200);
    let t = onto(TEMPLATE);
    let opts = LearnOptions {
        discretise_by: Some("T".into()),
        ..Default::default()
    };
    let (learned, report) = learn_parameters(&t, &data, &opts).unwrap();
    assert!(!learned.has_unlearned());
    // A class-aware cut lies between the door and the wall lengths.
    let cuts = &report.bins[0].1;
    assert_eq!(cuts.len(), 2);
    assert!(cuts.iter().any(|&c| (1.4..=2.1).contains(&c)), "{cuts:?}");
    // Prior of T: counts over 600 segments, Laplace-smoothed.
    let tn = learned.node_by_name("T").unwrap();
    let doors = data
        .iter()
        .flat_map(|a| &a.concept_assertions)
        .filter(|c| c.concept == "Door")
        .count();
    let want = (doors as f64 + 1.0) / 602.0;
    assert_eq!(learned.nodes[tn].rows[0].probs[0], Prob::point(want));
    let text = learned.to_cralc();
    let again = onto(&text);
    assert_eq!(again.to_cralc(), text);
    // The learned model classifies: P(Door | short) high.
    let mut abox = ABox::new();
    let s = abox.add_individual("x", "Seg").unwrap();
    abox.set_attribute("length", s, 0.9);
    let g = ground_ontology(&again, &abox).unwrap();
    let tv = g.var(tn, s).unwrap();
    assert!(network_probability(&g.network, &g.evidence, &[(tv, 0)]) > 0.95);
}

#[test]
fn imprecise_dirichlet_model_gives_intervals_of_width_s_over_n_plus_s() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let data = synthetic_maps(&mut rng, 1, 50);
    let t = onto(TEMPLATE);
    let opts = LearnOptions {
        imprecise_s: Some(2.0),
        ..Default::default()
    };
    let (learned, report) = learn_parameters(&t, &data, &opts).unwrap();
    assert!(learned.is_credal());
    let row = &report.rows[0];
    let n: f64 = row.counts.iter().sum();
    assert_eq!(n, 50.0);
    let tn = learned.node_by_name("T").unwrap();
    for (v, p) in learned.nodes[tn].rows[0].probs.iter().enumerate() {
        let (lo, hi) = p.bounds();
        assert!((lo - row.counts[v] / 52.0).abs() < 1e-12);
        assert!((hi - lo - 2.0 / 52.0).abs() < 1e-12);
    }
    let again = onto(&learned.to_cralc());
    assert!(again.is_credal());
}

#[test]
fn quantile_bins_split_evenly() {
    let v: Vec<(f64, Option<usize>)> = (0..100).map(|i| (i as f64, None)).collect();
    let c = choose_bins(&v, 4, 0, 0.05);
    assert_eq!(c, vec![24.5, 49.5, 74.5]);
    // Too few distinct values still gives k - 1 increasing cuts.
    let v: Vec<(f64, Option<usize>)> = vec![(1.0, None); 10];
    let c = choose_bins(&v, 3, 0, 0.05);
    assert_eq!(c.len(), 2);
    assert!(c[0] < c[1]);
}

#[test]
fn normal_cdf_matches_the_table() {
    use crate::learn::normal_cdf;
    for (z, p) in [
        (0.0, 0.5),
        (1.0, 0.841_344_746),
        (-1.959_963_985, 0.025),
        (-3.0, 0.001_349_898),
        (-6.0, 9.865_876e-10),
    ] {
        let got = normal_cdf(z);
        assert!(
            (got - p).abs() <= 2e-7 * p.max(1e-3),
            "Φ({z}) = {got}, want {p}"
        );
    }
}

/// Doors of the training maps are 0.8–0.9 m; with hard counts a 1.1 m
/// segment lies in a bin no door was seen in, and the door class keeps only
/// its Dirichlet prior there. A log-scale kernel gives it real mass, and the
/// masses of each sample still sum to one (the rows' totals are unchanged).
#[test]
fn a_smoothed_feature_keeps_a_class_possible_just_outside_its_range() {
    let template = |smooth: &str| {
        format!(
            "sort Seg\npartition T : Seg = {{Door, Wall}}\n\
             feature Len : Seg from \"length\" bins [0.7, 1.0, 1.3, 2.0]{smooth}\n\
             P(T) = ?\nP(Len | Door) = ?\nP(Len | Wall) = ?\n"
        )
    };
    let mut abox = ABox::new();
    for i in 0..40 {
        let s = abox.add_individual(format!("s{i}"), "Seg").unwrap();
        let door = i % 2 == 0;
        let len = if door {
            0.8 + 0.1 * (i as f64 / 40.0)
        } else {
            2.5 + i as f64 * 0.1
        };
        abox.assert_concept(if door { "Door" } else { "Wall" }, s, true);
        abox.set_attribute("length", s, len);
    }
    let data = [abox];
    let door_row = |text: &str| {
        let (learned, report) =
            learn_parameters(&onto(text), &data, &LearnOptions::default()).unwrap();
        let len = learned.node_by_name("Len").unwrap();
        let probs: Vec<f64> = learned.nodes[len].rows[0]
            .probs
            .iter()
            .map(|p| p.bounds().0)
            .collect();
        let total: f64 = report
            .rows
            .iter()
            .find(|r| r.node == "Len")
            .unwrap()
            .counts
            .iter()
            .sum();
        (probs, total)
    };
    let (hard, hard_total) = door_row(&template(""));
    let (soft, soft_total) = door_row(&template(" smooth log 0.2"));
    assert!((hard_total - 20.0).abs() < 1e-9);
    assert!((soft_total - 20.0).abs() < 1e-6, "{soft_total}");
    // Bin 2 is [1.0, 1.3): no training door, but a door 20 % wider is likely.
    assert!((hard[2] - 1.0 / 25.0).abs() < 1e-12, "{hard:?}");
    assert!(soft[2] > 0.15, "{soft:?}");
    // The doors' own bin stays the most likely.
    assert!(soft[1] > soft[2] && soft[1] > 0.5, "{soft:?}");
    // The kernel is written back with the learned model, and read again.
    let (learned, _) = learn_parameters(
        &onto(&template(" smooth log 0.2")),
        &data,
        &LearnOptions::default(),
    )
    .unwrap();
    let text = learned.to_cralc();
    assert!(text.contains("smooth log 0.2"), "{text}");
    assert_eq!(onto(&text).to_cralc(), text);
}

#[test]
fn a_bad_kernel_is_a_clear_error() {
    let bad = "sort Seg\nfeature Len : Seg from \"length\" bins [1.0] smooth 0\n";
    let e = parse_ontology(bad, "bad.cralc").unwrap_err().to_string();
    assert!(
        e.contains("bad.cralc:2") && e.contains("kernel width"),
        "{e}"
    );
    // A log-scale kernel over a value that is not positive.
    let text = "sort Seg\npartition T : Seg = {Door, Wall}\nfeature D : Seg from \"depth\" bins [0.0] smooth log 0.3\nP(T) = ?\nP(D | Door) = ?\nP(D | Wall) = ?\n";
    let mut abox = ABox::new();
    let s = abox.add_individual("s0", "Seg").unwrap();
    abox.assert_concept("Door", s, true);
    abox.set_attribute("depth", s, -0.2);
    let e = learn_parameters(&onto(text), &[abox], &LearnOptions::default()).unwrap_err();
    assert!(
        matches!(e, LearnError::LogOfNonPositive { ref feature, .. } if feature == "D"),
        "{e}"
    );
}

/// A model of segment types and an asymmetric relation between the two
/// segments of a pair, with a feature per segment.
const PAIR_MODEL: &str = "sort Seg, Pair
partition T : Seg = {X, Y, Z}
feature L : Seg from \"len\" bins [1.0, 2.0]
observed concept R : Pair
observed functional role fst : Pair -> Seg
observed functional role snd : Pair -> Seg
P(T) = (0.5, 0.3, 0.2)
P(L | X) = (0.2, 0.3, 0.5)
P(L | Y) = (0.5, 0.3, 0.2)
P(L | Z) = (0.1, 0.8, 0.1)
P(R | some fst.X and some snd.Y) = 0.9
P(R | some fst.Y and some snd.X) = 0.2
P(R | some fst.Z and not (some snd.Z)) = 0.6
P(R) = 0.05
";

/// Segments a..e with lengths, and pairs over them in both orders.
fn pair_abox() -> (ABox, Vec<(IndividualId, IndividualId, IndividualId)>) {
    let mut abox = ABox::new();
    let segs: Vec<IndividualId> = ["a", "b", "c", "d", "e"]
        .iter()
        .map(|n| abox.add_individual(*n, "Seg").unwrap())
        .collect();
    // The last segment has no length: its feature is a hidden leaf.
    for (i, &s) in segs.iter().enumerate().take(4) {
        abox.set_attribute("len", s, 0.5 + 0.7 * i as f64);
    }
    let mut pairs = Vec::new();
    for (k, (f, s)) in [(0, 1), (1, 0), (2, 3), (3, 2), (0, 4), (4, 3)]
        .into_iter()
        .enumerate()
    {
        let p = abox.add_individual(format!("p{k}"), "Pair").unwrap();
        abox.assert_role("fst", p, segs[f]);
        abox.assert_role("snd", p, segs[s]);
        if k % 2 == 0 {
            abox.assert_concept("R", p, true);
        }
        pairs.push((p, segs[f], segs[s]));
    }
    (abox, pairs)
}

#[test]
fn a_pair_relation_reads_its_segments_in_the_pairs_order_whichever_variable_comes_first() {
    let o = onto(PAIR_MODEL);
    let (abox, pairs) = pair_abox();
    let g = ground_ontology(&o, &abox).unwrap();
    let (t, r) = (o.node_by_name("T").unwrap(), o.node_by_name("R").unwrap());
    let want = |i: usize, j: usize| match (i, j) {
        (0, 1) => 0.9,
        (1, 0) => 0.2,
        (2, 0) | (2, 1) => 0.6,
        _ => 0.05,
    };
    for (p, f, s) in pairs {
        let rv = g.var(r, p).unwrap();
        let (fv, sv) = (g.var(t, f).unwrap(), g.var(t, s).unwrap());
        let factor = g
            .network
            .factors
            .iter()
            .find(|x| x.scope.last() == Some(&rv))
            .unwrap();
        let Table::Point(table) = &factor.table else {
            panic!("a point table")
        };
        assert_eq!(factor.scope.len(), 3);
        for i in 0..3 {
            for j in 0..3 {
                let val = |v: VarId| {
                    if v == fv {
                        i
                    } else if v == sv {
                        j
                    } else {
                        1
                    }
                };
                let idx = factor
                    .scope
                    .iter()
                    .fold(0, |acc, &v| acc * if v == rv { 2 } else { 3 } + val(v));
                assert!(
                    (table[idx] - want(i, j)).abs() < 1e-12,
                    "P(R(p) | T(fst) = {i}, T(snd) = {j}) = {}, want {}",
                    table[idx],
                    want(i, j)
                );
            }
        }
    }
}

#[test]
fn absorbing_observed_leaves_keeps_the_map_labels_and_max_marginals() {
    let o = onto(PAIR_MODEL);
    let (abox, _) = pair_abox();
    let full = ground_ontology(&o, &abox).unwrap();
    let opts = GroundOptions { fold_leaves: true };
    let folded = ground_ontology_with(&o, &abox, &opts).unwrap();
    let (t, r, l) = (
        o.node_by_name("T").unwrap(),
        o.node_by_name("R").unwrap(),
        o.node_by_name("L").unwrap(),
    );
    // The leaves are factors now: no variables, no evidence.
    assert!(folded.var(r, abox.individual("p0").unwrap()).is_none());
    assert!(folded.var(l, 0).is_none());
    assert_eq!(folded.network.variables.len(), 5);
    assert!(folded.evidence.is_empty());
    assert!(
        full.var(l, 4).is_some()
            && !full
                .evidence
                .iter()
                .any(|&(v, _)| v == full.var(l, 4).unwrap())
    );
    assert_eq!(full.network.variables.len(), 5 + 5 + 6);
    let so = inference::SolveOptions::default();
    let a = inference::solve_map(&full.network, &full.evidence, &so).unwrap();
    let b = inference::solve_map(&folded.network, &folded.evidence, &so).unwrap();
    assert!(
        (a.log_prob - b.log_prob).abs() < 1e-9,
        "{} vs {}",
        a.log_prob,
        b.log_prob
    );
    for s in 0..5 {
        let (va, vb) = (full.var(t, s).unwrap(), folded.var(t, s).unwrap());
        assert_eq!(a.assignment[va], b.assignment[vb], "segment {s}");
        for (x, y) in a.max_marginals[va].iter().zip(&b.max_marginals[vb]) {
            assert!(
                (x - y).abs() < 1e-9,
                "segment {s}: {:?} vs {:?}",
                a.max_marginals[va],
                b.max_marginals[vb]
            );
        }
    }
    // A credal model is grounded whole, leaves and all.
    let credal = onto(&PAIR_MODEL.replace("P(R) = 0.05", "P(R) = [0.01, 0.1]"));
    let g = ground_ontology_with(&credal, &abox, &opts).unwrap();
    assert_eq!(g.network.variables.len(), full.network.variables.len());
    assert!(g.var(r, abox.individual("p0").unwrap()).is_some());
}
