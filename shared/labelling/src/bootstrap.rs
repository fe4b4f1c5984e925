//! Percentile bootstrap over segments.
//!
//! Each map's segments are resampled with replacement (maps are kept: a
//! resample of the four radish-rm maps is four resampled maps), so the
//! intervals of the pooled accuracy, the mean of per-map accuracies and the
//! worst map come from the same resamples. A seed makes them reproducible.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A point estimate with its 95 % percentile interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    pub estimate: f64,
    pub lo: f64,
    pub hi: f64,
}

impl Interval {
    /// `"92.1 [89.0, 95.0]"`, in percent.
    pub fn percent(&self) -> String {
        format!(
            "{:.1} [{:.1}, {:.1}]",
            100.0 * self.estimate,
            100.0 * self.lo,
            100.0 * self.hi
        )
    }
}

/// For each map, for each scored segment: right (`true`) or wrong under
/// each of two labellings `a` and `b` (e.g. the collective model and the
/// per-segment baseline), on the same segments.
#[derive(Debug, Clone, Default)]
pub struct PairedScores {
    pub maps: Vec<Vec<(bool, bool)>>,
}

/// Intervals of one labelling over the maps.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    pub per_map: Vec<Interval>,
    pub pooled: Interval,
    pub mean: Interval,
    /// The lowest per-map accuracy (which map it is may change between
    /// resamples; the interval is of the value).
    pub worst: Interval,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q * (sorted.len() - 1) as f64;
    let (i, f) = (pos.floor() as usize, pos.fract());
    if i + 1 < sorted.len() {
        sorted[i] * (1.0 - f) + sorted[i + 1] * f
    } else {
        sorted[i]
    }
}

fn interval(estimate: f64, mut draws: Vec<f64>) -> Interval {
    draws.sort_by(f64::total_cmp);
    Interval {
        estimate,
        lo: percentile(&draws, 0.025),
        hi: percentile(&draws, 0.975),
    }
}

/// Accuracy figures of `right[m][i]` (segment `i` of map `m` labelled right).
fn figures(right: &[Vec<bool>]) -> (Vec<f64>, f64, f64, f64) {
    let acc = |v: &Vec<bool>| {
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().filter(|&&r| r).count() as f64 / v.len() as f64
        }
    };
    let per: Vec<f64> = right.iter().map(acc).collect();
    let n: usize = right.iter().map(Vec::len).sum();
    let ok: usize = right.iter().map(|v| v.iter().filter(|&&r| r).count()).sum();
    let pooled = if n == 0 {
        f64::NAN
    } else {
        ok as f64 / n as f64
    };
    let scored: Vec<f64> = per.iter().copied().filter(|x| !x.is_nan()).collect();
    let mean = scored.iter().sum::<f64>() / scored.len().max(1) as f64;
    let worst = scored.iter().copied().fold(f64::INFINITY, f64::min);
    (per, pooled, mean, worst)
}

/// Resamples of `right` (each map's segments drawn with replacement).
fn resample(right: &[Vec<bool>], rng: &mut ChaCha8Rng) -> Vec<Vec<bool>> {
    right
        .iter()
        .map(|v| {
            (0..v.len())
                .map(|_| v[rng.random_range(0..v.len())])
                .collect()
        })
        .collect()
}

/// Accuracy per map, pooled, mean of maps and worst map, with percentile
/// intervals from `rounds` resamples.
pub fn summarise(right: &[Vec<bool>], rounds: usize, seed: u64) -> Summary {
    let (per, pooled, mean, worst) = figures(right);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut d_per = vec![Vec::with_capacity(rounds); right.len()];
    let (mut d_pooled, mut d_mean, mut d_worst) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..rounds {
        let (p, po, me, wo) = figures(&resample(right, &mut rng));
        for (d, x) in d_per.iter_mut().zip(p) {
            d.push(x);
        }
        d_pooled.push(po);
        d_mean.push(me);
        d_worst.push(wo);
    }
    Summary {
        per_map: per
            .iter()
            .zip(d_per)
            .map(|(&e, d)| interval(e, d))
            .collect(),
        pooled: interval(pooled, d_pooled),
        mean: interval(mean, d_mean),
        worst: interval(worst, d_worst),
    }
}

impl PairedScores {
    /// The pooled accuracy of `a` minus that of `b`, with a paired
    /// percentile interval (the same segments resampled for both).
    pub fn pooled_difference(&self, rounds: usize, seed: u64) -> Interval {
        let diff = |maps: &[Vec<(bool, bool)>]| {
            let n: usize = maps.iter().map(Vec::len).sum();
            let d: i64 = maps
                .iter()
                .flatten()
                .map(|&(a, b)| i64::from(a) - i64::from(b))
                .sum();
            d as f64 / n.max(1) as f64
        };
        let estimate = diff(&self.maps);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let draws = (0..rounds)
            .map(|_| {
                let r: Vec<Vec<(bool, bool)>> = self
                    .maps
                    .iter()
                    .map(|v| {
                        (0..v.len())
                            .map(|_| v[rng.random_range(0..v.len())])
                            .collect()
                    })
                    .collect();
                diff(&r)
            })
            .collect();
        interval(estimate, draws)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(n: usize, right: usize) -> Vec<bool> {
        (0..n).map(|i| i < right).collect()
    }

    #[test]
    fn figures_and_intervals_cover_the_estimates() {
        let maps = vec![map(100, 90), map(50, 40), map(200, 190)];
        let s = summarise(&maps, 2000, 7);
        assert!((s.per_map[0].estimate - 0.9).abs() < 1e-12);
        assert!((s.pooled.estimate - 320.0 / 350.0).abs() < 1e-12);
        assert!((s.mean.estimate - (0.9 + 0.8 + 0.95) / 3.0).abs() < 1e-12);
        assert!((s.worst.estimate - 0.8).abs() < 1e-12);
        for i in [s.pooled, s.mean, s.per_map[1]] {
            assert!(i.lo < i.estimate && i.estimate < i.hi, "{i:?}");
        }
        // Binomial: 40/50 has a standard error of 5.7 points, so the 95 %
        // interval is about ±11 points wide.
        let w = s.per_map[1].hi - s.per_map[1].lo;
        assert!((0.17..0.28).contains(&w), "{w}");
        // The worst of three resampled maps is biased low against its
        // estimate, never above the best map.
        assert!(s.worst.hi <= 0.95 + 1e-12);
        // Reproducible with the seed.
        assert_eq!(summarise(&maps, 2000, 7), s);
    }

    #[test]
    fn a_perfect_map_has_a_point_interval() {
        let s = summarise(&[map(30, 30)], 500, 1);
        assert_eq!((s.pooled.lo, s.pooled.hi), (1.0, 1.0));
    }

    #[test]
    fn a_paired_difference_sees_what_separate_intervals_hide() {
        // a is right wherever b is, and on 6 more of 300 segments: the
        // separate intervals overlap widely, the paired one excludes 0.
        let v: Vec<(bool, bool)> = (0..300).map(|i| (i < 276, i < 270)).collect();
        let p = PairedScores { maps: vec![v] };
        let d = p.pooled_difference(2000, 3);
        assert!((d.estimate - 0.02).abs() < 1e-12);
        assert!(d.lo > 0.0, "{d:?}");
        // And when they disagree both ways equally, the interval holds 0.
        let w: Vec<(bool, bool)> = (0..300).map(|i| (i % 10 != 0, i % 10 != 1)).collect();
        let d = PairedScores { maps: vec![w] }.pooled_difference(2000, 3);
        assert!(d.lo < 0.0 && d.hi > 0.0, "{d:?}");
    }
}
