//! Parameter learning from fully labelled ABoxes: counts of each CPT row,
//! turned into point estimates (maximum likelihood with a symmetric
//! Dirichlet prior) or intervals (the imprecise Dirichlet model), and
//! discretisation of `bins auto(k)` features from the data.

use std::collections::HashMap;

use crate::abox::{ABox, IndividualId};
use crate::facts::{resolve_facts, Facts, GroundError};
use crate::model::{Bins, Concept, NameRef, NodeId, NodeKind, Ontology, Prob, Smoothing};
use crate::print::concept_to_string;

/// Evaluates concepts in the interpretation an ABox describes, with every
/// role closed-world (its assertions are all its pairs). Unknown facts make
/// the result unknown (`None`, Kleene logic).
pub(crate) struct World<'a> {
    pub o: &'a Ontology,
    pub facts: &'a Facts,
    memo: HashMap<(NodeId, IndividualId), Option<usize>>,
}

impl<'a> World<'a> {
    pub fn new(o: &'a Ontology, facts: &'a Facts) -> Self {
        Self {
            o,
            facts,
            memo: HashMap::new(),
        }
    }

    pub fn value(&mut self, node: NodeId, x: IndividualId) -> Option<usize> {
        if let Some(&v) = self.facts.values.get(&(node, x)) {
            return Some(v);
        }
        if let Some(&v) = self.memo.get(&(node, x)) {
            return v;
        }
        let v = match &self.o.nodes[node].definition {
            Some((d, _)) => self.holds(d, x).map(usize::from),
            None => None,
        };
        self.memo.insert((node, x), v);
        v
    }

    pub fn holds(&mut self, c: &Concept, x: IndividualId) -> Option<bool> {
        match c {
            Concept::Top => Some(true),
            Concept::Bottom => Some(false),
            Concept::Atom { node, value } => self.value(*node, x).map(|v| v == *value),
            Concept::Not(b) => self.holds(b, x).map(|b| !b),
            Concept::And(bs) => {
                let mut unknown = false;
                for b in bs {
                    match self.holds(b, x) {
                        Some(false) => return Some(false),
                        None => unknown = true,
                        Some(true) => {}
                    }
                }
                if unknown {
                    None
                } else {
                    Some(true)
                }
            }
            Concept::Or(bs) => {
                let mut unknown = false;
                for b in bs {
                    match self.holds(b, x) {
                        Some(true) => return Some(true),
                        None => unknown = true,
                        Some(false) => {}
                    }
                }
                if unknown {
                    None
                } else {
                    Some(false)
                }
            }
            Concept::Exists(r, b) | Concept::Forall(r, b) => {
                let exists = matches!(c, Concept::Exists(..));
                let ys = self.facts.successors(*r, x).to_vec();
                let mut unknown = false;
                for y in ys {
                    match self.holds(b, y) {
                        Some(t) if t == exists => return Some(exists),
                        None => unknown = true,
                        _ => {}
                    }
                }
                if unknown {
                    None
                } else {
                    Some(!exists)
                }
            }
        }
    }

    /// The row of `node`'s CPT that applies at `x`: `Ok(Some(row))`,
    /// `Ok(None)` when none applies (a concept is then false), `Err(())`
    /// when it cannot be told (unknown facts) or rows overlap.
    pub fn row_at(&mut self, node: NodeId, x: IndividualId) -> Result<Option<usize>, ()> {
        let o = self.o;
        let n = &o.nodes[node];
        let mut found = None;
        for (i, r) in n.rows.iter().enumerate() {
            if let Some(c) = &r.condition {
                match self.holds(c, x) {
                    None => return Err(()),
                    Some(true) if found.is_some() => return Err(()),
                    Some(true) => found = Some(i),
                    Some(false) => {}
                }
            }
        }
        Ok(found.or_else(|| n.rows.iter().position(|r| r.condition.is_none())))
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct LearnOptions {
    /// Imprecise Dirichlet model with this `s`: every learned probability
    /// becomes `[n_v / (N + s), (n_v + s) / (N + s)]`. `None` = point estimates.
    pub imprecise_s: Option<f64>,
    /// Symmetric Dirichlet prior count per value for point estimates
    /// (`(n_v + α) / (N + kα)`); 1 is Laplace smoothing.
    pub dirichlet_alpha: f64,
    /// Partition whose values guide the choice of `auto` bins (cuts at
    /// class boundaries that most reduce class entropy); `None` = quantiles.
    pub discretise_by: Option<String>,
    /// Smallest fraction of the samples a supervised bin may hold.
    pub min_bin_fraction: f64,
}

impl Default for LearnOptions {
    fn default() -> Self {
        Self {
            imprecise_s: None,
            dirichlet_alpha: 1.0,
            discretise_by: None,
            min_bin_fraction: 0.03,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LearnError {
    #[error("training map {map}: {source}")]
    Ground { map: usize, source: GroundError },
    #[error("feature '{feature}' has bins auto({k}) but no training map gives attribute '{attribute}' to an individual of its sort")]
    NoFeatureData {
        feature: String,
        attribute: String,
        k: usize,
    },
    #[error("discretise_by names '{0}', which is not a partition of the ontology")]
    NotAPartition(String),
    #[error("bad learning option: {0}")]
    Options(String),
    #[error("training map {map}: feature '{feature}' is smoothed on a log scale, but it has the value {value}, which is not positive")]
    LogOfNonPositive {
        feature: String,
        map: usize,
        value: f64,
    },
}

/// Counts behind one learned row.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedRow {
    pub node: String,
    pub condition: Option<String>,
    /// Samples per value; fractional where a feature's kernel spread them.
    pub counts: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct LearnReport {
    pub rows: Vec<LearnedRow>,
    /// Features whose bins were chosen, with the cuts.
    pub bins: Vec<(String, Vec<f64>)>,
    /// Samples not counted because a fact they need was unknown.
    pub skipped: usize,
}

fn entropy(counts: &[usize]) -> f64 {
    let n: usize = counts.iter().sum();
    if n == 0 {
        return 0.0;
    }
    counts
        .iter()
        .filter(|&&c| c > 0)
        .map(|&c| {
            let p = c as f64 / n as f64;
            -p * p.ln()
        })
        .sum()
}

/// Each individual's value of `attribute` in `abox`.
fn raw_values(abox: &ABox, attribute: &str) -> HashMap<IndividualId, f64> {
    abox.attributes
        .iter()
        .filter(|a| a.attribute == attribute)
        .map(|a| (a.individual, a.value))
        .collect()
}

/// The standard normal distribution function, from the complementary error
/// function by the Chebyshev fit of Numerical Recipes' `erfcc` (fractional
/// error below 1.2e-7 everywhere, tails included).
pub fn normal_cdf(z: f64) -> f64 {
    let x = -z / std::f64::consts::SQRT_2;
    // erfc(x) by Numerical Recipes' Chebyshev fit.
    let t = 1.0 / (1.0 + 0.5 * x.abs());
    let y = t
        * (-x * x - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87
                                        + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
    let erfc = if x >= 0.0 { y } else { 2.0 - y };
    0.5 * erfc
}

/// Adds one sample of `value` to `row`, spread over the bins `cuts` make by
/// a Gaussian kernel (the masses sum to 1). `Err(value)`: a log-scale
/// kernel met a value that is not positive.
fn spread(k: Smoothing, cuts: &[f64], value: f64, row: &mut [f64]) -> Result<(), f64> {
    let t = |x: f64| if k.log { x.ln() } else { x };
    if k.log && !(value > 0.0) {
        return Err(value);
    }
    let centre = t(value);
    let mut below = 0.0; // mass below the current bin's lower edge
    for (j, slot) in row.iter_mut().enumerate() {
        let upper = match cuts.get(j) {
            // A cut at or below 0 holds nothing on a log scale.
            Some(&c) if k.log && c <= 0.0 => 0.0,
            Some(&c) => normal_cdf((t(c) - centre) / k.width),
            None => 1.0,
        };
        *slot += (upper - below).max(0.0);
        below = upper.max(below);
    }
    Ok(())
}

/// `k - 1` cut points for `k` bins: class-aware when `classes` are given,
/// else quantiles. Always returns exactly `k - 1` increasing cuts.
pub fn choose_bins(
    values: &[(f64, Option<usize>)],
    k: usize,
    n_classes: usize,
    min_fraction: f64,
) -> Vec<f64> {
    let mut v: Vec<(f64, Option<usize>)> = values
        .iter()
        .copied()
        .filter(|(x, _)| x.is_finite())
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let n = v.len();
    let mut cuts: Vec<f64> = Vec::new();
    if n == 0 {
        return (1..k).map(|i| i as f64).collect();
    }
    let labelled: Vec<(f64, usize)> = v.iter().filter_map(|(x, c)| c.map(|c| (*x, c))).collect();
    if n_classes > 1 && labelled.len() >= 2 {
        let m = labelled.len();
        // prefix[i][c] = count of class c among the first i samples
        let mut prefix = vec![vec![0usize; n_classes]; m + 1];
        for (i, &(_, c)) in labelled.iter().enumerate() {
            prefix[i + 1] = prefix[i].clone();
            prefix[i + 1][c.min(n_classes - 1)] += 1;
        }
        let counts = |a: usize, b: usize| -> Vec<usize> {
            (0..n_classes)
                .map(|c| prefix[b][c] - prefix[a][c])
                .collect()
        };
        let min_count = ((min_fraction * m as f64).ceil() as usize).max(1);
        // Split positions are indices i (cut between labelled[i-1] and labelled[i]).
        let mut splits: Vec<usize> = vec![0, m];
        while splits.len() - 1 < k {
            let mut best: Option<(f64, usize)> = None;
            for w in splits.windows(2) {
                let (a, b) = (w[0], w[1]);
                let whole = (b - a) as f64 * entropy(&counts(a, b));
                for i in (a + min_count)..=(b.saturating_sub(min_count)) {
                    if i <= a || i >= b || labelled[i - 1].0 == labelled[i].0 {
                        continue;
                    }
                    let gain = whole
                        - (i - a) as f64 * entropy(&counts(a, i))
                        - (b - i) as f64 * entropy(&counts(i, b));
                    if gain > 1e-9 && best.is_none_or(|(g, _)| gain > g) {
                        best = Some((gain, i));
                    }
                }
            }
            match best {
                Some((_, i)) => {
                    splits.push(i);
                    splits.sort_unstable();
                }
                None => break,
            }
        }
        for &i in &splits[1..splits.len() - 1] {
            cuts.push(0.5 * (labelled[i - 1].0 + labelled[i].0));
        }
    }
    // Fill with quantiles of all values, skipping duplicates.
    let mut level = 1;
    while cuts.len() < k - 1 && level <= 8 {
        let parts = k * level;
        for i in 1..parts {
            if cuts.len() >= k - 1 {
                break;
            }
            let idx = (i * n) / parts;
            if idx == 0 || idx >= n {
                continue;
            }
            let c = 0.5 * (v[idx - 1].0 + v[idx].0);
            if v[idx - 1].0 < v[idx].0 && !cuts.iter().any(|&x| (x - c).abs() < 1e-12) {
                cuts.push(c);
            }
        }
        level *= 2;
    }
    cuts.sort_by(f64::total_cmp);
    // Too few distinct values: empty bins above the data keep the member count.
    let mut top = v[n - 1].0;
    while cuts.len() < k - 1 {
        top = if top.abs() < 1.0 {
            top + 1.0
        } else {
            top + top.abs()
        };
        cuts.push(top);
    }
    cuts
}

/// Learns every `?` parameter and every `bins auto(k)` of `template` from
/// labelled ABoxes (labels are ordinary concept assertions in them).
/// Rows containing any `?` are learned whole; fixed rows are kept.
pub fn learn_parameters(
    template: &Ontology,
    data: &[ABox],
    opts: &LearnOptions,
) -> Result<(Ontology, LearnReport), LearnError> {
    if opts.dirichlet_alpha < 0.0 || !opts.dirichlet_alpha.is_finite() {
        return Err(LearnError::Options(format!(
            "dirichlet_alpha {} must be >= 0",
            opts.dirichlet_alpha
        )));
    }
    if let Some(s) = opts.imprecise_s {
        if !(s > 0.0 && s.is_finite()) {
            return Err(LearnError::Options(format!("imprecise s {s} must be > 0")));
        }
    }
    let mut o = template.clone();
    let mut report = LearnReport::default();
    let target = match &opts.discretise_by {
        Some(name) => match o.lookup(name) {
            Some(NameRef::Node(id)) if !o.nodes[id].is_boolean() => Some(id),
            _ => return Err(LearnError::NotAPartition(name.clone())),
        },
        None => None,
    };
    // 1. Bins.
    for id in 0..o.nodes.len() {
        let NodeKind::Feature {
            attribute,
            bins: Bins::Auto(k),
            smooth,
        } = o.nodes[id].kind.clone()
        else {
            continue;
        };
        let sort = &o.sorts[o.nodes[id].sort];
        let mut values = Vec::new();
        for abox in data {
            let mut label: HashMap<IndividualId, usize> = HashMap::new();
            if let Some(t) = target {
                for a in &abox.concept_assertions {
                    if let Some(NameRef::Member(n, v)) = o.lookup(&a.concept) {
                        if n == t && a.holds {
                            label.insert(a.individual, v);
                        }
                    }
                }
            }
            for a in &abox.attributes {
                if a.attribute == attribute
                    && abox
                        .individuals
                        .get(a.individual)
                        .is_some_and(|i| &i.sort == sort)
                {
                    values.push((a.value, label.get(&a.individual).copied()));
                }
            }
        }
        if values.is_empty() {
            return Err(LearnError::NoFeatureData {
                feature: o.nodes[id].name.clone(),
                attribute,
                k,
            });
        }
        let nc = target.map(|t| o.nodes[t].cardinality()).unwrap_or(0);
        let cuts = choose_bins(&values, k, nc, opts.min_bin_fraction);
        report.bins.push((o.nodes[id].name.clone(), cuts.clone()));
        o.nodes[id].kind = NodeKind::Feature {
            attribute,
            bins: Bins::Cuts(cuts),
            smooth,
        };
    }
    // 2. Counts.
    let mut counts: HashMap<(NodeId, usize), Vec<f64>> = HashMap::new();
    let mut role_counts: HashMap<usize, (usize, usize)> = HashMap::new();
    for (m, abox) in data.iter().enumerate() {
        let facts =
            resolve_facts(&o, abox).map_err(|source| LearnError::Ground { map: m, source })?;
        let mut w = World::new(&o, &facts);
        for id in 0..o.nodes.len() {
            let node = &o.nodes[id];
            if !node.rows.iter().any(|r| r.probs.contains(&Prob::Learn)) {
                continue;
            }
            // A smoothed feature counts each sample by its raw value.
            let kernel = match &node.kind {
                NodeKind::Feature {
                    attribute,
                    bins: Bins::Cuts(cuts),
                    smooth: Some(k),
                } => Some((*k, cuts, raw_values(abox, attribute))),
                _ => None,
            };
            for &x in &facts.by_sort[node.sort] {
                let Some(v) = w.value(id, x) else {
                    report.skipped += 1;
                    continue;
                };
                // Where an inclusion fails the concept is false by force: no information.
                let mut forced = false;
                let mut unknown = false;
                for (c, _) in &node.inclusions {
                    match w.holds(c, x) {
                        Some(false) => forced = true,
                        None => unknown = true,
                        _ => {}
                    }
                }
                if forced {
                    continue;
                }
                match w.row_at(id, x) {
                    Ok(Some(r)) if !unknown => {
                        let row = counts
                            .entry((id, r))
                            .or_insert_with(|| vec![0.0; node.cardinality()]);
                        match &kernel {
                            Some((k, cuts, raw)) => match raw.get(&x) {
                                Some(&value) => spread(*k, cuts, value, row).map_err(|value| {
                                    LearnError::LogOfNonPositive {
                                        feature: node.name.clone(),
                                        map: m,
                                        value,
                                    }
                                })?,
                                // Facts given as a bin, not a value: its own bin.
                                None => row[v] += 1.0,
                            },
                            None => row[v] += 1.0,
                        }
                    }
                    Ok(None) if !unknown => {}
                    _ => report.skipped += 1,
                }
            }
        }
        for (r, role) in o.roles.iter().enumerate() {
            if matches!(role.prior, Some((Prob::Learn, _))) {
                let e = role_counts.entry(r).or_insert((0, 0));
                e.0 += facts.pairs[r].len();
                e.1 += facts.by_sort[role.domain].len() * facts.by_sort[role.range].len();
            }
        }
    }
    // 3. Estimates.
    let estimate = |c: &[f64]| -> Vec<Prob> {
        let n: f64 = c.iter().sum();
        let k = c.len() as f64;
        match opts.imprecise_s {
            Some(s) => c
                .iter()
                .map(|&x| Prob::Interval {
                    lo: x / (n + s),
                    hi: (x + s) / (n + s),
                })
                .collect(),
            None => {
                let a = opts.dirichlet_alpha;
                let denom = n + k * a;
                c.iter()
                    .map(|&x| {
                        Prob::point(if denom > 0.0 {
                            (x + a) / denom
                        } else {
                            1.0 / k
                        })
                    })
                    .collect()
            }
        }
    };
    for id in 0..o.nodes.len() {
        let k = o.nodes[id].cardinality();
        for r in 0..o.nodes[id].rows.len() {
            if !o.nodes[id].rows[r].probs.contains(&Prob::Learn) {
                continue;
            }
            let c = counts
                .get(&(id, r))
                .cloned()
                .unwrap_or_else(|| vec![0.0; k]);
            let cond = o.nodes[id].rows[r]
                .condition
                .as_ref()
                .map(|c| concept_to_string(c, &o));
            report.rows.push(LearnedRow {
                node: o.nodes[id].name.clone(),
                condition: cond,
                counts: c.clone(),
            });
            o.nodes[id].rows[r].probs = estimate(&c);
        }
    }
    for (r, role) in o.roles.iter_mut().enumerate() {
        if let Some((p, _)) = &mut role.prior {
            if *p == Prob::Learn {
                let (yes, total) = role_counts.get(&r).copied().unwrap_or((0, 0));
                *p = estimate(&[(total - yes) as f64, yes as f64])[1];
            }
        }
    }
    Ok((o, report))
}
