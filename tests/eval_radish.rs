//! `lintel eval` on the real radish-rm benchmark: leave-one-map-out accuracy
//! of the full template must not regress, and the `--report` JSON keeps its
//! documented shape.

use std::path::Path;
use std::process::Command;

/// Measured mean (87.5%, see eval/RESULTS.md) minus two points.
const MIN_MEAN_ACCURACY: f64 = 0.855;

fn radish_maps(root: &Path) -> Vec<String> {
    let dir = root.join("../shared/datasets/radish-rm");
    ["a", "l", "n", "u"]
        .iter()
        .map(|m| {
            let p = dir.join(format!("{m}.map"));
            assert!(
                p.exists(),
                "radish-rm data missing: {} (the benchmark maps live in ../shared/datasets)",
                p.display()
            );
            format!("../shared/datasets/radish-rm/{m}.map")
        })
        .collect()
}

fn run_eval(extra: &[&str]) -> serde_json::Value {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut args = vec!["--maps".to_string()];
    args.extend(radish_maps(root));
    args.extend(["--scale", "10"].map(String::from));
    args.extend(extra.iter().map(|s| s.to_string()));
    eval_report(&args)
}

/// `lintel eval ARGS --report FILE` from the project root: its report, after
/// checking it succeeded and printed the tables.
fn eval_report(args: &[String]) -> serde_json::Value {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("report.json");
    let out = Command::new(env!("CARGO_BIN_EXE_lintel"))
        .current_dir(root)
        .arg("eval")
        .args(args)
        .arg("--report")
        .arg(&report)
        .output()
        .expect("running lintel eval");
    assert!(
        out.status.success(),
        "lintel eval {args:?} failed: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("mean"), "no mean row in:\n{stdout}");
    assert!(
        stdout.contains("precision"),
        "no confusion matrix in:\n{stdout}"
    );
    serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).expect("report is JSON")
}

#[test]
fn full_template_leave_one_map_out_keeps_its_accuracy() {
    let r = run_eval(&["--model", "launch/models/full-template.cralc", "--baseline"]);
    let maps = r["maps"].as_array().expect("maps array");
    assert_eq!(maps.len(), 4);
    let names: Vec<&str> = maps.iter().map(|m| m["map"].as_str().unwrap()).collect();
    assert_eq!(names, ["a", "l", "n", "u"]);
    let mut sum = 0.0;
    for m in maps {
        let acc = m["accuracy"].as_f64().expect("accuracy");
        assert!((0.0..=1.0).contains(&acc));
        sum += acc;
        for class in ["door", "wall", "other"] {
            let c = &m["per_class"][class];
            for key in ["precision", "recall", "f1", "support"] {
                assert!(
                    c[key].is_number(),
                    "map {}: {class}.{key} missing",
                    m["map"]
                );
            }
        }
        let conf = m["confusion"].as_array().expect("confusion");
        assert_eq!(conf.len(), 3);
        let total: u64 = conf
            .iter()
            .flat_map(|row| row.as_array().unwrap().iter().map(|x| x.as_u64().unwrap()))
            .sum();
        let support: u64 = ["door", "wall", "other"]
            .iter()
            .map(|c| m["per_class"][c]["support"].as_u64().unwrap())
            .sum();
        assert_eq!(
            total, support,
            "confusion counts every labelled segment once"
        );
        assert!(m["indeterminate_share"].is_number());
    }
    let mean = r["mean"]["accuracy"].as_f64().expect("mean accuracy");
    assert!(
        (mean - sum / 4.0).abs() < 1e-9,
        "mean is the mean of the maps"
    );
    assert!(
        mean >= MIN_MEAN_ACCURACY,
        "leave-one-map-out mean accuracy {mean:.3} fell below {MIN_MEAN_ACCURACY}"
    );
    assert!(r["mean"]["per_class"]["door"]["f1"].is_number());
    assert!(
        r["baseline"]["mean"]["accuracy"].is_number(),
        "baseline row"
    );
}

#[test]
fn fixed_refuses_a_template_with_parameters_to_learn() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let maps = radish_maps(root);
    let out = Command::new(env!("CARGO_BIN_EXE_lintel"))
        .current_dir(root)
        .arg("eval")
        .arg("--maps")
        .args(&maps[..2])
        .args([
            "--scale",
            "10",
            "--fixed",
            "--model",
            "launch/models/full-template.cralc",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--fixed"), "error names the problem: {err}");
}

/// The goal: with the assessments chosen by inner cross-validation
/// on each fold's training maps, the collective model beats the relational
/// Markov networks' 89.9% mean (Limketkai, Liao & Fox, "Relational Object
/// Maps for Mobile Robots", IJCAI 2005) and the per-segment baseline chosen
/// the same way; its credal version marks some (not all) segments indeterminate.
#[test]
fn selected_collective_model_beats_the_published_baseline_and_per_segment() {
    let r = run_eval(&[
        "--model",
        "launch/models/full-template.cralc",
        "--select",
        "--baseline",
    ]);
    let mean = r["mean"]["accuracy"].as_f64().unwrap();
    let baseline = r["baseline"]["mean"]["accuracy"].as_f64().unwrap();
    assert!(
        mean > 0.899,
        "selected collective model {mean:.3} is not above the RMN's 0.899"
    );
    assert!(
        mean > baseline,
        "collective {mean:.3} does not beat the per-segment baseline {baseline:.3}"
    );
    for m in r["maps"].as_array().unwrap() {
        assert!(
            m["dropped"].is_array(),
            "map {}: the report lists the dropped assessments",
            m["map"]
        );
    }
    let credal = run_eval(&[
        "--model",
        "launch/models/full-template.cralc",
        "--imprecise-s",
        "1",
    ]);
    let share = credal["mean"]["indeterminate_share"].as_f64().unwrap();
    assert!(
        share > 0.0 && share < 0.5,
        "credal indeterminate share {share:.3} should be some segments, not none or all"
    );
    let rest = credal["mean"]["accuracy_not_shown_indeterminate"]
        .as_f64()
        .unwrap();
    let acc = credal["mean"]["accuracy"].as_f64().unwrap();
    assert!(
        rest > acc,
        "segments not shown indeterminate ({rest:.3}) should be labelled better than all ({acc:.3})"
    );
    // The credal row's three figures, pooled and mean; each exact figure is
    // bracketed by the inner and the outer sets.
    for how in ["pooled", "mean"] {
        let c = &credal["credal"][how];
        let f = |k: &str| {
            c[k].as_f64()
                .unwrap_or_else(|| panic!("credal.{how}.{k} missing: {c}"))
        };
        let shown = f("shown_indeterminate_share");
        assert!(shown > 0.0 && shown < 0.5, "{how}: shown share {shown:.3}");
        assert!(f("accuracy_not_shown_indeterminate") > acc - 0.05);
        let (inner, outer) = (f("set_accuracy_inner"), f("set_accuracy_outer"));
        assert!(
            inner >= f("accuracy_not_shown_indeterminate").min(acc) && inner <= outer,
            "{how}: set accuracy inner {inner:.3}, outer {outer:.3}"
        );
        assert!(f("not_certified_determinate_share") >= shown);
        assert!(
            f("mean_set_size_inner") >= 1.0 && f("mean_set_size_inner") <= f("mean_set_size_outer")
        );
    }
    let pooled_shown = credal["credal"]["pooled"]["shown_indeterminate_share"]
        .as_f64()
        .unwrap();
    let maps = credal["maps"].as_array().unwrap();
    let n: f64 = maps
        .iter()
        .map(|m| {
            m["confusion"]
                .as_array()
                .unwrap()
                .iter()
                .flat_map(|r| r.as_array().unwrap())
                .map(|x| x.as_f64().unwrap())
                .sum::<f64>()
        })
        .sum();
    let shown: f64 = maps
        .iter()
        .map(|m| {
            let t: f64 = m["confusion"]
                .as_array()
                .unwrap()
                .iter()
                .flat_map(|r| r.as_array().unwrap())
                .map(|x| x.as_f64().unwrap())
                .sum();
            t * m["credal"]["shown_indeterminate_share"].as_f64().unwrap()
        })
        .sum();
    assert!(
        (pooled_shown - shown / n).abs() < 1e-9,
        "pooled shown share {pooled_shown} is not the per-map counts pooled ({})",
        shown / n
    );
}

/// `--recordings`: simulated recordings scored end to end through the real
/// process graph, the model learned on the other recordings' segment maps.
#[test]
fn recordings_are_scored_end_to_end_through_the_process_graph() {
    let exe = std::path::PathBuf::from(env!("CARGO_BIN_EXE_lintel"));
    assert!(
        exe.parent().unwrap().join("map-worker").is_file(),
        "service binaries missing: run `cargo build --release --workspace` first"
    );
    let dir = tempfile::tempdir().unwrap();
    let work = dir.path().join("work");
    let r = eval_report(&[
        "--recordings".into(),
        "recordings/corridor.mcap".into(),
        "recordings/office.mcap".into(),
        "--model".into(),
        "launch/models/full-template.cralc".into(),
        "--work-dir".into(),
        work.display().to_string(),
    ]);
    let maps = r["maps"].as_array().unwrap();
    let names: Vec<&str> = maps.iter().map(|m| m["map"].as_str().unwrap()).collect();
    assert_eq!(names, ["corridor", "office"]);
    // The held-out recording really went through `lintel run` with the
    // model learned on the other one.
    for t in 0..2 {
        let run = std::fs::canonicalize(work.join(format!("run-{t}/latest"))).unwrap();
        assert!(run.join("labels.json").is_file());
        assert!(run.join("map-worker.0.log").is_file());
        let model = std::fs::read_to_string(work.join(format!("model-{t}.cralc"))).unwrap();
        assert!(!model.contains('?'), "a learned model, not the template");
    }
    // Learned on the small corridor alone (54 labelled segments), the office
    // floor is still labelled well above chance among three classes (59%
    // measured).
    let office = maps[1]["accuracy"].as_f64().unwrap();
    assert!(office > 0.5, "office end to end {office:.3}");
}

/// The honest figures of issue 18: bootstrap intervals around every
/// estimate, the logistic-regression baseline on the same folds, and the
/// transfer rows (each change applied to the held-out map only).
#[test]
fn intervals_baselines_and_transfer_rows_are_reported() {
    let r = run_eval(&[
        "--model",
        "launch/models/transfer-template.cralc",
        "--lr-baseline",
        "--transfer",
        "scale:1.25",
        "split",
        "noise:0.03",
        "--transfer-draws",
        "3",
        "--bootstrap",
        "300",
    ]);
    let iv = &r["intervals"];
    for key in ["pooled", "mean", "worst_map"] {
        let (e, lo, hi) = (
            iv[key]["estimate"].as_f64().unwrap(),
            iv[key]["lo95"].as_f64().unwrap(),
            iv[key]["hi95"].as_f64().unwrap(),
        );
        assert!(
            lo <= e && e <= hi && hi - lo > 0.01,
            "{key}: {e} [{lo}, {hi}]"
        );
    }
    assert_eq!(iv["per_map"].as_array().unwrap().len(), 4);
    let worst = iv["worst_map"]["estimate"].as_f64().unwrap();
    let per: Vec<f64> = r["maps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["accuracy"].as_f64().unwrap())
        .collect();
    assert_eq!(worst, per.iter().copied().fold(f64::INFINITY, f64::min));
    // Length-weighted figures: a radish map has every segment labelled.
    for m in r["maps"].as_array().unwrap() {
        let by_len = m["accuracy_by_length"].as_f64().unwrap();
        assert!((0.5..=1.0).contains(&by_len), "{by_len}");
        assert_eq!(m["unscored_length_share"].as_f64().unwrap(), 0.0);
    }
    // Transfer rows: one per change, per map.
    let t = r["transfer"].as_array().unwrap();
    assert_eq!(t.len(), 3);
    assert_eq!(t[0]["change"], "scale:1.25");
    assert_eq!(t[1]["per_map"].as_array().unwrap().len(), 4);
    // A scale is the same map whatever the seed: one draw. A split and the
    // noise are drawn three times, and each map's figure is over all three
    // (every draw of a map has as many segments, so it is their mean).
    assert_eq!(t[0]["draws"], 1);
    for row in &t[1..] {
        assert_eq!(row["draws"], 3, "{}", row["change"]);
        for (acc, draws) in row["per_map"]
            .as_array()
            .unwrap()
            .iter()
            .zip(row["per_map_per_draw"].as_array().unwrap())
        {
            let d: Vec<f64> = draws
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            assert_eq!(d.len(), 3);
            let mean = d.iter().sum::<f64>() / 3.0;
            assert!(
                (acc.as_f64().unwrap() - mean).abs() < 1e-9,
                "{acc} vs {d:?}"
            );
        }
    }
    // The logistic regression is scored on the same folds.
    let others = r["others"].as_array().unwrap();
    assert_eq!(others.len(), 1);
    let lr = &others[0];
    assert!(lr["title"]
        .as_str()
        .unwrap()
        .contains("logistic regression"));
    let lr_mean = lr["mean"]["accuracy"].as_f64().unwrap();
    assert!(
        lr_mean > 0.6,
        "the baseline is a real classifier: {lr_mean}"
    );
    let d = &lr["pooled_difference_of_the_model"];
    assert!(d["lo95"].as_f64().unwrap() <= d["hi95"].as_f64().unwrap());
}

/// Cross-source: learned on three radish-rm maps, scored on the fourth
/// through `--test-on` (nothing of it in the training data): the same
/// figure as that fold of leave-one-map-out without selection.
#[test]
fn test_on_scores_maps_outside_the_training_data() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let maps = radish_maps(root);
    let cross = eval_report(&[
        "--maps".into(),
        maps[1].clone(),
        maps[2].clone(),
        maps[3].clone(),
        "--scale".into(),
        "10".into(),
        "--model".into(),
        "launch/models/full-template.cralc".into(),
        "--test-on".into(),
        maps[0].clone(),
        "--bootstrap".into(),
        "100".into(),
    ]);
    let lomo = run_eval(&[
        "--model",
        "launch/models/full-template.cralc",
        "--bootstrap",
        "100",
    ]);
    assert_eq!(cross["maps"][0]["map"], "a");
    assert_eq!(cross["maps"][0]["accuracy"], lomo["maps"][0]["accuracy"]);
}

/// Bad arguments of the issue-18 flags are clear errors, not panics.
#[test]
fn bad_transfer_changes_and_test_maps_are_clear_errors() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let maps = radish_maps(root);
    let eval = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_lintel"))
            .current_dir(root)
            .args([
                "eval",
                "--scale",
                "10",
                "--model",
                "launch/models/full-template.cralc",
            ])
            .args(extra)
            .output()
            .unwrap()
    };
    let o = eval(&["--maps", &maps[0], &maps[1], "--transfer", "shear:1"]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("shear:1") && e.contains("scale:FACTOR"), "{e}");
    let o = eval(&["--maps", &maps[0], &maps[1], "--transfer", "noise:-0.1"]);
    assert_eq!(o.status.code(), Some(2));
    let o = eval(&[
        "--maps",
        &maps[0],
        &maps[1],
        "--transfer",
        "noise:0.03",
        "--transfer-draws",
        "0",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let o = eval(&["--maps", &maps[0], "--test-on", "no/such.map"]);
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("no/such.map") && !e.contains("panicked"), "{e}");
    let o = eval(&["--maps", &maps[0], &maps[1], "--lr-baseline", "--lr-c", "0"]);
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("C = 0") && !e.contains("panicked"), "{e}");
    // One map is not a leave-one-map-out.
    let o = eval(&["--maps", &maps[0]]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("at least two maps"));
}
