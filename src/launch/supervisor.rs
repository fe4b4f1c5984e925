//! Child processes of a run: started as process-group leaders that die with
//! the launcher, their output prefixed on the terminal and kept per node under
//! `out/<run-id>/`, restarted per policy, and stopped in three steps
//! (cooperative stop event, SIGTERM, SIGKILL).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use crossbeam_channel::{Receiver, Sender};

/// Restart policy of one node.
#[derive(Debug, Clone, PartialEq)]
pub enum Restart {
    Never,
    OnFailure { max_restarts: u32, delay: Duration },
}

/// What to start for one node instance.
#[derive(Debug, Clone)]
pub struct ChildSpec {
    pub instance_id: String,
    pub program: PathBuf,
    pub args: Vec<String>,
    pub env: BTreeMap<String, String>,
    pub restart: Restart,
    /// This node's exit shuts the whole graph down.
    pub critical: bool,
    /// CPUs the node may run on (empty: any).
    pub cpus: Vec<usize>,
}

/// How a child ended.
#[derive(Debug, Clone)]
pub struct ChildEnd {
    pub instance_id: String,
    pub status: ExitStatus,
    pub restarts: u32,
    pub wall: Duration,
}

impl ChildEnd {
    pub fn describe(&self) -> String {
        describe_status(&self.status)
    }
}

pub fn describe_status(status: &ExitStatus) -> String {
    if let Some(code) = status.code() {
        format!("exit {code}")
    } else if let Some(sig) = status.signal() {
        format!("killed by signal {sig} ({})", signal_name(sig))
    } else {
        "unknown".into()
    }
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGKILL => "SIGKILL",
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        _ => "other",
    }
}

struct Running {
    spec: ChildSpec,
    pid: u32,
    restarts: u32,
    started: Instant,
}

/// Terminal colours per node, so interleaved output stays readable.
const COLOURS: [&str; 6] = ["36", "33", "35", "32", "34", "31"];

/// The set of children of one run.
pub struct Supervisor {
    log_dir: PathBuf,
    running: BTreeMap<String, Running>,
    exits_tx: Sender<(String, u32, ExitStatus)>,
    exits_rx: Receiver<(String, u32, ExitStatus)>,
    terminal: Arc<Mutex<()>>,
    quiet: bool,
    colour: bool,
    order: Vec<String>,
    progress: Option<indicatif::ProgressBar>,
    stalls_tx: Sender<StallReport>,
    stalls_rx: Receiver<StallReport>,
}

/// A node's report that another node of the run has stalled
/// ([`bus::stall_report`]).
#[derive(Debug, Clone)]
pub struct StallReport {
    /// The node that reported it.
    pub by: String,
    pub instance: String,
    pub pid: Option<u32>,
}

/// The replay progress bar on the launcher's terminal (fed by the scan
/// reader's `@progress` lines).
pub fn progress_bar() -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(0);
    pb.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} replay [{bar:40.cyan/blue}] {pos}/{len} scans · {per_sec} · eta {eta}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    pb
}

/// The kernel CPU set of `cpus` (`None`: no restriction). Numbers must be
/// below `CPU_SETSIZE` (the manifest checks it).
pub fn cpu_set(cpus: &[usize]) -> Option<libc::cpu_set_t> {
    if cpus.is_empty() {
        return None;
    }
    // SAFETY: an all-zero cpu_set_t is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus.iter().filter(|&&c| c < libc::CPU_SETSIZE as usize) {
        // SAFETY: `c` is below CPU_SETSIZE.
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    Some(set)
}

/// The CPUs this process may run on (its children inherit them).
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: an all-zero cpu_set_t is valid; sched_getaffinity fills it.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    if unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) } != 0
    {
        return Vec::new();
    }
    (0..libc::CPU_SETSIZE as usize)
        // SAFETY: `c` is below CPU_SETSIZE.
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
        .collect()
}

impl Supervisor {
    pub fn new(log_dir: &Path, quiet: bool) -> Supervisor {
        let (exits_tx, exits_rx) = crossbeam_channel::unbounded();
        let (stalls_tx, stalls_rx) = crossbeam_channel::unbounded();
        Supervisor {
            stalls_tx,
            stalls_rx,
            log_dir: log_dir.to_path_buf(),
            running: BTreeMap::new(),
            exits_tx,
            exits_rx,
            terminal: Arc::new(Mutex::new(())),
            quiet,
            colour: std::io::IsTerminal::is_terminal(&std::io::stderr()),
            order: Vec::new(),
            progress: None,
        }
    }

    pub fn set_progress(&mut self, pb: Option<indicatif::ProgressBar>) {
        self.progress = pb;
    }

    pub fn start(&mut self, spec: ChildSpec) -> Result<()> {
        self.start_with_restarts(spec, 0)
    }

    fn start_with_restarts(&mut self, spec: ChildSpec, restarts: u32) -> Result<()> {
        if !self.order.contains(&spec.instance_id) {
            self.order.push(spec.instance_id.clone());
        }
        let launcher = std::process::id();
        let mut cmd = Command::new(&spec.program);
        cmd.args(&spec.args)
            .envs(&spec.env)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        // The CPU set is made before the fork: the child only hands it to the kernel.
        let cpus = cpu_set(&spec.cpus);
        // SAFETY: only async-signal-safe calls between fork and exec.
        unsafe {
            cmd.pre_exec(move || {
                // Its own process group, so a stop reaches the node and everything it started.
                libc::setpgid(0, 0);
                // Die with the launcher, even when it is killed with SIGKILL.
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
                if libc::getppid() as u32 != launcher {
                    libc::_exit(1);
                }
                if let Some(set) = &cpus {
                    if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), set) != 0
                    {
                        return Err(std::io::Error::last_os_error());
                    }
                }
                Ok(())
            });
        }
        let mut child: Child = cmd.spawn().with_context(|| {
            format!(
                "starting node '{}' ({})",
                spec.instance_id,
                spec.program.display()
            )
        })?;
        let pid = child.id();
        let log_path = self.log_dir.join(format!("{}.log", spec.instance_id));
        let log = Arc::new(Mutex::new(
            std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&log_path)
                .with_context(|| format!("opening log {}", log_path.display()))?,
        ));
        let colour = COLOURS[self
            .order
            .iter()
            .position(|i| i == &spec.instance_id)
            .unwrap_or(0)
            % COLOURS.len()];
        for (stream, is_err) in [
            (
                child
                    .stdout
                    .take()
                    .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
                false,
            ),
            (
                child
                    .stderr
                    .take()
                    .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
                true,
            ),
        ] {
            let Some(stream) = stream else { continue };
            let log = log.clone();
            let id = spec.instance_id.clone();
            let terminal = self.terminal.clone();
            let quiet = self.quiet;
            let use_colour = self.colour;
            let colour = colour.to_string();
            let progress = self.progress.clone();
            let stalls = self.stalls_tx.clone();
            std::thread::spawn(move || {
                pump_lines(
                    stream, &id, is_err, &log, &terminal, quiet, use_colour, &colour, progress,
                    &stalls,
                )
            });
        }
        let tx = self.exits_tx.clone();
        let id = spec.instance_id.clone();
        std::thread::spawn(move || {
            let status = child
                .wait()
                .unwrap_or_else(|_| ExitStatus::from_raw(1 << 8));
            let _ = tx.send((id, pid, status));
        });
        self.running.insert(
            spec.instance_id.clone(),
            Running {
                spec,
                pid,
                restarts,
                started: Instant::now(),
            },
        );
        Ok(())
    }

    pub fn is_empty(&self) -> bool {
        self.running.is_empty()
    }

    /// Process ids of the running children.
    pub fn pids(&self) -> Vec<u32> {
        self.running.values().map(|r| r.pid).collect()
    }

    pub fn running_ids(&self) -> Vec<String> {
        self.running.keys().cloned().collect()
    }

    /// Wait up to `timeout` for a child to end.
    pub fn next_exit(&mut self, timeout: Duration) -> Option<(ChildEnd, ChildSpec)> {
        let (id, pid, status) = self.exits_rx.recv_timeout(timeout).ok()?;
        let r = self.running.remove(&id)?;
        debug_assert_eq!(r.pid, pid);
        Some((
            ChildEnd {
                instance_id: id,
                status,
                restarts: r.restarts,
                wall: r.started.elapsed(),
            },
            r.spec,
        ))
    }

    /// Start a child again after a failure (the restart policy said so).
    pub fn restart(&mut self, spec: ChildSpec, restarts: u32) -> Result<()> {
        self.start_with_restarts(spec, restarts)
    }

    /// Stall reports that arrived since the last call.
    pub fn stall_reports(&self) -> Vec<StallReport> {
        self.stalls_rx.try_iter().collect()
    }

    /// Kill a stalled child's process group with SIGKILL (its restart policy
    /// then applies, as for a crash). Only a running child of this run, and
    /// only the incarnation reported when the report names a pid: a report
    /// that arrives after a restart never kills the new process.
    pub fn kill_stalled(&self, instance: &str, pid: Option<u32>) -> Option<u32> {
        let r = self.running.get(instance)?;
        if pid.is_some_and(|p| p != r.pid) {
            return None;
        }
        // SAFETY: plain syscall; the pgid equals the child's pid (setpgid(0, 0)).
        unsafe {
            libc::kill(-(r.pid as i32), libc::SIGKILL);
        }
        Some(r.pid)
    }

    /// Signal every running child's process group.
    pub fn signal_all(&self, sig: i32) {
        for r in self.running.values() {
            // SAFETY: plain syscall; the pgid equals the child's pid (setpgid(0, 0)).
            unsafe {
                libc::kill(-(r.pid as i32), sig);
            }
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn pump_lines(
    stream: Box<dyn std::io::Read + Send>,
    id: &str,
    is_err: bool,
    log: &Mutex<File>,
    terminal: &Mutex<()>,
    quiet: bool,
    use_colour: bool,
    colour: &str,
    progress: Option<indicatif::ProgressBar>,
    stalls: &Sender<StallReport>,
) {
    let reader = BufReader::new(stream);
    for line in reader.split(b'\n') {
        let Ok(line) = line else { break };
        let text = String::from_utf8_lossy(&line);
        // Progress bars redraw with carriage returns: keep the last frame only.
        let text = text.rsplit('\r').next().unwrap_or("").to_string();
        if let Some(rest) = text.strip_prefix("@progress ") {
            let mut it = rest
                .split_whitespace()
                .filter_map(|v| v.parse::<u64>().ok());
            if let (Some(pb), Some(done), Some(total)) = (&progress, it.next(), it.next()) {
                pb.set_length(total);
                pb.set_position(done);
            }
            continue;
        }
        if let Some((instance, pid)) = bus::parse_stall_report(&text) {
            let _ = stalls.send(StallReport {
                by: id.to_string(),
                instance,
                pid,
            });
        }
        if let Ok(mut f) = log.lock() {
            let _ = writeln!(f, "{text}");
        }
        if quiet && !is_err {
            continue;
        }
        let _guard = terminal.lock();
        let print = || {
            if use_colour {
                eprintln!("\x1b[{colour}m[{id}]\x1b[0m {text}");
            } else {
                eprintln!("[{id}] {text}");
            }
        };
        match &progress {
            Some(pb) => pb.suspend(print),
            None => print(),
        }
    }
}

/// Proportional set size of a process, KiB: its private memory plus its
/// share of pages mapped by several processes (shared memory counts once
/// across the run, not once per process that touched it).
pub fn pss_kib(pid: u32) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")).ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix("Pss:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

/// Resident pages of a process (`/proc/PID/statm`: kept as counters by the
/// kernel, so reading it costs the same for a 2 GiB process as for a small one).
fn resident_pages(pid: u32) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/statm")).ok()?;
    text.split_whitespace().nth(1)?.parse().ok()
}

/// Peak memory of the whole run: the sum of its processes' PSS, sampled.
///
/// PSS means walking every page table (`smaps_rollup`): at 1M segments one
/// sample costs the launcher about 10 ms, so sampling it every 0.1 s took
/// a tenth of a core from the workers. A sample is taken at most every
/// 0.1 s and at least [`PSS_COST_FACTOR`] times its own cost apart, and
/// sooner when the resident total (cheap to read) has grown by more than
/// 1/16 since the last one, so a fast rise to the peak is still seen.
#[derive(Default)]
pub struct MemorySampler {
    last: Option<Instant>,
    /// Time between samples that keeps the sampler's own cost small.
    interval: Duration,
    /// Resident pages of the run at the last PSS sample.
    resident_at_last: u64,
    pub peak_kib: u64,
}

/// A PSS sample is taken no sooner than this many times its own cost after
/// the last one (so it uses at most ~2 % of a core).
const PSS_COST_FACTOR: u32 = 50;

impl MemorySampler {
    pub fn sample(&mut self, pids: &[u32]) {
        let min = Duration::from_millis(100);
        let since = self.last.map(|t| t.elapsed());
        if since.is_some_and(|s| s < min) {
            return;
        }
        let t = Instant::now();
        let resident: u64 = with_launcher(pids).filter_map(resident_pages).sum();
        if since.is_some_and(|s| s < self.interval)
            && resident <= self.resident_at_last + self.resident_at_last / 16
        {
            return;
        }
        self.resident_at_last = resident;
        let total: u64 = with_launcher(pids).filter_map(pss_kib).sum();
        self.peak_kib = self.peak_kib.max(total);
        self.interval = t.elapsed() * PSS_COST_FACTOR;
        self.last = Some(Instant::now());
    }
}

/// The run's processes and the launcher itself.
fn with_launcher(pids: &[u32]) -> impl Iterator<Item = u32> + '_ {
    pids.iter().copied().chain([std::process::id()])
}
