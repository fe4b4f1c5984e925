//! The `feature-builder` service: one process of lintel's graph (its stage: `feature_builder`).

fn main() -> std::process::ExitCode {
    stage::service_main::<feature_builder::FeatureBuilder>()
}
