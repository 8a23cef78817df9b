"""hfpc bus messages for Python (ctypes mirror of src/bus/messages.rs; see docs/bus.md).

Each structure has the same layout as the Rust `#[repr(C)]` struct and a `type_name()`
static method returning the same versioned iceoryx2 type name, so iceoryx2's Python bindings
(`pip install iceoryx2==0.10.0`) connect to the Rust services.
"""

import ctypes

MAX_JOINTS = 8
MAX_BASE_PARAMS = 64


class Header(ctypes.Structure):
    """Sequence number and timestamps (ns) of every message."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
        ("sim_time_s", ctypes.c_double),
        ("sent_ns", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "hfpc.Header.v1"


class JointState(ctypes.Structure):
    """Plant -> controller joint state: q (rad or m), qd (rad/s or m/s), currents (A)."""

    _fields_ = [
        ("header", Header),
        ("n_joints", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("q", ctypes.c_double * MAX_JOINTS),
        ("qd", ctypes.c_double * MAX_JOINTS),
        ("current_a", ctypes.c_double * MAX_JOINTS),
    ]

    @staticmethod
    def type_name() -> str:
        return "hfpc.JointState.v1"


class ForceSensor(ctypes.Structure):
    """Plant -> controller normal force (N), penetration (m), contact flag."""

    _fields_ = [
        ("header", Header),
        ("normal_force_n", ctypes.c_double),
        ("penetration_m", ctypes.c_double),
        ("in_contact", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "hfpc.ForceSensor.v1"


class MotorCommand(ctypes.Structure):
    """Controller -> plant armature voltages (V)."""

    _fields_ = [
        ("header", Header),
        ("answers_seq", ctypes.c_uint64),
        ("n_joints", ctypes.c_uint32),
        ("enable", ctypes.c_uint32),
        ("voltage_v", ctypes.c_double * MAX_JOINTS),
    ]

    @staticmethod
    def type_name() -> str:
        return "hfpc.MotorCommand.v1"


class ParameterEstimate(ctypes.Structure):
    """Estimator -> controller base-parameter estimate."""

    _fields_ = [
        ("header", Header),
        ("answers_seq", ctypes.c_uint64),
        ("n_params", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("pi_hat", ctypes.c_double * MAX_BASE_PARAMS),
    ]

    @staticmethod
    def type_name() -> str:
        return "hfpc.ParameterEstimate.v1"


class Percentiles(ctypes.Structure):
    """Latency percentiles (ns)."""

    _fields_ = [
        ("p50_ns", ctypes.c_uint64),
        ("p99_ns", ctypes.c_uint64),
        ("p999_ns", ctypes.c_uint64),
        ("max_ns", ctypes.c_uint64),
        ("count", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "hfpc.Percentiles.v1"


class NodeDiagnostics(ctypes.Structure):
    """Per-service diagnostics (10 Hz)."""

    _fields_ = [
        ("header", Header),
        ("role", ctypes.c_uint32),
        ("state", ctypes.c_uint32),
        ("fault_bits", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("pid", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("cycles", ctypes.c_uint64),
        ("period_ns", ctypes.c_uint64),
        ("wakeup_latency_ns", Percentiles),
        ("exec_time_ns", Percentiles),
        ("sample_to_command_ns", Percentiles),
        ("deadline_misses", ctypes.c_uint64),
        ("consecutive_misses", ctypes.c_uint64),
        ("max_consecutive_misses", ctypes.c_uint64),
        ("stale_inputs", ctypes.c_uint64),
        ("refused_inputs", ctypes.c_uint64),
        ("overruns", ctypes.c_uint64),
        ("last_refusal", ctypes.c_uint32),
        ("reserved2", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "hfpc.NodeDiagnostics.v1"


def latest_value(builder):
    """Apply the bus's "latest value" QoS (docs/bus.md) to a publish-subscribe builder."""
    return (
        builder.subscriber_max_buffer_size(1)
        .history_size(1)
        .enable_safe_overflow(True)
        .max_publishers(1)
        .max_subscribers(16)
        .max_nodes(32)
    )
