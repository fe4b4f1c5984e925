//! The stage code of every lintel service, written once against the bus so it
//! runs the same as a separate process (iceoryx2) or as a thread of
//! `lintel run --in-process` (crossbeam channels).
//!
//! A stage is `run(node, args)`: open its ports, loop over events, close its
//! outputs at end of stream. Algorithms live in the library crates
//! (`geometry`, `features`, `partition`, `cralc`, `inference`; `labelling`
//! classifies and scores, `feature-records` encodes the feature map and
//! cuts and stitches its partitions); a stage only moves data between them
//! and the bus.

use std::process::ExitCode;

use bus::Node;
use clap::Parser;

pub mod dispatch;
pub mod feature_builder;
pub mod foxglove_schema;
pub mod label_aggregator;
pub mod live;
pub mod live_feed;
pub mod map_worker;
pub mod outputs;
pub mod partitioner;
pub mod scan_reader;
pub mod segment_source;
pub mod segmenter;

/// The services this crate implements, by manifest name.
pub const SERVICES: &[&str] = &[
    "scan-reader",
    "segment-source",
    "segmenter",
    "feature-builder",
    "partitioner",
    "map-worker",
    "label-aggregator",
];

/// Run the stage `service` on `node` with command-line `argv` (argv[0] is the
/// program name).
pub fn run_service(service: &str, node: &Node, argv: &[String]) -> anyhow::Result<()> {
    match service {
        "scan-reader" => scan_reader::run(node, scan_reader::Args::try_parse_from(argv)?),
        "segmenter" => segmenter::run(node, segmenter::Args::try_parse_from(argv)?),
        "segment-source" => segment_source::run(node, segment_source::Args::try_parse_from(argv)?),
        "feature-builder" => {
            feature_builder::run(node, feature_builder::Args::try_parse_from(argv)?)
        }
        "partitioner" => partitioner::run(node, partitioner::Args::try_parse_from(argv)?),
        "map-worker" => map_worker::run(node, map_worker::Args::try_parse_from(argv)?),
        "label-aggregator" => {
            label_aggregator::run(node, label_aggregator::Args::try_parse_from(argv)?)
        }
        other => anyhow::bail!("no stage named '{other}' (known: {})", SERVICES.join(", ")),
    }
}

/// The whole `main` of a service binary: parse the command line, join the
/// graph, run, report. Exit codes: 0 ok, 1 error, 2 usage, 3 data loss.
pub fn service_main(service: &str) -> ExitCode {
    let argv: Vec<String> = std::env::args().collect();
    // Usage errors first, before joining the graph (clap exits 2 with its message).
    if let Err(e) = check_args(service, &argv) {
        let _ = e.print();
        return ExitCode::from(e.exit_code() as u8);
    }
    let node = match Node::init_from_env() {
        Ok(n) => n,
        Err(e) => {
            eprintln!("{service}: {e}");
            return ExitCode::from(1);
        }
    };
    let result = run_service(service, &node, &argv);
    let stats = node.finish();
    match (result, stats) {
        (Err(e), _) => {
            if matches!(
                e.downcast_ref::<bus::BusError>(),
                Some(bus::BusError::Stopped)
            ) {
                eprintln!("{service}: stopped");
                return ExitCode::from(0);
            }
            eprintln!("{service}: error: {e:#}");
            ExitCode::from(1)
        }
        (Ok(()), Err(e)) => {
            // The work is done and its outputs went downstream: a stats file
            // that cannot be written (a full disk) is the launcher's loss of
            // a report, not a failure of this node.
            eprintln!("{service}: warning: {e}");
            ExitCode::SUCCESS
        }
        (Ok(()), Ok(stats)) if stats.dropped() > 0 => {
            eprintln!(
                "{service}: completed with data loss: {} batches lost",
                stats.dropped()
            );
            ExitCode::from(3)
        }
        (Ok(()), Ok(_)) => ExitCode::SUCCESS,
    }
}

fn check_args(service: &str, argv: &[String]) -> Result<(), clap::Error> {
    match service {
        "scan-reader" => scan_reader::Args::try_parse_from(argv).map(|_| ()),
        "segmenter" => segmenter::Args::try_parse_from(argv).map(|_| ()),
        "segment-source" => segment_source::Args::try_parse_from(argv).map(|_| ()),
        "feature-builder" => feature_builder::Args::try_parse_from(argv).map(|_| ()),
        "partitioner" => partitioner::Args::try_parse_from(argv).map(|_| ()),
        "map-worker" => map_worker::Args::try_parse_from(argv).map(|_| ()),
        "label-aggregator" => label_aggregator::Args::try_parse_from(argv).map(|_| ()),
        _ => Ok(()),
    }
}

/// Whether a stage should stop: the bus said so.
pub(crate) fn stopped(node: &Node) -> anyhow::Result<()> {
    if node.stop_requested() {
        return Err(bus::BusError::Stopped.into());
    }
    Ok(())
}
