//! Corridor partitions of a segment map ([`CorridorPartition`]), so that MAP
//! workers can classify a large map in parallel. A corridor partition is a
//! unit of work: a piece of the map. It has nothing to do with a CRALC
//! `partition` statement (disjoint, exhaustive concepts such as
//! `partition SegType : Segment = {Door, Wall, Other}`).
//!
//! A corridor partition's **core** is a set of segments it answers for:
//! every segment is in exactly one core. Its **halo** is the segments just
//! outside — one relation hop from the core — given to the worker as
//! context, so a segment at a boundary is classified with its neighbours on
//! both sides.
//!
//! Cores follow the structure of the building: the segments of the two wall
//! lines of a corridor (and those lying between them) form one group; rooms
//! and leftovers form groups by connectivity of the relation graph. A group
//! longer than `max_segments` is cut into chunks along its direction, each
//! cut placed where the fewest relations cross it near the ideal position.
//! Everything is deterministic: same map, same partitions.

use features::FeatureMap;
use geometry::{Point2, Segment, Vector2};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartitionParams {
    /// Largest core (segments).
    pub max_segments: usize,
    /// How far, as a share of `max_segments`, a cut may move from its ideal
    /// place to find a thinner spot of the relation graph.
    pub cut_window: f64,
}

impl Default for PartitionParams {
    fn default() -> Self {
        PartitionParams {
            max_segments: 300,
            cut_window: 0.25,
        }
    }
}

/// One corridor partition of a plan: a piece of the map one map worker
/// classifies alone (its core, with its halo as context).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CorridorPartition {
    /// Its place in the plan (ordered by the smallest segment of each core).
    pub id: usize,
    /// Indices into the segment slice, ascending.
    pub core: Vec<usize>,
    /// Indices of the context segments, ascending, disjoint from `core`.
    pub halo: Vec<usize>,
    /// What the corridor partition is made of.
    pub kind: PartitionKind,
}

/// What a [`CorridorPartition`] is made of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PartitionKind {
    /// (A chunk of) a corridor: its two wall lines and what lies between.
    Corridor,
    /// (A chunk of) a connected group of segments outside corridors (rooms, leftovers).
    Region,
}

/// The corridor partitions of one map: every segment in exactly one core.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PartitionPlan {
    pub partitions: Vec<CorridorPartition>,
}

impl PartitionPlan {
    /// Which corridor partition's core holds each segment.
    pub fn owner(&self, segments: usize) -> Vec<usize> {
        let mut owner = vec![usize::MAX; segments];
        for p in &self.partitions {
            for &i in &p.core {
                owner[i] = p.id;
            }
        }
        owner
    }

    /// Relations whose two ends lie in different cores (what the halo must cover).
    pub fn cut_relations(&self, features: &FeatureMap, segments: usize) -> usize {
        let owner = self.owner(segments);
        features
            .relations
            .iter()
            .filter(|r| owner[r.a] != owner[r.b])
            .count()
    }
}

/// What a plan needs of a map, and no more: where each segment is, which
/// segments are related, which wall line each lies on, and the corridors
/// between lines. The partitioner builds it from the feature records
/// without decoding the whole feature map.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MapOutline {
    /// Each segment's midpoint.
    pub midpoints: Vec<Point2<f64>>,
    /// Related segments, by index (either order, repeats allowed).
    pub relations: Vec<(usize, usize)>,
    /// The members of each wall line, by segment index.
    pub line_members: Vec<Vec<usize>>,
    /// Each corridor: its two wall lines (indices into `line_members`)
    /// and its direction, in the feature map's corridor order.
    pub corridors: Vec<([usize; 2], Vector2<f64>)>,
}

impl MapOutline {
    /// The outline of a decoded feature map.
    pub fn of(features: &FeatureMap, segments: &[Segment]) -> MapOutline {
        MapOutline {
            midpoints: segments.iter().map(Segment::midpoint).collect(),
            relations: features.relations.iter().map(|r| (r.a, r.b)).collect(),
            line_members: features.lines.iter().map(|l| l.members.clone()).collect(),
            corridors: features
                .corridors
                .iter()
                .map(|c| (c.lines, c.direction))
                .collect(),
        }
    }
}

/// Plan the corridor partitions of a map.
pub fn plan_partitions(
    features: &FeatureMap,
    segments: &[Segment],
    params: &PartitionParams,
) -> PartitionPlan {
    plan_outline(&MapOutline::of(features, segments), params)
}

/// Plan the corridor partitions of a map's outline.
pub fn plan_outline(outline: &MapOutline, params: &PartitionParams) -> PartitionPlan {
    let midpoints = &outline.midpoints;
    let n = midpoints.len();
    let max = params.max_segments.max(1);
    let adjacency = adjacency(&outline.relations, n);
    // 1. Corridor groups: segments on a line that bounds a corridor.
    let mut group: Vec<Option<usize>> = vec![None; n];
    let mut groups: Vec<(PartitionKind, Vec<usize>, Vector2<f64>)> = Vec::new();
    for (lines, direction) in &outline.corridors {
        let mut members = Vec::new();
        for &l in lines {
            if let Some(line) = outline.line_members.get(l) {
                for &m in line {
                    if m < n && group[m].is_none() {
                        group[m] = Some(groups.len());
                        members.push(m);
                    }
                }
            }
        }
        if !members.is_empty() {
            groups.push((PartitionKind::Corridor, members, *direction));
        }
    }
    // 2. The rest: connected components of the relation graph among unassigned segments.
    for start in 0..n {
        if group[start].is_some() {
            continue;
        }
        let g = groups.len();
        let mut members = vec![start];
        group[start] = Some(g);
        let mut k = 0;
        while k < members.len() {
            let s = members[k];
            k += 1;
            for &t in &adjacency[s] {
                if group[t].is_none() {
                    group[t] = Some(g);
                    members.push(t);
                }
            }
        }
        let dir = principal_direction(midpoints, &members);
        groups.push((PartitionKind::Region, members, dir));
    }
    // 3. Cut long groups along their direction where the graph is thinnest.
    let mut partitions = Vec::new();
    for (kind, mut members, dir) in groups {
        let key = |i: usize| -> f64 { midpoints[i].coords.dot(&dir) };
        members.sort_by(|&a, &b| key(a).total_cmp(&key(b)).then(a.cmp(&b)));
        for chunk in cut(&members, &adjacency, max, params.cut_window) {
            let mut core = chunk.to_vec();
            core.sort_unstable();
            partitions.push(CorridorPartition {
                id: 0,
                core,
                halo: Vec::new(),
                kind,
            });
        }
    }
    // Stable ids: by the smallest segment index of each core.
    partitions.sort_by_key(|p| p.core[0]);
    let mut owner = vec![usize::MAX; n];
    for (id, p) in partitions.iter_mut().enumerate() {
        p.id = id;
        for &i in &p.core {
            owner[i] = id;
        }
    }
    for p in &mut partitions {
        let mut halo: Vec<usize> = p
            .core
            .iter()
            .flat_map(|&i| adjacency[i].iter().copied())
            .filter(|&t| owner[t] != p.id)
            .collect();
        halo.sort_unstable();
        halo.dedup();
        p.halo = halo;
    }
    PartitionPlan { partitions }
}

fn adjacency(relations: &[(usize, usize)], n: usize) -> Vec<Vec<usize>> {
    let mut adj = vec![Vec::new(); n];
    for &(a, b) in relations {
        if a < n && b < n && a != b {
            adj[a].push(b);
            adj[b].push(a);
        }
    }
    for a in &mut adj {
        a.sort_unstable();
        a.dedup();
    }
    adj
}

fn principal_direction(midpoints: &[Point2<f64>], members: &[usize]) -> Vector2<f64> {
    let pts: Vec<Point2<f64>> = members.iter().map(|&i| midpoints[i]).collect();
    if pts.len() < 2 {
        return Vector2::new(1.0, 0.0);
    }
    let c = pts.iter().fold(Vector2::zeros(), |s, p| s + p.coords) / pts.len() as f64;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in &pts {
        let d = p.coords - c;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let dir = Vector2::new(theta.cos(), theta.sin());
    // The fit's sign follows the map's axes; the group's first segment (by
    // index: the order segments came in) behind its centre does not, so a
    // group is cut from the same end in any frame.
    let first = members.iter().copied().min().unwrap_or(members[0]);
    if (midpoints[first].coords - c).dot(&dir) > 0.0 {
        -dir
    } else {
        dir
    }
}

/// Split an ordered list into chunks of at most `max`, each cut at the
/// position (within the window around the ideal one) crossed by the fewest
/// relations.
fn cut<'a>(
    ordered: &'a [usize],
    adjacency: &[Vec<usize>],
    max: usize,
    window: f64,
) -> Vec<&'a [usize]> {
    let n = ordered.len();
    if n <= max {
        return vec![ordered];
    }
    // crossing[k] = relations between ordered[..k] and ordered[k..].
    let mut pos = std::collections::HashMap::with_capacity(n);
    for (k, &s) in ordered.iter().enumerate() {
        pos.insert(s, k);
    }
    let mut delta = vec![0i64; n + 1];
    for (k, &s) in ordered.iter().enumerate() {
        for t in &adjacency[s] {
            if let Some(&j) = pos.get(t) {
                if j > k {
                    delta[k + 1] += 1;
                    delta[j + 1] -= 1;
                }
            }
        }
    }
    let mut crossing = vec![0i64; n + 1];
    let mut run = 0;
    for k in 0..=n {
        run += delta[k];
        crossing[k] = run;
    }
    let chunks = n.div_ceil(max);
    let ideal = n as f64 / chunks as f64;
    let slack = ((max as f64 * window) as usize).max(1);
    let mut out = Vec::new();
    let mut start = 0;
    for c in 1..chunks {
        let target = (ideal * c as f64).round() as usize;
        let lo = target.saturating_sub(slack).max(start + 1);
        let hi = (target + slack).min(start + max).min(n - 1);
        let best = if lo > hi {
            (start + max).min(n - 1)
        } else {
            (lo..=hi)
                .min_by_key(|&k| (crossing[k], k.abs_diff(target)))
                .unwrap()
        };
        out.push(&ordered[start..best]);
        start = best;
    }
    // The last chunk may still exceed max if cuts moved early: split plainly then.
    let rest = &ordered[start..];
    for piece in rest.chunks(max) {
        out.push(piece);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use features::{build_features, FeatureParams};

    /// A long corridor: two walls of `n` segments each, doors between.
    fn corridor(n: usize) -> Vec<Segment> {
        let mut s = Vec::new();
        for k in 0..n {
            let x = k as f64 * 1.0;
            s.push(Segment::from_coords(x, 0.0, x + 0.8, 0.0));
            s.push(Segment::from_coords(x, 2.0, x + 0.8, 2.0));
        }
        s
    }

    #[test]
    fn every_segment_in_exactly_one_core_and_halos_are_outside() {
        let segs = corridor(400);
        let fm = build_features(&segs, &FeatureParams::default());
        let plan = plan_partitions(
            &fm,
            &segs,
            &PartitionParams {
                max_segments: 150,
                ..Default::default()
            },
        );
        let mut seen = vec![0; segs.len()];
        for p in &plan.partitions {
            assert!(p.core.len() <= 150, "core of {} segments", p.core.len());
            for &i in &p.core {
                seen[i] += 1;
            }
            for h in &p.halo {
                assert!(p.core.binary_search(h).is_err());
            }
        }
        assert!(seen.iter().all(|&c| c == 1));
        assert!(plan.partitions.len() >= 6);
        // Every relation cut by a partition boundary is covered by a halo.
        let owner = plan.owner(segs.len());
        for r in &fm.relations {
            if owner[r.a] != owner[r.b] {
                let pa = &plan.partitions[owner[r.a]];
                assert!(pa.halo.binary_search(&r.b).is_ok());
            }
        }
    }

    #[test]
    fn plans_are_deterministic_and_small_maps_stay_whole() {
        let segs = corridor(20);
        let fm = build_features(&segs, &FeatureParams::default());
        let a = plan_partitions(&fm, &segs, &PartitionParams::default());
        let b = plan_partitions(&fm, &segs, &PartitionParams::default());
        assert_eq!(a, b);
        assert_eq!(
            a.partitions.iter().map(|p| p.core.len()).sum::<usize>(),
            segs.len()
        );
    }

    #[test]
    fn a_map_turned_in_its_frame_gets_the_same_plan() {
        // A long room of scattered clutter (regions longer than a core, cut
        // along their fit) and a corridor, turned by angles that flip the
        // fit's sign.
        let mut segs = corridor(200);
        for k in 0..400 {
            let x = (k % 200) as f64 * 0.5;
            let y = 4.0 + (k / 200) as f64 * 0.3 + 0.05 * ((k * 7) % 5) as f64;
            segs.push(Segment::from_coords(x, y, x + 0.2, y + 0.1));
        }
        let params = PartitionParams {
            max_segments: 70,
            ..Default::default()
        };
        let plan_of = |segs: &[Segment]| {
            let fm = build_features(segs, &FeatureParams::default());
            plan_partitions(&fm, segs, &params)
        };
        let cores = |p: &PartitionPlan| {
            p.partitions
                .iter()
                .map(|c| c.core.clone())
                .collect::<Vec<_>>()
        };
        let before = plan_of(&segs);
        assert!(before.partitions.len() >= 6);
        for degrees in [90.0f64, 137.0, 180.0, -91.0] {
            let r = geometry::Isometry2::rotation(degrees.to_radians());
            let turned: Vec<Segment> = segs
                .iter()
                .map(|s| Segment::new(r * s.a, r * s.b))
                .collect();
            assert_eq!(
                cores(&plan_of(&turned)),
                cores(&before),
                "turned {degrees}°"
            );
        }
    }

    #[test]
    fn cuts_prefer_thin_places() {
        // A chain with a single weak link in the middle of the window.
        let ordered: Vec<usize> = (0..10).collect();
        let mut adj = vec![Vec::new(); 10];
        let mut link = |a: usize, b: usize| {
            adj[a].push(b);
            adj[b].push(a);
        };
        for i in 0..9 {
            link(i, i + 1);
        }
        link(3, 5);
        link(2, 4);
        let chunks = cut(&ordered, &adj, 6, 0.5);
        assert_eq!(chunks.len(), 2);
        assert!(chunks.iter().all(|c| c.len() <= 6));
        assert_eq!(
            chunks[0].len(),
            6,
            "cut after 5, where one relation crosses"
        );
    }
}
