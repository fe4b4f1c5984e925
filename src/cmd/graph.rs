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
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let m = manifest::load_manifest(&args.file, crate::launch::services::CATALOGUE)
        .with_context(|| format!("cannot draw {}", args.file.display()))?;
    let text = match args.format {
        Format::Mermaid => m.to_mermaid(),
        Format::Dot => m.to_dot(),
    };
    print!("{text}");
    Ok(ExitCode::SUCCESS)
}
