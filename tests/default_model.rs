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

/// A corridor 2 m wide whose two walls hold doors of every width in
/// `widths`, each `depth` behind its wall between 3 m wall pieces.
fn corridor_of_doors(widths: &[f64], depth: f64) -> labelling::selection::LabelledMap {
    use geometry::{Label, Segment};
    let (mut segments, mut labels) = (Vec::new(), Vec::new());
    for (y, away) in [(0.0, -1.0), (2.0, 1.0)] {
        let mut x = 0.0;
        for &w in widths {
            segments.push(Segment::from_coords(x, y, x + 3.0, y));
            labels.push(Some(Label::Wall));
            x += 3.0;
            let d = y + away * depth;
            segments.push(Segment::from_coords(x + 0.05, d, x + 0.05 + w, d));
            labels.push(Some(Label::Door));
            x += w + 0.1;
        }
        segments.push(Segment::from_coords(x, y, x + 3.0, y));
        labels.push(Some(Label::Wall));
    }
    labelling::selection::LabelledMap::new("doors".into(), segments, labels, None)
}

/// Issue 18: a door a little narrower or wider than any the model was
/// trained on (radish-rm's are 0.77–1.34 m, one 0.51 m; the simulator's
/// 0.7–1.2 m) is still a door, and so is one in a thinner or thicker wall.
#[test]
fn doors_narrower_and_wider_than_any_trained_one_are_still_doors() {
    let model = cralc::parse_ontology(&model_text(), "default.cralc").unwrap();
    let widths = [0.5, 0.6, 0.7, 0.9, 1.2, 1.4, 1.6, 1.8];
    for depth in [0.05, 0.09, 0.2] {
        let map = corridor_of_doors(&widths, depth);
        let (confusion, c) = labelling::selection::score_on(&model, &map, false).unwrap();
        let wrong: Vec<String> = map
            .labels
            .iter()
            .zip(&c.labels)
            .zip(&map.segments)
            .filter(|((truth, got), _)| truth.as_ref() != Some(*got))
            .map(|((truth, got), s)| format!("{truth:?} {:.2} m read as {got:?}", s.length()))
            .collect();
        assert_eq!(
            confusion.correct(),
            confusion.total(),
            "doors {depth} m deep: {wrong:?}"
        );
    }
}
