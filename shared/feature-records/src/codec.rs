//! The feature map as flat wire records ([`FeatureRecord`]), and back.
//!
//! One typed record per segment, relation, wall line and corridor
//! ([`wire::records`]); ids are the segments' own, indices are renumbered
//! densely by [`decode`].

use rustc_hash::FxHashMap as HashMap;

use features::{Corridor, FeatureMap, Relation, RelationKind, SegmentFeatures, WallLine};
use geometry::{Point2, Segment, Vector2};
use wire::records::{
    CorridorRecord, LineRecord, Record, RelationRecord, SegmentIdentity, SegmentRecord,
};
use wire::FeatureRecord;

/// Encode a feature map over `segments` (same indices) into records.
pub fn encode(segments: &[SegmentIdentity], fm: &FeatureMap, out: &mut Vec<FeatureRecord>) {
    out.reserve(record_count(segments, fm));
    let _ = encode_each(segments, fm, |r| {
        out.push(r);
        Ok::<(), std::convert::Infallible>(())
    });
}

/// The feature builder's records of a whole segment map (ids = indices,
/// no ground truth), exactly as the partitioner receives them, with the
/// feature map they encode.
pub fn segment_map_records(segments: &[Segment]) -> (FeatureMap, Vec<FeatureRecord>) {
    let fm = features::build_features(segments, &features::FeatureParams::default());
    let records = records_of(segments, &fm);
    (fm, records)
}

/// The records of a whole segment map with its feature map (ids = indices,
/// no ground truth).
pub fn records_of(segments: &[Segment], fm: &FeatureMap) -> Vec<FeatureRecord> {
    let identities: Vec<SegmentIdentity> = segments
        .iter()
        .enumerate()
        .map(|(i, s)| SegmentIdentity {
            id: i as u64,
            revision: 0,
            truth: wire::NO_LABEL,
            core: true,
            seen_from_left: false,
            ends: crate::convert::geom_of(s),
        })
        .collect();
    let mut records = Vec::new();
    encode(&identities, fm, &mut records);
    records
}

/// How many records [`encode`] writes for this map.
pub fn record_count(segments: &[SegmentIdentity], fm: &FeatureMap) -> usize {
    segments.len() + fm.relations.len() + fm.lines.len() + fm.corridors.len()
}

/// The records of [`encode`], one at a time, in the same order: a sender
/// writes them straight into its outgoing (shared-memory) batches.
pub fn encode_each<E>(
    segments: &[SegmentIdentity],
    fm: &FeatureMap,
    mut out: impl FnMut(FeatureRecord) -> Result<(), E>,
) -> Result<(), E> {
    for (s, f) in segments.iter().zip(&fm.segments) {
        out(SegmentRecord {
            identity: *s,
            line: f.line.map(|l| l as u64),
            length: f.length,
            orientation: f.orientation,
            depth: f.depth,
            angle_to_line: f.angle_to_line,
            angle_to_corridor: f.angle_to_corridor,
            single_aligned: f.single_aligned,
            sharp_turn: f.sharp_turn,
            neighbours: f.neighbours,
            line_position: f.line_position,
            run_length: f.run_length,
        }
        .into())?;
    }
    for r in &fm.relations {
        out(RelationRecord {
            a: segments[r.a].id,
            b: segments[r.b].id,
            kind: RelationKind::ALL.iter().position(|k| *k == r.kind).unwrap() as u32,
        }
        .into())?;
    }
    for (i, l) in fm.lines.iter().enumerate() {
        out(LineRecord {
            id: i as u64,
            centroid: [l.centroid.x, l.centroid.y],
            direction: [l.direction.x, l.direction.y],
            length: l.length,
            aligned_length: l.aligned_length,
            corridor: l.corridor.map(|c| c as u64),
            corridor_side: l.corridor_side,
        }
        .into())?;
    }
    for (i, c) in fm.corridors.iter().enumerate() {
        out(CorridorRecord {
            id: i as u64,
            lines: [c.lines[0] as u64, c.lines[1] as u64],
            direction: [c.direction.x, c.direction.y],
            width: c.width,
            overlap: c.overlap,
        }
        .into())?;
    }
    Ok(())
}

/// A feature map decoded from records: local indices, with the ids they stand for.
#[derive(Debug, Clone)]
pub struct Decoded {
    pub segments: Vec<SegmentIdentity>,
    pub features: FeatureMap,
}

impl Decoded {
    /// The segments' geometry, in the same order: what the classifier is
    /// given with the features (their ground truth stays here).
    pub fn geometry(&self) -> Vec<Segment> {
        self.segments
            .iter()
            .map(|s| crate::convert::segment_from_geom(&s.ends))
            .collect()
    }
}

/// Where each segment id is in a list of segments (the last place, if an
/// id repeats). A whole map's ids are dense (0..n): a table indexed by id
/// then answers the relations' millions of lookups from memory read in
/// order; sparse ids (a partition's, or a map's own) use a hash map.
pub enum SegmentIndex {
    Dense { first: u64, at: Vec<u32> },
    Sparse(HashMap<u64, usize>),
}

impl SegmentIndex {
    pub(crate) fn new(ids: impl ExactSizeIterator<Item = u64> + Clone) -> Self {
        let n = ids.len() as u64;
        let (lo, hi) = ids
            .clone()
            .fold((u64::MAX, 0), |(lo, hi), id| (lo.min(id), hi.max(id)));
        if n > 0 && hi - lo < 4 * n && n < u32::MAX as u64 {
            let mut at = vec![u32::MAX; (hi - lo + 1) as usize];
            for (i, id) in ids.enumerate() {
                at[(id - lo) as usize] = i as u32;
            }
            SegmentIndex::Dense { first: lo, at }
        } else {
            SegmentIndex::Sparse(ids.enumerate().map(|(i, id)| (id, i)).collect())
        }
    }

    #[inline]
    pub(crate) fn get(&self, id: u64) -> Option<usize> {
        match self {
            SegmentIndex::Dense { first, at } => {
                let k = usize::try_from(id.checked_sub(*first)?).ok()?;
                let i = *at.get(k)?;
                (i != u32::MAX).then_some(i as usize)
            }
            SegmentIndex::Sparse(m) => m.get(&id).copied(),
        }
    }
}

/// Decode records (a whole map, or one partition's core and halo). Relations
/// whose ends are not both present, and lines/corridors nobody refers to, are
/// left out; indices are renumbered densely in record order.
pub fn decode(records: &[FeatureRecord]) -> Decoded {
    let mut segments = Vec::new();
    let mut feats = Vec::new();
    let mut line_records: HashMap<u64, LineRecord> = HashMap::default();
    let mut corridor_records: HashMap<u64, CorridorRecord> = HashMap::default();
    let mut relation_records = Vec::new();
    for r in records {
        match r.typed() {
            Record::Segment(r) => {
                segments.push(r.identity);
                feats.push((
                    r.line,
                    SegmentFeatures {
                        length: r.length,
                        orientation: r.orientation,
                        line: None,
                        line_position: r.line_position,
                        depth: r.depth,
                        angle_to_line: r.angle_to_line,
                        angle_to_corridor: r.angle_to_corridor,
                        single_aligned: r.single_aligned,
                        sharp_turn: r.sharp_turn,
                        neighbours: r.neighbours,
                        run_length: r.run_length,
                    },
                ));
            }
            Record::Relation(r) => relation_records.push(r),
            Record::Line(r) => {
                line_records.insert(r.id, r);
            }
            Record::Corridor(r) => {
                corridor_records.insert(r.id, r);
            }
            Record::Unknown(_) => {}
        }
    }
    let seg_index = SegmentIndex::new(segments.iter().map(|s| s.id));
    let mut relations = Vec::new();
    for r in &relation_records {
        if let (Some(a), Some(b), Some(&kind)) = (
            seg_index.get(r.a),
            seg_index.get(r.b),
            RelationKind::ALL.get(r.kind as usize),
        ) {
            relations.push(Relation { a, b, kind });
        }
    }
    // Lines in first-use order, members ordered by their position along the line.
    let mut line_local: HashMap<u64, usize> = HashMap::default();
    let mut lines: Vec<WallLine> = Vec::new();
    let mut line_ids: Vec<u64> = Vec::new();
    let mut members: Vec<Vec<(usize, usize)>> = Vec::new();
    let mut seg_feats = Vec::with_capacity(feats.len());
    for (i, (line_id, mut f)) in feats.into_iter().enumerate() {
        if let Some(line_id) = line_id {
            if let Some(rec) = line_records.get(&line_id) {
                let li = *line_local.entry(line_id).or_insert_with(|| {
                    line_ids.push(line_id);
                    members.push(Vec::new());
                    lines.push(WallLine {
                        members: Vec::new(),
                        start: 0,
                        end: 0,
                        direction: Vector2::new(rec.direction[0], rec.direction[1]),
                        centroid: Point2::new(rec.centroid[0], rec.centroid[1]),
                        length: rec.length,
                        aligned_length: rec.aligned_length,
                        corridor: rec.corridor.map(|c| c as usize),
                        corridor_side: rec.corridor_side,
                    });
                    lines.len() - 1
                });
                f.line = Some(li);
                members[li].push((f.line_position.unwrap_or(usize::MAX), i));
            }
        }
        seg_feats.push(f);
    }
    for (li, mut m) in members.into_iter().enumerate() {
        m.sort();
        let l = &mut lines[li];
        l.members = m.iter().map(|&(_, i)| i).collect();
        l.start = *l.members.first().unwrap_or(&0);
        l.end = *l.members.last().unwrap_or(&0);
        // Positions are renumbered within what this decoder sees.
        for (pos, &(_, i)) in m.iter().enumerate() {
            seg_feats[i].line_position = Some(pos);
        }
    }
    // Corridors whose two lines are both present.
    let mut corridors = Vec::new();
    let mut corridor_local: HashMap<u64, usize> = HashMap::default();
    let mut ids: Vec<(&u64, &CorridorRecord)> = corridor_records.iter().collect();
    ids.sort_by_key(|(id, _)| **id);
    for (id, rec) in ids {
        let [l0, l1] = rec.lines;
        if let (Some(&a), Some(&b)) = (line_local.get(&l0), line_local.get(&l1)) {
            corridor_local.insert(*id, corridors.len());
            corridors.push(Corridor {
                lines: [a, b],
                direction: Vector2::new(rec.direction[0], rec.direction[1]),
                width: rec.width,
                overlap: rec.overlap,
            });
        }
    }
    for l in &mut lines {
        l.corridor = l
            .corridor
            .and_then(|c| corridor_local.get(&(c as u64)).copied());
    }
    let _ = line_ids;
    Decoded {
        segments,
        features: FeatureMap {
            segments: seg_feats,
            relations,
            lines,
            corridors,
        },
    }
}

/// The outline of a whole map's records: what a partition plan needs
/// ([`partition::MapOutline`]), read without decoding every feature. Its
/// plan is the plan of [`decode`]'s map: the same segments, relations,
/// wall lines and corridors, in the same order where the plan depends on
/// it (the corridors).
pub fn outline(records: &[FeatureRecord]) -> partition::MapOutline {
    let mut ids = Vec::new();
    let mut midpoints = Vec::new();
    let mut on_line: Vec<Option<u64>> = Vec::new();
    let mut relation_ends = Vec::new();
    let mut line_ids: rustc_hash::FxHashSet<u64> = Default::default();
    let mut corridor_records = Vec::new();
    for r in records {
        match r.typed() {
            Record::Segment(r) => {
                ids.push(r.identity.id);
                midpoints.push(crate::convert::segment_from_geom(&r.identity.ends).midpoint());
                on_line.push(r.line);
            }
            Record::Relation(r) if (r.kind as usize) < RelationKind::ALL.len() => {
                relation_ends.push((r.a, r.b));
            }
            Record::Line(r) => {
                line_ids.insert(r.id);
            }
            Record::Corridor(r) => corridor_records.push(r),
            _ => {}
        }
    }
    let seg_index = SegmentIndex::new(ids.iter().copied());
    let relations = relation_ends
        .iter()
        .filter_map(|&(a, b)| Some((seg_index.get(a)?, seg_index.get(b)?)))
        .collect();
    let mut line_local: HashMap<u64, usize> = HashMap::default();
    let mut line_members: Vec<Vec<usize>> = Vec::new();
    for (i, line) in on_line.iter().enumerate() {
        if let Some(id) = line.filter(|id| line_ids.contains(id)) {
            let li = *line_local.entry(id).or_insert_with(|| {
                line_members.push(Vec::new());
                line_members.len() - 1
            });
            line_members[li].push(i);
        }
    }
    corridor_records.sort_by_key(|c| c.id);
    let corridors = corridor_records
        .iter()
        .filter_map(|c| {
            let [l0, l1] = c.lines;
            let lines = [*line_local.get(&l0)?, *line_local.get(&l1)?];
            Some((lines, Vector2::new(c.direction[0], c.direction[1])))
        })
        .collect();
    partition::MapOutline {
        midpoints,
        relations,
        line_members,
        corridors,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_feature_map_survives_the_wire() {
        // Two facing walls with a recessed door: enough for lines, relations and a corridor.
        let mut segs = Vec::new();
        for k in 0..6 {
            let x = k as f64 * 2.0;
            segs.push(Segment::from_coords(x, 0.0, x + 1.8, 0.0));
            segs.push(Segment::from_coords(x, 2.0, x + 1.8, 2.0));
        }
        segs.push(Segment::from_coords(12.0, -0.1, 12.9, -0.1));
        let fm = features::build_features(&segs, &features::FeatureParams::default());
        let identities: Vec<SegmentIdentity> = segs
            .iter()
            .enumerate()
            .map(|(i, s)| SegmentIdentity {
                id: 100 + i as u64,
                revision: 0,
                truth: 1,
                core: true,
                seen_from_left: i % 2 == 0,
                ends: crate::convert::geom_of(s),
            })
            .collect();
        let mut recs = Vec::new();
        encode(&identities, &fm, &mut recs);
        let d = decode(&recs);
        assert_eq!(d.segments, identities);
        assert_eq!(d.geometry(), segs);
        assert_eq!(d.features.relations, fm.relations);
        assert_eq!(d.features.lines.len(), fm.lines.len());
        for (a, b) in d.features.lines.iter().zip(&fm.lines) {
            assert_eq!(a.members, b.members);
        }
        assert_eq!(d.features.segments, fm.segments);
        assert_eq!(d.features.corridors.len(), fm.corridors.len());
    }

    /// The outline plans what the decoded map plans, on a map of several
    /// corridors, with rooms between them and cores cut small.
    #[test]
    fn the_outline_of_the_records_plans_what_the_decoded_map_plans() {
        let mut map = Vec::new();
        for c in 0..5 {
            let y = 8.0 * c as f64;
            for k in 0..12 {
                let x = k as f64 * 2.0;
                map.push(Segment::from_coords(x, y, x + 1.8, y));
                map.push(Segment::from_coords(x, y + 2.0, x + 1.8, y + 2.0));
            }
            // A room beyond the corridor: a few walls at angles.
            for k in 0..4 {
                let x = 3.0 + 5.0 * k as f64;
                map.push(Segment::from_coords(x, y + 3.0, x + 0.7, y + 4.5));
                map.push(Segment::from_coords(x + 0.7, y + 4.5, x + 1.9, y + 4.6));
            }
        }
        let (fm, recs) = segment_map_records(&map);
        assert!(fm.corridors.len() >= 5, "{} corridors", fm.corridors.len());
        let d = decode(&recs);
        for max_segments in [6, 300] {
            let params = partition::PartitionParams {
                max_segments,
                ..Default::default()
            };
            let from_records = partition::plan_outline(&outline(&recs), &params);
            let decoded = partition::plan_partitions(&d.features, &d.geometry(), &params);
            assert!(
                from_records.partitions.len() > 2,
                "a map of several partitions"
            );
            assert_eq!(from_records, decoded);
            assert_eq!(decoded, partition::plan_partitions(&fm, &map, &params));
        }
    }

    /// Dense and sparse ids answer the same: the last place of a repeated
    /// id, nothing for an id that is absent (below, inside or above the range).
    #[test]
    fn segment_index_finds_every_id_dense_or_sparse() {
        let dense: Vec<u64> = vec![10, 11, 13, 12, 11, 14];
        let sparse: Vec<u64> = vec![7, 1 << 40, 3, 1 << 40, u64::MAX - 1];
        for ids in [dense, sparse] {
            let index = SegmentIndex::new(ids.iter().copied());
            let mut want: HashMap<u64, usize> = HashMap::default();
            for (i, &id) in ids.iter().enumerate() {
                want.insert(id, i);
            }
            let probes = ids.iter().copied().chain([0, 9, 15, 5, 1 << 39, u64::MAX]);
            for id in probes {
                assert_eq!(index.get(id), want.get(&id).copied(), "id {id} of {ids:?}");
            }
        }
        assert!(matches!(
            SegmentIndex::new([10u64, 11, 13].into_iter()),
            SegmentIndex::Dense { .. }
        ));
        assert!(matches!(
            SegmentIndex::new([3u64, 1 << 40].into_iter()),
            SegmentIndex::Sparse(_)
        ));
        assert_eq!(SegmentIndex::new(std::iter::empty::<u64>()).get(0), None);
    }
}
