"""What a SAR case's log says: the search's expected probability of success and who was found when.

From the log alone (its scenario, recorded at the start, rebuilds the particles every agent planned on):

* **Expected POS** over time: the cumulative POS (:meth:`seasar.autonomy.driftmap.DriftMap.expected_pos`)
  of the fleet's looks, every look any UAV published on ``sar/uav/<id>/looks`` up to that time (the union
  of the agents' maps: what the fleet as a whole has searched);
* **Found**: each survivor's first ground-truth detection (``sar/sim/truth/detections``: a camera frame
  that reported theta = 1 at its cell), and its USV confirmation (the confirmations of the metrics);
* the times by which half and all of the survivors were found, and how many were found within their
  survival time (counted from the distress);
* **The predicted cloud's region** (where the endurance figures count a UAV as searching): at each time,
  the cells whose POC in the camera's footprint about them (the particles of the case's prior cloud, the one
  every planner drifts before any look, counted over the block a frame at search altitude sees) is at or
  above the level that holds :data:`CLOUD_MASS` of the particles: the highest-density region of the POC a
  UAV there would look at (the footprint smooths the particles' sampling noise, which leaves holes in a
  per-cell count); all the cells with a particle in view when the area holds less than that. Redrawn
  every :data:`REGION_EVERY_S`, from the cloud itself rather than from the looks' posterior, so a region
  searched once stays the cloud's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from seasar.autonomy.driftmap import CloudSpec, DriftMap, cloud_for, frame_pod_of_uavs
from seasar.bridges.zenoh import codecs
from seasar.sitl.models.sensors import footprint_half_cells
from seasar.sitl.scenario import Scenario

POS_EVERY_S = 60.0  # the POS curve's resolution [s of simulated time]
REPORT_AT_S = (3600.0, 7200.0, 14400.0)  # the figures a case reports (1 h, 2 h, 4 h)
CLOUD_MASS = 0.9  # the share of the predicted cloud's mass its region holds (the 90 % region of SAR planning)
REGION_EVERY_S = POS_EVERY_S  # how often the region is redrawn [s]; it drifts some tens of metres meanwhile


def cloud_region(
    positions_m: np.ndarray, cell_m: float, n_cells: int, half_cells: int = 0, mass: float = CLOUD_MASS
) -> np.ndarray:
    """The highest-density region of equally weighted particles ``positions_m [n, 2]`` (north, east, m) seen
    through a square view: ``[n_cells, n_cells]`` bool (row = north index). A cell's level is the count of
    particles in the block of ``half_cells`` cells each side of it (0: the cell alone); the region is the
    cells at or above the largest level whose cells hold at least ``mass`` of all ``n`` particles themselves
    (ties at the level all in). Particles outside the area count in the total but in no cell: if the area
    holds less than ``mass``, every cell with a particle in view is in."""
    n = len(positions_m)
    rc = np.floor(np.asarray(positions_m, dtype=np.float64) / cell_m).astype(np.int64)
    inside = (rc >= 0).all(-1) & (rc < n_cells).all(-1)
    flat = np.bincount(rc[inside, 0] * n_cells + rc[inside, 1], minlength=n_cells * n_cells)
    level = _block_sums(flat.reshape(n_cells, n_cells), half_cells).ravel()
    order = np.argsort(-level, kind="stable")
    k = int(np.searchsorted(np.cumsum(flat[order]), math.ceil(mass * n - 1e-9)))  # the first with enough
    lowest = max(int(level[order[k]]), 1) if k < len(order) else 1
    return (level >= lowest).reshape(n_cells, n_cells)


def _block_sums(counts: np.ndarray, h: int) -> np.ndarray:
    """``[H, W]``: the sum of ``counts [H, W]`` over the block of ``h`` cells each side of each cell (clipped
    at the edges)."""
    if h <= 0:
        return counts
    c = np.pad(counts, ((h + 1, h), (h + 1, h))).cumsum(0).cumsum(1)  # c[i, j]: the sum above-left of it
    w = 2 * h + 1
    return c[w:, w:] - c[:-w, w:] - c[w:, :-w] + c[:-w, :-w]


@dataclass
class SarMetrics:
    """A SAR case's figures (times in simulated seconds from the search start)."""

    survivors: int
    distress_age_s: float
    survival_time_s: float
    pos: list[tuple[float, float]]  # (t_s, expected POS)
    detected_s: dict[int, float]  # survivor id -> first detection
    looks: int

    def pos_at(self, t_s: float) -> float:
        v = 0.0
        for t, x in self.pos:
            if t > t_s:
                break
            v = x
        return v

    def found_by(self, t_s: float) -> int:
        return sum(1 for t in self.detected_s.values() if t <= t_s)

    def time_to_find(self, frac: float) -> float | None:
        """When the first ``frac`` of the survivors were found (None: never)."""
        need = max(1, int(-(-frac * self.survivors // 1))) if self.survivors else 0
        times = sorted(self.detected_s.values())
        return times[need - 1] if 0 < need <= len(times) else None

    @property
    def found_alive(self) -> int:
        return sum(1 for t in self.detected_s.values() if t + self.distress_age_s <= self.survival_time_s)

    def to_dict(self) -> dict[str, Any]:
        return {
            "survivors": self.survivors,
            "looks": self.looks,
            "pos": {f"{t / 3600:g}h": round(self.pos_at(t), 4) for t in REPORT_AT_S},
            "found_frac": {
                f"{t / 3600:g}h": self.found_by(t) / self.survivors if self.survivors else None
                for t in REPORT_AT_S
            },
            "t50_s": self.time_to_find(0.5),
            "t100_s": self.time_to_find(1.0),
            "found_within_survival": self.found_alive,
            "detected_s": {str(k): v for k, v in sorted(self.detected_s.items())},
            "pos_curve": [[t, round(x, 4)] for t, x in self.pos],
        }

    @property
    def end_s(self) -> float:
        return self.pos[-1][0] if self.pos else 0.0

    def summary_lines(self) -> list[str]:
        def f(v: float | None) -> str:
            return "-" if v is None else f"{v / 60:.0f} min"

        n = self.survivors
        at = [t for t in REPORT_AT_S if t <= self.end_s + 1e-6]
        if not at or at[-1] < self.end_s - 1e-6:
            at.append(self.end_s)  # and at the end of a run that is not a report time

        def when(t: float) -> str:
            return f"{t / 3600:g} h" if t in REPORT_AT_S else f"the end ({t / 60:.0f} min)"

        return [
            "survivors  "
            + ", ".join(f"{self.found_by(t)}/{n} found by {when(t)}" for t in at)
            + f"; half found at {f(self.time_to_find(0.5))}, all at {f(self.time_to_find(1.0))}; "
            f"{self.found_alive}/{n} within the survival time",
            "POS        "
            + ", ".join(f"{100 * self.pos_at(t):.1f} % at {when(t)}" for t in at)
            + f" (expected, from the fleet's {self.looks} looks)",
        ]


@dataclass
class SarAccumulator:
    """Fed the decoded messages of a SAR log in time order; :meth:`result` gives :class:`SarMetrics`."""

    sc: Scenario
    map: DriftMap = field(init=False)
    pos: list[tuple[float, float]] = field(default_factory=list)
    detected_s: dict[int, float] = field(default_factory=dict)
    detections: dict[int, tuple[float, float]] = field(default_factory=dict)  # id -> where it was found
    _next_s: float = 0.0
    _region: tuple[int, np.ndarray] | None = None  # (REGION_EVERY_S bin, its cloud_region)

    def __post_init__(self) -> None:
        case = self.sc.sar
        assert case is not None
        g = self.sc.area.grid
        spec = CloudSpec(case, g.size_m, (self.sc.seed,), case.particles, self.sc.time.duration_s + 600.0)
        self.map = DriftMap(
            cloud_for(spec),
            self.sc.camera.detect_p,
            self.sc.camera.false_p,
            g.cell_m,
            self.sc.n_cells,
            frame_pod=frame_pod_of_uavs(self.sc),  # the simulator's detection model (None: the paper's)
        )

    def over_cloud(self, t_s: float, north_m: float, east_m: float) -> bool:
        """Whether a position lies in the predicted cloud's region at ``t_s`` (the module docstring): the
        region of the time's :data:`REGION_EVERY_S` bin, drawn at the bin's start."""
        k = int(t_s // REGION_EVERY_S)
        if self._region is None or self._region[0] != k:
            g = self.sc.area.grid
            half = footprint_half_cells(self.sc.footprint_m, g.cell_m)
            at = self.map.cloud.at(k * REGION_EVERY_S)
            self._region = (k, cloud_region(at, g.cell_m, self.sc.n_cells, half))
        mask = self._region[1]
        r, c = math.floor(north_m / self.map.cell_m), math.floor(east_m / self.map.cell_m)
        return 0 <= r < mask.shape[0] and 0 <= c < mask.shape[1] and bool(mask[r, c])

    def on_message(self, msg: Any, t_s: float) -> None:
        while t_s >= self._next_s:  # the curve holds the POS of the looks before each sample time
            self.pos.append((self._next_s, self.map.expected_pos()))
            self._next_s += POS_EVERY_S
        if isinstance(msg, codecs.Looks):
            self.map.add(msg.looks)
        elif isinstance(msg, codecs.TruthDetections):
            for d in msg.detections:
                if int(d.id) not in self.detected_s:
                    self.detected_s[int(d.id)] = msg.stamp_ns / 1e9
                    self.detections[int(d.id)] = (d.north_m, d.east_m)

    def result(self, end_s: float) -> SarMetrics:
        self.on_message(None, end_s)
        self.pos.append((end_s, self.map.expected_pos()))
        case = self.sc.sar
        assert case is not None
        return SarMetrics(
            case.survivors,
            case.since_distress_s,
            case.survival_time_s,
            self.pos,
            dict(self.detected_s),
            len(self.map),
        )
