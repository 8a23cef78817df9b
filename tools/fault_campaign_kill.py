"""Fault campaign, kill -9 within a running deployment (imported by tools/fault_campaign.py):
a real `hfpc-plant`, `hfpc-controller` and `hfpc-estimator` in real time (their own iceoryx2
prefix, started as systemd starts them: independent processes), the controller or the
estimator killed with SIGKILL at a seeded random instant and started again at once (what
systemd's `Restart=on-failure` does). This script only observes (every applied voltage, the
diagnostics, the estimates) and raises `hfpc enable` (`SAFETY_EVENT_ENABLE` on `<root>/safety`)
as the operator does after a controller restart.
"""

import math
import os
import signal
import time

import iceoryx2 as iox2
import hfpc_contract as hc

import fault_campaign as fc
from fault_campaign_adaptation import start_estimator, stop

PERIOD_S = fc.PERIOD_S
N = fc.N
now_ns = fc.now_ns


class Observer:
    def __init__(self, prefix):
        self.node = fc.open_node(prefix, "hfpc-observer")
        names = hc.ServiceNames(fc.ROOT)
        latest = lambda name, t: fc.open_latest(self.node, name, t)  # noqa: E731
        self.applied_sub = latest(names.applied_voltage(), hc.MotorCommand) \
            .subscriber_builder().buffer_size(hc.RECORDER_BUFFER_DEPTH).create()
        self.est_sub = latest(names.parameter_estimate(), hc.ParameterEstimate) \
            .subscriber_builder().buffer_size(hc.RECORDER_BUFFER_DEPTH).create()
        self.diag_subs = {r: latest(names.diagnostics(r), hc.NodeDiagnostics)
                          .subscriber_builder().buffer_size(1).create()
                          for r in ("plant", "controller", "estimator")}
        self.safety = fc.open_event(self.node, names.safety(), hc.safety_event) \
            .notifier_builder().create()
        self.applied = []  # MotorCommand, stamped by the plant (header.sent_ns)
        self.estimates = []  # (recv_ns, ParameterEstimate)
        self.diag = {}

    def poll(self):
        self.applied += fc.receive_all(self.applied_sub, hc.MotorCommand)
        t = now_ns()
        self.estimates += [(t, e) for e in fc.receive_all(self.est_sub, hc.ParameterEstimate)]
        for r, sub in self.diag_subs.items():
            d = fc.receive_all(sub, hc.NodeDiagnostics)
            if d:
                self.diag[r] = d[-1]

    def wait(self, dt_s, until=None):
        end = time.monotonic() + dt_s
        while time.monotonic() < end:
            self.poll()
            if until is not None and until():
                return True
            time.sleep(0.001)
        return until is not None and until()

    def enable(self):
        self.safety.notify_with_custom_event_id(iox2.EventId.new(hc.SAFETY_EVENT_ENABLE))

    def ready(self, role, proc):
        d = self.diag.get(role)
        return d is not None and d.pid == proc.pid

    def driving(self, since):
        return [m for m in self.applied[since:] if m.enable == 1 and m.answers_seq > 0]


def start_controller(a, prefix, log):
    # The arm sags on 0 V while the controller is away (docs/safety.md): the limits on what the
    # arm does are widened, the ones on its inputs are not.
    return fc.start_controller(a, prefix, log)


def applied_stats(applied):
    seqs = [m.header.seq for m in applied]
    lost = sum(max(0, y - x - 1) for x, y in zip(seqs, seqs[1:]))
    bad = sum(1 for m in applied for j in range(N) if not math.isfinite(m.voltage_v[j]))
    return lost, bad


def is_zero(m):
    return m.enable == 0 and all(m.voltage_v[j] == 0.0 for j in range(N))


def recover(obs, since, attempts=3):
    """`hfpc enable` until the plant drives again (a Python stall cannot trip the watchdog
    here, a host stall beyond the ride-through can). Returns the enables it took."""
    for attempt in range(attempts):
        obs.wait(5 * PERIOD_S)
        n0 = len(obs.applied)
        obs.enable()
        if obs.wait(0.5, lambda: bool(obs.driving(n0)) and obs.applied[-1].enable == 1):
            return attempt + 1
    return None


def kill_controller_try(a, prefix, log, obs, procs, rng):
    r = {"survived": False, "invalid_applied": 0, "lost": 0, "safe_ms": None, "refused": 0,
         "missed": 0}
    obs.wait(rng.uniform(0.1, 0.6))
    n0 = len(obs.applied)
    d0 = obs.diag["plant"]
    t_kill = now_ns()
    procs["controller"].send_signal(signal.SIGKILL)
    procs["controller"].wait()
    procs["controller"] = start_controller(a, prefix, log)
    new = procs["controller"]
    obs.wait(30.0, lambda: obs.ready("controller", new))
    # The watchdog's 0 V (the kill leaves the plant without commands), then the new controller.
    obs.wait(1.0, lambda: any(is_zero(m) for m in obs.applied[n0:]))
    zero = [m for m in obs.applied[n0:] if is_zero(m)]
    if zero:
        r["safe_ms"] = (zero[0].header.sent_ns - t_kill) / 1e6
    obs.wait(10 * PERIOD_S)
    n_enable = len(obs.applied)
    # Before the enable the new controller's commands must not be applied (latched watchdog).
    first_zero = next((i for i, m in enumerate(obs.applied[n0:]) if is_zero(m)), None)
    if first_zero is not None:
        r["invalid_applied"] += sum(1 for m in obs.applied[n0 + first_zero:n_enable]
                                    if m.enable == 1)
    r["enables"] = recover(obs, n_enable)
    # The new controller adapts again: the estimator follows its signals.
    resumed = obs.wait(1.0, lambda: obs.ready("controller", new) and not (
        obs.diag["controller"].flags & hc.FLAG_ADAPTATION_FROZEN))
    lost, bad = applied_stats(obs.applied[n0:])
    r["lost"] = lost
    r["invalid_applied"] += bad
    r["missed"] = obs.diag["plant"].deadline_misses - d0.deadline_misses
    r["refused"] = obs.diag["plant"].refused_inputs - d0.refused_inputs
    r["resumed"] = resumed
    r["survived"] = (r["enables"] is not None and resumed and new.poll() is None
                     and procs["plant"].poll() is None and procs["estimator"].poll() is None)
    r["why"] = ", ".join(w for w, bad in (
        ("the plant did not drive again", r["enables"] is None),
        ("the new controller's adaptation not active", not resumed),
        ("a service died", new.poll() is not None or procs["plant"].poll() is not None
         or procs["estimator"].poll() is not None)) if bad)
    return r


def kill_estimator_try(a, prefix, log, obs, procs, rng):
    r = {"survived": False, "invalid_applied": 0, "lost": 0, "safe_ms": None, "refused": 0,
         "missed": 0}
    obs.wait(rng.uniform(0.1, 0.6))
    n0 = len(obs.applied)
    e0 = len(obs.estimates)
    d0 = obs.diag["controller"]
    t_kill = now_ns()
    procs["estimator"].send_signal(signal.SIGKILL)
    procs["estimator"].wait()
    procs["estimator"] = start_estimator(a, prefix, log)
    new = procs["estimator"]
    obs.wait(30.0, lambda: obs.ready("estimator", new))

    def resumed():
        # The new instance numbers its estimates from 1 again; one answering a sample.
        after = [(t, e) for t, e in obs.estimates[e0:]]
        restarted = False
        last = None
        for t, e in after:
            if last is not None and e.header.seq < last:
                restarted = True
            last = e.header.seq
            if restarted and e.answers_seq > 0:
                return t
        # The new instance's π̂(0) may be the first estimate seen after the kill.
        for t, e in after:
            if e.header.seq <= 2 and e.answers_seq > 0:
                return t
        return None
    unfroze = obs.wait(2.0, lambda: resumed() is not None and not (
        obs.diag["controller"].flags & hc.FLAG_ADAPTATION_FROZEN))
    t_res = resumed()
    if t_res is not None:
        r["safe_ms"] = (t_res - t_kill) / 1e6
    obs.wait(10 * PERIOD_S)
    during = obs.applied[n0:]
    lost, bad = applied_stats(during)
    r["lost"] = lost
    r["invalid_applied"] = bad
    stopped = [m for m in during if m.enable == 0]
    r["missed"] = obs.diag["controller"].stale_inputs - d0.stale_inputs
    r["refused"] = obs.diag["controller"].refused_inputs - d0.refused_inputs
    # Adaptation resumed: the controller unfroze once the new instance answered (checked in
    # the wait above; a later freeze of a loaded host's late estimate is not this fault's).
    unfrozen = t_res is not None and not (obs.diag["controller"].flags
                                          & hc.FLAG_ADAPTATION_FROZEN)
    r["survived"] = (t_res is not None and unfroze and not stopped and new.poll() is None
                     and procs["plant"].poll() is None and procs["controller"].poll() is None)
    r["why"] = ", ".join(w for w, bad in (
        ("the new estimator answered no sample", t_res is None),
        ("the controller's adaptation not active within 2 s", not unfroze),
        (f"the plant stopped (controller last_fault {obs.diag['controller'].last_fault}, "
         f"plant last_fault {obs.diag['plant'].last_fault})", bool(stopped)),
        ("a service died", new.poll() is not None or procs["plant"].poll() is not None
         or procs["controller"].poll() is not None)) if bad)
    r["frozen_at_end"] = not unfrozen
    if stopped:
        # The plant was never meant to stop: a stall of this host beyond the ride-through can
        # latch a fault; recover for the next try and count it as not survived.
        recover(obs, len(obs.applied))
    return r


def kill_rows(a, rng, prefix, logdir):
    """kill -9 of the controller, then of the estimator, `a.tries` times each."""
    log = open(os.path.join(logdir, "hfpc-deployment.log"), "wb")
    procs = {"estimator": start_estimator(a, prefix, log),
             "controller": start_controller(a, prefix, log),
             "plant": fc.start_plant(a, prefix, log)}
    results = []
    obs = None
    try:
        obs = Observer(prefix)
        if not obs.wait(30.0, lambda: all(obs.ready(r, p) for r, p in procs.items())):
            print("fault_campaign: the deployment did not report ready", flush=True)
            return results
        if not obs.wait(2.0, lambda: bool(obs.driving(0))):
            recover(obs, 0)
        rows = [kill_controller_try(a, prefix, log, obs, procs, rng) for _ in range(a.tries)]
        results.append(fc.summarize("kill -9 of the controller, restarted", rows, "restart"))
        rows = [kill_estimator_try(a, prefix, log, obs, procs, rng) for _ in range(a.tries)]
        results.append(fc.summarize("kill -9 of the estimator, restarted", rows, "restart"))
    finally:
        for p in procs.values():
            stop(p)
        log.close()
        obs = None
        fc.release_prefix(prefix)
    return results
