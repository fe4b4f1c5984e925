//! Map workers on another host, as Linux network namespaces on this one
//! (issue 23): the run in one namespace, a `lintel worker` in another, a
//! veth pair between them. The labels are byte-identical to a local run's,
//! and a link cut mid-run (`ip link set … down`) loses nothing.
//!
//! Needs root (CI runs as root) and `ip`; elsewhere each test says it is
//! skipped, unless `LINTEL_REQUIRE_NETNS=1` (set by `.ci/run`) makes that a
//! failure. Every namespace is deleted when its test ends, however it ends.

mod common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn exe() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_lintel"))
}

fn can_make_namespaces() -> bool {
    let root_user = unsafe { libc::geteuid() } == 0;
    let has_ip = Command::new("ip")
        .arg("-V")
        .output()
        .is_ok_and(|o| o.status.success());
    if root_user && has_ip {
        return true;
    }
    assert!(
        std::env::var("LINTEL_REQUIRE_NETNS").as_deref() != Ok("1"),
        "LINTEL_REQUIRE_NETNS=1 but network namespaces cannot be made here (root: {root_user}, ip: {has_ip})"
    );
    eprintln!("skipped: network namespaces need root and `ip`");
    false
}

fn ip(args: &[&str]) {
    let o = Command::new("ip").args(args).output().expect("ip runs");
    assert!(
        o.status.success(),
        "ip {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Two namespaces joined by a veth pair: the run's host (`.1`) and the
/// worker's (`.2`). Deleted on drop.
struct TwoHosts {
    host: String,
    worker: String,
    host_link: String,
    host_addr: String,
}

static NEXT: AtomicU32 = AtomicU32::new(0);

impl TwoHosts {
    fn new() -> TwoHosts {
        let n = NEXT.fetch_add(1, Ordering::SeqCst);
        let tag = format!("{}{n}", std::process::id() % 100_000);
        let (host, worker) = (format!("lintel-h{tag}"), format!("lintel-w{tag}"));
        let (vh, vw) = (format!("lvh{tag}"), format!("lvw{tag}"));
        let net = format!("10.213.{}", (std::process::id() * 4 + n) % 250);
        let hosts = TwoHosts {
            host: host.clone(),
            worker: worker.clone(),
            host_link: vh.clone(),
            host_addr: format!("{net}.1"),
        };
        ip(&["netns", "add", &host]);
        ip(&["netns", "add", &worker]);
        ip(&["link", "add", &vh, "type", "veth", "peer", "name", &vw]);
        ip(&["link", "set", &vh, "netns", &host]);
        ip(&["link", "set", &vw, "netns", &worker]);
        ip(&[
            "-n",
            &host,
            "addr",
            "add",
            &format!("{net}.1/30"),
            "dev",
            &vh,
        ]);
        ip(&[
            "-n",
            &worker,
            "addr",
            "add",
            &format!("{net}.2/30"),
            "dev",
            &vw,
        ]);
        for (ns, link) in [(&host, &vh), (&worker, &vw)] {
            ip(&["-n", ns, "link", "set", "lo", "up"]);
            ip(&["-n", ns, "link", "set", link, "up"]);
        }
        hosts
    }

    fn endpoint(&self) -> String {
        format!("tcp/{}:7447", self.host_addr)
    }

    /// `lintel ARGS` inside namespace `ns`.
    fn lintel(&self, ns: &str, args: &[String]) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns]).arg(exe()).args(args);
        c.current_dir(root());
        c
    }

    fn cut(&self) {
        ip(&["-n", &self.host, "link", "set", &self.host_link, "down"]);
    }
}

impl Drop for TwoHosts {
    fn drop(&mut self) {
        // Deleting a namespace deletes its end of the veth pair, and so the pair.
        for ns in [&self.host, &self.worker] {
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
        }
    }
}

/// A child killed when the test ends, however it ends.
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lintel-netns-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn text(o: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The segments manifest with a slow local worker (300 ms a partition) and
/// partitions of at most 40 segments (nine on radish-rm's l).
fn slow_manifest(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(root().join("launch/segments.toml")).unwrap();
    let args = "args = [\"--model\", \"models/default.cralc\"]";
    assert!(
        text.contains(args),
        "the manifest's map worker args changed"
    );
    let text = text
        .replace(
            args,
            &format!(
                "args = [\"--model\", \"{}\", \"--delay-ms\", \"300\"]",
                root().join("launch/models/default.cralc").display()
            ),
        )
        .replace(
            "inputs = { features = \"feature-builder/features\" }",
            "inputs = { features = \"feature-builder/features\" }\nargs = [\"--max-segments\", \"40\"]",
        );
    let p = dir.join("slow.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn run_args(manifest: &Path, out: &Path, listen: Option<&str>) -> Vec<String> {
    let mut a: Vec<String> = [
        "run",
        "-q",
        "--manifest",
        manifest.to_str().unwrap(),
        "--segments",
        "../shared/datasets/radish-rm/l.map",
        "--scale",
        "10",
        "--workers",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]
    .map(String::from)
    .to_vec();
    if let Some(ep) = listen {
        a.extend([
            "--listen".to_string(),
            ep.to_string(),
            "--remote-slots".into(),
            "1".into(),
        ]);
    }
    a
}

fn labels(out: &Path) -> Vec<u8> {
    let dir = std::fs::canonicalize(out.join("latest")).expect("a run directory");
    std::fs::read(dir.join("labels.json")).unwrap()
}

fn local_labels(work: &Path, manifest: &Path) -> Vec<u8> {
    let out = work.join("local");
    let o = common::output_within(
        Command::new(exe())
            .current_dir(root())
            .args(run_args(manifest, &out, None)),
        Duration::from_secs(120),
        Duration::from_secs(8),
    );
    assert!(o.status.success(), "{}", text(&o));
    labels(&out)
}

fn start_worker(hosts: &TwoHosts, extra: &[&str]) -> Killed {
    let mut args: Vec<String> = ["worker", "--connect", &hosts.endpoint(), "--wait", "60"]
        .map(String::from)
        .to_vec();
    args.extend(extra.iter().map(|s| s.to_string()));
    Killed(
        hosts
            .lintel(&hosts.worker, &args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    )
}

#[test]
fn a_worker_on_another_host_gives_the_local_labels() {
    if !can_make_namespaces() {
        return;
    }
    let work = tmp("same");
    let manifest = slow_manifest(&work);
    let local = local_labels(&work, &manifest);
    let hosts = TwoHosts::new();
    let mut worker = start_worker(&hosts, &[]);
    let out = work.join("remote");
    let o = common::output_within(
        &mut hosts.lintel(
            &hosts.host,
            &run_args(&manifest, &out, Some(&hosts.endpoint())),
        ),
        Duration::from_secs(120),
        Duration::from_secs(8),
    );
    assert!(o.status.success(), "{}", text(&o));
    let start = Instant::now();
    while worker.0.try_wait().unwrap().is_none() {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the worker did not exit"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let child = std::mem::replace(&mut worker.0, Command::new("true").spawn().unwrap());
    let wo = child.wait_with_output().unwrap();
    assert!(wo.status.success(), "{}", text(&wo));
    let said = String::from_utf8_lossy(&wo.stdout);
    assert!(
        !said.contains("classified 0 partition"),
        "the remote worker got no work: {said}"
    );
    assert!(
        labels(&out) == local,
        "labels differ across hosts: {}",
        text(&o)
    );
}

#[test]
fn a_link_cut_mid_run_loses_nothing() {
    if !can_make_namespaces() {
        return;
    }
    let work = tmp("cut");
    let manifest = slow_manifest(&work);
    let local = local_labels(&work, &manifest);
    let hosts = TwoHosts::new();
    let _worker = start_worker(&hosts, &["--delay-ms", "400"]);
    let out = work.join("remote");
    let mut run = Killed(
        hosts
            .lintel(
                &hosts.host,
                &run_args(&manifest, &out, Some(&hosts.endpoint())),
            )
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let err = run.0.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in BufReader::new(err).lines().map_while(Result::ok) {
            let _ = tx.send(line.clone());
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    loop {
        let line = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("the remote worker never took a slot");
        if line.contains("takes slot") {
            break;
        }
    }
    // A partition and a half into its work: pull the cable.
    std::thread::sleep(Duration::from_millis(600));
    hosts.cut();
    let start = Instant::now();
    while run.0.try_wait().unwrap().is_none() {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the run hung after the cut"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let status = run.0.wait().unwrap();
    let err = reader.join().unwrap();
    assert!(status.success(), "{err}");
    assert!(
        err.contains("re-sending") || err.contains("sending them to other workers"),
        "what the remote worker held went to the local one: {err}"
    );
    assert!(labels(&out) == local, "labels differ after the cut: {err}");
    eprintln!("the run after the cut:\n{err}");
}
