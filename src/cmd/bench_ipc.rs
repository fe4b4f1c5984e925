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

const PUBLISHER: &str = "bench-publisher";
const SUBSCRIBER: &str = "bench-subscriber";
const DATA_EDGE: &str = "bench-publisher/data";
const ACK_EDGE: &str = "bench-subscriber/ack";

/// `CLOCK_MONOTONIC` in nanoseconds: one clock for every process of the machine.
fn monotonic_ns() -> u64 {
    super::bench::clock_ns(libc::CLOCK_MONOTONIC)
}

fn publisher_config(transport: Transport) -> NodeConfig {
    let mut c = NodeConfig::new(PUBLISHER, 0, 1, transport);
    c.outputs.insert(
        "data".into(),
        OutputSpec {
            services: vec![DATA_EDGE.into()],
            wake: vec![SUBSCRIBER.into()],
            subscribers: 1,
            live: false,
        },
    );
    c.inputs.insert(
        "ack".into(),
        InputSpec {
            service: ACK_EDGE.into(),
            publishers: 1,
            live: false,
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
            live: false,
        },
    );
    c.outputs.insert(
        "ack".into(),
        OutputSpec {
            services: vec![ACK_EDGE.into()],
            wake: vec![PUBLISHER.into()],
            subscribers: 1,
            live: false,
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
    let (output, wall) = super::bench::output_timed(&mut cmd)?;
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
    let tmp = super::bench::tempdir()?;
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

pub fn run_ipc(a: IpcArgs) -> anyhow::Result<ExitCode> {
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
    report.push_str(&format!(
        "load before: {}; {cpus}\n\n",
        super::bench::load_average()
    ));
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
        super::bench::load_average()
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
        let tmp = super::bench::tempdir()?;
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
        let load = super::bench::load_average();
        let rows = replay(&a, &graphs).context("replaying the recording")?;
        report.push_str(&format!(
            "\nReplay of `{}` at `--rate 0`, {} runs per transport, alternating; load before: {load}, after: {}\n\n",
            a.replay_log.display(),
            a.repeats,
            super::bench::load_average()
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
