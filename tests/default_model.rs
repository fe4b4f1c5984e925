//! The learned default model (`launch/models/default.cralc`, issue 18): the
//! shipped manifests use it, it is complete, its header names the command
//! that made it, and the recordings it is scored on were never trained on.

use std::path::Path;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn model_text() -> String {
    std::fs::read_to_string(root().join("launch/models/default.cralc"))
        .expect("launch/models/default.cralc is shipped")
}

#[test]
fn the_shipped_manifests_run_the_learned_default_model() {
    for manifest in ["launch/default.toml", "launch/segments.toml"] {
        let text = std::fs::read_to_string(root().join(manifest)).unwrap();
        assert!(
            text.contains("args = [\"--model\", \"models/default.cralc\"]"),
            "{manifest} does not run the default model"
        );
    }
}

#[test]
fn the_default_model_is_complete_and_says_how_it_was_made() {
    let text = model_text();
    let onto = cralc::parse_ontology(&text, "default.cralc").expect("it parses");
    assert!(!onto.has_unlearned(), "every parameter and bin is learned");
    assert!(!onto.is_credal());
    let made_by = text
        .lines()
        .find_map(|l| l.strip_prefix("# made by: lintel "))
        .expect("the header names the command");
    assert!(made_by.starts_with("train "), "{made_by}");
    // Learned on the four radish-rm maps and on simulated buildings ...
    for m in ["a", "l", "n", "u"] {
        assert!(made_by.contains(&format!("radish-rm/{m}.map")), "{made_by}");
    }
    assert!(made_by.contains("--recordings"), "{made_by}");
    // ... and never on what it is scored on.
    assert!(!made_by.contains("recordings/office"), "{made_by}");
    assert!(!made_by.contains("recordings/corridor"), "{made_by}");
    assert!(!made_by.contains("eval-simulated"), "{made_by}");
    // No absolute path: the command runs from any clone's root.
    assert!(
        !made_by.split_whitespace().any(|w| w.starts_with('/')),
        "{made_by}"
    );
}
