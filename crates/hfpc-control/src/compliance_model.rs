//! The estimated arm model in the compliance frame (spec §7.1, paper eq. 14).
//!
//! For a flat plane T(r) = I and L = R_cᵀ are constant, so with J_c = R_c J_v the paper's
//! compliance-frame model (14a) reads
//! Ĥ_c ẍ_c + n̂_c = F_ce + F_cint, with
//! Ĥ_c = J_c⁻ᵀ D̂ J_c⁻¹ and n̂_c = J_c⁻ᵀ(ĥ − D̂ J_c⁻¹ J̇_c q̇) (= Ĉ_c ẋ_c + Ĝ_c).
//!
//! The estimated joint-space terms are the model's torques with the estimates π̂ only,
//! τ̂(q, u, w) = Y_b(q, u, w)π̂ = D̂(q)w + Ĉ(q, u)u + ĝ(q), so any model implementing
//! [`ArmDynamics`] works (spec §7.1, §7.5). One call of
//! [`ArmDynamics::base_mass_coriolis_gravity`] gives D̂, the Christoffel Ĉ and ĝ, and with them
//! ĥ = Ĉq̇ + ĝ, the rate D̂̇ = Ĉ + Ĉᵀ along q̇ and the velocity partial ∂ĥ/∂q̇ = 2Ĉ that the
//! law needs (stages 3 and 6 of the step); with ∂(J̇_c q̇)/∂q̇ = 2J̇_c (the tool point's Hessian
//! is symmetric) no derivative of the model is needed at the measured state.

use super::{ControlError, CONTROLLED_JOINTS};
use hfpc_dynamics::{ArmDynamics, ToolKinematicsOut};
use hfpc_task::ComplianceFrame;
use nalgebra::{DMatrix, DVector, Matrix3, Matrix3x2, Vector3};

/// Smallest accepted |det J_c| relative to the product of its column norms (a cheap,
/// scale-free singularity test: 1 for orthogonal columns, 0 at a singularity).
const MIN_RELATIVE_DET: f64 = 1e-9;

/// The estimated model evaluated at one (q, q̇) (spec §7.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComplianceState {
    /// x_c = R_c(p(q) − C0): in-plane coordinates x_p = x_c\[0:2\] and the normal distance x_c\[2\].
    pub x_c: Vector3<f64>,
    /// ẋ_c = J_c q̇.
    pub xd_c: Vector3<f64>,
    /// Tool velocity in the world frame v = J_v q̇ (m/s).
    pub tool_velocity_mps: Vector3<f64>,
    /// J_c = R_c J_v.
    pub jc: Matrix3<f64>,
    /// J_c⁻¹.
    pub jc_inv: Matrix3<f64>,
    /// J̇_c q̇ = R_c J̇_v q̇ (acceleration of the tool point at q̈ = 0, compliance axes).
    pub jc_dot_qd: Vector3<f64>,
    /// J̇_c = R_c J̇_v(q, q̇) (spec §7.4).
    pub jc_dot: Matrix3<f64>,
    /// D̂(q) = Y_b(q, 0, ·)π̂ without gravity (symmetric).
    pub d_hat: Matrix3<f64>,
    /// D̂̇ = Σ_k ∂D̂/∂q_k q̇_k = Ĉ + Ĉᵀ, the rate of D̂ along the joint velocity.
    pub d_hat_dot: Matrix3<f64>,
    /// ĥ(q, q̇) = Ĉq̇ + ĝ = Y_b(q, q̇, 0)π̂.
    pub h_hat: Vector3<f64>,
    /// ∂n̂_c/∂ẋ_p at fixed q: the partials of n̂_c in q̇ along J_c⁻¹e_0 and J_c⁻¹e_1 (the
    /// in-plane velocity directions, spec §7.5 W3).
    pub dnc_dxd_p: Matrix3x2<f64>,
    /// Ĥ_c = J_c⁻ᵀ D̂ J_c⁻¹ (eq. 14).
    pub hc: Matrix3<f64>,
    /// n̂_c = J_c⁻ᵀ(ĥ − D̂ J_c⁻¹ J̇_c q̇) (eq. 14).
    pub nc: Vector3<f64>,
}

impl Default for ComplianceState {
    fn default() -> Self {
        ComplianceState {
            x_c: Vector3::zeros(),
            xd_c: Vector3::zeros(),
            tool_velocity_mps: Vector3::zeros(),
            jc: Matrix3::zeros(),
            jc_inv: Matrix3::zeros(),
            jc_dot_qd: Vector3::zeros(),
            jc_dot: Matrix3::zeros(),
            d_hat: Matrix3::zeros(),
            d_hat_dot: Matrix3::zeros(),
            h_hat: Vector3::zeros(),
            dnc_dxd_p: Matrix3x2::zeros(),
            hc: Matrix3::zeros(),
            nc: Vector3::zeros(),
        }
    }
}

/// Evaluates the estimated compliance-frame model of a 3-joint arm without allocating.
pub struct ComplianceModel {
    model: Box<dyn ArmDynamics + Send>,
    frame: ComplianceFrame,
    num_params: usize,
    // Scratch buffers (allocated once here, reused by every call).
    q: DVector<f64>,
    qd: DVector<f64>,
    qdd: DVector<f64>,
    zeros: DVector<f64>,
    y: DMatrix<f64>,
    p: Vector3<f64>,
    jv: DMatrix<f64>,
    jv_dot: DMatrix<f64>,
    jv_dot_qd: Vector3<f64>,
    // Directions and torques of the analytic derivatives.
    dq: DVector<f64>,
    du: DVector<f64>,
    w: DVector<f64>,
    tau: DVector<f64>,
    dtau: DVector<f64>,
    // The Lagrangian terms D̂, Ĉ, ĝ.
    d: DMatrix<f64>,
    c: DMatrix<f64>,
    g: DVector<f64>,
}

impl std::fmt::Debug for ComplianceModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ComplianceModel")
            .field("dof", &self.model.dof())
            .field("num_params", &self.num_params)
            .field("frame", &self.frame)
            .finish()
    }
}

impl ComplianceModel {
    /// Wrap a model; refuses any model without exactly three active joints (J_c must be square).
    pub fn new(
        model: Box<dyn ArmDynamics + Send>,
        frame: ComplianceFrame,
    ) -> Result<ComplianceModel, ControlError> {
        let n = model.dof();
        if n != CONTROLLED_JOINTS {
            return Err(ControlError::UnsupportedDof { dof: n });
        }
        let num_params = model.num_base_params();
        if num_params == 0 {
            return Err(ControlError::config(
                "robot.base_params",
                "the model has no base parameters",
            ));
        }
        if num_params > super::MAX_BASE_PARAMS {
            return Err(ControlError::TooManyParams { got: num_params });
        }
        Ok(ComplianceModel {
            model,
            frame,
            num_params,
            q: DVector::zeros(n),
            qd: DVector::zeros(n),
            qdd: DVector::zeros(n),
            zeros: DVector::zeros(n),
            y: DMatrix::zeros(n, num_params),
            p: Vector3::zeros(),
            jv: DMatrix::zeros(3, n),
            jv_dot: DMatrix::zeros(3, n),
            jv_dot_qd: Vector3::zeros(),
            dq: DVector::zeros(n),
            du: DVector::zeros(n),
            w: DVector::zeros(n),
            tau: DVector::zeros(n),
            dtau: DVector::zeros(n),
            d: DMatrix::zeros(n, n),
            c: DMatrix::zeros(n, n),
            g: DVector::zeros(n),
        })
    }

    /// Number of base parameters p.
    pub fn num_params(&self) -> usize {
        self.num_params
    }

    /// The compliance frame (R_c, C0).
    pub fn frame(&self) -> &ComplianceFrame {
        &self.frame
    }

    /// Make `normal` (unit) the third row of R_c, keeping the nominal tangents t1, t2 and the
    /// origin C0: the frame [t1; t2; n̂] of an estimated contact normal
    /// ([`crate::normal_estimate`]); J_c = R_c J_v stays invertible while n̂ is not in the span
    /// of t1, t2.
    pub fn set_normal(&mut self, normal: &Vector3<f64>) {
        self.frame.rotation.set_row(2, &normal.transpose());
    }

    /// The true base parameters of the wrapped model (for the known-parameter baseline and the
    /// prior π ∘ scale).
    pub fn true_params(&self) -> &[f64] {
        self.model.base_params()
    }

    fn load(&mut self, q: &Vector3<f64>, qd: &Vector3<f64>) {
        for k in 0..3 {
            self.q[k] = q[k];
            self.qd[k] = qd[k];
        }
    }

    /// Y_b(q, ·, ·) π̂ for the regressor currently in `self.y`.
    fn y_times(&self, params: &[f64]) -> Vector3<f64> {
        let mut out = Vector3::zeros();
        for r in 0..3 {
            let mut s = 0.0;
            for (c, pc) in params.iter().enumerate() {
                s += self.y[(r, c)] * pc;
            }
            out[r] = s;
        }
        out
    }

    /// Tool kinematics at the loaded (q, q̇): J_c, J_c⁻¹, J̇_c q̇, x_c, ẋ_c.
    fn kinematics(&mut self, out: &mut ComplianceState) -> Result<(), ControlError> {
        self.model.tool_point(
            &self.q,
            &self.qd,
            &mut self.p,
            &mut self.jv,
            &mut self.jv_dot_qd,
        );
        self.kinematics_from_tool_point(out)
    }

    /// [`Self::kinematics`] from the tool point already in `self.p`, `self.jv`,
    /// `self.jv_dot_qd`.
    fn kinematics_from_tool_point(
        &mut self,
        out: &mut ComplianceState,
    ) -> Result<(), ControlError> {
        let rc = &self.frame.rotation;
        let mut jv = Matrix3::zeros();
        for r in 0..3 {
            for c in 0..3 {
                jv[(r, c)] = self.jv[(r, c)];
            }
        }
        out.jc = rc * jv;
        out.jc_dot_qd = rc * self.jv_dot_qd;
        out.x_c = rc * (self.p - self.frame.origin);
        let qd = Vector3::new(self.qd[0], self.qd[1], self.qd[2]);
        out.xd_c = out.jc * qd;
        out.tool_velocity_mps = jv * qd;
        let scale = out.jc.column(0).norm() * out.jc.column(1).norm() * out.jc.column(2).norm();
        let det = out.jc.determinant();
        if !(det.is_finite() && scale.is_finite() && det.abs() > MIN_RELATIVE_DET * scale) {
            return Err(ControlError::Singular {
                what: "J_c = R_c J_v",
            });
        }
        out.jc_inv = out.jc.try_inverse().ok_or(ControlError::Singular {
            what: "J_c = R_c J_v",
        })?;
        Ok(())
    }

    /// Evaluate Ĥ_c, n̂_c, the kinematics (J̇_c included), D̂̇ along q̇ and ∂n̂_c/∂ẋ_p at
    /// (q, q̇) with the estimates π̂ (spec §7.1).
    pub fn evaluate(
        &mut self,
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
        params: &[f64],
        out: &mut ComplianceState,
    ) -> Result<(), ControlError> {
        debug_assert_eq!(params.len(), self.num_params);
        self.load(q, qd);
        // D̂, the Christoffel Ĉ(q, q̇) and ĝ of the estimates (paper eq. 1 with B q̇ = Ĉ q̇), and
        // the tool's kinematics at the same state.
        self.model.base_mass_coriolis_gravity(
            params,
            &self.q,
            &self.qd,
            &mut self.d,
            &mut self.c,
            &mut self.g,
            Some(ToolKinematicsOut {
                p: &mut self.p,
                jv: &mut self.jv,
                jv_dot_qd: &mut self.jv_dot_qd,
                jv_dot: &mut self.jv_dot,
            }),
        );
        self.kinematics_from_tool_point(out)?;
        out.jc_dot = self.frame.rotation * Matrix3::from_fn(|r, k| self.jv_dot[(r, k)]);
        let d_hat = Matrix3::from_fn(|r, k| self.d[(r, k)]);
        let c_hat = Matrix3::from_fn(|r, k| self.c[(r, k)]);
        // An implementation may fill D̂ column by column: keep it exactly symmetric.
        out.d_hat = (d_hat + d_hat.transpose()) * 0.5;
        out.d_hat_dot = c_hat + c_hat.transpose();
        out.h_hat = c_hat * qd + Vector3::new(self.g[0], self.g[1], self.g[2]);

        // ∂n̂_c/∂ẋ_p e_k = J_c⁻ᵀ(∂ĥ/∂q̇ − D̂ J_c⁻¹ ∂(J̇_c q̇)/∂q̇) J_c⁻¹e_k at fixed q (D̂ and J_c do
        // not depend on q̇), with ∂ĥ/∂q̇ = 2Ĉ and ∂(J̇_c q̇)/∂q̇ = 2J̇_c: ĥ's velocity terms and
        // the tool point's acceleration J̇_c q̇ = q̇ᵀ(∂²x_c/∂q²)q̇ are quadratic forms in q̇.
        let a = out.jc_inv;
        let jc_inv_t = a.transpose();
        let partial = jc_inv_t * ((c_hat - out.d_hat * (a * out.jc_dot)) * a) * 2.0;
        out.dnc_dxd_p = partial.fixed_view::<3, 2>(0, 0).into_owned();

        let hc = jc_inv_t * out.d_hat * a;
        out.hc = (hc + hc.transpose()) * 0.5;
        out.nc = jc_inv_t * (out.h_hat - out.d_hat * (a * out.jc_dot_qd));
        Ok(())
    }

    /// n̂_c at the same q as `base` but another joint velocity q̇' (D̂ and J_c do not depend on
    /// q̇, so they are reused): n̂_c = J_c⁻ᵀ(ĥ(q, q̇') − D̂ J_c⁻¹ J̇_c(q, q̇') q̇').
    pub fn nc_at_velocity(
        &mut self,
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
        base: &ComplianceState,
        params: &[f64],
    ) -> Vector3<f64> {
        self.load(q, qd);
        self.model.tool_point(
            &self.q,
            &self.qd,
            &mut self.p,
            &mut self.jv,
            &mut self.jv_dot_qd,
        );
        let jc_dot_qd = self.frame.rotation * self.jv_dot_qd;
        self.qdd.fill(0.0);
        self.model
            .base_regressor(&self.q, &self.qd, &self.qdd, &mut self.y);
        let h_hat = self.y_times(params);
        base.jc_inv.transpose() * (h_hat - base.d_hat * (base.jc_inv * jc_dot_qd))
    }

    /// Time derivatives of Ĥ_c and n̂_c along the flow (q̇, q̈) = (`qd`, `qdd`) at frozen π̂
    /// (spec §7.2–7.3), analytically, at (q, q̇) = those `base` was evaluated at with
    /// `jc_dot` = J̇_c(q, q̇) ([`Self::jc_dot`]). With A = J_c⁻¹, Ȧ = −A J̇_c A:
    /// Ḣ_c = ȦᵀD̂A + AᵀD̂̇A + AᵀD̂Ȧ and, with r = ĥ − D̂ A J̇_c q̇,
    /// ṅ_c = Ȧᵀr + Aᵀ(ĥ̇ − D̂̇ A J̇_c q̇ − D̂ Ȧ J̇_c q̇ − D̂ A d/dt(J̇_c q̇)), where D̂̇ is
    /// `base.d_hat_dot` and ĥ̇ and d/dt(J̇_v q̇) = J̈_v q̇ + J̇_v q̈ come from the tangent
    /// recursions of the model ([`ArmDynamics::base_torque_derivative`],
    /// [`ArmDynamics::tool_acceleration_derivative`]). Returns (Ḣ_c, ṅ_c); Ḣ_c is symmetrized
    /// like Ĥ_c.
    pub fn rates_along_flow(
        &mut self,
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
        qdd: &Vector3<f64>,
        base: &ComplianceState,
        jc_dot: &Matrix3<f64>,
        params: &[f64],
    ) -> (Matrix3<f64>, Vector3<f64>) {
        self.load(q, qd);
        for k in 0..3 {
            self.dq[k] = qd[k];
        }
        let d_dot = base.d_hat_dot;
        // ĥ̇ along (q̇, q̈) at (u, w) = (q̇, 0).
        for k in 0..3 {
            self.du[k] = qdd[k];
        }
        let (_, h_dot, jdq_dot) = self.bias_derivatives(params, true);
        let a = &base.jc_inv;
        let a_dot = -(a * jc_dot * a);
        let d = &base.d_hat;
        let hc_dot =
            a_dot.transpose() * d * a + a.transpose() * d_dot * a + a.transpose() * d * a_dot;
        let hc_dot = (hc_dot + hc_dot.transpose()) * 0.5;
        let jdq = &base.jc_dot_qd;
        let r = base.h_hat - d * (a * jdq);
        let r_dot = h_dot - d_dot * (a * jdq) - d * (a_dot * jdq) - d * (a * jdq_dot);
        let nc_dot = a_dot.transpose() * r + a.transpose() * r_dot;
        (hc_dot, nc_dot)
    }

    /// The partial of n̂_c in q̇ along `dir` at (q, q̇) = those of `base`, analytically:
    /// Aᵀ(∂ĥ/∂q̇·dir − D̂ A ∂(J̇_c q̇)/∂q̇·dir) (D̂ and J_c do not depend on q̇).
    pub fn nc_velocity_partial(
        &mut self,
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
        dir: &Vector3<f64>,
        base: &ComplianceState,
        params: &[f64],
    ) -> Vector3<f64> {
        self.load(q, qd);
        for k in 0..3 {
            self.du[k] = dir[k];
        }
        let (_, dh, djdq) = self.bias_derivatives(params, false);
        base.jc_inv.transpose() * (dh - base.d_hat * (base.jc_inv * djdq))
    }

    /// ĥ at the loaded (q, u = q̇, w = 0), and the derivatives of ĥ and of the compliance-frame
    /// tool bias R_c J̇_v q̇ there along (δq, δu) = (`self.dq` if `along_q`, else 0; `self.du`).
    fn bias_derivatives(
        &mut self,
        params: &[f64],
        along_q: bool,
    ) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        self.w.fill(0.0);
        let dq = if along_q { &self.dq } else { &self.zeros };
        let mut acc = Vector3::zeros();
        let mut dacc = Vector3::zeros();
        self.model.base_torque_tool_acceleration_derivative(
            params,
            true,
            &self.q,
            &self.qd,
            &self.w,
            dq,
            &self.du,
            &mut self.tau,
            &mut self.dtau,
            &mut acc,
            &mut dacc,
        );
        let h = Vector3::new(self.tau[0], self.tau[1], self.tau[2]);
        let dh = Vector3::new(self.dtau[0], self.dtau[1], self.dtau[2]);
        (h, dh, self.frame.rotation * dacc)
    }

    /// J̇_c = R_c J̇_v(q, q̇) (spec §7.4).
    pub fn jc_dot(&mut self, q: &Vector3<f64>, qd: &Vector3<f64>) -> Matrix3<f64> {
        self.load(q, qd);
        self.jc_dot_loaded()
    }

    /// J̇_c at the loaded (q, q̇).
    fn jc_dot_loaded(&mut self) -> Matrix3<f64> {
        self.model
            .tool_jacobian_derivative(&self.q, &self.qd, &mut self.jv_dot);
        let mut jv_dot = Matrix3::zeros();
        for r in 0..3 {
            for c in 0..3 {
                jv_dot[(r, c)] = self.jv_dot[(r, c)];
            }
        }
        self.frame.rotation * jv_dot
    }

    /// Compliance-frame regressor Y_c = J_c⁻ᵀ Y_b(q, q̇, q̈) (3×p) into `out` (spec §7.5), so that
    /// Y_c π = H_c ẍ_c + n_c for the q̈ belonging to ẍ_c.
    pub fn compliance_regressor(
        &mut self,
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
        qdd: &Vector3<f64>,
        jc_inv: &Matrix3<f64>,
        out: &mut DMatrix<f64>,
    ) {
        self.load(q, qd);
        for k in 0..3 {
            self.qdd[k] = qdd[k];
        }
        self.model
            .base_regressor(&self.q, &self.qd, &self.qdd, &mut self.y);
        let jt = jc_inv.transpose();
        for c in 0..self.num_params {
            for r in 0..3 {
                out[(r, c)] = jt[(r, 0)] * self.y[(0, c)]
                    + jt[(r, 1)] * self.y[(1, c)]
                    + jt[(r, 2)] * self.y[(2, c)];
            }
        }
    }

    /// ĝ(q) = Y_b(q, 0, 0)π̂ (used by the classic hybrid baseline, spec §8c).
    pub fn gravity_hat(&mut self, q: &Vector3<f64>, params: &[f64]) -> Vector3<f64> {
        self.load(q, &Vector3::zeros());
        self.qdd.fill(0.0);
        self.model
            .base_regressor(&self.q, &self.zeros, &self.qdd, &mut self.y);
        self.y_times(params)
    }

    /// Tool kinematics only (x_c, ẋ_c, J_c, J_c⁻¹, J̇_c q̇) into `out`; the model terms are left
    /// untouched (used by the classic hybrid baseline).
    pub fn kinematics_at(
        &mut self,
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
        out: &mut ComplianceState,
    ) -> Result<(), ControlError> {
        self.load(q, qd);
        self.kinematics(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{paper_config, repo_path};
    use hfpc_dynamics::Arm;
    use hfpc_task::Plane;

    fn model() -> ComplianceModel {
        let cfg = paper_config();
        let arm = Arm::from_files(
            &repo_path("config/robots/paper4dof.urdf"),
            &["joint4=0".parse().unwrap()],
            Some("tool_tip"),
            Some(&repo_path("config/robots/paper4dof.base_params.toml")),
        )
        .unwrap();
        let plane = Plane::new(cfg.task.plane_normal, cfg.task.plane_offset).unwrap();
        let frame = ComplianceFrame::new(&plane, Vector3::from(cfg.task.triangle_centroid_m));
        ComplianceModel::new(Box::new(arm), frame).unwrap()
    }

    /// D̂ and ĥ of `evaluate` (from D̂, Ĉ, ĝ) against the regressor identity
    /// τ̂ = Y_b(q, q̇, q̈)π̂: ĝ = Y_b(q, 0, 0)π̂, D̂ e_j = Y_b(q, 0, e_j)π̂ − ĝ, ĥ = Y_b(q, q̇, 0)π̂,
    /// to 1e-9 relative; D̂̇ = Ĉ + Ĉᵀ against the tangent recursion of D̂ e_j along q̇, and
    /// ∂n̂_c/∂ẋ_p (from 2Ĉ and 2J̇_c) against `nc_velocity_partial` (the tangent recursions of ĥ
    /// and of the tool acceleration) along J_c⁻¹e_k, to 1e-10 relative.
    #[test]
    fn model_terms_satisfy_the_regressor_identity() {
        let mut m = model();
        let pi = m.true_params().to_vec();
        let prior: Vec<f64> = pi.iter().map(|p| p * 1.3).collect();
        for params in [&pi, &prior] {
            for (q, qd) in [
                (
                    Vector3::new(0.342782, -2.677945, 0.618335),
                    Vector3::new(0.05, -0.4, 0.3),
                ),
                (Vector3::new(0.30, -2.5, 0.8), Vector3::new(-0.2, 0.6, -0.5)),
            ] {
                let mut c = ComplianceState::default();
                m.evaluate(&q, &qd, params, &mut c).unwrap();
                let g = m.gravity_hat(&q, params);
                let mut d_ref = Matrix3::zeros();
                for j in 0..3 {
                    m.load(&q, &Vector3::zeros());
                    m.qdd.fill(0.0);
                    m.qdd[j] = 1.0;
                    m.model.base_regressor(&m.q, &m.zeros, &m.qdd, &mut m.y);
                    d_ref.set_column(j, &(m.y_times(params) - g));
                }
                m.load(&q, &qd);
                m.qdd.fill(0.0);
                m.model.base_regressor(&m.q, &m.qd, &m.qdd, &mut m.y);
                let h_ref = m.y_times(params);
                assert!(
                    (c.d_hat - d_ref).norm() <= 1e-9 * d_ref.norm(),
                    "D̂ {} vs {d_ref}",
                    c.d_hat
                );
                assert!(
                    (c.h_hat - h_ref).norm() <= 1e-9 * h_ref.norm(),
                    "ĥ {} vs {h_ref}",
                    c.h_hat
                );
                assert_eq!(c.jc_dot, m.jc_dot(&q, &qd));
                for j in 0..3 {
                    m.load(&q, &qd);
                    m.w.fill(0.0);
                    m.w[j] = 1.0;
                    m.du.fill(0.0);
                    m.model.base_torque_derivative(
                        params,
                        false,
                        &m.q,
                        &m.zeros,
                        &m.w,
                        &m.qd,
                        &m.du,
                        &mut m.tau,
                        &mut m.dtau,
                    );
                    let want = Vector3::new(m.dtau[0], m.dtau[1], m.dtau[2]);
                    let got: Vector3<f64> = c.d_hat_dot.column(j).into_owned();
                    assert!(
                        (got - want).norm() <= 1e-10 * c.d_hat_dot.norm(),
                        "D̂̇ e_{j} {got} vs {want}"
                    );
                }
                for k in 0..2 {
                    let dir: Vector3<f64> = c.jc_inv.column(k).into_owned();
                    let want = m.nc_velocity_partial(&q, &qd, &dir, &c, params);
                    let got: Vector3<f64> = c.dnc_dxd_p.column(k).into_owned();
                    assert!(
                        (got - want).norm() <= 1e-10 * want.norm(),
                        "∂n̂_c/∂ẋ_p e_{k} {got} vs {want}"
                    );
                }
            }
        }
    }

    /// The analytic Ḣ_c, ṅ_c and ∂n̂_c/∂q̇ (tangent recursions of the URDF model) against the
    /// central differences the controller used before: evaluate at (q ± δq̇, q̇ ± δq̈) with
    /// δ = 1e-5 s (truncation ~δ² relative), and n̂_c at q̇ ± dir (exact: n̂_c is quadratic in
    /// q̇), with the true parameters and a 30 %-off prior.
    #[test]
    fn analytic_rates_match_central_differences() {
        let mut m = model();
        let pi = m.true_params().to_vec();
        let prior: Vec<f64> = pi.iter().map(|p| p * 1.3).collect();
        let states = [
            (
                Vector3::new(0.342782, -2.677945, 0.618335),
                Vector3::new(0.05, -0.4, 0.3),
                Vector3::new(1.8, 0.1, -0.9),
            ),
            (
                Vector3::new(0.30, -2.5, 0.8),
                Vector3::new(-0.2, 0.6, -0.5),
                Vector3::new(-3.0, 2.0, 4.0),
            ),
        ];
        for params in [&pi, &prior] {
            for (q, qd, qdd) in states {
                let mut c = ComplianceState::default();
                m.evaluate(&q, &qd, params, &mut c).unwrap();
                let jc_dot = m.jc_dot(&q, &qd);
                let (hc_dot, nc_dot) = m.rates_along_flow(&q, &qd, &qdd, &c, &jc_dot, params);
                let d = 1e-5;
                let (mut plus, mut minus) =
                    (ComplianceState::default(), ComplianceState::default());
                m.evaluate(&(q + qd * d), &(qd + qdd * d), params, &mut plus)
                    .unwrap();
                m.evaluate(&(q - qd * d), &(qd - qdd * d), params, &mut minus)
                    .unwrap();
                let hc_fd = (plus.hc - minus.hc) / (2.0 * d);
                let nc_fd = (plus.nc - minus.nc) / (2.0 * d);
                assert!(
                    (hc_dot - hc_fd).norm() <= 1e-6 * (1.0 + hc_fd.norm()),
                    "Ḣ_c {hc_dot} vs {hc_fd}"
                );
                assert!(
                    (nc_dot - nc_fd).norm() <= 1e-6 * (1.0 + nc_fd.norm()),
                    "ṅ_c {nc_dot} vs {nc_fd}"
                );
                for k in 0..3 {
                    let dir: Vector3<f64> = c.jc_inv.column(k).into_owned() * 0.1;
                    let partial = m.nc_velocity_partial(&q, &qd, &dir, &c, params);
                    let fd = (m.nc_at_velocity(&q, &(qd + dir), &c, params)
                        - m.nc_at_velocity(&q, &(qd - dir), &c, params))
                        / 2.0;
                    assert!(
                        (partial - fd).norm() <= 1e-9 * (1.0 + fd.norm()),
                        "∂n̂_c/∂q̇ {partial} vs {fd}"
                    );
                }
            }
        }
    }
}
