//! `lintel bench soak`: a long looped replay, its memory and shared memory
//! over time, and what was dropped at the end.

use std::path::PathBuf;
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
#[derive(clap::Args)]
pub struct SoakArgs {
    /// Recording replayed in a loop.
    #[arg(long, default_value = "recordings/office.mcap")]
    pub recording: PathBuf,
    /// How long to replay, seconds.
    #[arg(long, default_value_t = 300)]
    pub seconds: u64,
    /// Replay rate (0 = as fast as possible).
    #[arg(long, default_value_t = 0.0)]
    pub rate: f64,
    /// Map workers.
    #[arg(long, default_value_t = 2)]
    pub workers: usize,
    /// Seconds between two samples.
    #[arg(long, default_value_t = 10)]
    pub every: u64,
    /// Also write the table as markdown to this file.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
}

/// The process and all its descendants.
fn process_tree(root: u32) -> Vec<u32> {
    let mut parent_of = Vec::new();
    if let Ok(entries) = std::fs::read_dir("/proc") {
        for e in entries.flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
                continue;
            };
            // pid (comm) state ppid ...
            if let Some(ppid) = stat
                .rfind(')')
                .and_then(|c| stat[c + 2..].split_whitespace().nth(1))
                .and_then(|v| v.parse::<u32>().ok())
            {
                parent_of.push((pid, ppid));
            }
        }
    }
    let mut tree = vec![root];
    let mut i = 0;
    while i < tree.len() {
        let p = tree[i];
        tree.extend(parent_of.iter().filter(|(_, pp)| *pp == p).map(|(c, _)| *c));
        i += 1;
    }
    tree
}

/// How many files a run has in shared memory and iceoryx2's directory, and their size on disk.
fn run_files(prefix: &str) -> (usize, u64) {
    use std::os::unix::fs::MetadataExt;
    let files = bus::ipc::run_files(prefix);
    let bytes = files
        .iter()
        .filter_map(|p| std::fs::symlink_metadata(p).ok())
        .map(|m| m.blocks() * 512)
        .sum();
    (files.len(), bytes)
}

pub fn run_soak(a: SoakArgs) -> anyhow::Result<ExitCode> {
    let exe = std::env::current_exe().context("locating the lintel executable")?;
    let tmp = super::bench::tempdir()?;
    let out = tmp.join("soak");
    let mut child = Command::new(&exe)
        .arg("run")
        .arg("--recording")
        .arg(&a.recording)
        .args(["--rate", &a.rate.to_string(), "--loop", "-q"])
        .args(["--workers", &a.workers.to_string(), "--out"])
        .arg(&out)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .context("starting lintel run")?;
    let launcher = child.id();
    let prefix = format!("lintel_{launcher}_");
    let start = Instant::now();
    let mut rows: Vec<(f64, usize, u64, usize, u64)> = Vec::new();
    eprintln!(
        "soak: replaying {} in a loop for {} s...",
        a.recording.display(),
        a.seconds
    );
    while start.elapsed() < Duration::from_secs(a.seconds) {
        std::thread::sleep(Duration::from_secs(a.every.max(1)));
        if let Some(st) = child.try_wait()? {
            bail!("the run ended early ({st})");
        }
        let tree = process_tree(launcher);
        let pss: u64 = tree
            .iter()
            .filter_map(|&p| crate::launch::supervisor::pss_kib(p))
            .sum();
        let (files, bytes) = run_files(&prefix);
        rows.push((start.elapsed().as_secs_f64(), tree.len(), pss, files, bytes));
        eprintln!(
            "soak: {:>5.0} s  {} processes  {:.0} MiB  {} run files",
            start.elapsed().as_secs_f64(),
            tree.len(),
            pss as f64 / 1024.0,
            files
        );
    }
    // SAFETY: plain syscall to our own child.
    unsafe { libc::kill(launcher as i32, libc::SIGINT) };
    let output = child.wait_with_output()?;
    let stats = super::bench::read_run_stats(&out.join("latest"))?;
    let dropped: u64 = stats.iter().map(|s| s.dropped()).sum();
    let scans: u64 = stats
        .iter()
        .find(|s| s.instance_id.starts_with("scan-reader"))
        .and_then(|s| s.outputs.get("scans").map(|p| p.batches))
        .unwrap_or(0);
    let left = run_files(&prefix).0;
    let mut t = format!(
        "Looped replay of `{}` at `--rate {}` with {} workers for {} s, sampled every {} s; load after: {}\n\n",
        a.recording.display(),
        a.rate,
        a.workers,
        a.seconds,
        a.every,
        super::bench::load_average()
    );
    t.push_str("| time s | processes | memory of the run (PSS) MiB | run files (shm + iceoryx2) | their size MiB |\n|---:|---:|---:|---:|---:|\n");
    for (s, n, pss, files, bytes) in &rows {
        t.push_str(&format!(
            "| {s:.0} | {n} | {:.0} | {files} | {:.1} |\n",
            *pss as f64 / 1024.0,
            *bytes as f64 / (1024.0 * 1024.0)
        ));
    }
    let half = rows.len() / 2;
    let mean = |r: &[(f64, usize, u64, usize, u64)]| {
        r.iter().map(|x| x.2 as f64).sum::<f64>() / r.len().max(1) as f64 / 1024.0
    };
    t.push_str(&format!(
        "\nMemory, mean of the first / second half of the samples: {:.0} / {:.0} MiB; run files {}–{}; scans replayed {scans}; batches dropped {dropped}; exit {} after SIGINT; run files left after the stop: {left}.\n",
        mean(&rows[..half]),
        mean(&rows[half..]),
        rows.iter().map(|r| r.3).min().unwrap_or(0),
        rows.iter().map(|r| r.3).max().unwrap_or(0),
        output.status.code().unwrap_or(-1),
    ));
    print!("{t}");
    if let Some(path) = &a.markdown {
        std::fs::write(path, &t).with_context(|| format!("writing {}", path.display()))?;
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(if dropped == 0 && left == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(3)
    })
}
