//! Behaviour of the simulator that lintel's accuracy figures rely on.

use geometry::{Label, Point2, Pose2, Segment, Vector2};
use sim::ground_truth::{label_segment, DEFAULT_TOLERANCE};
use sim::{
    generate_building, BuildingParams, GroundTruth, LaserParams, Layout, ParamError, PrimitiveKind,
    RayCaster, SimParams, Simulation, TrajectoryParams,
};

fn office() -> BuildingParams {
    BuildingParams::new(Layout::Office)
}

fn same_point(p: &Point2<f64>, q: &Point2<f64>) -> bool {
    (p - q).norm() < 1e-9
}

#[test]
fn same_seed_same_building_and_scans_other_seed_differs() {
    let mut params = SimParams::default();
    params.trajectory.max_scans = Some(50);
    let a = Simulation::new(params.clone(), 7).unwrap();
    let b = Simulation::new(params.clone(), 7).unwrap();
    let c = Simulation::new(params, 8).unwrap();
    assert_eq!(a.building.primitives, b.building.primitives);
    assert_ne!(a.building.primitives, c.building.primitives);
    let sa: Vec<_> = a.scans().collect();
    let sb: Vec<_> = b.scans().collect();
    assert_eq!(sa.len(), 50);
    // NaN != NaN, so compare bit patterns
    let bits = |s: &Vec<sim::SimScan>| -> Vec<Vec<u32>> {
        s.iter()
            .map(|x| x.ranges.iter().map(|r| r.to_bits()).collect())
            .collect()
    };
    assert_eq!(bits(&sa), bits(&sb));
    assert_eq!(
        sa.iter().map(|s| s.pose).collect::<Vec<_>>(),
        sb.iter().map(|s| s.pose).collect::<Vec<_>>()
    );
}

#[test]
fn every_closed_door_is_recessed_5_to_25_cm_and_70_to_120_cm_wide_between_frames() {
    let mut doors = 0;
    for seed in 0..6 {
        let b = generate_building(&office(), seed).unwrap();
        let frames: Vec<&Segment> = b
            .primitives
            .iter()
            .filter(|p| p.kind == PrimitiveKind::DoorFrame)
            .map(|p| &p.segment)
            .collect();
        let walls: Vec<&Segment> = b
            .primitives
            .iter()
            .filter(|p| p.kind == PrimitiveKind::Wall)
            .map(|p| &p.segment)
            .collect();
        for d in b
            .primitives
            .iter()
            .filter(|p| p.kind == PrimitiveKind::ClosedDoor)
        {
            doors += 1;
            assert_eq!(d.label, Label::Door);
            let w = d.segment.length();
            assert!((0.7..=1.2).contains(&w), "door {} is {w} m wide", d.id);
            for end in [d.segment.a, d.segment.b] {
                // a frame perpendicular to the door starts at each end ...
                let f = frames
                    .iter()
                    .find(|f| same_point(&f.a, &end) || same_point(&f.b, &end))
                    .unwrap_or_else(|| panic!("door {} has no frame at {end:?}", d.id));
                assert!((f.angle_to(&d.segment) - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
                let recess = f.length();
                assert!(
                    (0.05..=0.25).contains(&recess),
                    "door {} recessed {recess} m",
                    d.id
                );
                // ... and its other end is where the corridor wall stops
                let wall_end = if same_point(&f.a, &end) { f.b } else { f.a };
                assert!(
                    walls
                        .iter()
                        .any(|w| same_point(&w.a, &wall_end) || same_point(&w.b, &wall_end)),
                    "door {} frame does not meet a wall",
                    d.id
                );
            }
        }
    }
    assert!(doors > 20, "only {doors} closed doors in six offices");
}

#[test]
fn a_building_has_every_kind_of_thing() {
    let b = generate_building(&BuildingParams::new(Layout::Office), 3).unwrap();
    let kinds: Vec<PrimitiveKind> = b.kind_counts().into_iter().map(|(k, _)| k).collect();
    for k in [
        PrimitiveKind::ClosedDoor,
        PrimitiveKind::DoorFrame,
        PrimitiveKind::OpenDoorEdge,
        PrimitiveKind::OpenDoorLeaf,
        PrimitiveKind::Wall,
        PrimitiveKind::RoomWall,
    ] {
        assert!(kinds.contains(&k), "no {k:?} in {kinds:?}");
    }
    let others = b.label_counts()[Label::Other.index()];
    assert!(others > 10);
    for p in &b.primitives {
        assert_eq!(p.label, p.kind.label());
        assert!(p.segment.length() > 0.0, "degenerate primitive {}", p.id);
    }
}

#[test]
fn layouts_have_their_corridor_counts_and_junctions() {
    let count = |l: Layout| generate_building(&BuildingParams::new(l), 1).unwrap();
    assert_eq!(count(Layout::Straight).corridors.len(), 1);
    let l = count(Layout::L);
    assert_eq!(l.corridors.len(), 2);
    let t = count(Layout::T);
    assert_eq!(t.corridors.len(), 3);
    assert_eq!(*t.node_degrees().iter().max().unwrap(), 3);
    let lp = count(Layout::Loop);
    assert_eq!(lp.corridors.len(), 4);
    assert!(lp.node_degrees().iter().all(|&d| d == 0 || d == 2));
    let mut p = office();
    p.corridors = Some(100);
    assert_eq!(generate_building(&p, 1).unwrap().corridors.len(), 100);
    let mut c = BuildingParams::new(Layout::Campus);
    c.corridors = Some(160);
    let campus = generate_building(&c, 1).unwrap();
    assert_eq!(
        campus.corridors.iter().filter(|c| c.link).count(),
        3,
        "four buildings, three links"
    );
}

#[test]
fn corridors_are_1_5_to_3_m_wide_and_the_drive_covers_every_corridor() {
    let s = Simulation::new(SimParams::default(), 11).unwrap();
    for c in &s.building.corridors {
        assert!((1.5..=3.0).contains(&c.width));
    }
    let route = &s.trajectory.route;
    for c in &s.building.corridors {
        assert!(
            route
                .windows(2)
                .any(|w| (w[0] == c.a && w[1] == c.b) || (w[0] == c.b && w[1] == c.a)),
            "corridor {}-{} not driven",
            c.a,
            c.b
        );
    }
    // poses stay near the corridor centre lines: within wobble of a node-to-node line
    let nodes = &s.building.nodes;
    for (_, pose) in &s.poses {
        let p = Point2::new(pose.x, pose.y);
        let near = s
            .building
            .corridors
            .iter()
            .any(|c| Segment::new(nodes[c.a], nodes[c.b]).distance_to_point(&p) <= 0.15 + 1e-9);
        assert!(near, "pose {pose:?} is off every corridor");
    }
}

/// A straight corridor with no rooms and no clutter (seed 5): the building,
/// the corridor's width and the middle of its centre line.
fn empty_straight_corridor() -> (sim::Building, f64, Point2<f64>) {
    let mut p = BuildingParams::new(Layout::Straight);
    p.clutter_per_10m = 0.0;
    p.room_share = 0.0;
    let b = generate_building(&p, 5).unwrap();
    let w = b.corridors[0].width;
    let mid = Segment::new(b.nodes[b.corridors[0].a], b.nodes[b.corridors[0].b]).midpoint();
    (b, w, mid)
}

#[test]
fn ray_at_a_wall_reads_its_analytic_distance() {
    // a straight corridor: from its centre, the beam straight left hits the
    // wall half a corridor width away; check against the geometry
    let (b, w, mid) = empty_straight_corridor();
    let caster = RayCaster::new(&b.primitives);
    for (dir, expected) in [
        (Vector2::new(0.0, 1.0), w / 2.0),
        (Vector2::new(0.0, -1.0), w / 2.0),
        (Vector2::new(1.0, 1.0), w / 2.0 * 2f64.sqrt()),
    ] {
        let hit = caster.cast(mid, dir, 30.0).expect("a wall is hit");
        assert!(
            (hit.distance - expected).abs() < 1e-9,
            "{} vs {expected}",
            hit.distance
        );
        assert_eq!(b.primitives[hit.primitive].kind, PrimitiveKind::Wall);
    }
    // along the corridor: the end wall, half a junction beyond the node
    let end = b.nodes[b.corridors[0].b];
    let hit = caster.cast(mid, Vector2::new(1.0, 0.0), 1000.0).unwrap();
    assert!((hit.distance - ((end.x - mid.x) + w / 2.0)).abs() < 1e-9);
    // out of range
    assert!(caster.cast(mid, Vector2::new(1.0, 0.0), 1.0).is_none());
}

#[test]
fn laser_reads_noise_free_distances_and_max_range_when_nothing_is_hit() {
    let (b, w, mid) = empty_straight_corridor();
    let caster = RayCaster::new(&b.primitives);
    let lp = LaserParams {
        beams: 181,
        fov_deg: 180.0,
        max_range: 3.0,
        noise_sigma: 0.0,
        dropout: 0.0,
        ..Default::default()
    };
    let mut laser = sim::Laser::new(&caster, &lp, 1).unwrap();
    let scan = laser.scan(0, Pose2::new(mid.x, mid.y, 0.0));
    // beam 0 looks right (-90°), beam 90 ahead, beam 180 left
    assert!((scan.ranges[0] as f64 - w / 2.0).abs() < 1e-5);
    assert!((scan.ranges[180] as f64 - w / 2.0).abs() < 1e-5);
    assert_eq!(
        scan.ranges[90], 3.0,
        "nothing within 3 m ahead reads max range"
    );
    // with noise and dropouts
    let noisy = LaserParams {
        noise_sigma: 0.01,
        dropout: 0.5,
        ..lp.clone()
    };
    let mut laser = sim::Laser::new(&caster, &noisy, 1).unwrap();
    let scan = laser.scan(0, Pose2::new(mid.x, mid.y, 0.0));
    let nan = scan.ranges.iter().filter(|r| r.is_nan()).count();
    assert!((50..130).contains(&nan), "{nan} dropouts of 181");
    let left = scan.ranges[180];
    assert!(left.is_nan() || ((left as f64) - w / 2.0).abs() < 0.06);
}

#[test]
fn grid_ray_caster_agrees_with_brute_force_and_no_ray_leaves_the_building() {
    let mut params = SimParams::default();
    params.building.corridors = Some(12);
    params.trajectory.max_scans = Some(400);
    params.trajectory.scan_rate = 2.0;
    let s = Simulation::new(params, 21).unwrap();
    let mut rays = 0;
    for (_, pose) in s.poses.iter().step_by(3) {
        let o = Point2::new(pose.x, pose.y);
        for k in 0..72 {
            let th = pose.theta + k as f64 * std::f64::consts::TAU / 72.0;
            let d = Vector2::new(th.cos(), th.sin());
            let grid = s.caster.cast(o, d, 1e5);
            let brute = s.caster.cast_brute_force(o, d, 1e5);
            // the building is closed: every ray ends on something
            let g = grid.unwrap_or_else(|| panic!("ray from {pose:?} at {th} escaped"));
            let b = brute.unwrap();
            assert!(
                (g.distance - b.distance).abs() < 1e-9,
                "grid {g:?} brute {b:?}"
            );
            // the first thing hit is never behind a wall: nothing opaque lies
            // strictly between the sensor and the hit point
            assert!(s.building.primitives[g.primitive].is_opaque());
            rays += 1;
        }
    }
    assert!(rays > 5000);
}

#[test]
fn glass_is_never_hit_but_labelled_other() {
    let mut p = office();
    p.glass_front_share = 0.6;
    p.open_door_share = 0.1;
    let b = generate_building(&p, 2).unwrap();
    let glass: Vec<_> = b
        .primitives
        .iter()
        .filter(|p| p.kind == PrimitiveKind::Glass)
        .collect();
    assert!(!glass.is_empty());
    let caster = RayCaster::new(&b.primitives);
    for g in &glass {
        assert_eq!(g.label, Label::Other);
        // shoot at the middle of the glass from the corridor side, both normals
        let m = g.segment.midpoint();
        let n = Vector2::new(-g.segment.direction().y, g.segment.direction().x);
        for side in [1.0, -1.0] {
            let from = m + n * side * 0.5;
            let hit = caster
                .cast(from, -n * side, 30.0)
                .expect("the room behind has walls");
            assert_ne!(b.primitives[hit.primitive].kind, PrimitiveKind::Glass);
            assert!(hit.distance > 0.5 + 1e-6, "stopped at the glass");
        }
    }
}

#[test]
fn impossible_parameters_name_the_parameter() {
    let cases: Vec<(BuildingParams, &str)> = vec![
        (
            BuildingParams {
                corridor_width_min: -1.0,
                ..office()
            },
            "corridor_width_min",
        ),
        (
            BuildingParams {
                corridor_width_max: 0.0,
                ..office()
            },
            "corridor_width_max",
        ),
        (
            BuildingParams {
                door_width_min: 1.5,
                ..office()
            },
            "door_width_max",
        ),
        (
            BuildingParams {
                door_width_max: 2.5,
                ..office()
            },
            "door_width_max",
        ),
        (
            BuildingParams {
                doors_per_corridor: Some(40),
                ..office()
            },
            "doors_per_corridor",
        ),
        (
            BuildingParams {
                door_recess_max: 0.4,
                ..office()
            },
            "door_recess_max",
        ),
        (
            BuildingParams {
                corridors: Some(0),
                ..office()
            },
            "corridors",
        ),
        (
            BuildingParams {
                corridors: Some(5),
                ..BuildingParams::new(Layout::Loop)
            },
            "corridors",
        ),
        (
            BuildingParams {
                open_door_share: 1.5,
                ..office()
            },
            "open_door_share",
        ),
        (
            BuildingParams {
                corridor_length_min: 3.0,
                ..office()
            },
            "corridor_length_min",
        ),
    ];
    for (p, name) in cases {
        let e = generate_building(&p, 0).expect_err(name);
        assert_eq!(e.param(), name, "{e}");
        assert!(
            e.to_string().contains(name),
            "message '{e}' does not name {name}"
        );
    }
    let wide = BuildingParams {
        door_width_max: 2.5,
        ..office()
    };
    assert!(matches!(
        wide.validate(),
        Err(ParamError::DoorWiderThanWall { .. })
    ));
    let laser = LaserParams {
        beams: 0,
        ..Default::default()
    };
    assert_eq!(laser.validate().unwrap_err().param(), "beams");
    let traj = TrajectoryParams {
        speed: 0.0,
        ..Default::default()
    };
    assert_eq!(traj.validate().unwrap_err().param(), "speed");
    // a feasible door count is accepted and honoured
    let p = BuildingParams {
        doors_per_corridor: Some(4),
        open_door_share: 0.0,
        layout: Layout::Straight,
        ..office()
    };
    let b = generate_building(&p, 0).unwrap();
    assert_eq!(
        b.primitives
            .iter()
            .filter(|p| p.kind == PrimitiveKind::ClosedDoor)
            .count(),
        4
    );
}

#[test]
fn ground_truth_round_trips_through_json_and_labels_segments() {
    let s = Simulation::new(SimParams::default(), 4).unwrap();
    let gt = s.ground_truth();
    let v = gt.to_json();
    let back = GroundTruth::from_json(&v).unwrap();
    assert_eq!(back.primitives.len(), gt.primitives.len());
    for (b, g) in back.primitives.iter().zip(&gt.primitives) {
        assert_eq!((b.id, b.label, b.kind), (g.id, g.label, g.kind));
        assert!((b.segment.a - g.segment.a).norm() + (b.segment.b - g.segment.b).norm() < 1e-9);
    }
    assert_eq!(back.seed, 4);
    assert_eq!(v["primitives"][0]["id"], "p0");
    // each primitive, shrunk a little and moved 2 cm sideways, is labelled as itself
    for (i, p) in gt
        .primitives
        .iter()
        .enumerate()
        .filter(|(_, p)| p.segment.length() > 0.3)
    {
        let d = p.segment.direction();
        let n = Vector2::new(-d.y, d.x) * 0.02;
        let s = Segment::new(p.segment.a + d * 0.05 + n, p.segment.b - d * 0.05 + n);
        let (label, j, share) = label_segment(&gt, &s, DEFAULT_TOLERANCE).expect("labelled");
        assert_eq!(label, p.label);
        assert!(share > 0.99);
        // collinear touching primitives may tie; the chosen one must overlap as well
        assert!(j == i || gt.primitives[j].segment.angle_to(&p.segment) < 1e-9);
    }
    // too far off the line, or perpendicular, or mostly beyond the end: no label
    let p = gt
        .primitives
        .iter()
        .find(|p| p.kind == PrimitiveKind::Wall && p.segment.length() > 2.0)
        .unwrap();
    let d = p.segment.direction();
    let n = Vector2::new(-d.y, d.x);
    let off = Segment::new(
        p.segment.a + d * 0.2 + n * 0.3,
        p.segment.a + d * 1.2 + n * 0.3,
    );
    assert!(label_segment(&gt, &off, DEFAULT_TOLERANCE)
        .is_none_or(|(_, j, _)| gt.primitives[j].id != p.id));
    let beyond = Segment::new(p.segment.b - d * 0.2, p.segment.b + d * 5.0);
    assert!(label_segment(&gt, &beyond, DEFAULT_TOLERANCE)
        .is_none_or(|(_, j, _)| gt.primitives[j].id != p.id));
    // malformed documents are typed errors
    let mut bad = v.clone();
    bad["primitives"][3]["kind"] = "sofa".into();
    let e = GroundTruth::from_json(&bad).unwrap_err();
    assert!(e.to_string().contains("primitive 3"), "{e}");
    assert!(GroundTruth::from_json(&serde_json::json!({"seed": 1})).is_err());
}

#[test]
fn segment_csv_has_the_segment_map_header_and_no_glass() {
    let mut p = office();
    p.glass_front_share = 0.5;
    let b = generate_building(&p, 9).unwrap();
    let mut out = Vec::new();
    let rows = sim::segment_csv::write_segments_csv(&mut out, &b.primitives).unwrap();
    let text = String::from_utf8(out).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("id,x1,y1,x2,y2,label"));
    let glass = b
        .primitives
        .iter()
        .filter(|p| p.kind == PrimitiveKind::Glass)
        .count();
    assert!(glass > 0);
    assert_eq!(rows, b.primitives.len() - glass);
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        assert_eq!(f.len(), 6);
        assert!(["door", "wall", "other"].contains(&f[5]));
    }
}

/// A segment spanning a wall and a door beside it takes the label covering
/// most of its length; `label_segment` (one primitive, half of the length)
/// leaves such a segment out, `label_by_length` scores it.
#[test]
fn a_segment_over_several_primitives_takes_the_label_of_most_of_its_length() {
    use sim::building::{Primitive, PrimitiveKind};
    use sim::label_by_length;
    let prim = |id, label, kind, x1, x2| Primitive {
        id,
        label,
        kind,
        segment: Segment::from_coords(x1, 0.0, x2, 0.0),
    };
    let gt = GroundTruth::new(
        1,
        serde_json::json!({}),
        vec![
            prim(0, Label::Wall, PrimitiveKind::Wall, 0.0, 1.0),
            prim(1, Label::Door, PrimitiveKind::ClosedDoor, 1.0, 1.9),
            prim(2, Label::Wall, PrimitiveKind::Wall, 1.9, 2.6),
        ],
    );
    // 0.6 m of wall, 0.9 m of door, 0.7 m of wall: wall covers 1.3 of 2.2 m.
    let s = Segment::from_coords(0.4, 0.01, 2.6, 0.01);
    assert!(label_segment(&gt, &s, DEFAULT_TOLERANCE).is_none());
    let (l, share) = label_by_length(&gt, &s, DEFAULT_TOLERANCE).unwrap();
    assert_eq!(l, Label::Wall);
    assert!((share - 1.3 / 2.2).abs() < 1e-9, "{share}");
    // Mostly over the door: a door.
    let s = Segment::from_coords(0.8, 0.0, 2.0, 0.0);
    assert_eq!(
        label_by_length(&gt, &s, DEFAULT_TOLERANCE).unwrap().0,
        Label::Door
    );
    // Off every primitive's line, or across it: unscored.
    let off = Segment::from_coords(0.0, 0.5, 2.0, 0.5);
    assert!(label_by_length(&gt, &off, DEFAULT_TOLERANCE).is_none());
    let across = Segment::from_coords(1.5, -1.0, 1.5, 1.0);
    assert!(label_by_length(&gt, &across, DEFAULT_TOLERANCE).is_none());
}
