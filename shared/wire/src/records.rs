//! The feature map's records, typed: one type per tag ([`SegmentRecord`],
//! [`RelationRecord`], [`LineRecord`], [`CorridorRecord`]), each written to
//! and read from the one flat [`FeatureRecord`] layout a batch is a slice
//! of. Which slot holds what is said here once; nothing else reads a
//! record's `values` by position. A segment record carries its
//! [`SegmentIdentity`], the one form of "which segment, where" that the
//! feature builder, the decoder and the map workers share.

use crate::{record_flag, record_tag, FeatureRecord, NO_LABEL};

/// "None" in a record's id fields.
const NONE: u64 = u64::MAX;

/// Slots of [`FeatureRecord::values`] in a segment record.
mod segment_slot {
    pub const LENGTH: usize = 0;
    pub const ORIENTATION: usize = 1;
    pub const DEPTH: usize = 2;
    pub const ANGLE_TO_LINE: usize = 3;
    pub const ANGLE_TO_CORRIDOR: usize = 4;
    pub const SINGLE_ALIGNED: usize = 5;
    pub const SHARP_TURN: usize = 6;
    pub const NEIGHBOURS: usize = 7;
    pub const LINE_POSITION: usize = 8;
    pub const RUN_LENGTH: usize = 9;
}

/// Slots of [`FeatureRecord::values`] in a line record.
mod line_slot {
    pub const LENGTH: usize = 0;
    pub const ALIGNED_LENGTH: usize = 1;
    pub const CORRIDOR: usize = 2;
    pub const CORRIDOR_SIDE: usize = 3;
}

/// Slots of [`FeatureRecord::values`] in a corridor record.
mod corridor_slot {
    pub const LINE_0: usize = 0;
    pub const LINE_1: usize = 1;
    pub const DIRECTION_X: usize = 2;
    pub const DIRECTION_Y: usize = 3;
    pub const WIDTH: usize = 4;
    pub const OVERLAP: usize = 5;
}

/// `None` travels as `NaN`.
fn nan_or(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

fn unless_nan(v: f64) -> Option<f64> {
    (!v.is_nan()).then_some(v)
}

/// Which segment a record is, where it lies and what travels with it past
/// the classifier: its id and revision, its ground truth, whether it is in
/// the core of a corridor partition, the side its laser saw, its end
/// points. The feature builder writes it into every [`SegmentRecord`],
/// `feature_records::decode` gives it back for each segment, and a map
/// worker copies it into its labels; the classifier itself is given the
/// geometry and the features only, never `truth`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentIdentity {
    pub id: u64,
    pub revision: u32,
    /// Ground-truth label (`geometry::Label as u8`) or [`NO_LABEL`].
    pub truth: u8,
    /// In a corridor partition: the segment is in its core (the worker's
    /// answer for it counts); otherwise it is halo context. A whole map's
    /// segments are all core.
    pub core: bool,
    /// Its laser saw it from the left of `ends` in their order.
    pub seen_from_left: bool,
    /// End points: x1, y1, x2, y2.
    pub ends: [f64; 4],
}

/// A segment with its geometry and scalar features.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentRecord {
    pub identity: SegmentIdentity,
    /// The id of its wall line.
    pub line: Option<u64>,
    pub length: f64,
    pub orientation: f64,
    /// Signed distance to its wall line.
    pub depth: Option<f64>,
    pub angle_to_line: Option<f64>,
    pub angle_to_corridor: Option<f64>,
    pub single_aligned: bool,
    pub sharp_turn: bool,
    pub neighbours: u32,
    /// Its place along its wall line.
    pub line_position: Option<usize>,
    pub run_length: f64,
}

/// A pair relation between two segments.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RelationRecord {
    pub a: u64,
    pub b: u64,
    /// Index of the relation kind in `features::RelationKind::ALL`.
    pub kind: u32,
}

/// A wall line: aligned segments along one infinite line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineRecord {
    pub id: u64,
    pub centroid: [f64; 2],
    /// Unit direction.
    pub direction: [f64; 2],
    pub length: f64,
    pub aligned_length: f64,
    /// The id of the corridor it bounds.
    pub corridor: Option<u64>,
    pub corridor_side: i8,
}

/// A corridor: two facing wall lines.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorridorRecord {
    pub id: u64,
    pub lines: [u64; 2],
    pub direction: [f64; 2],
    pub width: f64,
    pub overlap: f64,
}

/// A record, typed by its tag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Record {
    Segment(SegmentRecord),
    Relation(RelationRecord),
    Line(LineRecord),
    Corridor(CorridorRecord),
    /// A tag this build does not know (a newer producer): skipped.
    Unknown(u32),
}

impl FeatureRecord {
    /// The record as the type of its tag.
    pub fn typed(&self) -> Record {
        let v = &self.values;
        match self.tag {
            record_tag::SEGMENT => {
                use segment_slot as s;
                Record::Segment(SegmentRecord {
                    identity: SegmentIdentity {
                        id: self.a,
                        revision: self.revision,
                        truth: u8::try_from(self.kind).unwrap_or(NO_LABEL),
                        core: self.flags & record_flag::CORE != 0,
                        seen_from_left: self.flags & record_flag::SEEN_FROM_LEFT != 0,
                        ends: self.geom,
                    },
                    line: (self.b != NONE).then_some(self.b),
                    length: v[s::LENGTH],
                    orientation: v[s::ORIENTATION],
                    depth: unless_nan(v[s::DEPTH]),
                    angle_to_line: unless_nan(v[s::ANGLE_TO_LINE]),
                    angle_to_corridor: unless_nan(v[s::ANGLE_TO_CORRIDOR]),
                    single_aligned: v[s::SINGLE_ALIGNED] != 0.0,
                    sharp_turn: v[s::SHARP_TURN] != 0.0,
                    neighbours: v[s::NEIGHBOURS] as u32,
                    line_position: unless_nan(v[s::LINE_POSITION]).map(|p| p as usize),
                    run_length: v[s::RUN_LENGTH],
                })
            }
            record_tag::RELATION => Record::Relation(RelationRecord {
                a: self.a,
                b: self.b,
                kind: self.kind,
            }),
            record_tag::LINE => Record::Line(LineRecord {
                id: self.a,
                centroid: [self.geom[0], self.geom[1]],
                direction: [self.geom[2], self.geom[3]],
                length: v[line_slot::LENGTH],
                aligned_length: v[line_slot::ALIGNED_LENGTH],
                corridor: line_corridor(v[line_slot::CORRIDOR]),
                corridor_side: v[line_slot::CORRIDOR_SIDE] as i8,
            }),
            record_tag::CORRIDOR => {
                use corridor_slot as c;
                Record::Corridor(CorridorRecord {
                    id: self.a,
                    lines: [v[c::LINE_0] as u64, v[c::LINE_1] as u64],
                    direction: [v[c::DIRECTION_X], v[c::DIRECTION_Y]],
                    width: v[c::WIDTH],
                    overlap: v[c::OVERLAP],
                })
            }
            other => Record::Unknown(other),
        }
    }

    /// The corridor of a line record, without decoding the rest (the
    /// partitioner gathers a corridor partition's corridors from its lines).
    pub fn line_corridor(&self) -> Option<u64> {
        (self.tag == record_tag::LINE)
            .then(|| line_corridor(self.values[line_slot::CORRIDOR]))
            .flatten()
    }
}

/// A line's corridor travels as its id, −1 for none.
fn line_corridor(v: f64) -> Option<u64> {
    (v >= 0.0).then_some(v as u64)
}

impl From<SegmentRecord> for FeatureRecord {
    fn from(r: SegmentRecord) -> FeatureRecord {
        use segment_slot as s;
        let mut values = [0.0; 10];
        values[s::LENGTH] = r.length;
        values[s::ORIENTATION] = r.orientation;
        values[s::DEPTH] = nan_or(r.depth);
        values[s::ANGLE_TO_LINE] = nan_or(r.angle_to_line);
        values[s::ANGLE_TO_CORRIDOR] = nan_or(r.angle_to_corridor);
        values[s::SINGLE_ALIGNED] = r.single_aligned as u8 as f64;
        values[s::SHARP_TURN] = r.sharp_turn as u8 as f64;
        values[s::NEIGHBOURS] = r.neighbours as f64;
        values[s::LINE_POSITION] = nan_or(r.line_position.map(|p| p as f64));
        values[s::RUN_LENGTH] = r.run_length;
        let id = r.identity;
        FeatureRecord {
            tag: record_tag::SEGMENT,
            kind: id.truth as u32,
            flags: if id.core { record_flag::CORE } else { 0 }
                | if id.seen_from_left {
                    record_flag::SEEN_FROM_LEFT
                } else {
                    0
                },
            revision: id.revision,
            a: id.id,
            b: r.line.unwrap_or(NONE),
            geom: id.ends,
            values,
        }
    }
}

impl From<RelationRecord> for FeatureRecord {
    fn from(r: RelationRecord) -> FeatureRecord {
        FeatureRecord {
            tag: record_tag::RELATION,
            kind: r.kind,
            a: r.a,
            b: r.b,
            ..Default::default()
        }
    }
}

impl From<LineRecord> for FeatureRecord {
    fn from(r: LineRecord) -> FeatureRecord {
        let mut values = [0.0; 10];
        values[line_slot::LENGTH] = r.length;
        values[line_slot::ALIGNED_LENGTH] = r.aligned_length;
        values[line_slot::CORRIDOR] = r.corridor.map(|c| c as f64).unwrap_or(-1.0);
        values[line_slot::CORRIDOR_SIDE] = r.corridor_side as f64;
        FeatureRecord {
            tag: record_tag::LINE,
            a: r.id,
            geom: [r.centroid[0], r.centroid[1], r.direction[0], r.direction[1]],
            values,
            ..Default::default()
        }
    }
}

impl From<CorridorRecord> for FeatureRecord {
    fn from(r: CorridorRecord) -> FeatureRecord {
        use corridor_slot as c;
        let mut values = [0.0; 10];
        values[c::LINE_0] = r.lines[0] as f64;
        values[c::LINE_1] = r.lines[1] as f64;
        values[c::DIRECTION_X] = r.direction[0];
        values[c::DIRECTION_Y] = r.direction[1];
        values[c::WIDTH] = r.width;
        values[c::OVERLAP] = r.overlap;
        FeatureRecord {
            tag: record_tag::CORRIDOR,
            a: r.id,
            values,
            ..Default::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_record_type_round_trips_through_the_flat_layout() {
        let segment = SegmentRecord {
            identity: SegmentIdentity {
                id: 7,
                revision: 3,
                truth: 1,
                core: true,
                seen_from_left: true,
                ends: [0.0, 1.0, 2.0, 3.0],
            },
            line: Some(4),
            length: 2.5,
            orientation: 0.3,
            depth: None,
            angle_to_line: Some(0.01),
            angle_to_corridor: None,
            single_aligned: true,
            sharp_turn: false,
            neighbours: 2,
            line_position: Some(5),
            run_length: 2.5,
        };
        let halo = SegmentRecord {
            identity: SegmentIdentity {
                core: false,
                seen_from_left: false,
                truth: NO_LABEL,
                ..segment.identity
            },
            line: None,
            line_position: None,
            depth: Some(-0.2),
            ..segment
        };
        let records = [
            Record::Segment(segment),
            Record::Segment(halo),
            Record::Relation(RelationRecord {
                a: 7,
                b: 9,
                kind: 2,
            }),
            Record::Line(LineRecord {
                id: 4,
                centroid: [1.0, 2.0],
                direction: [0.0, 1.0],
                length: 10.0,
                aligned_length: 8.0,
                corridor: Some(0),
                corridor_side: -1,
            }),
            Record::Line(LineRecord {
                id: 5,
                centroid: [1.0, 2.0],
                direction: [1.0, 0.0],
                length: 1.0,
                aligned_length: 1.0,
                corridor: None,
                corridor_side: 0,
            }),
            Record::Corridor(CorridorRecord {
                id: 0,
                lines: [4, 6],
                direction: [0.0, 1.0],
                width: 2.1,
                overlap: 9.5,
            }),
        ];
        for r in records {
            let flat: FeatureRecord = match r {
                Record::Segment(s) => s.into(),
                Record::Relation(s) => s.into(),
                Record::Line(s) => s.into(),
                Record::Corridor(s) => s.into(),
                Record::Unknown(_) => unreachable!(),
            };
            assert_eq!(flat.typed(), r);
        }
        let line: FeatureRecord = match records[3] {
            Record::Line(l) => l.into(),
            _ => unreachable!(),
        };
        assert_eq!(line.line_corridor(), Some(0));
        let segment: FeatureRecord = segment.into();
        assert_eq!(segment.line_corridor(), None, "only a line has a corridor");
        let unknown = FeatureRecord {
            tag: 99,
            ..Default::default()
        };
        assert_eq!(unknown.typed(), Record::Unknown(99));
    }
}
