"""The simulator's side of the faults: it strikes and ends each fault of the plan in simulated time.

:class:`FaultInjector` runs at the start of every world step (before the autopilots tick, so a fault that
strikes at T is what the vehicles see at T). It applies vehicle faults to the autopilots and the world,
puts every vehicle's ground-station links behind the plan's radio model, and tells its sinks (the
simulator's publisher writes ``sar/sim/faults``; the mission kills and restarts agents) each time a fault
strikes or ends. A fault is announced once at its start and once at its end, with where the vehicle was.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Callable
from dataclasses import dataclass

from seasar.bridges.mavlink import mav
from seasar.sitl.faults import FaultPlan, FaultWindow, LinkFault, LinkModel, unit_draws


@dataclass(frozen=True)
class FaultNotice:
    """A fault strikes (``active``) or ends at ``now_ns``."""

    now_ns: int
    window: FaultWindow
    active: bool
    north_m: float = 0.0
    east_m: float = 0.0
    text: str = ""


FaultSink = Callable[[FaultNotice], None]


class FaultInjector:
    def __init__(self, fleet, plan: FaultPlan) -> None:  # noqa: ANN001 - sitl.fleet.Fleet (imports us)
        self.fleet = fleet
        self.plan = plan
        self.by_name = {ap.name: ap for ap in fleet.vehicles}
        self._todo = sorted(plan.windows, key=lambda w: (w.start_s, w.vehicle, w.kind, w.spec))
        self._active: list[FaultWindow] = []
        self.sinks: list[FaultSink] = []
        self.notices: list[FaultNotice] = []
        for ap in fleet.vehicles:
            ap.live_fault = self.live
            model = plan.radio_for(ap.name)
            if model is not None:
                ap.set_radio(model, plan.gcs_m)

    def step(self, now_ns: int) -> None:
        t = now_ns / 1e9
        while self._todo and self._todo[0].start_s <= t + 1e-9:
            w = self._todo.pop(0)
            self._active.append(w)
            self._apply(w, True, now_ns)
        for w in [w for w in self._active if w.end_s <= t + 1e-9] if self._active else ():
            self._active.remove(w)
            self._apply(w, False, now_ns)

    def live(self, ap, name: str, value: float) -> None:  # noqa: ANN001 - an Autopilot
        """A ground station set one of ``ap``'s ``SIM_*`` parameters: strike (or end) that fault now, announced
        like a planned one (its spec names the parameter)."""
        now_ns = self.fleet.world.now_ns
        t = now_ns / 1e9
        spec = f"{ap.name.replace('/', '')}:param {name}={value:g}"
        if name == "SIM_GPS_DISABLE":
            kind, active, v = "gps", value >= 0.5, 0.0
        elif name == "SIM_ENGINE_FAIL":
            kind = "motor" if ap.KIND == "uav" else "engine"
            active, v = value >= 0.5, 0.0
            if not active and kind == "motor":
                return  # motors do not come back to a UAV in the water
        elif name in ("SIM_GPS_GLITCH_N", "SIM_GPS_GLITCH_E"):
            dn, de = (ap.params[k].value for k in ("SIM_GPS_GLITCH_N", "SIM_GPS_GLITCH_E"))
            kind, v = "glitch", complex(dn, de)
            active = bool(dn or de)
        elif name == "SIM_LINK_LOSS":
            kind, active, v = "link", value > 0, float(value)
            faults = tuple(f for f in self.plan.links if f.applies(ap.name))
            if active:
                faults += (LinkFault(ap.name, loss=float(value), start_s=t, spec=spec),)
            ap.set_radio(LinkModel(self.plan.seed, faults) if faults else None, self.plan.gcs_m)
        else:
            return
        w = FaultWindow(ap.name, kind, t, math.inf, abs(v) if isinstance(v, complex) else v, spec)
        if kind != "link":
            ap.fault(kind, active, v)
        self._announce(w, active, now_ns, ap)

    def _apply(self, w: FaultWindow, active: bool, now_ns: int) -> None:
        ap = self.by_name.get(w.vehicle)
        if ap is not None:
            if w.kind == "battery" and active:
                world, i = self.fleet.world, ap.index
                world.uav_energy_wh[i] *= w.value
                world.uav_capacity_wh[i] *= w.value
                ap.text(mav.MAV_SEVERITY_CRITICAL, f"Battery fault: {100 * w.value:.0f} % of the pack left")
            elif w.kind == "glitch":
                u, _ = unit_draws(self.plan.seed, "glitch", w.vehicle, w.start_s)
                ap.fault("glitch", active, cmath.rect(w.value, 2 * cmath.pi * u))
            elif w.kind != "agent":
                ap.fault(w.kind, active, w.value)
        self._announce(w, active, now_ns, ap)

    def _announce(self, w: FaultWindow, active: bool, now_ns: int, ap) -> None:  # noqa: ANN001
        """Tell the sinks that ``w`` struck or ended, with where its vehicle (``ap``, None for all) was."""
        n, e = ap.position_ne() if ap is not None else (0.0, 0.0)
        notice = FaultNotice(now_ns, w, active, n, e, self._describe(w, active))
        self.notices.append(notice)
        for sink in self.sinks:
            sink(notice)

    @staticmethod
    def _describe(w: FaultWindow, active: bool) -> str:
        who = "every vehicle" if w.vehicle == "all" else w.vehicle.replace("/", " ").upper()
        if not active:
            return {"agent": f"{who}: agent restarted"}.get(w.kind, f"{who}: {w.kind} fault over ({w.spec})")
        return {
            "link": f"{who}: radio impaired ({w.spec})",
            "motor": f"{who}: motor failure, ditching",
            "battery": f"{who}: battery fault, {100 * w.value:.0f} % of the pack left",
            "gps": f"{who}: GPS lost",
            "glitch": f"{who}: GPS glitch of {w.value:.0f} m",
            "engine": f"{who}: engine failure, drifting",
            "agent": f"{who}: agent crashed (restart in {w.value:.0f} s)",
        }[w.kind]


__all__ = ["FaultInjector", "FaultNotice", "FaultSink"]
