//! MCAP recordings in the ROS 2 convention.
//!
//! Scans are `sensor_msgs/msg/LaserScan` on `/scan`, poses
//! `geometry_msgs/msg/PoseStamped` on `/pose` (or a transform tree of
//! `tf2_msgs/msg/TFMessage` on `/tf` and `/tf_static`), schema encoding `ros2msg` with full definitions,
//! message encoding `cdr`; ground truth and labels are JSON channels.
//! Files written here decode with Python's `mcap-ros2-support`.

pub mod reader;
pub mod records;
pub mod ros2;
pub mod writer;

pub use reader::{
    read_json_channel, read_summary, ChannelSummary, McapScanReader, McapSummary, ReadStats,
    TfOptions,
};
pub use writer::{McapCompression, McapRecordingWriter, WriterOptions};

/// Topics of the scan, pose and transform channels.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScanTopics {
    pub scan: String,
    pub pose: String,
    pub tf: String,
    /// Transforms valid for the whole recording (`/tf_static`).
    pub tf_static: String,
    /// Only these topics are read (`--topics`, as `ros2 bag play --topics`):
    /// a channel of any other topic is skipped as if it were not recorded.
    /// `None`: every topic.
    pub only: Option<Vec<String>>,
}

impl ScanTopics {
    /// Whether messages of `topic` are read at all (see [`ScanTopics::only`]).
    pub fn reads(&self, topic: &str) -> bool {
        self.only
            .as_ref()
            .is_none_or(|only| only.iter().any(|t| t == topic))
    }
}

impl Default for ScanTopics {
    fn default() -> Self {
        Self {
            scan: "/scan".into(),
            pose: "/pose".into(),
            tf: "/tf".into(),
            tf_static: "/tf_static".into(),
            only: None,
        }
    }
}

#[cfg(test)]
mod tests;
