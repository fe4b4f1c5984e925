//! The parsed manifest: the graph section and its nodes.

use crate::catalogue::{Catalogue, PayloadType, ServiceInfo};
use crate::problem::Location;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

/// Default grace between a cooperative stop request and SIGTERM (and again
/// between SIGTERM and SIGKILL).
pub const DEFAULT_STOP_GRACE: Duration = Duration::from_secs(2);
pub const DEFAULT_MAX_RESTARTS: u32 = 3;
pub const DEFAULT_RESTART_DELAY: Duration = Duration::from_millis(500);

/// A whole manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct Manifest {
    /// The file it was read from, as given (used in messages and to resolve
    /// relative `path`s).
    pub file: PathBuf,
    pub graph: GraphSpec,
    /// In file order.
    pub nodes: Vec<NodeSpec>,
    /// The services it was read against.
    pub catalogue: Catalogue,
    /// The `[remote]` section: map workers on other hosts.
    pub remote: Option<RemoteSpec>,
}

/// The `[remote]` section: the run takes map workers from other hosts.
#[derive(Debug, Clone, PartialEq)]
pub struct RemoteSpec {
    /// The endpoint remote workers connect to (`tcp/HOST:PORT`), checked by
    /// the launcher, which knows the transport.
    pub listen: String,
    /// How many remote workers the run takes at once.
    pub slots: u32,
    /// Mutual TLS (with a `tls/` endpoint): the certificate authority, the
    /// run's certificate and its private key, as written (relative to the
    /// manifest's directory).
    pub ca: Option<PathBuf>,
    pub certificate: Option<PathBuf>,
    pub key: Option<PathBuf>,
    pub locations: Locations,
}

/// Remote workers a run takes at once unless `[remote] slots` says.
pub const DEFAULT_REMOTE_SLOTS: u32 = 2;

/// The `[graph]` section.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphSpec {
    pub name: String,
    pub stop_grace: Duration,
    /// Whether nodes may name an explicit binary `path`.
    pub allow_external_binaries: bool,
    pub locations: Locations,
}

/// Which binary a node runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BinarySource {
    /// A workspace service binary, found next to the `lintel` executable.
    Service(String),
    /// An explicit path, relative to the manifest's directory.
    Path(PathBuf),
}

/// The most processes (replicas) of one node. Every replica of a node
/// publishes on the one edge its consumer reads, and the bus sets each edge up
/// for at most this many publishers (`bus::ipc::MAX_PUBLISHERS`; the launcher
/// asserts the two agree). `"auto"` is capped to it.
pub const MAX_REPLICAS: u32 = 64;

/// How many processes run a node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Replicas {
    Count(u32),
    /// One per core.
    Auto,
}

impl Replicas {
    /// The number of processes on a machine with `cores` cores (at least 1;
    /// `"auto"` at most [`MAX_REPLICAS`]).
    pub fn count(self, cores: usize) -> usize {
        match self {
            Replicas::Count(n) => n as usize,
            Replicas::Auto => cores.clamp(1, MAX_REPLICAS as usize),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    Never,
    OnFailure,
}

/// Where an input reads from: `"node-id/output"`.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct InputRef {
    pub node: String,
    pub output: String,
}

impl std::fmt::Display for InputRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.node, self.output)
    }
}

/// One `[[node]]`.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeSpec {
    pub id: String,
    pub binary: BinarySource,
    /// Passed as argv, never through a shell.
    pub args: Vec<String>,
    pub env: BTreeMap<String, String>,
    /// Input port name → where it reads from.
    pub inputs: BTreeMap<String, InputRef>,
    /// Output name → payload type. For a known service, the catalogue's
    /// outputs when the manifest does not declare them.
    pub outputs: BTreeMap<String, PayloadType>,
    pub replicas: Replicas,
    pub restart: RestartPolicy,
    pub max_restarts: u32,
    pub restart_delay: Duration,
    /// This node's exit (success or failure) shuts the graph down.
    pub critical: bool,
    /// CPUs its processes (every replica) may run on; empty: any.
    pub cpus: Vec<usize>,
    pub locations: Locations,
}

impl NodeSpec {
    /// A node running `service` with its declared outputs and every other
    /// field at its default (for manifests built in code).
    pub fn for_service(id: impl Into<String>, service: &ServiceInfo) -> NodeSpec {
        let mut node = NodeSpec::unnamed_service(id);
        node.binary = BinarySource::Service(service.name.to_string());
        node.outputs = service
            .outputs
            .iter()
            .map(|p| (p.name.to_string(), p.payload))
            .collect();
        node
    }

    /// A node with every field at its default, its service not yet named.
    pub(crate) fn unnamed_service(id: impl Into<String>) -> NodeSpec {
        NodeSpec {
            id: id.into(),
            binary: BinarySource::Service(String::new()),
            args: Vec::new(),
            env: BTreeMap::new(),
            inputs: BTreeMap::new(),
            outputs: BTreeMap::new(),
            replicas: Replicas::Count(1),
            restart: RestartPolicy::Never,
            max_restarts: DEFAULT_MAX_RESTARTS,
            restart_delay: DEFAULT_RESTART_DELAY,
            critical: false,
            cpus: Vec::new(),
            locations: Locations::default(),
        }
    }

    /// The service name, if the node runs a workspace service.
    pub fn service(&self) -> Option<&str> {
        match &self.binary {
            BinarySource::Service(s) => Some(s),
            BinarySource::Path(_) => None,
        }
    }
}

/// Where each field was written, for messages: keys are field names, dotted
/// for map entries (`inputs.scans`); `""` is the table itself.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Locations(pub BTreeMap<String, Location>);

impl Locations {
    /// The location of `field`, else of the table, else of the `id` field.
    pub fn of(&self, field: &str) -> Option<Location> {
        self.0
            .get(field)
            .or_else(|| self.0.get(""))
            .or_else(|| self.0.get("id"))
            .copied()
    }

    /// Whether `field` was written in the file (rather than defaulted).
    pub fn has(&self, field: &str) -> bool {
        self.0.contains_key(field)
    }
}
