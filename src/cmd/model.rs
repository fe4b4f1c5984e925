//! `lintel model`: check CRALC ontologies, ground them over a segment map.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use cralc::{NodeKind, Ontology};
use geometry::Label;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Subcommand)]
enum Command {
    /// Parse and check ontologies; print a summary of each, or every error.
    Check {
        /// `.cralc` files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
    /// Ground a model over a whole segment map and write the network as UAI.
    Ground {
        /// The model (`.cralc`, all parameters learned).
        #[arg(long)]
        model: PathBuf,
        /// A segment map (`.map`, `.csv` or `.json`).
        #[arg(long)]
        segments: PathBuf,
        /// Multiply map coordinates by this (radish-rm `.map`: 10 gives metres).
        #[arg(long, default_value_t = 1.0)]
        scale: f64,
        /// Output network of the whole map.
        #[arg(long, required_unless_present = "per_partition")]
        uai: Option<PathBuf>,
        /// Also write one network per corridor partition, exactly as the map
        /// workers ground them (core + halo): `DIR/partition-<id>.uai` and `.uai.evid`.
        #[arg(long, value_name = "DIR")]
        per_partition: Option<PathBuf>,
        /// Largest partition core (with `--per-partition`).
        #[arg(long, default_value_t = partition::PartitionParams::default().max_segments)]
        max_segments: usize,
        /// Output evidence (observed features and relations).
        #[arg(long)]
        evidence: Option<PathBuf>,
        /// Keep interval CPTs (lintel's `CREDAL` UAI extension) instead of
        /// exporting a credal model at the centres of its intervals.
        #[arg(long)]
        credal: bool,
        /// Also assert the map's labels (evidence on SegType).
        #[arg(long)]
        with_labels: bool,
    },
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match args.command {
        Command::Check { files } => check(&files),
        Command::Ground {
            model,
            segments,
            scale,
            uai,
            per_partition,
            max_segments,
            evidence,
            credal,
            with_labels,
        } => {
            if let Some(uai) = &uai {
                ground(
                    &model,
                    &segments,
                    scale,
                    uai,
                    evidence.as_deref(),
                    credal,
                    with_labels,
                )?;
            }
            if let Some(dir) = &per_partition {
                ground_partitions(&model, &segments, scale, dir, max_segments, credal)?;
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn check(files: &[PathBuf]) -> anyhow::Result<ExitCode> {
    let mut failed = false;
    for f in files {
        match cralc::load_ontology(f) {
            Ok(o) => print!("{}", summary(f, &o)),
            Err(errs) => {
                failed = true;
                for e in &errs.0 {
                    eprintln!("{e}");
                }
                eprintln!("{}: {} error(s)", f.display(), errs.0.len());
            }
        }
    }
    Ok(if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// A human-readable summary of a checked ontology.
pub fn summary(path: &Path, o: &Ontology) -> String {
    let mut concepts = Vec::new();
    let mut partitions = Vec::new();
    let mut features = Vec::new();
    for n in &o.nodes {
        let sort = &o.sorts[n.sort];
        match &n.kind {
            NodeKind::Boolean => {
                let how = if n.definition.is_some() {
                    " (defined)"
                } else if n.observed {
                    " (observed)"
                } else {
                    ""
                };
                concepts.push(format!("{}: {sort}{how}", n.name));
            }
            NodeKind::Partition => {
                partitions.push(format!("{}: {sort} = {{{}}}", n.name, n.values.join(", ")))
            }
            NodeKind::Feature {
                attribute,
                bins,
                smooth,
            } => features.push(format!(
                "{}: {sort} <- \"{attribute}\", {} bins{}",
                n.name,
                bins.count(),
                match smooth {
                    Some(k) => format!(
                        ", learned with a {}kernel of width {}",
                        if k.log { "log-scale " } else { "" },
                        k.width
                    ),
                    None => String::new(),
                }
            )),
        }
    }
    let roles: Vec<String> = o
        .roles
        .iter()
        .map(|r| {
            let mut s = format!("{}: {} -> {}", r.name, o.sorts[r.domain], o.sorts[r.range]);
            if r.functional {
                s.push_str(" functional");
            }
            if r.observed {
                s.push_str(" observed");
            }
            s
        })
        .collect();
    let mut s = format!("{}: ok\n", path.display());
    for (what, items, sep) in [
        ("sorts", &o.sorts, ", "),
        ("concepts", &concepts, "; "),
        ("partitions", &partitions, "; "),
        ("features", &features, "; "),
        ("roles", &roles, "; "),
    ] {
        s.push_str(&format!(
            "  {what} ({}): {}\n",
            items.len(),
            items.join(sep)
        ));
    }
    s.push_str(&format!("  assessments: {}\n", o.assessment_count()));
    s.push_str(&format!(
        "  credal: {}\n",
        if o.is_credal() {
            "yes (interval probabilities)"
        } else {
            "no (precise)"
        }
    ));
    s.push_str(&format!(
        "  parameters to learn: {}\n",
        if o.has_unlearned() {
            "yes (a template: run lintel train)"
        } else {
            "none"
        }
    ));
    s
}

/// A segment map as an ABox (without labels) and its labels.
pub(crate) fn map_abox(
    path: &Path,
    scale: f64,
) -> anyhow::Result<(cralc::ABox, Vec<Option<Label>>)> {
    let map = recordings::segment_map::read_segment_map(path, scale)
        .with_context(|| format!("reading segment map {}", path.display()))?;
    let segments: Vec<geometry::Segment> = map.segments.iter().map(|r| r.segment).collect();
    let labels: Vec<Option<Label>> = map.segments.iter().map(|r| r.label).collect();
    let groups = map.group_ids();
    let fm = features::build_features_grouped(
        &segments,
        Some(&groups),
        &features::FeatureParams::default(),
    );
    Ok((abox::segment_map_abox(&segments, &fm), labels))
}

fn ground(
    model: &Path,
    segments: &Path,
    scale: f64,
    uai: &Path,
    evidence: Option<&Path>,
    credal: bool,
    with_labels: bool,
) -> anyhow::Result<ExitCode> {
    let onto = cralc::load_ontology(model)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("checking model {}", model.display()))?;
    let (mut ab, labels) = map_abox(segments, scale)?;
    if with_labels {
        abox::add_labels(&mut ab, &labels);
    }
    let g = cralc::ground_ontology(&onto, &ab.restricted_to(&onto))
        .with_context(|| format!("grounding {} over {}", model.display(), segments.display()))?;
    let net = if g.network.is_credal() && !credal {
        eprintln!("warning: {} is credal; exporting the centres of its intervals (use --credal to keep them)", model.display());
        g.precise_at_centre()
    } else {
        g.network.clone()
    };
    write_whole(uai, |out| Ok(inference::uai::write_uai(&net, out)?))?;
    if let Some(ev) = evidence {
        write_whole(ev, |out| {
            Ok(inference::uai::write_evidence(&g.evidence, out)?)
        })?;
    }
    let segs = labels.len();
    println!(
        "{}: {} segments -> {} variables, {} factors, {} observed{}",
        uai.display(),
        segs,
        net.variables.len(),
        net.factors.len(),
        g.evidence.len(),
        if net.is_credal() { " (credal)" } else { "" }
    );
    Ok(ExitCode::SUCCESS)
}

/// One UAI network (and evidence) per corridor partition of the map, each
/// grounded over its core and halo with the features the map workers get
/// (the wire encoding of the partitioner, decoded as a worker decodes it).
fn ground_partitions(
    model: &Path,
    segments: &Path,
    scale: f64,
    dir: &Path,
    max_segments: usize,
    credal: bool,
) -> anyhow::Result<()> {
    use feature_records::codec::decode;
    use feature_records::{partition_records, RecordIndex};
    let onto = cralc::load_ontology(model)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("checking model {}", model.display()))?;
    let map = recordings::segment_map::read_segment_map(segments, scale)
        .with_context(|| format!("reading segment map {}", segments.display()))?;
    let segs: Vec<geometry::Segment> = map.segments.iter().map(|r| r.segment).collect();
    // The same features and records as the pipeline's feature builder.
    let (fm, records) = feature_records::codec::segment_map_records(&segs);
    let plan = partition::plan_partitions(
        &fm,
        &segs,
        &partition::PartitionParams {
            max_segments,
            ..Default::default()
        },
    );
    let index = RecordIndex::new(&records);
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut variables = 0;
    for p in &plan.partitions {
        let decoded = decode(&partition_records(&records, &index, &p.core, &p.halo));
        // As the map worker grounds it, with every observed variable kept
        // (the worker folds the observed leaves into factors: the same MAP).
        let g = labelling::classify::ground_map(&onto, &decoded.geometry(), &decoded.features)
            .with_context(|| format!("grounding {} over partition {}", model.display(), p.id))?;
        let net = if g.network.is_credal() && !credal {
            g.precise_at_centre()
        } else {
            g.network.clone()
        };
        let path = dir.join(format!("partition-{:04}.uai", p.id));
        write_whole(&path, |out| Ok(inference::uai::write_uai(&net, out)?))?;
        let ev = dir.join(format!("partition-{:04}.uai.evid", p.id));
        write_whole(&ev, |out| {
            Ok(inference::uai::write_evidence(&g.evidence, out)?)
        })?;
        variables += net.variables.len();
    }
    println!(
        "{}: {} partitions of {} segments -> {} networks, {} variables in all",
        dir.display(),
        plan.partitions.len(),
        segs.len(),
        plan.partitions.len(),
        variables
    );
    Ok(())
}

/// Write `path` whole or not at all (a temporary file beside it, synced and
/// renamed); the filler's errors name the file.
fn write_whole(
    path: &std::path::Path,
    fill: impl FnOnce(&mut whole_file::WholeFile) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    whole_file::write_with(path, |f| {
        fill(f).with_context(|| format!("writing {}", path.display()))
    })
}
