//! From a manifest to the processes of one run: instances, their bus
//! configuration, and the services the launcher must create.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Result};
use bus::{InputSpec, NodeConfig, OutputSpec, Transport};
use manifest::{Manifest, NodeSpec, PayloadType, RestartPolicy};

use super::supervisor::Restart;

/// One service (edge) to create, with its payload type.
#[derive(Debug, Clone, PartialEq)]
pub struct EdgeService {
    pub name: String,
    pub payload: EdgePayload,
    /// For the summary: `from-node/output → to-node/input`.
    pub from_node: String,
    pub output: String,
    pub to_node: String,
    pub input: String,
    /// A live view's edge (see [`manifest::Port::live`]): lossy by design,
    /// so the summary does not count what it skipped as lost.
    pub live: bool,
}

/// Payload of an edge: a manifest type, or one of the internal channels:
/// acknowledgements from map workers back to the partitioner, and the
/// partitioner's plans to the label aggregator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EdgePayload {
    Data(PayloadType),
    Acks,
    Plans,
}

/// One process (or thread, in-process) of the run.
#[derive(Debug, Clone)]
pub struct InstancePlan {
    pub config: NodeConfig,
    pub node_id: String,
    /// Workspace service name (None for an external binary).
    pub service: Option<String>,
    pub args: Vec<String>,
    pub env: BTreeMap<String, String>,
    pub restart: Restart,
    pub critical: bool,
}

#[derive(Debug, Clone)]
pub struct RunPlan {
    pub instances: Vec<InstancePlan>,
    pub edges: Vec<EdgeService>,
}

/// Settings of `lintel run` that every node sees.
pub struct PlanSettings {
    pub cores: usize,
    pub transport: Transport,
    pub out_dir: Option<PathBuf>,
    pub backpressure_timeout: Duration,
    pub connect_timeout: Duration,
}

// Every replica of a node publishes on the edge its consumer reads.
const _: () = assert!(manifest::MAX_REPLICAS as usize <= bus::ipc::MAX_PUBLISHERS);

/// `producer`'s output `port` also publishes on `service`, read by `consumer`
/// (woken on every batch); `live`: a live view's output.
fn add_output(
    configs: &mut BTreeMap<String, NodeConfig>,
    producer: &str,
    port: &str,
    service: &str,
    consumer: &str,
    live: bool,
) {
    let out = configs
        .get_mut(producer)
        .expect("a config per instance")
        .outputs
        .entry(port.to_string())
        .or_insert(OutputSpec {
            services: Vec::new(),
            wake: Vec::new(),
            subscribers: 1,
            live,
        });
    out.live |= live;
    out.services.push(service.to_string());
    out.wake.push(consumer.to_string());
}

/// The node that answers an answered output (the map workers, which answer
/// the partitioner), as the catalogue declares it.
pub fn answering_node(m: &Manifest) -> Option<String> {
    m.edges().into_iter().find_map(|e| {
        let answered = m
            .node(&e.from)
            .and_then(NodeSpec::service)
            .and_then(|s| m.catalogue.service(s))
            .and_then(|info| info.channels.answered)?;
        (answered.output == e.output).then(|| e.to.clone())
    })
}

pub fn plan_run(m: &Manifest, s: &PlanSettings) -> Result<RunPlan> {
    let instances = m.expand_replicas(s.cores);
    let replicas_of = |id: &str| instances.iter().filter(|i| i.node_id == id).count();
    let mut configs: BTreeMap<String, NodeConfig> = BTreeMap::new();
    for i in &instances {
        let mut c = NodeConfig::new(
            &i.node_id,
            i.replica as u32,
            i.replicas as u32,
            s.transport.clone(),
        );
        c.instance_id = i.instance_id.clone();
        c.out_dir = s.out_dir.clone();
        c.backpressure_timeout = s.backpressure_timeout;
        c.connect_timeout = s.connect_timeout;
        configs.insert(i.instance_id.clone(), c);
    }
    let ids_of = |id: &str| -> Vec<String> {
        instances
            .iter()
            .filter(|i| i.node_id == id)
            .map(|i| i.instance_id.clone())
            .collect()
    };
    let mut edges = Vec::new();
    for e in m.edges() {
        let payload = match e.payload {
            Some(p) => p,
            None => bail!(
                "edge {}/{} → {}: the output has no payload type",
                e.from,
                e.output,
                e.to
            ),
        };
        let producers = ids_of(&e.from);
        let consumers = ids_of(&e.to);
        let (np, nc) = (replicas_of(&e.from), replicas_of(&e.to));
        // Service naming: one service per consumer replica; its publishers are
        // every producer replica (fan-in), or the one producer (fan-out).
        if np > 1 && nc > 1 {
            bail!(
                "edge {}/{} → {}: a replicated node cannot feed another replicated node",
                e.from,
                e.output,
                e.to
            );
        }
        // A live view's output makes its edge live: lossy, never waited for.
        let live = m
            .node(&e.from)
            .and_then(NodeSpec::service)
            .and_then(|s| m.catalogue.service(s))
            .and_then(|info| info.output(&e.output))
            .is_some_and(|p| p.live);
        let base = format!("{}/{}", e.from, e.output);
        let shared_output = m
            .edges()
            .iter()
            .filter(|o| o.from == e.from && o.output == e.output)
            .count()
            > 1;
        for (k, consumer) in consumers.iter().enumerate() {
            let mut name = base.clone();
            if shared_output {
                name = format!("{name}@{}", e.to);
            }
            if nc > 1 {
                name = format!("{name}/{k}");
            }
            edges.push(EdgeService {
                name: name.clone(),
                payload: EdgePayload::Data(payload),
                from_node: e.from.clone(),
                output: e.output.clone(),
                to_node: e.to.clone(),
                input: e.input.clone(),
                live,
            });
            configs.get_mut(consumer).unwrap().inputs.insert(
                e.input.clone(),
                InputSpec {
                    service: name.clone(),
                    publishers: np as u32,
                    live,
                },
            );
            for p in &producers {
                add_output(&mut configs, p, &e.output, &name, consumer, live);
            }
        }
        // The consumers of an answered output (the map workers) answer
        // their producer (the partitioner), which balances load on what is
        // still in flight: the catalogue declares it.
        let answered = m
            .node(&e.from)
            .and_then(NodeSpec::service)
            .and_then(|s| m.catalogue.service(s))
            .and_then(|info| info.channels.answered)
            .filter(|a| a.output == e.output);
        if let Some(a) = answered {
            let port = a.answers;
            let name = format!("{}/{port}", e.to);
            edges.push(EdgeService {
                name: name.clone(),
                payload: EdgePayload::Acks,
                from_node: e.to.clone(),
                output: port.into(),
                to_node: e.from.clone(),
                input: port.into(),
                live: false,
            });
            for p in &producers {
                configs.get_mut(p).unwrap().inputs.insert(
                    port.into(),
                    InputSpec {
                        service: name.clone(),
                        publishers: nc as u32,
                        live: false,
                    },
                );
            }
            for c in &consumers {
                configs.get_mut(c).unwrap().outputs.insert(
                    port.into(),
                    OutputSpec {
                        services: vec![name.clone()],
                        wake: producers.clone(),
                        subscribers: 1,
                        live: false,
                    },
                );
            }
        }
    }
    // The partitioner tells the label aggregator which partitions make up
    // each epoch's map, so answers for partitions a later epoch replaced
    // are left out of the stitched labels.
    let channels = |n: &NodeSpec| {
        n.service()
            .and_then(|s| m.catalogue.service(s))
            .map(|i| i.channels)
            .unwrap_or_default()
    };
    for p in m.nodes.iter() {
        let Some(port) = channels(p).announces else {
            continue;
        };
        for a in m.nodes.iter().filter(|a| channels(a).reads == Some(port)) {
            let (producers, consumers) = (ids_of(&p.id), ids_of(&a.id));
            // One aggregator instance reads one service (it is never replicated).
            let [consumer] = consumers.as_slice() else {
                continue;
            };
            let name = format!("{}/{port}@{}", p.id, a.id);
            edges.push(EdgeService {
                name: name.clone(),
                payload: EdgePayload::Plans,
                from_node: p.id.clone(),
                output: port.into(),
                to_node: a.id.clone(),
                input: port.into(),
                live: false,
            });
            for pi in &producers {
                add_output(&mut configs, pi, port, &name, consumer, false);
            }
            {
                configs.get_mut(consumer).unwrap().inputs.insert(
                    port.into(),
                    InputSpec {
                        service: name.clone(),
                        publishers: producers.len() as u32,
                        live: false,
                    },
                );
            }
        }
    }
    let mut out = Vec::new();
    for i in &instances {
        let node = m.node(&i.node_id).expect("instance of a manifest node");
        out.push(InstancePlan {
            config: configs.remove(&i.instance_id).unwrap(),
            node_id: i.node_id.clone(),
            service: node.service().map(str::to_string),
            args: node.args.clone(),
            env: node.env.clone(),
            restart: match node.restart {
                RestartPolicy::Never => Restart::Never,
                RestartPolicy::OnFailure => Restart::OnFailure {
                    max_restarts: node.max_restarts,
                    delay: node.restart_delay,
                },
            },
            critical: node.critical,
        });
    }
    Ok(RunPlan {
        instances: out,
        edges,
    })
}

/// Replace (or add) `--flag value` in an argument list: the command line of
/// `lintel run` overrides what the manifest says.
pub fn override_arg(args: &mut Vec<String>, flag: &str, value: &str) {
    let mut i = 0;
    while i < args.len() {
        if args[i] == flag {
            args.drain(i..(i + 2).min(args.len()));
        } else if args[i].starts_with(&format!("{flag}=")) {
            args.remove(i);
        } else {
            i += 1;
        }
    }
    args.push(flag.to_string());
    args.push(value.to_string());
}

/// Make a path absolute against the current directory (children may run elsewhere).
pub fn absolute(p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir()
            .map(|d| d.join(p))
            .unwrap_or_else(|_| p.to_path_buf())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest(text: &str) -> Manifest {
        manifest::parse_manifest(
            text,
            Path::new("test.toml"),
            crate::launch::services::CATALOGUE,
        )
        .unwrap()
    }

    #[test]
    fn workers_get_one_service_each_and_share_the_aggregator_edge() {
        let m = manifest(include_str!("../../launch/default.toml"));
        let s = PlanSettings {
            cores: 3,
            transport: Transport::InProcess,
            out_dir: None,
            backpressure_timeout: Duration::from_secs(1),
            connect_timeout: Duration::from_secs(1),
        };
        let plan = plan_run(&m, &s).unwrap();
        let part = plan
            .instances
            .iter()
            .find(|i| i.node_id == "partitioner")
            .unwrap();
        assert_eq!(part.config.outputs["partitions"].services.len(), 3);
        assert_eq!(part.config.inputs["acks"].publishers, 3);
        let agg = plan
            .instances
            .iter()
            .find(|i| i.node_id == "label-aggregator")
            .unwrap();
        assert_eq!(agg.config.inputs["labels"].publishers, 3);
        let w1 = plan
            .instances
            .iter()
            .find(|i| i.config.instance_id == "map-worker.1")
            .unwrap();
        assert_eq!(
            w1.config.inputs["partitions"].service,
            "partitioner/partitions/1"
        );
        assert_eq!(
            plan.edges
                .iter()
                .filter(|e| e.payload == EdgePayload::Acks)
                .count(),
            1
        );
    }

    /// The acks and plans channels come from the catalogue's declared
    /// channels: they follow the services, whatever the nodes are called.
    #[test]
    fn the_declared_channels_connect_nodes_of_any_id() {
        let text = include_str!("../../launch/segments.toml")
            .replace("id = \"partitioner\"", "id = \"split\"")
            .replace("\"partitioner/", "\"split/")
            .replace("id = \"label-aggregator\"", "id = \"stitch\"")
            .replace("id = \"map-worker\"", "id = \"solve\"")
            .replace("\"map-worker/", "\"solve/");
        let m = manifest(&text);
        let s = PlanSettings {
            cores: 2,
            transport: Transport::InProcess,
            out_dir: None,
            backpressure_timeout: Duration::from_secs(1),
            connect_timeout: Duration::from_secs(1),
        };
        let plan = plan_run(&m, &s).unwrap();
        let acks: Vec<_> = plan
            .edges
            .iter()
            .filter(|e| e.payload == EdgePayload::Acks)
            .collect();
        assert_eq!(acks.len(), 1);
        assert_eq!(
            (acks[0].from_node.as_str(), acks[0].to_node.as_str()),
            ("solve", "split")
        );
        let plans: Vec<_> = plan
            .edges
            .iter()
            .filter(|e| e.payload == EdgePayload::Plans)
            .collect();
        assert_eq!(plans.len(), 1);
        assert_eq!(
            (plans[0].from_node.as_str(), plans[0].to_node.as_str()),
            ("split", "stitch")
        );
        let split = plan
            .instances
            .iter()
            .find(|i| i.node_id == "split")
            .unwrap();
        assert_eq!(split.config.inputs["acks"].publishers, 2);
    }

    #[test]
    fn command_line_overrides_manifest_args() {
        let mut a = vec![
            "--rate".to_string(),
            "1".into(),
            "--loop".into(),
            "--rate=2".into(),
        ];
        override_arg(&mut a, "--rate", "0");
        assert_eq!(a, vec!["--loop", "--rate", "0"]);
    }
}
