//! Exact inversion of the armature over one control period (spec §7.4; replaces eq. 8).
//!
//! Armature (eqs. 4–6): L di/dt + R i + K_e N q̇ = u, τ = N K_T i. With u held over the period T
//! (zero-order hold) and q̇(t0 + s) = q̇ + s q̈_est (the back-EMF predicted over the period), the
//! exact solution is
//! i(T) = a i + (1 − a)/R · [u − K_e N (q̇ + c_E T q̈_est)], a = e^(−RT/L), c_E = 1/(1−a) − L/(RT),
//! so the voltage that reaches the target current i* at the end of the period is
//! u = R(i* − a i)/(1 − a) + K_e N(q̇ + c_E T q̈_est).
//! The target is i* = (τ + T τ̇*)/(N K_T) with τ = N K_T i measured and the joint torque rate
//! τ̇* = J_cᵀ w + J̇_cᵀ F_ce that realises the motor-force rate Ḟ_ce = w (spec §7.2, §7.4).
//! This is exact for any T/(L/R): a 1 ms period over a 0.27 ms electrical time constant is fine.

use super::{ControlError, MAX_JOINTS};
use hfpc_model::MotorConfig;

/// Constants of one joint's motor and their ZOH factors for the period T.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointMotor {
    /// R (Ω).
    pub resistance_ohm: f64,
    /// L (H).
    pub inductance_h: f64,
    /// N K_T: joint torque (N·m) or force (N) per ampere.
    pub torque_per_amp: f64,
    /// K_e N: back-EMF per joint velocity (V per rad/s or per m/s).
    pub emf_per_joint_velocity: f64,
    /// a = e^(−RT/L).
    pub decay: f64,
    /// c_E = 1/(1 − a) − L/(RT).
    pub emf_factor: f64,
    /// Supply voltage (V) — informational: the plant saturates, the controller reports demands.
    pub supply_voltage_v: f64,
}

/// The motors of all controlled joints with their exact ZOH inversion for period T.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorInversion {
    dof: usize,
    period_s: f64,
    joints: [JointMotor; MAX_JOINTS],
}

/// 1/(1 − e^(−x)) − 1/x for x > 0, accurate also for small x (series 1/2 + x/12 − x³/720).
pub(crate) fn emf_factor(x: f64) -> f64 {
    if x < 1e-3 {
        0.5 + x / 12.0 - x * x * x / 720.0
    } else {
        1.0 / (-(-x).exp_m1()) - 1.0 / x
    }
}

impl MotorInversion {
    /// Per-joint constants from `motors` (joint order) for the control period `period_s`.
    pub fn new(motors: &[MotorConfig], period_s: f64) -> Result<MotorInversion, ControlError> {
        if motors.len() > MAX_JOINTS {
            return Err(ControlError::Length {
                what: "motors",
                expected: MAX_JOINTS,
                got: motors.len(),
            });
        }
        if !(period_s.is_finite() && period_s > 0.0) {
            return Err(ControlError::config(
                "controller.period_s",
                format!("must be finite and > 0, got {period_s}"),
            ));
        }
        let blank = JointMotor {
            resistance_ohm: 0.0,
            inductance_h: 0.0,
            torque_per_amp: 0.0,
            emf_per_joint_velocity: 0.0,
            decay: 0.0,
            emf_factor: 0.0,
            supply_voltage_v: 0.0,
        };
        let mut joints = [blank; MAX_JOINTS];
        for (j, m) in motors.iter().enumerate() {
            let key = |f: &str| format!("motors[{j}].{f}");
            for (f, v) in [
                ("inductance_h", m.inductance_h),
                ("resistance_ohm", m.resistance_ohm),
                ("torque_constant_nm_per_a", m.torque_constant_nm_per_a),
                ("back_emf_v_per_rad_s", m.back_emf_v_per_rad_s),
                ("gear_ratio", m.gear_ratio),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(ControlError::config(
                        key(f),
                        format!("must be finite and > 0, got {v}"),
                    ));
                }
            }
            let x = m.resistance_ohm * period_s / m.inductance_h;
            // 1 − a must be resolvable: T ≪ L/R would make u = R(i* − a i)/(1 − a) an
            // ill-conditioned difference of large numbers.
            if x < 1e-6 {
                return Err(ControlError::config(
                    "controller.period_s",
                    format!(
                        "{period_s} s is below 1e-6 of motor {j}'s electrical time constant L/R = {:.3e} s",
                        m.inductance_h / m.resistance_ohm
                    ),
                ));
            }
            joints[j] = JointMotor {
                resistance_ohm: m.resistance_ohm,
                inductance_h: m.inductance_h,
                torque_per_amp: m.gear_ratio * m.torque_constant_nm_per_a,
                emf_per_joint_velocity: m.back_emf_v_per_rad_s * m.gear_ratio,
                decay: (-x).exp(),
                emf_factor: emf_factor(x),
                supply_voltage_v: m.supply_voltage_v,
            };
        }
        Ok(MotorInversion {
            dof: motors.len(),
            period_s,
            joints,
        })
    }

    /// Number of motors.
    pub fn dof(&self) -> usize {
        self.dof
    }

    /// Control period T (s).
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Constants of joint `j`.
    pub fn joint(&self, j: usize) -> &JointMotor {
        &self.joints[j]
    }

    /// Joint torque τ_j = N_j K_T,j i_j (eq. 6).
    pub fn torque(&self, j: usize, current_a: f64) -> f64 {
        self.joints[j].torque_per_amp * current_a
    }

    /// Target current i*_j = (τ_j + T τ̇*_j)/(N_j K_T,j) (spec §7.4).
    pub fn target_current(&self, j: usize, torque: f64, torque_rate: f64) -> f64 {
        (torque + self.period_s * torque_rate) / self.joints[j].torque_per_amp
    }

    /// Voltage that drives joint j's current from `current_a` to `target_a` over exactly one
    /// period with the back-EMF of q̇(s) = q̇ + s q̈_est (spec §7.4). Not saturated: this is the
    /// demanded voltage; the plant (drive) saturates at its supply.
    pub fn voltage(&self, j: usize, target_a: f64, current_a: f64, qd: f64, qdd_est: f64) -> f64 {
        let m = &self.joints[j];
        m.resistance_ohm * (target_a - m.decay * current_a) / (1.0 - m.decay)
            + m.emf_per_joint_velocity * (qd + m.emf_factor * self.period_s * qdd_est)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A paper motor (Table 1) with gear ratio `n`.
    pub(crate) fn motor(n: f64) -> MotorConfig {
        MotorConfig {
            joint: "j".into(),
            inductance_h: 3.16e-3,
            resistance_ohm: 11.5,
            torque_constant_nm_per_a: 2.124,
            back_emf_v_per_rad_s: 2.0,
            gear_ratio: n,
            supply_voltage_v: 48.0,
            rotor_inertia_kg_m2: 0.0,
            viscous_friction: 0.0,
            coulomb_friction: 0.0,
            current_limit_a: 10.0,
        }
    }

    /// i(T) of L di/dt + R i + K_e N (q̇ + s q̈) = u from i(0), solved in closed form
    /// (independently of the inversion formula: variation of constants term by term).
    fn armature_exact(m: &MotorConfig, t: f64, i0: f64, u: f64, qd: f64, qdd: f64) -> f64 {
        let (l, r) = (m.inductance_h, m.resistance_ohm);
        let ke = m.back_emf_v_per_rad_s * m.gear_ratio;
        let s = l / r;
        let a = (-t / s).exp();
        // Particular solution for forcing (u − ke qd) − ke qdd s: i_p(s) = α + β s with
        // L β + R(α + β s) = u − ke qd − ke qdd s ⇒ β = −ke qdd / R, α = (u − ke qd − L β)/R.
        let beta = -ke * qdd / r;
        let alpha = (u - ke * qd - l * beta) / r;
        alpha + beta * t + (i0 - alpha) * a
    }

    /// The same ODE by RK4 with a fine step.
    fn armature_rk4(m: &MotorConfig, t: f64, i0: f64, u: f64, qd: f64, qdd: f64) -> f64 {
        let ke = m.back_emf_v_per_rad_s * m.gear_ratio;
        let f = |s: f64, i: f64| (u - m.resistance_ohm * i - ke * (qd + s * qdd)) / m.inductance_h;
        let steps = 20_000;
        let h = t / steps as f64;
        let mut i = i0;
        for k in 0..steps {
            let s = k as f64 * h;
            let k1 = f(s, i);
            let k2 = f(s + h / 2.0, i + h / 2.0 * k1);
            let k3 = f(s + h / 2.0, i + h / 2.0 * k2);
            let k4 = f(s + h, i + h * k3);
            i += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        }
        i
    }

    #[test]
    fn inversion_is_exact_over_one_period() {
        let motors = [motor(40.0), motor(10.0), motor(10.0)];
        for &t in &[1e-3, 1e-4, 5e-3] {
            let inv = MotorInversion::new(&motors, t).unwrap();
            for (j, m) in motors.iter().enumerate() {
                let (i0, target, qd, qdd) = (1.86 - j as f64, -0.4 + 0.7 * j as f64, 0.8, -25.0);
                let u = inv.voltage(j, target, i0, qd, qdd);
                let exact = armature_exact(m, t, i0, u, qd, qdd);
                let rk4 = armature_rk4(m, t, i0, u, qd, qdd);
                assert!(
                    (exact - target).abs() < 1e-12,
                    "T={t} j={j}: {exact} vs {target}"
                );
                assert!(
                    (rk4 - target).abs() < 1e-9,
                    "T={t} j={j}: {rk4} vs {target}"
                );
            }
        }
    }

    #[test]
    fn target_current_integrates_torque_rate() {
        let motors = [motor(40.0), motor(10.0), motor(10.0)];
        let inv = MotorInversion::new(&motors, 1e-3).unwrap();
        let tau = inv.torque(0, 1.5);
        assert!((tau - 1.5 * 40.0 * 2.124).abs() < 1e-12);
        let i = inv.target_current(0, tau, 1000.0);
        assert!((i - (tau + 1.0) / (40.0 * 2.124)).abs() < 1e-12);
    }

    #[test]
    fn emf_factor_series_and_closed_form_agree() {
        for &x in &[1e-4_f64, 9.9e-4, 1.01e-3, 3.64, 50.0] {
            let direct = 1.0 / (1.0 - (-x).exp()) - 1.0 / x;
            assert!((emf_factor(x) - direct).abs() < 1e-9, "{x}");
        }
    }

    #[test]
    fn bad_motor_constants_name_the_key() {
        let mut m = motor(10.0);
        m.resistance_ohm = f64::NAN;
        let e = MotorInversion::new(&[motor(40.0), m], 1e-3).unwrap_err();
        assert!(e.to_string().contains("motors[1].resistance_ohm"), "{e}");
    }
}
