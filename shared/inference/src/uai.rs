//! UAI competition file formats: networks (`.uai`), evidence (`.evid`) and the
//! MPE solution output.
//!
//! Network files start with a preamble `BAYES` or `MARKOV`, then the number of
//! variables, their cardinalities, the number of factors, one scope per factor
//! (`k v1 .. vk`), and one table per factor (`n t1 .. tn`, last scope variable
//! varying fastest). Whitespace (spaces, tabs, newlines) separates tokens
//! anywhere; `c`-lines are not part of the format and are rejected as tokens.
//!
//! lintel extension for credal networks: preamble `CREDAL` (a Bayesian network
//! with interval CPTs); each table is `n`, then the `n` lower bounds, then the
//! `n` upper bounds.
//!
//! Evidence files are read in both the UAI 2008 form (`m v1 x1 .. vm xm`) and
//! the 2010+ form (`1` sample count, then `m v1 x1 ..`); they are written in the
//! 2010+ form, which toulbar2 and `uai_eval.py` accept.

use std::fmt;
use std::io::{self, Read, Write};
use std::path::Path;

use thiserror::Error;

use crate::network::{Evidence, Network, NetworkKind, Table};

/// What went wrong in a UAI file.
/// Largest factor table a UAI file may declare (2^32 entries, 32 GiB of
/// `f64`): beyond it the file is refused before anything is allocated.
pub const MAX_TABLE_ENTRIES: usize = 1 << 32;

/// Largest cardinality of one variable. The solvers keep arrays of a
/// variable's values (and prune them pairwise), so a cardinality of 2^32
/// declared in 22 bytes asked for 34 GB, and 2^20 took three minutes to
/// solve with no factor at all; 2^16 takes half a second. lintel's own
/// networks have cardinalities below 10, and the UAI competitions' stay in
/// the hundreds.
pub const MAX_CARDINALITY: usize = 1 << 16;

/// Largest sum of the cardinalities of all variables (2^26 values, 512 MiB
/// as `f64`): many variables just under [`MAX_CARDINALITY`] are refused too,
/// before anything is allocated for them.
pub const MAX_TOTAL_VALUES: usize = 1 << 26;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum UaiProblem {
    #[error("cannot read the file: {0}")]
    Io(String),
    #[error("the file ends early: expected {expected}")]
    Truncated { expected: String },
    #[error("expected {expected}, found `{found}`")]
    NotANumber { expected: String, found: String },
    #[error("unknown preamble `{0}` (expected BAYES, MARKOV or CREDAL)")]
    Preamble(String),
    #[error("variable {var} has cardinality 0")]
    ZeroCardinality { var: usize },
    #[error("variable {var} has cardinality {cardinality}, more than {max}")]
    CardinalityTooLarge {
        var: usize,
        cardinality: usize,
        max: usize,
    },
    #[error("the variables' cardinalities add up to more than {max} values (at variable {var})")]
    TooManyValues { var: usize, max: usize },
    #[error("factor {factor}: scope names variable {var}, but the network has {count} variables")]
    BadScope {
        factor: usize,
        var: usize,
        count: usize,
    },
    #[error("factor {factor}: scope names variable {var} twice")]
    RepeatedScopeVariable { factor: usize, var: usize },
    #[error("factor {factor}: its scope's table would have more than {max} entries")]
    TableTooLarge { factor: usize, max: usize },
    #[error("factor {factor}: table has {got} entries, its scope needs {expected}")]
    TableSize {
        factor: usize,
        expected: usize,
        got: usize,
    },
    #[error("factor {factor}: entry {entry} is {value}, not a valid {what}")]
    BadValue {
        factor: usize,
        entry: usize,
        value: f64,
        what: &'static str,
    },
    #[error("evidence names variable {var}, but the network has {count} variables")]
    EvidenceVariable { var: usize, count: usize },
    #[error("evidence gives variable {var} value {value}, its cardinality is {cardinality}")]
    EvidenceValue {
        var: usize,
        value: usize,
        cardinality: usize,
    },
    #[error("unexpected extra token `{0}` after the end of the data")]
    TrailingData(String),
}

/// A problem in a UAI file, with where it was found.
#[derive(Debug, Clone, PartialEq, Error)]
pub struct UaiError {
    /// File name (or `<input>` for readers).
    pub file: String,
    /// 1-based line of the offending token (0 when not tied to a token).
    pub line: usize,
    /// 1-based index of the offending token in the file (0 when not tied to a token).
    pub token: usize,
    pub problem: UaiProblem,
}

impl fmt::Display for UaiError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line > 0 {
            write!(
                f,
                "{}:{}: token {}: {}",
                self.file, self.line, self.token, self.problem
            )
        } else {
            write!(f, "{}: {}", self.file, self.problem)
        }
    }
}

/// Whitespace tokenizer; the line of a token is only counted when an error
/// names it (counting newlines on every token would slow big files).
struct Tokens<'a> {
    file: String,
    text: &'a str,
    pos: usize,
    count: usize,
    /// Byte offset of the last token returned (the end of the text after the
    /// last token was asked for and none was left).
    last_start: usize,
    /// Recently parsed numbers: a grounded network's tables repeat a few
    /// hundred distinct values in ~10^5 entries, and comparing a token with
    /// a cached one is much cheaper than parsing it.
    floats: Vec<(&'a str, f64)>,
}

/// Slots of [`Tokens::floats`] (a power of two).
const FLOAT_CACHE: usize = 1024;

fn float_slot(t: &str) -> usize {
    let b = t.as_bytes();
    let mut h = b.len() as u64;
    for &c in &b[b.len().saturating_sub(8)..] {
        h = h.wrapping_mul(0x100_0000_01b3) ^ c as u64;
    }
    (h.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 54) as usize & (FLOAT_CACHE - 1)
}

impl<'a> Tokens<'a> {
    fn new(file: String, text: &'a str) -> Self {
        Self {
            file,
            text,
            pos: 0,
            count: 0,
            last_start: 0,
            floats: Vec::new(),
        }
    }

    fn error(&self, problem: UaiProblem) -> UaiError {
        let line = 1 + self.text.as_bytes()[..self.last_start]
            .iter()
            .filter(|&&b| b == b'\n')
            .count();
        UaiError {
            file: self.file.clone(),
            line,
            token: self.count,
            problem,
        }
    }

    fn next_token(&mut self) -> Option<&'a str> {
        let bytes = self.text.as_bytes();
        let mut pos = self.pos;
        while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if pos >= bytes.len() {
            self.pos = pos;
            self.last_start = pos;
            return None;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        self.pos = pos;
        self.count += 1;
        self.last_start = start;
        // Token boundaries are ASCII whitespace, so they are char boundaries.
        Some(&self.text[start..pos])
    }

    fn expect(&mut self, what: impl Fn() -> String) -> Result<&'a str, UaiError> {
        match self.next_token() {
            Some(t) => Ok(t),
            None => {
                self.count += 1;
                Err(self.error(UaiProblem::Truncated { expected: what() }))
            }
        }
    }

    fn usize(&mut self, what: impl Fn() -> String) -> Result<usize, UaiError> {
        let t = self.expect(&what)?;
        t.parse::<usize>().map_err(|_| {
            self.error(UaiProblem::NotANumber {
                expected: what(),
                found: t.to_string(),
            })
        })
    }

    fn f64(&mut self, what: impl Fn() -> String) -> Result<f64, UaiError> {
        let t = self.expect(&what)?;
        if self.floats.is_empty() {
            self.floats = vec![("", 0.0); FLOAT_CACHE];
        }
        let slot = float_slot(t);
        let (cached, x) = self.floats[slot];
        if cached == t {
            return Ok(x);
        }
        match t.parse::<f64>() {
            Ok(x) if !x.is_nan() => {
                self.floats[slot] = (t, x);
                Ok(x)
            }
            _ => Err(self.error(UaiProblem::NotANumber {
                expected: what(),
                found: t.to_string(),
            })),
        }
    }

    fn finish(&mut self) -> Result<(), UaiError> {
        match self.next_token() {
            None => Ok(()),
            Some(t) => Err(self.error(UaiProblem::TrailingData(t.to_string()))),
        }
    }
}

fn read_all(path: &Path) -> Result<String, UaiError> {
    std::fs::read_to_string(path).map_err(|e| UaiError {
        file: path.display().to_string(),
        line: 0,
        token: 0,
        problem: UaiProblem::Io(e.to_string()),
    })
}

fn read_reader(mut reader: impl Read, name: &str) -> Result<String, UaiError> {
    let mut s = String::new();
    reader.read_to_string(&mut s).map_err(|e| UaiError {
        file: name.to_string(),
        line: 0,
        token: 0,
        problem: UaiProblem::Io(e.to_string()),
    })?;
    Ok(s)
}

/// Reads a UAI network file.
pub fn read_uai(path: impl AsRef<Path>) -> Result<Network, UaiError> {
    let path = path.as_ref();
    let text = read_all(path)?;
    parse_uai(&text, &path.display().to_string())
}

/// Reads a UAI network from any reader; `name` is used in error messages.
pub fn read_uai_from(reader: impl Read, name: &str) -> Result<Network, UaiError> {
    let text = read_reader(reader, name)?;
    parse_uai(&text, name)
}

/// Parses the text of a UAI network file; `name` is used in error messages.
pub fn parse_uai(text: &str, name: &str) -> Result<Network, UaiError> {
    let mut t = Tokens::new(name.to_string(), text);
    let pre = t.expect(|| "the preamble BAYES, MARKOV or CREDAL".to_string())?;
    let (kind, credal) = match pre.to_ascii_uppercase().as_str() {
        "BAYES" => (NetworkKind::Bayes, false),
        "MARKOV" => (NetworkKind::Markov, false),
        "CREDAL" => (NetworkKind::Bayes, true),
        _ => return Err(t.error(UaiProblem::Preamble(pre.to_string()))),
    };
    let mut net = Network::new(kind);
    let n = t.usize(|| "the number of variables".to_string())?;
    let mut total = 0usize;
    for v in 0..n {
        let c = t.usize(|| format!("the cardinality of variable {v}"))?;
        if c == 0 {
            return Err(t.error(UaiProblem::ZeroCardinality { var: v }));
        }
        if c > MAX_CARDINALITY {
            return Err(t.error(UaiProblem::CardinalityTooLarge {
                var: v,
                cardinality: c,
                max: MAX_CARDINALITY,
            }));
        }
        total += c;
        if total > MAX_TOTAL_VALUES {
            return Err(t.error(UaiProblem::TooManyValues {
                var: v,
                max: MAX_TOTAL_VALUES,
            }));
        }
        net.add_variable(format!("x{v}"), c);
    }
    let m = t.usize(|| "the number of factors".to_string())?;
    let mut scopes = Vec::with_capacity(m.min(1 << 20));
    for f in 0..m {
        let k = t.usize(|| format!("the scope size of factor {f}"))?;
        let mut scope = Vec::with_capacity(k.min(64));
        for _ in 0..k {
            let v = t.usize(|| format!("a variable of the scope of factor {f}"))?;
            if v >= n {
                return Err(t.error(UaiProblem::BadScope {
                    factor: f,
                    var: v,
                    count: n,
                }));
            }
            if scope.contains(&v) {
                return Err(t.error(UaiProblem::RepeatedScopeVariable { factor: f, var: v }));
            }
            scope.push(v);
        }
        scopes.push(scope);
    }
    for (f, scope) in scopes.into_iter().enumerate() {
        let Some(expected) = net
            .checked_table_size(&scope)
            .filter(|&n| n <= MAX_TABLE_ENTRIES)
        else {
            return Err(t.error(UaiProblem::TableTooLarge {
                factor: f,
                max: MAX_TABLE_ENTRIES,
            }));
        };
        let got = t.usize(|| format!("the table size of factor {f}"))?;
        if got != expected {
            return Err(t.error(UaiProblem::TableSize {
                factor: f,
                expected,
                got,
            }));
        }
        let read_values = |t: &mut Tokens, what: &'static str| -> Result<Vec<f64>, UaiError> {
            // Entries are counted as they are read: a claimed size never
            // reserves memory the file does not back.
            let mut vals = Vec::with_capacity(got.min(1 << 16));
            for e in 0..got {
                let x = t.f64(|| format!("entry {e} of the table of factor {f}"))?;
                if !(x.is_finite() && x >= 0.0) || (kind == NetworkKind::Bayes && x > 1.0 + 1e-9) {
                    return Err(t.error(UaiProblem::BadValue {
                        factor: f,
                        entry: e,
                        value: x,
                        what,
                    }));
                }
                vals.push(x);
            }
            Ok(vals)
        };
        let table = if credal {
            let lower = read_values(&mut t, "lower probability")?;
            let upper = read_values(&mut t, "upper probability")?;
            Table::Interval { lower, upper }
        } else {
            let what = if kind == NetworkKind::Bayes {
                "probability"
            } else {
                "potential"
            };
            Table::Point(read_values(&mut t, what)?)
        };
        net.add_factor(scope, table);
    }
    t.finish()?;
    Ok(net)
}

fn fmt_num(x: f64) -> String {
    // Shortest representation that round-trips exactly.
    format!("{x:?}")
}

/// Writes a network in UAI format (`CREDAL` preamble if any table is an interval).
pub fn write_uai(net: &Network, out: &mut impl Write) -> io::Result<()> {
    let credal = net.is_credal();
    let pre = if credal {
        "CREDAL"
    } else {
        match net.kind {
            NetworkKind::Bayes => "BAYES",
            NetworkKind::Markov => "MARKOV",
        }
    };
    let mut s = String::new();
    s.push_str(pre);
    s.push('\n');
    s.push_str(&format!("{}\n", net.variables.len()));
    let cards: Vec<String> = net
        .variables
        .iter()
        .map(|v| v.cardinality.to_string())
        .collect();
    s.push_str(&cards.join(" "));
    s.push('\n');
    s.push_str(&format!("{}\n", net.factors.len()));
    for f in &net.factors {
        s.push_str(&f.scope.len().to_string());
        for v in &f.scope {
            s.push(' ');
            s.push_str(&v.to_string());
        }
        s.push('\n');
    }
    out.write_all(s.as_bytes())?;
    for f in &net.factors {
        let mut s = String::new();
        s.push('\n');
        let push_vals = |vals: &[f64], s: &mut String| {
            for (i, x) in vals.iter().enumerate() {
                if i > 0 {
                    s.push(' ');
                }
                s.push_str(&fmt_num(*x));
            }
            s.push('\n');
        };
        match &f.table {
            Table::Point(v) => {
                s.push_str(&format!("{}\n", v.len()));
                push_vals(v, &mut s);
                if credal {
                    // A precise CPT in a credal file is a degenerate interval.
                    push_vals(v, &mut s);
                }
            }
            Table::Interval { lower, upper } => {
                s.push_str(&format!("{}\n", lower.len()));
                push_vals(lower, &mut s);
                push_vals(upper, &mut s);
            }
        }
        out.write_all(s.as_bytes())?;
    }
    Ok(())
}

/// Reads a UAI evidence file and checks it against the network.
pub fn read_evidence(path: impl AsRef<Path>, net: &Network) -> Result<Evidence, UaiError> {
    let path = path.as_ref();
    let text = read_all(path)?;
    parse_evidence(&text, &path.display().to_string(), net)
}

/// Parses the text of a UAI evidence file (either form); `name` is used in errors.
pub fn parse_evidence(text: &str, name: &str, net: &Network) -> Result<Evidence, UaiError> {
    let count = text.split_ascii_whitespace().count();
    let mut t = Tokens::new(name.to_string(), text);
    if count == 0 {
        return Ok(Vec::new());
    }
    let first = t.usize(|| "the number of evidence variables (or samples)".to_string())?;
    // The 2008 form has exactly 1 + 2m tokens; otherwise the first token is the
    // sample count (only the first sample is read).
    let m = if count == 1 + 2 * first {
        first
    } else {
        if first == 0 {
            t.finish()?;
            return Ok(Vec::new());
        }
        t.usize(|| "the number of evidence variables".to_string())?
    };
    let mut ev = Vec::with_capacity(m.min(1 << 20));
    for _ in 0..m {
        let v = t.usize(|| "an evidence variable".to_string())?;
        if v >= net.variables.len() {
            return Err(t.error(UaiProblem::EvidenceVariable {
                var: v,
                count: net.variables.len(),
            }));
        }
        let x = t.usize(|| format!("the value of evidence variable {v}"))?;
        let c = net.variables[v].cardinality;
        if x >= c {
            return Err(t.error(UaiProblem::EvidenceValue {
                var: v,
                value: x,
                cardinality: c,
            }));
        }
        ev.push((v, x));
    }
    if first == m && count == 1 + 2 * first {
        t.finish()?;
    }
    Ok(ev)
}

/// Writes evidence in the UAI 2010+ form: `1` (one sample), then `m v1 x1 ..`.
pub fn write_evidence(evidence: &Evidence, out: &mut impl Write) -> io::Result<()> {
    let mut s = format!("1\n{}", evidence.len());
    for (v, x) in evidence {
        s.push_str(&format!(" {v} {x}"));
    }
    s.push('\n');
    out.write_all(s.as_bytes())
}

/// Writes an MPE solution in the UAI competition output form:
/// `MPE`, then `1` (one solution), then `n v1 .. vn`.
pub fn write_mpe_solution(assignment: &[usize], out: &mut impl Write) -> io::Result<()> {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(16 + 2 * assignment.len());
    let _ = write!(s, "MPE\n1\n{}", assignment.len());
    for v in assignment {
        let _ = write!(s, " {v}");
    }
    s.push('\n');
    out.write_all(s.as_bytes())
}

/// Reads an MPE solution: UAI output (`MPE`, optional `1`, `n v1 .. vn`), or
/// toulbar2's `-w` file (just the values), for a network of `n` variables.
pub fn parse_mpe_solution(text: &str, name: &str, n: usize) -> Result<Vec<usize>, UaiError> {
    let words: Vec<&str> = text.split_ascii_whitespace().collect();
    let start = words
        .iter()
        .position(|w| *w == "MPE")
        .map(|p| p + 1)
        .unwrap_or(0);
    let mut t = Tokens::new(name.to_string(), text);
    // Advance the tokenizer to keep line numbers right.
    for _ in 0..start {
        t.next_token();
    }
    let rest = words.len() - start;
    let skip = if rest == n + 2 {
        2
    } else if rest == n + 1 {
        1
    } else {
        0
    };
    if rest != n + skip {
        return Err(UaiError {
            file: name.to_string(),
            line: 0,
            token: 0,
            problem: UaiProblem::Truncated {
                expected: format!("{n} values of an assignment, found {rest} tokens"),
            },
        });
    }
    for _ in 0..skip {
        t.usize(|| "a solution count or variable count".to_string())?;
    }
    (0..n)
        .map(|i| t.usize(|| format!("the value of variable {i}")))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = "MARKOV\n3\n2 2 3\n3\n1 0\n2 0 1\n2 1 2\n\n2\n 0.436 0.564\n\n4\n 0.128 0.872\n 0.920 0.080\n\n6\n 0.210 0.333 0.457\n 0.811 0.000 0.189\n";

    fn net() -> Network {
        parse_uai(SAMPLE, "sample.uai").unwrap()
    }

    #[test]
    fn parses_the_uai_sample() {
        let n = net();
        assert_eq!(n.kind, NetworkKind::Markov);
        assert_eq!(
            n.variables
                .iter()
                .map(|v| v.cardinality)
                .collect::<Vec<_>>(),
            vec![2, 2, 3]
        );
        assert_eq!(n.factors[2].scope, vec![1, 2]);
        assert_eq!(
            n.factors[2].table,
            Table::Point(vec![0.210, 0.333, 0.457, 0.811, 0.0, 0.189])
        );
        n.validate().unwrap();
    }

    #[test]
    fn repeated_numbers_parse_like_fresh_ones() {
        // Tokens sharing their last bytes, lengths and cache slots, repeated.
        let words = [
            "0.25",
            "0.250",
            "10.25",
            "20.25",
            "0.125",
            "1e-3",
            "0.001",
            "0.3",
            "0.30000000000000004",
            "0.29442970822281167",
            "0.39442970822281167",
            "0",
            "1",
            "0.0",
        ];
        let mut vals = Vec::new();
        for i in 0..3000 {
            vals.push(words[(i * 7 + i / 13) % words.len()]);
        }
        let text = format!(
            "MARKOV\n1\n{}\n1\n1 0\n{} {}\n",
            vals.len(),
            vals.len(),
            vals.join(" ")
        );
        let net = parse_uai(&text, "repeats.uai").unwrap();
        let want: Vec<f64> = vals.iter().map(|t| t.parse().unwrap()).collect();
        assert_eq!(net.factors[0].table, Table::Point(want));
    }

    #[test]
    fn round_trips_point_and_credal_networks() {
        let n = net();
        let mut buf = Vec::new();
        write_uai(&n, &mut buf).unwrap();
        assert_eq!(
            parse_uai(std::str::from_utf8(&buf).unwrap(), "rt").unwrap(),
            n
        );

        let mut c = Network::new(NetworkKind::Bayes);
        let a = c.add_variable("x0", 2);
        let b = c.add_variable("x1", 2);
        c.add_factor(
            vec![a],
            Table::Interval {
                lower: vec![0.1, 0.3],
                upper: vec![0.7, 0.9],
            },
        );
        c.add_factor(
            vec![a, b],
            Table::Point(vec![0.25, 0.75, 1.0 / 3.0, 2.0 / 3.0]),
        );
        let mut buf = Vec::new();
        write_uai(&c, &mut buf).unwrap();
        let text = String::from_utf8(buf).unwrap();
        assert!(text.starts_with("CREDAL\n"));
        let back = parse_uai(&text, "rt").unwrap();
        // Point tables of a credal file come back as degenerate intervals.
        match &back.factors[1].table {
            Table::Interval { lower, upper } => {
                assert_eq!(lower, upper);
                assert_eq!(lower, &vec![0.25, 0.75, 1.0 / 3.0, 2.0 / 3.0]);
            }
            t => panic!("expected an interval table, got {t:?}"),
        }
        assert_eq!(back.factors[0], c.factors[0]);
    }

    #[test]
    fn errors_name_line_token_and_problem() {
        let bad_size = SAMPLE.replace("\n4\n", "\n5\n");
        let e = parse_uai(&bad_size, "f.uai").unwrap_err();
        assert_eq!(
            e.problem,
            UaiProblem::TableSize {
                factor: 1,
                expected: 4,
                got: 5
            }
        );
        assert_eq!(e.line, 12);
        assert!(e.to_string().starts_with("f.uai:12:"), "{e}");

        let bad_scope = SAMPLE.replace("2 1 2\n", "2 1 7\n");
        let e = parse_uai(&bad_scope, "f.uai").unwrap_err();
        assert_eq!(
            e.problem,
            UaiProblem::BadScope {
                factor: 2,
                var: 7,
                count: 3
            }
        );
        assert_eq!(e.line, 7);

        let truncated = &SAMPLE[..SAMPLE.len() - 7];
        let e = parse_uai(truncated, "f.uai").unwrap_err();
        assert!(matches!(e.problem, UaiProblem::Truncated { .. }), "{e}");

        let nan = SAMPLE.replace("0.920", "zero");
        let e = parse_uai(&nan, "f.uai").unwrap_err();
        assert!(
            matches!(e.problem, UaiProblem::NotANumber { ref found, .. } if found == "zero"),
            "{e}"
        );
        assert_eq!(e.line, 14);

        let e = parse_uai("BAYESIAN 1 2 0", "f.uai").unwrap_err();
        assert!(matches!(e.problem, UaiProblem::Preamble(_)));

        let e = parse_uai("BAYES 1 2 1 1 0 2 0.5 1.5", "f.uai").unwrap_err();
        assert!(
            matches!(
                e.problem,
                UaiProblem::BadValue {
                    factor: 0,
                    entry: 1,
                    ..
                }
            ),
            "{e}"
        );

        let e = read_uai("/nonexistent/dir/x.uai").unwrap_err();
        assert!(matches!(e.problem, UaiProblem::Io(_)));
        assert!(e.to_string().contains("x.uai"));
    }

    #[test]
    fn evidence_round_trips_in_both_forms() {
        let n = net();
        let ev = vec![(0, 1), (2, 2)];
        let mut buf = Vec::new();
        write_evidence(&ev, &mut buf).unwrap();
        assert_eq!(String::from_utf8(buf.clone()).unwrap(), "1\n2 0 1 2 2\n");
        assert_eq!(
            parse_evidence(std::str::from_utf8(&buf).unwrap(), "e", &n).unwrap(),
            ev
        );
        assert_eq!(parse_evidence("2 0 1 2 2", "e", &n).unwrap(), ev);
        assert_eq!(parse_evidence("1 2 1", "e", &n).unwrap(), vec![(2, 1)]);
        assert_eq!(parse_evidence("", "e", &n).unwrap(), vec![]);
        assert_eq!(parse_evidence("0", "e", &n).unwrap(), vec![]);
        let e = parse_evidence("1 2 0 1 2 3", "e.evid", &n).unwrap_err();
        assert_eq!(
            e.problem,
            UaiProblem::EvidenceValue {
                var: 2,
                value: 3,
                cardinality: 3
            }
        );
        let e = parse_evidence("1 9 0", "e.evid", &n).unwrap_err();
        assert_eq!(e.problem, UaiProblem::EvidenceVariable { var: 9, count: 3 });
    }

    #[test]
    fn mpe_solution_format() {
        let mut buf = Vec::new();
        write_mpe_solution(&[1, 0, 2], &mut buf).unwrap();
        let text = String::from_utf8(buf).unwrap();
        assert_eq!(text, "MPE\n1\n3 1 0 2\n");
        assert_eq!(parse_mpe_solution(&text, "s", 3).unwrap(), vec![1, 0, 2]);
        assert_eq!(
            parse_mpe_solution("1 0 2\n", "s", 3).unwrap(),
            vec![1, 0, 2]
        );
        assert!(parse_mpe_solution("1 0\n", "s", 3).is_err());
    }
}
