"""Chargers that follow the drift (issue 33): the ``follow`` scheduler's predicted requests and commitments,
and the ``follow`` planner's drift stations and routes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from seasar.autonomy.charging import SCHEDULERS, make_scheduler
from seasar.autonomy.charging.base import FleetConstants, UAVStatus, USVStatus
from seasar.autonomy.charging.follow import predicted_request
from seasar.autonomy.plan import PLANNERS, plan_routes
from seasar.autonomy.plan.follow import drift_stations, follow_routes, mass_cells

# Round numbers, so the prediction can be worked by hand: 360 W cruise, 400 W hover, 36 s landing (4 Wh),
# E_th 20 Wh, margin 12 Wh, 10 m/s UAV, 5 m/s USV.
K = FleetConstants(
    e_max_wh=100.0, e_th_wh=20.0, p_cruise_w=360.0, p_hover_w=400.0, p_recv_w=180.0,
    uav_speed_m_s=10.0, usv_speed_m_s=5.0, land_s=36.0, climb_s=36.0,
)  # fmt: skip


def test_the_predicted_request_of_a_uav_matches_one_worked_by_hand() -> None:
    # 1800 m from the nearest charger: 180 s of cruise = 18 Wh, so it asks at 20 + 18 + 4 + 12 = 54 Wh;
    # from 90 Wh that is 36 Wh at 360 W = 360 s away. Its heading persists with tau = 300 s: it moves
    # 10 m/s x 300 s x (1 - exp(-1.2)) = 2096.4 m north of (1000, 2000).
    t, (n, e) = predicted_request((1000.0, 2000.0), (10.0, 0.0), 90.0, K, 1800.0, heading_tau_s=300.0)
    assert t == pytest.approx(360.0)
    assert (n, e) == pytest.approx((1000.0 + 3000.0 * (1.0 - math.exp(-1.2)), 2000.0))
    assert n == pytest.approx(3096.4, abs=0.1)
    # straight on without turns (tau = 0): 3600 m; clipped to a 3 km area
    assert predicted_request((1000.0, 2000.0), (10.0, 0.0), 90.0, K, 1800.0, 0.0)[1] == pytest.approx(
        (4600.0, 2000.0)
    )
    assert predicted_request((1000.0, 2000.0), (10.0, 0.0), 90.0, K, 1800.0, 0.0, 3000.0)[1] == (
        3000.0,
        2000.0,
    )
    # already below the threshold: asks now, where it is
    assert predicted_request((1.0, 2.0), (10.0, 5.0), 50.0, K, 1800.0) == (0.0, (1.0, 2.0))


def test_the_scheduler_commits_a_usv_towards_a_uav_before_its_request() -> None:
    assert "follow" in SCHEDULERS
    usvs = [USVStatus(101, (0.0, 0.0)), USVStatus(102, (6000.0, 6000.0))]
    # UAV 1 at 60 Wh, 1000 m from USV 101: it asks at 20 + 10 + 4 + 12 = 46 Wh, 140 s from now, flying east
    uavs = [
        UAVStatus(1, (0.0, 1000.0), 60.0, vel_m_s=(0.0, 10.0)),
        UAVStatus(2, (6000.0, 6000.0), 40.0, on_deck=True),
    ]
    plan = make_scheduler("follow", K).plan([], usvs, 0.0, uavs)
    assert plan.assignments == () and plan.unassigned == ()  # nobody asked yet
    cmd = {c.usv_id: c for c in plan.commands}
    t, point = predicted_request((0.0, 1000.0), (0.0, 10.0), 60.0, K, 1000.0)
    assert t == pytest.approx(140.0)
    # the near USV steams for the predicted request point, fast enough to be there in time (at cruise)
    assert cmd[101].target_m == pytest.approx(point) and cmd[101].speed_m_s == pytest.approx(5.0)
    # the other, with a UAV on deck and no station given, stays on its route
    assert cmd[102].speed_m_s == 0.0
    # today's ``assign`` holds both until a request comes
    base = make_scheduler("assign", K).plan([], usvs, 0.0, uavs)
    assert all(c.speed_m_s == 0.0 for c in base.commands)


def test_the_scheduler_commits_the_usv_whose_deck_will_be_free_in_time() -> None:
    # USV 101 is nearer but its deck is busy for another 2000 s; USV 102 is free: 102 goes
    usvs = [USVStatus(101, (0.0, 500.0), 2000.0, True), USVStatus(102, (0.0, 4000.0))]
    uavs = [UAVStatus(1, (0.0, 1000.0), 60.0, vel_m_s=(0.0, 0.0))]
    s = make_scheduler("follow", K)
    plan = s.plan([], usvs, 0.0, uavs)
    assert s.committed == {102: 1}
    cmd = {c.usv_id: c for c in plan.commands}
    assert cmd[102].target_m == pytest.approx((0.0, 1000.0)) and cmd[102].speed_m_s > 1.0


def test_a_charging_usv_carries_its_uav_towards_its_station() -> None:
    s = make_scheduler("follow", K)
    s.set_stations(np.array([[5000.0, 5000.0], [9000.0, 0.0]]))
    usvs = [USVStatus(101, (4000.0, 5000.0), 600.0, True), USVStatus(102, (9000.0, 100.0))]
    cmd = {c.usv_id: c for c in s.plan([], usvs, 0.0, []).commands}
    # 1000 m to go over the 600 s the charge lasts: 1.67 m/s, arriving as the UAV can take off
    assert cmd[101].target_m == (5000.0, 5000.0) and cmd[101].speed_m_s == pytest.approx(1000.0 / 600.0)
    assert cmd[102].speed_m_s == 0.0  # free deck, nobody to serve: its search route


def _two_lobes() -> np.ndarray:
    poc = np.zeros((100, 100))
    poc[20:30, 30:40] = 1.0  # south-west lobe, 100 cells
    poc[70:75, 70:75] = 4.0  # north-east lobe, 25 cells, as much mass
    return poc


def test_the_planners_stations_lie_within_the_poc_mass() -> None:
    poc = _two_lobes()
    # a predicted request point in the empty sea between the lobes pulls the stations, but not out of the mass
    st = drift_stations(poc, 100.0, 3, np.array([[5000.0, 5000.0]]), request_share=0.5)
    assert st.shape == (3, 2)
    rows, cols = (st // 100.0).astype(int).T
    assert (poc[rows, cols] > 0).all(), st
    # each lobe holds a station (half the mass each)
    assert any(2000 <= n <= 3000 and 3000 <= e <= 4000 for n, e in st), st
    assert any(7000 <= n <= 7500 and 7000 <= e <= 7500 for n, e in st), st
    assert len(mass_cells(poc, 0.5)) == 25 and len(mass_cells(poc, 1.0)) == 125


def test_the_follow_planner_routes_each_usv_to_its_station_through_the_cells_near_it() -> None:
    assert "follow" in PLANNERS
    starts = np.array([[0.0, 0.0], [9000.0, 9000.0]])
    stations = np.array([[8000.0, 8000.0], [1000.0, 1000.0]])
    near_sw = [[1200.0, 900.0], [800.0, 1300.0]]  # by station (1000, 1000)
    near_ne = [[7800.0, 8100.0], [8300.0, 7700.0]]
    points = np.array(near_sw + near_ne + [[5000.0, 5000.0]])
    routes, info = follow_routes(starts, points, stations_m=stations)
    assert sorted(i for r in routes for i in r) == list(range(5))
    # the USVs are matched to the stations nearest them, the cells to the USV of the nearest station
    assert info["stations_m"] == [[1000.0, 1000.0], [8000.0, 8000.0]]
    assert set(routes[0][:2]) == {0, 1} and set(routes[1][:2]) == {2, 3}
    # through plan_routes: the same; and without stations it is the greedy planner
    assert plan_routes(starts, points, method="follow", stations_m=stations).routes == tuple(
        map(tuple, routes)
    )
    greedy = plan_routes(starts, points, method="greedy", objective="max")
    assert plan_routes(starts, points, method="follow", objective="max").routes == greedy.routes
