//! The single-process experiment runner behind `hfpc simulate`: controller at
//! `controller.period_s` (1 kHz), plant at `plant.step_s` (10 kHz), estimator one period behind,
//! exactly the node order of [`hfpc_nodes::nodes`]. Records one telemetry row per period, computes
//! the spec §9 metrics and writes `summary.json`, `telemetry.csv` and the figures; `--compare`
//! runs the four controllers on the same plant.

use hfpc_config::{Config, ConfigError, ContactModel, ControllerKind};
use hfpc_dynamics::ArmDynamics;
use hfpc_model::JointKind;
use hfpc_nodes::identifiability::{Identifiability, IdentifiabilityReport};
use hfpc_nodes::metrics::{summarize, RunInfo, Summary};
use hfpc_nodes::nodes::{
    frame_from_config, load_arm, scenario_info, ControllerNode, EstimatorNode, NodeError, PlantNode,
};
use hfpc_nodes::telemetry::{
    Telemetry, TelemetryError, TelemetryLayout, TelemetrySample, FAULT_CONTACT_LOST,
    FAULT_CONTROLLER, FAULT_PLANT, FAULT_SATURATED,
};
use hfpc_plots::{write_compare_plot, write_run_plots, CompareRun, PlotError};
use hfpc_sim::SensorReading;
use hfpc_task::ComplianceFrame;
use std::path::{Path, PathBuf};

/// Why an experiment could not be set up, run or written.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// The configuration file or an override was refused (names the key).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A node could not be built from the configuration (names the key).
    #[error(transparent)]
    Node(#[from] NodeError),
    /// The output directory cannot be used.
    #[error("output directory {path}: {message}")]
    Output {
        /// Directory.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// Writing the telemetry failed.
    #[error(transparent)]
    Telemetry(#[from] TelemetryError),
    /// Drawing a figure failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

impl ExperimentError {
    /// True for errors of the configuration (exit code 2 of `hfpc simulate`).
    pub fn is_config(&self) -> bool {
        matches!(self, ExperimentError::Config(_) | ExperimentError::Node(_))
    }
}

fn output_err(path: &Path, message: impl std::fmt::Display) -> ExperimentError {
    ExperimentError::Output {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

/// Create `dir` if needed and check that files can be written in it (before anything runs).
pub fn prepare_output_dir(dir: &Path) -> Result<(), ExperimentError> {
    std::fs::create_dir_all(dir).map_err(|e| output_err(dir, e))?;
    let probe = dir.join(".hfpc-write-probe");
    std::fs::write(&probe, b"").map_err(|e| output_err(dir, format!("not writable: {e}")))?;
    std::fs::remove_file(&probe).map_err(|e| output_err(dir, e))
}

/// Name of a controller kind as written in configs and summaries.
pub fn controller_name(k: ControllerKind) -> &'static str {
    match k {
        ControllerKind::Adaptive => "adaptive",
        ControllerKind::Known => "known",
        ControllerKind::Fixed => "fixed",
        ControllerKind::Hybrid => "hybrid",
    }
}

/// Name of a contact model as written in configs and summaries.
pub fn contact_name(c: ContactModel) -> &'static str {
    match c {
        ContactModel::Rigid => "rigid",
        ContactModel::Compliant => "compliant",
        ContactModel::None => "none",
    }
}

/// A ready-to-run experiment: the three nodes, the frame and the preallocated telemetry.
pub struct Experiment {
    plant: PlantNode,
    controller: ControllerNode,
    estimator: EstimatorNode,
    reading: SensorReading,
    frame: ComplianceFrame,
    desired_force_n: f64,
    periods: usize,
    next: usize,
    info: RunInfo,
    telemetry: Telemetry,
    identifiability: Option<Identifiability>,
}

/// Result of a run.
#[derive(Debug, Clone)]
pub struct RunOutput {
    /// The spec §9 metrics.
    pub summary: Summary,
    /// One row per control period.
    pub telemetry: Telemetry,
    /// The excitation analysis, when asked for ([`Experiment::with_identifiability`]).
    pub identifiability: Option<IdentifiabilityReport>,
}

impl Experiment {
    /// Build the nodes of `cfg` (refusing, with the key, anything that cannot be built).
    pub fn from_config(cfg: &Config) -> Result<Experiment, ExperimentError> {
        let mut arm = load_arm(cfg)?;
        let scenario = scenario_info(cfg, &mut arm)?;
        let params_true = arm.base_params().to_vec();
        let param_names = arm.base_param_names();
        let prismatic = arm
            .model()
            .joints
            .iter()
            .map(|j| j.kind == JointKind::Prismatic)
            .collect();
        let controller = ControllerNode::from_config(cfg)?;
        let estimator = EstimatorNode::from_config(cfg, &params_true)?;
        let plant = PlantNode::from_config(cfg)?;
        let (_, frame) = frame_from_config(cfg)?;
        let period_s = cfg.controller.period_s;
        let duration_s = cfg
            .experiment
            .duration_s
            .unwrap_or_else(|| controller.reference().duration_s());
        let periods = (duration_s / period_s).round() as usize;
        let layout = TelemetryLayout {
            prismatic,
            num_params: params_true.len(),
        };
        let info = RunInfo {
            controller: controller_name(cfg.controller.kind).into(),
            contact: contact_name(cfg.contact.model).into(),
            period_s,
            transient_window_s: cfg.experiment.transient_window_s,
            corner_times_s: controller.reference().corner_times_s().to_vec(),
            desired_force_n: cfg.task.desired_force_n,
            param_names,
            params_true,
            expected_samples: periods + 1,
            fault: None,
            scenario,
        };
        Ok(Experiment {
            telemetry: Telemetry::with_capacity(layout, periods + 1),
            reading: SensorReading::zeros(plant.dof()),
            plant,
            controller,
            estimator,
            frame,
            desired_force_n: cfg.task.desired_force_n,
            periods,
            next: 0,
            info,
            identifiability: None,
        })
    }

    /// Also accumulate the Gramian of the adaptation's stacked regressor along the run
    /// ([`identifiability`]), per segment of the reference (start hold, each lap, end), with
    /// the column scale π̂(0) = π ∘ `adaptation.prior_scale` and the force-row weight
    /// γ_f/(1 + k_F) of `cfg`. Only periods with adaptation signals count (the adaptive law).
    pub fn with_identifiability(mut self, cfg: &Config) -> Result<Experiment, ExperimentError> {
        let end_s = self.periods as f64 * self.info.period_s + self.info.period_s;
        self.identifiability = Some(Identifiability::from_config(
            cfg,
            &self.info.params_true,
            &self.info.corner_times_s,
            end_s,
        )?);
        Ok(self)
    }

    /// Replace the controller node (before the first period), e.g. one built from a config
    /// with another `plant.actuation_delay_s`: a controller that does not know the plant's
    /// actuation delay.
    pub fn with_controller(mut self, controller: ControllerNode) -> Experiment {
        self.controller = controller;
        self
    }

    /// Number of control periods (samples are taken at k = 0..=periods).
    pub fn periods(&self) -> usize {
        self.periods
    }

    /// Index of the next period to run (0 before the first).
    pub fn next_period(&self) -> usize {
        self.next
    }

    /// Run one control period k (node order of [`hfpc_nodes::nodes`]): sample at t_k, controller
    /// with π̂_k, command held over [t_k, t_{k+1}), telemetry row k, estimator → π̂_{k+1}, plant
    /// integrated to t_{k+1} (not after the last sample). Returns false when the run is over
    /// (end reached or the plant stopped). No allocation.
    ///
    /// Telemetry: q, q̇, i are the sensor readings the controller saw; the tool point, φ and λ
    /// are the plant's ground truth (identical with the paper's ideal sensors).
    pub fn step_period(&mut self) -> bool {
        if self.next > self.periods || self.info.fault.is_some() {
            return false;
        }
        let k = self.next;
        self.next += 1;
        self.plant.sample_into(&mut self.reading);
        let sample = &self.reading;
        let step = self.controller.step(sample, self.estimator.estimate());
        let mut faults = 0;
        if step.fault.is_some() {
            faults |= FAULT_CONTROLLER;
        }
        if !self.plant.apply(step.voltages_v) {
            faults |= FAULT_CONTROLLER;
        }
        if self.plant.saturated() {
            faults |= FAULT_SATURATED;
        }
        let truth = self.plant.truth();
        if truth.normal_force_n.is_nan() || truth.normal_force_n <= 0.0 {
            faults |= FAULT_CONTACT_LOST;
        }
        let reference = step.reference;
        let row = TelemetrySample {
            t_s: sample.t_s,
            q: sample.q.as_slice(),
            qd: sample.qd.as_slice(),
            current_a: sample.current_a.as_slice(),
            voltage_demanded_v: step.voltages_v,
            voltage_applied_v: self.plant.applied_v(),
            tool_position_m: truth.tool_position_m,
            reference_position_m: self.frame.to_world(&reference.position_m),
            tool_in_plane_m: self.frame.in_plane(&truth.tool_position_m),
            reference_in_plane_m: reference.position_m,
            normal_force_n: truth.normal_force_n,
            desired_force_n: self.desired_force_n,
            phi_m: truth.phi_m,
            params: self.estimator.estimate(),
            faults,
        };
        // The layout is built from the same model as the nodes: dimensions always match.
        if let Err(e) = self.telemetry.push(&row) {
            self.info.fault = Some(e.to_string());
            return false;
        }
        // The estimator consumes signals_k → π̂_{k+1} (spec §7.5 order).
        if let Some(signals) = step.signals {
            if let Some(id) = &mut self.identifiability {
                id.add(self.reading.t_s, signals);
            }
            self.estimator.update(signals);
        }
        if k == self.periods {
            return false;
        }
        if let Err(e) = self.plant.advance_period() {
            self.info.fault = Some(format!(
                "plant stopped after t = {:.4} s: {e}",
                self.reading.t_s
            ));
            self.telemetry.add_faults_to_last(FAULT_PLANT);
            return false;
        }
        true
    }

    /// The telemetry recorded so far.
    pub fn telemetry(&self) -> &Telemetry {
        &self.telemetry
    }

    /// Run to the end (or to the first plant failure) and compute the metrics.
    pub fn run(mut self) -> RunOutput {
        while self.step_period() {}
        let summary = summarize(&self.telemetry, &self.info);
        let identifiability = self
            .identifiability
            .as_ref()
            .map(|id| id.report(&self.info.param_names));
        RunOutput {
            summary,
            telemetry: self.telemetry,
            identifiability,
        }
    }
}

impl RunOutput {
    /// Write `summary.json`, `telemetry.csv` and the figures into `dir` (which must exist).
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, ExperimentError> {
        let summary = dir.join("summary.json");
        std::fs::write(&summary, self.summary.to_json() + "\n")
            .map_err(|e| output_err(&summary, e))?;
        let csv = dir.join("telemetry.csv");
        self.telemetry.write_csv(&csv)?;
        let mut files = vec![summary, csv];
        if let Some(id) = &self.identifiability {
            let js = dir.join("identifiability.json");
            let text = serde_json::to_string_pretty(id).unwrap_or_default();
            std::fs::write(&js, text + "\n").map_err(|e| output_err(&js, e))?;
            let md = dir.join("identifiability.md");
            std::fs::write(&md, id.markdown()).map_err(|e| output_err(&md, e))?;
            files.extend([js, md]);
        }
        if !self.telemetry.is_empty() {
            files.extend(write_run_plots(&self.telemetry, &self.summary, dir)?);
        }
        Ok(files)
    }
}

/// The four controllers of spec §8 on the same plant: `adaptive`, `known`, `fixed`, `hybrid`.
pub const COMPARED: [ControllerKind; 4] = [
    ControllerKind::Adaptive,
    ControllerKind::Known,
    ControllerKind::Fixed,
    ControllerKind::Hybrid,
];

/// A prepared comparison (every run built, nothing run yet).
pub struct Comparison {
    runs: Vec<Experiment>,
    contact: String,
    desired_force_n: f64,
    corner_times_s: Vec<f64>,
}

/// The runs of a comparison.
pub struct ComparisonOutput {
    /// One run per controller, in [`COMPARED`] order.
    pub runs: Vec<RunOutput>,
    contact: String,
    desired_force_n: f64,
    corner_times_s: Vec<f64>,
}

impl Comparison {
    /// Build the four runs of `cfg` (its `controller.kind` is replaced by each kind in turn).
    pub fn prepare(cfg: &Config) -> Result<Comparison, ExperimentError> {
        let mut runs = Vec::new();
        for kind in COMPARED {
            let mut c = cfg.clone();
            c.controller.kind = kind;
            c.validate()?;
            runs.push(Experiment::from_config(&c)?);
        }
        let corner_times_s = runs[0].info.corner_times_s.clone();
        Ok(Comparison {
            runs,
            contact: contact_name(cfg.contact.model).into(),
            desired_force_n: cfg.task.desired_force_n,
            corner_times_s,
        })
    }

    /// Run them all (one after the other).
    pub fn run(self) -> ComparisonOutput {
        ComparisonOutput {
            runs: self.runs.into_iter().map(Experiment::run).collect(),
            contact: self.contact,
            desired_force_n: self.desired_force_n,
            corner_times_s: self.corner_times_s,
        }
    }
}

fn fmt_num(v: f64, scale: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{:.digits$}", v * scale)
    } else {
        "—".into()
    }
}

impl ComparisonOutput {
    /// The comparison table in markdown.
    pub fn markdown(&self) -> String {
        let mut s = format!(
            "# Controller comparison, {} contact\n\n\
             | controller | stable | contact kept | max / RMS error (mm) | max after transients (mm) | force RMS / after transients (N) | force min / max (N) | contact lost (s) | max \\|u\\| (V) | max \\|i\\| (A) | final π̂/π |\n\
             |---|---|---|---|---|---|---|---|---|---|---|\n",
            self.contact
        );
        for r in &self.runs {
            let m = &r.summary;
            let vmax = m.voltage_max_v.iter().fold(0.0f64, |a, v| a.max(*v));
            let imax = m.current_max_a.iter().fold(0.0f64, |a, v| a.max(*v));
            let ratio = m
                .params_ratio
                .iter()
                .map(|x| fmt_num(*x, 1.0, 3))
                .collect::<Vec<_>>()
                .join(", ");
            s.push_str(&format!(
                "| {} | {} | {} | {} / {} | {} | {} / {} | {} / {} | {} | {} | {} | {} |\n",
                m.controller,
                if m.stable { "yes" } else { "no" },
                if m.contact_kept { "yes" } else { "no" },
                fmt_num(m.position_error_max_m, 1e3, 3),
                fmt_num(m.position_error_rms_m, 1e3, 3),
                fmt_num(m.position_error_max_after_transients_m, 1e3, 3),
                fmt_num(m.force_error_rms_n, 1.0, 3),
                fmt_num(m.force_error_rms_after_transients_n, 1.0, 3),
                fmt_num(m.force_min_n, 1.0, 2),
                fmt_num(m.force_max_n, 1.0, 2),
                fmt_num(m.contact_lost_s, 1.0, 3),
                fmt_num(vmax, 1.0, 1),
                fmt_num(imax, 1.0, 2),
                ratio
            ));
        }
        s
    }

    /// The summaries as JSON (`{"contact": .., "runs": [summary, ..]}`).
    pub fn json(&self) -> String {
        let runs: Vec<&Summary> = self.runs.iter().map(|r| &r.summary).collect();
        serde_json::to_string_pretty(&serde_json::json!({
            "contact": self.contact,
            "runs": runs,
        }))
        .unwrap_or_default()
    }

    /// Write `compare.md`, `compare.json`, `compare.png` and each run's outputs in
    /// `dir/<controller>/`.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, ExperimentError> {
        let mut files = Vec::new();
        let md = dir.join("compare.md");
        std::fs::write(&md, self.markdown()).map_err(|e| output_err(&md, e))?;
        files.push(md);
        let js = dir.join("compare.json");
        std::fs::write(&js, self.json() + "\n").map_err(|e| output_err(&js, e))?;
        files.push(js);
        let png = dir.join("compare.png");
        let runs: Vec<CompareRun<'_>> = self
            .runs
            .iter()
            .map(|r| CompareRun {
                label: &r.summary.controller,
                telemetry: &r.telemetry,
            })
            .collect();
        write_compare_plot(
            &runs,
            self.desired_force_n,
            &self.corner_times_s,
            &format!("controller comparison, {} contact", self.contact),
            &png,
        )?;
        files.push(png);
        for r in &self.runs {
            let sub = dir.join(&r.summary.controller);
            prepare_output_dir(&sub)?;
            files.extend(r.write(&sub)?);
        }
        Ok(files)
    }
}
