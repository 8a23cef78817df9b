//! A service's `<root>/diagnostics/<role>` publisher, and the one place its fault latch lives:
//! a fault bit is set, counted, stamped and logged once when it first latches, and a stopping
//! fault sets `FLAG_OUTPUT_STOPPED`. The message is built only then, so a condition that holds
//! for many periods costs nothing per period.

use crate::ports::{create_publisher, open_latest, publish, BusError, IoxNode, Pub};
use core::fmt::Display;
use hfpc_msgs::{
    NodeDiagnostics, Role, ServiceNames, ServiceState, FAULTS_STOPPING, FLAG_LOCKSTEP,
    FLAG_OUTPUT_STOPPED,
};
use hfpc_rt::{monotonic_ns, DeadlineMonitor, NS_PER_S};

/// The role's diagnostics publisher.
pub struct Diagnostics {
    publisher: Pub<NodeDiagnostics>,
    /// The message being built (state, fault bits, flags are set by the service).
    pub msg: NodeDiagnostics,
    interval_ns: u64,
    next_ns: u64,
}

impl Diagnostics {
    /// Open `<root>/diagnostics/<role>` (refuses a second instance of the role: the service
    /// allows one publisher) and publish at `rate_hz`.
    pub fn new(
        node: &IoxNode,
        names: &ServiceNames,
        role: Role,
        lockstep: bool,
        period_ns: u64,
        rate_hz: f64,
    ) -> Result<Diagnostics, BusError> {
        let service = open_latest::<NodeDiagnostics>(node, &names.diagnostics(role))?;
        let publisher = create_publisher(&service, role)?;
        let mut msg = NodeDiagnostics::new(role as u32);
        msg.pid = std::process::id();
        msg.period_ns = period_ns;
        if lockstep {
            msg.flags |= FLAG_LOCKSTEP;
        }
        let interval_ns = (NS_PER_S as f64 / rate_hz).round() as u64;
        Ok(Diagnostics {
            publisher,
            msg,
            interval_ns: interval_ns.max(1),
            next_ns: 0,
        })
    }

    /// Publish now.
    pub fn publish(&mut self, mon: &DeadlineMonitor, sim_time_s: f64) -> Result<(), BusError> {
        let now = monotonic_ns();
        mon.fill(&mut self.msg);
        self.msg.header.seq += 1;
        self.msg.header.stamp_ns = now;
        self.msg.header.sent_ns = now;
        self.msg.header.sim_time_s = sim_time_s;
        publish(&self.publisher, self.msg)?;
        self.next_ns = now.saturating_add(self.interval_ns);
        Ok(())
    }

    /// Publish if the interval has elapsed.
    pub fn tick(&mut self, mon: &DeadlineMonitor, sim_time_s: f64) -> Result<(), BusError> {
        if monotonic_ns() >= self.next_ns {
            self.publish(mon, sim_time_s)?;
        }
        Ok(())
    }

    /// Latch fault `bit` (a `FAULT_*`): set it, count it, stamp it, log `why` (error) and
    /// publish at the next tick. Returns true when the bit was not set before; `why` is only
    /// formatted then.
    pub fn latch(&mut self, bit: u32, why: impl Display) -> bool {
        if self.msg.fault_bits & bit != 0 {
            return false;
        }
        self.msg.fault_bits |= bit;
        self.msg.faults_latched += 1;
        self.msg.last_fault = bit;
        self.msg.last_fault_ns = monotonic_ns();
        if self.msg.fault_bits & FAULTS_STOPPING != 0 {
            self.msg.flags |= FLAG_OUTPUT_STOPPED;
        }
        tracing::error!(
            role = ?Role::from_u32(self.msg.role),
            fault = hfpc_rt::report::fault_name(bit),
            "fault latched: {why}"
        );
        self.next_ns = 0;
        true
    }

    /// Set fault `bit` without the operator's log line: for conditions counted per message
    /// (a refused input) whose count is in the diagnostics already.
    pub fn mark(&mut self, bit: u32) {
        self.msg.fault_bits |= bit;
    }

    /// True while a fault that stops the output is latched.
    pub fn stopped(&self) -> bool {
        self.msg.fault_bits & FAULTS_STOPPING != 0
    }

    /// Re-enable (`hfpc enable`): clear every latched fault bit; returns the cleared bits.
    pub fn enable(&mut self) -> u32 {
        let cleared = self.msg.fault_bits;
        self.msg.fault_bits = 0;
        self.msg.flags &= !FLAG_OUTPUT_STOPPED;
        self.msg.enables += 1;
        tracing::warn!(
            role = ?Role::from_u32(self.msg.role),
            cleared = ?hfpc_rt::report::fault_names(cleared),
            "re-enabled: latched faults cleared"
        );
        self.next_ns = 0;
        cleared
    }

    /// Change the state and publish at once.
    pub fn set_state(
        &mut self,
        state: ServiceState,
        mon: &DeadlineMonitor,
        sim_time_s: f64,
    ) -> Result<(), BusError> {
        if self.msg.state != state as u32 {
            self.msg.state = state as u32;
            tracing::info!(role = ?Role::from_u32(self.msg.role), state = state.name(), "state");
        }
        self.publish(mon, sim_time_s)
    }
}

/// The node of a service process `hfpc-<role>` under the iceoryx2 `prefix`, after removing the
/// stale resources of dead nodes (a process of the deployment that was killed).
pub fn service_node(role: Role, prefix: Option<&str>) -> Result<IoxNode, BusError> {
    match crate::ports::cleanup_dead_nodes(prefix) {
        Ok(0) => {}
        Ok(n) => tracing::warn!(
            removed = n,
            "removed the stale resources of dead nodes (a process of this deployment was killed)"
        ),
        Err(e) => tracing::warn!("dead-node cleanup failed: {e}"),
    }
    crate::ports::create_node(&format!("hfpc-{}", role.name()), prefix)
}
