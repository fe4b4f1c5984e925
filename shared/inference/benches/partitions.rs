//! `cargo bench -p inference --bench partitions`: lintel vs toulbar2 on a
//! directory of UAI files (the real partition networks; see BENCHMARKS.md for
//! the script that writes them), one process per file, as a user would run
//! them from a shell loop.
//!
//! Environment:
//! - `LINTEL_UAI_DIR` (required, else the bench skips): `*.uai` files (with
//!   `FILE.uai.evid` beside them) in it and in its subdirectories (one level).
//! - `LINTEL_BIN`: the `lintel` binary (default: `lintel` next to this bench's
//!   target dir).
//! - `LINTEL_REPEATS`: rounds of the two loops, alternating (default 3).
//!
//! Per round: the lintel loop (`lintel solve F --evid F.evid`, stdout read
//! back) then the toulbar2 loop (`toulbar2 F F.evid -w=SOL`, the defaults
//! of a user). Same optimum: toulbar2's solution, evaluated in the network,
//! has lintel's log value (relative 1e-6: toulbar2 rounds costs to 7 digits)
//! or a lower one. Also times lintel in process (read + solve per file).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use inference::uai::parse_mpe_solution;
use inference::{read_evidence, read_uai, solve_map, Method, SolveOptions};

fn lintel_bin() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("LINTEL_BIN") {
        let p = PathBuf::from(p);
        return p.exists().then_some(p);
    }
    let exe = std::env::current_exe().ok()?;
    let p = exe.parent()?.parent()?.join("lintel");
    p.exists().then_some(p)
}

fn uai_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut dirs = vec![dir.to_path_buf()];
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            if e.path().is_dir() {
                dirs.push(e.path());
            }
        }
    }
    for d in dirs {
        if let Ok(rd) = std::fs::read_dir(&d) {
            for e in rd.flatten() {
                let p = e.path();
                if p.extension().is_some_and(|x| x == "uai") {
                    out.push(p);
                }
            }
        }
    }
    out.sort();
    out
}

fn evid(f: &Path) -> PathBuf {
    PathBuf::from(format!("{}.evid", f.display()))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// One `lintel solve` process per file; returns the wall time of the loop and
/// each file's printed assignment.
fn lintel_loop(bin: &Path, files: &[PathBuf]) -> (Duration, Vec<String>) {
    let t = Instant::now();
    let outs = files
        .iter()
        .map(|f| {
            let out = Command::new(bin)
                .arg("solve")
                .arg(f)
                .arg("--evid")
                .arg(evid(f))
                .stderr(Stdio::null())
                .output()
                .expect("running lintel");
            assert!(out.status.success(), "lintel solve {} failed", f.display());
            String::from_utf8(out.stdout).unwrap()
        })
        .collect();
    (t.elapsed(), outs)
}

/// `lintel --version` once per file: the cost of starting the binary.
fn startup_loop(bin: &Path, files: &[PathBuf]) -> Duration {
    let t = Instant::now();
    for _ in files {
        let st = Command::new(bin)
            .arg("--version")
            .stdout(Stdio::null())
            .status()
            .expect("running lintel");
        assert!(st.success());
    }
    t.elapsed()
}

/// One toulbar2 process per file; solutions go to `FILE.tb`.
fn toulbar2_loop(files: &[PathBuf]) -> Duration {
    let t = Instant::now();
    for f in files {
        let st = Command::new("toulbar2")
            .arg(f)
            .arg(evid(f))
            .arg(format!("-w={}.tb", f.display()))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .expect("running toulbar2");
        assert!(st.success(), "toulbar2 {} failed", f.display());
    }
    t.elapsed()
}

fn main() {
    let Some(dir) = std::env::var_os("LINTEL_UAI_DIR") else {
        println!(
            "partitions bench skipped: set LINTEL_UAI_DIR to a directory of UAI files \
             (see shared/inference/BENCHMARKS.md for the script that writes them)"
        );
        return;
    };
    let files = uai_files(Path::new(&dir));
    if files.is_empty() {
        println!(
            "partitions bench skipped: no .uai files in {:?}",
            Path::new(&dir)
        );
        return;
    }
    let repeats: usize = std::env::var("LINTEL_REPEATS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    println!("{} files in {:?}", files.len(), dir);

    // In process: read + solve (as `lintel solve`: no max-marginals).
    // `LINTEL_MAX_MARGINALS=1`: with max-marginals, as the map workers solve
    // (no dominance pruning then).
    let max_marginals = std::env::var("LINTEL_MAX_MARGINALS").is_ok_and(|v| v == "1");
    let opts = SolveOptions {
        method: Method::Auto,
        max_marginals,
        ..SolveOptions::default()
    };
    let mut in_process = Vec::new();
    let (mut reads, mut solves) = (Vec::new(), Vec::new());
    let mut slowest: Vec<(f64, String, usize, usize)> = Vec::new();
    for _ in 0..repeats {
        let (mut total, mut read, mut solve) = (0.0, 0.0, 0.0);
        slowest.clear();
        for f in &files {
            let t = Instant::now();
            let net = read_uai(f).unwrap();
            let ev = read_evidence(evid(f), &net).unwrap();
            let t_read = t.elapsed().as_secs_f64();
            let sol = solve_map(&net, &ev, &opts).unwrap();
            let dt = t.elapsed().as_secs_f64();
            total += dt;
            read += t_read;
            solve += dt - t_read;
            slowest.push((
                dt,
                f.display().to_string(),
                sol.stats.induced_width,
                sol.stats.reduced_hidden_variables,
            ));
        }
        in_process.push(total);
        reads.push(read);
        solves.push(solve);
    }
    slowest.sort_by(|a, b| b.0.total_cmp(&a.0));
    println!(
        "lintel in process (max-marginals: {max_marginals}), median of {repeats}: read + solve {:.3} s (read {:.3} s, solve {:.3} s); slowest files:",
        median(in_process.clone()),
        median(reads),
        median(solves)
    );
    for (dt, f, w, h) in slowest.iter().take(8) {
        println!(
            "  {:.2} ms  {f}  (induced width {w}, {h} hidden after pruning)",
            dt * 1e3
        );
    }
    let Some(bin) = lintel_bin() else {
        println!("process loops skipped: no lintel binary (build it, or set LINTEL_BIN)");
        return;
    };
    if Command::new("toulbar2").arg("-h").output().is_err() {
        println!("process loops skipped: toulbar2 is not installed (Debian package toulbar2)");
        return;
    }
    println!("lintel binary: {}", bin.display());

    let (mut tl, mut tt, mut ts) = (Vec::new(), Vec::new(), Vec::new());
    let mut outs = Vec::new();
    for r in 0..repeats {
        let (d, o) = lintel_loop(&bin, &files);
        let e = toulbar2_loop(&files);
        let v = startup_loop(&bin, &files);
        println!(
            "round {}: lintel {:.3} s, toulbar2 {:.3} s, lintel --version {:.3} s",
            r + 1,
            d.as_secs_f64(),
            e.as_secs_f64(),
            v.as_secs_f64()
        );
        ts.push(v.as_secs_f64());
        tl.push(d.as_secs_f64());
        tt.push(e.as_secs_f64());
        outs = o;
    }

    // Same optimum, evaluated in the network (natural log).
    let (mut same, mut lintel_better, mut tb_better) = (0, 0, Vec::new());
    for (f, out) in files.iter().zip(&outs) {
        let net = read_uai(f).unwrap();
        let ev = read_evidence(evid(f), &net).unwrap();
        let n = net.variables.len();
        let ours = parse_mpe_solution(out, &f.display().to_string(), n).unwrap();
        let tb_text = std::fs::read_to_string(format!("{}.tb", f.display())).unwrap();
        let theirs = parse_mpe_solution(&tb_text, "toulbar2 solution", n).unwrap();
        for &(v, x) in &ev {
            assert_eq!(
                ours[v],
                x,
                "{}: lintel ignores evidence on {v}",
                f.display()
            );
        }
        let a = net.log_value(&ours).unwrap();
        let b = net.log_value(&theirs).unwrap();
        if (a - b).abs() <= 1e-6 * (1.0 + a.abs()) {
            same += 1;
        } else if a > b {
            lintel_better += 1;
        } else {
            tb_better.push(f.display().to_string());
        }
    }
    let (ml, mt) = (median(tl.clone()), median(tt.clone()));
    println!();
    println!("| files | lintel in process (read + solve) | `lintel --version` per file | lintel processes | toulbar2 processes | toulbar2 / lintel | same optimum | lintel better | toulbar2 better |");
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    println!(
        "| {} | {:.3} s | {:.3} s | {:.3} s | {:.3} s | {:.2}x | {}/{} | {} | {} |",
        files.len(),
        median(in_process),
        median(ts),
        ml,
        mt,
        mt / ml,
        same,
        files.len(),
        lintel_better,
        tb_better.len()
    );
    let round3 = |v: &[f64]| {
        v.iter()
            .map(|x| (x * 1e3).round() / 1e3)
            .collect::<Vec<_>>()
    };
    let ratios: Vec<f64> = tt.iter().zip(&tl).map(|(t, l)| t / l).collect();
    println!(
        "\nrounds (s): lintel {:?}, toulbar2 {:?}; toulbar2 / lintel per round {:?}, median {:.2}x",
        round3(&tl),
        round3(&tt),
        ratios
            .iter()
            .map(|x| (x * 100.0).round() / 100.0)
            .collect::<Vec<_>>(),
        median(ratios.clone())
    );
    assert!(
        tb_better.is_empty(),
        "toulbar2 found better optima on {tb_better:?}"
    );
}
