//! The `map-worker` service: one process of lintel's graph (its stage: `map_worker`).

// A worker grounds and solves tens of thousands of small networks, each a
// burst of small allocations freed together; glibc spent a third of the
// worker's time consolidating them, mimalloc's free lists a fraction of it
// (BENCHMARKS.md, "map workers' allocator").
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    stage::service_main::<map_worker::MapWorker>()
}
