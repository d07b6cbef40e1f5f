"""Process-lifetime helpers of ``seasar sitl`` (the mission itself is :mod:`seasar.mission`).

SIGINT/SIGTERM ask the loop to stop at the next step (:class:`StopFlag`); the mission then stops its agents
and closes every socket and the log on the way out, so no process or port is left behind.
"""

from __future__ import annotations

import signal
import sys
from dataclasses import dataclass, field

from seasar.sitl.clock import Pacer
from seasar.sitl.fleet import Fleet


@dataclass
class StopFlag:
    """Set by a signal handler; polled by the loop once per step."""

    stopped: bool = False
    reason: str = ""
    _old: dict = field(default_factory=dict)

    def __call__(self) -> bool:
        return self.stopped

    def install(self) -> None:
        def handler(signum: int, _frame: object) -> None:
            self.stopped = True
            self.reason = signal.Signals(signum).name

        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, handler)

    def restore(self) -> None:
        for sig, h in self._old.items():
            signal.signal(sig, h)
        self._old.clear()


def print_connections(fleet: Fleet, out=sys.stdout) -> None:  # noqa: ANN001
    print(f"seasar sitl: {len(fleet.uavs)} UAVs, {len(fleet.usvs)} USVs, seed {fleet.sc.seed}", file=out)
    for ap in fleet.vehicles:
        print(f"  {ap.name:<8} sysid {ap.sysid:<3} {ap.connection_string()}", file=out)
    out.flush()


def progress_line(fleet: Fleet, pacer: Pacer) -> str:
    w = fleet.world
    batt = ""
    if fleet.uavs:
        pct = 100.0 * w.uav_energy_wh / fleet.sc.uav.e_max_wh
        batt = f"  UAV battery min {pct.min():5.1f} %  airborne {int(w.uav_airborne.sum())}/{len(fleet.uavs)}"
    return f"  t = {w.now_s:8.1f} s sim   {pacer.rtf(w.now_ns):7.1f}x real time{batt}"
