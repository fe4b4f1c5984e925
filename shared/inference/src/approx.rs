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

/// MPLP's changing state: the messages (`lambda`, one block per factor and
/// scope variable) and each variable's belief, its potential plus the
/// messages of every factor that touches it.
struct Mplp {
    lambda: Vec<f64>,
    belief: Vec<f64>,
    constant: f64,
    scratch: Vec<f64>,
    m: Vec<f64>,
    counter: Vec<usize>,
}

impl Mplp {
    fn new(theta: Vec<f64>, lam_len: usize, constant: f64) -> Mplp {
        Mplp {
            lambda: vec![0.0; lam_len],
            belief: theta,
            constant,
            scratch: vec![0.0; lam_len],
            m: vec![0.0; lam_len],
            counter: Vec::new(),
        }
    }

    /// One sweep of star updates over every factor, in order or reversed.
    fn sweep(&mut self, pots: &[Pot], off: &[usize], cards: &[usize], forward: bool) {
        let (lambda, belief, scratch_lmf, m) = (
            &mut self.lambda,
            &mut self.belief,
            &mut self.scratch,
            &mut self.m,
        );
        let counter = &mut self.counter;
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
            // One pass over the table: max of (theta_f + incoming) per
            // variable value, each entry summed in scope order.
            if k == 2 {
                // Two variables: the same sums, with no counter to step.
                let (l0, l1) = (f.lam[0], f.lam[1]);
                let (c0, c1) = (cards[f.vars[0]], cards[f.vars[1]]);
                // A factor's blocks follow each other: the second's
                // maxima lie after the first's.
                let (first, second) = m.split_at_mut(l1);
                let (m0, m1) = (&mut first[l0..l0 + c0], &mut second[..c1]);
                let s1 = &scratch_lmf[l1..l1 + c1];
                for ((row, &s0), best0) in f
                    .vals
                    .chunks_exact(c1)
                    .zip(&scratch_lmf[l0..l0 + c0])
                    .zip(m0)
                {
                    for ((&val, &s1b), best1) in row.iter().zip(s1).zip(m1.iter_mut()) {
                        let t = val + s0 + s1b;
                        if t > *best0 {
                            *best0 = t;
                        }
                        if t > *best1 {
                            *best1 = t;
                        }
                    }
                }
            } else {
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
                    next_assignment(counter, &f.vars, cards);
                }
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
    }

    /// The dual objective after a sweep: the node maxima. The factors' own
    /// terms, the maxima of their reparametrised tables, are all zero: right
    /// after a factor's star update its table minus its new messages is
    /// `t(x) - mean_j m_j(x_j)`, at most 0 since every `m_j(x_j) >= t(x)`,
    /// and 0 where `t` is largest; and its messages do not change until its
    /// next update. (A pass over every table per sweep, saved.)
    fn dual(&self, off: &[usize]) -> f64 {
        let mut dual = self.constant;
        for v in 0..off.len() - 1 {
            dual += self.belief[off[v]..off[v + 1]]
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max);
        }
        dual
    }

    /// The dual objective with every factor's term summed from its table.
    #[cfg(test)]
    fn dual_from_tables(&mut self, pots: &[Pot], off: &[usize], cards: &[usize]) -> f64 {
        let mut dual = self.dual(off);
        for f in pots {
            let k = f.vars.len();
            self.counter.clear();
            self.counter.resize(k, 0usize);
            let mut mx = f64::NEG_INFINITY;
            for &val in &f.vals {
                let mut t = val;
                for j in 0..k {
                    t -= self.lambda[f.lam[j] + self.counter[j]];
                }
                mx = mx.max(t);
                next_assignment(&mut self.counter, &f.vars, cards);
            }
            dual += mx;
        }
        dual
    }
}

/// The problem as MPLP takes it: node potentials (unary factors merged),
/// the offset of each variable's block in them, the larger factors, and the
/// length of the message array.
struct Potentials {
    theta: Vec<f64>,
    off: Vec<usize>,
    pots: Vec<Pot>,
    lam_len: usize,
}

fn potentials(p: &Problem) -> Potentials {
    let n = p.n();
    let cards = &p.cards;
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
    Potentials {
        theta,
        off,
        pots,
        lam_len,
    }
}

pub(crate) fn solve_approx(p: &Problem, max_iterations: usize, tolerance: f64) -> ApproxResult {
    let n = p.n();
    let cards = &p.cards;
    let Potentials {
        theta,
        off,
        pots,
        lam_len,
    } = potentials(p);
    let mut state = Mplp::new(theta.clone(), lam_len, p.constant);
    // Factors touching each variable: (pot, position in scope).
    let mut touching: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
    for (fi, f) in pots.iter().enumerate() {
        for (j, &v) in f.vars.iter().enumerate() {
            touching[v].push((fi, j));
        }
    }

    // The local score of every value of `v`, the others held at `x`: its
    // potential, then each touching factor's entry in `touching`'s order.
    let local = |x: &[usize], v: usize, out: &mut [f64]| {
        out.copy_from_slice(&theta[off[v]..off[v + 1]]);
        for &(fi, j) in &touching[v] {
            let f = &pots[fi];
            let mut base = 0;
            for (jj, &u) in f.vars.iter().enumerate() {
                if jj != j {
                    base += x[u] * f.strides[jj];
                }
            }
            let step = f.strides[j];
            for (k, o) in out.iter_mut().enumerate() {
                *o += f.vals[base + k * step];
            }
        }
    };
    let widest = cards.iter().copied().max().unwrap_or(0);
    // The variables that share a factor with each one: its local scores
    // change only when one of them does.
    let mut neighbours: Vec<Vec<usize>> = vec![Vec::new(); n];
    for f in &pots {
        for &v in &f.vars {
            neighbours[v].extend(f.vars.iter().copied().filter(|&u| u != v));
        }
    }
    for list in &mut neighbours {
        list.sort_unstable();
        list.dedup();
    }
    let icm = |x: &mut Vec<usize>| {
        let mut scores = vec![0.0; widest];
        // A variable none of whose neighbours changed since it was last
        // looked at would score as then, and keep its value: it is skipped,
        // which changes nothing of the rounds' outcome.
        let mut stale = vec![true; n];
        for _round in 0..100 {
            let mut changed = false;
            for v in 0..n {
                if p.observed[v].is_some() || !stale[v] {
                    continue;
                }
                stale[v] = false;
                let cur = x[v];
                let s = &mut scores[..cards[v]];
                local(x, v, s);
                let mut best = cur;
                let mut best_s = s[cur];
                for (k, &sk) in s.iter().enumerate() {
                    if sk > best_s + 1e-12 {
                        best = k;
                        best_s = sk;
                    }
                }
                if best != cur {
                    x[v] = best;
                    changed = true;
                    for &u in &neighbours[v] {
                        stale[u] = true;
                    }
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
    let mut best_x: Vec<usize> = decode(&state.belief);
    // ICM is deterministic: a decoding it has already improved would give
    // the same assignment again, so it is not improved twice.
    let mut last_decoded = best_x.clone();
    icm(&mut best_x);
    let mut best_score = score(p, &best_x);
    let mut bound = f64::INFINITY;
    let mut iterations = 0;
    for it in 0..max_iterations {
        iterations = it + 1;
        state.sweep(&pots, &off, cards, it % 2 == 0);
        let dual = state.dual(&off);
        let previous = bound;
        bound = bound.min(dual);
        let scale = 1.0f64.max(bound.abs());
        let stalled = previous.is_finite() && previous - dual <= tolerance * scale * 1e-3;
        let last = stalled || it + 1 == max_iterations;
        // Decoding + ICM costs about a sweep: do it on early sweeps, every 4th, and the last.
        if it < 8 || it % 4 == 3 || last {
            let mut x = decode(&state.belief);
            if x != last_decoded {
                last_decoded.clone_from(&x);
                icm(&mut x);
                let s = score(p, &x);
                if s > best_score {
                    best_score = s;
                    best_x = x;
                }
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
            let b = &state.belief[off[v]..off[v + 1]];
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testnets::{random_evidence, random_markov, SplitMix64};

    /// After every sweep, the dual objective from the node maxima alone is
    /// the one summed with every factor's reparametrised maximum: those
    /// terms are zero, up to round-off.
    #[test]
    fn after_a_sweep_every_factor_term_of_the_dual_is_zero() {
        let mut rng = SplitMix64::new(31);
        for case in 0..200 {
            let n = 2 + rng.below(30);
            let m = n + rng.below(3 * n);
            let net = random_markov(&mut rng, n, m, 4, 4, case % 3 == 0);
            let ev = random_evidence(&mut rng, &net, 0.2);
            let p = crate::problem::build_problem(&net, &ev).expect("valid");
            let pp = potentials(&p);
            let mut state = Mplp::new(pp.theta.clone(), pp.lam_len, p.constant);
            for it in 0..12 {
                state.sweep(&pp.pots, &pp.off, &p.cards, it % 2 == 0);
                let fast = state.dual(&pp.off);
                let full = state.dual_from_tables(&pp.pots, &pp.off, &p.cards);
                let scale = 1.0f64.max(full.abs());
                assert!(
                    fast == full || (fast - full).abs() <= 1e-9 * scale,
                    "case {case}, sweep {it}: {fast} against {full}"
                );
            }
        }
    }
}
