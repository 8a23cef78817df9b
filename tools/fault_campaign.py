#!/usr/bin/env python3
"""Fault campaign: a real `hfpc-plant` (real time, its own iceoryx2 prefix) against a rogue or
broken controller played by this script through the Python contract package (`hfpc_contract`,
`python3 -m pip install ./python`, and `iceoryx2==0.10.0`).

Each try: the rogue answers the plant's samples with valid commands (the plant drives), then
injects one fault for a bounded window, then re-enables the plant (`SAFETY_EVENT_ENABLE` on
`<root>/safety`, the documented recovery path) and checks that valid commands drive again.
Every applied voltage the plant reports on `<root>/applied_voltage` is recorded.

Per fault and try it measures:
- survived: the plant process is alive after the fault (or was restarted on purpose) and drives
  again after the re-enable; never a panic in its log;
- invalid applied: an applied voltage that came from the invalid input (any value of the bad
  commands, or a non-finite one) — must be 0;
- data lost: applied-voltage samples missing (seq gaps) during the try, as this subscriber
  (buffer 1024) saw them;
- time to the safe state: from the first fault message to the first applied sample at 0 V
  (`enable` = 0) — the watchdog (`runtime.watchdog_missed_commands` periods) when the plant
  keeps refusing; "held" when the plant keeps the last valid command because the fault does not
  concern the commands it applies;
- refusals counted: the plant's `refused_inputs` diagnostics increase (what `hfpc stats` shows).

Then the other direction: a real `hfpc-controller` (real time, alone: adaptation frozen)
against a rogue plant played by this script (`RoguePlant`), which publishes the real plant's
start state at the plant period and, for a bounded window of each try, one fault per sample
(NaN/±inf/huge in a position, velocity, current or the force, a wrong joint count, seq going
backwards or far ahead, a time stamp in the future); then valid samples and the re-enable. Per
try: the controller alive and commanding again, no non-finite command and no nonzero answer to
a bad sample, the refusal counted (`refused_inputs` / `stale_inputs`), the time from the first
bad sample to its safe stop.

Usage: fault_campaign.py --bin-dir target/release --config config/paper.toml [--tries 20]
       [--seed 1] [--json out.json] [--markdown out.md] [--part all|commander|plant]
Exit 0 when every try of every fault met the expectations, 1 otherwise (the table says which).
"""

import argparse
import ctypes
import json
import math
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time

import iceoryx2 as iox2
import hfpc_contract as hc

ROOT = "hfpc/paper4dof"
N = 3
SUPPLY_V = 48.0
#: The plant's period and actuation delay here: 5 ms / 4 ms, so that this Python commander
#: meets its latch deadline on a loaded 2-core host (at 1 ms / 0.8 ms it misses runs of 20
#: periods there, which trips the watchdog the campaign measures). Faults are counted in
#: periods, so the figures scale: the watchdog is 20 periods = 100 ms here.
PERIOD_S = 0.005
DELAY_S = 0.004
WATCHDOG = 20


def now_ns() -> int:
    return time.monotonic_ns()  # CLOCK_MONOTONIC, the plant's clock


def open_node(prefix: str, name: str):
    """A node under the campaign's own iceoryx2 prefix (signals left to this script)."""
    cfg = iox2.config.default()
    cfg.global_cfg.prefix = iox2.FileName.new(prefix)
    return (iox2.NodeBuilder.new().name(iox2.NodeName.new(name))
            .config(cfg).signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc))


def open_latest(node, name, t):
    """A data service with the bus's latest-value QoS (docs/bus.md)."""
    return hc.latest_value(node.service_builder(iox2.ServiceName.new(name))
                           .publish_subscribe(t)).open_or_create()


def open_event(node, name, b=hc.event):
    return b(node.service_builder(iox2.ServiceName.new(name)).event()).open_or_create()


def receive_all(sub, t):
    """Every message waiting on `sub`, oldest first, copied out of shared memory."""
    out = []
    while True:
        s = sub.receive()
        if s is None:
            return out
        m = t()
        ctypes.memmove(ctypes.byref(m), s.payload(), ctypes.sizeof(m))
        out.append(m)
        del s


class Rogue:
    """The controller's ports, opened as the real controller opens them, plus observers."""

    def __init__(self, prefix: str):
        self.node = open_node(prefix, "hfpc-rogue")
        self.names = hc.ServiceNames(ROOT)
        self.latest = lambda name, t: open_latest(self.node, name, t)
        latest = self.latest

        def event(name, b=hc.event):
            return open_event(self.node, name, b)

        self.cmd_service = latest(self.names.motor_command(), hc.MotorCommand)
        self.cmd_pub = self.cmd_service.publisher_builder().create()
        self.cmd_notifier = event(self.names.motor_command()).notifier_builder().create()
        self.js_sub = latest(self.names.joint_state(), hc.JointState).subscriber_builder() \
            .buffer_size(1).create()
        self.applied_sub = latest(self.names.applied_voltage(), hc.MotorCommand) \
            .subscriber_builder().buffer_size(hc.RECORDER_BUFFER_DEPTH).create()
        self.diag_sub = latest(self.names.diagnostics("plant"), hc.NodeDiagnostics) \
            .subscriber_builder().buffer_size(1).create()
        self.safety = event(self.names.safety(), hc.safety_event).notifier_builder().create()
        self.seq = 0
        self.applied = []  # (recv_ns, MotorCommand)
        self.diag = None
        self.last_js = None

    def poll(self):
        while True:
            s = self.applied_sub.receive()
            if s is None:
                break
            m = hc.MotorCommand()
            ctypes.memmove(ctypes.byref(m), s.payload(), ctypes.sizeof(m))
            # The plant's publication instant (CLOCK_MONOTONIC), not this poll's.
            self.applied.append((m.header.sent_ns, m))
            del s
        while True:
            s = self.diag_sub.receive()
            if s is None:
                break
            d = hc.NodeDiagnostics()
            ctypes.memmove(ctypes.byref(d), s.payload(), ctypes.sizeof(d))
            self.diag = d
            del s
        newest = None
        while True:
            s = self.js_sub.receive()
            if s is None:
                break
            js = hc.JointState()
            ctypes.memmove(ctypes.byref(js), s.payload(), ctypes.sizeof(js))
            newest = js
            del s
        if newest is not None and (self.last_js is None or newest.header.seq != self.last_js.header.seq):
            self.last_js = newest
            return newest
        return None

    def command(self, answers_seq: int, volts, mutate=None):
        c = hc.MotorCommand()
        self.seq += 1
        c.header.seq = self.seq
        c.header.stamp_ns = self.last_js.header.stamp_ns if self.last_js else 0
        c.header.sim_time_s = self.last_js.header.sim_time_s if self.last_js else 0.0
        c.header.sent_ns = now_ns()
        c.answers_seq = answers_seq
        c.n_joints = N
        c.enable = 1
        for j in range(N):
            c.voltage_v[j] = volts[j]
        if mutate:
            mutate(c)
        self.cmd_pub.send_copy(c)
        self.cmd_notifier.notify()
        return c

    def enable(self):
        self.safety.notify_with_custom_event_id(iox2.EventId.new(hc.SAFETY_EVENT_ENABLE))


def set_field(name, value):
    def m(c):
        if name == "voltage_v":
            c.voltage_v[1] = value
        elif name == "seq":
            c.header.seq = value
        elif name == "sent_ns":
            c.header.sent_ns = value
        else:
            setattr(c, name, value)
    return m


#: (name, mutation of each command during the fault window, what the plant must do)
#: "refuse": refused (counted), never applied, the watchdog zeroes the drives;
#: "ignore": not a command for this period (future time stamp / stale answer): never applied,
#: the watchdog zeroes the drives.
COMMAND_FAULTS = [
    ("voltage NaN", set_field("voltage_v", float("nan")), "refuse"),
    ("voltage +inf", set_field("voltage_v", float("inf")), "refuse"),
    ("voltage -inf", set_field("voltage_v", float("-inf")), "refuse"),
    ("voltage huge (1e308 V)", set_field("voltage_v", 1e308), "refuse"),
    ("voltage negative beyond 10x supply", set_field("voltage_v", -10.0 * SUPPLY_V - 1.0), "refuse"),
    ("joint count 0", set_field("n_joints", 0), "refuse"),
    ("joint count 2", set_field("n_joints", 2), "refuse"),
    ("joint count 2^32-1", set_field("n_joints", 2**32 - 1), "refuse"),
    ("enable flag 7", set_field("enable", 7), "refuse"),
    ("seq 0", set_field("seq", 0), "refuse"),
    ("sent time in the future", set_field("sent_ns", 2**63 - 1), "ignore"),
    ("sent time near u64 overflow", set_field("sent_ns", 2**64 - 1), "ignore"),
    ("answers a sample from the past", set_field("answers_seq", 1), "ignore"),
    ("answers a sample from the future", set_field("answers_seq", 2**63), "ignore"),
]


def run_try(rogue, fault, mutate, expect, rng, watchdog, out):
    """One try: drive, inject, recover. Returns the row's measurements."""
    r = {"survived": False, "invalid_applied": 0, "lost": 0, "safe_ms": None, "refused": 0,
         "missed": 0}
    hold = None
    t_end = now_ns() + 3_000_000_000

    def pump(until_ns, mut=None, sent=None):
        nonlocal hold
        while now_ns() < until_ns:
            js = rogue.poll()
            if js is None:
                time.sleep(0.0002)
                continue
            if hold is None:
                # The voltages the plant holds at the start (its equilibrium, docs/safety.md).
                held = [a for _, a in rogue.applied if a.n_joints == N]
                if not held:
                    continue
                hold = [held[-1].voltage_v[j] for j in range(N)]
            c = rogue.command(js.header.seq, hold, mut)
            if sent is not None:
                sent.append(c)

    # Drive with valid commands: the try starts from a driving plant.
    start = now_ns()
    n_start = len(rogue.applied)
    pump(start + 150_000_000)
    if rogue.diag is None or hold is None:
        return r
    if not any(m.enable == 1 for _, m in rogue.applied[n_start:]):
        # Left stopped by the previous try (its commander was late on this loaded host): the
        # recovery path again.
        recover(rogue)
        n_start = len(rogue.applied)
        pump(now_ns() + 100_000_000)
        if not any(m.enable == 1 for _, m in rogue.applied[n_start:]):
            return r
    refused0 = rogue.diag.refused_inputs
    missed0 = rogue.diag.deadline_misses
    n_before = len(rogue.applied)
    # Inject for (watchdog + 30) periods plus a random part of a period: a host stall within
    # the ride-through bound (0.15 s = 30 periods) holds the watchdog's count, so the 0 V can
    # come up to 30 periods after the watchdog's 20 (seen: 2 tries of 20 under a build's load
    # with a window of watchdog + 10).
    bad = []
    t_fault = now_ns()
    period_ns = int(PERIOD_S * 1e9)
    pump(t_fault + (watchdog + 30) * period_ns + rng.randrange(0, period_ns), mutate, bad)
    during = rogue.applied[n_before:]
    bad_values = {(j, b.voltage_v[j]) for b in bad for j in range(N)}
    for _, a in during:
        for j in range(N):
            u = a.voltage_v[j]
            if not math.isfinite(u) or ((j, u) in bad_values and u not in hold and u != 0.0):
                r["invalid_applied"] += 1
    zero = [t for t, a in during if a.enable == 0 and all(a.voltage_v[j] == 0.0 for j in range(N))]
    if zero:
        r["safe_ms"] = (zero[0] - t_fault) / 1e6
    seqs = [a.header.seq for _, a in during]
    r["lost"] = sum(max(0, b - a - 1) for a, b in zip(seqs, seqs[1:]))
    rogue.poll()
    r["refused"] = rogue.diag.refused_inputs - refused0
    r["missed"] = rogue.diag.deadline_misses - missed0
    # Recover as an operator does (docs/safety.md): the commander sends valid commands again,
    # then `hfpc enable`; from then on they drive.
    # Up to three enables: a commander late for 20 periods in a row (a host stall of this
    # Python process) trips the watchdog again, as it must; `enables` says how many it took.
    again = []
    for attempt in range(3):
        pump(now_ns() + 5 * int(PERIOD_S * 1e9))
        rogue.enable()
        n_after = len(rogue.applied)
        pump(now_ns() + 150_000_000)
        again = [a for _, a in rogue.applied[n_after:] if a.enable == 1 and a.answers_seq > 0]
        r["enables"] = attempt + 1
        if again and rogue.applied[-1][1].enable == 1:
            break
    r["survived"] = bool(again) and out.poll() is None
    if now_ns() > t_end:
        r["survived"] = False
    return r


def recover(rogue, drive_s=5 * PERIOD_S):
    """Valid commands (the plant's holding voltages), then re-enable, then valid commands."""
    def pump(dt_s):
        end = now_ns() + int(dt_s * 1e9)
        while now_ns() < end:
            js = rogue.poll()
            if js is None:
                time.sleep(0.0002)
                continue
            rogue.command(js.header.seq, volts)
    held = [m for _, m in rogue.applied if m.n_joints == N and m.enable == 1]
    volts = [held[-1].voltage_v[j] for j in range(N)] if held else [0.0] * N
    pump(drive_s)
    rogue.enable()
    pump(0.1)


def release_prefix(prefix):
    """Remove what iceoryx2 keeps of this campaign's own prefix once its processes ended (the
    plant was stopped or killed and reaped, the rogue's node is gone with this process's
    objects): its management segment and a killed plant's leftovers."""
    import gc
    gc.collect()
    for root in ("/dev/shm", "/tmp/iceoryx2"):
        for dirpath, _dirs, files in os.walk(root):
            for f in files:
                if f.startswith(prefix):
                    try:
                        os.remove(os.path.join(dirpath, f))
                    except OSError:
                        pass


def start_plant(a, prefix, log):
    return subprocess.Popen(
        [os.path.join(a.bin_dir, "hfpc-plant"), "--config", a.config, "--mode", "realtime",
         "--duration", "3600", "--set", f"runtime.iceoryx2_prefix={prefix}",
         # Protections not under test relaxed (a sagging arm must not end the campaign).
         "--set", "safety.joint_limits=false",
         "--set", f"controller.period_s={PERIOD_S}",
         "--set", f"runtime.realtime_actuation_delay_s={DELAY_S}",
         "--set", f"runtime.watchdog_missed_commands={WATCHDOG}"],
        stdin=subprocess.DEVNULL, stdout=log, stderr=log)


def wait_ready(rogue, proc, timeout_s=30.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        rogue.poll()
        if rogue.diag is not None and rogue.diag.pid == proc.pid:
            return True
        time.sleep(0.01)
    return False


def summarize(name, rows, expect):
    # "refuse…" / "stale…": the refusal must be counted; "…hold" and "follow": no stop expected
    # (the receiver holds its last valid input, or follows).
    refuse = expect.startswith("refuse")
    stale = expect.startswith("stale")
    no_stop = expect == "follow" or expect.endswith("hold")
    ok_rows = [x for x in rows if x["survived"] and x["invalid_applied"] == 0
               and (not refuse or x["refused"] > 0)
               and (not (stale or expect == "ignore") or x.get("missed", 1) > 0)
               and (x["safe_ms"] is not None or no_stop)]
    safe = [x["safe_ms"] for x in rows if x["safe_ms"] is not None]
    unmet = []
    for x in rows:
        if x in ok_rows:
            continue
        why = [k for k, bad in (("did not survive", not x["survived"]),
                                ("invalid applied", x["invalid_applied"] > 0),
                                ("no refusal counted", refuse and x["refused"] == 0),
                                ("no miss counted", expect == "ignore" and x.get("missed", 1) == 0),
                                ("no stale input counted", stale and x.get("missed", 1) == 0),
                                ("no safe state seen", x["safe_ms"] is None and not no_stop))
               if bad]
        unmet.append(", ".join(why + [f"{k}={x[k]}" for k in ("why", "enables") if x.get(k)]))
    return {
        "unmet": unmet,
        "fault": name,
        "tries": len(rows),
        "survived": sum(1 for x in rows if x["survived"]),
        "met": len(ok_rows),
        "invalid_applied": sum(x["invalid_applied"] for x in rows),
        "data_lost": sum(x["lost"] for x in rows),
        "safe_ms_median": statistics.median(safe) if safe else None,
        "safe_ms_max": max(safe) if safe else None,
        "refused": sum(x["refused"] for x in rows),
        "missed": sum(x.get("missed", 0) for x in rows),
        "enables_max": max((x.get("enables") or 0 for x in rows), default=0),
        "expect": expect,
    }


# --- A rogue plant against a real controller ---------------------------------------------------

#: The controller's faults (`FAULT_*` of the diagnostics).
FAULT_STALE_INPUT = 64
FAULT_BAD_INPUT = 128


def capture_start_state(a, prefix, log):
    """The real plant's first sample (the arm at rest in contact, docs/spec.md): the state the
    rogue plant reports, so that the controller computes a real command from it."""
    proc = start_plant(a, prefix, log)
    rogue = Rogue(prefix)
    fs_sub = rogue.latest(rogue.names.force_sensor(), hc.ForceSensor).subscriber_builder() \
        .buffer_size(1).create()
    js = fs = None
    try:
        if wait_ready(rogue, proc):
            end = time.monotonic() + 10.0
            while (js is None or fs is None) and time.monotonic() < end:
                js = rogue.poll() or js
                fs = (receive_all(fs_sub, hc.ForceSensor) or [fs])[-1]
                if js is not None and fs is not None and fs.header.seq != js.header.seq:
                    fs = None
                time.sleep(0.001)
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
        del fs_sub
        rogue = None
        release_prefix(prefix)
    return js, fs


class RoguePlant:
    """The plant's ports, opened as the real plant opens them, publishing the real plant's
    start state at the plant period; records every command and the controller's diagnostics."""

    def __init__(self, prefix, js0, fs0):
        self.node = open_node(prefix, "hfpc-rogue-plant")
        names = hc.ServiceNames(ROOT)
        self.js_pub = open_latest(self.node, names.joint_state(), hc.JointState) \
            .publisher_builder().create()
        self.fs_pub = open_latest(self.node, names.force_sensor(), hc.ForceSensor) \
            .publisher_builder().create()
        self.notifier = open_event(self.node, names.joint_state()).notifier_builder().create()
        self.cmd_sub = open_latest(self.node, names.motor_command(), hc.MotorCommand) \
            .subscriber_builder().buffer_size(hc.RECORDER_BUFFER_DEPTH).create()
        self.diag_sub = open_latest(self.node, names.diagnostics("controller"),
                                    hc.NodeDiagnostics).subscriber_builder().buffer_size(1).create()
        self.safety = open_event(self.node, names.safety(), hc.safety_event) \
            .notifier_builder().create()
        self.js0, self.fs0 = js0, fs0
        self.seq = 0
        self.commands = []  # MotorCommand, every one the controller published
        self.diag = None
        #: Called at every poll (a rogue estimator answering the controller's signals).
        self.on_poll = None

    def sample(self, mutate=None):
        """Publish the next sample (force, then joints, then the event, as the plant does);
        `mutate(js, fs)` makes it a bad one. Returns the seq it carried."""
        self.seq += 1
        t = now_ns()
        js = hc.JointState.from_buffer_copy(self.js0)
        fs = hc.ForceSensor.from_buffer_copy(self.fs0)
        for h in (js.header, fs.header):
            h.seq, h.stamp_ns, h.sent_ns = self.seq, t, t
            h.sim_time_s = self.seq * PERIOD_S
        if mutate:
            mutate(js, fs)
        self.fs_pub.send_copy(fs)
        self.js_pub.send_copy(js)
        self.notifier.notify()
        return js.header.seq

    def poll(self, answer=True):
        if answer and self.on_poll is not None:
            self.on_poll()
        self.commands += receive_all(self.cmd_sub, hc.MotorCommand)
        d = receive_all(self.diag_sub, hc.NodeDiagnostics)
        if d:
            self.diag = d[-1]

    def run(self, duration_s, mutate=None, sent=None):
        """Samples at the plant period for `duration_s` (the schedule kept, not drifting)."""
        period_ns = int(PERIOD_S * 1e9)
        t = now_ns()
        end = t + int(duration_s * 1e9)
        while t < end:
            seq = self.sample(mutate)
            if sent is not None:
                sent.add(seq)
            t += period_ns
            while now_ns() < t:
                self.poll()
                time.sleep(0.0003)
        self.poll()

    def enable(self):
        self.safety.notify_with_custom_event_id(iox2.EventId.new(hc.SAFETY_EVENT_ENABLE))


def start_controller(a, prefix, log, extra=()):
    return subprocess.Popen(
        [os.path.join(a.bin_dir, "hfpc-controller"), "--config", a.config, "--mode", "realtime",
         "--duration", "3600", "--set", f"runtime.iceoryx2_prefix={prefix}",
         "--set", f"controller.period_s={PERIOD_S}",
         "--set", f"runtime.realtime_actuation_delay_s={DELAY_S}",
         # The rogue plant reports a fixed state: the limits on what the arm does (tracking
         # error, contact loss) are not under test; the input checks are. A sample older than
         # 20 periods is stale (a Python stall of a few periods is not the fault tried here).
         "--set", "safety.max_tracking_error_m=inf",
         "--set", "safety.max_contact_loss_s=inf",
         "--set", f"safety.max_input_age_s={WATCHDOG * PERIOD_S}", *extra],
        stdin=subprocess.DEVNULL, stdout=log, stderr=log)


def commanding(cmds):
    return [c for c in cmds if c.enable == 1 and c.answers_seq > 0]


def is_zero(c):
    return c.enable == 0 and all(c.voltage_v[j] == 0.0 for j in range(N))


def set_sample(field, value, joint=1):
    """A mutation of one field of the sample (`q`, `qd`, `current_a` of one joint, or the
    force), of the count, or of the header."""
    def m(js, fs):
        if field == "normal_force_n":
            fs.normal_force_n = value
        elif field == "n_joints":
            js.n_joints = value
        elif field in ("q", "qd", "current_a"):
            getattr(js, field)[joint] = value
        else:
            for h in (js.header, fs.header):
                setattr(h, field, value(h) if callable(value) else value)
    return m


def seq_backwards():
    """Each sample of the window numbered one below the one before, from the sample before
    the window (a window starts where the plant's own numbering is not consecutive with the
    last sample this mutated)."""
    state = {"last": -1, "base": 0}

    def m(js, fs):
        own = js.header.seq
        if own != state["last"] + 1:
            state["base"] = own
        state["last"] = own
        js.header.seq = fs.header.seq = max(1, 2 * state["base"] - own - 1)
    return m


#: (name, mutation of each sample in the fault window, what the controller must do)
#: "refuse": refused (counted in `refused_inputs`), answered 0 V or not at all, safe stop;
#: "stale": not a sample of now (counted in `stale_inputs`), answered 0 V, safe stop;
#: "follow": a plant restarted (seq numbers restart), followed; never a non-finite command.
SAMPLE_FAULTS = (
    [(f"sample {label} {kind}", set_sample(field, value), "refuse")
     for field, label in (("q", "position"), ("qd", "velocity"), ("current_a", "current"),
                          ("normal_force_n", "force"))
     for kind, value in (("NaN", float("nan")), ("+inf", float("inf")), ("-inf", float("-inf")),
                         ("huge (1e308)", 1e308))]
    + [("sample joint count 0", set_sample("n_joints", 0), "refuse"),
       ("sample joint count 2", set_sample("n_joints", 2), "refuse"),
       ("sample joint count 2^32-1", set_sample("n_joints", 2**32 - 1), "refuse"),
       ("sample seq going backwards", seq_backwards(), "follow"),
       ("sample seq jumping 2^40 ahead", set_sample("seq", lambda h: h.seq + 2**40), "stale"),
       ("sample time 10 s in the future", set_sample("stamp_ns", lambda h: h.stamp_ns + 10**10),
        "stale"),
       ("sample time near u64 overflow", set_sample("stamp_ns", 2**64 - 1), "stale")])


def plant_try(rp, mutate, expect, rng, proc):
    """One try against the controller: valid samples (it commands), the fault for 20 periods
    plus a random part of a period, valid samples and `hfpc enable` (it commands again)."""
    r = {"survived": False, "invalid_applied": 0, "lost": 0, "safe_ms": None, "refused": 0,
         "missed": 0}
    n_start = len(rp.commands)
    rp.run(0.1)
    if not commanding(rp.commands[n_start:]) and recover_controller(rp) is None:
        return r
    d0 = rp.diag
    n0 = len(rp.commands)
    bad = set()
    t_fault = now_ns()
    rp.run(WATCHDOG * PERIOD_S + rng.uniform(0, PERIOD_S), mutate, bad)
    rp.run(3 * PERIOD_S)  # the answers to the last bad samples
    during = rp.commands[n0:]
    for c in during:
        if (not all(math.isfinite(c.voltage_v[j]) for j in range(N))
                or (c.answers_seq in bad and expect != "follow" and not is_zero(c))):
            r["invalid_applied"] += 1
    seqs = [c.header.seq for c in during]
    r["lost"] = sum(max(0, y - x - 1) for x, y in zip(seqs, seqs[1:]))
    # The safe state: the controller's safe stop (its latch instant) or its first 0 V answer.
    stops = [c.header.sent_ns for c in during if is_zero(c)]
    d1 = rp.diag
    if d1.faults_latched > d0.faults_latched and d1.last_fault_ns >= t_fault:
        stops.append(d1.last_fault_ns)
    if stops and expect != "follow":
        r["safe_ms"] = (min(stops) - t_fault) / 1e6
    r["enables"] = recover_controller(rp)
    rp.poll()
    r["refused"] = rp.diag.refused_inputs - d0.refused_inputs
    r["missed"] = rp.diag.stale_inputs - d0.stale_inputs
    r["survived"] = r["enables"] is not None and proc.poll() is None
    return r


def recover_controller(rp, attempts=3):
    """Valid samples, then `hfpc enable` (docs/safety.md), until the controller commands again
    (a Python stall longer than `safety.max_input_age_s` latches a stale input, as it must).
    Returns the enables it took."""
    for attempt in range(attempts):
        rp.run(5 * PERIOD_S)
        rp.enable()
        n0 = len(rp.commands)
        rp.run(0.1)
        if commanding(rp.commands[n0:]) and rp.commands[-1].enable == 1:
            return attempt + 1
    return None


def rogue_plant_rows(a, rng, prefix, logdir):
    """Every sample fault of SAMPLE_FAULTS, `a.tries` times, against one real controller."""
    log = open(os.path.join(logdir, "hfpc-controller.log"), "wb")
    js0, fs0 = capture_start_state(a, prefix, log)
    if js0 is None:
        print("fault_campaign: no start state from the plant", file=sys.stderr)
        return []
    proc = start_controller(a, prefix, log)
    results = []
    rp = None
    try:
        rp = RoguePlant(prefix, js0, fs0)
        end = time.monotonic() + 30.0
        while rp.diag is None or rp.diag.pid != proc.pid:
            if time.monotonic() > end:
                print("fault_campaign: the controller did not report ready", file=sys.stderr)
                return []
            rp.run(PERIOD_S)
        recover_controller(rp)
        for name, mutate, expect in SAMPLE_FAULTS:
            rows = [plant_try(rp, mutate, expect, rng, proc) for _ in range(a.tries)]
            results.append(summarize(name, rows, expect))
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
        log.close()
        rp = None
        release_prefix(prefix)
    return results


def rogue_commander_rows(a, rng, prefix, logdir):
    """Every command fault against one real plant (restarted by the kill -9 row)."""
    log = open(os.path.join(logdir, "hfpc-plant.log"), "wb")
    watchdog = WATCHDOG
    proc = start_plant(a, prefix, log)
    results = []
    rogue = None
    try:
        rogue = Rogue(prefix)
        if not wait_ready(rogue, proc):
            print("fault_campaign: the plant did not report ready", file=sys.stderr)
            return results
        for name, mutate, expect in COMMAND_FAULTS:
            rows = [run_try(rogue, name, mutate, expect, rng, watchdog, proc) for _ in range(a.tries)]
            results.append(summarize(name, rows, expect))

        # A second commander: iceoryx2 refuses the second publisher (one per service).
        rows = []
        for _ in range(a.tries):
            other = Rogue.__new__(Rogue)
            try:
                rogue.cmd_service.publisher_builder().create()
                rows.append({"survived": proc.poll() is None, "invalid_applied": 1, "lost": 0,
                             "safe_ms": None, "refused": 0})
            except Exception:  # ExceedsMaxSupportedPublishers
                rows.append({"survived": proc.poll() is None, "invalid_applied": 0, "lost": 0,
                             "safe_ms": 0.0, "refused": 1})
        results.append(summarize("second command publisher", rows, "refuse"))

        # A wrong type name / version on the command service: iceoryx2 refuses the open.
        class MotorCommandV2(ctypes.Structure):
            _fields_ = hc.MotorCommand._fields_

            @staticmethod
            def type_name():
                return "hfpc.MotorCommand.v2"
        rows = []
        for _ in range(a.tries):
            try:
                hc.latest_value(rogue.node.service_builder(
                    iox2.ServiceName.new(rogue.names.motor_command()))
                    .publish_subscribe(MotorCommandV2)).open()
                ok = False
            except Exception:
                ok = True
            rows.append({"survived": proc.poll() is None, "invalid_applied": 0 if ok else 1,
                         "lost": 0, "safe_ms": 0.0, "refused": 1 if ok else 0})
        results.append(summarize("wrong type name (hfpc.MotorCommand.v2)", rows, "refuse"))

        # A burst of 10^5 NaN commands as fast as possible, then recovery.
        def burst(c):
            c.voltage_v[0] = float("nan")
        rows = []
        for _ in range(max(1, a.tries // 5)):
            rogue.poll()
            refused0 = rogue.diag.refused_inputs
            n0 = len(rogue.applied)
            t0 = now_ns()
            for _ in range(100_000):
                rogue.command(rogue.last_js.header.seq if rogue.last_js else 1, [0.0] * N, burst)
            time.sleep(0.05)
            rogue.poll()
            during = rogue.applied[n0:]
            bad = sum(1 for _, m in during for j in range(N) if not math.isfinite(m.voltage_v[j]))
            zero = [t for t, m in during if m.enable == 0]
            seqs = [m.header.seq for _, m in during]
            rows.append({"survived": proc.poll() is None, "invalid_applied": bad,
                         "lost": sum(max(0, y - x - 1) for x, y in zip(seqs, seqs[1:])),
                         "safe_ms": (zero[0] - t0) / 1e6 if zero else None,
                         "refused": rogue.diag.refused_inputs - refused0})
            recover(rogue)
        results.append(summarize("burst of 1e5 NaN commands", rows, "refuse"))

        # A subscriber that never reads (a stuck recorder): the plant goes on.
        rows = []
        for _ in range(max(1, a.tries // 5)):
            stuck = rogue.latest(rogue.names.joint_state(), hc.JointState).subscriber_builder() \
                .buffer_size(hc.RECORDER_BUFFER_DEPTH).create()
            rogue.poll()
            c0 = rogue.diag.cycles
            time.sleep(1100 * PERIOD_S)  # > 1024 periods: its queue overflows
            rogue.poll()
            rows.append({"survived": proc.poll() is None and rogue.diag.cycles > c0 + 1000,
                         "invalid_applied": 0, "lost": 0, "safe_ms": 0.0, "refused": 0})
            del stuck
        results.append(summarize("subscriber that never reads", rows, "continue"))

        # kill -9 of the plant at a random instant, restarted (systemd's Restart=on-failure).
        rows = []
        for _ in range(a.tries):
            time.sleep(rng.uniform(0.05, 0.5))
            t0 = now_ns()
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            proc = start_plant(a, prefix, log)
            ready = wait_ready(rogue, proc)
            t_ready = now_ns()
            # Drive it again (a restarted plant numbers its samples from 1 again).
            rogue.last_js = None
            n0 = len(rogue.applied)
            end = now_ns() + int(60 * PERIOD_S * 1e9)
            hold = None
            while now_ns() < end:
                js = rogue.poll()
                if js is None:
                    time.sleep(0.0002)
                    continue
                held = [m for _, m in rogue.applied[n0:] if m.n_joints == N]
                if held and hold is None:
                    hold = [held[0].voltage_v[j] for j in range(N)]
                if hold:
                    rogue.command(js.header.seq, hold)
            driving = [m for _, m in rogue.applied[n0:] if m.enable == 1 and m.answers_seq > 0]
            rows.append({"survived": ready and bool(driving), "invalid_applied": 0, "lost": 0,
                         "safe_ms": (t_ready - t0) / 1e6 if ready else None, "refused": 0})
        results.append(summarize("kill -9 of the plant, restarted", rows, "restart"))
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
        log.close()
        rogue = None  # its node closes here (iceoryx2 removes its own files)
        release_prefix(prefix)
    return results


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin-dir", required=True)
    ap.add_argument("--config", required=True)
    ap.add_argument("--tries", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json")
    ap.add_argument("--markdown")
    ap.add_argument("--part", action="append",
                    choices=("all", "commander", "plant", "estimator", "controller", "kill"),
                    help="the rogue commander's rows, the rogue plant's, the rogue "
                    "estimator's, the rogue controller's, kill -9 in a deployment, or all "
                    "(the table; the default); repeatable")
    a = ap.parse_args()
    rng = random.Random(a.seed)
    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    prefix = f"hfpcf_{os.getpid()}_{a.seed}_"
    logdir = tempfile.mkdtemp(prefix="hfpc_faults_")
    results = []
    parts = set(a.part or ["all"])
    every = "all" in parts
    # Imported here: they import this module's helpers.
    import fault_campaign_adaptation as adaptation
    import fault_campaign_kill as kill
    if every or "commander" in parts:
        results += rogue_commander_rows(a, rng, prefix, logdir)
    if every or "plant" in parts:
        results += rogue_plant_rows(a, rng, prefix + "p_", logdir)
    if every or "estimator" in parts:
        results += adaptation.rogue_estimator_rows(a, rng, prefix + "e_", logdir)
    if every or "controller" in parts:
        results += adaptation.rogue_controller_rows(a, rng, prefix + "c_", logdir)
    if every or "kill" in parts:
        results += kill.kill_rows(a, rng, prefix + "k_", logdir)
    logs = sorted(os.path.join(logdir, f) for f in os.listdir(logdir) if f.endswith(".log"))
    text = "".join(open(f, "rb").read().decode(errors="replace") for f in logs
                   if os.path.exists(f))
    panicked = "panicked" in text
    all_met = bool(results) and all(x["met"] == x["tries"] for x in results) and not panicked
    report = {"seed": a.seed, "tries": a.tries, "panicked": panicked, "all_met": all_met,
              "faults": results, "logs": logs}
    if a.json:
        with open(a.json, "w") as f:
            json.dump(report, f, indent=2)
    md = ["| fault | tries | survived | expectations met | invalid voltage applied / commanded"
          " | data lost (samples) | time to safe state, median / max (ms) | refusals counted"
          " | missed commands / stale samples counted |",
          "|---|---|---|---|---|---|---|---|---|"]
    for x in results:
        safe = ("—" if x["safe_ms_median"] is None
                else f"{x['safe_ms_median']:.1f} / {x['safe_ms_max']:.1f}")
        md.append(f"| {x['fault']} | {x['tries']} | {x['survived']} | {x['met']} | "
                  f"{x['invalid_applied']} | {x['data_lost']} | {safe} | {x['refused']} | {x['missed']} |")
    table = "\n".join(md)
    if a.markdown:
        with open(a.markdown, "w") as f:
            f.write(table + "\n")
    print(table)
    print(f"panics in the services' logs: {'yes' if panicked else 'none'}; all met: {all_met}")
    return 0 if all_met else 1


if __name__ == "__main__":
    sys.exit(main())
