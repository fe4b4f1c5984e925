//! One run of a process graph: as processes over iceoryx2, or as threads over
//! crossbeam channels (`--in-process`), with the same stage code.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, bail, Context, Result};
use bus::{NodeStats, Transport};
use manifest::{Manifest, PayloadType};

use super::plan::{plan_run, EdgePayload, InstancePlan, PlanSettings, RunPlan};
use super::summary::{report, NodeOutcome, RunReport};
use super::supervisor::{describe_status, ChildSpec, Restart, Supervisor};

pub struct RunOptions {
    pub cores: usize,
    pub in_process: bool,
    pub out_root: PathBuf,
    pub quiet: bool,
    pub backpressure_timeout: Duration,
    pub connect_timeout: Duration,
    /// Extra `--flag value` pairs per service name, from `lintel run`'s own flags.
    pub overrides: Vec<(String, String, String)>,
    /// Show a progress bar from the scan reader's progress lines.
    pub progress: bool,
    /// Take map workers from other hosts (`--listen`).
    pub remote: Option<RemoteOptions>,
}

/// Map workers on other hosts: where the run listens, and how many slots
/// (map-worker replicas the gateway serves) it has for them.
#[derive(Debug, Clone)]
pub struct RemoteOptions {
    pub listen: String,
    pub slots: usize,
    /// Mutual TLS (a `tls/` endpoint).
    pub tls: Option<remote::TlsFiles>,
}

/// Remote workers for a run: `--listen` (`--remote-slots`, the TLS flags)
/// where given, else the manifest's `[remote]` section, whose problems are
/// named with where the manifest says it. Checked before anything starts:
/// the endpoint, and that TLS files come with a `tls/` endpoint, are there
/// and are PEM.
pub fn remote_options(
    manifest: &Manifest,
    listen: Option<&str>,
    slots: Option<usize>,
    tls: Option<remote::TlsFiles>,
) -> Result<Option<RemoteOptions>> {
    let spec = manifest.remote.as_ref();
    let Some(endpoint) = listen
        .map(str::to_string)
        .or(spec.map(|r| r.listen.clone()))
    else {
        if tls.is_some() {
            bail!(
                "the TLS flags are for a run that takes remote workers: add --listen tls/HOST:PORT"
            );
        }
        return Ok(None);
    };
    let from_manifest = listen.is_none();
    let manifest_tls = spec.and_then(|r| {
        let dir = manifest.file.parent().unwrap_or(Path::new("."));
        let at = |p: &Option<PathBuf>| p.as_ref().map(|p| super::plan::absolute(&dir.join(p)));
        match (at(&r.ca), at(&r.certificate), at(&r.key)) {
            (None, None, None) => None,
            (ca, certificate, key) => Some((ca, certificate, key)),
        }
    });
    let where_ = |field: &str| {
        let at = spec
            .and_then(|r| r.locations.of(field))
            .map(|l| format!(":{}:{}", l.line, l.column))
            .unwrap_or_default();
        format!("{}{at}: field 'remote.{field}'", manifest.file.display())
    };
    let tls = match (tls, manifest_tls) {
        (Some(t), _) => Some(t),
        (None, None) => None,
        (None, Some((Some(ca), Some(certificate), Some(key)))) => Some(remote::TlsFiles {
            ca,
            certificate,
            key,
        }),
        (None, Some(_)) => bail!(
            "{}: mutual TLS needs all three of ca, certificate and key",
            where_("ca")
        ),
    };
    if let Err(e) = remote::session_config(remote::Role::Listen, &endpoint, tls.as_ref()) {
        if from_manifest {
            bail!("{}: {e}", where_("listen"));
        }
        bail!("--listen: {e}");
    }
    let slots = slots
        .or(spec.map(|r| r.slots as usize))
        .unwrap_or(manifest::DEFAULT_REMOTE_SLOTS as usize);
    Ok(Some(RemoteOptions {
        listen: endpoint,
        slots,
        tls,
    }))
}

/// Which replicas of which node the gateway serves.
#[derive(Debug, Clone)]
pub struct SlotPlan {
    pub node_id: String,
    /// Replicas below this are local processes.
    pub local: usize,
    pub listen: String,
    pub tls: Option<remote::TlsFiles>,
}

impl SlotPlan {
    fn is_slot(&self, inst: &InstancePlan) -> bool {
        inst.node_id == self.node_id && inst.config.replica as usize >= self.local
    }
}

/// The manifest with `slots` more replicas of the node that answers the
/// partitioner (the map workers), which the gateway serves.
fn with_remote_slots(
    manifest: &Manifest,
    r: &RemoteOptions,
    cores: usize,
) -> Result<(Manifest, SlotPlan)> {
    if r.slots == 0 {
        bail!("--remote-slots must be at least 1 with --listen");
    }
    let node_id = super::plan::answering_node(manifest).ok_or_else(|| {
        anyhow!(
            "{}: no node answers an answered output (the map workers), so there is nothing for remote workers to do",
            manifest.file.display()
        )
    })?;
    let mut m = manifest.clone();
    let node = m
        .nodes
        .iter_mut()
        .find(|n| n.id == node_id)
        .expect("the answering node is in the manifest");
    let local = node.replicas.count(cores);
    let total = local + r.slots;
    if total > manifest::MAX_REPLICAS as usize {
        bail!(
            "{local} local and {} remote workers is more than the bus allows: at most {} replicas of node '{node_id}'",
            r.slots,
            manifest::MAX_REPLICAS
        );
    }
    node.replicas = manifest::Replicas::Count(total as u32);
    Ok((
        m,
        SlotPlan {
            node_id,
            local,
            listen: r.listen.clone(),
            tls: r.tls.clone(),
        },
    ))
}

pub struct RunResult {
    pub run_dir: PathBuf,
    pub report: RunReport,
    /// Nodes that failed, in the order they ended.
    pub failed: Vec<NodeFailure>,
    /// The user stopped the run (SIGINT, SIGTERM, SIGHUP) before any node failed.
    pub interrupted: bool,
}

/// A node instance that ended badly.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeFailure {
    pub node: String,
    /// How it ended: "exit 1", "killed by signal 9 (SIGKILL)", "error".
    pub how: String,
    /// Its failure stopped the graph (it was not stopped by the user or by
    /// the launcher first).
    pub cause: bool,
}

/// How a run ended, from the worst: the exit code of `lintel run` and the
/// `status` of `summary.json`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunStatus {
    /// A node failed (exit 1).
    Failed,
    /// Stopped by the user (exit 130).
    Interrupted,
    /// Ran to its end, but batches were lost (exit 3).
    DataLoss,
    Completed,
}

impl RunStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            RunStatus::Failed => "failed",
            RunStatus::Interrupted => "interrupted",
            RunStatus::DataLoss => "completed with data loss",
            RunStatus::Completed => "completed",
        }
    }
}

impl RunResult {
    pub fn status(&self) -> RunStatus {
        if !self.failed.is_empty() {
            RunStatus::Failed
        } else if self.interrupted {
            RunStatus::Interrupted
        } else if self.report.lost > 0 || self.report.mismatched_edges > 0 {
            RunStatus::DataLoss
        } else {
            RunStatus::Completed
        }
    }

    /// The node whose failure stopped the graph, else the first that failed.
    pub fn failed_node(&self) -> Option<&NodeFailure> {
        self.failed
            .iter()
            .find(|f| f.cause)
            .or_else(|| self.failed.first())
    }
}

/// Say in `summary.json` how the run ended, as the launcher saw it: the
/// aggregator writes the file, but cannot tell a stop the user asked for from
/// one that a failed node caused. `status` is one of [`RunStatus`];
/// `interrupted` is true only for a stop by the user; `failed_node` and
/// `failed` name the nodes that failed. When the aggregator wrote no summary
/// (it failed itself, or never got that far), one with these fields alone is
/// written. Written to a temporary name and renamed.
pub fn record_run_status(result: &RunResult) -> Result<()> {
    let path = result.run_dir.join("summary.json");
    let mut summary = match std::fs::read(&path) {
        Ok(bytes) => match serde_json::from_slice::<serde_json::Value>(&bytes) {
            Ok(serde_json::Value::Object(m)) => m,
            _ => serde_json::Map::new(),
        },
        Err(_) => serde_json::Map::new(),
    };
    let status = result.status();
    summary.insert("status".into(), status.as_str().into());
    summary.insert(
        "interrupted".into(),
        (status == RunStatus::Interrupted).into(),
    );
    if let Some(f) = result.failed_node() {
        summary.insert("failed_node".into(), f.node.clone().into());
        summary.insert("failure".into(), f.how.clone().into());
    }
    summary.insert(
        "failed".into(),
        result
            .failed
            .iter()
            .map(|f| serde_json::json!({ "node": f.node, "how": f.how }))
            .collect::<Vec<_>>()
            .into(),
    );
    let bytes = serde_json::to_vec_pretty(&summary).context("encoding summary.json")?;
    Ok(whole_file::write(&path, &bytes)?)
}

/// A run id that sorts by time: `20261213-231500-12345`.
pub fn new_run_id() -> String {
    let now = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default();
    let secs = now.as_secs() as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}-{}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60,
        std::process::id()
    )
}

/// Remove shared memory of runs whose launcher is gone (its lock is free);
/// report what was removed.
pub fn clean_stale_runs(verbose: bool) -> usize {
    let mut total = 0;
    for prefix in bus::ipc::stale_run_prefixes() {
        let n = bus::ipc::remove_run_files(&prefix);
        if verbose || n > 0 {
            eprintln!("lintel: removed {n} stale shared-memory files of dead run '{prefix}'");
        }
        total += n;
    }
    total
}

fn apply_overrides(plan: &mut RunPlan, opts: &RunOptions, manifest_dir: &Path) {
    for inst in &mut plan.instances {
        // Paths in a manifest's args are relative to the manifest.
        let mut i = 0;
        while i + 1 < inst.args.len() {
            if matches!(
                inst.args[i].as_str(),
                "--recording" | "--segments" | "--model" | "--out" | "--ground-truth"
            ) {
                let p = Path::new(&inst.args[i + 1]);
                if p.is_relative() {
                    inst.args[i + 1] = manifest_dir.join(p).to_string_lossy().to_string();
                }
            }
            i += 1;
        }
        let Some(service) = inst.service.clone() else {
            continue;
        };
        for (svc, flag, value) in &opts.overrides {
            if svc == &service {
                if value.is_empty() {
                    if !inst.args.contains(flag) {
                        inst.args.push(flag.clone());
                    }
                } else {
                    super::plan::override_arg(&mut inst.args, flag, value);
                }
            }
        }
    }
}

pub fn run_graph(manifest: &Manifest, opts: &RunOptions) -> Result<RunResult> {
    let with_slots;
    let (manifest, slots) = match &opts.remote {
        None => (manifest, None),
        Some(_) if opts.in_process => {
            bail!("--listen takes workers from other hosts into a run of processes: it cannot be combined with --in-process")
        }
        Some(r) => {
            let (m, sp) = with_remote_slots(manifest, r, opts.cores)?;
            with_slots = m;
            (&with_slots, Some(sp))
        }
    };
    if !opts.in_process {
        few_malloc_arenas();
    }
    let run_id = new_run_id();
    let run_dir = opts.out_root.join(&run_id);
    std::fs::create_dir_all(&run_dir)
        .with_context(|| format!("creating run directory {}", run_dir.display()))?;
    let latest = opts.out_root.join("latest");
    let _ = std::fs::remove_file(&latest);
    let _ = std::os::unix::fs::symlink(&run_id, &latest);
    let stamp: String = run_id.replace('-', "").chars().take(14).collect();
    let mut prefix = bus::ipc::run_prefix(std::process::id(), &stamp);
    // The run is alive while its launcher holds this lock (see
    // `bus::ipc::RunLock`); taken before any of its shared memory exists.
    // Two runs with one prefix (the same pid in two PID namespaces, in the
    // same second) cannot both take it: the second takes another tag.
    let _lock = if opts.in_process {
        None
    } else {
        let mut tries = 0;
        loop {
            match bus::ipc::RunLock::acquire(&prefix) {
                Ok(l) => break Some(l),
                Err(_) if tries < 8 && bus::ipc::lock_path(&prefix).exists() => {
                    tries += 1;
                    prefix = bus::ipc::run_prefix(std::process::id(), &format!("{stamp}x{tries}"));
                }
                Err(e) => return Err(e).context("taking the run's lock"),
            }
        }
    };
    let transport = if opts.in_process {
        Transport::InProcess
    } else {
        Transport::Ipc {
            prefix: prefix.clone(),
        }
    };
    let settings = PlanSettings {
        cores: opts.cores,
        transport,
        out_dir: Some(super::plan::absolute(&run_dir)),
        backpressure_timeout: opts.backpressure_timeout,
        connect_timeout: opts.connect_timeout,
    };
    let mut plan = plan_run(manifest, &settings)?;
    let manifest_dir = super::plan::absolute(manifest.file.parent().unwrap_or(Path::new(".")));
    apply_overrides(&mut plan, opts, &manifest_dir);
    // The remote slots are served by one gateway process.
    let slot_count = slots.as_ref().map_or(0, |sp| {
        plan.instances.iter().filter(|i| sp.is_slot(i)).count()
    });
    eprintln!(
        "lintel: run {run_id}: {} nodes ({} processes{}), logs in {}",
        manifest.nodes.len(),
        plan.instances.len() - slot_count + usize::from(slot_count > 0),
        if opts.in_process { ", in-process" } else { "" },
        run_dir.display()
    );
    if opts.in_process {
        // Threads of one process: a node's CPUs are the process's own.
        for n in manifest.nodes.iter().filter(|n| !n.cpus.is_empty()) {
            eprintln!(
                "lintel: node '{}': its cpus apply to processes; an in-process run ignores them",
                n.id
            );
        }
        let result = run_in_process(&plan, opts, &run_dir)?;
        warn_unrecorded(record_run_status(&result));
        Ok(result)
    } else {
        clean_stale_runs(false);
        let result = run_processes(manifest, &plan, opts, &run_dir, &prefix, slots.as_ref());
        // Every child is gone now: nothing of the run may stay in shared memory.
        bus::ipc::remove_run_files(&prefix);
        let result = result?;
        warn_unrecorded(record_run_status(&result));
        Ok(result)
    }
}

/// The run's status could not be added to `summary.json` (a full disk): the
/// run's own outcome still decides the exit code, and the terminal says it.
fn warn_unrecorded(r: Result<()>) {
    if let Err(e) = r {
        eprintln!("lintel: warning: the run's status is not in summary.json: {e:#}");
    }
}

fn create_services(plan: &RunPlan, prefix: &str) -> Result<bus::ipc::RunServices> {
    let mut s = bus::ipc::RunServices::new(prefix)?;
    for e in &plan.edges {
        match e.payload {
            EdgePayload::Data(PayloadType::Scans) => s.create_edge::<wire::Scans>(&e.name)?,
            EdgePayload::Data(PayloadType::Segments) => s.create_edge::<wire::Segments>(&e.name)?,
            EdgePayload::Data(PayloadType::Names) => s.create_edge::<wire::Names>(&e.name)?,
            EdgePayload::Data(PayloadType::Features) => s.create_edge::<wire::Features>(&e.name)?,
            EdgePayload::Data(PayloadType::Partitions) => {
                s.create_edge::<wire::Partitions>(&e.name)?
            }
            EdgePayload::Data(PayloadType::Labels) => s.create_edge::<wire::Labels>(&e.name)?,
            EdgePayload::Acks => s.create_edge::<wire::Acks>(&e.name)?,
            EdgePayload::Plans => s.create_edge::<wire::Plans>(&e.name)?,
        }
    }
    for i in &plan.instances {
        s.create_wake(&i.config.instance_id)?;
    }
    Ok(s)
}

fn read_stats(plan: &RunPlan, run_dir: &Path) -> BTreeMap<String, NodeStats> {
    let mut out = BTreeMap::new();
    for i in &plan.instances {
        let p = run_dir.join(format!("{}.stats.json", i.config.instance_id));
        if let Ok(s) = NodeStats::read(&p) {
            out.insert(i.config.instance_id.clone(), s);
        }
    }
    out
}

/// `0-3,6` style.
fn cpu_list(cpus: &[usize]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < cpus.len() {
        let mut j = i;
        while j + 1 < cpus.len() && cpus[j + 1] == cpus[j] + 1 {
            j += 1;
        }
        parts.push(if j > i {
            format!("{}-{}", cpus[i], cpus[j])
        } else {
            cpus[i].to_string()
        });
        i = j + 1;
    }
    parts.join(",")
}

fn run_processes(
    manifest: &Manifest,
    plan: &RunPlan,
    opts: &RunOptions,
    run_dir: &Path,
    prefix: &str,
    slots: Option<&SlotPlan>,
) -> Result<RunResult> {
    let exe_dir = std::env::current_exe()
        .context("locating the lintel executable")?
        .parent()
        .map(Path::to_path_buf)
        .ok_or_else(|| anyhow!("the lintel executable has no directory"))?;
    // Resolve every binary before starting anything: a missing one is an error, not a half-started graph.
    let allowed = super::supervisor::allowed_cpus();
    let mut specs = Vec::new();
    let mut slot_configs = Vec::new();
    for inst in &plan.instances {
        let node = manifest.node(&inst.node_id).expect("planned node exists");
        if slots.is_some_and(|sp| sp.is_slot(inst)) {
            // Served by the gateway, not a process of its own.
            slot_configs.push(inst.config.clone());
            continue;
        }
        // A CPU this machine (or this launcher's own CPU set) lacks: refused
        // before anything starts, with where the manifest says it.
        if let Some(&c) = node.cpus.iter().find(|c| !allowed.contains(c)) {
            let at = node
                .locations
                .of("cpus")
                .map(|l| format!(":{}:{}", l.line, l.column))
                .unwrap_or_default();
            bail!(
                "{}{at}: node '{}', field 'cpus': CPU {c} is not available here (lintel may run on CPUs {})",
                manifest.file.display(),
                node.id,
                cpu_list(&allowed)
            );
        }
        let program = manifest
            .resolve_binary(node, &exe_dir)
            .map_err(|e| anyhow!("{}: {e}", manifest.file.display()))?;
        if inst.service.is_none() && inst.config.replica == 0 {
            // Allowed by the manifest's `graph.allow_external_binaries`; never silently.
            eprintln!(
                "lintel: node '{}' runs an external binary, {} (the manifest allows external binaries)",
                inst.node_id,
                program.display()
            );
        }
        let mut env = inst.env.clone();
        env.insert(bus::NODE_CONFIG_ENV.into(), inst.config.to_env_value());
        let mut args = inst.args.clone();
        if opts.progress
            && inst.service.as_deref() == Some("scan-reader")
            && !args.iter().any(|a| a == "--progress")
        {
            args.push("--progress".into());
        }
        specs.push(ChildSpec {
            instance_id: inst.config.instance_id.clone(),
            program,
            args,
            env,
            restart: inst.restart.clone(),
            critical: inst.critical,
            cpus: node.cpus.clone(),
        });
    }
    if let Some(sp) = slots {
        specs.push(gateway_spec(plan, sp, &slot_configs, &exe_dir)?);
    }
    // Before the shared memory exists: a signal from now on is a stop that
    // removes it, never the default action that leaves it behind.
    bus::signal::install_stop_handlers();
    if let Some(free) = bus::ipc::shared_memory_free() {
        if (bus::ipc::MIN_SHM_FREE..bus::ipc::SHM_COMFORTABLE).contains(&free) {
            eprintln!(
                "lintel: warning: {} has {:.0} MiB free: enough for small maps, but a map of a million segments may run out (its nodes would die of SIGBUS); Docker: --shm-size=512m",
                bus::ipc::SHM_DIR,
                free as f64 / (1u64 << 20) as f64
            );
        }
    }
    let services = create_services(plan, prefix)?;
    let mut sup = Supervisor::new(run_dir, opts.quiet);
    let progress = opts.progress.then(super::supervisor::progress_bar);
    sup.set_progress(progress.clone());
    for s in specs {
        sup.start(s)?;
    }
    let grace = manifest.graph.stop_grace;
    let mut outcomes: BTreeMap<String, NodeOutcome> = BTreeMap::new();
    let mut failed: Vec<NodeFailure> = Vec::new();
    let mut stopping: Option<(Instant, u8)> = None;
    let mut interrupted = false;
    let mut memory = super::supervisor::MemorySampler::default();
    let mut stalled_kills = 0u64;
    // Killed because they stalled: restarted without the crash-loop delay
    // (a stall is not a crash loop; its deadline already took its time).
    let mut stall_killed: std::collections::BTreeSet<String> = Default::default();
    while !sup.is_empty() {
        memory.sample(&sup.pids());
        if bus::signal::stop_requested() && stopping.is_none() {
            eprintln!("lintel: stop requested: asking every node to finish");
            interrupted = true;
            services.request_stop();
            stopping = Some((Instant::now(), 0));
        }
        if let Some((since, step)) = stopping {
            if since.elapsed() > grace {
                let (sig, name) = if step == 0 {
                    (libc::SIGTERM, "SIGTERM")
                } else {
                    (libc::SIGKILL, "SIGKILL")
                };
                if step < 2 {
                    eprintln!(
                        "lintel: {} still running after {:?}: {name}",
                        sup.running_ids().join(", "),
                        grace
                    );
                    sup.signal_all(sig);
                    stopping = Some((Instant::now(), step + 1));
                }
            }
        }
        if stopping.is_none() {
            for r in sup.stall_reports() {
                if let Some(pid) = sup.kill_stalled(&r.instance, r.pid) {
                    eprintln!(
                        "lintel: node '{}' (pid {pid}) stalled, as '{}' reports: killing it (its restart policy applies)",
                        r.instance, r.by
                    );
                    stalled_kills += 1;
                    stall_killed.insert(r.instance.clone());
                }
            }
        }
        let Some((end, spec)) = sup.next_exit(Duration::from_millis(100)) else {
            continue;
        };
        let ok = end.status.success() || end.status.code() == Some(3);
        if !ok && stopping.is_none() && bus::signal::stop_requested() {
            // The user's stop came first (a terminal's Ctrl-C reaches every
            // node too): this node ended by it, not of its own.
            eprintln!("lintel: stop requested: asking every node to finish");
            interrupted = true;
            services.request_stop();
            stopping = Some((Instant::now(), 0));
        }
        if !ok {
            // A dead node's ports would stall its peers until cleaned up.
            let cleaned = services.cleanup_dead_nodes();
            if cleaned > 0 {
                eprintln!(
                    "lintel: cleaned up {cleaned} dead iceoryx2 node(s) of '{}'",
                    end.instance_id
                );
            }
        }
        let restart_ok = matches!(spec.restart, Restart::OnFailure { max_restarts, .. } if end.restarts < max_restarts);
        let was_stalled = stall_killed.remove(&end.instance_id);
        if !ok && restart_ok && stopping.is_none() && was_stalled {
            eprintln!(
                "lintel: node '{}' killed after it stalled; restarting it now",
                end.instance_id
            );
            let id = end.instance_id.clone();
            sup.restart(spec, end.restarts + 1)
                .with_context(|| format!("restarting '{id}'"))?;
            continue;
        }
        if !ok && restart_ok && stopping.is_none() {
            if let Restart::OnFailure { delay, .. } = spec.restart {
                eprintln!(
                    "lintel: node '{}' failed ({}); restarting in {:?}",
                    end.instance_id,
                    end.describe(),
                    delay
                );
                std::thread::sleep(delay);
            }
            let id = end.instance_id.clone();
            sup.restart(spec, end.restarts + 1)
                .with_context(|| format!("restarting '{id}'"))?;
            continue;
        }
        outcomes.insert(
            end.instance_id.clone(),
            NodeOutcome {
                status: end.describe(),
                restarts: end.restarts,
                wall: end.wall,
            },
        );
        if !ok && stopping.is_none() {
            eprintln!(
                "lintel: node '{}' failed ({}): stopping the graph",
                end.instance_id,
                describe_status(&end.status)
            );
            if std::os::unix::process::ExitStatusExt::signal(&end.status) == Some(libc::SIGBUS) {
                // What SIGBUS means here, nearly always: shared memory ran out.
                let free = bus::ipc::shared_memory_free()
                    .map(|f| format!("{:.1} MiB", f as f64 / (1u64 << 20) as f64))
                    .unwrap_or_else(|| "an unknown amount".into());
                eprintln!(
                    "lintel: SIGBUS is what a node gets when {} runs out: it has {free} free now; enlarge it (Docker: --shm-size=512m)",
                    bus::ipc::SHM_DIR
                );
            }
            failed.push(NodeFailure {
                node: end.instance_id.clone(),
                how: describe_status(&end.status),
                cause: true,
            });
            services.request_stop();
            stopping = Some((Instant::now(), 0));
        } else if !ok {
            failed.push(NodeFailure {
                node: end.instance_id.clone(),
                how: describe_status(&end.status),
                cause: false,
            });
        } else if spec.critical && stopping.is_none() && !sup.is_empty() {
            eprintln!(
                "lintel: critical node '{}' finished: stopping the graph",
                end.instance_id
            );
            services.request_stop();
            stopping = Some((Instant::now(), 0));
        }
    }
    if let Some(p) = &progress {
        p.finish_and_clear();
    }
    drop(services);
    if let Some(sp) = slots {
        // The slots lived and ended with the gateway.
        if let Some(g) = outcomes.get(GATEWAY_INSTANCE) {
            let (status, restarts, wall) = (g.status.clone(), g.restarts, g.wall);
            for inst in plan.instances.iter().filter(|i| sp.is_slot(i)) {
                outcomes.insert(
                    inst.config.instance_id.clone(),
                    NodeOutcome {
                        status: status.clone(),
                        restarts,
                        wall,
                    },
                );
            }
        }
    }
    let stats = read_stats(plan, run_dir);
    let mut report = report(plan, &stats, &outcomes, !interrupted);
    if memory.peak_kib > 0 {
        // What the run took of the machine at its peak: shared memory once.
        if let Some(i) = report
            .lines
            .iter()
            .position(|l| l.starts_with("peak memory"))
        {
            report.lines[i] = format!(
                "peak memory of the run: {:.0} MiB (PSS of all {} processes together, sampled); {}",
                memory.peak_kib as f64 / 1024.0,
                plan.instances.len() + 1,
                report.lines[i].replace("peak memory: ", "peak RSS ")
            );
        }
        let launcher = bus::NodeStats {
            instance_id: "lintel-launcher".into(),
            counters: [
                ("run_peak_pss_kib".to_string(), memory.peak_kib),
                ("stalled_kills".to_string(), stalled_kills),
            ]
            .into(),
            ..Default::default()
        };
        let _ = launcher.write(&run_dir.join("lintel-launcher.stats.json"));
    }
    Ok(RunResult {
        run_dir: run_dir.to_path_buf(),
        report,
        failed,
        interrupted,
    })
}

/// The gateway's instance id in logs and the summary.
pub const GATEWAY_INSTANCE: &str = "remote-gateway";

/// The gateway process: the slots' configurations, the endpoint, and the
/// model and solver width the local workers have (sent to remote workers).
fn gateway_spec(
    plan: &RunPlan,
    sp: &SlotPlan,
    slot_configs: &[bus::NodeConfig],
    exe_dir: &Path,
) -> Result<ChildSpec> {
    let program = exe_dir.join(format!("remote-gateway{}", std::env::consts::EXE_SUFFIX));
    if !program.is_file() {
        bail!(
            "--listen needs the remote-gateway binary beside lintel, at {} (cargo build --release --workspace)",
            program.display()
        );
    }
    let worker = plan
        .instances
        .iter()
        .find(|i| i.node_id == sp.node_id)
        .expect("the slots' node has instances");
    let arg_of = |flag: &str| {
        worker
            .args
            .iter()
            .position(|a| a == flag)
            .and_then(|i| worker.args.get(i + 1))
            .cloned()
    };
    let model = arg_of("--model").ok_or_else(|| {
        anyhow!(
            "node '{}' has no --model to send to remote workers",
            sp.node_id
        )
    })?;
    let mut args = vec![
        "--listen".to_string(),
        sp.listen.clone(),
        "--model".into(),
        model,
    ];
    if let Some(w) = arg_of("--max-width") {
        args.extend(["--max-width".to_string(), w]);
    }
    if let Some(t) = &sp.tls {
        args.extend(remote::TlsArgs::to_args(t));
    }
    let mut env = BTreeMap::new();
    env.insert(
        remote_gateway::SLOT_CONFIGS_ENV.to_string(),
        serde_json::to_string(slot_configs).expect("node configs serialise"),
    );
    Ok(ChildSpec {
        instance_id: GATEWAY_INSTANCE.into(),
        program,
        args,
        env,
        restart: Restart::Never,
        // It ends when the slots' streams do; a gateway that fails stops
        // the run as any failed node does.
        critical: false,
        cpus: Vec::new(),
    })
}

fn run_in_process(plan: &RunPlan, _opts: &RunOptions, run_dir: &Path) -> Result<RunResult> {
    let hub = Arc::new(bus::local::Hub::new());
    bus::signal::install_stop_handlers();
    let mut handles = Vec::new();
    let started = Instant::now();
    for inst in plan.instances.clone() {
        let hub = hub.clone();
        let InstancePlan {
            config,
            service,
            args,
            ..
        } = inst;
        let Some(service) = service else {
            bail!(
                "node '{}': in-process runs need workspace services",
                config.instance_id
            )
        };
        let id = config.instance_id.clone();
        let h = std::thread::Builder::new().name(id.clone()).spawn(
            move || -> (String, Result<()>, Option<NodeStats>, Duration) {
                let t0 = Instant::now();
                let node = match bus::Node::in_process(config, hub.clone()) {
                    Ok(n) => n,
                    Err(e) => return (id, Err(e.into()), None, t0.elapsed()),
                };
                let mut argv = vec![service.clone()];
                argv.extend(args);
                let r = super::services::run_stage(&service, &node, &argv);
                if r.is_err() {
                    // One failed stage ends the graph, as a failed critical process would.
                    hub.request_stop();
                }
                let st = node.finish().ok();
                (id, r, st, t0.elapsed())
            },
        )?;
        handles.push(h);
    }
    // Watch for Ctrl-C while the threads run.
    let watcher_hub = hub.clone();
    let done = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let done2 = done.clone();
    let watcher = std::thread::spawn(move || {
        while !done2.load(std::sync::atomic::Ordering::SeqCst) {
            if bus::signal::stop_requested() {
                watcher_hub.request_stop();
                return true;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        false
    });
    let mut outcomes = BTreeMap::new();
    let mut stats = BTreeMap::new();
    let mut failed = Vec::new();
    for h in handles {
        let (id, r, st, wall) = h.join().map_err(|_| anyhow!("a stage thread panicked"))?;
        let status = match &r {
            Ok(()) => "ok".to_string(),
            Err(e)
                if matches!(
                    e.downcast_ref::<bus::BusError>(),
                    Some(bus::BusError::Stopped)
                ) =>
            {
                "stopped".to_string()
            }
            Err(e) => {
                eprintln!("[{id}] error: {e:#}");
                failed.push(NodeFailure {
                    node: id.clone(),
                    how: format!("error: {e:#}"),
                    cause: true,
                });
                "error".to_string()
            }
        };
        outcomes.insert(
            id.clone(),
            NodeOutcome {
                status,
                restarts: 0,
                wall,
            },
        );
        if let Some(s) = st {
            stats.insert(id, s);
        }
    }
    done.store(true, std::sync::atomic::Ordering::SeqCst);
    let interrupted = watcher.join().unwrap_or(false);
    let _ = started;
    let report = report(plan, &stats, &outcomes, !interrupted);
    Ok(RunResult {
        run_dir: run_dir.to_path_buf(),
        report,
        failed,
        interrupted,
    })
}

/// The launcher's threads only pump the nodes' output and wait for them
/// (three per process), but glibc gives each thread that allocates an
/// arena of its own, 64 MiB of address space each (up to eight per core):
/// about 1 GiB of it for a seven-process graph, which fails thread creation
/// under an address-space limit (`ulimit -v`, as `tests/bad_input.rs` sets).
/// Two arenas are plenty for the launcher; not set for `--in-process`, where
/// the stages themselves are the launcher's threads.
fn few_malloc_arenas() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes a glibc malloc parameter.
    unsafe {
        libc::mallopt(libc::M_ARENA_MAX, 2);
    }
}
