#!/usr/bin/env python3
"""Tello SDK driver against djitellopy: the state parser, and the command round trip
through a virtual Tello (`advswarm virtual-tello`).

    cargo build --release && cargo bench -p advswarm-agent --bench tello
    .venv/bin/python benches/tello_bench.py            # --quick: fewer repeats

1. State parser: djitellopy's `Tello.parse_state` (a staticmethod) on the reference state string,
   timeit, median µs per call; against criterion's median for `TelloState::parse` + `to_si`
   (read from target/criterion when the bench has run).
2. Our driver: `advswarm tello --drone ADDR battery? ... battery?` with N = 200 queries (2000
   against the instant responder of 4) and with
   N = 1, medians of --repeat runs each; (t200 − t1) / 199 is the round trip per command (send,
   the matched reply, the next send), process start and `command` cancelled out. Against a
   virtual Tello on 127.0.0.1 stepping at its default 50 Hz (it answers once per world step, so
   this measures its step) and at --rate-hz 1000 (closer to the driver's own cost).
3. djitellopy: `Tello(host=...)`, `connect()`, then `query_battery()` 50 times, each timed. Its
   client binds ('', 8889) and sends to (host, 8889): on one host that port cannot be bound by the
   virtual Tello too (EADDRINUSE, whatever Tello.CONTROL_UDP_PORT says, since both ends use it).
   So the virtual Tello runs in a network namespace of its own behind a veth pair (needs root),
   as a real drone is another host; djitellopy runs unchanged, default ports. Our driver is timed
   against the same namespaced drone for a like-for-like figure. Without root, --no-netns puts
   the virtual Tello on 127.0.0.1 and gives djitellopy a client socket bound to an ephemeral port
   through its module globals (`client_socket`, `threads_initialized`; no djitellopy code changed).
4. The same two clients against an instant responder (this script with --responder ADDR: a
   Python UDP loop answering `command` with `ok` and `battery?` with `100` at once, no world
   step), which isolates each client's own cost per command from the virtual Tello's step. Ours
   both unpinned and with driver and responder pinned to CPU 0 (taskset): on this VM a datagram
   that wakes an idle vCPU costs tens of µs, a context switch on a busy one a few.
"""
import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
import timeit

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STATE = ("mid:-1;x:-100;y:-100;z:-100;mpry:0,0,0;pitch:0;roll:1;yaw:28;vgx:5;vgy:0;vgz:0;"
         "templ:69;temph:72;tof:6553;h:80;bat:83;baro:-64.11;time:41;agx:-5.00;agy:-26.00;"
         "agz:-1010.00\r\n")
NS, NS_HOST, NS_DRONE = f"tb6-{os.getpid()}", "10.231.6.1", "10.231.6.2"
VETH = f"tb6{os.getpid() % 100000}"


def criterion_median_ns(group, name):
    path = os.path.join(ROOT, "target", "criterion", group, name, "new", "estimates.json")
    try:
        with open(path) as f:
            return json.load(f)["median"]["point_estimate"]
    except OSError:
        return None


def bench_parse_state(repeat):
    from djitellopy import Tello
    parsed = Tello.parse_state(STATE)
    assert parsed["bat"] == 83 and parsed["agz"] == -1010.0, parsed
    timer = timeit.Timer(lambda: Tello.parse_state(STATE))
    number, _ = timer.autorange()
    per_call = [t / number * 1e6 for t in timer.repeat(repeat=repeat, number=number)]
    raw = STATE.encode()
    timer = timeit.Timer(lambda: Tello.parse_state(raw.decode("ASCII")))
    with_decode = [t / number * 1e6 for t in timer.repeat(repeat=repeat, number=number)]
    out = {"djitellopy_parse_state_us": statistics.median(per_call),
           "djitellopy_decode_parse_state_us": statistics.median(with_decode),
           "calls_per_sample": number, "samples": repeat}
    ours = criterion_median_ns("tello_state", "parse_to_si")
    if ours is not None:
        out["ours_parse_to_si_us"] = ours / 1e3
        out["ratio"] = out["djitellopy_parse_state_us"] / out["ours_parse_to_si_us"]
    return out


def start_virtual_tello(binary, address, rate_hz, prefix=()):
    cmd = [*prefix, binary, "virtual-tello", "--drone", address, "--calm", "--duration-s", "120",
           "--rate-hz", str(rate_hz)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline().split()
    if len(line) != 3 or line[:2] != ["virtual-tello", "0"]:
        proc.kill()
        raise SystemExit(f"virtual-tello did not start: {line} {proc.stderr.read()}")
    return proc, line[2]


def stop(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def time_driver(binary, drone, n, repeat, prefix=()):
    """Median wall time of `advswarm tello` with n `battery?` queries."""
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = subprocess.run([*prefix, binary, "tello", "--drone", drone, *["battery?"] * n],
                           capture_output=True, text=True)
        walls.append(time.perf_counter() - t0)
        answers = [line for line in r.stdout.splitlines() if line.startswith("battery?: ")]
        if r.returncode != 0 or len(answers) != n:
            raise SystemExit(f"advswarm tello failed ({r.returncode}): "
                             f"{r.stdout[-300:]} {r.stderr[-500:]}")
    return statistics.median(walls), walls


def driver_round_trip(binary, drone, n, repeat, prefix=()):
    t_n, walls_n = time_driver(binary, drone, n, repeat, prefix)
    t_1, walls_1 = time_driver(binary, drone, 1, repeat, prefix)
    return {"n": n, "median_wall_n_s": t_n, "median_wall_1_s": t_1,
            "per_command_us": (t_n - t_1) / (n - 1) * 1e6,
            "walls_n_s": walls_n, "walls_1_s": walls_1}


def sh(*cmd):
    subprocess.run(cmd, check=True, capture_output=True)


def netns_up():
    sh("ip", "netns", "add", NS)
    sh("ip", "link", "add", VETH + "h", "type", "veth", "peer", "name", VETH + "d")
    sh("ip", "link", "set", VETH + "d", "netns", NS)
    sh("ip", "addr", "add", NS_HOST + "/30", "dev", VETH + "h")
    sh("ip", "link", "set", VETH + "h", "up")
    sh("ip", "-n", NS, "addr", "add", NS_DRONE + "/30", "dev", VETH + "d")
    sh("ip", "-n", NS, "link", "set", VETH + "d", "up")
    sh("ip", "-n", NS, "link", "set", "lo", "up")


def netns_down():
    subprocess.run(["ip", "link", "del", VETH + "h"], capture_output=True)
    subprocess.run(["ip", "netns", "del", NS], capture_output=True)


def port_free(port):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def responder(address):
    """Answers at once: `ok` to everything, `100` to `battery?`. Runs until killed."""
    host, port = address.rsplit(":", 1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((host, int(port)))
    print("responder", "%s:%d" % sock.getsockname(), flush=True)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    while True:
        data, peer = sock.recvfrom(2048)
        sock.sendto(b"100" if data.strip() == b"battery?" else b"ok", peer)


def start_responder(address, prefix=()):
    proc = subprocess.Popen([*prefix, sys.executable, os.path.abspath(__file__), "--responder",
                             address], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline().split()
    if len(line) != 2 or line[0] != "responder":
        proc.kill()
        raise SystemExit(f"responder did not start: {line} {proc.stderr.read()}")
    return proc, line[1]


def djitellopy_queries(host, n, prebound_port=None, wait_for_state=True):
    import djitellopy.tello as dt
    from djitellopy import Tello
    Tello.LOGGER.setLevel("WARNING")
    if prebound_port is not None:
        # Loopback fallback: djitellopy's own receiver on a client socket of our choosing.
        Tello.CONTROL_UDP_PORT = prebound_port
        dt.client_socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        dt.client_socket.bind(("127.0.0.1", 0))
        threading.Thread(target=Tello.udp_response_receiver, daemon=True).start()
        dt.threads_initialized = True
    state_port_free = port_free(Tello.STATE_UDP_PORT) and prebound_port is None and wait_for_state
    tello = Tello(host=host)
    t0 = time.perf_counter()
    tello.connect(wait_for_state=state_port_free)
    connect_s = time.perf_counter() - t0
    walls, answers = [], []
    for _ in range(n):
        t0 = time.perf_counter()
        answers.append(tello.query_battery())
        walls.append(time.perf_counter() - t0)
    assert all(isinstance(a, int) and 0 <= a <= 100 for a in answers), answers
    return {"n": n, "median_per_query_ms": statistics.median(walls) * 1e3,
            "mean_per_query_ms": statistics.mean(walls) * 1e3,
            "min_ms": min(walls) * 1e3, "max_ms": max(walls) * 1e3,
            "connect_s": connect_s, "waited_for_state": state_port_free,
            "TIME_BTW_COMMANDS_s": Tello.TIME_BTW_COMMANDS, "battery": answers[-1]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--binary", default=os.path.join(ROOT, "target", "release", "advswarm"))
    ap.add_argument("--n", type=int, default=200, help="queries in the long driver run")
    ap.add_argument("--n-instant", type=int, default=2000,
                    help="queries in the long driver run against the instant responder")
    ap.add_argument("--repeat", type=int, default=7, help="runs of each driver timing")
    ap.add_argument("--dji-n", type=int, default=50, help="djitellopy query_battery calls")
    ap.add_argument("--no-netns", action="store_true", help="loopback fallback (no root)")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--responder", metavar="ADDR", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.responder:
        return responder(args.responder)
    if args.quick:
        args.repeat, args.n, args.n_instant, args.dji_n = 3, 50, 200, 10
    report = {"parse_state": bench_parse_state(3 if args.quick else 9)}
    print("parse_state:", json.dumps(report["parse_state"]), flush=True)

    for rate in (50, 1000):
        vt, addr = start_virtual_tello(args.binary, "127.0.0.1:0", rate)
        try:
            rt = driver_round_trip(args.binary, addr, args.n, args.repeat)
        finally:
            stop(vt)
        report[f"ours_loopback_{rate}hz"] = rt
        print(f"ours, loopback, virtual Tello at {rate} Hz:",
              json.dumps({k: v for k, v in rt.items() if not k.startswith("walls")}), flush=True)
    # Unpinned, the two processes usually run on different vCPUs and every datagram wakes an
    # idle one; pinned to one CPU each wake-up is a context switch on a running core.
    for name, pin in (("unpinned", ()), ("one_cpu", ("taskset", "-c", "0"))):
        resp, addr = start_responder("127.0.0.1:0", prefix=pin)
        try:
            rt = driver_round_trip(args.binary, addr, args.n_instant, args.repeat, prefix=pin)
        finally:
            stop(resp)
        report[f"ours_loopback_instant_{name}"] = rt
        print(f"ours, loopback, instant responder, {name}:",
              json.dumps({k: v for k, v in rt.items() if not k.startswith("walls")}), flush=True)

    if args.no_netns:
        vt, addr = start_virtual_tello(args.binary, "127.0.0.1:0", 50)
        try:
            report["djitellopy_loopback_50hz"] = djitellopy_queries(
                "127.0.0.1", args.dji_n, prebound_port=int(addr.rsplit(":", 1)[1]))
        finally:
            stop(vt)
        print("djitellopy, loopback (pre-bound client socket):",
              json.dumps(report["djitellopy_loopback_50hz"]), flush=True)
    else:
        if not port_free(8889):
            raise SystemExit("port 8889 is taken on this host: djitellopy cannot bind it")
        netns_up()
        try:
            vt, addr = start_virtual_tello(args.binary, f"{NS_DRONE}:8889", 50,
                                           prefix=("ip", "netns", "exec", NS))
            try:
                rt = driver_round_trip(args.binary, addr, args.n, args.repeat)
                report["ours_netns_50hz"] = rt
                print("ours, namespaced drone, 50 Hz:",
                      json.dumps({k: v for k, v in rt.items() if not k.startswith("walls")}),
                      flush=True)
                report["djitellopy_netns_50hz"] = djitellopy_queries(NS_DRONE, args.dji_n)
                print("djitellopy, namespaced drone, 50 Hz:",
                      json.dumps(report["djitellopy_netns_50hz"]), flush=True)
            finally:
                stop(vt)
            resp, addr = start_responder(f"{NS_DRONE}:8889", prefix=("ip", "netns", "exec", NS))
            try:
                report["djitellopy_netns_instant"] = djitellopy_queries(
                    NS_DRONE, args.dji_n, wait_for_state=False)
            finally:
                stop(resp)
            print("djitellopy, namespaced instant responder:",
                  json.dumps(report["djitellopy_netns_instant"]), flush=True)
        finally:
            netns_down()
        d, o = report["djitellopy_netns_50hz"], report["ours_netns_50hz"]
        report["round_trip_ratio_netns_50hz"] = d["median_per_query_ms"] * 1e3 / o["per_command_us"]
    print(json.dumps(report))


if __name__ == "__main__":
    sys.exit(main())
