//! Conversions between library types and wire records.

use geometry::{Label, Segment};
use wire::{WireSegment, NO_LABEL};

pub fn label_to_wire(label: Option<Label>) -> u8 {
    label.map(|l| l.index() as u8).unwrap_or(NO_LABEL)
}

pub fn label_from_wire(code: u8) -> Option<Label> {
    Label::from_index(code as usize)
}

pub fn wire_segment(id: u64, revision: u32, s: &Segment) -> WireSegment {
    WireSegment {
        id,
        revision,
        x1: s.a.x,
        y1: s.a.y,
        x2: s.b.x,
        y2: s.b.y,
        ..Default::default()
    }
}

pub fn segment_of(w: &WireSegment) -> Segment {
    Segment::from_coords(w.x1, w.y1, w.x2, w.y2)
}

pub fn segment_from_geom(g: &[f64; 4]) -> Segment {
    Segment::from_coords(g[0], g[1], g[2], g[3])
}

pub fn geom_of(s: &Segment) -> [f64; 4] {
    [s.a.x, s.a.y, s.b.x, s.b.y]
}
