//! The baselines of spec §8, on the same plant and reference.
//!
//! - (a) known parameters and (b) the 30 % prior without adaptation are the paper's law
//!   ([`super::AdaptiveController`]) with a constant parameter slice and no estimator:
//!   [`baseline_params`] gives that slice (π, or π ∘ prior_scale).
//! - (c) the classic hybrid force/position controller (Raibert–Craig) with a PI current loop:
//!   [`HybridController`].

use super::adaptive::{check_reference, ControlDiagnostics, ControlOutput};
use super::compliance_model::{ComplianceModel, ComplianceState};
use super::estimator::prior_params;
use super::motor_inversion::MotorInversion;
use super::normal_estimate::NormalEstimator;
use super::{
    check_finite, AdaptationSignals, ControlError, Measurement, CONTROLLED_JOINTS, MAX_JOINTS,
};
use crate::params::{AdaptationConfig, ControllerKind, HybridConfig, NormalEstimateConfig};
use hfpc_dynamics::ArmDynamics;
use hfpc_model::MotorConfig;
use hfpc_task::{ComplianceFrame, ReferenceSample};
use nalgebra::{Vector2, Vector3};

/// The parameters the paper's law runs with for each controller kind: `Known` → π (spec §8a);
/// `Fixed`, `Adaptive` (its π̂(0)) and `Hybrid` (its ĝ) → the prior π ∘ prior_scale (spec §8b–c).
pub fn baseline_params(
    kind: ControllerKind,
    true_params: &[f64],
    adaptation: &AdaptationConfig,
) -> Result<Vec<f64>, ControlError> {
    match kind {
        ControllerKind::Known => Ok(true_params.to_vec()),
        ControllerKind::Fixed | ControllerKind::Adaptive | ControllerKind::Hybrid => {
            prior_params(true_params, adaptation)
        }
    }
}

/// Classic hybrid force/position control (Raibert–Craig) with a PI current loop (spec §8c):
/// with e = x_pd − x_p (note the sign) and ė = ẋ_pd − ẋ_p,
/// F = [K_P e + K_D ė ; −f_d − k_pf(f_d − λ) − k_if∫(f_d − λ)], τ = J_cᵀF + ĝ(q) (ĝ from the
/// prior), i_ref = τ/(N K_T), u = R i_ref + K_e N q̇ + k_pc(i_ref − i) + k_ic∫(i_ref − i).
/// The integrals are forward-Euler sums over the periods before the current one.
#[derive(Debug)]
pub struct HybridController {
    model: ComplianceModel,
    gains: HybridConfig,
    motors: MotorInversion,
    prior: Vec<f64>,
    desired_force_n: f64,
    period_s: f64,
    state: ComplianceState,
    /// ∫(f_d − λ) dt (N·s).
    force_integral: f64,
    /// ∫(i_ref − i) dt per joint (A·s).
    current_integral: [f64; CONTROLLED_JOINTS],
    /// Online contact-normal estimate feeding the frame (None = the nominal plane).
    normal: Option<NormalEstimator>,
}

impl HybridController {
    /// Hybrid controller for `model` (3 active joints) with the gains of spec §8c, the prior
    /// parameters (for ĝ), one motor per joint, period T and desired force f_d.
    pub fn new(
        model: Box<dyn ArmDynamics + Send>,
        frame: ComplianceFrame,
        gains: &HybridConfig,
        motors: &[MotorConfig],
        period_s: f64,
        desired_force_n: f64,
        prior: &[f64],
    ) -> Result<HybridController, ControlError> {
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
        if prior.len() != model.num_params() {
            return Err(ControlError::config(
                "adaptation.prior_scale",
                format!(
                    "needs one factor per base parameter: the model has {}, got {}",
                    model.num_params(),
                    prior.len()
                ),
            ));
        }
        check_finite("prior", prior)?;
        for (key, v) in [
            ("hybrid.kp_n_per_m", gains.kp_n_per_m),
            ("hybrid.kd_n_s_per_m", gains.kd_n_s_per_m),
            ("hybrid.kpf", gains.kpf),
            ("hybrid.kif_per_s", gains.kif_per_s),
            ("hybrid.kpc_fraction_of_r", gains.kpc_fraction_of_r),
            ("hybrid.kic_v_per_a_s", gains.kic_v_per_a_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ControlError::config(
                    key,
                    format!("must be finite and >= 0, got {v}"),
                ));
            }
        }
        if !desired_force_n.is_finite() {
            return Err(ControlError::config(
                "task.desired_force_n",
                format!("must be finite, got {desired_force_n}"),
            ));
        }
        let motors = MotorInversion::new(motors, period_s)?;
        Ok(HybridController {
            model,
            gains: gains.clone(),
            motors,
            prior: prior.to_vec(),
            desired_force_n,
            period_s,
            state: ComplianceState::default(),
            force_integral: 0.0,
            current_integral: [0.0; CONTROLLED_JOINTS],
            normal: None,
        })
    }

    /// Estimate the contact normal online and use it as the frame's third row from the next
    /// period on, as the paper's law does ([`crate::normal_estimate`]); `cfg.enabled = false`:
    /// the nominal plane.
    pub fn with_normal_estimate(
        mut self,
        cfg: &NormalEstimateConfig,
    ) -> Result<HybridController, ControlError> {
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

    /// Zero the integrators.
    pub fn reset(&mut self) {
        self.force_integral = 0.0;
        self.current_integral = [0.0; CONTROLLED_JOINTS];
    }

    /// One period: demanded voltages (before saturation). On error the integrators are not
    /// advanced and the caller applies zero voltage. No allocation.
    pub fn step(
        &mut self,
        m: &Measurement,
        r: &ReferenceSample,
    ) -> Result<ControlOutput, ControlError> {
        m.validate(CONTROLLED_JOINTS)?;
        check_reference(r)?;
        let q = Vector3::new(m.q[0], m.q[1], m.q[2]);
        let qd = Vector3::new(m.qd[0], m.qd[1], m.qd[2]);
        let lambda = m.normal_force_n;
        self.model.kinematics_at(&q, &qd, &mut self.state)?;
        let c = self.state;
        let x_p = c.x_c.xy();
        let xd_p = c.xd_c.xy();
        let h = &self.gains;
        let e: Vector2<f64> = r.position_m - x_p;
        let e_dot: Vector2<f64> = r.velocity_mps - xd_p;
        let f_p = e * h.kp_n_per_m + e_dot * h.kd_n_s_per_m;
        let force_err = self.desired_force_n - lambda;
        let f_n = -self.desired_force_n - h.kpf * force_err - h.kif_per_s * self.force_integral;
        let f = Vector3::new(f_p.x, f_p.y, f_n);
        let g_hat = self.model.gravity_hat(&q, &self.prior);
        let tau = c.jc.transpose() * f + g_hat;

        let mut out = ControlOutput {
            dof: CONTROLLED_JOINTS,
            voltages_v: [0.0; MAX_JOINTS],
            signals: AdaptationSignals::default(),
            diagnostics: ControlDiagnostics::default(),
        };
        let mut i_ref = [0.0; CONTROLLED_JOINTS];
        for j in 0..CONTROLLED_JOINTS {
            let mj = self.motors.joint(j);
            i_ref[j] = tau[j] / mj.torque_per_amp;
            let kpc = h.kpc_fraction_of_r * mj.resistance_ohm;
            out.voltages_v[j] = mj.resistance_ohm * i_ref[j]
                + mj.emf_per_joint_velocity * qd[j]
                + kpc * (i_ref[j] - m.current_a[j])
                + h.kic_v_per_a_s * self.current_integral[j];
        }
        if out.voltages_v.iter().any(|v| !v.is_finite()) {
            return Err(ControlError::Diverged { what: "voltages" });
        }
        // Integrators advance only after a valid step.
        self.force_integral += self.period_s * force_err;
        for (j, ij) in self.current_integral.iter_mut().enumerate() {
            *ij += self.period_s * (i_ref[j] - m.current_a[j]);
        }

        let f_ce =
            c.jc_inv.transpose() * Vector3::from_fn(|j, _| self.motors.torque(j, m.current_a[j]));
        let dg = &mut out.diagnostics;
        dg.in_plane_m = [x_p.x, x_p.y];
        dg.in_plane_error_m = [-e.x, -e.y];
        dg.normal_distance_m = c.x_c.z;
        dg.target_current_a[..CONTROLLED_JOINTS].copy_from_slice(&i_ref);
        dg.motor_force_n = f_ce.into();
        dg.f2_command_n = f_n;
        if let Some(est) = &mut self.normal {
            if est.update(&c.tool_velocity_mps, lambda) {
                self.model.set_normal(&est.normal());
            }
        }
        Ok(out)
    }
}
