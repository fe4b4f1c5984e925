//! The `remote-gateway` process of a run that takes remote workers
//! (`lintel run --listen`): see the library.

fn main() -> std::process::ExitCode {
    remote_gateway::main()
}
