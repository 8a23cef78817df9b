//! The experiment's telemetry table rebuilt from a recording, so `hfpc plot` draws the paper's
//! figures (and computes the spec §9 metrics) from what went over the bus.
//!
//! One row per recorded joint state (sample k, seq k + 1), as the controller service records
//! it (`src/rt/wiring.rs`): q, q̇, i of the sample; the force of the ForceSensor of the same
//! seq; the demanded voltages of the MotorCommand answering it, applied = saturated at the
//! supply (0 when disabled); the tool point from the forward kinematics of the measured q
//! (the truth with the paper's ideal sensors); the reference at the sample's `sim_time_s`;
//! π̂ = the newest estimate the controller could have used (published before the command,
//! answering an earlier sample) — for the non-adaptive controllers their constant parameters.
//! In lockstep this is the controller's own `telemetry.csv`, value for value (tested).

use hfpc_bus::{ForceSensor, JointState, MotorCommand, ParameterEstimate};
use hfpc_config::{Config, ControllerKind};
use hfpc_dynamics::ArmDynamics;
use hfpc_nodes::metrics::{summarize, Summary};
use hfpc_nodes::nodes::{frame_from_config, initial_estimate, load_arm};
use hfpc_nodes::telemetry::{
    Telemetry, TelemetrySample, FAULT_CONTACT_LOST, FAULT_CONTROLLER, FAULT_SATURATED,
};
use hfpc_record::reader::Recording;
use hfpc_record::recorder::RecordError;
use hfpc_services::wiring::telemetry_layout;
use hfpc_task::Reference;
use nalgebra::{DMatrix, DVector, Vector3};
use serde::Serialize;
use std::collections::BTreeMap;

/// How complete the recording was for the table.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct TableReport {
    /// Rows built.
    pub rows: usize,
    /// Joint states without a force sample of the same seq (no row).
    pub rows_without_force: usize,
    /// Rows without a command answering them (the previous command held, as the plant does).
    pub rows_without_command: usize,
    /// Repeated joint-state seqs (ignored).
    pub duplicate_samples: usize,
}

fn content(rec: &Recording, message: impl Into<String>) -> RecordError {
    RecordError::Content {
        path: rec.path.clone(),
        message: message.into(),
    }
}

/// Build the telemetry table of `rec` for the deployment `cfg`.
pub fn telemetry_from_recording(
    rec: &Recording,
    cfg: &Config,
) -> Result<(Telemetry, TableReport), RecordError> {
    let cfg_err = |e: &dyn std::fmt::Display| content(rec, format!("configuration: {e}"));
    let mut arm = load_arm(cfg).map_err(|e| cfg_err(&e))?;
    let (plane, frame) = frame_from_config(cfg).map_err(|e| cfg_err(&e))?;
    let reference = Reference::from_config(&cfg.task).map_err(|e| cfg_err(&e))?;
    let n = arm.dof();
    let p = arm.num_base_params();
    let constant = initial_estimate(cfg, arm.base_params()).map_err(|e| cfg_err(&e))?;
    let adaptive = cfg.controller.kind == ControllerKind::Adaptive;
    let supply_v: Vec<f64> = cfg.motors.iter().map(|m| m.supply_voltage_v).collect();
    if supply_v.len() != n {
        return Err(cfg_err(&format!(
            "{} motors for {n} joints",
            supply_v.len()
        )));
    }

    let mut samples: Vec<&JointState> = rec.joint_states.iter().map(|s| &s.msg).collect();
    samples.sort_by_key(|j| j.header.seq);
    let before = samples.len();
    samples.dedup_by_key(|j| j.header.seq);
    let mut report = TableReport {
        duplicate_samples: before - samples.len(),
        ..Default::default()
    };
    if let Some(j) = samples.iter().find(|j| j.n_joints as usize != n) {
        return Err(content(
            rec,
            format!(
                "joint state seq {} has {} joints, the configured model {n}",
                j.header.seq, j.n_joints
            ),
        ));
    }
    let force: BTreeMap<u64, &ForceSensor> = rec
        .force
        .iter()
        .map(|s| (s.msg.header.seq, &s.msg))
        .collect();
    let commands: BTreeMap<u64, &MotorCommand> = rec
        .commands
        .iter()
        .map(|s| (s.msg.answers_seq, &s.msg))
        .collect();
    let mut estimates: Vec<&ParameterEstimate> = rec
        .estimates
        .iter()
        .map(|s| &s.msg)
        .filter(|e| e.n_params as usize == p)
        .collect();
    estimates.sort_by_key(|e| (e.answers_seq, e.header.sent_ns));

    let mut tel = Telemetry::with_capacity(telemetry_layout(&arm), samples.len());
    let mut q = DVector::zeros(n);
    let mut qd = DVector::zeros(n);
    let mut tool = Vector3::zeros();
    let mut jv = DMatrix::zeros(3, n);
    let mut jdq = Vector3::zeros();
    let mut demanded = vec![0.0; n];
    let mut applied = vec![0.0; n];
    let mut params = constant.clone();
    let mut est_idx = 0;
    for js in samples {
        let seq = js.header.seq;
        let Some(fs) = force.get(&seq) else {
            report.rows_without_force += 1;
            continue;
        };
        let mut faults = 0;
        let mut enabled = true;
        match commands.get(&seq) {
            Some(c) => {
                demanded.copy_from_slice(&c.voltage_v[..n]);
                enabled = c.enable == 1;
            }
            None => report.rows_without_command += 1,
        }
        let ok = enabled && demanded.iter().all(|u| u.is_finite());
        if !ok {
            faults |= FAULT_CONTROLLER;
        }
        let mut saturated = false;
        for j in 0..n {
            let u = if ok { demanded[j] } else { 0.0 };
            let a = u.clamp(-supply_v[j], supply_v[j]);
            saturated |= a != u;
            applied[j] = a;
        }
        if saturated {
            faults |= FAULT_SATURATED;
        }
        if fs.normal_force_n.is_nan() || fs.normal_force_n <= 0.0 {
            faults |= FAULT_CONTACT_LOST;
        }
        if adaptive {
            // The newest estimate published before the command (lockstep: the one answering
            // the previous sample).
            let sent_by = commands.get(&seq).map(|c| c.header.sent_ns);
            while est_idx < estimates.len() {
                let e = estimates[est_idx];
                let usable =
                    e.answers_seq < seq && sent_by.map(|s| e.header.sent_ns <= s).unwrap_or(true);
                if !usable {
                    break;
                }
                params.copy_from_slice(&e.pi_hat[..p]);
                est_idx += 1;
            }
        }
        q.as_mut_slice().copy_from_slice(&js.q[..n]);
        qd.as_mut_slice().copy_from_slice(&js.qd[..n]);
        arm.tool_point(&q, &qd, &mut tool, &mut jv, &mut jdq);
        let t_s = js.header.sim_time_s;
        let r = reference.sample(t_s);
        tel.push(&TelemetrySample {
            t_s,
            q: &js.q[..n],
            qd: &js.qd[..n],
            current_a: &js.current_a[..n],
            voltage_demanded_v: &demanded,
            voltage_applied_v: &applied,
            tool_position_m: tool,
            reference_position_m: frame.to_world(&r.position_m),
            tool_in_plane_m: frame.in_plane(&tool),
            reference_in_plane_m: r.position_m,
            normal_force_n: fs.normal_force_n,
            desired_force_n: cfg.task.desired_force_n,
            phi_m: plane.signed_distance(&tool),
            params: &params,
            faults,
        })
        .map_err(|e| content(rec, e.to_string()))?;
        report.rows += 1;
    }
    Ok((tel, report))
}

/// The spec §9 metrics of the table, with the run description of `cfg` and `duration_s`.
pub fn summary_of(tel: &Telemetry, cfg: &Config, duration_s: f64) -> Result<Summary, RecordError> {
    let info = crate::cli::run_summary::run_info(cfg, duration_s, None).map_err(|message| {
        RecordError::Content {
            path: Default::default(),
            message,
        }
    })?;
    Ok(summarize(tel, &info))
}
