//! The resolved ontology: names bound, assessments gathered into CPT rows,
//! and every static check (names, sorts, intervals, coherence, acyclicity).
//!
//! `mod.rs` holds the ontology's types; `load` reads a model and its
//! includes; `resolve` binds names and gathers rows; `checks` holds the
//! static checks run on the resolved rows.

use std::collections::HashMap;

use crate::error::{ErrorKind, ModelError, Span};

pub type NodeId = usize;
pub type RoleId = usize;
pub type SortId = usize;

/// A concept over resolved names. `Atom { node, value }` holds at an
/// individual when the node (concept, partition or feature) takes `value`
/// there; a plain concept name `A` is `Atom { node: A, value: 1 }`.
#[derive(Debug, Clone, PartialEq)]
pub enum Concept {
    Top,
    Bottom,
    Atom { node: NodeId, value: usize },
    Not(Box<Concept>),
    And(Vec<Concept>),
    Or(Vec<Concept>),
    Exists(RoleId, Box<Concept>),
    Forall(RoleId, Box<Concept>),
}

impl Concept {
    /// Named nodes this concept mentions.
    pub fn nodes(&self, out: &mut Vec<NodeId>) {
        match self {
            Concept::Top | Concept::Bottom => {}
            Concept::Atom { node, .. } => out.push(*node),
            Concept::Not(c) | Concept::Exists(_, c) | Concept::Forall(_, c) => c.nodes(out),
            Concept::And(cs) | Concept::Or(cs) => cs.iter().for_each(|c| c.nodes(out)),
        }
    }
}

/// One probability: an interval (a point when `lo == hi`) or a parameter to learn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Prob {
    Interval { lo: f64, hi: f64 },
    Learn,
}

impl Prob {
    pub fn point(p: f64) -> Self {
        Prob::Interval { lo: p, hi: p }
    }
    /// Bounds, `[0, 1]` for a parameter still to learn.
    pub fn bounds(&self) -> (f64, f64) {
        match *self {
            Prob::Interval { lo, hi } => (lo, hi),
            Prob::Learn => (0.0, 1.0),
        }
    }
}

/// One row of a CPT: the distribution of the node's values (one `Prob` per
/// value; for a plain concept `[false, true]`) where `condition` holds.
/// `condition: None` is the unconditional assessment, used where no
/// conditional row holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub condition: Option<Concept>,
    pub probs: Vec<Prob>,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Bins {
    /// Increasing boundaries; `n` cuts make `n + 1` bins, bin `i` is
    /// `cuts[i-1] <= x < cuts[i]`.
    Cuts(Vec<f64>),
    /// `k` bins to be chosen from data by [`crate::learn_parameters`].
    Auto(usize),
}

impl Bins {
    pub fn count(&self) -> usize {
        match self {
            Bins::Cuts(c) => c.len() + 1,
            Bins::Auto(k) => *k,
        }
    }
    /// The bin of `x`, `None` while the bins are still to be learned.
    pub fn bin_of(&self, x: f64) -> Option<usize> {
        match self {
            Bins::Cuts(c) => Some(c.iter().take_while(|&&b| x >= b).count()),
            Bins::Auto(_) => None,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum NodeKind {
    /// A concept name: two values, `false` and `true`.
    Boolean,
    /// A disjoint, exhaustive partition of member concepts.
    Partition,
    /// A discretised numeric attribute: a partition `Name_0 .. Name_k` observed from the ABox.
    Feature {
        attribute: String,
        bins: Bins,
        /// How learning spreads each sample over the bins (`smooth ...`);
        /// `None` counts it in its own bin only.
        smooth: Option<Smoothing>,
    },
}

/// A Gaussian kernel that learning spreads each training value over the
/// bins with, so that a value just outside the range a class was seen in
/// keeps some probability for that class (a door 20 % wider than any door
/// of the training maps is still a door). `log`: the kernel is on the
/// natural logarithm of the value (for lengths: the same relative spread at
/// every size, and the same model in any unit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Smoothing {
    pub log: bool,
    /// Standard deviation of the kernel (in log units with `log`).
    pub width: f64,
}

/// A named random quantity per individual of a sort: a concept, a partition or a feature.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    pub name: String,
    pub sort: SortId,
    pub kind: NodeKind,
    /// Value names: `["false", "true"]` for a concept, the members for a partition.
    pub values: Vec<String>,
    /// Closed world: an individual without an assertion of the concept does not belong to it.
    pub observed: bool,
    pub definition: Option<(Concept, Span)>,
    pub inclusions: Vec<(Concept, Span)>,
    pub rows: Vec<Row>,
    pub span: Span,
}

impl Node {
    pub fn cardinality(&self) -> usize {
        self.values.len()
    }
    pub fn is_boolean(&self) -> bool {
        self.kind == NodeKind::Boolean
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Role {
    pub name: String,
    pub domain: SortId,
    pub range: SortId,
    pub functional: bool,
    /// Observed roles are given completely by the ABox (closed world) and
    /// get no variables; other roles get one variable per pair of individuals.
    pub observed: bool,
    pub prior: Option<(Prob, Span)>,
    pub span: Span,
}

/// What a name denotes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NameRef {
    Sort(SortId),
    Node(NodeId),
    Member(NodeId, usize),
    Role(RoleId),
}

/// A checked, acyclic CRALC ontology.
#[derive(Debug, Clone, PartialEq)]
pub struct Ontology {
    pub sorts: Vec<String>,
    pub nodes: Vec<Node>,
    pub roles: Vec<Role>,
    /// Nodes in an order where every node comes after the nodes it depends on.
    pub order: Vec<NodeId>,
    pub names: HashMap<String, NameRef>,
}

impl Ontology {
    pub fn lookup(&self, name: &str) -> Option<NameRef> {
        self.names.get(name).copied()
    }
    pub fn node_by_name(&self, name: &str) -> Option<NodeId> {
        match self.lookup(name)? {
            NameRef::Node(n) => Some(n),
            _ => None,
        }
    }
    pub fn role_by_name(&self, name: &str) -> Option<RoleId> {
        match self.lookup(name)? {
            NameRef::Role(r) => Some(r),
            _ => None,
        }
    }
    pub fn sort_by_name(&self, name: &str) -> Option<SortId> {
        match self.lookup(name)? {
            NameRef::Sort(s) => Some(s),
            _ => None,
        }
    }
    /// True when some assessment is an interval with `lo < hi` (a credal model).
    pub fn is_credal(&self) -> bool {
        let wide = |p: &Prob| matches!(p, Prob::Interval { lo, hi } if hi > lo);
        self.nodes
            .iter()
            .any(|n| !n.inclusions.is_empty() || n.rows.iter().any(|r| r.probs.iter().any(wide)))
            || self
                .roles
                .iter()
                .any(|r| r.prior.as_ref().is_some_and(|(p, _)| wide(p)))
    }
    /// True when some parameter is still `?` or some feature has `bins auto(k)`.
    pub fn has_unlearned(&self) -> bool {
        self.nodes.iter().any(|n| {
            n.rows.iter().any(|r| r.probs.contains(&Prob::Learn))
                || matches!(
                    n.kind,
                    NodeKind::Feature {
                        bins: Bins::Auto(_),
                        ..
                    }
                )
        }) || self
            .roles
            .iter()
            .any(|r| matches!(r.prior, Some((Prob::Learn, _))))
    }
    pub fn assessment_count(&self) -> usize {
        self.nodes
            .iter()
            .map(|n| n.rows.len() + n.inclusions.len())
            .sum::<usize>()
            + self.roles.iter().filter(|r| r.prior.is_some()).count()
    }
}

/// The largest ontology file read (the shipped models are about 5 KB).
pub const MAX_SOURCE_BYTES: u64 = 16 << 20;

mod checks;
mod load;
mod resolve;

pub use load::{load_ontology, parse_ontology, read_source};

fn err(span: &Span, kind: ErrorKind) -> ModelError {
    ModelError::new(span.clone(), kind)
}
