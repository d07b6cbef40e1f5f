"""The search interface's types: the fleet geometry (:class:`SearchGrid`), what the UAVs know at a decision
step (:class:`SearchObs`) and what a policy implements (:class:`SearchPolicy`); the interface itself is
described in :mod:`seasar.autonomy.search`.

:func:`search_grid` builds the geometry from a scenario: the area, grid and camera, and the onboard search
settings of its ``[search]`` table (decision step, R_CM, headings, episode length), which the training env
may override with its own config. torch is imported only where a tensor is made.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from seasar.sitl.models import footprint_half_cells
from seasar.sitl.scenario import Scenario

if TYPE_CHECKING:  # pragma: no cover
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
        import torch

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
    # A SAR case (drifting survivors, seasar.autonomy.driftmap); None for the paper's static targets.
    poc: torch.Tensor | None = None  # [E, M, H, W] float, each UAV's predicted probability of containment
    sar: SarView | None = None
    # Fleet indices of the UAVs out of the mission (a fault put them out of action, or an operator has
    # them), as the agents hear it from their telemetry; a policy that splits the area gives their share
    # to the others. Empty in the training envs.
    out_of_mission: tuple[int, ...] = ()
    # What a UAV knows of its battery and the decks; filled only for a policy that plans its own charging
    # (``plans_charging = True``), None otherwise and in the training envs.
    charging: ChargeView | None = None


@dataclass
class ChargeView:
    """A UAV's battery and the decks it may charge on, as its agent knows them (shapes: E, M as SearchObs,
    D deck slots). Energies in Wh, times in s, powers in W."""

    energy_wh: torch.Tensor  # [E, M] residual energy now
    floor_wh: torch.Tensor  # [E, M] the agent's own request threshold now: at or below it, it asks anyway
    decks_pos_m: torch.Tensor  # [E, M, D, 2] (north, east) of each deck, by its telemetry
    decks_floor_wh: torch.Tensor  # [E, M, D] the request threshold were that deck the only one
    decks_free_s: torch.Tensor  # [E, M, D] time until its pad is free (the occupant's remaining charge)
    decks_queue: torch.Tensor  # [E, M, D] long, other UAVs assigned to it and not yet on it
    decks_valid: torch.Tensor  # [E, M, D] bool, a deck that can charge us
    p_cruise_w: float  # the UAV's draw at cruise
    p_charge_w: float  # a deck's charging power (inf: an instant swap)
    speed_m_s: float  # the UAV's cruise speed
    charge_to_wh: float  # a charge ends at this level
    e_land_wh: float  # a descent onto a deck
    turnaround_s: float  # a landing plus the climb back to the search altitude


@dataclass
class SarView:
    """What a planner knows of a SAR case at a decision, from its particle cloud (shapes as SearchObs)."""

    datum_m: torch.Tensor  # [E, 2] the drifted datum: the cloud's centroid now
    datum_vel_m_s: torch.Tensor  # [E, 2] its drift velocity now
    radius_m: torch.Tensor  # [E] the radius about the datum that holds 90 % of the cloud
    t_s: float  # time since the search started


class SearchPolicy(Protocol):
    """What every search policy implements (see the module docstring)."""

    def reset(self, obs: SearchObs) -> None: ...

    def act(self, obs: SearchObs) -> torch.Tensor: ...


def search_grid(
    sc: Scenario,
    *,
    step_m: float | None = None,
    r_cm_m: float | None = None,
    n_headings: int | None = None,
    episode_steps: int | None = None,
) -> SearchGrid:
    """The :class:`SearchGrid` of a scenario; each setting left None comes from its ``[search]`` table
    (what the onboard agents fly), a value given here overrides it (the training env's config)."""
    s = sc.search
    step = s.step_m if step_m is None else step_m
    return SearchGrid(
        size_m=sc.area.grid.size_m,
        cell_m=sc.area.grid.cell_m,
        n_cells=sc.n_cells,
        half_cells=footprint_half_cells(sc.footprint_m, sc.area.grid.cell_m),
        step_m=step,
        step_s=step / sc.uav.cruise_speed_m_s,
        r_cm_m=s.r_cm_m if r_cm_m is None else r_cm_m,
        detect_p=sc.camera.detect_p,
        false_p=sc.camera.false_p,
        episode_steps=s.episode_steps if episode_steps is None else episode_steps,
        n_headings=s.n_headings if n_headings is None else n_headings,
    )
