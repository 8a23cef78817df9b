//! Parameters of the simulated plant: contact model (spec §5) and sensor models.

use serde::{Deserialize, Serialize};

/// Contact model of the simulated plant (spec §5).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ContactModel {
    /// No contact (free motion).
    None,
    /// Bilateral constraint φ = 0 with Baumgarte stabilisation.
    Rigid,
    /// Unilateral spring-damper.
    Compliant,
}

/// Contact parameters.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ContactConfig {
    /// Which model.
    pub model: ContactModel,
    /// Baumgarte ω (rad/s) of the rigid constraint.
    #[serde(default = "default_baumgarte")]
    pub baumgarte_omega_rad_s: f64,
    /// Stiffness k of the compliant contact (N/m).
    #[serde(default = "default_stiffness")]
    pub stiffness_n_per_m: f64,
    /// Damping c of the compliant contact (N·s/m).
    #[serde(default = "default_damping")]
    pub damping_n_s_per_m: f64,
}

fn default_baumgarte() -> f64 {
    200.0
}
fn default_stiffness() -> f64 {
    1e5
}
fn default_damping() -> f64 {
    1000.0
}

/// Sensor noise and quantisation (all off = ideal sensors, as in the paper experiment).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SensorConfig {
    /// Seed of the noise generator (runs are reproducible).
    #[serde(default)]
    pub seed: u64,
    /// Encoder position noise σ (rad or m).
    #[serde(default)]
    pub position_noise_std: f64,
    /// Velocity noise σ (rad/s or m/s).
    #[serde(default)]
    pub velocity_noise_std: f64,
    /// Current noise σ (A).
    #[serde(default)]
    pub current_noise_std_a: f64,
    /// Force sensor noise σ (N).
    #[serde(default)]
    pub force_noise_std_n: f64,
    /// Encoder quantum (rad or m); 0 = none.
    #[serde(default)]
    pub position_quantum: f64,
    /// Current quantum (A); 0 = none.
    #[serde(default)]
    pub current_quantum_a: f64,
    /// Force quantum (N); 0 = none.
    #[serde(default)]
    pub force_quantum_n: f64,
}
