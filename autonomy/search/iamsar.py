"""IAMSAR search patterns (IAMSAR Manual, Vol. II, ch. 5), flown in the frame that drifts with the datum.

What a SAR coordinator plans without a probability map: a geometric pattern about the datum, sized by the
search radius, with track spacing S equal to the sweep width (here the camera footprint, 300 m). Every
pattern is a list of waypoints relative to the datum; a UAV flies to its current waypoint *as it is now*
(the datum drifts, ``obs.sar``), and takes the next one when it is within ``capture_m`` of it, so the
pattern is laid over the water that carries the survivors. Finished, a pattern starts again, sized to the
radius of that time. Without a SAR case (the paper's static targets) the datum is the area's centre, at
rest, and the radius half the area.

* ``parallel_sweep`` (PS): the square of side twice the search radius about the datum, its legs along the
  drift, split into one strip per UAV (each sweeps its strip leg by leg, S apart);
* ``expanding_square`` (SS): from the datum outwards, legs of 1, 1, 2, 2, 3, 3, ... units; with M UAVs the
  unit is M S and UAV i's square is offset by i S on both axes, so the M squares' tracks interleave S apart;
* ``sector_search`` (VS): three equilateral triangles with a vertex at the datum (legs of the search
  radius, 120 degree turns), UAV i's pattern turned by 120 / M degrees per index, so the fleet's legs fan
  out evenly.
"""

from __future__ import annotations

import math

import torch

from seasar.autonomy.search.base import SearchObs

CAPTURE_M = 60.0  # a waypoint is reached within this distance


def _datum(obs: SearchObs) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``datum [E, 2], velocity [E, 2], radius [E]`` of the case, or the area's centre at rest."""
    e = obs.pos_m.shape[0]
    if obs.sar is not None:
        return (
            obs.sar.datum_m.to(obs.pos_m),
            obs.sar.datum_vel_m_s.to(obs.pos_m),
            obs.sar.radius_m.to(obs.pos_m),
        )
    half = obs.grid.size_m / 2.0
    c = torch.full((e, 2), half, dtype=obs.pos_m.dtype)
    return c, torch.zeros_like(c), torch.full((e,), half, dtype=obs.pos_m.dtype)


def _rotation(angle: torch.Tensor) -> torch.Tensor:
    """``[...] -> [..., 2, 2]``: (u, v) -> (north, east) for u along the bearing ``angle`` (radians)."""
    c, s = torch.cos(angle), torch.sin(angle)
    return torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)


class _PatternPolicy:
    """Follows per-UAV waypoint lists given relative to the drifting datum, in its drift-aligned frame."""

    def __init__(self) -> None:
        self.plans: list[list[torch.Tensor]] = []  # [E][M] -> [K, 2] waypoints (u, v) about the datum
        self.next = torch.zeros(0, dtype=torch.long)
        self.frame = torch.zeros(0)

    def _points(self, uav: int, fleet: int, radius_m: float, spacing_m: float) -> list[tuple[float, float]]:
        """UAV ``uav``'s waypoints (along the drift, to its right) about the datum, of a fleet of ``fleet``."""
        raise NotImplementedError

    def _patterns(self, obs: SearchObs, radius: torch.Tensor) -> list[list[torch.Tensor]]:
        """Every environment's and UAV's waypoints, for search radii ``radius [E]``."""
        e, m = obs.pos_m.shape[:2]
        s = (2 * obs.grid.half_cells + 1) * obs.grid.cell_m  # the track spacing: a footprint
        return [
            [
                torch.tensor(self._points(mi, m, float(radius[ei]), s), dtype=obs.pos_m.dtype)
                for mi in range(m)
            ]
            for ei in range(e)
        ]

    def _plan(self, obs: SearchObs, which: torch.Tensor | None = None) -> None:
        datum, vel, radius = _datum(obs)
        e, m = obs.pos_m.shape[:2]
        # legs along the drift (north when there is none)
        bearing = torch.where(vel.norm(dim=-1) > 1e-6, torch.atan2(vel[:, 1], vel[:, 0]), torch.zeros(e))
        new = self._patterns(obs, radius)
        if which is None:
            self.plans, self.frame = new, _rotation(bearing)
            self.next = torch.zeros((e, m), dtype=torch.long)
            return
        for ei, mi in which.tolist():
            self.plans[ei][mi] = new[ei][mi]
            self.next[ei, mi] = 0

    def reset(self, obs: SearchObs) -> None:
        self._plan(obs)

    def act(self, obs: SearchObs) -> torch.Tensor:
        datum, _, _ = _datum(obs)
        e, m = obs.pos_m.shape[:2]
        out = torch.empty((e, m, 2), dtype=obs.pos_m.dtype)
        done = []
        for ei in range(e):
            rot = self.frame[ei]
            for mi in range(m):
                plan = self.plans[ei][mi]
                k = int(self.next[ei, mi])
                pos = obs.pos_m[ei, mi]
                while k < len(plan):
                    wp = datum[ei] + rot @ plan[k]
                    if (wp - pos).norm() > CAPTURE_M:
                        break
                    k += 1
                if k >= len(plan):
                    done.append((ei, mi))
                    k = len(plan) - 1
                self.next[ei, mi] = k
                out[ei, mi] = datum[ei] + rot @ plan[k]
        if done:  # finished patterns start again, sized to the search radius of now
            self._plan(obs, torch.tensor(done))
        return out.clamp(0.0, obs.grid.size_m)


class ParallelSweepPolicy(_PatternPolicy):
    """``parallel_sweep``: see the module docstring."""

    def _points(self, uav: int, fleet: int, radius_m: float, spacing_m: float) -> list[tuple[float, float]]:
        r, s = max(radius_m, spacing_m), spacing_m
        legs = max(1, int(math.ceil(2 * r / s)))
        per = max(1, int(math.ceil(legs / fleet)))
        pts = []
        for j in range(per):
            lane = uav * per + j
            if lane >= legs and j > 0:
                break
            v = -r + (min(lane, legs - 1) + 0.5) * s
            ends = (-r, r) if j % 2 == 0 else (r, -r)
            pts += [(ends[0], v), (ends[1], v)]
        return pts


class ExpandingSquarePolicy(_PatternPolicy):
    """``expanding_square``: see the module docstring."""

    def _points(self, uav: int, fleet: int, radius_m: float, spacing_m: float) -> list[tuple[float, float]]:
        unit = fleet * spacing_m
        r = max(radius_m, unit)
        dirs = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))  # along, right, back, left (turning right)
        u = v = uav * spacing_m  # UAV i's square, offset i S on both axes
        pts = [(u, v)]
        leg = 0
        while max(abs(u), abs(v)) < r + unit:
            length = unit * (leg // 2 + 1)
            du, dv = dirs[leg % 4]
            u, v = u + du * length, v + dv * length
            pts.append((u, v))
            leg += 1
        return pts


class SectorSearchPolicy(_PatternPolicy):
    """``sector_search``: see the module docstring."""

    def _points(self, uav: int, fleet: int, radius_m: float, spacing_m: float) -> list[tuple[float, float]]:
        r = max(radius_m, spacing_m)
        turn = math.radians(120.0 / fleet * uav)
        pts = [(0.0, 0.0)]
        for tri in range(3):  # each triangle: out, across (120 degrees right), back to the datum
            a = turn + math.radians(120.0 * tri)
            pts.append((r * math.cos(a), r * math.sin(a)))
            pts.append((r * math.cos(a + math.radians(60.0)), r * math.sin(a + math.radians(60.0))))
            pts.append((0.0, 0.0))
        return pts
