"""IDDPG: independent DDPG learners, the paper's weak baseline in Fig. 7 [44].

Each agent learns from its own observation and action only (no centralised critic): the same
:class:`autonomy.train.maddpg.MADDPG` machinery with ``independent=True``, so the two differ in exactly the
information the critic gets (Eq. (38) with Q(o_i, a_i) instead of Q(x, a_1..a_N)).
"""

from __future__ import annotations

import dataclasses

import torch

from seasar.autonomy.train.maddpg import MADDPG, MADDPGConfig


def make_iddpg(
    n_agents: int,
    obs_dim: int,
    act_dim: int,
    cfg: MADDPGConfig | None = None,
    generator: torch.Generator | None = None,
) -> MADDPG:
    """An IDDPG learner: ``cfg`` with ``independent=True`` (all other settings unchanged)."""
    cfg = dataclasses.replace(cfg or MADDPGConfig(), independent=True)
    return MADDPG(n_agents, obs_dim, act_dim, cfg, generator=generator)
