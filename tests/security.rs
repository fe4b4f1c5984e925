//! What a run creates is its user's only, and a manifest cannot smuggle in a
//! shell or a binary it did not declare.
//!
//! The service binaries must be built next to `lintel`
//! (`cargo build --release --workspace`, as the README's test command does).

mod common;
use common::text;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::Command;

fn lintel() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lintel"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c.env_remove("LINTEL_UMASK");
    c
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lintel-sec-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A small simulated building, classified end to end from its segment map.
fn classify_small_map(dir: &Path, umask: Option<&str>) -> PathBuf {
    let map = dir.join("map.csv");
    let o = lintel()
        .args([
            "simulate",
            "--corridors",
            "3",
            "--seed",
            "2",
            "--segments-out",
        ])
        .arg(&map)
        .output()
        .unwrap();
    assert!(o.status.success(), "simulate: {}", text(&o));
    let out = dir.join("out");
    let mut c = lintel();
    c.arg("run")
        .arg("--segments")
        .arg(&map)
        .args(["--workers", "1", "-q", "--out"])
        .arg(&out);
    if let Some(m) = umask {
        c.env("LINTEL_UMASK", m);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "run: {}", text(&o));
    std::fs::canonicalize(out.join("latest")).unwrap()
}

fn mode(p: &Path) -> u32 {
    std::fs::metadata(p).unwrap().permissions().mode() & 0o777
}

#[test]
fn run_outputs_are_readable_by_their_user_only() {
    let dir = tmp("private");
    let run = classify_small_map(&dir, None);
    let mut seen = 0;
    for e in std::fs::read_dir(&run).unwrap() {
        let p = e.unwrap().path();
        assert_eq!(
            mode(&p) & 0o077,
            0,
            "{} is open to others ({:o})",
            p.display(),
            mode(&p)
        );
        seen += 1;
    }
    for name in ["labels.json", "labels.csv", "map.png", "summary.json"] {
        assert!(run.join(name).is_file(), "{name} was written");
    }
    assert!(
        seen >= 8,
        "the run wrote its outputs and logs ({seen} files)"
    );
    assert_eq!(mode(&run) & 0o077, 0, "the run directory is private");
    let _ = std::fs::remove_dir_all(&dir);
}

/// iceoryx2's files of a run (its services' and nodes' descriptions) are
/// kept in a directory of this user's alone, and a run refuses one that
/// others may write to, naming it, before it starts a node.
#[test]
fn iceoryx2_run_files_stay_in_a_private_directory() {
    let dir = tmp("root");
    classify_small_map(&dir, None);
    let root = PathBuf::from(bus::ipc::root_dir());
    assert_eq!(mode(&root) & 0o077, 0, "{} is private", root.display());
    let open = dir.join("open-root");
    std::fs::create_dir(&open).unwrap();
    std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).unwrap();
    let o = lintel()
        .env(bus::ipc::ROOT_DIR_ENV, &open)
        .args(["run", "-q", "--out"])
        .arg(dir.join("out2"))
        .output()
        .unwrap();
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(
        t.contains(&open.display().to_string()) && t.contains("others may write"),
        "{t}"
    );
    assert!(!t.contains("panicked"), "{t}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn lintel_umask_opens_the_outputs_when_asked() {
    let dir = tmp("shared");
    let run = classify_small_map(&dir, Some("022"));
    assert_eq!(mode(&run.join("labels.json")), 0o644);
    assert_eq!(mode(&run), 0o755);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_lintel_umask_is_a_usage_error() {
    let o = lintel()
        .env("LINTEL_UMASK", "rw-r--r--")
        .args(["clean"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("LINTEL_UMASK"), "{}", text(&o));
}

#[test]
fn manifest_arguments_never_go_through_a_shell() {
    let dir = tmp("shell");
    let manifest = dir.join("echo.toml");
    std::fs::write(
        &manifest,
        r#"[graph]
name = "shell-free"
allow_external_binaries = true

[[node]]
id = "echo"
path = "/bin/echo"
args = ["$(touch made-by-a-shell)", "; touch made-by-a-shell-too", "`id`"]
"#,
    )
    .unwrap();
    let o = lintel()
        .current_dir(&dir)
        .args(["run", "--manifest", "echo.toml", "-q", "--out", "out"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(!dir.join("made-by-a-shell").exists());
    assert!(!dir.join("made-by-a-shell-too").exists());
    let log = std::fs::read_to_string(dir.join("out/latest/echo.log")).unwrap();
    assert_eq!(
        log.trim(),
        "$(touch made-by-a-shell) ; touch made-by-a-shell-too `id`",
        "each argument reached the binary verbatim"
    );
    // Allowed, but never silently.
    assert!(
        text(&o).contains("runs an external binary, /bin/echo"),
        "{}",
        text(&o)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_undeclared_external_binary_is_refused() {
    let dir = tmp("external");
    let manifest = dir.join("sh.toml");
    std::fs::write(
        &manifest,
        "[graph]\nname = \"sneaky\"\n\n[[node]]\nid = \"sh\"\npath = \"/bin/sh\"\nargs = [\"-c\", \"touch pwned\"]\n",
    )
    .unwrap();
    let o = lintel()
        .current_dir(&dir)
        .args(["run", "--manifest", "sh.toml", "-q", "--out", "out"])
        .output()
        .unwrap();
    assert_ne!(o.status.code(), Some(0), "{}", text(&o));
    assert!(!dir.join("pwned").exists(), "nothing ran");
    let t = text(&o);
    assert!(
        t.contains("sh.toml") && t.contains("allow_external_binaries"),
        "{t}"
    );
    // A service name cannot hide a path either.
    std::fs::write(
        &manifest,
        "[graph]\nname = \"sneaky\"\n\n[[node]]\nid = \"sh\"\nservice = \"../../../../bin/sh\"\n",
    )
    .unwrap();
    let o = lintel()
        .current_dir(&dir)
        .args(["run", "--manifest", "sh.toml", "-q", "--out", "out"])
        .output()
        .unwrap();
    assert_ne!(o.status.code(), Some(0), "{}", text(&o));
    assert!(text(&o).contains("sh.toml"), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_node_runs_on_the_cpus_its_manifest_gives() {
    let dir = tmp("cpus");
    std::fs::write(
        dir.join("pinned.toml"),
        r#"[graph]
name = "pinned"
allow_external_binaries = true

[[node]]
id = "where"
path = "/bin/grep"
args = ["Cpus_allowed_list", "/proc/self/status"]
cpus = [0]
"#,
    )
    .unwrap();
    let o = lintel()
        .current_dir(&dir)
        .args(["run", "--manifest", "pinned.toml", "-q", "--out", "out"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let log = std::fs::read_to_string(dir.join("out/latest/where.log")).unwrap();
    assert_eq!(
        log.trim(),
        "Cpus_allowed_list:\t0",
        "the kernel's own account of the node's CPUs"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
