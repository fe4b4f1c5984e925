//! `feature-builder`: settled map segments in, the feature map out (segments
//! with their features, pair relations, lines, corridors) as record chunks.

use stage::{port, Channels, PayloadType, ServiceInfo};
use std::collections::BTreeMap;

use anyhow::Result;
use bus::{Event, Node};
use features::FeatureParams;
use wire::records::SegmentIdentity;
use wire::{segment_flag, FeatureBatchHeader, FeatureRecord, Features, Segments, WireSegment};

use feature_records::codec::{encode_each, record_count};
use feature_records::convert::segment_from_geom;

/// Records per chunk: large maps travel as several samples, not one huge one.
pub const CHUNK_RECORDS: usize = 1 << 16;

#[derive(clap::Parser, Debug, Clone)]
#[command(
    name = "feature-builder",
    about = "Compute the features and relations of the segment map"
)]
pub struct Args {
    /// Distance under which nearest endpoints make two segments `Neighbours` (m).
    #[arg(long)]
    pub neighbour_distance: Option<f64>,
    /// Publish a new epoch of the feature map every this many scans of the
    /// recording (if the map changed), so classification starts before the
    /// recording ends; 0 = only once, at the end of the stream. The last
    /// epoch is always the whole final map.
    #[arg(long, default_value_t = 600)]
    pub epoch_scans: u64,
}

/// The current segment map: the latest revision of every segment not retired.
#[derive(Default)]
pub struct SegmentTable {
    by_id: BTreeMap<u64, WireSegment>,
}

impl SegmentTable {
    pub fn apply(&mut self, items: &[WireSegment]) {
        for w in items {
            if w.flags & segment_flag::RETIRED != 0 {
                self.by_id.remove(&w.id);
                continue;
            }
            match self.by_id.get(&w.id) {
                Some(cur) if cur.revision > w.revision => {}
                _ => {
                    self.by_id.insert(w.id, *w);
                }
            }
        }
    }

    pub fn len(&self) -> usize {
        self.by_id.len()
    }

    pub fn is_empty(&self) -> bool {
        self.by_id.is_empty()
    }

    /// In id order, so the feature map is the same whatever the arrival
    /// order; all core (a whole map).
    pub fn identities(&self) -> Vec<SegmentIdentity> {
        self.by_id
            .values()
            .map(|w| SegmentIdentity {
                id: w.id,
                revision: w.revision,
                truth: w.truth,
                core: true,
                seen_from_left: w.flags & segment_flag::SEEN_FROM_LEFT != 0,
                ends: [w.x1, w.y1, w.x2, w.y2],
            })
            .collect()
    }
}

pub fn feature_params(args: &Args) -> FeatureParams {
    let mut p = FeatureParams::default();
    if let Some(d) = args.neighbour_distance {
        p.neighbour_max_distance = d;
    }
    p
}

pub fn run(node: &Node, args: Args) -> Result<()> {
    let mut input = node.input::<Segments>("segments")?;
    let mut out = node.output::<Features>("features")?;
    let mut table = SegmentTable::default();
    let params = feature_params(&args);
    let mut epochs = 0u32;
    let mut changed = false;
    let mut next_epoch_at = args.epoch_scans;
    loop {
        match input.recv()? {
            Event::Input(b) => {
                changed |= !b.items().is_empty();
                table.apply(b.items());
                let scans = b.header().scans_seen;
                // Streaming: the map so far, while the recording goes on.
                if args.epoch_scans > 0 && changed && scans >= next_epoch_at {
                    send_epoch(node, &mut out, epochs, &table, &params)?;
                    epochs += 1;
                    changed = false;
                    next_epoch_at = scans + args.epoch_scans;
                }
            }
            Event::InputClosed => break,
            Event::Stop => return Err(bus::BusError::Stopped.into()),
        }
    }
    // The final map: always sent (even unchanged or empty), so downstream
    // knows the last epoch is complete when the stream then closes.
    let fm = send_epoch(node, &mut out, epochs, &table, &params)?;
    node.count("epochs", u64::from(epochs) + 1);
    node.count("segments", table.len() as u64);
    node.count("relations", fm.relations.len() as u64);
    node.count("lines", fm.lines.len() as u64);
    node.count("corridors", fm.corridors.len() as u64);
    out.close()?;
    Ok(())
}

/// Computes the feature map of the table and publishes it as epoch `epoch`.
fn send_epoch(
    node: &Node,
    out: &mut bus::Output<Features>,
    epoch: u32,
    table: &SegmentTable,
    params: &FeatureParams,
) -> Result<features::FeatureMap> {
    let segments = table.identities();
    let geometry: Vec<_> = segments
        .iter()
        .map(|s| segment_from_geom(&s.ends))
        .collect();
    let seen: Vec<bool> = segments.iter().map(|s| s.seen_from_left).collect();
    let t0 = std::time::Instant::now();
    let fm = features::build_features_seen(&geometry, None, &seen, params);
    node.count("features_ns", t0.elapsed().as_nanos() as u64);
    // Written record by record straight into the outgoing shared-memory
    // batches: the feature map is never staged in an intermediate buffer.
    let mut batches = FeatureChunks::new(out, epoch, record_count(&segments, &fm));
    encode_each(&segments, &fm, |r| batches.push(r))?;
    batches.finish()?;
    Ok(fm)
}

/// One epoch of the feature map as a stream of chunks of at most
/// `CHUNK_RECORDS` records, each written in place into its outgoing batch;
/// the last chunk is marked final (an empty map is one empty final chunk).
pub struct FeatureChunks<'a> {
    out: &'a mut bus::Output<Features>,
    epoch: u32,
    total: usize,
    sent: usize,
    current: Option<bus::BatchWriter<Features>>,
    /// With several downstream services one chunk is copied to each.
    fan_out: Vec<FeatureRecord>,
}

impl<'a> FeatureChunks<'a> {
    pub fn new(out: &'a mut bus::Output<Features>, epoch: u32, total: usize) -> Self {
        FeatureChunks {
            out,
            epoch,
            total,
            sent: 0,
            current: None,
            fan_out: Vec::new(),
        }
    }

    fn header(&self, last: bool) -> FeatureBatchHeader {
        FeatureBatchHeader {
            epoch: self.epoch,
            final_chunk: last as u32,
            total_records: self.total as u64,
            ..Default::default()
        }
    }

    pub fn push(&mut self, record: FeatureRecord) -> Result<()> {
        if self.sent >= self.total {
            anyhow::bail!("more feature records than the {} announced", self.total);
        }
        if self.out.targets() > 1 {
            self.fan_out.push(record);
            self.sent += 1;
            if self.fan_out.len() == CHUNK_RECORDS || self.sent == self.total {
                let h = self.header(self.sent == self.total);
                self.out.send(h, &self.fan_out)?;
                self.fan_out.clear();
            }
            return Ok(());
        }
        let w = match &mut self.current {
            Some(w) => w,
            None => {
                let len = CHUNK_RECORDS.min(self.total - self.sent);
                self.current.insert(self.out.writer(0, len)?)
            }
        };
        w.push(record);
        self.sent += 1;
        if w.is_full() {
            let w = self.current.take().expect("an open chunk");
            let h = self.header(self.sent == self.total);
            self.out.send_written(w, h)?;
        }
        Ok(())
    }

    /// Every announced record must have been pushed.
    pub fn finish(self) -> Result<()> {
        if self.sent != self.total {
            anyhow::bail!(
                "{} of the {} announced feature records were written",
                self.sent,
                self.total
            );
        }
        if self.total == 0 {
            let h = self.header(true);
            self.out.send(h, &[])?;
        }
        Ok(())
    }
}

/// One epoch of the feature map, from records already in memory.
pub fn send_chunks(
    out: &mut bus::Output<Features>,
    epoch: u32,
    records: &[FeatureRecord],
) -> Result<()> {
    let mut chunks = FeatureChunks::new(out, epoch, records.len());
    for r in records {
        chunks.push(*r)?;
    }
    chunks.finish()
}

/// The `feature-builder` service's stage.
pub struct FeatureBuilder;

impl stage::Stage for FeatureBuilder {
    const INFO: ServiceInfo = ServiceInfo {
        name: "feature-builder",
        inputs: &[port("segments", PayloadType::Segments)],
        outputs: &[port("features", PayloadType::Features)],
        channels: Channels::NONE,
        summary: "computes segment features and spatial relations",
    };
    type Args = Args;
    fn run(node: &bus::Node, args: Args) -> anyhow::Result<()> {
        run(node, args)
    }
}
