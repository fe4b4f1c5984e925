//! The iceoryx2 transport: service layout, creation by the launcher, and the
//! per-process node with its wake-up WaitSet.
//!
//! Service names of a run (all under the run's config prefix):
//! - `lintel/edge/<node>/<output>[/<k>]`: publish-subscribe slice service of one edge;
//! - `lintel/edge/<...>/ack`: event service on which subscribers acknowledge a publisher's hello;
//! - `lintel/wake/<instance>`: event service that wakes one node (new data, or stop).

use std::time::Duration;

use iceoryx2::node::{NodeCreationFailure, NodeState};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use crate::{ipc_err, BusError};

/// Batches a subscriber buffers before its publisher blocks.
pub const SUBSCRIBER_BUFFER: usize = 32;
/// The most publishers of one edge (worker replicas feeding the aggregator).
pub const MAX_PUBLISHERS: usize = 64;
/// Event id that means "stop" on a node's wake service; any other id means data.
pub const STOP_EVENT: usize = 1;
pub const DATA_EVENT: usize = 0;
/// Largest event id (acks use the publisher index).
pub const MAX_EVENT_ID: usize = 1024;

pub fn edge_service(name: &str) -> String {
    format!("lintel/edge/{name}")
}

pub fn ack_service(name: &str) -> String {
    format!("lintel/edge/{name}/ack")
}

pub fn wake_service(instance: &str) -> String {
    format!("lintel/wake/{instance}")
}

pub(crate) fn service_name(name: &str) -> Result<ServiceName, BusError> {
    ServiceName::new(name).map_err(|e| BusError::Ipc(format!("bad service name '{name}': {e:?}")))
}

/// Where this user's runs keep their iceoryx2 files (service and node
/// descriptions, port tags): in memory beside the shared memory, and not
/// under iceoryx2's default `/tmp/iceoryx2/`, which may be on a disk and is
/// shared by every user. iceoryx2 writes and syncs a few small files for
/// every node and port it opens; on a disk each sync waits for the journal
/// (about half the CPU of opening a port, and milliseconds of waiting).
/// `LINTEL_ICEORYX2_ROOT=DIR` puts them elsewhere (a directory of this
/// user's that only they may write to; `lintel bench ports` compares one on
/// disk), for every process of the run, which inherit it.
pub fn root_dir() -> String {
    match std::env::var(ROOT_DIR_ENV) {
        Ok(dir) if !dir.is_empty() => {
            if dir.ends_with('/') {
                dir
            } else {
                format!("{dir}/")
            }
        }
        // SAFETY: geteuid has no preconditions.
        _ => format!("{SHM_DIR}/lintel-iceoryx2-{}/", unsafe { libc::geteuid() }),
    }
}

/// The environment variable that moves [`root_dir`].
pub const ROOT_DIR_ENV: &str = "LINTEL_ICEORYX2_ROOT";

/// [`root_dir`], made if missing (only this user may enter it), and
/// refused if it is not a directory of this user's that only they may
/// write to ([`check_private_dir`]).
pub fn ensure_root_dir() -> Result<String, BusError> {
    use std::os::unix::fs::DirBuilderExt;
    let dir = root_dir();
    match std::fs::DirBuilder::new().mode(0o700).create(&dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => {
            return Err(BusError::UnsafeRootDir {
                dir,
                problem: format!("cannot be made: {e}"),
            })
        }
    }
    check_private_dir(std::path::Path::new(&dir))?;
    Ok(dir)
}

/// `dir` is a directory (not a link to one) of this user's that nobody
/// else may write to: a directory another user made, or may write to, could
/// hold files planted for a run to open.
pub fn check_private_dir(dir: &std::path::Path) -> Result<(), BusError> {
    use std::os::unix::fs::MetadataExt;
    let unsafe_dir = |problem: String| BusError::UnsafeRootDir {
        dir: dir.display().to_string(),
        problem,
    };
    let m = std::fs::symlink_metadata(dir).map_err(|e| unsafe_dir(e.to_string()))?;
    // SAFETY: geteuid has no preconditions.
    let me = unsafe { libc::geteuid() };
    if !m.file_type().is_dir() {
        return Err(unsafe_dir("not a directory".into()));
    }
    if m.uid() != me {
        return Err(unsafe_dir(format!(
            "owned by uid {}, not by this user ({me})",
            m.uid()
        )));
    }
    if m.mode() & 0o022 != 0 {
        return Err(unsafe_dir(format!(
            "others may write to it (mode {:o})",
            m.mode() & 0o777
        )));
    }
    Ok(())
}

/// An iceoryx2 config for one run: its own prefix, its files in this
/// user's [`root_dir`], no config file lookups.
pub fn run_config(prefix: &str) -> Result<Config, BusError> {
    let mut config = Config::default();
    config.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(|e| BusError::Ipc(format!("bad prefix '{prefix}': {e:?}")))?;
    let root = ensure_root_dir()?;
    let path = iceoryx2::prelude::Path::new(root.as_bytes())
        .map_err(|e| BusError::Ipc(format!("bad root directory '{root}': {e:?}")))?;
    config.global.set_root_path(&path);
    Ok(config)
}

/// Keep iceoryx2's own log quiet: lintel reports what matters itself.
pub fn quiet_logs() {
    set_log_level(LogLevel::Error);
}

pub(crate) fn create_node(
    prefix: &str,
    name: &str,
) -> Result<iceoryx2::node::Node<ipc::Service>, BusError> {
    quiet_logs();
    let config = run_config(prefix)?;
    let node_name = NodeName::new(name).map_err(ipc_err)?;
    // The first nodes of a new prefix (every run has its own) create its
    // directories and shared state, and when several processes do that at
    // once iceoryx2 can fail one of them with `InternalError`
    // (eclipse-iceoryx/iceoryx2#1650, seen once in CI as a segmenter that
    // failed 7 ms after its start). The state is there on the next try.
    retry_on(
        |e| *e == NodeCreationFailure::InternalError,
        NODE_CREATE_TRIES,
        || {
            NodeBuilder::new()
                .config(&config)
                .name(&node_name)
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<ipc::Service>()
        },
    )
    .map_err(ipc_err)
}

/// Tries of a node's creation before its `InternalError` is reported.
const NODE_CREATE_TRIES: u32 = 6;

/// `op`, tried again while it fails with an error `transient` says will
/// pass (at most `tries` times in all), after 1, 2, 4, … ms.
fn retry_on<T, E>(
    transient: impl Fn(&E) -> bool,
    tries: u32,
    mut op: impl FnMut() -> Result<T, E>,
) -> Result<T, E> {
    let mut tried = 1;
    loop {
        match op() {
            Err(e) if tried < tries && transient(&e) => {
                std::thread::sleep(Duration::from_millis(1 << (tried - 1)));
                tried += 1;
            }
            other => return other,
        }
    }
}

/// The process-wide iceoryx2 node of a service, with the WaitSet that blocks
/// until data arrives or a stop is requested.
pub(crate) struct IpcNode {
    // Field order matters: the guard borrows the boxed WaitSet and listener,
    // so it is declared (and dropped) first.
    _guard: WaitSetGuard<'static, 'static, ipc::Service>,
    waitset: Box<WaitSet<ipc::Service>>,
    wake: Box<Listener<ipc::Service>>,
    pub(crate) node: iceoryx2::node::Node<ipc::Service>,
    stop_seen: std::cell::Cell<bool>,
    /// The run's prefix, for wakers opened in other threads.
    pub(crate) prefix: String,
}

impl IpcNode {
    pub(crate) fn open(prefix: &str, instance: &str) -> Result<IpcNode, BusError> {
        let node = create_node(prefix, instance)?;
        let wake_factory = open_wake(&node, instance)?;
        let wake = Box::new(wake_factory.listener_builder().create().map_err(ipc_err)?);
        let waitset = Box::new(
            WaitSetBuilder::new()
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<ipc::Service>()
                .map_err(ipc_err)?,
        );
        // SAFETY: both boxes live in the same struct as the guard and are
        // never moved out; the guard is dropped before them (field order).
        let (ws, wl): (
            &'static WaitSet<ipc::Service>,
            &'static Listener<ipc::Service>,
        ) = unsafe {
            (
                &*(waitset.as_ref() as *const _),
                &*(wake.as_ref() as *const _),
            )
        };
        let guard = ws.attach_notification(wl).map_err(ipc_err)?;
        Ok(IpcNode {
            _guard: guard,
            waitset,
            wake,
            node,
            stop_seen: std::cell::Cell::new(false),
            prefix: prefix.to_string(),
        })
    }

    /// Block until woken (data or stop) or until `timeout`.
    pub(crate) fn wait(&self, timeout: Duration) -> Result<(), BusError> {
        let wake = &self.wake;
        let stop_seen = &self.stop_seen;
        self.waitset
            .wait_and_process_once_with_timeout(
                |_| {
                    // Drain every pending activation, or the WaitSet wakes us again at once.
                    let _ = wake.try_wait(|activation| {
                        if activation.id.as_value() == STOP_EVENT {
                            stop_seen.set(true);
                        }
                    });
                    CallbackProgression::Continue
                },
                timeout,
            )
            .map_err(ipc_err)?;
        Ok(())
    }

    pub(crate) fn control_stop_seen(&self) -> bool {
        self.stop_seen.get()
    }

    /// A notifier that wakes the node `instance`.
    pub(crate) fn waker(&self, instance: &str) -> Result<Notifier<ipc::Service>, BusError> {
        data_notifier(&self.node, instance)
    }
}

/// The wake service of node `instance`, which the launcher created.
fn open_wake(
    node: &iceoryx2::node::Node<ipc::Service>,
    instance: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, BusError> {
    node.service_builder(&service_name(&wake_service(instance))?)
        .event()
        .open()
        .map_err(|e| {
            BusError::Ipc(format!(
                "opening wake service of '{instance}' (was it created by the launcher?): {e:?}"
            ))
        })
}

/// A notifier that tells node `instance` data is there.
fn data_notifier(
    node: &iceoryx2::node::Node<ipc::Service>,
    instance: &str,
) -> Result<Notifier<ipc::Service>, BusError> {
    open_wake(node, instance)?
        .notifier_builder()
        .default_event_id(EventId::new(DATA_EVENT))
        .create()
        .map_err(ipc_err)
}

/// A notifier on the wake service of node `instance`, with an iceoryx2
/// node of its own: for a thread other than the node's (iceoryx2 ports
/// belong to the thread that made them).
pub(crate) fn open_waker(
    prefix: &str,
    instance: &str,
) -> Result<(iceoryx2::node::Node<ipc::Service>, Notifier<ipc::Service>), BusError> {
    let node = create_node(prefix, &format!("{instance}-waker"))?;
    let notifier = data_notifier(&node, instance)?;
    Ok((node, notifier))
}

/// Everything the launcher owns for one run: it creates every service before
/// starting a child (the creator fixes a service's settings) and keeps them
/// alive until the run ends.
pub struct RunServices {
    node: iceoryx2::node::Node<ipc::Service>,
    pubsub: Vec<Box<dyn std::any::Any>>,
    events: Vec<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>>,
    stoppers: Vec<Notifier<ipc::Service>>,
}

impl RunServices {
    pub fn new(prefix: &str) -> Result<RunServices, BusError> {
        check_shared_memory_free(MIN_SHM_FREE)?;
        let node = create_node(prefix, "lintel-launcher")?;
        // The first node of a prefix creates its management files; every
        // process of the run is this user's, so nobody else needs them.
        restrict_run_files(prefix)?;
        Ok(RunServices {
            node,
            pubsub: Vec::new(),
            events: Vec::new(),
            stoppers: Vec::new(),
        })
    }

    /// Create the publish-subscribe service and the ack event of one edge.
    pub fn create_edge<P: wire::Payload>(&mut self, edge: &str) -> Result<(), BusError> {
        let f = self
            .node
            .service_builder(&service_name(&edge_service(edge))?)
            .publish_subscribe::<[P::Item]>()
            .user_header::<P::Header>()
            .enable_safe_overflow(false)
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            .history_size(0)
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(4)
            .max_nodes(MAX_PUBLISHERS + 8)
            .create()
            .map_err(|e| BusError::Ipc(format!("creating edge '{edge}': {e:?}")))?;
        self.pubsub.push(Box::new(f));
        let ack = self
            .node
            .service_builder(&service_name(&ack_service(edge))?)
            .event()
            .event_id_max_value(MAX_EVENT_ID)
            .max_notifiers(8)
            .max_listeners(MAX_PUBLISHERS + 2)
            .max_nodes(MAX_PUBLISHERS + 8)
            .create()
            .map_err(|e| BusError::Ipc(format!("creating ack of '{edge}': {e:?}")))?;
        self.events.push(ack);
        Ok(())
    }

    /// Create the wake service of one node instance.
    pub fn create_wake(&mut self, instance: &str) -> Result<(), BusError> {
        let f = self
            .node
            .service_builder(&service_name(&wake_service(instance))?)
            .event()
            .event_id_max_value(MAX_EVENT_ID)
            .max_notifiers(MAX_PUBLISHERS + 8)
            .max_listeners(4)
            .max_nodes(MAX_PUBLISHERS + 8)
            .create()
            .map_err(|e| BusError::Ipc(format!("creating wake service of '{instance}': {e:?}")))?;
        self.stoppers.push(
            f.notifier_builder()
                .default_event_id(EventId::new(STOP_EVENT))
                .create()
                .map_err(ipc_err)?,
        );
        self.events.push(f);
        Ok(())
    }

    /// Ask every node to stop (cooperatively).
    pub fn request_stop(&self) {
        for n in &self.stoppers {
            let _ = n.notify();
        }
    }

    /// Remove the resources of dead nodes of this run (a killed child would
    /// otherwise stall its publishers). Returns how many were cleaned.
    pub fn cleanup_dead_nodes(&self) -> usize {
        cleanup_dead_nodes(self.node.config())
    }
}

/// Remove resources of every dead node visible under `config`'s prefix.
pub fn cleanup_dead_nodes(config: &Config) -> usize {
    let mut cleaned = 0;
    let _ = iceoryx2::node::Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Dead(dead) = state {
            if dead.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

/// Where iceoryx2 keeps a run's shared memory.
pub const SHM_DIR: &str = "/dev/shm";

/// The free space a run needs in [`SHM_DIR`] at the least. Shared memory is
/// reserved sparse and paid for as it is touched: a small map touches a few
/// MiB, the 101,682-segment campus peaks at 17 MiB (its feature map's
/// chunks). Below this no run is safe; above it, a large map may still need
/// more ([`SHM_COMFORTABLE`]).
pub const MIN_SHM_FREE: u64 = 32 << 20;

/// Below this much free, the launcher warns that a large map may run out.
pub const SHM_COMFORTABLE: u64 = 512 << 20;

/// Free bytes in [`SHM_DIR`] (None if it cannot be asked).
pub fn shared_memory_free() -> Option<u64> {
    let dir = std::ffi::CString::new(SHM_DIR).ok()?;
    // SAFETY: a zeroed statvfs is valid; statvfs fills it.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(dir.as_ptr(), &mut st) } != 0 {
        return None;
    }
    Some(st.f_bavail as u64 * st.f_frsize as u64)
}

/// Refuses to start a run with less than `need` free in [`SHM_DIR`]: a node
/// whose shared memory cannot be backed dies of SIGBUS with no word.
pub fn check_shared_memory_free(need: u64) -> Result<(), BusError> {
    match shared_memory_free() {
        Some(free) if free < need => Err(BusError::SharedMemoryLow {
            dir: SHM_DIR.to_string(),
            free,
            need,
        }),
        _ => Ok(()),
    }
}

/// The prefix of a run launched by process `pid`: `lintel_<pid>_<tag>_`.
pub fn run_prefix(pid: u32, tag: &str) -> String {
    format!("lintel_{pid}_{tag}_")
}

/// Directories where iceoryx2 keeps the files of a run: the shared memory,
/// and [`root_dir`] (walked as part of it when it lies below it).
fn resource_dirs() -> Vec<std::path::PathBuf> {
    let root = root_dir();
    let mut dirs = vec![std::path::PathBuf::from(SHM_DIR)];
    if !std::path::Path::new(&root).starts_with(SHM_DIR) {
        dirs.push(std::path::PathBuf::from(root));
    }
    dirs
}

/// Visit every file below iceoryx2's resource directories (shared memory and
/// its root directory) with its path and name, and each directory after its
/// contents.
fn walk_resources(
    file: &mut dyn FnMut(&std::path::Path, &str),
    dir: &mut dyn FnMut(&std::path::Path, &str),
) {
    fn walk(
        at: &std::path::Path,
        file: &mut dyn FnMut(&std::path::Path, &str),
        dir: &mut dyn FnMut(&std::path::Path, &str),
    ) {
        let Ok(entries) = std::fs::read_dir(at) else {
            return;
        };
        for e in entries.flatten() {
            let path = e.path();
            let name = e.file_name().to_string_lossy().to_string();
            match e.file_type() {
                Ok(t) if t.is_dir() => {
                    walk(&path, file, dir);
                    dir(&path, &name);
                }
                Ok(_) => file(&path, &name),
                Err(_) => {}
            }
        }
    }
    for d in resource_dirs() {
        walk(&d, file, dir);
    }
}

/// Every file of a run (all names starting with `prefix`) in shared memory
/// and iceoryx2's root directory.
pub fn run_files(prefix: &str) -> Vec<std::path::PathBuf> {
    let mut found = Vec::new();
    walk_resources(
        &mut |path, name| {
            if name.starts_with(prefix) {
                found.push(path.to_path_buf());
            }
        },
        &mut |_, _| {},
    );
    found
}

/// Remove every file of a run (all names starting with `prefix`) from shared
/// memory and iceoryx2's root directory. Call only when no process of the run
/// is alive. Returns the number of files removed.
pub fn remove_run_files(prefix: &str) -> usize {
    let mut removed = 0;
    walk_resources(
        &mut |path, name| {
            if name.starts_with(prefix) && std::fs::remove_file(path).is_ok() {
                removed += 1;
            }
        },
        // Per-node directories are named by node id; drop them once empty.
        &mut |path, name| {
            if name.chars().all(|c| c.is_ascii_digit()) {
                let _ = std::fs::remove_dir(path);
            }
        },
    );
    removed
}

/// Make every file of a run (names starting with `prefix`) readable and
/// writable by its user only: iceoryx2 opens a few of them (the per-prefix
/// `global_mgmt` file) to everyone. Returns the number of files changed.
///
/// A name under the prefix that is a symbolic link, not a regular file, or
/// another user's file was planted, not made by this run: it is refused
/// (an error naming each) and never followed, so root's run cannot be made
/// to chmod another file. Each file is opened with `O_PATH | O_NOFOLLOW`
/// (a link opens as itself), checked on its descriptor and changed through
/// that descriptor (`/proc/self/fd/N`: `fchmod` refuses an `O_PATH`
/// descriptor), so it cannot be swapped for a link between the check and the
/// change. Not a plain `open`: closing any descriptor of a file drops this
/// process's POSIX locks on it, and iceoryx2 tells live nodes by such locks
/// (the launcher's node then looked dead, and its services were removed).
pub fn restrict_run_files(prefix: &str) -> Result<usize, BusError> {
    use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
    // SAFETY: geteuid has no preconditions.
    let me = unsafe { libc::geteuid() };
    let mut changed = 0;
    let mut problems = Vec::new();
    let foreign = |m: &std::fs::Metadata| -> Option<String> {
        let t = m.file_type();
        if t.is_symlink() {
            Some("a symbolic link".into())
        } else if !t.is_file() {
            Some("not a regular file".into())
        } else if m.uid() != me {
            Some(format!("owned by uid {}, not by this user ({me})", m.uid()))
        } else {
            None
        }
    };
    for path in run_files(prefix) {
        // Before opening (a FIFO or a device is not opened at all) ...
        match std::fs::symlink_metadata(&path) {
            Ok(m) => {
                if let Some(p) = foreign(&m) {
                    problems.push(format!("{} is {p}", path.display()));
                    continue;
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => {
                problems.push(format!("{}: {e}", path.display()));
                continue;
            }
        }
        // ... and on the descriptor, opened without following a link.
        let file = match std::fs::OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_PATH | libc::O_NOFOLLOW)
            .open(&path)
        {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => {
                problems.push(format!("{}: {e}", path.display()));
                continue;
            }
        };
        let m = file
            .metadata()
            .map_err(|e| BusError::Ipc(format!("{}: {e}", path.display())))?;
        if let Some(p) = foreign(&m) {
            problems.push(format!("{} is {p}", path.display()));
            continue;
        }
        let mode = m.mode() & 0o777;
        if mode & 0o077 != 0 {
            use std::os::fd::AsRawFd;
            let by_fd = format!("/proc/self/fd/{}", file.as_raw_fd());
            std::fs::set_permissions(&by_fd, std::fs::Permissions::from_mode(mode & 0o700))
                .map_err(|e| BusError::Ipc(format!("{} (through {by_fd}): {e}", path.display())))?;
            changed += 1;
        }
    }
    if problems.is_empty() {
        Ok(changed)
    } else {
        Err(BusError::ForeignRunFiles {
            prefix: prefix.to_string(),
            problems,
        })
    }
}

/// The name, after a run's prefix, of the file whose `flock` its launcher
/// holds for as long as the run lives.
pub const LOCK_NAME: &str = "launcher.lock";

/// Where the lock file of run `prefix` is: in `/dev/shm`, next to the run's
/// shared memory, so every process that shares the shared memory (another
/// PID namespace, a container with `--ipc=host`) sees the same file.
pub fn lock_path(prefix: &str) -> std::path::PathBuf {
    std::path::Path::new("/dev/shm").join(format!("{prefix}{LOCK_NAME}"))
}

/// A run's liveness, held by its launcher: an exclusive `flock` on
/// [`lock_path`]. The kernel drops the lock when the launcher ends, however
/// it ends (`kill -9` too), and a lock is the same lock in every PID
/// namespace. A pid says nothing across namespaces: a run started in a
/// container or under `unshare -p` has a pid that means another process, or
/// none, outside it.
pub struct RunLock {
    _file: std::fs::File,
}

impl RunLock {
    /// Take the lock of a new run `prefix`. The file is made and locked under
    /// a temporary name, then linked to its final name, which fails if it
    /// exists: no other process ever sees the final name unlocked, and two
    /// runs never share a prefix.
    pub fn acquire(prefix: &str) -> Result<RunLock, BusError> {
        use std::os::fd::AsRawFd;
        use std::os::unix::fs::OpenOptionsExt;
        let path = lock_path(prefix);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        let tmp = std::path::Path::new("/dev/shm")
            .join(format!(".lintel-lock-{}-{nanos:09}", std::process::id()));
        let io = |what: &str, e: std::io::Error| BusError::Ipc(format!("{what}: {e}"));
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create_new(true)
            .mode(0o600)
            .custom_flags(libc::O_NOFOLLOW)
            .open(&tmp)
            .map_err(|e| io(&format!("creating {}", tmp.display()), e))?;
        // SAFETY: flock on a descriptor this function owns.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let e = std::io::Error::last_os_error();
            let _ = std::fs::remove_file(&tmp);
            return Err(io(&format!("locking {}", tmp.display()), e));
        }
        let linked = std::fs::hard_link(&tmp, &path);
        let _ = std::fs::remove_file(&tmp);
        linked.map_err(|e| io(&format!("making the run lock {}", path.display()), e))?;
        Ok(RunLock { _file: file })
    }
}

/// Whether run `prefix` is alive, as far as its lock tells: `Some(true)` if
/// a process holds the lock, `Some(false)` if the lock file is there and
/// nobody holds it (its launcher ended), `None` without a lock file (a run
/// of a lintel from before the lock, or files of something else): then
/// nothing can tell, and it is not treated as dead.
pub fn run_is_alive(prefix: &str) -> Option<bool> {
    use std::os::fd::AsRawFd;
    use std::os::unix::fs::OpenOptionsExt;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(lock_path(prefix))
        .ok()?;
    // A shared lock only tests: it never blocks the launcher, and is
    // released when `file` is closed.
    // SAFETY: flock on a descriptor this function owns.
    let free = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_SH | libc::LOCK_NB) } == 0;
    Some(!free)
}

/// Prefixes of lintel runs with files on disk, each with its liveness
/// ([`run_is_alive`]).
pub fn run_prefixes() -> Vec<(String, Option<bool>)> {
    let mut found = std::collections::BTreeSet::new();
    walk_resources(
        &mut |_, name| {
            if let Some(rest) = name.strip_prefix("lintel_") {
                let mut parts = rest.splitn(3, '_');
                if let (Some(pid), Some(tag), Some(_)) = (parts.next(), parts.next(), parts.next())
                {
                    if let Ok(pid) = pid.parse::<u32>() {
                        found.insert(run_prefix(pid, tag));
                    }
                }
            }
        },
        &mut |_, _| {},
    );
    found
        .into_iter()
        .map(|p| {
            let alive = run_is_alive(&p);
            (p, alive)
        })
        .collect()
}

/// Prefixes of lintel runs that are dead: their lock file is there and no
/// process holds its lock (the launcher was killed with `kill -9`, or
/// crashed). Never decided by a pid: see [`RunLock`].
pub fn stale_run_prefixes() -> Vec<String> {
    run_prefixes()
        .into_iter()
        .filter(|(_, alive)| *alive == Some(false))
        .map(|(p, _)| p)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The run files' directory must be this user's alone: one that others
    /// may write to, or a link, is refused with its path and the reason.
    #[test]
    fn only_a_private_directory_holds_the_run_files() {
        use std::os::unix::fs::PermissionsExt;
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("root");
        std::fs::create_dir(&dir).unwrap();
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).unwrap();
        check_private_dir(&dir).unwrap();
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = check_private_dir(&dir).unwrap_err().to_string();
        assert!(e.contains("others may write") && e.contains("root"), "{e}");
        let link = tmp.path().join("link");
        std::os::unix::fs::symlink(&dir, &link).unwrap();
        let e = check_private_dir(&link).unwrap_err().to_string();
        assert!(e.contains("not a directory"), "{e}");
        let file = tmp.path().join("file");
        std::fs::write(&file, b"").unwrap();
        assert!(check_private_dir(&file).is_err());
        // This user's own root is made private and accepted.
        let root = ensure_root_dir().unwrap();
        assert!(root.starts_with(SHM_DIR) && root.ends_with('/'), "{root}");
        check_private_dir(std::path::Path::new(&root)).unwrap();
    }

    /// `retry_on` with "busy" transient, over an op whose `n`-th call
    /// (from 1) returns `outcome(n)`: its result and the calls made.
    fn tried(
        tries: u32,
        outcome: impl Fn(u32) -> Result<u32, &'static str>,
    ) -> (Result<u32, &'static str>, u32) {
        let mut calls = 0;
        let r = retry_on(
            |e: &&str| *e == "busy",
            tries,
            || {
                calls += 1;
                outcome(calls)
            },
        );
        (r, calls)
    }

    #[test]
    fn a_transient_failure_is_tried_again_and_a_lasting_one_reported() {
        // Fails twice, then works: the third try's value comes back.
        let (r, _) = tried(6, |n| if n < 3 { Err("busy") } else { Ok(n) });
        assert_eq!(r, Ok(3));
        // Another error is reported at once.
        assert_eq!(tried(6, |_| Err("denied")), (Err("denied"), 1));
        // A failure that lasts is reported after the last try.
        assert_eq!(tried(4, |_| Err("busy")), (Err("busy"), 4));
    }
}
