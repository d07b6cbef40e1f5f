"""What :mod:`.metrics` measures in a run log, as plain dataclasses: targets, charging services, USV
energy, losses, the fleet's endurance (:class:`EnduranceMetrics`), and the whole mission
(:class:`MissionMetrics`, with its JSON form and its report lines). Definitions are in :mod:`.metrics`.
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from seasar.sitl.geo import LocalFrame, distance_text, dm_text, geodesic_m
from seasar.sitl.utc import utc_text

if TYPE_CHECKING:  # pragma: no cover
    from seasar.analysis.sar import SarMetrics

EPSILON_P = 0.95  # P at which a cell counts as a found target (autonomy.train.search_env, Eq. (18))
ENDURANCE_AT_S = (3600.0, 7200.0, 14400.0, 28800.0)  # the endurance block's POS times (1, 2, 4, 8 h)


@dataclass(frozen=True)
class GeoView:
    """Where a log of a SAR case on the earth lies, for a summary in the terms SAR people write: the run's
    frame (:attr:`seasar.sitl.scenario.Scenario.frame`), the UTC of simulated time 0 (the log's
    ``seasar.run`` epoch), the datum and its probable error, the area's side."""

    frame: LocalFrame
    epoch_utc_ns: int | None
    datum_deg: tuple[float, float] | None
    probable_error_m: float
    side_m: float

    def where(self, north_m: float, east_m: float) -> str:
        """A local position in degrees and decimal minutes."""
        lat, lon = self.frame.geodetic(north_m, east_m)
        return dm_text(lat, lon)

    def from_datum(self, north_m: float, east_m: float) -> str:
        """The distance of a local position from the datum, in NM and km (along WGS 84)."""
        if self.datum_deg is None:
            return ""
        lat, lon = self.frame.geodetic(north_m, east_m)
        return distance_text(geodesic_m(*self.datum_deg, lat, lon))

    def utc(self, t_s: float) -> str:
        return "-" if self.epoch_utc_ns is None else utc_text(self.epoch_utc_ns + int(round(t_s * 1e9)))

    def summary_lines(self, start_s: float, end_s: float) -> list[str]:
        """The summary's lines of the case's place and time (after its ``time`` line)."""
        f = self.frame
        half = 0.5 * self.side_m
        lines = [
            f"utc        {self.utc(start_s)} .. {self.utc(end_s)}  (simulated time 0: the search start, "
            f"{self.utc(0.0)})",
            f"area       {distance_text(self.side_m)} square centred at {self.where(half, half)}, "
            f"SW corner {dm_text(f.origin_lat_deg, f.origin_lon_deg)}",
        ]
        if self.datum_deg is not None:
            lines.append(
                f"datum      {dm_text(*self.datum_deg)}, probable error {distance_text(self.probable_error_m)}"
            )
        return lines

    def to_dict(self) -> dict[str, Any]:
        f = self.frame
        return {
            "origin_deg": [f.origin_lat_deg, f.origin_lon_deg],
            "geodesy": f.method,
            "epoch_utc_ns": self.epoch_utc_ns,
            "epoch_utc": None if self.epoch_utc_ns is None else utc_text(self.epoch_utc_ns),
            "datum_deg": None if self.datum_deg is None else list(self.datum_deg),
            "probable_error_m": self.probable_error_m,
            "side_m": self.side_m,
        }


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
        if not self.complete:  # what the writer held when it stopped is lost, however the file ends
            partial = f", and {self.bytes_lost} bytes of a partial record" if self.bytes_lost else ""
            return (
                f"log truncated: the writer did not finish, what it had not yet written is lost{partial}"
                + (f"; {damaged}" if self.chunks_damaged else "")
            )
        return f"log damaged, {damaged}" if self.chunks_damaged else "log complete"

    @property
    def messages_lost(self) -> int:
        """Messages known to be missing, each counted once (a lower bound: per agent key the larger of its
        sequence gaps and its Sync shortfall; a crashed log's lost tail is counted in bytes only)."""
        return self.sequence_gaps + self.sync_missing - self.counted_twice + self.undecodable


@dataclass
class FaultRecord:
    """A fault injected on purpose (``sar/sim/faults``): when it struck and ended, where the vehicle was."""

    vehicle: str
    kind: str
    spec: str
    start_s: float
    end_s: float | None  # None: it lasted to the end of the log
    north_m: float
    east_m: float
    text: str


class Activity(enum.StrEnum):
    """What a UAV does between two of its telemetry samples (definitions in :mod:`.metrics`)."""

    SEARCHING = "searching"  # airborne at search altitude over the predicted cloud (the area, without a case)
    TRANSIT = "transit"  # airborne otherwise: to or from a deck, climbing, hovering by a taken deck
    CHARGING = "charging"  # on a deck, receiving energy
    WAITING_DECK = "waiting on a deck"  # on a deck, not charging (full, or the charger off)
    WAITING_WATER = "waiting on the water"  # landed on the sea: for a free pad, or before the first take-off
    DISABLED = "out of action"  # a fault put it out of action (its telemetry says ``disabled``)


_WAITING = (Activity.WAITING_DECK, Activity.WAITING_WATER)


@dataclass
class UavTime:
    """One UAV's simulated seconds in each :class:`Activity`, from its first telemetry sample to its last
    (each UAV's time counted once: the activities sum to :attr:`total_s`)."""

    uav_id: int
    seconds: dict[Activity, float] = field(default_factory=lambda: dict.fromkeys(Activity, 0.0))

    @property
    def total_s(self) -> float:
        return float(sum(self.seconds.values()))

    def hours(self, *activities: Activity) -> float:
        """UAV-hours in ``activities`` (all of them: none given)."""
        return sum(self.seconds[a] for a in activities or tuple(Activity)) / 3600.0

    def to_dict(self) -> dict[str, float]:
        return _hours_dict(self.hours)


def _hours_dict(hours: Any) -> dict[str, float]:
    """The JSON form of a ``hours(*activities)`` function: UAV-hours by state."""
    return {
        "searching": hours(Activity.SEARCHING),
        "transit": hours(Activity.TRANSIT),
        "charging": hours(Activity.CHARGING),
        "waiting": hours(*_WAITING),
        "waiting_on_water": hours(Activity.WAITING_WATER),
        "out_of_action": hours(Activity.DISABLED),
        "total": hours(),
    }


@dataclass
class EnduranceMetrics:
    """What a long search spends its UAV-hours on, its POS at 1, 2, 4 and 8 h and the survivors found in
    time (definitions in :mod:`.metrics`)."""

    uavs: list[UavTime]  # by UAV id
    over: str  # where "searching" counts: "the cloud" (a SAR case) or "the area" (the paper's scenario)
    pos: dict[float, float | None] = field(
        default_factory=dict
    )  # ENDURANCE_AT_S -> POS (None: run too short)
    survivors: int | None = None  # a SAR case's survivors (None: no case)
    found_within_survival: int | None = None  # SarMetrics.found_alive, the one definition

    def hours(self, *activities: Activity) -> float:
        """Fleet UAV-hours in ``activities`` (all of them: none given)."""
        return sum(u.hours(*activities) for u in self.uavs)

    @property
    def searching_h(self) -> float:
        return self.hours(Activity.SEARCHING)

    @property
    def transit_h(self) -> float:
        return self.hours(Activity.TRANSIT)

    @property
    def charging_h(self) -> float:
        return self.hours(Activity.CHARGING)

    @property
    def waiting_h(self) -> float:
        return self.hours(*_WAITING)

    def pos_at(self, t_s: float) -> float | None:
        """The expected POS at a report time of :data:`ENDURANCE_AT_S` (None: the run is shorter, or no
        case)."""
        return self.pos.get(t_s)

    def to_dict(self) -> dict[str, Any]:
        return {
            "over": self.over,
            "uav_hours": _hours_dict(self.hours),
            "per_uav": {str(u.uav_id): u.to_dict() for u in self.uavs},
            "pos": {f"{t / 3600:g}h": self.pos.get(t) for t in ENDURANCE_AT_S},
            "survivors": self.survivors,
            "found_within_survival": self.found_within_survival,
        }

    def summary_lines(self) -> list[str]:
        """The endurance block: fleet UAV-hours by state, a line per UAV, and a SAR case's POS and
        survivors found in time."""
        total = self.hours()

        def states(hours: Any, over: str = "") -> str:
            whole = hours()

            def share(h: float) -> str:
                return f"{h:.2f} h ({100 * h / whole:.0f} %)" if whole > 0 else f"{h:.2f} h"

            water, out = hours(Activity.WAITING_WATER), hours(Activity.DISABLED)
            return (
                f"{share(hours(Activity.SEARCHING))} searching{over}, {share(hours(Activity.TRANSIT))} in "
                f"transit, {share(hours(Activity.CHARGING))} charging, {share(hours(*_WAITING))} waiting"
                + (f" ({water:.2f} h on the water)" if water >= 0.005 else "")
                + (f", {share(out)} out of action" if out > 0 else "")
            )

        n = len(self.uavs)
        lines = [
            f"endurance  {total:.2f} UAV-hours of {n} UAV{'s' if n != 1 else ''}: "
            + states(self.hours, f" over {self.over}")
        ]
        lines += [f"  UAV {u.uav_id:<4d} {states(u.hours)}" for u in self.uavs]
        if self.survivors is not None:
            lines.append(
                "  POS      "
                + ", ".join(f"{_percent(self.pos.get(t))} at {t / 3600:g} h" for t in ENDURANCE_AT_S)
                + f"; {self.found_within_survival}/{self.survivors} survivors found within the survival time"
            )
        return lines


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
    sar: SarMetrics | None = None  # a SAR case: expected POS and the survivors found (seasar.analysis.sar)
    faults: list[FaultRecord] = field(default_factory=list)  # faults injected on purpose, by start time
    radio_lost: int = 0  # the peers' messages the agents' radios lost under injected link faults
    intended_s: float | None = None  # the duration the run intended (its metadata; None: unknown)
    covered_s: float = 0.0  # simulated time the log accounts for (seasar.analysis.metrics)
    outside_clock: dict[str, int] = field(default_factory=dict)  # topic -> messages stamped outside the run
    # UAV maps not fused because the run could not have produced them (bridges.zenoh.checks): key -> cause -> n
    refused_maps: dict[str, dict[str, int]] = field(default_factory=dict)
    geo: GeoView | None = None  # a SAR case on the earth: positions in lat/lon, times in UTC (None: local)
    endurance: EnduranceMetrics | None = None  # UAV-hours by state, POS at 1-8 h (None: no UAV telemetry)

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    @property
    def covered_fraction(self) -> float | None:
        """The share of the intended duration the log covers (None: the intention is unknown)."""
        return None if not self.intended_s else self.covered_s / self.intended_s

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
            "intended_s": self.intended_s,
            "covered_s": self.covered_s,
            "covered_fraction": self.covered_fraction,
            "outside_clock": dict(self.outside_clock),
            "refused_maps": {k: dict(v) for k, v in self.refused_maps.items()},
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
            "sar": None if self.sar is None else self.sar.to_dict(),
            "geo": None if self.geo is None else self.geo.to_dict(),
            "endurance": None if self.endurance is None else self.endurance.to_dict(),
        }

    def summary_lines(self) -> list[str]:
        """Human-readable report, one figure a line: the run, its coverage and targets (and a SAR case's
        figures), the faults, the charging, the energy, the endurance, and what the log lacks or the metrics
        left out."""
        covers, frac = "", self.covered_fraction
        if frac is not None:
            covers = f"; log covers {self.covered_s:.0f} of {self.intended_s:.0f} s ({100 * frac:.0f} %)"
        lines = [
            f"log        {self.path}  (scenario {self.scenario or '?'}, seed {self.seed or '?'})",
            f"time       {self.start_s:.0f} s .. {self.end_s:.0f} s  ({self.duration_s / 60:.1f} min simulated)"
            + covers,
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
        if self.geo is not None:  # a case on the earth: UTC, degrees and minutes, NM beside km
            lines[2:2] = self.geo.summary_lines(self.start_s, self.end_s)
        lines += self._target_lines()
        if self.sar is not None:
            lines += self.sar.summary_lines()
        endurance = [] if self.endurance is None else self.endurance.summary_lines()
        return lines + self._fault_lines() + self._charging_lines() + endurance + self._integrity_lines()

    def _target_lines(self) -> list[str]:
        """A line per target: where it was (last, on a case on the earth: and how far from the datum), when
        the fleet's map detected it and when a USV confirmed it."""
        g, lines = self.geo, []
        for t in self.targets:
            where = f"({t.north_m:7.0f} N, {t.east_m:7.0f} E)"
            if g is not None:  # where it was last, and how far it had drifted from the datum
                away = g.from_datum(t.north_m, t.east_m)
                where = f"at {g.where(t.north_m, t.east_m)}" + (f", {away} from the datum" if away else "")
            lines.append(
                f"  target {t.id:<3d} {where}  detected {_or_dash(t.detected_s, '.0f')} s"
                f"  confirmed {_or_dash(t.confirmed_s, '.0f')} s"
                + (f" by USV {t.confirmed_by}" if t.confirmed_by is not None else "")
            )
        return lines

    def _fault_lines(self) -> list[str]:
        """The injected faults (none: no line), with what the agents' radios lost, and one line each."""
        if not self.faults:
            return []
        lines = [
            f"faults     {len(self.faults)} injected"
            + (
                f"; the agents' radios lost {self.radio_lost} of their peers' messages"
                if self.radio_lost
                else ""
            )
        ]
        for fr in self.faults:
            until = "the end" if fr.end_s is None else f"{fr.end_s:.0f} s"
            lines.append(
                f"  {fr.start_s:7.0f} s .. {until:<8s} {fr.vehicle:<8s} {fr.kind:<8s} {fr.spec}"
                + (f"  at ({fr.north_m:.0f} N, {fr.east_m:.0f} E)" if fr.vehicle != "all" else "")
            )
        return lines

    def _charging_lines(self) -> list[str]:
        """The charging service (Figs. 7 and 8) and a line per request, the USVs' energy, the lowest UAV
        battery."""
        waited = sum(s.on_water_s is not None for s in self.services)
        lines = [
            f"charging   {len(self.served)}/{len(self.services)} requests served, mean response "
            f"{_or_dash(self.mean_response_s, '.0f')} s, mean energy per service "
            f"{_or_dash(self.mean_energy_per_service_wh, '.1f')} Wh"
            + (f", {waited} waited on the water" if waited else "")
        ]
        for s in self.services:
            lines.append(
                f"  {s.request_id:<10s} UAV {s.uav_id} at {s.request_s:.0f} s -> "
                + (
                    f"USV {s.usv_id} at {s.start_s:.0f} s (response {s.response_s:.0f} s, "
                    f"{_or_dash(s.energy_wh, '+.1f')} Wh)"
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
        lowest = "-"
        if lo:
            lowest = f"{lo['battery_wh']:.1f} Wh ({lo['battery_pct']:.0f} %) on UAV {lo['uav_id']:.0f} at {lo['t_s']:.0f} s"
        lines.append("lowest UAV battery " + lowest)
        return lines

    def _integrity_lines(self) -> list[str]:
        """What the log lacks (messages known missing, its state), the messages stamped outside the run's
        clock and the UAV maps refused (neither in the figures above)."""
        lines = [
            f"lost       {self.loss.messages_lost} messages known missing ({self.loss.sequence_gaps} sequence "
            f"gaps, {self.loss.sync_missing} counted by agents"
            + (f", {self.loss.counted_twice} of them in both" if self.loss.counted_twice else "")
            + f", {self.loss.undecodable} undecodable); "
            + self.loss.state()
        ]
        if self.outside_clock:
            bound = f"0 .. {self.intended_s:.0f} s" if self.intended_s else "from 0 s"
            n = sum(self.outside_clock.values())
            lines.append(
                f"ignored    {n} message{'s' if n != 1 else ''} stamped outside the run's clock ({bound}, with "
                "a margin): " + ", ".join(f"{k} {c}" for k, c in self.outside_clock.items())
            )
        if self.refused_maps:
            n = sum(c for per in self.refused_maps.values() for c in per.values())
            each = ", ".join(f"{k} {c} ({n})" for k, per in self.refused_maps.items() for c, n in per.items())
            lines.append(
                f"refused    {n} UAV map{'s' if n != 1 else ''} the run could not have produced, not fused: "
                + each
            )
        return lines


def _percent(v: float | None) -> str:
    """A fraction as ``12.3 %``, or ``-`` for None."""
    return "-" if v is None else f"{100 * v:.1f} %"


def _or_dash(v: float | None, fmt: str) -> str:
    """``v`` formatted, or ``-`` for None (a figure the log cannot give)."""
    return "-" if v is None else format(v, fmt)
