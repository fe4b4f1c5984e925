use super::*;
use crate::synthetic::{corridor_grid, SyntheticKind};

#[test]
fn a_corridor_has_two_lines_facing_each_other() {
    let m = corridor_grid(120, 7);
    let fm = build_features(&m.segments, &FeatureParams::default());
    assert_eq!(fm.segments.len(), m.segments.len());
    // Every wall is in a line, and one line holds the walls of one side only.
    let mut side_of_line: HashMap<usize, (u32, u8)> = HashMap::new();
    for (i, f) in fm.segments.iter().enumerate() {
        let l = f
            .line
            .unwrap_or_else(|| panic!("segment {i} ({:?}) has no line", m.kinds[i]));
        let key = (m.corridor[i], m.side[i]);
        assert_eq!(
            *side_of_line.entry(l).or_insert(key),
            key,
            "line {l} mixes sides"
        );
    }
    assert_eq!(fm.lines.len(), side_of_line.len());
    let corridors: HashSet<u32> = m.corridor.iter().copied().collect();
    assert_eq!(fm.corridors.len(), corridors.len());
    for c in &fm.corridors {
        assert!((c.width - 2.0).abs() < 0.1, "width {}", c.width);
        let (a, b) = (side_of_line[&c.lines[0]], side_of_line[&c.lines[1]]);
        assert_eq!(a.0, b.0);
        assert_ne!(a.1, b.1);
    }
}

#[test]
fn recessed_doors_are_deeper_and_frames_are_sharp_turns() {
    let m = corridor_grid(120, 3);
    let fm = build_features(&m.segments, &FeatureParams::default());
    let mut checked = 0;
    for (i, f) in fm.segments.iter().enumerate() {
        // Depth signs need the corridor (the last one may be cut short).
        if fm.lines[f.line.unwrap()].corridor.is_none() {
            continue;
        }
        checked += 1;
        let depth = f.depth.unwrap();
        match m.kinds[i] {
            SyntheticKind::Door => assert!((depth - 0.15).abs() < 0.05, "door {i} depth {depth}"),
            SyntheticKind::Wall => {
                assert!(depth.abs() < 0.05, "wall {i} depth {depth}");
                assert!(f.single_aligned);
            }
            SyntheticKind::Frame => {
                assert!(f.sharp_turn, "frame {i}");
                assert!(f.angle_to_corridor.unwrap() > 1.4);
                assert!(f.angle_to_line.unwrap() > 1.4);
            }
            SyntheticKind::Clutter => assert!(depth < -0.1, "clutter {i} depth {depth}"),
        }
    }
    assert!(checked > 60, "{checked}");
}

#[test]
fn consecutive_follows_each_side_in_order_and_relations_are_near() {
    let m = corridor_grid(200, 11);
    let p = FeatureParams::default();
    let fm = build_features(&m.segments, &p);
    for line in &fm.lines {
        assert_eq!(line.start, line.members[0]);
        assert_eq!(line.end, *line.members.last().unwrap());
    }
    let consecutive = fm.count(RelationKind::Consecutive);
    assert_eq!(consecutive, m.segments.len() - fm.lines.len());
    for r in &fm.relations {
        let d = segment_distance(&m.segments[r.a], &m.segments[r.b]);
        match r.kind {
            RelationKind::Neighbours => assert!(
                m.segments[r.a].endpoint_distance(&m.segments[r.b]) <= p.neighbour_max_distance
            ),
            RelationKind::Aligned => assert!(d <= p.aligned_max_gap),
            RelationKind::Consecutive => {
                let (pa, pb) = (
                    fm.segments[r.a].line_position.unwrap(),
                    fm.segments[r.b].line_position.unwrap(),
                );
                assert_eq!(pa + 1, pb);
            }
            RelationKind::NextAligned | RelationKind::PreviousAligned => {
                assert_eq!(fm.segments[r.a].line, fm.segments[r.b].line);
            }
        }
    }
    // Door frames touch their door and wall.
    for (i, k) in m.kinds.iter().enumerate() {
        if *k == SyntheticKind::Frame {
            assert!(fm.segments[i].neighbours >= 1);
        }
    }
}

#[test]
fn deterministic_and_independent_of_far_segments() {
    let m = corridor_grid(300, 5);
    let p = FeatureParams::default();
    let a = build_features(&m.segments, &p);
    let b = build_features(&m.segments, &p);
    assert_eq!(a, b);
    // Relations of the first corridor do not change when the rest is dropped.
    let first: Vec<Segment> = m
        .segments
        .iter()
        .zip(&m.corridor)
        .filter(|(_, &c)| c == 0)
        .map(|(s, _)| *s)
        .collect();
    let c = build_features(&first, &p);
    let mut keep: Vec<Relation> = a
        .relations
        .iter()
        .filter(|r| r.a < first.len() && r.b < first.len())
        .copied()
        .collect();
    let mut only: Vec<Relation> = c.relations.clone();
    keep.sort_by_key(|r| (r.kind, r.a, r.b));
    only.sort_by_key(|r| (r.kind, r.a, r.b));
    assert_eq!(keep, only);
}

#[test]
fn degenerate_input_never_panics() {
    let p = FeatureParams::default();
    assert!(build_features(&[], &p).relations.is_empty());
    let segs = [
        Segment::from_coords(f64::NAN, 0.0, 1.0, 0.0),
        Segment::from_coords(1.0, 1.0, 1.0, 1.0),
        Segment::from_coords(0.0, 0.0, 2.0, 0.0),
        Segment::from_coords(f64::INFINITY, 0.0, 1.0, 0.0),
        Segment::from_coords(1e300, 1e300, -1e300, -1e300),
    ];
    let fm = build_features(&segs, &p);
    assert_eq!(fm.segments.len(), segs.len());
    assert!(fm.relations.iter().all(|r| r.a >= 2 && r.b >= 2));
    let weird = FeatureParams {
        aligned_max_gap: -1.0,
        neighbour_max_distance: f64::NAN,
        line_assign_radius: 0.0,
        ..p
    };
    build_features(&segs, &weird);
}

#[test]
fn groups_keep_overlapping_corridors_apart() {
    // Two walls on the same line but in different groups are not aligned.
    let segs = [
        Segment::from_coords(0.0, 0.0, 2.0, 0.0),
        Segment::from_coords(2.1, 0.0, 4.0, 0.0),
    ];
    let p = FeatureParams::default();
    assert_eq!(build_features(&segs, &p).count(RelationKind::Aligned), 1);
    let fm = build_features_grouped(&segs, Some(&[0, 1]), &p);
    assert_eq!(fm.count(RelationKind::Aligned), 0);
    assert_eq!(fm.count(RelationKind::Neighbours), 0);
}

/// A wall cut into touching collinear pieces is measured whole by
/// `run_length`; a door recessed 10 cm behind it, or a wall 20 cm away
/// along the line, is not part of the run.
#[test]
fn run_length_measures_a_cut_wall_whole() {
    let segs = vec![
        Segment::from_coords(0.0, 0.0, 1.2, 0.0),
        Segment::from_coords(1.2, 0.0, 2.0, 0.005),
        Segment::from_coords(2.02, 0.005, 3.0, 0.0),
        // door, recessed
        Segment::from_coords(3.1, -0.1, 4.0, -0.1),
        // next wall, 20 cm gap
        Segment::from_coords(4.2, 0.0, 6.0, 0.0),
    ];
    let fm = build_features(&segs, &FeatureParams::default());
    let run: Vec<f64> = fm.segments.iter().map(|f| f.run_length).collect();
    let whole = segs[0].length() + segs[1].length() + segs[2].length();
    for r in &run[..3] {
        assert!((r - whole).abs() < 1e-9, "{run:?}");
    }
    assert!((run[3] - segs[3].length()).abs() < 1e-12, "{run:?}");
    assert!((run[4] - segs[4].length()).abs() < 1e-12, "{run:?}");
    assert!(continues(&segs[0], &segs[1]) && !continues(&segs[2], &segs[3]));
    assert_eq!(runs_of(&segs, None), vec![0, 0, 0, 3, 4]);
    // Pieces of different groups never join.
    assert_eq!(runs_of(&segs, Some(&[1, 1, 2, 2, 2])), vec![0, 0, 2, 3, 4]);
}
