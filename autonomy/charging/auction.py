"""Online auction (OA), the paper's comparison [17]: each request is auctioned once, the highest bidder wins.

Requests are auctioned in the order they arrive (online: a won request is never re-auctioned). Every USV
bids on a new request

    bid_j = feasible_j / (1 + t_start_j / tau_s),

where ``t_start_j`` is its own estimate of the charging start: the time to meet the UAV (closing at
v_uav + v_usv if its deck is free, else the UAV flies alone) or, if later, the time its deck is free
after its current occupant **and the requests it already won** (availability), plus the landing.
``feasible_j`` is 1 if the UAV would land above E_th, 0.01 otherwise (an infeasible bid still wins when no
one can do better). The bid ignores urgency (the auction has no joint view of the queue): that is what the
assignment baseline adds.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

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


def auction_bids(
    req_pos_m: np.ndarray,
    req_energy_wh: np.ndarray,
    usv_pos_m: np.ndarray,
    committed_free_s: np.ndarray,
    c: FleetConstants,
    tau_s: float = 600.0,
    on_water: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Bids ``[N]`` and start estimates ``[N]`` of every USV for one request at ``req_pos_m [2]``."""
    water = np.asarray([on_water])
    t, e = start_estimate(
        req_pos_m[None, :], np.asarray([req_energy_wh]), usv_pos_m, committed_free_s, c, water
    )
    feasible = np.where(e[0] >= c.e_th_wh, 1.0, 0.01)
    return feasible / (1.0 + t[0] / tau_s), t[0]


class OnlineAuction:
    """Scheduler ``auction``: standing winners, new requests auctioned in arrival order."""

    name = "auction"

    def __init__(self, constants: FleetConstants | None = None, tau_s: float = 600.0) -> None:
        self.c = constants or FleetConstants.from_params()
        self.tau_s = tau_s
        self._won: dict[int, tuple[int, float]] = {}  # uav_id -> (usv_id, expected session [s])

    def reset(self) -> None:
        self._won = {}

    def assign(self, requests: Sequence[OpenRequest], usvs: Sequence[USVStatus]) -> tuple[Assignment, ...]:
        open_ids = {q.uav_id for q in requests}
        ids = [u.usv_id for u in usvs]
        self._won = {k: v for k, v in self._won.items() if k in open_ids and v[0] in ids}
        if not requests or not usvs:
            return ()
        upos, free = usvs_arrays(usvs)
        committed = free.copy()
        for usv_id, sess in self._won.values():
            committed[ids.index(usv_id)] += sess
        for q in sorted(requests, key=lambda q: (q.stamp_s, q.uav_id)):
            if q.uav_id in self._won:
                continue
            bids, _ = auction_bids(
                np.asarray(q.pos_m, dtype=float), q.energy_wh, upos, committed, self.c, self.tau_s, q.on_water
            )
            j = int(np.argmax(bids))  # highest bidder wins (ties: lowest index)
            sess = float(self.c.session_s(np.asarray(self.c.e_th_wh + self.c.request_margin_wh)))
            self._won[q.uav_id] = (ids[j], sess)
            committed[j] += sess
        pos, e, _, water = requests_arrays(requests)
        out = []
        for q, p, en, w in zip(requests, pos, e, water, strict=True):
            j = ids.index(self._won[q.uav_id][0])
            t, _ = start_estimate(
                p[None, :], np.asarray([en]), upos[j : j + 1], free[j : j + 1], self.c, w[None]
            )
            meet = intercept_point(upos[j], p, self.c, bool(w))
            out.append(Assignment(q.uav_id, ids[j], (float(meet[0]), float(meet[1])), float(t[0, 0])))
        return tuple(out)

    def plan(
        self,
        requests: Sequence[OpenRequest],
        usvs: Sequence[USVStatus],
        now_s: float,
        uavs: Sequence[UAVStatus] = (),
    ) -> Plan:
        asg = self.assign(requests, usvs)
        return Plan(asg, rendezvous_commands(asg, usvs, requests, self.c))
