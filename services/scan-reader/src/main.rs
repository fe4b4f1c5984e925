//! The `scan-reader` service: one process of lintel's graph (its stage: `scan_reader`).

fn main() -> std::process::ExitCode {
    stage::service_main::<scan_reader::ScanReader>()
}
