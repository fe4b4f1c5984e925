//! Rules for the boundaries of a model's `Length` levels, for models (the
//! CRALC paper's Table 3, `launch/models/seed-table3.cralc`) whose
//! probabilities are given but whose level boundaries are not.
//!
//! A rule is fixed before it is measured; [`LengthLevels::Doors`] is the one
//! that looks at data, and then only at the training maps of a fold.

use std::str::FromStr;

use cralc::{Bins, NodeKind, Ontology};
use geometry::Label;
use thiserror::Error;

use crate::selection::LabelledMap;

/// The feature whose levels a rule sets.
pub const LENGTH_FEATURE: &str = "Length";

#[derive(Debug, Clone, PartialEq)]
pub enum LengthLevels {
    /// The cuts written in the model.
    Model,
    /// These cuts (metres, increasing).
    Cuts(Vec<f64>),
    /// Six levels cut on the training maps so that Table 3's door column
    /// (0, 0.1, 0.8, 0.1, 0, 0) and its zero for long "other" segments hold
    /// there: see [`door_level_cuts`].
    Doors,
}

#[derive(Debug, Error, PartialEq)]
pub enum LevelsError {
    #[error("length levels '{0}': expected 'model', 'doors' or increasing cuts in metres separated by commas (e.g. 0.25,0.5,0.75,1.25,2.5)")]
    Syntax(String),
    #[error("length levels: the cuts must be finite and strictly increasing, got {0:?}")]
    NotIncreasing(Vec<f64>),
    #[error("the model has no feature '{0}' whose levels could be set")]
    NoFeature(String),
    #[error("the model's '{feature}' has {levels} levels, the cuts make {cuts_levels}")]
    LevelCount {
        feature: String,
        levels: usize,
        cuts_levels: usize,
    },
    #[error("the 'doors' rule makes six levels, the model's '{feature}' has {levels}")]
    DoorsNeedsSix { feature: String, levels: usize },
    #[error("the 'doors' rule needs at least two labelled doors on the training maps, found {0}")]
    TooFewDoors(usize),
}

impl FromStr for LengthLevels {
    type Err = LevelsError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim() {
            "model" => return Ok(LengthLevels::Model),
            "doors" => return Ok(LengthLevels::Doors),
            _ => {}
        }
        let cuts: Vec<f64> = s
            .split(',')
            .map(|t| t.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| LevelsError::Syntax(s.to_string()))?;
        if cuts.iter().any(|c| !c.is_finite()) || cuts.windows(2).any(|w| w[0] >= w[1]) {
            return Err(LevelsError::NotIncreasing(cuts));
        }
        Ok(LengthLevels::Cuts(cuts))
    }
}

impl LengthLevels {
    /// `model` with its `Length` levels set by this rule (`train`: the maps
    /// a data rule may look at). The probabilities are untouched.
    pub fn apply(&self, model: &Ontology, train: &[&LabelledMap]) -> Result<Ontology, LevelsError> {
        match self {
            LengthLevels::Model => Ok(model.clone()),
            LengthLevels::Cuts(c) => with_cuts(model, LENGTH_FEATURE, c),
            LengthLevels::Doors => {
                let levels = levels_of(model, LENGTH_FEATURE)?;
                if levels != 6 {
                    return Err(LevelsError::DoorsNeedsSix {
                        feature: LENGTH_FEATURE.to_string(),
                        levels,
                    });
                }
                with_cuts(model, LENGTH_FEATURE, &door_level_cuts(train)?)
            }
        }
    }

    /// A short name for reports.
    pub fn describe(&self) -> String {
        match self {
            LengthLevels::Model => "the model's cuts".to_string(),
            LengthLevels::Cuts(c) => format!("cuts {c:?}"),
            LengthLevels::Doors => "the 'doors' rule, on each fold's training maps".to_string(),
        }
    }
}

fn levels_of(model: &Ontology, feature: &str) -> Result<usize, LevelsError> {
    let id = model
        .node_by_name(feature)
        .ok_or_else(|| LevelsError::NoFeature(feature.to_string()))?;
    match &model.nodes[id].kind {
        NodeKind::Feature { bins, .. } => Ok(bins.count()),
        _ => Err(LevelsError::NoFeature(feature.to_string())),
    }
}

/// `model` with the levels of `feature` cut at `cuts` (as many levels as it had).
pub fn with_cuts(model: &Ontology, feature: &str, cuts: &[f64]) -> Result<Ontology, LevelsError> {
    let levels = levels_of(model, feature)?;
    if cuts.len() + 1 != levels {
        return Err(LevelsError::LevelCount {
            feature: feature.to_string(),
            levels,
            cuts_levels: cuts.len() + 1,
        });
    }
    if cuts.iter().any(|c| !c.is_finite()) || cuts.windows(2).any(|w| w[0] >= w[1]) {
        return Err(LevelsError::NotIncreasing(cuts.to_vec()));
    }
    let mut out = model.clone();
    let id = out
        .node_by_name(feature)
        .ok_or_else(|| LevelsError::NoFeature(feature.to_string()))?;
    if let NodeKind::Feature { bins, .. } = &mut out.nodes[id].kind {
        *bins = Bins::Cuts(cuts.to_vec());
    }
    Ok(out)
}

/// Linear-interpolation quantile of an ascending, non-empty slice.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let x = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (x - lo as f64)
}

/// The cuts of the 'doors' rule: with `D` the lengths of the labelled doors
/// of `train` and `O` those of the labelled "other" segments,
///
/// * `length_1` below the shortest door (Table 3: no door there),
/// * `length_2` up to the 10th percentile of `D` (a tenth of the doors),
/// * `length_3` up to the 90th percentile (the door level, 0.8),
/// * `length_4` up to the longest door (a tenth),
/// * `length_5` up to the longest "other" segment (no door beyond `length_4`),
/// * `length_6` beyond it (Table 3: no "other" there).
///
/// The upper cuts sit just above the longest door / other (1 mm), and each
/// cut is at least 1 mm above the one before, so the cuts always increase.
pub fn door_level_cuts(train: &[&LabelledMap]) -> Result<Vec<f64>, LevelsError> {
    const STEP: f64 = 1e-3;
    let mut doors = Vec::new();
    let mut others = Vec::new();
    for m in train {
        let m = m.classified();
        for (f, l) in m.features.segments.iter().zip(&m.labels) {
            match l {
                Some(Label::Door) => doors.push(f.length),
                Some(Label::Other) => others.push(f.length),
                _ => {}
            }
        }
    }
    doors.retain(|x| x.is_finite());
    others.retain(|x| x.is_finite());
    if doors.len() < 2 {
        return Err(LevelsError::TooFewDoors(doors.len()));
    }
    doors.sort_by(f64::total_cmp);
    let longest_door = doors[doors.len() - 1];
    let longest_other = others.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut cuts = vec![
        doors[0],
        quantile(&doors, 0.1),
        quantile(&doors, 0.9),
        longest_door + STEP,
        longest_other + STEP,
    ];
    for i in 1..cuts.len() {
        if cuts[i] < cuts[i - 1] + STEP {
            cuts[i] = cuts[i - 1] + STEP;
        }
    }
    Ok(cuts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::Segment;

    fn map(lengths: &[(f64, Label)]) -> LabelledMap {
        let segments: Vec<Segment> = lengths
            .iter()
            .enumerate()
            .map(|(i, (l, _))| Segment::from_coords(0.0, 10.0 * i as f64, *l, 10.0 * i as f64))
            .collect();
        let features = features::build_features(&segments, &features::FeatureParams::default());
        LabelledMap {
            name: "t".into(),
            labels: lengths.iter().map(|(_, l)| Some(*l)).collect(),
            segments,
            groups: None,
            seen_from_left: Vec::new(),
            features,
            join_runs: false,
            joined: None,
        }
    }

    const MODEL: &str = "sort Segment\npartition SegType : Segment = {Door, Wall, Other}\n\
        feature Length : Segment from \"length\" bins [1, 2, 3, 4, 5]\n\
        P(SegType) = (0.3, 0.4, 0.3)\nP(Length | Door) = (0, 0.1, 0.8, 0.1, 0, 0)\n\
        P(Length | Wall) = (0.2, 0.15, 0.15, 0.15, 0.15, 0.2)\n\
        P(Length | Other) = (0.25, 0.15, 0.2, 0.15, 0.25, 0)\n";

    #[test]
    fn parses_rules_and_rejects_bad_cuts() {
        assert_eq!("model".parse::<LengthLevels>(), Ok(LengthLevels::Model));
        assert_eq!("doors".parse::<LengthLevels>(), Ok(LengthLevels::Doors));
        assert_eq!(
            "0.25, 0.5,1".parse::<LengthLevels>(),
            Ok(LengthLevels::Cuts(vec![0.25, 0.5, 1.0]))
        );
        assert!(matches!(
            "0.5,0.25".parse::<LengthLevels>(),
            Err(LevelsError::NotIncreasing(_))
        ));
        assert!(matches!(
            "door".parse::<LengthLevels>(),
            Err(LevelsError::Syntax(_))
        ));
        assert!(matches!(
            "1,inf".parse::<LengthLevels>(),
            Err(LevelsError::NotIncreasing(_))
        ));
    }

    #[test]
    fn door_rule_puts_the_table_s_door_column_on_the_training_maps() {
        // 20 doors 0.80..0.99 m, others up to 3 m, walls longer.
        let mut segs: Vec<(f64, Label)> = (0..20)
            .map(|i| (0.8 + 0.01 * i as f64, Label::Door))
            .collect();
        segs.extend([0.2, 0.5, 1.5, 3.0].map(|l| (l, Label::Other)));
        segs.extend([6.0, 9.0].map(|l| (l, Label::Wall)));
        let m = map(&segs);
        let cuts = door_level_cuts(&[&m]).unwrap();
        let onto = cralc::parse_ontology(MODEL, "t").unwrap();
        let set = LengthLevels::Doors.apply(&onto, &[&m]).unwrap();
        let id = set.node_by_name(LENGTH_FEATURE).unwrap();
        let NodeKind::Feature { bins, .. } = &set.nodes[id].kind else {
            panic!("Length is a feature")
        };
        assert_eq!(bins, &Bins::Cuts(cuts.clone()));
        let mut door_levels = [0usize; 6];
        let mut other_levels = [0usize; 6];
        for (f, (_, l)) in m.features.segments.iter().zip(&segs) {
            let b = bins.bin_of(f.length).unwrap();
            match l {
                Label::Door => door_levels[b] += 1,
                Label::Other => other_levels[b] += 1,
                Label::Wall => {}
            }
        }
        assert_eq!(door_levels[0] + door_levels[4] + door_levels[5], 0);
        assert!(door_levels[2] >= 16, "{door_levels:?}");
        assert_eq!(door_levels.iter().sum::<usize>(), 20);
        assert_eq!(other_levels[5], 0);
        assert!(cuts.windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn door_rule_needs_doors_and_six_levels() {
        let m = map(&[(1.0, Label::Door), (5.0, Label::Wall)]);
        assert_eq!(door_level_cuts(&[&m]), Err(LevelsError::TooFewDoors(1)));
        let five = MODEL
            .replace("[1, 2, 3, 4, 5]", "[1, 2, 3, 4]")
            .replace("(0, 0.1, 0.8, 0.1, 0, 0)", "(0, 0.1, 0.8, 0.1, 0)")
            .replace("0.15, 0.2)", "0.35)")
            .replace("0.25, 0)", "0.25)");
        let onto = cralc::parse_ontology(&five, "t").unwrap();
        assert!(matches!(
            LengthLevels::Doors.apply(&onto, &[&m]),
            Err(LevelsError::DoorsNeedsSix { levels: 5, .. })
        ));
        assert!(matches!(
            LengthLevels::Cuts(vec![1.0, 2.0]).apply(&onto, &[]),
            Err(LevelsError::LevelCount { levels: 5, .. })
        ));
    }
}
