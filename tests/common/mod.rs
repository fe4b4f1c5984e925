//! Helpers shared by the end-to-end test files.

// Each test file uses some of them.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// What a command printed, stdout then stderr, for checks and messages.
pub fn text(o: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The same with its exit status first, for the message of a failed check.
pub fn report(o: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The services `lintel run` starts: their binaries must sit next to
/// `lintel`, as `cargo build --release --workspace` puts them.
pub fn require_service_binaries() {
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_lintel"));
    let dir = exe.parent().unwrap();
    for s in [
        "scan-reader",
        "segment-source",
        "segmenter",
        "feature-builder",
        "partitioner",
        "map-worker",
        "label-aggregator",
    ] {
        assert!(
            dir.join(s).is_file(),
            "service binary {} is missing: run `cargo build --release --workspace` before the tests",
            dir.join(s).display()
        );
    }
}

/// `lintel run` arguments: radish-rm's map l (in metres) through `manifest`
/// with `workers` map workers, its runs under `out`.
pub fn l_map_run_args(manifest: &Path, out: &Path, workers: u32) -> Vec<String> {
    [
        "run",
        "-q",
        "--manifest",
        manifest.to_str().unwrap(),
        "--segments",
        "../shared/datasets/radish-rm/l.map",
        "--scale",
        "10",
        "--workers",
        &workers.to_string(),
        "--out",
        out.to_str().unwrap(),
    ]
    .map(String::from)
    .to_vec()
}

/// Run `cmd` to its end, its output collected, but never hang a test run:
/// past `limit` it gets SIGINT, then SIGKILL after `grace`, and the test fails.
pub fn output_within(cmd: &mut Command, limit: Duration, grace: Duration) -> Output {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the command starts");
    let (mut so, mut se) = (child.stdout.take().unwrap(), child.stderr.take().unwrap());
    // Both pipes drained at once, so a chatty child never blocks on a full one.
    let o = std::thread::spawn(move || {
        let mut v = Vec::new();
        std::io::Read::read_to_end(&mut so, &mut v).ok();
        v
    });
    let e = std::thread::spawn(move || {
        let mut v = Vec::new();
        std::io::Read::read_to_end(&mut se, &mut v).ok();
        v
    });
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > limit {
            // SAFETY: plain syscall to our own child.
            unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
            std::thread::sleep(grace);
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "{cmd:?} hung for {limit:?}: {}",
                String::from_utf8_lossy(&e.join().unwrap())
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    Output {
        status,
        stdout: o.join().unwrap(),
        stderr: e.join().unwrap(),
    }
}
