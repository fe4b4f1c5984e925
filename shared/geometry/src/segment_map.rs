//! The fused segment map: per-scan segment observations (in the map frame)
//! fused into map segments, streamed out once they settle.
//!
//! Each map segment keeps the weighted moments of every inlier point of every
//! observation fused into it, so its line is the exact weighted total least
//! squares fit of all those points; its extent is the hull of the observations'
//! endpoints projected onto that line.
//!
//! An observation fuses into a map segment when the two are collinear (angle
//! below `max_angle`, the endpoints of the shorter within `max_line_distance` of
//! the longer's line), overlap or nearly touch along the line (gap at most
//! `max_gap`), and the joint fit stays thin (RMS at most `max_fused_rms`, which
//! stops slow drift along gently curved or badly registered walls). An
//! observation that fails this but lies within a map segment's extent and
//! error envelope (both endpoints within `max_line_distance` of its line, the
//! joint fit no rougher than the rougher of the two or `max_fused_rms`, the
//! angle within what a short observation's endpoints allow) is *absorbed*: it
//! refines the fit without extending the segment. That is what keeps a
//! revisit from starting near-duplicates once the segment it fused into the
//! first time has merged with others and been refitted. After each
//! fusion the grown segment is checked against its neighbours and merged with
//! those that now meet the same test. A uniform grid hash over the segments'
//! bounding boxes keeps each fusion to the few segments nearby.

use crate::extraction::ScanSegment;
use crate::line::Moments;
use crate::Segment;
use nalgebra::{Point2, Vector2};
use serde::{Deserialize, Serialize};

/// Grid cells by key, with rustc-hash's Fx hash (SipHash is needlessly slow
/// here, and cell keys are not attacker-controlled).
type CellMap = rustc_hash::FxHashMap<(i32, i32), Vec<u32>>;

/// Parameters of [`SegmentMap`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SegmentMapParams {
    /// Largest angle between fused lines (radians).
    pub max_angle: f64,
    /// Largest perpendicular distance of the shorter segment's endpoints from
    /// the longer's line (m). Well under 0.1 m so recessed doors stay apart.
    pub max_line_distance: f64,
    /// Largest gap along the line between fused segments (m); door openings are wider.
    pub max_gap: f64,
    /// Largest RMS perpendicular residual of a fused segment (m).
    pub max_fused_rms: f64,
    /// A segment is settled once it has not changed for this many scans.
    pub settle_scans: u64,
    /// Segments seen in fewer than this many scans …
    pub min_observations: u32,
    /// … and shorter than this (m) are dropped as spurious when they settle.
    pub spurious_max_length: f64,
    /// Cell size of the grid hash (m).
    pub cell_size: f64,
}

impl Default for SegmentMapParams {
    fn default() -> Self {
        Self {
            max_angle: 4f64.to_radians(),
            max_line_distance: 0.04,
            max_gap: 0.15,
            max_fused_rms: 0.025,
            settle_scans: 100,
            min_observations: 2,
            spurious_max_length: 0.15,
            cell_size: 2.0,
        }
    }
}

/// A settled map segment as emitted by [`SegmentMap::take_settled`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MapSegment {
    /// Stable id: the same wall keeps its id across revisions.
    pub id: u64,
    /// 0 on first emission, incremented each time a changed segment is emitted again.
    pub revision: u32,
    pub segment: Segment,
    /// Number of scan observations fused into it.
    pub observations: u32,
    /// Number of scan points fused into it.
    pub points: u32,
    /// Weighted RMS perpendicular distance of those points to the line (m).
    pub residual: f64,
    /// The laser saw it from the left of `segment.a → segment.b`: the
    /// segment is oriented with the free space its sensor stood in on its
    /// left. False when no observation came with a viewpoint (then the
    /// orientation means nothing).
    #[serde(default)]
    pub seen_from_left: bool,
}

/// Counters of everything the map did, including what it dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct SegmentMapStats {
    /// Observations passed to `integrate`.
    pub observations: u64,
    /// Observations rejected because they were not finite or degenerate.
    pub rejected_observations: u64,
    /// Observations that refined an existing map segment.
    pub fused_observations: u64,
    /// Map segments created.
    pub created_segments: u64,
    /// Pairs of map segments merged after growing into each other.
    pub merged_segments: u64,
    /// Spurious segments dropped at settling (few observations and short) and their points.
    pub dropped_spurious_segments: u64,
    pub dropped_spurious_points: u64,
    /// Emissions of settled segments (first emissions and re-emissions).
    pub emitted: u64,
    pub re_emitted: u64,
    /// Emitted segments later merged into another one (see `take_retired`).
    pub retired: u64,
}

#[derive(Debug, Clone)]
struct Entry {
    id: u64,
    alive: bool,
    moments: Moments,
    /// extreme observation endpoints along the line (unprojected)
    end_a: Point2<f64>,
    end_b: Point2<f64>,
    segment: Segment,
    direction: Vector2<f64>,
    /// Sum over its observations of the unit normal towards the sensor,
    /// weighted by points: which side of the wall the laser stood on
    /// (zero when no observation had a viewpoint).
    view: Vector2<f64>,
    rms: f64,
    observations: u32,
    points: u32,
    last_changed: u64,
    /// next revision to emit; `None` until first emitted
    emitted_revision: Option<u32>,
    dirty: bool,
    cells: (i32, i32, i32, i32),
}

/// Streaming fusion of segment observations into a map of segments.
#[derive(Debug, Clone)]
pub struct SegmentMap {
    params: SegmentMapParams,
    entries: Vec<Entry>,
    grid: CellMap,
    /// entries changed since their last emission
    dirty: Vec<u32>,
    retired: Vec<u64>,
    stats: SegmentMapStats,
    next_id: u64,
    // scratch
    candidates: Vec<u32>,
    stamp: Vec<u32>,
    epoch: u32,
    /// Slots of dead entries, reused for new ones: a map that keeps seeing
    /// the same building (a looped replay) does not grow.
    free: Vec<u32>,
    /// `params.max_angle.cos()`, computed once
    cos_max_angle: f64,
}

/// Geometry of a candidate fusion, on plain values so that observations and
/// entries are tested the same way.
#[derive(Clone, Copy)]
struct Shape {
    a: Point2<f64>,
    b: Point2<f64>,
    direction: Vector2<f64>,
    centroid: Point2<f64>,
    length: f64,
}

impl Shape {
    fn of_segment(s: &Segment, centroid: Point2<f64>, direction: Vector2<f64>) -> Shape {
        Shape {
            a: s.a,
            b: s.b,
            direction,
            centroid,
            length: s.length(),
        }
    }
}

impl SegmentMap {
    pub fn new(params: SegmentMapParams) -> Self {
        Self {
            cos_max_angle: params.max_angle.cos(),
            params,
            entries: Vec::new(),
            grid: CellMap::default(),
            dirty: Vec::new(),
            retired: Vec::new(),
            stats: SegmentMapStats::default(),
            next_id: 0,
            candidates: Vec::new(),
            stamp: Vec::new(),
            epoch: 0,
            free: Vec::new(),
        }
    }

    pub fn params(&self) -> &SegmentMapParams {
        &self.params
    }

    pub fn stats(&self) -> SegmentMapStats {
        self.stats
    }

    /// Number of live map segments (settled or not).
    pub fn len(&self) -> usize {
        self.entries.iter().filter(|e| e.alive).count()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The current state of every live map segment (settled or not), by id.
    pub fn snapshot(&self) -> Vec<MapSegment> {
        self.entries
            .iter()
            .filter(|e| e.alive)
            .map(|e| self.to_map_segment(e, 0))
            .collect()
    }

    /// Fuse the observations of scan `scan_index` (already in the map frame).
    pub fn integrate(&mut self, scan_index: u64, observations: &[ScanSegment]) {
        for obs in observations {
            self.integrate_one(scan_index, obs, None);
        }
    }

    /// As [`Self::integrate`], for observations made by a sensor standing at
    /// `viewpoint` (map frame): each map segment then knows which side of it
    /// the laser saw, and is emitted with that side on its left
    /// ([`MapSegment::seen_from_left`]).
    pub fn integrate_seen_from(
        &mut self,
        scan_index: u64,
        viewpoint: Point2<f64>,
        observations: &[ScanSegment],
    ) {
        for obs in observations {
            self.integrate_one(scan_index, obs, Some(viewpoint));
        }
    }

    /// Fuse bare segments (no point moments): each counts as `points` points
    /// spread evenly along it.
    pub fn integrate_segments(&mut self, scan_index: u64, segments: &[Segment], points: u32) {
        for s in segments {
            let obs = scan_segment_from_segment(s, points.max(2));
            self.integrate_one(scan_index, &obs, None);
        }
    }

    fn integrate_one(
        &mut self,
        scan_index: u64,
        obs: &ScanSegment,
        viewpoint: Option<Point2<f64>>,
    ) {
        self.stats.observations += 1;
        let m = &obs.moments;
        if !obs.segment.is_finite()
            || obs.segment.length() <= 0.0
            || !(m.weight > 0.0
                && m.cx.is_finite()
                && m.cy.is_finite()
                && m.sxx.is_finite()
                && m.syy.is_finite()
                && m.sxy.is_finite())
        {
            self.stats.rejected_observations += 1;
            return;
        }
        let fit = m.axis();
        let view = viewpoint.map_or(Vector2::zeros(), |v| {
            view_normal(&obs.segment, &v) * f64::from(obs.points.max(1))
        });
        let shape = Shape::of_segment(&obs.segment, fit.centroid, fit.direction);
        let own_rms = fit.mean_square_residual.sqrt();
        let margin = self.params.max_gap + self.params.max_line_distance;
        self.collect_candidates(&obs.segment, margin, None);
        // (entry, score, absorbed: the observation lies within the entry and does not extend it)
        let mut best: Option<(u32, f64, bool)> = None;
        for k in 0..self.candidates.len() {
            let c = self.candidates[k];
            let e = &self.entries[c as usize];
            let es = Shape::of_segment(&e.segment, e.moments.centroid(), e.direction);
            let score = self
                .compatible(&es, &e.moments, &shape, m)
                .map(|s| (s, false))
                .or_else(|| {
                    self.absorbable(&es, &e.moments, e.rms, &shape, m, own_rms)
                        .map(|s| (s, true))
                });
            if let Some((score, absorbed)) = score {
                // Ties to the older entry, whatever order the grid lists
                // them in (it follows the map's axes).
                if best.is_none_or(|(b, s, _)| score < s || (score == s && c < b)) {
                    best = Some((c, score, absorbed));
                }
            }
        }
        match best {
            None => {
                let idx = self
                    .free
                    .last()
                    .copied()
                    .unwrap_or(self.entries.len() as u32);
                let id = self.next_id;
                self.next_id += 1;
                self.stats.created_segments += 1;
                let mut e = Entry {
                    id,
                    alive: true,
                    moments: *m,
                    end_a: obs.segment.a,
                    end_b: obs.segment.b,
                    segment: obs.segment,
                    direction: fit.direction,
                    view,
                    rms: fit.mean_square_residual.sqrt(),
                    observations: 1,
                    points: obs.points,
                    last_changed: scan_index,
                    emitted_revision: None,
                    dirty: false,
                    cells: (0, 0, -1, -1),
                };
                refit(&mut e);
                if self.free.pop().is_some() {
                    self.entries[idx as usize] = e;
                    self.stamp[idx as usize] = 0;
                } else {
                    self.entries.push(e);
                    self.stamp.push(0);
                }
                self.register(idx);
                self.mark_dirty(idx);
            }
            Some((c, _, absorbed)) => {
                self.stats.fused_observations += 1;
                let before_length = self.entries[c as usize].segment.length();
                {
                    let e = &mut self.entries[c as usize];
                    e.moments.add(m);
                    e.view += view;
                    e.observations += 1;
                    e.points += obs.points;
                    // An absorbed observation refines the line but leaves the
                    // extent alone, so absorptions cannot creep along a bend.
                    if !absorbed {
                        let (a, b) = (e.end_a, e.end_b);
                        let fit = e.moments.axis();
                        let (lo, hi) =
                            extremes(&fit.direction, &[a, b, obs.segment.a, obs.segment.b]);
                        e.end_a = lo;
                        e.end_b = hi;
                    }
                    e.last_changed = scan_index;
                    refit(e);
                }
                // neighbours can only become mergeable when the segment grew;
                // a refinement in place barely moves it
                let grew = self.entries[c as usize].segment.length() > before_length + 1e-3;
                self.register(c);
                self.mark_dirty(c);
                if grew {
                    self.merge_neighbours(c, scan_index);
                }
            }
        }
    }

    /// Merge entry `c` with every live neighbour that now passes the fusion
    /// test, until none does.
    fn merge_neighbours(&mut self, mut c: u32, scan_index: u64) {
        loop {
            let seg = self.entries[c as usize].segment;
            let margin = self.params.max_gap + self.params.max_line_distance;
            self.collect_candidates(&seg, margin, Some(c));
            let mut found = None;
            {
                let e = &self.entries[c as usize];
                let es = Shape::of_segment(&e.segment, e.moments.centroid(), e.direction);
                for &o in &self.candidates {
                    let f = &self.entries[o as usize];
                    let fs = Shape::of_segment(&f.segment, f.moments.centroid(), f.direction);
                    if self.compatible(&es, &e.moments, &fs, &f.moments).is_some() {
                        found = Some((o, None));
                        break;
                    }
                    // a near-duplicate lying within the other is absorbed into
                    // it; the merged extent is the outer one's
                    let (outer, inner) = if es.length >= fs.length {
                        ((&es, e), (&fs, f))
                    } else {
                        ((&fs, f), (&es, e))
                    };
                    if self
                        .absorbable(
                            outer.0,
                            &outer.1.moments,
                            outer.1.rms,
                            inner.0,
                            &inner.1.moments,
                            inner.1.rms,
                        )
                        .is_some()
                    {
                        found = Some((o, Some((outer.1.end_a, outer.1.end_b))));
                        break;
                    }
                }
            }
            let Some((o, outer_extent)) = found else {
                return;
            };
            // the survivor keeps the older (smaller) id, which is the one more
            // likely to have been emitted already
            let (keep, gone) = if self.entries[c as usize].id < self.entries[o as usize].id {
                (c, o)
            } else {
                (o, c)
            };
            self.unregister(gone);
            let g = self.entries[gone as usize].clone();
            self.entries[gone as usize].alive = false;
            // A slot still on the dirty list is freed when that list is next walked.
            if !self.entries[gone as usize].dirty {
                self.free.push(gone);
            }
            if g.emitted_revision.is_some() {
                self.retired.push(g.id);
                self.stats.retired += 1;
            }
            self.stats.merged_segments += 1;
            {
                let e = &mut self.entries[keep as usize];
                e.moments.add(&g.moments);
                e.view += g.view;
                e.observations += g.observations;
                e.points += g.points;
                let (lo, hi) = match outer_extent {
                    Some(ends) => ends,
                    None => {
                        let fit = e.moments.axis();
                        extremes(&fit.direction, &[e.end_a, e.end_b, g.end_a, g.end_b])
                    }
                };
                e.end_a = lo;
                e.end_b = hi;
                e.last_changed = scan_index;
                refit(e);
            }
            self.register(keep);
            self.mark_dirty(keep);
            c = keep;
        }
    }

    /// `Some(score)` (lower is better) when two shapes with their moments may fuse.
    fn compatible(&self, p: &Shape, pm: &Moments, q: &Shape, qm: &Moments) -> Option<f64> {
        let prm = &self.params;
        let cos = p.direction.dot(&q.direction).abs().min(1.0);
        if cos < self.cos_max_angle {
            return None;
        }
        let (long, short) = if p.length >= q.length { (p, q) } else { (q, p) };
        let n = Vector2::new(-long.direction.y, long.direction.x);
        let da = n.dot(&(short.a - long.centroid)).abs();
        let db = n.dot(&(short.b - long.centroid)).abs();
        if da > prm.max_line_distance || db > prm.max_line_distance {
            return None;
        }
        // overlap or gap along the longer's direction
        let t = |x: &Point2<f64>| long.direction.dot(&(x - long.centroid));
        let (l0, l1) = minmax(t(&long.a), t(&long.b));
        let (s0, s1) = minmax(t(&short.a), t(&short.b));
        let gap = (s0 - l1).max(l0 - s1);
        if gap > prm.max_gap {
            return None;
        }
        let joint = pm.combined(qm).axis();
        if joint.mean_square_residual > prm.max_fused_rms * prm.max_fused_rms {
            return None;
        }
        // the joint line must pass near all four endpoints: a heavy short
        // segment must not swallow a long slanted one (or vice versa)
        for x in [&p.a, &p.b, &q.a, &q.b] {
            if joint.distance(x.x, x.y).abs() > prm.max_line_distance {
                return None;
            }
        }
        Some(da.max(db) + gap.max(0.0) * 0.1)
    }

    /// `Some(score)` when `inner` lies within the extent and error envelope of
    /// `outer` (a map segment), so fusing it refines `outer` without growing
    /// it. This is what lets a revisit (the same wall seen again after its map
    /// segment merged with others and was refitted) land in the segment it
    /// belongs to instead of starting a near-duplicate: the fused fit may be
    /// as rough as the rougher of the two (a rough piece seen again matches
    /// its own earlier copy); the endpoints must still lie within
    /// `max_line_distance` of the line, which keeps recessed doors apart.
    fn absorbable(
        &self,
        outer: &Shape,
        om: &Moments,
        outer_rms: f64,
        inner: &Shape,
        im: &Moments,
        inner_rms: f64,
    ) -> Option<f64> {
        let prm = &self.params;
        let tol = prm.max_line_distance;
        // A short observation's direction is noisy: its angle may be as large
        // as its endpoints' tolerance allows.
        let n = Vector2::new(-outer.direction.y, outer.direction.x);
        let da = n.dot(&(inner.a - outer.centroid)).abs();
        let db = n.dot(&(inner.b - outer.centroid)).abs();
        if da > tol || db > tol {
            return None;
        }
        let t = |x: &Point2<f64>| outer.direction.dot(&(x - outer.centroid));
        let (l0, l1) = minmax(t(&outer.a), t(&outer.b));
        let (s0, s1) = minmax(t(&inner.a), t(&inner.b));
        if s0 < l0 - tol || s1 > l1 + tol {
            return None;
        }
        // cos(atan(tol / length)), without the trigonometry
        let len = inner.length.max(1e-9);
        let cos_short = len / len.hypot(tol);
        if outer.direction.dot(&inner.direction).abs() < self.cos_max_angle.min(cos_short) {
            return None;
        }
        let joint = om.combined(im).axis();
        let rough = prm.max_fused_rms.max(outer_rms.max(inner_rms));
        // (the slack covers the rounding of an observation seen again exactly)
        if joint.mean_square_residual > rough * rough * (1.0 + 1e-6) {
            return None;
        }
        for x in [&outer.a, &outer.b, &inner.a, &inner.b] {
            if joint.distance(x.x, x.y).abs() > tol {
                return None;
            }
        }
        Some(da.max(db))
    }

    fn cell_range(&self, s: &Segment, margin: f64) -> (i32, i32, i32, i32) {
        let cs = self.params.cell_size;
        let f = |v: f64| {
            (v / cs)
                .floor()
                .clamp(i32::MIN as f64 / 2.0, i32::MAX as f64 / 2.0) as i32
        };
        (
            f(s.a.x.min(s.b.x) - margin),
            f(s.a.y.min(s.b.y) - margin),
            f(s.a.x.max(s.b.x) + margin),
            f(s.a.y.max(s.b.y) + margin),
        )
    }

    fn collect_candidates(&mut self, s: &Segment, margin: f64, except: Option<u32>) {
        self.candidates.clear();
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.stamp.iter_mut().for_each(|x| *x = 0);
            self.epoch = 1;
        }
        let (x0, y0, x1, y1) = self.cell_range(s, margin);
        for gx in x0..=x1 {
            for gy in y0..=y1 {
                if let Some(list) = self.grid.get(&(gx, gy)) {
                    for &i in list {
                        if self.stamp[i as usize] != self.epoch
                            && Some(i) != except
                            && self.entries[i as usize].alive
                        {
                            self.stamp[i as usize] = self.epoch;
                            self.candidates.push(i);
                        }
                    }
                }
            }
        }
    }

    fn register(&mut self, idx: u32) {
        let seg = self.entries[idx as usize].segment;
        // segments are registered by their own bounding box; queries add the margin
        let cells = self.cell_range(&seg, 0.0);
        if cells == self.entries[idx as usize].cells {
            return;
        }
        self.unregister(idx);
        let (x0, y0, x1, y1) = cells;
        for gx in x0..=x1 {
            for gy in y0..=y1 {
                self.grid.entry((gx, gy)).or_default().push(idx);
            }
        }
        self.entries[idx as usize].cells = cells;
    }

    fn unregister(&mut self, idx: u32) {
        let (x0, y0, x1, y1) = self.entries[idx as usize].cells;
        for gx in x0..=x1 {
            for gy in y0..=y1 {
                if let Some(list) = self.grid.get_mut(&(gx, gy)) {
                    if let Some(p) = list.iter().position(|&i| i == idx) {
                        list.swap_remove(p);
                    }
                }
            }
        }
        self.entries[idx as usize].cells = (0, 0, -1, -1);
    }

    fn mark_dirty(&mut self, idx: u32) {
        let e = &mut self.entries[idx as usize];
        if !e.dirty {
            e.dirty = true;
            self.dirty.push(idx);
        }
    }

    fn to_map_segment(&self, e: &Entry, revision: u32) -> MapSegment {
        let (segment, seen_from_left) = oriented_by_view(e.segment, &e.view);
        MapSegment {
            id: e.id,
            revision,
            segment,
            observations: e.observations,
            points: e.points,
            residual: e.rms,
            seen_from_left,
        }
    }

    fn is_spurious(&self, e: &Entry) -> bool {
        e.observations < self.params.min_observations
            && e.segment.length() < self.params.spurious_max_length
    }

    /// Emit the segments that have not changed for `settle_scans` scans as of
    /// `scan_index` (first time: revision 0; again after a change: revision + 1).
    /// Spurious segments (fewer than `min_observations`, shorter than
    /// `spurious_max_length`) are dropped at this point and counted in the stats.
    pub fn take_settled(&mut self, scan_index: u64) -> Vec<MapSegment> {
        let settle = self.params.settle_scans;
        self.settle_where(|e| e.last_changed.saturating_add(settle) <= scan_index)
    }

    /// Settle everything (end of stream).
    pub fn finish(&mut self) -> Vec<MapSegment> {
        self.settle_where(|_| true)
    }

    /// Ids of emitted segments that were later merged into another segment
    /// (whose id and new revision carry the fused geometry); cleared on return.
    pub fn take_retired(&mut self) -> Vec<u64> {
        std::mem::take(&mut self.retired)
    }

    fn settle_where(&mut self, ready: impl Fn(&Entry) -> bool) -> Vec<MapSegment> {
        let mut out = Vec::new();
        let mut keep = Vec::new();
        let dirty = std::mem::take(&mut self.dirty);
        for idx in dirty {
            let e = &self.entries[idx as usize];
            if !e.alive {
                if e.dirty {
                    self.entries[idx as usize].dirty = false;
                    self.free.push(idx);
                }
                continue;
            }
            if !ready(e) {
                keep.push(idx);
                continue;
            }
            if e.emitted_revision.is_none() && self.is_spurious(e) {
                self.stats.dropped_spurious_segments += 1;
                self.stats.dropped_spurious_points += e.points as u64;
                self.unregister(idx);
                let e = &mut self.entries[idx as usize];
                e.alive = false;
                e.dirty = false;
                self.free.push(idx);
                continue;
            }
            let revision = e.emitted_revision.unwrap_or(0);
            let ms = self.to_map_segment(e, revision);
            self.stats.emitted += 1;
            if revision > 0 {
                self.stats.re_emitted += 1;
            }
            out.push(ms);
            let e = &mut self.entries[idx as usize];
            e.emitted_revision = Some(revision + 1);
            e.dirty = false;
        }
        self.dirty = keep;
        out.sort_by_key(|m| m.id);
        out
    }
}

/// The unit normal of `s` pointing to the side `viewpoint` is on (zero when
/// the viewpoint lies on its line).
fn view_normal(s: &Segment, viewpoint: &Point2<f64>) -> Vector2<f64> {
    let len = s.length();
    let side = s.signed_line_distance(viewpoint);
    if len <= 0.0 || !len.is_finite() || side == 0.0 || !side.is_finite() {
        return Vector2::zeros();
    }
    let d = s.direction();
    Vector2::new(-d.y, d.x) * side.signum()
}

/// `s` turned so that the summed view normal lies on its left, and whether
/// there was a view to turn it by.
fn oriented_by_view(s: Segment, view: &Vector2<f64>) -> (Segment, bool) {
    let d = s.b - s.a;
    let side = Vector2::new(-d.y, d.x).dot(view);
    if side > 0.0 {
        (s, true)
    } else if side < 0.0 {
        (Segment::new(s.b, s.a), true)
    } else {
        (s, false)
    }
}

fn minmax(a: f64, b: f64) -> (f64, f64) {
    if a <= b {
        (a, b)
    } else {
        (b, a)
    }
}

/// The points with the smallest and largest projection on `d`.
fn extremes(d: &Vector2<f64>, pts: &[Point2<f64>]) -> (Point2<f64>, Point2<f64>) {
    let mut lo = pts[0];
    let mut hi = pts[0];
    let (mut tl, mut th) = (d.dot(&pts[0].coords), d.dot(&pts[0].coords));
    for p in &pts[1..] {
        let t = d.dot(&p.coords);
        if t < tl {
            tl = t;
            lo = *p;
        }
        if t > th {
            th = t;
            hi = *p;
        }
    }
    (lo, hi)
}

/// Recompute the line, the segment (extremes projected on the line) and the RMS.
fn refit(e: &mut Entry) {
    let fit = e.moments.axis();
    let (lo, hi) = extremes(&fit.direction, &[e.end_a, e.end_b]);
    e.end_a = lo;
    e.end_b = hi;
    e.segment = Segment::new(fit.project(lo.x, lo.y), fit.project(hi.x, hi.y));
    e.direction = fit.direction;
    e.rms = fit.mean_square_residual.sqrt();
}

/// A [`ScanSegment`] standing for a bare segment: `points` points evenly spread
/// along it (its moments are those of the uniform distribution on the segment).
pub fn scan_segment_from_segment(s: &Segment, points: u32) -> ScanSegment {
    let c = s.midpoint();
    let d = s.b - s.a;
    let w = points as f64;
    // scatter of a uniform distribution along d: w · d dᵀ / 12
    let moments = Moments {
        weight: w,
        cx: c.x,
        cy: c.y,
        sxx: w * d.x * d.x / 12.0,
        sxy: w * d.x * d.y / 12.0,
        syy: w * d.y * d.y / 12.0,
    };
    let n = Vector2::new(-s.direction().y, s.direction().x);
    ScanSegment {
        segment: *s,
        line: crate::line::Line::from_point_normal(c, n),
        points,
        residual: 0.0,
        moments,
        first_beam: 0,
        last_beam: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(x1: f64, y1: f64, x2: f64, y2: f64) -> ScanSegment {
        let s = Segment::from_coords(x1, y1, x2, y2);
        scan_segment_from_segment(&s, (s.length() / 0.02) as u32 + 2)
    }

    /// An observation whose points scatter `rms` across the line.
    fn rough(x1: f64, y1: f64, x2: f64, y2: f64, rms: f64) -> ScanSegment {
        let mut o = obs(x1, y1, x2, y2);
        let n = Vector2::new(-o.segment.direction().y, o.segment.direction().x);
        let w = o.moments.weight * rms * rms;
        o.moments.sxx += w * n.x * n.x;
        o.moments.sxy += w * n.x * n.y;
        o.moments.syy += w * n.y * n.y;
        o
    }

    #[test]
    fn overlapping_observations_fuse_and_extend() {
        let mut map = SegmentMap::new(SegmentMapParams::default());
        map.integrate(0, &[obs(0.0, 0.0, 2.0, 0.0)]);
        map.integrate(1, &[obs(1.5, 0.01, 4.0, 0.01)]);
        map.integrate(2, &[obs(3.9, 0.0, 6.0, 0.005)]);
        assert_eq!(map.len(), 1);
        let s = map.snapshot()[0];
        assert!((s.segment.length() - 6.0).abs() < 0.02, "{:?}", s.segment);
        assert_eq!(s.observations, 3);
        assert_eq!(map.stats().fused_observations, 2);
    }

    #[test]
    fn recessed_door_and_far_gap_stay_apart() {
        let mut map = SegmentMap::new(SegmentMapParams::default());
        for k in 0..50u64 {
            let j = (k % 5) as f64 * 0.004;
            map.integrate(
                k,
                &[
                    obs(-3.0, j, 0.5, j),              // wall left of the door
                    obs(0.52, 0.1 + j, 1.38, 0.1 + j), // door recessed 10 cm
                    obs(1.4, j, 4.0, j),               // wall right of the door
                    obs(5.0, j, 7.0, j),               // wall beyond a 1 m opening
                ],
            );
        }
        let out = map.finish();
        assert_eq!(out.len(), 4, "{out:#?}");
        assert!(out
            .iter()
            .any(|m| (m.segment.midpoint().y - 0.1).abs() < 0.01
                && (m.segment.length() - 0.86).abs() < 0.02));
    }

    #[test]
    fn a_segment_is_emitted_with_the_side_its_laser_saw_on_its_left() {
        // One wall along y = 0 seen from below, observed in both directions;
        // another along y = 2 seen from below too (a corridor's far side).
        let mut map = SegmentMap::new(SegmentMapParams::default());
        let below = Point2::new(1.0, -1.5);
        map.integrate_seen_from(0, below, &[obs(0.0, 0.0, 2.0, 0.0)]);
        map.integrate_seen_from(1, below, &[obs(2.5, 0.0, 0.5, 0.0)]);
        map.integrate_seen_from(2, below, &[obs(4.0, 2.0, 6.0, 2.0)]);
        let out = map.finish();
        assert_eq!(out.len(), 2, "{out:#?}");
        for m in &out {
            assert!(m.seen_from_left, "{m:?}");
            let d = m.segment.b - m.segment.a;
            let left = Vector2::new(-d.y, d.x);
            assert!(left.dot(&(below - m.segment.a)) > 0.0, "{m:?}");
        }
        // Seen from below, a wall along +x runs towards -x; from above, towards +x.
        assert!(out[0].segment.a.x > out[0].segment.b.x, "{:?}", out[0]);
        let mut map = SegmentMap::new(SegmentMapParams::default());
        map.integrate_seen_from(0, Point2::new(1.0, 1.5), &[obs(2.0, 0.0, 0.0, 0.0)]);
        let m = map.finish()[0];
        assert!(m.seen_from_left && m.segment.a.x < m.segment.b.x, "{m:?}");
        // Without a viewpoint the orientation means nothing, and says so.
        let mut map = SegmentMap::new(SegmentMapParams::default());
        map.integrate(0, &[obs(0.0, 0.0, 2.0, 0.0)]);
        assert!(!map.finish()[0].seen_from_left);
    }

    #[test]
    fn bridging_observation_merges_two_map_segments() {
        let mut map = SegmentMap::new(SegmentMapParams::default());
        map.integrate(0, &[obs(0.0, 0.0, 2.0, 0.0), obs(3.0, 0.0, 5.0, 0.0)]);
        assert_eq!(map.len(), 2);
        map.integrate(1, &[obs(1.8, 0.0, 3.2, 0.0)]);
        assert_eq!(map.len(), 1);
        assert_eq!(map.stats().merged_segments, 1);
    }

    #[test]
    fn settling_revisions_retirement_and_spurious_drops() {
        let params = SegmentMapParams {
            settle_scans: 10,
            ..Default::default()
        };
        let mut map = SegmentMap::new(params);
        map.integrate(0, &[obs(0.0, 0.0, 2.0, 0.0), obs(10.0, 10.0, 10.08, 10.1)]);
        map.integrate(1, &[obs(0.0, 0.0, 2.0, 0.0)]);
        assert!(map.take_settled(5).is_empty());
        let first = map.take_settled(11);
        assert_eq!(
            first.len(),
            1,
            "the short one-off segment is dropped: {first:#?}"
        );
        assert_eq!(first[0].revision, 0);
        assert_eq!(map.stats().dropped_spurious_segments, 1);
        assert!(map.stats().dropped_spurious_points > 0);
        assert!(map.take_settled(30).is_empty(), "nothing changed");
        map.integrate(40, &[obs(1.0, 0.0, 3.0, 0.0)]);
        assert!(map.take_settled(45).is_empty());
        let again = map.take_settled(50);
        assert_eq!(again.len(), 1);
        assert_eq!((again[0].id, again[0].revision), (first[0].id, 1));
        assert!(again[0].segment.length() > 2.9);
        // a second settled segment that is then bridged into the first retires
        map.integrate(60, &[obs(3.4, 0.0, 5.0, 0.0), obs(3.4, 0.0, 5.0, 0.0)]);
        let b = map.take_settled(100);
        assert_eq!(b.len(), 1);
        map.integrate(101, &[obs(2.9, 0.0, 3.5, 0.0)]);
        assert_eq!(map.take_retired(), vec![b[0].id]);
        let fin = map.finish();
        assert_eq!(fin.len(), 1);
        assert_eq!((fin[0].id, fin[0].revision), (first[0].id, 2));
    }

    #[test]
    fn revisits_refine_refitted_segments_instead_of_duplicating_them() {
        // One lap: short, slightly tilted pieces along a wall, then the
        // pieces that bridge them into one long refitted map segment.
        let lap: Vec<ScanSegment> = (0..10)
            .map(|k| {
                let x = k as f64 * 0.5;
                let tilt = if k % 2 == 0 { 0.012 } else { -0.012 };
                obs(x, -tilt, x + 0.45, tilt)
            })
            .chain([obs(0.0, 0.0, 5.0, 0.0)])
            .chain([
                // a rough piece (RMS above max_fused_rms) seen again and again
                rough(6.0, 2.0, 7.0, 2.0, 0.03),
            ])
            .collect();
        let mut map = SegmentMap::new(SegmentMapParams::default());
        let mut counts = Vec::new();
        for revisit in 0..4u64 {
            for (k, o) in lap.iter().enumerate() {
                map.integrate(revisit * 100 + k as u64, std::slice::from_ref(o));
            }
            counts.push(map.len());
        }
        assert_eq!(counts, vec![2, 2, 2, 2], "{:#?}", map.snapshot());
        let wall = map
            .snapshot()
            .into_iter()
            .find(|m| m.segment.midpoint().y.abs() < 0.1)
            .unwrap();
        assert_eq!(wall.observations, 44);
        assert!((wall.segment.length() - 5.0).abs() < 0.02, "{wall:?}");
    }

    #[test]
    fn absorbed_observations_do_not_extend_a_segment() {
        let mut map = SegmentMap::new(SegmentMapParams::default());
        map.integrate(0, &[obs(0.0, 0.0, 1.0, 0.0)]);
        // within the extent but tilted more than max_angle: absorbed
        map.integrate(1, &[obs(0.4, -0.006, 0.55, 0.006)]);
        assert_eq!(map.len(), 1);
        assert_eq!(map.snapshot()[0].observations, 2);
        // the same tilt past the end: a new segment, the first keeps its length
        map.integrate(2, &[obs(0.97, -0.006, 1.12, 0.006)]);
        assert_eq!(map.len(), 2, "{:#?}", map.snapshot());
        let first = map
            .snapshot()
            .into_iter()
            .find(|m| m.observations == 2)
            .unwrap();
        assert!((first.segment.length() - 1.0).abs() < 0.005, "{first:?}");
    }

    #[test]
    fn non_finite_observations_are_counted_not_fused() {
        let mut map = SegmentMap::new(SegmentMapParams::default());
        map.integrate(0, &[obs(f64::NAN, 0.0, 1.0, 0.0)]);
        assert_eq!(map.len(), 0);
        assert_eq!(map.stats().rejected_observations, 1);
    }
}
