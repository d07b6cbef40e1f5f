"""Wireless charging chain (Section 3.3), residual energy Eq. (11) and charging urgency Eq. (12)."""

from __future__ import annotations

from typing import Any

from seasar.sitl.models._xp import namespace
from seasar.sitl.models.params import ChargerParams, UAVParams

Array = Any


def received_power_w(c: ChargerParams) -> float:
    """P_recv = V_in I_in eta_boost eta_coupling eta_rect [W] (Section 3.3)."""
    return c.p_recv_w


def harvested_energy_wh(on_deck: Array, dt_s: float, c: ChargerParams) -> Array:
    """E_har over one step: the integral of P_recv while on a charging deck, ``[B] -> [B]`` Wh."""
    return c.p_recv_w * on_deck * (dt_s / 3600.0)


def residual_energy_wh(prev_wh: Array, harvested_wh: Array, drawn_wh: Array, p: UAVParams) -> Array:
    """Eq. (11), extended with the step's draw: E_rem = min(E_rem' + E_har - E_draw, E_max), ``[B]``.

    The paper's Eq. (11) clamps the charged energy at E_max; the draw of Eq. (10) is subtracted in the same
    step and the result is floored at zero (a pack cannot hold negative energy).
    """
    xp = namespace(prev_wh)
    e = prev_wh + harvested_wh
    e = xp.minimum(e, xp.zeros_like(e) + p.e_max_wh)  # Eq. (11)
    e = e - drawn_wh
    return xp.maximum(e, xp.zeros_like(e))


def charging_urgency(e_rem_wh: Array, p: UAVParams) -> Array:
    """Eq. (12): zeta = 1 - (E_rem - E_th) / E_max, ``[B] -> [B]`` (1.0 at E_th, 0.2 at full for E_th=20 %)."""
    return 1.0 - (e_rem_wh - p.e_th_wh) / p.e_max_wh
