"""Chargers that follow the drift (issue 33), flown as a user would: a short lockstep drift-piw mission with
the ``follow`` planner and scheduler, two UAVs on low batteries and one USV, read back from its summary and
its log."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
import tomli_w

from seasar.bridges.mcap_io import LogReader
from seasar.bridges.zenoh.codecs import decode_key
from tests.helpers import ROOT, seasar_process

pytestmark = pytest.mark.timeout(600)

E_TH_WH = 0.20 * 97.58  # drift-piw's E_th (Table 1: 20 % of 97.58 Wh)


def test_the_follow_pair_flies_drift_piw_with_no_uav_below_e_th(tmp_path: Path) -> None:
    tree = tomllib.loads((ROOT / "sitl" / "scenarios" / "drift-piw.toml").read_text())
    tree["fleet"].update(uavs=2, usvs=1, uav_battery_min_frac=0.45, uav_battery_max_frac=0.55)
    scen = tmp_path / "case.toml"
    scen.write_text(tomli_w.dumps(tree))
    log = tmp_path / "run.mcap"
    flags = "--lockstep --duration-s 1800 --agents inproc --search greedy_ig --base-port 0"
    r = seasar_process(
        "sitl", "--scenario", str(scen), *flags.split(), "--planner", "follow", "--scheduler", "follow",
        "--log", str(log), timeout_s=540,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    assert "greedy_ig / follow / follow" in r.stdout
    # the simulator's account: no time below E_th, and its lowest battery above it
    below = re.search(r"time with a UAV below E_th: ([\d.]+) s", r.stdout)
    lowest = re.search(r"lowest UAV battery ([\d.]+) Wh \([\d.]+ %, UAV \d+\); E_th", r.stdout)
    assert below and float(below.group(1)) == 0.0, r.stdout[-2000:]
    assert lowest and float(lowest.group(1)) > E_TH_WH, r.stdout[-2000:]
    # both UAVs needed a charge within the half hour, and the USV charged them (energy went in on its deck)
    reader = LogReader(log)
    charged: dict[int, float] = {}
    last: dict[int, float] = {}
    for m in reader.messages():
        if re.fullmatch(r"sar/uav/\d+/telemetry", m.topic):
            msg = decode_key(m.topic, bytes(m.data))
            prev = last.get(msg.system_id)
            if prev is not None and msg.docked_on and msg.battery_wh > prev:
                charged[msg.system_id] = charged.get(msg.system_id, 0.0) + msg.battery_wh - prev
            last[msg.system_id] = msg.battery_wh
    assert sum(charged.values()) > 10.0, charged
