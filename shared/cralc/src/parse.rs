//! Parser of the `.cralc` text format into statements with source places.
//! Grammar: see the crate README.

use crate::error::{ErrorKind, ModelError, Span};
use crate::lex::{tokenize, Tok, Token};

/// A concept expression as written, names unresolved.
#[derive(Debug, Clone, PartialEq)]
pub enum SynConcept {
    Top,
    Bottom,
    Name(String, Span),
    Not(Box<SynConcept>),
    And(Vec<SynConcept>),
    Or(Vec<SynConcept>),
    Exists(String, Span, Box<SynConcept>),
    Forall(String, Span, Box<SynConcept>),
}

/// One probability of an assessment: an interval, or `?` (to be learned).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SynProb {
    Interval(f64, f64, ()),
    Learn,
}

#[derive(Debug, Clone, PartialEq)]
pub enum SynBins {
    Cuts(Vec<f64>),
    /// `bins auto(k)`: `k` bins chosen from data by learning.
    Auto(usize),
}

#[derive(Debug, Clone, PartialEq)]
pub enum Stmt {
    Include(String),
    Sort(Vec<(String, Span)>),
    Concept {
        names: Vec<(String, Span)>,
        sort: (String, Span),
        observed: bool,
    },
    Role {
        name: (String, Span),
        domain: (String, Span),
        range: (String, Span),
        functional: bool,
        observed: bool,
    },
    Partition {
        name: (String, Span),
        sort: (String, Span),
        members: Vec<(String, Span)>,
    },
    Feature {
        name: (String, Span),
        sort: (String, Span),
        attribute: Option<String>,
        bins: SynBins,
        /// `smooth [log] WIDTH`: (log scale, kernel width).
        smooth: Option<(bool, f64)>,
    },
    Definition {
        name: (String, Span),
        body: SynConcept,
    },
    Inclusion {
        name: (String, Span),
        body: SynConcept,
    },
    /// `P(head | cond) ...`; `probs` has one entry for a concept name or role,
    /// one per member for a tuple.
    Assessment {
        head: (String, Span),
        head_complex: bool,
        cond: Option<SynConcept>,
        probs: Vec<(SynProb, Span)>,
        tuple: bool,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct SpannedStmt {
    pub stmt: Stmt,
    pub span: Span,
}

struct Parser {
    toks: Vec<Token>,
    pos: usize,
    depth: usize,
}

type PResult<T> = Result<T, ModelError>;

fn is_kw(t: &Tok, kw: &str) -> bool {
    matches!(t, Tok::Ident(s) if s == kw)
}

/// Words that cannot be concept or role names.
pub const RESERVED: &[&str] = &[
    "and",
    "or",
    "not",
    "some",
    "all",
    "Top",
    "Bottom",
    "in",
    "include",
    "sort",
    "concept",
    "role",
    "functional",
    "observed",
    "partition",
    "feature",
    "bins",
    "auto",
    "from",
    "P",
];

impl Parser {
    fn peek(&self) -> &Tok {
        &self.toks[self.pos].tok
    }
    fn peek_at(&self, k: usize) -> &Tok {
        &self.toks[(self.pos + k).min(self.toks.len() - 1)].tok
    }
    fn span(&self) -> Span {
        self.toks[self.pos].span.clone()
    }
    fn bump(&mut self) -> Token {
        let t = self.toks[self.pos].clone();
        if self.pos + 1 < self.toks.len() {
            self.pos += 1;
        }
        t
    }
    fn err<T>(&self, msg: String) -> PResult<T> {
        Err(ModelError::new(self.span(), ErrorKind::Syntax(msg)))
    }
    fn expect(&mut self, t: Tok, what: &str) -> PResult<Span> {
        if *self.peek() == t {
            Ok(self.bump().span)
        } else {
            self.err(format!("expected {what}, found {}", self.peek().describe()))
        }
    }
    fn ident(&mut self, what: &str) -> PResult<(String, Span)> {
        match self.peek().clone() {
            Tok::Ident(s) if !RESERVED.contains(&s.as_str()) => {
                let sp = self.bump().span;
                Ok((s, sp))
            }
            t => self.err(format!("expected {what}, found {}", t.describe())),
        }
    }
    fn number(&mut self) -> PResult<f64> {
        match self.peek().clone() {
            Tok::Number(x) => {
                self.bump();
                Ok(x)
            }
            t => self.err(format!("expected a number, found {}", t.describe())),
        }
    }

    fn statement(&mut self) -> PResult<SpannedStmt> {
        let span = self.span();
        let t = self.peek().clone();
        let stmt = match t {
            Tok::Ident(ref k) if k == "include" => {
                self.bump();
                match self.peek().clone() {
                    Tok::Str(s) => {
                        self.bump();
                        Stmt::Include(s)
                    }
                    t => {
                        return self.err(format!(
                            "expected a quoted file name after include, found {}",
                            t.describe()
                        ))
                    }
                }
            }
            Tok::Ident(ref k) if k == "sort" => {
                self.bump();
                Stmt::Sort(self.ident_list("a sort name")?)
            }
            Tok::Ident(ref k)
                if k == "observed" || k == "functional" || k == "concept" || k == "role" =>
            {
                let mut observed = false;
                let mut functional = false;
                loop {
                    if is_kw(self.peek(), "observed") {
                        self.bump();
                        observed = true;
                    } else if is_kw(self.peek(), "functional") {
                        self.bump();
                        functional = true;
                    } else {
                        break;
                    }
                }
                if is_kw(self.peek(), "concept") {
                    self.bump();
                    if functional {
                        return Err(ModelError::new(
                            span,
                            ErrorKind::Syntax("only roles can be functional".into()),
                        ));
                    }
                    let names = self.ident_list("a concept name")?;
                    self.expect(Tok::Colon, "':' and the sort of the concept")?;
                    let sort = self.ident("a sort name")?;
                    Stmt::Concept {
                        names,
                        sort,
                        observed,
                    }
                } else if is_kw(self.peek(), "role") {
                    self.bump();
                    let name = self.ident("a role name")?;
                    self.expect(
                        Tok::Colon,
                        "':' and the sorts of the role (Domain -> Range)",
                    )?;
                    let domain = self.ident("a sort name")?;
                    self.expect(Tok::Arrow, "'->'")?;
                    let range = self.ident("a sort name")?;
                    Stmt::Role {
                        name,
                        domain,
                        range,
                        functional,
                        observed,
                    }
                } else {
                    return self.err(format!(
                        "expected 'concept' or 'role', found {}",
                        self.peek().describe()
                    ));
                }
            }
            Tok::Ident(ref k) if k == "partition" => {
                self.bump();
                let name = self.ident("a partition name")?;
                self.expect(Tok::Colon, "':' and the sort of the partition")?;
                let sort = self.ident("a sort name")?;
                self.expect(Tok::Eq, "'='")?;
                self.expect(Tok::LBrace, "'{'")?;
                let members = self.ident_list("a member concept name")?;
                self.expect(Tok::RBrace, "'}'")?;
                Stmt::Partition {
                    name,
                    sort,
                    members,
                }
            }
            Tok::Ident(ref k) if k == "feature" => {
                self.bump();
                let name = self.ident("a feature name")?;
                self.expect(Tok::Colon, "':' and the sort of the feature")?;
                let sort = self.ident("a sort name")?;
                let mut attribute = None;
                if is_kw(self.peek(), "from") {
                    self.bump();
                    match self.peek().clone() {
                        Tok::Str(s) => {
                            self.bump();
                            attribute = Some(s);
                        }
                        Tok::Ident(_) => attribute = Some(self.ident("an attribute name")?.0),
                        t => {
                            return self.err(format!(
                                "expected an attribute name, found {}",
                                t.describe()
                            ))
                        }
                    }
                }
                if !is_kw(self.peek(), "bins") {
                    return self.err(format!("expected 'bins', found {}", self.peek().describe()));
                }
                self.bump();
                let bins = if is_kw(self.peek(), "auto") {
                    self.bump();
                    self.expect(Tok::LParen, "'('")?;
                    let sp = self.span();
                    let k = self.number()?;
                    if k < 2.0 || k.fract() != 0.0 || k > 64.0 {
                        return Err(ModelError::new(
                            sp,
                            ErrorKind::Syntax(format!(
                                "auto({k}): the number of bins must be an integer in 2..=64"
                            )),
                        ));
                    }
                    self.expect(Tok::RParen, "')'")?;
                    SynBins::Auto(k as usize)
                } else {
                    self.expect(Tok::LBracket, "'[' and the bin boundaries")?;
                    let mut cuts = Vec::new();
                    if *self.peek() != Tok::RBracket {
                        loop {
                            let sp = self.span();
                            let x = self.number()?;
                            if let Some(&prev) = cuts.last() {
                                if x <= prev {
                                    return Err(ModelError::new(
                                        sp,
                                        ErrorKind::Syntax(format!(
                                            "bin boundaries must increase: {x} after {prev}"
                                        )),
                                    ));
                                }
                            }
                            cuts.push(x);
                            if *self.peek() == Tok::Comma {
                                self.bump();
                            } else {
                                break;
                            }
                        }
                    }
                    self.expect(Tok::RBracket, "']'")?;
                    if cuts.is_empty() {
                        return Err(ModelError::new(
                            span,
                            ErrorKind::Syntax("a feature needs at least one bin boundary".into()),
                        ));
                    }
                    SynBins::Cuts(cuts)
                };
                let smooth = if is_kw(self.peek(), "smooth") {
                    self.bump();
                    let log = is_kw(self.peek(), "log");
                    if log {
                        self.bump();
                    }
                    let sp = self.span();
                    let width = self.number()?;
                    if !(width > 0.0 && width.is_finite()) {
                        return Err(ModelError::new(
                            sp,
                            ErrorKind::Syntax(format!(
                                "smooth {width}: the kernel width must be a positive number"
                            )),
                        ));
                    }
                    Some((log, width))
                } else {
                    None
                };
                Stmt::Feature {
                    name,
                    sort,
                    attribute,
                    bins,
                    smooth,
                }
            }
            Tok::Ident(ref k) if k == "P" && *self.peek_at(1) == Tok::LParen => {
                self.bump();
                self.bump();
                let head_span = self.span();
                let head_c = self.concept()?;
                let (head, head_complex) = match head_c {
                    SynConcept::Name(n, s) => ((n, s), false),
                    _ => (("".to_string(), head_span), true),
                };
                let cond = if *self.peek() == Tok::Bar {
                    self.bump();
                    Some(self.concept()?)
                } else {
                    None
                };
                self.expect(Tok::RParen, "')'")?;
                let (probs, tuple) = self.probability()?;
                Stmt::Assessment {
                    head,
                    head_complex,
                    cond,
                    probs,
                    tuple,
                }
            }
            Tok::Ident(_) => {
                let name = self.ident("a concept name")?;
                match self.peek() {
                    Tok::Equiv => {
                        self.bump();
                        Stmt::Definition {
                            name,
                            body: self.concept()?,
                        }
                    }
                    Tok::Sub => {
                        self.bump();
                        Stmt::Inclusion {
                            name,
                            body: self.concept()?,
                        }
                    }
                    t => {
                        return self.err(format!(
                            "expected '≡' (==) or '⊑' (<=) after '{}', found {}",
                            name.0,
                            t.describe()
                        ))
                    }
                }
            }
            t => return self.err(format!("expected a statement, found {}", t.describe())),
        };
        Ok(SpannedStmt { stmt, span })
    }

    fn ident_list(&mut self, what: &str) -> PResult<Vec<(String, Span)>> {
        let mut v = vec![self.ident(what)?];
        while *self.peek() == Tok::Comma {
            self.bump();
            v.push(self.ident(what)?);
        }
        Ok(v)
    }

    fn interval(&mut self) -> PResult<(SynProb, Span)> {
        let sp = self.expect(Tok::LBracket, "'['")?;
        let lo = self.number()?;
        self.expect(Tok::Comma, "','")?;
        let hi = self.number()?;
        self.expect(Tok::RBracket, "']'")?;
        Ok((SynProb::Interval(lo, hi, ()), sp))
    }

    fn prob_item(&mut self) -> PResult<(SynProb, Span)> {
        let sp = self.span();
        match self.peek() {
            Tok::Question => {
                self.bump();
                Ok((SynProb::Learn, sp))
            }
            Tok::LBracket => self.interval(),
            Tok::Number(_) => {
                let x = self.number()?;
                Ok((SynProb::Interval(x, x, ()), sp))
            }
            t => self.err(format!(
                "expected a probability, an interval [a, b] or '?', found {}",
                t.describe()
            )),
        }
    }

    fn probability(&mut self) -> PResult<(Vec<(SynProb, Span)>, bool)> {
        match self.peek().clone() {
            Tok::In => {
                self.bump();
                Ok((vec![self.interval()?], false))
            }
            Tok::Ident(k) if k == "in" => {
                self.bump();
                Ok((vec![self.interval()?], false))
            }
            Tok::Eq => {
                self.bump();
                if *self.peek() == Tok::LParen {
                    self.bump();
                    let mut v = vec![self.prob_item()?];
                    while *self.peek() == Tok::Comma {
                        self.bump();
                        v.push(self.prob_item()?);
                    }
                    self.expect(Tok::RParen, "')'")?;
                    Ok((v, true))
                } else {
                    Ok((vec![self.prob_item()?], false))
                }
            }
            t => self.err(format!(
                "expected '∈' (in) or '=' after P(...), found {}",
                t.describe()
            )),
        }
    }

    fn concept(&mut self) -> PResult<SynConcept> {
        let mut parts = vec![self.conjunction()?];
        while matches!(self.peek(), Tok::Or) || is_kw(self.peek(), "or") {
            self.bump();
            parts.push(self.conjunction()?);
        }
        Ok(if parts.len() == 1 {
            parts.pop().unwrap()
        } else {
            SynConcept::Or(parts)
        })
    }

    fn conjunction(&mut self) -> PResult<SynConcept> {
        let mut parts = vec![self.unary()?];
        while matches!(self.peek(), Tok::And) || is_kw(self.peek(), "and") {
            self.bump();
            parts.push(self.unary()?);
        }
        Ok(if parts.len() == 1 {
            parts.pop().unwrap()
        } else {
            SynConcept::And(parts)
        })
    }

    fn unary(&mut self) -> PResult<SynConcept> {
        // Depth guard: deeply nested input must give an error, not a stack overflow.
        if self.depth > 200 {
            return self.err("concept nested too deeply".into());
        }
        self.depth += 1;
        let r = self.unary_inner();
        self.depth -= 1;
        r
    }

    fn unary_inner(&mut self) -> PResult<SynConcept> {
        let t = self.peek().clone();
        match t {
            Tok::Not => {
                self.bump();
                Ok(SynConcept::Not(Box::new(self.unary()?)))
            }
            Tok::Ident(ref k) if k == "not" => {
                self.bump();
                Ok(SynConcept::Not(Box::new(self.unary()?)))
            }
            Tok::Exists | Tok::Forall => {
                self.bump();
                self.quantified(t == Tok::Exists)
            }
            Tok::Ident(ref k) if k == "some" || k == "all" => {
                self.bump();
                self.quantified(k == "some")
            }
            Tok::Top => {
                self.bump();
                Ok(SynConcept::Top)
            }
            Tok::Ident(ref k) if k == "Top" => {
                self.bump();
                Ok(SynConcept::Top)
            }
            Tok::Bottom => {
                self.bump();
                Ok(SynConcept::Bottom)
            }
            Tok::Ident(ref k) if k == "Bottom" => {
                self.bump();
                Ok(SynConcept::Bottom)
            }
            Tok::LParen => {
                self.bump();
                let c = self.concept()?;
                self.expect(Tok::RParen, "')'")?;
                Ok(c)
            }
            Tok::Ident(_) => {
                let (n, s) = self.ident("a concept name")?;
                Ok(SynConcept::Name(n, s))
            }
            t => self.err(format!("expected a concept, found {}", t.describe())),
        }
    }

    fn quantified(&mut self, exists: bool) -> PResult<SynConcept> {
        let (r, s) = self.ident("a role name")?;
        self.expect(Tok::Dot, "'.' after the role")?;
        let body = Box::new(self.unary()?);
        Ok(if exists {
            SynConcept::Exists(r, s, body)
        } else {
            SynConcept::Forall(r, s, body)
        })
    }
}

// The parser keeps its recursion depth next to the tokens.
impl Parser {
    fn new(toks: Vec<Token>) -> Self {
        Self {
            toks,
            pos: 0,
            depth: 0,
        }
    }
}

/// Parses one file's text into statements (includes are not followed here).
pub fn parse_statements(src: &str, file: &str) -> Result<Vec<SpannedStmt>, ModelError> {
    let toks = tokenize(src, file)?;
    let mut p = Parser::new(toks);
    let mut out = Vec::new();
    while *p.peek() != Tok::Eof {
        out.push(p.statement()?);
    }
    Ok(out)
}
