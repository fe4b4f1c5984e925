//! `lintel bench`: the figures of BENCHMARKS.md, each measured side by side
//! in one run. One module per bench: `bench_ipc`, `bench_stitch`,
//! `bench_scale`, `bench_soak`, `bench_hang`, `bench_reader`, `bench_bags`,
//! `bench_remote`, `bench_ports`.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};

use anyhow::{bail, Context};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub which: Which,
}

#[derive(clap::Subcommand)]
pub enum Which {
    /// Bus latency (processes vs threads) and whole-graph replay times.
    Ipc(super::bench_ipc::IpcArgs),
    /// Stitched partition labels against one unpartitioned MAP solve of each map.
    Stitch(super::bench_stitch::StitchArgs),
    /// End-to-end classification of simulated campuses of growing size, by 1 and 2 workers.
    Scale(super::bench_scale::ScaleArgs),
    /// A long looped replay: memory and shared memory over time, drops at the end.
    Soak(super::bench_soak::SoakArgs),
    /// A map worker hung (SIGSTOP) mid-run against the fault-free run.
    Hang(super::bench_hang::HangArgs),
    /// The scan reader's peak memory on CARMEN logs of growing length.
    Reader(super::bench_reader::ReaderArgs),
    /// The scan reader's peak memory on MCAP recordings of 0.25 to 2 GiB.
    BigRecording(super::bench_bags::BigArgs),
    /// The scan reader's loop on a bag with `/pose` against one with a TF tree.
    TfReplay(super::bench_bags::TfReplayArgs),
    /// A map worker on another host (a network namespace) against a local one.
    Remote(super::bench_remote::RemoteArgs),
    /// Opening a node and its ports with the run's iceoryx2 files in memory
    /// against on the temp dir, in process and in whole runs.
    Ports(super::bench_ports::PortsArgs),
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match args.which {
        Which::Ipc(a) => super::bench_ipc::run_ipc(a),
        Which::Stitch(a) => super::bench_stitch::run_stitch(a),
        Which::Scale(a) => super::bench_scale::run_scale(a),
        Which::Soak(a) => super::bench_soak::run_soak(a),
        Which::Hang(a) => super::bench_hang::run_hang(a),
        Which::Reader(a) => super::bench_reader::run_reader(a),
        Which::BigRecording(a) => super::bench_bags::run_big(a),
        Which::TfReplay(a) => super::bench_bags::run_tf_replay(a),
        Which::Remote(a) => super::bench_remote::run_remote(a),
        Which::Ports(a) => super::bench_ports::run_ports(a),
    }
}

// Shared by the benches.

/// Segments per corridor of the simulated campus (measured: 72–76).
pub(crate) const CAMPUS_SEGMENTS_PER_CORRIDOR: usize = 74;

/// The clock `clock` (`CLOCK_MONOTONIC`, `CLOCK_THREAD_CPUTIME_ID`, …) in
/// nanoseconds.
pub(crate) fn clock_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec we pass; the benches ask
    // only for clocks Linux always has.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Run `cmd` to its end as a bench runs a `lintel` command: no input, its
/// output dropped, its stderr kept for the error; with the wall time it
/// took, in seconds.
pub(crate) fn output_timed(cmd: &mut Command) -> anyhow::Result<(std::process::Output, f64)> {
    cmd.stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let start = std::time::Instant::now();
    let output = cmd
        .output()
        .with_context(|| format!("running {}", cmd.get_program().to_string_lossy()))?;
    Ok((output, start.elapsed().as_secs_f64()))
}

pub(crate) fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".into())
}

pub(crate) fn tempdir() -> anyhow::Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!("lintel-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}

pub(crate) fn read_run_stats(dir: &Path) -> anyhow::Result<Vec<bus::NodeStats>> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let p = e?.path();
        if p.to_string_lossy().ends_with(".stats.json") {
            v.push(bus::NodeStats::read(&p).with_context(|| format!("reading {}", p.display()))?);
        }
    }
    Ok(v)
}

/// The simulated campus of about `target` segments in `maps_dir` (made
/// with `lintel simulate` unless it is there already).
pub(crate) fn simulated_campus(
    exe: &Path,
    maps_dir: &Path,
    target: usize,
) -> anyhow::Result<PathBuf> {
    let corridors = target.div_ceil(CAMPUS_SEGMENTS_PER_CORRIDOR).max(1);
    let map = maps_dir.join(format!("campus-{corridors}.csv"));
    if !map.exists() {
        eprintln!("bench: simulating a campus of {corridors} corridors...");
        let st = Command::new(&exe)
            .args([
                "simulate",
                "--layout",
                "campus",
                "--seed",
                "1",
                "--corridors",
            ])
            .arg(corridors.to_string())
            .arg("--segments-out")
            .arg(&map)
            .stdout(Stdio::null())
            .status()
            .context("running lintel simulate")?;
        if !st.success() {
            bail!("lintel simulate failed with {st}");
        }
    }
    Ok(map)
}
