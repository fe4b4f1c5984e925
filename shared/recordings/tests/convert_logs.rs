//! All ten CARMEN logs convert to MCAP and read back scan for scan; the
//! Python ROS 2 decoder (`../shared/tools/check_mcap.py`) accepts the files.

use std::path::{Path, PathBuf};
use std::process::Command;

use recordings::mcap_io::{McapScanReader, ScanTopics, WriterOptions};
use recordings::{convert_carmen_to_mcap, read_carmen_log, read_summary};

const LOGS: [(&str, usize); 10] = [
    ("intel", 910),
    ("freiburg-079", 4791),
    ("freiburg-101", 292),
    ("csail", 406),
    ("aces", 440),
    ("belgioioso", 395),
    ("orebro", 237),
    ("fhw", 488),
    ("acapulco", 861),
    ("freiburg-campus", 2008),
];

fn project_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn carmen_log(name: &str) -> PathBuf {
    let path = project_root().join(format!("../shared/datasets/carmen/{name}.log.gz"));
    assert!(
        path.is_file(),
        "CARMEN log {} not found (the shared data set must sit beside the project root)",
        path.display()
    );
    path
}

#[test]
fn all_ten_logs_convert_and_read_back() {
    let dir = tempfile::tempdir().unwrap();
    for (i, (name, count)) in LOGS.into_iter().enumerate() {
        let out = dir.path().join(format!("{name}.mcap"));
        // Alternate the pose layout so both are covered on real data.
        let options = WriterOptions {
            pose_as_tf: i % 2 == 1,
            ..Default::default()
        };
        let report = convert_carmen_to_mcap(&carmen_log(name), &out, options, Default::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(report.scans_written as usize, count, "{name}");
        let summary = read_summary(&out).unwrap();
        assert_eq!(
            summary.channel("/scan").unwrap().message_count as usize,
            count,
            "{name}"
        );
        let original = read_carmen_log(&carmen_log(name)).unwrap();
        let mut reader = McapScanReader::open(&out, &ScanTopics::default()).unwrap();
        let mut n = 0;
        for (scan, orig) in reader.by_ref().zip(&original.scans) {
            let scan = scan.unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(scan.stamp_ns, orig.stamp_ns);
            assert_eq!(scan.ranges, orig.ranges);
            assert_eq!(
                (scan.angle_min, scan.angle_increment),
                (orig.angle_min, orig.angle_increment)
            );
            assert!(
                (scan.pose.x - orig.pose.x).abs() < 1e-9
                    && (scan.pose.y - orig.pose.y).abs() < 1e-9
            );
            let dtheta = (scan.pose.theta - orig.pose.theta).rem_euclid(std::f64::consts::TAU);
            assert!(
                !(1e-9..=std::f64::consts::TAU - 1e-9).contains(&dtheta),
                "{name}: theta"
            );
            n += 1;
        }
        assert_eq!(n, count, "{name}");
        assert_eq!(reader.stats().backward_scan_times, 0);
        std::fs::remove_file(&out).unwrap();
    }
}

fn python() -> String {
    std::env::var("LINTEL_PYTHON").unwrap_or_else(|_| "python3".to_string())
}

fn check_with_python(file: &Path, expect_scans: usize) -> String {
    let py = python();
    let probe = Command::new(&py)
        .args(["-c", "import mcap, mcap_ros2, numpy"])
        .output();
    match probe {
        Ok(o) if o.status.success() => {}
        Ok(o) => panic!(
            "Python `{py}` lacks the mcap modules ({}): run `pip install mcap mcap-ros2-support numpy` (e.g. in a venv) and set LINTEL_PYTHON to that interpreter",
            String::from_utf8_lossy(&o.stderr).trim()
        ),
        Err(e) => panic!("cannot run Python `{py}` ({e}): install Python 3 with `pip install mcap mcap-ros2-support numpy` and set LINTEL_PYTHON"),
    }
    let script = project_root().join("../shared/tools/check_mcap.py");
    assert!(script.is_file(), "{} not found", script.display());
    let out = Command::new(&py)
        .arg(&script)
        .arg(file)
        .args(["--expect-scans", &expect_scans.to_string()])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "check_mcap.py failed on {}:\n{stdout}\n{}",
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

#[test]
fn python_ros2_decoder_reads_converted_logs() {
    let dir = tempfile::tempdir().unwrap();
    for (name, count, tf) in [("intel", 910, false), ("orebro", 237, true)] {
        let out = dir.path().join(format!("{name}.mcap"));
        convert_carmen_to_mcap(
            &carmen_log(name),
            &out,
            WriterOptions {
                pose_as_tf: tf,
                ..Default::default()
            },
            Default::default(),
        )
        .unwrap();
        let printed = check_with_python(&out, count);
        let pose_topic = if tf {
            "/tf[tf2_msgs/msg/TFMessage]"
        } else {
            "/pose[geometry_msgs/msg/PoseStamped]"
        };
        assert!(
            printed.contains(&format!("/scan[sensor_msgs/msg/LaserScan]={count}")),
            "{printed}"
        );
        assert!(
            printed.contains(&format!("{pose_topic}={count}")),
            "{printed}"
        );
    }
}

/// `check_mcap.py` decodes with the ROS 2 decoder only, so it rejects any
/// JSON channel (DecoderNotFoundError); JSON channels are checked with the
/// plain Python `mcap` reader instead.
const PY_JSON_CHECK: &str = r#"
import json, sys
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
ros2 = DecoderFactory()
counts = {}
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages():
        if channel.message_encoding == "json":
            json.loads(message.data)
        else:
            ros2.decoder_for(channel.message_encoding, schema)(message.data)
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
print(" ".join(f"{t}={n}" for t, n in sorted(counts.items())))
"#;

#[test]
fn python_reads_lz4_and_json_channels() {
    use recordings::mcap_io::{McapCompression, McapRecordingWriter};
    let dir = tempfile::tempdir().unwrap();
    let rec = read_carmen_log(&carmen_log("orebro")).unwrap();
    let write = |path: &Path, with_json: bool| {
        let options = WriterOptions {
            compression: McapCompression::Lz4,
            ..Default::default()
        };
        let mut w = McapRecordingWriter::create(path, options).unwrap();
        for s in &rec.scans[..20] {
            w.write_scan(s).unwrap();
        }
        if with_json {
            let value = serde_json::json!({"segments": [{"x1": 0.0, "y1": 0.0, "x2": 1.0, "y2": 0.0, "label": "wall"}]});
            w.write_json(
                "/ground_truth",
                "lintel.GroundTruth",
                r#"{"type":"object"}"#,
                &value,
                rec.scans[19].stamp_ns,
            )
            .unwrap();
        }
        w.finish().unwrap();
    };
    let lz4 = dir.path().join("lz4.mcap");
    write(&lz4, false);
    check_with_python(&lz4, 20);

    let gt = dir.path().join("gt.mcap");
    write(&gt, true);
    check_with_python(&dir.path().join("lz4.mcap"), 20);
    let out = Command::new(python())
        .args(["-c", PY_JSON_CHECK])
        .arg(&gt)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(stdout.trim(), "/ground_truth=1 /pose=20 /scan=20");
}
