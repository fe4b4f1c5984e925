//! MAP (most probable explanation) of a point network given evidence.

use std::time::{Duration, Instant};

use thiserror::Error;

use crate::approx::solve_approx;
use crate::exact::{min_fill_order_within, solve_exact, WidthLimit};
use crate::network::{Evidence, Network, NetworkError};
use crate::problem::{build_problem, Problem};
use crate::reduce::{merge_factors, prune_dominated};

/// Which algorithm to use (and, in a solution, which one was used).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Bucket elimination / bucket-tree max-product: the optimum.
    Exact,
    /// MPLP dual message passing + ICM: an assignment and an upper bound.
    Approx,
    /// Exact when the induced width (and cluster size) is within bounds, else approximate.
    Auto,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Exact => "exact",
            Method::Approx => "approx",
            Method::Auto => "auto",
        }
    }
}

#[derive(Debug, Clone)]
pub struct SolveOptions {
    pub method: Method,
    /// `Auto` solves exactly when the min-fill induced width is at most this.
    pub max_induced_width: usize,
    /// Exact inference refuses clusters with more table entries than this
    /// (`Auto` then falls back to approximate inference).
    pub max_table_entries: usize,
    /// Sweeps of approximate message passing.
    pub max_iterations: usize,
    /// Relative tolerance of the approximate stopping test (gap and dual decrease).
    pub tolerance: f64,
    /// Compute max-marginals (exact: a second, downward pass).
    pub max_marginals: bool,
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self {
            method: Method::Auto,
            max_induced_width: 18,
            max_table_entries: 1 << 22,
            max_iterations: 500,
            tolerance: 1e-9,
            max_marginals: true,
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct SolveStats {
    /// Variables not fixed by evidence.
    pub hidden_variables: usize,
    /// Induced width of the min-fill order (computed for every method).
    pub induced_width: usize,
    /// Entries of the largest cluster table of that order.
    pub max_cluster_entries: usize,
    /// The order was given up once it passed what exact inference takes
    /// (`max_induced_width`, `max_table_entries`): the two figures above
    /// are then the first past the limit, lower bounds of the whole order's.
    pub order_given_up: bool,
    /// Values removed by dead-end elimination before solving (only when
    /// max-marginals are not asked for).
    pub removed_values: usize,
    /// Variables still hidden after it (the rest are fixed to their only value).
    pub reduced_hidden_variables: usize,
    /// Message-passing sweeps (approximate only).
    pub iterations: usize,
    /// The algorithm that produced the result.
    pub algorithm: &'static str,
    pub elapsed: Duration,
}

#[derive(Debug, Clone)]
pub struct MapSolution {
    /// A value for every variable, evidence included.
    pub assignment: Vec<usize>,
    /// Natural log of the product of all factors at `assignment` (for a Bayesian
    /// network: `ln P(assignment, evidence)`).
    pub log_prob: f64,
    /// `Exact` or `Approx` (never `Auto`).
    pub method: Method,
    /// Upper bound minus `log_prob` (natural log); `Some(0.0)` for exact.
    pub gap: Option<f64>,
    /// Upper bound on the MAP log value (natural log).
    pub upper_bound: Option<f64>,
    /// Per variable and value: max over assignments with that value of the
    /// probability, normalised to sum to 1 over the values (exact for `Exact`,
    /// MPLP node beliefs for `Approx`); empty if not asked for.
    pub max_marginals: Vec<Vec<f64>>,
    pub stats: SolveStats,
}

impl MapSolution {
    /// `log_prob` in base 10 (UAI output).
    pub fn log10_prob(&self) -> f64 {
        self.log_prob / std::f64::consts::LN_10
    }
}

#[derive(Debug, Error, PartialEq)]
pub enum InferenceError {
    #[error("invalid network: {0}")]
    InvalidNetwork(NetworkError),
    #[error("the network has interval (credal) tables: use solve_credal_map")]
    CredalNetwork,
    #[error("evidence names variable {var}, but the network has {count} variables")]
    EvidenceVariable { var: usize, count: usize },
    #[error("evidence gives variable {var} value {value}, its cardinality is {cardinality}")]
    EvidenceValue {
        var: usize,
        value: usize,
        cardinality: usize,
    },
    #[error("evidence gives variable {var} two values, {first} and {second}")]
    ConflictingEvidence {
        var: usize,
        first: usize,
        second: usize,
    },
    #[error("the evidence has probability zero: every assignment of the hidden variables has probability zero")]
    ZeroProbability,
    #[error("approximate inference found no assignment of non-zero probability (the evidence may have probability zero)")]
    NoFeasibleAssignmentFound,
    #[error("{what} needs {entries} table entries, more than the limit of {limit}")]
    TooLarge {
        what: &'static str,
        entries: usize,
        limit: usize,
    },
    #[error("factor {factor}, row {row}: the interval bounds admit no distribution (lower sum {lower_sum}, upper sum {upper_sum})")]
    InfeasibleCredalRow {
        factor: usize,
        row: usize,
        lower_sum: f64,
        upper_sum: f64,
    },
    #[error("factor {factor}, entry {entry}: lower bound {lower} exceeds upper bound {upper}")]
    InvertedInterval {
        factor: usize,
        entry: usize,
        lower: f64,
        upper: f64,
    },
    #[error(
        "credal MAP needs exact max-marginals, but the network is too wide for them: its elimination order passes the limits at induced width {width} (limit {limit}, or its cluster table over the size limit)"
    )]
    /// `width`: where the order was given up, a lower bound of its own.
    CredalTooWide { width: usize, limit: usize },
}

/// Normalises log values to probabilities summing to 1 (all -inf: uniform zeros kept).
pub(crate) fn normalise_log(m: &[f64]) -> Vec<f64> {
    let mx = m.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if mx == f64::NEG_INFINITY {
        return vec![0.0; m.len()];
    }
    let e: Vec<f64> = m.iter().map(|&x| (x - mx).exp()).collect();
    let z: f64 = e.iter().sum();
    e.into_iter().map(|x| x / z).collect()
}

/// Most probable explanation of the hidden variables given the evidence.
pub fn solve_map(
    net: &Network,
    evidence: &Evidence,
    opts: &SolveOptions,
) -> Result<MapSolution, InferenceError> {
    let start = Instant::now();
    let p = build_problem(net, evidence)?;
    let mut sol = solve_problem(p, opts)?;
    sol.stats.elapsed = start.elapsed();
    Ok(sol)
}

pub(crate) fn solve_problem(
    p: Problem,
    opts: &SolveOptions,
) -> Result<MapSolution, InferenceError> {
    let start = Instant::now();
    let hidden = p.hidden().count();
    let merged = merge_factors(p);
    if opts.max_marginals {
        let mut sol = solve_simplified(&merged, opts, start)?;
        sol.stats.reduced_hidden_variables = hidden;
        return Ok(sol);
    }
    // Without max-marginals, dominated values can go: same optimum, smaller
    // domains, and most variables of a grounded network fixed.
    let pruned = prune_dominated(&merged);
    let mut sol = solve_simplified(&pruned.problem, opts, start)?;
    sol.assignment = pruned.original_assignment(&sol.assignment);
    sol.stats.removed_values = pruned.removed;
    if sol.method == Method::Exact {
        sol.stats.algorithm = "dominance pruning, then bucket elimination (min-fill), max-product";
    }
    sol.stats.reduced_hidden_variables = pruned.problem.hidden().count();
    sol.stats.hidden_variables = hidden;
    Ok(sol)
}

fn solve_simplified(
    p: &Problem,
    opts: &SolveOptions,
    start: Instant,
) -> Result<MapSolution, InferenceError> {
    // The order is finished only while exact inference may still use it.
    let limit = WidthLimit {
        max_induced_width: match opts.method {
            Method::Exact => usize::MAX,
            Method::Auto | Method::Approx => opts.max_induced_width,
        },
        max_table_entries: opts.max_table_entries,
    };
    let ord = min_fill_order_within(p, Some(limit));
    let mut stats = SolveStats {
        hidden_variables: p.hidden().count(),
        induced_width: ord.induced_width,
        max_cluster_entries: ord.max_cluster_entries,
        order_given_up: !ord.complete,
        ..SolveStats::default()
    };
    let fits = ord.max_cluster_entries <= opts.max_table_entries;
    let exact = match opts.method {
        Method::Exact => {
            if !fits {
                return Err(InferenceError::TooLarge {
                    what: "exact inference (largest cluster)",
                    entries: ord.max_cluster_entries,
                    limit: opts.max_table_entries,
                });
            }
            true
        }
        Method::Approx => false,
        Method::Auto => fits && ord.induced_width <= opts.max_induced_width,
    };
    if exact {
        let r = solve_exact(p, &ord, opts.max_marginals).ok_or(InferenceError::ZeroProbability)?;
        stats.algorithm = "bucket elimination (min-fill), max-product";
        stats.elapsed = start.elapsed();
        Ok(MapSolution {
            assignment: r.assignment,
            log_prob: r.log_prob,
            method: Method::Exact,
            gap: Some(0.0),
            upper_bound: Some(r.log_prob),
            max_marginals: r
                .log_max_marginals
                .iter()
                .map(|m| normalise_log(m))
                .collect(),
            stats,
        })
    } else {
        let r = solve_approx(p, opts.max_iterations, opts.tolerance);
        if r.log_prob == f64::NEG_INFINITY {
            return Err(InferenceError::NoFeasibleAssignmentFound);
        }
        stats.algorithm = "MPLP dual coordinate descent + ICM";
        stats.iterations = r.iterations;
        stats.elapsed = start.elapsed();
        Ok(MapSolution {
            assignment: r.assignment,
            log_prob: r.log_prob,
            method: Method::Approx,
            gap: Some((r.upper_bound - r.log_prob).max(0.0)),
            upper_bound: Some(r.upper_bound),
            max_marginals: if opts.max_marginals {
                r.beliefs
            } else {
                Vec::new()
            },
            stats,
        })
    }
}
