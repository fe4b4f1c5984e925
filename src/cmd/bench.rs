//! `lintel bench ipc`: the process graph's figures, measured side by side in
//! one run.
//!
//! 1. One-hop latency of a segment batch between two processes (iceoryx2
//!    shared memory; the subscriber is this executable started again with a
//!    hidden `--role subscriber`) and between two threads (crossbeam), as a
//!    ping-pong: the publisher stamps `CLOCK_MONOTONIC` into the header, the
//!    subscriber stamps the moment `recv()` hands it the batch (checksum
//!    verification off, payload unread) into a tiny ack, and the publisher
//!    waits for that ack before the next batch, so no hop queues behind
//!    another. Each hop is split into the publisher's `send` call (writing the
//!    batch into the outgoing buffer and checksumming it) and the delivery
//!    after it (what zero copy makes independent of the batch size).
//! 2. Wall time of `lintel run --rate 0` over a recording, multi-process
//!    against `--in-process`, alternating, for the default graph and for a
//!    graph without the MAP workers (scan reader → segmenter → feature builder).

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use bus::{Event, InputSpec, Node, NodeConfig, OutputSpec, Transport};
use wire::{SegmentBatchHeader, Segments, WireSegment};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub which: Which,
}

#[derive(clap::Subcommand)]
pub enum Which {
    /// Bus latency (processes vs threads) and whole-graph replay times.
    Ipc(IpcArgs),
    /// Stitched partition labels against one unpartitioned MAP solve of each map.
    Stitch(StitchArgs),
    /// End-to-end classification of simulated campuses of growing size, by 1 and 2 workers.
    Scale(ScaleArgs),
    /// A long looped replay: memory and shared memory over time, drops at the end.
    Soak(SoakArgs),
    /// A map worker hung (SIGSTOP) mid-run against the fault-free run.
    Hang(super::bench_hang::HangArgs),
    /// The scan reader's peak memory on CARMEN logs of growing length.
    Reader(super::bench_reader::ReaderArgs),
    /// The scan reader's peak memory on MCAP recordings of 0.25 to 2 GiB.
    BigRecording(super::bench_bags::BigArgs),
    /// The scan reader's loop on a bag with `/pose` against one with a TF tree.
    TfReplay(super::bench_bags::TfReplayArgs),
}

#[derive(clap::Args)]
pub struct SoakArgs {
    /// Recording replayed in a loop.
    #[arg(long, default_value = "recordings/office.mcap")]
    pub recording: PathBuf,
    /// How long to replay, seconds.
    #[arg(long, default_value_t = 300)]
    pub seconds: u64,
    /// Replay rate (0 = as fast as possible).
    #[arg(long, default_value_t = 0.0)]
    pub rate: f64,
    /// Map workers.
    #[arg(long, default_value_t = 2)]
    pub workers: usize,
    /// Seconds between two samples.
    #[arg(long, default_value_t = 10)]
    pub every: u64,
    /// Also write the table as markdown to this file.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct ScaleArgs {
    /// Campus sizes, in segments (approximate: the simulator builds whole corridors).
    #[arg(long, value_delimiter = ',', default_value = "10000,100000,1000000")]
    pub segments: Vec<usize>,
    /// Worker counts to run each size with.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    pub workers: Vec<usize>,
    /// Largest size that is run with every worker count (bigger ones: only the largest count).
    #[arg(long, default_value_t = 100000)]
    pub all_workers_up_to: usize,
    /// CRALC model of the map workers (default: the manifest's).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Where the generated campus maps are kept (reused when present).
    #[arg(long)]
    pub maps_dir: Option<PathBuf>,
    /// Also write the table as markdown to this file.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct StitchArgs {
    /// Segment map files (radish-rm `.map`, CSV `id,x1,y1,x2,y2[,label]`).
    #[arg(required = true)]
    pub maps: Vec<PathBuf>,
    /// Coordinate scale of the map files (default: 10 for `.map`, 1 otherwise).
    #[arg(long)]
    pub scale: Option<f64>,
    /// CRALC model the map workers use.
    #[arg(long, default_value = "launch/models/hand-set.cralc")]
    pub model: PathBuf,
    /// Largest number of core segments in one partition (the partitioner's default).
    #[arg(long, default_value_t = partition::PartitionParams::default().max_segments)]
    pub max_segments: usize,
    /// Exact inference up to this induced width (the map worker's default).
    #[arg(long, default_value_t = 18)]
    pub max_width: usize,
    /// Also write the table as markdown to this file.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct IpcArgs {
    /// Measured batches per batch size (after the warm-up).
    #[arg(long, default_value_t = 2000)]
    pub batches: usize,
    /// Unmeasured batches per batch size before the measured ones.
    #[arg(long, default_value_t = 200)]
    pub warmup: usize,
    /// Batch sizes in segments, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "1000,10000,100000")]
    pub sizes: Vec<usize>,
    /// Pause between two ping-pongs, microseconds (the subscriber goes back to sleep).
    #[arg(long, default_value_t = 200)]
    pub pause_us: u64,
    /// Control for cache state: before every hop, whatever its size, write
    /// this many KiB of an unrelated buffer, so every batch size starts its
    /// hop with equally cold caches (0 = off).
    #[arg(long, default_value_t = 0)]
    pub scrub_kib: usize,
    /// Pin the benchmark and every process it starts to these CPUs, comma
    /// separated (e.g. `0` puts publisher and subscriber on one core, so a
    /// hop's wake-up is a context switch, not a wake-up of another CPU).
    #[arg(long, value_delimiter = ',')]
    pub cpus: Vec<usize>,
    /// Recording replayed through the graph (MCAP or CARMEN .log.gz).
    #[arg(long, default_value = "../shared/datasets/carmen/freiburg-079.log.gz")]
    pub replay_log: PathBuf,
    /// Runs of each graph per transport (alternating).
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Manifest of the full graph.
    #[arg(long, default_value = "launch/default.toml")]
    pub manifest: PathBuf,
    /// Only the latency figures.
    #[arg(long)]
    pub skip_replay: bool,
    /// Also time the full graph of `--manifest` (off by default: on
    /// freiburg-079 its MAP workers run far longer than 2 minutes per run).
    #[arg(long)]
    pub full_graph: bool,
    /// Also write the tables as markdown to this file.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
    /// Internal: the subscriber end of the latency ping-pong.
    #[arg(long, hide = true)]
    pub role: Option<String>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match args.which {
        Which::Ipc(a) => run_ipc(a),
        Which::Stitch(a) => run_stitch(a),
        Which::Scale(a) => run_scale(a),
        Which::Soak(a) => run_soak(a),
        Which::Hang(a) => super::bench_hang::run_hang(a),
        Which::Reader(a) => super::bench_reader::run_reader(a),
        Which::BigRecording(a) => super::bench_bags::run_big(a),
        Which::TfReplay(a) => super::bench_bags::run_tf_replay(a),
    }
}

const PUBLISHER: &str = "bench-publisher";
const SUBSCRIBER: &str = "bench-subscriber";
const DATA_EDGE: &str = "bench-publisher/data";
const ACK_EDGE: &str = "bench-subscriber/ack";

/// `CLOCK_MONOTONIC` in nanoseconds: one clock for every process of the machine.
fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec we pass; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn publisher_config(transport: Transport) -> NodeConfig {
    let mut c = NodeConfig::new(PUBLISHER, 0, 1, transport);
    c.outputs.insert(
        "data".into(),
        OutputSpec {
            services: vec![DATA_EDGE.into()],
            wake: vec![SUBSCRIBER.into()],
            subscribers: 1,
        },
    );
    c.inputs.insert(
        "ack".into(),
        InputSpec {
            service: ACK_EDGE.into(),
            publishers: 1,
        },
    );
    c
}

fn subscriber_config(transport: Transport) -> NodeConfig {
    let mut c = NodeConfig::new(SUBSCRIBER, 0, 1, transport);
    c.inputs.insert(
        "data".into(),
        InputSpec {
            service: DATA_EDGE.into(),
            publishers: 1,
        },
    );
    c.outputs.insert(
        "ack".into(),
        OutputSpec {
            services: vec![ACK_EDGE.into()],
            wake: vec![PUBLISHER.into()],
            subscribers: 1,
        },
    );
    c
}

/// The subscriber: stamp each batch the moment it is held, answer with an
/// empty ack carrying that stamp, until the stream ends.
fn echo_stamps(node: &Node) -> anyhow::Result<u64> {
    let mut input = node.input::<Segments>("data")?;
    input.set_verify_checksums(false);
    let mut ack = node.output::<Segments>("ack")?;
    let mut seen = 0u64;
    loop {
        match input.recv()? {
            Event::Input(batch) => {
                let held = monotonic_ns();
                // Release the sample before answering, so the publisher's next loan finds it free.
                drop(batch);
                ack.send(
                    SegmentBatchHeader {
                        scans_seen: held,
                        ..Default::default()
                    },
                    &[],
                )?;
                seen += 1;
            }
            Event::InputClosed => break,
            Event::Stop => bail!("stop requested"),
        }
    }
    ack.close()?;
    Ok(seen)
}

fn run_subscriber_role() -> anyhow::Result<ExitCode> {
    let node = Node::init_from_env().context("subscriber of the latency benchmark")?;
    echo_stamps(&node)?;
    Ok(ExitCode::SUCCESS)
}

/// Latencies of one batch size, nanoseconds per measured batch.
#[derive(Default)]
struct Hops {
    /// Just before `send` until the subscriber holds the batch.
    hop: Vec<u64>,
    /// Duration of the publisher's `send` call.
    send_call: Vec<u64>,
    /// From `send` returning until the subscriber holds the batch; negative
    /// when the subscriber held it before the publisher's `send` (which wakes
    /// the subscriber last) had returned.
    delivery: Vec<i64>,
}

/// Batch size, hops of batches written in place, hops of batches copied by `send`.
type HopRow = (usize, Hops, Hops);

/// The publisher side of the ping-pong, for every batch size.
fn ping_pong(node: &Node, a: &IpcArgs) -> anyhow::Result<Vec<HopRow>> {
    let mut out = node.output::<Segments>("data")?;
    let mut acks = node.input::<Segments>("ack")?;
    let largest = a.sizes.iter().copied().max().unwrap_or(0);
    let items: Vec<WireSegment> = (0..largest as u64)
        .map(|i| WireSegment {
            id: i,
            x1: i as f64,
            y1: 0.0,
            x2: i as f64 + 1.0,
            y2: 1.0,
            points: 10,
            ..Default::default()
        })
        .collect();
    let pause = Duration::from_micros(a.pause_us);
    let mut scrub = vec![0u64; a.scrub_kib * 128];
    let mut scrub_round = 0u64;
    let mut scrub_caches = || {
        scrub_round += 1;
        for (i, w) in scrub.iter_mut().enumerate() {
            *w = scrub_round ^ i as u64;
        }
        std::hint::black_box(&scrub);
    };
    let mut results = Vec::new();
    for &size in &a.sizes {
        // The two ways of sending, alternating batch by batch so both see the
        // same machine: written in place into the loaned sample before the
        // clock starts (zero copy: `send_written` only publishes), or copied
        // from a `Vec` and checksummed inside `send`.
        let (mut in_place, mut copied) = (Hops::default(), Hops::default());
        for i in 0..2 * (a.warmup + a.batches) {
            let write_in_place = i % 2 == 0;
            // The pause comes right before the clock starts, so the subscriber
            // has been idle equally long before every hop whatever the size.
            let (t0, t1) = if write_in_place {
                let mut w = out.writer(0, size)?;
                for it in &items[..size] {
                    w.push(*it);
                }
                scrub_caches();
                std::thread::sleep(pause);
                let t0 = monotonic_ns();
                out.send_written(
                    w,
                    SegmentBatchHeader {
                        scans_seen: t0,
                        ..Default::default()
                    },
                )?;
                (t0, monotonic_ns())
            } else {
                scrub_caches();
                std::thread::sleep(pause);
                let t0 = monotonic_ns();
                out.send(
                    SegmentBatchHeader {
                        scans_seen: t0,
                        ..Default::default()
                    },
                    &items[..size],
                )?;
                (t0, monotonic_ns())
            };
            // recv() handles the ack's hello itself: the first event is the ack.
            let held = match acks.recv()? {
                Event::Input(b) => b.header().scans_seen,
                Event::InputClosed => bail!("the subscriber closed its acks early"),
                Event::Stop => bail!("stop requested"),
            };
            if i / 2 >= a.warmup {
                let h = if write_in_place {
                    &mut in_place
                } else {
                    &mut copied
                };
                h.hop.push(held.saturating_sub(t0));
                h.send_call.push(t1 - t0);
                h.delivery.push(held as i64 - t1 as i64);
            }
        }
        results.push((size, in_place, copied));
    }
    out.close()?;
    // Drain to the subscriber's end of stream, so it exits cleanly.
    loop {
        match acks.recv()? {
            Event::InputClosed | Event::Stop => break,
            Event::Input(_) => {}
        }
    }
    Ok(results)
}

fn latency_processes(a: &IpcArgs) -> anyhow::Result<Vec<HopRow>> {
    let prefix = bus::ipc::run_prefix(std::process::id(), "bench");
    let result = (|| {
        let mut services = bus::ipc::RunServices::new(&prefix)?;
        services.create_edge::<Segments>(DATA_EDGE)?;
        services.create_edge::<Segments>(ACK_EDGE)?;
        services.create_wake(PUBLISHER)?;
        services.create_wake(SUBSCRIBER)?;
        let transport = Transport::Ipc {
            prefix: prefix.clone(),
        };
        let exe = std::env::current_exe().context("locating the lintel executable")?;
        let mut child = Command::new(&exe)
            .args(["bench", "ipc", "--role", "subscriber"])
            .env(
                bus::NODE_CONFIG_ENV,
                subscriber_config(transport.clone()).to_env_value(),
            )
            .stdin(Stdio::null())
            .spawn()
            .with_context(|| format!("starting the subscriber process {}", exe.display()))?;
        let node = Node::from_config(publisher_config(transport))?;
        let res = ping_pong(&node, a);
        if res.is_err() {
            let _ = child.kill();
        }
        let status = child.wait().context("waiting for the subscriber process")?;
        let res = res?;
        if !status.success() {
            bail!("the subscriber process failed: {status}");
        }
        drop(node);
        drop(services);
        Ok(res)
    })();
    bus::ipc::remove_run_files(&prefix);
    result
}

fn latency_threads(a: &IpcArgs) -> anyhow::Result<Vec<HopRow>> {
    let hub = Arc::new(bus::local::Hub::new());
    let sub_hub = hub.clone();
    let subscriber = std::thread::spawn(move || -> anyhow::Result<u64> {
        let node = Node::in_process(subscriber_config(Transport::InProcess), sub_hub)?;
        echo_stamps(&node)
    });
    let node = Node::in_process(publisher_config(Transport::InProcess), hub.clone())?;
    let res = ping_pong(&node, a);
    if res.is_err() {
        hub.request_stop();
    }
    let sub = subscriber
        .join()
        .map_err(|_| anyhow::anyhow!("the subscriber thread panicked"))?;
    let res = res?;
    sub?;
    Ok(res)
}

fn percentile(sorted: &[i64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let k = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[k] as f64
}

struct Summary {
    median_us: f64,
    p90_us: f64,
}

/// Median and p90 of nanosecond figures (signed or not), in microseconds.
fn summarise<T: Copy + Into<i128>>(v: &[T]) -> Summary {
    let mut s: Vec<i64> = v.iter().map(|&x| x.into() as i64).collect();
    s.sort_unstable();
    Summary {
        median_us: percentile(&s, 0.5) / 1e3,
        p90_us: percentile(&s, 0.9) / 1e3,
    }
}

pub(crate) fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".into())
}

/// One `lintel run` of the replay; wall time in seconds and exit code.
fn replay_once(
    exe: &Path,
    manifest: &Path,
    log: &Path,
    in_process: bool,
    out: &Path,
) -> anyhow::Result<(f64, i32)> {
    let mut cmd = Command::new(exe);
    cmd.arg("run")
        .arg("--manifest")
        .arg(manifest)
        .arg("--recording")
        .arg(log);
    cmd.args(["--rate", "0", "-q", "--out"]).arg(out);
    if in_process {
        cmd.arg("--in-process");
    }
    cmd.stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let start = Instant::now();
    let output = cmd
        .output()
        .with_context(|| format!("running {}", exe.display()))?;
    let wall = start.elapsed().as_secs_f64();
    let code = output.status.code().unwrap_or(-1);
    if code != 0 && code != 3 {
        let err = String::from_utf8_lossy(&output.stderr);
        bail!(
            "lintel run ({}) failed with {}: {}",
            if in_process {
                "in-process"
            } else {
                "multi-process"
            },
            output.status,
            err.trim()
        );
    }
    Ok((wall, code))
}

/// The graph without the MAP workers: scan reader → segmenter → feature builder.
const FRONT_GRAPH: &str = r#"# Written by `lintel bench ipc`: the front of the default graph, no MAP workers.
[graph]
name = "bench-front"
stop_grace = "2s"

[[node]]
id = "scan-reader"
service = "scan-reader"
outputs = { scans = "scans" }

[[node]]
id = "segmenter"
service = "segmenter"
inputs = { scans = "scan-reader/scans" }
outputs = { segments = "segments" }

[[node]]
id = "feature-builder"
service = "feature-builder"
inputs = { segments = "segmenter/segments" }
outputs = { features = "features" }
critical = true
"#;

struct ReplayRow {
    graph: String,
    multi: Vec<f64>,
    single: Vec<f64>,
    codes: Vec<i32>,
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    if s.is_empty() {
        f64::NAN
    } else {
        s[s.len() / 2]
    }
}

fn replay(a: &IpcArgs, graphs: &[(String, PathBuf)]) -> anyhow::Result<Vec<ReplayRow>> {
    let exe = std::env::current_exe().context("locating the lintel executable")?;
    let tmp = tempdir()?;
    let mut rows = Vec::new();
    for (name, manifest) in graphs {
        let mut row = ReplayRow {
            graph: name.clone(),
            multi: Vec::new(),
            single: Vec::new(),
            codes: Vec::new(),
        };
        for rep in 0..a.repeats {
            for in_process in [false, true] {
                let out = tmp.join(format!("{name}-{rep}-{in_process}"));
                let (wall, code) = replay_once(&exe, manifest, &a.replay_log, in_process, &out)?;
                eprintln!(
                    "  {name} {} run {}: {wall:.2} s (exit {code})",
                    if in_process {
                        "in-process"
                    } else {
                        "multi-process"
                    },
                    rep + 1
                );
                if in_process {
                    row.single.push(wall)
                } else {
                    row.multi.push(wall)
                }
                row.codes.push(code);
                let _ = std::fs::remove_dir_all(&out);
            }
        }
        rows.push(row);
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(rows)
}

pub(crate) fn tempdir() -> anyhow::Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!("lintel-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}

/// What a `send` call must do per byte with the current bus API: write the
/// items into the outgoing buffer and checksum them (medians, microseconds).
fn send_floor(sizes: &[usize], reps: usize) -> String {
    let largest = sizes.iter().copied().max().unwrap_or(0);
    let items: Vec<WireSegment> = (0..largest as u64)
        .map(|i| WireSegment {
            id: i,
            x1: i as f64,
            ..Default::default()
        })
        .collect();
    let mut dst = vec![WireSegment::default(); largest];
    let mut t = String::from(
        "| segments/batch | copy into buffer median µs | checksum median µs |\n|---:|---:|---:|\n",
    );
    for &size in sizes {
        let (mut copy, mut sum) = (Vec::new(), Vec::new());
        let mut sink = 0u64;
        for _ in 0..reps {
            let t0 = Instant::now();
            dst[..size].copy_from_slice(&items[..size]);
            let t1 = Instant::now();
            sink = sink.wrapping_add(wire::checksum(std::hint::black_box(&dst[..size])));
            let t2 = Instant::now();
            copy.push((t1 - t0).as_nanos() as u64);
            sum.push((t2 - t1).as_nanos() as u64);
        }
        std::hint::black_box(sink);
        t.push_str(&format!(
            "| {size} | {:.1} | {:.1} |\n",
            summarise(&copy).median_us,
            summarise(&sum).median_us
        ));
    }
    t
}

fn latency_table(procs: &[HopRow], threads: &[HopRow]) -> String {
    let mut t = String::new();
    t.push_str("| segments/batch | MiB | transport | batch | hop median µs | hop p90 µs | send call median µs | delivery after send median µs | delivery p90 µs |\n");
    t.push_str("|---:|---:|---|---|---:|---:|---:|---:|---:|\n");
    for (label, rows) in [
        ("processes (iceoryx2)", procs),
        ("threads (crossbeam)", threads),
    ] {
        for (size, in_place, copied) in rows {
            for (how, h) in [("written in place", in_place), ("copied by send", copied)] {
                let hop = summarise(&h.hop);
                let call = summarise(&h.send_call);
                let del = summarise(&h.delivery);
                t.push_str(&format!(
                    "| {size} | {:.2} | {label} | {how} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} |\n",
                    (*size * std::mem::size_of::<WireSegment>()) as f64 / (1024.0 * 1024.0),
                    hop.median_us,
                    hop.p90_us,
                    call.median_us,
                    del.median_us,
                    del.p90_us
                ));
            }
        }
    }
    t
}

fn ratio_line(rows: &[HopRow], label: &str) -> String {
    let (Some(first), Some(last)) = (rows.first(), rows.last()) else {
        return String::new();
    };
    let ratio = |a: &Hops, b: &Hops| summarise(&a.hop).median_us / summarise(&b.hop).median_us;
    format!(
        "{label}: {} vs {} segments, hop median: written in place {:.1}x, copied by send {:.1}x\n",
        last.0,
        first.0,
        ratio(&last.1, &first.1),
        ratio(&last.2, &first.2)
    )
}

fn replay_table(rows: &[ReplayRow]) -> String {
    let mut t = String::new();
    t.push_str("| graph | multi-process median s | in-process median s | ratio | runs (multi) | runs (in-process) |\n");
    t.push_str("|---|---:|---:|---:|---|---|\n");
    for r in rows {
        let m = median(&r.multi);
        let s = median(&r.single);
        let fmt = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.2}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        t.push_str(&format!(
            "| {} | {m:.2} | {s:.2} | {:.2} | {} | {} |\n",
            r.graph,
            m / s,
            fmt(&r.multi),
            fmt(&r.single)
        ));
        if r.codes.contains(&3) {
            t.push_str(&format!(
                "| {} | (some runs exited 3: completed with data loss) | | | | |\n",
                r.graph
            ));
        }
    }
    t
}

fn run_ipc(a: IpcArgs) -> anyhow::Result<ExitCode> {
    if let Some(role) = &a.role {
        if role == "subscriber" {
            return run_subscriber_role();
        }
        bail!("unknown role '{role}'");
    }
    if a.sizes.is_empty() || a.sizes.contains(&0) {
        bail!("--sizes needs batch sizes of at least one segment");
    }
    let cpus = pin_to_cpus(&a.cpus)?;
    let mut report = String::new();
    report.push_str(&format!("load before: {}; {cpus}\n\n", load_average()));
    eprintln!(
        "latency: {} batches per size after {} warm-up, processes...",
        a.batches, a.warmup
    );
    let procs = latency_processes(&a).context("latency between processes")?;
    eprintln!("latency: threads...");
    let threads = latency_threads(&a).context("latency between threads")?;
    report.push_str(&format!(
        "One hop, ping-pong, {} batches per size after {} warm-up, {} µs pause between batches{}; load after: {}\n\n",
        a.batches,
        a.warmup,
        a.pause_us,
        if a.scrub_kib > 0 {
            format!(", {} KiB of an unrelated buffer written before every hop", a.scrub_kib)
        } else {
            String::new()
        },
        load_average()
    ));
    report.push_str(&latency_table(&procs, &threads));
    report.push('\n');
    report.push_str(&ratio_line(&procs, "processes"));
    report.push_str(&ratio_line(&threads, "threads"));
    report.push_str("\nWhere the send call goes (one thread, no bus):\n\n");
    report.push_str(&send_floor(&a.sizes, 200));
    if !a.skip_replay {
        if !a.replay_log.exists() {
            bail!(
                "recording {} does not exist (pass --replay-log or --skip-replay)",
                a.replay_log.display()
            );
        }
        let tmp = tempdir()?;
        let front = tmp.join("bench-front.toml");
        std::fs::write(&front, FRONT_GRAPH)
            .with_context(|| format!("writing {}", front.display()))?;
        let mut graphs = vec![(
            "front (scan-reader → segmenter → feature-builder)".to_string(),
            front,
        )];
        if a.full_graph {
            graphs.push((
                format!("full ({})", a.manifest.display()),
                a.manifest.clone(),
            ));
        }
        eprintln!("replay of {}...", a.replay_log.display());
        let load = load_average();
        let rows = replay(&a, &graphs).context("replaying the recording")?;
        report.push_str(&format!(
            "\nReplay of `{}` at `--rate 0`, {} runs per transport, alternating; load before: {load}, after: {}\n\n",
            a.replay_log.display(),
            a.repeats,
            load_average()
        ));
        report.push_str(&replay_table(&rows));
    }
    print!("{report}");
    if let Some(path) = &a.markdown {
        std::fs::write(path, &report).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// Restricts this thread (and so every thread and process started from it)
/// to `cpus`; says where the benchmark runs.
fn pin_to_cpus(cpus: &[usize]) -> anyhow::Result<String> {
    use crate::launch::supervisor::{allowed_cpus, cpu_set};
    let allowed = allowed_cpus();
    let Some(set) = cpu_set(cpus) else {
        return Ok(format!("not pinned ({} CPUs allowed)", allowed.len()));
    };
    if let Some(c) = cpus.iter().find(|c| !allowed.contains(c)) {
        bail!(
            "--cpus: CPU {c} does not exist here (this process may run on {} CPUs: {allowed:?})",
            allowed.len()
        );
    }
    // SAFETY: `set` is a valid cpu_set_t of the size given; 0 = this thread.
    if unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) } != 0 {
        bail!(
            "--cpus {cpus:?}: sched_setaffinity failed: {}",
            std::io::Error::last_os_error()
        );
    }
    let list: Vec<String> = cpus.iter().map(|c| c.to_string()).collect();
    Ok(format!(
        "pinned to CPU {} of {}",
        list.join(","),
        allowed.len()
    ))
}

fn run_stitch(a: StitchArgs) -> anyhow::Result<ExitCode> {
    let onto = cralc::load_ontology(&a.model)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("loading model {}", a.model.display()))?;
    let params = partition::PartitionParams {
        max_segments: a.max_segments,
        ..Default::default()
    };
    let opts = inference::SolveOptions {
        max_induced_width: a.max_width,
        ..Default::default()
    };
    let mut t = format!(
        "Stitched partitions vs one unpartitioned MAP solve, model `{}`, at most {} core segments per partition; load before: {}\n\n",
        a.model.display(),
        a.max_segments,
        load_average()
    );
    t.push_str("| map | segments | partitions | agreement | log10 P whole | log10 P stitched | gap | whole solve | whole ms | partitioned ms |\n");
    t.push_str("|---|---:|---:|---:|---:|---:|---:|---|---:|---:|\n");
    let (mut segs, mut agree) = (0usize, 0usize);
    let mut worst = 1.0f64;
    for path in &a.maps {
        let scale = a.scale.unwrap_or(
            if path.extension().and_then(|e| e.to_str()) == Some("map") {
                10.0
            } else {
                1.0
            },
        );
        let map = recordings::segment_map::read_segment_map(path, scale)
            .with_context(|| format!("reading segment map {}", path.display()))?;
        let geometry: Vec<geometry::Segment> = map.segments.iter().map(|r| r.segment).collect();
        let (_, records) = feature_records::codec::segment_map_records(&geometry);
        eprintln!(
            "stitch: {} ({} segments)...",
            path.display(),
            geometry.len()
        );
        let r =
            labelling::stitch_check::compare_stitched_with_whole(&onto, &records, &params, &opts)
                .with_context(|| format!("classifying {}", path.display()))?;
        segs += r.segments;
        agree += r.agree;
        worst = worst.min(r.agreement());
        let mut name = path
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        if name.starts_with("labels.") || name.starts_with("segments.") {
            // `lintel segment` writes `<log>/labels.json`: the folder names the map.
            if let Some(dir) = path.parent().and_then(|d| d.file_name()) {
                name = dir.to_string_lossy().into_owned();
            }
        }
        t.push_str(&format!(
            "| {name} | {} | {} | {:.2} % | {:.3} | {:.3} | {:.3} | {} | {:.1} | {:.1} |\n",
            r.segments,
            r.partitions,
            100.0 * r.agreement(),
            r.whole_log10,
            r.stitched_log10,
            r.whole_log10 - r.stitched_log10,
            r.whole_method,
            r.whole_ms,
            r.partitioned_ms
        ));
    }
    t.push_str(&format!(
        "\nAll maps: {agree} of {segs} segments agree ({:.2} %); worst map {:.2} %.\n",
        100.0 * agree as f64 / segs.max(1) as f64,
        100.0 * worst
    ));
    print!("{t}");
    if let Some(path) = &a.markdown {
        std::fs::write(path, &t).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// Segments per corridor of the simulated campus (measured: 72–76).
const CAMPUS_SEGMENTS_PER_CORRIDOR: usize = 74;

struct ScaleRow {
    segments: usize,
    workers: usize,
    wall_s: f64,
    cpu_s: f64,
    rss_sum_kib: u64,
    rss_max_kib: u64,
    pss_peak_kib: u64,
    partitions: u64,
    code: i32,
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

fn run_scale(a: ScaleArgs) -> anyhow::Result<ExitCode> {
    let exe = std::env::current_exe().context("locating the lintel executable")?;
    let tmp = tempdir()?;
    let maps_dir = a.maps_dir.clone().unwrap_or_else(|| tmp.join("maps"));
    std::fs::create_dir_all(&maps_dir)
        .with_context(|| format!("creating {}", maps_dir.display()))?;
    let mut rows = Vec::new();
    let load_before = load_average();
    for &target in &a.segments {
        let corridors = target.div_ceil(CAMPUS_SEGMENTS_PER_CORRIDOR).max(1);
        let map = simulated_campus(&exe, &maps_dir, target)?;
        let mut counts: Vec<usize> = a.workers.clone();
        if target > a.all_workers_up_to {
            counts = counts.iter().copied().max().into_iter().collect();
        }
        for &w in &counts {
            eprintln!("scale: {} with {w} worker(s)...", map.display());
            let out = tmp.join(format!("run-{corridors}-{w}"));
            let mut cmd = Command::new(&exe);
            cmd.arg("run").arg("--segments").arg(&map);
            cmd.args(["--workers", &w.to_string(), "-q", "--out"])
                .arg(&out);
            if let Some(m) = &a.model {
                cmd.arg("--model").arg(m);
            }
            cmd.stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::piped());
            let start = Instant::now();
            let output = cmd.output().context("running lintel run")?;
            let wall_s = start.elapsed().as_secs_f64();
            let code = output.status.code().unwrap_or(-1);
            if code != 0 && code != 3 {
                bail!(
                    "lintel run on {} failed with {}: {}",
                    map.display(),
                    output.status,
                    String::from_utf8_lossy(&output.stderr).trim()
                );
            }
            let stats = read_run_stats(&out.join("latest"))?;
            let segments = stats
                .iter()
                .find(|s| s.instance_id.starts_with("segment-source"))
                .and_then(|s| s.counters.get("segments").copied())
                .unwrap_or(0) as usize;
            rows.push(ScaleRow {
                segments,
                workers: w,
                wall_s,
                cpu_s: stats.iter().map(|s| s.cpu_ns).sum::<u64>() as f64 / 1e9,
                rss_sum_kib: stats.iter().map(|s| s.max_rss_kib).sum(),
                rss_max_kib: stats.iter().map(|s| s.max_rss_kib).max().unwrap_or(0),
                pss_peak_kib: stats
                    .iter()
                    .filter_map(|s| s.counters.get("run_peak_pss_kib").copied())
                    .max()
                    .unwrap_or(0),
                partitions: stats
                    .iter()
                    .find(|s| s.instance_id.starts_with("partitioner"))
                    .and_then(|s| s.counters.get("partitions").copied())
                    .unwrap_or(0),
                code,
            });
            let _ = std::fs::remove_dir_all(&out);
        }
    }
    let mut t = format!(
        "End to end from a segment map file (`lintel run --segments`), simulated campus, one run each; load before: {load_before}, after: {}\n\n",
        load_average()
    );
    t.push_str("| segments | partitions | workers | wall s | µs per segment (wall) | CPU s (all nodes) | speed-up vs 1 worker | peak memory of the run (PSS) | sum of per-process peak RSS | largest process | exit |\n");
    t.push_str("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for r in &rows {
        let one = rows
            .iter()
            .find(|o| o.segments == r.segments && o.workers == 1)
            .map(|o| o.wall_s);
        t.push_str(&format!(
            "| {} | {} | {} | {:.1} | {:.1} | {:.1} | {} | {:.0} MiB | {:.0} MiB | {:.0} MiB | {} |\n",
            r.segments,
            r.partitions,
            r.workers,
            r.wall_s,
            r.wall_s * 1e6 / r.segments.max(1) as f64,
            r.cpu_s,
            one.filter(|_| r.workers > 1)
                .map(|o| format!("{:.2}x", o / r.wall_s))
                .unwrap_or_else(|| "-".into()),
            r.pss_peak_kib as f64 / 1024.0,
            r.rss_sum_kib as f64 / 1024.0,
            r.rss_max_kib as f64 / 1024.0,
            r.code
        ));
    }
    print!("{t}");
    if let Some(path) = &a.markdown {
        std::fs::write(path, &t).with_context(|| format!("writing {}", path.display()))?;
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(ExitCode::SUCCESS)
}

/// The process and all its descendants.
fn process_tree(root: u32) -> Vec<u32> {
    let mut parent_of = Vec::new();
    if let Ok(entries) = std::fs::read_dir("/proc") {
        for e in entries.flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
                continue;
            };
            // pid (comm) state ppid ...
            if let Some(ppid) = stat
                .rfind(')')
                .and_then(|c| stat[c + 2..].split_whitespace().nth(1))
                .and_then(|v| v.parse::<u32>().ok())
            {
                parent_of.push((pid, ppid));
            }
        }
    }
    let mut tree = vec![root];
    let mut i = 0;
    while i < tree.len() {
        let p = tree[i];
        tree.extend(parent_of.iter().filter(|(_, pp)| *pp == p).map(|(c, _)| *c));
        i += 1;
    }
    tree
}

/// How many files a run has in shared memory and iceoryx2's directory, and their size on disk.
fn run_files(prefix: &str) -> (usize, u64) {
    use std::os::unix::fs::MetadataExt;
    let files = bus::ipc::run_files(prefix);
    let bytes = files
        .iter()
        .filter_map(|p| std::fs::symlink_metadata(p).ok())
        .map(|m| m.blocks() * 512)
        .sum();
    (files.len(), bytes)
}

fn run_soak(a: SoakArgs) -> anyhow::Result<ExitCode> {
    let exe = std::env::current_exe().context("locating the lintel executable")?;
    let tmp = tempdir()?;
    let out = tmp.join("soak");
    let mut child = Command::new(&exe)
        .arg("run")
        .arg("--recording")
        .arg(&a.recording)
        .args(["--rate", &a.rate.to_string(), "--loop", "-q"])
        .args(["--workers", &a.workers.to_string(), "--out"])
        .arg(&out)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .context("starting lintel run")?;
    let launcher = child.id();
    let prefix = format!("lintel_{launcher}_");
    let start = Instant::now();
    let mut rows: Vec<(f64, usize, u64, usize, u64)> = Vec::new();
    eprintln!(
        "soak: replaying {} in a loop for {} s...",
        a.recording.display(),
        a.seconds
    );
    while start.elapsed() < Duration::from_secs(a.seconds) {
        std::thread::sleep(Duration::from_secs(a.every.max(1)));
        if let Some(st) = child.try_wait()? {
            bail!("the run ended early ({st})");
        }
        let tree = process_tree(launcher);
        let pss: u64 = tree
            .iter()
            .filter_map(|&p| crate::launch::supervisor::pss_kib(p))
            .sum();
        let (files, bytes) = run_files(&prefix);
        rows.push((start.elapsed().as_secs_f64(), tree.len(), pss, files, bytes));
        eprintln!(
            "soak: {:>5.0} s  {} processes  {:.0} MiB  {} run files",
            start.elapsed().as_secs_f64(),
            tree.len(),
            pss as f64 / 1024.0,
            files
        );
    }
    // SAFETY: plain syscall to our own child.
    unsafe { libc::kill(launcher as i32, libc::SIGINT) };
    let output = child.wait_with_output()?;
    let stats = read_run_stats(&out.join("latest"))?;
    let dropped: u64 = stats.iter().map(|s| s.dropped()).sum();
    let scans: u64 = stats
        .iter()
        .find(|s| s.instance_id.starts_with("scan-reader"))
        .and_then(|s| s.outputs.get("scans").map(|p| p.batches))
        .unwrap_or(0);
    let left = run_files(&prefix).0;
    let mut t = format!(
        "Looped replay of `{}` at `--rate {}` with {} workers for {} s, sampled every {} s; load after: {}\n\n",
        a.recording.display(),
        a.rate,
        a.workers,
        a.seconds,
        a.every,
        load_average()
    );
    t.push_str("| time s | processes | memory of the run (PSS) MiB | run files (shm + iceoryx2) | their size MiB |\n|---:|---:|---:|---:|---:|\n");
    for (s, n, pss, files, bytes) in &rows {
        t.push_str(&format!(
            "| {s:.0} | {n} | {:.0} | {files} | {:.1} |\n",
            *pss as f64 / 1024.0,
            *bytes as f64 / (1024.0 * 1024.0)
        ));
    }
    let half = rows.len() / 2;
    let mean = |r: &[(f64, usize, u64, usize, u64)]| {
        r.iter().map(|x| x.2 as f64).sum::<f64>() / r.len().max(1) as f64 / 1024.0
    };
    t.push_str(&format!(
        "\nMemory, mean of the first / second half of the samples: {:.0} / {:.0} MiB; run files {}–{}; scans replayed {scans}; batches dropped {dropped}; exit {} after SIGINT; run files left after the stop: {left}.\n",
        mean(&rows[..half]),
        mean(&rows[half..]),
        rows.iter().map(|r| r.3).min().unwrap_or(0),
        rows.iter().map(|r| r.3).max().unwrap_or(0),
        output.status.code().unwrap_or(-1),
    ));
    print!("{t}");
    if let Some(path) = &a.markdown {
        std::fs::write(path, &t).with_context(|| format!("writing {}", path.display()))?;
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(if dropped == 0 && left == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(3)
    })
}
