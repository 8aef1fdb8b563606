#!/usr/bin/env python3
"""Check forcegate MCAP recordings with the official Python `mcap` reader.

For every file: it opens with `mcap.reader.make_reader`; every schema is an
inlined JSON Schema (encoding `jsonschema`, top-level `"type": "object"`, no
`$ref`), every channel carries JSON; every message validates against its
channel's schema (`jsonschema`) and its `header.stamp` (or `foxglove.Log`
`timestamp`) equals the MCAP `log_time`; the summary's per-channel counts
match the messages read; the metadata records forcegate writes are there.
With `--expect FILE` (a JSON object `{topic: count}`, e.g. written by
`tests/recording.rs` from the gateway's session report) the counts must match.

A file that cannot be read (empty, not MCAP, cut short, damaged) is one line
naming the file and the problem; the other files are still checked, and the
exit status is 1 if any file failed.

Usage: tools/check-recording.py RECORDING.mcap... [--expect expected.json]
Needs: pip install mcap jsonschema
"""

import argparse
import collections
import json
import sys

try:
    import jsonschema
    from mcap.reader import make_reader
except ImportError as e:  # pragma: no cover
    sys.exit(f"check-recording: {e.name} is missing: pip install mcap jsonschema")

TOPICS = {
    "/rsi/state": "forcegate.RsiState",
    "/rsi/correction": "forcegate.RsiCorrection",
    "/ft/wrench": "forcegate.WrenchStamped",
    "/control/state": "forcegate.ControlState",
    "/gateway/timing": "forcegate.GatewayTiming",
    "/gateway/log": "foxglove.Log",
}
METADATA = ("forcegate", "config")
MAGIC = b"\x89MCAP0\r\n"


def stamp_ns(t):
    return t["sec"] * 1_000_000_000 + t["nsec"]


def framing(path):
    """What is wrong with the file's size or magic, before the reader sees it (or None)."""
    with open(path, "rb") as f:
        head = f.read(8)
        f.seek(0, 2)
        size = f.tell()
        tail = b""
        if size >= 16:
            f.seek(size - 8)
            tail = f.read(8)
    if size == 0:
        return "empty file (0 bytes), not an MCAP recording"
    if head != MAGIC[: len(head)]:
        return f"not an MCAP file (it starts with {head.hex(' ')})"
    if size < 8 or tail != MAGIC:
        return (
            f"does not end with the MCAP magic ({size} bytes): cut short (the writer did not "
            "finish, or a partial copy) or damaged; `forcegate report` recovers what a cut leaves"
        )
    return None


def check(path, expect):
    """(problems, summary line) for one file; never raises for a bad file."""
    try:
        why = framing(path)
    except OSError as e:
        return [f"cannot read: {e.strerror or e}"], ""
    if why is not None:
        return [why], ""
    problems = []
    try:
        return check_content(path, expect, problems)
    except Exception as e:  # noqa: BLE001 — any reader failure is this file's problem
        text = str(e).splitlines()[0] if str(e) else ""
        detail = f"{type(e).__name__}: {text}" if text else type(e).__name__
        problems.append(f"cannot be read by the mcap reader ({detail}): the file is damaged")
        return problems, ""


def check_content(path, expect, problems):
    counts = collections.Counter()
    validators = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            problems.append("no summary section (the writer did not finish)")
        for schema, channel, message in reader.iter_messages():
            topic = channel.topic
            if topic not in TOPICS:
                problems.append(f"unexpected topic {topic}")
                continue
            if schema is None or schema.name != TOPICS[topic]:
                problems.append(f"{topic}: schema {schema and schema.name!r}, expected {TOPICS[topic]}")
                continue
            if channel.message_encoding != "json" or schema.encoding != "jsonschema":
                problems.append(f"{topic}: encodings {channel.message_encoding}/{schema.encoding}")
                continue
            v = validators.get(schema.id)
            if v is None:
                text = schema.data.decode("utf-8")
                if "$ref" in text:
                    problems.append(f"{schema.name}: $ref (Foxglove does not resolve it)")
                doc = json.loads(text)
                if doc.get("type") != "object":
                    problems.append(f"{schema.name}: top level is not an object")
                cls = jsonschema.validators.validator_for(doc)
                cls.check_schema(doc)
                v = validators[schema.id] = cls(doc)
            data = json.loads(message.data)
            errors = list(v.iter_errors(data))
            if errors:
                problems.append(f"{topic} message {message.sequence}: {errors[0].message}")
            stamp = data["timestamp"] if topic == "/gateway/log" else data["header"]["stamp"]
            if stamp_ns(stamp) != message.log_time:
                problems.append(f"{topic} message {message.sequence}: stamp != log_time")
            counts[topic] += 1
        names = {m.name for m in reader.iter_metadata()}
        for name in METADATA:
            if name not in names:
                problems.append(f"metadata record {name!r} missing")
        if summary is not None and summary.statistics is not None:
            by_id = summary.statistics.channel_message_counts
            for cid, ch in summary.channels.items():
                if by_id.get(cid, 0) != counts[ch.topic]:
                    problems.append(
                        f"{ch.topic}: summary counts {by_id.get(cid, 0)}, read {counts[ch.topic]}"
                    )
    for topic, n in (expect or {}).items():
        if counts[topic] != n:
            problems.append(f"{topic}: {counts[topic]} messages, the session report says {n}")
    # A few numbers of /rsi/state: one message per answered telegram.
    summary_line = ", ".join(f"{t} {counts[t]}" for t in TOPICS if counts[t])
    return problems, summary_line


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--expect", help="JSON object {topic: count} the files must match")
    args = ap.parse_args()
    expect = None
    if args.expect:
        with open(args.expect) as f:
            expect = json.load(f)
    failed = False
    for path in args.files:
        problems, line = check(path, expect)
        if problems:
            failed = True
            for p in problems[:20]:
                print(f"{path}: {p}", file=sys.stderr, flush=True)
            if len(problems) > 20:
                print(f"{path}: … and {len(problems) - 20} more", file=sys.stderr, flush=True)
        else:
            print(f"{path}: ok ({line})", flush=True)
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
