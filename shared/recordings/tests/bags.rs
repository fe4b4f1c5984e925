//! Issue 22: rosbag2 recordings as robots record them. A bag split into
//! several files, and the sqlite3 storage (`.db3`, one file or split), yield
//! exactly the scans and poses of the same messages in one MCAP file.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use recordings::bag::{read_recording_summary, resolve_bag};
use recordings::mcap_io::ros2::{
    self, Header, LaserScanMsg, Pose, PoseStampedMsg, Quaternion, Time, TransformStamped,
};
use recordings::mcap_io::{McapScanReader, ReadStats, ScanTopics, TfOptions};
use recordings::tf::Transform3;
use recordings::{LaserScan, RecordingError};

/// One message of a fixture: topic, type, log time, CDR bytes.
#[derive(Clone)]
struct Msg {
    topic: &'static str,
    type_name: &'static str,
    log_time: u64,
    data: Vec<u8>,
}

const T0: u64 = 1_700_000_000_000_000_000;
const MS: u64 = 1_000_000;

fn stamp(t: u64) -> Time {
    Time::from_ns(t).unwrap()
}

fn scan(t: u64, i: usize) -> Msg {
    let ranges: Vec<f32> = (0..90).map(|k| 2.0 + ((k + i) % 17) as f32 * 0.1).collect();
    let msg = LaserScanMsg {
        header: Header {
            stamp: stamp(t),
            frame_id: "laser".into(),
        },
        angle_min: -1.5,
        angle_max: -1.5 + 0.0333 * 89.0,
        angle_increment: 0.0333,
        time_increment: 0.0,
        scan_time: 0.0,
        range_min: 0.05,
        range_max: 30.0,
        ranges,
        intensities: vec![],
    };
    Msg {
        topic: "/scan",
        type_name: ros2::LASER_SCAN,
        log_time: t,
        data: ros2::to_cdr(&msg, 512).unwrap(),
    }
}

fn pose(t: u64) -> Msg {
    let s = (t - T0) as f64 / 1e9;
    let msg = PoseStampedMsg {
        header: Header {
            stamp: stamp(t),
            frame_id: "map".into(),
        },
        pose: Pose {
            position: ros2::Vector3 {
                x: 1.0 + 0.5 * s,
                y: -0.2 * s * s,
                z: 0.0,
            },
            orientation: Quaternion::from_yaw(3.0 + 0.4 * s),
        },
    };
    Msg {
        topic: "/pose",
        type_name: ros2::POSE_STAMPED,
        log_time: t,
        data: ros2::to_cdr(&msg, 128).unwrap(),
    }
}

fn transform(parent: &str, child: &str, t: u64, tr: Transform3) -> TransformStamped {
    TransformStamped {
        header: Header {
            stamp: stamp(t),
            frame_id: parent.into(),
        },
        child_frame_id: child.into(),
        transform: tr.into(),
    }
}

fn tf(topic: &'static str, t: u64, list: Vec<TransformStamped>) -> Msg {
    Msg {
        topic,
        type_name: ros2::TF_MESSAGE,
        log_time: t,
        data: ros2::to_cdr(&ros2::TfMessage { transforms: list }, 256).unwrap(),
    }
}

/// Scans at 10 Hz, `/pose` at 2 Hz between them: every scan interpolates.
fn pose_recording() -> Vec<Msg> {
    let mut out = Vec::new();
    for i in 0..40u64 {
        let t = T0 + i * 100 * MS;
        if i % 5 == 0 {
            out.push(pose(t + 20 * MS));
        }
        if i > 0 {
            out.push(scan(t + 50 * MS, i as usize));
        }
    }
    out
}

/// A robot's tree: `/tf_static` base_link → laser once at the start, map →
/// odom at 2 Hz, odom → base_link with every scan.
fn tree_recording() -> Vec<Msg> {
    let mount = Transform3::planar(0.3, 0.05, 0.1);
    let mut out = vec![tf(
        "/tf_static",
        T0,
        vec![transform("base_link", "laser", T0, mount)],
    )];
    for i in 0..40u64 {
        let t = T0 + i * 100 * MS;
        let s = (i as f64) / 10.0;
        if i % 5 == 0 {
            let drift = Transform3::planar(0.1 * s, -0.05 * s, 0.02 * s);
            out.push(tf("/tf", t, vec![transform("map", "odom", t, drift)]));
        }
        let base = Transform3::planar(s, 0.3 * s, 0.2 * s);
        out.push(tf("/tf", t, vec![transform("odom", "base_link", t, base)]));
        if i > 0 && i < 36 {
            out.push(scan(t - 30 * MS, i as usize));
        }
    }
    out
}

fn schema_of(type_name: &str) -> String {
    match type_name {
        ros2::LASER_SCAN => ros2::laser_scan_schema(),
        ros2::POSE_STAMPED => ros2::pose_stamped_schema(),
        _ => ros2::tf_message_schema(),
    }
}

fn write_mcap(path: &Path, messages: &[Msg]) {
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let mut channels: BTreeMap<&str, u16> = BTreeMap::new();
    for (seq, m) in messages.iter().enumerate() {
        let id = match channels.get(m.topic) {
            Some(id) => *id,
            None => {
                let def = schema_of(m.type_name);
                let sid = w
                    .add_schema(m.type_name, "ros2msg", def.as_bytes())
                    .unwrap();
                let id = w
                    .add_channel(sid, m.topic, "cdr", &BTreeMap::new())
                    .unwrap();
                channels.insert(m.topic, id);
                id
            }
        };
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: seq as u32,
            log_time: m.log_time,
            publish_time: m.log_time,
        };
        w.write_to_known_channel(&header, &m.data).unwrap();
    }
    w.finish().unwrap();
    std::fs::write(path, w.into_inner().into_inner()).unwrap();
}

/// A `.db3` as rosbag2's sqlite3 plugin writes it. The rows go in out of
/// timestamp order (as a recorder's arrivals may): the reader sorts.
fn write_db3(path: &Path, messages: &[Msg]) {
    let conn = rusqlite::Connection::open(path).unwrap();
    conn.execute_batch(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
         CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL, data BLOB NOT NULL);
         CREATE INDEX timestamp_idx ON messages (timestamp ASC);",
    )
    .unwrap();
    let mut ids: BTreeMap<&str, i64> = BTreeMap::new();
    for m in messages {
        if !ids.contains_key(m.topic) {
            let id = ids.len() as i64 + 1;
            conn.execute(
                "INSERT INTO topics VALUES (?1, ?2, ?3, 'cdr', '')",
                rusqlite::params![id, m.topic, m.type_name],
            )
            .unwrap();
            ids.insert(m.topic, id);
        }
    }
    let mut order: Vec<usize> = (0..messages.len()).collect();
    // Neighbours of different times swapped; equal times keep their order.
    for i in (1..order.len()).step_by(3) {
        if messages[order[i - 1]].log_time != messages[order[i]].log_time {
            order.swap(i - 1, i);
        }
    }
    let tx = conn.unchecked_transaction().unwrap();
    for i in order {
        let m = &messages[i];
        tx.execute(
            "INSERT INTO messages(id, topic_id, timestamp, data) VALUES (?1, ?2, ?3, ?4)",
            rusqlite::params![i as i64 + 1, ids[m.topic], m.log_time as i64, m.data],
        )
        .unwrap();
    }
    tx.commit().unwrap();
}

/// A rosbag2 folder of `messages` cut at `cuts` (message indices) into
/// files `<name>_<k>.<ext>`, listed in `metadata.yaml`.
fn write_bag(dir: &Path, name: &str, storage: &str, messages: &[Msg], cuts: &[usize]) -> PathBuf {
    let folder = dir.join(name);
    std::fs::create_dir_all(&folder).unwrap();
    let ext = if storage == "mcap" { "mcap" } else { "db3" };
    let mut bounds = vec![0];
    bounds.extend_from_slice(cuts);
    bounds.push(messages.len());
    let mut listed = String::new();
    for (k, w) in bounds.windows(2).enumerate() {
        let file = format!("{name}_{k}.{ext}");
        let part = &messages[w[0]..w[1]];
        if storage == "mcap" {
            write_mcap(&folder.join(&file), part);
        } else {
            write_db3(&folder.join(&file), part);
        }
        listed.push_str(&format!("    - {file}\n"));
    }
    std::fs::write(
        folder.join("metadata.yaml"),
        format!(
            "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: {storage}\n  relative_file_paths:\n{listed}"
        ),
    )
    .unwrap();
    folder
}

fn read(path: &Path) -> (Vec<LaserScan>, ReadStats) {
    let mut reader =
        McapScanReader::open_bag(path, &ScanTopics::default(), TfOptions::default()).unwrap();
    let scans: Vec<LaserScan> = reader
        .by_ref()
        .map(|s| s.unwrap_or_else(|e| panic!("{}: {e}", path.display())))
        .collect();
    (scans, reader.stats())
}

/// The cut points: after each scan message that is followed by a pose (or
/// transform) message, so scans wait across files for their next pose.
fn cuts_between_scan_and_pose(messages: &[Msg], every: usize) -> Vec<usize> {
    let mut cuts: Vec<usize> = (1..messages.len())
        .filter(|&i| messages[i - 1].topic == "/scan" && messages[i].topic != "/scan")
        .collect();
    cuts = cuts.into_iter().step_by(every).skip(1).collect();
    assert!(cuts.len() >= 2, "a split into three files or more");
    cuts
}

#[test]
fn a_split_bag_reads_as_its_messages_in_one_file() {
    let dir = tempfile::tempdir().unwrap();
    for (name, messages) in [("pose", pose_recording()), ("tree", tree_recording())] {
        let one = dir.path().join(format!("{name}.mcap"));
        write_mcap(&one, &messages);
        let (want, want_stats) = read(&one);
        assert!(want.len() >= 30, "{name}: {} scans", want.len());
        assert_eq!(want_stats.scans_without_transform, 0, "{name}");
        let cuts = cuts_between_scan_and_pose(&messages, 2);
        let split = write_bag(
            dir.path(),
            &format!("{name}_split"),
            "mcap",
            &messages,
            &cuts,
        );
        let (got, got_stats) = read(&split);
        assert_eq!(got, want, "{name}: same scans and poses");
        assert_eq!(got_stats, want_stats, "{name}");

        // `lintel info`'s numbers: counts summed, first to last message.
        let files = resolve_bag(&split).unwrap();
        assert_eq!(files.files.len(), cuts.len() + 1);
        let summed = read_recording_summary(&files).unwrap();
        let whole = recordings::read_summary(&one).unwrap();
        assert_eq!(summed.message_count, whole.message_count, "{name}");
        assert_eq!(
            (summed.start_time_ns, summed.end_time_ns),
            (whole.start_time_ns, whole.end_time_ns)
        );
        let counts = |s: &recordings::McapSummary| {
            s.channels
                .iter()
                .map(|c| (c.topic.clone(), c.message_count))
                .collect::<Vec<_>>()
        };
        assert_eq!(counts(&summed), counts(&whole), "{name}");
    }
}

#[test]
fn the_static_transform_of_the_first_file_holds_in_the_next() {
    let dir = tempfile::tempdir().unwrap();
    let messages = tree_recording();
    assert_eq!(messages[0].topic, "/tf_static");
    let split = write_bag(dir.path(), "latched", "mcap", &messages, &[5]);
    let (scans, stats) = read(&split);
    assert_eq!(stats.scans_without_transform, 0);
    assert_eq!(scans.len(), 35);
}

#[test]
fn a_sqlite3_bag_reads_as_its_mcap_twin() {
    let dir = tempfile::tempdir().unwrap();
    for (name, messages) in [("pose", pose_recording()), ("tree", tree_recording())] {
        let one = dir.path().join(format!("{name}.mcap"));
        write_mcap(&one, &messages);
        let (want, want_stats) = read(&one);

        // A plain .db3 file, and a bag folder of one.
        let db3 = dir.path().join(format!("{name}.db3"));
        write_db3(&db3, &messages);
        let (got, stats) = read(&db3);
        assert_eq!(got, want, "{name}: same scans and poses from the .db3");
        assert_eq!(stats, want_stats, "{name}");
        let folder = write_bag(
            dir.path(),
            &format!("{name}_db3"),
            "sqlite3",
            &messages,
            &[],
        );
        assert_eq!(read(&folder).0, want, "{name}: a sqlite3 bag folder");

        // Split sqlite3 bags, too.
        let cuts = cuts_between_scan_and_pose(&messages, 3);
        let split = write_bag(
            dir.path(),
            &format!("{name}_db3_split"),
            "sqlite3",
            &messages,
            &cuts,
        );
        assert_eq!(read(&split).0, want, "{name}: a split sqlite3 bag");

        let summed = read_recording_summary(&resolve_bag(&split).unwrap()).unwrap();
        let whole = recordings::read_summary(&one).unwrap();
        assert_eq!(summed.message_count, whole.message_count);
        assert_eq!(
            (summed.start_time_ns, summed.end_time_ns),
            (whole.start_time_ns, whole.end_time_ns)
        );
        let scans = summed.channel("/scan").unwrap();
        assert_eq!(scans.schema_name, ros2::LASER_SCAN);
        assert_eq!(scans.message_count, want.len() as u64);
    }
}

fn open_error(path: &Path) -> RecordingError {
    match McapScanReader::open_bag(path, &ScanTopics::default(), TfOptions::default()) {
        Ok(_) => panic!("{} opened", path.display()),
        Err(e) => e,
    }
}

#[test]
fn bad_bags_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let messages = pose_recording();

    // A listed file that is not MCAP.
    let split = write_bag(dir.path(), "bad_part", "mcap", &messages, &[10]);
    let second = split.join("bad_part_1.mcap");
    std::fs::write(&second, b"not an mcap file at all").unwrap();
    let e = open_error(&split).to_string();
    assert!(
        e.contains("bad_part_1.mcap") && e.contains("not an MCAP file"),
        "{e}"
    );

    // A listed file missing.
    std::fs::remove_file(&second).unwrap();
    let e = open_error(&split).to_string();
    assert!(e.contains("`bad_part_1.mcap` is not in the folder"), "{e}");

    // A .db3 that is not SQLite.
    let not_sqlite = dir.path().join("text.db3");
    std::fs::write(
        &not_sqlite,
        "this is no database, just some words\n".repeat(100),
    )
    .unwrap();
    let e = open_error(&not_sqlite);
    assert!(matches!(e, RecordingError::Sqlite { .. }), "{e:?}");
    let e = e.to_string();
    assert!(
        e.contains("text.db3") && e.contains("not an SQLite database"),
        "{e}"
    );
    let e = read_recording_summary(&resolve_bag(&not_sqlite).unwrap()).unwrap_err();
    assert!(e.to_string().contains("not an SQLite database"), "{e}");

    // SQLite, without the `messages` table.
    let no_messages = dir.path().join("topics_only.db3");
    rusqlite::Connection::open(&no_messages)
        .unwrap()
        .execute_batch("CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT, serialization_format TEXT, offered_qos_profiles TEXT);")
        .unwrap();
    let e = open_error(&no_messages).to_string();
    assert!(
        e.contains("topics_only.db3") && e.contains("no `messages` table"),
        "{e}"
    );

    // A missing .db3 is not created by opening it.
    let missing = dir.path().join("missing.db3");
    let e = open_error(&missing).to_string();
    assert!(e.contains("missing.db3"), "{e}");
    assert!(!missing.exists());

    // A .db3 whose scan topic has another type: one error, reading goes on.
    let wrong = dir.path().join("wrong.db3");
    let mut relabelled = messages.clone();
    for m in relabelled.iter_mut().filter(|m| m.topic == "/scan") {
        m.type_name = "sensor_msgs/msg/PointCloud2";
    }
    write_db3(&wrong, &relabelled);
    let reader =
        McapScanReader::open_bag(&wrong, &ScanTopics::default(), TfOptions::default()).unwrap();
    let items: Vec<_> = reader.collect();
    assert_eq!(items.len(), 1);
    let e = items[0].as_ref().unwrap_err().to_string();
    assert!(e.contains("PointCloud2") && e.contains("wrong.db3"), "{e}");
}

/// A CARMEN log whose odometry drifts from the corrected pose linearly in
/// time (what 2 Hz map → odom samples interpolate exactly), with the laser
/// mounted off the robot's centre (stated by PARAM lines).
fn drifting_carmen_log(path: &Path, scans: usize) {
    let mount = Transform3::planar(0.25, 0.05, 0.1);
    let mut text = String::from(
        "# synthetic\nPARAM robot_frontlaser_offset 0.25 nohost 0\nPARAM robot_frontlaser_side_offset 0.05 nohost 0\nPARAM robot_frontlaser_angular_offset 0.1 nohost 0\n",
    );
    for i in 0..scans {
        let t = 100.0 + i as f64 * 0.1;
        let s = i as f64 * 0.1;
        let odom = Transform3::planar(0.4 * s, 0.1 * s * s, 0.3 * s);
        let drift = Transform3::planar(0.02 * s, -0.01 * s, 0.005 * s);
        let laser = drift.compose(&odom).compose(&mount).to_pose2();
        let ranges: Vec<String> = (0..181)
            .map(|k| format!("{:.3}", 2.0 + ((k + i) % 13) as f64 * 0.2))
            .collect();
        let o = odom.to_pose2();
        text.push_str(&format!(
            "FLASER 181 {} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {t:.6} host {t:.6}\n",
            ranges.join(" "),
            laser.x,
            laser.y,
            laser.theta,
            o.x,
            o.y,
            o.theta
        ));
    }
    std::fs::write(path, text).unwrap();
}

#[test]
fn a_tf_tree_conversion_poses_the_laser_as_the_pose_conversion() {
    use recordings::carmen::CarmenTimestamps;
    use recordings::mcap_io::WriterOptions;
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("drift.log");
    drifting_carmen_log(&log, 57);
    let (plain, tree) = (dir.path().join("plain.mcap"), dir.path().join("tree.mcap"));
    recordings::convert_carmen_to_mcap(
        &log,
        &plain,
        WriterOptions::default(),
        CarmenTimestamps::Log,
    )
    .unwrap();
    let report = recordings::convert_carmen_to_tf_tree(
        &log,
        &tree,
        WriterOptions::default(),
        CarmenTimestamps::Log,
    )
    .unwrap();
    assert_eq!(report.scans_written, 57);

    // The robot's shape: no /pose; map → odom at 2 Hz and with the last scan.
    let summary = recordings::read_summary(&tree).unwrap();
    assert!(summary.channel("/pose").is_none());
    assert_eq!(summary.channel("/tf_static").unwrap().message_count, 1);
    // 5.6 s of scans: map → odom at 0, 0.5, ..., 5.5 s and at 5.6 s.
    assert_eq!(summary.channel("/tf").unwrap().message_count, 57 + 12 + 1);

    let (want, _) = read(&plain);
    let (got, stats) = read(&tree);
    assert_eq!(stats.poses, 0);
    assert_eq!(stats.scans_without_transform, 0);
    assert_eq!(got.len(), want.len());
    let mut worst = (0f64, 0f64);
    for (a, b) in got.iter().zip(&want) {
        assert_eq!(
            (a.stamp_ns, &a.ranges, &a.frame_id),
            (b.stamp_ns, &b.ranges, &b.frame_id)
        );
        let d = ((a.pose.x - b.pose.x).powi(2) + (a.pose.y - b.pose.y).powi(2)).sqrt();
        let dtheta = (a.pose.theta - b.pose.theta + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        worst = (worst.0.max(d), worst.1.max(dtheta.abs()));
    }
    assert!(worst.0 < 1e-6 && worst.1 < 1e-6, "worst {worst:?}");

    // Without the mount PARAMs the laser is the robot (identity), and poses
    // still agree.
    let text = std::fs::read_to_string(&log).unwrap();
    let bare: String = text
        .lines()
        .filter(|l| !l.starts_with("PARAM"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&log, bare).unwrap();
    recordings::convert_carmen_to_tf_tree(
        &log,
        &tree,
        WriterOptions::default(),
        CarmenTimestamps::Index,
    )
    .unwrap();
    let (got, stats) = read(&tree);
    assert_eq!((got.len(), stats.scans_without_transform), (57, 0));

    // Odometry that is not a number is an error naming the line.
    let broken = text
        .lines()
        .map(|l| {
            if l.starts_with("FLASER") && l.contains("host 100.300000") {
                let mut w: Vec<&str> = l.split(' ').collect();
                let n = 2 + 181;
                w[n + 3] = "nan";
                w.join(" ")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&log, broken).unwrap();
    let e = recordings::convert_carmen_to_tf_tree(
        &log,
        &tree,
        WriterOptions::default(),
        CarmenTimestamps::Log,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("drift.log:8") && e.contains("odom_x"), "{e}");
}

/// [`write_bag`], compressed as rosbag2 does with `compression_format:
/// zstd`: `mode` `file` (each file compressed whole to `<file>.zstd`,
/// listed so) or `message` (each message's data one zstd frame).
fn write_compressed_bag(
    dir: &Path,
    name: &str,
    storage: &str,
    messages: &[Msg],
    cuts: &[usize],
    mode: &str,
) -> PathBuf {
    let compressed: Vec<Msg>;
    let messages = if mode == "message" {
        compressed = messages
            .iter()
            .map(|m| Msg {
                data: recordings::compress_message(&m.data),
                ..m.clone()
            })
            .collect();
        &compressed[..]
    } else {
        messages
    };
    let folder = write_bag(dir, name, storage, messages, cuts);
    let meta = folder.join("metadata.yaml");
    let mut yaml = std::fs::read_to_string(&meta).unwrap();
    if mode == "file" {
        let listed: Vec<String> = yaml
            .lines()
            .filter_map(|l| l.trim().strip_prefix("- "))
            .map(str::to_string)
            .collect();
        for file in listed {
            let plain = folder.join(&file);
            let bytes = std::fs::read(&plain).unwrap();
            std::fs::write(
                folder.join(format!("{file}.zstd")),
                zstd::encode_all(&bytes[..], 3).unwrap(),
            )
            .unwrap();
            std::fs::remove_file(&plain).unwrap();
            yaml = yaml.replace(&format!("- {file}\n"), &format!("- {file}.zstd\n"));
        }
    }
    yaml.push_str(&format!(
        "  compression_format: zstd\n  compression_mode: {}\n",
        mode.to_uppercase()
    ));
    std::fs::write(&meta, yaml).unwrap();
    folder
}

#[test]
fn compressed_bags_of_both_modes_read_as_their_plain_twin() {
    let dir = tempfile::tempdir().unwrap();
    for (name, messages) in [("pose", pose_recording()), ("tree", tree_recording())] {
        let one = dir.path().join(format!("{name}.mcap"));
        write_mcap(&one, &messages);
        let (want, want_stats) = read(&one);
        let whole = recordings::read_summary(&one).unwrap();
        for storage in ["mcap", "sqlite3"] {
            for mode in ["file", "message"] {
                for cuts in [vec![], cuts_between_scan_and_pose(&messages, 3)] {
                    let what = format!("{name}, {storage}, {mode}, {} file(s)", cuts.len() + 1);
                    let bag = write_compressed_bag(
                        dir.path(),
                        &format!("{name}_{storage}_{mode}_{}", cuts.len()),
                        storage,
                        &messages,
                        &cuts,
                        mode,
                    );
                    let files = resolve_bag(&bag).unwrap();
                    assert_eq!(
                        files.compression,
                        if mode == "file" {
                            recordings::bag::Compression::ZstdFile
                        } else {
                            recordings::bag::Compression::ZstdMessage
                        },
                        "{what}"
                    );
                    let (got, stats) = read(&bag);
                    assert_eq!(got, want, "{what}: same scans and poses");
                    assert_eq!(stats, want_stats, "{what}");
                    let summed = read_recording_summary(&files).unwrap();
                    assert_eq!(summed.message_count, whole.message_count, "{what}");
                    assert_eq!(
                        summed.channel("/scan").unwrap().message_count,
                        whole.channel("/scan").unwrap().message_count,
                        "{what}"
                    );
                }
            }
        }
        // A lone `x.mcap.zstd` file is a whole-file-compressed MCAP.
        let lone = dir.path().join(format!("{name}.mcap.zstd"));
        std::fs::write(
            &lone,
            zstd::encode_all(&std::fs::read(&one).unwrap()[..], 3).unwrap(),
        )
        .unwrap();
        assert_eq!(read(&lone).0, want, "{name}: a lone .mcap.zstd");
    }
}

#[test]
fn broken_compressed_bags_name_the_file_and_keep_what_came_before() {
    let dir = tempfile::tempdir().unwrap();
    // Long enough for many zstd blocks (128 KiB each): a cut keeps some.
    let mut messages = Vec::new();
    for i in 0..1500u64 {
        let t = T0 + i * 100 * MS;
        messages.push(pose(t));
        messages.push(scan(t + 50 * MS, i as usize));
    }
    let one = dir.path().join("pose.mcap");
    write_mcap(&one, &messages);
    let (want, _) = read(&one);

    // File mode, the stream cut in half: the scans before the cut, then a
    // data-loss error naming the compressed file. (sqlite3: its pages are
    // not compressed already, as MCAP chunks are, so the stream has many
    // zstd blocks and a cut keeps some.)
    let bag = write_compressed_bag(dir.path(), "cut", "sqlite3", &messages, &[], "file");
    let file = bag.join("cut_0.db3.zstd");
    let bytes = std::fs::read(&file).unwrap();
    std::fs::write(&file, &bytes[..bytes.len() / 2]).unwrap();
    let reader =
        McapScanReader::open_bag(&bag, &ScanTopics::default(), TfOptions::default()).unwrap();
    let items: Vec<_> = reader.collect();
    let good = items.iter().filter(|r| r.is_ok()).count();
    assert!(
        good > 0 && good < want.len(),
        "{good} of {} scans",
        want.len()
    );
    let errors: Vec<String> = items
        .iter()
        .filter_map(|r| r.as_ref().err())
        .inspect(|e| assert!(e.is_data_loss(), "{e}"))
        .map(|e| e.to_string())
        .collect();
    let last = errors.last().unwrap();
    assert!(
        last.contains("cut_0.db3.zstd") && last.contains("truncated"),
        "{errors:?}"
    );
    assert!(
        errors.iter().all(|e| e.contains("cut_0.db3.zstd")),
        "every error names the compressed file, never the temporary one: {errors:?}"
    );

    // File mode, a file that is not zstd at all: an error at open.
    let bag = write_compressed_bag(dir.path(), "notzstd", "sqlite3", &messages, &[], "file");
    std::fs::write(bag.join("notzstd_0.db3.zstd"), b"plain bytes").unwrap();
    let e = open_error(&bag).to_string();
    assert!(
        e.contains("notzstd_0.db3.zstd") && e.contains("zstd"),
        "{e}"
    );

    // Message mode, one scan's data not a zstd frame: that scan is lost
    // (a decode error naming topic and index), the others read.
    let mut broken: Vec<Msg> = messages
        .iter()
        .map(|m| Msg {
            data: recordings::compress_message(&m.data),
            ..m.clone()
        })
        .collect();
    let third = broken
        .iter()
        .enumerate()
        .filter(|(_, m)| m.topic == "/scan")
        .nth(2)
        .unwrap()
        .0;
    broken[third].data = messages[third].data.clone();
    let bag = write_bag(dir.path(), "msg", "sqlite3", &broken, &[]);
    let meta = bag.join("metadata.yaml");
    let yaml = std::fs::read_to_string(&meta).unwrap();
    std::fs::write(
        &meta,
        format!("{yaml}  compression_format: zstd\n  compression_mode: message\n"),
    )
    .unwrap();
    let items: Vec<_> =
        McapScanReader::open_bag(&bag, &ScanTopics::default(), TfOptions::default())
            .unwrap()
            .collect();
    let errors: Vec<String> = items
        .iter()
        .filter_map(|r| r.as_ref().err().map(|e| e.to_string()))
        .collect();
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(
        errors[0].contains("topic `/scan` message #2") && errors[0].contains("not a zstd frame"),
        "{errors:?}"
    );
    assert_eq!(items.len() - 1, want.len() - 1);

    // Formats and modes rosbag2 does not write are refused, saying so.
    let yaml_of = |format: &str, mode: &str| {
        format!("{yaml}  compression_format: {format}\n  compression_mode: {mode}\n")
    };
    for (format, mode, needle) in [
        ("lz4", "file", "compression_format `lz4` is not read"),
        ("zstd", "chunk", "compression_mode `chunk`"),
    ] {
        std::fs::write(&meta, yaml_of(format, mode)).unwrap();
        let e = resolve_bag(&bag).unwrap_err().to_string();
        assert!(e.contains(needle) && e.contains("metadata.yaml"), "{e}");
    }
}

/// The ground truth of a simulated recording (a JSON channel) reads from a
/// file of a zstd file-mode bag, and from a message-mode file.
#[test]
fn a_json_channel_reads_from_compressed_files() {
    let dir = tempfile::tempdir().unwrap();
    let plain = dir.path().join("gt.mcap");
    let value = serde_json::json!({"segments": [[0.0, 1.0, 2.0, 3.0]], "label": "door"});
    let mut w = recordings::McapRecordingWriter::create(
        &plain,
        recordings::WriterOptions {
            compression: recordings::mcap_io::McapCompression::None,
            ..Default::default()
        },
    )
    .unwrap();
    w.write_json("/ground_truth", "GroundTruth", "{}", &value, T0)
        .unwrap();
    w.finish().unwrap();
    let read = |p: &Path| recordings::read_json_channel(p, "/ground_truth").unwrap();
    assert_eq!(read(&plain), Some(value.clone()));

    let zstd_file = dir.path().join("gt_0.mcap.zstd");
    recordings::compress_file(&plain, &zstd_file).unwrap();
    assert_eq!(read(&zstd_file), Some(value.clone()), "file mode");

    // Message mode: the JSON message's data compressed in place.
    let bytes = std::fs::read(&plain).unwrap();
    let mut out = mcap::WriteOptions::new()
        .create(Cursor::new(Vec::new()))
        .unwrap();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let mut m = m.clone();
        m.data = std::borrow::Cow::Owned(recordings::compress_message(&m.data));
        out.write(&m).unwrap();
    }
    out.finish().unwrap();
    let message_mode = dir.path().join("gt_msg.mcap");
    std::fs::write(&message_mode, out.into_inner().into_inner()).unwrap();
    assert_eq!(read(&message_mode), Some(value), "message mode");
}
