use std::process::ExitCode;

/// Removes what dead runs left in shared memory. A live run is never touched:
/// a run's launcher holds an `flock` on `/dev/shm/<prefix>launcher.lock`
/// while it runs, and only runs whose lock is free count as dead. That holds
/// across PID namespaces (containers sharing `/dev/shm`, `unshare -p`),
/// where a pid means nothing.
#[derive(clap::Args)]
pub struct Args {
    /// Also remove the files of this run prefix: one without a lock file (a
    /// run of an older lintel); never a run whose lock is held.
    #[arg(long)]
    pub prefix: Option<String>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut removed = crate::launch::run::clean_stale_runs(true);
    for (p, alive) in bus::ipc::run_prefixes() {
        if alive.is_none() && args.prefix.as_deref() != Some(p.as_str()) {
            eprintln!(
                "lintel: run '{p}' has no lock file ({}): it may be alive, so it is kept; `lintel clean --prefix {p}` removes it",
                bus::ipc::lock_path(&p).display()
            );
        }
    }
    if let Some(p) = &args.prefix {
        if !p.starts_with("lintel_") {
            anyhow::bail!("'{p}' is not a lintel run prefix (they start with 'lintel_')");
        }
        if bus::ipc::run_is_alive(p) == Some(true) {
            anyhow::bail!(
                "run '{p}' is alive: a process holds its lock {} (`fuser {}` names it)",
                bus::ipc::lock_path(p).display(),
                bus::ipc::lock_path(p).display()
            );
        }
        removed += bus::ipc::remove_run_files(p);
    }
    println!("removed {removed} files");
    Ok(ExitCode::SUCCESS)
}
