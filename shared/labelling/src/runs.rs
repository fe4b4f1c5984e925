//! Runs: the pieces a segmenter cut from one straight surface, classified
//! as the one segment they are.
//!
//! A line extractor may cut a wall or a door anywhere (a gap in the scan, a
//! revisit, another segmenter's tolerance). Every feature of a piece then
//! changes with the cut, and every pair relation links two halves of one
//! door, which no training map shows. So a labelled map is learned from and
//! classified as its runs of touching collinear pieces
//! ([`features::runs_of`], whose limits were fixed in advance, tighter than
//! a door frame's step), and each piece takes its run's label.

use geometry::{Label, Point2, Segment};

/// How a map's segments join into runs, and the runs as segments.
#[derive(Debug, Clone, PartialEq)]
pub struct RunJoin {
    /// Per segment of the map, the index of its run.
    pub run_of: Vec<usize>,
    /// The runs, each spanning its pieces' two farthest ends.
    pub segments: Vec<Segment>,
    /// Per run, the label covering most of its pieces' length (`None` when
    /// most of it is unlabelled).
    pub labels: Vec<Option<Label>>,
    /// Per run, its pieces' group.
    pub groups: Option<Vec<u32>>,
    /// Per run, whether all its pieces were seen from their left (a run
    /// runs the way its longest piece does); empty when no view is known.
    pub seen_from_left: Vec<bool>,
}

impl RunJoin {
    /// The runs of `segments`; `None` when no two segments continue each
    /// other (the map is its own runs).
    pub fn of(
        segments: &[Segment],
        labels: &[Option<Label>],
        groups: Option<&[u32]>,
        seen_from_left: &[bool],
    ) -> Option<RunJoin> {
        let root = features::runs_of(segments, groups);
        if root.iter().enumerate().all(|(i, &r)| r == i) {
            return None;
        }
        // Runs numbered in the order of their first piece (a root is its
        // run's smallest index, so it comes first).
        let mut index_of_root = vec![usize::MAX; segments.len()];
        let mut members: Vec<Vec<usize>> = Vec::new();
        let mut run_of = Vec::with_capacity(segments.len());
        for (i, &r) in root.iter().enumerate() {
            if index_of_root[r] == usize::MAX {
                index_of_root[r] = members.len();
                members.push(Vec::new());
            }
            let k = index_of_root[r];
            members[k].push(i);
            run_of.push(k);
        }
        let runs: Vec<Segment> = members.iter().map(|m| span(segments, m)).collect();
        let run_labels = members
            .iter()
            .map(|m| {
                let mut cover = [0.0f64; 4];
                for &i in m {
                    let slot = labels.get(i).copied().flatten().map_or(3, Label::index);
                    cover[slot] += segments[i].length();
                }
                // Ties keep the first slot (door, wall, other, unlabelled).
                let best = (0..4).fold(0, |b, k| if cover[k] > cover[b] { k } else { b });
                Label::from_index(best)
            })
            .collect();
        let run_groups = groups
            .filter(|g| g.len() == segments.len())
            .map(|g| members.iter().map(|m| g[m[0]]).collect());
        let run_seen = if seen_from_left.len() == segments.len() {
            members
                .iter()
                .map(|m| m.iter().all(|&i| seen_from_left[i]))
                .collect()
        } else {
            Vec::new()
        };
        Some(RunJoin {
            run_of,
            segments: runs,
            labels: run_labels,
            groups: run_groups,
            seen_from_left: run_seen,
        })
    }

    /// How many pieces are labelled otherwise than their run: what joining
    /// costs at best, since each piece takes its run's label.
    pub fn pieces_against_their_run(&self, labels: &[Option<Label>]) -> usize {
        self.run_of
            .iter()
            .zip(labels)
            .filter(|&(&k, l)| l.is_some() && *l != self.labels[k])
            .count()
    }

    /// A value per run, given back to each piece.
    pub fn spread<T: Clone>(&self, per_run: &[T]) -> Vec<T> {
        self.run_of.iter().map(|&k| per_run[k].clone()).collect()
    }
}

/// The segment through the two farthest apart ends of `pieces` (a single
/// piece: itself).
fn span(segments: &[Segment], pieces: &[usize]) -> Segment {
    if let [only] = pieces {
        return segments[*only];
    }
    // Along the direction of the longest piece, the extreme ends.
    let longest = pieces
        .iter()
        .copied()
        .max_by(|&a, &b| segments[a].length().total_cmp(&segments[b].length()))
        .expect("a run has a piece");
    let dir = segments[longest].direction();
    let origin = segments[longest].a;
    let mut lo: (f64, Point2<f64>) = (f64::INFINITY, origin);
    let mut hi: (f64, Point2<f64>) = (f64::NEG_INFINITY, origin);
    for &i in pieces {
        for p in [segments[i].a, segments[i].b] {
            let t = (p - origin).dot(&dir);
            if t < lo.0 {
                lo = (t, p);
            }
            if t > hi.0 {
                hi = (t, p);
            }
        }
    }
    Segment::new(lo.1, hi.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_split_wall_is_one_run_and_a_recessed_door_stays_apart() {
        let segments = vec![
            Segment::from_coords(0.0, 0.0, 1.2, 0.0),
            Segment::from_coords(1.2, 0.0, 3.0, 0.0),
            // a door recessed 10 cm, then the wall again 10 cm on
            Segment::from_coords(3.1, -0.1, 4.0, -0.1),
            Segment::from_coords(4.1, 0.0, 6.0, 0.0),
            Segment::from_coords(6.0, 0.0, 6.5, 0.0),
        ];
        let labels = vec![
            Some(Label::Wall),
            Some(Label::Wall),
            Some(Label::Door),
            Some(Label::Wall),
            None,
        ];
        let j = RunJoin::of(&segments, &labels, None, &[]).expect("two runs join");
        assert_eq!(j.run_of, vec![0, 0, 1, 2, 2]);
        assert_eq!(j.segments[0], Segment::from_coords(0.0, 0.0, 3.0, 0.0));
        assert_eq!(j.segments[1], segments[2]);
        assert_eq!(j.segments[2], Segment::from_coords(4.1, 0.0, 6.5, 0.0));
        // The longer piece's label wins; an unlabelled piece does not.
        assert_eq!(
            j.labels,
            vec![Some(Label::Wall), Some(Label::Door), Some(Label::Wall)]
        );
        assert_eq!(j.pieces_against_their_run(&labels), 0);
        let mut mixed = labels.clone();
        mixed[1] = Some(Label::Other);
        assert_eq!(j.pieces_against_their_run(&mixed), 1);
        assert_eq!(j.spread(&["w", "d", "v"]), vec!["w", "w", "d", "v", "v"]);
    }

    #[test]
    fn a_map_without_cut_pieces_is_its_own_runs() {
        let segments = vec![
            Segment::from_coords(0.0, 0.0, 1.0, 0.0),
            Segment::from_coords(1.0, 0.0, 1.0, 1.0),
        ];
        assert_eq!(RunJoin::of(&segments, &[None, None], None, &[]), None);
    }

    #[test]
    fn a_split_map_joins_back_to_the_original() {
        let segments = vec![
            Segment::from_coords(0.0, 0.0, 4.0, 0.0),
            Segment::from_coords(4.5, 0.2, 5.5, 0.2),
            Segment::from_coords(0.0, 2.0, 0.0, 5.0),
        ];
        let labels = vec![Some(Label::Wall), Some(Label::Door), Some(Label::Other)];
        let split = crate::Perturbation::Split.apply(&segments, &labels, Some(&[0, 0, 1]), &[], 7);
        let j = RunJoin::of(&split.segments, &split.labels, split.groups.as_deref(), &[]).unwrap();
        assert_eq!(j.labels, labels);
        assert_eq!(j.groups.as_deref(), Some(&[0, 0, 1][..]));
        for (run, original) in j.segments.iter().zip(&segments) {
            let same = (run.a - original.a).norm() + (run.b - original.b).norm();
            let flipped = (run.a - original.b).norm() + (run.b - original.a).norm();
            assert!(same.min(flipped) < 1e-9, "{run:?} vs {original:?}");
        }
    }
}
