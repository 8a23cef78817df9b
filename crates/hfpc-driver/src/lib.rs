//! The hfpc driver SDK: what a plant driver — the simulated arm, a mock, or real hardware —
//! implements ([`Driver`]), and the runtime that serves it on the bus ([`serve`]): the
//! fixed-period loop on absolute `CLOCK_MONOTONIC` deadlines (or lockstep), the latch of each
//! command at t_k + d, deadline monitoring, the command watchdog, the e-stop, the diagnostics,
//! and a guard that disables the drives however the loop ends ([`ActiveDriver`]).
//!
//! It depends on the bus contract (`hfpc-msgs`), the typed ports (`hfpc-bus`), the real-time
//! building blocks (`hfpc-rt`) and small crates only, and takes its own [`DriverSettings`]
//! (bus root, period, watchdog, limits), not the deployment's plant physics. A driver binary:
//!
//! ```no_run
//! use hfpc_driver::{CycleTime, Driver, DriverError, DriverSettings, JointArray};
//! use hfpc_driver::msgs::{ForceSensor, JointState, MAX_JOINTS};
//!
//! struct Drive { v: JointArray }
//! impl Driver for Drive {
//!     fn n_joints(&self) -> usize { 3 }
//!     fn read(&mut self, t: CycleTime, js: &mut JointState, _: &mut ForceSensor)
//!         -> Result<f64, DriverError> { js.n_joints = 3; Ok(t.time_s) }
//!     fn write(&mut self, _: CycleTime, v: &JointArray) -> Result<(), DriverError> {
//!         self.v = *v; Ok(())
//!     }
//!     fn applied_v(&self) -> &JointArray { &self.v }
//! }
//!
//! fn main() -> std::process::ExitCode {
//!     hfpc_driver::main("my-drive", |_: &DriverSettings| Ok(Drive { v: [0.0; MAX_JOINTS] }))
//! }
//! ```

pub mod driver;
pub mod guard;
pub mod mock;
pub mod serve;
pub mod settings;

pub use driver::{CycleTime, Driver, DriverError, FaultKind, JointArray};
pub use guard::ActiveDriver;
pub use hfpc_msgs as msgs;
pub use hfpc_rt::process::Mode;
pub use mock::{MockDriver, MockMotor, MockSettings};
pub use serve::{serve, ServeError};
pub use settings::DriverSettings;

/// The whole `main` of a driver binary `executable`: parse `--config FILE [--set k=v]...
/// [--mode lockstep|realtime] [--duration S]`, load the [`DriverSettings`] file, install
/// logging and signals, build the driver with `make` and [`serve`] it. Exit codes: 0 done,
/// 2 bad arguments or settings (nothing started), 3 another plant is running, 4 a fault
/// latched, 1 other failures.
pub fn main<D: Driver>(
    executable: &'static str,
    make: impl FnOnce(&DriverSettings) -> Result<D, ServeError>,
) -> std::process::ExitCode {
    hfpc_rt::process::service_main(
        executable,
        |args| {
            DriverSettings::load(&args.config, &args.set)
                .map(|s| s.log_format)
                .unwrap_or_default()
        },
        |args| {
            let settings = DriverSettings::load(&args.config, &args.set)?;
            let mut driver = make(&settings).map_err(|e| match e {
                ServeError::Driver { error, .. } => ServeError::Driver {
                    driver: executable,
                    error,
                },
                other => other,
            })?;
            serve(&mut driver, &settings, args.mode, args.duration)
        },
    )
}
