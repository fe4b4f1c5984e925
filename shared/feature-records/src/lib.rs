//! The feature map as it travels between lintel's processes: flat wire
//! records ([`codec`]), their conversions to and from library types
//! ([`convert`]), the records of one corridor partition ([`partitions`]),
//! and the stitching of partition labels into one map ([`stitch`]).
//!
//! Plain library code: it knows the wire records, not the bus.

pub mod codec;
pub mod convert;
pub mod partitions;
pub mod stitch;

pub use codec::{decode, records_of, Decoded, SegmentIndex};
pub use partitions::{partition_name, partition_records, RecordIndex, READY};
pub use stitch::Stitcher;
