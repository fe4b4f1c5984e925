//! An ABox resolved against an ontology: individuals per sort, observed
//! values of nodes, and the related individuals of every role.

use std::collections::HashMap;

use crate::abox::{ABox, IndividualId};
use crate::model::{NameRef, NodeId, NodeKind, Ontology};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GroundError {
    #[error("individual '{individual}' has sort '{sort}', which the ontology does not declare")]
    UnknownSort { individual: String, sort: String },
    #[error("concept assertion {index} ('{name}({individual})'): '{name}' is not a concept or partition member of the ontology")]
    UnknownConcept {
        index: usize,
        name: String,
        individual: String,
    },
    #[error("role assertion {index} ('{name}({subject}, {object})'): '{name}' is not a role of the ontology")]
    UnknownRole {
        index: usize,
        name: String,
        subject: String,
        object: String,
    },
    #[error("assertion {index} names individual number {id}, but the ABox has {count}")]
    NoSuchIndividual {
        index: usize,
        id: usize,
        count: usize,
    },
    #[error("{what}: individual '{individual}' has sort '{actual}', expected '{expected}'")]
    WrongSort {
        what: String,
        individual: String,
        actual: String,
        expected: String,
    },
    #[error("conflicting assertions about '{node}' of '{individual}'")]
    Conflict { node: String, individual: String },
    #[error("'not {member}({individual})': negated partition members cannot be observed; assert the member that holds")]
    NegatedMember { member: String, individual: String },
    #[error("functional role '{role}' relates '{individual}' to more than one individual")]
    Functional { role: String, individual: String },
    #[error("attribute '{attribute}' of '{individual}' is {value}, not a finite number")]
    BadAttribute {
        attribute: String,
        individual: String,
        value: f64,
    },
    #[error("the model still has parameters to learn ({0}); run `lintel train` first")]
    Unlearned(String),
    #[error("no assessment of '{node}' applies to '{individual}' in some case, and it has no unconditional one")]
    Uncovered { node: String, individual: String },
    #[error(
        "two assessments of '{node}' apply to '{individual}' at once (their conditions overlap)"
    )]
    Overlap { node: String, individual: String },
    #[error("the CPT of '{node}' at '{individual}' would have {count} parents (limit {limit}); simplify the conditions")]
    TooManyParents {
        node: String,
        individual: String,
        count: usize,
        limit: usize,
    },
}

/// Hash maps and sets keyed by ids (node, individual and concept ids):
/// rustc-hash's Fx hash, since SipHash's flood resistance is not needed for
/// keys the program makes itself, and hashing was a large part of grounding
/// one partition.
pub type IdMap<K, V> = rustc_hash::FxHashMap<K, V>;
pub type IdSet<K> = rustc_hash::FxHashSet<K>;

pub(crate) struct Facts {
    pub by_sort: Vec<Vec<IndividualId>>,
    pub values: IdMap<(NodeId, IndividualId), usize>,
    /// Per role, the related individuals of each subject (asserted pairs).
    pub successors: Vec<IdMap<IndividualId, Vec<IndividualId>>>,
    pub pairs: Vec<IdSet<(IndividualId, IndividualId)>>,
}

impl Facts {
    pub fn successors(&self, role: usize, x: IndividualId) -> &[IndividualId] {
        self.successors[role]
            .get(&x)
            .map(|v| v.as_slice())
            .unwrap_or(&[])
    }
}

pub(crate) fn resolve_facts(o: &Ontology, abox: &ABox) -> Result<Facts, GroundError> {
    let n = abox.individuals.len();
    let mut by_sort = vec![Vec::new(); o.sorts.len()];
    let mut sort_of = Vec::with_capacity(n);
    for (i, ind) in abox.individuals.iter().enumerate() {
        let s = o
            .sort_by_name(&ind.sort)
            .ok_or_else(|| GroundError::UnknownSort {
                individual: ind.name.clone(),
                sort: ind.sort.clone(),
            })?;
        by_sort[s].push(i);
        sort_of.push(s);
    }
    let name = |i: usize| abox.individuals[i].name.clone();
    let check_id = |index: usize, id: usize| {
        if id >= n {
            Err(GroundError::NoSuchIndividual {
                index,
                id,
                count: n,
            })
        } else {
            Ok(())
        }
    };
    let mut values: IdMap<(NodeId, IndividualId), usize> = IdMap::default();
    let set =
        |node: NodeId, ind: usize, v: usize, values: &mut IdMap<(NodeId, IndividualId), usize>| {
            match values.insert((node, ind), v) {
                Some(old) if old != v => Err(GroundError::Conflict {
                    node: o.nodes[node].name.clone(),
                    individual: name(ind),
                }),
                _ => Ok(()),
            }
        };
    for (index, a) in abox.concept_assertions.iter().enumerate() {
        check_id(index, a.individual)?;
        let unknown = || GroundError::UnknownConcept {
            index,
            name: a.concept.clone(),
            individual: name(a.individual),
        };
        let (node, value) = match o.lookup(&a.concept) {
            Some(NameRef::Node(id)) if o.nodes[id].is_boolean() => (id, usize::from(a.holds)),
            Some(NameRef::Member(id, v)) => {
                if !a.holds {
                    return Err(GroundError::NegatedMember {
                        member: a.concept.clone(),
                        individual: name(a.individual),
                    });
                }
                (id, v)
            }
            _ => return Err(unknown()),
        };
        let want = o.nodes[node].sort;
        if sort_of[a.individual] != want {
            return Err(GroundError::WrongSort {
                what: format!("concept assertion {index} ({})", a.concept),
                individual: name(a.individual),
                actual: o.sorts[sort_of[a.individual]].clone(),
                expected: o.sorts[want].clone(),
            });
        }
        set(node, a.individual, value, &mut values)?;
    }
    // Features read attributes.
    let mut readers: HashMap<&str, Vec<NodeId>> = HashMap::new();
    for (id, node) in o.nodes.iter().enumerate() {
        if let NodeKind::Feature { attribute, .. } = &node.kind {
            readers.entry(attribute.as_str()).or_default().push(id);
        }
    }
    for (index, a) in abox.attributes.iter().enumerate() {
        check_id(index, a.individual)?;
        let Some(ids) = readers.get(a.attribute.as_str()) else {
            continue;
        };
        if !a.value.is_finite() {
            return Err(GroundError::BadAttribute {
                attribute: a.attribute.clone(),
                individual: name(a.individual),
                value: a.value,
            });
        }
        for &id in ids {
            if o.nodes[id].sort != sort_of[a.individual] {
                continue; // a same-named attribute of another sort
            }
            let NodeKind::Feature { bins, .. } = &o.nodes[id].kind else {
                continue;
            };
            let v = bins.bin_of(a.value).ok_or_else(|| {
                GroundError::Unlearned(format!("bins of feature '{}'", o.nodes[id].name))
            })?;
            set(id, a.individual, v, &mut values)?;
        }
    }
    // Closed world for observed concepts.
    for (id, node) in o.nodes.iter().enumerate() {
        if node.observed && node.is_boolean() {
            for &i in &by_sort[node.sort] {
                values.entry((id, i)).or_insert(0);
            }
        }
    }
    let mut successors = vec![IdMap::<IndividualId, Vec<IndividualId>>::default(); o.roles.len()];
    let mut pairs = vec![IdSet::default(); o.roles.len()];
    for (index, a) in abox.role_assertions.iter().enumerate() {
        check_id(index, a.subject)?;
        check_id(index, a.object)?;
        let r = o
            .role_by_name(&a.role)
            .ok_or_else(|| GroundError::UnknownRole {
                index,
                name: a.role.clone(),
                subject: name(a.subject),
                object: name(a.object),
            })?;
        let role = &o.roles[r];
        for (who, want) in [(a.subject, role.domain), (a.object, role.range)] {
            if sort_of[who] != want {
                return Err(GroundError::WrongSort {
                    what: format!("role assertion {index} ({})", a.role),
                    individual: name(who),
                    actual: o.sorts[sort_of[who]].clone(),
                    expected: o.sorts[want].clone(),
                });
            }
        }
        if pairs[r].insert((a.subject, a.object)) {
            let s = successors[r].entry(a.subject).or_default();
            s.push(a.object);
            if role.functional && s.len() > 1 {
                return Err(GroundError::Functional {
                    role: role.name.clone(),
                    individual: name(a.subject),
                });
            }
        }
    }
    Ok(Facts {
        by_sort,
        values,
        successors,
        pairs,
    })
}
