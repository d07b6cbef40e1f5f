"""SCS (and IDDPG) as a :class:`autonomy.charging.Scheduler`: the learned USV movement on the assignment.

Requests are matched to USVs by the urgency-weighted assignment (:mod:`.assign`, "the allocated USV plans
a path", Section 4.3); each USV then moves as its trained actor decides from the observation Eq. (30)
(:func:`autonomy.charging.features.scs_observation`, the very function the training env uses), and the
action Eq. (31) becomes a target point and speed (:func:`autonomy.charging.features.action_to_command`).
"""

from __future__ import annotations

from collections.abc import Sequence
from importlib import resources
from pathlib import Path

import numpy as np
import torch

from seasar.autonomy.charging.assign import UrgencyAssignment
from seasar.autonomy.charging.base import (
    FleetConstants,
    OpenRequest,
    Plan,
    UAVStatus,
    USVCommand,
    USVStatus,
)
from seasar.autonomy.charging.features import OBS_DIM, action_to_command, reference_unit, scs_observation
from seasar.autonomy.nets import mlp
from seasar.sitl.models.energy import usv_energy_step_wh
from seasar.sitl.models.params import UAVParams, USVParams


def policy_path(name: str) -> Path:
    """The shipped policy file ``autonomy/policies/<name>.pt``."""
    return Path(str(resources.files("seasar.autonomy") / "policies" / f"{name}.pt"))


class TanhActor(torch.nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int]) -> None:
        super().__init__()
        self.net = mlp([obs_dim, *hidden, act_dim])

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(obs))


ALGO_OF = {"scs": "maddpg", "iddpg": "iddpg"}  # scheduler name -> the learner its actor came from


def load_actor(path: str | Path, name: str | None = None) -> tuple[TanhActor, dict]:
    """Load an exported actor (``seasar-scs-actor/1``); returns the module (eval mode) and the payload.

    With ``name`` (``scs`` / ``iddpg``) the actor must come from that scheduler's learner. Raises a one-line
    :class:`ValueError` for a file that is not such an actor, :class:`OSError` for one that cannot be read.
    """
    try:
        payload = torch.load(Path(path), map_location="cpu", weights_only=False)
    except OSError:
        raise
    except Exception as e:  # noqa: BLE001 - unpickling garbage raises almost anything
        raise ValueError(f"{path}: not a seasar SCS actor file ({type(e).__name__})") from None
    if not isinstance(payload, dict) or payload.get("format") != "seasar-scs-actor/1":
        raise ValueError(f"{path}: not a seasar SCS actor file")
    if name is not None and payload.get("algo", ALGO_OF[name]) != ALGO_OF[name]:
        raise ValueError(f"{path}: an actor trained by {payload.get('algo')}, not {ALGO_OF[name]} ({name})")
    if payload.get("obs_dim") != OBS_DIM:
        raise ValueError(
            f"{path}: the actor observes {payload.get('obs_dim')} numbers, this version's Eq. (30) has {OBS_DIM}; retrain it"
        )
    actor = TanhActor(payload["obs_dim"], payload["act_dim"], payload["hidden"])
    actor.load_state_dict(payload["actor"])
    actor.eval()
    return actor, payload


def check_flyable(payload: dict, path: str | Path) -> None:
    """Raise a one-line ValueError unless the actor was trained on the matching the onboard scheduler uses
    (the urgency assignment): one trained with ``assigner = "none"`` chose whom to serve by steering, one
    trained on the auction was shown other assignments, so neither would fly as trained."""
    assigner = payload.get("env", {}).get("assigner", "assign")
    if assigner != "assign":
        what = "without a matching step" if assigner == "none" else f"on the {assigner!r} matching"
        raise ValueError(
            f"{path}: trained {what} (assigner = {assigner!r}); the onboard scheduler matches requests "
            "by the urgency assignment first, so it would not fly as trained"
        )


class LearnedScheduler:
    """Scheduler ``scs`` / ``iddpg``."""

    def __init__(
        self,
        actor: torch.nn.Module,
        env_cfg: dict,
        name: str = "scs",
        constants: FleetConstants | None = None,
        usv: USVParams | None = None,
        uav: UAVParams | None = None,
    ) -> None:
        self.name = name
        self.actor = actor
        self.uav_p = uav or UAVParams()
        self.usv_p = usv or USVParams()
        self.c = constants or FleetConstants.from_params(
            self.uav_p,
            self.usv_p,
            charge_to_frac=env_cfg.get("charge_to_frac", 0.9),
            request_margin_wh=env_cfg.get("request_margin_wh", 12.0),
            critical_margin_wh=env_cfg.get("critical_margin_wh", 4.0),
            park_margin_wh=env_cfg.get("park_margin_wh", 2.0),
        )
        self.dt_s = float(env_cfg.get("dt_s", 90.0))
        self.area_m = float(env_cfg.get("area_m", 10_000.0))
        self.r_cu_m = float(env_cfg.get("r_cu_m", 100.0))
        self.dead_zone = float(env_cfg.get("dead_zone", 0.05))
        self.max_step_m = self.usv_p.cruise_speed_m_s * self.dt_s
        self.full_cost_wh = float(usv_energy_step_wh(np.asarray(self.max_step_m), self.dt_s, self.usv_p))
        self.assigner = UrgencyAssignment(self.c)

    @classmethod
    def from_policy(
        cls, name: str = "scs", path: str | Path | None = None, constants: FleetConstants | None = None
    ) -> LearnedScheduler:
        actor, payload = load_actor(path or policy_path(name), name)
        check_flyable(payload, path or policy_path(name))
        return cls(actor, payload.get("env", {}), name=name, constants=constants)

    def reset(self) -> None:
        self.assigner.reset()

    @torch.no_grad()
    def plan(
        self,
        requests: Sequence[OpenRequest],
        usvs: Sequence[USVStatus],
        now_s: float,
        uavs: Sequence[UAVStatus] = (),
    ) -> Plan:
        asg = self.assigner.assign(requests, usvs)
        if not usvs:
            return Plan(asg, ())
        req_ids = {q.uav_id for q in requests}
        # the UAVs the observation may show: every airborne UAV known from telemetry, plus the requesters
        seen: dict[int, tuple[tuple[float, float], float]] = {}
        for s in uavs:
            if not s.on_deck:
                seen[s.uav_id] = (s.pos_m, s.energy_wh)
        for q in requests:
            seen[q.uav_id] = (q.pos_m, q.energy_wh)
        ids = sorted(seen)
        if not ids:  # no UAV known yet (first seconds of a mission): nothing to serve or pre-position for
            return Plan(asg, ())
        usv_ids = [u.usv_id for u in usvs]
        usv_of = {a.uav_id: usv_ids.index(a.usv_id) for a in asg}
        f32 = torch.float32
        usv_pos = torch.tensor([[u.pos_m for u in usvs]], dtype=f32)  # [1, N, 2]
        uav_pos = torch.tensor([[seen[i][0] for i in ids]], dtype=f32).reshape(1, len(ids), 2)
        energy = torch.tensor([[seen[i][1] for i in ids]], dtype=f32).reshape(1, len(ids))
        urgency = torch.as_tensor(self.c.urgency(energy.numpy()), dtype=f32)
        requesting = torch.tensor([[i in req_ids for i in ids]], dtype=torch.bool).reshape(1, len(ids))
        on_water = {q.uav_id for q in requests if q.on_water}
        water = torch.tensor([[i in on_water for i in ids]], dtype=torch.bool).reshape(1, len(ids))
        assigned = torch.tensor([[usv_of.get(i, -1) for i in ids]], dtype=torch.long).reshape(1, len(ids))
        obs = scs_observation(
            usv_pos,
            torch.tensor([[u.occupied for u in usvs]]),
            torch.tensor([[u.deck_free_s for u in usvs]], dtype=f32),
            torch.tensor([[u.last_cost_wh for u in usvs]], dtype=f32) / self.full_cost_wh,
            uav_pos,
            urgency,
            torch.ones_like(requesting),
            requesting,
            assigned,
            self.area_m,
            self.r_cu_m,
            water,
        )
        action = self.actor(obs)  # [1, N, 2]
        target, speed = action_to_command(
            action, usv_pos, self.max_step_m, self.dt_s, self.area_m, self.dead_zone, reference_unit(obs)
        )
        cmds = tuple(
            USVCommand(u.usv_id, (float(target[0, i, 0]), float(target[0, i, 1])), float(speed[0, i]))
            for i, u in enumerate(usvs)
        )
        done = {a.uav_id for a in asg}
        return Plan(asg, cmds, tuple(q.uav_id for q in requests if q.uav_id not in done))


def load_scs(path: str | Path | None = None, constants: FleetConstants | None = None) -> LearnedScheduler:
    """The SCS scheduler from ``path``, default the shipped ``autonomy/policies/scs.pt``."""
    return LearnedScheduler.from_policy("scs", path=path, constants=constants)


def load_iddpg(path: str | Path | None = None, constants: FleetConstants | None = None) -> LearnedScheduler:
    """The IDDPG scheduler from ``path``, default the shipped ``autonomy/policies/iddpg.pt``."""
    return LearnedScheduler.from_policy("iddpg", path=path, constants=constants)
