//! Map workers on other hosts (issue 23), with real processes on one host
//! over loopback: a remote `lintel worker` gives the labels the local
//! workers give; one killed mid-run loses nothing; a peer that answers
//! what it was never given, or answers garbage, changes nothing; over
//! mutual TLS only a worker the run trusts joins; and, in network
//! namespaces, a worker on "another host" gives the same labels and a cut
//! link loses nothing (`mod netns`).
//!
//! The service binaries must be built next to `lintel`
//! (`cargo build --release --workspace`, as the README's test command does).

mod common;
use common::report as text;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use zenoh::Wait;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn lintel() -> Command {
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_lintel"));
    let gateway = exe.parent().unwrap().join("remote-gateway");
    assert!(
        gateway.is_file(),
        "{} is missing: run `cargo build --release --workspace` before the tests",
        gateway.display()
    );
    let mut c = Command::new(exe);
    c.current_dir(root());
    c
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lintel-remote-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A loopback endpoint on a port nobody holds now.
fn free_endpoint() -> String {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    format!("tcp/127.0.0.1:{}", l.local_addr().unwrap().port())
}

/// The segments manifest with a slow local worker (300 ms a partition) and
/// partitions of at most 40 segments: radish-rm's l makes nine, so a run
/// lasts long enough for a remote worker to take some.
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
    let mut a = common::l_map_run_args(manifest, out, 1);
    if let Some(ep) = listen {
        a.extend(["--listen".to_string(), ep.to_string()]);
    }
    a
}

fn run(args: &[String]) -> Output {
    common::output_within(
        lintel().args(args),
        Duration::from_secs(120),
        Duration::from_secs(8),
    )
}

fn labels(out: &Path) -> Vec<u8> {
    let dir = std::fs::canonicalize(out.join("latest")).expect("a run directory");
    std::fs::read(dir.join("labels.json")).unwrap()
}

/// The labels of the run with its one local worker only.
fn reference(work: &Path, manifest: &Path) -> Vec<u8> {
    let out = work.join("local");
    let o = run(&run_args(manifest, &out, None));
    assert!(o.status.success(), "{}", text(&o));
    labels(&out)
}

fn worker(endpoint: &str, extra: &[&str]) -> Child {
    let wait: &[&str] = if extra.contains(&"--wait") {
        &[]
    } else {
        &["--wait", "60"]
    };
    lintel()
        .args(["worker", "--connect", endpoint])
        .args(wait)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn finish(mut child: Child, limit: Duration) -> Output {
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("`lintel worker` did not exit within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

/// How many partitions `lintel worker` says it classified.
fn classified(o: &Output) -> u64 {
    let out = String::from_utf8_lossy(&o.stdout);
    let line = out
        .lines()
        .find(|l| l.contains("classified"))
        .unwrap_or_else(|| panic!("no summary line: {}", text(o)));
    line.split_whitespace()
        .skip_while(|w| *w != "classified")
        .nth(1)
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("unreadable summary line: {line}"))
}

/// The lines of `child`'s stderr as they come, and all of it once it ends.
fn stderr_lines(
    child: &mut Child,
) -> (
    std::sync::mpsc::Receiver<String>,
    std::thread::JoinHandle<String>,
) {
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let err = child.stderr.take().expect("stderr is piped");
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in BufReader::new(err).lines().map_while(Result::ok) {
            let _ = tx.send(line.clone());
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    (rx, reader)
}

#[test]
fn a_remote_worker_gives_the_labels_the_local_workers_give() {
    let work = tmp("same");
    let manifest = slow_manifest(&work);
    let local = reference(&work, &manifest);
    let ep = free_endpoint();
    // Started first: it waits for the run to come up.
    let w = worker(&ep, &[]);
    let out = work.join("remote");
    let o = run(&run_args(&manifest, &out, Some(&ep)));
    assert!(o.status.success(), "{}", text(&o));
    let wo = finish(w, Duration::from_secs(30));
    assert!(wo.status.success(), "{}", text(&wo));
    let n = classified(&wo);
    assert!(n >= 1, "the remote worker got no work: {}", text(&o));
    assert!(
        labels(&out) == local,
        "labels differ with a remote worker ({n} partitions remote)"
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("takes slot"), "{err}");
    // `lintel graph --run` draws it beside the map workers, with its count.
    let g = common::output_within(
        lintel()
            .args(["graph", manifest.to_str().unwrap(), "--run"])
            .arg(out.join("latest")),
        Duration::from_secs(30),
        Duration::from_secs(1),
    );
    assert!(g.status.success(), "{}", text(&g));
    let drawn = String::from_utf8_lossy(&g.stdout);
    let want = format!("done, {n} partitions\"]");
    assert!(
        drawn.contains("remote worker ") && drawn.contains(&want),
        "{drawn}"
    );
    assert!(drawn.contains("-.->|\"partitions\"| x0"), "{drawn}");
}

#[test]
fn a_remote_worker_killed_mid_run_loses_nothing() {
    let work = tmp("killed");
    let manifest = slow_manifest(&work);
    let local = reference(&work, &manifest);
    let ep = free_endpoint();
    let mut w = worker(&ep, &["--delay-ms", "400"]);
    let out = work.join("remote");
    // This run takes its remote workers from the manifest's `[remote]`.
    let text = std::fs::read_to_string(&manifest).unwrap();
    let with_remote = work.join("with-remote.toml");
    std::fs::write(
        &with_remote,
        format!("{text}\n[remote]\nlisten = \"{ep}\"\nslots = 1\n"),
    )
    .unwrap();
    let mut run = lintel()
        .args(run_args(&with_remote, &out, None))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The run's stderr, line by line: kill the worker once it has held its
    // slot for a partition and a half.
    let (rx, reader) = stderr_lines(&mut run);
    let start = Instant::now();
    loop {
        let line = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("the remote worker never took a slot");
        if line.contains("takes slot") {
            break;
        }
    }
    std::thread::sleep(Duration::from_millis(600));
    w.kill().unwrap();
    let _ = w.wait();
    while run.try_wait().unwrap().is_none() {
        assert!(start.elapsed() < Duration::from_secs(120), "the run hung");
        std::thread::sleep(Duration::from_millis(20));
    }
    let status = run.wait().unwrap();
    let err = reader.join().unwrap();
    assert!(status.success(), "{err}");
    assert!(
        err.contains("is gone"),
        "the gateway saw the worker go: {err}"
    );
    assert!(
        labels(&out) == local,
        "labels differ after a remote worker was killed: {err}"
    );
}

#[test]
fn a_peer_that_answers_what_it_was_not_given_changes_nothing() {
    let work = tmp("rogue");
    let manifest = slow_manifest(&work);
    let local = reference(&work, &manifest);
    let ep = free_endpoint();
    let config = remote::session_config(remote::Role::Connect, &ep, None).unwrap();
    let session = zenoh::open(config).wait().unwrap();
    let id = 0x0bad_0bad_0bad_0bad;
    let partitions = session
        .declare_subscriber(remote::keys::partitions(id))
        .wait()
        .unwrap();
    let _token = session
        .liveliness()
        .declare_token(remote::keys::alive(id))
        .wait()
        .unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let rogue = {
        let (session, stop) = (session.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut answered = 0;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let Ok(Some(s)) = partitions.recv_timeout(Duration::from_millis(50)) else {
                    continue;
                };
                let f = remote::PartitionFrame::decode(&s.payload().to_bytes()).unwrap();
                // Labels for another partition, then a cut frame, then a
                // right-looking answer with no labels in it.
                let other = wire::LabelBatchHeader {
                    partition: f.header.partition ^ 1,
                    revision: f.header.revision,
                    ..Default::default()
                };
                let key = remote::keys::labels(id);
                let lie = remote::LabelFrame::encode(f.binding, &other, &[]);
                session.put(&key, lie.clone()).wait().unwrap();
                session
                    .put(&key, lie[..lie.len() / 2].to_vec())
                    .wait()
                    .unwrap();
                let empty = wire::LabelBatchHeader {
                    partition: f.header.partition,
                    revision: f.header.revision,
                    ..Default::default()
                };
                let empty = remote::LabelFrame::encode(f.binding, &empty, &[]);
                session.put(&key, empty).wait().unwrap();
                // And labels from a worker that holds no slot at all.
                let stranger = remote::keys::labels(0x5eed);
                session.put(&stranger, lie).wait().unwrap();
                answered += 1;
            }
            answered
        })
    };
    let out = work.join("remote");
    let o = run(&run_args(&manifest, &out, Some(&ep)));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let answered = rogue.join().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(answered >= 1, "the rogue peer got no partition: {err}");
    assert!(err.contains("refused labels"), "{err}");
    assert!(err.contains("holds no slot"), "{err}");
    assert!(
        labels(&out) == local,
        "labels differ with a lying peer: {err}"
    );
}

#[test]
fn listen_takes_an_endpoint_and_refuses_in_process_runs() {
    let work = tmp("flags");
    let args = |listen: &str, extra: &[&str]| {
        let mut a = vec![
            "run".to_string(),
            "--segments".into(),
            "../shared/datasets/radish-rm/u.map".into(),
            "--scale".into(),
            "10".into(),
            "--out".into(),
            work.to_str().unwrap().into(),
            "--listen".into(),
            listen.into(),
        ];
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let o = run(&args("127.0.0.1:7447", &[]));
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("PROTOCOL/HOST:PORT"),
        "{}",
        text(&o)
    );
    let bad = work.join("bad.toml");
    let shipped = std::fs::read_to_string(root().join("launch/segments.toml")).unwrap();
    std::fs::write(&bad, format!("{shipped}\n[remote]\nlisten = \"7447\"\n")).unwrap();
    let o = common::output_within(
        lintel().args(["validate", bad.to_str().unwrap()]),
        Duration::from_secs(30),
        Duration::from_secs(1),
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let lines = shipped.lines().count();
    let want = format!(
        "bad.toml:{}:10: field 'remote.listen': endpoint `7447`",
        lines + 3
    );
    assert!(
        String::from_utf8_lossy(&o.stderr).contains(&want),
        "{want}: {}",
        text(&o)
    );
    let o = run(&args("tcp/127.0.0.1:7447", &["--in-process"]));
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("--in-process"),
        "{}",
        text(&o)
    );
}

/// A certificate authority made for one test.
fn authority(name: &str) -> rcgen::CertifiedIssuer<'static, rcgen::KeyPair> {
    let mut p = rcgen::CertificateParams::new(Vec::<String>::new()).unwrap();
    p.is_ca = rcgen::IsCa::Ca(rcgen::BasicConstraints::Unconstrained);
    p.distinguished_name
        .push(rcgen::DnType::CommonName, name.to_string());
    p.key_usages = vec![
        rcgen::KeyUsagePurpose::KeyCertSign,
        rcgen::KeyUsagePurpose::CrlSign,
        rcgen::KeyUsagePurpose::DigitalSignature,
    ];
    rcgen::CertifiedIssuer::self_signed(p, rcgen::KeyPair::generate().unwrap()).unwrap()
}

/// `ca.pem`, `NAME.pem` and `NAME.key` in `dir`: a certificate for
/// 127.0.0.1 signed by `ca`, as the `--tls-*` flags of `NAME` want them.
fn tls_files(
    dir: &Path,
    ca: &rcgen::CertifiedIssuer<'static, rcgen::KeyPair>,
    trusted: &rcgen::CertifiedIssuer<'static, rcgen::KeyPair>,
    name: &str,
) -> Vec<String> {
    let key = rcgen::KeyPair::generate().unwrap();
    let mut p =
        rcgen::CertificateParams::new(vec!["127.0.0.1".to_string(), "localhost".into()]).unwrap();
    p.distinguished_name
        .push(rcgen::DnType::CommonName, name.to_string());
    p.extended_key_usages = vec![
        rcgen::ExtendedKeyUsagePurpose::ServerAuth,
        rcgen::ExtendedKeyUsagePurpose::ClientAuth,
    ];
    let cert = p.signed_by(&key, ca).unwrap();
    let (ca_path, cert_path, key_path) = (
        dir.join(format!("{name}-trusts.pem")),
        dir.join(format!("{name}.pem")),
        dir.join(format!("{name}.key")),
    );
    std::fs::write(&ca_path, trusted.pem()).unwrap();
    std::fs::write(&cert_path, cert.pem()).unwrap();
    std::fs::write(&key_path, key.serialize_pem()).unwrap();
    [
        "--tls-ca",
        ca_path.to_str().unwrap(),
        "--tls-cert",
        cert_path.to_str().unwrap(),
        "--tls-key",
        key_path.to_str().unwrap(),
    ]
    .map(String::from)
    .to_vec()
}

#[test]
fn over_mutual_tls_a_worker_the_run_trusts_gets_work_and_others_are_refused() {
    let work = tmp("mtls");
    let manifest = slow_manifest(&work);
    let local = reference(&work, &manifest);
    let ours = authority("lintel test authority");
    let theirs = authority("someone else");
    let port = free_endpoint().rsplit(':').next().unwrap().to_string();
    let ep = format!("tls/127.0.0.1:{port}");
    let run_tls = tls_files(&work, &ours, &ours, "run");
    let good_tls = tls_files(&work, &ours, &ours, "good");
    // Trusts the run, but its own certificate is signed by another authority.
    let bad_tls = tls_files(&work, &theirs, &ours, "bad");
    fn as_strs(v: &[String]) -> Vec<&str> {
        v.iter().map(String::as_str).collect()
    }
    let impostor = worker(&ep, &[&["--wait", "4"][..], &as_strs(&bad_tls)].concat());
    // No certificate at all: plain TCP to a TLS endpoint.
    let plain = worker(&format!("tcp/127.0.0.1:{port}"), &["--wait", "4"]);
    let good = worker(&ep, &as_strs(&good_tls));
    let out = work.join("remote");
    let mut args = run_args(&manifest, &out, Some(&ep));
    args.extend(run_tls);
    let o = run(&args);
    assert!(o.status.success(), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(
        err.contains("mutual TLS: trusts"),
        "the run says what it trusts: {err}"
    );
    let good = finish(good, Duration::from_secs(30));
    assert!(good.status.success(), "{}", text(&good));
    assert!(
        classified(&good) >= 1,
        "the trusted worker got no work: {err}"
    );
    assert!(
        String::from_utf8_lossy(&good.stderr).contains("mutual TLS: trusts"),
        "the worker says what it trusts: {}",
        text(&good)
    );
    assert_eq!(
        err.matches(" joined").count(),
        1,
        "only the trusted worker joined: {err}"
    );
    for w in [impostor, plain] {
        let o = finish(w, Duration::from_secs(30));
        assert_eq!(o.status.code(), Some(1), "{}", text(&o));
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("no run answered"),
            "{}",
            text(&o)
        );
    }
    assert!(labels(&out) == local, "labels differ over TLS: {err}");
}

#[test]
fn a_worker_that_joins_a_run_under_way_gets_work() {
    let work = tmp("late");
    let manifest = slow_manifest(&work);
    let local = reference(&work, &manifest);
    let ep = free_endpoint();
    let out = work.join("remote");
    let mut run = lintel()
        .args(run_args(&manifest, &out, Some(&ep)))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (rx, reader) = stderr_lines(&mut run);
    // The local worker has started (the gateway listens once the graph is
    // up); only then does the remote worker come.
    loop {
        let line = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("the gateway never listened");
        if line.contains("listening on") {
            break;
        }
    }
    let w = worker(&ep, &[]);
    let start = Instant::now();
    while run.try_wait().unwrap().is_none() {
        assert!(start.elapsed() < Duration::from_secs(120), "the run hung");
        std::thread::sleep(Duration::from_millis(20));
    }
    let status = run.wait().unwrap();
    let err = reader.join().unwrap();
    assert!(status.success(), "{err}");
    let wo = finish(w, Duration::from_secs(30));
    assert!(wo.status.success(), "{}", text(&wo));
    assert!(classified(&wo) >= 1, "the late worker got no work: {err}");
    assert!(
        labels(&out) == local,
        "labels differ with a late worker: {err}"
    );
}

/// The run and a worker on two hosts, made of Linux network namespaces on
/// this one: the run in one, a `lintel worker` in another, a veth pair
/// between them. The labels are byte-identical to a local run's, and a link
/// cut mid-run (`ip link set … down`) loses nothing.
///
/// Needs root (CI runs as root) and `ip`; elsewhere each test says it is
/// skipped, unless `LINTEL_REQUIRE_NETNS=1` (set by `.ci/run`) makes that a
/// failure. Every namespace is deleted when its test ends, however it ends.
mod netns {
    use super::*;
    use std::sync::atomic::{AtomicU32, Ordering};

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
                &netns_run_args(&manifest, &out, &hosts.endpoint()),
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
                    &netns_run_args(&manifest, &out, &hosts.endpoint()),
                )
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap(),
        );
        let (rx, reader) = stderr_lines(&mut run.0);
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

    /// The run's arguments with one remote slot (one worker host).
    fn netns_run_args(manifest: &Path, out: &Path, endpoint: &str) -> Vec<String> {
        let mut a = run_args(manifest, out, Some(endpoint));
        a.extend(["--remote-slots".to_string(), "1".into()]);
        a
    }
}
