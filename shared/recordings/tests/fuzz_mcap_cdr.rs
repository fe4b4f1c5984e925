//! Fuzzing of MCAP + CDR decoding (property tests): LaserScan, PoseStamped
//! and TFMessage payloads, garbled byte by byte, with length fields set to
//! extremes, cut short or replaced by noise, decoded alone and through
//! [`McapScanReader`] inside whole files (zstd, lz4 and unchunked, pose as
//! PoseStamped or TF).
//!
//! Properties: nothing panics; a reader always ends; every scan it yields
//! keeps the reader's promises (beams, finite non-zero increment, finite
//! pose); every error names the file.
//!
//! Each target prints `fuzz <name>: N inputs`. `PROPTEST_CASES=N` overrides
//! the per-target case counts for a longer run.

use std::collections::BTreeMap;
use std::fmt::Debug;
use std::io::Cursor;
use std::path::Path;

use fuzz_harness::fuzz;
use geometry::Pose2;
use proptest::prelude::*;
use recordings::mcap_io::ros2::{
    self, Header, LaserScanMsg, PoseStampedMsg, TfMessage, Time, Transform, TransformStamped,
};
use recordings::mcap_io::{McapCompression, McapRecordingWriter, ScanTopics, WriterOptions};
use recordings::{LaserScan, McapScanReader};

fn header(t: u64) -> Header {
    Header {
        stamp: Time::from_ns(t).unwrap(),
        frame_id: "laser".into(),
    }
}

fn scan_payload() -> Vec<u8> {
    let msg = LaserScanMsg {
        header: header(1_000_000_000),
        angle_min: -1.5,
        angle_max: 1.5,
        angle_increment: 0.1,
        time_increment: 0.0,
        scan_time: 0.0,
        range_min: 0.01,
        range_max: 30.0,
        ranges: (0..31).map(|i| 1.0 + i as f32 * 0.1).collect(),
        intensities: vec![7.0; 4],
    };
    ros2::to_cdr(&msg, 256).unwrap()
}

fn pose_payload() -> Vec<u8> {
    let msg = PoseStampedMsg {
        header: header(1_000_000_000),
        pose: ros2::Pose {
            position: ros2::Vector3 {
                x: 1.0,
                y: 2.0,
                z: 0.0,
            },
            orientation: ros2::Quaternion::from_yaw(0.3),
        },
    };
    ros2::to_cdr(&msg, 128).unwrap()
}

fn tf_payload() -> Vec<u8> {
    let t = |child: &str| TransformStamped {
        header: Header {
            stamp: Time::from_ns(1_000_000_000).unwrap(),
            frame_id: "map".into(),
        },
        child_frame_id: child.into(),
        transform: Transform {
            translation: ros2::Vector3 {
                x: 1.0,
                y: 2.0,
                z: 0.0,
            },
            rotation: ros2::Quaternion::from_yaw(0.3),
        },
    };
    let msg = TfMessage {
        transforms: vec![t("base_link"), t("laser")],
    };
    ros2::to_cdr(&msg, 256).unwrap()
}

/// One way of breaking a payload.
#[derive(Debug, Clone)]
enum Damage {
    /// Set bytes (offset taken modulo the length).
    Flip(Vec<(usize, u8)>),
    /// Overwrite an aligned 32-bit word (a length or count field, often).
    Word(usize, u32),
    /// Keep only the first bytes.
    Cut(usize),
    /// Replace everything after the encapsulation header.
    Noise(Vec<u8>),
}

fn damage() -> impl Strategy<Value = Damage> {
    let word = prop_oneof![
        Just(0u32),
        Just(1),
        Just(u32::MAX),
        Just(1 << 30),
        Just(i32::MAX as u32),
        Just(0x7fc0_0000), // a NaN as f32
        Just(0x7f80_0000), // +inf as f32
        any::<u32>(),
    ];
    prop_oneof![
        prop::collection::vec((any::<usize>(), any::<u8>()), 1..8).prop_map(Damage::Flip),
        (any::<usize>(), word).prop_map(|(at, w)| Damage::Word(at, w)),
        any::<usize>().prop_map(Damage::Cut),
        prop::collection::vec(any::<u8>(), 0..200).prop_map(Damage::Noise),
    ]
}

fn apply(mut p: Vec<u8>, d: &Damage) -> Vec<u8> {
    match d {
        Damage::Flip(flips) => {
            let n = p.len();
            for (at, v) in flips {
                p[at % n] = *v;
            }
        }
        Damage::Word(at, w) => {
            // CDR aligns from the end of the 4-byte encapsulation header.
            let words = (p.len() - 4) / 4;
            let k = 4 + (at % words) * 4;
            p[k..k + 4].copy_from_slice(&w.to_le_bytes());
        }
        Damage::Cut(n) => p.truncate(n % (p.len() + 1)),
        Damage::Noise(bytes) => {
            p.truncate(4);
            p.extend_from_slice(bytes);
        }
    }
    p
}

fn decode_all(p: &[u8]) {
    let _ = ros2::from_cdr::<LaserScanMsg>(p);
    let _ = ros2::from_cdr::<PoseStampedMsg>(p);
    let _ = ros2::from_cdr::<TfMessage>(p);
}

#[test]
fn cdr_payloads_damaged() {
    let originals = [scan_payload(), pose_payload(), tf_payload()];
    fuzz(
        "cdr_payloads_damaged",
        3000,
        (0usize..3, damage()),
        |(which, d)| decode_all(&apply(originals[which].clone(), &d)),
    );
}

#[test]
fn cdr_arbitrary_bytes() {
    fuzz(
        "cdr_arbitrary_bytes",
        3000,
        (
            prop_oneof![
                Just(vec![0u8, 1, 0, 0]),
                Just(vec![0u8, 0, 0, 0]),
                prop::collection::vec(any::<u8>(), 0..4)
            ],
            prop::collection::vec(any::<u8>(), 0..300),
        ),
        |(head, body)| {
            let mut p = head;
            p.extend(body);
            decode_all(&p);
        },
    );
}

// ------------------------------------------------------------ through the reader

struct Raw {
    w: mcap::Writer<Cursor<Vec<u8>>>,
}

impl Raw {
    fn channel(&mut self, topic: &str, schema: &str, def: &str) -> u16 {
        let sid = self
            .w
            .add_schema(schema, "ros2msg", def.as_bytes())
            .unwrap();
        self.w
            .add_channel(sid, topic, "cdr", &BTreeMap::new())
            .unwrap()
    }
    fn message(&mut self, channel_id: u16, sequence: u32, t: u64, data: &[u8]) {
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: t,
            publish_time: t,
        };
        self.w.write_to_known_channel(&header, data).unwrap();
    }
}

/// Whole-file shape the damaged payloads are put in.
#[derive(Debug, Clone, Copy)]
enum Layout {
    Unchunked,
    Zstd,
    Lz4,
}

fn options(layout: Layout) -> mcap::WriteOptions {
    let o = mcap::WriteOptions::new();
    match layout {
        Layout::Unchunked => o.use_chunks(false),
        Layout::Zstd => o
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(600)),
        Layout::Lz4 => o
            .compression(Some(mcap::Compression::Lz4))
            .chunk_size(Some(600)),
    }
}

fn exercise(path: &Path) {
    let topics = ScanTopics::default();
    let Ok(reader) = McapScanReader::open(path, &topics) else {
        return;
    };
    let mut n = 0;
    for item in reader {
        n += 1;
        assert!(n < 10_000, "the reader does not end");
        match item {
            Ok(s) => check_scan(&s),
            Err(e) => {
                let text = e.to_string();
                assert!(text.starts_with(&path.display().to_string()), "{text}");
            }
        }
    }
    let _ = recordings::read_summary(path);
}

fn check_scan(s: &LaserScan) {
    assert!(!s.ranges.is_empty(), "a scan without beams came out");
    assert!(
        s.angle_increment.is_finite() && s.angle_increment != 0.0 && s.angle_min.is_finite(),
        "bad beam geometry came out: {} {}",
        s.angle_min,
        s.angle_increment
    );
    assert!(
        s.pose.is_finite(),
        "a non-finite pose came out: {:?}",
        s.pose
    );
}

#[test]
fn damaged_messages_in_whole_files() {
    let dir = tempfile::tempdir().unwrap();
    let originals = [scan_payload(), pose_payload(), tf_payload()];
    let layout = prop_oneof![
        Just(Layout::Unchunked),
        Just(Layout::Zstd),
        Just(Layout::Lz4)
    ];
    // Six scans with PoseStamped and TF poses; message `victim` is damaged.
    fuzz(
        "damaged_messages_in_whole_files",
        1500,
        (layout, 0usize..18, damage()),
        |(layout, victim, d)| {
            let mut raw = Raw {
                w: options(layout).create(Cursor::new(Vec::new())).unwrap(),
            };
            let scan = raw.channel("/scan", ros2::LASER_SCAN, &ros2::laser_scan_schema());
            let pose = raw.channel("/pose", ros2::POSE_STAMPED, &ros2::pose_stamped_schema());
            let tf = raw.channel("/tf", ros2::TF_MESSAGE, &ros2::tf_message_schema());
            for i in 0..6u32 {
                let t = 1_000_000_000 + i as u64 * 100_000_000;
                for (k, ch) in [(1usize, pose), (2, tf), (0, scan)] {
                    let idx = i as usize * 3 + k;
                    let p = if idx == victim {
                        apply(originals[k].clone(), &d)
                    } else {
                        originals[k].clone()
                    };
                    raw.message(ch, i, t, &p);
                }
            }
            raw.w.finish().unwrap();
            let bytes = raw.w.into_inner().into_inner();
            let path = dir.path().join("damaged.mcap");
            std::fs::write(&path, bytes).unwrap();
            exercise(&path);
        },
    );
}

fn recording(pose_as_tf: bool, compression: McapCompression, path: &Path) -> Vec<u8> {
    let mut w = McapRecordingWriter::create(
        path,
        WriterOptions {
            pose_as_tf,
            compression,
            chunk_size: Some(400),
            ..WriterOptions::default()
        },
    )
    .unwrap();
    for i in 0..6u64 {
        w.write_scan(&LaserScan {
            stamp_ns: 1_000_000_000 + i * 100_000_000,
            frame_id: "laser".into(),
            angle_min: -1.5,
            angle_increment: 0.1,
            range_min: 0.01,
            range_max: 30.0,
            ranges: vec![2.0; 31],
            pose: Pose2::new(i as f64 * 0.1, 0.0, 0.0),
        })
        .unwrap();
    }
    w.finish().unwrap();
    std::fs::read(path).unwrap()
}

#[test]
fn damaged_files_with_tf_poses_and_lz4_chunks() {
    // The library's own proptest garbles a zstd + PoseStamped file; this one
    // the other layouts the writer makes.
    let dir = tempfile::tempdir().unwrap();
    let files = [
        recording(true, McapCompression::Lz4, &dir.path().join("a.mcap")),
        recording(true, McapCompression::None, &dir.path().join("b.mcap")),
        recording(false, McapCompression::Lz4, &dir.path().join("c.mcap")),
    ];
    fuzz(
        "damaged_files_with_tf_poses_and_lz4_chunks",
        1500,
        (
            0usize..3,
            any::<usize>(),
            prop::collection::vec((any::<usize>(), any::<u8>()), 0..6),
            prop::option::of((
                any::<usize>(),
                prop_oneof![Just(u64::MAX), Just(1u64 << 30), Just(0u64), any::<u64>()],
            )),
        ),
        |(which, cut, flips, length)| {
            let mut bytes = files[which].clone();
            let n = bytes.len();
            for (at, v) in flips {
                bytes[at % n] = v;
            }
            if let Some((at, v)) = length {
                let at = at % (n - 8);
                bytes[at..at + 8].copy_from_slice(&v.to_le_bytes());
            }
            bytes.truncate(cut % (n + 1));
            let path = dir.path().join("garbled.mcap");
            std::fs::write(&path, &bytes).unwrap();
            exercise(&path);
        },
    );
}
