use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

/// The environment variable through which the launcher hands a node its
/// [`NodeConfig`] as JSON.
pub const NODE_CONFIG_ENV: &str = "LINTEL_NODE_CONFIG";

/// How the node's ports are carried.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Transport {
    /// iceoryx2 shared memory; `prefix` is the run's `config.global.prefix`,
    /// so parallel runs never see each other's services.
    Ipc { prefix: String },
    /// crossbeam channels between threads of one process.
    InProcess,
}

/// Where an input reads from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputSpec {
    /// Service (edge) name, e.g. `segmenter/segments`.
    pub service: String,
    /// Publishers that feed the service; the input is closed when all sent `End`.
    pub publishers: u32,
    /// A live edge (a live view's feed): its publishers never wait for this
    /// input, which may be opened late and miss frames; a gap in a
    /// publisher's numbers is counted as skipped, not lost.
    #[serde(default, skip_serializing_if = "is_false")]
    pub live: bool,
}

/// Where an output writes to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutputSpec {
    /// One service per target; more than one when the output fans out to
    /// replicas (the partitioner's per-worker services).
    pub services: Vec<String>,
    /// Node instance to wake for each service (its consumer).
    pub wake: Vec<String>,
    /// Subscribers expected on each service before data flows.
    pub subscribers: u32,
    /// A live output (see [`InputSpec::live`]): no handshake and no
    /// backpressure; a batch that finds no room, or nobody listening, is
    /// not delivered.
    #[serde(default, skip_serializing_if = "is_false")]
    pub live: bool,
}

fn is_false(b: &bool) -> bool {
    !*b
}

/// Everything a node needs to know about its place in the graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeConfig {
    /// `node-id` or `node-id.k`.
    pub instance_id: String,
    pub node_id: String,
    pub replica: u32,
    pub replicas: u32,
    pub transport: Transport,
    pub inputs: BTreeMap<String, InputSpec>,
    pub outputs: BTreeMap<String, OutputSpec>,
    /// Run output directory (`out/<run-id>/`), if any.
    pub out_dir: Option<PathBuf>,
    /// How long a publisher waits for a full subscriber before it gives up.
    #[serde(with = "millis")]
    pub backpressure_timeout: Duration,
    /// How long a publisher waits for its subscribers to connect.
    #[serde(with = "millis")]
    pub connect_timeout: Duration,
}

impl NodeConfig {
    pub fn new(node_id: &str, replica: u32, replicas: u32, transport: Transport) -> Self {
        let instance_id = if replicas > 1 {
            format!("{node_id}.{replica}")
        } else {
            node_id.to_string()
        };
        NodeConfig {
            instance_id,
            node_id: node_id.to_string(),
            replica,
            replicas,
            transport,
            inputs: BTreeMap::new(),
            outputs: BTreeMap::new(),
            out_dir: None,
            backpressure_timeout: Duration::from_secs(60),
            connect_timeout: Duration::from_secs(30),
        }
    }

    pub fn to_env_value(&self) -> String {
        serde_json::to_string(self).expect("node config serialises")
    }
}

mod millis {
    use serde::{Deserialize, Deserializer, Serializer};
    use std::time::Duration;
    pub fn serialize<S: Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u64(d.as_millis() as u64)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Duration, D::Error> {
        Ok(Duration::from_millis(u64::deserialize(d)?))
    }
}
