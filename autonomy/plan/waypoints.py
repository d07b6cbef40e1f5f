"""From a target-probability map to the SFS waypoints: the cells whose probability exceeds epsilon
(Section 4.2.2, "high-probability target points exceeding threshold epsilon"; Algorithm 2, line 2).

Cell ``(row, col)`` is ``(north, east)`` and spans ``[row, row + 1) * cell_m`` north by
``[col, col + 1) * cell_m`` east of ``origin_m`` (the convention of ``sitl.models.sensors.cell_of``); a
waypoint is the cell's centre.
"""

from __future__ import annotations

import numpy as np

from seasar.autonomy.plan.routes import PlanInputError


def waypoints_from_map(
    prob: np.ndarray, threshold: float, cell_m: float, origin_m: tuple[float, float] = (0.0, 0.0)
) -> np.ndarray:
    """Centres ``[N, 2]`` (north, east metres) of the cells of ``prob [H, W]`` with ``P > threshold``, in
    row-major order. Raises ``PlanInputError`` for a map that is not 2-D, holds NaN, or a bad threshold."""
    p = np.asarray(prob, dtype=float)
    if p.ndim != 2 or p.size == 0:
        raise PlanInputError(f"probability map must be a non-empty 2-D array, got shape {list(p.shape)}")
    if not np.all(np.isfinite(p)):
        raise PlanInputError("probability map contains NaN or infinite values")
    if not (np.isfinite(threshold) and cell_m > 0):
        raise PlanInputError("threshold must be finite and cell size positive")
    rows, cols = np.nonzero(p > threshold)
    north = origin_m[0] + (rows + 0.5) * cell_m
    east = origin_m[1] + (cols + 0.5) * cell_m
    return np.stack([north, east], axis=1).astype(float)


def top_n_threshold(prob: np.ndarray, n: int) -> float:
    """The largest epsilon that keeps (at least) the ``n`` most probable cells: a threshold just below the
    n-th largest value (used to make benchmark instances of a given size)."""
    flat = np.sort(np.asarray(prob, dtype=float).ravel())[::-1]
    n = int(np.clip(n, 1, flat.size))
    return float(np.nextafter(flat[n - 1], -np.inf))
