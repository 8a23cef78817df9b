#!/usr/bin/env python3
"""Cross-language check of the hfpc bus (run by tests/bus_python.rs).

Opens `<root>/joint_state` in the iceoryx2 prefix given, waits for the JointState the Rust test
publishes (seq = --seq, n_joints = 3, q[i] = 0.1 (i+1), qd[i] = -0.01 (i+1),
current_a[i] = 1.5 + i), checks every field, then publishes a MotorCommand answering it
(voltages 1.0, -2.0, 3.5, enable) on `<root>/motor_command` until the Rust side acknowledges
with JointState seq + 1. Exit 0 on success, 1 on a mismatch or timeout (message on stderr),
77 when the iceoryx2 or the hfpc_contract Python package is missing (`python3 -m pip install
./python` installs the contract).
"""

import argparse
import ctypes
import sys
import time

try:
    import iceoryx2 as iox2
except ImportError:
    print("cannot run: the iceoryx2 Python package is missing (pip install iceoryx2==0.10.0)",
          file=sys.stderr)
    sys.exit(77)

try:
    from hfpc_contract import JointState, MotorCommand, NodeDiagnostics, latest_value
except ImportError:
    print("cannot run: the hfpc_contract Python package is missing (python3 -m pip install ./python)",
          file=sys.stderr)
    sys.exit(77)


def fail(msg: str) -> None:
    print(f"bus_check: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--prefix", required=True)
    ap.add_argument("--root", required=True)
    ap.add_argument("--seq", type=int, required=True)
    ap.add_argument("--sizes", required=True, help="Name=bytes,... from Rust's size_of")
    ap.add_argument("--timeout", type=float, default=10.0)
    a = ap.parse_args()

    for item in a.sizes.split(","):
        name, size = item.split("=")
        cls = {"JointState": JointState, "MotorCommand": MotorCommand,
               "NodeDiagnostics": NodeDiagnostics}[name]
        if ctypes.sizeof(cls) != int(size):
            fail(f"{name}: ctypes size {ctypes.sizeof(cls)} != Rust size {size}")

    cfg = iox2.config.default()
    cfg.global_cfg.prefix = iox2.FileName.new(a.prefix)
    node = iox2.NodeBuilder.new().config(cfg).create(iox2.ServiceType.Ipc)
    js_service = latest_value(
        node.service_builder(iox2.ServiceName.new(f"{a.root}/joint_state"))
        .publish_subscribe(JointState)).open()
    cmd_service = latest_value(
        node.service_builder(iox2.ServiceName.new(f"{a.root}/motor_command"))
        .publish_subscribe(MotorCommand)).open()
    sub = js_service.subscriber_builder().buffer_size(1).create()  # latest value
    pub = cmd_service.publisher_builder().create()

    deadline = time.monotonic() + a.timeout
    got = None
    while got is None:
        if time.monotonic() > deadline:
            fail(f"no JointState seq {a.seq} within {a.timeout} s")
        sample = sub.receive()
        if sample is None:
            time.sleep(0.005)
            continue
        js = sample.payload().contents
        if js.header.seq == a.seq:
            got = js
    if got.n_joints != 3:
        fail(f"n_joints {got.n_joints}")
    for i in range(3):
        for field, want in (("q", 0.1 * (i + 1)), ("qd", -0.01 * (i + 1)),
                            ("current_a", 1.5 + i)):
            v = getattr(got, field)[i]
            if abs(v - want) > 1e-15:
                fail(f"{field}[{i}] = {v}, expected {want}")
    if got.header.sim_time_s != 1e-3 * a.seq:
        fail(f"sim_time_s {got.header.sim_time_s}")
    print(f"bus_check: read JointState seq {got.header.seq} q={list(got.q)[:3]}")

    seq = 0
    while time.monotonic() < deadline:
        seq += 1
        cmd = MotorCommand()
        cmd.header.seq = seq
        cmd.header.stamp_ns = got.header.stamp_ns
        cmd.header.sim_time_s = got.header.sim_time_s
        cmd.header.sent_ns = time.monotonic_ns()
        cmd.answers_seq = got.header.seq
        cmd.n_joints = 3
        cmd.enable = 1
        for i, v in enumerate((1.0, -2.0, 3.5)):
            cmd.voltage_v[i] = v
        pub.loan_uninit().write_payload(cmd).send()
        time.sleep(0.01)
        while True:
            sample = sub.receive()
            if sample is None:
                break
            if sample.payload().contents.header.seq == a.seq + 1:
                print("bus_check: Rust acknowledged the MotorCommand")
                return
    fail("no acknowledgement from Rust")


if __name__ == "__main__":
    main()
