//! `labels.json`, byte for byte, on the shipped recordings and the four
//! radish-rm maps, through separate processes and `--in-process`. A change
//! of structure (issue 21) must not move a label, a confidence or a field.
//! A change that means to alter the labels (a new default model, a
//! segmenter fix) updates [`GOLDEN`] in the same commit and says why.

mod common;

use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

/// (run, FNV-1a 64 of its `labels.json`), recorded before the stages moved
/// beside their services (commit 1182998); recorded again in session 17,
/// when the segmenter began to say which side each segment was seen from
/// (depth is measured away from it) and the default model was relearned
/// with that. With the session-16 model the radish-rm runs still give
/// their old bytes: a map file carries no view, so its features are the same.
const GOLDEN: &[(&str, u64)] = &[
    ("office", 0xdf25a213461adbf5),
    ("corridor", 0xa04b6050a3151fcf),
    ("radish-a", 0xeccc6561a6f4b8a8),
    ("radish-l", 0xbe19c802239a084f),
    ("radish-n", 0xf6ed75bb3951f260),
    ("radish-u", 0x2ff828b71f399b8e),
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

fn args_of(run: &str) -> Vec<String> {
    let r = root();
    match run {
        "office" => Vec::new(),
        "corridor" => vec![
            "--recording".into(),
            r.join("recordings/corridor.mcap").display().to_string(),
        ],
        m => vec![
            "--segments".into(),
            r.join(format!(
                "../shared/datasets/radish-rm/{}.map",
                m.trim_start_matches("radish-")
            ))
            .display()
            .to_string(),
            "--scale".into(),
            "10".into(),
        ],
    }
}

fn labels_hash(run: &str, extra: &[&str]) -> u64 {
    let out = tempfile::tempdir().unwrap();
    let mut c = Command::new(env!("CARGO_BIN_EXE_lintel"));
    c.current_dir(root())
        .args(["run", "--quiet", "--out"])
        .arg(out.path())
        .args(args_of(run))
        .args(extra);
    let o = common::output_within(&mut c, Duration::from_secs(120), Duration::from_secs(5));
    assert!(
        o.status.success(),
        "{run}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let bytes = std::fs::read(out.path().join("latest/labels.json")).unwrap();
    fnv1a(&bytes)
}

#[test]
fn labels_json_is_byte_identical_to_the_recorded_runs() {
    let mut changed = Vec::new();
    for &(run, want) in GOLDEN {
        let got = labels_hash(run, &[]);
        if got != want {
            changed.push(format!("{run}: {got:#018x}, recorded {want:#018x}"));
        }
    }
    assert!(
        changed.is_empty(),
        "labels.json changed:\n{}",
        changed.join("\n")
    );
}

#[test]
fn in_process_stages_write_the_same_labels_as_processes() {
    for run in ["office", "radish-l"] {
        let want = GOLDEN.iter().find(|g| g.0 == run).unwrap().1;
        assert_eq!(labels_hash(run, &["--in-process"]), want, "{run}");
    }
}
