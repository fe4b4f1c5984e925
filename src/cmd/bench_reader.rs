//! `lintel bench reader`: the scan reader's peak memory against the length
//! of a CARMEN log. Logs of growing length are made by repeating a real
//! log's lines (gzipped, as Radish ships them), and each is replayed as fast
//! as possible through a scan reader → segmenter graph; the scan reader's
//! peak RSS comes from its own stats. Streaming keeps it flat: the reader
//! holds one line and one scan at a time.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::Instant;

use anyhow::{bail, Context};

#[derive(clap::Args)]
pub struct ReaderArgs {
    /// The CARMEN log whose lines are repeated.
    #[arg(long, default_value = "../shared/datasets/carmen/freiburg-079.log.gz")]
    pub log: PathBuf,
    /// Log lengths, in scans.
    #[arg(long, value_delimiter = ',', default_value = "30000,100000,300000")]
    pub scans: Vec<usize>,
    /// Also write the table as markdown to this file.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
}

const MANIFEST: &str = r#"# lintel bench reader / big-recording: the scan reader and one consumer.
[graph]
name = "bench-reader"

[[node]]
id = "scan-reader"
service = "scan-reader"
args = ["--recording", "placeholder.log.gz"]
outputs = { scans = "scans" }

[[node]]
id = "segmenter"
service = "segmenter"
inputs = { scans = "scan-reader/scans" }
"#;

/// What one replay of a recording through [`MANIFEST`]'s graph measured.
pub struct ReaderReplay {
    /// Scans the scan reader sent.
    pub sent: u64,
    /// The scan-reader process's peak resident memory.
    pub max_rss_kib: u64,
    pub wall_s: f64,
}

/// Replays `recording` through the scan reader and one consumer
/// (`lintel run --manifest MANIFEST`, `extra` flags) into `out`, and reads
/// the scan reader's own figures from the run's stats; `what` names the
/// replay in an error. The run directory is removed afterwards.
pub fn replay_through_reader(
    tmp: &Path,
    recording: &Path,
    extra: &[&str],
    out: &Path,
    what: &str,
) -> anyhow::Result<ReaderReplay> {
    let exe = std::env::current_exe().context("locating the lintel executable")?;
    let manifest = tmp.join("reader.toml");
    if !manifest.is_file() {
        std::fs::write(&manifest, MANIFEST)?;
    }
    let t = Instant::now();
    let o = Command::new(&exe)
        .arg("run")
        .arg("--manifest")
        .arg(&manifest)
        .arg("--recording")
        .arg(recording)
        .args(extra)
        .args(["-q", "--out"])
        .arg(out)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .context("running lintel run")?;
    let wall_s = t.elapsed().as_secs_f64();
    if !o.status.success() {
        bail!(
            "the replay of {what} failed with {}: {}",
            o.status,
            String::from_utf8_lossy(&o.stderr).trim()
        );
    }
    let stats = super::bench::read_run_stats(&out.join("latest"))?;
    let reader = stats
        .iter()
        .find(|s| s.instance_id == "scan-reader")
        .context("no stats of the scan reader")?;
    let r = ReaderReplay {
        sent: reader.counters.get("scans").copied().unwrap_or(0),
        max_rss_kib: reader.max_rss_kib,
        wall_s,
    };
    let _ = std::fs::remove_dir_all(out);
    Ok(r)
}

/// Writes a gzipped log of `scans` FLASER scans: the source's lines again
/// and again (its PARAM lines once, first).
fn repeated_log(source: &Path, scans: usize, out: &Path) -> anyhow::Result<()> {
    let f = std::fs::File::open(source).with_context(|| format!("opening {}", source.display()))?;
    let text = std::io::BufReader::new(flate2::read::MultiGzDecoder::new(f));
    let (mut params, mut lasers) = (Vec::new(), Vec::new());
    for line in text.lines() {
        let line = line.with_context(|| format!("reading {}", source.display()))?;
        if line.starts_with("PARAM") {
            params.push(line);
        } else if line.starts_with("FLASER") {
            lasers.push(line);
        }
    }
    if lasers.is_empty() {
        bail!("{} has no FLASER line", source.display());
    }
    let file = std::fs::File::create(out).with_context(|| format!("creating {}", out.display()))?;
    let mut gz =
        flate2::write::GzEncoder::new(std::io::BufWriter::new(file), flate2::Compression::fast());
    for p in &params {
        writeln!(gz, "{p}")?;
    }
    for i in 0..scans {
        writeln!(gz, "{}", lasers[i % lasers.len()])?;
    }
    gz.finish()?.flush()?;
    Ok(())
}

pub fn run_reader(a: ReaderArgs) -> anyhow::Result<ExitCode> {
    let tmp = super::bench::tempdir()?;
    let mut rows = Vec::new();
    for &n in &a.scans {
        let log = tmp.join(format!("repeated-{n}.log.gz"));
        eprintln!("reader: writing a log of {n} scans...");
        repeated_log(&a.log, n, &log)?;
        let gz_bytes = std::fs::metadata(&log)?.len();
        eprintln!("reader: replaying it...");
        let r = replay_through_reader(
            &tmp,
            &log,
            &[],
            &tmp.join(format!("run-{n}")),
            &format!("{n} scans"),
        )?;
        rows.push((n, gz_bytes, r.sent, r.max_rss_kib, r.wall_s));
        let _ = std::fs::remove_file(&log);
    }
    let mut t = format!(
        "The scan reader's peak RSS replaying CARMEN logs of growing length (`{}`'s lines repeated, gzipped), `--rate 0`, scan reader → segmenter\n\n",
        a.log.display()
    );
    t.push_str("| scans | .log.gz MiB | scans sent | scan reader peak RSS MiB | wall s |\n");
    t.push_str("|---:|---:|---:|---:|---:|\n");
    for (n, gz, sent, rss, wall) in &rows {
        t.push_str(&format!(
            "| {n} | {:.1} | {sent} | **{:.1}** | {wall:.1} |\n",
            *gz as f64 / (1 << 20) as f64,
            *rss as f64 / 1024.0
        ));
    }
    let rss: Vec<f64> = rows.iter().map(|r| r.3 as f64).collect();
    let (lo, hi) = rss
        .iter()
        .fold((f64::MAX, 0f64), |(l, h), &v| (l.min(v), h.max(v)));
    let all_sent = rows.iter().all(|r| r.0 as u64 == r.2);
    t.push_str(&format!(
        "\nlargest / smallest peak: {:.2}× over a {:.0}× range of lengths (flat: ≤ 1.25× — {}); every scan sent: {}\n",
        hi / lo.max(1.0),
        a.scans.iter().max().copied().unwrap_or(1) as f64
            / a.scans.iter().min().copied().unwrap_or(1).max(1) as f64,
        if hi / lo.max(1.0) <= 1.25 { "met" } else { "not met" },
        if all_sent { "yes" } else { "no" }
    ));
    print!("{t}");
    if let Some(p) = &a.markdown {
        std::fs::write(p, &t).with_context(|| format!("writing {}", p.display()))?;
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(if all_sent {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
