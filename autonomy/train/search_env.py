"""Batched multi-UAV search environment for ACS (Section 4.2.1): E environments x M UAVs as torch tensors.

Built only on the project's models: flight energy ``sitl.models.uav_energy_step_wh`` (Eq. (10)), the camera
``footprint_cells`` / ``observe`` (Eq. (1)), and the count maps of ``autonomy.probmap`` (scatter, Eq. (13)
fusion among ``neighbours`` within R_CM, Eq. (14) probability, coverage). The move and frame geometry is
``autonomy.search.features.move``, shared with the policies.

One decision step = one waypoint per UAV: the UAV flies straight towards it at cruise speed for
``step_m`` metres at most (``step_s = step_m / v`` seconds, 45 s at 500 m and 40 km/h), taking one camera
frame every ``cell_m`` flown (the SITL's distance trigger), then hovers out the rest of the step if the
move was shorter. Then every UAV fuses its counts with the UAVs within ``r_cm_m`` (one exchange of
Eq. (13)), and the rewards Eqs. (18)-(21) are paid. Episodes last ``episode_steps`` (300) steps, all
environments in lockstep.

Actions: discrete headings (``action [E, M]`` long, heading k at k * 360 / A degrees clockwise from north,
full step length) for the learners, or waypoints ``[E, M, 2]`` for the classical policies (the same move).

Rewards per UAV (Eq. (21)): ``beta1 * R_search + beta2 * R_cover + R_p`` with

* Eq. (18) ``R_search = lambda * #cells in this UAV's view whose fleet-map P crossed epsilon this step``;
* Eq. (19) ``R_cover = -kappa * N_visit``, ``N_visit`` = the step's look budget spent on nothing new: the
  ``(2 half + 1) * frames`` cells a straight full move can add, minus the distinct cells it added to the
  fleet's coverage (cells already covered, outside the area, or overlapped);
* Eq. (20) ``R_p = collision_penalty`` if another UAV ends the step closer than ``d_min_m``.

Seeded and deterministic: ``reset(seed)`` reseeds the one ``torch.Generator`` the environment draws from
(targets, start positions, sensor noise, in that order).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from autonomy.probmap import coverage, fuse_counts, neighbours, probability, scatter_observations
from autonomy.search import SearchGrid, SearchObs, SearchPolicy
from autonomy.search.features import acs_features, feature_dim, first_occurrence, look_cells, move
from sitl.configlib import documented as _f
from sitl.models import footprint_half_cells, observe, uav_energy_step_wh
from sitl.scenario import Scenario, load_scenario


@dataclass(frozen=True)
class SearchEnvConfig:
    """The search MDP around the scenario (docs/assumptions.md, "ACS search")."""

    scenario: str = _f("paper", "Scenario name or TOML path (area, grid, fleet, camera, UAV, targets)")
    episode_steps: int = _f(300, "Decision steps per episode (Section 5.1)")
    step_m: float = _f(500.0, "Longest move per decision step [m]; the step lasts step_m / cruise speed")
    r_cm_m: float = _f(3000.0, "UAV communication range R_CM for map fusion and peer positions [m]")
    n_headings: int = _f(8, "Discrete headings of the action space (full-length moves)")
    d_min_m: float = _f(3.0, "Safe distance D_min between UAVs of Eq. (20) [m] (Table 1)")
    collision_penalty: float = _f(-10.0, "R_p of Eq. (20) when closer than D_min")
    epsilon: float = _f(0.95, "Threshold epsilon on P for a marked target, Eq. (18)")
    lam: float = _f(1.0, "lambda of Eq. (18), reward per newly marked cell")
    kappa: float = _f(
        1.0 / 15.0, "kappa of Eq. (19), penalty per wasted look (1/15: one full step wasted = -1)"
    )
    beta1: float = _f(1.0, "beta_1 of Eq. (21), weight of R_search")
    beta2: float = _f(1.0, "beta_2 of Eq. (21), weight of R_cover")


def make_grid(sc: Scenario, cfg: SearchEnvConfig) -> SearchGrid:
    """The ``SearchGrid`` of a scenario under an env config (also what the onboard agents use)."""
    return SearchGrid(
        size_m=sc.area.grid.size_m,
        cell_m=sc.area.grid.cell_m,
        n_cells=sc.n_cells,
        half_cells=footprint_half_cells(sc.footprint_m, sc.area.grid.cell_m),
        step_m=cfg.step_m,
        step_s=cfg.step_m / sc.uav.cruise_speed_m_s,
        r_cm_m=cfg.r_cm_m,
        detect_p=sc.camera.detect_p,
        false_p=sc.camera.false_p,
        episode_steps=cfg.episode_steps,
        n_headings=cfg.n_headings,
    )


class SearchEnv:
    """E environments of M UAVs. See the module docstring for the MDP; all tensors on the CPU."""

    def __init__(self, cfg: SearchEnvConfig = SearchEnvConfig(), n_envs: int = 64, seed: int = 0) -> None:
        self.cfg = cfg
        self.sc = load_scenario(cfg.scenario)
        self.grid = make_grid(self.sc, cfg)
        self.E, self.M = int(n_envs), self.sc.fleet.uavs
        self.H = self.grid.n_cells
        self.obs_dim = feature_dim(self.M)
        self.n_actions = cfg.n_headings
        self.heads = self.grid.headings()  # [A, 2]
        self.look_budget = (2 * self.grid.half_cells + 1) * self.grid.frames_per_step
        uav = self.sc.uav
        v = torch.tensor([uav.cruise_speed_m_s])
        one = torch.ones(1)
        self._e_fly_wh = float(uav_energy_step_wh(v, one, self.grid.step_s, uav)[0])  # full step at cruise
        self._e_hover_wh = float(
            uav_energy_step_wh(v * 0, one, self.grid.step_s, uav)[0]
        )  # full step hovering
        m = self.M
        self._others = torch.tensor(
            [[j for j in range(m) if j != i] for i in range(m)], dtype=torch.long
        ).reshape(m, max(m - 1, 0))
        self.gen = torch.Generator()
        self.seed = seed
        self.gen.manual_seed(seed)
        self.t = 0

    # ------------------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> SearchObs:
        """New episodes in all E environments; returns the first observation (after the launch frame)."""
        if seed is not None:
            self.seed = seed
            self.gen.manual_seed(seed)
        E, M, H = self.E, self.M, self.H
        size = self.grid.size_m
        margin = min(500.0, size / 10.0)
        tc = self.sc.targets
        # Targets as in the SITL world: uniform, or Gaussian clusters around centres in the middle 60 %.
        if tc.count == 0:
            tgt = torch.zeros((E, 0, 2))
        elif tc.layout == "uniform":
            tgt = margin + (size - 2 * margin) * torch.rand((E, tc.count, 2), generator=self.gen)
        else:
            centres = size * (0.2 + 0.6 * torch.rand((E, tc.clusters, 2), generator=self.gen))
            which = torch.randint(0, tc.clusters, (E, tc.count), generator=self.gen)
            noise = tc.cluster_sigma_m * torch.randn((E, tc.count, 2), generator=self.gen)
            tgt = (centres.gather(1, which[..., None].expand(-1, -1, 2)) + noise).clamp(margin, size - margin)
        self.targets_m = tgt  # [E, T, 2]
        cells = torch.floor(tgt / self.grid.cell_m).long().clamp(0, H - 1)
        self.target_map = torch.zeros((E, H * H), dtype=torch.bool)  # ground truth, [E, H*W]
        if tc.count:
            self.target_map.scatter_(1, cells[..., 0] * H + cells[..., 1], True)
        self.pos_m = margin + (size - 2 * margin) * torch.rand((E, M, 2), generator=self.gen)  # [E, M, 2]
        self.energy_used_wh = torch.zeros((E, M))
        self.n_pos = torch.zeros((E, M, H, H), dtype=torch.int16)
        self.n_neg = torch.zeros((E, M, H, H), dtype=torch.int16)
        self.g_pos = torch.zeros((E, H, H), dtype=torch.int16)  # fleet map: every look by every UAV
        self.g_neg = torch.zeros((E, H, H), dtype=torch.int16)
        self.t = 0
        frames = self.pos_m.reshape(E * M, 1, 2)
        self._look(frames)
        self._fuse()
        return self.observe()

    def observe(self) -> SearchObs:
        """The current ``SearchObs`` (views of the env's tensors; do not modify)."""
        adj = self.adj
        others = self._others
        peers_pos = self.pos_m[:, others]  # [E, M, M-1, 2]
        peers_valid = adj[:, torch.arange(self.M)[:, None], others]  # [E, M, M-1]
        return SearchObs(
            pos_m=self.pos_m,
            n_pos=self.n_pos,
            n_neg=self.n_neg,
            peers_pos_m=peers_pos,
            peers_valid=peers_valid,
            energy_used_wh=self.energy_used_wh,
            uav_index=torch.arange(self.M).expand(self.E, self.M),
            fleet_size=self.M,
            step=self.t,
            grid=self.grid,
        )

    def features(self, obs: SearchObs | None = None) -> torch.Tensor:
        """Observation vectors Eq. (16) ``[E, M, obs_dim]`` (``autonomy.search.features.acs_features``)."""
        return acs_features(self.observe() if obs is None else obs)

    STATE_BLOCKS = 10  # the global state's coverage summary: 10 x 10 blocks of 1 km

    @property
    def state_dim(self) -> int:
        return 3 * self.M + 1 + self.STATE_BLOCKS**2

    def state(self) -> torch.Tensor:
        """Global state ``[E, state_dim]`` for centralised critics (Eq. (15), s = {P_M, map, E_m}).

        Every UAV's position / size and energy used / 100 Wh, step / T, and the unseen fraction of the
        fleet map in 10 x 10 blocks.
        """
        E, M = self.E, self.M
        unseen = ((self.g_pos + self.g_neg) == 0).float()[:, None]  # [E, 1, H, W]
        k = -(-self.H // self.STATE_BLOCKS)
        blocks = torch.nn.functional.avg_pool2d(unseen, k, stride=k, ceil_mode=True).reshape(E, -1)
        return torch.cat(
            [
                self.pos_m.reshape(E, 2 * M) / self.grid.size_m,
                self.energy_used_wh / 100.0,
                torch.full((E, 1), self.t / self.cfg.episode_steps),
                blocks,
            ],
            -1,
        )

    def coverage(self) -> torch.Tensor:
        """Fleet coverage: fraction of cells seen by any UAV, ``[E]``."""
        return coverage(self.g_pos, self.g_neg)

    def fleet_probability(self) -> torch.Tensor:
        """Target probability of the fleet map (every look by every UAV), ``[E, H, W]``."""
        return probability(self.g_pos, self.g_neg, self.grid.detect_p, self.grid.false_p)

    # ------------------------------------------------------------------------------------------------
    def _look(self, frames_m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Take frames ``[E*M, F, 2]``; update own and fleet counts. Returns flat ids, valid, fleet counts before."""
        E, M, H = self.E, self.M, self.H
        B = E * M
        idx, valid = look_cells(frames_m, self.grid)  # [B, L, 2], [B, L]
        L = idx.shape[1]
        flat = idx[..., 0] * H + idx[..., 1]  # [B, L]
        flat_e = flat.reshape(E, M * L)
        present = self.target_map.gather(1, flat_e).reshape(B, L)
        u = torch.rand((B, L), generator=self.gen)
        theta = observe(present, u, self.grid.detect_p, self.grid.false_p)  # Eq. (1)
        before_p = self.g_pos.reshape(E, -1).gather(1, flat_e).reshape(B, L)
        before_n = self.g_neg.reshape(E, -1).gather(1, flat_e).reshape(B, L)
        n_pos, n_neg = scatter_observations(
            self.n_pos.reshape(B, H, H), self.n_neg.reshape(B, H, H), idx, valid, theta
        )
        self.n_pos, self.n_neg = n_pos.reshape(E, M, H, H), n_neg.reshape(E, M, H, H)
        self.g_pos, self.g_neg = scatter_observations(
            self.g_pos, self.g_neg, idx.reshape(E, M * L, 2), valid.reshape(E, M * L), theta.reshape(E, M * L)
        )
        return flat, valid, before_p, before_n

    def _fuse(self) -> None:
        self.adj = neighbours(self.pos_m, self.cfg.r_cm_m)  # [E, M, M]
        self.n_pos, self.n_neg = fuse_counts(self.n_pos, self.n_neg, self.adj)  # Eq. (13)

    def step(
        self, action: torch.Tensor | None = None, waypoints_m: torch.Tensor | None = None
    ) -> tuple[SearchObs, torch.Tensor, bool, dict[str, torch.Tensor]]:
        """Advance every environment one decision step.

        Give ``action [E, M]`` (heading indices) or ``waypoints_m [E, M, 2]``. Returns the new observation,
        rewards ``[E, M]``, whether the episodes ended (all E together) and ``info`` with ``coverage [E]``,
        ``new_cells [E, M]``, ``r_search``, ``r_cover``, ``r_p`` ``[E, M]``.
        """
        E, M = self.E, self.M
        B = E * M
        cfg = self.cfg
        pos = self.pos_m.reshape(B, 2)
        if waypoints_m is None:
            if action is None:
                raise ValueError("step needs action or waypoints_m")
            target = pos + self.grid.step_m * self.heads[action.reshape(B)]
        else:
            target = waypoints_m.reshape(B, 2).to(pos)
        new_pos, frames, dist = move(pos, target, self.grid)  # [B, 2], [B, F, 2], [B]
        frac_fly = (dist / self.grid.step_m).clamp(0.0, 1.0)
        self.energy_used_wh = self.energy_used_wh + (
            frac_fly * self._e_fly_wh + (1 - frac_fly) * self._e_hover_wh
        ).reshape(E, M)  # Eq. (10)
        self.pos_m = new_pos.reshape(E, M, 2)
        flat, valid, before_p, before_n = self._look(frames)
        self._fuse()
        self.t += 1

        # Eq. (19): looks that added nothing to the fleet's coverage.
        first = first_occurrence(flat, valid)  # [B, L]
        was_unseen = (before_p + before_n) == 0
        new_cells = (first & was_unseen).sum(-1).float()  # [B]
        n_visit = (self.look_budget - new_cells).clamp_min(0.0)
        r_cover = -cfg.kappa * n_visit
        # Eq. (18): cells in view whose fleet-map probability crossed epsilon this step.
        flat_e = flat.reshape(E, M * flat.shape[1])
        after_p = self.g_pos.reshape(E, -1).gather(1, flat_e).reshape(flat.shape)
        after_n = self.g_neg.reshape(E, -1).gather(1, flat_e).reshape(flat.shape)
        d, f = self.grid.detect_p, self.grid.false_p
        crossed = (probability(after_p, after_n, d, f) >= cfg.epsilon) & (
            probability(before_p, before_n, d, f) < cfg.epsilon
        )
        r_search = cfg.lam * (crossed & first).sum(-1).float()
        # Eq. (20): another UAV closer than D_min at the end of the step.
        dd = (self.pos_m[:, :, None, :] - self.pos_m[:, None, :, :]).norm(dim=-1)  # [E, M, M]
        dd = dd + torch.eye(M) * 1e9
        r_p = torch.where((dd < cfg.d_min_m).any(-1), cfg.collision_penalty, 0.0)  # [E, M]
        r_search, r_cover = r_search.reshape(E, M), r_cover.reshape(E, M)
        reward = cfg.beta1 * r_search + cfg.beta2 * r_cover + r_p  # Eq. (21)
        done = self.t >= cfg.episode_steps
        info = {
            "coverage": self.coverage(),
            "new_cells": new_cells.reshape(E, M),
            "r_search": r_search,
            "r_cover": r_cover,
            "r_p": r_p,
        }
        return self.observe(), reward, done, info


@torch.no_grad()
def evaluate_policy(policy: SearchPolicy, cfg: SearchEnvConfig, n_envs: int, seed: int) -> torch.Tensor:
    """Fleet coverage after every step of one episode in each of ``n_envs`` envs: ``[n_envs, T + 1]``.

    The same ``seed`` gives every policy the same targets, start positions and sensor noise stream.
    """
    env = SearchEnv(cfg, n_envs=n_envs, seed=seed)
    obs = env.reset(seed=seed)
    policy.reset(obs)
    curve = [env.coverage()]
    for _ in range(cfg.episode_steps):
        obs, _, _, info = env.step(waypoints_m=policy.act(obs))
        curve.append(info["coverage"])
    return torch.stack(curve, -1)


@torch.no_grad()
def evaluate_headings(
    choose: Callable[[torch.Tensor], torch.Tensor], cfg: SearchEnvConfig, n_envs: int, seed: int
) -> torch.Tensor:
    """As :func:`evaluate_policy` for a learner's ``features [E, M, F] -> headings [E, M]`` function."""
    env = SearchEnv(cfg, n_envs=n_envs, seed=seed)
    obs = env.reset(seed=seed)
    curve = [env.coverage()]
    for _ in range(cfg.episode_steps):
        obs, _, _, info = env.step(action=choose(env.features(obs)))
        curve.append(info["coverage"])
    return torch.stack(curve, -1)
