//! The changes a new building or another segmenter brings, applied to a
//! labelled map: other units (coordinates scaled), segments split in two,
//! neighbouring collinear segments merged, noise on the end points, and
//! doors recessed by another depth (walls of another thickness). Every
//! change keeps each segment's label (a merged segment takes the label that
//! covers most of its length) and its group.

use std::fmt;
use std::str::FromStr;

use features::FeatureParams;
use geometry::{Label, Point2, Segment, Vector2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One change, as written on the command line (`scale:0.8`, `split`,
/// `merge`, `noise:0.03`, `recess:0.25`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Perturbation {
    /// Every coordinate multiplied by this.
    Scale(f64),
    /// Every segment split in two at a uniform random point of its middle
    /// 80 % (both pieces keep the label).
    Split,
    /// Neighbouring collinear segments of a group merged, greedily, while
    /// their nearest ends are at most [`MERGE_MAX_GAP`] apart, their
    /// directions within [`MERGE_MAX_ANGLE`] and each one's far end within
    /// [`MERGE_MAX_OFFSET`] of the other's line.
    Merge,
    /// Every end point moved by a Gaussian of this standard deviation (m)
    /// in x and in y.
    Noise(f64),
    /// Every door that lies on a wall line moved across it, so that its
    /// depth (`features::SegmentFeatures::depth`, default thresholds) is
    /// this many metres: the same doors in walls of another thickness, or
    /// behind frames of another depth. Doors on no wall line, and every
    /// other segment, stay where they are.
    Recess(f64),
    /// The whole map turned by this many degrees about its centre: the same
    /// building drawn in another frame (a map's axes are wherever its SLAM
    /// started). Nothing lintel computes may depend on them.
    Rotate(f64),
}

/// The segments turned by `degrees` about the centre of their end points'
/// bounding box (a rotation keeps lengths, angles and sides).
fn rotate_about_centre(segments: &[Segment], degrees: f64) -> Vec<Segment> {
    let (mut lo, mut hi) = (
        Point2::new(f64::INFINITY, f64::INFINITY),
        Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
    );
    for p in segments.iter().flat_map(|s| [s.a, s.b]) {
        lo = Point2::new(lo.x.min(p.x), lo.y.min(p.y));
        hi = Point2::new(hi.x.max(p.x), hi.y.max(p.y));
    }
    let c = nalgebra::center(&lo, &hi);
    let (sin, cos) = degrees.to_radians().sin_cos();
    let turn = |p: Point2<f64>| {
        let d = p - c;
        c + Vector2::new(cos * d.x - sin * d.y, sin * d.x + cos * d.y)
    };
    segments
        .iter()
        .map(|s| Segment::new(turn(s.a), turn(s.b)))
        .collect()
}

/// Merge limits, fixed in advance (a line extractor with a 5 cm tolerance).
pub const MERGE_MAX_GAP: f64 = 0.2;
pub const MERGE_MAX_ANGLE: f64 = 5.0 * std::f64::consts::PI / 180.0;
pub const MERGE_MAX_OFFSET: f64 = 0.05;

impl fmt::Display for Perturbation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Perturbation::Scale(s) => write!(f, "scale:{s}"),
            Perturbation::Split => write!(f, "split"),
            Perturbation::Merge => write!(f, "merge"),
            Perturbation::Noise(s) => write!(f, "noise:{s}"),
            Perturbation::Recess(d) => write!(f, "recess:{d}"),
            Perturbation::Rotate(d) => write!(f, "rotate:{d}"),
        }
    }
}

impl FromStr for Perturbation {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (name, arg) = match s.split_once(':') {
            Some((n, a)) => (n, Some(a)),
            None => (s, None),
        };
        // A factor or a noise must be positive; a recess may be 0 (a door
        // flush with its wall).
        let number = |what: &str, zero_too: bool| -> Result<f64, String> {
            let a = arg.ok_or_else(|| format!("`{name}` needs a value: `{name}:{what}`"))?;
            let v: f64 = a
                .parse()
                .map_err(|_| format!("`{s}`: `{a}` is not a number"))?;
            if v.is_finite() && (v > 0.0 || (zero_too && v == 0.0)) {
                Ok(v)
            } else if zero_too {
                Err(format!(
                    "`{s}`: the value must be a number of metres, 0 or more"
                ))
            } else {
                Err(format!("`{s}`: the value must be a positive number"))
            }
        };
        let bare = |p: Perturbation| match arg {
            Some(_) => Err(format!("`{name}` takes no value")),
            None => Ok(p),
        };
        match name {
            "scale" => Ok(Perturbation::Scale(number("FACTOR", false)?)),
            "noise" => Ok(Perturbation::Noise(number("METRES", false)?)),
            "recess" => Ok(Perturbation::Recess(number("METRES", true)?)),
            "rotate" => {
                let a = arg.ok_or("`rotate` needs a value: `rotate:DEGREES`")?;
                match a.parse::<f64>() {
                    Ok(v) if v.is_finite() => Ok(Perturbation::Rotate(v)),
                    _ => Err(format!("`{s}`: `{a}` is not a number of degrees")),
                }
            }
            "split" => bare(Perturbation::Split),
            "merge" => bare(Perturbation::Merge),
            _ => Err(format!(
                "`{s}` is not a change: use scale:FACTOR, split, merge, noise:METRES, recess:METRES or rotate:DEGREES"
            )),
        }
    }
}

/// A labelled map after a change.
#[derive(Debug, Clone, PartialEq)]
pub struct PerturbedMap {
    pub segments: Vec<Segment>,
    pub labels: Vec<Option<Label>>,
    pub groups: Option<Vec<u32>>,
    /// Per segment, seen from its left (empty when the input's view is unknown).
    pub seen_from_left: Vec<bool>,
}

impl Perturbation {
    /// Whether the change is drawn at random (a seed moves it): a split's
    /// points and the noise. The others give the same map whatever the seed.
    pub fn is_random(&self) -> bool {
        matches!(self, Perturbation::Split | Perturbation::Noise(_))
    }

    /// The map after this change; `seed` drives the random ones. Each
    /// segment keeps the side it was seen from (`seen_from_left`, per
    /// segment, or empty when unknown).
    pub fn apply(
        &self,
        segments: &[Segment],
        labels: &[Option<Label>],
        groups: Option<&[u32]>,
        seen_from_left: &[bool],
        seed: u64,
    ) -> PerturbedMap {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let group = |i: usize| groups.map(|g| g[i]);
        let seen = if seen_from_left.len() == segments.len() {
            seen_from_left
        } else {
            &[]
        };
        match *self {
            Perturbation::Scale(f) => PerturbedMap {
                segments: segments
                    .iter()
                    .map(|s| Segment::from_coords(s.a.x * f, s.a.y * f, s.b.x * f, s.b.y * f))
                    .collect(),
                labels: labels.to_vec(),
                groups: groups.map(<[u32]>::to_vec),
                seen_from_left: seen.to_vec(),
            },
            Perturbation::Noise(sd) => {
                let mut gauss = || {
                    // Box–Muller: two uniforms, one normal.
                    let u: f64 = rng.random_range(f64::EPSILON..1.0);
                    let v: f64 = rng.random_range(0.0..1.0);
                    sd * (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
                };
                PerturbedMap {
                    segments: segments
                        .iter()
                        .map(|s| {
                            Segment::from_coords(
                                s.a.x + gauss(),
                                s.a.y + gauss(),
                                s.b.x + gauss(),
                                s.b.y + gauss(),
                            )
                        })
                        .collect(),
                    labels: labels.to_vec(),
                    groups: groups.map(<[u32]>::to_vec),
                    seen_from_left: seen.to_vec(),
                }
            }
            Perturbation::Split => {
                let mut out = PerturbedMap {
                    segments: Vec::with_capacity(2 * segments.len()),
                    labels: Vec::with_capacity(2 * segments.len()),
                    groups: groups.map(|_| Vec::with_capacity(2 * segments.len())),
                    seen_from_left: Vec::with_capacity(2 * seen.len()),
                };
                for (i, s) in segments.iter().enumerate() {
                    let t: f64 = rng.random_range(0.1..0.9);
                    let m: Point2<f64> = s.a + (s.b - s.a) * t;
                    for piece in [Segment::new(s.a, m), Segment::new(m, s.b)] {
                        out.segments.push(piece);
                        out.labels.push(labels.get(i).copied().flatten());
                        if let (Some(g), Some(v)) = (out.groups.as_mut(), group(i)) {
                            g.push(v);
                        }
                        if let Some(&v) = seen.get(i) {
                            out.seen_from_left.push(v);
                        }
                    }
                }
                out
            }
            Perturbation::Merge => merge_collinear(segments, labels, groups, seen),
            Perturbation::Recess(depth) => PerturbedMap {
                segments: recess_doors(segments, labels, groups, seen, depth),
                labels: labels.to_vec(),
                groups: groups.map(<[u32]>::to_vec),
                seen_from_left: seen.to_vec(),
            },
            Perturbation::Rotate(degrees) => PerturbedMap {
                segments: rotate_about_centre(segments, degrees),
                labels: labels.to_vec(),
                groups: groups.map(<[u32]>::to_vec),
                seen_from_left: seen.to_vec(),
            },
        }
    }
}

/// How far a door is moved to learn which way its depth grows (m).
const RECESS_PROBE: f64 = 0.01;
/// Corrections after the first move: a door that comes within the wall
/// surface's band shapes the fit it is measured against, so one move along
/// the probe's slope falls short, and a few more close the gap.
const RECESS_STEPS: usize = 6;

/// The segments with every door on a wall line moved across that line to
/// `depth`. Depth is measured against the wall's surface and away from its
/// open side, both of which the features decide; rather than repeat that
/// here, each door is moved by a small probe along its own normal, and the
/// change of its depth gives the direction (and the cosine of its angle to
/// the line). A door whose depth does not follow the probe (it left its
/// line) stays where it is. Near the band's edge (`wall_surface_band`),
/// depth jumps, and a door comes as close to `depth` as the jump allows.
fn recess_doors(
    segments: &[Segment],
    labels: &[Option<Label>],
    groups: Option<&[u32]>,
    seen: &[bool],
    depth: f64,
) -> Vec<Segment> {
    let params = FeatureParams::default();
    let depths = |segs: &[Segment]| -> Vec<Option<f64>> {
        features::build_features_seen(segs, groups, seen, &params)
            .segments
            .iter()
            .map(|f| f.depth)
            .collect()
    };
    let is_door = |i: usize| labels.get(i).copied().flatten() == Some(Label::Door);
    let shift = |s: &Segment, by: f64| {
        let d = s.direction();
        let v = Vector2::new(-d.y, d.x) * by;
        Segment::new(s.a + v, s.b + v)
    };
    let before = depths(segments);
    let probed: Vec<Segment> = segments
        .iter()
        .enumerate()
        .map(|(i, s)| match before[i] {
            Some(_) if is_door(i) => shift(s, RECESS_PROBE),
            _ => *s,
        })
        .collect();
    let after = depths(&probed);
    // Per door that follows the probe: the depth's change per metre moved.
    let slope: Vec<Option<f64>> = (0..segments.len())
        .map(|i| match (before[i], after[i]) {
            (Some(d0), Some(d1)) if is_door(i) => {
                let k = (d1 - d0) / RECESS_PROBE;
                (0.5..=1.5).contains(&k.abs()).then_some(k)
            }
            _ => None,
        })
        .collect();
    // Depth jumps where a door enters the band of the wall's surface (and
    // then shapes the fit); there the steps swing about the jump, so each
    // door keeps the place that came closest.
    let mut out = segments.to_vec();
    let mut best: Vec<(f64, Segment)> = (0..out.len())
        .map(|i| {
            (
                before[i].map_or(f64::INFINITY, |d| (depth - d).abs()),
                out[i],
            )
        })
        .collect();
    let mut now = before;
    for _ in 0..RECESS_STEPS {
        let mut moved = false;
        for i in 0..out.len() {
            if let (Some(k), Some(d)) = (slope[i], now[i]) {
                if (depth - d).abs() > 1e-9 {
                    out[i] = shift(&out[i], (depth - d) / k);
                    moved = true;
                }
            }
        }
        if !moved {
            break;
        }
        now = depths(&out);
        for i in 0..out.len() {
            if let (Some(_), Some(d)) = (slope[i], now[i]) {
                if (depth - d).abs() < best[i].0 {
                    best[i] = ((depth - d).abs(), out[i]);
                }
            }
        }
    }
    out = best.into_iter().map(|(_, s)| s).collect();
    out
}

/// Whether `s` and `t` are neighbouring and collinear within the merge limits.
fn mergeable(s: &Segment, t: &Segment) -> bool {
    features::collinear_within(s, t, MERGE_MAX_GAP, MERGE_MAX_ANGLE, MERGE_MAX_OFFSET)
}

/// The segment spanning both: the two farthest apart of the four ends.
fn span(s: &Segment, t: &Segment) -> Segment {
    let ends = [s.a, s.b, t.a, t.b];
    let mut best = (0.0, s.a, s.b);
    for i in 0..4 {
        for j in i + 1..4 {
            let d = (ends[i] - ends[j]).norm();
            if d > best.0 {
                best = (d, ends[i], ends[j]);
            }
        }
    }
    Segment::new(best.1, best.2)
}

fn merge_collinear(
    segments: &[Segment],
    labels: &[Option<Label>],
    groups: Option<&[u32]>,
    seen: &[bool],
) -> PerturbedMap {
    // Each merged piece: its segment, the length per label it covers, its
    // group, and whether it was seen from its left.
    let mut pieces: Vec<(Segment, [f64; 4], Option<u32>, bool)> = segments
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let mut cover = [0.0; 4];
            let slot = labels.get(i).copied().flatten().map_or(3, Label::index);
            cover[slot] = s.length();
            (*s, cover, groups.map(|g| g[i]), seen.get(i) == Some(&true))
        })
        .collect();
    // Greedy: merge the first mergeable pair until none is left (maps are
    // small; a pass is quadratic).
    loop {
        let mut found = None;
        'outer: for i in 0..pieces.len() {
            for j in i + 1..pieces.len() {
                if pieces[i].2 == pieces[j].2 && mergeable(&pieces[i].0, &pieces[j].0) {
                    found = Some((i, j));
                    break 'outer;
                }
            }
        }
        let Some((i, j)) = found else { break };
        let (t, cover_t, _, t_seen) = pieces.remove(j);
        let p = &mut pieces[i];
        let merged = span(&p.0, &t);
        // A seen piece keeps the way it runs (its seen side stays on its left).
        p.0 = if p.3 && (merged.b - merged.a).dot(&(p.0.b - p.0.a)) < 0.0 {
            Segment::new(merged.b, merged.a)
        } else {
            merged
        };
        p.3 &= t_seen;
        for k in 0..4 {
            p.1[k] += cover_t[k];
        }
    }
    let label_of = |cover: &[f64; 4]| {
        let best = (0..4).fold(0, |b, k| if cover[k] > cover[b] { k } else { b });
        Label::from_index(best) // index 3 (unlabelled) gives None
    };
    PerturbedMap {
        segments: pieces.iter().map(|p| p.0).collect(),
        labels: pieces.iter().map(|p| label_of(&p.1)).collect(),
        groups: groups.map(|_| pieces.iter().map(|p| p.2.unwrap_or(0)).collect()),
        seen_from_left: if seen.is_empty() {
            Vec::new()
        } else {
            pieces.iter().map(|p| p.3).collect()
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall_door_wall() -> (Vec<Segment>, Vec<Option<Label>>) {
        (
            vec![
                Segment::from_coords(0.0, 0.0, 3.0, 0.0),
                Segment::from_coords(3.1, 0.01, 4.0, 0.01),
                Segment::from_coords(4.1, 0.0, 8.0, 0.0),
                Segment::from_coords(4.0, 2.0, 4.0, 2.5),
            ],
            vec![
                Some(Label::Wall),
                Some(Label::Door),
                Some(Label::Wall),
                Some(Label::Other),
            ],
        )
    }

    #[test]
    fn changes_parse_and_print() {
        for s in [
            "scale:0.8",
            "split",
            "merge",
            "noise:0.03",
            "recess:0.25",
            "recess:0",
            "rotate:30",
            "rotate:-45",
        ] {
            assert_eq!(s.parse::<Perturbation>().unwrap().to_string(), s);
        }
        for bad in [
            "scale",
            "scale:0",
            "scale:x",
            "split:2",
            "shear:1",
            "rotate",
            "rotate:x",
            "rotate:inf",
            "noise:-1",
            "noise:0",
            "recess",
            "recess:-0.1",
            "recess:inf",
        ] {
            assert!(bad.parse::<Perturbation>().is_err(), "{bad}");
        }
    }

    /// A corridor 2 m wide whose lower wall has two doors recessed 9 cm
    /// away from it (as every radish-rm door is drawn), one of them drawn
    /// with its ends the other way round.
    fn corridor_with_recessed_doors() -> (Vec<Segment>, Vec<Option<Label>>) {
        use Label::{Door, Other, Wall};
        [
            (0.0, 0.0, 3.0, 0.0, Wall),
            (3.05, -0.09, 3.95, -0.09, Door),
            (4.0, 0.0, 7.0, 0.0, Wall),
            (7.95, -0.09, 7.05, -0.09, Door),
            (8.0, 0.0, 11.0, 0.0, Wall),
            (0.0, 2.0, 11.0, 2.0, Wall),
            (5.0, 1.0, 5.4, 1.2, Other),
        ]
        .into_iter()
        .map(|(x1, y1, x2, y2, l)| (Segment::from_coords(x1, y1, x2, y2), Some(l)))
        .unzip()
    }

    #[test]
    fn recess_moves_each_door_to_the_depth_and_nothing_else() {
        let (s, l) = corridor_with_recessed_doors();
        let params = FeatureParams::default();
        let depth = |segs: &[Segment], i: usize| {
            features::build_features(segs, &params).segments[i]
                .depth
                .unwrap()
        };
        assert!((depth(&s, 1) - 0.09).abs() < 1e-9, "{}", depth(&s, 1));
        for (r, y, within) in [
            (0.25, -0.25, 1e-6),
            (0.15, -0.15, 1e-6),
            (0.05, -0.05, 0.015),
            // flush with the wall: inside its surface's band
            (0.0, 0.0, 0.015),
        ] {
            let m = Perturbation::Recess(r).apply(&s, &l, None, &[], 0);
            assert_eq!(m.labels, l);
            for door in [1, 3] {
                assert!((depth(&m.segments, door) - r).abs() <= within, "{r}");
                // Away from the corridor, the way it was recessed, and as long.
                assert!((m.segments[door].a.y - y).abs() <= within);
                assert!((m.segments[door].a.y - m.segments[door].b.y).abs() < 1e-9);
                assert!((m.segments[door].length() - 0.9).abs() < 1e-9);
            }
            for other in [0, 2, 4, 5, 6] {
                assert_eq!(m.segments[other], s[other]);
            }
        }
        assert_eq!(
            "recess:0.25".parse::<Perturbation>().unwrap(),
            Perturbation::Recess(0.25)
        );
    }

    #[test]
    fn only_a_split_and_the_noise_are_random() {
        let s = vec![Segment::from_coords(0.0, 0.0, 1.0, 0.0)];
        let l = vec![Some(Label::Wall)];
        for p in ["scale:0.8", "merge", "recess:0.1", "split", "noise:0.03"] {
            let p: Perturbation = p.parse().unwrap();
            let (one, other) = (p.apply(&s, &l, None, &[], 1), p.apply(&s, &l, None, &[], 2));
            assert_eq!(p.is_random(), one != other, "{p}");
        }
    }

    #[test]
    fn scale_and_noise_keep_labels() {
        let (s, l) = wall_door_wall();
        let m = Perturbation::Scale(1.25).apply(&s, &l, None, &[], 0);
        assert!((m.segments[1].length() - 0.9 * 1.25).abs() < 1e-9);
        assert_eq!(m.labels, l);
        let n = Perturbation::Noise(0.03).apply(&s, &l, None, &[], 5);
        let moved: f64 = s
            .iter()
            .zip(&n.segments)
            .map(|(a, b)| (a.a - b.a).norm() + (a.b - b.b).norm())
            .sum::<f64>()
            / 8.0;
        // Mean distance of a 2-D Gaussian of sd 3 cm: 3.76 cm; loose bounds.
        assert!((0.01..0.08).contains(&moved), "{moved}");
        assert_eq!(n, Perturbation::Noise(0.03).apply(&s, &l, None, &[], 5));
    }

    #[test]
    fn a_turn_keeps_lengths_labels_and_sides_and_a_full_turn_changes_nothing() {
        let (s, l) = wall_door_wall();
        let seen = vec![true, false, true, true];
        let m = Perturbation::Rotate(137.0).apply(&s, &l, Some(&[0, 0, 0, 1]), &seen, 0);
        assert_eq!(m.labels, l);
        assert_eq!(m.seen_from_left, seen);
        assert_eq!(m.groups.as_deref(), Some(&[0, 0, 0, 1][..]));
        for (a, b) in s.iter().zip(&m.segments) {
            assert!((a.length() - b.length()).abs() < 1e-9);
            // Turned, not only moved: the direction is 137° away.
            let turn =
                (b.direction().perp(&a.direction())).atan2(b.direction().dot(&a.direction()));
            assert!((turn.to_degrees().abs() - 137.0).abs() < 1e-6, "{turn}");
        }
        // About the centre of the map: its bounding box keeps its centre.
        let centre = |v: &[Segment]| {
            let xs = v.iter().flat_map(|x| [x.a.x, x.b.x]);
            let ys = v.iter().flat_map(|x| [x.a.y, x.b.y]);
            let (x0, x1) = xs.fold((f64::MAX, f64::MIN), |(lo, hi), x| (lo.min(x), hi.max(x)));
            let (y0, y1) = ys.fold((f64::MAX, f64::MIN), |(lo, hi), y| (lo.min(y), hi.max(y)));
            ((x0 + x1) / 2.0, (y0 + y1) / 2.0)
        };
        let full = Perturbation::Rotate(360.0).apply(&s, &l, None, &[], 0);
        for (a, b) in s.iter().zip(&full.segments) {
            assert!((a.a - b.a).norm() < 1e-9 && (a.b - b.b).norm() < 1e-9);
        }
        let quarter = Perturbation::Rotate(90.0).apply(&s, &l, None, &[], 0);
        let (c0, c1) = (centre(&s), centre(&quarter.segments));
        assert!((c0.0 - c1.0).abs() < 1e-9, "{c0:?} {c1:?}");
    }

    #[test]
    fn split_doubles_and_keeps_length() {
        let (s, l) = wall_door_wall();
        let g = vec![0, 0, 0, 1];
        let m = Perturbation::Split.apply(&s, &l, Some(&g), &[], 1);
        assert_eq!(m.segments.len(), 8);
        assert_eq!(m.groups.as_deref(), Some(&[0, 0, 0, 0, 0, 0, 1, 1][..]));
        for i in 0..4 {
            let (a, b) = (m.segments[2 * i], m.segments[2 * i + 1]);
            assert!((a.length() + b.length() - s[i].length()).abs() < 1e-9);
            assert!(a.length() >= 0.1 * s[i].length() - 1e-12);
            assert_eq!(m.labels[2 * i], l[i]);
        }
    }

    #[test]
    fn merge_joins_collinear_neighbours_by_the_longest_label() {
        let (s, l) = wall_door_wall();
        let m = Perturbation::Merge.apply(&s, &l, None, &[], 0);
        // The three collinear pieces become one 8 m wall; the stub stays.
        assert_eq!(m.segments.len(), 2);
        assert!((m.segments[0].length() - 8.0).abs() < 1e-3);
        assert_eq!(m.labels, vec![Some(Label::Wall), Some(Label::Other)]);
        // Another group is never merged into it.
        let m = Perturbation::Merge.apply(&s, &l, Some(&[0, 1, 0, 2]), &[], 0);
        assert_eq!(m.segments.len(), 4, "the door's group keeps it apart");
        // A recessed door (10 cm behind the wall line) is not collinear.
        let mut r = s.clone();
        r[1] = Segment::from_coords(3.1, -0.1, 4.0, -0.1);
        let m = Perturbation::Merge.apply(&r, &l, None, &[], 0);
        assert_eq!(m.segments.len(), 4);
    }

    #[test]
    fn a_seen_segment_keeps_the_side_it_was_seen_from() {
        // The walls run towards -x (seen from +y, as the segmenter orients them).
        let (s, l) = wall_door_wall();
        let s: Vec<Segment> = s.iter().map(|x| Segment::new(x.b, x.a)).collect();
        let seen = vec![true; s.len()];
        let m = Perturbation::Merge.apply(&s, &l, None, &seen, 0);
        assert_eq!(m.seen_from_left, vec![true, true]);
        assert!(m.segments[0].b.x < m.segments[0].a.x, "{:?}", m.segments[0]);
        let m = Perturbation::Split.apply(&s, &l, None, &seen, 3);
        assert_eq!(m.seen_from_left.len(), 8);
        for (piece, parent) in m.segments.iter().zip(s.iter().flat_map(|x| [x, x])) {
            assert!((piece.b - piece.a).dot(&(parent.b - parent.a)) > 0.0);
        }
        // Without a view, none is made up.
        assert!(Perturbation::Scale(0.8)
            .apply(&s, &l, None, &[], 0)
            .seen_from_left
            .is_empty());
    }
}
