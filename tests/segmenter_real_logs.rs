//! The fused segment map explains the real CARMEN logs: on the nine indoor
//! buildings at least 90% of the valid scan points (0.05–30 m) lie within 5 cm
//! of a map segment, and at least 80% within 5 cm of one at least 0.5 m long.
//! (`../shared/tools/point_coverage.py` measures the same from `labels.json`.)
//!
//! Run in release mode: `cargo test --release --test segmenter_real_logs`.

use std::path::PathBuf;

use geometry::{latest_revisions, point_coverage, Point2, Segment, Segmenter, SegmenterParams};

const INDOOR: [&str; 9] = [
    "intel",
    "freiburg-079",
    "freiburg-101",
    "csail",
    "aces",
    "belgioioso",
    "orebro",
    "fhw",
    "acapulco",
];

fn log_path(name: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/datasets/carmen")
        .join(format!("{name}.log.gz"));
    assert!(
        p.exists(),
        "dataset {} is missing (the real CARMEN logs live in ../shared/datasets/carmen)",
        p.display()
    );
    p
}

struct Outcome {
    segments: Vec<Segment>,
    near_any: f64,
    near_long: f64,
    /// The same shares for every segment of every scan, before fusion: what
    /// these lines explain at most, duplicates and all.
    scans_near_any: f64,
    scans_near_long: f64,
    emitted_ids_unique: bool,
}

fn segment_log(name: &str) -> Outcome {
    let rec =
        recordings::read_carmen_log(&log_path(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    let mut seg = Segmenter::new(SegmenterParams::default());
    let (mut emitted, mut retired) = (Vec::new(), Vec::new());
    let mut points = Vec::new();
    let mut scan_segments = Vec::new();
    for (i, s) in rec.scans.iter().enumerate() {
        seg.process(i as u64, &s.scan_ref());
        scan_segments.extend(seg.last_scan_segments().iter().map(|s| s.segment));
        emitted.extend(seg.take_settled(i as u64));
        retired.extend(seg.take_retired());
        // the checker's notion of a valid point: 0.05 < r < 30 m
        let iso = s.pose.isometry();
        for (k, &r) in s.ranges.iter().enumerate() {
            if r.is_finite() && r > 0.05 && r < 30.0 {
                let a = s.beam_angle(k) as f64;
                points.push(iso * Point2::new(r as f64 * a.cos(), r as f64 * a.sin()));
            }
        }
    }
    emitted.extend(seg.finish());
    retired.extend(seg.take_retired());
    let mut keys: Vec<(u64, u32)> = emitted.iter().map(|m| (m.id, m.revision)).collect();
    let n = keys.len();
    keys.sort();
    keys.dedup();
    let map = latest_revisions(&emitted, &retired);
    let segments: Vec<Segment> = map.iter().map(|m| m.segment).collect();
    let c = point_coverage(&points, &segments, 0.05, 0.5);
    let bound = point_coverage(&points, &scan_segments, 0.05, 0.5);
    let st = seg.stats();
    let mut lengths: Vec<f64> = segments.iter().map(|s| s.length()).collect();
    lengths.sort_by(f64::total_cmp);
    eprintln!(
        "{name}: {} scans, {} segments (median length {:.2} m), near {:.3}, near long {:.3} (every scan's own {} segments: {:.3}, {:.3}); warnings {}, dropped spurious {} ({} points)",
        rec.scans.len(),
        segments.len(),
        lengths.get(lengths.len() / 2).copied().unwrap_or(0.0),
        c.near_any,
        c.near_long,
        scan_segments.len(),
        bound.near_any,
        bound.near_long,
        st.warnings(),
        st.map.dropped_spurious_segments,
        st.map.dropped_spurious_points
    );
    Outcome {
        segments,
        near_any: c.near_any,
        near_long: c.near_long,
        scans_near_any: bound.near_any,
        scans_near_long: bound.near_long,
        emitted_ids_unique: keys.len() == n,
    }
}

#[test]
fn indoor_maps_explain_their_scan_points() {
    let mut failures = Vec::new();
    for name in INDOOR {
        let o = segment_log(name);
        assert!(
            o.emitted_ids_unique,
            "{name}: an (id, revision) pair was emitted twice"
        );
        assert!(
            o.segments.iter().all(|s| s.is_finite() && s.length() > 0.0),
            "{name}: degenerate segment"
        );
        if let Err(e) = fusion_keeps_what_the_scans_explain(&o) {
            failures.push(format!("{name}: {e}"));
        }
        if o.near_any < 0.90 || o.near_long < 0.80 {
            failures.push(format!(
                "{name}: near {:.3} (bar 0.90), near long {:.3} (bar 0.80)",
                o.near_any, o.near_long
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "coverage below the bars:\n{}",
        failures.join("\n")
    );
}

/// Fusing the scans into one map may lose at most 3 points of coverage
/// against keeping every scan's own segments (it loses 0.1–2.6 on the ten
/// logs: what it drops as spurious, the most on fhw). Fused segments are
/// longer, so the share near a long segment rises on every log.
fn fusion_keeps_what_the_scans_explain(o: &Outcome) -> Result<(), String> {
    if o.near_any < o.scans_near_any - 0.03 || o.near_long < o.scans_near_long - 0.03 {
        return Err(format!(
            "the fused map covers {:.3} / {:.3}, every scan's own segments {:.3} / {:.3}",
            o.near_any, o.near_long, o.scans_near_any, o.scans_near_long
        ));
    }
    Ok(())
}

/// The outdoor log has no bar, but it must go through without trouble, and
/// its map must explain what its scans' own lines explain. (Those lines,
/// every one kept, cover 0.894 / 0.778 of its points: bushes, and far walls
/// smeared by the poses' heading error, lie on no line within 5 cm.)
#[test]
fn outdoor_campus_log_segments() {
    let o = segment_log("freiburg-campus");
    assert!(o.segments.len() > 1000);
    assert!(o.near_any > 0.5, "{}", o.near_any);
    fusion_keeps_what_the_scans_explain(&o).unwrap();
}
