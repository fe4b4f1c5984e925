//! `lintel bench ports`: what a node and its ports cost to open with the
//! run's iceoryx2 files in memory (`bus::ipc::root_dir`, the default) and
//! with them in a directory on the temp dir's file system (where iceoryx2
//! keeps them by default, `/tmp/iceoryx2/`), alternated in one run:
//! - in this process: the launcher's services, one node and `--ports`
//!   inputs, their CPU (this thread's) and wall time;
//! - whole runs of the default job (`lintel run --rate 0`), with and
//!   without `--foxglove` (the live view's two inputs): run wall, the
//!   nodes' CPU summed, the label aggregator's CPU.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::time::Instant;

use anyhow::{bail, Context};
use bus::{InputSpec, Node, NodeConfig, Transport};

#[derive(clap::Args)]
pub struct PortsArgs {
    /// Rounds of each setting, alternated.
    #[arg(long, default_value_t = 7)]
    rounds: usize,
    /// Inputs the in-process node opens per round.
    #[arg(long, default_value_t = 8)]
    ports: usize,
    /// The directory to compare with (default: a new one in the temp dir).
    #[arg(long)]
    disk_dir: Option<PathBuf>,
    /// The recording of the whole runs.
    #[arg(long, default_value = "recordings/office.mcap")]
    recording: PathBuf,
    /// Only the in-process part.
    #[arg(long)]
    skip_runs: bool,
}

/// This thread's CPU time, ns.
fn thread_cpu_ns() -> u64 {
    super::bench::clock_ns(libc::CLOCK_THREAD_CPUTIME_ID)
}

/// The file system `dir` is on, in words.
fn file_system(dir: &Path) -> String {
    let Ok(c) = std::ffi::CString::new(dir.as_os_str().as_encoded_bytes()) else {
        return "unknown".into();
    };
    // SAFETY: a zeroed statfs is valid; statfs fills it.
    let mut st: libc::statfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statfs(c.as_ptr(), &mut st) } != 0 {
        return "unknown".into();
    }
    match st.f_type as i64 {
        0x0102_1994 => "tmpfs (memory)".into(),
        0xef53 => "ext2/3/4 (disk)".into(),
        0x5846_5342 => "xfs (disk)".into(),
        0x9123_683e => "btrfs (disk)".into(),
        0x794c_7630 => "overlayfs".into(),
        t => format!("type {t:#x}"),
    }
}

/// One setting's measurements, ms.
#[derive(Default)]
struct Opened {
    services_cpu: Vec<f64>,
    node_cpu: Vec<f64>,
    node_wall: Vec<f64>,
    port_cpu: Vec<f64>,
    port_wall: Vec<f64>,
}

/// One figure of [`Opened`], per round.
type Column = fn(&Opened) -> &Vec<f64>;

/// One round in this process, with the run files in `root` (None: the default).
fn open_round(
    root: Option<&Path>,
    ports: usize,
    round: usize,
    into: &mut Opened,
) -> anyhow::Result<()> {
    // The bus reads the variable whenever it makes a config.
    match root {
        Some(r) => std::env::set_var(bus::ipc::ROOT_DIR_ENV, r),
        None => std::env::remove_var(bus::ipc::ROOT_DIR_ENV),
    }
    let prefix = bus::ipc::run_prefix(std::process::id(), &format!("ports{round}"));
    let c0 = thread_cpu_ns();
    let mut services = bus::ipc::RunServices::new(&prefix)?;
    for k in 0..ports {
        services.create_edge::<wire::Segments>(&format!("bench-producer/out{k}"))?;
    }
    services.create_wake("bench-consumer")?;
    into.services_cpu.push((thread_cpu_ns() - c0) as f64 / 1e6);
    let mut config = NodeConfig::new(
        "bench-consumer",
        0,
        1,
        Transport::Ipc {
            prefix: prefix.clone(),
        },
    );
    for k in 0..ports {
        config.inputs.insert(
            format!("in{k}"),
            InputSpec {
                service: format!("bench-producer/out{k}"),
                publishers: 1,
                live: false,
            },
        );
    }
    let (t, c) = (Instant::now(), thread_cpu_ns());
    let node = Node::from_config(config)?;
    into.node_wall.push(t.elapsed().as_secs_f64() * 1e3);
    into.node_cpu.push((thread_cpu_ns() - c) as f64 / 1e6);
    let mut inputs = Vec::with_capacity(ports);
    let (t, c) = (Instant::now(), thread_cpu_ns());
    for k in 0..ports {
        inputs.push(node.input::<wire::Segments>(&format!("in{k}"))?);
    }
    into.port_wall
        .push(t.elapsed().as_secs_f64() * 1e3 / ports as f64);
    into.port_cpu
        .push((thread_cpu_ns() - c) as f64 / 1e6 / ports as f64);
    drop(inputs);
    drop(node);
    drop(services);
    // What iceoryx2 leaves of a prefix (its management segment), as a run's
    // launcher removes it at the end.
    bus::ipc::remove_run_files(&prefix);
    Ok(())
}

/// One run of the default job; (wall s, the nodes' CPU ms, the aggregator's CPU ms).
fn run_once(
    exe: &Path,
    recording: &Path,
    root: Option<&Path>,
    foxglove: bool,
    out: &Path,
) -> anyhow::Result<(f64, f64, f64)> {
    let mut cmd = Command::new(exe);
    cmd.args(["run", "--quiet", "--rate", "0", "--recording"])
        .arg(recording)
        .arg("--out")
        .arg(out);
    if foxglove {
        cmd.args(["--foxglove", "127.0.0.1:0"]);
    }
    match root {
        Some(r) => cmd.env(bus::ipc::ROOT_DIR_ENV, r),
        None => cmd.env_remove(bus::ipc::ROOT_DIR_ENV),
    };
    let (output, wall) = super::bench::output_timed(&mut cmd)?;
    if !output.status.success() {
        bail!(
            "lintel run failed with {}: {}",
            output.status,
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    let dir = std::fs::canonicalize(out.join("latest"))
        .with_context(|| format!("the run directory in {}", out.display()))?;
    let stats = super::bench::read_run_stats(&dir)?;
    let nodes: u64 = stats
        .iter()
        .filter(|s| s.instance_id != "lintel-launcher")
        .map(|s| s.cpu_ns)
        .sum();
    let aggregator = stats
        .iter()
        .find(|s| s.instance_id == "label-aggregator")
        .map_or(0, |s| s.cpu_ns);
    std::fs::remove_dir_all(&dir).ok();
    Ok((wall, nodes as f64 / 1e6, aggregator as f64 / 1e6))
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    s.get(s.len() / 2).copied().unwrap_or(f64::NAN)
}

fn range(v: &[f64]) -> String {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    format!("{:.2} ({lo:.2}–{hi:.2})", median(v))
}

pub fn run_ports(a: PortsArgs) -> anyhow::Result<ExitCode> {
    if a.rounds == 0 || a.ports == 0 {
        eprintln!("lintel bench ports: --rounds and --ports must be at least 1");
        return Ok(ExitCode::from(2));
    }
    let memory = PathBuf::from(bus::ipc::root_dir());
    let tmp = super::bench::tempdir()?;
    let disk = match &a.disk_dir {
        Some(d) => d.clone(),
        None => {
            use std::os::unix::fs::DirBuilderExt;
            let d = tmp.join("iceoryx2");
            std::fs::DirBuilder::new()
                .mode(0o700)
                .recursive(true)
                .create(&d)
                .with_context(|| format!("creating {}", d.display()))?;
            d
        }
    };
    bus::ipc::ensure_root_dir()?;
    bus::ipc::check_private_dir(&disk)?;
    println!(
        "lintel bench ports: load average {}",
        super::bench::load_average()
    );
    println!(
        "  run files in memory: {} ({}); on the temp dir: {} ({})",
        memory.display(),
        file_system(&memory),
        disk.display(),
        file_system(&disk)
    );
    let (mut in_memory, mut on_disk) = (Opened::default(), Opened::default());
    for round in 0..a.rounds {
        open_round(None, a.ports, 2 * round, &mut in_memory)?;
        open_round(Some(&disk), a.ports, 2 * round + 1, &mut on_disk)?;
    }
    std::env::remove_var(bus::ipc::ROOT_DIR_ENV);
    println!(
        "\nIn this process, {} rounds each, alternated (ms; median (range)):",
        a.rounds
    );
    println!("| | run files in memory | on the temp dir | memory / temp dir |");
    println!("|---|---:|---:|---:|");
    let rows: [(&str, Column); 5] = [
        ("the launcher's services (CPU)", |o| &o.services_cpu),
        ("a node (CPU)", |o| &o.node_cpu),
        ("a node (wall)", |o| &o.node_wall),
        ("an input (CPU)", |o| &o.port_cpu),
        ("an input (wall)", |o| &o.port_wall),
    ];
    for (name, f) in rows {
        let (m, d) = (f(&in_memory), f(&on_disk));
        println!(
            "| {name} | {} | {} | {:.2}× |",
            range(m),
            range(d),
            median(m) / median(d)
        );
    }
    if !a.skip_runs {
        let exe = std::env::current_exe().context("locating the lintel executable")?;
        let out = tmp.join("runs");
        // (root, foxglove) per setting; each round runs all four in turn.
        let settings: [(Option<&Path>, bool); 4] = [
            (None, false),
            (Some(&disk), false),
            (None, true),
            (Some(&disk), true),
        ];
        let mut results: Vec<Vec<(f64, f64, f64)>> = vec![Vec::new(); settings.len()];
        for _ in 0..a.rounds {
            for (k, (root, fox)) in settings.iter().enumerate() {
                results[k].push(run_once(&exe, &a.recording, *root, *fox, &out)?);
            }
        }
        println!(
            "\nWhole runs of the default job on {} (`lintel run --rate 0`), {} rounds of the four, alternated; medians (ranges):",
            a.recording.display(),
            a.rounds
        );
        println!("| run files | `--foxglove` (no client) | run wall s | nodes' CPU ms | label aggregator CPU ms |");
        println!("|---|---|---:|---:|---:|");
        for ((root, fox), r) in settings.iter().zip(&results) {
            let col = |f: fn(&(f64, f64, f64)) -> f64| range(&r.iter().map(f).collect::<Vec<_>>());
            println!(
                "| {} | {} | {} | {} | {} |",
                if root.is_some() { "temp dir" } else { "memory" },
                if *fox { "yes" } else { "no" },
                col(|x| x.0),
                col(|x| x.1),
                col(|x| x.2)
            );
        }
        let agg = |k: usize| median(&results[k].iter().map(|x| x.2).collect::<Vec<_>>());
        println!(
            "\nThe live view's cost to the aggregator (with `--foxglove` minus without, medians): {:+.1} ms with the run files in memory, {:+.1} ms on the temp dir",
            agg(2) - agg(0),
            agg(3) - agg(1)
        );
    }
    if a.disk_dir.is_none() {
        std::fs::remove_dir_all(&tmp).ok();
    }
    Ok(ExitCode::SUCCESS)
}
