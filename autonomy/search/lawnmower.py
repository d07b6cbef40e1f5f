"""Lawnmower (boustrophedon) search: the paper's LMA and a partitioned variant.

Both fly east-west lanes spaced one camera footprint apart (300 m), so one pass over a lane sees a 3-cell
strip, and shift north by one footprint at each lane end.

* ``LawnmowerPolicy`` (LMA, the paper's baseline [1], "one sweep"): each UAV flies the standard pattern from
  its own launch point, with no map sharing and no coordination: it starts east along the lane through its
  start cell, and sweeps northwards until its lane passes the north edge; then its one sweep is done and it
  holds position. UAVs whose bands overlap sweep the same cells again and a UAV launched near the north
  edge finishes early, which is why the fixed plan plateaus (docs/assumptions.md, "ACS search").
* ``PartitionedLawnmowerPolicy``: the area is cut into ``fleet_size`` horizontal strips; UAV i flies to the
  nearer south corner of strip i and sweeps it northwards, then holds. Needs only its own index and the
  fleet size.

State per (env, UAV): lane centre north ``lane_n``, lane direction ``dir_e`` (+1 east, -1 west), the last
lane ``last_n``, and a phase (0 transit to the lane's start, 1 sweeping, 2 turning onto the next lane,
3 done).
"""

from __future__ import annotations

import torch

from seasar.autonomy.search.base import SearchObs

TRANSIT, SWEEP, TURN, DONE = 0, 1, 2, 3
_TOL_M = 1.0


class _LaneFollower:
    """Shared boustrophedon state machine; subclasses set the initial lanes in ``reset``."""

    def __init__(self) -> None:
        self.lane_n = torch.zeros(0)
        self.dir_e = torch.zeros(0)
        self.last_n = torch.zeros(0)
        self.phase = torch.zeros(0, dtype=torch.long)
        self.turn_e = torch.zeros(0)

    def _edges(self, obs: SearchObs) -> tuple[float, float]:
        half_fp = obs.grid.footprint_m / 2.0
        return half_fp, obs.grid.size_m - half_fp

    def act(self, obs: SearchObs) -> torch.Tensor:
        """Next waypoints ``[E, M, 2]`` (see ``autonomy.search``)."""
        west, east = self._edges(obs)
        pos = obs.pos_m
        for _ in range(3):  # at most transit -> sweep -> turn in one call
            end_e = torch.where(
                self.dir_e > 0, torch.full_like(self.dir_e, east), torch.full_like(self.dir_e, west)
            )
            start_e = torch.where(
                self.dir_e > 0, torch.full_like(self.dir_e, west), torch.full_like(self.dir_e, east)
            )
            on_lane = (pos[..., 0] - self.lane_n).abs() < _TOL_M
            at_start = on_lane & ((pos[..., 1] - start_e).abs() < _TOL_M)
            at_end = on_lane & ((pos[..., 1] - end_e).abs() < _TOL_M)
            at_turn = on_lane & ((pos[..., 1] - self.turn_e).abs() < _TOL_M)
            new_phase = self.phase.clone()
            new_phase[(self.phase == TRANSIT) & at_start] = SWEEP
            new_phase[(self.phase == TURN) & at_turn] = SWEEP
            finish = (self.phase == SWEEP) & at_end
            last = finish & (self.lane_n >= self.last_n - _TOL_M)
            nxt = finish & ~last
            new_phase[last] = DONE
            new_phase[nxt] = TURN
            self.turn_e = torch.where(nxt, pos[..., 1], self.turn_e)
            self.lane_n = torch.where(
                nxt, torch.minimum(self.lane_n + obs.grid.footprint_m, self.last_n), self.lane_n
            )
            self.dir_e = torch.where(nxt, -self.dir_e, self.dir_e)
            changed = (new_phase != self.phase).any()
            self.phase = new_phase
            if not changed:
                break
        end_e = torch.where(
            self.dir_e > 0, torch.full_like(self.dir_e, east), torch.full_like(self.dir_e, west)
        )
        start_e = torch.where(
            self.dir_e > 0, torch.full_like(self.dir_e, west), torch.full_like(self.dir_e, east)
        )
        wp_e = torch.where(
            self.phase == TRANSIT,
            start_e,
            torch.where(
                self.phase == SWEEP, end_e, torch.where(self.phase == TURN, self.turn_e, pos[..., 1])
            ),
        )
        wp_n = torch.where(self.phase == DONE, pos[..., 0], self.lane_n)
        return torch.stack([wp_n, wp_e], -1)


class LawnmowerPolicy(_LaneFollower):
    """The paper's LMA: every UAV sweeps north from its own start lane, one sweep, no coordination."""

    def reset(self, obs: SearchObs) -> None:
        g = obs.grid
        west, east = self._edges(obs)
        pos = obs.pos_m
        cell = torch.floor(pos[..., 0] / g.cell_m)
        self.lane_n = ((cell + 0.5) * g.cell_m).clamp(west, east)  # lane through the start cell
        self.dir_e = torch.ones_like(self.lane_n)  # first leg east
        self.last_n = torch.full_like(self.lane_n, east)
        self.turn_e = pos[..., 1].clone()
        # Start sweeping where it is: the first leg is the rest of its own lane.
        self.phase = torch.full(self.lane_n.shape, TURN, dtype=torch.long)


class PartitionedLawnmowerPolicy(_LaneFollower):
    """Area split into ``fleet_size`` horizontal strips; UAV i sweeps strip i from its nearer south corner.

    Strips of UAVs out of the mission (``SearchObs.out_of_mission``) are shared out among the others in
    order (the k-th out strip to the k-th UAV still in, round robin), so every UAV works them out alike
    from what it hears. A UAV done with its own strip sweeps its adopted ones, from the first lane its
    fused map has not yet seen (lanes the lost UAV or a neighbour already swept are skipped)."""

    def reset(self, obs: SearchObs) -> None:
        self.adopted: set[int] = set()
        g = obs.grid
        west, east = self._edges(obs)
        strip_m = g.size_m / obs.fleet_size
        lo = obs.uav_index.float() * strip_m
        half_fp = g.footprint_m / 2.0
        self.lane_n = lo + half_fp
        one_agent = obs.pos_m.shape[:2] == (1, 1)
        if one_agent:  # an onboard agent (restarted, say): from the first lane its fused map has not seen
            top = float(lo[0, 0]) + strip_m - half_fp
            first = min(self._first_unseen(obs, float(self.lane_n[0, 0]), top), top)
            self.lane_n = torch.full_like(self.lane_n, first)
        self.last_n = (lo + strip_m - half_fp).clamp_min(self.lane_n)
        nearer_west = obs.pos_m[..., 1] < g.size_m / 2.0
        self.dir_e = torch.where(nearer_west, torch.ones_like(lo), -torch.ones_like(lo))
        self.turn_e = torch.where(nearer_west, torch.full_like(lo, west), torch.full_like(lo, east))
        self.phase = torch.full(lo.shape, TRANSIT, dtype=torch.long)

    def act(self, obs: SearchObs) -> torch.Tensor:
        if obs.out_of_mission and bool((self.phase == DONE).all()) and obs.pos_m.shape[:2] == (1, 1):
            self._adopt(obs)
        return super().act(obs)

    @staticmethod
    def _first_unseen(obs: SearchObs, lo: float, hi: float) -> float:
        """The first lane centre from ``lo`` (north, one footprint apart) whose cells the fused map has not
        mostly seen; past ``hi`` if every lane up to it has been swept."""
        g = obs.grid
        half_fp = g.footprint_m / 2.0
        seen = ((obs.n_pos[0, 0] + obs.n_neg[0, 0]) > 0).float()
        lane = lo
        while lane <= hi + 1e-6:
            r0 = int(max(0.0, (lane - half_fp) / g.cell_m))
            r1 = int(min(seen.shape[0], round((lane + half_fp) / g.cell_m)))
            if r1 <= r0 or seen[r0:r1].mean() < 0.9:
                break
            lane += g.footprint_m
        return lane

    def _adopt(self, obs: SearchObs) -> None:
        """Done with its strip (one UAV, an onboard agent): take the next unswept strip given to it."""
        me = int(obs.uav_index[0, 0])
        out = sorted(set(obs.out_of_mission) - {me})
        active = [i for i in range(obs.fleet_size) if i not in out]
        mine = [
            j for k, j in enumerate(out) if active and active[k % len(active)] == me and j not in self.adopted
        ]
        g = obs.grid
        strip_m = g.size_m / obs.fleet_size
        half_fp = g.footprint_m / 2.0
        for j in mine:
            self.adopted.add(j)
            lo, hi = j * strip_m + half_fp, (j + 1) * strip_m - half_fp
            lane = self._first_unseen(obs, lo, hi)
            if lane > hi + 1e-6:
                continue  # already swept: nothing left of that strip
            west, east = self._edges(obs)
            nearer_west = float(obs.pos_m[0, 0, 1]) < g.size_m / 2.0
            self.lane_n = torch.full_like(self.lane_n, lane)
            self.last_n = torch.full_like(self.last_n, max(lane, hi))
            self.dir_e = torch.full_like(self.dir_e, 1.0 if nearer_west else -1.0)
            self.turn_e = torch.full_like(self.turn_e, west if nearer_west else east)
            self.phase = torch.full_like(self.phase, TRANSIT)
            return
