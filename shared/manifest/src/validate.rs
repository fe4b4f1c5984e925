//! Checks of a parsed manifest as a graph: ids, services, edges, types, cycles.

use crate::model::*;
use crate::problem::{did_you_mean, Problem, ProblemKind};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::Path;

/// Every graph-level problem of `manifest` (those a parse cannot see):
/// duplicate or badly formed ids, unknown services, external binaries that
/// are not allowed, inputs from unknown nodes or outputs, payload type
/// mismatches, missing required inputs, cycles, restart fields without
/// `restart = "on-failure"`, zero replicas, `env` variables that load code
/// (see [`loader_variable`]) without `allow_external_binaries`.
pub fn validate(manifest: &Manifest) -> Vec<Problem> {
    validate_except(manifest, &HashSet::new())
}

/// Whether every node's binary exists where a run would start it: a
/// service next to `exe_dir` (the directory of the `lintel` executable), an
/// explicit `path` relative to the manifest. Separate from [`validate`]
/// because it depends on the machine, not on the text; a node whose binary
/// choice is already a problem of its own is skipped.
pub fn check_binaries(manifest: &Manifest, exe_dir: &Path) -> Vec<Problem> {
    let mut problems = Vec::new();
    for node in &manifest.nodes {
        let field = match &node.binary {
            BinarySource::Service(s) if manifest.catalogue.service(s).is_some() => "service",
            BinarySource::Path(_) if manifest.graph.allow_external_binaries => "path",
            _ => continue,
        };
        if let Err(crate::ResolveError::NotFound { path, .. }) =
            manifest.resolve_binary(node, exe_dir)
        {
            problems.push(Problem {
                file: manifest.file.clone(),
                location: node.locations.of(field),
                node: Some(node.id.clone()),
                field: Some(field.to_string()),
                kind: ProblemKind::MissingBinary,
                message: if field == "service" {
                    format!(
                        "the service binary {} is not built (cargo build --release --workspace)",
                        path.display()
                    )
                } else {
                    format!("the binary {} does not exist", path.display())
                },
            });
        }
    }
    problems
}

/// Nodes with more replicas than `cpus`, the CPUs a run may use: not an
/// error (the processes take turns), but no faster than `cpus` of them, and
/// each costs memory. Separate from [`validate`] because it depends on the
/// machine. `"auto"` is one per CPU and never reported.
pub fn check_replicas(manifest: &Manifest, cpus: usize) -> Vec<Problem> {
    manifest
        .nodes
        .iter()
        .filter_map(|node| match node.replicas {
            Replicas::Count(n) if n as usize > cpus.max(1) => Some(Problem {
                file: manifest.file.clone(),
                location: node.locations.of("replicas"),
                node: Some(node.id.clone()),
                field: Some("replicas".into()),
                kind: ProblemKind::BadReplicas,
                message: format!(
                    "{n} replicas on {cpus} CPU{}: they take turns on them (\"auto\" is one per CPU)",
                    if cpus == 1 { "" } else { "s" }
                ),
            }),
            _ => None,
        })
        .collect()
}

/// As [`validate`], but references to `dropped` ids (nodes that had parse
/// problems of their own) are not reported again.
pub(crate) fn validate_except(manifest: &Manifest, dropped: &HashSet<String>) -> Vec<Problem> {
    let mut problems = Vec::new();
    let mut push = |node: &NodeSpec, field: &str, kind: ProblemKind, message: String| {
        problems.push(Problem {
            file: manifest.file.clone(),
            location: node.locations.of(field),
            node: Some(node.id.clone()),
            field: (!field.is_empty()).then(|| field.to_string()),
            kind,
            message,
        });
    };

    // Ids: well formed, unique.
    let mut first_of: HashMap<&str, &NodeSpec> = HashMap::new();
    for node in &manifest.nodes {
        if !is_kebab_case(&node.id) {
            push(
                node,
                "id",
                ProblemKind::BadId,
                format!("'{}' is not a kebab-case id (lowercase letters, digits and single '-', starting with a letter)", node.id),
            );
        }
        if let Some(first) = first_of.get(node.id.as_str()) {
            let at = first
                .locations
                .of("id")
                .map(|l| format!(" at line {}", l.line))
                .unwrap_or_default();
            push(
                node,
                "id",
                ProblemKind::DuplicateId,
                format!("duplicate id '{}' (first defined{at})", node.id),
            );
        } else {
            first_of.insert(&node.id, node);
        }
    }
    let by_id = first_of;

    for node in &manifest.nodes {
        // The binary.
        let info = match &node.binary {
            BinarySource::Service(s) => {
                let catalogue = manifest.catalogue;
                let info = catalogue.service(s);
                if info.is_none() {
                    let hint = match did_you_mean(s, catalogue.names()) {
                        Some(m) => format!(" (did you mean '{m}'?)"),
                        None => format!(
                            " (known services: {})",
                            catalogue.names().collect::<Vec<_>>().join(", ")
                        ),
                    };
                    if !s.is_empty() {
                        push(
                            node,
                            "service",
                            ProblemKind::UnknownService,
                            format!("unknown service '{s}'{hint}"),
                        );
                    }
                }
                info
            }
            BinarySource::Path(p) => {
                if !manifest.graph.allow_external_binaries {
                    push(
                        node,
                        "path",
                        ProblemKind::ExternalBinaryNotAllowed,
                        format!(
                            "an explicit binary path ('{}') needs [graph] allow_external_binaries = true",
                            p.display()
                        ),
                    );
                }
                None
            }
        };

        // The aggregator writes the run's outputs into the run directory
        // (`lintel run --out ROOT` chooses where runs go): an `--out` of its
        // own would put them outside it, beside nothing of the run.
        if matches!(&node.binary, BinarySource::Service(s) if s == "label-aggregator")
            && node
                .args
                .iter()
                .any(|a| a == "--out" || a.starts_with("--out="))
        {
            push(
                node,
                "args",
                ProblemKind::OutputOutsideRun,
                "`--out` would write the run's outputs outside its run directory; choose where runs go with `lintel run --out DIR`".to_string(),
            );
        }

        // The environment: no variable that loads code, unless the manifest
        // may run any code anyway.
        for name in node.env.keys() {
            let field = format!("env.{name}");
            if name.is_empty() || name.contains('=') || name.contains('\0') {
                push(
                    node,
                    &field,
                    ProblemKind::BadEnvName,
                    format!("{name:?} is not an environment variable name (it is empty or holds '=' or NUL)"),
                );
            } else if let Some(why) = loader_variable(name) {
                if !manifest.graph.allow_external_binaries {
                    push(
                        node,
                        &field,
                        ProblemKind::LoaderVariableNotAllowed,
                        format!(
                            "{name} makes the process load code ({why}): it needs [graph] allow_external_binaries = true"
                        ),
                    );
                }
            }
        }

        // Declared outputs of a known service must be the catalogue's.
        if let Some(info) = info {
            for (name, payload) in &node.outputs {
                match info.output(name) {
                    Some(port) if port.payload == *payload => {}
                    Some(port) => push(
                        node,
                        &format!("outputs.{name}"),
                        ProblemKind::OutputMismatch,
                        format!(
                            "service '{}' produces {} on '{name}', not {payload}",
                            info.name, port.payload
                        ),
                    ),
                    None => push(
                        node,
                        &format!("outputs.{name}"),
                        ProblemKind::OutputMismatch,
                        format!(
                            "service '{}' has no output '{name}' (its outputs: {})",
                            info.name,
                            port_list(info.outputs)
                        ),
                    ),
                }
            }
        }

        // Inputs.
        for (port, source) in &node.inputs {
            let field = format!("inputs.{port}");
            let wanted = match info {
                Some(info) => match info.input(port) {
                    Some(p) => Some(p.payload),
                    None => {
                        push(
                            node,
                            &field,
                            ProblemKind::UnknownInput,
                            format!(
                                "service '{}' has no input '{port}' (its inputs: {})",
                                info.name,
                                port_list(info.inputs)
                            ),
                        );
                        None
                    }
                },
                None => None,
            };
            let Some(producer) = by_id.get(source.node.as_str()) else {
                if !dropped.contains(&source.node) {
                    let hint = did_you_mean(&source.node, by_id.keys().copied())
                        .map(|m| format!(" (did you mean '{m}'?)"))
                        .unwrap_or_default();
                    push(
                        node,
                        &field,
                        ProblemKind::UnknownNode,
                        format!("unknown node '{}'{hint}", source.node),
                    );
                }
                continue;
            };
            match producer.outputs.get(&source.output) {
                // Written but invalid: the producer's own problem says so.
                None if producer
                    .locations
                    .has(&format!("outputs.{}", source.output)) => {}
                None => {
                    let have: Vec<&str> = producer.outputs.keys().map(String::as_str).collect();
                    let have = if have.is_empty() {
                        "none".to_string()
                    } else {
                        have.join(", ")
                    };
                    push(
                        node,
                        &field,
                        ProblemKind::UnknownOutput,
                        format!(
                            "node '{}' has no output '{}' (its outputs: {have})",
                            producer.id, source.output
                        ),
                    );
                }
                Some(produced) => {
                    // A live feed drops what nobody takes in time: only a
                    // live view's input may read one.
                    let live_out = producer
                        .service()
                        .and_then(|s| manifest.catalogue.service(s))
                        .and_then(|i| i.output(&source.output))
                        .is_some_and(|p| p.live);
                    let data_in = info.and_then(|i| i.input(port)).is_some_and(|p| !p.live);
                    if live_out && data_in {
                        push(
                            node,
                            &field,
                            ProblemKind::LiveFeedToDataInput,
                            format!(
                                "'{source}' is a live view's feed, which drops frames nobody takes in time, but input '{port}' of '{}' needs every batch: read another output of '{}'",
                                node.service().unwrap_or("?"),
                                producer.id
                            ),
                        );
                    }
                    if let Some(wanted) = wanted {
                        if *produced != wanted {
                            push(
                                node,
                                &field,
                                ProblemKind::TypeMismatch,
                                format!(
                                    "type mismatch: '{source}' carries {produced}, but input '{port}' of '{}' takes {wanted}",
                                    node.service().unwrap_or("?")
                                ),
                            );
                        }
                    }
                }
            }
        }
        if let Some(info) = info {
            for p in info.inputs.iter().filter(|p| !p.optional) {
                // (An input written but invalid has its own problem.)
                if !node.inputs.contains_key(p.name)
                    && !node.locations.has(&format!("inputs.{}", p.name))
                {
                    push(
                        node,
                        "",
                        ProblemKind::MissingInput,
                        format!(
                            "service '{}' needs input '{}' ({}): add inputs = {{ {} = \"node-id/output\" }}",
                            info.name, p.name, p.payload, p.name
                        ),
                    );
                }
            }
        }

        // Replicas and restarts.
        match node.replicas {
            Replicas::Count(0) => push(
                node,
                "replicas",
                ProblemKind::BadReplicas,
                "replicas must be at least 1 (or \"auto\")".into(),
            ),
            Replicas::Count(n) if n > MAX_REPLICAS => push(
                node,
                "replicas",
                ProblemKind::BadReplicas,
                crate::parse::too_many_replicas(n.into()),
            ),
            _ => {}
        }
        // One process reads what many write, or many read what one writes:
        // a replicated node feeding a replicated node has no edge layout.
        for (port, source) in &node.inputs {
            if let Some(producer) = by_id.get(source.node.as_str()) {
                if producer.replicas != Replicas::Count(1)
                    && node.replicas != Replicas::Count(1)
                    && producer.id != node.id
                {
                    push(
                        node,
                        &format!("inputs.{port}"),
                        ProblemKind::BadReplicas,
                        format!(
                            "replicated node '{}' cannot feed replicated node '{}': give one of them replicas = 1",
                            producer.id, node.id
                        ),
                    );
                }
            }
        }
        if node.restart != RestartPolicy::OnFailure {
            if node.locations.has("max_restarts") || node.max_restarts != DEFAULT_MAX_RESTARTS {
                push(
                    node,
                    "max_restarts",
                    ProblemKind::RestartWithoutOnFailure,
                    "max_restarts only applies with restart = \"on-failure\"".into(),
                );
            }
            if node.locations.has("restart_delay") || node.restart_delay != DEFAULT_RESTART_DELAY {
                push(
                    node,
                    "restart_delay",
                    ProblemKind::RestartWithoutOnFailure,
                    "restart_delay only applies with restart = \"on-failure\"".into(),
                );
            }
        }
    }

    // Cycles, one problem per strongly connected component.
    for cycle in find_cycles(manifest) {
        let first = &manifest.nodes[cycle[0]];
        let next = &manifest.nodes[cycle[1 % cycle.len()]];
        // Point at the input of the next node that reads from the first.
        let port = next
            .inputs
            .iter()
            .find(|(_, r)| r.node == first.id)
            .map(|(p, _)| format!("inputs.{p}"))
            .unwrap_or_default();
        let mut path: Vec<&str> = cycle
            .iter()
            .map(|&i| manifest.nodes[i].id.as_str())
            .collect();
        path.push(&first.id);
        push(
            next,
            &port,
            ProblemKind::Cycle,
            format!("cycle: {}", path.join(" → ")),
        );
    }
    problems
}

/// Why environment variable `name` makes a process load code or choose which
/// code it loads, if it does; `None` for an ordinary variable.
///
/// The list is glibc's own: the variables its dynamic loader removes from the
/// environment of set-user-ID programs (`UNSECURE_ENVVARS` in
/// `sysdeps/generic/unsecvars.h`), because they let whoever sets them change
/// what a program it does not control loads or reads. Every `LD_*` name is
/// refused, not only the ones glibc lists today, since the loader reads that
/// family alone (`ld.so(8)`). `TMPDIR` is on glibc's list but is left out: it
/// chooses where temporary files go and loads nothing. Names are compared
/// without regard to case. The services spawn no program, so `PATH` is not
/// on the list.
pub fn loader_variable(name: &str) -> Option<&'static str> {
    let upper = name.to_ascii_uppercase();
    if upper.starts_with("LD_") {
        return Some("read by the dynamic loader (ld.so), e.g. LD_PRELOAD and LD_AUDIT load any shared library into the process");
    }
    Some(match upper.as_str() {
        "GLIBC_TUNABLES" => "parsed by the dynamic loader before the program starts, and chooses the libraries' hardware variants",
        "GCONV_PATH" => "iconv loads its conversion modules (shared libraries) from it",
        "GETCONF_DIR" => "getconf runs the programs found there",
        "LOCPATH" | "NLSPATH" => "libc loads locale data and message catalogues from it",
        "MALLOC_TRACE" => "malloc writes its trace to the file it names",
        "HOSTALIASES" | "LOCALDOMAIN" | "RES_OPTIONS" | "RESOLV_HOST_CONF" | "NIS_PATH" => {
            "it redirects libc's name resolution"
        }
        "TZDIR" => "libc loads time-zone files from it",
        _ => return None,
    })
}

fn port_list(ports: &[crate::catalogue::Port]) -> String {
    if ports.is_empty() {
        "none".to_string()
    } else {
        ports
            .iter()
            .map(|p| format!("{} ({})", p.name, p.payload))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

pub(crate) fn is_kebab_case(id: &str) -> bool {
    let mut chars = id.chars();
    matches!(chars.next(), Some('a'..='z'))
        && !id.ends_with('-')
        && !id.contains("--")
        && id.chars().all(|c| matches!(c, 'a'..='z' | '0'..='9' | '-'))
}

/// Node indices of the producers each node reads from (first node of each id).
pub(crate) fn upstream_indices(manifest: &Manifest) -> Vec<Vec<usize>> {
    let mut index_of: HashMap<&str, usize> = HashMap::new();
    for (i, n) in manifest.nodes.iter().enumerate() {
        index_of.entry(&n.id).or_insert(i);
    }
    manifest
        .nodes
        .iter()
        .map(|n| {
            let mut ups: Vec<usize> = n
                .inputs
                .values()
                .filter_map(|r| index_of.get(r.node.as_str()).copied())
                .collect();
            ups.sort_unstable();
            ups.dedup();
            ups
        })
        .collect()
}

/// One cycle (as node indices in data-flow order) per strongly connected
/// component that has one.
pub(crate) fn find_cycles(manifest: &Manifest) -> Vec<Vec<usize>> {
    let ups = upstream_indices(manifest);
    let n = ups.len();
    // Downstream adjacency: producer → consumers.
    let mut downs = vec![Vec::new(); n];
    for (consumer, producers) in ups.iter().enumerate() {
        for &p in producers {
            downs[p].push(consumer);
        }
    }
    let components = strongly_connected(&downs);
    let mut cycles = Vec::new();
    for comp in components {
        let in_comp: HashSet<usize> = comp.iter().copied().collect();
        let start = *comp.iter().min().unwrap();
        let self_loop = downs[start].contains(&start);
        if comp.len() == 1 && !self_loop {
            continue;
        }
        if comp.len() == 1 {
            cycles.push(vec![start]);
            continue;
        }
        // Breadth-first search from start back to start inside the component.
        let mut parent: BTreeMap<usize, usize> = BTreeMap::new();
        let mut queue = std::collections::VecDeque::from([start]);
        let mut found = None;
        while let Some(u) = queue.pop_front() {
            for &v in &downs[u] {
                if !in_comp.contains(&v) {
                    continue;
                }
                if v == start {
                    found = Some(u);
                    break;
                }
                if let std::collections::btree_map::Entry::Vacant(e) = parent.entry(v) {
                    e.insert(u);
                    queue.push_back(v);
                }
            }
            if found.is_some() {
                break;
            }
        }
        let Some(mut u) = found else { continue };
        let mut path = vec![u];
        while u != start {
            u = parent[&u];
            path.push(u);
        }
        path.reverse();
        cycles.push(path);
    }
    cycles.sort();
    cycles
}

/// Tarjan's algorithm, iterative (manifests are small, but input is input).
fn strongly_connected(adj: &[Vec<usize>]) -> Vec<Vec<usize>> {
    let n = adj.len();
    let mut index = vec![usize::MAX; n];
    let mut low = vec![0; n];
    let mut on_stack = vec![false; n];
    let mut stack = Vec::new();
    let mut next_index = 0;
    let mut out = Vec::new();
    for root in 0..n {
        if index[root] != usize::MAX {
            continue;
        }
        let mut call: Vec<(usize, usize)> = vec![(root, 0)];
        index[root] = next_index;
        low[root] = next_index;
        next_index += 1;
        stack.push(root);
        on_stack[root] = true;
        while let Some(&mut (v, ref mut edge)) = call.last_mut() {
            if *edge < adj[v].len() {
                let w = adj[v][*edge];
                *edge += 1;
                if index[w] == usize::MAX {
                    index[w] = next_index;
                    low[w] = next_index;
                    next_index += 1;
                    stack.push(w);
                    on_stack[w] = true;
                    call.push((w, 0));
                } else if on_stack[w] {
                    low[v] = low[v].min(index[w]);
                }
            } else {
                call.pop();
                if let Some(&(parent, _)) = call.last() {
                    low[parent] = low[parent].min(low[v]);
                }
                if low[v] == index[v] {
                    let mut comp = Vec::new();
                    loop {
                        let w = stack.pop().unwrap();
                        on_stack[w] = false;
                        comp.push(w);
                        if w == v {
                            break;
                        }
                    }
                    out.push(comp);
                }
            }
        }
    }
    out
}
