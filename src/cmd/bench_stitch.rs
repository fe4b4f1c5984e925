//! `lintel bench stitch`: stitched partition labels against one
//! unpartitioned MAP solve of each map.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
#[derive(clap::Args)]
pub struct StitchArgs {
    /// Segment map files (radish-rm `.map`, CSV `id,x1,y1,x2,y2[,label]`).
    #[arg(required = true)]
    pub maps: Vec<PathBuf>,
    /// Coordinate scale of the map files (default: 10 for `.map`, 1 otherwise).
    #[arg(long)]
    pub scale: Option<f64>,
    /// CRALC model the map workers use.
    #[arg(long, default_value = "launch/models/hand-set.cralc")]
    pub model: PathBuf,
    /// Largest number of core segments in one partition (the partitioner's default).
    #[arg(long, default_value_t = partition::PartitionParams::default().max_segments)]
    pub max_segments: usize,
    /// Exact inference up to this induced width (the map worker's default).
    #[arg(long, default_value_t = 18)]
    pub max_width: usize,
    /// Also write the table as markdown to this file.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
}

pub fn run_stitch(a: StitchArgs) -> anyhow::Result<ExitCode> {
    let onto = cralc::load_ontology(&a.model)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("loading model {}", a.model.display()))?;
    let params = partition::PartitionParams {
        max_segments: a.max_segments,
        ..Default::default()
    };
    let opts = inference::SolveOptions {
        max_induced_width: a.max_width,
        ..Default::default()
    };
    let mut t = format!(
        "Stitched partitions vs one unpartitioned MAP solve, model `{}`, at most {} core segments per partition; load before: {}\n\n",
        a.model.display(),
        a.max_segments,
        super::bench::load_average()
    );
    t.push_str("| map | segments | partitions | agreement | log10 P whole | log10 P stitched | gap | whole solve | whole ms | partitioned ms |\n");
    t.push_str("|---|---:|---:|---:|---:|---:|---:|---|---:|---:|\n");
    let (mut segs, mut agree) = (0usize, 0usize);
    let mut worst = 1.0f64;
    for path in &a.maps {
        let scale = a.scale.unwrap_or(
            if path.extension().and_then(|e| e.to_str()) == Some("map") {
                10.0
            } else {
                1.0
            },
        );
        let map = recordings::segment_map::read_segment_map(path, scale)
            .with_context(|| format!("reading segment map {}", path.display()))?;
        let geometry: Vec<geometry::Segment> = map.segments.iter().map(|r| r.segment).collect();
        let (_, records) = feature_records::codec::segment_map_records(&geometry);
        eprintln!(
            "stitch: {} ({} segments)...",
            path.display(),
            geometry.len()
        );
        let r =
            labelling::stitch_check::compare_stitched_with_whole(&onto, &records, &params, &opts)
                .with_context(|| format!("classifying {}", path.display()))?;
        segs += r.segments;
        agree += r.agree;
        worst = worst.min(r.agreement());
        let mut name = path
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        if name.starts_with("labels.") || name.starts_with("segments.") {
            // `lintel segment` writes `<log>/labels.json`: the folder names the map.
            if let Some(dir) = path.parent().and_then(|d| d.file_name()) {
                name = dir.to_string_lossy().into_owned();
            }
        }
        t.push_str(&format!(
            "| {name} | {} | {} | {:.2} % | {:.3} | {:.3} | {:.3} | {} | {:.1} | {:.1} |\n",
            r.segments,
            r.partitions,
            100.0 * r.agreement(),
            r.whole_log10,
            r.stitched_log10,
            r.whole_log10 - r.stitched_log10,
            r.whole_method,
            r.whole_ms,
            r.partitioned_ms
        ));
    }
    t.push_str(&format!(
        "\nAll maps: {agree} of {segs} segments agree ({:.2} %); worst map {:.2} %.\n",
        100.0 * agree as f64 / segs.max(1) as f64,
        100.0 * worst
    ));
    print!("{t}");
    if let Some(path) = &a.markdown {
        std::fs::write(path, &t).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}
