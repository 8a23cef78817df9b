"""Read an hfpc MCAP recording with the official Python `mcap` reader (pip install mcap) and
check its channels, schemas, message counts and sequence numbers (run by
`cargo test --test record`; needs the hfpc_contract package, `python3 -m pip install ./python`).

Usage: mcap_check.py --file run.mcap --expect '{"<topic>": <count>, ...}' [--contiguous topic,...]
Exit 0 and one summary line on success; exit 1 with the reason otherwise.
"""

import argparse
import json
import sys

import hfpc_contract as hc
from mcap.reader import make_reader

#: Topic suffix -> the versioned type name its schema must carry (from the contract package).
TYPES = {
    "joint_state": hc.JointState.type_name(),
    "force_sensor": hc.ForceSensor.type_name(),
    "motor_command": hc.MotorCommand.type_name(),
    "adaptation_signals": hc.AdaptationSignals.type_name(),
    "parameter_estimate": hc.ParameterEstimate.type_name(),
    "diagnostics": hc.NodeDiagnostics.type_name(),
}


def fail(msg):
    print(f"mcap_check: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def expected_type(topic):
    for key, name in TYPES.items():
        if f"/{key}" in topic:
            return name
    fail(f"unexpected topic {topic}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--file", required=True)
    ap.add_argument("--expect", required=True, help="JSON object topic -> message count")
    ap.add_argument("--contiguous", default="", help="topics whose seq must run 1..count")
    a = ap.parse_args()
    expect = json.loads(a.expect)
    contiguous = [t for t in a.contiguous.split(",") if t]

    with open(a.file, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        if header.profile != "hfpc":
            fail(f"profile {header.profile!r}")
        summary = reader.get_summary()
        if summary is None:
            fail("no summary section")
        topics = {c.topic: c for c in summary.channels.values()}
        if set(topics) != set(expect):
            fail(f"channels {sorted(topics)} != expected {sorted(expect)}")
        for topic, ch in topics.items():
            schema = summary.schemas[ch.schema_id]
            if ch.message_encoding != "json" or schema.encoding != "jsonschema":
                fail(f"{topic}: encodings {ch.message_encoding}/{schema.encoding}")
            if schema.name != expected_type(topic):
                fail(f"{topic}: schema {schema.name}")
            js = json.loads(schema.data)
            if js.get("title") != schema.name or js.get("type") != "object":
                fail(f"{topic}: schema text {js.get('title')} {js.get('type')}")
            stat = summary.statistics.channel_message_counts.get(ch.id, 0)
            if stat != expect[topic]:
                fail(f"{topic}: statistics count {stat} != {expect[topic]}")

        counts = {t: 0 for t in expect}
        seqs = {t: [] for t in contiguous}
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] += 1
            body = json.loads(message.data)
            required = json.loads(schema.data)["required"]
            missing = [k for k in required if k not in body]
            if missing:
                fail(f"{channel.topic}: message without {missing}")
            if body["header"]["stamp_ns"] != message.publish_time:
                fail(f"{channel.topic}: publish_time {message.publish_time} != stamp_ns")
            if channel.topic in seqs:
                seqs[channel.topic].append(body["header"]["seq"])
        for t, n in expect.items():
            if counts[t] != n:
                fail(f"{t}: read {counts[t]} messages, expected {n}")
        for t, s in seqs.items():
            if sorted(s) != list(range(1, expect[t] + 1)):
                fail(f"{t}: sequence numbers are not 1..{expect[t]}")

        names = [m.name for m in reader.iter_metadata()]
        for want in ("hfpc.recording", "hfpc.config", "hfpc.recording.summary"):
            if want not in names:
                fail(f"metadata {want} missing ({names})")
        summary_meta = next(m for m in reader.iter_metadata() if m.name == "hfpc.recording.summary")
        if summary_meta.metadata.get("missing") != "0":
            fail(f"recorder reports missing messages: {summary_meta.metadata.get('missing')}")
    total = sum(counts.values())
    print(f"mcap_check: {len(topics)} channels, {total} messages, schemas and counts OK")


if __name__ == "__main__":
    main()
