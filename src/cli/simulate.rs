//! `hfpc simulate`: the paper's experiment in one process (spec §4–§10).
//!
//! ```text
//! hfpc simulate --config config/paper.toml [--controller adaptive|known|fixed|hybrid]
//!               [--contact rigid|compliant|none] [--scenario none|payload|tilted_plane]
//!               [--set dotted.key=value]... [--compare] --out DIR
//! ```
//! Writes `DIR/summary.json`, `DIR/telemetry.csv` and the PNG figures, and prints the metrics;
//! `--compare` runs the four controllers on the same plant and writes `DIR/compare.md`,
//! `DIR/compare.json`, `DIR/compare.png` and one sub-directory per controller.
//!
//! Exit codes: 0 done (whatever the metrics say), 1 output or run failure, 2 bad arguments or
//! configuration (the message names the key; nothing is written), 4 a run stopped on a fault
//! before its end (as `hfpc run`; the outputs of the part that ran are written).

use hfpc_config::{Config, ContactModel, ControllerKind};
use hfpc_experiment::{prepare_output_dir, Comparison, Experiment, ExperimentError};
use std::path::PathBuf;
use std::process::ExitCode;

/// Controller kinds selectable on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ControllerArg {
    /// The paper's adaptive law (spec §7).
    Adaptive,
    /// Same law with the true parameters (spec §8a).
    Known,
    /// Same law with the 30 % wrong prior, no adaptation (spec §8b).
    Fixed,
    /// Classic Raibert–Craig hybrid force/position (spec §8c).
    Hybrid,
}

impl From<ControllerArg> for ControllerKind {
    fn from(c: ControllerArg) -> ControllerKind {
        match c {
            ControllerArg::Adaptive => ControllerKind::Adaptive,
            ControllerArg::Known => ControllerKind::Known,
            ControllerArg::Fixed => ControllerKind::Fixed,
            ControllerArg::Hybrid => ControllerKind::Hybrid,
        }
    }
}

/// Contact models selectable on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ContactArg {
    /// Bilateral constraint with Baumgarte stabilisation (spec §5).
    Rigid,
    /// Unilateral spring-damper (spec §5).
    Compliant,
    /// No contact (free motion).
    None,
}

impl From<ContactArg> for ContactModel {
    fn from(c: ContactArg) -> ContactModel {
        match c {
            ContactArg::Rigid => ContactModel::Rigid,
            ContactArg::Compliant => ContactModel::Compliant,
            ContactArg::None => ContactModel::None,
        }
    }
}

/// Scenarios selectable on the command line (`scenario.kind`, docs/improvements.md §7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ScenarioArg {
    /// The paper's experiment: nothing changes.
    None,
    /// A point mass attached at the tool at `scenario.payload_time_s`.
    Payload,
    /// The real plane tilted by `scenario.tilt_angle_deg` about `scenario.tilt_axis`.
    #[value(name = "tilted_plane")]
    TiltedPlane,
}

impl ScenarioArg {
    /// The override this flag stands for.
    pub fn set(self) -> String {
        let name = match self {
            ScenarioArg::None => "none",
            ScenarioArg::Payload => "payload",
            ScenarioArg::TiltedPlane => "tilted_plane",
        };
        format!("scenario.kind={name}")
    }
}

/// Arguments of `hfpc simulate`.
#[derive(Debug, Clone, clap::Args)]
pub struct SimulateArgs {
    /// Deployment configuration (TOML).
    #[arg(long, default_value = "config/paper.toml")]
    pub config: PathBuf,
    /// Controller (overrides `controller.kind`).
    #[arg(long, value_enum)]
    pub controller: Option<ControllerArg>,
    /// Contact model of the plant (overrides `contact.model`).
    #[arg(long, value_enum)]
    pub contact: Option<ContactArg>,
    /// Scenario (overrides `scenario.kind`): a payload picked up, or a tilted real plane.
    #[arg(long, value_enum)]
    pub scenario: Option<ScenarioArg>,
    /// Override a config value, e.g. `--set adaptation.gamma=0.1` (repeatable).
    #[arg(long = "set", value_name = "DOTTED.KEY=VALUE")]
    pub set: Vec<String>,
    /// Run all four controllers on the same plant and write a comparison.
    #[arg(long)]
    pub compare: bool,
    /// Also analyse which base parameters the run excites (Gramian of the adaptation's
    /// stacked regressor, per lap): `DIR/identifiability.json` and `.md` (adaptive law).
    #[arg(long, conflicts_with = "compare")]
    pub identifiability: bool,
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
}

fn controller_name(k: ControllerKind) -> &'static str {
    match k {
        ControllerKind::Adaptive => "adaptive",
        ControllerKind::Known => "known",
        ControllerKind::Fixed => "fixed",
        ControllerKind::Hybrid => "hybrid",
    }
}

fn contact_name(c: ContactModel) -> &'static str {
    match c {
        ContactModel::Rigid => "rigid",
        ContactModel::Compliant => "compliant",
        ContactModel::None => "none",
    }
}

/// The overrides the flags stand for (`--controller`/`--contact`/`--scenario` win over `--set`).
pub fn overrides(args: &SimulateArgs) -> Vec<String> {
    let mut o = args.set.clone();
    if let Some(s) = args.scenario {
        o.push(s.set());
    }
    if let Some(c) = args.controller {
        o.push(format!("controller.kind={}", controller_name(c.into())));
    }
    if let Some(c) = args.contact {
        o.push(format!("contact.model={}", contact_name(c.into())));
    }
    o
}

fn fail(e: &ExperimentError) -> ExitCode {
    eprintln!("hfpc simulate: {e}");
    if e.is_config() {
        ExitCode::from(2)
    } else {
        ExitCode::from(1)
    }
}

/// Exit code of a run that wrote its outputs: 0, or 4 (as `hfpc run`) when it stopped on a
/// fault before its end (summary.json `fault`, `stable`: false).
fn stopped_on_fault(fault: Option<&str>) -> ExitCode {
    match fault {
        None => ExitCode::SUCCESS,
        Some(f) => {
            eprintln!("hfpc simulate: the run stopped on a fault: {f}");
            ExitCode::from(hfpc_services::EXIT_FAULT)
        }
    }
}

/// Run `hfpc simulate`.
pub fn run(args: &SimulateArgs) -> ExitCode {
    let cfg = match Config::load(&args.config, &overrides(args)) {
        Ok(c) => c,
        Err(e) => return fail(&ExperimentError::Config(e)),
    };
    if args.compare {
        // Build every run first: a bad configuration is reported before anything is written.
        let cmp = match Comparison::prepare(&cfg) {
            Ok(c) => c,
            Err(e) => return fail(&e),
        };
        if let Err(e) = prepare_output_dir(&args.out) {
            return fail(&e);
        }
        let done = cmp.run();
        print!("{}", done.markdown());
        match done.write(&args.out) {
            Ok(files) => {
                println!("wrote {} files to {}", files.len(), args.out.display());
                let faults: Vec<String> = done
                    .runs
                    .iter()
                    .filter_map(|r| {
                        let f = r.summary.fault.as_ref()?;
                        Some(format!("{}: {f}", r.summary.controller))
                    })
                    .collect();
                stopped_on_fault((!faults.is_empty()).then(|| faults.join("; ")).as_deref())
            }
            Err(e) => fail(&e),
        }
    } else {
        let exp = match Experiment::from_config(&cfg).and_then(|x| {
            if args.identifiability {
                x.with_identifiability(&cfg)
            } else {
                Ok(x)
            }
        }) {
            Ok(x) => x,
            Err(e) => return fail(&e),
        };
        if let Err(e) = prepare_output_dir(&args.out) {
            return fail(&e);
        }
        let out = exp.run();
        print!("{}", out.summary.table());
        if let Some(id) = &out.identifiability {
            print!("\n{}", id.markdown());
        }
        match out.write(&args.out) {
            Ok(files) => {
                println!("wrote {} files to {}", files.len(), args.out.display());
                stopped_on_fault(out.summary.fault.as_deref())
            }
            Err(e) => fail(&e),
        }
    }
}
