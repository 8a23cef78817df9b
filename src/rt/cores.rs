//! The per-period computations a service runs, behind object-safe traits so the transport does
//! not depend on the physics and control code. The implementations ([`crate::rt::wiring`])
//! wrap the experiment's node cores ([`crate::experiment::nodes`], the same code `hfpc
//! simulate` runs in one process), so a lockstep run across processes gives the same numbers.

use crate::bus::{AdaptationSignals, ForceSensor, JointState, MotorCommand};

/// A node core failed (the message names the cause).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct CoreError(pub String);

/// The plant: arm + motors + contact, integrated at `plant.step_s`.
pub trait PlantCore {
    /// Active joints.
    fn n_joints(&self) -> usize;
    /// Physics steps per control period (T / h).
    fn steps_per_period(&self) -> usize;
    /// Write the current sensor sample (q, q̇, i; force) into the message bodies (headers are
    /// the transport's) and return the plant's simulation time (s).
    fn sense(&mut self, js: &mut JointState, fs: &mut ForceSensor) -> f64;
    /// Lockstep: integrate one control period with `voltages_v` (saturated at the supply)
    /// latched at t_k + d (`plant.actuation_delay_s`; the previous command before) — exactly
    /// what `hfpc simulate` does.
    fn advance_period(&mut self, voltages_v: &[f64]) -> Result<(), CoreError>;
    /// The voltages the drive holds before the first latch (the start state's holding
    /// voltages, `experiment::nodes::holding_voltages`), `n_joints` values.
    fn holding_voltages(&self, out: &mut [f64]);
    /// Real time: hold `voltages_v` (saturated) for one physics step.
    fn step(&mut self, voltages_v: &[f64]) -> Result<(), CoreError>;
    /// The voltages the drives hold now (after saturation; V).
    fn applied_v(&self) -> &[f64];
    /// Drive protections (current limit, joint limits): the `FAULT_*` bit and the reason of a
    /// protection that tripped since the last call, else `None`. No allocation when nothing
    /// tripped.
    fn check_protection(&mut self) -> Option<(u32, String)>;
    /// Re-arm the protections after a re-enable (close the open-circuited drives).
    fn reset_protection(&mut self) -> Result<(), CoreError>;
}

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
    /// zero volts and `Err` (the cycle is still recorded; the service goes on).
    fn cycle(
        &mut self,
        js: &JointState,
        fs: &ForceSensor,
        pi_hat: &[f64],
        cmd: &mut MotorCommand,
        sig: &mut AdaptationSignals,
    ) -> Result<bool, CoreError>;
    /// Write the telemetry recorded so far (CSV) to `path`.
    fn write_telemetry(&self, path: &std::path::Path) -> Result<(), CoreError>;
    /// In-plane distance of the measured tool point to the reference at the last cycle's
    /// sample (m; NaN before the first cycle).
    fn tracking_error_m(&self) -> f64;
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
