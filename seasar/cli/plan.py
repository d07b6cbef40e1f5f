"""``seasar plan``: plan USV search paths over waypoints with SFS, greedy or K-means.

Input, either ``--points FILE.json`` holding ``{"starts": [[x_m, y_m], ...], "points": [[x_m, y_m], ...]}``,
or ``--map FILE.npy --threshold EPS --starts FILE.json`` (a probability map ``[H, W]`` whose cells above EPS
become the waypoints; ``--starts`` as above, with only the ``"starts"`` key needed; ``--cell-m`` the cell
side). Output: a summary, or with ``--json`` the object ``{"routes": [[indices] per USV], "length_m",
"makespan_s", "fitness", ...}`` (with ``--map`` also ``"points"``, the waypoints the indices refer to).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

NAME = "plan"
HELP = "Plan USV search paths over waypoints (SFS, greedy or K-means)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from seasar.autonomy.plan import PLANNERS
    from seasar.cli.args import finite_float, nonneg_float, nonneg_int, positive_float

    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--points", type=Path, metavar="FILE.json", help='{"starts": [[x, y]...], "points": [[x, y]...]}'
    )
    src.add_argument("--map", type=Path, metavar="FILE.npy", help="probability map [H, W] to threshold")
    parser.add_argument(
        "--threshold", type=finite_float, default=None, help="epsilon for --map: cells with P > EPS"
    )
    parser.add_argument(
        "--starts", type=Path, default=None, metavar="FILE.json", help='with --map: {"starts": ...}'
    )
    parser.add_argument(
        "--cell-m", type=positive_float, default=100.0, help="map cell side in metres (default 100)"
    )
    parser.add_argument("--method", default="sfs", help=f"{', '.join(PLANNERS.names)} (default sfs)")
    parser.add_argument("--objective", default="sum", help="sum (Eq. (28), default) or max (makespan)")
    parser.add_argument(
        "--seed", type=nonneg_int, default=0, help="seed of the planner's random choices (default 0)"
    )
    parser.add_argument(
        "--speed-m-s", type=positive_float, default=5.0, help="USV cruise speed v_s (default 5 m/s)"
    )
    parser.add_argument(
        "--dwell-s", type=nonneg_float, default=0.0, help="search time t_r per waypoint (default 0 s)"
    )
    parser.add_argument("--json", action="store_true", help="print the plan as one JSON object")
    add_sfs_arguments(parser)


def add_sfs_arguments(parser: argparse.ArgumentParser) -> None:
    """The SFS constants as options (defaults: ``autonomy.plan.sfs.SFSConfig``)."""
    from seasar.cli.args import positive_float

    g = parser.add_argument_group("SFS genetic algorithm")
    g.add_argument("--population", type=int, default=None, help="plans per generation (N of Algorithm 2)")
    g.add_argument("--patience", type=int, default=None, help="stop after this many generations without gain")
    g.add_argument("--generations", type=int, default=None, help="MaxGen of Algorithm 2")
    g.add_argument(
        "--time-limit-s", type=positive_float, default=None, help="wall-clock cap (not seed-deterministic)"
    )


def sfs_config(args: argparse.Namespace):
    """``SFSConfig`` from the options of ``add_sfs_arguments``; raises ``UsageError`` for bad values."""
    from dataclasses import replace

    from seasar.autonomy.plan import SFSConfig
    from seasar.cli.args import UsageError

    cfg = SFSConfig()
    for flag, field, low in (
        ("population", "population", 2),
        ("patience", "patience", 1),
        ("generations", "max_generations", 0),
    ):
        value = getattr(args, flag)
        if value is not None:
            if value < low:
                raise UsageError(f"--{flag} must be >= {low}")
            cfg = replace(cfg, **{field: value})
    if args.time_limit_s is not None:
        cfg = replace(cfg, time_limit_s=args.time_limit_s)
    return cfg


def _read_json(path: Path) -> dict:
    from seasar.cli.args import UsageError

    try:
        doc = json.loads(path.read_text())
    except OSError as e:
        raise UsageError(f"cannot read {path}: {e.strerror or e}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise UsageError(f"{path} is not valid JSON: {e}") from None
    if not isinstance(doc, dict):
        raise UsageError(f"{path} must hold a JSON object with key 'starts' (and 'points')")
    return doc


def _array(doc: dict, key: str, path: Path):
    import numpy as np

    from seasar.cli.args import UsageError

    if key not in doc:
        raise UsageError(f"{path} has no key {key!r}")
    try:
        a = np.asarray(doc[key], dtype=float)
    except (TypeError, ValueError):
        raise UsageError(f"{path}: {key!r} must be a list of [x_m, y_m] number pairs") from None
    return a


def _load_map(path: Path):  # noqa: ANN202 - np.ndarray, numpy imported lazily
    """The real-valued array held in the .npy file ``path``; raises ``UsageError`` for anything else."""
    import numpy as np

    from seasar.cli.args import UsageError

    try:
        with path.open("rb") as f:
            magic = f.read(len(np.lib.format.MAGIC_PREFIX))
    except OSError as e:
        raise UsageError(f"cannot read {path}: {e.strerror or e}") from None
    if magic != np.lib.format.MAGIC_PREFIX:  # np.load would take it for a pickle or an .npz archive
        raise UsageError(f"{path} is not a valid .npy array file")
    try:
        prob = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as e:
        raise UsageError(f"cannot read {path} as a .npy array: {e}") from None
    if not (
        np.issubdtype(prob.dtype, np.integer) or np.issubdtype(prob.dtype, np.floating) or prob.dtype == bool
    ):
        raise UsageError(
            f"{path}: the map must hold real numbers (probabilities), got an array of {prob.dtype}"
        )
    return prob


def run(args: argparse.Namespace) -> int:

    from seasar.autonomy.plan import PlanInputError, plan_routes
    from seasar.autonomy.plan.waypoints import waypoints_from_map
    from seasar.cli.args import UsageError

    if args.map is not None:
        if args.threshold is None or args.starts is None:
            raise UsageError("--map needs --threshold EPS and --starts FILE.json")
        prob = _load_map(args.map)
        starts = _array(_read_json(args.starts), "starts", args.starts)
        try:
            points = waypoints_from_map(prob, args.threshold, args.cell_m)
        except PlanInputError as e:
            raise UsageError(str(e)) from None
        if len(points) == 0:
            raise UsageError(f"no cell of {args.map} is above the threshold {args.threshold:g}")
    else:
        doc = _read_json(args.points)
        starts = _array(doc, "starts", args.points)
        points = _array(doc, "points", args.points)
        if points.size == 0:
            raise UsageError(f"{args.points}: 'points' is empty")
    try:
        plan = plan_routes(
            starts,
            points,
            args.method,
            args.objective,
            args.seed,
            args.speed_m_s,
            args.dwell_s,
            sfs_config(args),
        )
    except PlanInputError as e:
        raise UsageError(str(e)) from None
    if args.json:
        out = plan.to_json()
        if args.map is not None:
            out["points"] = points.tolist()
        print(json.dumps(out))
        return 0
    print(
        f"{plan.method} ({plan.objective}): {len(points)} waypoints, {len(starts)} USVs, "
        f"length {plan.length_m:.1f} m, makespan {plan.makespan_s:.1f} s, fitness {plan.fitness:.1f} s, "
        f"{plan.plan_time_s:.2f} s to plan"
    )
    for j, (r, length) in enumerate(zip(plan.routes, plan.route_lengths_m, strict=True)):
        print(f"  USV {j}: {len(r)} waypoints, {length:.1f} m: {list(r)}")
    return 0
