"""The autopilot's telemetry schedule and its one-vehicle builders, in process (no launcher)."""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest

from seasar.bridges.mavlink import Peer, decode_frames, mav
from seasar.sitl.autopilot.mission import MissionItem
from seasar.sitl.fleet import Fleet
from seasar.sitl.models import attitude_from_motion, attitude_of
from seasar.sitl.scenario import load_scenario


@pytest.fixture
def copter_and_ear():
    with Fleet(load_scenario("paper").with_fleet(1, 0)) as fleet:
        ear = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        ear.bind(("127.0.0.1", 0))
        ear.setblocking(False)
        ap = fleet.uavs[0]
        ap.link.peers[ear.getsockname()] = Peer(addr=ear.getsockname())
        yield ap, ear
        ear.close()


def _heard(ear: socket.socket) -> list[str]:
    out = []
    while True:
        try:
            data = ear.recv(65535)
        except BlockingIOError:
            return out
        out += [m.get_type() for m in decode_frames(data)]


def test_mission_current_waits_for_a_mission_then_goes_at_once(copter_and_ear):
    ap, ear = copter_and_ear
    for name in ap._intervals_ns:  # every stream at 1 Hz, as a ground station may ask
        ap._intervals_ns[name] = 1_000_000_000
    ap.tick(0, False)
    first = _heard(ear)
    assert "HEARTBEAT" in first and "MISSION_CURRENT" not in first  # no mission: nothing to report
    ap.tick(200_000_000, False)  # 0.2 s: every stream sent at 0 is not due again yet
    assert _heard(ear) == []
    ap.mission = [MissionItem(i, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_NAV_WAYPOINT, 0, 1,
                              0.0, 0.0, 0.0, 0.0, 0, 0, 50.0) for i in range(3)]  # fmt: skip
    ap.tick(400_000_000, False)  # off every stream's phase: only the stream held for a mission goes
    assert _heard(ear) == ["MISSION_CURRENT"]
    ap.tick(600_000_000, False)
    assert _heard(ear) == []
    ap.tick(1_000_000_000, False)  # and from then on on its phase, with the others
    assert {"HEARTBEAT", "MISSION_CURRENT", "ATTITUDE"} <= set(_heard(ear))


def test_one_vehicle_attitude_is_the_array_model():
    rng = np.random.default_rng(7)
    accel = rng.normal(0.0, 3.0, (64, 2))
    vel = rng.normal(0.0, 6.0, (64, 2))
    vel[::4] *= 0.01  # some below the 0.5 m/s at which yaw holds
    yaw = rng.uniform(-math.pi, math.pi, 64)
    r, p, y = attitude_from_motion(accel, vel, yaw)
    for i in range(64):
        got = attitude_of(tuple(accel[i]), tuple(vel[i]), float(yaw[i]))
        np.testing.assert_allclose(got, (r[i], p[i], y[i]), rtol=0, atol=1e-12)


def test_one_vehicle_attitude_by_hand():
    # flying east and speeding up at g along its heading: nose down 45 degrees, wings level
    roll, pitch, yaw = attitude_of((0.0, 9.80665), (0.0, 10.0), 0.0)
    assert (
        yaw == pytest.approx(math.pi / 2)
        and pitch == pytest.approx(-math.pi / 4)
        and roll == pytest.approx(0)
    )
    # hovering (no speed) facing west: yaw holds; pushed north, to its right, it rolls right
    roll, pitch, yaw = attitude_of((9.80665, 0.0), (0.0, 0.0), -math.pi / 2)
    assert yaw == -math.pi / 2 and roll == pytest.approx(math.pi / 4) and pitch == pytest.approx(0, abs=1e-12)
