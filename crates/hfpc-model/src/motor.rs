//! The DC motor and gear of one actuated joint (paper eqs. 4–6, spec §2): the parameters the
//! simulated plant integrates and the controller inverts.

use serde::{Deserialize, Serialize};

/// A DC motor with its gear (paper eqs. 4–6, spec §2).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MotorConfig {
    /// Joint this motor drives.
    pub joint: String,
    /// Armature inductance L (H).
    pub inductance_h: f64,
    /// Armature resistance R (Ω).
    pub resistance_ohm: f64,
    /// Torque constant K_T (N·m/A).
    pub torque_constant_nm_per_a: f64,
    /// Back-EMF constant K_e (V/(rad/s), motor side).
    pub back_emf_v_per_rad_s: f64,
    /// Gear ratio N (motor rad per joint rad, or per joint m for a prismatic joint).
    pub gear_ratio: f64,
    /// Supply voltage: commands saturate at ±supply (V).
    pub supply_voltage_v: f64,
    /// Rotor inertia on the motor side (kg·m²); reflected as N² J_m. Off (0) in the paper.
    #[serde(default)]
    pub rotor_inertia_kg_m2: f64,
    /// Viscous friction at the joint (N·m·s/rad or N·s/m). Off (0) in the paper.
    #[serde(default)]
    pub viscous_friction: f64,
    /// Coulomb friction at the joint (N·m or N). Off (0) in the paper.
    #[serde(default)]
    pub coulomb_friction: f64,
    /// Current protection limit (A): beyond it the drive faults.
    #[serde(default = "default_current_limit")]
    pub current_limit_a: f64,
}

fn default_current_limit() -> f64 {
    10.0
}
