//! What every lintel service shares around its stage: the [`Stage`] a
//! service implements beside its `main`, the `main` itself
//! ([`service_main`]), the same stage run as a thread of
//! `lintel run --in-process` ([`run_stage`]), and the live view's thinned
//! feeds ([`live_feed`]).
//!
//! A stage is written once against the bus, so it runs the same as a
//! separate process (iceoryx2) or as a thread (crossbeam channels). It opens
//! its ports, loops over events and closes its outputs at end of stream;
//! algorithms live in the library crates, a stage only moves data between
//! them and the bus.

use std::process::ExitCode;

use bus::Node;
use clap::Parser;

pub mod live_feed;

/// What a stage declares of itself: the launcher gathers these into the
/// catalogue manifests are checked against.
pub use manifest::{live_port, optional_port, port, Answered, Channels, PayloadType, ServiceInfo};

/// One service's stage: its declaration, its command line, its loop.
pub trait Stage {
    /// The service's name in manifests, its ports with their payloads, and
    /// the channels the launcher adds for it. The ports `run` opens are
    /// these.
    const INFO: ServiceInfo;
    /// Its command line (a manifest node's `args`).
    type Args: Parser;
    /// Run on `node` until its inputs end or a stop comes.
    fn run(node: &Node, args: Self::Args) -> anyhow::Result<()>;
}

/// Parse `argv` (argv[0] is the program name) and run stage `S` on `node`.
pub fn run_stage<S: Stage>(node: &Node, argv: &[String]) -> anyhow::Result<()> {
    S::run(node, S::Args::try_parse_from(argv)?)
}

/// The whole `main` of a service binary: parse the command line, join the
/// graph, run, report. Exit codes: 0 ok, 1 error, 2 usage, 3 data loss.
pub fn service_main<S: Stage>() -> ExitCode {
    let service = S::INFO.name;
    let argv: Vec<String> = std::env::args().collect();
    // Usage errors first, before joining the graph (clap exits 2 with its message).
    let args = match S::Args::try_parse_from(&argv) {
        Ok(a) => a,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(e.exit_code() as u8);
        }
    };
    let node = match Node::init_from_env() {
        Ok(n) => n,
        Err(e) => {
            eprintln!("{service}: {e}");
            return ExitCode::from(1);
        }
    };
    let result = S::run(&node, args);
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

/// Whether a stage should stop: the bus said so.
pub fn stopped(node: &Node) -> anyhow::Result<()> {
    if node.stop_requested() {
        return Err(bus::BusError::Stopped.into());
    }
    Ok(())
}
