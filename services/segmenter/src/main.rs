//! The `segmenter` service: one process of lintel's graph (its stage: `segmenter`).

fn main() -> std::process::ExitCode {
    stage::service_main::<segmenter::SegmenterStage>()
}
