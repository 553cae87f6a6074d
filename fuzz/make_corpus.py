#!/usr/bin/env python3
"""Seeds fuzz/corpus/<target>/ from the project's real data (run from anywhere; adds files, never
deletes): the protocol's golden bytes and cbor2 fixtures, the Tello SDK's state strings, commands
and replies of the reference and the tests, a short H.264 stream (fuzz/seeds/stream-32x32.h264:
four 32x32 frames from openh264's encoder, SPS, PPS, IDR, P), lines of examples/traces, and every
configs/**/*.toml. `cargo fuzz cmin` then keeps the inputs that add coverage (BENCHMARKS.md,
"Fuzzing")."""

import hashlib
import pathlib

ROOT = pathlib.Path(__file__).resolve().parent.parent
CORPUS = ROOT / "fuzz" / "corpus"


def put(target, data):
    """Writes one seed named by its content, as libFuzzer names its own."""
    if isinstance(data, str):
        data = data.encode()
    d = CORPUS / target
    d.mkdir(parents=True, exist_ok=True)
    (d / hashlib.sha1(data).hexdigest()).write_bytes(data)


REFERENCE_STATE = (
    "mid:-1;x:-100;y:-100;z:-100;mpry:0,0,0;pitch:0;roll:1;yaw:28;vgx:5;vgy:0;vgz:0;templ:69;"
    "temph:72;tof:6553;h:80;bat:83;baro:-64.11;time:41;agx:-5.00;agy:-26.00;agz:-1010.00\r\n"
)
STATES = [
    REFERENCE_STATE,
    "pitch:-3;roll:0;yaw:-90;vgx:0;vgy:-2;vgz:1;templ:60;temph:63;tof:42;h:40;bat:55;baro:12.5;"
    "time:7;agx:0.00;agy:0.00;agz:-998.00;",
    "pitch:0;roll:0;yaw:0;vgx:0;vgy:0;vgz:0;templ:1;temph:2;tof:10;h:0;bat:99;baro:0;time:0;"
    "agx:0;agy:0;agz:-1000;wind:3;fw:2.1",
    "mid:3;x:12;y:-40;z:80;mpry:1,-2,90;pitch:2;roll:-1;yaw:179;vgx:-10;vgy:3;vgz:-2;templ:70;"
    "temph:73;tof:81;h:80;bat:42;baro:101.37;time:120;agx:12.00;agy:-8.00;agz:-1003.00;\r\n",
]

COMMANDS = [
    "command", "takeoff", "land", "emergency", "stop", "streamon", "streamoff", "motoron",
    "motoroff", "up 50", "down 20", "left 100", "right 500", "forward 50", "back 30", "cw 90",
    "ccw 360", "flip l", "flip b", "go 100 0 50 60", "go -30 25 0 10", "speed 50",
    "rc 10 -20 30 -100", "rc 0 0 0 0", "wifi TELLO-net secret", "ap lab-ap password",
    "port 8890 11111", "setfps high", "setbitrate 3", "setresolution low", "speed?", "battery?",
    "time?", "wifi?", "sdk?", "sn?", "hardware?", "wifiversion?", "ap?", "ssid?", "height?",
    "temp?", "attitude?", "baro?", "tof?", "acceleration?", "curve 20 20 20 40 40 40 30",
    "throwfly", "forward 5000", "rc 200 0 0 0", "", "  command\r\n",
]

REPLIES = [
    "ok", "ok\r\n", "error", "error Not joystick", "error Motor stop", "out of range",
    "unknown command: foo", "87", "87\r\n", "SDK 3.0", "30", "0TQDH8CEDB6L2Y", "TELLO-5B6C1D",
    "pitch:0;roll:1;yaw:28;", "100mm", "agx:-5.00;agy:-26.00;agz:-1010.00;", "90", "OK",
    "ERROR No valid imu",
]


def protocol():
    for hexfile in sorted((ROOT / "protocol/tests/golden").glob("*.hex")):
        put("protocol_decode", bytes.fromhex("".join(hexfile.read_text().split())))
    for cbor in sorted((ROOT / "protocol/tests/fixtures").glob("*.cbor")):
        put("protocol_decode", cbor.read_bytes())
    for key in [
        "advswarm/lab/clock", "advswarm/lab/topology", "advswarm/lab/r1/state",
        "advswarm/lab/tello1/detections_attacked", "advswarm/lab/r2/camera_attacked",
        "advswarm/paper/r1/cmd", "advswarm/lab/r1/alive/7", "advswarm/lab/attack/r2/log",
        "advswarm/lab/*/state", "advswarm/**", "advswarm/lab/clock/extra", "r1", "lab",
    ]:
        put("protocol_key", key)


def tello():
    for s in STATES:
        put("tello_state", s)
    for r in REPLIES:
        put("tello_reply", r)
    # One command each, and the sequences a driver sends (one datagram per line).
    for c in COMMANDS:
        put("tello_command", c)
    put("tello_command", "\n".join(["command", "takeoff", "rc 0 20 0 0", "forward 50", "cw 90",
                                    "battery?", "attitude?", "tof?", "land"]))
    put("tello_command", "\n".join(["command", "streamon", "port 9000 9001", "takeoff",
                                    "go 50 50 0 30", "flip f", "stop", "emergency", "sn?"]))
    put("tello_command", "\n".join(["takeoff", "command", "speed 20", "takeoff", "up 40",
                                    "ccw 45", "down 20", "speed?", "time?", "land", "land"]))


def annexb():
    stream = (ROOT / "fuzz/seeds/stream-32x32.h264").read_bytes()
    # Byte 0 chooses the datagram sizes: small cuts, Tello-sized ones.
    put("annexb", b"\x05" + stream)
    put("annexb", b"\x85" + stream)
    # Three-byte start codes, garbage before the first one, an empty NAL unit.
    put("annexb", b"\x11" + stream.replace(b"\x00\x00\x00\x01", b"\x00\x00\x01"))
    put("annexb", b"\x2a" + b"\xde\xad\x00\x00" + stream + b"\x00\x00\x01\x00\x00\x01")


def replay():
    lines = (ROOT / "examples/traces/exp16-robot2.jsonl").read_text().splitlines()
    for i in range(0, 40, 4):
        put("replay_line", "\n".join(lines[i:i + 4]) + "\n")
    put("replay_line", lines[0] + "\n\n" + lines[1] + "\n")
    level = "[0,0,1,-1,0,0,0,-1,0]"
    put("replay_line", '{"t": 0.0, "R_wc": %s, "y_vel": [0,0,0], "boxes": [{"class": 81, '
        '"conf": 0.85, "xywh": [312.9, 238.2, 60, 40]}]}\n' % level)
    put("replay_line", '{"t": 0.1, "R_wc": %s, "boxes": []}\n{"t": 0.01, "R_wc": %s}\n'
        % (level, level))


def config():
    for toml in sorted((ROOT / "configs").rglob("*.toml")):
        put("config", toml.read_bytes())


if __name__ == "__main__":
    protocol()
    tello()
    annexb()
    replay()
    config()
    for d in sorted(CORPUS.iterdir()):
        print(d.name, len(list(d.iterdir())))
