"""A real ground station (MAVProxy, from PyPI) flies a launched vehicle and reads it back."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.helpers import MAVPROXY, run_mavproxy


@pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy is installed by the [dev] extra")
def test_mavproxy_reads_mode_position_and_battery(sitl, tmp_path: Path):
    s = sitl("--uavs", "1", "--usvs", "1", "--seed", "2", "--speedup", "1", "--duration-s", "600")
    script = [
        (4.0, "mode GUIDED"),
        (2.0, "arm throttle"),
        (2.0, "status GLOBAL_POSITION_INT"),
        (0.5, "status BATTERY_STATUS"),
        (0.5, "status HEARTBEAT"),
        (0.5, "param show BATT_CAPACITY"),
        (1.0, "exit"),
    ]
    out = run_mavproxy(s.vehicles["uav/1"], "mode,arm,param", script, tmp_path)
    assert "Detected vehicle 1:1" in out
    assert "GUIDED>" in out  # MAVProxy decoded our ArduCopter mode number
    assert "COMPONENT_ARM_DISARM: ACCEPTED" in out
    pos = re.search(r"GLOBAL_POSITION_INT \{time_boot_ms : (\d+), lat : (\d+), lon : (\d+)", out)
    assert (
        pos
        and 359_000_000 < int(pos.group(2)) < 360_000_000
        and 1_207_000_000 < int(pos.group(3)) < 1_209_000_000
    )
    batt = re.search(r"BATTERY_STATUS \{.*battery_remaining : (\d+)", out)
    assert batt and 30 <= int(batt.group(1)) <= 100
    hb = re.search(r"HEARTBEAT \{type : 2, autopilot : 3, base_mode : (\d+), custom_mode : 4", out)
    assert hb and int(hb.group(1)) & 128  # armed, GUIDED
    assert re.search(r"BATT_CAPACITY\s+4395", out)
