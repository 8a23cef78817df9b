//! `hfpc-plant`: the plant service of an hfpc deployment (see docs/bus.md).
//!
//! `hfpc-plant --config config/paper.toml [--set key=value]... [--mode lockstep|realtime] [--duration S]`
fn main() -> std::process::ExitCode {
    hfpc_services::plant::main()
}
