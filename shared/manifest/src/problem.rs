//! Problems found in a manifest, each with its file, line, column and field.

use std::fmt;
use std::path::PathBuf;

/// A 1-based line and column (in characters) of the manifest text.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Location {
    pub line: usize,
    pub column: usize,
}

impl Location {
    /// The location of byte `offset` in `text` (clamped to the text).
    pub fn of_offset(text: &str, offset: usize) -> Location {
        let mut offset = offset.min(text.len());
        while !text.is_char_boundary(offset) {
            offset -= 1;
        }
        let before = &text[..offset];
        let line = before.matches('\n').count() + 1;
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        let column = text[line_start..offset].chars().count() + 1;
        Location { line, column }
    }
}

/// What kind of problem it is (for programs; people read the message).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ProblemKind {
    /// The file could not be read.
    Io,
    /// Not valid TOML.
    Syntax,
    /// A key the schema does not know.
    UnknownField,
    /// A value of the wrong TOML type or an unknown enum word.
    InvalidValue,
    /// A required field is absent.
    MissingField,
    /// A node id that is not kebab-case.
    BadId,
    DuplicateId,
    /// An input written other than `"node-id/output"`.
    BadInputReference,
    /// An input names a node that does not exist.
    UnknownNode,
    /// An input names an output its node does not have.
    UnknownOutput,
    /// An input port the node's service does not have.
    UnknownInput,
    /// An output feeds an input of another payload type.
    TypeMismatch,
    /// A live view's feed (lossy by design) feeds an input that needs every
    /// batch.
    LiveFeedToDataInput,
    /// A required input of a known service is not connected.
    MissingInput,
    /// Declared outputs that differ from the catalogue's.
    OutputMismatch,
    Cycle,
    BadReplicas,
    BadDuration,
    /// `max_restarts` or `restart_delay` without `restart = "on-failure"`.
    RestartWithoutOnFailure,
    /// An explicit `path` without `[graph] allow_external_binaries = true`.
    ExternalBinaryNotAllowed,
    /// A node's `env` sets a variable that makes the process load code (see
    /// [`crate::loader_variable`]) without `[graph] allow_external_binaries = true`.
    LoaderVariableNotAllowed,
    /// A node's `env` name that is empty or holds `=` or NUL (which would set
    /// another variable than the one written).
    BadEnvName,
    /// A label aggregator's `--out` in the manifest: outputs outside the run directory.
    OutputOutsideRun,
    /// Neither or both of `service` and `path`.
    BinaryChoice,
    UnknownService,
    /// The binary of a node is not there (see [`crate::check_binaries`]).
    MissingBinary,
}

/// One problem of a manifest.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    pub file: PathBuf,
    pub location: Option<Location>,
    /// The id of the node the problem is in (`None` for the file or `[graph]`).
    pub node: Option<String>,
    /// The field, dotted for map entries: `inputs.scans`, `graph.stop_grace`.
    pub field: Option<String>,
    pub kind: ProblemKind,
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(loc) = self.location {
            write!(f, ":{}:{}", loc.line, loc.column)?;
        }
        f.write_str(": ")?;
        match (&self.node, &self.field) {
            (Some(n), Some(fl)) => write!(f, "node '{n}', field '{fl}': ")?,
            (Some(n), None) => write!(f, "node '{n}': ")?,
            (None, Some(fl)) => write!(f, "field '{fl}': ")?,
            (None, None) => {}
        }
        f.write_str(&self.message)
    }
}

impl std::error::Error for Problem {}

/// Every problem that stopped a manifest from loading.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct ManifestErrors {
    pub problems: Vec<Problem>,
}

impl fmt::Display for ManifestErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.problems.len();
        write!(
            f,
            "{n} problem{} in the manifest",
            if n == 1 { "" } else { "s" }
        )?;
        for p in &self.problems {
            write!(f, "\n  {p}")?;
        }
        Ok(())
    }
}

/// The suggestion closest to `word` among `candidates`, if it is close enough
/// to be a likely typo.
pub(crate) fn did_you_mean<'a>(
    word: &str,
    candidates: impl IntoIterator<Item = &'a str>,
) -> Option<&'a str> {
    let limit = (word.chars().count() / 3).max(1);
    candidates
        .into_iter()
        .map(|c| (edit_distance(word, c), c))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for (i, ca) in a.iter().enumerate() {
        cur[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locations_count_lines_and_characters() {
        let text = "ab\ncdé\nf";
        assert_eq!(
            Location::of_offset(text, 0),
            Location { line: 1, column: 1 }
        );
        assert_eq!(
            Location::of_offset(text, 3),
            Location { line: 2, column: 1 }
        );
        // 'é' is two bytes; 'f' on line 3
        assert_eq!(
            Location::of_offset(text, text.len() - 1),
            Location { line: 3, column: 1 }
        );
        assert_eq!(
            Location::of_offset(text, 7),
            Location { line: 2, column: 4 }
        );
    }

    #[test]
    fn suggests_close_words_only() {
        assert_eq!(
            did_you_mean("scan-redaer", ["scan-reader", "segmenter"]),
            Some("scan-reader")
        );
        assert_eq!(did_you_mean("zzz", ["scan-reader", "segmenter"]), None);
    }
}
