//! rosbag2 recordings given as their folder (what `ros2 bag record` writes
//! and `ros2 bag play` takes): `metadata.yaml` names the storage format and
//! the files in order.
//!
//! Read here: a bag of one MCAP file. A split bag (several files) and the
//! sqlite3 storage (`.db3`) are refused with what to do instead.

use std::path::{Path, PathBuf};

use yaml_rust2::{Yaml, YamlLoader};

use crate::error::RecordingError;

/// The file to read for `path`: `path` itself when it is a file, the bag's
/// one MCAP file when it is a rosbag2 folder.
pub fn resolve_recording(path: &Path) -> Result<PathBuf, RecordingError> {
    if !path.is_dir() {
        return Ok(path.to_path_buf());
    }
    let metadata = path.join("metadata.yaml");
    let text = std::fs::read_to_string(&metadata).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            RecordingError::MissingData {
                path: path.to_path_buf(),
                problem: "a folder without metadata.yaml is not a rosbag2 recording".into(),
            }
        } else {
            RecordingError::io(&metadata, e)
        }
    })?;
    let bad = |problem: String| RecordingError::MissingData {
        path: metadata.clone(),
        problem,
    };
    let docs = YamlLoader::load_from_str(&text).map_err(|e| bad(format!("not YAML: {e}")))?;
    let info = docs
        .first()
        .map(|d| &d["rosbag2_bagfile_information"])
        .filter(|i| !i.is_badvalue())
        .ok_or_else(|| bad("no `rosbag2_bagfile_information`".into()))?;
    let storage = info["storage_identifier"].as_str().unwrap_or("sqlite3");
    let files: Vec<&str> = match &info["relative_file_paths"] {
        Yaml::Array(v) => v.iter().filter_map(Yaml::as_str).collect(),
        _ => return Err(bad("no `relative_file_paths` list".into())),
    };
    if storage != "mcap" {
        return Err(bad(format!(
            "storage `{storage}` is not read yet, only `mcap`: convert the bag with `ros2 bag convert` (output storage_id: mcap)"
        )));
    }
    match files.as_slice() {
        [] => Err(bad("`relative_file_paths` is empty".into())),
        [one] => {
            // Names are relative to the folder; older bags repeat the folder's name.
            let direct = path.join(one);
            if direct.is_file() {
                return Ok(direct);
            }
            let by_name = path.join(Path::new(one).file_name().unwrap_or_default());
            if by_name.is_file() {
                return Ok(by_name);
            }
            Err(bad(format!("its file `{one}` is not in the folder")))
        }
        many => Err(bad(format!(
            "a split bag of {} files is not read yet: merge it into one with `ros2 bag convert` or `mcap merge`",
            many.len()
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bag(metadata: &str, files: &[&str]) -> tempfile::TempDir {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("metadata.yaml"), metadata).unwrap();
        for f in files {
            std::fs::write(d.path().join(f), b"").unwrap();
        }
        d
    }

    const ONE: &str = "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  relative_file_paths:\n    - run_0.mcap\n  duration:\n    nanoseconds: 1\n";

    #[test]
    fn a_bag_folder_of_one_mcap_file_is_that_file() {
        let d = bag(ONE, &["run_0.mcap"]);
        assert_eq!(
            resolve_recording(d.path()).unwrap(),
            d.path().join("run_0.mcap")
        );
        // A file is itself.
        let f = d.path().join("run_0.mcap");
        assert_eq!(resolve_recording(&f).unwrap(), f);
    }

    #[test]
    fn what_is_not_read_yet_says_what_to_do() {
        let e = |text: &str, files: &[&str]| {
            let d = bag(text, files);
            resolve_recording(d.path()).unwrap_err().to_string()
        };
        let sqlite = ONE
            .replace("mcap\n", "sqlite3\n")
            .replace("run_0.mcap", "run_0.db3");
        assert!(e(&sqlite, &["run_0.db3"]).contains("`sqlite3` is not read yet"));
        let split = ONE.replace("    - run_0.mcap\n", "    - run_0.mcap\n    - run_1.mcap\n");
        assert!(e(&split, &["run_0.mcap", "run_1.mcap"]).contains("split bag of 2 files"));
        assert!(e(ONE, &[]).contains("`run_0.mcap` is not in the folder"));
        assert!(e("a: [", &[]).contains("not YAML"));
        assert!(e("other: 1\n", &[]).contains("rosbag2_bagfile_information"));
        let d = tempfile::tempdir().unwrap();
        let msg = resolve_recording(d.path()).unwrap_err().to_string();
        assert!(msg.contains("without metadata.yaml"), "{msg}");
    }
}
