//! What a service declares of itself — which input ports it needs and which
//! outputs it produces, with their payload types, and the channels the
//! launcher adds — and the [`Catalogue`] of the services a manifest may name.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// The kind of data that flows along an edge of the process graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PayloadType {
    Scans,
    Segments,
    Names,
    Features,
    Partitions,
    Labels,
}

impl PayloadType {
    pub const ALL: [PayloadType; 6] = [
        PayloadType::Scans,
        PayloadType::Segments,
        PayloadType::Names,
        PayloadType::Features,
        PayloadType::Partitions,
        PayloadType::Labels,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            PayloadType::Scans => "scans",
            PayloadType::Segments => "segments",
            PayloadType::Names => "names",
            PayloadType::Features => "features",
            PayloadType::Partitions => "partitions",
            PayloadType::Labels => "labels",
        }
    }
}

impl fmt::Display for PayloadType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for PayloadType {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        PayloadType::ALL
            .into_iter()
            .find(|p| p.as_str() == s)
            .ok_or_else(|| format!("unknown payload type '{s}' (expected one of scans, segments, names, features, partitions, labels)"))
    }
}

/// One port (input or output) of a service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Port {
    pub name: &'static str,
    pub payload: PayloadType,
    /// An input the service runs without (the live view's): never missing.
    pub optional: bool,
    /// A live view's port: lossy by design. A live output never waits for a
    /// consumer (no handshake, no backpressure: a full or absent subscriber
    /// misses the frame), and a live input may be opened late, when someone
    /// watches, and holds up nobody's end. An edge is live when its
    /// producer's output is.
    pub live: bool,
}

/// What the catalogue knows about one service binary.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceInfo {
    /// The binary's file name (next to the `lintel` executable).
    pub name: &'static str,
    /// Its inputs, each required unless [`Port::optional`].
    pub inputs: &'static [Port],
    pub outputs: &'static [Port],
    /// Channels the launcher adds beside the manifest's edges, declared here
    /// rather than inferred from service names.
    pub channels: Channels,
    pub summary: &'static str,
}

/// A service's channels that the manifest does not spell out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Channels {
    /// The consumers of this output answer on a port of the same name as
    /// `answers`: their output, this service's input (the map workers' acks
    /// to the partitioner, which balances load on what is in flight).
    pub answered: Option<Answered>,
    /// This service publishes on this port to every node whose service
    /// reads it ([`Channels::reads`]): the partitioner's plans.
    pub announces: Option<&'static str>,
    /// This service reads what others announce on this port.
    pub reads: Option<&'static str>,
}

/// See [`Channels::answered`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Answered {
    pub output: &'static str,
    pub answers: &'static str,
}

impl Channels {
    /// No channel beside the manifest's edges.
    pub const NONE: Channels = Channels {
        answered: None,
        announces: None,
        reads: None,
    };
}

impl ServiceInfo {
    pub fn input(&self, name: &str) -> Option<&Port> {
        self.inputs.iter().find(|p| p.name == name)
    }

    pub fn output(&self, name: &str) -> Option<&Port> {
        self.outputs.iter().find(|p| p.name == name)
    }
}

/// A required port.
pub const fn port(name: &'static str, payload: PayloadType) -> Port {
    Port {
        name,
        payload,
        optional: false,
        live: false,
    }
}

/// An optional input (see [`Port::optional`]).
pub const fn optional_port(name: &'static str, payload: PayloadType) -> Port {
    Port {
        name,
        payload,
        optional: true,
        live: false,
    }
}

/// A live view's port (see [`Port::live`]): as an input, also optional.
pub const fn live_port(name: &'static str, payload: PayloadType) -> Port {
    Port {
        name,
        payload,
        optional: true,
        live: true,
    }
}

/// The services a manifest may name, each declared beside its service's
/// code (its stage's `INFO`) and gathered by the launcher: the manifest
/// crate itself knows no service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Catalogue(pub &'static [ServiceInfo]);

impl Catalogue {
    /// The entry of a service, if it is a known one.
    pub fn service(&self, name: &str) -> Option<&'static ServiceInfo> {
        self.0.iter().find(|s| s.name == name)
    }

    /// Every known service's name, in catalogue order.
    pub fn names(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.0.iter().map(|s| s.name)
    }
}
