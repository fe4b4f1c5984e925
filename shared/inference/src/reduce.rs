//! Exact simplifications of a [`Problem`] before elimination.
//!
//! - [`merge_factors`]: factors with the same scope are summed into one, and a
//!   factor whose scope is inside another factor's scope is added into it.
//!   Grounded networks have many factors per pair of labels (one per relation
//!   and feature); bucket elimination pays one pass over a cluster table per
//!   factor, so merging them divides the work. Max-marginals are unchanged.
//! - [`prune_dominated`]: dead-end elimination (Goldstein 1994), the dominance
//!   pruning toulbar2 also applies. Value `a` of a variable is removed when
//!   another value `b` scores at least as well against every assignment of the
//!   rest, which a sum over the variable's factors of the worst-case difference
//!   proves. Values removed one at a time keep an optimum in the remaining
//!   space, so the MAP value is exact, but max-marginals of removed values are
//!   lost: only used when they are not asked for. Variables left with one value
//!   are conditioned on it, which cuts the graph (grounded networks often
//!   shrink from tens of hidden variables per clique to a few).

use crate::problem::{strides, LogFactor, Problem};

/// Calls `f(idx)` for every entry of a table over `vars`, visiting the values
/// of each variable listed in `values[v]`, with the index of the entry.
fn for_each_entry(vars: &[usize], st: &[usize], values: &[Vec<usize>], mut f: impl FnMut(usize)) {
    let d = vars.len();
    if d == 0 {
        f(0);
        return;
    }
    if vars.iter().any(|&v| values[v].is_empty()) {
        return;
    }
    let mut counter = vec![0usize; d];
    let mut idx: usize = (0..d).map(|j| values[vars[j]][0] * st[j]).sum();
    loop {
        f(idx);
        let mut j = d;
        loop {
            if j == 0 {
                return;
            }
            j -= 1;
            let vals = &values[vars[j]];
            idx -= vals[counter[j]] * st[j];
            counter[j] += 1;
            if counter[j] < vals.len() {
                idx += vals[counter[j]] * st[j];
                break;
            }
            counter[j] = 0;
            idx += vals[0] * st[j];
        }
    }
}

/// The same factor over its variables in ascending order.
fn sorted_factor(f: LogFactor, cards: &[usize]) -> LogFactor {
    if f.vars.windows(2).all(|w| w[0] < w[1]) {
        return f;
    }
    let mut vars = f.vars.clone();
    vars.sort_unstable();
    let old_st = strides(&f.vars, cards);
    let mut x = vec![0usize; cards.len().max(1)];
    let mut vals = Vec::with_capacity(f.vals.len());
    let d = vars.len();
    let mut counter = vec![0usize; d];
    for _ in 0..f.vals.len() {
        for (j, &v) in vars.iter().enumerate() {
            x[v] = counter[j];
        }
        let idx: usize = f.vars.iter().zip(&old_st).map(|(&v, &s)| x[v] * s).sum();
        vals.push(f.vals[idx]);
        let mut j = d;
        while j > 0 {
            j -= 1;
            counter[j] += 1;
            if counter[j] < cards[vars[j]] {
                break;
            }
            counter[j] = 0;
        }
    }
    LogFactor { vars, vals }
}

/// Adds `small` (scope inside `big`'s) into `big`.
fn add_sub_factor(big: &mut LogFactor, small: &LogFactor, cards: &[usize]) {
    let d = big.vars.len();
    let small_st = strides(&small.vars, cards);
    let mut along = vec![0usize; d];
    for (j, &v) in big.vars.iter().enumerate() {
        if let Some(k) = small.vars.iter().position(|&u| u == v) {
            along[j] = small_st[k];
        }
    }
    let mut counter = vec![0usize; d];
    let mut idx = 0usize;
    for e in big.vals.iter_mut() {
        *e += small.vals[idx];
        let mut j = d;
        while j > 0 {
            j -= 1;
            counter[j] += 1;
            idx += along[j];
            if counter[j] < cards[big.vars[j]] {
                break;
            }
            idx -= along[j] * cards[big.vars[j]];
            counter[j] = 0;
        }
    }
}

/// Sums factors with equal scopes and adds factors into factors whose scope
/// contains theirs (variables of every resulting factor in ascending order).
pub(crate) fn merge_factors(p: Problem) -> Problem {
    let Problem {
        cards,
        observed,
        factors,
        constant,
    } = p;
    let mut sorted: Vec<LogFactor> = factors
        .into_iter()
        .map(|f| sorted_factor(f, &cards))
        .collect();
    // Largest scopes first (a factor is absorbed only into a kept, larger
    // one), equal scopes next to each other.
    sorted.sort_by(|a, b| {
        b.vars
            .len()
            .cmp(&a.vars.len())
            .then_with(|| a.vars.cmp(&b.vars))
    });
    let mut merged: Vec<LogFactor> = Vec::with_capacity(sorted.len());
    for f in sorted {
        match merged.last_mut() {
            Some(last) if last.vars == f.vars => {
                for (a, b) in last.vals.iter_mut().zip(&f.vals) {
                    *a += b;
                }
            }
            _ => merged.push(f),
        }
    }
    let mut kept: Vec<LogFactor> = Vec::with_capacity(merged.len());
    let mut of_var: Vec<Vec<usize>> = vec![Vec::new(); cards.len()];
    for f in merged {
        // Smallest kept superset (fewest entries to walk).
        let host = f.vars.first().and_then(|&v0| {
            of_var[v0]
                .iter()
                .copied()
                .filter(|&k| {
                    kept[k].vars.len() > f.vars.len()
                        && f.vars.iter().all(|v| kept[k].vars.binary_search(v).is_ok())
                })
                .min_by_key(|&k| kept[k].vals.len())
        });
        match host {
            Some(k) => add_sub_factor(&mut kept[k], &f, &cards),
            None => {
                for &v in &f.vars {
                    of_var[v].push(kept.len());
                }
                kept.push(f);
            }
        }
    }
    Problem {
        cards,
        observed,
        factors: kept,
        constant,
    }
}

/// A problem over the values dead-end elimination kept.
#[derive(Debug, Clone)]
pub(crate) struct Pruned {
    /// Same variables; `cards[v]` = values kept; a variable with one value
    /// left (or observed) is observed at 0 and appears in no factor.
    pub problem: Problem,
    /// Per variable, the original value of each kept value.
    pub values: Vec<Vec<usize>>,
    /// Values removed by dominance or because they were infeasible.
    pub removed: usize,
}

impl Pruned {
    /// An assignment of the pruned problem in original values.
    pub fn original_assignment(&self, x: &[usize]) -> Vec<usize> {
        x.iter()
            .zip(&self.values)
            .map(|(&k, vals)| vals[k])
            .collect()
    }
}

/// Dead-end elimination on a merged problem.
pub(crate) fn prune_dominated(p: &Problem) -> Pruned {
    let n = p.n();
    let cards = &p.cards;
    let mut values: Vec<Vec<usize>> = (0..n)
        .map(|v| match p.observed[v] {
            Some(x) => vec![x],
            None => (0..cards[v]).collect(),
        })
        .collect();
    let mut of_var: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (i, f) in p.factors.iter().enumerate() {
        for &v in &f.vars {
            of_var[v].push(i);
        }
    }
    let st: Vec<Vec<usize>> = p.factors.iter().map(|f| strides(&f.vars, cards)).collect();
    let mut queued: Vec<bool> = p.observed.iter().map(|o| o.is_none()).collect();
    let mut queue: std::collections::VecDeque<usize> = (0..n).filter(|&v| queued[v]).collect();
    let mut removed = 0;
    // Scratch: the scope of a factor without the checked variable.
    let mut rest: Vec<usize> = Vec::new();
    let mut rest_st: Vec<usize> = Vec::new();
    while let Some(v) = queue.pop_front() {
        queued[v] = false;
        let mut changed = false;
        let mut k = 0;
        while k < values[v].len() && values[v].len() > 1 {
            let a = values[v][k];
            // Worst case over the rest of `b - a`, summed over v's factors; a
            // is dominated if it is >= 0 for some b, infeasible if some factor
            // is -inf at a for every kept value of the rest.
            let mut infeasible = false;
            let mut dominated = false;
            for &b in values[v].iter().filter(|&&b| b != a) {
                let mut gain = 0.0;
                for &fi in &of_var[v] {
                    let f = &p.factors[fi];
                    rest.clear();
                    rest_st.clear();
                    let mut sv = 0;
                    for (j, &u) in f.vars.iter().enumerate() {
                        if u == v {
                            sv = st[fi][j];
                        } else {
                            rest.push(u);
                            rest_st.push(st[fi][j]);
                        }
                    }
                    let mut worst = f64::INFINITY;
                    for_each_entry(&rest, &rest_st, &values, |idx| {
                        let fa = f.vals[idx + a * sv];
                        if fa != f64::NEG_INFINITY {
                            let d = f.vals[idx + b * sv] - fa;
                            if d < worst {
                                worst = d;
                            }
                        }
                    });
                    if worst == f64::INFINITY {
                        infeasible = true;
                        break;
                    }
                    gain += worst;
                    if gain == f64::NEG_INFINITY {
                        break;
                    }
                }
                if infeasible || gain >= 0.0 {
                    dominated = !infeasible;
                    break;
                }
            }
            if infeasible || dominated {
                values[v].remove(k);
                removed += 1;
                changed = true;
            } else {
                k += 1;
            }
        }
        if changed {
            for &fi in &of_var[v] {
                for &u in &p.factors[fi].vars {
                    if u != v && !queued[u] && values[u].len() > 1 {
                        queued[u] = true;
                        queue.push_back(u);
                    }
                }
            }
        }
    }
    // A variable whose last value is infeasible makes the restricted problem's
    // constant -inf, which the solvers report as probability zero.
    Pruned {
        problem: restrict(p, &values),
        values,
        removed,
    }
}

/// The problem over the kept values: tables cut down, single-valued variables
/// conditioned on, factors merged again.
fn restrict(p: &Problem, values: &[Vec<usize>]) -> Problem {
    let n = p.n();
    let cards: Vec<usize> = values.iter().map(|v| v.len()).collect();
    let observed: Vec<Option<usize>> = (0..n)
        .map(|v| if cards[v] == 1 { Some(0) } else { None })
        .collect();
    let mut constant = p.constant;
    let mut factors = Vec::with_capacity(p.factors.len());
    for f in &p.factors {
        let st = strides(&f.vars, &p.cards);
        let (vars, vst): (Vec<usize>, Vec<usize>) = f
            .vars
            .iter()
            .zip(&st)
            .filter(|(&v, _)| cards[v] > 1)
            .map(|(&v, &s)| (v, s))
            .unzip();
        let base: usize = f
            .vars
            .iter()
            .zip(&st)
            .filter(|(&v, _)| cards[v] == 1)
            .map(|(&v, &s)| values[v][0] * s)
            .sum();
        let mut vals = Vec::with_capacity(vars.iter().map(|&v| cards[v]).product());
        for_each_entry(&vars, &vst, values, |idx| vals.push(f.vals[base + idx]));
        if vars.is_empty() {
            constant += vals[0];
        } else {
            factors.push(LogFactor { vars, vals });
        }
    }
    merge_factors(Problem {
        cards,
        observed,
        factors,
        constant,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Index of a full assignment of `vars` (values `x` indexed by variable).
    fn index_of(vars: &[usize], cards: &[usize], x: &[usize]) -> usize {
        vars.iter().fold(0, |acc, &v| acc * cards[v] + x[v])
    }

    fn value(p: &Problem, x: &[usize]) -> f64 {
        p.constant
            + p.factors
                .iter()
                .map(|f| f.vals[index_of(&f.vars, &p.cards, x)])
                .sum::<f64>()
    }

    fn problem() -> Problem {
        // x0 (2 values), x1 (3 values), x2 (2 values, observed).
        Problem {
            cards: vec![2, 3, 2],
            observed: vec![None, None, Some(1)],
            factors: vec![
                LogFactor {
                    vars: vec![1, 0],
                    vals: vec![0.1, -0.5, 0.3, 0.2, f64::NEG_INFINITY, -1.0],
                },
                LogFactor {
                    vars: vec![0, 1],
                    vals: vec![0.5, 0.0, -0.2, 0.7, 0.1, 0.0],
                },
                LogFactor {
                    vars: vec![1],
                    vals: vec![-0.3, 0.0, 0.4],
                },
            ],
            constant: 0.25,
        }
    }

    #[test]
    fn merging_keeps_every_value() {
        let p = problem();
        let m = merge_factors(p.clone());
        assert_eq!(m.factors.len(), 1);
        assert_eq!(m.factors[0].vars, vec![0, 1]);
        for a in 0..2 {
            for b in 0..3 {
                let x = [a, b, 1];
                let (want, got) = (value(&p, &x), value(&m, &x));
                assert!(want == got || (want - got).abs() < 1e-12, "{x:?}");
            }
        }
    }

    #[test]
    fn pruning_keeps_the_optimum() {
        let p = merge_factors(problem());
        let pr = prune_dominated(&p);
        let best = |q: &Problem, vals: Option<&Pruned>| {
            let mut best = f64::NEG_INFINITY;
            for a in 0..q.cards[0] {
                for b in 0..q.cards[1] {
                    let x = [a, b, 0];
                    let x = match vals {
                        Some(_) => x.to_vec(),
                        None => vec![a, b, 1],
                    };
                    best = best.max(value(q, &x));
                }
            }
            best
        };
        assert!(pr.removed > 0);
        assert!((best(&p, None) - best(&pr.problem, Some(&pr))).abs() < 1e-12);
    }
}
