"""A search action plan in markdown, after IAMSAR Manual vol. II's SAP: the situation (case, datum, probable
error, drift), the search area's corners, the assignments per vehicle (task, altitude, track spacing,
commence search point, route), the expected results (POS, POC, POD) and the finds, from a
:class:`seasar.analysis.export.CasePlan`.

Positions are WGS 84 in degrees and decimal minutes (``35° 54.000' N``), lengths in metres or km with NM
beside them, times UTC where the log carries the case's epoch and ``T+hh:mm:ss`` from the search start
otherwise. The expected POS is the metrics' (:mod:`seasar.analysis.sar`: the cumulative POS of every look
the fleet published); the POC is the share of the predicted cloud inside the search area at the end; POD =
POS / POC (IAMSAR's POS = POC x POD).
"""

from __future__ import annotations

import math

from seasar.analysis.export import CasePlan
from seasar.analysis.sar import REPORT_AT_S
from seasar.sitl.geo import NM_M
from seasar.sitl.models.detection import sweep_width_m
from seasar.sitl.models.leeway import OBJECT_CLASSES
from seasar.sitl.scenario import Scenario

CORNERS = ("A (SW)", "B (SE)", "C (NE)", "D (NW)")
KINDS = {"uav": "UAV (multirotor, downward camera)", "usv": "USV (charger, verification sensor)"}


def degrees_minutes(value_deg: float, positive: str, negative: str) -> str:
    """``35° 54.000' N``: whole degrees and decimal minutes (3 decimals: 1.9 m), hemisphere last."""
    hemi = positive if value_deg >= 0 else negative
    minutes = round(abs(value_deg) * 60.0, 3)
    d, m = divmod(minutes, 60.0)
    return f"{int(d)}° {m:06.3f}' {hemi}"


def lat_lon(lat_deg: float, lon_deg: float) -> str:
    return f"{degrees_minutes(lat_deg, 'N', 'S')}, {degrees_minutes(lon_deg, 'E', 'W')}"


def nm(metres: float) -> str:
    """``1500 m (0.81 NM)``, or in km from 10 km on."""
    length = f"{metres / 1000:.1f} km" if metres >= 10_000 else f"{metres:.0f} m"
    return f"{length} ({metres / NM_M:.2f} NM)"


def _hours(t_s: float) -> str:
    s = int(round(abs(t_s)))
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "|".join(" --- " for _ in head) + "|"]
    return out + ["| " + " | ".join(r) + " |" for r in rows]


def _situation(plan: CasePlan) -> list[str]:
    c, sc = plan.clock, plan.scenario
    case = sc.sar
    rows: list[list[str]] = []
    if case is not None and plan.datum is not None:
        shares = sum(o.share for o in case.objects)
        objects = ", ".join(
            f"{OBJECT_CLASSES[o.kind].description} ({o.kind}, {100 * o.share / shares:.0f} %)"
            for o in case.objects
        )
        rows.append(["Case", f"{case.survivors} survivors: {objects}"])
        rows.append(
            ["Distress", f"{c.label(plan.distress_s)} ({_hours(plan.distress_s)} before the search start)"]
        )
        rows.append(
            [
                "Datum",
                f"{lat_lon(*plan.datum)} (local {case.datum_m[0]:.0f} m N, "
                f"{case.datum_m[1]:.0f} m E of the frame's origin)",
            ]
        )
        rows.append(
            ["Probable error", f"{nm(plan.datum_radius_m)}, the circle holding the survivors with 50 %"]
        )
        end = plan.distress_s + case.survival_time_s
        rows.append(
            ["Survival time", f"{_hours(case.survival_time_s)} from the distress: until {c.label(end)}"]
        )
        if len(plan.drift) >= 3:
            (t0, a0, o0), (t1, a1, o1) = plan.drift[1], plan.drift[-1]
            n0, e0 = plan.ned(a0, o0)
            n1, e1 = plan.ned(a1, o1)
            d = math.hypot(n1 - n0, e1 - e0)
            bearing = math.degrees(math.atan2(e1 - e0, n1 - n0)) % 360.0
            speed_kn = d / max(t1 - t0, 1.0) * 3600.0 / NM_M
            rows.append(
                [
                    "Drift (predicted)",
                    f"the cloud's centroid at the search start {lat_lon(a0, o0)}, at "
                    f"{c.label(t1)} {lat_lon(a1, o1)}: {nm(d)} toward {bearing:03.0f}° T, {speed_kn:.2f} kn",
                ]
            )
    else:
        rows.append(
            ["Case", "static targets anywhere in the area (the paper's setting: a uniform prior, no datum)"]
        )
    rows.append(
        [
            "Search period",
            f"{c.label(0.0)} to {c.label(plan.horizon_s)} (the log ends at {c.label(plan.end_s)})",
        ]
    )
    return ["## 1. Situation", "", *_table(["", ""], rows)]


def _area(plan: CasePlan) -> list[str]:
    side = plan.area_m[2]
    rows = [
        [name, degrees_minutes(a, "N", "S"), degrees_minutes(o, "E", "W")]
        for name, (a, o) in zip(CORNERS, plan.area, strict=True)
    ]
    g = plan.scenario.area.grid
    return [
        "## 2. Search area",
        "",
        *_table(["Corner", "Latitude", "Longitude"], rows),
        "",
        f"A square of {nm(side)} a side, {side**2 / 1e6:.1f} km² ({side**2 / NM_M**2:.1f} NM²), "
        f"searched on a grid of {g.cell_m:g} m cells.",
    ]


def _sweep_widths(sc: Scenario, uav_index: int) -> str:
    """The sweep width (IAMSAR's W, capped at the footprint as the camera is) of a UAV's sensor for each
    object class of the case at the search altitude, e.g. ``EO: W 240 m raft_deep_ballast, 100 m ...``."""
    sensor = sc.camera.sensor_of(uav_index)
    classes = [o.kind for o in sc.sar.objects] if sc.sar is not None else []
    widths = [min(sweep_width_m(sensor, k, sc.uav.search_alt_m), sc.footprint_m) for k in classes]
    return f"{sensor.upper()}: W " + ", ".join(f"{w:g} m {k}" for w, k in zip(widths, classes, strict=True))


def _assignments(plan: CasePlan) -> list[str]:
    c, sc = plan.clock, plan.scenario
    pol = plan.policies
    spacing = sc.footprint_m
    by_sweep = sc.camera.sweep_width and sc.sar is not None
    uav_names = sorted(
        (n for n, t in plan.tracks.items() if t.kind == "uav"), key=lambda n: int(n.split("/")[1])
    )
    rows = []
    for name, tr in plan.tracks.items():
        r = plan.routes.get(name)
        if tr.kind == "uav":
            task = f"search ({pol['search']})" if pol.get("search") else "search"
            alt, track = f"{sc.uav.search_alt_m:g} m", nm(spacing)
            if by_sweep:
                track += f" ({_sweep_widths(sc, uav_names.index(name))})"
        else:
            names = ", ".join(pol[k] for k in ("planner", "scheduler") if pol.get(k))
            task = f"confirm and charge ({names})" if names else "confirm and charge"
            alt, track = "surface", "-"
        csp = "-"
        route = "-"
        if r is not None and r.points:
            first = r.points[0]  # a UAV's take-off: it climbs to the search altitude there
            csp = lat_lon(first.lat_deg, first.lon_deg)
            how = f"planned at {c.label(r.t_s)}" if r.source == "plan" else "the flown track, simplified"
            route = f"{len(r.points)} items ({how})"
        flown = "-"
        if tr.fixes:
            flown = f"{nm(tr.distance_m)}, {c.label(tr.fixes[0].t_s)} to {c.label(tr.fixes[-1].t_s)}"
        rows.append([name, KINDS[tr.kind], task, alt, track, csp, route, flown])
    head = ["SRU", "Type", "Task", "Altitude", "Track spacing", "Commence search point", "Route", "Flown"]
    return [
        "## 3. Execution: assignments",
        "",
        *_table(head, rows),
        "",
        _spacing_note(sc, spacing, by_sweep),
    ]


def _spacing_note(sc: Scenario, spacing: float, by_sweep: bool) -> str:
    files = "Each vehicle's route is in its mission file (`seasar export --format qgc` or `wpl`)."
    if not by_sweep:
        return (
            f"Track spacing S is the camera's sweep width W, its {spacing:g} m footprint at the search altitude "
            f"(a definite-range sensor), so the coverage factor C = W / S is 1 where the tracks are spaced by it. "
            + files
        )
    return (
        f"Track spacing S is the camera's {spacing:g} m footprint at the search altitude; each sensor detects "
        "each object class by its sweep width W (IAMSAR vol. II; the run's `[camera] detection = "
        '"sweep_width"`, docs/assumptions.md), so tracks spaced by S give the coverage factor C = W / S '
        "per class and POD = 1 - exp(-C). " + files
    )


def _expected(plan: CasePlan) -> list[str]:
    m = plan.metrics
    c = plan.clock
    out = ["## 4. Expected results", ""]
    if m.sar is not None:
        at = [t for t in REPORT_AT_S if t <= m.sar.end_s + 1e-6]
        if not at or at[-1] < m.sar.end_s - 1e-6:
            at.append(m.sar.end_s)
        rows = [[c.label(t), f"{100 * m.sar.pos_at(t):.1f} %"] for t in at]
        out += _table(["By", "POS (expected, cumulative)"], rows)
        pos = m.sar.pos_at(m.sar.end_s)
        out.append("")
        out.append(f"From the fleet's {m.sar.looks} looks (`seasar metrics`).")
        if plan.poc_area:
            pod = min(pos / plan.poc_area, 1.0)
            out.append(
                f"At {c.label(plan.end_s)} the search area holds {100 * plan.poc_area:.1f} % of the "
                f"predicted cloud (POC), so POD = POS / POC = {100 * pod:.1f} %."
            )
    else:
        out.append(
            f"Coverage {100 * m.final_coverage:.1f} % of the area's cells looked at, at "
            f"{c.label(m.end_s)} (`seasar metrics`)."
        )
    return out


def _finds(plan: CasePlan) -> list[str]:
    c = plan.clock
    out = ["## 5. Finds", ""]
    if not plan.finds:
        return [*out, "None reported."]
    rows = [
        [str(i), f.vehicle, c.label(f.t_s), lat_lon(f.lat_deg, f.lon_deg)]
        for i, f in enumerate(plan.finds, start=1)
    ]
    return [*out, *_table(["#", "Confirmed by", "When", "Position"], rows)]


def search_action_plan(plan: CasePlan) -> str:
    """The plan as one markdown document (see the module docstring)."""
    c = plan.clock
    times = (
        f"UTC (the search starts {c.label(0.0)})"
        if c.epoch_utc is not None
        else "T+hh:mm:ss from the search start (the log holds no UTC epoch)"
    )
    head = [
        f"# Search action plan: {plan.scenario.name} (seed {plan.seed})",
        "",
        f"Written by `seasar export --format sap` from `{plan.log}`. Times: {times}. Positions: WGS 84, "
        "degrees and decimal minutes.",
    ]
    parts = [head, _situation(plan), _area(plan), _assignments(plan), _expected(plan), _finds(plan)]
    return "\n\n".join("\n".join(p) for p in parts) + "\n"
