//! The CRALC paper's own model (`launch/models/seed-table3.cralc`) run the way
//! the paper ran it: `--fixed`, MAP per corridor partition, approximate and
//! exact; the three length-level rules of `eval/PAPER.md`; the Table 4 form;
//! the MAP method printed per map.

use std::path::Path;
use std::process::{Command, Output};

const SEED: &str = "launch/models/seed-table3.cralc";

fn lintel(args: &[&str]) -> Output {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = root.join("../shared/datasets/radish-rm");
    assert!(
        dir.join("a.map").exists(),
        "radish-rm data missing: {} (the benchmark maps live in ../shared/datasets)",
        dir.display()
    );
    let mut all = vec!["eval", "--maps"];
    let maps = ["a", "l", "n", "u"].map(|m| format!("../shared/datasets/radish-rm/{m}.map"));
    all.extend(maps.iter().map(String::as_str));
    all.extend(["--scale", "10"]);
    all.extend(args);
    Command::new(env!("CARGO_BIN_EXE_lintel"))
        .current_dir(root)
        .args(&all)
        .output()
        .expect("running lintel eval")
}

/// `lintel eval` with `args`: stdout and the `--report` JSON.
fn eval(args: &[&str]) -> (String, serde_json::Value) {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("r.json");
    let mut a = args.to_vec();
    a.extend(["--report", report.to_str().unwrap()]);
    let o = lintel(&a);
    assert!(
        o.status.success(),
        "lintel eval {args:?}: {}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    let r = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    (String::from_utf8_lossy(&o.stdout).into_owned(), r)
}

fn solved(r: &serde_json::Value) -> Vec<String> {
    r["maps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["solved"].as_str().unwrap().to_string())
        .collect()
}

fn mean(r: &serde_json::Value) -> f64 {
    r["mean"]["accuracy"].as_f64().unwrap()
}

#[test]
fn the_paper_s_way_per_partition_approximate_and_exact() {
    let base = ["--model", SEED, "--fixed", "--per-partition"];
    let (out, approx) = eval(&[&base[..], &["--solver", "approx"]].concat());
    let (_, exact) = eval(&[&base[..], &["--solver", "exact"]].concat());
    for s in solved(&approx) {
        assert!(
            s.starts_with("MAP per partition:")
                && s.contains("approximate")
                && !s.contains("exact"),
            "{s}"
        );
    }
    for s in solved(&exact) {
        assert!(s.contains("exact") && !s.contains("approximate"), "{s}");
    }
    assert!(out.contains("MAP inference per map:"), "{out}");
    // eval/PAPER.md: the standard-door-width levels give 44.9 % / 44.4 %.
    assert!((mean(&approx) - 0.449).abs() < 0.02, "{}", mean(&approx));
    assert!((mean(&exact) - 0.444).abs() < 0.02, "{}", mean(&exact));
}

#[test]
fn the_length_level_rules_move_the_accuracy_as_documented() {
    for (levels, documented) in [
        ("model", 0.444),
        ("0.25,0.5,0.75,1.25,2.5", 0.503),
        ("doors", 0.638),
    ] {
        let (_, r) = eval(&[
            "--model",
            SEED,
            "--fixed",
            "--per-partition",
            "--solver",
            "exact",
            "--length-levels",
            levels,
        ]);
        assert!(
            (mean(&r) - documented).abs() < 0.02,
            "--length-levels {levels}: mean {:.3}, eval/PAPER.md says {documented}",
            mean(&r)
        );
    }
}

#[test]
fn table4_form_counts_its_pairs() {
    let (out, _) = eval(&[
        "--model",
        SEED,
        "--fixed",
        "--per-partition",
        "--solver",
        "approx",
        "--table4",
    ]);
    let head = out
        .lines()
        .find(|l| l.starts_with("Table 4 form:"))
        .unwrap_or_else(|| panic!("no Table 4 in:\n{out}"));
    assert!(head.contains("corridor partition"), "{head}");
    let body: Vec<&str> = out
        .lines()
        .skip_while(|l| !l.starts_with("Table 4 form:"))
        .collect();
    // The listed pairs, the "right" line and the per-pair counts agree.
    let pairs: Vec<(&str, &str)> = body
        .iter()
        .skip_while(|l| !l.contains("calculated/correct"))
        .skip(1)
        .take_while(|l| !l.trim_start().starts_with("right:"))
        .flat_map(|l| l.split_whitespace())
        .map(|p| p.split_once('/').expect("calculated/correct"))
        .collect();
    let right_line = body
        .iter()
        .find(|l| l.trim_start().starts_with("right:"))
        .unwrap();
    let nums: Vec<usize> = right_line
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|t| t.parse().ok())
        .collect();
    let right = pairs.iter().filter(|(c, t)| c == t).count();
    assert_eq!(nums[0], right, "{right_line}");
    assert_eq!(nums[1], pairs.len(), "{right_line}");
    let counted: usize = body
        .iter()
        .filter(|l| l.ends_with(" right") || l.ends_with(" wrong"))
        .map(|l| {
            l.split_whitespace()
                .nth(1)
                .unwrap()
                .parse::<usize>()
                .unwrap()
        })
        .sum();
    assert_eq!(counted, pairs.len());
    assert!(
        (50..=90).contains(&pairs.len()),
        "a corridor near 70 segments: {}",
        pairs.len()
    );
}

#[test]
fn auto_falling_back_to_approximate_map_is_printed_per_map() {
    let (out, r) = eval(&["--model", SEED, "--fixed", "--max-width", "0"]);
    for s in solved(&r) {
        assert!(s.contains("auto fell back"), "{s}");
    }
    assert_eq!(out.matches("auto fell back").count(), 4, "{out}");
}

#[test]
fn bad_level_rules_are_clear_errors() {
    let o = lintel(&["--model", SEED, "--fixed", "--length-levels", "0.5,0.2"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("strictly increasing"));
    let o = lintel(&["--model", SEED, "--fixed", "--length-levels", "1,2"]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("has 6 levels, the cuts make 3"), "{err}");
    let o = lintel(&["--model", SEED, "--fixed", "--table4"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--per-partition"));
}
