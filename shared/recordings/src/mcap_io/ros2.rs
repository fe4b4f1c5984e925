//! ROS 2 message definitions (`ros2msg` schemas) and their CDR payloads.
//!
//! Schemas carry the full definition with every dependent type appended after
//! a line of `=` and `MSG: pkg/Type`, the layout `ros2 bag` and Foxglove write
//! and `mcap-ros2-support` parses.

use serde::{Deserialize, Serialize};

pub const LASER_SCAN: &str = "sensor_msgs/msg/LaserScan";
pub const POSE_STAMPED: &str = "geometry_msgs/msg/PoseStamped";
pub const TF_MESSAGE: &str = "tf2_msgs/msg/TFMessage";
pub const SCHEMA_ENCODING: &str = "ros2msg";
pub const MESSAGE_ENCODING: &str = "cdr";

const SEPARATOR: &str =
    "================================================================================";

const HEADER_DEF: &str = "\
# Standard metadata for higher-level stamped data types.
builtin_interfaces/Time stamp
string frame_id
";

const TIME_DEF: &str = "\
int32 sec
uint32 nanosec
";

const POSE_DEF: &str = "\
Point position
Quaternion orientation
";

const POINT_DEF: &str = "\
float64 x
float64 y
float64 z
";

const QUATERNION_DEF: &str = "\
float64 x 0
float64 y 0
float64 z 0
float64 w 1
";

const VECTOR3_DEF: &str = "\
float64 x
float64 y
float64 z
";

fn with_dependencies(main: &str, deps: &[(&str, &str)]) -> String {
    let mut text = main.to_string();
    for (name, def) in deps {
        text.push_str(SEPARATOR);
        text.push('\n');
        text.push_str("MSG: ");
        text.push_str(name);
        text.push('\n');
        text.push_str(def);
    }
    text
}

/// Full `ros2msg` definition of `sensor_msgs/msg/LaserScan`.
pub fn laser_scan_schema() -> String {
    with_dependencies(
        "\
# Single scan from a planar laser range-finder
std_msgs/Header header # timestamp in the header is the acquisition time of the first ray in the scan.
float32 angle_min        # start angle of the scan [rad]
float32 angle_max        # end angle of the scan [rad]
float32 angle_increment  # angular distance between measurements [rad]
float32 time_increment   # time between measurements [seconds]
float32 scan_time        # time between scans [seconds]
float32 range_min        # minimum range value [m]
float32 range_max        # maximum range value [m]
float32[] ranges         # range data [m]
float32[] intensities    # intensity data [device-specific units]
",
        &[("std_msgs/Header", HEADER_DEF), ("builtin_interfaces/Time", TIME_DEF)],
    )
}

/// Full `ros2msg` definition of `geometry_msgs/msg/PoseStamped`.
pub fn pose_stamped_schema() -> String {
    with_dependencies(
        "\
# A Pose with reference coordinate frame and timestamp
std_msgs/Header header
Pose pose
",
        &[
            ("std_msgs/Header", HEADER_DEF),
            ("builtin_interfaces/Time", TIME_DEF),
            ("geometry_msgs/Pose", POSE_DEF),
            ("geometry_msgs/Point", POINT_DEF),
            ("geometry_msgs/Quaternion", QUATERNION_DEF),
        ],
    )
}

/// Full `ros2msg` definition of `tf2_msgs/msg/TFMessage`.
pub fn tf_message_schema() -> String {
    with_dependencies(
        "geometry_msgs/TransformStamped[] transforms\n",
        &[
            (
                "geometry_msgs/TransformStamped",
                "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
            ),
            ("std_msgs/Header", HEADER_DEF),
            ("builtin_interfaces/Time", TIME_DEF),
            (
                "geometry_msgs/Transform",
                "Vector3 translation\nQuaternion rotation\n",
            ),
            ("geometry_msgs/Vector3", VECTOR3_DEF),
            ("geometry_msgs/Quaternion", QUATERNION_DEF),
        ],
    )
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// `None` when the time does not fit ROS 2's signed 32-bit seconds.
    pub fn from_ns(ns: u64) -> Option<Self> {
        let sec = i32::try_from(ns / 1_000_000_000).ok()?;
        Some(Self {
            sec,
            nanosec: (ns % 1_000_000_000) as u32,
        })
    }

    /// `None` for times before the epoch or with `nanosec` ≥ 1 s.
    pub fn to_ns(self) -> Option<u64> {
        if self.sec < 0 || self.nanosec >= 1_000_000_000 {
            return None;
        }
        Some(self.sec as u64 * 1_000_000_000 + self.nanosec as u64)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LaserScanMsg {
    pub header: Header,
    pub angle_min: f32,
    pub angle_max: f32,
    pub angle_increment: f32,
    pub time_increment: f32,
    pub scan_time: f32,
    pub range_min: f32,
    pub range_max: f32,
    pub ranges: Vec<f32>,
    pub intensities: Vec<f32>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quaternion {
    /// Rotation by `yaw` about +z.
    pub fn from_yaw(yaw: f64) -> Self {
        let (s, c) = (yaw / 2.0).sin_cos();
        Self {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }

    /// Heading about +z of the rotation (the planar part).
    pub fn yaw(&self) -> f64 {
        let siny = 2.0 * (self.w * self.z + self.x * self.y);
        let cosy = 1.0 - 2.0 * (self.y * self.y + self.z * self.z);
        siny.atan2(cosy)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseStampedMsg {
    pub header: Header,
    pub pose: Pose,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

impl From<crate::tf::Transform3> for Transform {
    fn from(t: crate::tf::Transform3) -> Self {
        let [x, y, z] = t.translation;
        let [qx, qy, qz, qw] = t.rotation;
        Transform {
            translation: Vector3 { x, y, z },
            rotation: Quaternion {
                x: qx,
                y: qy,
                z: qz,
                w: qw,
            },
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

/// CDR little-endian encapsulation header (`CDR_LE`, no options).
const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Serialises `value` as a ROS 2 CDR payload (encapsulation header included).
pub fn to_cdr<T: Serialize>(value: &T, size_hint: usize) -> Result<Vec<u8>, String> {
    let body = cdr_encoding::to_vec_with_size_hint::<T, byteorder::LittleEndian>(value, size_hint)
        .map_err(|e| e.to_string())?;
    let mut out = Vec::with_capacity(4 + body.len());
    out.extend_from_slice(&CDR_LE_HEADER);
    out.extend_from_slice(&body);
    Ok(out)
}

/// Parses a ROS 2 CDR payload (plain CDR, either byte order).
pub fn from_cdr<'de, T: Deserialize<'de>>(payload: &'de [u8]) -> Result<T, String> {
    if payload.len() < 4 {
        return Err(format!(
            "payload of {} bytes is shorter than the 4-byte CDR encapsulation header",
            payload.len()
        ));
    }
    let body = &payload[4..];
    let decoded = match (payload[0], payload[1]) {
        (0x00, 0x01) => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body),
        (0x00, 0x00) => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body),
        (a, b) => {
            return Err(format!(
                "encapsulation {a:02x} {b:02x} is not plain CDR (00 00 or 00 01)"
            ))
        }
    };
    decoded.map(|(v, _)| v).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn laser_scan_cdr_layout_matches_ros2() {
        let msg = LaserScanMsg {
            header: Header {
                stamp: Time { sec: 1, nanosec: 2 },
                frame_id: "laser".into(),
            },
            angle_min: -1.0,
            angle_max: 1.0,
            angle_increment: 0.5,
            time_increment: 0.0,
            scan_time: 0.0,
            range_min: 0.0,
            range_max: 10.0,
            ranges: vec![1.0, 2.0, 3.0, 4.0, 5.0],
            intensities: vec![],
        };
        let bytes = to_cdr(&msg, 64).unwrap();
        // header(4) + sec(4) nanosec(4) + len(4) "laser\0"(6) + pad(2) + 7*f32(28)
        // + len(4) + 5*f32(20) + len(4)
        assert_eq!(bytes.len(), 4 + 8 + 4 + 6 + 2 + 28 + 4 + 20 + 4);
        assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
        assert_eq!(&bytes[12..16], &6u32.to_le_bytes());
        let back: LaserScanMsg = from_cdr(&bytes).unwrap();
        assert_eq!(back, msg);
    }

    #[test]
    fn yaw_round_trips_through_quaternion() {
        for yaw in [-3.0, -1.0, 0.0, 0.5, 3.1] {
            assert!((Quaternion::from_yaw(yaw).yaw() - yaw).abs() < 1e-12);
        }
    }

    #[test]
    fn schemas_carry_dependencies() {
        let s = laser_scan_schema();
        assert!(
            s.contains("\nMSG: std_msgs/Header\n")
                && s.contains("\nMSG: builtin_interfaces/Time\n")
        );
        assert!(tf_message_schema().contains("MSG: geometry_msgs/TransformStamped\n"));
        assert!(pose_stamped_schema().contains("MSG: geometry_msgs/Quaternion\n"));
    }
}
