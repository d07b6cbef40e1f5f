"""Scheduler ``follow``: chargers that follow the drift, from predicted demand (issue 33).

On top of the ``assign`` matching of the requests already made (:class:`UrgencyAssignment`), every slot

- **predicts each UAV's request** (:func:`predicted_request`): from its telemetry (position, velocity,
  energy) when its energy will reach the request threshold of :meth:`FleetConstants.request_threshold_wh`
  at the cruise drain, and where it will be then (its search heading, persisting with time constant
  ``heading_tau_s``: a searching UAV turns, so the displacement saturates at ``v tau``);
- **commits a USV to a UAV before its request**: the USVs not serving a request are matched to the UAVs
  predicted to ask within ``lookahead_s`` with scipy's ``linear_sum_assignment``, the cost being the UAV's
  expected transit and wait at its request point (the USV's sail there or its deck's free time past the
  predicted request, whichever is later), plus a small share of the sail; a committed USV steams to the
  predicted point and tracks it, so the UAV asks near a deck that will be free;
- **holds back an assignment to a deck that will be busy** (:meth:`FollowScheduler._defer`): the UAV keeps
  searching instead of flying there to hover, while its USV (the UAV it charges aboard) sails towards it;
  the assignment goes out once the deck will be free about when the UAV arrives;
- **carries a charging UAV towards where it will resume**: a USV with a UAV on deck and no one to
  pre-position for sails, while the UAV charges, towards its drift station (the POC mass, given by the
  agent with :meth:`FollowScheduler.set_stations`), arriving about when the charge ends.

A USV neither serving nor committed is left on its search route (speed 0: the planner ``follow`` routes it
through the high-POC cells near its station). Every constant of the fleet is :class:`FleetConstants`'s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from seasar.autonomy.charging.assign import UrgencyAssignment
from seasar.autonomy.charging.base import (
    Assignment,
    FleetConstants,
    OpenRequest,
    Plan,
    UAVStatus,
    USVCommand,
    USVStatus,
    rendezvous_commands,
)

HEADING_TAU_S = 300.0  # a searching UAV's heading persists about this long (greedy decisions, turns)
LOOKAHEAD_S = 1500.0  # a UAV predicted to ask within this is one to pre-position for
TRACK_SPEED_M_S = 1.0  # the least speed of a pre-positioning command (the agent follows >= 1 m/s)
NEAR_STATION_M = 500.0  # a charging USV this close to its station stays on its route
DEFER_SLACK_S = 120.0  # a request is announced once its deck will be free within this of the UAV's arrival
DEFER_RESERVE_WH = 2.0  # ... and at the latest with this above the critical energy after that slack


def predicted_request(
    pos_m: Sequence[float],
    vel_m_s: Sequence[float],
    energy_wh: float,
    c: FleetConstants,
    dist_to_charger_m: float = 0.0,
    heading_tau_s: float = HEADING_TAU_S,
    area_m: float | None = None,
) -> tuple[float, tuple[float, float]]:
    """When [s from now] and where (north, east) m a UAV will ask for a charge.

    It asks when its energy reaches ``c.request_threshold_wh(dist_to_charger_m)``, draining ``p_cruise_w``
    (Eq. (9) at cruise) meanwhile: ``t = max(E - E_req, 0) / P_cruise``. Its heading persists with time
    constant tau, so it moves ``v tau (1 - exp(-t / tau))`` from where it is (``tau <= 0``: straight on,
    ``v t``); clipped to ``[0, area_m]`` when given.
    """
    e_req = float(c.request_threshold_wh(np.asarray([dist_to_charger_m]))[0])
    t_s = max(energy_wh - e_req, 0.0) / c.p_cruise_w * 3600.0
    reach_s = heading_tau_s * (1.0 - math.exp(-t_s / heading_tau_s)) if heading_tau_s > 0 else t_s
    n = pos_m[0] + vel_m_s[0] * reach_s
    e = pos_m[1] + vel_m_s[1] * reach_s
    if area_m is not None:
        n, e = min(max(n, 0.0), area_m), min(max(e, 0.0), area_m)
    return t_s, (float(n), float(e))


def commit_costs(
    usv_pos_m: np.ndarray,
    ready_s: np.ndarray,
    point_m: np.ndarray,
    t_req_s: np.ndarray,
    usv_speed_m_s: float,
    sail_weight: float = 0.05,
) -> np.ndarray:
    """Cost ``[N, P]`` of committing USV i (at ``usv_pos_m [N, 2]``, deck free in ``ready_s [N]``) to the UAV
    predicted to ask at ``point_m [P, 2]`` in ``t_req_s [P]``: the UAV's expected transit and wait there
    (seconds the USV comes later than the request) plus ``sail_weight`` of the USV's sail time."""
    sail = np.linalg.norm(usv_pos_m[:, None, :] - point_m[None, :, :], axis=-1) / usv_speed_m_s
    late = np.maximum(np.maximum(sail, ready_s[:, None]) - t_req_s[None, :], 0.0)
    return late + sail_weight * sail


class FollowScheduler(UrgencyAssignment):
    """Scheduler ``follow``: ``assign``'s matching of requests, plus predicted demand (module docstring)."""

    name = "follow"

    def __init__(
        self,
        constants: FleetConstants | None = None,
        lookahead_s: float = LOOKAHEAD_S,
        heading_tau_s: float = HEADING_TAU_S,
        area_m: float | None = None,
    ) -> None:
        super().__init__(constants)
        self.lookahead_s, self.heading_tau_s, self.area_m = lookahead_s, heading_tau_s, area_m
        self.stations: np.ndarray = np.zeros((0, 2))
        self.committed: dict[int, int] = {}  # usv -> the UAV it pre-positions for (the latest plan's)

    def reset(self) -> None:
        super().reset()
        self.stations = np.zeros((0, 2))
        self.committed = {}

    def set_stations(self, stations_m: np.ndarray) -> None:
        """The drift stations ``[S, 2]`` (the POC mass, :func:`seasar.autonomy.plan.follow.drift_stations`)."""
        self.stations = np.asarray(stations_m, dtype=float).reshape(-1, 2)

    def predictions(
        self, uavs: Sequence[UAVStatus], requests: Sequence[OpenRequest], usvs: Sequence[USVStatus]
    ) -> list[tuple[int, float, tuple[float, float]]]:
        """(uav id, time to its request, request point) of every UAV in flight that has not asked, due within
        the lookahead; the charger distance of the request rule is to the nearest USV now."""
        asked = {q.uav_id for q in requests}
        upos = np.asarray([u.pos_m for u in usvs], dtype=float).reshape(-1, 2)
        out = []
        for u in uavs:
            if u.on_deck or u.uav_id in asked or u.energy_wh <= 0.0:
                continue
            d = float(np.linalg.norm(upos - np.asarray(u.pos_m), axis=-1).min()) if len(upos) else 0.0
            t, p = predicted_request(
                u.pos_m, u.vel_m_s, u.energy_wh, self.c, d, self.heading_tau_s, self.area_m
            )
            if t <= self.lookahead_s:
                out.append((u.uav_id, t, p))
        return out

    def plan(
        self,
        requests: Sequence[OpenRequest],
        usvs: Sequence[USVStatus],
        now_s: float,
        uavs: Sequence[UAVStatus] = (),
    ) -> Plan:
        matched = self.assign(requests, usvs)
        asg = [a for a in matched if not self._defer(a, requests, usvs)]
        done = {a.uav_id for a in asg}
        moving = {cmd.usv_id: cmd for cmd in self._towards(matched, usvs, requests)}
        busy = {a.usv_id for a in matched}
        free_usvs = [u for u in usvs if u.usv_id not in busy]
        commands = self._commit(free_usvs, self.predictions(uavs, requests, usvs))
        for u in free_usvs:
            if u.usv_id not in commands:
                commands[u.usv_id] = self._carry(u, usvs)
        moving.update(commands)
        return Plan(
            tuple(asg),
            tuple(moving[u.usv_id] for u in usvs),
            tuple(q.uav_id for q in requests if q.uav_id not in done),
        )

    def _defer(self, a: Assignment, requests: Sequence[OpenRequest], usvs: Sequence[USVStatus]) -> bool:
        """Whether to hold back the assignment ``a`` this slot, so that its UAV keeps searching instead of
        flying to a deck that will not be free for a while and hovering there: while the deck (its slot in the
        matching) comes free more than DEFER_SLACK_S after the UAV could arrive, and the UAV, searching on
        for that slack, stays DEFER_RESERVE_WH above the energy at which it makes for a deck on its own
        (``critical_wh``). A UAV waiting on the water is never held back."""
        q = next(r for r in requests if r.uav_id == a.uav_id)
        if q.on_water:
            return False
        u = next(v for v in usvs if v.usv_id == a.usv_id)
        fly_s = float(np.linalg.norm(np.asarray(q.pos_m) - np.asarray(u.pos_m))) / self.c.uav_speed_m_s
        deck_s = a.eta_s - self.c.land_s  # the matching's start of its slot, less the landing
        spare_wh = q.energy_wh - self.c.p_cruise_w * DEFER_SLACK_S / 3600.0 - self.c.critical_wh
        return deck_s - fly_s > DEFER_SLACK_S and spare_wh > DEFER_RESERVE_WH

    def _towards(
        self, matched: Sequence[Assignment], usvs: Sequence[USVStatus], requests: Sequence[OpenRequest]
    ) -> tuple[USVCommand, ...]:
        """The rendezvous commands of every matched request, announced or held back: a USV whose next UAV
        still searches sails towards it, so its deck comes to the UAV (with the UAV it charges aboard)."""
        return rendezvous_commands(matched, usvs, requests, self.c)

    def _commit(
        self, free_usvs: Sequence[USVStatus], pred: list[tuple[int, float, tuple[float, float]]]
    ) -> dict[int, USVCommand]:
        """Match the USVs serving no request to the UAVs predicted to ask; a command for each matched one."""
        self.committed = {}
        if not free_usvs or not pred:
            return {}
        pos = np.asarray([u.pos_m for u in free_usvs], dtype=float)
        ready = np.asarray([max(u.deck_free_s, 0.0) for u in free_usvs])
        pts = np.asarray([p for _, _, p in pred], dtype=float)
        t_req = np.asarray([t for _, t, _ in pred])
        rows, cols = linear_sum_assignment(commit_costs(pos, ready, pts, t_req, self.c.usv_speed_m_s))
        out = {}
        for i, j in zip(rows, cols, strict=True):
            u, (uav_id, t, p) = free_usvs[i], pred[j]
            d = float(np.linalg.norm(pts[j] - pos[i]))
            speed = min(self.c.usv_speed_m_s, max(TRACK_SPEED_M_S, d / max(t, 1.0)))
            out[u.usv_id] = USVCommand(u.usv_id, p, speed)
            self.committed[u.usv_id] = uav_id
        return out

    def _carry(self, u: USVStatus, usvs: Sequence[USVStatus]) -> USVCommand:
        """A USV serving no one and committed to no one: with a UAV charging on deck, towards its station
        (arriving as the charge ends), else back to its search route (speed 0)."""
        hold = USVCommand(u.usv_id, u.pos_m, 0.0)
        if not u.occupied or len(self.stations) == 0:
            return hold
        st = self.station_of(u.usv_id, usvs)
        d = float(np.linalg.norm(st - np.asarray(u.pos_m)))
        if d <= NEAR_STATION_M:
            return hold
        speed = min(self.c.usv_speed_m_s, max(TRACK_SPEED_M_S, d / max(u.deck_free_s, 1.0)))
        return USVCommand(u.usv_id, (float(st[0]), float(st[1])), speed)

    def station_of(self, usv_id: int, usvs: Sequence[USVStatus]) -> np.ndarray:
        """The station of USV ``usv_id``: the fleet's USVs matched to the stations by distance (Hungarian);
        a USV left without one (fewer stations than USVs) takes the nearest."""
        pos = np.asarray([u.pos_m for u in usvs], dtype=float)
        d = np.linalg.norm(pos[:, None, :] - self.stations[None, :, :], axis=-1)
        rows, cols = linear_sum_assignment(d)
        i = [u.usv_id for u in usvs].index(usv_id)
        hit = np.flatnonzero(rows == i)
        j = int(cols[hit[0]]) if hit.size else int(np.argmin(d[i]))
        return self.stations[j]


__all__ = ["FollowScheduler", "commit_costs", "predicted_request"]
