//! Credal MAP: which values of each variable can be the MAP label for some
//! distribution of the credal set, and one chosen value.
//!
//! Setting: a credal network with *separately specified* interval CPTs (each
//! conditional distribution, one row of a CPT, ranges independently over
//! `{p : lower <= p <= upper, sum p = 1}`), strong extension. For variable `v`
//! and value `k` let `M_k(P) = max { P(x, e) : x_v = k }` be the max-marginal
//! under one joint distribution `P` of the set.
//!
//! * Exact upper bound `U_k = max_P M_k(P)`: for a fixed `x`, `P(x, e)` uses one
//!   entry of one row per CPT, and different rows are independent, so its
//!   maximum is the product of the *reachable* upper bounds
//!   `min(u_j, 1 - sum_{i != j} l_i)`; `U_k` is the exact max-marginal of the
//!   point network of reachable uppers.
//! * Lower bound `L_k <= min_P M_k(P)`: `min_P max_x >= max_x min_P`, and
//!   `min_P P(x, e)` is the product of reachable lowers
//!   `max(l_j, 1 - sum_{i != j} u_i)`; `L_k` is the exact max-marginal of the
//!   point network of reachable lowers.
//! * Interval dominance: `b` is dominated when some `a` has `L_a > U_b`; then
//!   `M_a(P) > M_b(P)` for every `P`. Because `L` is a lower bound, this is an
//!   **outer approximation** of interval dominance (and so of maximality): the
//!   undominated sets may be larger than the exact ones, never smaller; every
//!   value that is the max-marginal winner for some `P` is kept.
//! * Flip dominance, for the values interval dominance keeps: `b` is also
//!   dominated by `a` when `M_b(P) > 0` for every `P` (`L_b > 0`) and, for
//!   every `P` and every `x` with `x_v = b`, changing `x_v` to `a` multiplies
//!   `P(x, e)` by more than 1. Only the factors containing `v` change; for each
//!   of them the smallest ratio over the credal set is taken per configuration
//!   of its other variables (`v` a parent: the two entries lie in different,
//!   independent rows, reachable lower over reachable upper; `v` the child:
//!   both lie in one row, the minimum of `p_a / p_b` over the row polytope is
//!   at one of its vertices, which are enumerated), and the per-factor minima
//!   are added in log space (a lower bound on the joint minimum). Then
//!   `M_a(P) >= P(x*[v=a], e) > P(x*, e) = M_b(P)` for every `P`: a sufficient
//!   condition for domination under maximality, so the sets remain an outer
//!   approximation of the maximality sets, now tighter than interval dominance.
//! * Chosen value: the precise MAP at the centre of the credal set, each row
//!   taken as `l + t (u - l)` with the `t` in [0, 1] that makes it sum to one
//!   (the midpoint when midpoints already sum to one). That distribution is in
//!   the set, so its MAP value is never dominated and is always undominated.
//!
//! Markov networks with interval tables: entries are independent, reachable
//! bounds are the bounds themselves, the centre is the midpoint.

use std::time::Instant;

use crate::exact::{min_fill_order_within, solve_exact, WidthLimit};
use crate::network::{Evidence, Network, NetworkKind, Table};
use crate::problem::{build_problem_with, check_evidence, strides};
use crate::solve::{solve_problem, InferenceError, MapSolution, Method, SolveOptions};

#[derive(Debug, Clone)]
pub struct CredalMapSolution {
    /// Per variable, the values not interval-dominated (ascending); a single
    /// value for observed variables.
    pub undominated: Vec<Vec<usize>>,
    /// `undominated[v].len() > 1`: *not certified determinate* by the outer
    /// bound. This does not show the variable indeterminate (see
    /// [`possible_values`] for that).
    pub indeterminate: Vec<bool>,
    /// The chosen assignment: precise MAP at the centre of the credal set.
    pub chosen: Vec<usize>,
    /// The full precise solution at the centre (max-marginals included).
    pub centre: MapSolution,
    /// Exact `max_P` of each log max-marginal (natural log, unnormalised).
    pub upper_log_max_marginals: Vec<Vec<f64>>,
    /// A lower bound on `min_P` of each log max-marginal.
    pub lower_log_max_marginals: Vec<Vec<f64>>,
    pub elapsed: std::time::Duration,
}

/// Reachable lower, reachable upper and centre tables of one factor.
struct Extremes {
    lower: Vec<Vec<f64>>,
    upper: Vec<Vec<f64>>,
    centre: Vec<Vec<f64>>,
}

fn extremes(net: &Network) -> Result<Extremes, InferenceError> {
    let mut ex = Extremes {
        lower: Vec::new(),
        upper: Vec::new(),
        centre: Vec::new(),
    };
    for (fi, f) in net.factors.iter().enumerate() {
        let (lo, up) = match &f.table {
            Table::Point(v) => {
                ex.lower.push(v.clone());
                ex.upper.push(v.clone());
                ex.centre.push(v.clone());
                continue;
            }
            Table::Interval { lower, upper } => (lower, upper),
        };
        for (e, (&l, &u)) in lo.iter().zip(up).enumerate() {
            if l > u {
                return Err(InferenceError::InvertedInterval {
                    factor: fi,
                    entry: e,
                    lower: l,
                    upper: u,
                });
            }
        }
        if net.kind == NetworkKind::Markov {
            ex.lower.push(lo.clone());
            ex.upper.push(up.clone());
            ex.centre
                .push(lo.iter().zip(up).map(|(l, u)| 0.5 * (l + u)).collect());
            continue;
        }
        let c = net.variables[*f.scope.last().expect("CPTs have a child")].cardinality;
        let mut rl = Vec::with_capacity(lo.len());
        let mut ru = Vec::with_capacity(lo.len());
        let mut rc = Vec::with_capacity(lo.len());
        for (row, (l, u)) in lo.chunks_exact(c).zip(up.chunks_exact(c)).enumerate() {
            let sl: f64 = l.iter().sum();
            let su: f64 = u.iter().sum();
            if sl > 1.0 + 1e-9 || su < 1.0 - 1e-9 {
                return Err(InferenceError::InfeasibleCredalRow {
                    factor: fi,
                    row,
                    lower_sum: sl,
                    upper_sum: su,
                });
            }
            for j in 0..c {
                rl.push(l[j].max(1.0 - (su - u[j])).clamp(0.0, 1.0));
                ru.push(u[j].min(1.0 - (sl - l[j])).clamp(0.0, 1.0));
            }
            let width = su - sl;
            let t = if width > 0.0 {
                ((1.0 - sl) / width).clamp(0.0, 1.0)
            } else {
                0.0
            };
            for j in 0..c {
                rc.push(l[j] + t * (u[j] - l[j]));
            }
        }
        ex.lower.push(rl);
        ex.upper.push(ru);
        ex.centre.push(rc);
    }
    Ok(ex)
}

/// Credal MAP of an interval (or point) network; see the module docs for
/// the algorithm. Needs exact inference: fails if the min-fill induced width
/// exceeds `opts.max_induced_width` or a cluster exceeds `opts.max_table_entries`.
pub fn solve_credal_map(
    net: &Network,
    evidence: &Evidence,
    opts: &SolveOptions,
) -> Result<CredalMapSolution, InferenceError> {
    let start = Instant::now();
    net.validate().map_err(InferenceError::InvalidNetwork)?;
    let observed = check_evidence(net, evidence)?;
    let ex = extremes(net)?;
    let upper = build_problem_with(net, observed.clone(), |i| ex.upper[i].as_slice());
    let lower = build_problem_with(net, observed.clone(), |i| ex.lower[i].as_slice());
    let centre = build_problem_with(net, observed.clone(), |i| ex.centre[i].as_slice());
    let ord = min_fill_order_within(
        &upper,
        Some(WidthLimit {
            max_induced_width: opts.max_induced_width,
            max_table_entries: opts.max_table_entries,
        }),
    );
    if !ord.complete {
        return Err(InferenceError::CredalTooWide {
            width: ord.induced_width,
            limit: opts.max_induced_width,
        });
    }
    let up = solve_exact(&upper, &ord, true).ok_or(InferenceError::ZeroProbability)?;
    let n = net.variables.len();
    let lower_mm = match solve_exact(&lower, &ord, true) {
        Some(r) => r.log_max_marginals,
        // Some distribution gives the evidence probability zero: no lower bound.
        None => net
            .variables
            .iter()
            .map(|v| vec![f64::NEG_INFINITY; v.cardinality])
            .collect(),
    };
    let centre_opts = SolveOptions {
        method: Method::Exact,
        max_marginals: true,
        ..opts.clone()
    };
    let centre_sol = solve_problem(centre, &centre_opts)?;
    let mut undominated = Vec::with_capacity(n);
    for v in 0..n {
        if let Some(x) = observed[v] {
            undominated.push(vec![x]);
            continue;
        }
        let u = &up.log_max_marginals[v];
        let l = &lower_mm[v];
        let best_lower = l.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let keep: Vec<usize> = (0..u.len())
            .filter(|&b| {
                !(best_lower > u[b]
                    && best_lower - u[b] > 1e-10 * (1.0 + u[b].abs().min(best_lower.abs())))
            })
            .collect();
        undominated.push(keep);
    }
    // Flip dominance (see module docs), for the values interval dominance kept.
    let cards: Vec<usize> = net.variables.iter().map(|v| v.cardinality).collect();
    for v in 0..n {
        if observed[v].is_some() || undominated[v].len() < 2 {
            continue;
        }
        let keep: Vec<usize> = undominated[v]
            .iter()
            .copied()
            .filter(|&b| {
                lower_mm[v][b] == f64::NEG_INFINITY
                    || !(0..cards[v])
                        .any(|a| a != b && flip_margin(net, &ex, &observed, &cards, v, a, b) > 1e-9)
            })
            .collect();
        undominated[v] = keep;
    }
    let indeterminate = undominated.iter().map(|s| s.len() > 1).collect();
    Ok(CredalMapSolution {
        undominated,
        indeterminate,
        chosen: centre_sol.assignment.clone(),
        centre: centre_sol,
        upper_log_max_marginals: up.log_max_marginals,
        lower_log_max_marginals: lower_mm,
        elapsed: start.elapsed(),
    })
}

/// Inner approximation of the credal MAP sets of the `query` variables:
/// per variable the chosen value, plus every other undominated value `b`
/// that is the MAP value under a distribution of the credal set built to
/// favour it. That distribution takes the centre everywhere except in the
/// factors containing `v`, where each row is moved to the vertex of its
/// polytope that best favours `b` over the chosen `a` at the chosen
/// assignment (rows with `v = b` raise, rows with `v = a` lower the
/// probability of the chosen value of the row's child; in `v`'s own CPT the
/// ratio `p_b / p_a` is maximised). A value in the returned set is the MAP
/// value for some distribution of the set, so a variable with two or more is
/// *certainly* indeterminate; the exact sets lie between these and
/// `undominated` (the outer approximation). One exact MAP solve per tested
/// value.
pub fn possible_values(
    net: &Network,
    evidence: &Evidence,
    sol: &CredalMapSolution,
    query: &[usize],
    opts: &SolveOptions,
) -> Result<Vec<Vec<usize>>, InferenceError> {
    let observed = check_evidence(net, evidence)?;
    let ex = extremes(net)?;
    let cards: Vec<usize> = net.variables.iter().map(|v| v.cardinality).collect();
    let solve_opts = SolveOptions {
        max_marginals: false,
        ..opts.clone()
    };
    let mut out = Vec::with_capacity(query.len());
    for &v in query {
        let a = sol.chosen[v];
        let mut possible = vec![a];
        if observed[v].is_none() {
            for &b in sol.undominated[v].iter().filter(|&&b| b != a) {
                let tables = favouring_tables(net, &ex, &cards, &sol.chosen, v, a, b);
                let p = build_problem_with(net, observed.clone(), |i| tables[i].as_slice());
                let s = solve_problem(p, &solve_opts)?;
                if s.assignment[v] == b {
                    possible.push(b);
                }
            }
        }
        possible.sort_unstable();
        out.push(possible);
    }
    Ok(out)
}

/// The tables of the distribution [`possible_values`] tries for `v = b`.
fn favouring_tables(
    net: &Network,
    ex: &Extremes,
    cards: &[usize],
    chosen: &[usize],
    v: usize,
    a: usize,
    b: usize,
) -> Vec<Vec<f64>> {
    let mut tables = ex.centre.clone();
    for (fi, f) in net.factors.iter().enumerate() {
        let Some(pv) = f.scope.iter().position(|&u| u == v) else {
            continue;
        };
        if matches!(f.table, Table::Point(_)) {
            continue;
        }
        let st = strides(&f.scope, cards);
        let value_of_v = |idx: usize| (idx / st[pv]) % cards[v];
        let t = &mut tables[fi];
        if net.kind == NetworkKind::Markov {
            for (idx, e) in t.iter_mut().enumerate() {
                match value_of_v(idx) {
                    x if x == b => *e = ex.upper[fi][idx],
                    x if x == a => *e = ex.lower[fi][idx],
                    _ => {}
                }
            }
            continue;
        }
        let child = *f.scope.last().expect("CPTs have a child");
        let c = cards[child];
        for start in (0..t.len()).step_by(c) {
            let verts = row_vertices(
                &ex.lower[fi][start..start + c],
                &ex.upper[fi][start..start + c],
            );
            let score: Box<dyn Fn(&[f64]) -> f64> = if child == v {
                Box::new(|p: &[f64]| log_ratio(p[b], p[a]))
            } else {
                let target = chosen[child];
                match value_of_v(start) {
                    x if x == b => Box::new(move |p: &[f64]| p[target]),
                    x if x == a => Box::new(move |p: &[f64]| -p[target]),
                    _ => continue,
                }
            };
            if let Some(best) = verts.iter().max_by(|p, q| score(p).total_cmp(&score(q))) {
                t[start..start + c].copy_from_slice(best);
            }
        }
    }
    tables
}

/// Vertices of `{p : l <= p <= u, sum p = 1}`: all but one coordinate at a bound.
fn row_vertices(l: &[f64], u: &[f64]) -> Vec<Vec<f64>> {
    let k = l.len();
    let mut out: Vec<Vec<f64>> = Vec::new();
    for free in 0..k {
        for mask in 0..(1u64 << (k - 1).min(20)) {
            let mut p = vec![0.0; k];
            let mut bit = 0;
            let mut sum = 0.0;
            for j in 0..k {
                if j != free {
                    p[j] = if mask >> bit & 1 == 1 { u[j] } else { l[j] };
                    bit += 1;
                    sum += p[j];
                }
            }
            p[free] = 1.0 - sum;
            if p[free] >= l[free] - 1e-12 && p[free] <= u[free] + 1e-12 {
                p[free] = p[free].clamp(0.0, 1.0);
                out.push(p);
            }
        }
    }
    out
}

/// `ln(num / den)` with `den = 0` meaning "this configuration never has
/// positive probability" (`+inf`: it constrains nothing).
fn log_ratio(num: f64, den: f64) -> f64 {
    if den <= 0.0 {
        f64::INFINITY
    } else {
        num.ln() - den.ln()
    }
}

/// Lower bound over the credal set and over the other variables of
/// `ln P(x[v=a], e) - ln P(x[v=b], e)`: the sum over factors containing `v`
/// of each factor's smallest log ratio.
fn flip_margin(
    net: &Network,
    ex: &Extremes,
    observed: &[Option<usize>],
    cards: &[usize],
    v: usize,
    a: usize,
    b: usize,
) -> f64 {
    let mut total = 0.0;
    for (fi, f) in net.factors.iter().enumerate() {
        let Some(pv) = f.scope.iter().position(|&u| u == v) else {
            continue;
        };
        let st = strides(&f.scope, cards);
        let mut base = 0;
        let mut others = Vec::new();
        for (j, &u) in f.scope.iter().enumerate() {
            match observed[u] {
                Some(x) => base += x * st[j],
                None if j != pv => others.push(j),
                None => {}
            }
        }
        let child_is_v = pv + 1 == f.scope.len() && net.kind == NetworkKind::Bayes;
        let mut counter = vec![0usize; others.len()];
        let mut idx = base;
        let mut min_lr = f64::INFINITY;
        loop {
            let ia = idx + a * st[pv];
            let ib = idx + b * st[pv];
            let lr = match &f.table {
                Table::Point(t) => log_ratio(t[ia], t[ib]),
                Table::Interval { .. } if !child_is_v => {
                    log_ratio(ex.lower[fi][ia], ex.upper[fi][ib])
                }
                Table::Interval { .. } => {
                    let c = cards[v];
                    let start = idx; // child stride is 1: the row starts at v = 0
                    let verts = row_vertices(
                        &ex.lower[fi][start..start + c],
                        &ex.upper[fi][start..start + c],
                    );
                    verts
                        .iter()
                        .map(|p| log_ratio(p[a], p[b]))
                        .fold(f64::INFINITY, f64::min)
                }
            };
            min_lr = min_lr.min(lr);
            let mut j = others.len();
            let mut done = true;
            while j > 0 {
                j -= 1;
                let d = others[j];
                counter[j] += 1;
                idx += st[d];
                if counter[j] < cards[f.scope[d]] {
                    done = false;
                    break;
                }
                idx -= st[d] * cards[f.scope[d]];
                counter[j] = 0;
            }
            if done {
                break;
            }
        }
        if min_lr == f64::NEG_INFINITY {
            return f64::NEG_INFINITY;
        }
        total += min_lr;
    }
    total
}
