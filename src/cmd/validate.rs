//! `lintel validate FILE`: check a manifest and report every problem.

use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// The manifest to check (e.g. launch/default.toml).
    pub file: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match manifest::load_manifest(&args.file, crate::launch::services::CATALOGUE) {
        Ok(m) => {
            // Binaries as `lintel run` would start them: an explicit path
            // that is not there is a problem of the manifest; a service not
            // built yet is one of the build, said but not failed on.
            let exe_dir = std::env::current_exe()?
                .parent()
                .map(std::path::Path::to_path_buf)
                .unwrap_or_default();
            let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
            for p in manifest::check_replicas(&m, cpus) {
                eprintln!("warning: {p}");
            }
            let missing = manifest::check_binaries(&m, &exe_dir);
            let mut errors = 0;
            if let Err(e) = crate::launch::run::remote_options(&m, None, None, None) {
                errors += 1;
                eprintln!("{e}");
            }
            for p in &missing {
                if p.field.as_deref() == Some("path") {
                    errors += 1;
                    eprintln!("{p}");
                } else {
                    eprintln!("warning: {p}");
                }
            }
            if errors > 0 {
                eprintln!("{errors} problem{}", if errors == 1 { "" } else { "s" });
                return Ok(ExitCode::from(1));
            }
            println!("ok: {} nodes, {} edges", m.nodes.len(), m.edges().len());
            Ok(ExitCode::SUCCESS)
        }
        Err(errors) => {
            for p in &errors.problems {
                eprintln!("{p}");
            }
            let n = errors.problems.len();
            eprintln!("{n} problem{}", if n == 1 { "" } else { "s" });
            Ok(ExitCode::from(1))
        }
    }
}
