//! The network a solver works on.
//!
//! Conventions follow the UAI format: a factor's table is stored row-major over
//! its scope with the **last** variable of the scope varying fastest. In a
//! Bayesian (or credal) network every factor is the CPT of the last variable of
//! its scope given the others (its parents).

use thiserror::Error;

/// Index of a variable in [`Network::variables`].
pub type VarId = usize;

/// Observed values: `(variable, value)` pairs.
pub type Evidence = Vec<(VarId, usize)>;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NetworkKind {
    /// Factors are CPTs, child last in scope (UAI `BAYES`).
    Bayes,
    /// Factors are arbitrary non-negative potentials (UAI `MARKOV`).
    Markov,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    pub name: String,
    pub cardinality: usize,
}

/// A factor's values: precise, or an interval per entry (credal networks).
#[derive(Debug, Clone, PartialEq)]
pub enum Table {
    Point(Vec<f64>),
    /// Lower and upper probability per entry; for a CPT each conditional
    /// distribution must admit a distribution inside the bounds.
    Interval {
        lower: Vec<f64>,
        upper: Vec<f64>,
    },
}

impl Table {
    pub fn len(&self) -> usize {
        match self {
            Table::Point(v) => v.len(),
            Table::Interval { lower, .. } => lower.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn is_credal(&self) -> bool {
        matches!(self, Table::Interval { .. })
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Factor {
    pub scope: Vec<VarId>,
    pub table: Table,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    pub kind: NetworkKind,
    pub variables: Vec<Variable>,
    pub factors: Vec<Factor>,
}

#[derive(Debug, Error, PartialEq)]
pub enum NetworkError {
    #[error("factor {factor}: scope names variable {var}, but the network has {count} variables")]
    UnknownVariable {
        factor: usize,
        var: VarId,
        count: usize,
    },
    #[error("factor {factor}: table has {got} entries, its scope needs {expected}")]
    TableSize {
        factor: usize,
        expected: usize,
        got: usize,
    },
    #[error("factor {factor}: entry {entry} is {value}, not a probability")]
    BadValue {
        factor: usize,
        entry: usize,
        value: f64,
    },
    #[error("variable {var} has cardinality 0")]
    ZeroCardinality { var: VarId },
}

impl Network {
    pub fn new(kind: NetworkKind) -> Self {
        Self {
            kind,
            variables: Vec::new(),
            factors: Vec::new(),
        }
    }

    pub fn add_variable(&mut self, name: impl Into<String>, cardinality: usize) -> VarId {
        self.variables.push(Variable {
            name: name.into(),
            cardinality,
        });
        self.variables.len() - 1
    }

    pub fn add_factor(&mut self, scope: Vec<VarId>, table: Table) -> usize {
        self.factors.push(Factor { scope, table });
        self.factors.len() - 1
    }

    pub fn is_credal(&self) -> bool {
        self.factors.iter().any(|f| f.table.is_credal())
    }

    /// Number of table entries a scope needs.
    /// The table size of `scope`, or `None` when it does not fit a `usize`.
    pub fn checked_table_size(&self, scope: &[VarId]) -> Option<usize> {
        scope
            .iter()
            .try_fold(1usize, |n, &v| n.checked_mul(self.variables[v].cardinality))
    }

    pub fn table_size(&self, scope: &[VarId]) -> usize {
        scope
            .iter()
            .map(|&v| self.variables[v].cardinality)
            .product()
    }

    /// Natural log of the product of all factors at a full assignment (for a
    /// Bayesian network, the log joint probability); `None` for credal tables
    /// or an assignment of the wrong length or out of range.
    pub fn log_value(&self, assignment: &[usize]) -> Option<f64> {
        if assignment.len() != self.variables.len()
            || assignment
                .iter()
                .zip(&self.variables)
                .any(|(&x, v)| x >= v.cardinality)
        {
            return None;
        }
        let mut total = 0.0;
        for f in &self.factors {
            let Table::Point(t) = &f.table else {
                return None;
            };
            let idx = f.scope.iter().fold(0, |acc, &v| {
                acc * self.variables[v].cardinality + assignment[v]
            });
            total += t.get(idx)?.ln();
        }
        Some(total)
    }

    /// Checks scopes, table sizes and values.
    pub fn validate(&self) -> Result<(), NetworkError> {
        for (v, var) in self.variables.iter().enumerate() {
            if var.cardinality == 0 {
                return Err(NetworkError::ZeroCardinality { var: v });
            }
        }
        for (i, f) in self.factors.iter().enumerate() {
            for &v in &f.scope {
                if v >= self.variables.len() {
                    return Err(NetworkError::UnknownVariable {
                        factor: i,
                        var: v,
                        count: self.variables.len(),
                    });
                }
            }
            // A scope too large to count has no table that could match it.
            let expected = self.checked_table_size(&f.scope).unwrap_or(usize::MAX);
            let check = |vals: &[f64]| -> Result<(), NetworkError> {
                if vals.len() != expected {
                    return Err(NetworkError::TableSize {
                        factor: i,
                        expected,
                        got: vals.len(),
                    });
                }
                for (e, &x) in vals.iter().enumerate() {
                    let ok = x.is_finite()
                        && x >= 0.0
                        && (self.kind == NetworkKind::Markov || x <= 1.0 + 1e-9);
                    if !ok {
                        return Err(NetworkError::BadValue {
                            factor: i,
                            entry: e,
                            value: x,
                        });
                    }
                }
                Ok(())
            };
            match &f.table {
                Table::Point(v) => check(v)?,
                Table::Interval { lower, upper } => {
                    check(lower)?;
                    check(upper)?;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validate_catches_wrong_table_sizes() {
        let mut n = Network::new(NetworkKind::Bayes);
        let a = n.add_variable("a", 2);
        let b = n.add_variable("b", 3);
        n.add_factor(vec![a], Table::Point(vec![0.4, 0.6]));
        n.add_factor(vec![a, b], Table::Point(vec![0.2; 5]));
        assert_eq!(
            n.validate(),
            Err(NetworkError::TableSize {
                factor: 1,
                expected: 6,
                got: 5
            })
        );
    }
}
