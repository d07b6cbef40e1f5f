"""COMMAND_ACK latency of the SITL vehicles, measured by a plain pymavlink ground station.

    .venv/bin/python bench/ack_latency.py [--n 25] [--uavs 5] [--usvs 3] [--speedup 1]

Starts ``seasar sitl --speedup 1 --uavs 5 --usvs 3 --agents none --base-port 0`` as its own process, opens
one pymavlink link per vehicle, and sends each vehicle ``--n`` COMMAND_LONG MAV_CMD_REQUEST_MESSAGE
(AUTOPILOT_VERSION: harmless, it changes nothing on the vehicle), one at a time, each after a random pause
of up to one physics step so the commands fall at every phase of the step. The latency of one is the wall
time from its send to the COMMAND_ACK for it. Prints the median and the 99th percentile over all vehicles
(target: median < 5 ms, p99 < 20 ms), the largest, and the load average of the machine meanwhile.
"""

from __future__ import annotations

import argparse
import os
import random
import re
import signal
import statistics
import subprocess
import sys
import time

from pymavlink import mavutil

CONN_RE = re.compile(r"^\s+(uav|usv)/(\d+)\s+sysid\s+(\d+)\s+(udpout:127\.0\.0\.1:\d+)")
STEP_S = 0.2  # the paper scenario's physics step (time.dt_s)


def start(uavs: int, usvs: int, speedup: float) -> tuple[subprocess.Popen, dict[str, tuple[int, str]]]:
    cmd = [sys.executable, "-m", "seasar", "sitl", "--speedup", f"{speedup:g}", "--uavs", str(uavs),
           "--usvs", str(usvs), "--agents", "none", "--base-port", "0", "--no-log"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))  # fmt: skip
    found: dict[str, tuple[int, str]] = {}
    deadline = time.monotonic() + 30.0
    while len(found) < uavs + usvs and time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        c = CONN_RE.match(line)
        if c:
            found[f"{c.group(1)}/{c.group(2)}"] = (int(c.group(3)), c.group(4))
    if len(found) < uavs + usvs:
        proc.kill()
        sys.exit("ack_latency: seasar sitl did not print its vehicles' addresses")
    return proc, found


def one(link: object, sysid: int, timeout_s: float = 2.0) -> float | None:
    """Send one REQUEST_MESSAGE to ``sysid`` and return the seconds until its ACK (None: none came)."""
    while link.recv_match(blocking=False) is not None:  # drop the telemetry queued meanwhile
        pass
    cmd = mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE
    sent = time.perf_counter()
    link.mav.command_long_send(sysid, 1, cmd, 0, mavutil.mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                               0, 0, 0, 0, 0, 0)  # fmt: skip
    while True:
        left = timeout_s - (time.perf_counter() - sent)
        if left <= 0:
            return None
        m = link.recv_match(type="COMMAND_ACK", blocking=True, timeout=left)
        if m is not None and m.command == cmd:
            return time.perf_counter() - sent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=25, help="commands per vehicle")
    ap.add_argument("--uavs", type=int, default=5)
    ap.add_argument("--usvs", type=int, default=3)
    ap.add_argument("--speedup", type=float, default=1.0)
    a = ap.parse_args()
    if a.n < 1 or a.uavs < 0 or a.usvs < 0 or a.uavs + a.usvs < 1 or not a.speedup > 0:
        sys.exit("ack_latency: --n must be >= 1, --speedup > 0, and the fleet must have a vehicle")
    proc, vehicles = start(a.uavs, a.usvs, a.speedup)
    rng = random.Random(1)
    lat: list[float] = []
    lost = 0
    try:
        links = {}
        for name, (sysid, url) in vehicles.items():
            links[name] = (sysid, mavutil.mavlink_connection(url, source_system=255, source_component=190))
            links[name][1].mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                                              0, 0, 0)  # fmt: skip
        time.sleep(1.0)
        load0 = os.getloadavg()[0]
        for _ in range(a.n):
            for sysid, link in links.values():
                time.sleep(rng.uniform(0.0, STEP_S / a.speedup))
                d = one(link, sysid)
                if d is None:
                    lost += 1
                else:
                    lat.append(d)
        load1 = os.getloadavg()[0]
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
    if not lat:
        sys.exit("ack_latency: no COMMAND_ACK came back")
    lat.sort()
    p99 = lat[min(len(lat) - 1, int(round(0.99 * (len(lat) - 1))))]
    print(f"fleet {a.uavs} UAVs + {a.usvs} USVs at --speedup {a.speedup:g}: {len(lat)} ACKs, {lost} missing")
    print(f"ACK latency: median {statistics.median(lat) * 1e3:.2f} ms, p99 {p99 * 1e3:.2f} ms, "
          f"max {lat[-1] * 1e3:.2f} ms (load average {load0:.2f} -> {load1:.2f})")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
