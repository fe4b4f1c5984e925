//! The log-space problem the solvers work on: the network's factors with the
//! evidence applied, as flat tables over the hidden variables only.

use crate::network::{Evidence, Network, Table};
use crate::solve::InferenceError;

/// A factor in natural-log space over hidden variables (original numbering),
/// last variable varying fastest; `log 0 = -inf`.
#[derive(Debug, Clone)]
pub(crate) struct LogFactor {
    pub vars: Vec<usize>,
    pub vals: Vec<f64>,
}

#[derive(Debug, Clone)]
pub(crate) struct Problem {
    pub cards: Vec<usize>,
    /// Observed value per variable, if any.
    pub observed: Vec<Option<usize>>,
    /// Factors with at least one hidden variable.
    pub factors: Vec<LogFactor>,
    /// Sum of the log values of factors whose whole scope is observed.
    pub constant: f64,
}

impl Problem {
    pub fn n(&self) -> usize {
        self.cards.len()
    }

    pub fn hidden(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.n()).filter(|&v| self.observed[v].is_none())
    }
}

/// Checks evidence against the network; returns the observed value per variable.
pub(crate) fn check_evidence(
    net: &Network,
    evidence: &Evidence,
) -> Result<Vec<Option<usize>>, InferenceError> {
    let n = net.variables.len();
    let mut observed = vec![None; n];
    for &(v, x) in evidence {
        if v >= n {
            return Err(InferenceError::EvidenceVariable { var: v, count: n });
        }
        let c = net.variables[v].cardinality;
        if x >= c {
            return Err(InferenceError::EvidenceValue {
                var: v,
                value: x,
                cardinality: c,
            });
        }
        match observed[v] {
            Some(y) if y != x => {
                return Err(InferenceError::ConflictingEvidence {
                    var: v,
                    first: y,
                    second: x,
                })
            }
            _ => observed[v] = Some(x),
        }
    }
    Ok(observed)
}

/// Row-major strides of a scope (last variable fastest).
pub(crate) fn strides(vars: &[usize], cards: &[usize]) -> Vec<usize> {
    let mut s = vec![0; vars.len()];
    let mut acc = 1;
    for j in (0..vars.len()).rev() {
        s[j] = acc;
        acc *= cards[vars[j]];
    }
    s
}

/// Restricts a table over `scope` to the hidden variables, in natural log.
pub(crate) fn reduce_table(
    scope: &[usize],
    vals: &[f64],
    cards: &[usize],
    observed: &[Option<usize>],
) -> (Vec<usize>, Vec<f64>) {
    // Strides from the last variable back; hidden ones collected in reverse.
    let mut base = 0;
    let mut hvars = Vec::with_capacity(scope.len());
    let mut hstr = Vec::with_capacity(scope.len());
    let mut acc = 1;
    for &v in scope.iter().rev() {
        match observed[v] {
            Some(x) => base += x * acc,
            None => {
                hvars.push(v);
                hstr.push(acc);
            }
        }
        acc *= cards[v];
    }
    hvars.reverse();
    hstr.reverse();
    let size: usize = hvars.iter().map(|&v| cards[v]).product();
    let mut out = Vec::with_capacity(size);
    if let [v] = hvars[..] {
        // The common case in grounded networks: one label left.
        let s = hstr[0];
        out.extend((0..cards[v]).map(|k| vals[base + k * s].ln()));
        return (hvars, out);
    }
    let d = hvars.len();
    let mut counter = vec![0usize; d];
    let mut idx = base;
    for _ in 0..size {
        out.push(vals[idx].ln());
        let mut j = d;
        while j > 0 {
            j -= 1;
            counter[j] += 1;
            idx += hstr[j];
            if counter[j] < cards[hvars[j]] {
                break;
            }
            idx -= hstr[j] * cards[hvars[j]];
            counter[j] = 0;
        }
    }
    (hvars, out)
}

/// Builds the log-space problem of a network whose tables are given by `table_of`
/// (point networks use their tables; credal code passes chosen extreme tables).
pub(crate) fn build_problem_with<'a>(
    net: &'a Network,
    observed: Vec<Option<usize>>,
    table_of: impl Fn(usize) -> &'a [f64],
) -> Problem {
    let cards: Vec<usize> = net.variables.iter().map(|v| v.cardinality).collect();
    let mut factors = Vec::with_capacity(net.factors.len());
    let mut constant = 0.0;
    for (i, f) in net.factors.iter().enumerate() {
        // Grounded networks have many factors over observed variables only:
        // one entry, no tables to build.
        if f.scope.iter().all(|&v| observed[v].is_some()) {
            let idx = f
                .scope
                .iter()
                .fold(0, |acc, &v| acc * cards[v] + observed[v].unwrap_or(0));
            constant += table_of(i)[idx].ln();
            continue;
        }
        let (vars, vals) = reduce_table(&f.scope, table_of(i), &cards, &observed);
        factors.push(LogFactor { vars, vals });
    }
    Problem {
        cards,
        observed,
        factors,
        constant,
    }
}

/// Validates a point network and evidence, and builds its problem.
pub(crate) fn build_problem(net: &Network, evidence: &Evidence) -> Result<Problem, InferenceError> {
    net.validate().map_err(InferenceError::InvalidNetwork)?;
    if net.is_credal() {
        return Err(InferenceError::CredalNetwork);
    }
    let observed = check_evidence(net, evidence)?;
    Ok(build_problem_with(net, observed, |i| {
        match &net.factors[i].table {
            Table::Point(v) => v.as_slice(),
            Table::Interval { .. } => unreachable!("checked above"),
        }
    }))
}

/// Natural-log score of a full assignment (all variables, evidence included).
pub(crate) fn score(p: &Problem, x: &[usize]) -> f64 {
    let mut s = p.constant;
    for f in &p.factors {
        let mut idx = 0;
        for &v in &f.vars {
            idx = idx * p.cards[v] + x[v];
        }
        s += f.vals[idx];
    }
    s
}
