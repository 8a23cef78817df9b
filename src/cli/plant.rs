//! `hfpc plant open-loop`: run the simulated plant with constant voltages from the configured
//! start (spec §4) and print the final state as one JSON object (full precision).

use std::fmt::Write as _;
use std::path::PathBuf;

use clap::{Args, Subcommand, ValueEnum};

use super::{parse_list, CliError};
use hfpc_config::{Config, ContactModel};
use hfpc_dynamics::Arm;
use hfpc_model::JointLock;

/// `hfpc plant …`
#[derive(Debug, Args)]
pub struct PlantArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: PlantCommand,
}

/// Subcommands of `hfpc plant`.
#[derive(Debug, Subcommand)]
pub enum PlantCommand {
    /// Hold constant voltages from the configured start; print the final state as JSON.
    OpenLoop(OpenLoopArgs),
}

/// Contact model override.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ContactArg {
    /// Free motion.
    None,
    /// Bilateral constraint with Baumgarte stabilisation.
    Rigid,
    /// Unilateral spring-damper.
    Compliant,
}

/// Gravity switch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OnOff {
    /// Gravity from the model.
    On,
    /// No gravity.
    Off,
}

/// `hfpc plant open-loop`.
#[derive(Debug, Args)]
pub struct OpenLoopArgs {
    /// Deployment config (TOML), e.g. config/paper.toml.
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Motor voltages held constant, one per joint, comma separated (V).
    #[arg(long, value_name = "U1,U2,..", allow_hyphen_values = true)]
    pub voltages: String,
    /// Simulated time (s).
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub duration: String,
    /// Contact model (default: the config's `contact.model`).
    #[arg(long, value_enum)]
    pub contact: Option<ContactArg>,
    /// Gravity.
    #[arg(long, value_enum, default_value = "on")]
    pub gravity: OnOff,
    /// Config override `dotted.key=value` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
}

/// Runs `hfpc plant …`, writing to `out`.
pub fn run(args: &PlantArgs, out: &mut String) -> Result<(), CliError> {
    match &args.command {
        PlantCommand::OpenLoop(a) => open_loop(a, out),
    }
}

/// The URDF model of the config's `robot` section (locks, tool frame).
pub fn arm_from_config(cfg: &Config) -> Result<Arm, CliError> {
    let locks: Vec<JointLock> = cfg
        .robot
        .locked_joints
        .iter()
        .map(|(joint, value)| JointLock {
            joint: joint.clone(),
            value: *value,
        })
        .collect();
    Ok(Arm::from_files(
        &cfg.resolve(&cfg.robot.urdf),
        &locks,
        Some(&cfg.robot.tool_frame),
        None,
    )?)
}

fn open_loop(args: &OpenLoopArgs, out: &mut String) -> Result<(), CliError> {
    let cfg = Config::load(&args.config, &args.overrides)?;
    let duration: f64 = args
        .duration
        .trim()
        .parse()
        .map_err(|_| CliError::BadValue {
            option: "duration",
            reason: format!("'{}' is not a number", args.duration),
        })?;
    if !(duration.is_finite() && duration >= 0.0) {
        return Err(CliError::BadValue {
            option: "duration",
            reason: format!("must be finite and >= 0 s, got {duration}"),
        });
    }
    let voltages = parse_list("voltages", &args.voltages)?;
    let arm = arm_from_config(&cfg)?;
    let options = hfpc_config::build::initial_state_options(&cfg).with_limits_of(arm.model());
    if voltages.len() != cfg.motors.len() {
        return Err(CliError::BadValue {
            option: "voltages",
            reason: format!(
                "{} values given, the robot has {} motors",
                voltages.len(),
                cfg.motors.len()
            ),
        });
    }
    let contact = match args.contact {
        None => cfg.contact.model,
        Some(ContactArg::None) => ContactModel::None,
        Some(ContactArg::Rigid) => ContactModel::Rigid,
        Some(ContactArg::Compliant) => ContactModel::Compliant,
    };
    let mut plant = hfpc_config::build::plant_with_contact(Box::new(arm), &cfg, contact)?;
    plant.set_gravity(args.gravity == OnOff::On)?;
    plant.reset_to_start(&cfg.task, &options)?;
    plant.advance(&voltages, duration)?;
    let s = plant.sensors();
    let c = plant.counters();
    let json = serde_json::json!({
        "t": s.t_s,
        "q": s.q.as_slice(),
        "qd": s.qd.as_slice(),
        "current_a": s.current_a.as_slice(),
        "normal_force_n": s.normal_force_n,
        "penetration_m": s.penetration_m,
        "in_contact": s.in_contact,
        "saturated_commands": c.saturated_commands,
        "contact_loss_samples": c.contact_loss_samples,
    });
    let _ = writeln!(out, "{json}");
    Ok(())
}
