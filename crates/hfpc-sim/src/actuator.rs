//! DC motors with gears, one per active joint (paper eqs. 4–6, spec §2).
//!
//! Armature: L di/dt + R i + K_e N q̇ = u (eqs. 4–5); joint torque (or force, prismatic)
//! τ = N K_T i (eq. 6). Supply: the applied voltage saturates at ±`supply_voltage_v`.
//! Optional (all off in the paper): rotor inertia J_m, reflected to the joint as N²J_m and added
//! to the diagonal of D(q); joint friction τ_f = b q̇ + F_c tanh(q̇/v_s) — viscous plus a smooth
//! Coulomb term (v_s = [`COULOMB_SMOOTHING_VELOCITY`] by default: tanh instead of sign keeps
//! the right-hand side Lipschitz so RK4 stays accurate through velocity reversals; |q̇| ≥ 3v_s
//! sees more than 99.5 % of F_c).

use super::PlantError;
use hfpc_model::MotorConfig;

/// Velocity scale v_s of the smooth Coulomb friction F_c tanh(q̇/v_s) (rad/s or m/s).
pub const COULOMB_SMOOTHING_VELOCITY: f64 = 1e-3;

/// Whether the power stage drives the armature.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DriveState {
    /// The (saturated) command voltage is applied; zero voltage short-circuits the armature
    /// (back-EMF braking).
    #[default]
    Enabled,
    /// Open circuit: the current is forced to zero and held there; the joint is unactuated.
    Disabled,
}

/// One DC motor with its gear (spec §2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motor {
    /// Armature inductance L (H).
    pub inductance_h: f64,
    /// Armature resistance R (Ω).
    pub resistance_ohm: f64,
    /// Torque constant K_T (N·m/A).
    pub torque_constant_nm_per_a: f64,
    /// Back-EMF constant K_e (V/(rad/s), motor side).
    pub back_emf_v_per_rad_s: f64,
    /// Gear ratio N (motor rad per joint rad or m).
    pub gear_ratio: f64,
    /// Supply voltage (V): the applied voltage is clamped to ±supply.
    pub supply_voltage_v: f64,
    /// Rotor inertia J_m (kg·m², motor side).
    pub rotor_inertia_kg_m2: f64,
    /// Viscous joint friction b (N·m·s/rad or N·s/m).
    pub viscous_friction: f64,
    /// Coulomb joint friction F_c (N·m or N).
    pub coulomb_friction: f64,
    /// Velocity scale v_s of the smooth Coulomb term (rad/s or m/s).
    pub coulomb_smoothing_velocity: f64,
    /// Current protection limit (A): beyond it the drive faults (is disabled).
    pub current_limit_a: f64,
}

impl Motor {
    /// Motor of a config entry; `index` is used to name refused keys (`motors[i].…`).
    pub fn from_config(index: usize, m: &MotorConfig) -> Result<Motor, PlantError> {
        let key = |f: &str| format!("motors[{index}].{f}");
        let positive = |f: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(PlantError::config(
                    key(f),
                    format!("must be finite and > 0, got {v}"),
                ))
            }
        };
        let non_negative = |f: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(v)
            } else {
                Err(PlantError::config(
                    key(f),
                    format!("must be finite and >= 0, got {v}"),
                ))
            }
        };
        Ok(Motor {
            inductance_h: positive("inductance_h", m.inductance_h)?,
            resistance_ohm: positive("resistance_ohm", m.resistance_ohm)?,
            torque_constant_nm_per_a: positive(
                "torque_constant_nm_per_a",
                m.torque_constant_nm_per_a,
            )?,
            back_emf_v_per_rad_s: positive("back_emf_v_per_rad_s", m.back_emf_v_per_rad_s)?,
            gear_ratio: positive("gear_ratio", m.gear_ratio)?,
            supply_voltage_v: positive("supply_voltage_v", m.supply_voltage_v)?,
            rotor_inertia_kg_m2: non_negative("rotor_inertia_kg_m2", m.rotor_inertia_kg_m2)?,
            viscous_friction: non_negative("viscous_friction", m.viscous_friction)?,
            coulomb_friction: non_negative("coulomb_friction", m.coulomb_friction)?,
            coulomb_smoothing_velocity: COULOMB_SMOOTHING_VELOCITY,
            current_limit_a: positive("current_limit_a", m.current_limit_a)?,
        })
    }

    /// Joint torque (force) τ = N K_T i (eq. 6).
    #[inline]
    pub fn joint_torque(&self, current_a: f64) -> f64 {
        self.gear_ratio * self.torque_constant_nm_per_a * current_a
    }

    /// Current that produces joint torque τ: i = τ/(N K_T) (eq. 6 inverted).
    #[inline]
    pub fn current_for_torque(&self, torque: f64) -> f64 {
        torque / (self.gear_ratio * self.torque_constant_nm_per_a)
    }

    /// Back-EMF K_e N q̇ (V) (eqs. 4–5).
    #[inline]
    pub fn back_emf_v(&self, qd: f64) -> f64 {
        self.back_emf_v_per_rad_s * self.gear_ratio * qd
    }

    /// di/dt = (u − R i − K_e N q̇)/L (eq. 4) for an enabled drive; 0 for a disabled one.
    #[inline]
    pub fn current_rate(&self, drive: DriveState, voltage_v: f64, current_a: f64, qd: f64) -> f64 {
        match drive {
            DriveState::Enabled => {
                (voltage_v - self.resistance_ohm * current_a - self.back_emf_v(qd))
                    / self.inductance_h
            }
            DriveState::Disabled => 0.0,
        }
    }

    /// Voltage that holds current `i` at joint velocity `qd` in steady state: R i + K_e N q̇.
    #[inline]
    pub fn steady_state_voltage(&self, current_a: f64, qd: f64) -> f64 {
        self.resistance_ohm * current_a + self.back_emf_v(qd)
    }

    /// Clamp a (finite) command to the supply; `true` when it was clamped.
    #[inline]
    pub fn saturate(&self, voltage_v: f64) -> (f64, bool) {
        let s = self.supply_voltage_v;
        if voltage_v > s {
            (s, true)
        } else if voltage_v < -s {
            (-s, true)
        } else {
            (voltage_v, false)
        }
    }

    /// Rotor inertia reflected to the joint, N²J_m (added to the diagonal of D).
    #[inline]
    pub fn reflected_inertia(&self) -> f64 {
        self.gear_ratio * self.gear_ratio * self.rotor_inertia_kg_m2
    }

    /// Friction torque opposing the motion, b q̇ + F_c tanh(q̇/v_s).
    #[inline]
    pub fn friction_torque(&self, qd: f64) -> f64 {
        let mut t = self.viscous_friction * qd;
        if self.coulomb_friction > 0.0 {
            t += self.coulomb_friction * (qd / self.coulomb_smoothing_velocity).tanh();
        }
        t
    }

    /// Electrical time constant L/R (s).
    pub fn electrical_time_constant_s(&self) -> f64 {
        self.inductance_h / self.resistance_ohm
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_motor() -> MotorConfig {
        MotorConfig {
            joint: "joint2".into(),
            inductance_h: 3.16e-3,
            resistance_ohm: 11.5,
            torque_constant_nm_per_a: 2.124,
            back_emf_v_per_rad_s: 2.0,
            gear_ratio: 10.0,
            supply_voltage_v: 48.0,
            rotor_inertia_kg_m2: 0.0,
            viscous_friction: 0.0,
            coulomb_friction: 0.0,
            current_limit_a: 10.0,
        }
    }

    #[test]
    fn armature_equations() {
        let m = Motor::from_config(1, &paper_motor()).unwrap();
        assert!((m.joint_torque(1.0) - 21.24).abs() < 1e-12);
        assert!((m.current_for_torque(21.24) - 1.0).abs() < 1e-12);
        // u = 10 V, i = 0.5 A, q̇ = 0.1 rad/s: L di/dt = 10 − 5.75 − 2.
        let di = m.current_rate(DriveState::Enabled, 10.0, 0.5, 0.1);
        assert!((di * 3.16e-3 - 2.25).abs() < 1e-12);
        assert_eq!(m.current_rate(DriveState::Disabled, 10.0, 0.5, 0.1), 0.0);
        assert_eq!(m.saturate(50.0), (48.0, true));
        assert_eq!(m.saturate(-60.0), (-48.0, true));
        assert_eq!(m.saturate(47.0), (47.0, false));
        assert!((m.electrical_time_constant_s() - 2.7478e-4).abs() < 1e-7);
    }

    #[test]
    fn friction_and_rotor_inertia() {
        let mut c = paper_motor();
        c.rotor_inertia_kg_m2 = 1e-5;
        c.viscous_friction = 0.2;
        c.coulomb_friction = 0.5;
        let m = Motor::from_config(1, &c).unwrap();
        assert!((m.reflected_inertia() - 1e-3).abs() < 1e-15);
        assert_eq!(m.friction_torque(0.0), 0.0);
        assert!((m.friction_torque(1.0) - 0.7).abs() < 1e-12);
        assert!((m.friction_torque(-1.0) + 0.7).abs() < 1e-12);
        assert!(m.friction_torque(1e-4) > 0.0 && m.friction_torque(1e-4) < 0.06);
    }

    #[test]
    fn bad_values_name_the_key() {
        let mut c = paper_motor();
        c.resistance_ohm = f64::NAN;
        let e = Motor::from_config(2, &c).unwrap_err();
        assert!(e.to_string().contains("motors[2].resistance_ohm"), "{e}");
    }
}
