//! Learning a model template from labelled maps, scoring it on a held-out
//! map, and choosing which of its assessments to keep by inner
//! cross-validation on the training maps only.
//!
//! A template's *blocks* are its assessed concepts other than the label
//! partition (the CRALC concept partition `SegType`): all rows of `P(Length | …)` form the block `Length`, all rows
//! of `P(Aligned | …)` the block `Aligned`. Dropping a block leaves its
//! concept observed but unmodelled (uniform), which is the same model as the
//! template without those lines. With four small maps, a feature that fits
//! the training maps' quirks (or double-counts evidence another feature
//! already gives, naive-Bayes style) costs accuracy on a new map, so the
//! blocks are chosen by how well the model they leave predicts maps it was
//! not learned on.

use std::path::Path;

use anyhow::Context;
use cralc::{LearnOptions, Ontology};
use features::FeatureMap;
use geometry::{Label, Segment};
use inference::SolveOptions;

use crate::metrics::Confusion;

/// One labelled segment map, with its features.
pub struct LabelledMap {
    pub name: String,
    pub segments: Vec<Segment>,
    pub labels: Vec<Option<Label>>,
    /// Groups of segments that may be related (radish-rm's corridor sides
    /// `Lk` of `Lk_n`); `None`: any two may be.
    pub groups: Option<Vec<u32>>,
    /// Per segment: its laser saw it from the left of `a → b` (see
    /// `features::build_features_seen`); empty when no view is known (a
    /// map file).
    pub seen_from_left: Vec<bool>,
    pub features: FeatureMap,
    /// Whether touching collinear pieces are learned from and classified as
    /// one segment ([`crate::runs`]); a changed copy keeps the choice.
    pub join_runs: bool,
    /// With `join_runs`, when some pieces join: how, and the map of the
    /// runs, which is what is learned from and classified.
    pub joined: Option<Box<Joined>>,
}

/// A map's runs: how its segments join, and the map they make.
pub struct Joined {
    pub join: crate::runs::RunJoin,
    pub map: LabelledMap,
}

impl LabelledMap {
    /// Reads a labelled segment map file (`.map`, `.csv` or `.json`) and
    /// computes its features; coordinates are multiplied by `scale`.
    pub fn read(path: &Path, scale: f64) -> anyhow::Result<Self> {
        let map = recordings::segment_map::read_segment_map(path, scale)
            .with_context(|| format!("reading segment map {}", path.display()))?;
        let segments: Vec<Segment> = map.segments.iter().map(|r| r.segment).collect();
        let labels: Vec<Option<Label>> = map.segments.iter().map(|r| r.label).collect();
        anyhow::ensure!(
            labels.iter().any(|l| l.is_some()),
            "{}: no segment is labelled, nothing to learn from or score against",
            path.display()
        );
        // radish-rm ids `Lk_n` group segments into lines `Lk`; the features use them.
        let groups = map.group_ids();
        let features = features::build_features_grouped(
            &segments,
            Some(&groups),
            &features::FeatureParams::default(),
        );
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| path.display().to_string());
        Ok(LabelledMap {
            name,
            segments,
            labels,
            groups: Some(groups),
            seen_from_left: Vec::new(),
            features,
            join_runs: false,
            joined: None,
        })
    }

    /// This map with its touching collinear pieces learned from and
    /// classified as one segment each (its changed copies too).
    pub fn joining_runs(mut self) -> Self {
        self.join_runs = true;
        self.joined = crate::runs::RunJoin::of(
            &self.segments,
            &self.labels,
            self.groups.as_deref(),
            &self.seen_from_left,
        )
        .map(|join| {
            let map = LabelledMap::new_seen(
                format!("{} (runs)", self.name),
                join.segments.clone(),
                join.labels.clone(),
                join.groups.clone(),
                join.seen_from_left.clone(),
            );
            Box::new(Joined { join, map })
        });
        self
    }

    /// The map that is learned from and classified: its runs, or itself.
    pub fn classified(&self) -> &LabelledMap {
        self.joined.as_ref().map_or(self, |j| &j.map)
    }

    /// Values per segment of [`Self::classified`], given to this map's
    /// segments (each piece its run's).
    pub fn spread<T: Clone>(&self, per_classified: Vec<T>) -> Vec<T> {
        match &self.joined {
            Some(j) => j.join.spread(&per_classified),
            None => per_classified,
        }
    }

    /// This map after a transfer change (features computed anew); the
    /// change's seed is fixed by the map's name and `k`.
    pub fn perturbed(&self, change: &crate::Perturbation, k: usize) -> LabelledMap {
        let seed = 0x5eed
            ^ ((k as u64) << 32)
            ^ self
                .name
                .bytes()
                .fold(0u64, |h, b| h.wrapping_mul(31).wrapping_add(u64::from(b)));
        let p = change.apply(
            &self.segments,
            &self.labels,
            self.groups.as_deref(),
            &self.seen_from_left,
            seed,
        );
        let changed = LabelledMap::new_seen(
            format!("{}+{change}", self.name),
            p.segments,
            p.labels,
            p.groups,
            p.seen_from_left,
        );
        if self.join_runs {
            changed.joining_runs()
        } else {
            changed
        }
    }

    /// A map of `segments` (features computed here, within `groups`).
    pub fn new(
        name: String,
        segments: Vec<Segment>,
        labels: Vec<Option<Label>>,
        groups: Option<Vec<u32>>,
    ) -> Self {
        Self::new_seen(name, segments, labels, groups, Vec::new())
    }

    /// As [`Self::new`], knowing which side each segment was seen from.
    pub fn new_seen(
        name: String,
        segments: Vec<Segment>,
        labels: Vec<Option<Label>>,
        groups: Option<Vec<u32>>,
        seen_from_left: Vec<bool>,
    ) -> Self {
        let features = features::build_features_seen(
            &segments,
            groups.as_deref(),
            &seen_from_left,
            &features::FeatureParams::default(),
        );
        LabelledMap {
            name,
            segments,
            labels,
            groups,
            seen_from_left,
            features,
            join_runs: false,
            joined: None,
        }
    }
}

/// The options `lintel train` and `lintel eval` learn with: maximum
/// likelihood with a Dirichlet prior `alpha`, or the imprecise Dirichlet
/// model with `imprecise_s`; `auto` bins cut at `SegType` class boundaries
/// when `class_bins` and the template has the `SegType` concept partition
/// (else quantiles).
pub fn learn_options(
    template: &Ontology,
    imprecise_s: Option<f64>,
    alpha: f64,
    class_bins: bool,
) -> LearnOptions {
    let has_types = template.node_by_name(abox::TYPE_PARTITION).is_some();
    LearnOptions {
        imprecise_s,
        dirichlet_alpha: alpha,
        discretise_by: (has_types && class_bins).then(|| abox::TYPE_PARTITION.to_string()),
        ..Default::default()
    }
}

/// Learns `template` on `maps` (labels are the maps' own).
pub fn learn_on(
    template: &Ontology,
    maps: &[&LabelledMap],
    opts: &LearnOptions,
) -> anyhow::Result<Ontology> {
    Ok(learn_on_with_report(template, maps, opts)?.0)
}

/// [`learn_on`], with the learner's report (bins chosen, rows, skipped samples).
pub fn learn_on_with_report(
    template: &Ontology,
    maps: &[&LabelledMap],
    opts: &LearnOptions,
) -> anyhow::Result<(Ontology, cralc::LearnReport)> {
    let maps: Vec<&LabelledMap> = maps.iter().map(|m| m.classified()).collect();
    let data: Vec<cralc::ABox> = maps
        .iter()
        .map(|m| {
            let mut ab = abox::segment_map_abox(&m.segments, &m.features);
            abox::add_labels(&mut ab, &m.labels);
            ab.restricted_to(template)
        })
        .collect();
    let names = || {
        let names: Vec<&str> = maps.iter().map(|m| m.name.as_str()).collect();
        format!("learning the model on maps {}", names.join(", "))
    };
    let (mut model, report) = cralc::learn_parameters(template, &data, opts).with_context(names)?;
    crate::existence::learn_pair_existence(&mut model, &maps).with_context(names)?;
    Ok((model, report))
}

/// Classifies `map` collectively with `model` and scores its labelled
/// segments; `credal_sets`: decide which labels of a credal model are
/// shown indeterminate (see [`crate::classify::classify_with`]).
pub fn score_on(
    model: &Ontology,
    map: &LabelledMap,
    credal_sets: bool,
) -> anyhow::Result<(Confusion, crate::classify::Classification)> {
    score_on_with(model, map, credal_sets, &SolveOptions::default())
}

/// [`score_on`] with the solver options `opts`.
pub fn score_on_with(
    model: &Ontology,
    map: &LabelledMap,
    credal_sets: bool,
    opts: &SolveOptions,
) -> anyhow::Result<(Confusion, crate::classify::Classification)> {
    let view = map.classified();
    let c =
        crate::classify::classify_with(model, &view.segments, &view.features, opts, credal_sets)
            .with_context(|| format!("classifying map {}", map.name))?;
    let c = match &map.joined {
        Some(j) => c.spread(&j.join),
        None => c,
    };
    let mut confusion = Confusion::default();
    for (i, truth) in map.labels.iter().enumerate() {
        if let Some(t) = truth {
            confusion.add(*t, c.labels[i]);
        }
    }
    Ok((confusion, c))
}

/// Labels `map` the way the pipeline does: the partitioner's corridor
/// partitions with their halos, each classified alone by the map worker's
/// function, stitched by the aggregator's rule. On a big map this is much
/// cheaper than one solve of the whole map (which may need approximate
/// inference), and it is what a user of the pipeline gets.
pub fn classify_partitioned(model: &Ontology, map: &LabelledMap) -> anyhow::Result<Vec<Label>> {
    Ok(classify_partitioned_with(model, map, &SolveOptions::default())?.labels)
}

/// One corridor partition of a [`classify_partitioned_with`] run.
#[derive(Debug, Clone, PartialEq)]
pub struct PartitionOutcome {
    pub id: usize,
    pub kind: partition::PartitionKind,
    /// Its core segments (indices into the map), ascending.
    pub core: Vec<usize>,
    /// Halo segments it was grounded with.
    pub halo: usize,
    /// As [`crate::classify::Classification::method`]: 0 exact, 1 approximate, 2 credal.
    pub method: u32,
    pub variables: usize,
}

/// The stitched labels of a partitioned classification, and how each
/// corridor partition was solved.
#[derive(Debug, Clone, PartialEq)]
pub struct PartitionedClassification {
    /// One label per segment of the map.
    pub labels: Vec<Label>,
    pub partitions: Vec<PartitionOutcome>,
}

impl PartitionedClassification {
    /// Corridor partitions solved by `method` (0 exact, 1 approximate, 2 credal).
    pub fn solved_by(&self, method: u32) -> usize {
        self.partitions
            .iter()
            .filter(|p| p.method == method)
            .count()
    }
}

/// [`classify_partitioned`] with the solver options `opts` (exact,
/// approximate or auto MAP, the width limit), keeping each corridor
/// partition's outcome.
pub fn classify_partitioned_with(
    model: &Ontology,
    map: &LabelledMap,
    opts: &SolveOptions,
) -> anyhow::Result<PartitionedClassification> {
    use feature_records::codec::{decode, records_of};
    let whole = map;
    let map = map.classified();
    let records = records_of(&map.segments, &map.features);
    let plan = partition::plan_partitions(
        &map.features,
        &map.segments,
        &partition::PartitionParams::default(),
    );
    let index = feature_records::RecordIndex::new(&records);
    let mut stitcher = feature_records::Stitcher::default();
    let mut partitions = Vec::with_capacity(plan.partitions.len());
    for p in &plan.partitions {
        let recs = feature_records::partition_records(&records, &index, &p.core, &p.halo);
        let d = decode(&recs);
        let c = crate::classify::classify_with(model, &d.geometry(), &d.features, opts, false)
            .with_context(|| format!("map {}, partition {}", whole.name, p.id))?;
        stitcher.add(
            p.id as u64,
            0,
            0,
            &crate::classify::partition_labels(&d, &c),
        );
        partitions.push(PartitionOutcome {
            id: p.id,
            kind: p.kind,
            core: p.core.clone(),
            halo: p.halo.len(),
            method: c.method,
            variables: c.variables,
        });
    }
    let mut labels = vec![Label::Other; map.segments.len()];
    for (seg, _, l) in stitcher.stitch() {
        if let (Some(slot), Some(label)) = (
            labels.get_mut(seg as usize),
            Label::from_index(l.label as usize),
        ) {
            *slot = label;
        }
    }
    // Back to the map's own segments: each piece its run's label, and each
    // partition the pieces of its core runs.
    if let Some(j) = &whole.joined {
        let mut pieces: Vec<Vec<usize>> = vec![Vec::new(); j.map.segments.len()];
        for (i, &k) in j.join.run_of.iter().enumerate() {
            pieces[k].push(i);
        }
        for p in &mut partitions {
            let mut core: Vec<usize> = p
                .core
                .iter()
                .flat_map(|&k| pieces[k].iter().copied())
                .collect();
            core.sort_unstable();
            p.core = core;
        }
    }
    Ok(PartitionedClassification {
        labels: whole.spread(labels),
        partitions,
    })
}

/// Accuracy of `labels` on the labelled segments of `map`.
fn accuracy_of(map: &LabelledMap, labels: &[Label]) -> f64 {
    let mut c = Confusion::default();
    for (truth, label) in map.labels.iter().zip(labels) {
        if let Some(t) = truth {
            c.add(*t, *label);
        }
    }
    c.accuracy()
}

/// The template's blocks: assessed concepts with parameters to learn, other
/// than the label partition (which every model keeps), in model order.
pub fn assessment_blocks(template: &Ontology) -> Vec<String> {
    template
        .nodes
        .iter()
        .filter(|n| n.name != abox::TYPE_PARTITION)
        .filter(|n| n.rows.iter().any(|r| r.probs.contains(&cralc::Prob::Learn)))
        .map(|n| n.name.clone())
        .collect()
}

/// The blocks that tie one segment's label to another's: assessed concepts
/// of another sort than the label partition's (the pair concepts, whose
/// rows condition on `some first.…` and `some second.…`).
pub fn relational_blocks(template: &Ontology) -> Vec<String> {
    let label_sort = template
        .nodes
        .iter()
        .find(|n| n.name == abox::TYPE_PARTITION)
        .map(|n| n.sort);
    assessment_blocks(template)
        .into_iter()
        .filter(|b| {
            template
                .nodes
                .iter()
                .any(|n| &n.name == b && Some(n.sort) != label_sort)
        })
        .collect()
}

/// `template` with the assessments of `blocks` removed.
pub fn without_blocks(template: &Ontology, blocks: &[String]) -> Ontology {
    let mut o = template.clone();
    for n in &mut o.nodes {
        if blocks.contains(&n.name) {
            n.rows.clear();
        }
    }
    o
}

/// A training map's copies after each of `changes`, to learn from beside
/// it. Their seeds differ from those of the scored copies (see
/// [`LabelledMap::perturbed`]), so a noisy copy learned from is never the
/// noisy copy scored.
pub fn augment(map: &LabelledMap, changes: &[crate::Perturbation]) -> Vec<LabelledMap> {
    changes
        .iter()
        .enumerate()
        .map(|(k, c)| map.perturbed(c, AUGMENT_SEEDS + k))
        .collect()
}

/// [`learn_on_with_report`] on `maps` and on their copies after `changes`
/// ([`augment`]).
pub fn learn_on_augmented(
    template: &Ontology,
    maps: &[&LabelledMap],
    changes: &[crate::Perturbation],
    opts: &LearnOptions,
) -> anyhow::Result<(Ontology, cralc::LearnReport)> {
    let copies: Vec<LabelledMap> = maps.iter().flat_map(|m| augment(m, changes)).collect();
    let all: Vec<&LabelledMap> = maps.iter().copied().chain(&copies).collect();
    learn_on_with_report(template, &all, opts)
}

/// Where the seeds of [`augment`]'s copies start (the scored copies take
/// 0, 1, …).
const AUGMENT_SEEDS: usize = 1 << 16;

/// Keys of the transfer tests' further draws (`lintel eval
/// --transfer-draws`): draw `d` of change `k` is keyed `k + d *
/// TRANSFER_DRAW_SEEDS`, so draw 0 is the one change `k` always had, and no
/// draw meets the augmentation's keys ([`AUGMENT_SEEDS`] and above).
pub const TRANSFER_DRAW_SEEDS: usize = 1 << 8;

/// The inner folds of a model choice: leave-one-map-out over `maps`, with
/// the maps of `always` (e.g. simulated buildings) in every training set and
/// never scored, and each held-out map scored as it is and after each of
/// `changes` (the criterion then rewards a model that transfers: a model
/// whose accuracy falls when a building's units or its segmenter's noise
/// change is not preferred for fitting the training maps' quirks).
pub struct InnerFolds<'a> {
    pub maps: Vec<&'a LabelledMap>,
    pub always: Vec<&'a LabelledMap>,
    /// Per map of `maps`, per change, its changed copies: one, or one per
    /// draw of a random change ([`InnerFolds::drawn`]).
    pub variants: Vec<Vec<Vec<LabelledMap>>>,
    /// Per map of `maps`, the copies learned from beside it whenever it is
    /// trained on ([`InnerFolds::augmented`]); then those of `always`.
    pub augments: Vec<Vec<LabelledMap>>,
    pub always_augments: Vec<LabelledMap>,
    /// The changes the held-out maps are scored after.
    pub changes: Vec<crate::Perturbation>,
}

impl<'a> InnerFolds<'a> {
    /// Folds over `maps`, each held-out map also scored after `changes`.
    pub fn new(
        maps: &[&'a LabelledMap],
        always: &[&'a LabelledMap],
        changes: &[crate::Perturbation],
    ) -> Self {
        InnerFolds {
            maps: maps.to_vec(),
            always: always.to_vec(),
            variants: maps
                .iter()
                .map(|m| {
                    changes
                        .iter()
                        .enumerate()
                        .map(|(k, c)| vec![m.perturbed(c, k)])
                        .collect()
                })
                .collect(),
            augments: maps.iter().map(|_| Vec::new()).collect(),
            always_augments: Vec::new(),
            changes: changes.to_vec(),
        }
    }

    /// The same folds, each random change (a split, the noise) drawn
    /// `draws` times and scored by its mean over the draws: the same
    /// criterion as one draw (each change still weighs as one), with less of
    /// one draw's luck in it. Draw 1 is the one [`InnerFolds::new`] makes.
    pub fn drawn(mut self, draws: usize) -> Self {
        for (m, per_change) in self.maps.iter().zip(&mut self.variants) {
            for (k, (c, copies)) in self.changes.iter().zip(per_change).enumerate() {
                if c.is_random() {
                    copies.extend(
                        (1..draws.max(1)).map(|d| m.perturbed(c, k + d * TRANSFER_DRAW_SEEDS)),
                    );
                }
            }
        }
        self
    }

    /// The same folds, every training map learned from together with its
    /// copies after `changes` (data augmentation: a model that has seen a
    /// building at 0.8 and 1.25 times its size expects doors of other
    /// widths). The held-out maps and their scored copies are unchanged.
    pub fn augmented(mut self, changes: &[crate::Perturbation]) -> Self {
        self.augments = self.maps.iter().map(|m| augment(m, changes)).collect();
        self.always_augments = self
            .always
            .iter()
            .flat_map(|m| augment(m, changes))
            .collect();
        self
    }

    /// Mean accuracy over the folds (each held-out map: the mean over it
    /// and its changed copies), every map classified as the pipeline does.
    pub fn accuracy(&self, template: &Ontology, opts: &LearnOptions) -> anyhow::Result<f64> {
        // The folds are independent: they run on the cores this process
        // may use, and are summed in fold order (the same figure whatever
        // the number of threads).
        let n = self.maps.len();
        let threads = std::thread::available_parallelism()
            .map_or(1, |p| p.get())
            .clamp(1, n.max(1));
        let next = std::sync::atomic::AtomicUsize::new(0);
        let mut folds: Vec<Option<anyhow::Result<f64>>> = (0..n).map(|_| None).collect();
        std::thread::scope(|scope| {
            let workers: Vec<_> = (0..threads)
                .map(|_| {
                    scope.spawn(|| {
                        let mut done = Vec::new();
                        loop {
                            let t = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            if t >= n {
                                break done;
                            }
                            done.push((t, self.fold_accuracy(t, template, opts)));
                        }
                    })
                })
                .collect();
            for w in workers {
                for (t, r) in w.join().expect("an inner fold panicked") {
                    folds[t] = Some(r);
                }
            }
        });
        let mut sum = 0.0;
        for f in folds {
            sum += f.expect("every fold ran")?;
        }
        Ok(sum / n as f64)
    }

    /// Fold `t`: learned without map `t`, scored on it and its changed copies.
    fn fold_accuracy(
        &self,
        t: usize,
        template: &Ontology,
        opts: &LearnOptions,
    ) -> anyhow::Result<f64> {
        let train: Vec<&LabelledMap> = (0..self.maps.len())
            .filter(|&i| i != t)
            .flat_map(|i| std::iter::once(self.maps[i]).chain(&self.augments[i]))
            .chain(self.always.iter().copied())
            .chain(&self.always_augments)
            .collect();
        let model = learn_on(template, &train, opts)?;
        let mut fold = accuracy_of(self.maps[t], &classify_partitioned(&model, self.maps[t])?);
        for copies in &self.variants[t] {
            let mut change = 0.0;
            for v in copies {
                change += accuracy_of(v, &classify_partitioned(&model, v)?);
            }
            fold += change / copies.len() as f64;
        }
        Ok(fold / (1 + self.variants[t].len()) as f64)
    }
}

/// What the selection chose, and how it got there.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Blocks dropped, in the order they were dropped.
    pub dropped: Vec<String>,
    /// Inner leave-one-map-out accuracy of the full template, then after
    /// each drop.
    pub trace: Vec<f64>,
}

impl Selection {
    pub fn inner_accuracy(&self) -> f64 {
        *self
            .trace
            .last()
            .expect("the trace starts with the full template")
    }
}

/// Backward elimination by inner cross-validation: starting from the whole
/// template, repeatedly drop the block whose removal gives the best inner
/// leave-one-map-out accuracy on `train`, as long as that accuracy does not
/// fall (a tie drops the block: the smaller model is preferred). The last
/// of the template's [`relational_blocks`] is never dropped: a model lintel
/// learns stays collective, each label decided with its neighbours'. Needs
/// at least two training maps; uses nothing of any other map (see
/// [`InnerFolds`] for the maps always trained on and the changed copies).
pub fn select_blocks(
    template: &Ontology,
    folds: &InnerFolds,
    opts: &LearnOptions,
) -> anyhow::Result<Selection> {
    anyhow::ensure!(
        folds.maps.len() >= 2,
        "choosing a model by inner cross-validation needs at least two training maps"
    );
    let mut dropped: Vec<String> = Vec::new();
    let mut current = folds.accuracy(template, opts)?;
    let mut trace = vec![current];
    let blocks = assessment_blocks(template);
    let relational = relational_blocks(template);
    loop {
        let mut best: Option<(f64, &String)> = None;
        let relations_left = relational.iter().filter(|b| !dropped.contains(b)).count();
        for b in blocks
            .iter()
            .filter(|b| !dropped.contains(b))
            .filter(|b| relations_left > 1 || !relational.contains(b))
        {
            let mut trial = dropped.clone();
            trial.push(b.clone());
            let acc = folds.accuracy(&without_blocks(template, &trial), opts)?;
            // Strictly better than the best so far, so ties keep model order
            // (deterministic whatever the hardware).
            if best.is_none_or(|(a, _)| acc > a + 1e-12) {
                best = Some((acc, b));
            }
        }
        match best {
            Some((acc, b)) if acc + 1e-12 >= current => {
                dropped.push(b.clone());
                current = acc;
                trace.push(acc);
            }
            _ => break,
        }
    }
    Ok(Selection { dropped, trace })
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::Segment;

    /// A wall line of 3 m walls with a 0.9 m door 9 cm behind it in every
    /// gap, `n` times over: the labels follow from length alone.
    fn corridor(name: &str, n: usize) -> LabelledMap {
        let (mut segments, mut labels) = (Vec::new(), Vec::new());
        let mut x = 0.0;
        for _ in 0..n {
            segments.push(Segment::from_coords(x, 0.0, x + 3.0, 0.0));
            labels.push(Some(Label::Wall));
            segments.push(Segment::from_coords(x + 3.05, 0.09, x + 3.95, 0.09));
            labels.push(Some(Label::Door));
            x += 4.0;
        }
        segments.push(Segment::from_coords(x, 0.0, x + 3.0, 0.0));
        labels.push(Some(Label::Wall));
        LabelledMap::new(name.into(), segments, labels, None)
    }

    const TEMPLATE: &str = "sort Segment, Pair\n\
        partition SegType : Segment = {Door, Wall, Other}\n\
        observed concept NextAligned : Pair\n\
        feature Length : Segment from \"length\" bins [0.5, 2.0]\n\
        observed functional role first : Pair -> Segment\n\
        observed functional role second : Pair -> Segment\n\
        P(SegType) = ?\n\
        P(NextAligned | some first.Door and some second.Wall) = ?\n\
        P(NextAligned | some first.Wall and some second.Door) = ?\n\
        P(NextAligned | some first.Wall and some second.Wall) = ?\n\
        P(NextAligned | some first.Door and some second.Door) = ?\n\
        P(Length | Door) = ?\n\
        P(Length | Wall) = ?\n\
        P(Length | Other) = ?\n";

    /// The pair relation adds nothing here (length alone labels every
    /// segment), so backward elimination would drop it as a tie; it is the
    /// template's only relation, so it stays and the model stays collective.
    #[test]
    fn selection_never_drops_the_last_relation() {
        let template = cralc::parse_ontology(TEMPLATE, "t.cralc").unwrap();
        assert_eq!(relational_blocks(&template), ["NextAligned"]);
        // The relation comes first, so a tie would drop it first.
        assert_eq!(assessment_blocks(&template), ["NextAligned", "Length"]);
        let maps = [corridor("a", 4), corridor("b", 5), corridor("c", 6)];
        let refs: Vec<&LabelledMap> = maps.iter().collect();
        let folds = InnerFolds::new(&refs, &[], &[]);
        let opts = learn_options(&template, None, 1.0, false);
        let sel = select_blocks(&template, &folds, &opts).unwrap();
        assert!(
            !sel.dropped.contains(&"NextAligned".to_string()),
            "{:?}",
            sel.dropped
        );
        assert_eq!(sel.inner_accuracy(), 1.0, "{:?}", sel.trace);
    }

    /// More draws of the noise give the same criterion with less luck: a
    /// random change is drawn that many times (draw 1 as before), a change
    /// that is not random once, and each change weighs as one in the mean.
    #[test]
    fn drawn_inner_folds_average_each_random_change_over_its_draws() {
        let template = cralc::parse_ontology(TEMPLATE, "t.cralc").unwrap();
        let maps = [corridor("a", 4), corridor("b", 5), corridor("c", 6)];
        let refs: Vec<&LabelledMap> = maps.iter().collect();
        let changes: Vec<crate::Perturbation> = ["scale:1.25", "noise:0.2"]
            .iter()
            .map(|c| c.parse().unwrap())
            .collect();
        let one = InnerFolds::new(&refs, &[], &changes);
        let five = InnerFolds::new(&refs, &[], &changes).drawn(5);
        for (a, b) in one.variants.iter().zip(&five.variants) {
            assert_eq!((a[0].len(), a[1].len()), (1, 1));
            assert_eq!((b[0].len(), b[1].len()), (1, 5));
            assert_eq!(a[1][0].segments, b[1][0].segments, "draw 1 is the old draw");
            assert_ne!(
                b[1][0].segments, b[1][1].segments,
                "each draw has its own seed"
            );
        }
        let opts = learn_options(&template, None, 1.0, false);
        let (acc_one, acc_five) = (
            one.accuracy(&template, &opts).unwrap(),
            five.accuracy(&template, &opts).unwrap(),
        );
        // Unchanged and scaled corridors are labelled right by length; the
        // mean weighs the noise as one change of three either way.
        assert!(
            acc_one >= 2.0 / 3.0 && acc_five >= 2.0 / 3.0,
            "{acc_one} {acc_five}"
        );
        // By hand: (unchanged + scaled + the noise's mean over its draws) / 3.
        let model = learn_on(&template, &refs[1..], &opts).unwrap();
        let score = |m: &LabelledMap| accuracy_of(m, &classify_partitioned(&model, m).unwrap());
        let noise: f64 = five.variants[0][1].iter().map(score).sum::<f64>() / 5.0;
        let by_hand = (score(refs[0]) + score(&five.variants[0][0][0]) + noise) / 3.0;
        assert!((five.fold_accuracy(0, &template, &opts).unwrap() - by_hand).abs() < 1e-12);
    }
}
