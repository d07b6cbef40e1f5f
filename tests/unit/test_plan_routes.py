"""Eq. (27) distances, Eq. (28) fitness by hand, open-path 2-opt, waypoints from a map."""

from __future__ import annotations

import math

import numpy as np
import pytest

from seasar.autonomy.plan.routes import (
    PlanInputError,
    check_inputs,
    distance_matrix,
    fitness_eq28,
    full_matrix,
    make_plan,
    makespan_s,
    route_lengths_m,
    two_opt_open,
)
from seasar.autonomy.plan.waypoints import top_n_threshold, waypoints_from_map

STARTS = np.array([[0.0, 0.0], [10.0, 0.0]])
POINTS = np.array([[3.0, 4.0], [3.0, 8.0]])


def test_distance_matrix_eq27_shape_and_values():
    d = distance_matrix(STARTS, POINTS)
    assert d.shape == (2 + 2, 2)  # (U + N_s) x N_s
    assert d[0, 0] == pytest.approx(5.0)  # start 0 -> waypoint 0
    assert d[1, 1] == pytest.approx(math.sqrt(49 + 64))  # start 1 -> waypoint 1
    assert d[2, 1] == pytest.approx(4.0)  # waypoint 0 -> waypoint 1
    assert d[3, 1] == 0.0


def test_fitness_eq28_by_hand_one_usv_takes_all():
    d = distance_matrix(STARTS, POINTS)
    routes = [[0, 1], []]
    # path (0,0) -> (3,4) -> (3,8): 5 + 4 = 9 m; v_s = 5 m/s; t_r = 10 s per waypoint, L = 2
    assert fitness_eq28(routes, d, speed_m_s=5.0, dwell_s=10.0) == pytest.approx(9 / 5 + 10 * 2)
    assert makespan_s(routes, d, 5.0, 10.0) == pytest.approx(9 / 5 + 20)


def test_fitness_eq28_by_hand_two_usvs():
    d = distance_matrix(STARTS, POINTS)
    routes = [[0], [1]]
    l1 = math.sqrt(49 + 64)
    assert list(route_lengths_m(routes, d)) == pytest.approx([5.0, l1])
    assert fitness_eq28(routes, d, 5.0, 10.0) == pytest.approx((5 / 5 + 10) + (l1 / 5 + 10))
    assert makespan_s(routes, d, 5.0, 10.0) == pytest.approx(l1 / 5 + 10)
    plan = make_plan(routes, d, 5.0, 10.0, "x", "sum")
    assert plan.length_m == pytest.approx(5 + l1)
    assert plan.fitness == pytest.approx(fitness_eq28(routes, d, 5.0, 10.0))


def test_two_opt_untangles_a_line():
    starts = np.array([[0.0, 0.0]])
    points = np.array([[3.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    full = full_matrix(starts, points)
    out = two_opt_open([0, 1, 2], 3, full)
    d = distance_matrix(starts, points)
    assert route_lengths_m([out], d)[0] == pytest.approx(3.0)
    assert out == [1, 2, 0]


def test_two_opt_never_lengthens_and_keeps_the_waypoints():
    rng = np.random.default_rng(7)
    for _ in range(40):
        n = int(rng.integers(1, 25))
        starts = rng.uniform(0, 1000, (1, 2))
        points = rng.uniform(0, 1000, (n, 2))
        full, d = full_matrix(starts, points), distance_matrix(starts, points)
        route = list(rng.permutation(n))
        out = two_opt_open(route, n, full)
        assert sorted(out) == sorted(route)
        assert route_lengths_m([out], d)[0] <= route_lengths_m([route], d)[0] + 1e-9


@pytest.mark.parametrize(
    "starts, points",
    [
        ([[0, 0]], [[1, float("nan")]]),
        ([[0, 0]], [[1, 2, 3]]),
        ([], [[1, 2]]),
        ([[0, 0, 0]], [[1, 2]]),
    ],
)
def test_bad_inputs_raise(starts, points):
    with pytest.raises(PlanInputError):
        check_inputs(np.asarray(starts, dtype=float), np.asarray(points, dtype=float))


def test_waypoints_above_epsilon_are_cell_centres():
    prob = np.full((3, 4), 0.1)
    prob[0, 1] = 0.9
    prob[2, 3] = 0.6
    pts = waypoints_from_map(prob, 0.5, cell_m=100.0)
    assert pts.tolist() == [[50.0, 150.0], [250.0, 350.0]]  # (north, east) of (row 0, col 1), (row 2, col 3)
    assert len(waypoints_from_map(prob, top_n_threshold(prob, 1), 100.0)) == 1
    with pytest.raises(PlanInputError):
        waypoints_from_map(np.array([[np.nan]]), 0.5, 100.0)
    with pytest.raises(PlanInputError):
        waypoints_from_map(np.zeros(3), 0.5, 100.0)
