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
/// Recorded again in session 18, when the default model was relearned
/// with every training map also learned from at 0.8 and 1.25 times its
/// size (`--augment`); the code's labels were unchanged by that session's
/// structure steps, checked against the session-17 hashes before it.
/// Recorded again in session 19, when depth and the angle to the line began
/// to be measured against the wall's surface (`wall_surface_band`: clutter
/// in front of a wall no longer moves it) and the default model was
/// relearned with that; every feature of a line with clutter or doors on it
/// moves, so the radish-rm runs change too. Then again in session 19, when
/// the default model was relearned with 3 cm of end-point noise added to
/// its augmentation (`--augment scale:0.8 scale:1.25 noise:0.03`).
/// Recorded again in session 23, when the segments of lintel's own maps
/// began to run with the map's centre on their left instead of along the
/// map's axes (`ViewOrientation::CentreLeft`: the same building in another
/// frame gets the same labels) and the default model was relearned with
/// that. Checked before the new hashes were taken: with session 19's model
/// the radish-rm runs still give their old bytes (a map file carries no
/// view, and the two tie-breaks that came with it moved none of their
/// features or partitions).
const GOLDEN: &[(&str, u64)] = &[
    ("office", 0x0fdba964ce84611e),
    ("corridor", 0xeaa20645bf025b9d),
    ("radish-a", 0x6a02425d6acd2ff9),
    ("radish-l", 0xc5b9ab635aa1c421),
    ("radish-n", 0x80a011fd57ebb404),
    ("radish-u", 0x6dee3287c374ef6b),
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
