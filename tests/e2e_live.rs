//! End-to-end tests of the live view (`lintel run --foxglove`), with real
//! processes: a WebSocket client speaks the Foxglove protocol to the label
//! aggregator's server while the run goes on, and the outputs of the same
//! run (`labels.mcap`'s scans beside its labels) pass the outside checker.
//!
//! The service binaries must be built next to `lintel`
//! (`cargo build --release --workspace`).

mod common;
use common::report as text;

use std::collections::BTreeMap;
use std::io::ErrorKind;
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use foxglove::schemas::SceneUpdate;
use foxglove::Decode;
use geometry::Label;
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lintel-live-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A port nobody listens on now.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `lintel run ARGS` to its end in a thread (never longer than three
/// minutes: then it is stopped and the test fails).
fn start_run(args: Vec<String>) -> std::thread::JoinHandle<Output> {
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_lintel"));
    assert!(
        exe.parent().unwrap().join("label-aggregator").is_file(),
        "service binaries missing: run `cargo build --release --workspace` before the tests"
    );
    std::thread::spawn(move || {
        common::output_within(
            Command::new(exe).current_dir(root()).args(&args),
            Duration::from_secs(180),
            Duration::from_secs(8),
        )
    })
}

/// `lintel run --foxglove` on a free port with `replay` flags, writing under
/// a fresh `tmp(name)`, once its live view listens: the run's output
/// directory, the port and the running run.
fn start_live_run(name: &str, replay: &[&str]) -> (PathBuf, u16, std::thread::JoinHandle<Output>) {
    let out = tmp(name);
    let port = free_port();
    let mut args: Vec<String> = vec![
        "run".into(),
        "--foxglove".into(),
        format!("127.0.0.1:{port}"),
    ];
    args.extend(replay.iter().map(|a| a.to_string()));
    args.extend([
        "--quiet".into(),
        "--out".into(),
        out.to_string_lossy().into_owned(),
    ]);
    let run = start_run(args);
    assert!(
        wait_for_port(port, &run, Duration::from_secs(60)),
        "the live view never listened on {port}: {}",
        text(&run.join().unwrap())
    );
    (out, port, run)
}

/// Wait until something listens on `port` (the aggregator's server is up),
/// polling, at most `limit`; false when the run ended first or time ran out.
fn wait_for_port(port: u16, run: &std::thread::JoinHandle<Output>, limit: Duration) -> bool {
    let start = Instant::now();
    while start.elapsed() < limit && !run.is_finished() {
        if TcpStream::connect_timeout(&([127, 0, 0, 1], port).into(), Duration::from_millis(200))
            .is_ok()
        {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

/// A WebSocket handshake offering `subprotocols`; the socket reads with a
/// short timeout so a test loop can watch its deadline.
fn connect(
    port: u16,
    subprotocols: &str,
) -> Result<
    (
        WebSocket<TcpStream>,
        tungstenite::handshake::client::Response,
    ),
    String,
> {
    let stream = TcpStream::connect(("127.0.0.1", port)).map_err(|e| e.to_string())?;
    stream
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let mut req = format!("ws://127.0.0.1:{port}/")
        .into_client_request()
        .unwrap();
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", subprotocols.parse().unwrap());
    tungstenite::client(req, stream).map_err(|e| match e {
        tungstenite::HandshakeError::Failure(tungstenite::Error::Http(r)) => {
            format!("HTTP {}", r.status().as_u16())
        }
        other => other.to_string(),
    })
}

/// The next message, or None on a read timeout; Err when the connection ended.
fn next(ws: &mut WebSocket<TcpStream>) -> Result<Option<Message>, tungstenite::Error> {
    match ws.read() {
        Ok(m) => Ok(Some(m)),
        Err(tungstenite::Error::Io(e))
            if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) =>
        {
            Ok(None)
        }
        Err(e) => Err(e),
    }
}

/// Reads until the server has advertised every topic of `topics`; their
/// channel ids.
fn advertised(
    ws: &mut WebSocket<TcpStream>,
    topics: &[&str],
    limit: Duration,
) -> BTreeMap<String, (u64, String)> {
    let start = Instant::now();
    let mut channels = BTreeMap::new();
    while !topics.iter().all(|t| channels.contains_key(*t)) {
        assert!(
            start.elapsed() < limit,
            "the server advertised only {:?} in {limit:?}",
            channels.keys().collect::<Vec<_>>()
        );
        let m = next(ws).expect("the connection stays open");
        if let Some(Message::Text(t)) = m {
            let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap();
            if v["op"] == "advertise" {
                for c in v["channels"].as_array().unwrap() {
                    channels.insert(
                        c["topic"].as_str().unwrap().to_string(),
                        (
                            c["id"].as_u64().unwrap(),
                            c["schemaName"].as_str().unwrap_or("").to_string(),
                        ),
                    );
                }
            }
        }
    }
    channels
}

fn subscribe(ws: &mut WebSocket<TcpStream>, subscriptions: &[(u32, u64)]) {
    let subs: Vec<serde_json::Value> = subscriptions
        .iter()
        .map(|(id, channel)| serde_json::json!({"id": id, "channelId": channel}))
        .collect();
    let msg = serde_json::json!({"op": "subscribe", "subscriptions": subs});
    ws.send(Message::Text(msg.to_string().into())).unwrap();
}

/// A binary `messageData` frame: subscription id and payload.
fn message_data(bytes: &[u8]) -> Option<(u32, &[u8])> {
    if bytes.len() < 13 || bytes[0] != 1 {
        return None;
    }
    let sub = u32::from_le_bytes(bytes[1..5].try_into().unwrap());
    Some((sub, &bytes[13..]))
}

/// Every `messageData` frame (subscription id, payload) until the run ends
/// and the server closes the connection, within 170 s of `start`.
fn each_message_until_closed(
    ws: &mut WebSocket<TcpStream>,
    start: Instant,
    mut on: impl FnMut(u32, &[u8]),
) {
    loop {
        assert!(
            start.elapsed() < Duration::from_secs(170),
            "the live view never closed"
        );
        let m = match next(ws) {
            Ok(Some(m)) => m,
            Ok(None) => continue,
            Err(_) => return, // the run ended: the server closed
        };
        let Message::Binary(bytes) = m else { continue };
        if let Some((sub, payload)) = message_data(&bytes) {
            on(sub, payload);
        }
    }
}

fn latest(out: &Path) -> PathBuf {
    std::fs::canonicalize(out.join("latest")).expect("a run directory")
}

/// The label whose colour a line has.
fn label_of(color: &foxglove::schemas::Color) -> Option<Label> {
    Label::ALL
        .into_iter()
        .find(|l| &label_aggregator::live::label_color(*l) == color)
}

#[test]
fn a_foxglove_client_receives_labels_while_the_run_goes_on() {
    // 100 s of the office replayed at 10× real time: the run lasts long
    // enough to watch.
    let (out, port, run) =
        start_live_run("labels", &["--rate", "10", "--playback-duration", "100"]);

    // The issue names the Foxglove WebSocket protocol's subprotocol,
    // `foxglove.websocket.v1`; the SDK's server (0.30) negotiates only its
    // own names for the same protocol, `foxglove.sdk.v1` and
    // `foxglove.sdk.v1.1`, and refuses a client offering the old name alone.
    let refused = connect(port, "foxglove.websocket.v1").map(|_| ());
    assert_eq!(refused, Err("HTTP 400".to_string()));
    // A client offering both gets the SDK's v1.
    let (mut ws, response) = connect(port, "foxglove.websocket.v1, foxglove.sdk.v1").unwrap();
    assert_eq!(
        response.headers()["sec-websocket-protocol"],
        "foxglove.sdk.v1"
    );

    let channels = advertised(
        &mut ws,
        &["/labels", "/segments", "/scan", "/tf", "/pose"],
        Duration::from_secs(10),
    );
    assert_eq!(channels["/labels"].1, "foxglove.SceneUpdate");
    assert_eq!(channels["/scan"].1, "foxglove.LaserScan");
    assert_eq!(channels["/tf"].1, "foxglove.FrameTransform");
    subscribe(
        &mut ws,
        &[(1, channels["/labels"].0), (2, channels["/scan"].0)],
    );

    // Every partition's latest entity, until the server closes at the end.
    let mut partitions: BTreeMap<String, foxglove::schemas::SceneEntity> = BTreeMap::new();
    let mut first_labelled_while_running = None;
    let mut scans = 0;
    let start = Instant::now();
    each_message_until_closed(&mut ws, start, |sub, payload| match sub {
        1 => {
            let update = SceneUpdate::decode(payload).expect("a SceneUpdate");
            for e in update.entities {
                let labelled = e
                    .lines
                    .iter()
                    .any(|l| !l.points.is_empty() && l.color.as_ref().and_then(label_of).is_some());
                if labelled && first_labelled_while_running.is_none() {
                    first_labelled_while_running = Some(!run.is_finished());
                }
                partitions.insert(e.id.clone(), e);
            }
        }
        2 => {
            let scan = foxglove::schemas::LaserScan::decode(payload).expect("a LaserScan");
            assert_eq!(scan.frame_id, "laser");
            assert!(!scan.ranges.is_empty());
            scans += 1;
        }
        _ => {}
    });
    let o = run.join().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        first_labelled_while_running,
        Some(true),
        "a labelled SceneUpdate arrived while the run went on"
    );
    assert!(scans > 0, "scans were served live");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("live view:") && stderr.contains("frames dropped"),
        "{stderr}"
    );

    // The live labels are the run's: segments of labels.json, with their
    // label's colour, at their endpoints.
    let labels: serde_json::Value =
        serde_json::from_slice(&std::fs::read(latest(&out).join("labels.json")).unwrap()).unwrap();
    let mut live = std::collections::HashSet::new();
    for e in partitions.values() {
        for l in &e.lines {
            let Some(label) = l.color.as_ref().and_then(label_of) else {
                continue;
            };
            for p in l.points.chunks(2) {
                if let [a, b] = p {
                    live.insert((
                        label.as_str(),
                        a.x.to_bits(),
                        a.y.to_bits(),
                        b.x.to_bits(),
                        b.y.to_bits(),
                    ));
                }
            }
        }
    }
    let segments = labels["segments"].as_array().unwrap();
    let shown = segments
        .iter()
        .filter(|s| {
            let f = |k: &str| s[k].as_f64().unwrap().to_bits();
            live.contains(&(
                s["label"].as_str().unwrap(),
                f("x1"),
                f("y1"),
                f("x2"),
                f("y2"),
            ))
        })
        .count();
    assert!(
        shown * 2 > segments.len(),
        "only {shown} of the {} labelled segments were shown live with their label's colour",
        segments.len()
    );
}

#[test]
fn a_client_that_never_reads_does_not_hold_up_the_run() {
    // As fast as possible: the server has more than a stalled client takes.
    let (_out, port, run) = start_live_run("slow", &["--rate", "0"]);
    let (mut ws, _) = connect(port, "foxglove.sdk.v1").unwrap();
    let channels = advertised(
        &mut ws,
        &["/labels", "/segments", "/scan", "/tf", "/pose"],
        Duration::from_secs(10),
    );
    let subs: Vec<(u32, u64)> = channels
        .values()
        .enumerate()
        .map(|(i, (id, _))| (i as u32 + 1, *id))
        .collect();
    subscribe(&mut ws, &subs);
    // Then never read again: the run must end all the same.
    let o = run.join().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("live view:"), "{stderr}");
    drop(ws);
}

/// A viewer that subscribes to `/segments` once the map is well under way
/// still gets the whole map: the segmenter sends what it has again when its
/// live feed gains a subscriber (the aggregator opens it only then), and the
/// view keeps it for clients that come later still.
#[test]
fn a_viewer_that_subscribes_late_gets_the_segments_so_far() {
    let (out, port, run) = start_live_run("late", &["--rate", "10", "--playback-duration", "60"]);
    // A first client watches the scans until 40 s of the recording have
    // been replayed: by then segments have settled (after 100 scans, 25 s,
    // unchanged), and the segmenter is still at work.
    let (mut first, _) = connect(port, "foxglove.sdk.v1").unwrap();
    let channels = advertised(&mut first, &["/scan", "/segments"], Duration::from_secs(10));
    subscribe(&mut first, &[(1, channels["/scan"].0)]);
    let start = Instant::now();
    let mut first_stamp = None;
    loop {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the scans stopped"
        );
        let m = match next(&mut first) {
            Ok(m) => m,
            Err(e) => panic!("the run ended before 40 s were replayed: {e}"),
        };
        let Some(Message::Binary(b)) = m else {
            continue;
        };
        let Some((1, payload)) = message_data(&b) else {
            continue;
        };
        let scan = foxglove::schemas::LaserScan::decode(payload).expect("a LaserScan");
        let t = scan
            .timestamp
            .map(|t| f64::from(t.sec()) + f64::from(t.nsec()) * 1e-9)
            .unwrap_or(0.0);
        if t - *first_stamp.get_or_insert(t) >= 40.0 {
            break;
        }
    }
    // Then a second client subscribes to the segments alone.
    let (mut late, _) = connect(port, "foxglove.sdk.v1").unwrap();
    let channels = advertised(&mut late, &["/segments"], Duration::from_secs(10));
    subscribe(&mut late, &[(1, channels["/segments"].0)]);
    let mut shown = std::collections::HashSet::new();
    each_message_until_closed(&mut late, start, |sub, payload| {
        if sub != 1 {
            return;
        }
        let update = SceneUpdate::decode(payload).expect("a SceneUpdate");
        for d in update.deletions {
            shown.remove(&d.id);
        }
        for e in update.entities {
            shown.insert(e.id);
        }
    });
    drop(first);
    let o = run.join().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let labels: serde_json::Value =
        serde_json::from_slice(&std::fs::read(latest(&out).join("labels.json")).unwrap()).unwrap();
    let mapped = labels["segments"].as_array().unwrap().len();
    assert!(
        shown.len() * 10 >= mapped * 9,
        "the late viewer was shown {} segments of the map's {mapped}",
        shown.len()
    );
}

/// With nobody connected the live view costs the pipeline nothing: the
/// aggregator never opens the live feeds (their producers never wait for
/// it), nothing counts as lost, and the labels are those of a run without it.
#[test]
fn with_nobody_watching_the_live_feeds_are_never_opened() {
    let run = |name: &str, live: bool| {
        let out = tmp(name);
        let mut args: Vec<String> =
            vec!["run".into(), "--rate".into(), "0".into(), "--quiet".into()];
        if live {
            args.extend(["--foxglove".into(), "127.0.0.1:0".into()]);
        }
        args.extend(["--out".into(), out.to_string_lossy().into_owned()]);
        let o = start_run(args).join().unwrap();
        assert!(o.status.success(), "{}", text(&o));
        latest(&out)
    };
    let (watched, plain) = (run("nobody", true), run("plain", false));
    let stats: serde_json::Value = serde_json::from_slice(
        &std::fs::read(watched.join("label-aggregator.stats.json")).unwrap(),
    )
    .unwrap();
    let inputs: Vec<&str> = stats["inputs"]
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    assert_eq!(
        inputs,
        ["labels", "plans"],
        "only the pipeline's inputs were opened"
    );
    // The feed was there, and went to nobody.
    let reader: serde_json::Value =
        serde_json::from_slice(&std::fs::read(watched.join("scan-reader.stats.json")).unwrap())
            .unwrap();
    assert!(reader["outputs"]["live_scans"]["batches"].as_u64().unwrap() > 0);
    assert_eq!(stats["counters"]["live_frames"].as_u64(), Some(0));
    assert_eq!(
        std::fs::read(watched.join("labels.json")).unwrap(),
        std::fs::read(plain.join("labels.json")).unwrap(),
        "the same labels with the live view on"
    );
}

/// `labels.mcap` of a replayed run carries the scans and their poses beside
/// the labels, and an outside decoder (ROS 2 CDR and JSON only) reads
/// every message of it. Needs Python with `mcap`, `mcap-ros2-support` and
/// `numpy` (`LINTEL_PYTHON`, as CI sets it); skipped with a note without.
#[test]
fn labels_mcap_has_the_scans_and_passes_the_outside_checker() {
    let out = tmp("mcap");
    let o = common::output_within(
        Command::new(env!("CARGO_BIN_EXE_lintel"))
            .current_dir(root())
            .args(["run", "--quiet", "--out"])
            .arg(&out),
        Duration::from_secs(180),
        Duration::from_secs(8),
    );
    assert!(o.status.success(), "{}", text(&o));
    let file = latest(&out).join("labels.mcap");
    let summary = recordings::mcap_io::read_summary(&file).unwrap();
    let office = recordings::mcap_io::read_summary(&root().join("recordings/office.mcap")).unwrap();
    let count = |s: &recordings::McapSummary, t: &str| s.channel(t).map(|c| c.message_count);
    assert_eq!(count(&summary, "/labels"), Some(1));
    assert_eq!(count(&summary, "/scan"), count(&office, "/scan"));
    assert_eq!(
        count(&summary, "/tf"),
        count(&office, "/scan"),
        "a pose per scan"
    );
    let scene = recordings::mcap_io::read_json_channel(&file, "/labels")
        .unwrap()
        .unwrap();
    let schema = label_aggregator::foxglove_schema::json_schema::<SceneUpdate>().unwrap();
    let misfits = label_aggregator::foxglove_schema::misfits(&scene, &schema);
    assert!(misfits.is_empty(), "{misfits:?}");

    let py = std::env::var("LINTEL_PYTHON").unwrap_or_else(|_| "python3".into());
    let probe = Command::new(&py)
        .args(["-c", "import mcap, mcap_ros2, numpy"])
        .output();
    if !probe.is_ok_and(|p| p.status.success()) {
        eprintln!("skipped check_mcap.py: `{py}` lacks mcap, mcap-ros2-support or numpy (set LINTEL_PYTHON)");
        return;
    }
    let script = root().join("../shared/tools/check_mcap.py");
    let scans = count(&office, "/scan").unwrap().to_string();
    let checked = Command::new(&py)
        .arg(&script)
        .arg(&file)
        .args(["--expect-scans", &scans])
        .output()
        .unwrap();
    assert!(
        checked.status.success(),
        "check_mcap.py failed on {}:\n{}\n{}",
        file.display(),
        String::from_utf8_lossy(&checked.stdout),
        String::from_utf8_lossy(&checked.stderr)
    );
}
