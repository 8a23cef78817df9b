//! JSON encoding and JSON Schema of every bus message (feature `json`).
//!
//! MCAP channels use the `json` message encoding with a `jsonschema` schema per message type,
//! which Foxglove and PlotJuggler open without any plug-in. One JSON object per message:
//! the header as `header {seq, stamp_ns, sim_time_s, sent_ns}`, then the message's fields
//! with the names of `messages.rs` (units in the names and in the schema's descriptions, which
//! are the fields' doc comments). Arrays hold only their valid entries (the count, `n_joints` /
//! `n_params`; entries past it are 0 on the bus). The 2×p blocks of the adaptation signals are
//! written as two rows. Floats use the shortest representation that reads back bit-identical;
//! a non-finite float (which the bus refuses anyway) is written as `null` and read back as NaN.
//! Reserved padding is not written.
//!
//! [`BusMessage::decode_json`] is the exact inverse of [`BusMessage::encode_json`], so a
//! recording can be replayed (`hfpc replay`) and turned back into a telemetry table. Every
//! message type gets all of this from its one declaration (`crate::declare`).

use crate::messages::{
    AdaptationSignals, ForceSensor, Header, JointState, MotorCommand, NodeDiagnostics,
    ParameterEstimate,
};
use iceoryx2::prelude::ZeroCopySend;
use serde::Serialize;
use serde_json::{json, Map, Value};

/// A JSON message could not be decoded into its bus type.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    /// Not JSON.
    #[error("{type_name}: {source}")]
    Json {
        /// Message type.
        type_name: &'static str,
        /// Parser error (names line and column).
        source: serde_json::Error,
    },
    /// An array is longer than the bus type's capacity.
    #[error("{type_name}: field `{field}` has {got} entries, the bus carries at most {max}")]
    TooLong {
        /// Message type.
        type_name: &'static str,
        /// Field name.
        field: String,
        /// Entries in the JSON.
        got: usize,
        /// Capacity.
        max: usize,
    },
    /// A field of the message is missing.
    #[error("{type_name}: missing field `{field}`")]
    Missing {
        /// Message type.
        type_name: &'static str,
        /// Field path (`header.seq`).
        field: String,
    },
    /// A field that the message type does not have.
    #[error("{type_name}: unknown field `{field}`")]
    Unknown {
        /// Message type.
        type_name: &'static str,
        /// Field path.
        field: String,
    },
    /// A field holds a value of the wrong kind.
    #[error("{type_name}: field `{field}` is not {expected}")]
    WrongType {
        /// Message type.
        type_name: &'static str,
        /// Field path.
        field: String,
        /// What it should be.
        expected: &'static str,
    },
}

/// The kinds of message on the hfpc bus, in the order of the channels of a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MessageKind {
    /// [`JointState`].
    JointState,
    /// [`ForceSensor`].
    ForceSensor,
    /// [`MotorCommand`].
    MotorCommand,
    /// [`AdaptationSignals`].
    AdaptationSignals,
    /// [`ParameterEstimate`].
    ParameterEstimate,
    /// [`NodeDiagnostics`].
    NodeDiagnostics,
}

impl MessageKind {
    /// All kinds.
    pub const ALL: [MessageKind; 6] = [
        MessageKind::JointState,
        MessageKind::ForceSensor,
        MessageKind::MotorCommand,
        MessageKind::AdaptationSignals,
        MessageKind::ParameterEstimate,
        MessageKind::NodeDiagnostics,
    ];

    /// The versioned iceoryx2 type name (also the MCAP schema name).
    pub fn type_name(self) -> &'static str {
        match self {
            MessageKind::JointState => JointState::TYPE_NAME,
            MessageKind::ForceSensor => ForceSensor::TYPE_NAME,
            MessageKind::MotorCommand => MotorCommand::TYPE_NAME,
            MessageKind::AdaptationSignals => AdaptationSignals::TYPE_NAME,
            MessageKind::ParameterEstimate => ParameterEstimate::TYPE_NAME,
            MessageKind::NodeDiagnostics => NodeDiagnostics::TYPE_NAME,
        }
    }

    /// Kind of a type name; `None` for anything else.
    pub fn from_type_name(name: &str) -> Option<MessageKind> {
        MessageKind::ALL.into_iter().find(|k| k.type_name() == name)
    }

    /// The JSON Schema of this kind.
    pub fn json_schema(self) -> Value {
        match self {
            MessageKind::JointState => JointState::json_schema(),
            MessageKind::ForceSensor => ForceSensor::json_schema(),
            MessageKind::MotorCommand => MotorCommand::json_schema(),
            MessageKind::AdaptationSignals => AdaptationSignals::json_schema(),
            MessageKind::ParameterEstimate => ParameterEstimate::json_schema(),
            MessageKind::NodeDiagnostics => NodeDiagnostics::json_schema(),
        }
    }
}

/// A bus message that can be recorded: its header, its JSON form and its JSON Schema.
pub trait BusMessage: core::fmt::Debug + Copy + ZeroCopySend + JsonValue + 'static {
    /// The kind.
    const KIND: MessageKind;
    /// The versioned type name (the iceoryx2 `#[type_name]` of the declaration).
    const TYPE_NAME: &'static str;
    /// The message's header.
    fn header(&self) -> &Header;
    /// Append the JSON object of this message to `out`.
    fn encode_json(&self, out: &mut Vec<u8>) {
        self.encode(out);
    }
    /// Decode a JSON object written by [`BusMessage::encode_json`].
    fn decode_json(data: &[u8]) -> Result<Self, CodecError> {
        let v: Value = serde_json::from_slice(data).map_err(|source| CodecError::Json {
            type_name: Self::TYPE_NAME,
            source,
        })?;
        Self::decode(&v, Self::TYPE_NAME, "")
    }
    /// The JSON Schema (draft 2020-12) of the JSON object.
    fn json_schema() -> Value;
}

/// Implements [`BusMessage`] for declared message types (the description of the schema is
/// the struct's doc comment).
macro_rules! bus_messages {
    ($($name:ident),* $(,)?) => {
        $(
            impl BusMessage for $name {
                const KIND: MessageKind = MessageKind::$name;
                const TYPE_NAME: &'static str = $name::LAYOUT.type_name;
                fn header(&self) -> &Header {
                    &self.header
                }
                fn json_schema() -> Value {
                    message_schema(
                        Self::TYPE_NAME,
                        <Self as JsonValue>::schema(&crate::declare::doc_text($name::LAYOUT.doc)),
                    )
                }
            }
        )*
    };
}

bus_messages!(
    JointState,
    ForceSensor,
    MotorCommand,
    AdaptationSignals,
    ParameterEstimate,
    NodeDiagnostics
);

/// The JSON form of one bus field type (implemented by the declaration of every struct).
pub trait JsonValue: Sized {
    /// Capacity, for fixed arrays (0 otherwise).
    const MAX_ITEMS: usize = 0;
    /// Append the JSON of the value to `out`.
    fn encode(&self, out: &mut Vec<u8>);
    /// Decode the JSON at `path` of a message of type `type_name`.
    fn decode(v: &Value, type_name: &'static str, path: &str) -> Result<Self, CodecError>;
    /// The JSON Schema of the value.
    fn schema(description: &str) -> Value;
}

impl JsonValue for u32 {
    fn encode(&self, out: &mut Vec<u8>) {
        write_json(out, self);
    }
    fn decode(v: &Value, type_name: &'static str, path: &str) -> Result<Self, CodecError> {
        v.as_u64()
            .and_then(|x| u32::try_from(x).ok())
            .ok_or_else(|| wrong(type_name, path, "an unsigned 32-bit integer"))
    }
    fn schema(description: &str) -> Value {
        json!({"type": "integer", "minimum": 0, "description": description})
    }
}

impl JsonValue for u64 {
    fn encode(&self, out: &mut Vec<u8>) {
        write_json(out, self);
    }
    fn decode(v: &Value, type_name: &'static str, path: &str) -> Result<Self, CodecError> {
        v.as_u64()
            .ok_or_else(|| wrong(type_name, path, "an unsigned 64-bit integer"))
    }
    fn schema(description: &str) -> Value {
        json!({"type": "integer", "minimum": 0, "description": description})
    }
}

impl JsonValue for f64 {
    fn encode(&self, out: &mut Vec<u8>) {
        // serde_json writes the shortest exact form, and `null` for NaN and infinities.
        write_json(out, self);
    }
    fn decode(v: &Value, type_name: &'static str, path: &str) -> Result<Self, CodecError> {
        float(v).ok_or_else(|| wrong(type_name, path, "a number or null"))
    }
    fn schema(description: &str) -> Value {
        json!({"type": "number", "description": description})
    }
}

/// A fixed array without a count: every entry is valid.
impl<const N: usize> JsonValue for [f64; N] {
    const MAX_ITEMS: usize = N;
    fn encode(&self, out: &mut Vec<u8>) {
        encode_floats(out, self);
    }
    fn decode(v: &Value, type_name: &'static str, path: &str) -> Result<Self, CodecError> {
        let mut a = [0.0; N];
        let items = v
            .as_array()
            .ok_or_else(|| wrong(type_name, path, "an array of numbers"))?;
        if items.len() > N {
            return Err(CodecError::TooLong {
                type_name,
                field: path.to_string(),
                got: items.len(),
                max: N,
            });
        }
        for (d, x) in a.iter_mut().zip(items) {
            *d = float(x).ok_or_else(|| wrong(type_name, path, "an array of numbers"))?;
        }
        Ok(a)
    }
    fn schema(description: &str) -> Value {
        floats_schema(description, N)
    }
}

// ---------------------------------------------------------------------------------------------
// Building blocks of the declarations' generated code.

fn write_json<T: Serialize + ?Sized>(out: &mut Vec<u8>, v: &T) {
    // Serialising numbers and strings into a Vec cannot fail.
    let _ = serde_json::to_writer(&mut *out, v);
}

fn float(v: &Value) -> Option<f64> {
    match v {
        Value::Null => Some(f64::NAN),
        Value::Number(n) => n.as_f64(),
        _ => None,
    }
}

fn wrong(type_name: &'static str, path: &str, expected: &'static str) -> CodecError {
    CodecError::WrongType {
        type_name,
        field: path.to_string(),
        expected,
    }
}

/// `path.key` (or `key` at the top level).
pub fn join(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

/// The object at `path`.
pub fn object_of<'a>(
    v: &'a Value,
    type_name: &'static str,
    path: &str,
) -> Result<&'a Map<String, Value>, CodecError> {
    v.as_object().ok_or_else(|| {
        wrong(
            type_name,
            if path.is_empty() { "(message)" } else { path },
            "an object",
        )
    })
}

/// Field `key` of the object at `path`, which must be there.
pub fn required<'a>(
    obj: &'a Map<String, Value>,
    type_name: &'static str,
    path: &str,
    key: &str,
) -> Result<&'a Value, CodecError> {
    obj.get(key).ok_or_else(|| CodecError::Missing {
        type_name,
        field: join(path, key),
    })
}

/// Write `"key":`, after a comma unless it is the first key.
pub fn key(out: &mut Vec<u8>, first: &mut bool, key: &str) {
    if !*first {
        out.push(b',');
    }
    *first = false;
    write_json(out, key);
    out.push(b':');
}

/// A JSON string.
pub fn encode_str(out: &mut Vec<u8>, s: &str) {
    write_json(out, s);
}

/// The first `count` entries of `a` (all of them when the count exceeds the capacity).
pub fn valid(a: &[f64], count: u32) -> &[f64] {
    &a[..(count as usize).min(a.len())]
}

/// A JSON array of floats.
pub fn encode_floats(out: &mut Vec<u8>, a: &[f64]) {
    out.push(b'[');
    for (i, x) in a.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        write_json(out, x);
    }
    out.push(b']');
}

/// The rows of a row-major block of row stride `stride`, `count` valid entries per row.
pub fn encode_rows(out: &mut Vec<u8>, block: &[f64], stride: usize, count: u32) {
    out.push(b'[');
    for (r, row) in block.chunks(stride).enumerate() {
        if r > 0 {
            out.push(b',');
        }
        encode_floats(out, valid(row, count));
    }
    out.push(b']');
}

/// Fill the first entries of `dst` from a JSON array of at most its capacity.
pub fn decode_floats(
    v: &Value,
    type_name: &'static str,
    field: &str,
    dst: &mut [f64],
) -> Result<(), CodecError> {
    let items = v
        .as_array()
        .ok_or_else(|| wrong(type_name, field, "an array of numbers"))?;
    if items.len() > dst.len() {
        return Err(CodecError::TooLong {
            type_name,
            field: field.to_string(),
            got: items.len(),
            max: dst.len(),
        });
    }
    for (d, x) in dst.iter_mut().zip(items) {
        *d = float(x).ok_or_else(|| wrong(type_name, field, "an array of numbers"))?;
    }
    Ok(())
}

/// Fill a row-major block of row stride `stride` from its JSON rows.
pub fn decode_rows(
    v: &Value,
    type_name: &'static str,
    field: &str,
    stride: usize,
    dst: &mut [f64],
) -> Result<(), CodecError> {
    let rows = v
        .as_array()
        .ok_or_else(|| wrong(type_name, field, "an array of rows"))?;
    let max_rows = dst.len() / stride;
    if rows.len() > max_rows {
        return Err(CodecError::TooLong {
            type_name,
            field: field.to_string(),
            got: rows.len(),
            max: max_rows,
        });
    }
    for (row, dst) in rows.iter().zip(dst.chunks_mut(stride)) {
        decode_floats(row, type_name, field, dst)?;
    }
    Ok(())
}

/// Schema of an array of at most `max_items` numbers.
pub fn floats_schema(description: &str, max_items: usize) -> Value {
    json!({"type": "array", "items": {"type": "number"}, "maxItems": max_items,
           "description": description})
}

/// Schema of `rows` rows of at most `stride` numbers.
pub fn rows_schema(description: &str, rows: usize, stride: usize) -> Value {
    json!({"type": "array", "minItems": rows, "maxItems": rows,
           "items": {"type": "array", "items": {"type": "number"}, "maxItems": stride},
           "description": description})
}

/// The schema of a whole message: its object schema with the draft and the title.
fn message_schema(type_name: &str, mut object: Value) -> Value {
    if let Some(o) = object.as_object_mut() {
        o.insert(
            "$schema".into(),
            "https://json-schema.org/draft/2020-12/schema".into(),
        );
        o.insert("title".into(), type_name.into());
    }
    object
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::{Percentiles, MAX_BASE_PARAMS};

    fn header(seq: u64) -> Header {
        Header {
            seq,
            stamp_ns: 1_000_000 * seq + 17,
            sim_time_s: 1e-3 * (seq - 1) as f64,
            sent_ns: 123_456_789_012 + seq,
        }
    }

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

    fn round_trip<T: BusMessage + PartialEq>(m: &T) -> Value {
        let mut buf = Vec::new();
        m.encode_json(&mut buf);
        let back = T::decode_json(&buf).unwrap();
        assert_eq!(&back, m, "{}", T::TYPE_NAME);
        serde_json::from_slice(&buf).unwrap()
    }

    /// Minimal JSON Schema check (the subset the schemas use): types, required, no extra keys,
    /// array lengths.
    fn check(schema: &Value, v: &Value, path: &str) {
        let ty = schema["type"].as_str().unwrap();
        match ty {
            "object" => {
                let o = v
                    .as_object()
                    .unwrap_or_else(|| panic!("{path} not an object"));
                let props = schema["properties"].as_object().unwrap();
                for r in schema["required"].as_array().unwrap() {
                    assert!(o.contains_key(r.as_str().unwrap()), "{path}: missing {r}");
                }
                for (k, x) in o {
                    let s = props
                        .get(k)
                        .unwrap_or_else(|| panic!("{path}: `{k}` not in the schema"));
                    check(s, x, &format!("{path}.{k}"));
                }
            }
            "array" => {
                let a = v
                    .as_array()
                    .unwrap_or_else(|| panic!("{path} not an array"));
                if let Some(m) = schema["maxItems"].as_u64() {
                    assert!(a.len() as u64 <= m, "{path}: too long");
                }
                if let Some(m) = schema["minItems"].as_u64() {
                    assert!(a.len() as u64 >= m, "{path}: too short");
                }
                for (i, x) in a.iter().enumerate() {
                    check(&schema["items"], x, &format!("{path}[{i}]"));
                }
            }
            "number" => assert!(v.is_f64() || v.is_i64() || v.is_u64(), "{path}: {v}"),
            "integer" => assert!(v.is_u64(), "{path}: {v}"),
            "string" => assert!(v.is_string(), "{path}: {v}"),
            other => panic!("{path}: unexpected schema type {other}"),
        }
    }

    #[test]
    fn every_message_round_trips_bit_exactly_and_matches_its_schema() {
        let (js, fs, mc, sig, pe, d) = samples();
        check(&JointState::json_schema(), &round_trip(&js), "JointState");
        check(&ForceSensor::json_schema(), &round_trip(&fs), "ForceSensor");
        check(
            &MotorCommand::json_schema(),
            &round_trip(&mc),
            "MotorCommand",
        );
        let v = round_trip(&sig);
        check(&AdaptationSignals::json_schema(), &v, "AdaptationSignals");
        assert_eq!(v["neg_h11inv_w2"][1][4], json!(-5.2));
        assert_eq!(v["w4"].as_array().map(Vec::len), Some(5));
        check(
            &ParameterEstimate::json_schema(),
            &round_trip(&pe),
            "ParameterEstimate",
        );
        let v = round_trip(&d);
        check(&NodeDiagnostics::json_schema(), &v, "NodeDiagnostics");
        assert_eq!(v["role_name"], "controller");
        assert_eq!(v["state_name"], "running");
    }

    #[test]
    fn arrays_hold_only_the_valid_entries() {
        let (js, ..) = samples();
        let mut buf = Vec::new();
        js.encode_json(&mut buf);
        let v: Value = serde_json::from_slice(&buf).unwrap();
        assert_eq!(v["q"].as_array().map(Vec::len), Some(3));
        assert_eq!(v["header"]["seq"], 3);
    }

    #[test]
    fn non_finite_floats_read_back_as_nan() {
        let (mut js, ..) = samples();
        js.q[1] = f64::INFINITY;
        let mut buf = Vec::new();
        js.encode_json(&mut buf);
        let back = JointState::decode_json(&buf).unwrap();
        assert!(back.q[1].is_nan());
        assert_eq!(back.q[0], js.q[0]);
    }

    #[test]
    fn malformed_or_oversized_json_is_refused_with_the_type_and_field() {
        let e = JointState::decode_json(b"{\"header\":1}").unwrap_err();
        assert!(e.to_string().starts_with("hfpc.JointState.v1"), "{e}");
        let mut js = JointState::zeroed();
        js.header.seq = 1;
        let mut buf = Vec::new();
        js.encode_json(&mut buf);
        let mut v: Value = serde_json::from_slice(&buf).unwrap();
        v["q"] = json!(vec![0.0; 9]);
        let e = JointState::decode_json(v.to_string().as_bytes()).unwrap_err();
        assert!(e.to_string().contains("`q` has 9 entries"), "{e}");
    }

    #[test]
    fn type_names_are_the_iceoryx2_type_names() {
        use iceoryx2::prelude::ZeroCopySend as Z;
        // SAFETY: `type_name` only returns the literal of the derive attribute.
        unsafe {
            assert_eq!(<JointState as Z>::type_name(), JointState::TYPE_NAME);
            assert_eq!(<ForceSensor as Z>::type_name(), ForceSensor::TYPE_NAME);
            assert_eq!(<MotorCommand as Z>::type_name(), MotorCommand::TYPE_NAME);
            assert_eq!(
                <AdaptationSignals as Z>::type_name(),
                AdaptationSignals::TYPE_NAME
            );
            assert_eq!(
                <ParameterEstimate as Z>::type_name(),
                ParameterEstimate::TYPE_NAME
            );
            assert_eq!(
                <NodeDiagnostics as Z>::type_name(),
                NodeDiagnostics::TYPE_NAME
            );
        }
        for k in MessageKind::ALL {
            assert_eq!(MessageKind::from_type_name(k.type_name()), Some(k));
            assert_eq!(k.json_schema()["title"], k.type_name());
        }
    }
}
