#!/usr/bin/env python3
"""hfpc plant driver in MuJoCo: a second, independent plant on the hfpc bus (docs/driver.md).

    python3 drivers/mujoco/hfpc_mujoco_driver.py --config config/paper.toml
        [--mode lockstep|realtime] [--contact rigid|compliant|none] [--duration S]
        [--set dotted.key=value]... [--exit-after-run]
    python3 drivers/mujoco/hfpc_mujoco_driver.py --config config/paper.toml
        --open-loop U1,U2,U3 --duration S [--contact ...]     # physics only, JSON on stdout

Written against the bus contract only (docs/bus.md; the `hfpc_contract` Python package,
`python3 -m pip install ./python`, generated from the Rust declarations): it plays the role `plant` exactly as `hfpc-plant` does — the same
services, sequence numbers and time stamps, the lockstep handshake, the real-time clock master
with the command watchdog, the diagnostics on `<root>/diagnostics/plant` — with the physics of
drivers/mujoco/mujoco_plant.py (MuJoCo, the same URDF, spec §2 motors, spec §5 contact).

Exit codes (as the Rust services): 0 done or stopped by SIGINT/SIGTERM, 1 failure,
2 configuration, 3 another plant is running on this root and prefix, 4 a fault was latched,
77 the `mujoco`, `iceoryx2` or `hfpc_contract` Python package is missing.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import signal
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, HERE)

EXIT_OK, EXIT_FAILURE, EXIT_CONFIG, EXIT_ALREADY_RUNNING, EXIT_FAULT = 0, 1, 2, 3, 4
EXIT_MISSING_PACKAGE = 77
PIP_LINE = "pip install iceoryx2==0.10.0 mujoco==3.3.7"

try:
    import numpy as np
    import mujoco  # noqa: F401
except ImportError as _e:
    print(f"hfpc-mujoco-plant: error: the mujoco Python package is missing ({_e}); {PIP_LINE}", file=sys.stderr)
    sys.exit(EXIT_MISSING_PACKAGE)

from mujoco_plant import (  # noqa: E402
    ConfigError,
    MujocoPlant,
    PlantFault,
    PlantParams,
    load_config_tree,
    reference_duration_s,
)

#: Poll slice while waiting (s): bounds the reaction to SIGTERM (docs/bus.md).
POLL_S = 0.05
#: Real time: the grid starts this long after the controller was seen (ns), as hfpc-plant.
START_LEAD_NS = 20_000_000
#: Real time: a physics step whose command is not in yet is computed this long after its
#: start (ns): a command published before the start has reached the subscriber by then.
STEP_GUARD_NS = 20_000
ROLE = "hfpc-mujoco-plant"

_stop = False


def _on_signal(_signum, _frame):
    global _stop
    _stop = True


def log(level: str, msg: str) -> None:
    print(f"{time.strftime('%H:%M:%S')} {level:5} {ROLE}: {msg}", file=sys.stderr, flush=True)


def monotonic_ns() -> int:
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


_libc = ctypes.CDLL(None, use_errno=True)
_CLOCK_MONOTONIC, _TIMER_ABSTIME = 1, 1


def sleep_until_ns(deadline_ns: int) -> None:
    """clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME): absolute deadlines, no drift."""
    ts = _Timespec(deadline_ns // 1_000_000_000, deadline_ns % 1_000_000_000)
    while True:
        rc = _libc.clock_nanosleep(_CLOCK_MONOTONIC, _TIMER_ABSTIME, ctypes.byref(ts), None)
        if rc != 4:  # EINTR: a signal; sleep on unless asked to stop
            return
        if _stop:
            return


# ---------------------------------------------------------------------------------------------
# Deadline monitoring (the counters and percentiles of NodeDiagnostics; src/rt/stats.rs)
# ---------------------------------------------------------------------------------------------


class Histogram:
    """Latency values (ns) for percentiles; bounded memory (keeps the first `cap` values and
    the exact maximum)."""

    def __init__(self, cap: int = 2_000_000):
        self.values = np.zeros(min(cap, 1 << 16), dtype=np.uint64)
        self.cap = cap
        self.n = 0
        self.count = 0
        self.max = 0

    def record(self, ns: int) -> None:
        ns = max(0, int(ns))
        self.count += 1
        self.max = max(self.max, ns)
        if self.n < self.cap:
            if self.n == len(self.values):
                self.values = np.resize(self.values, min(self.cap, 2 * len(self.values)))
            self.values[self.n] = ns
            self.n += 1

    def fill(self, p) -> None:
        if self.n == 0:
            p.p50_ns = p.p99_ns = p.p999_ns = p.max_ns = p.count = 0
            return
        v = self.values[: self.n]
        q = np.percentile(v, [50.0, 99.0, 99.9], method="higher")
        p.p50_ns, p.p99_ns, p.p999_ns = (int(x) for x in q)
        p.max_ns = self.max
        p.count = self.count


class Monitor:
    """Mirror of src/rt/stats.rs DeadlineMonitor."""

    def __init__(self, period_ns: int):
        self.period_ns = period_ns
        self.cycles = 0
        self.wakeup_latency = Histogram()
        self.exec_time = Histogram()
        self.sample_to_command = Histogram()
        self.deadline_misses = 0
        self.consecutive_misses = 0
        self.max_consecutive_misses = 0
        self.stale_inputs = 0
        self.refused_inputs = 0
        self.last_refusal = 0
        self.overruns = 0

    def wakeup(self, ns: int) -> None:
        self.cycles += 1
        self.wakeup_latency.record(ns)
        if self.period_ns > 0 and ns > self.period_ns:
            self.overruns += 1

    def met(self) -> None:
        self.consecutive_misses = 0

    def missed(self) -> None:
        self.deadline_misses += 1
        self.consecutive_misses += 1
        self.max_consecutive_misses = max(self.max_consecutive_misses, self.consecutive_misses)

    def refused(self, code: int) -> None:
        self.refused_inputs += 1
        self.last_refusal = code

    def fill(self, d) -> None:
        d.cycles = self.cycles
        d.period_ns = self.period_ns
        self.wakeup_latency.fill(d.wakeup_latency_ns)
        self.exec_time.fill(d.exec_time_ns)
        self.sample_to_command.fill(d.sample_to_command_ns)
        d.deadline_misses = self.deadline_misses
        d.consecutive_misses = self.consecutive_misses
        d.max_consecutive_misses = self.max_consecutive_misses
        d.stale_inputs = self.stale_inputs
        d.refused_inputs = self.refused_inputs
        d.overruns = self.overruns
        d.last_refusal = self.last_refusal


# ---------------------------------------------------------------------------------------------
# The bus side
# ---------------------------------------------------------------------------------------------


class AlreadyRunning(RuntimeError):
    pass


class Bus:
    """The plant's ports (docs/bus.md "Services"), opened with the contract's QoS."""

    def __init__(self, iox2, hb, root: str, prefix: str | None, n_joints: int,
                 max_abs_voltage_v: float, period_ns: int, diag_interval_ns: int,
                 lockstep: bool):
        self.iox2, self.hb = iox2, hb
        self.n_joints = n_joints
        self.max_abs_voltage_v = max_abs_voltage_v
        cfg = iox2.config.default()
        if prefix:
            cfg.global_cfg.prefix = iox2.FileName.new(prefix)
        self.node = (iox2.NodeBuilder.new().name(iox2.NodeName.new("hfpc-plant"))
                     .config(cfg).signal_handling_mode(iox2.SignalHandlingMode.Disabled)
                     .create(iox2.ServiceType.Ipc))
        names = hb.ServiceNames(root)
        self.names = names

        def latest(name, t):
            return hb.latest_value(self.node.service_builder(iox2.ServiceName.new(name))
                                   .publish_subscribe(t)).open_or_create()

        def event(name):
            return hb.event(self.node.service_builder(iox2.ServiceName.new(name))
                            .event()).open_or_create()

        def publisher(service, name):
            try:
                return service.publisher_builder().create()
            except Exception as e:  # iceoryx2 raises PublisherCreateError
                if "ExceedsMaxSupportedPublishers" in repr(e) or "Exceeds" in str(e):
                    raise AlreadyRunning(
                        f"another plant is already running on `{name}` (the service allows "
                        "one publisher); stop it first or use another runtime.service_root / "
                        "runtime.iceoryx2_prefix") from e
                raise

        # Diagnostics first: its one publisher refuses a second plant of this deployment.
        self.diag_service = latest(names.diagnostics("plant"), hb.NodeDiagnostics)
        self.diag_pub = publisher(self.diag_service, names.diagnostics("plant"))
        self.js_service = latest(names.joint_state(), hb.JointState)
        self.fs_service = latest(names.force_sensor(), hb.ForceSensor)
        self.js_event = event(names.joint_state())
        self.cmd_service = latest(names.motor_command(), hb.MotorCommand)
        self.cmd_event = event(names.motor_command())
        self.js_pub = publisher(self.js_service, names.joint_state())
        self.fs_pub = publisher(self.fs_service, names.force_sensor())
        self.sample_notifier = self.js_event.notifier_builder().create()
        self.cmd_sub = self.cmd_service.subscriber_builder().buffer_size(1).create()
        self.cmd_listener = self.cmd_event.listener_builder().create()

        self.diag = hb.NodeDiagnostics()
        self.diag.role = hb.ROLE_PLANT
        self.diag.pid = os.getpid()
        self.diag.period_ns = period_ns
        if lockstep:
            self.diag.flags |= hb.FLAG_LOCKSTEP
        self.diag_interval_ns = max(1, diag_interval_ns)
        self.diag_next_ns = 0
        self.diag_seq = 0
        self.js = hb.JointState()
        self.fs = hb.ForceSensor()
        self.sample_sent_ns = 0

    # diagnostics
    def publish_diag(self, mon: Monitor, sim_time_s: float) -> None:
        now = monotonic_ns()
        mon.fill(self.diag)
        self.diag_seq += 1
        h = self.diag.header
        h.seq, h.stamp_ns, h.sent_ns, h.sim_time_s = self.diag_seq, now, now, sim_time_s
        self.diag_pub.send_copy(self.diag)
        self.diag_next_ns = now + self.diag_interval_ns

    def tick(self, mon: Monitor, sim_time_s: float) -> None:
        if monotonic_ns() >= self.diag_next_ns:
            self.publish_diag(mon, sim_time_s)

    def set_state(self, state: int, mon: Monitor, sim_time_s: float) -> None:
        if self.diag.state != state:
            self.diag.state = state
            names = ["starting", "ready", "running", "finished", "fault", "stopping"]
            log("INFO", f"state {names[state]}")
        self.publish_diag(mon, sim_time_s)

    def controller_present(self) -> bool:
        return self.cmd_service.dynamic_config.number_of_publishers > 0

    # samples
    def publish_sample(self, s: dict, seq: int, t_s: float, stamp_ns: int | None) -> None:
        """Force first, then joints, then the event (docs/bus.md)."""
        js, fs, n = self.js, self.fs, self.n_joints
        js.n_joints = n
        for j in range(n):
            js.q[j] = s["q"][j]
            js.qd[j] = s["qd"][j]
            js.current_a[j] = s["current_a"][j]
        fs.normal_force_n = s["normal_force_n"]
        fs.penetration_m = s["penetration_m"]
        fs.in_contact = 1 if s["in_contact"] else 0
        now = monotonic_ns()
        for h in (js.header, fs.header):
            h.seq = seq
            h.stamp_ns = stamp_ns if stamp_ns is not None else int(round(t_s * 1e9))
            h.sim_time_s = t_s
            h.sent_ns = now
        self.sample_sent_ns = now
        self.fs_pub.send_copy(fs)
        self.js_pub.send_copy(js)
        self.sample_notifier.notify()

    def newest_command(self, mon: Monitor):
        """The newest command, validated (refusals counted, flagged and logged) or None."""
        latest = None
        while True:
            sample = self.cmd_sub.receive()
            if sample is None:
                break
            c = self.hb.MotorCommand()
            ctypes.memmove(ctypes.byref(c), sample.payload(), ctypes.sizeof(c))
            latest = c
            del sample
        if latest is None:
            return None
        code = self.hb.validate_motor_command(latest, self.n_joints, self.max_abs_voltage_v)
        if code != 0:
            mon.refused(code)
            self.diag.fault_bits |= self.hb.FAULT_REFUSED_INPUT
            log("WARN", f"refused motor command seq {latest.header.seq} (reason code {code})")
            return None
        return latest

    def wait_command_event(self, timeout_s: float) -> None:
        self.cmd_listener.timed_wait(self.iox2.Duration.from_secs_f64(timeout_s))


def actuation_delay(tree: dict, mode: str, step_s: float, period_s: float) -> tuple[float, int]:
    """The actuation delay d of the mode (docs/bus.md timing contract; `Config::resolve_mode`):
    `runtime.realtime_actuation_delay_s` (default 0.4 ms) in real time, `plant.actuation_delay_s`
    (default 0) in lockstep; a whole number of physics steps within [0, T] (> 0 in real time).
    Returns (d in s, d in physics steps)."""
    if mode == "realtime":
        key, default = "runtime.realtime_actuation_delay_s", 4.0e-4
    else:
        key, default = "plant.actuation_delay_s", 0.0
    section, name = key.split(".")
    raw = tree.get(section, {}).get(name, default)
    try:
        d = float(raw)
    except (TypeError, ValueError):
        raise ConfigError(f"config key `{key}`: must be a number, got {raw!r}") from None
    steps = round(d / step_s) if math.isfinite(d) else -1
    ok = (math.isfinite(d) and 0.0 <= d <= period_s * (1 + 1e-9)
          and abs(d / step_s - steps) <= 1e-6 and (d > 0.0 or mode != "realtime"))
    if not ok:
        raise ConfigError(f"config key `{key}`: must be a whole multiple of plant.step_s = "
                          f"{step_s} s within [0, controller.period_s = {period_s} s]"
                          f"{' and > 0' if mode == 'realtime' else ''}, got {d} s")
    return d, int(steps)


def holding_voltages(plant: MujocoPlant) -> list[float]:
    """The voltages held before the first latch: u = R i + K_e N q̇ of the start state (its
    equilibrium currents, spec §4), saturated — as hfpc-plant (`nodes::holding_voltages`) and
    as the controller's delay compensation assumes."""
    s = plant.sense()
    out = []
    for m, i, w in zip(plant.p.motors, s["current_a"], s["qd"]):
        u = m.resistance_ohm * i + m.back_emf_v_per_rad_s * m.gear_ratio * w
        out.append(max(-m.supply_voltage_v, min(m.supply_voltage_v, u)))
    return out


def voltages_of(c, n: int) -> list[float]:
    """Enable 0 = zero volts (docs/bus.md)."""
    if c.enable == 1:
        return [float(c.voltage_v[j]) for j in range(n)]
    return [0.0] * n


# ---------------------------------------------------------------------------------------------
# The loops (the same timing as src/rt/daemon/plant.rs)
# ---------------------------------------------------------------------------------------------


def advance_period(plant: MujocoPlant, held: list[float], u: list[float], steps: int,
                   latch_step: int) -> None:
    """One period [t_k, t_{k+1}): the held command until the latch t_k + d (`latch_step`
    physics steps), this period's command after it (docs/bus.md timing contract)."""
    for j in range(steps):
        plant.step(held if j < latch_step else u)


def lockstep(bus: Bus, plant: MujocoPlant, mon: Monitor, periods: int, steps: int,
             latch_step: int):
    """Samples k = 0 … N: publish sample k (seq k+1, simulated time), wait for the command that
    answers it, advance one period with it latched at t_k + d (not after the last sample).
    Deterministic."""
    n = plant.n
    t_s = 0.0
    held = holding_voltages(plant)
    last_wait_log = monotonic_ns()
    for k in range(periods + 1):
        seq = k + 1
        t_s = plant.t_s
        bus.publish_sample(plant.sense(), seq, t_s, None)
        sent = bus.sample_sent_ns
        while True:
            if _stop:
                return True, t_s
            c = bus.newest_command(mon)
            if c is not None:
                if c.answers_seq == seq:
                    break
                mon.stale_inputs += 1
            bus.wait_command_event(POLL_S)
            bus.tick(mon, t_s)
            now = monotonic_ns()
            if now - last_wait_log > 5_000_000_000:
                log("WARN", f"lockstep: still waiting for the command answering seq {seq}")
                last_wait_log = now
        t0 = monotonic_ns()
        mon.wakeup(max(0, t0 - c.header.sent_ns))
        mon.sample_to_command.record(c.header.sent_ns - sent)
        mon.met()
        if k < periods:
            u = voltages_of(c, n)
            try:
                advance_period(plant, held, u, steps, latch_step)
            except PlantFault as e:
                bus.diag.fault_bits |= bus.hb.FAULT_COMPUTATION
                log("ERROR", f"plant stopped at t = {t_s:.4f} s: {e}")
                return False, t_s
            held = u
        mon.exec_time.record(monotonic_ns() - t0)
        bus.tick(mon, t_s)
    return False, t_s


def realtime(bus: Bus, plant: MujocoPlant, mon: Monitor, periods: int, steps: int,
             period_ns: int, watchdog: int, latch_step: int, delay_ns: int):
    """Clock master: sample k at t_k = t0 + kT (absolute CLOCK_MONOTONIC deadlines); the
    command answering sample k−1 is latched at t_{k−1} + d when it was published by then and
    held until the next latch (as hfpc-plant); a later one is a miss and never applied (the
    previous command stays); `watchdog` consecutive misses zero the voltages for good."""
    n = plant.n
    applied = holding_voltages(plant)
    newest = None
    last_answered = 0
    latched = False
    t0_ns = monotonic_ns() + START_LEAD_NS

    def deadline(k):
        return t0_ns + k * period_ns

    sleep_until_ns(deadline(0))
    woke = monotonic_ns()
    mon.wakeup(woke - deadline(0))
    t_s = plant.t_s
    bus.publish_sample(plant.sense(), 1, t_s, deadline(0))
    mon.exec_time.record(monotonic_ns() - woke)

    def take_command(k):
        nonlocal last_answered, newest
        c = bus.newest_command(mon)
        if c is not None and c.answers_seq > last_answered:
            if c.answers_seq < k:
                mon.stale_inputs += 1
            mon.sample_to_command.record(c.header.sent_ns - c.header.stamp_ns)
            last_answered = c.answers_seq
            newest = c

    def latch(seq):
        """The latch of the command answering seq at latch_ns = t_{seq−1} + d: wait until it is
        in or `STEP_GUARD_NS` past the latch instant (nothing published before the latch can
        still be missing then; polls: the 0.10 bindings' timed_wait sleeps ~10 ms), then apply
        it when it was published by the latch instant, else count a miss."""
        nonlocal applied, latched
        latch_ns = deadline(seq - 1) + delay_ns
        while True:
            take_command(seq)
            now = monotonic_ns()
            if last_answered >= seq or now >= latch_ns + STEP_GUARD_NS or _stop:
                break
            sleep_until_ns(min(latch_ns + STEP_GUARD_NS, now + STEP_GUARD_NS))
        on_time = (newest is not None and newest.answers_seq == seq
                   and newest.header.sent_ns <= latch_ns)
        if on_time:
            mon.met()
            if not latched:
                applied = voltages_of(newest, n)
            return
        mon.missed()
        if not latched and mon.consecutive_misses >= watchdog:
            latched = True
            applied = [0.0] * n
            bus.diag.fault_bits |= bus.hb.FAULT_WATCHDOG
            log("ERROR", f"watchdog: no command for {watchdog} consecutive periods; "
                         "voltages zeroed, fault latched")

    for k in range(1, periods + 1):
        if _stop:
            return True, t_s
        # The physics of [t_{k−1}, t_k) is computed ahead of t_k, so that sample k goes out
        # right at t_k (ten Python/MuJoCo steps cost ~0.4 ms, most of a period if they were only
        # started at t_k, as hfpc-plant does with its 50 µs): the steps before the latch
        # t_{k−1} + d hold the previous command and are computed at once; the steps after it
        # once the latch is decided (the command answering sample k−1 is in, or the latch
        # instant has passed).
        try:
            for _ in range(min(latch_step, steps)):
                plant.step(applied)
            if latch_step < steps:
                latch(k)
                for _ in range(latch_step, steps):
                    plant.step(applied)
        except PlantFault as e:
            bus.diag.fault_bits |= bus.hb.FAULT_COMPUTATION
            log("ERROR", f"plant stopped at t = {t_s:.4f} s: {e}")
            return False, t_s
        sleep_until_ns(deadline(k))
        woke = monotonic_ns()
        mon.wakeup(woke - deadline(k))
        t_s = plant.t_s
        bus.publish_sample(plant.sense(), k + 1, t_s, deadline(k))
        if latch_step >= steps:
            latch(k)  # d = T: latched at t_k, acts from the next period on
        mon.exec_time.record(monotonic_ns() - woke)
        bus.tick(mon, t_s)
    # The command answering the last sample (the watchdog's view).
    latch(periods + 1)
    return False, t_s


# ---------------------------------------------------------------------------------------------
# Entry points
# ---------------------------------------------------------------------------------------------


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", required=True, help="deployment TOML (e.g. config/paper.toml)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override, as for the hfpc services (repeatable)")
    ap.add_argument("--mode", choices=["lockstep", "realtime"], default="realtime")
    ap.add_argument("--contact", choices=["rigid", "compliant", "none"],
                    help="contact law (default: the config's contact.model)")
    ap.add_argument("--duration", type=float,
                    help="run length (s); default experiment.duration_s, else the reference's")
    ap.add_argument("--exit-after-run", action="store_true",
                    help="exit once the run is over and the controller has gone (default: "
                         "wait for SIGINT/SIGTERM like hfpc-plant)")
    ap.add_argument("--open-loop", metavar="U1,U2,..",
                    help="no bus: hold these voltages for --duration from the start and print "
                         "the final state as JSON (the physics of `hfpc plant open-loop`)")
    ap.add_argument("--print-start", action="store_true",
                    help="print the start state (q0, i0) as JSON on stdout and go on")
    return ap.parse_args(argv)


def open_loop(plant: MujocoPlant, text: str, duration_s: float) -> int:
    try:
        u = [float(x) for x in text.split(",")]
    except ValueError:
        print(f"{ROLE}: --open-loop: {text!r} is not a list of numbers", file=sys.stderr)
        return EXIT_CONFIG
    if len(u) != plant.n or not all(math.isfinite(x) for x in u):
        print(f"{ROLE}: --open-loop: need {plant.n} finite voltages", file=sys.stderr)
        return EXIT_CONFIG
    start = plant.reset_to_start()
    steps = int(round(duration_s / plant.p.step_s))
    for _ in range(steps):
        plant.step(u)
    s = plant.sense()
    s.update({"t": plant.t_s, "start": start, "saturated_commands": plant.saturated_commands,
              "current_faults": plant.current_faults})
    print(json.dumps(s))
    return EXIT_OK


def main(argv=None) -> int:
    a = parse_args(argv)
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    try:
        tree = load_config_tree(a.config, a.set)
        params = PlantParams.from_tree(tree, a.contact)
        duration_s = a.duration
        if duration_s is None:
            duration_s = tree.get("experiment", {}).get("duration_s") or reference_duration_s(tree)
        if not (math.isfinite(duration_s) and duration_s > 0.0) and a.open_loop is None:
            raise ConfigError(f"--duration / experiment.duration_s must be > 0 s, got {duration_s}")
        plant = MujocoPlant(params)
        if a.open_loop is not None:
            return open_loop(plant, a.open_loop, duration_s)
        start = plant.reset_to_start()
    except ConfigError as e:
        print(f"{ROLE}: error: {e}", file=sys.stderr)
        return EXIT_CONFIG
    if a.print_start:
        print(json.dumps(start), flush=True)

    try:
        import iceoryx2 as iox2
    except ImportError:
        print(f"{ROLE}: error: the iceoryx2 Python package is missing; {PIP_LINE}", file=sys.stderr)
        return EXIT_MISSING_PACKAGE
    try:
        import hfpc_contract as hb
    except ImportError:
        print(f"{ROLE}: error: the hfpc_contract Python package is missing; python3 -m pip install "
              f"{os.path.join(REPO, 'python')}", file=sys.stderr)
        return EXIT_MISSING_PACKAGE

    runtime = tree.get("runtime", {})
    period_s = params.period_s
    period_ns = int(round(period_s * 1e9))
    steps = int(round(period_s / params.step_s))
    if abs(steps * params.step_s - period_s) > 1e-9 * period_s:
        print(f"{ROLE}: error: controller.period_s {period_s} is not a whole number of "
              f"plant.step_s {params.step_s}", file=sys.stderr)
        return EXIT_CONFIG
    periods = max(1, int(round(duration_s / period_s)))
    try:
        delay_s, latch_step = actuation_delay(tree, a.mode, params.step_s, period_s)
    except ConfigError as e:
        print(f"{ROLE}: error: {e}", file=sys.stderr)
        return EXIT_CONFIG
    supply = max(m.supply_voltage_v for m in params.motors)
    diag_rate = float(runtime.get("diagnostics_rate_hz", 10.0))
    watchdog = int(runtime.get("watchdog_missed_commands", 20))
    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    try:
        bus = Bus(iox2, hb, str(runtime.get("service_root", "hfpc/paper4dof")),
                  runtime.get("iceoryx2_prefix"), plant.n, 10.0 * supply, period_ns,
                  int(round(1e9 / diag_rate)), a.mode == "lockstep")
    except AlreadyRunning as e:
        print(f"{ROLE}: error: {e}", file=sys.stderr)
        return EXIT_ALREADY_RUNNING
    mon = Monitor(period_ns)
    log("INFO", f"ready: mode {a.mode}, contact {params.contact_model}, {periods} periods of "
                f"{period_s * 1e3:g} ms, {steps} MuJoCo steps each, actuation delay "
                f"{delay_s * 1e3:g} ms, root {bus.names.root}, "
                f"q0 {['%.6f' % x for x in start['q0']]}, i0 {['%.6f' % x for x in start['i0']]}")
    bus.set_state(hb.STATE_READY, mon, 0.0)

    while not bus.controller_present():
        if _stop:
            bus.set_state(hb.STATE_STOPPING, mon, 0.0)
            return EXIT_OK
        time.sleep(POLL_S)
        bus.tick(mon, 0.0)
    bus.set_state(hb.STATE_RUNNING, mon, 0.0)
    t_start = time.monotonic()
    if a.mode == "lockstep":
        terminated, end_s = lockstep(bus, plant, mon, periods, steps, latch_step)
    else:
        terminated, end_s = realtime(bus, plant, mon, periods, steps, period_ns, watchdog,
                                     latch_step, int(round(delay_s * 1e9)))
    if terminated:
        bus.set_state(hb.STATE_STOPPING, mon, end_s)
        return EXIT_OK
    faulted = bus.diag.fault_bits & (hb.FAULT_WATCHDOG | hb.FAULT_COMPUTATION) != 0
    bus.set_state(hb.STATE_FAULT if faulted else hb.STATE_FINISHED, mon, end_s)
    log("INFO", f"run over after {time.monotonic() - t_start:.2f} s wall: {mon.cycles} cycles, "
                f"{mon.deadline_misses} misses, {mon.overruns} overruns, "
                f"{plant.current_faults} over-current faults, "
                f"{plant.saturated_commands} saturated steps; "
                + ("exiting when the controller has gone" if a.exit_after_run
                   else "waiting for SIGTERM"))
    while not _stop:
        if a.exit_after_run and not bus.controller_present():
            break
        time.sleep(POLL_S)
        bus.tick(mon, end_s)
    bus.set_state(hb.STATE_STOPPING, mon, end_s)
    return EXIT_FAULT if faulted else EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
