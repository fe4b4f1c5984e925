//! manifest: the TOML description of lintel's process graph.
//!
//! [`load_manifest`] reads a file against a [`Catalogue`] of the services it
//! may name (the launcher's, gathered from each service's declaration) and returns a [`Manifest`] only if it has
//! no problem at all; otherwise [`ManifestErrors`] lists every problem, each
//! naming file, line, column, node and field. See `README.md` for the schema.

mod catalogue;
mod duration;
mod graph;
mod model;
mod parse;
mod problem;
mod validate;

pub use catalogue::{
    live_port, optional_port, port, Answered, Catalogue, Channels, PayloadType, Port, ServiceInfo,
};
pub use duration::{format_duration, parse_duration};
pub use graph::{Edge, ExtraNode, InstanceInput, NodeInstance, ResolveError};
pub use model::{
    BinarySource, GraphSpec, InputRef, Locations, Manifest, NodeSpec, RemoteSpec, Replicas,
    RestartPolicy, DEFAULT_MAX_RESTARTS, DEFAULT_REMOTE_SLOTS, DEFAULT_RESTART_DELAY,
    DEFAULT_STOP_GRACE, MAX_REPLICAS,
};
pub use parse::{GRAPH_FIELDS, NODE_FIELDS, REMOTE_FIELDS};
pub use problem::{Location, ManifestErrors, Problem, ProblemKind};
pub use validate::{check_binaries, check_replicas, loader_variable, validate};

use std::path::Path;

/// Read, parse and validate a manifest. `Ok` only when there is no problem;
/// `Err` holds every problem (syntax, fields, graph), in file order.
pub fn load_manifest(path: &Path, catalogue: Catalogue) -> Result<Manifest, ManifestErrors> {
    let text = std::fs::read_to_string(path).map_err(|e| ManifestErrors {
        problems: vec![Problem {
            file: path.to_path_buf(),
            location: None,
            node: None,
            field: None,
            kind: ProblemKind::Io,
            message: format!("cannot read the manifest: {e}"),
        }],
    })?;
    parse_manifest(&text, path, catalogue)
}

/// As [`load_manifest`], for text already read; `file` is used in messages
/// and to resolve relative binary paths.
pub fn parse_manifest(
    text: &str,
    file: &Path,
    catalogue: Catalogue,
) -> Result<Manifest, ManifestErrors> {
    let parsed = parse::parse_lenient(text, file, catalogue);
    let mut problems = parsed.problems;
    // Graph checks run on the nodes that parsed, so one broken node does not
    // hide the graph's other problems.
    if !problems.iter().any(|p| p.kind == ProblemKind::Syntax) {
        problems.extend(validate::validate_except(
            &parsed.manifest,
            &parsed.dropped_ids,
        ));
    }
    if problems.is_empty() {
        Ok(parsed.manifest)
    } else {
        // Stable: problems at one place keep their order.
        problems.sort_by_key(|p| {
            p.location
                .map(|l| (l.line, l.column))
                .unwrap_or((usize::MAX, 0))
        });
        Err(ManifestErrors { problems })
    }
}
