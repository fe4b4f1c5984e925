//! Every kind of manifest problem, each asserted with its file:line:column,
//! node, field and message.

use super::common;

use manifest::{parse_manifest, ProblemKind};
use std::path::Path;

const FILE: &str = "launch/x.toml";

/// The displayed problems of `text`, in file order (empty if it loads).
fn problems(text: &str) -> Vec<String> {
    match parse_manifest(text, Path::new(FILE), common::LINTEL) {
        Ok(_) => Vec::new(),
        Err(e) => e.problems.iter().map(|p| p.to_string()).collect(),
    }
}

fn kinds(text: &str) -> Vec<ProblemKind> {
    match parse_manifest(text, Path::new(FILE), common::LINTEL) {
        Ok(_) => Vec::new(),
        Err(e) => e.problems.iter().map(|p| p.kind).collect(),
    }
}

/// A valid three-node pipeline to break one piece at a time.
const SOURCE: &str = r#"[[node]]
id = "segment-source"
service = "segment-source"
"#;

#[test]
fn a_valid_manifest_loads() {
    let text = format!(
        "{SOURCE}
[[node]]
id = \"feature-builder\"
service = \"feature-builder\"
inputs = {{ segments = \"segment-source/segments\" }}
"
    );
    assert_eq!(problems(&text), Vec::<String>::new());
}

#[test]
fn syntax_error() {
    let text = "[[node]]\nid = \"a\nservice = \"b\"\n";
    let p = problems(text);
    assert_eq!(p.len(), 1, "{p:?}");
    assert!(p[0].starts_with("launch/x.toml:2:"), "{}", p[0]);
    assert!(p[0].contains("invalid TOML"), "{}", p[0]);
    assert_eq!(kinds(text), vec![ProblemKind::Syntax]);
}

#[test]
fn duplicate_key_is_a_syntax_error() {
    let text = "[[node]]\nid = \"a\"\nid = \"b\"\nservice = \"segment-source\"\n";
    let p = problems(text);
    assert_eq!(kinds(text), vec![ProblemKind::Syntax]);
    assert!(p[0].starts_with("launch/x.toml:3:1: "), "{}", p[0]);
    assert!(p[0].contains("duplicate key"), "{}", p[0]);
}

#[test]
fn unknown_fields_are_all_reported_with_a_suggestion() {
    let text = format!(
        "{SOURCE}servcie = \"x\"\nreplica = 2\n\n[graph]\nstop_grase = \"1s\"\n\n[nodes]\n"
    );
    assert_eq!(
        problems(&text),
        vec![
            "launch/x.toml:4:1: node 'segment-source', field 'servcie': unknown field 'servcie' (did you mean 'service'?)",
            "launch/x.toml:5:1: node 'segment-source', field 'replica': unknown field 'replica' (did you mean 'replicas'?)",
            "launch/x.toml:8:1: field 'graph.stop_grase': unknown field 'stop_grase' (did you mean 'stop_grace'?)",
            "launch/x.toml:10:2: field 'nodes': unknown field 'nodes' (did you mean 'node'?)",
        ]
    );
}

#[test]
fn wrong_value_types() {
    let text = "[[node]]\nid = \"segment-source\"\nservice = \"segment-source\"\nargs = [\"--rate\", 0]\ncritical = \"yes\"\n";
    let p = problems(text);
    assert_eq!(p.len(), 2, "{p:?}");
    assert!(p[0].starts_with("launch/x.toml:4:8: node 'segment-source', field 'args': invalid type: integer `0`, expected a string"), "{}", p[0]);
    assert!(
        p[0].ends_with("(args is an array of strings: quote numbers, e.g. [\"--rate\", \"0\"])"),
        "{}",
        p[0]
    );
    assert_eq!(p[1], "launch/x.toml:5:12: node 'segment-source', field 'critical': invalid type: string \"yes\", expected a boolean");
}

#[test]
fn unknown_restart_policy_and_payload_type() {
    let text = "[[node]]\nid = \"segment-source\"\nservice = \"segment-source\"\nrestart = \"always\"\noutputs = { segments = \"segmnts\" }\n";
    assert_eq!(
        problems(text),
        vec![
            "launch/x.toml:4:11: node 'segment-source', field 'restart': unknown variant `always`, expected `never` or `on-failure`",
            "launch/x.toml:5:24: node 'segment-source', field 'outputs.segments': unknown variant `segmnts`, expected one of `scans`, `segments`, `names`, `features`, `partitions`, `labels`",
        ]
    );
}

#[test]
fn missing_id_and_missing_service() {
    let text = "[[node]]\nservice = \"segment-source\"\n\n[[node]]\nid = \"b\"\n";
    assert_eq!(
        problems(text),
        vec![
            "launch/x.toml:1:1: node '#1', field 'id': missing field 'id'",
            "launch/x.toml:4:1: node 'b', field 'service': missing field 'service' (or an explicit 'path')",
        ]
    );
}

#[test]
fn a_file_without_nodes() {
    assert_eq!(
        problems("[graph]\nname = \"empty\"\n"),
        vec!["launch/x.toml:1:1: field 'node': the manifest has no [[node]]"]
    );
}

#[test]
fn bad_id() {
    let text = "[[node]]\nid = \"Segment_Source\"\nservice = \"segment-source\"\n";
    assert_eq!(
        problems(text),
        vec!["launch/x.toml:2:6: node 'Segment_Source', field 'id': 'Segment_Source' is not a kebab-case id (lowercase letters, digits and single '-', starting with a letter)"]
    );
}

#[test]
fn duplicate_id() {
    let text = format!("{SOURCE}\n{SOURCE}");
    assert_eq!(
        problems(&text),
        vec!["launch/x.toml:6:6: node 'segment-source', field 'id': duplicate id 'segment-source' (first defined at line 2)"]
    );
}

#[test]
fn input_from_an_unknown_node() {
    let text = "[[node]]\nid = \"scan-reader\"\nservice = \"scan-reader\"\n\n[[node]]\nid = \"segmenter\"\nservice = \"segmenter\"\ninputs = { scans = \"scan-redaer/scans\" }\n";
    assert_eq!(
        problems(text),
        vec!["launch/x.toml:8:20: node 'segmenter', field 'inputs.scans': unknown node 'scan-redaer' (did you mean 'scan-reader'?)"]
    );
    assert_eq!(kinds(text), vec![ProblemKind::UnknownNode]);
}

#[test]
fn input_from_an_unknown_output() {
    let text = format!("{SOURCE}\n[[node]]\nid = \"fb\"\nservice = \"feature-builder\"\ninputs = {{ segments = \"segment-source/segs\" }}\n");
    assert_eq!(
        problems(&text),
        vec!["launch/x.toml:8:23: node 'fb', field 'inputs.segments': node 'segment-source' has no output 'segs' (its outputs: names, segments)"]
    );
}

#[test]
fn malformed_input_reference() {
    let text = format!("{SOURCE}\n[[node]]\nid = \"fb\"\nservice = \"feature-builder\"\ninputs = {{ segments = \"segment-source\" }}\n");
    // The written-but-invalid input is not also reported as missing.
    assert_eq!(
        problems(&text),
        vec!["launch/x.toml:8:23: node 'fb', field 'inputs.segments': 'segment-source' is not an input reference: write \"node-id/output\""]
    );
}

#[test]
fn type_mismatch_between_output_and_input() {
    let text = "[[node]]\nid = \"scan-reader\"\nservice = \"scan-reader\"\n\n[[node]]\nid = \"fb\"\nservice = \"feature-builder\"\n\n[node.inputs]\nsegments = \"scan-reader/scans\"\n";
    assert_eq!(
        problems(text),
        vec!["launch/x.toml:10:12: node 'fb', field 'inputs.segments': type mismatch: 'scan-reader/scans' carries scans, but input 'segments' of 'feature-builder' takes segments"]
    );
    assert_eq!(kinds(text), vec![ProblemKind::TypeMismatch]);
}

#[test]
fn a_live_feed_cannot_feed_a_stage_that_needs_every_batch() {
    let text = "[[node]]\nid = \"scan-reader\"\nservice = \"scan-reader\"\n\n[[node]]\nid = \"seg\"\nservice = \"segmenter\"\n\n[node.inputs]\nscans = \"scan-reader/live_scans\"\n";
    assert_eq!(
        problems(text),
        vec!["launch/x.toml:10:9: node 'seg', field 'inputs.scans': 'scan-reader/live_scans' is a live view's feed, which drops frames nobody takes in time, but input 'scans' of 'segmenter' needs every batch: read another output of 'scan-reader'"]
    );
    assert_eq!(kinds(text), vec![ProblemKind::LiveFeedToDataInput]);
}

#[test]
fn unknown_input_port_and_missing_required_input() {
    let text = format!("{SOURCE}\n[[node]]\nid = \"fb\"\nservice = \"feature-builder\"\ninputs = {{ segs = \"segment-source/segments\" }}\n");
    assert_eq!(
        problems(&text),
        vec![
            "launch/x.toml:5:1: node 'fb': service 'feature-builder' needs input 'segments' (segments): add inputs = { segments = \"node-id/output\" }",
            "launch/x.toml:8:19: node 'fb', field 'inputs.segs': service 'feature-builder' has no input 'segs' (its inputs: segments (segments))",
        ]
    );
}

#[test]
fn declared_outputs_must_match_the_catalogue() {
    let text = "[[node]]\nid = \"segment-source\"\nservice = \"segment-source\"\noutputs = { segments = \"scans\" }\n";
    assert_eq!(
        problems(text),
        vec!["launch/x.toml:4:24: node 'segment-source', field 'outputs.segments': service 'segment-source' produces segments on 'segments', not scans"]
    );
}

#[test]
fn cycles_are_printed() {
    let text = "[[node]]
id = \"feature-builder\"
service = \"feature-builder\"
inputs = { segments = \"label-aggregator/segments\" }

[[node]]
id = \"partitioner\"
service = \"partitioner\"
inputs = { features = \"feature-builder/features\" }

[[node]]
id = \"label-aggregator\"
path = \"bin/agg\"
inputs = { partitions = \"partitioner/partitions\" }
outputs = { segments = \"segments\" }

[graph]
allow_external_binaries = true
";
    assert_eq!(
        problems(text),
        vec!["launch/x.toml:9:23: node 'partitioner', field 'inputs.features': cycle: feature-builder → partitioner → label-aggregator → feature-builder"]
    );
    assert_eq!(kinds(text), vec![ProblemKind::Cycle]);
}

#[test]
fn a_node_reading_its_own_output_is_a_cycle() {
    let text = "[graph]\nallow_external_binaries = true\n\n[[node]]\nid = \"loop\"\npath = \"bin/loop\"\ninputs = { x = \"loop/y\" }\noutputs = { y = \"labels\" }\n";
    assert_eq!(
        problems(text),
        vec!["launch/x.toml:7:16: node 'loop', field 'inputs.x': cycle: loop → loop"]
    );
}

#[test]
fn bad_replica_counts() {
    for (value, col, message) in [
        ("0", 12, "replicas must be at least 1 (or \"auto\"), not 0"),
        (
            "-2",
            12,
            "replicas must be a positive number (or \"auto\"), not -2",
        ),
        (
            "\"sometimes\"",
            12,
            "replicas must be a positive number or \"auto\", not \"sometimes\"",
        ),
        (
            "1.5",
            12,
            "replicas must be a positive number or \"auto\", not float",
        ),
    ] {
        let text = format!("{SOURCE}replicas = {value}\n");
        assert_eq!(
            problems(&text),
            vec![format!(
                "launch/x.toml:4:{col}: node 'segment-source', field 'replicas': {message}"
            )]
        );
        assert_eq!(kinds(&text), vec![ProblemKind::BadReplicas]);
    }
    assert_eq!(
        problems(&format!("{SOURCE}replicas = \"auto\"\n")),
        Vec::<String>::new()
    );
    assert_eq!(
        problems(&format!("{SOURCE}replicas = 4\n")),
        Vec::<String>::new()
    );
}

#[test]
fn bad_durations() {
    let text = format!("[graph]\nstop_grace = \"2\"\n\n{SOURCE}restart = \"on-failure\"\nrestart_delay = \"soon\"\n");
    assert_eq!(
        problems(&text),
        vec![
            "launch/x.toml:2:14: field 'graph.stop_grace': '2' has no unit: expected a number and a unit, like \"500ms\", \"2s\" or \"1m\" (units: ns, us, ms, s, m, h)",
            "launch/x.toml:8:17: node 'segment-source', field 'restart_delay': 'soon' is not a duration: expected a number and a unit, like \"500ms\", \"2s\" or \"1m\" (units: ns, us, ms, s, m, h)",
        ]
    );
    assert_eq!(
        kinds(&text),
        vec![ProblemKind::BadDuration, ProblemKind::BadDuration]
    );
}

#[test]
fn restart_fields_without_on_failure() {
    let text = format!("{SOURCE}max_restarts = 5\nrestart_delay = \"1s\"\n");
    assert_eq!(
        problems(&text),
        vec![
            "launch/x.toml:4:16: node 'segment-source', field 'max_restarts': max_restarts only applies with restart = \"on-failure\"",
            "launch/x.toml:5:17: node 'segment-source', field 'restart_delay': restart_delay only applies with restart = \"on-failure\"",
        ]
    );
    let fine =
        format!("{SOURCE}restart = \"on-failure\"\nmax_restarts = 5\nrestart_delay = \"1s\"\n");
    assert_eq!(problems(&fine), Vec::<String>::new());
}

#[test]
fn explicit_path_needs_allow_external_binaries() {
    let text =
        "[[node]]\nid = \"custom\"\npath = \"bin/custom\"\noutputs = { segments = \"segments\" }\n";
    assert_eq!(
        problems(text),
        vec!["launch/x.toml:3:8: node 'custom', field 'path': an explicit binary path ('bin/custom') needs [graph] allow_external_binaries = true"]
    );
    assert_eq!(
        problems(&format!("[graph]\nallow_external_binaries = true\n{text}")),
        Vec::<String>::new()
    );
}

#[test]
fn service_and_path_together() {
    let text = "[graph]\nallow_external_binaries = true\n[[node]]\nid = \"a\"\nservice = \"segment-source\"\npath = \"bin/a\"\n";
    assert_eq!(
        problems(text),
        vec![
            "launch/x.toml:6:8: node 'a', field 'path': give either 'service' or 'path', not both"
        ]
    );
}

#[test]
fn unknown_service() {
    let text = "[[node]]\nid = \"a\"\nservice = \"segmentr\"\n\n[[node]]\nid = \"b\"\nservice = \"teleporter\"\n";
    assert_eq!(
        problems(text),
        vec![
            "launch/x.toml:3:11: node 'a', field 'service': unknown service 'segmentr' (did you mean 'segmenter'?)",
            "launch/x.toml:7:11: node 'b', field 'service': unknown service 'teleporter' (known services: scan-reader, segment-source, segmenter, feature-builder, partitioner, map-worker, label-aggregator)",
        ]
    );
}

#[test]
fn every_problem_is_reported_not_just_the_first() {
    let text = "[graph]
stop_grace = \"forever\"

[[node]]
id = \"scan-reader\"
service = \"scan-reader\"
replicas = 0

[[node]]
id = \"segmenter\"
service = \"segmenter\"
inputs = { scans = \"scan-redaer/scans\" }
colour = \"blue\"
";
    assert_eq!(
        kinds(text),
        vec![
            ProblemKind::BadDuration,
            ProblemKind::BadReplicas,
            ProblemKind::UnknownNode,
            ProblemKind::UnknownField
        ]
    );
}

#[test]
fn a_missing_file_is_an_io_problem() {
    let e =
        manifest::load_manifest(Path::new("no/such/manifest.toml"), common::LINTEL).unwrap_err();
    assert_eq!(e.problems.len(), 1);
    assert_eq!(e.problems[0].kind, ProblemKind::Io);
    assert!(e.problems[0]
        .to_string()
        .starts_with("no/such/manifest.toml: cannot read the manifest:"));
}

#[test]
fn missing_binaries_are_named_with_their_field() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("m.toml");
    let text = "[graph]\nallow_external_binaries = true\n\n[[node]]\nid = \"segment-source\"\nservice = \"segment-source\"\n\n[[node]]\nid = \"custom\"\npath = \"bin/custom\"\ninputs = { segments = \"segment-source/segments\" }\noutputs = { segments = \"segments\" }\n";
    let m = parse_manifest(text, &file, common::LINTEL).unwrap();
    let exe_dir = dir.path().join("target");
    let found: Vec<(ProblemKind, String)> = manifest::check_binaries(&m, &exe_dir)
        .iter()
        .map(|p| (p.kind, p.to_string()))
        .collect();
    let f = file.display();
    assert_eq!(
        found,
        vec![
            (
                ProblemKind::MissingBinary,
                format!("{f}:6:11: node 'segment-source', field 'service': the service binary {} is not built (cargo build --release --workspace)", exe_dir.join("segment-source").display())
            ),
            (
                ProblemKind::MissingBinary,
                format!("{f}:10:8: node 'custom', field 'path': the binary {} does not exist", dir.path().join("bin/custom").display())
            ),
        ]
    );
    std::fs::create_dir_all(dir.path().join("bin")).unwrap();
    std::fs::create_dir_all(&exe_dir).unwrap();
    std::fs::write(dir.path().join("bin/custom"), "").unwrap();
    std::fs::write(exe_dir.join("segment-source"), "").unwrap();
    assert!(manifest::check_binaries(&m, &exe_dir).is_empty());
}

#[test]
fn bad_cpu_lists() {
    for (value, message) in [
        (
            "[]",
            "cpus must list at least one CPU (leave it out to run anywhere)",
        ),
        ("[0, 1, 0]", "CPU 0 is listed twice"),
        ("[-1]", "CPU -1 is not a CPU number (0 to 1023)"),
        ("[1024]", "CPU 1024 is not a CPU number (0 to 1023)"),
        (
            "\"0-3\"",
            "invalid type: string \"0-3\", expected a sequence",
        ),
    ] {
        let text = format!("{SOURCE}cpus = {value}\n");
        assert_eq!(
            problems(&text),
            vec![format!(
                "launch/x.toml:4:8: node 'segment-source', field 'cpus': {message}"
            )],
            "cpus = {value}"
        );
        assert_eq!(kinds(&text), vec![ProblemKind::InvalidValue]);
    }
    let text = format!("{SOURCE}cpus = [0, 1023]\n");
    assert_eq!(problems(&text), Vec::<String>::new());
    let m = parse_manifest(&text, Path::new(FILE), common::LINTEL).expect("loads");
    assert_eq!(m.nodes[0].cpus, vec![0, 1023]);
}

#[test]
fn loader_variables_need_allow_external_binaries() {
    let text = format!(
        "{SOURCE}env = {{ RUST_LOG = \"info\", LD_PRELOAD = \"/tmp/evil.so\", ld_audit = \"/tmp/a.so\", GCONV_PATH = \"/tmp\", GLIBC_TUNABLES = \"x\" }}\n"
    );
    assert_eq!(
        problems(&text),
        vec![
            "launch/x.toml:4:41: node 'segment-source', field 'env.LD_PRELOAD': LD_PRELOAD makes the process load code (read by the dynamic loader (ld.so), e.g. LD_PRELOAD and LD_AUDIT load any shared library into the process): it needs [graph] allow_external_binaries = true",
            "launch/x.toml:4:68: node 'segment-source', field 'env.ld_audit': ld_audit makes the process load code (read by the dynamic loader (ld.so), e.g. LD_PRELOAD and LD_AUDIT load any shared library into the process): it needs [graph] allow_external_binaries = true",
            "launch/x.toml:4:94: node 'segment-source', field 'env.GCONV_PATH': GCONV_PATH makes the process load code (iconv loads its conversion modules (shared libraries) from it): it needs [graph] allow_external_binaries = true",
            "launch/x.toml:4:119: node 'segment-source', field 'env.GLIBC_TUNABLES': GLIBC_TUNABLES makes the process load code (parsed by the dynamic loader before the program starts, and chooses the libraries' hardware variants): it needs [graph] allow_external_binaries = true",
        ]
    );
    assert_eq!(kinds(&text), vec![ProblemKind::LoaderVariableNotAllowed; 4]);
    // Allowed when the manifest may run any binary anyway.
    assert_eq!(
        problems(&format!(
            "[graph]\nallow_external_binaries = true\n\n{text}"
        )),
        Vec::<String>::new()
    );
    // An ordinary variable, and TMPDIR (it loads nothing), pass.
    assert_eq!(
        problems(&format!(
            "{SOURCE}env = {{ RUST_LOG = \"info\", TMPDIR = \"/tmp\" }}\n"
        )),
        Vec::<String>::new()
    );
}

#[test]
fn env_names_with_an_equals_sign_are_refused() {
    // "LD_PRELOAD=/tmp/evil.so" = "" would reach the process as LD_PRELOAD.
    let text = format!(
        "[graph]\nallow_external_binaries = true\n{SOURCE}env = {{ \"LD_PRELOAD=/tmp/evil.so\" = \"\", \"\" = \"x\" }}\n"
    );
    assert_eq!(
        kinds(&text),
        vec![ProblemKind::BadEnvName, ProblemKind::BadEnvName]
    );
    assert!(
        problems(&text)[0].contains("field 'env.LD_PRELOAD=/tmp/evil.so'"),
        "{:?}",
        problems(&text)
    );
}

#[test]
fn replicas_beyond_what_the_bus_sets_up() {
    for value in ["65", "10000", "4294967296"] {
        let text = format!("{SOURCE}replicas = {value}\n");
        assert_eq!(
            problems(&text),
            vec![format!(
                "launch/x.toml:4:12: node 'segment-source', field 'replicas': replicas = {value} is more than the bus allows: at most 64 processes of one node (each edge is set up for 64 publishers)"
            )]
        );
    }
    assert_eq!(
        problems(&format!("{SOURCE}replicas = 64\n")),
        Vec::<String>::new()
    );
    // "auto" is one per core, at most the same limit.
    assert_eq!(manifest::Replicas::Auto.count(1000), 64);
    assert_eq!(manifest::Replicas::Auto.count(0), 1);
}

#[test]
fn a_replicated_node_cannot_feed_a_replicated_node() {
    let text = "[[node]]\nid = \"src\"\nservice = \"segment-source\"\nreplicas = 2\n\n[[node]]\nid = \"features\"\nservice = \"feature-builder\"\ninputs = { segments = \"src/segments\" }\nreplicas = \"auto\"\n";
    assert_eq!(
        problems(text),
        vec!["launch/x.toml:9:23: node 'features', field 'inputs.segments': replicated node 'src' cannot feed replicated node 'features': give one of them replicas = 1"]
    );
}

#[test]
fn more_replicas_than_cpus_is_a_warning() {
    let text = format!("{SOURCE}replicas = 8\n");
    let m = manifest::parse_manifest(&text, Path::new(FILE), common::LINTEL).unwrap();
    let w: Vec<String> = manifest::check_replicas(&m, 2)
        .iter()
        .map(|p| p.to_string())
        .collect();
    assert_eq!(
        w,
        vec!["launch/x.toml:4:12: node 'segment-source', field 'replicas': 8 replicas on 2 CPUs: they take turns on them (\"auto\" is one per CPU)"]
    );
    assert!(manifest::check_replicas(&m, 8).is_empty());
}

/// Issue 20, defect 10: an aggregator `--out` in a manifest wrote the run's
/// outputs outside the run directory.
#[test]
fn an_aggregator_out_in_the_manifest_is_refused() {
    let shipped = include_str!("../../../launch/segments.toml");
    let anchor = "service = \"label-aggregator\"\n";
    assert!(shipped.contains(anchor));
    for args in [
        "args = [\"--out\", \"/tmp/elsewhere\"]\n",
        "args = [\"--out=../elsewhere\"]\n",
    ] {
        let text = shipped.replace(anchor, &format!("{anchor}{args}"));
        let p = problems(&text);
        assert_eq!(kinds(&text), vec![ProblemKind::OutputOutsideRun], "{p:?}");
        assert!(
            p[0].contains("node 'label-aggregator', field 'args'")
                && p[0].contains("outside its run directory")
                && p[0].contains("lintel run --out DIR"),
            "{}",
            p[0]
        );
        let line = shipped[..shipped.find(anchor).unwrap()].lines().count() + 2;
        assert!(
            p[0].starts_with(&format!("launch/x.toml:{line}:")),
            "{}",
            p[0]
        );
    }
    // Its other arguments pass.
    let text = shipped.replace(anchor, &format!("{anchor}args = [\"--scale\", \"10\"]\n"));
    assert_eq!(problems(&text), Vec::<String>::new());
}

#[test]
fn a_remote_section_reads_its_endpoint_and_slots() {
    let text = format!("{SOURCE}\n[remote]\nlisten = \"tcp/127.0.0.1:7447\"\nslots = 3\n");
    let m = parse_manifest(&text, Path::new(FILE), common::LINTEL).unwrap();
    let r = m.remote.unwrap();
    assert_eq!((r.listen.as_str(), r.slots), ("tcp/127.0.0.1:7447", 3));
    assert_eq!(r.locations.of("listen").map(|l| l.line), Some(6));
    let text = format!("{SOURCE}\n[remote]\nlisten = \"tcp/127.0.0.1:7447\"\n");
    let m = parse_manifest(&text, Path::new(FILE), common::LINTEL).unwrap();
    assert_eq!(m.remote.unwrap().slots, manifest::DEFAULT_REMOTE_SLOTS);
    let none = parse_manifest(SOURCE, Path::new(FILE), common::LINTEL).unwrap();
    assert!(none.remote.is_none());
}

#[test]
fn a_bad_remote_section_names_the_field() {
    assert_eq!(
        problems(&format!("{SOURCE}\n[remote]\nslots = 0\nlisten = 7447\nport = 1\n")),
        vec![
            "launch/x.toml:6:9: field 'remote.slots': 0 slots: a run takes 1 to 64 remote workers",
            "launch/x.toml:7:10: field 'remote.listen': invalid type: integer `7447`, expected a string",
            "launch/x.toml:8:1: field 'remote.port': unknown field 'port' (known fields: listen, slots, ca, certificate, key)",
        ]
    );
    assert_eq!(
        problems(&format!("{SOURCE}\n[remote]\nslots = 2\n")),
        vec!["launch/x.toml:5:1: field 'remote.listen': [remote] needs `listen`, the endpoint remote workers connect to (e.g. \"tcp/127.0.0.1:7447\")"]
    );
}
