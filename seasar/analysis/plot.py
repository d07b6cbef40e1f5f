"""The mission at a glance: one picture of a run drawn from its log alone (``seasar metrics RUN --plot``)."""

from __future__ import annotations

import os

import numpy as np

from seasar.analysis.metrics import MetricsAccumulator
from seasar.analysis.plot_geo import draw_poc_density, geodetic_axes
from seasar.analysis.results import MissionMetrics
from seasar.autonomy.probmap import probability


def label_panel(ax, xlabel: str, ylabel: str, legend: bool = True) -> None:  # noqa: ANN001 - an Axes
    """A line panel's finish: axis labels, a light grid, a small legend."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if legend:
        ax.legend(fontsize=8)


def save_figure(fig, path: str | os.PathLike) -> None:  # noqa: ANN001 - a Figure
    """Lay out, write and close ``fig``."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


KM = 1e-3  # metres to the map's kilometres
MINUTES = 1.0 / 60.0  # seconds to the time axes' minutes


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
    # One colour per vehicle in both panels: UAVs first, then USVs (drawn thicker on the map, dotted below).
    cmap = plt.get_cmap("tab10")
    vehicles = sorted(acc.telemetry, key=lambda v: (v[0] != "uav", v))
    colour = {v: cmap(i % 10) for i, v in enumerate(vehicles)}
    _map_panel(fig, ax_map, metrics, acc, colour)
    if metrics.sar is not None:
        _pos_panel(ax_cov, metrics)
    else:
        _coverage_panel(ax_cov, metrics)
    _battery_panel(ax_bat, metrics, acc, colour)
    _fault_times(ax_cov, ax_bat, metrics)
    _finish_battery_panel(ax_bat, metrics)
    name = os.path.basename(metrics.path)
    damaged = (
        "" if metrics.loss.complete and not metrics.loss.chunks_damaged else f" ({metrics.loss.state()})"
    )
    fig.suptitle(
        f"{name}: scenario {metrics.scenario or '?'}, seed {metrics.seed or '?'}, "
        f"{metrics.duration_s / 60:.0f} min simulated" + damaged,
        fontsize=11,
    )
    fig.savefig(out_png, bbox_inches="tight")
    plt.close(fig)


def _map_panel(fig, ax, metrics: MissionMetrics, acc: MetricsAccumulator, colour: dict) -> None:  # noqa: ANN001
    """The map: the fused map (or a SAR case's POC) under the vehicles' tracks, the USVs' planned routes,
    the targets (or the survivors' drift), the USVs' confirmations and where each fault struck."""
    if metrics.sar is not None and acc.sar is not None:
        _sar_background(fig, ax, metrics, acc)
    elif acc.fused is not None:
        _count_background(fig, ax, acc)
    _tracks(ax, acc, colour)
    _routes(ax, acc)
    if metrics.sar is not None:
        _survivor_tracks(ax, acc)
    elif metrics.targets:
        _targets(ax, metrics)
    if acc.confirmations:
        ax.scatter(
            [c.east_m * KM for c in acc.confirmations],
            [c.north_m * KM for c in acc.confirmations],
            marker="*",
            c="yellow",
            edgecolors="k",
            s=160,
            label="confirmed by USV",
            zorder=6,
        )
    _faults_struck(ax, metrics)
    ax.set_xlabel("east [km]")
    ax.set_ylabel("north [km]")
    sar = metrics.sar is not None
    geo = metrics.geo
    at = "the end" if geo is None or geo.epoch_utc_ns is None else geo.utc(metrics.end_s)
    ax.set_title(
        f"the fleet's POC at {at}, tracks, survivors' drift"
        if sar
        else "final fused map, tracks, routes, targets"
    )
    ax.set_aspect("equal")
    if geo is not None:  # a case on the earth: latitude and longitude, a scale in NM
        geodetic_axes(ax, geo.frame)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), fontsize=7, framealpha=0.8, ncol=5)


def _tracks(ax, acc: MetricsAccumulator, colour: dict) -> None:  # noqa: ANN001
    """Each vehicle's track, and a marker where it was at the end (a legend entry per kind)."""
    for (kind, vid), tr in sorted(acc.telemetry.items()):
        e = np.asarray(tr.east_m) * KM
        n = np.asarray(tr.north_m) * KM
        style = {"lw": 0.8, "alpha": 0.9} if kind == "uav" else {"lw": 2.0, "alpha": 0.9, "ls": "-"}
        color = colour[(kind, vid)]
        ax.plot(e, n, color=color, label=f"{kind.upper()} {vid}", **style)
        if len(e):
            ax.plot(e[-1], n[-1], marker="^" if kind == "uav" else "s", color=color, mec="k", ms=7)
    for kind, marker in (("uav", "^"), ("usv", "s")):
        if any(k == kind for k, _ in acc.telemetry):  # legend entries for the end-of-run markers
            ax.plot(
                [], [], ls="", marker=marker, color="w", mec="k", ms=7, label=f"{kind.upper()} at the end"
            )


def _routes(ax, acc: MetricsAccumulator) -> None:  # noqa: ANN001
    """The USVs' planned routes (one legend entry for all)."""
    label = "USV planned routes"
    for _, plan in sorted(acc.plans.items()):
        if plan.waypoints:
            wp = np.asarray(plan.waypoints) * KM
            ax.plot(wp[:, 1], wp[:, 0], ls="--", marker=".", ms=4, color="orange", lw=1.0, label=label)
            label = None


def _targets(ax, metrics: MissionMetrics) -> None:  # noqa: ANN001
    """The true targets, ringed where the fleet's map detected them."""
    tn = np.array([t.north_m for t in metrics.targets]) * KM
    te = np.array([t.east_m for t in metrics.targets]) * KM
    det = np.array([t.detected_s is not None for t in metrics.targets])
    ax.scatter(te, tn, marker="x", c="red", s=40, label="targets (truth)", zorder=5)
    if det.any():
        ax.scatter(
            te[det],
            tn[det],
            marker="o",
            facecolors="none",
            edgecolors="red",
            s=120,
            label="detected (P >= eps)",
            zorder=5,
        )


def _faults_struck(ax, metrics: MissionMetrics) -> None:  # noqa: ANN001
    """Where each vehicle's fault struck (a fault of every vehicle has no one place)."""
    struck = [f for f in metrics.faults if f.vehicle != "all"]
    for i, f in enumerate(struck):
        at = (f.east_m * KM, f.north_m * KM)
        label = "fault struck" if i == 0 else None
        ax.plot(*at, marker="X", color="orangered", mec="k", ms=11, ls="", zorder=7, label=label)
        text = f"{f.kind} {f.start_s / 60:.0f} min"
        ax.annotate(text, at, fontsize=7, xytext=(5, 5), textcoords="offset points", color="orangered")


def _battery_panel(ax, metrics: MissionMetrics, acc: MetricsAccumulator, colour: dict) -> None:  # noqa: ANN001
    """Every vehicle's battery over time, each charging session shaded in the colour of the UAV charged."""
    for (kind, vid), tr in sorted(acc.telemetry.items()):
        ax.plot(
            np.asarray(tr.t_s) * MINUTES,
            tr.battery_pct,
            color=colour[(kind, vid)],
            ls="-" if kind == "uav" else ":",
            lw=1.0 if kind == "uav" else 1.4,
            label=f"{kind.upper()} {vid}",
        )
    for s in metrics.served:
        ax.axvspan(
            s.start_s * MINUTES,
            (s.end_s or s.start_s) * MINUTES,
            color=colour.get(("uav", s.uav_id), "green"),
            alpha=0.15,
        )


def _fault_times(ax_cov, ax_bat, metrics: MissionMetrics) -> None:  # noqa: ANN001
    """When each fault struck (and, shaded, how long it lasted) on both time panels, named on the battery's."""
    for f in metrics.faults:
        for ax in (ax_cov, ax_bat):
            ax.axvline(f.start_s * MINUTES, color="orangered", lw=0.9, ls="--")
            if f.end_s is not None:
                ax.axvspan(f.start_s * MINUTES, f.end_s * MINUTES, color="orangered", alpha=0.08)
        at = (f.start_s * MINUTES, 102)
        text = f"{f.vehicle} {f.kind}"
        ax_bat.annotate(text, at, fontsize=6, color="orangered", rotation=90, va="top", ha="right")


def _finish_battery_panel(ax, metrics: MissionMetrics) -> None:  # noqa: ANN001
    """The battery panel's axes, its title (requests served, mean response) and legend."""
    ax.set_xlabel("simulated time [min]")
    ax.set_ylabel("battery [%]")
    ax.set_ylim(0, 105)
    resp = metrics.mean_response_s
    ax.set_title(
        f"battery (charging shaded in the UAV's colour): {len(metrics.served)}/{len(metrics.services)} "
        "requests served, "
        f"mean response {'-' if resp is None else f'{resp:.0f} s'}",
        fontsize=9,
    )
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower left", fontsize=7, ncol=4, framealpha=0.8)
    ax.grid(alpha=0.3)


def _count_background(fig, ax, acc: MetricsAccumulator) -> None:  # noqa: ANN001
    """The fleet's fused count map as P (Eq. (14)), cells never looked at greyed."""
    km = 1e-3
    n_pos, n_neg = acc.fused
    p = probability(n_pos, n_neg, acc.settings.detect_p, acc.settings.false_p)
    h, w = p.shape
    o_n, o_e = acc.grid_origin_m
    c = acc.grid_cell_m
    extent = (o_e * km, (o_e + w * c) * km, o_n * km, (o_n + h * c) * km)
    img = ax.imshow(
        p, origin="lower", extent=extent, cmap="viridis", vmin=0.0, vmax=1.0, interpolation="nearest"
    )
    fig.colorbar(img, ax=ax, fraction=0.046, pad=0.02, label="target probability P (fused map)")
    unseen = np.ma.masked_where((n_pos + n_neg) > 0, np.ones_like(p))
    ax.imshow(
        unseen,
        origin="lower",
        extent=extent,
        cmap="Greys",
        vmin=0,
        vmax=1.6,
        alpha=0.55,
        interpolation="nearest",
    )


def _sar_background(fig, ax, metrics: MissionMetrics, acc: MetricsAccumulator) -> None:  # noqa: ANN001
    """The fleet's POC of an undetected survivor at the end (every look of every UAV) as a smoothed density
    with its 50 % and 90 % regions (:func:`seasar.analysis.plot_geo.draw_poc_density`), and the drifted
    datum's track (the particle cloud's centroid) from the search start."""
    km = 1e-3
    m = acc.sar.map
    sc = acc.sar.sc
    poc = m.poc(metrics.end_s)
    n, cell = sc.n_cells, sc.area.grid.cell_m
    rc = np.floor(m.cloud.at(metrics.end_s) / cell).astype(np.int64)  # [n, 2]: the particles' cells, as poc
    inside = ((rc >= 0) & (rc < n)).all(axis=1)
    prior = np.bincount(rc[inside, 0] * n + rc[inside, 1], minlength=n * n).reshape(n, n) / len(rc)
    extent = (0.0, n * cell * km, 0.0, n * cell * km)
    draw_poc_density(fig, ax, poc, prior, extent, int(inside.sum()), cell)
    ts = np.linspace(0.0, metrics.end_s, 40)
    track = np.array([m.cloud.datum(t)[0][0] for t in ts])
    from matplotlib import patheffects

    ax.plot(
        track[:, 1] * km,
        track[:, 0] * km,
        ls=":",
        color="w",
        lw=1.6,
        path_effects=[patheffects.withStroke(linewidth=2.8, foreground="k", alpha=0.6)],
        label="datum (the cloud's centroid)",
    )
    case = sc.sar
    ax.plot(
        case.datum_m[1] * km,
        case.datum_m[0] * km,
        marker="P",
        color="w",
        mec="k",
        ms=10,
        ls="",
        label="last known position",
    )


def _survivor_tracks(ax, acc: MetricsAccumulator) -> None:  # noqa: ANN001
    """Every survivor's true drift (ground truth), its detection marked."""
    km = 1e-3
    first = True
    for _sid, tr in sorted(acc.truth_tracks.items()):
        a = np.asarray(tr)  # [K, 3] t, north, east
        ax.plot(
            a[:, 2] * km,
            a[:, 1] * km,
            color="cyan",
            lw=1.4,
            label="survivors' drift (truth)" if first else None,
        )
        ax.plot(a[-1, 2] * km, a[-1, 1] * km, marker="x", color="cyan", ms=8, mew=2, ls="")
        first = False
    hits = acc.sar.detections if acc.sar is not None else {}
    if hits:
        pts = np.array([p for _, p in sorted(hits.items())])
        ax.scatter(
            pts[:, 1] * km,
            pts[:, 0] * km,
            marker="o",
            facecolors="none",
            edgecolors="lime",
            s=140,
            lw=2,
            label="found (first detection)",
            zorder=6,
        )


def _pos_panel(ax, metrics: MissionMetrics) -> None:  # noqa: ANN001
    """The expected POS of the fleet's looks over time, and the share of survivors found."""
    minutes = 1.0 / 60.0
    s = metrics.sar
    t, p = zip(*s.pos, strict=True)
    ax.plot(
        np.asarray(t) * minutes, 100 * np.asarray(p), color="C0", label="expected POS (the fleet's looks)"
    )
    found = sorted(s.detected_s.values())
    if s.survivors:
        xs = np.concatenate([[0.0], found, [metrics.end_s]]) * minutes
        ys = 100 * np.concatenate([[0], np.arange(1, len(found) + 1), [len(found)]]) / s.survivors
        ax.step(xs, ys, where="post", color="lime", lw=1.6, label="survivors found (truth)")
    ax.set_ylabel("POS, found [%]")
    ax.set_ylim(0, 101)
    half = s.time_to_find(0.5)
    ax.set_title(
        f"POS {100 * s.pos[-1][1]:.1f} % at the end; {len(found)}/{s.survivors} survivors found"
        + ("" if half is None else f", half by {half / 60:.0f} min"),
        fontsize=9,
    )
    ax.legend(loc="lower right", fontsize=7)
    ax.grid(alpha=0.3)


def _coverage_panel(ax_cov, metrics: MissionMetrics) -> None:  # noqa: ANN001
    """Coverage over time, the targets' detections (red) and confirmations (gold)."""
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
