//! Property tests of every message validator: for any message (counts, sequence numbers and
//! every float drawn from ordinary values, NaN, ±inf, huge, negative and boundary values) the
//! validator never panics; what it accepts is valid by an independent oracle, and what it
//! refuses it refuses for a defect the message really has, named in the refusal.

use hfpc_msgs::*;
use proptest::prelude::*;

const N: u32 = 3;
const P: u32 = 5;

fn limits() -> Limits {
    Limits::new(N, P, 48.0, 4.0)
}

/// Floats as a broken or hostile peer sends them.
fn float() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -10.0..10.0_f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => prop_oneof![Just(1e300), Just(-1e300), Just(f64::MAX), Just(f64::MIN)],
        1 => prop_oneof![Just(480.0), Just(480.0000001), Just(1e3), Just(1e3 + 1e-9), Just(1e12), Just(-1e12 - 1.0)],
        1 => any::<f64>(),
    ]
}

fn count(expected: u32) -> impl Strategy<Value = u32> {
    prop_oneof![6 => Just(expected), 1 => 0..70_u32, 1 => any::<u32>()]
}

fn seq() -> impl Strategy<Value = u64> {
    prop_oneof![6 => 1..u64::MAX, 1 => Just(0_u64), 1 => Just(u64::MAX)]
}

fn flag_value() -> impl Strategy<Value = u32> {
    prop_oneof![4 => 0..2_u32, 1 => any::<u32>()]
}

fn floats<const K: usize>() -> impl Strategy<Value = [f64; K]> {
    // Mostly ordinary arrays with a few bad entries, so that refusals come from every field.
    (prop::collection::vec((0..K, float()), 0..4), -1.0..1.0_f64).prop_map(|(bad, base)| {
        let mut a = [base; K];
        for (i, v) in bad {
            a[i] = v;
        }
        a
    })
}

fn header() -> impl Strategy<Value = Header> {
    (seq(), any::<u64>(), float(), any::<u64>()).prop_map(|(seq, stamp_ns, sim_time_s, sent_ns)| {
        Header {
            seq,
            stamp_ns,
            sim_time_s,
            sent_ns,
        }
    })
}

/// The independent oracle: the first defect of `values` against `limit`.
fn bad_in(values: &[f64], limit: f64) -> bool {
    values.iter().any(|v| !v.is_finite() || v.abs() > limit)
}

/// A refusal's claim checked against the message: `value(field, index)` reads the field.
fn claim_holds(r: &Refusal, value: impl Fn(&str, usize) -> Option<f64>, h: &Header) -> bool {
    let text = r.to_string();
    match *r {
        Refusal::NonFinite { field, index } => {
            text.contains(field) && value(field, index).is_some_and(|v| !v.is_finite())
        }
        Refusal::OutOfRange {
            field,
            index,
            value: got,
            limit,
        } => {
            text.contains(field)
                && value(field, index).is_some_and(|v| v.to_bits() == got.to_bits())
                && (got.abs() > limit || field == "period_s")
        }
        Refusal::NoSequence => h.seq == 0 && text.contains("sequence"),
        Refusal::JointCount { got, expected } => got != expected || got as usize > MAX_JOINTS,
        Refusal::ParamCount { got, expected } => got != expected || got as usize > MAX_BASE_PARAMS,
        Refusal::BadFlag { field, value: v } => v > 1 && text.contains(field),
    }
}

// A fixed seed: every run, CI included, tries the same inputs (change it to explore others).
proptest! {
    #![proptest_config(ProptestConfig { cases: 400, failure_persistence: None, rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed), ..ProptestConfig::default() })]

    #[test]
    fn joint_state(h in header(), n in count(N), q in floats::<MAX_JOINTS>(), qd in floats::<MAX_JOINTS>(), i in floats::<MAX_JOINTS>()) {
        let mut m = JointState::zeroed();
        m.header = h;
        m.n_joints = n;
        m.q = q;
        m.qd = qd;
        m.current_a = i;
        let l = limits();
        let k = (n as usize).min(MAX_JOINTS);
        let valid = h.seq != 0 && n == N && !bad_in(&q[..k], l.max_abs_position)
            && !bad_in(&qd[..k], l.max_abs_velocity) && !bad_in(&i[..k], l.max_abs_current_a);
        match m.validate(&l) {
            Ok(()) => prop_assert!(valid),
            Err(r) => {
                prop_assert!(!valid);
                let value = |f: &str, x: usize| match f {
                    "q" => q.get(x).copied(),
                    "qd" => qd.get(x).copied(),
                    "current_a" => i.get(x).copied(),
                    _ => None,
                };
                prop_assert!(claim_holds(&r, value, &h), "{r}");
            }
        }
    }

    #[test]
    fn force_sensor(h in header(), f in float(), p in float(), c in flag_value()) {
        let mut m = ForceSensor::zeroed();
        m.header = h;
        m.normal_force_n = f;
        m.penetration_m = p;
        m.in_contact = c;
        let l = limits();
        let valid = h.seq != 0 && !bad_in(&[f], l.max_abs_force_n)
            && !bad_in(&[p], l.max_abs_position) && c <= 1;
        match m.validate(&l) {
            Ok(()) => prop_assert!(valid),
            Err(r) => {
                prop_assert!(!valid);
                let value = |name: &str, x: usize| match (name, x) {
                    ("normal_force_n", 0) => Some(f),
                    ("penetration_m", 0) => Some(p),
                    _ => None,
                };
                prop_assert!(claim_holds(&r, value, &h), "{r}");
            }
        }
    }

    #[test]
    fn motor_command(h in header(), n in count(N), e in flag_value(), u in floats::<MAX_JOINTS>(), answers in any::<u64>()) {
        let mut m = MotorCommand::zeroed();
        m.header = h;
        m.n_joints = n;
        m.enable = e;
        m.voltage_v = u;
        m.answers_seq = answers;
        let l = limits();
        let k = (n as usize).min(MAX_JOINTS);
        let valid = h.seq != 0 && n == N && e <= 1 && !bad_in(&u[..k], l.max_abs_voltage_v);
        match m.validate(&l) {
            // What is accepted can only ever drive finite voltages within the bound.
            Ok(()) => prop_assert!(valid),
            Err(r) => {
                prop_assert!(!valid);
                let value = |f: &str, x: usize| (f == "voltage_v").then(|| u.get(x).copied()).flatten();
                prop_assert!(claim_holds(&r, value, &h), "{r}");
            }
        }
    }

    #[test]
    fn adaptation_signals(h in header(), p in count(P), xi in floats::<6>(), w2 in floats::<{ 2 * MAX_BASE_PARAMS }>(),
                          w3 in floats::<{ 2 * MAX_BASE_PARAMS }>(), w4 in floats::<MAX_BASE_PARAMS>(),
                          fe in float(), period in prop_oneof![3 => Just(1e-3), 1 => float()]) {
        let mut m = AdaptationSignals::zeroed();
        m.header = h;
        m.n_params = p;
        m.xi = xi;
        m.neg_h11inv_w2 = w2;
        m.neg_h11inv_w3 = w3;
        m.w4 = w4;
        m.force_error_n = fe;
        m.period_s = period;
        let l = limits();
        let k = (p as usize).min(MAX_BASE_PARAMS);
        let rows_bad = |w: &[f64]| (0..2).any(|r| bad_in(&w[r * MAX_BASE_PARAMS..r * MAX_BASE_PARAMS + k], l.max_abs_signal));
        let valid = h.seq != 0 && p == P && !bad_in(&xi, l.max_abs_signal) && !rows_bad(&w2) && !rows_bad(&w3)
            && !bad_in(&w4[..k], l.max_abs_signal) && !bad_in(&[fe], l.max_abs_force_n)
            && period.is_finite() && period > 0.0 && period < 1.0;
        match m.validate(&l) {
            Ok(()) => prop_assert!(valid),
            Err(r) => {
                prop_assert!(!valid);
                let value = |f: &str, x: usize| match f {
                    "xi" => xi.get(x).copied(),
                    "neg_h11inv_w2" => w2.get(x).or_else(|| w2.get(x + MAX_BASE_PARAMS)).copied(),
                    "neg_h11inv_w3" => w3.get(x).or_else(|| w3.get(x + MAX_BASE_PARAMS)).copied(),
                    "w4" => w4.get(x).copied(),
                    "force_error_n" => Some(fe),
                    "period_s" => Some(period),
                    _ => None,
                };
                // The row blocks report the index within their row: accept either row.
                let ok = claim_holds(&r, value, &h) || match r {
                    Refusal::NonFinite { field: f @ ("neg_h11inv_w2" | "neg_h11inv_w3"), index } => {
                        let w = if f == "neg_h11inv_w2" { &w2 } else { &w3 };
                        !w[index].is_finite() || !w[index + MAX_BASE_PARAMS].is_finite()
                    }
                    Refusal::OutOfRange { field: f @ ("neg_h11inv_w2" | "neg_h11inv_w3"), index, value: v, .. } => {
                        let w = if f == "neg_h11inv_w2" { &w2 } else { &w3 };
                        w[index].to_bits() == v.to_bits() || w[index + MAX_BASE_PARAMS].to_bits() == v.to_bits()
                    }
                    _ => false,
                };
                prop_assert!(ok, "{r}");
            }
        }
    }

    #[test]
    fn parameter_estimate(h in header(), p in count(P), pi in floats::<MAX_BASE_PARAMS>()) {
        let mut m = ParameterEstimate::zeroed();
        m.header = h;
        m.n_params = p;
        m.pi_hat = pi;
        let l = limits();
        let k = (p as usize).min(MAX_BASE_PARAMS);
        let valid = h.seq != 0 && p == P && !bad_in(&pi[..k], l.max_abs_signal);
        match m.validate(&l) {
            Ok(()) => prop_assert!(valid),
            Err(r) => {
                prop_assert!(!valid);
                let value = |f: &str, x: usize| (f == "pi_hat").then(|| pi.get(x).copied()).flatten();
                prop_assert!(claim_holds(&r, value, &h), "{r}");
            }
        }
    }

    /// Any bytes at all (every field of these messages is an integer or a float, so every bit
    /// pattern is a value): never a panic, and an accepted command is a usable one.
    #[test]
    fn any_bytes(bytes in prop::collection::vec(any::<u8>(), core::mem::size_of::<MotorCommand>()..=core::mem::size_of::<MotorCommand>()),
                 js in prop::collection::vec(any::<u8>(), core::mem::size_of::<JointState>()..=core::mem::size_of::<JointState>())) {
        // SAFETY: the buffers are exactly the size of the types, which hold only u32/u64/f64
        // fields (any bit pattern valid); read_unaligned copies them out.
        let m: MotorCommand = unsafe { core::ptr::read_unaligned(bytes.as_ptr().cast()) };
        let s: JointState = unsafe { core::ptr::read_unaligned(js.as_ptr().cast()) };
        let l = Limits::new(m.n_joints.min(MAX_JOINTS as u32), P, 48.0, 4.0);
        if m.validate(&l).is_ok() {
            let n = m.n_joints as usize;
            prop_assert!(m.voltage_v[..n].iter().all(|u| u.is_finite() && u.abs() <= 480.0));
        }
        let _ = s.validate(&limits());
    }
}
