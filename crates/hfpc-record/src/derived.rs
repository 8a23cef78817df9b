//! Channels derived from the bus messages while recording: a [`Derived`] source (e.g. the
//! Foxglove scene of `hfpc-view`: link frames from the measured q, the task geometry) sees
//! every recorded message on the writer thread, in write order, and returns messages of its
//! own channels, written into the same file next to the bus channels.

use hfpc_bus::{
    AdaptationSignals, ForceSensor, Header, JointState, MotorCommand, NodeDiagnostics,
    ParameterEstimate,
};

/// A recorded bus message, borrowed.
#[derive(Debug, Clone, Copy)]
pub enum BusRef<'a> {
    /// A joint state.
    JointState(&'a JointState),
    /// A force sample.
    ForceSensor(&'a ForceSensor),
    /// A motor command.
    MotorCommand(&'a MotorCommand),
    /// Adaptation signals.
    AdaptationSignals(&'a AdaptationSignals),
    /// A parameter estimate.
    ParameterEstimate(&'a ParameterEstimate),
    /// Diagnostics of a service.
    NodeDiagnostics(&'a NodeDiagnostics),
}

impl BusRef<'_> {
    /// The message header.
    pub fn header(&self) -> &Header {
        match self {
            BusRef::JointState(m) => &m.header,
            BusRef::ForceSensor(m) => &m.header,
            BusRef::MotorCommand(m) => &m.header,
            BusRef::AdaptationSignals(m) => &m.header,
            BusRef::ParameterEstimate(m) => &m.header,
            BusRef::NodeDiagnostics(m) => &m.header,
        }
    }
}

/// One derived channel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DerivedChannel {
    /// MCAP topic.
    pub topic: String,
    /// Schema name (e.g. `foxglove.FrameTransforms`).
    pub schema_name: String,
    /// Schema encoding (e.g. `jsonschema`).
    pub schema_encoding: String,
    /// Schema text.
    pub schema: Vec<u8>,
    /// Message encoding (e.g. `json`).
    pub message_encoding: String,
}

/// One derived message: index into [`Derived::channels`], its log and publish times, data.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DerivedMessage {
    /// Index of the channel in [`Derived::channels`].
    pub channel: usize,
    /// MCAP log time (ns).
    pub log_time_ns: u64,
    /// MCAP publish time (ns).
    pub publish_time_ns: u64,
    /// Encoded message.
    pub data: Vec<u8>,
}

/// A source of derived channels (runs on the recorder's writer thread, never on the bus
/// receiver, so it cannot delay the draining).
pub trait Derived: Send {
    /// The channels, registered when the file is created.
    fn channels(&self) -> Vec<DerivedChannel>;
    /// Called for every written bus message with its MCAP log time; appends to `out`.
    fn on_message(&mut self, msg: BusRef<'_>, log_time_ns: u64, out: &mut Vec<DerivedMessage>);
}
