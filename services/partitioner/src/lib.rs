//! `partitioner`: the feature map in, corridor partitions out to the map
//! workers — each worker gets only its own partitions, the least-loaded worker
//! first; unanswered partitions of a worker that died go out again.

pub mod dispatch;

use stage::{port, Answered, Channels, PayloadType, ServiceInfo};
use std::collections::{HashSet, VecDeque};
use std::time::{Duration, Instant};

use anyhow::Result;
use bus::{Event, Node};
use wire::{
    Acks, FeatureRecord, Features, PartitionHeader, Partitions, PlanHeader, PlannedPartition, Plans,
};

use crate::dispatch::{Answer, Deadlines, Dispatcher, Greeting, Queued};
use feature_records::codec::outline;
use feature_records::READY;
use feature_records::{partition_name, partition_records, RecordIndex};

#[derive(clap::Parser, Debug, Clone)]
#[command(
    name = "partitioner",
    about = "Split the map into corridor partitions and dispatch them to the map workers"
)]
pub struct Args {
    /// Largest number of core segments in one partition.
    #[arg(long, default_value_t = partition::PartitionParams::default().max_segments)]
    pub max_segments: usize,
    /// Partitions a worker may hold unanswered before it counts as busy.
    #[arg(long, default_value_t = 2)]
    pub max_in_flight: usize,
    /// The same for a remote worker (behind the run's gateway): its
    /// answers take the round trip through the gateway and the network
    /// too, so it holds more to stay busy meanwhile.
    #[arg(long, default_value_t = 4)]
    pub max_in_flight_remote: usize,
    /// A partition unanswered for this many times the slowest time per
    /// segment measured so far goes to another worker.
    #[arg(long, default_value_t = Deadlines::default().factor)]
    pub deadline_factor: f64,
    /// No partition's deadline is shorter than this (milliseconds).
    #[arg(long, default_value_t = Deadlines::default().floor.as_millis() as u64)]
    pub deadline_floor_ms: u64,
    /// A worker that has not greeted this long after the first one did is
    /// reported as stalled (milliseconds).
    #[arg(long, default_value_t = Deadlines::default().greeting.as_millis() as u64)]
    pub greeting_deadline_ms: u64,
    /// A worker past its deadline is reported as stalled (and restarted by
    /// the launcher) once it has been silent this long (milliseconds).
    #[arg(long, default_value_t = Deadlines::default().stall.as_millis() as u64)]
    pub stall_ms: u64,
}

impl Args {
    fn deadlines(&self) -> Deadlines {
        Deadlines {
            floor: Duration::from_millis(self.deadline_floor_ms),
            factor: self.deadline_factor,
            greeting: Duration::from_millis(self.greeting_deadline_ms),
            stall: Duration::from_millis(self.stall_ms),
            ..Default::default()
        }
    }
}

/// A complete epoch of the feature map and its plan, dispatched partition
/// by partition.
struct EpochPlan {
    epoch: u32,
    records: Vec<FeatureRecord>,
    index: RecordIndex,
    plan: partition::PartitionPlan,
    /// Partitions of the plan already built (and named).
    next: usize,
    /// (name, core segments) of the built partitions, in plan order.
    named: Vec<PlannedPartition>,
    announced: bool,
}

impl EpochPlan {
    fn new(epoch: u32, records: Vec<FeatureRecord>, params: &partition::PartitionParams) -> Self {
        // The index is built beside the plan, on the other core: the workers
        // wait for both. The plan reads the map's outline alone (where each
        // segment is, what is related, the wall lines and corridors): the
        // features are decoded in the workers, a partition at a time.
        let (plan, index) = std::thread::scope(|scope| {
            let index = scope.spawn(|| RecordIndex::new(&records));
            let plan = partition::plan_outline(&outline(&records), params);
            let index = index
                .join()
                .unwrap_or_else(|e| std::panic::resume_unwind(e));
            (plan, index)
        });
        EpochPlan {
            epoch,
            records,
            index,
            plan,
            next: 0,
            named: Vec::new(),
            announced: false,
        }
    }

    /// Builds the next partition of the plan: its name, records and header.
    /// A partition's records are built when it is dispatched and kept only
    /// while it is in flight: memory holds the map once, not once more as
    /// partitions.
    fn build_next(&mut self) -> Option<Queued> {
        let p = self.plan.partitions.get(self.next)?;
        let recs = partition_records(&self.records, &self.index, &p.core, &p.halo);
        let name = partition_name(&recs);
        self.named.push(PlannedPartition {
            partition: name,
            index: self.next as u32,
            core_segments: p.core.len() as u32,
        });
        self.next += 1;
        let header = PartitionHeader {
            partition: name,
            revision: self.epoch,
            core_segments: p.core.len() as u32,
            halo_segments: p.halo.len() as u32,
            ..Default::default()
        };
        Some((name, recs, header))
    }

    fn complete(&self) -> bool {
        self.next == self.plan.partitions.len()
    }
}

/// After the end of stream went out: read the acks to their end (each worker
/// closes them once it has our end of stream), so a late worker's greeting
/// is read, not left behind in the channel, where the run's accounting
/// rightly counts it as lost. A worker that does not close them in time is
/// stopped or hung: it is reported as stalled (the launcher restarts it), and
/// its new incarnation is greeted and given the end of stream again.
fn finish_workers(
    node: &Node,
    d: &mut Dispatcher,
    out: &mut bus::Output<Partitions>,
    acks: &mut bus::Input<Acks>,
    patience: Duration,
) -> Result<u64> {
    let mut reported = 0u64;
    // When each worker is due to have closed its acks; None once reported.
    let mut due: Vec<Option<Instant>> = vec![Some(Instant::now() + patience); d.workers()];
    loop {
        match acks.try_recv()? {
            Some(Event::Input(b)) => {
                let greeted: Vec<(usize, u32, u32)> = b
                    .items()
                    .iter()
                    .filter(|a| a.partition == READY && (a.worker as usize) < d.workers())
                    .map(|a| (a.worker as usize, a.incarnation, a.flags))
                    .collect();
                drop(b);
                for (w, pid, flags) in greeted {
                    let (kind, _) = d.greet_with(w, pid, flags, Instant::now());
                    if kind != Greeting::Again {
                        eprintln!("partitioner: worker {w} greeted after the end: ending its stream again");
                        out.end_again(w)?;
                        due[w] = Some(Instant::now() + patience);
                    }
                }
            }
            Some(Event::InputClosed) => return Ok(reported),
            Some(Event::Stop) => return Err(bus::BusError::Stopped.into()),
            None => {
                let now = Instant::now();
                for (w, when) in due.iter_mut().enumerate() {
                    if when.is_none_or(|t| now < t) || acks.has_ended(w as u32) {
                        continue;
                    }
                    *when = None;
                    reported += 1;
                    let who = out.target_instance(w).unwrap_or("?").to_string();
                    eprintln!(
                        "partitioner: worker {w} ({who}) has not ended its stream {:.1} s after ours: reporting it as stalled",
                        patience.as_secs_f64()
                    );
                    eprintln!("{}", bus::stall_report(&who, d.incarnation(w)));
                }
                node.wait(Duration::from_millis(100))?;
            }
        }
    }
}

/// Sends one plan to the label aggregator (the one target of `plans`), in chunks.
fn announce(out: &mut bus::Output<Plans>, epoch: u32, named: &[PlannedPartition]) -> Result<()> {
    if out.targets() == 0 {
        return Ok(());
    }
    let chunk = <Plans as wire::Payload>::MAX_BATCH;
    let n = named.len();
    let mut start = 0;
    loop {
        let end = (start + chunk).min(n);
        let h = PlanHeader {
            epoch,
            final_chunk: u32::from(end == n),
            total: n as u64,
            ..Default::default()
        };
        out.send_to(0, h, &named[start..end])?;
        if end == n {
            return Ok(());
        }
        start = end;
    }
}

pub fn run(node: &Node, args: Args) -> Result<()> {
    let mut input = node.input::<Features>("features")?;
    let mut out = node.output::<Partitions>("partitions")?;
    let mut acks = node.input::<Acks>("acks")?;
    let mut plans = node.output::<Plans>("plans")?;
    let workers = out.targets().max(1);
    let mut d = Dispatcher::new(workers, args.deadlines());
    let params = partition::PartitionParams {
        max_segments: args.max_segments,
        ..Default::default()
    };
    // The epoch being received, and the latest complete one.
    let mut incoming: Vec<FeatureRecord> = Vec::new();
    let mut incoming_epoch: Option<u32> = None;
    let mut current: Option<EpochPlan> = None;
    let mut waiting: Option<(u32, Vec<FeatureRecord>)> = None;
    let mut planned = 0u64;
    let mut features_closed = false;
    let mut queue: VecDeque<Queued> = VecDeque::new();
    let (mut redispatched, mut dispatched, mut reused, mut epochs) = (0u64, 0u64, 0u64, 0u64);
    let mut plan_ns = 0u64;
    let windows = dispatch::Windows {
        local: args.max_in_flight,
        remote: args.max_in_flight_remote,
    };
    loop {
        // The feature map: a newer complete epoch replaces the plan being
        // dispatched; what it had not sent yet is not sent.
        while !features_closed {
            match input.try_recv()? {
                Some(Event::Input(b)) => {
                    let h = *b.header();
                    if incoming_epoch != Some(h.epoch) {
                        incoming.clear();
                        incoming_epoch = Some(h.epoch);
                    }
                    incoming.extend_from_slice(b.items());
                    if h.final_chunk == 1 {
                        // Only the newest epoch waits: older ones that were
                        // never planned are skipped.
                        waiting = Some((h.epoch, std::mem::take(&mut incoming)));
                        incoming_epoch = None;
                        epochs += 1;
                    }
                }
                Some(Event::InputClosed) => features_closed = true,
                Some(Event::Stop) => return Err(bus::BusError::Stopped.into()),
                None => break,
            }
        }
        if features_closed && incoming_epoch.is_some() {
            anyhow::bail!("the feature map ended without the final chunk of its last epoch");
        }
        // Answers: they free workers and reveal restarted ones.
        loop {
            match acks.try_recv()? {
                Some(Event::Input(b)) => {
                    let now = Instant::now();
                    let mut greeted = Vec::new();
                    for a in b.items() {
                        let w = a.worker as usize;
                        if w >= workers {
                            continue;
                        }
                        if a.partition == READY {
                            greeted.push(w);
                            let (kind, mut lost) = d.greet_with(w, a.incarnation, a.flags, now);
                            // What a deadline already queued again goes out once.
                            lost.retain(|l| !queue.iter().any(|q| q.0 == l.0));
                            if kind == Greeting::Restarted {
                                let what = if a.flags & wire::ack_flag::AWAY != 0 {
                                    "is empty: its remote worker left"
                                } else if a.flags & wire::ack_flag::REMOTE != 0 {
                                    "has a new remote worker"
                                } else {
                                    "restarted"
                                };
                                eprintln!(
                                    "partitioner: worker {w} {what}; re-sending {} of its partitions",
                                    lost.len()
                                );
                                out.reconnect(w);
                                for q in lost.into_iter().rev() {
                                    redispatched += 1;
                                    queue.push_front(q);
                                }
                            }
                        } else if d.answer(w, a.partition, now) == Answer::Late {
                            // Another worker answered it first, after a deadline.
                            eprintln!(
                                "partitioner: worker {w} answered partition {:016x} late; the first answer stands",
                                a.partition
                            );
                        }
                    }
                    drop(b);
                    // The handshake with a worker that greets is made now,
                    // while it is surely listening: never later, on a first
                    // partition, when it may have stopped since (the send
                    // would wait for it for the whole handshake timeout).
                    for w in greeted {
                        match out.connect_to(w) {
                            Ok(()) => {}
                            Err(bus::BusError::HandshakeTimeout { .. }) => {
                                let who = out.target_instance(w).unwrap_or("?").to_string();
                                eprintln!("partitioner: worker {w} ({who}) greeted, then did not answer our greeting: reporting it as stalled");
                                eprintln!("{}", bus::stall_report(&who, d.incarnation(w)));
                                d.mark_stalled(w);
                            }
                            Err(e) => return Err(e.into()),
                        }
                    }
                }
                Some(Event::InputClosed) => break,
                Some(Event::Stop) => return Err(bus::BusError::Stopped.into()),
                None => break,
            }
        }
        // Deadlines: a silent worker's partitions go to the others, and a
        // worker that stays silent is reported (the launcher restarts it).
        let (redo, stalled) = d.check(Instant::now());
        for s in &stalled {
            let who = out.target_instance(s.worker).unwrap_or("?").to_string();
            match s.pid {
                Some(pid) => eprintln!(
                    "partitioner: worker {} ({who}, pid {pid}) has answered nothing for {:.1} s: reporting it as stalled",
                    s.worker,
                    s.silent_for.as_secs_f64()
                ),
                None => eprintln!(
                    "partitioner: worker {} ({who}) has not greeted {:.1} s after the first worker did: reporting it as stalled",
                    s.worker,
                    s.silent_for.as_secs_f64()
                ),
            }
            // For the launcher, which owns the processes: kill and restart it.
            eprintln!("{}", bus::stall_report(&who, s.pid));
        }
        if !redo.is_empty() {
            eprintln!(
                "partitioner: {} partition(s) unanswered past their deadline: sending them to other workers",
                redo.len()
            );
            for q in redo.into_iter().rev() {
                queue.push_front(q);
            }
        }
        // A plan is finished (every partition built and the plan announced)
        // before the next epoch is planned, so under a stream of epochs
        // every plan still completes and reaches the aggregator.
        if current.as_ref().is_none_or(|e| e.announced) {
            if let Some((epoch, records)) = waiting.take() {
                let t0 = std::time::Instant::now();
                current = Some(EpochPlan::new(epoch, records, &params));
                plan_ns += t0.elapsed().as_nanos() as u64;
                planned += 1;
            }
        }
        // The next partition of the plan that has no answer and is not on its way.
        if queue.is_empty() {
            if let Some(ep) = current.as_mut() {
                while let Some(q) = ep.build_next() {
                    if d.known(q.0) {
                        reused += 1;
                    } else {
                        queue.push_back(q);
                        break;
                    }
                }
                if ep.complete() && !ep.announced {
                    announce(&mut plans, ep.epoch, &ep.named)?;
                    ep.announced = true;
                    let live: HashSet<u64> = ep.named.iter().map(|p| p.partition).collect();
                    d.retain_answered(&live);
                }
            }
        }
        let plan_done = current.as_ref().is_none_or(|e| e.announced) && waiting.is_none();
        // Done when every partition is answered and every worker is there
        // to hear the end of the stream (a stalled one is restarted first).
        if features_closed
            && plan_done
            && queue.is_empty()
            && d.outstanding() == 0
            && d.all_healthy()
        {
            break;
        }
        if let Some(w) = d.next_worker(windows) {
            if let Some((id, recs, mut h)) = queue.pop_front() {
                h.worker = w as u32;
                out.send_to(w, h, &recs)?;
                d.sent(w, (id, recs, h), Instant::now());
                dispatched += 1;
                continue;
            }
        }
        stage::stopped(node)?;
        // Nothing to do until an answer, a feature chunk or a stop arrives.
        node.wait(std::time::Duration::from_millis(100))?;
    }
    node.count("plan_ns", plan_ns);
    node.count("epochs", epochs);
    node.count("planned", planned);
    node.count(
        "partitions",
        current.as_ref().map_or(0, |e| e.plan.partitions.len()) as u64,
    );
    node.count("dispatched", dispatched);
    node.count("reused", reused);
    node.count("redispatched", redispatched);
    node.count("deadline_redispatched", d.deadline_redispatched);
    node.count("late_answers", d.late_answers);
    node.count("stalled_workers", d.stalled_reported);
    out.close()?;
    plans.close()?;
    let late = finish_workers(node, &mut d, &mut out, &mut acks, args.deadlines().stall)?;
    node.count("stalled_workers", late);
    Ok(())
}

/// The `partitioner` service's stage.
pub struct Partitioner;

impl stage::Stage for Partitioner {
    const INFO: ServiceInfo = ServiceInfo {
        name: "partitioner",
        inputs: &[port("features", PayloadType::Features)],
        outputs: &[port("partitions", PayloadType::Partitions)],
        channels: Channels {
            // The workers answer each partition on `acks`, and the load is
            // balanced on what is in flight.
            answered: Some(Answered {
                output: "partitions",
                answers: "acks",
            }),
            // Each epoch's plan, to the label aggregator.
            announces: Some("plans"),
            reads: None,
        },
        summary: "splits the relational graph into independent partitions",
    };
    type Args = Args;
    fn run(node: &bus::Node, args: Args) -> anyhow::Result<()> {
        run(node, args)
    }
}
