//! The JSON of every message is byte for byte what recordings have held since the format was
//! defined (`tests/golden/messages.v1.txt`, written by the hand-written codec this crate's
//! declarations replaced), so old recordings decode and new ones read the same. The schemas
//! differ from the old ones only in their descriptions (now the doc comments).
#![cfg(feature = "json")]

use hfpc_msgs::codec::{BusMessage, MessageKind};
use hfpc_msgs::*;
use serde_json::Value;

const GOLDEN: &str = include_str!("golden/messages.v1.txt");
const SCHEMAS_BEFORE: &str = include_str!("golden/schemas.before.jsonl");

fn header(seq: u64) -> Header {
    Header {
        seq,
        stamp_ns: 1_000_000 * seq + 17,
        sim_time_s: 1e-3 * (seq - 1) as f64,
        sent_ns: 123_456_789_012 + seq,
    }
}

/// The messages of the golden file, in its order.
fn samples() -> (
    JointState,
    ForceSensor,
    MotorCommand,
    AdaptationSignals,
    ParameterEstimate,
    NodeDiagnostics,
) {
    let mut js = JointState::zeroed();
    js.header = header(3);
    js.n_joints = 3;
    for j in 0..3 {
        js.q[j] = 0.1 + j as f64 / 3.0;
        js.qd[j] = -1e-7 * (j as f64 + 0.3);
        js.current_a[j] = 1.0 / (j as f64 + 7.0);
    }
    let mut fs = ForceSensor::zeroed();
    fs.header = header(3);
    fs.normal_force_n = 10.000000000000002;
    fs.penetration_m = 1e-300;
    fs.in_contact = 1;
    let mut mc = MotorCommand::zeroed();
    mc.header = header(3);
    mc.answers_seq = 3;
    mc.n_joints = 3;
    mc.enable = 1;
    mc.voltage_v[..3].copy_from_slice(&[47.9, -0.1, 3.0e-17]);
    let mut sig = AdaptationSignals::zeroed();
    sig.header = header(3);
    sig.answers_seq = 3;
    sig.n_params = 5;
    for i in 0..6 {
        sig.xi[i] = (i as f64).sin();
    }
    for k in 0..5 {
        sig.neg_h11inv_w2[k] = k as f64 * 0.7;
        sig.neg_h11inv_w2[MAX_BASE_PARAMS + k] = -(k as f64) * 1.3;
        sig.neg_h11inv_w3[k] = 1e9 / (k as f64 + 1.0);
        sig.neg_h11inv_w3[MAX_BASE_PARAMS + k] = -1e-9 * k as f64;
        sig.w4[k] = k as f64 + 0.25;
    }
    sig.force_error_n = -0.125;
    sig.period_s = 1e-3;
    let mut pe = ParameterEstimate::zeroed();
    pe.header = header(4);
    pe.answers_seq = 3;
    pe.n_params = 5;
    pe.flags = 1;
    pe.pi_hat[..5].copy_from_slice(&[1.1, 2.2, 3.3, 4.4, 5.5]);
    let mut d = NodeDiagnostics::new(2);
    d.header = header(9);
    d.state = 2;
    d.flags = 16;
    d.pid = 4242;
    d.cycles = 1000;
    d.period_ns = 1_000_000;
    d.wakeup_latency_ns = Percentiles {
        p50_ns: 1,
        p99_ns: 2,
        p999_ns: 3,
        max_ns: 4,
        count: 1000,
    };
    d.deadline_misses = 7;
    d.max_consecutive_misses = 2;
    d.last_refusal = 1;
    (js, fs, mc, sig, pe, d)
}

fn golden_lines() -> Vec<(&'static str, &'static str)> {
    GOLDEN
        .lines()
        .map(|l| l.split_once('\t').expect("type name, tab, JSON"))
        .collect()
}

fn check<T: BusMessage + PartialEq>(m: &T, line: (&str, &str)) {
    assert_eq!(line.0, T::TYPE_NAME);
    let mut buf = Vec::new();
    m.encode_json(&mut buf);
    assert_eq!(String::from_utf8_lossy(&buf), line.1, "{}", T::TYPE_NAME);
    let back = T::decode_json(line.1.as_bytes()).unwrap();
    assert_eq!(&back, m, "{}", T::TYPE_NAME);
}

#[test]
fn json_is_byte_for_byte_the_recorded_format() {
    let (js, fs, mc, sig, pe, d) = samples();
    let g = golden_lines();
    assert_eq!(g.len(), 8);
    check(&js, g[0]);
    check(&fs, g[1]);
    check(&mc, g[2]);
    check(&sig, g[3]);
    check(&pe, g[4]);
    check(&d, g[5]);

    // Non-finite floats are `null` and read back as NaN.
    let mut nan = js;
    nan.q[1] = f64::NAN;
    nan.header.sim_time_s = f64::INFINITY;
    let mut buf = Vec::new();
    nan.encode_json(&mut buf);
    assert_eq!(String::from_utf8_lossy(&buf), g[6].1);
    let back = JointState::decode_json(g[6].1.as_bytes()).unwrap();
    assert!(back.q[1].is_nan() && back.header.sim_time_s.is_nan());
    assert_eq!(back.q[0], js.q[0]);

    // Unknown role and state values: no informative names.
    let mut unknown = d;
    unknown.role = 9;
    unknown.state = 77;
    check(&unknown, g[7]);
}

/// A schema without its descriptions.
fn structure(v: &Value) -> Value {
    match v {
        Value::Object(o) => Value::Object(
            o.iter()
                .filter(|(k, _)| k.as_str() != "description")
                .map(|(k, x)| (k.clone(), structure(x)))
                .collect(),
        ),
        Value::Array(a) => Value::Array(a.iter().map(structure).collect()),
        x => x.clone(),
    }
}

#[test]
fn schemas_keep_their_structure_and_describe_every_field() {
    let before: Vec<Value> = SCHEMAS_BEFORE
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(before.len(), MessageKind::ALL.len());
    for (k, old) in MessageKind::ALL.into_iter().zip(&before) {
        let new = k.json_schema();
        assert_eq!(structure(&new), structure(old), "{}", k.type_name());
        fn described(v: &Value, path: &str) {
            if let Some(props) = v.get("properties").and_then(Value::as_object) {
                for (name, p) in props {
                    let d = p["description"].as_str().unwrap_or("");
                    assert!(d.len() > 3, "{path}.{name}: no description");
                    assert!(
                        !d.contains("[`") && !d.contains("](crate"),
                        "{path}.{name}: {d}"
                    );
                    described(p, &format!("{path}.{name}"));
                }
            }
        }
        described(&new, k.type_name());
    }
}
