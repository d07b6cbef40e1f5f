"""What every planner shares: the distance matrix of Eq. (27), route lengths, the fitness of Eq. (28), the
makespan, open-path 2-opt, input checks and the ``Plan`` result.

Conventions (all planners):

- ``starts_m [K, 2]``: the USVs' current positions, local (north, east) metres; ``points_m [N, 2]``: the
  waypoints, same frame.
- A *route* is a sequence of waypoint indices (0..N-1) in visiting order. USV ``j`` sails an **open path**:
  from ``starts_m[j]`` to its first waypoint, then waypoint to waypoint, and stops at the last one (no
  return leg). An empty route is an idle USV.
- A *plan* is one route per USV; together the routes visit every waypoint exactly once.
- Eq. (28) is read with the path nodes ``n_1..n_{L_j}`` being USV ``j``'s start followed by its waypoints,
  so the approach leg from the start counts (it is why the matrix of Eq. (27) has rows for the USVs), and
  the search time ``t_r`` is spent at each *waypoint*: ``F = sum_j (length_j / v_s + t_r * m_j)`` with
  ``m_j`` the number of waypoints on route ``j`` (docs/assumptions.md, "SFS planner").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

Route = Sequence[int]


class PlanInputError(ValueError):
    """Planner input that cannot be planned (wrong shape, non-finite coordinates, bad option)."""


def check_inputs(starts_m: np.ndarray, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate and convert ``starts_m [K, 2]`` and ``points_m [N, 2]`` to float64 arrays.

    K >= 1 is required; N = 0 is allowed (every route empty). Raises ``PlanInputError`` with one line.
    """
    s = np.asarray(starts_m, dtype=float)
    p = np.asarray(points_m, dtype=float)
    if p.size == 0:
        p = p.reshape(0, 2)
    for name, a in (("starts", s), ("points", p)):
        if a.ndim != 2 or a.shape[1] != 2:
            raise PlanInputError(f"{name} must be a list of [x_m, y_m] pairs, got shape {list(a.shape)}")
        if not np.all(np.isfinite(a)):
            raise PlanInputError(f"{name} contains NaN or infinite coordinates")
    if s.shape[0] == 0:
        raise PlanInputError("starts is empty: at least one USV is needed")
    return s, p


def distance_matrix(starts_m: np.ndarray, points_m: np.ndarray) -> np.ndarray:
    """Eq. (27): Euclidean distances ``D [K + N, N]``; rows are the K USV starts then the N waypoints,
    columns the waypoints (the paper's ``D in R^{(U + N_s) x N_s}``)."""
    nodes = np.concatenate([starts_m, points_m], axis=0)  # [K + N, 2]
    diff = nodes[:, None, :] - points_m[None, :, :]  # [K + N, N, 2]
    return np.sqrt((diff * diff).sum(-1))  # Eq. (27)


def route_lengths_m(routes: Sequence[Route], dist: np.ndarray) -> np.ndarray:
    """Open-path length of each route ``[K]`` in metres, given ``dist = distance_matrix(...)``."""
    k = len(routes)
    out = np.zeros(k)
    for j, r in enumerate(routes):
        if len(r) == 0:
            continue
        r = np.asarray(r, dtype=int)
        out[j] = dist[j, r[0]] + dist[k + r[:-1], r[1:]].sum()
    return out


def route_times_s(routes: Sequence[Route], dist: np.ndarray, speed_m_s: float, dwell_s: float) -> np.ndarray:
    """Time each USV needs for its route ``[K]``: sailing at ``v_s`` plus ``t_r`` per waypoint (one term of
    Eq. (28))."""
    counts = np.array([len(r) for r in routes], dtype=float)
    return route_lengths_m(routes, dist) / speed_m_s + dwell_s * counts


def fitness_eq28(routes: Sequence[Route], dist: np.ndarray, speed_m_s: float, dwell_s: float) -> float:
    """Eq. (28): ``F = sum_j (sum_k D(n_k, n_{k+1}) / v_s + t_r * L_j)`` in seconds (lower is better)."""
    return float(route_times_s(routes, dist, speed_m_s, dwell_s).sum())  # Eq. (28)


def makespan_s(routes: Sequence[Route], dist: np.ndarray, speed_m_s: float, dwell_s: float) -> float:
    """Time until the last waypoint is searched: ``max_j`` of the route times, seconds (0 if all idle)."""
    t = route_times_s(routes, dist, speed_m_s, dwell_s)
    return float(t.max()) if t.size else 0.0


def check_routes(routes: Sequence[Route], n_points: int, n_usvs: int) -> None:
    """Raise ``AssertionError`` unless ``routes`` has one route per USV and visits every waypoint once."""
    assert len(routes) == n_usvs, f"{len(routes)} routes for {n_usvs} USVs"
    flat = [int(i) for r in routes for i in r]
    assert sorted(flat) == list(range(n_points)), "routes must visit every waypoint exactly once"


def two_opt_open(route: Route, start: int, dist_full: np.ndarray) -> list[int]:
    """Best-improvement 2-opt of one open path until no reversal shortens it; never lengthens it.

    ``dist_full [M, M]`` is a symmetric node-to-node matrix over starts and waypoints, ``start`` the start
    node's row and ``route`` node indices into it. Reversing positions ``i..j`` (1-based in the path
    ``q_0 = start, q_1..q_m``) swaps edges ``(q_{i-1}, q_i), (q_j, q_{j+1})`` for ``(q_{i-1}, q_j),
    (q_i, q_{j+1})``; when ``j = m`` the path end is free and only the first edge changes.
    """
    q = np.concatenate([[start], np.asarray(route, dtype=int)])
    m = len(q) - 1
    if m < 2:
        return [int(x) for x in q[1:]]
    i_idx, j_idx = np.triu_indices(m + 1, k=1)
    keep = i_idx >= 1
    i_idx, j_idx = i_idx[keep], j_idx[keep]  # 1 <= i < j <= m
    while True:
        a, b, c = q[i_idx - 1], q[i_idx], q[j_idx]
        last = j_idx == m
        d_next = np.where(last, 0, j_idx + 1)
        nxt = q[np.minimum(d_next, m)]
        gain_far = np.where(last, 0.0, dist_full[b, nxt] - dist_full[c, nxt])
        delta = dist_full[a, c] - dist_full[a, b] + gain_far
        best = int(np.argmin(delta))
        if delta[best] >= -1e-9:
            break
        i, j = i_idx[best], j_idx[best]
        q[i : j + 1] = q[i : j + 1][::-1].copy()
    return [int(x) for x in q[1:]]


def full_matrix(starts_m: np.ndarray, points_m: np.ndarray) -> np.ndarray:
    """Symmetric distances ``[N + K, N + K]`` over nodes ordered waypoints first (0..N-1), then starts
    (N..N+K-1): the node numbering the local searches use."""
    nodes = np.concatenate([points_m, starts_m], axis=0)
    diff = nodes[:, None, :] - nodes[None, :, :]
    return np.sqrt((diff * diff).sum(-1))


@dataclass(frozen=True)
class Plan:
    """A planner's answer.

    ``routes``: one tuple of waypoint indices per USV, in visiting order; ``length_m``: total open-path
    length; ``route_lengths_m``: per USV; ``makespan_s``: time until the last waypoint is searched;
    ``fitness``: Eq. (28) in seconds; ``plan_time_s``: wall-clock planning time (the one non-deterministic
    field); ``info``: method-specific counters (generations, evaluations).
    """

    routes: tuple[tuple[int, ...], ...]
    length_m: float
    route_lengths_m: tuple[float, ...]
    makespan_s: float
    fitness: float
    method: str
    objective: str
    plan_time_s: float = 0.0
    info: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        """The ``seasar plan --json`` object."""
        return {
            "routes": [list(r) for r in self.routes],
            "length_m": self.length_m,
            "route_lengths_m": list(self.route_lengths_m),
            "makespan_s": self.makespan_s,
            "fitness": self.fitness,
            "method": self.method,
            "objective": self.objective,
            "plan_time_s": self.plan_time_s,
        }


def make_plan(
    routes: Sequence[Route],
    dist: np.ndarray,
    speed_m_s: float,
    dwell_s: float,
    method: str,
    objective: str,
    plan_time_s: float = 0.0,
    info: dict | None = None,
) -> Plan:
    """Assemble a ``Plan`` from routes, computing every figure from ``dist = distance_matrix(...)``."""
    routes_t = tuple(tuple(int(i) for i in r) for r in routes)
    lengths = route_lengths_m(routes_t, dist)
    times = lengths / speed_m_s + dwell_s * np.array([len(r) for r in routes_t], dtype=float)
    return Plan(
        routes=routes_t,
        length_m=float(lengths.sum()),
        route_lengths_m=tuple(float(x) for x in lengths),
        makespan_s=float(times.max()) if times.size else 0.0,
        fitness=float(times.sum()),  # Eq. (28)
        method=method,
        objective=objective,
        plan_time_s=plan_time_s,
        info=dict(info or {}),
    )
