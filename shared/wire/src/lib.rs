//! Wire types: the `#[repr(C)]`, [`ZeroCopySend`] payloads that lintel's
//! services exchange as iceoryx2 slice samples (a header plus a slice of
//! items), written once into shared memory and read in place.
//!
//! Every header starts with an [`Envelope`] that carries the stream protocol
//! (hello handshake, data, end of stream) and the per-publisher sequence
//! number that makes loss visible.

pub mod records;

use iceoryx2::prelude::ZeroCopySend;
use std::fmt::Debug;

/// What a sample means to the stream protocol.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EnvelopeKind {
    /// A batch of payload.
    Data = 0,
    /// Handshake from a publisher; the subscriber acknowledges it before
    /// any data flows (iceoryx2 drops samples, silently, until a subscriber
    /// has received once after the publisher connected).
    Hello = 1,
    /// End of stream from this publisher: nothing more will follow.
    End = 2,
}

/// The stream-protocol prefix of every header.
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    ZeroCopySend,
    bytemuck::NoUninit,
    bytemuck::AnyBitPattern,
)]
#[type_name("lintel::wire::Envelope")]
pub struct Envelope {
    /// An [`EnvelopeKind`] as `u32`.
    pub kind: u32,
    /// Index of the publishing instance (e.g. worker 3 of 4).
    pub publisher: u32,
    /// Sequence number of data batches of this publisher, from 0.
    pub seq: u64,
    /// Checksum of the items (see [`checksum`]), so a receiver can prove the
    /// batch arrived unchanged.
    pub checksum: u64,
}

impl Envelope {
    pub fn kind(&self) -> Option<EnvelopeKind> {
        match self.kind {
            0 => Some(EnvelopeKind::Data),
            1 => Some(EnvelopeKind::Hello),
            2 => Some(EnvelopeKind::End),
            _ => None,
        }
    }
}

/// A header type that starts with an [`Envelope`].
pub trait WireHeader: ZeroCopySend + Copy + Debug + Default + Send + 'static {
    fn envelope(&self) -> &Envelope;
    fn envelope_mut(&mut self) -> &mut Envelope;
}

/// A payload kind: which header and which item type one batch carries.
pub trait Payload: Send + 'static {
    type Header: WireHeader;
    /// `NoUninit`: no padding, so a batch's bytes can be hashed soundly.
    type Item: ZeroCopySend + bytemuck::NoUninit + Copy + Debug + Default + Send + 'static;
    /// The manifest's name of this payload type.
    const NAME: &'static str;
    /// Items a batch of this payload holds at most without the publisher
    /// growing its shared-memory segment (batches are chunked to this).
    const MAX_BATCH: usize = 1 << 16;
}

macro_rules! wire_header {
    ($t:ty) => {
        impl WireHeader for $t {
            fn envelope(&self) -> &Envelope {
                &self.env
            }
            fn envelope_mut(&mut self) -> &mut Envelope {
                &mut self.env
            }
        }
    };
}

/// One laser scan: the header carries its geometry and pose, the items are
/// its ranges in metres.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, bytemuck::NoUninit)]
#[type_name("lintel::wire::ScanHeader")]
pub struct ScanHeader {
    pub env: Envelope,
    /// Index of the scan in the recording (0-based, across loops).
    pub scan_index: u64,
    pub stamp_ns: u64,
    pub pose_x: f64,
    pub pose_y: f64,
    pub pose_theta: f64,
    pub angle_min: f32,
    pub angle_increment: f32,
    pub range_min: f32,
    pub range_max: f32,
}
wire_header!(ScanHeader);

pub struct Scans;
impl Payload for Scans {
    type Header = ScanHeader;
    type Item = f32;
    const NAME: &'static str = "scans";
    const MAX_BATCH: usize = 8192;
}

/// No ground-truth label.
pub const NO_LABEL: u8 = u8::MAX;

/// A settled map segment (or a revision of one).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, bytemuck::NoUninit)]
#[type_name("lintel::wire::WireSegment")]
pub struct WireSegment {
    pub id: u64,
    pub revision: u32,
    /// Ground-truth label index (`geometry::Label as u8`), or [`NO_LABEL`].
    pub truth: u8,
    /// [`segment_flag`]s.
    pub flags: u8,
    pub _pad: [u8; 2],
    pub x1: f64,
    pub y1: f64,
    pub x2: f64,
    pub y2: f64,
    /// How many scan observations were fused into it.
    pub observations: u32,
    /// Scan points supporting it.
    pub points: u32,
    /// RMS distance of its points to the fitted line, metres.
    pub residual: f64,
}

impl Default for WireSegment {
    fn default() -> Self {
        Self {
            id: 0,
            revision: 0,
            truth: NO_LABEL,
            flags: 0,
            _pad: [0; 2],
            x1: 0.0,
            y1: 0.0,
            x2: 0.0,
            y2: 0.0,
            observations: 0,
            points: 0,
            residual: 0.0,
        }
    }
}

/// Flags of [`WireSegment::flags`].
pub mod segment_flag {
    /// The segment was merged into another one: forget it.
    pub const RETIRED: u8 = 1;
    /// The laser saw the segment from the left of `(x1, y1) → (x2, y2)`:
    /// the free space its sensor stood in lies on that side.
    pub const SEEN_FROM_LEFT: u8 = 2;
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, bytemuck::NoUninit)]
#[type_name("lintel::wire::SegmentBatchHeader")]
pub struct SegmentBatchHeader {
    pub env: Envelope,
    /// Scans integrated when this batch was settled.
    pub scans_seen: u64,
}
wire_header!(SegmentBatchHeader);

pub struct Segments;
impl Payload for Segments {
    type Header = SegmentBatchHeader;
    type Item = WireSegment;
    const NAME: &'static str = "segments";
}

/// A chunk of the segments' names (the ids a segment map file gives them),
/// in segment order: each name is its length as a little-endian `u32`, then
/// its UTF-8 bytes ([`encode_names`], [`NameDecoder`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, bytemuck::NoUninit)]
#[type_name("lintel::wire::NameBatchHeader")]
pub struct NameBatchHeader {
    pub env: Envelope,
    /// The segment id of the chunk's first name.
    pub first: u64,
    /// Names in the chunk.
    pub count: u64,
}
wire_header!(NameBatchHeader);

pub struct Names;
impl Payload for Names {
    type Header = NameBatchHeader;
    type Item = u8;
    const NAME: &'static str = "names";
    const MAX_BATCH: usize = 1 << 20;
}

/// The names of segments `0..names.len()` as chunks of at most
/// [`Names::MAX_BATCH`] bytes (a longer name is a chunk of its own): each
/// chunk's header and bytes.
pub fn encode_names<S: AsRef<str>>(names: &[S]) -> Vec<(NameBatchHeader, Vec<u8>)> {
    let mut chunks = Vec::new();
    let mut bytes = Vec::new();
    let mut header = NameBatchHeader::default();
    for (i, name) in names.iter().enumerate() {
        let name = name.as_ref().as_bytes();
        if !bytes.is_empty() && bytes.len() + 4 + name.len() > Names::MAX_BATCH {
            chunks.push((header, std::mem::take(&mut bytes)));
            header = NameBatchHeader {
                first: i as u64,
                ..Default::default()
            };
        }
        bytes.extend_from_slice(&(name.len() as u32).to_le_bytes());
        bytes.extend_from_slice(name);
        header.count += 1;
    }
    if !bytes.is_empty() {
        chunks.push((header, bytes));
    }
    chunks
}

/// Collects [`Names`] chunks back into one name per segment id.
#[derive(Debug, Default)]
pub struct NameDecoder {
    names: Vec<String>,
}

impl NameDecoder {
    /// Adds one chunk. Fails, naming the problem, on a chunk that does not
    /// hold what its header says.
    pub fn add(&mut self, header: &NameBatchHeader, bytes: &[u8]) -> Result<(), String> {
        let mut rest = bytes;
        let mut names = Vec::with_capacity(header.count as usize);
        while !rest.is_empty() {
            let (len, tail) = rest
                .split_first_chunk::<4>()
                .ok_or("a name's length is cut short")?;
            let len = u32::from_le_bytes(*len) as usize;
            let name = tail.get(..len).ok_or("a name is cut short")?;
            let name =
                std::str::from_utf8(name).map_err(|e| format!("a name is not UTF-8: {e}"))?;
            names.push(name.to_string());
            rest = &tail[len..];
        }
        if names.len() as u64 != header.count {
            return Err(format!(
                "the chunk holds {} names, its header says {}",
                names.len(),
                header.count
            ));
        }
        let first = header.first as usize;
        if self.names.len() < first + names.len() {
            self.names.resize(first + names.len(), String::new());
        }
        for (k, name) in names.into_iter().enumerate() {
            self.names[first + k] = name;
        }
        Ok(())
    }

    /// The name of each segment id (empty where none came).
    pub fn into_names(self) -> Vec<String> {
        self.names
    }
}

/// Tags of [`FeatureRecord`].
pub mod record_tag {
    /// A segment with its geometry and scalar features.
    pub const SEGMENT: u32 = 0;
    /// A pair relation between two segments (`kind` says which).
    pub const RELATION: u32 = 1;
    /// A line (aggregate of aligned segments).
    pub const LINE: u32 = 2;
    /// A corridor (two facing lines).
    pub const CORRIDOR: u32 = 3;
}

/// Flags of [`FeatureRecord::flags`].
pub mod record_flag {
    /// In a partition: the segment belongs to the partition's core (the
    /// worker's answer for it counts); otherwise it is halo context.
    pub const CORE: u32 = 1;
    /// A segment seen from the left of its end points' order (as
    /// [`segment_flag::SEEN_FROM_LEFT`]).
    pub const SEEN_FROM_LEFT: u32 = 2;
}

/// One record of the feature map: a segment, a relation, a wall line or a
/// corridor, in one fixed-size layout so that a batch is one flat slice.
/// Written and read through the typed records of [`records`].
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    ZeroCopySend,
    bytemuck::NoUninit,
    bytemuck::AnyBitPattern,
)]
#[type_name("lintel::wire::FeatureRecord")]
pub struct FeatureRecord {
    /// A [`record_tag`].
    pub tag: u32,
    /// For relations: the relation kind; for segments: the ground-truth label
    /// or [`NO_LABEL`].
    pub kind: u32,
    /// [`record_flag`]s.
    pub flags: u32,
    pub revision: u32,
    /// Segment id / first segment of a relation / line id.
    pub a: u64,
    /// Second segment of a relation; line of a segment (`u64::MAX` = none).
    pub b: u64,
    /// Geometry. Segments: x1, y1, x2, y2. Lines: centroid x, y and unit
    /// direction x, y. Relations and corridors: unused.
    pub geom: [f64; 4],
    /// Scalar features, per tag: see [`records`], which reads and writes
    /// every field of every tag.
    pub values: [f64; 10],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, bytemuck::NoUninit)]
#[type_name("lintel::wire::FeatureBatchHeader")]
pub struct FeatureBatchHeader {
    pub env: Envelope,
    /// Which version of the feature map this chunk belongs to.
    pub epoch: u32,
    /// 1 on the last chunk of an epoch: the map is complete.
    pub final_chunk: u32,
    /// Records in the whole epoch.
    pub total_records: u64,
}
wire_header!(FeatureBatchHeader);

pub struct Features;
impl Payload for Features {
    type Header = FeatureBatchHeader;
    type Item = FeatureRecord;
    const NAME: &'static str = "features";
}

/// One partition to classify: its core and halo segments with the relations
/// among them.
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    ZeroCopySend,
    bytemuck::NoUninit,
    bytemuck::AnyBitPattern,
)]
#[type_name("lintel::wire::PartitionHeader")]
pub struct PartitionHeader {
    pub env: Envelope,
    pub partition: u64,
    pub revision: u32,
    /// Worker instance the partitioner chose.
    pub worker: u32,
    pub core_segments: u32,
    pub halo_segments: u32,
    pub relations: u32,
    pub _pad: u32,
}
wire_header!(PartitionHeader);

pub struct Partitions;
impl Payload for Partitions {
    type Header = PartitionHeader;
    type Item = FeatureRecord;
    const NAME: &'static str = "partitions";
}

/// The label of one segment as a worker decided it.
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    ZeroCopySend,
    bytemuck::NoUninit,
    bytemuck::AnyBitPattern,
)]
#[type_name("lintel::wire::WireLabel")]
pub struct WireLabel {
    pub segment: u64,
    /// `geometry::Label as u8`.
    pub label: u8,
    /// Ground truth or [`NO_LABEL`].
    pub truth: u8,
    /// [`label_flag`]s: in the partition's core, seen from the left.
    pub flags: u8,
    /// 1 if the segment is shown indeterminate: a credal model makes another
    /// label the MAP label under a distribution of its credal set that the
    /// inner search found. 0 does not certify the label.
    pub indeterminate: u8,
    /// Max-marginal confidence of the label, in [0, 1].
    pub confidence: f32,
    /// Distance of the segment from the partition boundary (metres), used to
    /// choose between partitions that overlap at a halo.
    pub depth_inside: f32,
    pub revision: u32,
    pub geom: [f64; 4],
}

/// Bits of [`WireLabel::flags`].
pub mod label_flag {
    /// The segment is in the partition's core (its answer counts).
    pub const CORE: u8 = 1;
    /// Its laser saw it from the left of `geom`'s end points in their order.
    pub const SEEN_FROM_LEFT: u8 = 2;
}

impl WireLabel {
    pub fn is_core(&self) -> bool {
        self.flags & label_flag::CORE != 0
    }

    pub fn seen_from_left(&self) -> bool {
        self.flags & label_flag::SEEN_FROM_LEFT != 0
    }
}

#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    ZeroCopySend,
    bytemuck::NoUninit,
    bytemuck::AnyBitPattern,
)]
#[type_name("lintel::wire::LabelBatchHeader")]
pub struct LabelBatchHeader {
    pub env: Envelope,
    pub partition: u64,
    pub revision: u32,
    /// Inference method code (0 exact, 1 approximate, 2 credal, 3 forwarded).
    pub method: u32,
    pub log_prob: f64,
    pub solve_ns: u64,
    pub ground_ns: u64,
}
wire_header!(LabelBatchHeader);

pub struct Labels;
impl Payload for Labels {
    type Header = LabelBatchHeader;
    type Item = WireLabel;
    const NAME: &'static str = "labels";
}

/// Acknowledgement from a worker that a partition is done (load balancing).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, bytemuck::NoUninit)]
#[type_name("lintel::wire::AckHeader")]
pub struct AckHeader {
    pub env: Envelope,
}
wire_header!(AckHeader);

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, bytemuck::NoUninit)]
#[type_name("lintel::wire::WorkAck")]
pub struct WorkAck {
    /// The worker's replica index.
    pub worker: u32,
    /// The revision of the partition acknowledged (0 in a greeting).
    pub revision: u32,
    /// The partition acknowledged, or `READY` in a greeting.
    pub partition: u64,
    /// The worker process's id, in every ack: a new one in a greeting
    /// means the worker was restarted and lost what it held.
    pub incarnation: u32,
    /// [`ack_flag`]s of a greeting (zero in an answer); also keeps the
    /// struct free of padding.
    pub flags: u32,
}

/// An ack with this partition id is a greeting: "worker (re)started"; the
/// partitioner re-sends what the previous incarnation left unanswered.
pub const READY: u64 = u64::MAX;

/// What a greeting ([`WorkAck`] with the [`READY`] partition) says of its slot.
pub mod ack_flag {
    /// A slot with no worker behind it now (a remote slot no remote worker
    /// holds): healthy, and given nothing.
    pub const AWAY: u32 = 1;
    /// A worker on another host, reached through the run's gateway: the
    /// launcher cannot restart it, so a silent one is never reported as
    /// stalled; its partitions go to the others, and the gateway says when
    /// it is gone.
    pub const REMOTE: u32 = 2;
}

pub struct Acks;
impl Payload for Acks {
    type Header = AckHeader;
    type Item = WorkAck;
    const NAME: &'static str = "acks";
    const MAX_BATCH: usize = 64;
}

/// The partitions of one epoch of the map, from the partitioner to the label
/// aggregator: which results make up the labelled map. Partitions are named
/// by a hash of their records, so a partition that did not change between
/// epochs keeps its name (and its answer) and a revised one gets a new name.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, bytemuck::NoUninit)]
#[type_name("lintel::wire::PlanHeader")]
pub struct PlanHeader {
    pub env: Envelope,
    /// The feature-map epoch the plan was made from.
    pub epoch: u32,
    /// 1 on the last chunk of a plan.
    pub final_chunk: u32,
    /// Partitions in the whole plan.
    pub total: u64,
}
wire_header!(PlanHeader);

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, bytemuck::NoUninit)]
#[type_name("lintel::wire::PlannedPartition")]
pub struct PlannedPartition {
    /// The name the partition was dispatched under (`PartitionHeader::partition`).
    pub partition: u64,
    /// Its position in the plan: the partition number of the outputs.
    pub index: u32,
    pub core_segments: u32,
}

pub struct Plans;
impl Payload for Plans {
    type Header = PlanHeader;
    type Item = PlannedPartition;
    const NAME: &'static str = "plans";
    const MAX_BATCH: usize = 1 << 14;
}

/// The 64-bit XXH3 hash of the bytes of a slice of plain-old-data items:
/// enough to prove a batch arrived unchanged, at memory speed on large
/// batches.
///
/// `NoUninit` (checked when a type derives it) means the items have no
/// padding: every byte read is initialised, so hashing them is sound, and
/// equal items always hash equal (the hash is also a partition's name).
/// A type with padding cannot be hashed:
///
/// ```compile_fail
/// #[derive(Clone, Copy, bytemuck::NoUninit)]
/// #[repr(C)]
/// struct Padded { a: u8, b: u64 } // 7 bytes of padding after `a`
/// wire::checksum(&[Padded { a: 1, b: 2 }]);
/// ```
pub fn checksum<T: bytemuck::NoUninit>(items: &[T]) -> u64 {
    xxhash_rust::xxh3::xxh3_64(bytemuck::cast_slice(items))
}

/// The [`checksum`] of a batch computed while it is written, item by item:
/// a producer that writes its batch in place (e.g. into a loaned
/// shared-memory sample) folds each item in while it is still in cache, so
/// publishing the batch costs nothing that grows with its size.
#[derive(Clone)]
pub struct Checksum(xxhash_rust::xxh3::Xxh3);

impl std::fmt::Debug for Checksum {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Checksum({:016x})", self.finish())
    }
}

impl Default for Checksum {
    fn default() -> Self {
        Checksum::new()
    }
}

impl Checksum {
    pub fn new() -> Checksum {
        Checksum(xxhash_rust::xxh3::Xxh3::new())
    }

    /// Fold in more items (their bytes, in order).
    #[inline]
    pub fn update<T: bytemuck::NoUninit>(&mut self, items: &[T]) {
        self.0.update(bytemuck::cast_slice(items));
    }

    /// The checksum of everything folded in so far.
    pub fn finish(&self) -> u64 {
        self.0.digest()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_come_back_whole_across_chunks() {
        // Long enough for several chunks; names a CSV quotes, empty and unicode.
        let mut names: Vec<String> = (0..300_000).map(|i| format!("L{}_{i}", i % 7)).collect();
        names[3] = "a, \"quoted\"\nname".into();
        names[4] = String::new();
        names[5] = "Tür".into();
        let chunks = encode_names(&names);
        assert!(chunks.len() > 1, "{} chunk(s)", chunks.len());
        assert!(chunks.iter().all(|(_, b)| b.len() <= Names::MAX_BATCH));
        let mut decoder = NameDecoder::default();
        // In any order: each chunk says where it starts.
        for (h, b) in chunks.iter().rev() {
            decoder.add(h, b).unwrap();
        }
        assert_eq!(decoder.into_names(), names);
        let (h, b) = &chunks[0];
        let mut d = NameDecoder::default();
        assert!(
            d.add(h, &b[..b.len() - 1]).is_err(),
            "a cut chunk is refused"
        );
        let wrong = NameBatchHeader {
            count: h.count + 1,
            ..*h
        };
        assert!(d.add(&wrong, b).unwrap_err().contains("header says"));
    }

    #[test]
    fn checksum_sees_every_change() {
        let a = [1.0f32, 2.0, 3.0];
        let mut b = a;
        assert_eq!(checksum(&a), checksum(&b));
        b[2] = 3.0001;
        assert_ne!(checksum(&a), checksum(&b));
        assert_ne!(checksum::<f32>(&[]), checksum(&[0.0f32]));
    }

    #[test]
    fn checksum_is_xxh3_64() {
        // The reference value of XXH3-64 (seed 0) for no bytes.
        assert_eq!(checksum::<u8>(&[]), 0x2d06_8005_38d3_94c2);
    }

    #[test]
    fn checksum_item_by_item_equals_whole_batch() {
        #[derive(Clone, Copy, bytemuck::NoUninit)]
        #[repr(C)]
        struct Odd {
            a: u64,
            b: u32,
            c: u8,
            _pad: [u8; 3],
        }
        let items: Vec<Odd> = (0..97u64)
            .map(|i| Odd {
                a: i * 7919,
                b: i as u32 ^ 0xdead,
                c: i as u8,
                _pad: [0; 3],
            })
            .collect();
        for n in [0, 1, 2, 3, 4, 5, 31, 96, 97] {
            let mut c = Checksum::new();
            for it in &items[..n] {
                c.update(std::slice::from_ref(it));
            }
            assert_eq!(c.finish(), checksum(&items[..n]), "{n} items");
        }
        // Uneven splits of bytes, too.
        let bytes: Vec<u8> = (0..200u32).map(|i| (i * 31 % 251) as u8).collect();
        for cut in [0, 1, 7, 31, 32, 33, 64, 199, 200] {
            let mut c = Checksum::new();
            c.update(&bytes[..cut]);
            c.update(&bytes[cut..]);
            assert_eq!(c.finish(), checksum(&bytes), "cut {cut}");
        }
    }

    #[test]
    fn envelope_kinds_round_trip() {
        for k in [EnvelopeKind::Data, EnvelopeKind::Hello, EnvelopeKind::End] {
            let e = Envelope {
                kind: k as u32,
                ..Default::default()
            };
            assert_eq!(e.kind(), Some(k));
        }
        assert_eq!(
            Envelope {
                kind: 9,
                ..Default::default()
            }
            .kind(),
            None
        );
    }
}
