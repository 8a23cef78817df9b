//! Construction of the node cores from the configuration: the bridge between the services and
//! the experiment's per-period computations (the same code `hfpc simulate` runs).

use crate::config::Config;
use crate::rt::cores::{ControllerCore, CoreError, EstimatorCore, PlantCore};
use crate::task::Reference;

/// Duration of the reference (spec §4): holds, laps, final hold.
pub fn reference_duration_s(cfg: &Config) -> Result<f64, CoreError> {
    Reference::from_config(&cfg.task)
        .map(|r| r.duration_s())
        .map_err(|e| CoreError(format!("task: {e}")))
}

/// The plant core of a deployment.
pub fn plant_core(_cfg: &Config) -> Result<Box<dyn PlantCore>, CoreError> {
    Err(CoreError(
        "the plant node core is not wired in yet (needs the experiment branch)".into(),
    ))
}

/// The controller core of a deployment.
pub fn controller_core(_cfg: &Config) -> Result<Box<dyn ControllerCore>, CoreError> {
    Err(CoreError(
        "the controller node core is not wired in yet (needs the experiment branch)".into(),
    ))
}

/// The estimator core of a deployment.
pub fn estimator_core(_cfg: &Config) -> Result<Box<dyn EstimatorCore>, CoreError> {
    Err(CoreError(
        "the estimator node core is not wired in yet (needs the experiment branch)".into(),
    ))
}
