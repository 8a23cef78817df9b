//! The configuration mapped onto each domain crate's own constructors: the one place where the
//! TOML tree meets the controller, the plant and the start state. The domain crates take their
//! own sections (`ControllerConfig`, `MotorConfig`, `TaskConfig`, ...) and never the whole
//! [`Config`].

use crate::Config;
use hfpc_control::estimator::prior_params;
use hfpc_control::{AdaptiveController, ControlError, DelayTarget, HybridController};
use hfpc_dynamics::ArmDynamics;
use hfpc_sim::{Contact, ContactModel, InitialStateOptions, Motor, Plant, PlantError};
use hfpc_task::{ComplianceFrame, Plane};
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
    c.with_actuation_delay(config.plant.actuation_delay_s, DelayTarget::default())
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
    )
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
    let contact = Contact::with_model(contact_model, &cfg.contact, &cfg.task)?;
    Plant::new(model, motors, contact, cfg.plant.step_s, &cfg.plant.sensors)
}

/// Start-state options of a config: `plant.ik_seed`.
pub fn initial_state_options(cfg: &Config) -> InitialStateOptions {
    InitialStateOptions {
        ik_seed: cfg.plant.ik_seed.clone(),
        ..InitialStateOptions::default()
    }
}
