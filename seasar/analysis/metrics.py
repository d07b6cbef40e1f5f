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
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import tomllib
from collections import defaultdict
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from seasar.autonomy.probmap import probability
from seasar.bridges.mcap_io import LogMessage, LogReader, LogReport
from seasar.bridges.zenoh import codecs, keys

EPSILON_P = 0.95  # P at which a cell counts as a found target (autonomy.train.search_env, Eq. (18))
CONFIRM_CELLS = 1  # a confirmation within this many cells (Chebyshev) of a truth target matches it
_TOUCHDOWN = re.compile(r"UAV (\d+) touched down on USV (\d+)")
_LIFTOFF = re.compile(r"UAV (\d+) lifted off USV (\d+)")
_NS = 1e9

# The streams metrics and replay read; camera and sensor frames (the bulk of a log) are left out.
VIEW_STREAMS = frozenset(
    {
        keys.Stream.TELEMETRY,
        keys.Stream.PROBMAP,
        keys.Stream.CHARGE_REQUEST,
        keys.Stream.CHARGE_ASSIGNMENT,
        keys.Stream.PLAN,
        keys.Stream.TARGET,
        keys.Stream.EVENTS,
        keys.Stream.TRUTH_TARGETS,
    }
)


# --------------------------------------------------------------------------------------- log helpers


@dataclass(frozen=True)
class LogSettings:
    """What reading a log needs to know of its scenario (from its metadata, else the paper's values)."""

    detect_p: float = 0.9
    false_p: float = 0.1
    e_max_wh: float = 97.58
    cell_m: float = 100.0
    size_m: float = 10_000.0
    scenario: str = ""
    seed: str = ""
    usv_detect_p: float = 0.98  # the USV's verification sensor (USV maps)
    usv_false_p: float = 0.02


def settings_from_metadata(metadata: dict[str, dict[str, str]]) -> LogSettings:
    """Camera d/f, E_max and the grid from the log's ``seasar.scenario`` TOML (or its ``seasar.run`` name)."""
    from seasar.sitl.configlib import ConfigError, from_dict
    from seasar.sitl.scenario import Scenario, load_scenario

    run = metadata.get("seasar.run", {})
    sc = None
    toml = metadata.get("seasar.scenario", {}).get("toml", "")
    try:
        if toml:
            sc = from_dict(Scenario, tomllib.loads(toml))
        elif run.get("scenario"):
            sc = load_scenario(run["scenario"])
    except (ConfigError, tomllib.TOMLDecodeError, OSError):
        sc = None
    if sc is None:
        return LogSettings(scenario=run.get("scenario", ""), seed=run.get("seed", ""))
    return LogSettings(
        detect_p=sc.camera.detect_p,
        false_p=sc.camera.false_p,
        e_max_wh=sc.uav.e_max_wh,
        cell_m=sc.area.grid.cell_m,
        size_m=sc.area.grid.size_m,
        scenario=run.get("scenario", sc.name),
        seed=run.get("seed", str(sc.seed)),
        usv_detect_p=sc.usv_sensor.detect_p,
        usv_false_p=sc.usv_sensor.false_p,
    )


def view_topics(reader: LogReader) -> list[str]:
    """The log's topics that replay and metrics read (:data:`VIEW_STREAMS` plus agents' ``sync``)."""
    out = []
    for topic in reader.topics():
        try:
            stream = keys.stream_of(topic)
        except keys.KeyFormatError:
            continue
        if stream in VIEW_STREAMS or stream is keys.Stream.SYNC:
            out.append(topic)
    return sorted(out)


def time_ordered(reader: LogReader, topics: Iterable[str] | None = None) -> Iterator[LogMessage]:
    """Messages in log-time order (stable: messages of one stamp keep their recorded order).

    A clean (indexed) file comes sorted from ``reader`` (which decompresses only the chunks holding wanted
    channels); a crashed file is read straight through (keeping every complete chunk and filling in the
    reader's loss report) and sorted here. Damaged chunks are skipped either way and counted in the
    reader's report.
    """
    if reader.report.indexed:
        yield from reader.messages(topics)
        return
    yield from sorted(reader.messages(topics), key=lambda m: m.log_time_ns)


def decoded(messages: Iterable[LogMessage], undecodable: dict[str, int]) -> Iterator[tuple[str, Any, int]]:
    """``(key, message, log_time_ns)`` for every message that decodes; the others are counted per topic."""
    for m in messages:
        try:
            msg = m.decode()
        except (codecs.CodecError, keys.KeyFormatError):
            undecodable[m.topic] = undecodable.get(m.topic, 0) + 1
            continue
        yield m.topic, msg, m.log_time_ns


# ------------------------------------------------------------------------------------------- results


@dataclass
class TargetResult:
    id: int
    north_m: float
    east_m: float
    detected_s: float | None = None
    confirmed_s: float | None = None
    confirmed_by: int | None = None  # USV sysid


@dataclass
class ChargingService:
    """One charging request and the session that served it (``start_s`` None: never served)."""

    request_id: str
    uav_id: int
    request_s: float
    withdrawn_s: float | None = None
    assigned_usv: int | None = None
    assigned_s: float | None = None
    usv_id: int | None = None  # the deck it charged on
    start_s: float | None = None
    end_s: float | None = None
    battery_start_wh: float | None = None
    battery_end_wh: float | None = None
    on_water_s: float | None = None  # when the UAV said it waits on the water for a deck (None: never)

    @property
    def response_s(self) -> float | None:
        """Fig. 8: request to start of charging."""
        return None if self.start_s is None else self.start_s - self.request_s

    @property
    def energy_wh(self) -> float | None:
        """Fig. 7: battery gained over the session."""
        if self.battery_start_wh is None or self.battery_end_wh is None:
            return None
        return self.battery_end_wh - self.battery_start_wh


@dataclass
class UsvEnergy:
    usv_id: int
    start_wh: float
    end_wh: float

    @property
    def consumed_wh(self) -> float:
        return self.start_wh - self.end_wh


@dataclass
class LossReport:
    complete: bool
    bytes_lost: int
    messages_read: int
    sequence_gaps: int  # messages missing between recorded sequence numbers of a channel
    sync_missing: int  # messages agents counted as published (Sync) that the log lacks
    undecodable: int
    describe: str
    chunks_damaged: int = 0  # skipped by the reader (failed to decompress or to match their CRC)
    # Those both detectors may have counted: per agent key, the smaller of its sequence gaps and its Sync
    # shortfall (a hole in the middle of a run shows in both).
    counted_twice: int = 0

    def state(self) -> str:
        """``log complete``, ``log damaged, ...`` or ``log truncated, ...`` (a few words for summaries)."""
        damaged = f"{self.chunks_damaged} damaged chunk{'s' if self.chunks_damaged != 1 else ''} skipped"
        if not self.complete:
            return f"log truncated, {self.bytes_lost} bytes lost" + (
                f", {damaged}" if self.chunks_damaged else ""
            )
        return f"log damaged, {damaged}" if self.chunks_damaged else "log complete"

    @property
    def messages_lost(self) -> int:
        """Messages known to be missing, each counted once (a lower bound: per agent key the larger of its
        sequence gaps and its Sync shortfall; a crashed log's lost tail is counted in bytes only)."""
        return self.sequence_gaps + self.sync_missing - self.counted_twice + self.undecodable


@dataclass
class MissionMetrics:
    """The numbers of one run (see the module docstring for the definitions); times in simulated s."""

    path: str
    scenario: str
    seed: str
    start_s: float
    end_s: float
    coverage: list[tuple[float, float]]  # (t_s, fraction of cells looked at)
    targets: list[TargetResult]
    false_confirmations: int
    services: list[ChargingService]
    usv_energy: list[UsvEnergy]
    lowest_uav_battery: dict[str, float] | None  # uav_id, battery_wh, battery_pct, t_s
    loss: LossReport
    epsilon_p: float = EPSILON_P

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    @property
    def final_coverage(self) -> float:
        return self.coverage[-1][1] if self.coverage else 0.0

    @property
    def targets_detected(self) -> int:
        return sum(t.detected_s is not None for t in self.targets)

    @property
    def targets_confirmed(self) -> int:
        return sum(t.confirmed_s is not None for t in self.targets)

    @property
    def served(self) -> list[ChargingService]:
        return [s for s in self.services if s.start_s is not None]

    @property
    def mean_response_s(self) -> float | None:
        r = [s.response_s for s in self.served]
        return float(np.mean(r)) if r else None

    @property
    def mean_energy_per_service_wh(self) -> float | None:
        e = [s.energy_wh for s in self.served if s.energy_wh is not None]
        return float(np.mean(e)) if e else None

    @property
    def usv_energy_total_wh(self) -> float:
        return float(sum(u.consumed_wh for u in self.usv_energy))

    def coverage_at(self, t_s: float) -> float:
        """Coverage at simulated time ``t_s`` (0 before the first map)."""
        c = 0.0
        for t, v in self.coverage:
            if t > t_s:
                break
            c = v
        return c

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the summary figures plus per-target and per-service detail (coverage subsampled to
        at most 200 points)."""
        step = max(1, len(self.coverage) // 200)
        cov = self.coverage[::step]
        if self.coverage and cov[-1] != self.coverage[-1]:
            cov.append(self.coverage[-1])
        return {
            "path": self.path,
            "scenario": self.scenario,
            "seed": self.seed,
            "start_s": self.start_s,
            "end_s": self.end_s,
            "duration_s": self.duration_s,
            "final_coverage": self.final_coverage,
            "coverage": [[t, c] for t, c in cov],
            "epsilon_p": self.epsilon_p,
            "targets_total": len(self.targets),
            "targets_detected": self.targets_detected,
            "targets_confirmed": self.targets_confirmed,
            "false_confirmations": self.false_confirmations,
            "targets": [dataclasses.asdict(t) for t in self.targets],
            "charging_requests": len(self.services),
            "charging_served": len(self.served),
            "mean_response_s": self.mean_response_s,
            "mean_energy_per_service_wh": self.mean_energy_per_service_wh,
            "services": [
                {**dataclasses.asdict(s), "response_s": s.response_s, "energy_wh": s.energy_wh}
                for s in self.services
            ],
            "usv_energy": [{**dataclasses.asdict(u), "consumed_wh": u.consumed_wh} for u in self.usv_energy],
            "usv_energy_total_wh": self.usv_energy_total_wh,
            "lowest_uav_battery": self.lowest_uav_battery,
            "loss": {**dataclasses.asdict(self.loss), "messages_lost": self.loss.messages_lost},
        }

    def summary_lines(self) -> list[str]:
        """Human-readable report, one figure a line."""

        def f(v: float | None, fmt: str) -> str:
            return "-" if v is None else format(v, fmt)

        lines = [
            f"log        {self.path}  (scenario {self.scenario or '?'}, seed {self.seed or '?'})",
            f"time       {self.start_s:.0f} s .. {self.end_s:.0f} s  ({self.duration_s / 60:.1f} min simulated)",
            f"coverage   {self.final_coverage:.1%} final"
            + "".join(
                f", {self.coverage_at(t):.1%} at {t / 60:.0f} min"
                for t in (1800.0, 3600.0, 7200.0)
                if t < self.end_s
            ),
            f"targets    {self.targets_detected}/{len(self.targets)} detected (P >= {self.epsilon_p}), "
            f"{self.targets_confirmed}/{len(self.targets)} confirmed, "
            f"{self.false_confirmations} false confirmations",
        ]
        for t in self.targets:
            lines.append(
                f"  target {t.id:<3d} ({t.north_m:7.0f} N, {t.east_m:7.0f} E)  detected {f(t.detected_s, '.0f')} s"
                f"  confirmed {f(t.confirmed_s, '.0f')} s"
                + (f" by USV {t.confirmed_by}" if t.confirmed_by is not None else "")
            )
        waited = sum(s.on_water_s is not None for s in self.services)
        lines.append(
            f"charging   {len(self.served)}/{len(self.services)} requests served, mean response "
            f"{f(self.mean_response_s, '.0f')} s, mean energy per service {f(self.mean_energy_per_service_wh, '.1f')} Wh"
            + (f", {waited} waited on the water" if waited else "")
        )
        for s in self.services:
            lines.append(
                f"  {s.request_id:<10s} UAV {s.uav_id} at {s.request_s:.0f} s -> "
                + (
                    f"USV {s.usv_id} at {s.start_s:.0f} s (response {s.response_s:.0f} s, "
                    f"{f(s.energy_wh, '+.1f')} Wh)"
                    if s.start_s is not None
                    else "not served"
                )
                + (f", on the water from {s.on_water_s:.0f} s" if s.on_water_s is not None else "")
            )
        lines.append(
            "USV energy "
            + (", ".join(f"USV {u.usv_id} {u.consumed_wh:.1f} Wh" for u in self.usv_energy) or "-")
            + f"  (total {self.usv_energy_total_wh:.1f} Wh)"
        )
        lo = self.lowest_uav_battery
        lines.append(
            "lowest UAV battery "
            + (
                f"{lo['battery_wh']:.1f} Wh ({lo['battery_pct']:.0f} %) on UAV {lo['uav_id']:.0f} at {lo['t_s']:.0f} s"
                if lo
                else "-"
            )
        )
        lines.append(
            f"lost       {self.loss.messages_lost} messages known missing ({self.loss.sequence_gaps} sequence "
            f"gaps, {self.loss.sync_missing} counted by agents"
            + (f", {self.loss.counted_twice} of them in both" if self.loss.counted_twice else "")
            + f", {self.loss.undecodable} undecodable); "
            + self.loss.state()
        )
        return lines


# --------------------------------------------------------------------------------------- accumulator


@dataclass
class _Telemetry:
    t_s: list[float] = field(default_factory=list)
    north_m: list[float] = field(default_factory=list)
    east_m: list[float] = field(default_factory=list)
    battery_wh: list[float] = field(default_factory=list)
    battery_pct: list[float] = field(default_factory=list)
    docked_on: list[int] = field(default_factory=list)  # USV sysid while on a deck and charging, else 0


class MetricsAccumulator:
    """Feed decoded messages in time order (:meth:`on_message`), then :meth:`result`.

    Also keeps what a picture of the mission needs (:attr:`telemetry`, :attr:`plans`, the fused counts).
    """

    def __init__(self, settings: LogSettings | None = None, epsilon_p: float = EPSILON_P) -> None:
        self.settings = settings or LogSettings()
        self.epsilon_p = epsilon_p
        self.uav_maps: dict[int, codecs.ProbMap] = {}
        self.fused: tuple[np.ndarray, np.ndarray] | None = None
        self.grid_cell_m = self.settings.cell_m
        self.grid_origin_m = (0.0, 0.0)
        self.coverage: list[tuple[float, float]] = []
        self.targets: dict[int, TargetResult] = {}
        self.confirmations: list[codecs.ConfirmedTarget] = []
        self.false_confirmations = 0
        self.telemetry: dict[tuple[str, int], _Telemetry] = defaultdict(_Telemetry)
        self.plans: dict[int, codecs.UsvPlan] = {}
        self.requests: dict[str, ChargingService] = {}
        self.dock_events: dict[int, list[tuple[str, float, int]]] = defaultdict(list)  # uav -> (what, t, usv)
        self.start_ns: int | None = None
        self.end_ns = 0
        self.topic_seq_counts: dict[str, int] = defaultdict(int)
        self.per_vehicle_stamps: dict[tuple[str, int], list[int]] = defaultdict(list)
        self.per_key_stamps: dict[str, list[int]] = defaultdict(list)  # agents' keys
        self.last_sync: dict[tuple[str, int], codecs.Sync] = {}

    # -- input --------------------------------------------------------------------------------------

    def on_message(self, key: str, msg: Any, stamp_ns: int) -> None:
        """One decoded message (``stamp_ns`` the log time). Messages of unknown keys are ignored."""
        try:
            parts = keys.parse_key(key)
        except keys.KeyFormatError:
            return
        if self.start_ns is None or stamp_ns < self.start_ns:
            self.start_ns = stamp_ns
        self.end_ns = max(self.end_ns, stamp_ns)
        t_s = stamp_ns / _NS
        s = parts.stream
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
            self._probmap(int(parts.vehicle_id or 0), msg, t_s)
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

    def _probmap(self, uav_id: int, m: codecs.ProbMap, t_s: float) -> None:
        self.uav_maps[uav_id] = m
        self.grid_cell_m = m.cell_m or self.grid_cell_m
        self.grid_origin_m = (m.origin_north_m, m.origin_east_m)
        shapes = {mm.shape for mm in self.uav_maps.values()}
        if len(shapes) != 1:  # maps of different grids cannot be fused; keep the latest only
            self.uav_maps = {uav_id: m}
        maps = list(self.uav_maps.values())
        n_pos = np.max(np.stack([mm.n_pos for mm in maps]), axis=0)
        n_neg = np.max(np.stack([mm.n_neg for mm in maps]), axis=0)  # Eq. (13), fleet-wide
        self.fused = (n_pos, n_neg)
        self.coverage.append((t_s, float(np.mean((n_pos + n_neg) > 0))))
        self._check_detections(t_s)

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
        if m.on_water and s.on_water_s is None:
            s.on_water_s = t_s

    def _assignment(self, m: codecs.ChargingAssignment, t_s: float) -> None:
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
        )


def _vehicle_of(key: str) -> tuple[str, int] | None:
    """``(kind, id)`` of an agent's key, None for the simulator's and for keys that do not parse."""
    try:
        parts = keys.parse_key(key)
    except keys.KeyFormatError:
        return None
    if parts.kind is None or parts.sim:
        return None
    return parts.kind.value, int(parts.vehicle_id or 0)


def metrics_from_log(
    path: str | os.PathLike, epsilon_p: float = EPSILON_P
) -> tuple[MissionMetrics, MetricsAccumulator]:
    """Read a run log and measure it; raises :class:`bridges.mcap_io.LogError` for a file that is not MCAP.

    Returns the metrics and the accumulator (its trace is what :func:`plot_mission` draws).
    """
    reader = LogReader(path)
    acc = MetricsAccumulator(settings_from_metadata(reader.metadata()), epsilon_p)
    undecodable: dict[str, int] = {}
    seq: dict[str, list[int]] = defaultdict(list)

    def noting(msgs: Iterable[LogMessage]) -> Iterator[LogMessage]:
        for m in msgs:
            seq[m.topic].append(m.sequence)
            yield m

    for key, msg, t_ns in decoded(noting(time_ordered(reader, view_topics(reader))), undecodable):
        acc.on_message(key, msg, t_ns)
    gaps = {}
    for topic, s in seq.items():
        u = np.unique(np.asarray(s))
        gaps[topic] = int(u[-1] - u[0] + 1 - len(u))
    return acc.result(str(path), reader.report, sum(undecodable.values()), gaps), acc


# ------------------------------------------------------------------------------------------- picture


def plot_mission(metrics: MissionMetrics, acc: MetricsAccumulator, out_png: str | os.PathLike) -> None:
    """The mission at a glance (matplotlib, Agg): final fused map with tracks, USV routes and targets;
    coverage over time; battery of every vehicle over time, charging sessions shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(14, 7.5), dpi=110)
    gs = fig.add_gridspec(2, 2, width_ratios=[1.05, 1.0], hspace=0.32, wspace=0.32)
    ax_map = fig.add_subplot(gs[:, 0])
    ax_cov = fig.add_subplot(gs[0, 1])
    ax_bat = fig.add_subplot(gs[1, 1], sharex=ax_cov)
    km = 1e-3
    if acc.fused is not None:
        n_pos, n_neg = acc.fused
        p = probability(n_pos, n_neg, acc.settings.detect_p, acc.settings.false_p)
        h, w = p.shape
        o_n, o_e = acc.grid_origin_m
        c = acc.grid_cell_m
        img = ax_map.imshow(
            p,
            origin="lower",
            extent=(o_e * km, (o_e + w * c) * km, o_n * km, (o_n + h * c) * km),
            cmap="viridis",
            vmin=0.0,
            vmax=1.0,
            interpolation="nearest",
        )
        fig.colorbar(img, ax=ax_map, fraction=0.046, pad=0.02, label="target probability P (fused map)")
        unseen = np.ma.masked_where((n_pos + n_neg) > 0, np.ones_like(p))
        ax_map.imshow(
            unseen,
            origin="lower",
            extent=(o_e * km, (o_e + w * c) * km, o_n * km, (o_n + h * c) * km),
            cmap="Greys",
            vmin=0,
            vmax=1.6,
            alpha=0.55,
            interpolation="nearest",
        )
    cmap = plt.get_cmap("tab10")
    # One colour per vehicle in both panels: UAVs first, then USVs (drawn thicker on the map, dotted below).
    colour = {v: cmap(i % 10) for i, v in enumerate(sorted(acc.telemetry, key=lambda v: (v[0] != "uav", v)))}
    for (kind, vid), tr in sorted(acc.telemetry.items()):
        e = np.asarray(tr.east_m) * km
        n = np.asarray(tr.north_m) * km
        style = {"lw": 0.8, "alpha": 0.9} if kind == "uav" else {"lw": 2.0, "alpha": 0.9, "ls": "-"}
        color = colour[(kind, vid)]
        ax_map.plot(e, n, color=color, label=f"{kind.upper()} {vid}", **style)
        if len(e):
            ax_map.plot(e[-1], n[-1], marker="^" if kind == "uav" else "s", color=color, mec="k", ms=7)
    for kind, marker in (("uav", "^"), ("usv", "s")):
        if any(k == kind for k, _ in acc.telemetry):  # legend entries for the end-of-run markers
            ax_map.plot(
                [], [], ls="", marker=marker, color="w", mec="k", ms=7, label=f"{kind.upper()} at the end"
            )
    routed = False
    for _, plan in sorted(acc.plans.items()):
        if plan.waypoints:
            wp = np.asarray(plan.waypoints) * km
            ax_map.plot(wp[:, 1], wp[:, 0], ls="--", marker=".", ms=4, color="orange", lw=1.0,
                        label=None if routed else "USV planned routes")  # fmt: skip
            routed = True
    if metrics.targets:
        tn = np.array([t.north_m for t in metrics.targets]) * km
        te = np.array([t.east_m for t in metrics.targets]) * km
        det = np.array([t.detected_s is not None for t in metrics.targets])
        ax_map.scatter(te, tn, marker="x", c="red", s=40, label="targets (truth)", zorder=5)
        if det.any():
            ax_map.scatter(
                te[det], tn[det], marker="o", facecolors="none", edgecolors="red", s=120,
                label="detected (P >= eps)", zorder=5,
            )  # fmt: skip
    if acc.confirmations:
        ax_map.scatter(
            [c.east_m * km for c in acc.confirmations],
            [c.north_m * km for c in acc.confirmations],
            marker="*", c="yellow", edgecolors="k", s=160, label="confirmed by USV", zorder=6,
        )  # fmt: skip
    ax_map.set_xlabel("east [km]")
    ax_map.set_ylabel("north [km]")
    ax_map.set_title("final fused map, tracks, routes, targets")
    if ax_map.get_legend_handles_labels()[0]:
        ax_map.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), fontsize=7, framealpha=0.8, ncol=5)
    ax_map.set_aspect("equal")

    minutes = 1.0 / 60.0
    if metrics.coverage:
        t, c = zip(*metrics.coverage, strict=True)
        ax_cov.step(np.asarray(t) * minutes, np.asarray(c) * 100, where="post", color="C0")
    for tg in metrics.targets:
        if tg.detected_s is not None:
            ax_cov.axvline(tg.detected_s * minutes, color="red", lw=0.6, alpha=0.6)
        if tg.confirmed_s is not None:
            ax_cov.axvline(tg.confirmed_s * minutes, color="gold", lw=1.0, alpha=0.9)
    ax_cov.set_ylabel("coverage [%]")
    ax_cov.set_ylim(0, 100)
    ax_cov.set_title(
        f"coverage {metrics.final_coverage:.1%}; targets {metrics.targets_detected}/{len(metrics.targets)} "
        f"detected (red), {metrics.targets_confirmed} confirmed (gold)",
        fontsize=9,
    )
    ax_cov.grid(alpha=0.3)

    for (kind, vid), tr in sorted(acc.telemetry.items()):
        ax_bat.plot(
            np.asarray(tr.t_s) * minutes,
            tr.battery_pct,
            color=colour[(kind, vid)],
            ls="-" if kind == "uav" else ":",
            lw=1.0 if kind == "uav" else 1.4,
            label=f"{kind.upper()} {vid}",
        )
    for s in metrics.served:  # shaded in the colour of the UAV being charged
        ax_bat.axvspan(
            s.start_s * minutes,
            (s.end_s or s.start_s) * minutes,
            color=colour.get(("uav", s.uav_id), "green"),
            alpha=0.15,
        )
    ax_bat.set_xlabel("simulated time [min]")
    ax_bat.set_ylabel("battery [%]")
    ax_bat.set_ylim(0, 105)
    resp = metrics.mean_response_s
    ax_bat.set_title(
        f"battery (charging shaded in the UAV's colour): {len(metrics.served)}/{len(metrics.services)} "
        "requests served, "
        f"mean response {'-' if resp is None else f'{resp:.0f} s'}",
        fontsize=9,
    )
    if ax_bat.get_legend_handles_labels()[0]:
        ax_bat.legend(loc="lower left", fontsize=7, ncol=4, framealpha=0.8)
    ax_bat.grid(alpha=0.3)
    name = os.path.basename(metrics.path)
    fig.suptitle(
        f"{name}: scenario {metrics.scenario or '?'}, seed {metrics.seed or '?'}, "
        f"{metrics.duration_s / 60:.0f} min simulated"
        + ("" if metrics.loss.complete and not metrics.loss.chunks_damaged else f" ({metrics.loss.state()})"),
        fontsize=11,
    )
    fig.savefig(out_png, bbox_inches="tight")
    plt.close(fig)
