//! Reading a model: its file, its includes, its statements.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use super::resolve::resolve;
use super::*;
use crate::error::{ErrorKind, ModelError, ModelErrors, Span};
use crate::parse::{parse_statements, SpannedStmt, Stmt};

/// The text of ontology file `path`: a regular file (not a device, a FIFO
/// or a directory: `include "/dev/zero"` would read forever) of at most
/// [`MAX_SOURCE_BYTES`], in UTF-8. The error is the reason, for
/// [`ErrorKind::Include`].
pub fn read_source(path: &Path) -> Result<String, String> {
    use std::io::Read;
    let not_regular = |m: &std::fs::Metadata| {
        let t = m.file_type();
        let what = if t.is_dir() {
            "a directory"
        } else {
            use std::os::unix::fs::FileTypeExt;
            if t.is_char_device() || t.is_block_device() {
                "a device"
            } else if t.is_fifo() {
                "a FIFO"
            } else if t.is_socket() {
                "a socket"
            } else {
                "a special file"
            }
        };
        format!("it is {what}, not a regular file")
    };
    // Checked before opening (opening a FIFO would block), and again on the
    // open file (the name may have changed in between).
    let m = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !m.is_file() {
        return Err(not_regular(&m));
    }
    let f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let m = f.metadata().map_err(|e| e.to_string())?;
    if !m.is_file() {
        return Err(not_regular(&m));
    }
    let too_big = || format!("it is larger than {} MiB", MAX_SOURCE_BYTES >> 20);
    if m.len() > MAX_SOURCE_BYTES {
        return Err(too_big());
    }
    let mut bytes = Vec::with_capacity(m.len() as usize);
    f.take(MAX_SOURCE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| e.to_string())?;
    if bytes.len() as u64 > MAX_SOURCE_BYTES {
        return Err(too_big());
    }
    String::from_utf8(bytes).map_err(|e| {
        format!(
            "it is not UTF-8 text (byte offset {})",
            e.utf8_error().valid_up_to()
        )
    })
}

/// Reads an ontology file (following `include`s relative to the including file) and checks it.
pub fn load_ontology(path: &Path) -> Result<Ontology, ModelErrors> {
    let mut b = Builder::default();
    let shown = path.display().to_string();
    match read_source(path) {
        Ok(src) => b.collect(
            &src,
            &shown,
            path.parent().map(Path::to_path_buf),
            Some(path.to_path_buf()),
        ),
        Err(reason) => b.errors.push(ModelError::new(
            Span {
                file: shown.clone(),
                line: 0,
                col: 0,
            },
            ErrorKind::Include {
                path: shown,
                reason,
            },
        )),
    }
    b.finish()
}

/// Parses and checks ontology text; `file` names it in errors, and
/// `include`s are resolved relative to the current directory.
pub fn parse_ontology(src: &str, file: &str) -> Result<Ontology, ModelErrors> {
    let mut b = Builder::default();
    b.collect(src, file, None, None);
    b.finish()
}

#[derive(Default)]
struct Builder {
    stmts: Vec<SpannedStmt>,
    errors: Vec<ModelError>,
    /// Files being read (an include of one of them is a cycle).
    on_stack: HashSet<PathBuf>,
    included: HashSet<PathBuf>,
}

/// One file being read: its statements still to take, where its includes
/// are resolved from, and its canonical name.
struct Frame {
    stmts: std::vec::IntoIter<SpannedStmt>,
    dir: Option<PathBuf>,
    canon: Option<PathBuf>,
}

impl Builder {
    /// The statements of `src` with every include replaced by the included
    /// file's, depth first, on an explicit stack (an include chain of any
    /// length cannot overflow the thread's stack).
    fn collect(&mut self, src: &str, file: &str, dir: Option<PathBuf>, me: Option<PathBuf>) {
        let mut stack = vec![self.open_frame(src, file, dir, me)];
        while let Some(top) = stack.last_mut() {
            let Some(s) = top.stmts.next() else {
                if let Some(c) = stack.pop().and_then(|f| f.canon) {
                    self.on_stack.remove(&c);
                }
                continue;
            };
            let Stmt::Include(rel) = &s.stmt else {
                self.stmts.push(s);
                continue;
            };
            let p = match &top.dir {
                Some(d) => d.join(rel),
                None => PathBuf::from(rel),
            };
            if let Some(c) = p.canonicalize().ok() {
                if self.on_stack.contains(&c) {
                    self.errors.push(ModelError::new(
                        s.span.clone(),
                        ErrorKind::Include {
                            path: rel.clone(),
                            reason: "it includes itself (include cycle)".into(),
                        },
                    ));
                    continue;
                }
                if self.included.contains(&c) {
                    continue; // already read once: a diamond, not a cycle
                }
            }
            match read_source(&p) {
                Ok(text) => {
                    let shown = p.display().to_string();
                    let frame =
                        self.open_frame(&text, &shown, p.parent().map(Path::to_path_buf), Some(p));
                    stack.push(frame);
                }
                Err(reason) => self.errors.push(ModelError::new(
                    s.span.clone(),
                    ErrorKind::Include {
                        path: rel.clone(),
                        reason,
                    },
                )),
            }
        }
    }

    fn open_frame(
        &mut self,
        src: &str,
        file: &str,
        dir: Option<PathBuf>,
        me: Option<PathBuf>,
    ) -> Frame {
        let canon = me.as_ref().and_then(|p| p.canonicalize().ok());
        if let Some(c) = &canon {
            self.on_stack.insert(c.clone());
            self.included.insert(c.clone());
        }
        let stmts = match parse_statements(src, file) {
            Ok(stmts) => stmts,
            Err(e) => {
                self.errors.push(e);
                Vec::new()
            }
        };
        Frame {
            stmts: stmts.into_iter(),
            dir,
            canon,
        }
    }

    fn finish(self) -> Result<Ontology, ModelErrors> {
        let mut errors = self.errors;
        let onto = resolve(&self.stmts, &mut errors);
        if errors.is_empty() {
            Ok(onto)
        } else {
            Err(ModelErrors(errors))
        }
    }
}
