//! rosbag2 recordings given as their folder (what `ros2 bag record` writes
//! and `ros2 bag play` takes): `metadata.yaml` names the storage format and
//! the files in order.
//!
//! Read here: the `mcap` storage and the `sqlite3` storage (`.db3`, the
//! default before ROS 2 Iron), of one file or split into several (the files
//! of `relative_file_paths`, in the order listed, are read as one recording:
//! see [`crate::McapScanReader::open_bag`]). A plain `.mcap` or `.db3` file
//! is a recording of one file. Other storages are refused with what to do
//! instead.
//!
//! Compressed bags (`compression_format: zstd`) are read in both of
//! rosbag2's modes: `file` (each file zstd-compressed whole, named
//! `x_0.mcap.zstd`; a lone `x.mcap.zstd` or `x.db3.zstd` file is read so
//! too) and `message` (each message's data compressed); see
//! [`crate::compressed`].

use std::path::{Path, PathBuf};

use yaml_rust2::{Yaml, YamlLoader};

use crate::error::RecordingError;
use crate::mcap_io::{ChannelSummary, McapSummary};

/// How the files of a recording store their messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Storage {
    Mcap,
    /// rosbag2's sqlite3 storage (`.db3`).
    Sqlite3,
    /// A file that is neither (a CARMEN log): the caller decides.
    Other,
}

/// How a bag's files are compressed (`compression_mode` in `metadata.yaml`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    #[default]
    None,
    /// Each file is one zstd stream (`x_0.mcap.zstd`).
    ZstdFile,
    /// Each message's data is one zstd frame.
    ZstdMessage,
}

/// The files of a recording, in playback order, and how they are stored.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingFiles {
    pub storage: Storage,
    /// Never empty.
    pub files: Vec<PathBuf>,
    pub compression: Compression,
}

impl RecordingFiles {
    /// The one file of a recording of one file.
    pub fn single(&self) -> Option<&Path> {
        match self.files.as_slice() {
            [one] => Some(one),
            _ => None,
        }
    }
}

/// The storage of a file, from its name (`.zstd` after it: compressed whole).
pub fn storage_of_file(path: &Path) -> Storage {
    let name = path.to_string_lossy().to_ascii_lowercase();
    let name = name.strip_suffix(".zstd").unwrap_or(&name);
    if name.ends_with(".mcap") {
        Storage::Mcap
    } else if name.ends_with(".db3") {
        Storage::Sqlite3
    } else {
        Storage::Other
    }
}

/// The files to read for `path`: `path` itself when it is a file, the files
/// listed in `metadata.yaml` (each checked to be in the folder) when it is a
/// rosbag2 folder.
pub fn resolve_bag(path: &Path) -> Result<RecordingFiles, RecordingError> {
    if !path.is_dir() {
        let storage = storage_of_file(path);
        let zstd = path
            .to_string_lossy()
            .to_ascii_lowercase()
            .ends_with(".zstd");
        return Ok(RecordingFiles {
            storage,
            files: vec![path.to_path_buf()],
            compression: if zstd && storage != Storage::Other {
                Compression::ZstdFile
            } else {
                Compression::None
            },
        });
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
    // rosbag2 leaves the identifier out of its oldest metadata: sqlite3 then.
    let storage = match info["storage_identifier"].as_str().unwrap_or("sqlite3") {
        "mcap" => Storage::Mcap,
        "sqlite3" => Storage::Sqlite3,
        other => {
            return Err(bad(format!(
                "storage `{other}` is not read, only `mcap` and `sqlite3`: convert the bag with `ros2 bag convert` (output storage_id: mcap)"
            )))
        }
    };
    let text_of = |key: &str| info[key].as_str().unwrap_or("").trim().to_ascii_lowercase();
    let (format, mode) = (text_of("compression_format"), text_of("compression_mode"));
    let compression = match (format.as_str(), mode.as_str()) {
        (_, "" | "none") => Compression::None,
        ("zstd", "file") => Compression::ZstdFile,
        ("zstd", "message") => Compression::ZstdMessage,
        ("zstd", other) => {
            return Err(bad(format!(
                "compression_mode `{other}` is not one of rosbag2's (`file`, `message`)"
            )))
        }
        (other, _) => {
            return Err(bad(format!(
                "compression_format `{other}` is not read, only `zstd`: decompress the bag with `ros2 bag convert`"
            )))
        }
    };
    let listed: Vec<&str> = match &info["relative_file_paths"] {
        Yaml::Array(v) => v.iter().filter_map(Yaml::as_str).collect(),
        _ => return Err(bad("no `relative_file_paths` list".into())),
    };
    if listed.is_empty() {
        return Err(bad("`relative_file_paths` is empty".into()));
    }
    let files = listed
        .iter()
        .map(|name| {
            // Names are relative to the folder; older bags repeat the folder's name.
            let direct = path.join(name);
            if direct.is_file() {
                return Ok(direct);
            }
            let by_name = path.join(Path::new(name).file_name().unwrap_or_default());
            if by_name.is_file() {
                return Ok(by_name);
            }
            Err(bad(format!("its file `{name}` is not in the folder")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(RecordingFiles {
        storage,
        files,
        compression,
    })
}

/// The file to read for `path` when it is a recording of one file: `path`
/// itself, or the one file of a rosbag2 folder. A split bag is refused (read
/// it with [`resolve_bag`]).
pub fn resolve_recording(path: &Path) -> Result<PathBuf, RecordingError> {
    let bag = resolve_bag(path)?;
    match bag.single() {
        Some(one) => Ok(one.to_path_buf()),
        None => Err(RecordingError::MissingData {
            path: path.to_path_buf(),
            problem: format!(
                "a split bag of {} files where one file is needed",
                bag.files.len()
            ),
        }),
    }
}

/// Channels, counts and time span of a recording of one or several files:
/// counts summed by topic, the span from the first message to the last.
pub fn read_recording_summary(files: &RecordingFiles) -> Result<McapSummary, RecordingError> {
    let mut out = McapSummary::default();
    for file in &files.files {
        let summary_of = |real: &Path| match files.storage {
            Storage::Sqlite3 => crate::db3::read_db3_summary_named(real, file),
            _ => crate::mcap_io::reader::read_summary_named(real, file),
        };
        let one = if files.compression == Compression::ZstdFile {
            // The summary is at the end of the storage file: all of it is
            // decompressed (to a temporary file) to find it.
            let (temp, cut) = crate::compressed::decompress_to_temp(file)?;
            if let Some(e) = cut {
                return Err(e);
            }
            summary_of(temp.path())?
        } else {
            summary_of(file)?
        };
        out.message_count += one.message_count;
        out.start_time_ns = min_some(out.start_time_ns, one.start_time_ns, u64::min);
        out.end_time_ns = min_some(out.end_time_ns, one.end_time_ns, u64::max);
        for c in one.channels {
            match out.channels.iter_mut().find(|o| same_channel(o, &c)) {
                Some(o) => o.message_count += c.message_count,
                None => out.channels.push(c),
            }
        }
    }
    out.channels
        .sort_by(|a, b| a.topic.cmp(&b.topic).then(a.id.cmp(&b.id)));
    Ok(out)
}

/// The files of a split bag each number their channels: the same topic of
/// the same type is one channel.
fn same_channel(a: &ChannelSummary, b: &ChannelSummary) -> bool {
    a.topic == b.topic && a.schema_name == b.schema_name && a.message_encoding == b.message_encoding
}

fn min_some(a: Option<u64>, b: Option<u64>, pick: fn(u64, u64) -> u64) -> Option<u64> {
    match (a, b) {
        (Some(a), Some(b)) => Some(pick(a, b)),
        (a, b) => a.or(b),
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
    fn a_split_bag_is_its_files_in_the_listed_order() {
        let split = ONE.replace(
            "    - run_0.mcap\n",
            "    - run_1.mcap\n    - sub/run_0.mcap\n",
        );
        let d = bag(&split, &["run_0.mcap", "run_1.mcap"]);
        let b = resolve_bag(d.path()).unwrap();
        assert_eq!(b.storage, Storage::Mcap);
        assert_eq!(
            b.files,
            vec![d.path().join("run_1.mcap"), d.path().join("run_0.mcap")]
        );
        let msg = resolve_recording(d.path()).unwrap_err().to_string();
        assert!(msg.contains("split bag of 2 files"), "{msg}");

        let sqlite = ONE
            .replace("run_0.mcap", "run_0.db3")
            .replace("mcap\n", "sqlite3\n");
        let d = bag(&sqlite, &["run_0.db3"]);
        let b = resolve_bag(d.path()).unwrap();
        assert_eq!(b.storage, Storage::Sqlite3);
        assert_eq!(b.single(), Some(d.path().join("run_0.db3").as_path()));
        assert_eq!(storage_of_file(Path::new("a/b.DB3")), Storage::Sqlite3);
        assert_eq!(storage_of_file(Path::new("a.log.gz")), Storage::Other);
    }

    #[test]
    fn what_is_not_read_says_what_to_do() {
        let e = |text: &str, files: &[&str]| {
            let d = bag(text, files);
            resolve_bag(d.path()).unwrap_err().to_string()
        };
        let other = ONE.replace("identifier: mcap\n", "identifier: rosbag_v2\n");
        assert!(e(&other, &["run_0.mcap"]).contains("`rosbag_v2` is not read"));
        let split = ONE.replace("    - run_0.mcap\n", "    - run_0.mcap\n    - run_1.mcap\n");
        let msg = e(&split, &["run_0.mcap"]);
        assert!(msg.contains("`run_1.mcap` is not in the folder"), "{msg}");
        assert!(e(ONE, &[]).contains("`run_0.mcap` is not in the folder"));
        assert!(e("a: [", &[]).contains("not YAML"));
        assert!(e("other: 1\n", &[]).contains("rosbag2_bagfile_information"));
        let d = tempfile::tempdir().unwrap();
        let msg = resolve_recording(d.path()).unwrap_err().to_string();
        assert!(msg.contains("without metadata.yaml"), "{msg}");
    }
}
