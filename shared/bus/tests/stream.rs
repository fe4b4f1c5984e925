//! The stream protocol over both transports: everything sent arrives, in
//! order, unchanged, and the end of stream closes the input.

use std::sync::Arc;

use bus::{Event, InputSpec, Node, NodeConfig, OutputSpec, Transport};
use wire::{ScanHeader, Scans};

fn configs(transport: Transport, publishers: u32) -> (Vec<NodeConfig>, NodeConfig) {
    let mut pubs = Vec::new();
    for k in 0..publishers {
        let mut a = NodeConfig::new("src", k, publishers, transport.clone());
        a.outputs.insert(
            "scans".into(),
            OutputSpec {
                services: vec!["src/scans".into()],
                wake: vec!["dst".into()],
                subscribers: 1,
                live: false,
            },
        );
        pubs.push(a);
    }
    let mut b = NodeConfig::new("dst", 0, 1, transport);
    b.inputs.insert(
        "scans".into(),
        InputSpec {
            service: "src/scans".into(),
            publishers,
            live: false,
        },
    );
    (pubs, b)
}

fn run_stream(
    pubs: Vec<NodeConfig>,
    sub: NodeConfig,
    hub: Option<Arc<bus::local::Hub>>,
    batches: u64,
) {
    let make = move |c: NodeConfig, hub: &Option<Arc<bus::local::Hub>>| match hub {
        Some(h) => Node::in_process(c, h.clone()).unwrap(),
        None => node_from(c),
    };
    let hub2 = hub.clone();
    let receiver = std::thread::spawn(move || {
        let node = make(sub, &hub2);
        let mut input = node.input::<Scans>("scans").unwrap();
        let mut seen = std::collections::BTreeMap::<u32, Vec<u64>>::new();
        loop {
            match input.recv().unwrap() {
                Event::Input(b) => {
                    let h = b.header();
                    assert_eq!(b.items().len() as u64, h.scan_index % 361);
                    assert!(b.items().iter().all(|&r| r == h.scan_index as f32));
                    seen.entry(h.env.publisher).or_default().push(h.scan_index);
                }
                Event::InputClosed => break,
                Event::Stop => panic!("unexpected stop"),
            }
        }
        node.finish().unwrap();
        seen
    });
    let mut senders = Vec::new();
    for c in pubs {
        let hub = hub.clone();
        senders.push(std::thread::spawn(move || {
            let node = make(c, &hub);
            let mut out = node.output::<Scans>("scans").unwrap();
            for i in 0..batches {
                let header = ScanHeader {
                    scan_index: i,
                    ..Default::default()
                };
                let n = (i % 361) as usize;
                if i % 2 == 0 {
                    out.send(header, &vec![i as f32; n]).unwrap();
                } else {
                    // Written in place: the subscriber verifies the checksum
                    // folded in item by item.
                    let mut w = out.writer(0, n).unwrap();
                    while w.push(i as f32) {}
                    assert_eq!(w.written(), n);
                    out.send_written(w, header).unwrap();
                }
            }
            // A batch sent half written is refused, and nothing is published.
            if batches > 0 {
                let mut w = out.writer(0, 4).unwrap();
                w.push(1.0);
                assert!(out.send_written(w, ScanHeader::default()).is_err());
            }
            out.close().unwrap();
            node.finish().unwrap()
        }));
    }
    for s in senders {
        let stats = s.join().unwrap();
        assert_eq!(stats.outputs["scans"].batches, batches);
    }
    let seen = receiver.join().unwrap();
    for (_, v) in seen {
        assert_eq!(v, (0..batches).collect::<Vec<_>>(), "every batch, in order");
    }
}

fn node_from(c: NodeConfig) -> Node {
    Node::from_config(c).unwrap()
}

#[test]
fn in_process_stream_is_lossless_and_ordered() {
    let (pubs, sub) = configs(Transport::InProcess, 3);
    run_stream(pubs, sub, Some(Arc::new(bus::local::Hub::new())), 2000);
}

#[test]
fn shared_memory_stream_is_lossless_and_ordered() {
    let prefix = bus::ipc::run_prefix(std::process::id(), "streamtest");
    let (pubs, sub) = configs(
        Transport::Ipc {
            prefix: prefix.clone(),
        },
        2,
    );
    let mut services = bus::ipc::RunServices::new(&prefix).unwrap();
    services.create_edge::<Scans>("src/scans").unwrap();
    services.create_wake("dst").unwrap();
    services.create_wake("src.0").unwrap();
    services.create_wake("src.1").unwrap();
    run_stream(pubs, sub, None, 3000);
    // The run's shared memory is its user's only, whatever the umask.
    use std::os::unix::fs::PermissionsExt;
    let files: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .collect();
    assert!(!files.is_empty(), "the services live in /dev/shm");
    for f in &files {
        let mode = f.metadata().unwrap().permissions().mode() & 0o777;
        assert_eq!(
            mode & 0o077,
            0,
            "{:?} is open to others ({mode:o})",
            f.path()
        );
    }
    drop(services);
    bus::ipc::remove_run_files(&prefix);
    let left: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .collect();
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
}

/// Two nodes that feed each other, each sending before it ever receives:
/// each one's handshake waits for the other's acknowledgement, which the
/// other gives only while it takes in its inputs. The node does that by
/// itself while an output waits, so neither stage has to.
fn run_crossed(transport: Transport, hub: Option<Arc<bus::local::Hub>>) {
    let config = |me: &str, other: &str| {
        let mut c = NodeConfig::new(me, 0, 1, transport.clone());
        c.connect_timeout = std::time::Duration::from_secs(20);
        c.outputs.insert(
            "out".into(),
            OutputSpec {
                services: vec![format!("{me}/out")],
                wake: vec![other.into()],
                subscribers: 1,
                live: false,
            },
        );
        c.inputs.insert(
            "in".into(),
            InputSpec {
                service: format!("{other}/out"),
                publishers: 1,
                live: false,
            },
        );
        c
    };
    let nodes = [config("a", "b"), config("b", "a")];
    let threads: Vec<_> = nodes
        .into_iter()
        .map(|c| {
            let hub = hub.clone();
            std::thread::spawn(move || {
                let node = match &hub {
                    Some(h) => Node::in_process(c, h.clone()).unwrap(),
                    None => Node::from_config(c).unwrap(),
                };
                let mut input = node.input::<Scans>("in").unwrap();
                let mut out = node.output::<Scans>("out").unwrap();
                // Fewer than a subscriber buffers: this is about greetings, not backpressure.
                for i in 0..8u64 {
                    let header = ScanHeader {
                        scan_index: i,
                        ..Default::default()
                    };
                    out.send(header, &[i as f32; 8]).unwrap();
                }
                out.close().unwrap();
                let mut got = Vec::new();
                loop {
                    match input.recv().unwrap() {
                        Event::Input(b) => got.push(b.header().scan_index),
                        Event::InputClosed => break,
                        Event::Stop => panic!("unexpected stop"),
                    }
                }
                got
            })
        })
        .collect();
    for t in threads {
        assert_eq!(t.join().unwrap(), (0..8).collect::<Vec<_>>());
    }
}

#[test]
fn nodes_that_feed_each_other_greet_without_deadlock() {
    run_crossed(Transport::InProcess, Some(Arc::new(bus::local::Hub::new())));
    let prefix = bus::ipc::run_prefix(std::process::id(), "crossedtest");
    let mut services = bus::ipc::RunServices::new(&prefix).unwrap();
    for n in ["a", "b"] {
        services.create_edge::<Scans>(&format!("{n}/out")).unwrap();
        services.create_wake(n).unwrap();
    }
    run_crossed(
        Transport::Ipc {
            prefix: prefix.clone(),
        },
        None,
    );
    drop(services);
    bus::ipc::remove_run_files(&prefix);
}

/// A thread that waits on something outside the bus wakes the node through
/// its handle: the node's wait ends then, not at its timeout.
fn woken_from_another_thread(node: Node) {
    let handle = node.wake_handle();
    let (opened, is_open) = std::sync::mpsc::channel();
    let (go, wake_now) = std::sync::mpsc::channel::<()>();
    let waker = std::thread::spawn(move || {
        let waker = handle.open().unwrap();
        opened.send(()).unwrap();
        wake_now.recv().unwrap();
        waker.wake().unwrap();
    });
    is_open.recv().unwrap();
    go.send(()).unwrap();
    let t = std::time::Instant::now();
    // A timeout no test run reaches: only the wake-up ends this wait.
    node.wait(std::time::Duration::from_secs(120)).unwrap();
    assert!(
        t.elapsed() < std::time::Duration::from_secs(60),
        "the wait ran to its timeout"
    );
    waker.join().unwrap();
}

#[test]
fn another_thread_wakes_an_in_process_node() {
    let hub = Arc::new(bus::local::Hub::new());
    let c = NodeConfig::new("dst", 0, 1, Transport::InProcess);
    woken_from_another_thread(Node::in_process(c, hub).unwrap());
}

#[test]
fn another_thread_wakes_a_shared_memory_node() {
    let prefix = bus::ipc::run_prefix(std::process::id(), "waketest");
    let mut services = bus::ipc::RunServices::new(&prefix).unwrap();
    services.create_wake("dst").unwrap();
    let c = NodeConfig::new("dst", 0, 1, Transport::Ipc { prefix });
    woken_from_another_thread(Node::from_config(c).unwrap());
}

/// A live view's feed (`live` edges): its publisher never waits for a
/// consumer, one that is absent or full misses frames, and one that opens
/// late gets what comes after. What it missed is counted as skipped, never
/// as lost, and everything it got arrived whole and in order.
fn run_live(transport: Transport, hub: Option<Arc<bus::local::Hub>>) {
    let make = |c: NodeConfig| match &hub {
        Some(h) => Node::in_process(c, h.clone()).unwrap(),
        None => Node::from_config(c).unwrap(),
    };
    let mut src = NodeConfig::new("src", 0, 1, transport.clone());
    // A lossless output would fail its handshake within these limits, with
    // nobody subscribed, or block on a full subscriber.
    src.connect_timeout = std::time::Duration::from_millis(100);
    src.backpressure_timeout = std::time::Duration::from_millis(100);
    src.outputs.insert(
        "live".into(),
        OutputSpec {
            services: vec!["src/live".into()],
            wake: vec!["dst".into()],
            subscribers: 1,
            live: true,
        },
    );
    let mut dst = NodeConfig::new("dst", 0, 1, transport);
    dst.inputs.insert(
        "live".into(),
        InputSpec {
            service: "src/live".into(),
            publishers: 1,
            live: true,
        },
    );
    let producer = make(src);
    let mut out = producer.output::<Scans>("live").unwrap();
    let mut sent = 0u64;
    let mut send = |out: &mut bus::Output<Scans>, n: u64| {
        for _ in 0..n {
            let header = ScanHeader {
                scan_index: sent,
                ..Default::default()
            };
            out.send(header, &[sent as f32; 3]).unwrap();
            sent += 1;
        }
    };
    // Nobody watches yet: frames go nowhere (in process, the channel keeps
    // what fits).
    send(&mut out, 3 * bus::ipc::SUBSCRIBER_BUFFER as u64);
    // A viewer opens late, and falls behind: more than it buffers comes
    // before it reads.
    let consumer = make(dst);
    let mut input = consumer.input::<Scans>("live").unwrap();
    send(&mut out, 3 * bus::ipc::SUBSCRIBER_BUFFER as u64);
    let mut seen = Vec::new();
    let drain = |input: &mut bus::Input<Scans>, seen: &mut Vec<u64>| loop {
        match input.try_recv().unwrap() {
            Some(Event::Input(b)) => {
                let i = b.header().scan_index;
                assert!(b.items().iter().all(|&r| r == i as f32));
                seen.push(i);
            }
            Some(Event::InputClosed) => return true,
            Some(Event::Stop) => panic!("unexpected stop"),
            None => return false,
        }
    };
    assert!(!drain(&mut input, &mut seen));
    assert!(!seen.is_empty(), "the late viewer got frames");
    // Now it keeps up: every frame from here arrives, then the end.
    let kept_up = seen.len();
    send(&mut out, 5);
    out.close().unwrap();
    assert!(drain(&mut input, &mut seen), "the end arrived");
    assert_eq!(
        &seen[seen.len() - 5..],
        &[sent - 5, sent - 4, sent - 3, sent - 2, sent - 1]
    );
    assert!(seen.windows(2).all(|w| w[0] < w[1]), "in order: {seen:?}");
    assert!(kept_up + 5 == seen.len());
    let got = consumer.finish().unwrap();
    let port = &got.inputs["live"];
    assert_eq!(port.dropped, 0, "a live input loses nothing");
    assert_eq!(got.dropped(), 0);
    assert!(
        port.skipped > 0,
        "it missed frames while away and while full"
    );
    assert_eq!(
        port.skipped + seen.len() as u64,
        sent,
        "every frame seen or counted"
    );
    assert_eq!(producer.finish().unwrap().outputs["live"].batches, sent);
}

#[test]
fn a_live_feed_never_waits_and_counts_what_a_viewer_missed() {
    run_live(Transport::InProcess, Some(Arc::new(bus::local::Hub::new())));
    let prefix = bus::ipc::run_prefix(std::process::id(), "livetest");
    let mut services = bus::ipc::RunServices::new(&prefix).unwrap();
    services.create_edge::<Scans>("src/live").unwrap();
    services.create_wake("dst").unwrap();
    services.create_wake("src").unwrap();
    run_live(
        Transport::Ipc {
            prefix: prefix.clone(),
        },
        None,
    );
    drop(services);
    bus::ipc::remove_run_files(&prefix);
}
