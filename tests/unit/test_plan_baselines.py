"""Greedy and K-means baselines on small hand-made cases."""

from __future__ import annotations

import numpy as np
import pytest

from seasar.autonomy.plan import plan_routes


def test_greedy_takes_the_cheapest_extension_each_step():
    starts = [[0.0, 0.0], [100.0, 0.0]]
    points = [[1.0, 0.0], [2.0, 0.0], [99.0, 0.0], [98.0, 0.0]]
    plan = plan_routes(starts, points, "greedy")
    # ties go to the lower USV index: USV 0 takes 0 then 1; then USV 1's 1 m leg to 2 beats USV 0's 96 m
    assert plan.routes == ((0, 1), (2, 3))
    assert plan.length_m == 4.0


def test_greedy_makespan_variant_shares_the_work():
    starts = [[0.0, 0.0], [4.0, 0.0]]
    points = [[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]
    total = plan_routes(starts, points, "greedy", "sum", speed_m_s=1.0)
    quick = plan_routes(starts, points, "greedy", "max", speed_m_s=1.0)
    assert total.routes == ((0, 1, 2), ())
    assert quick.routes == ((0, 1), (2,))
    assert quick.makespan_s == 2.0 < total.makespan_s == 3.0


def test_kmeans_one_cluster_per_usv_matched_to_the_nearest_start():
    starts = [[1000.0, 1000.0], [0.0, 0.0]]
    points = [[30.0, 0.0], [10.0, 0.0], [20.0, 0.0], [1000.0, 1020.0], [1000.0, 1010.0]]
    plan = plan_routes(starts, points, "kmeans", seed=0)
    assert plan.routes == ((4, 3), (1, 2, 0))
    assert plan.length_m == 10.0 + 10.0 + 10.0 + 10.0 + 10.0


def test_kmeans_with_more_usvs_than_waypoints_leaves_some_idle():
    plan = plan_routes([[0, 0], [50, 50], [100, 100]], [[1.0, 1.0], [99.0, 99.0]], "kmeans")
    assert plan.routes == ((0,), (), (1,))  # each point to its nearest USV, the middle one idle


def test_kmeans_is_seeded(monkeypatch: pytest.MonkeyPatch):
    """The seed reaches the clustering (on most instances K-means converges to one partition whatever
    its seed, so equal routes alone would not show it)."""
    import sklearn.cluster

    seen = []
    real = sklearn.cluster.KMeans

    def spy(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        seen.append(kwargs.get("random_state"))
        return real(*args, **kwargs)

    monkeypatch.setattr(sklearn.cluster, "KMeans", spy)
    rng = np.random.default_rng(3)
    starts, points = rng.uniform(0, 1000, (3, 2)), rng.uniform(0, 1000, (40, 2))
    a = plan_routes(starts, points, "kmeans", seed=5)
    b = plan_routes(starts, points, "kmeans", seed=5)
    assert a.routes == b.routes and seen == [5, 5]
