"""``seasar uncertainty``: the paper's Table 2 by simulation, printed beside the paper's values.

Each cell of the printed table is ``simulated (paper)``: the mean cell entropy of a map starting at P = 0.5
after the scenario's sea has been searched in ``--passes`` complete camera passes (the reading argued in
``docs/assumptions.md``). The scenario gives the grid, the camera footprint and the number of targets;
its d and f are replaced by each pair of the table. Exit code 1 if the table breaks the paper's shape.
"""

from __future__ import annotations

import argparse

NAME = "uncertainty"
HELP = "Compute the paper's Table 2 (map uncertainty vs d and f) by simulation"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="paper", help="scenario name or TOML path (default: paper)")
    parser.add_argument(
        "--passes", type=int, default=2, help="complete camera passes over the sea (default 2)"
    )
    parser.add_argument("--replicas", type=int, default=4, help="independent seas averaged (default 4)")
    from seasar.cli.args import nonneg_int

    parser.add_argument("--seed", type=nonneg_int, default=None, help="random seed (default: the scenario's)")
    parser.add_argument("--json", action="store_true", help="print the tables as JSON")


def run(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from seasar.autonomy import uncertainty as unc
    from seasar.cli.args import UsageError
    from seasar.sitl.scenario import load_scenario

    if args.passes < 1 or args.replicas < 1:
        raise UsageError("--passes and --replicas must be >= 1")
    scen = load_scenario(args.scenario)
    seed = scen.seed if args.seed is None else args.seed
    kw = dict(
        n_cells=scen.area.grid.n_cells,
        cell_m=scen.area.grid.cell_m,
        footprint_m=scen.footprint_m,
        passes=args.passes,
        n_targets=scen.targets.count,
        replicas=args.replicas,
        seed=seed,
    )
    table = unc.uncertainty_table(**kw)
    paper = unc.PAPER_TABLE2
    err = table - paper
    rmse = float(np.sqrt((err**2).mean()))
    worst = np.unravel_index(np.argmax(np.abs(err)), err.shape)
    violations = unc.shape_violations(table)
    if args.json:
        print(
            json.dumps(
                {
                    "d": list(unc.D_VALUES),
                    "f": list(unc.F_VALUES),
                    "simulated": np.round(table, 4).tolist(),
                    "paper": paper.tolist(),
                    "rmse": round(rmse, 4),
                    "max_abs_error": round(float(np.abs(err).max()), 4),
                    "setup": kw,
                    "shape_violations": violations,
                }
            )
        )
        return 1 if violations else 0
    cells = scen.area.grid.n_cells
    print(
        f"Table 2: mean cell entropy [bits], prior P = 0.5, {cells} x {cells} cells of {scen.area.grid.cell_m:g} m, "
        f"{scen.targets.count} targets, {args.passes} camera passes ({scen.footprint_m:g} m footprint), "
        f"{args.replicas} seas, seed {seed}"
    )
    print("simulated (paper)")
    print("        " + "".join(f"{'f = ' + format(f, '.1f'):<15}" for f in unc.F_VALUES))
    for i, d in enumerate(unc.D_VALUES):
        row = "".join(f"{table[i, j]:.3f} ({paper[i, j]:.3f})  " for j in range(len(unc.F_VALUES)))
        print(f"d = {d:.1f} {row}")
    print(
        f"RMS difference from the paper {rmse:.3f}; largest {abs(err[worst]):.3f} at "
        f"d = {unc.D_VALUES[worst[0]]}, f = {unc.F_VALUES[worst[1]]}"
    )
    if violations:
        print("shape broken: " + "; ".join(violations))
        return 1
    print("shape holds: 1.0 at d = f = 0.5, falling with d, rising with f, lowest at d = 0.9, f = 0.1")
    return 0
