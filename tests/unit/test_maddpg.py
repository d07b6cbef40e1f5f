"""MADDPG / IDDPG (Eqs. (37)-(40)): shapes, the networks of Section 5.1, and learning a tiny task."""

from __future__ import annotations

import pytest
import torch

from autonomy.train.common import Batch, seed_everything
from autonomy.train.iddpg import make_iddpg
from autonomy.train.maddpg import MADDPG, MADDPGConfig

torch.set_num_threads(1)  # 2 shared cores: oversubscribed BLAS threads are far slower


def _bandit_batch(n: int, agents: int, obs_dim: int, act: torch.Tensor | None, g: torch.Generator) -> Batch:
    obs = torch.rand(n, agents, obs_dim, generator=g) * 2 - 1
    a = torch.rand(n, agents, 2, generator=g) * 2 - 1 if act is None else act
    rew = -((a - 0.5 * obs[..., :2]) ** 2).sum(-1)  # [n, agents]
    return Batch(obs=obs, act=a, rew=rew, next_obs=obs, done=torch.ones(n))


@pytest.mark.parametrize(("independent", "share"), [(False, True), (True, False)])
def test_learns_a_contextual_bandit(independent, share):
    g = seed_everything(0)
    cfg = MADDPGConfig(hidden=(32,), batch_size=128, share_params=share, independent=independent, action_l2=0.0,
                       actor_lr=3e-3, critic_lr=3e-3)
    agent = MADDPG(2, 3, 2, cfg, generator=g)
    test = _bandit_batch(512, 2, 3, None, g)
    err0 = ((agent.act(test.obs) - 0.5 * test.obs[..., :2]) ** 2).mean().item()
    for _ in range(250):
        agent.update(_bandit_batch(128, 2, 3, None, g))
    err = ((agent.act(test.obs) - 0.5 * test.obs[..., :2]) ** 2).mean().item()
    assert err < 0.3 * err0


def test_network_shapes_and_activations():
    agent = MADDPG(3, 5, 2, MADDPGConfig(hidden=(16,)))
    a = agent.act(torch.randn(7, 3, 5) * 100)
    assert a.shape == (7, 3, 2) and float(a.abs().max()) <= 1.0  # tanh output
    assert isinstance(agent.critics[0][-1], torch.nn.Linear)  # linear critic output
    assert isinstance(agent.critics[0][1], torch.nn.ReLU)  # ReLU hidden
    # centralised critic input: all observations + all actions + agent one-hot
    assert agent.critics[0][0].in_features == 3 * 5 + 3 * 2 + 3
    ind = make_iddpg(3, 5, 2, MADDPGConfig(hidden=(16,)))
    assert ind.cfg.independent and ind.critics[0][0].in_features == 5 + 2 + 3
    st = MADDPG(3, 5, 2, MADDPGConfig(hidden=(16,), share_params=False), state_dim=11)
    assert len(st.actors) == 3 and st.critics[0][0].in_features == 11 + 3 * 2


def test_global_state_is_used_when_given():
    g = seed_everything(1)
    agent = MADDPG(2, 4, 2, MADDPGConfig(hidden=(16,), batch_size=8), state_dim=6, generator=g)
    b = _bandit_batch(8, 2, 4, None, g)
    b.state, b.next_state = torch.randn(8, 6), torch.randn(8, 6)
    out = agent.update(b)
    assert set(out) == {"critic_loss", "actor_loss", "q"}


def test_soft_target_update_eq_40():
    agent = MADDPG(2, 3, 2, MADDPGConfig(hidden=(8,), tau=0.01, batch_size=4))
    before = [p.clone() for p in agent.critics_t.parameters()]
    g = seed_everything(2)
    agent.update(_bandit_batch(4, 2, 3, None, g))
    for b, t, s in zip(before, agent.critics_t.parameters(), agent.critics.parameters(), strict=True):
        assert torch.allclose(t, 0.99 * b + 0.01 * s, atol=1e-6)


def test_behaviour_clone_and_state_dict_roundtrip():
    g = seed_everything(3)
    agent = MADDPG(2, 3, 2, MADDPGConfig(hidden=(16,)), generator=g)
    obs = torch.rand(64, 2, 3, generator=g)
    tgt = torch.cat([obs[..., :1], -obs[..., 1:2]], -1) * 0.8
    assert agent.behaviour_clone(obs, tgt, 300) < 0.01
    other = MADDPG(2, 3, 2, MADDPGConfig(hidden=(16,)))
    other.load_state_dict(agent.state_dict())
    assert torch.equal(other.act(obs), agent.act(obs))


def test_td3_bc_term_pulls_the_actor_towards_the_demonstrator():
    """With bc_alpha > 0 the actor step adds (mu - a_demo)^2 to the normalised Q term: on a bandit whose
    optimum is 0.5 obs, a demonstrator at the optimum is reached faster than without it (same seed)."""

    def run(alpha: float) -> float:
        g = seed_everything(4)
        cfg = MADDPGConfig(hidden=(32,), batch_size=128, action_l2=0.0, actor_lr=3e-3, critic_lr=3e-3, bc_alpha=alpha)
        agent = MADDPG(2, 3, 2, cfg, generator=g)
        test = _bandit_batch(512, 2, 3, None, g)
        for _ in range(60):
            b = _bandit_batch(128, 2, 3, None, g)
            agent.update(b, demo_act=0.5 * b.obs[..., :2])
        return ((agent.act(test.obs) - 0.5 * test.obs[..., :2]) ** 2).mean().item()

    assert run(2.5) < 0.5 * run(0.0)
