//! Service names, quality of service and port creation of the hfpc bus (docs/bus.md).
//!
//! Every party opens a service through the one function here, so QoS settings always agree
//! (iceoryx2 refuses an open with a different QoS or type with a typed error).

use core::fmt::Debug;
use hfpc_msgs::names::*;
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::service_type::PooledIpc;

/// Publish-subscribe service of payload `T`.
pub type PubSub<T> = publish_subscribe::PortFactory<PooledIpc, T, ()>;
/// Event service.
pub type Event = event::PortFactory<PooledIpc>;
/// Publisher of `T`.
pub type Pub<T> = iceoryx2::port::publisher::Publisher<PooledIpc, T, ()>;
/// Subscriber of `T`.
pub type Sub<T> = iceoryx2::port::subscriber::Subscriber<PooledIpc, T, ()>;
/// Event notifier.
pub type Notifier = iceoryx2::port::notifier::Notifier<PooledIpc>;
/// Event listener.
pub type Listener = iceoryx2::port::listener::Listener<PooledIpc>;
/// A shared-memory sample loaned from a publisher of `T`, initialised, to be filled in place
/// and sent ([`loan`], [`send_loaned`]).
pub type Loaned<T> = iceoryx2::sample_mut::SampleMut<PooledIpc, T, ()>;
/// iceoryx2 node.
pub type IoxNode = iceoryx2::node::Node<PooledIpc>;

/// Errors of the bus layer; every one names the service.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// A second instance of a role: the role's output service already has its one publisher.
    #[error(
        "another {role} is already running on `{service}` (the service allows one publisher); \
         stop it first or use another runtime.service_root / runtime.iceoryx2_prefix"
    )]
    AlreadyRunning {
        /// Role name.
        role: &'static str,
        /// Service name.
        service: String,
    },
    /// Any other iceoryx2 failure.
    #[error("iceoryx2 {op} `{service}` failed: {message}")]
    Iceoryx {
        /// What was attempted.
        op: &'static str,
        /// Service (or node) name.
        service: String,
        /// iceoryx2's error.
        message: String,
    },
}

impl BusError {
    pub(crate) fn iox(op: &'static str, service: &str, e: impl Debug) -> Self {
        BusError::Iceoryx {
            op,
            service: service.to_string(),
            message: format!("{e:?}"),
        }
    }
}

/// iceoryx2 configuration with an optional `global.prefix` (isolates runs from each other).
///
/// Built from iceoryx2's defaults, not from a config file, so every hfpc process (and the
/// Python check) agrees on it without a file lookup.
pub fn iceoryx_config(prefix: Option<&str>) -> Result<iceoryx2::config::Config, BusError> {
    let mut c = iceoryx2::config::Config::default();
    if let Some(p) = prefix {
        c.global.prefix =
            FileName::new(p.as_bytes()).map_err(|e| BusError::iox("set global.prefix", p, e))?;
    }
    Ok(c)
}

/// Create a node named `name` in the prefix. iceoryx2's own SIGINT/SIGTERM handling is
/// disabled: hfpc processes handle termination themselves ([`hfpc_rt::signals`]).
pub fn create_node(name: &str, prefix: Option<&str>) -> Result<IoxNode, BusError> {
    let cfg = iceoryx_config(prefix)?;
    let node_name = NodeName::new(name).map_err(|e| BusError::iox("name node", name, e))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<PooledIpc>()
        .map_err(|e| BusError::iox("create node", name, e))
}

fn service_name(name: &str) -> Result<ServiceName, BusError> {
    ServiceName::new(name).map_err(|e| BusError::iox("name service", name, e))
}

/// "Latest value" state service: subscribers of buffer 1 ([`create_subscriber`]), safe
/// overflow, history 1 for late joiners, one publisher; a recorder may ask for up to
/// [`RECORDER_BUFFER_DEPTH`].
pub fn open_latest<T: Debug + ZeroCopySend + Copy + 'static>(
    node: &IoxNode,
    name: &str,
) -> Result<PubSub<T>, BusError> {
    open_latest_on(node, name)
}

/// [`open_latest`] on a node of any iceoryx2 service type: what a peer on plain
/// `ipc::Service` (a driver, a benchmark's baseline) opens the same service with.
pub fn open_latest_on<S: iceoryx2::service::Service, T: Debug + ZeroCopySend + Copy + 'static>(
    node: &iceoryx2::node::Node<S>,
    name: &str,
) -> Result<publish_subscribe::PortFactory<S, T, ()>, BusError> {
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .subscriber_max_buffer_size(RECORDER_BUFFER_DEPTH)
        .history_size(1)
        .enable_safe_overflow(true)
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| BusError::iox("open_or_create", name, e))
}

/// Open an existing "latest value" service (same QoS as [`open_latest`]); `None` when it does
/// not exist (observers such as `hfpc stats` must not create services).
pub fn open_latest_existing<T: Debug + ZeroCopySend + Copy + 'static>(
    node: &IoxNode,
    name: &str,
) -> Result<Option<PubSub<T>>, BusError> {
    match node
        .service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .subscriber_max_buffer_size(RECORDER_BUFFER_DEPTH)
        .history_size(1)
        .enable_safe_overflow(true)
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open()
    {
        Ok(s) => Ok(Some(s)),
        Err(PublishSubscribeOpenError::DoesNotExist) => Ok(None),
        Err(e) => Err(BusError::iox("open", name, e)),
    }
}

/// Queue service: subscribers of buffer `depth` ([`create_subscriber_with_buffer`]), safe
/// overflow (the oldest is dropped), no history, one publisher; a recorder may ask for up to
/// [`RECORDER_BUFFER_DEPTH`].
pub fn open_queue<T: Debug + ZeroCopySend + Copy + 'static>(
    node: &IoxNode,
    name: &str,
    depth: usize,
) -> Result<PubSub<T>, BusError> {
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .subscriber_max_buffer_size(depth.max(RECORDER_BUFFER_DEPTH))
        .history_size(0)
        .enable_safe_overflow(true)
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| BusError::iox("open_or_create", name, e))
}

/// Wake-up event service of the same name as a data service.
pub fn open_event(node: &IoxNode, name: &str) -> Result<Event, BusError> {
    node.service_builder(&service_name(name)?)
        .event()
        .max_notifiers(MAX_NOTIFIERS)
        .max_listeners(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| BusError::iox("open_or_create event", name, e))
}

/// The `<root>/safety` event service (e-stop / re-enable; any process may notify).
pub fn open_safety_event(node: &IoxNode, name: &str) -> Result<Event, BusError> {
    node.service_builder(&service_name(name)?)
        .event()
        .max_notifiers(SAFETY_MAX_NOTIFIERS)
        .max_listeners(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| BusError::iox("open_or_create event", name, e))
}

/// Notify `id` on an event service.
pub fn notify_id(notifier: &Notifier, id: usize) -> Result<(), BusError> {
    notifier
        .notify_with_custom_event_id(EventId::new(id))
        .map(|_| ())
        .map_err(|e| BusError::iox("notify", "notifier", e))
}

/// Drain a listener's pending events, calling `f` with each event id.
pub fn drain_ids(listener: &Listener, mut f: impl FnMut(usize)) -> Result<u64, BusError> {
    listener
        .try_wait(|a| f(a.id.as_value()))
        .map_err(|e| BusError::iox("try_wait", "listener", e))
}

/// Remove the resources of dead nodes (a process killed with SIGKILL leaves its ports and
/// shared memory behind until someone cleans up). Returns how many dead nodes were removed.
pub fn cleanup_dead_nodes(prefix: Option<&str>) -> Result<usize, BusError> {
    let cfg = iceoryx_config(prefix)?;
    let mut dead = Vec::new();
    Node::<PooledIpc>::list(&cfg, |state| {
        if let NodeState::Dead(d) = state {
            dead.push(d);
        }
        CallbackProgression::Continue
    })
    .map_err(|e| BusError::iox("list nodes", "node", e))?;
    let mut removed = 0;
    for d in dead {
        if d.try_remove_stale_resources().is_ok() {
            removed += 1;
        }
    }
    Ok(removed)
}

/// Create the one publisher of a service owned by `role`; a second instance of the role gets
/// [`BusError::AlreadyRunning`].
pub fn create_publisher<T: Debug + ZeroCopySend + Copy + 'static>(
    service: &PubSub<T>,
    role: Role,
) -> Result<Pub<T>, BusError> {
    let name = service.name().to_string();
    service.publisher_builder().create().map_err(|e| match e {
        PublisherCreateError::ExceedsMaxSupportedPublishers => BusError::AlreadyRunning {
            role: role.executable(),
            service: name.clone(),
        },
        other => BusError::iox("create publisher", &name, other),
    })
}

/// Create a "latest value" subscriber (buffer 1: a new sample replaces an unread one).
pub fn create_subscriber<T: Debug + ZeroCopySend + Copy + 'static>(
    service: &PubSub<T>,
) -> Result<Sub<T>, BusError> {
    create_subscriber_with_buffer(service, 1)
}

/// Create a subscriber with a queue of `depth` samples (at most the service's
/// `subscriber_max_buffer_size`, [`RECORDER_BUFFER_DEPTH`] for hfpc services).
pub fn create_subscriber_with_buffer<T: Debug + ZeroCopySend + Copy + 'static>(
    service: &PubSub<T>,
    depth: usize,
) -> Result<Sub<T>, BusError> {
    let name = service.name().to_string();
    service
        .subscriber_builder()
        .buffer_size(depth)
        .create()
        .map_err(|e| BusError::iox("create subscriber", &name, e))
}

/// Create a notifier.
pub fn create_notifier(service: &Event) -> Result<Notifier, BusError> {
    let name = service.name().to_string();
    service
        .notifier_builder()
        .create()
        .map_err(|e| BusError::iox("create notifier", &name, e))
}

/// Create a listener.
pub fn create_listener(service: &Event) -> Result<Listener, BusError> {
    let name = service.name().to_string();
    service
        .listener_builder()
        .create()
        .map_err(|e| BusError::iox("create listener", &name, e))
}

/// Drain a subscriber; the newest sample (if any) is copied into `out`. Returns how many
/// samples were taken.
///
/// A subscriber with a queue of one sample ([`create_subscriber`]; safe overflow keeps the
/// newest) is empty after a receive that returned a sample, so the receive that would find
/// nothing is not made: every receive takes the port's lock and reads the publishers' list and
/// the queue in shared memory, lines another CPU wrote since the last cycle.
pub fn take_latest<T: Debug + ZeroCopySend + Copy + 'static>(
    sub: &Sub<T>,
    out: &mut Option<T>,
) -> Result<u32, BusError> {
    let single = sub.buffer_size() == 1;
    let mut n = 0;
    loop {
        match sub.receive() {
            Ok(Some(s)) => {
                *out = Some(*s.payload());
                n += 1;
                if single {
                    return Ok(n);
                }
            }
            Ok(None) => return Ok(n),
            Err(e) => return Err(BusError::iox("receive", "subscriber", e)),
        }
    }
}

/// Receive the oldest pending sample.
pub fn take_next<T: Debug + ZeroCopySend + Copy + 'static>(
    sub: &Sub<T>,
) -> Result<Option<T>, BusError> {
    match sub.receive() {
        Ok(Some(s)) => Ok(Some(*s.payload())),
        Ok(None) => Ok(None),
        Err(e) => Err(BusError::iox("receive", "subscriber", e)),
    }
}

/// Publish a copy of `value`.
pub fn publish<T: Debug + ZeroCopySend + Copy + 'static>(
    publisher: &Pub<T>,
    value: T,
) -> Result<(), BusError> {
    publisher
        .send_copy(value)
        .map(|_| ())
        .map_err(|e| BusError::iox("send", "publisher", e))
}

/// Publish `value` by reference: one copy, into the loaned shared-memory sample (a large
/// message passed by value is copied once more on the way).
pub fn publish_ref<T: Debug + ZeroCopySend + Copy + 'static>(
    publisher: &Pub<T>,
    value: &T,
) -> Result<(), BusError> {
    let sample = publisher
        .loan_uninit()
        .map_err(|e| BusError::iox("loan", "publisher", e))?;
    sample
        .write_payload(*value)
        .send()
        .map(|_| ())
        .map_err(|e| BusError::iox("send", "publisher", e))
}

/// Loan a sample from `publisher`'s shared memory and initialise it with `init`: a sender
/// that loans ahead, outside its cycle, keeps the loan's work (a chunk from the payload
/// segment's pool, the chunks its subscribers returned, the sample's process-local handle from
/// [`crate::PooledIpc`]'s free list) off the path from an input to its output, and can
/// build a large message in place. A loan held counts against the publisher's
/// `max_loaned_samples` (2 by default).
pub fn loan<T: Debug + ZeroCopySend + Copy + 'static>(
    publisher: &Pub<T>,
    init: T,
) -> Result<Loaned<T>, BusError> {
    publisher
        .loan_uninit()
        .map(|s| s.write_payload(init))
        .map_err(|e| BusError::iox("loan", "publisher", e))
}

/// Send a loaned sample.
pub fn send_loaned<T: Debug + ZeroCopySend + Copy + 'static>(
    sample: Loaned<T>,
) -> Result<(), BusError> {
    sample
        .send()
        .map(|_| ())
        .map_err(|e| BusError::iox("send", "publisher", e))
}

/// A publisher with its next sample loaned ahead: [`AheadPublisher::publish`] writes into the
/// sample held and sends it, [`AheadPublisher::reloan`] loans the next one once the cycle's
/// outputs are out, so the loan's work (see [`loan`]) stays off the path from a cycle's input
/// to its output.
pub struct AheadPublisher<T: Debug + ZeroCopySend + Copy + 'static> {
    publisher: Pub<T>,
    next: Option<Loaned<T>>,
    init: T,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> AheadPublisher<T> {
    /// Wrap `publisher`; the first sample is loaned now, initialised with `init` (as every
    /// later one).
    pub fn new(publisher: Pub<T>, init: T) -> Result<Self, BusError> {
        let next = Some(loan(&publisher, init)?);
        Ok(AheadPublisher {
            publisher,
            next,
            init,
        })
    }

    /// The next sample, to build a message in place (loaned now if none is held).
    pub fn next_mut(&mut self) -> Result<&mut T, BusError> {
        let sample = match self.next.take() {
            Some(s) => s,
            None => loan(&self.publisher, self.init)?,
        };
        Ok(self.next.insert(sample).payload_mut())
    }

    /// Whether a sample is held (the next publish needs no loan).
    pub fn holds(&self) -> bool {
        self.next.is_some()
    }

    /// Send the sample held, with `fill` applied to it; loans one now if none is held.
    pub fn publish_with(&mut self, fill: impl FnOnce(&mut T)) -> Result<(), BusError> {
        let mut sample = match self.next.take() {
            Some(s) => s,
            None => loan(&self.publisher, self.init)?,
        };
        fill(sample.payload_mut());
        send_loaned(sample)
    }

    /// Send `value` in the sample held (or one loaned now).
    pub fn publish(&mut self, value: &T) -> Result<(), BusError> {
        self.publish_with(|m| *m = *value)
    }

    /// Loan the next sample if none is held.
    pub fn reloan(&mut self) -> Result<(), BusError> {
        if self.next.is_none() {
            self.next = Some(loan(&self.publisher, self.init)?);
        }
        Ok(())
    }

    /// The publisher, for what is sent outside the cycle (`send_copy`).
    pub fn publisher(&self) -> &Pub<T> {
        &self.publisher
    }
}

/// Drain a listener's pending events; returns how many there were.
pub fn drain(listener: &Listener) -> Result<u64, BusError> {
    listener
        .try_wait(|_| {})
        .map_err(|e| BusError::iox("try_wait", "listener", e))
}

/// Wait up to `timeout` for an event and drain the pending ones. A signal interrupting the
/// wait is not an error (the caller polls its termination flag).
pub fn wait_event(listener: &Listener, timeout: core::time::Duration) -> Result<(), BusError> {
    match listener.timed_wait(|_| {}, timeout) {
        Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
        Err(e) => Err(BusError::iox("timed_wait", "listener", e)),
    }
}

/// Hand-off without a kernel round trip where the peer is quick: poll `ready` (shared memory,
/// no syscall) for up to `spin_ns`, then block on `listener` for up to `timeout` and poll
/// once more. Returns what the last poll returned. A spin only pays while the peer runs on
/// the other CPU; on a host with more runnable processes than CPUs it takes the CPU from
/// the peer it waits for, so `spin_ns` is measured per deployment (docs/performance.md).
pub fn spin_then_wait<E: From<BusError>>(
    listener: &Listener,
    spin_ns: u64,
    timeout: core::time::Duration,
    mut ready: impl FnMut() -> Result<bool, E>,
) -> Result<bool, E> {
    if ready()? {
        return Ok(true);
    }
    if spin_ns > 0 {
        let until = hfpc_rt::monotonic_ns().saturating_add(spin_ns);
        loop {
            core::hint::spin_loop();
            if ready()? {
                return Ok(true);
            }
            if hfpc_rt::monotonic_ns() >= until {
                break;
            }
        }
    }
    wait_event(listener, timeout)?;
    ready()
}

/// Deliver the history to subscribers that connected since the last send (iceoryx2 does it
/// only on send otherwise).
pub fn update_connections<T: Debug + ZeroCopySend + Copy + 'static>(
    publisher: &Pub<T>,
) -> Result<(), BusError> {
    use iceoryx2::port::update_connections::UpdateConnections;
    publisher
        .update_connections()
        .map_err(|e| BusError::iox("update_connections", "publisher", e))
}

/// Notify the listeners of an event service.
pub fn notify(notifier: &Notifier) -> Result<(), BusError> {
    notifier
        .notify()
        .map(|_| ())
        .map_err(|e| BusError::iox("notify", "notifier", e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use hfpc_msgs::{MotorCommand, Role};

    /// Real iceoryx2 ports in this process: what is published arrives, a message built in
    /// the held sample arrives as built, and a publish with no sample held loans one.
    #[test]
    fn an_ahead_publisher_sends_what_it_is_given_and_what_was_built_in_place() {
        let prefix = format!("hfpc_ahead_{}_", std::process::id());
        let node = create_node("hfpc-test-ahead", Some(&prefix)).unwrap();
        let service = open_latest::<MotorCommand>(&node, "test/ahead/command").unwrap();
        let mut publisher = AheadPublisher::new(
            create_publisher(&service, Role::Controller).unwrap(),
            MotorCommand::zeroed(),
        )
        .unwrap();
        let subscriber = create_subscriber(&service).unwrap();
        let mut got = None;

        let mut m = MotorCommand::zeroed();
        m.answers_seq = 1;
        m.voltage_v[0] = 1.5;
        publisher.publish(&m).unwrap();
        assert_eq!(take_latest(&subscriber, &mut got).unwrap(), 1);
        assert_eq!(got, Some(m));

        // Nothing held (no reloan): the publish loans its own sample.
        assert!(!publisher.holds());
        m.answers_seq = 2;
        publisher.publish(&m).unwrap();
        assert_eq!(take_latest(&subscriber, &mut got).unwrap(), 1);
        assert_eq!(got.map(|c| c.answers_seq), Some(2));

        // Reloaned: the held sample starts from the initial value and is built in place.
        publisher.reloan().unwrap();
        let body = publisher.next_mut().unwrap();
        assert_eq!(*body, MotorCommand::zeroed());
        body.voltage_v[1] = -2.0;
        publisher.publish_with(|b| b.answers_seq = 3).unwrap();
        assert_eq!(take_latest(&subscriber, &mut got).unwrap(), 1);
        let c = got.unwrap();
        assert_eq!(
            (c.answers_seq, c.voltage_v[0], c.voltage_v[1]),
            (3, 0.0, -2.0)
        );
    }

    /// `take_latest` gives the newest sample: from a queue of one after several publications
    /// (the newest replaced the unread ones; one receive), and from a deeper queue by draining it.
    #[test]
    fn take_latest_gives_the_newest_sample() {
        let prefix = format!("hfpc_test_{}_latest", std::process::id());
        let node = create_node("hfpc-test-latest", Some(&prefix)).unwrap();
        let service = open_latest::<MotorCommand>(&node, "test/latest/command").unwrap();
        let publisher = create_publisher(&service, Role::Controller).unwrap();
        let one = create_subscriber(&service).unwrap();
        let deep = create_subscriber_with_buffer(&service, 4).unwrap();
        let mut got = None;
        assert_eq!(take_latest(&one, &mut got).unwrap(), 0);
        assert_eq!(got, None);
        for seq in 1..=3 {
            let mut m = MotorCommand::zeroed();
            m.answers_seq = seq;
            publish(&publisher, m).unwrap();
        }
        assert_eq!(take_latest(&one, &mut got).unwrap(), 1);
        assert_eq!(got.map(|c| c.answers_seq), Some(3));
        assert_eq!(take_latest(&one, &mut got).unwrap(), 0);
        assert_eq!(got.map(|c| c.answers_seq), Some(3));
        let mut drained = None;
        assert_eq!(take_latest(&deep, &mut drained).unwrap(), 3);
        assert_eq!(drained.map(|c| c.answers_seq), Some(3));
    }
}
