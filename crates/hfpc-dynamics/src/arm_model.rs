//! [`Arm`]: the generic-model implementation of [`ArmDynamics`] for one tool frame.

use std::path::Path;

use nalgebra::{DMatrix, DVector, Vector3};

use super::arm::ArmDynamics;
use super::base_params::{BaseParameters, NamedBaseParameters};
use super::crba;
use super::data::Data;
use super::jacobian::{frame_jacobian_from_data, frame_jacobian_time_variation_from_data};
use super::kinematics::{forward_kinematics_velocity, frame_placement};
use super::regressor::joint_torque_regressor_columns;
use hfpc_model::{load_urdf, FrameId, JointLock, Model, ModelError, NamedBaseParamsSpec};

/// A robot model with its workspace, a tool frame and base parameters (named when a
/// base-parameter file is given, else the numeric set of [`BaseParameters`]).
#[derive(Debug, Clone)]
pub struct Arm {
    model: Model,
    data: Data,
    tool: FrameId,
    base: BaseParameters,
    named: Option<NamedBaseParameters>,
    values: Vec<f64>,
    jac: DMatrix<f64>,
    jdot: DMatrix<f64>,
    y_b: DMatrix<f64>,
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
        Ok(Self {
            data: Data::new(&model),
            tool,
            jac: DMatrix::zeros(6, n),
            jdot: DMatrix::zeros(6, n),
            y_b: DMatrix::zeros(n, r),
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
        *p = frame_placement(&self.model, &self.data, self.tool).trans;
        frame_jacobian_from_data(&self.model, &self.data, self.tool, &mut self.jac);
        jv.copy_from(&self.jac.rows(0, 3));
        frame_jacobian_time_variation_from_data(&self.model, &self.data, self.tool, &mut self.jdot);
        jv_dot_qd.gemv(1.0, &self.jdot.rows(0, 3), qd, 0.0);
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
}
