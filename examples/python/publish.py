#!/usr/bin/env python3
"""Publish advswarm messages from Python: CBOR maps built by hand from docs/wire.md.

Connects as a Zenoh client and puts, for ticks 0..N-1, a `state` of robot --robot (position on
a circle, a diagonal covariance) and, every tenth tick, an `alarm` (a NIS alarm raised, then
cleared), with the header every receiver checks: schema 1, the swarm and robot of the key, the
tick, stamp_ns = round(t_k * 1e9) with t_k = k * dt, and the run's nonce (--run; a run writes
it in run.json). A receiver refuses a message whose header names another robot than its key,
another run, or another schema (docs/wire.md, "What the agents refuse").

    pip install eclipse-zenoh==1.10.2 cbor2      # scripts/python-env installs them into .venv
    python3 examples/python/publish.py --connect tcp/127.0.0.1:7447 --swarm lab --robot ext1
"""

import argparse
import json
import math
import time

import cbor2
import zenoh


def header(swarm, robot, tick, dt, run):
    return {
        "schema": 1,
        "swarm": swarm,
        "robot": robot,
        "tick": tick,
        "stamp_ns": round(tick * dt * 1e9),
        "run": run,
    }


def state(h, k):
    angle = 0.1 * k
    cov = [0.0] * 36
    for i in range(6):
        cov[i * 6 + i] = 0.01 if i < 3 else 0.04
    return {
        "header": h,
        "position": [math.cos(angle), math.sin(angle) - 3.0, 0.7],
        "velocity": [-0.1 * math.sin(angle), 0.1 * math.cos(angle), 0.0],
        "covariance": cov,
        "position_measured": True,
        "obs_ratio": 0.5,
        "localized": True,
    }


def alarm(h, k):
    raised = k % 20 == 0
    return {
        "header": h,
        "monitor": "nis",
        "raised": raised,
        "since_tick": k if raised else k - 10,
        "statistic": 120.0 if raised else 40.0,
        "threshold": 109.5,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", required=True, help="a router, e.g. tcp/127.0.0.1:7447")
    ap.add_argument("--swarm", default="lab")
    ap.add_argument("--robot", default="ext1")
    ap.add_argument("--run", type=int, default=0, help="the run's nonce (run.json's run_id)")
    ap.add_argument("--ticks", type=int, default=50)
    ap.add_argument("--dt", type=float, default=0.035, help="tick length T_s, s")
    ap.add_argument("--rate-hz", type=float, default=50.0, help="how fast to publish")
    args = ap.parse_args()

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    prefix = f"advswarm/{args.swarm}/{args.robot}"
    with zenoh.open(conf) as session:
        states = session.declare_publisher(f"{prefix}/state")
        alarms = session.declare_publisher(f"{prefix}/alarm")
        for k in range(args.ticks):
            h = header(args.swarm, args.robot, k, args.dt, args.run)
            states.put(cbor2.dumps(state(h, k)))
            if k % 10 == 0:
                alarms.put(cbor2.dumps(alarm(h, k)))
            time.sleep(1.0 / args.rate_hz)
        time.sleep(0.2)  # let the last samples leave before the session closes
    print(f"published {args.ticks} states and {(args.ticks + 9) // 10} alarms on {prefix}/")


if __name__ == "__main__":
    main()
