//! Segment map files: labelled line segments of a whole map.
//!
//! Three formats, chosen by the file extension:
//!
//! * `.map` — the radish-rm format, one segment a line:
//!   `ID:  (x1,y1) -- (x2,y2) LABEL` with `LABEL` one of `W`, `D`, `O`
//!   (optional here). Its coordinates are in a unit where a door measures
//!   about 0.09, so `scale = 10.0` gives metres. The group of a segment is
//!   the prefix of its id before the last `_` (`L1` for `L1_7`): in
//!   radish-rm it holds one corridor.
//! * `.csv` — a header line naming the columns (any order) `id,x1,y1,x2,y2`
//!   and optionally `label` (`door`/`wall`/`other` or `D`/`W`/`O`, may be
//!   empty) and `group`. Lines starting with `#` and blank lines are skipped.
//! * `.json` — a list of objects, or `{"segments": [...]}`, each object with
//!   `id`, `x1`, `y1`, `x2`, `y2` and optionally `label` and `group`.
//!
//! Reading multiplies every coordinate by `scale`. A map is refused with a
//! [`SegmentMapError`] naming the file, the place (line and column, or record
//! and field) and the problem: malformed lines, non-numbers, unknown labels,
//! NaN or infinite coordinates, zero-length segments and duplicate ids.
//! Writing (`.csv` or `.json`) goes to a temporary file in the same folder
//! that is renamed over the target, so a reader never sees half a file.

use geometry::{Label, Segment};
use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// One segment as a map file gives it: its id, optional label and optional group.
#[derive(Debug, Clone, PartialEq)]
pub struct MapFileSegment {
    pub id: String,
    pub segment: Segment,
    pub label: Option<Label>,
    /// A grouping of segments given by the file, e.g. the `L1` prefix of the
    /// radish-rm ids (one corridor there).
    pub group: Option<String>,
}

/// A segment map read from a file.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentMapFile {
    pub path: PathBuf,
    pub segments: Vec<MapFileSegment>,
}

impl SegmentMapFile {
    /// A dense number per group (radish-rm `Lk` prefixes), in order of first
    /// appearance; segments without a group share one number.
    pub fn group_ids(&self) -> Vec<u32> {
        let mut ids: std::collections::HashMap<&str, u32> = std::collections::HashMap::new();
        self.segments
            .iter()
            .map(|r| {
                let g = r.group.as_deref().unwrap_or("");
                let next = ids.len() as u32;
                *ids.entry(g).or_insert(next)
            })
            .collect()
    }
}

/// Where in a file a problem is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Place {
    /// 1-based line and column (column of the offending text).
    Line { line: usize, column: usize },
    /// 0-based record of a JSON file, and the field if one is at fault.
    Record { index: usize, field: Option<String> },
}

impl fmt::Display for Place {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Place::Line { line, column } => write!(f, "line {line}, column {column}"),
            Place::Record {
                index,
                field: Some(field),
            } => {
                write!(f, "record {index}, field '{field}'")
            }
            Place::Record { index, field: None } => write!(f, "record {index}"),
        }
    }
}

/// What is wrong at a [`Place`].
#[derive(Debug, Clone, PartialEq)]
pub enum Problem {
    /// The text does not have the expected shape; says what was expected.
    Malformed(String),
    NotANumber {
        field: String,
        text: String,
    },
    NonFinite {
        field: String,
    },
    UnknownLabel(String),
    MissingField(String),
    ZeroLength,
    DuplicateId {
        id: String,
        first: Place,
    },
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Problem::Malformed(what) => write!(f, "malformed: {what}"),
            Problem::NotANumber { field, text } => write!(f, "{field} '{text}' is not a number"),
            Problem::NonFinite { field } => write!(f, "{field} is not finite (NaN or infinite)"),
            Problem::UnknownLabel(l) => {
                write!(f, "unknown label '{l}' (expected door/wall/other or D/W/O)")
            }
            Problem::MissingField(name) => write!(f, "missing field '{name}'"),
            Problem::ZeroLength => write!(f, "zero-length segment (both endpoints equal)"),
            Problem::DuplicateId { id, first } => {
                write!(f, "duplicate id '{id}' (first at {first})")
            }
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum SegmentMapError {
    #[error("{}: {error}", path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{}: unsupported segment map format (expected extension {expected})", path.display())]
    UnsupportedFormat {
        path: PathBuf,
        expected: &'static str,
    },
    #[error("{}: scale {scale} must be finite and positive", path.display())]
    BadScale { path: PathBuf, scale: f64 },
    #[error("{}: {place}: {problem}", path.display())]
    Invalid {
        path: PathBuf,
        place: Place,
        problem: Problem,
    },
    #[error("{}: line {line}, column {column}: JSON: {message}", path.display())]
    Json {
        path: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{}: cannot write segment {index}: {problem}", path.display())]
    Unwritable {
        path: PathBuf,
        index: usize,
        problem: String,
    },
}

#[derive(Clone, Copy, PartialEq)]
enum Format {
    Map,
    Csv,
    Json,
}

fn format_of(path: &Path) -> Option<Format> {
    let ext = path.extension()?.to_str()?.to_ascii_lowercase();
    match ext.as_str() {
        "map" => Some(Format::Map),
        "csv" => Some(Format::Csv),
        "json" => Some(Format::Json),
        _ => None,
    }
}

/// Reads a segment map (`.map`, `.csv` or `.json`), multiplying every
/// coordinate by `scale` (10 turns radish-rm units into metres).
pub fn read_segment_map(path: &Path, scale: f64) -> Result<SegmentMapFile, SegmentMapError> {
    let format = format_of(path).ok_or_else(|| SegmentMapError::UnsupportedFormat {
        path: path.to_path_buf(),
        expected: ".map, .csv or .json",
    })?;
    let text = std::fs::read_to_string(path).map_err(|error| SegmentMapError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    parse_segment_map(&text, path, format_of_public(format), scale).map(|segments| SegmentMapFile {
        path: path.to_path_buf(),
        segments,
    })
}

/// The formats [`parse_segment_map`] understands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SegmentMapFormat {
    Map,
    Csv,
    Json,
}

fn format_of_public(f: Format) -> SegmentMapFormat {
    match f {
        Format::Map => SegmentMapFormat::Map,
        Format::Csv => SegmentMapFormat::Csv,
        Format::Json => SegmentMapFormat::Json,
    }
}

/// Parses segment map text already in memory; `path` only names it in errors.
pub fn parse_segment_map(
    text: &str,
    path: &Path,
    format: SegmentMapFormat,
    scale: f64,
) -> Result<Vec<MapFileSegment>, SegmentMapError> {
    if !(scale.is_finite() && scale > 0.0) {
        return Err(SegmentMapError::BadScale {
            path: path.to_path_buf(),
            scale,
        });
    }
    let invalid = |place: Place, problem: Problem| SegmentMapError::Invalid {
        path: path.to_path_buf(),
        place,
        problem,
    };
    let raw = match format {
        SegmentMapFormat::Map => parse_map_text(text).map_err(|(p, q)| invalid(p, q))?,
        SegmentMapFormat::Csv => parse_csv_text(text).map_err(|(p, q)| invalid(p, q))?,
        SegmentMapFormat::Json => parse_json_text(text, path)?,
    };
    // Every record checked first (in file order, so the first problem is
    // the one reported), ids borrowed: no copy of a million ids.
    let mut seen: HashMap<&str, usize> = HashMap::with_capacity(raw.len());
    for (i, r) in raw.iter().enumerate() {
        let c = [r.x1 * scale, r.y1 * scale, r.x2 * scale, r.y2 * scale];
        for (name, v) in ["x1", "y1", "x2", "y2"].iter().zip(c) {
            if !v.is_finite() {
                return Err(invalid(
                    r.place_of(name),
                    Problem::NonFinite {
                        field: name.to_string(),
                    },
                ));
            }
        }
        if c[0] == c[2] && c[1] == c[3] {
            return Err(invalid(r.place.clone(), Problem::ZeroLength));
        }
        if let Some(&first) = seen.get(r.id.as_str()) {
            return Err(invalid(
                r.place.clone(),
                Problem::DuplicateId {
                    id: r.id.clone(),
                    first: raw[first].place.clone(),
                },
            ));
        }
        seen.insert(&r.id, i);
    }
    drop(seen);
    Ok(raw
        .into_iter()
        .map(|r| MapFileSegment {
            segment: Segment::from_coords(r.x1 * scale, r.y1 * scale, r.x2 * scale, r.y2 * scale),
            id: r.id,
            label: r.label,
            group: r.group,
        })
        .collect())
}

/// A record as parsed, before the checks common to all formats.
struct RawRecord {
    id: String,
    x1: f64,
    y1: f64,
    x2: f64,
    y2: f64,
    label: Option<Label>,
    group: Option<String>,
    place: Place,
    /// Line and column of each coordinate (text formats), for error places.
    columns: [(usize, usize); 4],
}

impl RawRecord {
    /// A record of a text format, its id at line and column `id_at`.
    fn from_text(
        id: &str,
        coords: [f64; 4],
        label: Option<Label>,
        group: Option<String>,
        (line, column): (usize, usize),
        columns: [(usize, usize); 4],
    ) -> RawRecord {
        let [x1, y1, x2, y2] = coords;
        RawRecord {
            id: id.to_string(),
            x1,
            y1,
            x2,
            y2,
            label,
            group,
            place: Place::Line { line, column },
            columns,
        }
    }

    fn place_of(&self, field: &str) -> Place {
        let k = ["x1", "y1", "x2", "y2"]
            .iter()
            .position(|f| *f == field)
            .unwrap_or(0);
        match &self.place {
            Place::Line { .. } => Place::Line {
                line: self.columns[k].0,
                column: self.columns[k].1,
            },
            Place::Record { index, .. } => Place::Record {
                index: *index,
                field: Some(field.to_string()),
            },
        }
    }
}

type LineError = (Place, Problem);

fn parse_number(field: &str, text: &str, place: Place) -> Result<f64, LineError> {
    let t = text.trim();
    match t.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err((
            place,
            Problem::NonFinite {
                field: field.to_string(),
            },
        )),
        Err(_) => Err((
            place,
            Problem::NotANumber {
                field: field.to_string(),
                text: t.to_string(),
            },
        )),
    }
}

fn parse_label(text: &str, place: Place) -> Result<Option<Label>, LineError> {
    let t = text.trim();
    if t.is_empty() {
        return Ok(None);
    }
    t.parse::<Label>()
        .map(Some)
        .map_err(|_| (place, Problem::UnknownLabel(t.to_string())))
}

/// The radish group of an id: its prefix before the last `_`.
fn group_of_id(id: &str) -> Option<String> {
    let (prefix, _) = id.rsplit_once('_')?;
    (!prefix.is_empty()).then(|| prefix.to_string())
}

/// A cursor over one line that knows the (1-based, in characters) column.
struct Cursor<'a> {
    line: usize,
    text: &'a str,
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn column(&self) -> usize {
        self.text[..self.pos].chars().count() + 1
    }
    fn place(&self) -> Place {
        Place::Line {
            line: self.line,
            column: self.column(),
        }
    }
    fn skip_ws(&mut self) {
        let rest = &self.text[self.pos..];
        self.pos += rest.len() - rest.trim_start().len();
    }
    fn expect(&mut self, token: &str, what: &str) -> Result<(), LineError> {
        self.skip_ws();
        if self.text[self.pos..].starts_with(token) {
            self.pos += token.len();
            Ok(())
        } else {
            Err((
                self.place(),
                Problem::Malformed(format!("expected '{token}' {what}")),
            ))
        }
    }
    /// Text up to (not including) the first of `stops`, or to the end.
    fn until(&mut self, stops: &[char]) -> (&'a str, usize) {
        self.skip_ws();
        let start = self.pos;
        let col = self.column();
        let rest = &self.text[start..];
        let end = rest
            .find(|c: char| stops.contains(&c))
            .unwrap_or(rest.len());
        self.pos = start + end;
        (&rest[..end], col)
    }
}

fn parse_map_text(text: &str) -> Result<Vec<RawRecord>, LineError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let trimmed = line.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let mut c = Cursor {
            line: line_no,
            text: line,
            pos: 0,
        };
        let (id, id_col) = c.until(&[':']);
        let id = id.trim();
        if id.is_empty() || id.contains(char::is_whitespace) {
            return Err((
                Place::Line {
                    line: line_no,
                    column: id_col,
                },
                Problem::Malformed("expected 'ID:  (x1,y1) -- (x2,y2) LABEL'".into()),
            ));
        }
        c.expect(":", "after the id")?;
        let mut coords = [0.0; 4];
        let mut columns = [(0usize, 0usize); 4];
        for (k, name) in ["x1", "y1", "x2", "y2"].iter().enumerate() {
            match k {
                0 => c.expect("(", "before x1")?,
                1 | 3 => c.expect(",", &format!("before {name}"))?,
                2 => {
                    c.expect("--", "between the two points")?;
                    c.expect("(", "before x2")?;
                }
                _ => {}
            }
            let (t, col) = c.until(&[',', ')']);
            columns[k] = (line_no, col);
            coords[k] = parse_number(
                name,
                t,
                Place::Line {
                    line: line_no,
                    column: col,
                },
            )?;
            if k == 1 || k == 3 {
                c.expect(")", &format!("after {name}"))?;
            }
        }
        c.skip_ws();
        let label_col = c.column();
        let rest = c.text[c.pos..].trim();
        if rest.contains(char::is_whitespace) {
            return Err((
                Place::Line {
                    line: line_no,
                    column: label_col,
                },
                Problem::Malformed(format!("trailing text '{rest}' after the label")),
            ));
        }
        let label = parse_label(
            rest,
            Place::Line {
                line: line_no,
                column: label_col,
            },
        )?;
        out.push(RawRecord::from_text(
            id,
            coords,
            label,
            group_of_id(id),
            (line_no, id_col),
            columns,
        ));
    }
    Ok(out)
}

/// Lines of a text, counted as a reader moves forward through it: each
/// call costs only the bytes since the last one (records come in order).
struct LineCounter<'a> {
    text: &'a str,
    at: usize,
    line: usize,
    line_start: usize,
}

impl<'a> LineCounter<'a> {
    fn new(text: &'a str) -> Self {
        LineCounter {
            text,
            at: 0,
            line: 1,
            line_start: 0,
        }
    }

    /// The line (from 1) of byte `at`, and how many characters of that line
    /// come before it. `at` before the last call's starts over from the top.
    fn place(&mut self, at: usize) -> (usize, usize) {
        let at = at.min(self.text.len());
        if at < self.at {
            *self = LineCounter::new(self.text);
        }
        let step = &self.text[self.at..at];
        if let Some(i) = step.rfind('\n') {
            self.line += step.matches('\n').count();
            self.line_start = self.at + i + 1;
        }
        self.at = at;
        (self.line, self.text[self.line_start..at].chars().count())
    }
}

/// Where each of the first `n` fields of the CSV record at the start of
/// `raw` begins, for error messages: (lines after the record's first, column
/// in characters from 1). A quoted field runs to its closing quote (`""` is
/// a quote inside it) and may hold newlines.
fn field_places(raw: &str, n: usize) -> Vec<(usize, usize)> {
    let mut places = Vec::with_capacity(n);
    let mut chars = raw.chars().peekable();
    let (mut line, mut column) = (0, 1);
    while places.len() < n {
        places.push((line, column));
        let mut quoted = false;
        if chars.peek() == Some(&'"') {
            quoted = true;
            chars.next();
            column += 1;
        }
        loop {
            match chars.next() {
                None => break,
                Some('"') if quoted => {
                    column += 1;
                    if chars.peek() == Some(&'"') {
                        chars.next();
                        column += 1;
                    } else {
                        quoted = false;
                    }
                }
                Some(',') if !quoted => {
                    column += 1;
                    break;
                }
                Some('\n' | '\r') if !quoted => break,
                Some('\n') => {
                    line += 1;
                    column = 1;
                }
                Some(_) => column += 1,
            }
        }
    }
    places
}

fn parse_csv_text(text: &str) -> Result<Vec<RawRecord>, LineError> {
    let mut out = Vec::new();
    let mut header: Option<HashMap<String, usize>> = None;
    // Field index of id, x1, y1, x2, y2, label, group, found once in the header.
    let mut at: [Option<usize>; 7] = [None; 7];
    let mut width = 0;
    // RFC 4180 CSV (quoted fields, "" inside quotes) by the `csv` crate;
    // `#` lines are comments.
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let mut record = csv::StringRecord::new();
    let mut lines = LineCounter::new(text);
    loop {
        match reader.read_record(&mut record) {
            Ok(false) => break,
            Ok(true) => {}
            Err(e) => {
                let line = e
                    .position()
                    .map_or(1, |p| LineCounter::new(text).place(p.byte() as usize).0);
                let problem = match e.kind() {
                    csv::ErrorKind::Utf8 { .. } => "a field is not UTF-8".to_string(),
                    _ => e.to_string(),
                };
                return Err((Place::Line { line, column: 1 }, Problem::Malformed(problem)));
            }
        }
        let Some(pos) = record.position() else {
            continue;
        };
        if record.iter().all(|f| f.trim().is_empty()) {
            continue;
        }
        // The record's place in the source, counted in '\n' lines as every
        // other message is (the reader also ends records at a lone '\r', and
        // its own position can point at skipped empty or comment lines).
        let mut start = pos.byte() as usize;
        loop {
            let rest = &text[start..];
            if rest.starts_with(['\n', '\r']) {
                start += 1;
            } else if rest.starts_with('\u{feff}') {
                // The byte-order mark the reader drops.
                start += '\u{feff}'.len_utf8();
            } else if rest.starts_with('#') {
                // A comment line the reader skipped.
                start += rest.find('\n').map_or(rest.len(), |i| i + 1);
            } else {
                break;
            }
        }
        let (line_no, base_column) = lines.place(start);
        // Each field and its line and column (in characters, from 1): a
        // quoted field may hold a newline, so later fields are on later lines.
        let places = field_places(&text[start..], record.len());
        let fields: Vec<(&str, (usize, usize))> = record
            .iter()
            .zip(
                places
                    .into_iter()
                    .map(|(off, c)| (line_no + off, if off == 0 { c + base_column } else { c })),
            )
            .collect();
        if header.is_none() {
            let mut map = HashMap::new();
            for (name, (line, col)) in &fields {
                let name = name
                    .trim()
                    .trim_start_matches('\u{feff}')
                    .to_ascii_lowercase();
                if map.insert(name.clone(), map.len()).is_some() {
                    return Err((
                        Place::Line {
                            line: *line,
                            column: *col,
                        },
                        Problem::Malformed(format!("column '{name}' appears twice in the header")),
                    ));
                }
            }
            for required in ["id", "x1", "y1", "x2", "y2"] {
                if !map.contains_key(required) {
                    return Err((
                        Place::Line {
                            line: line_no,
                            column: 1,
                        },
                        Problem::MissingField(format!(
                            "{required} (header must name id,x1,y1,x2,y2[,label][,group])"
                        )),
                    ));
                }
            }
            width = fields.len();
            for (slot, name) in at
                .iter_mut()
                .zip(["id", "x1", "y1", "x2", "y2", "label", "group"])
            {
                *slot = map.get(name).copied();
            }
            header = Some(map);
            continue;
        }
        if fields.len() != width {
            return Err((
                Place::Line {
                    line: line_no,
                    column: 1,
                },
                Problem::Malformed(format!("{} fields, the header has {width}", fields.len())),
            ));
        }
        let field = |k: usize| at[k].map(|j| fields[j]);
        let (id, (id_line, id_col)) = field(0).unwrap_or(("", (line_no, 1)));
        let id = id.trim();
        if id.is_empty() {
            return Err((
                Place::Line {
                    line: id_line,
                    column: id_col,
                },
                Problem::MissingField("id".into()),
            ));
        }
        let mut coords = [0.0; 4];
        let mut columns = [(0usize, 0usize); 4];
        for (k, name) in ["x1", "y1", "x2", "y2"].iter().enumerate() {
            let (t, (line, col)) = field(1 + k).unwrap_or(("", (line_no, 1)));
            columns[k] = (line, col);
            coords[k] = parse_number(name, t, Place::Line { line, column: col })?;
        }
        let label = match field(5) {
            Some((t, (line, col))) => parse_label(t, Place::Line { line, column: col })?,
            None => None,
        };
        let group = field(6)
            .map(|(t, _)| t.trim().to_string())
            .filter(|g| !g.is_empty());
        out.push(RawRecord::from_text(
            id,
            coords,
            label,
            group,
            (id_line, id_col),
            columns,
        ));
    }
    if header.is_none() {
        return Err((
            Place::Line { line: 1, column: 1 },
            Problem::MissingField("header line id,x1,y1,x2,y2[,label][,group]".into()),
        ));
    }
    Ok(out)
}

fn parse_json_text(text: &str, path: &Path) -> Result<Vec<RawRecord>, SegmentMapError> {
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| SegmentMapError::Json {
            path: path.to_path_buf(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
    let invalid = |index: usize, field: Option<&str>, problem: Problem| SegmentMapError::Invalid {
        path: path.to_path_buf(),
        place: Place::Record {
            index,
            field: field.map(str::to_string),
        },
        problem,
    };
    let list = match &value {
        serde_json::Value::Array(list) => list,
        serde_json::Value::Object(map) => match map.get("segments") {
            Some(serde_json::Value::Array(list)) => list,
            _ => {
                return Err(invalid(
                    0,
                    Some("segments"),
                    Problem::Malformed(
                        "expected a list of segments or {\"segments\": [...]}".into(),
                    ),
                ))
            }
        },
        _ => {
            return Err(invalid(
                0,
                None,
                Problem::Malformed("expected a list of segments or {\"segments\": [...]}".into()),
            ))
        }
    };
    let mut out = Vec::with_capacity(list.len());
    for (index, item) in list.iter().enumerate() {
        let Some(obj) = item.as_object() else {
            return Err(invalid(
                index,
                None,
                Problem::Malformed("expected an object".into()),
            ));
        };
        let id = match obj.get("id") {
            Some(serde_json::Value::String(s)) if !s.trim().is_empty() => s.trim().to_string(),
            Some(serde_json::Value::Number(n)) => n.to_string(),
            Some(_) => {
                return Err(invalid(
                    index,
                    Some("id"),
                    Problem::Malformed("expected a non-empty string".into()),
                ))
            }
            None => return Err(invalid(index, None, Problem::MissingField("id".into()))),
        };
        let mut coords = [0.0; 4];
        for (k, name) in ["x1", "y1", "x2", "y2"].iter().enumerate() {
            coords[k] = match obj.get(*name) {
                Some(serde_json::Value::Number(n)) => match n.as_f64() {
                    Some(v) if v.is_finite() => v,
                    _ => {
                        return Err(invalid(
                            index,
                            Some(name),
                            Problem::NonFinite {
                                field: name.to_string(),
                            },
                        ))
                    }
                },
                // NaN and infinities cannot be JSON numbers; writers emit null.
                Some(serde_json::Value::Null) => {
                    return Err(invalid(
                        index,
                        Some(name),
                        Problem::NonFinite {
                            field: name.to_string(),
                        },
                    ))
                }
                Some(serde_json::Value::String(s)) => {
                    parse_number(name, s, Place::Record { index, field: None })
                        .map_err(|(_, p)| invalid(index, Some(name), p))?
                }
                Some(other) => {
                    return Err(invalid(
                        index,
                        Some(name),
                        Problem::NotANumber {
                            field: name.to_string(),
                            text: other.to_string(),
                        },
                    ))
                }
                None => {
                    return Err(invalid(
                        index,
                        None,
                        Problem::MissingField(name.to_string()),
                    ))
                }
            };
        }
        let label = match obj.get("label") {
            None | Some(serde_json::Value::Null) => None,
            Some(serde_json::Value::String(s)) => {
                parse_label(s, Place::Record { index, field: None })
                    .map_err(|(_, p)| invalid(index, Some("label"), p))?
            }
            Some(other) => {
                return Err(invalid(
                    index,
                    Some("label"),
                    Problem::UnknownLabel(other.to_string()),
                ))
            }
        };
        let group = match obj.get("group") {
            None | Some(serde_json::Value::Null) => None,
            Some(serde_json::Value::String(s)) => Some(s.clone()).filter(|g| !g.is_empty()),
            Some(other) => Some(other.to_string()),
        };
        out.push(RawRecord {
            id,
            x1: coords[0],
            y1: coords[1],
            x2: coords[2],
            y2: coords[3],
            label,
            group,
            place: Place::Record { index, field: None },
            columns: [(0, 0); 4],
        });
    }
    Ok(out)
}

/// Writes segments as `.csv` or `.json` (by extension), atomically: the text
/// goes to a temporary file beside `path`, which is then renamed over it.
/// Coordinates are written in full precision, so reading back gives the same
/// numbers.
pub fn write_segment_map(path: &Path, segments: &[MapFileSegment]) -> Result<(), SegmentMapError> {
    let format = match format_of(path) {
        Some(Format::Csv) => Format::Csv,
        Some(Format::Json) => Format::Json,
        _ => {
            return Err(SegmentMapError::UnsupportedFormat {
                path: path.to_path_buf(),
                expected: ".csv or .json",
            })
        }
    };
    let unwritable = |index: usize, problem: String| SegmentMapError::Unwritable {
        path: path.to_path_buf(),
        index,
        problem,
    };
    for (index, r) in segments.iter().enumerate() {
        if !r.segment.is_finite() {
            return Err(unwritable(index, "coordinates are not finite".into()));
        }
        if r.id.trim().is_empty() || r.id.trim() != r.id {
            return Err(unwritable(
                index,
                format!("id '{}' is empty or has outer spaces", r.id),
            ));
        }
        // Commas, quotes and newlines are quoted in CSV; only a leading `#`
        // would read back as a comment line.
        if format == Format::Csv && r.id.starts_with('#') {
            return Err(unwritable(
                index,
                format!(
                    "id '{}' starts with '#', which reads as a comment in CSV",
                    r.id
                ),
            ));
        }
    }
    let text = match format {
        Format::Csv => {
            let with_group = segments.iter().any(|r| r.group.is_some());
            let mut w = csv::WriterBuilder::new()
                .flexible(false)
                .from_writer(Vec::new());
            let csv_error = |e: csv::Error| unwritable(0, e.to_string());
            let mut header = vec!["id", "x1", "y1", "x2", "y2", "label"];
            if with_group {
                header.push("group");
            }
            w.write_record(&header).map_err(csv_error)?;
            for r in segments {
                let g = &r.segment;
                let mut row = vec![
                    r.id.clone(),
                    g.a.x.to_string(),
                    g.a.y.to_string(),
                    g.b.x.to_string(),
                    g.b.y.to_string(),
                    r.label.map(Label::as_str).unwrap_or("").to_string(),
                ];
                if with_group {
                    row.push(r.group.clone().unwrap_or_default());
                }
                w.write_record(&row).map_err(csv_error)?;
            }
            let bytes = w.into_inner().map_err(|e| unwritable(0, e.to_string()))?;
            String::from_utf8(bytes).map_err(|e| unwritable(0, e.to_string()))?
        }
        _ => {
            let list: Vec<serde_json::Value> = segments
                .iter()
                .map(|r| {
                    let g = &r.segment;
                    let mut o = serde_json::Map::new();
                    o.insert("id".into(), r.id.clone().into());
                    o.insert("x1".into(), g.a.x.into());
                    o.insert("y1".into(), g.a.y.into());
                    o.insert("x2".into(), g.b.x.into());
                    o.insert("y2".into(), g.b.y.into());
                    if let Some(l) = r.label {
                        o.insert("label".into(), l.as_str().into());
                    }
                    if let Some(gr) = &r.group {
                        o.insert("group".into(), gr.clone().into());
                    }
                    serde_json::Value::Object(o)
                })
                .collect();
            let doc = serde_json::json!({ "segments": list });
            let mut s =
                serde_json::to_string_pretty(&doc).map_err(|e| unwritable(0, e.to_string()))?;
            s.push('\n');
            s
        }
    };
    write_atomically(path, text.as_bytes())
}

fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), SegmentMapError> {
    whole_file::write(path, bytes).map_err(|e| SegmentMapError::Io {
        path: path.to_path_buf(),
        error: e.error,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str, format: SegmentMapFormat) -> Result<Vec<MapFileSegment>, SegmentMapError> {
        parse_segment_map(text, Path::new("test.x"), format, 1.0)
    }

    fn problem(r: Result<Vec<MapFileSegment>, SegmentMapError>) -> (Place, Problem) {
        match r {
            Err(SegmentMapError::Invalid { place, problem, .. }) => (place, problem),
            other => panic!("expected an Invalid error, got {other:?}"),
        }
    }

    #[test]
    fn reads_radish_lines_with_scale_and_group() {
        let text = "L1_0:  (-1.662,0.0029) -- (-1.3061,0.0039) W\nL0_3:  (1,2) -- (3,4) D\n";
        let recs =
            parse_segment_map(text, Path::new("a.map"), SegmentMapFormat::Map, 10.0).unwrap();
        assert_eq!(recs.len(), 2);
        assert_eq!(recs[0].id, "L1_0");
        assert_eq!(recs[0].group.as_deref(), Some("L1"));
        assert_eq!(recs[0].label, Some(Label::Wall));
        assert!((recs[0].segment.a.x - -16.62).abs() < 1e-12);
        assert!((recs[1].segment.b.y - 40.0).abs() < 1e-12);
        assert_eq!(recs[1].label, Some(Label::Door));
    }

    #[test]
    fn map_errors_name_line_column_and_problem() {
        let (place, p) = problem(parse("A_1: (0,0) -- (1,x) W\n", SegmentMapFormat::Map));
        assert_eq!(
            place,
            Place::Line {
                line: 1,
                column: 18
            }
        );
        assert_eq!(
            p,
            Problem::NotANumber {
                field: "y2".into(),
                text: "x".into()
            }
        );
        let (_, p) = problem(parse("A_1: (0,0) -- (1,1) Q\n", SegmentMapFormat::Map));
        assert_eq!(p, Problem::UnknownLabel("Q".into()));
        let (place, p) = problem(parse("\nA_1: (0,0) (1,1) W\n", SegmentMapFormat::Map));
        assert!(matches!(p, Problem::Malformed(_)));
        assert!(matches!(place, Place::Line { line: 2, .. }));
        let (_, p) = problem(parse("A_1: (0,NaN) -- (1,1) W\n", SegmentMapFormat::Map));
        assert_eq!(p, Problem::NonFinite { field: "y1".into() });
        let (_, p) = problem(parse("A_1: (0,inf) -- (1,1) W\n", SegmentMapFormat::Map));
        assert_eq!(p, Problem::NonFinite { field: "y1".into() });
        let (_, p) = problem(parse("A_1: (1,1) -- (1,1) W\n", SegmentMapFormat::Map));
        assert_eq!(p, Problem::ZeroLength);
        let (place, p) = problem(parse(
            "A_1: (0,0) -- (1,1) W\nA_1: (0,0) -- (2,1) W\n",
            SegmentMapFormat::Map,
        ));
        assert!(matches!(place, Place::Line { line: 2, .. }));
        assert!(matches!(p, Problem::DuplicateId { .. }));
    }

    #[test]
    fn scaling_into_overflow_is_non_finite() {
        let r = parse_segment_map(
            "A_1: (0,0) -- (1e308,1) W\n",
            Path::new("a.map"),
            SegmentMapFormat::Map,
            10.0,
        );
        assert!(matches!(problem(r).1, Problem::NonFinite { .. }));
        let r = parse_segment_map("", Path::new("a.map"), SegmentMapFormat::Map, 0.0);
        assert!(matches!(r, Err(SegmentMapError::BadScale { .. })));
    }

    #[test]
    fn csv_ids_with_commas_quotes_and_newlines_round_trip() {
        let ids = ["plain", "a,b", "say \"door\"", "two\nlines", "x y"];
        let recs: Vec<MapFileSegment> = ids
            .iter()
            .enumerate()
            .map(|(i, id)| MapFileSegment {
                id: id.to_string(),
                segment: Segment::from_coords(i as f64, 0.0, i as f64 + 1.0, 0.5),
                label: Some(Label::Wall),
                group: Some(format!("g,{i}")),
            })
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("quoted.csv");
        write_segment_map(&path, &recs).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.contains("\"a,b\"") && text.contains("\"say \"\"door\"\"\""),
            "{text}"
        );
        let back = parse(&text, SegmentMapFormat::Csv).unwrap();
        assert_eq!(back.iter().map(|r| r.id.as_str()).collect::<Vec<_>>(), ids);
        assert_eq!(back[1].group.as_deref(), Some("g,1"));
        // A number after a quoted field is found at its own column.
        let (place, p) = problem(parse(
            "id,x1,y1,x2,y2\n\"a,b\",0,0,1,zz\n",
            SegmentMapFormat::Csv,
        ));
        assert_eq!(
            place,
            Place::Line {
                line: 2,
                column: 13
            }
        );
        assert!(matches!(p, Problem::NotANumber { .. }));
        // A leading '#' would read back as a comment: refused.
        let mut hash = recs[0].clone();
        hash.id = "#1".into();
        let e = write_segment_map(&path, &[hash]).unwrap_err().to_string();
        assert!(e.contains("starts with '#'"), "{e}");
    }

    #[test]
    fn csv_with_columns_in_any_order_and_optional_label() {
        let text = "# comment\nlabel,id,x1,y1,x2,y2\ndoor,a,0,0,1,0\n,b,1,0,2,0\nD,c,2,0,3,0\n";
        let recs = parse(text, SegmentMapFormat::Csv).unwrap();
        assert_eq!(
            recs.iter().map(|r| r.label).collect::<Vec<_>>(),
            vec![Some(Label::Door), None, Some(Label::Door)]
        );
        let (place, p) = problem(parse("id,x1,y1,x2,y2\na,0,0,1\n", SegmentMapFormat::Csv));
        assert!(matches!(p, Problem::Malformed(_)));
        assert_eq!(place, Place::Line { line: 2, column: 1 });
        let (place, p) = problem(parse("id,x1,y1,x2,y2\na,0,0,1,zz\n", SegmentMapFormat::Csv));
        assert_eq!(place, Place::Line { line: 2, column: 9 });
        assert_eq!(
            p,
            Problem::NotANumber {
                field: "y2".into(),
                text: "zz".into()
            }
        );
        let (_, p) = problem(parse("id,x1,y1,x2\n", SegmentMapFormat::Csv));
        assert!(matches!(p, Problem::MissingField(_)));
    }

    #[test]
    fn json_list_or_object_and_record_errors() {
        let recs = parse(
            r#"[{"id":"a","x1":0,"y1":0,"x2":1,"y2":0,"label":"wall"}]"#,
            SegmentMapFormat::Json,
        )
        .unwrap();
        assert_eq!(recs[0].label, Some(Label::Wall));
        let recs = parse(
            r#"{"segments":[{"id":"a","x1":0,"y1":0,"x2":1,"y2":0}]}"#,
            SegmentMapFormat::Json,
        )
        .unwrap();
        assert_eq!(recs[0].label, None);
        let (place, p) = problem(parse(
            r#"[{"id":"a","x1":0,"y1":0,"x2":1,"y2":0},{"id":"b","x1":0,"y1":null,"x2":1,"y2":0}]"#,
            SegmentMapFormat::Json,
        ));
        assert_eq!(
            place,
            Place::Record {
                index: 1,
                field: Some("y1".into())
            }
        );
        assert_eq!(p, Problem::NonFinite { field: "y1".into() });
        let r = parse("[{", SegmentMapFormat::Json);
        assert!(matches!(r, Err(SegmentMapError::Json { line: 1, .. })));
    }

    /// Random lines — mutations of valid ones and plain noise — never panic,
    /// and what parses is finite, non-degenerate and unique.
    #[test]
    fn random_lines_never_panic() {
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let alphabet: Vec<char> = "L0_1:() -,.eE+-9NaNinf\u{e9}\u{1F600}WDOx\"{}[]\t"
            .chars()
            .collect();
        let seeds = [
            "L1_0:  (-1.662,0.0029) -- (-1.3061,0.0039) W",
            "id,x1,y1,x2,y2,label",
            "a,0,0,1,0,door",
            r#"[{"id":"a","x1":0,"y1":0,"x2":1,"y2":0}]"#,
        ];
        for _ in 0..4000 {
            let mut text = String::new();
            for _ in 0..(next() % 4) {
                let mut line: Vec<char> = seeds[(next() % 4) as usize].chars().collect();
                for _ in 0..(next() % 5) {
                    let c = alphabet[(next() % alphabet.len() as u64) as usize];
                    let at = (next() as usize) % (line.len() + 1);
                    match next() % 3 {
                        0 => line.insert(at, c),
                        1 if at < line.len() => {
                            line.remove(at);
                        }
                        _ if at < line.len() => line[at] = c,
                        _ => {}
                    }
                }
                text.extend(line);
                text.push('\n');
            }
            for format in [
                SegmentMapFormat::Map,
                SegmentMapFormat::Csv,
                SegmentMapFormat::Json,
            ] {
                if let Ok(recs) = parse_segment_map(&text, Path::new("r"), format, 10.0) {
                    let mut ids = std::collections::HashSet::new();
                    for r in &recs {
                        assert!(r.segment.is_finite() && r.segment.length() > 0.0);
                        assert!(ids.insert(r.id.clone()));
                    }
                } else if let Err(e) = parse_segment_map(&text, Path::new("r"), format, 10.0) {
                    assert!(!e.to_string().is_empty());
                }
            }
        }
    }
}
