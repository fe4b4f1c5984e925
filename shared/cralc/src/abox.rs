//! ABoxes: a finite domain of named individuals (unique names) with sorts,
//! and observed facts about them. Names of concepts, roles and attributes
//! are plain strings here; grounding checks them against the ontology.

use std::collections::HashMap;

/// Index of an individual in [`ABox::individuals`].
pub type IndividualId = usize;

#[derive(Debug, Clone, PartialEq)]
pub struct Individual {
    pub name: String,
    pub sort: String,
}

/// `concept(individual)` (or its negation when `holds` is false). The
/// concept is a concept name or a member of a partition.
#[derive(Debug, Clone, PartialEq)]
pub struct ConceptAssertion {
    pub concept: String,
    pub individual: IndividualId,
    pub holds: bool,
}

/// `role(subject, object)`.
#[derive(Debug, Clone, PartialEq)]
pub struct RoleAssertion {
    pub role: String,
    pub subject: IndividualId,
    pub object: IndividualId,
}

/// A numeric attribute value, discretised by the features that read it.
#[derive(Debug, Clone, PartialEq)]
pub struct AttributeValue {
    pub attribute: String,
    pub individual: IndividualId,
    pub value: f64,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct ABox {
    pub individuals: Vec<Individual>,
    pub concept_assertions: Vec<ConceptAssertion>,
    pub role_assertions: Vec<RoleAssertion>,
    pub attributes: Vec<AttributeValue>,
    index: HashMap<String, IndividualId>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("individual '{name}' is already in the ABox with sort {existing}, cannot add it with sort {requested}")]
pub struct DuplicateIndividual {
    pub name: String,
    pub existing: String,
    pub requested: String,
}

impl ABox {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds an individual, or returns the existing one of the same name and sort.
    pub fn add_individual(
        &mut self,
        name: impl Into<String>,
        sort: impl Into<String>,
    ) -> Result<IndividualId, DuplicateIndividual> {
        let (name, sort) = (name.into(), sort.into());
        if let Some(&id) = self.index.get(&name) {
            if self.individuals[id].sort == sort {
                return Ok(id);
            }
            return Err(DuplicateIndividual {
                name,
                existing: self.individuals[id].sort.clone(),
                requested: sort,
            });
        }
        let id = self.individuals.len();
        self.index.insert(name.clone(), id);
        self.individuals.push(Individual { name, sort });
        Ok(id)
    }

    pub fn individual(&self, name: &str) -> Option<IndividualId> {
        self.index.get(name).copied()
    }

    pub fn assert_concept(
        &mut self,
        concept: impl Into<String>,
        individual: IndividualId,
        holds: bool,
    ) {
        self.concept_assertions.push(ConceptAssertion {
            concept: concept.into(),
            individual,
            holds,
        });
    }

    pub fn assert_role(
        &mut self,
        role: impl Into<String>,
        subject: IndividualId,
        object: IndividualId,
    ) {
        self.role_assertions.push(RoleAssertion {
            role: role.into(),
            subject,
            object,
        });
    }

    pub fn set_attribute(
        &mut self,
        attribute: impl Into<String>,
        individual: IndividualId,
        value: f64,
    ) {
        self.attributes.push(AttributeValue {
            attribute: attribute.into(),
            individual,
            value,
        });
    }

    /// Removes the assertions of the given concepts (e.g. the labels, to classify).
    pub fn without_concepts(&self, concepts: &[&str]) -> ABox {
        let mut a = self.clone();
        a.concept_assertions
            .retain(|c| !concepts.contains(&c.concept.as_str()));
        a
    }
}

impl ABox {
    /// The part of this ABox the ontology can read: individuals of declared
    /// sorts, assertions of its concepts, members and roles, and attributes
    /// read by its features. Individuals keep their relative order (so the
    /// ids of individuals added first, before any dropped one, do not change).
    pub fn restricted_to(&self, onto: &crate::Ontology) -> ABox {
        let reads = ModelReads::of(onto);
        let mut out = ABox::new();
        let mut map = vec![None; self.individuals.len()];
        for (i, ind) in self.individuals.iter().enumerate() {
            if reads.sort(&ind.sort) {
                map[i] = out.add_individual(ind.name.clone(), ind.sort.clone()).ok();
            }
        }
        let m = |i: IndividualId| map.get(i).copied().flatten();
        for a in &self.concept_assertions {
            if let (true, Some(i)) = (reads.concept(&a.concept), m(a.individual)) {
                out.assert_concept(a.concept.clone(), i, a.holds);
            }
        }
        for r in &self.role_assertions {
            if let (true, Some(s), Some(o)) = (reads.role(&r.role), m(r.subject), m(r.object)) {
                out.assert_role(r.role.clone(), s, o);
            }
        }
        for a in &self.attributes {
            if let (true, Some(i)) = (reads.attribute(&a.attribute), m(a.individual)) {
                out.set_attribute(a.attribute.clone(), i, a.value);
            }
        }
        out
    }
}

/// Which ABox names a model reads: sorts, concepts (a partition's member or
/// a Boolean node), roles and feature attributes. An ABox builder asks it
/// before asserting, so facts the model ignores are never made
/// ([`ABox::restricted_to`] drops them afterwards, with the same result).
pub struct ModelReads<'a> {
    onto: &'a crate::Ontology,
    attributes: Vec<&'a str>,
}

impl<'a> ModelReads<'a> {
    pub fn of(onto: &'a crate::Ontology) -> Self {
        let attributes = onto
            .nodes
            .iter()
            .filter_map(|n| match &n.kind {
                crate::NodeKind::Feature { attribute, .. } => Some(attribute.as_str()),
                _ => None,
            })
            .collect();
        ModelReads { onto, attributes }
    }
    pub fn sort(&self, name: &str) -> bool {
        self.onto.sort_by_name(name).is_some()
    }
    pub fn concept(&self, name: &str) -> bool {
        use crate::NameRef;
        match self.onto.lookup(name) {
            Some(NameRef::Member(..)) => true,
            Some(NameRef::Node(n)) => self.onto.nodes[n].is_boolean(),
            _ => false,
        }
    }
    pub fn role(&self, name: &str) -> bool {
        self.onto.role_by_name(name).is_some()
    }
    pub fn attribute(&self, name: &str) -> bool {
        self.attributes.contains(&name)
    }
}
