"""A real Foxglove WebSocket client (`websockets`, the v1 protocol of `foxglove.websocket.v1`,
which the SDK names `foxglove.sdk.v1`) on the
viewer of a lockstep `hfpc run --foxglove`: it connects, reads the advertised channels,
subscribes to the joint states, the link frames, the scene and the robot description, and
checks them — the tool frame composed from each FrameTransforms equals `hfpc model eval` at the
q of the joint state with the same time (1e-9), log times are on the simulated clock, the scene
carries the plane, the triangle, both paths and the force arrow, and the URDF draws every link.
Run by `cargo test --test viewer`.

Usage: foxglove_ws_check.py --hfpc BIN --config F --prefix P --out DIR --duration S
                            --urdf URDF --lock joint4=0 --root hfpc/paper4dof
Exit 0 and one summary line on success; exit 1 with the reason otherwise.
"""

import argparse
import asyncio
import base64
import json
import socket
import struct
import subprocess
import time
import xml.etree.ElementTree as ET

import numpy as np
import websockets

from foxglove_common import check_tool_frame, fail

TAG = "foxglove_ws_check"
# The Foxglove SDK (0.30) serves the v1 protocol of `foxglove.websocket.v1` under the name
# `foxglove.sdk.v1` (and `foxglove.sdk.v1.1`); the message formats are those of v1.
SUBPROTOCOL = "foxglove.sdk.v1"
OP_MESSAGE_DATA = 0x01


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def connect(port, proc, deadline):
    while True:
        if proc.poll() is not None:
            fail(TAG, f"hfpc run exited ({proc.returncode}) before a client connected: "
                      f"{proc.stderr.read().decode()[-2000:]}")
        try:
            return await websockets.connect(
                f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], max_size=None
            )
        except OSError:
            if time.monotonic() > deadline:
                fail(TAG, f"no server on port {port}")
            await asyncio.sleep(0.05)


async def session(a):
    port = free_port()
    cmd = [
        a.hfpc, "run", "--config", a.config, "--mode", "lockstep", "--quiet",
        "--duration", str(a.duration), "--set", f"runtime.iceoryx2_prefix={a.prefix}",
        "--out", f"{a.out}/run", "--record", f"{a.out}/run.mcap",
        "--foxglove", f"127.0.0.1:{port}", "--foxglove-wait", "120",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    ws = await connect(port, proc, deadline)
    if ws.subprotocol != SUBPROTOCOL:
        fail(TAG, f"server chose subprotocol {ws.subprotocol!r}")
    root = a.root
    want = {
        f"{root}/joint_state": "hfpc.JointState.v1",
        f"{root}/foxglove/scene": "foxglove.SceneUpdate",
        f"{root}/foxglove/robot_description": "foxglove.RobotDescription",
        # Subscribed last: the run starts once this subscription is there.
        f"{root}/foxglove/transforms": "foxglove.FrameTransforms",
    }
    channels = {}
    server_info = None
    while len(channels) < len(want):
        msg = json.loads(await asyncio.wait_for(ws.recv(), 30))
        if msg.get("op") == "serverInfo":
            server_info = msg
        if msg.get("op") == "advertise":
            for c in msg["channels"]:
                if c["topic"] in want:
                    if c["schemaName"] != want[c["topic"]]:
                        fail(TAG, f"{c['topic']}: schema {c['schemaName']}")
                    if c["encoding"] != "json" or c.get("schemaEncoding") != "jsonschema":
                        fail(TAG, f"{c['topic']}: encodings {c['encoding']}/{c.get('schemaEncoding')}")
                    json.loads(c["schema"])
                    channels[c["topic"]] = c
    if server_info is None:
        fail(TAG, "no serverInfo before the channels")
    subs = {}
    for i, topic in enumerate(want, start=1):
        subs[i] = topic
    await ws.send(json.dumps({
        "op": "subscribe",
        "subscriptions": [{"id": i, "channelId": channels[t]["id"]} for i, t in subs.items()],
    }))
    got = {t: [] for t in want}
    try:
        while True:
            remaining = deadline + 300 - time.monotonic()
            msg = await asyncio.wait_for(ws.recv(), max(remaining, 1))
            if isinstance(msg, str):
                continue
            if msg[0] != OP_MESSAGE_DATA:
                continue
            sub_id, log_time = struct.unpack_from("<IQ", msg, 1)
            got[subs[sub_id]].append((log_time, json.loads(msg[13:])))
    except websockets.ConnectionClosed:
        pass
    except asyncio.TimeoutError:
        fail(TAG, "the server never closed the connection")
    rc = proc.wait(timeout=120)
    if rc != 0:
        fail(TAG, f"hfpc run exited {rc}: {proc.stderr.read().decode()[-2000:]}")
    return got


def check(a, got):
    root = a.root
    js = got[f"{root}/joint_state"]
    tf = got[f"{root}/foxglove/transforms"]
    scene = got[f"{root}/foxglove/scene"]
    desc = got[f"{root}/foxglove/robot_description"]
    for name, v in (("joint states", js), ("transforms", tf), ("scenes", scene), ("descriptions", desc)):
        if not v:
            fail(TAG, f"no {name} received")
    # Simulated clock: log time = header.stamp_ns, which runs from 0 to the run's duration.
    horizon = int((a.duration + 1.0) * 1e9)
    for log_time, m in js:
        if log_time != m["header"]["stamp_ns"]:
            fail(TAG, f"joint state log time {log_time} != stamp_ns {m['header']['stamp_ns']}")
        if log_time > horizon:
            fail(TAG, f"log time {log_time} ns is not on the simulated clock (> {horizon})")
    by_stamp = {m["header"]["stamp_ns"]: m for _, m in js}
    frames = set()
    matched = 0
    worst = 0.0
    for log_time, m in tf:
        ts = m["transforms"]
        for t in ts:
            stamp = t["timestamp"]["sec"] * 1_000_000_000 + t["timestamp"]["nsec"]
            if stamp != log_time:
                fail(TAG, f"transform timestamp {stamp} != log time {log_time}")
            frames.add(t["child_frame_id"])
        state = by_stamp.get(log_time)
        if state is None:
            continue
        q = state["q"]
        worst = max(worst, check_tool_frame(TAG, a.hfpc, a.urdf, a.lock, ts, "world", "tool_tip", q))
        matched += 1
    # The client may drop a few joint states when it falls behind; most must match.
    if matched < max(3, len(tf) // 2):
        fail(TAG, f"only {matched} of {len(tf)} transforms matched a received joint state")
    # Robot description: URDF with a visual on every moving link.
    d = desc[-1][1]
    if d["format"] != "urdf":
        fail(TAG, f"robot description format {d['format']}")
    urdf = ET.fromstring(base64.b64decode(d["data"]))
    links = {l.get("name"): l for l in urdf.findall("link")}
    for f in frames:
        if f not in links:
            fail(TAG, f"frame {f} is not a link of the robot description")
    for f in ("link1", "link2", "link3", "tool_tip"):
        if not links[f].findall("visual"):
            fail(TAG, f"link {f} has no visual")
    # Scene: entities, the paths on the plane, the force arrow once in contact.
    ids = {e["id"] for e in scene[-1][1]["entities"]}
    for want in ("plane", "triangle", "desired_path", "actual_path", "contact_force"):
        if want not in ids:
            fail(TAG, f"scene entity {want} missing ({sorted(ids)})")
    last = {e["id"]: e for e in scene[-1][1]["entities"]}
    n = np.array([2.0, 1.0, 1.0]) / np.sqrt(6.0)
    d0 = 1.0 / np.sqrt(6.0)
    for p in last["triangle"]["lines"][0]["points"] + last["desired_path"]["lines"][0]["points"]:
        dist = n @ np.array([p["x"], p["y"], p["z"]]) + d0
        if abs(dist) > 2e-4:
            fail(TAG, f"a drawn point is {dist:.2e} m off the plane 2x+y+z+1=0")
    npts = {k: len(last[k]["lines"][0]["points"]) for k in ("desired_path", "actual_path")}
    if min(npts.values()) < 10:
        fail(TAG, f"a path has fewer than 10 points: {npts}")
    arrows = [e["arrows"] for _, s in scene for e in s["entities"] if e["id"] == "contact_force"]
    if not any(arrows):
        fail(TAG, "no contact force arrow in any scene")
    print(
        f"{TAG}: {len(js)} joint states, {len(tf)} transforms ({matched} checked against "
        f"hfpc model eval, worst {worst:.1e}), {len(scene)} scenes, {len(desc)} descriptions, "
        f"frames {sorted(frames)}; OK"
    )


def main():
    ap = argparse.ArgumentParser()
    for k in ("hfpc", "config", "prefix", "out", "urdf", "root"):
        ap.add_argument(f"--{k}", required=True)
    ap.add_argument("--duration", type=float, required=True)
    ap.add_argument("--lock", action="append", default=[])
    a = ap.parse_args()
    got = asyncio.run(session(a))
    check(a, got)


if __name__ == "__main__":
    main()
