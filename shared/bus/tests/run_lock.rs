//! Issue 20, defect 1: a run is alive while its launcher holds the flock of
//! its lock file, in whatever PID namespace anyone looks from.

#[test]
fn the_lock_tells_a_live_run_from_a_dead_one() {
    let prefix = format!("lintel_{}_locktest_", std::process::id());
    assert_eq!(
        bus::ipc::run_is_alive(&prefix),
        None,
        "no lock file: unknown"
    );
    let lock = bus::ipc::RunLock::acquire(&prefix).unwrap();
    assert_eq!(bus::ipc::run_is_alive(&prefix), Some(true));
    assert!(!bus::ipc::stale_run_prefixes().contains(&prefix));
    // A second run cannot take the same prefix.
    assert!(bus::ipc::RunLock::acquire(&prefix).is_err());
    drop(lock);
    assert_eq!(
        bus::ipc::run_is_alive(&prefix),
        Some(false),
        "lock file left, lock free: dead"
    );
    assert!(bus::ipc::stale_run_prefixes().contains(&prefix));
    assert_eq!(bus::ipc::remove_run_files(&prefix), 1);
    assert_eq!(bus::ipc::run_is_alive(&prefix), None);
}
