//! Writing an ontology back as `.cralc` text (ASCII spellings) that parses
//! to the same ontology.

use std::fmt::Write;

use crate::model::{Bins, Concept, NodeKind, Ontology, Prob};

fn prec(c: &Concept) -> u8 {
    match c {
        Concept::Or(_) => 0,
        Concept::And(_) => 1,
        _ => 2,
    }
}

fn write_concept(out: &mut String, c: &Concept, o: &Ontology, min_prec: u8) {
    let paren = prec(c) < min_prec;
    if paren {
        out.push('(');
    }
    match c {
        Concept::Top => out.push_str("Top"),
        Concept::Bottom => out.push_str("Bottom"),
        Concept::Atom { node, value } => {
            let n = &o.nodes[*node];
            if n.is_boolean() {
                if *value == 1 {
                    out.push_str(&n.name);
                } else {
                    let _ = write!(out, "not {}", n.name);
                }
            } else {
                out.push_str(&n.values[*value]);
            }
        }
        Concept::Not(x) => {
            out.push_str("not ");
            write_concept(out, x, o, 2);
        }
        Concept::And(xs) | Concept::Or(xs) => {
            let (sep, p) = if matches!(c, Concept::And(_)) {
                (" and ", 2)
            } else {
                (" or ", 1)
            };
            if xs.is_empty() {
                out.push_str(if matches!(c, Concept::And(_)) {
                    "Top"
                } else {
                    "Bottom"
                });
            }
            for (i, x) in xs.iter().enumerate() {
                if i > 0 {
                    out.push_str(sep);
                }
                // Nested conjunctions inside conjunctions are parenthesised so
                // the tree (not just the meaning) survives a round trip.
                let pp = if prec(x) == prec(c) { 3 } else { p };
                write_concept(out, x, o, pp);
            }
        }
        Concept::Exists(r, x) | Concept::Forall(r, x) => {
            let q = if matches!(c, Concept::Exists(..)) {
                "some"
            } else {
                "all"
            };
            let _ = write!(out, "{q} {}.", o.roles[*r].name);
            write_concept(out, x, o, 2);
        }
    }
    if paren {
        out.push(')');
    }
}

/// A concept in the ASCII syntax.
pub fn concept_to_string(c: &Concept, o: &Ontology) -> String {
    let mut s = String::new();
    write_concept(&mut s, c, o, 0);
    s
}

/// A concept in the Unicode syntax (for labels of grounded variables).
pub fn concept_to_unicode(c: &Concept, o: &Ontology) -> String {
    let s = concept_to_string(c, o);
    let mut out = Vec::new();
    for w in s.split(' ') {
        let w2 = if let Some(rest) = w.strip_prefix("some") {
            format!("∃{}", rest.trim_start())
        } else if let Some(rest) = w.strip_prefix("all") {
            format!("∀{}", rest.trim_start())
        } else {
            match w {
                "and" => "⊓".into(),
                "or" => "⊔".into(),
                "not" => "¬".into(),
                "Top" => "⊤".into(),
                "Bottom" => "⊥".into(),
                _ => w.to_string(),
            }
        };
        out.push(w2);
    }
    // "∃" and "¬" glue to what follows.
    let mut s = String::new();
    for (i, w) in out.iter().enumerate() {
        s.push_str(w);
        if i + 1 < out.len() && !(w == "¬" || w == "∃" || w == "∀") {
            s.push(' ');
        }
    }
    s
}

/// Shortest text that parses back to exactly `x`.
pub fn number(x: f64) -> String {
    let s = format!("{x}");
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

fn prob(p: &Prob) -> String {
    match *p {
        Prob::Learn => "?".into(),
        Prob::Interval { lo, hi } if lo == hi => number(lo),
        Prob::Interval { lo, hi } => format!("[{}, {}]", number(lo), number(hi)),
    }
}

impl Ontology {
    /// The ontology as `.cralc` text (includes inlined), which parses back to an equal ontology.
    pub fn to_cralc(&self) -> String {
        let mut s = String::new();
        if !self.sorts.is_empty() {
            let _ = writeln!(s, "sort {}", self.sorts.join(", "));
        }
        for n in &self.nodes {
            let sort = &self.sorts[n.sort];
            match &n.kind {
                NodeKind::Boolean => {
                    let obs = if n.observed { "observed " } else { "" };
                    let _ = writeln!(s, "{obs}concept {} : {sort}", n.name);
                }
                NodeKind::Partition => {
                    let _ = writeln!(
                        s,
                        "partition {} : {sort} = {{{}}}",
                        n.name,
                        n.values.join(", ")
                    );
                }
                NodeKind::Feature {
                    attribute,
                    bins,
                    smooth,
                } => {
                    let from = if *attribute != n.name {
                        format!(" from \"{attribute}\"")
                    } else {
                        String::new()
                    };
                    let b = match bins {
                        Bins::Auto(k) => format!("auto({k})"),
                        Bins::Cuts(c) => format!(
                            "[{}]",
                            c.iter().map(|x| number(*x)).collect::<Vec<_>>().join(", ")
                        ),
                    };
                    let sm = match smooth {
                        Some(k) => format!(
                            " smooth {}{}",
                            if k.log { "log " } else { "" },
                            number(k.width)
                        ),
                        None => String::new(),
                    };
                    let _ = writeln!(s, "feature {} : {sort}{from} bins {b}{sm}", n.name);
                }
            }
        }
        for r in &self.roles {
            let obs = if r.observed { "observed " } else { "" };
            let fun = if r.functional { "functional " } else { "" };
            let _ = writeln!(
                s,
                "{obs}{fun}role {} : {} -> {}",
                r.name, self.sorts[r.domain], self.sorts[r.range]
            );
        }
        s.push('\n');
        for r in &self.roles {
            if let Some((p, _)) = &r.prior {
                let _ = writeln!(s, "P({}) = {}", r.name, prob(p));
            }
        }
        for &id in &self.order {
            let n = &self.nodes[id];
            if let Some((d, _)) = &n.definition {
                let _ = writeln!(s, "{} == {}", n.name, concept_to_string(d, self));
            }
            for (c, _) in &n.inclusions {
                let _ = writeln!(s, "{} <= {}", n.name, concept_to_string(c, self));
            }
            for row in &n.rows {
                let cond = match &row.condition {
                    Some(c) => format!(" | {}", concept_to_string(c, self)),
                    None => String::new(),
                };
                let probs = if n.is_boolean() {
                    prob(&row.probs[1])
                } else if row.probs.iter().all(|p| *p == Prob::Learn) {
                    "?".into()
                } else {
                    format!(
                        "({})",
                        row.probs.iter().map(prob).collect::<Vec<_>>().join(", ")
                    )
                };
                let _ = writeln!(s, "P({}{cond}) = {probs}", n.name);
            }
        }
        s
    }
}
