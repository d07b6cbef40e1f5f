"""K-means baseline: one cluster per USV, clusters matched to USVs, a nearest-neighbour + 2-opt path each.

The waypoints are clustered by scikit-learn's ``KMeans`` into ``min(K, N)`` clusters (seeded, k-means++,
10 restarts); clusters are given to USVs by ``scipy.optimize.linear_sum_assignment`` on the distance from
each USV's start to each cluster's centroid; each USV then visits its cluster by nearest neighbour from its
start, improved by open-path 2-opt. The partition is fixed before any path is drawn, which is the
limitation the paper points at (Section 5.2, Fig. 5b).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from seasar.autonomy.plan.routes import full_matrix, two_opt_open


def nearest_neighbour_path(members: np.ndarray, start: int, dist_full: np.ndarray) -> list[int]:
    """Open path over node indices ``members`` from node ``start``, always to the nearest unvisited one."""
    left = list(int(x) for x in members)
    out: list[int] = []
    cur = start
    while left:
        d = dist_full[cur, left]
        nxt = left.pop(int(np.argmin(d)))
        out.append(nxt)
        cur = nxt
    return out


def kmeans_routes(starts_m: np.ndarray, points_m: np.ndarray, seed: int = 0) -> tuple[list[list[int]], dict]:
    """(routes by USV, info: nothing) for validated ``starts_m [K, 2]``, ``points_m [N, 2]`` (USVs beyond N
    stay idle; the objective is not used: the clustering fixes the partition)."""
    from sklearn.cluster import KMeans

    k, n = len(starts_m), len(points_m)
    routes: list[list[int]] = [[] for _ in range(k)]
    if n == 0:
        return routes, {}
    c = min(k, n)
    km = KMeans(n_clusters=c, n_init=10, random_state=seed).fit(points_m)
    labels = km.labels_
    centres = km.cluster_centers_  # [C, 2]
    cost = np.linalg.norm(starts_m[:, None, :] - centres[None, :, :], axis=-1)  # [K, C]
    usv_of, cluster_of = linear_sum_assignment(cost)
    dist = full_matrix(starts_m, points_m)
    for j, cl in zip(usv_of, cluster_of, strict=True):
        members = np.flatnonzero(labels == cl)
        path = nearest_neighbour_path(members, n + int(j), dist)
        routes[int(j)] = two_opt_open(path, n + int(j), dist)
    return routes, {}
