//! Writing recordings as MCAP in the ROS 2 convention.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::error::RecordingError;
use crate::mcap_io::ros2::{self, Header, LaserScanMsg, Pose, PoseStampedMsg, Quaternion, Time};
use crate::mcap_io::ScanTopics;
use crate::scan::LaserScan;

/// Chunk compression of written files. Python `mcap` reads all three.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum McapCompression {
    #[default]
    Zstd,
    Lz4,
    None,
}

/// How [`McapRecordingWriter`] lays out a recording.
#[derive(Debug, Clone)]
pub struct WriterOptions {
    /// Write the pose as `tf2_msgs/msg/TFMessage` on `topics.tf` (map → scan
    /// frame) instead of `geometry_msgs/msg/PoseStamped` on `topics.pose`.
    pub pose_as_tf: bool,
    pub compression: McapCompression,
    /// Uncompressed bytes per chunk (`None`: the mcap crate's default).
    pub chunk_size: Option<u64>,
    pub topics: ScanTopics,
    /// Parent frame of poses and transforms.
    pub map_frame: String,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            pose_as_tf: false,
            compression: McapCompression::Zstd,
            chunk_size: None,
            topics: ScanTopics::default(),
            map_frame: "map".to_string(),
        }
    }
}

struct ChannelIds {
    id: u16,
    sequence: u32,
}

/// Writes scans (and JSON channels) to `<path>.partial`, renamed to `path` by
/// [`finish`](Self::finish): a crash never leaves a truncated file under the
/// final name. Dropping the writer without `finish` deletes the partial file.
pub struct McapRecordingWriter {
    path: PathBuf,
    partial_path: PathBuf,
    options: WriterOptions,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    scan_channel: Option<ChannelIds>,
    pose_channel: Option<ChannelIds>,
    tf_channel: Option<ChannelIds>,
    tf_static_channel: Option<ChannelIds>,
    json_channels: BTreeMap<String, ChannelIds>,
    scans_written: u64,
}

fn partial_path_of(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".partial");
    PathBuf::from(name)
}

impl McapRecordingWriter {
    pub fn create(path: &Path, options: WriterOptions) -> Result<Self, RecordingError> {
        let partial_path = partial_path_of(path);
        let file = File::create(&partial_path).map_err(|e| RecordingError::io(&partial_path, e))?;
        let compression = match options.compression {
            McapCompression::Zstd => Some(mcap::Compression::Zstd),
            McapCompression::Lz4 => Some(mcap::Compression::Lz4),
            McapCompression::None => None,
        };
        let mut write_options = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("lintel-recordings/", env!("CARGO_PKG_VERSION")))
            .compression(compression);
        if options.chunk_size.is_some() {
            write_options = write_options.chunk_size(options.chunk_size);
        }
        let writer = write_options
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|e| RecordingError::Write {
                path: partial_path.clone(),
                problem: e.to_string(),
            })?;
        Ok(Self {
            path: path.to_path_buf(),
            partial_path,
            options,
            writer: Some(writer),
            scan_channel: None,
            pose_channel: None,
            tf_channel: None,
            tf_static_channel: None,
            json_channels: BTreeMap::new(),
            scans_written: 0,
        })
    }

    /// Scans written so far.
    pub fn scans_written(&self) -> u64 {
        self.scans_written
    }

    fn write_error(&self, problem: impl std::fmt::Display) -> RecordingError {
        RecordingError::Write {
            path: self.partial_path.clone(),
            problem: problem.to_string(),
        }
    }

    fn add_channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema_encoding: &str,
        schema: &str,
        message_encoding: &str,
    ) -> Result<ChannelIds, RecordingError> {
        let writer = self.writer.as_mut().expect("writer present until finish");
        let result = writer
            .add_schema(schema_name, schema_encoding, schema.as_bytes())
            .and_then(|schema_id| {
                writer.add_channel(schema_id, topic, message_encoding, &BTreeMap::new())
            });
        let id = result.map_err(|e| self.write_error(format!("adding channel {topic}: {e}")))?;
        Ok(ChannelIds { id, sequence: 0 })
    }

    fn write_message(
        &mut self,
        which: Channel,
        stamp_ns: u64,
        payload: &[u8],
    ) -> Result<(), RecordingError> {
        let ids = match &which {
            Channel::Scan => self.scan_channel.as_mut(),
            Channel::Pose => self.pose_channel.as_mut(),
            Channel::Tf => self.tf_channel.as_mut(),
            Channel::TfStatic => self.tf_static_channel.as_mut(),
            Channel::Json(topic) => self.json_channels.get_mut(topic.as_str()),
        }
        .expect("channel registered before writing");
        let header = mcap::records::MessageHeader {
            channel_id: ids.id,
            sequence: ids.sequence,
            log_time: stamp_ns,
            publish_time: stamp_ns,
        };
        ids.sequence = ids.sequence.wrapping_add(1);
        let writer = self.writer.as_mut().expect("writer present until finish");
        writer
            .write_to_known_channel(&header, payload)
            .map_err(|e| self.write_error(e))
    }

    fn scan_stamp(&self, scan: &LaserScan) -> Result<Time, RecordingError> {
        Time::from_ns(scan.stamp_ns).ok_or_else(|| {
            self.write_error(format!(
                "scan stamp {} ns does not fit a ROS 2 time (int32 seconds)",
                scan.stamp_ns
            ))
        })
    }

    fn ensure_scan_channel(&mut self) -> Result<(), RecordingError> {
        if self.scan_channel.is_none() {
            let topic = self.options.topics.scan.clone();
            let ch = self.add_channel(
                &topic,
                ros2::LASER_SCAN,
                ros2::SCHEMA_ENCODING,
                &ros2::laser_scan_schema(),
                ros2::MESSAGE_ENCODING,
            )?;
            self.scan_channel = Some(ch);
        }
        Ok(())
    }

    /// Writes one scan on the scan topic and its pose (PoseStamped or TF) at
    /// the scan's time, pose first so streaming readers have it in hand.
    pub fn write_scan(&mut self, scan: &LaserScan) -> Result<(), RecordingError> {
        let stamp = self.scan_stamp(scan)?;
        if self.pose_channel.is_none() {
            self.ensure_scan_channel()?;
            let ch = if self.options.pose_as_tf {
                let topic = self.options.topics.tf.clone();
                self.add_channel(
                    &topic,
                    ros2::TF_MESSAGE,
                    ros2::SCHEMA_ENCODING,
                    &ros2::tf_message_schema(),
                    ros2::MESSAGE_ENCODING,
                )?
            } else {
                let topic = self.options.topics.pose.clone();
                self.add_channel(
                    &topic,
                    ros2::POSE_STAMPED,
                    ros2::SCHEMA_ENCODING,
                    &ros2::pose_stamped_schema(),
                    ros2::MESSAGE_ENCODING,
                )?
            };
            self.pose_channel = Some(ch);
        }
        let pose = Pose {
            position: ros2::Vector3 {
                x: scan.pose.x,
                y: scan.pose.y,
                z: 0.0,
            },
            orientation: Quaternion::from_yaw(scan.pose.theta),
        };
        let pose_payload = if self.options.pose_as_tf {
            ros2::to_cdr(
                &ros2::TfMessage {
                    transforms: vec![ros2::TransformStamped {
                        header: Header {
                            stamp,
                            frame_id: self.options.map_frame.clone(),
                        },
                        child_frame_id: scan.frame_id.clone(),
                        transform: ros2::Transform {
                            translation: pose.position,
                            rotation: pose.orientation,
                        },
                    }],
                },
                128,
            )
        } else {
            ros2::to_cdr(
                &PoseStampedMsg {
                    header: Header {
                        stamp,
                        frame_id: self.options.map_frame.clone(),
                    },
                    pose,
                },
                96,
            )
        }
        .map_err(|e| self.write_error(format!("encoding pose: {e}")))?;
        self.write_message(Channel::Pose, scan.stamp_ns, &pose_payload)?;

        self.write_scan_message(scan, stamp)
    }

    /// Writes one scan on the scan topic alone (its pose is the transform
    /// tree's: see [`write_transforms`](Self::write_transforms)).
    pub fn write_scan_without_pose(&mut self, scan: &LaserScan) -> Result<(), RecordingError> {
        let stamp = self.scan_stamp(scan)?;
        self.ensure_scan_channel()?;
        self.write_scan_message(scan, stamp)
    }

    fn write_scan_message(&mut self, scan: &LaserScan, stamp: Time) -> Result<(), RecordingError> {
        let n = scan.ranges.len();
        let msg = LaserScanMsg {
            header: Header {
                stamp,
                frame_id: scan.frame_id.clone(),
            },
            angle_min: scan.angle_min,
            angle_max: scan.angle_min + scan.angle_increment * n.saturating_sub(1) as f32,
            angle_increment: scan.angle_increment,
            time_increment: 0.0,
            scan_time: 0.0,
            range_min: scan.range_min,
            range_max: scan.range_max,
            ranges: scan.ranges.clone(),
            intensities: Vec::new(),
        };
        let payload = ros2::to_cdr(&msg, 64 + 4 * n)
            .map_err(|e| self.write_error(format!("encoding scan: {e}")))?;
        self.write_message(Channel::Scan, scan.stamp_ns, &payload)?;
        self.scans_written += 1;
        Ok(())
    }

    /// Writes one `tf2_msgs/msg/TFMessage` of `transforms` (parent, child,
    /// stamp in ns, transform) on the tf topic, or on the tf_static topic
    /// when `is_static`, at log time `log_time_ns`.
    pub fn write_transforms(
        &mut self,
        is_static: bool,
        transforms: &[(&str, &str, u64, crate::tf::Transform3)],
        log_time_ns: u64,
    ) -> Result<(), RecordingError> {
        let (slot, topic) = if is_static {
            (
                &self.tf_static_channel,
                self.options.topics.tf_static.clone(),
            )
        } else {
            (&self.tf_channel, self.options.topics.tf.clone())
        };
        if slot.is_none() {
            let ch = self.add_channel(
                &topic,
                ros2::TF_MESSAGE,
                ros2::SCHEMA_ENCODING,
                &ros2::tf_message_schema(),
                ros2::MESSAGE_ENCODING,
            )?;
            if is_static {
                self.tf_static_channel = Some(ch);
            } else {
                self.tf_channel = Some(ch);
            }
        }
        let mut list = Vec::with_capacity(transforms.len());
        for (parent, child, stamp_ns, t) in transforms {
            let stamp = Time::from_ns(*stamp_ns).ok_or_else(|| {
                self.write_error(format!(
                    "transform stamp {stamp_ns} ns does not fit a ROS 2 time (int32 seconds)"
                ))
            })?;
            list.push(ros2::TransformStamped {
                header: Header {
                    stamp,
                    frame_id: parent.to_string(),
                },
                child_frame_id: child.to_string(),
                transform: (*t).into(),
            });
        }
        let payload = ros2::to_cdr(
            &ros2::TfMessage { transforms: list },
            64 + 128 * transforms.len(),
        )
        .map_err(|e| self.write_error(format!("encoding transforms: {e}")))?;
        let which = if is_static {
            Channel::TfStatic
        } else {
            Channel::Tf
        };
        self.write_message(which, log_time_ns, &payload)
    }

    /// Writes a JSON message on `topic` (schema encoding `jsonschema`,
    /// message encoding `json`), e.g. `/ground_truth` or a
    /// `foxglove.SceneUpdate`. The first call for a topic fixes its schema.
    pub fn write_json(
        &mut self,
        topic: &str,
        schema_name: &str,
        json_schema: &str,
        value: &impl serde::Serialize,
        stamp_ns: u64,
    ) -> Result<(), RecordingError> {
        if !self.json_channels.contains_key(topic) {
            let ch = self.add_channel(topic, schema_name, "jsonschema", json_schema, "json")?;
            self.json_channels.insert(topic.to_string(), ch);
        }
        let payload = serde_json::to_vec(value).map_err(|e| self.write_error(e))?;
        self.write_message(Channel::Json(topic.to_string()), stamp_ns, &payload)
    }

    /// Writes the summary, flushes to disk and renames `<path>.partial` to
    /// `path`. On failure (a full disk) the partial file is removed: there
    /// is a whole recording under `path`, or nothing.
    pub fn finish(mut self) -> Result<(), RecordingError> {
        let result = self.finish_and_rename();
        if result.is_err() {
            let _ = std::fs::remove_file(&self.partial_path);
        }
        result
    }

    fn finish_and_rename(&mut self) -> Result<(), RecordingError> {
        let mut writer = self.writer.take().expect("writer present until finish");
        writer.finish().map_err(|e| self.write_error(e))?;
        let buffered = writer.into_inner();
        let file = buffered
            .into_inner()
            .map_err(|e| RecordingError::io(&self.partial_path, e.into_error()))?;
        file.sync_all()
            .map_err(|e| RecordingError::io(&self.partial_path, e))?;
        drop(file);
        std::fs::rename(&self.partial_path, &self.path)
            .map_err(|e| RecordingError::io(&self.path, e))?;
        Ok(())
    }
}

enum Channel {
    Scan,
    Pose,
    Tf,
    TfStatic,
    Json(String),
}

impl Drop for McapRecordingWriter {
    fn drop(&mut self) {
        // Not finished: the partial file is not a recording; remove it. (The
        // mcap writer finishes itself on drop, so drop it before removing.)
        if let Some(writer) = self.writer.take() {
            drop(writer);
            let _ = std::fs::remove_file(&self.partial_path);
        }
    }
}
