"""The charging worlds of ``[charger] world`` (docs/assumptions.md, "Charging worlds"), flown as a user would:
short lockstep drift-piw missions with in-process agents and low start batteries, read back from their logs.

* ``instant_swap``: a UAV that lands on a USV deck lifts off again within a few seconds, with a full battery;
* ``base_vessel``: every landing on a deck is on the base vessel, no USV charges anyone or schedules;
* a misspelt world is one line and a non-zero exit.

The default world ("usv") is today's behaviour: the golden logs (tests/regression) pin it.
"""

from __future__ import annotations

import itertools
import math
import re
import tomllib
from pathlib import Path

import pytest
import tomli_w

from seasar.autonomy.charging.base import BASE_DECK_ID
from seasar.bridges.mcap_io import LogReader
from seasar.bridges.zenoh.codecs import decode_key
from tests.helpers import ROOT, seasar_process

pytestmark = pytest.mark.timeout(600)

E_MAX_WH = 97.58  # drift-piw's battery (Table 1)
SWAP_LEAVES_S = 10.0  # an instant swap: touchdown to lift-off within this (a few agent periods of 2 s)
_DOCK = re.compile(r"UAV (\d+) (touched down on|lifted off) (USV \d+|the base vessel \(pad \d+\)|the water)")


def _fly(tmp_path: Path, charger: dict, uavs: int, usvs: int, duration_s: float) -> tuple[Path, str]:
    """Fly drift-piw with ``[charger]`` = ``charger`` and start batteries of 50-60 %; (the log, stdout)."""
    tree = tomllib.loads((ROOT / "sitl" / "scenarios" / "drift-piw.toml").read_text())
    tree["fleet"].update(uavs=uavs, usvs=usvs, uav_battery_min_frac=0.5, uav_battery_max_frac=0.6)
    tree["charger"] = charger
    scen = tmp_path / "case.toml"
    scen.write_text(tomli_w.dumps(tree))
    log = tmp_path / "run.mcap"
    flags = f"--lockstep --duration-s {duration_s:g} --agents inproc --search greedy_ig --base-port 0"
    r = seasar_process("sitl", "--scenario", str(scen), *flags.split(), "--log", str(log), timeout_s=540)
    assert r.returncode == 0, r.stderr[-3000:]
    return log, r.stdout


def _read(log: Path) -> tuple[list[tuple[float, int, str, str]], dict[int, list], list, dict]:
    """(docking events (t_s, uav, what, where), UAV telemetry by id [(t_s, msg)], assignments, metadata)."""
    reader = LogReader(log)
    docking, tele, assignments = [], {}, []
    for m in reader.messages():
        if m.topic == "sar/sim/events":
            ev = decode_key(m.topic, bytes(m.data))
            hit = _DOCK.fullmatch(ev.message)
            if hit:
                docking.append((ev.stamp_ns / 1e9, int(hit.group(1)), hit.group(2), hit.group(3)))
        elif re.fullmatch(r"sar/uav/\d+/telemetry", m.topic):
            msg = decode_key(m.topic, bytes(m.data))
            tele.setdefault(msg.system_id, []).append((msg.stamp_ns / 1e9, msg))
        elif m.topic.endswith("/charge_assignment"):
            assignments.append(decode_key(m.topic, bytes(m.data)))
    return docking, tele, assignments, reader.metadata()


def test_instant_swap_sends_a_landed_uav_off_at_once_with_a_full_battery(tmp_path: Path) -> None:
    log, out = _fly(tmp_path, {"world": "instant_swap"}, uavs=2, usvs=1, duration_s=1800)
    assert "charging world instant_swap" in out.splitlines()[0]
    docking, tele, _, meta = _read(log)
    assert meta["seasar.run"]["charging_world"] == "instant_swap"
    downs = [(t, u, where) for t, u, what, where in docking if what == "touched down on" and "USV" in where]
    assert downs, f"no UAV landed on a deck: {docking}"
    for t, uav, where in downs:
        ups = [
            tu for tu, u, what, w in docking if u == uav and what == "lifted off" and w == where and tu >= t
        ]
        assert ups and ups[0] - t <= SWAP_LEAVES_S, f"UAV {uav} down on {where} at {t} s, up at {ups[:1]}"
        # the battery it flies off with (the first telemetry after the lift-off): full
        after = [msg.battery_wh for ts, msg in tele[uav] if ts > ups[0]]
        before = [msg.battery_wh for ts, msg in tele[uav] if ts < t]
        assert after and after[0] >= E_MAX_WH - 1.0, (uav, after[:3])
        assert before and before[-1] < 0.5 * E_MAX_WH, (uav, before[-3:])


def test_base_vessel_takes_every_landing_and_no_usv_charges(tmp_path: Path) -> None:
    base_m = (4000.0, 4500.0)
    charger = {"world": "base_vessel", "base_m": list(base_m), "base_pads": 1}
    log, out = _fly(tmp_path, charger, uavs=3, usvs=1, duration_s=2400)
    assert "charging world base_vessel" in out.splitlines()[0]
    docking, tele, assignments, meta = _read(log)
    assert meta["seasar.run"]["charging_world"] == "base_vessel"
    on_decks = [(t, u, w) for t, u, what, w in docking if what == "touched down on" and w != "the water"]
    assert on_decks, f"no UAV landed on the base vessel: {docking}"
    assert all(w == "the base vessel (pad 1)" for _, _, w in on_decks), on_decks
    assert not assignments, "a USV scheduled a charge in the base_vessel world"
    for t, uav, _ in on_decks:  # it sat where the scenario put the base vessel
        at = min(tele[uav], key=lambda s: abs(s[0] - t))[1]
        assert math.hypot(at.north_m - base_m[0], at.east_m - base_m[1]) <= 30.0, (uav, at.north_m, at.east_m)
    # the USVs deliver 0 Wh: a UAV's battery rises only while its telemetry says it sits on the base vessel
    usv_ids, charged_wh = {101}, 0.0
    for uav, samples in tele.items():
        assert not {msg.docked_on for _, msg in samples} & usv_ids, uav
        for (_, a), (_, b) in itertools.pairwise(samples):
            if b.battery_wh > a.battery_wh + 0.05:
                assert BASE_DECK_ID in (a.docked_on, b.docked_on), (uav, a.stamp_ns / 1e9, a.battery_wh)
                charged_wh += b.battery_wh - a.battery_wh
    assert charged_wh > 10.0, charged_wh  # and the base vessel did charge


def test_a_misspelt_world_is_one_line(tmp_path: Path) -> None:
    tree = tomllib.loads((ROOT / "sitl" / "scenarios" / "drift-piw.toml").read_text())
    tree["charger"] = {"world": "instant-swap"}
    scen = tmp_path / "bad.toml"
    scen.write_text(tomli_w.dumps(tree))
    r = seasar_process("sitl", "--scenario", str(scen), "--duration-s", "1", "--no-log", "--base-port", "0")
    assert r.returncode != 0
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "charger.world" in lines[0] and "instant_swap" in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def _world(charger: dict, **fleet: object):  # noqa: ANN202 - a sitl.world.World
    import dataclasses

    from seasar.sitl.models.params import ChargerParams
    from seasar.sitl.scenario import load_scenario
    from seasar.sitl.world import World

    sc = load_scenario("paper")
    sc = dataclasses.replace(
        sc, charger=ChargerParams(**charger), fleet=dataclasses.replace(sc.fleet, **fleet)
    )
    return World(sc)


def test_a_swap_counts_what_the_battery_lacked_as_delivered_by_its_deck() -> None:
    w = _world({"world": "instant_swap"}, uavs=1, usvs=2, uav_start="deck")
    w.uav_energy_wh[:] = 30.0  # on USV 0's deck, motors off
    ev = w.step()
    assert w.uav_energy_wh[0] == pytest.approx(E_MAX_WH)
    assert w.uav_energy_harvested_wh[0] == pytest.approx(E_MAX_WH - 30.0)
    assert w.deck_delivered_wh.tolist() == pytest.approx([E_MAX_WH - 30.0, 0.0])
    assert ev.charge_full == [0] and not w.uav_charging[0]


def test_the_base_vessel_takes_a_landing_uav_and_charges_it_at_p_recv() -> None:
    from seasar.sitl.world import Cmd

    w = _world({"world": "base_vessel", "base_m": (3000.0, 4000.0), "base_pads": 2}, uavs=1, usvs=1)
    assert w.n_pads == 2 and len(w.deck_occupant) == 3
    w.uav_pos[0] = (3010.0, 4000.0)  # 10 m from the base, within the beacon's capture
    w.uav_alt[0], w.uav_airborne[0], w.uav_energy_wh[0] = 5.0, True, 40.0
    w.uav_cmd.kind[0] = int(Cmd.LAND)
    for _ in range(100):
        w.step()
        if w.uav_on_deck[0] >= 0:
            break
    assert w.uav_on_deck[0] == 1 and w.is_base_deck(1)  # the base's first pad, after the one USV
    assert tuple(w.uav_pos[0]) == pytest.approx((3000.0, 4000.0))
    w.uav_cmd.kind[0] = int(Cmd.IDLE)
    w.step()  # motors off on the pad
    e0 = float(w.uav_energy_wh[0])
    for _ in range(50):  # 10 s at 184.1 W: 24 V x 10 A x 0.95 x 0.85 x 0.95
        w.step()
    assert float(w.uav_energy_wh[0]) - e0 == pytest.approx(184.11 * 10.0 / 3600.0, rel=1e-3)
    assert w.deck_delivered_wh[0] == 0.0 and w.deck_delivered_wh[1] > 0.5
