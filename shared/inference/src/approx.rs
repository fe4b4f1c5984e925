//! Approximate MAP with an upper bound: MPLP (Globerson & Jaakkola 2007),
//! block coordinate descent on the dual of the LP relaxation, decoded from
//! the node beliefs and improved by ICM (iterated conditional modes).
//!
//! MPLP is a convergent max-product message passing: every update can only
//! lower the dual objective, which is an upper bound on the MAP log value, so
//! no damping is needed; the run stops when the gap between the dual bound and
//! the best decoded assignment closes, when the dual stops decreasing, or at
//! the iteration limit. Zero potentials are replaced by `-BIG` inside the
//! message passing (the bound stays valid: it only raises values); the reported
//! log probability of the assignment uses the true values.

use crate::problem::{score, strides, Problem};

/// Stand-in for `log 0` inside message passing.
const BIG: f64 = 1e6;

#[derive(Debug, Clone)]
pub(crate) struct ApproxResult {
    pub assignment: Vec<usize>,
    /// True log value of `assignment` (may be -inf if none feasible was found).
    pub log_prob: f64,
    /// Dual upper bound on the MAP log value.
    pub upper_bound: f64,
    /// Normalised beliefs per variable (approximate max-marginals).
    pub beliefs: Vec<Vec<f64>>,
    pub iterations: usize,
}

struct Pot {
    vars: Vec<usize>,
    strides: Vec<usize>,
    vals: Vec<f64>,
    /// Offset of this factor's lambda blocks (one per scope variable).
    lam: Vec<usize>,
}

/// Step `counter`, the values of a factor's `vars` (last fastest), to the
/// next joint assignment, in the order the factor's values are stored.
#[inline]
fn next_assignment(counter: &mut [usize], vars: &[usize], cards: &[usize]) {
    for j in (0..counter.len()).rev() {
        counter[j] += 1;
        if counter[j] < cards[vars[j]] {
            return;
        }
        counter[j] = 0;
    }
}

fn finite(x: f64) -> f64 {
    if x == f64::NEG_INFINITY {
        -BIG
    } else {
        x
    }
}

pub(crate) fn solve_approx(p: &Problem, max_iterations: usize, tolerance: f64) -> ApproxResult {
    let n = p.n();
    let cards = &p.cards;
    // Node potentials (unary factors merged), offsets into flat arrays.
    let mut off = vec![0usize; n + 1];
    for v in 0..n {
        off[v + 1] = off[v] + cards[v];
    }
    let mut theta = vec![0.0; off[n]];
    for v in 0..n {
        if let Some(x) = p.observed[v] {
            // Observed variables do not appear in factors; fix them anyway.
            for k in 0..cards[v] {
                theta[off[v] + k] = if k == x { 0.0 } else { -BIG };
            }
        }
    }
    let mut pots: Vec<Pot> = Vec::new();
    let mut lam_len = 0;
    for f in &p.factors {
        if f.vars.len() == 1 {
            let v = f.vars[0];
            for k in 0..cards[v] {
                theta[off[v] + k] += finite(f.vals[k]);
            }
        } else {
            let mut lam = Vec::with_capacity(f.vars.len());
            for &v in &f.vars {
                lam.push(lam_len);
                lam_len += cards[v];
            }
            pots.push(Pot {
                strides: strides(&f.vars, cards),
                vars: f.vars.clone(),
                vals: f.vals.iter().map(|&x| finite(x)).collect(),
                lam,
            });
        }
    }
    let mut lambda = vec![0.0; lam_len];
    let mut belief = theta.clone();
    // Factors touching each variable: (pot, position in scope).
    let mut touching: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
    for (fi, f) in pots.iter().enumerate() {
        for (j, &v) in f.vars.iter().enumerate() {
            touching[v].push((fi, j));
        }
    }

    let local = |x: &[usize], v: usize, k: usize| -> f64 {
        let mut s = theta[off[v] + k];
        for &(fi, j) in &touching[v] {
            let f = &pots[fi];
            let mut idx = 0;
            for (jj, &u) in f.vars.iter().enumerate() {
                idx += if jj == j { k } else { x[u] } * f.strides[jj];
            }
            s += f.vals[idx];
        }
        s
    };
    let icm = |x: &mut Vec<usize>| {
        for _round in 0..100 {
            let mut changed = false;
            for v in 0..n {
                if p.observed[v].is_some() {
                    continue;
                }
                let cur = x[v];
                let mut best = cur;
                let mut best_s = local(x, v, cur);
                for k in 0..cards[v] {
                    let s = local(x, v, k);
                    if s > best_s + 1e-12 {
                        best = k;
                        best_s = s;
                    }
                }
                if best != cur {
                    x[v] = best;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
    };
    let decode = |belief: &[f64]| -> Vec<usize> {
        (0..n)
            .map(|v| {
                let b = &belief[off[v]..off[v + 1]];
                (0..b.len()).fold(0, |best, k| if b[k] > b[best] { k } else { best })
            })
            .collect()
    };
    let mut best_x: Vec<usize> = decode(&belief);
    icm(&mut best_x);
    let mut best_score = score(p, &best_x);
    let mut bound = f64::INFINITY;
    let mut iterations = 0;
    let mut scratch_lmf = vec![0.0; lam_len];
    let mut m = vec![0.0; lam_len];
    let mut counter = Vec::new();
    for it in 0..max_iterations {
        iterations = it + 1;
        let forward = it % 2 == 0;
        for step in 0..pots.len() {
            let fi = if forward { step } else { pots.len() - 1 - step };
            let f = &pots[fi];
            let k = f.vars.len();
            for (j, &v) in f.vars.iter().enumerate() {
                let l = f.lam[j];
                for x in 0..cards[v] {
                    scratch_lmf[l + x] = belief[off[v] + x] - lambda[l + x];
                    m[l + x] = f64::NEG_INFINITY;
                }
            }
            // One pass over the table: max of (theta_f + incoming) per variable value.
            counter.clear();
            counter.resize(k, 0usize);
            for &val in &f.vals {
                let mut t = val;
                for j in 0..k {
                    t += scratch_lmf[f.lam[j] + counter[j]];
                }
                for j in 0..k {
                    let slot = &mut m[f.lam[j] + counter[j]];
                    if t > *slot {
                        *slot = t;
                    }
                }
                next_assignment(&mut counter, &f.vars, cards);
            }
            let inv = 1.0 / k as f64;
            for (j, &v) in f.vars.iter().enumerate() {
                let l = f.lam[j];
                for x in 0..cards[v] {
                    let share = m[l + x] * inv;
                    lambda[l + x] = share - scratch_lmf[l + x];
                    belief[off[v] + x] = share;
                }
            }
        }
        // Dual objective: node maxima plus reparametrised factor maxima.
        let mut dual = p.constant;
        for v in 0..n {
            dual += belief[off[v]..off[v + 1]]
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max);
        }
        for f in &pots {
            let k = f.vars.len();
            counter.clear();
            counter.resize(k, 0usize);
            let mut mx = f64::NEG_INFINITY;
            for &val in &f.vals {
                let mut t = val;
                for j in 0..k {
                    t -= lambda[f.lam[j] + counter[j]];
                }
                mx = mx.max(t);
                next_assignment(&mut counter, &f.vars, cards);
            }
            dual += mx;
        }
        let previous = bound;
        bound = bound.min(dual);
        let scale = 1.0f64.max(bound.abs());
        let stalled = previous.is_finite() && previous - dual <= tolerance * scale * 1e-3;
        let last = stalled || it + 1 == max_iterations;
        // Decoding + ICM costs about a sweep: do it on early sweeps, every 4th, and the last.
        if it < 8 || it % 4 == 3 || last {
            let mut x = decode(&belief);
            icm(&mut x);
            let s = score(p, &x);
            if s > best_score {
                best_score = s;
                best_x = x;
            }
        }
        if last || bound - best_score.max(-BIG * n as f64) <= tolerance * scale {
            break;
        }
    }
    if bound < best_score {
        // Round-off only: the bound cannot be below a feasible value.
        bound = best_score;
    }
    let beliefs = (0..n)
        .map(|v| {
            let b = &belief[off[v]..off[v + 1]];
            let mx = b.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let e: Vec<f64> = b.iter().map(|&x| (x - mx).exp()).collect();
            let z: f64 = e.iter().sum();
            e.into_iter().map(|x| x / z).collect()
        })
        .collect();
    ApproxResult {
        assignment: best_x,
        log_prob: best_score,
        upper_bound: bound,
        beliefs,
        iterations,
    }
}
