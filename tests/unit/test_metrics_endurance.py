"""The endurance figures of ``seasar metrics`` (issue 33): UAV-hours by activity from a scripted log whose
hours are known by hand, the predicted cloud's region on hand-counted particles, POS at 1/2/4/8 h and the
survivors found in time, the block in the text and JSON output, and a real drift-piw lockstep run whose
UAVs' activities account for all their time once."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from seasar.analysis import metrics
from seasar.analysis.results import Activity
from seasar.analysis.sar import SarAccumulator, cloud_region
from seasar.bridges.recorder import McapRecorder, RunInfo
from seasar.bridges.zenoh import codecs, keys
from seasar.bridges.zenoh.codecs import LandedState
from seasar.cli import main
from tests.helpers import ROOT, seasar_process

pytestmark = pytest.mark.timeout(120)
S = 1_000_000_000
CORNER_M = (9950.0, 9950.0)  # far north-east of the drift: no particle comes near it in two hours


def test_cloud_region_on_hand_counted_particles() -> None:
    """10 particles on a 4 x 4 grid of 10 m cells: 5 in (0, 0), 3 in (1, 2), 1 in (3, 3), 1 in (2, 0)."""
    cells = [(0, 0)] * 5 + [(1, 2)] * 3 + [(3, 3), (2, 0)]
    pos = np.array([[10.0 * r + 5.0, 10.0 * c + 5.0] for r, c in cells])
    # 90 %: 9 particles, reached at level 1, where both single cells tie: all four cells
    want = np.zeros((4, 4), bool)
    want[0, 0] = want[1, 2] = want[3, 3] = want[2, 0] = True
    assert (cloud_region(pos, 10.0, 4, mass=0.9) == want).all()
    # 80 %: 8 particles, reached at level 3: the two dense cells alone
    want[3, 3] = want[2, 0] = False
    assert (cloud_region(pos, 10.0, 4, mass=0.8) == want).all()
    # two of the ten outside the area: the eight inside hold less than 90 %, so every cell with one is in
    out = np.concatenate([pos[:8], [[-5.0, 5.0], [5.0, 45.0]]])
    assert cloud_region(out, 10.0, 4, mass=0.9).sum() == 2


def test_cloud_region_through_a_3_x_3_view() -> None:
    """4 particles in (1, 1) and 1 in (3, 3): the 3 x 3 blocks about the cells of rows and columns 0-2 hold
    4 (about (2, 2): 5), those about (2, 3), (3, 2), (3, 3) hold 1, the rest 0. 80 % (4 particles) is held
    at level 4: the nine cells of rows and columns 0-2; all five at level 1: those and the three cells by
    (3, 3)."""
    pos = np.array([[15.0, 15.0]] * 4 + [[35.0, 35.0]])
    want = np.zeros((4, 4), bool)
    want[:3, :3] = True
    assert (cloud_region(pos, 10.0, 4, half_cells=1, mass=0.8) == want).all()
    want[2, 3] = want[3, 2] = want[3, 3] = True
    assert (cloud_region(pos, 10.0, 4, half_cells=1, mass=1.0) == want).all()


def scenario_toml() -> str:
    """drift-piw with one UAV pair and a USV, a 2 h run, 2000 particles, a survival time of 8000 s (the
    search starts 7200 s after the distress, so a survivor found after 800 s is found too late)."""
    text = (ROOT / "sitl/scenarios/drift-piw.toml").read_text()
    text = text.replace("uavs = 5", "uavs = 2").replace("usvs = 3", "usvs = 1")
    text = text.replace("duration_s = 14400.0", "duration_s = 7200.0")
    text = text.replace("survival_time_s = 21600.0", "survival_time_s = 8000.0\nparticles = 2000")
    assert "particles = 2000" in text and "duration_s = 7200.0" in text
    return text


def _state(
    t: int, uav: int, where: tuple[float, float], height_m: float, **kw: object
) -> codecs.VehicleState:
    return codecs.VehicleState(
        t * S, uav, where[0], where[1], -height_m, 35.9, 120.7, height_m, battery_wh=50.0, **kw
    )


def _airborne(t: int, uav: int, where: tuple[float, float], height_m: float = 150.0) -> codecs.VehicleState:
    return _state(t, uav, where, height_m, armed=True, landed_state=LandedState.IN_AIR)


def scripted_messages(centre: dict[int, tuple[float, float]]) -> list[tuple[str, object]]:
    """UAV 1 (1 Hz, 0 .. 1920 s): 600 s searching at the cloud's centre, 300 s at search altitude far from
    the cloud, 900 s charging on USV 101's deck, 120 s on the water (a log without a landed state).
    UAV 2 (0 .. 900 s): bound for USV 101 from its assignment at 0 while over the cloud (300 s transit),
    100 s on the deck not charging (the simulator's touchdown only: docked_on 0), 100 s climbing at 50 m over
    the cloud after withdrawing its request (a late repeat of the assignment must not bind it again), 300 s
    searching, 100 s out of action. Looks covering the whole area at 1000 s and 5000 s; survivor 0 found at
    500 s, survivor 1 at 1500 s; the clock ticks every 2 s to 7200 s. ``centre``: the cloud's centre per s."""
    out: list[tuple[str, object]] = []
    every = tuple((r, c) for r in range(100) for c in range(100))
    for t in range(0, 7201):
        ts = t * S
        if t % 2 == 0:
            out.append((keys.clock(), codecs.Clock(ts, ("uav/1", "uav/2", "usv/101"))))
        if t in (1000, 5000):
            look = codecs.Look(1, ts, every, (False,) * len(every))
            out.append((keys.looks(1), codecs.Looks(ts, 1, (look,))))
        if t in (500, 1500):
            hit = codecs.TruthTarget(t // 1000, 3000.0, 4000.0)
            out.append((keys.truth_detections(), codecs.TruthDetections(ts, 1, (hit,))))
        if t == 0:
            out.append((keys.charge_request(2), codecs.ChargingRequest(ts, "uav2-1", 2, 0.0, 0.0, 30.0, 0.8)))
            out.append(
                (keys.charge_assignment(101), codecs.ChargingAssignment(ts, "uav2-1", 2, 101, 0.0, 0.0, ts))
            )
        if t == 300:
            out.append((keys.sim_events(), codecs.Event(ts, "UAV 2 touched down on USV 101", name="sim")))
        if t == 400:
            out.append((keys.sim_events(), codecs.Event(ts, "UAV 2 lifted off USV 101", name="sim")))
            withdraw = codecs.ChargingRequest(ts, "uav2-1", 2, 0.0, 0.0, 90.0, 0.1, withdrawn=True)
            out.append((keys.charge_request(2), withdraw))
        if t == 410:
            out.append(
                (keys.charge_assignment(101), codecs.ChargingAssignment(ts, "uav2-1", 2, 101, 0.0, 0.0, ts))
            )
        if t <= 1920:
            out.append((keys.telemetry("uav", 1), _uav1(t, centre[t])))
        if t <= 900:
            out.append((keys.telemetry("uav", 2), _uav2(t, centre[t])))
    return out


def _uav1(t: int, centre: tuple[float, float]) -> codecs.VehicleState:
    if t < 600:
        return _airborne(t, 1, centre)
    if t < 900:
        return _airborne(t, 1, CORNER_M)
    if t < 1800:
        return _state(t, 1, centre, 1.0, landed_state=LandedState.ON_GROUND, charging=True, docked_on=101)
    return _state(t, 1, centre, 0.0)  # landed state undefined, at sea level


def _uav2(t: int, centre: tuple[float, float]) -> codecs.VehicleState:
    if t < 300 or 500 <= t < 800:
        return _airborne(t, 2, centre)
    if t < 400:
        return _state(t, 2, centre, 1.0, landed_state=LandedState.ON_GROUND)
    if t < 500:
        return _airborne(t, 2, centre, 50.0)
    return _state(t, 2, centre, 0.0, landed_state=LandedState.ON_GROUND, disabled=True)


@pytest.fixture(scope="module")
def scripted(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    """The scripted log and the cloud its metrics read (the scenario's, the one every planner drifts)."""
    from seasar.sitl.configlib import from_dict
    from seasar.sitl.scenario import Scenario

    toml = scenario_toml()
    sc = from_dict(Scenario, tomllib.loads(toml))
    cloud = SarAccumulator(sc).map.cloud
    centre = {t: tuple(float(x) for x in cloud.at(float(t)).mean(0)) for t in range(0, 1921)}
    path = tmp_path_factory.mktemp("endurance") / "scripted.mcap"
    info = RunInfo(scenario="drift-piw", seed=0, scenario_toml=toml, extra={"duration_s": "7200"})
    with McapRecorder(path, info, flush_interval_s=None) as rec:
        for key, msg in scripted_messages(centre):
            assert rec.write_message(key, msg), key
    return path, cloud


def test_the_script_lies_where_it_says(scripted: tuple[Path, object]) -> None:
    """The premise of the hand counts: no particle near the far corner while UAV 1 is there."""
    _, cloud = scripted
    for t in range(600, 900, 60):
        p = cloud.at(float(t))
        assert np.hypot(p[:, 0] - CORNER_M[0], p[:, 1] - CORNER_M[1]).min() > 1000.0


def expected_pos(cloud: object) -> tuple[float, float]:
    """Koopman's POS after each whole-area look, by hand: a particle inside the area at a look is seen once
    more, and ``POS = 1 - mean (1 - d)^n`` with d = 0.9 (a few particles have drifted out of the area)."""
    seen = [((cloud.at(t) >= 0.0) & (cloud.at(t) < 10_000.0)).all(-1) for t in (1000.0, 5000.0)]
    assert 0.9 < seen[0].mean() < 1.0  # most, not all, inside
    return float(1 - np.mean(0.1 ** seen[0])), float(1 - np.mean(0.1 ** (seen[0].astype(int) + seen[1])))


def test_scripted_hours_exactly(scripted: tuple[Path, object]) -> None:
    m, _ = metrics.metrics_from_log(scripted[0])
    e = m.endurance
    assert e is not None and e.over == "the cloud"
    u1, u2 = e.uavs
    assert (u1.uav_id, u2.uav_id) == (1, 2)
    assert u1.seconds == {
        Activity.SEARCHING: 600.0,
        Activity.TRANSIT: 300.0,
        Activity.CHARGING: 900.0,
        Activity.WAITING_DECK: 0.0,
        Activity.WAITING_WATER: 120.0,
        Activity.DISABLED: 0.0,
    }
    assert u2.seconds == {
        Activity.SEARCHING: 300.0,
        Activity.TRANSIT: 400.0,
        Activity.CHARGING: 0.0,
        Activity.WAITING_DECK: 100.0,
        Activity.WAITING_WATER: 0.0,
        Activity.DISABLED: 100.0,
    }
    assert (u1.total_s, u2.total_s) == (1920.0, 900.0)
    assert e.searching_h == pytest.approx(900 / 3600) and e.transit_h == pytest.approx(700 / 3600)
    assert e.charging_h == pytest.approx(900 / 3600) and e.waiting_h == pytest.approx(220 / 3600)
    assert e.hours() == pytest.approx(2820 / 3600)


def test_pos_at_hours_and_survivors_in_time(scripted: tuple[Path, object]) -> None:
    """POS after the whole-area looks at 1000 s and 5000 s as :func:`expected_pos` counts it, at 1 and 2 h
    the POS curve's values there; the 2 h run has no 4 and 8 h figures. Survivor 0 was found at 500 s (7700 s after the distress, within 8000 s),
    survivor 1 at 1500 s (too late)."""
    m, _ = metrics.metrics_from_log(scripted[0])
    pos_1h, pos_2h = expected_pos(scripted[1])
    e, sar = m.endurance, m.sar
    assert e is not None and sar is not None

    def curve(t_s: float) -> float:  # the POS curve's last sample at or before t_s
        return [x for t, x in sar.pos if t <= t_s][-1]

    assert e.pos_at(3600.0) == curve(3600.0) == pytest.approx(pos_1h)
    assert e.pos_at(7200.0) == curve(7200.0) == pytest.approx(pos_2h)
    assert e.pos_at(14400.0) is None and e.pos_at(28800.0) is None
    assert (e.survivors, e.found_within_survival) == (4, 1)
    assert e.found_within_survival == sar.found_alive  # the one definition the survivors line prints too


def test_text_and_json(scripted: tuple[Path, object], capsys: pytest.CaptureFixture[str]) -> None:
    path = scripted[0]
    pos_1h, pos_2h = expected_pos(scripted[1])
    assert main(["metrics", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("endurance  "))
    assert lines[at - 1].startswith("lowest UAV battery")  # after the charging block
    assert lines[at : at + 4] == [
        "endurance  0.78 UAV-hours of 2 UAVs: 0.25 h (32 %) searching over the cloud, 0.19 h (25 %) in "
        "transit, 0.25 h (32 %) charging, 0.06 h (8 %) waiting (0.03 h on the water), 0.03 h (4 %) out of "
        "action",
        "  UAV 1    0.17 h (31 %) searching, 0.08 h (16 %) in transit, 0.25 h (47 %) charging, 0.03 h (6 %) "
        "waiting (0.03 h on the water)",
        "  UAV 2    0.08 h (33 %) searching, 0.11 h (44 %) in transit, 0.00 h (0 %) charging, 0.03 h (11 %) "
        "waiting, 0.03 h (11 %) out of action",
        f"  POS      {100 * pos_1h:.1f} % at 1 h, {100 * pos_2h:.1f} % at 2 h, - at 4 h, - at 8 h; 1/4 survivors "
        "found within the survival time",
    ]
    assert lines[at + 4].startswith("lost       ")
    assert main(["metrics", str(path), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)["endurance"]
    assert d["over"] == "the cloud"
    hours = {"searching": 900, "transit": 700, "charging": 900, "waiting": 220, "waiting_on_water": 120}
    hours |= {"out_of_action": 100, "total": 2820}
    assert d["uav_hours"] == pytest.approx({k: v / 3600 for k, v in hours.items()})
    assert d["per_uav"]["1"]["searching"] == pytest.approx(600 / 3600)
    assert d["per_uav"]["2"]["waiting"] == pytest.approx(100 / 3600) and d["per_uav"]["2"]["total"] == 0.25
    assert d["pos"] == {"1h": pytest.approx(pos_1h), "2h": pytest.approx(pos_2h), "4h": None, "8h": None}
    assert (d["survivors"], d["found_within_survival"]) == (4, 1)


def test_the_paper_scenario_searches_over_the_area(tmp_path: Path) -> None:
    """The mini-mission (no SAR case): UAVs at search altitude over the area search; UAV 2's telemetry
    sample dropped at 77 s leaves no hole in its time; no POS line."""
    from tests.unit.mini_mission import write_mission

    path = tmp_path / "mini.mcap"
    write_mission(path)
    m, _ = metrics.metrics_from_log(path)
    e = m.endurance
    assert e is not None and e.over == "the area" and e.survivors is None
    u1, u2 = e.uavs
    assert u2.seconds[Activity.SEARCHING] == u2.total_s == 120.0  # north along east = 850 m, 150 m up
    assert u1.seconds[Activity.CHARGING] == 31.0  # telemetry charging on USV 101 from 60 s to 90 s
    assert u1.total_s == 120.0
    text = m.summary_lines()
    assert sum(line.startswith("endurance  ") for line in text) == 1
    assert not any(line.startswith("  POS ") for line in text)


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_real_run_accounts_for_each_uav_once(tmp_path: Path) -> None:
    """drift-piw, 2 UAVs and a USV, 1800 s in lockstep with in-process agents, batteries low enough that the
    UAVs charge: each UAV's activities sum to its whole time in the log (about the run), the deck time
    matches the charging sessions the metrics find from telemetry and docking events, and a UAV that waited
    on the water for the deck shows it."""
    case = tmp_path / "case.toml"
    text = (ROOT / "sitl/scenarios/drift-piw.toml").read_text()
    text = text.replace("uavs = 5", "uavs = 2").replace("usvs = 3", "usvs = 1")
    text = text.replace("uav_battery_min_frac = 0.60", "uav_battery_min_frac = 0.55")
    text = text.replace("uav_battery_max_frac = 1.00", "uav_battery_max_frac = 0.65")
    case.write_text(text)
    log = tmp_path / "run.mcap"
    flags = "--lockstep --duration-s 1800 --agents inproc --base-port 0 --quiet".split()
    r = seasar_process("sitl", "--scenario", str(case), *flags, "--log", str(log), timeout_s=280)
    assert r.returncode == 0, r.stderr
    m, acc = metrics.metrics_from_log(log)
    e = m.endurance
    assert e is not None and len(e.uavs) == 2
    for u in e.uavs:
        tr = acc.telemetry[("uav", u.uav_id)]
        assert sum(u.seconds.values()) == pytest.approx(tr.t_s[-1] - tr.t_s[0])
        assert u.total_s >= 1790.0 and u.total_s <= 1800.0  # the whole run, telemetry every 2 s
        assert u.seconds[Activity.TRANSIT] > 0.0
    assert e.charging_h > 0.05  # a charge of at least three minutes happened
    for u in e.uavs:  # on a deck through its sessions (to their end, or the run's); telemetry every 2 s
        sessions = [s for s in m.served if s.uav_id == u.uav_id]
        on_deck = u.seconds[Activity.CHARGING] + u.seconds[Activity.WAITING_DECK]
        assert on_deck >= sum(s.end_s - s.start_s for s in sessions) - 6.0 * len(sessions)
    if any(s.on_water_s is not None for s in m.services):
        assert e.hours(Activity.WAITING_WATER) > 60 / 3600


def test_a_flight_to_the_base_vessel_is_transit(tmp_path: Path) -> None:
    """In the base_vessel world no USV assigns a request: a UAV flies to the base as soon as its request
    opens, so that flight is transit even over the cloud at search altitude (it was counted as search).
    UAV 1 (0 .. 900 s): 300 s searching over the cloud, its request at 300 s, 300 s flying to the base over
    the cloud, 300 s charging on a pad."""
    from seasar.sitl.configlib import from_dict
    from seasar.sitl.scenario import Scenario

    toml = scenario_toml() + '\n[charger]\nworld = "base_vessel"\n'
    sc = from_dict(Scenario, tomllib.loads(toml))
    assert sc.charger.base_vessel
    cloud = SarAccumulator(sc).map.cloud
    out: list[tuple[str, object]] = []
    for t in range(0, 901):
        ts = t * S
        if t % 2 == 0:
            out.append((keys.clock(), codecs.Clock(ts, ("uav/1", "usv/101"))))
        if t == 300:
            out.append((keys.charge_request(1), codecs.ChargingRequest(ts, "uav1-1", 1, 0.0, 0.0, 30.0, 0.8)))
        centre = tuple(float(x) for x in cloud.at(float(t)).mean(0))
        if t < 600:
            state = _airborne(t, 1, centre)
        else:
            state = _state(t, 1, centre, 1.0, landed_state=LandedState.ON_GROUND, charging=True)
        out.append((keys.telemetry("uav", 1), state))
    path = tmp_path / "base.mcap"
    info = RunInfo(scenario="drift-piw", seed=0, scenario_toml=toml, extra={"duration_s": "900"})
    with McapRecorder(path, info, flush_interval_s=None) as rec:
        for key, msg in out:
            assert rec.write_message(key, msg), key
    m, _ = metrics.metrics_from_log(path)
    (u1,) = m.endurance.uavs
    assert u1.seconds[Activity.SEARCHING] == 300.0
    assert u1.seconds[Activity.TRANSIT] == 300.0
    assert u1.seconds[Activity.CHARGING] == 300.0
