//! Scoring labelled segment maps so that the figures say what they count:
//!
//! * [`bootstrap`]: 95 % intervals of accuracies over segments (per map,
//!   pooled, the mean of maps, the worst map, and paired differences
//!   between two labellings of the same segments);
//! * [`logistic`]: a per-segment multinomial logistic regression on
//!   standardised continuous features, the baseline a collective model must
//!   beat;
//! * [`perturb`]: the changes a new building or another segmenter brings
//!   (units, split and merged segments, endpoint noise), applied to a
//!   held-out map to test transfer.
//!
//! Nothing here knows CRALC or the pipeline: a map is segments, labels and
//! (optionally) the groups of segments that may be related.

pub mod bootstrap;
pub mod logistic;
pub mod perturb;

pub use bootstrap::{Interval, PairedScores};
pub use logistic::{LogisticRegression, SegmentFeatureVector};
pub use perturb::{Perturbation, PerturbedMap};
