//! How likely two segments of given types are to be related at all.
//!
//! A map's network has a `Pair` individual only for the pairs the feature
//! builder related (as the paper creates composite individuals only for
//! near pairs), and the pair concepts (`Neighbours`, `Aligned`, ...) are
//! learned over those pairs alone. So nothing in them says that two doors
//! are rarely related while a door and a wall often are: conditioned on the
//! pair existing, `P(Neighbours | Door, Door)` is as high as any other.
//!
//! A template may declare the observed pair concept [`abox::RELATED`], true
//! of every pair individual, with one row per pair of segment types:
//!
//! ```text
//! observed concept Related : Pair
//! P(Related | some first.Door and some second.Wall) = ?
//! ```
//!
//! Learning over pair individuals alone would make every row 1. Its rows
//! are instead the share of *all* ordered pairs of labelled segments of
//! those types (within a group, where a map has groups) that are related:
//! the probability of the pair's existence in the network over every pair
//! of the map. The pairs that are not related are left out of the ground
//! network; each would contribute `1 - P(Related | ..)`, which is within a
//! few thousandths of 1, so leaving them out changes the labels by nothing
//! measurable. Only the rows' ratios matter to MAP inference: the factor
//! of a related (door, wall) pair against a related (door, door) pair is
//! how much more often doors are related to walls than to doors, relative
//! to how many of each there are.

use std::collections::{BTreeSet, HashMap};

use cralc::{Concept, Ontology, Prob};
use geometry::Label;
use thiserror::Error;

use crate::selection::LabelledMap;

#[derive(Debug, Error, PartialEq)]
pub enum ExistenceError {
    #[error(
        "row {row} of `{concept}` is not of the form `some first.T and some second.U` with T, U \
         members of `{partition}`: its probability is learned over all pairs of segments"
    )]
    RowShape {
        concept: String,
        row: usize,
        partition: String,
    },
}

/// Sets the rows of [`abox::RELATED`] in `model` (if it has that concept)
/// from `maps`: `P(Related | T, U) = (related T-U pairs + 1) / (all T-U
/// pairs + 2)`, counted over ordered pairs of distinct labelled segments
/// (the maps' labels) of the same group.
pub fn learn_pair_existence(
    model: &mut Ontology,
    maps: &[&LabelledMap],
) -> Result<(), ExistenceError> {
    let Some(node) = model.node_by_name(abox::RELATED) else {
        return Ok(());
    };
    let partition = abox::TYPE_PARTITION;
    let (Some(types), Some(first), Some(second)) = (
        model.node_by_name(partition),
        model.role_by_name("first"),
        model.role_by_name("second"),
    ) else {
        return Err(ExistenceError::RowShape {
            concept: abox::RELATED.into(),
            row: 0,
            partition: partition.into(),
        });
    };
    let labels: Vec<Label> = model.nodes[types]
        .values
        .iter()
        .map(|v| v.parse::<Label>())
        .collect::<Result<_, _>>()
        .map_err(|_| ExistenceError::RowShape {
            concept: abox::RELATED.into(),
            row: 0,
            partition: partition.into(),
        })?;
    let (related, all) = count_pairs(maps);
    let shape_error = |row: usize| ExistenceError::RowShape {
        concept: abox::RELATED.into(),
        row: row + 1,
        partition: partition.into(),
    };
    let member = |c: &Concept, role: cralc::RoleId| -> Option<Label> {
        match c {
            Concept::Exists(r, inner) if *r == role => match **inner {
                Concept::Atom { node: n, value } if n == types => labels.get(value).copied(),
                _ => None,
            },
            _ => None,
        }
    };
    for (k, row) in model.nodes[node].rows.iter_mut().enumerate() {
        let Some(Concept::And(parts)) = &row.condition else {
            return Err(shape_error(k));
        };
        let (t, u) = match parts.as_slice() {
            [a, b] => match (member(a, first), member(b, second)) {
                (Some(t), Some(u)) => (t, u),
                _ => match (member(b, first), member(a, second)) {
                    (Some(t), Some(u)) => (t, u),
                    _ => return Err(shape_error(k)),
                },
            },
            _ => return Err(shape_error(k)),
        };
        let r = related.get(&(t, u)).copied().unwrap_or(0) as f64;
        let n = all.get(&(t, u)).copied().unwrap_or(0) as f64;
        let p = (r + 1.0) / (n + 2.0);
        row.probs = vec![Prob::point(1.0 - p), Prob::point(p)];
    }
    Ok(())
}

type PairCounts = HashMap<(Label, Label), u64>;

/// Related ordered pairs of labelled segments, by their labels, and all
/// ordered pairs of distinct labelled segments of the same group.
fn count_pairs(maps: &[&LabelledMap]) -> (PairCounts, PairCounts) {
    let mut related = PairCounts::new();
    let mut all = PairCounts::new();
    for m in maps {
        let labels = &m.labels;
        let pairs: BTreeSet<(usize, usize)> = m
            .features
            .relations
            .iter()
            .filter(|r| r.a != r.b && r.a < labels.len() && r.b < labels.len())
            .map(|r| (r.a, r.b))
            .collect();
        for (a, b) in pairs {
            if let (Some(t), Some(u)) = (labels[a], labels[b]) {
                *related.entry((t, u)).or_default() += 1;
            }
        }
        // Per group (one group when the map has none), the count of each label.
        let mut by_group: HashMap<u32, [u64; 3]> = HashMap::new();
        for (i, l) in labels.iter().enumerate() {
            if let Some(l) = l {
                let g = m.groups.as_ref().map_or(0, |g| g[i]);
                by_group.entry(g).or_default()[l.index()] += 1;
            }
        }
        for counts in by_group.values() {
            for t in Label::ALL {
                for u in Label::ALL {
                    let (nt, nu) = (counts[t.index()], counts[u.index()]);
                    let n = if t == u {
                        nt * nt.saturating_sub(1)
                    } else {
                        nt * nu
                    };
                    *all.entry((t, u)).or_default() += n;
                }
            }
        }
    }
    (related, all)
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::Segment;

    /// The sorts, the `SegType` partition, the pair's roles and the first
    /// two rows every test model here starts with.
    macro_rules! head {
        () => {
            "sort Segment, Pair\n\
            partition SegType : Segment = {Door, Wall, Other}\n\
            observed concept Related : Pair\n\
            observed functional role first : Pair -> Segment\n\
            observed functional role second : Pair -> Segment\n\
            P(SegType) = ?\n\
            P(Related | some first.Door and some second.Door) = ?\n"
        };
    }

    const TEMPLATE: &str = concat!(
        head!(),
        "P(Related | some first.Door and some second.Wall) = ?\n\
        P(Related | some first.Wall and some second.Door) = ?\n\
        P(Related | some first.Wall and some second.Wall) = ?\n"
    );

    /// Walls along a line with a door in every gap: doors touch walls, never doors.
    fn corridor() -> LabelledMap {
        let mut segments = Vec::new();
        let mut labels = Vec::new();
        let mut x = 0.0;
        for _ in 0..6 {
            segments.push(Segment::from_coords(x, 0.0, x + 3.0, 0.0));
            labels.push(Some(Label::Wall));
            segments.push(Segment::from_coords(x + 3.05, 0.1, x + 3.95, 0.1));
            labels.push(Some(Label::Door));
            x += 4.0;
        }
        LabelledMap::new("corridor".into(), segments, labels, None)
    }

    fn row(model: &Ontology, k: usize) -> f64 {
        let node = model.node_by_name("Related").unwrap();
        model.nodes[node].rows[k].probs[1].bounds().0
    }

    #[test]
    fn rows_are_the_share_of_all_pairs_that_are_related() {
        let map = corridor();
        let mut model = cralc::parse_ontology(TEMPLATE, "t.cralc").unwrap();
        learn_pair_existence(&mut model, &[&map]).unwrap();
        let (related, all) = count_pairs(&[&map]);
        // 6 doors, 6 walls: 30 ordered door-door pairs, 36 door-wall pairs.
        assert_eq!(all[&(Label::Door, Label::Door)], 30);
        assert_eq!(all[&(Label::Door, Label::Wall)], 36);
        let dw = related
            .get(&(Label::Door, Label::Wall))
            .copied()
            .unwrap_or(0);
        assert!(dw > 0, "doors sit between walls and are related to them");
        let dd = related
            .get(&(Label::Door, Label::Door))
            .copied()
            .unwrap_or(0);
        assert_eq!(row(&model, 0), (dd as f64 + 1.0) / 32.0);
        assert_eq!(row(&model, 1), (dw as f64 + 1.0) / 38.0);
        assert!(
            row(&model, 1) > row(&model, 0),
            "a related door-wall pair is likelier than a related door-door pair"
        );
    }

    #[test]
    fn a_model_without_related_is_left_as_it_is() {
        let map = corridor();
        let src =
            "sort Segment\npartition SegType : Segment = {Door, Wall, Other}\nP(SegType) = ?\n";
        let mut model = cralc::parse_ontology(src, "t.cralc").unwrap();
        let before = model.clone();
        learn_pair_existence(&mut model, &[&map]).unwrap();
        assert_eq!(model, before);
    }

    #[test]
    fn a_row_of_another_shape_is_an_error_naming_it() {
        let map = corridor();
        let src = concat!(head!(), "P(Related) = ?\n");
        let mut model = cralc::parse_ontology(src, "t.cralc").unwrap();
        let e = learn_pair_existence(&mut model, &[&map]).unwrap_err();
        assert_eq!(
            e,
            ExistenceError::RowShape {
                concept: "Related".into(),
                row: 2,
                partition: "SegType".into()
            }
        );
        assert!(e.to_string().contains("some first.T and some second.U"));
    }
}
