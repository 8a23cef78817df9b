"""The Foxglove well-known channels of an hfpc recording, read with the official Python reader
(`mcap`): `<root>/foxglove/{transforms,scene,robot_description,tracking}` with their schemas
(`jsonschema`, every message validated), log time = the timestamps inside = the receive time of
the joint state they were made from, the tool frame composed from every FrameTransforms equal to
`hfpc model eval` at that joint state's q (1e-9), and every signal the Foxglove layout
(config/foxglove/hfpc-layout.json) plots present in the recording.
Run by `cargo test --test viewer`.

Usage: foxglove_mcap_check.py --file run.mcap --hfpc BIN --urdf URDF --lock joint4=0
                              --root hfpc/paper4dof --layout LAYOUT.json
"""

import argparse
import json
import re

import jsonschema
from mcap.reader import make_reader

from foxglove_common import check_tool_frame, fail

TAG = "foxglove_mcap_check"


def field(value, path):
    """The value at a Foxglove message path's field part, e.g. `a.b[2].c`."""
    for name, index in re.findall(r"\.?([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?", path):
        value = value[name]
        if index:
            value = value[int(index)]
    return value


def main():
    ap = argparse.ArgumentParser()
    for k in ("file", "hfpc", "urdf", "root", "layout"):
        ap.add_argument(f"--{k}", required=True)
    ap.add_argument("--lock", action="append", default=[])
    a = ap.parse_args()
    r = a.root
    want = {
        f"{r}/foxglove/transforms": "foxglove.FrameTransforms",
        f"{r}/foxglove/scene": "foxglove.SceneUpdate",
        f"{r}/foxglove/robot_description": "foxglove.RobotDescription",
        f"{r}/foxglove/tracking": "hfpc.view.Tracking.v1",
    }
    with open(a.file, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        validators = {}
        for t, name in want.items():
            if t not in topics:
                fail(TAG, f"channel {t} missing ({sorted(topics)})")
            ch = topics[t]
            schema = summary.schemas[ch.schema_id]
            if schema.name != name or schema.encoding != "jsonschema" or ch.message_encoding != "json":
                fail(TAG, f"{t}: {schema.name} {schema.encoding}/{ch.message_encoding}")
            js = json.loads(schema.data)
            jsonschema.validators.validator_for(js).check_schema(js)
            validators[t] = jsonschema.validators.validator_for(js)(js)
        joint_states = {}
        counts = {t: 0 for t in want}
        last = {}
        transforms = []
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            t = channel.topic
            body = json.loads(message.data)
            last[t] = body
            if t == f"{r}/joint_state":
                joint_states[message.log_time] = body
            if t not in want:
                continue
            counts[t] += 1
            err = jsonschema.exceptions.best_match(validators[t].iter_errors(body))
            if err is not None:
                fail(TAG, f"{t} message {counts[t]}: {err.message} at {list(err.absolute_path)}")
            if t.endswith("/transforms"):
                for tr in body["transforms"]:
                    ts = tr["timestamp"]["sec"] * 1_000_000_000 + tr["timestamp"]["nsec"]
                    if ts != message.log_time:
                        fail(TAG, f"transform timestamp {ts} != log time {message.log_time}")
                transforms.append((message.log_time, message.publish_time, body["transforms"]))
        for t, n in counts.items():
            if n == 0:
                fail(TAG, f"{t}: no messages")
        worst = 0.0
        for log_time, publish_time, ts in transforms:
            state = joint_states.get(log_time)
            if state is None or state["header"]["stamp_ns"] != publish_time:
                fail(TAG, f"no joint state was received at the transforms' log time {log_time}")
            worst = max(worst, check_tool_frame(TAG, a.hfpc, a.urdf, a.lock, ts, "world", "tool_tip", state["q"]))
    # Every plotted signal of the layout is in the recording.
    with open(a.layout) as f:
        layout = json.load(f)
    plotted = 0
    for pid, cfg in layout["configById"].items():
        if not pid.startswith("Plot!"):
            continue
        paths = [p["value"] for p in cfg["paths"]]
        if cfg.get("xAxisPath"):
            paths.append(cfg["xAxisPath"]["value"])
        for p in paths:
            topic = next((t for t in sorted(last, key=len, reverse=True) if p.startswith(t + ".")), None)
            if topic is None:
                fail(TAG, f"layout {pid}: {p} names no recorded topic")
            try:
                v = field(last[topic], p[len(topic):])
            except (KeyError, IndexError, TypeError):
                fail(TAG, f"layout {pid}: {p} is not a field of {topic}")
            if not isinstance(v, (int, float)):
                fail(TAG, f"layout {pid}: {p} is not a number ({v!r})")
            plotted += 1
    print(
        f"{TAG}: {counts} messages, {len(transforms)} transforms checked against hfpc model eval "
        f"(worst {worst:.1e}), {plotted} layout signals found; OK"
    )


if __name__ == "__main__":
    main()
