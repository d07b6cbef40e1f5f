"""The SITL vehicles answer as firmware does: at once, not at the next physics step, and a retried takeoff
is acknowledged again without being flown twice."""

from __future__ import annotations

import math
import random
import statistics
import time

from seasar.bridges.mavlink import mav
from seasar.bridges.mavlink_client import VehicleClient

STEP_S = 0.2  # the paper scenario's physics step (time.dt_s)


def test_ack_comes_long_before_the_next_step(sitl):
    # At a quarter of real time a step lasts 0.8 wall seconds: a vehicle that answered only at its next
    # step would take 0.4 s in the median over commands sent at random phases of the step.
    speedup = 0.25
    period_s = STEP_S / speedup
    s = sitl("--uavs", "1", "--usvs", "1", "--speedup", f"{speedup}", "--duration-s", "600")
    rng = random.Random(7)
    with VehicleClient(s.vehicles["usv/101"]) as c:
        c.connect()
        took = []
        for _ in range(10):
            time.sleep(rng.uniform(0.0, period_s))
            t0 = time.perf_counter()
            r = c.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, timeout_s=6.0)
            took.append(time.perf_counter() - t0)
            assert r == mav.MAV_RESULT_ACCEPTED
        # The parameter protocol answers on arrival too.
        t0 = time.perf_counter()
        c.link.send(c.link.mav.param_request_read_encode(c.target_system, 1, b"SYSID_MYGCS", -1))
        pv = c.wait(lambda m: m.param_id == "SYSID_MYGCS", timeout_s=3.0, types=("PARAM_VALUE",))
        param_s = time.perf_counter() - t0
    assert pv.param_value == 255
    assert statistics.median(took) < period_s / 10, took
    assert param_s < period_s / 4, param_s


def _landed_state(c: VehicleClient) -> int:
    return c.wait(lambda m: True, timeout_s=3.0, types=("EXTENDED_SYS_STATE",)).landed_state


def test_a_retried_takeoff_is_accepted_and_flown_once(sitl):
    s = sitl("--uavs", "1", "--usvs", "0", "--speedup", "10", "--duration-s", "3000")
    with VehicleClient(s.vehicles["uav/1"]) as c:
        c.connect()
        c.set_message_interval(mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 0.2)
        c.set_mode("GUIDED")
        c.arm()
        takeoff = (0, 0, 0, math.nan, 0, 0, 12.0)
        assert c.command(mav.MAV_CMD_NAV_TAKEOFF, *takeoff) == mav.MAV_RESULT_ACCEPTED

        def retry() -> int:  # as MAVSDK resends it: the same command, confirmation counting up
            c._forget_acks(mav.MAV_CMD_NAV_TAKEOFF)
            c.link.send(
                c.link.mav.command_long_encode(c.target_system, 1, mav.MAV_CMD_NAV_TAKEOFF, 1, *takeoff)
            )
            ack = c.wait(
                lambda m: m.command == mav.MAV_CMD_NAV_TAKEOFF, timeout_s=3.0, types=("COMMAND_ACK",)
            )
            return ack.result

        # During the climb, above the 1 m where it used to be DENIED
        c.wait(lambda m: m.relative_alt > 3000, timeout_s=30.0, types=("GLOBAL_POSITION_INT",))
        assert retry() == mav.MAV_RESULT_ACCEPTED
        c.wait(lambda m: m.relative_alt > 11_800, timeout_s=30.0, types=("GLOBAL_POSITION_INT",))
        deadline = time.monotonic() + 10.0
        while "Takeoff complete" not in c.statustext and time.monotonic() < deadline:
            c.poll(0.05)
        assert c.statustext.count("Takeoff complete") == 1
        # After the takeoff was carried out: accepted again, and not flown again
        assert retry() == mav.MAV_RESULT_ACCEPTED
        assert _landed_state(c) == mav.MAV_LANDED_STATE_IN_AIR
        t_end = time.monotonic() + 1.5  # 15 s of vehicle time at --speedup 10
        states = set()
        while time.monotonic() < t_end:
            states.add(_landed_state(c))
        gp = c.wait(lambda m: True, timeout_s=3.0, types=("GLOBAL_POSITION_INT",))
    assert states == {mav.MAV_LANDED_STATE_IN_AIR}
    assert c.statustext.count("Takeoff complete") == 1
    assert 11_500 < gp.relative_alt < 12_500
