//! `hfpc-estimator`: the estimator service of an hfpc deployment (see docs/bus.md).
//!
//! `hfpc-estimator --config config/paper.toml [--set key=value]... [--mode lockstep|realtime] [--duration S]`
fn main() -> std::process::ExitCode {
    hfpc_services::estimator::main()
}
