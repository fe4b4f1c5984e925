//! Collective classification of one segment map (a whole map or one
//! partition): ground the CRALC model over the map's ABox, solve MAP, read
//! the labels back.

use anyhow::{Context, Result};
use cralc::Ontology;
use features::FeatureMap;
use geometry::{Label, Segment};
use inference::{Method, SolveOptions};

/// The answer for every segment of the map, in input order.
#[derive(Debug, Clone, PartialEq)]
pub struct Classification {
    pub labels: Vec<Label>,
    /// Normalised max-marginal of the chosen label.
    pub confidence: Vec<f64>,
    /// A credal model left more than one label undominated.
    pub indeterminate: Vec<bool>,
    /// 0 exact, 1 approximate, 2 credal.
    pub method: u32,
    pub log_prob: f64,
    pub ground_ns: u64,
    pub solve_ns: u64,
    pub variables: usize,
}

/// The model grounded over a segment map's ABox (segments, pairs, lines).
pub fn ground_map(
    onto: &Ontology,
    segments: &[Segment],
    fm: &FeatureMap,
) -> Result<cralc::GroundNetwork> {
    let abox = abox::segment_map_abox_for(onto, segments, fm);
    cralc::ground_ontology(onto, &abox).context("grounding the model over the map")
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
    let g = ground_map(onto, segments, fm)?;
    let ground_ns = t0.elapsed().as_nanos() as u64;
    let t1 = std::time::Instant::now();
    let type_node = onto.node_by_name(abox::TYPE_PARTITION).with_context(|| {
        format!(
            "the model has no '{}' partition to label segments with",
            abox::TYPE_PARTITION
        )
    })?;
    let (assignment, marginals, indeterminate_vars, method, log_prob) = if g.network.is_credal() {
        let sol =
            inference::solve_credal_map(&g.network, &g.evidence, opts).context("credal MAP")?;
        // A label is indeterminate when another label is the MAP label under
        // some distribution of the credal set (the inner approximation; the
        // outer one compounds interval bounds over the whole map and keeps
        // every label of every segment).
        let mut ind = vec![false; g.network.variables.len()];
        if credal_sets {
            let query: Vec<usize> = (0..n).filter_map(|i| g.var(type_node, i)).collect();
            let possible = inference::possible_values(&g.network, &g.evidence, &sol, &query, opts)
                .context("credal MAP sets")?;
            for (&v, p) in query.iter().zip(&possible) {
                ind[v] = p.len() > 1;
            }
        }
        let lp = sol.centre.log_prob;
        (sol.chosen, sol.centre.max_marginals, ind, 2, lp)
    } else {
        let sol = inference::solve_map(&g.network, &g.evidence, opts).context("MAP inference")?;
        let m = if sol.method == Method::Exact { 0 } else { 1 };
        let lp = sol.log_prob;
        (sol.assignment, sol.max_marginals, Vec::new(), m, lp)
    };
    let solve_ns = t1.elapsed().as_nanos() as u64;
    let labels = abox::labels_from_assignment(onto, &g, &assignment, n);
    let mut out_labels = Vec::with_capacity(n);
    let mut confidence = Vec::with_capacity(n);
    let mut indeterminate = Vec::with_capacity(n);
    for (i, l) in labels.iter().enumerate() {
        let var = g.var(type_node, i);
        out_labels.push(l.unwrap_or(Label::Other));
        let c = var
            .and_then(|v| marginals.get(v).and_then(|m| m.get(assignment[v]).copied()))
            .unwrap_or(if l.is_some() { 1.0 } else { 0.0 });
        confidence.push(c);
        indeterminate.push(
            var.map(|v| indeterminate_vars.get(v).copied().unwrap_or(false))
                .unwrap_or(false),
        );
    }
    Ok(Classification {
        labels: out_labels,
        confidence,
        indeterminate,
        method,
        log_prob,
        ground_ns,
        solve_ns,
        variables: g.network.variables.len(),
    })
}
