//! `segment-source`: a segment map file (radish-rm `.map`, CSV, JSON) as the
//! graph's input, instead of a recording. Labels in the file travel along as
//! ground truth, and the file's ids as the segments' names.

use stage::{port, Channels, PayloadType, ServiceInfo};
use std::path::PathBuf;

use anyhow::{Context, Result};
use bus::Node;
use wire::{Names, SegmentBatchHeader, Segments, WireSegment};

use feature_records::convert::label_to_wire;

pub const CHUNK_SEGMENTS: usize = 1 << 16;

#[derive(clap::Parser, Debug, Clone)]
#[command(
    name = "segment-source",
    about = "Read a segment map file into the graph"
)]
pub struct Args {
    /// `.map` (radish-rm), `.csv` or `.json` segment map.
    #[arg(long)]
    pub segments: PathBuf,
    /// Multiply coordinates by this (radish-rm maps: 10 gives metres).
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
}

pub fn run(node: &Node, args: Args) -> Result<()> {
    let map = recordings::segment_map::read_segment_map(&args.segments, args.scale)
        .with_context(|| format!("reading {}", args.segments.display()))?;
    let mut out = node.output::<Segments>("segments")?;
    let wires: Vec<WireSegment> = map
        .segments
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let mut w = feature_records::convert::wire_segment(i as u64, 0, &r.segment);
            w.truth = label_to_wire(r.label);
            w
        })
        .collect();
    for chunk in wires.chunks(CHUNK_SEGMENTS) {
        stage::stopped(node)?;
        out.send(SegmentBatchHeader::default(), chunk)?;
    }
    out.close()?;
    // The file's ids, in segment order: the label aggregator writes them
    // (the graph numbers segments 0..n).
    let mut names = node.output::<Names>("names")?;
    let ids: Vec<&str> = map.segments.iter().map(|s| s.id.as_str()).collect();
    for (header, bytes) in wire::encode_names(&ids) {
        stage::stopped(node)?;
        names.send(header, &bytes)?;
    }
    names.close()?;
    node.count("segments", wires.len() as u64);
    node.count(
        "labelled",
        map.segments.iter().filter(|s| s.label.is_some()).count() as u64,
    );
    Ok(())
}

/// The `segment-source` service's stage.
pub struct SegmentSource;

impl stage::Stage for SegmentSource {
    const INFO: ServiceInfo = ServiceInfo {
        name: "segment-source",
        inputs: &[],
        // `names`: the file's ids, for the label aggregator.
        outputs: &[
            port("segments", PayloadType::Segments),
            port("names", PayloadType::Names),
        ],
        channels: Channels::NONE,
        summary: "reads a segment map file and publishes its segments and their ids",
    };
    type Args = Args;
    fn run(node: &bus::Node, args: Args) -> anyhow::Result<()> {
        run(node, args)
    }
}
