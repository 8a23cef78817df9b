"""Read an hfpc MCAP recording with the official Python `mcap` reader (pip install mcap) and
check it independently of the Rust reader: its channels and schemas, every message validated
against its channel's JSON Schema (the `jsonschema` package), the counts, the sequence numbers in
the order the file holds them, and — given the Rust side's decoding — every message's values
(run by `cargo test --test record`; needs the hfpc_contract package, `python3 -m pip install
./python`).

Usage: mcap_check.py --file run.mcap --expect '{"<topic>": <count>, ...}' [--contiguous topic,...]
       [--values rust_view.json] [--validate-every N]
Exit 0 and one summary line on success; exit 1 with the reason otherwise.
"""

import argparse
import json
import sys

import hfpc_contract as hc
import jsonschema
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
    ap.add_argument("--values", help="JSON object topic -> the Rust reader's messages, in order")
    ap.add_argument("--validate-every", type=int, default=1, help="validate every N-th message")
    a = ap.parse_args()
    expect = json.loads(a.expect)
    contiguous = [t for t in a.contiguous.split(",") if t]
    values = None
    if a.values:
        with open(a.values) as f:
            values = json.load(f)

    with open(a.file, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        if header.profile != "hfpc":
            fail(f"profile {header.profile!r}")
        summary = reader.get_summary()
        if summary is None:
            fail("no summary section")
        # The viewer's `<root>/foxglove/*` channels: tests/python/foxglove_mcap_check.py.
        topics = {c.topic: c for c in summary.channels.values() if "/foxglove/" not in c.topic}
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
            try:
                jsonschema.validators.validator_for(js).check_schema(js)
            except jsonschema.SchemaError as e:
                fail(f"{topic}: not a valid JSON Schema: {e.message}")
            stat = summary.statistics.channel_message_counts.get(ch.id, 0)
            if stat != expect[topic]:
                fail(f"{topic}: statistics count {stat} != {expect[topic]}")

        counts = {t: 0 for t in expect}
        last_seq = {t: 0 for t in expect}
        validators = {}
        validated = 0
        # File order: the order the recorder wrote, which is each channel's receive order.
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            t = channel.topic
            if t not in topics:
                continue
            i = counts[t]
            counts[t] += 1
            body = json.loads(message.data)
            if schema.id not in validators:
                js = json.loads(schema.data)
                validators[schema.id] = jsonschema.validators.validator_for(js)(js)
            if i % a.validate_every == 0:
                err = jsonschema.exceptions.best_match(validators[schema.id].iter_errors(body))
                if err is not None:
                    fail(f"{t} message {i + 1}: {err.message} at {list(err.absolute_path)}")
                validated += 1
            if body["header"]["stamp_ns"] != message.publish_time:
                fail(f"{t}: publish_time {message.publish_time} != stamp_ns")
            seq = body["header"]["seq"]
            want = last_seq[t] + 1 if t in contiguous else None
            if (want is not None and seq != want) or seq <= last_seq[t]:
                fail(f"{t}: message {i + 1} has seq {seq} after {last_seq[t]}")
            last_seq[t] = seq
            if values is not None:
                rust = values.get(t)
                if rust is None or i >= len(rust):
                    fail(f"{t}: message {i + 1} is not in the Rust reader's view")
                if body != rust[i]:
                    diff = {k: (body.get(k), rust[i].get(k)) for k in body if body.get(k) != rust[i].get(k)}
                    fail(f"{t} message {i + 1}: Python and Rust read different values: {diff}")
        for t, n in expect.items():
            if counts[t] != n:
                fail(f"{t}: read {counts[t]} messages, expected {n}")
            if values is not None and len(values.get(t, [])) != n:
                fail(f"{t}: the Rust reader saw {len(values.get(t, []))} messages, Python {n}")
        for t in contiguous:
            if last_seq[t] != expect[t]:
                fail(f"{t}: sequence numbers are not 1..{expect[t]}")

        names = [m.name for m in reader.iter_metadata()]
        for want in ("hfpc.recording", "hfpc.config", "hfpc.recording.summary"):
            if want not in names:
                fail(f"metadata {want} missing ({names})")
        summary_meta = next(m for m in reader.iter_metadata() if m.name == "hfpc.recording.summary")
        if summary_meta.metadata.get("missing") != "0":
            fail(f"recorder reports missing messages: {summary_meta.metadata.get('missing')}")
    total = sum(counts.values())
    what = "values equal to Rust's, " if values is not None else ""
    print(
        f"mcap_check: {len(topics)} channels, {total} messages ({validated} validated against "
        f"their schema), {what}order, schemas and counts OK"
    )


if __name__ == "__main__":
    main()
