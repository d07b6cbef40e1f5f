"""Pieces every trainer shares: seeding, soft target updates, a tensor replay buffer (the networks are
:mod:`seasar.autonomy.nets`, which the onboard policies load too).

Kept deliberately small; each algorithm (``maac.py``, ``maddpg.py``) reads top to bottom on its own and
imports only these.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn


def seed_everything(seed: int) -> torch.Generator:
    """Seed python, numpy and torch; return a torch Generator for explicit sampling."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    g = torch.Generator()
    g.manual_seed(seed)
    return g


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """Eq. (40) / Algorithm 1 line 21: theta' <- tau theta + (1 - tau) theta'."""
    for t, s in zip(target.parameters(), source.parameters(), strict=True):
        t.mul_(1.0 - tau).add_(s, alpha=tau)


@dataclass
class Batch:
    obs: torch.Tensor  # [S, M, obs_dim]
    act: torch.Tensor  # [S, M, act_dim]
    rew: torch.Tensor  # [S, M]
    next_obs: torch.Tensor  # [S, M, obs_dim]
    done: torch.Tensor  # [S]
    state: torch.Tensor | None = None  # [S, state_dim] (optional global state for centralised critics)
    next_state: torch.Tensor | None = None


class ReplayBuffer:
    """A circular buffer of multi-agent transitions stored as preallocated tensors.

    ``add`` takes a batch of transitions from parallel environments at once (leading dimension E).
    """

    def __init__(
        self,
        capacity: int,
        n_agents: int,
        obs_dim: int,
        act_dim: int,
        state_dim: int = 0,
        obs_dtype: torch.dtype = torch.float32,
    ) -> None:
        """``obs_dtype`` (e.g. ``torch.float16``) stores observations compactly; ``sample`` returns float32."""
        self.capacity = int(capacity)
        self.obs = torch.zeros((capacity, n_agents, obs_dim), dtype=obs_dtype)
        self.act = torch.zeros((capacity, n_agents, act_dim))
        self.rew = torch.zeros((capacity, n_agents))
        self.next_obs = torch.zeros((capacity, n_agents, obs_dim), dtype=obs_dtype)
        self.done = torch.zeros((capacity,))
        self.state = torch.zeros((capacity, state_dim)) if state_dim else None
        self.next_state = torch.zeros((capacity, state_dim)) if state_dim else None
        self.ptr = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: torch.Tensor,
        act: torch.Tensor,
        rew: torch.Tensor,
        next_obs: torch.Tensor,
        done: torch.Tensor,
        state: torch.Tensor | None = None,
        next_state: torch.Tensor | None = None,
    ) -> None:
        """Store E transitions: ``obs [E, M, obs_dim]``, ``act [E, M, act_dim]``, ``rew [E, M]``, ``done [E]``."""
        e = obs.shape[0]
        idx = (torch.arange(e) + self.ptr) % self.capacity
        self.obs[idx] = obs.to(self.obs.dtype)
        self.act[idx] = act
        self.rew[idx] = rew
        self.next_obs[idx] = next_obs.to(self.next_obs.dtype)
        self.done[idx] = done.float()
        if self.state is not None and state is not None and next_state is not None:
            self.state[idx] = state
            self.next_state[idx] = next_state
        self.ptr = int((self.ptr + e) % self.capacity)
        self.size = int(min(self.size + e, self.capacity))

    def sample(self, n: int, generator: torch.Generator | None = None) -> Batch:
        idx = torch.randint(0, self.size, (n,), generator=generator)
        return Batch(
            obs=self.obs[idx].float(),
            act=self.act[idx],
            rew=self.rew[idx],
            next_obs=self.next_obs[idx].float(),
            done=self.done[idx],
            state=None if self.state is None else self.state[idx],
            next_state=None if self.next_state is None else self.next_state[idx],
        )
