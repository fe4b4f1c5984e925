//! Credal ALC (CRALC): a probabilistic description logic (Cozman & Polastro),
//! its `.cralc` text format, grounding into a (credal) Bayesian network over a
//! finite domain, and parameter learning from fully labelled data.
//!
//! This crate knows nothing of lasers: concepts, roles and individuals are
//! whatever the caller's domain needs. See the README for the grammar.

mod error;
mod lex;
mod model;
mod parse;
mod print;

pub use error::{ErrorKind, ModelError, ModelErrors, Span};
pub use model::{
    load_ontology, parse_ontology, read_source, Bins, Concept, NameRef, Node, NodeId, NodeKind,
    Ontology, Prob, Role, RoleId, Row, Smoothing, SortId, MAX_SOURCE_BYTES,
};
pub use print::{concept_to_string, concept_to_unicode};

mod abox;
mod facts;
mod ground;

pub use abox::{
    ABox, AttributeValue, ConceptAssertion, DuplicateIndividual, Individual, IndividualId,
    ModelReads, RoleAssertion,
};
pub use facts::GroundError;
pub use ground::{
    ground_ontology, ground_ontology_with, GroundNetwork, GroundOptions, MAX_CPT_PARENTS,
    MAX_DETERMINISTIC_PARENTS,
};

mod learn;
pub use learn::{choose_bins, learn_parameters, LearnError, LearnOptions, LearnReport, LearnedRow};

#[cfg(test)]
mod tests;
