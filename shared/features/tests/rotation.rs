//! A building's map may be drawn in any frame: its axes are wherever its
//! SLAM started (radish-rm's own maps lie at 0°, 45° and 70° to theirs).
//! Every feature and relation of the four real maps must be the same after
//! the whole map is turned, or a fifth building drawn at another angle would
//! be labelled by its frame, not by its walls and doors.

mod radish;

use features::{
    build_features_grouped, build_features_seen, FeatureMap, FeatureParams, ViewOrientation,
};
use geometry::{Point2, Segment, Vector2};
use std::collections::BTreeSet;

/// Turned by `degrees` about `centre`, end points kept in their order.
fn turned(segments: &[Segment], degrees: f64, centre: Point2<f64>) -> Vec<Segment> {
    let (sin, cos) = degrees.to_radians().sin_cos();
    let turn = |p: Point2<f64>| {
        let d = p - centre;
        centre + Vector2::new(cos * d.x - sin * d.y, sin * d.x + cos * d.y)
    };
    segments
        .iter()
        .map(|s| Segment::new(turn(s.a), turn(s.b)))
        .collect()
}

fn relations(fm: &FeatureMap) -> BTreeSet<(usize, usize, &'static str)> {
    fm.relations
        .iter()
        .map(|r| (r.a.min(r.b), r.a.max(r.b), r.kind.name()))
        .collect()
}

fn lines(fm: &FeatureMap) -> BTreeSet<BTreeSet<usize>> {
    fm.lines
        .iter()
        .map(|l| l.members.iter().copied().collect())
        .collect()
}

fn close(a: Option<f64>, b: Option<f64>) -> bool {
    match (a, b) {
        (Some(x), Some(y)) => (x - y).abs() < 1e-6,
        (None, None) => true,
        _ => false,
    }
}

/// Every difference between two feature maps of the same segments, in words.
fn differences(before: &FeatureMap, after: &FeatureMap) -> Vec<String> {
    let mut out = Vec::new();
    let (r0, r1) = (relations(before), relations(after));
    for r in r0.symmetric_difference(&r1) {
        let side = if r0.contains(r) { "lost" } else { "gained" };
        out.push(format!("relation {} {}–{} {side}", r.2, r.0, r.1));
    }
    if lines(before) != lines(after) {
        out.push(format!(
            "wall lines differ: {} against {}",
            before.lines.len(),
            after.lines.len()
        ));
    }
    if before.corridors.len() != after.corridors.len() {
        out.push(format!(
            "corridors: {} against {}",
            before.corridors.len(),
            after.corridors.len()
        ));
    }
    for (i, (f, g)) in before.segments.iter().zip(&after.segments).enumerate() {
        let mut what = Vec::new();
        if (f.length - g.length).abs() > 1e-9 {
            what.push("length");
        }
        if (f.run_length - g.run_length).abs() > 1e-6 {
            what.push("run_length");
        }
        if !close(f.depth, g.depth) {
            what.push("depth");
        }
        if !close(f.angle_to_line, g.angle_to_line) {
            what.push("angle_to_line");
        }
        if !close(f.angle_to_corridor, g.angle_to_corridor) {
            what.push("angle_to_corridor");
        }
        if f.line.is_some() != g.line.is_some() || f.line_position != g.line_position {
            what.push("line or its position");
        }
        if (f.single_aligned, f.sharp_turn, f.neighbours)
            != (g.single_aligned, g.sharp_turn, g.neighbours)
        {
            what.push("single_aligned, sharp_turn or neighbours");
        }
        if !what.is_empty() {
            out.push(format!(
                "segment {i}: {} ({:?} → {:?} deep)",
                what.join(", "),
                f.depth,
                g.depth
            ));
        }
    }
    out
}

/// Every difference the four maps show when turned, with a view or without.
fn frame_differences(params: &FeatureParams, with_view: bool) -> Vec<String> {
    let mut problems = Vec::new();
    for map in ["a", "l", "n", "u"] {
        let (_, segs, groups) = radish::read_map(&radish::dataset().join(format!("{map}.map")));
        // As a segment map file gives them, and as lintel's segmenter does:
        // each segment oriented so that the laser saw it from its left.
        let seen = vec![true; segs.len()];
        let views: &[&[bool]] = if with_view { &[&seen[..]] } else { &[&[]] };
        for &view in views {
            let before = build_features_seen(&segs, Some(&groups), view, params);
            // About a corner of the map and about its middle; angles that put
            // its walls on, near and between the axes.
            let corner = segs[0].a;
            let last = segs[segs.len() - 1].b;
            let mid = Point2::new((corner.x + last.x) / 2.0, (corner.y + last.y) / 2.0);
            for (degrees, centre) in [(30.0, mid), (90.0, corner), (137.0, mid), (-45.0, corner)] {
                let after = build_features_seen(
                    &turned(&segs, degrees, centre),
                    Some(&groups),
                    view,
                    params,
                );
                for d in differences(&before, &after) {
                    let how = if view.is_empty() { "" } else { " (seen)" };
                    problems.push(format!("{map}{how} turned {degrees}°: {d}"));
                }
            }
        }
        // The check itself sees a change that matters: the same map larger.
        let larger: Vec<Segment> = segs
            .iter()
            .map(|s| Segment::from_coords(s.a.x * 1.25, s.a.y * 1.25, s.b.x * 1.25, s.b.y * 1.25))
            .collect();
        let before = build_features_grouped(&segs, Some(&groups), params);
        let after = build_features_grouped(&larger, Some(&groups), params);
        assert!(
            !differences(&before, &after).is_empty(),
            "{map} at 1.25 times its size reads the same"
        );
    }
    problems
}

fn assert_none(problems: Vec<String>) {
    assert!(
        problems.is_empty(),
        "{} differences:\n{}",
        problems.len(),
        problems.join("\n")
    );
}

#[test]
fn the_features_of_a_real_map_do_not_depend_on_its_frame() {
    assert_none(frame_differences(&FeatureParams::default(), false));
}

#[test]
fn nor_do_they_with_the_side_each_segment_was_seen_from() {
    for how in [ViewOrientation::SeenLeft, ViewOrientation::CentreLeft] {
        let params = FeatureParams {
            view_orientation: how,
            ..FeatureParams::default()
        };
        assert_none(frame_differences(&params, true));
    }
    // The check sees what the frame does to lines oriented by its axes.
    let axes = FeatureParams {
        view_orientation: ViewOrientation::Axes,
        ..FeatureParams::default()
    };
    assert!(!frame_differences(&axes, true).is_empty());
}
