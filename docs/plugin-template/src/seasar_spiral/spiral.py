# SPDX-License-Identifier: Apache-2.0
"""``spiral``: every UAV flies an Archimedean spiral out of where it starts.

The spiral of a UAV is ``r = a theta`` about its position at ``reset``, ``theta`` measured clockwise from
north, with ``a = footprint / (2 pi)`` so that its turns lie one camera footprint apart (the ground between
them is seen once). Each decision moves the waypoint ``step_m`` further along the spiral: after ``k``
decisions the arc length is ``s = k step_m`` and ``theta = sqrt(2 s / a)`` (the arc length of ``r = a theta``
is ``a theta^2 / 2`` for large ``theta``).

The policy is stateful per (environment, UAV) slot, sized at ``reset``, as the search interface asks, so the
batched training env (E environments of M UAVs) and an onboard agent (E = M = 1) fly the same code.
"""

from __future__ import annotations

import math

import torch

from seasar.autonomy.search import SearchObs


class SpiralPolicy:
    """An Archimedean spiral out of each UAV's start, its turns one camera footprint apart."""

    def __init__(self) -> None:
        # The factory takes none of the family's options (seed, path, sar): seasar passes only those a
        # factory's signature names. A policy that draws random numbers takes `seed: int = 0`.
        self.centre_m: torch.Tensor | None = None  # [E, M, 2] (north, east) m: each UAV's start
        self.arc_m: torch.Tensor | None = None  # [E, M] arc length flown along the spiral

    def reset(self, obs: SearchObs) -> None:
        self.centre_m = obs.pos_m.clone()
        self.arc_m = torch.zeros(obs.pos_m.shape[:2], dtype=obs.pos_m.dtype)

    def act(self, obs: SearchObs) -> torch.Tensor:
        """The next waypoints, ``[E, M, 2]`` (north, east) metres in the area frame."""
        assert self.centre_m is not None and self.arc_m is not None, "act() before reset()"
        a_m = obs.grid.footprint_m / (2.0 * math.pi)
        self.arc_m = self.arc_m + obs.grid.step_m
        theta = torch.sqrt(2.0 * self.arc_m / a_m)
        offset = a_m * theta[..., None] * torch.stack([torch.cos(theta), torch.sin(theta)], dim=-1)
        return self.centre_m + offset
