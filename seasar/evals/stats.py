"""Statistics the evaluations share."""

from __future__ import annotations

import numpy as np


def paired_mean_ci(diffs: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """The mean of paired differences (one per episode, both methods on the same episode) and its two-sided
    ``level`` confidence interval (Student's t on the differences); NaN entries are left out. Raises
    ``ValueError`` with fewer than two pairs."""
    from scipy import stats

    d = np.asarray(diffs, float)
    d = d[np.isfinite(d)]
    if d.size < 2:
        raise ValueError("a paired comparison needs at least two worlds with a value for both methods")
    half = float(stats.t.ppf(0.5 + level / 2, d.size - 1) * d.std(ddof=1) / np.sqrt(d.size))
    return float(d.mean()), float(d.mean() - half), float(d.mean() + half)
