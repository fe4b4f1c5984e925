//! The launcher: a manifest becomes a running process graph.

pub mod plan;
pub mod run;
pub mod services;
pub mod summary;
pub mod supervisor;

#[cfg(test)]
mod manifest_tests;
