//! Arbitrary input never panics the parser, and every problem it reports
//! has a location inside the text.

use super::common;

use fuzz_harness::cases;
use manifest::parse_manifest;
use proptest::prelude::*;
use std::path::Path;

fn check(text: &str) {
    if let Err(e) = parse_manifest(text, Path::new("fuzz.toml"), common::LINTEL) {
        assert!(!e.problems.is_empty());
        let lines = text.split('\n').count();
        for p in &e.problems {
            let _ = p.to_string();
            if let Some(l) = p.location {
                assert!(
                    l.line >= 1 && l.line <= lines && l.column >= 1,
                    "{p} outside the text"
                );
            }
        }
    } else if let Ok(m) = parse_manifest(text, Path::new("fuzz.toml"), common::LINTEL) {
        // A manifest that loads can be ordered, expanded and drawn.
        let _ = m.expand_replicas(4);
        let _ = m.to_mermaid();
        let _ = m.to_dot();
    }
}

/// Manifest-shaped text: real keys and values, some broken, in any order.
fn manifest_like() -> impl Strategy<Value = String> {
    // Every field the parser knows, and one it does not.
    let key = prop::sample::select(
        manifest::NODE_FIELDS
            .iter()
            .chain(manifest::GRAPH_FIELDS)
            .chain(manifest::REMOTE_FIELDS)
            .chain(&["bogus"])
            .copied()
            .collect::<Vec<&str>>(),
    );
    let value = prop::sample::select(vec![
        "\"a\"",
        "\"b\"",
        "\"segmenter\"",
        "\"scan-reader\"",
        "\"map-worker\"",
        "\"a/scans\"",
        "\"b/segments\"",
        "\"auto\"",
        "0",
        "-1",
        "3",
        "1.5",
        "true",
        "\"2s\"",
        "\"x\"",
        "[\"--rate\", \"0\"]",
        "[1, 2]",
        "{ scans = \"a/scans\" }",
        "{ segments = \"b/segments\" }",
        "{ x = 1 }",
        "{ scans = \"scans\" }",
        "\"on-failure\"",
        "\"never\"",
        "{}",
        "[]",
        "1979-05-27",
    ]);
    let header = prop::sample::select(vec![
        "[[node]]",
        "[graph]",
        "[node]",
        "[[node.inputs]]",
        "[node.env]",
        "",
    ]);
    let line = prop_oneof![
        3 => (key, value).prop_map(|(k, v)| format!("{k} = {v}")),
        1 => header.prop_map(str::to_string),
    ];
    prop::collection::vec(line, 0..40).prop_map(|lines| lines.join("\n"))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases(2000)))]

    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,200}") {
        check(&text);
    }

    #[test]
    fn arbitrary_bytes_as_text_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..200)) {
        check(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn manifest_shaped_text_never_panics(text in manifest_like()) {
        check(&text);
    }
}
