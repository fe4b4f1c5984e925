//! The resolved ontology: names bound, assessments gathered into CPT rows,
//! and every static check (names, sorts, intervals, coherence, acyclicity).

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use crate::error::{ErrorKind, ModelError, ModelErrors, Span};
use crate::parse::{parse_statements, SpannedStmt, Stmt, SynBins, SynConcept, SynProb};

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

/// The text of ontology file `path`: a regular file (not a device, a FIFO
/// or a directory: `include "/dev/zero"` would read forever) of at most
/// [`MAX_SOURCE_BYTES`], in UTF-8. The error is the reason, for
/// [`ErrorKind::Include`].
pub fn read_source(path: &Path) -> Result<String, String> {
    use std::io::Read;
    let not_regular = |m: &std::fs::Metadata| {
        let t = m.file_type();
        let what = if t.is_dir() {
            "a directory"
        } else {
            use std::os::unix::fs::FileTypeExt;
            if t.is_char_device() || t.is_block_device() {
                "a device"
            } else if t.is_fifo() {
                "a FIFO"
            } else if t.is_socket() {
                "a socket"
            } else {
                "a special file"
            }
        };
        format!("it is {what}, not a regular file")
    };
    // Checked before opening (opening a FIFO would block), and again on the
    // open file (the name may have changed in between).
    let m = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !m.is_file() {
        return Err(not_regular(&m));
    }
    let f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let m = f.metadata().map_err(|e| e.to_string())?;
    if !m.is_file() {
        return Err(not_regular(&m));
    }
    let too_big = || format!("it is larger than {} MiB", MAX_SOURCE_BYTES >> 20);
    if m.len() > MAX_SOURCE_BYTES {
        return Err(too_big());
    }
    let mut bytes = Vec::with_capacity(m.len() as usize);
    f.take(MAX_SOURCE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| e.to_string())?;
    if bytes.len() as u64 > MAX_SOURCE_BYTES {
        return Err(too_big());
    }
    String::from_utf8(bytes).map_err(|e| {
        format!(
            "it is not UTF-8 text (byte offset {})",
            e.utf8_error().valid_up_to()
        )
    })
}

/// Reads an ontology file (following `include`s relative to the including file) and checks it.
pub fn load_ontology(path: &Path) -> Result<Ontology, ModelErrors> {
    let mut b = Builder::default();
    let shown = path.display().to_string();
    match read_source(path) {
        Ok(src) => b.collect(
            &src,
            &shown,
            path.parent().map(Path::to_path_buf),
            Some(path.to_path_buf()),
        ),
        Err(reason) => b.errors.push(ModelError::new(
            Span {
                file: shown.clone(),
                line: 0,
                col: 0,
            },
            ErrorKind::Include {
                path: shown,
                reason,
            },
        )),
    }
    b.finish()
}

/// Parses and checks ontology text; `file` names it in errors, and
/// `include`s are resolved relative to the current directory.
pub fn parse_ontology(src: &str, file: &str) -> Result<Ontology, ModelErrors> {
    let mut b = Builder::default();
    b.collect(src, file, None, None);
    b.finish()
}

#[derive(Default)]
struct Builder {
    stmts: Vec<SpannedStmt>,
    errors: Vec<ModelError>,
    /// Files being read (an include of one of them is a cycle).
    on_stack: HashSet<PathBuf>,
    included: HashSet<PathBuf>,
}

/// One file being read: its statements still to take, where its includes
/// are resolved from, and its canonical name.
struct Frame {
    stmts: std::vec::IntoIter<SpannedStmt>,
    dir: Option<PathBuf>,
    canon: Option<PathBuf>,
}

impl Builder {
    /// The statements of `src` with every include replaced by the included
    /// file's, depth first, on an explicit stack (an include chain of any
    /// length cannot overflow the thread's stack).
    fn collect(&mut self, src: &str, file: &str, dir: Option<PathBuf>, me: Option<PathBuf>) {
        let mut stack = vec![self.open_frame(src, file, dir, me)];
        while let Some(top) = stack.last_mut() {
            let Some(s) = top.stmts.next() else {
                if let Some(c) = stack.pop().and_then(|f| f.canon) {
                    self.on_stack.remove(&c);
                }
                continue;
            };
            let Stmt::Include(rel) = &s.stmt else {
                self.stmts.push(s);
                continue;
            };
            let p = match &top.dir {
                Some(d) => d.join(rel),
                None => PathBuf::from(rel),
            };
            if let Some(c) = p.canonicalize().ok() {
                if self.on_stack.contains(&c) {
                    self.errors.push(ModelError::new(
                        s.span.clone(),
                        ErrorKind::Include {
                            path: rel.clone(),
                            reason: "it includes itself (include cycle)".into(),
                        },
                    ));
                    continue;
                }
                if self.included.contains(&c) {
                    continue; // already read once: a diamond, not a cycle
                }
            }
            match read_source(&p) {
                Ok(text) => {
                    let shown = p.display().to_string();
                    let frame =
                        self.open_frame(&text, &shown, p.parent().map(Path::to_path_buf), Some(p));
                    stack.push(frame);
                }
                Err(reason) => self.errors.push(ModelError::new(
                    s.span.clone(),
                    ErrorKind::Include {
                        path: rel.clone(),
                        reason,
                    },
                )),
            }
        }
    }

    fn open_frame(
        &mut self,
        src: &str,
        file: &str,
        dir: Option<PathBuf>,
        me: Option<PathBuf>,
    ) -> Frame {
        let canon = me.as_ref().and_then(|p| p.canonicalize().ok());
        if let Some(c) = &canon {
            self.on_stack.insert(c.clone());
            self.included.insert(c.clone());
        }
        let stmts = match parse_statements(src, file) {
            Ok(stmts) => stmts,
            Err(e) => {
                self.errors.push(e);
                Vec::new()
            }
        };
        Frame {
            stmts: stmts.into_iter(),
            dir,
            canon,
        }
    }

    fn finish(self) -> Result<Ontology, ModelErrors> {
        let mut errors = self.errors;
        let onto = resolve(&self.stmts, &mut errors);
        if errors.is_empty() {
            Ok(onto)
        } else {
            Err(ModelErrors(errors))
        }
    }
}

fn err(span: &Span, kind: ErrorKind) -> ModelError {
    ModelError::new(span.clone(), kind)
}

struct Resolver<'a> {
    o: Ontology,
    errors: &'a mut Vec<ModelError>,
    /// Member-wise assessments `P(Member | D)`, gathered per (node, condition).
    member_rows: Vec<(NodeId, Option<Concept>, Vec<Option<(Prob, Span)>>, Span)>,
    /// Dependency edges `node -> mentioned node`, with the statement place.
    edges: Vec<(NodeId, NodeId, Span)>,
}

impl Resolver<'_> {
    fn declare(&mut self, name: &str, span: &Span, r: NameRef) -> bool {
        if self.o.names.contains_key(name) {
            self.errors
                .push(err(span, ErrorKind::Duplicate(name.to_string())));
            false
        } else {
            self.o.names.insert(name.to_string(), r);
            true
        }
    }

    fn sort(&mut self, name: &(String, Span)) -> Option<SortId> {
        match self.o.names.get(&name.0) {
            Some(NameRef::Sort(s)) => Some(*s),
            _ => {
                self.errors.push(err(
                    &name.1,
                    ErrorKind::Undeclared {
                        name: name.0.clone(),
                        expected: "a sort",
                    },
                ));
                None
            }
        }
    }

    fn concept(&mut self, c: &SynConcept, sort: SortId) -> Option<Concept> {
        Some(match c {
            SynConcept::Top => Concept::Top,
            SynConcept::Bottom => Concept::Bottom,
            SynConcept::Name(n, sp) => {
                let (node, value) = match self.o.names.get(n) {
                    Some(NameRef::Node(id)) if self.o.nodes[*id].is_boolean() => (*id, 1),
                    Some(NameRef::Node(_)) => {
                        self.errors.push(err(
                            sp,
                            ErrorKind::Invalid(format!(
                                "'{n}' is a partition, not a concept: use one of its members"
                            )),
                        ));
                        return None;
                    }
                    Some(NameRef::Member(id, v)) => (*id, *v),
                    _ => {
                        self.errors.push(err(
                            sp,
                            ErrorKind::Undeclared {
                                name: n.clone(),
                                expected: "a concept",
                            },
                        ));
                        return None;
                    }
                };
                let ns = self.o.nodes[node].sort;
                if ns != sort {
                    self.errors.push(err(
                        sp,
                        ErrorKind::Sort(format!(
                            "'{n}' is a concept of sort {}, used where sort {} is expected",
                            self.o.sorts[ns], self.o.sorts[sort]
                        )),
                    ));
                    return None;
                }
                Concept::Atom { node, value }
            }
            SynConcept::Not(c) => Concept::Not(Box::new(self.concept(c, sort)?)),
            SynConcept::And(cs) | SynConcept::Or(cs) => {
                let mut v = Vec::new();
                let mut ok = true;
                for x in cs {
                    match self.concept(x, sort) {
                        Some(r) => v.push(r),
                        None => ok = false,
                    }
                }
                if !ok {
                    return None;
                }
                if matches!(c, SynConcept::And(_)) {
                    Concept::And(v)
                } else {
                    Concept::Or(v)
                }
            }
            SynConcept::Exists(r, sp, body) | SynConcept::Forall(r, sp, body) => {
                let role = match self.o.names.get(r) {
                    Some(NameRef::Role(id)) => *id,
                    _ => {
                        self.errors.push(err(
                            sp,
                            ErrorKind::Undeclared {
                                name: r.clone(),
                                expected: "a role",
                            },
                        ));
                        return None;
                    }
                };
                let (d, rg) = (self.o.roles[role].domain, self.o.roles[role].range);
                if d != sort {
                    self.errors.push(err(
                        sp,
                        ErrorKind::Sort(format!(
                            "role '{r}' starts at sort {}, used where sort {} is expected",
                            self.o.sorts[d], self.o.sorts[sort]
                        )),
                    ));
                    return None;
                }
                let b = Box::new(self.concept(body, rg)?);
                if matches!(c, SynConcept::Exists(..)) {
                    Concept::Exists(role, b)
                } else {
                    Concept::Forall(role, b)
                }
            }
        })
    }

    fn prob(&mut self, p: &(SynProb, Span)) -> Prob {
        match p.0 {
            SynProb::Learn => Prob::Learn,
            SynProb::Interval(lo, hi, ()) => {
                if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi && hi <= 1.0) {
                    self.errors
                        .push(err(&p.1, ErrorKind::BadInterval { lo, hi }));
                }
                Prob::Interval { lo, hi }
            }
        }
    }

    fn add_edges(&mut self, from: NodeId, c: &Concept, span: &Span) {
        let mut v = Vec::new();
        c.nodes(&mut v);
        for to in v {
            self.edges.push((from, to, span.clone()));
        }
    }

    fn push_row(&mut self, node: NodeId, row: Row) {
        if self.o.nodes[node]
            .rows
            .iter()
            .any(|r| r.condition == row.condition)
        {
            let what = if row.condition.is_some() {
                "with this condition"
            } else {
                "unconditionally"
            };
            self.errors.push(err(
                &row.span,
                ErrorKind::Incoherent(format!(
                    "'{}' is assessed twice {what}",
                    self.o.nodes[node].name
                )),
            ));
            return;
        }
        if let Some(c) = &row.condition {
            let c = c.clone();
            self.add_edges(node, &c, &row.span.clone());
        }
        self.o.nodes[node].rows.push(row);
    }

    fn statement(&mut self, s: &SpannedStmt) {
        match &s.stmt {
            Stmt::Include(_) => {}
            Stmt::Sort(names) => {
                for (n, sp) in names {
                    let id = self.o.sorts.len();
                    if self.declare(n, sp, NameRef::Sort(id)) {
                        self.o.sorts.push(n.clone());
                    }
                }
            }
            Stmt::Concept {
                names,
                sort,
                observed,
            } => {
                let Some(sort) = self.sort(sort) else { return };
                for (n, sp) in names {
                    self.new_node(
                        n,
                        sp,
                        sort,
                        NodeKind::Boolean,
                        vec!["false".into(), "true".into()],
                        *observed,
                    );
                }
            }
            Stmt::Partition {
                name,
                sort,
                members,
            } => {
                let Some(sort) = self.sort(sort) else { return };
                if members.len() < 2 {
                    self.errors.push(err(
                        &name.1,
                        ErrorKind::Invalid(format!(
                            "partition '{}' needs at least two members",
                            name.0
                        )),
                    ));
                    return;
                }
                let values = members.iter().map(|m| m.0.clone()).collect();
                if let Some(id) =
                    self.new_node(&name.0, &name.1, sort, NodeKind::Partition, values, false)
                {
                    for (i, (m, sp)) in members.iter().enumerate() {
                        self.declare(m, sp, NameRef::Member(id, i));
                    }
                }
            }
            Stmt::Feature {
                name,
                sort,
                attribute,
                bins,
                smooth,
            } => {
                let Some(sort) = self.sort(sort) else { return };
                let bins = match bins {
                    SynBins::Cuts(c) => Bins::Cuts(c.clone()),
                    SynBins::Auto(k) => Bins::Auto(*k),
                };
                let smooth = smooth.map(|(log, width)| Smoothing { log, width });
                let values: Vec<String> = (0..bins.count())
                    .map(|i| format!("{}_{i}", name.0))
                    .collect();
                let kind = NodeKind::Feature {
                    attribute: attribute.clone().unwrap_or_else(|| name.0.clone()),
                    bins,
                    smooth,
                };
                if let Some(id) = self.new_node(&name.0, &name.1, sort, kind, values.clone(), true)
                {
                    for (i, m) in values.iter().enumerate() {
                        self.declare(m, &name.1, NameRef::Member(id, i));
                    }
                }
            }
            Stmt::Role {
                name,
                domain,
                range,
                functional,
                observed,
            } => {
                let (Some(d), Some(r)) = (self.sort(domain), self.sort(range)) else {
                    return;
                };
                let id = self.o.roles.len();
                if self.declare(&name.0, &name.1, NameRef::Role(id)) {
                    self.o.roles.push(Role {
                        name: name.0.clone(),
                        domain: d,
                        range: r,
                        functional: *functional,
                        observed: *observed,
                        prior: None,
                        span: name.1.clone(),
                    });
                }
            }
            Stmt::Definition { name, body } | Stmt::Inclusion { name, body } => {
                let is_def = matches!(s.stmt, Stmt::Definition { .. });
                let node = match self.o.names.get(&name.0) {
                    Some(NameRef::Node(id)) if self.o.nodes[*id].is_boolean() => *id,
                    Some(_) => {
                        self.errors.push(err(&name.1, ErrorKind::Invalid(format!(
                            "only concept names (not partitions, members, features, roles or sorts) can be {}: '{}'",
                            if is_def { "defined" } else { "the left side of an inclusion" },
                            name.0
                        ))));
                        return;
                    }
                    None => {
                        self.errors.push(err(
                            &name.1,
                            ErrorKind::Undeclared {
                                name: name.0.clone(),
                                expected: "a concept",
                            },
                        ));
                        return;
                    }
                };
                let sort = self.o.nodes[node].sort;
                let Some(c) = self.concept(body, sort) else {
                    return;
                };
                self.add_edges(node, &c, &s.span);
                if is_def {
                    if self.o.nodes[node].definition.is_some() {
                        self.errors.push(err(
                            &s.span,
                            ErrorKind::Duplicate(format!("definition of {}", name.0)),
                        ));
                    }
                    self.o.nodes[node].definition = Some((c, s.span.clone()));
                } else {
                    self.o.nodes[node].inclusions.push((c, s.span.clone()));
                }
            }
            Stmt::Assessment {
                head,
                head_complex,
                cond,
                probs,
                tuple,
            } => {
                if *head_complex {
                    self.errors
                        .push(err(&head.1, ErrorKind::ConditionedNotName));
                    return;
                }
                let probs_r: Vec<Prob> = probs.iter().map(|p| self.prob(p)).collect();
                match self.o.names.get(&head.0).copied() {
                    Some(NameRef::Role(r)) => {
                        if cond.is_some() || *tuple {
                            self.errors.push(err(&head.1, ErrorKind::Invalid(format!(
                                "a role assessment is unconditional and has one probability: P({}) = p",
                                head.0
                            ))));
                            return;
                        }
                        if self.o.roles[r].prior.is_some() {
                            self.errors.push(err(
                                &s.span,
                                ErrorKind::Incoherent(format!(
                                    "role '{}' is assessed twice",
                                    head.0
                                )),
                            ));
                        }
                        self.o.roles[r].prior = Some((probs_r[0], s.span.clone()));
                    }
                    Some(NameRef::Node(node)) => {
                        let sort = self.o.nodes[node].sort;
                        let condition = match cond {
                            Some(c) => match self.concept(c, sort) {
                                Some(c) => Some(c),
                                None => return,
                            },
                            None => None,
                        };
                        let k = self.o.nodes[node].cardinality();
                        let probs = if self.o.nodes[node].is_boolean() {
                            if *tuple {
                                self.errors.push(err(
                                    &s.span,
                                    ErrorKind::Invalid(format!(
                                        "'{}' is a concept: give one probability, P({} | D) = p",
                                        head.0, head.0
                                    )),
                                ));
                                return;
                            }
                            vec![complement(probs_r[0]), probs_r[0]]
                        } else if !*tuple && probs_r == [Prob::Learn] {
                            vec![Prob::Learn; k]
                        } else if !*tuple || probs_r.len() != k {
                            self.errors.push(err(&s.span, ErrorKind::Invalid(format!(
                                "'{}' has {k} members, so its assessment needs {k} probabilities: P({} | D) = (p1, ..., p{k})",
                                head.0, head.0
                            ))));
                            return;
                        } else {
                            probs_r
                        };
                        self.push_row(
                            node,
                            Row {
                                condition,
                                probs,
                                span: s.span.clone(),
                            },
                        );
                    }
                    Some(NameRef::Member(node, value)) => {
                        if *tuple {
                            self.errors.push(err(
                                &s.span,
                                ErrorKind::Invalid(format!(
                                    "'{}' is one member: give one probability",
                                    head.0
                                )),
                            ));
                            return;
                        }
                        let sort = self.o.nodes[node].sort;
                        let condition = match cond {
                            Some(c) => match self.concept(c, sort) {
                                Some(c) => Some(c),
                                None => return,
                            },
                            None => None,
                        };
                        let k = self.o.nodes[node].cardinality();
                        let idx = match self
                            .member_rows
                            .iter()
                            .position(|m| m.0 == node && m.1 == condition)
                        {
                            Some(i) => i,
                            None => {
                                self.member_rows.push((
                                    node,
                                    condition,
                                    vec![None; k],
                                    s.span.clone(),
                                ));
                                self.member_rows.len() - 1
                            }
                        };
                        if self.member_rows[idx].2[value].is_some() {
                            self.errors.push(err(
                                &s.span,
                                ErrorKind::Incoherent(format!(
                                    "'{}' is assessed twice with this condition",
                                    head.0
                                )),
                            ));
                        }
                        self.member_rows[idx].2[value] = Some((probs_r[0], s.span.clone()));
                    }
                    Some(NameRef::Sort(_)) => {
                        self.errors.push(err(
                            &head.1,
                            ErrorKind::Invalid(format!(
                                "'{}' is a sort, not a concept or role",
                                head.0
                            )),
                        ));
                    }
                    None => self.errors.push(err(
                        &head.1,
                        ErrorKind::Undeclared {
                            name: head.0.clone(),
                            expected: "a concept, partition or role",
                        },
                    )),
                }
            }
        }
    }

    fn new_node(
        &mut self,
        name: &str,
        span: &Span,
        sort: SortId,
        kind: NodeKind,
        values: Vec<String>,
        observed: bool,
    ) -> Option<NodeId> {
        let id = self.o.nodes.len();
        if !self.declare(name, span, NameRef::Node(id)) {
            return None;
        }
        self.o.nodes.push(Node {
            name: name.to_string(),
            sort,
            kind,
            values,
            observed,
            definition: None,
            inclusions: Vec::new(),
            rows: Vec::new(),
            span: span.clone(),
        });
        Some(id)
    }

    /// Member-wise assessments become full rows; missing members get the
    /// bounds implied by the others.
    fn finish_member_rows(&mut self) {
        let rows = std::mem::take(&mut self.member_rows);
        for (node, condition, probs, span) in rows {
            let given: Vec<(f64, f64)> = probs.iter().flatten().map(|(p, _)| p.bounds()).collect();
            let any_learn = probs.iter().flatten().any(|(p, _)| *p == Prob::Learn);
            let missing = probs.iter().filter(|p| p.is_none()).count();
            let slo: f64 = given.iter().map(|g| g.0).sum();
            let shi: f64 = given.iter().map(|g| g.1).sum();
            let fill = if any_learn {
                Prob::Learn
            } else if missing == 1 {
                Prob::Interval {
                    lo: (1.0 - shi).clamp(0.0, 1.0),
                    hi: (1.0 - slo).clamp(0.0, 1.0),
                }
            } else {
                Prob::Interval {
                    lo: 0.0,
                    hi: (1.0 - slo).clamp(0.0, 1.0),
                }
            };
            let full: Vec<Prob> = probs
                .iter()
                .map(|p| p.as_ref().map(|x| x.0).unwrap_or(fill))
                .collect();
            self.push_row(
                node,
                Row {
                    condition,
                    probs: full,
                    span,
                },
            );
        }
    }

    fn check_coherence(&mut self) {
        for n in 0..self.o.nodes.len() {
            let node = &self.o.nodes[n];
            for row in &node.rows {
                let slo: f64 = row.probs.iter().map(|p| p.bounds().0).sum();
                let shi: f64 = row.probs.iter().map(|p| p.bounds().1).sum();
                if slo > 1.0 + 1e-9 {
                    self.errors.push(err(
                        &row.span,
                        ErrorKind::Incoherent(format!(
                            "the lower probabilities of the values of '{}' sum to {slo}, above 1",
                            node.name
                        )),
                    ));
                } else if shi < 1.0 - 1e-9 {
                    self.errors.push(err(
                        &row.span,
                        ErrorKind::Incoherent(format!(
                            "the upper probabilities of the values of '{}' sum to {shi}, below 1",
                            node.name
                        )),
                    ));
                }
            }
            if node.definition.is_some() && !node.rows.is_empty() {
                self.errors.push(err(
                    &node.rows[0].span,
                    ErrorKind::Incoherent(format!(
                        "'{}' is defined (≡) and also given probabilities",
                        node.name
                    )),
                ));
            }
            if node.definition.is_some() && !node.inclusions.is_empty() {
                self.errors.push(err(
                    &node.inclusions[0].1,
                    ErrorKind::Incoherent(format!(
                        "'{}' is defined (≡) and also has an inclusion (⊑)",
                        node.name
                    )),
                ));
            }
            if node.definition.is_none()
                && node.rows.is_empty()
                && node.inclusions.is_empty()
                && !node.observed
            {
                self.errors.push(err(
                    &node.span,
                    ErrorKind::Incoherent(format!(
                        "'{}' has neither a definition nor a probability assessment",
                        node.name
                    )),
                ));
            }
            if node.observed && node.definition.is_some() {
                self.errors.push(err(
                    &node.span,
                    ErrorKind::Invalid(format!(
                        "'{}' is observed, so it cannot be defined",
                        node.name
                    )),
                ));
            }
            if !node.rows.is_empty() {
                self.check_coverage(n);
            }
        }
        for r in &self.o.roles {
            if !r.observed && r.prior.is_none() {
                self.errors.push(err(
                    &r.span,
                    ErrorKind::Incoherent(format!(
                        "role '{}' is not observed, so it needs an assessment P({}) = p",
                        r.name, r.name
                    )),
                ));
            }
        }
    }

    /// The conditional rows of a partition must not overlap, and (without an
    /// unconditional row) must cover every case. Checked propositionally:
    /// named nodes are variables, quantified subconcepts opaque atoms.
    fn check_coverage(&mut self, n: NodeId) {
        let node = &self.o.nodes[n];
        // A plain concept is false where no assessment applies (CRALC convention).
        let has_default = node.is_boolean() || node.rows.iter().any(|r| r.condition.is_none());
        let conds: Vec<(&Concept, &Span)> = node
            .rows
            .iter()
            .filter_map(|r| r.condition.as_ref().map(|c| (c, &r.span)))
            .collect();
        let mut atoms = PropAtoms::default();
        atoms.collect(
            &Concept::And(conds.iter().map(|(c, _)| (*c).clone()).collect()),
            &self.o,
        );
        let total: usize = atoms.cards.iter().product();
        if total > 1 << 16 {
            return; // too many cases to enumerate; grounding still checks each CPT
        }
        let mut assign = vec![0usize; atoms.cards.len()];
        for _ in 0..total {
            let holding: Vec<usize> = (0..conds.len())
                .filter(|&i| atoms.eval(conds[i].0, &assign))
                .collect();
            if holding.len() > 1 {
                let (a, b) = (conds[holding[0]].1, conds[holding[1]].1);
                self.errors.push(err(b, ErrorKind::Incoherent(format!(
                    "the conditions of the assessments of '{}' at {a} and here overlap (both hold when {})",
                    node.name,
                    atoms.describe(&assign, &self.o)
                ))));
                return;
            }
            if holding.is_empty() && !has_default {
                self.errors.push(err(&node.rows[0].span, ErrorKind::Incoherent(format!(
                    "the assessments of '{}' do not cover the case {} (add a row for it or an unconditional P({}))",
                    node.name,
                    atoms.describe(&assign, &self.o),
                    node.name
                ))));
                return;
            }
            for (i, a) in assign.iter_mut().enumerate().rev() {
                *a += 1;
                if *a < atoms.cards[i] {
                    break;
                }
                *a = 0;
            }
        }
    }

    fn check_cycles(&mut self) {
        let n = self.o.nodes.len();
        let mut adj: Vec<Vec<(NodeId, Span)>> = vec![Vec::new(); n];
        for (a, b, s) in &self.edges {
            adj[*a].push((*b, s.clone()));
        }
        // 0 = unvisited, 1 = on stack, 2 = done
        let mut state = vec![0u8; n];
        let mut order = Vec::new();
        let mut found: Option<(Vec<NodeId>, Span)> = None;
        for start in 0..n {
            if state[start] != 0 || found.is_some() {
                continue;
            }
            let mut stack: Vec<(NodeId, usize)> = vec![(start, 0)];
            state[start] = 1;
            while let Some(&mut (v, ref mut i)) = stack.last_mut() {
                if *i < adj[v].len() {
                    let (w, ref sp) = adj[v][*i];
                    *i += 1;
                    if state[w] == 1 {
                        let pos = stack.iter().position(|(x, _)| *x == w).unwrap_or(0);
                        let mut cyc: Vec<NodeId> = stack[pos..].iter().map(|(x, _)| *x).collect();
                        cyc.push(w);
                        found = Some((cyc, sp.clone()));
                        break;
                    } else if state[w] == 0 {
                        state[w] = 1;
                        stack.push((w, 0));
                    }
                } else {
                    state[v] = 2;
                    order.push(v);
                    stack.pop();
                }
            }
        }
        if let Some((cyc, sp)) = found {
            let names: Vec<&str> = cyc.iter().map(|&x| self.o.nodes[x].name.as_str()).collect();
            self.errors
                .push(err(&sp, ErrorKind::Cycle(names.join(" → "))));
        } else {
            self.o.order = order;
        }
    }
}

fn complement(p: Prob) -> Prob {
    match p {
        Prob::Learn => Prob::Learn,
        Prob::Interval { lo, hi } => Prob::Interval {
            lo: 1.0 - hi,
            hi: 1.0 - lo,
        },
    }
}

/// Propositional abstraction of concepts for the static coverage check:
/// node values at the individual itself and at the filler of a chain of
/// functional roles are variables (with one "has a filler" atom per chain);
/// quantifiers over other roles are opaque atoms.
#[derive(Default)]
struct PropAtoms {
    nodes: Vec<(Vec<RoleId>, NodeId)>,
    fillers: Vec<Vec<RoleId>>,
    opaque: Vec<Concept>,
    /// Cardinality of each atom: nodes, then fillers, then opaque atoms.
    cards_nodes: Vec<usize>,
    cards: Vec<usize>,
}

impl PropAtoms {
    fn collect(&mut self, c: &Concept, o: &Ontology) {
        self.collect_at(c, o, &[]);
        self.cards = self.cards_nodes.clone();
        self.cards.extend(std::iter::repeat_n(
            2,
            self.fillers.len() + self.opaque.len(),
        ));
    }
    fn collect_at(&mut self, c: &Concept, o: &Ontology, path: &[RoleId]) {
        match c {
            Concept::Top | Concept::Bottom => {}
            Concept::Atom { node, .. } => {
                let key = (path.to_vec(), *node);
                if !self.nodes.contains(&key) {
                    self.nodes.push(key);
                    self.cards_nodes.push(o.nodes[*node].cardinality());
                }
            }
            Concept::Not(x) => self.collect_at(x, o, path),
            Concept::And(xs) | Concept::Or(xs) => {
                xs.iter().for_each(|x| self.collect_at(x, o, path))
            }
            Concept::Exists(r, b) | Concept::Forall(r, b) if o.roles[*r].functional => {
                let mut p = path.to_vec();
                p.push(*r);
                if !self.fillers.contains(&p) {
                    self.fillers.push(p.clone());
                }
                self.collect_at(b, o, &p);
            }
            Concept::Exists(..) | Concept::Forall(..) => {
                if path.is_empty() && !self.opaque.contains(c) {
                    self.opaque.push(c.clone());
                } else if !path.is_empty() {
                    // Nested under a functional chain: keep it opaque by its place.
                    let key = Concept::And(vec![
                        c.clone(),
                        Concept::Atom {
                            node: usize::MAX - path.len(),
                            value: path[0],
                        },
                    ]);
                    if !self.opaque.contains(&key) {
                        self.opaque.push(key);
                    }
                }
            }
        }
    }
    fn eval(&self, c: &Concept, a: &[usize]) -> bool {
        self.eval_at(c, a, &[])
    }
    fn eval_at(&self, c: &Concept, a: &[usize], path: &[RoleId]) -> bool {
        let nn = self.nodes.len();
        let nf = self.fillers.len();
        match c {
            Concept::Top => true,
            Concept::Bottom => false,
            Concept::Atom { node, value } => {
                let key = (path.to_vec(), *node);
                a[self.nodes.iter().position(|x| *x == key).unwrap()] == *value
            }
            Concept::Not(x) => !self.eval_at(x, a, path),
            Concept::And(xs) => xs.iter().all(|x| self.eval_at(x, a, path)),
            Concept::Or(xs) => xs.iter().any(|x| self.eval_at(x, a, path)),
            Concept::Exists(r, b) | Concept::Forall(r, b)
                if self.fillers.iter().any(|f| {
                    f.len() == path.len() + 1 && f.starts_with(path) && f.last() == Some(r)
                }) =>
            {
                let mut p = path.to_vec();
                p.push(*r);
                let has = a[nn + self.fillers.iter().position(|f| *f == p).unwrap()] == 1;
                let inner = self.eval_at(b, a, &p);
                if matches!(c, Concept::Exists(..)) {
                    has && inner
                } else {
                    !has || inner
                }
            }
            _ => {
                let key = if path.is_empty() {
                    c.clone()
                } else {
                    Concept::And(vec![
                        c.clone(),
                        Concept::Atom {
                            node: usize::MAX - path.len(),
                            value: path[0],
                        },
                    ])
                };
                a[nn + nf + self.opaque.iter().position(|x| *x == key).unwrap()] == 1
            }
        }
    }
    fn describe(&self, a: &[usize], o: &Ontology) -> String {
        let at = |path: &[RoleId]| -> String {
            if path.is_empty() {
                String::new()
            } else {
                format!(
                    " at the {}",
                    path.iter()
                        .map(|&r| o.roles[r].name.as_str())
                        .collect::<Vec<_>>()
                        .join(".")
                )
            }
        };
        let mut parts: Vec<String> = self
            .nodes
            .iter()
            .enumerate()
            .map(|(i, (path, n))| {
                let node = &o.nodes[*n];
                let s = if node.is_boolean() {
                    if a[i] == 1 {
                        node.name.clone()
                    } else {
                        format!("not {}", node.name)
                    }
                } else {
                    node.values[a[i]].clone()
                };
                format!("{s}{}", at(path))
            })
            .collect();
        for (j, c) in self.opaque.iter().enumerate() {
            let c = match c {
                Concept::And(v)
                    if v.len() == 2
                        && matches!(v[1], Concept::Atom { node, .. } if node > usize::MAX / 2) =>
                {
                    &v[0]
                }
                c => c,
            };
            let s = crate::print::concept_to_string(c, o);
            parts.push(if a[self.nodes.len() + self.fillers.len() + j] == 1 {
                s
            } else {
                format!("not ({s})")
            });
        }
        if parts.is_empty() {
            "(always)".into()
        } else {
            parts.join(" and ")
        }
    }
}

fn resolve(stmts: &[SpannedStmt], errors: &mut Vec<ModelError>) -> Ontology {
    let mut r = Resolver {
        o: Ontology {
            sorts: Vec::new(),
            nodes: Vec::new(),
            roles: Vec::new(),
            order: Vec::new(),
            names: HashMap::new(),
        },
        errors,
        member_rows: Vec::new(),
        edges: Vec::new(),
    };
    // Declarations first, so statements may refer to names declared later.
    let is_decl = |s: &Stmt| matches!(s, Stmt::Sort(_));
    let is_decl2 = |s: &Stmt| {
        matches!(
            s,
            Stmt::Concept { .. }
                | Stmt::Partition { .. }
                | Stmt::Feature { .. }
                | Stmt::Role { .. }
        )
    };
    for s in stmts.iter().filter(|s| is_decl(&s.stmt)) {
        r.statement(s);
    }
    for s in stmts.iter().filter(|s| is_decl2(&s.stmt)) {
        r.statement(s);
    }
    for s in stmts
        .iter()
        .filter(|s| !is_decl(&s.stmt) && !is_decl2(&s.stmt))
    {
        r.statement(s);
    }
    r.finish_member_rows();
    r.check_coherence();
    r.check_cycles();
    r.o
}
