//! lintel's MAP against toulbar2 (Debian package `toulbar2`) on UAI files,
//! and lintel's log10 values against `../shared/tools/uai_eval.py`.
//!
//! Fails (does not skip) when toulbar2 or python3 is missing.

use std::path::{Path, PathBuf};
use std::process::Command;

use inference::testnets::{
    corridor_network, random_bayes, random_evidence, random_markov, SplitMix64,
};
use inference::{
    read_evidence, read_uai, solve_map, write_evidence, write_mpe_solution, write_uai,
};
use inference::{Evidence, Method, Network, SolveOptions};

fn toulbar2() -> &'static str {
    match Command::new("toulbar2").arg("-h").output() {
        Ok(_) => "toulbar2",
        Err(e) => panic!(
            "toulbar2 is not installed ({e}): install the Debian package `toulbar2` \
             (apt-get install -y toulbar2); this test compares lintel's optima with it"
        ),
    }
}

fn uai_eval() -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/tools/uai_eval.py");
    assert!(
        p.exists(),
        "missing {}: the shared tools directory is needed next to the project",
        p.display()
    );
    p
}

fn write_case(dir: &Path, name: &str, net: &Network, ev: &Evidence) -> PathBuf {
    let path = dir.join(format!("{name}.uai"));
    write_uai(net, &mut std::fs::File::create(&path).unwrap()).unwrap();
    // toulbar2 picks up NET.uai.evid on its own; pass it explicitly anyway.
    write_evidence(
        ev,
        &mut std::fs::File::create(dir.join(format!("{name}.uai.evid"))).unwrap(),
    )
    .unwrap();
    path
}

/// Runs toulbar2 and returns its solution (all variables).
fn run_toulbar2(path: &Path) -> Vec<usize> {
    let sol = path.with_extension("tb2sol");
    let evid = PathBuf::from(format!("{}.evid", path.display()));
    let out = Command::new(toulbar2())
        .arg(path)
        .arg(&evid)
        .arg(format!("-w={}", sol.display()))
        .arg("-precision=9")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && stdout.contains("Optimum:"),
        "toulbar2 failed on {}:\n{stdout}",
        path.display()
    );
    let text = std::fs::read_to_string(&sol).unwrap();
    text.split_ascii_whitespace()
        .map(|t| t.parse().unwrap())
        .collect()
}

fn cases() -> Vec<(String, Network, Evidence)> {
    let mut out = Vec::new();
    for (i, n) in [50usize, 120, 300].into_iter().enumerate() {
        let (net, ev) = corridor_network(n, 100 + i as u64);
        out.push((format!("corridor{n}"), net, ev));
    }
    let mut rng = SplitMix64::new(99);
    for i in 0..12 {
        let net = if i % 2 == 0 {
            random_bayes(&mut rng, 14, 3, 3, i % 4 == 0)
        } else {
            random_markov(&mut rng, 14, 22, 3, 3, i % 3 == 0)
        };
        let ev = random_evidence(&mut rng, &net, 0.2);
        out.push((format!("random{i}"), net, ev));
    }
    out
}

#[test]
fn same_optima_as_toulbar2_and_uai_eval_agrees() {
    let dir = tempfile::tempdir().unwrap();
    let eval = uai_eval();
    let mut compared = 0;
    for (name, net, ev) in cases() {
        let path = write_case(dir.path(), &name, &net, &ev);
        // Solve from the files, as a user would.
        let net2 = read_uai(&path).unwrap();
        let ev2 = read_evidence(format!("{}.evid", path.display()), &net2).unwrap();
        let sol = match solve_map(
            &net2,
            &ev2,
            &SolveOptions {
                method: Method::Exact,
                ..SolveOptions::default()
            },
        ) {
            Ok(s) => s,
            Err(inference::InferenceError::ZeroProbability) => continue,
            Err(e) => panic!("{name}: {e}"),
        };
        // As `lintel solve` runs it: no max-marginals, so dominance pruning on.
        let pruned = solve_map(
            &net2,
            &ev2,
            &SolveOptions {
                max_marginals: false,
                ..SolveOptions::default()
            },
        )
        .unwrap();
        assert!(
            (pruned.log_prob - sol.log_prob).abs() <= 1e-9 * (1.0 + sol.log_prob.abs()),
            "{name}: pruned {} vs unpruned {}",
            pruned.log_prob,
            sol.log_prob
        );
        assert!(
            (net.log_value(&pruned.assignment).unwrap() - pruned.log_prob).abs() < 1e-9,
            "{name}: the pruned solve's assignment does not have its value"
        );
        let tb = run_toulbar2(&path);
        assert_eq!(
            tb.len(),
            net.variables.len(),
            "{name}: toulbar2 solution length"
        );
        let tb_value = net.log_value(&tb).unwrap();
        // toulbar2 rounds costs to `precision` digits: its optimum may differ
        // from the true one only within that rounding; it must never beat lintel.
        assert!(
            tb_value <= sol.log_prob + 1e-9,
            "{name}: toulbar2 {tb_value} beats lintel {}",
            sol.log_prob
        );
        assert!(
            sol.log_prob - tb_value <= 1e-6 * (1.0 + sol.log_prob.abs()),
            "{name}: lintel {} vs toulbar2 {tb_value}",
            sol.log_prob
        );
        // Outside check of lintel's log10 value.
        let sol_path = dir.path().join(format!("{name}.MPE"));
        write_mpe_solution(
            &sol.assignment,
            &mut std::fs::File::create(&sol_path).unwrap(),
        )
        .unwrap();
        let out = Command::new("python3")
            .arg(&eval)
            .arg(&path)
            .arg(&sol_path)
            .arg(format!("{}.evid", path.display()))
            .output()
            .expect("python3 is needed to run uai_eval.py");
        assert!(
            out.status.success(),
            "uai_eval.py failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let log10: f64 = String::from_utf8_lossy(&out.stdout).trim().parse().unwrap();
        assert!(
            (log10 - sol.log10_prob()).abs() < 1e-6,
            "{name}: uai_eval {log10} vs lintel {}",
            sol.log10_prob()
        );
        compared += 1;
    }
    assert!(compared >= 12, "only {compared} cases compared");
}
