//! The bus: how a lintel service talks to the rest of the graph.
//!
//! A node is `Node::init_from_env()`, then typed [`Input`]s and [`Output`]s
//! opened by port name, then a loop over [`Event`]s (`Input`, `InputClosed`,
//! `Stop`). The same stage code runs over iceoryx2 shared memory between
//! processes, or over crossbeam channels between threads of one process
//! (`lintel run --in-process`), chosen by the [`NodeConfig`] the launcher hands
//! to the node.
//!
//! The stream protocol on every edge: each publisher first sends `Hello` and
//! waits for the subscriber's acknowledgement (iceoryx2 can drop samples before
//! a subscriber has received once), then `Data` batches numbered from 0, then
//! `End`. An input is closed when every publisher feeding it has sent `End`.
//! Publishers never drop: a full subscriber buffer blocks the sender
//! (backpressure), up to a time limit that turns a dead consumer into an error
//! instead of a hang. The one exception is declared per edge: a *live* edge
//! (a live view's feed, [`OutputSpec::live`]) greets nobody and never blocks;
//! a consumer that is absent, late or full misses frames, and its input
//! counts them as skipped ([`PortStats::skipped`]), not lost.
//!
//! The protocol is written once (`port`) over three traits of `transport`
//! (the node, an edge's sending end, its receiving end), which iceoryx2
//! (`ipc_links`) and the in-process channels (`local`) implement. While an
//! output waits for its handshake, the node takes in what arrives on all its
//! inputs and answers their hellos itself, so no stage can deadlock on
//! greetings.

mod config;
pub mod ipc;
mod ipc_links;
pub mod local;
mod port;
pub mod signal;
mod stats;
mod transport;

pub use config::{InputSpec, NodeConfig, OutputSpec, Transport, NODE_CONFIG_ENV};
pub use port::{BatchWriter, Event, Input, Output};
pub use stats::{NodeStats, PortStats, DATA_LOSS_COUNTER};
pub use transport::Batch;

use std::path::PathBuf;
use std::rc::Rc;
use std::sync::Arc;
use std::time::Instant;

use transport::{NodeInputs, NodeLink};

/// Errors of the bus.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("{dir} has {} free; a run needs at least {} of shared memory (a node that runs out dies of SIGBUS): free some, or enlarge it (Docker: --shm-size=512m)", mib(*free), mib(*need))]
    SharedMemoryLow { dir: String, free: u64, need: u64 },
    #[error("{dir}: {problem}; iceoryx2 keeps this user's run files there, so it must be a directory of this user's that nobody else may write to: remove it and run again")]
    UnsafeRootDir { dir: String, problem: String },
    #[error("environment variable {NODE_CONFIG_ENV} is not set: this service is started by `lintel run`")]
    MissingConfig,
    #[error("node configuration in {NODE_CONFIG_ENV} is invalid: {0}")]
    BadConfig(String),
    #[error("node '{node}' has no {direction} port '{port}' in its configuration")]
    UnknownPort {
        node: String,
        direction: &'static str,
        port: String,
    },
    #[error("port '{port}': {problem}")]
    Port { port: String, problem: String },
    #[error("iceoryx2: {0}")]
    Ipc(String),
    /// Files under a run's prefix that this user did not make: a symbolic
    /// link, something else than a regular file, or another user's file.
    #[error("refusing the shared memory of run '{prefix}': {}", problems.join("; "))]
    ForeignRunFiles {
        prefix: String,
        problems: Vec<String>,
    },
    #[error("port '{port}': no subscriber took data for {seconds:.1} s (is the consumer alive?)")]
    BackpressureTimeout { port: String, seconds: f64 },
    #[error("port '{port}': timed out after {seconds:.1} s waiting for {what}")]
    HandshakeTimeout {
        port: String,
        what: String,
        seconds: f64,
    },
    #[error("port '{port}': publisher {publisher} sent batch {got} where {expected} was due ({lost} batches lost)")]
    Gap {
        port: String,
        publisher: u32,
        expected: u64,
        got: u64,
        lost: u64,
    },
    #[error("stop requested")]
    Stopped,
    #[error("writing stats to {path}: {source}")]
    Stats {
        path: PathBuf,
        source: std::io::Error,
    },
}

pub(crate) fn ipc_err(e: impl std::fmt::Debug) -> BusError {
    BusError::Ipc(format!("{e:?}"))
}

/// A running node: its configuration, its transport and its counters.
pub struct Node {
    pub(crate) config: NodeConfig,
    pub(crate) transport: NodeTransport,
    /// Every input the node has open (see [`transport::NodeInputs`]).
    pub(crate) inputs: Rc<NodeInputs>,
    pub(crate) stats: Arc<stats::StatsRegistry>,
    started: Instant,
}

/// The transport a node's ports are opened on.
pub(crate) enum NodeTransport {
    Ipc(Rc<ipc::IpcNode>),
    Local(Rc<local::LocalNode>),
}

impl Node {
    /// The node as the launcher configured it (env `LINTEL_NODE_CONFIG`).
    pub fn init_from_env() -> Result<Node, BusError> {
        let raw = std::env::var(NODE_CONFIG_ENV).map_err(|_| BusError::MissingConfig)?;
        let config: NodeConfig =
            serde_json::from_str(&raw).map_err(|e| BusError::BadConfig(e.to_string()))?;
        signal::install_stop_handlers();
        Node::with_config(config, None)
    }

    /// A node from an explicit configuration (an iceoryx2 node needs no hub).
    pub fn from_config(config: NodeConfig) -> Result<Node, BusError> {
        Node::with_config(config, None)
    }

    /// A node of an in-process graph, on the given channel hub.
    pub fn in_process(config: NodeConfig, hub: Arc<local::Hub>) -> Result<Node, BusError> {
        Node::with_config(config, Some(hub))
    }

    fn with_config(config: NodeConfig, hub: Option<Arc<local::Hub>>) -> Result<Node, BusError> {
        let transport = match (&config.transport, hub) {
            (Transport::Ipc { prefix }, _) => {
                NodeTransport::Ipc(Rc::new(ipc::IpcNode::open(prefix, &config.instance_id)?))
            }
            (Transport::InProcess, Some(hub)) => {
                NodeTransport::Local(Rc::new(local::LocalNode::new(hub, &config.instance_id)))
            }
            (Transport::InProcess, None) => {
                return Err(BusError::BadConfig(
                    "an in-process node needs a channel hub".into(),
                ))
            }
        };
        Ok(Node {
            config,
            transport,
            inputs: Rc::new(NodeInputs::default()),
            stats: Arc::new(stats::StatsRegistry::default()),
            started: Instant::now(),
        })
    }

    pub fn config(&self) -> &NodeConfig {
        &self.config
    }

    /// `node-id` or `node-id.k` for replicas.
    pub fn instance_id(&self) -> &str {
        &self.config.instance_id
    }

    /// Index of this replica (0 for unreplicated nodes) and the replica count.
    pub fn replica(&self) -> (u32, u32) {
        (self.config.replica, self.config.replicas)
    }

    /// Whether a stop was requested (signal, or the launcher's stop event).
    pub fn stop_requested(&self) -> bool {
        self.link().stop_requested()
    }

    /// The node's transport, as the protocol sees it.
    pub(crate) fn link(&self) -> Rc<dyn NodeLink> {
        match &self.transport {
            NodeTransport::Ipc(n) => n.clone(),
            NodeTransport::Local(n) => n.clone(),
        }
    }

    pub fn input<P: wire::Payload>(&self, port: &str) -> Result<Input<P>, BusError> {
        let spec = self
            .config
            .inputs
            .get(port)
            .ok_or_else(|| BusError::UnknownPort {
                node: self.config.instance_id.clone(),
                direction: "input",
                port: port.to_string(),
            })?;
        Input::open(self, port, spec)
    }

    /// An output port. An output the manifest connects to nothing has no
    /// targets: its batches are counted as sent and go nowhere.
    pub fn output<P: wire::Payload>(&self, port: &str) -> Result<Output<P>, BusError> {
        let unconnected = OutputSpec {
            services: Vec::new(),
            wake: Vec::new(),
            subscribers: 0,
            live: false,
        };
        let spec = self.config.outputs.get(port).unwrap_or(&unconnected);
        Output::open(self, port, spec)
    }

    /// Record a stage counter (e.g. `invalid_ranges`) for the run summary.
    pub fn count(&self, name: &str, by: u64) {
        self.stats.count(name, by);
    }

    /// Set a stage note (e.g. the inference method) for the run summary.
    pub fn note(&self, name: &str, value: impl Into<String>) {
        self.stats.note(name, value.into());
    }

    /// Write this node's counters for the launcher's summary, and return them.
    pub fn finish(&self) -> Result<NodeStats, BusError> {
        let stats = self.stats.snapshot(
            &self.config.instance_id,
            self.started.elapsed(),
            stats::cpu_time(),
        );
        if let Some(dir) = &self.config.out_dir {
            let path = dir.join(format!("{}.stats.json", self.config.instance_id));
            stats
                .write(&path)
                .map_err(|source| BusError::Stats { path, source })?;
        }
        Ok(stats)
    }
}

/// What another thread of a node's process needs to end the node's
/// [`Node::wait`]: a thread that blocks on something outside the bus (a
/// socket, another library's queue) wakes the node when it has something
/// for it, so the node's loop blocks instead of polling. It is `Send`; the
/// thread that wakes opens it ([`WakeHandle::open`]), since iceoryx2 ports
/// belong to the thread that made them.
#[derive(Debug, Clone)]
pub struct WakeHandle(WakeTarget);

#[derive(Debug, Clone)]
enum WakeTarget {
    Ipc { prefix: String, instance: String },
    Local(crossbeam_channel::Sender<()>),
}

/// The waking end of a [`WakeHandle`], opened in the thread that uses it.
pub struct Waker(WakerPort);

enum WakerPort {
    // The node outlives its notifier (fields drop in order).
    Ipc {
        notifier: iceoryx2::port::notifier::Notifier<iceoryx2::prelude::ipc::Service>,
        _node: iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>,
    },
    Local(crossbeam_channel::Sender<()>),
}

impl WakeHandle {
    /// The waker, for the calling thread.
    pub fn open(&self) -> Result<Waker, BusError> {
        Ok(Waker(match &self.0 {
            WakeTarget::Ipc { prefix, instance } => {
                let (node, notifier) = ipc::open_waker(prefix, instance)?;
                WakerPort::Ipc {
                    notifier,
                    _node: node,
                }
            }
            WakeTarget::Local(tx) => WakerPort::Local(tx.clone()),
        }))
    }
}

impl Waker {
    /// Ends the node's current or next [`Node::wait`].
    pub fn wake(&self) -> Result<(), BusError> {
        match &self.0 {
            WakerPort::Ipc { notifier, .. } => {
                notifier.notify().map_err(ipc_err)?;
            }
            // A full channel already holds a wake-up.
            WakerPort::Local(tx) => {
                let _ = tx.try_send(());
            }
        }
        Ok(())
    }
}

impl Node {
    /// A handle another thread of this process wakes this node with.
    pub fn wake_handle(&self) -> WakeHandle {
        WakeHandle(match &self.transport {
            NodeTransport::Local(n) => WakeTarget::Local(n.waker(&self.config.instance_id)),
            NodeTransport::Ipc(n) => WakeTarget::Ipc {
                prefix: n.prefix.clone(),
                instance: self.config.instance_id.clone(),
            },
        })
    }
}

/// The line a node writes on stderr to tell the launcher that another node
/// of the run (`instance`, process `pid` if known) has stalled: the launcher
/// owns the processes, so it kills that one and its restart policy applies.
pub fn stall_report(instance: &str, pid: Option<u32>) -> String {
    format!("@stalled {instance} {}", pid.unwrap_or(0))
}

/// The instance and pid of a [`stall_report`] line.
pub fn parse_stall_report(line: &str) -> Option<(String, Option<u32>)> {
    let rest = line.strip_prefix("@stalled ")?;
    let mut it = rest.split_whitespace();
    let instance = it.next()?.to_string();
    let pid: u32 = it.next()?.parse().ok()?;
    if it.next().is_some() {
        return None;
    }
    Some((instance, (pid != 0).then_some(pid)))
}

#[cfg(test)]
mod stall_report_tests {
    #[test]
    fn a_stall_report_reads_back() {
        let l = super::stall_report("map-worker.1", Some(42));
        assert_eq!(
            super::parse_stall_report(&l),
            Some(("map-worker.1".to_string(), Some(42)))
        );
        let l = super::stall_report("map-worker.0", None);
        assert_eq!(
            super::parse_stall_report(&l),
            Some(("map-worker.0".to_string(), None))
        );
        assert_eq!(super::parse_stall_report("@stalled x y"), None);
        assert_eq!(super::parse_stall_report("stalled x 1"), None);
    }
}

/// Bytes as MiB for messages (`0.3 MiB`).
fn mib(bytes: u64) -> String {
    format!("{:.1} MiB", bytes as f64 / (1u64 << 20) as f64)
}
