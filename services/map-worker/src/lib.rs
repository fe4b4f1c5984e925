//! `map-worker`: corridor partitions in, labels out. Grounds the CRALC model
//! over a corridor partition's core and halo and labels them all at once by
//! MAP inference; only the core's labels count, the halo is context.

use stage::{port, Channels, PayloadType, ServiceInfo};
use std::path::PathBuf;

use anyhow::{Context, Result};
use bus::{Event, Node};
use inference::SolveOptions;
use wire::{Acks, Labels, Partitions, WorkAck};

use labelling::classify::label_partition;

pub use feature_records::READY;

#[derive(clap::Parser, Debug, Clone)]
#[command(
    name = "map-worker",
    about = "Label the segments of each partition by MAP inference in a CRALC model"
)]
pub struct Args {
    /// The CRALC model (`.cralc`).
    #[arg(long)]
    pub model: PathBuf,
    /// Exact inference up to this induced width, approximate beyond.
    #[arg(long, default_value_t = 18)]
    pub max_width: usize,
    /// Testing aid: sleep this many milliseconds per partition (a slow worker).
    #[arg(long, default_value_t = 0)]
    pub delay_ms: u64,
    /// Testing aid: the first worker to create this file stops itself
    /// (SIGSTOP) before it greets the partitioner (a worker hung at start).
    #[arg(long)]
    pub stop_once_at_start: Option<PathBuf>,
    /// Testing aid: the first worker to create this file stops itself
    /// (SIGSTOP) when its input ends, before it ends its own streams.
    #[arg(long)]
    pub stop_once_at_end: Option<PathBuf>,
}

/// The testing aids' self-stop: only the first worker to create `marker`.
fn stop_once(marker: Option<&PathBuf>, when: &str) {
    let Some(marker) = marker else { return };
    let first = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(marker)
        .is_ok();
    if first {
        eprintln!("map-worker: testing aid: stopping myself {when}");
        // SAFETY: plain syscall.
        unsafe { libc::raise(libc::SIGSTOP) };
    }
}

/// Exact MAP allocates and frees cluster tables of megabytes per partition;
/// glibc would hand that memory back to the kernel after a partition and
/// fault it in again, zeroed, for the next (a tenth of the worker's time on
/// the campus). Keep it: the worker's memory stays at its largest partition's.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator thresholds; called before the
    // worker allocates its tables.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
    }
}

pub fn run(node: &Node, args: Args) -> Result<()> {
    keep_freed_memory();
    let onto = cralc::load_ontology(&args.model)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("loading model {}", args.model.display()))?;
    let mut input = node.input::<Partitions>("partitions")?;
    let mut out = node.output::<Labels>("labels")?;
    let mut acks = node.output::<Acks>("acks")?;
    let (me, _) = node.replica();
    let opts = SolveOptions {
        max_induced_width: args.max_width,
        ..Default::default()
    };
    stop_once(args.stop_once_at_start.as_ref(), "before greeting");
    acks.send(
        Default::default(),
        &[WorkAck {
            worker: me,
            partition: READY,
            incarnation: std::process::id(),
            ..Default::default()
        }],
    )?;
    loop {
        match input.recv()? {
            Event::Input(b) => {
                let h = *b.header();
                let (header, labels, counts) = label_partition(&onto, &opts, &h, b.items())?;
                drop(b);
                if args.delay_ms > 0 {
                    std::thread::sleep(std::time::Duration::from_millis(args.delay_ms));
                }
                out.send(header, &labels)?;
                // Ack after the labels are out: an unacked partition is re-sent if this worker dies.
                acks.send(
                    Default::default(),
                    &[WorkAck {
                        worker: me,
                        revision: h.revision,
                        partition: h.partition,
                        incarnation: std::process::id(),
                        ..Default::default()
                    }],
                )?;
                node.count("partitions", 1);
                node.count("segments", counts.core_segments);
                node.count("solve_ns", header.solve_ns);
                node.count("ground_ns", header.ground_ns);
                node.count(
                    ["exact", "approximate", "credal"][header.method as usize],
                    1,
                );
            }
            Event::InputClosed => break,
            Event::Stop => return Err(bus::BusError::Stopped.into()),
        }
    }
    stop_once(args.stop_once_at_end.as_ref(), "at the end of my input");
    out.close()?;
    acks.close()?;
    Ok(())
}

/// The `map-worker` service's stage.
pub struct MapWorker;

impl stage::Stage for MapWorker {
    const INFO: ServiceInfo = ServiceInfo {
        name: "map-worker",
        inputs: &[port("partitions", PayloadType::Partitions)],
        outputs: &[port("labels", PayloadType::Labels)],
        channels: Channels::NONE,
        summary: "grounds the CRALC model on a partition and runs MAP inference",
    };
    type Args = Args;
    fn run(node: &bus::Node, args: Args) -> anyhow::Result<()> {
        run(node, args)
    }
}
