"""The map panel of a SAR case in its own terms (``seasar metrics RUN --plot``).

* **The POC as a density**: the per-cell probability of containment (:meth:`DriftMap.poc`, particles binned
  into cells) is a Monte Carlo histogram, a few particles a cell, so drawn cell by cell it is speckle. It is
  drawn as the cloud smoothed by a Gaussian kernel (the bandwidth by Scott's rule, :func:`scott_sigma_cells`)
  times what the looks left of it at one cell's scale (:func:`smooth_poc`), so the searched ground stays
  sharp, with the contours of its 50 % and 90 % highest-probability regions (:func:`hpd_levels`: the
  smallest sets of cells that hold that share of the POC left in the area).
* **Latitude and longitude** (a case on the earth, ``Scenario.geodesy == "enu"``): the map stays in the
  run's local frame (east, north), so tracks and the map are drawn as they are; its ticks sit where the
  parallels and meridians of round values in degrees and decimal minutes cross the panel's left and bottom
  edges (:func:`lat_ticks`, :func:`lon_ticks`, through the frame's own conversion), with those lines drawn
  faintly across the panel, and a scale bar in nautical miles (:func:`nm_scale_bar`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from seasar.sitl.geo import NM_M, LocalFrame

HPD_FRACTIONS = (0.5, 0.9)  # the POC's highest-probability regions drawn
# Tick steps of latitude and longitude [arc minutes]: decimal minutes under a degree, then whole degrees.
_STEPS_MIN = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 15.0, 30.0, 60.0, 120.0, 300.0, 600.0, 1800.0)
_NM_STEPS = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0)
NARROW_SIGMA_CELLS = 1.0  # the scale the looks' imprint on the POC is kept at [cells]
_EDGE_SAMPLES = 513  # points along a panel edge where latitude or longitude is evaluated
_KM = 1e-3


# -- the POC as a density -----------------------------------------------------------------------------------


def hpd_levels(density: np.ndarray, fractions: Sequence[float] = HPD_FRACTIONS) -> np.ndarray:
    """The level of each highest-probability region: for each ``q`` of ``fractions`` (0 < q <= 1), the
    largest value ``t`` such that the cells of ``density`` (any shape, >= 0, not all 0) at or above ``t``
    hold at least ``q`` of its sum. Returned in the order of ``fractions`` (a larger share, a lower level)."""
    v = np.sort(np.asarray(density, dtype=float).ravel())[::-1]
    mass = np.cumsum(v)
    if not len(v) or mass[-1] <= 0.0:
        raise ValueError("a density of no mass has no highest-probability regions")
    q = np.asarray(fractions, dtype=float)
    if np.any((q <= 0.0) | (q > 1.0)):
        raise ValueError(f"fractions must lie in (0, 1], got {list(fractions)}")
    idx = np.searchsorted(mass, q * mass[-1], side="left").clip(0, len(v) - 1)
    return v[idx]


def scott_sigma_cells(poc: np.ndarray, n_particles: int) -> float:
    """The smoothing kernel's standard deviation [cells] for a POC map ``[H, W]`` binned from
    ``n_particles`` particles: Scott's rule for two dimensions, ``n^(-1/6)`` times the spread of the mass
    (per axis the smaller of its standard deviation and its interquartile range / 1.349, Silverman's
    guard against a cloud of several lobes; the mean of the two axes), at least half a cell."""
    p = np.asarray(poc, dtype=float)
    total = p.sum()
    if total <= 0.0 or n_particles < 2:
        return 0.5
    spreads = []
    for marginal in (p.sum(axis=1), p.sum(axis=0)):  # rows (north), columns (east)
        w = marginal / total
        x = np.arange(len(w)) + 0.5
        sd = math.sqrt(max(float(np.sum(w * x * x) - np.sum(w * x) ** 2), 0.0))
        cdf = np.cumsum(w)
        iqr = float(np.interp(0.75, cdf, x) - np.interp(0.25, cdf, x))
        spreads.append(min(sd, iqr / 1.349) if iqr > 0 else sd)
    return max(0.5, float(np.mean(spreads)) * n_particles ** (-1.0 / 6.0))


def gaussian_smooth(grid: np.ndarray, sigma_cells: float) -> np.ndarray:
    """``grid`` ``[H, W]`` smoothed by a Gaussian kernel of ``sigma_cells``; the area's edges reflect the
    kernel, so the smoothed grid holds the same mass as the cells did."""
    from scipy.ndimage import gaussian_filter

    return gaussian_filter(np.asarray(grid, dtype=float), sigma_cells, mode="reflect", truncate=4.0)


def smooth_poc(
    poc: np.ndarray, prior: np.ndarray, sigma_cells: float, narrow_cells: float = NARROW_SIGMA_CELLS
) -> np.ndarray:
    """The POC ``[H, W]`` as a smooth density that keeps the searched ground sharp: the cloud's share of
    particles per cell (``prior`` ``[H, W]``, every particle alike, before any look) smoothed at
    ``sigma_cells``, times what the looks left of it locally (the POC over the prior, both smoothed at
    ``narrow_cells``), scaled to the POC's mass in the area. A particle histogram is noisy at every scale
    the cloud has, the looks' imprint (a swath a few cells wide) only at theirs: the ratio of two histograms
    of the same particles has little of the sampling noise of either. Without looks it is the prior,
    smoothed; where no particle is near, 0."""
    poc = np.asarray(poc, dtype=float)
    broad = gaussian_smooth(prior, sigma_cells)
    num, den = gaussian_smooth(poc, narrow_cells), gaussian_smooth(prior, narrow_cells)
    tiny = 1e-12 * max(float(den.max()), 1e-300)
    dens = broad * np.where(den > tiny, num / np.maximum(den, tiny), 0.0)
    total = float(dens.sum())
    return dens * (float(poc.sum()) / total) if total > 0.0 else np.zeros_like(poc)


def draw_poc_density(
    fig: Any,
    ax: Any,
    poc: np.ndarray,
    prior: np.ndarray,
    extent_km: tuple[float, float, float, float],
    n_particles: int,
    cell_m: float,
) -> None:
    """The POC ``[H, W]`` (row 0 the south edge) over ``extent_km`` (west, east, south, north) as a smoothed
    density (:func:`smooth_poc` with ``prior``, the cloud's share of its ``n_particles`` per cell, at Scott's
    bandwidth) through magma, scaled to its maximum, with a colour bar; and the contours of its 50 % and
    90 % regions, labelled on the map and in the legend."""
    sigma = scott_sigma_cells(prior, n_particles)
    dens = smooth_poc(poc, prior, sigma)
    peak = float(dens.max())
    img = ax.imshow(
        dens / max(peak, 1e-300),
        origin="lower",
        extent=extent_km,
        cmap="magma",
        vmin=0.0,
        vmax=1.0,
        interpolation="bilinear",
    )
    left = float(np.asarray(poc, dtype=float).sum())
    fig.colorbar(
        img,
        ax=ax,
        fraction=0.046,
        pad=0.02,
        label=f"POC density / its max, smoothed {sigma * cell_m:.0f} m ({left:.1%} left in the area)",
    )
    if peak <= 0.0:
        return
    levels = hpd_levels(dens, HPD_FRACTIONS)
    if not levels[1] < levels[0]:  # a flat map: no region smaller than another
        return
    h, w = dens.shape
    x0, x1, y0, y1 = extent_km
    xs = x0 + (np.arange(w) + 0.5) * (x1 - x0) / w
    ys = y0 + (np.arange(h) + 0.5) * (y1 - y0) / h
    from matplotlib import patheffects

    styles = {0.5: ("w", "-", 1.4), 0.9: ("#8fe3ff", "--", 1.1)}
    for q, level in zip(HPD_FRACTIONS, levels, strict=True):
        colour, ls, lw = styles[q]
        edge = [patheffects.withStroke(linewidth=lw + 1.2, foreground="k", alpha=0.6)]
        cs = ax.contour(xs, ys, dens, levels=[level], colors=[colour], linestyles=[ls], linewidths=[lw])
        cs.set(path_effects=edge)
        text = f"{100 * q:.0f} %"
        ax.clabel(cs, fmt={level: text}, fontsize=7, inline=True, colors=[colour])
        ax.plot([], [], color=colour, ls=ls, lw=lw, path_effects=edge, label=f"POC {text} region")


# -- latitude and longitude ----------------------------------------------------------------------------------


def tick_text(value_deg: float, step_min: float, pos: str, neg: str) -> str:
    """A tick's label in degrees and decimal minutes (as many decimals as ``step_min`` needs):
    ``35°57'N``, ``35°57.5'N``, ``120°50'E``."""
    digits = 0 if step_min >= 1.0 else 1
    minutes = round(abs(value_deg) * 60.0, digits)  # rounded once: 59.99' carries into the degree
    deg = int(minutes // 60)
    width = 2 if digits == 0 else digits + 3
    return f"{deg}\u00b0{minutes - 60 * deg:0{width}.{digits}f}'{pos if value_deg >= 0 else neg}"


def _edge_ticks(
    along_m: np.ndarray, deg: np.ndarray, max_ticks: int, hemis: tuple[str, str], wrap: bool
) -> list[tuple[float, float, str]]:
    """Ticks on one edge where ``deg`` (the edge's latitudes or longitudes at ``along_m``, monotonic) takes
    round values: ``(position_m, value_deg, label)``, the step the finest with at most ``max_ticks``."""
    if deg[-1] < deg[0]:
        along_m, deg = along_m[::-1], deg[::-1]
    lo, hi = float(deg[0]) * 60.0, float(deg[-1]) * 60.0
    step = _STEPS_MIN[-1]
    for s in _STEPS_MIN:
        if math.floor(hi / s + 1e-9) - math.ceil(lo / s - 1e-9) + 1 <= max_ticks:
            step = s
            break
    k0, k1 = math.ceil(lo / step - 1e-9), math.floor(hi / step + 1e-9)
    out = []
    for k in range(k0, k1 + 1):
        value = k * step / 60.0
        shown = (value + 180.0) % 360.0 - 180.0 if wrap else value
        out.append((float(np.interp(value, deg, along_m)), value, tick_text(shown, step, *hemis)))
    return out


def lat_ticks(
    frame: LocalFrame, east_m: float, north_lo_m: float, north_hi_m: float, max_ticks: int = 6
) -> list[tuple[float, float, str]]:
    """Latitude ticks on the vertical edge ``east = east_m`` between two norths: ``(north_m, lat_deg,
    label)`` where the parallel of each round latitude crosses that edge (by ``frame.geodetic``)."""
    n = np.linspace(north_lo_m, north_hi_m, _EDGE_SAMPLES)
    lat, _ = frame.geodetic(n, np.full_like(n, east_m))
    return _edge_ticks(n, np.asarray(lat, dtype=float), max_ticks, ("N", "S"), wrap=False)


def lon_ticks(
    frame: LocalFrame, north_m: float, east_lo_m: float, east_hi_m: float, max_ticks: int = 5
) -> list[tuple[float, float, str]]:
    """Longitude ticks on the horizontal edge ``north = north_m`` between two easts: ``(east_m, lon_deg,
    label)`` where the meridian of each round longitude crosses that edge (unwrapped across 180 degrees;
    the label wraps back)."""
    e = np.linspace(east_lo_m, east_hi_m, _EDGE_SAMPLES)
    _, lon = frame.geodetic(np.full_like(e, north_m), e)
    lon = np.rad2deg(np.unwrap(np.deg2rad(np.asarray(lon, dtype=float))))
    return _edge_ticks(e, lon, max_ticks, ("E", "W"), wrap=True)


def _graticule(ax: Any, frame: LocalFrame, lats: list[float], lons: list[float], box_m: tuple) -> None:
    """Faint parallels and meridians of the tick values across the panel (curves in the tangent plane)."""
    x0, x1, y0, y1 = box_m
    corners_lat, corners_lon = frame.geodetic(np.array([y0, y0, y1, y1]), np.array([x0, x1, x0, x1]))
    corners_lon = np.rad2deg(np.unwrap(np.deg2rad(np.asarray(corners_lon, dtype=float))))
    pad_lat = 0.1 * (max(corners_lat) - min(corners_lat))
    pad_lon = 0.1 * (max(corners_lon) - min(corners_lon))
    lat_run = np.linspace(min(corners_lat) - pad_lat, max(corners_lat) + pad_lat, 64)
    lon_run = np.linspace(min(corners_lon) - pad_lon, max(corners_lon) + pad_lon, 64)
    style = {"color": "w", "lw": 0.5, "alpha": 0.35, "zorder": 1.5}
    for lat in lats:
        n, e = frame.ned(np.full_like(lon_run, lat), lon_run)
        ax.plot(np.asarray(e) * _KM, np.asarray(n) * _KM, **style)
    for lon in lons:
        n, e = frame.ned(lat_run, np.full_like(lat_run, lon))
        ax.plot(np.asarray(e) * _KM, np.asarray(n) * _KM, **style)


def geodetic_axes(ax: Any, frame: LocalFrame) -> None:
    """Turn a map panel drawn in local km (x east, y north) into latitude and longitude: its current limits
    kept, ticks at the round parallels and meridians crossing its left and bottom edges, those lines drawn
    faintly, and a scale bar in nautical miles."""
    from matplotlib.ticker import FixedFormatter, FixedLocator

    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    box_m = (x0 / _KM, x1 / _KM, y0 / _KM, y1 / _KM)
    lat = lat_ticks(frame, box_m[0], box_m[2], box_m[3])
    lon = lon_ticks(frame, box_m[2], box_m[0], box_m[1])
    _graticule(ax, frame, [v for _, v, _ in lat], [v for _, v, _ in lon], box_m)
    ax.yaxis.set_major_locator(FixedLocator([p * _KM for p, _, _ in lat]))
    ax.yaxis.set_major_formatter(FixedFormatter([t for _, _, t in lat]))
    ax.xaxis.set_major_locator(FixedLocator([p * _KM for p, _, _ in lon]))
    ax.xaxis.set_major_formatter(FixedFormatter([t for _, _, t in lon]))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel("longitude (WGS 84)")
    ax.set_ylabel("latitude (WGS 84)")
    nm_scale_bar(ax, x1 - x0)


def scale_nm(width_km: float) -> float:
    """The scale bar's length [NM]: the longest round length within a quarter of the panel's width."""
    quarter = 0.25 * width_km / (NM_M * _KM)
    fits = [s for s in _NM_STEPS if s <= quarter]
    return fits[-1] if fits else _NM_STEPS[0]


def nm_scale_bar(ax: Any, width_km: float) -> None:
    """A scale bar of a round number of nautical miles in the panel's lower left corner (local km axes)."""
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    nm = scale_nm(width_km)
    bar = AnchoredSizeBar(
        ax.transData,
        nm * NM_M * _KM,
        f"{nm:g} NM",
        "lower left",
        pad=0.4,
        color="w",
        frameon=True,
        size_vertical=0.006 * width_km,
        fontproperties={"size": 8},
    )
    bar.patch.set(facecolor="k", alpha=0.45, edgecolor="none")
    bar.set_zorder(8)
    ax.add_artist(bar)
