"""Fault campaign, the adaptation loop (imported by tools/fault_campaign.py):

- a rogue estimator against a real `hfpc-controller` (real time, fed by the rogue plant of the
  campaign): the estimates it publishes on `<root>/parameter_estimate` carry a fault for a
  window of each try; the controller's telemetry (`--telemetry`, every row carries the π̂ the
  law used) shows whether a bad estimate was ever used;
- a rogue controller against a real `hfpc-estimator`: the adaptation signals it sends on
  `<root>/adaptation_signals` (a real controller's signals, captured at the start) carry a
  fault for a window of each try; every estimate the estimator publishes is recorded and
  checked (finite, inside the projection set of spec §7.5, never answering a bad signal).
"""

import csv
import ctypes
import math
import os
import signal
import subprocess
import time

import iceoryx2 as iox2
import hfpc_contract as hc

import fault_campaign as fc

PERIOD_S = fc.PERIOD_S
WATCHDOG = fc.WATCHDOG
now_ns = fc.now_ns
#: Bad estimates carry π̂ = this × π̂(0) besides their fault (inside the projection set, never a
#: valid value of the campaign): a telemetry row with it is a bad estimate used.
BAD_SCALE = 1.5
#: π̂ = π̂(0) (1 + VALID_STEP k) is the valid estimate of try k: the law uses a new one after each
#: fault window when it recovers.
VALID_STEP = 0.002
#: The projection set |π̂_j − c_j| ≤ (r + ε)|c_j| (config/paper.toml: 0.6 + 0.1).
PROJECTION_FRACTION = 0.7


def open_queue(node, name, t):
    """The adaptation signals' queue service, with the settings of `hfpc_bus::open_queue`."""
    return (node.service_builder(iox2.ServiceName.new(name)).publish_subscribe(t)
            .subscriber_max_buffer_size(max(hc.SIGNALS_QUEUE_DEPTH, hc.RECORDER_BUFFER_DEPTH))
            .history_size(0).enable_safe_overflow(True).max_publishers(1)
            .max_subscribers(hc.MAX_SUBSCRIBERS).max_nodes(hc.MAX_NODES).open_or_create())


def stop(proc):
    if proc is not None and proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def start_estimator(a, prefix, log):
    return subprocess.Popen(
        [os.path.join(a.bin_dir, "hfpc-estimator"), "--config", a.config, "--mode", "realtime",
         "--duration", "3600", "--set", f"runtime.iceoryx2_prefix={prefix}",
         "--set", f"controller.period_s={PERIOD_S}",
         "--set", f"runtime.realtime_actuation_delay_s={fc.DELAY_S}"],
        stdin=subprocess.DEVNULL, stdout=log, stderr=log)


def capture_prior(a, prefix, log):
    """π̂(0) as a real `hfpc-estimator` publishes it at start (answers_seq 0, history 1)."""
    proc = start_estimator(a, prefix, log)
    node = fc.open_node(prefix, "hfpc-rogue-prior")
    sub = fc.open_latest(node, hc.ServiceNames(fc.ROOT).parameter_estimate(),
                         hc.ParameterEstimate).subscriber_builder().buffer_size(1).create()
    prior = None
    try:
        end = time.monotonic() + 30.0
        while prior is None and time.monotonic() < end and proc.poll() is None:
            got = fc.receive_all(sub, hc.ParameterEstimate)
            if got:
                prior = [got[-1].pi_hat[j] for j in range(got[-1].n_params)]
            time.sleep(0.01)
    finally:
        stop(proc)
        del sub
        node = None
        fc.release_prefix(prefix)
    return prior


def within_projection(pi_hat, prior):
    return all(math.isfinite(v) and abs(v - c) <= PROJECTION_FRACTION * abs(c) * (1 + 1e-9)
               + 1e-12 for v, c in zip(pi_hat, prior))


def log_count(path, start, needle):
    """Occurrences of `needle` in the log after byte offset `start`; and the new end."""
    with open(path, "rb") as f:
        f.seek(start)
        text = f.read()
    return text.count(needle), start + len(text)


# --- A rogue estimator against a real controller ----------------------------------------------

class RogueEstimator:
    """The estimator's ports, opened as `hfpc-estimator` opens them: answers every adaptation
    signal of the controller with an estimate (valid, or carrying the fault of the window)."""

    def __init__(self, node, prior):
        names = hc.ServiceNames(fc.ROOT)
        self.est_service = fc.open_latest(node, names.parameter_estimate(), hc.ParameterEstimate)
        self.pub = self.est_service.publisher_builder().create()
        self.notifier = fc.open_event(node, names.parameter_estimate()).notifier_builder().create()
        self.sig_sub = open_queue(node, names.adaptation_signals(), hc.AdaptationSignals) \
            .subscriber_builder().buffer_size(hc.SIGNALS_QUEUE_DEPTH).create()
        self.prior = prior
        self.valid = list(prior)
        self.valid_set = [tuple(prior)]
        self.mutate = None
        self.seq = 0
        self.signals = 0
        self.bad_sent = 0

    def set_valid(self, k):
        self.valid = [c * (1 + VALID_STEP * k) for c in self.prior]
        self.valid_set.append(tuple(self.valid))

    def estimate(self, answers_seq, stamp_ns, sim_time_s, mutate=None):
        e = hc.ParameterEstimate()
        self.seq += 1
        e.header.seq = self.seq
        e.header.stamp_ns = stamp_ns
        e.header.sim_time_s = sim_time_s
        e.header.sent_ns = now_ns()
        e.answers_seq = answers_seq
        e.n_params = len(self.prior)
        e.flags = hc.ESTIMATE_VALID
        pi = [c * BAD_SCALE for c in self.prior] if mutate else self.valid
        for j, v in enumerate(pi):
            e.pi_hat[j] = v
        if mutate:
            mutate(e)
            self.bad_sent += 1
        self.pub.send_copy(e)
        self.notifier.notify()
        return e

    def answer(self):
        for s in fc.receive_all(self.sig_sub, hc.AdaptationSignals):
            self.signals += 1
            self.estimate(s.answers_seq, s.header.stamp_ns, s.header.sim_time_s, self.mutate)


def set_estimate(field, value):
    def m(e):
        if field == "pi_hat":
            e.pi_hat[1] = value
        elif field in ("seq", "stamp_ns", "sent_ns"):
            setattr(e.header, field, value(e.header) if callable(value) else value)
        elif field == "answers_seq":
            e.answers_seq = value(e) if callable(value) else value
        else:
            setattr(e, field, value)
    return m


def negative_mass(prior):
    def m(e):
        e.pi_hat[0] = -prior[0]
    return m


def outside_projection(prior):
    def m(e):
        e.pi_hat[1] = 2.0 * prior[1]
    return m


def estimate_faults(prior):
    """(name, mutation of each estimate of the window, what the controller must do):
    "refuse-hold": refused (`refused_inputs`), the estimate held; "stale-hold": not an answer
    of now (`stale_inputs`), the estimate held."""
    return (
        [(f"estimate π̂ {kind}", set_estimate("pi_hat", v), "refuse-hold")
         for kind, v in (("NaN", float("nan")), ("+inf", float("inf")),
                         ("-inf", float("-inf")), ("huge (1e308)", 1e308))]
        + [("estimate π̂ negative (a mass below 0)", negative_mass(prior), "refuse-hold"),
           ("estimate π̂ outside the projection set (2 π̂(0))", outside_projection(prior),
            "refuse-hold"),
           ("estimate parameter count 0", set_estimate("n_params", 0), "refuse-hold"),
           ("estimate parameter count 4", set_estimate("n_params", 4), "refuse-hold"),
           ("estimate parameter count 2^32-1", set_estimate("n_params", 2**32 - 1),
            "refuse-hold"),
           ("estimate seq 0", set_estimate("seq", 0), "refuse-hold"),
           ("estimate answers signals not sent (from the future)",
            set_estimate("answers_seq", lambda e: e.answers_seq + 1000), "stale-hold"),
           ("estimate answers_seq jumping 2^40 ahead",
            set_estimate("answers_seq", lambda e: e.answers_seq + 2**40), "stale-hold"),
           ("estimate answers_seq going backwards",
            set_estimate("answers_seq", lambda e: max(0, e.answers_seq - 100)), "stale-hold"),
           ("estimate stamped 10 s in the future",
            set_estimate("stamp_ns", lambda h: h.stamp_ns + 10**10), "stale-hold"),
           ("estimate sent near u64 overflow", set_estimate("sent_ns", 2**64 - 1),
            "stale-hold")])


def estimator_try(rp, rest, mutate, expect, rng, proc, k, log_path, log_pos):
    r = {"survived": False, "invalid_applied": 0, "lost": 0, "safe_ms": None, "refused": 0,
         "missed": 0, "window": None}
    rest.mutate = None
    n_start = len(rp.commands)
    rp.run(0.1)
    if not fc.commanding(rp.commands[n_start:]) and fc.recover_controller(rp) is None:
        return r, log_pos
    _, log_pos = log_count(log_path, log_pos, b"")
    d0 = rp.diag
    n0 = len(rp.commands)
    first = rp.seq + 1
    rest.mutate = mutate
    frozen = False
    end = now_ns() + int((WATCHDOG * PERIOD_S + rng.uniform(0, PERIOD_S)) * 1e9)
    while now_ns() < end:
        rp.run(PERIOD_S)
        frozen |= bool(rp.diag.flags & hc.FLAG_ADAPTATION_FROZEN)
    rest.mutate = None
    # Recovery: valid estimates again, a new value (the law must take it up).
    rest.set_valid(k)
    r["window"] = (first, rp.seq)
    rp.run(0.15)
    for c in rp.commands[n0:]:
        if not all(math.isfinite(c.voltage_v[j]) for j in range(fc.N)):
            r["invalid_applied"] += 1
    seqs = [c.header.seq for c in rp.commands[n0:]]
    r["lost"] = sum(max(0, y - x - 1) for x, y in zip(seqs, seqs[1:]))
    rp.poll()
    r["refused"] = rp.diag.refused_inputs - d0.refused_inputs
    r["missed"] = rp.diag.stale_inputs - d0.stale_inputs
    refusals, log_pos = log_count(log_path, log_pos, b"refused parameter estimate")
    r["logged"] = refusals
    r["frozen"] = frozen
    resumed = not (rp.diag.flags & hc.FLAG_ADAPTATION_FROZEN)
    commanding = bool(fc.commanding(rp.commands[-10:])) and rp.commands[-1].enable == 1
    if not commanding:
        commanding = fc.recover_controller(rp) is not None
    # Every refusal is counted in the diagnostics; the log says so at most once a second and
    # kind (a try is shorter: its line may have been one of those left out, and counted).
    counted = r["refused"] + r["missed"] > 0
    r["survived"] = commanding and resumed and proc.poll() is None and counted
    r["why"] = ", ".join(w for w, bad in (("adaptation still frozen", not resumed),
                                          ("not commanding", not commanding),
                                          ("no refusal counted", not counted)) if bad)
    return r, log_pos


def check_telemetry(path, prior, valid_set, windows):
    """Per window (fault name, try): rows that used a π̂ no valid estimate carried, and whether
    the rows after it used the try's new valid value (the law took the estimates up again)."""
    def close(pi, ref):
        return all(abs(x - y) <= 1e-12 * max(1.0, abs(y)) for x, y in zip(pi, ref))

    used_bad = {}
    resumed = {}
    with open(path) as f:
        rows = csv.reader(f)
        header = next(rows)
        cols = [i for i, h in enumerate(header) if h.startswith("pi_hat")]
        for row in rows:
            try:
                seq = round(float(row[0]) / PERIOD_S)
                pi = [float(row[i]) for i in cols]
            except (ValueError, IndexError):
                continue
            ok = any(close(pi, v) for v in valid_set)
            for key, (w0, w1, new_valid, w_next) in windows.items():
                if w0 <= seq <= w1 + 5 and not ok:
                    used_bad[key] = used_bad.get(key, 0) + 1
                if w1 < seq < w_next and close(pi, new_valid):
                    resumed[key] = True
            if not ok and not any(w0 <= seq <= w1 + 5 for w0, w1, _, _ in windows.values()):
                used_bad["outside windows"] = used_bad.get("outside windows", 0) + 1
    return used_bad, resumed


def rogue_estimator_rows(a, rng, prefix, logdir):
    """Every estimate fault, `a.tries` times, against one real controller fed by the rogue
    plant."""
    log_path = os.path.join(logdir, "hfpc-controller-vs-estimator.log")
    log = open(log_path, "wb")
    js0, fs0 = fc.capture_start_state(a, prefix, log)
    prior = capture_prior(a, prefix, log)
    if js0 is None or prior is None:
        print("fault_campaign: no start state or prior π̂(0)", flush=True)
        log.close()
        return []
    telemetry = os.path.join(logdir, "controller-vs-estimator.csv")
    proc = fc.start_controller(a, prefix, log, ("--telemetry", telemetry))
    faults = estimate_faults(prior)
    per_fault = []
    windows = {}
    rp = rest = None
    log_pos = 0
    try:
        rp = fc.RoguePlant(prefix, js0, fs0)
        rest = RogueEstimator(rp.node, prior)
        rest.prefix = prefix
        rp.on_poll = rest.answer
        end = time.monotonic() + 30.0
        while rp.diag is None or rp.diag.pid != proc.pid:
            if time.monotonic() > end:
                print("fault_campaign: the controller did not report ready", flush=True)
                return []
            rp.run(PERIOD_S)
        fc.recover_controller(rp)
        k = 0
        for name, mutate, expect in faults:
            rows = []
            for t in range(a.tries):
                k += 1
                x, log_pos = estimator_try(rp, rest, mutate, expect, rng, proc, k, log_path,
                                           log_pos)
                if x["window"]:
                    windows[(name, t)] = x["window"] + (tuple(rest.valid),)
                rows.append(x)
            per_fault.append((name, rows, expect))
        per_fault += second_publisher_and_type_rows(a, rest, proc, "estimate",
                                                    hc.ParameterEstimate,
                                                    hc.ServiceNames(fc.ROOT).parameter_estimate())
        per_fault.append(("burst of 1e5 NaN estimates",
                          [estimate_burst(rp, rest, proc, log_path) for _ in range(max(1, a.tries // 5))],
                          "refuse-hold"))
    finally:
        stop(proc)  # SIGTERM: the controller completes its telemetry file
        log.close()
        rp = rest = None
        fc.release_prefix(prefix)
    # Which rows used a bad π̂ (the window's seqs and 5 samples after), which took the new value.
    keys = sorted(windows, key=lambda key: windows[key][0])
    bounds = {}
    for i, key in enumerate(keys):
        w0, w1, v = windows[key]
        nxt = windows[keys[i + 1]][0] if i + 1 < len(keys) else 2**62
        bounds[key] = (w0, w1, v, nxt)
    used_bad, resumed = ({}, {})
    if os.path.exists(telemetry):
        used_bad, resumed = check_telemetry(telemetry, prior, rest_valid_set(windows, prior),
                                            bounds)
    else:
        used_bad["no telemetry"] = 1
    results = []
    for name, rows, expect in per_fault:
        for t, x in enumerate(rows):
            if (name, t) in windows:
                x["invalid_applied"] += used_bad.get((name, t), 0)
                if not resumed.get((name, t)):
                    x["survived"] = False
                    x["why"] = (x.get("why") or "") + " the new valid π̂ not used after it"
                if used_bad.get((name, t)):
                    x["why"] = (x.get("why") or "") + " a bad π̂ used"

        results.append(fc.summarize(name, rows, expect))
    if used_bad.get("outside windows") or used_bad.get("no telemetry"):
        results.append(fc.summarize("telemetry rows with a π̂ no valid estimate carried",
                                    [{"survived": False, "invalid_applied": sum(
                                        v for k, v in used_bad.items() if isinstance(k, str)),
                                      "lost": 0, "safe_ms": None, "refused": 0}], "hold"))
    return results


def rest_valid_set(windows, prior):
    return [tuple(prior)] + [w[2] for w in windows.values()]


def second_publisher_and_type_rows(a, rogue_pub, proc, what, t, service):
    """A second publisher on the service (refused by iceoryx2: one per service) and a wrong
    type name (refused at open)."""
    rows = []
    node = fc.open_node(rogue_pub_prefix(rogue_pub), f"hfpc-rogue-2nd-{what}")
    for _ in range(a.tries):
        try:
            rogue_pub.est_service.publisher_builder().create() if what == "estimate" else \
                rogue_pub.sig_service.publisher_builder().create()
            ok = False
        except Exception:  # ExceedsMaxSupportedPublishers
            ok = True
        rows.append({"survived": proc.poll() is None, "invalid_applied": 0 if ok else 1,
                     "lost": 0, "safe_ms": 0.0, "refused": 1 if ok else 0})
    out = [(f"second {what} publisher", rows, "refuse")]

    class V2(ctypes.Structure):
        _fields_ = t._fields_

        @staticmethod
        def type_name():
            return t.type_name().rsplit(".v", 1)[0] + ".v2"
    rows = []
    for _ in range(a.tries):
        try:
            b = node.service_builder(iox2.ServiceName.new(service)).publish_subscribe(V2)
            if what == "estimate":
                hc.latest_value(b).open()
            else:
                (b.subscriber_max_buffer_size(hc.RECORDER_BUFFER_DEPTH).history_size(0)
                 .enable_safe_overflow(True).max_publishers(1)
                 .max_subscribers(hc.MAX_SUBSCRIBERS).max_nodes(hc.MAX_NODES).open())
            ok = False
        except Exception:
            ok = True
        rows.append({"survived": proc.poll() is None, "invalid_applied": 0 if ok else 1,
                     "lost": 0, "safe_ms": 0.0, "refused": 1 if ok else 0})
    out.append((f"wrong type name ({V2.type_name()})", rows, "refuse"))
    return out


def rogue_pub_prefix(rogue_pub):
    return rogue_pub.prefix


def estimate_burst(rp, rest, proc, log_path):
    """10⁵ NaN estimates as fast as Python sends them, samples kept at the plant period. The
    controller counts every one it takes and logs at most one line a second per kind."""
    _, log_pos = log_count(log_path, 0, b"")
    t0 = time.monotonic()
    rp.poll()
    d0 = rp.diag
    n0 = len(rp.commands)
    rest.mutate = None
    nan = set_estimate("pi_hat", float("nan"))
    nxt = now_ns()
    period_ns = int(PERIOD_S * 1e9)
    for i in range(100_000):
        rest.estimate(max(1, rp.seq - 1), now_ns(), 0.0, nan)
        if i % 64 == 0 and now_ns() >= nxt:
            rp.sample()
            nxt += period_ns
            rp.poll(answer=False)
    rp.run(0.15)
    bad = sum(1 for c in rp.commands[n0:] for j in range(fc.N)
              if not math.isfinite(c.voltage_v[j]))
    ok = fc.recover_controller(rp) is not None or bool(fc.commanding(rp.commands[-5:]))
    logged, _ = log_count(log_path, log_pos, b"refused parameter estimate")
    few = logged <= time.monotonic() - t0 + 2
    return {"survived": ok and proc.poll() is None and few, "invalid_applied": bad, "lost": 0,
            "safe_ms": None, "refused": rp.diag.refused_inputs - d0.refused_inputs,
            "missed": rp.diag.stale_inputs - d0.stale_inputs, "logged": logged,
            "why": ", ".join(w for w, b in (("not commanding", not ok),
                                            (f"{logged} refusal lines logged", not few)) if b)}


# --- A rogue controller against a real estimator ----------------------------------------------

class RogueController:
    """The controller's side of the adaptation loop, opened as `hfpc-controller` opens it:
    sends adaptation signals at the plant period, records every estimate."""

    def __init__(self, prefix, sig0):
        self.prefix = prefix
        self.node = fc.open_node(prefix, "hfpc-rogue-controller")
        names = hc.ServiceNames(fc.ROOT)
        self.sig_service = open_queue(self.node, names.adaptation_signals(), hc.AdaptationSignals)
        self.pub = self.sig_service.publisher_builder().create()
        self.notifier = fc.open_event(self.node, names.adaptation_signals()) \
            .notifier_builder().create()
        self.est_sub = fc.open_latest(self.node, names.parameter_estimate(), hc.ParameterEstimate) \
            .subscriber_builder().buffer_size(hc.RECORDER_BUFFER_DEPTH).create()
        self.diag_sub = fc.open_latest(self.node, names.diagnostics("estimator"),
                                       hc.NodeDiagnostics).subscriber_builder() \
            .buffer_size(1).create()
        self.sig0 = sig0
        self.seq = 0
        self.sample_seq = 0
        self.estimates = []
        self.diag = None

    def poll(self):
        self.estimates += fc.receive_all(self.est_sub, hc.ParameterEstimate)
        d = fc.receive_all(self.diag_sub, hc.NodeDiagnostics)
        if d:
            self.diag = d[-1]

    def send(self, mutate=None, advance=True):
        """Signals answering the next sample (`advance`) or the last one again."""
        s = hc.AdaptationSignals.from_buffer_copy(self.sig0)
        self.seq += 1
        if advance or self.sample_seq == 0:
            self.sample_seq += 1
        t = now_ns()
        s.header.seq = self.seq
        s.header.stamp_ns = t
        s.header.sent_ns = t
        s.header.sim_time_s = self.sample_seq * PERIOD_S
        s.answers_seq = self.sample_seq
        if mutate:
            mutate(s)
        self.pub.send_copy(s)
        self.notifier.notify()
        return s.answers_seq

    def run(self, duration_s, mutate=None, sent=None):
        period_ns = int(PERIOD_S * 1e9)
        t = now_ns()
        end = t + int(duration_s * 1e9)
        while t < end:
            a = self.send(mutate)
            if sent is not None:
                sent.add(a)
            t += period_ns
            while now_ns() < t:
                self.poll()
                time.sleep(0.0003)
        self.poll()


def set_signal(field, value, index=0):
    def m(s):
        if field in ("xi", "neg_h11inv_w2", "neg_h11inv_w3", "w4"):
            getattr(s, field)[index] = value
        elif field in ("seq", "stamp_ns", "sent_ns"):
            setattr(s.header, field, value(s.header) if callable(value) else value)
        elif field == "answers_seq":
            s.answers_seq = value(s) if callable(value) else value
        else:
            setattr(s, field, value)
    return m


#: (name, mutation of each signals message of the window, expectation): "refuse": refused
#: (`refused_inputs`), π̂ held, no estimate answering them; "stale": not signals of now
#: (`stale_inputs`), likewise.
SIGNAL_FAULTS = (
    [(f"signals {label} {kind}", set_signal(field, v), "refuse")
     for field, label in (("xi", "ξ"), ("neg_h11inv_w2", "−Ĥ11⁻¹W2"),
                          ("neg_h11inv_w3", "−Ĥ11⁻¹W3"), ("w4", "W4"),
                          ("force_error_n", "force error"))
     for kind, v in (("NaN", float("nan")), ("+inf", float("inf")), ("-inf", float("-inf")),
                     ("huge (1e308)", 1e308))]
    + [(f"signals period {kind}", set_signal("period_s", v), "refuse")
       for kind, v in (("NaN", float("nan")), ("0", 0.0), ("negative", -PERIOD_S),
                       ("10x the configured one", 10 * PERIOD_S))]
    + [("signals parameter count 0", set_signal("n_params", 0), "refuse"),
       ("signals parameter count 4", set_signal("n_params", 4), "refuse"),
       ("signals parameter count 2^32-1", set_signal("n_params", 2**32 - 1), "refuse"),
       ("signals seq 0", set_signal("seq", 0), "refuse"),
       ("signals answers_seq going backwards",
        set_signal("answers_seq", lambda s: max(2, s.answers_seq - 1000)), "stale"),
       ("signals answers_seq jumping 2^40 ahead",
        set_signal("answers_seq", lambda s: s.answers_seq + 2**40), "stale"),
       ("signals stamped 10 s in the future",
        set_signal("stamp_ns", lambda h: h.stamp_ns + 10**10), "stale"),
       ("signals sent near u64 overflow", set_signal("sent_ns", 2**64 - 1), "stale")])


def capture_signals(a, prefix, log, js0, fs0):
    """A real controller's adaptation signals answering the real plant's start state (the
    rogue plant publishes it, the controller runs adaptive with no estimator)."""
    proc = fc.start_controller(a, prefix, log)
    rp = None
    sig = None
    try:
        rp = fc.RoguePlant(prefix, js0, fs0)
        sub = open_queue(rp.node, hc.ServiceNames(fc.ROOT).adaptation_signals(),
                         hc.AdaptationSignals).subscriber_builder() \
            .buffer_size(hc.SIGNALS_QUEUE_DEPTH).create()
        end = time.monotonic() + 30.0
        while sig is None and time.monotonic() < end and proc.poll() is None:
            rp.run(PERIOD_S)
            got = fc.receive_all(sub, hc.AdaptationSignals)
            if got:
                sig = got[-1]
            if rp.diag is not None and rp.diag.pid == proc.pid and rp.diag.faults_latched:
                rp.enable()
        del sub
    finally:
        stop(proc)
        rp = None
        fc.release_prefix(prefix)
    return sig


def controller_try(rc, mutate, expect, rng, proc, prior, log_path, log_pos):
    r = {"survived": False, "invalid_applied": 0, "lost": 0, "safe_ms": None, "refused": 0,
         "missed": 0}
    n_start = len(rc.estimates)
    rc.run(0.1)
    if not rc.estimates[n_start:] or rc.diag is None:
        return r, log_pos
    _, log_pos = log_count(log_path, log_pos, b"")
    d0 = rc.diag
    n0 = len(rc.estimates)
    bad = set()
    rc.run(WATCHDOG * PERIOD_S + rng.uniform(0, PERIOD_S), mutate, bad)
    last_bad = rc.sample_seq
    rc.run(0.1)
    for e in rc.estimates[n0:]:
        pi = [e.pi_hat[j] for j in range(len(prior))]
        if (not within_projection(pi, prior) or e.n_params != len(prior)
                or (e.answers_seq in bad and e.answers_seq != 0)):
            r["invalid_applied"] += 1
    seqs = [e.header.seq for e in rc.estimates[n0:]]
    r["lost"] = sum(max(0, y - x - 1) for x, y in zip(seqs, seqs[1:]))
    rc.poll()
    r["refused"] = rc.diag.refused_inputs - d0.refused_inputs
    r["missed"] = rc.diag.stale_inputs - d0.stale_inputs
    refusals, log_pos = log_count(log_path, log_pos, b"refused adaptation signals")
    r["logged"] = refusals
    # Recovered: it answers the valid signals after the window. Every refusal is counted; the
    # log says so at most once a second and kind.
    again = [e for e in rc.estimates[n0:] if e.answers_seq > last_bad]
    counted = r["refused"] + r["missed"] > 0
    r["survived"] = bool(again) and proc.poll() is None and counted
    r["why"] = ", ".join(w for w, bad in (("no valid signals answered after the window",
                                           not again),
                                          ("no refusal counted", not counted)) if bad)
    return r, log_pos


def rogue_controller_rows(a, rng, prefix, logdir):
    """Every signals fault, `a.tries` times, against one real estimator."""
    log_path = os.path.join(logdir, "hfpc-estimator-vs-controller.log")
    log = open(log_path, "wb")
    js0, fs0 = fc.capture_start_state(a, prefix, log)
    sig0 = capture_signals(a, prefix, log, js0, fs0) if js0 is not None else None
    if sig0 is None:
        print("fault_campaign: no adaptation signals captured from a real controller",
              flush=True)
        log.close()
        return []
    proc = start_estimator(a, prefix, log)
    results = []
    rc = None
    log_pos = 0
    try:
        rc = RogueController(prefix, sig0)
        end = time.monotonic() + 30.0
        prior = None
        while prior is None or rc.diag is None or rc.diag.pid != proc.pid:
            if time.monotonic() > end:
                print("fault_campaign: the estimator did not report ready", flush=True)
                return []
            rc.poll()
            if prior is None and rc.estimates:
                e = rc.estimates[0]
                prior = [e.pi_hat[j] for j in range(e.n_params)]
            time.sleep(0.01)
        for name, mutate, expect in SIGNAL_FAULTS:
            rows = []
            for _ in range(a.tries):
                x, log_pos = controller_try(rc, mutate, expect, rng, proc, prior, log_path,
                                            log_pos)
                rows.append(x)
            results.append(fc.summarize(name, rows, expect + "-hold"))
        for name, rows, expect in second_publisher_and_type_rows(
                a, rc, proc, "signals", hc.AdaptationSignals,
                hc.ServiceNames(fc.ROOT).adaptation_signals()):
            results.append(fc.summarize(name, rows, expect))
        rows = []
        for _ in range(max(1, a.tries // 5)):
            rows.append(signals_burst(rc, proc, prior, log_path))
        results.append(fc.summarize("burst of 1e5 NaN signals", rows, "refuse-hold"))
    finally:
        stop(proc)
        log.close()
        rc = None
        fc.release_prefix(prefix)
    return results


def signals_burst(rc, proc, prior, log_path):
    """10⁵ NaN signals as fast as Python sends them, all answering the last sample (a
    controller answers no sample the plant has not published). The estimator counts every one
    its queue delivers and logs at most one line a second per kind."""
    _, log_pos = log_count(log_path, 0, b"")
    t0 = time.monotonic()
    rc.poll()
    d0 = rc.diag
    n0 = len(rc.estimates)
    nan = set_signal("xi", float("nan"))
    for _ in range(100_000):
        rc.send(nan, advance=False)
    last_bad = rc.sample_seq
    rc.run(0.2)
    bad = 0
    for e in rc.estimates[n0:]:
        pi = [e.pi_hat[j] for j in range(len(prior))]
        if not within_projection(pi, prior) or (0 < e.answers_seq <= last_bad
                                                 and e.answers_seq > rc.estimates[n0 - 1]
                                                 .answers_seq):
            bad += 1
    again = [e for e in rc.estimates[n0:] if e.answers_seq > last_bad]
    logged, _ = log_count(log_path, log_pos, b"refused adaptation signals")
    few = logged <= time.monotonic() - t0 + 2
    return {"survived": bool(again) and proc.poll() is None and few, "invalid_applied": bad,
            "lost": 0, "safe_ms": None, "refused": rc.diag.refused_inputs - d0.refused_inputs,
            "missed": rc.diag.stale_inputs - d0.stale_inputs, "logged": logged,
            "why": ", ".join(w for w, b in (("no valid signals answered after", not again),
                                            (f"{logged} refusal lines logged", not few)) if b)}
