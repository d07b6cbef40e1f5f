"""MAVLink -> Zenoh telemetry: a vehicle's state as a :class:`VehicleState` on ``sar/<kind>/<id>/telemetry``.

:func:`state_from_mavlink` turns the latest MAVLink messages of one vehicle into a state record; onboard
agents publish their own vehicle's state with it (as a companion computer would), and
:class:`TelemetryBridge` does it for every vehicle of a fleet from the ground side (``seasar bridge``), for
runs without agents or for vehicles whose agent is down.
"""

from __future__ import annotations

import select
from collections.abc import Callable, Sequence
from typing import Any

from seasar.bridges.mavlink import mav
from seasar.bridges.mavlink_client import VehicleClient
from seasar.bridges.zenoh import keys
from seasar.bridges.zenoh.bus import Publisher
from seasar.bridges.zenoh.codecs import LandedState, VehicleState


def state_from_mavlink(
    client: VehicleClient, stamp_ns: int, e_max_wh: float, docked_on: int = 0, standby: bool = False
) -> VehicleState | None:
    """The vehicle's state from ``client.latest``; None until position and heartbeat have arrived.

    ``e_max_wh`` is the vehicle's battery capacity. A UAV's residual energy is ``battery_remaining`` (%)
    of it (its pack is also charged, so the energy drawn alone does not give the residual); a USV only
    draws, so its residual is the capacity less ``energy_consumed`` (hJ), exact to 0.03 Wh, where 1 % of a
    large store would hide a mission's worth of sailing. ``docked_on`` (the USV's system id) is what the
    onboard agent knows, since MAVLink does not say on which deck a UAV sits.
    """
    lt = client.latest
    gp, lp, hb = lt.get("GLOBAL_POSITION_INT"), lt.get("LOCAL_POSITION_NED"), lt.get("HEARTBEAT")
    if gp is None or lp is None or hb is None:
        return None
    att, batt, ext = lt.get("ATTITUDE"), lt.get("BATTERY_STATUS"), lt.get("EXTENDED_SYS_STATE")
    pct = float(batt.battery_remaining) if batt is not None and batt.battery_remaining >= 0 else 0.0
    energy_wh = pct / 100.0 * e_max_wh
    if hb.type == mav.MAV_TYPE_SURFACE_BOAT and batt is not None and batt.energy_consumed >= 0:
        energy_wh = e_max_wh - batt.energy_consumed / 36.0
    landed = (
        LandedState(ext.landed_state) if ext is not None and ext.landed_state in range(5) else LandedState(0)
    )
    return VehicleState(
        stamp_ns=int(stamp_ns),
        system_id=hb.get_srcSystem(),
        north_m=float(lp.x),
        east_m=float(lp.y),
        down_m=float(lp.z),
        lat_deg=gp.lat / 1e7,
        lon_deg=gp.lon / 1e7,
        alt_m=gp.alt / 1000.0,
        vn_m_s=float(lp.vx),
        ve_m_s=float(lp.vy),
        vd_m_s=float(lp.vz),
        roll_rad=float(att.roll) if att is not None else 0.0,
        pitch_rad=float(att.pitch) if att is not None else 0.0,
        yaw_rad=float(att.yaw) if att is not None else 0.0,
        battery_wh=energy_wh,
        battery_pct=pct,
        mode=int(hb.custom_mode),
        mode_name=client.mode_name(),
        armed=bool(hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED),
        landed_state=landed,
        charging=batt is not None and batt.charge_state == mav.MAV_BATTERY_CHARGE_STATE_CHARGING,
        docked_on=int(docked_on),
        disabled=hb.system_status == mav.MAV_STATE_EMERGENCY,
        agent_standby=standby,
    )


class TelemetryBridge:
    """Ground-side bridge for many vehicles: one MAVLink link each, one state per second of vehicle time."""

    def __init__(self, session: Any, vehicles: Sequence[tuple[str, int, str]], e_max_wh: float,
                 period_ms: int = 1000) -> None:  # fmt: skip
        """``vehicles``: ``(kind, sysid, mavlink address)`` triples."""
        self.links = [(k, sid, VehicleClient(addr, sysid=254)) for k, sid, addr in vehicles]
        self.pubs = {sid: Publisher(session, keys.telemetry(k, sid)) for k, sid, _ in vehicles}
        self.e_max_wh = e_max_wh
        self.period_ms = period_ms
        self._last_ms: dict[int, int] = {}
        self.published = 0

    def connect(self) -> None:
        for _, _, c in self.links:
            c.send_heartbeat()

    def service(self, timeout_s: float = 0.05, stop: Callable[[], bool] = lambda: False) -> None:
        """Poll every link once (waiting up to ``timeout_s``) and publish the states that are due."""
        socks = [c.link.sock for _, _, c in self.links]
        select.select(socks, [], [], timeout_s)
        for _kind, sid, c in self.links:
            c.poll(0)
            t = c.vehicle_time_ms
            if t < 0 or t - self._last_ms.get(sid, -(10**12)) < self.period_ms:
                continue
            state = state_from_mavlink(c, t * 1_000_000, self.e_max_wh)
            if state is not None:
                self.pubs[sid].put(state)
                self._last_ms[sid] = t
                self.published += 1

    def close(self) -> None:
        for _, _, c in self.links:
            c.close()
