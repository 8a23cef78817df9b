//! The opt-in improvements of docs/improvements.md (config/paper-improved.toml) against the
//! spec's nominal settings (config/paper.toml), on the same plant and reference, in the same
//! test: a relative, deterministic comparison (ideal sensors, no wall clock).

use hfpc_config::Config;
use hfpc_experiment::Experiment;
use hfpc_nodes::Summary;
use std::path::Path;

fn load(file: &str, overrides: &[&str]) -> Result<Config, hfpc_config::ConfigError> {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(file), &o)
}

fn run(file: &str, contact: &str) -> Summary {
    let cfg = load(file, &[&format!("contact.model={contact}")]).expect("config loads");
    Experiment::from_config(&cfg)
        .expect("experiment builds")
        .run()
        .summary
}

fn assert_beats(contact: &str) {
    let nominal = run("config/paper.toml", contact);
    let improved = run("config/paper-improved.toml", contact);
    eprintln!("{}\n{}", nominal.table(), improved.table());
    for s in [&nominal, &improved] {
        assert!(s.stable, "{contact}: unstable run");
        assert!(s.contact_kept, "{contact}: contact lost");
        assert!(s.contact_lost_s == 0.0);
        let umax = s.voltage_max_v.iter().fold(0.0f64, |a, v| a.max(*v));
        assert!(umax <= 48.0, "{contact}: demanded |u| = {umax} V > 48 V");
    }
    // Measured (docs/improvements.md): about 4.9x, 11x and 5x better; require at least 3x, 5x
    // and 3x so that the test states a real improvement, not noise.
    let ratio = |n: f64, i: f64| n / i;
    let max = ratio(nominal.position_error_max_m, improved.position_error_max_m);
    let after = ratio(
        nominal.position_error_max_after_transients_m,
        improved.position_error_max_after_transients_m,
    );
    let force = ratio(
        nominal.force_error_rms_after_transients_n,
        improved.force_error_rms_after_transients_n,
    );
    assert!(max > 3.0, "{contact}: max error only {max:.2}x better");
    assert!(
        after > 5.0,
        "{contact}: error after transients only {after:.2}x better"
    );
    assert!(
        force > 3.0,
        "{contact}: force RMS after transients only {force:.2}x better"
    );
    // And the improved run beats the spec §10 adaptive row outright.
    assert!(improved.position_error_max_m < 0.58e-3);
    assert!(improved.position_error_max_after_transients_m < 0.17e-3);
    assert!(improved.force_error_rms_after_transients_n < 0.46);
}

#[test]
fn improved_config_beats_nominal_on_rigid_contact() {
    assert_beats("rigid");
}

#[test]
fn improved_config_beats_nominal_on_compliant_contact() {
    assert_beats("compliant");
}

#[test]
fn improvement_keys_default_to_the_spec_law_and_are_validated() {
    let nominal = load("config/paper.toml", &[]).unwrap();
    assert_eq!(nominal.adaptation.normalization_margin, 0.0);
    assert_eq!(nominal.adaptation.force_row_bandwidth_per_s, 0.0);
    let improved = load("config/paper-improved.toml", &[]).unwrap();
    // Only [controller] gains and [adaptation] differ from the nominal deployment.
    let mut same = improved.clone();
    same.controller = nominal.controller.clone();
    same.adaptation = nominal.adaptation.clone();
    assert_eq!(same, nominal);
    for (bad, key) in [
        (
            "adaptation.normalization_margin=1.5",
            "adaptation.normalization_margin",
        ),
        (
            "adaptation.normalization_margin=-0.1",
            "adaptation.normalization_margin",
        ),
        (
            "adaptation.force_row_bandwidth_per_s=-1",
            "adaptation.force_row_bandwidth_per_s",
        ),
        (
            "adaptation.force_row_bandwidth_per_s=300",
            "adaptation.force_row_bandwidth_per_s",
        ),
    ] {
        let e = load("config/paper.toml", &[bad]).unwrap_err();
        assert!(e.to_string().contains(key), "{bad}: {e}");
    }
}
