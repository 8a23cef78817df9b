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

/// What changes in the real plant during a run, unknown to the controller (`[scenario]`).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ScenarioKind {
    /// The paper's experiment: nothing changes.
    #[default]
    None,
    /// A point mass is attached at the tool point at `payload_time_s`.
    Payload,
    /// The real plane is tilted about an axis through the start contact point (vertex A).
    TiltedPlane,
}

/// The scenario of a run: a change of the real plant that the controller's model does not
/// know. Every key has a default; only the keys of the selected `kind` act.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScenarioConfig {
    /// `none` (default) | `payload` | `tilted_plane`.
    #[serde(default)]
    pub kind: ScenarioKind,
    /// Payload: the instant the point mass is attached (s); a whole multiple of
    /// `controller.period_s` (the plant changes at a sample instant), default 3.1 s (the
    /// start of the ramp-down into vertex A that ends the first lap at 3.2 s).
    #[serde(default = "default_payload_time")]
    pub payload_time_s: f64,
    /// Payload: the point mass (kg) attached at the tool point. It is added to the inertia of
    /// the body carrying the tool frame (mass, first moment and rotational inertia about the
    /// body origin), so D(q), the Coriolis terms, g(q) and the contact's effective mass all
    /// change; it is attached moving with the tool (q̇ continuous, no impact). Default 0.5 kg.
    #[serde(default = "default_payload_mass")]
    pub payload_mass_kg: f64,
    /// Payload: a telemetry sample counts as recovered when the in-plane error is below this
    /// (m); `recovery_time_s` in summary.json is measured against it. Default 0.2 mm.
    #[serde(default = "default_recovery_threshold")]
    pub recovery_threshold_m: f64,
    /// Tilted plane: tilt angle of the real plane from the nominal `task` plane (deg), in
    /// (−90, 90). Default 5°.
    #[serde(default = "default_tilt_angle")]
    pub tilt_angle_deg: f64,
    /// Tilted plane: direction of the tilt axis in the world frame (any length); its
    /// component along the nominal normal is removed, so it must not be parallel to it. The
    /// axis passes through the start contact point (vertex A of the triangle), which stays on
    /// both planes. Default (1, −2, 0) = t1 of the paper's plane: the edge B–C, parallel to the
    /// axis, stays at a constant offset while the vertex heights differ by up to
    /// side·sin(60°)·sin(angle).
    #[serde(default = "default_tilt_axis")]
    pub tilt_axis: [f64; 3],
}

fn default_payload_time() -> f64 {
    3.1
}
fn default_payload_mass() -> f64 {
    0.5
}
fn default_recovery_threshold() -> f64 {
    2e-4
}
fn default_tilt_angle() -> f64 {
    5.0
}
fn default_tilt_axis() -> [f64; 3] {
    [1.0, -2.0, 0.0]
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        ScenarioConfig {
            kind: ScenarioKind::None,
            payload_time_s: default_payload_time(),
            payload_mass_kg: default_payload_mass(),
            recovery_threshold_m: default_recovery_threshold(),
            tilt_angle_deg: default_tilt_angle(),
            tilt_axis: default_tilt_axis(),
        }
    }
}

impl ScenarioConfig {
    /// Name as written in configs and summaries.
    pub fn name(&self) -> &'static str {
        match self.kind {
            ScenarioKind::None => "none",
            ScenarioKind::Payload => "payload",
            ScenarioKind::TiltedPlane => "tilted_plane",
        }
    }
}
