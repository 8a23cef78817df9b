//! What a drive implements: the [`Driver`] lifecycle and its per-period calls, in the manner of
//! ros2_control's hardware components (configure → activate → read/write … → deactivate, and
//! `on_error`), with a typed, allocation-free [`DriverError`] whose [`FaultKind`] the runtime
//! maps onto the bus's fault bits.

use core::fmt;
use hfpc_msgs::{
    ForceSensor, JointState, FAULT_COMPUTATION, FAULT_DRIVE, FAULT_JOINT_LIMIT, FAULT_OVERCURRENT,
    MAX_JOINTS,
};

/// One value per joint, at the bus's fixed capacity: entries past `n_joints` are 0 and ignored.
/// A fixed-size array, so no length mismatch between a driver and the runtime can panic the
/// loop.
pub type JointArray = [f64; MAX_JOINTS];

/// When a per-period call happens: the simulated or scheduled time of its start and the span it
/// covers (s). `read` gets the sample instant t_k and the control period T; `write` gets the
/// start of its sub-step and the sub-step length (T / [`Driver::steps_per_period`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleTime {
    /// Time since the start of the run (s): simulated time in lockstep, the scheduled instant on
    /// the CLOCK_MONOTONIC grid in real time.
    pub time_s: f64,
    /// Length of the span this call covers (s).
    pub period_s: f64,
}

/// What went wrong, in terms the runtime can act on (the bus fault bit, the operator's message).
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FaultKind {
    /// A motor current beyond its limit; the drive opened its power stage.
    OverCurrent,
    /// A joint left its allowed range.
    JointLimit,
    /// The drive's own fault: lost fieldbus, power stage, encoder (anything the hardware reports).
    Drive,
    /// A simulation failed (non-finite state, singular inertia): it cannot go on.
    Computation,
    /// The driver cannot do what was asked (e.g. lockstep on real hardware).
    Unsupported,
    /// The driver's settings or its hardware description are unusable (at configure time).
    Config,
}

impl FaultKind {
    /// The `FAULT_*` bit of `NodeDiagnostics.fault_bits` this kind latches.
    pub fn fault_bit(self) -> u32 {
        match self {
            FaultKind::OverCurrent => FAULT_OVERCURRENT,
            FaultKind::JointLimit => FAULT_JOINT_LIMIT,
            FaultKind::Drive | FaultKind::Config => FAULT_DRIVE,
            FaultKind::Computation | FaultKind::Unsupported => FAULT_COMPUTATION,
        }
    }

    /// Lower-case name for logs.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::OverCurrent => "over_current",
            FaultKind::JointLimit => "joint_limit",
            FaultKind::Drive => "drive",
            FaultKind::Computation => "computation",
            FaultKind::Unsupported => "unsupported",
            FaultKind::Config => "config",
        }
    }
}

/// A driver error: its kind, a fixed description and, where one is concerned, the joint and the
/// offending value. `Copy` and free of allocation, so a real-time loop can create, return and
/// latch it every period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriverError {
    /// What kind of fault.
    pub kind: FaultKind,
    /// What happened (a fixed text: name the quantity and the limit it broke).
    pub what: &'static str,
    /// The joint concerned (0-based), if any.
    pub joint: Option<usize>,
    /// The offending value (SI, the unit is in `what`), if any.
    pub value: Option<f64>,
}

impl DriverError {
    /// An error of `kind` described by `what`.
    pub const fn new(kind: FaultKind, what: &'static str) -> DriverError {
        DriverError {
            kind,
            what,
            joint: None,
            value: None,
        }
    }

    /// The same error about joint `j`.
    pub const fn at_joint(mut self, j: usize) -> DriverError {
        self.joint = Some(j);
        self
    }

    /// The same error with the offending `value`.
    pub const fn with_value(mut self, value: f64) -> DriverError {
        self.value = Some(value);
        self
    }
}

impl fmt::Display for DriverError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.kind.name(), self.what)?;
        if let Some(j) = self.joint {
            write!(f, " (joint {j}")?;
            if let Some(v) = self.value {
                write!(f, ", value {v}")?;
            }
            write!(f, ")")?;
        } else if let Some(v) = self.value {
            write!(f, " (value {v})")?;
        }
        Ok(())
    }
}

impl std::error::Error for DriverError {}

/// What a drive implements: the simulated arm, a mock, or real hardware.
///
/// Lifecycle, called by the runtime ([`crate::serve`]): [`Driver::configure`] before the bus is
/// opened (a failure exits with code 2, nothing started); [`Driver::activate`] once the
/// controller is there; then every period `write` ×[`Driver::steps_per_period`] and `read`
/// (or [`Driver::advance_period`] in lockstep); [`Driver::disable`] when a stopping fault
/// latches (watchdog, e-stop, protection); [`Driver::enable`] on `hfpc enable`;
/// [`Driver::on_error`] when a call returned an error; [`Driver::deactivate`] at the end. The
/// runtime holds the active driver in an [`crate::ActiveDriver`] guard: if the loop panics or
/// returns an error, the guard disables and deactivates the drive on its way out.
///
/// Real-time safety: `read`, `write`, `advance_period`, `applied_v`, `poll_fault`, `disable`
/// are called from the real-time loop: no allocation, no blocking beyond the hardware's own
/// I/O. The lifecycle calls are not (they may allocate and block).
pub trait Driver {
    /// Short name for the logs (`simulated`, `mock`, ...).
    fn name(&self) -> &'static str {
        "driver"
    }
    /// Active joints (1 ..= [`MAX_JOINTS`]), in the order of the deployment's motors.
    fn n_joints(&self) -> usize;
    /// Sub-steps per control period: a simulation integrates T/h steps, hardware writes once.
    fn steps_per_period(&self) -> usize {
        1
    }
    /// Open the hardware (fieldbus, serial port, ...); the drives stay disabled. Not real time.
    fn configure(&mut self) -> Result<(), DriverError> {
        Ok(())
    }
    /// Power the drives (the first command follows at once). Not real time.
    fn activate(&mut self) -> Result<(), DriverError> {
        Ok(())
    }
    /// Disable the drives and release the hardware (end of the run, SIGTERM, or the guard after
    /// a panic or an error). Not real time; must be safe to call twice.
    fn deactivate(&mut self) -> Result<(), DriverError> {
        self.disable();
        Ok(())
    }
    /// A call returned `error` (or a protection tripped): the runtime has latched the fault and
    /// zeroes the output. The default opens the power stages ([`Driver::disable`]).
    fn on_error(&mut self, error: &DriverError) {
        let _ = error;
        self.disable();
    }
    /// Read the sensors at the sample instant `time` into the message bodies (q, q̇, i; force;
    /// the headers are the runtime's) and return the drive's own time of the sample (s).
    /// Real time.
    fn read(
        &mut self,
        time: CycleTime,
        js: &mut JointState,
        fs: &mut ForceSensor,
    ) -> Result<f64, DriverError>;
    /// Write `voltages_v` (demanded; the drive saturates at its supply) and hold them over the
    /// sub-step `time`: a simulation integrates it, hardware writes the set-point and returns.
    /// Real time.
    fn write(&mut self, time: CycleTime, voltages_v: &JointArray) -> Result<(), DriverError>;
    /// Lockstep (simulated time): integrate the control period `time` with `voltages_v`, latched
    /// at t_k + d (the driver knows its d). Hardware cannot: the default refuses.
    fn advance_period(
        &mut self,
        time: CycleTime,
        voltages_v: &JointArray,
    ) -> Result<(), DriverError> {
        let _ = (time, voltages_v);
        Err(DriverError::new(
            FaultKind::Unsupported,
            "this driver has no lockstep mode (simulated time); use --mode realtime",
        ))
    }
    /// The voltages held before the first command (V).
    fn holding_voltages(&self, out: &mut JointArray) {
        *out = [0.0; MAX_JOINTS];
    }
    /// The voltages the drives hold now, after saturation (V). Real time.
    fn applied_v(&self) -> &JointArray;
    /// A protection that tripped since the last call (over-current, joint limit, a drive's own
    /// fault), else `None`. The runtime latches it, zeroes the voltages and calls
    /// [`Driver::on_error`]. Real time.
    fn poll_fault(&mut self) -> Option<DriverError> {
        None
    }
    /// Zero the output (e-stop, watchdog, protection): a drive opens its power stage here.
    /// Real time.
    fn disable(&mut self) {}
    /// Re-arm after `hfpc enable`: clear the drive's own fault latches. Not real time.
    fn enable(&mut self) -> Result<(), DriverError> {
        Ok(())
    }
}

impl<D: Driver + ?Sized> Driver for Box<D> {
    fn name(&self) -> &'static str {
        (**self).name()
    }
    fn n_joints(&self) -> usize {
        (**self).n_joints()
    }
    fn steps_per_period(&self) -> usize {
        (**self).steps_per_period()
    }
    fn configure(&mut self) -> Result<(), DriverError> {
        (**self).configure()
    }
    fn activate(&mut self) -> Result<(), DriverError> {
        (**self).activate()
    }
    fn deactivate(&mut self) -> Result<(), DriverError> {
        (**self).deactivate()
    }
    fn on_error(&mut self, error: &DriverError) {
        (**self).on_error(error)
    }
    fn read(
        &mut self,
        time: CycleTime,
        js: &mut JointState,
        fs: &mut ForceSensor,
    ) -> Result<f64, DriverError> {
        (**self).read(time, js, fs)
    }
    fn write(&mut self, time: CycleTime, voltages_v: &JointArray) -> Result<(), DriverError> {
        (**self).write(time, voltages_v)
    }
    fn advance_period(
        &mut self,
        time: CycleTime,
        voltages_v: &JointArray,
    ) -> Result<(), DriverError> {
        (**self).advance_period(time, voltages_v)
    }
    fn holding_voltages(&self, out: &mut JointArray) {
        (**self).holding_voltages(out)
    }
    fn applied_v(&self) -> &JointArray {
        (**self).applied_v()
    }
    fn poll_fault(&mut self) -> Option<DriverError> {
        (**self).poll_fault()
    }
    fn disable(&mut self) {
        (**self).disable()
    }
    fn enable(&mut self) -> Result<(), DriverError> {
        (**self).enable()
    }
}
