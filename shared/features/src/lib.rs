//! The features and relations of the paper's Table 2, computed over the line
//! segments of a map (in metres).
//!
//! * per segment: length, depth (signed distance to the nearest wall line,
//!   positive away from the side the wall was seen from, or the corridor), angle to its line and to the corridor,
//!   `SingleAligned`, `SharpTurn`;
//! * relations between *near* pairs only (the composite individuals `ab`):
//!   `Neighbours`, `Aligned`, `Consecutive`, `NextAligned`/`PreviousAligned`;
//! * lines (aggregates of aligned segments: one wall side of a corridor) with
//!   `PartOf`, `StartLine`, `EndLine`, and corridors (pairs of facing lines).
//!
//! Everything is local: a uniform grid over segment boxes finds the candidate
//! pairs, so a map of n segments costs O(n log n) (one sort) and memory O(n).
//! Every threshold lives in [`FeatureParams`]; the README gives each
//! definition and the agreement with the radish-rm relations.

pub mod crosscheck;
mod grid;
pub mod synthetic;

use geometry::{Point2, Segment, Vector2};
use grid::{bbox, SegmentGrid};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
#[cfg(test)]
use std::collections::HashSet;

/// Thresholds of every feature, in metres and radians.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FeatureParams {
    /// `Neighbours`: the nearest endpoints are at most this far apart.
    pub neighbour_max_distance: f64,
    /// `Neighbours` only between segments of the same line (or without one),
    /// as in the radish-rm facts: a corridor's two sides are not neighbours.
    pub neighbours_within_line: bool,
    /// `Aligned`: angle between the two segments at most this.
    pub aligned_max_angle: f64,
    /// `Aligned`: the shorter segment's midpoint at most this far from the
    /// longer segment's line (recessed doors stay aligned with their wall).
    pub aligned_max_offset: f64,
    /// `Aligned`: the segments themselves at most this far apart (near pairs
    /// only; this also bounds every neighbourhood search).
    pub aligned_max_gap: f64,
    /// A group of aligned segments is a line when its segments add up to at
    /// least this length.
    pub line_min_length: f64,
    /// A line of a single segment must be at least this long (a lone piece of
    /// clutter parallel to a wall is not a wall side).
    pub line_single_min_length: f64,
    /// Groups of aligned segments on one straight wall are joined across a
    /// gap of up to this length.
    pub line_join_gap: f64,
    /// A segment outside every line (a door frame, clutter) is `PartOf` the
    /// line of the nearest line segment within this distance.
    pub line_assign_radius: f64,
    /// ... and failing that, within this distance.
    pub line_assign_far_radius: f64,
    /// Depth and angle to the line are measured against the line's wall
    /// segments whose midpoints lie within this distance along the line.
    pub depth_window: f64,
    /// Segments shorter than this do not shape a line's local fit.
    pub wall_min_length: f64,
    /// The local fit is the wall's surface: of the wall segments near a
    /// point, those within this distance across the line of the offset that
    /// most of their length shares. Clutter standing in front of a wall
    /// (radiators, cabinets) and doors recessed behind it are aligned with
    /// it too, and a fit through all of them would move the wall off its
    /// surface, so that the wall itself reads as recessed. 0: every wall
    /// segment near the point shapes the fit.
    pub wall_surface_band: f64,
    /// How the surface's offset is voted: by the length each wall segment
    /// has *inside* the window (true), or by the whole length of the wall
    /// segments whose midpoints lie in it (false, the default). With
    /// midpoints, a long wall just past the window's end has no vote, and
    /// where doors are wide and close together their recessed offset can
    /// outvote the wall they are set in, which then reads as proud of them.
    /// Off by default: session 21's rule compared both and kept midpoints
    /// (`eval/RESULTS.md`), because the default model learned with the
    /// vote scored 0.1 points lower on its inner criterion.
    pub wall_surface_vote_by_overlap: bool,
    /// `SingleAligned`: angle to its line at most this.
    pub single_aligned_max_angle: f64,
    /// `SharpTurn`: has a neighbour and its angle to its line is at least this.
    pub sharp_turn_min_angle: f64,
    /// Corridors: two lines facing each other at a distance in
    /// `[corridor_min_width, corridor_max_width]`, at most
    /// `corridor_max_angle` apart, overlapping by at least
    /// `corridor_min_overlap` along their direction.
    pub corridor_min_width: f64,
    pub corridor_max_width: f64,
    pub corridor_max_angle: f64,
    pub corridor_min_overlap: f64,
    /// Which way a seen segment (and so its line) runs: see
    /// [`ViewOrientation`].
    pub view_orientation: ViewOrientation,
}

/// Which way each segment of a map with a view (lintel's segmenter's) is
/// turned before its lines are found and ordered: a line's direction
/// decides which member is `StartLine` and which `EndLine`, and which
/// neighbour is `NextAligned` rather than `PreviousAligned`. A map read
/// from a file keeps its own end-point order whatever this says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ViewOrientation {
    /// As a line fit orients it: along +x, or +y when steeper than 45°.
    /// It depends on the map's axes, so the same building drawn in another
    /// frame gets other features (session 23 found 6-8 of office.mcap's 213
    /// labels change with the frame).
    Axes,
    /// With the side the laser saw on its left (as the segmenter emits it):
    /// the two walls of a corridor run opposite ways.
    SeenLeft,
    /// With the map's centre (the length-weighted mean of the segments'
    /// midpoints) on its left: both walls of a corridor that does not cross
    /// the centre run the same way, as the robot's travel orders
    /// radish-rm's, and nothing depends on the frame.
    #[default]
    CentreLeft,
}

impl Default for FeatureParams {
    fn default() -> Self {
        FeatureParams {
            neighbour_max_distance: 0.4,
            neighbours_within_line: true,
            aligned_max_angle: 0.15,
            aligned_max_offset: 0.5,
            aligned_max_gap: 1.5,
            line_min_length: 3.0,
            line_join_gap: 6.0,
            line_single_min_length: 6.0,
            line_assign_radius: 1.5,
            line_assign_far_radius: 3.0,
            depth_window: 5.0,
            wall_min_length: 0.3,
            wall_surface_band: 0.05,
            wall_surface_vote_by_overlap: false,
            single_aligned_max_angle: 0.15,
            sharp_turn_min_angle: 1.2,
            corridor_min_width: 0.8,
            corridor_max_width: 3.5,
            corridor_max_angle: 0.2,
            corridor_min_overlap: 2.0,
            view_orientation: ViewOrientation::default(),
        }
    }
}

/// Features of one segment (same index as the input slice).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentFeatures {
    pub length: f64,
    /// Orientation of the undirected segment in `[0, π)`.
    pub orientation: f64,
    /// The line it is `PartOf`, if any.
    pub line: Option<usize>,
    /// Position in its line's order (0 = `StartLine`).
    pub line_position: Option<usize>,
    /// Signed perpendicular distance of the midpoint to its line's local fit,
    /// positive away from the line's open side: the side its segments were
    /// seen from (see [`build_features_seen`]), else the corridor it bounds
    /// (with neither: positive on the right of the line's direction).
    pub depth: Option<f64>,
    /// Angle to its line's local direction, in `[0, π/2]`.
    pub angle_to_line: Option<f64>,
    /// Angle to the direction of the corridor its line bounds, in `[0, π/2]`.
    pub angle_to_corridor: Option<f64>,
    pub single_aligned: bool,
    pub sharp_turn: bool,
    /// Number of `Neighbours` relations it takes part in.
    pub neighbours: u32,
    /// Total length of the run of touching collinear segments it belongs to
    /// (itself alone: its length). A wall or door that a segmenter cut into
    /// pieces is measured whole (see [`RUN_MAX_GAP`]).
    pub run_length: f64,
}

/// Two segments continue each other in one run when their nearest ends are
/// at most this far apart (m), their directions within [`RUN_MAX_ANGLE`] and
/// each one's ends within [`RUN_MAX_OFFSET`] of the other's line: the pieces
/// a line extractor leaves when it cuts one straight surface. Fixed in
/// advance, tighter than a door frame's step (5-25 cm) so that a recessed
/// door never joins its wall.
pub const RUN_MAX_GAP: f64 = 0.05;
pub const RUN_MAX_ANGLE: f64 = 0.05;
pub const RUN_MAX_OFFSET: f64 = 0.03;

/// Whether `s` and `t` continue each other (see [`RUN_MAX_GAP`]).
pub fn continues(s: &Segment, t: &Segment) -> bool {
    collinear_within(s, t, RUN_MAX_GAP, RUN_MAX_ANGLE, RUN_MAX_OFFSET)
}

/// Whether the nearest ends of `s` and `t` are at most `gap` apart, their
/// directions within `angle` (radians), and each one's ends within `offset`
/// of the other's line.
pub fn collinear_within(s: &Segment, t: &Segment, gap: f64, angle: f64, offset: f64) -> bool {
    s.endpoint_distance(t) <= gap
        && s.angle_to(t) <= angle
        && [t.a, t.b]
            .iter()
            .all(|q| s.signed_line_distance(q).abs() <= offset)
        && [s.a, s.b]
            .iter()
            .all(|q| t.signed_line_distance(q).abs() <= offset)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum RelationKind {
    /// Nearest endpoints close (symmetric, stored once with `a < b`).
    Neighbours,
    /// Near, parallel and collinear (symmetric, stored once with `a < b`).
    Aligned,
    /// `b` comes right after `a` along their line (no other start point between).
    Consecutive,
    /// `b` is the first segment after `a` along their line aligned with `a`.
    NextAligned,
    /// `b` is the last segment before `a` along their line aligned with `a`.
    PreviousAligned,
}

impl RelationKind {
    pub const ALL: [RelationKind; 5] = [
        RelationKind::Neighbours,
        RelationKind::Aligned,
        RelationKind::Consecutive,
        RelationKind::NextAligned,
        RelationKind::PreviousAligned,
    ];
    pub fn name(self) -> &'static str {
        match self {
            RelationKind::Neighbours => "Neighbours",
            RelationKind::Aligned => "Aligned",
            RelationKind::Consecutive => "Consecutive",
            RelationKind::NextAligned => "NextAligned",
            RelationKind::PreviousAligned => "PreviousAligned",
        }
    }
}

/// A relation between two segments (indices into the input slice).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Relation {
    pub a: usize,
    pub b: usize,
    pub kind: RelationKind,
}

/// A wall line: the aggregate of aligned segments forming one wall side
/// (not `geometry::Line`, an infinite line).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WallLine {
    /// Every segment `PartOf` the line, in order along `direction` (by the
    /// first endpoint along it).
    pub members: Vec<usize>,
    /// `StartLine` and `EndLine`: the first and last member.
    pub start: usize,
    pub end: usize,
    /// Unit direction (the length-weighted mean of its aligned segments,
    /// pointing the way most of them point).
    pub direction: Vector2<f64>,
    /// Length-weighted centroid of its aligned segments.
    pub centroid: Point2<f64>,
    /// Extent of its members along `direction`.
    pub length: f64,
    /// Total length of its aligned (wall-forming) segments.
    pub aligned_length: f64,
    /// The corridor it bounds, if any.
    pub corridor: Option<usize>,
    /// `+1` if that corridor lies on the left of `direction`, `-1` on the right.
    pub corridor_side: i8,
}

/// A corridor: two lines facing each other.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Corridor {
    pub lines: [usize; 2],
    /// Unit direction (that of `lines[0]`).
    pub direction: Vector2<f64>,
    /// Overlap-weighted mean distance between the two lines.
    pub width: f64,
    /// Length along which the two lines face each other.
    pub overlap: f64,
}

/// All features of a map; every index refers to the input segment slice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureMap {
    pub segments: Vec<SegmentFeatures>,
    pub relations: Vec<Relation>,
    pub lines: Vec<WallLine>,
    pub corridors: Vec<Corridor>,
}

impl FeatureMap {
    pub fn count(&self, kind: RelationKind) -> usize {
        self.relations.iter().filter(|r| r.kind == kind).count()
    }
    pub fn relations_of(&self, kind: RelationKind) -> impl Iterator<Item = &Relation> {
        self.relations.iter().filter(move |r| r.kind == kind)
    }
}

/// The run of touching collinear pieces each segment belongs to (see
/// [`continues`]), as the smallest index of the run's segments: a segment
/// alone is its own run. Pieces of different `groups` never join, and a
/// degenerate segment (zero length, not finite) is always alone.
pub fn runs_of(segments: &[Segment], groups: Option<&[u32]>) -> Vec<usize> {
    let n = segments.len();
    let groups = groups.filter(|g| g.len() == n);
    let usable_idx: Vec<usize> = (0..n)
        .filter(|&i| segments[i].is_finite() && segments[i].length() > 0.0)
        .collect();
    let usable: Vec<Segment> = usable_idx.iter().map(|&i| segments[i]).collect();
    let grid = SegmentGrid::build(&usable, 1.0);
    let mut runs = UnionFind::new(n);
    let mut buf = Vec::new();
    for &i in &usable_idx {
        grid.near_box(bbox(&segments[i]), RUN_MAX_GAP, &mut buf);
        for &uj in buf.iter() {
            let j = usable_idx[uj as usize];
            if j > i && groups.is_none_or(|g| g[i] == g[j]) && continues(&segments[i], &segments[j])
            {
                runs.union(i, j);
            }
        }
    }
    (0..n).map(|i| runs.find(i)).collect()
}

/// Features and relations of a whole map.
pub fn build_features(segments: &[Segment], params: &FeatureParams) -> FeatureMap {
    build_features_grouped(segments, None, params)
}

/// As [`build_features`], but segments of different `groups` (e.g. the
/// corridors of radish-rm, the `L1` of `L1_7`) are never related, lined up
/// or paired into a corridor together. `groups` must be as long as `segments`
/// (if it is not, it is ignored).
pub fn build_features_grouped(
    segments: &[Segment],
    groups: Option<&[u32]>,
    params: &FeatureParams,
) -> FeatureMap {
    build_features_seen(segments, groups, &[], params)
}

/// As [`build_features_grouped`], knowing which side each segment was seen
/// from: `seen_from_left[i]` says the laser that saw segment `i` stood on the
/// left of `a → b` (lintel's segmenter orients every segment so). A wall
/// line's open side is then the side its segments were seen from, and depth
/// is measured away from it, also where no corridor is found (a corridor
/// wider than `corridor_max_width`, a hall, a room). Without a view (an empty
/// slice, or `false`) the open side is the corridor's, as before.
pub fn build_features_seen(
    segments: &[Segment],
    groups: Option<&[u32]>,
    seen_from_left: &[bool],
    params: &FeatureParams,
) -> FeatureMap {
    let (turned, seen_side) = fit_orientation(segments, seen_from_left, params.view_orientation);
    let segments: &[Segment] = turned.as_deref().unwrap_or(segments);
    let n = segments.len();
    let groups = groups.filter(|g| g.len() == n);
    let same_group = |i: usize, j: usize| groups.is_none_or(|g| g[i] == g[j]);
    let usable: Vec<bool> = segments
        .iter()
        .map(|s| s.is_finite() && s.length() > 0.0)
        .collect();
    let p = sanitize(params);

    // 1. Near pairs from the grid: neighbours and aligned candidates.
    let radius = p
        .aligned_max_gap
        .max(p.neighbour_max_distance)
        .max(p.line_assign_radius);
    let usable_idx: Vec<usize> = (0..n).filter(|&i| usable[i]).collect();
    let usable_segs: Vec<Segment> = usable_idx.iter().map(|&i| segments[i]).collect();
    let grid = SegmentGrid::build(&usable_segs, radius);
    let (near, mut uf) = near_pairs(segments, &usable_idx, &usable_segs, &grid, &same_group, &p);
    let run_length = run_lengths(segments, &usable_idx, &near);

    // 2. Lines: groups of aligned segments, joined across gaps (open doors,
    // clutter) to the collinear group that continues them, and kept as lines
    // when long enough to be a wall side.
    let (mut seg_line, is_core, n_lines) =
        wall_lines_of_groups(segments, &usable_idx, &grid, &mut uf, &same_group, &p);

    // 3. Segments outside every line join the line of the nearest line segment.
    join_nearest_lines(
        segments,
        &usable_idx,
        &grid,
        &is_core,
        &mut seg_line,
        &same_group,
        &p,
    );

    // 4. Line geometry and order.
    let (mut lines, line_position) =
        order_lines(segments, &usable_idx, &seg_line, &is_core, n_lines);

    // 5. Corridors: mutual best pairs of facing lines.
    let corridors = find_corridors(
        segments,
        &usable_idx,
        &seg_line,
        &is_core,
        &mut lines,
        &same_group,
        &p,
    );

    // 6. Per-segment features against the local fit of the line. Its open
    // side: where its segments were seen from (their projected lengths vote),
    // else the corridor's.
    let open_side = open_sides(segments, &usable, &seen_side, &lines);
    let fits: Vec<LocalFit> = lines
        .iter()
        .map(|line| LocalFit::new(line, segments, &is_core, &p))
        .collect();
    let mut feats: Vec<SegmentFeatures> = segments
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let mut f = SegmentFeatures {
                length: if usable[i] { s.length() } else { 0.0 },
                orientation: if usable[i] { s.orientation() } else { 0.0 },
                line: seg_line[i],
                line_position: line_position[i],
                depth: None,
                angle_to_line: None,
                angle_to_corridor: None,
                single_aligned: false,
                sharp_turn: false,
                neighbours: 0,
                run_length: run_length[i],
            };
            if let Some(l) = seg_line[i] {
                let line = &lines[l];
                let (c, d) = fits[l].around(&s.midpoint(), line, p.depth_window);
                let left = Vector2::new(-d.y, d.x);
                let raw = (s.midpoint() - c).dot(&left);
                // Away from the open side; without one, positive on the right.
                let depth = if open_side[l] < 0 { raw } else { -raw };
                f.depth = Some(depth);
                let ang = undirected_angle(&s.direction(), &d);
                f.angle_to_line = Some(ang);
                f.single_aligned = ang <= p.single_aligned_max_angle;
                if let Some(c) = line.corridor {
                    f.angle_to_corridor =
                        Some(undirected_angle(&s.direction(), &corridors[c].direction));
                }
            }
            f
        })
        .collect();

    // 7. Relations.
    let relations = relations_of(
        &near,
        &mut feats,
        &usable,
        &lines,
        &seg_line,
        &line_position,
        &p,
    );

    FeatureMap {
        segments: feats,
        relations,
        lines,
        corridors,
    }
}

/// Each seen segment in the orientation a line fit gives it (as the
/// segmenter emitted segments before it knew sides), and the side it was
/// seen from kept apart (`1`: its left as turned, `-1`: its right, `0`:
/// unknown). So a line's direction, and its order and the asymmetric
/// relations, never depend on which side a wall was seen from. `None`
/// when no segment is seen: the input is used as it is.
fn fit_orientation(
    segments: &[Segment],
    seen_from_left: &[bool],
    how: ViewOrientation,
) -> (Option<Vec<Segment>>, Vec<i8>) {
    let mut seen_side = vec![0i8; segments.len()];
    if !seen_from_left.iter().any(|&s| s) {
        return (None, seen_side);
    }
    let seen = |i: usize| seen_from_left.get(i).copied().unwrap_or(false);
    let usable = |s: &Segment| s.is_finite() && s.length() > 0.0;
    // The map's centre: the length-weighted mean of the seen segments' midpoints.
    let centre = {
        let (mut sum, mut w) = (Vector2::zeros(), 0.0);
        for (i, s) in segments.iter().enumerate() {
            if seen(i) && usable(s) {
                sum += s.midpoint().coords * s.length();
                w += s.length();
            }
        }
        Point2::from(if w > 0.0 { sum / w } else { sum })
    };
    let mut turned = segments.to_vec();
    for (i, s) in turned.iter_mut().enumerate() {
        if !seen(i) {
            continue;
        }
        let d = s.b - s.a;
        let canonical = match how {
            ViewOrientation::Axes => {
                if d.x.abs() >= d.y.abs() {
                    d.x >= 0.0
                } else {
                    d.y >= 0.0
                }
            }
            ViewOrientation::SeenLeft => true,
            // The centre on the left of a → b (exactly on the line: as seen).
            ViewOrientation::CentreLeft => d.perp(&(centre - s.a)) >= 0.0,
        };
        seen_side[i] = if canonical {
            1
        } else {
            *s = Segment::new(s.b, s.a);
            -1
        };
    }
    (Some(turned), seen_side)
}

/// Each segment's `run_length`: the total length of the run of touching
/// collinear pieces it belongs to (neighbours by construction); 0 for an
/// unusable one.
fn run_lengths(segments: &[Segment], usable_idx: &[usize], near: &[NearPair]) -> Vec<f64> {
    let n = segments.len();
    let mut runs = UnionFind::new(n);
    for np in near {
        let (i, j) = (np.a as usize, np.b as usize);
        if np.neighbour && continues(&segments[i], &segments[j]) {
            runs.union(i, j);
        }
    }
    let mut run_total = vec![0.0f64; n];
    for &i in usable_idx {
        run_total[runs.find(i)] += segments[i].length();
    }
    let mut run_length = vec![0.0f64; n];
    for &i in usable_idx {
        run_length[i] = run_total[runs.find(i)];
    }
    run_length
}

/// The wall lines made of the aligned groups of `uf`, after joining each
/// group across gaps to the collinear group that continues it: each
/// segment's line (`None` outside every line), whether it is one of its
/// line's own segments (`is_core`), and the number of lines.
fn wall_lines_of_groups(
    segments: &[Segment],
    usable_idx: &[usize],
    grid: &SegmentGrid,
    uf: &mut UnionFind,
    same_group: &impl Fn(usize, usize) -> bool,
    p: &FeatureParams,
) -> (Vec<Option<usize>>, Vec<bool>, usize) {
    let n = segments.len();
    let mut comp_len = vec![0.0f64; n];
    let mut comp_size = vec![0u32; n];
    for &i in usable_idx {
        let r = uf.find(i);
        comp_len[r] += segments[i].length();
    }
    join_collinear_groups(segments, usable_idx, grid, uf, &comp_len, same_group, p);
    comp_len.iter_mut().for_each(|v| *v = 0.0);
    for &i in usable_idx {
        let r = uf.find(i);
        comp_len[r] += segments[i].length();
        comp_size[r] += 1;
    }
    let mut line_of_root: HashMap<usize, usize> = HashMap::new();
    let mut seg_line: Vec<Option<usize>> = vec![None; n];
    let mut is_core = vec![false; n];
    for &i in usable_idx {
        let r = uf.find(i);
        let single_ok = comp_size[r] > 1 || comp_len[r] >= p.line_single_min_length;
        if comp_len[r] >= p.line_min_length && single_ok {
            let next = line_of_root.len();
            let l = *line_of_root.entry(r).or_insert(next);
            seg_line[i] = Some(l);
            is_core[i] = true;
        }
    }
    let n_lines = line_of_root.len();
    (seg_line, is_core, n_lines)
}

/// A usable segment outside every line joins the line of the nearest
/// line segment of its group, within `line_assign_radius` (most find one
/// there), else within `line_assign_far_radius`.
fn join_nearest_lines(
    segments: &[Segment],
    usable_idx: &[usize],
    grid: &SegmentGrid,
    is_core: &[bool],
    seg_line: &mut [Option<usize>],
    same_group: &impl Fn(usize, usize) -> bool,
    p: &FeatureParams,
) {
    let mut buf = Vec::new();
    for (ui, &i) in usable_idx.iter().enumerate() {
        if seg_line[i].is_some() {
            continue;
        }
        let s = &segments[i];
        let mut best: Option<(f64, usize)> = None;
        for radius in [p.line_assign_radius, p.line_assign_far_radius] {
            if best.is_some() || radius <= 0.0 {
                break;
            }
            grid.near_box(bbox(s), radius, &mut buf);
            for &uj in buf.iter() {
                let j = usable_idx[uj as usize];
                if uj as usize == ui || !is_core[j] || !same_group(i, j) {
                    continue;
                }
                let d = segment_distance(s, &segments[j]);
                // Ties (a piece touching two lines) go to the smaller index,
                // not to whichever the grid lists first: the grid's order
                // follows the map's axes.
                if d <= radius && best.is_none_or(|(bd, bj)| d < bd || (d == bd && j < bj)) {
                    best = Some((d, j));
                }
            }
        }
        if let Some((_, j)) = best {
            seg_line[i] = seg_line[j];
        }
    }
}

/// Each line's geometry (direction, centroid, length) and its members in
/// order along it, and each segment's position on its line.
fn order_lines(
    segments: &[Segment],
    usable_idx: &[usize],
    seg_line: &[Option<usize>],
    is_core: &[bool],
    n_lines: usize,
) -> (Vec<WallLine>, Vec<Option<usize>>) {
    let mut acc = vec![LineAcc::default(); n_lines];
    for &i in usable_idx {
        if is_core[i] {
            acc[seg_line[i].unwrap_or(0)].add_direction(&segments[i]);
        }
    }
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); n_lines];
    for &i in usable_idx {
        if let Some(l) = seg_line[i] {
            members[l].push(i);
        }
    }
    let mut lines: Vec<WallLine> = Vec::with_capacity(n_lines);
    let mut line_position: Vec<Option<usize>> = vec![None; segments.len()];
    for (l, mut mem) in members.into_iter().enumerate() {
        let (direction, centroid, aligned_length) = acc[l].finish();
        let axis = endpoint_axis(segments, &mem, centroid, direction);
        // Order by start point: the first endpoint along the direction.
        let order_along = |d: Vector2<f64>| {
            let proj = |q: &Point2<f64>| (q - centroid).dot(&d);
            let mut keyed: Vec<(f64, usize)> = mem
                .iter()
                .map(|&i| (proj(&segments[i].a).min(proj(&segments[i].b)), i))
                .collect();
            keyed.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
            keyed
        };
        // The robot's direction of travel would settle which way a line runs;
        // without it, the way most of its aligned segments point.
        let (direction, keyed) = (axis, order_along(axis));
        let proj = |q: &Point2<f64>| (q - centroid).dot(&direction);
        let end_of = |i: usize| proj(&segments[i].a).max(proj(&segments[i].b));
        mem = keyed.iter().map(|&(_, i)| i).collect();
        let lo = keyed.first().map(|k| k.0).unwrap_or(0.0);
        let hi = mem
            .iter()
            .map(|&i| end_of(i))
            .fold(f64::NEG_INFINITY, f64::max);
        for (k, &i) in mem.iter().enumerate() {
            line_position[i] = Some(k);
        }
        lines.push(WallLine {
            start: mem[0],
            end: *mem.last().unwrap_or(&mem[0]),
            members: mem,
            direction,
            centroid,
            length: (hi - lo).max(0.0),
            aligned_length,
            corridor: None,
            corridor_side: 0,
        });
    }
    (lines, line_position)
}

/// Each line's open side: the side its segments were seen from, by a vote
/// of their lengths projected on the line (`1`: its left), else its
/// corridor's side (`0` without one).
fn open_sides(
    segments: &[Segment],
    usable: &[bool],
    seen_side: &[i8],
    lines: &[WallLine],
) -> Vec<i8> {
    lines
        .iter()
        .map(|line| {
            let vote: f64 = line
                .members
                .iter()
                .filter(|&&i| usable[i] && seen_side[i] != 0)
                .map(|&i| {
                    f64::from(seen_side[i]) * (segments[i].b - segments[i].a).dot(&line.direction)
                })
                .sum();
            if vote > 0.0 {
                1
            } else if vote < 0.0 {
                -1
            } else {
                line.corridor_side
            }
        })
        .collect()
}

/// Phase 1 of [`build_features_grouped`]: every pair of usable segments of
/// one group that are neighbours (end points within
/// `neighbour_max_distance`) or aligned (parallel within
/// `aligned_max_angle`, offset within `aligned_max_offset`, gap within
/// `aligned_max_gap`), and the groups of aligned segments (union-find).
fn near_pairs(
    segments: &[Segment],
    usable_idx: &[usize],
    usable_segs: &[Segment],
    grid: &SegmentGrid,
    same_group: &impl Fn(usize, usize) -> bool,
    p: &FeatureParams,
) -> (Vec<NearPair>, UnionFind) {
    let n = segments.len();
    let mut near: Vec<NearPair> = Vec::new();
    let mut uf = UnionFind::new(n);
    let mut buf = Vec::new();
    // Per-segment geometry computed once; the pair loop then rejects most
    // candidates with a box test and a cross product.
    let geo: Vec<(Vector2<f64>, f64, (f64, f64, f64, f64))> = usable_segs
        .iter()
        .map(|s| (s.direction(), s.length(), bbox(s)))
        .collect();
    let reach = p.aligned_max_gap.max(p.neighbour_max_distance);
    let sin_max = p.aligned_max_angle.min(std::f64::consts::FRAC_PI_2).sin();
    let nmax2 = p.neighbour_max_distance * p.neighbour_max_distance;
    for (ui, &i) in usable_idx.iter().enumerate() {
        let s = &segments[i];
        let (ds, ls, bs) = geo[ui];
        grid.near_box(bs, reach, &mut buf);
        for &uj in buf.iter() {
            let uj = uj as usize;
            if uj <= ui {
                continue;
            }
            let (dt, lt, bt) = geo[uj];
            if (bt.0 - bs.2).max(bs.0 - bt.2) > reach || (bt.1 - bs.3).max(bs.1 - bt.3) > reach {
                continue;
            }
            let j = usable_idx[uj];
            if !same_group(i, j) {
                continue;
            }
            let t = &segments[j];
            let ed2 = (s.a - t.a)
                .norm_squared()
                .min((s.a - t.b).norm_squared())
                .min((s.b - t.a).norm_squared())
                .min((s.b - t.b).norm_squared());
            let neighbour = ed2 <= nmax2;
            let mut aligned = ds.perp(&dt).abs() <= sin_max;
            if aligned {
                let (long, dl, short) = if ls >= lt { (s, ds, t) } else { (t, dt, s) };
                aligned = (short.midpoint() - long.a).perp(&dl).abs() <= p.aligned_max_offset;
            }
            if aligned && !neighbour {
                aligned = segment_distance(s, t) <= p.aligned_max_gap;
            }
            if aligned {
                uf.union(i, j);
            }
            if aligned || neighbour {
                near.push(NearPair {
                    a: i as u32,
                    b: j as u32,
                    aligned,
                    neighbour,
                });
            }
        }
    }
    (near, uf)
}

/// Phase 7 of [`build_features_grouped`]: the relations (the paper's
/// Table 2) from the near pairs and the wall lines, counting each
/// segment's neighbours and marking its sharp turns on the way.
fn relations_of(
    near: &[NearPair],
    feats: &mut [SegmentFeatures],
    usable: &[bool],
    lines: &[WallLine],
    seg_line: &[Option<usize>],
    line_position: &[Option<usize>],
    p: &FeatureParams,
) -> Vec<Relation> {
    let n = feats.len();
    let mut relations = Vec::with_capacity(near.len() + n);
    let mut aligned_adj: Vec<(u32, u32)> = Vec::new();
    for np in near {
        let (a, b) = (np.a as usize, np.b as usize);
        if np.neighbour {
            let same_line = match (seg_line[a], seg_line[b]) {
                (Some(x), Some(y)) => x == y,
                _ => true,
            };
            if !p.neighbours_within_line || same_line {
                relations.push(Relation {
                    a,
                    b,
                    kind: RelationKind::Neighbours,
                });
                feats[a].neighbours += 1;
                feats[b].neighbours += 1;
            }
        }
        if np.aligned {
            relations.push(Relation {
                a,
                b,
                kind: RelationKind::Aligned,
            });
            aligned_adj.push((np.a, np.b));
            aligned_adj.push((np.b, np.a));
        }
    }
    for (i, f) in feats.iter_mut().enumerate() {
        if let Some(ang) = f.angle_to_line {
            f.sharp_turn = f.neighbours > 0 && ang >= p.sharp_turn_min_angle && usable[i];
        }
    }
    for line in lines {
        for w in line.members.windows(2) {
            relations.push(Relation {
                a: w[0],
                b: w[1],
                kind: RelationKind::Consecutive,
            });
        }
    }
    // Next/previous aligned segment along the same line, among aligned partners.
    aligned_adj.sort_unstable();
    let mut k = 0;
    while k < aligned_adj.len() {
        let a = aligned_adj[k].0 as usize;
        let mut next: Option<(usize, usize)> = None;
        let mut prev: Option<(usize, usize)> = None;
        while k < aligned_adj.len() && aligned_adj[k].0 as usize == a {
            let b = aligned_adj[k].1 as usize;
            k += 1;
            if seg_line[a].is_none() || seg_line[a] != seg_line[b] {
                continue;
            }
            let (pa, pb) = (line_position[a].unwrap_or(0), line_position[b].unwrap_or(0));
            if pb > pa && next.is_none_or(|(q, _)| pb < q) {
                next = Some((pb, b));
            }
            if pb < pa && prev.is_none_or(|(q, _)| pb > q) {
                prev = Some((pb, b));
            }
        }
        if let Some((_, b)) = next {
            relations.push(Relation {
                a,
                b,
                kind: RelationKind::NextAligned,
            });
        }
        if let Some((_, b)) = prev {
            relations.push(Relation {
                a,
                b,
                kind: RelationKind::PreviousAligned,
            });
        }
    }
    relations
}

/// Joins groups of aligned segments that continue each other along one
/// straight wall across a gap of up to `line_join_gap` (a wide open door,
/// clutter in front of the wall): the end segments of every group at least
/// `line_min_length / 2` long look for a parallel segment of another such
/// group on their own line, beyond their end.
fn join_collinear_groups(
    segments: &[Segment],
    usable_idx: &[usize],
    grid: &SegmentGrid,
    uf: &mut UnionFind,
    comp_len: &[f64],
    same_group: &dyn Fn(usize, usize) -> bool,
    p: &FeatureParams,
) {
    if p.line_join_gap <= 0.0 {
        return;
    }
    let seed = p.line_min_length * 0.5;
    // Each group's two end segments along its first segment's direction.
    let mut ends: HashMap<usize, (Vector2<f64>, (f64, usize), (f64, usize))> = HashMap::new();
    for &i in usable_idx {
        let r = uf.find(i);
        if comp_len[r] < seed {
            continue;
        }
        let s = &segments[i];
        let e = ends
            .entry(r)
            .or_insert_with(|| (s.direction(), (f64::INFINITY, i), (f64::NEG_INFINITY, i)));
        let d = e.0;
        let (pa, pb) = (s.a.coords.dot(&d), s.b.coords.dot(&d));
        if pa.min(pb) < e.1 .0 {
            e.1 = (pa.min(pb), i);
        }
        if pa.max(pb) > e.2 .0 {
            e.2 = (pa.max(pb), i);
        }
    }
    let mut roots: Vec<usize> = ends.keys().copied().collect();
    roots.sort_unstable();
    let mut buf = Vec::new();
    let mut joins = Vec::new();
    for r in roots {
        let (d, (_, first), (_, last)) = ends[&r];
        for (e, outward) in [(first, -1.0), (last, 1.0)] {
            let s = &segments[e];
            let (pa, pb) = (s.a.coords.dot(&d), s.b.coords.dot(&d));
            let tip = if outward > 0.0 {
                pa.max(pb)
            } else {
                pa.min(pb)
            };
            grid.near_box(bbox(s), p.line_join_gap, &mut buf);
            for &uj in buf.iter() {
                let j = usable_idx[uj as usize];
                let rj = uf.find(j);
                if rj == r || comp_len[rj] < seed || !same_group(e, j) {
                    continue;
                }
                let t = &segments[j];
                if s.angle_to(t) > p.aligned_max_angle
                    || s.signed_line_distance(&t.midpoint()).abs() > p.aligned_max_offset
                {
                    continue;
                }
                let (ta, tb) = (t.a.coords.dot(&d), t.b.coords.dot(&d));
                let near_end = if outward > 0.0 {
                    ta.min(tb)
                } else {
                    ta.max(tb)
                };
                let beyond = (near_end - tip) * outward;
                if beyond >= -p.aligned_max_offset && beyond <= p.line_join_gap {
                    joins.push((e, j));
                }
            }
        }
    }
    for (a, b) in joins {
        uf.union(a, b);
    }
}

/// Principal axis of all member endpoints (the order of a line follows where
/// its segments are, clutter included), oriented like `like`.
fn endpoint_axis(
    segments: &[Segment],
    members: &[usize],
    origin: Point2<f64>,
    like: Vector2<f64>,
) -> Vector2<f64> {
    let mut mean = Vector2::zeros();
    for &i in members {
        mean += (segments[i].a - origin) + (segments[i].b - origin);
    }
    let c = origin + mean / (2.0 * members.len().max(1) as f64);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for &i in members {
        for q in [segments[i].a, segments[i].b] {
            let v = q - c;
            sxx += v.x * v.x;
            sxy += v.x * v.y;
            syy += v.y * v.y;
        }
    }
    let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let d = Vector2::new(theta.cos(), theta.sin());
    if !(d.x.is_finite() && d.y.is_finite()) || (sxx + syy) <= 0.0 {
        return like;
    }
    if d.dot(&like) < 0.0 {
        -d
    } else {
        d
    }
}

/// Thresholds made usable: negative or non-finite values become 0 (a
/// threshold that admits nothing) rather than a panic.
fn sanitize(p: &FeatureParams) -> FeatureParams {
    let f = |v: f64| if v.is_finite() && v > 0.0 { v } else { 0.0 };
    let mut q = p.clone();
    for v in [
        &mut q.neighbour_max_distance,
        &mut q.aligned_max_angle,
        &mut q.aligned_max_offset,
        &mut q.aligned_max_gap,
        &mut q.line_min_length,
        &mut q.line_join_gap,
        &mut q.line_single_min_length,
        &mut q.line_assign_far_radius,
        &mut q.line_assign_radius,
        &mut q.depth_window,
        &mut q.wall_min_length,
        &mut q.wall_surface_band,
        &mut q.single_aligned_max_angle,
        &mut q.sharp_turn_min_angle,
        &mut q.corridor_min_width,
        &mut q.corridor_max_width,
        &mut q.corridor_max_angle,
        &mut q.corridor_min_overlap,
    ] {
        *v = f(*v);
    }
    // The grid needs a positive cell.
    if q.aligned_max_gap
        .max(q.neighbour_max_distance)
        .max(q.line_assign_radius)
        <= 0.0
    {
        q.aligned_max_gap = 1e-9;
    }
    q
}

struct NearPair {
    a: u32,
    b: u32,
    aligned: bool,
    neighbour: bool,
}

/// Smallest distance between two segments (0 if they cross).
pub fn segment_distance(s: &Segment, t: &Segment) -> f64 {
    if segments_cross(s, t) {
        return 0.0;
    }
    s.distance_to_point(&t.a)
        .min(s.distance_to_point(&t.b))
        .min(t.distance_to_point(&s.a))
        .min(t.distance_to_point(&s.b))
}

fn segments_cross(s: &Segment, t: &Segment) -> bool {
    let cross = |o: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>| (a - o).perp(&(b - o));
    let d1 = cross(&s.a, &s.b, &t.a);
    let d2 = cross(&s.a, &s.b, &t.b);
    let d3 = cross(&t.a, &t.b, &s.a);
    let d4 = cross(&t.a, &t.b, &s.b);
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

/// Angle between two undirected directions, in `[0, π/2]`.
fn undirected_angle(u: &Vector2<f64>, v: &Vector2<f64>) -> f64 {
    let c = u.dot(v).abs();
    let s = u.perp(v).abs();
    s.atan2(c)
}

struct UnionFind {
    parent: Vec<u32>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n as u32).collect(),
        }
    }
    fn find(&mut self, mut x: usize) -> usize {
        while self.parent[x] as usize != x {
            let g = self.parent[self.parent[x] as usize];
            self.parent[x] = g;
            x = g as usize;
        }
        x
    }
    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            // The smaller index becomes the root: deterministic.
            let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
            self.parent[hi] = lo as u32;
        }
    }
}

/// Length-weighted mean direction (on doubled angles, so that opposite
/// directions agree) and centroid of a line's aligned segments.
#[derive(Clone, Default)]
struct LineAcc {
    c2: f64,
    s2: f64,
    w: f64,
    mx: f64,
    my: f64,
    first: Option<Segment>,
    dirs: Vec<Vector2<f64>>,
}

impl LineAcc {
    fn add_direction(&mut self, s: &Segment) {
        let l = s.length();
        let t = 2.0 * (s.b.y - s.a.y).atan2(s.b.x - s.a.x);
        self.c2 += l * t.cos();
        self.s2 += l * t.sin();
        let m = s.midpoint();
        if self.first.is_none() {
            self.first = Some(*s);
        }
        // Centroid relative to the first segment keeps sums small.
        let o = self.first.map(|f| f.a).unwrap_or(m);
        self.mx += l * (m.x - o.x);
        self.my += l * (m.y - o.y);
        self.w += l;
        self.dirs.push((s.b - s.a) * 1.0);
    }
    fn finish(&self) -> (Vector2<f64>, Point2<f64>, f64) {
        let theta = 0.5 * self.s2.atan2(self.c2);
        let mut d = Vector2::new(theta.cos(), theta.sin());
        // Point the way most of the segments (by length) point.
        let votes: f64 = self.dirs.iter().map(|v| v.dot(&d)).sum();
        if votes < 0.0 {
            d = -d;
        }
        let o = self.first.map(|f| f.a).unwrap_or(Point2::origin());
        let c = if self.w > 0.0 {
            Point2::new(o.x + self.mx / self.w, o.y + self.my / self.w)
        } else {
            o
        };
        (d, c, self.w)
    }
}

/// Prefix sums of the second moments of a line's wall segments, ordered by
/// position along the line, for a local straight fit anywhere along it.
struct LocalFit {
    /// Positions (midpoint projections) in ascending order.
    pos: Vec<f64>,
    /// Prefix sums of [w, wx, wy, wxx, wxy, wyy] (relative to the centroid)
    /// and of the doubled direction [w cos 2θ, w sin 2θ].
    prefix: Vec<[f64; 8]>,
    /// Half the length of each wall segment, in position order.
    half: Vec<f64>,
    /// The largest of `half` (0 without walls).
    max_half: f64,
    /// [`FeatureParams::wall_surface_band`].
    band: f64,
    /// [`FeatureParams::wall_surface_vote_by_overlap`].
    by_overlap: bool,
}

/// A fit's centroid (relative to the line's) and its unit direction, from
/// summed rod moments [w, wx, wy, wxx, wxy, wyy, ..]; `None` without weight.
fn fit_of_moments(m: &[f64; 8]) -> Option<(Vector2<f64>, Vector2<f64>)> {
    let w = m[0];
    if w <= 0.0 {
        return None;
    }
    let (cx, cy) = (m[1] / w, m[2] / w);
    let sxx = m[3] / w - cx * cx;
    let sxy = m[4] / w - cx * cy;
    let syy = m[5] / w - cy * cy;
    let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    Some((Vector2::new(cx, cy), Vector2::new(theta.cos(), theta.sin())))
}

impl LocalFit {
    fn new(line: &WallLine, segments: &[Segment], is_core: &[bool], p: &FeatureParams) -> LocalFit {
        let mut walls: Vec<(f64, usize)> = line
            .members
            .iter()
            .filter(|&&i| is_core[i])
            .map(|&i| {
                (
                    (segments[i].midpoint() - line.centroid).dot(&line.direction),
                    i,
                )
            })
            .collect();
        // Short aligned pieces shape the fit only when nothing longer exists.
        if walls
            .iter()
            .any(|&(_, i)| segments[i].length() >= p.wall_min_length)
        {
            walls.retain(|&(_, i)| segments[i].length() >= p.wall_min_length);
        }
        walls.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut prefix = Vec::with_capacity(walls.len() + 1);
        let mut acc = [0.0; 8];
        prefix.push(acc);
        for &(_, i) in &walls {
            let s = &segments[i];
            let l = s.length();
            let m = s.midpoint() - line.centroid;
            let d = s.direction();
            // A uniform rod: mass l at its midpoint plus l³/12 along itself.
            let r = l * l * l / 12.0;
            let m_ = [
                l,
                l * m.x,
                l * m.y,
                l * m.x * m.x + r * d.x * d.x,
                l * m.x * m.y + r * d.x * d.y,
                l * m.y * m.y + r * d.y * d.y,
                l * (d.x * d.x - d.y * d.y),
                l * 2.0 * d.x * d.y,
            ];
            for k in 0..8 {
                acc[k] += m_[k];
            }
            prefix.push(acc);
        }
        let half: Vec<f64> = walls
            .iter()
            .map(|&(_, i)| segments[i].length() / 2.0)
            .collect();
        LocalFit {
            pos: walls.iter().map(|w| w.0).collect(),
            prefix,
            max_half: half.iter().copied().fold(0.0, f64::max),
            half,
            band: p.wall_surface_band,
            by_overlap: p.wall_surface_vote_by_overlap,
        }
    }

    /// The moments of the `k`-th wall segment (in position order).
    fn rod(&self, k: usize) -> [f64; 8] {
        std::array::from_fn(|j| self.prefix[k + 1][j] - self.prefix[k][j])
    }

    /// Centroid and direction (oriented like the line) of the wall's surface
    /// within `window` of `p` along the line (the whole line if no wall
    /// segment is that near): the straight fit of the wall segments there,
    /// then, with a band, refitted to those within the band across it of
    /// the offset that most of their length shares.
    fn around(&self, p: &Point2<f64>, line: &WallLine, window: f64) -> (Point2<f64>, Vector2<f64>) {
        if self.pos.is_empty() {
            return (line.centroid, line.direction);
        }
        let t = (p - line.centroid).dot(&line.direction);
        let lo = self.pos.partition_point(|&x| x < t - window);
        let hi = self.pos.partition_point(|&x| x <= t + window);
        let (lo, hi) = if lo < hi {
            (lo, hi)
        } else {
            (0, self.pos.len())
        };
        let mut m = [0.0; 8];
        for (k, v) in m.iter_mut().enumerate() {
            *v = self.prefix[hi][k] - self.prefix[lo][k];
        }
        let Some((mut c, mut d)) = fit_of_moments(&m) else {
            return (line.centroid, line.direction);
        };
        if self.band > 0.0 && hi - lo > 1 {
            // Offsets across the segments' own mean direction: a fit through
            // parallel pieces at several offsets is tilted, and would spread
            // one surface's pieces over several offsets.
            let t2 = m[7].atan2(m[6]) * 0.5;
            let mean = Vector2::new(t2.cos(), t2.sin());
            // The voters: the wall segments in the window, or (by overlap)
            // every one reaching into it, with the length it has there.
            let (voters, span) = if self.by_overlap && lo < hi {
                let reach = window + self.max_half;
                let from = self.pos.partition_point(|&x| x < t - reach);
                let to = self.pos.partition_point(|&x| x <= t + reach);
                (from..to, Some((t - window, t + window)))
            } else {
                (lo..hi, None)
            };
            if let Some((cs, ds)) = self.surface(voters, span, c, mean) {
                (c, d) = (cs, ds);
            }
        }
        if d.dot(&line.direction) < 0.0 {
            d = -d;
        }
        (line.centroid + c, d)
    }

    /// The fit of the wall segments `range` that lie within the band of the
    /// offset across direction `d` through `c` that carries the most length
    /// (ties: the offset nearest `c`, then the lower one). With `span`, a
    /// segment's vote is its length within that stretch of positions along
    /// the line, and one with none there has no vote.
    fn surface(
        &self,
        range: std::ops::Range<usize>,
        span: Option<(f64, f64)>,
        c: Vector2<f64>,
        d: Vector2<f64>,
    ) -> Option<(Vector2<f64>, Vector2<f64>)> {
        let left = Vector2::new(-d.y, d.x);
        let vote = |k: usize| match span {
            None => self.rod(k)[0],
            Some((a, b)) => {
                let (p, h) = (self.pos[k], self.half[k]);
                ((p + h).min(b) - (p - h).max(a)).max(0.0)
            }
        };
        let mut offsets: Vec<(f64, usize, f64)> = range
            .filter_map(|k| {
                let r = self.rod(k);
                let mid = Vector2::new(r[1] / r[0], r[2] / r[0]);
                let (o, w) = ((mid - c).dot(&left), vote(k));
                (o.is_finite() && w > 0.0).then_some((o, k, w))
            })
            .collect();
        offsets.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        // Votes within ±band of each offset, by a sliding window.
        let (mut from, mut to, mut inside) = (0, 0, 0.0);
        let mut best: Option<(f64, f64, usize, usize)> = None; // (votes, |offset|, from, to)
        for &(o, _, _) in &offsets {
            while to < offsets.len() && offsets[to].0 <= o + self.band {
                inside += offsets[to].2;
                to += 1;
            }
            while offsets[from].0 < o - self.band {
                inside -= offsets[from].2;
                from += 1;
            }
            let better = match best {
                None => true,
                Some((l, a, _, _)) => {
                    inside > l * (1.0 + 1e-12) || (inside >= l * (1.0 - 1e-12) && o.abs() < a)
                }
            };
            if better {
                best = Some((inside, o.abs(), from, to));
            }
        }
        let (_, _, from, to) = best?;
        let mut m = [0.0; 8];
        for &(_, k, _) in &offsets[from..to] {
            let r = self.rod(k);
            for j in 0..8 {
                m[j] += r[j];
            }
        }
        fit_of_moments(&m)
    }
}

/// Pairs facing lines into corridors: every wall segment of a line votes, with
/// the length over which it faces a parallel wall segment of another line at
/// corridor width, for that line; mutual best partners become corridors.
fn find_corridors(
    segments: &[Segment],
    usable_idx: &[usize],
    seg_line: &[Option<usize>],
    is_core: &[bool],
    lines: &mut [WallLine],
    same_group: &dyn Fn(usize, usize) -> bool,
    p: &FeatureParams,
) -> Vec<Corridor> {
    if p.corridor_max_width <= 0.0 {
        return Vec::new();
    }
    let walls: Vec<usize> = usable_idx
        .iter()
        .copied()
        .filter(|&i| is_core[i] && segments[i].length() >= p.wall_min_length.max(1e-9))
        .collect();
    let wall_segs: Vec<Segment> = walls.iter().map(|&i| segments[i]).collect();
    let grid = SegmentGrid::build(&wall_segs, p.corridor_max_width);
    // (line, other line) → (facing length, × width, × side: +1 left of the line)
    let mut votes: HashMap<(u32, u32), (f64, f64, f64)> = HashMap::new();
    let mut buf = Vec::new();
    for (wi, &i) in walls.iter().enumerate() {
        let s = &segments[i];
        let li = seg_line[i].unwrap_or(0);
        let d = s.direction();
        let ld = lines[li].direction;
        let left = Vector2::new(-ld.y, ld.x);
        let len = s.length();
        grid.near_box(bbox(s), p.corridor_max_width, &mut buf);
        for &wj in buf.iter() {
            let j = walls[wj as usize];
            let lj = seg_line[j].unwrap_or(0);
            if wj as usize == wi || lj == li || !same_group(i, j) {
                continue;
            }
            let t = &segments[j];
            if s.angle_to(t) > p.corridor_max_angle {
                continue;
            }
            let signed = (t.midpoint() - s.a).dot(&left);
            let off = signed.abs();
            if off < p.corridor_min_width || off > p.corridor_max_width {
                continue;
            }
            let (ta, tb) = ((t.a - s.a).dot(&d), (t.b - s.a).dot(&d));
            let overlap = (ta.max(tb).min(len) - ta.min(tb).max(0.0)).max(0.0);
            if overlap > 0.0 {
                let e = votes.entry((li as u32, lj as u32)).or_default();
                e.0 += overlap;
                e.1 += overlap * off;
                e.2 += overlap * signed.signum();
            }
        }
    }
    // Best partner per line (ties → smaller index: deterministic).
    let mut best: Vec<Option<(u32, f64)>> = vec![None; lines.len()];
    let mut keys: Vec<_> = votes.iter().map(|(k, v)| (*k, *v)).collect();
    keys.sort_by(|a, b| a.0.cmp(&b.0));
    for &((a, b), (ov, _, _)) in &keys {
        // A pair's facing length: the smaller of the two lines' votes.
        let back = votes.get(&(b, a)).map(|v| v.0).unwrap_or(0.0);
        let face = ov.min(back);
        if face >= p.corridor_min_overlap && best[a as usize].is_none_or(|(_, f)| face > f) {
            best[a as usize] = Some((b, face));
        }
    }
    let mut corridors = Vec::new();
    for a in 0..lines.len() {
        let Some((b, face)) = best[a] else { continue };
        let b = b as usize;
        if a < b && best[b].is_some_and(|(x, _)| x as usize == a) {
            let (va, vb) = (votes[&(a as u32, b as u32)], votes[&(b as u32, a as u32)]);
            let width = (va.1 + vb.1) / (va.0 + vb.0);
            let c = corridors.len();
            let side = |v: (f64, f64, f64)| if v.2 >= 0.0 { 1 } else { -1 };
            let (sa, sb) = (side(va), side(vb));
            lines[a].corridor = Some(c);
            lines[a].corridor_side = sa;
            lines[b].corridor = Some(c);
            lines[b].corridor_side = sb;
            corridors.push(Corridor {
                lines: [a, b],
                direction: lines[a].direction,
                width,
                overlap: face,
            });
        }
    }
    corridors
}

#[cfg(test)]
mod tests;
