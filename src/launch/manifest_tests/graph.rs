//! The manifest as a process graph: the shipped manifests, edges, order,
//! replica expansion, binary resolution and the pictures.

use super::common;

use manifest::*;
use std::path::{Path, PathBuf};

fn launch(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("launch")
        .join(name)
}

/// The node ids in the order the launcher starts them.
fn node_order(m: &Manifest) -> Vec<&str> {
    m.topological_order()
        .unwrap()
        .iter()
        .map(|n| n.id.as_str())
        .collect()
}

#[test]
fn the_default_manifest_is_the_laser_pipeline() {
    let m =
        load_manifest(&launch("default.toml"), common::LINTEL).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(m.graph.name, "default");
    assert_eq!(m.graph.stop_grace, std::time::Duration::from_secs(2));
    assert_eq!(
        node_order(&m),
        [
            "scan-reader",
            "segmenter",
            "feature-builder",
            "partitioner",
            "map-worker",
            "label-aggregator"
        ]
    );
    let worker = m.node("map-worker").unwrap();
    assert_eq!(worker.replicas, Replicas::Auto);
    assert_eq!(worker.restart, RestartPolicy::OnFailure);
    assert!(m.node("label-aggregator").unwrap().critical);
    assert_eq!(m.edges().len(), 5);
    assert!(m.edges().iter().all(|e| e.payload.is_some()));
}

#[test]
fn the_segments_manifest_starts_from_a_segment_map() {
    let m =
        load_manifest(&launch("segments.toml"), common::LINTEL).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        node_order(&m),
        [
            "segment-source",
            "feature-builder",
            "partitioner",
            "map-worker",
            "label-aggregator"
        ]
    );
    let first = &m.edges()[0];
    assert_eq!(
        (
            first.from.as_str(),
            first.output.as_str(),
            first.to.as_str(),
            first.payload
        ),
        (
            "segment-source",
            "segments",
            "feature-builder",
            Some(PayloadType::Segments)
        )
    );
}

#[test]
fn replicas_expand_to_numbered_instances_that_feed_every_consumer() {
    let m = load_manifest(&launch("default.toml"), common::LINTEL).unwrap();
    let instances = m.expand_replicas(3);
    let ids: Vec<&str> = instances.iter().map(|i| i.instance_id.as_str()).collect();
    assert_eq!(
        ids,
        [
            "scan-reader",
            "segmenter",
            "feature-builder",
            "partitioner",
            "map-worker.0",
            "map-worker.1",
            "map-worker.2",
            "label-aggregator"
        ]
    );
    let agg = instances.last().unwrap();
    assert_eq!(agg.inputs.len(), 1);
    assert_eq!(agg.inputs[0].input, "labels");
    assert_eq!(
        agg.inputs[0].from,
        ["map-worker.0", "map-worker.1", "map-worker.2"]
    );
    let w1 = &instances[5];
    assert_eq!(
        (w1.node_id.as_str(), w1.replica, w1.replicas),
        ("map-worker", 1, 3)
    );
    assert_eq!(w1.inputs[0].from, ["partitioner"]);
    // "auto" on a machine that reports no cores still runs one worker.
    assert_eq!(
        m.expand_replicas(0)
            .iter()
            .filter(|i| i.node_id == "map-worker")
            .count(),
        1
    );
}

#[test]
fn a_fixed_replica_count_ignores_cores() {
    let text = "[[node]]\nid = \"segment-source\"\nservice = \"segment-source\"\nreplicas = 2\n";
    let m = parse_manifest(text, Path::new("x.toml"), common::LINTEL).unwrap();
    let ids: Vec<String> = m
        .expand_replicas(16)
        .into_iter()
        .map(|i| i.instance_id)
        .collect();
    assert_eq!(ids, ["segment-source.0", "segment-source.1"]);
}

#[test]
fn services_resolve_next_to_the_executable() {
    let dir = tempfile::tempdir().unwrap();
    let m = load_manifest(&launch("default.toml"), common::LINTEL).unwrap();
    let reader = m.node("scan-reader").unwrap();
    let err = m.resolve_binary(reader, dir.path()).unwrap_err();
    let expected = dir
        .path()
        .join(format!("scan-reader{}", std::env::consts::EXE_SUFFIX));
    assert_eq!(
        err,
        ResolveError::NotFound {
            node: "scan-reader".into(),
            path: expected.clone()
        }
    );
    assert!(
        err.to_string().contains("node 'scan-reader'")
            && err.to_string().contains(&expected.display().to_string())
    );
    std::fs::write(&expected, b"").unwrap();
    assert_eq!(m.resolve_binary(reader, dir.path()).unwrap(), expected);
}

#[test]
fn explicit_paths_resolve_relative_to_the_manifest_only_when_allowed() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("bin")).unwrap();
    std::fs::write(dir.path().join("bin/custom"), b"").unwrap();
    let body =
        "[[node]]\nid = \"custom\"\npath = \"bin/custom\"\noutputs = { segments = \"segments\" }\n";
    let file = dir.path().join("m.toml");
    std::fs::write(
        &file,
        format!("[graph]\nallow_external_binaries = true\n{body}"),
    )
    .unwrap();
    let m = load_manifest(&file, common::LINTEL).unwrap();
    let node = m.node("custom").unwrap();
    assert_eq!(
        m.resolve_binary(node, Path::new("/nonexistent")).unwrap(),
        dir.path().join("bin/custom")
    );

    // A manifest built in code cannot bypass the rule either.
    let mut locked = m.clone();
    locked.graph.allow_external_binaries = false;
    assert!(matches!(
        locked.resolve_binary(node, Path::new("/nonexistent")),
        Err(ResolveError::ExternalNotAllowed { .. })
    ));
}

#[test]
fn a_service_name_cannot_be_a_path() {
    let mut node = NodeSpec::for_service("evil", common::service("segmenter"));
    node.binary = BinarySource::Service("../../bin/sh".into());
    let m = Manifest {
        file: "x.toml".into(),
        graph: GraphSpec {
            name: "x".into(),
            stop_grace: DEFAULT_STOP_GRACE,
            allow_external_binaries: false,
            locations: Locations::default(),
        },
        nodes: vec![node.clone()],
        catalogue: common::LINTEL,
        remote: None,
    };
    assert!(matches!(
        m.resolve_binary(&node, Path::new(".")),
        Err(ResolveError::NotAServiceName { .. })
    ));
    // And validation calls it an unknown service.
    assert_eq!(validate(&m)[0].kind, ProblemKind::UnknownService);
}

#[test]
fn validate_works_on_manifests_built_in_code() {
    let mut src = NodeSpec::for_service("src", common::service("segment-source"));
    src.replicas = Replicas::Count(0);
    let fb = NodeSpec::for_service("fb", common::service("feature-builder"));
    let m = Manifest {
        file: "built-in".into(),
        graph: GraphSpec {
            name: "x".into(),
            stop_grace: DEFAULT_STOP_GRACE,
            allow_external_binaries: false,
            locations: Locations::default(),
        },
        nodes: vec![src, fb],
        catalogue: common::LINTEL,
        remote: None,
    };
    let shown: Vec<String> = validate(&m).iter().map(|p| p.to_string()).collect();
    assert_eq!(
        shown,
        [
            "built-in: node 'src', field 'replicas': replicas must be at least 1 (or \"auto\")",
            "built-in: node 'fb': service 'feature-builder' needs input 'segments' (segments): add inputs = { segments = \"node-id/output\" }",
        ]
    );
}

#[test]
fn mermaid_and_dot_show_every_node_and_edge() {
    let m = load_manifest(&launch("default.toml"), common::LINTEL).unwrap();
    let mermaid = m.to_mermaid();
    assert!(mermaid.starts_with("flowchart LR\n"));
    assert!(
        mermaid.contains("n4[\"map-worker<br/>× auto\"]"),
        "{mermaid}"
    );
    assert!(mermaid.contains("n0 -->|\"scans\"| n1"), "{mermaid}");
    assert_eq!(mermaid.matches("-->").count(), 5);
    let dot = m.to_dot();
    assert!(dot.starts_with("digraph \"default\" {"));
    assert!(
        dot.contains("\"partitioner\" -> \"map-worker\" [label=\"partitions\"];"),
        "{dot}"
    );
    assert_eq!(dot.matches(" -> ").count(), 5);
}

#[test]
fn edge_labels_name_ports_when_they_differ_from_the_type() {
    let text = "[graph]\nallow_external_binaries = true\n[[node]]\nid = \"src\"\npath = \"bin/src\"\noutputs = { out = \"segments\" }\n[[node]]\nid = \"fb\"\nservice = \"feature-builder\"\ninputs = { segments = \"src/out\" }\n";
    let m =
        parse_manifest(text, Path::new("x.toml"), common::LINTEL).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        m.to_dot().contains("[label=\"out → segments : segments\"]"),
        "{}",
        m.to_dot()
    );
}

#[test]
fn extra_nodes_are_drawn_with_the_edges_of_the_node_they_stand_beside() {
    let m = load_manifest(&launch("segments.toml"), common::LINTEL).unwrap();
    let extra = ExtraNode {
        label: "remote worker 1\nslot 2".into(),
        like: "map-worker".into(),
    };
    let mermaid = m.to_mermaid_with(std::slice::from_ref(&extra));
    assert!(
        mermaid.contains("x0[\"remote worker 1<br/>slot 2\"]"),
        "{mermaid}"
    );
    assert!(mermaid.contains("-.->|\"partitions\"| x0"), "{mermaid}");
    assert!(mermaid.contains("x0 -.->|\"labels\"|"), "{mermaid}");
    let dot = m.to_dot_with(&[extra]);
    assert!(dot.contains("\"partitioner\" -> \"extra-0\""), "{dot}");
    assert!(dot.contains("\"extra-0\" -> \"label-aggregator\""), "{dot}");
    assert_eq!(m.to_mermaid(), m.to_mermaid_with(&[]));
}
