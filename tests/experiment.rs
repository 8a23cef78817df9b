//! End-to-end tests of the single-process experiment (the spec §9–§10 targets).
//!
//! Deterministic: ideal sensors, no wall clock. The full 6.2 s runs of the comparison take a
//! few seconds; the other tests use shorter runs.

use hfpc_config::{Config, ContactModel, ControllerKind};
use hfpc_experiment::{Comparison, Experiment, RunOutput};
use hfpc_nodes::{Summary, Telemetry};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn paper_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("config/paper.toml")
}

fn config(overrides: &[&str]) -> Config {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Config::load(&paper_path(), &o).expect("paper config loads")
}

fn run(overrides: &[&str]) -> RunOutput {
    Experiment::from_config(&config(overrides))
        .expect("experiment builds")
        .run()
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hfpc-exp-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The four controllers on the rigid contact, full 6.2 s runs (computed once, shared).
fn comparison_rigid() -> &'static Vec<Summary> {
    static RUNS: OnceLock<Vec<Summary>> = OnceLock::new();
    RUNS.get_or_init(|| {
        let out = Comparison::prepare(&config(&["contact.model=rigid"]))
            .expect("comparison builds")
            .run();
        for r in &out.runs {
            eprintln!("{}", r.summary.table());
        }
        out.runs.into_iter().map(|r| r.summary).collect()
    })
}

fn summary_of(kind: &str) -> &'static Summary {
    comparison_rigid()
        .iter()
        .find(|s| s.controller == kind)
        .expect("controller in comparison")
}

fn assert_finite_summary(s: &Summary) {
    for (k, v) in [
        ("position_error_max_m", s.position_error_max_m),
        ("position_error_rms_m", s.position_error_rms_m),
        (
            "position_error_max_after_transients_m",
            s.position_error_max_after_transients_m,
        ),
        ("force_error_rms_n", s.force_error_rms_n),
        (
            "force_error_rms_after_transients_n",
            s.force_error_rms_after_transients_n,
        ),
        ("force_min_n", s.force_min_n),
        ("force_max_n", s.force_max_n),
        ("contact_lost_s", s.contact_lost_s),
    ] {
        assert!(v.is_finite(), "{}: {k} = {v}", s.controller);
    }
    for v in s
        .voltage_max_v
        .iter()
        .chain(&s.current_max_a)
        .chain(&s.params_final)
        .chain(&s.params_true)
    {
        assert!(v.is_finite(), "{}: {v}", s.controller);
    }
    assert_eq!(s.voltage_max_v.len(), 3);
    assert_eq!(s.current_max_a.len(), 3);
    assert_eq!(s.params_final.len(), 5);
    assert_eq!(s.params_true.len(), 5);
}

#[test]
fn every_controller_runs_end_to_end_on_a_short_run() {
    for kind in ["adaptive", "known", "fixed", "hybrid"] {
        let kind_override = format!("controller.kind={kind}");
        let out = run(&[&kind_override, "experiment.duration_s=0.8"]);
        let s = &out.summary;
        assert_eq!(s.controller, kind);
        assert_eq!(s.samples, 801, "{kind}");
        assert_eq!(out.telemetry.len(), 801);
        assert!(s.completed, "{kind}: {:?}", s.fault);
        assert!(s.stable, "{kind}:\n{}", s.table());
        assert_finite_summary(s);
        // Samples at t = kT.
        assert!((out.telemetry.row(800).t_s() - 0.8).abs() < 1e-9);
    }
}

#[test]
fn adaptive_rigid_meets_the_issue_targets() {
    let s = summary_of("adaptive");
    assert_finite_summary(s);
    assert!(s.stable, "{}", s.table());
    assert!(s.contact_kept && s.contact_lost_s == 0.0, "{}", s.table());
    assert!(s.position_error_max_m <= 0.6e-3, "{}", s.table());
    assert!(
        s.position_error_max_after_transients_m <= 0.2e-3,
        "{}",
        s.table()
    );
    assert!(s.force_error_rms_after_transients_n <= 0.5, "{}", s.table());
    assert!(s.voltage_max_v.iter().all(|u| *u <= 48.0), "{}", s.table());
    // π1 and π2 converge (spec §10).
    for k in 0..2 {
        assert!(
            (s.params_final[k] / s.params_true[k] - 1.0).abs() < 0.05,
            "{}",
            s.table()
        );
    }
}

#[test]
fn known_parameters_track_within_a_tenth_of_a_millimetre() {
    let s = summary_of("known");
    assert!(s.stable && s.contact_kept, "{}", s.table());
    assert!(s.position_error_max_m <= 0.1e-3, "{}", s.table());
    assert_eq!(s.params_final, s.params_true);
}

#[test]
fn fixed_and_hybrid_baselines_are_clearly_worse() {
    let a = summary_of("adaptive");
    for kind in ["fixed", "hybrid"] {
        let b = summary_of(kind);
        assert_finite_summary(b);
        assert!(
            b.position_error_max_after_transients_m > 5.0 * a.position_error_max_after_transients_m,
            "{kind}:\n{}\nadaptive:\n{}",
            b.table(),
            a.table()
        );
        assert!(
            b.position_error_rms_m > 5.0 * a.position_error_rms_m,
            "{kind}:\n{}",
            b.table()
        );
        assert!(
            b.force_error_rms_after_transients_n > 2.0 * a.force_error_rms_after_transients_n,
            "{kind}:\n{}",
            b.table()
        );
    }
}

#[test]
fn adaptive_compliant_meets_the_issue_targets() {
    let out = run(&["contact.model=compliant"]);
    let s = &out.summary;
    assert_eq!(s.contact, "compliant");
    assert!(s.stable && s.contact_kept, "{}", s.table());
    assert!(s.position_error_max_m <= 0.6e-3, "{}", s.table());
    assert!(
        s.position_error_max_after_transients_m <= 0.2e-3,
        "{}",
        s.table()
    );
    assert!(s.force_error_rms_after_transients_n <= 0.5, "{}", s.table());
    assert!(s.voltage_max_v.iter().all(|u| *u <= 48.0), "{}", s.table());
}

#[test]
fn same_run_twice_is_bit_identical() {
    let a = run(&["experiment.duration_s=1.0"]);
    let b = run(&["experiment.duration_s=1.0"]);
    assert_eq!(a.summary.to_json(), b.summary.to_json());
    assert_eq!(a.telemetry, b.telemetry);
}

#[test]
fn outputs_are_written_and_telemetry_round_trips() {
    let out = run(&["experiment.duration_s=0.7"]);
    let dir = tmp_dir("outputs");
    hfpc_experiment::prepare_output_dir(&dir).unwrap();
    let files = out.write(&dir).unwrap();
    assert!(files.len() >= 10, "{files:?}");
    let back = Telemetry::read_csv(&dir.join("telemetry.csv")).unwrap();
    assert_eq!(back, out.telemetry);
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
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
        assert!(json.get(key).is_some(), "summary.json lacks {key}");
    }
    assert_eq!(Summary::from_json(&text).unwrap(), out.summary);
    for png in [
        "path_3d.png",
        "positions.png",
        "tracking_error.png",
        "params.png",
        "force.png",
        "currents.png",
        "voltages.png",
        "overview.png",
    ] {
        let bytes = std::fs::read(dir.join(png)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{png}");
        assert!(bytes.len() > 20_000, "{png}: {} bytes", bytes.len());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn estimator_is_one_period_behind_the_controller() {
    // π̂ recorded at period k is the estimate the controller used; the first period uses the
    // prior and the estimate moves only from k = 1 on.
    let out = run(&["experiment.duration_s=0.05"]);
    let prior: Vec<f64> = out
        .summary
        .params_true
        .iter()
        .zip([0.7, 1.3, 0.7, 1.3, 0.7])
        .map(|(p, s)| p * s)
        .collect();
    assert_eq!(out.telemetry.row(0).params(), prior.as_slice());
    assert!(out
        .telemetry
        .rows()
        .skip(1)
        .any(|r| r.params() != prior.as_slice()));
}

#[test]
fn known_and_fixed_do_not_adapt() {
    for (kind, scale) in [("known", [1.0; 5]), ("fixed", [0.7, 1.3, 0.7, 1.3, 0.7])] {
        let k = format!("controller.kind={kind}");
        let out = run(&[&k, "experiment.duration_s=0.2"]);
        let expected: Vec<f64> = out
            .summary
            .params_true
            .iter()
            .zip(scale)
            .map(|(p, s)| p * s)
            .collect();
        assert!(out
            .telemetry
            .rows()
            .all(|r| r.params() == expected.as_slice()));
    }
}

#[test]
fn config_kinds_are_the_spec_ones() {
    let c = config(&["controller.kind=hybrid", "contact.model=compliant"]);
    assert_eq!(c.controller.kind, ControllerKind::Hybrid);
    assert_eq!(c.contact.model, ContactModel::Compliant);
}

fn hfpc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hfpc"))
}

#[test]
fn cli_bad_config_exits_2_names_the_key_and_writes_nothing() {
    let dir = tmp_dir("cli-bad");
    let out = hfpc()
        .args(["simulate", "--config"])
        .arg(paper_path())
        .args(["--set", "controller.force_gain=-1", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("controller.force_gain"), "{err}");
    assert!(!dir.exists(), "nothing may be written on a bad config");
}

#[test]
fn cli_unwritable_output_fails_before_running() {
    // A regular file where the output directory should be.
    let base = tmp_dir("cli-unwritable");
    std::fs::create_dir_all(&base).unwrap();
    let file = base.join("not-a-dir");
    std::fs::write(&file, b"x").unwrap();
    let out = hfpc()
        .args(["simulate", "--config"])
        .arg(paper_path())
        .args(["--set", "experiment.duration_s=0.01", "--out"])
        .arg(file.join("out"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("output directory"), "{err}");
    // No metrics were printed: nothing ran.
    assert!(!String::from_utf8_lossy(&out.stdout).contains("in-plane error"));
    std::fs::remove_dir_all(&base).unwrap();
}

#[test]
fn cli_short_run_writes_summary_and_prints_the_table() {
    let dir = tmp_dir("cli-run");
    let out = hfpc()
        .args(["simulate", "--config"])
        .arg(paper_path())
        .args([
            "--controller",
            "known",
            "--contact",
            "compliant",
            "--set",
            "experiment.duration_s=0.3",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("in-plane error"), "{stdout}");
    let s =
        Summary::from_json(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s.controller, "known");
    assert_eq!(s.contact, "compliant");
    assert!(dir.join("overview.png").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

fn run_with_identifiability(overrides: &[&str]) -> RunOutput {
    let cfg = config(overrides);
    Experiment::from_config(&cfg)
        .and_then(|x| x.with_identifiability(&cfg))
        .expect("experiment builds")
        .run()
}

/// The triangle hardly excites π5 (spec §10: weakly excited): its own e-folds over the run
/// are the smallest of the five and π̂5 ends ~23 % low. The excitation option
/// (`task.excitation`, 2 mm at 8 Hz along t2) multiplies π5's excitation and brings every
/// π̂_j within 5 % of π_j (measured: 0.953 the worst, docs/improvements.md §8).
#[test]
fn the_excitation_option_makes_all_five_parameters_converge() {
    let plain = run_with_identifiability(&[]);
    let excited = run_with_identifiability(&[
        "task.excitation.amplitude_m=0.002",
        "task.excitation.frequency_hz=8",
    ]);
    let whole = |r: &RunOutput| {
        r.identifiability
            .as_ref()
            .expect("analysis requested")
            .segments
            .last()
            .expect("whole run")
            .clone()
    };
    let (p, e) = (whole(&plain), whole(&excited));
    assert_eq!(p.segment, "whole run");
    assert_eq!(p.samples, 6201);
    let least = (0..5)
        .min_by(|&a, &b| p.excitation[a].total_cmp(&p.excitation[b]))
        .unwrap();
    assert_eq!(
        least, 4,
        "π5 is the least excited column: {:?}",
        p.excitation
    );
    assert!(
        e.excitation[4] > 5.0 * p.excitation[4],
        "{} vs {}",
        e.excitation[4],
        p.excitation[4]
    );
    let r5 = plain.summary.params_ratio[4];
    assert!(r5 < 0.8, "π̂5/π5 = {r5} without the excitation");
    for (j, r) in excited.summary.params_ratio.iter().enumerate() {
        assert!((r - 1.0).abs() < 0.05, "π̂{}/π{} = {r}", j + 1, j + 1);
    }
    assert!(excited.summary.stable && excited.summary.contact_kept);
    // The analysis is written next to the summary.
    let dir = tmp_dir("ident");
    std::fs::create_dir_all(&dir).unwrap();
    let files = excited.write(&dir).unwrap();
    assert!(files.iter().any(|f| f.ends_with("identifiability.json")));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The payload scenario in one process: the adaptive law stays under 0.2 mm after the change
/// (recovery_time_s = 0) while the known-parameter law (pre-change parameters) does not
/// recover; π̂1 converges to the new total mass.
#[test]
fn payload_scenario_adaptive_recovers_known_does_not() {
    let adaptive = run(&["scenario.kind=payload"]).summary;
    let known = run(&["scenario.kind=payload", "controller.kind=known"]).summary;
    assert_eq!(adaptive.scenario.as_deref(), Some("payload"));
    let ea = adaptive.position_error_max_after_change_m.unwrap();
    let ek = known.position_error_max_after_change_m.unwrap();
    assert!(ea < 2e-4, "adaptive after the change: {ea}");
    assert!(
        ek > 2.0 * ea,
        "known after the change: {ek} vs adaptive {ea}"
    );
    assert!(adaptive.recovery_time_s.unwrap() < 0.5);
    assert!(
        known.recovery_time_s.unwrap().is_nan(),
        "{:?}",
        known.recovery_time_s
    );
    let r = adaptive.params_ratio_after_change.unwrap();
    assert!((r[0] - 1.0).abs() < 0.01, "π̂1 / (π1 + m) = {}", r[0]);
    assert!(adaptive.stable && adaptive.contact_kept);
}

/// The tilted plane (5°): contact kept; with the online normal estimate the known-parameter
/// law's force error after transients falls to the nominal plane's level and the adaptive
/// law's below its figure without the estimate (rigid and compliant contact).
#[test]
fn tilted_plane_normal_estimate_restores_the_force_channel() {
    for contact in ["contact.model=rigid", "contact.model=compliant"] {
        let f = |sets: &[&str]| {
            let mut all = vec!["scenario.kind=tilted_plane", contact];
            all.extend_from_slice(sets);
            run(&all).summary
        };
        let known = f(&["controller.kind=known"]);
        let known_ne = f(&["controller.kind=known", "normal_estimate.enabled=true"]);
        let adaptive = f(&[]);
        let adaptive_ne = f(&["normal_estimate.enabled=true"]);
        for s in [&known, &known_ne, &adaptive, &adaptive_ne] {
            assert!(s.stable && s.contact_kept, "{contact}: {s:?}");
            assert_eq!(s.scenario.as_deref(), Some("tilted_plane"));
        }
        let (k0, k1) = (
            known.force_error_rms_after_transients_n,
            known_ne.force_error_rms_after_transients_n,
        );
        assert!(k0 > 0.3 && k1 < 0.05, "{contact}: known {k0} → {k1} N");
        let (a0, a1) = (
            adaptive.force_error_rms_after_transients_n,
            adaptive_ne.force_error_rms_after_transients_n,
        );
        assert!(a1 < 0.85 * a0, "{contact}: adaptive {a0} → {a1} N");
    }
}
