#!/usr/bin/env python3
"""Listen to a live advswarm run over Zenoh and decode every sample with cbor2.

Connects to the run's router as a Zenoh client (the launcher prints its endpoint, e.g.
`router tcp/127.0.0.1:7447`; set `[network] listen` to a fixed port to know it in advance) and
prints one line a sample: its key, tick and a few fields. With --summary it prints instead, at
the end, a JSON object with each key's count, first and last tick and the ticks missing after
the first. It ends on the run's stop tick (--until-stop), after --seconds, or on Ctrl-C.

    pip install eclipse-zenoh==1.10.2 cbor2      # scripts/python-env installs them into .venv
    python3 examples/python/listen.py --connect tcp/127.0.0.1:7447 --keys 'advswarm/lab/*/state'

Every message is a CBOR map whose `header` has `schema` (1), `swarm`, `robot`, `tick`,
`stamp_ns` and `run` (docs/wire.md has all of them as CDDL). To keep one run, compare
header["run"] with the clock's.
"""

import argparse
import json
import threading
import time

import cbor2
import zenoh


def open_session(endpoint, wait_s):
    """A client session to `endpoint`, retried until the router is up (at most `wait_s`)."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    deadline = time.monotonic() + wait_s
    while True:
        try:
            return zenoh.open(conf)
        except Exception:  # the router is not listening yet
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)


def describe(key, msg):
    """A few fields of a decoded message, by its key's last segment."""
    topic = key.rsplit("/", 1)[-1]
    if topic == "clock":
        return f"t={msg['t_s']:.3f} s stop={msg['stop']}"
    if topic == "state":
        x, y, z = msg["position"]
        return f"position=({x:.3f}, {y:.3f}, {z:.3f}) obs_ratio={msg['obs_ratio']:.3f}"
    if topic in ("detections", "detections_attacked"):
        return f"{len(msg['boxes'])} boxes"
    if topic in ("camera", "camera_attacked"):
        image = msg.get("image") or {}
        return f"{msg['width']}x{msg['height']} {image.get('encoding')} {len(image.get('data', b''))} bytes"
    if topic == "cmd":
        return f"rc={msg['rc']}"
    if topic == "alarm":
        return f"{msg['monitor']} raised={msg['raised']}"
    return ""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", required=True, help="the run's router, e.g. tcp/127.0.0.1:7447")
    ap.add_argument("--keys", default="advswarm/**", help="key expression (default advswarm/**)")
    ap.add_argument("--until-stop", action="store_true", help="end on the run's stop tick")
    ap.add_argument("--seconds", type=float, help="end after this long")
    ap.add_argument("--summary", action="store_true", help="one JSON summary at the end")
    ap.add_argument("--wait-router-s", type=float, default=30.0)
    args = ap.parse_args()

    keys = {}
    undecodable = [0]
    stopped = threading.Event()
    lock = threading.Lock()

    def on_sample(sample):
        key = str(sample.key_expr)
        try:
            msg = cbor2.loads(sample.payload.to_bytes())
            header = msg["header"]
            assert header["schema"] == 1
        except Exception:
            with lock:
                undecodable[0] += 1
            return
        tick = header["tick"]
        with lock:
            k = keys.setdefault(key, {"count": 0, "ticks": set()})
            k["count"] += 1
            k["ticks"].add(tick)
        if not args.summary:
            print(f"{key} tick {tick} {describe(key, msg)}", flush=True)
        if args.until_stop and key.endswith("/clock") and msg["stop"]:
            stopped.set()

    session = open_session(args.connect, args.wait_router_s)
    subscriber = session.declare_subscriber(args.keys, on_sample)
    print(f"listening to {args.keys} at {args.connect}", flush=True)
    try:
        stopped.wait(args.seconds)
        if args.until_stop:
            time.sleep(0.3)  # what the stop tick overtook
    except KeyboardInterrupt:
        pass
    subscriber.undeclare()
    session.close()
    if args.summary:
        out = {"undecodable": undecodable[0], "stopped": stopped.is_set(), "keys": {}}
        for key, k in sorted(keys.items()):
            ticks = sorted(k["ticks"])
            out["keys"][key] = {
                "count": k["count"],
                "first_tick": ticks[0],
                "last_tick": ticks[-1],
                "missing_after_first": ticks[-1] - ticks[0] + 1 - len(ticks),
            }
        print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
