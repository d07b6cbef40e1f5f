"""The simulator's side of the faults: it strikes and ends each fault of the plan in simulated time.

:class:`FaultInjector` runs at the start of every world step (before the autopilots tick, so a fault that
strikes at T is what the vehicles see at T). It applies vehicle faults to the autopilots and the world,
puts every vehicle's ground-station links behind the plan's radio model, and tells its sinks (the
simulator's publisher writes ``sar/sim/faults``; the mission kills and restarts agents) each time a fault
strikes or ends. A fault is announced once at its start and once at its end, with where the vehicle was.
"""

from __future__ import annotations

import cmath
from collections.abc import Callable
from dataclasses import dataclass

from seasar.sitl.faults import FaultPlan, FaultWindow, unit_draws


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
            model = plan.radio_for(ap.name)
            if model is not None:
                ap.set_radio(model, plan.gcs_m)

    def step(self, now_ns: int) -> None:
        t = now_ns / 1e9
        while self._todo and self._todo[0].start_s <= t + 1e-9:
            w = self._todo.pop(0)
            self._active.append(w)
            self._apply(w, True, now_ns)
        for w in [w for w in self._active if w.end_s <= t + 1e-9]:
            self._active.remove(w)
            self._apply(w, False, now_ns)

    def active(self, vehicle: str | None = None) -> list[FaultWindow]:
        return [w for w in self._active if vehicle is None or w.vehicle == vehicle]

    def _apply(self, w: FaultWindow, active: bool, now_ns: int) -> None:
        ap = self.by_name.get(w.vehicle)
        n = e = 0.0
        if ap is not None:
            n, e = ap.position_ne()
        text = self._describe(w, active)
        if ap is not None:
            if w.kind == "battery" and active:
                world, i = self.fleet.world, ap.index
                world.uav_energy_wh[i] *= w.value
                world.uav_capacity_wh[i] *= w.value
                ap.text(2, f"Battery fault: {100 * w.value:.0f} % of the pack left")  # MAV_SEVERITY_CRITICAL
            elif w.kind == "glitch":
                u, _ = unit_draws(self.plan.seed, "glitch", w.vehicle, w.start_s)
                ap.fault("glitch", active, cmath.rect(w.value, 2 * cmath.pi * u))
            elif w.kind != "agent":
                ap.fault(w.kind, active, w.value)
        notice = FaultNotice(now_ns, w, active, n, e, text)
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
