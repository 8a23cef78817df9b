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
    cleanup_dead_nodes, create_listener, create_node, create_notifier, create_publisher,
    create_subscriber, create_subscriber_with_buffer, drain, drain_ids, iceoryx_config, notify,
    notify_id, open_event, open_latest, open_latest_existing, open_queue, open_safety_event,
    publish, take_latest, take_next, update_connections, wait_event, BusError, Event, IoxNode,
    Listener, Notifier, Pub, PubSub, Role, ServiceNames, Sub, RECORDER_BUFFER_DEPTH,
    SAFETY_MAX_NOTIFIERS, SIGNALS_QUEUE_DEPTH,
};
pub use validate::{Limits, Refusal};
