//! `lintel convert`: turn a log of another format into an MCAP recording.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use recordings::mcap_io::{McapCompression, WriterOptions};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub format: Format,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum CompressionArg {
    Zstd,
    Lz4,
    None,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum TimestampsArg {
    Log,
    Index,
}

#[derive(clap::Subcommand)]
pub enum Format {
    /// A Radish CARMEN log (`FLASER` lines with corrected poses), plain or `.gz`.
    Carmen {
        /// Input log (`.log` or `.log.gz`).
        input: PathBuf,
        /// Output MCAP file (written as `<OUTPUT>.partial`, renamed when complete).
        output: PathBuf,
        /// Write poses as `tf2_msgs/msg/TFMessage` on `/tf` (map → laser)
        /// instead of `geometry_msgs/msg/PoseStamped` on `/pose`.
        #[arg(long, conflicts_with = "tf_tree")]
        tf: bool,
        /// Write the transform tree a robot records after SLAM instead of a
        /// pose per scan: `/tf` map → odom at 2 Hz and odom → base_link (the
        /// line's odometry) at every scan, `/tf_static` base_link → laser
        /// (the log's `robot_frontlaser_*offset` PARAMs, identity without
        /// them); no `/pose`.
        #[arg(long)]
        tf_tree: bool,
        /// Chunk compression.
        #[arg(long, value_enum, default_value = "zstd")]
        compression: CompressionArg,
        /// Scan times: the log's stamps where usable (`log`; a negative,
        /// non-finite or wrapped stamp becomes 100 ms after the previous
        /// scan, with one note that counts them), or the line order alone
        /// (`index`, 10 scans a second).
        #[arg(long, value_enum, default_value = "log")]
        timestamps: TimestampsArg,
    },
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match args.format {
        Format::Carmen {
            input,
            output,
            tf,
            tf_tree,
            compression,
            timestamps,
        } => {
            let options = WriterOptions {
                pose_as_tf: tf,
                compression: match compression {
                    CompressionArg::Zstd => McapCompression::Zstd,
                    CompressionArg::Lz4 => McapCompression::Lz4,
                    CompressionArg::None => McapCompression::None,
                },
                ..WriterOptions::default()
            };
            let timestamps = match timestamps {
                TimestampsArg::Log => recordings::carmen::CarmenTimestamps::Log,
                TimestampsArg::Index => recordings::carmen::CarmenTimestamps::Index,
            };
            let convert = if tf_tree {
                recordings::convert_carmen_to_tf_tree
            } else {
                recordings::convert_carmen_to_mcap
            };
            let report = convert(&input, &output, options, timestamps).with_context(|| {
                format!("converting {} to {}", input.display(), output.display())
            })?;
            if report.broken_stamps > 0 {
                eprintln!(
                    "note: {} scan(s) had no usable time stamp (negative, not a number, or a jump of more than a day: a wrapped counter) and were stamped {} ms after the previous scan (`--timestamps index` uses the line order for every scan)",
                    report.broken_stamps,
                    recordings::carmen::REPAIR_PERIOD_NS / 1_000_000
                );
            }
            if report.repaired_stamps > 0 {
                eprintln!(
                    "note: {} scan(s) had a time stamp that did not increase and were re-stamped {} ms after the previous scan",
                    report.repaired_stamps,
                    recordings::carmen::REPAIR_PERIOD_NS / 1_000_000
                );
            }
            println!(
                "{} scans written to {}",
                report.scans_written,
                output.display()
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}
