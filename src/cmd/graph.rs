//! `lintel graph FILE [--format mermaid|dot]`: print the process graph.

use anyhow::Context as _;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum Format {
    Mermaid,
    Dot,
}

#[derive(clap::Args)]
pub struct Args {
    /// The manifest to draw (e.g. launch/default.toml).
    pub file: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value = "mermaid")]
    pub format: Format,
    /// Also draw the remote workers that joined this run (a run directory,
    /// e.g. `out/latest`), beside the map workers.
    #[arg(long, value_name = "RUN_DIR")]
    pub run: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let m = manifest::load_manifest(&args.file, crate::launch::services::CATALOGUE)
        .with_context(|| format!("cannot draw {}", args.file.display()))?;
    let extras = match &args.run {
        Some(dir) => remote_workers(&m, dir)?,
        None => Vec::new(),
    };
    let text = match args.format {
        Format::Mermaid => m.to_mermaid_with(&extras),
        Format::Dot => m.to_dot_with(&extras),
    };
    print!("{text}");
    Ok(ExitCode::SUCCESS)
}

/// The remote workers a run's gateway listed, as nodes drawn like the map
/// workers (none when the run took no remote worker).
fn remote_workers(
    m: &manifest::Manifest,
    dir: &std::path::Path,
) -> anyhow::Result<Vec<manifest::ExtraNode>> {
    if !dir.is_dir() {
        anyhow::bail!("{} is not a run directory", dir.display());
    }
    let path = dir.join(remote_gateway::WORKERS_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let workers: Vec<remote_gateway::RemoteWorker> =
        serde_json::from_str(&text).with_context(|| format!("reading {}", path.display()))?;
    let like = crate::launch::plan::answering_node(m).ok_or_else(|| {
        anyhow::anyhow!(
            "{} has no map workers to draw the remote ones beside",
            m.file.display()
        )
    })?;
    Ok(workers
        .iter()
        .map(|w| manifest::ExtraNode {
            label: format!(
                "remote worker {}\nin slot {}: {}, {} partitions",
                &w.id[..8.min(w.id.len())],
                w.slot,
                w.state,
                w.partitions
            ),
            like: like.clone(),
        })
        .collect())
}
