//! Grounding: an ontology and an ABox become a Bayesian (or credal) network
//! with one variable per node (concept, partition, feature) per individual
//! of its sort, one per pair of individuals for each non-observed role,
//! deterministic variables for definitions and quantified concepts, and the
//! ABox facts as evidence.

use inference::{Evidence, Network, NetworkKind, Table, VarId};

use crate::abox::{ABox, IndividualId};
use crate::facts::{resolve_facts, Facts, GroundError, IdMap};
use crate::model::{Concept, NodeId, Ontology, Prob, RoleId};
use crate::print::concept_to_unicode;

/// Deterministic variables get at most this many parents; larger Boolean
/// combinations (an ∃ over many neighbours) become chains of smaller ones.
pub const MAX_DETERMINISTIC_PARENTS: usize = 4;
/// Limit on the parents of a CPT variable.
pub const MAX_CPT_PARENTS: usize = 10;

/// How to ground.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GroundOptions {
    /// Fold every leaf (a node no other node's assessments, definition or
    /// inclusions mention: a feature, a relation between two segments'
    /// types) into a factor over its parents, with no variable, no evidence
    /// and no entry in `node_vars`: an observed leaf as its CPT's slice at
    /// the observed value, a hidden one (a feature the map has no value of)
    /// as its most probable value given the parents, since MAP maximises
    /// over it as over every hidden variable. MAP, its log-probability and
    /// the other variables' max-marginals are the full network's: the
    /// solver would eliminate these leaves in the same way, but the map
    /// workers would first ground millions of them. The network is then
    /// one of potentials ([`NetworkKind::Markov`]), so only a precise model
    /// is folded; a credal one is grounded whole.
    pub fold_leaves: bool,
}

/// A grounded network, its evidence, and where every ground atom lives.
#[derive(Debug, Clone)]
pub struct GroundNetwork {
    pub network: Network,
    pub evidence: Evidence,
    /// `(node, individual) -> variable`; the variable's values are the node's values.
    pub node_vars: IdMap<(NodeId, IndividualId), VarId>,
    /// `(role, subject, object) -> Boolean variable`, for non-observed roles.
    pub role_vars: IdMap<(RoleId, IndividualId, IndividualId), VarId>,
}

impl GroundNetwork {
    pub fn var(&self, node: NodeId, individual: IndividualId) -> Option<VarId> {
        self.node_vars.get(&(node, individual)).copied()
    }

    /// The value of `node` at every individual that has it, from a full
    /// assignment of the network (e.g. a MAP solution), in individual order.
    pub fn node_values(&self, node: NodeId, assignment: &[usize]) -> Vec<(IndividualId, usize)> {
        let mut v: Vec<(IndividualId, usize)> = self
            .node_vars
            .iter()
            .filter(|((n, _), _)| *n == node)
            .filter_map(|((_, i), &var)| assignment.get(var).map(|&val| (*i, val)))
            .collect();
        v.sort_unstable();
        v
    }
}

/// A Boolean test over network variables.
#[derive(Debug, Clone, PartialEq)]
enum G {
    Const(bool),
    /// Holds when the variable's value is in the bit mask.
    Test(VarId, u64),
    And(Vec<G>),
    Or(Vec<G>),
}

fn g_and(mut parts: Vec<G>) -> G {
    // Most conjunctions are already flat (tests of variables): keep the Vec.
    if parts.len() > 1 && parts.iter().all(|p| matches!(p, G::Test(..) | G::Or(_))) {
        return G::And(parts);
    }
    if parts.len() == 1 && !matches!(parts[0], G::Const(true)) {
        return parts.pop().unwrap();
    }
    let mut out = Vec::new();
    for p in parts {
        match p {
            G::Const(true) => {}
            G::Const(false) => return G::Const(false),
            G::And(xs) => out.extend(xs),
            x => out.push(x),
        }
    }
    match out.len() {
        0 => G::Const(true),
        1 => out.pop().unwrap(),
        _ => G::And(out),
    }
}

fn g_or(mut parts: Vec<G>) -> G {
    if parts.len() > 1 && parts.iter().all(|p| matches!(p, G::Test(..) | G::And(_))) {
        return G::Or(parts);
    }
    if parts.len() == 1 && !matches!(parts[0], G::Const(false)) {
        return parts.pop().unwrap();
    }
    let mut out = Vec::new();
    for p in parts {
        match p {
            G::Const(false) => {}
            G::Const(true) => return G::Const(true),
            G::Or(xs) => out.extend(xs),
            x => out.push(x),
        }
    }
    match out.len() {
        0 => G::Const(false),
        1 => out.pop().unwrap(),
        _ => G::Or(out),
    }
}

impl G {
    fn vars(&self, out: &mut Vec<VarId>) {
        match self {
            G::Const(_) => {}
            G::Test(v, _) => {
                if !out.contains(v) {
                    out.push(*v)
                }
            }
            G::And(xs) | G::Or(xs) => xs.iter().for_each(|x| x.vars(out)),
        }
    }
    fn var_list(&self) -> Vec<VarId> {
        let mut v = Vec::new();
        self.vars(&mut v);
        v.sort_unstable();
        v
    }
    fn eval(&self, value: &dyn Fn(VarId) -> usize) -> bool {
        match self {
            G::Const(b) => *b,
            G::Test(v, m) => m & (1u64 << value(*v)) != 0,
            G::And(xs) => xs.iter().all(|x| x.eval(value)),
            G::Or(xs) => xs.iter().any(|x| x.eval(value)),
        }
    }
}

struct Grounder<'a> {
    o: &'a Ontology,
    abox: &'a ABox,
    facts: Facts,
    net: Network,
    node_vars: IdMap<(NodeId, IndividualId), VarId>,
    role_vars: IdMap<(RoleId, IndividualId, IndividualId), VarId>,
    /// Quantified concepts grounded so far, by (concept label id, individual).
    memo: IdMap<(usize, IndividualId), G>,
    /// Concept (by address in the ontology) → id of its printed label; equal
    /// labels share one id, so textually equal concepts share their variables.
    concept_ids: IdMap<*const Concept, usize>,
    label_ids: IdMap<String, usize>,
    labels: Vec<String>,
    aux: usize,
    /// CPT by [`cpt_shape`].
    cpt_cache: IdMap<Vec<u64>, Table>,
    /// Scratch space for [`cpt_shape`]'s key (one per ground node otherwise).
    shape_key: Vec<u64>,
    /// Per node, its [`slots`] (computed on first use; `None` inside: the
    /// node has no template and is always grounded in full).
    templates: Vec<Option<Option<Vec<Slot>>>>,
    /// CPT by node and the order of its slots' variables.
    template_tables: IdMap<(NodeId, u64), Table>,
}

/// An atom a node's conditions read: `node` at the individual reached from
/// the node's own by following `path`, a chain of observed functional roles.
type Slot = (Vec<RoleId>, NodeId);

/// The slots of a node whose conditions read nothing else, in first-seen
/// order; `None` when the node must be grounded in full (a definition,
/// inclusions, a role that is not observed and functional, a quantifier
/// whose filler is not a single atom, or too many slots).
///
/// Such a node's CPT at an individual depends only on the order of its
/// slots' variables (grounding builds no variable of its own for it: each
/// quantifier over one filler of a functional role is a test of one
/// variable), so individuals with the same order share one table and their
/// conditions need not be grounded again. Pairs' relations and segments'
/// features are such nodes, and they are most of a map's nodes.
fn slots(o: &Ontology, id: NodeId) -> Option<Vec<Slot>> {
    // A concept that grounds to one test of one variable at the end of `path`.
    fn single(o: &Ontology, c: &Concept, path: &mut Vec<RoleId>, out: &mut Vec<Slot>) -> bool {
        match c {
            Concept::Atom { node, .. } => {
                if !out.iter().any(|(p, n)| p == path && n == node) {
                    out.push((path.clone(), *node));
                }
                true
            }
            Concept::Not(b) => single(o, b, path, out),
            Concept::Exists(r, b) | Concept::Forall(r, b) => {
                let role = &o.roles[*r];
                if !(role.observed && role.functional) {
                    return false;
                }
                path.push(*r);
                let ok = single(o, b, path, out);
                path.pop();
                ok
            }
            _ => false,
        }
    }
    // Boolean combinations of such concepts (they make no variables).
    fn walk(o: &Ontology, c: &Concept, out: &mut Vec<Slot>) -> bool {
        match c {
            Concept::Top | Concept::Bottom => true,
            Concept::And(bs) | Concept::Or(bs) => bs.iter().all(|b| walk(o, b, out)),
            Concept::Not(b) => walk(o, b, out),
            _ => single(o, c, &mut Vec::new(), out),
        }
    }
    let node = &o.nodes[id];
    if node.definition.is_some() || !node.inclusions.is_empty() {
        return None;
    }
    let mut out = Vec::new();
    for row in &node.rows {
        if let Some(c) = &row.condition {
            if !walk(o, c, &mut out) {
                return None;
            }
        }
    }
    // Positions are packed 4 bits each into the key; more would also need reduce.
    (out.len() <= MAX_CPT_PARENTS.min(15)).then_some(out)
}

/// What a node's CPT at one individual depends on: the node, its parents'
/// cardinalities, and its row conditions and inclusions with each variable
/// replaced by its place among the (sorted) parents.
fn cpt_shape(
    id: NodeId,
    parents: &[VarId],
    cards: &[usize],
    conds: &[Option<G>],
    incl: &G,
    key: &mut Vec<u64>,
) {
    fn encode(g: &G, parents: &[VarId], out: &mut Vec<u64>) {
        match g {
            G::Const(b) => out.extend([0, *b as u64]),
            G::Test(v, m) => {
                let at = parents
                    .binary_search(v)
                    .expect("a test's variable is a parent");
                out.extend([1, at as u64, *m]);
            }
            G::And(xs) | G::Or(xs) => {
                out.extend([if matches!(g, G::And(_)) { 2 } else { 3 }, xs.len() as u64]);
                xs.iter().for_each(|x| encode(x, parents, out));
            }
        }
    }
    key.clear();
    key.extend([id as u64, cards.len() as u64]);
    key.extend(cards.iter().map(|&c| c as u64));
    for c in conds {
        match c {
            None => key.push(4),
            Some(g) => encode(g, parents, key),
        }
    }
    encode(incl, parents, key);
}

/// Enumerates configurations of `cards` with the last position fastest (UAI order).
fn for_each_config(cards: &[usize], mut f: impl FnMut(&[usize])) {
    let total: usize = cards.iter().product();
    let mut a = vec![0usize; cards.len()];
    for _ in 0..total {
        f(&a);
        for i in (0..cards.len()).rev() {
            a[i] += 1;
            if a[i] < cards[i] {
                break;
            }
            a[i] = 0;
        }
    }
}

impl Grounder<'_> {
    fn card(&self, v: VarId) -> usize {
        self.net.variables[v].cardinality
    }

    fn not(&self, g: G) -> G {
        match g {
            G::Const(b) => G::Const(!b),
            G::Test(v, m) => G::Test(v, !m & ((1u64 << self.card(v)) - 1)),
            G::And(xs) => g_or(xs.into_iter().map(|x| self.not(x)).collect()),
            G::Or(xs) => g_and(xs.into_iter().map(|x| self.not(x)).collect()),
        }
    }

    /// A Boolean variable equal to `g` (whose variables must be few).
    fn deterministic(&mut self, name: String, g: &G) -> VarId {
        let parents = g.var_list();
        let cards: Vec<usize> = parents.iter().map(|&v| self.card(v)).collect();
        let mut table = Vec::with_capacity(2 * cards.iter().product::<usize>());
        for_each_config(&cards, |cfg| {
            let val = |v: VarId| cfg[parents.iter().position(|&p| p == v).unwrap()];
            let t = g.eval(&val);
            table.push(if t { 0.0 } else { 1.0 });
            table.push(if t { 1.0 } else { 0.0 });
        });
        let var = self.net.add_variable(name, 2);
        let mut scope = parents;
        scope.push(var);
        self.net.add_factor(scope, Table::Point(table));
        var
    }

    fn aux_name(&mut self, base: &str) -> String {
        self.aux += 1;
        format!("{base}#{}", self.aux)
    }

    /// Rewrites `g` so it mentions at most [`MAX_DETERMINISTIC_PARENTS`]
    /// variables, adding chains of auxiliary deterministic variables.
    fn reduce(&mut self, g: G, base: &str) -> G {
        if g.var_list().len() <= MAX_DETERMINISTIC_PARENTS {
            return g;
        }
        let (parts, is_and) = match g {
            G::And(xs) => (xs, true),
            G::Or(xs) => (xs, false),
            other => return other, // a Test or Const has at most one variable
        };
        let mut lits: Vec<G> = Vec::new();
        for p in parts {
            let p = self.reduce(p, base);
            if p.var_list().len() > 1 {
                let name = self.aux_name(base);
                let v = self.deterministic(name, &p);
                lits.push(G::Test(v, 2));
            } else {
                lits.push(p);
            }
        }
        let combine = |xs: Vec<G>| if is_and { g_and(xs) } else { g_or(xs) };
        // Chain: each link combines the previous link with up to K-1 more literals.
        let k = MAX_DETERMINISTIC_PARENTS;
        let mut acc: Option<G> = None;
        let mut rest = lits.into_iter().peekable();
        loop {
            let mut chunk: Vec<G> = acc.take().into_iter().collect();
            while chunk.len() < k {
                match rest.next() {
                    Some(x) => chunk.push(x),
                    None => break,
                }
            }
            let c = combine(chunk);
            if rest.peek().is_none() {
                return c;
            }
            let name = self.aux_name(base);
            let v = self.deterministic(name, &c);
            acc = Some(G::Test(v, 2));
        }
    }

    fn ind(&self, i: IndividualId) -> &str {
        &self.abox.individuals[i].name
    }

    fn role_var(&mut self, r: RoleId, x: IndividualId, y: IndividualId) -> VarId {
        self.role_vars[&(r, x, y)]
    }

    fn ground(&mut self, c: &Concept, x: IndividualId) -> G {
        match c {
            Concept::Top => G::Const(true),
            Concept::Bottom => G::Const(false),
            Concept::Atom { node, value } => G::Test(self.node_vars[&(*node, x)], 1u64 << value),
            Concept::Not(b) => {
                let g = self.ground(b, x);
                self.not(g)
            }
            Concept::And(bs) => {
                let v = bs.iter().map(|b| self.ground(b, x)).collect();
                g_and(v)
            }
            Concept::Or(bs) => {
                let v = bs.iter().map(|b| self.ground(b, x)).collect();
                g_or(v)
            }
            Concept::Exists(r, body) | Concept::Forall(r, body) => {
                let exists = matches!(c, Concept::Exists(..));
                // Printing a concept is costly: once per concept, not per individual.
                let cid = match self.concept_ids.get(&(c as *const Concept)) {
                    Some(&id) => id,
                    None => {
                        let text = concept_to_unicode(c, self.o);
                        let next = self.labels.len();
                        let id = *self.label_ids.entry(text.clone()).or_insert(next);
                        if id == next {
                            self.labels.push(text);
                        }
                        self.concept_ids.insert(c as *const Concept, id);
                        id
                    }
                };
                if let Some(g) = self.memo.get(&(cid, x)) {
                    return g.clone();
                }
                let role = &self.o.roles[*r];
                let mut terms = Vec::new();
                if role.observed {
                    for y in self.facts.successors(*r, x).to_vec() {
                        terms.push(self.ground(body, y));
                    }
                } else {
                    for y in self.facts.by_sort[role.range].clone() {
                        let rv = self.role_var(*r, x, y);
                        let b = self.ground(body, y);
                        terms.push(if exists {
                            g_and(vec![G::Test(rv, 2), b])
                        } else {
                            g_or(vec![G::Test(rv, 1), b])
                        });
                    }
                }
                let g = if exists { g_or(terms) } else { g_and(terms) };
                // A constant, or a test of one variable (∃ over one filler
                // of a functional role), needs no variable of its own.
                let out = if matches!(g, G::Const(_) | G::Test(..)) {
                    g
                } else {
                    let label = format!("{}({})", self.labels[cid], self.ind(x));
                    let g = self.reduce(g, &label);
                    let v = self.deterministic(label, &g);
                    G::Test(v, 2)
                };
                self.memo.insert((cid, x), out.clone());
                out
            }
        }
    }

    /// Grounds `id` at `x`: its variable, or with `fold` a factor over
    /// its parents only and `None`.
    fn ground_node(
        &mut self,
        id: NodeId,
        x: IndividualId,
        fold: Option<Fold>,
    ) -> Result<Option<VarId>, GroundError> {
        let node = &self.o.nodes[id];
        // Names only for the variables made (reduce's chains name theirs from it).
        let abox = self.abox;
        let name = || format!("{}({})", node.name, abox.individuals[x].name);
        if let Some((d, _)) = &node.definition {
            let name = name();
            let g = self.ground(d, x);
            let g = self.reduce(g, &name);
            let v = self.deterministic(name, &g);
            self.node_vars.insert((id, x), v);
            return Ok(Some(v));
        }
        let k = node.cardinality();
        let templated = self.template_key(id, x);
        if let Some((parents, key)) = &templated {
            if let Some(t) = self.template_tables.get(key) {
                let table = t.clone();
                return Ok(self.emit(id, x, parents.clone(), table, k, fold));
            }
        }
        let mut conds: Vec<Option<G>> = Vec::new();
        for row in &node.rows {
            if row.probs.contains(&Prob::Learn) {
                return Err(GroundError::Unlearned(format!(
                    "an assessment of '{}' at {}",
                    node.name, row.span
                )));
            }
            conds.push(row.condition.as_ref().map(|c| self.ground(c, x)));
        }
        let incl: Vec<G> = node
            .inclusions
            .iter()
            .map(|(c, _)| self.ground(c, x))
            .collect();
        let mut incl = g_and(incl);
        let count = |conds: &[Option<G>], incl: &G| {
            let mut v = Vec::new();
            conds.iter().flatten().for_each(|g| g.vars(&mut v));
            incl.vars(&mut v);
            v.len()
        };
        if count(&conds, &incl) > MAX_CPT_PARENTS {
            let name = name();
            for c in conds.iter_mut().flatten() {
                if c.var_list().len() > 1 {
                    let g = self.reduce(c.clone(), &name);
                    let an = self.aux_name(&name);
                    *c = G::Test(self.deterministic(an, &g), 2);
                }
            }
            if incl.var_list().len() > 1 {
                let g = self.reduce(incl.clone(), &name);
                let an = self.aux_name(&name);
                incl = G::Test(self.deterministic(an, &g), 2);
            }
            let n = count(&conds, &incl);
            if n > MAX_CPT_PARENTS {
                return Err(GroundError::TooManyParents {
                    node: node.name.clone(),
                    individual: self.ind(x).to_string(),
                    count: n,
                    limit: MAX_CPT_PARENTS,
                });
            }
        }
        let mut parents = Vec::new();
        conds.iter().flatten().for_each(|g| g.vars(&mut parents));
        incl.vars(&mut parents);
        parents.sort_unstable();
        let cards: Vec<usize> = parents.iter().map(|&v| self.card(v)).collect();
        // Individuals of one node whose conditions have the same shape over
        // their parents (every pair's `Neighbour`, say) share one table.
        let mut shape = std::mem::take(&mut self.shape_key);
        cpt_shape(id, &parents, &cards, &conds, &incl, &mut shape);
        let cached = self.cpt_cache.get(shape.as_slice()).cloned();
        self.shape_key = shape;
        let table = if let Some(t) = cached {
            t
        } else {
            let default = node.rows.iter().position(|r| r.condition.is_none());
            let mut lower = Vec::new();
            let mut upper = Vec::new();
            let mut failure = None;
            for_each_config(&cards, |cfg| {
                let val = |v: VarId| cfg[parents.iter().position(|&p| p == v).unwrap()];
                // The first row whose condition holds, and whether another does too.
                let mut first = None;
                let mut several = false;
                for (i, c) in conds.iter().enumerate() {
                    if c.as_ref().is_some_and(|g| g.eval(&val)) {
                        if first.is_some() {
                            several = true;
                            break;
                        }
                        first = Some(i);
                    }
                }
                let row = match (first, several) {
                    (None, _) => default,
                    (Some(i), false) => Some(i),
                    (Some(i), true) => {
                        failure.get_or_insert(GroundError::Overlap {
                            node: node.name.clone(),
                            individual: self.ind(x).to_string(),
                        });
                        Some(i)
                    }
                };
                let forced_false = node.is_boolean() && !incl.eval(&val);
                match row {
                    _ if forced_false => {
                        lower.extend([1.0, 0.0]);
                        upper.extend([1.0, 0.0]);
                    }
                    Some(r) => {
                        for p in &node.rows[r].probs {
                            let (lo, hi) = p.bounds();
                            lower.push(lo);
                            upper.push(hi);
                        }
                    }
                    None if node.rows.is_empty() && !node.inclusions.is_empty() => {
                        // `C ⊑ D` alone: C is possible where D holds, with unknown probability.
                        lower.extend([0.0, 0.0]);
                        upper.extend([1.0, 1.0]);
                    }
                    None if node.rows.is_empty() => {
                        // Observed without a model: uniform (evidence fixes it).
                        lower.extend(std::iter::repeat_n(1.0 / k as f64, k));
                        upper.extend(std::iter::repeat_n(1.0 / k as f64, k));
                    }
                    None if node.is_boolean() => {
                        lower.extend([1.0, 0.0]);
                        upper.extend([1.0, 0.0]);
                    }
                    None => {
                        failure.get_or_insert(GroundError::Uncovered {
                            node: node.name.clone(),
                            individual: self.ind(x).to_string(),
                        });
                        lower.extend(std::iter::repeat_n(1.0 / k as f64, k));
                        upper.extend(std::iter::repeat_n(1.0 / k as f64, k));
                    }
                }
            });
            if let Some(e) = failure {
                return Err(e);
            }
            let table = if lower == upper {
                Table::Point(lower)
            } else {
                Table::Interval { lower, upper }
            };
            self.cpt_cache.insert(self.shape_key.clone(), table.clone());
            table
        };
        if let Some((slot_parents, key)) = templated {
            // The template's variables are the full grounding's (checked,
            // as a guard); individuals with this order of them share the table.
            if slot_parents == parents {
                self.template_tables.insert(key, table.clone());
            }
        }
        Ok(self.emit(id, x, parents, table, k, fold))
    }

    /// The variables of `id`'s slots at `x`, sorted, and the table key of
    /// their order; `None` when the node has no template or a slot cannot
    /// be followed at `x` (a role without its one filler).
    fn template_key(&mut self, id: NodeId, x: IndividualId) -> Option<(Vec<VarId>, (NodeId, u64))> {
        if self.templates[id].is_none() {
            self.templates[id] = Some(slots(self.o, id));
        }
        let slots = self.templates[id].as_ref().unwrap().as_ref()?;
        let mut vars = Vec::with_capacity(slots.len());
        for (path, node) in slots {
            let mut y = x;
            for &r in path {
                match self.facts.successors(r, y) {
                    [only] => y = *only,
                    _ => return None,
                }
            }
            vars.push(*self.node_vars.get(&(*node, y))?);
        }
        let mut parents = vars.clone();
        parents.sort_unstable();
        parents.dedup();
        if parents.len() != vars.len() {
            return None; // two slots on one variable: the full grounding merges them
        }
        let order = vars.iter().fold(0u64, |acc, v| {
            acc << 4 | parents.binary_search(v).expect("a slot's variable") as u64
        });
        Some((parents, (id, order)))
    }

    /// `id` at `x` with its CPT over `parents`: a variable, or with
    /// `fold` a factor of the parents only and no variable.
    fn emit(
        &mut self,
        id: NodeId,
        x: IndividualId,
        parents: Vec<VarId>,
        table: Table,
        k: usize,
        fold: Option<Fold>,
    ) -> Option<VarId> {
        if let (Some(fold), Table::Point(t)) = (fold, &table) {
            // The child is last in the table's order: k entries per
            // configuration of the parents.
            let folded: Vec<f64> = match fold {
                Fold::Observed(val) => t.iter().skip(val).step_by(k).copied().collect(),
                Fold::Maximised => t
                    .chunks_exact(k)
                    .map(|row| row.iter().copied().fold(f64::NEG_INFINITY, f64::max))
                    .collect(),
            };
            self.net.add_factor(parents, Table::Point(folded));
            return None;
        }
        let name = format!("{}({})", self.o.nodes[id].name, self.ind(x));
        let v = self.net.add_variable(name, k);
        let mut scope = parents;
        scope.push(v);
        self.net.add_factor(scope, table);
        self.node_vars.insert((id, x), v);
        Some(v)
    }
}

/// Grounds `onto` over the individuals of `abox` (see the module docs).
pub fn ground_ontology(onto: &Ontology, abox: &ABox) -> Result<GroundNetwork, GroundError> {
    ground_ontology_with(onto, abox, &GroundOptions::default())
}

/// How a leaf is folded into a factor over its parents.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fold {
    /// Observed: the CPT's slice at its value.
    Observed(usize),
    /// Hidden (a feature the map has no value of): the most probable value
    /// per configuration of the parents, which is what MAP's elimination
    /// of the leaf computes.
    Maximised,
}

/// The nodes no other node's assessments, definition or inclusions mention.
fn leaf_nodes(onto: &Ontology) -> Vec<bool> {
    let mut leaf = vec![true; onto.nodes.len()];
    let mut seen = Vec::new();
    for (id, n) in onto.nodes.iter().enumerate() {
        seen.clear();
        n.definition.iter().for_each(|(c, _)| c.nodes(&mut seen));
        n.inclusions.iter().for_each(|(c, _)| c.nodes(&mut seen));
        n.rows
            .iter()
            .filter_map(|r| r.condition.as_ref())
            .for_each(|c| c.nodes(&mut seen));
        for &m in &seen {
            if m != id {
                leaf[m] = false;
            }
        }
    }
    leaf
}

/// [`ground_ontology`] with options.
pub fn ground_ontology_with(
    onto: &Ontology,
    abox: &ABox,
    opts: &GroundOptions,
) -> Result<GroundNetwork, GroundError> {
    let folding = opts.fold_leaves && !onto.is_credal();
    let leaf = if folding {
        leaf_nodes(onto)
    } else {
        vec![false; onto.nodes.len()]
    };
    let facts = resolve_facts(onto, abox)?;
    let mut g = Grounder {
        o: onto,
        abox,
        facts,
        net: Network::new(NetworkKind::Bayes),
        node_vars: IdMap::default(),
        role_vars: IdMap::default(),
        memo: IdMap::default(),
        concept_ids: IdMap::default(),
        label_ids: IdMap::default(),
        labels: Vec::new(),
        aux: 0,
        cpt_cache: Default::default(),
        shape_key: Vec::new(),
        templates: vec![None; onto.nodes.len()],
        template_tables: IdMap::default(),
    };
    let mut evidence = Evidence::new();
    for (r, role) in onto.roles.iter().enumerate() {
        if role.observed {
            continue;
        }
        let (lo, hi) = match role.prior {
            Some((Prob::Interval { lo, hi }, _)) => (lo, hi),
            Some((Prob::Learn, _)) => {
                return Err(GroundError::Unlearned(format!("P({})", role.name)))
            }
            None => (0.0, 1.0),
        };
        for x in g.facts.by_sort[role.domain].clone() {
            for y in g.facts.by_sort[role.range].clone() {
                let v = g
                    .net
                    .add_variable(format!("{}({},{})", role.name, g.ind(x), g.ind(y)), 2);
                let table = if lo == hi {
                    Table::Point(vec![1.0 - lo, lo])
                } else {
                    Table::Interval {
                        lower: vec![1.0 - hi, lo],
                        upper: vec![1.0 - lo, hi],
                    }
                };
                g.net.add_factor(vec![v], table);
                g.role_vars.insert((r, x, y), v);
                if g.facts.pairs[r].contains(&(x, y)) {
                    evidence.push((v, 1));
                }
            }
        }
    }
    for &id in &onto.order {
        let definition = onto.nodes[id].definition.is_some();
        for x in g.facts.by_sort[onto.nodes[id].sort].clone() {
            let value = g.facts.values.get(&(id, x)).copied();
            let fold = (leaf[id] && !definition).then_some(match value {
                Some(v) => Fold::Observed(v),
                None => Fold::Maximised,
            });
            if let Some(var) = g.ground_node(id, x, fold)? {
                if let Some(val) = value {
                    evidence.push((var, val));
                }
            }
        }
    }
    if folding {
        g.net.kind = NetworkKind::Markov;
    }
    Ok(GroundNetwork {
        network: g.net,
        evidence,
        node_vars: g.node_vars,
        role_vars: g.role_vars,
    })
}

impl GroundNetwork {
    /// A precise copy: every interval CPT replaced by the centres of its
    /// intervals, renormalised per conditional distribution (for solvers
    /// and files that take Bayesian networks only).
    pub fn precise_at_centre(&self) -> Network {
        let mut net = self.network.clone();
        for f in &mut net.factors {
            if let Table::Interval { lower, upper } = &f.table {
                let k = net.variables[*f.scope.last().unwrap()].cardinality;
                let mut v: Vec<f64> = lower
                    .iter()
                    .zip(upper)
                    .map(|(l, u)| 0.5 * (l + u))
                    .collect();
                for row in v.chunks_mut(k) {
                    let s: f64 = row.iter().sum();
                    if s > 0.0 {
                        row.iter_mut().for_each(|x| *x /= s);
                    }
                }
                f.table = Table::Point(v);
            }
        }
        net
    }
}
