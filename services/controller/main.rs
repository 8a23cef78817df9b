//! `hfpc-controller`: the controller service of an hfpc deployment (see docs/bus.md).
//!
//! `hfpc-controller --config config/paper.toml [--set key=value]... [--mode lockstep|realtime] [--duration S]`
fn main() -> std::process::ExitCode {
    hfpc_services::controller::main()
}
