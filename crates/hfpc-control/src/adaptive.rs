//! The paper's adaptive hybrid force-position control step (spec §7), for the adaptive law and
//! the known/fixed baselines (spec §8a–b: the same step with a constant parameter slice).
//!
//! [`AdaptiveController::step`] is a pure function of (measurement, reference sample, π̂, gains)
//! → (demanded voltages, [`AdaptationSignals`]): it keeps no state between periods (its buffers
//! are scratch space, preallocated in the constructor; nothing is allocated per step).
//!
//! One step (spec §7.1–7.5), with every model term from π̂:
//! 1. compliance-frame model at the measured (q, q̇): Ĥ_c, n̂_c, J_c, J̇_c q̇ (eq. 14), with D̂,
//!    the Christoffel Ĉ and ĝ from one call that also gives D̂̇ = Ĉ + Ĉᵀ along q̇ and, with
//!    J̇_c, ∂n̂_c/∂ẋ_p ([`ComplianceModel::evaluate`]);
//!    F_ce = J_c⁻ᵀ N K_T i = (F1, F2) from the measured currents;
//! 2. position backstepping (eqs. 20–23, 31–32): e1, e2, ξ1, ξ2, a_r, α2 = Ĥ11 a_r + n̂1,
//!    ξ3 = Ĥ11⁻¹(F1 − α2), ẍ_p,est = a_r + ξ3, q̈_est = J_c⁻¹([ẍ_p,est; 0] − J̇_c q̇);
//! 3. derivatives along the estimated flow (t, q, q̇, q̈_est) at frozen π̂, analytically:
//!    Ḣ_c and ṅ_c from J̇_c, D̂̇ and one tangent pass of the model along (q̇, q̈_est)
//!    ([`ComplianceModel::rates_along_flow`]: ĥ̇ and d/dt(J̇_c q̇), as Pinocchio's derivative
//!    algorithms compute them); ȧ_r analytically (it is affine in the reference and the
//!    errors: ȧ_r = x⃛_pd − K1ė2 − K2(ė2 + K1e2) − e2 with ė2 = ẍ_p,est − ẍ_pd), so the
//!    reference is needed only at t, through its jerk. Then
//!    α̇2 = Ḣ11 a_r + Ĥ11 ȧ_r + ṅ1 and w1 = α̇2 + Ḣ11ξ3 + Ĥ11(−K3ξ3 − ξ2);
//! 4. force law (eqs. 24–28, spec §7.3): F2* = Ĥ21ẍ_p,est + n̂2 − f_d,
//!    dF2*/dt = Ḣ21(a_r + ξ3) + Ĥ21ȧ_r + ṅ2 (ξ3 and f_d held fixed, everything else moves along
//!    the flow), F2c = F2* + k_F(λ − f_d), w2 = (F2c − F2)/τ_F + dF2*/dt;
//! 5. motor inversion (spec §7.4): τ̇* = J_cᵀw + J̇_cᵀF_ce, i* = (τ + Tτ̇*)/(N K_T),
//!    u = R(i* − a i)/(1 − a) + K_e N(q̇ + c_E T q̈_est); with a fixed actuation delay d > 0
//!    (`plant.actuation_delay_s`) the same inversion starts from the current and velocity
//!    predicted at the latch instant t_k + d under the held command ([`DelayCompensation`],
//!    the only state the controller then keeps between periods);
//! 6. adaptation signals (spec §7.5): Y_c = J_c⁻ᵀY_b(q, q̇, q̈_est), W2 = Y_c\[0:2\], W4 = Y_c\[2\],
//!    W3 = −(∂α2/∂ẋ_p)Ĥ11⁻¹W2 with the full partial ∂α2/∂ẋ_p = −(K1 + K2)Ĥ11 + ∂n̂1/∂ẋ_p,
//!    ∂n̂1/∂ẋ_p e_k the partial of n̂1 in q̇ along J_c⁻¹e_k (computed in step 1 with ĥ,
//!    [`ComplianceState::dnc_dxd_p`]).

use super::backstepping::{in_plane_force_rate, stack_xi, BacksteppingGains, PositionErrors};
use super::compliance_model::{ComplianceModel, ComplianceState};
use super::delay::{DelayCompensation, DelayTarget};
use super::force_law::ForceLaw;
use super::motor_inversion::MotorInversion;
use super::normal_estimate::NormalEstimator;
use super::{
    check_finite, AdaptationSignals, ControlError, Measurement, CONTROLLED_JOINTS, MAX_JOINTS,
};
use crate::params::{ControllerConfig, NormalEstimateConfig};
use hfpc_dynamics::ArmDynamics;
use hfpc_model::MotorConfig;
use hfpc_task::{ComplianceFrame, ReferenceSample};
use nalgebra::{DMatrix, Matrix2, RowVector2, Vector2, Vector3};

/// Internals of one step, for telemetry and tests (all in the compliance frame unless noted).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct ControlDiagnostics {
    /// Measured in-plane position x_p (m).
    pub in_plane_m: [f64; 2],
    /// e1 = x_p − x_pd (m).
    pub in_plane_error_m: [f64; 2],
    /// Normal coordinate x_c\[2\] = n·(p − C0) (m), 0 on the plane.
    pub normal_distance_m: f64,
    /// ξ = (ξ1, ξ2, ξ3).
    pub xi: [f64; 6],
    /// ẍ_p,est (m/s²).
    pub xdd_p_est_mps2: [f64; 2],
    /// q̈_est (joint units/s²).
    pub qdd_est: [f64; MAX_JOINTS],
    /// Target currents i* (hybrid: i_ref) (A).
    pub target_current_a: [f64; MAX_JOINTS],
    /// Measured motor force F_ce = J_c⁻ᵀ N K_T i (N).
    pub motor_force_n: [f64; 3],
    /// Desired motor-force rate w = (w1, w2) (N/s); zero for the hybrid baseline.
    pub motor_force_rate_n_per_s: [f64; 3],
    /// F2* (N).
    pub f2_star_n: f64,
    /// dF2*/dt (N/s).
    pub f2_star_rate_n_per_s: f64,
    /// F2c (hybrid: the commanded F2) (N).
    pub f2_command_n: f64,
}

/// Output of one control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Number of joints in `voltages_v`.
    pub dof: usize,
    /// Demanded armature voltages (V), before the supply saturation the plant/drive applies.
    pub voltages_v: [f64; MAX_JOINTS],
    /// Signals for the estimator (spec §7.5); `num_params = 0` for the hybrid baseline.
    pub signals: AdaptationSignals,
    /// Internals.
    pub diagnostics: ControlDiagnostics,
}

impl Default for ControlOutput {
    /// Zero voltages and signals: the buffer [`AdaptiveController::step_into`] fills.
    fn default() -> Self {
        ControlOutput {
            dof: 0,
            voltages_v: [0.0; MAX_JOINTS],
            signals: AdaptationSignals::default(),
            diagnostics: ControlDiagnostics::default(),
        }
    }
}

impl ControlOutput {
    /// The demanded voltages of the controlled joints (V).
    pub fn voltages(&self) -> &[f64] {
        &self.voltages_v[..self.dof]
    }
}

/// Refuse NaN/inf in a reference sample.
pub(crate) fn check_reference(r: &ReferenceSample) -> Result<(), ControlError> {
    check_finite("reference position_m", r.position_m.as_slice())?;
    check_finite("reference velocity_mps", r.velocity_mps.as_slice())?;
    check_finite(
        "reference acceleration_mps2",
        r.acceleration_mps2.as_slice(),
    )?;
    check_finite("reference jerk_mps3", r.jerk_mps3.as_slice())
}

/// The paper's controller (spec §7) for a 3-joint arm.
#[derive(Debug)]
pub struct AdaptiveController {
    model: ComplianceModel,
    gains: BacksteppingGains,
    force: ForceLaw,
    motors: MotorInversion,
    period_s: f64,
    /// Actuation-delay compensation (d > 0 only; None = spec §7.4 as written).
    delay: Option<DelayCompensation>,
    /// Online contact-normal estimate feeding the frame (None = the nominal plane, spec §4).
    normal: Option<NormalEstimator>,
    // Scratch (preallocated).
    center: ComplianceState,
    yc: DMatrix<f64>,
}

impl AdaptiveController {
    /// Controller for `model` (exactly 3 active joints) on the plane of `frame`, with the gains,
    /// period of `controller`, one motor per joint (joint order) and the
    /// desired normal force f_d (N).
    pub fn new(
        model: Box<dyn ArmDynamics + Send>,
        frame: ComplianceFrame,
        controller: &ControllerConfig,
        motors: &[MotorConfig],
        desired_force_n: f64,
    ) -> Result<AdaptiveController, ControlError> {
        let model = ComplianceModel::new(model, frame)?;
        if motors.len() != CONTROLLED_JOINTS {
            return Err(ControlError::config(
                "motors",
                format!(
                    "one motor per active joint is required: {CONTROLLED_JOINTS} joints, {} motors",
                    motors.len()
                ),
            ));
        }
        let gains = BacksteppingGains::from_config(controller)?;
        let force = ForceLaw::new(controller, desired_force_n)?;
        let motors = MotorInversion::new(motors, controller.period_s)?;
        let p = model.num_params();
        Ok(AdaptiveController {
            model,
            gains,
            force,
            motors,
            period_s: controller.period_s,
            delay: None,
            normal: None,
            center: ComplianceState::default(),
            yc: DMatrix::zeros(3, p),
        })
    }

    /// Compensate a fixed actuation delay `delay_s` (0 < d <= T; 0 = none, spec §7.4 as
    /// written) with the target rule `target` (see [`crate::delay`]). Before the
    /// first latch the drive is taken to hold the steady voltage of the first measurement.
    pub fn with_actuation_delay(
        mut self,
        delay_s: f64,
        target: DelayTarget,
    ) -> Result<AdaptiveController, ControlError> {
        self.delay = if delay_s == 0.0 {
            None
        } else {
            Some(DelayCompensation::new(&self.motors, delay_s, target)?)
        };
        Ok(self)
    }

    /// Estimate the contact normal online ([`crate::normal_estimate`]) and use it as the
    /// frame's third row from the next period on (`cfg.enabled = false`: the nominal plane).
    /// The estimate is the only other state the controller then keeps between periods.
    pub fn with_normal_estimate(
        mut self,
        cfg: &NormalEstimateConfig,
    ) -> Result<AdaptiveController, ControlError> {
        self.normal = if cfg.enabled {
            Some(NormalEstimator::new(
                cfg,
                self.model.frame().normal(),
                self.period_s,
            )?)
        } else {
            None
        };
        Ok(self)
    }

    /// The contact-normal estimate, when enabled.
    pub fn normal_estimate(&self) -> Option<&NormalEstimator> {
        self.normal.as_ref()
    }

    /// The actuation-delay compensation, when d > 0.
    pub fn delay_compensation(&self) -> Option<&DelayCompensation> {
        self.delay.as_ref()
    }

    /// Number of base parameters p expected in `params`.
    pub fn num_params(&self) -> usize {
        self.model.num_params()
    }

    /// The model's true base parameters π (known-parameter baseline, prior π ∘ scale).
    pub fn true_params(&self) -> &[f64] {
        self.model.true_params()
    }

    /// Control period T (s).
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// The motor constants and ZOH factors.
    pub fn motors(&self) -> &MotorInversion {
        &self.motors
    }

    /// The compliance frame.
    pub fn frame(&self) -> &ComplianceFrame {
        self.model.frame()
    }

    /// The estimated compliance-frame model (for inspection and tests).
    pub fn compliance_model(&mut self) -> &mut ComplianceModel {
        &mut self.model
    }

    /// One control period: demanded voltages from π̂ = `params` and the adaptation signals.
    /// Any NaN/inf input, wrong length, singular J_c or non-positive-definite Ĥ11 returns an
    /// error — the caller then applies zero voltage. Never panics, never allocates.
    /// With an actuation delay the demand (or 0 V after an error) is recorded as the command
    /// the drive holds over the first d of the next period.
    pub fn step(
        &mut self,
        m: &Measurement,
        r: &ReferenceSample,
        params: &[f64],
    ) -> Result<ControlOutput, ControlError> {
        let mut out = ControlOutput::default();
        self.step_into(m, r, params, &mut out).map(|()| out)
    }

    /// [`Self::step`] into a buffer the caller keeps: the ~2.6 kB of adaptation signals are
    /// written in place instead of zeroed and moved out every period. Every field the step
    /// defines is written (the signals' first `num_params` columns; the columns past them
    /// keep what `out` held). After an error `out` holds a partial step and is not to be used.
    pub fn step_into(
        &mut self,
        m: &Measurement,
        r: &ReferenceSample,
        params: &[f64],
        out: &mut ControlOutput,
    ) -> Result<(), ControlError> {
        if let Some(c) = &mut self.delay {
            let n = m.dof.min(MAX_JOINTS);
            c.start(&self.motors, &m.current_a[..n], &m.qd[..n]);
        }
        let result = self.compute(m, r, params, out);
        if let (Some(est), Ok(_)) = (&mut self.normal, &result) {
            // The measured tool velocity of this period (J_v q̇, kinematics only) and λ: n̂ for
            // the next period's frame.
            if est.update(&self.center.tool_velocity_mps, m.normal_force_n) {
                self.model.set_normal(&est.normal());
            }
        }
        if let Some(c) = &mut self.delay {
            match &result {
                Ok(()) => c.hold(out.voltages()),
                Err(_) => c.hold(&[0.0; MAX_JOINTS]),
            }
        }
        result
    }

    /// Voltage of joint j (spec §7.4, or across the actuation delay) and its target current.
    fn joint_voltage(
        &self,
        j: usize,
        torque: f64,
        torque_rate: f64,
        current_a: f64,
        qd: f64,
        qdd_est: f64,
    ) -> (f64, f64) {
        match &self.delay {
            None => {
                let target = self.motors.target_current(j, torque, torque_rate);
                let u = self.motors.voltage(j, target, current_a, qd, qdd_est);
                (u, target)
            }
            Some(c) => c.voltage(&self.motors, j, current_a, qd, qdd_est, torque_rate),
        }
    }

    fn compute(
        &mut self,
        m: &Measurement,
        r: &ReferenceSample,
        params: &[f64],
        out: &mut ControlOutput,
    ) -> Result<(), ControlError> {
        m.validate(CONTROLLED_JOINTS)?;
        check_reference(r)?;
        let p = self.model.num_params();
        if params.len() != p {
            return Err(ControlError::Length {
                what: "params π̂",
                expected: p,
                got: params.len(),
            });
        }
        check_finite("params π̂", params)?;
        let g = self.gains;
        let q = Vector3::new(m.q[0], m.q[1], m.q[2]);
        let qd = Vector3::new(m.qd[0], m.qd[1], m.qd[2]);
        let i = Vector3::new(m.current_a[0], m.current_a[1], m.current_a[2]);
        let lambda = m.normal_force_n;

        // 1. Compliance-frame model (spec §7.1, eq. 14) and the measured motor force.
        self.model.evaluate(&q, &qd, params, &mut self.center)?;
        let c = self.center;
        let x_p = c.x_c.xy();
        let xd_p = c.xd_c.xy();
        let h11: Matrix2<f64> = c.hc.fixed_view::<2, 2>(0, 0).into_owned();
        let h21: RowVector2<f64> = c.hc.fixed_view::<1, 2>(2, 0).into_owned();
        let n1 = c.nc.xy();
        let n2 = c.nc.z;
        let tau = Vector3::from_fn(|j, _| self.motors.torque(j, i[j]));
        let f_ce = c.jc_inv.transpose() * tau;
        let f1 = f_ce.xy();
        let f2 = f_ce.z;

        // 2. Position backstepping (spec §7.2, eqs. 20–23, 31–32).
        let e = PositionErrors::new(
            &x_p,
            &xd_p,
            &r.position_m,
            &r.velocity_mps,
            &r.acceleration_mps2,
            &g,
        );
        // Ĥ11 only needs to be invertible here; it need not be positive definite (D̂ from the
        // spec's 30 % prior is indefinite where π̂1π̂5 < π̂2²cos²q3, yet Ĥ11 stays definite).
        let det = h11.determinant();
        let h11_inv = match h11.try_inverse() {
            Some(inv)
                if det.abs() > 1e-12 * h11.norm_squared() && inv.iter().all(|v| v.is_finite()) =>
            {
                inv
            }
            _ => {
                return Err(ControlError::Singular {
                    what: "Ĥ11 (estimates out of range?)",
                })
            }
        };
        let alpha2 = h11 * e.a_r + n1;
        let xi3 = h11_inv * (f1 - alpha2);
        let xdd_est = e.a_r + xi3;
        let qdd_est = c.jc_inv * (Vector3::new(xdd_est.x, xdd_est.y, 0.0) - c.jc_dot_qd);

        // 3. Derivatives along the estimated flow (1, q̇, q̈_est) at frozen π̂, analytically.
        let jc_dot = c.jc_dot;
        let (hc_dot, nc_dot) = self
            .model
            .rates_along_flow(&q, &qd, &qdd_est, &c, &jc_dot, params);
        let h11_dot: Matrix2<f64> = hc_dot.fixed_view::<2, 2>(0, 0).into_owned();
        let h21_dot: RowVector2<f64> = hc_dot.fixed_view::<1, 2>(2, 0).into_owned();
        let a_r_dot = e.a_r_rate(&xdd_est, &r.acceleration_mps2, &r.jerk_mps3, &g);
        let alpha2_dot = h11_dot * e.a_r + h11 * a_r_dot + nc_dot.xy();
        let w1 = in_plane_force_rate(&alpha2_dot, &h11, &h11_dot, &e.xi2, &xi3, &g);

        // 4. Force law (spec §7.3, eqs. 24–28).
        let f2_star = self.force.interaction_force(&h21, &xdd_est, n2);
        let f2_star_rate =
            ForceLaw::interaction_force_rate(&h21, &h21_dot, &xdd_est, &a_r_dot, nc_dot.z);
        let f2c = self.force.commanded_force(f2_star, lambda);
        let w2 = self.force.normal_force_rate(f2c, f2, f2_star_rate);

        // 5. Motor inversion over one period (spec §7.4).
        let w = Vector3::new(w1.x, w1.y, w2);
        let tau_rate = c.jc.transpose() * w + jc_dot.transpose() * f_ce;
        out.dof = CONTROLLED_JOINTS;
        for j in 0..CONTROLLED_JOINTS {
            let (u, target) = self.joint_voltage(j, tau[j], tau_rate[j], i[j], qd[j], qdd_est[j]);
            out.voltages_v[j] = u;
            out.diagnostics.target_current_a[j] = target;
            out.diagnostics.qdd_est[j] = qdd_est[j];
        }
        if out.voltages_v.iter().any(|v| !v.is_finite()) {
            return Err(ControlError::Diverged { what: "voltages" });
        }

        // 6. Adaptation signals (spec §7.5).
        self.model
            .compliance_regressor(&q, &qd, &qdd_est, &c.jc_inv, &mut self.yc);
        // ∂α2/∂ẋ_p = −(K1 + K2)Ĥ11 + ∂n̂1/∂ẋ_p.
        // ∂n̂1/∂ẋ_p comes with the model evaluation (ComplianceState::dnc_dxd_p).
        let mut dalpha_dxp = h11 * (-(g.k1 + g.k2));
        for k in 0..2 {
            dalpha_dxp[(0, k)] += c.dnc_dxd_p[(0, k)];
            dalpha_dxp[(1, k)] += c.dnc_dxd_p[(1, k)];
        }
        // −Ĥ11⁻¹W2 and −Ĥ11⁻¹W3 = −Ĥ11⁻¹(∂α2/∂ẋ_p)(−Ĥ11⁻¹W2).
        let m3 = -(h11_inv * dalpha_dxp);
        let s = &mut out.signals;
        s.num_params = p;
        for col in 0..p {
            let w2c = Vector2::new(self.yc[(0, col)], self.yc[(1, col)]);
            let nw2 = -(h11_inv * w2c);
            let nw3 = m3 * nw2;
            s.neg_h11_inv_w2[0][col] = nw2.x;
            s.neg_h11_inv_w2[1][col] = nw2.y;
            s.neg_h11_inv_w3[0][col] = nw3.x;
            s.neg_h11_inv_w3[1][col] = nw3.y;
            s.w4[col] = self.yc[(2, col)];
        }
        let xi = stack_xi(&e.e1, &e.xi2, &xi3);
        s.xi.copy_from_slice(xi.as_slice());
        s.force_error_n = lambda - self.force.desired_force_n;
        s.period_s = self.period_s;
        s.validate(p).map_err(|_| ControlError::Diverged {
            what: "adaptation signals",
        })?;

        let dg = &mut out.diagnostics;
        dg.in_plane_m = [x_p.x, x_p.y];
        dg.in_plane_error_m = [e.e1.x, e.e1.y];
        dg.normal_distance_m = c.x_c.z;
        dg.xi.copy_from_slice(xi.as_slice());
        dg.xdd_p_est_mps2 = [xdd_est.x, xdd_est.y];
        dg.motor_force_n = f_ce.into();
        dg.motor_force_rate_n_per_s = w.into();
        dg.f2_star_n = f2_star;
        dg.f2_star_rate_n_per_s = f2_star_rate;
        dg.f2_command_n = f2c;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::prior_params;
    use crate::test_support::{paper_config, ClosedFormArm, PaperSections};
    use nalgebra::Matrix3;

    fn controller(cfg: &PaperSections) -> AdaptiveController {
        cfg.adaptive_controller(Box::new(ClosedFormArm::new()))
            .unwrap()
    }

    fn state() -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        (
            Vector3::new(0.342782, -2.677945, 0.618335),
            Vector3::new(0.05, -0.4, 0.3),
            Vector3::new(1.8, 0.1, -0.9),
        )
    }

    fn sample(t: f64) -> ReferenceSample {
        // A cubic reference: exact jerk, evaluable at any t.
        let x0 = Vector2::new(0.001, -0.115);
        let v = Vector2::new(0.2, 0.1);
        let a = Vector2::new(-1.5, 3.0);
        let j = Vector2::new(100.0, -60.0);
        ReferenceSample {
            position_m: x0 + v * t + a * (t * t / 2.0) + j * (t * t * t / 6.0),
            velocity_mps: v + a * t + j * (t * t / 2.0),
            acceleration_mps2: a + j * t,
            jerk_mps3: j,
        }
    }

    #[test]
    fn compliance_model_identities() {
        let cfg = paper_config();
        let mut ctl = controller(&cfg);
        let mut arm = ClosedFormArm::new();
        let (q, qd, _) = state();
        let pi = arm.pi;
        let mut st = ComplianceState::default();
        ctl.compliance_model()
            .evaluate(&q, &qd, &pi, &mut st)
            .unwrap();
        // With π̂ = π: Ĥ_c = J_c⁻ᵀ D J_c⁻¹ and n̂_c = J_c⁻ᵀ(h − D J_c⁻¹ J̇_c q̇) from the model.
        let d = arm.mass(&q);
        let h = arm.bias(&q, &qd);
        let rc = ctl.frame().rotation;
        let jc = rc * arm.jv(&q);
        let jci = jc.try_inverse().unwrap();
        let hc = jci.transpose() * d * jci;
        let jcdqd = rc * arm.jv_dot(&q, &qd) * qd;
        let nc = jci.transpose() * (h - d * jci * jcdqd);
        assert!((st.hc - hc).norm() < 1e-10 * hc.norm(), "{}", st.hc - hc);
        assert!((st.nc - nc).norm() < 1e-10 * nc.norm());
        assert!((st.jc - jc).norm() < 1e-14);
        assert!((st.hc - st.hc.transpose()).norm() == 0.0);
        assert!(st.hc.cholesky().is_some());
        // With the 30 % prior Ĥ_c is symmetric, and its in-plane block Ĥ11 positive definite;
        // Ĥ_c itself is not: D̂(prior) is indefinite here (π̂1π̂5 < π̂2²cos²q3 at q3 = 35°).
        let prior = prior_params(&pi, &cfg.adaptation).unwrap();
        ctl.compliance_model()
            .evaluate(&q, &qd, &prior, &mut st)
            .unwrap();
        assert!((st.hc - st.hc.transpose()).norm() == 0.0);
        let h11: Matrix2<f64> = st.hc.fixed_view::<2, 2>(0, 0).into_owned();
        assert!(h11.cholesky().is_some());
        assert!(prior[0] * prior[4] < (prior[1] * q[2].cos()).powi(2));
        assert!(st.d_hat.symmetric_eigenvalues().min() < 0.0);
        // Y_c π̂ = Ĥ_c ẍ_c + n̂_c for ẍ_c = J_c q̈ + J̇_c q̇.
        let qdd = Vector3::new(0.3, -2.0, 1.5);
        let mut yc = DMatrix::zeros(3, 5);
        let jci = st.jc_inv;
        ctl.compliance_model()
            .compliance_regressor(&q, &qd, &qdd, &jci, &mut yc);
        let lhs = &yc * nalgebra::DVector::from_column_slice(&prior);
        let xdd_c = st.jc * qdd + st.jc_dot_qd;
        let rhs = st.hc * xdd_c + st.nc;
        assert!((Vector3::new(lhs[0], lhs[1], lhs[2]) - rhs).norm() < 1e-10 * rhs.norm());
        let mut d_dyn = DMatrix::zeros(3, 3);
        arm.mass_matrix(
            &nalgebra::DVector::from_column_slice(q.as_slice()),
            &mut d_dyn,
        );
        let d3: Matrix3<f64> = d;
        assert!((d_dyn - d3).norm() == 0.0);
    }

    #[test]
    fn non_finite_inputs_are_errors_not_panics() {
        let cfg = paper_config();
        let mut ctl = controller(&cfg);
        let (q, qd, i) = state();
        let pi = ctl.true_params().to_vec();
        let r = sample(0.0);
        let good = Measurement::new(q.as_slice(), qd.as_slice(), i.as_slice(), 10.0).unwrap();
        assert!(ctl.step(&good, &r, &pi).is_ok());
        for (field, k) in [(0, 1), (1, 2), (2, 0), (3, 0)] {
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let mut m = good;
                match field {
                    0 => m.q[k] = bad,
                    1 => m.qd[k] = bad,
                    2 => m.current_a[k] = bad,
                    _ => m.normal_force_n = bad,
                }
                let e = ctl.step(&m, &r, &pi).unwrap_err();
                assert!(matches!(e, ControlError::NonFinite { .. }), "{e}");
            }
        }
        let mut rr = r;
        rr.jerk_mps3.x = f64::NAN;
        assert!(matches!(
            ctl.step(&good, &rr, &pi),
            Err(ControlError::NonFinite { .. })
        ));
        let mut bad_pi = pi.clone();
        bad_pi[2] = f64::NAN;
        assert!(matches!(
            ctl.step(&good, &r, &bad_pi),
            Err(ControlError::NonFinite { .. })
        ));
        assert!(matches!(
            ctl.step(&good, &r, &pi[..4]),
            Err(ControlError::Length { .. })
        ));
        let short = Measurement::new(
            &q.as_slice()[..2],
            &qd.as_slice()[..2],
            &i.as_slice()[..2],
            1.0,
        )
        .unwrap();
        assert!(matches!(
            ctl.step(&short, &r, &pi),
            Err(ControlError::Length { .. })
        ));
        // Absurd estimates (Ĥ11 = 0) are an error too.
        let zero = vec![0.0; pi.len()];
        assert!(matches!(
            ctl.step(&good, &r, &zero),
            Err(ControlError::Singular { .. })
        ));
        // A singular configuration (q3 = 0: J_v singular) is refused.
        let sing = Measurement::new(&[0.3, -2.6, 0.0], qd.as_slice(), i.as_slice(), 10.0).unwrap();
        assert!(matches!(
            ctl.step(&sing, &r, &pi),
            Err(ControlError::Singular { .. })
        ));
    }

    #[test]
    fn wrong_dof_and_motor_count_are_refused() {
        let mut cfg = paper_config();
        cfg.motors.pop();
        let e = cfg
            .adaptive_controller(Box::new(ClosedFormArm::new()))
            .unwrap_err();
        assert!(e.to_string().contains("motors"), "{e}");
    }

    #[test]
    fn flow_derivatives_match_brute_force_along_the_flow() {
        // w1 and dF2*/dt against central differences of α2 and F2* (ξ3 fixed) evaluated along
        // (t ± h, q ± h q̇, q̇ ± h q̈_est) with the reference itself evaluated at t ± h.
        let cfg = paper_config();
        let mut ctl = controller(&cfg);
        let (q, qd, i) = state();
        let prior = prior_params(ctl.true_params(), &cfg.adaptation).unwrap();
        let t0 = 0.01;
        let m = Measurement::new(q.as_slice(), qd.as_slice(), i.as_slice(), 9.0).unwrap();
        let out = ctl.step(&m, &sample(t0), &prior).unwrap();
        let dg = out.diagnostics;
        let qdd = Vector3::new(dg.qdd_est[0], dg.qdd_est[1], dg.qdd_est[2]);
        let xi3 = Vector2::new(dg.xi[4], dg.xi[5]);
        let xi2 = Vector2::new(dg.xi[2], dg.xi[3]);
        let g = ctl.gains;
        let f_d = cfg.task.desired_force_n;
        let mut eval = |s: f64| {
            let mut st = ComplianceState::default();
            ctl.compliance_model()
                .evaluate(&(q + qd * s), &(qd + qdd * s), &prior, &mut st)
                .unwrap();
            let r = sample(t0 + s);
            let e = PositionErrors::new(
                &st.x_c.xy(),
                &st.xd_c.xy(),
                &r.position_m,
                &r.velocity_mps,
                &r.acceleration_mps2,
                &g,
            );
            let h11: Matrix2<f64> = st.hc.fixed_view::<2, 2>(0, 0).into_owned();
            let h21: RowVector2<f64> = st.hc.fixed_view::<1, 2>(2, 0).into_owned();
            let alpha2 = h11 * e.a_r + st.nc.xy();
            let f2s = (h21 * (e.a_r + xi3))[0] + st.nc.z - f_d;
            (alpha2, h11, f2s)
        };
        let h = 2e-6;
        let (ap, hp, fp) = eval(h);
        let (am, hm, fm) = eval(-h);
        let (_, h11, f2s0) = eval(0.0);
        let alpha2_dot = (ap - am) / (2.0 * h);
        let h11_dot = (hp - hm) / (2.0 * h);
        let f2s_dot = (fp - fm) / (2.0 * h);
        let w1 = alpha2_dot + h11_dot * xi3 + h11 * (-xi3 * g.k3 - xi2);
        let w = dg.motor_force_rate_n_per_s;
        let tol = 1e-6 * w1.norm().max(1.0);
        assert!(
            (w[0] - w1.x).abs() < tol && (w[1] - w1.y).abs() < tol,
            "{w:?} vs {w1}"
        );
        assert!((dg.f2_star_rate_n_per_s - f2s_dot).abs() < 1e-6 * f2s_dot.abs().max(1.0));
        assert!((dg.f2_star_n - f2s0).abs() < 1e-9 * f2s0.abs().max(1.0));
    }

    #[test]
    fn static_equilibrium_with_known_parameters_holds_the_current() {
        // At rest on the reference with the true equilibrium currents and λ = f_d: ξ = 0, w = 0,
        // so i* = i and u = R i (no back-EMF).
        let cfg = paper_config();
        let mut ctl = controller(&cfg);
        let arm = ClosedFormArm::new();
        let q = Vector3::new(0.342782, -2.677945, 0.618335);
        let frame = *ctl.frame();
        let p = arm.c.tool_point(&q);
        let xp = frame.in_plane(&p);
        let f_d = cfg.task.desired_force_n;
        let g = arm.c.gravity(&arm.pi, &q);
        let tau = g - arm.jv(&q).transpose() * frame.normal() * f_d;
        let i = Vector3::from_fn(|j, _| tau[j] / ctl.motors().joint(j).torque_per_amp);
        let m = Measurement::new(q.as_slice(), &[0.0; 3], i.as_slice(), f_d).unwrap();
        let r = ReferenceSample {
            position_m: xp,
            velocity_mps: Vector2::zeros(),
            acceleration_mps2: Vector2::zeros(),
            jerk_mps3: Vector2::zeros(),
        };
        let pi = ctl.true_params().to_vec();
        let out = ctl.step(&m, &r, &pi).unwrap();
        assert!(
            out.diagnostics.xi.iter().all(|x| x.abs() < 1e-9),
            "{:?}",
            out.diagnostics.xi
        );
        for j in 0..3 {
            let r_ohm = ctl.motors().joint(j).resistance_ohm;
            assert!(
                (out.voltages()[j] - r_ohm * i[j]).abs() < 1e-8,
                "{:?}",
                out.voltages()
            );
        }
        assert!(out.signals.force_error_n.abs() < 1e-12);
    }
}

#[cfg(test)]
mod generic_model_tests {
    use super::*;
    use crate::test_support::{paper_config, repo_path, ClosedFormArm};
    use hfpc_dynamics::Arm;

    /// The estimated model comes from the base regressor only, so with each model's own true
    /// parameters the generic URDF model (numeric base parameters, a different parametrisation
    /// from spec §3) and the closed form give the same control step.
    #[test]
    fn generic_urdf_model_gives_the_same_known_parameter_step() {
        let cfg = paper_config();
        let arm = Arm::from_files(
            &repo_path("config/robots/paper4dof.urdf"),
            &["joint4=0".parse().unwrap()],
            Some("tool_tip"),
            None,
        )
        .unwrap();
        let mut generic = cfg.adaptive_controller(Box::new(arm)).unwrap();
        let mut closed = cfg
            .adaptive_controller(Box::new(ClosedFormArm::new()))
            .unwrap();
        let pi_g = generic.true_params().to_vec();
        let pi_c = closed.true_params().to_vec();
        let r = ReferenceSample {
            position_m: Vector2::new(0.002, -0.113),
            velocity_mps: Vector2::new(0.1, 0.2),
            acceleration_mps2: Vector2::new(3.0, -1.0),
            jerk_mps3: Vector2::new(50.0, 20.0),
        };
        let m = Measurement::new(
            &[0.342782, -2.677945, 0.618335],
            &[0.05, -0.4, 0.3],
            &[1.8, 0.1, -0.9],
            9.5,
        )
        .unwrap();
        let a = generic.step(&m, &r, &pi_g).unwrap();
        let b = closed.step(&m, &r, &pi_c).unwrap();
        for j in 0..3 {
            assert!(
                (a.voltages()[j] - b.voltages()[j]).abs() < 1e-7 * b.voltages()[j].abs().max(1.0),
                "{:?} vs {:?}",
                a.voltages(),
                b.voltages()
            );
        }
        for k in 0..6 {
            assert!((a.signals.xi[k] - b.signals.xi[k]).abs() < 1e-9);
        }
    }
}
