//! The scan reader's replay clock (issue 20, defect 4).

use stages::scan_reader::replay_times;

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
