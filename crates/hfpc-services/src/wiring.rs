//! The node cores of the services, built from the configuration: thin adapters between the
//! bus messages and the experiment's nodes ([`hfpc_nodes::nodes`]), the very code that
//! `hfpc simulate` runs, so that the three processes compute the same numbers as one process.

use crate::cores::{ControllerCore, CoreError, CoreProfile, EstimatorCore};
use hfpc_bus::{self as bus, ForceSensor, JointState, MotorCommand, MAX_BASE_PARAMS, MAX_JOINTS};
use hfpc_config::DriverKind;
use hfpc_config::{Config, ControllerKind};
use hfpc_control as control;
use hfpc_driver::{
    CycleTime, Driver, DriverError, FaultKind, JointArray, MockDriver, MockMotor, MockSettings,
};
use hfpc_dynamics::{forward_kinematics, frame_placement, Arm, ArmDynamics};
use hfpc_model::JointKind;
use hfpc_nodes::nodes::{
    frame_from_config, initial_estimate, load_arm, ControllerNode, EstimatorNode, PlantNode,
};
use hfpc_nodes::telemetry::{
    TelemetryLayout, TelemetrySample, FAULT_CONTACT_LOST, FAULT_CONTROLLER, FAULT_SATURATED,
};
use hfpc_sim::{DriveState, SensorReading};
use hfpc_task::{ComplianceFrame, Plane, Reference};

fn err(e: impl std::fmt::Display) -> CoreError {
    CoreError(e.to_string())
}

/// Duration of the reference (spec §4): holds, laps, final hold.
pub fn reference_duration_s(cfg: &Config) -> Result<f64, CoreError> {
    Reference::from_config(&cfg.task)
        .map(|r| r.duration_s())
        .map_err(|e| CoreError(format!("task: {e}")))
}

/// Copy a sensor reading into the bus messages (bodies only).
pub fn reading_to_bus(r: &SensorReading, js: &mut JointState, fs: &mut ForceSensor) {
    let n = r.q.len().min(MAX_JOINTS);
    js.n_joints = n as u32;
    js.q[..n].copy_from_slice(&r.q.as_slice()[..n]);
    js.qd[..n].copy_from_slice(&r.qd.as_slice()[..n]);
    js.current_a[..n].copy_from_slice(&r.current_a.as_slice()[..n]);
    fs.normal_force_n = r.normal_force_n;
    fs.penetration_m = r.penetration_m;
    fs.in_contact = u32::from(r.in_contact);
}

/// Rebuild a sensor reading (preallocated with n joints) from the bus messages.
pub fn bus_to_reading(js: &JointState, fs: &ForceSensor, r: &mut SensorReading) {
    let n = r.q.len().min(js.n_joints as usize);
    r.t_s = js.header.sim_time_s;
    r.q.as_mut_slice()[..n].copy_from_slice(&js.q[..n]);
    r.qd.as_mut_slice()[..n].copy_from_slice(&js.qd[..n]);
    r.current_a.as_mut_slice()[..n].copy_from_slice(&js.current_a[..n]);
    r.normal_force_n = fs.normal_force_n;
    r.penetration_m = fs.penetration_m;
    r.in_contact = fs.in_contact == 1;
}

/// Convert bus signals to the controller's plain struct (same layout of the 2×p blocks).
pub fn signals_from_bus(s: &bus::AdaptationSignals, out: &mut control::AdaptationSignals) {
    let p = (s.n_params as usize).min(MAX_BASE_PARAMS);
    out.num_params = p;
    out.xi = s.xi;
    for r in 0..2 {
        let o = r * MAX_BASE_PARAMS;
        out.neg_h11_inv_w2[r].copy_from_slice(&s.neg_h11inv_w2[o..o + MAX_BASE_PARAMS]);
        out.neg_h11_inv_w3[r].copy_from_slice(&s.neg_h11inv_w3[o..o + MAX_BASE_PARAMS]);
    }
    out.w4 = s.w4;
    out.force_error_n = s.force_error_n;
    out.period_s = s.period_s;
}

/// Convert the controller's signals to the bus message body.
pub fn signals_to_bus(s: &control::AdaptationSignals, out: &mut bus::AdaptationSignals) {
    out.n_params = s.num_params.min(MAX_BASE_PARAMS) as u32;
    out.xi = s.xi;
    for r in 0..2 {
        let o = r * MAX_BASE_PARAMS;
        out.neg_h11inv_w2[o..o + MAX_BASE_PARAMS].copy_from_slice(&s.neg_h11_inv_w2[r]);
        out.neg_h11inv_w3[o..o + MAX_BASE_PARAMS].copy_from_slice(&s.neg_h11_inv_w3[r]);
    }
    out.w4 = s.w4;
    out.force_error_n = s.force_error_n;
    out.period_s = s.period_s;
}

/// The simulated plant as a drive: the experiment's [`PlantNode`] (the same code `hfpc simulate`
/// runs), with the joint-limit and over-current protections of `[safety]`.
pub struct SimDriver {
    node: PlantNode,
    reading: SensorReading,
    applied_v: JointArray,
    steps: usize,
    /// Joint-limit protection: (lower, upper) per joint with `safety.joint_limit_margin`;
    /// `None` = off.
    limits: Option<Vec<(f64, f64)>>,
    current_faults_seen: u64,
}

impl SimDriver {
    /// Keep the fixed-capacity copy of the voltages the drives hold in step with the plant.
    fn sync_applied(&mut self) {
        let n = self.node.dof();
        self.applied_v[..n].copy_from_slice(self.node.applied_v());
    }
}

fn computation(e: impl std::fmt::Display) -> DriverError {
    tracing::error!("simulated plant: {e}");
    DriverError::new(
        FaultKind::Computation,
        "the plant simulation failed (see the log)",
    )
}

impl Driver for SimDriver {
    fn name(&self) -> &'static str {
        "simulated"
    }
    fn n_joints(&self) -> usize {
        self.node.dof()
    }
    fn steps_per_period(&self) -> usize {
        self.steps
    }
    fn read(
        &mut self,
        _time: CycleTime,
        js: &mut JointState,
        fs: &mut ForceSensor,
    ) -> Result<f64, DriverError> {
        self.node.sample_into(&mut self.reading);
        reading_to_bus(&self.reading, js, fs);
        Ok(self.reading.t_s)
    }
    fn holding_voltages(&self, out: &mut JointArray) {
        let n = self.node.dof();
        *out = [0.0; MAX_JOINTS];
        out[..n].copy_from_slice(self.node.latched_v());
    }
    fn advance_period(
        &mut self,
        _time: CycleTime,
        voltages_v: &JointArray,
    ) -> Result<(), DriverError> {
        let n = self.node.dof();
        self.node.apply(&voltages_v[..n]);
        let r = self.node.advance_period().map_err(computation);
        self.sync_applied();
        r
    }
    fn write(&mut self, _time: CycleTime, voltages_v: &JointArray) -> Result<(), DriverError> {
        let n = self.node.dof();
        // The scenario's plant change (`[scenario]`) at its instant, as `advance_period` does.
        self.node.apply_scheduled_change().map_err(computation)?;
        self.node.apply(&voltages_v[..n]);
        self.sync_applied();
        let applied = self.applied_v;
        let r = self
            .node
            .plant_mut()
            .step(&applied[..n])
            .map_err(computation);
        self.sync_applied();
        r
    }
    fn applied_v(&self) -> &JointArray {
        &self.applied_v
    }
    fn poll_fault(&mut self) -> Option<DriverError> {
        let plant = self.node.plant();
        let trips = plant.counters().current_faults;
        if trips > self.current_faults_seen {
            self.current_faults_seen = trips;
            let j = (0..self.node.dof())
                .find(|&j| plant.drive(j) == Some(DriveState::Disabled))
                .unwrap_or(0);
            return Some(
                DriverError::new(
                    FaultKind::OverCurrent,
                    "|i| exceeded motors[j].current_limit_a (A); drive open-circuited",
                )
                .at_joint(j),
            );
        }
        if let Some(limits) = &self.limits {
            for (j, (&q, &(lo, hi))) in plant.q().iter().zip(limits.iter()).enumerate() {
                if q < lo || q > hi {
                    return Some(
                        DriverError::new(
                            FaultKind::JointLimit,
                            "q (rad or m) left the URDF limits widened by safety.joint_limit_margin",
                        )
                        .at_joint(j)
                        .with_value(q),
                    );
                }
            }
        }
        None
    }
    fn enable(&mut self) -> Result<(), DriverError> {
        for j in 0..self.node.dof() {
            self.node
                .plant_mut()
                .set_drive(j, DriveState::Enabled)
                .map_err(computation)?;
        }
        self.current_faults_seen = self.node.plant().counters().current_faults;
        Ok(())
    }
}

/// The drive of `[plant] driver`: the simulated arm ([`SimDriver`]) or the mock.
pub fn driver_from_config(cfg: &Config) -> Result<Box<dyn Driver>, CoreError> {
    match cfg.plant.driver {
        DriverKind::Simulated => Ok(Box::new(sim_driver(cfg)?)),
        DriverKind::Mock => {
            let seed = cfg.plant.ik_seed.as_deref().unwrap_or(&[]);
            let settings = MockSettings {
                motors: cfg
                    .motors
                    .iter()
                    .enumerate()
                    .map(|(j, m)| MockMotor {
                        q0: seed.get(j).copied().unwrap_or(0.0),
                        resistance_ohm: m.resistance_ohm,
                        supply_voltage_v: m.supply_voltage_v,
                        current_limit_a: m.current_limit_a,
                    })
                    .collect(),
                force_n: cfg.task.desired_force_n,
                steps_per_period: (cfg.controller.period_s / cfg.plant.step_s).round() as usize,
            };
            MockDriver::new(&settings)
                .map(|d| Box::new(d) as Box<dyn Driver>)
                .map_err(|e| CoreError(format!("config key `motors`: {e}")))
        }
    }
}

/// The simulated plant of a deployment.
pub fn sim_driver(cfg: &Config) -> Result<SimDriver, CoreError> {
    let node = PlantNode::from_config(cfg).map_err(err)?;
    let n = node.dof();
    let steps = (cfg.controller.period_s / cfg.plant.step_s).round() as usize;
    let m = cfg.safety.joint_limit_margin;
    let limits = if cfg.safety.joint_limits {
        let arm = load_arm(cfg).map_err(err)?;
        Some(
            arm.model()
                .joints
                .iter()
                .map(|j| (j.lower - m, j.upper + m))
                .collect(),
        )
    } else {
        None
    };
    let mut d = SimDriver {
        node,
        reading: SensorReading::zeros(n),
        applied_v: [0.0; MAX_JOINTS],
        steps,
        limits,
        current_faults_seen: 0,
    };
    d.sync_applied();
    Ok(d)
}

/// The controller service's core: the experiment's [`ControllerNode`] plus the telemetry
/// recorder of the run (one row per sample, as `hfpc simulate` records it; the tool point is
/// computed from the measured joint positions — the truth when the sensors are ideal).
pub struct ControllerAdapter {
    node: ControllerNode,
    kind: ControllerKind,
    initial: Vec<f64>,
    reading: SensorReading,
    // Telemetry: the row of the cycle, streamed when a file was asked for.
    layout: TelemetryLayout,
    row: crate::telemetry_stream::Row,
    stream: Option<crate::telemetry_stream::TelemetryStream>,
    arm: Arm,
    plane: Plane,
    frame: ComplianceFrame,
    supply_v: Vec<f64>,
    applied_v: Vec<f64>,
    desired_force_n: f64,
    tracking_error_m: f64,
    // What the cycle leaves for its row ([`ControllerCore::record_cycle`]): the demanded
    // voltages, the reference x_pd(t_k), the tool position, the fault bits, the durations.
    demanded_v: Vec<f64>,
    reference_position_m: nalgebra::Vector2<f64>,
    tool_position_m: nalgebra::Vector3<f64>,
    tool_in_plane_m: nalgebra::Vector2<f64>,
    faults: u32,
    pending: Option<(u64, u64)>,
    // The core's own split (ControllerCore::profile): law step, telemetry.
    law_ns: hfpc_rt::LatencyHistogram,
    telemetry_ns: hfpc_rt::LatencyHistogram,
}

impl ControllerCore for ControllerAdapter {
    fn n_joints(&self) -> usize {
        self.applied_v.len()
    }
    fn n_params(&self) -> usize {
        self.initial.len()
    }
    fn adaptive(&self) -> bool {
        self.kind == ControllerKind::Adaptive
    }
    fn initial_estimate(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.initial);
    }
    fn cycle(
        &mut self,
        js: &JointState,
        fs: &ForceSensor,
        pi_hat: &[f64],
        cmd: &mut MotorCommand,
        sig: &mut bus::AdaptationSignals,
    ) -> Result<bool, CoreError> {
        bus_to_reading(js, fs, &mut self.reading);
        let n = self.applied_v.len();
        let t_law = hfpc_rt::monotonic_ns();
        let step = self.node.step(&self.reading, pi_hat);
        let t_telemetry = hfpc_rt::monotonic_ns();
        cmd.n_joints = n as u32;
        cmd.enable = 1;
        cmd.voltage_v[..n].copy_from_slice(&step.voltages_v[..n]);
        self.demanded_v.copy_from_slice(&step.voltages_v[..n]);
        // Converted straight into the bus message the service sends (one copy of the ~2.6 kB
        // body per cycle).
        let has_signals = match step.signals {
            Some(s) => {
                signals_to_bus(s, sig);
                true
            }
            None => false,
        };
        let fault = step.fault.as_ref().map(|e| CoreError(e.to_string()));
        let reference = step.reference;

        // The tracking limit needs the tool's position before the command leaves: the
        // placements of the measured q, without the velocities and the Jacobian of
        // `ArmDynamics::tool_point` (the same placements, so the same position).
        let tool = self.arm.tool_frame();
        let (model, data) = self.arm.parts_mut();
        forward_kinematics(model, data, &self.reading.q);
        let p = frame_placement(model, data, tool).trans;
        self.tool_position_m = p;
        self.tool_in_plane_m = self.frame.in_plane(&p);
        self.reference_position_m = reference.position_m;
        self.tracking_error_m = (self.tool_in_plane_m - reference.position_m).norm();
        self.faults = if fault.is_some() { FAULT_CONTROLLER } else { 0 };
        self.pending = Some((
            t_telemetry.saturating_sub(t_law),
            hfpc_rt::monotonic_ns().saturating_sub(t_telemetry),
        ));
        match fault {
            Some(e) => Err(e),
            None => Ok(has_signals),
        }
    }
    fn record_cycle(&mut self, pi_hat: &[f64]) {
        let Some((law_ns, tool_ns)) = self.pending.take() else {
            return;
        };
        let t_row = hfpc_rt::monotonic_ns();
        // Telemetry row (the same fields and flags as the single-process runner).
        let n = self.applied_v.len();
        let mut faults = self.faults;
        let ok = self.demanded_v.iter().all(|u| u.is_finite());
        let mut saturated = false;
        for j in 0..n {
            let u = if ok { self.demanded_v[j] } else { 0.0 };
            let s = self.supply_v[j];
            let a = u.clamp(-s, s);
            saturated |= a != u;
            self.applied_v[j] = a;
        }
        if !ok {
            faults |= FAULT_CONTROLLER;
        }
        if saturated {
            faults |= FAULT_SATURATED;
        }
        if self.reading.normal_force_n.is_nan() || self.reading.normal_force_n <= 0.0 {
            faults |= FAULT_CONTACT_LOST;
        }
        let p = self.tool_position_m;
        let row = TelemetrySample {
            t_s: self.reading.t_s,
            q: self.reading.q.as_slice(),
            qd: self.reading.qd.as_slice(),
            current_a: self.reading.current_a.as_slice(),
            voltage_demanded_v: &self.demanded_v,
            voltage_applied_v: &self.applied_v,
            tool_position_m: p,
            reference_position_m: self.frame.to_world(&self.reference_position_m),
            tool_in_plane_m: self.tool_in_plane_m,
            reference_in_plane_m: self.reference_position_m,
            normal_force_n: self.reading.normal_force_n,
            desired_force_n: self.desired_force_n,
            phi_m: self.plane.signed_distance(&p),
            params: pi_hat,
            faults,
        };
        if let Some(stream) = self.stream.as_mut() {
            // Dimensions come from the same model: filling the row cannot fail.
            if self.layout.fill_row(&row, self.row.values_mut()).is_ok() {
                stream.push(&self.row);
            }
        }
        self.law_ns.record(law_ns);
        self.telemetry_ns
            .record(tool_ns.saturating_add(hfpc_rt::monotonic_ns().saturating_sub(t_row)));
    }
    fn start_telemetry(&mut self, path: &std::path::Path, lockstep: bool) -> Result<(), CoreError> {
        self.stream = Some(crate::telemetry_stream::TelemetryStream::create(
            path,
            &self.layout,
            lockstep,
        )?);
        Ok(())
    }
    fn finish_telemetry(&mut self) -> Result<Option<(u64, u64)>, CoreError> {
        match self.stream.take() {
            Some(mut s) => Ok(Some((s.finish()?, s.dropped))),
            None => Ok(None),
        }
    }
    fn tracking_error_m(&self) -> f64 {
        self.tracking_error_m
    }
    fn profile(&self) -> Option<CoreProfile> {
        Some(CoreProfile {
            law: self.law_ns.percentiles(),
            telemetry: self.telemetry_ns.percentiles(),
        })
    }
}

/// The telemetry layout of a deployment's model.
pub fn telemetry_layout(arm: &Arm) -> TelemetryLayout {
    TelemetryLayout {
        prismatic: arm
            .model()
            .joints
            .iter()
            .map(|j| j.kind == JointKind::Prismatic)
            .collect(),
        num_params: arm.num_base_params(),
    }
}

/// The controller core of a deployment (telemetry off until
/// [`ControllerCore::start_telemetry`]).
pub fn controller_core(cfg: &Config) -> Result<Box<dyn ControllerCore>, CoreError> {
    let node = ControllerNode::from_config(cfg).map_err(err)?;
    let arm = load_arm(cfg).map_err(err)?;
    let n = arm.dof();
    let initial = initial_estimate(cfg, arm.base_params()).map_err(err)?;
    let (plane, frame) = frame_from_config(cfg).map_err(err)?;
    let layout = telemetry_layout(&arm);
    let row = crate::telemetry_stream::Row::new(layout.width());
    Ok(Box::new(ControllerAdapter {
        kind: cfg.controller.kind,
        node,
        initial,
        reading: SensorReading::zeros(n),
        layout,
        row,
        stream: None,
        arm,
        plane,
        frame,
        supply_v: cfg.motors.iter().map(|m| m.supply_voltage_v).collect(),
        applied_v: vec![0.0; n],
        desired_force_n: cfg.task.desired_force_n,
        tracking_error_m: f64::NAN,
        demanded_v: vec![0.0; n],
        reference_position_m: nalgebra::Vector2::zeros(),
        tool_position_m: nalgebra::Vector3::zeros(),
        tool_in_plane_m: nalgebra::Vector2::zeros(),
        faults: 0,
        pending: None,
        law_ns: hfpc_rt::LatencyHistogram::new(),
        telemetry_ns: hfpc_rt::LatencyHistogram::new(),
    }))
}

/// The estimator service's core: the experiment's [`EstimatorNode`].
pub struct EstimatorAdapter {
    node: EstimatorNode,
    signals: control::AdaptationSignals,
    p: usize,
}

impl EstimatorCore for EstimatorAdapter {
    fn n_params(&self) -> usize {
        self.p
    }
    fn initial_estimate(&self, out: &mut [f64]) {
        out.copy_from_slice(self.node.estimate());
    }
    fn update(&mut self, sig: &bus::AdaptationSignals, out: &mut [f64]) -> Result<(), CoreError> {
        signals_from_bus(sig, &mut self.signals);
        let before = self.node.rejected_updates();
        out.copy_from_slice(self.node.update(&self.signals));
        if self.node.rejected_updates() > before {
            return Err(CoreError(
                "the estimator refused the adaptation signals".into(),
            ));
        }
        Ok(())
    }
}

/// The estimator core of a deployment.
pub fn estimator_core(cfg: &Config) -> Result<Box<dyn EstimatorCore>, CoreError> {
    let arm = load_arm(cfg).map_err(err)?;
    let node = EstimatorNode::from_config(cfg, arm.base_params()).map_err(err)?;
    let p = node.estimate().len();
    Ok(Box::new(EstimatorAdapter {
        node,
        signals: control::AdaptationSignals::default(),
        p,
    }))
}

/// Build the cores of every role from `cfg` (robot files, start state, reference, controller,
/// estimator) and drop them: a configuration is valid for the whole deployment or for none of
/// its services, and a bad value is reported, naming the key, before anything starts. With
/// `plant = false` the plant core is skipped (an external driver plays the plant).
pub fn preflight(cfg: &Config, plant: bool) -> Result<(), (bus::Role, CoreError)> {
    estimator_core(cfg).map_err(|e| (bus::Role::Estimator, e))?;
    controller_core(cfg).map_err(|e| (bus::Role::Controller, e))?;
    if plant {
        driver_from_config(cfg).map_err(|e| (bus::Role::Plant, e))?;
    }
    Ok(())
}
