"""The simulator's side of a SAR case: survivors drawn about the datum, drifting, seen by the camera."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from seasar.sitl.sar import FieldConfig, SARCase, draw_survivors, forecast_error, forecast_fields
from seasar.sitl.scenario import load_scenario, save_scenario
from seasar.sitl.world import Cmd, World


def _scenario(**sar) -> object:
    sc = load_scenario("drift-piw").with_fleet(1, 0)
    return dataclasses.replace(sc, sar=dataclasses.replace(sc.sar, **sar))


def test_the_bundled_cases_load_and_round_trip(tmp_path) -> None:
    for name in ("drift-piw", "drift-raft", "drift-mixed"):
        sc = load_scenario(name)
        assert sc.sar is not None and sc.sar.survivors >= 3
        assert abs(sc.sar.class_weights.sum() - 1.0) < 1e-12
        assert load_scenario(str(save_scenario(sc, tmp_path / f"{name}.toml"))) == sc


def test_survivors_about_the_datum_with_its_probable_error() -> None:
    """R50 = 1500 m: a circular normal whose 50 % circle has that radius, so half the draws lie inside."""
    case = SARCase(datum_north_m=5000.0, datum_east_m=5000.0, datum_radius_m=1500.0, survivors=1000)
    rng = np.random.default_rng(0)
    pos = np.concatenate([draw_survivors(case, rng).pos_m for _ in range(20)])  # 20000 draws
    r = np.hypot(pos[:, 0] - 5000.0, pos[:, 1] - 5000.0)
    assert abs(np.mean(r <= 1500.0) - 0.5) < 0.01
    assert abs(pos.mean(0) - 5000.0).max() < 30.0


def test_world_survivors_drift_from_the_distress_and_during_the_search() -> None:
    """Calm air, a 0.2 m/s current to the north: an hour before the search 720 m, then 0.2 m/s on."""
    sc = _scenario(distress_age_s=3600.0, wind=FieldConfig(), current=FieldConfig(north_m_s=0.2))
    w = World(sc)
    start = draw_survivors(sc.sar, np.random.default_rng(np.random.SeedSequence(sc.seed).spawn(4)[3])).pos_m
    assert w.targets_m == pytest.approx(start + [720.0, 0.0])
    before = w.targets_m.copy()
    for _ in range(int(100 / sc.time.dt_s)):
        w.step()
    assert w.targets_m == pytest.approx(before + [20.0, 0.0])


def test_the_static_scenario_draws_what_it_drew() -> None:
    """A SAR case takes a stream of its own: the paper scenario's world is untouched by it."""
    sc = load_scenario("paper")
    a, b = World(sc), World(dataclasses.replace(sc, sar=None))
    assert np.array_equal(a.targets_m, b.targets_m) and np.array_equal(a.uav_pos, b.uav_pos)
    assert a.survivors is None


def test_a_frame_over_a_survivor_reports_it_as_ground_truth() -> None:
    sc = _scenario(survivors=1, wind=FieldConfig(), current=FieldConfig())
    sc = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, detect_p=0.99, false_p=0.01))
    w = World(sc)
    w.uav_pos[0] = w.targets_m[0] + 10.0  # over the survivor, at search altitude
    w.uav_alt[0] = sc.uav.search_alt_m
    w.uav_airborne[0] = True
    w.uav_cmd.kind[0] = int(Cmd.HOLD)
    w.uav_cmd.pos_m[0] = w.uav_pos[0]
    w.uav_cmd.alt_m[0] = sc.uav.search_alt_m
    hits = []
    for _ in range(20):
        w.step()
        for f in w.camera_frames(sc.camera.trigger_dist_m, 1.0):
            hits.append(f.hits)
    assert len(hits) >= 3 and sum(1 for h in hits if h == (0,)) >= len(hits) - 1  # d = 0.99
    w.uav_pos[0] = w.targets_m[0] + 2000.0  # far from it: never reported
    w.uav_cmd.pos_m[0] = w.uav_pos[0]
    for _ in range(20):
        w.step()
        assert all(not f.hits for f in w.camera_frames(sc.camera.trigger_dist_m, 1.0))


def test_the_forecast_is_the_same_for_every_agent_of_a_run() -> None:
    sc = load_scenario("drift-mixed")
    a, b = forecast_fields(sc.sar, 10_000.0, 3), forecast_fields(sc.sar, 10_000.0, 3)
    assert a == b and forecast_error(sc.sar, 3) != forecast_error(sc.sar, 4)
    err = forecast_error(sc.sar, 3)
    wind, _ = a
    truth = sc.sar.wind.build(10_000.0)
    speed = np.hypot(*wind.mean_m_s) / np.hypot(*truth.mean_m_s)
    assert speed == pytest.approx(err.wind_scale)  # the error applied as drawn
