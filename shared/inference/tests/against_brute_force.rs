//! Exact and approximate MAP against enumeration on thousands of random small networks.

use inference::brute::brute_force_map;
use inference::testnets::{
    corridor_network, random_bayes, random_evidence, random_markov, SplitMix64,
};
use inference::{solve_map, Evidence, InferenceError, Method, Network, SolveOptions, Table};

fn opts(method: Method) -> SolveOptions {
    SolveOptions {
        method,
        ..SolveOptions::default()
    }
}

fn random_case(rng: &mut SplitMix64, i: usize) -> (Network, Evidence) {
    let zeros = i.is_multiple_of(3);
    let net = if i.is_multiple_of(2) {
        let n = 1 + rng.below(8);
        random_bayes(rng, n, 3, 3, zeros)
    } else {
        let n = 1 + rng.below(8);
        let m = 1 + rng.below(12);
        random_markov(rng, n, m, 3, 3, zeros)
    };
    let ev = random_evidence(rng, &net, 0.25);
    (net, ev)
}

fn normalise(m: &[f64]) -> Vec<f64> {
    let mx = m.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let e: Vec<f64> = m.iter().map(|&x| (x - mx).exp()).collect();
    let z: f64 = e.iter().sum();
    e.into_iter().map(|x| x / z).collect()
}

/// ln of the product of all factors at a full assignment.
fn log_value(net: &Network, x: &[usize]) -> f64 {
    net.factors
        .iter()
        .map(|f| {
            let idx = f
                .scope
                .iter()
                .fold(0, |acc, &v| acc * net.variables[v].cardinality + x[v]);
            match &f.table {
                Table::Point(t) => t[idx].ln(),
                _ => unreachable!(),
            }
        })
        .sum()
}

#[test]
fn exact_map_and_max_marginals_equal_enumeration() {
    let mut rng = SplitMix64::new(7);
    let mut checked = 0;
    let mut zero = 0;
    for i in 0..3000 {
        let (net, ev) = random_case(&mut rng, i);
        let brute = brute_force_map(&net, &ev);
        let sol = solve_map(&net, &ev, &opts(Method::Exact));
        match (brute, sol) {
            (Err(InferenceError::ZeroProbability), Err(InferenceError::ZeroProbability)) => {
                zero += 1
            }
            (Ok(b), Ok(s)) => {
                assert!(
                    (b.log_prob - s.log_prob).abs() < 1e-9,
                    "case {i}: brute {} vs exact {}",
                    b.log_prob,
                    s.log_prob
                );
                // The assignment really has the reported value and respects the evidence.
                assert!(
                    (log_value(&net, &s.assignment) - s.log_prob).abs() < 1e-9,
                    "case {i}"
                );
                for &(v, x) in &ev {
                    assert_eq!(s.assignment[v], x, "case {i}: evidence on {v}");
                }
                assert_eq!(s.method, Method::Exact);
                assert_eq!(s.gap, Some(0.0));
                for (v, m) in b.log_max_marginals.iter().enumerate() {
                    let want = normalise(m);
                    for (k, (&a, &w)) in s.max_marginals[v].iter().zip(&want).enumerate() {
                        assert!(
                            (a - w).abs() < 1e-9,
                            "case {i}: max-marginal of {v}={k}: {a} vs {w}"
                        );
                    }
                }
                checked += 1;
            }
            (b, s) => panic!(
                "case {i}: brute {:?} vs exact {:?}",
                b.map(|b| b.log_prob),
                s.map(|s| s.log_prob)
            ),
        }
    }
    assert!(checked > 2000, "only {checked} feasible cases");
    assert!(
        zero > 10,
        "zero-probability evidence should occur in the sample ({zero})"
    );
}

/// Dense pairwise cliques (a simulated person's two legs are a 12-clique of
/// near segments), with a few variables hanging off them and tied values:
/// the clique's chain of buckets, where each child's separator is its
/// parent's whole cluster, must give the MAP and every max-marginal of
/// enumeration.
#[test]
fn dense_cliques_equal_enumeration() {
    use inference::NetworkKind;
    let mut rng = SplitMix64::new(11);
    for case in 0..400 {
        let clique = 3 + rng.below(5);
        let hanging = rng.below(3);
        let mut net = Network::new(NetworkKind::Markov);
        for v in 0..clique + hanging {
            net.add_variable(format!("x{v}"), 2 + rng.below(2));
        }
        let table = |net: &Network, scope: &[usize], rng: &mut SplitMix64| -> Table {
            let size = net.table_size(scope);
            // Few distinct values, so ties occur as they do in grounded maps.
            Table::Point((0..size).map(|_| 0.5 + rng.below(4) as f64).collect())
        };
        for a in 0..clique {
            let t = table(&net, &[a], &mut rng);
            net.add_factor(vec![a], t);
            for b in a + 1..clique {
                let t = table(&net, &[a, b], &mut rng);
                net.add_factor(vec![a, b], t);
            }
        }
        for h in clique..clique + hanging {
            let scope = vec![rng.below(clique), h];
            let t = table(&net, &scope, &mut rng);
            net.add_factor(scope, t);
        }
        let ev = if case % 4 == 0 {
            random_evidence(&mut rng, &net, 0.2)
        } else {
            Vec::new()
        };
        let b = brute_force_map(&net, &ev).expect("no zeros");
        let s = solve_map(&net, &ev, &opts(Method::Exact)).expect("solvable");
        assert!((b.log_prob - s.log_prob).abs() < 1e-9, "case {case}");
        assert!(
            (log_value(&net, &s.assignment) - s.log_prob).abs() < 1e-9,
            "case {case}"
        );
        for (v, m) in b.log_max_marginals.iter().enumerate() {
            for (k, (&a, &w)) in s.max_marginals[v].iter().zip(&normalise(m)).enumerate() {
                assert!(
                    (a - w).abs() < 1e-9,
                    "case {case}: max-marginal of {v}={k}: {a} vs {w}"
                );
            }
        }
    }
}

/// Without max-marginals the solver first removes dominated values (dead-end
/// elimination) and fixes variables left with one value: same optimum.
#[test]
fn exact_map_after_dominance_pruning_equals_enumeration() {
    let mut rng = SplitMix64::new(23);
    let no_mm = |method| SolveOptions {
        method,
        max_marginals: false,
        ..SolveOptions::default()
    };
    let (mut checked, mut zero, mut pruned) = (0, 0, 0);
    for i in 0..4000 {
        let (net, ev) = random_case(&mut rng, i);
        let brute = brute_force_map(&net, &ev);
        for method in [Method::Exact, Method::Auto] {
            match (&brute, solve_map(&net, &ev, &no_mm(method))) {
                (Err(InferenceError::ZeroProbability), Err(InferenceError::ZeroProbability)) => {
                    zero += 1
                }
                (Ok(b), Ok(s)) => {
                    assert!(
                        (b.log_prob - s.log_prob).abs() < 1e-9,
                        "case {i}: brute {} vs pruned exact {}",
                        b.log_prob,
                        s.log_prob
                    );
                    assert!(
                        (log_value(&net, &s.assignment) - s.log_prob).abs() < 1e-9,
                        "case {i}: the assignment does not have the reported value"
                    );
                    for &(v, x) in &ev {
                        assert_eq!(s.assignment[v], x, "case {i}: evidence on {v}");
                    }
                    assert_eq!(s.method, Method::Exact);
                    assert!(s.max_marginals.is_empty());
                    if s.stats.removed_values > 0 {
                        pruned += 1;
                    }
                    checked += 1;
                }
                (b, s) => panic!(
                    "case {i}: brute {:?} vs pruned exact {:?}",
                    b.as_ref().map(|b| b.log_prob),
                    s.map(|s| s.log_prob)
                ),
            }
        }
    }
    assert!(checked > 5000, "only {checked} feasible cases");
    assert!(zero > 20, "zero-probability cases should occur ({zero})");
    assert!(
        pruned > 1000,
        "pruning should fire often ({pruned} of {checked})"
    );
}

#[test]
fn approximate_map_is_within_its_reported_gap() {
    let mut rng = SplitMix64::new(11);
    let mut optimal = 0;
    let mut total = 0;
    for i in 0..1500 {
        let (net, ev) = random_case(&mut rng, i);
        let Ok(b) = brute_force_map(&net, &ev) else {
            continue;
        };
        let s = match solve_map(&net, &ev, &opts(Method::Approx)) {
            Ok(s) => s,
            // Allowed only when the search found nothing feasible; never silently wrong.
            Err(InferenceError::NoFeasibleAssignmentFound) => continue,
            Err(e) => panic!("case {i}: {e}"),
        };
        total += 1;
        assert_eq!(s.method, Method::Approx);
        let ub = s.upper_bound.unwrap();
        let tol = 1e-7 * (1.0 + b.log_prob.abs());
        assert!(
            s.log_prob <= b.log_prob + tol,
            "case {i}: approx above the optimum"
        );
        assert!(
            ub >= b.log_prob - tol,
            "case {i}: bound {ub} below optimum {}",
            b.log_prob
        );
        assert!(
            s.log_prob + s.gap.unwrap() >= b.log_prob - tol,
            "case {i}: optimum outside the gap"
        );
        assert!((log_value(&net, &s.assignment) - s.log_prob).abs() < 1e-9);
        if (s.log_prob - b.log_prob).abs() < 1e-9 {
            optimal += 1;
        }
    }
    assert!(
        optimal * 10 >= total * 9,
        "approx found the optimum in only {optimal} of {total} cases"
    );
}

#[test]
fn auto_is_exact_on_corridors_and_approx_agrees() {
    let (net, ev) = corridor_network(300, 1);
    let exact = solve_map(&net, &ev, &opts(Method::Auto)).unwrap();
    assert_eq!(exact.method, Method::Exact);
    assert!(
        exact.stats.induced_width <= 4,
        "width {}",
        exact.stats.induced_width
    );
    assert_eq!(exact.stats.hidden_variables, 300);
    let approx = solve_map(&net, &ev, &opts(Method::Approx)).unwrap();
    assert!(approx.log_prob <= exact.log_prob + 1e-9);
    assert!(approx.upper_bound.unwrap() >= exact.log_prob - 1e-6);
    // Forcing the width bound below the corridor's width switches to approx.
    let narrow = SolveOptions {
        max_induced_width: 1,
        ..SolveOptions::default()
    };
    assert_eq!(
        solve_map(&net, &ev, &narrow).unwrap().method,
        Method::Approx
    );
}

#[test]
fn hard_constraints_and_impossible_evidence() {
    // a -> b with b = a deterministically; observing a=0, b=1 is impossible.
    let mut net = Network::new(inference::NetworkKind::Bayes);
    let a = net.add_variable("a", 2);
    let b = net.add_variable("b", 2);
    net.add_factor(vec![a], Table::Point(vec![0.3, 0.7]));
    net.add_factor(vec![a, b], Table::Point(vec![1.0, 0.0, 0.0, 1.0]));
    let s = solve_map(&net, &vec![(b, 0)], &opts(Method::Exact)).unwrap();
    assert_eq!(s.assignment, vec![0, 0]);
    assert!((s.log_prob - 0.3f64.ln()).abs() < 1e-12);
    assert_eq!(s.max_marginals[a], vec![1.0, 0.0]);
    for m in [Method::Exact, Method::Auto] {
        assert_eq!(
            solve_map(&net, &vec![(a, 0), (b, 1)], &opts(m)).unwrap_err(),
            InferenceError::ZeroProbability
        );
    }
    assert!(solve_map(&net, &vec![(a, 0), (b, 1)], &opts(Method::Approx)).is_err());
    assert_eq!(
        solve_map(&net, &vec![(a, 0), (a, 1)], &opts(Method::Exact)).unwrap_err(),
        InferenceError::ConflictingEvidence {
            var: a,
            first: 0,
            second: 1
        }
    );
    assert_eq!(
        solve_map(&net, &vec![(5, 0)], &opts(Method::Exact)).unwrap_err(),
        InferenceError::EvidenceVariable { var: 5, count: 2 }
    );
    assert_eq!(
        solve_map(&net, &vec![(b, 2)], &opts(Method::Exact)).unwrap_err(),
        InferenceError::EvidenceValue {
            var: b,
            value: 2,
            cardinality: 2
        }
    );
}
