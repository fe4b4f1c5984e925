//! The `segment-source` service: one process of lintel's graph (its stage: `segment_source`).

fn main() -> std::process::ExitCode {
    stage::service_main::<segment_source::SegmentSource>()
}
