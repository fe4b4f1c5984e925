//! `lintel solve`: MPE of a UAI network, printed in the UAI competition output
//! form on stdout; method, width and time on stderr.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use inference::{solve_map, Method, SolveOptions};

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum MethodArg {
    Exact,
    Approx,
    Auto,
}

#[derive(clap::Args)]
pub struct Args {
    /// Network in UAI format (BAYES, MARKOV, or lintel's interval extension CREDAL: credal MAP).
    pub file: PathBuf,
    /// Evidence in UAI format (`.evid`).
    #[arg(long)]
    pub evid: Option<PathBuf>,
    /// Inference method.
    #[arg(long, value_enum, default_value = "auto")]
    pub method: MethodArg,
    /// Largest induced width `auto` solves exactly.
    #[arg(long, default_value_t = SolveOptions::default().max_induced_width)]
    pub max_width: usize,
    /// Also print the normalised max-marginals (a `c max_marginal VAR p0 p1 ..` line per variable).
    #[arg(long)]
    pub marginals: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let start = Instant::now();
    let net = inference::read_uai(&args.file).context("reading the network")?;
    let evidence = match &args.evid {
        Some(p) => inference::read_evidence(p, &net).context("reading the evidence")?,
        None => Vec::new(),
    };
    let read_time = start.elapsed();
    let opts = SolveOptions {
        method: match args.method {
            MethodArg::Exact => Method::Exact,
            MethodArg::Approx => Method::Approx,
            MethodArg::Auto => Method::Auto,
        },
        max_induced_width: args.max_width,
        max_marginals: args.marginals,
        ..SolveOptions::default()
    };
    if net.is_credal() {
        return solve_credal(&net, &evidence, &opts, &args);
    }
    let sol = solve_map(&net, &evidence, &opts)
        .with_context(|| format!("solving {}", args.file.display()))?;
    // Comment lines come before `MPE`: UAI solution readers (uai_eval.py,
    // inference::uai::parse_mpe_solution) skip everything before it.
    let mut out = std::io::stdout().lock();
    writeln!(out, "c log10_probability {:.12}", sol.log10_prob())?;
    writeln!(out, "c method {}", sol.method.name())?;
    if args.marginals {
        for (v, m) in sol.max_marginals.iter().enumerate() {
            let vals: Vec<String> = m.iter().map(|x| format!("{x:.6}")).collect();
            writeln!(out, "c max_marginal {v} {}", vals.join(" "))?;
        }
    }
    inference::write_mpe_solution(&sol.assignment, &mut out)?;
    out.flush()?;
    let bound = match (sol.method, sol.upper_bound) {
        (Method::Approx, Some(ub)) => format!(
            ", log10 upper bound {:.9}, gap {:.3e}",
            ub / std::f64::consts::LN_10,
            sol.gap.unwrap_or(f64::NAN) / std::f64::consts::LN_10
        ),
        _ => String::new(),
    };
    // A min-fill order past the exact limits is given up: its width is then a floor.
    let width = if sol.stats.order_given_up {
        format!(
            "at least {} (past the exact limit)",
            sol.stats.induced_width
        )
    } else {
        sol.stats.induced_width.to_string()
    };
    eprintln!(
        "log10 probability {:.9}{bound}\nmethod {} ({}), {} hidden variables, {} values pruned by dominance, {} left hidden, induced width {width}, {} sweeps\nread {:.3} ms, solve {:.3} ms",
        sol.log10_prob(),
        sol.method.name(),
        sol.stats.algorithm,
        sol.stats.hidden_variables,
        sol.stats.removed_values,
        sol.stats.reduced_hidden_variables,
        sol.stats.iterations,
        read_time.as_secs_f64() * 1e3,
        sol.stats.elapsed.as_secs_f64() * 1e3
    );
    // The process exits next: leave the network's ~10^4 allocations to the OS
    // instead of freeing them one by one.
    std::mem::forget(net);
    std::mem::forget(sol);
    Ok(ExitCode::SUCCESS)
}

/// Credal (`CREDAL` preamble) networks: undominated values per variable as
/// comment lines, then the centre MAP (the chosen values) as the MPE block.
fn solve_credal(
    net: &inference::Network,
    evidence: &inference::Evidence,
    opts: &SolveOptions,
    args: &Args,
) -> anyhow::Result<ExitCode> {
    let sol = inference::solve_credal_map(net, evidence, opts)
        .with_context(|| format!("solving the credal network {}", args.file.display()))?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "c log10_probability {:.12}", sol.centre.log10_prob())?;
    writeln!(
        out,
        "c method credal (centre MAP; undominated values per variable)"
    )?;
    for (v, vals) in sol.undominated.iter().enumerate() {
        let vals: Vec<String> = vals.iter().map(|x| x.to_string()).collect();
        writeln!(out, "c undominated {v} {}", vals.join(" "))?;
    }
    if args.marginals {
        for (v, m) in sol.centre.max_marginals.iter().enumerate() {
            let vals: Vec<String> = m.iter().map(|x| format!("{x:.6}")).collect();
            writeln!(out, "c max_marginal {v} {}", vals.join(" "))?;
        }
    }
    inference::write_mpe_solution(&sol.chosen, &mut out)?;
    out.flush()?;
    let indeterminate = sol.indeterminate.iter().filter(|&&x| x).count();
    eprintln!(
        "credal MAP: {indeterminate} of {} variables not certified determinate (more than one value undominated by the outer bound); centre log10 probability {:.9}\nsolve {:.3} ms",
        net.variables.len(),
        sol.centre.log10_prob(),
        sol.elapsed.as_secs_f64() * 1e3
    );
    Ok(ExitCode::SUCCESS)
}
