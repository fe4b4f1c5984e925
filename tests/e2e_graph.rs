//! End-to-end tests of the process graph with real processes: every batch
//! that goes in arrives, outputs do not depend on workers or transport, a
//! killed worker is replaced without changing the result, an interrupted or
//! killed launcher leaves no process and no shared memory behind.
//!
//! The service binaries must be built next to `lintel`
//! (`cargo build --release --workspace`, as the README's test command does).

mod common;
use common::text;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn lintel() -> Command {
    common::require_service_binaries();
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_lintel"));
    let mut c = Command::new(exe);
    c.current_dir(root());
    c
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lintel-e2e-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Run lintel to the end, but never hang a test run: a run that takes more
/// than two minutes is killed and the test fails.
fn run(args: &[&str]) -> Output {
    common::output_within(
        lintel().args(args),
        Duration::from_secs(120),
        Duration::from_secs(8),
    )
}

fn stats(run_dir: &Path, node: &str) -> serde_json::Value {
    let p = run_dir.join(format!("{node}.stats.json"));
    serde_json::from_slice(&std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .unwrap()
}

fn latest(out: &Path) -> PathBuf {
    std::fs::canonicalize(out.join("latest")).expect("a run directory")
}

fn shm_files_of(pid: u32) -> Vec<String> {
    let prefix = format!("lintel_{pid}_");
    let mut found = Vec::new();
    let root = bus::ipc::root_dir();
    let dirs = [
        "/dev/shm".to_string(),
        format!("{root}services"),
        format!("{root}nodes"),
    ];
    for dir in &dirs {
        if let Ok(entries) = std::fs::read_dir(dir) {
            for e in entries.flatten() {
                let n = e.file_name().to_string_lossy().to_string();
                if n.starts_with(&prefix) {
                    found.push(format!("{dir}/{n}"));
                }
            }
        }
    }
    found
}

/// Processes whose parent is `pid`.
fn children_of(pid: u32) -> Vec<(u32, String)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) else {
            continue;
        };
        // pid (comm) state ppid ...
        let Some(close) = stat.rfind(')') else {
            continue;
        };
        let comm = stat[stat.find('(').unwrap() + 1..close].to_string();
        let ppid: u32 = stat[close + 2..]
            .split_whitespace()
            .nth(1)
            .and_then(|v| v.parse().ok())
            .unwrap_or(0);
        if ppid == pid {
            out.push((p, comm));
        }
    }
    out
}

fn alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
        && !std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .map(|s| s.contains(") Z "))
            .unwrap_or(true)
}

fn wait_exit(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        assert!(
            start.elapsed() < limit,
            "lintel did not exit within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn every_scan_reaches_the_segmenter_and_every_edge_balances() {
    let out = tmp("recording");
    let o = run(&[
        "run",
        "-q",
        "--recording",
        "recordings/corridor.mcap",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let dir = latest(&out);
    let summary =
        recordings::mcap_io::read_summary(&root().join("recordings/corridor.mcap")).unwrap();
    let scans = summary.channel("/scan").unwrap().message_count;
    let reader = stats(&dir, "scan-reader");
    let seg = stats(&dir, "segmenter");
    assert_eq!(
        reader["outputs"]["scans"]["batches"], scans,
        "the reader sent every scan"
    );
    assert_eq!(
        seg["inputs"]["scans"]["batches"], scans,
        "the segmenter received every scan"
    );
    assert_eq!(
        reader["outputs"]["scans"]["checksum"], seg["inputs"]["scans"]["checksum"],
        "unchanged (checksums)"
    );
    let t = text(&o);
    assert!(!t.contains("MISMATCH"), "{t}");
    let labels: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("labels.json")).unwrap()).unwrap();
    assert!(
        labels["segments"].as_array().unwrap().len() > 20,
        "a labelled map came out"
    );
    // Every segment the segmenter made from scans says which side its laser
    // saw, through the feature builder, the workers and the aggregator.
    assert!(
        labels["segments"]
            .as_array()
            .unwrap()
            .iter()
            .all(|s| s["seen_from_left"] == true),
        "every segment carries its seen side"
    );
    for f in [
        "map.png",
        "map.svg",
        "labels.csv",
        "labels.mcap",
        "summary.json",
    ] {
        assert!(dir.join(f).is_file(), "{f} written");
    }
    assert!(
        shm_files_of(o_pid_of(&dir)).is_empty(),
        "no shared memory left behind"
    );
}

/// The launcher's pid is in the run id (`date-time-pid`).
fn o_pid_of(run_dir: &Path) -> u32 {
    run_dir
        .file_name()
        .unwrap()
        .to_string_lossy()
        .rsplit('-')
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

#[test]
fn labels_do_not_depend_on_transport_or_workers() {
    let map = "../shared/datasets/radish-rm/l.map";
    assert!(root().join(map).is_file(), "real data missing: {map}");
    let mut outputs = Vec::new();
    for (name, extra) in [
        ("ipc2", vec!["--workers", "2"]),
        ("ipc1", vec!["--workers", "1"]),
        ("inproc3", vec!["--workers", "3", "--in-process"]),
    ] {
        let out = tmp(name);
        let mut args = vec![
            "run",
            "-q",
            "--segments",
            map,
            "--scale",
            "10",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend(extra);
        let o = run(&args);
        assert!(o.status.success(), "{name}: {}", text(&o));
        outputs.push((
            name,
            std::fs::read(latest(&out).join("labels.json")).unwrap(),
        ));
    }
    for (name, bytes) in &outputs[1..] {
        assert!(
            bytes == &outputs[0].1,
            "labels.json of {name} differs from {}",
            outputs[0].0
        );
    }
}

/// A map's axes are wherever its SLAM started: the same building, drive and
/// ranges written in a frame turned by 90° and by 137° (`lintel simulate
/// --rotate`) get the same segments, turned, and the same labels, from the
/// segmenter through the partitions to the aggregator.
#[test]
fn the_same_building_in_another_frame_gets_the_same_labels() {
    let work = tmp("frames");
    let mut runs = Vec::new();
    for degrees in ["0", "90", "137"] {
        let rec = work.join(format!("office-{degrees}.mcap"));
        let o = run(&[
            "simulate",
            "--out",
            rec.to_str().unwrap(),
            "--layout",
            "office",
            "--seed",
            "1",
            "--speed",
            "0.8",
            "--scan-rate",
            "4",
            "--rotate",
            degrees,
        ]);
        assert!(
            o.status.success(),
            "simulate --rotate {degrees}: {}",
            text(&o)
        );
        let out = work.join(format!("out-{degrees}"));
        let o = run(&[
            "run",
            "-q",
            "--recording",
            rec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "run at {degrees}°: {}", text(&o));
        let doc: serde_json::Value =
            serde_json::from_slice(&std::fs::read(latest(&out).join("labels.json")).unwrap())
                .unwrap();
        runs.push((
            degrees.parse::<f64>().unwrap(),
            doc["segments"].as_array().unwrap().clone(),
        ));
    }
    let (_, reference) = &runs[0];
    assert!(reference.len() > 100, "{} segments", reference.len());
    for (degrees, segs) in &runs[1..] {
        assert_eq!(
            segs.len(),
            reference.len(),
            "{degrees}°: number of segments"
        );
        let (sin, cos) = degrees.to_radians().sin_cos();
        for (a, b) in reference.iter().zip(segs) {
            assert_eq!(a["id"], b["id"], "{degrees}°: segment order");
            assert_eq!(
                a["label"], b["label"],
                "{degrees}°: the label of segment {}",
                a["id"]
            );
            let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap();
            for (x, y) in [("x1", "y1"), ("x2", "y2")] {
                let (ax, ay) = (f(a, x), f(a, y));
                let (tx, ty) = (cos * ax - sin * ay, sin * ax + cos * ay);
                assert!(
                    (tx - f(b, x)).abs() < 1e-6 && (ty - f(b, y)).abs() < 1e-6,
                    "{degrees}°: segment {} is not the reference turned",
                    a["id"]
                );
            }
        }
    }
}

/// The map worker's arguments in the shipped manifests.
const WORKER_ARGS: &str = "args = [\"--model\", \"models/default.cralc\"]";

/// `text` with the map worker's arguments replaced (they must be there: a
/// manifest that changed them would otherwise run the test unchanged).
fn with_worker_args(text: &str, delay_ms: u32) -> String {
    assert!(
        text.contains(WORKER_ARGS),
        "the manifest's map worker args changed"
    );
    text.replace(
        WORKER_ARGS,
        &format!(
            "args = [\"--model\", \"{}\", \"--delay-ms\", \"{delay_ms}\"]",
            root().join("launch/models/default.cralc").display()
        ),
    )
}

fn slow_manifest(dir: &Path, delay_ms: u32) -> PathBuf {
    let text = std::fs::read_to_string(root().join("launch/segments.toml")).unwrap();
    let text = with_worker_args(&text, delay_ms);
    let text = text.replace("[graph]", "[graph]\n").replace(
        "inputs = { features = \"feature-builder/features\" }",
        "inputs = { features = \"feature-builder/features\" }\nargs = [\"--max-segments\", \"40\"]",
    );
    let p = dir.join("slow.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// A map worker of the run under `launcher` (writing under `out`), once
/// both of the two are up and have had 0.7 s of partitions (300 ms each).
fn a_worker_at_work(launcher: u32, out: &Path) -> u32 {
    let start = Instant::now();
    loop {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no map worker appeared"
        );
        let workers: Vec<u32> = children_of(launcher)
            .into_iter()
            .filter(|(_, c)| c.starts_with("map-worker"))
            .map(|(p, _)| p)
            .collect();
        if workers.len() == 2 && out.join("latest").exists() {
            std::thread::sleep(Duration::from_millis(700));
            return workers[0];
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_killed_worker_is_restarted_and_the_labels_are_the_same() {
    let work = tmp("kill-worker");
    let manifest = slow_manifest(&work, 300);
    // The same run twice: once clean, once with a worker killed.
    let run_args = |out: &Path| l_run_args(&manifest, out);
    let clean = work.join("clean");
    let o = run_strings(&run_args(&clean));
    assert!(o.status.success(), "{}", text(&o));
    let reference = std::fs::read(latest(&clean).join("labels.json")).unwrap();

    let faulty = work.join("faulty");
    let mut child = lintel()
        .args(run_args(&faulty))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let launcher = child.id();
    // Wait until a worker has answered at least one partition, then kill it.
    let victim = a_worker_at_work(launcher, &faulty);
    unsafe { libc::kill(victim as i32, libc::SIGKILL) };
    let status = wait_exit(&mut child, Duration::from_secs(120));
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "run with a killed worker failed: {err}");
    assert!(
        err.contains("restarting"),
        "the launcher restarted the worker: {err}"
    );
    let got = std::fs::read(latest(&faulty).join("labels.json")).unwrap();
    assert!(got == reference, "labels differ after a worker was killed");
    assert!(shm_files_of(launcher).is_empty());
}

/// A segment-map manifest whose map workers get `extra` arguments (testing aids).
fn worker_aid_manifest(dir: &Path, name: &str, extra: &[&str]) -> PathBuf {
    let text = std::fs::read_to_string(root().join("launch/segments.toml")).unwrap();
    assert!(
        text.contains(WORKER_ARGS),
        "the manifest's map worker args changed"
    );
    let mut args = vec![
        "--model".to_string(),
        root()
            .join("launch/models/default.cralc")
            .display()
            .to_string(),
    ];
    args.extend(extra.iter().map(|a| a.to_string()));
    let text = text.replace(WORKER_ARGS, &format!("args = {args:?}"));
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// `lintel run` of `l.map` (scale 10) with 2 workers under `manifest`,
/// its runs under `out`.
fn l_run_args(manifest: &Path, out: &Path) -> Vec<String> {
    common::l_map_run_args(manifest, out, 2)
}

fn run_strings(args: &[String]) -> Output {
    run(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

/// The labels of a fault-free run of `l.map` with 2 workers (under
/// `manifest`, or the shipped segment-map manifest).
fn reference_labels_of_l(work: &Path, manifest: Option<&Path>) -> Vec<u8> {
    let out = work.join("reference");
    let default = root().join("launch/segments.toml");
    let o = run_strings(&l_run_args(manifest.unwrap_or(&default), &out));
    assert!(o.status.success(), "{}", text(&o));
    std::fs::read(latest(&out).join("labels.json")).unwrap()
}

/// Runs `l.map` with 2 workers under `manifest`; the run must succeed within
/// `limit` with the reference labels. Returns its stderr and wall time.
fn run_l_expecting(
    manifest: &Path,
    out: &Path,
    reference: &[u8],
    limit: Duration,
) -> (String, Duration) {
    let t = Instant::now();
    let o = run_strings(&l_run_args(manifest, out));
    let wall = t.elapsed();
    let err = text(&o);
    assert!(o.status.success(), "the run failed: {err}");
    assert!(
        wall < limit,
        "the run took {wall:?} (limit {limit:?}): {err}"
    );
    let got = std::fs::read(latest(out).join("labels.json")).unwrap();
    assert!(
        got == reference,
        "labels differ from the fault-free run: {err}"
    );
    (err, wall)
}

#[test]
fn a_worker_hung_mid_run_loses_its_partitions_and_is_restarted_with_the_same_labels() {
    let work = tmp("hang-worker");
    let manifest = slow_manifest(&work, 300);
    let reference = reference_labels_of_l(&work, Some(&manifest));
    let out = work.join("hung");
    let t = Instant::now();
    let mut child = lintel()
        .args(l_run_args(&manifest, &out))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let launcher = child.id();
    let mut pipe = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut pipe, &mut s);
        s
    });
    // Once both workers are at work (each partition takes 300 ms), stop one.
    let victim = a_worker_at_work(launcher, &out);
    unsafe { libc::kill(victim as i32, libc::SIGSTOP) };
    let status = wait_exit(&mut child, Duration::from_secs(60));
    let wall = t.elapsed();
    let err = reader.join().unwrap();
    assert!(status.success(), "the run with a hung worker failed: {err}");
    assert!(
        err.contains("past their deadline"),
        "its partitions went to the other worker: {err}"
    );
    assert!(
        err.contains("reporting it as stalled"),
        "the hung worker was reported: {err}"
    );
    assert!(
        err.contains("restarting it now"),
        "the launcher restarted it: {err}"
    );
    assert!(!alive(victim), "the hung worker is gone");
    let got = std::fs::read(latest(&out).join("labels.json")).unwrap();
    assert!(got == reference, "labels differ after a worker hung: {err}");
    let p = stats(&latest(&out), "partitioner");
    assert!(
        p["counters"]["deadline_redispatched"].as_u64().unwrap() >= 1,
        "{p}"
    );
    assert_eq!(p["counters"]["stalled_workers"].as_u64(), Some(1), "{p}");
    // Bounded: a few deadlines of a 300 ms partition, not a stall.
    assert!(
        wall < Duration::from_secs(40),
        "the run took {wall:?}: {err}"
    );
    assert!(shm_files_of(launcher).is_empty());
}

/// A run of `l.map` in which one worker stops itself with the testing aid
/// `flag`: it must end with the fault-free labels, well before the 30 s
/// handshake timeout, and say each of `said`.
fn a_worker_that_stops_itself(name: &str, flag: &str, said: &[&str]) {
    let work = tmp(name);
    let reference = reference_labels_of_l(&work, None);
    let marker = work.join("stopped-once");
    let manifest = worker_aid_manifest(
        &work,
        &format!("{name}.toml"),
        &[flag, marker.to_str().unwrap()],
    );
    let (err, _) = run_l_expecting(
        &manifest,
        &work.join("run"),
        &reference,
        Duration::from_secs(28),
    );
    assert!(marker.exists(), "a worker stopped itself");
    for s in said {
        assert!(err.contains(s), "the run says `{s}`: {err}");
    }
}

#[test]
fn a_worker_hung_at_start_does_not_hold_up_the_run() {
    // The silent worker is reported, and restarted.
    a_worker_that_stops_itself(
        "hang-at-start",
        "--stop-once-at-start",
        &["has not greeted", "restarting it now"],
    );
}

#[test]
fn a_worker_hung_at_the_end_is_restarted_and_the_run_ends() {
    // Reported, restarted, and its new incarnation gets the end of stream.
    a_worker_that_stops_itself(
        "hang-at-end",
        "--stop-once-at-end",
        &["has not ended its stream", "ending its stream again"],
    );
}

/// A tmpfs of `size` mounted at `dir` for the life of the value.
struct SmallDisk(PathBuf);

impl SmallDisk {
    /// None (the test says why) when this user cannot mount.
    fn mount(dir: &Path, size: &str) -> Option<SmallDisk> {
        std::fs::create_dir_all(dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| SmallDisk(dir.to_path_buf()))
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// Whether an output file is whole, by what each format ends with.
fn output_is_whole(path: &Path) -> Result<(), String> {
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    let name = path.file_name().unwrap().to_string_lossy().to_string();
    let whole = if name.ends_with(".json") {
        serde_json::from_slice::<serde_json::Value>(&bytes).is_ok()
    } else if name.ends_with(".csv") {
        bytes.ends_with(b"\n") && bytes.starts_with(b"id,")
    } else if name.ends_with(".svg") {
        String::from_utf8_lossy(&bytes)
            .trim_end()
            .ends_with("</svg>")
    } else if name.ends_with(".png") {
        bytes.len() > 12 && &bytes[bytes.len() - 8..bytes.len() - 4] == b"IEND"
    } else if name.ends_with(".mcap") {
        let magic = b"\x89MCAP0\r\n";
        bytes.starts_with(magic) && bytes.ends_with(magic)
    } else {
        true
    };
    if whole {
        Ok(())
    } else {
        Err(format!(
            "{} is not whole ({} bytes)",
            path.display(),
            bytes.len()
        ))
    }
}

#[test]
fn a_full_disk_leaves_only_whole_outputs_and_says_which() {
    let work = tmp("full-disk");
    let outputs = [
        "labels.json",
        "summary.json",
        "labels.csv",
        "map.svg",
        "map.png",
        "labels.mcap",
    ];
    // Sizes that cut the run's writing at different places, up to one that holds it all.
    for size in ["24k", "48k", "64k", "96k", "128k", "4m"] {
        let dir = work.join(size);
        let Some(_disk) = SmallDisk::mount(&dir, size) else {
            eprintln!("skipped: mounting a tmpfs needs root (CI runs as root)");
            return;
        };
        let o = run(&[
            "run",
            "-q",
            "--segments",
            "../shared/datasets/radish-rm/l.map",
            "--scale",
            "10",
            "--workers",
            "2",
            "--out",
            dir.to_str().unwrap(),
        ]);
        let err = text(&o);
        let run_dir = latest(&dir);
        let mut missing = Vec::new();
        for e in std::fs::read_dir(&run_dir).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            assert!(
                !name.contains("partial"),
                "{size}: a leftover {name}: {err}"
            );
            if let Err(why) = output_is_whole(&p) {
                panic!("{size}: {why}: {err}");
            }
        }
        for out in outputs {
            if !run_dir.join(out).exists() {
                missing.push(out);
                assert!(
                    err.contains(&format!("{out} not written")),
                    "{size}: the run says {out} is missing: {err}"
                );
            }
        }
        if missing.is_empty() {
            assert!(o.status.success(), "{size}: everything fitted: {err}");
        } else {
            assert_eq!(o.status.code(), Some(1), "{size}: {err}");
            assert!(err.contains("could not be written"), "{size}: {err}");
        }
        eprintln!("{size}: exit {:?}, missing {missing:?}", o.status.code());
    }
}

/// Waits until all seven processes of the launcher's graph are up, and a
/// little more for them to connect.
fn wait_for_graph(launcher: u32) {
    let start = Instant::now();
    while children_of(launcher).len() < 7 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the graph did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(600));
}

/// A looped real-time replay, once all seven of its processes are up:
/// the launcher and the pids of its children.
fn start_endless_replay(name: &str, stderr: Stdio) -> (Child, Vec<u32>) {
    let out = tmp(name);
    let child = lintel()
        .args([
            "run",
            "-q",
            "--recording",
            "recordings/corridor.mcap",
            "--rate",
            "1",
            "--loop",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .unwrap();
    let launcher = child.id();
    wait_for_graph(launcher);
    let kids = children_of(launcher).into_iter().map(|(p, _)| p).collect();
    (child, kids)
}

#[test]
fn interrupting_the_launcher_stops_everything_and_cleans_up() {
    let (mut child, kids) = start_endless_replay("sigint", Stdio::piped());
    let launcher = child.id();
    unsafe { libc::kill(launcher as i32, libc::SIGINT) };
    let status = wait_exit(&mut child, Duration::from_secs(30));
    assert!(
        !status.success(),
        "an interrupted run says so in its exit code"
    );
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(err.contains("interrupted"), "{err}");
    assert_stopped_cleanly(launcher, &kids);
}

/// Issue 20, defect 10: SIGHUP (the terminal closed) ended the launcher at
/// once and left the run's shared memory (71 files); it is a stop like SIGTERM.
#[test]
fn a_hangup_stops_the_run_like_sigterm_and_cleans_up() {
    let (mut child, kids) = start_endless_replay("sighup", Stdio::piped());
    let launcher = child.id();
    unsafe { libc::kill(launcher as i32, libc::SIGHUP) };
    let status = wait_exit(&mut child, Duration::from_secs(30));
    assert_eq!(status.code(), Some(130), "a hangup is an interruption");
    assert_stopped_cleanly(launcher, &kids);
}

/// No child of the launcher outlived it, and it left no shared memory.
fn assert_stopped_cleanly(launcher: u32, kids: &[u32]) {
    for &k in kids {
        assert!(!alive(k), "child {k} survived the launcher's stop");
    }
    assert!(
        shm_files_of(launcher).is_empty(),
        "shared memory left: {:?}",
        shm_files_of(launcher)
    );
}

/// Issue 20, defect 10: at `--rate 1e-300` the scan reader slept for
/// centuries before its second scan, deaf to the stop and to SIGTERM.
#[test]
fn a_tiny_rate_does_not_make_the_scan_reader_deaf() {
    let out = tmp("tiny-rate");
    let mut child = lintel()
        .args([
            "run",
            "-q",
            "--recording",
            "recordings/corridor.mcap",
            "--rate",
            "1e-300",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let launcher = child.id();
    wait_for_graph(launcher);
    // SIGTERM to the scan reader itself: it stops within its pacing slice.
    let reader = children_of(launcher)
        .into_iter()
        .find(|(_, c)| c.starts_with("scan-reader"))
        .map(|(p, _)| p)
        .expect("a scan reader");
    let t = Instant::now();
    unsafe { libc::kill(reader as i32, libc::SIGTERM) };
    while alive(reader) {
        assert!(
            t.elapsed() < Duration::from_secs(2),
            "the scan reader ignored SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // And the launcher's stop ends the rest without SIGTERM or SIGKILL.
    unsafe { libc::kill(launcher as i32, libc::SIGINT) };
    wait_exit(&mut child, Duration::from_secs(30));
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(!err.contains("SIGKILL"), "{err}");
    assert!(shm_files_of(launcher).is_empty());
}

/// Whether this test may make PID namespaces (`unshare -p`, as root).
fn can_unshare() -> bool {
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    root && Command::new("unshare")
        .args(["-p", "-f", "--mount-proc", "true"])
        .status()
        .is_ok_and(|s| s.success())
}

/// Issue 20, defect 10: a 300 KiB `/dev/shm` killed every node with SIGBUS
/// and no word about shared memory. The launcher now checks the free space
/// before it creates anything there. Run in a mount namespace of its own,
/// whose `/dev/shm` is a 300 KiB tmpfs (root only, as in CI).
#[test]
fn a_small_dev_shm_is_refused_before_any_node_starts() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0
        || !Command::new("unshare")
            .args(["-m", "true"])
            .status()
            .is_ok_and(|s| s.success())
    {
        eprintln!("skipped: a mount namespace needs root (CI runs as root)");
        return;
    }
    let work = tmp("small-shm");
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_lintel"));
    let script = format!(
        "mount -t tmpfs -o size=300k tmpfs /dev/shm && exec {} run -q --segments ../shared/datasets/radish-rm/l.map --scale 10 --workers 2 --out {}",
        exe.display(),
        work.join("runs").display()
    );
    let o = common::output_within(
        Command::new("unshare")
            .args(["-m", "sh", "-c", &script])
            .current_dir(root()),
        Duration::from_secs(60),
        Duration::from_secs(5),
    );
    let err = text(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("/dev/shm has 0.3 MiB free; a run needs at least 32.0 MiB"),
        "{err}"
    );
    assert!(
        !err.contains("killed by signal"),
        "no node died of it: {err}"
    );
    assert!(!err.contains("[map-worker"), "no node started: {err}");
}

/// Issue 20, defect 1: liveness was a pid in /proc, which means nothing in
/// another PID namespace. A `lintel clean` inside `unshare -p` removed the
/// files of a live run outside it.
#[test]
fn a_clean_in_another_pid_namespace_leaves_a_live_run_alone() {
    if !can_unshare() {
        eprintln!("skipped: needs root and unshare -p");
        return;
    }
    let (mut child, _kids) = start_endless_replay("pidns-clean", Stdio::piped());
    let launcher = child.id();
    let before = shm_files_of(launcher);
    assert!(!before.is_empty());
    let o = Command::new("unshare")
        .args(["-p", "-f", "--mount-proc"])
        .arg(env!("CARGO_BIN_EXE_lintel"))
        .arg("clean")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let after = shm_files_of(launcher);
    let gone: Vec<&String> = before.iter().filter(|f| !after.contains(f)).collect();
    assert!(
        gone.is_empty(),
        "a clean in another PID namespace removed {gone:?}"
    );
    // The run still works, and stops as asked.
    std::thread::sleep(Duration::from_millis(500));
    unsafe { libc::kill(launcher as i32, libc::SIGINT) };
    let status = wait_exit(&mut child, Duration::from_secs(30));
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(shm_files_of(launcher).is_empty());
}

/// Issue 20, defect 1, the other way: a run inside a PID namespace, whose
/// launcher's pid there is no process outside, is left alone by a
/// `lintel clean` outside (it failed after 30 s: "timed out ... waiting for
/// 1 subscriber(s)").
#[test]
fn a_clean_outside_leaves_a_live_run_in_a_pid_namespace_alone() {
    if !can_unshare() {
        eprintln!("skipped: needs root and unshare -p");
        return;
    }
    let out = tmp("pidns-inside");
    // The launcher's pid inside: one that no process has outside, and that
    // the outer pid counter will not reach while the test runs (other
    // tests start processes meanwhile): free, and behind the counter.
    let read = |f: &str| -> u32 {
        std::fs::read_to_string(f)
            .ok()
            .and_then(|t| t.trim().parse().ok())
            .unwrap_or(32_768)
    };
    let (last, max) = (
        read("/proc/sys/kernel/ns_last_pid"),
        read("/proc/sys/kernel/pid_max"),
    );
    let free = |p: &u32| !Path::new(&format!("/proc/{p}")).exists();
    let pid = (1_000..last.saturating_sub(2_000))
        .rev()
        .find(free)
        .or_else(|| (last + 20_000..max).rev().find(free))
        .expect("a free pid behind the pid counter");
    let script = format!(
        "echo {} > /proc/sys/kernel/ns_last_pid; {} run -q --recording recordings/corridor.mcap --rate 1 --loop --out {}",
        pid - 1,
        env!("CARGO_BIN_EXE_lintel"),
        out.display()
    );
    let mut child = Command::new("unshare")
        .args(["-p", "-f", "--mount-proc", "sh", "-c", &script])
        .current_dir(root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while shm_files_of(pid).len() < 20 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the run in the namespace did not start (pid {pid} there)"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(800));
    let before = shm_files_of(pid);
    let o = run(&["clean"]);
    assert!(o.status.success(), "{}", text(&o));
    let after = shm_files_of(pid);
    let gone: Vec<&String> = before.iter().filter(|f| !after.contains(f)).collect();
    assert!(gone.is_empty(), "a clean outside removed {gone:?}");
    // Stop it: the launcher is the namespace's sh's child.
    let sh = children_of(child.id())
        .into_iter()
        .map(|(p, _)| p)
        .next()
        .expect("the namespace's sh");
    let lintel = children_of(sh)
        .into_iter()
        .find(|(_, c)| c == "lintel")
        .map(|(p, _)| p)
        .expect("lintel in the namespace");
    std::thread::sleep(Duration::from_millis(500));
    unsafe { libc::kill(lintel as i32, libc::SIGINT) };
    let status = wait_exit(&mut child, Duration::from_secs(30));
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(!err.contains("timed out"), "{err}");
    assert!(shm_files_of(pid).is_empty());
}

#[test]
fn a_killed_launcher_takes_its_children_and_the_next_run_cleans_up() {
    let (mut child, kids) = start_endless_replay("kill9", Stdio::null());
    let launcher = child.id();
    unsafe { libc::kill(launcher as i32, libc::SIGKILL) };
    child.wait().unwrap();
    let start = Instant::now();
    while kids.iter().any(|&k| alive(k)) {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "children outlived a killed launcher"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // A killed launcher leaves its files (this is what clean is for),
    // unless another test's run started meanwhile and cleaned up the dead
    // run at its start, which is the same mechanism: either way none may
    // be left after the clean.
    let o = run(&["clean"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        shm_files_of(launcher).is_empty(),
        "lintel clean removed the dead run's files"
    );
}

#[test]
fn bad_input_gets_a_clear_error_and_no_run() {
    let out = tmp("bad");
    let o = run(&[
        "run",
        "--recording",
        "no/such.mcap",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("no/such.mcap"), "{}", text(&o));

    let m = out.join("bad.toml");
    std::fs::write(&m, "[graph]\nname = \"x\"\n\n[[node]]\nid = \"a\"\nservice = \"scan-reader\"\ncolour = \"red\"\n").unwrap();
    let o = run(&[
        "run",
        "--manifest",
        m.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let t = text(&o);
    assert!(
        t.contains("bad.toml:7"),
        "the error names file and line: {t}"
    );

    // A truncated recording: the readable part is replayed, the run says data was lost.
    let full = std::fs::read(root().join("recordings/corridor.mcap")).unwrap();
    let cut = out.join("cut.mcap");
    // Cut inside the last chunk: the chunks before it are readable.
    std::fs::write(&cut, &full[..full.len() - 2000]).unwrap();
    let o = run(&[
        "run",
        "-q",
        "--recording",
        cut.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(3),
        "completed with data loss: {}",
        text(&o)
    );
}

/// `kill -9` of a node that is not restarted: the run stops with an error
/// that names the node, in bounded time, and leaves nothing behind.
fn killing_a_node_stops_the_run_cleanly(name: &str, comm: &str) {
    let (mut child, kids) = start_endless_replay(name, Stdio::piped());
    let launcher = child.id();
    let victim = children_of(launcher)
        .into_iter()
        .find(|(_, c)| comm.starts_with(c.as_str()) || c.starts_with(comm))
        .map(|(p, _)| p)
        .unwrap_or_else(|| panic!("no {comm} process among {:?}", children_of(launcher)));
    unsafe { libc::kill(victim as i32, libc::SIGKILL) };
    let status = wait_exit(&mut child, Duration::from_secs(30));
    assert_eq!(status.code(), Some(1), "a failed node fails the run");
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(
        err.contains(&format!("node '{comm}' failed")) && err.contains("SIGKILL"),
        "the error names the node and how it died: {err}"
    );
    for k in kids {
        assert!(!alive(k), "child {k} survived");
    }
    assert!(
        shm_files_of(launcher).is_empty(),
        "shared memory left: {:?}",
        shm_files_of(launcher)
    );
    // Issue 20, defect 9: the summary calls it a failure, not an
    // interruption, and names the node.
    let out = std::env::temp_dir().join(format!("lintel-e2e-{}-{name}", std::process::id()));
    let p = latest(&out).join("summary.json");
    let summary: serde_json::Value = serde_json::from_slice(
        &std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
    )
    .unwrap();
    assert_eq!(summary["status"], "failed", "{summary}");
    assert_eq!(summary["interrupted"], false, "{summary}");
    assert_eq!(summary["failed_node"], comm, "{summary}");
    assert!(
        summary["failure"]
            .as_str()
            .unwrap_or("")
            .contains("SIGKILL"),
        "{summary}"
    );
}

#[test]
fn a_killed_segmenter_is_a_failure_not_an_interruption() {
    killing_a_node_stops_the_run_cleanly("kill-segmenter", "segmenter");
}

#[test]
fn a_killed_partitioner_is_a_failure_not_an_interruption() {
    killing_a_node_stops_the_run_cleanly("kill-partitioner", "partitioner");
}

#[test]
fn a_killed_feature_builder_stops_the_run_with_a_clear_error() {
    killing_a_node_stops_the_run_cleanly("kill-features", "feature-builder");
}

#[test]
fn a_killed_aggregator_stops_the_run_with_a_clear_error() {
    killing_a_node_stops_the_run_cleanly("kill-aggregator", "label-aggregator");
}

#[test]
fn an_interrupted_run_leaves_complete_outputs_and_says_so() {
    let (mut child, _kids) = start_endless_replay("sigint-outputs", Stdio::piped());
    let launcher = child.id();
    unsafe { libc::kill(launcher as i32, libc::SIGINT) };
    let status = wait_exit(&mut child, Duration::from_secs(30));
    assert_eq!(status.code(), Some(130), "an interrupted run exits 130");
    let out =
        std::env::temp_dir().join(format!("lintel-e2e-{}-sigint-outputs", std::process::id()));
    let run = latest(&out);
    // Every output is a whole, readable file, and the summary says the run stopped early.
    let labels: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("labels.json")).unwrap()).unwrap();
    assert!(labels["segments"].is_array());
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["interrupted"], serde_json::Value::Bool(true));
    assert_eq!(summary["status"], "interrupted");
    assert!(summary.get("failed_node").is_none(), "{summary}");
    let csv = std::fs::read_to_string(run.join("labels.csv")).unwrap();
    assert!(csv.starts_with("id,x1,y1,x2,y2,label"));
    let scene = recordings::mcap_io::read_json_channel(&run.join("labels.mcap"), "/labels")
        .expect("labels.mcap is a readable MCAP");
    assert!(scene.is_some(), "labels.mcap holds the scene update");
    let png = std::fs::read(run.join("map.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let leftovers: Vec<_> = std::fs::read_dir(&run)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".partial"))
        .collect();
    assert!(leftovers.is_empty(), "half-written files: {leftovers:?}");
}

#[test]
fn a_slow_worker_under_real_time_replay_loses_nothing() {
    // Real-time replay of 4 s of the corridor, small partitions, and map
    // workers that take 40 ms more per partition than they need.
    let work = tmp("slow-realtime");
    let graph = std::fs::read_to_string(root().join("launch/default.toml")).unwrap();
    let graph = with_worker_args(&graph, 40)
        .replace(
            "args = [\"--recording\", \"../recordings/office.mcap\"]",
            &format!(
                "args = [\"--recording\", \"{}\", \"--duration\", \"4\"]",
                root().join("recordings/corridor.mcap").display()
            ),
        )
        .replace(
            "inputs = { features = \"feature-builder/features\" }",
            "inputs = { features = \"feature-builder/features\" }\nargs = [\"--max-segments\", \"10\"]",
        )
        .replace(
            "args = [\"--ground-truth\", \"../recordings/office.mcap\", \"--title\", \"office.mcap\"]",
            "",
        );
    let manifest = work.join("slow-realtime.toml");
    std::fs::write(&manifest, graph).unwrap();
    let out = work.join("out");
    let o = run(&[
        "run",
        "--manifest",
        manifest.to_str().unwrap(),
        "--rate",
        "1",
        // the default profile's many small pieces make many small partitions
        "--segmenter-profile",
        "default",
        "--workers",
        "2",
        "-q",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(!t.contains("MISMATCH") && !t.contains("incomplete"), "{t}");
    let run_dir = latest(&out);
    let scans = stats(&run_dir, "scan-reader")["outputs"]["scans"]["batches"]
        .as_u64()
        .unwrap();
    assert!(
        (18..=23).contains(&scans),
        "4 s of a 5 Hz recording: {scans} scans"
    );
    // Every partition the partitioner made came back labelled, once.
    let made = stats(&run_dir, "partitioner")["counters"]["partitions"]
        .as_u64()
        .unwrap();
    let labelled = stats(&run_dir, "label-aggregator")["counters"]["partitions"]
        .as_u64()
        .unwrap();
    assert!(made > 4, "small partitions: {made}");
    assert_eq!(labelled, made);
    for node in ["scan-reader", "segmenter", "feature-builder", "partitioner"] {
        let s = stats(&run_dir, node);
        for (_, p) in s["outputs"].as_object().unwrap() {
            assert_eq!(p["dropped"].as_u64(), Some(0), "{node} dropped batches");
        }
    }
    // Memory stays bounded: the whole run's peak, as the launcher sampled it.
    let peak = stats(&run_dir, "lintel-launcher")["counters"]["run_peak_pss_kib"]
        .as_u64()
        .unwrap();
    assert!(peak < 512 * 1024, "peak memory {peak} KiB");
}

/// A manifest like `launch/default.toml` whose feature builder publishes an
/// epoch every `epoch_scans` scans (0: only at the end).
fn epoch_manifest(dir: &Path, epoch_scans: u32) -> PathBuf {
    let launch = root().join("launch");
    let text = std::fs::read_to_string(launch.join("default.toml"))
        .unwrap()
        .replace("\"models/", &format!("\"{}/models/", launch.display()))
        .replace("\"../recordings/", &format!("\"{}/../recordings/", launch.display()))
        .replace(
            "inputs = { segments = \"segmenter/segments\" }",
            &format!(
                "inputs = {{ segments = \"segmenter/segments\" }}\nargs = [\"--epoch-scans\", \"{epoch_scans}\"]"
            ),
        );
    let p = dir.join(format!("epochs-{epoch_scans}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn streaming_epochs_give_the_labels_of_one_final_epoch() {
    let dir = tmp("epochs");
    let mut labels = Vec::new();
    for epoch_scans in [0, 200] {
        let manifest = epoch_manifest(&dir, epoch_scans);
        let out = dir.join(format!("out-{epoch_scans}"));
        let o = run(&[
            "run",
            "-q",
            "--manifest",
            manifest.to_str().unwrap(),
            "--rate",
            "0",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "epochs {epoch_scans}: {}", text(&o));
        let run_dir = latest(&out);
        let fb = stats(&run_dir, "feature-builder");
        let part = stats(&run_dir, "partitioner");
        let epochs = fb["counters"]["epochs"].as_u64().unwrap();
        if epoch_scans == 0 {
            assert_eq!(epochs, 1, "one epoch at the end of the stream");
        } else {
            // office.mcap has 1,622 scans: epochs while the recording plays.
            assert!(epochs >= 5, "only {epochs} epochs every 200 scans");
            assert_eq!(part["counters"]["epochs"].as_u64().unwrap(), epochs);
            assert!(
                part["counters"]["dispatched"].as_u64().unwrap()
                    > part["counters"]["partitions"].as_u64().unwrap(),
                "earlier epochs were classified before the recording ended"
            );
        }
        let agg = stats(&run_dir, "label-aggregator");
        assert_eq!(
            agg["counters"]["plan_epoch"].as_u64().unwrap(),
            epochs - 1,
            "the labelled map is the last epoch's"
        );
        labels.push(std::fs::read(run_dir.join("labels.json")).unwrap());
    }
    assert!(
        labels[0] == labels[1],
        "labels.json after streaming epochs differs from one epoch at the end"
    );
}
