//! The radish-rm maps, read directly (this crate's tests depend on geometry
//! only), for the tests that run on the four real maps.

use geometry::Segment;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

pub fn dataset() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/datasets/radish-rm");
    assert!(
        p.join("a.map").exists(),
        "radish-rm data missing at {} (expected ../shared/datasets beside the project)",
        p.display()
    );
    p
}

/// The `.map` format (`ID:  (x1,y1) -- (x2,y2) LABEL`), read here directly so
/// this crate's tests depend on geometry only; ×10 gives metres.
pub fn read_map(path: &Path) -> (Vec<String>, Vec<Segment>, Vec<u32>) {
    let text = std::fs::read_to_string(path).unwrap();
    let (mut ids, mut segs, mut groups) = (Vec::new(), Vec::new(), Vec::new());
    let mut group_ids: HashMap<String, u32> = HashMap::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let (id, rest) = line.split_once(':').unwrap();
        let nums: Vec<f64> = rest
            .split(|c: char| c == '(' || c == ')' || c == ',')
            .filter_map(|t| t.trim().parse::<f64>().ok())
            .collect();
        assert_eq!(nums.len(), 4, "{line}");
        let g = id.rsplit_once('_').unwrap().0.to_string();
        let n = group_ids.len() as u32;
        groups.push(*group_ids.entry(g).or_insert(n));
        ids.push(id.trim().to_string());
        segs.push(Segment::from_coords(
            nums[0] * 10.0,
            nums[1] * 10.0,
            nums[2] * 10.0,
            nums[3] * 10.0,
        ));
    }
    (ids, segs, groups)
}
