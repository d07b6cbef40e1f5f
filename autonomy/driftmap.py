"""The predictive probability map of a SAR case: Monte Carlo particles and the set of looks.

What every planner of a run knows is the case (the datum, its error, the objects, the time since the
distress) and one forecast of the wind and current (:func:`seasar.sitl.sar.forecast_forcing`). From those,
:class:`ParticleCloud` draws ``n`` particles as SAROPS does: positions about the datum at the distress,
a Leeway class and its coefficient errors each, and each its own draw of the forecast error (so the cloud
spreads with the forecast's uncertainty); they drift under the forecast to the search start and on to the
horizon. The cloud is a pure function of the case, the forecast and the seed: every agent computes the same
particles and the same trajectories.

The map's state is the set of its *looks* (camera frames: a UAV, a time, the cells in view, theta per cell,
:class:`seasar.bridges.zenoh.codecs.Look`). A particle's weight is the product of the likelihoods of the
looks that saw it, the paper's d/f sensor (Eq. (1)): a look whose cell holds the particle reports theta = 1
with probability d, a look elsewhere with f, so against "no survivor there" a particle seen ``n(+)`` times
positive and ``n(-)`` times negative has the likelihood ratio ``(d/f)^n(+) ((1-d)/(1-f))^n(-)`` (the log
form is minus Eq. (14)'s Q, along the particle's trajectory instead of in a fixed cell). :class:`DriftMap`
keeps those two integer counts per particle, so fusing a neighbour's map is the union of look sets: a
look already held changes nothing, and the order of arrival does not matter (integer sums), which makes
fusion exact under delays and repetition. Detecting by sweep width (``[camera] detection = "sweep_width"``,
:mod:`seasar.sitl.models.detection`) the likelihood is the simulator's: a frame of UAV u finds a particle
of class c in its cell with ``pod[u, c]`` and false alarms come with f, so theta = 1 there has
``1 - (1 - pod)(1 - f)``; the counts are then kept per distinct POD row of the fleet (still integers).

From the counts:

* the probability of containment (POC) of each cell at a time, of a survivor not yet detected: the
  posterior of the particles there that no look saw with theta = 1 (a survivor where a look said 1 would
  have been detected then), normalised over those particles;
* the expected probability of success so far, ``POS = 1 - mean_i (1 - d)^n_i`` with ``n_i`` the looks that
  covered particle i: the chance that the looks made would have detected a survivor drawn from the case
  (Koopman's cumulative POS, what SAROPS reports for a search plan).

Trajectories are recorded every ``record_s`` and a particle's position between records is the straight
line between them (that is the model's definition, the same for everyone).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from seasar.bridges.zenoh.codecs import Look
from seasar.sitl.forcing import Members, draw_members, open_forcing
from seasar.sitl.models.detection import theta_one_p
from seasar.sitl.models.leeway import CLASS_NAMES, LeewayObjects, draw_objects, jibe, leeway_velocity_m_s
from seasar.sitl.readers.grid import GridPoints, GridReader
from seasar.sitl.sar import SARCase, draw_datum, draw_field_errors, forecast_error
from seasar.sitl.scenario import Scenario

RECORD_S = 120.0  # trajectory record interval [s]
_SALT = 0xD81F7  # the particles' seed stream, apart from the world's and the forecast's


@dataclass(frozen=True)
class CloudSpec:
    """Everything a cloud depends on (its cache key): ``n`` particles for each seed of ``seeds`` (one seed:
    one run's planner; several: the batched env, one group of particles per environment)."""

    case: SARCase
    size_m: float
    seeds: tuple[int, ...]
    n: int
    horizon_s: float


class ParticleCloud:
    """The particles of a case and their trajectories from the search start (t = 0) to ``horizon_s``.

    Group ``g`` (``n`` particles, ``traj[:, g * n:(g + 1) * n]``) is the planner of a run of seed
    ``seeds[g]``: the run's forecast (:func:`seasar.sitl.sar.forecast_error`) with each particle's own draw of
    the forecast's spread on top. Both act linearly on the true forcing's parts (a turn and a scale of the
    uniform part, a scale of the eddies, an offset of the current; for a forecast file's grid, a turn and a
    scale of the whole wind, a scale and an offset of the whole current: ``Reader.parts``), so all groups
    drift in one batch. A quantity read from an ensemble file takes its spread from the ensemble instead:
    each particle drifts in a member of its own, drawn from a stream of its own (``members``). A particle
    whose step would end on land strands where it was (``stranded [G n]``). A forecast grid is read in single
    precision (:meth:`seasar.sitl.readers.grid.GridReader.locate`, the Leeway model after it in double), the
    stranding check's location of the current serving the next step's current too.
    """

    def __init__(self, spec: CloudSpec) -> None:
        self.spec = spec
        case = spec.case
        n, g = spec.n, len(spec.seeds)
        forcing = open_forcing(case, spec.size_m)  # the truth's readers, which the errors act on
        wind, current = forcing.wind_reader, forcing.current_reader
        ws, wt, cs, co, pos, cls, rngs = [], [], [], [], [], [], []
        for seed in spec.seeds:
            run = forecast_error(case, seed)
            rng = np.random.default_rng(np.random.SeedSequence([seed, _SALT]))
            pws, pwt, pcs, pco = draw_field_errors(case.forecast, rng, n)
            ws.append(run.wind_scale * pws)
            wt.append(np.radians(run.wind_turn_deg) + pwt)
            cs.append(run.current_scale * pcs)
            co.append(pcs[:, None] * np.asarray(run.current_offset_m_s)[None, :] + pco)
            pos.append(draw_datum(case, rng, n))
            cls.append(rng.choice(len(CLASS_NAMES), size=n, p=case.class_weights))
            rngs.append(rng)
        w_scale, w_turn, c_scale, c_off = (np.concatenate(x) for x in (ws, wt, cs, co))
        pos = np.concatenate(pos)
        objs = [draw_objects(c, r) for c, r in zip(cls, rngs, strict=True)]
        objs = LeewayObjects.concatenate(objs)
        jibes = np.random.default_rng(np.random.SeedSequence([*spec.seeds, _SALT, len(spec.seeds)]))
        cos, sin = np.cos(w_turn), np.sin(w_turn)
        member_rngs = [np.random.default_rng(np.random.SeedSequence([s, _SALT, 1])) for s in spec.seeds]
        self.members = Members.concatenate([draw_members(forcing, r, n) for r in member_rngs])  # [G n]
        wm, cm = self.members.wind, self.members.current
        land = forcing.has_land
        self.stranded = np.zeros(n * g, dtype=bool)

        # a current on a grid with the land mask: the positions located once for the stranding check and the
        # next step's current (a stranded particle's current is never used: it stays where it was)
        located = land and isinstance(current, GridReader) and current.has_land
        grid_wind, grid_current = isinstance(wind, GridReader), isinstance(current, GridReader)
        other_land = [r for r in (wind, current) if r.has_land and not (located and r is current)]

        def velocity(p: np.ndarray, t: float, pts: GridPoints | None) -> np.ndarray:
            # a grid read in single precision (the arithmetic after it in double)
            if grid_wind:
                wu, we = wind.at_points(t, wind.locate(p, np.float32), wm), None
            elif wm is not None:
                wu, we = wind.at(t, p, wm), None
            else:
                wu, we = wind.parts(t, p)
            if wm is not None:
                w = wu.astype(np.float64, copy=False)  # Leeway's model in double
            else:
                # the uniform part turned clockwise by each particle's angle, then all of it scaled
                wn, wee = wu[..., 0] * cos - wu[..., 1] * sin, wu[..., 0] * sin + wu[..., 1] * cos
                if we is not None:
                    wn, wee = wn + we[:, 0], wee + we[:, 1]
                w = np.stack([w_scale * wn, w_scale * wee], -1)
            if grid_current:
                cur = current.at_points(t, current.locate(p, np.float32) if pts is None else pts, cm)
                if cm is None:
                    cur = c_scale[:, None] * cur + c_off
            elif cm is not None:
                cur = current.at(t, p, cm)
            else:
                cu, ce = current.parts(t, p)
                cur = c_scale[:, None] * (cu if ce is None else cu + ce) + c_off
            return cur + leeway_velocity_m_s(objs, w)

        pts: list[GridPoints | None] = [None]  # the current's located positions p, where ``located``

        def advance(p: np.ndarray, t: float, t_end: float) -> tuple[np.ndarray, float]:
            while t < t_end - 1e-9:
                dt = min(case.drift_step_s, t_end - t)
                q = p + velocity(p, t, pts[0]) * dt
                if land:
                    if located:
                        pts[0] = current.locate(q, np.float32)
                        self.stranded |= current.land_points(pts[0])
                    for r in other_land:
                        self.stranded |= r.land(q)
                    if self.stranded.any():
                        q = np.where(self.stranded[:, None], p, q)
                p = q
                jibe(objs, jibes.random(len(p)), dt, case.jibe_per_hour)
                t += dt
            return p, t

        pos, t = advance(pos, -case.since_distress_s, 0.0)  # from the distress to the search start
        self.record_s = RECORD_S
        n_rec = int(math.ceil(spec.horizon_s / RECORD_S)) + 1
        traj = np.empty((n_rec, n * g, 2), dtype=np.float32)
        traj[0] = pos
        for k in range(1, n_rec):
            pos, t = advance(pos, t, k * RECORD_S)
            traj[k] = pos
        self.traj = traj  # [R, G n, 2] (north, east) m at t = k * record_s
        self.classes = objs.cls
        steps = np.linalg.norm(np.diff(traj, axis=0), axis=-1) if n_rec > 1 else np.zeros((1, n))
        # the farthest a particle goes in one record
        self.max_record_step_m = float(steps.max()) if steps.size else 0.0
        # each group's datum (centroid) and 90 % radius at every record, for datum() between them
        grouped = traj.reshape(n_rec, g, n, 2)
        self._centroid = grouped.mean(2, dtype=np.float64)  # [R, G, 2]
        dev = np.linalg.norm(grouped - self._centroid[:, :, None, :].astype(np.float32), axis=-1)  # [R, G, n]
        self._r90 = np.quantile(dev, 0.9, axis=2)  # [R, G]

    @property
    def n(self) -> int:
        return self.traj.shape[1]

    @property
    def horizon_s(self) -> float:
        return (self.traj.shape[0] - 1) * self.record_s

    def at(self, t_s: float, idx: np.ndarray | None = None) -> np.ndarray:
        """Positions ``[n, 2]`` (or of the particles ``idx``) at ``t_s``: straight between records, held
        before 0 and after the horizon."""
        traj = self.traj
        pick = slice(None) if idx is None else idx
        if traj.shape[0] == 1:
            return traj[0, pick]
        x = min(max(t_s, 0.0), self.horizon_s) / self.record_s
        k = min(int(x), traj.shape[0] - 2)
        a = np.float32(x - k)
        return traj[k, pick] * (1.0 - a) + traj[k + 1, pick] * a

    @functools.lru_cache(maxsize=8)  # noqa: B019 - a cloud lives as long as its process; few records at a time
    def cell_index(self, k: int, cell_m: float, n_cells: int) -> tuple[np.ndarray, np.ndarray]:
        """Particles sorted by their flat cell at record ``k``: ``(order [n], sorted cells [n])``, for finding
        the particles near a look without touching the others. A particle outside the area counts in the
        nearest edge cell (it may drift in by the time of a look)."""
        rc = np.floor(self.traj[k] / cell_m).astype(np.int64).clip(0, n_cells - 1)
        flat = rc[:, 0] * n_cells + rc[:, 1]
        order = np.argsort(flat, kind="stable")
        return order, flat[order]

    def datum(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per group ``[G]``: the drifted datum at ``t_s`` (the group's centroid, ``[G, 2]``), its drift
        velocity (``[G, 2]`` m/s, over the record interval holding ``t_s``) and the radius about it that holds
        90 % of the group's particles (``[G]``, the search radius a coordinator sizes patterns by); straight
        between records, as the particles are."""
        r = self._centroid.shape[0]
        if r == 1:
            return self._centroid[0], np.zeros_like(self._centroid[0]), self._r90[0]
        x = min(max(t_s, 0.0), self.horizon_s) / self.record_s
        k = min(int(x), r - 2)
        a = x - k
        c = self._centroid[k] * (1.0 - a) + self._centroid[k + 1] * a
        vel = (self._centroid[k + 1] - self._centroid[k]) / self.record_s
        return c, vel, self._r90[k] * (1.0 - a) + self._r90[k + 1] * a


@functools.lru_cache(maxsize=4)
def cloud_for(spec: CloudSpec) -> ParticleCloud:
    """The cloud of ``spec``, built once per process (the agents of one process share it; it is read-only)."""
    return ParticleCloud(spec)


class DriftMap:
    """One agent's predictive map: a cloud and the looks it holds (see the module docstring)."""

    def __init__(
        self,
        cloud: ParticleCloud,
        detect_p: float,
        false_p: float,
        cell_m: float,
        n_cells: int,
        frame_pod: dict[int, np.ndarray] | None = None,
    ) -> None:
        """``frame_pod``: detection by sweep width (``[camera] detection = "sweep_width"``), the POD of one
        frame ``[C]`` per class of each UAV by its system id (:func:`frame_pod_of_uavs`); a particle of class
        c under a look of that UAV has P(theta = 1) = ``1 - (1 - pod[c])(1 - f)`` in the look's cell, f
        elsewhere (the simulator's draw, ``World._sweep_frame``). A look of a UAV not in it counts as the
        first one's. None: the paper's d/f for every particle."""
        self.cloud = cloud
        self.detect_p, self.false_p = detect_p, false_p
        self.cell_m, self.n_cells = cell_m, n_cells
        self.n_pos = np.zeros(cloud.n, dtype=np.int32)  # looks that saw the particle's cell with theta = 1
        self.n_neg = np.zeros(cloud.n, dtype=np.int32)
        self._sensor_of: dict[int, int] = {}
        self._pod: np.ndarray | None = None  # [S, n] each distinct frame POD row, per particle
        if frame_pod:
            rows: list[tuple[float, ...]] = []
            for uav, p in sorted(frame_pod.items()):
                key = tuple(float(x) for x in p)
                if key not in rows:
                    rows.append(key)
                self._sensor_of[uav] = rows.index(key)
            self._pod = np.asarray(rows)[:, cloud.classes]  # [S, C] -> [S, n]
            # looks by each distinct POD row (the totals above stay their sums)
            self.n_pos_by = np.zeros((len(rows), cloud.n), dtype=np.int32)
            self.n_neg_by = np.zeros((len(rows), cloud.n), dtype=np.int32)
        self.looks: dict[tuple[int, int], Look] = {}
        self._theta_of = np.zeros(
            n_cells * n_cells, dtype=np.int8
        )  # scratch: +1 theta 1, -1 theta 0, 0 unseen

    def __len__(self) -> int:
        return len(self.looks)

    def _cells(self, t_s: float) -> np.ndarray:
        """Flat cell id of every particle at ``t_s`` (``-1`` outside the area)."""
        p = self.cloud.at(t_s)
        rc = np.floor(p / self.cell_m).astype(np.int64)
        n = self.n_cells
        inside = (rc >= 0).all(-1) & (rc < n).all(-1)
        return np.where(inside, rc[:, 0] * n + rc[:, 1], -1)

    def add(self, looks: Iterable[Look]) -> list[Look]:
        """Take the looks not held yet; returns those (what a UAV relays to its peers)."""
        new = []
        for k in looks:
            if k.key in self.looks:
                continue
            self.looks[k.key] = k
            new.append(k)
            self._apply(k)
        return new

    def _near(self, t_s: float, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Indices of the particles that may be in the cells' bounding box at ``t_s``: those whose nearest
        record puts them within the farthest half-record step of it (so none is missed)."""
        c = self.cloud
        k = min(max(int(round(t_s / c.record_s)), 0), c.traj.shape[0] - 1)
        order, sorted_cells = c.cell_index(k, self.cell_m, self.n_cells)
        m = int(math.ceil(0.5 * c.max_record_step_m / self.cell_m)) + 1
        n = self.n_cells
        r0, r1 = max(int(rows.min()) - m, 0), min(int(rows.max()) + m, n - 1)
        c0, c1 = max(int(cols.min()) - m, 0), min(int(cols.max()) + m, n - 1)
        starts = np.arange(r0, r1 + 1) * n + c0
        lo = np.searchsorted(sorted_cells, starts, side="left")
        hi = np.searchsorted(sorted_cells, starts + (c1 - c0), side="right")
        return np.concatenate([order[a:b] for a, b in zip(lo, hi, strict=True)]) if len(lo) else lo

    def _apply(self, k: Look) -> None:
        if not k.cells:
            return
        n = self.n_cells
        rc = np.asarray(k.cells, dtype=np.int64).reshape(-1, 2)
        flat = rc[:, 0] * n + rc[:, 1]
        theta = np.asarray(k.theta, dtype=bool)
        t_s = k.stamp_ns / 1e9
        idx = self._near(t_s, rc[:, 0], rc[:, 1])
        if not len(idx):
            return
        p = np.floor(self.cloud.at(t_s, idx) / self.cell_m).astype(np.int64)
        inside = (p >= 0).all(-1) & (p < n).all(-1)
        cells = np.where(inside, p[:, 0] * n + p[:, 1], 0)
        self._theta_of[flat] = np.where(theta, 1, -1)
        seen = np.where(inside, self._theta_of[cells], 0)
        self._theta_of[flat] = 0
        self.n_pos[idx[seen > 0]] += 1
        self.n_neg[idx[seen < 0]] += 1
        if self._pod is not None:
            row = self._sensor_of.get(k.uav, 0)
            self.n_pos_by[row, idx[seen > 0]] += 1
            self.n_neg_by[row, idx[seen < 0]] += 1

    # -- what the map says -----------------------------------------------------------------------------

    def posterior(self) -> np.ndarray:
        """Posterior weights of the particles ``[n]`` (sum 1): the prior's equal weights times the looks'
        likelihood ratios."""
        if self._pod is not None:
            a, b = self._log_ratios()
            logw = (self.n_pos_by * a).sum(0) + (self.n_neg_by * b).sum(0)
        else:
            a = math.log(self.detect_p / self.false_p)
            b = math.log((1.0 - self.detect_p) / (1.0 - self.false_p))
            logw = self.n_pos * a + self.n_neg * b
        w = np.exp(logw - logw.max())
        return w / w.sum()

    def poc(self, t_s: float) -> np.ndarray:
        """Probability of containment, per cell at ``t_s``, of a survivor not yet detected: ``[H, W]`` float32
        (row 0 the south edge). A survivor in a cell a look reported theta = 1 would have been detected
        there, so a particle so seen holds none of it; a negative look leaves a particle the factor
        ``(1 - d) / (1 - f)``. So it is the posterior of the particles never seen positive, normalised over
        them: where the survivor is, given that it has not been found (SAROPS's POC after search). It sums
        to 1 less the mass outside the area."""
        cells = self._cells(t_s)
        unseen = self.n_pos == 0
        grid = np.zeros(self.n_cells * self.n_cells)
        if unseen.any():  # in log space over those particles alone (no underflow against the others)
            if self._pod is not None:
                logw = (self.n_neg_by[:, unseen] * self._log_ratios()[1][:, unseen]).sum(0)
            else:
                logw = self.n_neg[unseen] * math.log((1.0 - self.detect_p) / (1.0 - self.false_p))
            w = np.exp(logw - logw.max())
            w /= w.sum()
            c = cells[unseen]
            inside = c >= 0
            grid = np.bincount(c[inside], weights=w[inside], minlength=self.n_cells * self.n_cells)
        return grid.reshape(self.n_cells, self.n_cells).astype(np.float32)

    def expected_pos(self) -> float:
        """Cumulative POS of the looks held: ``1 - mean (1 - d)^n`` over the prior's particles (by sweep
        width, ``1 - mean prod_s (1 - pod_s)^n_s`` over the looks' POD rows)."""
        if self._pod is not None:
            n_by = self.n_pos_by + self.n_neg_by
            return float(1.0 - np.mean(np.prod((1.0 - self._pod) ** n_by, axis=0)))
        n = self.n_pos + self.n_neg
        return float(1.0 - np.mean((1.0 - self.detect_p) ** n))

    def _log_ratios(self) -> tuple[np.ndarray, np.ndarray]:
        """By sweep width: ``[S, n]`` log likelihood ratios of theta = 1 and theta = 0 in a particle's cell
        against "no survivor there", per POD row and particle."""
        assert self._pod is not None
        t1 = theta_one_p(self._pod, self.false_p)
        return np.log(t1 / self.false_p), np.log((1.0 - t1) / (1.0 - self.false_p))


def frame_pod_of_uavs(sc: Scenario) -> dict[int, np.ndarray] | None:
    """The ``frame_pod`` argument of :class:`DriftMap` for a scenario: each UAV's frame POD ``[C]`` by its
    system id (``Scenario.frame_pod``, what the simulator draws with); None for the paper's d/f."""
    pod = sc.frame_pod()
    if pod is None:
        return None
    base = sc.mavlink.uav_base_sysid
    return {base + i: pod[i] for i in range(len(pod))}
