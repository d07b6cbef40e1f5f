"""Urgency-weighted assignment (the strong classical baseline): Hungarian matching over deck slots.

Every planning slot the open requests are matched jointly to USV deck *slots* with scipy's
``linear_sum_assignment``: slot k of USV j starts when its deck is free plus k typical sessions. The cost of
serving request r in slot (j, k) is the urgency-weighted start time zeta_r * t_start (Eq. (12)), plus a
large penalty when the UAV would reach the deck below E_th, plus a small switching cost that keeps a UAV
with the USV it was already flying to (hysteresis against flip-flopping). Re-solved every slot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from seasar.autonomy.charging.base import (
    Assignment,
    FleetConstants,
    OpenRequest,
    Plan,
    UAVStatus,
    USVStatus,
    intercept_point,
    rendezvous_commands,
    requests_arrays,
    start_estimate,
    usvs_arrays,
)

INFEASIBLE_COST = 1.0e6


def urgency_assignment(
    req_pos_m: np.ndarray,
    req_energy_wh: np.ndarray,
    req_urgency: np.ndarray,
    usv_pos_m: np.ndarray,
    deck_free_s: np.ndarray,
    c: FleetConstants,
    prev_usv: np.ndarray | None = None,
    switch_cost_s: float = 120.0,
    req_on_water: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Match requests ``[R]`` to USVs ``[N]``; returns (usv index per request ``[R]`` int, start ``[R]`` s).

    ``prev_usv`` (``[R]``, -1 = none) is the current assignment, for the switching cost; ``req_on_water``
    (``[R]`` bool) marks UAVs waiting on the water (see :func:`start_estimate`).
    """
    r, n = req_pos_m.shape[0], usv_pos_m.shape[0]
    if r == 0 or n == 0:
        return np.full(r, -1, dtype=np.int64), np.zeros(r)
    k = min(r, math.ceil(r / n) + 1)  # slots per USV
    slot_s = float(c.session_s(np.asarray(c.e_th_wh + c.request_margin_wh)))
    free = (deck_free_s[None, :] + slot_s * np.arange(k)[:, None]).reshape(-1)  # [K*N], slot-major
    usv_of_col = np.tile(np.arange(n), k)
    t_start, e_start = start_estimate(
        req_pos_m, req_energy_wh, usv_pos_m[usv_of_col], free, c, req_on_water
    )  # [R, K*N]
    cost = req_urgency[:, None] * t_start  # Eq. (12)-weighted start time
    deficit = np.maximum(c.e_th_wh - e_start, 0.0)
    cost = cost + np.where(deficit > 0, INFEASIBLE_COST + 1e3 * deficit, 0.0)
    if prev_usv is not None:
        moved = (prev_usv[:, None] >= 0) & (prev_usv[:, None] != usv_of_col[None, :])
        cost = cost + moved * req_urgency[:, None] * switch_cost_s
    rows, cols = linear_sum_assignment(cost)
    out = np.full(r, -1, dtype=np.int64)
    start = np.zeros(r)
    out[rows] = usv_of_col[cols]
    start[rows] = t_start[rows, cols]
    return out, start


class UrgencyAssignment:
    """Scheduler ``assign``: :func:`urgency_assignment` every slot, classical rendezvous movement."""

    name = "assign"

    def __init__(self, constants: FleetConstants | None = None, switch_cost_s: float = 120.0) -> None:
        self.c = constants or FleetConstants.from_params()
        self.switch_cost_s = switch_cost_s
        self._last: dict[int, int] = {}

    def reset(self) -> None:
        self._last = {}

    def assign(self, requests: Sequence[OpenRequest], usvs: Sequence[USVStatus]) -> tuple[Assignment, ...]:
        if not requests or not usvs:
            return ()
        pos, e, z, water = requests_arrays(requests)
        upos, free = usvs_arrays(usvs)
        ids = [u.usv_id for u in usvs]
        prev = np.asarray(
            [ids.index(self._last[q.uav_id]) if self._last.get(q.uav_id) in ids else -1 for q in requests]
        )
        idx, start = urgency_assignment(pos, e, z, upos, free, self.c, prev, self.switch_cost_s, water)
        out = []
        for q, j, t in zip(requests, idx, start, strict=True):
            if j < 0:
                continue
            meet = intercept_point(upos[j], np.asarray(q.pos_m), self.c, q.on_water)
            out.append(Assignment(q.uav_id, ids[j], (float(meet[0]), float(meet[1])), float(t)))
        self._last = {a.uav_id: a.usv_id for a in out}
        return tuple(out)

    def plan(
        self,
        requests: Sequence[OpenRequest],
        usvs: Sequence[USVStatus],
        now_s: float,
        uavs: Sequence[UAVStatus] = (),
    ) -> Plan:
        asg = self.assign(requests, usvs)
        done = {a.uav_id for a in asg}
        return Plan(
            asg,
            rendezvous_commands(asg, usvs, requests, self.c),
            tuple(q.uav_id for q in requests if q.uav_id not in done),
        )
