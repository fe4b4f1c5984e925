//! From TOML text to a [`Manifest`], reporting every problem of every field.
//!
//! The document is parsed once by `toml_edit` (the parser of `toml` 0.8),
//! which keeps the byte span of every key and value. Each field is then
//! deserialized on its own with serde, so one bad field does not hide the
//! problems of the others, and each problem names its exact field.

use crate::catalogue::{Catalogue, PayloadType};
use crate::duration::parse_duration;
use crate::model::*;
use crate::problem::{did_you_mean, Location, Problem, ProblemKind};
use serde::de::{DeserializeOwned, IntoDeserializer};
use std::collections::HashSet;
use std::ops::Range;
use std::path::Path;
use toml_edit::{ImDocument, Item, TableLike};

/// The fields a `[graph]` table may hold.
pub const GRAPH_FIELDS: &[&str] = &["name", "stop_grace", "allow_external_binaries"];
/// The fields a `[remote]` table may hold.
pub const REMOTE_FIELDS: &[&str] = &["listen", "slots", "ca", "certificate", "key"];
/// The fields a `[[node]]` table may hold.
pub const NODE_FIELDS: &[&str] = &[
    "id",
    "service",
    "path",
    "args",
    "env",
    "inputs",
    "outputs",
    "replicas",
    "restart",
    "max_restarts",
    "restart_delay",
    "critical",
    "cpus",
];

/// What a lenient parse produced: the nodes that have an id, every problem,
/// and the ids of nodes dropped for a bad id (so that validation does not
/// also call references to them unknown).
pub(crate) struct Parsed {
    pub manifest: Manifest,
    pub problems: Vec<Problem>,
    pub dropped_ids: HashSet<String>,
}

struct Ctx<'a> {
    text: &'a str,
    file: &'a Path,
    catalogue: Catalogue,
    problems: Vec<Problem>,
}

impl Ctx<'_> {
    fn loc(&self, span: Option<Range<usize>>) -> Option<Location> {
        span.map(|s| Location::of_offset(self.text, s.start))
    }

    fn problem(
        &mut self,
        span: Option<Range<usize>>,
        node: Option<&str>,
        field: Option<&str>,
        kind: ProblemKind,
        message: impl Into<String>,
    ) {
        let location = self.loc(span);
        self.problems.push(Problem {
            file: self.file.to_path_buf(),
            location,
            node: node.map(str::to_string),
            field: field.map(str::to_string),
            kind,
            message: message.into(),
        });
    }
}

/// Deserialize one value with serde; the error is serde's message.
fn de<T: DeserializeOwned>(item: &Item) -> Result<T, String> {
    let value = item
        .clone()
        .into_value()
        .map_err(|_| "missing value".to_string())?;
    T::deserialize(value.into_deserializer()).map_err(|e| e.message().to_string())
}

/// The byte span of an entry: its value, else its key.
fn entry_span(table: &dyn TableLike, key: &str, item: &Item) -> Option<Range<usize>> {
    item.span()
        .or_else(|| table.key(key).and_then(|k| k.span()))
}

fn key_span(table: &dyn TableLike, key: &str) -> Option<Range<usize>> {
    table.key(key).and_then(|k| k.span())
}

fn unknown_field_message(key: &str, known: &[&str]) -> String {
    match did_you_mean(key, known.iter().copied()) {
        Some(s) => format!("unknown field '{key}' (did you mean '{s}'?)"),
        None => format!("unknown field '{key}' (known fields: {})", known.join(", ")),
    }
}

pub(crate) fn parse_lenient(text: &str, file: &Path, catalogue: Catalogue) -> Parsed {
    let mut ctx = Ctx {
        text,
        file,
        catalogue,
        problems: Vec::new(),
    };
    let default_name = file
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "default".to_string());
    let mut manifest = Manifest {
        file: file.to_path_buf(),
        graph: GraphSpec {
            name: default_name,
            stop_grace: DEFAULT_STOP_GRACE,
            allow_external_binaries: false,
            locations: Locations::default(),
        },
        nodes: Vec::new(),
        catalogue,
        remote: None,
    };
    let mut dropped_ids = HashSet::new();

    let doc = match ImDocument::parse(text) {
        Ok(d) => d,
        Err(e) => {
            let message = format!("invalid TOML: {}", e.message().trim_end());
            ctx.problem(e.span(), None, None, ProblemKind::Syntax, message);
            return Parsed {
                manifest,
                problems: ctx.problems,
                dropped_ids,
            };
        }
    };
    let root = doc.as_table();
    let mut saw_node = false;
    for (key, item) in root.iter() {
        match key {
            "graph" => parse_graph(&mut ctx, root, item, &mut manifest.graph),
            "remote" => manifest.remote = parse_remote(&mut ctx, root, item),
            "node" => {
                saw_node = true;
                parse_node_list(&mut ctx, root, item, &mut manifest.nodes, &mut dropped_ids)
            }
            other => {
                let msg = unknown_field_message(other, &["graph", "node", "remote"]);
                ctx.problem(
                    key_span(root, other),
                    None,
                    Some(other),
                    ProblemKind::UnknownField,
                    msg,
                );
            }
        }
    }
    if !saw_node {
        ctx.problem(
            Some(0..0),
            None,
            Some("node"),
            ProblemKind::MissingField,
            "the manifest has no [[node]]",
        );
    }
    Parsed {
        manifest,
        problems: ctx.problems,
        dropped_ids,
    }
}

fn parse_graph(ctx: &mut Ctx, root: &dyn TableLike, item: &Item, graph: &mut GraphSpec) {
    let Some(table) = item.as_table_like() else {
        let msg = format!("[graph] must be a table, not {}", item.type_name());
        ctx.problem(
            entry_span(root, "graph", item),
            None,
            Some("graph"),
            ProblemKind::InvalidValue,
            msg,
        );
        return;
    };
    if let Some(span) = item.span().or_else(|| key_span(root, "graph")) {
        graph
            .locations
            .0
            .insert(String::new(), Location::of_offset(ctx.text, span.start));
    }
    for (key, value) in table.iter() {
        let span = entry_span(table, key, value);
        let field = format!("graph.{key}");
        if let Some(s) = &span {
            graph
                .locations
                .0
                .insert(key.to_string(), Location::of_offset(ctx.text, s.start));
        }
        match key {
            "name" => match de::<String>(value) {
                Ok(n) if !n.trim().is_empty() => graph.name = n,
                Ok(_) => ctx.problem(
                    span,
                    None,
                    Some(&field),
                    ProblemKind::InvalidValue,
                    "the graph name is empty",
                ),
                Err(e) => ctx.problem(span, None, Some(&field), ProblemKind::InvalidValue, e),
            },
            "stop_grace" => match de::<String>(value).and_then(|s| parse_duration(&s)) {
                Ok(d) => graph.stop_grace = d,
                Err(e) => ctx.problem(span, None, Some(&field), ProblemKind::BadDuration, e),
            },
            "allow_external_binaries" => match de::<bool>(value) {
                Ok(b) => graph.allow_external_binaries = b,
                Err(e) => ctx.problem(span, None, Some(&field), ProblemKind::InvalidValue, e),
            },
            other => {
                let msg = unknown_field_message(other, GRAPH_FIELDS);
                ctx.problem(
                    key_span(table, other),
                    None,
                    Some(&field),
                    ProblemKind::UnknownField,
                    msg,
                );
            }
        }
    }
}

fn parse_remote(ctx: &mut Ctx, root: &dyn TableLike, item: &Item) -> Option<RemoteSpec> {
    let Some(table) = item.as_table_like() else {
        let msg = format!("[remote] must be a table, not {}", item.type_name());
        ctx.problem(
            entry_span(root, "remote", item),
            None,
            Some("remote"),
            ProblemKind::InvalidValue,
            msg,
        );
        return None;
    };
    let mut locations = Locations::default();
    if let Some(span) = item.span().or_else(|| key_span(root, "remote")) {
        locations
            .0
            .insert(String::new(), Location::of_offset(ctx.text, span.start));
    }
    let (mut listen, mut slots) = (None, DEFAULT_REMOTE_SLOTS);
    let (mut ca, mut certificate, mut key_file) = (None, None, None);
    let mut ok = true;
    for (key, value) in table.iter() {
        let span = entry_span(table, key, value);
        let field = format!("remote.{key}");
        if let Some(s) = &span {
            locations
                .0
                .insert(key.to_string(), Location::of_offset(ctx.text, s.start));
        }
        match key {
            "listen" => match de::<String>(value) {
                Ok(l) if !l.trim().is_empty() => listen = Some(l),
                Ok(_) => {
                    ok = false;
                    ctx.problem(
                        span,
                        None,
                        Some(&field),
                        ProblemKind::InvalidValue,
                        "the endpoint is empty (e.g. \"tcp/127.0.0.1:7447\")",
                    )
                }
                Err(e) => {
                    ok = false;
                    ctx.problem(span, None, Some(&field), ProblemKind::InvalidValue, e)
                }
            },
            "ca" | "certificate" | "key" => match de::<String>(value) {
                Ok(p) if !p.trim().is_empty() => {
                    let p = Some(std::path::PathBuf::from(p));
                    match key {
                        "ca" => ca = p,
                        "certificate" => certificate = p,
                        _ => key_file = p,
                    }
                }
                Ok(_) => {
                    ok = false;
                    ctx.problem(
                        span,
                        None,
                        Some(&field),
                        ProblemKind::InvalidValue,
                        "the path is empty",
                    )
                }
                Err(e) => {
                    ok = false;
                    ctx.problem(span, None, Some(&field), ProblemKind::InvalidValue, e)
                }
            },
            "slots" => match de::<i64>(value) {
                Ok(n) if (1..=i64::from(MAX_REPLICAS)).contains(&n) => slots = n as u32,
                Ok(n) => {
                    ok = false;
                    ctx.problem(
                        span,
                        None,
                        Some(&field),
                        ProblemKind::InvalidValue,
                        format!("{n} slots: a run takes 1 to {MAX_REPLICAS} remote workers"),
                    )
                }
                Err(e) => {
                    ok = false;
                    ctx.problem(span, None, Some(&field), ProblemKind::InvalidValue, e)
                }
            },
            other => {
                ok = false;
                let msg = unknown_field_message(other, REMOTE_FIELDS);
                ctx.problem(
                    key_span(table, other),
                    None,
                    Some(&field),
                    ProblemKind::UnknownField,
                    msg,
                );
            }
        }
    }
    let Some(listen) = listen else {
        if ok {
            ctx.problem(
                item.span().or_else(|| key_span(root, "remote")),
                None,
                Some("remote.listen"),
                ProblemKind::MissingField,
                "[remote] needs `listen`, the endpoint remote workers connect to (e.g. \"tcp/127.0.0.1:7447\")",
            );
        }
        return None;
    };
    ok.then_some(RemoteSpec {
        listen,
        slots,
        ca,
        certificate,
        key: key_file,
        locations,
    })
}

fn parse_node_list(
    ctx: &mut Ctx,
    root: &dyn TableLike,
    item: &Item,
    nodes: &mut Vec<NodeSpec>,
    dropped: &mut HashSet<String>,
) {
    // `[[node]]` tables, or `node = [{...}, ...]` written inline.
    let tables: Vec<(&dyn TableLike, Option<Range<usize>>)> = match item {
        Item::ArrayOfTables(a) => a.iter().map(|t| (t as &dyn TableLike, t.span())).collect(),
        Item::Value(toml_edit::Value::Array(a)) => {
            let mut v = Vec::new();
            for (i, elem) in a.iter().enumerate() {
                match elem.as_inline_table() {
                    Some(t) => v.push((t as &dyn TableLike, elem.span())),
                    None => ctx.problem(
                        elem.span(),
                        Some(&format!("#{}", i + 1)),
                        None,
                        ProblemKind::InvalidValue,
                        format!("a node must be a table, not {}", elem.type_name()),
                    ),
                }
            }
            v
        }
        other => {
            let msg = format!(
                "'node' must be an array of tables ([[node]]), not {}",
                other.type_name()
            );
            ctx.problem(
                entry_span(root, "node", other),
                None,
                Some("node"),
                ProblemKind::InvalidValue,
                msg,
            );
            return;
        }
    };
    for (index, (table, span)) in tables.into_iter().enumerate() {
        // A node whose fields have problems is kept (bad fields at their
        // defaults) so that the graph checks still see its edges; only a
        // node without a usable id is dropped.
        match parse_node(ctx, table, span, index) {
            Some(n) => nodes.push(n),
            None => {
                if let Some(id) = table.get("id").and_then(|i| i.as_str()) {
                    dropped.insert(id.to_string());
                }
            }
        }
    }
}

/// Parse one node; `None` when it has no usable id. Problems go to `ctx`.
fn parse_node(
    ctx: &mut Ctx,
    table: &dyn TableLike,
    span: Option<Range<usize>>,
    index: usize,
) -> Option<NodeSpec> {
    let mut locations = Locations::default();
    let table_span = span.or_else(|| {
        table
            .iter()
            .next()
            .and_then(|(k, v)| entry_span(table, k, v))
    });
    if let Some(s) = &table_span {
        locations
            .0
            .insert(String::new(), Location::of_offset(ctx.text, s.start));
    }

    // The id first, so that every other message can name the node.
    let fallback_name = format!("#{}", index + 1);
    let id = match table.get("id") {
        Some(item) => {
            let sp = entry_span(table, "id", item);
            match de::<String>(item) {
                Ok(id) => Some(id),
                Err(e) => {
                    ctx.problem(
                        sp,
                        Some(&fallback_name),
                        Some("id"),
                        ProblemKind::InvalidValue,
                        e,
                    );
                    None
                }
            }
        }
        None => {
            ctx.problem(
                table_span.clone(),
                Some(&fallback_name),
                Some("id"),
                ProblemKind::MissingField,
                "missing field 'id'",
            );
            None
        }
    };
    let name = id.clone().unwrap_or(fallback_name);
    let name = name.as_str();

    let mut service: Option<String> = None;
    let mut path: Option<String> = None;
    let mut node = NodeSpec::unnamed_service(name);
    let mut outputs_written = false;

    for (key, item) in table.iter() {
        let span = entry_span(table, key, item);
        if let Some(s) = &span {
            locations
                .0
                .insert(key.to_string(), Location::of_offset(ctx.text, s.start));
        }
        let f = Some(key);
        match key {
            "id" => {}
            "service" => match de::<String>(item) {
                Ok(s) => service = Some(s),
                Err(e) => ctx.problem(span, Some(name), f, ProblemKind::InvalidValue, e),
            },
            "path" => match de::<String>(item) {
                Ok(p) if !p.is_empty() => path = Some(p),
                Ok(_) => ctx.problem(span, Some(name), f, ProblemKind::InvalidValue, "the path is empty"),
                Err(e) => ctx.problem(span, Some(name), f, ProblemKind::InvalidValue, e),
            },
            "args" => match de::<Vec<String>>(item) {
                Ok(a) => node.args = a,
                Err(e) => ctx.problem(
                    span,
                    Some(name),
                    f,
                    ProblemKind::InvalidValue,
                    format!("{e} (args is an array of strings: quote numbers, e.g. [\"--rate\", \"0\"])"),
                ),
            },
            "env" => {
                for (k, v) in map_entries(ctx, table, key, item, name, &mut locations) {
                    match de::<String>(&v.0) {
                        Ok(s) => {
                            node.env.insert(k, s);
                        }
                        Err(e) => ctx.problem(v.1, Some(name), Some(&format!("env.{k}")), ProblemKind::InvalidValue, e),
                    }
                }
            }
            "inputs" => {
                for (k, v) in map_entries(ctx, table, key, item, name, &mut locations) {
                    let field = format!("inputs.{k}");
                    match de::<String>(&v.0) {
                        Ok(s) => match parse_input_ref(&s) {
                            Some(r) => {
                                node.inputs.insert(k, r);
                            }
                            None => ctx.problem(
                                v.1,
                                Some(name),
                                Some(&field),
                                ProblemKind::BadInputReference,
                                format!("'{s}' is not an input reference: write \"node-id/output\""),
                            ),
                        },
                        Err(e) => ctx.problem(v.1, Some(name), Some(&field), ProblemKind::InvalidValue, e),
                    }
                }
            }
            "outputs" => {
                outputs_written = true;
                node.outputs.clear();
                for (k, v) in map_entries(ctx, table, key, item, name, &mut locations) {
                    match de::<PayloadType>(&v.0) {
                        Ok(p) => {
                            node.outputs.insert(k, p);
                        }
                        Err(e) => ctx.problem(v.1, Some(name), Some(&format!("outputs.{k}")), ProblemKind::InvalidValue, e),
                    }
                }
            }
            "replicas" => match parse_replicas(item) {
                Ok(r) => node.replicas = r,
                Err(e) => ctx.problem(span, Some(name), f, ProblemKind::BadReplicas, e),
            },
            "restart" => match de::<RestartPolicy>(item) {
                Ok(r) => node.restart = r,
                Err(e) => ctx.problem(span, Some(name), f, ProblemKind::InvalidValue, e),
            },
            "max_restarts" => match de::<u32>(item) {
                Ok(n) => node.max_restarts = n,
                Err(e) => ctx.problem(span, Some(name), f, ProblemKind::InvalidValue, e),
            },
            "restart_delay" => match de::<String>(item).and_then(|s| parse_duration(&s)) {
                Ok(d) => node.restart_delay = d,
                Err(e) => ctx.problem(span, Some(name), f, ProblemKind::BadDuration, e),
            },
            "critical" => match de::<bool>(item) {
                Ok(b) => node.critical = b,
                Err(e) => ctx.problem(span, Some(name), f, ProblemKind::InvalidValue, e),
            },
            "cpus" => match de::<Vec<i64>>(item).and_then(|v| parse_cpus(&v)) {
                Ok(c) => node.cpus = c,
                Err(e) => ctx.problem(span, Some(name), f, ProblemKind::InvalidValue, e),
            },
            other => {
                let msg = unknown_field_message(other, NODE_FIELDS);
                ctx.problem(key_span(table, other), Some(name), f, ProblemKind::UnknownField, msg);
            }
        }
    }

    node.binary = match (service, path) {
        (Some(s), None) => {
            if !outputs_written {
                if let Some(info) = ctx.catalogue.service(&s) {
                    node.outputs = info
                        .outputs
                        .iter()
                        .map(|p| (p.name.to_string(), p.payload))
                        .collect();
                }
            }
            BinarySource::Service(s)
        }
        (None, Some(p)) => BinarySource::Path(p.into()),
        (Some(_), Some(_)) => {
            let sp = entry_span(table, "path", table.get("path").unwrap_or(&Item::None));
            ctx.problem(
                sp,
                Some(name),
                Some("path"),
                ProblemKind::BinaryChoice,
                "give either 'service' or 'path', not both",
            );
            BinarySource::Service(String::new())
        }
        (None, None) => {
            // Only worth saying when the fields are absent, not merely invalid.
            if !table.contains_key("service") && !table.contains_key("path") {
                ctx.problem(
                    table_span,
                    Some(name),
                    Some("service"),
                    ProblemKind::MissingField,
                    "missing field 'service' (or an explicit 'path')",
                );
            }
            BinarySource::Service(String::new())
        }
    };
    node.locations = locations;
    id.map(|id| {
        node.id = id;
        node
    })
}

/// A value with the byte span it was written at.
type SpannedItem = (Item, Option<Range<usize>>);

/// The entries of a map-valued field (inline table or sub-table), each with
/// the span of its value; records their locations as `field.key`.
fn map_entries(
    ctx: &mut Ctx,
    table: &dyn TableLike,
    key: &str,
    item: &Item,
    node: &str,
    locations: &mut Locations,
) -> Vec<(String, SpannedItem)> {
    let Some(map) = item.as_table_like() else {
        let msg = format!(
            "expected a table like {{ name = \"...\" }}, not {}",
            item.type_name()
        );
        ctx.problem(
            entry_span(table, key, item),
            Some(node),
            Some(key),
            ProblemKind::InvalidValue,
            msg,
        );
        return Vec::new();
    };
    map.iter()
        .map(|(k, v)| {
            let span = entry_span(map, k, v);
            if let Some(s) = &span {
                locations
                    .0
                    .insert(format!("{key}.{k}"), Location::of_offset(ctx.text, s.start));
            }
            (k.to_string(), (v.clone(), span))
        })
        .collect()
}

fn parse_input_ref(s: &str) -> Option<InputRef> {
    let (node, output) = s.split_once('/')?;
    if node.is_empty() || output.is_empty() || output.contains('/') {
        return None;
    }
    Some(InputRef {
        node: node.to_string(),
        output: output.to_string(),
    })
}

/// Largest CPU number a Linux CPU set holds (`CPU_SETSIZE`).
const MAX_CPU: usize = 1023;

/// A node's `cpus`: at least one, each once, each a CPU number a CPU set can hold.
fn parse_cpus(v: &[i64]) -> Result<Vec<usize>, String> {
    if v.is_empty() {
        return Err("cpus must list at least one CPU (leave it out to run anywhere)".into());
    }
    let mut out: Vec<usize> = Vec::with_capacity(v.len());
    for &c in v {
        let cpu = usize::try_from(c)
            .ok()
            .filter(|&c| c <= MAX_CPU)
            .ok_or_else(|| format!("CPU {c} is not a CPU number (0 to {MAX_CPU})"))?;
        if out.contains(&cpu) {
            return Err(format!("CPU {cpu} is listed twice"));
        }
        out.push(cpu);
    }
    Ok(out)
}

pub(crate) fn too_many_replicas(n: u64) -> String {
    format!(
        "replicas = {n} is more than the bus allows: at most {MAX_REPLICAS} processes of one node (each edge is set up for {MAX_REPLICAS} publishers)"
    )
}

fn parse_replicas(item: &Item) -> Result<Replicas, String> {
    if let Some(n) = item.as_integer() {
        return match u32::try_from(n) {
            Ok(0) => Err("replicas must be at least 1 (or \"auto\"), not 0".to_string()),
            Ok(n) if n > MAX_REPLICAS => Err(too_many_replicas(n as u64)),
            Ok(n) => Ok(Replicas::Count(n)),
            Err(_) if n < 0 => Err(format!(
                "replicas must be a positive number (or \"auto\"), not {n}"
            )),
            Err(_) => Err(too_many_replicas(n as u64)),
        };
    }
    match item.as_str() {
        Some("auto") => Ok(Replicas::Auto),
        Some(s) => Err(format!(
            "replicas must be a positive number or \"auto\", not \"{s}\""
        )),
        None => Err(format!(
            "replicas must be a positive number or \"auto\", not {}",
            item.type_name()
        )),
    }
}
