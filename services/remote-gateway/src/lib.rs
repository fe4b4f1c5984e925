//! `remote-gateway`: the run's door to map workers on other hosts.
//!
//! The launcher plans `--remote-slots` more replicas of the map-worker node
//! than it starts; this one process serves all of them, each a node of the
//! graph with the replica's own ports (`LINTEL_SLOT_CONFIGS`). To the
//! partitioner and the label aggregator a slot is a map worker like the
//! others. Behind it is at most one remote `lintel worker` at a time,
//! reached over Zenoh (the conversation is in the `remote` crate):
//!
//! - an empty slot greets the partitioner as *away* (`ack_flag::AWAY`):
//!   healthy, given nothing;
//! - a remote worker whose liveliness token appears takes a free slot, which
//!   greets again as a *remote* worker (`ack_flag::REMOTE`, a new
//!   incarnation): the partitioner sends it work;
//! - each partition goes to the worker as a frame; its labels come back,
//!   are checked against what the slot sent, and go to the aggregator with
//!   the ack, as a local worker's would;
//! - when the token disappears the slot greets as away again, with a new
//!   incarnation: the partitioner re-sends what it held to the others;
//! - at the end of the stream the slot tells its worker, and closes.

use std::collections::{BTreeSet, VecDeque};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use bus::{Event, Input, Node, NodeConfig, Output};
use clap::Parser;
use remote::{keys, LabelFrame, ModelOffer, PartitionFrame};
use wire::{ack_flag, Acks, Labels, Partitions, WorkAck, READY};
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;
use zenoh::Wait;

/// The slots' node configurations, as a JSON array (set by the launcher).
pub const SLOT_CONFIGS_ENV: &str = "LINTEL_SLOT_CONFIGS";

/// The file in the run directory that lists the remote workers (for
/// `lintel graph --run`), rewritten whole on every join and leave.
pub const WORKERS_FILE: &str = "remote-workers.json";

/// One remote worker as `remote-workers.json` lists it.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct RemoteWorker {
    /// Its id, in hexadecimal.
    pub id: String,
    /// The map-worker instance whose slot it holds (or held).
    pub slot: String,
    /// `working`, `gone` or `done`.
    pub state: String,
    /// Seconds after the gateway started.
    pub joined_s: f64,
    pub partitions: u64,
}

#[derive(Parser, Debug, Clone)]
#[command(
    name = "remote-gateway",
    about = "Serve a run's remote map-worker slots over Zenoh"
)]
pub struct Args {
    /// The Zenoh endpoint remote workers connect to (`tcp/HOST:PORT`).
    #[arg(long)]
    pub listen: String,
    /// The CRALC model the run's workers label with; sent to each remote
    /// worker when it joins, with its checksum.
    #[arg(long)]
    pub model: PathBuf,
    /// The local workers' `--max-width`, sent along.
    #[arg(long, default_value_t = 18)]
    pub max_width: usize,
    #[command(flatten)]
    pub tls: remote::TlsArgs,
}

/// The remote worker holding a slot.
struct Holder {
    id: u64,
    /// Its row in `remote-workers.json`.
    row: usize,
    /// The slot's incarnation while this worker holds it: frames carry it,
    /// so labels meant for an earlier holder are recognised.
    binding: u32,
    /// Sent and not answered, in order: partition, revision, segments.
    pending: VecDeque<(u64, u32, usize)>,
}

struct Slot {
    node: Node,
    replica: u32,
    input: Input<Partitions>,
    labels: Output<Labels>,
    acks: Output<Acks>,
    holder: Option<Holder>,
    closed: bool,
}

impl Slot {
    /// An ack of `partition` (or a greeting, `READY` with its flags), as a
    /// map worker sends it.
    fn ack(&mut self, partition: u64, revision: u32, incarnation: u32, flags: u32) -> Result<()> {
        self.acks.send(
            Default::default(),
            &[WorkAck {
                worker: self.replica,
                revision,
                partition,
                incarnation,
                flags,
            }],
        )?;
        Ok(())
    }

    fn greet(&mut self, incarnation: u32, flags: u32) -> Result<()> {
        self.ack(READY, 0, incarnation, flags)
    }
}

/// Distinct incarnations for every greeting of this gateway's slots.
struct Incarnations(u32);

impl Incarnations {
    fn next(&mut self) -> u32 {
        self.0 = self.0.wrapping_add(1);
        self.0
    }
}

pub fn main() -> ExitCode {
    let args = match Args::try_parse() {
        Ok(a) => a,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(e.exit_code() as u8);
        }
    };
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if matches!(
                e.downcast_ref::<bus::BusError>(),
                Some(bus::BusError::Stopped)
            ) {
                eprintln!("remote-gateway: stopped");
                return ExitCode::SUCCESS;
            }
            eprintln!("remote-gateway: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn read_offer(args: &Args) -> Result<ModelOffer> {
    let text = std::fs::read_to_string(&args.model)
        .with_context(|| format!("reading the model {}", args.model.display()))?;
    let name = args.model.display().to_string();
    // The remote side gets one file: check it stands alone, as it will be read there.
    cralc::parse_ontology(&text, &name).map_err(|e| {
        anyhow::anyhow!("{e}\n(a remote worker gets the model as one file: includes are not sent)")
    })?;
    Ok(ModelOffer::new(&name, text, args.max_width))
}

pub fn run(args: Args) -> Result<()> {
    bus::signal::install_stop_handlers();
    let offer = read_offer(&args)?.to_bytes();
    let raw = std::env::var(SLOT_CONFIGS_ENV).with_context(|| {
        format!("{SLOT_CONFIGS_ENV} is not set: this service is started by `lintel run --listen`")
    })?;
    let configs: Vec<NodeConfig> =
        serde_json::from_str(&raw).with_context(|| format!("{SLOT_CONFIGS_ENV} is not valid"))?;
    if configs.is_empty() {
        bail!("{SLOT_CONFIGS_ENV} lists no slot");
    }
    let tls = args.tls.files()?;
    let config = remote::session_config(remote::Role::Listen, &args.listen, tls.as_ref())?;
    let session = zenoh::open(config)
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("listening on {}", args.listen))?;
    let zerr = |e: zenoh::Error| anyhow::anyhow!("zenoh: {e}");
    // Zenoh delivers on its own threads: everything the peers send goes into
    // one channel, in the order it came (see `bridge`).
    let (from_zenoh, bridged) = crossbeam_channel::unbounded::<FromPeers>();
    let to_bridge = from_zenoh.clone();
    let _model_queries = session
        .declare_queryable(keys::MODEL)
        .callback(move |q| {
            let _ = to_bridge.send(FromPeers::ModelQuery(q));
        })
        .wait()
        .map_err(zerr)?;
    // After the queryable: a worker that sees the token may ask at once.
    let _gateway_token = session
        .liveliness()
        .declare_token(keys::GATEWAY)
        .wait()
        .map_err(zerr)?;
    let to_bridge = from_zenoh.clone();
    let _alive = session
        .liveliness()
        .declare_subscriber(keys::ALIVE_ANY)
        .history(true)
        .callback(move |s| {
            let _ = to_bridge.send(FromPeers::Alive(s));
        })
        .wait()
        .map_err(zerr)?;
    let to_bridge = from_zenoh;
    let _labels_in = session
        .declare_subscriber(keys::LABELS_ANY)
        .callback(move |s| {
            let _ = to_bridge.send(FromPeers::Labels(s));
        })
        .wait()
        .map_err(zerr)?;
    eprintln!(
        "remote-gateway: listening on {} for {} remote worker(s); {}",
        args.listen,
        configs.len(),
        tls.as_ref().map_or_else(
            || "plain TCP: any peer that reaches it may join".to_string(),
            remote::TlsFiles::describe
        )
    );

    let mut births = Incarnations(std::process::id().wrapping_mul(1 << 12));
    let mut slots = Vec::new();
    for c in configs {
        let replica = c.replica;
        let node = Node::from_config(c)?;
        let input = node.input::<Partitions>("partitions")?;
        let labels = node.output::<Labels>("labels")?;
        let acks = node.output::<Acks>("acks")?;
        let mut slot = Slot {
            node,
            replica,
            input,
            labels,
            acks,
            holder: None,
            closed: false,
        };
        slot.greet(births.next(), ack_flag::AWAY)?;
        slots.push(slot);
    }
    let peers = bridge(
        slots.iter().map(|s| s.node.wake_handle()).collect(),
        bridged,
    )?;
    // Remote workers alive and not holding a slot, in the order they came.
    let mut waiting: VecDeque<u64> = VecDeque::new();
    // Every worker seen, to tell each one the run is over.
    let mut seen: BTreeSet<u64> = BTreeSet::new();
    // Workers whose liveliness token is there now.
    let mut live: BTreeSet<u64> = BTreeSet::new();
    let started = std::time::Instant::now();
    let status_file = slots[0]
        .node
        .config()
        .out_dir
        .as_ref()
        .map(|d| d.join(WORKERS_FILE));
    let mut rows: Vec<RemoteWorker> = Vec::new();
    let write_rows = |rows: &[RemoteWorker]| {
        if let Some(path) = &status_file {
            let text = serde_json::to_vec_pretty(rows).expect("rows serialise");
            if let Err(e) = whole_file::write(path, &text) {
                eprintln!("remote-gateway: warning: {}: {e}", path.display());
            }
        }
    };
    // Partitions wait for room (a dropped one would cost a deadline).
    let put = |key: String, bytes: Vec<u8>| -> Result<()> {
        session
            .put(key, bytes)
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(|e| anyhow::anyhow!("zenoh: {e}"))
    };
    // The end is a courtesy: a worker whose link is cut would hold the put
    // until its lease runs out, and a worker that misses it stops when the
    // gateway's token goes. It never waits.
    let tell_end = |id: u64| {
        let _ = session
            .put(keys::end(id), Vec::new())
            .congestion_control(CongestionControl::Drop)
            .wait();
    };
    loop {
        // The partitioner's side.
        for slot in slots.iter_mut().filter(|s| !s.closed) {
            while let Some(ev) = slot.input.try_recv()? {
                match ev {
                    Event::Input(b) => {
                        let h = *b.header();
                        let Some(holder) = slot.holder.as_mut() else {
                            // Sent before the partitioner read that the slot
                            // is empty; it re-sends what the slot held.
                            slot.node.count("sent_to_empty_slot", 1);
                            continue;
                        };
                        let frame =
                            PartitionFrame::encode(u64::from(holder.binding), &h, b.items());
                        slot.node.count("wire_bytes_out", frame.len() as u64);
                        slot.node.count(
                            "partition_bytes",
                            (std::mem::size_of_val(&h) + std::mem::size_of_val(b.items())) as u64,
                        );
                        let segments = (h.core_segments + h.halo_segments) as usize;
                        holder
                            .pending
                            .push_back((h.partition, h.revision, segments));
                        put(keys::partitions(holder.id), frame)?;
                    }
                    Event::InputClosed => {
                        // The graph first: the aggregator and the
                        // partitioner wait for these ends, not the worker.
                        slot.labels.close()?;
                        slot.acks.close()?;
                        slot.closed = true;
                        if let Some(h) = &slot.holder {
                            tell_end(h.id);
                        }
                        break;
                    }
                    Event::Stop => return Err(bus::BusError::Stopped.into()),
                }
            }
        }
        if slots.iter().all(|s| s.closed) {
            break;
        }
        if slots[0].node.stop_requested() {
            return Err(bus::BusError::Stopped.into());
        }
        // What the peers sent: workers coming and going, the model asked
        // for, labels back.
        while let Ok(message) = peers.try_recv() {
            match message {
                FromPeers::Alive(s) => {
                    let Some(id) = keys::id_of(s.key_expr().as_str()) else {
                        continue;
                    };
                    match s.kind() {
                        SampleKind::Put => {
                            live.insert(id);
                            if seen.insert(id) {
                                eprintln!("remote-gateway: remote worker {id:016x} joined");
                                waiting.push_back(id);
                            }
                        }
                        SampleKind::Delete => {
                            live.remove(&id);
                            waiting.retain(|w| *w != id);
                            if let Some(slot) = slots
                                .iter_mut()
                                .find(|s| s.holder.as_ref().is_some_and(|h| h.id == id))
                            {
                                let holder = slot.holder.take().expect("found by its holder");
                                let held = holder.pending.len();
                                rows[holder.row].state = "gone".into();
                                write_rows(&rows);
                                eprintln!(
                                "remote-gateway: remote worker {id:016x} is gone (slot {}, {held} partition(s) unanswered): the partitioner re-sends them",
                                slot.replica
                            );
                                slot.node.count("workers_lost", 1);
                                if !slot.closed {
                                    slot.greet(births.next(), ack_flag::AWAY)?;
                                }
                            }
                        }
                    }
                }
                FromPeers::ModelQuery(q) => {
                    q.reply(keys::MODEL, offer.clone()).wait().map_err(zerr)?;
                }
                FromPeers::Labels(s) => {
                    if let Some(row) = take_labels(&mut slots, &s)? {
                        rows[row].partitions += 1;
                    }
                }
            }
        }
        // A waiting worker takes a free slot.
        while !waiting.is_empty() {
            let Some(slot) = slots.iter_mut().find(|s| s.holder.is_none() && !s.closed) else {
                break;
            };
            let id = waiting.pop_front().expect("not empty");
            let binding = births.next();
            rows.push(RemoteWorker {
                id: format!("{id:016x}"),
                slot: slot.node.instance_id().to_string(),
                state: "working".into(),
                joined_s: started.elapsed().as_secs_f64(),
                partitions: 0,
            });
            write_rows(&rows);
            slot.holder = Some(Holder {
                row: rows.len() - 1,
                id,
                binding,
                pending: VecDeque::new(),
            });
            slot.node.count("workers_joined", 1);
            eprintln!(
                "remote-gateway: remote worker {id:016x} takes slot {}",
                slot.replica
            );
            slot.greet(binding, ack_flag::REMOTE)?;
        }
        // Wait for the next event, never polling: a slot's node wakes on
        // its own input (a partition, the end, a stop), and the bridge
        // wakes every slot's node on what the peers send (labels, a join).
        // A held slot's node first, so its next partition goes out at
        // once; the others' partitions are read within the timeout.
        if let Some(held) = slots.iter().find(|s| s.holder.is_some() && !s.closed) {
            held.node.wait(Duration::from_millis(5))?;
        } else if let Some(open) = slots.iter().find(|s| !s.closed) {
            open.node.wait(Duration::from_millis(20))?;
        }
    }
    // Workers still waiting for a slot: the run is over for them too.
    for &id in &seen {
        if !slots
            .iter()
            .any(|s| s.holder.as_ref().is_some_and(|h| h.id == id))
        {
            tell_end(id);
        }
    }
    for slot in &slots {
        if let Some(h) = &slot.holder {
            rows[h.row].state = "done".into();
        }
    }
    write_rows(&rows);
    let mut lost = 0;
    for slot in &slots {
        let stats = slot.node.finish()?;
        lost += stats.dropped();
    }
    if lost > 0 {
        bail!("{lost} batches lost on the slots' streams");
    }
    // The workers that were told leave first (briefly waited for): a TLS
    // link torn down under a worker that is still writing can crash it
    // (zenoh's TLS link reads and writes one rustls stream from two tasks,
    // eclipse-zenoh/zenoh#2557). Then the session is closed, never waiting
    // long on a cut link.
    let leave_by = std::time::Instant::now() + Duration::from_secs(1);
    while !live.is_empty() {
        let left = leave_by.saturating_duration_since(std::time::Instant::now());
        if left.is_zero() {
            break;
        }
        match peers.recv_timeout(left) {
            Ok(FromPeers::Alive(s)) if s.kind() == SampleKind::Delete => {
                if let Some(id) = keys::id_of(s.key_expr().as_str()) {
                    live.remove(&id);
                }
            }
            Ok(_) => {}
            Err(_) => break,
        }
    }
    let (closed, wait_closed) = std::sync::mpsc::channel();
    let closing = session.clone();
    std::thread::spawn(move || {
        let _ = closing.close().wait();
        let _ = closed.send(());
    });
    let _ = wait_closed.recv_timeout(Duration::from_millis(500));
    Ok(())
}

/// What the peers send, as Zenoh delivers it.
enum FromPeers {
    /// A remote worker's liveliness token, put or deleted.
    Alive(zenoh::sample::Sample),
    /// A worker asks for the model.
    ModelQuery(zenoh::query::Query),
    /// A remote worker's labels.
    Labels(zenoh::sample::Sample),
}

/// Passes on what Zenoh delivers, on its own threads, to the gateway's
/// loop, and wakes every slot's node for it. So the loop blocks on the
/// slots' nodes alone, and wakes as soon as labels or a worker arrive. The
/// thread ends when Zenoh's senders are gone (the subscribers undeclared)
/// or the loop's receiver is.
fn bridge(
    wakes: Vec<bus::WakeHandle>,
    from_zenoh: crossbeam_channel::Receiver<FromPeers>,
) -> Result<crossbeam_channel::Receiver<FromPeers>> {
    let (to_loop, peers) = crossbeam_channel::unbounded();
    let (opened, is_open) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("zenoh-bridge".into())
        .spawn(move || {
            let wakers = match wakes
                .iter()
                .map(bus::WakeHandle::open)
                .collect::<Result<Vec<_>, _>>()
            {
                Ok(w) => {
                    let _ = opened.send(Ok(()));
                    w
                }
                Err(e) => {
                    let _ = opened.send(Err(e));
                    return;
                }
            };
            for message in from_zenoh {
                if to_loop.send(message).is_err() {
                    return;
                }
                for w in &wakers {
                    if let Err(e) = w.wake() {
                        eprintln!("remote-gateway: warning: waking a slot: {e}");
                    }
                }
            }
        })
        .context("starting the Zenoh bridge thread")?;
    is_open
        .recv()
        .context("the Zenoh bridge thread ended before it opened its wakers")?
        .context("opening the slots' wakers")?;
    Ok(peers)
}

/// Labels from a remote worker: accepted only from the worker holding the
/// slot, for the partition it is due to answer, with a label per segment.
/// The accepted worker's row in `remote-workers.json`.
fn take_labels(slots: &mut [Slot], s: &zenoh::sample::Sample) -> Result<Option<usize>> {
    let id = keys::id_of(s.key_expr().as_str());
    let bytes = s.payload().to_bytes();
    let slot = slots
        .iter_mut()
        .find(|sl| sl.holder.as_ref().is_some_and(|h| Some(h.id) == id));
    let Some(slot) = slot else {
        // A worker that holds no slot (it was dropped, or never had one).
        eprintln!(
            "remote-gateway: refused labels from {}: it holds no slot",
            s.key_expr()
        );
        return Ok(None);
    };
    let frame = match LabelFrame::decode(&bytes) {
        Ok(f) => f,
        Err(e) => {
            slot.node.count("refused_labels", 1);
            eprintln!("remote-gateway: refused labels from {}: {e}", s.key_expr());
            return Ok(None);
        }
    };
    let holder = slot.holder.as_mut().expect("found by its holder");
    let due = holder.pending.front().copied();
    let ok = frame.binding == u64::from(holder.binding)
        && due.is_some_and(|(p, r, n)| {
            p == frame.header.partition && r == frame.header.revision && n == frame.labels.len()
        });
    if !ok {
        slot.node.count("refused_labels", 1);
        eprintln!(
            "remote-gateway: refused labels from {} for partition {:016x} ({} labels): not what slot {} sent it",
            s.key_expr(),
            frame.header.partition,
            frame.labels.len(),
            slot.replica
        );
        return Ok(None);
    }
    holder.pending.pop_front();
    let (binding, row) = (holder.binding, holder.row);
    slot.node.count("wire_bytes_in", bytes.len() as u64);
    slot.labels.send(frame.header, &frame.labels)?;
    slot.ack(frame.header.partition, frame.header.revision, binding, 0)?;
    slot.node.count("partitions", 1);
    slot.node.count(
        "segments",
        frame.labels.iter().filter(|l| l.is_core()).count() as u64,
    );
    slot.node.count("solve_ns", frame.header.solve_ns);
    slot.node.count("ground_ns", frame.header.ground_ns);
    Ok(Some(row))
}
