//! A fixed actuation delay d and its compensation (spec §7.4, docs/bus.md timing contract),
//! deterministic, in simulated time (`hfpc simulate`'s runner): the plant latches the command
//! answering sample k at t_k + d; the controller predicts across d.

use hfpc_config::Config;
use hfpc_experiment::Experiment;
use hfpc_nodes::nodes::ControllerNode;
use hfpc_nodes::Summary;
use std::path::Path;

/// The paper's experiment up to the third corner (two edges with their ramps, 2.3 s).
const DURATION: &str = "experiment.duration_s=2.3";

fn config(overrides: &[&str]) -> Config {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/paper.toml");
    Config::load(&path, &o).expect("paper config loads")
}

/// Plant with delay `plant_d`, controller told `controller_d`.
fn run(plant_d: f64, controller_d: f64) -> Summary {
    let pd = format!("plant.actuation_delay_s={plant_d}");
    let cd = format!("plant.actuation_delay_s={controller_d}");
    let controller = ControllerNode::from_config(&config(&[DURATION, &cd])).expect("controller");
    let s = Experiment::from_config(&config(&[DURATION, &pd]))
        .expect("experiment builds")
        .with_controller(controller)
        .run()
        .summary;
    eprintln!(
        "plant d = {plant_d:e} s, controller d = {controller_d:e} s: max {:.4} mm, RMS {:.4} mm, \
         max after transients {:.4} mm, force RMS after transients {:.4} N, stable {}",
        s.position_error_max_m * 1e3,
        s.position_error_rms_m * 1e3,
        s.position_error_max_after_transients_m * 1e3,
        s.force_error_rms_after_transients_n,
        s.stable
    );
    s
}

/// Ratios a/b of (max error, RMS error, force RMS after transients).
fn ratios(a: &Summary, b: &Summary) -> [f64; 3] {
    [
        a.position_error_max_m / b.position_error_max_m,
        a.position_error_rms_m / b.position_error_rms_m,
        a.force_error_rms_after_transients_n / b.force_error_rms_after_transients_n,
    ]
}

/// Measured (2.3 s, rigid, adaptive, 30 % prior): d = 0: 0.577 mm max, 0.118 mm RMS, force
/// 0.69 N RMS after transients. d = 0.5 ms compensated 0.570 / 0.129 / 0.71, ignored
/// 0.726 / 0.147 / 0.98; d = 0.8 ms compensated 0.560 / 0.128 / 0.76, ignored 20.4 / 12.7 / 16.5.
/// So compensated ÷ zero delay is at most 1.10 (the RMS at d = 0.5 and 0.8 ms), and ignored ÷
/// compensated at d = 0.5 ms is 1.27 / 1.14 / 1.38. The runs are deterministic; the bounds keep
/// a margin of about half the measured distance from 1 for a change of the law's numerics.
#[test]
fn compensated_delay_tracks_like_no_delay_and_uncompensated_is_clearly_worse() {
    let zero = run(0.0, 0.0);
    assert!(zero.stable);
    for (d, ignored_at_least) in [(5e-4, [1.13, 1.07, 1.19]), (8e-4, [10.0, 10.0, 5.0])] {
        let compensated = run(d, d);
        let ignored = run(d, 0.0);
        assert!(compensated.stable, "d = {d}");
        // Compensated: within 1.15× of the zero-delay run (measured at most 1.10×).
        let c = ratios(&compensated, &zero);
        eprintln!("d = {d}: compensated / zero delay (max, RMS, force): {c:.3?}");
        assert!(c.iter().all(|r| *r < 1.15), "d = {d}: {c:?}");
        // Ignoring the same delay is clearly worse than compensating it.
        let i = ratios(&ignored, &compensated);
        eprintln!("d = {d}: ignored / compensated (max, RMS, force): {i:.3?}");
        for (r, at_least) in i.iter().zip(ignored_at_least) {
            assert!(*r > at_least, "d = {d}: {i:?}");
        }
    }
}

#[test]
fn plant_node_holds_the_previous_command_until_the_latch() {
    use hfpc_nodes::nodes::PlantNode;
    let (u0, u1) = ([20.0, -5.0, 8.0], [-10.0, 12.0, 60.0]); // 60 V saturates at 48 V
    for d in [5e-4, 1e-3] {
        let mut latched =
            PlantNode::from_config(&config(&[&format!("plant.actuation_delay_s={d}")])).unwrap();
        let mut raw = PlantNode::from_config(&config(&[])).unwrap();
        for u in [&u0[..], &u1[..]] {
            latched.apply(u);
            latched.advance_period().unwrap();
        }
        // The start state's holding voltages until the first latch at d, u0 until T + d, then
        // u1 (saturated).
        let hold = raw.latched_v().to_vec();
        assert_eq!(latched.latched_v(), &[-10.0, 12.0, 48.0]);
        let p = raw.plant_mut();
        p.advance(&hold, d).unwrap();
        p.advance(&u0, 1e-3).unwrap();
        p.advance(&[-10.0, 12.0, 48.0], 1e-3 - d).unwrap();
        let (a, b) = (latched.sample().clone(), raw.sample().clone());
        // R i(0) of the equilibrium currents (1.86476, 0, −0.917286) A.
        assert!((hold[0] - 11.5 * 1.86476).abs() < 1e-3, "{hold:?}");
        assert_eq!(a.t_s, b.t_s);
        let dist =
            (&a.q - &b.q).amax() + (&a.qd - &b.qd).amax() + (&a.current_a - &b.current_a).amax();
        assert!(dist < 1e-12, "d = {d}: {dist:e}");
        assert_eq!(latched.applied_v(), &[-10.0, 12.0, 48.0]);
    }
}
