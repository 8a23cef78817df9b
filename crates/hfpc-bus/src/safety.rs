//! E-stop and re-enable across processes (docs/safety.md).
//!
//! `<root>/safety` is an event service any process may notify (`hfpc estop`, `hfpc enable`, a
//! hardware e-stop button's driver, a Python tool): event id [`SAFETY_EVENT_ESTOP`] makes every
//! service zero its output and latch [`crate::FAULT_ESTOP`]; [`SAFETY_EVENT_ENABLE`]
//! clears the latched faults of every service. Every service polls its listener once per cycle
//! (non-blocking), so an e-stop acts within one control period of a running service.

use crate::{
    create_listener, create_node, create_notifier, drain_ids, notify_id, open_safety_event,
    BusError, Event, IoxNode, Listener, ServiceNames, SAFETY_EVENT_ENABLE, SAFETY_EVENT_ESTOP,
};

/// A request read from `<root>/safety`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SafetyRequest {
    /// Zero the output and latch the e-stop fault.
    Estop,
    /// Clear the latched faults and resume.
    Enable,
}

/// The listener every service holds on `<root>/safety`.
pub struct SafetyEvents {
    _service: Event,
    listener: Listener,
}

impl SafetyEvents {
    /// Open (or create) `<root>/safety` and its listener.
    pub fn open(node: &IoxNode, names: &ServiceNames) -> Result<SafetyEvents, BusError> {
        let service = open_safety_event(node, &names.safety())?;
        let listener = create_listener(&service)?;
        Ok(SafetyEvents {
            _service: service,
            listener,
        })
    }

    /// The pending request, if any (non-blocking). An e-stop wins over an enable pending in
    /// the same poll (the order of two events between polls is not known).
    pub fn poll(&self) -> Result<Option<SafetyRequest>, BusError> {
        let (mut estop, mut enable) = (false, false);
        drain_ids(&self.listener, |id| match id {
            SAFETY_EVENT_ESTOP => estop = true,
            SAFETY_EVENT_ENABLE => enable = true,
            other => tracing::warn!(id = other, "unknown event id on the safety service"),
        })?;
        Ok(if estop {
            Some(SafetyRequest::Estop)
        } else if enable {
            Some(SafetyRequest::Enable)
        } else {
            None
        })
    }
}

/// Raise `request` on `<root>/safety` in `prefix` (what `hfpc estop` / `hfpc enable` do).
/// Returns the `CLOCK_MONOTONIC` instant (ns) of the notification and the number of
/// listeners (services) that were connected.
pub fn raise(
    names: &ServiceNames,
    prefix: Option<&str>,
    request: SafetyRequest,
) -> Result<(u64, usize), BusError> {
    use iceoryx2::prelude::PortFactory as _;
    let node = create_node(&format!("hfpc-safety-{}", std::process::id()), prefix)?;
    let service = open_safety_event(&node, &names.safety())?;
    let notifier = create_notifier(&service)?;
    let listeners = service.dynamic_config().number_of_listeners();
    let id = match request {
        SafetyRequest::Estop => SAFETY_EVENT_ESTOP,
        SafetyRequest::Enable => SAFETY_EVENT_ENABLE,
    };
    let at = hfpc_rt::monotonic_ns();
    notify_id(&notifier, id)?;
    Ok((at, listeners))
}
