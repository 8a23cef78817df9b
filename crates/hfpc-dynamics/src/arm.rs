//! The joint-space interface that the plant, the controllers and the estimator use.
//!
//! It is deliberately small: everything the paper's equations need of the arm, for one tool
//! point, with `n = dof()` active joints. Implementations keep their own scratch buffers so that
//! no call allocates (hence `&mut self`). All quantities are SI; vectors are in the world frame.

use nalgebra::{DMatrix, DVector, Vector3};

/// Where [`ArmDynamics::mass_nonlinear_tool`] writes the tool point: the outputs of
/// [`ArmDynamics::tool_point`].
#[derive(Debug)]
pub struct ToolPointOut<'a> {
    /// Tool point p(q) (world).
    pub p: &'a mut Vector3<f64>,
    /// Linear Jacobian J_v(q) (3×n, world axes).
    pub jv: &'a mut DMatrix<f64>,
    /// J̇_v(q, q̇) q̇ (world axes).
    pub jv_dot_qd: &'a mut Vector3<f64>,
}

/// Where [`ArmDynamics::base_mass_coriolis_gravity`] writes the tool's kinematics: the outputs
/// of [`ArmDynamics::tool_point`] and of [`ArmDynamics::tool_jacobian_derivative`].
#[derive(Debug)]
pub struct ToolKinematicsOut<'a> {
    /// Tool point p(q) (world).
    pub p: &'a mut Vector3<f64>,
    /// Linear Jacobian J_v(q) (3×n, world axes).
    pub jv: &'a mut DMatrix<f64>,
    /// J̇_v(q, q̇) q̇ (world axes).
    pub jv_dot_qd: &'a mut Vector3<f64>,
    /// J̇_v(q, q̇) (3×n, world axes).
    pub jv_dot: &'a mut DMatrix<f64>,
}

/// What the plant, controllers and estimator need to know of an arm.
///
/// Shapes: `q`, `qd`, `qdd` have length `n`; `d` is n×n; `jv`, `jv_dot` are 3×n;
/// `y` is n×p with `p = num_base_params()`.
pub trait ArmDynamics {
    /// Number of active (not locked, not fixed) joints `n`.
    fn dof(&self) -> usize;

    /// Joint-space inertia matrix D(q) (paper eq. 1).
    fn mass_matrix(&mut self, q: &DVector<f64>, d: &mut DMatrix<f64>);

    /// Nonlinear effects h(q, q̇) = B(q, q̇)q̇ + g(q) (paper eq. 1: Coriolis, centrifugal, gravity).
    fn nonlinear_effects(&mut self, q: &DVector<f64>, qd: &DVector<f64>, h: &mut DVector<f64>);

    /// Gravity torques g(q).
    fn gravity(&mut self, q: &DVector<f64>, g: &mut DVector<f64>);

    /// Tool point: position p(q), linear Jacobian J_v(q) (3×n, world axes) and the classical
    /// acceleration of the tool point at q̈ = 0, J̇_v(q, q̇) q̇.
    fn tool_point(
        &mut self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        p: &mut Vector3<f64>,
        jv: &mut DMatrix<f64>,
        jv_dot_qd: &mut Vector3<f64>,
    );

    /// D(q) and h(q, q̇) and, if `tool` is given, the tool point at the same state: the values
    /// of [`Self::mass_matrix`], [`Self::nonlinear_effects`] and [`Self::tool_point`], in one
    /// call so that an implementation can share the work of one state between them (the
    /// joint placements, the body velocities of the Newton–Euler forward pass). The plant
    /// evaluates all three at every RK4 stage.
    fn mass_nonlinear_tool(
        &mut self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        d: &mut DMatrix<f64>,
        h: &mut DVector<f64>,
        tool: Option<ToolPointOut<'_>>,
    ) {
        self.mass_matrix(q, d);
        self.nonlinear_effects(q, qd, h);
        if let Some(t) = tool {
            self.tool_point(q, qd, t.p, t.jv, t.jv_dot_qd);
        }
    }

    /// Time derivative of the tool point's linear Jacobian, J̇_v(q, q̇) (3×n).
    fn tool_jacobian_derivative(
        &mut self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        jv_dot: &mut DMatrix<f64>,
    );

    /// Number of base inertial parameters `p`.
    fn num_base_params(&self) -> usize;

    /// Base-parameter regressor: D(q)q̈ + B(q,q̇)q̇ + g(q) = Y_b(q, q̇, q̈) π (paper eq. 2).
    fn base_regressor(
        &mut self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        qdd: &DVector<f64>,
        y: &mut DMatrix<f64>,
    );

    /// The true base parameters π of this model (same order as the regressor's columns).
    fn base_params(&self) -> &[f64];

    /// Torques of the model with base parameters `params`, τ̂ = Y_b(q, u, w) `params` (the
    /// gravity term only if `gravity`), into `tau`, and their derivative along the direction
    /// (δq, δu) with w held, into `dtau` — e.g. the time derivative along the flow
    /// (δq, δu) = (q̇, q̈), or the partial in u along δu with δq = 0.
    #[allow(clippy::too_many_arguments)]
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
    );

    /// [`Self::base_torque_derivative`] and [`Self::tool_acceleration_derivative`] at the same
    /// (q, u, δq, δu) (the torques with w, the tool's acceleration at w = 0), in one call so
    /// that an implementation can share their common velocity recursion. Returns what the two
    /// calls write into (`tau`, `dtau`) and (`acc`, `dacc`).
    #[allow(clippy::too_many_arguments)]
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
        self.base_torque_derivative(params, gravity, q, u, w, dq, du, tau, dtau);
        self.tool_acceleration_derivative(q, u, dq, du, acc, dacc);
    }

    /// The terms of the Lagrangian form of the model with base parameters `params`,
    /// Y_b(q, u, w) `params` = D̂(q)w + Ĉ(q, u)u + ĝ(q): D̂ into `d` (n×n, symmetric), the
    /// Christoffel Coriolis matrix Ĉ(q, u) into `c` (n×n) and ĝ into `g`. Being the
    /// Christoffel factorisation, Ĉ also gives the rate of D̂ along u, D̂̇ = Ĉ + Ĉᵀ, and the
    /// partials of the velocity terms, ∂(Ĉ(q, u)u)/∂u = 2Ĉ(q, u). If `tool` is given, the
    /// tool's kinematics at (q, u) too, in the same call: one state's forward kinematics serves
    /// both (the controller needs all of them at the measured state).
    #[allow(clippy::too_many_arguments)]
    fn base_mass_coriolis_gravity(
        &mut self,
        params: &[f64],
        q: &DVector<f64>,
        u: &DVector<f64>,
        d: &mut DMatrix<f64>,
        c: &mut DMatrix<f64>,
        g: &mut DVector<f64>,
        tool: Option<ToolKinematicsOut<'_>>,
    );

    /// The tool point's acceleration at zero joint acceleration, J̇_v(q, u) u (world axes), into
    /// `acc`, and its derivative along (δq, δu), into `dacc`: along the flow (q̇, q̈) this is
    /// J̈_v q̇ + J̇_v q̈.
    #[allow(clippy::too_many_arguments)]
    fn tool_acceleration_derivative(
        &mut self,
        q: &DVector<f64>,
        u: &DVector<f64>,
        dq: &DVector<f64>,
        du: &DVector<f64>,
        acc: &mut Vector3<f64>,
        dacc: &mut Vector3<f64>,
    );
}
