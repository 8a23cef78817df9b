//! When the controller runs: one loop, two clocks (docs/bus.md "Timing contract").
//!
//! The control loop is written once against [`Schedule`]: "wait for the input of the next
//! period", "how late am I behind my own schedule", "by when must the command be out". Two
//! implementations answer these questions:
//!
//! - [`TimeTriggered`] (real time): the controller wakes on its own absolute `CLOCK_MONOTONIC`
//!   deadline at t_k + offset, t_k = the plant's scheduled sampling instant (the plant stamps
//!   every sample with its grid instant, never the instant it ran, so the grid is read off any
//!   sample), takes the newest sample from shared memory and, if sample k is not there yet,
//!   busy-polls for `runtime.controller_spin_s`, then polls in short sleeps until the last
//!   instant from which its command can still make the latch t_k + d (d less a reserve of
//!   twice the recent cycle cost plus [`MIN_RESERVE_NS`]), and only then treats it as
//!   missing: a sample that is late but still answerable in time is answered. No event
//!   wakeup on the path sample → command: the wakeup is a timer's, as the plant's and the
//!   probe's. The grid follows every sample taken, so it re-anchors by itself after a host
//!   stall (the plant keeps its grid and catches up) and after a plant restart (a new t0).
//!   Without a grid (before the first sample, plant absent) it polls every T/4.
//! - [`Lockstep`] (simulated time): the input of period k is sample k (and the estimate
//!   answering k − 1); both are awaited — a short poll of shared memory, then the event — and
//!   no wall clock enters the computation.

use super::POLL;
use hfpc_bus::{spin_then_wait, take_latest, BusError, Header, JointState, Listener, Sub};
use hfpc_rt::{monotonic_ns, sleep_until_ns};

/// Least time kept between giving up on a late sample and the latch instant t_k + d, beyond
/// twice the recent cycle cost: a sleep's wakeup latency (p99 tens of µs on the test host,
/// docs/runtime.md) and the publication itself.
pub const MIN_RESERVE_NS: u64 = 50_000;

/// What the schedule found for the period the controller woke for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// A sample not seen before is in `latest` (the newest one).
    Input,
    /// Sample `seq`, due this period, was not there by the end of its bounded wait.
    Missing {
        /// The missing sample's sequence number.
        seq: u64,
    },
    /// No period was due (no grid yet, or a poll slice ended): the loop polls its flags.
    Idle,
}

/// The controller's clock and schedule.
pub trait Schedule {
    /// Wait for the input of the next period; the newest sample received lands in `latest`.
    fn wait_input(
        &mut self,
        js_sub: &Sub<JointState>,
        latest: &mut Option<JointState>,
    ) -> Result<Wake, BusError>;

    /// Lateness (ns) of the last wakeup behind the instant this schedule set for it, or of the
    /// end of its wait for the sample behind the bound it set for that wait, whichever is
    /// more: more than T means the controller itself was not running (a host stall). 0
    /// without a schedule of instants (simulated time, no grid yet).
    fn own_late_ns(&self) -> u64;

    /// Wakeup latency of the cycle answering `sample`, taken at `taken_ns`: the timer's
    /// (woke − scheduled wakeup) when the controller wakes by its clock, the hand-off's
    /// (taken − published) when it wakes on its input.
    fn wakeup_latency_ns(&self, sample: &Header, taken_ns: u64) -> u64;

    /// When the input of this period was taken from shared memory (this host's clock), None
    /// when the schedule does not know. A sample's age is judged at that instant: a stop of the
    /// controller after it (the host stopping it mid-cycle) makes the command late, a miss
    /// the plant counts, not the sample stale.
    fn input_taken_ns(&self) -> Option<u64> {
        None
    }

    /// `now_ns` on the clock of the samples' stamps, when this process can read that clock
    /// (`CLOCK_MONOTONIC`, one host); None for simulated stamps, which have no "now" here.
    fn stamp_clock_ns(&self, now_ns: u64) -> Option<u64>;

    /// The instant the command answering `sample` must be published by (its latch instant
    /// t_k + d), None when the plant waits for it (simulated time).
    fn command_deadline_ns(&self, sample: &Header) -> Option<u64>;

    /// True when the estimate answering the previous period is an input of this period
    /// (simulated time: the three processes must compute what `hfpc simulate` does); false
    /// when the newest estimate is taken as it is (real time).
    fn estimate_is_input(&self) -> bool;

    /// Wait (bounded by a poll slice) until `ready` (a poll of the estimate) is true.
    fn wait_estimate(
        &mut self,
        ready: &mut dyn FnMut() -> Result<bool, BusError>,
    ) -> Result<bool, BusError>;

    /// Follow the plant's grid from the sample just accepted.
    fn follow(&mut self, sample: &Header);

    /// Forget the grid (the plant is absent, or the run is over).
    fn lose_grid(&mut self);

    /// The cost of the cycle just done (sample taken → outputs out), which bounds how long a
    /// late sample may still be waited for. Nothing to bound in simulated time.
    fn cycle_done(&mut self, _exec_ns: u64) {}
}

/// Real time: the controller's own absolute timer at t_k + offset (module doc).
#[derive(Debug)]
pub struct TimeTriggered {
    period_ns: u64,
    offset_ns: u64,
    spin_ns: u64,
    /// d: the plant latches the command answering sample k at t_k + d.
    latch_ns: u64,
    /// The last sample followed: (seq, its scheduled instant t_k).
    anchor: Option<(u64, u64)>,
    /// The sample the next wakeup is for.
    due: u64,
    /// The wakeup instant of the last wait (0 = none, polling).
    woke_for_ns: u64,
    late_ns: u64,
    /// How far past its bound the last wait for a sample ended (0 when in time).
    overrun_ns: u64,
    /// When the last wait for a sample ended (the sample taken).
    taken_ns: u64,
    /// Recent cycle cost: the running mean of the cycles' execution times (sample taken →
    /// outputs out), over the cycles that were not preempted past their window.
    cycle_ns: u64,
}

impl TimeTriggered {
    /// A schedule for the period `period_ns`, waking `offset_ns` after each t_k, polling
    /// `spin_ns` at most for a sample not there yet; the plant latches at t_k + `latch_ns`.
    pub fn new(period_ns: u64, offset_ns: u64, spin_ns: u64, latch_ns: u64) -> Self {
        TimeTriggered {
            period_ns: period_ns.max(1),
            offset_ns,
            spin_ns,
            latch_ns,
            anchor: None,
            due: 0,
            woke_for_ns: 0,
            late_ns: 0,
            overrun_ns: 0,
            taken_ns: 0,
            cycle_ns: 0,
        }
    }

    /// The last instant at which sample `seq` may still be taken on the grid of `anchor`: its
    /// command must be out by t_seq + d, and the cycle needs its recent cost, twice, plus
    /// [`MIN_RESERVE_NS`] before that. Never before the end of the busy poll (`at + spin`).
    fn give_up_at(&self, anchor: (u64, u64), seq: u64, at: u64) -> u64 {
        let reserve = self
            .cycle_ns
            .saturating_mul(2)
            .saturating_add(MIN_RESERVE_NS);
        self.instant(anchor, seq)
            .saturating_add(self.latch_ns)
            .saturating_sub(reserve)
            .max(at.saturating_add(self.spin_ns))
    }

    /// The scheduled instant t_seq of sample `seq` on the grid of `anchor` (seq, t).
    fn instant(&self, (seq_a, stamp_a): (u64, u64), seq: u64) -> u64 {
        stamp_a.saturating_add(seq.saturating_sub(seq_a).saturating_mul(self.period_ns))
    }

    /// Wakeup instant for sample `seq` on the grid of `anchor`: t_seq + offset.
    fn wake_at(&self, anchor: (u64, u64), seq: u64) -> u64 {
        self.instant(anchor, seq).saturating_add(self.offset_ns)
    }

    /// Take what is new; true when it is the due sample (or a newer one), or a sample of a
    /// restarted plant (numbered at or below the one followed).
    fn poll(
        &self,
        js_sub: &Sub<JointState>,
        latest: &mut Option<JointState>,
        received: &mut bool,
        anchor_seq: u64,
    ) -> Result<bool, BusError> {
        if take_latest(js_sub, latest)? == 0 {
            return Ok(false);
        }
        *received = true;
        let seq = latest.map_or(0, |j| j.header.seq);
        Ok(seq >= self.due || seq <= anchor_seq)
    }
}

impl Schedule for TimeTriggered {
    fn wait_input(
        &mut self,
        js_sub: &Sub<JointState>,
        latest: &mut Option<JointState>,
    ) -> Result<Wake, BusError> {
        let Some(anchor) = self.anchor else {
            // No grid: poll shared memory every T/4 until a sample comes.
            self.woke_for_ns = 0;
            self.late_ns = 0;
            self.overrun_ns = 0;
            // The taken instant is read after the take: a sample published while this
            // process was preempted between a clock read and the take would otherwise look
            // stamped after it was taken ("in the future" by the length of the preemption).
            let took = take_latest(js_sub, latest)?;
            self.taken_ns = monotonic_ns();
            if took > 0 {
                return Ok(Wake::Input);
            }
            sleep_until_ns(monotonic_ns().saturating_add(self.period_ns / 4));
            let took = take_latest(js_sub, latest)?;
            self.taken_ns = monotonic_ns();
            return Ok(if took > 0 { Wake::Input } else { Wake::Idle });
        };
        let mut at = self.wake_at(anchor, self.due);
        let now = monotonic_ns();
        if now > at.saturating_add(self.period_ns) {
            // Behind the grid before sleeping (a cycle that ended late, a late sample taken):
            // the period due is the one whose wakeup instant passed last. Not lateness of
            // this wakeup: the schedule is set now.
            self.due = self.due.saturating_add((now - at) / self.period_ns);
            at = self.wake_at(anchor, self.due);
        }
        let set = at.max(now);
        sleep_until_ns(set);
        let woke = monotonic_ns();
        self.late_ns = woke.saturating_sub(set);
        if self.late_ns > self.period_ns {
            // Woke more than a period late (a host stall): skip to the period due now; the
            // ones between are the stall's.
            self.due = self.due.saturating_add((woke - at) / self.period_ns);
            at = self.wake_at(anchor, self.due);
        }
        self.woke_for_ns = set;
        let mut received = false;
        let spin_until = at.saturating_add(self.spin_ns);
        let give_up = self.give_up_at(anchor, self.due, at);
        // The slice of the sleeping polls: short against d, long against a timer wakeup.
        let slice_ns = (self.period_ns / 40).max(1);
        loop {
            let found = self.poll(js_sub, latest, &mut received, anchor.0)?;
            let now = monotonic_ns();
            // Past the instant this wait was bounded by: the controller was not running (a
            // stop of the host during the wait) — its own lateness, as a late timer wakeup.
            self.overrun_ns = now.saturating_sub(give_up);
            self.taken_ns = now;
            if found {
                return Ok(Wake::Input);
            }
            if now >= give_up {
                break;
            }
            if now < spin_until {
                core::hint::spin_loop();
            } else {
                // Past the busy poll the CPU goes to the others (the plant may share it).
                sleep_until_ns(now.saturating_add(slice_ns).min(give_up));
            }
        }
        if received {
            // A late sample (older than the due one) came: answered now, it is the newest.
            return Ok(Wake::Input);
        }
        let seq = self.due;
        self.due = self.due.saturating_add(1);
        Ok(Wake::Missing { seq })
    }

    fn own_late_ns(&self) -> u64 {
        self.late_ns.max(self.overrun_ns)
    }

    fn wakeup_latency_ns(&self, sample: &Header, taken_ns: u64) -> u64 {
        if self.woke_for_ns == 0 {
            // Found by polling without a grid: the sample's age when taken.
            return taken_ns.saturating_sub(sample.sent_ns);
        }
        self.late_ns
    }

    fn input_taken_ns(&self) -> Option<u64> {
        Some(self.taken_ns)
    }

    fn stamp_clock_ns(&self, now_ns: u64) -> Option<u64> {
        Some(now_ns)
    }

    fn command_deadline_ns(&self, sample: &Header) -> Option<u64> {
        Some(sample.stamp_ns.saturating_add(self.latch_ns))
    }

    fn estimate_is_input(&self) -> bool {
        false
    }

    fn wait_estimate(
        &mut self,
        ready: &mut dyn FnMut() -> Result<bool, BusError>,
    ) -> Result<bool, BusError> {
        ready()
    }

    fn follow(&mut self, sample: &Header) {
        self.anchor = Some((sample.seq, sample.stamp_ns));
        self.due = sample.seq.saturating_add(1);
    }

    fn lose_grid(&mut self) {
        self.anchor = None;
    }

    fn cycle_done(&mut self, exec_ns: u64) {
        // A cycle longer than the whole window from the wakeup to the latch could not have
        // made any latch: it was preempted (the host, a process starting beside it), not a
        // measure of what a cycle costs; in the reserve it would make the controller give up
        // on samples it could still answer in time.
        if exec_ns >= self.latch_ns.saturating_sub(self.offset_ns) {
            return;
        }
        // A running mean (weight 1/32): a typical cycle, not the worst one. A reserve set by
        // an outlier gives up on samples that could still be answered, for as long as it
        // lasts; one too small makes one command late, which giving up would have made too.
        self.cycle_ns = if self.cycle_ns == 0 {
            exec_ns
        } else if exec_ns > self.cycle_ns {
            self.cycle_ns + (exec_ns - self.cycle_ns) / 32
        } else {
            self.cycle_ns - (self.cycle_ns - exec_ns) / 32
        };
    }
}

/// Simulated time: sample k (and the estimate answering k − 1) is the input of period k.
pub struct Lockstep {
    sample_listener: Listener,
    estimate_listener: Listener,
    spin_ns: u64,
}

impl Lockstep {
    /// Await inputs on these listeners after polling shared memory for `spin_ns`.
    pub fn new(sample_listener: Listener, estimate_listener: Listener, spin_ns: u64) -> Self {
        Lockstep {
            sample_listener,
            estimate_listener,
            spin_ns,
        }
    }
}

impl Schedule for Lockstep {
    fn wait_input(
        &mut self,
        js_sub: &Sub<JointState>,
        latest: &mut Option<JointState>,
    ) -> Result<Wake, BusError> {
        let got = spin_then_wait(&self.sample_listener, self.spin_ns, POLL, || {
            Ok::<_, BusError>(take_latest(js_sub, latest)? > 0)
        })?;
        Ok(if got { Wake::Input } else { Wake::Idle })
    }

    fn own_late_ns(&self) -> u64 {
        0
    }

    fn wakeup_latency_ns(&self, sample: &Header, taken_ns: u64) -> u64 {
        taken_ns.saturating_sub(sample.sent_ns)
    }

    fn stamp_clock_ns(&self, _now_ns: u64) -> Option<u64> {
        None
    }

    fn command_deadline_ns(&self, _sample: &Header) -> Option<u64> {
        None
    }

    fn estimate_is_input(&self) -> bool {
        true
    }

    fn wait_estimate(
        &mut self,
        ready: &mut dyn FnMut() -> Result<bool, BusError>,
    ) -> Result<bool, BusError> {
        spin_then_wait(&self.estimate_listener, self.spin_ns, POLL, ready)
    }

    fn follow(&mut self, _sample: &Header) {}

    fn lose_grid(&mut self) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use hfpc_bus::{create_node, create_publisher, create_subscriber, open_latest, publish, Role};
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;

    /// The instant a sample is taken is never before the sample was stamped: a plant stamps
    /// before it publishes, and the controller's "stamped in the future" refusal compares the
    /// stamp with the taken instant. A peer publishing without pause (fresh stamps all the
    /// time) makes any clock read before the take show up here.
    #[test]
    fn a_sample_is_never_taken_before_its_stamp() {
        let prefix = format!("hfpc_sched_{}_", std::process::id());
        let name = "test/joint_state";
        let node = create_node("hfpc-test-controller", Some(&prefix)).unwrap();
        let service = open_latest::<JointState>(&node, name).unwrap();
        let sub = create_subscriber(&service).unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let publisher = {
            let (stop, prefix) = (stop.clone(), prefix.clone());
            std::thread::spawn(move || {
                let node = create_node("hfpc-test-plant", Some(&prefix)).unwrap();
                let service = open_latest::<JointState>(&node, name).unwrap();
                let js_pub = create_publisher(&service, Role::Plant).unwrap();
                let mut js = JointState::zeroed();
                while !stop.load(Ordering::Relaxed) {
                    js.header.seq += 1;
                    js.header.stamp_ns = monotonic_ns();
                    publish(&js_pub, js).unwrap();
                }
            })
        };
        // No grid (never told to follow a sample): the poll of shared memory every T/4.
        let mut sched = TimeTriggered::new(100_000, 0, 0, 400_000);
        let mut latest = None;
        let (mut taken, mut early) = (0, Vec::new());
        while taken < 5_000 {
            if sched.wait_input(&sub, &mut latest).unwrap() != Wake::Input {
                continue;
            }
            taken += 1;
            let stamp = latest.map_or(0, |j: JointState| j.header.stamp_ns);
            let at = sched.input_taken_ns().unwrap();
            if at < stamp {
                early.push(stamp - at);
            }
        }
        stop.store(true, Ordering::Relaxed);
        publisher.join().unwrap();
        drop((sub, service, node));
        // iceoryx2 0.10 keeps the prefix's global management segment after its last node.
        for dir in ["/dev/shm", "/tmp/iceoryx2"] {
            for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
                if e.file_name().to_string_lossy().starts_with(&prefix) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        assert!(
            early.is_empty(),
            "{} of {taken} samples taken before their stamp (by up to {:?} ns)",
            early.len(),
            early.iter().max()
        );
    }
}
