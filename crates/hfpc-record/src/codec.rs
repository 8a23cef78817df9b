//! JSON encoding and JSON Schema of every bus message (issue 7).
//!
//! MCAP channels use the `json` message encoding with a `jsonschema` schema per message type,
//! which Foxglove and PlotJuggler open without any plug-in. One JSON object per message:
//! the header as `header {seq, stamp_ns, sim_time_s, sent_ns}`, then the message's fields
//! with the names of `src/bus/messages.rs` (units in the names and in the schema's
//! descriptions). Arrays hold only their valid entries (the count, `n_joints` / `n_params`;
//! entries past it are 0 on the bus). The 2×p blocks of the adaptation signals are written as
//! two rows. Floats use the shortest representation that reads back bit-identical; a
//! non-finite float (which the bus refuses anyway) is written as `null` and read back as NaN.
//!
//! [`BusMessage::decode_json`] is the exact inverse of [`BusMessage::encode_json`], so a
//! recording can be replayed (`hfpc replay`) and turned back into a telemetry table.

use hfpc_bus::{
    AdaptationSignals, ForceSensor, Header, JointState, MotorCommand, NodeDiagnostics,
    ParameterEstimate, Percentiles, Role, ServiceState, MAX_BASE_PARAMS, MAX_JOINTS,
};
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::{json, Value};

/// A JSON message could not be decoded into its bus type.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    /// Not the JSON of this message type.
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
        field: &'static str,
        /// Entries in the JSON.
        got: usize,
        /// Capacity.
        max: usize,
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
pub trait BusMessage: core::fmt::Debug + Copy + ZeroCopySend + 'static {
    /// The kind.
    const KIND: MessageKind;
    /// The versioned type name (equal to the iceoryx2 `#[type_name]`, checked by a test).
    const TYPE_NAME: &'static str;
    /// The message's header.
    fn header(&self) -> &Header;
    /// Append the JSON object of this message to `out`.
    fn encode_json(&self, out: &mut Vec<u8>);
    /// Decode a JSON object written by [`BusMessage::encode_json`].
    fn decode_json(data: &[u8]) -> Result<Self, CodecError>;
    /// The JSON Schema (draft 2020-12) of the JSON object.
    fn json_schema() -> Value;
}

// ---------------------------------------------------------------------------------------------
// Schema building blocks.

fn uint(description: &str) -> Value {
    json!({"type": "integer", "minimum": 0, "description": description})
}

fn number(description: &str) -> Value {
    json!({"type": "number", "description": description})
}

fn numbers(description: &str, max_items: usize) -> Value {
    json!({"type": "array", "items": {"type": "number"}, "maxItems": max_items,
           "description": description})
}

fn rows2(description: &str) -> Value {
    json!({"type": "array", "minItems": 2, "maxItems": 2,
           "items": {"type": "array", "items": {"type": "number"}, "maxItems": MAX_BASE_PARAMS},
           "description": description})
}

fn header_schema() -> Value {
    json!({
        "type": "object",
        "description": "hfpc.Header.v1: sequence number and times of the message",
        "properties": {
            "seq": uint("per-publisher sequence number, 1 for the first message"),
            "stamp_ns": uint("instant the data refers to (ns): CLOCK_MONOTONIC in real time, simulated in lockstep"),
            "sim_time_s": number("experiment time of the data (s since the start of the run)"),
            "sent_ns": uint("CLOCK_MONOTONIC at publication (ns)"),
        },
        "required": ["seq", "stamp_ns", "sim_time_s", "sent_ns"],
        "additionalProperties": false,
    })
}

fn object(title: &str, description: &str, props: Vec<(&str, Value)>) -> Value {
    let mut properties = serde_json::Map::new();
    properties.insert("header".into(), header_schema());
    let mut required = vec![Value::from("header")];
    for (name, schema) in props {
        required.push(Value::from(name));
        properties.insert(name.into(), schema);
    }
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": required,
        "additionalProperties": false,
    })
}

// ---------------------------------------------------------------------------------------------
// Helpers of the JSON mirror types.

/// A float that reads `null` as NaN (serde_json writes non-finite floats as `null`).
fn f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

fn vec_f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    Ok(Vec::<Option<f64>>::deserialize(d)?
        .into_iter()
        .map(|v| v.unwrap_or(f64::NAN))
        .collect())
}

fn rows_f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Vec<f64>>, D::Error> {
    Ok(Vec::<Vec<Option<f64>>>::deserialize(d)?
        .into_iter()
        .map(|r| r.into_iter().map(|v| v.unwrap_or(f64::NAN)).collect())
        .collect())
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct HeaderJson {
    seq: u64,
    stamp_ns: u64,
    #[serde(deserialize_with = "f64_or_nan")]
    sim_time_s: f64,
    sent_ns: u64,
}

impl From<&Header> for HeaderJson {
    fn from(h: &Header) -> Self {
        HeaderJson {
            seq: h.seq,
            stamp_ns: h.stamp_ns,
            sim_time_s: h.sim_time_s,
            sent_ns: h.sent_ns,
        }
    }
}

impl From<&HeaderJson> for Header {
    fn from(h: &HeaderJson) -> Self {
        Header {
            seq: h.seq,
            stamp_ns: h.stamp_ns,
            sim_time_s: h.sim_time_s,
            sent_ns: h.sent_ns,
        }
    }
}

fn count(n: u32, max: usize) -> usize {
    (n as usize).min(max)
}

fn fill<const N: usize>(
    type_name: &'static str,
    field: &'static str,
    src: &[f64],
    dst: &mut [f64; N],
) -> Result<(), CodecError> {
    if src.len() > N {
        return Err(CodecError::TooLong {
            type_name,
            field,
            got: src.len(),
            max: N,
        });
    }
    dst[..src.len()].copy_from_slice(src);
    Ok(())
}

fn to_json_bytes<T: Serialize>(v: &T, out: &mut Vec<u8>) {
    // Serialising plain structs of numbers and strings into a Vec cannot fail.
    let _ = serde_json::to_writer(out, v);
}

fn parse<'a, T: Deserialize<'a>>(type_name: &'static str, data: &'a [u8]) -> Result<T, CodecError> {
    serde_json::from_slice(data).map_err(|source| CodecError::Json { type_name, source })
}

// ---------------------------------------------------------------------------------------------
// JointState.

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct JointStateJson {
    header: HeaderJson,
    n_joints: u32,
    #[serde(deserialize_with = "vec_f64_or_nan")]
    q: Vec<f64>,
    #[serde(deserialize_with = "vec_f64_or_nan")]
    qd: Vec<f64>,
    #[serde(deserialize_with = "vec_f64_or_nan")]
    current_a: Vec<f64>,
}

impl BusMessage for JointState {
    const KIND: MessageKind = MessageKind::JointState;
    const TYPE_NAME: &'static str = "hfpc.JointState.v1";
    fn header(&self) -> &Header {
        &self.header
    }
    fn encode_json(&self, out: &mut Vec<u8>) {
        let n = count(self.n_joints, MAX_JOINTS);
        to_json_bytes(
            &JointStateJson {
                header: (&self.header).into(),
                n_joints: self.n_joints,
                q: self.q[..n].to_vec(),
                qd: self.qd[..n].to_vec(),
                current_a: self.current_a[..n].to_vec(),
            },
            out,
        );
    }
    fn decode_json(data: &[u8]) -> Result<Self, CodecError> {
        let j: JointStateJson = parse(Self::TYPE_NAME, data)?;
        let mut m = JointState::zeroed();
        m.header = (&j.header).into();
        m.n_joints = j.n_joints;
        fill(Self::TYPE_NAME, "q", &j.q, &mut m.q)?;
        fill(Self::TYPE_NAME, "qd", &j.qd, &mut m.qd)?;
        fill(Self::TYPE_NAME, "current_a", &j.current_a, &mut m.current_a)?;
        Ok(m)
    }
    fn json_schema() -> Value {
        object(
            Self::TYPE_NAME,
            "joint state sample, plant -> controller, once per control period",
            vec![
                ("n_joints", uint("number of valid joints")),
                (
                    "q",
                    numbers(
                        "joint positions q (rad, or m for prismatic joints)",
                        MAX_JOINTS,
                    ),
                ),
                (
                    "qd",
                    numbers("joint velocities (rad/s, or m/s)", MAX_JOINTS),
                ),
                (
                    "current_a",
                    numbers("motor armature currents i (A)", MAX_JOINTS),
                ),
            ],
        )
    }
}

// ---------------------------------------------------------------------------------------------
// ForceSensor.

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ForceSensorJson {
    header: HeaderJson,
    #[serde(deserialize_with = "f64_or_nan")]
    normal_force_n: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    penetration_m: f64,
    in_contact: u32,
}

impl BusMessage for ForceSensor {
    const KIND: MessageKind = MessageKind::ForceSensor;
    const TYPE_NAME: &'static str = "hfpc.ForceSensor.v1";
    fn header(&self) -> &Header {
        &self.header
    }
    fn encode_json(&self, out: &mut Vec<u8>) {
        to_json_bytes(
            &ForceSensorJson {
                header: (&self.header).into(),
                normal_force_n: self.normal_force_n,
                penetration_m: self.penetration_m,
                in_contact: self.in_contact,
            },
            out,
        );
    }
    fn decode_json(data: &[u8]) -> Result<Self, CodecError> {
        let j: ForceSensorJson = parse(Self::TYPE_NAME, data)?;
        let mut m = ForceSensor::zeroed();
        m.header = (&j.header).into();
        m.normal_force_n = j.normal_force_n;
        m.penetration_m = j.penetration_m;
        m.in_contact = j.in_contact;
        Ok(m)
    }
    fn json_schema() -> Value {
        object(
            Self::TYPE_NAME,
            "force sensor sample, plant -> controller, with the joint state of the same seq",
            vec![
                (
                    "normal_force_n",
                    number("measured normal contact force lambda (N, > 0 pressing)"),
                ),
                (
                    "penetration_m",
                    number("penetration of the tool into the surface (m, > 0 inside)"),
                ),
                ("in_contact", uint("1 in contact, 0 otherwise")),
            ],
        )
    }
}

// ---------------------------------------------------------------------------------------------
// MotorCommand.

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct MotorCommandJson {
    header: HeaderJson,
    answers_seq: u64,
    n_joints: u32,
    enable: u32,
    #[serde(deserialize_with = "vec_f64_or_nan")]
    voltage_v: Vec<f64>,
}

impl BusMessage for MotorCommand {
    const KIND: MessageKind = MessageKind::MotorCommand;
    const TYPE_NAME: &'static str = "hfpc.MotorCommand.v1";
    fn header(&self) -> &Header {
        &self.header
    }
    fn encode_json(&self, out: &mut Vec<u8>) {
        let n = count(self.n_joints, MAX_JOINTS);
        to_json_bytes(
            &MotorCommandJson {
                header: (&self.header).into(),
                answers_seq: self.answers_seq,
                n_joints: self.n_joints,
                enable: self.enable,
                voltage_v: self.voltage_v[..n].to_vec(),
            },
            out,
        );
    }
    fn decode_json(data: &[u8]) -> Result<Self, CodecError> {
        let j: MotorCommandJson = parse(Self::TYPE_NAME, data)?;
        let mut m = MotorCommand::zeroed();
        m.header = (&j.header).into();
        m.answers_seq = j.answers_seq;
        m.n_joints = j.n_joints;
        m.enable = j.enable;
        fill(Self::TYPE_NAME, "voltage_v", &j.voltage_v, &mut m.voltage_v)?;
        Ok(m)
    }
    fn json_schema() -> Value {
        object(
            Self::TYPE_NAME,
            "motor voltage command, controller -> plant, one per sample",
            vec![
                (
                    "answers_seq",
                    uint("seq of the joint state this command answers"),
                ),
                ("n_joints", uint("number of valid joints")),
                ("enable", uint("1 drive enabled, 0 zero volts")),
                (
                    "voltage_v",
                    numbers(
                        "demanded armature voltages u (V, before saturation)",
                        MAX_JOINTS,
                    ),
                ),
            ],
        )
    }
}

// ---------------------------------------------------------------------------------------------
// AdaptationSignals.

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct AdaptationSignalsJson {
    header: HeaderJson,
    answers_seq: u64,
    n_params: u32,
    #[serde(deserialize_with = "vec_f64_or_nan")]
    xi: Vec<f64>,
    #[serde(deserialize_with = "rows_f64_or_nan")]
    neg_h11inv_w2: Vec<Vec<f64>>,
    #[serde(deserialize_with = "rows_f64_or_nan")]
    neg_h11inv_w3: Vec<Vec<f64>>,
    #[serde(deserialize_with = "vec_f64_or_nan")]
    w4: Vec<f64>,
    #[serde(deserialize_with = "f64_or_nan")]
    force_error_n: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    period_s: f64,
}

fn split_rows(block: &[f64; 2 * MAX_BASE_PARAMS], p: usize) -> Vec<Vec<f64>> {
    vec![
        block[..p].to_vec(),
        block[MAX_BASE_PARAMS..MAX_BASE_PARAMS + p].to_vec(),
    ]
}

fn join_rows(
    field: &'static str,
    rows: &[Vec<f64>],
    out: &mut [f64; 2 * MAX_BASE_PARAMS],
) -> Result<(), CodecError> {
    let tn = AdaptationSignals::TYPE_NAME;
    if rows.len() > 2 {
        return Err(CodecError::TooLong {
            type_name: tn,
            field,
            got: rows.len(),
            max: 2,
        });
    }
    for (r, row) in rows.iter().enumerate() {
        if row.len() > MAX_BASE_PARAMS {
            return Err(CodecError::TooLong {
                type_name: tn,
                field,
                got: row.len(),
                max: MAX_BASE_PARAMS,
            });
        }
        out[r * MAX_BASE_PARAMS..r * MAX_BASE_PARAMS + row.len()].copy_from_slice(row);
    }
    Ok(())
}

impl BusMessage for AdaptationSignals {
    const KIND: MessageKind = MessageKind::AdaptationSignals;
    const TYPE_NAME: &'static str = "hfpc.AdaptationSignals.v1";
    fn header(&self) -> &Header {
        &self.header
    }
    fn encode_json(&self, out: &mut Vec<u8>) {
        let p = count(self.n_params, MAX_BASE_PARAMS);
        to_json_bytes(
            &AdaptationSignalsJson {
                header: (&self.header).into(),
                answers_seq: self.answers_seq,
                n_params: self.n_params,
                xi: self.xi.to_vec(),
                neg_h11inv_w2: split_rows(&self.neg_h11inv_w2, p),
                neg_h11inv_w3: split_rows(&self.neg_h11inv_w3, p),
                w4: self.w4[..p].to_vec(),
                force_error_n: self.force_error_n,
                period_s: self.period_s,
            },
            out,
        );
    }
    fn decode_json(data: &[u8]) -> Result<Self, CodecError> {
        let j: AdaptationSignalsJson = parse(Self::TYPE_NAME, data)?;
        let mut m = AdaptationSignals::zeroed();
        m.header = (&j.header).into();
        m.answers_seq = j.answers_seq;
        m.n_params = j.n_params;
        fill(Self::TYPE_NAME, "xi", &j.xi, &mut m.xi)?;
        join_rows("neg_h11inv_w2", &j.neg_h11inv_w2, &mut m.neg_h11inv_w2)?;
        join_rows("neg_h11inv_w3", &j.neg_h11inv_w3, &mut m.neg_h11inv_w3)?;
        fill(Self::TYPE_NAME, "w4", &j.w4, &mut m.w4)?;
        m.force_error_n = j.force_error_n;
        m.period_s = j.period_s;
        Ok(m)
    }
    fn json_schema() -> Value {
        object(
            Self::TYPE_NAME,
            "adaptation signals, controller -> estimator, one per control cycle (spec 7.5)",
            vec![
                (
                    "answers_seq",
                    uint("seq of the joint state of this control cycle"),
                ),
                ("n_params", uint("number of valid base parameters p")),
                (
                    "xi",
                    numbers("xi = (xi1, xi2, xi3) stacked (eqs. 20-23)", 6),
                ),
                ("neg_h11inv_w2", rows2("-H11^-1 W2, 2 rows of p (eq. 37)")),
                ("neg_h11inv_w3", rows2("-H11^-1 W3, 2 rows of p (eq. 37)")),
                (
                    "w4",
                    numbers(
                        "W4, normal row of the compliance-frame regressor, p values (eq. 43)",
                        MAX_BASE_PARAMS,
                    ),
                ),
                ("force_error_n", number("force error lambda - f_d (N)")),
                ("period_s", number("control period T of this cycle (s)")),
            ],
        )
    }
}

// ---------------------------------------------------------------------------------------------
// ParameterEstimate.

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ParameterEstimateJson {
    header: HeaderJson,
    answers_seq: u64,
    n_params: u32,
    flags: u32,
    #[serde(deserialize_with = "vec_f64_or_nan")]
    pi_hat: Vec<f64>,
}

impl BusMessage for ParameterEstimate {
    const KIND: MessageKind = MessageKind::ParameterEstimate;
    const TYPE_NAME: &'static str = "hfpc.ParameterEstimate.v1";
    fn header(&self) -> &Header {
        &self.header
    }
    fn encode_json(&self, out: &mut Vec<u8>) {
        let p = count(self.n_params, MAX_BASE_PARAMS);
        to_json_bytes(
            &ParameterEstimateJson {
                header: (&self.header).into(),
                answers_seq: self.answers_seq,
                n_params: self.n_params,
                flags: self.flags,
                pi_hat: self.pi_hat[..p].to_vec(),
            },
            out,
        );
    }
    fn decode_json(data: &[u8]) -> Result<Self, CodecError> {
        let j: ParameterEstimateJson = parse(Self::TYPE_NAME, data)?;
        let mut m = ParameterEstimate::zeroed();
        m.header = (&j.header).into();
        m.answers_seq = j.answers_seq;
        m.n_params = j.n_params;
        m.flags = j.flags;
        fill(Self::TYPE_NAME, "pi_hat", &j.pi_hat, &mut m.pi_hat)?;
        Ok(m)
    }
    fn json_schema() -> Value {
        object(
            Self::TYPE_NAME,
            "parameter estimate, estimator -> controller (spec 7.5)",
            vec![
                (
                    "answers_seq",
                    uint("seq of the sample whose signals produced it; 0 = prior"),
                ),
                ("n_params", uint("number of valid base parameters p")),
                ("flags", uint("1 valid, 2 frozen")),
                (
                    "pi_hat",
                    numbers(
                        "estimated base parameters (SI units of each)",
                        MAX_BASE_PARAMS,
                    ),
                ),
            ],
        )
    }
}

// ---------------------------------------------------------------------------------------------
// NodeDiagnostics.

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PercentilesJson {
    p50_ns: u64,
    p99_ns: u64,
    p999_ns: u64,
    max_ns: u64,
    count: u64,
}

impl From<&Percentiles> for PercentilesJson {
    fn from(p: &Percentiles) -> Self {
        PercentilesJson {
            p50_ns: p.p50_ns,
            p99_ns: p.p99_ns,
            p999_ns: p.p999_ns,
            max_ns: p.max_ns,
            count: p.count,
        }
    }
}

impl From<&PercentilesJson> for Percentiles {
    fn from(p: &PercentilesJson) -> Self {
        Percentiles {
            p50_ns: p.p50_ns,
            p99_ns: p.p99_ns,
            p999_ns: p.p999_ns,
            max_ns: p.max_ns,
            count: p.count,
        }
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct NodeDiagnosticsJson {
    header: HeaderJson,
    role: u32,
    /// Informative (derived from `role`), ignored when decoding.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    role_name: String,
    state: u32,
    /// Informative (derived from `state`), ignored when decoding.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    state_name: String,
    fault_bits: u32,
    flags: u32,
    pid: u32,
    cycles: u64,
    period_ns: u64,
    wakeup_latency_ns: PercentilesJson,
    exec_time_ns: PercentilesJson,
    sample_to_command_ns: PercentilesJson,
    deadline_misses: u64,
    consecutive_misses: u64,
    max_consecutive_misses: u64,
    stale_inputs: u64,
    refused_inputs: u64,
    overruns: u64,
    last_refusal: u32,
    faults_latched: u64,
    last_fault_ns: u64,
    last_fault: u32,
    enables: u32,
}

impl BusMessage for NodeDiagnostics {
    const KIND: MessageKind = MessageKind::NodeDiagnostics;
    const TYPE_NAME: &'static str = "hfpc.NodeDiagnostics.v2";
    fn header(&self) -> &Header {
        &self.header
    }
    fn encode_json(&self, out: &mut Vec<u8>) {
        to_json_bytes(
            &NodeDiagnosticsJson {
                header: (&self.header).into(),
                role: self.role,
                role_name: Role::from_u32(self.role)
                    .map(|r| r.name().to_string())
                    .unwrap_or_default(),
                state: self.state,
                state_name: ServiceState::from_u32(self.state)
                    .map(|s| s.name().to_string())
                    .unwrap_or_default(),
                fault_bits: self.fault_bits,
                flags: self.flags,
                pid: self.pid,
                cycles: self.cycles,
                period_ns: self.period_ns,
                wakeup_latency_ns: (&self.wakeup_latency_ns).into(),
                exec_time_ns: (&self.exec_time_ns).into(),
                sample_to_command_ns: (&self.sample_to_command_ns).into(),
                deadline_misses: self.deadline_misses,
                consecutive_misses: self.consecutive_misses,
                max_consecutive_misses: self.max_consecutive_misses,
                stale_inputs: self.stale_inputs,
                refused_inputs: self.refused_inputs,
                overruns: self.overruns,
                last_refusal: self.last_refusal,
                faults_latched: self.faults_latched,
                last_fault_ns: self.last_fault_ns,
                last_fault: self.last_fault,
                enables: self.enables,
            },
            out,
        );
    }
    fn decode_json(data: &[u8]) -> Result<Self, CodecError> {
        let j: NodeDiagnosticsJson = parse(Self::TYPE_NAME, data)?;
        let mut m = NodeDiagnostics::new(j.role);
        m.header = (&j.header).into();
        m.state = j.state;
        m.fault_bits = j.fault_bits;
        m.flags = j.flags;
        m.pid = j.pid;
        m.cycles = j.cycles;
        m.period_ns = j.period_ns;
        m.wakeup_latency_ns = (&j.wakeup_latency_ns).into();
        m.exec_time_ns = (&j.exec_time_ns).into();
        m.sample_to_command_ns = (&j.sample_to_command_ns).into();
        m.deadline_misses = j.deadline_misses;
        m.consecutive_misses = j.consecutive_misses;
        m.max_consecutive_misses = j.max_consecutive_misses;
        m.stale_inputs = j.stale_inputs;
        m.refused_inputs = j.refused_inputs;
        m.overruns = j.overruns;
        m.last_refusal = j.last_refusal;
        m.faults_latched = j.faults_latched;
        m.last_fault_ns = j.last_fault_ns;
        m.last_fault = j.last_fault;
        m.enables = j.enables;
        Ok(m)
    }
    fn json_schema() -> Value {
        let pct = |d: &str| {
            json!({
                "type": "object",
                "description": d,
                "properties": {
                    "p50_ns": uint("median (ns)"),
                    "p99_ns": uint("99th percentile (ns)"),
                    "p999_ns": uint("99.9th percentile (ns)"),
                    "max_ns": uint("maximum (ns)"),
                    "count": uint("recorded values"),
                },
                "required": ["p50_ns", "p99_ns", "p999_ns", "max_ns", "count"],
                "additionalProperties": false,
            })
        };
        let mut s = object(
            Self::TYPE_NAME,
            "diagnostics of one service (10 Hz and at every state change); counters cumulative",
            vec![
                ("role", uint("1 plant, 2 controller, 3 estimator")),
                (
                    "state",
                    uint("0 starting, 1 ready, 2 running, 3 finished, 4 fault, 5 stopping"),
                ),
                (
                    "fault_bits",
                    uint(
                        "1 watchdog, 2 computation, 4 refused input, 8 e-stop, 16 over-current, \
                         32 joint limit, 64 stale input, 128 bad input, 256 contact loss, \
                         512 tracking error",
                    ),
                ),
                (
                    "flags",
                    uint(
                        "1 adaptation frozen, 2 SCHED_FIFO, 4 mlockall, 8 pinned, 16 lockstep, \
                         32 plant absent, 64 output stopped",
                    ),
                ),
                ("pid", uint("process id")),
                ("cycles", uint("cycles run")),
                (
                    "period_ns",
                    uint("nominal period (ns), 0 for event-driven services"),
                ),
                (
                    "wakeup_latency_ns",
                    pct("wakeup latency = actual - scheduled wakeup"),
                ),
                ("exec_time_ns", pct("execution time of one cycle")),
                ("sample_to_command_ns", pct("sample -> command latency")),
                ("deadline_misses", uint("deadline misses")),
                (
                    "consecutive_misses",
                    uint("current run of consecutive misses"),
                ),
                (
                    "max_consecutive_misses",
                    uint("longest run of consecutive misses"),
                ),
                ("stale_inputs", uint("stale inputs")),
                ("refused_inputs", uint("inputs refused by validation")),
                (
                    "overruns",
                    uint("cycles that woke more than one period late"),
                ),
                ("last_refusal", uint("code of the last refusal, 0 none")),
                ("faults_latched", uint("faults latched since the start")),
                (
                    "last_fault_ns",
                    uint("CLOCK_MONOTONIC (ns) of the last latch, 0 none"),
                ),
                ("last_fault", uint("fault bit of the last latch, 0 none")),
                ("enables", uint("re-enables that cleared latched faults")),
            ],
        );
        // The informative names are optional.
        if let Some(p) = s.get_mut("properties").and_then(Value::as_object_mut) {
            p.insert(
                "role_name".into(),
                json!({"type": "string", "description": "plant, controller or estimator"}),
            );
            p.insert(
                "state_name".into(),
                json!({"type": "string", "description": "state as a word"}),
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
