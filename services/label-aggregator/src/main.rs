//! The `label-aggregator` service: one process of lintel's graph (its stage: `label_aggregator`).

fn main() -> std::process::ExitCode {
    stage::service_main::<label_aggregator::LabelAggregator>()
}
