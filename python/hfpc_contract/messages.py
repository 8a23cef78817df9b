# GENERATED from the declarations of crates/hfpc-msgs; do not edit.
# Regenerate: cargo run -p hfpc-msgs --example gen_python --features json
"""The hfpc bus contract for Python: ctypes mirrors of the Rust `#[repr(C)]` messages
(docs/bus.md).

Each structure has the layout of its Rust struct and a `type_name()` static method returning
the same versioned iceoryx2 type name, so iceoryx2's Python bindings (`pip install
iceoryx2==0.10.0`) connect to the Rust services. The sizes and field offsets are checked
against Rust's at import.
"""

import ctypes

# --- Constants ----------------------------------------------------------------

#: Capacity of the per-joint arrays.
MAX_JOINTS = 8

#: Capacity of the per-base-parameter arrays.
MAX_BASE_PARAMS = 64

#: Flag of `ParameterEstimate::flags`: the estimate is usable.
ESTIMATE_VALID = 1

#: Flag of `ParameterEstimate::flags`: adaptation is frozen (estimate held).
ESTIMATE_FROZEN = 2

#: Fault bit: the plant's command watchdog tripped (voltages zeroed, latched).
FAULT_WATCHDOG = 1

#: Fault bit: the physics / control computation failed (non-finite state, solver error).
FAULT_COMPUTATION = 2

#: Fault bit: an input was refused (invalid) — informational, not a stop.
FAULT_REFUSED_INPUT = 4

#: Fault bit: an e-stop was raised on `<root>/safety` (every service; latched).
FAULT_ESTOP = 8

#: Fault bit: a drive's current exceeded its `current_limit_a` (plant; latched).
FAULT_OVERCURRENT = 16

#: Fault bit: a joint left its limits (plant; latched).
FAULT_JOINT_LIMIT = 32

#: Fault bit: the controller received a stale sample (older than `safety.max_input_age_s`).
FAULT_STALE_INPUT = 64

#: Fault bit: the controller received a sample with a NaN/inf or otherwise invalid value.
FAULT_BAD_INPUT = 128

#: Fault bit: the contact was lost longer than `safety.max_contact_loss_s` (controller).
FAULT_CONTACT_LOSS = 256

#: Fault bit: the tracking error exceeded `safety.max_tracking_error_m` (controller).
FAULT_TRACKING_ERROR = 512

#: Fault bit: a plant driver reported a fault of the drive itself (lost fieldbus, power stage,
#: encoder): the runtime zeroed the voltages and disabled the drives.
FAULT_DRIVE = 1024

#: The fault bits that stop the output (zero volts, `enable = 0`) until `hfpc enable`.
FAULTS_STOPPING = 2041

#: The fault bits that make a run fail (exit code 4): the stopping ones and computation.
FAULTS_FATAL = 2043

#: Status flag: the controller runs with a frozen estimate (estimator absent or stale).
FLAG_ADAPTATION_FROZEN = 1

#: Status flag: SCHED_FIFO is active.
FLAG_SCHED_FIFO = 2

#: Status flag: memory is locked (mlockall).
FLAG_MLOCKALL = 4

#: Status flag: pinned to a CPU.
FLAG_AFFINITY = 8

#: Status flag: lockstep mode (else real-time).
FLAG_LOCKSTEP = 16

#: Status flag (controller): no sample from the plant for `safety.plant_timeout_s`; not commanding
#: until samples return.
FLAG_PLANT_ABSENT = 32

#: Status flag: the output is stopped (zero volts / `enable = 0`) by a latched fault.
FLAG_OUTPUT_STOPPED = 64

#: Status flag: the service holds a PM QoS limit on the CPUs' idle states
#: (`idle_exit_latency_max_s` of its scheduling).
FLAG_IDLE_LIMITED = 128

#: Event id on `<root>/safety`: emergency stop (every service zeroes its output, latched).
SAFETY_EVENT_ESTOP = 1

#: Event id on `<root>/safety`: re-enable (every service clears its latched faults).
SAFETY_EVENT_ENABLE = 2

#: Maximum subscribers per service (controller, estimator, launcher, `hfpc stats`, tools).
MAX_SUBSCRIBERS = 16

#: Maximum nodes per service.
MAX_NODES = 32

#: Queue depth of the adaptation-signal service (the estimator consumes every message).
SIGNALS_QUEUE_DEPTH = 8

#: `subscriber_max_buffer_size` of every service: the deepest subscriber queue a party may ask for.
#: The live parties ask for 1 ("latest value", `create_subscriber`) or `SIGNALS_QUEUE_DEPTH` (the
#: estimator); a recorder (`hfpc record`) asks for this depth so that it loses no message while it
#: writes (iceoryx2 fixes the maximum when the service is created, so every party must agree on
#: it).
RECORDER_BUFFER_DEPTH = 1024

#: Maximum notifiers of the wake-up event of a data service (its publisher and spares).
MAX_NOTIFIERS = 4

#: Maximum notifiers of the `<root>/safety` event (the services, `hfpc estop`, `hfpc enable`,
#: tools).
SAFETY_MAX_NOTIFIERS = 16

# Roles (`NodeDiagnostics.role`).
ROLE_PLANT = 1
ROLE_CONTROLLER = 2
ROLE_ESTIMATOR = 3

# Service states (`NodeDiagnostics.state`).
STATE_STARTING = 0
STATE_READY = 1
STATE_RUNNING = 2
STATE_FINISHED = 3
STATE_FAULT = 4
STATE_STOPPING = 5

# Refusal codes (`NodeDiagnostics.last_refusal`, 0 = none).
REFUSAL_NON_FINITE = 1
REFUSAL_JOINT_COUNT = 2
REFUSAL_PARAM_COUNT = 3
REFUSAL_OUT_OF_RANGE = 4
REFUSAL_BAD_FLAG = 5
REFUSAL_NO_SEQUENCE = 6


# --- Messages -----------------------------------------------------------------


class Header(ctypes.Structure):
    """Common header of every message."""

    _fields_ = [
        # Per-publisher sequence number, 1 for the first message (0 = "no message yet").
        ("seq", ctypes.c_uint64),
        # Instant the data refers to (ns): `CLOCK_MONOTONIC` in real-time mode, simulated time in
        # lockstep mode.
        ("stamp_ns", ctypes.c_uint64),
        # Experiment time of the data (s since the start of the run), in both modes: exactly the
        # plant's simulation clock (the controller evaluates the reference at it).
        ("sim_time_s", ctypes.c_double),
        # `CLOCK_MONOTONIC` when the message was published (ns), in both modes (latency figures).
        ("sent_ns", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "hfpc.Header.v1"


class JointState(ctypes.Structure):
    """Joint state sample, plant → controller, once per control period (spec §6)."""

    _fields_ = [
        # Sequence number and time.
        ("header", Header),
        # Number of valid joints (active joints of the model).
        ("n_joints", ctypes.c_uint32),
        # Reserved, 0.
        ("reserved", ctypes.c_uint32),
        # Joint positions q (rad or m).
        ("q", ctypes.c_double * MAX_JOINTS),
        # Joint velocities q̇ (rad/s or m/s).
        ("qd", ctypes.c_double * MAX_JOINTS),
        # Motor armature currents i (A).
        ("current_a", ctypes.c_double * MAX_JOINTS),
    ]

    @staticmethod
    def type_name() -> str:
        return "hfpc.JointState.v1"


class ForceSensor(ctypes.Structure):
    """Force sensor sample, plant → controller, published with the `JointState` of the same
    sequence number (spec §5).
    """

    _fields_ = [
        # Sequence number (equal to the joint state's) and time.
        ("header", Header),
        # Measured normal contact force λ (N, > 0 pressing on the surface).
        ("normal_force_n", ctypes.c_double),
        # Penetration of the tool into the surface (m, > 0 inside; 0 on the rigid contact).
        ("penetration_m", ctypes.c_double),
        # 1 when in contact, 0 otherwise.
        ("in_contact", ctypes.c_uint32),
        # Reserved, 0.
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "hfpc.ForceSensor.v1"


class MotorCommand(ctypes.Structure):
    """Motor voltage command, controller → plant, one per sample."""

    _fields_ = [
        # Sequence number and time (`stamp_ns`/`sim_time_s` of the sample it answers).
        ("header", Header),
        # Sequence number of the joint state this command answers.
        ("answers_seq", ctypes.c_uint64),
        # Number of valid joints.
        ("n_joints", ctypes.c_uint32),
        # 1 = drive enabled, 0 = the plant applies zero volts.
        ("enable", ctypes.c_uint32),
        # Demanded armature voltages u (V); the plant saturates them at the supply (spec §2).
        ("voltage_v", ctypes.c_double * MAX_JOINTS),
    ]

    @staticmethod
    def type_name() -> str:
        return "hfpc.MotorCommand.v1"


class AdaptationSignals(ctypes.Structure):
    """Adaptation signals, controller → estimator, one per control cycle (spec §7.5).

    Everything the gradient law (eq. 43) and the augmented-error filter (eq. 39) need, so
    the estimator can run in another process.
    """

    _fields_ = [
        # Sequence number and time.
        ("header", Header),
        # Sequence number of the joint state of this control cycle.
        ("answers_seq", ctypes.c_uint64),
        # Number of valid base parameters p.
        ("n_params", ctypes.c_uint32),
        # Reserved, 0.
        ("reserved", ctypes.c_uint32),
        # ξ = (ξ1, ξ2, ξ3) stacked (eqs. 20–23), 6 values.
        ("xi", ctypes.c_double * 6),
        # −H11⁻¹W2, 2×p, row-major with row stride `MAX_BASE_PARAMS` (eq. 37).
        ("neg_h11inv_w2", ctypes.c_double * (2 * MAX_BASE_PARAMS)),
        # −H11⁻¹W3, 2×p, row-major with row stride `MAX_BASE_PARAMS` (eq. 37).
        ("neg_h11inv_w3", ctypes.c_double * (2 * MAX_BASE_PARAMS)),
        # W4, the normal row of the compliance-frame regressor, p values (eq. 43).
        ("w4", ctypes.c_double * MAX_BASE_PARAMS),
        # Force error λ − f_d (N).
        ("force_error_n", ctypes.c_double),
        # Control period T (s) of this cycle.
        ("period_s", ctypes.c_double),
    ]

    @staticmethod
    def type_name() -> str:
        return "hfpc.AdaptationSignals.v1"


class ParameterEstimate(ctypes.Structure):
    """Parameter estimate, estimator → controller (spec §7.5)."""

    _fields_ = [
        # Sequence number and time.
        ("header", Header),
        # Joint-state sequence number of the signals that produced π̂_{k+1}; 0 for the prior
        # π̂(0).
        ("answers_seq", ctypes.c_uint64),
        # Number of valid base parameters p.
        ("n_params", ctypes.c_uint32),
        # `ESTIMATE_VALID` (1) | `ESTIMATE_FROZEN` (2).
        ("flags", ctypes.c_uint32),
        # π̂ (SI units of each base parameter).
        ("pi_hat", ctypes.c_double * MAX_BASE_PARAMS),
    ]

    @staticmethod
    def type_name() -> str:
        return "hfpc.ParameterEstimate.v1"


class Percentiles(ctypes.Structure):
    """Latency / duration percentiles of one quantity (ns). All 0 when `count` is 0."""

    _fields_ = [
        # Median (ns).
        ("p50_ns", ctypes.c_uint64),
        # 99th percentile (ns).
        ("p99_ns", ctypes.c_uint64),
        # 99.9th percentile (ns).
        ("p999_ns", ctypes.c_uint64),
        # Maximum (ns).
        ("max_ns", ctypes.c_uint64),
        # Number of recorded values.
        ("count", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "hfpc.Percentiles.v1"


class NodeDiagnostics(ctypes.Structure):
    """Diagnostics of one service, published at `runtime.diagnostics_rate_hz` (10 Hz).

    Counters and percentiles are cumulative since the start of the run.
    """

    _fields_ = [
        # Sequence number and time (`sim_time_s` = the service's current experiment time).
        ("header", Header),
        # `crate::Role` as u32 (1 plant, 2 controller, 3 estimator).
        ("role", ctypes.c_uint32),
        # `ServiceState` as u32: 0 starting, 1 ready, 2 running, 3 finished, 4 fault, 5 stopping.
        ("state", ctypes.c_uint32),
        # `FAULT_*` bits: 1 watchdog, 2 computation, 4 refused input, 8 e-stop, 16 over-current, 32
        # joint limit, 64 stale input, 128 bad input, 256 contact loss, 512 tracking error, 1024
        # drive.
        ("fault_bits", ctypes.c_uint32),
        # `FLAG_*` bits: 1 adaptation frozen, 2 SCHED_FIFO, 4 mlockall, 8 pinned, 16 lockstep, 32
        # plant absent, 64 output stopped, 128 idle states limited.
        ("flags", ctypes.c_uint32),
        # Process id.
        ("pid", ctypes.c_uint32),
        # Host stalls: runs of periods this service itself served late (its own wakeup more than
        # one period behind its schedule); those no longer than `runtime.host_stall_ride_through_s`
        # are ridden through (docs/safety.md).
        ("host_stalls", ctypes.c_uint32),
        # Cycles run.
        ("cycles", ctypes.c_uint64),
        # Nominal cycle period (ns); 0 for event-driven services without a period.
        ("period_ns", ctypes.c_uint64),
        # Wakeup latency = actual − scheduled wakeup (ns).
        ("wakeup_latency_ns", Percentiles),
        # Execution time of one cycle (ns).
        ("exec_time_ns", Percentiles),
        # Sample → command latency: the command's publish time − the sample's instant (ns).
        ("sample_to_command_ns", Percentiles),
        # Deadline misses (a command not there before the next sample; a sample not there within
        # its deadline).
        ("deadline_misses", ctypes.c_uint64),
        # Current run of consecutive misses.
        ("consecutive_misses", ctypes.c_uint64),
        # Longest run of consecutive misses.
        ("max_consecutive_misses", ctypes.c_uint64),
        # Inputs that were stale (older than expected, or answering an old sample).
        ("stale_inputs", ctypes.c_uint64),
        # Inputs refused by validation (NaN, wrong count, out of range).
        ("refused_inputs", ctypes.c_uint64),
        # Overruns: a cycle woke more than one period late.
        ("overruns", ctypes.c_uint64),
        # Code of the last refusal (`crate::Refusal::code`), 0 = none.
        ("last_refusal", ctypes.c_uint32),
        # Longest host stall seen: the service's largest lateness behind its own schedule (µs,
        # saturating; also a stall beyond the ride-through bound).
        ("longest_host_stall_us", ctypes.c_uint32),
        # Faults latched since the start (every latch counts, also after a re-enable).
        ("faults_latched", ctypes.c_uint64),
        # `CLOCK_MONOTONIC` (ns) when the last fault latched; 0 = none.
        ("last_fault_ns", ctypes.c_uint64),
        # The `FAULT_*` bit of the last latched fault; 0 = none.
        ("last_fault", ctypes.c_uint32),
        # Re-enables (`hfpc enable`) that cleared latched faults.
        ("enables", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "hfpc.NodeDiagnostics.v3"


# --- Service names ------------------------------------------------------------


class ServiceNames:
    """Service names under `runtime.service_root` (e.g. `hfpc/paper4dof`)."""

    def __init__(self, root: str):
        self.root = root.strip("/")

    def joint_state(self) -> str:
        """`<root>/joint_state` (`JointState`, plant; also the sample-ready event)."""
        return f"{self.root}/joint_state"

    def force_sensor(self) -> str:
        """`<root>/force_sensor` (`ForceSensor`, plant)."""
        return f"{self.root}/force_sensor"

    def motor_command(self) -> str:
        """`<root>/motor_command` (`MotorCommand`, controller; also its event)."""
        return f"{self.root}/motor_command"

    def adaptation_signals(self) -> str:
        """`<root>/adaptation_signals` (`AdaptationSignals`, controller; also its event)."""
        return f"{self.root}/adaptation_signals"

    def parameter_estimate(self) -> str:
        """`<root>/parameter_estimate` (`ParameterEstimate`, estimator; also its event)."""
        return f"{self.root}/parameter_estimate"

    def safety(self) -> str:
        """`<root>/safety`: event service of the e-stop and re-enable requests
        (`SAFETY_EVENT_ESTOP`, `SAFETY_EVENT_ENABLE`); any process may notify.
        """
        return f"{self.root}/safety"

    def applied_voltage(self) -> str:
        """`<root>/applied_voltage` (`MotorCommand`, plant): the voltages the drives hold at
        each sample (after saturation, zero when stopped).
        """
        return f"{self.root}/applied_voltage"

    def diagnostics(self, role: str) -> str:
        """`<root>/diagnostics/<role>` (`NodeDiagnostics`; role: plant, controller, estimator)."""
        return f"{self.root}/diagnostics/{role}"


# --- Layout check -------------------------------------------------------------

#: Size and field offsets (bytes) of every structure, as Rust lays them out.
RUST_LAYOUTS = {
    "Header": (32, {
        "seq": 0,
        "stamp_ns": 8,
        "sim_time_s": 16,
        "sent_ns": 24,
    }),
    "JointState": (232, {
        "header": 0,
        "n_joints": 32,
        "reserved": 36,
        "q": 40,
        "qd": 104,
        "current_a": 168,
    }),
    "ForceSensor": (56, {
        "header": 0,
        "normal_force_n": 32,
        "penetration_m": 40,
        "in_contact": 48,
        "reserved": 52,
    }),
    "MotorCommand": (112, {
        "header": 0,
        "answers_seq": 32,
        "n_joints": 40,
        "enable": 44,
        "voltage_v": 48,
    }),
    "AdaptationSignals": (2672, {
        "header": 0,
        "answers_seq": 32,
        "n_params": 40,
        "reserved": 44,
        "xi": 48,
        "neg_h11inv_w2": 96,
        "neg_h11inv_w3": 1120,
        "w4": 2144,
        "force_error_n": 2656,
        "period_s": 2664,
    }),
    "ParameterEstimate": (560, {
        "header": 0,
        "answers_seq": 32,
        "n_params": 40,
        "flags": 44,
        "pi_hat": 48,
    }),
    "Percentiles": (40, {
        "p50_ns": 0,
        "p99_ns": 8,
        "p999_ns": 16,
        "max_ns": 24,
        "count": 32,
    }),
    "NodeDiagnostics": (272, {
        "header": 0,
        "role": 32,
        "state": 36,
        "fault_bits": 40,
        "flags": 44,
        "pid": 48,
        "host_stalls": 52,
        "cycles": 56,
        "period_ns": 64,
        "wakeup_latency_ns": 72,
        "exec_time_ns": 112,
        "sample_to_command_ns": 152,
        "deadline_misses": 192,
        "consecutive_misses": 200,
        "max_consecutive_misses": 208,
        "stale_inputs": 216,
        "refused_inputs": 224,
        "overruns": 232,
        "last_refusal": 240,
        "longest_host_stall_us": 244,
        "faults_latched": 248,
        "last_fault_ns": 256,
        "last_fault": 264,
        "enables": 268,
    }),
}


def _check_layouts() -> None:
    for name, (size, offsets) in RUST_LAYOUTS.items():
        cls = globals()[name]
        if ctypes.sizeof(cls) != size:
            raise ImportError(f"hfpc_contract: ctypes {name} has {ctypes.sizeof(cls)} "
                              f"bytes, Rust {size}")
        for field, offset in offsets.items():
            if getattr(cls, field).offset != offset:
                raise ImportError(f"hfpc_contract: {name}.{field} at byte "
                                  f"{getattr(cls, field).offset}, Rust {offset}")


_check_layouts()
