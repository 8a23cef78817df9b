//! `hfpc model inspect|eval` end to end: exact JSON round trip, keys, exit codes.

use std::process::Command;

use hfpc::cli::model::evaluate;
use hfpc_model::load_urdf;
use nalgebra::DVector;
use serde_json::Value;

const URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/robots/paper4dof.urdf");
const PARAMS: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/config/robots/paper4dof.base_params.toml"
);

fn hfpc(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_hfpc"))
        .args(args)
        .output()
        .expect("run hfpc")
}

fn flat(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(flat).collect(),
        other => vec![other.as_f64().expect("number")],
    }
}

#[test]
fn eval_prints_exact_json() {
    let q = "0.3,-2.6,0.6";
    let out = hfpc(&[
        "model",
        "eval",
        "--robot",
        URDF,
        "--lock",
        "joint4=0",
        "--q",
        q,
        "--qd",
        "0.1,-0.2,0.3",
        "--qdd",
        "1,2,3",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let keys: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
    let mut expect = [
        "M",
        "g",
        "c",
        "tau",
        "tool_position",
        "tool_rotation",
        "jacobian",
        "jdot_qd",
        "kinetic_energy",
        "potential_energy",
    ];
    expect.sort_unstable();
    let mut got = keys.clone();
    got.sort_unstable();
    assert_eq!(got, expect);
    let model = load_urdf(URDF, &["joint4=0".parse().unwrap()]).unwrap();
    let tool = model.frame_id("tool_tip").unwrap();
    let o = evaluate(
        &model,
        tool,
        &DVector::from_vec(vec![0.3, -2.6, 0.6]),
        &DVector::from_vec(vec![0.1, -0.2, 0.3]),
        &DVector::from_vec(vec![1.0, 2.0, 3.0]),
    );
    let m_rows: Vec<f64> = o.m.transpose().iter().copied().collect();
    let j_rows: Vec<f64> = o.jacobian.transpose().iter().copied().collect();
    let r_rows: Vec<f64> = o.rotation.transpose().iter().copied().collect();
    let pairs: [(&str, Vec<f64>); 10] = [
        ("M", m_rows),
        ("g", o.g.as_slice().to_vec()),
        ("c", o.c.as_slice().to_vec()),
        ("tau", o.tau.as_slice().to_vec()),
        ("tool_position", o.position.as_slice().to_vec()),
        ("tool_rotation", r_rows),
        ("jacobian", j_rows),
        ("jdot_qd", o.jdot_qd.as_slice().to_vec()),
        ("kinetic_energy", vec![o.kinetic_energy]),
        ("potential_energy", vec![o.potential_energy]),
    ];
    for (k, want) in pairs {
        let got = flat(&v[k]);
        assert_eq!(got.len(), want.len(), "{k}");
        for (a, b) in got.iter().zip(&want) {
            assert_eq!(
                a.to_bits(),
                b.to_bits(),
                "{k}: {a:e} vs {b:e} (round trip must be exact)"
            );
        }
    }
    assert_eq!(v["jacobian"].as_array().unwrap().len(), 6);
    assert_eq!(v["M"].as_array().unwrap().len(), 3);
}

#[test]
fn inspect_lists_named_parameters() {
    let out = hfpc(&[
        "model",
        "inspect",
        "--robot",
        URDF,
        "--lock",
        "joint4=0",
        "--base-params",
        PARAMS,
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("dof 3"));
    assert!(text.contains("pi3        0.84770274"), "{text}");
    assert!(text.contains("base parameters (numeric, pivoted QR): 5"));
}

#[test]
fn bad_input_exits_2_with_message() {
    let cases: [(&[&str], &str); 6] = [
        (
            &["model", "eval", "--robot", URDF, "--q", "0.1,0.2"],
            "expected 4 values",
        ),
        (
            &["model", "eval", "--robot", URDF, "--q", "0.1,x,0,0"],
            "not a number",
        ),
        (
            &["model", "eval", "--robot", URDF, "--q", "0,0,inf,0"],
            "not finite",
        ),
        (
            &["model", "eval", "--robot", "/no/such.urdf", "--q", "0"],
            "file not found",
        ),
        (
            &[
                "model", "eval", "--robot", URDF, "--lock", "joint9=0", "--q", "0,0,0",
            ],
            "joint9",
        ),
        (
            &["model", "inspect", "--robot", URDF, "--base-params", PARAMS],
            "base",
        ),
    ];
    for (args, needle) in cases {
        let out = hfpc(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}
