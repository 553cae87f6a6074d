#!/usr/bin/env python3
"""Read an advswarm recording (advswarm record, advswarm run --record) with the `mcap` package.

Prints, as JSON: per channel (one per key) its schema, how many messages it holds, how many of
them cbor2 decoded into a message of our wire schema, and which ticks it covers, with the ticks
missing between its first and last; then the file's `advswarm` metadata. The Foxglove channels
beside ours (topics starting with "/": images, boxes, the scene, series) are only counted. A recording whose
recorder was killed is read up to its last complete chunk ("ended_early" says why it stops).

    pip install mcap cbor2          # scripts/python-env installs them into .venv
    python3 examples/python/read_mcap.py out/exp01/run.mcap
    python3 examples/python/read_mcap.py run.mcap --print advswarm/paper/r1/state   # each message

The payloads are the CBOR the bus carried (docs/wire.md has every message's CDDL, which is also
each channel's schema in the file): cbor2.loads gives a dict with text keys.
"""

import argparse
import json
import sys

import cbor2
from mcap.reader import NonSeekingReader, make_reader


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file")
    ap.add_argument("--print", metavar="KEY", help="print every decoded message of this key")
    args = ap.parse_args()

    channels = {}
    ended_early = None
    with open(args.file, "rb") as f:
        # The non-seeking reader goes in file order and needs no summary, so it reads a killed
        # recorder's file too, up to the chunk it was writing (make_reader would first scan the
        # whole file for a summary and give nothing).
        reader = NonSeekingReader(f, validate_crcs=True)
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                c = channels.setdefault(
                    channel.topic,
                    {
                        "schema": schema.name if schema else None,
                        "schema_encoding": schema.encoding if schema else None,
                        "message_encoding": channel.message_encoding,
                        "messages": 0,
                        "decoded": 0,
                        "ticks": set(),
                    },
                )
                c["messages"] += 1
                if channel.message_encoding != "cbor":
                    # Foxglove's channels beside ours (protobuf, JSON): counted, not decoded.
                    continue
                try:
                    msg = cbor2.loads(message.data)
                except Exception:  # not CBOR: counted as not decoded
                    continue
                header = msg.get("header") if isinstance(msg, dict) else None
                if isinstance(header, dict) and header.get("schema") == 1:
                    c["decoded"] += 1
                    c["ticks"].add(header["tick"])
                    if message.publish_time != header["stamp_ns"]:
                        raise SystemExit(f"{channel.topic}: publish_time is not header.stamp_ns")
                if args.print == channel.topic:
                    print(json.dumps(msg, default=lambda b: f"<{len(b)} bytes>"))
        except Exception as e:  # a truncated last chunk: what came before it stands
            ended_early = f"{type(e).__name__}: {e}"
        metadata = {}
        if ended_early is None:
            try:
                f.seek(0)
                for record in make_reader(f).iter_metadata():
                    metadata[record.name] = {k: v for k, v in record.metadata.items() if k != "config"}
            except Exception as e:
                metadata = {"error": str(e)}

    if args.print:
        return
    out = {"file": args.file, "ended_early": ended_early, "metadata": metadata, "channels": {}}
    for topic, c in sorted(channels.items()):
        ticks = sorted(c.pop("ticks"))
        c["first_tick"] = ticks[0] if ticks else None
        c["last_tick"] = ticks[-1] if ticks else None
        c["distinct_ticks"] = len(ticks)
        c["missing_ticks"] = (ticks[-1] - ticks[0] + 1 - len(ticks)) if ticks else 0
        out["channels"][topic] = c
    json.dump(out, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
