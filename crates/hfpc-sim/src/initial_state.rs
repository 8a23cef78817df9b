//! The start of the task (spec §4): tool on the surface at a given point (default vertex A),
//! at rest, currents at the static equilibrium of the true robot.
//!
//! - Target point p*: the surface point; on the compliant contact pressed in by f_d/k along −n
//!   (so λ = −kφ = f_d at rest).
//! - Inverse kinematics: damped least squares on the tool point,
//!   Δq = J_vᵀ(J_vJ_vᵀ + μ²I)⁻¹(p* − p), μ² = 0.1|p* − p|² (→ Newton as the residual vanishes),
//!   each step scaled to |Δq|∞ ≤ 0.2. The branch is the one the seed lies in: the seed is
//!   explicit ([`InitialStateOptions::ik_seed`], config `plant.ik_seed`); without one, the
//!   midpoint of the joint limits is used (for paper4dof (0.35, 0, 1.55): elbow branch
//!   0.1 < q3 < arccos(−l2/L)), or zeros without limits. The solution is checked against
//!   the limits when they are known.
//! - Currents: N K_T i(0) = g(q0) − J_vᵀ n f (f = f_d with contact, 0 without; g = 0 with
//!   gravity off), i.e. i(0) = (g(q0) − J_vᵀn f_d)/(N K_T) (spec §4); the voltages that hold
//!   it at rest are u = R i(0).

use super::{Contact, ContactLaw, Motor, PlantError};
use hfpc_dynamics::ArmDynamics;
use hfpc_model::Model;
use hfpc_task::TaskConfig;
use hfpc_task::{TaskError, Triangle};
use nalgebra::{DMatrix, DVector, Vector2, Vector3};

/// How to choose the start.
#[derive(Debug, Clone, PartialEq)]
pub struct InitialStateOptions {
    /// Start point on the surface, in-plane about C0 (m); `None` = vertex A.
    pub point_in_plane_m: Option<Vector2<f64>>,
    /// IK seed (selects the branch); `None` = midpoint of `joint_limits`, or zeros.
    pub ik_seed: Option<Vec<f64>>,
    /// Joint limits (lower, upper) the solution must satisfy; `None` = unchecked.
    pub joint_limits: Option<(Vec<f64>, Vec<f64>)>,
    /// Include gravity in the equilibrium currents.
    pub gravity: bool,
    /// IK tolerance on |p(q) − p*| (m). Iteration also stops at the round-off floor (no
    /// further decrease once below 1e-12 m). On the rigid contact a residual φ gives an
    /// initial force error ω²φ/(J_nD⁻¹J_nᵀ) (≈ 0.4 N per nm at ω = 200 rad/s).
    pub tolerance_m: f64,
    /// IK iteration limit.
    pub max_iterations: usize,
}

impl Default for InitialStateOptions {
    fn default() -> Self {
        InitialStateOptions {
            point_in_plane_m: None,
            ik_seed: None,
            joint_limits: None,
            gravity: true,
            tolerance_m: 1e-15,
            max_iterations: 200,
        }
    }
}

impl InitialStateOptions {
    /// Take the joint limits of a URDF model (its moving joints, in order).
    pub fn with_limits_of(mut self, model: &Model) -> InitialStateOptions {
        let lower = model.joints.iter().map(|j| j.lower).collect();
        let upper = model.joints.iter().map(|j| j.upper).collect();
        self.joint_limits = Some((lower, upper));
        self
    }
}

/// The computed start.
#[derive(Debug, Clone, PartialEq)]
pub struct InitialState {
    /// q0.
    pub q: DVector<f64>,
    /// q̇0 = 0.
    pub qd: DVector<f64>,
    /// i(0) (A).
    pub current_a: DVector<f64>,
    /// Voltages holding the equilibrium, u = R i(0) (V).
    pub voltages_v: DVector<f64>,
    /// The surface point (world, m).
    pub surface_point_m: Vector3<f64>,
    /// The IK target p* (world, m): the surface point, pressed in on the compliant contact.
    pub tool_point_m: Vector3<f64>,
    /// The contact force the currents balance (N): f_d, or 0 without contact.
    pub normal_force_n: f64,
    /// IK iterations used.
    pub ik_iterations: usize,
}

/// An inverse-kinematics solution.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// Joint positions.
    pub q: DVector<f64>,
    /// Iterations used.
    pub iterations: usize,
    /// Final |p(q) − p*| (m).
    pub residual_m: f64,
}

fn task_error(e: TaskError) -> PlantError {
    match e {
        TaskError::Invalid { key, message } => PlantError::Config { key, message },
    }
}

/// The start must be one the motors can hold: at rest u_j = R_j i_j(0) (eq. 4 with q̇ = 0), and
/// a drive saturates at ±supply, so |R_j i_j(0)| ≤ supply_j, i.e. |i_j(0)| ≤ supply_j / R_j.
/// Beyond it the plant cannot stay at the start (the arm falls off the surface or the
/// solver diverges). When the contact force is what pushes a drive beyond its supply the
/// refusal names `task.desired_force_n` and the largest force the supplies hold at this start
/// (u_j(f) = R_j (g_j − (J_vᵀn)_j f)/(N_j K_T,j), affine in f); otherwise the motor's supply.
fn check_supply(
    motors: &[Motor],
    g: &DVector<f64>,
    jv: &DMatrix<f64>,
    normal: &Vector3<f64>,
    force: f64,
    voltages: &DVector<f64>,
) -> Result<(), PlantError> {
    let Some((j, m)) = motors
        .iter()
        .enumerate()
        .find(|(j, m)| voltages[*j].is_nan() || voltages[*j].abs() > m.supply_voltage_v)
    else {
        return Ok(());
    };
    let current = voltages[j] / m.resistance_ohm;
    let held_without_force = motors.iter().enumerate().all(|(k, mk)| {
        (mk.resistance_ohm * mk.current_for_torque(g[k])).abs() <= mk.supply_voltage_v
    });
    if force > 0.0 && held_without_force {
        // The interval of f every drive holds: |a_k − b_k f| ≤ S_k.
        let (mut lo, mut hi) = (0.0_f64, f64::INFINITY);
        for (k, mk) in motors.iter().enumerate() {
            let jn = jv[(0, k)] * normal.x + jv[(1, k)] * normal.y + jv[(2, k)] * normal.z;
            let a = mk.resistance_ohm * mk.current_for_torque(g[k]);
            let b = mk.resistance_ohm * mk.current_for_torque(jn);
            let s = mk.supply_voltage_v;
            if b != 0.0 {
                let (x, y) = ((a - s) / b, (a + s) / b);
                lo = lo.max(x.min(y));
                hi = hi.min(x.max(y));
            }
        }
        return Err(PlantError::config(
            "task.desired_force_n",
            format!(
                "{force:e} N needs i(0) = {current:.4e} A on motors[{j}], {:.4e} V at rest beyond its \
                 supply ±{} V (motors[{j}].supply_voltage_v); the supplies hold {lo:.4}..{hi:.4} N \
                 at this start",
                voltages[j], m.supply_voltage_v
            ),
        ));
    }
    Err(PlantError::config(
        format!("motors[{j}].supply_voltage_v"),
        format!(
            "the start needs i(0) = {current:.4e} A on motors[{j}], {:.4e} V at rest (R i(0)), beyond \
             its supply ±{} V: |i(0)| must be <= supply / resistance = {:.4e} A",
            voltages[j],
            m.supply_voltage_v,
            m.supply_voltage_v / m.resistance_ohm
        ),
    ))
}

/// An IK seed has one finite value per active joint.
fn check_seed(seed: &[f64], n: usize) -> Result<(), PlantError> {
    if seed.len() != n {
        return Err(PlantError::StateLength {
            name: "ik_seed",
            expected: n,
            got: seed.len(),
        });
    }
    if let Some((joint, &value)) = seed.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(PlantError::NonFiniteState {
            name: "ik_seed",
            joint,
            value,
        });
    }
    Ok(())
}

/// Inverse kinematics of the tool point by continuation: the target moves in straight steps
/// of at most 1 cm from the seed's tool point to `target_m`, each solved by damped least
/// squares from the previous solution ([`solve_ik_local`]), so the solution stays on the
/// seed's branch and far seeds converge.
pub fn solve_ik(
    model: &mut dyn ArmDynamics,
    target_m: &Vector3<f64>,
    seed: &[f64],
    tolerance_m: f64,
    max_iterations: usize,
) -> Result<IkSolution, PlantError> {
    let n = model.dof();
    check_seed(seed, n)?;
    let q0 = DVector::from_column_slice(seed);
    let mut p0 = Vector3::zeros();
    let mut jv = DMatrix::zeros(3, n);
    let mut jdq = Vector3::zeros();
    model.tool_point(&q0, &DVector::zeros(n), &mut p0, &mut jv, &mut jdq);
    let stages = ((target_m - p0).norm() / 0.01).ceil().max(1.0) as usize;
    let mut q = q0;
    let mut total = 0;
    for k in 1..stages {
        let t = p0 + (target_m - p0) * (k as f64 / stages as f64);
        let s = solve_ik_local(model, &t, q.as_slice(), 1e-9, max_iterations)?;
        total += s.iterations;
        q = s.q;
    }
    let mut s = solve_ik_local(model, target_m, q.as_slice(), tolerance_m, max_iterations)?;
    s.iterations += total;
    Ok(s)
}

/// Damped-least-squares inverse kinematics of the tool point from `seed` (module doc).
pub fn solve_ik_local(
    model: &mut dyn ArmDynamics,
    target_m: &Vector3<f64>,
    seed: &[f64],
    tolerance_m: f64,
    max_iterations: usize,
) -> Result<IkSolution, PlantError> {
    let n = model.dof();
    check_seed(seed, n)?;
    let mut q = DVector::from_column_slice(seed);
    let qd = DVector::zeros(n);
    let mut p = Vector3::zeros();
    let mut jv = DMatrix::zeros(3, n);
    let mut jdq = Vector3::zeros();
    let mut residual = f64::INFINITY;
    let mut last_residual = f64::INFINITY;
    let mut q_prev = q.clone();
    for it in 0..=max_iterations {
        model.tool_point(&q, &qd, &mut p, &mut jv, &mut jdq);
        let e = target_m - p;
        residual = e.norm();
        if residual <= tolerance_m {
            return Ok(IkSolution {
                q,
                iterations: it,
                residual_m: residual,
            });
        }
        if residual < 1e-12 && residual >= last_residual {
            // Round-off floor: the previous iterate was the best.
            return Ok(IkSolution {
                q: q_prev,
                iterations: it - 1,
                residual_m: last_residual,
            });
        }
        last_residual = residual;
        q_prev.copy_from(&q);
        if it == max_iterations || !residual.is_finite() {
            break;
        }
        let mut a = &jv * jv.transpose();
        let mu2 = 0.1 * residual * residual;
        for k in 0..3 {
            a[(k, k)] += mu2;
        }
        let Some(chol) = a.cholesky() else { break };
        let y = chol.solve(&DVector::from_column_slice(e.as_slice()));
        let mut dq = jv.transpose() * y;
        let big = dq.amax();
        if big > 0.2 {
            dq *= 0.2 / big;
        }
        q += dq;
    }
    Err(PlantError::IkFailed {
        residual_m: residual,
        iterations: max_iterations,
    })
}

/// The start of the task (spec §4) for `model` with `motors` (joint order) and `contact`.
pub fn initial_state(
    model: &mut dyn ArmDynamics,
    motors: &[Motor],
    contact: &Contact,
    task: &TaskConfig,
    options: &InitialStateOptions,
) -> Result<InitialState, PlantError> {
    let n = model.dof();
    if motors.len() != n {
        return Err(PlantError::MotorCount {
            model: n,
            motors: motors.len(),
        });
    }
    let triangle = Triangle::from_config(task).map_err(task_error)?;
    let f_d = task.desired_force_n;
    if !(f_d.is_finite() && f_d > 0.0) {
        return Err(PlantError::config(
            "task.desired_force_n",
            format!("must be finite and > 0, got {f_d}"),
        ));
    }
    let point = options
        .point_in_plane_m
        .unwrap_or_else(|| triangle.vertex_in_plane(0));
    if !point.iter().all(|v| v.is_finite()) {
        return Err(PlantError::config("point_in_plane_m", "must be finite"));
    }
    let surface = triangle.frame.to_world(&point);
    let normal = contact.plane.normal;
    let (target, force) = match contact.law {
        ContactLaw::None => (surface, 0.0),
        ContactLaw::Rigid { .. } => (surface, f_d),
        ContactLaw::Compliant {
            stiffness_n_per_m, ..
        } => (surface - normal * (f_d / stiffness_n_per_m), f_d),
    };

    let seed: Vec<f64> = match (&options.ik_seed, &options.joint_limits) {
        (Some(s), _) => s.clone(),
        (None, Some((lo, hi))) => lo
            .iter()
            .zip(hi)
            .map(|(l, h)| {
                if l.is_finite() && h.is_finite() {
                    0.5 * (l + h)
                } else {
                    0.0
                }
            })
            .collect(),
        (None, None) => vec![0.0; n],
    };
    let ik = solve_ik(
        model,
        &target,
        &seed,
        options.tolerance_m,
        options.max_iterations,
    )?;
    if let Some((lo, hi)) = &options.joint_limits {
        for j in 0..n.min(lo.len()).min(hi.len()) {
            let v = ik.q[j];
            if v < lo[j] || v > hi[j] {
                return Err(PlantError::IkOutOfLimits {
                    joint: j,
                    value: v,
                    lower: lo[j],
                    upper: hi[j],
                });
            }
        }
    }

    let qd = DVector::zeros(n);
    let mut g = DVector::zeros(n);
    if options.gravity {
        model.gravity(&ik.q, &mut g);
    }
    let mut p = Vector3::zeros();
    let mut jv = DMatrix::zeros(3, n);
    let mut jdq = Vector3::zeros();
    model.tool_point(&ik.q, &qd, &mut p, &mut jv, &mut jdq);
    let mut current = DVector::zeros(n);
    let mut voltages = DVector::zeros(n);
    for (j, m) in motors.iter().enumerate() {
        let jn = jv[(0, j)] * normal.x + jv[(1, j)] * normal.y + jv[(2, j)] * normal.z;
        // N K_T i(0) = g(q0) − J_vᵀ n f_d (spec §4)
        current[j] = m.current_for_torque(g[j] - jn * force);
        voltages[j] = m.steady_state_voltage(current[j], 0.0);
    }
    check_supply(motors, &g, &jv, &normal, force, &voltages)?;
    Ok(InitialState {
        q: ik.q,
        qd,
        current_a: current,
        voltages_v: voltages,
        surface_point_m: surface,
        tool_point_m: target,
        normal_force_n: force,
        ik_iterations: ik.iterations,
    })
}
