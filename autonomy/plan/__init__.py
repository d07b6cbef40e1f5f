"""USV path planning for the second-phase search: SFS (the paper's Algorithm 2) and two baselines.

The one call a USV agent (or any caller) needs::

    from seasar.autonomy.plan import plan_routes
    plan = plan_routes(starts_m, points_m, method="sfs", objective="sum", seed=0)
    plan.routes        # tuple per USV of waypoint indices, in visiting order
    plan.length_m, plan.makespan_s, plan.fitness   # total length, time to the last waypoint, Eq. (28)

- ``starts_m [K, 2]``: the USVs' current positions; ``points_m [N, 2]``: waypoints, local (north, east)
  metres. ``waypoints.waypoints_from_map(prob, epsilon, cell_m)`` turns a fused probability map into them.
- ``method``: a name in ``PLANNERS``: ``"sfs"`` (memetic GA, ``sfs.py``), ``"greedy"`` (cheapest extension,
  ``greedy.py``), ``"kmeans"`` (cluster per USV, ``kmeans.py``), ``"follow"`` (towards the drift stations
  ``stations_m``, ``follow.py``).
- ``objective``: ``"sum"`` minimises Eq. (28), i.e. the fleet's total sailing (total length / v_s plus the
  constant ``t_r N``): the least fuel and sea time, but it may leave some USVs idle and others with long
  paths. ``"max"`` minimises the makespan, the time until the last waypoint is searched (min-max over USVs):
  the choice when the first visit to every likely cell should come soon, as for survivors in the water.
- Deterministic for a seed (``sfs_config=SFSConfig(time_limit_s=...)`` trades that for a wall-clock cap).

An agent replans by calling ``plan_routes`` again with its fleet's current positions and the waypoints of the
newly fused map; the call is pure (no I/O, no global state).
"""

from __future__ import annotations

import time

import numpy as np

from seasar.autonomy.plan.routes import Plan, PlanInputError, check_inputs, distance_matrix, make_plan
from seasar.autonomy.plan.sfs import SFSConfig
from seasar.autonomy.registry import Entry, Registry

OBJECTIVES = ("sum", "max")
DEFAULT_SPEED_M_S = 5.0  # v_s, the USV cruise speed of sitl.models.params.USVParams
DEFAULT_DWELL_S = 0.0  # t_r, search time per waypoint (docs/assumptions.md, "SFS planner")

_HERE = "seasar.autonomy.plan"


def _not_routes(built: object, starts_m: np.ndarray, points_m: np.ndarray) -> str | None:
    """Why a planner's ``built`` for ``starts_m [K, 2]``, ``points_m [N, 2]`` is not ``(routes, info)``: K
    routes of waypoint indices that visit each of the N once, and a dict; None if it is."""
    try:
        routes, info = built  # type: ignore[misc]
        visits = sorted(int(i) for route in routes for i in route)
    except (TypeError, ValueError):
        return "not a pair (routes, info), routes a list per USV of waypoint indices"
    if len(routes) != len(starts_m):
        return f"{len(routes)} routes for {len(starts_m)} USVs"
    if visits != list(range(len(points_m))):
        return f"its routes do not visit each of the {len(points_m)} waypoints once"
    return None if isinstance(info, dict) else "its info is not a dict"


def _probe() -> tuple[tuple, dict]:
    """A planner's trial inputs: two USVs, three waypoints."""
    starts, points = np.array([[0.0, 0.0], [0.0, 100.0]]), np.array([[50.0, 0.0], [80.0, 0.0], [60.0, 90.0]])
    options = {"objective": "sum", "seed": 0, "speed_m_s": DEFAULT_SPEED_M_S, "dwell_s": DEFAULT_DWELL_S}
    return (starts, points), {**options, "sfs_config": None}


PLANNERS = Registry(
    "planner",
    options=("objective", "seed", "speed_m_s", "dwell_s", "sfs_config", "stations_m"),
    default="greedy",  # what --planner flies when not given
    sar_default="follow",  # ... on a SAR case: the best measured there (docs/results/endurance.md)
    group="seasar.planner",  # plugins' entry points (docs/plugins.md)
    check=_not_routes,
    probe=_probe,
    entries=(
        Entry(
            "greedy", f"{_HERE}.greedy:greedy_routes", "the cheapest extension of any USV's path, repeated"
        ),
        Entry("kmeans", f"{_HERE}.kmeans:kmeans_routes", "one K-means cluster per USV, each toured by 2-opt"),
        Entry("sfs", f"{_HERE}.sfs:sfs_routes", "SFS, the memetic GA of Algorithm 2 (GA + 2-opt)"),
        Entry("follow", f"{_HERE}.follow:follow_routes", "to drift stations via the likely cells"),
    ),
)
"""The USV planners by name. A planner is a function ``(starts_m [K, 2], points_m [N, 2], **options) ->
(routes by USV, info dict)`` over validated inputs, taking the options it needs. Installed plugins (entry
points of the group ``seasar.planner``) follow the built-ins; what a plugin returns is checked (every waypoint
once, a route per USV)."""


def plan_routes(
    starts_m: np.ndarray,
    points_m: np.ndarray,
    method: str = "sfs",
    objective: str = "sum",
    seed: int = 0,
    speed_m_s: float = DEFAULT_SPEED_M_S,
    dwell_s: float = DEFAULT_DWELL_S,
    sfs_config: SFSConfig | None = None,
    stations_m: np.ndarray | None = None,
) -> Plan:
    """Plan open paths from ``starts_m [K, 2]`` covering every waypoint of ``points_m [N, 2]`` once.

    Raises ``PlanInputError`` (one line) for bad shapes, non-finite values or unknown names. The K-means
    baseline ignores ``objective`` (its partition is fixed by the clustering). ``stations_m [S, 2]``: where the
    USVs should end up (``follow`` only: :func:`seasar.autonomy.plan.follow.drift_stations`).
    """
    if method not in PLANNERS:
        raise PlanInputError(f"unknown method {method!r}; choose from {', '.join(PLANNERS)}")
    if objective not in OBJECTIVES:
        raise PlanInputError(f"unknown objective {objective!r}; choose from {', '.join(OBJECTIVES)}")
    if not (speed_m_s > 0 and dwell_s >= 0):
        raise PlanInputError("speed must be > 0 and dwell time >= 0")
    starts, points = check_inputs(starts_m, points_m)
    t0 = time.perf_counter()
    routes, info = PLANNERS.build(method, starts, points, objective=objective, seed=seed, speed_m_s=speed_m_s,
                                  dwell_s=dwell_s, sfs_config=sfs_config, stations_m=stations_m)  # fmt: skip
    elapsed = time.perf_counter() - t0
    return make_plan(
        routes, distance_matrix(starts, points), speed_m_s, dwell_s, method, objective, elapsed, info
    )


__all__ = ["OBJECTIVES", "PLANNERS", "Plan", "PlanInputError", "SFSConfig", "plan_routes"]
