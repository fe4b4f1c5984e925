//! `partitioner`: the feature map in, corridor partitions out to the map
//! workers — each worker gets only its own partitions, the least-loaded worker
//! first; unanswered partitions of a worker that died go out again.

use std::collections::{BTreeMap, HashMap};

use anyhow::Result;
use bus::{Event, Node};
use wire::{record_flag, record_tag, Acks, FeatureRecord, Features, PartitionHeader, Partitions};

use crate::features_wire::decode;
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
pub fn partition_records(
    all: &[FeatureRecord],
    index: &RecordIndex,
    core: &[usize],
    halo: &[usize],
) -> Vec<FeatureRecord> {
    let mut out = Vec::with_capacity(core.len() + halo.len());
    let mut member: HashMap<u64, ()> = HashMap::with_capacity(core.len() + halo.len());
    let mut lines: Vec<u64> = Vec::new();
    for (set, is_core) in [(core, true), (halo, false)] {
        for &i in set {
            let mut r = all[index.segments[i]];
            r.flags = if is_core {
                r.flags | record_flag::CORE
            } else {
                r.flags & !record_flag::CORE
            };
            member.insert(r.a, ());
            if r.b != u64::MAX {
                lines.push(r.b);
            }
            out.push(r);
        }
    }
    for &i in core.iter().chain(halo) {
        for &ri in &index.relations_of[i] {
            let r = &all[ri];
            // Each relation once: from its first end.
            if r.a == all[index.segments[i]].a && member.contains_key(&r.b) {
                out.push(*r);
            }
        }
    }
    lines.sort_unstable();
    lines.dedup();
    let mut corridors = Vec::new();
    for l in &lines {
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
    for c in corridors {
        if let Some(&ri) = index.corridors.get(&c) {
            out.push(all[ri]);
        }
    }
    out
}

/// Where each segment's, relation's, line's and corridor's record is.
pub struct RecordIndex {
    /// Segment (in record order) → record index.
    pub segments: Vec<usize>,
    pub relations_of: Vec<Vec<usize>>,
    pub lines: HashMap<u64, usize>,
    pub corridors: HashMap<u64, usize>,
}

impl RecordIndex {
    pub fn new(all: &[FeatureRecord]) -> RecordIndex {
        let mut segments = Vec::new();
        let mut by_id = HashMap::new();
        let mut lines = HashMap::new();
        let mut corridors = HashMap::new();
        for (i, r) in all.iter().enumerate() {
            match r.tag {
                record_tag::SEGMENT => {
                    by_id.insert(r.a, segments.len());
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
        let mut relations_of = vec![Vec::new(); segments.len()];
        for (i, r) in all.iter().enumerate() {
            if r.tag == record_tag::RELATION {
                if let (Some(&a), Some(&b)) = (by_id.get(&r.a), by_id.get(&r.b)) {
                    relations_of[a].push(i);
                    relations_of[b].push(i);
                }
            }
        }
        RecordIndex {
            segments,
            relations_of,
            lines,
            corridors,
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

pub fn run(node: &Node, args: Args) -> Result<()> {
    let mut input = node.input::<Features>("features")?;
    let mut out = node.output::<Partitions>("partitions")?;
    let mut acks = node.input::<Acks>("acks")?;
    let workers = out.targets().max(1);
    let mut d = Dispatcher::new(workers);
    let mut records: Vec<FeatureRecord> = Vec::new();
    let mut map_ready = false;
    // Keep answering the workers' acks while the map arrives (their hello
    // handshakes wait on us), noting which incarnation of each is up.
    loop {
        match input.try_recv()? {
            Some(Event::Input(b)) => {
                records.extend_from_slice(b.items());
                if b.header().final_chunk == 1 {
                    map_ready = true;
                }
                continue;
            }
            Some(Event::InputClosed) => break,
            Some(Event::Stop) => return Err(bus::BusError::Stopped.into()),
            None => {}
        }
        while let Some(ev) = acks.try_recv()? {
            match ev {
                Event::Input(b) => {
                    for a in b
                        .items()
                        .iter()
                        .filter(|a| a.partition == READY && (a.worker as usize) < workers)
                    {
                        d.incarnation[a.worker as usize] = Some(a.revision);
                    }
                }
                Event::InputClosed => break,
                Event::Stop => return Err(bus::BusError::Stopped.into()),
            }
        }
        node.wait(std::time::Duration::from_millis(100))?;
    }
    if !map_ready && !records.is_empty() {
        anyhow::bail!("the feature map ended without its final chunk");
    }
    let t0 = std::time::Instant::now();
    let params = partition::PartitionParams {
        max_segments: args.max_segments,
        ..Default::default()
    };
    // The decoded map is only needed for the plan: dropped right after it.
    let plan = {
        let decoded = decode(&records);
        partition::plan_partitions(&decoded.features, &decoded.geometry(), &params)
    };
    node.count("plan_ns", t0.elapsed().as_nanos() as u64);
    node.count("partitions", plan.partitions.len() as u64);
    let index = RecordIndex::new(&records);
    // A partition's records are built when it is dispatched, and kept only
    // while it is in flight (to re-send if its worker dies): memory holds
    // the map once, not once more as partitions.
    let build = |p: &partition::Partition| {
        let recs = partition_records(&records, &index, &p.core, &p.halo);
        let header = PartitionHeader {
            partition: p.id as u64,
            revision: 0,
            core_segments: p.core.len() as u32,
            halo_segments: p.halo.len() as u32,
            ..Default::default()
        };
        (p.id as u64, recs, header)
    };
    let mut pending = plan.partitions.iter();
    let mut queue: std::collections::VecDeque<(u64, Vec<FeatureRecord>, PartitionHeader)> =
        std::collections::VecDeque::new();
    let mut redispatched = 0u64;
    loop {
        if queue.is_empty() {
            match pending.next() {
                Some(p) => queue.push_back(build(p)),
                None if d.outstanding() == 0 => break,
                None => {}
            }
        }
        // Answers first: they free workers and reveal restarted ones.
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
                        } else {
                            d.in_flight[w].remove(&a.partition);
                        }
                    }
                }
                Some(Event::InputClosed) => break,
                Some(Event::Stop) => return Err(bus::BusError::Stopped.into()),
                None => break,
            }
        }
        let w = d.least_loaded();
        if let (Some(_), true) = (queue.front(), d.load(w) < args.max_in_flight) {
            let (id, recs, mut h) = queue.pop_front().unwrap();
            h.worker = w as u32;
            // The worker may be greeting us on its acks while we greet it.
            out.send_to_pumping(w, h, &recs, &mut || acks.pump())?;
            d.in_flight[w].insert(id, (h.revision, recs, h));
            continue;
        }
        crate::stopped(node)?;
        // Every worker is busy: block until an answer (or a stop) arrives.
        node.wait(std::time::Duration::from_millis(100))?;
    }
    node.count("redispatched", redispatched);
    out.close()?;
    Ok(())
}
