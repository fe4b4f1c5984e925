//! Format conversions: CARMEN log → MCAP recording, with a pose per scan
//! or with the transform tree a robot records after SLAM.

use std::path::Path;

use crate::carmen::CarmenReader;
use crate::error::RecordingError;
use crate::mcap_io::{McapRecordingWriter, WriterOptions};
use crate::tf::Transform3;

/// How often `map → odom` is written in a tree conversion (ns): 2 Hz, as a
/// SLAM node publishes its correction.
pub const MAP_TO_ODOM_PERIOD_NS: u64 = 500_000_000;

/// Frames of a tree conversion.
pub const MAP_FRAME: &str = "map";
pub const ODOM_FRAME: &str = "odom";
pub const BASE_FRAME: &str = "base_link";

/// What a conversion did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ConvertReport {
    pub scans_written: u64,
    /// Scans whose CARMEN time stamp did not increase and were re-stamped.
    pub repaired_stamps: usize,
    /// Scans whose stamp was unusable (negative, not finite, a wrapped
    /// counter's jump) and were stamped from the line order.
    pub broken_stamps: usize,
}

/// Streams the `FLASER` scans of a CARMEN log into an MCAP recording (scan +
/// pose per scan). On error (a log without any scan is one) nothing is
/// left under `output`.
pub fn convert_carmen_to_mcap(
    input: &Path,
    output: &Path,
    options: WriterOptions,
    timestamps: crate::carmen::CarmenTimestamps,
) -> Result<ConvertReport, RecordingError> {
    convert(input, output, options, timestamps, false)
}

/// Streams the `FLASER` scans of a CARMEN log into an MCAP recording shaped
/// as a robot's bag after SLAM, with no `/pose`:
///
/// * `/scan` in the scan's frame (`laser`);
/// * `/tf_static` `base_link → laser`, once with the first scan: the laser's
///   mount as the log's `PARAM robot_frontlaser_offset`, `_side_offset` and
///   `_angular_offset` state it (each 0 when not stated: identity for a log
///   that states none). A FLASER line's corrected `x y theta` is the
///   laser's pose and `odom_x odom_y odom_theta` the robot's, but they are
///   in different frames (map, odometry), so the mount cannot be read off
///   the two;
/// * `/tf` `odom → base_link` with every scan: the raw odometry of its line;
/// * `/tf` `map → odom` at 2 Hz ([`MAP_TO_ODOM_PERIOD_NS`]) and with the
///   last scan, each such that `map → odom ∘ odom → base_link ∘ base_link →
///   laser` is the corrected laser pose at that scan. Between two of them a
///   tf reader interpolates, so a scan's pose is exact when the correction
///   (the odometry's drift) changes linearly between them.
///
/// A scan whose odometry fields are not finite numbers is an error naming
/// the line.
pub fn convert_carmen_to_tf_tree(
    input: &Path,
    output: &Path,
    options: WriterOptions,
    timestamps: crate::carmen::CarmenTimestamps,
) -> Result<ConvertReport, RecordingError> {
    convert(input, output, options, timestamps, true)
}

/// The tree state of a conversion: the mount, and the last `map → odom`.
struct Tree {
    mount: Transform3,
    /// Stamp of the last `map → odom` written.
    written_ns: Option<u64>,
    /// The last scan's `map → odom` (stamp, transform), not written yet.
    unwritten: Option<(u64, Transform3)>,
}

fn convert(
    input: &Path,
    output: &Path,
    options: WriterOptions,
    timestamps: crate::carmen::CarmenTimestamps,
    tree: bool,
) -> Result<ConvertReport, RecordingError> {
    let mut reader = CarmenReader::open(input)?.with_timestamps(timestamps);
    let mut writer = McapRecordingWriter::create(output, options)?;
    let mut state: Option<Tree> = None;
    while let Some(scan) = reader.next() {
        let scan = scan?;
        // A CARMEN time the MCAP cannot hold is the log's fault: say where.
        if crate::mcap_io::ros2::Time::from_ns(scan.stamp_ns).is_none() {
            return Err(RecordingError::CarmenLine {
                path: input.to_path_buf(),
                line: reader.line(),
                field: "timestamp".into(),
                problem: format!(
                    "{} s is after 2038-01-19, beyond a ROS 2 time (int32 seconds)",
                    scan.stamp_ns / 1_000_000_000
                ),
            });
        }
        if !tree {
            writer.write_scan(&scan)?;
            continue;
        }
        let odometry = reader
            .odometry()
            .ok_or_else(|| RecordingError::CarmenLine {
                path: input.to_path_buf(),
                line: reader.line(),
                field: "odom_x odom_y odom_theta".into(),
                problem: "not finite numbers: the robot's odometry is needed for odom → base_link"
                    .into(),
            })?;
        let t = scan.stamp_ns;
        let tree = match &mut state {
            Some(tree) => tree,
            None => {
                let m = reader.params().laser_mount();
                let mount = Transform3::planar(m.x, m.y, m.theta);
                writer.write_transforms(true, &[(BASE_FRAME, &scan.frame_id, t, mount)], t)?;
                state.insert(Tree {
                    mount,
                    written_ns: None,
                    unwritten: None,
                })
            }
        };
        let odom_base = Transform3::planar(odometry.x, odometry.y, odometry.theta);
        let laser = Transform3::planar(scan.pose.x, scan.pose.y, scan.pose.theta);
        let map_odom = laser
            .compose(&tree.mount.inverse())
            .compose(&odom_base.inverse());
        if tree
            .written_ns
            .is_none_or(|w| t >= w.saturating_add(MAP_TO_ODOM_PERIOD_NS))
        {
            writer.write_transforms(false, &[(MAP_FRAME, ODOM_FRAME, t, map_odom)], t)?;
            tree.written_ns = Some(t);
            tree.unwritten = None;
        } else {
            tree.unwritten = Some((t, map_odom));
        }
        writer.write_transforms(false, &[(ODOM_FRAME, BASE_FRAME, t, odom_base)], t)?;
        writer.write_scan_without_pose(&scan)?;
    }
    // The last scans need a `map → odom` at or after them to be posed.
    if let Some((t, map_odom)) = state.and_then(|s| s.unwritten) {
        writer.write_transforms(false, &[(MAP_FRAME, ODOM_FRAME, t, map_odom)], t)?;
    }
    let scans_written = writer.scans_written();
    if scans_written == 0 {
        // An empty recording is never what was meant; the writer's partial
        // file goes with it.
        return Err(RecordingError::MissingData {
            path: input.to_path_buf(),
            problem: "no FLASER line in the log: nothing to convert".into(),
        });
    }
    writer.finish()?;
    Ok(ConvertReport {
        scans_written,
        repaired_stamps: reader.repaired_stamps(),
        broken_stamps: reader.broken_stamps(),
    })
}
