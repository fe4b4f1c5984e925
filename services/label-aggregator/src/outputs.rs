//! What a person opens after a run: the labelled map as a picture, and as an
//! MCAP file of `foxglove.SceneUpdate` messages with the scans they came
//! from.

use std::path::Path;

use anyhow::{Context, Result};
use geometry::Label;
use render::{MapPicture, Paint};
use serde::Serialize;

use crate::{LabelledSegment, MapSummary};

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

/// The JSON schema of `foxglove.SceneUpdate`, derived from the Foxglove
/// SDK's own definition (see [`crate::foxglove_schema`]): `labels.mcap`'s
/// `/labels` is JSON, so that tools without protobuf decode it, but its
/// schema is the SDK's.
pub fn scene_update_schema() -> Result<&'static str> {
    static SCHEMA: std::sync::OnceLock<Result<String, String>> = std::sync::OnceLock::new();
    SCHEMA
        .get_or_init(|| {
            crate::foxglove_schema::json_schema::<foxglove::schemas::SceneUpdate>()
                .map(|s| s.to_string())
                .map_err(|e| e.to_string())
        })
        .as_deref()
        .map_err(|e| anyhow::anyhow!("the SceneUpdate schema: {e}"))
}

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

/// `labels.mcap`: the labelled map as one `foxglove.SceneUpdate` on
/// `/labels`, and, when the run replayed a recording, that recording's
/// scans on `/scan` (`sensor_msgs/msg/LaserScan`) with the laser's pose at
/// each on `/tf` (`tf2_msgs/msg/TFMessage`, `map` → the scan's frame), as
/// the scan reader posed them, so that one file shows scans, map and labels
/// together. Every channel is ROS 2 CDR or JSON: tools decode it without
/// protobuf. The scene is stamped at the first scan (0 without scans).
pub fn write_scene_mcap(
    dir: &Path,
    segments: &[LabelledSegment],
    scans: Option<&recordings::replay::ScanSource>,
) -> Result<()> {
    let path = dir.join("labels.mcap");
    let options = recordings::mcap_io::WriterOptions {
        pose_as_tf: true,
        ..Default::default()
    };
    let mut w = recordings::mcap_io::McapRecordingWriter::create(&path, options)
        .with_context(|| format!("creating {}", path.display()))?;
    let mut pass = match scans {
        Some(source) => Some(source.pass()?.peekable()),
        None => None,
    };
    let first_stamp = match pass.as_mut().and_then(|p| p.peek()) {
        Some(Ok(scan)) => scan.stamp_ns,
        _ => 0,
    };
    w.write_json(
        "/labels",
        "foxglove.SceneUpdate",
        scene_update_schema()?,
        &scene_update(segments),
        first_stamp,
    )
    .context("writing the scene update")?;
    for scan in pass.into_iter().flatten() {
        w.write_scan(&*scan?).context("copying the scans")?;
    }
    w.finish()
        .with_context(|| format!("finishing {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scene_update_is_the_sdk_s_scene_update_in_json() {
        let segments = vec![LabelledSegment {
            id: "s1".into(),
            x1: 0.0,
            y1: 0.0,
            x2: 1.5,
            y2: 0.0,
            label: Label::Door,
            confidence: 0.9,
            partition: 3,
            truth: None,
            indeterminate: false,
            seen_from_left: false,
        }];
        let value = serde_json::to_value(scene_update(&segments)).unwrap();
        let schema: serde_json::Value =
            serde_json::from_str(scene_update_schema().unwrap()).unwrap();
        assert_eq!(schema["title"], "foxglove.SceneUpdate");
        let misfits = crate::foxglove_schema::misfits(&value, &schema);
        assert!(misfits.is_empty(), "{misfits:?}");
        // Every field of an entity and of a line is written, as Foxglove's
        // JSON readers expect.
        let entity = &value["entities"][0];
        let expected = schema["properties"]["entities"]["items"]["properties"]
            .as_object()
            .unwrap();
        for k in expected.keys() {
            assert!(entity.get(k).is_some(), "entity field {k} missing");
        }
        let line_fields = expected["lines"]["items"]["properties"]
            .as_object()
            .unwrap();
        for k in line_fields.keys() {
            assert!(
                entity["lines"][0].get(k).is_some(),
                "line field {k} missing"
            );
        }
        assert_eq!(entity["lines"][0]["points"][1]["x"], 1.5);
    }
}
