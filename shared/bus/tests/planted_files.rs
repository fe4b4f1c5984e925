//! Issue 20, defect 3: `restrict_run_files` followed a symbolic link planted
//! under a run's prefix in /dev/shm (root's run chmodded its target from 644
//! to 700). Planted names are refused, never followed.

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::Path;

fn mode(p: &Path) -> u32 {
    std::fs::metadata(p).unwrap().permissions().mode() & 0o777
}

fn prefix(tag: &str) -> String {
    format!("lintel_{}_{tag}_", std::process::id())
}

#[test]
fn a_planted_symlink_is_refused_and_its_target_left_alone() {
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("victim");
    std::fs::write(&target, "someone else's").unwrap();
    std::fs::set_permissions(&target, std::fs::Permissions::from_mode(0o644)).unwrap();
    let prefix = prefix("symlink");
    let link = Path::new("/dev/shm").join(format!("{prefix}global_mgmt"));
    let mine = Path::new("/dev/shm").join(format!("{prefix}mine"));
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink(&target, &link).unwrap();
    std::fs::write(&mine, "").unwrap();
    std::fs::set_permissions(&mine, std::fs::Permissions::from_mode(0o666)).unwrap();

    let r = bus::ipc::restrict_run_files(&prefix);
    let e = r.expect_err("a planted link is refused").to_string();
    assert!(
        e.contains(&format!("{} is a symbolic link", link.display())) && e.contains(&prefix),
        "{e}"
    );
    assert_eq!(mode(&target), 0o644, "the link's target was changed");
    // The run's own files are still made private.
    assert_eq!(mode(&mine), 0o600);

    assert_eq!(bus::ipc::remove_run_files(&prefix), 2);
    assert!(
        target.exists(),
        "removing the run's files removes the link, not its target"
    );
}

#[test]
fn another_users_file_or_a_fifo_under_the_prefix_is_refused() {
    let prefix = prefix("foreign");
    let fifo = Path::new("/dev/shm").join(format!("{prefix}fifo"));
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let mut expected = vec![format!("{} is not a regular file", fifo.display())];
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } == 0 {
        let theirs = Path::new("/dev/shm").join(format!("{prefix}theirs"));
        std::fs::write(&theirs, "").unwrap();
        std::os::unix::fs::chown(&theirs, Some(65534), Some(65534)).unwrap();
        assert_eq!(std::fs::metadata(&theirs).unwrap().uid(), 65534);
        expected.push(format!(
            "{} is owned by uid 65534, not by this user (0)",
            theirs.display()
        ));
    } else {
        eprintln!("not root: the foreign-owner case needs chown, skipped");
    }
    let e = bus::ipc::restrict_run_files(&prefix)
        .expect_err("refused")
        .to_string();
    for x in &expected {
        assert!(e.contains(x), "{e}\nlacks {x}");
    }
    bus::ipc::remove_run_files(&prefix);
}
