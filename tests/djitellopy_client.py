"""Flies a Tello with the unmodified third-party djitellopy package (PyPI, 2.5.0) and prints one
JSON line on stdout with what it observed. tests/djitellopy.rs runs it against
`advswarm virtual-tello` in a network namespace of its own, as djitellopy expects a real drone:
at 192.168.10.1, replying to local port 8889 and sending state to local port 8890.

Usage: djitellopy_client.py [HOST]   (default: djitellopy's own, 192.168.10.1)
Exit status 0 when the flight went through, 1 (after printing the exception and the JSON line
with "error") when anything failed.
"""

import json
import logging
import sys
import time
import traceback

from djitellopy import Tello

observed = {"error": None}


class Collect(logging.Handler):
    """Keeps djitellopy's own warnings and errors (a state field it could not parse, a command
    without a response) so that the test can show them."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages = []

    def emit(self, record):
        self.messages.append(f"{record.levelname}: {record.getMessage()}")


collect = Collect()
Tello.LOGGER.addHandler(collect)

# Counting state packets: djitellopy keeps only the latest state dict, so the client counts the
# calls of its (static) parser by wrapping it; the wrapper calls the original unchanged.
states = {"n": 0}
_parse_state = Tello.parse_state


def counting_parse_state(state):
    states["n"] += 1
    return _parse_state(state)


Tello.parse_state = staticmethod(counting_parse_state)


def fresh_state(tello, after_n=None, timeout=2.0):
    """The state dict once a packet newer than the call arrived (at 10 Hz within 0.1 s)."""
    n = states["n"] if after_n is None else after_n
    deadline = time.monotonic() + timeout
    while states["n"] <= n:
        if time.monotonic() > deadline:
            raise RuntimeError(f"no state packet within {timeout} s")
        time.sleep(0.01)
    return dict(tello.get_current_state())


def main():
    host = sys.argv[1] if len(sys.argv) > 1 else None
    tello = Tello(host) if host else Tello()
    t0 = time.monotonic()

    tello.connect()
    observed["connect_s"] = round(time.monotonic() - t0, 3)
    observed["battery"] = tello.get_battery()
    observed["query_battery"] = tello.query_battery()
    observed["sdk"] = tello.query_sdk_version()
    observed["serial"] = tello.query_serial_number()
    fresh_state(tello)
    observed["height_before_takeoff"] = tello.get_height()
    observed["state_keys"] = sorted(tello.get_current_state().keys())

    t = time.monotonic()
    tello.takeoff()
    observed["takeoff_s"] = round(time.monotonic() - t, 3)
    fresh_state(tello)
    observed["height_after_takeoff"] = tello.get_height()
    observed["tof_after_takeoff"] = tello.get_distance_tof()
    # The read commands djitellopy parses itself (SDK 1.3 reads included).
    observed["query_height_dm"] = tello.query_height()
    observed["query_tof_cm"] = tello.query_distance_tof()
    observed["query_speed"] = tello.query_speed()
    observed["query_flight_time"] = tello.query_flight_time()
    # query_attitude parses its reply with parse_state too: not a state packet.
    observed["query_attitude"] = tello.query_attitude()
    states["n"] -= 1

    # Forward at 40 % for 1.5 s, an rc every 50 ms, as a joystick would send it.
    speeds, pitches = [], []
    t = time.monotonic()
    while time.monotonic() - t < 1.5:
        tello.send_rc_control(0, 40, 0, 0)
        time.sleep(0.05)
        speeds.append(tello.get_speed_x())
        pitches.append(tello.get_pitch())
    tello.send_rc_control(0, 0, 0, 0)
    observed["rc_sent"] = len(speeds) + 1
    observed["rc_speed_x"] = speeds
    observed["rc_max_speed_x"] = max(speeds)
    observed["rc_min_pitch"] = min(pitches)
    observed["rc_max_pitch"] = max(pitches)
    time.sleep(1.5)  # the virtual Tello brakes to a hover
    observed["speed_x_after_stop"] = fresh_state(tello)["vgx"]
    observed["height_during_flight"] = tello.get_height()

    t = time.monotonic()
    tello.land()
    observed["land_s"] = round(time.monotonic() - t, 3)
    state = fresh_state(tello)
    observed["height_after_land"] = state["h"]
    observed["flight_time_s"] = state["time"]
    observed["battery_after"] = state["bat"]
    observed["last_state"] = state
    observed["elapsed_s"] = round(time.monotonic() - t0, 3)
    observed["states_received"] = states["n"]
    tello.end()


try:
    main()
    status = 0
except Exception as e:  # noqa: BLE001 - any failure is reported, with what was seen so far
    traceback.print_exc()
    observed["error"] = f"{type(e).__name__}: {e}"
    status = 1
observed["log"] = collect.messages
observed.setdefault("states_received", states["n"])
print(json.dumps(observed), flush=True)
sys.exit(status)
