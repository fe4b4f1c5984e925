//! The parser and checker never panic, whatever the input: random token
//! soups, garbled valid models, arbitrary Unicode. Every failure is an error
//! with a place inside the input.

use proptest::prelude::*;

const VALID: &str = include_str!("../../../launch/models/hand-set.cralc");

const WORDS: &[&str] = &[
    "sort",
    "concept",
    "role",
    "observed",
    "functional",
    "partition",
    "feature",
    "bins",
    "auto",
    "from",
    "include",
    "P",
    "and",
    "or",
    "not",
    "some",
    "all",
    "Top",
    "Bottom",
    "in",
    "A",
    "B",
    "S",
    "r",
    "Door",
    "(",
    ")",
    "[",
    "]",
    "{",
    "}",
    ",",
    ":",
    ".",
    "|",
    "=",
    "==",
    "<=",
    "->",
    "?",
    "⊓",
    "⊔",
    "¬",
    "∃",
    "∀",
    "⊤",
    "⊥",
    "≡",
    "⊑",
    "∈",
    "→",
    "0.5",
    "1",
    "-3",
    "2e9",
    "\"x.cralc\"",
    "\n",
    "#",
    "//",
    ";",
];

fn check(src: &str) {
    match cralc::parse_ontology(src, "fuzz.cralc") {
        Ok(o) => {
            // Whatever parses must print and parse back.
            let text = o.to_cralc();
            let again =
                cralc::parse_ontology(&text, "again.cralc").expect("printed ontology parses");
            assert_eq!(again.to_cralc(), text);
        }
        Err(errs) => {
            assert!(!errs.0.is_empty());
            let lines = src.lines().count().max(1) + 1;
            for e in &errs.0 {
                assert!(e.span.line <= lines, "{e} points past the input");
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn token_soup(tokens in proptest::collection::vec(proptest::sample::select(WORDS), 0..60)) {
        check(&tokens.join(" "));
    }

    #[test]
    fn arbitrary_text(s in "\\PC{0,200}") {
        check(&s);
    }

    #[test]
    fn garbled_valid_model(cut in 0usize..4000, len in 0usize..40, insert in "\\PC{0,8}") {
        let chars: Vec<char> = VALID.chars().collect();
        let a = cut.min(chars.len());
        let b = (a + len).min(chars.len());
        let s: String = chars[..a].iter().chain(insert.chars().collect::<Vec<_>>().iter()).chain(chars[b..].iter()).collect();
        check(&s);
    }

    #[test]
    fn deep_nesting(depth in 0usize..2000) {
        let s = format!("sort S\nconcept A : S\nP(A | {}A{}) = 0.5\n", "(".repeat(depth), ")".repeat(depth));
        check(&s);
        let s = format!("sort S\nconcept A : S\nP(A | {}A) = 0.5\n", "not ".repeat(depth));
        check(&s);
    }
}

#[test]
fn shipped_models_check() {
    for m in [
        "seed-table3.cralc",
        "hand-set.cralc",
        "full-template.cralc",
        "length-template.cralc",
        "length-neighbours-template.cralc",
        "per-segment-template.cralc",
    ] {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../launch/models")
            .join(m);
        let o = cralc::load_ontology(&p).unwrap_or_else(|e| panic!("{m}: {e}"));
        assert!(!o.nodes.is_empty());
    }
}
