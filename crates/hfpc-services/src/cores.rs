//! The per-period computations a service runs, behind object-safe traits so the transport does
//! not depend on the physics and control code. The implementations ([`crate::wiring`])
//! wrap the experiment's node cores ([`hfpc_nodes::nodes`], the same code `hfpc
//! simulate` runs in one process), so a lockstep run across processes gives the same numbers.

use hfpc_bus::{AdaptationSignals, ForceSensor, JointState, MotorCommand};

/// A node core failed (the message names the cause).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct CoreError(pub String);

/// The controller: one cycle per sample.
pub trait ControllerCore {
    /// Active joints.
    fn n_joints(&self) -> usize;
    /// Base parameters p.
    fn n_params(&self) -> usize;
    /// True when the controller's estimate comes from the estimator (adaptive law).
    fn adaptive(&self) -> bool;
    /// Initial estimate π̂(0) (the prior, or π for the known baseline), `n_params` values.
    fn initial_estimate(&self, out: &mut [f64]);
    /// One control cycle for the sample (`js`, `fs`, time `js.header.sim_time_s`) with the
    /// estimate `pi_hat`: fill the command body (voltages, count, enable) and, when the law
    /// produced them, the adaptation signals body (returns true). A refused measurement gives
    /// zero volts and `Err` (the service goes on). The cycle's tool position (for the
    /// tracking limit) is known when this returns; its telemetry row is made by
    /// [`ControllerCore::record_cycle`].
    fn cycle(
        &mut self,
        js: &JointState,
        fs: &ForceSensor,
        pi_hat: &[f64],
        cmd: &mut MotorCommand,
        sig: &mut AdaptationSignals,
    ) -> Result<bool, CoreError>;
    /// The telemetry row and the core's statistics of the last [`ControllerCore::cycle`],
    /// with the estimate it used: bookkeeping that no output waits for, so the service runs
    /// it once the cycle's command and signals are out. Nothing when no cycle is pending.
    fn record_cycle(&mut self, pi_hat: &[f64]);
    /// Stream one telemetry row per cycle to `path` (CSV) from now on
    /// ([`crate::telemetry_stream`]); `lockstep`: keep every row (wait for the writer).
    fn start_telemetry(&mut self, path: &std::path::Path, lockstep: bool) -> Result<(), CoreError>;
    /// End the telemetry stream (the file is complete when this returns): rows written and
    /// rows dropped, none if no stream was started.
    fn finish_telemetry(&mut self) -> Result<Option<(u64, u64)>, CoreError>;
    /// In-plane distance of the measured tool point to the reference at the last cycle's
    /// sample (m; NaN before the first cycle).
    fn tracking_error_m(&self) -> f64;
    /// Where the core's own time went over the cycles so far: the law's step (reference
    /// sample, measurement checks, the law) and the telemetry of the cycle (tool point, row,
    /// hand-off to the stream's queue); `None` when the core does not measure it.
    fn profile(&self) -> Option<CoreProfile> {
        None
    }
}

/// Per-cycle durations inside [`ControllerCore::cycle`] (ns).
#[derive(Debug, Clone, Copy, Default)]
pub struct CoreProfile {
    /// The law's step ([`hfpc_nodes::nodes::ControllerNode::step`]).
    pub law: hfpc_bus::Percentiles,
    /// The telemetry of the cycle: the tool position (in the cycle) and the flags, row and
    /// queue hand-off (after the outputs).
    pub telemetry: hfpc_bus::Percentiles,
}

/// The estimator: one update per adaptation-signals message.
pub trait EstimatorCore {
    /// Base parameters p.
    fn n_params(&self) -> usize;
    /// π̂(0).
    fn initial_estimate(&self, out: &mut [f64]);
    /// π̂_{k+1} from the signals of period k, written to `out`; refused signals leave π̂
    /// unchanged and give `Err`.
    fn update(&mut self, sig: &AdaptationSignals, out: &mut [f64]) -> Result<(), CoreError>;
}
