"""Benchmark of the USV path planners against OR-Tools, the independent strong solver.

Run by hand, not by the test suite::

    .venv/bin/python bench/planning.py [--sizes 20 50 100 200] [--usvs 2 3 4 5] [--seeds 3]
        [--objective sum|max] [--ortools-s SECONDS] [--no-ortools]

For every (N waypoints, K USVs, seed) it builds the clustered instance of ``autonomy.plan.instances``, plans
with SFS, greedy and K-means, and solves the same multi-depot open-path problem with OR-Tools routing
(guided local search under a time limit; ``pip install -e .[bench]``). It prints, per N (means over K and
seeds), each method's mean total length (``sum``) or makespan (``max``), its mean gap to OR-Tools, the worst
gap, the wall-clock and CPU (process) planning times, mean and worst, and on how many instances SFS beat
greedy and K-means. The planners are single-threaded; on a loaded machine the CPU time is the better
estimate of the wall time on a quiet core. The load average is printed before and after.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from seasar.autonomy.plan import plan_routes  # noqa: E402
from seasar.autonomy.plan.instances import clustered_instance  # noqa: E402
from seasar.autonomy.plan.routes import distance_matrix, makespan_s, route_lengths_m  # noqa: E402

SCALE = 100.0  # OR-Tools works in integers: centimetres


def ortools_routes(
    starts_m: np.ndarray,
    points_m: np.ndarray,
    objective: str,
    time_limit_s: float,
    speed_m_s: float = 5.0,
    dwell_s: float = 0.0,
) -> list[list[int]]:
    """OR-Tools routing: K vehicles from their own starts, free ends (a zero-cost dummy end node), every
    waypoint once; ``sum`` minimises total arc cost, ``max`` the largest route time (global span)."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    k, n = len(starts_m), len(points_m)
    nodes = np.concatenate([points_m, starts_m], axis=0)
    d = np.linalg.norm(nodes[:, None] - nodes[None], axis=-1)
    end = n + k  # shared dummy end node
    cost = np.zeros((n + k + 1, n + k + 1), dtype=np.int64)
    cost[: n + k, : n + k] = np.rint(d * SCALE).astype(np.int64)
    cost[:, n:] = 0  # arriving at a start or the end costs nothing (starts are never re-entered)
    if objective == "max":  # route time in centiseconds: sailing plus dwell at each waypoint
        cost = np.rint(cost / speed_m_s).astype(np.int64)
        cost[:n, :] += int(round(dwell_s * SCALE))
        cost[:, n:] = np.where(np.arange(n + k + 1)[:, None] < n, int(round(dwell_s * SCALE)), 0)
    manager = pywrapcp.RoutingIndexManager(n + k + 1, k, [n + j for j in range(k)], [end] * k)
    routing = pywrapcp.RoutingModel(manager)
    table = cost.tolist()

    def arc(i: int, j: int) -> int:
        return table[manager.IndexToNode(i)][manager.IndexToNode(j)]

    cb = routing.RegisterTransitCallback(arc)
    routing.SetArcCostEvaluatorOfAllVehicles(cb)
    if objective == "max":
        routing.AddDimension(cb, 0, 10**12, True, "time")
        routing.GetDimensionOrDie("time").SetGlobalSpanCostCoefficient(1000)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(int(time_limit_s * 1000))
    sol = routing.SolveWithParameters(params)
    if sol is None:
        raise RuntimeError("OR-Tools found no solution")
    routes = []
    for v in range(k):
        idx = routing.Start(v)
        r = []
        while not routing.IsEnd(idx):
            node = manager.IndexToNode(idx)
            if node < n:
                r.append(node)
            idx = sol.Value(routing.NextVar(idx))
        routes.append(r)
    return routes


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[20, 50, 100, 200])
    ap.add_argument("--usvs", type=int, nargs="+", default=[2, 3, 4, 5])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--objective", choices=["sum", "max"], default="sum")
    ap.add_argument(
        "--ortools-s", type=float, default=None, help="OR-Tools time limit (default N/4 s, >= 10)"
    )
    ap.add_argument("--no-ortools", action="store_true", help="time the planners only (gaps print as nan)")
    args = ap.parse_args(argv)
    methods = ["sfs", "greedy", "kmeans"]
    print(f"# objective={args.objective} usvs={args.usvs} seeds={args.seeds}; load: {os.getloadavg()}")
    header = f"{'N':>4} " + " ".join(
        f"{m + ' mean':>12} {m + ' gap%':>9} {m + ' max%':>9} {m + ' s':>7} {'max s':>7} {'cpu s':>7} {'max cpu':>7}"
        for m in methods
    )
    print(header + f" {'ortools mean':>12} {'ortools s':>9} {'sfs<g/<km':>10}")
    for n in args.sizes:
        rows: dict[str, list[tuple[float, float, float]]] = {m: [] for m in methods + ["ortools"]}
        for k in args.usvs:
            for seed in range(args.seeds):
                inst = clustered_instance(n, k, seed)
                dist = distance_matrix(inst.starts_m, inst.points_m)

                def score(routes, dist=dist):
                    if args.objective == "sum":
                        return float(route_lengths_m(routes, dist).sum())
                    return makespan_s(routes, dist, 5.0, 0.0)

                limit = args.ortools_s if args.ortools_s is not None else max(10.0, n / 4)
                t0 = time.perf_counter()
                if args.no_ortools:
                    ref = float("nan")
                else:
                    ref = score(ortools_routes(inst.starts_m, inst.points_m, args.objective, limit))
                rows["ortools"].append((ref, 0.0, time.perf_counter() - t0))
                for m in methods:
                    c0 = time.process_time()
                    p = plan_routes(inst.starts_m, inst.points_m, m, args.objective, seed=seed)
                    cpu = time.process_time() - c0
                    val = p.length_m if args.objective == "sum" else p.makespan_s
                    rows[m].append((val, 100.0 * (val / ref - 1.0), p.plan_time_s, cpu))
        cells = []
        for m in methods:
            a = np.array(rows[m])
            cells.append(
                f"{a[:, 0].mean():12.0f} {a[:, 1].mean():9.2f} {a[:, 1].max():9.2f} {a[:, 2].mean():7.2f}"
                f" {a[:, 2].max():7.2f} {a[:, 3].mean():7.2f} {a[:, 3].max():7.2f}"
            )
        o = np.array(rows["ortools"])
        s, g, km = (np.array(rows[m])[:, 0] for m in methods)
        wins = f"{int((s < g).sum())}/{int((s < km).sum())}/{len(s)}"
        print(
            f"{n:>4} " + " ".join(cells) + f" {o[:, 0].mean():12.0f} {o[:, 2].mean():9.1f} {wins:>10}",
            flush=True,
        )
    print(f"# load after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
