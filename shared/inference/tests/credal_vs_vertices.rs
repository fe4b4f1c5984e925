//! Credal MAP against exhaustive search over the extreme points of small
//! credal networks.

use inference::brute::brute_force_map;
use inference::credal::{possible_values, solve_credal_map};
use inference::testnets::{random_bayes, random_evidence, SplitMix64};
use inference::{Evidence, InferenceError, Network, SolveOptions, Table};

/// Vertices of `{p : l <= p <= u, sum p = 1}`: all but one coordinate at a bound.
fn row_vertices(l: &[f64], u: &[f64]) -> Vec<Vec<f64>> {
    let k = l.len();
    let mut out: Vec<Vec<f64>> = Vec::new();
    for free in 0..k {
        for mask in 0..(1u32 << (k - 1)) {
            let mut p = vec![0.0; k];
            let mut bit = 0;
            let mut s = 0.0;
            for j in 0..k {
                if j == free {
                    continue;
                }
                p[j] = if mask >> bit & 1 == 1 { u[j] } else { l[j] };
                bit += 1;
                s += p[j];
            }
            p[free] = 1.0 - s;
            if p[free] >= l[free] - 1e-12 && p[free] <= u[free] + 1e-12 {
                p[free] = p[free].clamp(0.0, 1.0);
                if !out
                    .iter()
                    .any(|q| q.iter().zip(&p).all(|(a, b)| (a - b).abs() < 1e-12))
                {
                    out.push(p);
                }
            }
        }
    }
    out
}

/// Turns a random point Bayes network into an interval one around its CPTs.
fn widen(rng: &mut SplitMix64, net: &Network, eps: f64) -> Network {
    let mut c = net.clone();
    for f in c.factors.iter_mut() {
        let Table::Point(v) = &f.table else {
            unreachable!()
        };
        let lower = v
            .iter()
            .map(|&p| {
                if rng.unit() < 0.3 {
                    p
                } else {
                    (p - eps * rng.unit()).max(0.0)
                }
            })
            .collect();
        let upper = v
            .iter()
            .map(|&p| {
                if rng.unit() < 0.3 {
                    p
                } else {
                    (p + eps * rng.unit()).min(1.0)
                }
            })
            .collect();
        f.table = Table::Interval { lower, upper };
    }
    c
}

struct Rows {
    /// (factor, row start, vertices)
    rows: Vec<(usize, usize, Vec<Vec<f64>>)>,
}

fn rows_of(net: &Network) -> Rows {
    let mut rows = Vec::new();
    for (fi, f) in net.factors.iter().enumerate() {
        let Table::Interval { lower, upper } = &f.table else {
            unreachable!()
        };
        let c = net.variables[*f.scope.last().unwrap()].cardinality;
        for start in (0..lower.len()).step_by(c) {
            rows.push((
                fi,
                start,
                row_vertices(&lower[start..start + c], &upper[start..start + c]),
            ));
        }
    }
    Rows { rows }
}

/// Calls `visit` with every point network at a combination of row vertices.
fn for_each_vertex_network(net: &Network, rows: &Rows, visit: &mut impl FnMut(&Network)) {
    let mut point = net.clone();
    for f in point.factors.iter_mut() {
        let Table::Interval { lower, .. } = &f.table else {
            unreachable!()
        };
        f.table = Table::Point(lower.clone());
    }
    let mut choice = vec![0usize; rows.rows.len()];
    loop {
        for (r, &(fi, start, ref verts)) in rows.rows.iter().enumerate() {
            let Table::Point(t) = &mut point.factors[fi].table else {
                unreachable!()
            };
            t[start..start + verts[choice[r]].len()].copy_from_slice(&verts[choice[r]]);
        }
        visit(&point);
        let mut j = 0;
        loop {
            if j == choice.len() {
                return;
            }
            choice[j] += 1;
            if choice[j] < rows.rows[j].2.len() {
                break;
            }
            choice[j] = 0;
            j += 1;
        }
    }
}

#[test]
fn credal_bounds_and_undominated_sets_match_vertex_enumeration() {
    let mut rng = SplitMix64::new(3);
    let mut cases = 0;
    let mut indeterminate_seen = 0;
    let mut inner_indeterminate_seen = 0;
    let mut pruned_seen = 0;
    // Unobserved variables whose inner set equals the set of values winning
    // at some vertex, and those whose inner set misses such a value.
    let (mut inner_exact, mut inner_misses) = (0, 0);
    let opts = SolveOptions::default();
    while cases < 150 {
        let n = 2 + rng.below(3);
        let point = random_bayes(&mut rng, n, 3, 2, false);
        let net = widen(&mut rng, &point, 0.25);
        let ev: Evidence = random_evidence(&mut rng, &net, 0.2);
        let rows = rows_of(&net);
        let combos: f64 = rows.rows.iter().map(|r| r.2.len() as f64).product();
        if combos > 3000.0 {
            continue;
        }
        let sol = match solve_credal_map(&net, &ev, &opts) {
            Ok(s) => s,
            Err(InferenceError::ZeroProbability) => continue,
            Err(e) => panic!("{e}"),
        };
        cases += 1;
        let nv = net.variables.len();
        let mut max_mm: Vec<Vec<f64>> = net
            .variables
            .iter()
            .map(|v| vec![f64::NEG_INFINITY; v.cardinality])
            .collect();
        let mut min_mm: Vec<Vec<f64>> = net
            .variables
            .iter()
            .map(|v| vec![f64::INFINITY; v.cardinality])
            .collect();
        // Values that win the max-marginal at some vertex.
        let mut winners: Vec<Vec<bool>> = net
            .variables
            .iter()
            .map(|v| vec![false; v.cardinality])
            .collect();
        // beaten[v][b][a]: a beat b at every vertex so far.
        let mut beaten: Vec<Vec<Vec<bool>>> = net
            .variables
            .iter()
            .map(|v| vec![vec![true; v.cardinality]; v.cardinality])
            .collect();
        for_each_vertex_network(&net, &rows, &mut |p: &Network| {
            let b = match brute_force_map(p, &ev) {
                Ok(b) => b,
                Err(InferenceError::ZeroProbability) => {
                    for v in 0..nv {
                        for x in min_mm[v].iter_mut() {
                            *x = f64::NEG_INFINITY;
                        }
                        for row in beaten[v].iter_mut() {
                            row.iter_mut().for_each(|x| *x = false);
                        }
                    }
                    return;
                }
                Err(e) => panic!("{e}"),
            };
            for v in 0..nv {
                let m = &b.log_max_marginals[v];
                let top = m.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                for k in 0..m.len() {
                    max_mm[v][k] = max_mm[v][k].max(m[k]);
                    min_mm[v][k] = min_mm[v][k].min(m[k]);
                    if m[k] >= top - 1e-12 {
                        winners[v][k] = true;
                    }
                    for a in 0..m.len() {
                        if m[a] <= m[k] + 1e-9 {
                            beaten[v][k][a] = false;
                        }
                    }
                }
            }
        });
        for v in 0..nv {
            for k in 0..net.variables[v].cardinality {
                if ev.iter().any(|&(u, _)| u == v) {
                    continue;
                }
                let up = sol.upper_log_max_marginals[v][k];
                let lo = sol.lower_log_max_marginals[v][k];
                // The upper bound is exact: attained at a vertex.
                assert!(
                    (up - max_mm[v][k]).abs() < 1e-9
                        || (up == f64::NEG_INFINITY && max_mm[v][k] == f64::NEG_INFINITY),
                    "upper bound {up} vs vertex max {}",
                    max_mm[v][k]
                );
                assert!(
                    lo <= min_mm[v][k] + 1e-9,
                    "lower bound {lo} above vertex min {}",
                    min_mm[v][k]
                );
                let kept = sol.undominated[v].contains(&k);
                if winners[v][k] {
                    assert!(kept, "value {k} of {v} wins at a vertex but was dropped");
                }
                if !kept {
                    pruned_seen += 1;
                    assert!(
                        beaten[v][k].iter().any(|&x| x),
                        "dropped value {k} of {v} is not beaten at every vertex"
                    );
                }
            }
            assert!(
                sol.undominated[v].contains(&sol.chosen[v]),
                "chosen value not undominated"
            );
            assert_eq!(sol.indeterminate[v], sol.undominated[v].len() > 1);
            if sol.indeterminate[v] {
                indeterminate_seen += 1;
            }
        }
        for &(v, x) in &ev {
            assert_eq!(sol.undominated[v], vec![x]);
            assert_eq!(sol.chosen[v], x);
        }
        // The inner sets: the chosen value, plus values found to be the MAP
        // value under a distribution of the set; never more than the outer sets.
        let all: Vec<usize> = (0..nv).collect();
        let possible = possible_values(&net, &ev, &sol, &all, &opts).unwrap();
        for v in 0..nv {
            assert!(possible[v].contains(&sol.chosen[v]));
            for k in &possible[v] {
                assert!(
                    sol.undominated[v].contains(k),
                    "value {k} of {v} possible but outside the outer set"
                );
                assert!(
                    winners[v][*k] || *k == sol.chosen[v],
                    "value {k} of {v} reported possible but wins at no vertex"
                );
            }
            if possible[v].len() > 1 {
                inner_indeterminate_seen += 1;
            }
            if ev.iter().all(|&(u, _)| u != v) {
                let at_vertices: Vec<usize> = (0..net.variables[v].cardinality)
                    .filter(|&k| winners[v][k])
                    .collect();
                if possible[v] == at_vertices {
                    inner_exact += 1;
                } else {
                    inner_misses += 1;
                }
            }
        }
    }
    assert!(
        indeterminate_seen > 0 && pruned_seen > 0 && inner_indeterminate_seen > 0,
        "{indeterminate_seen} indeterminate, {pruned_seen} pruned, {inner_indeterminate_seen} certainly indeterminate"
    );
    // The inner search (one favouring distribution per alternative) is not
    // exact: some variables have a value that wins at a vertex of the credal
    // set and that it does not find. So a variable it leaves with one value
    // is only *not shown* indeterminate, never certified determinate (what
    // eval and the docs call it). Most variables it does get right.
    eprintln!("inner sets: {inner_exact} equal to the vertex winners, {inner_misses} miss one");
    assert!(
        inner_misses > 0,
        "the inner search matched vertex enumeration on all {inner_exact} variables: \
         if it is now exact, say so (eval, README, RESULTS) and make this test assert it"
    );
    assert!(
        inner_exact > 4 * inner_misses,
        "{inner_exact} exact, {inner_misses} missed: the inner search got much worse"
    );
}

#[test]
fn degenerate_intervals_give_the_precise_map() {
    let mut rng = SplitMix64::new(5);
    for _ in 0..200 {
        let n = 1 + rng.below(6);
        let point = random_bayes(&mut rng, n, 3, 2, true);
        let ev = random_evidence(&mut rng, &point, 0.2);
        let mut credal = point.clone();
        for f in credal.factors.iter_mut() {
            let Table::Point(v) = &f.table else {
                unreachable!()
            };
            f.table = Table::Interval {
                lower: v.clone(),
                upper: v.clone(),
            };
        }
        let Ok(b) = brute_force_map(&point, &ev) else {
            continue;
        };
        let sol = solve_credal_map(&credal, &ev, &SolveOptions::default()).unwrap();
        assert!((sol.centre.log_prob - b.log_prob).abs() < 1e-9);
        for v in 0..n {
            let m = &b.log_max_marginals[v];
            let top = m.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let want: Vec<usize> = (0..m.len()).filter(|&k| m[k] >= top - 1e-9).collect();
            assert_eq!(sol.undominated[v], want, "variable {v}");
        }
    }
}

#[test]
fn infeasible_rows_are_reported() {
    let mut net = Network::new(inference::NetworkKind::Bayes);
    let a = net.add_variable("a", 2);
    net.add_factor(
        vec![a],
        Table::Interval {
            lower: vec![0.6, 0.6],
            upper: vec![0.9, 0.9],
        },
    );
    let e = solve_credal_map(&net, &vec![], &SolveOptions::default()).unwrap_err();
    assert!(
        matches!(
            e,
            InferenceError::InfeasibleCredalRow {
                factor: 0,
                row: 0,
                ..
            }
        ),
        "{e}"
    );
    net.factors[0].table = Table::Interval {
        lower: vec![0.6, 0.1],
        upper: vec![0.5, 0.9],
    };
    let e = solve_credal_map(&net, &vec![], &SolveOptions::default()).unwrap_err();
    assert!(
        matches!(
            e,
            InferenceError::InvertedInterval {
                factor: 0,
                entry: 0,
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn flip_dominance_prunes_what_interval_dominance_cannot() {
    // Z has a wide prior; X | Z prefers x=1 in every row. Interval dominance
    // compares max-marginals across different distributions of Z and keeps
    // both values; under every single distribution x=1 wins.
    let mut net = Network::new(inference::NetworkKind::Bayes);
    let z = net.add_variable("z", 2);
    let x = net.add_variable("x", 2);
    net.add_factor(
        vec![z],
        Table::Interval {
            lower: vec![0.1, 0.1],
            upper: vec![0.9, 0.9],
        },
    );
    net.add_factor(
        vec![z, x],
        Table::Interval {
            lower: vec![0.35, 0.55, 0.3, 0.6],
            upper: vec![0.45, 0.65, 0.4, 0.7],
        },
    );
    let s = solve_credal_map(&net, &vec![], &SolveOptions::default()).unwrap();
    let best_lower = s.lower_log_max_marginals[x]
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        best_lower < s.upper_log_max_marginals[x][0],
        "interval dominance alone would keep x=0"
    );
    assert_eq!(s.undominated[x], vec![1]);
    assert!(!s.indeterminate[x]);
    assert_eq!(s.undominated[z], vec![0, 1]);
    assert!(s.indeterminate[z]);
    assert_eq!(s.chosen[x], 1);
}

#[test]
fn possible_values_of_one_interval_prior_are_exact() {
    use inference::{Factor, NetworkKind, Variable};
    let net_with = |lo: f64, hi: f64| Network {
        kind: NetworkKind::Bayes,
        variables: vec![Variable {
            name: "x".into(),
            cardinality: 2,
        }],
        factors: vec![Factor {
            scope: vec![0],
            table: Table::Interval {
                lower: vec![1.0 - hi, lo],
                upper: vec![1.0 - lo, hi],
            },
        }],
    };
    let opts = SolveOptions::default();
    // P(x = 1) in [0.4, 0.7]: 0 wins at 0.4, 1 at 0.7.
    let net = net_with(0.4, 0.7);
    let sol = solve_credal_map(&net, &vec![], &opts).unwrap();
    assert_eq!(
        possible_values(&net, &vec![], &sol, &[0], &opts).unwrap(),
        vec![vec![0, 1]]
    );
    // P(x = 1) in [0.6, 0.8]: 1 always wins.
    let net = net_with(0.6, 0.8);
    let sol = solve_credal_map(&net, &vec![], &opts).unwrap();
    assert_eq!(
        possible_values(&net, &vec![], &sol, &[0], &opts).unwrap(),
        vec![vec![1]]
    );
}
