"""MADDPG (Lowe et al. 2017; the paper's Eqs. (37)-(40), Algorithm 3) and, with ``independent=True``, IDDPG.

Generic over the number of agents, observation and action sizes and an optional global state, so the SCS
charging trainer (issue 7) and the learned search baseline (issue 6) share it. Networks follow Section 5.1:
ReLU hidden layers, a tanh actor output (actions in [-1, 1]), a linear critic output.

- Actor i: ``mu_theta_i(o_i) -> a_i``, updated by the deterministic policy gradient of Eq. (37), the other
  agents' actions taken from the replay batch.
- Critic i (centralised): ``Q_omega_i(x, a_1..a_N)``, with ``x`` the global state if given, else the
  concatenated observations (o_1..o_N) as in Lowe et al.; loss Eq. (38), target Eq. (39) with the target
  actors mu_theta'_j of every agent.
- Critic i (independent, IDDPG): ``Q_omega_i(o_i, a_i)``, the same losses on local information only.
- Targets: soft update Eq. (40) with tau.
- MATD3 (Ackermann et al., "Reducing Overestimation Bias in Multi-Agent Domains Using Double Centralized
  Critics", 2019; TD3's three changes, Fujimoto et al. 2018, on MADDPG): ``twin_critics`` (the target of
  Eq. (39) takes the smaller of two critics' values, the actor follows the first), ``target_noise``
  (smoothing noise on the target actors' actions) and ``policy_delay`` (actor and targets updated every
  ``policy_delay`` critic steps). All off by default, so the plain algorithm is the paper's.

``share_params=True`` uses one actor and one critic for all agents (agents homogeneous; the critic gets a
one-hot agent index), which lets the trained actor run for any number of agents at execution time. With
``ego_critic`` the shared critic instead takes agent i's observation and action first and the others' after
them (an ego-centric ordering, as in parameter-shared critics of homogeneous agents), so it does not have to
learn from a one-hot index which of the N action slots is the one it scores.

Learning rate: Table 1 lists 0.01 ("alpha"). For Adam on these 64-unit nets that is an order of magnitude
above the usual DDPG/MADDPG range (1e-4 to 1e-3; Lowe et al. used 1e-2 with small particle tasks and
gradient clipping): Adam's step is about lr per weight regardless of the gradient scale, so 0.01 moves
every weight by 1 % of its typical size per update and the bootstrapped critic target chases itself. We
default to 1e-3 for both (``MADDPGConfig``); the choice is recorded in docs/assumptions.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from seasar.autonomy.nets import mlp
from seasar.autonomy.train.common import Batch, soft_update
from seasar.sitl.configlib import ConfigError, check, documented


@dataclass(frozen=True)
class MADDPGConfig:
    hidden: tuple[int, ...] = documented((64, 64), "Hidden layer widths of actor and critic (ReLU)")
    actor_lr: float = documented(1e-3, "Adam learning rate of the actor (Table 1 lists 0.01; see module doc)")
    critic_lr: float = documented(1e-3, "Adam learning rate of the critic")
    gamma: float = documented(0.95, "Discount factor gamma (Table 1)")
    tau: float = documented(0.01, "Soft target update tau, Eq. (40) (Table 1)")
    batch_size: int = documented(1024, "Mini-batch size S (Table 1)")
    grad_clip: float = documented(1.0, "Gradient-norm clip for actor and critic (0 = off)")
    share_params: bool = documented(True, "One actor and one critic for all (homogeneous) agents")
    independent: bool = documented(False, "IDDPG: critics see only their own observation and action")
    action_l2: float = documented(1e-3, "L2 penalty on the actor's pre-tanh output (keeps tanh unsaturated)")
    bc_alpha: float = documented(
        0.0, "TD3+BC weight alpha: actor loss -alpha Q / mean|Q| + (mu - a_demo)^2 (0 = plain DDPG)"
    )
    twin_critics: bool = documented(
        False, "MATD3: two critics per agent, the target takes their minimum (clipped double Q)"
    )
    target_noise: float = documented(
        0.0, "MATD3 target policy smoothing: std of the noise on the target actions (0 = off)"
    )
    target_noise_clip: float = documented(0.5, "Clip of that noise")
    policy_delay: int = documented(1, "Critic updates per actor update (MATD3: 2)")
    ego_critic: bool = documented(
        False,
        "Shared centralised critic sees its own agent's observation and action first "
        "(then the others'), instead of a fixed order and a one-hot index",
    )

    def __post_init__(self) -> None:
        check(self.policy_delay >= 1, "policy_delay", "must be >= 1")
        check(self.target_noise >= 0.0, "target_noise", "must be >= 0")
        check(self.target_noise_clip > 0.0, "target_noise_clip", "must be > 0")


class Actor(nn.Module):
    """``[..., obs_dim] -> [..., act_dim]`` in [-1, 1] (tanh output, Section 5.1)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        self.net = mlp([obs_dim, *hidden, act_dim])

    def pre(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(obs))


class MADDPG:
    """N agents; ``act`` takes ``obs [B, N, obs_dim]``; ``update`` takes a :class:`common.Batch`."""

    def __init__(
        self,
        n_agents: int,
        obs_dim: int,
        act_dim: int,
        cfg: MADDPGConfig | None = None,
        state_dim: int = 0,
        generator: torch.Generator | None = None,
    ) -> None:
        self.cfg = cfg = cfg or MADDPGConfig()
        self.n, self.obs_dim, self.act_dim, self.state_dim = n_agents, obs_dim, act_dim, state_dim
        self.gen = generator
        n_nets = 1 if cfg.share_params else n_agents
        if cfg.independent:
            q_in = obs_dim + act_dim
        else:
            q_in = (state_dim if state_dim else n_agents * obs_dim) + n_agents * act_dim
        if cfg.ego_critic and (cfg.independent or not cfg.share_params or state_dim):
            raise ConfigError(
                "ego_critic: needs a shared (share_params) centralised critic on the observations "
                "(not independent, no global state)"
            )
        self.ego = cfg.ego_critic
        if cfg.share_params and not self.ego:
            q_in += n_agents  # one-hot agent index
        # ego ordering: row i lists agent i first, then the others in index order
        self.ego_order = torch.tensor([[i, *(j for j in range(n_agents) if j != i)] for i in range(n_agents)])
        self.actors = nn.ModuleList(Actor(obs_dim, act_dim, cfg.hidden) for _ in range(n_nets))
        self.critics = nn.ModuleList(mlp([q_in, *cfg.hidden, 1]) for _ in range(n_nets))  # linear output
        self.actors_t = nn.ModuleList(Actor(obs_dim, act_dim, cfg.hidden) for _ in range(n_nets))
        self.critics_t = nn.ModuleList(mlp([q_in, *cfg.hidden, 1]) for _ in range(n_nets))
        self.actors_t.load_state_dict(self.actors.state_dict())
        self.critics_t.load_state_dict(self.critics.state_dict())
        self.critics2 = self.critics2_t = None
        critic_params = list(self.critics.parameters())
        if cfg.twin_critics:
            self.critics2 = nn.ModuleList(mlp([q_in, *cfg.hidden, 1]) for _ in range(n_nets))
            self.critics2_t = nn.ModuleList(mlp([q_in, *cfg.hidden, 1]) for _ in range(n_nets))
            self.critics2_t.load_state_dict(self.critics2.state_dict())
            critic_params += list(self.critics2.parameters())
        self.actor_opt = torch.optim.Adam(self.actors.parameters(), lr=cfg.actor_lr)
        self.critic_opt = torch.optim.Adam(critic_params, lr=cfg.critic_lr)
        self.eye = torch.eye(n_agents)
        self.updates = 0

    # ------------------------------------------------------------------ acting
    def _pi(self, actors: nn.ModuleList, obs: torch.Tensor, pre: bool = False) -> torch.Tensor:
        """All agents' actions ``[B, N, obs] -> [B, N, act]`` with their own (or the shared) actor."""
        if self.cfg.share_params:
            a = actors[0]
            return a.pre(obs) if pre else a(obs)
        outs = [(actors[i].pre if pre else actors[i])(obs[:, i]) for i in range(obs.shape[1])]
        return torch.stack(outs, dim=1)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, noise_std: float = 0.0) -> torch.Tensor:
        """Algorithm 3 line 8: a_i = mu_theta_i(o_i) + N(t) (Gaussian), clipped to [-1, 1]. ``[B, N, act]``."""
        a = self._pi(self.actors, obs)
        if noise_std > 0:
            a = a + noise_std * torch.randn(a.shape, generator=self.gen)
        return a.clamp(-1.0, 1.0)

    # ------------------------------------------------------------------ critic input
    def _q(
        self, critics: nn.ModuleList, obs: torch.Tensor, act: torch.Tensor, state: torch.Tensor | None
    ) -> torch.Tensor:
        """Q_i for every agent ``[B, N]`` from ``obs [B,N,o]``, joint ``act [B,N,a]``, ``state [B,s]``."""
        b, n = obs.shape[0], self.n
        if self.cfg.independent:
            x = torch.cat([obs, act], dim=-1)  # [B, N, o + a]
        elif self.ego:  # agent i's critic input: (o_i, o_others, a_i, a_others)
            o, a = obs[:, self.ego_order].reshape(b, n, -1), act[:, self.ego_order].reshape(b, n, -1)
            return critics[0](torch.cat([o, a], dim=-1))[..., 0]
        else:
            g = state if (self.state_dim and state is not None) else obs.reshape(b, -1)
            x = torch.cat([g, act.reshape(b, -1)], dim=-1)[:, None, :].expand(b, n, -1)  # [B, N, x + N a]
        if self.cfg.share_params:
            x = torch.cat([x, self.eye[None].expand(b, -1, -1)], dim=-1)
            return critics[0](x)[..., 0]
        return torch.stack([critics[i](x[:, i])[..., 0] for i in range(n)], dim=1)

    # ------------------------------------------------------------------ learning
    def update(
        self, batch: Batch, update_actor: bool = True, demo_act: torch.Tensor | None = None
    ) -> dict[str, float]:
        """One critic and one actor step for every agent, then the soft target update (Eqs. (37)-(40)).

        ``update_actor=False`` trains the critics only (a warm-up for a pre-trained actor). With
        ``cfg.bc_alpha > 0`` and ``demo_act [B, N, act]`` (a demonstrator's actions on ``batch.obs``) the actor
        step is TD3+BC's (Fujimoto and Gu, "A Minimalist Approach to Offline Reinforcement Learning", NeurIPS
        2021): the Q term normalised by its mean magnitude and weighted by alpha, plus the squared distance to
        the demonstrator, so the policy improves on the demonstrator where the critic is sure and stays near
        it elsewhere.
        """
        cfg = self.cfg
        with torch.no_grad():
            a_next = self._pi(self.actors_t, batch.next_obs)  # a'_j = mu_theta'_j(o'_j)
            if cfg.target_noise > 0:
                eps = cfg.target_noise * torch.randn(a_next.shape, generator=self.gen)
                a_next = (a_next + eps.clamp(-cfg.target_noise_clip, cfg.target_noise_clip)).clamp(-1.0, 1.0)
            q_next = self._q(self.critics_t, batch.next_obs, a_next, batch.next_state)  # [B, N]
            if self.critics2_t is not None:
                q_next = torch.minimum(
                    q_next, self._q(self.critics2_t, batch.next_obs, a_next, batch.next_state)
                )
            y = batch.rew + cfg.gamma * (1.0 - batch.done[:, None]) * q_next  # Eq. (39)
        q = self._q(self.critics, batch.obs, batch.act, batch.state)
        critic_loss = F.mse_loss(q, y)  # Eq. (38)
        if self.critics2 is not None:
            critic_loss = critic_loss + F.mse_loss(
                self._q(self.critics2, batch.obs, batch.act, batch.state), y
            )
        self.critic_opt.zero_grad()
        critic_loss.backward()
        if cfg.grad_clip > 0:
            for critics in (self.critics, self.critics2):
                if critics is not None:  # each critic clipped on its own, as a single critic would be
                    nn.utils.clip_grad_norm_(critics.parameters(), cfg.grad_clip)
        self.critic_opt.step()
        self.updates += 1

        if not update_actor:  # critic warm-up: the critic targets follow every step
            self._soft_update_critics()
            return {"critic_loss": critic_loss.item(), "actor_loss": float("nan"), "q": q.mean().item()}
        if self.updates % cfg.policy_delay != 0:  # MATD3: actor and all targets wait for the delayed step
            return {"critic_loss": critic_loss.item(), "actor_loss": float("nan"), "q": q.mean().item()}

        # Eq. (37): for agent i replace a_i by mu_theta_i(o_i), keep the others' replayed actions.
        pre = self._pi(self.actors, batch.obs, pre=True)  # [B, N, a]
        mu = torch.tanh(pre)
        if cfg.independent:
            q_pi = self._q(self.critics, batch.obs, mu, batch.state)  # [B, N]
            actor_loss = -q_pi.mean()
        else:
            losses = []
            for i in range(self.n):
                mask = self.eye[i][None, :, None]  # [1, N, 1]
                joint = mask * mu + (1.0 - mask) * batch.act
                losses.append(self._q(self.critics, batch.obs, joint, batch.state)[:, i])
            q_pi = torch.stack(losses, dim=1)
            actor_loss = -q_pi.mean()
        if cfg.bc_alpha > 0 and demo_act is not None:
            lam = cfg.bc_alpha / (q_pi.abs().mean().detach() + 1e-6)
            actor_loss = lam * actor_loss + F.mse_loss(mu, demo_act)
        actor_loss = actor_loss + cfg.action_l2 * (pre * pre).mean()
        self.actor_opt.zero_grad()
        actor_loss.backward()
        if cfg.grad_clip > 0:
            nn.utils.clip_grad_norm_(self.actors.parameters(), cfg.grad_clip)
        self.actor_opt.step()

        soft_update(self.actors_t, self.actors, cfg.tau)  # Eq. (40)
        self._soft_update_critics()
        return {"critic_loss": critic_loss.item(), "actor_loss": actor_loss.item(), "q": q.mean().item()}

    def _soft_update_critics(self) -> None:
        soft_update(self.critics_t, self.critics, self.cfg.tau)
        if self.critics2 is not None:
            soft_update(self.critics2_t, self.critics2, self.cfg.tau)

    def behaviour_clone(
        self, obs: torch.Tensor, target_act: torch.Tensor, steps: int, lr: float = 1e-3
    ) -> float:
        """Fit the actors to ``target_act [B, N, act]`` on ``obs [B, N, obs]`` (MSE, ``steps`` full-batch Adam
        steps) and copy them into the target actors: a warm start from a demonstrator. Returns the last loss."""
        opt = torch.optim.Adam(self.actors.parameters(), lr=lr)
        loss = torch.zeros(())
        for _ in range(steps):
            loss = F.mse_loss(self._pi(self.actors, obs), target_act)
            opt.zero_grad()
            loss.backward()
            opt.step()
        self.actors_t.load_state_dict(self.actors.state_dict())
        return loss.item()

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict:
        sd = {
            "actors": self.actors.state_dict(),
            "critics": self.critics.state_dict(),
            "actors_t": self.actors_t.state_dict(),
            "critics_t": self.critics_t.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "updates": self.updates,
        }
        if self.critics2 is not None:
            sd["critics2"] = self.critics2.state_dict()
            sd["critics2_t"] = self.critics2_t.state_dict()
        return sd

    def load_state_dict(self, sd: dict) -> None:
        self.actors.load_state_dict(sd["actors"])
        self.critics.load_state_dict(sd["critics"])
        self.actors_t.load_state_dict(sd["actors_t"])
        self.critics_t.load_state_dict(sd["critics_t"])
        self.actor_opt.load_state_dict(sd["actor_opt"])
        self.critic_opt.load_state_dict(sd["critic_opt"])
        if self.critics2 is not None:
            self.critics2.load_state_dict(sd["critics2"])
            self.critics2_t.load_state_dict(sd["critics2_t"])
        self.updates = int(sd["updates"])
