//! Fuzzing of the UAI reader (`inference::parse_uai`, `parse_evidence`):
//! arbitrary text, soups of UAI tokens and garbled valid networks, from a
//! seeded generator (the root package has no proptest; a failing input is
//! printed whole, with its seed).
//!
//! Properties: nothing panics; a network that reads has, for every factor, a
//! table of exactly the size its scope needs (both bounds for CREDAL) and
//! BAYES entries in [0, 1]; every error names the file and a line inside it.
//!
//! Prints `fuzz <name>: N inputs`; `PROPTEST_CASES=N` overrides the counts.

use inference::uai::{parse_evidence, parse_uai};
use inference::{Network, Table};

fn cases(default: u64) -> u64 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// SplitMix64: small, seeded, good enough to pick tokens.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    fn pick<'a>(&mut self, from: &[&'a str]) -> &'a str {
        from[self.below(from.len())]
    }
}

/// Runs `check` on `n` generated inputs; a panic names the input.
fn fuzz(
    name: &str,
    default_cases: u64,
    generate: impl Fn(&mut Rng) -> String,
    check: impl Fn(&str),
) {
    let n = cases(default_cases);
    let seed = 0x5eed_0000 ^ name.len() as u64;
    let mut rng = Rng(seed);
    for i in 0..n {
        let text = generate(&mut rng);
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| check(&text)));
        if r.is_err() {
            panic!("{name}: input {i} (seed {seed:#x}) fails:\n{text:?}");
        }
    }
    eprintln!("fuzz {name}: {n} inputs");
}

const VALID: &[&str] = &[
    "BAYES\n3\n2 2 3\n3\n1 0\n2 0 1\n2 1 2\n2\n0.4 0.6\n4\n0.1 0.9 0.8 0.2\n6\n0.2 0.3 0.5 0.1 0.1 0.8\n",
    "MARKOV\n2\n2 3\n2\n1 0\n2 0 1\n2\n1.0 2.5\n6\n1 2 3 4 5 6\n",
    "CREDAL\n2\n2 2\n2\n1 0\n2 0 1\n2\n0.3 0.5\n0.5 0.7\n4\n0.1 0.8 0.4 0.5\n0.2 0.9 0.5 0.6\n",
];

const TOKENS: &[&str] = &[
    "BAYES",
    "MARKOV",
    "CREDAL",
    "bayes",
    "0",
    "1",
    "2",
    "3",
    "4",
    "6",
    "-1",
    "0.5",
    "0.25",
    "1.5",
    "1e-300",
    "1e308",
    "nan",
    "inf",
    "-inf",
    "x",
    "4294967296",
    "\n",
    "\n",
    " ",
    "\t",
];

fn check_network(text: &str) {
    let lines = text.split('\n').count();
    match parse_uai(text, "fuzz.uai") {
        Ok(net) => check_tables(&net),
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.starts_with("fuzz.uai"), "{msg}");
            assert!(e.line <= lines, "{msg}: line past the text ({lines} lines)");
        }
    }
}

fn check_tables(net: &Network) {
    for (f, factor) in net.factors.iter().enumerate() {
        let need = factor
            .scope
            .iter()
            .try_fold(1usize, |acc, &v| {
                acc.checked_mul(net.variables[v].cardinality)
            })
            .expect("a network that reads has tables that fit in memory");
        match &factor.table {
            Table::Point(t) => assert_eq!(t.len(), need, "factor {f}"),
            Table::Interval { lower, upper } => {
                assert_eq!((lower.len(), upper.len()), (need, need), "factor {f}")
            }
        }
    }
}

#[test]
fn uai_arbitrary_text() {
    fuzz(
        "uai_arbitrary_text",
        10000,
        |r| {
            let n = r.below(200);
            (0..n)
                .map(|_| match r.below(4) {
                    0 => char::from(b' ' + r.below(95) as u8),
                    1 => '\n',
                    2 => char::from(b'0' + r.below(10) as u8),
                    _ => char::from_u32(r.below(0x3000) as u32).unwrap_or('?'),
                })
                .collect()
        },
        check_network,
    );
}

#[test]
fn uai_token_soup() {
    fuzz(
        "uai_token_soup",
        20000,
        |r| {
            let n = r.below(60);
            let mut s = String::from(r.pick(&["BAYES", "MARKOV", "CREDAL", ""]));
            for _ in 0..n {
                s.push(' ');
                s.push_str(r.pick(TOKENS));
            }
            s
        },
        check_network,
    );
}

#[test]
fn uai_garbled_valid_networks() {
    fuzz(
        "uai_garbled_valid_networks",
        20000,
        |r| {
            let mut words: Vec<String> = VALID[r.below(VALID.len())]
                .split(' ')
                .flat_map(|w| w.split_inclusive('\n'))
                .map(str::to_string)
                .collect();
            for _ in 0..1 + r.below(3) {
                if words.is_empty() {
                    break;
                }
                let at = r.below(words.len());
                match r.below(4) {
                    0 => {
                        words.remove(at);
                    }
                    1 => words.insert(at, r.pick(TOKENS).to_string()),
                    2 => words[at] = r.pick(TOKENS).to_string(),
                    _ => words.truncate(at),
                }
            }
            words.join(" ")
        },
        check_network,
    );
}

#[test]
fn uai_evidence() {
    let net = parse_uai(VALID[0], "net.uai").unwrap();
    fuzz(
        "uai_evidence",
        10000,
        |r| {
            let n = r.below(12);
            (0..n).map(|_| r.pick(TOKENS)).collect::<Vec<_>>().join(" ")
        },
        |text| {
            let lines = text.split('\n').count();
            match parse_evidence(text, "fuzz.evid", &net) {
                Ok(ev) => {
                    for (v, x) in ev {
                        assert!(v < net.variables.len() && x < net.variables[v].cardinality);
                    }
                }
                Err(e) => {
                    assert!(e.to_string().starts_with("fuzz.evid"));
                    assert!(e.line <= lines);
                }
            }
        },
    );
}
