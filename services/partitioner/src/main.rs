//! The `partitioner` service: one process of lintel's graph (its stage: `partitioner`).

fn main() -> std::process::ExitCode {
    stage::service_main::<partitioner::Partitioner>()
}
