"""``seasar sitl``: start the fleet, print how to connect, run, and stop cleanly.

The launcher owns the process lifetime: it installs SIGINT/SIGTERM handlers that ask the loop to stop at the
next step, and it closes every socket on the way out, so no process or port is left behind.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable
from dataclasses import dataclass, field

from sitl.clock import Pacer
from sitl.fleet import Fleet, LoopOptions
from sitl.scenario import Scenario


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


def run_fleet(
    sc: Scenario,
    duration_s: float,
    opts: LoopOptions,
    quiet: bool = False,
    on_ready: Callable[[Fleet], None] | None = None,
) -> int:
    """Run the fleet for ``duration_s`` simulated seconds; returns a process exit code."""
    stop = StopFlag()
    stop.install()
    try:
        with Fleet(sc) as fleet:
            if not quiet:
                print_connections(fleet)
                mode = "lockstep" if opts.lockstep else "paced"
                speed = f"{opts.speedup:g}x" if opts.speedup else "as fast as possible"
                print(f"seasar sitl: {mode}, {speed}, dt {sc.time.dt_s:g} s, {duration_s:g} s simulated", flush=True)
            if on_ready is not None:
                on_ready(fleet)

            def progress(f: Fleet, p: Pacer) -> None:
                if not quiet:
                    print(progress_line(f, p), flush=True)

            pacer = fleet.run(duration_s, opts, stop=stop, progress=progress, progress_every_s=max(10.0, duration_s / 20))
            if not quiet:
                how = f"stopped by {stop.reason}" if stop.stopped else "done"
                print(f"seasar sitl: {how} at t = {fleet.world.now_s:.1f} s ({pacer.rtf(fleet.world.now_ns):.1f}x real time)")
    finally:
        stop.restore()
    return 130 if stop.stopped and stop.reason == "SIGINT" else 0
