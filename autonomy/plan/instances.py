"""Seeded test instances: waypoints from thresholded Gaussian-mixture probability maps on the 10 km square.

A map is a mixture of 3-6 isotropic Gaussian blobs (centres uniform in the inner 8 km, sigma 300-900 m,
random weights) over the paper's 100 x 100 grid of 100 m cells, scaled to a peak of 0.95; the waypoints are
the cells above the epsilon that keeps exactly the N most probable ones (``waypoints.top_n_threshold``),
so the points come in clusters of adjacent cells, as after a UAV search. USV starts are uniform over the
square. Used by ``bench/planning.py``, ``seasar eval planning`` and the tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seasar.autonomy.plan.waypoints import top_n_threshold, waypoints_from_map

SIZE_M = 10000.0
CELL_M = 100.0


@dataclass(frozen=True)
class Instance:
    """``prob [H, W]``, ``threshold`` (epsilon), ``points_m [N, 2]``, ``starts_m [K, 2]``."""

    prob: np.ndarray
    threshold: float
    points_m: np.ndarray
    starts_m: np.ndarray


def mixture_map(rng: np.random.Generator, size_m: float = SIZE_M, cell_m: float = CELL_M) -> np.ndarray:
    """A Gaussian-mixture probability map ``[H, W]`` with values in (0, 0.95]."""
    h = int(round(size_m / cell_m))
    centres = (np.arange(h) + 0.5) * cell_m
    north, east = np.meshgrid(centres, centres, indexing="ij")
    n_blobs = int(rng.integers(3, 7))
    mu = rng.uniform(0.1 * size_m, 0.9 * size_m, size=(n_blobs, 2))
    sigma = rng.uniform(300.0, 900.0, size=n_blobs)
    weight = rng.uniform(0.4, 1.0, size=n_blobs)
    d2 = (north[None] - mu[:, 0, None, None]) ** 2 + (east[None] - mu[:, 1, None, None]) ** 2
    dens = (weight[:, None, None] * np.exp(-0.5 * d2 / sigma[:, None, None] ** 2)).sum(0)
    return 0.95 * dens / dens.max()


def clustered_instance(n_points: int, n_usvs: int, seed: int) -> Instance:
    """The instance of ``seed`` with ``n_points`` waypoints and ``n_usvs`` USVs."""
    rng = np.random.default_rng([seed, n_points, n_usvs])
    prob = mixture_map(rng)
    eps = top_n_threshold(prob, n_points)
    points = waypoints_from_map(prob, eps, CELL_M)[:n_points]
    starts = rng.uniform(0.0, SIZE_M, size=(n_usvs, 2))
    return Instance(prob=prob, threshold=eps, points_m=points, starts_m=starts)
