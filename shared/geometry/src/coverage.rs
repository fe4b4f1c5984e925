//! How well a segment map explains scan points: the share of points within a
//! tolerance of some segment, and of some segment at least a given length
//! (walls should come out as long segments, not confetti).
//!
//! The same measure as `point_coverage.py` of the project's checking tools,
//! computed over every point rather than a sample.

use crate::Segment;
use nalgebra::Point2;
use std::collections::HashMap;

/// Shares of points near the segments.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Coverage {
    pub points: usize,
    /// Share of points within `tolerance` of some segment.
    pub near_any: f64,
    /// Share of points within `tolerance` of some segment at least `long_length` long.
    pub near_long: f64,
}

/// How near one point is to a segment map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointHit {
    /// Farther than the tolerance from every segment.
    Far,
    /// Within the tolerance of a segment, but of none at least the long length.
    Near,
    /// Within the tolerance of a segment at least the long length.
    NearLong,
}

/// Share of `points` within `tolerance` of any of `segments`, and of any of
/// those at least `long_length` long.
pub fn point_coverage(
    points: &[Point2<f64>],
    segments: &[Segment],
    tolerance: f64,
    long_length: f64,
) -> Coverage {
    coverage_of(&point_hits(points, segments, tolerance, long_length))
}

/// The [`Coverage`] of a set of point hits.
pub fn coverage_of(hits: &[PointHit]) -> Coverage {
    let any = hits.iter().filter(|h| **h != PointHit::Far).count();
    let long = hits.iter().filter(|h| **h == PointHit::NearLong).count();
    let n = hits.len().max(1) as f64;
    Coverage {
        points: hits.len(),
        near_any: any as f64 / n,
        near_long: long as f64 / n,
    }
}

/// For each of `points`, how near it is to `segments` (see [`PointHit`]).
pub fn point_hits(
    points: &[Point2<f64>],
    segments: &[Segment],
    tolerance: f64,
    long_length: f64,
) -> Vec<PointHit> {
    let cell = (4.0 * tolerance).max(0.5);
    let key = |x: f64, y: f64| ((x / cell).floor() as i64, (y / cell).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<u32>> = HashMap::new();
    for (i, s) in segments.iter().enumerate() {
        if !s.is_finite() {
            continue;
        }
        let (x0, y0) = key(s.a.x.min(s.b.x) - tolerance, s.a.y.min(s.b.y) - tolerance);
        let (x1, y1) = key(s.a.x.max(s.b.x) + tolerance, s.a.y.max(s.b.y) + tolerance);
        // long diagonal segments: register only the cells their buffer touches
        for gx in x0..=x1 {
            for gy in y0..=y1 {
                let cx = (gx as f64 + 0.5) * cell;
                let cy = (gy as f64 + 0.5) * cell;
                if s.distance_to_point(&Point2::new(cx, cy))
                    <= tolerance + cell * std::f64::consts::FRAC_1_SQRT_2
                {
                    grid.entry((gx, gy)).or_default().push(i as u32);
                }
            }
        }
    }
    let mut hits = Vec::with_capacity(points.len());
    for p in points {
        let Some(list) = grid.get(&key(p.x, p.y)) else {
            hits.push(PointHit::Far);
            continue;
        };
        let mut hit = false;
        let mut hit_long = false;
        for &i in list {
            let s = &segments[i as usize];
            if s.distance_to_point(p) <= tolerance {
                hit = true;
                if s.length() >= long_length {
                    hit_long = true;
                    break;
                }
            }
        }
        hits.push(match (hit, hit_long) {
            (_, true) => PointHit::NearLong,
            (true, false) => PointHit::Near,
            (false, false) => PointHit::Far,
        });
    }
    hits
}

/// [`Coverage`] of the points in each band of laser range: `bands` are the
/// bands' upper bounds in metres, ascending (a point of range `r` falls in
/// the first band whose bound is above `r`; ranges at or beyond the last
/// bound are left out). Far points are smeared by the poses' heading error
/// (0.5° is 17 cm at 20 m), so a map's coverage depends on how far its
/// scans see.
pub fn coverage_by_range(hits: &[PointHit], ranges: &[f64], bands: &[f64]) -> Vec<Coverage> {
    let mut per_band: Vec<Vec<PointHit>> = vec![Vec::new(); bands.len()];
    for (h, r) in hits.iter().zip(ranges) {
        if let Some(k) = bands.iter().position(|b| r < b) {
            per_band[k].push(*h);
        }
    }
    per_band.iter().map(|h| coverage_of(h)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_near_and_long() {
        let segs = [
            Segment::from_coords(0.0, 0.0, 10.0, 10.0),
            Segment::from_coords(20.0, 0.0, 20.2, 0.0),
        ];
        let pts = [
            Point2::new(5.0, 5.03),  // near the long diagonal
            Point2::new(5.0, 5.2),   // too far
            Point2::new(20.1, 0.01), // near the short one
            Point2::new(-3.0, -3.0), // nowhere
        ];
        let c = point_coverage(&pts, &segs, 0.05, 0.5);
        assert_eq!(c.points, 4);
        assert!((c.near_any - 0.5).abs() < 1e-12);
        assert!((c.near_long - 0.25).abs() < 1e-12);
        // By range: the two near points seen from 3 m, the others from 12 m.
        let hits = point_hits(&pts, &segs, 0.05, 0.5);
        assert_eq!(
            hits,
            [
                PointHit::NearLong,
                PointHit::Far,
                PointHit::Near,
                PointHit::Far
            ]
        );
        let bands = coverage_by_range(&hits, &[3.0, 12.0, 3.0, 12.0], &[5.0, 10.0, 30.0]);
        assert_eq!(
            bands.iter().map(|c| c.points).collect::<Vec<_>>(),
            [2, 0, 2]
        );
        assert!((bands[0].near_any - 1.0).abs() < 1e-12);
        assert!((bands[0].near_long - 0.5).abs() < 1e-12);
        assert_eq!(bands[2].near_any, 0.0);
    }
}
