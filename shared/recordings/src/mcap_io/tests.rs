//! Unit tests of MCAP writing and reading; fixtures are built in memory with
//! `mcap::Writer` (or with [`McapRecordingWriter`]) and written to temp files.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use geometry::Pose2;

use super::ros2::{self, Header, LaserScanMsg, PoseStampedMsg, Time};
use super::*;
use crate::error::RecordingError;
use crate::scan::LaserScan;

fn scan(i: u64, beams: usize) -> LaserScan {
    LaserScan {
        stamp_ns: 1_000_000_000 + i * 100_000_000,
        frame_id: "laser".into(),
        angle_min: -std::f32::consts::FRAC_PI_2,
        angle_increment: std::f32::consts::PI / 180.0,
        range_min: 0.01,
        range_max: 80.0,
        ranges: (0..beams)
            .map(|b| 1.0 + (i as f32) * 0.1 + b as f32 * 0.01)
            .collect(),
        pose: Pose2::new(i as f64 * 0.5, -(i as f64) * 0.25, (i as f64 * 0.3).sin()),
    }
}

fn write_scans(path: &Path, scans: &[LaserScan], options: WriterOptions) {
    let mut w = McapRecordingWriter::create(path, options).unwrap();
    for s in scans {
        w.write_scan(s).unwrap();
    }
    w.finish().unwrap();
}

fn read_all(path: &Path) -> (Vec<LaserScan>, Vec<RecordingError>) {
    let mut ok = Vec::new();
    let mut errors = Vec::new();
    for item in McapScanReader::open(path, &ScanTopics::default()).unwrap() {
        match item {
            Ok(s) => ok.push(s),
            Err(e) => errors.push(e),
        }
    }
    (ok, errors)
}

fn assert_same_scan(a: &LaserScan, b: &LaserScan) {
    assert_eq!(a.stamp_ns, b.stamp_ns);
    assert_eq!(a.frame_id, b.frame_id);
    assert_eq!(a.angle_min, b.angle_min);
    assert_eq!(a.angle_increment, b.angle_increment);
    assert_eq!((a.range_min, a.range_max), (b.range_min, b.range_max));
    assert_eq!(a.ranges.len(), b.ranges.len());
    for (x, y) in a.ranges.iter().zip(&b.ranges) {
        assert!(x == y || (x.is_nan() && y.is_nan()), "{x} vs {y}");
    }
    assert!((a.pose.x - b.pose.x).abs() < 1e-9 && (a.pose.y - b.pose.y).abs() < 1e-9);
    assert!(
        (a.pose.theta - b.pose.theta).abs() < 1e-9,
        "{:?} vs {:?}",
        a.pose,
        b.pose
    );
}

/// Builds an MCAP in memory with the mcap crate and stores it in a temp file.
struct Fixture {
    _dir: tempfile::TempDir,
    path: PathBuf,
}

fn fixture_bytes(bytes: &[u8]) -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fixture.mcap");
    std::fs::write(&path, bytes).unwrap();
    Fixture { _dir: dir, path }
}

struct Raw {
    w: mcap::Writer<Cursor<Vec<u8>>>,
    seq: u32,
}

impl Raw {
    fn new() -> Self {
        Self::with(mcap::WriteOptions::new())
    }
    fn with(options: mcap::WriteOptions) -> Self {
        Self {
            w: options.create(Cursor::new(Vec::new())).unwrap(),
            seq: 0,
        }
    }
    fn channel(&mut self, topic: &str, schema: &str, schema_def: &str, encoding: &str) -> u16 {
        let sid = self
            .w
            .add_schema(schema, "ros2msg", schema_def.as_bytes())
            .unwrap();
        self.w
            .add_channel(sid, topic, encoding, &BTreeMap::new())
            .unwrap()
    }
    fn scan_channel(&mut self) -> u16 {
        self.channel("/scan", ros2::LASER_SCAN, &ros2::laser_scan_schema(), "cdr")
    }
    fn pose_channel(&mut self) -> u16 {
        self.channel(
            "/pose",
            ros2::POSE_STAMPED,
            &ros2::pose_stamped_schema(),
            "cdr",
        )
    }
    fn message(&mut self, channel_id: u16, t: u64, data: &[u8]) {
        self.seq += 1;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.seq,
            log_time: t,
            publish_time: t,
        };
        self.w.write_to_known_channel(&header, data).unwrap();
    }
    fn finish(mut self) -> Vec<u8> {
        self.w.finish().unwrap();
        self.w.into_inner().into_inner()
    }
}

fn scan_msg(t: u64, ranges: Vec<f32>, inc: f32) -> Vec<u8> {
    let msg = LaserScanMsg {
        header: Header {
            stamp: Time::from_ns(t).unwrap(),
            frame_id: "laser".into(),
        },
        angle_min: -1.0,
        angle_max: 1.0,
        angle_increment: inc,
        time_increment: 0.0,
        scan_time: 0.0,
        range_min: 0.0,
        range_max: 30.0,
        ranges,
        intensities: vec![],
    };
    ros2::to_cdr(&msg, 256).unwrap()
}

fn pose_msg(t: u64, x: f64, y: f64, yaw: f64) -> Vec<u8> {
    let msg = PoseStampedMsg {
        header: Header {
            stamp: Time::from_ns(t).unwrap(),
            frame_id: "map".into(),
        },
        pose: ros2::Pose {
            position: ros2::Vector3 { x, y, z: 0.0 },
            orientation: ros2::Quaternion::from_yaw(yaw),
        },
    };
    ros2::to_cdr(&msg, 128).unwrap()
}

#[test]
fn round_trip_scans_with_pose_stamped() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("r.mcap");
    let scans: Vec<LaserScan> = (0..50).map(|i| scan(i, 181)).collect();
    write_scans(&path, &scans, WriterOptions::default());
    let (back, errors) = read_all(&path);
    assert!(errors.is_empty(), "{errors:?}");
    assert_eq!(back.len(), scans.len());
    for (a, b) in scans.iter().zip(&back) {
        assert_same_scan(a, b);
    }
    let summary = read_summary(&path).unwrap();
    assert_eq!(summary.channel("/scan").unwrap().message_count, 50);
    assert_eq!(
        summary.channel("/scan").unwrap().schema_name,
        ros2::LASER_SCAN
    );
    assert_eq!(summary.channel("/pose").unwrap().message_count, 50);
    assert_eq!(summary.channel("/pose").unwrap().schema_encoding, "ros2msg");
    assert_eq!(summary.message_count, 100);
    assert_eq!(summary.start_time_ns, Some(scans[0].stamp_ns));
    assert_eq!(summary.end_time_ns, Some(scans[49].stamp_ns));
    // The mcap crate's own reader agrees.
    let bytes = std::fs::read(&path).unwrap();
    let topics: Vec<String> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap().channel.topic.clone())
        .collect();
    assert_eq!(topics.len(), 100);
    assert_eq!(topics.iter().filter(|t| *t == "/scan").count(), 50);
}

#[test]
fn round_trip_scans_with_tf_and_every_compression() {
    for compression in [
        McapCompression::Zstd,
        McapCompression::Lz4,
        McapCompression::None,
    ] {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tf.mcap");
        let scans: Vec<LaserScan> = (0..30).map(|i| scan(i, 90)).collect();
        let options = WriterOptions {
            pose_as_tf: true,
            compression,
            chunk_size: Some(4096),
            ..Default::default()
        };
        write_scans(&path, &scans, options);
        let (back, errors) = read_all(&path);
        assert!(errors.is_empty(), "{compression:?}: {errors:?}");
        assert_eq!(back.len(), 30, "{compression:?}");
        for (a, b) in scans.iter().zip(&back) {
            assert_same_scan(a, b);
        }
        let summary = read_summary(&path).unwrap();
        assert_eq!(
            summary.channel("/tf").unwrap().schema_name,
            ros2::TF_MESSAGE
        );
        assert!(summary.channel("/pose").is_none());
    }
}

#[test]
fn writer_uses_partial_file_until_finish() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.mcap");
    let partial = dir.path().join("out.mcap.partial");
    let mut w = McapRecordingWriter::create(&path, WriterOptions::default()).unwrap();
    w.write_scan(&scan(0, 10)).unwrap();
    assert!(partial.exists() && !path.exists());
    w.finish().unwrap();
    assert!(path.exists() && !partial.exists());

    let path2 = dir.path().join("abandoned.mcap");
    let mut w = McapRecordingWriter::create(&path2, WriterOptions::default()).unwrap();
    w.write_scan(&scan(0, 10)).unwrap();
    drop(w);
    assert!(!path2.exists());
    assert!(!dir.path().join("abandoned.mcap.partial").exists());
}

#[test]
fn json_channel_returns_last_message() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("j.mcap");
    let mut w = McapRecordingWriter::create(&path, WriterOptions::default()).unwrap();
    w.write_scan(&scan(0, 10)).unwrap();
    let schema = r#"{"type":"object"}"#;
    w.write_json(
        "/ground_truth",
        "lintel.GroundTruth",
        schema,
        &serde_json::json!({"v": 1}),
        5,
    )
    .unwrap();
    w.write_json(
        "/ground_truth",
        "lintel.GroundTruth",
        schema,
        &serde_json::json!({"v": 2, "segments": []}),
        6,
    )
    .unwrap();
    w.finish().unwrap();
    let v = read_json_channel(&path, "/ground_truth").unwrap().unwrap();
    assert_eq!(v["v"], 2);
    assert_eq!(read_json_channel(&path, "/nothing").unwrap(), None);
    let summary = read_summary(&path).unwrap();
    let gt = summary.channel("/ground_truth").unwrap();
    assert_eq!(
        (
            gt.schema_encoding.as_str(),
            gt.message_encoding.as_str(),
            gt.message_count
        ),
        ("jsonschema", "json", 2)
    );
    // A JSON channel that is not JSON is a decode error naming the topic.
    let mut raw = Raw::new();
    let sid = raw.w.add_schema("x", "jsonschema", b"{}").unwrap();
    let cid = raw
        .w
        .add_channel(sid, "/ground_truth", "json", &BTreeMap::new())
        .unwrap();
    raw.message(cid, 1, b"{not json");
    let f = fixture_bytes(&raw.finish());
    let err = read_json_channel(&f.path, "/ground_truth").unwrap_err();
    assert!(matches!(err, RecordingError::Decode { .. }), "{err}");
}

#[test]
fn missing_file_is_an_io_error_naming_it() {
    let err = McapScanReader::open(Path::new("no/such/file.mcap"), &ScanTopics::default())
        .err()
        .unwrap();
    assert!(matches!(err, RecordingError::Io { .. }));
    assert!(err.to_string().contains("no/such/file.mcap"), "{err}");
    assert!(read_summary(Path::new("no/such/file.mcap")).is_err());
}

#[test]
fn not_an_mcap_is_rejected() {
    let f = fixture_bytes(b"FLASER 3 1 2 3 0 0 0 0 0 0 1.0 host 1.0\n");
    let err = McapScanReader::open(&f.path, &ScanTopics::default())
        .err()
        .unwrap();
    assert!(matches!(err, RecordingError::NotMcap { .. }), "{err}");
    assert!(err.to_string().contains("fixture.mcap"));
    let empty = fixture_bytes(b"");
    assert!(matches!(
        McapScanReader::open(&empty.path, &ScanTopics::default())
            .err()
            .unwrap(),
        RecordingError::NotMcap { .. }
    ));
    assert!(matches!(
        read_summary(&f.path).unwrap_err(),
        RecordingError::NotMcap { .. }
    ));
}

/// Reads a file cut after `cut` bytes: scans before the error, and the error.
fn read_cut(bytes: &[u8], cut: usize) -> (usize, Option<RecordingError>) {
    let f = fixture_bytes(&bytes[..cut]);
    let reader = match McapScanReader::open(&f.path, &ScanTopics::default()) {
        Ok(r) => r,
        Err(e) => return (0, Some(e)),
    };
    let mut n = 0;
    let mut first_error = None;
    for item in reader {
        match item {
            Ok(_) => {
                assert!(first_error.is_none(), "cut {cut}: scan after a fatal error");
                n += 1
            }
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    (n, first_error)
}

#[test]
fn truncated_file_yields_scans_before_cut_then_names_offset() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.mcap");
    let scans: Vec<LaserScan> = (0..40).map(|i| scan(i, 40)).collect();
    // Small chunks so that a cut loses little.
    write_scans(
        &path,
        &scans,
        WriterOptions {
            chunk_size: Some(1024),
            ..Default::default()
        },
    );
    let bytes = std::fs::read(&path).unwrap();
    let mut last_n = 0;
    let mut saw_partial = false;
    for cut in (0..bytes.len()).step_by(7).chain([bytes.len() - 1]) {
        let (n, err) = read_cut(&bytes, cut);
        let err = err.unwrap_or_else(|| panic!("cut at {cut} of {} gave no error", bytes.len()));
        assert!(
            n >= last_n,
            "cut {cut}: fewer scans ({n}) than a shorter cut ({last_n})"
        );
        last_n = n;
        saw_partial |= n > 0 && n < 40;
        let msg = err.to_string();
        assert!(msg.contains("fixture.mcap"), "{msg}");
        match &err {
            RecordingError::Truncated { offset, .. } => assert!(*offset as usize <= cut, "{msg}"),
            RecordingError::NotMcap { .. } => assert!(cut == 0, "cut {cut}: {msg}"),
            other => panic!("cut {cut}: unexpected {other}"),
        }
        assert!(err.is_data_loss() || cut < 8);
    }
    assert!(saw_partial, "no cut yielded a part of the scans");
    // Cut inside the summary: every scan, then the truncation error.
    let (n, err) = read_cut(&bytes, bytes.len() - 3);
    assert_eq!(n, 40);
    assert!(matches!(err, Some(RecordingError::Truncated { .. })));
    let (n, err) = read_cut(&bytes, bytes.len());
    assert_eq!((n, err.is_none()), (40, true));
}

#[test]
fn wrong_schema_on_scan_topic_is_an_error() {
    let mut raw = Raw::new();
    let cid = raw.channel("/scan", "std_msgs/msg/String", "string data\n", "cdr");
    let pid = raw.pose_channel();
    raw.message(pid, 1, &pose_msg(1, 0.0, 0.0, 0.0));
    raw.message(cid, 1, &[0, 1, 0, 0, 3, 0, 0, 0, b'h', b'i', 0]);
    let f = fixture_bytes(&raw.finish());
    let (scans, errors) = read_all(&f.path);
    assert!(scans.is_empty());
    assert_eq!(errors.len(), 1, "{errors:?}");
    match &errors[0] {
        RecordingError::WrongSchema { topic, found, .. } => {
            assert_eq!(topic, "/scan");
            assert_eq!(found, "std_msgs/msg/String");
        }
        other => panic!("{other}"),
    }
}

#[test]
fn undecodable_cdr_is_an_error_with_message_index_and_reading_goes_on() {
    let mut raw = Raw::new();
    let sid = raw.scan_channel();
    let pid = raw.pose_channel();
    raw.message(pid, 10, &pose_msg(10, 1.0, 2.0, 0.5));
    raw.message(sid, 10, &scan_msg(10, vec![1.0; 5], 0.1));
    raw.message(sid, 20, &[0, 1, 0, 0, 1, 2]); // cut CDR
    raw.message(sid, 30, &[7, 7, 0, 0, 0, 0, 0, 0]); // not a CDR encapsulation
                                                     // A sequence length of 2^32-1 floats: must fail, not allocate.
    let mut huge = scan_msg(40, vec![], 0.1);
    let len_at = huge.len() - 8;
    huge[len_at..len_at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    raw.message(sid, 40, &huge);
    raw.message(pid, 50, &pose_msg(50, 1.0, 2.0, 0.5));
    raw.message(sid, 50, &scan_msg(50, vec![2.0; 5], 0.1));
    let f = fixture_bytes(&raw.finish());
    let (scans, errors) = read_all(&f.path);
    assert_eq!(scans.len(), 2);
    let indexes: Vec<u64> = errors
        .iter()
        .map(|e| match e {
            RecordingError::Decode {
                topic,
                message_index,
                ..
            } => {
                assert_eq!(topic, "/scan");
                *message_index
            }
            other => panic!("{other}"),
        })
        .collect();
    assert_eq!(indexes, vec![1, 2, 3]);
}

#[test]
fn invalid_ranges_are_kept_as_is() {
    let mut raw = Raw::new();
    let sid = raw.scan_channel();
    let pid = raw.pose_channel();
    raw.message(pid, 1, &pose_msg(1, 0.0, 0.0, 0.0));
    raw.message(
        sid,
        1,
        &scan_msg(1, vec![f32::NAN, -1.0, f32::INFINITY, 3.0], 0.1),
    );
    let f = fixture_bytes(&raw.finish());
    let (scans, errors) = read_all(&f.path);
    assert!(errors.is_empty(), "{errors:?}");
    let r = &scans[0].ranges;
    assert!(r[0].is_nan() && r[1] == -1.0 && r[2] == f32::INFINITY && r[3] == 3.0);
    assert!(
        !scans[0].is_valid_range(r[0])
            && !scans[0].is_valid_range(r[1])
            && !scans[0].is_valid_range(r[2])
    );
}

#[test]
fn zero_increment_zero_beams_and_nan_pose_are_errors_with_index() {
    let mut raw = Raw::new();
    let sid = raw.scan_channel();
    let pid = raw.pose_channel();
    raw.message(pid, 1, &pose_msg(1, 0.0, 0.0, 0.0));
    raw.message(sid, 1, &scan_msg(1, vec![1.0; 3], 0.0));
    raw.message(sid, 2, &scan_msg(2, vec![], 0.1));
    raw.message(sid, 3, &scan_msg(3, vec![1.0; 3], f32::NAN));
    raw.message(pid, 4, &pose_msg(4, f64::NAN, 0.0, 0.0));
    raw.message(sid, 5, &scan_msg(5, vec![1.0; 3], 0.1));
    let f = fixture_bytes(&raw.finish());
    let (scans, errors) = read_all(&f.path);
    assert_eq!(scans.len(), 1);
    let got: Vec<(String, u64)> = errors
        .iter()
        .map(|e| match e {
            RecordingError::InvalidMessage {
                topic,
                message_index,
                ..
            } => (topic.clone(), *message_index),
            other => panic!("{other}"),
        })
        .collect();
    assert_eq!(
        got,
        vec![
            ("/scan".into(), 0),
            ("/scan".into(), 1),
            ("/scan".into(), 2),
            ("/pose".into(), 1)
        ]
    );
    assert!(errors[0].to_string().contains("angle_increment is 0"));
    assert!(errors[1].to_string().contains("no beams"));
}

#[test]
fn backward_timestamps_are_counted_and_kept() {
    let mut raw = Raw::new();
    let sid = raw.scan_channel();
    let pid = raw.pose_channel();
    raw.message(pid, 100, &pose_msg(100, 0.0, 0.0, 0.0));
    raw.message(sid, 100, &scan_msg(100, vec![1.0; 3], 0.1));
    raw.message(sid, 50, &scan_msg(50, vec![1.0; 3], 0.1));
    raw.message(sid, 200, &scan_msg(200, vec![1.0; 3], 0.1));
    let f = fixture_bytes(&raw.finish());
    let mut reader = McapScanReader::open(&f.path, &ScanTopics::default()).unwrap();
    let stamps: Vec<u64> = reader.by_ref().map(|s| s.unwrap().stamp_ns).collect();
    assert_eq!(stamps, vec![100, 50, 200]);
    assert_eq!(reader.stats().backward_scan_times, 1);
}

/// Issue 20, defect 4: a scan still waiting for a later pose when the clock
/// resets came out after the first scans of the new clock.
#[test]
fn a_clock_reset_keeps_file_order_and_each_scan_its_pose() {
    let mut raw = Raw::new();
    let sid = raw.scan_channel();
    let pid = raw.pose_channel();
    // Pose then scan, 10 apart, x = the stamp; the clock resets after 3 scans.
    for t in [100u64, 110, 120, 100, 110, 120] {
        raw.message(pid, t, &pose_msg(t, t as f64, 0.0, 0.0));
        raw.message(sid, t, &scan_msg(t, vec![1.0; 3], 0.1));
    }
    let f = fixture_bytes(&raw.finish());
    let mut reader = McapScanReader::open(&f.path, &ScanTopics::default()).unwrap();
    let got: Vec<(u64, f64)> = reader
        .by_ref()
        .map(|s| s.unwrap())
        .map(|s| (s.stamp_ns, s.pose.x))
        .collect();
    assert_eq!(
        got,
        vec![
            (100, 100.0),
            (110, 110.0),
            (120, 120.0),
            (100, 100.0),
            (110, 110.0),
            (120, 120.0)
        ]
    );
    assert_eq!(reader.stats().backward_scan_times, 1);
}

#[test]
fn pose_is_interpolated_between_neighbours() {
    let mut raw = Raw::new();
    let sid = raw.scan_channel();
    let pid = raw.pose_channel();
    raw.message(pid, 1_000, &pose_msg(1_000, 0.0, 0.0, 3.0));
    raw.message(sid, 1_500, &scan_msg(1_500, vec![1.0; 3], 0.1));
    raw.message(pid, 2_000, &pose_msg(2_000, 2.0, -4.0, -3.0));
    raw.message(sid, 2_500, &scan_msg(2_500, vec![1.0; 3], 0.1));
    let f = fixture_bytes(&raw.finish());
    let mut reader = McapScanReader::open(&f.path, &ScanTopics::default()).unwrap();
    let scans: Vec<LaserScan> = reader.by_ref().map(|s| s.unwrap()).collect();
    let p = scans[0].pose;
    assert!((p.x - 1.0).abs() < 1e-12 && (p.y + 2.0).abs() < 1e-12);
    // Shortest way round from 3.0 to -3.0 passes through ±π.
    assert!(
        (p.theta.abs() - std::f64::consts::PI).abs() < 1e-9,
        "{}",
        p.theta
    );
    assert_eq!(
        scans[1].pose,
        Pose2::new(2.0, -4.0, ros2::Quaternion::from_yaw(-3.0).yaw())
    );
    assert_eq!(reader.stats().scans_without_next_pose, 1);
}

#[test]
fn scans_without_any_pose_are_an_error() {
    let mut raw = Raw::new();
    let sid = raw.scan_channel();
    raw.message(sid, 1, &scan_msg(1, vec![1.0; 3], 0.1));
    let f = fixture_bytes(&raw.finish());
    let (scans, errors) = read_all(&f.path);
    assert!(scans.is_empty());
    assert!(
        matches!(errors.as_slice(), [RecordingError::MissingData { .. }]),
        "{errors:?}"
    );
}

fn put_u64(bytes: &mut [u8], at: usize, v: u64) {
    bytes[at..at + 8].copy_from_slice(&v.to_le_bytes());
}

/// Offset of the first record with `opcode` after the magic (top level).
fn find_record(bytes: &[u8], opcode: u8) -> usize {
    let mut pos = 8;
    loop {
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        if bytes[pos] == opcode {
            return pos;
        }
        pos += 9 + len;
    }
}

#[test]
fn huge_length_fields_fail_without_giant_allocation() {
    // Unchunked file: a message record claiming 2^62 bytes.
    let mut raw = Raw::with(mcap::WriteOptions::new().use_chunks(false));
    let sid = raw.scan_channel();
    raw.message(sid, 1, &scan_msg(1, vec![1.0; 3], 0.1));
    let mut bytes = raw.finish();
    let at = find_record(&bytes, records::op::MESSAGE);
    put_u64(&mut bytes, at + 1, 1 << 62);
    let f = fixture_bytes(&bytes);
    let (_, errors) = read_all(&f.path);
    match &errors[..] {
        [RecordingError::Truncated { offset, .. }] => assert_eq!(*offset as usize, at),
        other => panic!("{other:?}"),
    }

    // Chunked file: the chunk claims 2^60 uncompressed bytes.
    let mut raw = Raw::with(mcap::WriteOptions::new().compression(Some(mcap::Compression::Zstd)));
    let sid = raw.scan_channel();
    raw.message(sid, 1, &scan_msg(1, vec![1.0; 3], 0.1));
    let mut bytes = raw.finish();
    let at = find_record(&bytes, records::op::CHUNK);
    put_u64(&mut bytes, at + 9 + 16, 1 << 60);
    let f = fixture_bytes(&bytes);
    let (_, errors) = read_all(&f.path);
    assert!(
        errors
            .iter()
            .any(|e| matches!(e, RecordingError::Corrupt { offset, .. } if *offset as usize == at)),
        "{errors:?}"
    );
}

#[test]
fn a_corrupt_first_chunk_does_not_orphan_the_later_ones() {
    // The mcap writer puts the schema and channel records in the first
    // chunk; when it is corrupt the channels come from the summary section.
    let mut raw = Raw::with(
        mcap::WriteOptions::new()
            .compression(None)
            .chunk_size(Some(600)),
    );
    let sid = raw.scan_channel();
    let pid = raw.pose_channel();
    for i in 0..12u64 {
        let t = 1_000_000_000 + i * 100_000_000;
        raw.message(pid, t, &pose_msg(t, i as f64, 0.0, 0.0));
        raw.message(sid, t, &scan_msg(t, vec![1.0; 20], 0.1));
    }
    let mut bytes = raw.finish();
    let at = find_record(&bytes, records::op::CHUNK);
    bytes[at + 100] ^= 0x5a;
    let f = fixture_bytes(&bytes);
    let (scans, errors) = read_all(&f.path);
    assert!(
        matches!(&errors[..], [RecordingError::Corrupt { offset, problem, .. }] if *offset as usize == at && problem.contains("CRC")),
        "{errors:?}"
    );
    assert!(
        scans.len() >= 8,
        "{} scans after the bad chunk",
        scans.len()
    );
    // The JSON-channel reader adopts them the same way.
    assert!(read_json_channel(&f.path, "/scan").is_err());
}

#[test]
fn summary_without_statistics_is_counted_by_reading() {
    let mut raw = Raw::with(mcap::WriteOptions::new().emit_statistics(false));
    let sid = raw.scan_channel();
    let pid = raw.pose_channel();
    for t in [5u64, 7, 9] {
        raw.message(pid, t, &pose_msg(t, 0.0, 0.0, 0.0));
        raw.message(sid, t, &scan_msg(t, vec![1.0; 3], 0.1));
    }
    let f = fixture_bytes(&raw.finish());
    let s = read_summary(&f.path).unwrap();
    assert_eq!(s.message_count, 6);
    assert_eq!(s.channel("/scan").unwrap().message_count, 3);
    assert_eq!(
        (s.start_time_ns, s.end_time_ns, s.duration_ns()),
        (Some(5), Some(9), 4)
    );
}

mod never_panics {
    use super::*;
    use proptest::prelude::*;

    fn small_file() -> Vec<u8> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.mcap");
        let scans: Vec<LaserScan> = (0..6).map(|i| scan(i, 8)).collect();
        let mut w = McapRecordingWriter::create(
            &path,
            WriterOptions {
                chunk_size: Some(300),
                ..Default::default()
            },
        )
        .unwrap();
        for s in &scans {
            w.write_scan(s).unwrap();
        }
        w.write_json("/ground_truth", "g", "{}", &serde_json::json!([1, 2]), 3)
            .unwrap();
        w.finish().unwrap();
        std::fs::read(&path).unwrap()
    }

    fn exercise(bytes: &[u8]) {
        let f = fixture_bytes(bytes);
        if let Ok(reader) = McapScanReader::open(&f.path, &ScanTopics::default()) {
            // Bounded: a reader must end.
            assert!(reader.take(10_000).count() < 10_000);
        }
        let _ = read_summary(&f.path);
        let _ = read_json_channel(&f.path, "/ground_truth");
    }

    proptest! {
        // `PROPTEST_CASES=N` overrides the case count for a longer run.
        #![proptest_config(ProptestConfig {
            cases: std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(256),
            .. ProptestConfig::default()
        })]

        #[test]
        fn truncations_and_corruptions(cut in 0usize..4000, flips in proptest::collection::vec((0usize..4000, any::<u8>()), 0..6)) {
            let mut bytes = small_file();
            for (at, v) in flips {
                let n = bytes.len();
                bytes[at % n] = v;
            }
            let cut = cut.min(bytes.len());
            exercise(&bytes[..cut]);
        }

        #[test]
        fn length_fields_set_to_extremes(at in 0usize..4000, v in prop_oneof![Just(u64::MAX), Just(1u64 << 62), Just(0u64), any::<u64>()]) {
            let mut bytes = small_file();
            let at = at % (bytes.len() - 8);
            put_u64(&mut bytes, at, v);
            exercise(&bytes);
        }
    }
}

// ---- Transform trees (`/tf`, `/tf_static`) ----

use crate::tf::Transform3;

fn tf_channel(raw: &mut Raw, topic: &str) -> u16 {
    raw.channel(topic, ros2::TF_MESSAGE, &ros2::tf_message_schema(), "cdr")
}

fn tf_msg(links: &[(&str, &str, u64, Transform3)]) -> Vec<u8> {
    let msg = ros2::TfMessage {
        transforms: links
            .iter()
            .map(|(parent, child, t, tr)| ros2::TransformStamped {
                header: Header {
                    stamp: Time::from_ns(*t).unwrap(),
                    frame_id: parent.to_string(),
                },
                child_frame_id: child.to_string(),
                transform: (*tr).into(),
            })
            .collect(),
    };
    ros2::to_cdr(&msg, 256).unwrap()
}

const T0: u64 = 1_000_000_000;
/// 40 Hz scans.
const SCAN_STEP: u64 = 25_000_000;

fn scan_time(i: usize) -> u64 {
    T0 + i as u64 * SCAN_STEP
}

/// The laser's pose in the map at scan `i`: a circle, heading past ±π.
fn laser_pose(i: usize) -> Pose2 {
    let a = 0.05 * i as f64;
    Pose2::new(2.0 * a.cos(), 2.0 * a.sin(), a + 1.7)
}

/// map ← odom: a drift linear in time, so that interpolating its 2 Hz
/// samples gives it exactly at every scan.
fn drift(t: u64) -> Transform3 {
    let s = (t as f64 - T0 as f64) / 1e9;
    Transform3::planar(0.3 * s, -0.1 * s, 0.05 * s)
}

fn mount() -> Transform3 {
    Transform3::planar(0.25, 0.05, 0.1)
}

fn planar(p: Pose2) -> Transform3 {
    Transform3::planar(p.x, p.y, p.theta)
}

/// A bag shaped like a robot's after SLAM: `/scan` in `laser`; `/tf` with
/// map → odom at 2 Hz and odom → base_link at every scan; `/tf_static`
/// base_link → laser (written before scan `static_before`, or never).
struct RobotBag {
    scans: usize,
    static_before: Option<usize>,
    with_map: bool,
    /// map → odom samples stop after this time.
    map_until: u64,
}

impl RobotBag {
    fn new(scans: usize) -> Self {
        RobotBag {
            scans,
            static_before: Some(0),
            with_map: true,
            map_until: u64::MAX,
        }
    }

    fn bytes(&self) -> Vec<u8> {
        let mut raw = Raw::new();
        let sid = raw.scan_channel();
        let tf = tf_channel(&mut raw, "/tf");
        let tf_static = tf_channel(&mut raw, "/tf_static");
        let last = scan_time(self.scans - 1);
        let mut next_map = T0 - 100_000_000;
        for i in 0..self.scans {
            let t = scan_time(i);
            if self.static_before == Some(i) {
                raw.message(tf_static, t, &tf_msg(&[("base_link", "laser", 0, mount())]));
            }
            // map → odom up to 0.5 s ahead of the scans (as SLAM post-dates it).
            while self.with_map && next_map <= (t + 500_000_000).min(self.map_until) {
                if next_map <= last + 500_000_000 {
                    raw.message(
                        tf,
                        next_map,
                        &tf_msg(&[("map", "odom", next_map, drift(next_map))]),
                    );
                }
                next_map += 500_000_000;
            }
            let base = drift(t)
                .inverse()
                .compose(&planar(laser_pose(i)))
                .compose(&mount().inverse());
            let base = if self.with_map {
                base
            } else {
                planar(laser_pose(i)).compose(&mount().inverse())
            };
            raw.message(tf, t, &tf_msg(&[("odom", "base_link", t, base)]));
            raw.message(sid, t, &scan_msg(t, vec![1.0; 3], 0.1));
        }
        raw.finish()
    }
}

fn read_with(
    path: &Path,
    options: TfOptions,
) -> (Vec<LaserScan>, Vec<RecordingError>, McapScanReader) {
    let mut reader = McapScanReader::open_with(path, &ScanTopics::default(), options).unwrap();
    let (mut ok, mut errors) = (Vec::new(), Vec::new());
    for item in reader.by_ref() {
        match item {
            Ok(s) => ok.push(s),
            Err(e) => errors.push(e),
        }
    }
    (ok, errors, reader)
}

fn assert_pose(got: Pose2, want: Pose2, what: &str) {
    let dth = (got.theta - want.theta + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
        - std::f64::consts::PI;
    assert!(
        (got.x - want.x).abs() < 1e-9 && (got.y - want.y).abs() < 1e-9 && dth.abs() < 1e-9,
        "{what}: {got:?} vs {want:?}"
    );
}

/// Issue 22: the robot-shaped bag used to fail with "65 scan(s) on `/scan`
/// but no pose before them on `/pose` or `/tf`".
#[test]
fn a_robot_shaped_tree_poses_every_scan() {
    let f = fixture_bytes(&RobotBag::new(65).bytes());
    let (scans, errors, reader) = read_with(&f.path, TfOptions::default());
    assert!(errors.is_empty(), "{errors:?}");
    assert_eq!(scans.len(), 65);
    for (i, s) in scans.iter().enumerate() {
        assert_eq!(s.stamp_ns, scan_time(i));
        assert_pose(s.pose, laser_pose(i), &format!("scan {i}"));
    }
    let st = reader.stats();
    assert_eq!((st.scans, st.scans_without_transform), (65, 0));
    assert!(!st.fixed_frame_is_odom);
    assert_eq!(reader.fixed_frame(), Some("map"));
}

/// The same trajectory as `/pose`, as a one-link `/tf` (map → laser) and as
/// the full map → odom → base_link → laser tree gives the same poses.
#[test]
fn pose_one_link_tf_and_full_tree_agree() {
    let n = 80;
    let scans: Vec<LaserScan> = (0..n)
        .map(|i| LaserScan {
            stamp_ns: scan_time(i),
            pose: laser_pose(i),
            ..scan(i as u64, 5)
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let mut poses = Vec::new();
    for tf in [false, true] {
        let path = dir.path().join(format!("{tf}.mcap"));
        write_scans(
            &path,
            &scans,
            WriterOptions {
                pose_as_tf: tf,
                ..WriterOptions::default()
            },
        );
        let (back, errors, _) = read_with(&path, TfOptions::default());
        assert!(errors.is_empty(), "{errors:?}");
        poses.push(back.iter().map(|s| s.pose).collect::<Vec<_>>());
    }
    let f = fixture_bytes(&RobotBag::new(n).bytes());
    let (back, errors, _) = read_with(&f.path, TfOptions::default());
    assert!(errors.is_empty(), "{errors:?}");
    poses.push(back.iter().map(|s| s.pose).collect());
    for (k, list) in poses.iter().enumerate() {
        assert_eq!(list.len(), n, "source {k}");
        for (i, p) in list.iter().enumerate() {
            assert_pose(*p, poses[0][i], &format!("source {k} scan {i}"));
        }
    }
}

/// A static transform holds for all time (tf2): scans read before it came
/// still get poses.
#[test]
fn a_late_static_transform_is_latched_for_earlier_scans() {
    let f = fixture_bytes(
        &RobotBag {
            static_before: Some(30),
            ..RobotBag::new(65)
        }
        .bytes(),
    );
    let (scans, errors, reader) = read_with(&f.path, TfOptions::default());
    assert!(errors.is_empty(), "{errors:?}");
    assert_eq!(scans.len(), 65);
    for (i, s) in scans.iter().enumerate() {
        assert_pose(s.pose, laser_pose(i), &format!("scan {i}"));
    }
    assert_eq!(reader.stats().scans_without_transform, 0);
}

/// Scans after the last map → odom sample cannot be composed (no
/// extrapolation by default) and are counted, naming the link; allowing
/// extrapolation holds the last sample.
#[test]
fn scans_beyond_a_link_are_counted_and_extrapolation_is_bounded() {
    // map → odom samples at 0.9, 1.4, 1.9 s; scans up to 2.6 s.
    let bag = RobotBag {
        map_until: T0 + 900_000_000,
        ..RobotBag::new(65)
    };
    let f = fixture_bytes(&bag.bytes());
    let (scans, errors, reader) = read_with(&f.path, TfOptions::default());
    assert!(errors.is_empty(), "{errors:?}");
    let posed_until = (900_000_000 / SCAN_STEP) as usize; // scan 36 at 1.9 s
    assert_eq!(scans.len(), posed_until + 1);
    let st = reader.stats();
    assert_eq!(st.scans_without_transform, (64 - posed_until) as u64);
    let e = reader.first_transform_error().unwrap().to_string();
    assert_eq!(
        e,
        "no transform from `map` to `laser` at t = 1.925 s: `map → odom` ends at 1.900 s"
    );
    // 0.2 s of extrapolation poses 8 more scans.
    let (scans, _, reader) = read_with(
        &f.path,
        TfOptions {
            max_extrapolation_ns: 200_000_000,
            ..TfOptions::default()
        },
    );
    assert_eq!(scans.len(), posed_until + 9);
    assert_eq!(
        reader.stats().scans_without_transform,
        (64 - posed_until - 8) as u64
    );
}

#[test]
fn a_missing_link_is_a_clear_error() {
    let f = fixture_bytes(
        &RobotBag {
            static_before: None,
            ..RobotBag::new(65)
        }
        .bytes(),
    );
    let (scans, errors, reader) = read_with(&f.path, TfOptions::default());
    assert!(scans.is_empty());
    assert_eq!(reader.stats().scans_without_transform, 65);
    let [RecordingError::MissingData { problem, .. }] = errors.as_slice() else {
        panic!("{errors:?}")
    };
    assert!(
        problem.ends_with("no transform names frame `laser`"),
        "{problem}"
    );
    assert!(problem.starts_with("65 scan(s) on `/scan` but none could be posed"));
}

#[test]
fn a_tree_without_map_gives_poses_in_odom_and_says_so() {
    let f = fixture_bytes(
        &RobotBag {
            with_map: false,
            ..RobotBag::new(65)
        }
        .bytes(),
    );
    let (scans, errors, reader) = read_with(&f.path, TfOptions::default());
    assert!(errors.is_empty(), "{errors:?}");
    assert_eq!(scans.len(), 65);
    for (i, s) in scans.iter().enumerate() {
        assert_pose(s.pose, laser_pose(i), &format!("scan {i}"));
    }
    assert!(reader.stats().fixed_frame_is_odom);
    assert_eq!(reader.fixed_frame(), Some("odom"));
    // Asked for `map`, there is none: counted, with the reason.
    let (scans, errors, reader) = read_with(
        &f.path,
        TfOptions {
            fixed_frame: Some("map".into()),
            ..TfOptions::default()
        },
    );
    assert!(scans.is_empty());
    assert!(
        errors[0]
            .to_string()
            .contains("no transform names frame `map`"),
        "{errors:?}"
    );
    assert!(!reader.stats().fixed_frame_is_odom);
}

#[test]
fn an_explicit_fixed_frame_is_used() {
    let f = fixture_bytes(&RobotBag::new(20).bytes());
    let (scans, errors, _) = read_with(
        &f.path,
        TfOptions {
            fixed_frame: Some("odom".into()),
            ..TfOptions::default()
        },
    );
    assert!(errors.is_empty(), "{errors:?}");
    for (i, s) in scans.iter().enumerate() {
        let t = scan_time(i);
        let want = drift(t)
            .inverse()
            .compose(&planar(laser_pose(i)))
            .to_pose2();
        assert_pose(s.pose, want, &format!("scan {i}"));
    }
}

/// Samples older than the scans still to come are dropped: memory does not
/// grow with the recording.
#[test]
fn transform_history_stays_bounded() {
    let f = fixture_bytes(&RobotBag::new(4000).bytes());
    let mut reader = McapScanReader::open(&f.path, &ScanTopics::default()).unwrap();
    let mut most = 0;
    let mut n = 0;
    while let Some(s) = reader.next() {
        s.unwrap();
        n += 1;
        most = most.max(reader.transform_samples_held());
    }
    assert_eq!(n, 4000);
    // 10 s of history at 40 + 2 Hz, and what waits: well under 100 s worth.
    assert!(most < 500, "{most} samples held");
}
