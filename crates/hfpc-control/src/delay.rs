//! Compensation of a fixed actuation delay d (spec §7.4: "Any fixed transport delay of the real
//! system must be compensated the same way").
//!
//! Timing contract (docs/bus.md, "Timing contract"): the drive latches the command u_k that
//! answers the sample taken at t_k at the fixed instant t_k + d and holds it until the next
//! latch, t_{k+1} + d. Over [t_k, t_k + d) the motor still sees u_{k−1}, which the controller
//! knows: its own previous demand ū_{k−1}, saturated at the supply as the drive saturates it.
//!
//! Per joint, with a(h) = e^(−Rh/L) and c_E(h) = 1/(1 − a(h)) − L/(Rh) (the ZOH factors of
//! spec §7.4 for an interval h) and the back-EMF predicted along q̇(t_k + s) = q̇_k + s q̈_est:
//!
//! 1. **Predict** the current and velocity at the latch instant (exact armature solution over
//!    [t_k, t_k + d) with ū_{k−1} held):
//!    î_d = a(d) i_k + (1 − a(d))/R · [ū_{k−1} − K_e N (q̇_k + c_E(d) d q̈_est)],
//!    q̇_d = q̇_k + d q̈_est.
//! 2. **Invert** over the interval u_k acts on, [t_k + d, t_{k+1} + d) (length T), from î_d:
//!    u_k = R (i*_k − a(T) î_d)/(1 − a(T)) + K_e N (q̇_d + c_E(T) T q̈_est).
//! 3. **Target** ([`DelayTarget::LatchAnchored`], the default): i*_k = î_d + T τ̇*/(N K_T).
//!    The no-delay law i* = i_k + T τ̇*/(N K_T) integrates the desired motor-force rate
//!    exactly between the instants where the command changes (there the current is i_k); with
//!    the delay those instants are the latches, where the current is î_d. So the currents at
//!    the latch instants obey i(t_{k+1} + d) = i(t_k + d) + T τ̇*_k/(N K_T), the no-delay
//!    sequence shifted by d. The alternative "continue the ramp through the measured current",
//!    i*_k = (τ_k + (T + d) τ̇*)/(N K_T) ([`DelayTarget::MeasuredRamp`]), is exact only when
//!    the current itself moves along a linear ramp; under a held voltage it settles within
//!    L/R ≈ 0.27 ms, the measured i_k is then already close to the previous target, and every
//!    period adds (T + d) τ̇* instead of T τ̇* (a rate gain of (T + d)/T). Measured on the
//!    paper's experiment (2.3 s, rigid, d = 0.5 ms): MeasuredRamp is unstable (70 mm), the
//!    latch-anchored target tracks as without delay (0.57 mm max vs 0.58 mm at d = 0).
//!    MeasuredRamp is kept only to reproduce that comparison.
//!
//! Validity: with the latch-anchored target the paper's experiment tracks as without delay for
//! d up to 0.8 T (tests/actuation_delay.rs). At d = T the position still tracks (0.53 mm) but
//! the force loop does not: its gain (1 + k_F)T/τ_F = 1 is deadbeat, and a full period of
//! delay between the latch and the measured λ makes it marginally stable (force RMS 12.8 N
//! after transients). Predicting λ at the latch as well would be needed there.
//!
//! With d = 0 the controller does not use this module at all (bit-identical to spec §7.4).

use super::motor_inversion::{emf_factor, MotorInversion};
use super::{ControlError, MAX_JOINTS};

/// Which current the inversion aims at for the end of [t_k + d, t_{k+1} + d) (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DelayTarget {
    /// i* = î_d + T τ̇*/(N K_T): the no-delay law, anchored at the predicted latch current.
    #[default]
    LatchAnchored,
    /// i* = (τ_k + (T + d) τ̇*)/(N K_T): the ramp through the measured current.
    MeasuredRamp,
}

/// Predictor + inversion for a fixed actuation delay d, with the held command ū_{k−1}.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DelayCompensation {
    delay_s: f64,
    target: DelayTarget,
    /// a(d) per joint.
    decay_d: [f64; MAX_JOINTS],
    /// c_E(d) per joint.
    emf_factor_d: [f64; MAX_JOINTS],
    /// ±supply per joint (V): the drive saturates there.
    supply_v: [f64; MAX_JOINTS],
    /// ū_{k−1}: the command the drive holds until the next latch (saturated), V.
    held_v: [f64; MAX_JOINTS],
    /// False until the first step: then ū_{−1} is the holding voltage of the first sample.
    started: bool,
}

impl DelayCompensation {
    /// Compensation of `delay_s` (0 < d ≤ T, `plant.actuation_delay_s` resolved for the mode)
    /// for the motors of `motors`. Before the first latch the drive holds the steady voltage
    /// of the start state (docs/bus.md), which [`DelayCompensation::start`] takes from the
    /// first measurement.
    pub fn new(
        motors: &MotorInversion,
        delay_s: f64,
        target: DelayTarget,
    ) -> Result<DelayCompensation, ControlError> {
        let period_s = motors.period_s();
        if !(delay_s.is_finite() && delay_s > 0.0 && delay_s <= period_s * (1.0 + 1e-9)) {
            return Err(ControlError::config(
                "plant.actuation_delay_s",
                format!("the compensation needs 0 < d <= controller.period_s = {period_s} s, got {delay_s}"),
            ));
        }
        let mut c = DelayCompensation {
            delay_s,
            target,
            decay_d: [0.0; MAX_JOINTS],
            emf_factor_d: [0.0; MAX_JOINTS],
            supply_v: [0.0; MAX_JOINTS],
            held_v: [0.0; MAX_JOINTS],
            started: false,
        };
        for j in 0..motors.dof() {
            let m = motors.joint(j);
            let x = m.resistance_ohm * delay_s / m.inductance_h;
            c.decay_d[j] = (-x).exp();
            c.emf_factor_d[j] = emf_factor(x);
            c.supply_v[j] = m.supply_voltage_v;
        }
        Ok(c)
    }

    /// The delay d (s).
    pub fn delay_s(&self) -> f64 {
        self.delay_s
    }

    /// The target rule.
    pub fn target(&self) -> DelayTarget {
        self.target
    }

    /// ū_{k−1}: the (saturated) command the drive holds until the next latch (V).
    pub fn held_v(&self) -> &[f64; MAX_JOINTS] {
        &self.held_v
    }

    /// Before the first step: ū_{−1} = R i + K_e N q̇ of the first measurement (saturated), the
    /// voltage that holds the start state until the first latch — what the plant holds then
    /// (`experiment::nodes::holding_voltages`). No-op once a demand was recorded.
    pub fn start(&mut self, motors: &MotorInversion, current_a: &[f64], qd: &[f64]) {
        if self.started {
            return;
        }
        for (j, (i, w)) in current_a.iter().zip(qd).enumerate().take(motors.dof()) {
            let m = motors.joint(j);
            let s = self.supply_v[j];
            let u = m.resistance_ohm * i + m.emf_per_joint_velocity * w;
            self.held_v[j] = if u.is_finite() { u.clamp(-s, s) } else { 0.0 };
        }
        self.started = true;
    }

    /// Record the demand u_k just sent (saturated at ±supply as the drive will): it is
    /// ū_{k−1} of the next step. A NaN/inf entry is held as 0 V (the caller sends zero).
    pub fn hold(&mut self, demanded_v: &[f64]) {
        self.started = true;
        let ok = demanded_v.iter().all(|u| u.is_finite());
        for (j, held) in self.held_v.iter_mut().enumerate() {
            let u = demanded_v.get(j).copied().filter(|_| ok).unwrap_or(0.0);
            let s = self.supply_v[j];
            *held = u.clamp(-s, s);
        }
    }

    /// Step 1: predicted current î_d and velocity q̇_d of joint j at the latch instant t_k + d.
    pub fn predict(
        &self,
        motors: &MotorInversion,
        j: usize,
        current_a: f64,
        qd: f64,
        qdd_est: f64,
    ) -> (f64, f64) {
        let m = motors.joint(j);
        let a = self.decay_d[j];
        let d = self.delay_s;
        let emf = m.emf_per_joint_velocity * (qd + self.emf_factor_d[j] * d * qdd_est);
        let i_d = a * current_a + (1.0 - a) / m.resistance_ohm * (self.held_v[j] - emf);
        (i_d, qd + d * qdd_est)
    }

    /// Step 3: target current i*_k of joint j for t_{k+1} + d, from the measured torque τ_k,
    /// the predicted latch current î_d and the torque rate τ̇*.
    pub fn target_current(
        &self,
        motors: &MotorInversion,
        j: usize,
        torque: f64,
        predicted_a: f64,
        torque_rate: f64,
    ) -> f64 {
        let t = motors.period_s();
        let k = motors.joint(j).torque_per_amp;
        match self.target {
            DelayTarget::LatchAnchored => predicted_a + t * torque_rate / k,
            DelayTarget::MeasuredRamp => (torque + (t + self.delay_s) * torque_rate) / k,
        }
    }

    /// Steps 1–3 for joint j: the demanded voltage u_k over [t_k + d, t_{k+1} + d) and the
    /// target current (A).
    pub fn voltage(
        &self,
        motors: &MotorInversion,
        j: usize,
        current_a: f64,
        qd: f64,
        qdd_est: f64,
        torque_rate: f64,
    ) -> (f64, f64) {
        let (i_d, qd_d) = self.predict(motors, j, current_a, qd, qdd_est);
        let torque = motors.torque(j, current_a);
        let target = self.target_current(motors, j, torque, i_d, torque_rate);
        (motors.voltage(j, target, i_d, qd_d, qdd_est), target)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motor_inversion::tests::motor;
    use hfpc_model::MotorConfig;

    /// RK4 of L di/dt + R i + K_e N (q̇ + s q̈) = u(s) with u = u0 for s < d, u1 after (fine
    /// steps on a grid through d; independent of the closed forms under test).
    #[allow(clippy::too_many_arguments)]
    fn armature_rk4(
        m: &MotorConfig,
        t_end: f64,
        d: f64,
        i0: f64,
        u0: f64,
        u1: f64,
        qd: f64,
        qdd: f64,
    ) -> f64 {
        let ke = m.back_emf_v_per_rad_s * m.gear_ratio;
        let mut i = i0;
        for (from, to, u) in [(0.0, d.min(t_end), u0), (d.min(t_end), t_end, u1)] {
            let steps = 20_000;
            let h = (to - from) / steps as f64;
            let f =
                |s: f64, i: f64| (u - m.resistance_ohm * i - ke * (qd + s * qdd)) / m.inductance_h;
            for k in 0..steps {
                let s = from + k as f64 * h;
                let k1 = f(s, i);
                let k2 = f(s + h / 2.0, i + h / 2.0 * k1);
                let k3 = f(s + h / 2.0, i + h / 2.0 * k2);
                let k4 = f(s + h, i + h * k3);
                i += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            }
        }
        i
    }

    #[test]
    fn first_held_voltage_holds_the_first_measurement() {
        let cfg = [motor(40.0), motor(10.0)];
        let inv = MotorInversion::new(&cfg, 1e-3).unwrap();
        let mut c = DelayCompensation::new(&inv, 5e-4, DelayTarget::default()).unwrap();
        c.start(&inv, &[1.8, 5.0], &[0.0, 0.1]);
        assert!((c.held_v()[0] - 11.5 * 1.8).abs() < 1e-12);
        assert_eq!(c.held_v()[1], 48.0); // 57.5 V + 2 V saturates
                                         // Steady state: the predicted current is the measured one.
        let (i_d, _) = c.predict(&inv, 0, 1.8, 0.0, 0.0);
        assert!((i_d - 1.8).abs() < 1e-12);
        c.hold(&[3.0, 4.0]);
        c.start(&inv, &[0.0, 0.0], &[0.0, 0.0]);
        assert_eq!(&c.held_v()[..2], &[3.0, 4.0]);
    }

    #[test]
    fn latch_anchored_reaches_the_target_at_the_next_latch() {
        let cfg = [motor(40.0), motor(10.0), motor(10.0)];
        let t = 1e-3;
        let inv = MotorInversion::new(&cfg, t).unwrap();
        for &d in &[1e-4, 5e-4, 1e-3] {
            let mut c = DelayCompensation::new(&inv, d, DelayTarget::LatchAnchored).unwrap();
            c.hold(&[12.0, -70.0, 3.0]); // joint 1 saturates at −48 V
            assert_eq!(c.held_v()[1], -48.0);
            for (j, m) in cfg.iter().enumerate() {
                let (i0, qd, qdd, rate) = (0.9 - 0.4 * j as f64, 0.3, -20.0, 150.0);
                let (u, target) = c.voltage(&inv, j, i0, qd, qdd, rate);
                // The current at the latch is the prediction, at the next latch the target.
                let (i_d, _) = c.predict(&inv, j, i0, qd, qdd);
                let held = c.held_v()[j];
                let at_latch = armature_rk4(m, d, d, i0, held, u, qd, qdd);
                let at_next = armature_rk4(m, t + d, d, i0, held, u, qd, qdd);
                assert!((at_latch - i_d).abs() < 1e-9, "d={d} j={j}");
                assert!(
                    (at_next - target).abs() < 1e-9,
                    "d={d} j={j}: {at_next} vs {target}"
                );
                let k = inv.joint(j).torque_per_amp;
                assert!((target - (i_d + t * rate / k)).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn measured_ramp_target_continues_the_ramp_through_the_measurement() {
        let cfg = [motor(40.0), motor(10.0), motor(10.0)];
        let inv = MotorInversion::new(&cfg, 1e-3).unwrap();
        let c = DelayCompensation::new(&inv, 5e-4, DelayTarget::MeasuredRamp).unwrap();
        let (_, target) = c.voltage(&inv, 0, 1.5, 0.0, 0.0, 100.0);
        let k = inv.joint(0).torque_per_amp;
        assert!((target - (1.5 * k + 1.5e-3 * 100.0) / k).abs() < 1e-12);
    }

    #[test]
    fn delay_out_of_range_names_the_key() {
        let inv = MotorInversion::new(&[motor(40.0)], 1e-3).unwrap();
        for d in [0.0, -1e-4, 2e-3, f64::NAN] {
            let e = DelayCompensation::new(&inv, d, DelayTarget::default()).unwrap_err();
            assert!(e.to_string().contains("plant.actuation_delay_s"), "{e}");
        }
    }

    #[test]
    fn non_finite_demand_is_held_as_zero() {
        let inv = MotorInversion::new(&[motor(40.0), motor(10.0)], 1e-3).unwrap();
        let mut c = DelayCompensation::new(&inv, 5e-4, DelayTarget::default()).unwrap();
        c.hold(&[1.0, f64::NAN]);
        assert_eq!(&c.held_v()[..2], &[0.0, 0.0]);
    }
}
