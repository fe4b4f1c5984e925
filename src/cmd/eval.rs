//! `lintel eval`: leave-one-map-out accuracy of a CRALC model on labelled
//! segment maps. For each map the template is learned on the other maps
//! (unless `--fixed`), the held-out map is classified collectively with
//! `labelling::classify::classify` (the map workers' path) and scored against
//! its labels.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use geometry::Label;
use labelling::metrics::Confusion;
use serde_json::{json, Value};

#[derive(clap::Args)]
pub struct Args {
    /// Labelled segment maps (`.map`, `.csv` or `.json`); at least two.
    #[arg(long, num_args = 1.., required_unless_present_any = ["recordings", "test_on"], conflicts_with = "recordings")]
    maps: Vec<PathBuf>,
    /// Simulated recordings with ground truth (`lintel simulate`), scored end
    /// to end: each is replayed through the real process graph (`lintel run`:
    /// segmenter, feature builder, partitions, map workers, aggregator), the
    /// model learned on the others' segment maps (labelled by their ground
    /// truth) unless `--fixed`.
    #[arg(long, num_args = 1..)]
    recordings: Vec<PathBuf>,
    /// Where `--recordings` keeps its runs and learned models (default: a
    /// temporary directory, removed at the end).
    #[arg(long)]
    work_dir: Option<PathBuf>,
    /// The model: a template (`?` parameters) learned on the other maps, or a
    /// complete model used as is with `--fixed`.
    #[arg(long)]
    model: PathBuf,
    /// Multiply map coordinates by this (radish-rm `.map`: 10 gives metres).
    #[arg(long, default_value_t = 1.0)]
    scale: f64,
    /// Use the model as it is (hand-set parameters), learn nothing.
    #[arg(long)]
    fixed: bool,
    /// Learn interval (credal) CPTs with the imprecise Dirichlet model of this `s`.
    #[arg(long)]
    imprecise_s: Option<f64>,
    /// Dirichlet prior count per value for point estimates (1 = Laplace).
    #[arg(long, default_value_t = 1.0)]
    alpha: f64,
    /// Also score a non-collective baseline: a template whose segments'
    /// labels depend only on their own features, learned the same way.
    #[arg(long)]
    baseline: bool,
    /// The baseline template (with `--baseline`).
    #[arg(long, default_value = "launch/models/per-segment-template.cralc")]
    baseline_model: PathBuf,
    /// Choose which of the template's assessments to keep by inner
    /// cross-validation on each fold's training maps (backward elimination;
    /// the held-out map is never looked at).
    #[arg(long)]
    select: bool,
    /// With `--select`: more candidate templates; on each fold the one whose
    /// selection scores best in the inner cross-validation (on the training
    /// maps only) is learned (ties go to the one given first, `--model`).
    #[arg(long, num_args = 1.., requires = "select")]
    also_model: Vec<PathBuf>,
    /// With `--select` and `--train-recordings`: on each fold, also try
    /// every candidate without the simulated maps, and keep what the inner
    /// cross-validation prefers.
    #[arg(long, requires = "select")]
    choose_extra: bool,
    /// With `--select`: the inner folds also score each held-out training
    /// map after these changes (as `--transfer`), so that the choice favours
    /// a model that keeps its accuracy when units or noise change.
    #[arg(long, num_args = 1..)]
    select_under: Vec<labelling::Perturbation>,
    /// With `--select-under`: draws of each random change (`split`,
    /// `noise`) each held-out map of the selection is scored after; the
    /// change counts by its mean over them, so more draws estimate the same
    /// criterion with less of one draw's luck. Draw 1 is the one always made.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=200))]
    select_draws: u32,
    /// Learn every model (of every fold, and of every inner fold of
    /// `--select`) from each training map together with its copies after
    /// these changes (data augmentation; as `--transfer`), e.g. `scale:0.8
    /// scale:1.25`. Held-out maps are never changed by it.
    #[arg(long, num_args = 1..)]
    augment: Vec<labelling::Perturbation>,
    /// Simulated recordings (`lintel simulate`) whose segment maps, labelled
    /// by their ground truth, join the training data of every fold (and of
    /// every inner fold of `--select`); they are never scored.
    #[arg(long, num_args = 1..)]
    train_recordings: Vec<PathBuf>,
    /// Also score each fold's model on its held-out map after each of these
    /// changes (transfer tests): `scale:F` (coordinates times F), `split`
    /// (every segment in two), `merge` (neighbouring collinear segments
    /// joined), `noise:SD` (end points moved by a Gaussian of SD metres),
    /// `recess:D` (every door on a wall line moved across it to depth D m; 0 is flush with the wall),
    /// `rotate:DEG` (the whole map turned about its centre: another frame).
    #[arg(long, num_args = 1..)]
    transfer: Vec<labelling::Perturbation>,
    /// Draws of each random change of `--transfer` (`split`, `noise`): the
    /// held-out map is changed this many times, each with its own seed, and
    /// the row gives the accuracy over all draws, with the spread of the
    /// mean from draw to draw. Draw 1 is the one change always drawn.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=200))]
    transfer_draws: u32,
    /// Learn from and classify every segment as it is. By default, touching
    /// collinear pieces (a wall or door a segmenter cut) are learned from
    /// and classified as the one segment they make, and each piece is
    /// scored with its run's label (`labelling::runs`); never with
    /// `--recordings`, whose maps the process graph classifies as they are.
    #[arg(long)]
    no_join_runs: bool,
    /// Also score a per-segment multinomial logistic regression on
    /// standardised continuous features (no collective step), learned on
    /// the same training maps, with regularisation `--lr-c`.
    #[arg(long)]
    lr_baseline: bool,
    /// Inverse regularisation strength of `--lr-baseline` (fixed in
    /// advance: scikit-learn's default).
    #[arg(long, default_value_t = 1.0)]
    lr_c: f64,
    /// Cross-source test: learn once on every map of `--maps` and
    /// `--train-recordings` (choosing with `--select` by leave-one-map-out
    /// over `--maps`), then score these maps (`.map`, `.csv`, `.json`) or
    /// simulated recordings (`.mcap`: their segment maps, labelled by
    /// ground truth). Nothing is held out of the training data.
    #[arg(long, num_args = 1..)]
    test_on: Vec<PathBuf>,
    /// Bootstrap resamples for the 95 % intervals.
    #[arg(long, default_value_t = 2000)]
    bootstrap: usize,
    /// Write the figures as JSON to this file.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Write `DIR/<map>.png` pictures of correct and wrong labels.
    #[arg(long)]
    pictures: Option<PathBuf>,
    /// Classify each map through its corridor partitions (with halos, each
    /// solved alone, stitched), as the pipeline's map workers do, instead of
    /// one solve of the whole map. A credal model's labels are then taken at
    /// the centre, without indeterminate sets.
    #[arg(long, conflicts_with = "recordings")]
    per_partition: bool,
    /// MAP algorithm: exact, approximate (MPLP), or auto (exact up to
    /// `--max-width`, approximate beyond). Printed per map.
    #[arg(
        long,
        value_enum,
        default_value = "auto",
        conflicts_with = "recordings"
    )]
    solver: SolverArg,
    /// Largest induced width `--solver auto` solves exactly.
    #[arg(long, default_value_t = inference::SolveOptions::default().max_induced_width, conflicts_with = "recordings")]
    max_width: usize,
    /// Boundaries of the model's `Length` levels: `model` (as written),
    /// increasing cuts in metres (`0.25,0.5,0.75,1.25,2.5`), or `doors` (on
    /// each fold, cut at the training maps' door and other lengths so that
    /// Table 3's door column holds there; `labelling::levels`). The
    /// probabilities stay as they are.
    #[arg(long, default_value = "model")]
    length_levels: labelling::levels::LengthLevels,
    /// Print the corridor partition whose labelled core is closest to 70
    /// segments (over all maps; ties: the earlier map, then the lower
    /// partition id) in the form of the CRALC paper's Table 4:
    /// calculated/correct pairs, counts of right and wrong pairs.
    /// Needs `--per-partition`.
    #[arg(long, requires = "per_partition")]
    table4: bool,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum SolverArg {
    Exact,
    Approx,
    Auto,
}

impl Args {
    fn solve_options(&self) -> inference::SolveOptions {
        inference::SolveOptions {
            method: match self.solver {
                SolverArg::Exact => inference::Method::Exact,
                SolverArg::Approx => inference::Method::Approx,
                SolverArg::Auto => inference::Method::Auto,
            },
            max_induced_width: self.max_width,
            ..Default::default()
        }
    }
}

use labelling::selection::LabelledMap as EvalMap;

/// Figures of one held-out map.
struct MapScore {
    name: String,
    confusion: Confusion,
    /// Among labelled segments: shown indeterminate (the inner credal set
    /// holds two labels or more).
    indeterminate: u64,
    /// Confusion over the labelled segments not shown indeterminate.
    not_shown: Confusion,
    /// Credal set figures of the labelled segments.
    sets: SetScore,
    method: u32,
    variables: usize,
    /// Blocks the inner cross-validation dropped (`--select`).
    dropped: Vec<String>,
    /// The template chosen (with `--also-model`; else the model).
    chosen: String,
    /// Per labelled segment, in map order: labelled right.
    right: Vec<bool>,
    /// Lengths (m): of the segments labelled right, of the scored ones, of all.
    length_right: f64,
    length_scored: f64,
    length_total: f64,
    /// Per `--transfer` change: the confusion on the changed map, summed
    /// over the change's draws.
    transfer: Vec<Confusion>,
    /// Per `--transfer` change, per draw: the accuracy on that draw (one
    /// draw for a change that is not random).
    transfer_draws: Vec<Vec<f64>>,
    /// How MAP was solved on this map, in words.
    solved: String,
    /// `--per-partition`: the partitions and the stitched labels.
    partitioned: Option<labelling::selection::PartitionedClassification>,
}

/// How the credal sets of a map's labelled segments score: the exact set of
/// a segment lies between its inner and outer sets, so each exact figure
/// lies between the inner and the outer one.
#[derive(Clone, Default)]
struct SetScore {
    /// Labelled segments.
    n: u64,
    /// The true label is in the inner set (set accuracy, inner).
    inner_right: u64,
    /// Labels in the inner sets, summed.
    inner_size: u64,
    /// The outer set holds two labels or more: not certified determinate.
    uncertified: u64,
    /// The true label is in the outer set (set accuracy, outer).
    outer_right: u64,
    /// Labels in the outer sets, summed.
    outer_size: u64,
    /// Confusion over the segments certified determinate.
    certified: Confusion,
}

impl SetScore {
    fn add(&mut self, truth: Label, c: &labelling::classify::Classification, i: usize) {
        let (inner, outer) = (c.possible[i], c.outer[i]);
        self.n += 1;
        self.inner_right += u64::from(inner.contains(truth));
        self.inner_size += inner.len() as u64;
        self.outer_right += u64::from(outer.contains(truth));
        self.outer_size += outer.len() as u64;
        if outer.len() > 1 {
            self.uncertified += 1;
        } else {
            self.certified.add(truth, c.labels[i]);
        }
    }
    fn merge(&mut self, o: &SetScore) {
        self.n += o.n;
        self.inner_right += o.inner_right;
        self.inner_size += o.inner_size;
        self.uncertified += o.uncertified;
        self.outer_right += o.outer_right;
        self.outer_size += o.outer_size;
        self.certified.merge(&o.certified);
    }
    fn share(&self, k: u64) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            k as f64 / self.n as f64
        }
    }
    fn json(&self, shown: f64, rest: Option<f64>) -> Value {
        json!({
            "shown_indeterminate_share": shown,
            "accuracy_not_shown_indeterminate": rest,
            "set_accuracy_inner": self.share(self.inner_right),
            "mean_set_size_inner": self.share(self.inner_size),
            "not_certified_determinate_share": self.share(self.uncertified),
            "set_accuracy_outer": self.share(self.outer_right),
            "mean_set_size_outer": self.share(self.outer_size),
            "accuracy_certified_determinate": accuracy_if_any(&self.certified),
        })
    }
}

impl Row {
    /// The set figures of every map together.
    fn pooled_sets(&self) -> SetScore {
        let mut s = SetScore::default();
        for m in &self.maps {
            s.merge(&m.sets);
        }
        s
    }
    /// The credal figures pooled over all segments and as means of the
    /// per-map figures (maps without a figure left out of a mean).
    fn credal_json(&self) -> Value {
        let mut det = Confusion::default();
        for m in &self.maps {
            det.merge(&m.not_shown);
        }
        let p = self.pooled_sets();
        let pooled = p.json(
            p.share(self.maps.iter().map(|m| m.indeterminate).sum()),
            accuracy_if_any(&det),
        );
        let per_map: Vec<Value> = self.maps.iter().map(|m| m.credal_json()).collect();
        let mut mean = serde_json::Map::new();
        if let Some(Value::Object(keys)) = per_map.first() {
            for k in keys.keys() {
                let xs: Vec<f64> = per_map.iter().filter_map(|v| v[k].as_f64()).collect();
                let m = (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64);
                mean.insert(k.clone(), json!(m));
            }
        }
        json!({"pooled": pooled, "mean": Value::Object(mean)})
    }
}

impl MapScore {
    fn credal_json(&self) -> Value {
        self.sets
            .json(self.indeterminate_share(), accuracy_if_any(&self.not_shown))
    }
    fn indeterminate_share(&self) -> f64 {
        let t = self.confusion.total();
        if t == 0 {
            0.0
        } else {
            self.indeterminate as f64 / t as f64
        }
    }
}

struct Row {
    title: String,
    maps: Vec<MapScore>,
}

impl Row {
    fn mean_accuracy(&self) -> f64 {
        self.maps
            .iter()
            .map(|m| m.confusion.accuracy())
            .sum::<f64>()
            / self.maps.len() as f64
    }
    fn pooled(&self) -> Confusion {
        let mut c = Confusion::default();
        for m in &self.maps {
            c.merge(&m.confusion);
        }
        c
    }
    fn credal(&self) -> bool {
        self.maps.iter().any(|m| m.method == 2)
    }
}

fn load_model(path: &Path) -> anyhow::Result<cralc::Ontology> {
    cralc::load_ontology(path)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("loading model {}", path.display()))
}

/// The template learned on every map but `held_out` (after choosing its
/// assessments on those maps with `--select`, and, with candidates, the
/// template whose choice scored best on those maps), the blocks dropped and
/// the name of the template chosen.
fn learn_without(
    templates: &[(String, cralc::Ontology)],
    maps: &[EvalMap],
    extra: &[EvalMap],
    held_out: usize,
    select: bool,
    args: &Args,
) -> anyhow::Result<(cralc::Ontology, Vec<String>, String)> {
    let train: Vec<&EvalMap> = maps
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != held_out)
        .map(|(_, m)| m)
        .collect();
    let always: Vec<&EvalMap> = extra.iter().collect();
    let without = || match maps.get(held_out) {
        Some(m) => format!("without map {}", m.name),
        None => "on all the training maps".to_string(),
    };
    // Candidates: each template, trained with the extra maps or, with
    // --choose-extra, also without them.
    let extra_choices: &[bool] = if args.choose_extra && !extra.is_empty() {
        &[true, false]
    } else {
        &[true]
    };
    // (inner accuracy, template, dropped, name, with extra maps) of the best so far.
    let mut best: Option<(f64, cralc::Ontology, Vec<String>, String, bool)> = None;
    if select && train.len() >= 2 {
        for &with_extra in extra_choices {
            let always: &[&EvalMap] = if with_extra { &always } else { &[] };
            let folds = labelling::selection::InnerFolds::new(&train, always, &args.select_under)
                .drawn(args.select_draws as usize)
                .augmented(&args.augment);
            for (name, template) in templates {
                let opts = labelling::selection::learn_options(
                    template,
                    args.imprecise_s,
                    args.alpha,
                    true,
                );
                let sel = labelling::selection::select_blocks(template, &folds, &opts)
                    .with_context(|| format!("choosing the assessments of {name} {}", without()))?;
                let acc = sel.inner_accuracy();
                let label = if extra.is_empty() {
                    name.clone()
                } else if with_extra {
                    format!("{name} + simulated")
                } else {
                    format!("{name} alone")
                };
                if templates.len() * extra_choices.len() > 1 {
                    eprintln!(
                        "  {}: {label}: inner accuracy {:.1}%",
                        without(),
                        100.0 * acc
                    );
                }
                // Strictly better: ties keep the order the candidates were given in.
                if best.as_ref().is_none_or(|b| acc > b.0 + 1e-12) {
                    best = Some((
                        acc,
                        labelling::selection::without_blocks(template, &sel.dropped),
                        sel.dropped,
                        label,
                        with_extra,
                    ));
                }
            }
        }
    }
    let (template, dropped, name, with_extra) = match best {
        Some((_, t, d, n, w)) => (t, d, n, w),
        None => (
            templates[0].1.clone(),
            Vec::new(),
            templates[0].0.clone(),
            true,
        ),
    };
    let always: Vec<&EvalMap> = if with_extra { always } else { Vec::new() };
    let opts = labelling::selection::learn_options(&template, args.imprecise_s, args.alpha, true);
    let all: Vec<&EvalMap> = train.iter().chain(&always).copied().collect();
    let (learned, _) =
        labelling::selection::learn_on_augmented(&template, &all, &args.augment, &opts)
            .with_context(|| format!("learning the model {}", without()))?;
    Ok((learned, dropped, name))
}

fn evaluate(
    title: &str,
    model_path: &Path,
    candidates: &[PathBuf],
    fixed: bool,
    maps: &[EvalMap],
    extra: &[EvalMap],
    args: &Args,
    pictures: Option<&Path>,
    pipeline: Option<&Pipeline>,
) -> anyhow::Result<Row> {
    let onto = load_model(model_path)?;
    let mut templates = vec![(model_path.display().to_string(), onto.clone())];
    for c in candidates {
        templates.push((c.display().to_string(), load_model(c)?));
    }
    let select = args.select && !fixed;
    if fixed && onto.has_unlearned() {
        anyhow::bail!(
            "{}: --fixed, but the model has parameters to learn (`?` or `auto` bins)",
            model_path.display()
        );
    }
    let mut scores = Vec::new();
    let opts = args.solve_options();
    for (t, m) in maps.iter().enumerate() {
        let train: Vec<&EvalMap> = (0..maps.len())
            .filter(|&i| i != t)
            .map(|i| &maps[i])
            .collect();
        let onto = args
            .length_levels
            .apply(&onto, &train)
            .with_context(|| format!("setting the length levels without map {}", m.name))?;
        if args.length_levels == labelling::levels::LengthLevels::Doors {
            if let Some(cuts) = length_cuts(&onto) {
                eprintln!("{title}: map {}: length levels cut at {cuts:.3?} m", m.name);
            }
        }
        let (model, dropped, chosen) = if fixed {
            (onto, Vec::new(), templates[0].0.clone())
        } else {
            learn_without(&templates, maps, extra, t, select, args)?
        };
        let mut partitioned = None;
        let (confusion, c) = match pipeline {
            Some(p) => p.score(&model, t, m)?,
            None if args.per_partition => {
                let pc = labelling::selection::classify_partitioned_with(&model, m, &opts)?;
                let scored = partitioned_scores(m, &pc);
                partitioned = Some(pc);
                scored
            }
            None => labelling::selection::score_on_with(&model, m, true, &opts)?,
        };
        let solved = match (&partitioned, pipeline) {
            (_, Some(_)) => "through the process graph".to_string(),
            (Some(pc), None) => solved_partitions(pc, args),
            (None, None) => solved_whole(c.method, args),
        };
        let mut not_shown = Confusion::default();
        let mut indeterminate = 0;
        let mut sets = SetScore::default();
        let SegmentScores {
            right,
            length_right,
            length_scored,
            length_total,
        } = SegmentScores::of(m, &c.labels);
        for (i, truth) in m.labels.iter().enumerate() {
            let Some(truth) = truth else { continue };
            sets.add(*truth, &c, i);
            if c.indeterminate[i] {
                indeterminate += 1;
            } else {
                not_shown.add(*truth, c.labels[i]);
            }
        }
        let (transfer, transfer_draws) = transfer_scores(m, args, |changed| {
            Ok(labelling::selection::score_on(&model, changed, false)?.0)
        })?;
        if let Some(dir) = pictures {
            write_picture(dir, title, m, &c)?;
        }
        eprintln!(
            "{title}: map {}: {}/{} = {:.3} ({}{}){}",
            m.name,
            confusion.correct(),
            confusion.total(),
            confusion.accuracy(),
            solved,
            match pipeline {
                Some(_) => String::new(),
                None => format!(", {} variables", c.variables),
            },
            if select {
                format!(
                    "; {}dropped by inner cross-validation: {}",
                    if templates.len() > 1 {
                        format!("chose {chosen}, ")
                    } else {
                        String::new()
                    },
                    if dropped.is_empty() {
                        "none".to_string()
                    } else {
                        dropped.join(", ")
                    }
                )
            } else {
                String::new()
            }
        );
        scores.push(MapScore {
            name: m.name.clone(),
            confusion,
            indeterminate,
            not_shown,
            sets,
            method: c.method,
            variables: c.variables,
            dropped,
            chosen,
            right,
            length_right,
            length_scored,
            length_total,
            transfer,
            transfer_draws,
            solved,
            partitioned,
        });
    }
    Ok(Row {
        title: title.to_string(),
        maps: scores,
    })
}

/// `m` scored by `score` after each `--transfer` change: per change the
/// confusion summed over its draws (`--transfer-draws` of a random change,
/// one of any other), and each draw's accuracy.
fn transfer_scores(
    m: &EvalMap,
    args: &Args,
    score: impl Fn(&EvalMap) -> anyhow::Result<Confusion>,
) -> anyhow::Result<(Vec<Confusion>, Vec<Vec<f64>>)> {
    let mut summed = Vec::new();
    let mut per_draw = Vec::new();
    for (k, change) in args.transfer.iter().enumerate() {
        let draws = if change.is_random() {
            args.transfer_draws as usize
        } else {
            1
        };
        let mut sum = Confusion::default();
        let mut accuracies = Vec::with_capacity(draws);
        for d in 0..draws {
            let changed = m.perturbed(change, k + d * labelling::selection::TRANSFER_DRAW_SEEDS);
            let c = score(&changed).with_context(|| {
                format!("map {} after {change} (draw {} of {draws})", m.name, d + 1)
            })?;
            accuracies.push(c.accuracy());
            sum.merge(&c);
        }
        summed.push(sum);
        per_draw.push(accuracies);
    }
    Ok((summed, per_draw))
}

/// The labelled segments of `maps` as logistic-regression rows.
fn lr_rows(maps: &[&EvalMap]) -> (Vec<Vec<f64>>, Vec<Label>) {
    let (mut rows, mut labels) = (Vec::new(), Vec::new());
    for m in maps {
        let x = labelling::SegmentFeatureVector::of_map(&m.features);
        for (row, l) in x.into_iter().zip(&m.labels) {
            if let Some(l) = l {
                rows.push(row);
                labels.push(*l);
            }
        }
    }
    (rows, labels)
}

/// The confusion of `lr` on `m`, and per labelled segment whether it is right.
fn lr_score(lr: &labelling::LogisticRegression, m: &EvalMap) -> (Confusion, Vec<bool>) {
    let x = labelling::SegmentFeatureVector::of_map(&m.features);
    let mut c = Confusion::default();
    let mut right = Vec::new();
    for (row, truth) in x.iter().zip(&m.labels) {
        if let Some(t) = truth {
            let p = lr.predict(row);
            c.add(*t, p);
            right.push(p == *t);
        }
    }
    (c, right)
}

/// `--lr-baseline`: leave-one-map-out with the per-segment logistic
/// regression, on the same folds and training data as the model.
fn evaluate_logistic(maps: &[EvalMap], extra: &[EvalMap], args: &Args) -> anyhow::Result<Row> {
    let title = format!(
        "baseline: per-segment logistic regression (C = {}, {} standardised features)",
        args.lr_c,
        labelling::SegmentFeatureVector::NAMES.len()
    );
    let mut scores = Vec::new();
    for (t, m) in maps.iter().enumerate() {
        let train: Vec<&EvalMap> = maps
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != t)
            .map(|(_, m)| m)
            .chain(extra)
            .collect();
        let (rows, labels) = lr_rows(&train);
        let lr = labelling::LogisticRegression::fit(&rows, &labels, args.lr_c)
            .with_context(|| format!("fitting the logistic regression without map {}", m.name))?;
        let (confusion, right) = lr_score(&lr, m);
        let (transfer, transfer_draws) =
            transfer_scores(m, args, |changed| Ok(lr_score(&lr, changed).0))?;
        eprintln!(
            "{title}: map {}: {}/{} = {:.3}",
            m.name,
            confusion.correct(),
            confusion.total(),
            confusion.accuracy()
        );
        scores.push(MapScore {
            name: m.name.clone(),
            not_shown: confusion.clone(),
            confusion,
            indeterminate: 0,
            sets: SetScore::default(),
            method: 0,
            variables: 0,
            dropped: Vec::new(),
            chosen: String::new(),
            right,
            length_right: f64::NAN,
            length_scored: f64::NAN,
            length_total: f64::NAN,
            transfer,
            transfer_draws,
            solved: "per-segment logistic regression".into(),
            partitioned: None,
        });
    }
    Ok(Row {
        title,
        maps: scores,
    })
}

/// The cuts of the model's `Length` levels, if it has them.
fn length_cuts(onto: &cralc::Ontology) -> Option<Vec<f64>> {
    let id = onto.node_by_name(labelling::levels::LENGTH_FEATURE)?;
    match &onto.nodes[id].kind {
        cralc::NodeKind::Feature {
            bins: cralc::Bins::Cuts(c),
            ..
        } => Some(c.clone()),
        _ => None,
    }
}

/// The MAP method of a whole-map solve, in words.
fn solved_whole(method: u32, args: &Args) -> String {
    match (method, args.solver) {
        (0, _) => "exact MAP".to_string(),
        (1, SolverArg::Auto) => format!(
            "approximate MAP: auto fell back, induced width above --max-width {} \
             (or a cluster table above the size limit)",
            args.max_width
        ),
        (1, _) => "approximate MAP".to_string(),
        _ => "credal MAP".to_string(),
    }
}

/// The MAP methods of a partitioned classification, in words.
fn solved_partitions(pc: &labelling::selection::PartitionedClassification, args: &Args) -> String {
    let n = pc.partitions.len();
    let (exact, approx, credal) = (pc.solved_by(0), pc.solved_by(1), pc.solved_by(2));
    let mut parts = Vec::new();
    if exact > 0 {
        parts.push(format!("{exact} exact"));
    }
    if approx > 0 {
        parts.push(format!(
            "{approx} approximate{}",
            if matches!(args.solver, SolverArg::Auto) {
                format!(
                    " (auto fell back: induced width above --max-width {}, \
                     or a cluster table above the size limit)",
                    args.max_width
                )
            } else {
                String::new()
            }
        ));
    }
    if credal > 0 {
        parts.push(format!("{credal} credal"));
    }
    format!("MAP per partition: {} of {n} partitions", parts.join(", "))
}

/// Scores stitched per-partition labels; the classification carries no
/// confidences (NaN) and no indeterminate sets.
fn partitioned_scores(
    m: &EvalMap,
    pc: &labelling::selection::PartitionedClassification,
) -> (Confusion, labelling::classify::Classification) {
    let mut confusion = Confusion::default();
    for (truth, label) in m.labels.iter().zip(&pc.labels) {
        if let Some(t) = truth {
            confusion.add(*t, *label);
        }
    }
    let n = pc.labels.len();
    let credal = pc.partitions.iter().any(|p| p.method == 2);
    let (possible, outer) =
        labelling::classify::Classification::unbracketed_sets(&pc.labels, credal);
    let c = labelling::classify::Classification {
        labels: pc.labels.clone(),
        confidence: vec![f64::NAN; n],
        indeterminate: vec![false; n],
        possible,
        outer,
        method: pc.partitions.iter().map(|p| p.method).max().unwrap_or(0),
        log_prob: f64::NAN,
        ground_ns: 0,
        solve_ns: 0,
        variables: pc.partitions.iter().map(|p| p.variables).sum(),
    };
    (confusion, c)
}

/// `--table4`: the corridor partition whose labelled core is closest to 70
/// segments, as calculated/correct pairs in segment order, with counts.
fn print_table4(row: &Row, maps: &[EvalMap]) -> anyhow::Result<()> {
    const TARGET: usize = 70;
    let mut best: Option<(
        usize,
        usize,
        &labelling::selection::PartitionOutcome,
        &[Label],
    )> = None;
    for (mi, s) in row.maps.iter().enumerate() {
        let Some(pc) = &s.partitioned else { continue };
        for p in &pc.partitions {
            if p.kind != partition::PartitionKind::Corridor {
                continue;
            }
            let labelled = p
                .core
                .iter()
                .filter(|&&i| maps[mi].labels[i].is_some())
                .count();
            let d = labelled.abs_diff(TARGET);
            // Strictly closer: ties keep the earlier map and partition.
            if best.is_none_or(|(bd, ..)| d < bd) {
                best = Some((d, mi, p, &pc.labels));
            }
        }
    }
    let Some((_, mi, p, labels)) = best else {
        anyhow::bail!("--table4: no map has a corridor partition");
    };
    let m = &maps[mi];
    let mut pairs: Vec<(Label, Label)> = Vec::new();
    for &i in &p.core {
        if let Some(t) = m.labels[i] {
            pairs.push((labels[i], t));
        }
    }
    println!(
        "Table 4 form: map {}, corridor partition {} ({} core segments, {} labelled; {} halo), {}",
        m.name,
        p.id,
        p.core.len(),
        pairs.len(),
        p.halo,
        row.title
    );
    println!("  calculated/correct, in segment order:");
    for chunk in pairs.chunks(7) {
        let cells: Vec<String> = chunk
            .iter()
            .map(|(c, t)| format!("{:<12}", format!("{c}/{t}")))
            .collect();
        println!("    {}", cells.join(" ").trim_end());
    }
    let right = pairs.iter().filter(|(c, t)| c == t).count();
    println!(
        "  right: {right} of {} ({:.1}%)",
        pairs.len(),
        100.0 * right as f64 / pairs.len().max(1) as f64
    );
    let mut counts: Vec<((Label, Label), usize)> = Vec::new();
    for c in Label::ALL {
        for t in Label::ALL {
            let k = pairs.iter().filter(|&&x| x == (c, t)).count();
            if k > 0 {
                counts.push(((c, t), k));
            }
        }
    }
    counts.sort_by(|a, b| {
        (a.0 .0 != a.0 .1)
            .cmp(&(b.0 .0 != b.0 .1))
            .then(b.1.cmp(&a.1))
    });
    for ((c, t), k) in counts {
        println!(
            "    {:<14}{k:>4}  {}",
            format!("{c}/{t}"),
            if c == t { "right" } else { "wrong" }
        );
    }
    println!();
    Ok(())
}

fn write_picture(
    dir: &Path,
    title: &str,
    m: &EvalMap,
    c: &labelling::classify::Classification,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut pic = render::MapPicture::new(format!("{} — {title}", m.name));
    let (mut ok, mut n) = (0, 0);
    for (i, seg) in m.segments.iter().enumerate() {
        let paint = match m.labels[i] {
            None => render::Paint::Unlabelled,
            Some(_) if c.indeterminate[i] => render::Paint::Indeterminate,
            Some(t) if t == c.labels[i] => render::Paint::Correct,
            Some(_) => render::Paint::Wrong,
        };
        if let Some(t) = m.labels[i] {
            n += 1;
            ok += usize::from(t == c.labels[i]);
        }
        pic.add_segment(*seg, paint);
    }
    pic.subtitle(format!(
        "leave-one-map-out: {ok}/{n} labels correct ({:.1}%)",
        100.0 * ok as f64 / n.max(1) as f64
    ));
    let path = dir.join(format!("{}.png", m.name));
    pic.write_png(&path, 1600)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Per labelled segment of a map, right or wrong, and the lengths behind
/// the length-weighted accuracy.
struct SegmentScores {
    right: Vec<bool>,
    length_right: f64,
    length_scored: f64,
    length_total: f64,
}

impl SegmentScores {
    fn of(m: &EvalMap, labels: &[Label]) -> Self {
        let mut s = SegmentScores {
            right: Vec::new(),
            length_right: 0.0,
            length_scored: 0.0,
            length_total: 0.0,
        };
        for (i, truth) in m.labels.iter().enumerate() {
            let len = m.segments[i].length();
            s.length_total += len;
            let Some(t) = truth else { continue };
            s.length_scored += len;
            if *t == labels[i] {
                s.length_right += len;
            }
            s.right.push(*t == labels[i]);
        }
        s
    }
}

/// The accuracy of `c`; `None` when it holds no segment.
fn accuracy_if_any(c: &Confusion) -> Option<f64> {
    (c.total() > 0).then(|| c.accuracy())
}

fn per_class_json(c: &Confusion) -> Value {
    let mut o = serde_json::Map::new();
    for l in Label::ALL {
        let s = c.class(l);
        o.insert(
            l.as_str().to_string(),
            json!({"precision": s.precision, "recall": s.recall, "f1": s.f1, "support": s.support}),
        );
    }
    Value::Object(o)
}

fn row_json(row: &Row) -> Value {
    let maps: Vec<Value> = row
        .maps
        .iter()
        .map(|m| {
            json!({
                "map": m.name,
                "accuracy": m.confusion.accuracy(),
                "per_class": per_class_json(&m.confusion),
                "confusion": m.confusion.matrix,
                "indeterminate_share": m.indeterminate_share(),
                "accuracy_not_shown_indeterminate": accuracy_if_any(&m.not_shown),
                "variables": m.variables,
                "dropped": m.dropped,
                "template": m.chosen,
                "accuracy_by_length": m.length_right / m.length_scored,
                "unscored_length_share": 1.0 - m.length_scored / m.length_total,
                "solved": m.solved,
                "credal": row.credal().then(|| m.credal_json()),
            })
        })
        .collect();
    let pooled = row.pooled();
    let n = row.maps.len() as f64;
    json!({
        "maps": maps,
        "mean": {
            "accuracy": row.mean_accuracy(),
            "pooled_accuracy": pooled.accuracy(),
            "per_class": per_class_json(&pooled),
            "confusion": pooled.matrix,
            "indeterminate_share": row.maps.iter().map(|m| m.indeterminate_share()).sum::<f64>() / n,
            "accuracy_not_shown_indeterminate": mean_of(row.maps.iter().map(|m| accuracy_if_any(&m.not_shown))),
        },
        "credal": row.credal().then(|| row.credal_json()),
    })
}

fn print_row(row: &Row) {
    let credal = row.credal();
    println!("{}", row.title);
    print!("  map      n   accuracy   door P/R/F1        wall P/R/F1        other P/R/F1");
    if credal {
        print!("   shown ind.  acc. rest  set acc.");
    }
    println!();
    let line = |name: &str, c: &Confusion, acc: f64, ind: Option<(f64, Option<f64>, f64)>| {
        print!("  {:<5}{:>5}   {:>6.1}%", name, c.total(), 100.0 * acc);
        for l in Label::ALL {
            let s = c.class(l);
            print!("   {:>4.2}/{:>4.2}/{:>4.2}  ", s.precision, s.recall, s.f1);
        }
        if let Some((share, det, set)) = ind {
            match det {
                Some(d) => print!("     {:>6.1}%    {:>6.1}%", 100.0 * share, 100.0 * d),
                None => print!("     {:>6.1}%          —", 100.0 * share),
            }
            print!("   {:>6.1}%", 100.0 * set);
        }
        println!();
    };
    for m in &row.maps {
        line(
            &m.name,
            &m.confusion,
            m.confusion.accuracy(),
            credal.then(|| {
                (
                    m.indeterminate_share(),
                    accuracy_if_any(&m.not_shown),
                    m.sets.share(m.sets.inner_right),
                )
            }),
        );
    }
    let pooled = row.pooled();
    let mut det = Confusion::default();
    for m in &row.maps {
        det.merge(&m.not_shown);
    }
    let n = row.maps.len() as f64;
    line(
        "mean",
        &pooled,
        row.mean_accuracy(),
        credal.then(|| {
            (
                row.maps
                    .iter()
                    .map(|m| m.indeterminate_share())
                    .sum::<f64>()
                    / n,
                mean_of(row.maps.iter().map(|m| accuracy_if_any(&m.not_shown))),
                row.maps
                    .iter()
                    .map(|m| m.sets.share(m.sets.inner_right))
                    .sum::<f64>()
                    / n,
            )
        }),
    );
    if credal {
        print_credal_notes(row, &det);
    }
    println!(
        "  (mean = mean of per-map accuracies; P/R/F1 of the mean row pooled over all maps: {:.1}% pooled accuracy)",
        100.0 * pooled.accuracy()
    );
    if row.maps.iter().all(|m| m.length_scored > 0.0) {
        let by_length: Vec<String> = row
            .maps
            .iter()
            .map(|m| {
                format!(
                    "{} {:.1}% (unscored {:.1}% of its length)",
                    m.name,
                    100.0 * m.length_right / m.length_scored,
                    100.0 * (1.0 - m.length_scored / m.length_total)
                )
            })
            .collect();
        println!("  by length: {}", by_length.join(", "));
    }
    println!("  confusion of all maps together:");
    print!("{}", pooled.render());
    println!();
}

/// The mean of the figures that exist; `None` if none does.
fn mean_of(xs: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let xs: Vec<f64> = xs.flatten().collect();
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

/// The credal figures pooled over all maps, and what the outer bound says.
fn print_credal_notes(row: &Row, det: &Confusion) {
    let p = row.pooled_sets();
    let pct = |x: f64| format!("{:.1}%", 100.0 * x);
    let opt = |x: Option<f64>| x.map_or("—".to_string(), pct);
    println!(
        "  credal, pooled over all {} segments: {} shown indeterminate, {} right on the rest, set accuracy {} (mean set size {:.2})",
        p.n,
        pct(p.share(row.maps.iter().map(|m| m.indeterminate).sum())),
        opt(accuracy_if_any(det)),
        pct(p.share(p.inner_right)),
        p.share(p.inner_size)
    );
    println!(
        "  (shown indeterminate: a distribution of the credal set was found that makes another label the MAP label; \
         the rest are only not shown indeterminate, which does not certify them; mean row: means of per-map figures)"
    );
    let per_map: Vec<String> = row
        .maps
        .iter()
        .map(|m| format!("{} {}", m.name, pct(m.sets.share(m.sets.uncertified))))
        .collect();
    println!(
        "  outer bound: not certified determinate {} pooled ({}), set accuracy {} pooled (mean set size {:.2}), {} right on the certified",
        pct(p.share(p.uncertified)),
        per_map.join(", "),
        pct(p.share(p.outer_right)),
        p.share(p.outer_size),
        opt(accuracy_if_any(&p.certified))
    );
    println!(
        "  (the exact credal MAP sets lie between the inner and the outer sets: the exact indeterminate share \
         lies between {} and {}, the exact set accuracy between {} and {})",
        pct(p.share(row.maps.iter().map(|m| m.indeterminate).sum())),
        pct(p.share(p.uncertified)),
        pct(p.share(p.inner_right)),
        pct(p.share(p.outer_right))
    );
}

/// The segment maps of simulated recordings, labelled by their ground
/// truth, from one run each of the real process graph under `work` (a
/// temporary directory when `None`).
pub fn simulated_maps(recordings: &[PathBuf], work: Option<&Path>) -> anyhow::Result<Vec<EvalMap>> {
    if recordings.is_empty() {
        return Ok(Vec::new());
    }
    let tmp;
    let dir = match work {
        Some(d) => d.to_path_buf(),
        None => {
            tmp = tempfile::tempdir().context("creating a work directory")?;
            tmp.path().to_path_buf()
        }
    };
    for r in recordings {
        anyhow::ensure!(r.is_file(), "recording {} does not exist", r.display());
    }
    Pipeline {
        recordings: recordings.to_vec(),
        work: dir,
        kept: work.is_some(),
    }
    .segment_maps()
}

/// `maps`, with their runs joined when `join` (see `--no-join-runs`).
fn joined(maps: Vec<EvalMap>, join: bool) -> Vec<EvalMap> {
    if join {
        maps.into_iter()
            .map(|m| {
                let m = m.joining_runs();
                if let Some(j) = &m.joined {
                    eprintln!(
                        "map {}: {} segments joined into {} runs ({} labelled otherwise than their run)",
                        m.name,
                        m.segments.len(),
                        j.map.segments.len(),
                        j.join.pieces_against_their_run(&m.labels)
                    );
                }
                m
            })
            .collect()
    } else {
        maps
    }
}

/// `--test-on`: learn on all the training data, score each test map.
fn cross_source(args: &Args, extra: Vec<EvalMap>, work: &Path) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.transfer.is_empty() && args.recordings.is_empty() && !args.lr_baseline,
        "--test-on scores the model as learned: without --recordings, --transfer or --lr-baseline"
    );
    let join = !args.no_join_runs;
    let train: Vec<EvalMap> = joined(
        args.maps
            .iter()
            .map(|p| EvalMap::read(p, args.scale))
            .collect::<anyhow::Result<_>>()?,
        join,
    );
    let mut tests = Vec::new();
    for (k, p) in args.test_on.iter().enumerate() {
        if p.extension().is_some_and(|e| e == "mcap") {
            tests.extend(simulated_maps(
                std::slice::from_ref(p),
                Some(&work.join(format!("test-{k}"))),
            )?);
        } else {
            tests.push(EvalMap::read(p, args.scale)?);
        }
    }
    let tests = joined(tests, join);
    anyhow::ensure!(
        !train.is_empty() || !extra.is_empty(),
        "--test-on needs training data: --maps or --train-recordings"
    );
    // All training maps as one fold set: held out is an index past them.
    let all: Vec<EvalMap> = train.into_iter().chain(extra).collect();
    let n_real = args.maps.len();
    let onto = load_model(&args.model)?;
    let mut templates = vec![(args.model.display().to_string(), onto.clone())];
    for c in &args.also_model {
        templates.push((c.display().to_string(), load_model(c)?));
    }
    let (model, dropped, chosen) = if args.fixed {
        (onto, Vec::new(), templates[0].0.clone())
    } else {
        // The real maps are the folds, the simulated ones always trained on.
        let (real, sims) = all.split_at(n_real);
        learn_without(&templates, real, sims, usize::MAX, args.select, args)?
    };
    eprintln!(
        "learned on {} map(s){}; template {chosen}{}",
        all.len(),
        if args.maps.is_empty() {
            " (simulated)".to_string()
        } else {
            String::new()
        },
        if dropped.is_empty() {
            String::new()
        } else {
            format!(", dropped: {}", dropped.join(", "))
        }
    );
    let mut maps = Vec::new();
    for m in &tests {
        let (confusion, c) = labelling::selection::score_on(&model, m, false)?;
        let SegmentScores {
            right,
            length_right,
            length_scored,
            length_total,
        } = SegmentScores::of(m, &c.labels);
        eprintln!(
            "cross-source: map {}: {}/{} = {:.3}",
            m.name,
            confusion.correct(),
            confusion.total(),
            confusion.accuracy()
        );
        maps.push(MapScore {
            name: m.name.clone(),
            not_shown: confusion.clone(),
            sets: SetScore::default(),
            confusion,
            indeterminate: 0,
            method: c.method,
            variables: c.variables,
            dropped: dropped.clone(),
            chosen: chosen.clone(),
            right,
            length_right,
            length_scored,
            length_total,
            transfer: Vec::new(),
            transfer_draws: Vec::new(),
            solved: solved_whole(c.method, args),
            partitioned: None,
        });
    }
    let row = Row {
        title: format!("{chosen} learned on the training data, scored on --test-on"),
        maps,
    };
    print_row(&row);
    let right: Vec<Vec<bool>> = row.maps.iter().map(|m| m.right.clone()).collect();
    let summary = labelling::bootstrap::summarise(&right, args.bootstrap, 1);
    print_intervals(
        std::slice::from_ref(&row),
        std::slice::from_ref(&summary),
        args,
    );
    if let Some(path) = &args.report {
        let mut report = row_json(&row);
        report["intervals"] = summary_json(&summary);
        report["model"] = json!(args.model.display().to_string());
        let text = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let tmp;
    let work = match &args.work_dir {
        Some(d) => d.clone(),
        None => {
            tmp = tempfile::tempdir().context("creating a work directory")?;
            tmp.path().to_path_buf()
        }
    };
    let pipeline = if args.recordings.is_empty() {
        None
    } else {
        anyhow::ensure!(
            args.fixed || args.recordings.len() >= 2,
            "learning leave-one-recording-out needs at least two recordings (or --fixed)"
        );
        for r in &args.recordings {
            anyhow::ensure!(r.is_file(), "recording {} does not exist", r.display());
        }
        Some(Pipeline {
            recordings: args.recordings.clone(),
            work: work.clone(),
            kept: args.work_dir.is_some(),
        })
    };
    anyhow::ensure!(
        args.transfer.is_empty() || pipeline.is_none(),
        "--transfer changes segment maps: use it with --maps"
    );
    let join = !args.no_join_runs && pipeline.is_none();
    let extra = joined(
        simulated_maps(&args.train_recordings, Some(&work.join("train")))?,
        join,
    );
    if !args.test_on.is_empty() {
        return cross_source(&args, extra, &work);
    }
    anyhow::ensure!(
        pipeline.is_some() || args.maps.len() >= 2,
        "leave-one-map-out needs at least two maps (or --test-on)"
    );
    let maps: Vec<EvalMap> = match &pipeline {
        Some(p) => p.segment_maps()?,
        None => joined(
            args.maps
                .iter()
                .map(|p| EvalMap::read(p, args.scale))
                .collect::<anyhow::Result<_>>()?,
            join,
        ),
    };
    let mut rows = vec![evaluate(
        &format!(
            "{}{}",
            args.model.display(),
            if args.fixed {
                " (fixed)"
            } else {
                " (learned leave-one-map-out)"
            }
        ),
        &args.model,
        &args.also_model,
        args.fixed,
        &maps,
        &extra,
        &args,
        args.pictures.as_deref(),
        pipeline.as_ref(),
    )?];
    if args.baseline {
        rows.push(evaluate(
            &format!(
                "baseline {} (per segment, learned leave-one-map-out)",
                args.baseline_model.display()
            ),
            &args.baseline_model,
            &[],
            false,
            &maps,
            &extra,
            &args,
            None,
            pipeline.as_ref(),
        )?);
    }
    if args.lr_baseline {
        anyhow::ensure!(
            pipeline.is_none(),
            "--lr-baseline scores segment maps: use it with --maps"
        );
        rows.push(evaluate_logistic(&maps, &extra, &args)?);
    }
    for r in &rows {
        print_row(r);
        println!("  MAP inference per map:");
        for m in &r.maps {
            println!("    {}: {}", m.name, m.solved);
        }
        println!();
    }
    if args.table4 {
        print_table4(&rows[0], &maps)?;
    }
    let summaries: Vec<labelling::bootstrap::Summary> = rows
        .iter()
        .map(|r| {
            let right: Vec<Vec<bool>> = r.maps.iter().map(|m| m.right.clone()).collect();
            labelling::bootstrap::summarise(&right, args.bootstrap, 1)
        })
        .collect();
    print_intervals(&rows, &summaries, &args);
    if let Some(path) = &args.report {
        let mut report = row_json(&rows[0]);
        report["intervals"] = summary_json(&summaries[0]);
        report["transfer"] = transfer_json(&rows[0], &args);
        report["others"] = Value::Array(
            rows.iter()
                .zip(&summaries)
                .skip(1)
                .map(|(r, s)| {
                    let mut j = row_json(r);
                    j["title"] = json!(r.title);
                    j["intervals"] = summary_json(s);
                    j["transfer"] = transfer_json(r, &args);
                    j["pooled_difference_of_the_model"] =
                        interval_json(&paired(&rows[0], r).pooled_difference(args.bootstrap, 2));
                    j
                })
                .collect(),
        );
        report["train_recordings"] = json!(args
            .train_recordings
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>());
        report["model"] = json!(args.model.display().to_string());
        report["fixed"] = json!(args.fixed);
        report["imprecise_s"] = json!(args.imprecise_s);
        report["per_partition"] = json!(args.per_partition);
        report["solver"] = json!(format!("{:?}", args.solver).to_lowercase());
        report["max_width"] = json!(args.max_width);
        report["length_levels"] = json!(args.length_levels.describe());
        if let Some(b) = rows.get(1) {
            let mut bj = row_json(b);
            bj["model"] = json!(args.baseline_model.display().to_string());
            report["baseline"] = bj;
        }
        let text = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

fn interval_json(i: &labelling::Interval) -> Value {
    json!({"estimate": i.estimate, "lo95": i.lo, "hi95": i.hi})
}

fn summary_json(s: &labelling::bootstrap::Summary) -> Value {
    json!({
        "per_map": s.per_map.iter().map(interval_json).collect::<Vec<_>>(),
        "pooled": interval_json(&s.pooled),
        "mean": interval_json(&s.mean),
        "worst_map": interval_json(&s.worst),
    })
}

fn transfer_json(row: &Row, args: &Args) -> Value {
    Value::Array(
        args.transfer
            .iter()
            .enumerate()
            .map(|(k, change)| {
                let per: Vec<f64> = row.maps.iter().map(|m| m.transfer[k].accuracy()).collect();
                let means = draw_means(row, k);
                json!({
                    "change": change.to_string(),
                    "per_map": per,
                    "mean": per.iter().sum::<f64>() / per.len().max(1) as f64,
                    "draws": means.len(),
                    "mean_per_draw": means,
                    "per_map_per_draw": row.maps.iter().map(|m| m.transfer_draws[k].clone()).collect::<Vec<_>>(),
                })
            })
            .collect(),
    )
}

/// Per draw of `--transfer` change `k`, the mean over the row's maps.
fn draw_means(row: &Row, k: usize) -> Vec<f64> {
    let draws = row
        .maps
        .iter()
        .map(|m| m.transfer_draws[k].len())
        .min()
        .unwrap_or(0);
    (0..draws)
        .map(|d| {
            row.maps.iter().map(|m| m.transfer_draws[k][d]).sum::<f64>() / row.maps.len() as f64
        })
        .collect()
}

/// Per segment, right under `a` and under `b` (rows over the same maps).
fn paired(a: &Row, b: &Row) -> labelling::PairedScores {
    labelling::PairedScores {
        maps: a
            .maps
            .iter()
            .zip(&b.maps)
            .map(|(x, y)| {
                x.right
                    .iter()
                    .copied()
                    .zip(y.right.iter().copied())
                    .collect()
            })
            .collect(),
    }
}

/// The intervals, the transfer rows and the differences to the baselines.
fn print_intervals(rows: &[Row], summaries: &[labelling::bootstrap::Summary], args: &Args) {
    println!(
        "95 % bootstrap intervals over segments ({} resamples; each map's segments resampled):",
        args.bootstrap
    );
    let names: Vec<&str> = rows[0].maps.iter().map(|m| m.name.as_str()).collect();
    for (r, s) in rows.iter().zip(summaries) {
        println!("  {}", r.title);
        for (name, i) in names.iter().zip(&s.per_map) {
            println!("    {name:<10} {}", i.percent());
        }
        println!("    {:<10} {}", "pooled", s.pooled.percent());
        println!("    {:<10} {}", "mean", s.mean.percent());
        let worst = r
            .maps
            .iter()
            .min_by(|a, b| a.confusion.accuracy().total_cmp(&b.confusion.accuracy()))
            .map_or("-", |m| m.name.as_str());
        println!(
            "    {:<10} {} (map {worst})",
            "worst map",
            s.worst.percent()
        );
    }
    for b in rows.iter().skip(1) {
        let d = paired(&rows[0], b).pooled_difference(args.bootstrap, 2);
        println!(
            "  pooled accuracy, model minus {}: {:+.1} points [{:+.1}, {:+.1}]{}",
            b.title,
            100.0 * d.estimate,
            100.0 * d.lo,
            100.0 * d.hi,
            if d.lo > 0.0 {
                " — ahead, beyond the interval"
            } else {
                " — not ahead beyond the interval"
            }
        );
    }
    if args.transfer.is_empty() {
        return;
    }
    println!("transfer: accuracy after each change of the held-out map (learned on the unchanged training maps):");
    for r in rows {
        println!("  {}", r.title);
        print!("    {:<14}", "change");
        for n in &names {
            print!(" {n:>8}");
        }
        println!("     mean   vs unchanged");
        let mean_of = |f: &dyn Fn(&MapScore) -> f64| {
            r.maps.iter().map(f).sum::<f64>() / r.maps.len().max(1) as f64
        };
        let base = mean_of(&|m| m.confusion.accuracy());
        print!("    {:<14}", "unchanged");
        for m in &r.maps {
            print!(" {:>7.1}%", 100.0 * m.confusion.accuracy());
        }
        println!(" {:>7.1}%", 100.0 * base);
        for (k, change) in args.transfer.iter().enumerate() {
            print!("    {:<14}", change.to_string());
            for m in &r.maps {
                print!(" {:>7.1}%", 100.0 * m.transfer[k].accuracy());
            }
            let mean = mean_of(&|m| m.transfer[k].accuracy());
            let worst_drop = r
                .maps
                .iter()
                .map(|m| m.confusion.accuracy() - m.transfer[k].accuracy())
                .fold(f64::NEG_INFINITY, f64::max);
            let means = draw_means(r, k);
            let spread = if means.len() > 1 {
                let lo = means.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = means.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                format!(
                    "; {} draws, their means {:.1}–{:.1}%",
                    means.len(),
                    100.0 * lo,
                    100.0 * hi
                )
            } else {
                String::new()
            };
            println!(
                " {:>7.1}%   {:+.1} (worst map {:+.1}){}{spread}",
                100.0 * mean,
                100.0 * (mean - base),
                -100.0 * worst_drop,
                if worst_drop > 0.05 { "  not met" } else { "" }
            );
        }
    }
}

/// `--recordings`: every figure comes from the real process graph, run as
/// `lintel run` child processes.
struct Pipeline {
    recordings: Vec<PathBuf>,
    work: PathBuf,
    /// The work directory outlives the command (`--work-dir`).
    kept: bool,
}

/// The labelled map a run wrote (`labels.json`): segments in id order, each
/// with the pipeline's label and, where it lies on a primitive of the
/// recording's ground truth, the true label.
struct RunLabels {
    segments: Vec<geometry::Segment>,
    labels: Vec<Label>,
    truth: Vec<Option<Label>>,
    confidence: Vec<f64>,
    indeterminate: Vec<bool>,
    seen_from_left: Vec<bool>,
}

impl Pipeline {
    fn run(&self, recording: &Path, model: &Path, out: &Path) -> anyhow::Result<RunLabels> {
        let exe = std::env::current_exe().context("locating the lintel executable")?;
        let o = std::process::Command::new(exe)
            .arg("run")
            .arg("--recording")
            .arg(recording)
            .arg("--model")
            .arg(model)
            .arg("--out")
            .arg(out)
            .args(["--rate", "0", "-q"])
            .output()
            .with_context(|| format!("starting lintel run on {}", recording.display()))?;
        anyhow::ensure!(
            o.status.success(),
            "lintel run on {} failed ({}){}:\n{}",
            recording.display(),
            o.status,
            if self.kept {
                format!("; its logs are under {}", out.display())
            } else {
                " (keep its logs with --work-dir)".to_string()
            },
            String::from_utf8_lossy(&o.stderr).trim_end()
        );
        let path = out.join("latest").join("labels.json");
        let v: Value = serde_json::from_slice(
            &std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?,
        )
        .with_context(|| format!("parsing {}", path.display()))?;
        let mut r = RunLabels {
            segments: Vec::new(),
            labels: Vec::new(),
            truth: Vec::new(),
            confidence: Vec::new(),
            indeterminate: Vec::new(),
            seen_from_left: Vec::new(),
        };
        let label_of = |x: &Value| x.as_str().and_then(|s| s.parse::<Label>().ok());
        for s in v["segments"].as_array().into_iter().flatten() {
            let c = |k: &str| s[k].as_f64().unwrap_or(f64::NAN);
            r.segments.push(geometry::Segment::from_coords(
                c("x1"),
                c("y1"),
                c("x2"),
                c("y2"),
            ));
            r.labels.push(
                label_of(&s["label"])
                    .with_context(|| format!("{}: a segment without a label", path.display()))?,
            );
            r.truth.push(label_of(&s["truth"]));
            r.confidence.push(c("confidence"));
            r.indeterminate
                .push(s["indeterminate"].as_bool().unwrap_or(false));
            r.seen_from_left
                .push(s["seen_from_left"].as_bool().unwrap_or(false));
        }
        anyhow::ensure!(
            r.truth.iter().any(Option::is_some),
            "{}: no segment matched the ground truth of {} (is it a simulated recording?)",
            path.display(),
            recording.display()
        );
        Ok(r)
    }

    fn name(recording: &Path) -> String {
        recording
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| recording.display().to_string())
    }

    /// The fused segment map of every recording, labelled by its ground
    /// truth (from a run with the hand-set model: the segment map does not
    /// depend on the model).
    fn segment_maps(&self) -> anyhow::Result<Vec<EvalMap>> {
        let seed = Path::new(env!("CARGO_MANIFEST_DIR")).join("launch/models/hand-set.cralc");
        let seed = if seed.is_file() {
            seed
        } else {
            PathBuf::from("launch/models/hand-set.cralc")
        };
        let mut maps = Vec::new();
        for (i, r) in self.recordings.iter().enumerate() {
            let out = self.work.join(format!("segments-{i}"));
            let run = self.run(r, &seed, &out)?;
            // As the run's feature builder saw the map: with the side each
            // segment was seen from.
            let features = features::build_features_seen(
                &run.segments,
                None,
                &run.seen_from_left,
                &features::FeatureParams::default(),
            );
            eprintln!(
                "{}: {} segments, {} on a ground-truth primitive",
                r.display(),
                run.segments.len(),
                run.truth.iter().filter(|t| t.is_some()).count()
            );
            maps.push(EvalMap {
                name: Self::name(r),
                segments: run.segments,
                labels: run.truth,
                groups: None,
                seen_from_left: run.seen_from_left,
                features,
                join_runs: false,
                joined: None,
            });
        }
        Ok(maps)
    }

    /// Runs recording `t` through the process graph with `model` and scores
    /// the labelled map against its ground truth.
    fn score(
        &self,
        model: &cralc::Ontology,
        t: usize,
        m: &EvalMap,
    ) -> anyhow::Result<(Confusion, labelling::classify::Classification)> {
        let file = self.work.join(format!("model-{t}.cralc"));
        std::fs::write(&file, model.to_cralc())
            .with_context(|| format!("writing {}", file.display()))?;
        let run = self.run(
            &self.recordings[t],
            &file,
            &self.work.join(format!("run-{t}")),
        )?;
        anyhow::ensure!(
            run.segments.len() == m.segments.len(),
            "{}: the run made {} segments, the first {} (the segmenter should be deterministic)",
            self.recordings[t].display(),
            run.segments.len(),
            m.segments.len()
        );
        let mut confusion = Confusion::default();
        for (truth, label) in run.truth.iter().zip(&run.labels) {
            if let Some(truth) = truth {
                confusion.add(*truth, *label);
            }
        }
        // labels.json says which labels were shown indeterminate, not their
        // sets: the chosen label is all that is known to be inside.
        let (possible, outer) =
            labelling::classify::Classification::unbracketed_sets(&run.labels, model.is_credal());
        let c = labelling::classify::Classification {
            labels: run.labels,
            confidence: run.confidence,
            indeterminate: run.indeterminate,
            possible,
            outer,
            method: if model.is_credal() { 2 } else { 0 },
            log_prob: f64::NAN,
            ground_ns: 0,
            solve_ns: 0,
            variables: 0,
        };
        Ok((confusion, c))
    }
}
