//! The metrics every run reports (spec §9), computed from the per-period telemetry samples at
//! t = kT, and the [`Summary`] written to `summary.json`.
//!
//! - In-plane error e = x_p − x_pd (distance between tool point and reference in the compliance
//!   frame): max and RMS over the whole run and "after transients" — samples with t < window
//!   and in [t_c, t_c + window) for every corner time t_c (start of motion and final arrival
//!   included) are dropped.
//! - Force error λ − f_d: RMS (whole, after transients), min and max of λ, time out of contact
//!   = (number of samples with λ ≤ 0)·T.
//! - Max |u| demanded and max |i| per joint; final π̂ and the true π.
//! - Completed: no fault, the last planned sample instant answered, and at least
//!   [`MIN_ANSWERED_FRACTION`] of the planned samples answered (a real-time controller may skip
//!   a sample it could not answer in time; one that skipped many did not run the experiment).
//!   The planned instants up to the last answered one that have no sample are `samples_skipped`.
//! - Stable: every sample finite, |e| < 5 cm, demanded |u| < 500 V, |q̇| < 50, |i| < 100 A, and
//!   the run completed.

use super::telemetry::{Row, Telemetry};
use serde::{Deserialize, Deserializer, Serialize};

/// Stability bound on the in-plane error |e| (m, spec §9).
pub const STABLE_MAX_ERROR_M: f64 = 0.05;
/// Stability bound on the demanded voltage |u| (V, spec §9).
pub const STABLE_MAX_VOLTAGE_V: f64 = 500.0;
/// Stability bound on the joint rates |q̇| (rad/s or m/s, spec §9).
pub const STABLE_MAX_JOINT_RATE: f64 = 50.0;
/// Stability bound on the motor currents |i| (A, spec §9).
pub const STABLE_MAX_CURRENT_A: f64 = 100.0;
/// Share of the planned samples a run must have answered to count as completed. The metrics
/// describe the answered samples only: below this a real-time run's figures are those of
/// another experiment (a 38 ms host stall, the longest seen on this shared machine, skips
/// 0.6 % of the paper's 6201 samples).
pub const MIN_ANSWERED_FRACTION: f64 = 0.95;

/// What the metrics need besides the samples.
#[derive(Debug, Clone, PartialEq)]
pub struct RunInfo {
    /// Controller kind (`adaptive`, `known`, `fixed`, `hybrid`).
    pub controller: String,
    /// Contact model (`rigid`, `compliant`, `none`).
    pub contact: String,
    /// Control period T (s): the weight of one sample in `contact_lost_s`.
    pub period_s: f64,
    /// Transient window dropped after t = 0 and after every corner (s).
    pub transient_window_s: f64,
    /// Corner times t_c of the reference (s), including the start of motion and final arrival.
    pub corner_times_s: Vec<f64>,
    /// Desired normal force f_d (N).
    pub desired_force_n: f64,
    /// Names of the base parameters (same order as π).
    pub param_names: Vec<String>,
    /// True base parameters π of the simulated robot.
    pub params_true: Vec<f64>,
    /// Number of control periods the run was meant to have.
    pub expected_samples: usize,
    /// Why the run stopped early, if it did.
    pub fault: Option<String>,
    /// The scenario of the run (`[scenario]`), none for the paper's experiment.
    pub scenario: Option<ScenarioInfo>,
}

/// What the metrics need of a run's scenario (`[scenario]`).
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioInfo {
    /// `payload` or `tilted_plane`.
    pub name: String,
    /// Instant the plant changed (payload), s.
    pub change_time_s: Option<f64>,
    /// An in-plane error below this counts as recovered (m).
    pub recovery_threshold_m: f64,
    /// The true base parameters after the change, in the basis of `params_true`.
    pub params_true_after_change: Option<Vec<f64>>,
}

/// The metrics of one run (spec §9), serialised to `summary.json`.
///
/// The first keys after the run description are the spec §9 metrics every comparison reads; the others are
/// informative. Non-finite values are written as JSON `null` and read back as NaN.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Controller kind.
    pub controller: String,
    /// Contact model.
    pub contact: String,
    /// Simulated time covered by the samples (s).
    pub duration_s: f64,
    /// Control period (s).
    pub period_s: f64,
    /// Number of samples.
    pub samples: usize,
    /// Planned sample instants up to the last sample that have no sample (not answered in time
    /// by a real-time controller); 0 in simulated time.
    #[serde(default)]
    pub samples_skipped: usize,
    /// Max in-plane error |x_p − x_pd| over the run (m).
    #[serde(deserialize_with = "f64_or_nan")]
    pub position_error_max_m: f64,
    /// RMS in-plane error over the run (m).
    #[serde(deserialize_with = "f64_or_nan")]
    pub position_error_rms_m: f64,
    /// Max in-plane error after transients (m).
    #[serde(deserialize_with = "f64_or_nan")]
    pub position_error_max_after_transients_m: f64,
    /// RMS in-plane error after transients (m).
    #[serde(deserialize_with = "f64_or_nan")]
    pub position_error_rms_after_transients_m: f64,
    /// RMS of λ − f_d over the run (N).
    #[serde(deserialize_with = "f64_or_nan")]
    pub force_error_rms_n: f64,
    /// RMS of λ − f_d after transients (N).
    #[serde(deserialize_with = "f64_or_nan")]
    pub force_error_rms_after_transients_n: f64,
    /// Minimum normal force (N).
    #[serde(deserialize_with = "f64_or_nan")]
    pub force_min_n: f64,
    /// Maximum normal force (N).
    #[serde(deserialize_with = "f64_or_nan")]
    pub force_max_n: f64,
    /// Time out of contact: (samples with λ ≤ 0)·T (s).
    pub contact_lost_s: f64,
    /// Max |u| demanded by the controller, per joint (V).
    #[serde(deserialize_with = "vec_f64_or_nan")]
    pub voltage_max_v: Vec<f64>,
    /// Max |u| applied to the motors (after saturation), per joint (V).
    #[serde(deserialize_with = "vec_f64_or_nan")]
    pub voltage_applied_max_v: Vec<f64>,
    /// Max |i| per joint (A).
    #[serde(deserialize_with = "vec_f64_or_nan")]
    pub current_max_a: Vec<f64>,
    /// Final parameter estimate π̂.
    #[serde(deserialize_with = "vec_f64_or_nan")]
    pub params_final: Vec<f64>,
    /// True base parameters π.
    pub params_true: Vec<f64>,
    /// π̂_final / π, element-wise.
    #[serde(deserialize_with = "vec_f64_or_nan")]
    pub params_ratio: Vec<f64>,
    /// Names of the base parameters.
    pub param_names: Vec<String>,
    /// Stable in the sense of spec §9.
    pub stable: bool,
    /// λ > 0 at every sample.
    pub contact_kept: bool,
    /// The run reached its planned end.
    pub completed: bool,
    /// Why the run stopped early, if it did.
    pub fault: Option<String>,
    /// Desired normal force (N).
    pub desired_force_n: f64,
    /// Transient window used for the "after transients" metrics (s).
    pub transient_window_s: f64,
    /// Corner times of the reference (s).
    pub corner_times_s: Vec<f64>,
    /// The scenario (`payload`, `tilted_plane`); absent for the paper's experiment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenario: Option<String>,
    /// Payload: time from the change until the in-plane error stays below
    /// `scenario.recovery_threshold_m` to the end of the run (s): the first sample instant
    /// after the last one at or above it, minus the change instant; 0 if it never reached it,
    /// null if it is above it at the last sample.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recovery_time_s: Option<f64>,
    /// Payload: max in-plane error from the change to the end of the run (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_error_max_after_change_m: Option<f64>,
    /// Payload: the true base parameters after the change (the robot with the point mass).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params_true_after_change: Option<Vec<f64>>,
    /// Payload: π̂_final / π after the change, element-wise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params_ratio_after_change: Option<Vec<f64>>,
}

fn f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

fn vec_f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    Ok(Vec::<Option<f64>>::deserialize(d)?
        .into_iter()
        .map(|v| v.unwrap_or(f64::NAN))
        .collect())
}

/// True when the sample at `t_s` counts as "after transients" (spec §9): not before `window_s`
/// and not within [t_c, t_c + window_s) of any corner time t_c.
pub fn is_after_transients(t_s: f64, window_s: f64, corner_times_s: &[f64]) -> bool {
    // Tolerance for sample times computed as k·T in floating point.
    let eps = 1e-9;
    if t_s < window_s - eps {
        return false;
    }
    !corner_times_s
        .iter()
        .any(|&tc| t_s >= tc - eps && t_s < tc + window_s - eps)
}

fn row_is_stable(r: &Row<'_>) -> bool {
    let finite = |s: &[f64]| s.iter().all(|v| v.is_finite());
    finite(r.q())
        && finite(r.qd())
        && finite(r.current_a())
        && finite(r.voltage_demanded_v())
        && r.tool_position_m().iter().all(|v| v.is_finite())
        && r.normal_force_n().is_finite()
        && r.error_norm_m() < STABLE_MAX_ERROR_M
        && r.voltage_demanded_v()
            .iter()
            .all(|u| u.abs() < STABLE_MAX_VOLTAGE_V)
        && r.qd().iter().all(|w| w.abs() < STABLE_MAX_JOINT_RATE)
        && r.current_a().iter().all(|i| i.abs() < STABLE_MAX_CURRENT_A)
}

/// Running max that propagates NaN (a NaN sample makes the max NaN, so it is never hidden).
fn nan_max(acc: f64, v: f64) -> f64 {
    if acc.is_nan() || v.is_nan() {
        f64::NAN
    } else {
        acc.max(v)
    }
}

fn nan_min(acc: f64, v: f64) -> f64 {
    if acc.is_nan() || v.is_nan() {
        f64::NAN
    } else {
        acc.min(v)
    }
}

fn rms(sum_sq: f64, count: usize) -> f64 {
    if count == 0 {
        f64::NAN
    } else {
        (sum_sq / count as f64).sqrt()
    }
}

/// Compute the spec §9 metrics of a run.
pub fn summarize(telemetry: &Telemetry, info: &RunInfo) -> Summary {
    let n = telemetry.layout().num_joints();
    let p = telemetry.layout().num_params;
    let empty = telemetry.is_empty();
    let mut e_max = if empty { f64::NAN } else { 0.0 };
    let mut e_sq = 0.0;
    let mut e_max_at = f64::NAN;
    let mut e_sq_at = 0.0;
    let mut f_sq = 0.0;
    let mut f_sq_at = 0.0;
    let mut count_at = 0usize;
    let mut f_min = if empty { f64::NAN } else { f64::INFINITY };
    let mut f_max = if empty { f64::NAN } else { f64::NEG_INFINITY };
    let mut lost = 0usize;
    let mut u_max = vec![if empty { f64::NAN } else { 0.0 }; n];
    let mut ua_max = u_max.clone();
    let mut i_max = u_max.clone();
    let mut stable = !empty;
    for r in telemetry.rows() {
        let e = r.error_norm_m();
        let fe = r.normal_force_n() - r.desired_force_n();
        e_max = nan_max(e_max, e);
        e_sq += e * e;
        f_sq += fe * fe;
        if is_after_transients(r.t_s(), info.transient_window_s, &info.corner_times_s) {
            e_max_at = if count_at == 0 {
                e
            } else {
                nan_max(e_max_at, e)
            };
            e_sq_at += e * e;
            f_sq_at += fe * fe;
            count_at += 1;
        }
        let lambda = r.normal_force_n();
        f_min = nan_min(f_min, lambda);
        f_max = nan_max(f_max, lambda);
        // A NaN force is not a contact either.
        if lambda.is_nan() || lambda <= 0.0 {
            lost += 1;
        }
        for j in 0..n {
            u_max[j] = nan_max(u_max[j], r.voltage_demanded_v()[j].abs());
            ua_max[j] = nan_max(ua_max[j], r.voltage_applied_v()[j].abs());
            i_max[j] = nan_max(i_max[j], r.current_a()[j].abs());
        }
        stable &= row_is_stable(&r);
    }
    let count = telemetry.len();
    let params_final = telemetry
        .last()
        .map(|r| r.params().to_vec())
        .unwrap_or_else(|| vec![f64::NAN; p]);
    let params_ratio = params_final
        .iter()
        .zip(&info.params_true)
        .map(|(a, b)| a / b)
        .collect();
    let duration_s = telemetry.last().map(|r| r.t_s()).unwrap_or(0.0);
    // Completed = no fault, the run reached its last sample instant, and it answered enough of
    // its samples. A real-time run may have skipped a few samples (counted by the services as
    // stale inputs) and still be complete; a run that stopped early, or answered only part of
    // its samples, is not.
    let last_instant_s = info.expected_samples.saturating_sub(1) as f64 * info.period_s;
    let reached_end = count >= info.expected_samples
        || (count > 0 && duration_s >= last_instant_s - 0.5 * info.period_s);
    // (a rounding tolerance: 95 of 100 is exactly the fraction)
    let answered_enough =
        count as f64 + 1e-9 >= MIN_ANSWERED_FRACTION * info.expected_samples as f64;
    let completed = info.fault.is_none() && reached_end && answered_enough;
    let instants_covered = if empty {
        0
    } else {
        (duration_s / info.period_s).round() as usize + 1
    };
    let samples_skipped = instants_covered.saturating_sub(count);
    let mut recovery_time_s = None;
    let mut error_max_after_change = None;
    if let Some(ScenarioInfo {
        change_time_s: Some(t_c),
        recovery_threshold_m,
        ..
    }) = &info.scenario
    {
        // Samples from the change instant on (half a period of rounding tolerance).
        let mut e_max = f64::NAN;
        let mut last_above: Option<f64> = None;
        let mut last_t = f64::NAN;
        for r in telemetry.rows() {
            if r.t_s() < t_c - 0.5 * info.period_s {
                continue;
            }
            let e = r.error_norm_m();
            e_max = if e_max.is_nan() { e } else { nan_max(e_max, e) };
            if e.is_nan() || e >= *recovery_threshold_m {
                last_above = Some(r.t_s());
            }
            last_t = r.t_s();
        }
        error_max_after_change = Some(e_max);
        recovery_time_s = Some(match last_above {
            None if last_t.is_nan() => f64::NAN,
            None => 0.0,
            Some(t) if t >= last_t => f64::NAN,
            Some(t) => t + info.period_s - t_c,
        });
    }
    let after = info
        .scenario
        .as_ref()
        .and_then(|s| s.params_true_after_change.clone());
    let ratio_after = after.as_ref().map(|a| {
        params_final
            .iter()
            .zip(a)
            .map(|(x, y)| x / y)
            .collect::<Vec<f64>>()
    });
    Summary {
        scenario: info.scenario.as_ref().map(|s| s.name.clone()),
        recovery_time_s,
        position_error_max_after_change_m: error_max_after_change,
        params_true_after_change: after,
        params_ratio_after_change: ratio_after,
        controller: info.controller.clone(),
        contact: info.contact.clone(),
        duration_s,
        period_s: info.period_s,
        samples: count,
        samples_skipped,
        position_error_max_m: e_max,
        position_error_rms_m: rms(e_sq, count),
        position_error_max_after_transients_m: e_max_at,
        position_error_rms_after_transients_m: rms(e_sq_at, count_at),
        force_error_rms_n: rms(f_sq, count),
        force_error_rms_after_transients_n: rms(f_sq_at, count_at),
        force_min_n: f_min,
        force_max_n: f_max,
        contact_lost_s: lost as f64 * info.period_s,
        voltage_max_v: u_max,
        voltage_applied_max_v: ua_max,
        current_max_a: i_max,
        params_final,
        params_true: info.params_true.clone(),
        params_ratio,
        param_names: info.param_names.clone(),
        stable: stable && completed,
        contact_kept: lost == 0 && !empty,
        completed,
        fault: info.fault.clone(),
        desired_force_n: info.desired_force_n,
        transient_window_s: info.transient_window_s,
        corner_times_s: info.corner_times_s.clone(),
    }
}

impl Summary {
    /// Pretty JSON text of `summary.json`.
    pub fn to_json(&self) -> String {
        // Serialising plain numbers, strings and vectors cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Parse `summary.json` text.
    pub fn from_json(text: &str) -> Result<Summary, serde_json::Error> {
        serde_json::from_str(text)
    }

    /// A short human-readable table of the main metrics (printed by `hfpc simulate`).
    pub fn table(&self) -> String {
        let fmt_vec = |v: &[f64], digits: usize| {
            v.iter()
                .map(|x| format!("{x:.digits$}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let mut s = String::new();
        let mut line = |k: &str, v: String| {
            s.push_str(&format!("  {k:<38} {v}\n"));
        };
        line(
            "run",
            format!(
                "{} / {} contact, {:.3} s, {} samples{}",
                self.controller,
                self.contact,
                self.duration_s,
                self.samples,
                match self.samples_skipped {
                    0 => String::new(),
                    n => format!(" ({n} skipped)"),
                }
            ),
        );
        line(
            "in-plane error max / rms (mm)",
            format!(
                "{:.4} / {:.4}",
                1e3 * self.position_error_max_m,
                1e3 * self.position_error_rms_m
            ),
        );
        line(
            "  after transients max / rms (mm)",
            format!(
                "{:.4} / {:.4}",
                1e3 * self.position_error_max_after_transients_m,
                1e3 * self.position_error_rms_after_transients_m
            ),
        );
        line(
            "force error rms / after transients (N)",
            format!(
                "{:.3} / {:.3}",
                self.force_error_rms_n, self.force_error_rms_after_transients_n
            ),
        );
        line(
            "force min / max (N)",
            format!("{:.3} / {:.3}", self.force_min_n, self.force_max_n),
        );
        line("contact lost (s)", format!("{:.3}", self.contact_lost_s));
        line("max |u| demanded (V)", fmt_vec(&self.voltage_max_v, 2));
        line("max |i| (A)", fmt_vec(&self.current_max_a, 3));
        line("final pi_hat / pi", fmt_vec(&self.params_ratio, 3));
        line(
            "stable",
            match &self.fault {
                Some(f) => format!("{} ({f})", self.stable),
                None => self.stable.to_string(),
            },
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::telemetry::{TelemetryLayout, TelemetrySample};
    use nalgebra::{Vector2, Vector3};

    const T: f64 = 0.1;

    fn info(expected: usize) -> RunInfo {
        RunInfo {
            controller: "adaptive".into(),
            contact: "rigid".into(),
            period_s: T,
            transient_window_s: 0.2,
            corner_times_s: vec![0.5, 1.0],
            desired_force_n: 10.0,
            param_names: vec!["pi1".into(), "pi2".into()],
            params_true: vec![2.0, 4.0],
            expected_samples: expected,
            fault: None,
            scenario: None,
        }
    }

    /// Samples at t = kT with in-plane error `e[k]` (along t1), force `f[k]`, voltage `u[k]`.
    fn table(e: &[f64], f: &[f64], u: &[[f64; 2]], i: &[[f64; 2]]) -> Telemetry {
        table_at(&(0..e.len()).collect::<Vec<_>>(), e, f, u, i)
    }

    /// The same with the samples at t = k·T for the given `ks` only (skipped samples).
    fn table_at(ks: &[usize], e: &[f64], f: &[f64], u: &[[f64; 2]], i: &[[f64; 2]]) -> Telemetry {
        let layout = TelemetryLayout {
            prismatic: vec![true, false],
            num_params: 2,
        };
        let mut t = Telemetry::with_capacity(layout, e.len());
        for (j, &k) in ks.iter().enumerate() {
            let params = [1.0 + k as f64, 4.0];
            let q = [0.1, 0.2];
            let ua = [u[j][0].clamp(-48.0, 48.0), u[j][1].clamp(-48.0, 48.0)];
            t.push(&TelemetrySample {
                t_s: k as f64 * T,
                q: &q,
                qd: &[0.0, 1.0],
                current_a: &i[j],
                voltage_demanded_v: &u[j],
                voltage_applied_v: &ua,
                tool_position_m: Vector3::zeros(),
                reference_position_m: Vector3::zeros(),
                tool_in_plane_m: Vector2::new(e[j], 0.0),
                reference_in_plane_m: Vector2::zeros(),
                normal_force_n: f[j],
                desired_force_n: 10.0,
                phi_m: 0.0,
                params: &params,
                faults: 0,
            })
            .unwrap();
        }
        t
    }

    /// recovery_time_s: from the change to the first instant after the last sample at or
    /// above the threshold; null when the last sample is above; absent without a scenario.
    #[test]
    fn recovery_time_counts_from_the_change_to_staying_below_the_threshold() {
        let n = 8;
        let f = vec![10.0; n];
        let u = vec![[1.0, 1.0]; n];
        let i = vec![[0.1, 0.1]; n];
        let with = |after: Option<Vec<f64>>| {
            let mut inf = info(n);
            inf.scenario = Some(ScenarioInfo {
                name: "payload".into(),
                change_time_s: Some(0.2),
                recovery_threshold_m: 0.5,
                params_true_after_change: after,
            });
            inf
        };
        // A larger error before the change does not count.
        let e = [2.0, 0.1, 0.1, 0.9, 0.6, 0.3, 0.2, 0.1];
        let s = summarize(&table(&e, &f, &u, &i), &with(Some(vec![4.0, 8.0])));
        assert_eq!(s.scenario.as_deref(), Some("payload"));
        assert!((s.recovery_time_s.unwrap() - 0.3).abs() < 1e-12, "{s:?}");
        assert_eq!(s.position_error_max_after_change_m, Some(0.9));
        // π̂_final = (1 + 7, 4) against π after the change (4, 8).
        assert_eq!(s.params_ratio_after_change, Some(vec![2.0, 0.5]));
        let never = [2.0, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1];
        let s = summarize(&table(&never, &f, &u, &i), &with(None));
        assert_eq!(s.recovery_time_s, Some(0.0));
        let still = [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.7];
        let s = summarize(&table(&still, &f, &u, &i), &with(None));
        assert!(s.recovery_time_s.unwrap().is_nan());
        assert!(s.to_json().contains("\"recovery_time_s\": null"));
        let plain = summarize(&table(&e, &f, &u, &i), &info(n));
        assert_eq!(plain.recovery_time_s, None);
        assert!(!plain.to_json().contains("recovery_time_s"));
        assert!(!plain.to_json().contains("scenario"));
    }

    #[test]
    fn a_few_skipped_samples_keep_a_run_complete_but_many_or_stopping_early_do_not() {
        let all: Vec<usize> = (0..100).collect();
        let z = |n: usize| {
            (
                vec![0.0; n],
                vec![10.0; n],
                vec![[1.0, 1.0]; n],
                vec![[0.1; 2]; n],
            )
        };
        let run = |ks: &[usize]| {
            let (e, f, u, i) = z(ks.len());
            summarize(&table_at(ks, &e, &f, &u, &i), &info(100))
        };
        // Every planned sample: nothing skipped.
        let s = run(&all);
        assert!(s.completed && s.stable, "{s:?}");
        assert_eq!((s.samples, s.samples_skipped), (100, 0));
        // Samples 10..15 skipped (5 %), the last one answered: complete, and the gap counted.
        let ks: Vec<usize> = all
            .iter()
            .copied()
            .filter(|k| !(10..15).contains(k))
            .collect();
        let s = run(&ks);
        assert!(s.completed && s.stable, "{s:?}");
        assert_eq!((s.samples, s.samples_skipped), (95, 5));
        // One more skipped (94 % answered): not the planned experiment any more.
        let ks: Vec<usize> = all
            .iter()
            .copied()
            .filter(|k| !(10..16).contains(k))
            .collect();
        let s = run(&ks);
        assert!(!s.completed && !s.stable, "{s:?}");
        assert_eq!((s.samples, s.samples_skipped), (94, 6));
        // Every other sample (a controller answering half of them) reaches the end: incomplete.
        let ks: Vec<usize> = all.iter().copied().filter(|k| k % 2 == 1).collect();
        let s = run(&ks);
        assert!(!s.completed && !s.stable, "{s:?}");
        assert_eq!((s.samples, s.samples_skipped), (50, 50));
        // Samples 0..=96 of 100: every one answered, but the run stopped before its end.
        let s = run(&all[..97]);
        assert!(!s.completed && !s.stable, "{s:?}");
        assert_eq!(s.samples_skipped, 0);
    }

    #[test]
    fn transient_mask_drops_start_and_corner_windows() {
        let c = [0.5, 1.0];
        let kept: Vec<usize> = (0..15)
            .filter(|&k| is_after_transients(k as f64 * T, 0.2, &c))
            .collect();
        // t = 0, 0.1 (start), 0.5, 0.6 (corner 0.5), 1.0, 1.1 (corner 1.0) are dropped.
        assert_eq!(kept, vec![2, 3, 4, 7, 8, 9, 12, 13, 14]);
    }

    #[test]
    fn hand_made_samples_give_hand_computed_metrics() {
        // 10 samples, t = 0 .. 0.9; after transients: k = 2, 3, 4, 7, 8, 9.
        let e = [5.0, 4.0, 1.0, -2.0, 1.0, 9.0, 3.0, 1.0, 1.0, 1.0];
        let f = [20.0, 0.0, 10.0, 12.0, 8.0, -1.0, 10.0, 10.0, 10.0, 11.0];
        let mut u = [[1.0, -2.0]; 10];
        u[3] = [-60.0, 3.0];
        let mut i = [[0.5, 0.1]; 10];
        i[7] = [0.2, -2.5];
        let s = summarize(&table(&e, &f, &u, &i), &info(10));
        assert_eq!(s.samples, 10);
        assert_eq!(s.position_error_max_m, 9.0);
        let sum_sq: f64 = e.iter().map(|x| x * x).sum();
        assert!((s.position_error_rms_m - (sum_sq / 10.0).sqrt()).abs() < 1e-12);
        assert_eq!(s.position_error_max_after_transients_m, 2.0);
        let at_sq = 1.0 + 4.0 + 1.0 + 1.0 + 1.0 + 1.0;
        assert!((s.position_error_rms_after_transients_m - (at_sq / 6.0f64).sqrt()).abs() < 1e-12);
        let fe_sq: f64 = f.iter().map(|x| (x - 10.0) * (x - 10.0)).sum();
        assert!((s.force_error_rms_n - (fe_sq / 10.0).sqrt()).abs() < 1e-12);
        let fe_at = 0.0 + 4.0 + 4.0 + 0.0 + 0.0 + 1.0;
        assert!((s.force_error_rms_after_transients_n - (fe_at / 6.0f64).sqrt()).abs() < 1e-12);
        assert_eq!(s.force_min_n, -1.0);
        assert_eq!(s.force_max_n, 20.0);
        // λ = 0 and λ = −1 are two samples out of contact.
        assert!((s.contact_lost_s - 2.0 * T).abs() < 1e-15);
        assert!(!s.contact_kept);
        assert_eq!(s.voltage_max_v, vec![60.0, 3.0]);
        assert_eq!(s.voltage_applied_max_v, vec![48.0, 3.0]);
        assert_eq!(s.current_max_a, vec![0.5, 2.5]);
        assert_eq!(s.params_final, vec![10.0, 4.0]);
        assert_eq!(s.params_ratio, vec![5.0, 1.0]);
        // |e| = 9 m is far beyond 5 cm: not stable.
        assert!(!s.stable);
        assert!(s.completed);
    }

    #[test]
    fn small_bounded_run_is_stable_and_kept_in_contact() {
        let e = [1e-4; 10];
        let f = [10.0; 10];
        let s = summarize(
            &table(&e, &f, &[[20.0, -30.0]; 10], &[[1.0, -1.0]; 10]),
            &info(10),
        );
        assert!(s.stable && s.contact_kept && s.completed);
        assert_eq!(s.contact_lost_s, 0.0);
        assert_eq!(s.force_error_rms_n, 0.0);
    }

    #[test]
    fn each_stability_bound_is_enforced() {
        let ok_e = [1e-4; 4];
        let f = [10.0; 4];
        let base_u = [[20.0, -30.0]; 4];
        let base_i = [[1.0, -1.0]; 4];
        let mut u = base_u;
        u[2][1] = -500.0;
        assert!(!summarize(&table(&ok_e, &f, &u, &base_i), &info(4)).stable);
        let mut i = base_i;
        i[1][0] = 100.0;
        assert!(!summarize(&table(&ok_e, &f, &base_u, &i), &info(4)).stable);
        let mut e = ok_e;
        e[3] = 0.05;
        assert!(!summarize(&table(&e, &f, &base_u, &base_i), &info(4)).stable);
        let mut i = base_i;
        i[0][1] = f64::NAN;
        let s = summarize(&table(&ok_e, &f, &base_u, &i), &info(4));
        assert!(!s.stable);
        assert!(s.current_max_a[1].is_nan());
        // A run that stopped early is not stable, even if bounded so far.
        assert!(!summarize(&table(&ok_e, &f, &base_u, &base_i), &info(5)).stable);
        assert!(summarize(&table(&ok_e, &f, &base_u, &base_i), &info(4)).stable);
    }

    #[test]
    fn summary_json_has_the_agreed_keys_and_round_trips_nan() {
        let e = [1e-4, f64::NAN];
        let s = summarize(
            &table(&e, &[10.0, 10.0], &[[1.0, 1.0]; 2], &[[1.0, 1.0]; 2]),
            &info(2),
        );
        let text = s.to_json();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        for key in [
            "position_error_max_m",
            "position_error_rms_m",
            "position_error_max_after_transients_m",
            "force_error_rms_n",
            "force_error_rms_after_transients_n",
            "force_min_n",
            "force_max_n",
            "contact_lost_s",
            "voltage_max_v",
            "current_max_a",
            "params_final",
            "params_true",
            "stable",
        ] {
            assert!(v.get(key).is_some(), "missing {key} in {text}");
        }
        assert!(v["voltage_max_v"].is_array());
        assert!(v["position_error_max_m"].is_null());
        let back = Summary::from_json(&text).unwrap();
        assert!(back.position_error_max_m.is_nan());
        assert_eq!(back.params_true, s.params_true);
        assert!(s.table().contains("stable"));
    }

    #[test]
    fn empty_run_is_not_stable() {
        let s = summarize(&table(&[], &[], &[], &[]), &info(3));
        assert!(!s.stable && !s.contact_kept && !s.completed);
        assert!(s.position_error_max_m.is_nan());
    }
}
