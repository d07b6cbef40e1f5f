"""UAV search policies: where each UAV flies next, from what it knows.

One interface serves the batched training environment (``autonomy.train.search_env``, E environments of M
UAVs) and the onboard UAV agent (one UAV, its own fused map: E = M = 1).

The interface
-------------
A policy is an object with two methods::

    policy.reset(obs: SearchObs) -> None          # start of an episode / mission (plans lanes, clears state)
    policy.act(obs: SearchObs) -> Tensor          # next waypoints [E, M, 2] (north, east) metres

``SearchObs`` (below) carries, for every UAV, its position, its own *fused* count maps N(+), N(-)
(Eq. (13), after exchanging with the UAVs within R_CM), the positions of the peers it can hear, its energy
use, the step index and the fleet geometry (``SearchGrid``). A waypoint is a position in the area frame
(metres from the south-west corner, north then east); the vehicle flies straight towards it at cruise speed
for one decision period (``grid.step_m`` metres at most, ``grid.step_s`` seconds) and the policy is asked
again. Waypoints further than ``step_m`` are fine (the vehicle gets as far as it can); waypoints outside the
area are clamped into it.

Policies are stateful per (environment, UAV) slot, sized at ``reset``; a single onboard agent builds a
``SearchObs`` with E = M = 1 and its own ``uav_index`` and ``fleet_size``, and the policies that need a
fleet-wide plan (the partitioned lawnmower) compute its own part from those alone.

Names (``make_policy``): ``lma`` (the paper's lawnmower, one sweep), ``partitioned`` (area split in strips,
one per UAV), ``greedy_ig`` (expected entropy reduction per distance), ``random`` (uniform headings),
``acs`` and ``maddpg`` (learned, weights in ``autonomy/policies``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import torch


@dataclass(frozen=True)
class SearchGrid:
    """Geometry shared by the env and every policy (all derived from the scenario)."""

    size_m: float  # side of the square area
    cell_m: float  # grid cell side
    n_cells: int  # cells per side (H = W)
    half_cells: int  # camera footprint half-width in cells (1 -> 3 x 3)
    step_m: float  # longest move in one decision step
    step_s: float  # duration of one decision step (step_m at cruise speed)
    r_cm_m: float  # UAV communication range for map fusion and peer positions
    detect_p: float  # d
    false_p: float  # f
    episode_steps: int  # decision steps per episode (300)
    n_headings: int = 8  # discrete headings of the learned policies

    @property
    def footprint_m(self) -> float:
        return (2 * self.half_cells + 1) * self.cell_m

    @property
    def frames_per_step(self) -> int:
        """Camera frames along one full move: one per cell crossed (the SITL's distance trigger = cell_m)."""
        return max(1, int(round(self.step_m / self.cell_m)))

    def headings(self) -> torch.Tensor:
        """Unit vectors (north, east) of the discrete headings, ``[A, 2]``; heading 0 is north, clockwise."""
        a = torch.arange(self.n_headings, dtype=torch.float32) * (2 * math.pi / self.n_headings)
        return torch.stack([torch.cos(a), torch.sin(a)], -1)


@dataclass
class SearchObs:
    """What the UAVs know at one decision step. Shapes: E environments, M UAVs, P peer slots, H = W cells."""

    pos_m: torch.Tensor  # [E, M, 2] float, (north, east) metres
    n_pos: torch.Tensor  # [E, M, H, W] int, each UAV's fused N(+)
    n_neg: torch.Tensor  # [E, M, H, W] int, each UAV's fused N(-)
    peers_pos_m: torch.Tensor  # [E, M, P, 2] float, positions of the other UAVs (any value where invalid)
    peers_valid: torch.Tensor  # [E, M, P] bool, peer within R_CM (heard this step)
    energy_used_wh: torch.Tensor  # [E, M] float, energy drawn since the start of the episode, Eq. (10)
    uav_index: torch.Tensor  # [E, M] long, the UAV's index in its fleet (0 .. fleet_size-1)
    fleet_size: int
    step: int  # decision steps taken so far in the episode
    grid: SearchGrid


class SearchPolicy(Protocol):
    """What every search policy implements (see the module docstring)."""

    def reset(self, obs: SearchObs) -> None: ...

    def act(self, obs: SearchObs) -> torch.Tensor: ...


def make_policy(name: str, **kwargs: object) -> SearchPolicy:
    """Build a policy by name (``lma``, ``partitioned``, ``greedy_ig``, ``random``, ``acs``, ``maddpg``)."""
    if name == "lma":
        from seasar.autonomy.search.lawnmower import LawnmowerPolicy

        return LawnmowerPolicy()
    if name == "partitioned":
        from seasar.autonomy.search.lawnmower import PartitionedLawnmowerPolicy

        return PartitionedLawnmowerPolicy()
    if name == "greedy_ig":
        from seasar.autonomy.search.greedy_ig import GreedyIGPolicy

        return GreedyIGPolicy()
    if name == "random":
        from seasar.autonomy.search.learned import RandomHeadingPolicy

        return RandomHeadingPolicy(seed=int(kwargs.get("seed", 0)))  # type: ignore[arg-type]
    if name in ("acs", "maddpg"):
        from seasar.autonomy.search.learned import load_learned_policy

        return load_learned_policy(name, path=kwargs.get("path"))  # type: ignore[arg-type]
    raise ValueError(f"unknown search policy {name!r} (lma, partitioned, greedy_ig, random, acs, maddpg)")


POLICY_NAMES = ("lma", "partitioned", "greedy_ig", "random", "acs", "maddpg")
