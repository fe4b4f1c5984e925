//! `lintel bench hang`: the cost of a map worker that hangs mid-run.
//!
//! The same `lintel run` on a simulated campus, alternated: fault-free, then
//! with one map worker stopped by SIGSTOP once the run is `--stop-at` of the
//! way through (measured on the fault-free run just before). The stopped
//! worker's partitions go to the other worker at their deadline, the
//! launcher kills and restarts the silent one, and the labels must be
//! byte-identical. The figure is the hung run's wall time as a multiple of
//! the fault-free run's, pair by pair.

use std::path::Path;
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};

#[derive(clap::Args)]
pub struct HangArgs {
    /// Campus size, in segments (approximate: the simulator builds whole corridors).
    #[arg(long, default_value_t = 100_000)]
    pub segments: usize,
    /// Map workers.
    #[arg(long, default_value_t = 2)]
    pub workers: usize,
    /// Pairs of runs (fault-free, hung).
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// When to stop a worker, as a fraction of the fault-free run's wall time.
    #[arg(long, default_value_t = 0.5)]
    pub stop_at: f64,
    #[command(flatten)]
    pub campus: super::bench_scale::CampusArgs,
}

struct Pair {
    clean_s: f64,
    hung_s: f64,
    identical: bool,
    redispatched: u64,
    stalled: u64,
    killed: u64,
    restarts: u32,
}

/// Children of `pid` whose command name starts with `prefix`.
fn children_named(pid: u32, prefix: &str) -> Vec<u32> {
    let Ok(text) = std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children")) else {
        return Vec::new();
    };
    text.split_whitespace()
        .filter_map(|c| c.parse::<u32>().ok())
        .filter(|c| {
            std::fs::read_to_string(format!("/proc/{c}/comm"))
                .is_ok_and(|comm| comm.trim().starts_with(prefix))
        })
        .collect()
}

fn counter(stats: &[bus::NodeStats], node: &str, name: &str) -> u64 {
    stats
        .iter()
        .filter(|s| s.instance_id.starts_with(node))
        .filter_map(|s| s.counters.get(name).copied())
        .sum()
}

pub fn run_hang(a: HangArgs) -> anyhow::Result<ExitCode> {
    let exe = std::env::current_exe().context("locating the lintel executable")?;
    let tmp = super::bench::tempdir()?;
    let maps_dir = a.campus.maps_dir_in(&tmp)?;
    let map = super::bench::simulated_campus(&exe, &maps_dir, a.segments)?;
    let command = |out: &Path| {
        let mut cmd = Command::new(&exe);
        cmd.arg("run").arg("--segments").arg(&map);
        cmd.args(["--workers", &a.workers.to_string(), "-q", "--out"])
            .arg(out);
        if let Some(m) = &a.campus.model {
            cmd.arg("--model").arg(m);
        }
        cmd.stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        cmd
    };
    let load_before = super::bench::load_average();
    let mut pairs = Vec::new();
    for r in 0..a.repeats {
        let clean = tmp.join(format!("clean-{r}"));
        eprintln!("hang: pair {}/{}: fault-free run...", r + 1, a.repeats);
        let t = Instant::now();
        let o = command(&clean).output().context("running lintel run")?;
        let clean_s = t.elapsed().as_secs_f64();
        if !o.status.success() {
            bail!(
                "the fault-free run failed with {}: {}",
                o.status,
                String::from_utf8_lossy(&o.stderr).trim()
            );
        }
        let reference = std::fs::read(clean.join("latest/labels.json"))
            .context("reading the fault-free labels")?;

        eprintln!(
            "hang: pair {}/{}: a worker stopped at {:.1} s...",
            r + 1,
            a.repeats,
            clean_s * a.stop_at
        );
        let hung = tmp.join(format!("hung-{r}"));
        let t = Instant::now();
        let mut child = command(&hung).spawn().context("running lintel run")?;
        let launcher = child.id();
        let mut err = child.stderr.take().expect("piped");
        let reader = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = std::io::Read::read_to_string(&mut err, &mut s);
            s
        });
        let stop_at = Duration::from_secs_f64(clean_s * a.stop_at);
        std::thread::sleep(stop_at.saturating_sub(t.elapsed()));
        let victim = children_named(launcher, "map-worker").first().copied();
        let Some(victim) = victim else {
            let _ = child.kill();
            bail!(
                "no map worker running {:.1} s into the run",
                t.elapsed().as_secs_f64()
            );
        };
        // SAFETY: plain syscall on a child of our child.
        unsafe { libc::kill(victim as i32, libc::SIGSTOP) };
        let status = child.wait().context("waiting for lintel run")?;
        let hung_s = t.elapsed().as_secs_f64();
        let stderr = reader.join().unwrap_or_default();
        if !status.success() {
            bail!(
                "the run with a hung worker failed with {status}: {}",
                stderr.trim()
            );
        }
        let got = std::fs::read(hung.join("latest/labels.json"))
            .context("reading the labels of the run with a hung worker")?;
        let stats = super::bench::read_run_stats(&hung.join("latest"))?;
        let restarts = stderr.matches("restarting it now").count() as u32;
        pairs.push(Pair {
            clean_s,
            hung_s,
            identical: got == reference,
            redispatched: counter(&stats, "partitioner", "deadline_redispatched"),
            stalled: counter(&stats, "partitioner", "stalled_workers"),
            killed: counter(&stats, "lintel-launcher", "stalled_kills"),
            restarts,
        });
        let _ = std::fs::remove_dir_all(&clean);
        let _ = std::fs::remove_dir_all(&hung);
    }
    let segments = std::fs::read_to_string(&map)
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0);
    let mut t = format!(
        "A map worker stopped (SIGSTOP) {:.0} % into the run, {segments}-segment simulated campus, {} workers, fault-free and hung runs alternated; load before: {load_before}, after: {}\n\n",
        a.stop_at * 100.0,
        a.workers,
        super::bench::load_average()
    );
    t.push_str("| pair | fault-free s | hung s | hung / fault-free | labels identical | sent again at a deadline | reported stalled | killed by the launcher | restarted |\n");
    t.push_str("|---:|---:|---:|---:|:---:|---:|---:|---:|---:|\n");
    for (i, p) in pairs.iter().enumerate() {
        t.push_str(&format!(
            "| {} | {:.2} | {:.2} | **{:.2}×** | {} | {} | {} | {} | {} |\n",
            i + 1,
            p.clean_s,
            p.hung_s,
            p.hung_s / p.clean_s,
            if p.identical { "yes" } else { "**no**" },
            p.redispatched,
            p.stalled,
            p.killed,
            p.restarts
        ));
    }
    let mut ratios: Vec<f64> = pairs.iter().map(|p| p.hung_s / p.clean_s).collect();
    ratios.sort_by(f64::total_cmp);
    let worst = ratios.last().copied().unwrap_or(f64::NAN);
    let median = ratios.get(ratios.len() / 2).copied().unwrap_or(f64::NAN);
    let all_identical = pairs.iter().all(|p| p.identical);
    t.push_str(&format!(
        "\nmedian {median:.2}×, worst {worst:.2}× (target ≤ 1.5×: {}); labels identical in {} of {} pairs\n",
        if worst <= 1.5 {
            "met"
        } else if median <= 1.5 {
            "met by the median, not by the worst pair"
        } else {
            "not met"
        },
        pairs.iter().filter(|p| p.identical).count(),
        pairs.len()
    ));
    print!("{t}");
    if let Some(p) = &a.campus.markdown {
        std::fs::write(p, &t).with_context(|| format!("writing {}", p.display()))?;
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(if all_identical {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
