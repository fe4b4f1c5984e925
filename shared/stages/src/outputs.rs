//! What a person opens after a run: the labelled map as a picture, and as an
//! MCAP file of `foxglove.SceneUpdate` messages to view next to the scans.

use std::path::Path;

use anyhow::{Context, Result};
use geometry::Label;
use render::{MapPicture, Paint};
use serde::Serialize;

use crate::label_aggregator::{LabelledSegment, MapSummary};

/// Write `path` through `fill`, whole or not at all ([`whole_file`]: a
/// temporary file beside it, synced and renamed; removed on any error, so an
/// existing file is never left half-written).
pub fn write_whole(
    path: &Path,
    fill: impl FnOnce(&mut whole_file::WholeFile) -> Result<()>,
) -> Result<()> {
    // The file's own errors name it already; the filler's get its name.
    whole_file::write_with(path, |f| {
        fill(f).with_context(|| format!("writing {}", path.display()))
    })
}

/// `map.svg` and `map.png` of the labelled map, each whole or not at all,
/// and how each went.
pub fn write_pictures(
    dir: &Path,
    title: &str,
    segments: &[LabelledSegment],
    summary: &MapSummary,
) -> Vec<(&'static str, Result<()>)> {
    let mut pic = MapPicture::new(title);
    for s in segments {
        let paint = if s.indeterminate {
            Paint::Indeterminate
        } else {
            Paint::Label(s.label)
        };
        pic.add_segment(s.segment(), paint);
    }
    let mut sub = format!(
        "{} segments · {} partitions · {} workers",
        summary.segments, summary.partitions, summary.workers
    );
    if let Some(a) = summary.accuracy {
        sub.push_str(&format!(" · {:.1}% correct", 100.0 * a));
    }
    pic.subtitle(sub);
    vec![
        (
            "map.svg",
            pic.write_svg(&dir.join("map.svg")).map_err(Into::into),
        ),
        (
            "map.png",
            pic.write_png(&dir.join("map.png"), 1600)
                .map_err(Into::into),
        ),
    ]
}

/// Colours of the scene (same palette as the pictures).
fn label_rgb(label: Label) -> (u8, u8, u8) {
    let [r, g, b] = Paint::Label(label).rgb();
    (r, g, b)
}

/// JSON schema of the part of `foxglove.SceneUpdate` lintel writes.
pub const SCENE_UPDATE_SCHEMA: &str = r#"{
  "title": "foxglove.SceneUpdate",
  "type": "object",
  "properties": {
    "deletions": {"type": "array", "items": {"type": "object"}},
    "entities": {"type": "array", "items": {"type": "object", "properties": {
      "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
      "frame_id": {"type": "string"},
      "id": {"type": "string"},
      "lifetime": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
      "frame_locked": {"type": "boolean"},
      "metadata": {"type": "array", "items": {"type": "object", "properties": {"key": {"type": "string"}, "value": {"type": "string"}}}},
      "lines": {"type": "array", "items": {"type": "object", "properties": {
        "type": {"type": "integer"},
        "pose": {"type": "object"},
        "thickness": {"type": "number"},
        "scale_invariant": {"type": "boolean"},
        "points": {"type": "array", "items": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}}},
        "color": {"type": "object", "properties": {"r": {"type": "number"}, "g": {"type": "number"}, "b": {"type": "number"}, "a": {"type": "number"}}},
        "colors": {"type": "array"},
        "indices": {"type": "array"}
      }}},
      "arrows": {"type": "array"}, "cubes": {"type": "array"}, "spheres": {"type": "array"},
      "cylinders": {"type": "array"}, "triangles": {"type": "array"}, "texts": {"type": "array"}, "models": {"type": "array"}
    }}}
  }
}"#;

// The SceneUpdate's parts as typed records: serialised straight to JSON,
// without a `serde_json::Value` tree (which costs ~1 KB per segment).
#[derive(Serialize)]
pub struct ScenePoint {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize)]
struct SceneTime {
    sec: u32,
    nsec: u32,
}

#[derive(Serialize)]
struct SceneQuaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize)]
struct ScenePose {
    position: ScenePoint,
    orientation: SceneQuaternion,
}

#[derive(Serialize)]
struct SceneColor {
    r: f64,
    g: f64,
    b: f64,
    a: f64,
}

#[derive(Serialize)]
struct SceneKeyValue {
    key: &'static str,
    value: String,
}

#[derive(Serialize)]
struct SceneLine {
    r#type: u32,
    pose: ScenePose,
    thickness: f64,
    scale_invariant: bool,
    points: Vec<ScenePoint>,
    color: SceneColor,
    colors: [(); 0],
    indices: [(); 0],
}

#[derive(Serialize)]
struct SceneEntity {
    timestamp: SceneTime,
    frame_id: &'static str,
    id: String,
    lifetime: SceneTime,
    frame_locked: bool,
    metadata: Vec<SceneKeyValue>,
    arrows: [(); 0],
    cubes: [(); 0],
    spheres: [(); 0],
    cylinders: [(); 0],
    triangles: [(); 0],
    texts: [(); 0],
    models: [(); 0],
    lines: Vec<SceneLine>,
}

/// One `foxglove.SceneUpdate` message (JSON encoding).
#[derive(Serialize)]
pub struct SceneUpdate {
    deletions: [(); 0],
    entities: Vec<SceneEntity>,
}

/// The labelled map as one `foxglove.SceneUpdate` on `/labels` (one entity
/// per label, each a line list), in `labels.mcap`.
pub fn scene_update(segments: &[LabelledSegment]) -> SceneUpdate {
    let mut entities = Vec::new();
    for label in Label::ALL {
        let mut points = Vec::new();
        for s in segments.iter().filter(|s| s.label == label) {
            points.push(ScenePoint {
                x: s.x1,
                y: s.y1,
                z: 0.0,
            });
            points.push(ScenePoint {
                x: s.x2,
                y: s.y2,
                z: 0.0,
            });
        }
        let count = points.len() / 2;
        let (r, g, b) = label_rgb(label);
        entities.push(SceneEntity {
            timestamp: SceneTime { sec: 0, nsec: 0 },
            frame_id: "map",
            id: format!("lintel/{}", label.as_str()),
            lifetime: SceneTime { sec: 0, nsec: 0 },
            frame_locked: false,
            metadata: vec![SceneKeyValue {
                key: "segments",
                value: count.to_string(),
            }],
            arrows: [],
            cubes: [],
            spheres: [],
            cylinders: [],
            triangles: [],
            texts: [],
            models: [],
            lines: vec![SceneLine {
                r#type: 2,
                pose: ScenePose {
                    position: ScenePoint {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                    },
                    orientation: SceneQuaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                        w: 1.0,
                    },
                },
                thickness: if label == Label::Door { 0.08 } else { 0.04 },
                scale_invariant: false,
                points,
                color: SceneColor {
                    r: r as f64 / 255.0,
                    g: g as f64 / 255.0,
                    b: b as f64 / 255.0,
                    a: 1.0,
                },
                colors: [],
                indices: [],
            }],
        });
    }
    SceneUpdate {
        deletions: [],
        entities,
    }
}

pub fn write_scene_mcap(dir: &Path, segments: &[LabelledSegment]) -> Result<()> {
    let path = dir.join("labels.mcap");
    let mut w = recordings::mcap_io::McapRecordingWriter::create(&path, Default::default())
        .with_context(|| format!("creating {}", path.display()))?;
    w.write_json(
        "/labels",
        "foxglove.SceneUpdate",
        SCENE_UPDATE_SCHEMA,
        &scene_update(segments),
        0,
    )
    .context("writing the scene update")?;
    w.finish()
        .with_context(|| format!("finishing {}", path.display()))?;
    Ok(())
}
