//! `lintel bench remote`: a map worker on another host (a network namespace
//! joined by a veth pair, when this runs as root; loopback otherwise)
//! against a local one, on the same campus, alternated; the bytes on the
//! wire per partition; a link cut mid-run; and how soon a worker that joins
//! a running run gets its first partition.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

#[derive(clap::Args)]
pub struct RemoteArgs {
    /// Campus size, in segments (approximate: whole corridors).
    #[arg(long, default_value_t = 100_000)]
    pub segments: usize,
    /// Alternated pairs: 2 local workers, then 1 local + 1 remote (the order
    /// swapped every other pair).
    #[arg(long, default_value_t = 3)]
    pub pairs: usize,
    /// Where the generated campus map is kept (reused when present).
    #[arg(long)]
    pub maps_dir: Option<PathBuf>,
    /// Use loopback even when network namespaces could be made.
    #[arg(long)]
    pub loopback: bool,
    /// Also write the table as markdown to this file.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
}

/// The worker's side: a namespace with a veth pair to this one, or loopback.
struct Link {
    ns: Option<String>,
    host_link: String,
    addr: String,
}

impl Link {
    fn new(loopback: bool) -> Result<Link> {
        let root = unsafe { libc::geteuid() } == 0;
        if loopback || !root {
            return Ok(Link {
                ns: None,
                host_link: String::new(),
                addr: "127.0.0.1".into(),
            });
        }
        let pid = std::process::id() % 100_000;
        let (ns, vh, vw) = (
            format!("lintel-bench{pid}"),
            format!("lbh{pid}"),
            format!("lbw{pid}"),
        );
        let link = Link {
            ns: Some(ns.clone()),
            host_link: vh.clone(),
            addr: "10.214.0.1".into(),
        };
        ip(&["netns", "add", &ns])?;
        ip(&["link", "add", &vh, "type", "veth", "peer", "name", &vw])?;
        ip(&["link", "set", &vw, "netns", &ns])?;
        ip(&["addr", "add", "10.214.0.1/30", "dev", &vh])?;
        ip(&["-n", &ns, "addr", "add", "10.214.0.2/30", "dev", &vw])?;
        ip(&["link", "set", &vh, "up"])?;
        ip(&["-n", &ns, "link", "set", &vw, "up"])?;
        ip(&["-n", &ns, "link", "set", "lo", "up"])?;
        Ok(link)
    }

    fn describe(&self) -> String {
        match &self.ns {
            Some(ns) => format!("the remote worker in network namespace `{ns}`, over a veth pair"),
            None => {
                "the remote worker over loopback (`--loopback`, or not root: no namespaces)".into()
            }
        }
    }

    fn worker(&self, exe: &Path, endpoint: &str) -> Command {
        let mut c = match &self.ns {
            Some(ns) => {
                let mut c = Command::new("ip");
                c.args(["netns", "exec", ns]).arg(exe);
                c
            }
            None => Command::new(exe),
        };
        c.args(["worker", "--connect", endpoint, "--wait", "120"]);
        c
    }

    fn set(&self, up: bool) -> Result<()> {
        if self.ns.is_some() {
            ip(&[
                "link",
                "set",
                &self.host_link,
                if up { "up" } else { "down" },
            ])?;
        }
        Ok(())
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        if let Some(ns) = &self.ns {
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
        }
    }
}

fn ip(args: &[&str]) -> Result<()> {
    let o = Command::new("ip")
        .args(args)
        .output()
        .context("running ip")?;
    if !o.status.success() {
        bail!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr).trim()
        );
    }
    Ok(())
}

struct RunFigures {
    wall_s: f64,
    labels: Vec<u8>,
    stats: Vec<bus::NodeStats>,
    stderr: String,
}

fn counter(stats: &[bus::NodeStats], name: &str) -> u64 {
    stats.iter().filter_map(|s| s.counters.get(name)).sum()
}

/// `lintel run` on `map` with `local` workers and, with `listen`, one
/// remote slot; `during` is called with the run's stderr lines as they come.
fn run_once(
    exe: &Path,
    map: &Path,
    out: &Path,
    local: usize,
    listen: Option<&str>,
    mut during: impl FnMut(&str, Instant),
) -> Result<RunFigures> {
    let _ = std::fs::remove_dir_all(out);
    let mut cmd = Command::new(exe);
    cmd.arg("run").arg("--segments").arg(map);
    cmd.args(["--workers", &local.to_string(), "-q", "--out"])
        .arg(out);
    if let Some(ep) = listen {
        cmd.args(["--listen", ep, "--remote-slots", "1"]);
    }
    let start = Instant::now();
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .context("running lintel run")?;
    let mut stderr = String::new();
    for line in BufReader::new(child.stderr.take().unwrap())
        .lines()
        .map_while(Result::ok)
    {
        during(&line, start);
        stderr.push_str(&line);
        stderr.push('\n');
    }
    let status = child.wait()?;
    let wall_s = start.elapsed().as_secs_f64();
    if !status.success() {
        bail!("lintel run failed with {status}: {}", stderr.trim());
    }
    let dir = out.join("latest");
    Ok(RunFigures {
        wall_s,
        labels: std::fs::read(dir.join("labels.json")).context("reading labels.json")?,
        stats: super::bench::read_run_stats(&dir)?,
        stderr,
    })
}

fn finish_worker(mut w: Child) -> Result<String> {
    let start = Instant::now();
    while w.try_wait()?.is_none() {
        if start.elapsed() > Duration::from_secs(30) {
            let _ = w.kill();
            bail!("the remote worker did not exit after the run");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = w.wait_with_output()?;
    Ok(format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    ))
}

fn spawn_worker(link: &Link, exe: &Path, endpoint: &str) -> Result<Child> {
    link.worker(exe, endpoint)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .context("starting lintel worker")
}

/// The milliseconds after `what` in the worker's output.
fn millis_after(out: &str, what: &str) -> Option<f64> {
    out.lines().find_map(|l| {
        let rest = &l[l.find(what)? + what.len()..];
        rest.split_whitespace().next()?.parse().ok()
    })
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

pub fn run_remote(a: RemoteArgs) -> Result<ExitCode> {
    let exe = std::env::current_exe().context("locating the lintel executable")?;
    let tmp = super::bench::tempdir()?;
    let maps_dir = a.maps_dir.clone().unwrap_or_else(|| tmp.join("maps"));
    std::fs::create_dir_all(&maps_dir)?;
    let map = super::bench::simulated_campus(&exe, &maps_dir, a.segments)?;
    let link = Link::new(a.loopback)?;
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0")?;
        l.local_addr()?.port()
    };
    let endpoint = format!("tcp/{}:{port}", link.addr);
    let load_before = super::bench::load_average();
    let (mut local_s, mut remote_s) = (Vec::new(), Vec::new());
    let mut reference: Option<Vec<u8>> = None;
    let mut identical = true;
    let (mut wire, mut in_memory, mut remote_parts, mut all_parts) = (0u64, 0u64, 0u64, 0u64);
    for pair in 0..a.pairs.max(1) {
        for remote_first in [pair % 2 == 1, pair % 2 == 0] {
            if remote_first {
                eprintln!("bench remote: pair {}: 1 local + 1 remote worker", pair + 1);
                let w = spawn_worker(&link, &exe, &endpoint)?;
                let r = run_once(
                    &exe,
                    &map,
                    &tmp.join("remote"),
                    1,
                    Some(&endpoint),
                    |_, _| {},
                );
                let said = finish_worker(w)?;
                let r = r?;
                if !said.contains("classified") || said.contains("classified 0 partition") {
                    bail!("the remote worker got no work: {said}");
                }
                remote_s.push(r.wall_s);
                wire += counter(&r.stats, "wire_bytes_out");
                in_memory += counter(&r.stats, "partition_bytes");
                let slot = r
                    .stats
                    .iter()
                    .filter(|s| s.counters.contains_key("workers_joined"));
                remote_parts += slot
                    .filter_map(|s| s.counters.get("partitions"))
                    .sum::<u64>();
                all_parts += counter(&r.stats, "dispatched");
                identical &= reference.get_or_insert_with(|| r.labels.clone()) == &r.labels;
            } else {
                eprintln!("bench remote: pair {}: 2 local workers", pair + 1);
                let r = run_once(&exe, &map, &tmp.join("local"), 2, None, |_, _| {})?;
                local_s.push(r.wall_s);
                identical &= reference.get_or_insert_with(|| r.labels.clone()) == &r.labels;
            }
        }
    }
    let (local_med, remote_med) = (median(&mut local_s), median(&mut remote_s));
    let share = remote_parts as f64 / all_parts.max(1) as f64;

    // The cable pulled when the fault-free run is 40 % done.
    eprintln!("bench remote: the link cut mid-run");
    let cut_at = 0.4 * remote_med;
    let w = spawn_worker(&link, &exe, &endpoint)?;
    let worker_pid = w.id() as i32;
    let mut cut_done = false;
    let mut cut_err = None;
    let cut = run_once(
        &exe,
        &map,
        &tmp.join("cut"),
        1,
        Some(&endpoint),
        |line, start| {
            // Lines come as the run goes; the first after the cut time cuts.
            if !cut_done && line.contains("takes slot") {
                let wait = Duration::from_secs_f64(cut_at).saturating_sub(start.elapsed());
                std::thread::sleep(wait);
                if link.ns.is_some() {
                    cut_err = link.set(false).err();
                } else {
                    // Over loopback there is no cable to pull: the worker dies.
                    // SAFETY: plain syscall to our own child.
                    unsafe { libc::kill(worker_pid, libc::SIGKILL) };
                }
                cut_done = true;
            }
        },
    );
    // Cut off, it hears the gateway is gone once the lease runs out (or it
    // was killed).
    let _ = finish_worker(w);
    link.set(true)?;
    let cut = cut?;
    if let Some(e) = cut_err {
        return Err(e);
    }
    identical &= reference.as_ref() == Some(&cut.labels);
    let extra = cut.wall_s - remote_med;
    // What the local worker alone needs for the remote worker's share of
    // the work after the cut, at the local worker's pace (the bound).
    let bound = (remote_med - cut_at) * share / (1.0 - share).max(1e-9);

    // A worker joining a run that is under way.
    eprintln!("bench remote: a worker joining mid-run");
    let mut joiner: Option<Child> = None;
    let join = run_once(
        &exe,
        &map,
        &tmp.join("join"),
        1,
        Some(&endpoint),
        |line, _| {
            if joiner.is_none() && line.contains("listening on") {
                // The gateway is up and the map being planned: join once
                // partitions are flowing (1.5 s in, about a third of the run).
                std::thread::sleep(Duration::from_millis(1500));
                joiner = spawn_worker(&link, &exe, &endpoint).ok();
            }
        },
    )?;
    let said = match joiner {
        Some(w) => finish_worker(w)?,
        None => bail!("the joining worker could not be started"),
    };
    identical &= reference.as_ref() == Some(&join.labels);
    let connect_ms = millis_after(&said, "given the model in");
    let first_ms = millis_after(&said, "first partition");
    let _ = join.stderr;

    let fmt_ms = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.1} ms"));
    let mut t = format!(
        "`lintel bench remote --segments {} --pairs {}`: {} segments, {}; load before: {load_before}, after: {}\n\n",
        a.segments,
        a.pairs,
        counter(&join.stats, "labelled").max(a.segments as u64),
        link.describe(),
        super::bench::load_average()
    );
    t.push_str("| figure | measured | target | |\n|---|---|---|---|\n");
    let ratio = local_med / remote_med;
    t.push_str(&format!(
        "| throughput, 1 local + 1 remote vs 2 local (median wall of {} alternated runs each) | {:.2}× ({:.2} s vs {:.2} s; the remote worker took {:.0} % of the partitions) | ≥ 0.9× | {} |\n",
        a.pairs,
        ratio,
        remote_med,
        local_med,
        share * 100.0,
        if ratio >= 0.9 { "met" } else { "**not met**" }
    ));
    let per_part = wire as f64 / in_memory.max(1) as f64;
    t.push_str(&format!(
        "| bytes on the wire per partition / its in-memory size | {per_part:.4}× ({} partitions, {:.1} MiB sent, {:.1} MiB in memory) | ≤ 1.2× | {} |\n",
        remote_parts,
        wire as f64 / (1u64 << 20) as f64,
        in_memory as f64 / (1u64 << 20) as f64,
        if per_part <= 1.2 { "met" } else { "**not met**" }
    ));
    t.push_str(&format!(
        "| link cut at {:.1} s: extra time over the fault-free run | {:.2} s (run {:.2} s) against a bound of {:.2} s (the remote share left, at the local pace) | ≤ the bound | {} |\n",
        cut_at,
        extra,
        cut.wall_s,
        bound,
        if extra <= bound { "met" } else { "**not met**" }
    ));
    let join_ms = connect_ms.zip(first_ms).map(|(c, f)| c + f);
    t.push_str(&format!(
        "| join latency: `lintel worker` starts connecting → its first partition arrives, joining 1.5 s after the gateway listens (partitions flowing) | {} (connected and given the model: {}; announced → first partition: {}) | < 100 ms | {} |\n",
        fmt_ms(join_ms),
        fmt_ms(connect_ms),
        fmt_ms(first_ms),
        match join_ms {
            Some(x) if x < 100.0 => "met",
            Some(_) => "**not met**",
            None => "not measured",
        }
    ));
    t.push_str(&format!(
        "| labels.json of every run (local, remote, cut, late join) | {} | identical | {} |\n",
        if identical { "identical" } else { "DIFFERENT" },
        if identical { "met" } else { "**not met**" }
    ));
    print!("{t}");
    if let Some(path) = &a.markdown {
        std::fs::write(path, &t).with_context(|| format!("writing {}", path.display()))?;
    }
    drop(link);
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(if identical {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
