//! The static checks of a resolved ontology: coherence of its intervals,
//! coverage of its rows, acyclicity.

use super::resolve::Resolver;
use super::*;
use crate::error::{ErrorKind, Span};

impl Resolver<'_> {
    pub(super) fn check_coherence(&mut self) {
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
    pub(super) fn check_coverage(&mut self, n: NodeId) {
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

    pub(super) fn check_cycles(&mut self) {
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
