//! Corridor partitions as records: the records of one partition (core and
//! halo), cut from the whole feature map through an index, and named by a
//! hash of what they hold.

use rustc_hash::FxHashMap as HashMap;

use wire::{record_flag, record_tag, FeatureRecord};

use crate::codec::SegmentIndex;

/// The greeting's partition id (no partition is ever named so, see
/// [`partition_name`]); defined beside the ack in `wire`.
pub use wire::READY;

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
            if let Some(c) = all[ri].line_corridor() {
                corridors.push(c);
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
