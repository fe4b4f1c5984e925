//! Stitching the labels of partitions into one labelled map: each segment
//! takes the label of the partition whose core holds it.

use std::collections::BTreeMap;

use wire::{PlannedPartition, WireLabel};

/// The latest answer of each partition.
#[derive(Default)]
pub struct Stitcher {
    partitions: BTreeMap<u64, (u32, Vec<WireLabel>)>,
    workers: std::collections::BTreeSet<u32>,
    batches: u64,
    late_answers: u64,
}

impl Stitcher {
    /// One partition's answer. A second answer of the same partition and
    /// revision (a partition sent again after a deadline) is a late one: the
    /// first stands, and the late one is counted.
    pub fn add(&mut self, partition: u64, revision: u32, worker: u32, labels: &[WireLabel]) {
        self.batches += 1;
        self.workers.insert(worker);
        match self.partitions.entry(partition) {
            std::collections::btree_map::Entry::Vacant(v) => {
                v.insert((revision, labels.to_vec()));
            }
            std::collections::btree_map::Entry::Occupied(mut o) => {
                let e = o.get_mut();
                if revision > e.0 {
                    *e = (revision, labels.to_vec());
                } else if revision == e.0 {
                    self.late_answers += 1;
                }
            }
        }
    }

    /// Answers that came after the first of the same partition and revision.
    pub fn late_answers(&self) -> u64 {
        self.late_answers
    }

    pub fn partitions(&self) -> usize {
        self.partitions.len()
    }

    /// Forgets answers that a newer plan no longer lists: those of partitions
    /// dispatched before epoch `epoch` and not part of `plan`.
    pub fn prune(&mut self, epoch: u32, plan: &[PlannedPartition]) {
        let live: std::collections::HashSet<u64> = plan.iter().map(|p| p.partition).collect();
        self.partitions
            .retain(|name, (revision, _)| *revision >= epoch || live.contains(name));
    }

    /// The answers of exactly the partitions of `plan`, numbered by their
    /// place in it, and the partitions of the plan that have no answer.
    pub fn for_plan(&self, plan: &[PlannedPartition]) -> (Stitcher, Vec<u64>) {
        let mut out = Stitcher {
            partitions: BTreeMap::new(),
            workers: self.workers.clone(),
            batches: self.batches,
            late_answers: self.late_answers,
        };
        let mut missing = Vec::new();
        for p in plan {
            match self.partitions.get(&p.partition) {
                Some(a) => {
                    out.partitions.insert(u64::from(p.index), a.clone());
                }
                None => missing.push(p.partition),
            }
        }
        (out, missing)
    }

    pub fn workers(&self) -> usize {
        self.workers.len()
    }

    /// The stitched map, sorted by segment id.
    pub fn stitch(&self) -> Vec<(u64, u64, WireLabel)> {
        // (segment) → (is_core, depth, partition, label)
        let mut best: BTreeMap<u64, (bool, f32, u64, WireLabel)> = BTreeMap::new();
        for (&pid, (_, labels)) in &self.partitions {
            for l in labels {
                let cand = (l.is_core(), l.depth_inside, pid, *l);
                match best.get(&l.segment) {
                    None => {
                        best.insert(l.segment, cand);
                    }
                    Some(cur) => {
                        let better = (cand.0 && !cur.0)
                            || (cand.0 == cur.0
                                && (cand.1 > cur.1 || (cand.1 == cur.1 && cand.2 < cur.2)));
                        if better {
                            best.insert(l.segment, cand);
                        }
                    }
                }
            }
        }
        best.into_iter()
            .map(|(seg, (_, _, pid, l))| (seg, pid, l))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::convert::label_from_wire;
    use geometry::Label;

    fn label(segment: u64, label: Label, core: bool, depth: f32) -> WireLabel {
        WireLabel {
            segment,
            label: label.index() as u8,
            flags: if core { wire::label_flag::CORE } else { 0 },
            depth_inside: depth,
            ..Default::default()
        }
    }

    #[test]
    fn core_answers_win_over_halo_and_order_does_not_matter() {
        let a = [
            label(1, Label::Door, true, 0.1),
            label(2, Label::Wall, false, 5.0),
        ];
        let b = [
            label(1, Label::Wall, false, 9.0),
            label(2, Label::Other, true, 0.2),
        ];
        let mut s1 = Stitcher::default();
        s1.add(0, 0, 0, &a);
        s1.add(1, 0, 1, &b);
        let mut s2 = Stitcher::default();
        s2.add(1, 0, 0, &b);
        s2.add(0, 0, 1, &a);
        let r1 = s1.stitch();
        assert_eq!(r1, s2.stitch());
        assert_eq!(label_from_wire(r1[0].2.label), Some(Label::Door));
        assert_eq!(label_from_wire(r1[1].2.label), Some(Label::Other));
    }

    #[test]
    fn a_later_revision_replaces_an_earlier_one() {
        let mut s = Stitcher::default();
        s.add(0, 1, 0, &[label(1, Label::Wall, true, 1.0)]);
        s.add(0, 0, 0, &[label(1, Label::Door, true, 1.0)]);
        assert_eq!(label_from_wire(s.stitch()[0].2.label), Some(Label::Wall));
        s.add(0, 2, 0, &[label(1, Label::Other, true, 1.0)]);
        assert_eq!(label_from_wire(s.stitch()[0].2.label), Some(Label::Other));
        assert_eq!(s.late_answers(), 0);
    }

    #[test]
    fn a_late_answer_of_the_same_revision_is_counted_and_the_first_stands() {
        let mut s = Stitcher::default();
        s.add(7, 1, 0, &[label(1, Label::Wall, true, 1.0)]);
        s.add(7, 1, 1, &[label(1, Label::Door, true, 1.0)]);
        assert_eq!(label_from_wire(s.stitch()[0].2.label), Some(Label::Wall));
        assert_eq!(s.late_answers(), 1);
    }

    #[test]
    fn the_map_is_exactly_the_final_plan_whatever_came_before() {
        let planned = |partition, index| PlannedPartition {
            partition,
            index,
            core_segments: 1,
        };
        let mut s = Stitcher::default();
        // Epoch 0: partition 0xa holds segment 1; epoch 1 replaced it by 0xb
        // and kept 0xc, answered in epoch 0.
        s.add(0xa, 0, 0, &[label(1, Label::Door, true, 1.0)]);
        s.add(0xc, 0, 0, &[label(2, Label::Wall, true, 1.0)]);
        s.add(0xb, 1, 1, &[label(1, Label::Other, true, 1.0)]);
        // An answer of a later epoch's partition (plan not seen yet) is kept.
        s.add(0xd, 2, 1, &[label(3, Label::Wall, true, 1.0)]);
        let plan = [planned(0xc, 0), planned(0xb, 1)];
        s.prune(1, &plan);
        assert_eq!(s.partitions(), 3, "0xa dropped, 0xd kept for its own plan");
        let (only, missing) = s.for_plan(&plan);
        assert!(missing.is_empty());
        let r = only.stitch();
        assert_eq!(r.len(), 2);
        assert_eq!((r[0].0, r[0].1), (1, 1), "segment 1 from plan entry 1");
        assert_eq!(label_from_wire(r[0].2.label), Some(Label::Other));
        assert_eq!((r[1].0, r[1].1), (2, 0));
        let (_, missing) = s.for_plan(&[planned(0xe, 0)]);
        assert_eq!(missing, vec![0xe]);
    }
}
