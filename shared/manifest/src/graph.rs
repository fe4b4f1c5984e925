//! The manifest as a process graph: edges, order, replicas, binaries, pictures.

use crate::catalogue::PayloadType;
use crate::model::*;
use crate::validate::{find_cycles, upstream_indices};
use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One connection: `from/output` feeds input `input` of `to`.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Edge {
    pub from: String,
    pub output: String,
    pub to: String,
    pub input: String,
    /// The producer's declared type of that output, when it has one.
    pub payload: Option<PayloadType>,
}

/// One process to start: a node, or one replica of it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInstance {
    /// `scan-reader` for a single-process node; `map-worker.0`, `map-worker.1`…
    /// for a node with `replicas > 1` or `"auto"`.
    pub instance_id: String,
    pub node_id: String,
    /// 0-based replica index and the node's replica count.
    pub replica: usize,
    pub replicas: usize,
    /// For each input port: the instances it reads from (all replicas of
    /// the upstream node).
    pub inputs: Vec<InstanceInput>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InstanceInput {
    pub input: String,
    pub output: String,
    pub from: Vec<String>,
}

/// Why a node's binary cannot be run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ResolveError {
    #[error("node '{node}': service binary not found at {}", path.display())]
    NotFound { node: String, path: PathBuf },
    #[error("node '{node}': explicit binary path {} needs [graph] allow_external_binaries = true", path.display())]
    ExternalNotAllowed { node: String, path: PathBuf },
    #[error("node '{node}': '{service}' is not a service name (a name, not a path)")]
    NotAServiceName { node: String, service: String },
}

impl Manifest {
    pub fn node(&self, id: &str) -> Option<&NodeSpec> {
        self.nodes.iter().find(|n| n.id == id)
    }

    /// Every connection whose producer node exists, in consumer file order.
    pub fn edges(&self) -> Vec<Edge> {
        let mut edges = Vec::new();
        for node in &self.nodes {
            for (input, source) in &node.inputs {
                if let Some(producer) = self.node(&source.node) {
                    edges.push(Edge {
                        from: producer.id.clone(),
                        output: source.output.clone(),
                        to: node.id.clone(),
                        input: input.clone(),
                        payload: producer.outputs.get(&source.output).copied(),
                    });
                }
            }
        }
        edges
    }

    /// The nodes so that every producer comes before its consumers (ties in
    /// file order); `Err` with one cycle's node ids when there is none.
    pub fn topological_order(&self) -> Result<Vec<&NodeSpec>, Vec<String>> {
        if let Some(cycle) = find_cycles(self).into_iter().next() {
            return Err(cycle.iter().map(|&i| self.nodes[i].id.clone()).collect());
        }
        let ups = upstream_indices(self);
        let n = self.nodes.len();
        let mut missing: Vec<usize> = ups.iter().map(Vec::len).collect();
        let mut downs = vec![Vec::new(); n];
        for (c, ps) in ups.iter().enumerate() {
            for &p in ps {
                downs[p].push(c);
            }
        }
        let mut ready: std::collections::BTreeSet<usize> =
            (0..n).filter(|&i| missing[i] == 0).collect();
        let mut order = Vec::with_capacity(n);
        while let Some(i) = ready.pop_first() {
            order.push(&self.nodes[i]);
            for &c in &downs[i] {
                missing[c] -= 1;
                if missing[c] == 0 {
                    ready.insert(c);
                }
            }
        }
        Ok(order)
    }

    /// The processes to start on a machine with `cores` cores, producers
    /// first (file order if the graph has a cycle). `"auto"` means `cores`.
    pub fn expand_replicas(&self, cores: usize) -> Vec<NodeInstance> {
        let order: Vec<&NodeSpec> = self
            .topological_order()
            .unwrap_or_else(|_| self.nodes.iter().collect());
        let instance_ids = |node: &NodeSpec| -> Vec<String> {
            let count = node.replicas.count(cores);
            if node.replicas == Replicas::Count(1) {
                vec![node.id.clone()]
            } else {
                (0..count).map(|i| format!("{}.{i}", node.id)).collect()
            }
        };
        let ids: HashMap<&str, Vec<String>> = self
            .nodes
            .iter()
            .map(|n| (n.id.as_str(), instance_ids(n)))
            .collect();
        let mut out = Vec::new();
        for node in order {
            let inputs: Vec<InstanceInput> = node
                .inputs
                .iter()
                .map(|(input, source)| InstanceInput {
                    input: input.clone(),
                    output: source.output.clone(),
                    from: ids.get(source.node.as_str()).cloned().unwrap_or_default(),
                })
                .collect();
            let mine = &ids[node.id.as_str()];
            for (replica, instance_id) in mine.iter().enumerate() {
                out.push(NodeInstance {
                    instance_id: instance_id.clone(),
                    node_id: node.id.clone(),
                    replica,
                    replicas: mine.len(),
                    inputs: inputs.clone(),
                });
            }
        }
        out
    }

    /// The binary to execute for `node`: a service is looked up in
    /// `exe_dir` (the directory of the running `lintel` executable, i.e. the
    /// target directory); an explicit path is relative to the manifest.
    pub fn resolve_binary(&self, node: &NodeSpec, exe_dir: &Path) -> Result<PathBuf, ResolveError> {
        let path = match &node.binary {
            BinarySource::Service(s) => {
                // A service name must not smuggle a path in ("../../bin/sh").
                if s.is_empty() || s.contains(['/', '\\']) || s == "." || s == ".." {
                    return Err(ResolveError::NotAServiceName {
                        node: node.id.clone(),
                        service: s.clone(),
                    });
                }
                exe_dir.join(format!("{s}{}", std::env::consts::EXE_SUFFIX))
            }
            BinarySource::Path(p) => {
                let base = self.file.parent().unwrap_or(Path::new(""));
                let path = base.join(p);
                if !self.graph.allow_external_binaries {
                    return Err(ResolveError::ExternalNotAllowed {
                        node: node.id.clone(),
                        path,
                    });
                }
                path
            }
        };
        if path.is_file() {
            Ok(path)
        } else {
            Err(ResolveError::NotFound {
                node: node.id.clone(),
                path,
            })
        }
    }

    /// A Mermaid flowchart of the graph (left to right).
    pub fn to_mermaid(&self) -> String {
        self.to_mermaid_with(&[])
    }

    /// [`Manifest::to_mermaid`], with `extras` drawn beside the nodes they
    /// stand in for, with the same edges, dashed (remote workers that have
    /// joined a run).
    pub fn to_mermaid_with(&self, extras: &[ExtraNode]) -> String {
        let mut s = String::from("flowchart LR\n");
        let key: HashMap<&str, String> = self
            .nodes
            .iter()
            .enumerate()
            .map(|(i, n)| (n.id.as_str(), format!("n{i}")))
            .collect();
        for n in &self.nodes {
            let _ = writeln!(
                s,
                "    {}[\"{}\"]",
                key[n.id.as_str()],
                mermaid_escape(&node_label(n, "<br/>"))
            );
        }
        for e in self.edges() {
            let label = edge_label(&e);
            let _ = writeln!(
                s,
                "    {} -->|\"{}\"| {}",
                key[e.from.as_str()],
                mermaid_escape(&label),
                key[e.to.as_str()]
            );
        }
        for (i, x) in extras.iter().enumerate() {
            let label = mermaid_escape(&x.label).replace('\n', "<br/>");
            let _ = writeln!(s, "    x{i}[\"{label}\"]");
            for e in self.edges() {
                let label = mermaid_escape(&edge_label(&e));
                if e.to == x.like && key.contains_key(e.from.as_str()) {
                    let _ = writeln!(s, "    {} -.->|\"{label}\"| x{i}", key[e.from.as_str()]);
                }
                if e.from == x.like && key.contains_key(e.to.as_str()) {
                    let _ = writeln!(s, "    x{i} -.->|\"{label}\"| {}", key[e.to.as_str()]);
                }
            }
        }
        s
    }

    /// A Graphviz DOT digraph of the graph (left to right).
    pub fn to_dot(&self) -> String {
        self.to_dot_with(&[])
    }

    /// [`Manifest::to_dot`] with `extras` (see [`Manifest::to_mermaid_with`]).
    pub fn to_dot_with(&self, extras: &[ExtraNode]) -> String {
        let mut s = format!(
            "digraph \"{}\" {{\n    rankdir=LR;\n    node [shape=box, style=rounded];\n",
            dot_escape(&self.graph.name)
        );
        for n in &self.nodes {
            let _ = writeln!(
                s,
                "    \"{}\" [label=\"{}\"];",
                dot_escape(&n.id),
                dot_escape(&node_label(n, "\n"))
            );
        }
        for e in self.edges() {
            let _ = writeln!(
                s,
                "    \"{}\" -> \"{}\" [label=\"{}\"];",
                dot_escape(&e.from),
                dot_escape(&e.to),
                dot_escape(&edge_label(&e))
            );
        }
        for (i, x) in extras.iter().enumerate() {
            let _ = writeln!(
                s,
                "    \"extra-{i}\" [label=\"{}\", style=\"rounded,dashed\"];",
                dot_escape(&x.label)
            );
            for e in self.edges() {
                let label = dot_escape(&edge_label(&e));
                if e.to == x.like {
                    let _ = writeln!(
                        s,
                        "    \"{}\" -> \"extra-{i}\" [label=\"{label}\", style=dashed];",
                        dot_escape(&e.from)
                    );
                }
                if e.from == x.like {
                    let _ = writeln!(
                        s,
                        "    \"extra-{i}\" -> \"{}\" [label=\"{label}\", style=dashed];",
                        dot_escape(&e.to)
                    );
                }
            }
        }
        s.push_str("}\n");
        s
    }
}

/// A node drawn beside the graph's own: `label`, with the edges of node
/// `like` (a remote worker, drawn like the map workers it joins).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExtraNode {
    pub label: String,
    pub like: String,
}

fn node_label(n: &NodeSpec, newline: &str) -> String {
    let mut label = n.id.clone();
    match &n.binary {
        BinarySource::Service(s) if *s != n.id => label.push_str(&format!("{newline}({s})")),
        BinarySource::Service(_) => {}
        BinarySource::Path(p) => label.push_str(&format!("{newline}({})", p.display())),
    }
    match n.replicas {
        Replicas::Count(1) => {}
        Replicas::Count(k) => label.push_str(&format!("{newline}× {k}")),
        Replicas::Auto => label.push_str(&format!("{newline}× auto")),
    }
    label
}

fn edge_label(e: &Edge) -> String {
    let ty = e
        .payload
        .map(|p| p.as_str().to_string())
        .unwrap_or_else(|| "?".into());
    if e.output == e.input && e.output == ty {
        ty
    } else {
        format!("{} → {} : {ty}", e.output, e.input)
    }
}

fn mermaid_escape(s: &str) -> String {
    s.replace('"', "#quot;")
}

fn dot_escape(s: &str) -> String {
    s.replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n")
}
