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

/// One wall of a hall (nothing faces it within `corridor_max_width`) with a
/// door recessed 15 cm and clutter 30 cm in front, built at `y0` and seen
/// from below (`flip`: mirrored, seen from above).
fn hall_wall(flip: bool) -> Vec<Segment> {
    let f = |x: f64, y: f64| if flip { (x, -y) } else { (x, y) };
    let seg = |x1, y1, x2, y2| {
        let (a, b) = (f(x1, y1), f(x2, y2));
        Segment::from_coords(a.0, a.1, b.0, b.1)
    };
    vec![
        seg(0.0, 0.0, 4.0, 0.0),
        seg(4.0, 0.0, 4.0, 0.15),
        seg(4.0, 0.15, 4.9, 0.15), // the door, behind the wall line
        seg(4.9, 0.15, 4.9, 0.0),
        seg(4.9, 0.0, 9.0, 0.0),
        seg(9.0, 0.0, 13.0, 0.0),
        seg(6.0, -0.3, 6.6, -0.3), // clutter in front
    ]
}

/// Each segment turned so the viewpoint `v` lies on its left, as the segmenter emits it.
fn seen_from(segs: &[Segment], v: Point2<f64>) -> Vec<Segment> {
    segs.iter()
        .map(|s| {
            let d = s.b - s.a;
            if Vector2::new(-d.y, d.x).dot(&(v - s.a)) >= 0.0 {
                *s
            } else {
                Segment::new(s.b, s.a)
            }
        })
        .collect()
}

#[test]
fn without_a_corridor_depth_is_measured_away_from_the_side_the_wall_was_seen_from() {
    let p = FeatureParams::default();
    for flip in [false, true] {
        let view = Point2::new(6.0, if flip { 2.0 } else { -2.0 });
        let segs = seen_from(&hall_wall(flip), view);
        let seen = vec![true; segs.len()];
        let fm = build_features_seen(&segs, None, &seen, &p);
        assert!(fm.corridors.is_empty());
        let door = fm.segments[2].depth.unwrap();
        let clutter = fm.segments[6].depth.unwrap();
        assert!((door - 0.15).abs() < 0.03, "flip {flip}: door depth {door}");
        assert!(
            (clutter + 0.3).abs() < 0.05,
            "flip {flip}: clutter depth {clutter}"
        );
        // Drawn in one direction whatever the side (as a map file may be)
        // and without the view, one of the two mirror images reads the door
        // as a protrusion: that is what the view is for.
        let blind = build_features(&hall_wall(flip), &p);
        if !flip {
            assert!(blind.segments[2].depth.unwrap() < 0.0);
        }
    }
}

#[test]
fn the_seen_side_outweighs_a_corridor_found_behind_the_wall() {
    // Two walls 2 m apart, back to back: each seen from outside, with solid
    // building between them. Geometry alone pairs them into a corridor and
    // would measure the recessed door's depth towards the wrong side.
    let p = FeatureParams::default();
    let mut segs = seen_from(&hall_wall(false), Point2::new(6.0, -2.0));
    let other: Vec<Segment> = [(0.0, 4.0), (4.0, 9.0), (9.0, 13.0)]
        .iter()
        .map(|&(x1, x2)| Segment::from_coords(x1, 2.0, x2, 2.0))
        .collect();
    segs.extend(seen_from(&other, Point2::new(6.0, 4.0)));
    let blind = build_features(&segs, &p);
    assert_eq!(blind.corridors.len(), 1, "{:?}", blind.corridors);
    assert!(blind.segments[2].depth.unwrap() < 0.0);
    let seen = vec![true; segs.len()];
    let fm = build_features_seen(&segs, None, &seen, &p);
    let door = fm.segments[2].depth.unwrap();
    assert!((door - 0.15).abs() < 0.03, "door depth {door}");
}

#[test]
fn a_line_runs_the_same_way_whichever_side_it_was_seen_from() {
    let p = FeatureParams::default();
    let wall = hall_wall(false);
    let seen = vec![true; wall.len()];
    let below = build_features_seen(&seen_from(&wall, Point2::new(6.0, -2.0)), None, &seen, &p);
    let above = build_features_seen(&seen_from(&wall, Point2::new(6.0, 2.0)), None, &seen, &p);
    assert_eq!(below.lines.len(), above.lines.len());
    for (a, b) in below.lines.iter().zip(&above.lines) {
        assert!((a.direction - b.direction).norm() < 1e-12);
        assert_eq!(a.members, b.members);
    }
    for (a, b) in below.segments.iter().zip(&above.segments) {
        assert_eq!(a.line_position, b.line_position);
        // The depth is measured away from the side seen: opposite signs.
        assert!((a.depth.unwrap() + b.depth.unwrap()).abs() < 1e-9);
    }
    assert_eq!(below.relations, above.relations);
}

/// One wall seen from below, cut by three cabinets standing in front of it
/// (0.35, 0.45 and 0.6 m deep: each object has its own depth), their fronts
/// aligned with it, each longer than the wall pieces between them and in
/// places longer together; with a door recessed 0.15 m. This is how a
/// cluttered corridor side looks to the segmenter.
fn cluttered_wall() -> Vec<Segment> {
    let seg = Segment::from_coords;
    let mut segs = vec![
        seg(0.0, 0.0, 1.0, 0.0),
        seg(1.0, 0.0, 1.0, 0.15),
        seg(1.0, 0.15, 1.9, 0.15), // the door, index 2
        seg(1.9, 0.15, 1.9, 0.0),
    ];
    // wall pieces of 0.8 m between cabinets of 1.2 m
    let mut x = 1.9;
    for depth in [0.35, 0.45, 0.6] {
        segs.push(seg(x, 0.0, x + 0.8, 0.0));
        segs.push(seg(x + 0.8, -depth, x + 2.0, -depth));
        x += 2.0;
    }
    segs.push(seg(x, 0.0, x + 1.0, 0.0));
    segs
}

#[test]
fn a_wall_cut_by_clutter_in_front_reads_on_its_surface() {
    let view = Point2::new(4.0, -1.5);
    let segs = seen_from(&cluttered_wall(), view);
    let seen = vec![true; segs.len()];
    let walls: Vec<usize> = (0..segs.len())
        .filter(|&i| segs[i].a.y.abs() < 1e-9 && segs[i].b.y.abs() < 1e-9)
        .collect();
    let cabinets: Vec<usize> = (0..segs.len()).filter(|&i| segs[i].a.y < -0.3).collect();
    assert_eq!((walls.len(), cabinets.len()), (5, 3));
    let p = FeatureParams::default();
    let fm = build_features_seen(&segs, None, &seen, &p);
    let line = fm.segments[walls[0]].line;
    assert!(
        line.is_some()
            && walls
                .iter()
                .chain(&cabinets)
                .all(|&i| fm.segments[i].line == line)
    );
    for &i in &walls {
        let d = fm.segments[i].depth.unwrap();
        assert!(d.abs() < 0.01, "wall piece {i} depth {d}");
    }
    for &i in &cabinets {
        let d = fm.segments[i].depth.unwrap();
        assert!(
            (d - segs[i].a.y).abs() < 0.01,
            "cabinet front {i} depth {d}"
        );
    }
    let door = fm.segments[2].depth.unwrap();
    assert!((door - 0.15).abs() < 0.01, "door depth {door}");
    // A fit through every aligned segment puts the wall behind its surface,
    // where the door is: that is what the band is for.
    let all = FeatureParams {
        wall_surface_band: 0.0,
        ..FeatureParams::default()
    };
    let fm = build_features_seen(&segs, None, &seen, &all);
    let d = fm.segments[walls[2]].depth.unwrap();
    assert!(d > 0.1, "without the band, wall piece depth {d}");
}

/// One wall seen from below with three doors recessed 0.1 m, wide and close
/// together, between two long wall pieces: around the middle door the
/// doors are longer together than the wall pieces whose midpoints lie
/// within the depth window, though not than the wall reaching into it.
fn wall_with_close_wide_doors() -> (Vec<Segment>, Vec<usize>) {
    let seg = Segment::from_coords;
    let segs = vec![
        seg(0.0, 0.0, 6.0, 0.0),
        seg(6.05, 0.1, 7.15, 0.1), // door, 1.1 m
        seg(7.2, 0.0, 9.3, 0.0),
        seg(9.35, 0.1, 10.35, 0.1), // door, 1.0 m
        seg(10.4, 0.0, 11.4, 0.0),
        seg(11.45, 0.1, 13.1, 0.1), // door, 1.65 m
        seg(13.15, 0.0, 13.5, 0.0),
        seg(13.55, 0.0, 19.55, 0.0),
    ];
    (segs, vec![1, 3, 5])
}

#[test]
fn voted_by_overlap_wide_doors_close_together_stay_recessed() {
    let (segs, doors) = wall_with_close_wide_doors();
    let segs = seen_from(&segs, Point2::new(9.0, -1.5));
    let seen = vec![true; segs.len()];
    let depths = |p: &FeatureParams| -> Vec<f64> {
        let fm = build_features_seen(&segs, None, &seen, p);
        fm.segments.iter().map(|f| f.depth.unwrap()).collect()
    };
    let by_overlap = FeatureParams {
        wall_surface_vote_by_overlap: true,
        ..FeatureParams::default()
    };
    let d = depths(&by_overlap);
    for (i, d) in d.iter().enumerate() {
        let want = if doors.contains(&i) { 0.1 } else { 0.0 };
        assert!((d - want).abs() < 0.01, "segment {i} depth {d}");
    }
    // Voting with whole segments whose midpoints lie in the window (the
    // default), the middle door's surroundings are mostly door: the
    // surface snaps onto the doors, and the middle door reads as flush.
    let d = depths(&FeatureParams::default())[3];
    assert!(d.abs() < 0.02, "voting by midpoints, middle door depth {d}");
}
