//! The replay clock and the scan reader's topic flags (`recordings::replay`).

use recordings::replay::replay_times;

#[test]
fn replay_times_keep_log_order_on_a_clock_that_never_goes_back() {
    // Forward steps are kept; a step back becomes the median forward step.
    assert_eq!(
        replay_times(&[100, 110, 120, 100, 110, 130]),
        (vec![0, 10, 20, 30, 40, 60], 1)
    );
    // Every stamp going back: no forward step, so no pause at all.
    assert_eq!(replay_times(&[30, 20, 10]), (vec![0, 0, 0], 2));
    assert_eq!(replay_times(&[]), (vec![], 0));
    assert_eq!(replay_times(&[u64::MAX, 0, u64::MAX]).0.len(), 3);
}

#[test]
fn the_typical_step_is_within_two_percent_of_the_median_in_bounded_memory() {
    use recordings::replay::StepSurvey;
    // A 10 Hz laser with jitter of ±3 ms, and some long gaps.
    let mut survey = StepSurvey::default();
    let mut steps = Vec::new();
    let mut t = 1_000_000_000u64;
    let mut x = 12345u64;
    for i in 0..200_000u64 {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let jitter = (x >> 33) % 6_000_000;
        let step = if i % 1000 == 999 {
            5_000_000_000
        } else {
            97_000_000 + jitter
        };
        t += step;
        steps.push(step);
        survey.add(t);
    }
    steps.sort_unstable();
    let exact = steps[steps.len() / 2] as f64;
    let typical = survey.typical() as f64;
    assert!(
        (typical - exact).abs() / exact < 0.02,
        "{typical} vs {exact}"
    );
    assert_eq!(survey.scans, 200_000);
    assert_eq!(survey.backward, 0);
    assert!(survey.buckets() <= 64 * 2, "{} buckets", survey.buckets());
}

#[test]
fn tf_static_follows_remap_like_tf() {
    let t = recordings::replay::topics(&[
        "/robot/tf:=/tf".to_string(),
        "/robot/tf_static:=/tf_static".to_string(),
    ])
    .unwrap();
    assert_eq!(
        (t.tf.as_str(), t.tf_static.as_str()),
        ("/robot/tf", "/robot/tf_static")
    );
    assert_eq!(t.scan, "/scan");
    let e = recordings::replay::topics(&["/a:=/odom".to_string()]).unwrap_err();
    assert!(e.to_string().contains("/tf_static"), "{e}");
}
