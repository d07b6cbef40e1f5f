"""A thin PettingZoo ``ParallelEnv`` over one :class:`SearchEnv` (E = 1), so PettingZoo's tests run on it.

Agents ``uav_0 .. uav_{M-1}``; observations are the ACS feature vectors (Eq. (16), float32), actions the
discrete headings; rewards Eq. (21). Episodes end by the step limit (``truncations`` true at step T).
``state()`` is every agent's observation concatenated, for centralised critics.
"""

from __future__ import annotations

import functools

import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv

from seasar.autonomy.train.search_env import SearchEnv, SearchEnvConfig


class SearchParallelEnv(ParallelEnv):
    metadata = {"name": "seasar_search_v0", "render_modes": []}

    def __init__(self, cfg: SearchEnvConfig | None = None, seed: int = 0) -> None:
        self.env = SearchEnv(cfg or SearchEnvConfig(), n_envs=1, seed=seed)
        self.possible_agents = [f"uav_{i}" for i in range(self.env.M)]
        self.agents: list[str] = []
        self._next_seed = seed
        self._feat = torch.zeros((1, self.env.M, self.env.obs_dim))
        self.render_mode = None

    @functools.cache  # noqa: B019 - one space object per agent, as PettingZoo asks
    def observation_space(self, agent: str) -> spaces.Box:
        return spaces.Box(low=-1.0, high=np.inf, shape=(self.env.obs_dim,), dtype=np.float32)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Discrete:
        return spaces.Discrete(self.env.n_actions)

    def _obs(self) -> dict[str, np.ndarray]:
        f = self._feat[0].numpy().astype(np.float32)
        return {a: f[i].copy() for i, a in enumerate(self.possible_agents) if a in self.agents}

    def reset(self, seed: int | None = None, options: dict | None = None):  # noqa: ANN201 - PettingZoo API
        if seed is None:
            seed = self._next_seed
        self._next_seed = seed + 1
        self.agents = list(self.possible_agents)
        self._feat = self.env.features(self.env.reset(seed=seed))
        return self._obs(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, int]):  # noqa: ANN201 - PettingZoo API
        act = torch.tensor([[int(actions.get(a, 0)) for a in self.possible_agents]], dtype=torch.long)
        obs, rew, done, info = self.env.step(action=act)
        self._feat = self.env.features(obs)
        cov = float(info["coverage"][0])
        rewards = {a: float(rew[0, i]) for i, a in enumerate(self.possible_agents) if a in self.agents}
        observations = self._obs()
        terminations = {a: False for a in self.agents}
        truncations = {a: bool(done) for a in self.agents}
        infos = {a: {"coverage": cov} for a in self.agents}
        if done:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        return self._feat[0].reshape(-1).numpy().astype(np.float32)

    def render(self) -> None:
        return None

    def close(self) -> None:
        pass
