//! The built-in catalogue of lintel's services: which input ports each one
//! needs and which outputs it produces, with their payload types.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// The kind of data that flows along an edge of the process graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PayloadType {
    Scans,
    Segments,
    Features,
    Partitions,
    Labels,
}

impl PayloadType {
    pub const ALL: [PayloadType; 5] = [
        PayloadType::Scans,
        PayloadType::Segments,
        PayloadType::Features,
        PayloadType::Partitions,
        PayloadType::Labels,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            PayloadType::Scans => "scans",
            PayloadType::Segments => "segments",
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
            .ok_or_else(|| format!("unknown payload type '{s}' (expected one of scans, segments, features, partitions, labels)"))
    }
}

/// One port (input or output) of a service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Port {
    pub name: &'static str,
    pub payload: PayloadType,
    /// An input the service runs without (the live view's): never missing.
    pub optional: bool,
}

/// What the catalogue knows about one service binary.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceInfo {
    /// The binary's file name (next to the `lintel` executable).
    pub name: &'static str,
    /// Every input is required.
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

const NO_CHANNELS: Channels = Channels {
    answered: None,
    announces: None,
    reads: None,
};

impl ServiceInfo {
    pub fn input(&self, name: &str) -> Option<&Port> {
        self.inputs.iter().find(|p| p.name == name)
    }

    pub fn output(&self, name: &str) -> Option<&Port> {
        self.outputs.iter().find(|p| p.name == name)
    }
}

const fn port(name: &'static str, payload: PayloadType) -> Port {
    Port {
        name,
        payload,
        optional: false,
    }
}

const fn optional_port(name: &'static str, payload: PayloadType) -> Port {
    Port {
        name,
        payload,
        optional: true,
    }
}

/// The known services, in pipeline order.
pub const CATALOGUE: &[ServiceInfo] = &[
    ServiceInfo {
        name: "scan-reader",
        inputs: &[],
        // `live_scans`: the newest scan at most 30 times a second, for a
        // live view (wired by `lintel run --foxglove`).
        outputs: &[
            port("scans", PayloadType::Scans),
            port("live_scans", PayloadType::Scans),
        ],
        channels: NO_CHANNELS,
        summary: "replays the laser scans of an MCAP recording",
    },
    ServiceInfo {
        name: "segment-source",
        inputs: &[],
        outputs: &[port("segments", PayloadType::Segments)],
        channels: NO_CHANNELS,
        summary: "reads a segment map file and publishes its segments",
    },
    ServiceInfo {
        name: "segmenter",
        inputs: &[port("scans", PayloadType::Scans)],
        // `live_segments`: the segments changed since the last frame, at
        // most 30 frames a second, for a live view.
        outputs: &[
            port("segments", PayloadType::Segments),
            port("live_segments", PayloadType::Segments),
        ],
        channels: NO_CHANNELS,
        summary: "extracts line segments from scans and fuses them into a map",
    },
    ServiceInfo {
        name: "feature-builder",
        inputs: &[port("segments", PayloadType::Segments)],
        outputs: &[port("features", PayloadType::Features)],
        channels: NO_CHANNELS,
        summary: "computes segment features and spatial relations",
    },
    ServiceInfo {
        name: "partitioner",
        inputs: &[port("features", PayloadType::Features)],
        outputs: &[port("partitions", PayloadType::Partitions)],
        channels: Channels {
            answered: Some(Answered {
                output: "partitions",
                answers: "acks",
            }),
            announces: Some("plans"),
            reads: None,
        },
        summary: "splits the relational graph into independent partitions",
    },
    ServiceInfo {
        name: "map-worker",
        inputs: &[port("partitions", PayloadType::Partitions)],
        outputs: &[port("labels", PayloadType::Labels)],
        channels: NO_CHANNELS,
        summary: "grounds the CRALC model on a partition and runs MAP inference",
    },
    ServiceInfo {
        name: "label-aggregator",
        // `live_scans` and `live_segments` feed the live view (`--foxglove`).
        inputs: &[
            port("labels", PayloadType::Labels),
            optional_port("live_scans", PayloadType::Scans),
            optional_port("live_segments", PayloadType::Segments),
        ],
        outputs: &[],
        channels: Channels {
            answered: None,
            announces: None,
            reads: Some("plans"),
        },
        summary: "collects the labels of all partitions into the labelled map",
    },
];

/// The catalogue entry of a service, if it is a known one.
pub fn service_info(name: &str) -> Option<&'static ServiceInfo> {
    CATALOGUE.iter().find(|s| s.name == name)
}
