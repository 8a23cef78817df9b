//! The bare pipeline: a baseline shaped like the deployment's real-time pipeline, with no
//! control work, so that hfpc's sample→command latency divided by this one isolates what hfpc
//! adds (its physics, law, validation, bookkeeping) to what the machine and iceoryx2 cost.
//!
//! Two processes, the sizes of the services' messages, the services' scheduling
//! ([`hfpc_rt::sched::apply`] with `runtime.plant` for A and `runtime.controller` for B):
//!
//! - **A** (plant-shaped) sleeps on its own absolute `CLOCK_MONOTONIC` grid t_k = t0 + kT,
//!   publishes a 288 B sample (the size of JointState + ForceSensor) stamped with the
//!   scheduled t_k, sleeps to its latch instant t_k + d (d = `runtime.realtime_actuation_delay_s`)
//!   and takes the newest reply: a reply that does not answer sample k is a latch miss (the
//!   plant's missed command), excused when A itself was more than T late (a host stall within
//!   `runtime.host_stall_ride_through_s`, [`hfpc_rt::stall`], as the plant).
//! - **B** (controller-shaped), in one of two shapes:
//!   - *time-triggered*: B wakes on its own absolute timer at t_k + offset, takes the newest
//!     sample (a short bounded spin if sample k is not there yet) and publishes a 112 B reply
//!     (the size of MotorCommand). No event wakeup on the critical path.
//!   - *event-driven*: A also notifies an iceoryx2 event after publishing; B blocks on the
//!     listener, takes the newest sample and replies (today's controller shape).
//!
//! Figures: B's sample→command latency from the scheduled t_k (the reply's send instant − t_k,
//! the controller's `sample_to_command_ns`), A's latch misses, both processes' wakeup latency,
//! B's samples not there within its spin and its replies sent after t_k + d.
//!
//! Both children start on a common t0 chosen by the parent once both are set up, scheduled and
//! connected (each prints `ready`, then reads t0 from its stdin).

use super::bus::{bare_event, bare_service, iox, Reply, Request};
use super::{exe, init_child_logging, unique_prefix, BenchError, Dist};
use hfpc_bus::{create_node, Listener, Notifier, Pub, PubSub, Sub};
use hfpc_config::Config;
use hfpc_rt::{monotonic_ns, s_to_ns, sleep_until_ns, DeadlineMonitor};
use hfpc_services::run_periods;
use iceoryx2::prelude::PortFactory;
use serde::{Deserialize, Serialize};
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::Duration;

/// Sample instant t0 after both children are ready (ns): their first wakeups are not startup.
const START_LEAD_NS: u64 = 50_000_000;
/// Give up waiting for the peer after this long (ns).
const PEER_TIMEOUT_NS: u64 = 10_000_000_000;
/// The event-driven B's wait slice.
const POLL: Duration = Duration::from_millis(50);
/// Default B offset within the period (ns) when the configuration has none: past A's
/// wakeup latency p99 on this machine (33–45 µs, docs/performance.md) plus its publish.
pub const DEFAULT_OFFSET_NS: u64 = 100_000;
/// Default bound of B's spin for a sample not there at its wakeup (ns).
pub const DEFAULT_SPIN_NS: u64 = 200_000;

const A2B: &str = "hfpc-bench/pipe/sample";
const B2A: &str = "hfpc-bench/pipe/command";

/// How B wakes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Shape {
    /// On its own absolute timer at t_k + offset.
    TimeTriggered,
    /// On A's sample event.
    EventDriven,
}

impl Shape {
    /// Command-line and JSON name.
    pub fn name(self) -> &'static str {
        match self {
            Shape::TimeTriggered => "time-triggered",
            Shape::EventDriven => "event-driven",
        }
    }
}

impl std::str::FromStr for Shape {
    type Err = String;
    fn from_str(s: &str) -> Result<Shape, String> {
        match s {
            "time-triggered" => Ok(Shape::TimeTriggered),
            "event-driven" => Ok(Shape::EventDriven),
            _ => Err(format!(
                "`{s}` is not a pipeline shape (time-triggered | event-driven)"
            )),
        }
    }
}

/// Which process of the chain.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    /// The plant-shaped end (samples, latches).
    A,
    /// The controller-shaped end (replies).
    B,
}

impl std::str::FromStr for End {
    type Err = String;
    fn from_str(s: &str) -> Result<End, String> {
        match s {
            "a" => Ok(End::A),
            "b" => Ok(End::B),
            _ => Err(format!("`{s}` is not a pipeline end (a | b)")),
        }
    }
}

/// One child's part of a run.
#[derive(Debug, Clone)]
pub struct PipeChildSpec {
    /// Which end.
    pub end: End,
    /// How B wakes.
    pub shape: Shape,
    /// iceoryx2 prefix of the run.
    pub prefix: String,
    /// Length (s): N = duration / T periods, samples k = 0 … N.
    pub duration_s: f64,
    /// B's wakeup offset after t_k (ns).
    pub offset_ns: u64,
    /// Bound of B's spin for a sample not there yet (ns).
    pub spin_ns: u64,
}

/// What A measured.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct EndA {
    /// Samples published (N + 1).
    pub cycles: u64,
    /// Wakeup latency at t_k (ns).
    pub wakeup_latency_ns: Dist,
    /// Replies that did not answer their sample at t_k + d (host stalls within the bound
    /// excused, as the plant's missed commands).
    pub latch_misses: u64,
    /// Latch misses in periods A itself served late (a host stall), not counted above.
    pub latch_misses_excused: u64,
    /// Wakeups more than T late.
    pub overruns: u64,
    /// Host stalls A saw in its own lateness.
    pub host_stalls: u64,
    /// Longest (ns).
    pub longest_host_stall_ns: u64,
}

/// What B measured.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct EndB {
    /// Replies sent.
    pub replies: u64,
    /// Sample→command latency from the scheduled t_k (ns).
    pub sample_to_command_ns: Dist,
    /// Wakeup latency: behind t_k + offset (time-triggered), behind the sample's publication
    /// (event-driven) (ns).
    pub wakeup_latency_ns: Dist,
    /// Time-triggered: wakeups where sample k was not there (a spin followed).
    pub spun: u64,
    /// Time-triggered: samples not there within the spin (no reply for that period).
    pub sample_late: u64,
    /// Replies sent after the latch instant t_k + d.
    pub late_replies: u64,
    /// Instants B did not serve: skipped after waking more than T late (it answers the newest
    /// grid instant), or whose sample it had answered already.
    pub skipped_periods: u64,
}

/// A finished run of the bare pipeline.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PipeResult {
    /// How B woke.
    pub shape: Shape,
    /// B's offset (ns; time-triggered only).
    pub offset_ns: u64,
    /// The latch delay d (ns).
    pub latch_ns: u64,
    /// The plant-shaped end.
    pub a: EndA,
    /// The controller-shaped end.
    pub b: EndB,
}

struct Ports {
    sample_pub: Option<Pub<Request>>,
    sample_sub: Option<Sub<Request>>,
    reply_pub: Option<Pub<Reply>>,
    reply_sub: Option<Sub<Reply>>,
    notifier: Option<Notifier>,
    listener: Option<Listener>,
    samples: PubSub<Request>,
    replies: PubSub<Reply>,
}

fn ports(node: &hfpc_bus::IoxNode, end: End) -> Result<Ports, BenchError> {
    let samples = bare_service::<Request>(node, A2B)?;
    let replies = bare_service::<Reply>(node, B2A)?;
    let event = bare_event(node, A2B)?;
    let mut p = Ports {
        sample_pub: None,
        sample_sub: None,
        reply_pub: None,
        reply_sub: None,
        notifier: None,
        listener: None,
        samples,
        replies,
    };
    match end {
        End::A => {
            p.reply_sub = Some(
                p.replies
                    .subscriber_builder()
                    .create()
                    .map_err(|e| iox("create subscriber", B2A, e))?,
            );
            p.sample_pub = Some(
                p.samples
                    .publisher_builder()
                    .create()
                    .map_err(|e| iox("create publisher", A2B, e))?,
            );
            p.notifier = Some(
                event
                    .notifier_builder()
                    .create()
                    .map_err(|e| iox("create notifier", A2B, e))?,
            );
        }
        End::B => {
            p.sample_sub = Some(
                p.samples
                    .subscriber_builder()
                    .create()
                    .map_err(|e| iox("create subscriber", A2B, e))?,
            );
            p.listener = Some(
                event
                    .listener_builder()
                    .create()
                    .map_err(|e| iox("create listener", A2B, e))?,
            );
            p.reply_pub = Some(
                p.replies
                    .publisher_builder()
                    .create()
                    .map_err(|e| iox("create publisher", B2A, e))?,
            );
        }
    }
    Ok(p)
}

fn word(b: &[u8], i: usize) -> u64 {
    let mut w = [0_u8; 8];
    w.copy_from_slice(&b[8 * i..8 * i + 8]);
    u64::from_le_bytes(w)
}

fn put(b: &mut [u8], i: usize, v: u64) {
    b[8 * i..8 * i + 8].copy_from_slice(&v.to_le_bytes());
}

/// The newest message of a "latest value" subscriber (words 0 and 1), if any arrived.
fn newest<const N: usize>(sub: &Sub<[u8; N]>, name: &str) -> Result<Option<(u64, u64)>, BenchError>
where
    [u8; N]: core::fmt::Debug + iceoryx2::prelude::ZeroCopySend,
{
    let mut out = None;
    while let Some(s) = sub.receive().map_err(|e| iox("receive", name, e))? {
        let p: &[u8; N] = s.payload();
        out = Some((word(p, 0), word(p, 1)));
    }
    Ok(out)
}

/// Entry point of `hfpc bench pipe`: set up, print `ready`, read t0 from stdin, run, print
/// one JSON line ([`EndA`] or [`EndB`]).
pub fn child_main(cfg: &Config, spec: &PipeChildSpec) -> Result<(), BenchError> {
    init_child_logging();
    let node = create_node(
        &format!("hfpc-bench-pipe-{}", std::process::id()),
        Some(spec.prefix.as_str()),
    )?;
    let p = ports(&node, spec.end)?;
    let (sched, role, key) = match spec.end {
        End::A => (&cfg.runtime.plant, "bench-pipe-a", "runtime.plant"),
        End::B => (
            &cfg.runtime.controller,
            "bench-pipe-b",
            "runtime.controller",
        ),
    };
    hfpc_rt::sched::apply(sched, role, key);
    // Connected both ways before the grid starts.
    let start = monotonic_ns();
    loop {
        let connected = match spec.end {
            End::A => p.replies.dynamic_config().number_of_publishers() > 0,
            End::B => p.samples.dynamic_config().number_of_publishers() > 0,
        };
        if connected {
            break;
        }
        if monotonic_ns() - start > PEER_TIMEOUT_NS {
            return Err(BenchError::Child("bare pipeline: no peer for 10 s".into()));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let mut out = std::io::stdout();
    writeln!(out, "ready").map_err(|e| BenchError::Io(e.to_string()))?;
    out.flush().map_err(|e| BenchError::Io(e.to_string()))?;
    let mut line = String::new();
    std::io::stdin()
        .read_line(&mut line)
        .map_err(|e| BenchError::Io(e.to_string()))?;
    let t0: u64 = line
        .trim()
        .parse()
        .map_err(|e| BenchError::Child(format!("bare pipeline: bad t0 `{}`: {e}", line.trim())))?;
    let period_ns = s_to_ns(cfg.controller.period_s);
    let latch_ns = s_to_ns(cfg.runtime.realtime_actuation_delay_s);
    let bound_ns = s_to_ns(cfg.runtime.host_stall_ride_through_s);
    let periods = run_periods(spec.duration_s, cfg.controller.period_s);
    let grid = Grid {
        t0,
        period_ns,
        latch_ns,
        bound_ns,
        periods,
    };
    let json = match spec.end {
        End::A => serde_json::to_string(&run_a(&p, &grid, spec.shape)?),
        End::B => serde_json::to_string(&match spec.shape {
            Shape::TimeTriggered => run_b_timed(&p, &grid, spec.offset_ns, spec.spin_ns)?,
            Shape::EventDriven => run_b_event(&p, &grid)?,
        }),
    }
    .map_err(|e| BenchError::Io(e.to_string()))?;
    println!("{json}");
    Ok(())
}

/// The common schedule of both ends.
#[derive(Debug, Clone, Copy)]
struct Grid {
    t0: u64,
    period_ns: u64,
    latch_ns: u64,
    bound_ns: u64,
    periods: u64,
}

impl Grid {
    fn t(&self, k: u64) -> u64 {
        self.t0 + k * self.period_ns
    }
}

fn run_a(p: &Ports, g: &Grid, shape: Shape) -> Result<EndA, BenchError> {
    let (Some(publisher), Some(sub), Some(notifier)) = (&p.sample_pub, &p.reply_sub, &p.notifier)
    else {
        return Err(BenchError::Child("bare pipeline A: ports missing".into()));
    };
    let mut mon = DeadlineMonitor::with_ride_through(g.period_ns, g.bound_ns);
    let mut sample: Request = [0; super::bus::REQUEST_BYTES];
    let mut answered = 0_u64;
    let mut excused_misses = 0_u64;
    for k in 0..=g.periods {
        let t_k = g.t(k);
        sleep_until_ns(t_k);
        let lat = monotonic_ns().saturating_sub(t_k);
        mon.wakeup(lat);
        let at_sample = mon.stalls.observe(lat);
        let seq = k + 1;
        put(&mut sample, 0, seq);
        put(&mut sample, 1, t_k);
        publisher
            .send_copy(sample)
            .map_err(|e| iox("send", A2B, e))?;
        if shape == Shape::EventDriven {
            notifier.notify().map_err(|e| iox("notify", A2B, e))?;
        }
        let latch = t_k + g.latch_ns;
        sleep_until_ns(latch);
        let at_latch = mon.stalls.observe(monotonic_ns().saturating_sub(latch));
        if let Some((s, _)) = newest(sub, B2A)? {
            answered = answered.max(s);
        }
        if answered == seq {
            mon.met();
        } else if at_sample.excused() || at_latch.excused() {
            excused_misses += 1;
        } else {
            mon.missed();
        }
    }
    Ok(EndA {
        cycles: mon.cycles,
        wakeup_latency_ns: Dist::of(&mon.wakeup_latency),
        latch_misses: mon.deadline_misses,
        latch_misses_excused: excused_misses,
        overruns: mon.overruns,
        host_stalls: mon.stalls.host_stalls,
        longest_host_stall_ns: mon.stalls.longest_ns,
    })
}

struct BState {
    mon: DeadlineMonitor,
    reply: Reply,
    replies: u64,
    late: u64,
}

impl BState {
    fn new(g: &Grid) -> BState {
        BState {
            mon: DeadlineMonitor::new(g.period_ns),
            reply: [0; super::bus::REPLY_BYTES],
            replies: 0,
            late: 0,
        }
    }

    /// Answer sample `seq` stamped `t_k`.
    fn reply(&mut self, p: &Pub<Reply>, g: &Grid, seq: u64, t_k: u64) -> Result<(), BenchError> {
        let now = monotonic_ns();
        put(&mut self.reply, 0, seq);
        put(&mut self.reply, 1, now);
        p.send_copy(self.reply).map_err(|e| iox("send", B2A, e))?;
        self.mon.sample_to_command(now.saturating_sub(t_k));
        self.replies += 1;
        if now > t_k + g.latch_ns {
            self.late += 1;
        }
        Ok(())
    }

    fn finish(self, spun: u64, sample_late: u64, skipped: u64) -> EndB {
        EndB {
            replies: self.replies,
            sample_to_command_ns: Dist::of(&self.mon.sample_to_command),
            wakeup_latency_ns: Dist::of(&self.mon.wakeup_latency),
            spun,
            sample_late,
            late_replies: self.late,
            skipped_periods: skipped,
        }
    }
}

fn run_b_timed(p: &Ports, g: &Grid, offset_ns: u64, spin_ns: u64) -> Result<EndB, BenchError> {
    let (Some(sub), Some(publisher)) = (&p.sample_sub, &p.reply_pub) else {
        return Err(BenchError::Child("bare pipeline B: ports missing".into()));
    };
    let mut st = BState::new(g);
    let (mut spun, mut sample_late, mut skipped) = (0, 0, 0);
    let mut newest_seen: Option<(u64, u64)> = None;
    let mut answered = 0_u64;
    let mut k = 0_u64;
    while k <= g.periods {
        let wake_at = g.t(k) + offset_ns;
        sleep_until_ns(wake_at);
        let woke = monotonic_ns();
        let lat = woke.saturating_sub(wake_at);
        st.mon.wakeup(lat);
        if lat > g.period_ns {
            // Woke past later instants (a host stall): serve the newest one, as a controller
            // on its own timer would.
            let behind = (lat / g.period_ns).min(g.periods - k);
            skipped += behind;
            k += behind;
        }
        let seq = k + 1;
        if answered >= seq {
            // Answered already: late by less than T, B found this instant's sample at the
            // previous wakeup.
            skipped += 1;
            k += 1;
            continue;
        }
        if let Some(s) = newest(sub, A2B)? {
            newest_seen = Some(s);
        }
        if newest_seen.map(|s| s.0) < Some(seq) {
            spun += 1;
            let until = woke + spin_ns;
            while monotonic_ns() < until {
                core::hint::spin_loop();
                if let Some(s) = newest(sub, A2B)? {
                    newest_seen = Some(s);
                    if s.0 >= seq {
                        break;
                    }
                }
            }
        }
        match newest_seen {
            Some((s, t_k)) if s >= seq => {
                st.reply(publisher, g, s, t_k)?;
                answered = s;
            }
            _ => sample_late += 1,
        }
        k += 1;
    }
    Ok(st.finish(spun, sample_late, skipped))
}

fn run_b_event(p: &Ports, g: &Grid) -> Result<EndB, BenchError> {
    let (Some(sub), Some(publisher), Some(listener)) = (&p.sample_sub, &p.reply_pub, &p.listener)
    else {
        return Err(BenchError::Child("bare pipeline B: ports missing".into()));
    };
    let mut st = BState::new(g);
    let last_seq = g.periods + 1;
    let mut answered = 0_u64;
    let give_up = g.t(g.periods) + PEER_TIMEOUT_NS;
    while answered < last_seq {
        listener
            .timed_wait(|_| {}, POLL)
            .map_err(|e| iox("timed_wait", A2B, e))?;
        if let Some((s, t_k)) = newest(sub, A2B)? {
            if s > answered {
                // Woke behind the sample's publication instant ≈ t_k (A publishes right
                // after its wakeup).
                st.mon.wakeup(monotonic_ns().saturating_sub(t_k));
                st.reply(publisher, g, s, t_k)?;
                answered = s;
            }
        }
        if monotonic_ns() > give_up {
            break;
        }
    }
    Ok(st.finish(0, 0, 0))
}

/// Sizes and shape of one parent-side run.
#[derive(Debug, Clone)]
pub struct PipeSpec {
    /// How B wakes.
    pub shape: Shape,
    /// Length (s).
    pub duration_s: f64,
    /// B's offset after t_k (ns).
    pub offset_ns: u64,
    /// B's spin bound (ns).
    pub spin_ns: u64,
}

struct Kid {
    child: Child,
    stdin: Option<ChildStdin>,
    stdout: BufReader<ChildStdout>,
}

fn spawn(
    config: &Path,
    sets: &[String],
    end: &str,
    prefix: &str,
    spec: &PipeSpec,
) -> Result<Kid, BenchError> {
    let mut cmd = Command::new(exe()?);
    cmd.args(["bench", "pipe", "--config"]).arg(config);
    for s in sets {
        cmd.arg("--set").arg(s);
    }
    cmd.args([
        "--end",
        end,
        "--shape",
        spec.shape.name(),
        "--prefix",
        prefix,
    ])
    .arg("--duration")
    .arg(format!("{}", spec.duration_s))
    .arg("--offset-ns")
    .arg(spec.offset_ns.to_string())
    .arg("--spin-ns")
    .arg(spec.spin_ns.to_string())
    .stdin(Stdio::piped())
    .stdout(Stdio::piped());
    let mut child = cmd
        .spawn()
        .map_err(|e| BenchError::Child(format!("cannot start a pipeline end: {e}")))?;
    let stdin = child.stdin.take();
    let stdout = child
        .stdout
        .take()
        .ok_or_else(|| BenchError::Child("pipeline end: no stdout".into()))?;
    Ok(Kid {
        child,
        stdin,
        stdout: BufReader::new(stdout),
    })
}

impl Kid {
    fn expect_ready(&mut self, what: &str) -> Result<(), BenchError> {
        let mut line = String::new();
        self.stdout
            .read_line(&mut line)
            .map_err(|e| BenchError::Child(format!("pipeline {what}: {e}")))?;
        if line.trim() != "ready" {
            return Err(BenchError::Child(format!(
                "pipeline {what} did not get ready (printed `{}`)",
                line.trim()
            )));
        }
        Ok(())
    }
    fn start(&mut self, t0: u64, what: &str) -> Result<(), BenchError> {
        let mut stdin = self
            .stdin
            .take()
            .ok_or_else(|| BenchError::Child(format!("pipeline {what}: no stdin")))?;
        writeln!(stdin, "{t0}").map_err(|e| BenchError::Child(format!("pipeline {what}: {e}")))
    }
    fn result<T: serde::de::DeserializeOwned>(mut self, what: &str) -> Result<T, BenchError> {
        let mut rest = String::new();
        std::io::Read::read_to_string(&mut self.stdout, &mut rest)
            .map_err(|e| BenchError::Child(format!("pipeline {what}: {e}")))?;
        let status = self
            .child
            .wait()
            .map_err(|e| BenchError::Child(format!("pipeline {what}: {e}")))?;
        if !status.success() {
            return Err(BenchError::Child(format!(
                "pipeline {what} failed ({status})"
            )));
        }
        let v = super::parse_child_json(&format!("pipeline {what}"), rest.as_bytes())?;
        serde_json::from_value(v)
            .map_err(|e| BenchError::Child(format!("pipeline {what} output: {e}")))
    }
    fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// One run of the bare pipeline: two fresh processes in their own iceoryx2 prefix.
pub fn run(config: &Path, sets: &[String], spec: &PipeSpec) -> Result<PipeResult, BenchError> {
    let cfg = Config::load(config, sets).map_err(|e| BenchError::Config(e.to_string()))?;
    let prefix = unique_prefix("pipe");
    let mut b = spawn(config, sets, "b", &prefix, spec)?;
    let mut a = match spawn(config, sets, "a", &prefix, spec) {
        Ok(a) => a,
        Err(e) => {
            b.kill();
            return Err(e);
        }
    };
    let started = (|| {
        a.expect_ready("A")?;
        b.expect_ready("B")?;
        let t0 = monotonic_ns() + START_LEAD_NS;
        b.start(t0, "B")?;
        a.start(t0, "A")
    })();
    if let Err(e) = started {
        a.kill();
        b.kill();
        return Err(e);
    }
    let ra: Result<EndA, _> = a.result("A");
    let rb: Result<EndB, _> = b.result("B");
    Ok(PipeResult {
        shape: spec.shape,
        offset_ns: if spec.shape == Shape::TimeTriggered {
            spec.offset_ns
        } else {
            0
        },
        latch_ns: s_to_ns(cfg.runtime.realtime_actuation_delay_s),
        a: ra?,
        b: rb?,
    })
}
