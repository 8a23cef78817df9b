//! The paper's adaptive hybrid force-position controller, made implementable by spec §7, and the
//! baselines of spec §8.
//!
//! One file per piece of the scheme:
//! - [`compliance_model`]: the estimated model in the compliance frame (spec §7.1, eq. 14),
//!   built from the base regressor so that any URDF works.
//! - [`backstepping`]: the 3rd-order position backstepping (spec §7.2, eqs. 20–23, 31–32).
//! - [`force_law`]: the normal-force channel (spec §7.3, eqs. 24–28).
//! - [`motor_inversion`]: exact zero-order-hold inversion of the armature (spec §7.4).
//! - [`delay`]: the same inversion across a fixed actuation delay d (spec §7.4, last sentence).
//! - [`adaptive`]: the controller step that puts them together ([`AdaptiveController`]).
//! - [`signals`]: what the controller hands to the estimator ([`AdaptationSignals`]).
//! - [`estimator`] and [`projection`]: the parameter adaptation (spec §7.5, eqs. 37–46).
//! - [`baselines`]: known / fixed parameters and the classic hybrid controller (spec §8).
//!
//! Each control period the caller runs, in this order (spec §7.5 "Order within a period"):
//! 1. `AdaptiveController::step(&measurement, &reference.sample(t), estimator.params())` →
//!    voltages from π̂_k (apply them; on `Err` apply zero voltage) and the [`AdaptationSignals`];
//! 2. `Estimator::update(&signals)` → π̂_{k+1} for the next period.
//!
//! For the known/fixed baselines step 2 is skipped and the parameter slice is constant.

pub mod adaptive;
pub mod backstepping;
pub mod baselines;
pub mod compliance_model;
pub mod delay;
pub mod estimator;
pub mod force_law;
pub mod motor_inversion;
pub mod normal_estimate;
pub mod params;
pub mod projection;
pub mod signals;

#[cfg(test)]
pub(crate) mod test_support;

pub use adaptive::{AdaptiveController, ControlDiagnostics, ControlOutput};
pub use baselines::{baseline_params, HybridController};
pub use delay::{DelayCompensation, DelayTarget};
pub use estimator::Estimator;
pub use normal_estimate::NormalEstimator;
pub use params::{
    AdaptationConfig, ControllerConfig, ControllerKind, HybridConfig, NormalEstimateConfig,
};
pub use signals::AdaptationSignals;

/// Largest number of active joints any control message carries.
pub const MAX_JOINTS: usize = 8;
/// Largest number of base parameters any control message carries.
pub const MAX_BASE_PARAMS: usize = 64;
/// The compliance-frame scheme needs a square J_c = R_c J_v: exactly three active joints.
pub const CONTROLLED_JOINTS: usize = 3;

/// Why a controller or estimator refused to act. The caller applies zero voltage.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// An input value is NaN or infinite.
    #[error("{what}[{index}] is not finite ({value})")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// Index inside it.
        index: usize,
        /// The value.
        value: f64,
    },
    /// An input has the wrong length.
    #[error("{what}: expected length {expected}, got {got}")]
    Length {
        /// Which input.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// The model has a number of active joints this controller cannot handle.
    #[error(
        "the compliance-frame controller needs exactly {CONTROLLED_JOINTS} active joints \
         (J_c = R_c J_v must be square, spec §7.1), the model has {dof}"
    )]
    UnsupportedDof {
        /// Active joints of the model.
        dof: usize,
    },
    /// More base parameters than [`MAX_BASE_PARAMS`].
    #[error(
        "{got} base parameters exceed the message capacity MAX_BASE_PARAMS = {MAX_BASE_PARAMS}"
    )]
    TooManyParams {
        /// Number of base parameters.
        got: usize,
    },
    /// A matrix that must be inverted is singular (or not positive definite).
    #[error("{what} is singular or ill-conditioned at this configuration")]
    Singular {
        /// Which matrix.
        what: &'static str,
    },
    /// A computed quantity became NaN/inf (e.g. estimates far outside any sensible range).
    #[error("computed {what} is not finite")]
    Diverged {
        /// Which quantity.
        what: &'static str,
    },
    /// A configuration value is unusable; names the config key.
    #[error("config key `{key}`: {message}")]
    Config {
        /// Dotted config key.
        key: String,
        /// Why.
        message: String,
    },
}

impl ControlError {
    pub fn config(key: impl Into<String>, message: impl Into<String>) -> Self {
        ControlError::Config {
            key: key.into(),
            message: message.into(),
        }
    }
}

/// Refuse NaN/inf entries of an input slice.
pub(crate) fn check_finite(what: &'static str, values: &[f64]) -> Result<(), ControlError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(ControlError::NonFinite {
            what,
            index,
            value: values[index],
        }),
    }
}

/// One measurement of the arm, taken at the start of a control period (spec §7: q, q̇, motor
/// currents i, contact force λ). Plain fixed-capacity data so it can cross a process boundary.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct Measurement {
    /// Number of active joints stored (≤ [`MAX_JOINTS`]).
    pub dof: usize,
    /// Joint positions q (rad or m); entries ≥ `dof` are unused.
    pub q: [f64; MAX_JOINTS],
    /// Joint velocities q̇ (rad/s or m/s).
    pub qd: [f64; MAX_JOINTS],
    /// Motor currents i (A).
    pub current_a: [f64; MAX_JOINTS],
    /// Force sensor λ: the normal force on the tool, > 0 when pressing (spec §5) (N).
    pub normal_force_n: f64,
}

impl Measurement {
    /// Build from slices of equal length (≤ [`MAX_JOINTS`]). Values are not checked here;
    /// every controller step refuses NaN/inf.
    pub fn new(
        q: &[f64],
        qd: &[f64],
        current_a: &[f64],
        normal_force_n: f64,
    ) -> Result<Measurement, ControlError> {
        let dof = q.len();
        if dof > MAX_JOINTS {
            return Err(ControlError::Length {
                what: "measurement q",
                expected: MAX_JOINTS,
                got: dof,
            });
        }
        for (what, s) in [("measurement qd", qd), ("measurement current_a", current_a)] {
            if s.len() != dof {
                return Err(ControlError::Length {
                    what,
                    expected: dof,
                    got: s.len(),
                });
            }
        }
        let mut m = Measurement {
            dof,
            q: [0.0; MAX_JOINTS],
            qd: [0.0; MAX_JOINTS],
            current_a: [0.0; MAX_JOINTS],
            normal_force_n,
        };
        m.q[..dof].copy_from_slice(q);
        m.qd[..dof].copy_from_slice(qd);
        m.current_a[..dof].copy_from_slice(current_a);
        Ok(m)
    }

    /// Check the stored length against `dof` and refuse NaN/inf anywhere.
    pub fn validate(&self, dof: usize) -> Result<(), ControlError> {
        if self.dof != dof {
            return Err(ControlError::Length {
                what: "measurement",
                expected: dof,
                got: self.dof,
            });
        }
        check_finite("measurement q", &self.q[..dof])?;
        check_finite("measurement qd", &self.qd[..dof])?;
        check_finite("measurement current_a", &self.current_a[..dof])?;
        check_finite(
            "measurement normal_force_n",
            std::slice::from_ref(&self.normal_force_n),
        )
    }
}
