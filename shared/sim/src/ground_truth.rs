//! Ground truth of a simulated building: its labelled primitives, the JSON
//! form carried on the `/ground_truth` channel, and the labelling of
//! segments extracted from scans.
//!
//! # Labelling rule ([`label_segment`])
//! An extracted segment `s` takes the label of the primitive `p` that it
//! overlaps most, where `p` counts only if
//! - `p` is collinear with `s`: the angle between them is at most
//!   [`MAX_ANGLE_DEG`] (15°), and both ends of the overlapping part of `s`
//!   lie within `tolerance` of `p`'s line ([`DEFAULT_TOLERANCE`] = 5 cm);
//! - the overlap — `s` projected on `p`, clipped to `p` — covers at least
//!   [`MIN_OVERLAP_SHARE`] (50 %) of the length of `s`.
//!
//! Ties go to the primitive closer to `s`. Candidates come from an R-tree of
//! primitive bounding boxes, so labelling is logarithmic in the map size.
//!
//! # Scoring every segment ([`label_by_length`])
//! A segment that spans several primitives (a corner, a door and the wall
//! beside it, clutter) takes the label that covers most of its length:
//! each collinear primitive within `tolerance` covers the part of `s` that
//! projects on it, and the lengths add up per label. Only a segment that no
//! primitive covers at all stays unscored.

use std::sync::OnceLock;

use geometry::{Label, Point2, Segment};
use rstar::primitives::{GeomWithData, Rectangle};
use rstar::{RTree, AABB};
use serde_json::{json, Value};

use crate::building::{Building, Primitive, PrimitiveKind};

/// Default perpendicular tolerance of [`label_segment`], metres.
pub const DEFAULT_TOLERANCE: f64 = 0.05;
/// Smallest share of a segment's length that must overlap its primitive.
pub const MIN_OVERLAP_SHARE: f64 = 0.5;
/// Largest angle between a segment and its primitive, degrees.
pub const MAX_ANGLE_DEG: f64 = 15.0;

/// Topic, schema name and JSON schema of the ground-truth channel.
pub const TOPIC: &str = "/ground_truth";
pub const SCHEMA_NAME: &str = "lintel.GroundTruth";
pub const JSON_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "lintel.GroundTruth",
  "description": "Labelled line primitives of a simulated building (metres, map frame).",
  "type": "object",
  "required": ["seed", "params", "primitives"],
  "properties": {
    "seed": {"type": "integer", "minimum": 0},
    "params": {"type": "object"},
    "primitives": {
      "type": "array",
      "items": {
        "type": "object",
        "required": ["id", "label", "kind", "x1", "y1", "x2", "y2"],
        "properties": {
          "id": {"type": "string", "pattern": "^p[0-9]+$"},
          "label": {"enum": ["door", "wall", "other"]},
          "kind": {"enum": ["closed_door", "open_door_leaf", "door_frame", "open_door_edge", "wall", "room_wall", "pillar", "radiator", "cabinet", "bin", "person", "glass"]},
          "x1": {"type": "number"}, "y1": {"type": "number"},
          "x2": {"type": "number"}, "y2": {"type": "number"}
        }
      }
    }
  }
}"#;

/// A malformed ground-truth document.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GroundTruthError {
    #[error("ground truth: field '{0}' is missing or has the wrong type")]
    Field(&'static str),
    #[error("ground truth: primitive {index}: {reason}")]
    Primitive { index: usize, reason: String },
}

type IndexEntry = GeomWithData<Rectangle<[f64; 2]>, usize>;

/// The labelled primitives of one simulated building.
#[derive(Debug, Clone)]
pub struct GroundTruth {
    pub seed: u64,
    /// The parameters the building (and recording) was made with.
    pub params: Value,
    pub primitives: Vec<Primitive>,
    index: OnceLock<RTree<IndexEntry>>,
}

impl GroundTruth {
    pub fn new(seed: u64, params: Value, primitives: Vec<Primitive>) -> Self {
        GroundTruth {
            seed,
            params,
            primitives,
            index: OnceLock::new(),
        }
    }

    pub fn from_building(building: &Building, seed: u64, params: Value) -> Self {
        Self::new(seed, params, building.primitives.clone())
    }

    /// The document of the `/ground_truth` channel.
    pub fn to_json(&self) -> Value {
        let prims: Vec<Value> = self
            .primitives
            .iter()
            .map(|p| {
                json!({
                    "id": format!("p{}", p.id),
                    "label": p.label.as_str(),
                    "kind": p.kind.as_str(),
                    "x1": p.segment.a.x, "y1": p.segment.a.y,
                    "x2": p.segment.b.x, "y2": p.segment.b.y,
                })
            })
            .collect();
        json!({"seed": self.seed, "params": self.params, "primitives": prims})
    }

    pub fn from_json(v: &Value) -> Result<Self, GroundTruthError> {
        let seed = v
            .get("seed")
            .and_then(Value::as_u64)
            .ok_or(GroundTruthError::Field("seed"))?;
        let params = v
            .get("params")
            .filter(|p| p.is_object())
            .cloned()
            .ok_or(GroundTruthError::Field("params"))?;
        let arr = v
            .get("primitives")
            .and_then(Value::as_array)
            .ok_or(GroundTruthError::Field("primitives"))?;
        let mut primitives = Vec::with_capacity(arr.len());
        for (index, p) in arr.iter().enumerate() {
            let bad = |reason: String| GroundTruthError::Primitive { index, reason };
            let text = |k: &str| {
                p.get(k)
                    .and_then(Value::as_str)
                    .ok_or_else(|| bad(format!("field '{k}' is missing or not a string")))
            };
            let num = |k: &str| {
                p.get(k)
                    .and_then(Value::as_f64)
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| bad(format!("field '{k}' is missing or not a finite number")))
            };
            let id_text = text("id")?;
            let id = id_text
                .strip_prefix('p')
                .and_then(|d| d.parse::<u32>().ok())
                .ok_or_else(|| bad(format!("id '{id_text}' is not of the form p<number>")))?;
            let label_text = text("label")?;
            let label: Label = label_text
                .parse()
                .map_err(|e: geometry::ParseLabelError| bad(e.to_string()))?;
            let kind_text = text("kind")?;
            let kind = PrimitiveKind::parse(kind_text)
                .ok_or_else(|| bad(format!("'{kind_text}' is not a primitive kind")))?;
            let segment = Segment::from_coords(num("x1")?, num("y1")?, num("x2")?, num("y2")?);
            primitives.push(Primitive {
                id,
                label,
                kind,
                segment,
            });
        }
        Ok(GroundTruth::new(seed, params, primitives))
    }

    /// Number of primitives per label, indexed by [`Label::index`].
    pub fn label_counts(&self) -> [usize; 3] {
        let mut c = [0; 3];
        for p in &self.primitives {
            c[p.label.index()] += 1;
        }
        c
    }

    fn index(&self) -> &RTree<IndexEntry> {
        self.index.get_or_init(|| {
            let entries = self
                .primitives
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let s = &p.segment;
                    GeomWithData::new(Rectangle::from_corners([s.a.x, s.a.y], [s.b.x, s.b.y]), i)
                })
                .collect();
            RTree::bulk_load(entries)
        })
    }
}

/// The label covering most of `s`'s length, and the share of its length
/// that label covers (module docs); `None` when no primitive covers any of it.
pub fn label_by_length(gt: &GroundTruth, s: &Segment, tolerance: f64) -> Option<(Label, f64)> {
    let mut cover = [0.0f64; 3];
    for_each_overlap(gt, s, tolerance, |i, share, _| {
        cover[gt.primitives[i].label.index()] += share;
    });
    let best = (0..3).fold(0, |b, k| if cover[k] > cover[b] { k } else { b });
    (cover[best] > 0.0).then(|| (Label::ALL[best], cover[best].min(1.0)))
}

/// Calls `f(primitive, share of s it covers, distance)` for every primitive
/// collinear with `s` within `tolerance` that overlaps it.
fn for_each_overlap(
    gt: &GroundTruth,
    s: &Segment,
    tolerance: f64,
    mut f: impl FnMut(usize, f64, f64),
) {
    let len = s.length();
    if len.is_nan() || len <= 0.0 || !s.is_finite() {
        return;
    }
    let tol = tolerance.max(0.0);
    let env = AABB::from_corners(
        [s.a.x.min(s.b.x) - tol, s.a.y.min(s.b.y) - tol],
        [s.a.x.max(s.b.x) + tol, s.a.y.max(s.b.y) + tol],
    );
    let max_angle = MAX_ANGLE_DEG.to_radians();
    for e in gt.index().locate_in_envelope_intersecting(&env) {
        let i = e.data;
        let p = &gt.primitives[i].segment;
        let plen = p.length();
        if plen == 0.0 || s.angle_to(p) > max_angle {
            continue;
        }
        let (ta, tb) = (p.project(&s.a), p.project(&s.b));
        let (lo, hi) = (ta.min(tb).max(0.0), ta.max(tb).min(plen));
        if hi <= lo {
            continue;
        }
        // ends of the overlapping part of s, by linear interpolation along s
        let at = |t: f64| -> Point2<f64> {
            let f = if (tb - ta).abs() > 0.0 {
                (t - ta) / (tb - ta)
            } else {
                0.0
            };
            s.a + (s.b - s.a) * f
        };
        let d = p
            .signed_line_distance(&at(lo))
            .abs()
            .max(p.signed_line_distance(&at(hi)).abs());
        if d > tol {
            continue;
        }
        // share of s whose projection falls on p
        f(i, ((hi - lo) / (tb - ta).abs().max(1e-12)).min(1.0), d);
    }
}

/// The label of an extracted segment by the rule in the module docs:
/// `(label, index into gt.primitives, overlap share in [0, 1])`, or `None`
/// when no primitive overlaps enough.
pub fn label_segment(gt: &GroundTruth, s: &Segment, tolerance: f64) -> Option<(Label, usize, f64)> {
    let mut best: Option<(usize, f64, f64)> = None; // (index, share, distance)
    for_each_overlap(gt, s, tolerance, |i, share, d| {
        let better = match best {
            None => true,
            Some((_, bs, bd)) => share > bs + 1e-12 || ((share - bs).abs() <= 1e-12 && d < bd),
        };
        if better {
            best = Some((i, share, d));
        }
    });
    best.filter(|&(_, share, _)| share >= MIN_OVERLAP_SHARE)
        .map(|(i, share, _)| (gt.primitives[i].label, i, share))
}
