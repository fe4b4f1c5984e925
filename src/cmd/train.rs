//! `lintel train`: learn the parameters and bins of a CRALC template from
//! labelled segment maps.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

#[derive(clap::Args)]
pub struct Args {
    /// Labelled segment maps (`.map`, `.csv` or `.json`).
    #[arg(long, num_args = 1.., required_unless_present = "recordings")]
    maps: Vec<PathBuf>,
    /// Simulated recordings (`lintel simulate`): each is replayed once
    /// through the process graph and its segment map, labelled by its
    /// ground truth, is learned on like a map of `--maps` (coordinates in
    /// metres: `--scale` does not apply to them).
    #[arg(long, num_args = 1..)]
    recordings: Vec<PathBuf>,
    /// With `--select`: more candidate templates; the one whose selection
    /// scores best in the leave-one-map-out cross-validation is learned
    /// (ties go to the one given first, `--model`).
    #[arg(long, num_args = 1.., requires = "select")]
    also_model: Vec<PathBuf>,
    /// The model template (`?` parameters, `bins auto(k)` features).
    #[arg(long)]
    model: PathBuf,
    /// Where to write the learned model (`.cralc`).
    #[arg(long)]
    out: PathBuf,
    /// Multiply map coordinates by this (radish-rm `.map`: 10 gives metres).
    #[arg(long, default_value_t = 1.0)]
    scale: f64,
    /// Learn an interval (credal) model with the imprecise Dirichlet model of
    /// this `s` (1 or 2 are usual) instead of point estimates.
    #[arg(long)]
    imprecise_s: Option<f64>,
    /// Dirichlet prior count per value for point estimates (1 = Laplace).
    #[arg(long, default_value_t = 1.0)]
    alpha: f64,
    /// Choose `auto` bins by quantiles instead of at SegType class boundaries.
    #[arg(long)]
    quantile_bins: bool,
    /// First choose which of the template's assessments to keep by
    /// leave-one-map-out cross-validation over the maps (backward
    /// elimination; needs two maps or more), then learn on all of them.
    #[arg(long)]
    select: bool,
    /// With `--select`: each held-out map of the selection is also scored
    /// after these changes (`scale:F`, `split`, `merge`, `noise:SD`,
    /// `recess:D`), so the choice favours a model that transfers.
    #[arg(long, num_args = 1..)]
    select_under: Vec<labelling::Perturbation>,
    /// With `--select-under`: draws of each random change (`split`,
    /// `noise`) each held-out map of the selection is scored after; the
    /// change counts by its mean over them, so more draws estimate the same
    /// criterion with less of one draw's luck. Draw 1 is the one always made.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=200))]
    select_draws: u32,
    /// Learn from each map together with its copies after these changes
    /// (data augmentation; e.g. `scale:0.8 scale:1.25`), in the selection's
    /// inner folds too (the held-out maps are never changed by it).
    #[arg(long, num_args = 1..)]
    augment: Vec<labelling::Perturbation>,
    /// With `--select`: which maps are held out in turn by the selection's
    /// cross-validation (the others are always trained on): `all`, `maps`
    /// (those of `--maps`) or `recordings` (those of `--recordings`, e.g.
    /// to choose for what the process graph makes of a recording).
    #[arg(long, value_enum, default_value = "all")]
    select_on: SelectOn,
    /// Learn from the maps of `--maps` with touching collinear pieces joined
    /// into the one segment they make, as `lintel eval --maps` classifies
    /// (`labelling::runs`). Off by default: the process graph, which
    /// `lintel run` labels with, classifies its segments as they are.
    #[arg(long)]
    join_runs: bool,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum SelectOn {
    All,
    Maps,
    Recordings,
}

fn load(path: &std::path::Path) -> anyhow::Result<cralc::Ontology> {
    cralc::load_ontology(path)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("checking template {}", path.display()))
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut template = load(&args.model)?;
    let mut candidates = vec![(args.model.clone(), template.clone())];
    for c in &args.also_model {
        candidates.push((c.clone(), load(c)?));
    }
    // Each map read once: for the selection and for the learning.
    let mut maps = Vec::new();
    for m in &args.maps {
        let map = labelling::selection::LabelledMap::read(m, args.scale)?;
        let map = if args.join_runs {
            map.joining_runs()
        } else {
            map
        };
        eprintln!(
            "{}: {} segments, {} labelled",
            m.display(),
            map.labels.len(),
            map.labels.iter().filter(|l| l.is_some()).count()
        );
        maps.push(map);
    }
    maps.extend(crate::cmd::eval::simulated_maps(&args.recordings, None)?);
    let refs: Vec<&labelling::selection::LabelledMap> = maps.iter().collect();
    let mut dropped = Vec::new();
    let mut chosen = args.model.clone();
    if args.select {
        anyhow::ensure!(
            refs.len() >= 2,
            "--select chooses assessments by leave-one-map-out: give at least two maps"
        );
        // The inner folds: the maps `--select-on` names; the others are in
        // every inner training set and never held out.
        let n_maps = args.maps.len();
        let (held, always): (Vec<&labelling::selection::LabelledMap>, Vec<_>) = match args.select_on
        {
            SelectOn::All => (refs.clone(), Vec::new()),
            SelectOn::Maps => (refs[..n_maps].to_vec(), refs[n_maps..].to_vec()),
            SelectOn::Recordings => (refs[n_maps..].to_vec(), refs[..n_maps].to_vec()),
        };
        anyhow::ensure!(
            held.len() >= 2,
            "--select-on {:?}: the inner cross-validation needs at least two of those maps",
            args.select_on
        );
        let folds = labelling::selection::InnerFolds::new(&held, &always, &args.select_under)
            .drawn(args.select_draws as usize)
            .augmented(&args.augment);
        let mut best: Option<(f64, cralc::Ontology, Vec<String>, PathBuf)> = None;
        for (path, t) in &candidates {
            let opts = labelling::selection::learn_options(
                t,
                args.imprecise_s,
                args.alpha,
                !args.quantile_bins,
            );
            let sel = labelling::selection::select_blocks(t, &folds, &opts)
                .with_context(|| format!("choosing the assessments of {}", path.display()))?;
            eprintln!(
                "{}: leave-one-map-out accuracy {:.1}% with every assessment, {:.1}% after dropping: {}",
                path.display(),
                100.0 * sel.trace[0],
                100.0 * sel.inner_accuracy(),
                if sel.dropped.is_empty() {
                    "none".to_string()
                } else {
                    sel.dropped.join(", ")
                }
            );
            if best
                .as_ref()
                .is_none_or(|b| sel.inner_accuracy() > b.0 + 1e-12)
            {
                best = Some((
                    sel.inner_accuracy(),
                    labelling::selection::without_blocks(t, &sel.dropped),
                    sel.dropped,
                    path.clone(),
                ));
            }
        }
        if let Some((_, t, d, p)) = best {
            template = t;
            dropped = d;
            chosen = p;
        }
    }
    let opts = labelling::selection::learn_options(
        &template,
        args.imprecise_s,
        args.alpha,
        !args.quantile_bins,
    );
    let (learned, report) =
        labelling::selection::learn_on_augmented(&template, &refs, &args.augment, &opts)
            .context("learning")?;
    let mut text = format!(
        "# Learned by `lintel train` from {} map(s): {}\n# template: {}; {}\n",
        args.maps.len() + args.recordings.len(),
        args.maps
            .iter()
            .chain(&args.recordings)
            .map(|m| m
                .file_name()
                .map(|f| f.to_string_lossy().into_owned())
                .unwrap_or_default())
            .collect::<Vec<_>>()
            .join(", "),
        chosen
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default(),
        match args.imprecise_s {
            Some(s) => format!("imprecise Dirichlet model, s = {s}"),
            None => format!("maximum likelihood, Dirichlet prior alpha = {}", args.alpha),
        }
    );
    // The command that made it, so that anyone can make it again.
    // `--out` is left out: where the model is written does not change it.
    let mut words: Vec<String> = Vec::new();
    let mut args_iter = std::env::args().skip(1);
    while let Some(a) = args_iter.next() {
        if a == "--out" {
            args_iter.next();
        } else if !a.starts_with("--out=") {
            words.push(a);
        }
    }
    let command: Vec<String> = words
        .into_iter()
        .map(|a| {
            if a.is_empty() || a.contains(|c: char| c.is_whitespace() || c == '#') {
                format!("'{a}'")
            } else {
                a
            }
        })
        .collect();
    text.push_str(&format!(
        "# made by: lintel {} --out FILE\n",
        command.join(" ")
    ));
    if !dropped.is_empty() {
        text.push_str(&format!(
            "# assessments dropped by leave-one-map-out selection (--select): {}\n",
            dropped.join(", ")
        ));
    }
    text.push_str(&learned.to_cralc());
    // The output must read back as the same model.
    let back = cralc::parse_ontology(&text, &args.out.display().to_string())
        .map_err(|e| anyhow::anyhow!("learned model does not parse back: {e}"))?;
    anyhow::ensure!(
        back.to_cralc() == learned.to_cralc(),
        "learned model does not round-trip through the parser"
    );
    std::fs::write(&args.out, text).with_context(|| format!("writing {}", args.out.display()))?;
    for (f, cuts) in &report.bins {
        eprintln!("bins of {f}: {cuts:?}");
    }
    eprintln!(
        "{}: {} rows learned, {} samples skipped (unknown facts)",
        args.out.display(),
        report.rows.len(),
        report.skipped
    );
    Ok(ExitCode::SUCCESS)
}
