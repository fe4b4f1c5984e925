//! Fuzzing of the CRALC reader and checker at scale (property tests), in
//! addition to `parser_never_panics.rs`: statement-shaped random ontologies
//! (declarations, assessments, definitions with random names, intervals and
//! nesting), every shipped model garbled, and include chains on disk.
//!
//! Properties: nothing panics; an ontology that checks prints and reads back
//! to the same text; every error names the file and a line inside it.
//!
//! Each target prints `fuzz <name>: N inputs`; `PROPTEST_CASES=N` overrides
//! the per-target case counts for a longer run.

use std::fmt::Debug;
use std::sync::atomic::{AtomicU64, Ordering};

use proptest::prelude::*;

fn fuzz<S: Strategy>(name: &str, default_cases: u32, strategy: S, check: impl Fn(S::Value))
where
    S::Value: Debug,
{
    fuzz_harness::fuzz_reporting(name, default_cases, strategy, check, |_| {
        format!(
            " ({} valid ontologies so far in this process)",
            CHECKED_OK.load(Ordering::Relaxed)
        )
    });
}

/// Inputs that checked (and so went through the print/read-back property).
static CHECKED_OK: AtomicU64 = AtomicU64::new(0);

fn check(src: &str, file: &str) {
    match cralc::parse_ontology(src, file) {
        Ok(o) => {
            CHECKED_OK.fetch_add(1, Ordering::Relaxed);
            let text = o.to_cralc();
            let again = cralc::parse_ontology(&text, "again.cralc")
                .unwrap_or_else(|e| panic!("printed ontology does not read back: {e}\n{text}"));
            assert_eq!(again.to_cralc(), text);
        }
        Err(errs) => {
            assert!(!errs.0.is_empty());
            let lines = src.split('\n').count();
            for e in &errs.0 {
                let msg = e.to_string();
                assert!(msg.starts_with(file), "{msg}");
                assert!(
                    e.span.line <= lines,
                    "{msg} points past the input ({lines} lines)"
                );
            }
        }
    }
}

const NAMES: &[&str] = &["A", "B", "C", "Door", "Wall", "T", "Len", "Bogus"];
const ROLES: &[&str] = &["r", "first", "second", "nope"];
const SORTS: &[&str] = &["S", "Pair", "Nosort"];

fn name() -> impl Strategy<Value = String> {
    prop::sample::select(NAMES).prop_map(str::to_string)
}

fn prob() -> impl Strategy<Value = String> {
    prop_oneof![
        (0u32..=10).prop_map(|k| format!("{}", k as f64 / 10.0)),
        Just("1.5".to_string()),
        Just("-0.1".to_string()),
        Just("?".to_string()),
        Just("nan".to_string()),
        Just("1e400".to_string()),
        ((0u32..=10), (0u32..=10)).prop_map(|(a, b)| format!(
            "[{}, {}]",
            a as f64 / 10.0,
            b as f64 / 10.0
        )),
    ]
}

/// A concept expression of bounded depth.
fn concept() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![name(), Just("Top".to_string()), Just("⊥".to_string())];
    leaf.prop_recursive(4, 24, 3, |inner| {
        prop_oneof![
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} and {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("{a} or {b}")),
            inner.clone().prop_map(|a| format!("not {a}")),
            (prop::sample::select(ROLES), inner.clone()).prop_map(|(r, a)| format!("some {r}.{a}")),
            (prop::sample::select(ROLES), inner).prop_map(|(r, a)| format!("∀{r}.{a}")),
        ]
    })
}

fn statement() -> impl Strategy<Value = String> {
    prop_oneof![
        prop::collection::vec(prop::sample::select(SORTS), 1..3)
            .prop_map(|s| format!("sort {}", s.join(", "))),
        (
            any::<bool>(),
            prop::collection::vec(name(), 1..3),
            prop::sample::select(SORTS)
        )
            .prop_map(|(obs, n, s)| format!(
                "{}concept {} : {s}",
                if obs { "observed " } else { "" },
                n.join(", ")
            )),
        (
            name(),
            prop::sample::select(SORTS),
            prop::collection::vec(name(), 0..4)
        )
            .prop_map(|(n, s, v)| format!("partition {n} : {s} = {{{}}}", v.join(", "))),
        (
            name(),
            prop::sample::select(SORTS),
            prop::collection::vec(-2i32..5, 0..4)
        )
            .prop_map(|(n, s, b)| {
                let b: Vec<String> = b.iter().map(|x| format!("{}", *x as f64 * 0.5)).collect();
                format!("feature {n} : {s} from \"length\" bins [{}]", b.join(", "))
            }),
        (
            any::<bool>(),
            prop::sample::select(ROLES),
            prop::sample::select(SORTS),
            prop::sample::select(SORTS)
        )
            .prop_map(|(f, r, a, b)| format!(
                "observed {}role {r} : {a} -> {b}",
                if f { "functional " } else { "" }
            )),
        (name(), prob()).prop_map(|(n, p)| format!("P({n}) = {p}")),
        (name(), concept(), prob()).prop_map(|(n, c, p)| format!("P({n} | {c}) = {p}")),
        (name(), prop::collection::vec(prob(), 0..4))
            .prop_map(|(n, p)| format!("P({n}) = ({})", p.join(", "))),
        (name(), concept()).prop_map(|(n, c)| format!("{n} == {c}")),
        (name(), concept()).prop_map(|(n, c)| format!("{n} <= {c}")),
        (prop::sample::select(ROLES), prob()).prop_map(|(r, p)| format!("P({r}) = {p}")),
    ]
}

#[test]
fn statement_shaped_ontologies() {
    fuzz(
        "cralc_statement_shaped_ontologies",
        2000,
        prop::collection::vec(statement(), 0..14),
        |lines| check(&lines.join("\n"), "fuzz.cralc"),
    );
}

fn shipped_models() -> Vec<(String, String)> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch/models");
    let mut v: Vec<(String, String)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "cralc"))
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read_to_string(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    assert!(v.len() >= 2, "shipped models missing in {}", dir.display());
    v
}

#[test]
fn every_shipped_model_garbled() {
    let models = shipped_models();
    let n = models.len();
    fuzz(
        "cralc_every_shipped_model_garbled",
        2000,
        (
            0..n,
            prop::collection::vec((any::<usize>(), 0usize..30, "\\PC{0,6}"), 1..4),
        ),
        |(which, edits)| {
            let mut chars: Vec<char> = models[which].1.chars().collect();
            for (at, len, insert) in edits {
                let a = at % (chars.len() + 1);
                let b = (a + len).min(chars.len());
                chars.splice(a..b, insert.chars());
            }
            let s: String = chars.into_iter().collect();
            check(&s, &models[which].0);
        },
    );
}

#[test]
fn include_chains_on_disk() {
    // Files that include each other in random ways: cycles, diamonds,
    // missing files, self-includes. Loading ends with an answer.
    let dir = tempfile::tempdir().unwrap();
    let names = ["a.cralc", "b.cralc", "c.cralc", "missing.cralc"];
    fuzz(
        "cralc_include_chains_on_disk",
        500,
        prop::collection::vec((prop::collection::vec(0usize..4, 0..3), statement()), 3),
        |files| {
            for (i, (includes, body)) in files.iter().enumerate() {
                let mut text: String = includes
                    .iter()
                    .map(|k| format!("include \"{}\"\n", names[*k]))
                    .collect();
                text.push_str(body);
                text.push('\n');
                std::fs::write(dir.path().join(names[i]), text).unwrap();
            }
            match cralc::load_ontology(&dir.path().join("a.cralc")) {
                Ok(o) => {
                    let _ = o.to_cralc();
                }
                Err(errs) => {
                    for e in &errs.0 {
                        assert!(e.span.file.contains(".cralc"), "{e}");
                    }
                }
            }
        },
    );
}
