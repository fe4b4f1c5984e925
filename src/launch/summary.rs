//! The end-of-run summary: per node and per edge, from the nodes' own counters.

use std::collections::BTreeMap;
use std::time::Duration;

use bus::NodeStats;

use super::plan::RunPlan;

/// How the run went, for the terminal and the exit code.
pub struct RunReport {
    pub lines: Vec<String>,
    /// Batches lost or dropped anywhere.
    pub lost: u64,
    /// Edges whose sent and received totals disagree.
    pub mismatched_edges: usize,
}

pub struct NodeOutcome {
    pub status: String,
    pub restarts: u32,
    pub wall: Duration,
}

fn mib(kib: u64) -> String {
    format!("{:.0} MiB", kib as f64 / 1024.0)
}

fn ms(ns: u64) -> String {
    format!("{:.0} ms", ns as f64 / 1e6)
}

pub fn report(
    plan: &RunPlan,
    stats: &BTreeMap<String, NodeStats>,
    outcomes: &BTreeMap<String, NodeOutcome>,
    complete: bool,
) -> RunReport {
    let mut lines = Vec::new();
    lines.push(format!(
        "{:<20} {:<22} {:>8} {:>10} {:>10} {:>10}  {}",
        "node", "status", "restarts", "wall", "cpu", "peak mem", "notes"
    ));
    for inst in &plan.instances {
        let id = &inst.config.instance_id;
        let st = stats.get(id);
        let out = outcomes.get(id);
        let counters: Vec<String> = st
            .map(|s| {
                s.counters
                    .iter()
                    .filter(|(k, _)| !k.ends_with("_ns"))
                    .map(|(k, v)| format!("{k}={v}"))
                    .collect()
            })
            .unwrap_or_default();
        lines.push(format!(
            "{:<20} {:<22} {:>8} {:>10} {:>10} {:>10}  {}",
            id,
            out.map(|o| o.status.as_str()).unwrap_or("-"),
            out.map(|o| o.restarts).unwrap_or(0),
            st.map(|s| ms(s.wall_ns))
                .or(out.map(|o| ms(o.wall.as_nanos() as u64)))
                .unwrap_or_default(),
            st.map(|s| ms(s.cpu_ns)).unwrap_or_else(|| "-".into()),
            st.filter(|s| s.max_rss_kib > 0)
                .map(|s| mib(s.max_rss_kib))
                .unwrap_or_else(|| "-".into()),
            counters.join(" ")
        ));
    }
    let in_process = plan
        .instances
        .first()
        .is_some_and(|i| matches!(i.config.transport, bus::Transport::InProcess));
    let peaks: Vec<u64> = stats.values().map(|s| s.max_rss_kib).collect();
    if !peaks.is_empty() {
        lines.push(if in_process {
            format!(
                "peak memory: {} (one process)",
                mib(peaks.iter().copied().max().unwrap_or(0))
            )
        } else {
            format!(
                "peak memory: {} summed over the {} processes (largest {})",
                mib(peaks.iter().sum()),
                peaks.len(),
                mib(peaks.iter().copied().max().unwrap_or(0))
            )
        });
    }
    lines.push(String::new());
    lines.push(format!(
        "{:<54} {:>9} {:>9} {:>11} {:>9}  {}",
        "edge", "sent", "received", "items", "dropped", "check"
    ));
    // Group by producer output: a fan-out output (partitioner → workers) is one row.
    let mut groups: BTreeMap<(String, String, String, String), Vec<&super::plan::EdgeService>> =
        BTreeMap::new();
    for e in &plan.edges {
        groups
            .entry((
                e.from_node.clone(),
                e.output.clone(),
                e.to_node.clone(),
                e.input.clone(),
            ))
            .or_default()
            .push(e);
    }
    // An output read by several nodes (the live view's second consumer of
    // the scans and segments) sends every batch to each: its totals are
    // each consumer's times their number.
    let mut consumers_of: BTreeMap<(String, String), u64> = BTreeMap::new();
    for (from, output, _, _) in groups.keys() {
        *consumers_of
            .entry((from.clone(), output.clone()))
            .or_default() += 1;
    }
    let mut lost = 0;
    let mut mismatched = 0;
    for ((from, output, to, input), services) in groups {
        let live = services.iter().any(|e| e.live);
        let k = consumers_of[&(from.clone(), output.clone())];
        let sum = |node: &str, port: &str, is_input: bool| -> (u64, u64, u64, u64, bool) {
            let mut t: (u64, u64, u64, u64, bool) = (0, 0, 0, 0, false);
            for inst in plan.instances.iter().filter(|i| i.node_id == node) {
                if let Some(s) = stats.get(&inst.config.instance_id) {
                    let ports = if is_input { &s.inputs } else { &s.outputs };
                    if let Some(p) = ports.get(port) {
                        t.0 += p.batches;
                        t.1 += p.items;
                        t.2 = t.2.wrapping_add(p.checksum);
                        t.3 += p.dropped;
                        t.4 = true;
                    }
                }
            }
            t
        };
        let mut sent = sum(&from, &output, false);
        let recv = sum(&to, &input, true);
        if k > 1 && sent.0 == recv.0 * k && sent.1 == recv.1 * k && sent.2 == recv.2.wrapping_mul(k)
        {
            sent = (recv.0, recv.1, recv.2, sent.3, sent.4);
        } else if k > 1 {
            sent.0 /= k;
            sent.1 /= k;
        }
        // A killed node's counters die with it; what it held was re-sent.
        let restarted = [&from, &to].iter().any(|n| {
            plan.instances.iter().filter(|i| &&i.node_id == n).any(|i| {
                outcomes
                    .get(&i.config.instance_id)
                    .is_some_and(|o| o.restarts > 0)
            })
        });
        let dropped = sent.3 + recv.3;
        lost += dropped;
        let check = if live {
            // A live view's feed: what a client asked for, never waited for.
            match recv.4 {
                true => format!("live (seen {} of {})", recv.0, sent.0),
                false => "live (nobody watched)".to_string(),
            }
        } else if !sent.4 || !recv.4 {
            "incomplete".to_string()
        } else if sent.0 == recv.0 && sent.1 == recv.1 && sent.2 == recv.2 {
            "ok".to_string()
        } else if restarted {
            "restarted (in-flight batches re-sent)".to_string()
        } else {
            mismatched += 1;
            format!(
                "MISMATCH ({} batches missing)",
                sent.0.saturating_sub(recv.0)
            )
        };
        lines.push(format!(
            "{:<54} {:>9} {:>9} {:>11} {:>9}  {}",
            format!("{from}/{output} → {to}/{input}"),
            sent.0,
            recv.0,
            recv.1,
            dropped,
            check
        ));
    }
    for (id, s) in stats {
        let n = s.counters.get(bus::DATA_LOSS_COUNTER).copied().unwrap_or(0);
        if n > 0 {
            lost += n;
            lines.push(format!("{id}: input lost ({n}); see its log"));
        }
    }
    if !complete {
        lines.push("run interrupted: outputs hold what was processed before the stop".into());
    }
    RunReport {
        lines,
        lost,
        mismatched_edges: mismatched,
    }
}
