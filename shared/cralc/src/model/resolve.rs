//! Binding names and gathering assessments into CPT rows.

use std::collections::HashMap;

use super::*;
use crate::error::{ErrorKind, ModelError, Span};
use crate::parse::{SpannedStmt, Stmt, SynBins, SynConcept, SynProb};

pub(super) struct Resolver<'a> {
    pub(super) o: Ontology,
    pub(super) errors: &'a mut Vec<ModelError>,
    /// Member-wise assessments `P(Member | D)`, gathered per (node, condition).
    pub(super) member_rows: Vec<(NodeId, Option<Concept>, Vec<Option<(Prob, Span)>>, Span)>,
    /// Dependency edges `node -> mentioned node`, with the statement place.
    pub(super) edges: Vec<(NodeId, NodeId, Span)>,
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

pub(super) fn resolve(stmts: &[SpannedStmt], errors: &mut Vec<ModelError>) -> Ontology {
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
