//! Fuzzing of the text readers (property tests): CARMEN logs and segment map
//! files (`.map`, `.csv`, `.json`), with arbitrary text, soups of the
//! formats' own tokens and garbled valid files.
//!
//! Properties: nothing panics; the CARMEN reader ends, every scan it yields
//! has beams, a finite forward beam geometry, a finite pose and a stamp after
//! the previous one, every error names the file and a line inside it; a
//! segment map either reads into finite, non-zero-length segments with
//! unique ids, or is refused with the file and a place inside it.
//!
//! Each target prints `fuzz <name>: N inputs`; `PROPTEST_CASES=N` overrides
//! the per-target case counts for a longer run.

use std::path::Path;

use fuzz_harness::fuzz;
use proptest::prelude::*;
use recordings::segment_map::{parse_segment_map, Place, SegmentMapError, SegmentMapFormat};
use recordings::{CarmenReader, RecordingError};

/// Garbles `text`: replaces `len` characters at `at` with `insert`.
fn garble(text: &str, at: usize, len: usize, insert: &str) -> String {
    let chars: Vec<char> = text.chars().collect();
    let a = at % (chars.len() + 1);
    let b = (a + len).min(chars.len());
    chars[..a]
        .iter()
        .copied()
        .chain(insert.chars())
        .chain(chars[b..].iter().copied())
        .collect()
}

// ------------------------------------------------------------------ CARMEN

const CARMEN_VALID: &str = "\
# CARMEN Logfile
PARAM laser_front_laser_resolution 1.0
PARAM laser_front_laser_fov 3.14159
ODOM 0.0 0.0 0.0 0 0 0 1071078718.40 nohost 0.0
FLASER 5 1.0 2.0 3.0 2.5 81.91 0.1 0.2 0.3 0.1 0.2 0.3 1071078718.46 nohost 0.01
FLASER 5 1.1 2.1 3.1 2.6 2.0 0.2 0.2 0.3 0.2 0.2 0.3 1071078718.56 nohost 0.02
FLASER 3 1.0 2.0 3.0 0.3 0.2 0.3 0.3 0.2 0.3 1071078718.56
FLASER 5 1.1 2.1 3.1 2.6 2.0 0.2 0.2 0.3 0.2 0.2 0.3 0 nohost 0.02
";

const CARMEN_WORDS: &[&str] = &[
    "FLASER",
    "PARAM",
    "ODOM",
    "RLASER",
    "laser_front_laser_fov",
    "laser_front_laser_resolution",
    "laser_frontlaser_resolution",
    "0",
    "1",
    "3",
    "5",
    "180",
    "181",
    "361",
    "401",
    "-1",
    "1.5",
    "81.91",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1071078718.46",
    "1.8e10",
    "2e10",
    "18446744073709551615",
    "18446744073709551614",
    "4294967296",
    "nohost",
    "x",
    "\n",
    "\n",
    "\n",
    "#",
];

fn read_carmen(text: &str) {
    let path = Path::new("fuzz.log");
    let lines = text.split('\n').count();
    let reader = CarmenReader::from_reader(path, std::io::Cursor::new(text.to_string()));
    let mut last_stamp = None;
    for (n, item) in reader.enumerate() {
        assert!(n <= lines, "more scans than lines");
        match item {
            Ok(s) => {
                assert!(!s.ranges.is_empty(), "a scan without beams came out");
                assert!(
                    s.angle_min.is_finite()
                        && s.angle_increment.is_finite()
                        && s.angle_increment > 0.0,
                    "bad beam geometry {} {}",
                    s.angle_min,
                    s.angle_increment
                );
                assert!(s.pose.is_finite(), "{:?}", s.pose);
                if let Some(last) = last_stamp {
                    assert!(s.stamp_ns > last, "stamps must increase");
                }
                last_stamp = Some(s.stamp_ns);
            }
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.starts_with("fuzz.log"), "{msg}");
                if let RecordingError::CarmenLine { line, .. } = e {
                    assert!(
                        line >= 1 && line <= lines,
                        "line {line} outside the text: {msg}"
                    );
                }
            }
        }
    }
}

#[test]
fn carmen_arbitrary_text() {
    fuzz("carmen_arbitrary_text", 2000, "\\PC{0,300}", |s| {
        read_carmen(&s)
    });
}

#[test]
fn carmen_token_soup() {
    let line =
        prop::collection::vec(prop::sample::select(CARMEN_WORDS), 0..30).prop_map(|w| w.join(" "));
    fuzz(
        "carmen_token_soup",
        3000,
        prop::collection::vec(line, 0..8),
        |lines| read_carmen(&lines.join("\n")),
    );
}

#[test]
fn carmen_garbled_valid_log() {
    fuzz(
        "carmen_garbled_valid_log",
        3000,
        (
            any::<usize>(),
            0usize..20,
            prop_oneof![
                "\\PC{0,6}".boxed(),
                prop::sample::select(CARMEN_WORDS)
                    .prop_map(|w| format!(" {w} "))
                    .boxed(),
            ],
        ),
        |(at, len, insert)| read_carmen(&garble(CARMEN_VALID, at, len, &insert)),
    );
}

#[test]
fn carmen_arbitrary_bytes() {
    // Bytes, not text: invalid UTF-8 must be an error naming the line.
    fuzz(
        "carmen_arbitrary_bytes",
        1000,
        prop::collection::vec(any::<u8>(), 0..300),
        |bytes| {
            let path = Path::new("fuzz.log");
            let reader = CarmenReader::from_reader(path, std::io::Cursor::new(bytes));
            for item in reader.take(1000) {
                if let Err(e) = item {
                    assert!(e.to_string().starts_with("fuzz.log"));
                }
            }
        },
    );
}

// ------------------------------------------------------------------ segment maps

const MAP_VALID: &str = "\
L1_1:  (0.10,0.20) -- (0.30,0.20) W
L1_2:  (0.30,0.20) -- (0.40,0.20) D
# a comment

L2_1:  (-1e-3,5) -- (2.5e1,-7) O
L2_2:  (1,1) -- (2,2)
";

const CSV_VALID: &str = "\
id,x1,y1,x2,y2,label,group
a,0,0,1,0,wall,g1
b,1,0,1.5,0,door,g1
# comment
c,2,2,3,3,,g2
d,4,4,5,5.5,O,
";

const JSON_VALID: &str = r#"{"segments": [
 {"id": "a", "x1": 0, "y1": 0, "x2": 1, "y2": 0, "label": "wall", "group": "g"},
 {"id": 7, "x1": 1, "y1": 0, "x2": 1.5, "y2": 0, "label": "D"},
 {"id": "c", "x1": -2, "y1": 2.5, "x2": 3, "y2": 3}
]}"#;

const MAP_WORDS: &[&str] = &[
    "L1_1",
    "L1_2",
    "L_",
    "_",
    ":",
    "(",
    ")",
    ",",
    "--",
    "-",
    " ",
    " ",
    "\n",
    "\n",
    "0",
    "1",
    "0.5",
    "-2",
    "1e308",
    "1e309",
    "NaN",
    "inf",
    "-inf",
    "W",
    "D",
    "O",
    "door",
    "wall",
    "other",
    "Window",
    "#",
    "id,x1,y1,x2,y2",
    "label",
    "group",
    "\u{feff}",
    "{",
    "}",
    "[",
    "]",
    "\"id\"",
    "\"x1\"",
    "\"y1\"",
    "\"x2\"",
    "\"y2\"",
    "\"segments\"",
    "null",
    "true",
    "\"a\"",
];

fn read_map(text: &str, format: SegmentMapFormat, scale: f64) {
    let path = Path::new("fuzz.seg");
    match parse_segment_map(text, path, format, scale) {
        Ok(records) => {
            let mut ids = std::collections::HashSet::new();
            for r in &records {
                let s = r.segment;
                assert!(
                    s.a.x.is_finite()
                        && s.a.y.is_finite()
                        && s.b.x.is_finite()
                        && s.b.y.is_finite(),
                    "{r:?}"
                );
                assert!(s.a != s.b, "a zero-length segment was read: {r:?}");
                assert!(ids.insert(r.id.clone()), "duplicate id {} was read", r.id);
            }
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.starts_with("fuzz.seg"), "{msg}");
            let lines = text.split('\n').count();
            match &e {
                SegmentMapError::Invalid {
                    place: Place::Line { line, column },
                    ..
                } => {
                    assert!(
                        *line >= 1 && *line <= lines && *column >= 1,
                        "{msg} outside the text"
                    );
                    let width = text.split('\n').nth(line - 1).unwrap().chars().count();
                    assert!(
                        *column <= width + 1,
                        "{msg}: column past the line ({width} chars)"
                    );
                }
                SegmentMapError::Json { line, .. } => {
                    assert!(*line <= lines, "{msg} outside the text")
                }
                _ => {}
            }
        }
    }
}

fn format() -> impl Strategy<Value = SegmentMapFormat> {
    prop_oneof![
        Just(SegmentMapFormat::Map),
        Just(SegmentMapFormat::Csv),
        Just(SegmentMapFormat::Json)
    ]
}

fn scale() -> impl Strategy<Value = f64> {
    prop_oneof![4 => Just(1.0), 2 => Just(10.0), 1 => Just(1e300), 1 => Just(1e-300), 1 => Just(0.0), 1 => Just(f64::NAN)]
}

#[test]
fn segment_map_arbitrary_text() {
    fuzz(
        "segment_map_arbitrary_text",
        2000,
        ("\\PC{0,300}", format(), scale()),
        |(text, f, k)| read_map(&text, f, k),
    );
}

#[test]
fn segment_map_token_soup() {
    fuzz(
        "segment_map_token_soup",
        3000,
        (
            prop::collection::vec(prop::sample::select(MAP_WORDS), 0..80),
            format(),
            scale(),
        ),
        |(words, f, k)| read_map(&words.concat(), f, k),
    );
}

#[test]
fn segment_map_garbled_valid_files() {
    fuzz(
        "segment_map_garbled_valid_files",
        3000,
        (
            format(),
            any::<usize>(),
            0usize..12,
            prop_oneof![
                "\\PC{0,6}".boxed(),
                prop::sample::select(MAP_WORDS)
                    .prop_map(str::to_string)
                    .boxed(),
            ],
            scale(),
        ),
        |(f, at, len, insert, k)| {
            let valid = match f {
                SegmentMapFormat::Map => MAP_VALID,
                SegmentMapFormat::Csv => CSV_VALID,
                SegmentMapFormat::Json => JSON_VALID,
            };
            read_map(&garble(valid, at, len, &insert), f, k)
        },
    );
}
