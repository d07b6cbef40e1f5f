"""Simulated time and the one place that reads the wall clock.

Simulated time is an integer nanosecond count advanced by the world step; everything in the simulator and
the agents (heartbeats, stream rates, failsafe timeouts) reads that. :class:`Pacer` is the single loop
component allowed to look at the wall clock: it sleeps to hold a speedup factor in paced mode, measures the
real-time factor, and bounds how long lockstep waits for a participant that may have died.

A speedup is one number, read the same everywhere (:func:`speedup_of`): N > 0 paces the run at N x real
time; 0 (:data:`UNPACED`) does not pace it at all, the simulator steps as fast as the machine lets it. ``None``
is read as 0, so a :class:`Pacer` or ``sitl.fleet.LoopOptions`` left unset is unpaced. Only the command line
has a default of its own: ``seasar sitl`` with neither ``--speedup`` nor ``--lockstep`` runs at real time
(:data:`REAL_TIME`), for watching. An unpaced run does not wait for the agents' decisions (lockstep is the
mode for as fast as possible with agents); it waits only for them to start (``LoopOptions.onboard_peers``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

UNPACED = 0.0
"""The speedup of a run that is not paced: as fast as the machine goes (``--speedup 0``)."""
REAL_TIME = 1.0
"""The speedup ``seasar sitl`` paces at without ``--speedup`` or ``--lockstep``."""


def speedup_of(speedup: float | None) -> float:
    """The speedup factor ``speedup`` means: itself if > 0, :data:`UNPACED` for 0 or None; ValueError for a
    negative or non-finite one."""
    if speedup is None:
        return UNPACED
    v = float(speedup)
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"speedup: must be a finite number >= 0 (0: unpaced), got {speedup!r}")
    return v


@dataclass
class Pacer:
    """Holds ``speedup`` x real time (0 or None: unpaced, see :func:`speedup_of`)."""

    speedup: float | None = UNPACED
    held_s: float = 0.0  # wall seconds lockstep has held the fleet for its participants

    def __post_init__(self) -> None:
        self.speedup = speedup_of(self.speedup)
        self._t0 = time.monotonic()
        self._sim0_ns = 0

    def start(self, sim_ns: int) -> None:
        self._t0 = time.monotonic()
        self._sim0_ns = sim_ns

    def wall_elapsed_s(self) -> float:
        return time.monotonic() - self._t0

    def pace(self, sim_ns: int) -> None:
        """Sleep until the wall clock catches up with ``sim_ns`` at the speedup (no-op when unpaced)."""
        delay = self.remaining_s(sim_ns)
        if delay > 0:
            time.sleep(delay)

    def remaining_s(self, sim_ns: int) -> float:
        """Wall seconds until the speedup is due to reach ``sim_ns`` (0 or less: due; 0 when unpaced)."""
        if not self.speedup:  # UNPACED
            return 0.0
        return self._t0 + (sim_ns - self._sim0_ns) / 1e9 / self.speedup - time.monotonic()

    def rtf(self, sim_ns: int) -> float:
        """Real-time factor so far: simulated seconds per wall second."""
        wall = self.wall_elapsed_s()
        return (sim_ns - self._sim0_ns) / 1e9 / wall if wall > 0 else float("inf")

    def held(self, since: float) -> None:
        """Count the wall time from ``since`` (a :meth:`deadline` of 0 s) as lockstep holding the fleet."""
        self.held_s += time.monotonic() - since

    @staticmethod
    def deadline(seconds: float) -> float:
        """A wall-clock deadline ``seconds`` from now (for lockstep's dead-participant bound)."""
        return time.monotonic() + seconds

    @staticmethod
    def expired(deadline: float) -> bool:
        return time.monotonic() >= deadline
