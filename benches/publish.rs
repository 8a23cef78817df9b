//! Publish benchmark: one publish of a `MotorCommand` (loan, initialise in place, send) and its
//! receive by a subscriber, on the bus's service type (`hfpc_bus::PooledIpc`) against iceoryx2's
//! plain `ipc::Service`, the same QoS ("latest value", `hfpc_bus::open_latest`) and the same
//! payload, in one process. `cargo bench --bench publish`.
//!
//! The two differ only in where iceoryx2 keeps the process-local handle it makes per loaned
//! sample: `ipc::Service` allocates it on the heap at the loan and frees it at the send,
//! `PooledIpc` takes it from the thread's free list. The bench counts the allocations of each
//! (a counting global allocator, this thread only) and times both call by call, alternated
//! (`time_each_interleaved`), in rounds on new nodes and services, so that a phase of the host
//! or a layout of the heap hits both alike. The figure is the ratio pooled ÷ plain per round.

mod common;

#[path = "../tests/support/counting_alloc.rs"]
#[allow(dead_code)]
mod counting_alloc;

use common::{time_each_interleaved, Percentiles};
use counting_alloc::count_allocations;
use hfpc_bus::{create_node, iceoryx_config, open_latest, open_latest_on, MotorCommand};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe;
use iceoryx2::service::Service;

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

const CALLS: usize = 50_000;
const ROUNDS: usize = 5;

/// A publisher and its subscriber of one service type.
struct Pair<S: Service> {
    publisher: Publisher<S, MotorCommand, ()>,
    subscriber: Subscriber<S, MotorCommand, ()>,
}

impl<S: Service> Pair<S> {
    /// A publisher and a "latest value" subscriber (buffer 1) of `service`.
    fn on(service: &publish_subscribe::PortFactory<S, MotorCommand, ()>) -> Self {
        Pair {
            publisher: service.publisher_builder().create().unwrap(),
            subscriber: service
                .subscriber_builder()
                .buffer_size(1)
                .create()
                .unwrap(),
        }
    }

    /// Loan, write in place, send; then receive it. Panics if it did not arrive (a bench on a
    /// broken path must not print a figure).
    fn round_trip(&self, k: usize) {
        let mut sample = self
            .publisher
            .loan_uninit()
            .unwrap_or_else(|e| panic!("loan: {e:?}"))
            .write_payload(MotorCommand::zeroed());
        sample.payload_mut().answers_seq = k as u64;
        sample.send().unwrap_or_else(|e| panic!("send: {e:?}"));
        let got = self
            .subscriber
            .receive()
            .unwrap_or_else(|e| panic!("receive: {e:?}"))
            .map(|s| s.answers_seq);
        assert_eq!(got, Some(k as u64), "the sample sent was received");
    }
}

fn plain_pair(node: &Node<ipc::Service>, name: &str) -> Pair<ipc::Service> {
    Pair::on(&open_latest_on::<_, MotorCommand>(node, name).unwrap())
}

fn pooled_pair(node: &hfpc_bus::IoxNode, name: &str) -> Pair<hfpc_bus::PooledIpc> {
    Pair::on(&open_latest::<MotorCommand>(node, name).unwrap())
}

fn row(what: &str, p: &Percentiles) {
    println!(
        "  {what:<32} p50 {:>6.3} µs  p99 {:>6.3} µs  mean {:>6.3} µs",
        p.p50, p.p99, p.mean
    );
}

fn main() {
    let prefix = format!("hfpc_bench_publish_{}_", std::process::id());
    let cfg = iceoryx_config(Some(&prefix)).unwrap();
    println!(
        "publish + receive of a MotorCommand ({} B), {CALLS} calls per round, alternated call by call",
        core::mem::size_of::<MotorCommand>()
    );
    let (mut p50_ratios, mut p99_ratios) = (Vec::new(), Vec::new());
    for round in 0..ROUNDS {
        let plain_node = NodeBuilder::new()
            .config(&cfg)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .unwrap();
        let pooled_node = create_node("hfpc-bench-publish", Some(&prefix)).unwrap();
        let plain = plain_pair(&plain_node, &format!("bench/publish/plain/{round}"));
        let pooled = pooled_pair(&pooled_node, &format!("bench/publish/pooled/{round}"));
        // Allocations per publish after the first (which may size lazily built state).
        plain.round_trip(0);
        pooled.round_trip(0);
        let plain_allocs = count_allocations(|| (1..=1000).for_each(|k| plain.round_trip(k)));
        let pooled_allocs = count_allocations(|| (1..=1000).for_each(|k| pooled.round_trip(k)));
        let (pooled_t, plain_t) =
            time_each_interleaved(CALLS, |k| pooled.round_trip(k), |k| plain.round_trip(k));
        println!("round {}:", round + 1);
        row(
            &format!("PooledIpc ({pooled_allocs} allocs/1000)"),
            &pooled_t,
        );
        row(
            &format!("ipc::Service ({plain_allocs} allocs/1000)"),
            &plain_t,
        );
        let (r50, r99) = (pooled_t.p50 / plain_t.p50, pooled_t.p99 / plain_t.p99);
        println!("  pooled ÷ plain                   p50 {r50:.2}  p99 {r99:.2}");
        p50_ratios.push(r50);
        p99_ratios.push(r99);
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "median over {ROUNDS} rounds, pooled ÷ plain: p50 {:.2}, p99 {:.2}",
        median(p50_ratios),
        median(p99_ratios)
    );
}
