//! `lintel`: the command-line front end — launcher, recordings, models, solver.
//!
//! Exit codes follow the `mcap` CLI: 0 ok, 1 error, 2 usage, 3 completed with data loss.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cmd;
mod launch;

// `lintel worker` is a map worker on another host, and `lintel run
// --in-process` runs the map workers as threads: they allocate as the
// map-worker service does (BENCHMARKS.md, "map workers' allocator").
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(
    name = "lintel",
    version,
    about = "Semantic maps from 2D laser recordings: doors, walls and other, by collective classification"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Start the process graph of a manifest and replay a recording (or a segment map) through it.
    Run(cmd::run::Args),
    /// Check a manifest and report every problem with file, line and field.
    Validate(cmd::validate::Args),
    /// Print the process graph of a manifest (Mermaid or DOT).
    Graph(cmd::graph::Args),
    /// Show the per-node logs of a run.
    Logs(cmd::logs::Args),
    /// Remove shared memory and other resources left behind by dead runs.
    Clean(cmd::clean::Args),
    /// Convert a log from another format into an MCAP recording.
    Convert(cmd::convert::Args),
    /// Print the channels, message counts and duration of an MCAP recording.
    Info(cmd::info::Args),
    /// Simulate a building with ground truth and record a laser replay of it.
    Simulate(cmd::simulate::Args),
    /// Extract the fused segment map of a recording (no classification).
    Segment(cmd::segment::Args),
    /// Compute features and relations of a segment map, and cross-check them.
    Features(cmd::features::Args),
    /// Check and ground CRALC ontologies.
    Model(cmd::model::Args),
    /// Learn the parameters of a CRALC model template from labelled segment maps.
    Train(cmd::train::Args),
    /// Solve a UAI network: MPE assignment and its log10 probability.
    Solve(cmd::solve::Args),
    /// Measure lintel's hot paths side by side.
    Bench(cmd::bench::Args),
    /// Score lintel's labels against ground truth (leave-one-map-out on labelled maps)
    Eval(cmd::eval::Args),
    /// Map workers on this host for a run on another (`lintel run --listen`), over Zenoh.
    Worker(cmd::worker::Args),
}

/// Environment variable overriding the file-creation mask (octal, e.g. `022`).
const UMASK_ENV: &str = "LINTEL_UMASK";

/// Files, directories and shared memory that lintel and the nodes it starts
/// create are the running user's only (mask `077`), unless `LINTEL_UMASK`
/// says otherwise. Children inherit the mask.
fn apply_umask() -> Result<(), String> {
    let mask = match std::env::var(UMASK_ENV) {
        Ok(v) => u32::from_str_radix(v.trim(), 8)
            .ok()
            .filter(|m| *m <= 0o777)
            .ok_or_else(|| {
                format!("{UMASK_ENV}='{v}' is not an octal file mode mask (e.g. 022)")
            })?,
        Err(_) => 0o077,
    };
    // SAFETY: umask only swaps the process's mask.
    unsafe { libc::umask(mask as libc::mode_t) };
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(e) = apply_umask() {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    let result = match cli.command {
        Command::Run(a) => cmd::run::run(a),
        Command::Validate(a) => cmd::validate::run(a),
        Command::Worker(a) => cmd::worker::run(a),
        Command::Graph(a) => cmd::graph::run(a),
        Command::Logs(a) => cmd::logs::run(a),
        Command::Clean(a) => cmd::clean::run(a),
        Command::Convert(a) => cmd::convert::run(a),
        Command::Info(a) => cmd::info::run(a),
        Command::Simulate(a) => cmd::simulate::run(a),
        Command::Segment(a) => cmd::segment::run(a),
        Command::Features(a) => cmd::features::run(a),
        Command::Model(a) => cmd::model::run(a),
        Command::Train(a) => cmd::train::run(a),
        Command::Solve(a) => cmd::solve::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Eval(a) => cmd::eval::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
