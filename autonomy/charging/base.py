"""Scheduler interface types and the fleet constants every charging scheduler and the charging env share.

Everything here is pure: numbers in, numbers out, SI units in the names. The constants are derived once from
``sitl.models.params`` (no second copy of a model): cruise and hover power from Eq. (9) via
``uav_power_w``, the receiving power P_recv of the charger chain (Section 3.3), landing and take-off times
from the autopilot's climb and descent rates.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from seasar.sitl.models.charging import charging_urgency, received_power_w
from seasar.sitl.models.energy import uav_power_w
from seasar.sitl.models.params import ChargerParams, UAVParams, USVParams

# ``docked_on`` of a UAV on the base vessel (the base_vessel world): no MAVLink system id (1-255) is it
BASE_DECK_ID = 256


@dataclass(frozen=True)
class FleetConstants:
    """Derived, scalar constants of one UAV type, one USV type and one charger (all SI, ``_wh`` for Wh).

    ``request_margin_wh`` is the reserve on top of E_th plus the energy to reach a charger at which a UAV
    asks for a charge; ``park_margin_wh`` the reserve on top of E_th, the descent and the hop onto a deck at
    which a UAV still waiting lands on the water (``park_wh``); ``critical_margin_wh`` the reserve at which
    a waiting UAV makes the charging UAV yield the deck, in the env's no-parking ablation only (all argued
    in docs/assumptions.md, ``## SCS charging``).
    """

    e_max_wh: float
    e_th_wh: float
    p_cruise_w: float
    p_hover_w: float
    p_recv_w: float
    uav_speed_m_s: float
    usv_speed_m_s: float
    land_s: float
    climb_s: float
    charge_to_frac: float = 0.9
    request_margin_wh: float = 12.0
    critical_margin_wh: float = 4.0
    park_margin_wh: float = 2.0
    pickup_alt_m: float = 10.0  # a UAV on the water hops onto the deck beside it at this height
    hop_s: float = 9.3  # take-off to pickup_alt_m and descent onto the deck (from_params derives it)
    instant_swap: bool = False  # the instant_swap world: a deck swaps the battery, no time on it charging

    @classmethod
    def from_params(
        cls,
        uav: UAVParams | None = None,
        usv: USVParams | None = None,
        charger: ChargerParams | None = None,
        charge_to_frac: float = 0.9,
        request_margin_wh: float = 12.0,
        critical_margin_wh: float = 4.0,
        park_margin_wh: float = 2.0,
        pickup_alt_m: float = 10.0,
    ) -> FleetConstants:
        uav = uav or UAVParams()
        usv = usv or USVParams()
        charger = charger or ChargerParams()
        p = uav_power_w(np.asarray([uav.cruise_speed_m_s, 0.0]), uav)  # Eq. (9) + P_com at cruise, hover
        drop_m = uav.search_alt_m - usv.deck_height_m
        return cls(
            e_max_wh=uav.e_max_wh,
            e_th_wh=uav.e_th_wh,
            p_cruise_w=float(p[0]),
            p_hover_w=float(p[1]),
            p_recv_w=float(received_power_w(charger)),
            uav_speed_m_s=uav.cruise_speed_m_s,
            usv_speed_m_s=usv.cruise_speed_m_s,
            land_s=drop_m / uav.descent_rate_m_s,
            climb_s=drop_m / uav.climb_rate_m_s,
            charge_to_frac=charge_to_frac,
            request_margin_wh=request_margin_wh,
            critical_margin_wh=critical_margin_wh,
            park_margin_wh=park_margin_wh,
            pickup_alt_m=pickup_alt_m,
            hop_s=pickup_alt_m / uav.climb_rate_m_s
            + (pickup_alt_m - usv.deck_height_m) / uav.descent_rate_m_s,
            instant_swap=charger.instant_swap,
        )

    @property
    def e_land_wh(self) -> float:
        """Energy of one descent onto a deck (hover power over the landing time) [Wh]."""
        return self.p_hover_w * self.land_s / 3600.0

    @property
    def e_climb_wh(self) -> float:
        """Energy of one take-off to the search altitude (hover power over the climb time) [Wh]."""
        return self.p_hover_w * self.climb_s / 3600.0

    @property
    def charge_to_wh(self) -> float:
        return self.charge_to_frac * self.e_max_wh

    @property
    def critical_wh(self) -> float:
        """Energy at which a UAV waiting at a busy deck must land now (E_th + one landing + margin) [Wh]."""
        return self.e_th_wh + 2.0 * self.e_land_wh + self.critical_margin_wh

    @property
    def e_hop_wh(self) -> float:
        """Energy of the hop from the water onto a deck alongside (hover power over ``hop_s``) [Wh]."""
        return self.p_hover_w * self.hop_s / 3600.0

    @property
    def park_wh(self) -> float:
        """Energy at which a UAV still waiting for a deck lands on the water to wait there, motors off: E_th +
        the descent to the water + the later hop onto the deck + a margin [Wh]."""
        return self.e_th_wh + self.e_land_wh + self.e_hop_wh + self.park_margin_wh

    def request_threshold_wh(
        self, dist_to_charger_m: np.ndarray, deck_free_s: np.ndarray | None = None
    ) -> np.ndarray:
        """Residual energy [Wh] at which a UAV asks for a charge: E_th + reach + landing + margin.

        "Reach" is the energy to get onto a charger's deck: cruise over ``dist_to_charger_m`` (the USV
        assumed stationary: the UAV can always do the flying itself) and, when the deck is busy for
        ``deck_free_s`` (the occupant's remaining landing and charge), hover beside it for what is left of
        that time on arrival. With ``deck_free_s`` the distances are ``[..., N]`` (every charger) and the
        charger that takes the UAV soonest counts, ``-> [...]``; without it ``[B] -> [B]`` (free decks).
        The UAV onboard agent and the charging env use this one rule.
        """
        fly_s = np.asarray(dist_to_charger_m, dtype=float) / self.uav_speed_m_s
        need_wh = self.p_cruise_w * fly_s / 3600.0
        if deck_free_s is not None:
            wait_s = np.maximum(np.asarray(deck_free_s, dtype=float) - fly_s, 0.0)
            need_wh = (need_wh + self.p_hover_w * wait_s / 3600.0).min(-1)
        return self.e_th_wh + need_wh + self.e_land_wh + self.request_margin_wh

    def request_threshold_one_wh(self, dist_to_charger_m: list[float], deck_free_s: list[float]) -> float:
        """:meth:`request_threshold_wh` of one UAV over its chargers, on Python floats: the same operations
        in the same order, so the same value to the last bit (an agent asks every period, for a handful of
        chargers, where setting up arrays costs more than the arithmetic)."""
        best = math.inf
        for d, free in zip(dist_to_charger_m, deck_free_s, strict=True):
            fly_s = d / self.uav_speed_m_s
            need = self.p_cruise_w * fly_s / 3600.0 + self.p_hover_w * max(free - fly_s, 0.0) / 3600.0
            best = min(best, need)
        return self.e_th_wh + best + self.e_land_wh + self.request_margin_wh

    def charge_s(self, e_wh: float) -> float:
        """Time [s] a UAV at ``e_wh`` spends charging on a deck to the target level (negative above it; 0 where
        the deck swaps the battery)."""
        if self.instant_swap:
            return 0.0
        return (self.charge_to_wh - e_wh) / self.p_recv_w * 3600.0

    def session_s(self, e_start_wh: np.ndarray) -> np.ndarray:
        """Expected deck time [s] of a UAV that lands with ``e_start_wh``: landing + charge to the target."""
        e = np.minimum(e_start_wh, self.charge_to_wh)
        if self.instant_swap:
            return self.land_s + 0.0 * e
        return self.land_s + (self.charge_to_wh - e) / self.p_recv_w * 3600.0

    def urgency(self, e_rem_wh: np.ndarray) -> np.ndarray:
        """Eq. (12) through ``sitl.models.charging.charging_urgency``."""
        return charging_urgency(
            e_rem_wh, UAVParams(e_max_wh=self.e_max_wh, e_th_frac=self.e_th_wh / self.e_max_wh)
        )


# --------------------------------------------------------------------------------------------------------
# Interface types: what a scheduler receives and returns (the onboard USV agents and the env use the same).
# Positions are local NED (north, east) metres; times are seconds of simulated time.


@dataclass(frozen=True)
class OpenRequest:
    """An open charging request as a scheduler sees it (the USV agent builds it from the UAV's
    ``sar/uav/<id>/charge_request`` message, :class:`seasar.bridges.zenoh.codecs.ChargingRequest`)."""

    uav_id: int
    pos_m: tuple[float, float]
    energy_wh: float
    urgency: float  # Eq. (12)
    stamp_s: float  # time the request was first issued
    on_water: bool = False  # landed on the water to wait (motors off): the USV must come to it


@dataclass(frozen=True)
class UAVStatus:
    """Telemetry of any UAV (requesting or not), for schedulers that pre-position USVs (SCS)."""

    uav_id: int
    pos_m: tuple[float, float]
    energy_wh: float
    on_deck: bool = False
    vel_m_s: tuple[float, float] = (0.0, 0.0)  # (north, east), for schedulers that predict demand (follow)


@dataclass(frozen=True)
class USVStatus:
    """State of one charging USV at planning time.

    ``deck_free_s`` is the time until its deck is free (0 when free: the remaining landing plus charging time
    of the UAV on it otherwise); ``occupied`` is Psi_{i,m} of Eq. (29); ``last_cost_wh`` is E_cost of the
    last slot, Eq. (7).
    """

    usv_id: int
    pos_m: tuple[float, float]
    deck_free_s: float = 0.0
    occupied: bool = False
    last_cost_wh: float = 0.0


@dataclass(frozen=True)
class Assignment:
    """Request ``uav_id`` is served by ``usv_id``; the UAV flies to the USV, ``rendezvous_m`` is where the
    scheduler expects them to meet and ``eta_s`` its estimate of the charging start (from now)."""

    uav_id: int
    usv_id: int
    rendezvous_m: tuple[float, float]
    eta_s: float


@dataclass(frozen=True)
class USVCommand:
    """Where a USV goes over the next planning slot: a target point and the speed to get there."""

    usv_id: int
    target_m: tuple[float, float]
    speed_m_s: float


@dataclass(frozen=True)
class Plan:
    assignments: tuple[Assignment, ...]
    commands: tuple[USVCommand, ...]
    unassigned: tuple[int, ...] = field(default=())  # uav ids left without a USV this slot

    def usv_of(self, uav_id: int) -> int | None:
        for a in self.assignments:
            if a.uav_id == uav_id:
                return a.usv_id
        return None


class Scheduler(Protocol):
    """The charging scheduler contract (see ``autonomy.charging``)."""

    name: str

    def reset(self) -> None:
        """Forget per-mission memory (the auction's standing winners, the hysteresis of the assignment)."""

    def plan(
        self,
        requests: Sequence[OpenRequest],
        usvs: Sequence[USVStatus],
        now_s: float,
        uavs: Sequence[UAVStatus] = (),
    ) -> Plan:
        """Assign every open request to a USV (or leave it unassigned) and command every USV for one slot."""
        ...


# --------------------------------------------------------------------------------------------------------
# Array helpers shared by the classical schedulers (numpy, one fleet: requests [R], USVs [N]).


def start_estimate(
    req_pos_m: np.ndarray,
    req_energy_wh: np.ndarray,
    usv_pos_m: np.ndarray,
    deck_free_s: np.ndarray,
    c: FleetConstants,
    req_on_water: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Estimated charging start [s from now] and energy at start [Wh] for every request x USV, ``[R, N]``.

    A USV with a free deck steams towards the UAV (closing speed v_uav + v_usv); a busy one holds and the
    UAV flies the whole way. Charging starts after the later of arrival and deck-free time plus a landing.
    The UAV cruises (P_cruise, Eq. (9)) until it lands, circling beside a busy deck. A UAV on the water
    (``req_on_water [R]``) draws nothing while it waits: the USV steams to it (also with a UAV on deck) and
    it hops onto the deck (``hop_s``) once that is free.
    """
    d = np.linalg.norm(req_pos_m[:, None, :] - usv_pos_m[None, :, :], axis=-1)  # [R, N]
    free = (deck_free_s <= 0.0)[None, :]
    closing = np.where(free, c.uav_speed_m_s + c.usv_speed_m_s, c.uav_speed_m_s)
    t_arrive = d / closing
    t_wait = np.maximum(t_arrive, deck_free_s[None, :])
    e_start = req_energy_wh[:, None] - c.p_cruise_w * t_wait / 3600.0 - c.e_land_wh
    t_start = t_wait + c.land_s
    if req_on_water is not None and np.any(req_on_water):
        water = np.asarray(req_on_water, dtype=bool)[:, None]
        t_water = np.maximum(d / c.usv_speed_m_s, deck_free_s[None, :]) + c.hop_s
        e_water = req_energy_wh[:, None] - c.e_hop_wh
        t_start = np.where(water, t_water, t_start)
        e_start = np.where(water, e_water, e_start)
    return t_start, e_start


def intercept_point(
    usv_pos_m: np.ndarray, uav_pos_m: np.ndarray, c: FleetConstants, uav_on_water: bool = False
) -> np.ndarray:
    """Where a USV and a UAV flying straight at each other meet, ``[..., 2]`` (the rendezvous); a UAV
    waiting on the water does not move, so the USV meets it where it floats."""
    if uav_on_water:
        return np.asarray(uav_pos_m, dtype=float)
    share = c.usv_speed_m_s / (c.usv_speed_m_s + c.uav_speed_m_s)
    return usv_pos_m + (uav_pos_m - usv_pos_m) * share


def requests_arrays(
    requests: Sequence[OpenRequest],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Positions ``[R, 2]``, energies ``[R]``, urgencies ``[R]`` and on-water flags ``[R]`` of requests."""
    pos = np.asarray([r.pos_m for r in requests], dtype=float).reshape(-1, 2)
    e = np.asarray([r.energy_wh for r in requests], dtype=float)
    z = np.asarray([r.urgency for r in requests], dtype=float)
    water = np.asarray([r.on_water for r in requests], dtype=bool)
    return pos, e, z, water


def usvs_arrays(usvs: Sequence[USVStatus]) -> tuple[np.ndarray, np.ndarray]:
    pos = np.asarray([u.pos_m for u in usvs], dtype=float).reshape(-1, 2)
    free = np.asarray([u.deck_free_s for u in usvs], dtype=float)
    return pos, free


def rendezvous_commands(
    assignments: Sequence[Assignment],
    usvs: Sequence[USVStatus],
    requests: Sequence[OpenRequest],
    c: FleetConstants,
) -> tuple[USVCommand, ...]:
    """Classical movement: a USV with assigned UAVs steams at cruise to the intercept point with the first
    (earliest-start) of them, keeping a steady course with a UAV on deck; an unassigned USV holds (speed 0)."""
    by_uav = {r.uav_id: r for r in requests}
    cmds = []
    for u in usvs:
        mine = sorted((a for a in assignments if a.usv_id == u.usv_id), key=lambda a: a.eta_s)
        if mine:
            r = by_uav[mine[0].uav_id]
            tgt = intercept_point(np.asarray(u.pos_m), np.asarray(r.pos_m), c, r.on_water)
            cmds.append(USVCommand(u.usv_id, (float(tgt[0]), float(tgt[1])), c.usv_speed_m_s))
        else:
            cmds.append(USVCommand(u.usv_id, u.pos_m, 0.0))
    return tuple(cmds)
