//! Test fixtures: the spec §3 closed-form paper4dof as an [`ArmDynamics`] (built on
//! [`hfpc_dynamics::closed_form::Paper4dof`], with J_v and J̇_v written out from the spec §1
//! tool point), and the paper's configuration.

use crate::{AdaptationConfig, AdaptiveController, ControlError, ControllerConfig};
use hfpc_dynamics::closed_form::Paper4dof;
use hfpc_dynamics::ArmDynamics;
use hfpc_model::MotorConfig;
use hfpc_task::{ComplianceFrame, Plane, TaskConfig};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use std::path::{Path, PathBuf};

/// The closed-form model with parameters `pi` used for D, h, g (the regressor is exact for any
/// parameters; `base_params` reports `pi`).
#[derive(Debug, Clone)]
pub struct ClosedFormArm {
    pub c: Paper4dof,
    pub pi: [f64; 5],
}

impl ClosedFormArm {
    pub fn new() -> ClosedFormArm {
        let c = Paper4dof::SPEC;
        ClosedFormArm { pi: c.pi(), c }
    }

    fn v3(x: &DVector<f64>) -> Vector3<f64> {
        Vector3::new(x[0], x[1], x[2])
    }

    /// J_v(q) of p(q) = ((l2 + L c3)c2, (l2 + L c3)s2, z0 + q1 + l1 − L s3), L = l3 + tool.
    pub fn jv(&self, q: &Vector3<f64>) -> Matrix3<f64> {
        let l = self.c.l3 + self.c.tool;
        let (s2, c2) = q[1].sin_cos();
        let (s3, c3) = q[2].sin_cos();
        let r = self.c.l2 + l * c3;
        Matrix3::new(
            0.0,
            -r * s2,
            -l * s3 * c2,
            0.0,
            r * c2,
            -l * s3 * s2,
            1.0,
            0.0,
            -l * c3,
        )
    }

    /// J̇_v(q, q̇).
    pub fn jv_dot(&self, q: &Vector3<f64>, qd: &Vector3<f64>) -> Matrix3<f64> {
        let l = self.c.l3 + self.c.tool;
        let (s2, c2) = q[1].sin_cos();
        let (s3, c3) = q[2].sin_cos();
        let r = self.c.l2 + l * c3;
        let (w2, w3) = (qd[1], qd[2]);
        Matrix3::new(
            0.0,
            l * s3 * w3 * s2 - r * c2 * w2,
            -l * c3 * w3 * c2 + l * s3 * s2 * w2,
            0.0,
            -l * s3 * w3 * c2 - r * s2 * w2,
            -l * c3 * w3 * s2 - l * s3 * c2 * w2,
            0.0,
            0.0,
            l * s3 * w3,
        )
    }

    pub fn mass(&self, q: &Vector3<f64>) -> Matrix3<f64> {
        self.c.mass_matrix(&self.pi, q)
    }

    pub fn bias(&self, q: &Vector3<f64>, qd: &Vector3<f64>) -> Vector3<f64> {
        self.c.coriolis_qd(&self.pi, q, qd) + self.c.gravity(&self.pi, q)
    }
}

impl ArmDynamics for ClosedFormArm {
    fn dof(&self) -> usize {
        3
    }
    fn mass_matrix(&mut self, q: &DVector<f64>, d: &mut DMatrix<f64>) {
        d.copy_from(&self.mass(&Self::v3(q)));
    }
    fn nonlinear_effects(&mut self, q: &DVector<f64>, qd: &DVector<f64>, h: &mut DVector<f64>) {
        h.copy_from(&self.bias(&Self::v3(q), &Self::v3(qd)));
    }
    fn gravity(&mut self, q: &DVector<f64>, g: &mut DVector<f64>) {
        g.copy_from(&self.c.gravity(&self.pi, &Self::v3(q)));
    }
    fn tool_point(
        &mut self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        p: &mut Vector3<f64>,
        jv: &mut DMatrix<f64>,
        jv_dot_qd: &mut Vector3<f64>,
    ) {
        let (q, qd) = (Self::v3(q), Self::v3(qd));
        *p = self.c.tool_point(&q);
        jv.copy_from(&self.jv(&q));
        *jv_dot_qd = self.jv_dot(&q, &qd) * qd;
    }
    fn tool_jacobian_derivative(
        &mut self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        jv_dot: &mut DMatrix<f64>,
    ) {
        jv_dot.copy_from(&self.jv_dot(&Self::v3(q), &Self::v3(qd)));
    }
    fn num_base_params(&self) -> usize {
        5
    }
    fn base_regressor(
        &mut self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        qdd: &DVector<f64>,
        y: &mut DMatrix<f64>,
    ) {
        y.copy_from(
            &self
                .c
                .regressor(&Self::v3(q), &Self::v3(qd), &Self::v3(qdd)),
        );
    }
    fn base_params(&self) -> &[f64] {
        &self.pi
    }
    // The closed form has no tangent recursion: central differences of its exact
    // expressions (step 1e-6, truncation ~1e-12; τ̂ is quadratic in u, so exact there).
    fn base_torque_derivative(
        &mut self,
        params: &[f64],
        gravity: bool,
        q: &DVector<f64>,
        u: &DVector<f64>,
        w: &DVector<f64>,
        dq: &DVector<f64>,
        du: &DVector<f64>,
        tau: &mut DVector<f64>,
        dtau: &mut DVector<f64>,
    ) {
        let pi = nalgebra::Vector5::from_column_slice(params);
        let torque = |q: &Vector3<f64>, u: &Vector3<f64>| {
            let t = self.c.regressor(q, u, &Self::v3(w)) * pi;
            if gravity {
                t
            } else {
                t - self.c.regressor(q, &Vector3::zeros(), &Vector3::zeros()) * pi
            }
        };
        let (q, u, dq, du) = (Self::v3(q), Self::v3(u), Self::v3(dq), Self::v3(du));
        let h = 1e-6;
        tau.copy_from(&torque(&q, &u));
        dtau.copy_from(
            &((torque(&(q + dq * h), &(u + du * h)) - torque(&(q - dq * h), &(u - du * h)))
                / (2.0 * h)),
        );
    }
    // D̂ and ĝ in closed form; Ĉ(q, u)e_m = ¼(h(u + e_m) − h(u − e_m)) for the quadratic
    // velocity terms h(u) = Ĉ(q, u)u (exact up to rounding).
    fn base_mass_coriolis_gravity(
        &mut self,
        params: &[f64],
        q: &DVector<f64>,
        u: &DVector<f64>,
        d: &mut DMatrix<f64>,
        c: &mut DMatrix<f64>,
        g: &mut DVector<f64>,
        tool: Option<hfpc_dynamics::ToolKinematicsOut<'_>>,
    ) {
        if let Some(t) = tool {
            self.tool_point(q, u, t.p, t.jv, t.jv_dot_qd);
            self.tool_jacobian_derivative(q, u, t.jv_dot);
        }
        let pi: [f64; 5] = params.try_into().expect("five base parameters");
        let (q, u) = (Self::v3(q), Self::v3(u));
        d.copy_from(&self.c.mass_matrix(&pi, &q));
        g.copy_from(&self.c.gravity(&pi, &q));
        for m in 0..3 {
            let e = Vector3::ith(m, 1.0);
            let col = (self.c.coriolis_qd(&pi, &q, &(u + e))
                - self.c.coriolis_qd(&pi, &q, &(u - e)))
                * 0.25;
            c.set_column(m, &col);
        }
    }
    fn tool_acceleration_derivative(
        &mut self,
        q: &DVector<f64>,
        u: &DVector<f64>,
        dq: &DVector<f64>,
        du: &DVector<f64>,
        acc: &mut Vector3<f64>,
        dacc: &mut Vector3<f64>,
    ) {
        let accel = |q: &Vector3<f64>, u: &Vector3<f64>| self.jv_dot(q, u) * u;
        let (q, u, dq, du) = (Self::v3(q), Self::v3(u), Self::v3(dq), Self::v3(du));
        let h = 1e-6;
        *acc = accel(&q, &u);
        *dacc =
            (accel(&(q + dq * h), &(u + du * h)) - accel(&(q - dq * h), &(u - du * h))) / (2.0 * h);
    }
}

/// A file of the repository (this crate lives two levels below its root).
pub fn repo_path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

/// The sections of config/paper.toml the control law reads. The deployment loader (with
/// `--set` overrides and validation) lives above this crate; here the sections are taken as
/// they are written, which is what the paper's experiment uses.
#[derive(Debug, Clone, serde::Deserialize)]
pub struct PaperSections {
    pub motors: Vec<MotorConfig>,
    pub task: TaskConfig,
    pub controller: ControllerConfig,
    #[serde(default)]
    pub adaptation: AdaptationConfig,
}

impl PaperSections {
    /// The paper's controller on `model` (no actuation delay, as config/paper.toml).
    pub fn adaptive_controller(
        &self,
        model: Box<dyn ArmDynamics + Send>,
    ) -> Result<AdaptiveController, ControlError> {
        let plane =
            Plane::new(self.task.plane_normal, self.task.plane_offset).ok_or_else(|| {
                ControlError::config("task.plane_normal", "must be finite and nonzero")
            })?;
        let frame = ComplianceFrame::new(&plane, Vector3::from(self.task.triangle_centroid_m));
        AdaptiveController::new(
            model,
            frame,
            &self.controller,
            &self.motors,
            self.task.desired_force_n,
        )
    }
}

/// The sections of config/paper.toml.
pub fn paper_config() -> PaperSections {
    let text = std::fs::read_to_string(repo_path("config/paper.toml")).expect("config/paper.toml");
    toml::from_str(&text).expect("config/paper.toml parses")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobians_match_finite_differences() {
        let arm = ClosedFormArm::new();
        let q = Vector3::new(0.34, -2.67, 0.62);
        let qd = Vector3::new(0.1, 0.7, -0.4);
        let h = 1e-6;
        for k in 0..3 {
            let mut dq = Vector3::zeros();
            dq[k] = h;
            let col = (arm.c.tool_point(&(q + dq)) - arm.c.tool_point(&(q - dq))) / (2.0 * h);
            assert!((col - arm.jv(&q).column(k)).norm() < 1e-8);
        }
        let jd = (arm.jv(&(q + qd * h)) - arm.jv(&(q - qd * h))) / (2.0 * h);
        assert!((jd - arm.jv_dot(&q, &qd)).norm() < 1e-8);
    }
}
