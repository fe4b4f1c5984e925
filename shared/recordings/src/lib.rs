//! Recordings: laser scans and poses as they come from a log file.
//!
//! `scan` holds the in-memory types shared by every reader and writer;
//! `carmen` reads Radish CARMEN logs; `mcap_io` reads and writes MCAP files in
//! the ROS 2 convention; `convert` turns one into the other; `segment_map`
//! reads and writes segment map files; `tf` composes transform trees over
//! time (what the MCAP reader uses for `/tf` and `/tf_static`); `bag` finds
//! the files of a rosbag2 folder and `db3` reads its sqlite3 storage;
//! `compressed` reads zstd-compressed bags (file and message modes).

pub mod bag;
pub mod carmen;
mod compressed;
pub mod convert;
pub mod db3;
pub mod error;
pub mod mcap_io;
pub mod replay;
pub mod scan;
pub mod segment_map;
mod source;
pub mod tf;
pub use carmen::{read_carmen_log, CarmenReader};
pub use compressed::{compress_file, compress_message};
pub use convert::{convert_carmen_to_mcap, convert_carmen_to_tf_tree, ConvertReport};
pub use error::RecordingError;
pub use mcap_io::{
    read_json_channel, read_summary, McapRecordingWriter, McapScanReader, McapSummary, ScanTopics,
    WriterOptions,
};
pub use scan::{LaserScan, Recording};
