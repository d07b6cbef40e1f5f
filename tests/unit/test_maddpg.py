"""MADDPG / IDDPG (Eqs. (37)-(40)): shapes, the networks of Section 5.1, and learning a tiny task."""

from __future__ import annotations

import pytest
import torch

from seasar.autonomy.train.common import Batch, seed_everything
from seasar.autonomy.train.iddpg import make_iddpg
from seasar.autonomy.train.maddpg import MADDPG, MADDPGConfig

torch.set_num_threads(1)  # 2 shared cores: oversubscribed BLAS threads are far slower


def _bandit_batch(n: int, agents: int, obs_dim: int, act: torch.Tensor | None, g: torch.Generator) -> Batch:
    obs = torch.rand(n, agents, obs_dim, generator=g) * 2 - 1
    a = torch.rand(n, agents, 2, generator=g) * 2 - 1 if act is None else act
    rew = -((a - 0.5 * obs[..., :2]) ** 2).sum(-1)  # [n, agents]
    return Batch(obs=obs, act=a, rew=rew, next_obs=obs, done=torch.ones(n))


@pytest.mark.parametrize(("independent", "share"), [(False, True), (True, False)])
def test_learns_a_contextual_bandit(independent, share):
    g = seed_everything(0)
    cfg = MADDPGConfig(
        hidden=(32,),
        batch_size=128,
        share_params=share,
        independent=independent,
        action_l2=0.0,
        actor_lr=3e-3,
        critic_lr=3e-3,
    )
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
        cfg = MADDPGConfig(
            hidden=(32,), batch_size=128, action_l2=0.0, actor_lr=3e-3, critic_lr=3e-3, bc_alpha=alpha
        )
        agent = MADDPG(2, 3, 2, cfg, generator=g)
        test = _bandit_batch(512, 2, 3, None, g)
        for _ in range(60):
            b = _bandit_batch(128, 2, 3, None, g)
            agent.update(b, demo_act=0.5 * b.obs[..., :2])
        return ((agent.act(test.obs) - 0.5 * test.obs[..., :2]) ** 2).mean().item()

    assert run(2.5) < 0.5 * run(0.0)


def _expected_critic_loss(agent: MADDPG, b: Batch) -> float:
    """Eqs. (38)-(39) by hand: y from the target actors and target critics on the *next* obs and state."""
    with torch.no_grad():
        a_next = agent._pi(agent.actors_t, b.next_obs)
        q_next = agent._q(agent.critics_t, b.next_obs, a_next, b.next_state)
        if agent.critics2_t is not None:
            q_next = torch.minimum(q_next, agent._q(agent.critics2_t, b.next_obs, a_next, b.next_state))
        y = b.rew + agent.cfg.gamma * (1.0 - b.done[:, None]) * q_next
        loss = torch.nn.functional.mse_loss(agent._q(agent.critics, b.obs, b.act, b.state), y)
        if agent.critics2 is not None:
            loss = loss + torch.nn.functional.mse_loss(agent._q(agent.critics2, b.obs, b.act, b.state), y)
    return loss.item()


@pytest.mark.parametrize("twin", [False, True])
def test_td_target_uses_the_next_global_state(twin):
    g = seed_everything(5)
    agent = MADDPG(
        2, 4, 2, MADDPGConfig(hidden=(16,), batch_size=8, twin_critics=twin), state_dim=6, generator=g
    )
    b = _bandit_batch(8, 2, 4, None, g)
    b.done = torch.zeros(8)  # bootstrap, so the next state matters
    b.state, b.next_state = torch.randn(8, 6, generator=g), 10.0 * torch.randn(8, 6, generator=g)
    expected = _expected_critic_loss(agent, b)
    assert agent.update(b)["critic_loss"] == pytest.approx(expected, rel=1e-5)


def test_matd3_twin_critics_learn_the_bandit_and_delay_the_actor():
    g = seed_everything(6)
    cfg = MADDPGConfig(
        hidden=(32,),
        batch_size=128,
        action_l2=0.0,
        actor_lr=3e-3,
        critic_lr=3e-3,
        twin_critics=True,
        target_noise=0.2,
        policy_delay=2,
    )
    agent = MADDPG(2, 3, 2, cfg, generator=g)
    assert agent.critics2 is not None and agent.critics2[0][0].in_features == agent.critics[0][0].in_features
    test = _bandit_batch(512, 2, 3, None, g)
    err0 = ((agent.act(test.obs) - 0.5 * test.obs[..., :2]) ** 2).mean().item()
    actor_steps = 0
    for _ in range(400):
        out = agent.update(_bandit_batch(128, 2, 3, None, g))
        actor_steps += out["actor_loss"] == out["actor_loss"]  # NaN on critic-only steps
    assert actor_steps == 200  # one actor step per two critic steps
    err = ((agent.act(test.obs) - 0.5 * test.obs[..., :2]) ** 2).mean().item()
    assert err < 0.3 * err0
    other = MADDPG(2, 3, 2, cfg)
    other.load_state_dict(agent.state_dict())
    x = torch.cat([test.obs[:4].reshape(4, -1), test.act[:4].reshape(4, -1)], -1)
    x = torch.cat([x[:, None].expand(4, 2, -1), torch.eye(2)[None].expand(4, -1, -1)], -1)
    for mine, theirs in ((agent.critics2, other.critics2), (agent.critics2_t, other.critics2_t)):
        assert torch.equal(theirs[0](x), mine[0](x))
    fresh = MADDPG(2, 3, 2, cfg)  # the second critic was trained, not left at its initialisation
    assert not torch.allclose(fresh.critics2[0](x), agent.critics2[0](x))


def test_matd3_delays_the_actor_and_every_target():
    """policy_delay = 2: on the odd critic step neither the actor nor any target moves; on the even one the
    actor steps and the actor and both critic targets follow by Eq. (40)."""
    g = seed_everything(8)
    cfg = MADDPGConfig(hidden=(8,), batch_size=16, twin_critics=True, policy_delay=2, tau=0.1)
    agent = MADDPG(2, 3, 2, cfg, generator=g)

    def snap() -> list[torch.Tensor]:
        return [
            p.clone()
            for m in (agent.actors, agent.actors_t, agent.critics_t, agent.critics2_t)
            for p in m.parameters()
        ]

    before = snap()
    out = agent.update(_bandit_batch(16, 2, 3, None, g))
    assert out["actor_loss"] != out["actor_loss"]  # NaN: a critic-only step
    assert agent.updates == 1 and all(torch.equal(a, b) for a, b in zip(before, snap(), strict=True))
    out = agent.update(_bandit_batch(16, 2, 3, None, g))
    assert out["actor_loss"] == out["actor_loss"]  # an actor step (not NaN)
    assert all(not torch.equal(a, b) for a, b in zip(before, snap(), strict=True))


def test_bad_matd3_and_ego_options_are_one_line_config_errors():
    from seasar.sitl.configlib import ConfigError

    for bad in ({"policy_delay": 0}, {"target_noise": -0.1}, {"target_noise_clip": 0.0}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            MADDPGConfig(**bad)
    with pytest.raises(ConfigError, match="ego_critic"):
        make_iddpg(3, 4, 2, MADDPGConfig(hidden=(16,), ego_critic=True))
    with pytest.raises(ConfigError, match="ego_critic"):
        MADDPG(3, 4, 2, MADDPGConfig(hidden=(16,), ego_critic=True), state_dim=7)
    with pytest.raises(ConfigError, match="ego_critic"):
        MADDPG(3, 4, 2, MADDPGConfig(hidden=(16,), ego_critic=True, share_params=False))


def test_ego_critic_puts_each_agent_first_and_is_permutation_equivariant():
    """With ``ego_critic`` agent i's critic input is (o_i, others' o, a_i, others' a) with no one-hot, so
    relabelling the agents relabels their Q values (the others keep their relative order), and agent i's
    value reacts to its own action through the first action slot."""
    g = seed_everything(7)
    agent = MADDPG(3, 4, 2, MADDPGConfig(hidden=(16,), ego_critic=True), generator=g)
    assert agent.critics[0][0].in_features == 3 * 4 + 3 * 2
    obs, act = torch.randn(5, 3, 4, generator=g), torch.rand(5, 3, 2, generator=g) * 2 - 1
    with torch.no_grad():
        q = agent._q(agent.critics, obs, act, None)
        swap = torch.tensor([1, 0, 2])  # agents 0 and 1 trade labels; for agent 2 the others' order flips
        q_sw = agent._q(agent.critics, obs[:, swap], act[:, swap], None)
        x2 = torch.cat([obs[:, [2, 0, 1]].reshape(5, -1), act[:, [2, 0, 1]].reshape(5, -1)], -1)
        assert torch.allclose(agent.critics[0](x2)[..., 0], q[:, 2])
    assert torch.allclose(q_sw[:, 0], q[:, 1]) and torch.allclose(q_sw[:, 1], q[:, 0])
