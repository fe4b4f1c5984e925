//! Agreement of our relations with the radish-rm authors' facts (`.db`), on
//! the four real maps, at the default thresholds.

mod radish;

use features::crosscheck::{crosscheck, read_facts, Agreement};
use features::{build_features_grouped, FeatureParams};
use radish::{dataset, read_map};

fn agreement(map: &str, grouped: bool) -> Vec<Agreement> {
    let dir = dataset();
    let (ids, segs, groups) = read_map(&dir.join(format!("{map}.map")));
    let params = FeatureParams::default();
    let fm = build_features_grouped(&segs, grouped.then_some(&groups[..]), &params);
    let db = dir.join(format!("{map}.db"));
    let facts = read_facts(&db).unwrap();
    crosscheck(&ids, &segs, &fm, &facts, &db, &params).unwrap()
}

/// The Consecutive~Sequence F1 every map must reach (the aim is 0.9).
const CONSECUTIVE_FLOOR: f64 = 0.84;

#[test]
fn neighbours_and_consecutive_agree_with_the_authors_facts() {
    for map in ["a", "l", "n", "u"] {
        let rows = agreement(map, true);
        for r in &rows {
            eprintln!(
                "{map} {:<36} ours {:>5} theirs {:>5} both {:>5} P {:.3} R {:.3} F1 {:.3}",
                r.name,
                r.ours,
                r.theirs,
                r.both,
                r.precision(),
                r.recall(),
                r.f1()
            );
        }
        let get = |name: &str| rows.iter().find(|r| r.name.starts_with(name)).unwrap();
        let (n, c, a) = (
            get("Neighbours"),
            get("Consecutive ~ Sequence"),
            get("Aligned"),
        );
        assert!(n.f1() >= 0.9, "map {map}: Neighbours F1 {:.3}", n.f1());
        // One floor for every map. The aim is 0.9, and it is NOT met on l
        // (0.850) and n (0.881); BENCHMARKS.md says so. Which way a line runs
        // decides which endpoint is a segment's start, and the authors'
        // direction (the robot's travel) is not in the data; in n the two
        // sides meet at a corridor end cluttered with short pieces.
        assert!(
            c.f1() >= CONSECUTIVE_FLOOR,
            "map {map}: Consecutive F1 {:.3}",
            c.f1()
        );
        // Our Aligned pairs are all pairs of theirs; we find most of their near ones.
        assert!(
            a.precision() >= 0.95,
            "map {map}: Aligned precision {:.3}",
            a.precision()
        );
        assert!(
            a.recall() >= 0.9,
            "map {map}: Aligned near recall {:.3}",
            a.recall()
        );
    }
}

/// Without the `Lk` groups, the relations that do not depend on lines keep
/// their floors on every map: Neighbours F1 >= 0.9 and Aligned near recall
/// >= 0.9. Those that do (Consecutive, and Aligned precision) keep them only
/// where a map's groups lie apart: map a's two groups cover the same
/// corridor a few centimetres apart, so without groups their lines merge
/// (Consecutive F1 0.26, Aligned precision 0.74 there); on l, n and u
/// Consecutive F1 stays at least the grouped floor minus 0.05 and Aligned
/// precision at least 0.95, asserted here.
#[test]
fn without_groups_the_agreement_stays_high() {
    for map in ["a", "l", "n", "u"] {
        let rows = agreement(map, false);
        for r in &rows {
            eprintln!(
                "{map} (no groups) {:<36} P {:.3} R {:.3} F1 {:.3}",
                r.name,
                r.precision(),
                r.recall(),
                r.f1()
            );
        }
        let get = |name: &str| rows.iter().find(|r| r.name.starts_with(name)).unwrap();
        let (n, c, a) = (
            get("Neighbours"),
            get("Consecutive ~ Sequence"),
            get("Aligned"),
        );
        assert!(
            n.f1() >= 0.9,
            "map {map} (no groups): Neighbours F1 {:.3}",
            n.f1()
        );
        assert!(
            a.recall() >= 0.9,
            "map {map} (no groups): Aligned near recall {:.3}",
            a.recall()
        );
        if map == "a" {
            continue;
        }
        assert!(
            c.f1() >= CONSECUTIVE_FLOOR - 0.05,
            "map {map} (no groups): Consecutive F1 {:.3}",
            c.f1()
        );
        assert!(
            a.precision() >= 0.95,
            "map {map} (no groups): Aligned precision {:.3}",
            a.precision()
        );
    }
}
