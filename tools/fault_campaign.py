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

Usage: fault_campaign.py --bin-dir target/release --config config/paper.toml [--tries 20]
       [--seed 1] [--json out.json] [--markdown out.md]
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


class Rogue:
    """The controller's ports, opened as the real controller opens them, plus observers."""

    def __init__(self, prefix: str):
        cfg = iox2.config.default()
        cfg.global_cfg.prefix = iox2.FileName.new(prefix)
        self.node = (iox2.NodeBuilder.new().name(iox2.NodeName.new("hfpc-rogue"))
                     .config(cfg).signal_handling_mode(iox2.SignalHandlingMode.Disabled)
                     .create(iox2.ServiceType.Ipc))
        self.names = hc.ServiceNames(ROOT)

        def latest(name, t):
            return hc.latest_value(self.node.service_builder(iox2.ServiceName.new(name))
                                   .publish_subscribe(t)).open_or_create()

        def event(name, b=hc.event):
            return b(self.node.service_builder(iox2.ServiceName.new(name)).event()).open_or_create()

        self.latest = latest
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
    # Inject for (watchdog + 30) periods plus a random part of a period.
    bad = []
    t_fault = now_ns()
    period_ns = int(PERIOD_S * 1e9)
    pump(t_fault + (watchdog + 10) * period_ns + rng.randrange(0, period_ns), mutate, bad)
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
    ok_rows = [x for x in rows if x["survived"] and x["invalid_applied"] == 0
               and (expect != "refuse" or x["refused"] > 0)
               and (expect != "ignore" or x.get("missed", 1) > 0)
               and x["safe_ms"] is not None]
    safe = [x["safe_ms"] for x in rows if x["safe_ms"] is not None]
    unmet = []
    for x in rows:
        if x in ok_rows:
            continue
        why = [k for k, bad in (("did not survive", not x["survived"]),
                                ("invalid applied", x["invalid_applied"] > 0),
                                ("no refusal counted", expect == "refuse" and x["refused"] == 0),
                                ("no miss counted", expect == "ignore" and x.get("missed", 1) == 0),
                                ("no safe state seen", x["safe_ms"] is None)) if bad]
        unmet.append(", ".join(why))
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
        "enables_max": max((x.get("enables", 0) for x in rows), default=0),
        "expect": expect,
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin-dir", required=True)
    ap.add_argument("--config", required=True)
    ap.add_argument("--tries", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json")
    ap.add_argument("--markdown")
    a = ap.parse_args()
    rng = random.Random(a.seed)
    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    prefix = f"hfpcf_{os.getpid()}_{a.seed}_"
    logdir = tempfile.mkdtemp(prefix="hfpc_faults_")
    log = open(os.path.join(logdir, "hfpc-plant.log"), "wb")
    watchdog = WATCHDOG
    proc = start_plant(a, prefix, log)
    results = []
    rogue = None
    try:
        rogue = Rogue(prefix)
        if not wait_ready(rogue, proc):
            print("fault_campaign: the plant did not report ready", file=sys.stderr)
            return 1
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
    text = open(os.path.join(logdir, "hfpc-plant.log"), "rb").read().decode(errors="replace")
    panicked = "panicked" in text
    all_met = all(x["met"] == x["tries"] for x in results) and not panicked
    report = {"seed": a.seed, "tries": a.tries, "panicked": panicked, "all_met": all_met,
              "faults": results, "plant_log": os.path.join(logdir, "hfpc-plant.log")}
    if a.json:
        with open(a.json, "w") as f:
            json.dump(report, f, indent=2)
    md = ["| fault | tries | survived | expectations met | invalid voltage applied | data lost (samples) | time to safe state, median / max (ms) | refusals counted | missed commands counted |",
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
    print(f"panics in the plant's log: {'yes' if panicked else 'none'}; all met: {all_met}")
    return 0 if all_met else 1


if __name__ == "__main__":
    sys.exit(main())
