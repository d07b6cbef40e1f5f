"""The search that plans its charging (``--search greedy_charge``) flown as a user would: a short lockstep
drift-piw mission, 2 UAVs and 1 USV with low start batteries, read back from its log. The policy asks for its
charge before the agent's own threshold, the charging cycle runs, and no UAV goes below E_th."""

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

E_TH_WH = 0.20 * 97.58  # drift-piw's reserve: e_th_frac x E_max (Table 1)
_ASK = re.compile(r"requesting a charge \(([\d.]+) Wh, threshold ([\d.]+) Wh\)")


def test_greedy_charge_asks_early_charges_and_keeps_every_uav_above_e_th(tmp_path: Path) -> None:
    tree = tomllib.loads((ROOT / "sitl" / "scenarios" / "drift-piw.toml").read_text())
    tree["fleet"].update(uavs=2, usvs=1, uav_battery_min_frac=0.5, uav_battery_max_frac=0.6)
    scen = tmp_path / "case.toml"
    scen.write_text(tomli_w.dumps(tree))
    log = tmp_path / "run.mcap"
    flags = "--seed 1 --lockstep --duration-s 1800 --agents inproc --search greedy_charge --base-port 0"
    r = seasar_process("sitl", "--scenario", str(scen), *flags.split(), "--log", str(log), timeout_s=540)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "(greedy_charge / " in r.stdout, r.stdout[:2000]

    asks, lowest, docked = [], {}, set()
    for m in LogReader(log).messages():
        if re.fullmatch(r"sar/uav/\d+/events", m.topic):
            hit = _ASK.search(decode_key(m.topic, bytes(m.data)).message)
            if hit:
                asks.append((float(hit.group(1)), float(hit.group(2))))
        elif re.fullmatch(r"sar/uav/\d+/telemetry", m.topic):
            msg = decode_key(m.topic, bytes(m.data))
            lowest[msg.system_id] = min(lowest.get(msg.system_id, 1e9), msg.battery_wh)
            if msg.docked_on:
                docked.add(msg.system_id)
    assert sorted(lowest) == [1, 2]
    assert min(lowest.values()) >= E_TH_WH, lowest
    assert docked, "no UAV charged on the deck"
    # the agent's own rule asks at or below its threshold; the plan asked above it at least once
    assert any(energy > threshold for energy, threshold in asks), asks
