//! Planar geometry for lintel: poses, points, line segments, and (in their own
//! modules) line extraction from laser scans and the fused segment map.
//!
//! This crate knows nothing of the bus, of MCAP or of classification.

pub use nalgebra::{Isometry2, Point2, Vector2};

mod segment;
pub use segment::{Pose2, Segment};

mod label;
pub use label::{Label, ParseLabelError};

pub mod line;
pub use line::{Line, LineFit, Moments};

pub mod extraction;
pub use extraction::{ExtractionSummary, LineExtractor, ScanSegment, SplitAndMergeParams};

pub mod segment_map;
pub use segment_map::{
    scan_segment_from_segment, MapSegment, SegmentMap, SegmentMapParams, SegmentMapStats,
};

pub mod segmenter;
pub use segmenter::{
    latest_revisions, PoseCheckParams, ScanRef, Segmenter, SegmenterParams, SegmenterProfile,
    SegmenterStats,
};

pub mod coverage;
pub use coverage::{
    coverage_by_range, coverage_of, point_coverage, point_hits, Coverage, PointHit,
};
