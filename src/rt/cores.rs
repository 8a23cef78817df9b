//! The per-period computations a service runs, behind object-safe traits so the transport does
//! not depend on the physics and control code. The implementations are the experiment's node
//! cores (the same code `hfpc simulate` runs in one process), so a lockstep run across processes
//! gives the same numbers.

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
    /// Advance one physics step with the given armature voltages held (ZOH; the core
    /// saturates at the supply).
    fn step(&mut self, voltages_v: &[f64]) -> Result<(), CoreError>;
    /// Write the current sensor sample (q, q̇, i; force) into the message bodies (headers are
    /// the transport's).
    fn sense(&mut self, js: &mut JointState, fs: &mut ForceSensor) -> Result<(), CoreError>;
}

/// The controller: one cycle per sample.
pub trait ControllerCore {
    /// Active joints.
    fn n_joints(&self) -> usize;
    /// Base parameters p (0 for a controller without a model, e.g. the classic hybrid).
    fn n_params(&self) -> usize;
    /// True when the controller's estimate comes from the estimator (adaptive law).
    fn adaptive(&self) -> bool;
    /// Initial estimate π̂(0) (the prior), `n_params` values.
    fn initial_estimate(&self, out: &mut [f64]);
    /// One control cycle at sample time `t_s` with estimate `pi_hat`: fill the command body
    /// (voltages, count, enable) and, for the adaptive law, the adaptation signals body.
    fn cycle(
        &mut self,
        t_s: f64,
        js: &JointState,
        fs: &ForceSensor,
        pi_hat: &[f64],
        cmd: &mut MotorCommand,
        sig: &mut AdaptationSignals,
    ) -> Result<(), CoreError>;
    /// Record the cycle into the run's telemetry (called after `cycle`).
    fn record(
        &mut self,
        _t_s: f64,
        _js: &JointState,
        _fs: &ForceSensor,
        _cmd: &MotorCommand,
        _pi_hat: &[f64],
    ) {
    }
    /// Write the telemetry recorded so far (CSV) to `path`.
    fn write_telemetry(&self, _path: &std::path::Path) -> Result<(), CoreError> {
        Err(CoreError("this controller core records no telemetry".into()))
    }
}

/// The estimator: one update per adaptation-signals message.
pub trait EstimatorCore {
    /// Base parameters p.
    fn n_params(&self) -> usize;
    /// π̂(0).
    fn initial_estimate(&self, out: &mut [f64]);
    /// π̂_{k+1} from the signals of period k, written to `out`.
    fn update(&mut self, sig: &AdaptationSignals, out: &mut [f64]) -> Result<(), CoreError>;
}
