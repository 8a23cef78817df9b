//! Cross-language check: Python (iceoryx2's bindings + ctypes) reads a JointState published by
//! Rust and answers with a MotorCommand that Rust reads and validates.
//! Skips (passes with a message) only when python3, the `iceoryx2` or the `hfpc_contract`
//! Python package is missing, and never under CI (`CI` set), where that fails.

mod common;

use hfpc_bus::*;
use std::process::Command;
use std::time::{Duration, Instant};

#[test]
fn python_reads_rust_joint_state_and_answers() {
    if !common::python_has(
        "python_reads_rust_joint_state_and_answers",
        "iceoryx2, hfpc_contract",
        &format!("pip install iceoryx2==0.10.0; {}", common::PIP_CONTRACT),
    ) {
        return;
    }
    let _host = common::busy_host();

    let prefix = common::unique_prefix("py");
    let names = ServiceNames::new("hfpc/pytest");
    let node = create_node("bus_python_test", Some(&prefix)).unwrap();
    let js_service = open_latest::<JointState>(&node, &names.joint_state()).unwrap();
    let cmd_service = open_latest::<MotorCommand>(&node, &names.motor_command()).unwrap();
    let js_pub = create_publisher(&js_service, Role::Plant).unwrap();
    let cmd_sub = create_subscriber(&cmd_service).unwrap();

    let seq = 42_u64;
    let mut js = JointState::zeroed();
    js.header.seq = seq;
    js.header.stamp_ns = 7;
    js.header.sim_time_s = 1e-3 * seq as f64;
    js.n_joints = 3;
    for i in 0..3 {
        js.q[i] = 0.1 * (i + 1) as f64;
        js.qd[i] = -0.01 * (i + 1) as f64;
        js.current_a[i] = 1.5 + i as f64;
    }
    publish(&js_pub, js).unwrap();

    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/bus_check.py");
    let sizes = format!(
        "JointState={},MotorCommand={},NodeDiagnostics={}",
        core::mem::size_of::<JointState>(),
        core::mem::size_of::<MotorCommand>(),
        core::mem::size_of::<NodeDiagnostics>()
    );
    let mut child = Command::new("python3")
        .arg(script)
        .args(["--prefix", &prefix, "--root", names.root()])
        .args(["--seq", &seq.to_string(), "--sizes", &sizes])
        .spawn()
        .unwrap();

    let limits = Limits {
        n_joints: 3,
        n_params: 5,
        max_abs_position: 1e3,
        max_abs_velocity: 1e3,
        max_abs_current_a: 100.0,
        max_abs_voltage_v: 480.0,
        max_abs_force_n: 1e6,
        max_abs_signal: 1e12,
    };
    let start = Instant::now();
    let mut command: Option<MotorCommand> = None;
    let status = loop {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "python check did not finish"
        );
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        let mut latest = None;
        take_latest(&cmd_sub, &mut latest).unwrap();
        if let Some(c) = latest {
            command = Some(c);
        }
        // Acknowledge once the command is there (Python then exits 0).
        let mut out = js;
        if command.is_some() {
            out.header.seq = seq + 1;
        }
        publish(&js_pub, out).unwrap();
        std::thread::sleep(Duration::from_millis(10));
    };
    assert!(status.success(), "bus_check.py failed: {status}");
    let c = command.expect("no MotorCommand received from Python");
    assert_eq!(c.validate(&limits), Ok(()));
    assert_eq!(c.answers_seq, seq);
    assert_eq!(c.enable, 1);
    assert_eq!(&c.voltage_v[..3], &[1.0, -2.0, 3.5]);
    assert_eq!(c.header.sim_time_s, 1e-3 * seq as f64);
    drop((js_pub, cmd_sub, js_service, cmd_service, node));
    common::remove_prefix_files(&prefix);
}
