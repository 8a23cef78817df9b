//! What the robot's bridge takes from the wire, with two Zenoh sessions of this process on
//! loopback (peer mode, scouting off, explicit 127.0.0.1 endpoints) and a listener on the
//! robot's real `<root>/safety` event service: an e-stop is always forwarded, an enable only
//! with `allow_remote_commands`, anything else never; every request is counted.

use hfpc_bridge::{open_session, BridgeOptions, Exporter, KeySpace};
use hfpc_bus::safety::{SafetyEvents, SafetyRequest};
use hfpc_bus::{create_node, release_domain, ServiceNames};
use std::time::{Duration, Instant};
use zenoh::Wait;

const ROOT: &str = "hfpc/bridgetest";
const BOUND: Duration = Duration::from_secs(30);

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn prefix(tag: &str) -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    format!("hfpcz_{tag}_{}_{t}_", std::process::id())
}

/// The robot's session (listening) and a remote one (connecting), and an exporter.
fn setup(prefix: &str, allow: bool) -> (zenoh::Session, Exporter, zenoh::Session) {
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let robot = open_session(&BridgeOptions {
        listen: vec![ep.clone()],
        allow_remote_commands: allow,
        ..Default::default()
    })
    .unwrap();
    let opts = BridgeOptions {
        listen: vec![ep.clone()],
        allow_remote_commands: allow,
        ..Default::default()
    };
    let exporter = Exporter::start(&robot, ROOT, Some(prefix), &opts).unwrap();
    let remote = open_session(&BridgeOptions {
        connect: vec![ep],
        ..Default::default()
    })
    .unwrap();
    (robot, exporter, remote)
}

/// Put `payload` on `key` from the remote session once the robot's bridge subscribes to it.
fn put_when_matched(remote: &zenoh::Session, key: &str, payload: &[u8]) {
    let p = remote.declare_publisher(key.to_string()).wait().unwrap();
    let start = Instant::now();
    while !p.matching_status().wait().unwrap().matching() {
        assert!(
            start.elapsed() < BOUND,
            "the robot's bridge never matched {key}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    p.put(payload).wait().unwrap();
}

fn wait_requests(x: &Exporter, n: usize) -> hfpc_bridge::ExportReport {
    let start = Instant::now();
    loop {
        let r = x.report();
        if r.requests.len() >= n {
            return r;
        }
        assert!(start.elapsed() < BOUND, "{n} requests not seen: {r:?}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The requests the local bus saw, polled until `n` arrived or a short quiet time passed.
fn local_requests(events: &SafetyEvents, n: usize) -> Vec<SafetyRequest> {
    let mut got = Vec::new();
    let start = Instant::now();
    while got.len() < n && start.elapsed() < Duration::from_millis(500) {
        if let Some(r) = events.poll().unwrap() {
            got.push(r);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    got
}

fn run(allow: bool) -> (hfpc_bridge::ExportReport, Vec<SafetyRequest>) {
    let p = prefix(if allow { "allow" } else { "deny" });
    let node = create_node("hfpc-test-safety", Some(&p)).unwrap();
    let events = SafetyEvents::open(&node, &ServiceNames::new(ROOT)).unwrap();
    let (robot, exporter, remote) = setup(&p, allow);
    let keys = KeySpace::new(ROOT, "root").unwrap();
    let mut seen = Vec::new();
    put_when_matched(&remote, &keys.safety(), b"estop");
    wait_requests(&exporter, 1);
    seen.extend(local_requests(&events, 1));
    put_when_matched(&remote, &keys.safety(), b"enable");
    wait_requests(&exporter, 2);
    seen.extend(local_requests(&events, 1));
    put_when_matched(&remote, &keys.key("motor_command"), b"{}");
    put_when_matched(&remote, &keys.safety(), b"reboot");
    let report = wait_requests(&exporter, 4);
    seen.extend(local_requests(&events, 1));
    let stopped = exporter.stop().unwrap();
    assert_eq!(stopped.requests, report.requests);
    drop((remote, robot, events, node));
    let _ = release_domain(&p);
    (stopped, seen)
}

#[test]
fn by_default_only_the_estop_crosses() {
    let (r, seen) = run(false);
    assert_eq!(seen, [SafetyRequest::Estop]);
    assert_eq!(
        (r.estops_forwarded, r.enables_forwarded, r.refused),
        (1, 0, 3)
    );
    let what: Vec<(&str, bool)> = r
        .requests
        .iter()
        .map(|q| (q.request, q.forwarded))
        .collect();
    assert_eq!(
        what,
        [
            ("estop", true),
            ("enable", false),
            ("other", false),
            ("other", false)
        ]
    );
    assert_eq!(
        r.requests[1].reason,
        "bridge.allow_remote_commands is false"
    );
    assert!(r.requests[2].key.ends_with("/motor_command"));
}

#[test]
fn allow_remote_commands_forwards_the_enable_and_nothing_else() {
    let (r, seen) = run(true);
    assert_eq!(seen, [SafetyRequest::Estop, SafetyRequest::Enable]);
    assert_eq!(
        (r.estops_forwarded, r.enables_forwarded, r.refused),
        (1, 1, 2)
    );
}
