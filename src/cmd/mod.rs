//! One module per subcommand; each has `Args` and `run(Args) -> anyhow::Result<ExitCode>`.
pub mod bench;
pub mod bench_hang;
pub mod bench_reader;
pub mod clean;
pub mod convert;
pub mod eval;
pub mod features;
pub mod graph;
pub mod info;
pub mod logs;
pub mod model;
pub mod run;
pub mod segment;
pub mod simulate;
pub mod solve;
pub mod train;
pub mod validate;
