"""``seasar metrics RUN.mcap [--json] [--plot OUT.png]``: the mission's figures from its log alone.

Coverage over time, targets detected and confirmed with the time to each, charging requests with response
time (Fig. 8) and energy per service (Fig. 7), USV energy (Fig. 6), lowest UAV battery, the endurance
block (UAV-hours searching over the cloud, in transit, charging and waiting, fleet and per UAV; POS at 1,
2, 4 and 8 h; survivors found within their survival time: docs/endurance-metrics.md), messages lost, how
much of the run's intended duration the log covers, and the messages stamped outside the run's clock (left
out of every figure, counted by topic); definitions in :mod:`seasar.analysis.metrics`. ``--plot`` draws the
mission at a glance (matplotlib, no display). A file that is not MCAP, or a log in which no message of the
run is left (too damaged, or recorded nothing), is one line of error and exit code 2.
"""

from __future__ import annotations

import argparse

NAME = "metrics"
HELP = "Compute a run's metrics from its MCAP log (and draw it with --plot)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", help="the MCAP run log (logs/<run>.mcap)")
    parser.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    parser.add_argument(
        "--plot", metavar="OUT.png", help="draw the mission at a glance into a PNG (or .pdf, .svg, ...)"
    )
    parser.add_argument(
        "--epsilon", type=float, default=None, help="P threshold for a detected target (default 0.95)"
    )


def check_plot_path(path: str, flag: str = "--plot") -> None:
    """Raise ``UsageError`` unless ``path`` ends in an image format matplotlib can write (.png, .pdf, .svg, ...)."""
    from pathlib import Path

    from matplotlib.backend_bases import FigureCanvasBase

    from seasar.cli.args import UsageError

    formats = FigureCanvasBase.get_supported_filetypes()
    if Path(path).suffix.lower().lstrip(".") not in formats:
        raise UsageError(
            f"{flag} {path}: expected an image file name ending in one of "
            + ", ".join(f".{f}" for f in sorted(formats))
        )


def run(args: argparse.Namespace) -> int:
    import json

    from seasar.analysis.metrics import metrics_from_log
    from seasar.analysis.plot import plot_mission
    from seasar.analysis.results import EPSILON_P
    from seasar.bridges.mcap_io import LogError
    from seasar.cli.args import UsageError, check_output_path

    eps = EPSILON_P if args.epsilon is None else args.epsilon
    if not 0.5 < eps < 1.0:
        raise UsageError("--epsilon must lie in (0.5, 1)")
    if args.plot:
        check_plot_path(args.plot)
        check_output_path(args.plot, "--plot", parents=False)
    try:
        m, acc = metrics_from_log(args.log, eps)
    except LogError as e:
        raise UsageError(str(e)) from None
    if args.plot:
        try:
            plot_mission(m, acc, args.plot)
        except OSError as e:
            raise UsageError(f"cannot write {args.plot}: {e.strerror or e}") from None
    if args.json:
        print(json.dumps(m.to_dict(), indent=1))
    else:
        print("\n".join(m.summary_lines()))
        if args.plot:
            print(f"plot       {args.plot}")
    return 0
