"""Mission metrics from a run log alone: coverage, targets, charging services, energy, losses.

Everything here is computed from the messages of an MCAP run log (:mod:`bridges.mcap_io`), never from the
simulator's state, so any past run (and a crashed one) can be measured. The pure part is
:class:`MetricsAccumulator`, fed decoded messages in time order with :meth:`MetricsAccumulator.on_message`
(the same ``(key, msg, stamp_ns)`` calls that :class:`seasar.analysis.rerun_sink.RerunSink` takes);
:func:`metrics_from_log` reads a file and returns :class:`MissionMetrics`. Definitions (times are simulated
seconds, ``stamp_ns / 1e9``):

* **Fused map**: the element-wise max of the latest counts of every UAV (``sar/uav/<id>/probmap``), the
  fleet-wide Eq. (13); USV verification maps (``sar/usv/<id>/probmap``) are left out. P by Eq. (14).
* **Coverage**: fraction of fused-map cells with at least one look, after each UAV map update.
* **Detected**: a truth target (``sar/sim/truth/targets``, latest positions) whose fused-map cell reaches
  P >= epsilon (0.95, the search env's threshold; ``docs/assumptions.md``), first time.
* **Confirmed**: a ``ConfirmedTarget`` (``sar/usv/<id>/target``) whose cell lies within one cell
  (Chebyshev) of a truth target's cell; each confirmation is credited to the nearest unconfirmed target,
  the rest count as false confirmations.
* **Charging service** (Figs. 7 and 8): a request (a new ``request_id`` on ``sar/uav/<id>/charge_request``,
  at its first stamp) is served by the UAV's first charging session that starts after it. A session is a
  run of telemetry with ``charging`` or ``docked_on != 0``, merged with the simulator's "touched down on
  USV n" / "lifted off USV n" events. Response time = session start - request; energy delivered =
  battery Wh at the session's last telemetry sample - at its first.
* **USV energy** (Fig. 6): first - last ``battery_wh`` of each USV's telemetry (propulsion and charging).
* **Lost messages**: the reader's loss report (bytes past the last complete chunk of a crashed log, chunks
  skipped as damaged), plus gaps in each channel's sequence numbers, plus messages an agent counted on a key
  in its last ``Sync`` that the log lacks; per key, a hole both of these see is counted once.
* **The run's clock**: from 0 to the duration the run intended (``duration_s`` of the log's ``seasar.run``
  metadata) plus :data:`CLOCK_MARGIN_S`. A message stamped outside it (e.g. with the wall clock) is left out
  of every figure and counted by topic (:attr:`MissionMetrics.outside_clock`); without an intended duration
  only stamps before 0 are outside.
* **Time covered**: the simulated time the log accounts for, as the agent periods (the fleet's sync period,
  :attr:`sitl.scenario.TimeConfig.agent_period_s`; 1 s without a scenario) of the run's clock that hold at
  least one message (the simulator's ``sar/sim/clock`` ticks once a period), against the intended duration:
  a log cut short by a crash, a write error or a damaged chunk covers less of it. A log in which no message
  of the run is left is an error (:class:`LogError`).
* **Endurance** (:class:`EnduranceMetrics`): each UAV telemetry sample puts the UAV in one
  :class:`Activity` until its next sample (a missing sample extends the one before; the last sample ends
  the UAV's time), so a UAV's activities sum to the time from its first sample to its last. In order:
  *out of action* while its telemetry says ``disabled``; *charging* while it says ``charging`` (the
  battery's CHARGING state: on a deck, energy flowing); on the surface (MAVLink landed state ON_GROUND; a
  log without one: below :data:`SURFACE_BELOW_M`) *waiting on a deck* where ``docked_on`` names a USV or the
  simulator's last docking event for it is a touchdown on one, else *waiting on the water*; airborne,
  *transit* while bound for a deck (from a USV's assignment of its request until it reaches a deck, the
  request is withdrawn or that USV cancels), else *searching* when at search altitude (at least
  :data:`SEARCH_ALT_FRAC` of it, where the simulator's camera takes frames) over the predicted cloud's
  region (:mod:`seasar.analysis.sar`; without a SAR case, over the search area), else *transit*. POS at 1,
  2, 4 and 8 h is the SAR curve read there (:meth:`SarMetrics.pos_at`), None past the run's length (its
  intended duration when the log covers it, else the last stamp); survivors found within their survival
  time are :attr:`SarMetrics.found_alive`.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from collections import defaultdict
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from seasar.analysis.logview import (
    VIEW_STREAMS,
    FleetMap,
    LogSettings,
    decoded,
    settings_from_metadata,
    time_ordered,
    view_topics,
)
from seasar.analysis.results import (
    ENDURANCE_AT_S,
    EPSILON_P,
    Activity,
    ChargingService,
    EnduranceMetrics,
    FaultRecord,
    GeoView,
    LossReport,
    MissionMetrics,
    TargetResult,
    UavTime,
    UsvEnergy,
)
from seasar.autonomy.agents.inbox import run_context
from seasar.autonomy.probmap import probability
from seasar.bridges.mcap_io import LogError, LogMessage, LogReader, LogReport
from seasar.bridges.zenoh import codecs, keys
from seasar.bridges.zenoh.checks import Checker
from seasar.bridges.zenoh.codecs import LandedState
from seasar.sitl.models.params import UAVParams

if TYPE_CHECKING:  # pragma: no cover
    from seasar.analysis.sar import SarMetrics
    from seasar.sitl.scenario import Scenario

CONFIRM_CELLS = 1  # a confirmation within this many cells (Chebyshev) of a truth target matches it
# How far past the intended end a stamp still belongs to the run: the last period's answers and a paced
# fleet's agents a few seconds on; a wall-clock stamp (1.8e9 s) lies far beyond.
CLOCK_MARGIN_S = 60.0
_TOUCHDOWN = re.compile(r"UAV (\d+) touched down on USV (\d+)")
_LIFTOFF = re.compile(r"UAV (\d+) lifted off USV (\d+)")
_NS = 1e9
# A UAV counts as at search altitude from this share of it up: where the simulator's camera takes frames
# (sitl.world.World.camera_frames).
SEARCH_ALT_FRAC = 0.9
BASE_DECK = -1  # the base vessel of the base_vessel world as a UAV's destination (it is no USV)
SURFACE_BELOW_M = 3.0  # a log without a landed state: a UAV this low sits on the sea or a deck (1 m high)
_AIRBORNE = (LandedState.IN_AIR, LandedState.TAKEOFF, LandedState.LANDING)


@dataclass
class _Telemetry:
    t_s: list[float] = field(default_factory=list)
    north_m: list[float] = field(default_factory=list)
    east_m: list[float] = field(default_factory=list)
    battery_wh: list[float] = field(default_factory=list)
    battery_pct: list[float] = field(default_factory=list)
    docked_on: list[int] = field(default_factory=list)  # USV sysid while on a deck and charging, else 0
    activity: list[Activity] = field(default_factory=list)  # a UAV's, from this sample to its next


class MetricsAccumulator:
    """Feed decoded messages in time order (:meth:`on_message`), then :meth:`result`.

    Also keeps what a picture of the mission needs (:attr:`telemetry`, :attr:`plans`, the fused counts).
    """

    def __init__(
        self,
        settings: LogSettings | None = None,
        epsilon_p: float = EPSILON_P,
        duration_s: float | None = None,
    ) -> None:
        """``duration_s``: what the run intended (None: unknown), which bounds the run's clock."""
        self.settings = settings or LogSettings()
        self.epsilon_p = epsilon_p
        self.duration_s = duration_s
        self._clock_end_ns = None if duration_s is None else int((duration_s + CLOCK_MARGIN_S) * _NS)
        self.outside_clock: dict[str, int] = defaultdict(int)  # topic -> messages stamped outside the run
        sc = self.settings.scenario_obj
        self.period_ns = sc.time.agent_period_ns if sc is not None else int(_NS)
        self._periods: set[int] = set()  # the agent periods of the run's clock that hold a message
        self.messages_in_run = 0  # messages taken (known keys, stamps on the run's clock)
        # The UAV maps are checked against the run before they are fused (bridges.zenoh.checks): a map no
        # camera of the fleet could have produced by its stamp never moves the coverage.
        self.fleet_map = FleetMap(None if sc is None else Checker(run_context(sc, duration_s)))
        self.truth_tracks: dict[int, list[tuple[float, float, float]]] = defaultdict(list)  # id -> (t, n, e)
        self.sar = None
        if sc is not None and sc.sar is not None:
            from seasar.analysis.sar import SarAccumulator

            self.sar = SarAccumulator(sc)
        self.grid_cell_m = self.settings.cell_m
        self.grid_origin_m = (0.0, 0.0)
        self.coverage: list[tuple[float, float]] = []
        self.targets: dict[int, TargetResult] = {}
        self.confirmations: list[codecs.ConfirmedTarget] = []
        self.false_confirmations = 0
        self.telemetry: dict[tuple[str, int], _Telemetry] = defaultdict(_Telemetry)
        self.plans: dict[int, codecs.UsvPlan] = {}
        self.faults: list[FaultRecord] = []
        self.requests: dict[str, ChargingService] = {}
        self.dock_events: dict[int, list[tuple[str, float, int]]] = defaultdict(list)  # uav -> (what, t, usv)
        self.start_ns: int | None = None
        self.end_ns = 0
        self.topic_seq_counts: dict[str, int] = defaultdict(int)
        self.per_vehicle_stamps: dict[tuple[str, int], list[int]] = defaultdict(list)
        self.per_key_stamps: dict[str, list[int]] = defaultdict(list)  # agents' keys
        self.last_sync: dict[tuple[str, int], codecs.Sync] = {}
        self.search_alt_m = (sc.uav if sc is not None else UAVParams()).search_alt_m
        self._bound: dict[int, tuple[str, int]] = {}  # uav -> (request, USV) while bound for a deck
        # the base_vessel world assigns nothing: a UAV flies to the base as soon as its request opens
        self._to_base = sc is not None and sc.charger.base_vessel
        self._reached: set[str] = set()  # requests whose UAV reached a deck or withdrew them

    # -- input --------------------------------------------------------------------------------------

    def on_message(self, key: str, msg: Any, stamp_ns: int) -> None:
        """One decoded message (``stamp_ns`` the log time). Messages of unknown keys are ignored."""
        try:
            parts = keys.parse_key(key)
        except keys.KeyFormatError:
            return
        if stamp_ns < 0 or (self._clock_end_ns is not None and stamp_ns > self._clock_end_ns):
            self.outside_clock[key] += 1
            return
        self._periods.add(stamp_ns // self.period_ns)
        self.messages_in_run += 1
        if self.start_ns is None or stamp_ns < self.start_ns:
            self.start_ns = stamp_ns
        self.end_ns = max(self.end_ns, stamp_ns)
        t_s = stamp_ns / _NS
        s = parts.stream
        if self.sar is not None:
            self.sar.on_message(msg, t_s)
        if parts.kind is not None and not parts.sim:
            vid = (parts.kind.value, int(parts.vehicle_id or 0))
            if s is keys.Stream.SYNC:
                prev = self.last_sync.get(vid)
                if prev is None or msg.stamp_ns >= prev.stamp_ns:
                    self.last_sync[vid] = msg
            self.per_vehicle_stamps[vid].append(stamp_ns)
            self.per_key_stamps[key].append(stamp_ns)
        if s is keys.Stream.TELEMETRY:
            self._telemetry(parts, msg, t_s)
        elif s is keys.Stream.PROBMAP and parts.kind is keys.Kind.UAV:
            self._probmap(key, msg, t_s)
        elif s is keys.Stream.TRUTH_TARGETS:
            self._truth(msg, t_s)
        elif s is keys.Stream.TARGET:
            self._confirmed(msg, t_s)
        elif s is keys.Stream.CHARGE_REQUEST:
            self._request(msg, t_s)
        elif s is keys.Stream.CHARGE_ASSIGNMENT:
            self._assignment(msg, t_s)
        elif s is keys.Stream.PLAN:
            self.plans[int(msg.usv_id)] = msg
        elif s is keys.Stream.EVENTS and parts.sim:
            self._sim_event(msg, t_s)
        elif s is keys.Stream.FAULTS:
            self._fault(msg)

    def _fault(self, m: codecs.Fault) -> None:
        """A fault strikes (a new record) or ends (the open record of the same spec and vehicle closes)."""
        t_s = m.stamp_ns / _NS
        if m.active:
            self.faults.append(FaultRecord(m.vehicle, m.kind, m.spec, t_s, None, m.north_m, m.east_m, m.text))
            return
        for fr in self.faults:
            if fr.end_s is None and fr.spec == m.spec and fr.vehicle == m.vehicle:
                fr.end_s = t_s
                break

    def _telemetry(self, parts: keys.KeyParts, m: codecs.VehicleState, t_s: float) -> None:
        assert parts.kind is not None
        tr = self.telemetry[(parts.kind.value, int(parts.vehicle_id or 0))]
        tr.t_s.append(t_s)
        tr.north_m.append(m.north_m)
        tr.east_m.append(m.east_m)
        tr.battery_wh.append(m.battery_wh)
        tr.battery_pct.append(m.battery_pct)
        docked = int(m.docked_on) if m.docked_on else (-1 if m.charging else 0)
        tr.docked_on.append(docked)
        if parts.kind is keys.Kind.UAV:
            tr.activity.append(self._activity(int(parts.vehicle_id or 0), m, t_s))

    def _activity(self, uav_id: int, m: codecs.VehicleState, t_s: float) -> Activity:
        """What the UAV does from this sample on (the module docstring's order)."""
        height_m, ls = -m.down_m, m.landed_state
        surface = ls is LandedState.ON_GROUND or (ls not in _AIRBORNE and height_m < SURFACE_BELOW_M)
        events = self.dock_events.get(uav_id)
        touched = surface and bool(events and events[-1][0] == "down")  # the simulator's last word: a deck
        on_deck = bool(m.docked_on) or m.charging or touched
        if on_deck and uav_id in self._bound:  # it reached a deck: no longer bound for one
            self._reached.add(self._bound.pop(uav_id)[0])
        if m.disabled:
            return Activity.DISABLED
        if m.charging:
            return Activity.CHARGING
        if surface:
            return Activity.WAITING_DECK if on_deck else Activity.WAITING_WATER
        if uav_id in self._bound or height_m < SEARCH_ALT_FRAC * self.search_alt_m:
            return Activity.TRANSIT
        if self.sar is not None:
            over = self.sar.over_cloud(t_s, m.north_m, m.east_m)
        else:
            size = self.settings.size_m
            over = 0.0 <= m.north_m < size and 0.0 <= m.east_m < size
        return Activity.SEARCHING if over else Activity.TRANSIT

    def _probmap(self, key: str, m: codecs.ProbMap, t_s: float) -> None:
        # A log is read after the run: only the run's end bounds a stamp (now_ns None).
        if not self.fleet_map.offer(key, m, None):
            return
        self.grid_cell_m = m.cell_m or self.grid_cell_m
        self.grid_origin_m = (m.origin_north_m, m.origin_east_m)
        self.coverage.append((t_s, self.fleet_map.coverage))
        self._check_detections(t_s)

    @property
    def fused(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The fleet-wide fused counts ``(N(+), N(-))`` so far (None before the first UAV map)."""
        return self.fleet_map.fused

    def _cell(self, north_m: float, east_m: float) -> tuple[int, int]:
        c = self.grid_cell_m
        return (
            int(math.floor((north_m - self.grid_origin_m[0]) / c)),
            int(math.floor((east_m - self.grid_origin_m[1]) / c)),
        )

    def _check_detections(self, t_s: float) -> None:
        if self.fused is None:
            return
        n_pos, n_neg = self.fused
        h, w = n_pos.shape
        todo = [t for t in self.targets.values() if t.detected_s is None]
        if not todo:
            return
        cells = [self._cell(t.north_m, t.east_m) for t in todo]
        inside = [(t, r, c) for t, (r, c) in zip(todo, cells, strict=True) if 0 <= r < h and 0 <= c < w]
        if not inside:
            return
        rows = np.array([r for _, r, _ in inside])
        cols = np.array([c for _, _, c in inside])
        p = probability(n_pos[rows, cols], n_neg[rows, cols], self.settings.detect_p, self.settings.false_p)
        for (t, _, _), pk in zip(inside, p, strict=True):
            if pk >= self.epsilon_p:
                t.detected_s = t_s

    def _truth(self, m: codecs.TruthTargets, t_s: float) -> None:
        for tt in m.targets:
            self.truth_tracks[tt.id].append((t_s, tt.north_m, tt.east_m))
            cur = self.targets.get(tt.id)
            if cur is None:
                self.targets[tt.id] = TargetResult(tt.id, tt.north_m, tt.east_m)
            else:
                cur.north_m, cur.east_m = tt.north_m, tt.east_m
        self._check_detections(t_s)

    def _confirmed(self, m: codecs.ConfirmedTarget, t_s: float) -> None:
        self.confirmations.append(m)
        best, best_d = None, math.inf
        for t in self.targets.values():
            if t.confirmed_s is not None:
                continue
            r, c = self._cell(t.north_m, t.east_m)
            if max(abs(r - m.row), abs(c - m.col)) > CONFIRM_CELLS:
                continue
            d = math.hypot(t.north_m - m.north_m, t.east_m - m.east_m)
            if d < best_d:
                best, best_d = t, d
        if best is None:
            self.false_confirmations += 1
        else:
            best.confirmed_s, best.confirmed_by = t_s, int(m.usv_id)

    def _request(self, m: codecs.ChargingRequest, t_s: float) -> None:
        s = self.requests.get(m.request_id)
        if s is None:
            s = self.requests[m.request_id] = ChargingService(m.request_id, int(m.uav_id), t_s)
        if m.withdrawn and s.withdrawn_s is None:
            s.withdrawn_s = t_s
        if m.withdrawn:
            self._reached.add(m.request_id)
            if self._bound.get(int(m.uav_id), ("",))[0] == m.request_id:
                del self._bound[int(m.uav_id)]
        if m.on_water and s.on_water_s is None:
            s.on_water_s = t_s
        if self._to_base and not m.withdrawn and m.request_id not in self._reached:
            self._bound.setdefault(int(m.uav_id), (m.request_id, BASE_DECK))

    def _assignment(self, m: codecs.ChargingAssignment, t_s: float) -> None:
        uav, usv = int(m.uav_id), int(m.usv_id)
        if m.cancelled:
            if self._bound.get(uav) == (m.request_id, usv):
                del self._bound[uav]
        elif m.request_id not in self._reached:
            self._bound[uav] = (m.request_id, usv)
        s = self.requests.get(m.request_id)
        if s is not None and not m.cancelled and s.assigned_s is None:
            s.assigned_s, s.assigned_usv = t_s, int(m.usv_id)

    def _sim_event(self, m: codecs.Event, t_s: float) -> None:
        for what, rx in (("down", _TOUCHDOWN), ("up", _LIFTOFF)):
            hit = rx.search(m.message)
            if hit:
                self.dock_events[int(hit.group(1))].append((what, t_s, int(hit.group(2))))

    # -- output -------------------------------------------------------------------------------------

    def _sessions(self, uav_id: int) -> list[list[Any]]:
        """Charging sessions of one UAV: ``[start_s, end_s, usv_id]``, from telemetry and sim events."""
        spans: list[list[Any]] = []
        tr = self.telemetry.get(("uav", uav_id))
        if tr is not None:
            cur = None
            for t, d in zip(tr.t_s, tr.docked_on, strict=True):
                if d != 0:
                    if cur is None:
                        cur = [t, t, d if d > 0 else None]
                        spans.append(cur)
                    cur[1] = t
                    if cur[2] is None and d > 0:
                        cur[2] = d
                else:
                    cur = None
        down: tuple[float, int] | None = None
        for what, t, usv in sorted(self.dock_events.get(uav_id, []), key=lambda e: e[1]):
            if what == "down":
                down = (t, usv)
            elif down is not None:
                spans.append([down[0], t, down[1]])
                down = None
        if down is not None:
            spans.append([down[0], self.end_ns / _NS, down[1]])
        spans.sort(key=lambda s: s[0])
        merged: list[list[Any]] = []
        for s in spans:
            if merged and s[0] <= merged[-1][1]:
                m = merged[-1]
                m[1] = max(m[1], s[1])
                m[2] = m[2] if m[2] is not None else s[2]
            else:
                merged.append(list(s))
        return merged

    def _battery_between(self, uav_id: int, t0: float, t1: float) -> tuple[float | None, float | None]:
        tr = self.telemetry.get(("uav", uav_id))
        if tr is None:
            return None, None
        vals = [b for t, b in zip(tr.t_s, tr.battery_wh, strict=True) if t0 <= t <= t1]
        return (vals[0], vals[-1]) if vals else (None, None)

    def _services(self) -> list[ChargingService]:
        by_uav: dict[int, list[ChargingService]] = defaultdict(list)
        for s in self.requests.values():
            by_uav[s.uav_id].append(s)
        for uav_id, reqs in by_uav.items():
            sessions = self._sessions(uav_id)
            used = 0
            for s in sorted(reqs, key=lambda r: r.request_s):
                while used < len(sessions) and sessions[used][0] < s.request_s:
                    used += 1
                if used == len(sessions):
                    break
                start, end, usv = sessions[used]
                used += 1
                s.start_s, s.end_s, s.usv_id = start, end, usv
                s.battery_start_wh, s.battery_end_wh = self._battery_between(uav_id, start, end)
        return sorted(self.requests.values(), key=lambda r: (r.request_s, r.request_id))

    def _sync_missing(self) -> list[tuple[tuple[str, ...], int]]:
        """Messages agents' last Syncs count as published (up to the Sync's stamp) that the log lacks, in
        groups ``(keys, missing)``: one per key where the Sync counts per key (keys of streams the metrics do
        not read left out), else one per agent over all its keys (``published``, less the Sync itself)."""
        groups: list[tuple[tuple[str, ...], int]] = []
        for vid, sync in self.last_sync.items():
            if not sync.counts:
                stamps = self.per_vehicle_stamps.get(vid, [])
                got = sum(1 for t in stamps if t <= sync.stamp_ns) - 1
                own = tuple(k for k in self.per_key_stamps if _vehicle_of(k) == vid)
                groups.append((own, max(0, int(sync.published) - got)))
                continue
            for key, published in sync.counts.items():
                try:
                    if keys.stream_of(key) not in VIEW_STREAMS:
                        continue
                except keys.KeyFormatError:
                    continue
                got = sum(1 for t in self.per_key_stamps.get(key, ()) if t <= sync.stamp_ns)
                groups.append(((key,), max(0, int(published) - got)))
        return groups

    def result(
        self,
        path: str = "",
        report: LogReport | None = None,
        undecodable: int = 0,
        gaps_by_topic: dict[str, int] | None = None,
    ) -> MissionMetrics:
        """The metrics so far; ``gaps_by_topic`` is the sequence gaps per topic (a key both it and the
        agents' Syncs find short is counted once)."""
        lo = None
        for (kind, vid), tr in sorted(
            self.telemetry.items()
        ):  # ties (1 % telemetry): the earliest, lowest id
            if kind != "uav" or not tr.battery_wh:
                continue
            i = int(np.argmin(tr.battery_wh))
            if lo is None or (tr.battery_wh[i], tr.t_s[i]) < (lo["battery_wh"], lo["t_s"]):
                lo = {
                    "uav_id": vid,
                    "battery_wh": tr.battery_wh[i],
                    "battery_pct": tr.battery_pct[i],
                    "t_s": tr.t_s[i],
                }
        usv = [
            UsvEnergy(vid, tr.battery_wh[0], tr.battery_wh[-1])
            for (kind, vid), tr in sorted(self.telemetry.items())
            if kind == "usv" and tr.battery_wh
        ]
        sync_missing = self._sync_missing()
        sar = None if self.sar is None else self.sar.result(self.end_ns / _NS)
        gaps_by_topic = gaps_by_topic or {}
        loss = LossReport(
            complete=report.complete if report else True,
            bytes_lost=report.bytes_lost if report else 0,
            messages_read=report.messages if report else 0,
            sequence_gaps=sum(gaps_by_topic.values()),
            sync_missing=sum(n for _, n in sync_missing),
            undecodable=undecodable,
            describe=report.describe() if report else "",
            chunks_damaged=report.chunks_damaged if report else 0,
            counted_twice=sum(min(n, sum(gaps_by_topic.get(k, 0) for k in ks)) for ks, n in sync_missing),
        )
        return MissionMetrics(
            path=path,
            scenario=self.settings.scenario,
            seed=self.settings.seed,
            start_s=(self.start_ns or 0) / _NS,
            end_s=self.end_ns / _NS,
            coverage=list(self.coverage),
            targets=sorted(self.targets.values(), key=lambda t: t.id),
            false_confirmations=self.false_confirmations,
            services=self._services(),
            usv_energy=usv,
            lowest_uav_battery=lo,
            loss=loss,
            epsilon_p=self.epsilon_p,
            sar=sar,
            faults=sorted(self.faults, key=lambda f: (f.start_s, f.vehicle, f.kind)),
            radio_lost=sum(getattr(m, "radio_lost", 0) for m in self.last_sync.values()),
            intended_s=self.duration_s,
            covered_s=self.covered_s,
            outside_clock=dict(sorted(self.outside_clock.items())),
            refused_maps=self.fleet_map.refused,
            endurance=self._endurance(sar),
        )

    def _endurance(self, sar: SarMetrics | None) -> EnduranceMetrics | None:
        """UAV-hours by activity (each sample's activity until the next sample), POS at 1-8 h within the
        run's length, the survivors found in time; None without UAV telemetry."""
        uavs = []
        for (kind, vid), tr in sorted(self.telemetry.items()):
            if kind != "uav" or not tr.t_s:
                continue
            u = UavTime(vid)
            for a, t0, t1 in zip(tr.activity, tr.t_s, tr.t_s[1:], strict=False):
                u.seconds[a] += t1 - t0
            uavs.append(u)
        if not uavs:
            return None
        if sar is None:
            return EnduranceMetrics(uavs, "the area")
        length_s = self.end_ns / _NS
        if self.duration_s is not None and self.covered_s >= self.duration_s - self.period_ns / _NS:
            length_s = max(length_s, self.duration_s)  # a log that covers the run: its intended length
        pos = {t: (sar.pos_at(t) if t <= length_s + 1e-6 else None) for t in ENDURANCE_AT_S}
        return EnduranceMetrics(uavs, "the cloud", pos, sar.survivors, sar.found_alive)

    @property
    def covered_s(self) -> float:
        """Simulated seconds the log accounts for: the agent periods holding a message (module docstring),
        at most the intended duration."""
        covered = len(self._periods) * self.period_ns / _NS
        return covered if self.duration_s is None else min(covered, self.duration_s)


def _vehicle_of(key: str) -> tuple[str, int] | None:
    """``(kind, id)`` of an agent's key, None for the simulator's and for keys that do not parse."""
    try:
        parts = keys.parse_key(key)
    except keys.KeyFormatError:
        return None
    if parts.kind is None or parts.sim:
        return None
    return parts.kind.value, int(parts.vehicle_id or 0)


def intended_duration_s(metadata: dict[str, dict[str, str]]) -> float | None:
    """The duration a run intended, from its log's ``seasar.run`` metadata (None: not there, or not a
    positive number)."""
    try:
        d = float(metadata.get("seasar.run", {}).get("duration_s", ""))
    except ValueError:
        return None
    return d if math.isfinite(d) and d > 0 else None


def metrics_from_log(
    path: str | os.PathLike, epsilon_p: float = EPSILON_P
) -> tuple[MissionMetrics, MetricsAccumulator]:
    """Read a run log and measure it; raises :class:`bridges.mcap_io.LogError` (one line) for a file that
    is not MCAP, or one in which no message of the run is left (too damaged, or recorded nothing).

    Returns the metrics and the accumulator (its trace is what :func:`plot_mission` draws).
    """
    reader = LogReader(path)
    meta = reader.metadata()
    acc = MetricsAccumulator(settings_from_metadata(meta), epsilon_p, intended_duration_s(meta))
    undecodable: dict[str, int] = {}
    seq: dict[str, list[int]] = defaultdict(list)

    def noting(msgs: Iterable[LogMessage]) -> Iterator[LogMessage]:
        for m in msgs:
            seq[m.topic].append(m.sequence)
            yield m

    # with the simulator's clock (a tick every agent period): what the log covers, before any agent joined
    topics = sorted({*view_topics(reader), keys.clock()})
    for key, msg, t_ns in decoded(noting(time_ordered(reader, topics)), undecodable):
        acc.on_message(key, msg, t_ns)
    if not acc.messages_in_run:
        rep = reader.report
        how = rep.describe().removeprefix(f"{rep.path}: ")
        outside = sum(acc.outside_clock.values())
        raise LogError(
            f"{path}: no message of the mission is left in it to measure ({how}"
            + (f"; {outside} stamped outside the run's clock" if outside else "")
            + (f"; {sum(undecodable.values())} undecodable" if undecodable else "")
            + ")"
        )
    gaps = {}
    for topic, s in seq.items():
        u = np.unique(np.asarray(s))
        gaps[topic] = int(u[-1] - u[0] + 1 - len(u))
    m = acc.result(str(path), reader.report, sum(undecodable.values()), gaps)
    return dataclasses.replace(m, geo=geo_view(acc.settings.scenario_obj, reader.epoch_utc_ns)), acc


def geo_view(sc: Scenario | None, epoch_utc_ns: int | None) -> GeoView | None:
    """Where a log of a SAR case on the earth lies (its scenario's frame, its UTC epoch as the log's
    metadata records it); None for the paper's scenario and every case in local metres."""
    if sc is None or sc.sar is None or not sc.sar.geodetic:
        return None
    case = sc.sar
    return GeoView(sc.frame, epoch_utc_ns, case.datum_geodetic, case.probable_error_m, sc.area.grid.size_m)
