//! [`Arm`]: the generic-model implementation of [`ArmDynamics`] for one tool frame.

use std::path::Path;

use nalgebra::{DMatrix, DVector, Vector3};

use super::arm::{ArmDynamics, ToolKinematicsOut, ToolPointOut};
use super::base_params::{BaseParameters, NamedBaseParameters};
use super::coriolis::mass_coriolis_gravity;
use super::crba;
use super::data::Data;
use super::derivatives::{
    bias_frame_acceleration_rate, frame_acceleration_directional_derivative,
    rnea_directional_derivative, rnea_frame_acceleration_directional_derivative,
};
use super::jacobian::frame_jacobian_time_variation_from_data;
use super::kinematics::{
    forward_kinematics_velocity, frame_body_velocity_world, frame_placement,
    world_motions_from_body_velocities,
};
use super::regressor::joint_torque_regressor_columns;
use hfpc_model::{load_urdf, FrameId, Inertia, JointLock, Model, ModelError, NamedBaseParamsSpec};

/// A robot model with its workspace, a tool frame and base parameters (named when a
/// base-parameter file is given, else the numeric set of [`BaseParameters`]).
#[derive(Debug, Clone)]
pub struct Arm {
    model: Model,
    data: Data,
    tool: FrameId,
    /// The tool body and its ancestors, ascending: the columns of the tool Jacobian that can
    /// be nonzero.
    tool_chain: Vec<usize>,
    base: BaseParameters,
    named: Option<NamedBaseParameters>,
    values: Vec<f64>,
    jdot: DMatrix<f64>,
    y_b: DMatrix<f64>,
    /// Body inertias of the standard parameters behind the last base parameters given to
    /// `base_torque_derivative` (independent columns `T⁻¹π`, the others zero), and those
    /// parameters' bit patterns.
    est_inertias: Vec<Inertia>,
    est_params: Vec<u64>,
    est_valid: bool,
    phi_ind: DVector<f64>,
}

impl Arm {
    /// Builds an arm from a model. `tool_frame`: a link or joint name (default: `tool_tip` if
    /// present, else the last link). `named`: an optional named base-parameter spec.
    pub fn new(
        model: Model,
        tool_frame: Option<&str>,
        named: Option<&NamedBaseParamsSpec>,
    ) -> Result<Self, ModelError> {
        let tool = match tool_frame {
            Some(name) => model.frame_id(name)?,
            None => model.default_tool_frame()?,
        };
        let base = BaseParameters::compute_default(&model);
        let named = named
            .map(|spec| NamedBaseParameters::new(&model, spec, &base))
            .transpose()?;
        let values = match &named {
            Some(nb) => nb.values.as_slice().to_vec(),
            None => base.values.as_slice().to_vec(),
        };
        let n = model.nv();
        let r = base.len();
        let mut tool_chain = Vec::new();
        let mut k = model.frames[tool].body;
        while let Some(b) = k {
            tool_chain.push(b);
            k = model.joints[b].parent;
        }
        tool_chain.sort_unstable();
        Ok(Self {
            tool_chain,
            data: Data::new(&model),
            tool,
            jdot: DMatrix::zeros(6, n),
            y_b: DMatrix::zeros(n, r),
            est_inertias: vec![Inertia::ZERO; n],
            est_params: vec![0; r],
            est_valid: false,
            phi_ind: DVector::zeros(r),
            base,
            named,
            values,
            model,
        })
    }

    /// Loads `urdf`, locks joints, and reads an optional named base-parameter file.
    ///
    /// ```no_run
    /// use hfpc_dynamics::{Arm, ArmDynamics};
    /// let arm = Arm::from_files(
    ///     "config/robots/paper4dof.urdf".as_ref(),
    ///     &["joint4=0".parse().unwrap()],
    ///     Some("tool_tip"),
    ///     Some("config/robots/paper4dof.base_params.toml".as_ref()),
    /// ).unwrap();
    /// assert_eq!(arm.dof(), 3);
    /// assert_eq!(arm.num_base_params(), 5);
    /// ```
    pub fn from_files(
        urdf: &Path,
        locks: &[JointLock],
        tool_frame: Option<&str>,
        base_params: Option<&Path>,
    ) -> Result<Self, ModelError> {
        let model = load_urdf(urdf, locks)?;
        let spec = base_params
            .map(|p| NamedBaseParamsSpec::load(p, &model))
            .transpose()?;
        Self::new(model, tool_frame, spec.as_ref())
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The workspace (for calling the algorithms of [`crate`] directly).
    pub fn data_mut(&mut self) -> &mut Data {
        &mut self.data
    }

    /// The model and its workspace together.
    pub fn parts_mut(&mut self) -> (&Model, &mut Data) {
        (&self.model, &mut self.data)
    }

    /// The tool frame.
    pub fn tool_frame(&self) -> FrameId {
        self.tool
    }

    /// The numeric base-parameter reduction.
    pub fn numeric_base(&self) -> &BaseParameters {
        &self.base
    }

    /// The named base parameters, if a file was given.
    pub fn named_base(&self) -> Option<&NamedBaseParameters> {
        self.named.as_ref()
    }

    /// Body inertias whose standard parameters give `Y φ = Y_b params` at every state:
    /// φ_independent = T⁻¹ params (named) or params, every other standard parameter zero.
    fn update_estimated_inertias(&mut self, params: &[f64]) {
        assert_eq!(
            params.len(),
            self.base.len(),
            "one value per base parameter"
        );
        if self.est_valid
            && params
                .iter()
                .zip(&self.est_params)
                .all(|(a, b)| a.to_bits() == *b)
        {
            return;
        }
        match &self.named {
            Some(nb) => {
                for r in 0..params.len() {
                    let mut s = 0.0;
                    for (c, p) in params.iter().enumerate() {
                        s += nb.t_inv[(r, c)] * p;
                    }
                    self.phi_ind[r] = s;
                }
            }
            None => self.phi_ind.copy_from_slice(params),
        }
        // `independent` is ascending: walk it body by body.
        let mut next = 0;
        for (i, inertia) in self.est_inertias.iter_mut().enumerate() {
            let mut p = [0.0; 10];
            while let Some(&c) = self.base.independent.get(next) {
                if c / 10 != i {
                    break;
                }
                p[c % 10] = self.phi_ind[next];
                next += 1;
            }
            *inertia = Inertia::from_params(&p);
        }
        for (k, p) in self.est_params.iter_mut().zip(params) {
            *k = p.to_bits();
        }
        self.est_valid = true;
    }

    /// p, J_v and J̇_v q̇ of the tool from the world placements, the world joint axes `s_w`,
    /// their rates `sdot_w` and the world velocity `v_w` of the tool's chain: the linear rows
    /// of frame_jacobian_from_data and of J̇ q̇ from frame_jacobian_time_variation_from_data,
    /// written directly: the same operations per column, and J̇ q̇ summed over the columns in
    /// ascending order as a matrix–vector product does (the columns off the tool's chain are
    /// zero). The columns `jd` of J̇_v are computed on the way: into `jv_dot` if given.
    fn tool_point_from_world_axes(
        &self,
        qd: &DVector<f64>,
        p: &mut Vector3<f64>,
        jv: &mut DMatrix<f64>,
        jv_dot_qd: &mut Vector3<f64>,
        mut jv_dot: Option<&mut DMatrix<f64>>,
    ) {
        let tool_p = frame_placement(&self.model, &self.data, self.tool).trans;
        let pd =
            frame_body_velocity_world(&self.model, &self.data, self.tool).point_velocity(&tool_p);
        *p = tool_p;
        assert_eq!(jv.nrows(), 3, "J_v has 3 rows");
        // Column-major 3×n: column k at 3k.
        let jv = jv.as_mut_slice();
        jv.fill(0.0);
        if let Some(jd) = jv_dot.as_deref_mut() {
            assert_eq!(jd.shape(), (3, self.model.nv()), "J̇_v is 3×n");
            super::data::zero(jd);
        }
        let mut acc: Option<Vector3<f64>> = None;
        for &k in &self.tool_chain {
            let s = self.data.s_w[k];
            let sd = self.data.sdot_w[k];
            let lin = s.point_velocity(&tool_p);
            jv[3 * k..3 * k + 3].copy_from_slice(lin.as_slice());
            let jd = sd.lin + sd.ang.cross(&tool_p) + s.ang.cross(&pd);
            if let Some(m) = jv_dot.as_deref_mut() {
                m.as_mut_slice()[3 * k..3 * k + 3].copy_from_slice(jd.as_slice());
            }
            let term = jd * qd[k];
            acc = Some(match acc {
                Some(a) => term + a,
                None => term,
            });
        }
        *jv_dot_qd = acc.unwrap_or_else(Vector3::zeros);
    }

    /// Names of the regressor's columns.
    pub fn base_param_names(&self) -> Vec<String> {
        match &self.named {
            Some(nb) => nb.names.clone(),
            None => self.base.names.clone(),
        }
    }
}

impl ArmDynamics for Arm {
    fn dof(&self) -> usize {
        self.model.nv()
    }

    fn mass_matrix(&mut self, q: &DVector<f64>, d: &mut DMatrix<f64>) {
        d.copy_from(crba(&self.model, &mut self.data, q));
    }

    fn nonlinear_effects(&mut self, q: &DVector<f64>, qd: &DVector<f64>, h: &mut DVector<f64>) {
        h.copy_from(super::nonlinear_effects(&self.model, &mut self.data, q, qd));
    }

    fn gravity(&mut self, q: &DVector<f64>, g: &mut DVector<f64>) {
        g.copy_from(super::compute_generalized_gravity(
            &self.model,
            &mut self.data,
            q,
        ));
    }

    fn tool_point(
        &mut self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        p: &mut Vector3<f64>,
        jv: &mut DMatrix<f64>,
        jv_dot_qd: &mut Vector3<f64>,
    ) {
        forward_kinematics_velocity(&self.model, &mut self.data, q, qd);
        self.tool_point_from_world_axes(qd, p, jv, jv_dot_qd, None);
    }

    fn mass_nonlinear_tool(
        &mut self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        d: &mut DMatrix<f64>,
        h: &mut DVector<f64>,
        tool: Option<ToolPointOut<'_>>,
    ) {
        // Plain slice copies (the shapes are n×n and n).
        d.as_mut_slice()
            .copy_from_slice(crba(&self.model, &mut self.data, q).as_slice());
        h.as_mut_slice().copy_from_slice(
            super::nonlinear_effects(&self.model, &mut self.data, q, qd).as_slice(),
        );
        if let Some(t) = tool {
            // The Newton–Euler forward pass of h left the body velocities of (q, q̇) in
            // `data.v` and the placements of q in `data.o_m_i`: only the world axes of the
            // tool's chain remain to be computed (not the velocity recursion again).
            world_motions_from_body_velocities(&self.model, &mut self.data, &self.tool_chain);
            self.tool_point_from_world_axes(qd, t.p, t.jv, t.jv_dot_qd, None);
        }
    }

    fn tool_jacobian_derivative(
        &mut self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        jv_dot: &mut DMatrix<f64>,
    ) {
        forward_kinematics_velocity(&self.model, &mut self.data, q, qd);
        frame_jacobian_time_variation_from_data(&self.model, &self.data, self.tool, &mut self.jdot);
        jv_dot.copy_from(&self.jdot.rows(0, 3));
    }

    fn num_base_params(&self) -> usize {
        self.base.len()
    }

    fn base_regressor(
        &mut self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        qdd: &DVector<f64>,
        y: &mut DMatrix<f64>,
    ) {
        // Only the independent columns Y[:, independent] are computed (bit for bit the entries
        // of the full regressor, see joint_torque_regressor_columns).
        joint_torque_regressor_columns(
            &self.model,
            &mut self.data,
            q,
            qd,
            qdd,
            &self.base.independent,
            &mut self.y_b,
        );
        match &self.named {
            Some(nb) => y.gemm(1.0, &self.y_b, &nb.t_inv, 0.0),
            None => y.copy_from(&self.y_b),
        }
    }

    fn base_params(&self) -> &[f64] {
        &self.values
    }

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
        self.update_estimated_inertias(params);
        rnea_directional_derivative(
            &self.model,
            &mut self.data,
            &self.est_inertias,
            gravity,
            q,
            u,
            w,
            dq,
            du,
            tau,
            dtau,
        );
    }

    fn base_torque_tool_acceleration_derivative(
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
        acc: &mut Vector3<f64>,
        dacc: &mut Vector3<f64>,
    ) {
        self.update_estimated_inertias(params);
        // Along the flow at w = 0 (the controller's ĥ̇ and d/dt(J̇_v q̇)) the pass specialised
        // to it: the same values up to rounding, three transforms fewer per body.
        let (a, da) = if dq == u && w.iter().all(|wi| *wi == 0.0) {
            bias_frame_acceleration_rate(
                &self.model,
                &mut self.data,
                &self.est_inertias,
                gravity,
                q,
                u,
                du,
                self.tool,
                tau,
                dtau,
            )
        } else {
            rnea_frame_acceleration_directional_derivative(
                &self.model,
                &mut self.data,
                &self.est_inertias,
                gravity,
                q,
                u,
                w,
                dq,
                du,
                self.tool,
                tau,
                dtau,
            )
        };
        *acc = a;
        *dacc = da;
    }

    fn base_mass_coriolis_gravity(
        &mut self,
        params: &[f64],
        q: &DVector<f64>,
        u: &DVector<f64>,
        d: &mut DMatrix<f64>,
        c: &mut DMatrix<f64>,
        g: &mut DVector<f64>,
        tool: Option<ToolKinematicsOut<'_>>,
    ) {
        self.update_estimated_inertias(params);
        mass_coriolis_gravity(&self.model, &mut self.data, &self.est_inertias, q, u);
        d.as_mut_slice().copy_from_slice(self.data.m.as_slice());
        c.as_mut_slice()
            .copy_from_slice(self.data.coriolis.as_slice());
        g.as_mut_slice().copy_from_slice(self.data.tau.as_slice());
        if let Some(t) = tool {
            // The pass left the placements, world axes, their rates and the world velocities of
            // (q, u) in `data`: the tool's kinematics need nothing more.
            self.tool_point_from_world_axes(u, t.p, t.jv, t.jv_dot_qd, Some(t.jv_dot));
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
        let (a, da) = frame_acceleration_directional_derivative(
            &self.model,
            &mut self.data,
            q,
            u,
            dq,
            du,
            self.tool,
        );
        *acc = a;
        *dacc = da;
    }
}

#[cfg(test)]
mod tests {
    use super::super::jacobian::frame_jacobian_from_data;
    use super::*;

    /// The robots of the tool-point tests (URDF in config/robots/, joint locks).
    fn tool_robots() -> [(&'static str, Vec<JointLock>); 3] {
        [
            ("paper4dof.urdf", vec!["joint4=0".parse().unwrap()]),
            ("arm7dof.urdf", vec![]),
            ("panda.urdf", vec![]),
        ]
    }

    fn load(urdf: &str, locks: &[JointLock]) -> Arm {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/robots");
        Arm::from_files(
            Path::new(&format!("{root}/{urdf}")),
            locks,
            Some("tool_tip"),
            None,
        )
        .unwrap()
    }

    /// State k of the fixed sequence the equality tests walk (q within ±2, q̇ within ±3).
    fn state(n: usize, k: usize) -> (DVector<f64>, DVector<f64>) {
        let t = k as f64;
        (
            DVector::from_fn(n, |j, _| (0.7 * t + 1.3 * j as f64).sin() * 2.0),
            DVector::from_fn(n, |j, _| (0.4 * t - 0.9 * j as f64).cos() * 3.0),
        )
    }

    /// `tool_point` gives bit for bit the linear rows of the frame Jacobian and the product
    /// J̇_v q̇ of the full matrices.
    #[test]
    fn tool_point_equals_the_full_jacobians() {
        for (urdf, locks) in tool_robots() {
            let mut arm = load(urdf, &locks);
            let n = arm.dof();
            let q = DVector::from_fn(n, |j, _| 0.3 + 0.25 * j as f64);
            let qd = DVector::from_fn(n, |j, _| 0.7 - 0.3 * j as f64);
            let (mut p, mut jv, mut jdq) =
                (Vector3::zeros(), DMatrix::zeros(3, n), Vector3::zeros());
            arm.tool_point(&q, &qd, &mut p, &mut jv, &mut jdq);
            let tool = arm.tool_frame();
            let (model, data) = arm.parts_mut();
            forward_kinematics_velocity(model, data, &q, &qd);
            let mut j = DMatrix::zeros(6, n);
            frame_jacobian_from_data(model, data, tool, &mut j);
            let mut jd = DMatrix::zeros(6, n);
            frame_jacobian_time_variation_from_data(model, data, tool, &mut jd);
            let mut expect = Vector3::zeros();
            expect.gemv(1.0, &jd.rows(0, 3), &qd, 0.0);
            assert_eq!(jv, j.rows(0, 3).into_owned(), "{urdf}");
            assert_eq!(jdq, expect, "{urdf}");
            assert_eq!(p, frame_placement(model, data, tool).trans);
        }
    }

    /// The tool's kinematics from `base_mass_coriolis_gravity` are bit for bit those of
    /// `tool_point` and `tool_jacobian_derivative`, and its D̂, Ĉ, ĝ with the true base
    /// parameters equal the model's D, C and g (the estimated inertias φ = T⁻¹π reproduce the
    /// true model's dynamics, not its inertias).
    #[test]
    fn lagrangian_terms_with_the_tool_equal_the_separate_calls() {
        for (urdf, locks) in tool_robots() {
            let (mut fused, mut separate) = (load(urdf, &locks), load(urdf, &locks));
            let n = fused.dof();
            let pi = fused.base_params().to_vec();
            for k in 0..20 {
                let (q, qd) = state(n, k);
                let (mut d, mut c, mut g) = (
                    DMatrix::zeros(n, n),
                    DMatrix::zeros(n, n),
                    DVector::zeros(n),
                );
                let (mut p, mut jv, mut jdq, mut jd) = (
                    Vector3::zeros(),
                    DMatrix::zeros(3, n),
                    Vector3::zeros(),
                    DMatrix::zeros(3, n),
                );
                fused.base_mass_coriolis_gravity(
                    &pi,
                    &q,
                    &qd,
                    &mut d,
                    &mut c,
                    &mut g,
                    Some(ToolKinematicsOut {
                        p: &mut p,
                        jv: &mut jv,
                        jv_dot_qd: &mut jdq,
                        jv_dot: &mut jd,
                    }),
                );
                let (mut p0, mut jv0, mut jdq0, mut jd0) = (
                    Vector3::zeros(),
                    DMatrix::zeros(3, n),
                    Vector3::zeros(),
                    DMatrix::zeros(3, n),
                );
                separate.tool_point(&q, &qd, &mut p0, &mut jv0, &mut jdq0);
                separate.tool_jacobian_derivative(&q, &qd, &mut jd0);
                assert_eq!(
                    (p, &jv, jdq, &jd),
                    (p0, &jv0, jdq0, &jd0),
                    "{urdf} state {k}"
                );
                let (mut d0, mut h0, mut g0) =
                    (DMatrix::zeros(n, n), DVector::zeros(n), DVector::zeros(n));
                separate.mass_matrix(&q, &mut d0);
                separate.nonlinear_effects(&q, &qd, &mut h0);
                separate.gravity(&q, &mut g0);
                let h = &c * &qd + &g;
                let tol = |x: &DMatrix<f64>| 1e-9 * x.amax().max(1.0);
                assert!((&d - &d0).amax() <= tol(&d0), "{urdf} D̂ state {k}");
                assert!(
                    (&g - &g0).amax() <= 1e-9 * g0.amax().max(1.0),
                    "{urdf} ĝ state {k}"
                );
                assert!(
                    (&h - &h0).amax() <= 1e-9 * h0.amax().max(1.0),
                    "{urdf} ĥ state {k}"
                );
            }
        }
    }

    /// `mass_nonlinear_tool` (the tool point from RNEA's body velocities) gives bit for bit
    /// what `mass_matrix`, `nonlinear_effects` and `tool_point` give one by one, also when
    /// the placements are cached from an earlier call at the same q.
    #[test]
    fn mass_nonlinear_tool_equals_the_separate_calls() {
        for (urdf, locks) in tool_robots() {
            let (mut fused, mut separate) = (load(urdf, &locks), load(urdf, &locks));
            let n = fused.dof();
            for k in 0..20 {
                let (q, qd) = state(n, k);
                let (mut d, mut h) = (DMatrix::zeros(n, n), DVector::zeros(n));
                let (mut p, mut jv, mut jdq) =
                    (Vector3::zeros(), DMatrix::zeros(3, n), Vector3::zeros());
                fused.mass_nonlinear_tool(
                    &q,
                    &qd,
                    &mut d,
                    &mut h,
                    Some(ToolPointOut {
                        p: &mut p,
                        jv: &mut jv,
                        jv_dot_qd: &mut jdq,
                    }),
                );
                let (mut d0, mut h0) = (DMatrix::zeros(n, n), DVector::zeros(n));
                let (mut p0, mut jv0, mut jdq0) =
                    (Vector3::zeros(), DMatrix::zeros(3, n), Vector3::zeros());
                separate.mass_matrix(&q, &mut d0);
                separate.nonlinear_effects(&q, &qd, &mut h0);
                separate.tool_point(&q, &qd, &mut p0, &mut jv0, &mut jdq0);
                assert_eq!(d, d0, "{urdf} state {k}");
                assert_eq!(h, h0, "{urdf} state {k}");
                assert_eq!(p, p0, "{urdf} state {k}");
                assert_eq!(jv, jv0, "{urdf} state {k}");
                assert_eq!(jdq, jdq0, "{urdf} state {k}");
                // Without the tool: D and h alone.
                let (mut d1, mut h1) = (DMatrix::zeros(n, n), DVector::zeros(n));
                fused.mass_nonlinear_tool(&q, &qd, &mut d1, &mut h1, None);
                assert_eq!((d1, h1), (d0, h0), "{urdf} state {k}");
            }
        }
    }
}
