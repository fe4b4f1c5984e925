//! The services the launcher knows: each declares itself beside its code
//! (its stage's `INFO`: name, ports, channels), and this list gathers them
//! into the catalogue manifests are checked against and the table that runs
//! a stage as a thread of `lintel run --in-process`.

use manifest::Catalogue;
use stage::Stage;

macro_rules! services {
    ($($name:ident: $stage:path),* $(,)?) => {
        /// Every service's declaration, in pipeline order.
        pub const CATALOGUE: Catalogue = Catalogue(&[$(<$stage as Stage>::INFO),*]);

        $(
            #[doc = concat!("The name of [`", stringify!($stage), "`]'s service.")]
            pub const $name: &str = <$stage as Stage>::INFO.name;
        )*

        /// Run the stage of `service` on `node` (a thread of `--in-process`)
        /// with command-line `argv` (argv[0] is the program name).
        pub fn run_stage(service: &str, node: &bus::Node, argv: &[String]) -> anyhow::Result<()> {
            $(
                if service == $name {
                    return stage::run_stage::<$stage>(node, argv);
                }
            )*
            anyhow::bail!("no stage named '{service}'")
        }
    };
}

services! {
    SCAN_READER: scan_reader::ScanReader,
    SEGMENT_SOURCE: segment_source::SegmentSource,
    SEGMENTER: segmenter::SegmenterStage,
    FEATURE_BUILDER: feature_builder::FeatureBuilder,
    PARTITIONER: partitioner::Partitioner,
    MAP_WORKER: map_worker::MapWorker,
    LABEL_AGGREGATOR: label_aggregator::LabelAggregator,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_service_is_declared_once_and_its_binary_is_named_after_it() {
        let names: Vec<&str> = CATALOGUE.names().collect();
        let mut unique = names.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(
            unique.len(),
            names.len(),
            "a service declared twice: {names:?}"
        );
        // Each service's package, and so its binary, carries its name.
        let root = env!("CARGO_MANIFEST_DIR");
        for name in names {
            let toml = std::fs::read_to_string(format!("{root}/services/{name}/Cargo.toml"))
                .unwrap_or_else(|e| panic!("services/{name}/Cargo.toml: {e}"));
            assert!(
                toml.contains(&format!("name = \"{name}\"")),
                "services/{name}/Cargo.toml does not build a binary named {name}"
            );
        }
    }
}
