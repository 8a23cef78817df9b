//! `hfpc-plant`: the plant service of an hfpc deployment (see docs/bus.md).
//!
//! `hfpc-plant --config config/paper.toml [--set key=value]... [--mode lockstep|realtime] [--duration S]`
fn main() -> std::process::ExitCode {
    hfpc::rt::daemon::main_for(hfpc::bus::Role::Plant)
}
