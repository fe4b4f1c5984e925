//! `lintel train`: learn the parameters and bins of a CRALC template from
//! labelled segment maps.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

#[derive(clap::Args)]
pub struct Args {
    /// Labelled segment maps (`.map`, `.csv` or `.json`).
    #[arg(long, num_args = 1.., required = true)]
    maps: Vec<PathBuf>,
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
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut template = cralc::load_ontology(&args.model)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("checking template {}", args.model.display()))?;
    let opts = stages::selection::learn_options(
        &template,
        args.imprecise_s,
        args.alpha,
        !args.quantile_bins,
    );
    // Each map read once: for the selection and for the learning.
    let mut maps = Vec::new();
    for m in &args.maps {
        let map = stages::selection::LabelledMap::read(m, args.scale)?;
        eprintln!(
            "{}: {} segments, {} labelled",
            m.display(),
            map.labels.len(),
            map.labels.iter().filter(|l| l.is_some()).count()
        );
        maps.push(map);
    }
    let refs: Vec<&stages::selection::LabelledMap> = maps.iter().collect();
    let mut dropped = Vec::new();
    if args.select {
        anyhow::ensure!(
            args.maps.len() >= 2,
            "--select chooses assessments by leave-one-map-out: give at least two maps"
        );
        let sel = stages::selection::select_blocks(&template, &refs, &[], &opts)
            .context("choosing the assessments")?;
        eprintln!(
            "leave-one-map-out accuracy {:.1}% with every assessment, {:.1}% after dropping: {}",
            100.0 * sel.trace[0],
            100.0 * sel.inner_accuracy(),
            if sel.dropped.is_empty() {
                "none".to_string()
            } else {
                sel.dropped.join(", ")
            }
        );
        template = stages::selection::without_blocks(&template, &sel.dropped);
        dropped = sel.dropped;
    }
    let (learned, report) =
        stages::selection::learn_on_with_report(&template, &refs, &opts).context("learning")?;
    let mut text = format!(
        "# Learned by `lintel train` from {} map(s): {}\n# template: {}; {}\n",
        args.maps.len(),
        args.maps
            .iter()
            .map(|m| m
                .file_name()
                .map(|f| f.to_string_lossy().into_owned())
                .unwrap_or_default())
            .collect::<Vec<_>>()
            .join(", "),
        args.model
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default(),
        match args.imprecise_s {
            Some(s) => format!("imprecise Dirichlet model, s = {s}"),
            None => format!("maximum likelihood, Dirichlet prior alpha = {}", args.alpha),
        }
    );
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
