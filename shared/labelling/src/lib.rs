//! Labelling segment maps with a CRALC model, learning it, and scoring it
//! so that the figures say what they count. `lintel eval` and `lintel train`
//! use it; of the services, only the map worker (which classifies) and the
//! aggregator (which scores against ground truth) do.
//!
//! * [`classify`]: ground a model over a map (or one corridor partition's records)
//!   and label it by MAP inference;
//! * [`selection`]: learning on labelled maps, and choosing a template's
//!   assessments by inner cross-validation;
//! * [`existence`]: how likely two segments of given types are to be
//!   related at all (the rows of the pair concept `Related`);
//! * [`levels`]: `Length` level boundaries cut at the training maps' doors;
//! * [`metrics`]: confusion matrices, accuracy, F1;
//! * [`stitch_check`]: labels stitched from corridor partitions against one
//!   whole solve (the benchmark of partitioning);
//!
//! * [`bootstrap`]: 95 % intervals of accuracies over segments (per map,
//!   pooled, the mean of maps, the worst map, and paired differences
//!   between two labellings of the same segments);
//! * [`logistic`]: a per-segment multinomial logistic regression on
//!   standardised continuous features, the baseline a collective model must
//!   beat;
//! * [`perturb`]: the changes a new building or another segmenter brings
//!   (units, split and merged segments, endpoint noise), applied to a
//!   held-out map to test transfer;
//! * [`runs`]: touching collinear pieces (a surface a segmenter cut)
//!   learned from and classified as one segment.
//!
//! The scoring modules ([`bootstrap`], [`logistic`], [`perturb`]) know no
//! CRALC: a map there is segments, labels and (optionally) the groups of
//! segments that may be related. Nothing here knows the bus.

pub mod bootstrap;
pub mod classify;
pub mod existence;
pub mod levels;
pub mod logistic;
pub mod metrics;
pub mod perturb;
pub mod runs;
pub mod selection;
pub mod stitch_check;

pub use bootstrap::{Interval, PairedScores};
pub use logistic::{LogisticRegression, SegmentFeatureVector};
pub use perturb::{Perturbation, PerturbedMap};
