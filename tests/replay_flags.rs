//! Issue 22: `lintel run` replays a bag with the flags of `ros2 bag play`:
//! `--start-offset`, `--playback-duration`, `--remap FROM:=TO`, `--topics`
//! and the choice of a LaserScan topic (`--scan-topic`), through the real
//! scan-reader process (scan reader → segmenter); zstd-compressed bags
//! (file and message mode) replay as the plain file.
//!
//! The service binaries must be built next to `lintel`
//! (`cargo build --release --workspace`).

mod common;
use common::text;

use std::collections::{BTreeMap, HashMap};
use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lintel-replay-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const MANIFEST: &str = r#"[graph]
name = "replay-flags"

[[node]]
id = "scan-reader"
service = "scan-reader"
args = ["--recording", "placeholder.mcap"]
outputs = { scans = "scans" }

[[node]]
id = "segmenter"
service = "segmenter"
inputs = { scans = "scan-reader/scans" }
"#;

/// `lintel run` of `recording` with `flags` through a scan reader →
/// segmenter graph: the output, and the scans the reader sent (`None` when
/// it wrote no stats).
fn run(dir: &Path, name: &str, recording: &Path, flags: &[&str]) -> (Output, Option<u64>) {
    let manifest = dir.join("replay.toml");
    std::fs::write(&manifest, MANIFEST).unwrap();
    let out = dir.join(name);
    let mut c = Command::new(env!("CARGO_BIN_EXE_lintel"));
    c.current_dir(root())
        .arg("run")
        .arg("-q")
        .arg("--manifest")
        .arg(&manifest)
        .arg("--recording")
        .arg(recording)
        .arg("--out")
        .arg(&out)
        .args(flags);
    let o = common::output_within(&mut c, Duration::from_secs(120), Duration::from_secs(8));
    let scans = std::fs::canonicalize(out.join("latest"))
        .ok()
        .and_then(|d| std::fs::read(d.join("scan-reader.stats.json")).ok())
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .and_then(|v| v["counters"]["scans"].as_u64());
    (o, scans)
}

/// `source` rewritten with its `/scan` messages on each of `scan_topics`
/// (the other topics as they are).
fn with_scan_topics(source: &Path, out: &Path, scan_topics: &[&str]) {
    let bytes = std::fs::read(source).unwrap();
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let mut ids: HashMap<String, u16> = HashMap::new();
    let mut seq = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let topics: Vec<&str> = if m.channel.topic == "/scan" {
            scan_topics.to_vec()
        } else {
            vec![m.channel.topic.as_str()]
        };
        for topic in topics {
            let id = *ids.entry(topic.to_string()).or_insert_with(|| {
                let sid = match &m.channel.schema {
                    Some(s) => w.add_schema(&s.name, &s.encoding, &s.data).unwrap(),
                    None => 0,
                };
                w.add_channel(sid, topic, &m.channel.message_encoding, &BTreeMap::new())
                    .unwrap()
            });
            seq += 1;
            let header = mcap::records::MessageHeader {
                channel_id: id,
                sequence: seq,
                log_time: m.log_time,
                publish_time: m.publish_time,
            };
            w.write_to_known_channel(&header, &m.data).unwrap();
        }
    }
    w.finish().unwrap();
    std::fs::write(out, w.into_inner().into_inner()).unwrap();
}

/// corridor.mcap: 401 scans at 5 Hz over 80 s, from its first message on.
#[test]
fn start_offset_and_playback_duration_choose_the_scans_read() {
    let dir = tmp("offset");
    let rec = root().join("recordings/corridor.mcap");
    let (o, all) = run(&dir, "all", &rec, &[]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(all, Some(401), "{}", text(&o));

    let (o, offset) = run(&dir, "offset", &rec, &["--start-offset", "40"]);
    assert!(o.status.success(), "{}", text(&o));
    // Scans at 40.0 … 80.0 s.
    assert_eq!(offset, Some(201), "{}", text(&o));

    let (o, duration) = run(&dir, "duration", &rec, &["--playback-duration", "10"]);
    assert!(o.status.success(), "{}", text(&o));
    // Scans at 0.0 … 10.0 s.
    assert_eq!(duration, Some(51), "{}", text(&o));

    let (o, both) = run(
        &dir,
        "both",
        &rec,
        &["--start-offset", "20", "--playback-duration", "2.5"],
    );
    assert!(o.status.success(), "{}", text(&o));
    // Scans at 20.0 … 22.4 s.
    assert_eq!(both, Some(13), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A negative or NaN time is a usage error, before anything starts.
#[test]
fn negative_or_nan_times_are_usage_errors() {
    let dir = tmp("usage");
    let rec = root().join("recordings/corridor.mcap");
    for flags in [
        ["--start-offset", "-1"],
        ["--start-offset", "NaN"],
        ["--playback-duration", "-0.5"],
        ["--playback-duration", "inf"],
        ["--remap", "/base_scan"],
    ] {
        let (o, _) = run(&dir, "usage", &rec, &flags);
        assert_eq!(o.status.code(), Some(2), "{flags:?}: {}", text(&o));
        let t = text(&o);
        assert!(
            t.contains(flags[0]) && t.contains(flags[1]),
            "{flags:?}: the error names the flag and value: {t}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A robot's bag with `/base_scan`: an error naming it without a remap,
/// every scan with `--remap /base_scan:=/scan` (or `--scan-topic`).
#[test]
fn remap_makes_a_base_scan_bag_run() {
    let dir = tmp("remap");
    let bag = dir.join("base_scan.mcap");
    with_scan_topics(
        &root().join("recordings/corridor.mcap"),
        &bag,
        &["/base_scan"],
    );
    let (o, _) = run(&dir, "plain", &bag, &[]);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("/base_scan") && text(&o).contains("--remap"),
        "{}",
        text(&o)
    );
    let (o, scans) = run(&dir, "remapped", &bag, &["--remap", "/base_scan:=/scan"]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(scans, Some(401), "{}", text(&o));
    let (o, scans) = run(&dir, "chosen", &bag, &["--scan-topic", "/base_scan"]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(scans, Some(401), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Two LaserScan topics and no `/scan`: `--scan-topic` chooses; without
/// it, or with one the bag lacks, the error lists both.
#[test]
fn a_bag_with_two_laser_scan_topics_needs_scan_topic() {
    let dir = tmp("two");
    let bag = dir.join("two.mcap");
    with_scan_topics(
        &root().join("recordings/corridor.mcap"),
        &bag,
        &["/front/scan", "/rear/scan"],
    );
    for (name, flags) in [
        ("none", &[][..]),
        ("missing", &["--scan-topic", "/top/scan"][..]),
    ] {
        let (o, _) = run(&dir, name, &bag, flags);
        assert!(!o.status.success(), "{}", text(&o));
        let t = text(&o);
        assert!(
            t.contains("/front/scan") && t.contains("/rear/scan"),
            "{name}: the error lists the LaserScan topics: {t}"
        );
    }
    let (o, scans) = run(&dir, "rear", &bag, &["--scan-topic", "/rear/scan"]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(scans, Some(401), "{}", text(&o));
    // With a remap to `/scan`, that one is read without being named.
    let (o, scans) = run(&dir, "remap", &bag, &["--remap", "/front/scan:=/scan"]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(scans, Some(401), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--topics`, as `ros2 bag play --topics`: only the topics listed are
/// read. corridor.mcap has `/scan`, `/pose` and `/ground_truth`.
#[test]
fn topics_replays_only_the_topics_listed() {
    let dir = tmp("topics");
    let rec = root().join("recordings/corridor.mcap");
    let (o, scans) = run(&dir, "both", &rec, &["--topics", "/scan", "/pose"]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(scans, Some(401), "{}", text(&o));
    // Names are separated by spaces, as for ros2 bag play: a comma is a
    // usage error, not a topic.
    let (o, _) = run(&dir, "comma", &rec, &["--topics", "/pose,/scan"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));

    // Without `/pose` the scans have no pose: the reader says so (the
    // topic left out is really not read).
    let (o, _) = run(&dir, "no-pose", &rec, &["--topics", "/scan"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("no pose"), "{}", text(&o));

    // Without the scan topic nothing would be replayed: a usage error.
    let (o, _) = run(
        &dir,
        "no-scan",
        &rec,
        &["--topics", "/pose", "/ground_truth"],
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("--topics /pose /ground_truth") && t.contains("`/scan` is not among them"),
        "{t}"
    );
    assert!(
        !dir.join("no-scan").exists(),
        "nothing was started before the usage error"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--topics` names topics as recorded, before `--remap` (as ros2 bag play).
#[test]
fn topics_are_named_as_recorded_before_remap() {
    let dir = tmp("topics-remap");
    let bag = dir.join("base_scan.mcap");
    with_scan_topics(
        &root().join("recordings/corridor.mcap"),
        &bag,
        &["/base_scan"],
    );
    let remap = ["--remap", "/base_scan:=/scan"];
    let (o, scans) = run(
        &dir,
        "recorded",
        &bag,
        &[&remap[..], &["--topics", "/base_scan", "/pose"]].concat(),
    );
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(scans, Some(401), "{}", text(&o));
    let (o, _) = run(
        &dir,
        "renamed",
        &bag,
        &[&remap[..], &["--topics", "/scan", "/pose"]].concat(),
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("`/base_scan` is not among them"),
        "{}",
        text(&o)
    );
    // A topic name with a space is a usage error.
    let (o, _) = run(&dir, "bad", &bag, &["--topics", "/a b"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A rosbag2 folder of `mcap_bytes` compressed as rosbag2 does: `file`
/// (the file zstd-compressed whole) or `message` (each message's data).
fn zstd_bag(dir: &Path, name: &str, mcap_bytes: &[u8], mode: &str) -> PathBuf {
    let bag = dir.join(name);
    std::fs::create_dir_all(&bag).unwrap();
    let file = if mode == "file" {
        let plain = dir.join(format!("{name}.mcap"));
        std::fs::write(&plain, mcap_bytes).unwrap();
        recordings::compress_file(&plain, &bag.join(format!("{name}_0.mcap.zstd"))).unwrap();
        format!("{name}_0.mcap.zstd")
    } else {
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .create(Cursor::new(Vec::new()))
            .unwrap();
        let mut ids: HashMap<u16, u16> = HashMap::new();
        for m in mcap::MessageStream::new(mcap_bytes).unwrap() {
            let m = m.unwrap();
            let id = *ids.entry(m.channel.id).or_insert_with(|| {
                let sid = match &m.channel.schema {
                    Some(s) => w.add_schema(&s.name, &s.encoding, &s.data).unwrap(),
                    None => 0,
                };
                w.add_channel(
                    sid,
                    &m.channel.topic,
                    &m.channel.message_encoding,
                    &BTreeMap::new(),
                )
                .unwrap()
            });
            let header = mcap::records::MessageHeader {
                channel_id: id,
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
            };
            w.write_to_known_channel(&header, &recordings::compress_message(&m.data))
                .unwrap();
        }
        w.finish().unwrap();
        std::fs::write(
            bag.join(format!("{name}_0.mcap")),
            w.into_inner().into_inner(),
        )
        .unwrap();
        format!("{name}_0.mcap")
    };
    std::fs::write(
        bag.join("metadata.yaml"),
        format!("rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  compression_format: zstd\n  compression_mode: {}\n  relative_file_paths:\n    - {file}\n", mode.to_uppercase()),
    )
    .unwrap();
    bag
}

/// zstd-compressed bags of both of rosbag2's modes replay through the
/// scan-reader process as the plain file does, `--topics` and all.
#[test]
fn compressed_bags_replay_as_the_plain_file() {
    let dir = tmp("zstd");
    let bytes = std::fs::read(root().join("recordings/corridor.mcap")).unwrap();
    for mode in ["file", "message"] {
        let bag = zstd_bag(&dir, &format!("corridor_{mode}"), &bytes, mode);
        let (o, scans) = run(&dir, mode, &bag, &[]);
        assert!(o.status.success(), "{mode}: {}", text(&o));
        assert_eq!(scans, Some(401), "{mode}: {}", text(&o));
        let (o, scans) = run(
            &dir,
            &format!("{mode}-topics"),
            &bag,
            &["--topics", "/scan", "/pose", "--start-offset", "40"],
        );
        assert!(o.status.success(), "{mode}: {}", text(&o));
        assert_eq!(scans, Some(201), "{mode}: {}", text(&o));
    }
    // Left without its metadata's compression, the message-mode bag's
    // scans do not decode: the zstd mode is what made it read.
    let bag = dir.join("corridor_message");
    let yaml = std::fs::read_to_string(bag.join("metadata.yaml")).unwrap();
    std::fs::write(
        bag.join("metadata.yaml"),
        yaml.replace("compression_mode: MESSAGE", "compression_mode: NONE"),
    )
    .unwrap();
    let (o, _) = run(&dir, "undeclared", &bag, &[]);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("cannot decode"), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&dir);
}
