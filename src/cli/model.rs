//! `hfpc model inspect|eval`: look at a robot model and evaluate its dynamics at a state.

use std::fmt::Write as _;
use std::path::PathBuf;

use clap::{Args, Subcommand};
use nalgebra::{DMatrix, DVector};

use super::{parse_list, CliError};
use hfpc_dynamics::{
    compute_coriolis_matrix, compute_frame_jacobian, compute_generalized_gravity, crba,
    forward_kinematics, frame_classical_acceleration, frame_placement, kinetic_energy,
    potential_energy, rnea, Arm, BaseParameters, Data, ReductionOptions,
};
use hfpc_model::{load_urdf, FrameKind, JointLock, Model, NamedBaseParamsSpec};

/// `hfpc model …`
#[derive(Debug, Args)]
pub struct ModelArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: ModelCommand,
}

/// Subcommands of `hfpc model`.
#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Print joints, links, masses and base parameters.
    Inspect(InspectArgs),
    /// Evaluate the dynamics at one state and print one JSON object.
    Eval(EvalArgs),
}

/// Robot selection shared by the subcommands.
#[derive(Debug, Args)]
pub struct RobotArgs {
    /// URDF file.
    #[arg(long, value_name = "FILE")]
    pub robot: PathBuf,
    /// Lock a joint at a value (repeatable), e.g. `--lock joint4=0`.
    #[arg(long, value_name = "NAME=VALUE", value_parser = parse_lock)]
    pub lock: Vec<JointLock>,
}

fn parse_lock(s: &str) -> Result<JointLock, String> {
    s.parse::<JointLock>().map_err(|e| e.to_string())
}

/// `hfpc model inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    #[command(flatten)]
    /// Robot.
    pub robot: RobotArgs,
    /// Named base-parameter file (TOML), e.g. config/robots/paper4dof.base_params.toml.
    #[arg(long, value_name = "FILE")]
    pub base_params: Option<PathBuf>,
}

/// `hfpc model eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    #[command(flatten)]
    /// Robot.
    pub robot: RobotArgs,
    /// Joint positions, comma separated (m, rad).
    #[arg(long, value_name = "A,B,..", allow_hyphen_values = true)]
    pub q: String,
    /// Joint velocities (default zero).
    #[arg(long, value_name = "A,B,..", allow_hyphen_values = true)]
    pub qd: Option<String>,
    /// Joint accelerations for `tau` (default zero).
    #[arg(long, value_name = "A,B,..", allow_hyphen_values = true)]
    pub qdd: Option<String>,
    /// Frame for the tool quantities (default: tool_tip if present, else the last link).
    #[arg(long)]
    pub frame: Option<String>,
}

/// Runs `hfpc model …`, writing to `out`.
pub fn run(args: &ModelArgs, out: &mut String) -> Result<(), CliError> {
    match &args.command {
        ModelCommand::Inspect(a) => inspect(a, out),
        ModelCommand::Eval(a) => eval(a, out),
    }
}

fn fmt_limit(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.6}")
    } else {
        "unlimited".into()
    }
}

fn inspect(args: &InspectArgs, out: &mut String) -> Result<(), CliError> {
    let model = load_urdf(&args.robot.robot, &args.robot.lock)?;
    let spec = args
        .base_params
        .as_ref()
        .map(|p| NamedBaseParamsSpec::load(p, &model))
        .transpose()?;
    let arm = Arm::new(model.clone(), None, spec.as_ref())?;
    let w = out;
    let _ = writeln!(w, "robot {} (root link '{}')", model.name, model.root_link);
    let _ = writeln!(
        w,
        "dof {}  moving mass {:.6} kg",
        model.nv(),
        model.moving_mass()
    );
    let _ = writeln!(w, "\njoints:");
    for (i, j) in model.joints.iter().enumerate() {
        let _ = writeln!(
            w,
            "  {i} {:<12} {:<10} axis ({:.4}, {:.4}, {:.4})  limits [{}, {}]  velocity {}  effort {}  body '{}'",
            j.name,
            j.urdf_type,
            j.axis.x,
            j.axis.y,
            j.axis.z,
            fmt_limit(j.lower),
            fmt_limit(j.upper),
            j.velocity_limit,
            j.effort_limit,
            j.child_link
        );
    }
    for l in &model.locked {
        let _ = writeln!(w, "  locked {} = {}", l.joint, l.value);
    }
    if !model.fixed_joints.is_empty() {
        let _ = writeln!(w, "  fixed: {}", model.fixed_joints.join(", "));
    }
    let _ = writeln!(
        w,
        "\nlinks (own inertia; body = moving body it is merged into):"
    );
    for l in &model.links {
        let c = l.inertia.com();
        let body = l
            .body
            .map(|b| model.joints[b].child_link.clone())
            .unwrap_or_else(|| "(base)".into());
        let _ = writeln!(
            w,
            "  {:<12} body {:<10} mass {:>9.6} kg  COM ({:.6}, {:.6}, {:.6}) m",
            l.name, body, l.inertia.mass, c.x, c.y, c.z
        );
    }
    let _ = writeln!(w, "\nbodies (merged, body frame):");
    for (i, ine) in model.inertias.iter().enumerate() {
        let c = ine.com();
        let ic = ine.i_com();
        let _ = writeln!(
            w,
            "  {:<12} mass {:>9.6} kg  COM ({:.6}, {:.6}, {:.6}) m  I_com diag ({:.6}, {:.6}, {:.6}) kg·m²",
            model.joints[i].child_link,
            ine.mass,
            c.x,
            c.y,
            c.z,
            ic[(0, 0)],
            ic[(1, 1)],
            ic[(2, 2)]
        );
    }
    let frames: Vec<&str> = model
        .frames
        .iter()
        .filter(|f| f.kind == FrameKind::Link)
        .map(|f| f.name.as_str())
        .collect();
    let _ = writeln!(w, "\nframes: {}", frames.join(", "));
    let _ = writeln!(w, "tool frame: {}", model.frames[arm.tool_frame()].name);
    let structural = BaseParameters::compute(
        &model,
        &ReductionOptions {
            known_zeros: false,
            ..ReductionOptions::for_model(&model)
        },
    );
    let base = arm.numeric_base();
    let _ = writeln!(
        w,
        "\nbase parameters (numeric, pivoted QR): {} ({} for general inertias; {} known-zero standard parameters)",
        base.len(),
        structural.len(),
        base.known_zeros.len()
    );
    for (name, v) in base.names.iter().zip(base.values.iter()) {
        let _ = writeln!(w, "  {name:<14} {v:>14.8}");
    }
    if let Some(nb) = arm.named_base() {
        let _ = writeln!(w, "\nnamed base parameters:");
        for ((name, d), v) in nb.names.iter().zip(&nb.descriptions).zip(nb.values.iter()) {
            let _ = writeln!(w, "  {name:<6} {v:>14.8}  {d}");
        }
    }
    Ok(())
}

fn joint_vector(
    option: &'static str,
    text: Option<&str>,
    n: usize,
) -> Result<DVector<f64>, CliError> {
    let Some(text) = text else {
        return Ok(DVector::zeros(n));
    };
    let v = parse_list(option, text)?;
    if v.len() != n {
        return Err(CliError::BadValue {
            option,
            reason: format!(
                "expected {n} values (one per moving joint), got {}",
                v.len()
            ),
        });
    }
    Ok(DVector::from_vec(v))
}

/// A JSON writer with 17 significant digits per number (`{:.16e}`, exact round trip).
struct Json(String);

impl Json {
    fn num(&mut self, v: f64) {
        let _ = write!(self.0, "{v:.16e}");
    }
    fn vec(&mut self, v: &[f64]) {
        self.0.push('[');
        for (i, x) in v.iter().enumerate() {
            if i > 0 {
                self.0.push_str(", ");
            }
            self.num(*x);
        }
        self.0.push(']');
    }
    fn mat(&mut self, m: &DMatrix<f64>) {
        self.0.push('[');
        for r in 0..m.nrows() {
            if r > 0 {
                self.0.push_str(", ");
            }
            let row: Vec<f64> = m.row(r).iter().copied().collect();
            self.vec(&row);
        }
        self.0.push(']');
    }
    fn key(&mut self, first: bool, k: &str) {
        if !first {
            self.0.push_str(",\n ");
        }
        let _ = write!(self.0, "\"{k}\": ");
    }
}

fn finite_all(what: &'static str, v: impl IntoIterator<Item = f64>) -> Result<(), CliError> {
    if v.into_iter().all(f64::is_finite) {
        Ok(())
    } else {
        Err(CliError::NonFiniteResult { what })
    }
}

/// All `eval` outputs for one state.
pub struct EvalOutput {
    /// D(q).
    pub m: DMatrix<f64>,
    /// g(q).
    pub g: DVector<f64>,
    /// C(q, q̇) q̇.
    pub c: DVector<f64>,
    /// RNEA at q̈.
    pub tau: DVector<f64>,
    /// Frame position.
    pub position: DVector<f64>,
    /// Frame rotation.
    pub rotation: DMatrix<f64>,
    /// 6×n LOCAL_WORLD_ALIGNED Jacobian.
    pub jacobian: DMatrix<f64>,
    /// J̇q̇ (6).
    pub jdot_qd: DVector<f64>,
    /// Kinetic energy.
    pub kinetic_energy: f64,
    /// Potential energy.
    pub potential_energy: f64,
}

/// Computes every `eval` output.
pub fn evaluate(
    model: &Model,
    frame: usize,
    q: &DVector<f64>,
    qd: &DVector<f64>,
    qdd: &DVector<f64>,
) -> EvalOutput {
    let n = model.nv();
    let mut data = Data::new(model);
    let m = crba(model, &mut data, q).clone();
    let g = compute_generalized_gravity(model, &mut data, q).clone();
    let c = compute_coriolis_matrix(model, &mut data, q, qd) * qd;
    let tau = rnea(model, &mut data, q, qd, qdd).clone();
    forward_kinematics(model, &mut data, q);
    let place = frame_placement(model, &data, frame);
    let mut jacobian = DMatrix::zeros(6, n);
    compute_frame_jacobian(model, &mut data, q, frame, &mut jacobian);
    let acc = frame_classical_acceleration(model, &mut data, q, qd, frame);
    EvalOutput {
        m,
        g,
        c,
        tau,
        position: DVector::from_column_slice(place.trans.as_slice()),
        rotation: DMatrix::from_fn(3, 3, |i, j| place.rot[(i, j)]),
        jacobian,
        jdot_qd: DVector::from_column_slice(acc.as_slice()),
        kinetic_energy: kinetic_energy(model, &mut data, q, qd),
        potential_energy: potential_energy(model, &mut data, q),
    }
}

fn eval(args: &EvalArgs, out: &mut String) -> Result<(), CliError> {
    let model = load_urdf(&args.robot.robot, &args.robot.lock)?;
    let n = model.nv();
    let frame = match &args.frame {
        Some(f) => model.frame_id(f)?,
        None => model.default_tool_frame()?,
    };
    let q = joint_vector("q", Some(&args.q), n)?;
    let qd = joint_vector("qd", args.qd.as_deref(), n)?;
    let qdd = joint_vector("qdd", args.qdd.as_deref(), n)?;
    let o = evaluate(&model, frame, &q, &qd, &qdd);
    finite_all("M", o.m.iter().copied())?;
    finite_all("g", o.g.iter().copied())?;
    finite_all("c", o.c.iter().copied())?;
    finite_all("tau", o.tau.iter().copied())?;
    finite_all("jacobian", o.jacobian.iter().copied())?;
    finite_all("jdot_qd", o.jdot_qd.iter().copied())?;
    finite_all("tool_position", o.position.iter().copied())?;
    finite_all("energy", [o.kinetic_energy, o.potential_energy])?;
    let mut j = Json(String::from("{"));
    j.key(true, "M");
    j.mat(&o.m);
    j.key(false, "g");
    j.vec(o.g.as_slice());
    j.key(false, "c");
    j.vec(o.c.as_slice());
    j.key(false, "tau");
    j.vec(o.tau.as_slice());
    j.key(false, "tool_position");
    j.vec(o.position.as_slice());
    j.key(false, "tool_rotation");
    j.mat(&o.rotation);
    j.key(false, "jacobian");
    j.mat(&o.jacobian);
    j.key(false, "jdot_qd");
    j.vec(o.jdot_qd.as_slice());
    j.key(false, "kinetic_energy");
    j.num(o.kinetic_energy);
    j.key(false, "potential_energy");
    j.num(o.potential_energy);
    j.0.push_str("}\n");
    out.push_str(&j.0);
    Ok(())
}
