//! The per-period node cores of the experiment, free of I/O and of allocation per period.
//!
//! `hfpc simulate` (one process, [`super::runner`]) and the multi-process services (plant,
//! controller and estimator processes on the iceoryx2 bus) call exactly these, so both give
//! the same numbers. Order within a control period k (spec §7.5, with the estimator one period
//! behind as it is across processes):
//!
//! 1. [`PlantNode::sample`] — measurement at t_k;
//! 2. [`ControllerNode::step`] with the estimate π̂_k → voltages for [t_k, t_{k+1}) and, for the
//!    adaptive law, the [`AdaptationSignals`] of period k;
//! 3. [`PlantNode::apply`] the command (zero-order hold, saturated at the supply), then
//!    [`PlantNode::advance_period`] integrates the plant over the period: with an actuation
//!    delay d (`plant.actuation_delay_s`) the previous command is held over [t_k, t_k + d) and
//!    the new one latched at t_k + d (the timing contract of docs/bus.md in simulated time);
//! 4. [`EstimatorNode::update`] consumes signals_k → π̂_{k+1}, used at period k + 1.

use hfpc_config::{Config, ControllerKind, ScenarioKind};
use hfpc_control::{
    baseline_params, AdaptationSignals, AdaptiveController, ControlError, ControlOutput, Estimator,
    HybridController, Measurement,
};
use hfpc_dynamics::{Arm, ArmDynamics};
use hfpc_model::{Inertia, JointLock};
use hfpc_sim::{Plant, PlantError, SensorReading};
use hfpc_task::{ComplianceFrame, Plane, Reference, ReferenceSample};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// A node could not be built from the configuration; names the config key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("config key `{key}`: {message}")]
pub struct NodeError {
    /// Dotted config key.
    pub key: String,
    /// Why.
    pub message: String,
}

impl NodeError {
    fn new(key: impl Into<String>, message: impl std::fmt::Display) -> NodeError {
        NodeError {
            key: key.into(),
            message: message.to_string(),
        }
    }
}

fn control_err(e: ControlError) -> NodeError {
    match e {
        ControlError::Config { key, message } => NodeError { key, message },
        other => NodeError::new("controller", other),
    }
}

/// The robot model of the config's `robot` section: URDF + locked joints + tool frame + named
/// base parameters (the generic URDF [`Arm`]).
pub fn load_arm(cfg: &Config) -> Result<Arm, NodeError> {
    let r = &cfg.robot;
    let locks: Vec<JointLock> = r
        .locked_joints
        .iter()
        .map(|(joint, value)| JointLock {
            joint: joint.clone(),
            value: *value,
        })
        .collect();
    let urdf = cfg.resolve(&r.urdf);
    let base = r.base_params.as_ref().map(|p| cfg.resolve(p));
    Arm::from_files(&urdf, &locks, Some(&r.tool_frame), base.as_deref()).map_err(|e| {
        let text = e.to_string();
        // Name the file (and key) the error is about.
        match (&base, &r.base_params) {
            (Some(b), Some(key)) if text.contains(&*b.to_string_lossy()) => {
                NodeError::new("robot.base_params", format!("{}: {text}", key.display()))
            }
            _ => NodeError::new("robot.urdf", format!("{}: {text}", urdf.display())),
        }
    })
}

/// The arm of the `robot` section carrying a point mass `mass_kg` at the tool point (the
/// payload scenario's plant after the change): the tool frame's body gets the point mass's
/// inertia about the body origin, I_O += m(‖c‖²E − ccᵀ), first moment h += m c, mass += m
/// (c = the tool point in the body frame), so every dynamics algorithm (D, Coriolis, g, the
/// contact's J_n D⁻¹ J_nᵀ) sees it. The model keeps the URDF's numeric base parameters
/// (the plant uses the dynamics only); [`base_params_in`] gives the payload's π in the named
/// basis of the nominal arm.
pub fn payload_arm(cfg: &Config, mass_kg: f64) -> Result<Arm, NodeError> {
    let r = &cfg.robot;
    let locks: Vec<JointLock> = r
        .locked_joints
        .iter()
        .map(|(joint, value)| JointLock {
            joint: joint.clone(),
            value: *value,
        })
        .collect();
    let urdf = cfg.resolve(&r.urdf);
    let urdf_err = |e: hfpc_model::ModelError| {
        NodeError::new("robot.urdf", format!("{}: {e}", urdf.display()))
    };
    let mut model = hfpc_model::load_urdf(&urdf, &locks).map_err(urdf_err)?;
    let tool = model
        .frame_id(&r.tool_frame)
        .map_err(|e| NodeError::new("robot.tool_frame", e))?;
    let frame = &model.frames[tool];
    let body = frame.body.ok_or_else(|| {
        NodeError::new(
            "scenario.kind",
            "the payload needs a tool frame on a moving body, the tool frame is on the base",
        )
    })?;
    let c = frame.placement.trans;
    let point = Inertia::from_com(mass_kg, c, Matrix3::zeros());
    let b = &mut model.inertias[body];
    b.mass += point.mass;
    b.h += point.h;
    b.i_o += point.i_o;
    Arm::new(model, Some(&r.tool_frame), None).map_err(urdf_err)
}

/// The base parameters π' of `other` in the (named) basis of `arm`, by least squares of
/// `other`'s inverse dynamics D'(q)q̈ + h'(q, q̇) on `arm`'s regressor Y_b(q, q̇, q̈) over 16
/// fixed states around `q0`; returns π' and the largest residual (N·m or N), which is at
/// rounding level when `other` has the structure of `arm` (a point mass on the tool does).
pub fn base_params_in(arm: &mut Arm, other: &mut Arm, q0: &[f64]) -> (Vec<f64>, f64) {
    let n = arm.dof();
    let p = arm.num_base_params();
    let samples = 16;
    let mut y_all = DMatrix::zeros(n * samples, p);
    let mut tau_all = DVector::zeros(n * samples);
    let mut y = DMatrix::zeros(n, p);
    let mut d = DMatrix::zeros(n, n);
    let mut h = DVector::zeros(n);
    for k in 0..samples {
        // Deterministic, well spread states: offsets of ±0.3 around q0, mixed velocities
        // and accelerations (the identity holds at every state).
        let f = k as f64;
        let q = DVector::from_fn(n, |j, _| {
            q0.get(j).copied().unwrap_or(0.0) + 0.3 * (1.7 * f + j as f64).sin()
        });
        let qd = DVector::from_fn(n, |j, _| (0.9 * f + 2.0 * j as f64).cos());
        let qdd = DVector::from_fn(n, |j, _| 3.0 * (1.3 * f - j as f64).sin());
        arm.base_regressor(&q, &qd, &qdd, &mut y);
        other.mass_matrix(&q, &mut d);
        other.nonlinear_effects(&q, &qd, &mut h);
        let tau = &d * &qdd + &h;
        y_all.rows_mut(k * n, n).copy_from(&y);
        tau_all.rows_mut(k * n, n).copy_from(&tau);
    }
    let svd = y_all.clone().svd(true, true);
    let pi = svd
        .solve(&tau_all, 1e-12)
        .unwrap_or_else(|_| DVector::from_element(p, f64::NAN));
    let residual = (&y_all * &pi - &tau_all).amax();
    (pi.as_slice().to_vec(), residual)
}

/// The scenario's description for the metrics ([`crate::metrics::summarize`]): none for the
/// paper's experiment; for the payload, its instant and the true π after it (in the basis of
/// `arm`, [`base_params_in`], about `plant.ik_seed`).
pub fn scenario_info(
    cfg: &Config,
    arm: &mut Arm,
) -> Result<Option<crate::metrics::ScenarioInfo>, NodeError> {
    let s = &cfg.scenario;
    Ok(match s.kind {
        ScenarioKind::None => None,
        ScenarioKind::TiltedPlane => Some(crate::metrics::ScenarioInfo {
            name: s.name().into(),
            change_time_s: None,
            recovery_threshold_m: s.recovery_threshold_m,
            params_true_after_change: None,
        }),
        ScenarioKind::Payload => {
            let mut other = payload_arm(cfg, s.payload_mass_kg)?;
            let q0 = cfg.plant.ik_seed.clone().unwrap_or_default();
            let (pi, _) = base_params_in(arm, &mut other, &q0);
            Some(crate::metrics::ScenarioInfo {
                name: s.name().into(),
                change_time_s: Some(s.payload_time_s),
                recovery_threshold_m: s.recovery_threshold_m,
                params_true_after_change: Some(pi),
            })
        }
    })
}

/// The compliance frame of the task section (spec §4).
pub fn frame_from_config(cfg: &Config) -> Result<(Plane, ComplianceFrame), NodeError> {
    let t = &cfg.task;
    let plane = Plane::new(t.plane_normal, t.plane_offset)
        .ok_or_else(|| NodeError::new("task.plane_normal", "must be finite and nonzero"))?;
    Ok((
        plane,
        ComplianceFrame::new(&plane, Vector3::from(t.triangle_centroid_m)),
    ))
}

/// The parameter vector a non-adaptive controller uses, and the initial estimate of the
/// adaptive one: π for `known`, the prior π ∘ prior_scale otherwise (spec §7.6, §8).
pub fn initial_estimate(cfg: &Config, true_params: &[f64]) -> Result<Vec<f64>, NodeError> {
    baseline_params(cfg.controller.kind, true_params, &cfg.adaptation).map_err(control_err)
}

/// The simulated arm (owns the [`Plant`]): latches each command at t_k + d and holds it until
/// the next latch (d = `plant.actuation_delay_s`; d = 0: the command acts over [t_k, t_{k+1})).
/// Before the first latch it holds the start state's [`holding_voltages`].
pub struct PlantNode {
    plant: Plant,
    period_s: f64,
    delay_s: f64,
    reading: SensorReading,
    command_v: Vec<f64>,
    /// The new command u_k (saturated), latched at t_k + d.
    applied_v: Vec<f64>,
    /// The command the drive holds now (saturated): u_{k−1} until the latch.
    latched_v: Vec<f64>,
    supply_v: Vec<f64>,
    saturated: bool,
    plane: Plane,
    /// The payload scenario's change: (instant, the plant's model after it).
    pending: Option<(f64, Box<dyn ArmDynamics + Send>)>,
    /// The model replaced by the change, kept so that it is not dropped inside a cycle.
    retired: Option<Box<dyn ArmDynamics + Send>>,
}

/// Ground truth of the plant at a sample time (for telemetry and metrics; the controller
/// only sees the [`SensorReading`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantTruth {
    /// Tool point in the world (m), from the true state.
    pub tool_position_m: Vector3<f64>,
    /// Signed distance of the tool point to the plane φ (m).
    pub phi_m: f64,
    /// True normal force λ (N).
    pub normal_force_n: f64,
}

impl PlantNode {
    /// The plant of `cfg` (robot of the `robot` section, motors, contact, step, sensors),
    /// moved to the spec §4 start (vertex A, q̇ = 0, equilibrium currents of the true robot),
    /// holding the voltages of that equilibrium until the first latch.
    pub fn from_config(cfg: &Config) -> Result<PlantNode, NodeError> {
        let arm = load_arm(cfg)?;
        let limits = hfpc_config::build::initial_state_options(cfg).with_limits_of(arm.model());
        let mut plant =
            hfpc_config::build::plant(Box::new(arm), cfg).map_err(|e| plant_err("plant", e))?;
        plant
            .reset_to_start(&cfg.task, &limits)
            .map_err(|e| plant_err("task", e))?;
        let (plane, _) = frame_from_config(cfg)?;
        let n = plant.dof();
        let supply_v: Vec<f64> = cfg.motors.iter().map(|m| m.supply_voltage_v).collect();
        let mut reading = SensorReading::zeros(n);
        plant.read_sensors(&mut reading);
        let latched_v = holding_voltages(cfg, plant.current_a(), plant.qd(), &supply_v);
        let pending = match cfg.scenario.kind {
            ScenarioKind::Payload => {
                let arm = payload_arm(cfg, cfg.scenario.payload_mass_kg)?;
                Some((
                    cfg.scenario.payload_time_s,
                    Box::new(arm) as Box<dyn ArmDynamics + Send>,
                ))
            }
            ScenarioKind::None | ScenarioKind::TiltedPlane => None,
        };
        Ok(PlantNode {
            pending,
            retired: None,
            plant,
            period_s: cfg.controller.period_s,
            delay_s: cfg.plant.actuation_delay_s,
            reading,
            command_v: vec![0.0; n],
            applied_v: vec![0.0; n],
            latched_v,
            supply_v,
            saturated: false,
            plane,
        })
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.command_v.len()
    }

    /// The measurement at the current time t_k (with the configured sensor models). No
    /// allocation.
    pub fn sample(&mut self) -> &SensorReading {
        self.plant.read_sensors(&mut self.reading);
        &self.reading
    }

    /// The measurement at t_k into a caller's buffer (no allocation once `out` has n joints).
    pub fn sample_into(&mut self, out: &mut SensorReading) {
        self.plant.read_sensors(out);
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.plant.t_s()
    }

    /// The command for this period: `command_v` (V), saturated at ±supply (spec §2), latched
    /// at t_k + d by [`PlantNode::advance_period`] (from now on when d = 0). A command of the
    /// wrong length or with a NaN/inf entry is replaced by zero voltage (returns false).
    pub fn apply(&mut self, command_v: &[f64]) -> bool {
        let ok = command_v.len() == self.command_v.len() && command_v.iter().all(|u| u.is_finite());
        self.saturated = false;
        for (j, (held, applied)) in self
            .command_v
            .iter_mut()
            .zip(self.applied_v.iter_mut())
            .enumerate()
        {
            let u = if ok { command_v[j] } else { 0.0 };
            *held = u;
            let s = self.supply_v[j];
            *applied = u.clamp(-s, s);
            self.saturated |= *applied != u;
        }
        ok
    }

    /// The voltages of this period's command (after saturation), held from its latch t_k + d.
    pub fn applied_v(&self) -> &[f64] {
        &self.applied_v
    }

    /// The actuation delay d (s).
    pub fn actuation_delay_s(&self) -> f64 {
        self.delay_s
    }

    /// The voltages the drive holds now (saturated): before the first latch the holding
    /// voltages of the start state ([`holding_voltages`]), then the last latched command.
    pub fn latched_v(&self) -> &[f64] {
        &self.latched_v
    }

    /// True when the last command was saturated.
    pub fn saturated(&self) -> bool {
        self.saturated
    }

    /// Integrate over one control period [t_k, t_{k+1}) (RK4 at `plant.step_s`, ZOH): the
    /// previously latched voltages over [t_k, t_k + d), then this period's command, latched at
    /// t_k + d (d = 0: the command over the whole period, as spec §6).
    pub fn advance_period(&mut self) -> Result<(), PlantError> {
        self.apply_scheduled_change()?;
        if self.delay_s == 0.0 {
            self.latched_v.copy_from_slice(&self.applied_v);
            return self.plant.advance(&self.applied_v, self.period_s);
        }
        self.plant.advance(&self.latched_v, self.delay_s)?;
        self.latched_v.copy_from_slice(&self.applied_v);
        let rest_s = self.period_s - self.delay_s;
        if rest_s > 0.0 {
            self.plant.advance(&self.latched_v, rest_s)?;
        }
        Ok(())
    }

    /// The scenario's change of the plant (`scenario.kind = "payload"`): at the first call at
    /// or after `scenario.payload_time_s` (a sample instant, within half a plant step) the
    /// plant's model becomes the arm carrying the payload ([`payload_arm`]). Called by
    /// [`PlantNode::advance_period`] and by a driver stepping the plant itself; true when the
    /// change happened in this call. No allocation (the models were built in
    /// [`PlantNode::from_config`]; the replaced one is kept).
    pub fn apply_scheduled_change(&mut self) -> Result<bool, PlantError> {
        let due = match &self.pending {
            Some((at_s, _)) => self.plant.t_s() >= at_s - 0.5 * self.plant.step_s(),
            None => false,
        };
        if !due {
            return Ok(false);
        }
        if let Some((_, model)) = self.pending.take() {
            self.retired = Some(self.plant.replace_model(model)?);
        }
        Ok(true)
    }

    /// True once the scenario's change has been applied to the plant.
    pub fn changed(&self) -> bool {
        self.retired.is_some()
    }

    /// Ground truth at the current time: tool point, φ and λ from the true state.
    pub fn truth(&mut self) -> PlantTruth {
        let p = self.plant.tool_point_m();
        PlantTruth {
            tool_position_m: p,
            phi_m: self.plane.signed_distance(&p),
            normal_force_n: self.plant.contact_state().force_n,
        }
    }

    /// The underlying plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The underlying plant, mutable (fault injection in tests and services).
    pub fn plant_mut(&mut self) -> &mut Plant {
        &mut self.plant
    }
}

/// The voltages that hold the start state before the first latch (t < d): per joint the
/// steady armature voltage u = R i + K_e N q̇ of the start currents and velocities (spec §4:
/// the start is an equilibrium with these currents), saturated at ±supply. The controller's
/// delay compensation assumes the same of its first measurement
/// ([`hfpc_control::DelayCompensation`]).
pub fn holding_voltages(cfg: &Config, current_a: &[f64], qd: &[f64], supply_v: &[f64]) -> Vec<f64> {
    cfg.motors
        .iter()
        .zip(current_a.iter().zip(qd))
        .zip(supply_v)
        .map(|((m, (i, w)), s)| {
            (m.resistance_ohm * i + m.back_emf_v_per_rad_s * m.gear_ratio * w).clamp(-s, *s)
        })
        .collect()
}

fn plant_err(key: &str, e: PlantError) -> NodeError {
    match e {
        PlantError::Config { key, message } => NodeError { key, message },
        e @ (PlantError::IkFailed { .. } | PlantError::IkOutOfLimits { .. }) => NodeError::new(
            "task.triangle_centroid_m / task.triangle_side_m / task.first_vertex_angle_deg",
            format!(
                "the start vertex A of the triangle is not reachable by the arm ({e}); move or \
                 shrink the triangle, or choose another plant.ik_seed"
            ),
        ),
        other => NodeError::new(key, other),
    }
}

enum Law {
    /// The paper's law; `fixed` holds the parameters of the known/fixed baselines.
    Paper {
        controller: Box<AdaptiveController>,
        fixed: Option<Vec<f64>>,
    },
    Hybrid(Box<HybridController>),
}

/// What [`ControllerNode::step`] produced for one period.
#[derive(Debug, Clone)]
pub struct ControllerStep<'a> {
    /// Demanded voltages for [t_k, t_{k+1}) (V, before saturation); zero after a fault.
    pub voltages_v: &'a [f64],
    /// Adaptation signals of period k (adaptive law only, none after a fault).
    pub signals: Option<&'a AdaptationSignals>,
    /// The controller refused the measurement (NaN, singular J_c, ...): zero voltage.
    pub fault: Option<ControlError>,
    /// The reference sample used, x_pd(t_k).
    pub reference: ReferenceSample,
}

/// The controller for the configured kind, the reference and the frames.
pub struct ControllerNode {
    kind: ControllerKind,
    law: Law,
    reference: Reference,
    voltages_v: Vec<f64>,
    /// The paper law's output, written in place every period (its signals are what
    /// [`ControllerStep::signals`] lends).
    out: ControlOutput,
}

impl ControllerNode {
    /// The controller of `cfg.controller.kind` on the model of the `robot` section.
    pub fn from_config(cfg: &Config) -> Result<ControllerNode, NodeError> {
        let arm = load_arm(cfg)?;
        let n = arm.dof();
        let true_params = arm.base_params().to_vec();
        let reference = Reference::from_config(&cfg.task).map_err(|e| NodeError::new("task", e))?;
        let kind = cfg.controller.kind;
        let params = initial_estimate(cfg, &true_params)?;
        let law = match kind {
            ControllerKind::Hybrid => Law::Hybrid(Box::new(
                hfpc_config::build::hybrid_controller(cfg, Box::new(arm)).map_err(control_err)?,
            )),
            _ => Law::Paper {
                controller: Box::new(
                    hfpc_config::build::adaptive_controller(cfg, Box::new(arm))
                        .map_err(control_err)?,
                ),
                fixed: (kind != ControllerKind::Adaptive).then_some(params),
            },
        };
        Ok(ControllerNode {
            kind,
            law,
            reference,
            voltages_v: vec![0.0; n],
            out: ControlOutput::default(),
        })
    }

    /// The controller kind.
    pub fn kind(&self) -> ControllerKind {
        self.kind
    }

    /// The reference trajectory.
    pub fn reference(&self) -> &Reference {
        &self.reference
    }

    /// One control period at the measurement `sample` (time `sample.t_s`) with the estimate
    /// π̂_k = `estimate`. The known/fixed baselines and the hybrid law ignore `estimate` and use
    /// their constant parameters. Never allocates; a refused measurement gives zero voltage and
    /// a fault.
    pub fn step(&mut self, sample: &SensorReading, estimate: &[f64]) -> ControllerStep<'_> {
        let r = self.reference.sample(sample.t_s);
        let m = Measurement::new(
            sample.q.as_slice(),
            sample.qd.as_slice(),
            sample.current_a.as_slice(),
            sample.normal_force_n,
        );
        let result = m.and_then(|m| match &mut self.law {
            Law::Paper { controller, fixed } => {
                let params = fixed.as_deref().unwrap_or(estimate);
                let out = &mut self.out;
                controller.step_into(&m, &r, params, out).map(|()| {
                    let n = self.voltages_v.len();
                    self.voltages_v.copy_from_slice(&out.voltages_v[..n]);
                    fixed.is_none()
                })
            }
            Law::Hybrid(h) => h.step(&m, &r).map(|out| {
                let n = self.voltages_v.len();
                self.voltages_v.copy_from_slice(&out.voltages_v[..n]);
                false
            }),
        });
        match result {
            Ok(has_signals) => ControllerStep {
                voltages_v: &self.voltages_v,
                signals: has_signals.then_some(&self.out.signals),
                fault: None,
                reference: r,
            },
            Err(e) => {
                self.voltages_v.iter_mut().for_each(|u| *u = 0.0);
                ControllerStep {
                    voltages_v: &self.voltages_v,
                    signals: None,
                    fault: Some(e),
                    reference: r,
                }
            }
        }
    }
}

/// The parameter estimator (adaptive law), or the constant parameters of the other kinds.
pub struct EstimatorNode {
    estimator: Option<Estimator>,
    constant: Vec<f64>,
    rejected: u64,
}

impl EstimatorNode {
    /// The estimator of `cfg` starting at π̂(0) (spec §7.6); `true_params` = π of the model.
    pub fn from_config(cfg: &Config, true_params: &[f64]) -> Result<EstimatorNode, NodeError> {
        let initial = initial_estimate(cfg, true_params)?;
        let estimator = match cfg.controller.kind {
            ControllerKind::Adaptive => Some(
                Estimator::new(&initial, &cfg.controller, &cfg.adaptation).map_err(control_err)?,
            ),
            _ => None,
        };
        Ok(EstimatorNode {
            estimator,
            constant: initial,
            rejected: 0,
        })
    }

    /// The current estimate π̂_k.
    pub fn estimate(&self) -> &[f64] {
        match &self.estimator {
            Some(e) => e.params(),
            None => &self.constant,
        }
    }

    /// Consume the signals of period k → π̂_{k+1} (spec §7.5). Signals the estimator refuses
    /// (NaN, wrong size) leave π̂ unchanged and are counted.
    pub fn update(&mut self, signals: &AdaptationSignals) -> &[f64] {
        match &mut self.estimator {
            Some(e) => {
                if e.try_update(signals).is_err() {
                    self.rejected += 1;
                }
                e.params()
            }
            None => &self.constant,
        }
    }

    /// Number of refused updates.
    pub fn rejected_updates(&self) -> u64 {
        self.rejected
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn config(sets: &[&str]) -> Config {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Config::load(
            Path::new(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../config/paper.toml"
            )),
            &sets,
        )
        .unwrap()
    }

    /// Joint speed after holding `current_a` (voltages R i at rest) for 10 ms from rest at q.
    fn speed_after_hold(node: &mut PlantNode, q: &[f64], current_a: &[f64]) -> f64 {
        let r: Vec<f64> = node
            .plant()
            .motors()
            .iter()
            .zip(current_a)
            .map(|(m, i)| m.resistance_ohm * i)
            .collect();
        let plant = node.plant_mut();
        plant.set_state(q, &[0.0; 3], current_a).unwrap();
        plant.advance(&r, 0.01).unwrap();
        plant.qd().iter().fold(0.0f64, |a, v| a.max(v.abs()))
    }

    /// The payload is real physics of the plant: at the change the torque that holds the arm
    /// at rest grows by the point mass's weight mapped through the tool Jacobian, J_vᵀ(0, 0,
    /// m g0); the currents that held the arm before let it sag after, the new ones hold it.
    #[test]
    fn payload_changes_the_static_torque_by_the_point_mass_weight() {
        let cfg = config(&[
            "scenario.kind=\"payload\"",
            "scenario.payload_time_s=0.002",
            "contact.model=\"none\"",
        ]);
        let mut node = PlantNode::from_config(&cfg).unwrap();
        let q0 = node.plant().q().to_vec();
        let i0 = node.plant().current_a().to_vec();
        let q = DVector::from_column_slice(&q0);
        let mut g_before = DVector::zeros(3);
        node.plant_mut().model_mut().gravity(&q, &mut g_before);
        // Two periods before the change: the start state is an equilibrium.
        let u = node.latched_v().to_vec();
        for _ in 0..2 {
            assert!(node.apply(&u));
            node.advance_period().unwrap();
            assert!(!node.changed());
        }
        let still = node.plant().qd().iter().fold(0.0f64, |a, v| a.max(v.abs()));
        assert!(still < 1e-9, "{still}");
        assert!(node.apply(&u));
        node.advance_period().unwrap();
        assert!(node.changed());
        assert!(
            !node.apply_scheduled_change().unwrap(),
            "the change happens once"
        );

        let mut g_after = DVector::zeros(3);
        node.plant_mut().model_mut().gravity(&q, &mut g_after);
        let (mut p, mut jv, mut jdq) = (Vector3::zeros(), DMatrix::zeros(3, 3), Vector3::zeros());
        node.plant_mut()
            .model_mut()
            .tool_point(&q, &DVector::zeros(3), &mut p, &mut jv, &mut jdq);
        let weight = Vector3::new(0.0, 0.0, cfg.scenario.payload_mass_kg * 9.81);
        let expected = jv.transpose() * weight;
        let delta = &g_after - &g_before;
        assert!(
            (&delta - &expected).amax() < 1e-9,
            "Δg = {delta:?}, J_vᵀ m g0 = {expected:?}"
        );
        assert!(
            expected.amax() > 0.5,
            "a load the joints feel: {expected:?}"
        );

        // Measured on the plant: the old holding currents let it sag, the new ones hold it.
        let sag = speed_after_hold(&mut node, &q0, &i0);
        let i1: Vec<f64> = (0..3)
            .map(|j| i0[j] + delta[j] / node.plant().motors()[j].joint_torque(1.0))
            .collect();
        let held = speed_after_hold(&mut node, &q0, &i1);
        assert!(sag > 1e-3, "{sag}");
        assert!(held < 1e-9, "{held}");
    }

    /// π after the change, in the spec's named basis: the point mass at the tool (l3 + 0.10
    /// from joint 3, l2 from joint 2's axis) adds m to π1, m(l3 + 0.1) to π2,
    /// m(l2² + (l3 + 0.1)²) to π3 and m(l3 + 0.1)² to π4 and π5 (spec §3 with m4 → m4 + m).
    #[test]
    fn payload_params_in_the_named_basis_match_the_spec_formulas() {
        let cfg = config(&["scenario.kind=\"payload\""]);
        let mut arm = load_arm(&cfg).unwrap();
        let before = arm.base_params().to_vec();
        let m = cfg.scenario.payload_mass_kg;
        let mut other = payload_arm(&cfg, m).unwrap();
        let (pi, residual) = base_params_in(&mut arm, &mut other, &[0.35, -2.7, 0.6]);
        assert!(residual < 1e-9, "{residual}");
        let (l2, d) = (0.11229, 0.1769 + 0.10);
        let delta = [m, m * d, m * (l2 * l2 + d * d), m * d * d, m * d * d];
        for j in 0..5 {
            assert!(
                (pi[j] - before[j] - delta[j]).abs() < 1e-9,
                "π{}: {} vs {} + {}",
                j + 1,
                pi[j],
                before[j],
                delta[j]
            );
        }
        let info = scenario_info(&cfg, &mut arm).unwrap().unwrap();
        assert_eq!(info.change_time_s, Some(3.1));
        assert_eq!(info.params_true_after_change.as_deref(), Some(&pi[..]));
    }

    /// The tilted plane: the plant's contact plane is the nominal one turned by the angle
    /// about the axis through vertex A; the controller's frame keeps the nominal plane.
    #[test]
    fn tilted_plane_turns_the_plants_plane_only() {
        let cfg = config(&["scenario.kind=\"tilted_plane\""]);
        let mut node = PlantNode::from_config(&cfg).unwrap();
        let real = node.plant().contact().plane;
        let (nominal, _) = frame_from_config(&cfg).unwrap();
        let angle = real.normal.dot(&nominal.normal).acos();
        assert!((angle - 5f64.to_radians()).abs() < 1e-12, "{angle}");
        let p = node.plant_mut().tool_point_m();
        assert!(real.signed_distance(&p).abs() < 1e-9);
        assert!(nominal.signed_distance(&p).abs() < 1e-9);
        let none = PlantNode::from_config(&config(&[])).unwrap();
        assert_eq!(none.plant().contact().plane, nominal);
    }
}
