//! The harness of lintel's fuzz targets (property tests over garbled and
//! random inputs). Each target runs a fixed number of cases in the normal
//! test suite; `PROPTEST_CASES=N` runs N of each for a longer search, and
//! every target prints `fuzz <name>: N inputs`, so a log says how much was
//! tried.

use std::fmt::Debug;
use std::sync::atomic::{AtomicU64, Ordering};

use proptest::strategy::Strategy;
use proptest::test_runner::{Config, TestRunner};

/// `default`, or `PROPTEST_CASES` when it is set to a number.
pub fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Runs `check` (which panics on a broken property) on [`cases`] inputs of
/// `strategy`, shrinking a failing one, and prints how many were tried.
pub fn fuzz<S: Strategy>(name: &str, default_cases: u32, strategy: S, check: impl Fn(S::Value))
where
    S::Value: Debug,
{
    fuzz_reporting(name, default_cases, strategy, check, |_| String::new());
}

/// As [`fuzz`], with `note(inputs tried)` added to the printed line.
pub fn fuzz_reporting<S: Strategy>(
    name: &str,
    default_cases: u32,
    strategy: S,
    check: impl Fn(S::Value),
    note: impl Fn(u64) -> String,
) where
    S::Value: Debug,
{
    let tried = AtomicU64::new(0);
    let mut runner = TestRunner::new(Config {
        cases: cases(default_cases),
        failure_persistence: None,
        ..Config::default()
    });
    let result = runner.run(&strategy, |v| {
        tried.fetch_add(1, Ordering::Relaxed);
        check(v);
        Ok(())
    });
    let n = tried.load(Ordering::Relaxed);
    eprintln!("fuzz {name}: {n} inputs{}", note(n));
    if let Err(e) = result {
        panic!("{name}: {e}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn every_case_is_tried_and_a_broken_property_fails_the_target() {
        let seen = AtomicU64::new(0);
        fuzz("count", 17, any::<u8>(), |_| {
            seen.fetch_add(1, Ordering::Relaxed);
        });
        // PROPTEST_CASES may be set for a longer run; then that many.
        assert_eq!(seen.load(Ordering::Relaxed), u64::from(cases(17)));
        let failed = std::panic::catch_unwind(|| {
            fuzz("broken", 50, 0u32..1000, |v| assert!(v < 10, "too big"));
        });
        assert!(failed.is_err());
    }
}
