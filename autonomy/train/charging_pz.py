"""A thin PettingZoo ``ParallelEnv`` over one world of :class:`ChargingEnv` (agents ``usv_0`` .. ``usv_{N-1}``).

For conformance and seed-determinism tests (``pettingzoo.test.parallel_api_test``) and for outside tools;
training uses the batched env directly. Observations are Eq. (30) (float32 ``[OBS_DIM]``), actions Eq. (31)
(``Box(-1, 1, (2,))``), ``state()`` the concatenated observations (the centralised critic's x).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv

from seasar.autonomy.train.charging_env import ChargingEnv, ChargingEnvConfig


class ChargingParallelEnv(ParallelEnv):
    metadata = {"name": "seasar_charging_v0", "render_modes": []}

    def __init__(self, cfg: ChargingEnvConfig | None = None) -> None:
        cfg = dataclasses.replace(cfg or ChargingEnvConfig(), n_envs=1)
        self.env = ChargingEnv(cfg)
        self.possible_agents = [f"usv_{i}" for i in range(cfg.n_usvs)]
        self.agents: list[str] = []
        self.render_mode = None
        self._obs: torch.Tensor | None = None
        lim = np.float32(10.0)
        self.state_space = spaces.Box(-lim, lim, (cfg.n_usvs * self.env.obs_dim,), dtype=np.float32)

    @functools.cache  # noqa: B019 - PettingZoo's own idiom; spaces must be identical objects
    def observation_space(self, agent: str) -> spaces.Box:
        return spaces.Box(np.float32(-10.0), np.float32(10.0), (self.env.obs_dim,), dtype=np.float32)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        return spaces.Box(np.float32(-1.0), np.float32(1.0), (self.env.act_dim,), dtype=np.float32)

    def _obs_dict(self) -> dict[str, np.ndarray]:
        o = self._obs[0].numpy().astype(np.float32)
        return {a: o[i] for i, a in enumerate(self.possible_agents)}

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is None:
            seed = int(torch.randint(0, 2**31 - 1, (1,), generator=self.env.gen))
        self._obs = self.env.reset(seed=seed)
        self.agents = list(self.possible_agents)
        return self._obs_dict(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, np.ndarray]):
        act = torch.zeros(1, len(self.possible_agents), self.env.act_dim)
        for i, a in enumerate(self.possible_agents):
            if a in actions:
                act[0, i] = torch.as_tensor(np.asarray(actions[a], dtype=np.float32))
        self._obs, rew, done, _ = self.env.step(act)
        trunc = bool(done[0])
        obs = self._obs_dict()
        rewards = {a: float(rew[0, i]) for i, a in enumerate(self.possible_agents)}
        terms = {a: False for a in self.possible_agents}
        truncs = {a: trunc for a in self.possible_agents}
        infos = {a: {} for a in self.possible_agents}
        if trunc:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        return self._obs[0].reshape(-1).numpy().astype(np.float32)
