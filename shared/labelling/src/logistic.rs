//! A per-segment multinomial logistic regression: the non-collective
//! baseline. Each segment is a vector of continuous features (standardised
//! on the training data), its label the class; the weights minimise the
//! negative log-likelihood plus `‖W‖² / (2C)` (intercepts unpenalised, as
//! scikit-learn's `LogisticRegression(C)`), found by Newton's method with a
//! backtracking line search.

use features::{FeatureMap, RelationKind};
use geometry::Label;
use nalgebra::{DMatrix, DVector};

/// The features of one segment, in [`SegmentFeatureVector::NAMES`] order.
pub struct SegmentFeatureVector;

impl SegmentFeatureVector {
    /// Length enters as its log and as itself, and depth signed and as its
    /// size, as in the reference baseline of `../shared/tools/lr_baseline.py`:
    /// `a ln x + b x` can peak at a middle length (doors), which a linear
    /// term alone cannot.
    pub const NAMES: [&'static str; 20] = [
        "log_length",
        "length",
        "depth",
        "abs_depth",
        "has_depth",
        "angle_to_line",
        "angle_to_corridor",
        "has_corridor",
        "neighbours",
        "log_line_length",
        "in_line",
        "single_aligned",
        "sharp_turn",
        "start_line",
        "end_line",
        "n_neighbours",
        "n_aligned",
        "n_consecutive",
        "n_next_aligned",
        "n_previous_aligned",
    ];

    /// One row per segment of `features`.
    pub fn of_map(features: &FeatureMap) -> Vec<Vec<f64>> {
        let n = features.segments.len();
        let mut rel = vec![[0.0f64; 5]; n];
        for r in &features.relations {
            let k = match r.kind {
                RelationKind::Neighbours => 0,
                RelationKind::Aligned => 1,
                RelationKind::Consecutive => 2,
                RelationKind::NextAligned => 3,
                RelationKind::PreviousAligned => 4,
            };
            for s in [r.a, r.b] {
                if let Some(c) = rel.get_mut(s) {
                    c[k] += 1.0;
                }
            }
        }
        let flag = |b: bool| f64::from(u8::from(b));
        features
            .segments
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let line = f.line.and_then(|l| features.lines.get(l));
                let mut v = vec![
                    f.length.max(1e-3).ln(),
                    f.length,
                    f.depth.unwrap_or(0.0),
                    f.depth.unwrap_or(0.0).abs(),
                    flag(f.depth.is_some()),
                    f.angle_to_line.unwrap_or(0.0),
                    f.angle_to_corridor.unwrap_or(0.0),
                    flag(f.angle_to_corridor.is_some()),
                    f64::from(f.neighbours),
                    line.map_or(0.0, |l| l.length.max(1e-3).ln()),
                    flag(line.is_some()),
                    flag(f.single_aligned),
                    flag(f.sharp_turn),
                    flag(line.is_some_and(|l| l.start == i)),
                    flag(line.is_some_and(|l| l.end == i)),
                ];
                v.extend_from_slice(&rel[i]);
                v
            })
            .collect()
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LogisticError {
    #[error("no labelled training segment")]
    NoData,
    #[error("training rows have {got} features, the first has {want}")]
    Ragged { want: usize, got: usize },
    #[error("C = {0} must be a positive number")]
    BadC(f64),
    #[error("a feature value is not finite (row {row}, feature {feature})")]
    NotFinite { row: usize, feature: usize },
}

/// A fitted model: standardisation and weights (`K × (d + 1)`, the last
/// column the intercept).
#[derive(Debug, Clone)]
pub struct LogisticRegression {
    mean: Vec<f64>,
    scale: Vec<f64>,
    weights: DMatrix<f64>,
    /// Newton steps taken.
    pub iterations: usize,
}

const K: usize = 3;

fn softmax(z: &mut [f64]) {
    let m = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut s = 0.0;
    for x in z.iter_mut() {
        *x = (*x - m).exp();
        s += *x;
    }
    for x in z.iter_mut() {
        *x /= s;
    }
}

impl LogisticRegression {
    /// Fits on `rows` (features) with their `labels`.
    pub fn fit(rows: &[Vec<f64>], labels: &[Label], c: f64) -> Result<Self, LogisticError> {
        if !(c > 0.0 && c.is_finite()) {
            return Err(LogisticError::BadC(c));
        }
        let n = rows.len().min(labels.len());
        if n == 0 {
            return Err(LogisticError::NoData);
        }
        let d = rows[0].len();
        for (r, row) in rows.iter().enumerate().take(n) {
            if row.len() != d {
                return Err(LogisticError::Ragged {
                    want: d,
                    got: row.len(),
                });
            }
            if let Some(f) = row.iter().position(|x| !x.is_finite()) {
                return Err(LogisticError::NotFinite { row: r, feature: f });
            }
        }
        // Standardise; a constant feature keeps scale 1 (its weight is then
        // pushed to 0 by the penalty).
        let mut mean = vec![0.0; d];
        let mut scale = vec![0.0; d];
        for row in &rows[..n] {
            for j in 0..d {
                mean[j] += row[j] / n as f64;
            }
        }
        for row in &rows[..n] {
            for j in 0..d {
                scale[j] += (row[j] - mean[j]).powi(2) / n as f64;
            }
        }
        for s in &mut scale {
            *s = if *s > 1e-24 { s.sqrt() } else { 1.0 };
        }
        let p = d + 1;
        let x: Vec<Vec<f64>> = rows[..n]
            .iter()
            .map(|row| {
                let mut v: Vec<f64> = (0..d).map(|j| (row[j] - mean[j]) / scale[j]).collect();
                v.push(1.0);
                v
            })
            .collect();
        let y: Vec<usize> = labels[..n].iter().map(|l| l.index()).collect();
        let lambda = 1.0 / c;
        // Objective, gradient and Hessian over the flattened weights
        // (class-major: w[k * p + j]).
        let objective = |w: &DVector<f64>| -> f64 {
            let mut f = 0.0;
            for (xi, &yi) in x.iter().zip(&y) {
                let mut z: Vec<f64> = (0..K)
                    .map(|k| (0..p).map(|j| w[k * p + j] * xi[j]).sum())
                    .collect();
                let m = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let lse = m + z.iter().map(|v| (v - m).exp()).sum::<f64>().ln();
                f += lse - z[yi];
                z.clear();
            }
            for k in 0..K {
                for j in 0..d {
                    f += 0.5 * lambda * w[k * p + j].powi(2);
                }
            }
            f
        };
        let mut w = DVector::<f64>::zeros(K * p);
        let mut iterations = 0;
        for _ in 0..100 {
            iterations += 1;
            let mut g = DVector::<f64>::zeros(K * p);
            let mut h = DMatrix::<f64>::zeros(K * p, K * p);
            for (xi, &yi) in x.iter().zip(&y) {
                let mut pr: Vec<f64> = (0..K)
                    .map(|k| (0..p).map(|j| w[k * p + j] * xi[j]).sum())
                    .collect();
                softmax(&mut pr);
                for k in 0..K {
                    let r = pr[k] - f64::from(u8::from(k == yi));
                    for j in 0..p {
                        g[k * p + j] += r * xi[j];
                    }
                    for l in 0..K {
                        let c = pr[k] * (f64::from(u8::from(k == l)) - pr[l]);
                        if c == 0.0 {
                            continue;
                        }
                        for a in 0..p {
                            let ca = c * xi[a];
                            for b in 0..p {
                                h[(k * p + a, l * p + b)] += ca * xi[b];
                            }
                        }
                    }
                }
            }
            for k in 0..K {
                for j in 0..d {
                    g[k * p + j] += lambda * w[k * p + j];
                    h[(k * p + j, k * p + j)] += lambda;
                }
            }
            if g.amax() < 1e-9 {
                break;
            }
            // The softmax is invariant to a shift of all classes' intercepts,
            // so H is singular there: a tiny ridge keeps the solve defined.
            for i in 0..K * p {
                h[(i, i)] += 1e-10;
            }
            let step = match h.clone().cholesky() {
                Some(ch) => ch.solve(&g),
                None => g.clone(),
            };
            let f0 = objective(&w);
            let slope = g.dot(&step);
            let mut t = 1.0;
            loop {
                let cand = &w - &step * t;
                if objective(&cand) <= f0 - 1e-4 * t * slope || t < 1e-10 {
                    w = cand;
                    break;
                }
                t *= 0.5;
            }
        }
        Ok(Self {
            mean,
            scale,
            weights: DMatrix::from_row_slice(K, p, w.as_slice()),
            iterations,
        })
    }

    /// Class probabilities of one segment, in [`Label::ALL`] order.
    pub fn probabilities(&self, row: &[f64]) -> [f64; 3] {
        let d = self.mean.len();
        let mut z = [0.0; 3];
        for (k, zk) in z.iter_mut().enumerate() {
            *zk = self.weights[(k, d)];
            for j in 0..d {
                let v = row.get(j).copied().unwrap_or(self.mean[j]);
                *zk += self.weights[(k, j)] * (v - self.mean[j]) / self.scale[j];
            }
        }
        softmax(&mut z);
        z
    }

    /// The most probable label of one segment.
    pub fn predict(&self, row: &[f64]) -> Label {
        let p = self.probabilities(row);
        let best = (0..3).fold(0, |b, k| if p[k] > p[b] { k } else { b });
        Label::from_index(best).unwrap_or(Label::Other)
    }

    /// The weight of feature `j` for class `k` (on standardised features).
    pub fn weight(&self, k: usize, j: usize) -> f64 {
        self.weights[(k, j)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Three classes at three centres on a line, with noise.
    fn data(n: usize, seed: u64) -> (Vec<Vec<f64>>, Vec<Label>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut rows = Vec::new();
        let mut labels = Vec::new();
        for i in 0..n {
            let l = Label::ALL[i % 3];
            let c = [0.0, 3.0, -3.0][l.index()];
            rows.push(vec![
                c + rng.random_range(-2.0..2.0),
                rng.random_range(-1.0..1.0),
                100.0 * c + rng.random_range(-50.0..50.0),
            ]);
            labels.push(l);
        }
        (rows, labels)
    }

    /// At the optimum the gradient of the penalised likelihood is zero: the
    /// residuals of each class balance against its penalty. Checked in the
    /// original units, from the predictions alone.
    #[test]
    fn the_fit_satisfies_the_optimality_conditions() {
        let (rows, labels) = data(300, 1);
        let c = 0.7;
        let m = LogisticRegression::fit(&rows, &labels, c).unwrap();
        let d = rows[0].len();
        for k in 0..3 {
            // Intercept: sum of residuals is zero.
            let mut g0 = 0.0;
            let mut g = vec![0.0; d];
            for (r, l) in rows.iter().zip(&labels) {
                let res = m.probabilities(r)[k] - f64::from(u8::from(l.index() == k));
                g0 += res;
                for j in 0..d {
                    g[j] += res * (r[j] - m.mean[j]) / m.scale[j];
                }
            }
            assert!(g0.abs() < 1e-6, "intercept gradient {g0}");
            for j in 0..d {
                let total = g[j] + m.weight(k, j) / c;
                assert!(total.abs() < 1e-6, "class {k} feature {j}: {total}");
            }
        }
        assert!(m.iterations < 50);
    }

    #[test]
    fn it_learns_the_classes_and_ignores_units() {
        let (rows, labels) = data(300, 2);
        let m = LogisticRegression::fit(&rows, &labels, 1.0).unwrap();
        let (test, truth) = data(300, 3);
        let right = test
            .iter()
            .zip(&truth)
            .filter(|(r, l)| m.predict(r) == **l)
            .count();
        assert!(right > 280, "{right}/300");
        // Standardisation: the same data in other units, the same predictions.
        let scaled: Vec<Vec<f64>> = rows
            .iter()
            .map(|r| vec![r[0] * 1000.0, r[1], r[2] * 0.001])
            .collect();
        let ms = LogisticRegression::fit(&scaled, &labels, 1.0).unwrap();
        for r in &test {
            let rs = [r[0] * 1000.0, r[1], r[2] * 0.001];
            let (a, b) = (m.probabilities(r), ms.probabilities(&rs));
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 1e-6);
            }
        }
        // A stronger penalty shrinks the weights.
        let weak = LogisticRegression::fit(&rows, &labels, 0.01).unwrap();
        assert!(weak.weight(1, 0).abs() < m.weight(1, 0).abs());
    }

    #[test]
    fn bad_input_is_an_error() {
        let l = [Label::Door];
        assert_eq!(
            LogisticRegression::fit(&[], &[], 1.0).unwrap_err(),
            LogisticError::NoData
        );
        assert!(matches!(
            LogisticRegression::fit(&[vec![f64::NAN]], &l, 1.0),
            Err(LogisticError::NotFinite { row: 0, feature: 0 })
        ));
        assert!(matches!(
            LogisticRegression::fit(&[vec![1.0]], &l, 0.0),
            Err(LogisticError::BadC(_))
        ));
        assert!(matches!(
            LogisticRegression::fit(
                &[vec![1.0], vec![1.0, 2.0]],
                &[Label::Door, Label::Wall],
                1.0
            ),
            Err(LogisticError::Ragged { want: 1, got: 2 })
        ));
    }
}
