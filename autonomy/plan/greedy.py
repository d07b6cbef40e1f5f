"""Greedy baseline: at each step, the cheapest extension of any USV's path (the paper's Fig. 4-5 "greedy").

From the USVs' starts, repeatedly append to some USV the unvisited waypoint that is cheapest to add, until
every waypoint is taken. "Cheapest" is the leg length for ``objective="sum"`` and, for ``objective="max"``,
the time at which that USV would finish the new waypoint (so the least busy USV tends to be extended).
One ``[K, N]`` numpy step per waypoint, deterministic (ties go to the lowest USV, then waypoint, index).
"""

from __future__ import annotations

import numpy as np

from seasar.autonomy.plan.routes import full_matrix


def greedy_routes(
    starts_m: np.ndarray,
    points_m: np.ndarray,
    objective: str = "sum",
    speed_m_s: float = 5.0,
    dwell_s: float = 0.0,
) -> tuple[list[list[int]], dict]:
    """(routes by USV, info: nothing) for validated ``starts_m [K, 2]``, ``points_m [N, 2]``."""
    k, n = len(starts_m), len(points_m)
    dist = full_matrix(starts_m, points_m)  # nodes: waypoints 0..N-1, starts N..N+K-1
    end = n + np.arange(k)  # each USV's current path end
    busy_s = np.zeros(k)  # time each USV has committed so far
    free = np.ones(n, dtype=bool)
    routes: list[list[int]] = [[] for _ in range(k)]
    for _ in range(n):
        leg = np.where(free[None, :], dist[end][:, :n], np.inf)  # [K, N]
        key = leg if objective == "sum" else busy_s[:, None] + leg / speed_m_s + dwell_s
        j, i = np.unravel_index(int(np.argmin(key)), key.shape)
        routes[j].append(int(i))
        busy_s[j] += leg[j, i] / speed_m_s + dwell_s
        end[j] = i
        free[i] = False
    return routes, {}
