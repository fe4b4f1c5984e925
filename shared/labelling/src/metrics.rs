//! Scores of a labelled map against its ground truth.

use geometry::Label;
use serde::Serialize;

/// Confusion counts: `matrix[truth][predicted]`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Confusion {
    pub matrix: [[u64; 3]; 3],
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ClassScores {
    pub precision: f64,
    pub recall: f64,
    pub f1: f64,
    pub support: u64,
}

impl Confusion {
    pub fn add(&mut self, truth: Label, predicted: Label) {
        self.matrix[truth.index()][predicted.index()] += 1;
    }

    pub fn total(&self) -> u64 {
        self.matrix.iter().flatten().sum()
    }

    pub fn correct(&self) -> u64 {
        (0..3).map(|i| self.matrix[i][i]).sum()
    }

    pub fn accuracy(&self) -> f64 {
        let t = self.total();
        if t == 0 {
            0.0
        } else {
            self.correct() as f64 / t as f64
        }
    }

    pub fn class(&self, label: Label) -> ClassScores {
        let i = label.index();
        let tp = self.matrix[i][i] as f64;
        let predicted: u64 = (0..3).map(|t| self.matrix[t][i]).sum();
        let support: u64 = self.matrix[i].iter().sum();
        let precision = if predicted == 0 {
            0.0
        } else {
            tp / predicted as f64
        };
        let recall = if support == 0 {
            0.0
        } else {
            tp / support as f64
        };
        let f1 = if precision + recall == 0.0 {
            0.0
        } else {
            2.0 * precision * recall / (precision + recall)
        };
        ClassScores {
            precision,
            recall,
            f1,
            support,
        }
    }

    pub fn merge(&mut self, other: &Confusion) {
        for t in 0..3 {
            for p in 0..3 {
                self.matrix[t][p] += other.matrix[t][p];
            }
        }
    }

    /// A small table for the terminal.
    pub fn render(&self) -> String {
        let mut s = String::new();
        s.push_str("               predicted\n");
        s.push_str("  truth      door   wall  other   recall\n");
        for t in Label::ALL {
            let row = self.matrix[t.index()];
            let c = self.class(t);
            s.push_str(&format!(
                "  {:<6} {:>7}{:>7}{:>7}   {:>5.1}%\n",
                t.as_str(),
                row[0],
                row[1],
                row[2],
                100.0 * c.recall
            ));
        }
        s.push_str("  precision");
        for p in Label::ALL {
            s.push_str(&format!("{:>6.1}%", 100.0 * self.class(p).precision));
        }
        s.push('\n');
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scores_from_counts() {
        let mut c = Confusion::default();
        c.add(Label::Door, Label::Door);
        c.add(Label::Door, Label::Wall);
        c.add(Label::Wall, Label::Wall);
        c.add(Label::Other, Label::Other);
        assert_eq!(c.total(), 4);
        assert!((c.accuracy() - 0.75).abs() < 1e-12);
        let d = c.class(Label::Door);
        assert_eq!(d.precision, 1.0);
        assert_eq!(d.recall, 0.5);
        let w = c.class(Label::Wall);
        assert_eq!(w.precision, 0.5);
        assert!(c.render().contains("door"));
    }
}
