//! A file is whole or absent. Every output is written under a temporary name
//! beside its final one (`.<name>.<random>.partial`, in the same directory,
//! so the rename stays on one filesystem), synced to disk, then renamed over
//! the final name. On any failure (a full disk, a failed writer, a panic
//! unwinding through it) the temporary file is removed and an existing file
//! of the final name is left as it was. A process killed mid-write leaves at
//! most a `.partial` file, never a truncated file under the final name.

use std::io::{BufWriter, Write};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

/// Writing one file failed; nothing was left under its final name.
#[derive(Debug, thiserror::Error)]
#[error("writing {}: {error}", path.display())]
pub struct WholeFileError {
    pub path: PathBuf,
    pub error: std::io::Error,
}

impl WholeFileError {
    fn new(path: &Path, error: std::io::Error) -> WholeFileError {
        WholeFileError {
            path: path.to_path_buf(),
            error,
        }
    }
}

/// A file being written; becomes `path` on [`WholeFile::commit`], and is
/// removed if dropped before.
pub struct WholeFile {
    path: PathBuf,
    writer: BufWriter<tempfile::NamedTempFile>,
}

impl WholeFile {
    /// Starts writing `path` (its directory must exist).
    pub fn create(path: &Path) -> Result<WholeFile, WholeFileError> {
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tmp = tempfile::Builder::new()
            .prefix(&format!(".{name}."))
            .suffix(".partial")
            // The usual mode of a new file (the umask applies), not tempfile's 0600.
            .permissions(std::fs::Permissions::from_mode(0o666))
            .tempfile_in(dir)
            .map_err(|e| WholeFileError::new(path, e))?;
        Ok(WholeFile {
            path: path.to_path_buf(),
            writer: BufWriter::with_capacity(1 << 20, tmp),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flushes, syncs and renames the file to its final name.
    pub fn commit(self) -> Result<(), WholeFileError> {
        let path = self.path;
        let tmp = self
            .writer
            .into_inner()
            .map_err(|e| WholeFileError::new(&path, e.into_error()))?;
        tmp.as_file()
            .sync_all()
            .map_err(|e| WholeFileError::new(&path, e))?;
        tmp.persist(&path)
            .map_err(|e| WholeFileError::new(&path, e.error))?;
        Ok(())
    }
}

impl Write for WholeFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.writer.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.writer.flush()
    }
}

/// Writes `path` through `fill`, whole or not at all. `fill`'s error type
/// only needs to come from an I/O error; it is returned as it is.
pub fn write_with<E>(
    path: &Path,
    fill: impl FnOnce(&mut WholeFile) -> Result<(), E>,
) -> Result<(), E>
where
    E: From<WholeFileError>,
{
    let mut f = WholeFile::create(path)?;
    fill(&mut f)?;
    f.commit()?;
    Ok(())
}

/// Writes `bytes` to `path`, whole or not at all.
pub fn write(path: &Path, bytes: &[u8]) -> Result<(), WholeFileError> {
    write_with(path, |f| {
        f.write_all(bytes).map_err(|e| WholeFileError::new(path, e))
    })
}

/// Whether `name` is a temporary file of this crate (left by a killed process).
pub fn is_partial(name: &str) -> bool {
    name.starts_with('.') && name.ends_with(".partial")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_written_file_is_there_whole_and_nothing_else() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("out.txt");
        write(&p, b"hello").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"hello");
        assert_eq!(names(d.path()), ["out.txt"]);
        let mode = std::fs::metadata(&p).unwrap().permissions().mode() & 0o777;
        assert_ne!(mode, 0o600, "the usual mode, not a temporary file's");
    }

    #[test]
    fn a_failed_writer_leaves_the_old_file_and_no_temporary() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("out.txt");
        write(&p, b"old").unwrap();
        let r: Result<(), WholeFileError> = write_with(&p, |f| {
            f.write_all(b"half of the new").unwrap();
            Err(WholeFileError::new(
                &p,
                std::io::Error::other("the writer failed"),
            ))
        });
        assert!(r.unwrap_err().to_string().contains("the writer failed"));
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(names(d.path()), ["out.txt"]);
    }

    #[test]
    fn a_missing_directory_is_an_error_that_names_the_file() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("no/such/dir/out.txt");
        let e = write(&p, b"x").unwrap_err();
        assert!(e.to_string().contains("no/such/dir/out.txt"), "{e}");
    }

    #[test]
    fn partial_names_are_recognised() {
        assert!(is_partial(".map.svg.Ab12Cd.partial"));
        assert!(!is_partial("map.svg"));
    }
}
