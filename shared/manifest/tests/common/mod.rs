//! The catalogue these tests read manifests against: lintel's services as
//! they declare themselves (the manifest crate knows no service of its own).
//! The launcher's test `the_manifest_tests_use_the_services_as_declared`
//! checks that this copy equals the services' declarations.

#![allow(dead_code)]

use manifest::{optional_port, port, Answered, Catalogue, Channels, PayloadType, ServiceInfo};

pub const LINTEL: Catalogue = Catalogue(&[
    ServiceInfo {
        name: "scan-reader",
        inputs: &[],
        outputs: &[
            port("scans", PayloadType::Scans),
            port("live_scans", PayloadType::Scans),
        ],
        channels: Channels::NONE,
        summary: "replays the laser scans of an MCAP recording",
    },
    ServiceInfo {
        name: "segment-source",
        inputs: &[],
        outputs: &[
            port("segments", PayloadType::Segments),
            port("names", PayloadType::Names),
        ],
        channels: Channels::NONE,
        summary: "reads a segment map file and publishes its segments and their ids",
    },
    ServiceInfo {
        name: "segmenter",
        inputs: &[port("scans", PayloadType::Scans)],
        outputs: &[
            port("segments", PayloadType::Segments),
            port("live_segments", PayloadType::Segments),
        ],
        channels: Channels::NONE,
        summary: "extracts line segments from scans and fuses them into a map",
    },
    ServiceInfo {
        name: "feature-builder",
        inputs: &[port("segments", PayloadType::Segments)],
        outputs: &[port("features", PayloadType::Features)],
        channels: Channels::NONE,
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
        channels: Channels::NONE,
        summary: "grounds the CRALC model on a partition and runs MAP inference",
    },
    ServiceInfo {
        name: "label-aggregator",
        inputs: &[
            port("labels", PayloadType::Labels),
            optional_port("names", PayloadType::Names),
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
]);

/// The declaration of one of [`LINTEL`]'s services.
pub fn service(name: &str) -> &'static ServiceInfo {
    LINTEL
        .service(name)
        .unwrap_or_else(|| panic!("no service {name}"))
}
