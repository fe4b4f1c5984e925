//! Issue 22: a recording whose poses come from a transform tree (`/tf` map →
//! odom → base_link, `/tf_static` base_link → laser), as a real robot's
//! after SLAM, segments and runs like the `/pose` recording of the same
//! trajectory.
//!
//! The service binaries must be built next to `lintel`
//! (`cargo build --release --workspace`).

mod common;
use common::text;

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

use recordings::mcap_io::ros2::{self, Header, LaserScanMsg, Time, TransformStamped};
use recordings::tf::Transform3;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lintel-tf-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn lintel(args: &[&str]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lintel"));
    c.current_dir(root()).args(args);
    common::output_within(&mut c, Duration::from_secs(120), Duration::from_secs(8))
}

fn transform(parent: &str, child: &str, t: u64, tr: Transform3) -> TransformStamped {
    TransformStamped {
        header: Header {
            stamp: Time::from_ns(t).unwrap(),
            frame_id: parent.into(),
        },
        child_frame_id: child.into(),
        transform: tr.into(),
    }
}

/// The scans of `source` (posed from its `/pose`) rewritten as a robot's
/// bag: map → odom at 2 Hz (a drift linear in time), odom → base_link at
/// every scan, base_link → laser static and written after the first scans.
fn write_tree_bag(source: &Path, out: &Path) -> usize {
    let scans: Vec<recordings::LaserScan> =
        recordings::McapScanReader::open(source, &Default::default())
            .unwrap()
            .map(|s| s.unwrap())
            .collect();
    let t0 = scans[0].stamp_ns;
    let drift = |t: u64| {
        let s = (t as f64 - t0 as f64) / 1e9;
        Transform3::planar(0.2 * s, -0.1 * s, 0.01 * s)
    };
    let mount = Transform3::planar(0.3, 0.0, 0.05);
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let mut channel = |topic: &str, name: &str, def: String| {
        let sid = w.add_schema(name, "ros2msg", def.as_bytes()).unwrap();
        w.add_channel(sid, topic, "cdr", &BTreeMap::new()).unwrap()
    };
    let scan_ch = channel("/scan", ros2::LASER_SCAN, ros2::laser_scan_schema());
    let tf_ch = channel("/tf", ros2::TF_MESSAGE, ros2::tf_message_schema());
    let static_ch = channel("/tf_static", ros2::TF_MESSAGE, ros2::tf_message_schema());
    let mut seq = 0;
    let mut put = |w: &mut mcap::Writer<Cursor<Vec<u8>>>, ch: u16, t: u64, data: Vec<u8>| {
        seq += 1;
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: seq,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&header, &data).unwrap();
    };
    let tf_msg = |list: Vec<TransformStamped>| {
        ros2::to_cdr(&ros2::TfMessage { transforms: list }, 256).unwrap()
    };
    let last = scans.last().unwrap().stamp_ns;
    let mut next_map = t0;
    for (i, s) in scans.iter().enumerate() {
        let t = s.stamp_ns;
        if i == 5 {
            put(
                &mut w,
                static_ch,
                t,
                tf_msg(vec![transform("base_link", "laser", 0, mount)]),
            );
        }
        while next_map <= t + 500_000_000 && next_map <= last + 500_000_000 {
            put(
                &mut w,
                tf_ch,
                next_map,
                tf_msg(vec![transform("map", "odom", next_map, drift(next_map))]),
            );
            next_map += 500_000_000;
        }
        let laser = Transform3::planar(s.pose.x, s.pose.y, s.pose.theta);
        let base = drift(t).inverse().compose(&laser).compose(&mount.inverse());
        put(
            &mut w,
            tf_ch,
            t,
            tf_msg(vec![transform("odom", "base_link", t, base)]),
        );
        let n = s.ranges.len();
        let msg = LaserScanMsg {
            header: Header {
                stamp: Time::from_ns(t).unwrap(),
                frame_id: "laser".into(),
            },
            angle_min: s.angle_min,
            angle_max: s.angle_min + s.angle_increment * n.saturating_sub(1) as f32,
            angle_increment: s.angle_increment,
            time_increment: 0.0,
            scan_time: 0.0,
            range_min: s.range_min,
            range_max: s.range_max,
            ranges: s.ranges.clone(),
            intensities: vec![],
        };
        put(&mut w, scan_ch, t, ros2::to_cdr(&msg, 64 + 4 * n).unwrap());
    }
    w.finish().unwrap();
    std::fs::write(out, w.into_inner().into_inner()).unwrap();
    scans.len()
}

fn segments(labels: &Path) -> Vec<serde_json::Value> {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(labels).unwrap()).unwrap();
    v["segments"].as_array().unwrap().clone()
}

/// Same segments: same count, ids and end points to 1e-6 m.
fn assert_same_segments(a: &[serde_json::Value], b: &[serde_json::Value]) {
    assert_eq!(a.len(), b.len());
    assert!(!a.is_empty());
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x["id"], y["id"]);
        for k in ["x1", "y1", "x2", "y2"] {
            let (p, q) = (x[k].as_f64().unwrap(), y[k].as_f64().unwrap());
            assert!((p - q).abs() < 1e-6, "{k}: {x} vs {y}");
        }
        if let (Some(p), Some(q)) = (x.get("label"), y.get("label")) {
            assert_eq!(p, q, "{x} vs {y}");
        }
    }
}

#[test]
fn a_robot_tree_bag_segments_and_runs_like_its_pose_twin() {
    let dir = tmp("tree");
    let source = root().join("recordings/corridor.mcap");
    let bag = dir.join("corridor-tree.mcap");
    let n = write_tree_bag(&source, &bag);
    assert!(n > 50);

    let (a, b) = (dir.join("seg-pose"), dir.join("seg-tree"));
    for (input, out) in [(&source, &a), (&bag, &b)] {
        let o = lintel(&[
            "segment",
            input.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            // the source is simulated (strict by default), its robot-shaped
            // twin has no ground truth: compare them with one profile
            "--profile",
            "default",
        ]);
        assert!(o.status.success(), "{}", text(&o));
        assert!(!text(&o).contains("left out"), "{}", text(&o));
    }
    assert_same_segments(
        &segments(&a.join("labels.json")),
        &segments(&b.join("labels.json")),
    );

    let (a, b) = (dir.join("run-pose"), dir.join("run-tree"));
    for (input, out) in [(&source, &a), (&bag, &b)] {
        let o = lintel(&[
            "run",
            "-q",
            "--recording",
            input.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--segmenter-profile",
            "default",
        ]);
        assert!(o.status.success(), "{}", text(&o));
    }
    let latest = |out: &Path| std::fs::canonicalize(out.join("latest")).expect("a run directory");
    let reader: serde_json::Value =
        serde_json::from_slice(&std::fs::read(latest(&b).join("scan-reader.stats.json")).unwrap())
            .unwrap();
    assert_eq!(
        reader["outputs"]["scans"]["batches"], n,
        "every scan replayed"
    );
    assert_same_segments(
        &segments(&latest(&a).join("labels.json")),
        &segments(&latest(&b).join("labels.json")),
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `lintel run --fixed-frame` reaches the scan reader: the tree's own root
/// works, and a frame the tree does not have is a clear error.
#[test]
fn run_takes_the_fixed_frame() {
    let dir = tmp("fixed-frame");
    let bag = dir.join("corridor-tree.mcap");
    write_tree_bag(&root().join("recordings/corridor.mcap"), &bag);
    let run = |frame: &str| {
        lintel(&[
            "run",
            "-q",
            "--recording",
            bag.to_str().unwrap(),
            "--fixed-frame",
            frame,
            "--out",
            dir.join(format!("run-{frame}")).to_str().unwrap(),
        ])
    };
    let o = run("map");
    assert!(o.status.success(), "{}", text(&o));
    let o = run("nowhere");
    assert!(!o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("nowhere"),
        "the error names the frame: {}",
        text(&o)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A rosbag2 recording given as its folder (`metadata.yaml` and one MCAP
/// file, as `ros2 bag record` writes it) runs like the file itself; before,
/// the scan reader failed with "Is a directory".
#[test]
fn a_bag_folder_runs_like_its_mcap_file() {
    let dir = tmp("bag-folder");
    let bag = dir.join("corridor_bag");
    std::fs::create_dir_all(&bag).unwrap();
    let source = root().join("recordings/corridor.mcap");
    std::fs::copy(&source, bag.join("corridor_bag_0.mcap")).unwrap();
    std::fs::write(
        bag.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  version: 8\n  storage_identifier: mcap\n  relative_file_paths:\n    - corridor_bag_0.mcap\n",
    )
    .unwrap();
    let labels = |input: &Path, out: &str| {
        let out = dir.join(out);
        let o = lintel(&[
            "run",
            "-q",
            "--recording",
            input.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
        std::fs::read(
            std::fs::canonicalize(out.join("latest"))
                .unwrap()
                .join("labels.json"),
        )
        .unwrap()
    };
    assert!(
        labels(&bag, "run-bag") == labels(&source, "run-file"),
        "same labels"
    );
    let o = lintel(&["info", bag.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("/scan"), "{}", text(&o));
    // A split bag whose listed file is missing is an error naming it.
    std::fs::write(
        bag.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  storage_identifier: mcap\n  relative_file_paths:\n    - corridor_bag_0.mcap\n    - corridor_bag_1.mcap\n",
    )
    .unwrap();
    let o = lintel(&["info", bag.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("`corridor_bag_1.mcap` is not in the folder"),
        "{}",
        text(&o)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The messages of `source` written as a rosbag2 folder of `parts` files of
/// `storage` (`mcap` or `sqlite3`), cut at even message counts.
fn write_split_bag(source: &Path, folder: &Path, storage: &str, parts: usize) {
    std::fs::create_dir_all(folder).unwrap();
    let bytes = std::fs::read(source).unwrap();
    let messages: Vec<mcap::Message> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    let per = messages.len().div_ceil(parts);
    let mut listed = String::new();
    for (k, part) in messages.chunks(per).enumerate() {
        let ext = if storage == "mcap" { "mcap" } else { "db3" };
        let name = format!("part_{k}.{ext}");
        let path = folder.join(&name);
        listed.push_str(&format!("    - {name}\n"));
        if storage == "mcap" {
            let mut w = mcap::WriteOptions::new()
                .profile("ros2")
                .create(Cursor::new(Vec::new()))
                .unwrap();
            for m in part {
                w.write(m).unwrap();
            }
            w.finish().unwrap();
            std::fs::write(&path, w.into_inner().into_inner()).unwrap();
            continue;
        }
        let conn = rusqlite::Connection::open(&path).unwrap();
        conn.execute_batch(
            "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
             CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL, data BLOB NOT NULL);",
        )
        .unwrap();
        let tx = conn.unchecked_transaction().unwrap();
        for m in part {
            let schema = m
                .channel
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default();
            tx.execute(
                "INSERT OR IGNORE INTO topics VALUES (?1, ?2, ?3, ?4, '')",
                rusqlite::params![
                    m.channel.id,
                    m.channel.topic,
                    schema,
                    m.channel.message_encoding
                ],
            )
            .unwrap();
            tx.execute(
                "INSERT INTO messages(topic_id, timestamp, data) VALUES (?1, ?2, ?3)",
                rusqlite::params![m.channel.id, m.log_time as i64, &m.data[..]],
            )
            .unwrap();
        }
        tx.commit().unwrap();
    }
    std::fs::write(
        folder.join("metadata.yaml"),
        format!("rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: {storage}\n  relative_file_paths:\n{listed}"),
    )
    .unwrap();
}

/// A split MCAP bag and a split sqlite3 bag (of the pose recording and of
/// its robot-tree twin) segment and run like the one file they were cut from.
#[test]
fn split_and_sqlite3_bags_segment_and_run_like_their_file() {
    let dir = tmp("split");
    let pose = root().join("recordings/corridor.mcap");
    let tree = dir.join("corridor-tree.mcap");
    write_tree_bag(&pose, &tree);
    let segment = |input: &Path, out: &str| {
        let out = dir.join(out);
        let o = lintel(&[
            "segment",
            input.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
        assert!(!text(&o).contains("left out"), "{}", text(&o));
        segments(&out.join("labels.json"))
    };
    for (name, source) in [("pose", &pose), ("tree", &tree)] {
        let want = segment(source, &format!("seg-{name}"));
        for storage in ["mcap", "sqlite3"] {
            let bag = dir.join(format!("{name}-{storage}-bag"));
            write_split_bag(source, &bag, storage, 3);
            let got = segment(&bag, &format!("seg-{name}-{storage}"));
            assert_same_segments(&want, &got);
            let o = lintel(&["info", bag.to_str().unwrap()]);
            assert!(o.status.success(), "{}", text(&o));
            assert!(
                text(&o).contains(&format!("storage:   {storage}, 3 file(s)")),
                "{}",
                text(&o)
            );
        }
    }
    let run = |input: &Path, out: &str| {
        let out = dir.join(out);
        let o = lintel(&[
            "run",
            "-q",
            "--recording",
            input.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
        segments(
            &std::fs::canonicalize(out.join("latest"))
                .unwrap()
                .join("labels.json"),
        )
    };
    assert_same_segments(
        &run(&tree, "run-tree"),
        &run(&dir.join("tree-sqlite3-bag"), "run-tree-sqlite3"),
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The smallest real log (`orebro`, 237 scans) converted with a pose per
/// scan and as a robot's tree (`--tf-tree`) segments into the same map: the
/// same segments, end points within 2 cm (measured: 3e-14 m, as the log's
/// odometry fields repeat its corrected poses and it states no laser mount).
#[test]
fn a_real_log_converted_as_a_tree_segments_like_its_pose_conversion() {
    let log = root().join("../shared/datasets/carmen/orebro.log.gz");
    assert!(
        log.exists(),
        "dataset {} is missing (the real CARMEN logs live in ../shared/datasets/carmen)",
        log.display()
    );
    let dir = tmp("real-tree");
    let mut maps = Vec::new();
    for (name, extra) in [("pose", None), ("tree", Some("--tf-tree"))] {
        let mcap = dir.join(format!("orebro-{name}.mcap"));
        let mut args = vec!["convert", "carmen"];
        args.extend(extra);
        args.extend([log.to_str().unwrap(), mcap.to_str().unwrap()]);
        let o = lintel(&args);
        assert!(o.status.success(), "{}", text(&o));
        let out = dir.join(format!("seg-{name}"));
        let o = lintel(&[
            "segment",
            mcap.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
        assert!(!text(&o).contains("left out"), "{}", text(&o));
        maps.push(segments(&out.join("labels.json")));
    }
    let (a, b) = (&maps[0], &maps[1]);
    assert_eq!(a.len(), b.len());
    let mut worst = 0f64;
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x["id"], y["id"]);
        for (px, py) in [("x1", "y1"), ("x2", "y2")] {
            let d = (x[px].as_f64().unwrap() - y[px].as_f64().unwrap())
                .hypot(x[py].as_f64().unwrap() - y[py].as_f64().unwrap());
            worst = worst.max(d);
        }
    }
    eprintln!(
        "orebro: {} segments, end points within {worst:.3e} m",
        a.len()
    );
    assert!(worst < 0.02, "end points {worst} m apart");
    let _ = std::fs::remove_dir_all(&dir);
}
