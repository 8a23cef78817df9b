//! Typed iceoryx2 ports of the hfpc bus: every party opens a service through one function here,
//! so QoS settings always agree, and the e-stop / enable events (`docs/bus.md`).
//!
//! Re-exports the contract ([`hfpc_msgs`]) so a service needs one import for messages and ports.

pub mod diagnostics;
pub mod domain;
pub mod ports;
pub mod safety;
pub mod service_type;

pub use diagnostics::{service_node, Diagnostics};
pub use domain::{abandoned_domains, release_domain, DomainRelease};
pub use hfpc_msgs::*;
pub use ports::{
    cleanup_dead_nodes, create_listener, create_node, create_notifier, create_publisher,
    create_subscriber, create_subscriber_with_buffer, drain, drain_ids, iceoryx_config, loan,
    notify, notify_id, open_event, open_latest, open_latest_existing, open_latest_on, open_queue,
    open_safety_event, publish, publish_ref, send_loaned, spin_then_wait, take_latest, take_next,
    update_connections, wait_event, AheadPublisher, BusError, Event, IoxNode, Listener, Loaned,
    Notifier, Pub, PubSub, Sub,
};
pub use service_type::PooledIpc;
