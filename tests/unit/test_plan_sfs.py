"""SFS: feasibility, determinism, optimality on tiny cases (brute force), local search monotonicity."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from seasar.autonomy.plan import PLANNERS, SFSConfig, plan_routes
from seasar.autonomy.plan import localsearch as ls
from seasar.autonomy.plan.instances import clustered_instance
from seasar.autonomy.plan.routes import check_routes, distance_matrix, full_matrix, route_times_s
from seasar.autonomy.plan.sfs import double_bridge, ordered_crossover, split_max, split_sum

FAST = SFSConfig(population=6, patience=5)
TINY = SFSConfig(population=10, patience=12)


def _brute_force(starts, points, objective, speed_m_s=5.0, dwell_s=0.0):
    """Best (total length or makespan) over every assignment and order of a tiny instance."""
    k, n = len(starts), len(points)
    d = distance_matrix(starts, points)
    best = np.inf
    for perm in itertools.permutations(range(n)):
        for owners in itertools.product(range(k), repeat=n):
            routes = [[perm[t] for t in range(n) if owners[t] == j] for j in range(k)]
            t = route_times_s(routes, d, speed_m_s, dwell_s)
            val = t.sum() if objective == "sum" else t.max()
            best = min(best, val)
    return best


@pytest.mark.parametrize("objective", ["sum", "max"])
def test_sfs_finds_the_optimum_of_tiny_instances(objective):
    rng = np.random.default_rng(11)
    for _ in range(3):
        starts, points = rng.uniform(0, 1000, (2, 2)), rng.uniform(0, 1000, (5, 2))
        plan = plan_routes(starts, points, "sfs", objective, seed=0, dwell_s=20.0, sfs_config=TINY)
        got = plan.fitness if objective == "sum" else plan.makespan_s
        assert got == pytest.approx(_brute_force(starts, points, objective, dwell_s=20.0), rel=1e-9)


@pytest.mark.parametrize("method", sorted(PLANNERS))
@pytest.mark.parametrize("objective", ["sum", "max"])
@pytest.mark.parametrize("n, k", [(0, 2), (1, 3), (2, 5), (7, 2), (30, 3), (40, 4)])
def test_every_waypoint_visited_exactly_once(method, objective, n, k):
    rng = np.random.default_rng(n * 10 + k)
    starts, points = rng.uniform(0, 5000, (k, 2)), rng.uniform(0, 5000, (n, 2))
    plan = plan_routes(starts, points, method, objective, seed=1, sfs_config=FAST)
    check_routes(plan.routes, n, k)
    # the reported lengths are the open paths the routes fly: start, then each waypoint in order
    legs = [
        sum(np.hypot(*(b - a)) for a, b in zip([starts[u], *points[list(r)]], points[list(r)], strict=False))
        for u, r in enumerate(plan.routes)
    ]
    assert plan.route_lengths_m == pytest.approx(legs, rel=1e-9, abs=1e-6)
    assert plan.length_m == pytest.approx(sum(legs), rel=1e-9, abs=1e-6)


def test_same_seed_same_routes():
    inst = clustered_instance(40, 3, seed=2)
    a = plan_routes(inst.starts_m, inst.points_m, "sfs", seed=4, sfs_config=FAST)
    b = plan_routes(inst.starts_m, inst.points_m, "sfs", seed=4, sfs_config=FAST)
    assert a.routes == b.routes and a.length_m == b.length_m
    c = plan_routes(inst.starts_m, inst.points_m, "sfs", "max", seed=4, sfs_config=FAST)
    d = plan_routes(inst.starts_m, inst.points_m, "sfs", "max", seed=4, sfs_config=FAST)
    assert c.routes == d.routes
    other = plan_routes(inst.starts_m, inst.points_m, "sfs", seed=5, sfs_config=FAST)
    assert other.routes != a.routes  # the seed drives the search


def test_sfs_beats_the_baselines_on_a_clustered_instance():
    inst = clustered_instance(40, 3, seed=0)
    sfs = plan_routes(inst.starts_m, inst.points_m, "sfs", seed=0, sfs_config=FAST)
    for other in ("greedy", "kmeans"):
        assert sfs.length_m < plan_routes(inst.starts_m, inst.points_m, other, seed=0).length_m
    sfs_max = plan_routes(inst.starts_m, inst.points_m, "sfs", "max", seed=0, sfs_config=FAST)
    assert sfs_max.makespan_s < sfs.makespan_s
    assert sfs_max.makespan_s < plan_routes(inst.starts_m, inst.points_m, "greedy", "max").makespan_s


def test_plain_ga_without_local_search_still_plans():
    inst = clustered_instance(30, 2, seed=1)
    cfg = SFSConfig(population=10, patience=5, local_search=False, init="random")
    plan = plan_routes(inst.starts_m, inst.points_m, "sfs", seed=0, sfs_config=cfg)
    check_routes(plan.routes, 30, 2)


def test_local_searches_never_worsen_and_keep_every_node():
    rng = np.random.default_rng(5)
    for _ in range(15):
        n, k = int(rng.integers(2, 40)), int(rng.integers(1, 5))
        starts, points = rng.uniform(0, 1000, (k, 2)), rng.uniform(0, 1000, (n, 2))
        full = full_matrix(starts, points)
        arcs = ls.arc_costs(full, n)
        seq = rng.permutation(n + k)
        out = ls.improve_sum(seq, arcs, n, ls.nearest_neighbours(full, 6))
        assert sorted(out.tolist()) == list(range(n + k))
        assert ls.cycle_length(out, arcs) <= ls.cycle_length(seq, arcs) + 1e-9
        d = distance_matrix(starts, points)
        before = route_times_s(ls.routes_from_cycle(seq, n, k), d, 5.0, 10.0).max()
        out = ls.improve_max(seq, arcs, n, k, 5.0, 10.0)
        assert route_times_s(ls.routes_from_cycle(out, n, k), d, 5.0, 10.0).max() <= before + 1e-9


def test_split_sum_is_exact_for_its_tour():
    rng = np.random.default_rng(9)
    n, k = 7, 2
    starts, points = rng.uniform(0, 1000, (k, 2)), rng.uniform(0, 1000, (n, 2))
    full = full_matrix(starts, points)
    tour = rng.permutation(n)
    got = ls.cycle_length(split_sum(tour, full, n, k), ls.arc_costs(full, n))
    d = distance_matrix(starts, points)
    best = np.inf
    for r in range(n):  # every rotation, cut point and pair of owners of the cyclic tour
        t = np.roll(tour, -r)
        for c in range(n + 1):
            for a, b in itertools.permutations(range(k), 2):
                routes = [[], []]
                routes[a], routes[b] = list(t[:c]), list(t[c:])
                best = min(best, route_times_s(routes, d, 1.0, 0.0).sum())
    assert got == pytest.approx(best)
    seq = split_max(tour, full, n, k, 5.0, 0.0)
    assert sorted(seq.tolist()) == list(range(n + k))
    # Exact min-max: USV 0 takes tour[:c], USV 1 the rest, at the best cut c (by brute force).
    got_max = route_times_s(ls.routes_from_cycle(seq, n, k), d, 5.0, 0.0).max()
    best_max = min(route_times_s([list(tour[:c]), list(tour[c:])], d, 5.0, 0.0).max() for c in range(n + 1))
    assert got_max == pytest.approx(best_max)


def test_genetic_operators_give_permutations():
    rng = np.random.default_rng(0)
    for _ in range(50):
        n = int(rng.integers(2, 30))
        p1, p2 = rng.permutation(n), rng.permutation(n)
        assert sorted(ordered_crossover(p1, p2, rng).tolist()) == list(range(n))
        assert sorted(double_bridge(p1, rng).tolist()) == list(range(n))
