//! The configuration mapped onto each domain crate's own constructors: the one place where the
//! TOML tree meets the controller, the plant and the start state. The domain crates take their
//! own sections (`ControllerConfig`, `MotorConfig`, `TaskConfig`, ...) and never the whole
//! [`Config`].

use crate::Config;
use hfpc_control::estimator::prior_params;
use hfpc_control::{AdaptiveController, ControlError, DelayTarget, HybridController};
use hfpc_dynamics::ArmDynamics;
use hfpc_sim::{
    Contact, ContactModel, InitialStateOptions, Motor, Plant, PlantError, ScenarioKind,
};
use hfpc_task::{ComplianceFrame, Plane, Triangle};
use nalgebra::Vector3;

/// The compliance frame of the task section: R_c rows (t1, t2, n), origin C0 (spec §4).
pub fn compliance_frame(config: &Config) -> Result<ComplianceFrame, ControlError> {
    let t = &config.task;
    let plane = Plane::new(t.plane_normal, t.plane_offset)
        .ok_or_else(|| ControlError::config("task.plane_normal", "must be finite and nonzero"))?;
    Ok(ComplianceFrame::new(
        &plane,
        Vector3::from(t.triangle_centroid_m),
    ))
}

/// [`AdaptiveController::new`] with the frame, gains, motors and f_d of a whole config,
/// compensating the actuation delay `plant.actuation_delay_s` when it is > 0 (the caller
/// resolves it for the run mode, [`Config::resolve_mode`]).
pub fn adaptive_controller(
    config: &Config,
    model: Box<dyn ArmDynamics + Send>,
) -> Result<AdaptiveController, ControlError> {
    let frame = compliance_frame(config)?;
    let c = AdaptiveController::new(
        model,
        frame,
        &config.controller,
        &config.motors,
        config.task.desired_force_n,
    )?;
    c.with_actuation_delay(config.plant.actuation_delay_s, DelayTarget::default())?
        .with_normal_estimate(&config.normal_estimate)
}

/// [`HybridController::new`] from a whole config; the prior is π ∘ `adaptation.prior_scale`.
pub fn hybrid_controller(
    config: &Config,
    model: Box<dyn ArmDynamics + Send>,
) -> Result<HybridController, ControlError> {
    let frame = compliance_frame(config)?;
    let prior = prior_params(model.base_params(), &config.adaptation)?;
    HybridController::new(
        model,
        frame,
        &config.hybrid,
        &config.motors,
        config.controller.period_s,
        config.task.desired_force_n,
        &prior,
    )?
    .with_normal_estimate(&config.normal_estimate)
}

/// Plant of a config (motors, contact of `contact.model`, `plant.step_s`, sensors), at rest
/// at q = 0 (see [`Plant::reset_to_start`]).
pub fn plant(model: Box<dyn ArmDynamics + Send>, cfg: &Config) -> Result<Plant, PlantError> {
    plant_with_contact(model, cfg, cfg.contact.model)
}

/// Like [`plant`] with another contact model.
pub fn plant_with_contact(
    model: Box<dyn ArmDynamics + Send>,
    cfg: &Config,
    contact_model: ContactModel,
) -> Result<Plant, PlantError> {
    let motors = cfg
        .motors
        .iter()
        .enumerate()
        .map(|(i, m)| Motor::from_config(i, m))
        .collect::<Result<Vec<_>, _>>()?;
    let mut contact = Contact::with_model(contact_model, &cfg.contact, &cfg.task)?;
    if cfg.scenario.kind == ScenarioKind::TiltedPlane {
        contact.plane = tilted_plane(cfg)?;
    }
    Plant::new(model, motors, contact, cfg.plant.step_s, &cfg.plant.sensors)
}

/// The real plane of the `tilted_plane` scenario: the `task` plane rotated by
/// `scenario.tilt_angle_deg` about the line through the start contact point (vertex A of the
/// triangle) along the in-plane part of `scenario.tilt_axis` ([`Plane::tilted`]). The
/// controller keeps the nominal plane of `task` ([`compliance_frame`]).
pub fn tilted_plane(cfg: &Config) -> Result<Plane, PlantError> {
    let t = &cfg.task;
    let bad = |key: &str, message: String| PlantError::Config {
        key: key.into(),
        message,
    };
    let nominal = Plane::new(t.plane_normal, t.plane_offset)
        .ok_or_else(|| bad("task.plane_normal", "must be finite and non-zero".into()))?;
    let triangle = Triangle::from_config(t).map_err(|e| bad("task", e.to_string()))?;
    let s = &cfg.scenario;
    nominal
        .tilted(
            Vector3::from(s.tilt_axis),
            triangle.vertex_world(0),
            s.tilt_angle_deg.to_radians(),
        )
        .ok_or_else(|| {
            bad(
                "scenario.tilt_axis",
                format!(
                    "must be finite and not parallel to the plane normal {:?}, got {:?}",
                    t.plane_normal, s.tilt_axis
                ),
            )
        })
}

/// Start-state options of a config: `plant.ik_seed`.
pub fn initial_state_options(cfg: &Config) -> InitialStateOptions {
    InitialStateOptions {
        ik_seed: cfg.plant.ik_seed.clone(),
        ..InitialStateOptions::default()
    }
}
