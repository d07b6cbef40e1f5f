"""Batched search on a SAR case: E environments of M UAVs looking for survivors that drift from a datum.

The drift and the map are the SITL's own code: the survivors are :func:`seasar.sitl.sar.draw_survivors`
drifted by :func:`seasar.sitl.sar.drift` under the case's true fields; the planners' picture is a
:class:`seasar.autonomy.driftmap.ParticleCloud` with one group of particles per environment (each
environment is a run of its own seed: its own forecast, its own particles); a look adds to the counts of
the particles in its cells by :class:`seasar.autonomy.driftmap.DriftMap`'s rule (n(+) where theta = 1,
n(-) where 0).

One decision step = one waypoint per UAV, flown as in the static env (:func:`seasar.autonomy.search.features.move`:
straight, at most ``step_m``, a camera frame every cell flown). A frame reports theta per cell by the d/f
model (theta = 1 with probability d where a survivor is, f elsewhere); a survivor in a cell a frame
reports with theta = 1 is *found* (the SITL's ground-truth detection). The fleet shares one map here
(every look reaches every UAV at once); the SITL's agents fuse looks over R_CM with exact look-set union,
so the two agree when the UAVs stay within range of each other, which a search about one datum mostly does.
Within a step the particles are taken at the step's end (they move at most ~20 m in a 45 s step).

Per step the env reports, per environment: the expected POS of the looks so far (``1 - mean (1 - d)^n``
over its particles), the fraction of survivors found, and each survivor's time of detection. The reward of
each UAV is the fleet's POS gain of the step shared evenly (a placeholder for the learned search's reward).

Seeded: ``reset(seed)`` gives environment ``e`` the run seed ``seed + e`` (its forecast, particles,
survivors and UAV starts); the sensor noise comes from one ``torch.Generator`` seeded by ``seed``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from seasar.autonomy.driftmap import CloudSpec, ParticleCloud
from seasar.autonomy.search.base import SarView, SearchObs, search_grid
from seasar.autonomy.search.features import look_cells, move
from seasar.sitl.configlib import documented
from seasar.sitl.sar import Drifters, draw_survivors, drift
from seasar.sitl.scenario import load_scenario

_SURVIVOR_SALT = 0x5A7
_START_SALT = 0x57A


@dataclass(frozen=True)
class DriftEnvConfig:
    """The drift search env around a scenario with a ``[sar]`` table."""

    scenario: str = documented("drift-piw", "Scenario name or TOML path with a [sar] case")
    episode_s: float = documented(4 * 3600.0, "Length of an episode [s of simulated time]")
    particles: int = documented(2000, "Particles per environment (the SITL agents use the case's own count)")


class DriftSearchEnv:
    """E environments of M UAVs on one SAR case (see the module docstring); CPU tensors."""

    def __init__(self, cfg: DriftEnvConfig = DriftEnvConfig(), n_envs: int = 16, seed: int = 0) -> None:
        self.cfg = cfg
        self.sc = load_scenario(cfg.scenario)
        if self.sc.sar is None:
            raise ValueError(f"scenario {cfg.scenario!r} has no [sar] case")
        self.case = self.sc.sar
        self.grid = search_grid(self.sc)
        self.E, self.M, self.H = int(n_envs), self.sc.fleet.uavs, self.grid.n_cells
        self.steps = int(math.ceil(cfg.episode_s / self.grid.step_s))
        m = self.M
        self._others = torch.tensor(
            [[j for j in range(m) if j != i] for i in range(m)], dtype=torch.long
        ).reshape(m, max(m - 1, 0))
        self.gen = torch.Generator()
        self.seed = seed
        self.reset(seed)

    # ------------------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, starts_m: np.ndarray | None = None) -> SearchObs:
        """New episodes (environment ``e`` the run of seed ``seed + e``); ``starts_m [E, M, 2]`` puts the UAVs
        where a SITL run's started (to fly the same episode), instead of the seed's own starts."""
        if seed is not None:
            self.seed = seed
        self.gen.manual_seed(self.seed)
        E, M, H, g, case = self.E, self.M, self.H, self.grid, self.case
        seeds = tuple(self.seed + e for e in range(E))
        horizon = self.steps * g.step_s
        self.cloud = ParticleCloud(CloudSpec(case, g.size_m, seeds, self.cfg.particles, horizon))
        self.P = self.cfg.particles
        self.n_pos = torch.zeros((E, self.P), dtype=torch.int32)  # per particle, as DriftMap keeps them
        self.n_neg = torch.zeros((E, self.P), dtype=torch.int32)
        self._miss = torch.ones((E, self.P), dtype=torch.float64)  # (1 - d)^(looks), for the expected POS
        # the posterior weights of the particles no look saw positive (0 for those it did), up to a factor
        self._w_unfound = torch.ones((E, self.P), dtype=torch.float32)
        self._pos_buf = torch.zeros((E, H * H + 1), dtype=torch.int32)  # scratch: a step's looks per cell
        self._poc_buf = torch.zeros((E, H * H + 1), dtype=torch.float32)
        self._log_down = math.log((1.0 - g.detect_p) / (1.0 - g.false_p))
        self.cell_pos = torch.zeros((E, H, H), dtype=torch.int32)  # the fleet's per-cell count maps
        self.cell_neg = torch.zeros((E, H, H), dtype=torch.int32)
        # survivors and UAV starts: per environment, from its run seed
        surv, starts = [], []
        margin = min(500.0, g.size_m / 10.0)
        for s in seeds:
            surv.append(
                draw_survivors(case, np.random.default_rng(np.random.SeedSequence([s, _SURVIVOR_SALT])))
            )
            starts.append(np.random.default_rng(np.random.SeedSequence([s, _START_SALT])).uniform(
                margin, g.size_m - margin, size=(M, 2)))  # fmt: skip
        from seasar.sitl.models.leeway import LeewayObjects

        self.S = case.survivors
        self.survivors = Drifters(
            np.concatenate([d.pos_m for d in surv]),
            LeewayObjects.concatenate([d.objs for d in surv]),
        )  # fmt: skip
        self._drift_rng = np.random.default_rng(np.random.SeedSequence([self.seed, _SURVIVOR_SALT, E]))
        size = g.size_m
        self.wind, self.current = case.wind.build(size), case.current.build(size)
        drift(self.survivors, self.wind, self.current, -case.distress_age_s, 0.0, case.drift_step_s,
              self._drift_rng, case.jibe_per_hour)  # fmt: skip
        self.start_m = np.stack(starts) if starts_m is None else np.asarray(starts_m, float).reshape(E, M, 2)
        self.pos_m = torch.from_numpy(self.start_m.astype(np.float32))
        self.found_s = torch.full((E, self.S), float("nan"))
        self.t = 0
        self.t_s = 0.0
        self.pos_expected = torch.zeros(E)
        return self.observe()

    # ------------------------------------------------------------------------------------------------
    def _particle_cells(self) -> torch.Tensor:
        """Flat cell of every particle now, ``[E, P]`` (``H * H`` outside the area)."""
        n = self.H
        q = self.cloud.at(self.t_s) * np.float32(1.0 / self.grid.cell_m)  # [E P, 2] in cells
        qn, qe = q[:, 0], q[:, 1]
        inside = (qn >= 0.0) & (qn < n) & (qe >= 0.0) & (qe < n)  # (not .all(-1): slow on a 2-axis)
        rc = q.astype(np.int64)  # truncation: the floor where inside
        flat = rc[:, 0] * n + rc[:, 1]
        flat[~inside] = n * n
        return torch.from_numpy(flat).view(self.E, self.P)

    def _survivor_cells(self) -> torch.Tensor:
        """Flat cell of every survivor now, ``[E, S]`` (-1 outside the area)."""
        rc = torch.from_numpy(np.floor(self.survivors.pos_m / self.grid.cell_m).astype(np.int64)).view(
            self.E, self.S, 2
        )
        inside = ((rc >= 0) & (rc < self.H)).all(-1)
        return torch.where(inside, rc[..., 0] * self.H + rc[..., 1], -1)

    def poc(self, cells: torch.Tensor | None = None) -> torch.Tensor:
        """Probability of containment of a survivor not yet detected, per cell now, ``[E, H, W]``
        (:meth:`seasar.autonomy.driftmap.DriftMap.poc`: the posterior weights of the particles no look saw
        with theta = 1, summed per cell, over their total)."""
        cells = self._particle_cells() if cells is None else cells
        grid = self._poc_buf.zero_().scatter_add_(1, cells, self._w_unfound)
        grid /= self._w_unfound.sum(1, keepdim=True).clamp_min(1e-30)
        return grid[:, :-1].reshape(self.E, self.H, self.H).clone()

    def observe(self, cells: torch.Tensor | None = None) -> SearchObs:
        """The fleet's observation now (``cells``: the particles' cells now, when the caller has them)."""
        E, M, H, g = self.E, self.M, self.H, self.grid
        pos = self.pos_m
        others = self._others  # [M, M-1]
        peers = pos[:, others]  # [E, M, M-1, 2]
        dist2 = ((peers - pos[:, :, None, :]) ** 2).sum(-1)  # [E, M, M-1]
        datum, vel, radius = self.cloud.datum(self.t_s)
        return SearchObs(
            pos_m=pos.clone(),
            n_pos=self.cell_pos[:, None].expand(E, M, H, H),
            n_neg=self.cell_neg[:, None].expand(E, M, H, H),
            peers_pos_m=peers,
            peers_valid=dist2 <= g.r_cm_m**2,
            energy_used_wh=torch.zeros((E, M)),
            uav_index=torch.arange(M)[None, :].expand(E, M),
            fleet_size=M,
            step=self.t,
            grid=g,
            poc=self.poc(cells)[:, None].expand(E, M, H, H),
            sar=SarView(
                torch.from_numpy(datum).float(),
                torch.from_numpy(vel).float(),
                torch.from_numpy(radius).float(),
                self.t_s,
            ),  # fmt: skip
        )

    # ------------------------------------------------------------------------------------------------
    def step(
        self, waypoints_m: torch.Tensor
    ) -> tuple[SearchObs, torch.Tensor, bool, dict[str, torch.Tensor]]:
        """Fly every UAV towards its waypoint ``[E, M, 2]`` for one decision step."""
        E, M, H, g, case = self.E, self.M, self.H, self.grid, self.case
        b = E * M
        new_pos, frames, _ = move(self.pos_m.reshape(b, 2), waypoints_m.reshape(b, 2).to(self.pos_m), g)
        self.pos_m = new_pos.reshape(E, M, 2)
        t0, self.t_s = self.t_s, self.t_s + g.step_s
        drift(self.survivors, self.wind, self.current, t0, self.t_s, case.drift_step_s, self._drift_rng,
              case.jibe_per_hour)  # fmt: skip
        idx, valid = look_cells(frames, g)  # [B, L, 2]
        flat = (idx[..., 0] * H + idx[..., 1]).reshape(E, -1)  # [E, M*L]
        valid = valid.reshape(E, -1)
        sc = self._survivor_cells()  # [E, S]
        present = (flat[:, :, None] == sc[:, None, :]) & valid[:, :, None]  # [E, ML, S]
        u = torch.rand(flat.shape, generator=self.gen)
        theta = torch.where(present.any(-1), u < g.detect_p, u < g.false_p) & valid
        neg = ~theta & valid
        # survivors found: a look with theta = 1 at its cell
        hit = (present & theta[:, :, None]).any(1)  # [E, S]
        self.found_s = torch.where(
            hit & self.found_s.isnan(), torch.full_like(self.found_s, self.t_s), self.found_s
        )
        # the step's looks per cell, packed: N(+) in the low 16 bits, N(-) above (one gather for both);
        # the buffer is all zeros between steps (only the looked cells are set, and reset after)
        where = torch.where(valid, flat, H * H)
        packed = self._pos_buf
        packed.scatter_add_(1, where, theta.int() + (neg.int() << 16))
        packed[:, -1] = 0
        self.cell_pos.view(E, -1).scatter_add_(1, torch.where(theta, flat, 0), theta.int())
        self.cell_neg.view(E, -1).scatter_add_(1, torch.where(neg, flat, 0), neg.int())
        cells = self._particle_cells()  # [E, P]
        add = packed.gather(1, cells).view(-1)
        packed.scatter_(1, where, 0)
        at = add.nonzero()[:, 0]  # the particles a look came to this step (a few in a hundred)
        a_pos, a_neg = add[at] & 0xFFFF, add[at] >> 16
        self.n_pos.view(-1)[at] += a_pos
        self.n_neg.view(-1)[at] += a_neg
        # the chance each particle was missed so far, (1 - d)^n; the undetected weights: a positive look
        # leaves none, a negative one the factor (1 - d) / (1 - f)
        self._miss.view(-1)[at] *= torch.pow(1.0 - g.detect_p, (a_pos + a_neg).double())
        wu = self._w_unfound.view(-1)
        wu[at] = torch.where(a_pos == 0, wu[at] * torch.exp(a_neg.float() * self._log_down), 0.0)
        mx = self._w_unfound.amax(1, keepdim=True)  # renormalised long before float32 could underflow
        low = (mx[:, 0] < 1e-20) & (mx[:, 0] > 0)
        if bool(low.any()):
            self._w_unfound[low] /= mx[low]
        pos_now = (1.0 - self._miss.mean(1)).float()
        reward = ((pos_now - self.pos_expected) / M)[:, None].expand(E, M).clone()
        self.pos_expected = pos_now
        self.t += 1
        done = self.t >= self.steps
        info = {
            "pos": pos_now,
            "found": (~self.found_s.isnan()).float().mean(1),
            "t_s": torch.tensor(self.t_s),
        }
        return self.observe(cells), reward, done, info
