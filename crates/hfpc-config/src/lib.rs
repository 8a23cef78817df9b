//! The deployment configuration: one typed, documented struct tree loaded from TOML.
//!
//! One file (`config/paper.toml`) describes the whole task graph — robot, motors, task, contact,
//! plant, controller, adaptation and the runtime of every service — like copper-rs's single
//! config. Loading is strict: unknown keys are refused, every type error names its dotted key
//! (via `serde_path_to_error`), and [`Config::validate`] names the key and the reason of every
//! semantic error. Paths inside the file are relative to the file's directory.
//!
//! Units are SI; every key carries its unit in its name where it is not obvious.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod bridge;
pub mod build;

pub use bridge::{BridgeConfig, BridgeMode};

pub use hfpc_settings::{apply_override, ConfigError};

pub use hfpc_control::params::{
    AdaptationConfig, ControllerConfig, ControllerKind, HybridConfig, NormalEstimateConfig,
};
pub use hfpc_model::motor::MotorConfig;
use hfpc_msgs::Limits;
pub use hfpc_rt::process::LogFormat;
pub use hfpc_rt::sched::SchedConfig;
pub use hfpc_sim::params::{
    ContactConfig, ContactModel, ScenarioConfig, ScenarioKind, SensorConfig,
};
pub use hfpc_task::params::{Profile, TaskConfig};

/// The whole deployment.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Robot description and locked joints.
    pub robot: RobotConfig,
    /// One DC motor per active joint, in joint order.
    pub motors: Vec<MotorConfig>,
    /// Contact plane, triangle, reference profile, desired force.
    pub task: TaskConfig,
    /// Contact model of the simulated plant.
    pub contact: ContactConfig,
    /// Plant simulation (integration step, sensors).
    pub plant: PlantConfig,
    /// Controller selection, period and gains.
    pub controller: ControllerConfig,
    /// Parameter adaptation (estimator).
    #[serde(default)]
    pub adaptation: AdaptationConfig,
    /// Gains of the classic hybrid force/position baseline (spec §8c).
    #[serde(default)]
    pub hybrid: HybridConfig,
    /// Online contact-normal estimate of the paper's law (opt-in, docs/improvements.md §7).
    #[serde(default)]
    pub normal_estimate: NormalEstimateConfig,
    /// A change of the real plant the controller is not told of: a payload picked up, a
    /// tilted plane (docs/improvements.md §7); `none` by default.
    #[serde(default)]
    pub scenario: ScenarioConfig,
    /// Experiment length and outputs.
    #[serde(default)]
    pub experiment: ExperimentConfig,
    /// Processes, bus and real-time settings.
    #[serde(default)]
    pub runtime: RuntimeConfig,
    /// Safe-stop limits of the controller and the drive protections (docs/safety.md).
    #[serde(default)]
    pub safety: SafetyConfig,
    /// The bus across hosts (`hfpc bridge`, docs/deploy.md); not used by the services.
    #[serde(default)]
    pub bridge: BridgeConfig,
    /// Directory of the config file (set by the loader; paths are resolved against it).
    #[serde(skip)]
    pub base_dir: PathBuf,
}

/// Robot description.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// URDF file (relative to the config file).
    pub urdf: PathBuf,
    /// Frame whose origin is the tool point in contact with the surface.
    pub tool_frame: String,
    /// Joints held at a fixed value (rad or m), removed from the model.
    #[serde(default)]
    pub locked_joints: BTreeMap<String, f64>,
    /// Optional named base-parameter definition (relative to the config file).
    #[serde(default)]
    pub base_params: Option<PathBuf>,
    /// Gravity vector in the world frame (m/s²).
    #[serde(default = "default_gravity")]
    pub gravity_mps2: [f64; 3],
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}

/// Plant simulation.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlantConfig {
    /// RK4 integration step (s); the control period must be a whole multiple of it.
    pub step_s: f64,
    /// Seed of the inverse kinematics of the start configuration (one value per active
    /// joint): selects the IK branch. Default: the midpoint of the joint limits.
    #[serde(default)]
    pub ik_seed: Option<Vec<f64>>,
    /// Sensor models.
    #[serde(default)]
    pub sensors: SensorConfig,
    /// Actuation delay d (s) of simulated time (`hfpc simulate`, lockstep): the drive latches
    /// the command answering the sample taken at t_k at the fixed instant t_k + d and holds it
    /// until the next latch (over [t_k, t_k + d) the previous command still acts). A whole
    /// multiple of `step_s`, 0 <= d <= `controller.period_s`. The plant (latch instant) and the
    /// controller (compensation, spec §7.4) both read this one value. 0 (default) = the
    /// command acts at the sample instant (the spec's zero-delay results). In real-time mode
    /// the services use `runtime.realtime_actuation_delay_s` instead ([`Config::resolve_mode`]).
    #[serde(default)]
    pub actuation_delay_s: f64,
    /// Who plays the plant in `hfpc-plant` (docs/driver.md §9): the simulated arm, or a
    /// mock drive without physics (bring-up of the bus, timing and protections).
    #[serde(default)]
    pub driver: DriverKind,
}

/// The drive implementation `hfpc-plant` serves (`hfpc_driver`).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum DriverKind {
    /// The simulated arm + DC motors + contact (spec §1–§6).
    #[default]
    Simulated,
    /// Joints at rest at `plant.ik_seed`, stalled-motor currents u/R, constant contact force.
    Mock,
}

/// Experiment length and outputs.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Duration (s); default: the end of the reference (holds and laps).
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// Transient window dropped after t = 0 and every corner by the "after transients" metrics (s).
    #[serde(default = "default_transient")]
    pub transient_window_s: f64,
}

fn default_transient() -> f64 {
    0.2
}

/// Processes, bus and real-time settings.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RuntimeConfig {
    /// Root of every service name (`<root>/joint_state`, ...).
    pub service_root: String,
    /// iceoryx2 global prefix (isolates runs from each other); none = iceoryx2's default.
    #[serde(default)]
    pub iceoryx2_prefix: Option<String>,
    /// The plant zeroes the voltages after this many consecutive missed commands.
    pub watchdog_missed_commands: u32,
    /// Diagnostics publication rate (Hz).
    pub diagnostics_rate_hz: f64,
    /// Real time: the controller flags "adaptation frozen" (and keeps its last estimate) when
    /// the newest estimate is older than this (s).
    #[serde(default = "default_estimator_timeout")]
    pub estimator_timeout_s: f64,
    /// Log format of the services.
    #[serde(default)]
    pub log_format: LogFormat,
    /// Actuation delay d (s) of real-time mode: every service started with `--mode realtime`
    /// (and the MuJoCo driver) uses it as `plant.actuation_delay_s` ([`Config::resolve_mode`]),
    /// so the plant's latch instant t_k + d and the controller's compensation agree. A whole
    /// multiple of `plant.step_s`, 0 < d <= `controller.period_s` (a command must have time to
    /// arrive; a command sent after t_k + d is a deadline miss). Default 0.4 ms: with the
    /// time-triggered controller the release build's sample→command latency from t_k on the
    /// shared 2-core test host is 0.14–0.16 ms at p50 and 0.20–0.21 ms at p99
    /// (docs/performance.md "Time-triggered controller"), the test build's (physics at
    /// opt-level 3) 0.15 / 0.20 ms; a smaller d is a smaller actuation delay to compensate.
    /// The compensation keeps the tracking of the zero-delay run up to d = 0.8 T
    /// (tests/actuation_delay.rs).
    #[serde(default = "default_realtime_actuation_delay")]
    pub realtime_actuation_delay_s: f64,
    /// Real time: the longest host stall (s) every service rides through (docs/safety.md). A
    /// service that wakes more than one period behind its own schedule was stopped with the
    /// host; up to this bound the missed commands, old samples and late estimates of that
    /// stall are not faults (the commands in force are held, the loop resumes), and they are
    /// counted as `host_stalls`. A controller that is gone while the plant runs on time still
    /// trips the watchdog after `watchdog_missed_commands` periods. 0 = ride through nothing;
    /// at most 1 s. Default 0.15 s: stalls of 20–71 ms are seen on the shared test host.
    #[serde(default = "default_host_stall_ride_through")]
    pub host_stall_ride_through_s: f64,
    /// Real time: the controller's offset within the period (s). It wakes on its own absolute
    /// `CLOCK_MONOTONIC` timer at t_k + offset (t_k = the plant's scheduled sampling instant,
    /// the sample's `stamp_ns`) and takes the newest sample from shared memory: no event
    /// wakeup on the path sample → command. At least the plant's time from t_k to publishing
    /// sample k (its wakeup and the physics of one period); offset + `controller_spin_s` <
    /// `realtime_actuation_delay_s` (the command must leave before the latch).
    #[serde(default = "default_controller_offset")]
    pub controller_offset_s: f64,
    /// Real time: how long the controller busy-polls shared memory for sample k after waking
    /// at t_k + offset (s). Past it, it polls in short sleeps until the last instant from which
    /// its command can still make the latch t_k + d, and only then treats the sample as missing.
    #[serde(default = "default_controller_spin")]
    pub controller_spin_s: f64,
    /// Real time: the estimator's offset within the period (s). It wakes on its own absolute
    /// `CLOCK_MONOTONIC` timer at t_k + offset (t_k read off the signals' stamps, the plant's
    /// grid) and integrates the adaptation signals queued since: no event wakeup on the
    /// controller's path (a notification that wakes another process cost the controller's
    /// cycle 11 µs at p50, a third of it, docs/performance.md). After the latch t_k + d, by
    /// which the controller's signals for sample k are out (a command that missed its latch
    /// sends none), and before the next period, so that the controller's cycle k + 1 finds the
    /// estimate answering k. Must be in (`realtime_actuation_delay_s`, `controller.period_s`);
    /// unset: a quarter of the way from the first to the second ([`Config::estimator_offset_s`]).
    #[serde(default)]
    pub estimator_offset_s: Option<f64>,
    /// Lockstep: how long a service polls shared memory for the input of its period before it
    /// blocks on the event (s; 0 = block at once). A hand-off found while spinning costs no
    /// kernel wakeup; a spin that outlasts the peer's work takes a CPU from it. Default 0: on
    /// the shared 2-core test host a 50 µs spin measured 0.24× the single process against
    /// 0.43× without (docs/performance.md "Lockstep hand-off").
    #[serde(default = "default_lockstep_spin")]
    pub lockstep_spin_s: f64,
    /// Plant scheduling.
    #[serde(default)]
    pub plant: SchedConfig,
    /// Controller scheduling.
    #[serde(default)]
    pub controller: SchedConfig,
    /// Estimator scheduling.
    #[serde(default)]
    pub estimator: SchedConfig,
}

fn yes() -> bool {
    true
}

fn default_estimator_timeout() -> f64 {
    0.05
}

/// Safe-stop limits and drive protections (docs/safety.md). A tripped limit zeroes the
/// voltages (`enable = 0`) and latches a fault until `hfpc enable`. `inf` disables a limit.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SafetyConfig {
    /// Controller, real time: a sample older than this when it is processed (now − its
    /// `stamp_ns`) is stale → safe stop (s).
    #[serde(default = "default_max_input_age")]
    pub max_input_age_s: f64,
    /// Controller, real time: no new sample for this long → "plant absent" (no commands; not a
    /// fault, the controller resumes when samples return) (s).
    #[serde(default = "default_plant_timeout")]
    pub plant_timeout_s: f64,
    /// Controller: the measured normal force stays ≤ 0 (contact lost) longer than this → safe
    /// stop (s).
    #[serde(default = "default_max_contact_loss")]
    pub max_contact_loss_s: f64,
    /// Controller: in-plane distance of the tool point to the reference beyond this → safe
    /// stop (m).
    #[serde(default = "default_max_tracking_error")]
    pub max_tracking_error_m: f64,
    /// Plant/driver: trip when a joint leaves its URDF limits [lower − margin, upper + margin]
    /// (m or rad; negative = soft limits inside the URDF range).
    #[serde(default)]
    pub joint_limit_margin: f64,
    /// Plant/driver: joint-limit protection on (uses the URDF limits).
    #[serde(default = "yes")]
    pub joint_limits: bool,
}

fn default_max_input_age() -> f64 {
    0.05
}
fn default_plant_timeout() -> f64 {
    0.05
}
fn default_max_contact_loss() -> f64 {
    0.1
}
fn default_max_tracking_error() -> f64 {
    0.05
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            max_input_age_s: default_max_input_age(),
            plant_timeout_s: default_plant_timeout(),
            max_contact_loss_s: default_max_contact_loss(),
            max_tracking_error_m: default_max_tracking_error(),
            joint_limit_margin: 0.0,
            joint_limits: true,
        }
    }
}

fn default_realtime_actuation_delay() -> f64 {
    4.0e-4
}

fn default_host_stall_ride_through() -> f64 {
    0.15
}

fn default_controller_offset() -> f64 {
    1.0e-4
}

fn default_controller_spin() -> f64 {
    1.5e-4
}

fn default_lockstep_spin() -> f64 {
    0.0
}

impl Default for RuntimeConfig {
    fn default() -> Self {
        RuntimeConfig {
            service_root: "hfpc/paper4dof".into(),
            iceoryx2_prefix: None,
            watchdog_missed_commands: 20,
            diagnostics_rate_hz: 10.0,
            estimator_timeout_s: default_estimator_timeout(),
            log_format: LogFormat::Human,
            realtime_actuation_delay_s: default_realtime_actuation_delay(),
            host_stall_ride_through_s: default_host_stall_ride_through(),
            controller_offset_s: default_controller_offset(),
            controller_spin_s: default_controller_spin(),
            estimator_offset_s: None,
            lockstep_spin_s: default_lockstep_spin(),
            plant: SchedConfig::default(),
            controller: SchedConfig::default(),
            estimator: SchedConfig::default(),
        }
    }
}

impl Config {
    /// The bus validation limits of this deployment ([`Limits::new`]): its motors, its base
    /// parameters (`adaptation.prior_scale`), its largest supply voltage and current limit.
    pub fn bus_limits(&self) -> Limits {
        let supply = self
            .motors
            .iter()
            .map(|m| m.supply_voltage_v)
            .fold(0.0_f64, f64::max);
        let imax = self
            .motors
            .iter()
            .map(|m| m.current_limit_a)
            .fold(0.0_f64, f64::max);
        Limits::new(
            self.motors.len() as u32,
            self.adaptation.prior_scale.len() as u32,
            supply,
            imax,
        )
    }

    /// Load, apply `--set dotted.key=value` overrides, and validate.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text, path, hfpc_settings::base_dir(path), overrides)
    }

    /// Parse from TOML text (`origin` is only used in messages).
    pub fn from_toml_str(
        text: &str,
        origin: &Path,
        base_dir: PathBuf,
        overrides: &[String],
    ) -> Result<Config, ConfigError> {
        let value = hfpc_settings::parse_value(text, origin, overrides)?;
        let mut cfg: Config = hfpc_settings::deserialize(value)?;
        cfg.base_dir = base_dir;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Make `plant.actuation_delay_s` the effective actuation delay d of the run mode: in real
    /// time (`realtime = true`) it becomes `runtime.realtime_actuation_delay_s`; simulated time
    /// (`hfpc simulate`, lockstep) keeps `plant.actuation_delay_s`. Every process calls this
    /// with its mode right after loading, so the plant and the controller use the same d.
    pub fn resolve_mode(&mut self, realtime: bool) {
        if realtime {
            self.plant.actuation_delay_s = self.runtime.realtime_actuation_delay_s;
        }
    }

    /// The estimator's offset within the period in real time (s): `runtime.estimator_offset_s`,
    /// or, unset, d + (T − d)/4 between the latch t_k + d and the next sample t_k + T. Either
    /// side of the window fails the same way (the estimate answering k comes after t_{k+1}),
    /// but not as often: signals leave after their command, a few µs of code after it made the
    /// latch, while the estimator's own wakeup is late by tens to hundreds of µs on a loaded
    /// host; so the wakeup is put nearer the latch, leaving 3/4 of the window for its lateness.
    pub fn estimator_offset_s(&self) -> f64 {
        let d = self.runtime.realtime_actuation_delay_s;
        self.runtime
            .estimator_offset_s
            .unwrap_or(d + 0.25 * (self.controller.period_s - d))
    }

    /// Resolve a path from the config against the config file's directory.
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base_dir.join(p)
        }
    }

    /// Semantic checks; each error names the key and the reason.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let finite = |key: &str, v: f64| -> Result<(), ConfigError> {
            if v.is_finite() {
                Ok(())
            } else {
                Err(ConfigError::key(key, format!("must be finite, got {v}")))
            }
        };
        let positive = |key: &str, v: f64| -> Result<(), ConfigError> {
            finite(key, v)?;
            if v > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::key(key, format!("must be > 0, got {v}")))
            }
        };
        let non_negative = |key: &str, v: f64| -> Result<(), ConfigError> {
            finite(key, v)?;
            if v >= 0.0 {
                Ok(())
            } else {
                Err(ConfigError::key(key, format!("must be >= 0, got {v}")))
            }
        };

        if self.robot.tool_frame.is_empty() {
            return Err(ConfigError::key("robot.tool_frame", "must not be empty"));
        }
        for (name, v) in &self.robot.locked_joints {
            finite(&format!("robot.locked_joints.{name}"), *v)?;
        }
        for (i, g) in self.robot.gravity_mps2.iter().enumerate() {
            finite(&format!("robot.gravity_mps2[{i}]"), *g)?;
        }

        if self.motors.is_empty() {
            return Err(ConfigError::key("motors", "at least one motor is required"));
        }
        for (i, m) in self.motors.iter().enumerate() {
            let k = |f: &str| format!("motors[{i}].{f}");
            positive(&k("inductance_h"), m.inductance_h)?;
            positive(&k("resistance_ohm"), m.resistance_ohm)?;
            positive(&k("torque_constant_nm_per_a"), m.torque_constant_nm_per_a)?;
            positive(&k("back_emf_v_per_rad_s"), m.back_emf_v_per_rad_s)?;
            positive(&k("gear_ratio"), m.gear_ratio)?;
            positive(&k("supply_voltage_v"), m.supply_voltage_v)?;
            non_negative(&k("rotor_inertia_kg_m2"), m.rotor_inertia_kg_m2)?;
            non_negative(&k("viscous_friction"), m.viscous_friction)?;
            non_negative(&k("coulomb_friction"), m.coulomb_friction)?;
            positive(&k("current_limit_a"), m.current_limit_a)?;
            if self.motors[..i].iter().any(|o| o.joint == m.joint) {
                return Err(ConfigError::key(
                    k("joint"),
                    format!("joint `{}` has two motors", m.joint),
                ));
            }
        }

        let t = &self.task;
        for (i, v) in t.plane_normal.iter().enumerate() {
            finite(&format!("task.plane_normal[{i}]"), *v)?;
        }
        let nn = t.plane_normal.iter().map(|v| v * v).sum::<f64>().sqrt();
        if nn < 1e-12 {
            return Err(ConfigError::key("task.plane_normal", "must not be zero"));
        }
        finite("task.plane_offset", t.plane_offset)?;
        for (i, v) in t.triangle_centroid_m.iter().enumerate() {
            finite(&format!("task.triangle_centroid_m[{i}]"), *v)?;
        }
        let dist = (t
            .plane_normal
            .iter()
            .zip(t.triangle_centroid_m.iter())
            .map(|(a, c)| a * c)
            .sum::<f64>()
            + t.plane_offset)
            / nn;
        if dist.abs() > 1e-6 {
            return Err(ConfigError::key(
                "task.triangle_centroid_m",
                format!("must lie on the plane (distance {dist:.3e} m)"),
            ));
        }
        positive("task.triangle_side_m", t.triangle_side_m)?;
        finite("task.first_vertex_angle_deg", t.first_vertex_angle_deg)?;
        positive("task.speed_mps", t.speed_mps)?;
        positive("task.ramp_time_s", t.ramp_time_s)?;
        non_negative("task.hold_start_s", t.hold_start_s)?;
        non_negative("task.hold_end_s", t.hold_end_s)?;
        positive("task.rounded_filter_tau_s", t.rounded_filter_tau_s)?;
        positive("task.desired_force_n", t.desired_force_n)?;
        let ex = &t.excitation;
        non_negative("task.excitation.amplitude_m", ex.amplitude_m)?;
        positive("task.excitation.frequency_hz", ex.frequency_hz)?;
        finite("task.excitation.direction_deg", ex.direction_deg)?;
        positive("task.excitation.ramp_s", ex.ramp_s)?;

        let c = &self.contact;
        positive("contact.baumgarte_omega_rad_s", c.baumgarte_omega_rad_s)?;
        positive("contact.stiffness_n_per_m", c.stiffness_n_per_m)?;
        non_negative("contact.damping_n_s_per_m", c.damping_n_s_per_m)?;

        let p = &self.plant;
        positive("plant.step_s", p.step_s)?;
        if let Some(seed) = &p.ik_seed {
            if seed.len() != self.motors.len() {
                return Err(ConfigError::key(
                    "plant.ik_seed",
                    format!(
                        "needs one value per active joint ({}), got {}",
                        self.motors.len(),
                        seed.len()
                    ),
                ));
            }
            for (i, v) in seed.iter().enumerate() {
                finite(&format!("plant.ik_seed[{i}]"), *v)?;
            }
        }
        let s = &p.sensors;
        non_negative("plant.sensors.position_noise_std", s.position_noise_std)?;
        non_negative("plant.sensors.velocity_noise_std", s.velocity_noise_std)?;
        non_negative("plant.sensors.current_noise_std_a", s.current_noise_std_a)?;
        non_negative("plant.sensors.force_noise_std_n", s.force_noise_std_n)?;
        non_negative("plant.sensors.position_quantum", s.position_quantum)?;
        non_negative("plant.sensors.current_quantum_a", s.current_quantum_a)?;
        non_negative("plant.sensors.force_quantum_n", s.force_quantum_n)?;
        // The integrator must resolve the electrical time constant L/R (spec §2).
        for (i, m) in self.motors.iter().enumerate() {
            let tau_e = m.inductance_h / m.resistance_ohm;
            if p.step_s > 0.5 * tau_e {
                return Err(ConfigError::key(
                    "plant.step_s",
                    format!(
                        "{} s does not resolve motor {i}'s electrical time constant L/R = {tau_e:.3e} s (motors[{i}].inductance_h / motors[{i}].resistance_ohm; need step <= L/(2R))",
                        p.step_s
                    ),
                ));
            }
        }

        let k = &self.controller;
        positive("controller.period_s", k.period_s)?;
        let ratio = k.period_s / p.step_s;
        if (ratio - ratio.round()).abs() > 1e-9 || ratio.round() < 1.0 {
            return Err(ConfigError::key(
                "controller.period_s",
                format!(
                    "must be a whole multiple of plant.step_s = {} s, got {} s",
                    p.step_s, k.period_s
                ),
            ));
        }
        let whole_steps = |key: &str, d: f64| -> Result<(), ConfigError> {
            let r = d / p.step_s;
            if d > k.period_s * (1.0 + 1e-9) || (r - r.round()).abs() > 1e-6 {
                return Err(ConfigError::key(
                    key,
                    format!(
                        "must be a whole multiple of plant.step_s = {} s within [0, controller.period_s = {} s], got {d} s",
                        p.step_s, k.period_s
                    ),
                ));
            }
            Ok(())
        };
        non_negative("plant.actuation_delay_s", p.actuation_delay_s)?;
        whole_steps("plant.actuation_delay_s", p.actuation_delay_s)?;
        positive(
            "runtime.realtime_actuation_delay_s",
            self.runtime.realtime_actuation_delay_s,
        )?;
        whole_steps(
            "runtime.realtime_actuation_delay_s",
            self.runtime.realtime_actuation_delay_s,
        )?;
        // Stability of the backstepping error system (spec §7.5, A_s Hurwitz): K1, K2, K3 > 0;
        // a sampled controller cannot realise a gain beyond its sampling rate: K·T < 1.
        for (key, g) in [
            ("controller.k1_per_s", k.k1_per_s),
            ("controller.k2_per_s", k.k2_per_s),
            ("controller.k3_per_s", k.k3_per_s),
        ] {
            finite(key, g)?;
            if g <= 0.0 {
                return Err(ConfigError::key(
                    key,
                    format!("must be > 0 for stability (A_s Hurwitz, spec §7.5), got {g}"),
                ));
            }
            if g * k.period_s >= 1.0 {
                return Err(ConfigError::key(
                    key,
                    format!(
                        "{g} 1/s violates the sampling condition K·T < 1 with controller.period_s = {} s",
                        k.period_s
                    ),
                ));
            }
        }
        // Condition (30) of the paper becomes k_F > 0 with the force law of spec §7.3.
        finite("controller.force_gain", k.force_gain)?;
        if k.force_gain <= 0.0 {
            return Err(ConfigError::key(
                "controller.force_gain",
                format!(
                    "must be > 0 (stability condition (30) of the paper, k_F > 0), got {}",
                    k.force_gain
                ),
            ));
        }

        let a = &self.adaptation;
        positive("adaptation.gamma", a.gamma)?;
        non_negative("adaptation.gamma_force", a.gamma_force)?;
        if a.prior_scale.is_empty() {
            return Err(ConfigError::key(
                "adaptation.prior_scale",
                "one factor per base parameter is required",
            ));
        }
        for (i, v) in a.prior_scale.iter().enumerate() {
            positive(&format!("adaptation.prior_scale[{i}]"), *v)?;
        }
        positive(
            "adaptation.projection_radius_fraction",
            a.projection_radius_fraction,
        )?;
        positive(
            "adaptation.projection_epsilon_fraction",
            a.projection_epsilon_fraction,
        )?;
        non_negative("adaptation.normalization_margin", a.normalization_margin)?;
        if a.normalization_margin > 1.0 {
            return Err(ConfigError::key(
                "adaptation.normalization_margin",
                format!(
                    "must be in [0, 1] (0 = off; β > 1 lets the Euler step outgrow the \
                     Lyapunov decrease), got {}",
                    a.normalization_margin
                ),
            ));
        }
        non_negative(
            "adaptation.force_row_bandwidth_per_s",
            a.force_row_bandwidth_per_s,
        )?;
        // The rigid-contact force row is a delayed integrator x_{k+1} = x_k − ω_f T x_{k−1}:
        // its roots stay real (no ringing) for ω_f T ≤ 1/4.
        if a.force_row_bandwidth_per_s * k.period_s > 0.25 {
            return Err(ConfigError::key(
                "adaptation.force_row_bandwidth_per_s",
                format!(
                    "must be ≤ 0.25/controller.period_s = {} 1/s, got {}",
                    0.25 / k.period_s,
                    a.force_row_bandwidth_per_s
                ),
            ));
        }

        let ne = &self.normal_estimate;
        positive("normal_estimate.memory_s", ne.memory_s)?;
        if ne.memory_s < k.period_s {
            return Err(ConfigError::key(
                "normal_estimate.memory_s",
                format!(
                    "must be >= controller.period_s = {} s, got {}",
                    k.period_s, ne.memory_s
                ),
            ));
        }
        positive("normal_estimate.bandwidth_per_s", ne.bandwidth_per_s)?;
        if ne.bandwidth_per_s * k.period_s >= 1.0 {
            return Err(ConfigError::key(
                "normal_estimate.bandwidth_per_s",
                format!(
                    "{} 1/s violates ω_n·T < 1 with controller.period_s = {} s",
                    ne.bandwidth_per_s, k.period_s
                ),
            ));
        }
        positive("normal_estimate.min_speed_mps", ne.min_speed_mps)?;
        positive("normal_estimate.prior_weight", ne.prior_weight)?;
        positive("normal_estimate.max_tilt_deg", ne.max_tilt_deg)?;
        if ne.max_tilt_deg >= 90.0 {
            return Err(ConfigError::key(
                "normal_estimate.max_tilt_deg",
                format!(
                    "must be < 90 (the frame [t1; t2; n̂] must stay invertible), got {}",
                    ne.max_tilt_deg
                ),
            ));
        }

        let sc = &self.scenario;
        non_negative("scenario.payload_time_s", sc.payload_time_s)?;
        let periods = sc.payload_time_s / k.period_s;
        if (periods - periods.round()).abs() > 1e-6 {
            return Err(ConfigError::key(
                "scenario.payload_time_s",
                format!(
                    "must be a whole multiple of controller.period_s = {} s (the plant changes \
                     at a sample instant), got {} s",
                    k.period_s, sc.payload_time_s
                ),
            ));
        }
        positive("scenario.payload_mass_kg", sc.payload_mass_kg)?;
        positive("scenario.recovery_threshold_m", sc.recovery_threshold_m)?;
        finite("scenario.tilt_angle_deg", sc.tilt_angle_deg)?;
        if sc.tilt_angle_deg.abs() >= 90.0 {
            return Err(ConfigError::key(
                "scenario.tilt_angle_deg",
                format!("must be in (−90, 90), got {}", sc.tilt_angle_deg),
            ));
        }
        for (i, v) in sc.tilt_axis.iter().enumerate() {
            finite(&format!("scenario.tilt_axis[{i}]"), *v)?;
        }
        let axis = nalgebra::Vector3::from(sc.tilt_axis);
        let normal = nalgebra::Vector3::from(t.plane_normal) / nn;
        let in_plane = (axis - normal * normal.dot(&axis)).norm();
        if in_plane <= 1e-6 * axis.norm() {
            return Err(ConfigError::key(
                "scenario.tilt_axis",
                format!(
                    "must not be zero or parallel to task.plane_normal (the tilt axis lies in \
                     the plane), got {:?}",
                    sc.tilt_axis
                ),
            ));
        }

        let h = &self.hybrid;
        non_negative("hybrid.kp_n_per_m", h.kp_n_per_m)?;
        non_negative("hybrid.kd_n_s_per_m", h.kd_n_s_per_m)?;
        non_negative("hybrid.kpf", h.kpf)?;
        non_negative("hybrid.kif_per_s", h.kif_per_s)?;
        non_negative("hybrid.kpc_fraction_of_r", h.kpc_fraction_of_r)?;
        non_negative("hybrid.kic_v_per_a_s", h.kic_v_per_a_s)?;

        if let Some(d) = self.experiment.duration_s {
            positive("experiment.duration_s", d)?;
        }
        non_negative(
            "experiment.transient_window_s",
            self.experiment.transient_window_s,
        )?;

        let r = &self.runtime;
        if r.service_root.is_empty() || r.service_root.starts_with('/') {
            return Err(ConfigError::key(
                "runtime.service_root",
                "must be a non-empty relative name like `hfpc/paper4dof`",
            ));
        }
        if r.watchdog_missed_commands == 0 {
            return Err(ConfigError::key(
                "runtime.watchdog_missed_commands",
                "must be >= 1",
            ));
        }
        positive("runtime.diagnostics_rate_hz", r.diagnostics_rate_hz)?;
        positive("runtime.estimator_timeout_s", r.estimator_timeout_s)?;
        let stall = r.host_stall_ride_through_s;
        if !(0.0..=1.0).contains(&stall) {
            return Err(ConfigError::key(
                "runtime.host_stall_ride_through_s",
                format!("must be in [0, 1] s (0 rides through no stall), got {stall}"),
            ));
        }
        let d = r.realtime_actuation_delay_s;
        for (key, v) in [
            ("runtime.controller_offset_s", r.controller_offset_s),
            ("runtime.controller_spin_s", r.controller_spin_s),
        ] {
            if !(v.is_finite() && v >= 0.0 && v < d) {
                return Err(ConfigError::key(
                    key,
                    format!(
                        "must be in [0, runtime.realtime_actuation_delay_s = {d} s) (the \
                         command must be sent before the latch t_k + d), got {v} s"
                    ),
                ));
            }
        }
        if r.controller_offset_s + r.controller_spin_s >= d {
            return Err(ConfigError::key(
                "runtime.controller_offset_s",
                format!(
                    "{} s + runtime.controller_spin_s = {} s must stay below \
                     runtime.realtime_actuation_delay_s = {d} s (the command must be sent \
                     before the latch t_k + d)",
                    r.controller_offset_s, r.controller_spin_s
                ),
            ));
        }
        if let Some(v) = r.estimator_offset_s {
            let t = self.controller.period_s;
            if !(v.is_finite() && v > d && v < t) {
                return Err(ConfigError::key(
                    "runtime.estimator_offset_s",
                    format!(
                        "must be in (runtime.realtime_actuation_delay_s = {d} s, \
                         controller.period_s = {t} s) (after the latch, by which the \
                         controller's signals are out; before the next period), got {v} s"
                    ),
                ));
            }
        }
        let spin = r.lockstep_spin_s;
        if !(0.0..=0.01).contains(&spin) {
            return Err(ConfigError::key(
                "runtime.lockstep_spin_s",
                format!("must be in [0, 0.01] s, got {spin}"),
            ));
        }
        let sf = &self.safety;
        for (key, v) in [
            ("safety.max_input_age_s", sf.max_input_age_s),
            ("safety.plant_timeout_s", sf.plant_timeout_s),
            ("safety.max_contact_loss_s", sf.max_contact_loss_s),
            ("safety.max_tracking_error_m", sf.max_tracking_error_m),
        ] {
            // `inf` disables the limit.
            if v.is_nan() || v <= 0.0 {
                return Err(ConfigError::key(
                    key,
                    format!("must be > 0 (inf disables it), got {v}"),
                ));
            }
        }
        finite("safety.joint_limit_margin", sf.joint_limit_margin)?;
        for (name, s) in [
            ("plant", &r.plant),
            ("controller", &r.controller),
            ("estimator", &r.estimator),
        ] {
            s.check()
                .map_err(|(field, why)| ConfigError::key(format!("runtime.{name}.{field}"), why))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> String {
        std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/paper.toml"
        ))
        .expect("config/paper.toml is part of the repo")
    }

    fn load(overrides: &[&str]) -> Result<Config, ConfigError> {
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        Config::from_toml_str(&paper(), Path::new("paper.toml"), PathBuf::from("."), &o)
    }

    #[test]
    fn paper_config_loads() {
        let c = load(&[]).unwrap();
        assert_eq!(c.motors.len(), 3);
        assert_eq!(c.controller.kind, ControllerKind::Adaptive);
        assert_eq!(c.robot.locked_joints.get("joint4"), Some(&0.0));
    }

    #[test]
    fn override_sets_nested_and_array_values() {
        let c = load(&["controller.kind=known", "motors[1].resistance_ohm=12.5"]).unwrap();
        assert_eq!(c.controller.kind, ControllerKind::Known);
        assert_eq!(c.motors[1].resistance_ohm, 12.5);
    }

    #[test]
    fn wrong_type_names_the_key() {
        let e = load(&["motors[0].resistance_ohm=\"eleven\""]).unwrap_err();
        let s = e.to_string();
        assert!(s.contains("motors[0].resistance_ohm"), "{s}");
    }

    #[test]
    fn negative_resistance_names_the_key_and_reason() {
        let e = load(&["motors[2].resistance_ohm=-1"]).unwrap_err();
        let s = e.to_string();
        assert!(
            s.contains("motors[2].resistance_ohm") && s.contains("> 0"),
            "{s}"
        );
    }

    #[test]
    fn actuation_delay_defaults_and_mode_resolution() {
        let mut c = load(&[]).unwrap();
        assert_eq!(c.plant.actuation_delay_s, 0.0);
        assert_eq!(c.runtime.realtime_actuation_delay_s, 4.0e-4);
        c.resolve_mode(false);
        assert_eq!(c.plant.actuation_delay_s, 0.0);
        c.resolve_mode(true);
        assert_eq!(c.plant.actuation_delay_s, 4.0e-4);
        let c = load(&["plant.actuation_delay_s=1e-3"]).unwrap();
        assert_eq!(c.plant.actuation_delay_s, 1e-3);
    }

    #[test]
    fn controller_offset_and_spin_must_leave_time_before_the_latch() {
        let c = load(&[]).unwrap();
        let r = &c.runtime;
        assert!(r.controller_offset_s + r.controller_spin_s < r.realtime_actuation_delay_s);
        for (set, key) in [
            (
                vec!["runtime.controller_offset_s=-1e-5"],
                "runtime.controller_offset_s",
            ),
            (
                vec!["runtime.controller_offset_s=nan"],
                "runtime.controller_offset_s",
            ),
            // At or past d: the command could only leave after the latch.
            (
                vec![
                    "runtime.realtime_actuation_delay_s=4e-4",
                    "runtime.controller_offset_s=4e-4",
                ],
                "runtime.controller_offset_s",
            ),
            (
                vec![
                    "runtime.realtime_actuation_delay_s=4e-4",
                    "runtime.controller_offset_s=2e-4",
                    "runtime.controller_spin_s=2e-4",
                ],
                "runtime.controller_offset_s",
            ),
            (
                vec!["runtime.controller_spin_s=1"],
                "runtime.controller_spin_s",
            ),
            (
                vec!["runtime.lockstep_spin_s=-1"],
                "runtime.lockstep_spin_s",
            ),
            (
                vec!["runtime.lockstep_spin_s=0.5"],
                "runtime.lockstep_spin_s",
            ),
        ] {
            let e = load(&set).unwrap_err().to_string();
            assert!(e.contains(key) && e.contains("must"), "{set:?}: {e}");
        }
        let ok = load(&[
            "runtime.realtime_actuation_delay_s=4e-4",
            "runtime.controller_offset_s=1e-4",
            "runtime.controller_spin_s=1e-4",
            "runtime.lockstep_spin_s=0",
        ])
        .unwrap();
        assert_eq!(ok.runtime.controller_offset_s, 1e-4);
    }

    #[test]
    fn the_estimator_wakes_after_the_latch_and_before_the_next_period() {
        // Unset: a quarter of the way from t_k + d to t_k + T.
        let c = load(&["runtime.realtime_actuation_delay_s=4e-4"]).unwrap();
        let expected = 4e-4 + 0.25 * (c.controller.period_s - 4e-4);
        assert!((c.estimator_offset_s() - expected).abs() < 1e-15);
        let c = load(&["runtime.estimator_offset_s=9e-4"]).unwrap();
        assert_eq!(c.estimator_offset_s(), 9e-4);
        for v in ["4e-4", "3e-4", "1e-3", "2e-3", "nan", "-1"] {
            let set = format!("runtime.estimator_offset_s={v}");
            let e = load(&["runtime.realtime_actuation_delay_s=4e-4", &set])
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("runtime.estimator_offset_s") && e.contains("must be in"),
                "{v}: {e}"
            );
        }
    }

    #[test]
    fn actuation_delay_must_be_whole_steps_within_a_period() {
        for (set, key) in [
            ("plant.actuation_delay_s=-1e-4", "plant.actuation_delay_s"),
            ("plant.actuation_delay_s=2.5e-4", "plant.actuation_delay_s"),
            ("plant.actuation_delay_s=1.1e-3", "plant.actuation_delay_s"),
            ("plant.actuation_delay_s=nan", "plant.actuation_delay_s"),
            (
                "runtime.realtime_actuation_delay_s=0",
                "runtime.realtime_actuation_delay_s",
            ),
            (
                "runtime.realtime_actuation_delay_s=1.5e-4",
                "runtime.realtime_actuation_delay_s",
            ),
        ] {
            let e = load(&[set]).unwrap_err();
            assert!(e.to_string().contains(key), "{set}: {e}");
        }
    }

    #[test]
    fn host_stall_ride_through_is_a_bounded_time() {
        assert_eq!(load(&[]).unwrap().runtime.host_stall_ride_through_s, 0.15);
        assert_eq!(
            load(&["runtime.host_stall_ride_through_s=0"])
                .unwrap()
                .runtime
                .host_stall_ride_through_s,
            0.0
        );
        for v in ["-0.01", "1.5", "nan", "inf"] {
            let set = format!("runtime.host_stall_ride_through_s={v}");
            let e = load(&[set.as_str()]).unwrap_err();
            assert!(
                e.to_string().contains("runtime.host_stall_ride_through_s"),
                "{set}: {e}"
            );
        }
    }

    #[test]
    fn scheduling_values_out_of_range_name_the_key() {
        let c = load(&[]).unwrap();
        for s in [
            &c.runtime.plant,
            &c.runtime.controller,
            &c.runtime.estimator,
        ] {
            assert_eq!(s.idle_exit_latency_max_s, Some(0.0));
        }
        for set in [
            "runtime.controller.idle_exit_latency_max_s=-1e-6",
            "runtime.plant.idle_exit_latency_max_s=nan",
            "runtime.estimator.idle_exit_latency_max_s=1e9",
            "runtime.estimator.fifo_priority=0",
        ] {
            let e = load(&[set]).unwrap_err();
            let key = set.split('=').next().unwrap_or_default();
            assert!(e.to_string().contains(key), "{set}: {e}");
        }
    }

    #[test]
    fn unknown_key_is_refused() {
        let e = load(&["controller.k4_per_s=3"]).unwrap_err();
        assert!(e.to_string().contains("k4_per_s"), "{e}");
    }

    #[test]
    fn force_gain_must_be_positive() {
        let e = load(&["controller.force_gain=0"]).unwrap_err();
        assert!(e.to_string().contains("controller.force_gain"), "{e}");
    }

    #[test]
    fn period_must_be_multiple_of_step() {
        let e = load(&["controller.period_s=0.00105"]).unwrap_err();
        assert!(e.to_string().contains("controller.period_s"), "{e}");
    }

    #[test]
    fn coarse_step_is_refused() {
        let e = load(&["plant.step_s=0.001", "controller.period_s=0.001"]).unwrap_err();
        assert!(e.to_string().contains("plant.step_s"), "{e}");
    }

    #[test]
    fn centroid_off_plane_is_refused() {
        let e = load(&["task.triangle_centroid_m=[0.0, 0.0, 0.0]"]).unwrap_err();
        assert!(e.to_string().contains("task.triangle_centroid_m"), "{e}");
    }

    #[test]
    fn scenario_defaults_and_bad_values_name_the_key() {
        let c = load(&[]).unwrap();
        assert_eq!(c.scenario.kind, ScenarioKind::None);
        assert_eq!(c.scenario.payload_time_s, 3.1);
        assert_eq!(c.scenario.payload_mass_kg, 0.5);
        assert_eq!(c.scenario.tilt_angle_deg, 5.0);
        assert!(!c.normal_estimate.enabled);
        let c = load(&["scenario.kind=\"payload\""]).unwrap();
        assert_eq!(c.scenario.kind, ScenarioKind::Payload);
        let c = load(&["scenario.kind=\"tilted_plane\""]).unwrap();
        assert_eq!(c.scenario.kind, ScenarioKind::TiltedPlane);
        for (set, key) in [
            ("scenario.kind=\"wobble\"", "scenario.kind"),
            ("scenario.payload_time_s=-1", "scenario.payload_time_s"),
            ("scenario.payload_time_s=3.1005", "scenario.payload_time_s"),
            ("scenario.payload_mass_kg=0", "scenario.payload_mass_kg"),
            ("scenario.payload_mass_kg=nan", "scenario.payload_mass_kg"),
            (
                "scenario.recovery_threshold_m=0",
                "scenario.recovery_threshold_m",
            ),
            ("scenario.tilt_angle_deg=90", "scenario.tilt_angle_deg"),
            ("scenario.tilt_axis=[2.0, 1.0, 1.0]", "scenario.tilt_axis"),
            ("scenario.tilt_axis=[0.0, 0.0, 0.0]", "scenario.tilt_axis"),
            (
                "scenario.tilt_axis=[1.0, inf, 0.0]",
                "scenario.tilt_axis[1]",
            ),
            ("scenario.mass=1", "mass"),
            (
                "task.excitation.amplitude_m=-1",
                "task.excitation.amplitude_m",
            ),
            (
                "task.excitation.frequency_hz=0",
                "task.excitation.frequency_hz",
            ),
            ("task.excitation.ramp_s=0", "task.excitation.ramp_s"),
            ("normal_estimate.memory_s=1e-4", "normal_estimate.memory_s"),
            (
                "normal_estimate.bandwidth_per_s=1000",
                "normal_estimate.bandwidth_per_s",
            ),
            (
                "normal_estimate.bandwidth_per_s=-1",
                "normal_estimate.bandwidth_per_s",
            ),
            (
                "normal_estimate.prior_weight=0",
                "normal_estimate.prior_weight",
            ),
            (
                "normal_estimate.min_speed_mps=0",
                "normal_estimate.min_speed_mps",
            ),
            (
                "normal_estimate.max_tilt_deg=90",
                "normal_estimate.max_tilt_deg",
            ),
        ] {
            let e = load(&[set]).unwrap_err();
            assert!(e.to_string().contains(key), "{set}: {e}");
        }
    }

    #[test]
    fn malformed_override_is_refused() {
        assert!(matches!(
            load(&["novalue"]).unwrap_err(),
            ConfigError::Override(_)
        ));
    }
}
