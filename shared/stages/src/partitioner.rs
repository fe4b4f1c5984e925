//! `partitioner`: the feature map in, corridor partitions out to the map
//! workers — each worker gets only its own partitions, the least-loaded worker
//! first; unanswered partitions of a worker that died go out again.

use std::collections::{BTreeMap, HashSet, VecDeque};

use rustc_hash::FxHashMap as HashMap;

use anyhow::Result;
use bus::{Event, Node};
use wire::{
    record_flag, record_tag, Acks, FeatureRecord, Features, PartitionHeader, Partitions,
    PlanHeader, PlannedPartition, Plans,
};

use crate::features_wire::{decode, SegmentIndex};
use crate::map_worker::READY;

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
}

/// The records of one partition: its core (flagged) and halo segments, the
/// relations among them, and the lines and corridors they refer to.
///
/// Built in the index's scratch space and copied out once at its exact size:
/// the partitioner builds one per dispatch, and on a heap that has held a
/// million-segment map, glibc's malloc took more time than the building
/// (growing the output, a membership hash map and two lists per partition).
pub fn partition_records(
    all: &[FeatureRecord],
    index: &RecordIndex,
    core: &[usize],
    halo: &[usize],
) -> Vec<FeatureRecord> {
    let mut scratch = index.scratch.borrow_mut();
    let PartitionScratch {
        member,
        round,
        out,
        lines,
        corridors,
    } = &mut *scratch;
    // A new mark for this partition's members (all marks reset on wrapping).
    *round = round.wrapping_add(1);
    if *round == 0 {
        member.iter_mut().for_each(|m| *m = 0);
        *round = 1;
    }
    out.clear();
    lines.clear();
    corridors.clear();
    for (set, is_core) in [(core, true), (halo, false)] {
        for &i in set {
            let mut r = all[index.segments[i]];
            r.flags = if is_core {
                r.flags | record_flag::CORE
            } else {
                r.flags & !record_flag::CORE
            };
            member[i] = *round;
            if r.b != u64::MAX {
                lines.push(r.b);
            }
            out.push(r);
        }
    }
    for &i in core.iter().chain(halo) {
        let id = all[index.segments[i]].a;
        for &ri in &index.relations_of[i] {
            let r = &all[ri];
            // Each relation once: from its first end.
            if r.a == id && index.by_id.get(r.b).is_some_and(|j| member[j] == *round) {
                out.push(*r);
            }
        }
    }
    lines.sort_unstable();
    lines.dedup();
    for l in lines.iter() {
        if let Some(&ri) = index.lines.get(l) {
            out.push(all[ri]);
            let c = all[ri].values[2];
            if c >= 0.0 {
                corridors.push(c as u64);
            }
        }
    }
    corridors.sort_unstable();
    corridors.dedup();
    for c in corridors.iter() {
        if let Some(&ri) = index.corridors.get(c) {
            out.push(all[ri]);
        }
    }
    out.to_vec()
}

/// Where each segment's, relation's, line's and corridor's record is.
pub struct RecordIndex {
    /// Segment (in record order) → record index.
    pub segments: Vec<usize>,
    pub relations_of: Vec<Vec<usize>>,
    pub lines: HashMap<u64, usize>,
    pub corridors: HashMap<u64, usize>,
    /// Segment id → its position in `segments`.
    by_id: SegmentIndex,
    scratch: std::cell::RefCell<PartitionScratch>,
}

/// What [`partition_records`] reuses from one partition to the next.
#[derive(Default)]
struct PartitionScratch {
    /// Per segment: the round of the partition it was last a member of.
    member: Vec<u32>,
    round: u32,
    out: Vec<FeatureRecord>,
    lines: Vec<u64>,
    corridors: Vec<u64>,
}

impl RecordIndex {
    pub fn new(all: &[FeatureRecord]) -> RecordIndex {
        let mut segments = Vec::new();
        let mut lines = HashMap::default();
        let mut corridors = HashMap::default();
        for (i, r) in all.iter().enumerate() {
            match r.tag {
                record_tag::SEGMENT => {
                    segments.push(i);
                }
                record_tag::LINE => {
                    lines.insert(r.a, i);
                }
                record_tag::CORRIDOR => {
                    corridors.insert(r.a, i);
                }
                _ => {}
            }
        }
        let by_id = SegmentIndex::new(segments.iter().map(|&i| all[i].a));
        let mut relations_of = vec![Vec::new(); segments.len()];
        for (i, r) in all.iter().enumerate() {
            if r.tag == record_tag::RELATION {
                if let (Some(a), Some(b)) = (by_id.get(r.a), by_id.get(r.b)) {
                    relations_of[a].push(i);
                    relations_of[b].push(i);
                }
            }
        }
        let scratch = PartitionScratch {
            member: vec![0; segments.len()],
            ..Default::default()
        };
        RecordIndex {
            segments,
            relations_of,
            lines,
            corridors,
            by_id,
            scratch: std::cell::RefCell::new(scratch),
        }
    }
}

/// Who holds what: unanswered partitions per worker.
#[derive(Default)]
pub struct Dispatcher {
    in_flight: Vec<BTreeMap<u64, (u32, Vec<FeatureRecord>, PartitionHeader)>>,
    incarnation: Vec<Option<u32>>,
}

impl Dispatcher {
    pub fn new(workers: usize) -> Dispatcher {
        Dispatcher {
            in_flight: vec![BTreeMap::new(); workers],
            incarnation: vec![None; workers],
        }
    }

    /// The worker with the fewest unanswered partitions (lowest index on ties).
    pub fn least_loaded(&self) -> usize {
        (0..self.in_flight.len())
            .min_by_key(|&w| (self.in_flight[w].len(), w))
            .unwrap_or(0)
    }

    pub fn load(&self, w: usize) -> usize {
        self.in_flight[w].len()
    }

    pub fn outstanding(&self) -> usize {
        self.in_flight.iter().map(BTreeMap::len).sum()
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
        // wait for both. The decoded map is only needed for the plan: dropped
        // right after it.
        let (plan, index) = std::thread::scope(|scope| {
            let index = scope.spawn(|| RecordIndex::new(&records));
            let plan = {
                let decoded = decode(&records);
                partition::plan_partitions(&decoded.features, &decoded.geometry(), params)
            };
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

type Queued = (u64, Vec<FeatureRecord>, PartitionHeader);

/// A partition's name: a hash of its records (core flags included). The
/// same segments, revisions, features and relations give the same name in
/// every epoch, so an unchanged partition is not classified again; any
/// revision inside it or in its halo gives a new name.
pub fn partition_name(records: &[FeatureRecord]) -> u64 {
    let h = wire::checksum(records);
    // READY is the workers' greeting, never a partition.
    if h == READY {
        h ^ 1
    } else {
        h
    }
}

/// Sends one plan to the label aggregator (the one target of `plans`), in chunks.
fn announce(
    out: &mut bus::Output<Plans>,
    acks: &mut bus::Input<Acks>,
    epoch: u32,
    named: &[PlannedPartition],
) -> Result<()> {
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
        // Workers may be greeting us on the acks while the aggregator's
        // connection is made: keep answering them.
        out.send_to_pumping(0, h, &named[start..end], &mut || acks.pump())?;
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
    let mut d = Dispatcher::new(workers);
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
    // Names of partitions answered (pruned to the latest plan's).
    let mut answered: HashSet<u64> = HashSet::new();
    let mut queue: VecDeque<Queued> = VecDeque::new();
    let (mut redispatched, mut dispatched, mut reused, mut epochs) = (0u64, 0u64, 0u64, 0u64);
    let mut plan_ns = 0u64;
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
                    for a in b.items() {
                        let w = a.worker as usize;
                        if w >= workers {
                            continue;
                        }
                        if a.partition == READY {
                            let previous = d.incarnation[w].replace(a.revision);
                            if previous.is_some() && previous != Some(a.revision) {
                                // A new incarnation: what the old one held is lost with it.
                                eprintln!("partitioner: worker {w} restarted; re-sending its {} partitions", d.in_flight[w].len());
                                out.reconnect(w);
                                let lost: Vec<_> =
                                    std::mem::take(&mut d.in_flight[w]).into_iter().collect();
                                for (id, (_, recs, h)) in lost.into_iter().rev() {
                                    redispatched += 1;
                                    queue.push_front((id, recs, h));
                                }
                            }
                        } else if d.in_flight[w].remove(&a.partition).is_some() {
                            answered.insert(a.partition);
                        }
                    }
                }
                Some(Event::InputClosed) => break,
                Some(Event::Stop) => return Err(bus::BusError::Stopped.into()),
                None => break,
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
                    let known =
                        answered.contains(&q.0) || d.in_flight.iter().any(|m| m.contains_key(&q.0));
                    if known {
                        reused += 1;
                    } else {
                        queue.push_back(q);
                        break;
                    }
                }
                if ep.complete() && !ep.announced {
                    announce(&mut plans, &mut acks, ep.epoch, &ep.named)?;
                    ep.announced = true;
                    let live: HashSet<u64> = ep.named.iter().map(|p| p.partition).collect();
                    answered.retain(|k| live.contains(k));
                }
            }
        }
        let plan_done = current.as_ref().is_none_or(|e| e.announced) && waiting.is_none();
        if features_closed && plan_done && queue.is_empty() && d.outstanding() == 0 {
            break;
        }
        let w = d.least_loaded();
        if !queue.is_empty() && d.load(w) < args.max_in_flight {
            let (id, recs, mut h) = queue.pop_front().unwrap();
            h.worker = w as u32;
            // The worker may be greeting us on its acks while we greet it.
            out.send_to_pumping(w, h, &recs, &mut || acks.pump())?;
            d.in_flight[w].insert(id, (h.revision, recs, h));
            dispatched += 1;
            continue;
        }
        crate::stopped(node)?;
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
    // A worker that started late (and got no partition) is still greeting
    // us on the acks: answer it while its end of stream is delivered.
    out.close_pumping(&mut || acks.pump())?;
    plans.close_pumping(&mut || acks.pump())?;
    // Then read the acks to their end (each worker closes them once it has
    // our end of stream): a late worker's greeting is read, not left behind
    // in the channel, where the run's accounting rightly counts it as lost.
    loop {
        match acks.recv()? {
            Event::Input(_) => {}
            Event::InputClosed => break,
            Event::Stop => return Err(bus::BusError::Stopped.into()),
        }
    }
    Ok(())
}
