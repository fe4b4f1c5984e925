//! TF lookups per second on one core: `map → odom → base_link → laser`
//! (map → odom at 2 Hz, odom → base_link at 40 Hz over 60 s, base_link →
//! laser static), at times spread over the recording so every lookup
//! interpolates. `cargo bench -p recordings --bench tf_lookup`.
//!
//! Plain `Instant` timing (as `mcap_throughput`): one warm-up, then the
//! median of the repeats.

use std::hint::black_box;
use std::time::{Duration, Instant};

use recordings::tf::{TfBuffer, Transform3};

const REPEATS: usize = 7;
const LOOKUPS: u64 = 2_000_000;

fn main() {
    let mut tf = TfBuffer::new();
    let s = 1_000_000_000u64;
    for i in 0..=120u64 {
        let t = i * s / 2;
        tf.set_dynamic(
            "map",
            "odom",
            t,
            Transform3::planar(0.01 * i as f64, 0.0, 0.001 * i as f64),
        );
    }
    for i in 0..=2400u64 {
        let t = i * s / 40;
        let a = i as f64 * 0.01;
        tf.set_dynamic(
            "odom",
            "base_link",
            t,
            Transform3::planar(a.cos() * 5.0, a.sin() * 5.0, a),
        );
    }
    tf.set_static("base_link", "laser", Transform3::planar(0.2, 0.0, 0.0));
    let span = 60 * s;
    let run = || {
        let mut acc = 0.0;
        for k in 0..LOOKUPS {
            // A stride prime to the span: times all over the recording.
            let t = (k * 7_919_993_137) % span;
            acc += tf
                .lookup(black_box("map"), black_box("laser"), black_box(t))
                .unwrap()
                .x;
        }
        black_box(acc);
    };
    run();
    let mut times: Vec<Duration> = (0..REPEATS)
        .map(|_| {
            let t = Instant::now();
            run();
            t.elapsed()
        })
        .collect();
    times.sort();
    let median = times[REPEATS / 2];
    println!(
        "tf lookup map → laser (3 links, 2 dynamic, {} samples): {:.2} M lookups/s ({:.0} ns each, median of {REPEATS} × {LOOKUPS})",
        tf.samples(),
        LOOKUPS as f64 / median.as_secs_f64() / 1e6,
        median.as_nanos() as f64 / LOOKUPS as f64
    );
}
