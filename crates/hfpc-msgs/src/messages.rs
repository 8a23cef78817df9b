//! The messages of the hfpc bus (spec §7): `#[repr(C)]`, fixed capacity, versioned.
//!
//! Every message starts with a [`Header`] (sequence number and timestamps). Arrays have a fixed
//! capacity ([`MAX_JOINTS`], [`MAX_BASE_PARAMS`]) and a count; entries past the count are zero.
//! The type names (`hfpc.<Name>.v<N>`) are part of the contract: another language connects by
//! declaring a struct with the same layout and the same type name (see `docs/bus.md`; the
//! Python mirror `python/hfpc_contract/messages.py` is generated from these declarations).
//! Change a layout only together with its version number.
//!
//! Each struct is declared once, with [`bus_struct!`](crate::declare): the JSON form, the JSON
//! Schema (whose descriptions are the doc comments below) and the Python mirror come from the
//! same declaration.
//!
//! Units are SI: positions in rad (revolute) or m (prismatic), velocities in rad/s or m/s,
//! currents in A, voltages in V, forces in N, times in ns.

use iceoryx2::prelude::ZeroCopySend;

contract_consts! {
    /// The array capacities of the messages.
    pub const CAPACITIES;
    /// Capacity of the per-joint arrays.
    pub const MAX_JOINTS: usize = 8;
    /// Capacity of the per-base-parameter arrays.
    pub const MAX_BASE_PARAMS: usize = 64;
}

bus_struct! {
    /// Common header of every message.
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("hfpc.Header.v1")]
    #[repr(C)]
    pub struct Header {
        /// Per-publisher sequence number, 1 for the first message (0 = "no message yet").
        pub seq: u64,
        /// Instant the data refers to (ns): `CLOCK_MONOTONIC` in real-time mode, simulated time in
        /// lockstep mode.
        pub stamp_ns: u64,
        /// Experiment time of the data (s since the start of the run), in both modes: exactly the
        /// plant's simulation clock (the controller evaluates the reference at it).
        pub sim_time_s: f64,
        /// `CLOCK_MONOTONIC` when the message was published (ns), in both modes (latency figures).
        pub sent_ns: u64,
    }
}

bus_struct! {
    /// Joint state sample, plant → controller, once per control period (spec §6).
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
    #[type_name("hfpc.JointState.v1")]
    #[repr(C)]
    pub struct JointState {
        /// Sequence number and time.
        pub header: Header,
        /// Number of valid joints (active joints of the model).
        pub n_joints: u32,
        /// Reserved, 0.
        #[json(skip)]
        pub reserved: u32,
        /// Joint positions q (rad or m).
        #[json(count = n_joints)]
        pub q: [f64; MAX_JOINTS],
        /// Joint velocities q̇ (rad/s or m/s).
        #[json(count = n_joints)]
        pub qd: [f64; MAX_JOINTS],
        /// Motor armature currents i (A).
        #[json(count = n_joints)]
        pub current_a: [f64; MAX_JOINTS],
    }
}

bus_struct! {
    /// Force sensor sample, plant → controller, published with the [`JointState`] of the same
    /// sequence number (spec §5).
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
    #[type_name("hfpc.ForceSensor.v1")]
    #[repr(C)]
    pub struct ForceSensor {
        /// Sequence number (equal to the joint state's) and time.
        pub header: Header,
        /// Measured normal contact force λ (N, > 0 pressing on the surface).
        pub normal_force_n: f64,
        /// Penetration of the tool into the surface (m, > 0 inside; 0 on the rigid contact).
        pub penetration_m: f64,
        /// 1 when in contact, 0 otherwise.
        pub in_contact: u32,
        /// Reserved, 0.
        #[json(skip)]
        pub reserved: u32,
    }
}

bus_struct! {
    /// Motor voltage command, controller → plant, one per sample.
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
    #[type_name("hfpc.MotorCommand.v1")]
    #[repr(C)]
    pub struct MotorCommand {
        /// Sequence number and time (`stamp_ns`/`sim_time_s` of the sample it answers).
        pub header: Header,
        /// Sequence number of the joint state this command answers.
        pub answers_seq: u64,
        /// Number of valid joints.
        pub n_joints: u32,
        /// 1 = drive enabled, 0 = the plant applies zero volts.
        pub enable: u32,
        /// Demanded armature voltages u (V); the plant saturates them at the supply (spec §2).
        #[json(count = n_joints)]
        pub voltage_v: [f64; MAX_JOINTS],
    }
}

bus_struct! {
    /// Adaptation signals, controller → estimator, one per control cycle (spec §7.5).
    ///
    /// Everything the gradient law (eq. 43) and the augmented-error filter (eq. 39) need, so the
    /// estimator can run in another process.
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
    #[type_name("hfpc.AdaptationSignals.v1")]
    #[repr(C)]
    pub struct AdaptationSignals {
        /// Sequence number and time.
        pub header: Header,
        /// Sequence number of the joint state of this control cycle.
        pub answers_seq: u64,
        /// Number of valid base parameters p.
        pub n_params: u32,
        /// Reserved, 0.
        #[json(skip)]
        pub reserved: u32,
        /// ξ = (ξ1, ξ2, ξ3) stacked (eqs. 20–23), 6 values.
        pub xi: [f64; 6],
        /// −H11⁻¹W2, 2×p, row-major with row stride [`MAX_BASE_PARAMS`] (eq. 37).
        #[json(rows = n_params, stride = MAX_BASE_PARAMS)]
        pub neg_h11inv_w2: [f64; 2 * MAX_BASE_PARAMS],
        /// −H11⁻¹W3, 2×p, row-major with row stride [`MAX_BASE_PARAMS`] (eq. 37).
        #[json(rows = n_params, stride = MAX_BASE_PARAMS)]
        pub neg_h11inv_w3: [f64; 2 * MAX_BASE_PARAMS],
        /// W4, the normal row of the compliance-frame regressor, p values (eq. 43).
        #[json(count = n_params)]
        pub w4: [f64; MAX_BASE_PARAMS],
        /// Force error λ − f_d (N).
        pub force_error_n: f64,
        /// Control period T (s) of this cycle.
        pub period_s: f64,
    }
}

contract_consts! {
    /// The bits of [`ParameterEstimate::flags`].
    pub const ESTIMATE_FLAGS;
    /// Flag of [`ParameterEstimate::flags`]: the estimate is usable.
    pub const ESTIMATE_VALID: u32 = 1;
    /// Flag of [`ParameterEstimate::flags`]: adaptation is frozen (estimate held).
    pub const ESTIMATE_FROZEN: u32 = 2;
}

bus_struct! {
    /// Parameter estimate, estimator → controller (spec §7.5).
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
    #[type_name("hfpc.ParameterEstimate.v1")]
    #[repr(C)]
    pub struct ParameterEstimate {
        /// Sequence number and time.
        pub header: Header,
        /// Joint-state sequence number of the signals that produced π̂_{k+1}; 0 for the prior π̂(0).
        pub answers_seq: u64,
        /// Number of valid base parameters p.
        pub n_params: u32,
        /// [`ESTIMATE_VALID`] (1) | [`ESTIMATE_FROZEN`] (2).
        pub flags: u32,
        /// π̂ (SI units of each base parameter).
        #[json(count = n_params)]
        pub pi_hat: [f64; MAX_BASE_PARAMS],
    }
}

bus_struct! {
    /// Latency / duration percentiles of one quantity (ns). All 0 when `count` is 0.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
    #[type_name("hfpc.Percentiles.v1")]
    #[repr(C)]
    pub struct Percentiles {
        /// Median (ns).
        pub p50_ns: u64,
        /// 99th percentile (ns).
        pub p99_ns: u64,
        /// 99.9th percentile (ns).
        pub p999_ns: u64,
        /// Maximum (ns).
        pub max_ns: u64,
        /// Number of recorded values.
        pub count: u64,
    }
}

/// Service life-cycle state ([`NodeDiagnostics::state`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
#[repr(u32)]
pub enum ServiceState {
    /// Opening ports.
    Starting = 0,
    /// Ports open, waiting for the peers / the start of the run.
    Ready = 1,
    /// Cycling.
    Running = 2,
    /// The run is over (plant: duration reached); still answering.
    Finished = 3,
    /// A fault is latched (see the fault bits).
    Fault = 4,
    /// Shutting down.
    Stopping = 5,
}

impl ServiceState {
    /// Every state, in the order of their values.
    pub const ALL: [ServiceState; 6] = [
        ServiceState::Starting,
        ServiceState::Ready,
        ServiceState::Running,
        ServiceState::Finished,
        ServiceState::Fault,
        ServiceState::Stopping,
    ];

    /// Lower-case name of a state value; `None` for unknown values.
    pub fn name_of(v: u32) -> Option<&'static str> {
        ServiceState::from_u32(v).map(ServiceState::name)
    }
    /// Decode; unknown values give `None`.
    pub fn from_u32(v: u32) -> Option<ServiceState> {
        Some(match v {
            0 => ServiceState::Starting,
            1 => ServiceState::Ready,
            2 => ServiceState::Running,
            3 => ServiceState::Finished,
            4 => ServiceState::Fault,
            5 => ServiceState::Stopping,
            _ => return None,
        })
    }
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            ServiceState::Starting => "starting",
            ServiceState::Ready => "ready",
            ServiceState::Running => "running",
            ServiceState::Finished => "finished",
            ServiceState::Fault => "fault",
            ServiceState::Stopping => "stopping",
        }
    }
}

contract_consts! {
    /// The fault bits of [`NodeDiagnostics::fault_bits`], one per cause.
    pub const FAULT_BITS;
    /// Fault bit: the plant's command watchdog tripped (voltages zeroed, latched).
    pub const FAULT_WATCHDOG: u32 = 1;
    /// Fault bit: the physics / control computation failed (non-finite state, solver error).
    pub const FAULT_COMPUTATION: u32 = 2;
    /// Fault bit: an input was refused (invalid) — informational, not a stop.
    pub const FAULT_REFUSED_INPUT: u32 = 4;
    /// Fault bit: an e-stop was raised on `<root>/safety` (every service; latched).
    pub const FAULT_ESTOP: u32 = 8;
    /// Fault bit: a drive's current exceeded its `current_limit_a` (plant; latched).
    pub const FAULT_OVERCURRENT: u32 = 16;
    /// Fault bit: a joint left its limits (plant; latched).
    pub const FAULT_JOINT_LIMIT: u32 = 32;
    /// Fault bit: the controller received a stale sample (older than `safety.max_input_age_s`).
    pub const FAULT_STALE_INPUT: u32 = 64;
    /// Fault bit: the controller received a sample with a NaN/inf or otherwise invalid value.
    pub const FAULT_BAD_INPUT: u32 = 128;
    /// Fault bit: the contact was lost longer than `safety.max_contact_loss_s` (controller).
    pub const FAULT_CONTACT_LOSS: u32 = 256;
    /// Fault bit: the tracking error exceeded `safety.max_tracking_error_m` (controller).
    pub const FAULT_TRACKING_ERROR: u32 = 512;
    /// Fault bit: a plant driver reported a fault of the drive itself (lost fieldbus, power stage,
    /// encoder): the runtime zeroed the voltages and disabled the drives.
    pub const FAULT_DRIVE: u32 = 1024;
}
contract_consts! {
    /// The groups of fault bits the services act on.
    pub const FAULT_MASKS;
    /// The fault bits that stop the output (zero volts, `enable = 0`) until `hfpc enable`.
    pub const FAULTS_STOPPING: u32 = FAULT_WATCHDOG
        | FAULT_ESTOP
        | FAULT_OVERCURRENT
        | FAULT_JOINT_LIMIT
        | FAULT_STALE_INPUT
        | FAULT_BAD_INPUT
        | FAULT_CONTACT_LOSS
        | FAULT_TRACKING_ERROR
        | FAULT_DRIVE;
    /// The fault bits that make a run fail (exit code 4): the stopping ones and computation.
    pub const FAULTS_FATAL: u32 = FAULTS_STOPPING | FAULT_COMPUTATION;
}

contract_consts! {
    /// The event ids of `<root>/safety`.
    pub const SAFETY_EVENTS;
    /// Event id on `<root>/safety`: emergency stop (every service zeroes its output, latched).
    pub const SAFETY_EVENT_ESTOP: usize = 1;
    /// Event id on `<root>/safety`: re-enable (every service clears its latched faults).
    pub const SAFETY_EVENT_ENABLE: usize = 2;
}

contract_consts! {
    /// The status flags of [`NodeDiagnostics::flags`].
    pub const STATUS_FLAGS;
    /// Status flag: the controller runs with a frozen estimate (estimator absent or stale).
    pub const FLAG_ADAPTATION_FROZEN: u32 = 1;
    /// Status flag: SCHED_FIFO is active.
    pub const FLAG_SCHED_FIFO: u32 = 2;
    /// Status flag: memory is locked (mlockall).
    pub const FLAG_MLOCKALL: u32 = 4;
    /// Status flag: pinned to a CPU.
    pub const FLAG_AFFINITY: u32 = 8;
    /// Status flag: lockstep mode (else real-time).
    pub const FLAG_LOCKSTEP: u32 = 16;
    /// Status flag (controller): no sample from the plant for `safety.plant_timeout_s`; not
    /// commanding until samples return.
    pub const FLAG_PLANT_ABSENT: u32 = 32;
    /// Status flag: the output is stopped (zero volts / `enable = 0`) by a latched fault.
    pub const FLAG_OUTPUT_STOPPED: u32 = 64;
    /// Status flag: the service holds a PM QoS limit on the CPUs' idle states
    /// (`idle_exit_latency_max_s` of its scheduling).
    pub const FLAG_IDLE_LIMITED: u32 = 128;
}

bus_struct! {
    /// Diagnostics of one service, published at `runtime.diagnostics_rate_hz` (10 Hz).
    ///
    /// Counters and percentiles are cumulative since the start of the run.
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
    #[type_name("hfpc.NodeDiagnostics.v3")]
    #[repr(C)]
    pub struct NodeDiagnostics {
        /// Sequence number and time (`sim_time_s` = the service's current experiment time).
        pub header: Header,
        /// [`crate::Role`] as u32 (1 plant, 2 controller, 3 estimator).
        #[json(word = role_name, crate::names::Role::name_of, "plant, controller or estimator")]
        pub role: u32,
        /// [`ServiceState`] as u32: 0 starting, 1 ready, 2 running, 3 finished, 4 fault,
        /// 5 stopping.
        #[json(word = state_name, ServiceState::name_of, "state as a word")]
        pub state: u32,
        /// `FAULT_*` bits: 1 watchdog, 2 computation, 4 refused input, 8 e-stop,
        /// 16 over-current, 32 joint limit, 64 stale input, 128 bad input, 256 contact loss,
        /// 512 tracking error, 1024 drive.
        pub fault_bits: u32,
        /// `FLAG_*` bits: 1 adaptation frozen, 2 SCHED_FIFO, 4 mlockall, 8 pinned, 16 lockstep,
        /// 32 plant absent, 64 output stopped, 128 idle states limited.
        pub flags: u32,
        /// Process id.
        pub pid: u32,
        /// Host stalls: runs of periods this service itself served late (its own wakeup more
        /// than one period behind its schedule); those no longer than
        /// `runtime.host_stall_ride_through_s` are ridden through (docs/safety.md).
        pub host_stalls: u32,
        /// Cycles run.
        pub cycles: u64,
        /// Nominal cycle period (ns); 0 for event-driven services without a period.
        pub period_ns: u64,
        /// Wakeup latency = actual − scheduled wakeup (ns).
        pub wakeup_latency_ns: Percentiles,
        /// Execution time of one cycle (ns).
        pub exec_time_ns: Percentiles,
        /// Sample → command latency: the command's publish time − the sample's instant (ns).
        pub sample_to_command_ns: Percentiles,
        /// Deadline misses (a command not there before the next sample; a sample not there within
        /// its deadline).
        pub deadline_misses: u64,
        /// Current run of consecutive misses.
        pub consecutive_misses: u64,
        /// Longest run of consecutive misses.
        pub max_consecutive_misses: u64,
        /// Inputs that were stale (older than expected, or answering an old sample).
        pub stale_inputs: u64,
        /// Inputs refused by validation (NaN, wrong count, out of range).
        pub refused_inputs: u64,
        /// Overruns: a cycle woke more than one period late.
        pub overruns: u64,
        /// Code of the last refusal ([`crate::Refusal::code`]), 0 = none.
        pub last_refusal: u32,
        /// Longest host stall seen: the service's largest lateness behind its own schedule
        /// (µs, saturating; also a stall beyond the ride-through bound).
        pub longest_host_stall_us: u32,
        /// Faults latched since the start (every latch counts, also after a re-enable).
        pub faults_latched: u64,
        /// `CLOCK_MONOTONIC` (ns) when the last fault latched; 0 = none.
        pub last_fault_ns: u64,
        /// The `FAULT_*` bit of the last latched fault; 0 = none.
        pub last_fault: u32,
        /// Re-enables (`hfpc enable`) that cleared latched faults.
        pub enables: u32,
    }
}

impl ParameterEstimate {
    /// π̂ as a slice of its valid entries.
    pub fn params(&self) -> &[f64] {
        &self.pi_hat[..(self.n_params as usize).min(MAX_BASE_PARAMS)]
    }
}

impl NodeDiagnostics {
    /// Empty diagnostics of a role.
    pub const fn new(role: u32) -> Self {
        let mut d = NodeDiagnostics::zeroed();
        d.role = role;
        d.state = ServiceState::Starting as u32;
        d
    }
    /// Decoded state (unknown values read as `Fault`).
    pub fn service_state(&self) -> ServiceState {
        ServiceState::from_u32(self.state).unwrap_or(ServiceState::Fault)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_are_stable() {
        // The sizes are part of the cross-language contract (docs/bus.md); a change here needs a
        // new type-name version.
        assert_eq!(core::mem::size_of::<Header>(), 32);
        assert_eq!(core::mem::size_of::<JointState>(), 32 + 8 + 3 * 64);
        assert_eq!(core::mem::size_of::<ForceSensor>(), 32 + 24);
        assert_eq!(core::mem::size_of::<MotorCommand>(), 32 + 16 + 64);
        assert_eq!(
            core::mem::size_of::<AdaptationSignals>(),
            32 + 16 + 48 + 2 * 1024 + 512 + 16
        );
        assert_eq!(core::mem::size_of::<ParameterEstimate>(), 32 + 16 + 512);
        assert_eq!(
            core::mem::size_of::<NodeDiagnostics>(),
            32 + 24 + 16 + 3 * 40 + 48 + 8 + 24
        );
        for a in [
            core::mem::align_of::<JointState>(),
            core::mem::align_of::<MotorCommand>(),
            core::mem::align_of::<NodeDiagnostics>(),
        ] {
            assert_eq!(a, 8);
        }
    }

    #[test]
    fn type_names_are_versioned() {
        use iceoryx2::prelude::ZeroCopySend as Z;
        // SAFETY: `type_name` only returns the literal of the derive attribute.
        unsafe {
            assert_eq!(<JointState as Z>::type_name(), "hfpc.JointState.v1");
            assert_eq!(<ForceSensor as Z>::type_name(), "hfpc.ForceSensor.v1");
            assert_eq!(<MotorCommand as Z>::type_name(), "hfpc.MotorCommand.v1");
            assert_eq!(
                <AdaptationSignals as Z>::type_name(),
                "hfpc.AdaptationSignals.v1"
            );
            assert_eq!(
                <ParameterEstimate as Z>::type_name(),
                "hfpc.ParameterEstimate.v1"
            );
            assert_eq!(
                <NodeDiagnostics as Z>::type_name(),
                "hfpc.NodeDiagnostics.v3"
            );
        }
    }
}
