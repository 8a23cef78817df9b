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
        ("faults_latched", ctypes.c_uint64),
        ("last_fault_ns", ctypes.c_uint64),
        ("last_fault", ctypes.c_uint32),
        ("enables", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "hfpc.NodeDiagnostics.v2"


def latest_value(builder):
    """Apply the bus's "latest value" QoS (docs/bus.md) to a publish-subscribe builder.

    The service allows subscriber queues up to 1024 (RECORDER_BUFFER_DEPTH, for recorders);
    a live subscriber asks for 1 with `subscriber_builder().buffer_size(1)`."""
    return (
        builder.subscriber_max_buffer_size(1024)
        .history_size(1)
        .enable_safe_overflow(True)
        .max_publishers(1)
        .max_subscribers(16)
        .max_nodes(32)
    )


# --- Contract constants and helpers (docs/bus.md; src/bus/messages.rs, services.rs) ---------

#: Roles ([`NodeDiagnostics.role`]).
ROLE_PLANT, ROLE_CONTROLLER, ROLE_ESTIMATOR = 1, 2, 3
#: Service states ([`NodeDiagnostics.state`]).
STATE_STARTING, STATE_READY, STATE_RUNNING, STATE_FINISHED, STATE_FAULT, STATE_STOPPING = range(6)
#: Fault bits ([`NodeDiagnostics.fault_bits`]).
FAULT_WATCHDOG, FAULT_COMPUTATION, FAULT_REFUSED_INPUT = 1, 2, 4
FAULT_ESTOP, FAULT_OVERCURRENT, FAULT_JOINT_LIMIT, FAULT_STALE_INPUT = 8, 16, 32, 64
FAULT_BAD_INPUT, FAULT_CONTACT_LOSS, FAULT_TRACKING_ERROR, FAULT_DRIVE = 128, 256, 512, 1024
#: Flags ([`NodeDiagnostics.flags`]).
FLAG_ADAPTATION_FROZEN, FLAG_SCHED_FIFO, FLAG_MLOCKALL, FLAG_AFFINITY, FLAG_LOCKSTEP = 1, 2, 4, 8, 16
FLAG_PLANT_ABSENT, FLAG_OUTPUT_STOPPED = 32, 64
#: Event ids on `<root>/safety` (event service; max 16 notifiers): e-stop, re-enable.
SAFETY_EVENT_ESTOP, SAFETY_EVENT_ENABLE = 1, 2
#: Refusal codes ([`NodeDiagnostics.last_refusal`]).
REFUSAL_NON_FINITE, REFUSAL_JOINT_COUNT, REFUSAL_PARAM_COUNT = 1, 2, 3
REFUSAL_OUT_OF_RANGE, REFUSAL_BAD_FLAG, REFUSAL_NO_SEQUENCE = 4, 5, 6
#: QoS limits every party opens the services with.
MAX_SUBSCRIBERS, MAX_NODES, MAX_NOTIFIERS = 16, 32, 4


class ServiceNames:
    """Service names under `runtime.service_root` (e.g. `hfpc/paper4dof`)."""

    def __init__(self, root: str):
        self.root = root.strip("/")

    def joint_state(self) -> str:
        return f"{self.root}/joint_state"

    def force_sensor(self) -> str:
        return f"{self.root}/force_sensor"

    def motor_command(self) -> str:
        return f"{self.root}/motor_command"

    def adaptation_signals(self) -> str:
        return f"{self.root}/adaptation_signals"

    def parameter_estimate(self) -> str:
        return f"{self.root}/parameter_estimate"

    def diagnostics(self, role: str) -> str:
        return f"{self.root}/diagnostics/{role}"

    def safety(self) -> str:
        return f"{self.root}/safety"

    def applied_voltage(self) -> str:
        return f"{self.root}/applied_voltage"


def event(builder):
    """Apply the bus's event-service settings (docs/bus.md) to an event builder."""
    return builder.max_notifiers(MAX_NOTIFIERS).max_listeners(MAX_SUBSCRIBERS).max_nodes(MAX_NODES)


def safety_event(builder):
    """The settings of the `<root>/safety` event service (any process may notify)."""
    return builder.max_notifiers(16).max_listeners(MAX_SUBSCRIBERS).max_nodes(MAX_NODES)


def validate_motor_command(cmd: "MotorCommand", n_joints: int, max_abs_voltage_v: float) -> int:
    """0 when the command is acceptable, else the refusal code (src/bus/validate.rs): seq 0,
    a joint count other than the model's, an enable flag other than 0/1, a non-finite voltage
    or one beyond ±max_abs_voltage_v (10 × the supply)."""
    import math

    if cmd.header.seq == 0:
        return REFUSAL_NO_SEQUENCE
    if cmd.n_joints != n_joints or cmd.n_joints > MAX_JOINTS:
        return REFUSAL_JOINT_COUNT
    if cmd.enable > 1:
        return REFUSAL_BAD_FLAG
    for k in range(n_joints):
        v = cmd.voltage_v[k]
        if not math.isfinite(v):
            return REFUSAL_NON_FINITE
        if abs(v) > max_abs_voltage_v:
            return REFUSAL_OUT_OF_RANGE
    return 0
