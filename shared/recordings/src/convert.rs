//! Format conversions: CARMEN log → MCAP recording.

use std::path::Path;

use crate::carmen::CarmenReader;
use crate::error::RecordingError;
use crate::mcap_io::{McapRecordingWriter, WriterOptions};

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
    let mut reader = CarmenReader::open(input)?.with_timestamps(timestamps);
    let mut writer = McapRecordingWriter::create(output, options)?;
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
        writer.write_scan(&scan)?;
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
