//! Issue 22: a bag folder of lintel's MCAP, and of the same messages in
//! rosbag2's sqlite3 storage, decodes with Python's `rosbags` (an
//! implementation of rosbag2 independent of ROS): same LaserScan count, same
//! ranges. Needs `LINTEL_PYTHON` naming an interpreter with
//! `pip install rosbags`; skipped with a note when it is unset.

use std::path::Path;
use std::process::Command;

use recordings::carmen::CarmenTimestamps;
use recordings::mcap_io::WriterOptions;

const SCANS: usize = 23;

fn carmen_log(path: &Path) {
    let mut text = String::new();
    for i in 0..SCANS {
        let ranges: Vec<String> = (0..181)
            .map(|k| format!("{:.2}", 1.0 + ((k * 7 + i) % 31) as f64 * 0.25))
            .collect();
        let t = 50.0 + i as f64 * 0.1;
        let (x, y, th) = (0.1 * i as f64, 0.02 * i as f64, 0.01 * i as f64);
        text.push_str(&format!(
            "FLASER 181 {} {x} {y} {th} {x} {y} {th} {t:.3} host {t:.3}\n",
            ranges.join(" ")
        ));
    }
    std::fs::write(path, text).unwrap();
}

/// `metadata.yaml` as rosbag2 writes it (version 5), which `rosbags` checks;
/// `compression`: "" or `zstd` with its mode (`file`, `message`).
fn metadata(
    storage: &str,
    file: &str,
    messages: &[mcap::Message],
    compression: (&str, &str),
) -> String {
    let start = messages.iter().map(|m| m.log_time).min().unwrap();
    let end = messages.iter().map(|m| m.log_time).max().unwrap();
    let mut topics: Vec<(String, String, usize)> = Vec::new();
    for m in messages {
        let name = m.channel.schema.as_ref().unwrap().name.clone();
        match topics.iter_mut().find(|t| t.0 == m.channel.topic) {
            Some(t) => t.2 += 1,
            None => topics.push((m.channel.topic.clone(), name, 1)),
        }
    }
    let mut y = format!(
        "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: {storage}\n  duration:\n    nanoseconds: {}\n  starting_time:\n    nanoseconds_since_epoch: {start}\n  message_count: {}\n  topics_with_message_count:\n",
        end - start,
        messages.len()
    );
    for (topic, type_name, n) in &topics {
        y.push_str(&format!(
            "    - topic_metadata:\n        name: {topic}\n        type: {type_name}\n        serialization_format: cdr\n        offered_qos_profiles: \"\"\n      message_count: {n}\n"
        ));
    }
    y.push_str(&format!(
        "  compression_format: \"{}\"\n  compression_mode: \"{}\"\n  relative_file_paths:\n    - {file}\n  files:\n    - path: {file}\n      starting_time:\n        nanoseconds_since_epoch: {start}\n      duration:\n        nanoseconds: {}\n      message_count: {}\n",
        compression.0,
        compression.1,
        end - start,
        messages.len()
    ));
    y
}

fn write_db3(path: &Path, messages: &[mcap::Message]) {
    write_db3_with(path, messages, |d| d.to_vec())
}

/// [`write_db3`] with each message's data as `data` makes it.
fn write_db3_with(path: &Path, messages: &[mcap::Message], data: impl Fn(&[u8]) -> Vec<u8>) {
    let conn = rusqlite::Connection::open(path).unwrap();
    conn.execute_batch(
        "CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
         INSERT INTO schema VALUES (3, 'humble');
         CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, metadata TEXT NOT NULL);
         CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
         CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL, data BLOB NOT NULL);
         CREATE INDEX timestamp_idx ON messages (timestamp ASC);",
    )
    .unwrap();
    for m in messages {
        let name = &m.channel.schema.as_ref().unwrap().name;
        conn.execute(
            "INSERT OR IGNORE INTO topics VALUES (?1, ?2, ?3, 'cdr', '')",
            rusqlite::params![m.channel.id, m.channel.topic, name],
        )
        .unwrap();
        conn.execute(
            "INSERT INTO messages(topic_id, timestamp, data) VALUES (?1, ?2, ?3)",
            rusqlite::params![m.channel.id, m.log_time as i64, data(&m.data)],
        )
        .unwrap();
    }
}

const CHECK: &str = r#"
import json, sys
from pathlib import Path
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
typestore = get_typestore(Stores.ROS2_HUMBLE)
count, first = 0, None
with Reader(Path(sys.argv[1])) as reader:
    scans = [c for c in reader.connections if c.topic == '/scan']
    for connection, _, raw in reader.messages(connections=scans):
        msg = typestore.deserialize_cdr(raw, connection.msgtype)
        if first is None:
            first = [float(r) for r in msg.ranges]
        count += 1
print(json.dumps({"count": count, "ranges": first}))
"#;

#[test]
fn python_rosbags_reads_lintel_bags_in_mcap_and_sqlite3() {
    let Ok(py) = std::env::var("LINTEL_PYTHON") else {
        eprintln!(
            "skipped: LINTEL_PYTHON is unset (set it to a Python with `pip install rosbags` to check bags with the rosbags package)"
        );
        return;
    };
    let probe = Command::new(&py).args(["-c", "import rosbags"]).output();
    match probe {
        Ok(o) if o.status.success() => {}
        Ok(o) => panic!(
            "Python `{py}` lacks rosbags ({}): run `pip install rosbags` in it",
            String::from_utf8_lossy(&o.stderr).trim()
        ),
        Err(e) => panic!("cannot run Python `{py}`: {e}"),
    }
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("small.log");
    carmen_log(&log);
    let mcap_file = dir.path().join("small.mcap");
    recordings::convert_carmen_to_mcap(
        &log,
        &mcap_file,
        WriterOptions::default(),
        CarmenTimestamps::Log,
    )
    .unwrap();
    let first = recordings::read_carmen_log(&log).unwrap().scans[0]
        .ranges
        .clone();
    let bytes = std::fs::read(&mcap_file).unwrap();
    let messages: Vec<mcap::Message> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .collect();

    check_with_rosbags(&py, dir.path(), &first, &messages);
}

/// A bag of `messages` in each storage and each of rosbag2's zstd modes:
/// lintel reads it, and so does `rosbags`.
fn check_with_rosbags(py: &str, dir: &Path, first: &[f32], messages: &[mcap::Message]) {
    let mcap_file = dir.join("small.mcap");
    for (storage, mode) in [
        ("mcap", ""),
        ("sqlite3", ""),
        ("mcap", "file"),
        ("sqlite3", "file"),
        ("sqlite3", "message"),
    ] {
        let bag = dir.join(format!("bag_{storage}_{mode}"));
        std::fs::create_dir_all(&bag).unwrap();
        let mut file = if storage == "mcap" {
            std::fs::copy(&mcap_file, bag.join("bag_0.mcap")).unwrap();
            "bag_0.mcap".to_string()
        } else if mode == "message" {
            write_db3_with(
                &bag.join("bag_0.db3"),
                messages,
                recordings::compress_message,
            );
            "bag_0.db3".to_string()
        } else {
            write_db3(&bag.join("bag_0.db3"), messages);
            "bag_0.db3".to_string()
        };
        if mode == "file" {
            let plain = bag.join(&file);
            let bytes = std::fs::read(&plain).unwrap();
            file.push_str(".zstd");
            std::fs::write(bag.join(&file), zstd::encode_all(&bytes[..], 3).unwrap()).unwrap();
            std::fs::remove_file(plain).unwrap();
        }
        let compression = if mode.is_empty() { "" } else { "zstd" };
        std::fs::write(
            bag.join("metadata.yaml"),
            metadata(storage, &file, messages, (compression, mode)),
        )
        .unwrap();
        let storage = format!("{storage} {mode}");
        let storage = storage.trim();
        // lintel reads it back too.
        let read: Result<Vec<_>, _> =
            recordings::McapScanReader::open_bag(&bag, &Default::default(), Default::default())
                .unwrap()
                .collect();
        assert_eq!(read.unwrap().len(), SCANS, "{storage}");

        let out = Command::new(py)
            .args(["-c", CHECK])
            .arg(&bag)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "rosbags failed on the {storage} bag:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["count"], SCANS, "{storage}: {v}");
        let ranges: Vec<f32> = v["ranges"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r.as_f64().unwrap() as f32)
            .collect();
        assert_eq!(ranges, first, "{storage}: the first scan's ranges");
    }
}
