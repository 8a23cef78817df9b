//! The hfpc bus: the IPC contract between the plant, controller and estimator processes
//! (issue 5; documented service by service in `docs/bus.md`).
//!
//! - [`messages`]: `#[repr(C)]` payloads with versioned iceoryx2 type names.
//! - [`validate`]: typed refusal of NaN, wrong counts and out-of-range values.
//! - [`services`]: service names under `runtime.service_root`, QoS, port creation.

pub mod messages;
pub mod services;
pub mod validate;

pub use messages::*;
pub use services::{
    create_listener, create_node, create_notifier, create_publisher, create_subscriber, drain,
    iceoryx_config, notify, open_event, open_latest, open_latest_existing, open_queue, publish,
    take_latest, take_next, update_connections, wait_event, BusError, Event, IoxNode, Listener,
    Notifier, Pub, PubSub, Role, ServiceNames, Sub, SIGNALS_QUEUE_DEPTH,
};
pub use validate::{Limits, Refusal};
