//! Scans in, settled map segments out: a [`LineExtractor`] and a [`SegmentMap`]
//! glued together with the per-scan sanity checks (counted, never fatal).

use crate::extraction::{LineExtractor, ScanSegment, SplitAndMergeParams};
use crate::segment_map::{MapSegment, SegmentMap, SegmentMapParams, SegmentMapStats};
use crate::Pose2;
use nalgebra::Point2;
use serde::{Deserialize, Serialize};

/// Parameters of [`Segmenter`].
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct SegmenterParams {
    pub extraction: SplitAndMergeParams,
    pub map: SegmentMapParams,
    pub pose_checks: PoseCheckParams,
}

impl SegmenterParams {
    /// Stricter extraction for clean geometry (simulation, surveys): rough
    /// scan segments (RMS above 2 cm after splitting, typically a 10 cm door
    /// recess seen obliquely as one slanted line) are dropped instead of fused.
    /// The defaults keep them, since on real logs they explain clutter points.
    /// A map segment shorter than 0.5 m must also have been seen in 20 scans
    /// (5 s at 4 Hz): the short pieces seen only now and then are chords
    /// across the corners of small objects (bins, radiators, door frames) that
    /// change with the viewpoint; the real surfaces there are seen in many more.
    pub fn strict() -> Self {
        let mut p = Self::default();
        p.extraction.split_distance = 0.02;
        p.extraction.max_line_rms = 0.01;
        p.extraction.max_segment_rms = 0.012;
        p.extraction.min_points = 4;
        p.map.spurious_max_length = 0.5;
        p.map.min_observations = 20;
        p
    }
}

/// A named set of [`SegmenterParams`]: `default` for real laser logs (rough
/// scan segments are kept, since they explain clutter points), `strict` for
/// clean geometry such as lintel's own simulated recordings
/// ([`SegmenterParams::strict`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SegmenterProfile {
    Default,
    Strict,
}

impl SegmenterProfile {
    pub fn params(self) -> SegmenterParams {
        match self {
            SegmenterProfile::Default => SegmenterParams::default(),
            SegmenterProfile::Strict => SegmenterParams::strict(),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            SegmenterProfile::Default => "default",
            SegmenterProfile::Strict => "strict",
        }
    }
}

impl std::str::FromStr for SegmenterProfile {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "default" => Ok(SegmenterProfile::Default),
            "strict" => Ok(SegmenterProfile::Strict),
            other => Err(format!(
                "no segmenter profile `{other}` (known: default, strict)"
            )),
        }
    }
}

/// When consecutive poses count as a jump (the scan is still used).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PoseCheckParams {
    /// Largest plausible translation between consecutive scans (m).
    pub max_translation: f64,
    /// Largest plausible rotation between consecutive scans (rad).
    pub max_rotation: f64,
}

impl Default for PoseCheckParams {
    fn default() -> Self {
        Self {
            max_translation: 2.0,
            max_rotation: 1.0,
        }
    }
}

/// Warnings and counts of a [`Segmenter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct SegmenterStats {
    pub scans: u64,
    /// Scans skipped because their pose had NaN/inf.
    pub non_finite_poses: u64,
    /// Scans whose pose jumped from the previous one (used anyway).
    pub pose_jumps: u64,
    /// Scans without a single valid range.
    pub scans_without_valid_ranges: u64,
    pub beams: u64,
    pub valid_points: u64,
    /// Valid points that ended in no scan segment.
    pub unexplained_points: u64,
    pub scan_segments: u64,
    pub map: SegmentMapStats,
}

impl SegmenterStats {
    /// Number of warnings (scans with bad poses, pose jumps, empty scans).
    pub fn warnings(&self) -> u64 {
        self.non_finite_poses + self.pose_jumps + self.scans_without_valid_ranges
    }
}

/// A borrowed laser scan, as plain slices and numbers.
#[derive(Debug, Clone, Copy)]
pub struct ScanRef<'a> {
    pub ranges: &'a [f32],
    pub angle_min: f32,
    pub angle_increment: f32,
    pub range_min: f32,
    pub range_max: f32,
    /// Sensor pose in the map frame.
    pub pose: Pose2,
}

/// Streaming segmenter: feed scans in order, collect settled segments.
#[derive(Debug, Clone)]
pub struct Segmenter {
    params: SegmenterParams,
    extractor: LineExtractor,
    map: SegmentMap,
    scan_out: Vec<ScanSegment>,
    map_out: Vec<ScanSegment>,
    last_pose: Option<Pose2>,
    stats: SegmenterStats,
}

impl Segmenter {
    pub fn new(params: SegmenterParams) -> Self {
        Self {
            extractor: LineExtractor::new(params.extraction.clone()),
            map: SegmentMap::new(params.map.clone()),
            params,
            scan_out: Vec::new(),
            map_out: Vec::new(),
            last_pose: None,
            stats: SegmenterStats::default(),
        }
    }

    pub fn params(&self) -> &SegmenterParams {
        &self.params
    }

    pub fn map(&self) -> &SegmentMap {
        &self.map
    }

    pub fn stats(&self) -> SegmenterStats {
        SegmenterStats {
            map: self.map.stats(),
            ..self.stats
        }
    }

    /// Segments of the last processed scan, in the map frame.
    pub fn last_scan_segments(&self) -> &[ScanSegment] {
        &self.map_out
    }

    /// Extract the segments of scan number `scan_index`, move them into the map
    /// frame and fuse them. Returns the number of segments found in the scan.
    pub fn process(&mut self, scan_index: u64, scan: &ScanRef<'_>) -> usize {
        self.stats.scans += 1;
        self.stats.beams += scan.ranges.len() as u64;
        self.map_out.clear();
        if !scan.pose.is_finite() {
            self.stats.non_finite_poses += 1;
            return 0;
        }
        if let Some(prev) = self.last_pose {
            let dt = (scan.pose.x - prev.x).hypot(scan.pose.y - prev.y);
            let dr = angle_diff(scan.pose.theta, prev.theta).abs();
            if dt > self.params.pose_checks.max_translation
                || dr > self.params.pose_checks.max_rotation
            {
                self.stats.pose_jumps += 1;
            }
        }
        self.last_pose = Some(scan.pose);
        let summary = self.extractor.extract(
            scan.ranges,
            scan.angle_min,
            scan.angle_increment,
            scan.range_min,
            scan.range_max,
            &mut self.scan_out,
        );
        if summary.valid_points == 0 {
            self.stats.scans_without_valid_ranges += 1;
        }
        self.stats.valid_points += summary.valid_points as u64;
        self.stats.unexplained_points += summary.unexplained_points as u64;
        self.stats.scan_segments += summary.segments as u64;
        let iso = scan.pose.isometry();
        self.map_out
            .extend(self.scan_out.iter().map(|s| s.transformed(&iso)));
        // The sensor's position tells each map segment which side of it was seen.
        let viewpoint = Point2::new(scan.pose.x, scan.pose.y);
        self.map
            .integrate_seen_from(scan_index, viewpoint, &self.map_out);
        summary.segments
    }

    /// Map segments settled as of `scan_index` (see [`SegmentMap::take_settled`]).
    pub fn take_settled(&mut self, scan_index: u64) -> Vec<MapSegment> {
        self.map.take_settled(scan_index)
    }

    /// Ids of emitted segments merged away since the last call.
    pub fn take_retired(&mut self) -> Vec<u64> {
        self.map.take_retired()
    }

    /// Settle everything (end of stream).
    pub fn finish(&mut self) -> Vec<MapSegment> {
        self.map.finish()
    }
}

fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    if d > std::f64::consts::PI {
        d - std::f64::consts::TAU
    } else {
        d
    }
}

/// Collapse a stream of emissions into the final map: the latest revision of
/// each id, without ids that were retired.
pub fn latest_revisions(emitted: &[MapSegment], retired: &[u64]) -> Vec<MapSegment> {
    let mut by_id: std::collections::BTreeMap<u64, MapSegment> = std::collections::BTreeMap::new();
    for m in emitted {
        let e = by_id.entry(m.id).or_insert(*m);
        if m.revision >= e.revision {
            *e = *m;
        }
    }
    for id in retired {
        by_id.remove(id);
    }
    by_id.into_values().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_poses_and_empty_scans_are_counted() {
        let mut s = Segmenter::new(SegmenterParams::default());
        let ranges = [f32::NAN; 10];
        let good = [2.0f32; 90];
        // one scan of `ranges` from `pose`, a beam every 0.01 rad
        let scan = |ranges, pose| ScanRef {
            ranges,
            angle_min: 0.0,
            angle_increment: 0.01,
            range_min: 0.0,
            range_max: 80.0,
            pose,
        };
        s.process(0, &scan(&ranges, Pose2::default()));
        s.process(1, &scan(&good, Pose2::new(f64::NAN, 0.0, 0.0)));
        s.process(2, &scan(&good, Pose2::new(5.0, 0.0, 0.0)));
        let st = s.stats();
        assert_eq!(
            (
                st.scans,
                st.scans_without_valid_ranges,
                st.non_finite_poses,
                st.pose_jumps
            ),
            (3, 1, 1, 1)
        );
        assert_eq!(st.warnings(), 3);
        // a ring of constant range is an arc: split into chords, fused nowhere
        assert!(st.scan_segments >= 1);
    }

    #[test]
    fn latest_revisions_keeps_newest_and_drops_retired() {
        let seg = crate::Segment::from_coords(0.0, 0.0, 1.0, 0.0);
        let m = |id, revision| MapSegment {
            id,
            revision,
            segment: seg,
            observations: 1,
            points: 2,
            residual: 0.0,
            seen_from_left: false,
        };
        let out = latest_revisions(&[m(1, 0), m(2, 0), m(1, 1), m(3, 0)], &[2]);
        assert_eq!(
            out.iter().map(|x| (x.id, x.revision)).collect::<Vec<_>>(),
            vec![(1, 1), (3, 0)]
        );
    }
}
