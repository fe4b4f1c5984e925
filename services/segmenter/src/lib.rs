//! `segmenter`: laser scans in, settled map segments out.

use anyhow::Result;
use bus::{Event, Node};
use geometry::{MapSegment, ScanRef, Segmenter, SegmenterParams, SegmenterProfile};
use stage::{live_port, port, Channels, PayloadType, ServiceInfo};
use wire::{segment_flag, Scans, SegmentBatchHeader, Segments, WireSegment};

#[derive(clap::Parser, Debug, Clone)]
#[command(
    name = "segmenter",
    about = "Extract line segments from scans and fuse them into the segment map"
)]
pub struct Args {
    /// Scans without change before a map segment is settled and published.
    #[arg(long)]
    pub settle_scans: Option<u64>,
    /// Shortest segment extracted from one scan (m).
    #[arg(long)]
    pub min_length: Option<f64>,
    /// Parameter set: `default` (real laser logs) or `strict` (clean
    /// geometry: lintel's simulated recordings). `lintel run` chooses it by
    /// the recording unless told.
    #[arg(long, default_value = "default")]
    pub profile: SegmenterProfile,
}

fn params(args: &Args) -> SegmenterParams {
    let mut p: SegmenterParams = args.profile.params();
    if let Some(s) = args.settle_scans {
        p.map.settle_scans = s;
    }
    if let Some(l) = args.min_length {
        p.extraction.min_length = l;
    }
    p
}

fn to_wire(m: &MapSegment) -> WireSegment {
    let mut w = feature_records::convert::wire_segment(m.id, m.revision, &m.segment);
    w.observations = m.observations;
    w.points = m.points;
    w.residual = m.residual;
    if m.seen_from_left {
        w.flags |= segment_flag::SEEN_FROM_LEFT;
    }
    w
}

pub fn run(node: &Node, args: Args) -> Result<()> {
    let mut input = node.input::<Scans>("scans")?;
    let mut out = node.output::<Segments>("segments")?;
    let mut live = stage::live_feed::SegmentFeed::open(node)?;
    let mut seg = Segmenter::new(params(&args));
    let mut batch: Vec<WireSegment> = Vec::new();
    let mut scans = 0u64;
    let publish = |seg: &mut Segmenter,
                   settled: Vec<MapSegment>,
                   scans: u64,
                   batch: &mut Vec<WireSegment>,
                   out: &mut bus::Output<Segments>,
                   live: &mut Option<stage::live_feed::SegmentFeed>|
     -> Result<()> {
        batch.clear();
        batch.extend(settled.iter().map(to_wire));
        for id in seg.take_retired() {
            batch.push(WireSegment {
                id,
                flags: segment_flag::RETIRED,
                ..Default::default()
            });
        }
        if !batch.is_empty() {
            out.send(
                SegmentBatchHeader {
                    scans_seen: scans,
                    ..Default::default()
                },
                batch,
            )?;
            if let Some(feed) = live.as_mut() {
                feed.offer(batch)?;
            }
        }
        Ok(())
    };
    loop {
        match input.recv()? {
            Event::Input(b) => {
                let h = *b.header();
                let scan = ScanRef {
                    ranges: b.items(),
                    angle_min: h.angle_min,
                    angle_increment: h.angle_increment,
                    range_min: h.range_min,
                    range_max: h.range_max,
                    pose: geometry::Pose2::new(h.pose_x, h.pose_y, h.pose_theta),
                };
                seg.process(h.scan_index, &scan);
                scans += 1;
                let settled = seg.take_settled(h.scan_index);
                publish(&mut seg, settled, scans, &mut batch, &mut out, &mut live)?;
            }
            Event::InputClosed => break,
            Event::Stop => return Err(bus::BusError::Stopped.into()),
        }
    }
    let rest = seg.finish();
    publish(&mut seg, rest, scans, &mut batch, &mut out, &mut live)?;
    if let Some(feed) = live.take() {
        feed.finish(node)?;
    }
    let st = seg.stats();
    node.count("scans", st.scans);
    node.count("scans_without_valid_ranges", st.scans_without_valid_ranges);
    node.count("non_finite_poses", st.non_finite_poses);
    node.count("pose_jumps", st.pose_jumps);
    node.count("valid_points", st.valid_points);
    node.count(
        "dropped_spurious_segments",
        st.map.dropped_spurious_segments,
    );
    node.count("segments_emitted", st.map.emitted);
    out.close()?;
    Ok(())
}

/// The `segmenter` service's stage.
pub struct SegmenterStage;

impl stage::Stage for SegmenterStage {
    const INFO: ServiceInfo = ServiceInfo {
        name: "segmenter",
        inputs: &[port("scans", PayloadType::Scans)],
        // `live_segments`: the segments changed since the last frame, at
        // most 30 frames a second, for a live view.
        outputs: &[
            port("segments", PayloadType::Segments),
            live_port("live_segments", PayloadType::Segments),
        ],
        channels: Channels::NONE,
        summary: "extracts line segments from scans and fuses them into a map",
    };
    type Args = Args;
    fn run(node: &bus::Node, args: Args) -> anyhow::Result<()> {
        run(node, args)
    }
}
